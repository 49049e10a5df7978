"""Resonance tracking on a running FRF estimate (docs/monitor.md, "Resonance fit").

For each mode (:func:`fit_mode`, :class:`ResonanceTracker`): (1) the coarse peak, the largest
interior maximum of sum_p |H_p|^2 (accelerance) over ``prior (1 -/+ search_fraction)``; (2) a
single-mode fit with local residual terms over ``f_peak (1 -/+ fit_halfwidth zeta_prior)``:

    H_p(w) = A_p w^2 / (w_n^2 - w^2 + 2 i zeta w_n w) + C_p + D_p (w - w_c) / w_c,

common (w_n, zeta) for all paths p, complex A_p, C_p, D_p per path eliminated by variable
projection (:class:`_VarPro`, exact Jacobian), residuals whitened with the FRF's error
covariance, the mode term convolved with the window's leakage kernel when the sample rate is
known; sigma from (J^T J)^-1 times the window's correlation factor (1.39 for Hann). The paths:
the four H1 ones when the 2 x 2 estimate is identifiable over the fit band, else the two of the
symmetric FRF (``source`` says which). The band data, kernel terms, minimiser and rejection
check are the fit kit's (:mod:`monitor.fitkit`); ``frequency_hz`` is the undamped natural
frequency of the fitted pole. Detection: :mod:`monitor.detector` (this module re-exports its
names); baseline reports: :mod:`monitor.report`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from .detector import (
    ERROR,
    LEVEL_NAMES,
    OK,
    WARN,
    Baseline,
    BaselineSource,
    DetectorConfig,
    ModeEstimate,
    ModeVerdict,
    ShiftDetector,
)
from .fitkit import (
    BandData,
    LeakageKernel,
    ModeTerm,
    coarse_peak,
    failed_estimate,
    fit_in_bounds,
    leakage_kernel,
    reject,
    sigma_bound_hz,
    too_few_averages,
    whitened,
    window_correlation_factor,
)
from .frf import FrfEstimate
from .welch import finite_param as _num

__all__ = [
    "ERROR",
    "LEVEL_NAMES",
    "OK",
    "WARM_START_FRACTION",
    "WARN",
    "Baseline",
    "BaselineSource",
    "DenseResidual",
    "DetectorConfig",
    "LeakageKernel",
    "ModeEstimate",
    "ModePrior",
    "ModeVerdict",
    "ResonanceTracker",
    "ShiftDetector",
    "TrackerConfig",
    "fit_band",
    "fit_mode",
    "leakage_kernel",
    "sigma_bound_hz",
    "window_correlation_factor",
]


@dataclass(frozen=True)
class ModePrior:
    """A tracked mode: ``name`` ("mode_1"), prior ``frequency_hz`` [Hz] and ``damping_ratio``."""

    name: str
    frequency_hz: float
    damping_ratio: float = 0.02

    def __post_init__(self) -> None:
        f = _num(f"tracker.{self.name}.prior_hz", self.frequency_hz)
        z = _num(f"tracker.{self.name}.damping_ratio", self.damping_ratio)
        if not f > 0.0:
            raise ParameterError(f"parameter tracker.{self.name}.prior_hz: must be > 0, got {f}")
        if not 0.0 < z < 0.5:
            raise ParameterError(
                f"parameter tracker.{self.name}.damping_ratio: must be in (0, 0.5), got {z}"
            )
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "damping_ratio", z)


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the resonance fit.

    - ``search_fraction`` (0.15): coarse search band prior (1 -/+ this).
    - ``fit_halfwidth`` (3.0): half-width of the fit band in units of zeta_prior f (3 ->
      +/- 6 % at zeta 2 %: three half-power half-bandwidths).
    - ``min_points`` (8): fewest lines in the fit band.
    - ``refine`` (True): re-centre the band on the fitted frequency and fit once more.
    - ``min_averages`` (6.0): no fit below this many independent averages n_d (well above
      the two inputs and four paths of the 2 x 2 FRF): from fewer, the estimated error
      covariance of the FRF is near-singular (2 segments: rank-deficient residual spectra,
      coherence ~ 1) and the whitened fit returns a wrong frequency with a sigma of 1e-7 Hz;
      at n_d 3-5 the sigma is still 3-10x too small (chi2 4-15). 6 is reached after 16 s
      with 4 s segments at 50 % overlap (18 s with a 20 s exponential memory).
    - ``max_chi2`` (10.0): a fit with a larger reduced chi-square is rejected (the model or
      the error covariance does not describe the data: its sigma would be meaningless).
    - ``sigma_floor_factor`` (0.1): a fit whose sigma_hz is below this fraction of the bound
      sqrt(B / (3 T SNR_pk)) (B = 2 zeta f, T the averaged time, SNR_pk from the best
      coherence of the fit band, capped at 1e6) is rejected: no data allow it.
    """

    search_fraction: float = 0.15
    fit_halfwidth: float = 3.0
    min_points: int = 8
    refine: bool = True
    min_averages: float = 6.0
    max_chi2: float = 10.0
    sigma_floor_factor: float = 0.1

    def __post_init__(self) -> None:
        s = _num("tracker.search_fraction", self.search_fraction)
        h = _num("tracker.fit_halfwidth", self.fit_halfwidth)
        if not 0.0 < s < 0.5:
            raise ParameterError(
                f"parameter tracker.search_fraction: must be in (0, 0.5), got {s}"
            )
        if not 0.5 <= h <= 20.0:
            raise ParameterError(f"parameter tracker.fit_halfwidth: must be in [0.5, 20], got {h}")
        if isinstance(self.min_points, bool) or not isinstance(self.min_points, int):
            raise ParameterError(
                f"parameter tracker.min_points: expected an integer, got {self.min_points!r}"
            )
        if self.min_points < 5:
            raise ParameterError(
                f"parameter tracker.min_points: must be >= 5, got {self.min_points}"
            )
        object.__setattr__(self, "search_fraction", s)
        object.__setattr__(self, "fit_halfwidth", h)
        n_min = _num("tracker.min_averages", self.min_averages)
        c_max = _num("tracker.max_chi2", self.max_chi2)
        floor = _num("tracker.sigma_floor_factor", self.sigma_floor_factor)
        if not n_min >= 1.0:
            raise ParameterError(f"parameter tracker.min_averages: must be >= 1, got {n_min}")
        if not c_max > 0.0:
            raise ParameterError(f"parameter tracker.max_chi2: must be > 0, got {c_max}")
        if not 0.0 <= floor <= 1.0:
            raise ParameterError(
                f"parameter tracker.sigma_floor_factor: must be in [0, 1], got {floor}"
            )
        object.__setattr__(self, "min_averages", n_min)
        object.__setattr__(self, "max_chi2", c_max)
        object.__setattr__(self, "sigma_floor_factor", floor)


