"""The output-only fit of one mode (or its whirl pair) on one band of the output spectrum: the
modal filter, the weighted variable-projection fit with the excitation's colour, the background
and the leakage kernel, lines from the data left out (docs/output-only.md, docs/rotation.md).
Where the band goes (the coarse peak, the pair's starts, tracking, the residue models' average)
is :mod:`.mode`'s.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigh
from scipy.linalg.lapack import dpotrf, dpotrs

from ..fitkit import (
    LeakageKernel,
    ModeTerm,
    failed_estimate,
    finite,
    fit_in_bounds,
)
from ..pairs import (
    PairShape,
    WhirlEstimate,
    WhirlPrior,
)
from ..tracker import (
    ModeEstimate,
    ModePrior,
    TrackerConfig,
)
from .lines import clusters, grow, spikes
from .spectrum import OmaConfig, OutputSpectrum

__all__ = [
    "OUTPUT_ONLY",
    "OutputModeEstimate",
    "OutputWhirlEstimate",
    "band_selections",
    "failed_fit",
    "fit_band",
    "pair_parameters",
]

#: The method's name in statuses, reports, plots and baselines.
OUTPUT_ONLY = "output_only"


# --- the fit ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class OutputModeEstimate(ModeEstimate):
    """A :class:`~wheelset_monitor.monitor.tracker.ModeEstimate` from the output-only fit, plus
    ``lines_hz`` (centres of the narrow lines excluded from the fit band: from the speed or
    the data), ``excluded_points`` (lines not fitted), ``speed_mps`` and ``method``.
    ``coherence`` is the mode's dominance at f_n (module docstring)."""

    lines_hz: tuple[float, ...] = ()
    excluded_points: int = 0
    speed_mps: float = math.nan
    method: str = OUTPUT_ONLY


@dataclass(frozen=True)
class OutputWhirlEstimate(OutputModeEstimate, WhirlEstimate):
    """An output-only estimate of a turning mode fitted as its whirl pair: ``frequency_hz`` /
    ``sigma_hz`` the at-rest equivalent, ``backward_hz``, ``forward_hz``, ``sigma_split_hz``,
    ``resolved``, ``ratio`` as the FRF fit's (:class:`monitor.pairs.WhirlEstimate`)."""


def failed_fit(
    name: str, message: str, spec: OutputSpectrum | None, pair: WhirlPrior | None = None
) -> OutputModeEstimate:
    v = spec.speed_mps if spec is not None else math.nan
    if pair is not None:
        return failed_estimate(
            OutputWhirlEstimate, name, message, spec, OUTPUT_ONLY, speed_mps=v, ratio=pair.ratio
        )
    return failed_estimate(OutputModeEstimate, name, message, spec, OUTPUT_ONLY, speed_mps=v)


@dataclass
class _Band:
    f: NDArray[np.float64]
    s: NDArray[np.float64]
    nd: NDArray[np.float64]
    use: NDArray[np.bool_]
    centre: float
    half: float


@dataclass
class _Fit:
    theta: NDArray[np.float64]  # (f_n, zeta) or the pair's parameters (PairShape)
    cov: NDArray[np.float64]  # their covariance, times the window's correlation factor
    sd: NDArray[np.float64]  # sqrt of its diagonal
    model: NDArray[np.float64]  # on the whole band
    chi2: float
    ok: bool
    message: str
    dominance: float


