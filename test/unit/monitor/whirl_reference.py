"""The reference whirl-pair fit of the tests: the former code path (the dense real residual,
scipy's trust-region fit with a finite-difference Jacobian), against which the fast fit
(`monitor.whirl`, exact Jacobian, Levenberg-Marquardt first) is checked.

``fit_whirl_pair(..., band_fit=fit_pair_reference)`` fits every band by it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from wheelset_monitor.monitor.fitkit import LeakageKernel, fit_in_bounds, paths
from wheelset_monitor.monitor.frf import FrfEstimate
from wheelset_monitor.monitor.pair_fit import (
    PAIR_TOLERANCES,
    failed_pair,
    pair_band,
    pair_estimate,
)
from wheelset_monitor.monitor.pairs import PairShape, WhirlEstimate
from wheelset_monitor.monitor.tracker import TrackerConfig

__all__ = ["fit_pair_reference"]


def fit_pair_reference(
    est: FrfEstimate,
    name: str,
    centre_hz: float,
    zeta0: float,
    shape: PairShape,
    cfg: TrackerConfig,
    window_factor: float,
    force_symmetric: bool,
    kernel: LeakageKernel | None,
) -> WhirlEstimate:
    """The pair fit on the band about ``centre_hz`` by the former path: the dense real residual,
    scipy's bounded trust-region fit with a finite-difference Jacobian, from the band's centre
    (a :data:`monitor.whirl.PairBandFit`)."""
    f = est.freqs_hz
    pair, free_residues = shape.pair, shape.free_residues
    lines = pair_band(est, centre_hz, zeta0, shape, cfg)
    if isinstance(lines, str):
        return failed_pair(name, lines, est, pair)
    sel, w, slope, inner = lines
    h, cov, coh, source = paths(est, sel, force_symmetric)
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(cov))):
        return failed_pair(name, "FRF not finite in the fit band", est, pair)
    m, npath = h.shape
    eye = np.eye(npath)
    ridge = 1e-12 * np.real(np.einsum("fpp->f", cov))[:, None, None] * eye
    try:
        chol = np.linalg.cholesky(cov + ridge)
    except np.linalg.LinAlgError:
        return failed_pair(name, "FRF error covariance not positive definite", est, pair)
    wmat = np.linalg.inv(chol) * math.sqrt(2.0)
    hw = np.einsum("fqp,fp->fq", wmat, h)
    rhs = np.concatenate([hw.real.reshape(-1), hw.imag.reshape(-1)])
    if kernel is not None:
        wj = w[:, None] + 2.0 * np.pi * kernel[0][None, :]
        kj = kernel[1][None, :]

    whirls = shape.whirls

    def term(fn: float, z: float) -> NDArray[np.complex128]:
        wn = 2.0 * np.pi * fn
        if kernel is None:
            return np.asarray(w**2 / (wn**2 - w**2 + 2j * z * wn * w))
        return np.asarray(np.sum(kj * (wj**2 / (wn**2 - wj**2 + 2j * z * wn * wj)), axis=1))

    def solve(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        fb, ff, g = whirls(theta)
        z = float(theta[-1])
        tb, tf = term(fb, z), term(ff, z)
        if free_residues:
            b = np.stack([tb, tf, np.ones(m), slope + 0j], axis=1)
        else:  # one broadened peak: the whirls' residues equal (accelerance weights g / f)
            b = np.stack([(g / fb) * tb + (g / ff) * tf, np.ones(m), slope + 0j], axis=1)
        cols = (wmat[:, :, :, None] * b[:, None, None, :]).reshape(m * npath, -1)
        a_mat = np.block([[cols.real, -cols.imag], [cols.imag, cols.real]])
        # Small products by einsum, not BLAS: a threaded BLAS on a busy machine spends 10-20x
        # longer in these (2 x 268 x 16) products than the arithmetic takes.
        normal = np.einsum("ki,kj->ij", a_mat, a_mat)
        sol = np.linalg.solve(normal, np.einsum("ki,k->i", a_mat, rhs))
        return np.asarray(rhs - np.einsum("ki,i->k", a_mat, sol))

    x0, lo_b, hi_b, x_scale = shape.start(centre_hz, zeta0, inner)
    if not np.all(lo_b < hi_b):
        return failed_pair(name, "fit band too narrow for the pair", est, pair)
    try:
        sol = fit_in_bounds(
            solve, "2-point", x0, lo_b, hi_b, x_scale, PAIR_TOLERANCES, lm_first=False
        )
    except (ValueError, np.linalg.LinAlgError) as err:
        return failed_pair(name, f"fit failed ({err})", est, pair)
    return pair_estimate(
        sol, lo_b, hi_b, (8 if free_residues else 6) * npath, window_factor, shape, name, est,
        f[sel], coh, source,
    )  # fmt: skip
