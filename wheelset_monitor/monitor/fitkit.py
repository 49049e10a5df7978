"""The fit kit shared by the FRF tracker (:mod:`.tracker`), the whirl-pair fit (:mod:`.whirl`)
and the output-only fit (:mod:`.oma_fit`).

- the window: :func:`window_correlation_factor`, :func:`leakage_kernel`;
- the FRF of a fit band: :func:`paths`, :func:`whitened`, :class:`BandData`, and the coarse
  resonance peak :func:`coarse_peak`;
- the mode term with the leakage kernel and its derivatives: :class:`ModeTerm`;
- the bounded minimiser: :func:`fit_in_bounds` (MINPACK Levenberg-Marquardt first,
  :func:`minpack_lm`, then scipy's bounded trust-region fit);
- the single-resonance bound :func:`sigma_bound_hz`, the one rejection check :func:`reject`
  and the one builder of a failed estimate :func:`failed_estimate`.

The method is described in docs/monitor.md (the FRF fit) and docs/output-only.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar, cast

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, leastsq
from scipy.signal import get_window

from .detector import ModeEstimate
from .frf import FrfEstimate

__all__ = [
    "KERNEL_PER_LINE",
    "Averaged",
    "Averages",
    "BandData",
    "FitResult",
    "FitSettings",
    "LeakageKernel",
    "LmResult",
    "ModeTerm",
    "Prior",
    "Whitened",
    "coarse_peak",
    "failed_estimate",
    "finite",
    "fit_in_bounds",
    "leakage_kernel",
    "minpack_lm",
    "paths",
    "reject",
    "sigma_bound_hz",
    "too_few_averages",
    "whitened",
    "window_correlation_factor",
]


class FitSettings(Protocol):
    """What the kit reads of the fit's settings (:class:`monitor.tracker.TrackerConfig`)."""

    @property
    def search_fraction(self) -> float: ...
    @property
    def max_chi2(self) -> float: ...
    @property
    def sigma_floor_factor(self) -> float: ...


class Prior(Protocol):
    """What the kit reads of a mode's prior (:class:`monitor.tracker.ModePrior`)."""

    @property
    def frequency_hz(self) -> float: ...


class Averaged(Protocol):
    """An averaged estimate (an FRF or an output spectrum): its end time and averaged time."""

    @property
    def t_end(self) -> float: ...
    @property
    def averaged_time_s(self) -> float: ...


class FitResult(Protocol):
    """What the fits read of a minimiser's result (scipy's OptimizeResult, :class:`LmResult`)."""

    @property
    def x(self) -> NDArray[np.float64]: ...
    @property
    def fun(self) -> NDArray[np.float64]: ...
    @property
    def jac(self) -> NDArray[np.float64]: ...
    @property
    def success(self) -> bool: ...
    @property
    def message(self) -> str: ...


E = TypeVar("E", bound=ModeEstimate)


def failed_estimate(
    cls: type[E],
    name: str,
    message: str,
    of: Averaged | None,
    source: str = "",
    **extra: Any,
) -> E:
    """An estimate of class ``cls`` without numbers: NaN frequency, sigma, damping and chi2,
    ``ok`` False, ``message`` why; its time and averaged time those of ``of`` (NaN and 0
    without one); ``source`` and the subclass's fields (``extra``) as the caller says."""
    t = of.t_end if of is not None else math.nan
    avg = of.averaged_time_s if of is not None else 0.0
    nan = math.nan
    return cls(
        name, nan, nan, nan, nan, nan, source, (nan, nan), 0, nan, avg, t, False, message,
        **extra,
    )  # fmt: skip


def window_correlation_factor(window: str, n: int) -> float:
    """N sum w^4 / (sum w^2)^2: variance inflation of smooth functionals of Welch lines."""
    w = np.asarray(get_window(window, n, fftbins=True), dtype=float)
    return float(n * np.sum(w**4) / np.sum(w**2) ** 2)


#: Leakage kernel of Welch estimates: (frequency offsets [Hz] (J,), weights (J,) summing to 1).
LeakageKernel = tuple[NDArray[np.float64], NDArray[np.float64]]


#: Kernel points per line (:func:`leakage_kernel`).
KERNEL_PER_LINE = 2


