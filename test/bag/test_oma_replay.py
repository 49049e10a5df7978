"""replay of accelerations-only bags (issue 11): the real command line, real bags."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import run_cli


@pytest.fixture(scope="module")
def bags(tmp_path_factory):  # type: ignore[no-untyped-def]
    d = tmp_path_factory.mktemp("oma")
    out = {}
    for name, extra in (
        # the wheelset turning at the twist's speed (issue 14: at speed each mode is a pair)
        (
            "accel",
            [
                "--no-forces",
                "--speed",
                "37",
                "--speed-profile",
                "0:36,40:38",
                "--wheel-order",
                "9=400",
            ],
        ),
        ("both", []),
    ):
        bag = d / name
        proc = run_cli("synth", "-o", bag, "--duration", "40", "--force-colour", "1:1.5",
                       "--seed", "3", *extra)  # fmt: skip
        assert proc.returncode == 0, proc.stderr
        out[name] = bag
    return d, out


def _replay(d: Path, bag: Path, name: str, *args: str):  # type: ignore[no-untyped-def]
    out = d / f"out_{name}"
    # fits at 20 s of data time (the bags start at 100 s: 104 and 120 s), and the output-only
    # one on all the data at the end: the report's numbers for a fraction of the cost
    period = ("--set", "monitor.update_period_s=20")
    proc = run_cli("replay", bag, "-o", out, "--quiet", *period, *args)
    assert proc.returncode == 0, proc.stderr
    return json.loads((out / "report.json").read_text())


def test_accelerations_only_replay_is_output_only(bags) -> None:  # type: ignore[no-untyped-def]
    """Without force topics replay works (it exited 1 before), names the method in every mode
    and the plot, takes the speed from vehicle/twist; the FRF bag stays FRF."""
    d, b = bags
    rep = _replay(d, b["accel"], "accel")
    assert rep["input"]["format"]["force"] == "none"
    assert rep["input"]["rejected"] == 0
    assert rep["status"] == "OK"
    for m in rep["modes"]:
        assert m["method"] == "output_only"
        assert m["frequency_hz"] is not None
        assert 36.0 <= m["speed_mps"] <= 38.0
    assert (d / "out_accel" / "modes.png").is_file()
    assert (d / "out_accel" / "output_only.png").is_file()
    frf = _replay(d, b["both"], "both")
    assert [m["method"] for m in frf["modes"]] == ["frf", "frf"]
    forced = _replay(d, b["both"], "forced", "--set", "monitor.method=output_only")
    assert [m["method"] for m in forced["modes"]] == ["output_only", "output_only"]


def test_verdict_compares_like_with_like(bags) -> None:  # type: ignore[no-untyped-def]
    """An output-only run against an FRF commissioning report gives no verdict and says why;
    against an output-only report it has one."""
    d, b = bags
    # A baseline must come from a run with verdicts: this 40 s bag fitted at 20 s periods
    # has 22 s averaged at the end, so the commissioning run takes verdicts from 20 s on.
    judged = ("--set", "monitor.min_averaging_s=20")
    frf_report = d / "out_both_judged" / "report.json"
    if not frf_report.exists():
        _replay(d, b["both"], "both_judged", *judged)
    rep = _replay(d, b["accel"], "vs_frf", "--baseline", str(frf_report))
    for m in rep["modes"]:
        assert m["status"] == "STALE"
        assert "like with like" in m["reason"]
    assert rep["status"] == "STALE"
    oo_report = d / "out_forced_judged" / "report.json"
    if not oo_report.exists():
        _replay(d, b["both"], "forced_judged", "--set", "monitor.method=output_only", *judged)
    same = _replay(d, b["accel"], "vs_oo", "--baseline", str(oo_report))
    assert [m["baseline_source"] for m in same["modes"]] == ["report", "report"]
    assert all(m["status"] in ("OK", "WARN", "ERROR") for m in same["modes"])
