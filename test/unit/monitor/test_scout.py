"""Scout fits (monitor.scout): the choice among a fit's starts and the band it places, decided as
the fully converged fits decide.

The generic parts on hand-made fits (ties converged again, a failed choice converged again, the
band check at the edges of a line); then the claim the margins rest on, against today's full
whirl-pair fits (monitor.whirl): a scout stops within a small fraction of REACH_SIGMA of the
converged result and its chi-square within a small fraction of TIE_RELATIVE, on simulated
runs of the turning wheelset (every start of both modes, resolved and broadened pairs).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.fitkit import coarse_peak
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.pair_fit import fit_pair
from wheelset_monitor.monitor.pairs import ModelPairs, PairShape
from wheelset_monitor.monitor.scout import (
    REACH_SIGMA,
    SCOUT_TOLERANCES,
    TIE_RELATIVE,
    pick,
    settled,
)
from wheelset_monitor.monitor.tracker import ModePrior, ResonanceTracker


@dataclass(frozen=True)
class _Fit:
    ok: bool
    chi2: float
    full: bool = False


def test_pick_takes_the_smallest_clear_chi2_without_converging() -> None:
    fits = [_Fit(True, 1.3), _Fit(True, 1.0), _Fit(False, 0.5), _Fit(True, 1.2)]
    calls: list[int] = []

    def refine(i: int) -> _Fit:
        calls.append(i)
        return _Fit(fits[i].ok, fits[i].chi2, True)

    assert pick(fits, refine) == 1
    assert calls == [1]  # only the winner is converged; a failed fit's chi2 does not count


def test_pick_converges_ties_and_decides_on_the_converged() -> None:
    c = 1.0
    fits = [_Fit(True, c * (1 + 0.5 * TIE_RELATIVE)), _Fit(True, c), _Fit(True, 2.0)]
    converged = {0: _Fit(True, 0.99, True), 1: _Fit(True, 0.995, True)}
    calls: list[int] = []

    def refine(i: int) -> _Fit:
        calls.append(i)
        return converged[i]

    assert pick(fits, refine) == 0  # the tie went the other way once converged
    assert sorted(calls) == [0, 1]  # the clear loser was not converged
    assert fits[0].full
    assert fits[1].full
    assert not fits[2].full


def test_pick_converges_everything_when_no_scout_is_good() -> None:
    fits = [_Fit(False, 1.0), _Fit(False, 2.0), _Fit(False, 3.0)]
    full = [_Fit(False, 1.0, True), _Fit(True, 2.0, True), _Fit(False, 3.0, True)]
    assert pick(fits, lambda i: full[i]) == 1
    assert all(f.full for f in fits)
    none = [_Fit(False, 1.0)]
    assert pick(none, lambda i: _Fit(False, 1.0, True)) is None


def test_settled_is_false_where_a_band_edge_moves_a_line() -> None:
    f = np.arange(0, 400) * 0.25

    def lines(c: float) -> tuple[np.ndarray]:
        return (np.flatnonzero((f >= c - 5.0) & (f <= c + 5.0)),)

    assert settled(lines, 90.1, 0.01)  # edges at 85.1 / 95.1: 0.1 Hz from a line
    assert not settled(lines, 90.0, 0.01)  # edges on the lines
    assert not settled(lines, 90.0 + 0.005, 0.01)
    assert not settled(lines, math.nan, 0.01)
    assert not settled(lines, 90.1, math.inf)


WS, MP = WheelsetParams(), ModelParams()
MODEL = build_model(WS, MP)
FN = MODEL.natural_frequencies_hz[:2]
PRIORS = [ModePrior(f"mode_{i + 1}", float(FN[i]), 0.02) for i in range(2)]
PAIRS = ModelPairs(WS, MP, 2)
CFG = FrfConfig(2000.0, averaging="linear")


@pytest.mark.parametrize(("vk", "seed"), [(60, 11), (100, 12), (140, 13)])
def test_a_scout_stops_well_within_the_margins_of_the_full_fit(vk: int, seed: int) -> None:
    """Every start of both modes (the bands the tracker fits from the peak): the scout's
    whirls within REACH_SIGMA / 5 of the fully converged fit's (in the at-rest sigma), its
    chi-square within TIE_RELATIVE / 10, never failed where the full fit is good."""
    run = simulate(
        MODEL, SimulationSpec(seed=seed, speed_mps=kmh(vk), duration_s=30.0), kinematics=False
    )
    est = FrfEstimator(CFG)
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    assert e is not None
    tr = ResonanceTracker(PRIORS, nperseg=CFG.nperseg, sample_rate_hz=CFG.sample_rate_hz)
    compared = 0
    for prior, pair in zip(PRIORS, PAIRS(kmh(vk)), strict=True):
        shape = PairShape.choose(prior, pair)
        peak = coarse_peak(e, shape.centre_prior_hz(prior), tr.config)
        assert peak is not None
        for c in shape.starts(peak):
            args = (e, prior.name, c, prior.damping_ratio, shape, tr.config, tr.window_factor,
                    False, tr.kernel)  # fmt: skip
            full = fit_pair(*args)
            scout = fit_pair(*args, tols=SCOUT_TOLERANCES)
            # Never a failed scout where the full fit is good (pick does not converge those);
            # the other way round (a scout just short of the bound the full fit hits) is caught
            # by converging the winner.
            assert scout.ok or not full.ok, (scout.message, full.message)
            if not (full.ok and scout.ok):
                continue
            compared += 1
            for k in ("backward_hz", "forward_hz"):
                d = abs(getattr(scout, k) - getattr(full, k)) / full.sigma_hz
                assert d <= REACH_SIGMA / 5, (vk, prior.name, c, k, d)
            assert abs(scout.chi2 - full.chi2) <= TIE_RELATIVE / 10 * full.chi2
    assert compared >= 4
