"""Locating one output-only mode (or its whirl pair) on the output spectrum: the coarse peak on
the first eigenvalue, the pair's starts and the quick fits that choose among them, tracking from
the previous update (:class:`QuickMemory`), the final band's fit (:func:`.fit.fit_band`) and,
for a broadened pair, the Akaike average of its two residue models (docs/output-only.md,
docs/rotation.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ..fitkit import LeakageKernel, reject, too_few_averages
from ..pairs import (
    DEFAULT_RESOLVE_FACTOR,
    TRACK_REACH_SIGMA,
    PairShape,
    WhirlEstimate,
    WhirlPrior,
    trackable,
)
from ..scout import settled
from ..tracker import WARM_START_FRACTION, ModeEstimate, ModePrior, TrackerConfig
from .fit import (
    OutputModeEstimate,
    OutputWhirlEstimate,
    band_selections,
    failed_fit,
    fit_band,
    pair_parameters,
)
from .lines import grow, nanmean, spikes
from .spectrum import OmaConfig, OutputSpectrum

__all__ = [
    "QuickMemory",
    "akaike_weight",
    "fit_output_mode",
    "locate_mode",
    "model_average",
]


def fit_output_mode(
    spec: OutputSpectrum,
    prior: ModePrior,
    config: TrackerConfig | None = None,
    oma: OmaConfig | None = None,
    window_factor: float = 1.0,
    kernel: LeakageKernel | None = None,
    pair: WhirlPrior | None = None,
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
    reference: bool = False,
) -> OutputModeEstimate:
    """Locate and fit one mode on ``spec`` (module docstring); with ``pair`` (the model's whirl
    pair at the spectrum's mean speed, split > 0) as its whirl pair (:class:`OutputWhirlEstimate`,
    docs/rotation.md). Never raises on bad data: a failed fit has ``ok=False`` and a message.
    ``reference``: a pair's fits by the former path (`_fit`, for the tests)."""
    return locate_mode(
        spec, prior, config, oma, window_factor, kernel, pair, resolve_factor, reference
    )[0]