#: Stopping tolerances of the output-only fits' Levenberg-Marquardt runs. xtol bounds the last
#: step in the scaled parameters (frequencies in units of zeta f, about 50 of them in the
#: norm): 1e-6 is a step below 1e-4 zeta f, under 1 % of a sigma; ftol 1e-8 a relative change
#: of the sum of squares (a few hundred) of about 1e-6, a move of 1e-3 sigma at most. Against
#: 1e-10 / 1e-12: 10-14 % less replay time (docs/performance.md).
_PAIR_TOLS: dict[str, Any] = {"xtol": 1e-6, "ftol": 1e-8, "gtol": 1e-12, "max_nfev": 200}
#: ... and of the bounded fit that decides when that run's minimum is not inside the bounds.
#: Those are the runs that end on or near a bound, where whether the fit hit it (and is set
#: aside, e.g. the free residue ratio at its limit for the equal residues' fit) decides the
#: estimate: at 1e-6 / 1e-8 a trust-region run stopped short of a bound the tight one reaches,
#: and an output-only update moved by 0.32 of its sigma (40 km/h, 60 s, seed 400017;
#: test_output_only_bounded_fits_are_tight). With these, the statistics' runs (20 seeds x 60 s
#: at 0-160 km/h, 10 x 300 s at 0 and 100 km/h, every 2 s) are within 1.6e-3 of their sigmas
#: of the tight tolerances throughout, for 2.5 % more replay time.
_BOUNDED_TOLS: dict[str, Any] = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 200}
#: Bounds of the log of the forward whirl's residue relative to the backward one's.
_LOG_RATIO_BOUND = 0.5


def pair_parameters(shape: PairShape) -> int:
    """Nonlinear parameters of the pair's shape (the residue ratio's log after them when
    free)."""
    return (3 if shape.resolved else 2) + (1 if shape.free_residues else 0)


def _mode_terms(
    theta: NDArray[np.float64], w: NDArray[np.float64], shape: PairShape | None
) -> NDArray[np.float64]:
    """|D(w)|^2 of one mode; for the whirl pair of ``shape`` (..., 2): |D|^2 and Re D of
    D = (d_b + r d_f) / 2, r = 1 (equal residues: an unresolved pair) or r = exp(theta[-1])
    (``free_residues``). The pair's spectrum is S |D + R|^2: |D|^2 and the interference
    2 Re(D conj(R)) with the smooth background R, whose Im part is nearly |D|^2 again."""
    if shape is None:
        wn = 2.0 * np.pi * theta[0]
        z = theta[1]
        return np.asarray(w**4 / ((wn**2 - w**2) ** 2 + (2.0 * z * wn * w) ** 2))
    fb, ff, _ = shape.whirls(theta)
    r = math.exp(float(theta[-1])) if shape.free_residues else 1.0
    z = float(theta[-2] if shape.free_residues else theta[-1])
    wb, wf = 2.0 * np.pi * fb, 2.0 * np.pi * ff
    d = 0.5 * (
        w**2 / (wb**2 - w**2 + 2j * z * wb * w) + r * w**2 / (wf**2 - w**2 + 2j * z * wf * w)
    )
    return np.stack([d.real**2 + d.imag**2, d.real], axis=-1)


