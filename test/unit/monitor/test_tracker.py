"""Resonance tracking and shift detection: Monte Carlo on data simulated from the model.

Every run: 60 s at 2 kHz, broadband forces (5-400 Hz, 5 kN rms per wheel, correlation 0.5
between the wheels) on a 100 kN static load per wheel, accelerations with white sensor noise.
The estimator averages linearly over the whole run (the offline setting); the live node uses the
same code with exponential averaging.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import InputError, ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.report import baselines_from_report
from wheelset_monitor.monitor.tracker import (
    Baseline,
    DetectorConfig,
    ModeEstimate,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
    TrackerConfig,
    sigma_bound_hz,
)

MODEL = AssumedModesModel(WheelsetParams())
FN = MODEL.natural_frequencies_hz[:2]  # 89.53, 191.33 Hz
ZETA = MODEL.options.damping_ratio
CFG = FrfConfig(2000.0, averaging="linear")
NAMES = ("mode_1", "mode_2")


def _tracker(priors=FN, names=NAMES):
    return ResonanceTracker(
        [ModePrior(n, float(p), ZETA) for n, p in zip(names, priors, strict=True)],
        nperseg=CFG.nperseg,
        sample_rate_hz=CFG.sample_rate_hz,
    )


def _run(seed, snr_db=20.0, scale=None, tracker=None, correlation=0.5):
    spec = SimulationSpec(
        snr_db=snr_db, seed=seed, mode_scale=scale or {}, force_correlation=correlation
    )
    run = simulate(MODEL, spec, kinematics=False)
    est = FrfEstimator(CFG)
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    assert e is not None
    return (tracker or _tracker()).update(e), e


def _peak_snr(e, f):
    """SNR_pk = g2 / (1 - g2) from the mean multiple coherence at the line nearest f."""
    g2 = float(np.mean(e.multiple_coherence[np.argmin(np.abs(e.freqs_hz - f))]))
    return g2 / (1.0 - g2)


def _monte_carlo(seeds, snr_db):
    freq, sig, bound = [], [], []
    for s in seeds:
        est, e = _run(s, snr_db)
        assert all(m.ok for m in est), [m.message for m in est]
        freq.append([m.frequency_hz for m in est])
        sig.append([m.sigma_hz for m in est])
        # signal-processing.md: sigma_f ~= sqrt(B / (3 T SNR_pk)), B = 2 zeta f.
        bound.append([math.sqrt(2 * ZETA * f / (3 * 60.0 * _peak_snr(e, f))) for f in FN])
    return {
        "freq": np.array(freq),
        "sigma": np.array(sig),
        "bound": np.array(bound),
    }


@pytest.fixture(scope="module")
def healthy_20db():
    return _monte_carlo(range(100), 20.0)


@pytest.fixture(scope="module")
def commissioning():
    """A commissioning run (another seed) and its report.json-like baselines."""
    est, _ = _run(10_000, 20.0)
    return {m.name: Baseline(m.frequency_hz, m.sigma_hz, "report") for m in est}


def _check_bias_and_sigma(mc, snr_db):
    freq, sigma, bound = mc["freq"], mc["sigma"], mc["bound"]
    n = freq.shape[0]
    bias = freq.mean(axis=0) - FN
    spread = freq.std(axis=0, ddof=1)
    for k in range(2):
        # The fit's sigma agrees with the Monte Carlo spread (the spread of a sample std over
        # n seeds is about 1/sqrt(2n): 7-10 %, so 30 % is a real test).
        assert 0.7 < sigma[:, k].mean() / spread[k] < 1.3, (snr_db, k, sigma[:, k].mean(), spread)
        # ... and is within a factor 2 of the single-resonance bound of signal-processing.md
        # (measured 20 dB: 0.93 / 1.66, 0 dB: 1.8 / 2.3 x the bound: with correlated forces the
        # antisymmetric part that drives mode_2 is weaker than the multiple coherence suggests).
        assert 0.4 < spread[k] / bound[:, k].mean() < 2.5, (snr_db, k, spread, bound.mean(0))
        # Bias: none beyond the Monte Carlo's own uncertainty and 0.005 % of f (fitting the
        # accelerance, where the rigid modes are a constant, and modelling the window's leakage).
        assert abs(bias[k]) < 5e-5 * FN[k] + 3 * spread[k] / math.sqrt(n), (snr_db, k, bias)
        assert abs(bias[k]) < 0.5 * spread[k]


def test_bias_and_sigma_20db(healthy_20db):
    _check_bias_and_sigma(healthy_20db, 20.0)
    # The numbers signal-processing.md predicts at 20 dB, 60 s: about 0.014 Hz at 90 Hz.
    assert 0.007 < healthy_20db["freq"][:, 0].std() < 0.02


def test_bias_and_sigma_0db():
    mc = _monte_carlo(range(200, 250), 0.0)
    _check_bias_and_sigma(mc, 0.0)


def test_no_false_alarm_on_100_healthy_seeds(healthy_20db, commissioning):
    truth = {n: Baseline(float(f), 0.0, "parameters") for n, f in zip(NAMES, FN, strict=True)}
    for baselines in (truth, commissioning):
        flagged = 0
        for row, sig in zip(healthy_20db["freq"], healthy_20db["sigma"], strict=True):
            # The floor off: with it (0.2 % = 13-20 sigma) this could not fail; the z gate alone
            # (4.7: 2.6e-6 per verdict) is what is tested (see also test_statistics.py).
            det = ShiftDetector(baselines, DetectorConfig(min_shift_percent=0.0))
            for name, f, s in zip(NAMES, row, sig, strict=True):
                v = det.update(_estimate(name, f, s))
                assert v.verdict
                flagged += v.level > 0
        assert flagged == 0


def _estimate(name, f, s, coherence=0.99, averaged=60.0):
    return ModeEstimate(
        name, f, s, ZETA, 1e-4, coherence, "mimo", (f - 5, f + 5), 40, 1.0, averaged, 60.0, True
    )


@pytest.mark.parametrize("mode", [1, 2])
def test_half_percent_drop_is_flagged_within_60s(mode, commissioning):
    name = NAMES[mode - 1]
    tracker = _tracker([FN[mode - 1]], [name])
    flagged = 0
    seeds = range(300 + 100 * mode, 300 + 100 * mode + 50)
    for s in seeds:
        (m,), _ = _run(s, 20.0, {mode: 0.995}, tracker)
        det = ShiftDetector(commissioning)
        v = det.update(m)
        flagged += v.level >= 1
        assert m.frequency_hz < commissioning[name].frequency_hz
    assert flagged >= 0.95 * len(seeds)


def test_priors_eight_percent_off_still_tracked():
    for factor in (0.92, 1.08):
        tracker = _tracker(FN * factor)
        for s in range(2):
            est, _ = _run(500 + s, 20.0, tracker=tracker)
            for m, f in zip(est, FN, strict=True):
                assert m.ok, m.message
                assert abs(m.frequency_hz - f) < 0.05 + 5 * m.sigma_hz


def test_identical_forces_track_on_the_symmetric_frf():
    est, e = _run(600, 20.0, correlation=1.0)
    assert not np.any(e.identifiable)
    m1 = est[0]
    assert m1.ok
    assert m1.source == "symmetric"
    assert abs(m1.frequency_hz - FN[0]) < 0.05 + 5 * m1.sigma_hz
    # mode_2 is nearly antisymmetric: the symmetric load excites it weakly (gear off centre), so
    # it is tracked with a larger sigma or reported as not ok -- never as a confident wrong value.
    m2 = est[1]
    # (Measured on this seed: tracked, 0.89 sigma off, on the symmetric FRF.)
    assert m2.ok, m2.message
    assert m2.source == "symmetric"
    assert abs(m2.frequency_hz - FN[1]) < 3.3 * m2.sigma_hz


# --- detector logic --------------------------------------------------------------------------
def _detector(source="parameters", **kw):
    return ShiftDetector({"mode_1": Baseline(90.0, 0.0, source)}, DetectorConfig(**kw))


def test_levels_with_hysteresis():
    det = _detector()
    s = 0.01
    assert det.update(_estimate("mode_1", 90.0 - 3 * s, s)).level == 0
    # 0.05 Hz = 5 sigma but only 0.056 %: below the 0.2 % floor.
    assert det.update(_estimate("mode_1", 90.0 - 5 * s, s)).level == 0
    s = 0.03
    assert det.update(_estimate("mode_1", 90.0 - 0.2, s)).level == 1  # 6.7 sigma, 0.22 %
    assert det.update(_estimate("mode_1", 90.0 - 0.4, s)).level == 2  # 13 sigma, 0.44 %
    assert det.update(_estimate("mode_1", 90.0 - 0.36, s)).level == 2  # held (>= 0.8 x floor)
    assert det.update(_estimate("mode_1", 90.0 - 0.3, s)).level == 2  # 10 sigma, 0.33 %: held
    assert det.update(_estimate("mode_1", 90.0 - 0.27, s)).level == 1  # 0.30 % < 0.8 x 0.4 %
    assert det.update(_estimate("mode_1", 90.0 - 0.165, s)).level == 1  # 5.5 sigma, held
    assert det.update(_estimate("mode_1", 90.0 - 0.11, s)).level == 0


def test_no_verdict_before_min_averaging_or_with_low_coherence():
    det = _detector()
    v = det.update(_estimate("mode_1", 89.0, 0.01, averaged=10.0))
    assert (v.level, v.verdict) == (0, False)
    assert "averaging 10.0 of 30.0 s" in v.message
    assert det.update(_estimate("mode_1", 89.0, 0.01)).level == 2
    v = det.update(_estimate("mode_1", 90.0, 0.01, coherence=0.2))
    assert (v.level, v.verdict) == (2, False)  # held, not cleared by a bad estimate
    assert "coherence" in v.message
    failed = replace(_estimate("mode_1", 90.0, 0.01), ok=False, message="fit hit a bound")
    assert det.update(failed).level == 2


def test_model_baseline_flags_only_gross_departures():
    det = _detector("model")
    # 5 % off the model: expected for a real wheelset, no flag despite 500 sigma.
    assert det.update(_estimate("mode_1", 85.5, 0.01)).level == 0
    assert det.update(_estimate("mode_1", 80.0, 0.01)).level == 1  # 11 %
    assert det.update(_estimate("mode_1", 70.0, 0.01)).level == 2  # 22 %


def test_baseline_sigma_enters_the_combined_uncertainty():
    det = ShiftDetector({"mode_1": Baseline(90.0, 0.1, "report")})
    v = det.update(_estimate("mode_1", 89.6, 0.05))
    assert v.z == pytest.approx(0.4 / math.hypot(0.1, 0.05))
    assert v.level == 0  # 3.6 sigma


def test_baselines_from_report(tmp_path):
    p = tmp_path / "report.json"
    modes = [
        {"name": "mode_1", "frequency_hz": 88.1, "sigma_hz": 0.02},
        {"name": "mode_2", "frequency_hz": 180.5},
    ]
    p.write_text(json.dumps({"status": "OK", "modes": modes}))
    b = baselines_from_report(p, NAMES)
    assert b["mode_1"] == Baseline(88.1, 0.02, "report")
    assert b["mode_2"] == Baseline(180.5, 0.0, "report")
    p.write_text(json.dumps({"modes": [{"name": "mode_1", "frequency_hz": "x"}]}))
    with pytest.raises(InputError, match=r"report\.json: modes\[mode_1\]\.frequency_hz.*'x'"):
        baselines_from_report(p, NAMES)
    p.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        baselines_from_report(p, NAMES)
    with pytest.raises(InputError, match="cannot be read"):
        baselines_from_report(tmp_path / "missing.json", NAMES)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"warn_sigma": -1.0}, "monitor.warn_sigma"),
        ({"error_sigma": 3.0}, "monitor.error_sigma"),
        ({"min_coherence": 1.5}, "monitor.min_coherence"),
        ({"min_averaging_s": float("nan")}, "monitor.min_averaging_s"),
        ({"hysteresis_sigma": 5.0}, "monitor.hysteresis_sigma"),
    ],
)
def test_bad_detector_config_names_the_parameter(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        DetectorConfig(**kwargs)


def test_no_peak_is_a_failed_estimate_not_an_exception():
    """Pure noise on the outputs: the fit reports why instead of returning noise."""
    run = simulate(MODEL, SimulationSpec(duration_s=20.0, seed=7), kinematics=False)
    rng = np.random.default_rng(1)
    est = FrfEstimator(CFG)
    est.push(run.t, run.forces, rng.standard_normal(run.accelerations.shape))
    e = est.estimate()
    det = ShiftDetector(
        {n: Baseline(float(f), 0.0, "parameters") for n, f in zip(NAMES, FN, strict=True)}
    )
    for m in _tracker().update(e):
        assert (not m.ok) or m.coherence < 0.5
        v = det.update(m)
        assert (v.level, v.verdict) == (0, False)


# --- short data: no fit rather than a wrong fit with a tiny sigma ------------------------------
def _short_estimate(seed, duration=6.0):
    """A live-style FRF (exponential averaging) of ``duration`` s: 2 segments at 6 s."""
    run = simulate(MODEL, SimulationSpec(duration_s=duration, seed=seed), kinematics=False)
    est = FrfEstimator(FrfConfig(2000.0))
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    assert e is not None
    return e


def _tracker_with(**kw):
    return ResonanceTracker(
        [ModePrior(n, float(p), ZETA) for n, p in zip(NAMES, FN, strict=True)],
        TrackerConfig(**kw),
        nperseg=CFG.nperseg,
        sample_rate_hz=CFG.sample_rate_hz,
    )


UNCHECKED = {"min_averages": 1.0, "max_chi2": 1e300, "sigma_floor_factor": 0.0}


def test_the_defect_without_the_checks_six_seconds_give_tiny_wrong_sigmas():
    """The reported defect, with every new check off: 6 s (n_d 1.9) give fits whose sigma is
    ~1e-7 Hz while they are off by far more than that (the error covariance from 2 segments is
    near-singular: the whitened residual is ~0, chi2 ~1e11)."""
    bad = 0
    for seed in range(4):
        e = _short_estimate(300 + seed)
        assert e.n_averages < 2.0
        for m, f in zip(_tracker_with(**UNCHECKED).update(e), FN, strict=True):
            if m.ok and m.sigma_hz < 1e-4 and abs(m.frequency_hz - f) > 100 * m.sigma_hz:
                bad += 1
                assert m.chi2 > 1e6
    assert bad >= 4


@pytest.mark.parametrize("seed", range(4))
def test_six_seconds_give_no_fit_with_the_reason(seed):
    e = _short_estimate(300 + seed)
    det = ShiftDetector(
        {n: Baseline(float(f), 0.0, "parameters") for n, f in zip(NAMES, FN, strict=True)},
        DetectorConfig(min_averaging_s=0.0),
    )
    for m in _tracker().update(e):
        assert not m.ok
        assert math.isnan(m.frequency_hz)
        assert math.isnan(m.sigma_hz)
        assert "tracker.min_averages 6" in m.message
        assert f"{e.n_averages:.2f} independent averages" in m.message
        v = det.update(m)
        assert (v.level, v.verdict) == (0, False)
        assert "min_averages" in v.message


def test_chi2_and_sigma_floor_each_reject_the_six_second_fits():
    """Defence in depth: with the averages gate off, the chi2 check alone, and the sigma floor
    alone, reject every fit of 6 s that is not otherwise failed; none is published."""
    for seed in range(4):
        e = _short_estimate(300 + seed)
        chi2_only = _tracker_with(min_averages=1.0, sigma_floor_factor=0.0).update(e)
        floor_only = _tracker_with(min_averages=1.0, max_chi2=1e300).update(e)
        for m in chi2_only + floor_only:
            assert not m.ok, m
            assert math.isnan(m.frequency_hz), m
        assert any("chi2" in m.message and "tracker.max_chi2 10" in m.message for m in chi2_only)
        assert any("below 0.1 x the bound" in m.message for m in floor_only)


def test_twenty_seconds_are_fitted_and_sigma_is_near_the_bound():
    """From n_d >= 6 (here 20 s, 9 segments, n_d 8.3) the fit is published; its sigma is
    within a factor of 10 above the bound sqrt(B / (3 T SNR_pk)) from the best line's
    coherence (nowhere near the 0.1 floor), chi2 < 3."""
    e = _short_estimate(310, 20.0)
    assert e.n_averages >= 6.0
    for m, f in zip(_tracker().update(e), FN, strict=True):
        assert m.ok, m.message
        assert abs(m.frequency_hz - f) < 5 * m.sigma_hz
        assert m.chi2 < 3.0
        bound = sigma_bound_hz(m.frequency_hz, m.damping_ratio, e.averaged_time_s,
                               m.peak_coherence)  # fmt: skip
        assert bound < m.sigma_hz < 10.0 * bound


def test_sigma_bound_matches_the_notes():
    """signal-processing notes: 90 Hz, zeta 2 %, gamma^2 0.99 (SNR_pk 99), T 10 s: 0.035 Hz."""
    assert sigma_bound_hz(90.0, 0.02, 10.0, 0.99) == pytest.approx(0.0349, abs=2e-4)
    assert sigma_bound_hz(90.0, 0.02, 60.0, 0.99) == pytest.approx(0.014, abs=5e-4)
    assert sigma_bound_hz(90.0, 0.02, 60.0, 0.99) == pytest.approx(math.sqrt(3.6 / (180 * 99)))
    assert sigma_bound_hz(90.0, 0.02, 6.0, 1.0) == pytest.approx(math.sqrt(3.6 / 18e6))
    assert math.isnan(sigma_bound_hz(90.0, 0.02, 0.0, 0.9))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_averages": 0.5}, r"tracker.min_averages: must be >= 1, got 0.5"),
        ({"max_chi2": 0.0}, r"tracker.max_chi2: must be > 0, got 0.0"),
        ({"sigma_floor_factor": 2.0}, r"tracker.sigma_floor_factor: must be in \[0, 1\], got 2"),
        ({"max_chi2": float("nan")}, r"tracker.max_chi2: expected a finite number, got nan"),
    ],
)
def test_bad_sanity_config_names_the_parameter(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        TrackerConfig(**kwargs)
