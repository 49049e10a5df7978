"""The resonance fit's fast path (per-line normal equations + exact variable-projection
Jacobian) against the former path (dense real residual, scipy's finite-difference Jacobian):
the same frequency, damping, sigmas and chi2 to far below their own uncertainty.

FRF estimates: simulated runs (20 s and 60 s, 20 dB and 0 dB, correlated and identical forces
-> the 4-path MIMO FRF and the 2-path symmetric one), with and without the leakage kernel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import approx_fprime
from tracker_reference import dense_residual

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.fitkit import coarse_peak
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimate, FrfEstimator
from wheelset_monitor.monitor.tracker import (
    ModePrior,
    TrackerConfig,
    fit_band,
    leakage_kernel,
    window_correlation_factor,
)

MODEL = AssumedModesModel(WheelsetParams())
FN = MODEL.natural_frequencies_hz[:2]
ZETA = MODEL.options.damping_ratio
CFG = FrfConfig(2000.0, averaging="linear")
KERNEL = leakage_kernel(CFG.window, CFG.nperseg, CFG.sample_rate_hz)
WF = window_correlation_factor(CFG.window, CFG.nperseg)
CASES = {
    "60s-20dB": SimulationSpec(duration_s=60.0, snr_db=20.0, seed=3),
    "20s-0dB": SimulationSpec(duration_s=20.0, snr_db=0.0, seed=11),
    "30s-identical": SimulationSpec(duration_s=30.0, snr_db=20.0, seed=5, force_correlation=1.0),
}


@pytest.fixture(scope="module")
def estimates() -> dict[str, FrfEstimate]:
    out = {}
    for key, spec in CASES.items():
        run = simulate(MODEL, spec, kinematics=False)
        est = FrfEstimator(CFG)
        est.push(run.t, run.forces, run.accelerations)
        e = est.estimate()
        assert e is not None
        out[key] = e
    return out


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("mode", [0, 1])
@pytest.mark.parametrize("use_kernel", [True, False])
def test_fast_fit_equals_the_finite_difference_fit(
    estimates: dict[str, FrfEstimate], case: str, mode: int, use_kernel: bool
) -> None:
    est = estimates[case]
    prior = ModePrior(f"mode_{mode + 1}", float(FN[mode]), ZETA)
    cfg = TrackerConfig()
    peak = coarse_peak(est, prior.frequency_hz, cfg)
    assert peak is not None
    kernel = KERNEL if use_kernel else None
    # The first fit from the coarse peak and the refined one from a centre off the peak.
    for centre in (peak, peak * (1 + 0.5 * ZETA)):
        args = (est, prior.name, centre, ZETA, cfg, WF, False, kernel)
        new = fit_band(*args)
        old = fit_band(*args, dense=dense_residual)
        assert new.ok, new.message
        assert old.ok, old.message
        assert new.source == old.source
        assert new.points == old.points
        # The finite-difference path stops within ~1e-6 sigma (1e-9 relative) of the minimum
        # (its Jacobian's own error); the exact one at least as close (chi2 no larger).
        assert abs(new.frequency_hz - old.frequency_hz) <= 1e-4 * old.sigma_hz
        assert abs(new.frequency_hz - old.frequency_hz) <= 1e-8 * old.frequency_hz
        assert abs(new.damping_ratio - old.damping_ratio) <= 1e-4 * old.sigma_damping
        assert new.sigma_hz == pytest.approx(old.sigma_hz, rel=1e-6)
        assert new.sigma_damping == pytest.approx(old.sigma_damping, rel=1e-6)
        assert new.chi2 == pytest.approx(old.chi2, rel=1e-9)
        assert new.chi2 <= old.chi2 * (1 + 1e-12)
        assert math.isfinite(new.sigma_hz)
        assert new.sigma_hz > 0.0


def test_the_analytic_jacobian_is_the_derivative_of_the_residual(
    estimates: dict[str, FrfEstimate],
) -> None:
    """The fast residual equals the dense one, and its Jacobian a central difference of it,
    at points away from the optimum (where the exact and Kaufman's forms differ most)."""
    import wheelset_monitor.monitor.fitkit as tr

    captured: dict[str, object] = {}
    real_ls, real_lm = tr.least_squares, tr.leastsq

    def spy(fun, x0, **kw):  # type: ignore[no-untyped-def]
        captured.setdefault("fun" if callable(kw["jac"]) else "ref", fun)
        if callable(kw["jac"]):
            captured["jac"] = kw["jac"]
        return real_ls(fun, x0, **kw)

    def spy_lm(fun, x0, Dfun, **kw):  # type: ignore[no-untyped-def]
        captured.setdefault("fun", fun)
        captured.setdefault("jac", Dfun)
        return real_lm(fun, x0, Dfun=Dfun, **kw)

    est = estimates["20s-0dB"]
    args = (est, "mode_1", float(FN[0]), ZETA, TrackerConfig(), WF, False, KERNEL)
    tr.least_squares, tr.leastsq = spy, spy_lm
    try:
        fit_band(*args)
        fit_band(*args, dense=dense_residual)
    finally:
        tr.least_squares, tr.leastsq = real_ls, real_lm
    fun, jac, ref = captured["fun"], captured["jac"], captured["ref"]
    for theta in (np.array([FN[0] * 0.99, 0.015]), np.array([FN[0] * 1.01, 0.03])):
        r_new = fun(theta)  # type: ignore[operator]
        r_ref = ref(theta)  # type: ignore[operator]
        np.testing.assert_allclose(r_new, r_ref, rtol=0, atol=1e-9 * np.max(np.abs(r_ref)))
        j_new = jac(theta)  # type: ignore[operator]
        steps = np.array([1e-5 * theta[0], 1e-5 * theta[1]])
        j_num = np.stack(
            [
                (ref(theta + s * e) - ref(theta - s * e)) / (2 * s)  # type: ignore[operator]
                for s, e in zip(steps, np.eye(2), strict=True)
            ],
            axis=1,
        )
        np.testing.assert_allclose(j_new, j_num, rtol=0, atol=1e-6 * np.max(np.abs(j_num)))
        # approx_fprime of the cost (the gradient J^T r) as an independent check.
        g_num = approx_fprime(theta, lambda t: 0.5 * float(np.sum(ref(t) ** 2)), steps * 1e-2)  # type: ignore[operator]
        np.testing.assert_allclose(j_new.T @ r_new, g_num, rtol=1e-4)
