"""``wheelset-monitor replay``: bag in, report/bag/plots out, through the nodes' core objects."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from helpers import assert_clean_error, batch_msg, real_bag, run_cli

from wheelset_monitor.bag.io import ARRAY, BagReader, BagWriter, msg_type
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.deflection import DeflectionPipeline, batch_labels
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.pipeline import FrfMonitorParams, FrfMonitorPipeline

DURATION = 36.0  # > monitor.min_averaging_s (30 s) + one 4 s segment: verdicts are given
REPORT_KEYS = {
    "name",
    "frequency_hz",
    "sigma_hz",
    "damping_ratio",
    "baseline_hz",
    "baseline_source",
    "shift_hz",
    "shift_percent",
    "status",
}


def _synth(path: Path, *args: Any) -> None:
    proc = run_cli("synth", "-o", path, *args)
    assert proc.returncode == 0, proc.stderr


#: The tracker's quality gates off: the short records of the plumbing tests below (equality of
#: two paths, round trips) are far too short for a trustworthy fit, which the gates refuse
#: (tested in test_tracker.py); these tests need numbers to compare, not good ones.
GATES_OFF = (
    "tracker.min_averages=1",
    "tracker.max_chi2=1e300",
    "tracker.sigma_floor_factor=0",
)
GATES_OFF_ARGS = tuple(a for kv in GATES_OFF for a in ("--set", kv))


def _replay(bag: Path, out: Path, *args: Any) -> dict[str, Any]:
    proc = run_cli("replay", bag, "-o", out, *args)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return dict(json.loads((out / "report.json").read_text()))


def _truth(bag: Path) -> dict[str, Any]:
    doc = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return dict(json.loads(doc["custom_data"]["wheelset_monitor.synth"]))


@pytest.fixture(scope="module")
def healthy(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[str, Any]]:
    """A 36 s healthy batch bag (seed 3) and its replay (plots on)."""
    tmp = tmp_path_factory.mktemp("healthy")
    bag = tmp / "bag"
    _synth(bag, "--duration", DURATION, "--seed", 3)
    out = tmp / "out"
    return bag, out, _replay(bag, out)


def test_report_structure_and_plots(healthy: tuple[Path, Path, dict[str, Any]]) -> None:
    _, out, report = healthy
    assert set(report) >= {"status", "modes", "deflection", "input"}
    # A healthy bag of the paper's model against the model baseline: OK, and each mode OK.
    assert report["status"] == "OK"
    assert [m["name"] for m in report["modes"]] == ["mode_1", "mode_2"]
    assert [m["status"] for m in report["modes"]] == ["OK", "OK"]
    for m in report["modes"]:
        assert set(m) >= REPORT_KEYS
        assert m["baseline_source"] == "model"
    assert set(report["deflection"]) == {"left_wheel", "right_wheel", "gear"}
    assert report["input"]["samples"] == int(DURATION * 2000)
    assert report["input"]["rejected"] == 0
    assert report["input"]["duration_s"] == pytest.approx(DURATION, abs=1e-6)
    for name in ("frf.png", "modes.png", "deflection.png"):
        assert (out / name).stat().st_size > 20_000  # a drawn figure, not an empty canvas


def test_replay_equals_core_on_the_arrays(healthy: tuple[Path, Path, dict[str, Any]]) -> None:
    """The bag path adds nothing: the pipelines run on simulate()'s arrays give the same."""
    _, _, report = healthy
    model = build_model(WheelsetParams())
    run = simulate(
        model, SimulationSpec(duration_s=DURATION, sample_rate_hz=2000.0, seed=3, start_time_s=100)
    )
    frf = FrfMonitorPipeline(FrfMonitorParams.from_flat({}, WheelsetParams()))
    frf.push(run.t, run.forces, run.accelerations)
    for got, want in zip(report["modes"], frf.report_modes(), strict=True):
        for key in ("frequency_hz", "sigma_hz", "damping_ratio", "shift_hz"):
            assert got[key] == pytest.approx(want[key], rel=1e-9), key
        assert got["status"] == want["status"]
    defl = DeflectionPipeline(WheelsetParams())
    blk = defl.process(run.t, run.forces[:, 0], run.forces[:, 1])
    rms = np.sqrt(np.mean(blk.bending_position**2, axis=0))
    for i, name in enumerate(("left_wheel", "right_wheel", "gear")):
        assert report["deflection"][name]["rms_m"] == pytest.approx(rms[i], rel=1e-9)
        # Against simulate's exact elastic deflection (an independent computation).
        truth = np.sqrt(np.mean(run.elastic_displacement[:, i] ** 2))
        assert report["deflection"][name]["rms_m"] == pytest.approx(truth, rel=5e-3)


