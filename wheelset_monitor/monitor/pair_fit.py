"""The FRF fit of a whirl pair on one band (:mod:`monitor.whirl` places the bands and chooses).

On the lines of a band about a centre, the pair's model (docs/rotation.md)

    H_p(w) = A_p d(w; w_b, z) + B_p d(w; w_f, z) + C_p + D_p (w - w_c) / w_c

is fitted to the whitened FRF by variable projection: the residues and residual terms solved
per evaluation (:class:`_PairVarPro`: one Cholesky factor of their normal matrix, kept for the
exact Jacobian), the nonlinear parameters of :class:`monitor.pairs.PairShape` by
Levenberg-Marquardt first, the bounded trust-region fit deciding when its minimum is not inside
the bounds (:func:`fitkit.fit_in_bounds`). :func:`pair_estimate` turns the result into a
:class:`monitor.pairs.WhirlEstimate` (the at-rest equivalent and the whirls, a bound hit not
ok).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import zpotrf, zpotrs

from .fitkit import (
    BandData,
    FitResult,
    LeakageKernel,
    ModeTerm,
    failed_estimate,
    fit_in_bounds,
    whitened,
)
from .frf import FrfEstimate
from .pairs import PairShape, WhirlEstimate, WhirlPrior
from .tracker import TrackerConfig

__all__ = [
    "PAIR_TOLERANCES",
    "PairBandFit",
    "failed_pair",
    "fit_pair",
    "pair_band",
    "pair_estimate",
]


def failed_pair(
    name: str, message: str, est: FrfEstimate | None, pair: WhirlPrior
) -> WhirlEstimate:
    """The estimate of a pair fit that failed (:func:`fitkit.failed_estimate`, with the pair's
    speed and ratio)."""
    return failed_estimate(
        WhirlEstimate, name, message, est, speed_mps=pair.speed_mps, ratio=pair.ratio
    )


def pair_estimate(
    sol: FitResult,
    lo_b: NDArray[np.float64],
    hi_b: NDArray[np.float64],
    n_lin: int,
    window_factor: float,
    shape: PairShape,
    name: str,
    est: FrfEstimate,
    f_band: NDArray[np.float64],
    coh: NDArray[np.float64],
    source: str,
) -> WhirlEstimate:
    """The estimate of a pair fit's result ``sol`` (x, fun, jac, success, message) on the lines
    ``f_band``: chi2 per degree of freedom (``n_lin`` linear parameters eliminated), the
    covariance from J^T J, the at-rest equivalent and the whirls, a bound hit not ok."""
    pair = shape.pair
    dof = max(sol.fun.size - n_lin - sol.x.size, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    try:
        pcov = np.asarray(np.linalg.inv(sol.jac.T @ sol.jac) * window_factor, dtype=float)
    except np.linalg.LinAlgError:
        return failed_pair(name, "singular fit (no resonance in the band?)", est, pair)
    x = np.asarray(sol.x, dtype=float)
    fb, ff, _ = shape.whirls(x)
    f0, sd_f, sd_split = shape.at_rest(x, pcov)
    sd_z = math.sqrt(max(float(pcov[-1, -1]), 0.0))
    at_bound = bool(np.any(np.abs(x - lo_b) <= 1e-9 * np.abs(lo_b) + 1e-12))
    at_bound |= bool(np.any(np.abs(x - hi_b) <= 1e-9 * np.abs(hi_b) + 1e-12))
    ok = bool(sol.success) and not at_bound and math.isfinite(sd_f)
    msg = "" if ok else ("fit hit a bound" if at_bound else f"fit: {sol.message}")
    return WhirlEstimate(
        name=name,
        frequency_hz=f0,
        sigma_hz=sd_f,
        damping_ratio=float(x[-1]),
        sigma_damping=sd_z,
        coherence=float(np.mean(coh)),
        source=source,
        band_hz=(float(f_band[0]), float(f_band[-1])),
        points=int(f_band.size),
        chi2=chi2,
        averaged_time_s=est.averaged_time_s,
        t=est.t_end,
        ok=ok,
        message=msg,
        peak_coherence=float(np.max(coh)),
        backward_hz=fb,
        forward_hz=ff,
        sigma_split_hz=sd_split,
        speed_mps=pair.speed_mps,
        resolved=shape.resolved,
        ratio=pair.ratio,
    )


def pair_band(
    est: FrfEstimate, centre_hz: float, zeta0: float, shape: PairShape, cfg: TrackerConfig
) -> tuple[NDArray[np.intp], NDArray[np.float64], NDArray[np.float64], tuple[float, float]] | str:
    """The lines of a pair's fit band about ``centre_hz`` (the mode band widened by the split),
    their angular frequencies, the background slope over them, and the range the pair's
    frequencies may take (a quarter of the half-width inside the band); or why there is none."""
    f = est.freqs_hz
    s_m = shape.pair.split_hz
    half = cfg.fit_halfwidth * zeta0 * centre_hz
    band = (centre_hz - s_m / 2 - half, centre_hz + s_m / 2 + half)
    sel = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    if sel.size < cfg.min_points:
        return f"fit band {band[0]:.2f}-{band[1]:.2f} Hz: {sel.size} lines"
    w = 2.0 * np.pi * f[sel]
    slope = (w - 2.0 * np.pi * centre_hz) / (2.0 * np.pi * (half + s_m / 2))
    return sel, w, slope, (band[0] + 0.25 * half, band[1] - 0.25 * half)


#: A fit of a pair on one band: (est, name, centre_hz, zeta0, shape, cfg, window_factor,
#: force_symmetric, kernel) -> its estimate (:func:`fit_whirl_pair`'s ``band_fit``).
PairBandFit = Callable[
    [
        FrfEstimate,
        str,
        float,
        float,
        "PairShape",
        TrackerConfig,
        float,
        bool,
        LeakageKernel | None,
    ],
    "WhirlEstimate",
]

#: Stopping tolerances of the pair fit.
PAIR_TOLERANCES: dict[str, Any] = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 300}


class _PairVarPro:
    """The projected residual of the pair fit (the dense real one's of the tests' reference fit,
    test/unit/monitor/whirl_reference.py, in complex form) and its
    exact Jacobian (Golub & Pereyra 1973), from the per-line normal equations (as the tracker's
    `_VarPro`).

    Whitened data y_f = W_f h_f, design G[(f, q), (p, k)] = W_f[q, p] b_k(f) with the columns
    b = (d_b, d_f, 1, s) (free residues) or ((g / f_b) d_b + (g / f_f) d_f, 1, s). With
    Q_f = W_f^H W_f and u_f = Q_f h_f: N = G^H G [(p, k), (p', k')] = sum_f conj(b_k) b_k'
    Q_f[p, p'], G^H y = sum_f conj(b_k) u_f[p], c = N^-1 G^H y (N Hermitian positive definite:
    one Cholesky factor, kept for the Jacobian), e = y - G c, returned as (Re e, Im e) in the
    reference's row order (the real block form of a complex least-squares problem is the same
    problem). With dG_j the derivative of G (mode columns only): de/dtheta_j = -v_j +
    G N^-1 (G^H v_j - dG_j^H e), v_j = dG_j c, every parameter j at once (the per-line
    products as batched matrix products, the sums over lines as single ones). The mode terms
    (with the leakage kernel) and their derivatives in (f_n, zeta) come from the tracker's
    :class:`monitor.fitkit.ModeTerm`.
    """

    def __init__(
        self,
        wmat: NDArray[np.complex128],
        hw: NDArray[np.complex128],
        q: NDArray[np.complex128],
        u: NDArray[np.complex128],
        slope: NDArray[np.float64],
        w: NDArray[np.float64],
        kernel: LeakageKernel | None,
        shape: PairShape,
    ) -> None:
        m, npath = hw.shape
        self.m, self.npath, self.shape = m, npath, shape
        self.hw, self.u = hw, u
        self.qflat = q.reshape(m, npath * npath)
        self.wmat_t = np.ascontiguousarray(wmat.transpose(0, 2, 1))  # x @ W_f^T = W_f x
        self.wmat_c = wmat.conj()  # e @ conj(W_f) = W_f^H e
        self.q_t = np.ascontiguousarray(q.transpose(0, 2, 1))  # x @ Q_f^T = Q_f x
        self.term = ModeTerm(w, kernel)
        self.km = km = 2 if shape.free_residues else 1  # mode columns
        self.b = np.empty((m, km + 2), dtype=complex)  # the design's columns (m, K)
        self.b[:, km] = 1.0
        self.b[:, km + 1] = slope
        self._theta: NDArray[np.float64] | None = None
        self._jac: NDArray[np.float64] | None = None

    def _solve(self, rhs: NDArray[np.complex128]) -> NDArray[np.complex128]:
        """N^-1 rhs (the Cholesky factor of this theta's N; LU when N is not numerically
        positive definite, which raises LinAlgError when it is singular)."""
        if self._chol is not None:
            x, info = zpotrs(self._chol, rhs)
            if info == 0:
                return np.asarray(x)
        return np.asarray(np.linalg.solve(self.normal, rhs))

    def _update(self, theta: NDArray[np.float64]) -> None:
        if self._theta is not None and np.array_equal(theta, self._theta):
            return
        shape = self.shape
        fb, ff, g = shape.whirls(theta)
        z = float(theta[-1])
        tb, self.dtb = self.term(fb, z)
        tf, self.dtf = self.term(ff, z)
        b = self.b
        if shape.free_residues:
            b[:, 0] = tb
            b[:, 1] = tf
        else:  # unresolved, equal residues: theta = (g, z)
            b[:, 0] = (g / fb) * tb + (g / ff) * tf
            self.tb, self.tf = tb, tf
        self.fb, self.ff, self.g = fb, ff, g
        m, npath, kk = self.m, self.npath, b.shape[1]
        bc = b.conj()
        # N[(p, k), (p', k')] = sum_f conj(b_k) b_k' Q_f[p, p']: one product (K^2, m) (m, P^2).
        nk = ((bc[:, :, None] * b[:, None, :]).reshape(m, kk * kk).T @ self.qflat).reshape(
            kk, kk, npath, npath
        )
        normal = nk.transpose(2, 0, 3, 1).reshape(npath * kk, npath * kk)
        self.normal = normal
        chol, info = zpotrf(normal)
        self._chol = chol if info == 0 else None
        ghy = (bc.T @ self.u).T.reshape(-1)  # [(p, k)] = sum_f conj(b_k) u_f[p]
        coef = self._solve(ghy).reshape(npath, kk)  # C[p, k]
        model = b @ coef.T  # (m, P): sum_k b_k C[p, k]
        e = self.hw - (model[:, None, :] @ self.wmat_t)[:, 0, :]
        self._theta = theta.copy()
        self._jac = None
        self.bc, self.coef, self.e = bc, coef, e

    def _dmode(self, nt: int) -> NDArray[np.complex128]:
        """The mode columns' derivatives dmode[f, j, k] = d b_k(f) / d theta_j (m, nt, km)."""
        shape, m = self.shape, self.m
        (db0, db1), (df0, df1) = self.dtb, self.dtf  # d/d f_n, d/d zeta of each whirl's term
        out = np.empty((m, nt, self.km), dtype=complex)
        if shape.resolved:  # theta = (c, s, z): fb, ff = c -/+ s / 2
            out[:, 0, 0], out[:, 1, 0], out[:, 2, 0] = db0, -0.5 * db0, db1
            out[:, 0, 1], out[:, 1, 1], out[:, 2, 1] = df0, 0.5 * df0, df1
            return out
        fb, ff, g = self.fb, self.ff, self.g
        dfg = g / (0.5 * (fb + ff))  # d fb / d g = d ff / d g
        if shape.free_residues:  # theta = (g, z)
            out[:, 0, 0], out[:, 1, 0] = dfg * db0, db1
            out[:, 0, 1], out[:, 1, 1] = dfg * df0, df1
            return out
        # Equal residues: b_0 = (g / fb) d_b + (g / ff) d_f.
        rb, rf = g / fb, g / ff
        drb, drf = 1.0 / fb - g / fb**2 * dfg, 1.0 / ff - g / ff**2 * dfg
        out[:, 0, 0] = drb * self.tb + (rb * dfg) * db0 + drf * self.tf + (rf * dfg) * df0
        out[:, 1, 0] = rb * db1 + rf * df1
        return out

    def residual(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(theta)
        return np.concatenate([self.e.real.reshape(-1), self.e.imag.reshape(-1)])

    def jacobian(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(theta)
        if self._jac is not None:
            return self._jac
        m, npath, km = self.m, self.npath, self.km
        kk = km + 2
        nt = theta.size
        dmode = self._dmode(nt)  # (m, nt, km)
        dm = (dmode.reshape(m * nt, km) @ self.coef[:, :km].T).reshape(m, nt, npath)  # dG_j c
        qdm = dm @ self.q_t  # Q_f dm_j,f (m, nt, P)
        rhs = (self.bc.T @ qdm.reshape(m, nt * npath)).reshape(kk, nt, npath)  # G^H v_j
        whe = (self.e[:, None, :] @ self.wmat_c)[:, 0, :]  # W_f^H e_f (m, P)
        dge = (dmode.reshape(m, nt * km).conj().T @ whe).reshape(nt, km, npath)  # dG_j^H e
        rhs[:km] -= dge.transpose(1, 0, 2)
        zsol = self._solve(rhs.transpose(2, 0, 1).reshape(npath * kk, nt))  # [(p, k), j]
        # G z_j - v_j = W_f (B_f Z_j - dm_j,f).
        zk = zsol.reshape(npath, kk, nt).transpose(1, 2, 0).reshape(kk, nt * npath)
        inner = (self.b @ zk).reshape(m, nt, npath) - dm
        jc = (inner @ self.wmat_t).transpose(0, 2, 1).reshape(m * npath, nt)  # [(f, q), j]
        self._jac = np.concatenate([jc.real, jc.imag], axis=0)
        return self._jac


def fit_pair(
    est: FrfEstimate,
    name: str,
    centre_hz: float,
    zeta0: float,
    shape: PairShape,
    cfg: TrackerConfig,
    window_factor: float,
    force_symmetric: bool,
    kernel: LeakageKernel | None,
    start: NDArray[np.float64] | None = None,
    data: BandData | None = None,
    tols: dict[str, Any] | None = None,
) -> WhirlEstimate:
    """The fit of a pair on the band about ``centre_hz``: the exact Jacobian
    (:class:`_PairVarPro`), Levenberg-Marquardt first (MINPACK through `fitkit.minpack_lm`; its
    minimum counts when it lies clear of the bounds, else the bounded trust-region fit decides),
    the whitened band from ``data`` when it holds it. ``start``: the parameters to start from
    (default: the band's centre and ``zeta0``); ``tols`` the stopping tolerances (default
    :data:`PAIR_TOLERANCES`)."""
    f = est.freqs_hz
    pair, free_residues = shape.pair, shape.free_residues
    lines = pair_band(est, centre_hz, zeta0, shape, cfg)
    if isinstance(lines, str):
        return failed_pair(name, lines, est, pair)
    sel, w, slope, inner = lines
    part = data.sub(sel) if data is not None else None
    if part is None:
        part_or_why = whitened(est, sel, force_symmetric)
        if isinstance(part_or_why, str):
            return failed_pair(name, part_or_why, est, pair)
        part = part_or_why
    h, _, coh, source, wmat, hw, qf, uf = part
    npath = h.shape[1]
    x0, lo_b, hi_b, x_scale = shape.start(centre_hz, zeta0, inner)
    if not np.all(lo_b < hi_b):
        return failed_pair(name, "fit band too narrow for the pair", est, pair)
    if start is not None:
        x0 = np.clip(np.asarray(start, dtype=float), lo_b, hi_b)
    vp = _PairVarPro(wmat, hw, qf, uf, slope, w, kernel, shape)
    tols = PAIR_TOLERANCES if tols is None else tols
    try:
        sol = fit_in_bounds(vp.residual, vp.jacobian, x0, lo_b, hi_b, x_scale, tols)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
        return failed_pair(name, f"fit failed ({type(err).__name__}: {err})", est, pair)
    return pair_estimate(
        sol, lo_b, hi_b, (8 if free_residues else 6) * npath, window_factor, shape, name, est,
        f[sel], coh, source,
    )  # fmt: skip
