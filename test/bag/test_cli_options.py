"""Options of ``synth`` and ``replay`` and the demo, through the real command line, by value.

Each test compares numbers: what an option should change (or leave alone) against what the
same command without it gives, or against the simulation in this process.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from helpers import REPO, run_cli

from wheelset_monitor.bag.io import BagReader
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model import AssumedModesModel, SimulationSpec, simulate

FN = [float(f) for f in AssumedModesModel(WheelsetParams()).natural_frequencies_hz[:2]]
GATES_OFF = ("tracker.min_averages=1", "tracker.max_chi2=1e300", "tracker.sigma_floor_factor=0")
GATES_OFF_ARGS = tuple(a for kv in GATES_OFF for a in ("--set", kv))


def _synth(path: Path, *args: Any) -> dict[str, Any]:
    proc = run_cli("synth", "-o", path, *args)
    assert proc.returncode == 0, proc.stderr
    doc = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return dict(json.loads(doc["custom_data"]["wheelset_monitor.synth"]))


def _rows(bag: Path, topic: str) -> np.ndarray:
    with BagReader(bag) as reader:
        # Batch layout: rows of (t, left, right).
        return np.concatenate(
            [np.asarray(m.data).reshape(-1, 3) for _, _, m in reader.messages([topic])]
        )


# --- synth --------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("spec", "expected"),
    [
        ("mode_1=-0.45Hz", [FN[0] - 0.45, FN[1]]),
        ("mode_2=+1.2Hz", [FN[0], FN[1] + 1.2]),
        ("mode_2=-0.5%", [FN[0], FN[1] * 0.995]),
    ],
)
def test_synth_shift_in_hz_and_percent(tmp_path: Path, spec: str, expected: list[float]) -> None:
    meta = _synth(tmp_path / "bag", "--duration", 0.1, "--shift", spec)
    np.testing.assert_allclose(meta["natural_frequencies_hz"], expected, rtol=0, atol=1e-9)


def test_synth_snr_none_is_noise_free_and_20db_is_a_tenth(tmp_path: Path) -> None:
    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    _synth(clean, "--duration", 2, "--seed", 4, "--snr", "none")
    _synth(noisy, "--duration", 2, "--seed", 4, "--snr", 20)
    a0 = _rows(clean, "/acceleration/batch")
    a1 = _rows(noisy, "/acceleration/batch")
    # The same forces; the clean bag's accelerations are the simulation without noise, exactly.
    np.testing.assert_array_equal(
        _rows(clean, "/contact_force/batch"), _rows(noisy, "/contact_force/batch")
    )
    run = simulate(
        AssumedModesModel(WheelsetParams()),
        SimulationSpec(duration_s=2.0, seed=4, snr_db=None, start_time_s=100.0),
        kinematics=False,
    )
    np.testing.assert_allclose(a0[:, 1:], run.accelerations, rtol=0, atol=1e-12)
    # 20 dB: noise rms / signal rms = 0.1 per channel.
    ratio = np.sqrt(
        np.mean((a1[:, 1:] - a0[:, 1:]) ** 2, axis=0) / np.mean(a0[:, 1:] ** 2, axis=0)
    )
    np.testing.assert_allclose(ratio, 0.1, rtol=0.02)


def test_synth_start_time_sets_the_stamps(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    _synth(bag, "--duration", 1, "--start-time", 12.5, "--rate", 1000)
    t = _rows(bag, "/contact_force/batch")[:, 0]
    assert t.size == 1000
    assert t[0] == 12.5
    np.testing.assert_allclose(np.diff(t), 1e-3, rtol=0, atol=1e-12)
    with BagReader(bag) as reader:
        assert reader.start_ns == pytest.approx(12.5e9 + 199e6, abs=2e6)  # first batch's end


# --- replay --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def namespaced(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("ns")
    bag = tmp / "bag"
    _synth(bag, "--duration", 12, "--seed", 8, "--namespace", "ns_a")
    return tmp, bag


def _replay(bag: Path, out: Path, *args: Any) -> tuple[dict[str, Any], Any]:
    proc = run_cli("replay", bag, "-o", out, "--no-plots", *GATES_OFF_ARGS, *args)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    return dict(json.loads((out / "report.json").read_text())), proc


def test_replay_namespace_topic_quiet_progress(namespaced: tuple[Path, Path]) -> None:
    tmp, bag = namespaced
    by_ns, p1 = _replay(bag, tmp / "a", "--namespace", "ns_a")
    by_topic, p2 = _replay(
        bag,
        tmp / "b",
        "--topic",
        "force_batch=/ns_a/contact_force/batch",
        "--topic",
        "accel_batch=/ns_a/acceleration/batch",
        "--quiet",
        "--progress",
    )
    assert by_ns["input"]["topics"] == {
        "force_batch": "/ns_a/contact_force/batch",
        "accel_batch": "/ns_a/acceleration/batch",
    }
    assert by_topic["input"]["topics"] == by_ns["input"]["topics"]
    assert by_ns["input"]["samples"] == by_topic["input"]["samples"] == 24000
    # Same data, same numbers.
    assert by_ns["modes"] == by_topic["modes"]
    assert by_ns["deflection"] == by_topic["deflection"]
    # --quiet: nothing on stdout; without it, the summary (status and both modes, with values).
    assert p2.stdout == ""
    assert p1.stdout.splitlines()[0] == f"status {by_ns['status']} (method frf)"
    for m in by_ns["modes"]:
        assert f"{m['name']}: {m['frequency_hz']:9.4f} Hz" in p1.stdout
    # --progress: the bar ends at 100 % (not a TTY here: off without the option).
    assert "100.0 %" in p2.stderr.splitlines()[-1] or "100.0 %" in p2.stderr
    assert "replay [" not in p1.stderr


def test_replay_namespace_that_is_not_in_the_bag(namespaced: tuple[Path, Path]) -> None:
    tmp, bag = namespaced
    proc = run_cli("replay", bag, "-o", tmp / "c", "--namespace", "ns_b")
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, proc.stderr
    assert "ns_b" in lines[0], proc.stderr


def test_per_sample_mcap_replays_as_the_batch_bag(tmp_path: Path) -> None:
    batch, per = tmp_path / "batch", tmp_path / "per"
    _synth(batch, "--duration", 10, "--seed", 6)
    _synth(per, "--duration", 10, "--seed", 6, "--format", "per-sample", "--storage", "mcap")
    with BagReader(per) as reader:
        topics = set(reader.topics)
    assert next(per.glob("*.mcap")).is_file()
    assert {"/contact_force/left", "/acceleration/right"} <= topics
    a, _ = _replay(batch, tmp_path / "ra")
    b, _ = _replay(per, tmp_path / "rb")
    assert b["input"]["format"] == {"force": "per-sample", "accel": "per-sample"}
    assert b["input"]["samples"] == a["input"]["samples"] == 20000
    for ma, mb in zip(a["modes"], b["modes"], strict=True):
        for key in ("frequency_hz", "sigma_hz", "damping_ratio"):
            assert mb[key] == pytest.approx(ma[key], rel=1e-9), (ma["name"], key)
    for wheel, d in a["deflection"].items():
        assert b["deflection"][wheel]["rms_m"] == pytest.approx(d["rms_m"], rel=1e-9)


# --- the demo ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any]:
    import subprocess
    import sys

    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run(
        [sys.executable, "-m", "wheelset_monitor.cli.demo", "--no-live", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=REPO,
        check=False,
    )
    return out, proc


def test_demo_no_live_tells_the_story(demo: tuple[Path, Any]) -> None:
    out, proc = demo
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    reports = {
        run: json.loads((out / run / "report.json").read_text())
        for run in ("commissioning", "later", "shifted")
    }
    modes = {run: {m["name"]: m for m in r["modes"]} for run, r in reports.items()}
    # Commissioning against the model: OK (the bags are the paper's model).
    assert reports["commissioning"]["status"] == "OK"
    assert {m["baseline_source"] for m in modes["commissioning"].values()} == {"model"}
    com = modes["commissioning"]
    for k, name in enumerate(("mode_1", "mode_2")):
        # Within 3 sigma of the simulated frequencies (89.534 / 191.331 Hz).
        assert abs(com[name]["frequency_hz"] - FN[k]) < 3 * com[name]["sigma_hz"] + 1e-3
    # The later run against the commissioning report: OK, shifts within 3 combined sigma.
    assert reports["later"]["status"] == "OK"
    for name, m in modes["later"].items():
        assert m["baseline_source"] == "report"
        assert m["baseline_hz"] == com[name]["frequency_hz"]
        sig = math.hypot(m["sigma_hz"], com[name]["sigma_hz"])
        assert abs(m["shift_hz"]) < 3 * sig
    # The shifted run: mode_1 0.5 % lower, flagged ERROR; mode_2 OK.
    assert reports["shifted"]["status"] == "ERROR"
    s1, s2 = modes["shifted"]["mode_1"], modes["shifted"]["mode_2"]
    assert (s1["status"], s2["status"]) == ("ERROR", "OK")
    sig1 = math.hypot(s1["sigma_hz"], com["mode_1"]["sigma_hz"])
    # The bag's truth is -0.5 % of 89.534 = -0.448 Hz; the commissioning error adds to it.
    assert abs(s1["shift_hz"] - (-0.005 * FN[0] + FN[0] - com["mode_1"]["frequency_hz"])) < (
        3 * sig1
    )
    # The summary table prints the same numbers.
    assert f"{s1['frequency_hz']:11.4f}" in proc.stdout
    assert (out / "receptance.png").stat().st_size > 10_000
    for run in reports:
        for png in ("frf.png", "modes.png", "deflection.png"):
            assert (out / run / png).stat().st_size > 10_000


def test_python_dash_m_runs_the_command_line_without_warnings() -> None:
    """``python -m wheelset_monitor VERB`` is the command line (warnings as errors)."""
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-W", "error", "-m", "wheelset_monitor", "model", "--json"],
        capture_output=True, text=True, cwd=REPO, timeout=120, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    fn = json.loads(proc.stdout)["natural_frequencies_hz"]
    assert fn[:2] == [round(f, 4) for f in FN]  # the JSON carries 4 decimals
