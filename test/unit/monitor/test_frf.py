"""The streaming FRF estimator against scipy.signal.csd, the model, and itself chunked."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import csd

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import InputError, ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import LINE_FIELDS, FrfConfig, FrfEstimator, kind_factor

MODEL = AssumedModesModel(WheelsetParams())
WHEELS = [MODEL.wheelset.left_wheel_x, MODEL.wheelset.right_wheel_x]


@pytest.fixture(scope="module")
def run60():
    return simulate(MODEL, SimulationSpec(duration_s=60.0, snr_db=20.0, seed=21), kinematics=False)


def _linear(run, **kw):
    est = FrfEstimator(FrfConfig(run.sample_rate_hz, averaging="linear", **kw))
    est.push(run.t, run.forces, run.accelerations)
    return est.estimate()


def test_cross_spectra_equal_scipy_csd(run60):
    """Same segments, window, detrend and scaling as scipy.signal.csd: the same H1 and H2."""
    e = _linear(run60)
    nper = 8000
    kw = {"fs": 2000.0, "nperseg": nper, "noverlap": nper // 2, "window": "hann"}
    kw |= {"detrend": "linear"}
    q, a = run60.forces, run60.accelerations
    f, _ = csd(q[:, 0], q[:, 0], **kw)
    keep = (f >= 1.0) & (f <= 500.0)
    gxx = np.empty((keep.sum(), 2, 2), complex)
    gyx = np.empty_like(gxx)
    gyy = np.empty_like(gxx)
    for i in range(2):
        for j in range(2):
            gxx[:, i, j] = csd(q[:, j], q[:, i], **kw)[1][keep]  # E[X_i X_j^*]
            gyx[:, i, j] = csd(q[:, j], a[:, i], **kw)[1][keep]
            gyy[:, i, j] = csd(a[:, j], a[:, i], **kw)[1][keep]
    np.testing.assert_allclose(e.freqs_hz, f[keep])
    h1 = gyx @ np.linalg.inv(gxx)
    np.testing.assert_allclose(e.h1, h1, rtol=1e-9, atol=1e-12 * np.abs(h1).max())
    h2 = gyy @ np.linalg.inv(np.conj(np.swapaxes(gyx, 1, 2)))
    np.testing.assert_allclose(e.h2, h2, rtol=1e-8, atol=1e-12 * np.abs(h2).max())
    coh11 = np.abs(gyx[:, 0, 0]) ** 2 / np.real(gxx[:, 0, 0] * gyy[:, 0, 0])
    np.testing.assert_allclose(e.coherence[:, 0, 0], coh11, rtol=1e-9)


def test_h1_matches_model_and_error_variance_is_calibrated(run60):
    e = _linear(run60)
    band = (e.freqs_hz > 20.0) & (e.freqs_hz < 350.0)
    ref = MODEL.frf_matrix(e.freqs_hz[band], WHEELS, "accelerance")
    err = e.h1[band] - ref
    rel = np.abs(err) / np.abs(ref).max(axis=0)
    assert np.median(rel) < 0.015
    # |dH|^2 / E|dH|^2 averages to 1 if the error model (B&P 9.90, with Gnn) is right.
    ratio = np.mean(np.abs(err) ** 2 / e.var_h1[band])
    assert 0.8 < ratio < 1.4
    # ... and the full 4 x 4 covariance whitens the errors: E[e^H C^-1 e] = 4.
    vec = err.reshape(-1, 4)
    q = np.real(np.einsum("fi,fij,fj->f", vec.conj(), np.linalg.inv(e.cov_h1[band]), vec))
    assert 0.8 * 4 < q.mean() < 1.4 * 4
    assert np.all(e.identifiable[band])
    np.testing.assert_allclose(e.n_averages, 29 / e_overlap_factor(), rtol=1e-12)


def e_overlap_factor() -> float:
    """Welch's variance factor for Hann at 50 % overlap: 1 + 2 c_1^2, c_1 = 1/6 (N large)."""
    return 1.0 + 2.0 * (1.0 / 6.0) ** 2


def test_h2_near_h1_without_input_noise(run60):
    e = _linear(run60)
    i = np.argmin(np.abs(e.freqs_hz - 89.5))
    # Output noise: H2 >= H1 in magnitude at resonance by about 1/coherence.
    assert abs(e.h2[i, 0, 0]) >= abs(e.h1[i, 0, 0]) * 0.98
    assert abs(e.h2[i, 0, 0]) < abs(e.h1[i, 0, 0]) * 1.2


def test_chunking_does_not_change_the_estimate():
    run = simulate(MODEL, SimulationSpec(duration_s=12.0, seed=2), kinematics=False)
    cfg = FrfConfig(2000.0, segment_s=2.0, averaging="exponential", memory_s=6.0)
    whole = FrfEstimator(cfg)
    whole.push(run.t, run.forces, run.accelerations)
    chunked = FrfEstimator(cfg)
    rng = np.random.default_rng(0)
    cuts = np.sort(rng.choice(np.arange(1, run.t.size), size=400, replace=False))
    for s in np.split(np.arange(run.t.size), cuts):
        chunked.push(run.t[s], run.forces[s], run.accelerations[s])
    single = FrfEstimator(cfg)
    for k in range(6000):  # the first 3 s one sample at a time, then the rest at once
        single.push(run.t[k : k + 1], run.forces[k : k + 1], run.accelerations[k : k + 1])
    single.push(run.t[6000:], run.forces[6000:], run.accelerations[6000:])
    a, b, c = whole.estimate(), chunked.estimate(), single.estimate()
    assert a is not None
    assert b is not None
    assert c is not None
    assert a.segments == b.segments == c.segments == 11
    np.testing.assert_array_equal(a.h1, b.h1)
    np.testing.assert_array_equal(a.h1, c.h1)
    np.testing.assert_array_equal(a.cov_h1, c.cov_h1)


