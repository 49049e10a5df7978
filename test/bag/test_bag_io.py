"""Bags written by ``wheelset-monitor synth`` read back by rosbags and by the mcap library."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_clean_error, real_bag, run_cli

from wheelset_monitor.bag.io import (
    ARRAY,
    BagReader,
    BagWriter,
    iter_signal_blocks,
    msg_type,
    parse_topic_overrides,
    select_inputs,
)
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import BagError
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate

RATE = 2000.0


def _expected(duration: float, seed: int, start: float = 100.0) -> tuple[np.ndarray, ...]:
    run = simulate(
        build_model(WheelsetParams()),
        SimulationSpec(duration_s=duration, sample_rate_hz=RATE, seed=seed, start_time_s=start),
    )
    return run.t, run.forces, run.accelerations


def _collect(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """signal -> (t, values (N, 2)) gathered from the bag through iter_signal_blocks."""
    with BagReader(path) as bag:
        inputs = select_inputs(path, bag.topics)
        parts: dict[str, dict[str, list[np.ndarray]]] = {}
        for blk in iter_signal_blocks(bag, inputs):
            assert not isinstance(blk, str), blk
            d = parts.setdefault(blk.signal, {})
            for k, side in enumerate(("left", "right")):
                if blk.side in ("both", side):
                    col = 0 if blk.side == side else k
                    d.setdefault(f"t_{side}", []).append(blk.t)
                    d.setdefault(side, []).append(blk.values[:, col])
    out = {}
    for signal, d in parts.items():
        tl, tr = np.concatenate(d["t_left"]), np.concatenate(d["t_right"])
        np.testing.assert_array_equal(tl, tr)
        out[signal] = (tl, np.stack([np.concatenate(d["left"]), np.concatenate(d["right"])], 1))
    return out


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
@pytest.mark.parametrize(("fmt", "duration"), [("batch", 3.0), ("per-sample", 0.5)])
def test_synth_round_trip(tmp_path: Path, storage: str, fmt: str, duration: float) -> None:
    out = tmp_path / "bag"
    args = ["synth", "-o", out, "--duration", duration, "--seed", 7, "--storage", storage]
    proc = run_cli(*args, "--format", fmt, "--batch-size", 250, "--namespace", "axle_1")
    assert proc.returncode == 0, proc.stderr
    t, q, a = _expected(duration, 7)
    got = _collect(out)
    # float64 through CDR is exact; stamps are rounded to the nanosecond.
    np.testing.assert_allclose(got["force"][0], t, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got["force"][1], q)
    np.testing.assert_array_equal(got["accel"][1], a)
    with BagReader(out) as bag:
        topics = bag.topics
        assert bag.storage == storage
    if fmt == "batch":
        n_msgs = int(np.ceil(t.size / 250))
        assert topics["/axle_1/contact_force/batch"].msgtype == ARRAY
        assert topics["/axle_1/contact_force/batch"].count == n_msgs
    else:
        assert topics["/axle_1/acceleration/left"].count == t.size
    if storage == "mcap":
        _check_with_mcap_library(out, fmt, t, q, a)


def _check_with_mcap_library(
    out: Path, fmt: str, t: np.ndarray, q: np.ndarray, a: np.ndarray
) -> None:
    """The independent reader (mcap_ros2) decodes the same numbers and the same layout."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    files = list(out.glob("*.mcap"))
    assert len(files) == 1
    rows: dict[str, list[np.ndarray]] = {}
    with files[0].open("rb") as f:
        decoded = list(
            make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages()
        )
    for _, channel, _, msg in decoded:
        topic = channel.topic
        if fmt == "batch":
            assert [d.label for d in msg.layout.dim] == ["samples", "t,left,right"]
            n = msg.layout.dim[0].size
            assert msg.layout.dim[0].stride == 3 * n
            rows.setdefault(topic, []).append(np.asarray(msg.data).reshape(n, 3))
        else:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            z = msg.wrench.force.z if "contact_force" in topic else msg.linear_acceleration.z
            rows.setdefault(topic, []).append(np.array([[stamp, z]]))
    if fmt == "batch":
        fb = np.concatenate(rows["/axle_1/contact_force/batch"])
        g = np.concatenate(rows["/axle_1/acceleration/batch"])
        np.testing.assert_allclose(fb[:, 0], t, atol=1e-12)
        np.testing.assert_array_equal(fb[:, 1:], q)
        np.testing.assert_array_equal(g[:, 1:], a)
    else:
        fl = np.concatenate(rows["/axle_1/contact_force/left"])
        ar = np.concatenate(rows["/axle_1/acceleration/right"])
        np.testing.assert_allclose(fl[:, 0], t, atol=2e-9)
        np.testing.assert_array_equal(fl[:, 1], q[:, 0])
        np.testing.assert_array_equal(ar[:, 1], a[:, 1])


