"""Fitting a bending mode of the turning wheelset as its whirl pair (docs/rotation.md).

At speed each bending mode is a backward and a forward whirl, split by the gyroscopic moments
(:mod:`model.rotor`). The vertical FRF from the vertical wheel forces has both as poles, with
about half the residue each. :func:`fit_whirl_pair` fits them together on the running FRF
estimate, with the tracker's local model and weighting (:mod:`monitor.tracker`: accelerance,
complex residue per path and pole, constant and linear residual terms, whitened by the FRF's
error covariance, the window's leakage kernel, variable projection):

    H_p(w) = A_p d(w; w_b, z_b) + B_p d(w; w_f, z_f) + C_p + D_p (w - w_c) / w_c,
    d(w; w_n, z) = w^2 / (w_n^2 - w^2 + 2 i z w_n w),

with one damping ratio for both whirls (z_b = z_f: exact for one mode with non-rotating
viscous damping, whose whirls' decay rates are in the ratio of their frequencies).

- **Resolved** pair (the model's split at this speed >= ``resolve_factor`` half-power
  bandwidths 2 zeta f): both frequencies free (centre, split, zeta).
- **Unresolved**: one peak, broadened by the pair: the split is the model's at this speed and
  only its geometric mean is free (g, zeta): fb, ff = sqrt(g^2 + s^2 / 4) -/+ s / 2; below
  ``EQUAL_RESIDUE_FACTOR`` bandwidths the two residues are also taken equal (free residues of two
  nearly coincident poles trade for a frequency shift).

The reported ``frequency_hz`` is the **at-rest equivalent** sqrt(fb ff) / rho(V), with
rho(V) = sqrt(fb_m ff_m) / f_m the model's ratio of the pair's geometric mean to the at-rest
frequency at this speed (mode_1: within 5e-5 of 1 up to 300 km/h; mode_2: 1 + 6e-4 at
300 km/h), so runs at any speed compare with one baseline.

The pairs and their parameterisation (:class:`monitor.pairs.PairShape`,
:class:`monitor.pairs.ModelPairs`) serve this fit and the output-only one alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import zpotrf, zpotrs

from ..config.params import ModelParams, WheelsetParams
from .fitkit import (
    BandData,
    FitResult,
    LeakageKernel,
    ModeTerm,
    coarse_peak,
    failed_estimate,
    fit_in_bounds,
    reject,
    too_few_averages,
    whitened,
)
from .frf import FrfEstimate
from .pairs import (
    DEFAULT_RESOLVE_FACTOR,
    TRACK_REACH_SIGMA,
    ModelPairs,
    PairShape,
    WhirlEstimate,
    WhirlPrior,
    at_speed,
    trackable,
)
from .scout import SCOUT_TOLERANCES, pick, settled
from .tracker import (
    ModeEstimate,
    ModePrior,
    ResonanceTracker,
    TrackerConfig,
    fit_mode,
)

__all__ = [
    "PAIR_TOLERANCES",
    "PairBandFit",
    "WhirlTracker",
    "failed_pair",
    "fit_whirl_pair",
    "pair_band",
    "pair_estimate",
    "track_mode",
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

#: A tracked fit's band must be settled over this many times the spread of the good starts'
#: centres at the last full search (at least TRACK_REACH_SIGMA of its sigma).
SPREAD_MARGIN = 1.0
#: ... of the starts whose reduced chi-square was within this (relative) of the winner's.
SPREAD_CHI2 = 0.1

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


def _fit_pair(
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


def _sanity(
    e: WhirlEstimate, est: FrfEstimate, prior: ModePrior, cfg: TrackerConfig, pair: WhirlPrior
) -> WhirlEstimate:
    """:func:`fitkit.reject` of the at-rest equivalent."""
    return reject(e, prior, cfg, est.averaged_time_s, lambda m: failed_pair(e.name, m, est, pair))


def fit_whirl_pair(
    est: FrfEstimate,
    prior: ModePrior,
    pair: WhirlPrior,
    config: TrackerConfig | None = None,
    window_factor: float = 1.0,
    force_symmetric: bool = False,
    kernel: LeakageKernel | None = None,
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
    band_fit: PairBandFit | None = None,
) -> WhirlEstimate:
    """Locate and fit one mode as its whirl pair (module docstring). ``prior`` is the at-rest
    prior of the mode (the tracker's), ``pair`` the model's pair at the data's mean speed. Never
    raises on bad data: a failed fit has ``ok=False`` and a message. ``band_fit``: every fit by
    this function of (est, name, centre_hz, zeta0, shape, cfg, window_factor, force_symmetric,
    kernel), each from its band's centre (the tests' reference fit,
    test/unit/monitor/whirl_reference.py). Otherwise the refined fit's iterations start from
    the first fit's result (the same band and minimum in fewer iterations); the fits from the
    peak start from their bands' centres, as the reference's:
    started from the previous update's estimate instead, the side bands' fits, which from
    their centres may end in a poorer local minimum, find the better one, another band wins
    and the estimate moves (0.06 sigma seen), so they are not warm-started."""
    return _fit_whirl_pair(
        est, prior, pair, config, window_factor, force_symmetric, kernel, resolve_factor,
        band_fit,
    )[0]  # fmt: skip


def _fit_whirl_pair(
    est: FrfEstimate,
    prior: ModePrior,
    pair: WhirlPrior,
    config: TrackerConfig | None,
    window_factor: float,
    force_symmetric: bool,
    kernel: LeakageKernel | None,
    resolve_factor: float,
    band_fit: PairBandFit | None,
    previous: ModeEstimate | None = None,
    won: tuple[int, float] | None = None,
) -> tuple[WhirlEstimate, str, tuple[int, float] | None]:
    """:func:`fit_whirl_pair`, how its fits started: "peak" (from every start), "warm"
    (tracked from ``previous``, the estimate of the previous update whose start won: ``won``
    its index and the spread of the good starts' centres then [Hz], :func:`_tracked`) or ""
    (no fit); and the winner's index and that spread of this update (None: none)."""
    cfg = config if config is not None else TrackerConfig()
    few = too_few_averages(est, cfg.min_averages)
    if few is not None:
        return failed_pair(prior.name, few, est, pair), "", None
    shape = PairShape.choose(prior, pair, resolve_factor)
    peak = coarse_peak(est, shape.centre_prior_hz(prior), cfg)
    if peak is None:
        why = "no resonance peak inside the search band"
        return failed_pair(prior.name, why, est, pair), "", None
    args = (shape, cfg, window_factor, force_symmetric, kernel)
    zeta0 = prior.damping_ratio
    fit: Callable[[float], WhirlEstimate]
    start: NDArray[np.float64] | None = None
    if band_fit is not None:
        reference = band_fit

        def fit(c: float) -> WhirlEstimate:
            return reference(est, prior.name, c, zeta0, *args)

    else:
        # The whitened FRF of every line the fits can use, once (fitkit.BandData).
        f = est.freqs_hz
        reach = pair.split_hz + 2.5 * cfg.fit_halfwidth * zeta0 * peak
        data = BandData(
            est, np.flatnonzero((f >= peak - reach) & (f <= peak + reach)), force_symmetric
        )

        def fit(c: float) -> WhirlEstimate:
            return _fit_pair(est, prior.name, c, zeta0, *args, start=start, data=data)

    # The peak is one whirl (which one the data say) or the pair's centre: start from each
    # and keep the best fit.
    starts = shape.starts(peak)
    known: WhirlEstimate | None = None  # start won's full fit, from the tracked attempt
    # Only a resolved pair is tracked. A broadened one's starts lie within the model's split of
    # each other, and from its band's centre a start's fit falls, from one update to the next,
    # into the near minimum or a far one (mode_2 at 100 km/h: 191.38 Hz at reduced chi2 0.93,
    # or 199 Hz at 14): the winner among the near starts switches with it and the estimate
    # with the winner, which a tracked update cannot see. Tracked, 5 of 920 estimates of the
    # statistics' runs moved by over 0.1 of their sigma (up to 0.33) from the full search's;
    # untracked none (bench/bench_updates.py; 1.17x the CPU of a 100 km/h replay).
    if (
        band_fit is None
        and won is not None
        and cfg.refine
        and shape.resolved
        and trackable(previous, prior, shape, peak, cfg.fit_halfwidth)
    ):
        assert isinstance(previous, WhirlEstimate)
        tracked, known = _tracked(est, prior, shape, previous, starts[won[0]], won[1], args, data)
        if tracked is not None:
            return _sanity(tracked, est, prior, cfg, pair), "warm", won
    if band_fit is not None:
        fits = [fit(c) for c in starts]
        good = [i for i, e in enumerate(fits) if e.ok]
        best = min(good, key=lambda i: fits[i].chi2) if good else None
        first = fits[best] if best is not None else fits[1]
    else:
        # Scouted (monitor.scout): each start's fit at the scout's tolerance; the winner, any
        # fit tied with it, and all of them when none is good, converged fully from their
        # scouts' results, so the choice and the band it places are the full fits'.
        fits = [
            known
            if known is not None and won is not None and i == won[0]
            else _fit_pair(est, prior.name, c, zeta0, *args, data=data, tols=SCOUT_TOLERANCES)
            for i, c in enumerate(starts)
        ]

        def converge(i: int) -> WhirlEstimate:
            e = fits[i]
            x0 = shape.theta(e.backward_hz, e.forward_hz, e.damping_ratio) if e.ok else None
            return _fit_pair(est, prior.name, starts[i], zeta0, *args, start=x0, data=data)

        best = pick(fits, converge, [won[0]] if known is not None and won is not None else [])
        first = fits[best] if best is not None else fits[1]
    if cfg.refine and first.ok:
        c1 = 0.5 * (first.backward_hz + first.forward_hz)
        if band_fit is None:  # the refined fit starts from the first's result
            start = shape.theta(first.backward_hz, first.forward_hz, first.damping_ratio)
        second = fit(c1)
        if second.ok:
            first = second
    if best is None:
        return _sanity(first, est, prior, cfg, pair), "peak", None
    # How far apart the good starts' fits end (the other starts' from their scouts, to 1e-3
    # of a sigma): the reach a tracked fit's band must be settled over (_tracked).
    c_best = 0.5 * (fits[best].backward_hz + fits[best].forward_hz)
    near = fits[best].chi2 * (1.0 + SPREAD_CHI2)
    spread = max(
        abs(0.5 * (e.backward_hz + e.forward_hz) - c_best) for e in fits if e.ok and e.chi2 <= near
    )
    return _sanity(first, est, prior, cfg, pair), "peak", (best, spread)


def _tracked(
    est: FrfEstimate,
    prior: ModePrior,
    shape: PairShape,
    previous: WhirlEstimate,
    centre_hz: float,
    spread_hz: float,
    args: tuple[PairShape, TrackerConfig, float, bool, LeakageKernel | None],
    data: BandData,
) -> tuple[WhirlEstimate | None, WhirlEstimate | None]:
    """The pair tracked from the previous update: the fit on the band of the start that won
    then (``centre_hz``: the same start of this update's peak), started from the previous
    estimate, then the refined fit on the band centred on its result, started from it (skipped
    when that band has the same lines: the same minimum). The other starts' scout fits and the
    choice among them are skipped: the previous update made that choice on nearly the same
    averages (an update adds a few segments to a running average). Returns (the estimate,
    the first fit); the estimate None when a fit fails or when another start's result might
    place another band (:data:`TRACK_REACH_SIGMA`): the pair is then fitted from every start,
    the first fit (a good one) standing for its start's."""
    cfg = args[1]
    zeta0, name = prior.damping_ratio, prior.name
    x0 = shape.theta(previous.backward_hz, previous.forward_hz, previous.damping_ratio)
    first = _fit_pair(est, name, centre_hz, zeta0, *args, start=x0, data=data)
    if not first.ok:
        return None, None
    if not cfg.refine:
        return first, first
    c1 = 0.5 * (first.backward_hz + first.forward_hz)

    def lines_at(c: float) -> list[NDArray[np.intp]]:
        band = pair_band(est, c, zeta0, shape, cfg)
        return [np.array([], dtype=np.intp)] if isinstance(band, str) else [band[0]]

    # Another start's fit ends a fraction of a sigma away: its refined band must be this one.
    reach = max(TRACK_REACH_SIGMA * first.sigma_hz * shape.pair.ratio, SPREAD_MARGIN * spread_hz)
    if not settled(lines_at, c1, reach):
        return None, first
    if not np.array_equal(lines_at(centre_hz)[0], lines_at(c1)[0]):
        x1 = shape.theta(first.backward_hz, first.forward_hz, first.damping_ratio)
        second = _fit_pair(est, name, c1, zeta0, *args, start=x1, data=data)
        if second.ok:
            return second, first
    return first, first


def track_mode(
    est: FrfEstimate,
    prior: ModePrior,
    pair: WhirlPrior | None,
    config: TrackerConfig | None = None,
    window_factor: float = 1.0,
    force_symmetric: bool = False,
    kernel: LeakageKernel | None = None,
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
) -> ModeEstimate:
    """:func:`fit_whirl_pair` at speed; the tracker's :func:`fit_mode`, unchanged, without a
    speed or at speed 0."""
    if pair is None or pair.speed_mps == 0.0 or pair.split_hz == 0.0:
        return fit_mode(est, prior, config, window_factor, force_symmetric, kernel)
    return fit_whirl_pair(
        est, prior, pair, config, window_factor, force_symmetric, kernel, resolve_factor
    )


class WhirlTracker:
    """The tracker at speed: each mode of ``tracker`` (a :class:`ResonanceTracker`) fitted as
    its whirl pair (:func:`fit_whirl_pair`) with the pairs of the model of ``wheelset`` /
    ``model`` (:class:`model.rotor.RotatingWheelset`) at the given speed; without a speed or at
    speed 0 exactly ``tracker.update``."""

    SPEED_STEP = ModelPairs.SPEED_STEP

    def __init__(
        self,
        tracker: ResonanceTracker,
        wheelset: WheelsetParams,
        model: ModelParams,
        resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
    ) -> None:
        self.tracker = tracker
        self.wheelset = wheelset
        self.model = model
        self.resolve_factor = resolve_factor
        #: The model's pairs by speed (also the output-only tracker's, monitor.oma).
        self.model_pairs = ModelPairs(wheelset, model, len(tracker.priors))
        #: Per mode: (time, (index, spread)) of the start that won the last pair fit, tracked
        #: at the next update when the tracker's previous estimate is that fit's (`_tracked`).
        self._won: dict[str, tuple[float, tuple[int, float]]] = {}

    def pairs(self, speed_mps: float) -> list[WhirlPrior]:
        """The model's pairs of the tracked modes at ``speed_mps`` (cached)."""
        return self.model_pairs(speed_mps)

    def update(
        self, est: FrfEstimate, speed_mps: float | None, force_symmetric: bool = False
    ) -> list[ModeEstimate]:
        """One estimate per prior, in prior order (at speed: :class:`WhirlEstimate`)."""
        if speed_mps is None or not at_speed(speed_mps):
            return self.tracker.update(est, force_symmetric)
        t = self.tracker
        out: list[ModeEstimate] = []
        for p, pair in zip(t.priors, self.pairs(speed_mps), strict=True):
            if pair.speed_mps == 0.0 or pair.split_hz == 0.0:
                out.append(track_mode(est, p, pair, t.config, t.window_factor, force_symmetric,
                                      t.kernel, self.resolve_factor))  # fmt: skip
                continue
            previous = t.previous.get(p.name)
            won = self._won.get(p.name)
            e, how, best = _fit_whirl_pair(
                est, p, pair, t.config, t.window_factor, force_symmetric, t.kernel,
                self.resolve_factor, None, previous,
                won[1] if won is not None and previous is not None and won[0] == previous.t
                else None,
            )  # fmt: skip
            if how:
                t.starts[how] += 1
            if best is not None and e.ok:
                self._won[p.name] = (e.t, best)
            else:
                self._won.pop(p.name, None)
            out.append(e)
        return out