#: Stopping tolerances of the fit (scipy least_squares' xtol, ftol, gtol; max_nfev).
TOLERANCES: dict[str, Any] = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 200}
#: Those of the first fit started from the previous update's estimate, which only places the
#: band of the second (its error stays below ~xtol f_n; `_warm_fits`).
SCOUT_TOLERANCES: dict[str, Any] = {"xtol": 1e-6, "ftol": 1e-8, "gtol": 1e-12, "max_nfev": 200}
#: Those of the fits started from a known solution (the previous update's, the scout's): the
#: result within ~1e-5 of its sigma of the minimum (the fit from the band centre stops within
#: ~1e-6 sigma, `TOLERANCES`).
WARM_TOLERANCES: dict[str, Any] = {"xtol": 1e-8, "ftol": 1e-10, "gtol": 1e-12, "max_nfev": 200}


#: A residual of the band fit built from (w [rad/s] (m,), kernel, whitening W (m, P, P),
#: whitened data (m, P), background slope (m,)): theta (f_n, zeta) -> residual (the tests'
#: dense reference; :func:`fit_band`'s ``dense``).
DenseResidual = Callable[
    [
        NDArray[np.float64],
        LeakageKernel | None,
        NDArray[np.complex128],
        NDArray[np.complex128],
        NDArray[np.float64],
    ],
    Callable[[NDArray[np.float64]], NDArray[np.float64]],
]


def _failed(name: str, message: str, est: FrfEstimate | None) -> ModeEstimate:
    return failed_estimate(ModeEstimate, name, message, est)


def _sanity(
    e: ModeEstimate, est: FrfEstimate, prior: ModePrior, cfg: TrackerConfig
) -> ModeEstimate:
    """:func:`fitkit.reject` of the tracker's fits."""
    return reject(e, prior, cfg, est.averaged_time_s, lambda m: _failed(e.name, m, est))