def leakage_kernel(
    window: str, nperseg: int, sample_rate_hz: float, per_line: int = KERNEL_PER_LINE
) -> LeakageKernel:
    """|W(nu)|^2 of the segment window, normalised, on a 1/``per_line``-line grid over +/- 4
    lines.

    The expected Welch H1 is the true FRF smoothed by this kernel (for smooth input spectra;
    Bendat & Piersol 2010, sec. 8.5 and 9.1.4): fitting the smoothed model removes the leakage
    bias of a resonance that is a few lines wide. The DTFT comes from numpy's zero-padded FFT.

    Two points per line suffice: the smoothing is an integral of |W(nu)|^2 g(w + nu) over
    nu, and a sum over a grid of step 1 / (p T) (T the segment) is that integral plus its
    Fourier transform at lags k p T (Poisson's summation formula). |W|^2 is the transform of
    the window's autocorrelation, zero beyond lag T, and g's (a resonance's impulse response)
    decays as exp(-zeta w_n t): with p = 2 the first alias is at lag 2 T, where it is
    exp(-zeta w_n T) = e^-44 (mode_1, 4 s segments). What is left comes from the cut at
    +/- 4 lines: with the Hann window 3e-7 of the peak of a 1/64-line quadrature (zeta
    0.005), 8e-8 (0.02) (test_leakage_kernel). Fits with 2 or 8 points per line agree within
    1e-5 of their sigma (docs/performance.md); 2 makes the fits' fine grid 2 m + 15 points
    instead of 8 m + 57 (m lines).
    """
    w = np.asarray(get_window(window, nperseg, fftbins=True), dtype=float)
    pad = per_line
    spec = np.abs(np.fft.fft(w, n=pad * nperseg)) ** 2
    j = np.arange(-4 * pad, 4 * pad + 1)
    weights = spec[j % spec.size]
    weights = weights / weights.sum()
    offsets = j * sample_rate_hz / (pad * nperseg)
    return offsets.astype(float), weights.astype(float)


def paths(
    est: FrfEstimate, sel: NDArray[np.intp], force_symmetric: bool
) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.float64], str]:
    """(H (m, P) accelerance, its error covariance (m, P, P), coherence (m,), source)."""
    # Only the lines of ``sel`` are computed (FrfEstimate.at); in accelerance, as estimated.
    if not force_symmetric and bool(np.all(est.at("identifiable", sel))):
        h = est.at("h1", sel).reshape(-1, 4)
        coh = np.mean(est.at("multiple_coherence", sel), axis=1)
        return h, est.at("cov_h1", sel), coh, "mimo"
    hs, cs = est.at("h_sym", sel), est.at("cov_sym", sel)
    return hs, cs, np.mean(est.at("coherence_sym", sel), axis=1), "symmetric"


def coarse_peak(est: FrfEstimate, centre_hz: float, cfg: FitSettings) -> float | None:
    """The largest interior maximum of I = sum_p |H_p|^2 (3-line smooth) over
    centre (1 -/+ search_fraction) (also the whirl tracker's: one whirl of a resolved pair,
    the peak of an unresolved one)."""
    f = est.freqs_hz
    lo = centre_hz * (1 - cfg.search_fraction)
    hi = centre_hz * (1 + cfg.search_fraction)
    sel = np.flatnonzero((f >= lo) & (f <= hi))
    if sel.size < 5:
        return None
    h, _, _, _ = paths(est, sel, False)
    ind = np.sum(np.abs(h) ** 2, axis=1)
    if not np.all(np.isfinite(ind)):
        return None
    # Light smoothing (3-line moving average) against noisy single lines.
    sm = np.convolve(ind, np.ones(3) / 3.0, mode="same")
    interior = np.flatnonzero((sm[1:-1] > sm[:-2]) & (sm[1:-1] >= sm[2:])) + 1
    if interior.size == 0:
        return None
    best = interior[np.argmax(sm[interior])]
    return float(f[sel[best]])


#: (H (m, P), its error covariance (m, P, P), coherence (m,), source, whitening W (m, P, P),
#: whitened data W h (m, P)) of a fit band.
Whitened = tuple[
    NDArray[np.complex128], NDArray[np.complex128], NDArray[np.float64], str,
    NDArray[np.complex128], NDArray[np.complex128], NDArray[np.complex128],
    NDArray[np.complex128],
]  # fmt: skip


