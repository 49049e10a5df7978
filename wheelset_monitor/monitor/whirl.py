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

The fit of a pair on one band is :mod:`monitor.pair_fit`; this module places the bands (the
starts, the refined band), chooses among them and tracks a resolved pair from one update to
the next. The pairs and their parameterisation (:class:`monitor.pairs.PairShape`,
:class:`monitor.pairs.ModelPairs`) serve this fit and the output-only one alike.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..config.params import ModelParams, WheelsetParams
from .fitkit import (
    BandData,
    LeakageKernel,
    coarse_peak,
    reject,
    too_few_averages,
)
from .frf import FrfEstimate
from .pair_fit import (
    PAIR_TOLERANCES,
    PairBandFit,
    failed_pair,
    fit_pair,
    pair_band,
    pair_estimate,
)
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


#: A tracked fit's band must be settled over this many times the spread of the good starts'
#: centres at the last full search (at least TRACK_REACH_SIGMA of its sigma).
SPREAD_MARGIN = 1.0
#: ... of the starts whose reduced chi-square was within this (relative) of the winner's.
SPREAD_CHI2 = 0.1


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
            return fit_pair(est, prior.name, c, zeta0, *args, start=start, data=data)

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
            else fit_pair(est, prior.name, c, zeta0, *args, data=data, tols=SCOUT_TOLERANCES)
            for i, c in enumerate(starts)
        ]

        def converge(i: int) -> WhirlEstimate:
            e = fits[i]
            x0 = shape.theta(e.backward_hz, e.forward_hz, e.damping_ratio) if e.ok else None
            return fit_pair(est, prior.name, starts[i], zeta0, *args, start=x0, data=data)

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
    first = fit_pair(est, name, centre_hz, zeta0, *args, start=x0, data=data)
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
        second = fit_pair(est, name, c1, zeta0, *args, start=x1, data=data)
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
