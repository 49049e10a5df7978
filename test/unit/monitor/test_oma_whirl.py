"""The output-only method at speed (monitor.oma with the model's whirl pairs, issue 14).

The model's bias is checked on exact output spectra (G = H S_QQ H^H of the turning wheelset's
vertical accelerance at the wheels, the simulation's forces, white sensor noise): no noise, so
the error is the fit model's alone. Then a few noisy simulated runs (60 s, 20 dB), the statuses
and report entries, and a 1 % drop at speed against a commissioning run at another speed. The
Monte Carlo (many seeds per speed, sigma against scatter) is bench/bench_whirl_sigma.py.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import cast

import numpy as np
import pytest
from whirl_world import FN, MODEL, PAIRS, PRIORS, ROTOR, WS
from whirl_world import OMA_CFG as CFG

from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.oma import (
    OutputOnlyPipeline,
    OutputOnlyTracker,
    OutputSpectrum,
    OutputSpectrumEstimator,
    OutputWhirlEstimate,
)
from wheelset_monitor.monitor.oma.mode import akaike_weight, model_average
from wheelset_monitor.monitor.pairs import whirl_priors
from wheelset_monitor.monitor.tracker import Baseline, DetectorConfig, TrackerConfig


def _exact_spectrum(speed_mps: float, n_d: float) -> OutputSpectrum:
    """The output spectral matrix of the simulation's default forces (equal flat densities,
    correlation 0.5) through the turning wheelset, plus white noise 20 dB below the mean
    response; ``n_d`` averages on every line (the weights of a run of that length)."""
    f = np.arange(4, 2001, dtype=np.float64) * 0.25
    h = ROTOR.frf_matrix(f, [WS.left_wheel_x, WS.right_wheel_x], speed_mps, "accelerance")
    s_qq = np.array([[1.0, 0.5], [0.5, 1.0]])
    g = np.einsum("fij,jk,flk->fil", h, s_qq, h.conj())
    g = g + 0.01 * float(np.mean(np.real(np.einsum("fii->f", g)))) * np.eye(2)[None]
    ones = np.ones(f.size)
    return OutputSpectrum(f, g, n_d * ones, ones, n_d, 100, 60.0, 60.0, speed_mps, 0, 0)


@pytest.mark.parametrize("vk", [20, 80, 160])
def test_fit_model_bias_on_exact_spectra(vk: int) -> None:
    """The at-rest equivalent of the exact spectrum is the at-rest frequency: within 0.02 Hz
    (mode_1) and 0.2 Hz (mode_2: -0.14 / -0.155 Hz at 80 / 120 km/h, where its pair is one
    broadened peak of equal residues); the whirls follow; pair where the split exceeds the
    bandwidth. A single peak (no speed) is off by far more than that at speed."""
    spec = _exact_spectrum(kmh(vk), 25.0)  # a 60 s run's weights
    ests = OutputOnlyTracker(PRIORS, CFG, pairs=PAIRS).update(spec)
    for k, (e, pair) in enumerate(zip(ests, whirl_priors(ROTOR, kmh(vk)), strict=True)):
        assert isinstance(e, OutputWhirlEstimate)
        assert e.ok, (vk, e.message)
        err = e.frequency_hz - FN[k]
        assert abs(err) < (0.02 if k == 0 else 0.2), (vk, k, err)
        assert e.chi2 < 0.1  # no noise: the model fits
        assert e.resolved == (pair.split_hz >= 2 * 0.02 * FN[k])
        assert e.backward_hz == pytest.approx(pair.backward_hz, abs=0.2)
        assert e.forward_hz == pytest.approx(pair.forward_hz, abs=0.2)
        assert e.speed_mps == kmh(vk)
    if vk >= 80:
        single = OutputOnlyTracker(PRIORS, CFG).update(spec)[0]
        assert not single.ok or abs(single.frequency_hz - FN[0]) > 0.3


def test_residue_ratio_freed_when_the_data_ask() -> None:
    """mode_2 at 100 km/h (broadened, split 0.68 bandwidths, the data's residue ratio 0.86):
    with a 60 s run's weights r = 1 weighs most (its bias, -0.175 Hz, is half a sigma); with 40
    times more data the free ratio's Akaike weight is nearly 1 and removes the bias."""
    short = OutputOnlyTracker(PRIORS, CFG, pairs=PAIRS).update(_exact_spectrum(kmh(100), 25.0))
    long = OutputOnlyTracker(PRIORS, CFG, pairs=PAIRS).update(_exact_spectrum(kmh(100), 1e3))
    err = short[1].frequency_hz - FN[1]
    assert -0.2 < err < -0.1
    assert abs(err) < 0.6 * short[1].sigma_hz
    assert abs(long[1].frequency_hz - FN[1]) < 0.05 < long[1].sigma_hz
    assert not cast(OutputWhirlEstimate, short[1]).resolved
    assert not cast(OutputWhirlEstimate, long[1]).resolved


def test_model_average_closed_forms() -> None:
    """The Akaike weight and the mixture: equal weights where the extra parameter buys exactly
    its penalty (a sum-of-squares drop of 2), the mean and sigma^2 = sum w (sigma^2 + d^2) by
    hand, the more probable fit's other fields, and no overflow at absurd sums of squares."""
    assert akaike_weight(10.0, 8.0) == pytest.approx(0.5)
    assert akaike_weight(10.0, 1.0) == pytest.approx(1 / (1 + math.exp(-3.5)))
    assert akaike_weight(0.0, 1e308) == 0.0
    assert akaike_weight(1e308, 0.0) == 1.0
    a = OutputWhirlEstimate("mode_2", 191.0, 0.15, 0.02, 0.0, 0.9, "output_only",
                            (185.0, 197.0), 70, 1.0, 300.0, 300.0, True,
                            backward_hz=190.0, forward_hz=192.0)  # fmt: skip
    b = replace(a, frequency_hz=191.5, sigma_hz=0.20, points=77, backward_hz=190.4,
                forward_hz=192.6)  # fmt: skip
    m = model_average(a, 10.0, b, 8.0)  # w = 0.5 each
    assert m.frequency_hz == pytest.approx(191.25)
    assert m.sigma_hz == pytest.approx(math.sqrt(0.5 * (0.15**2 + 0.25**2 + 0.2**2 + 0.25**2)))
    m = cast(OutputWhirlEstimate, model_average(a, 100.0, b, 0.0))  # b: weight 1 - 5e-22
    assert (m.frequency_hz, m.backward_hz, m.forward_hz) == pytest.approx((191.5, 190.4, 192.6))
    assert m.sigma_hz == pytest.approx(0.2)
    assert m.points == 77


def test_no_speed_is_the_method_unchanged() -> None:
    """Without a speed or at speed 0 the tracker with pairs is the one without, exactly."""
    run = simulate(MODEL, SimulationSpec(duration_s=20.0, seed=2), kinematics=False)
    for speed in (None, 0.0):
        est = OutputSpectrumEstimator(CFG)
        if speed is not None:
            est.push_speed(run.t[::200], np.full(run.t[::200].size, speed))
        est.push(run.t, run.accelerations)
        est.flush()
        spec = est.estimate()
        assert spec is not None
        assert math.isnan(spec.speed_mps) == (speed is None)
        plain = OutputOnlyTracker(PRIORS, CFG).update(spec)
        assert OutputOnlyTracker(PRIORS, CFG, pairs=PAIRS).update(spec) == plain
        assert all(e.ok and not isinstance(e, OutputWhirlEstimate) for e in plain)


def _pipeline(baselines=None, method=None) -> OutputOnlyPipeline:  # type: ignore[no-untyped-def]
    base = baselines or {p.name: Baseline(p.frequency_hz, 0.0, "model") for p in PRIORS}
    return OutputOnlyPipeline(CFG, PRIORS, TrackerConfig(), base, DetectorConfig(), 1e6,
                              method, PAIRS)  # fmt: skip


def _run(vk: float, seed: int, duration: float, scale=None, baselines=None):  # type: ignore[no-untyped-def]
    sim = SimulationSpec(duration_s=duration, seed=seed, speed_mps=kmh(vk),
                         mode_scale=scale or {})  # fmt: skip
    r = simulate(MODEL, sim, kinematics=False)
    p = _pipeline(baselines, "output_only" if baselines else None)
    for i in range(0, r.t.size, 4000):  # the speed with the data, as a replay reads them
        ts = r.t[i : i + 4000 : 200]
        p.push_speed(ts, np.full(ts.size, kmh(vk)))
        p.push(r.t[i : i + 4000], r.accelerations[i : i + 4000])
    p.flush()
    return r, p


def test_noisy_runs_statuses_and_report() -> None:
    """60 s at 20 dB at 40 and 120 km/h: within 4 sigma of the truth; the statuses and the
    report carry the speed and the pair (as the FRF method's)."""
    for vk in (40, 120):
        r, p = _run(vk, 140 + vk, 60.0)
        for k, e in enumerate(p.estimates):
            assert isinstance(e, OutputWhirlEstimate)
            assert e.ok, e.message
            assert abs(e.frequency_hz - r.natural_frequencies_hz[k]) < 4 * e.sigma_hz
        st = {s["name"]: s["values"] for s in p.mode_statuses()}
        rep = {m["name"]: m for m in p.report_modes()}
        for name in ("mode_1", "mode_2"):
            assert st[name]["method"] == "output_only"
            assert float(st[name]["speed_mps"]) == pytest.approx(kmh(vk))
            assert float(st[name]["backward_hz"]) < float(st[name]["frequency_hz"])
            assert float(st[name]["forward_hz"]) > float(st[name]["frequency_hz"])
            assert rep[name]["speed_mps"] == pytest.approx(kmh(vk))
            assert rep[name]["backward_hz"] < rep[name]["frequency_hz"] < rep[name]["forward_hz"]
            assert rep[name]["whirl_fit"] == st[name]["whirl_fit"]
        assert st["mode_1"]["whirl_fit"] == ("pair" if vk == 120 else "broadened")


def test_one_percent_drop_at_speed_against_another_speed() -> None:
    """A 300 s run at 160 km/h against a 600 s output-only commissioning run at 120 km/h: OK
    healthy, ERROR with mode_1 1 % lower. bench/bench_whirl_sigma.py --method oma --detect
    --seeds 10 --drop-seeds 10 --duration 300 --commission 600 --speeds 120,0,20,40,80,160
    (the speed with the data) found this drop ERROR in 10 of 10 seeds (z 7.1-9.7) and 0
    WARN/ERROR in 600 healthy verdicts across speeds; checked at 40 km/h, where mode_1's
    broadened pair holds least frequency information, only 2 of 10 (docs/rotation.md)."""
    _, com = _run(120, 500, 600.0)
    base = {m["name"]: Baseline(m["frequency_hz"], m["sigma_hz"], "report")
            for m in com.report_modes()}  # fmt: skip
    _, healthy = _run(160, 501, 300.0, baselines=base)
    _, dropped = _run(160, 502, 300.0, {1: 0.99}, base)
    for p in (com, healthy, dropped):  # a speed for every segment: none fitted as at rest
        assert p.input_values()["unknown_speed_segments"] == "0"
        assert p.input_values()["speed_dropped_ahead"] == "0"
    assert [v.level for v in healthy.verdicts] == [0, 0]
    assert max(v.z for v in healthy.verdicts) < 3.0
    assert dropped.verdicts[0].level == 2, dropped.verdicts[0].message
    assert dropped.verdicts[1].level == 0