def whitened(est: FrfEstimate, sel: NDArray[np.intp], force_symmetric: bool) -> Whitened | str:
    """The FRF of the lines ``sel`` and its whitening, or why it cannot be fitted."""
    h, cov, coh, source = paths(est, sel, force_symmetric)
    if not (np.all(np.isfinite(h)) and np.all(np.isfinite(cov))):
        return "FRF not finite in the fit band"
    # Whitening: e = L^-1 (h - model) with cov = L L^H, times sqrt(2) so that the real and
    # imaginary parts of e have unit variance (circular complex errors). Line by line.
    eye = np.eye(h.shape[1])
    ridge = 1e-12 * np.real(np.einsum("fpp->f", cov))[:, None, None] * eye
    try:
        chol = np.linalg.cholesky(cov + ridge)
    except np.linalg.LinAlgError:
        return "FRF error covariance not positive definite"
    wmat = np.asarray(np.linalg.inv(chol) * math.sqrt(2.0), dtype=complex)  # (m, P, P)
    hw = np.asarray(np.einsum("fqp,fp->fq", wmat, h), dtype=complex)  # (m, P) whitened data
    q = np.asarray(np.einsum("fqp,fqr->fpr", wmat.conj(), wmat), dtype=complex)  # W_f^H W_f
    u = np.asarray(np.einsum("fpr,fr->fp", q, h), dtype=complex)  # Q_f h_f
    return h, cov, coh, source, wmat, hw, q, u


class BandData:
    """`whitened` of the lines of a mode's fits in one update (the search band about the
    coarse peak), computed once; the fits take their lines from it when it holds them and the
    path (MIMO or symmetric) is the one `paths` would choose for them."""

    def __init__(self, est: FrfEstimate, lines: NDArray[np.intp], force_symmetric: bool) -> None:
        self.pos = np.full(est.freqs_hz.size, -1)
        self.pos[lines] = np.arange(lines.size)
        part = whitened(est, lines, force_symmetric) if lines.size else "no lines"
        self.part = None if isinstance(part, str) else part
        # A symmetric search band (some line not identifiable) may hold an identifiable band.
        self.ident = None
        if self.part is not None and self.part[3] == "symmetric" and not force_symmetric:
            self.ident = est.at("identifiable", lines)

    def sub(self, sel: NDArray[np.intp]) -> Whitened | None:
        if self.part is None or sel.size == 0:
            return None
        idx = self.pos[sel]
        if bool(np.any(idx < 0)) or (self.ident is not None and bool(np.all(self.ident[idx]))):
            return None
        r = slice(int(idx[0]), int(idx[-1]) + 1)  # sel is a range of lines: so is idx
        h, cov, coh, source, wmat, hw, q, u = self.part
        return h[r], cov[r], coh[r], source, wmat[r], hw[r], q[r], u[r]


@dataclass(frozen=True)
class LmResult:
    """What `the fits` reads of a fit (the fields of scipy's OptimizeResult it uses)."""

    x: NDArray[np.float64]
    fun: NDArray[np.float64]
    jac: NDArray[np.float64]
    success: bool
    message: str


def finite(a: NDArray[np.float64]) -> NDArray[np.float64]:
    """``a``, or FloatingPointError when an element is not finite: a model evaluated where it
    overflows (a damping run to zero in an unbounded step) has left its domain. Raised before
    LAPACK sees the NaNs (its SVD then iterates to its limit on each call, and says "On entry
    to DLASCL parameter number 4 had an illegal value" on stderr: a 60 s output-only record at
    100 km/h took minutes to replay)."""
    if not np.isfinite(a).all():
        raise FloatingPointError("the model is not finite at these parameters (overflow)")
    return a


#: An unbounded run whose trial point leaves the bounds by more than this many of their spans
#: has left for a minimum outside them: it stops there, and the bounded fit decides.
LEFT_BOUNDS_SPANS = 1.0


class _LeftBoundsError(ArithmeticError):
    """An unbounded fit run far outside the bounds (:data:`LEFT_BOUNDS_SPANS`)."""