def test_replay_finds_the_simulated_resonances(
    healthy: tuple[Path, Path, dict[str, Any]],
) -> None:
    bag, _, report = healthy
    truth = _truth(bag)["natural_frequencies_hz"]
    for m, f_true in zip(report["modes"], truth, strict=False):
        assert abs(m["frequency_hz"] - f_true) < 4.0 * m["sigma_hz"], (m, f_true)
        assert m["status"] == "OK"
    assert report["status"] == "OK"


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_output_bag_round_trip(tmp_path: Path, storage: str) -> None:
    """The derived topics read back by rosbags (and by the mcap library for mcap)."""
    bag = tmp_path / "in"
    other = "mcap" if storage == "sqlite3" else "sqlite3"
    _synth(bag, "--duration", 10, "--storage", other, "--namespace", "axle_3")
    report = _replay(bag, tmp_path / "out", "--no-plots", "--storage", storage, *GATES_OFF_ARGS)
    out_bag = tmp_path / "out" / "bag"
    with BagReader(out_bag) as reader:
        assert reader.storage == storage  # --storage, not the input's
        topics = reader.topics
        assert topics["/axle_3/deflection/batch"].msgtype == ARRAY
        assert topics["/axle_3/deflection/profile"].msgtype == "sensor_msgs/msg/JointState"
        assert topics["/axle_3/frf/estimate"].count == 1
        assert topics["/diagnostics"].msgtype == "diagnostic_msgs/msg/DiagnosticArray"
        rows = [
            np.asarray(m.data).reshape(-1, 19)
            for _, _, m in reader.messages(["/axle_3/deflection/batch"])
        ]
        labels = [
            m.layout.dim[1].label for _, _, m in reader.messages(["/axle_3/deflection/batch"])
        ]
        diags = [m for _, _, m in reader.messages(["/diagnostics"])]
    assert labels[0] == ",".join(batch_labels())
    got = np.concatenate(rows)
    assert got.shape == (20000, 19)
    run = simulate(
        build_model(WheelsetParams()),
        SimulationSpec(duration_s=10, sample_rate_hz=2000.0, seed=0, start_time_s=100),
    )
    want = DeflectionPipeline(WheelsetParams()).process(run.t, run.forces[:, 0], run.forces[:, 1])
    np.testing.assert_allclose(got, want.columns(), rtol=1e-12, atol=1e-18)
    last = {s.name: s for s in diags[-1].status}
    f1 = float(
        {kv.key: kv.value for kv in last["/axle_3/frf_monitor: mode_1"].values}["frequency_hz"]
    )
    assert f1 == pytest.approx(report["modes"][0]["frequency_hz"], rel=1e-8)
    if storage == "mcap":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        (path,) = out_bag.glob("*.mcap")
        with path.open("rb") as f:
            reader2 = make_reader(f, decoder_factories=[DecoderFactory()])
            data = [
                np.asarray(m.data).reshape(-1, 19)
                for _, ch, _, m in reader2.iter_decoded_messages(
                    topics=["/axle_3/deflection/batch"]
                )
            ]
        np.testing.assert_array_equal(np.concatenate(data), got)