def locate_mode(
    spec: OutputSpectrum,
    prior: ModePrior,
    config: TrackerConfig | None = None,
    oma: OmaConfig | None = None,
    window_factor: float = 1.0,
    kernel: LeakageKernel | None = None,
    pair: WhirlPrior | None = None,
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR,
    reference: bool = False,
    previous: ModeEstimate | None = None,
    memory: QuickMemory | None = None,
) -> tuple[OutputModeEstimate, QuickMemory | None, str]:
    """:func:`fit_output_mode`, this update's quick fits of the pair (None: none, or not a
    pair) and how the pair's fits started: "warm" (tracked from ``previous``, the previous
    update's estimate of this mode, whose quick fits are ``memory``: :func:`_tracked_centre`),
    "peak" (every start's quick fit; from its result in ``memory`` when the peak is where it
    was) or "" (no pair fit)."""
    cfg = config if config is not None else TrackerConfig()
    shape = None
    if pair is not None and pair.split_hz > 0.0:
        # The split free where resolved; the residue ratio free where resolved and, from half
        # a bandwidth of split on, where the data ask for it (below: equal residues).
        shape = PairShape.choose(prior, pair, resolve_factor)
    ocfg = oma if oma is not None else OmaConfig(sample_rate_hz=2.0 * float(spec.freqs_hz[-1]))
    few = too_few_averages(spec, cfg.min_averages)
    if few is not None:
        return failed_fit(prior.name, few, spec, pair), None, ""
    f = spec.freqs_hz
    df = float(f[1] - f[0]) if f.size > 1 else 1.0
    guard = max(0, math.ceil(ocfg.line_guard_lines - 1e-9))
    lam1 = spec.first_eigenvalue
    valid = (
        (spec.n_d >= cfg.min_averages)
        & (spec.clean_fraction >= ocfg.min_clean_fraction)
        & np.isfinite(lam1)
    )
    # (1) coarse peak on the first eigenvalue, spikes set aside.
    centre0 = prior.frequency_hz if shape is None else shape.centre_prior_hz(prior)
    lo = centre0 * (1 - cfg.search_fraction)
    hi = centre0 * (1 + cfg.search_fraction)
    sel = np.flatnonzero((f >= lo) & (f <= hi))
    if sel.size < 9:
        return failed_fit(prior.name, "search band has fewer than 9 lines", spec, pair), None, ""
    ext = np.flatnonzero((f >= lo - 6 * df) & (f <= hi + 6 * df))
    spikes_ext = grow(spikes(lam1[ext], valid[ext], ocfg.spike_ratio), guard)
    good_ext = valid[ext] & ~spikes_ext
    off = int(sel[0] - ext[0])
    good = good_ext[off : off + sel.size]
    if np.count_nonzero(good) < 9:
        return (
            failed_fit(prior.name, "too few clean lines in the search band", spec, pair),
            None,
            "",
        )
    x = np.where(good, lam1[sel], np.nan)
    # Light smoothing over the clean lines (3-line moving mean, NaN-aware).
    with np.errstate(invalid="ignore"):
        stack = np.stack([np.roll(x, 1), x, np.roll(x, -1)])
        stack[0, 0] = np.nan
        stack[2, -1] = np.nan
        sm = nanmean(stack)
    sm = np.where(good, sm, np.nan)
    inner = (
        np.flatnonzero(
            np.isfinite(sm[1:-1])
            & (np.nan_to_num(sm[1:-1], nan=-np.inf) > np.nan_to_num(sm[:-2], nan=-np.inf))
            & (np.nan_to_num(sm[1:-1], nan=-np.inf) >= np.nan_to_num(sm[2:], nan=-np.inf))
        )
        + 1
    )
    if inner.size == 0:
        why = "no resonance peak inside the search band"
        return failed_fit(prior.name, why, spec, pair), None, ""
    peak = float(f[sel[inner[np.argmax(sm[inner])]]])

    if shape is not None:
        # As the FRF's whirl fit: the peak is one whirl or the pair's centre; start from each
        # and from the prior's centre (a pair's flat top loses the coarse peak to the noise
        # more often than one mode's peak does) with a quick fit (one pass, no line search),
        # keep the best, and fit centred on it.
        args = (spec, prior, cfg, ocfg, window_factor, kernel)
        equal = shape if shape.resolved else PairShape(shape.pair, False, False)
        starts = [*shape.starts(peak), centre0]
        c1, known = math.nan, None
        # Each start's quick fit from its result of the previous update (the peak where it
        # was: nearly the same band and minimum, in a few iterations), else its band's centre.
        begin: tuple[NDArray[np.float64] | None, ...] = (None,) * len(starts)
        if memory is not None and not reference and len(memory.thetas) == len(starts):
            near = WARM_START_FRACTION * ocfg.fit_halfwidth * prior.damping_ratio * peak
            if abs(peak - memory.peak_hz) <= near:
                begin = memory.thetas
        won = memory.won if memory is not None else None
        if (
            not reference
            and won is not None
            and isinstance(previous, OutputWhirlEstimate)
            and trackable(previous, prior, shape, peak, ocfg.fit_halfwidth)
        ):
            x0 = begin[won]
            if x0 is None:
                x0 = equal.theta(previous.backward_hz, previous.forward_hz, previous.damping_ratio)
            c1, known = _tracked_centre(args, starts[won], valid, guard, equal, x0, f, ocfg, shape)
        best_i, how = won, "warm"
        thetas = list(begin)
        if not math.isfinite(c1):
            how = "peak"
            fits = [
                known
                if known is not None and i == won
                else fit_band(
                    *args, c, valid, guard, equal, quick=True, reference=reference, start=x0
                )
                for i, (c, x0) in enumerate(zip(starts, begin, strict=True))
            ]
            thetas = [_theta_of(e, equal) for e in fits]
            oks = [i for i, e in enumerate(fits) if e.ok and isinstance(e, OutputWhirlEstimate)]
            if not oks:
                return _sanity(fits[1], spec, prior, cfg, pair), None, how
            best_i = min(oks, key=lambda i: fits[i].chi2)
            known = fits[best_i]
        assert isinstance(known, OutputWhirlEstimate)
        assert best_i is not None
        thetas[best_i] = _theta_of(known, equal)
        remembered = QuickMemory(best_i, peak, tuple(thetas))
        c1 = 0.5 * (known.backward_hz + known.forward_hz)
        # The final fits start from their band's centre, as the reference's: started from the
        # chosen quick fit's result (and the free ratio's from the equal residues'), they cost
        # as many evaluations and moved 2 of 2,719 updates by 0.15-0.75 of their sigma from the
        # reference (docs/performance.md, session 12).
        final = fit_band(*args, c1, valid, guard, equal, reference=reference)
        if shape is not equal and shape.free_residues:
            # Broadened with a split of B/2..B: equal residues (r = 1, biased by up to -0.27 Hz
            # for mode_2 at 100 km/h) and a free ratio (unbiased, up to 2x the sigma), averaged
            # with their Akaike weights (:func:`model_average`): where the data cannot tell
            # them apart the answer and its sigma carry both (a hard switch at a chi-square
            # drop of 9 scattered 1.76x its sigma over 300 s records, docs/rotation.md).
            free = fit_band(*args, c1, valid, guard, shape, reference=reference)
            if free.ok and final.ok:
                final = model_average(final, _ssq(final, equal), free, _ssq(free, shape))
            elif free.ok:
                final = free
        return _sanity(final, spec, prior, cfg, pair), remembered, how

    est: OutputModeEstimate | None = None
    centre = peak
    for _attempt in range(2 if cfg.refine else 1):
        e = fit_band(spec, prior, cfg, ocfg, window_factor, kernel, centre, valid, guard)
        if not e.ok:
            if est is None:
                est = e
            break
        est = e
        centre = e.frequency_hz
    assert est is not None
    return _sanity(est, spec, prior, cfg), None, ""