def fit_in_bounds(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    jac: Callable[[NDArray[np.float64]], NDArray[np.float64]] | str,
    x0: NDArray[np.float64],
    lo_b: NDArray[np.float64],
    hi_b: NDArray[np.float64],
    x_scale: NDArray[np.float64],
    tols: dict[str, Any],
    lm_first: bool = True,
    final_jac: bool = True,
    bounded_tols: dict[str, Any] | None = None,
) -> FitResult:
    """The fits' minimiser: Levenberg-Marquardt without bounds first (MINPACK lmder through
    :func:`minpack_lm`, when ``lm_first`` and ``jac`` is a callable); its minimum counts
    only when it lies inside the bounds, clear of them by 1e-6 of their span. Otherwise the
    bounded trust-region ``least_squares`` from ``x0`` decides (``jac`` a callable or a
    finite-difference scheme such as ``"2-point"``), with ``bounded_tols`` if given (else
    ``tols``). Returns a result with ``x``, ``fun``, ``jac``, ``success``, ``message``. An
    unbounded run whose residual or Jacobian raises an ArithmeticError (a parameter that
    enters through ``exp`` run away along a direction in which the model fades: the
    output-only pair's residue ratio, issue 20) or whose residual is not finite (an
    overflow: :func:`finite`) has left the model's domain: its minimum is not inside the
    bounds, and the bounded fit decides. Raises what scipy raises (ValueError, LinAlgError)."""
    if lm_first and callable(jac):
        span = hi_b - lo_b
        far_lo, far_hi = lo_b - LEFT_BOUNDS_SPANS * span, hi_b + LEFT_BOUNDS_SPANS * span

        def inside(x: NDArray[np.float64]) -> NDArray[np.float64]:
            if not bool(np.all((x >= far_lo) & (x <= far_hi))):
                raise _LeftBoundsError
            return finite(fun(x))

        try:
            # An overflow is an ArithmeticError raised by finite(), not a warning on stderr.
            with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
                lm: LmResult | None = minpack_lm(inside, jac, x0, x_scale, tols, final_jac)
        except ArithmeticError:
            lm = None
        margin = 1e-6 * (hi_b - lo_b)
        if (
            lm is not None
            and lm.success
            and bool(np.all((lm.x > lo_b + margin) & (lm.x < hi_b - margin)))
        ):
            return lm
    return cast(
        FitResult,
        least_squares(
            fun,
            x0,
            bounds=(lo_b, hi_b),
            x_scale=x_scale,
            method="trf",
            jac=jac,
            **(tols if bounded_tols is None else bounded_tols),
        ),
    )


def minpack_lm(
    fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    jac: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    x0: NDArray[np.float64],
    x_scale: NDArray[np.float64],
    tols: dict[str, Any],
    final_jac: bool = True,
) -> LmResult:
    """``least_squares(fun, x0, jac=jac, x_scale=x_scale, method="lm", **tols)`` through
    scipy's ``leastsq`` (the same MINPACK lmder call with the same arguments: diag =
    1 / x_scale, factor 100; the residual and Jacobian at the solution as least_squares
    returns them), without least_squares' wrapper. ``final_jac`` False: J^T J of MINPACK's last
    Jacobian (one iterate earlier) instead of a new evaluation at the solution."""
    x, _, info, mesg, ier = leastsq(
        fun, x0, Dfun=jac, full_output=True, col_deriv=False, ftol=tols["ftol"],
        xtol=tols["xtol"], gtol=tols["gtol"], maxfev=tols["max_nfev"], factor=100.0,
        diag=1.0 / x_scale,
    )  # fmt: skip
    x = np.asarray(x, dtype=float)
    if final_jac:
        j = jac(x)
    else:  # R P^T of MINPACK's QR of its last Jacobian: the same J^T J there (no evaluation)
        n = x.size
        perm = np.eye(n)[np.asarray(info["ipvt"]) - 1]
        j = np.triu(np.asarray(info["fjac"]).T[:n, :]) @ perm
    return LmResult(x, np.asarray(info["fvec"]), j, ier in (1, 2, 3, 4), str(mesg))


_GRID_STEPS: dict[int, tuple[NDArray[np.float64], float]] = {}


