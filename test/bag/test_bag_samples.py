"""The committed sample bags (bags/): reproducible from their command, and their story."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from helpers import REPO, run_cli

from wheelset_monitor.bag.io import BagReader

BAGS = REPO / "bags"


def _arrays(path: Path) -> dict[str, np.ndarray]:
    out: dict[str, list[np.ndarray]] = {}
    with BagReader(path) as bag:
        for topic, _, msg in bag.messages():
            out.setdefault(topic, []).append(np.asarray(msg.data).reshape(-1, 3))
    return {t: np.concatenate(v) for t, v in out.items()}


def test_committed_bag_is_reproduced_by_its_command(tmp_path: Path) -> None:
    readme = (BAGS / "README.md").read_text()
    line = next(ln for ln in readme.splitlines() if ln.startswith("| `later`"))
    command = line.split("`wheelset-monitor ")[1].split("`")[0].split()
    assert command[0] == "synth"
    out = tmp_path / "later"
    command[command.index("-o") + 1] = str(out)
    proc = run_cli(*command)
    assert proc.returncode == 0, proc.stderr
    want, got = _arrays(BAGS / "later"), _arrays(out)
    assert set(want) == {"/axle_1/contact_force/batch", "/axle_1/acceleration/batch"}
    assert set(got) == set(want)
    for topic in want:
        assert want[topic].shape == (72000, 3)
        # Equal to rounding: BLAS/FFT kernels differ by processor (seen: 1.8e-16 relative).
        scale = float(np.max(np.abs(want[topic][:, 1:])))
        np.testing.assert_array_equal(got[topic][:, 0], want[topic][:, 0])
        np.testing.assert_allclose(got[topic], want[topic], rtol=0, atol=1e-13 * scale)


def test_story_of_the_sample_bags(tmp_path: Path) -> None:
    """Commissioning -> later healthy run (OK) -> shifted run (mode_1 flagged)."""
    reports = {}
    for name in ("commissioning", "later", "shifted"):
        args = (
            []
            if name == "commissioning"
            else ["--baseline", tmp_path / "commissioning" / "report.json"]
        )
        proc = run_cli("replay", BAGS / name, "-o", tmp_path / name, "--no-plots", *args)
        assert proc.returncode == 0, proc.stderr
        reports[name] = json.loads((tmp_path / name / "report.json").read_text())
    ref = {m["name"]: m["frequency_hz"] for m in reports["commissioning"]["modes"]}
    for name in ("later", "shifted"):
        for m in reports[name]["modes"]:
            assert m["baseline_source"] == "report"
            assert m["baseline_hz"] == pytest.approx(ref[m["name"]], rel=1e-12)
    assert reports["commissioning"]["status"] == "OK"
    assert [m["status"] for m in reports["later"]["modes"]] == ["OK", "OK"]
    m1, m2 = reports["shifted"]["modes"]
    assert m1["status"] in ("WARN", "ERROR")
    assert m1["shift_percent"] == pytest.approx(-0.5, abs=0.15)  # the simulated shift
    assert m2["status"] == "OK"
