"""The z gate's statistics, with the floors off: false alarms, detection near the threshold, rms z.

``min_shift_percent`` 0 takes the relative floor out, so that what is tested is the z gate and
sigma_hz, not the floor (a 0.2 % floor is 13-20 sigma at 20 dB and would hide a sigma that is
wrong by a factor 10). The truth is known (simulated), so every fit gives a standardised error
z = (f - f_true) / sigma_hz, N(0, 1) if sigma_hz is honest, and every count of flags has a
prediction from each fit's own sigma (a Poisson-binomial count; bounds at 3.3 of its standard
deviations, p ~ 1e-3 two-sided). Fixed seeds: deterministic in CI.

Two operating modes: the offline one (linear averaging of 60 s) and the live one (the pipeline
with exponential averaging, 60 s memory, verdicts from 30 s of data, against a commissioning
baseline from another run, with that baseline's sigma in sigma_c). Each averaging mode is
simulated once per module (module-scoped fixtures). The heavy Monte Carlo (1000 seeds, 0 dB) is
bench/bench_stats.py; its numbers are in docs/statistics.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.stats import binom, norm

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model import AssumedModesModel, SimulationSpec, simulate
from wheelset_monitor.monitor import (
    Baseline,
    DetectorConfig,
    FrfConfig,
    FrfEstimator,
    FrfMonitorParams,
    FrfMonitorPipeline,
    ModeEstimate,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
)

MODEL = AssumedModesModel(WheelsetParams())
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
NAMES = ("mode_1", "mode_2")
ZETA = MODEL.options.damping_ratio
SNR_DB = 20.0
# Shifts put at the default gate: |shift| = 4.7 x the typical sigma_c (measured: linear 60 s
# 0.0145 / 0.0194 Hz; live at 62 s with the commissioning baseline about 0.020 / 0.026 Hz), so
# about half of the verdicts flag: the rate most sensitive to a wrong sigma.
LINEAR_SHIFT_HZ = (4.7 * 0.0145, 4.7 * 0.0194)
LIVE_SHIFT_HZ = (4.7 * 0.020, 4.7 * 0.026)
LINEAR_SEEDS = range(31_000, 31_012)
LIVE_SEEDS = range(32_000, 32_010)
COMMISSIONING_SEED = 33_000


@dataclass(frozen=True)
class Fit:
    """One mode's estimate with what it should have found."""

    name: str
    f: float
    sigma: float
    truth: float
    averaged_s: float
    estimate: ModeEstimate

    @property
    def z(self) -> float:
        return (self.f - self.truth) / self.sigma


def _scale(shift_hz: tuple[float, float]) -> dict[int, float]:
    return {k + 1: 1.0 - shift_hz[k] / FN[k] for k in range(2)}


def _linear_fit(seed: int, shift_hz: tuple[float, float] = (0.0, 0.0), duration: float = 60.0):
    cfg = FrfConfig(2000.0, averaging="linear")
    tracker = ResonanceTracker(
        [ModePrior(n, f, ZETA) for n, f in zip(NAMES, FN, strict=True)],
        nperseg=cfg.nperseg,
        sample_rate_hz=cfg.sample_rate_hz,
    )
    spec = SimulationSpec(
        duration_s=duration, snr_db=SNR_DB, seed=seed, mode_scale=_scale(shift_hz)
    )
    run = simulate(MODEL, spec, kinematics=False)
    est = FrfEstimator(cfg)
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    assert e is not None
    out = []
    for k, m in enumerate(tracker.update(e)):
        assert m.ok, m.message
        out.append(Fit(m.name, m.frequency_hz, m.sigma_hz, FN[k] - shift_hz[k], duration, m))
    return out


@pytest.fixture(scope="module")
def linear() -> dict[str, list[Fit]]:
    """Per seed: a healthy run and one with both modes lowered to the gate (other seeds)."""
    healthy = [f for s in LINEAR_SEEDS for f in _linear_fit(s)]
    shifted = [f for s in LINEAR_SEEDS for f in _linear_fit(s + 500, LINEAR_SHIFT_HZ)]
    return {"healthy": healthy, "shifted": shifted}


@pytest.fixture(scope="module")
def commissioning() -> dict[str, Baseline]:
    """The commissioning run: 120 s, linear averaging, another seed."""
    fits = _linear_fit(COMMISSIONING_SEED, duration=120.0)
    return {f.name: Baseline(f.f, f.sigma, "report") for f in fits}


def _live_run(seed: int, shift_hz: tuple[float, float], params: FrfMonitorParams) -> list:
    """The live pipeline fed 2 s blocks of 62 s: (estimates, verdicts) of each fit."""
    spec = SimulationSpec(duration_s=62.0, snr_db=SNR_DB, seed=seed, mode_scale=_scale(shift_hz))
    run = simulate(MODEL, spec, kinematics=False)
    pipe = FrfMonitorPipeline(params)
    out = []
    for i in range(0, run.t.size, 4000):
        s = slice(i, i + 4000)
        if pipe.push(run.t[s], run.forces[s], run.accelerations[s]):
            out.append((list(pipe.estimates), list(pipe.verdicts)))
    return out


