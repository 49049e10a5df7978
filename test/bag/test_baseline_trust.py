"""Baselines that would hide a shift are refused with the reason (issue 20): another
wheelset's report (both ids named; ``--baseline-any-wheelset`` accepts it), a report whose mode
had no verdict (STALE), a sigma of 1000 Hz or 1e300, a compensated baseline with a covariance
of 1e300. The same baseline that is honest flags the 0.53 % shift of bags/shifted as ERROR.
Real command line on the repository's bags; the FRF monitor node refuses the same at startup.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest
from helpers import REPO, assert_clean_error, console_script, run_cli

BAGS = REPO / "bags"


@pytest.fixture(scope="module")
def commissioning(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("trust_baseline")
    proc = run_cli("replay", BAGS / "commissioning", "-o", d / "r", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    doc: dict[str, Any] = json.loads((d / "r" / "report.json").read_text())
    return doc


def _write(tmp_path: Path, doc: dict[str, Any], name: str = "baseline.json") -> Path:
    p = tmp_path / name
    p.write_text(json.dumps(doc), encoding="utf-8")
    return p


def _replay_shifted(
    tmp_path: Path, baseline: Path, *extra: str
) -> subprocess.CompletedProcess[str]:
    return run_cli(
        "replay", BAGS / "shifted", "-o", tmp_path / "out", "--baseline", baseline,
        "--no-plots", "--quiet", *extra,
    )  # fmt: skip


def test_an_honest_baseline_flags_the_shift(commissioning: dict[str, Any], tmp_path: Path) -> None:
    proc = _replay_shifted(tmp_path, _write(tmp_path, commissioning))
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["modes"][0]["status"] == "ERROR"


def test_another_wheelsets_baseline_is_refused_naming_both_ids(
    commissioning: dict[str, Any], tmp_path: Path
) -> None:
    doc = json.loads(json.dumps(commissioning))
    doc["wheelset"]["id"] = "loco_9-axle_2"
    base = _write(tmp_path, doc)
    proc = _replay_shifted(tmp_path, base)
    assert_clean_error(proc, "'loco_9-axle_2'", "'060EA-axle-1'", "--baseline-any-wheelset")
    assert not (tmp_path / "out" / "report.json").exists()
    proc = _replay_shifted(tmp_path, base, "--baseline-any-wheelset")
    assert proc.returncode == 0, proc.stderr
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert rep["modes"][0]["status"] == "ERROR"


def test_a_report_whose_mode_had_no_verdict_is_refused(
    commissioning: dict[str, Any], tmp_path: Path
) -> None:
    doc = json.loads(json.dumps(commissioning))
    doc["modes"][1]["status"] = "STALE"
    doc["modes"][1]["reason"] = "coherence 0.31 < 0.50"
    proc = _replay_shifted(tmp_path, _write(tmp_path, doc))
    assert_clean_error(proc, "mode_2 had no verdict", "coherence 0.31 < 0.50")
    for m in doc["modes"]:  # a hand-written baseline (name, frequency, sigma) is judged
        m.pop("status")
        m.pop("reason", None)
    proc = _replay_shifted(tmp_path, _write(tmp_path, doc))
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("sigma", [1000.0, 1e300, 1.3])
def test_a_baseline_sigma_that_hides_every_shift_is_refused(
    sigma: float, commissioning: dict[str, Any], tmp_path: Path
) -> None:
    doc = json.loads(json.dumps(commissioning))
    doc["modes"][0]["sigma_hz"] = sigma
    proc = _replay_shifted(tmp_path, _write(tmp_path, doc))
    assert_clean_error(proc, "mode_1", "too uncertain", "1.43 %")


def test_a_sigma_just_inside_the_limit_is_judged(
    commissioning: dict[str, Any], tmp_path: Path
) -> None:
    doc = json.loads(json.dumps(commissioning))
    doc["modes"][0]["sigma_hz"] = 1.2  # 1.34 % of 89.5 Hz: kept, and the shift is then OK
    proc = _replay_shifted(tmp_path, _write(tmp_path, doc))
    assert proc.returncode == 0, proc.stderr


def test_parameter_baseline_sigma_of_1e300_is_refused(tmp_path: Path) -> None:
    proc = run_cli(
        "replay", BAGS / "shifted", "-o", tmp_path / "out", "--no-plots", "--quiet",
        "--set", "monitor.baseline_hz=[89.53, 191.33]",
        "--set", "monitor.baseline_sigma_hz=[1.0e+300, 0.01]",
    )  # fmt: skip
    assert_clean_error(proc, "mode_1", "too uncertain")


@pytest.fixture(scope="module")
def compensated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("trust_compensated")
    for name, temp, seed in (("c1", "-10", "1"), ("c2", "30", "2")):
        proc = run_cli("synth", "-o", d / name, "--duration", "30", "--temperature", temp,
                       "--seed", seed, "--namespace", "axle_1")  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        proc = run_cli("replay", d / name, "-o", d / f"r_{name}", "--no-plots", "--quiet")
        assert proc.returncode == 0, proc.stderr
    base = d / "base.json"
    proc = run_cli(
        "baseline", d / "r_c1" / "report.json", d / "r_c2" / "report.json", "-o", base,
        "--no-plot",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc: dict[str, Any] = json.loads(base.read_text())
    return doc


@pytest.mark.parametrize("quantity", ["mode_1", "ratio"])
def test_a_compensated_baseline_with_covariance_1e300_is_refused(
    quantity: str, compensated: dict[str, Any], tmp_path: Path
) -> None:
    proc = _replay_shifted(tmp_path, _write(tmp_path, compensated))
    assert proc.returncode == 0, proc.stderr  # the file as written is judged
    doc = json.loads(json.dumps(compensated))
    q = doc["quantities"][quantity]
    k = len(q["terms"])
    q["covariance"] = [[1e300 if i == j else 0.0 for j in range(k)] for i in range(k)]
    proc = _replay_shifted(tmp_path, _write(tmp_path, doc, "huge.json"))
    assert_clean_error(proc, quantity, "too uncertain")


def test_the_node_refuses_another_wheelsets_baseline(
    commissioning: dict[str, Any], tmp_path: Path
) -> None:
    doc = json.loads(json.dumps(commissioning))
    doc["wheelset"]["id"] = "loco_9-axle_2"
    base = _write(tmp_path, doc)
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.run(
        [*console_script("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node"),
         "--ros-args", "-p", f"monitor.baseline_report:={base}"],
        capture_output=True, text=True, timeout=60, env=env, check=False,
    )  # fmt: skip
    assert_clean_error(proc, "'loco_9-axle_2'", "'060EA-axle-1'", "monitor.baseline_wheelset")
