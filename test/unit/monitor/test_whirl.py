"""The whirl-pair fit (monitor.whirl) on FRF estimates of the simulated turning wheelset.

60 s at 2 kHz, 20 dB, the default forces (as the tracker's tests); truth: the simulated modes'
at-rest frequencies (``SimulatedRun.natural_frequencies_hz``) and whirls (``whirl_hz``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from whirl_world import FN, MP, PRIORS, ROTOR, WS, frf_estimate, frf_tracker, run_at

from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.monitor.pairs import WhirlEstimate, WhirlPrior, whirl_priors
from wheelset_monitor.monitor.rows import whirl_report, whirl_values
from wheelset_monitor.monitor.tracker import fit_mode
from wheelset_monitor.monitor.whirl import WhirlTracker, fit_whirl_pair

_tracker = frf_tracker


def _estimate(speed_kmh: float, seed: int, scale: dict[int, float] | None = None, snr=20.0):
    run = run_at(speed_kmh, seed, mode_scale=scale, snr_db=snr)
    return run, frf_estimate(run)


@pytest.fixture(scope="module")
def speeds_runs():
    """One seed at each of 20, 60, 100 and 160 km/h: (speed, run, at-speed estimates); many
    seeds in bench/bench_rotor.py."""
    out = []
    wt = WhirlTracker(_tracker(), WS, MP)
    for vk in (20, 60, 100, 160):
        run, e = _estimate(vk, 100 * vk)
        out.append((vk, run, wt.update(e, kmh(vk))))
    return out


def test_at_rest_equivalent_within_the_issue_tolerances(speeds_runs) -> None:
    """Issue 14: within 0.1 Hz (mode_1) and 0.2 Hz (mode_2) of the truth at every speed; and
    within 4 of its own sigma (the sigma is honest: bench/bench_rotor.py has the scatter)."""
    for vk, run, ests in speeds_runs:
        for k, (e, tol) in enumerate(zip(ests, (0.1, 0.2), strict=True)):
            assert isinstance(e, WhirlEstimate)
            assert e.ok, (vk, e.message)
            err = e.frequency_hz - run.natural_frequencies_hz[k]
            assert abs(err) < tol, (vk, k, err)
            assert abs(err) < 4 * e.sigma_hz, (vk, k, err, e.sigma_hz)
            assert e.chi2 < 2.0
            b, f = run.whirl_hz[k]
            assert e.backward_hz == pytest.approx(b, abs=max(tol, 5 * e.sigma_hz))
            assert e.forward_hz == pytest.approx(f, abs=max(tol, 5 * e.sigma_hz))


def test_pair_resolved_where_the_split_exceeds_the_bandwidth(speeds_runs) -> None:
    for vk, _, ests in speeds_runs:
        for e, p in zip(ests, whirl_priors(ROTOR, kmh(vk)), strict=True):
            bw = 2 * 0.02 * e.frequency_hz
            assert e.resolved == (p.split_hz >= bw), (vk, e.name, p.split_hz, bw)
            vals = whirl_values(e)
            assert vals["whirl_fit"] == ("pair" if e.resolved else "broadened")
            assert whirl_report(e)["backward_hz"] == pytest.approx(e.backward_hz)
            assert math.isnan(e.sigma_split_hz) != e.resolved


def test_a_single_pole_does_not_fit_the_pair_at_80_kmh() -> None:
    """The symptom of issue 14: one pole per mode, at 80 km/h, is rejected (chi2) or off."""
    run, e = _estimate(80, 7)
    single = fit_mode(e, PRIORS[0])
    pair = fit_whirl_pair(e, PRIORS[0], whirl_priors(ROTOR, kmh(80))[0])
    truth = run.natural_frequencies_hz[0]
    assert not single.ok or abs(single.frequency_hz - truth) > 0.3
    assert pair.ok
    assert abs(pair.frequency_hz - truth) < 0.1


def test_no_speed_is_the_tracker_unchanged() -> None:
    _, e = _estimate(0, 3)
    wt = WhirlTracker(_tracker(), WS, MP)
    plain = _tracker().update(e)
    for speed in (None, 0.0, math.nan):
        assert wt.update(e, speed) == plain
    assert whirl_values(plain[0]) == {}
    assert whirl_report(plain[0]) == {}


def test_a_one_percent_drop_at_speed_is_seen_at_rest_equivalent() -> None:
    _, e = _estimate(120, 11, scale={1: 0.99})
    ests = WhirlTracker(_tracker(), WS, MP).update(e, kmh(120))
    assert ests[0].frequency_hz == pytest.approx(0.99 * FN[0], abs=0.1)
    assert ests[1].frequency_hz == pytest.approx(FN[1], abs=0.2)


def test_bad_pair_is_named() -> None:
    with pytest.raises(ParameterError, match="whirl prior"):
        WhirlPrior(10.0, 90.0, 92.0, 88.0)
    assert np.isfinite(whirl_priors(ROTOR, 10.0)[0].ratio)