@pytest.fixture(scope="module")
def live(commissioning) -> dict[str, list]:
    base = commissioning
    params = FrfMonitorParams.from_flat(
        {
            "monitor.update_period_s": 30.0,
            "monitor.min_shift_percent": 0.0,
            "monitor.baseline_hz": [base[n].frequency_hz for n in NAMES],
            "monitor.baseline_sigma_hz": [base[n].sigma_hz for n in NAMES],
        }
    )
    assert params.frf.averaging == "exponential"
    assert params.frf.memory_s == 60.0
    assert params.detector.min_averaging_s == 30.0
    assert params.detector.warn_sigma == 4.7
    return {
        "params": params,
        "healthy": [_live_run(s, (0.0, 0.0), params) for s in LIVE_SEEDS],
        "shifted": [_live_run(s + 500, LIVE_SHIFT_HZ, params) for s in LIVE_SEEDS],
    }


def _live_fits(runs: list, shift_hz: tuple[float, float]) -> list[tuple[Fit, object]]:
    """(fit, verdict) of every fit with a verdict; the truth is the simulated frequency."""
    out = []
    for run in runs:
        for ests, verdicts in run:
            for k, (e, v) in enumerate(zip(ests, verdicts, strict=True)):
                if v.verdict:
                    fit = Fit(e.name, e.frequency_hz, e.sigma_hz, FN[k] - shift_hz[k],
                              e.averaged_time_s, e)  # fmt: skip
                    out.append((fit, v))
    return out


# --- helpers ------------------------------------------------------------------------------------
def _flags(fits: list[Fit], baseline: dict[str, Baseline], cfg: DetectorConfig) -> int:
    """Verdicts that flag (WARN or ERROR), one fresh detector per fit (independent verdicts)."""
    n = 0
    for fit in fits:
        v = ShiftDetector(baseline, cfg).update(fit.estimate)
        assert v.verdict
        n += v.level > 0
    return n


def _predicted(fits: list[Fit], baseline: dict[str, Baseline], gate: float) -> np.ndarray:
    """P(flag) of each fit if its error is N(0, sigma_hz^2) about the truth (known baseline)."""
    p = []
    for fit in fits:
        b = baseline[fit.name]
        mu = fit.truth - b.frequency_hz
        gate_hz = gate * math.hypot(fit.sigma, b.sigma_hz)
        p.append(norm.cdf((-gate_hz - mu) / fit.sigma) + norm.sf((gate_hz - mu) / fit.sigma))
    return np.array(p)


def _assert_count(observed: int, p: np.ndarray, what: str) -> None:
    mean, sd = float(p.sum()), float(np.sqrt(np.sum(p * (1.0 - p))))
    assert abs(observed - mean) <= 3.3 * sd + 0.5, (what, observed, mean, sd)


def _truth(fits: list[Fit]) -> dict[str, Baseline]:
    return {f.name: Baseline(f.truth, 0.0, "parameters") for f in fits}


def _floors_off(gate: float) -> DetectorConfig:
    return DetectorConfig(
        warn_sigma=gate,
        error_sigma=max(gate, 7.0),
        min_shift_percent=0.0,
        hysteresis_sigma=min(1.0, 0.5 * gate),
    )


# --- linear averaging (offline) -----------------------------------------------------------------
def test_rms_z_linear(linear):
    fits = linear["healthy"] + linear["shifted"]  # each about its own truth
    for name in NAMES:
        z = np.array([f.z for f in fits if f.name == name])
        assert z.size == 2 * len(LINEAR_SEEDS)
        rms = float(np.sqrt(np.mean(z**2)))
        assert 0.7 <= rms <= 1.4, (name, rms)
        assert abs(float(np.mean(z))) < 3.3 / math.sqrt(z.size), (name, z.mean())  # no bias


@pytest.mark.parametrize("gate", [1.0, 2.0])
def test_false_alarm_rate_is_the_gaussian_tail_of_the_gate(linear, gate):
    # Healthy fits against the truth, the floors off, the gate lowered so that the tail can be
    # counted: 2 (1 - Phi(g)) = 31.7 % at 1, 4.6 % at 2.
    fits = linear["healthy"] + linear["shifted"]
    flags = sum(_flags([f], _truth([f]), _floors_off(gate)) for f in fits)
    p = 2.0 * norm.sf(gate)
    lo, hi = binom.interval(0.999, len(fits), p)
    assert lo <= flags <= hi, (gate, flags, len(fits) * p, (lo, hi))