def test_per_sample_bag_gives_the_batch_numbers(tmp_path: Path) -> None:
    """The same record as per-sample messages (stamps rounded to 1 ns) and as batches."""
    _synth(tmp_path / "b", "--duration", 6, "--seed", 5)
    _synth(tmp_path / "p", "--duration", 6, "--seed", 5, "--format", "per-sample")
    rb = _replay(tmp_path / "b", tmp_path / "ob", "--no-plots", *GATES_OFF_ARGS)
    rp = _replay(tmp_path / "p", tmp_path / "op", "--no-plots", *GATES_OFF_ARGS)
    assert rp["input"]["format"] == {"force": "per-sample", "accel": "per-sample"}
    assert rp["input"]["samples"] == rb["input"]["samples"] == 12000
    for a, b in zip(rb["modes"], rp["modes"], strict=True):
        assert a["frequency_hz"] is not None
        assert a["frequency_hz"] == pytest.approx(b["frequency_hz"], rel=1e-9)
    for name, d in rb["deflection"].items():
        assert d["rms_m"] == pytest.approx(rp["deflection"][name]["rms_m"], rel=1e-9)
    with BagReader(tmp_path / "op" / "bag") as reader:
        assert reader.topics["/deflection/bending"].count == 12000
        assert reader.topics["/deflection/wheels"].count == 12000


# --- bad input --------------------------------------------------------------------------------


def test_missing_and_broken_bags(tmp_path: Path) -> None:
    assert_clean_error(run_cli("replay", tmp_path / "nope", "-o", tmp_path / "o"), "nope")
    bag = tmp_path / "bag"
    _synth(bag, "--duration", 2, "--storage", "mcap")
    (data,) = bag.glob("*.mcap")
    data.write_bytes(data.read_bytes()[:5000])
    assert_clean_error(run_cli("replay", bag, "-o", tmp_path / "o2"), str(bag))
    assert_clean_error(
        run_cli("replay", bag, "-o", tmp_path / "o3", "--set", "frf.segment_s=-1"),
        "frf.segment_s",
    )
    assert_clean_error(
        run_cli("replay", bag, "-o", tmp_path / "o4", "--set", "no_such=1"), "no_such"
    )