def test_synth_records_truth_and_shift(tmp_path: Path) -> None:
    """--shift mode_1=-0.5% lowers the simulated mode 1 by 0.5 %, recorded in custom_data."""
    out = tmp_path / "bag"
    proc = run_cli("synth", "-o", out, "--duration", 1, "--shift", "mode_1=-0.5%")
    assert proc.returncode == 0, proc.stderr
    meta = (out / "metadata.yaml").read_text()
    import yaml

    doc = yaml.safe_load(meta)["rosbag2_bagfile_information"]
    truth = json.loads(doc["custom_data"]["wheelset_monitor.synth"])
    f0 = build_model(WheelsetParams()).natural_frequencies_hz
    assert truth["natural_frequencies_hz"][0] == pytest.approx(f0[0] * 0.995, rel=1e-12)
    assert truth["natural_frequencies_hz"][1] == pytest.approx(f0[1], rel=1e-12)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--shift", "mode_9=-1%"], "mode 9 out of range"),
        (["--shift", "mode_1=-1"], "--shift"),
        (["--stiffness-loss", "1.0:x:0.5"], "--stiffness-loss"),
        (["--set", "wheelset.axle_length=-1"], "wheelset.axle_length"),
        (["--duration", "-1"], "--duration -1"),  # the option typed, not the spec field
        (["--params", "/nonexistent.yaml"], "/nonexistent.yaml"),
    ],
)
def test_synth_bad_arguments(tmp_path: Path, args: list[str], needle: str) -> None:
    proc = run_cli("synth", "-o", tmp_path / "bag", *args)
    assert_clean_error(proc, needle)


def test_synth_refuses_to_overwrite(tmp_path: Path) -> None:
    (tmp_path / "bag").mkdir()
    assert_clean_error(run_cli("synth", "-o", tmp_path / "bag"), str(tmp_path / "bag"), "exists")


# --- topic selection --------------------------------------------------------------------------


def _bag_with(tmp_path: Path, topics: dict[str, str], name: str = "odd") -> Path:
    """A bag with one message of each given type on each topic (default-constructed)."""
    path = tmp_path / name
    with BagWriter(path, "sqlite3") as bag:
        for topic, msgtype in topics.items():
            if msgtype == "std_msgs/msg/String":
                msg = msg_type(msgtype)(data="hello")
            else:
                arr = msg_type(ARRAY)
                layout = msg_type("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0)
                msg = arr(layout=layout, data=np.zeros(0))
            bag.write(topic, 1_000_000_000, msg)
    return path


def test_missing_topics_list_expected_and_found(tmp_path: Path) -> None:
    path = _bag_with(tmp_path, {"/chatter": "std_msgs/msg/String"})
    with BagReader(path) as bag, pytest.raises(BagError) as info:
        select_inputs(path, bag.topics)
    text = str(info.value)
    assert "/contact_force/batch (std_msgs/msg/Float64MultiArray)" in text
    assert "/acceleration/left (sensor_msgs/msg/Imu)" in text
    assert "/chatter (std_msgs/msg/String, 1 msgs)" in text
    assert str(path) in text


def test_wrong_type_named(tmp_path: Path) -> None:
    path = _bag_with(
        tmp_path,
        {"/contact_force/batch": "std_msgs/msg/String", "/acceleration/batch": ARRAY},
    )
    with BagReader(path) as bag, pytest.raises(BagError, match="wrong message type"):
        select_inputs(path, bag.topics)


def test_topic_overrides_and_namespaces(tmp_path: Path) -> None:
    path = _bag_with(
        tmp_path, {"/rig/forces": ARRAY, "/rig/acc": ARRAY, "/chatter": "std_msgs/msg/String"}
    )
    over = parse_topic_overrides(["force_batch=/rig/forces", "accel_batch=/rig/acc"])
    with BagReader(path) as bag:
        sel = select_inputs(path, bag.topics, overrides=over)
    assert sel.names == {"force_batch": "/rig/forces", "accel_batch": "/rig/acc"}
    assert (sel.force, sel.accel) == ("batch", "batch")
    with pytest.raises(BagError, match="unknown role"):
        parse_topic_overrides(["forces=/x"])
    two = _bag_with(
        tmp_path,
        {
            "/a/contact_force/batch": ARRAY,
            "/a/acceleration/batch": ARRAY,
            "/b/contact_force/batch": ARRAY,
            "/b/acceleration/batch": ARRAY,
        },
        "two",
    )
    with BagReader(two) as bag:
        with pytest.raises(BagError, match="several namespaces"):
            select_inputs(two, bag.topics)
        assert select_inputs(two, bag.topics, namespace="/b").names["force_batch"] == (
            "/b/contact_force/batch"
        )


# --- broken bags ------------------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_truncated_bag_is_a_bag_error(tmp_path: Path, storage: str) -> None:
    out = tmp_path / "bag"
    assert run_cli("synth", "-o", out, "--duration", 2, "--storage", storage).returncode == 0
    data_file = next(p for p in out.iterdir() if p.name != "metadata.yaml")
    raw = data_file.read_bytes()
    data_file.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(BagError, match=str(out)), BagReader(out) as bag:
        list(bag.raw_messages())
    with pytest.raises(BagError, match=data_file.name), BagReader(data_file) as bag:
        list(bag.raw_messages())


def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such file"):
        BagReader(tmp_path / "nothing").open()
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir" / "x.txt").write_text("x")
    with pytest.raises(BagError, match=r"no metadata\.yaml"):
        BagReader(tmp_path / "dir").open()
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(BagError, match="unrecognised file type"):
        BagReader(tmp_path / "notes.txt").open()
    bad = tmp_path / "meta"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 4}\n")
    with pytest.raises(BagError, match="cannot be opened"):
        BagReader(bad).open()


