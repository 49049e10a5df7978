"""The inverse finds cracks it was not tuned on: positions and depths drawn at random, the FE
reference (30 elements, off the diagnosis's grid and mesh) as data, noise at the measured
sigma; no_change on healthy runs; not_a_crack and undetermined where they belong."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pytest
from numpy.typing import NDArray

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.diagnosis import ModeShift, ShiftTable, diagnose, shift_table
from wheelset_monitor.model.crack import CrackedFiniteElementModel
from wheelset_monitor.model.fe import FiniteElementModel

WS = WheelsetParams()
#: Standard uncertainty [%] of each mode's shift: a 60 s FRF run at rest against a baseline
#: of the same kind (sigma_hz 0.017 / 0.019 Hz at 87.4 / 177.9 Hz, times sqrt 2; the bench
#: bench/study_pod.py measures it per configuration).
SIGMA = np.array([0.028, 0.015])


@pytest.fixture(scope="module")
def table() -> ShiftTable:
    return shift_table(WS)


def shifts(values: Sequence[float] | NDArray[np.float64],
           sigma: Sequence[float] | NDArray[np.float64] = SIGMA) -> list[ModeShift]:  # fmt: skip
    return [ModeShift(f"mode_{k + 1}", float(values[k]), float(sigma[k])) for k in range(2)]


def test_random_cracks_are_found_with_their_intervals(table: ShiftTable) -> None:
    rng = np.random.default_rng(20261224)
    f0 = FiniteElementModel(WS, elements=30).natural_frequencies_hz[:2]
    a, length = WS.wheel_position, WS.axle_length
    n, hits, verdicts, mirrors = 24, 0, [], 0
    misses = []
    for _ in range(n):
        x = float(rng.uniform(a + 0.03, length - a - 0.03))
        d = float(rng.uniform(0.08, 0.3))
        f = CrackedFiniteElementModel(WS, elements=30, cracks=[(x, d)]).natural_frequencies_hz
        obs = 100 * (f[:2] / f0 - 1) + rng.normal(0.0, SIGMA)
        diag = diagnose(shifts(obs), table)
        verdicts.append(diag.verdict)
        mirrors += diag.ambiguity == "mirror"
        found = any(
            c.position_interval_m[0] - 0.01 <= x <= c.position_interval_m[1] + 0.01
            and c.depth_interval[0] - 0.005 <= d <= c.depth_interval[1] + 0.005
            and c.probability >= 0.2
            for c in diag.candidates
        )
        hits += found
        if not found:
            misses.append((round(x, 3), round(d, 3), [c.as_dict() for c in diag.candidates]))
    assert verdicts.count("crack") == n, verdicts
    # 90 % intervals in position and depth: the truth is inside a candidate's in most draws
    assert hits >= 0.8 * n, (hits, misses)
    assert mirrors >= 1  # and the two sides' ambiguity is said, not hidden


def test_healthy_runs_say_no_change(table: ShiftTable) -> None:
    rng = np.random.default_rng(7)
    verdicts = [diagnose(shifts(rng.normal(0.0, SIGMA)), table).verdict for _ in range(300)]
    assert verdicts.count("no_change") == 300
    diag = diagnose(shifts(rng.normal(0.0, SIGMA)), table)
    d = np.array(diag.detectable_depths, float)
    # a 60 s run flags 0.06-0.1 D between the wheels, nothing at the journals
    assert 0.04 < np.nanmin(d) < 0.12
    assert not np.isfinite(d[0])
    assert diag.as_dict()["candidates"] == []


def test_a_rising_mode_or_an_impossible_ratio_is_not_a_crack(table: ShiftTable) -> None:
    up = diagnose(shifts([+0.5, -0.02]), table)
    assert up.verdict == "not_a_crack"
    assert "rose" in up.reason
    # mode_2 falls 3 % while mode_1 stays: no single crack does that (ratio beyond ~5)
    ratio = diagnose(shifts([-0.05, -3.0]), table)
    assert ratio.verdict == "not_a_crack"
    assert ratio.misfit_sigma is not None
    assert ratio.misfit_sigma > 3.0


def test_missing_mode_or_spread_out_evidence_is_undetermined(table: ShiftTable) -> None:
    gone = diagnose([ModeShift("mode_1", -0.8, 0.02), ModeShift("mode_2", None, None)], table)
    assert gone.verdict == "undetermined"
    assert "mode_2" in gone.reason
    # a barely significant drop of mode_1 with a very uncertain mode_2: anywhere
    vague = diagnose(shifts([-0.25, -0.3], sigma=[0.05, 0.5]), table)
    assert vague.verdict == "undetermined", vague.reason


def test_mid_span_crack_is_located_without_a_mirror(table: ShiftTable) -> None:
    f0 = FiniteElementModel(WS, elements=30).natural_frequencies_hz[:2]
    f = CrackedFiniteElementModel(WS, elements=30, cracks=[(1.06, 0.2)]).natural_frequencies_hz
    diag = diagnose(shifts(100 * (f[:2] / f0 - 1)), table)
    assert diag.verdict == "crack"
    assert diag.ambiguity is None
    best = diag.candidates[0]
    assert best.region == "mid-span"
    assert best.probability > 0.9
    lo, hi = best.position_interval_m
    assert lo <= 1.06 <= hi
    assert best.depth_interval[0] <= 0.2 <= best.depth_interval[1]
    doc = diag.as_dict()
    assert set(doc) >= {"verdict", "reason", "candidates", "detectable_depth_ratio"}
    c = doc["candidates"][0]
    assert set(c) >= {"position_m", "position_interval_m", "depth_ratio", "depth_interval",
                      "probability"}  # fmt: skip
    assert "inspect" in doc["reason"]
    assert math.isclose(sum(x["probability"] for x in doc["candidates"]), 1.0, abs_tol=0.02)


def test_a_held_warn_is_never_no_change(table: ShiftTable) -> None:
    # the detector holds WARN by hysteresis while the last shift is just under its rule
    held = [ModeShift("mode_1", -0.19, 0.028, flagged=True), ModeShift("mode_2", -0.03, 0.015)]
    assert diagnose(held, table).verdict == "crack"
    fresh = [ModeShift("mode_1", -0.19, 0.028), ModeShift("mode_2", -0.03, 0.015)]
    assert diagnose(fresh, table).verdict == "no_change"