def test_no_false_alarm_at_the_default_gate_with_the_floors_off(linear):
    # 2 (1 - Phi(4.7)) = 2.6e-6 per verdict: none expected of these 48.
    fits = linear["healthy"] + linear["shifted"]
    assert sum(_flags([f], _truth([f]), _floors_off(4.7)) for f in fits) == 0


def test_detection_at_the_threshold_is_as_predicted(linear):
    # Shifts of 4.7 sigma against the healthy truth: about half flag; the count must be the one
    # the fits' own sigmas predict.
    base = {n: Baseline(f, 0.0, "parameters") for n, f in zip(NAMES, FN, strict=True)}
    fits = linear["shifted"]
    observed = _flags(fits, base, DetectorConfig(min_shift_percent=0.0))
    p = _predicted(fits, base, 4.7)
    assert 0.25 < p.mean() < 0.75  # the shifts are near the gate, not far past it
    _assert_count(observed, p, "linear detection at 4.7")
    # ... and the default floor (0.2 %) hides every one of these small shifts (0.05-0.08 %).
    assert _flags(fits, base, DetectorConfig()) == 0


def test_shift_is_measured_as_the_shift(linear):
    for k, name in enumerate(NAMES):
        shifted = np.array([f.f for f in linear["shifted"] if f.name == name])
        healthy = np.array([f.f for f in linear["healthy"] if f.name == name])
        sig = np.array([f.sigma for f in linear["shifted"] if f.name == name])
        diff = float(shifted.mean() - healthy.mean())
        # Two independent ensembles of n: the mean difference has sd sigma sqrt(2 / n).
        assert abs(diff + LINEAR_SHIFT_HZ[k]) < 3.3 * sig.mean() * math.sqrt(2 / shifted.size)


# --- the live mode: exponential averaging, verdicts from 30 s, commissioning baseline ----------
def test_live_verdicts_from_30s_with_the_commissioning_sigma(live, commissioning):
    for run in live["healthy"]:
        times = [ests[0].averaged_time_s for ests, _ in run]
        verdict_times = [e[0].averaged_time_s for e, v in run if v[0].verdict]
        assert verdict_times, times
        # The first verdict at the first fit after 30 s of data (fits every 30 s of data time).
        assert 30.0 <= verdict_times[0] <= 34.0, times
        assert len(verdict_times) == 2, times
        for ests, verdicts in run:
            for e, v in zip(ests, verdicts, strict=True):
                if not v.verdict:
                    assert e.averaged_time_s < 30.0 or not e.ok
                    continue
                b = commissioning[e.name]
                assert v.z == pytest.approx(
                    abs(e.frequency_hz - b.frequency_hz) / math.hypot(e.sigma_hz, b.sigma_hz)
                )


def test_rms_z_live_at_30s_and_60s(live):
    # 20 fits per mode and time; pooled over the two times per mode, and over the two modes at
    # short averaging (32 s of data with a 60 s memory), 40 each: rms z has a sd of about 11 %.
    fits = [f for f, _ in _live_fits(live["healthy"], (0.0, 0.0))]
    fits += [f for f, _ in _live_fits(live["shifted"], LIVE_SHIFT_HZ)]
    assert len(fits) == 2 * 2 * 2 * len(LIVE_SEEDS)
    groups = {name: [f.z for f in fits if f.name == name] for name in NAMES}
    groups["short"] = [f.z for f in fits if f.averaged_s < 40.0]
    for what, z in groups.items():
        assert len(z) == 4 * len(LIVE_SEEDS), what
        rms = float(np.sqrt(np.mean(np.square(z))))
        assert 0.7 <= rms <= 1.4, (what, rms)


def test_live_false_alarms_and_detection_as_predicted(live, commissioning):
    base = commissioning
    healthy = [f for f, _ in _live_fits(live["healthy"], (0.0, 0.0))]
    shifted = [f for f, _ in _live_fits(live["shifted"], LIVE_SHIFT_HZ)]
    # The pipeline's own verdicts (floors off, gate 4.7) against the commissioning baseline,
    # whose error is known here (the truth is simulated): counts as the sigmas predict.
    live_flags = sum(v.level > 0 for _, v in _live_fits(live["shifted"], LIVE_SHIFT_HZ))
    p = _predicted(shifted, base, 4.7)
    assert 0.2 < p.mean() < 0.8
    _assert_count(live_flags, p, "live detection at 4.7")
    healthy_flags = sum(v.level > 0 for _, v in _live_fits(live["healthy"], (0.0, 0.0)))
    _assert_count(healthy_flags, _predicted(healthy, base, 4.7), "live false alarms at 4.7")
    # The gate lowered to 2: the tail of |shift| / sigma_c, with the baseline's error in it.
    for fits, what in ((healthy, "healthy"), (shifted, "shifted")):
        observed = _flags(fits, base, _floors_off(2.0))
        _assert_count(observed, _predicted(fits, base, 2.0), f"live {what} at gate 2")
