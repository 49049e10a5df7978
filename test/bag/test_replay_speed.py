"""``replay`` of a bag of the turning wheelset: the whirl pairs in report.json, and a verdict
against a commissioning run at rest (issue 14)."""

from __future__ import annotations

import json
from typing import Any

import pytest

from wheelset_monitor import cli

V = 100 / 3.6  # m/s


@pytest.fixture(scope="module")
def reports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    d = tmp_path_factory.mktemp("speed")
    out = {}
    # At rest: a 'vehicle/twist' topic that says 0 m/s (not a bag without one).
    for name, extra in (("rest", ["--speed", "0"]), ("speed", ["--speed", f"{V}"])):
        bag = d / f"{name}.bag"
        argv = ["synth", "-o", str(bag), "--duration", "36", "--seed", str(len(name)), *extra]
        assert cli.main(argv) == 0
        base = ["--baseline", str(d / "rest" / "report.json")] if name == "speed" else []
        argv = ["replay", str(bag), "-o", str(d / name), "--no-plots", "--quiet", *base]
        assert cli.main(argv) == 0
        out[name] = json.loads((d / name / "report.json").read_text())
    return out


def test_report_carries_the_pairs(reports: dict[str, dict[str, Any]]) -> None:
    truth = (89.534, 191.331)  # the 4-DOF model at rest
    for mode, f0, tol in zip(reports["speed"]["modes"], truth, (0.1, 0.2), strict=True):
        assert mode["speed_mps"] == pytest.approx(V)
        assert mode["backward_hz"] < mode["frequency_hz"] < mode["forward_hz"]
        assert mode["frequency_hz"] == pytest.approx(f0, abs=tol)
        assert mode["whirl_fit"] in ("pair", "broadened")
    m1, m2 = reports["speed"]["modes"]
    assert m1["whirl_fit"] == "pair"  # split 5.05 Hz > 3.6 Hz bandwidth at 100 km/h
    assert m2["whirl_fit"] == "broadened"  # 5.2 Hz < 7.7 Hz


def test_at_speed_against_commissioning_at_rest_is_ok(reports: dict[str, dict[str, Any]]) -> None:
    rep = reports["speed"]
    assert rep["status"] == "OK", rep["modes"]
    for mode in rep["modes"]:
        assert mode["baseline_source"] == "report"
        assert abs(mode["shift_percent"]) < 0.1


def test_at_rest_report_has_no_pair(reports: dict[str, dict[str, Any]]) -> None:
    """The zero speed was read (the twist topic counted, the mean speed a condition of each
    mode) and gives the fit at rest: no pair, no whirl fit."""
    speed = reports["rest"]["input"]["conditions"]["speed"]
    assert speed["messages"] > 0, speed
    for mode in reports["rest"]["modes"]:
        assert mode["speed_mps"] == 0.0
        for key in ("backward_hz", "forward_hz", "whirl_fit"):
            assert key not in mode, (key, mode)