def test_bad_baseline_report(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _synth(bag, "--duration", 1)
    bad = tmp_path / "base.json"
    bad.write_text('{"modes": [{"name": "mode_1"}]}')
    assert_clean_error(
        run_cli("replay", bag, "-o", tmp_path / "o", "--baseline", bad), "base.json"
    )


@pytest.mark.parametrize(
    "name", ["talker_sqlite3", "talker_mcap", "split_sqlite3", "empty_sqlite3"]
)
def test_real_rosbag2_bags_end_in_a_clear_error(tmp_path: Path, name: str) -> None:
    path = real_bag(tmp_path, name)
    line = assert_clean_error(
        run_cli("replay", path, "-o", tmp_path / "out"), str(path), "/contact_force/batch"
    )
    assert "expected" in line
    assert "Found:" in line
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    for entry in meta["topics_with_message_count"]:
        assert entry["topic_metadata"]["name"] in line


def test_wrong_message_types(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path, "mcap") as bag:
        bag.write("/contact_force/batch", 1, msg_type("std_msgs/msg/String")(data="x"))
        bag.write("/acceleration/batch", 1, msg_type("std_msgs/msg/String")(data="y"))
    assert_clean_error(
        run_cli("replay", path, "-o", tmp_path / "out"),
        "/contact_force/batch",
        "std_msgs/msg/String",
        ARRAY,
    )


def test_unsorted_and_malformed_messages_are_a_partial_result(tmp_path: Path) -> None:
    """Stamps going backwards inside the bag, a NaN and a malformed batch: rejected, counted,
    the rest processed (exit 0)."""
    run = simulate(
        build_model(WheelsetParams()), SimulationSpec(duration_s=12.0, seed=2, start_time_s=50.0)
    )
    path = tmp_path / "bag"
    n, step = run.t.size, 200
    order = list(range(0, n, step))
    order[10], order[11] = order[11], order[10]  # batch 11 recorded before batch 10
    with BagWriter(path, "sqlite3") as bag:
        for k, i0 in enumerate(order):
            sl = slice(i0, i0 + step)
            t, q, a = run.t[sl], run.forces[sl].copy(), run.accelerations[sl].copy()
            if k == 20:
                q[5, 0] = np.nan
            log = 10**9 * 50 + k * 100_000_000  # log time increases, stamps do not
            bag.write("/contact_force/batch", log, batch_msg(t, q[:, 0], q[:, 1]))
            bag.write("/acceleration/batch", log, batch_msg(t, a[:, 0], a[:, 1]))
        bad = batch_msg(run.t[:3], run.t[:3], run.t[:3])
        bad.layout.dim[0].stride = 7
        bag.write("/contact_force/batch", 10**9 * 70, bad)
    proc = run_cli("replay", path, "-o", tmp_path / "out", "--no-plots", *GATES_OFF_ARGS)
    assert proc.returncode == 0, proc.stderr
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["input"]["rejected_messages"] == 1
    assert report["input"]["rejected"] >= step + 1  # the late batch and the NaN sample
    assert report["input"]["samples"] == n
    assert report["modes"][0]["frequency_hz"] is not None
    # The replay's inputs status follows the nodes' rules (it was always level 0): the
    # rejections are a WARN or, with the malformed message, an ERROR in their period.
    with BagReader(tmp_path / "out" / "bag") as reader:
        levels = [
            s.level
            for _, _, arr in reader.messages(["/diagnostics"])
            for s in arr.status
            if s.name.endswith(": inputs")
        ]
    assert max(levels) >= 1, levels
    assert 0 in levels, levels  # the periods without rejections are OK


def test_per_sample_blocks_give_the_message_by_message_numbers(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Replay gathers per-sample messages into blocks; the nodes push them one by one."""
    from wheelset_monitor.bag import replay as rp

    bag = tmp_path / "p"
    _synth(bag, "--duration", 2.5, "--seed", 9, "--format", "per-sample")
    opts = rp.ReplayOptions(
        overrides=("frf.segment_s=1.0", "monitor.update_period_s=0.5", *GATES_OFF), plots=False
    )
    blocks = rp.replay(bag, tmp_path / "blocks", opts)
    monkeypatch.setattr(rp._Replay, "CHUNK", 1)
    single = rp.replay(bag, tmp_path / "single", opts)
    assert blocks.report["modes"] == single.report["modes"]
    assert blocks.report["input"] == single.report["input"]
    # The integrator's filters agree to round-off (1 ulp), not bit for bit, across blockings.
    for name, d in blocks.report["deflection"].items():
        for key in ("rms_m", "peak_m"):
            want = single.report["deflection"][name][key]
            assert d[key] == pytest.approx(want, rel=1e-13)
    assert blocks.report["modes"][0]["frequency_hz"] is not None

    def rows(path: Path) -> np.ndarray:
        with BagReader(path) as reader:
            return np.array(
                [
                    np.r_[m.position, m.velocity]
                    for _, _, m in reader.messages(["/deflection/wheels"])
                ]
            )

    assert blocks.bag is not None
    assert single.bag is not None
    a, b = rows(blocks.bag), rows(single.bag)
    scale = np.max(np.abs(b), axis=0)  # per column: m, m/s
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12 * float(scale.max()))
    assert np.all(np.abs(a - b) <= 1e-11 * scale)


def test_a_typo_in_replay_params_is_refused_with_did_you_mean(tmp_path: Path) -> None:
    """Issue 9: ``replay --params`` ignored unknown names while ``--set`` refused them."""
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    wheelset:\n      gear_mas: 0.0\n")
    proc = run_cli("replay", tmp_path / "no_bag", "-o", tmp_path / "out", "--params", params)
    assert_clean_error(proc, "parameter wheelset.gear_mas", "did you mean wheelset.gear_mass?")
    proc = run_cli("replay", tmp_path / "no_bag", "-o", tmp_path / "out", "--set", "gap_limit=1")
    assert_clean_error(proc, "parameter gap_limit", "did you mean gap_limit_s?")


def test_replay_bag_runs_with_rclpy_blocked_and_its_inputs_status_has_a_level(
    tmp_path: Path,
) -> None:
    """The offline path imports no ROS (rclpy and the message packages made unimportable);
    the engine's entry point writes the derived bag (or nothing, out_dir None) with the
    nodes' statuses on /diagnostics."""
    import subprocess
    import sys

    from helpers import REPO

    bag = tmp_path / "bag"
    _synth(bag, "--duration", 12, "--seed", 4)
    code = f"""
import sys
for name in ("rclpy", "rcl_interfaces", "std_msgs", "sensor_msgs", "geometry_msgs",
             "diagnostic_msgs", "builtin_interfaces"):
    sys.modules[name] = None  # import fails
from wheelset_monitor.bag.replay import replay_bag
r = replay_bag({str(bag)!r}, {str(tmp_path / "out")!r}, overrides={list(GATES_OFF)!r})
print(r.report["status"], r.report["input"]["samples"], r.bag)
r2 = replay_bag({str(bag)!r}, None)
print(r2.out_dir, r2.bag, r2.report["input"]["samples"])
"""
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=REPO,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    first, second = proc.stdout.splitlines()[-2:]
    assert first.split()[1] == str(12 * 2000)
    assert second.split()[:2] == ["None", "None"]
    assert second.split()[2] == str(12 * 2000)
    with BagReader(tmp_path / "out" / "bag") as reader:
        levels = [
            (s.name.rsplit(": ", 1)[1], s.level)
            for _, _, arr in reader.messages(["/diagnostics"])
            for s in arr.status
        ]
    names = {n for n, _ in levels}
    assert names == {"mode_1", "mode_2", "inputs"}
    inputs = [lv for n, lv in levels if n == "inputs"]
    assert inputs
    assert all(lv in (0, 1, 2) for lv in inputs)


def test_deflection_envelope_is_the_per_sample_min_max() -> None:
    """The plot's envelope takes a block per bucket run (or whole, within one bucket): the
    per-bucket minima and maxima of a per-sample scatter (ufunc.at), for blocks of any length,
    in order, reversed (a time base that jumped back) and outside the bag's span."""
    from wheelset_monitor.bag.envelope import Envelope

    rng = np.random.default_rng(5)
    env = Envelope(100.0, 160.0, 200, 6)
    lo, hi = np.full((200, 6), np.inf), np.full((200, 6), -np.inf)
    t = 100.0 + np.arange(120000) / 2000.0
    blocks = []
    i = 0
    while i < t.size:
        n = int(rng.integers(1, 1500))
        blocks.append(t[i : i + n])
        i += n
    blocks += [t[::-1][:700], np.array([50.0, 99.0]), np.array([170.0, 161.0]), t[9000:9001]]
    for tb in blocks:
        v = rng.normal(size=(tb.size, 6))
        env.add(tb, v)
        k = np.clip(((tb - 100.0) / 60.0 * 200).astype(int), 0, 199)
        np.minimum.at(lo, k, v)
        np.maximum.at(hi, k, v)
    np.testing.assert_array_equal(env.lo, lo)
    np.testing.assert_array_equal(env.hi, hi)


def test_templated_cdr_bytes_are_rosbags_bytes() -> None:
    """The output bag's JointState and batch messages come from CDR templates: the bytes
    rosbags serialises for the same message, for every stamp and size; a stamp beyond int32
    seconds is left to rosbags (its error), as is a shape seen only once."""
    from wheelset_monitor.bag.io import typestore
    from wheelset_monitor.bag.messages import ARRAY, JOINT_STATE, BagMessages

    store = typestore()
    msgs = BagMessages()
    rng = np.random.default_rng(2)
    names = [f"x={x:.4f}" for x in np.linspace(0.0, 2.2, 21)]
    labels = ",".join(batch_labels())
    got = 0
    for t in (0.0, 1.5, 1.8e9 + 0.123456789, 2147483647.25, 100.000000001, 100.9999999996):
        parts = [rng.normal(size=21) for _ in range(3)]
        for _ in range(2):  # the second time a shape is seen it is templated
            raw, log = msgs.joint_state_cdr(t, names, parts)
            header, want_log = msgs.header(t)
            want = store.serialize_cdr(msgs.joint_state(header, names, parts), JOINT_STATE)
            assert log == want_log
            if raw is not None:
                assert bytes(raw) == bytes(want)
                got += 1
        for rows in (200, 200, 1, 37):
            data = rng.normal(size=(rows, 19))
            table = msgs.table_cdr(data, labels)
            if table is not None:
                assert bytes(table) == bytes(store.serialize_cdr(msgs.table(data, labels), ARRAY))
                got += 1
    assert got >= 12
    assert msgs.joint_state_cdr(2.0**31, names, parts)[0] is None