def test_exponential_memory_forgets_a_changed_system():
    """After the system changes, the exponential estimate follows within a few memories."""
    cfg = FrfConfig(2000.0, segment_s=4.0, averaging="exponential", memory_s=20.0)
    est = FrfEstimator(cfg)
    old = simulate(MODEL, SimulationSpec(duration_s=60.0, seed=5, mode_scale={1: 0.9}))
    new = simulate(MODEL, SimulationSpec(duration_s=120.0, seed=6, start_time_s=60.0))
    est.push(old.t, old.forces, old.accelerations)
    est.push(new.t, new.forces, new.accelerations)
    e = est.estimate()
    assert e is not None
    # Variance of a linear average over memory_s: n_d = M / overlap factor, M = 20 s / 2 s.
    np.testing.assert_allclose(e.n_averages, 10.0 / est._overlap_factor, rtol=0.02)
    assert e.averaged_time_s == 20.0
    f = e.freqs_hz
    sel = (f > 75) & (f < 100)
    peak = f[sel][np.argmax(np.abs(e.h1[sel, 0, 0]))]
    assert abs(peak - 89.5) < 0.6  # the old peak at 80.6 Hz is forgotten


def test_identical_forces_fall_back_to_the_symmetric_frf():
    run = simulate(MODEL, SimulationSpec(duration_s=60.0, force_correlation=1.0, seed=8))
    e = _linear(run)
    band = (e.freqs_hz > 20.0) & (e.freqs_hz < 350.0)
    assert not np.any(e.identifiable[band])
    assert np.all(np.isnan(e.h1[band]))
    assert np.all(e.input_coherence[band] > 0.999)
    ref = MODEL.frf(e.freqs_hz[band], WHEELS, "symmetric", "accelerance")
    rel = np.abs(e.h_sym[band] - ref) / np.abs(ref).max(axis=0)
    assert np.median(rel) < 0.015
    ratio = np.mean(np.abs(e.h_sym[band] - ref) ** 2 / e.var_sym[band])
    assert 0.7 < ratio < 1.5


def test_partly_correlated_forces_are_identifiable():
    run = simulate(MODEL, SimulationSpec(duration_s=30.0, force_correlation=0.9, seed=9))
    e = _linear(run)
    band = (e.freqs_hz > 20.0) & (e.freqs_hz < 350.0)
    assert np.all(e.identifiable[band])
    assert 0.7 < np.median(e.input_coherence[band]) < 0.9  # rho^2 = 0.81


def test_kind_factor_converts_accelerance():
    f = np.array([0.0, 10.0, 100.0])
    w = 2 * np.pi * f
    np.testing.assert_allclose(kind_factor(f, "receptance")[1:], -1 / w[1:] ** 2)
    np.testing.assert_allclose(kind_factor(f, "mobility")[1:], 1 / (1j * w[1:]))
    assert kind_factor(f, "receptance")[0] == 0
    ref = MODEL.frf(f[1:], WHEELS[0], "left", "receptance")[:, 0]
    acc = MODEL.frf(f[1:], WHEELS[0], "left", "accelerance")[:, 0]
    np.testing.assert_allclose(acc * kind_factor(f[1:], "receptance"), ref)
    with pytest.raises(ParameterError, match="velocity"):
        kind_factor(f, "velocity")  # type: ignore[arg-type]


def test_bad_samples_are_refused_whole():
    est = FrfEstimator(FrfConfig(1000.0, segment_s=1.0))
    x = np.zeros((10, 2))
    with pytest.raises(InputError, match="non-finite"):
        est.push(np.arange(10.0), x, np.full((10, 2), np.nan))
    with pytest.raises(InputError, match=r"x \(n, 2\)"):
        est.push(np.arange(10.0), x[:, :1], x)
    assert est.samples_to_next_segment == 1000


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"sample_rate_hz": 0.0}, "frf.sample_rate_hz"),
        ({"segment_s": 0.001}, "frf.segment_s"),
        ({"overlap": 0.99}, "frf.overlap"),
        ({"window": "no-such-window"}, "frf.window"),
        ({"averaging": "median"}, "frf.averaging"),
        ({"detrend": "cubic"}, "frf.detrend"),
        ({"memory_s": 1.0}, "frf.memory_s"),
        ({"fmin_hz": 600.0}, "frf.fmin_hz"),
        ({"max_condition": 0.5}, "frf.max_condition"),
        ({"segment_s": float("nan")}, "frf.segment_s"),
    ],
)
def test_bad_config_names_the_parameter(kwargs, match):
    base = {"sample_rate_hz": 2000.0} | kwargs
    with pytest.raises(ParameterError, match=match):
        FrfConfig(**base)


def test_lines_asked_for_are_the_whole_estimate_bit_for_bit(run60):
    """The fits read only their bands (FrfEstimate.at): lines computed piecemeal, in any
    order and with repeats, equal the whole band's computation exactly, also where Gxx is
    singular (identical forces: H1 NaN, the symmetric FRF finite)."""
    same = simulate(MODEL, SimulationSpec(duration_s=20.0, seed=4, force_correlation=1.0),
                    kinematics=False)  # fmt: skip
    for run in (run60, same):
        whole, parts = _linear(run), _linear(run)
        nf = whole.freqs_hz.size
        rng = np.random.default_rng(1)
        for sel in (np.arange(300, 420), np.arange(350, 380), rng.choice(nf, 200)):
            for name in LINE_FIELDS:
                np.testing.assert_array_equal(parts.at(name, sel), getattr(whole, name)[sel])
        for name in LINE_FIELDS:  # the rest of the lines on first full read
            np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name))
    assert not np.any(_linear(same).identifiable)