def fit_band(
    est: FrfEstimate,
    name: str,
    centre_hz: float,
    zeta0: float,
    cfg: TrackerConfig,
    window_factor: float,
    force_symmetric: bool,
    kernel: LeakageKernel | None = None,
    dense: DenseResidual | None = None,
    start: tuple[float, float] | None = None,
    data: BandData | None = None,
    tols: dict[str, Any] | None = None,
) -> ModeEstimate:
    """Fit one mode over the band centred on ``centre_hz``: the projected residual from the
    per-line normal equations with the exact Golub-Pereyra Jacobian (:class:`_VarPro`),
    Levenberg-Marquardt first; ``dense``: the residual it builds instead, with scipy's bounded
    finite-difference fit (the tests' reference, test/unit/monitor/tracker_reference.py).
    ``start``: (f [Hz], zeta) to start the iterations from (default: the band's centre and
    ``zeta0``). ``data``: the whitened FRF of
    lines around the band (`BandData`, the same numbers per line), else computed here.
    ``tols``: stopping tolerances (default :data:`TOLERANCES`)."""
    f = est.freqs_hz
    half = cfg.fit_halfwidth * zeta0 * centre_hz
    band = (centre_hz - half, centre_hz + half)
    sel = np.flatnonzero((f >= band[0]) & (f <= band[1]))
    if sel.size < cfg.min_points:
        return _failed(name, f"fit band {band[0]:.2f}-{band[1]:.2f} Hz: {sel.size} lines", est)
    part = data.sub(sel) if data is not None else None
    if part is None:
        part_or_why = whitened(est, sel, force_symmetric)
        if isinstance(part_or_why, str):
            return _failed(name, part_or_why, est)
        part = part_or_why
    h, _, coh, source, wmat, hw, qf, uf = part
    npath = h.shape[1]
    w = 2.0 * np.pi * f[sel]
    wc = 2.0 * np.pi * centre_hz
    scale_w = 2.0 * np.pi * half
    slope = (w - wc) / scale_w

    x0 = np.array([centre_hz, zeta0] if start is None else start)
    lo_b = np.array([band[0] + 0.25 * half, 1e-4])
    hi_b = np.array([band[1] - 0.25 * half, 0.3])
    x0 = np.clip(x0, lo_b, hi_b)
    if dense is not None:
        fun: Callable[[NDArray[np.float64]], NDArray[np.float64]] = dense(
            w, kernel, wmat, hw, slope
        )
        jac_arg: Any = "2-point"
    else:
        vp = _VarPro(wmat, qf, uf, hw, slope, ModeTerm(w, kernel))
        fun, jac_arg = vp.residual, vp.jacobian
    x_scale = np.array([zeta0 * centre_hz, zeta0])
    tols = TOLERANCES if tols is None else tols
    try:
        # Levenberg-Marquardt without bounds first (not for a dense residual): a fraction of
        # the cost of the bounded trust-region method per iteration.
        sol = fit_in_bounds(
            fun, jac_arg, x0, lo_b, hi_b, x_scale, tols,
            lm_first=dense is None, final_jac=tols is not SCOUT_TOLERANCES,
        )  # fmt: skip
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as err:
        return _failed(name, f"fit failed ({err})", est)
    jac = sol.jac
    n_lin = 6 * npath
    dof = max(sol.fun.size - n_lin - 2, 1)
    chi2 = float(np.sum(sol.fun**2)) / dof
    try:
        cov = np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        return _failed(name, "singular fit (no resonance in the band?)", est)
    sd = np.sqrt(np.clip(np.diag(cov), 0.0, None)) * math.sqrt(window_factor)
    fn, zeta = float(sol.x[0]), float(sol.x[1])
    # Within 1e-9 relative (+ 1e-12) of a bound (np.isclose with rtol 0, without its overhead).
    at_bound = bool(np.any(np.abs(sol.x - lo_b) <= 1e-9 * np.abs(lo_b) + 1e-12))
    at_bound |= bool(np.any(np.abs(sol.x - hi_b) <= 1e-9 * np.abs(hi_b) + 1e-12))
    ok = bool(sol.success) and not at_bound and math.isfinite(sd[0])
    msg = "" if ok else ("fit hit a bound" if at_bound else f"fit: {sol.message}")
    return ModeEstimate(
        name=name,
        frequency_hz=fn,
        sigma_hz=float(sd[0]),
        damping_ratio=zeta,
        sigma_damping=float(sd[1]),
        coherence=float(np.mean(coh)),
        source=source,
        band_hz=(float(f[sel[0]]), float(f[sel[-1]])),
        points=int(sel.size),
        chi2=chi2,
        averaged_time_s=est.averaged_time_s,
        t=est.t_end,
        ok=ok,
        message=msg,
        peak_coherence=float(np.max(coh)),
    )