def _pair_terms_jac(
    theta: NDArray[np.float64],
    w: NDArray[np.float64],
    shape: PairShape,
    w2: NDArray[np.float64] | None = None,
    out: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """(|D|^2, Re D) of the pair (as :func:`_mode_terms`) and their derivatives in theta:
    (m, 2 + 2 n), the derivatives of |D|^2 in columns 2..2+n, of Re D after them (into
    ``out`` when given; ``w2`` = w^2 when known). With d = w^2 / den, den = w_n^2 - w^2 +
    2i z w_n w: dd/dw_n = -(d / den) (2 w_n + 2i z w), dd/dz = -(d / den) 2i w_n w;
    d|D|^2 = 2 Re(conj(D) dD). The whirls' frequencies depend on theta as
    :meth:`PairShape.whirls`: resolved fb, ff = c -/+ s / 2; unresolved d fb = d ff =
    g / ((fb + ff) / 2) d g."""
    fb, ff, g = shape.whirls(theta)
    free = shape.free_residues
    r = math.exp(float(theta[-1])) if free else 1.0
    z = float(theta[-2] if free else theta[-1])
    n = theta.size
    iz = n - 2 if free else n - 1  # the damping's index
    if w2 is None:
        w2 = w * w
    wb, wf = 2.0 * np.pi * fb, 2.0 * np.pi * ff
    hr = 0.5 * r  # the forward whirl's weight in D = (d_b + r d_f) / 2
    zw = (2j * z) * w
    inv_b = 1.0 / ((wb * wb - w2) + wb * zw)
    inv_f = 1.0 / ((wf * wf - w2) + wf * zw)
    d_b = w2 * inv_b
    d_f = w2 * inv_f
    q_b = d_b * inv_b
    q_f = d_f * inv_f
    dsum = 0.5 * d_b + hr * d_f
    # 2 pi x weight x dd/dw_n of each whirl: dD/df of its frequency.
    a_b = (-np.pi) * q_b * (2.0 * wb + zw)
    a_f = (-2.0 * np.pi * hr) * q_f * (2.0 * wf + zw)
    dD = np.empty((n, w.size), dtype=complex)
    if shape.resolved:
        dD[0] = a_b + a_f
        dD[1] = 0.5 * (a_f - a_b)
    else:
        dD[0] = (g / (0.5 * (fb + ff))) * (a_b + a_f)
    dD[iz] = (-1j) * (wb * q_b + (2.0 * hr * wf) * q_f) * w
    if free:  # d/d ln r of r d_f / 2
        dD[-1] = hr * d_f
    if out is None:
        out = np.empty((w.size, 2 + 2 * n))
    out[:, 0] = dsum.real**2 + dsum.imag**2
    out[:, 1] = dsum.real
    out[:, 2 : 2 + n] = (2.0 * (dsum.conj()[None, :] * dD).real).T
    out[:, 2 + n :] = dD.real.T
    return out


def _spd_solve(
    gram: NDArray[np.float64], factor: NDArray[np.float64] | None, rhs: NDArray[np.float64]
) -> NDArray[np.float64]:
    """gram^-1 rhs by its Cholesky ``factor`` (LAPACK dpotrf); LU when it has none (not
    numerically positive definite: np.linalg.solve, which raises LinAlgError when singular)."""
    if factor is not None:
        x, info = dpotrs(factor, rhs)
        if info == 0:
            return np.asarray(x)
    return np.asarray(np.linalg.solve(gram, rhs))


def _fit(
    band: _Band,
    zeta0: float,
    kernel: LeakageKernel | None,
    window_factor: float,
    shape: PairShape | None = None,
    passes: int = 3,
    reference: bool = False,
    start: NDArray[np.float64] | None = None,
) -> _Fit:
    """Weighted VarPro fit on ``band.use`` of one mode (``shape`` None: theta (f_n, zeta)) or
    of its whirl pair (theta of ``shape``). ``reference``: a pair's smoothed terms summed line
    by line (the former path, for the tests). ``start``: a pair's parameters to start the
    first pass from (default the band's centre and ``zeta0``; a free residue ratio from 1)."""
    use = band.use
    f_all = band.f
    w_all = 2.0 * np.pi * f_all
    wc = 2.0 * np.pi * band.centre
    scale_w = 2.0 * np.pi * band.half
    if kernel is not None:
        nu = 2.0 * np.pi * kernel[0][None, :]
        kw = kernel[1][None, :]
    s = band.s[use]
    nd = band.nd[use]
    w_use = w_all[use]
    # A pair's kernel-smoothed terms on the band's lines from one fine grid (the tracker's
    # ModeTerm grid: every line + kernel offset is a grid point; 2 m + 15 points instead of
    # 17 m), summed per line over a strided window: the same sums in another order.
    grid = None
    if shape is not None and kernel is not None and not reference:
        grid = ModeTerm(w_all, kernel)
    if grid is not None and not grid.stride:
        grid = None
    smoothed: dict[bytes, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    if grid is not None:
        assert kernel is not None
        assert shape is not None
        # The terms on the grid are written into one buffer, seen through one strided window.
        grid_terms = np.empty((grid.wg.size, 2 + 2 * pair_parameters(shape)))
        window = np.lib.stride_tricks.sliding_window_view(grid_terms, kernel[1].size, axis=0)
        grid_win = window[:: grid.stride]

    def pair_terms(theta: NDArray[np.float64], used: bool = False) -> NDArray[np.float64]:
        """K * (|D|^2, Re D) and their derivatives on all the band's lines (m, 2 + 2 n), for
        the last theta; ``used``: on the fitted lines only (``band.use``)."""
        assert grid is not None
        assert kernel is not None
        assert shape is not None
        key = theta.tobytes()
        hit = smoothed.get(key)
        if hit is None:
            # (G, 2 + 2 n): terms, derivatives
            _pair_terms_jac(theta, grid.wg, shape, grid.wg2, grid_terms)
            whole = np.asarray(grid_win @ kernel[1])  # (m, 2 + 2 n)
            hit = (whole, whole[use])
            smoothed.clear()
            smoothed[key] = hit
        return hit[1] if used else hit[0]

    def basis(theta: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
        x = (w - wc) / scale_w
        if shape is not None:  # a pair: |D|^2, Re D, 1, x
            if grid is not None and (w is w_all or w is w_use):
                t = pair_terms(theta, w is w_use)[:, :2]
            elif kernel is None:
                t = _mode_terms(theta, w, shape)
            else:
                t = np.sum(kw[:, :, None] * _mode_terms(theta, w[:, None] + nu, shape), axis=1)
            return np.stack([t[:, 0], t[:, 1], np.ones_like(w), x], axis=1)
        if kernel is None:
            p = _mode_terms(theta, w, shape)
            px = p * x
        else:
            wj = w[:, None] + nu
            pj = _mode_terms(theta, wj, shape)
            p = np.sum(kw * pj, axis=1)
            px = np.sum(kw * pj * ((wj - wc) / scale_w), axis=1)
        return np.stack([p, px, np.ones_like(w), x], axis=1)

    sigma = np.maximum(s, 1e-300) / np.sqrt(nd)  # first pass: the data's own level
    nan2 = np.full(2, np.nan)
    if shape is None:
        theta = np.array([band.centre, zeta0])
        lo_b = np.array([band.centre - 0.75 * band.half, 1e-4])
        hi_b = np.array([band.centre + 0.75 * band.half, 0.3])
        theta = np.clip(theta, lo_b, hi_b)
        x_scale = np.array([zeta0 * band.centre, zeta0])
    else:
        edge = band.half - shape.split_hz / 2  # the single mode's half-width
        inner = (band.centre - band.half + 0.25 * edge, band.centre + band.half - 0.25 * edge)
        theta, lo_b, hi_b, x_scale = shape.start(band.centre, zeta0, inner)
        if shape.free_residues:
            lim = _LOG_RATIO_BOUND
            theta, lo_b = np.append(theta, 0.0), np.append(lo_b, -lim)
            hi_b, x_scale = np.append(hi_b, lim), np.append(x_scale, 0.1)
        if not np.all(lo_b < hi_b):
            return _Fit(theta, np.diag(nan2), nan2, np.full(f_all.size, np.nan), math.nan,
                        False, "fit band too narrow for the pair", 0.0)  # fmt: skip
        if start is not None:
            x0 = np.asarray(start, dtype=float)
            if x0.size == theta.size - 1:  # the residue ratio's log from 0 (r = 1)
                x0 = np.append(x0, 0.0)
            theta = np.clip(x0, lo_b, hi_b)
    sol: Any = None
    coef: NDArray[np.float64] = np.zeros(4)
    for _ in range(passes):
        inv_sig = 1.0 / sigma
        rhs = s * inv_sig

        # The projection at the last theta (c = A^+ y, e = y - A c), shared by the residual
        # and the Jacobian (MINPACK asks for the Jacobian where it just evaluated).
        last: dict[bytes, tuple[Any, ...]] = {}

        # The background's columns (1, x) of the weighted design: the same at every theta.
        a_fixed = np.stack([inv_sig, ((w_use - wc) / scale_w) * inv_sig], axis=1)
        a_buf = np.empty((w_use.size, 4))
        a_buf[:, 2:] = a_fixed

        def project(th: NDArray[np.float64], inv_sig: NDArray[np.float64] = inv_sig,
                    rhs: NDArray[np.float64] = rhs, a_buf: NDArray[np.float64] = a_buf,
                    last: dict[bytes, tuple[Any, ...]] = last) -> tuple[Any, ...]:  # fmt: skip
            key = th.tobytes()
            hit = last.get(key)
            if hit is None:
                # The normal equations of the equilibrated columns (unit norms; four columns,
                # so the Gram matrix's condition is the square of a small one): one Cholesky
                # factor, kept for the Jacobian.
                if grid is not None:
                    np.multiply(pair_terms(th, True)[:, :2], inv_sig[:, None], out=a_buf[:, :2])
                    a = finite(a_buf)
                else:
                    a = finite(basis(th, w_use) * inv_sig[:, None])
                sc = 1.0 / np.maximum(np.sqrt(np.einsum("ij,ij->j", a, a)), 1e-300)
                a_s = a * sc
                gram = a_s.T @ a_s
                chol, info = dpotrf(gram)
                factor = chol if info == 0 else None
                c_s = _spd_solve(gram, factor, a_s.T @ rhs)
                hit = (a_s, sc, gram, c_s * sc, rhs - a_s @ c_s, factor)
                last.clear()
                last[key] = hit
            return hit

        Projection = Callable[..., tuple[Any, ...]]

        def resid(th: NDArray[np.float64], project: Projection = project) -> NDArray[np.float64]:
            return np.array(project(th)[4])

        def jacobian(th: NDArray[np.float64], inv_sig: NDArray[np.float64] = inv_sig,
                     project: Projection = project) -> NDArray[np.float64]:  # fmt: skip
            # The exact variable-projection Jacobian (Golub & Pereyra 1973): with c = A^+ y,
            # e = y - A c, G = A^T A: de/dth_j = -(P_perp dA_j c + A G^-1 dA_j^T e)
            # = -(u_j + A G^-1 (dA_j^T e - A^T u_j)), u_j = dA_j c; here A = A_s S^-1 with
            # A_s's columns of unit norm (S = diag(sc)): A G^-1 w = A_s G_s^-1 (S w).
            t = pair_terms(th, True)
            nt = th.size
            a_s, sc, gram, c, e, factor = project(th)
            dt0 = t[:, 2 : 2 + nt] * inv_sig[:, None]  # d(column |D|^2) (n_use, nt)
            dt1 = t[:, 2 + nt :] * inv_sig[:, None]  # d(column Re D)
            u = dt0 * c[0] + dt1 * c[1]  # dA_j c
            w = -(a_s.T @ u)  # S (dA^T e - A^T u)
            w[0] += sc[0] * (e @ dt0)
            w[1] += sc[1] * (e @ dt1)
            return np.asarray(-(u + a_s @ _spd_solve(gram, factor, w)))

        try:
            # Levenberg-Marquardt first with the exact Jacobian (on the kernel grid), else the
            # bounded fit with finite differences
            jac_arg = "2-point" if grid is None else jacobian
            sol = fit_in_bounds(
                resid,
                jac_arg,
                theta,
                lo_b,
                hi_b,
                x_scale,
                _PAIR_TOLS,
                lm_first=grid is not None,
                bounded_tols=_BOUNDED_TOLS,
            )
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
            # A fit that cannot be computed (also after the bounded fit) is rejected with its
            # reason, never an exception out of the pipeline (issue 20).
            return _Fit(theta, np.diag(nan2), nan2, np.full(f_all.size, np.nan), math.nan,
                        False, f"fit failed ({type(err).__name__}: {err})", 0.0)  # fmt: skip
        theta = sol.x
        a = basis(theta, w_use) * inv_sig[:, None]
        coef = np.asarray(np.linalg.lstsq(a, rhs, rcond=None)[0], dtype=float)
        model = basis(theta, w_use) @ coef
        sigma = np.maximum(np.abs(model), 1e-300) / np.sqrt(nd)
    assert sol is not None
    model_all = basis(theta, w_all) @ coef
    jac = sol.jac
    dof = max(sol.fun.size - coef.size - theta.size, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return _Fit(theta, np.diag(nan2), nan2, model_all, chi2, False,
                    "singular fit (no resonance in the band?)", 0.0)  # fmt: skip
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * math.sqrt(window_factor)
    at_bound = bool(np.any(np.isclose(theta, lo_b, rtol=0, atol=1e-9 * np.abs(lo_b) + 1e-12)))
    at_bound |= bool(np.any(np.isclose(theta, hi_b, rtol=0, atol=1e-9 * np.abs(hi_b) + 1e-12)))
    # Dominance at f_n (a pair: the mean over its whirls): the mode term's share of the model.
    at = [float(theta[0])] if shape is None else list(shape.whirls(theta)[:2])
    b0 = basis(theta, 2.0 * np.pi * np.asarray(at))
    total = b0 @ coef
    n_mode = coef.size - 2  # all but the background's (1, x)
    mode = b0[:, :n_mode] @ coef[:n_mode]
    positive = coef[0] > 0 if shape is None else bool(np.all(mode > 0) and coef[0] > 0)
    ok = bool(sol.success) and not at_bound and bool(np.all(np.isfinite(sd))) and positive
    msg = ""
    if not ok:
        msg = "fit hit a bound" if at_bound else ("no mode term" if not positive else "fit failed")
    dom = float(np.mean(np.where(total > 0, np.clip(mode / np.where(total > 0, total, 1.0),
                                                    0.0, 1.0), 0.0)))  # fmt: skip
    return _Fit(theta, cov * window_factor, sd, model_all, chi2, ok, msg, dom)


def fit_band(
    spec: OutputSpectrum,
    prior: ModePrior,
    cfg: TrackerConfig,
    ocfg: OmaConfig,
    window_factor: float,
    kernel: LeakageKernel | None,
    centre: float,
    valid: NDArray[np.bool_],
    guard: int,
    shape: PairShape | None = None,
    quick: bool = False,
    reference: bool = False,
    start: NDArray[np.float64] | None = None,
) -> OutputModeEstimate:
    f = spec.freqs_hz
    zeta0 = prior.damping_ratio
    pair = shape.pair if shape is not None else None
    s2 = shape.split_hz / 2 if shape is not None else 0.0  # a pair widens the band by its split
    half = ocfg.fit_halfwidth * zeta0 * centre + s2
    sel, core_lines, edge_lines = band_selections(f, centre, zeta0, ocfg, shape)
    if sel.size < cfg.min_points:
        return failed_fit(prior.name, f"fit band {centre - half:.2f}-{centre + half:.2f} Hz: "
                       f"{sel.size} lines", spec, pair)  # fmt: skip
    g = spec.g[sel]
    lam1 = spec.first_eigenvalue[sel]
    use = valid[sel].copy()
    speed_masked = ~(spec.clean_fraction[sel] >= ocfg.min_clean_fraction)
    use &= ~grow(spikes(lam1, use, ocfg.spike_ratio), guard)
    # (2) modal filter: of G summed over the half-power band, the direction of the largest
    # ratio to the band's edges (background), a generalised eigenvector (principal eigenvector
    # when the edges are not usable).
    core = use & core_lines
    if np.count_nonzero(core) < 3:
        core = use
    if np.count_nonzero(use) < cfg.min_points:
        return failed_fit(prior.name, f"fit band: {np.count_nonzero(use)} clean lines", spec, pair)
    gs = np.sum(g[core], axis=0)
    gs = 0.5 * (gs + gs.conj().T)
    edge = use & edge_lines
    vec: NDArray[np.complex128]
    try:
        if np.count_nonzero(edge) < 4:
            raise np.linalg.LinAlgError("no usable band edges")
        ge = np.sum(g[edge], axis=0) / np.count_nonzero(edge) * np.count_nonzero(core)
        _, vec = eigh(gs, 0.5 * (ge + ge.conj().T))
    except (np.linalg.LinAlgError, ValueError):
        _, vec = np.linalg.eigh(gs)
    u = vec[:, -1] / np.linalg.norm(vec[:, -1])
    s = np.real(np.einsum("i,fij,j->f", u.conj(), np.nan_to_num(g), u))
    band = _Band(f[sel], s, np.maximum(spec.n_d[sel], 1e-9), use, centre, half)
    detected = np.zeros(sel.size, dtype=bool)
    fit: _Fit | None = None
    # Every round starts where the first did (from the last round's result: as many
    # evaluations, and one update of 2,719 rejected where the reference's was not).
    for _round in range(1 if quick else 4):
        if np.count_nonzero(band.use) < cfg.min_points:
            return failed_fit(prior.name, f"fit band: {np.count_nonzero(band.use)} clean lines "
                           "after line exclusion", spec, pair)  # fmt: skip
        fit = _fit(band, zeta0, kernel, window_factor, shape, 1 if quick else 3, reference,
                   start)  # fmt: skip
        model = fit.model
        if not np.all(np.isfinite(model)):
            break
        # (4) narrow lines from the data: large standardized and relative excess.
        sig = np.abs(model) / np.sqrt(band.nd)
        z = (band.s - model) / sig
        rel = (band.s - model) / np.maximum(np.abs(model), 1e-300)
        new = band.use & (z > ocfg.line_sigma) & (rel > ocfg.line_min_ratio)
        if not new.any():
            break
        grown = grow(new, guard)
        detected |= grown
        band.use = band.use & ~grown
    # Everything set aside in the band: masked from the speed, spikes, lines from the data.
    lines = clusters(band.f, ~band.use | speed_masked)
    assert fit is not None
    free = int(shape is not None and shape.free_residues)
    if not fit.ok:
        return failed_fit(prior.name, fit.message, spec, pair)
    common: dict[str, Any] = {
        "name": prior.name,
        "damping_ratio": float(
            fit.theta[1 if shape is None else pair_parameters(shape) - 1 - free]
        ),
        "sigma_damping": float(fit.sd[1 if shape is None else pair_parameters(shape) - 1 - free]),
        "coherence": fit.dominance,
        "source": OUTPUT_ONLY,
        "band_hz": (float(band.f[0]), float(band.f[-1])),
        "points": int(np.count_nonzero(band.use)),
        "chi2": fit.chi2,
        "averaged_time_s": spec.averaged_time_s,
        "t": spec.t_end,
        "ok": True,
        "message": "",
        "peak_coherence": fit.dominance,
        "lines_hz": tuple(lines),
        "excluded_points": int(sel.size - np.count_nonzero(band.use)),
        "speed_mps": spec.speed_mps,
    }
    if shape is None:
        return OutputModeEstimate(
            frequency_hz=float(fit.theta[0]), sigma_hz=float(fit.sd[0]), **common
        )
    fb, ff, _ = shape.whirls(fit.theta)
    f0, sd_f, sd_split = shape.at_rest(fit.theta, fit.cov)
    return OutputWhirlEstimate(
        frequency_hz=f0, sigma_hz=sd_f, backward_hz=fb, forward_hz=ff,
        sigma_split_hz=sd_split, resolved=shape.resolved, ratio=shape.pair.ratio, **common,
    )  # fmt: skip


def band_selections(
    f: NDArray[np.float64],
    centre: float,
    zeta0: float,
    ocfg: OmaConfig,
    shape: PairShape | None,
) -> tuple[NDArray[np.intp], NDArray[np.bool_], NDArray[np.bool_]]:
    """What a fit band centred on ``centre`` selects (:func:`fit_band`): its lines (indices of
    ``f``), and over them the half-power core and the edges of the modal filter (before the
    clean-line mask)."""
    s2 = shape.split_hz / 2 if shape is not None else 0.0  # a pair widens the band by its split
    half = ocfg.fit_halfwidth * zeta0 * centre + s2
    sel = np.flatnonzero((f >= centre - half) & (f <= centre + half))
    dist = np.abs(f[sel] - centre)
    return sel, dist <= zeta0 * centre + s2, dist >= 0.6 * (half - s2) + s2