@pytest.mark.parametrize(
    "name", ["talker_sqlite3", "talker_mcap", "split_sqlite3", "empty_sqlite3"]
)
def test_real_rosbag2_bags_read(tmp_path: Path, name: str) -> None:
    """Bags of real rosbag2 (metadata v4, split files, empty) read fully, then lack inputs."""
    path = real_bag(tmp_path, name)
    with BagReader(path) as bag:
        topics = bag.topics
        n = sum(1 for _ in bag.messages())
        assert n == bag.message_count == sum(s.count for s in topics.values())
        with pytest.raises(BagError, match="missing input topics") as info:
            select_inputs(path, topics)
    for topic, summary in topics.items():
        assert f"{topic} ({summary.msgtype}" in str(info.value)


def test_bare_storage_file_reads_like_the_directory(tmp_path: Path) -> None:
    out = tmp_path / "bag"
    assert run_cli("synth", "-o", out, "--duration", 1, "--storage", "mcap").returncode == 0
    (bare,) = out.glob("*.mcap")
    with BagReader(out) as a, BagReader(bare) as b:
        assert a.topics == b.topics
        ra = [(t, n, bytes(r)) for t, _, n, r in a.raw_messages()]
        rb = [(t, n, bytes(r)) for t, _, n, r in b.raw_messages()]
    assert ra == rb
    assert len(ra) == 20


def test_synth_fe_and_stiffness_loss(tmp_path: Path) -> None:
    """--fe N uses the FE reference (the intact bag's frequencies checked against the exact
    transfer-matrix model, which shares no code with the FE); a local EI loss lowers mode 1
    (the same FE code in this process: a plumbing check, not an independent one)."""
    import yaml

    from wheelset_monitor.model.fe import FiniteElementModel

    def truth(path: Path) -> list[float]:
        doc = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return list(
            json.loads(doc["custom_data"]["wheelset_monitor.synth"])["natural_frequencies_hz"]
        )

    fe, loss = tmp_path / "fe", tmp_path / "loss"
    assert run_cli("synth", "-o", fe, "--duration", 0.5, "--fe", 60).returncode == 0
    proc = run_cli(
        "synth", "-o", loss, "--duration", 0.5, "--fe", 60, "--stiffness-loss", "0.9:1.1:0.5"
    )
    assert proc.returncode == 0, proc.stderr
    intact = FiniteElementModel(WheelsetParams(), elements=60).natural_frequencies_hz
    cracked = FiniteElementModel(
        WheelsetParams(), elements=60, stiffness_loss=[(0.9, 1.1, 0.5)]
    ).natural_frequencies_hz
    assert truth(fe)[:2] == pytest.approx(list(intact[:2]), rel=1e-12)
    from wheelset_monitor.model.exact import ExactBeamModel

    exact = ExactBeamModel(WheelsetParams()).natural_frequencies_hz(300.0)
    np.testing.assert_allclose(truth(fe)[:2], exact, rtol=0, atol=1e-4)  # 60 elements: 1e-5
    assert truth(loss)[:2] == pytest.approx(list(cracked[:2]), rel=1e-12)
    assert truth(loss)[0] < 0.99 * truth(fe)[0]
