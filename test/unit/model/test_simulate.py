"""The simulator against the model: spectral estimates, SNR, reproducibility, errors."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import csd, welch

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, fft_response, simulate

MODEL = AssumedModesModel(WheelsetParams())


def _h1(run, nperseg=8192):
    """Independent 2 x 2 H1 from scipy.signal.csd: H = Gyx Gxx^-1, shape (nf, 2, 2)."""
    fs = run.sample_rate_hz
    q = run.forces - run.forces.mean(axis=0)
    a = run.accelerations
    kw = {"fs": fs, "nperseg": nperseg, "window": "hann"}
    gxx = np.empty((nperseg // 2 + 1, 2, 2), complex)
    gyx = np.empty_like(gxx)
    for i in range(2):
        for j in range(2):
            f, gxx[:, i, j] = csd(q[:, j], q[:, i], **kw)  # E[X_i X_j^*]
            _, gyx[:, i, j] = csd(q[:, j], a[:, i], **kw)  # E[Y_i X_j^*]
    return f, gyx @ np.linalg.inv(gxx)


def _model_peak(model, lo, hi):
    """Frequency [Hz] of the largest |accelerance| Q1 -> left wheel in [lo, hi], 1 mHz grid."""
    f = np.arange(lo, hi, 0.001)
    return f[np.argmax(np.abs(model.frf(f, model.wheelset.left_wheel_x, "left", "accelerance")))]


def test_h1_from_scipy_matches_model_accelerance():
    run = simulate(MODEL, SimulationSpec(duration_s=120.0, snr_db=30.0, seed=3))
    f, h = _h1(run)
    band = (f > 30) & (f < 300)
    ws = MODEL.wheelset
    ref = MODEL.frf_matrix(f[band], [ws.left_wheel_x, ws.right_wheel_x], "accelerance")
    err = np.abs(h[band] - ref) / np.max(np.abs(ref), axis=0, keepdims=True)
    # Welch bias (leakage, 4 s segments) and variance at 30 dB: a few % of the peak.
    assert np.median(err) < 0.01
    assert np.max(err) < 0.08
    # Resonance of the H1 magnitude near the model's (df = 0.24 Hz).
    h11 = np.abs(h[band, 0, 0])
    fb = f[band]
    peak1 = fb[(fb < 120)][np.argmax(h11[fb < 120])]
    assert abs(peak1 - _model_peak(MODEL, 60.0, 120.0)) < 0.3


def test_mode_scale_moves_the_resonance_and_keeps_truth():
    spec = SimulationSpec(duration_s=20.0, snr_db=None, mode_scale={1: 0.9})
    run = simulate(MODEL, spec)
    np.testing.assert_allclose(
        run.natural_frequencies_hz, MODEL.natural_frequencies_hz * [0.9, 1.0], rtol=1e-12
    )
    f, h = _h1(run, nperseg=8192)
    sel = (f > 60) & (f < 120)
    peak = f[sel][np.argmax(np.abs(h[sel, 0, 0]))]
    # Scaling the frequency of mode_1 by 0.9 moves the peak by about as much.
    assert abs(peak - 0.9 * _model_peak(MODEL, 60.0, 120.0)) < 0.6


def test_snr_force_rms_static_load_and_correlation():
    spec = SimulationSpec(duration_s=60.0, snr_db=20.0, force_rms_n=4e3, static_load_n=9e4)
    run = simulate(MODEL, spec)
    noise = run.accelerations - run.accelerations_clean
    ratio = np.sqrt(np.mean(run.accelerations_clean**2, 0) / np.mean(noise**2, 0))
    np.testing.assert_allclose(20 * np.log10(ratio), 20.0, atol=0.05)
    np.testing.assert_allclose(run.forces.mean(axis=0), 9e4, rtol=1e-12)
    np.testing.assert_allclose(run.forces.std(axis=0), 4e3, rtol=1e-9)
    q = run.forces - run.forces.mean(axis=0)
    rho = np.corrcoef(q.T)[0, 1]
    assert abs(rho - 0.5) < 0.05
    # Band: 4th-order edges, almost no force power outside 2..800 Hz.
    f, p = welch(q[:, 0], fs=run.sample_rate_hz, nperseg=4096)
    assert np.sum(p[(f < 2) | (f > 800)]) < 3e-3 * np.sum(p)
    assert np.sum(p[(f > 10) & (f < 300)]) > 0.7 * np.sum(p)


def test_seeds_reproducible_and_distinct():
    a = simulate(MODEL, SimulationSpec(duration_s=5.0, seed=11))
    b = simulate(MODEL, SimulationSpec(duration_s=5.0, seed=11))
    c = simulate(MODEL, SimulationSpec(duration_s=5.0, seed=12))
    np.testing.assert_array_equal(a.accelerations, b.accelerations)
    np.testing.assert_array_equal(a.forces, b.forces)
    assert not np.allclose(a.forces, c.forces)


def test_static_deflection_is_inertia_relief_and_fft_response_agrees():
    spec = SimulationSpec(duration_s=10.0, force_rms_n=0.0, snr_db=None)
    run = simulate(MODEL, spec)
    ref = MODEL.static_elastic_profile(run.stations_x, (1e5, 1e5))
    np.testing.assert_allclose(run.elastic_displacement, np.broadcast_to(ref, (run.t.size, 3)))
    np.testing.assert_allclose(run.accelerations, 0.0, atol=1e-12)
    # fft_response on the same periodic forces reproduces the simulated signals.
    run2 = simulate(MODEL, SimulationSpec(duration_s=10.0, seed=5))
    ws = MODEL.wheelset
    acc = fft_response(
        MODEL, run2.forces, 2000.0, [ws.left_wheel_x, ws.right_wheel_x], "accelerance"
    )
    np.testing.assert_allclose(acc, run2.accelerations_clean, atol=1e-9 * np.abs(acc).max())
    el = fft_response(MODEL, run2.forces, 2000.0, run2.stations_x, elastic_only=True)
    np.testing.assert_allclose(el, run2.elastic_displacement, rtol=1e-9, atol=1e-15)


# The cost of simulate() is measured in bench/bench_stats.py (a timing is not a unit test).


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration_s": 0.0}, "duration_s"),
        ({"sample_rate_hz": float("nan")}, "sample_rate_hz"),
        ({"force_correlation": 1.5}, "force_correlation"),
        ({"force_band_hz": (5.0, 1500.0)}, "force_band_hz"),
        ({"force_band_hz": "wide"}, "force_band_hz"),
        ({"snr_db": "loud"}, "snr_db"),
        ({"mode_scale": {0: 1.0}}, "mode_scale"),
        ({"mode_scale": {1: -1.0}}, "mode_scale"),
        ({"mode_damping": {1: 1.5}}, "mode_damping"),
        ({"seed": 1.5}, "seed"),
    ],
)
def test_bad_spec_names_the_field(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        SimulationSpec(**kwargs)


def test_mode_out_of_range_names_the_mode():
    with pytest.raises(ParameterError, match="mode 3"):
        simulate(MODEL, SimulationSpec(duration_s=1.0, mode_scale={3: 1.01}))


def test_without_kinematics_same_forces_and_accelerations():
    spec = SimulationSpec(duration_s=5.0, seed=4)
    full, lean = simulate(MODEL, spec), simulate(MODEL, spec, kinematics=False)
    np.testing.assert_array_equal(full.accelerations, lean.accelerations)
    np.testing.assert_array_equal(full.forces, lean.forces)
    assert lean.displacement.shape == (0, 3)