class _VarPro:
    """The variable-projection residual of `fit_band` and its exact Jacobian, in complex form.

    Whitened data y_f = W_f h_f, design G: rows (f, q), columns (p, k), G = W_f[q, p] b_k(f)
    with b = (d(theta), 1, s). The linear parameters c (3P complex) solve the normal equations
    N c = G^H y with N[(p, k), (p', k')] = sum_f Q_f[p, p'] conj(b_k) b_k', Q_f = W_f^H W_f
    (only the blocks with d depend on theta), G^H y = sum_f conj(b_k) Q_f h_f. The residual
    e = y - G c is returned as (Re e, Im e) in the row order of the dense real form: the real
    block form of a complex least-squares problem is the same problem. Jacobian (Golub &
    Pereyra 1973, exact): de/dtheta_k = -P_perp dG_k c - G N^-1 dG_k^H e with dG_k = W_f[q, p]
    d'_k(f) in the d column only, i.e. -v_k + G N^-1 (G^H v_k - dG_k^H e), v_k = W_f a d'_k.
    """

    def __init__(
        self,
        wmat: NDArray[Any],
        q: NDArray[np.complex128],
        u: NDArray[np.complex128],
        hw: NDArray[np.complex128],
        slope: NDArray[np.float64],
        term: ModeTerm,
    ) -> None:
        m, npath = hw.shape
        self.m, self.npath = m, npath
        self.wmat, self.hw, self.slope = wmat, hw, slope
        self.term = term
        self.q = q  # Q_f = W_f^H W_f (m, P, P)
        self.qflat = q.reshape(m, npath * npath)
        self.u = u  # Q_f h_f
        # Constant blocks of N (k, k' in {1, s}) and of G^H y.
        nmat = np.zeros((3, npath, 3, npath), dtype=complex)
        s1 = np.ones(m)
        # sum_f b_i b_j Q_f for b in (1, s): one product for the four blocks.
        const = (np.stack([s1, slope, slope, slope * slope]) @ self.qflat).reshape(
            2, 2, npath, npath
        )
        nmat[1:, :, 1:, :] = const.transpose(0, 2, 1, 3)
        self.nmat = nmat
        ghy = np.zeros((3, npath), dtype=complex)
        ghy[1] = self.u.sum(axis=0)
        ghy[2] = slope @ self.u
        self.ghy = ghy
        self.wmat_c = wmat.conj()
        self.basis = np.stack([np.zeros(m), s1, slope], axis=1).astype(complex)  # (m, 3)
        self._theta: NDArray[np.float64] | None = None
        self._jac: NDArray[np.float64] | None = None

    def _update(self, theta: NDArray[np.float64]) -> None:
        if self._theta is not None and np.array_equal(theta, self._theta):
            return
        d, dd = self.term(float(theta[0]), float(theta[1]))
        npath = self.npath
        b = self.basis.copy()  # (m, 3): d, 1, s
        b[:, 0] = d
        dc = d.conj()
        # The theta-dependent blocks N[(0, p), (k, p')] = sum_f conj(d) b_k Q_f[p, p'].
        blk = ((dc[:, None] * b).T @ self.qflat).reshape(3, npath, npath)
        nmat = self.nmat.copy()
        nmat[0] = blk.transpose(1, 0, 2)
        nmat[1:, :, 0, :] = blk[1:].conj().transpose(0, 2, 1)
        ghy = self.ghy.copy()
        ghy[0] = dc @ self.u
        n2 = nmat.reshape(3 * npath, 3 * npath)
        c = np.linalg.solve(n2, ghy.reshape(-1)).reshape(3, npath)
        model = b @ c  # (m, P)
        e = self.hw - np.einsum("fqp,fp->fq", self.wmat, model)
        self._theta = theta.copy()
        self._jac = None
        self.b, self.dd, self.n2, self.c, self.e = b, dd, n2, c, e

    def residual(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(theta)
        return np.concatenate([self.e.real.reshape(-1), self.e.imag.reshape(-1)])

    def jacobian(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        self._update(theta)
        if self._jac is not None:
            return self._jac
        npath, m = self.npath, self.m
        b, dd, c, e = self.b, self.dd, self.c, self.e
        qa = self.q @ c[0]  # Q_f a (m, P)
        whe = np.einsum("fqp,fq->fp", self.wmat_c, e)  # W_f^H e_f (m, P)
        # G^H v_k - dG_k^H e: G^H v_k [(j, p)] = sum_f conj(b_j) d'_k (Q_f a)[p]; dG_k^H e
        # [(0, p)] = sum_f conj(d'_k) (W_f^H e_f)[p].
        rhs = ((b.conj().T[:, None, :] * dd[None]).reshape(6, m) @ qa).reshape(3, 2, npath)
        rhs[0] -= dd.conj() @ whe
        z = np.linalg.solve(self.n2, rhs.transpose(0, 2, 1).reshape(3 * npath, 2))
        # G z = W_f (d z_0 + z_1 + s z_2); v_k = W_f a d'_k.
        inner = (b @ z.reshape(3, 2 * npath)).reshape(m, npath, 2) - (
            c[0][None, :, None] * dd.T[:, None, :]
        )  # (m, P, 2)
        jc = (self.wmat @ inner).reshape(m * npath, 2)  # W_f inner_f per line
        self._jac = np.concatenate([jc.real, jc.imag], axis=0)
        return self._jac


WARM_START_FRACTION = 0.25


def _band_lines(est: FrfEstimate, centre_hz: float, zeta0: float, cfg: TrackerConfig) -> Any:
    """The line indices of the fit band centred on ``centre_hz`` (as `fit_band` selects)."""
    f = est.freqs_hz
    half = cfg.fit_halfwidth * zeta0 * centre_hz
    return np.flatnonzero((f >= centre_hz - half) & (f <= centre_hz + half))


def _track(
    est: FrfEstimate,
    prior: ModePrior,
    cfg: TrackerConfig,
    window_factor: float,
    force_symmetric: bool,
    kernel: LeakageKernel | None,
    previous: ModeEstimate | None,
) -> tuple[ModeEstimate, str]:
    """:func:`fit_mode`, and how its iterations started: "warm" (from ``previous``), "peak"
    (from the band centres) or "" (no fit)."""
    few = too_few_averages(est, cfg.min_averages)
    if few is not None:
        return _failed(prior.name, few, est), ""
    peak = coarse_peak(est, prior.frequency_hz, cfg)
    if peak is None:
        return _failed(prior.name, "no resonance peak inside the search band", est), ""
    zeta0 = prior.damping_ratio
    f = est.freqs_hz
    lo, hi = (
        prior.frequency_hz * (1 - cfg.search_fraction),
        prior.frequency_hz * (1 + cfg.search_fraction),
    )
    # The lines the two fits can use: the first band about the peak, the second about a
    # result inside the first's bounds (a band outside is computed when needed).
    reach = 2.0 * cfg.fit_halfwidth * zeta0 * peak
    lo, hi = max(lo, peak - reach), min(hi, peak + reach)
    data = BandData(est, np.flatnonzero((f >= lo) & (f <= hi)), force_symmetric)
    args = (cfg, window_factor, force_symmetric, kernel)
    if (
        cfg.refine
        and previous is not None
        and previous.ok
        and previous.name == prior.name
        and abs(previous.frequency_hz - peak)
        <= WARM_START_FRACTION * cfg.fit_halfwidth * zeta0 * peak
        and 0.0 < previous.damping_ratio < 0.3
    ):
        warm = _warm_fits(est, prior, peak, previous, args, data)
        if warm is not None:
            return _sanity(warm, est, prior, cfg), "warm"
    # The accelerance peak of a damped mode sits near f_n; the first band is centred there.
    first = fit_band(est, prior.name, peak, zeta0, *args, data=data)
    if cfg.refine and first.ok:
        second = fit_band(est, prior.name, first.frequency_hz, zeta0, *args, data=data)
        if second.ok:
            first = second
    return _sanity(first, est, prior, cfg), "peak"


def _warm_fits(
    est: FrfEstimate,
    prior: ModePrior,
    peak: float,
    previous: ModeEstimate,
    args: tuple[TrackerConfig, float, bool, LeakageKernel | None],
    data: BandData,
) -> ModeEstimate | None:
    """The fits of `_track` from the peak (on the band centred on the peak, then on the band
    centred on its result), started from known solutions: the first from ``previous``, to
    the scout's tolerance (it only places the second band: the scout's result is used when
    the band is the same within 10 x its tolerance around it, else it is converged), the
    second from the first's result. None when a fit fails (then `_track` fits as from the
    peak)."""
    cfg, zeta0, name = args[0], prior.damping_ratio, prior.name
    scout = fit_band(
        est, name, peak, zeta0, *args, start=(previous.frequency_hz, previous.damping_ratio),
        data=data, tols=SCOUT_TOLERANCES,
    )  # fmt: skip
    if not scout.ok:
        return None
    f1, z1 = scout.frequency_hz, scout.damping_ratio
    lines = _band_lines(est, f1, zeta0, cfg)
    margin = 10.0 * SCOUT_TOLERANCES["xtol"] * f1
    if not (
        np.array_equal(_band_lines(est, f1 - margin, zeta0, cfg), lines)
        and np.array_equal(_band_lines(est, f1 + margin, zeta0, cfg), lines)
    ):
        # The first fit's result is near a change of the second band: converge it.
        first = fit_band(
            est, name, peak, zeta0, *args, start=(f1, z1), data=data, tols=WARM_TOLERANCES
        )
        if not first.ok:
            return None
        f1, z1 = first.frequency_hz, first.damping_ratio
        lines = _band_lines(est, f1, zeta0, cfg)
    # Re-centring that keeps the lines refines on the same band: its minimum is the first's.
    centre = peak if np.array_equal(lines, _band_lines(est, peak, zeta0, cfg)) else f1
    final = fit_band(
        est, name, centre, zeta0, *args, start=(f1, z1), data=data, tols=WARM_TOLERANCES
    )
    return final if final.ok else None


def fit_mode(
    est: FrfEstimate,
    prior: ModePrior,
    config: TrackerConfig | None = None,
    window_factor: float = 1.0,
    force_symmetric: bool = False,
    kernel: LeakageKernel | None = None,
    previous: ModeEstimate | None = None,
) -> ModeEstimate:
    """Locate and fit one mode on ``est`` (see the module docstring). Never raises on bad data:
    a failed fit is a :class:`ModeEstimate` with ``ok=False`` and a message. ``kernel``
    (:func:`leakage_kernel`): fit the window-smoothed model (no leakage bias).

    ``previous``: this mode's estimate from the previous FRF update. When it is a good fit
    within ``WARM_START_FRACTION`` of the fit band's half-width from the coarse peak, the
    iterations of the first fit (on the band centred on the peak) start from it, and those of
    the refined fit from the first fit's result, instead of from the band's centre and the
    prior damping; when re-centring keeps the band's lines the first fit is the result. The
    same bands and minima, to the fits' tolerance, in fewer iterations."""
    cfg = config if config is not None else TrackerConfig()
    return _track(est, prior, cfg, window_factor, force_symmetric, kernel, previous)[0]


class ResonanceTracker:
    """Fits every prior mode on an FRF estimate; deterministic: the result depends only on the
    estimate and :attr:`previous`."""

    def __init__(
        self,
        priors: Sequence[ModePrior],
        config: TrackerConfig | None = None,
        window: str = "hann",
        nperseg: int = 8000,
        sample_rate_hz: float | None = None,
    ) -> None:
        if not priors:
            raise ParameterError("tracker: need at least one mode prior")
        self.priors = tuple(priors)
        self.config = config if config is not None else TrackerConfig()
        self.window_factor = window_correlation_factor(window, nperseg)
        #: With the sample rate known, fits model the window's leakage (no bias from it).
        self.kernel = (
            leakage_kernel(window, nperseg, sample_rate_hz) if sample_rate_hz is not None else None
        )
        #: The estimates of the previous FRF update by mode name (the pipeline sets them
        #: before each update; empty: every fit starts from the coarse peak).
        self.previous: dict[str, ModeEstimate] = {}
        #: Fits made by how they started: "warm" (from :attr:`previous`), "peak".
        self.starts = {"warm": 0, "peak": 0}

    def update(self, est: FrfEstimate, force_symmetric: bool = False) -> list[ModeEstimate]:
        """One :class:`ModeEstimate` per prior, in prior order; each fit starts from its
        mode's estimate in :attr:`previous` when that qualifies (:func:`fit_mode`)."""
        # The lines of every mode's search band, computed in one pass (FrfEstimate.lines).
        f, sf = est.freqs_hz, self.config.search_fraction
        near = np.zeros(f.size, dtype=bool)
        for p in self.priors:
            near |= (f >= p.frequency_hz * (1 - sf)) & (f <= p.frequency_hz * (1 + sf))
        est.lines(np.flatnonzero(near))
        out = []
        for p in self.priors:
            e, how = _track(
                est, p, self.config, self.window_factor, force_symmetric, self.kernel,
                self.previous.get(p.name),
            )  # fmt: skip
            if how:
                self.starts[how] += 1
            out.append(e)
        return out