def _grid_step(offsets: NDArray[np.float64]) -> float:
    """The step of a uniform grid of kernel offsets [Hz], 0 if they are not one (cached per
    offsets array: a tracker's kernel is fixed)."""
    hit = _GRID_STEPS.get(id(offsets))
    if hit is not None and hit[0] is offsets:
        return hit[1]
    nj = offsets.size
    step = float(offsets[-1] - offsets[0]) / (nj - 1) if nj > 1 else 0.0
    grid = offsets[0] + step * np.arange(nj)
    if not (step > 0.0 and bool(np.allclose(offsets, grid, rtol=0, atol=1e-9 * step))):
        step = 0.0
    if len(_GRID_STEPS) > 64:
        _GRID_STEPS.clear()
    _GRID_STEPS[id(offsets)] = (offsets, step)
    return step


class ModeTerm:
    """The mode term d(w) = sum_j K_j (w + nu_j)^2 / (w_n^2 - (w + nu_j)^2 + 2i zeta w_n (w +
    nu_j)) at the lines w (m,) [rad/s] and its derivatives in (f_n [Hz], zeta) (``kernel``
    None: K = 1, nu = 0).

    The leakage kernel's offsets are a uniform grid whose step divides the line spacing (1/2
    line, :data:`KERNEL_PER_LINE`): every w + nu_j is then a point of one fine grid, and the
    terms are evaluated once per grid point (2 m + 15 points instead of 17 m) and summed per
    line with the kernel's weights (a strided window of the grid, one matrix product). The
    same sums, in another order: equal to rounding.
    """

    def __init__(self, w: NDArray[np.float64], kernel: LeakageKernel | None) -> None:
        self.stride = 0
        if kernel is None:
            self.wj, self.kj = w[:, None], np.ones((1, 1))
            self.wj2 = self.wj**2
            return
        offsets, weights = kernel
        nj = offsets.size
        step = _grid_step(offsets)
        # The lines are contiguous rfft lines (uniform): their spacing in kernel steps.
        dw = (w[-1] - w[0]) / (w.size - 1) if w.size > 1 else 0.0
        ratio = dw / (2.0 * np.pi * step) if step > 0.0 else 0.0
        stride = round(ratio)
        grid_ok = (
            stride >= 1
            and abs(ratio - stride) <= 1e-9 * ratio
            and abs((w[1] - w[0]) - dw) <= 1e-9 * dw
        )
        if not grid_ok:
            self.wj = w[:, None] + 2.0 * np.pi * offsets[None, :]
            self.kj = weights[None, :]
            self.wj2 = self.wj**2
            return
        self.stride = stride
        k = np.arange(stride * (w.size - 1) + nj)
        self.wg = w[0] + 2.0 * np.pi * (offsets[0] + step * k)  # the fine grid [rad/s]
        self.wg2 = self.wg**2
        self.weights = weights.astype(complex)
        # The terms on the grid (d, d'(f_n), d'(zeta)), and each line's window of them.
        self._buf = np.empty((3, k.size), dtype=complex)
        win = np.lib.stride_tricks.sliding_window_view(self._buf, nj, axis=-1)
        self._win = win[:, ::stride, :]  # (3, m, J)

    def __call__(
        self, fn: float, z: float
    ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """(d (m,), [d d/d f_n, d d/d zeta] (2, m))."""
        wn = 2.0 * np.pi * fn
        # d'(wn) = -K w^2 (2 wn + 2i z w) / den^2, d'(zeta) = -K w^2 2i wn w / den^2.
        if self.stride:
            wg, buf = self.wg, self._buf
            den = (wn**2 - self.wg2) + (2j * z * wn) * wg
            np.divide(self.wg2, den, out=buf[0])
            g = buf[0] / den
            np.multiply(g, (-4.0 * np.pi * wn) + (-4j * np.pi * z) * wg, out=buf[1])
            np.multiply(g, (-2j * wn) * wg, out=buf[2])
            out = np.asarray(self._win @ self.weights)  # sum_j K_j term(w_l + nu_j): (3, m)
            return out[0], out[1:]
        den = wn**2 - self.wj2 + 2j * z * wn * self.wj
        kw = self.kj * self.wj2
        d = np.sum(kw / den, axis=1)
        g = kw / den**2
        dd = np.stack(
            [
                -2.0 * np.pi * np.sum(g * (2.0 * wn + 2j * z * self.wj), axis=1),
                -np.sum(g * (2j * wn * self.wj), axis=1),
            ]
        )  # (2, m)
        return np.asarray(d), dd


#: Largest peak SNR gamma^2 / (1 - gamma^2) credited to the data by the sigma floor.
_MAX_SNR = 1e6


def sigma_bound_hz(
    frequency_hz: float, damping_ratio: float, averaged_time_s: float, coherence: float
) -> float:
    """The single-resonance bound sqrt(B / (3 T SNR_pk)) [Hz] (signal-processing notes):
    B = 2 zeta f [Hz], T [s] the averaged time, SNR_pk = g2 / (1 - g2) from the peak
    coherence ``coherence`` (capped at 1e6: a coherence of 1 from few averages is not
    evidence of noise-free data). NaN when an input is not finite or not positive."""
    if not (
        math.isfinite(frequency_hz)
        and math.isfinite(damping_ratio)
        and math.isfinite(coherence)
        and averaged_time_s > 0.0
        and frequency_hz > 0.0
        and damping_ratio > 0.0
    ):
        return math.nan
    g2 = min(max(coherence, 0.0), 1.0)
    snr = _MAX_SNR if g2 >= 1.0 else min(g2 / (1.0 - g2), _MAX_SNR)
    if snr <= 0.0:
        return math.inf
    return math.sqrt(2.0 * damping_ratio * frequency_hz / (3.0 * averaged_time_s * snr))


class Averages(Protocol):
    """An averaged estimate's count of independent averages and of segments."""

    @property
    def n_averages(self) -> float: ...
    @property
    def segments(self) -> int: ...


def too_few_averages(of: Averages, min_averages: float) -> str | None:
    """Why no fit is made on ``of`` (fewer than ``min_averages`` independent averages, the
    ``tracker.min_averages`` gate of every fit), or None."""
    if of.n_averages >= min_averages:
        return None
    return (
        f"no fit: {of.n_averages:.2f} independent averages < tracker.min_averages "
        f"{min_averages:g} ({of.segments} segments)"
    )


def reject(
    e: E,
    prior: Prior,
    cfg: FitSettings,
    averaged_time_s: float,
    failed: Callable[[str], E],
    say_time: bool = True,
) -> E:
    """Reject (an estimate by ``failed(message)``: no numbers, the reason in its message) an ok
    fit that the data cannot support: outside the search band about the prior, chi2 above
    ``max_chi2``, sigma below ``sigma_floor_factor`` x :func:`sigma_bound_hz` (from the fit's
    ``peak_coherence`` and ``averaged_time_s``). A fit that failed with numbers (e.g. it hit a
    bound) keeps none either: they go into its message. ``say_time``: the sigma floor's message
    names the averaged time (the FRF fits' do, the output-only fit's does not)."""
    what = f"f {e.frequency_hz:.3f} Hz, sigma_hz {e.sigma_hz:.3g}"
    if not e.ok:
        if math.isnan(e.frequency_hz):
            return e
        return failed(f"{e.message} ({what})")
    lo = prior.frequency_hz * (1 - cfg.search_fraction)
    hi = prior.frequency_hz * (1 + cfg.search_fraction)
    if not lo < e.frequency_hz < hi:
        return failed(f"fit rejected: {what} outside the search band {lo:.2f}-{hi:.2f} Hz")
    if not e.chi2 <= cfg.max_chi2:
        return failed(
            f"fit rejected: chi2 {e.chi2:.3g} > tracker.max_chi2 {cfg.max_chi2:g} ({what})"
        )
    bound = sigma_bound_hz(e.frequency_hz, e.damping_ratio, averaged_time_s, e.peak_coherence)
    floor = cfg.sigma_floor_factor * bound
    if math.isfinite(floor) and not e.sigma_hz >= floor:
        span = f" for {averaged_time_s:.1f} s of data" if say_time else ""
        return failed(
            f"fit rejected: {what} below {cfg.sigma_floor_factor:g} x the bound {bound:.3g} Hz"
            + span
        )
    return e