@dataclass(frozen=True)
class QuickMemory:
    """One update's quick fits of a pair, one per start (:func:`locate_mode`): ``won``
    the index of the start that won, ``peak_hz`` the coarse peak the starts came from,
    ``thetas`` each start's result in the equal-residue parameters (None: not good)."""

    won: int
    peak_hz: float
    thetas: tuple[NDArray[np.float64] | None, ...]


def _theta_of(e: OutputModeEstimate, equal: PairShape) -> NDArray[np.float64] | None:
    """The equal-residue parameters of a good pair estimate (None otherwise)."""
    if not (e.ok and isinstance(e, OutputWhirlEstimate)):
        return None
    return equal.theta(e.backward_hz, e.forward_hz, e.damping_ratio)


def _tracked_centre(
    args: tuple[OutputSpectrum, ModePrior, TrackerConfig, OmaConfig, float, LeakageKernel | None],
    centre: float,
    valid: NDArray[np.bool_],
    guard: int,
    equal: PairShape,
    x0: NDArray[np.float64],
    f: NDArray[np.float64],
    ocfg: OmaConfig,
    shape: PairShape,
) -> tuple[float, OutputModeEstimate | None]:
    """The pair tracked from the previous update (as the FRF's, :func:`monitor.whirl._tracked`):
    the quick fit of the start that won then (``centre``: that start of this update's peak),
    started from ``x0`` (its previous result), places the final band at its centre, the other
    starts' quick fits skipped. Returns (that centre, the quick fit); the centre NaN when the
    fit fails or when a centre :data:`TRACK_REACH_SIGMA` of its sigmas away selects other
    lines (the pair is then fitted from every start, the quick fit standing for its start's)."""
    quick = fit_band(*args, centre, valid, guard, equal, quick=True, start=x0)
    if not (quick.ok and isinstance(quick, OutputWhirlEstimate)):
        return math.nan, None
    c1 = 0.5 * (quick.backward_hz + quick.forward_hz)
    zeta0 = args[1].damping_ratio
    reach = TRACK_REACH_SIGMA * quick.sigma_hz * shape.pair.ratio
    if not settled(lambda c: band_selections(f, c, zeta0, ocfg, shape)[:1], c1, reach):
        return math.nan, quick
    return c1, quick


def akaike_weight(ssq_a: float, ssq_b: float, extra: int = 1) -> float:
    """The Akaike weight of model b (``extra`` more parameters than a) against a, from their
    weighted sums of squares (-2 log likelihood up to a constant): 1 / (1 + exp((AIC_b -
    AIC_a) / 2)), AIC = ssq + 2 k (Burnham & Anderson 2002, section 2.9)."""
    d = 0.5 * ((ssq_b + 2.0 * extra) - ssq_a)
    if d > 700.0:
        return 0.0
    return 1.0 / (1.0 + math.exp(d)) if d > -700.0 else 1.0


def model_average(
    a: OutputModeEstimate, ssq_a: float, b: OutputModeEstimate, ssq_b: float
) -> OutputModeEstimate:
    """The Akaike-weighted average of two fits of one mode (b: one parameter more):
    frequency_hz and the whirls averaged, sigma_hz^2 = sum_i w_i (sigma_i^2 + (f_i - f)^2),
    the variance of the mixture (Burnham & Anderson 2002, eq. 6.12, unconditional on the
    model); the other fields of the more probable fit. ``ok`` both."""
    wb = akaike_weight(ssq_a, ssq_b)
    wa = 1.0 - wb
    f = wa * a.frequency_hz + wb * b.frequency_hz
    var = wa * (a.sigma_hz**2 + (a.frequency_hz - f) ** 2) + wb * (
        b.sigma_hz**2 + (b.frequency_hz - f) ** 2
    )
    base = b if wb > 0.5 else a
    if isinstance(base, OutputWhirlEstimate) and isinstance(a, WhirlEstimate):
        assert isinstance(b, WhirlEstimate)
        return replace(
            base,
            frequency_hz=f,
            sigma_hz=math.sqrt(var),
            backward_hz=wa * a.backward_hz + wb * b.backward_hz,
            forward_hz=wa * a.forward_hz + wb * b.forward_hz,
        )
    return replace(base, frequency_hz=f, sigma_hz=math.sqrt(var))


def _ssq(e: OutputModeEstimate, shape: PairShape) -> float:
    """The weighted sum of squares of a fit (its reduced chi-square times its dof)."""
    return e.chi2 * max(e.points - 4 - pair_parameters(shape), 1)


def _sanity(
    e: OutputModeEstimate,
    spec: OutputSpectrum,
    prior: ModePrior,
    cfg: TrackerConfig,
    pair: WhirlPrior | None = None,
) -> OutputModeEstimate:
    """:func:`fitkit.reject` of the output-only fits (dominance as coherence; the sigma floor's
    message without the averaged time)."""
    return reject(
        e, prior, cfg, spec.averaged_time_s, lambda m: failed_fit(e.name, m, spec, pair),
        say_time=False,
    )  # fmt: skip
