"""The whirl pairs of the turning wheelset's bending modes (docs/rotation.md): the model's pair of
a mode at a speed (:class:`WhirlPrior`, :class:`ModelPairs`), how a pair is parameterised in a
fit (:class:`PairShape`: resolved or broadened, free or equal residues, the at-rest equivalent
sqrt(fb ff) / rho(V)), and the estimate of a mode fitted as its pair (:class:`WhirlEstimate`).
They serve the FRF whirl fit (:mod:`monitor.whirl`) and the output-only one
(:mod:`monitor.oma.fit`) alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from .detector import ModeEstimate
from .tracker import WARM_START_FRACTION, ModePrior

__all__ = [
    "DEFAULT_RESOLVE_FACTOR",
    "EQUAL_RESIDUE_FACTOR",
    "TRACK_REACH_SIGMA",
    "ModelPairs",
    "PairShape",
    "WhirlEstimate",
    "WhirlPrior",
    "at_speed",
    "trackable",
    "whirl_priors",
]


#: The pair counts as resolved when the model's split is at least this many half-power
#: bandwidths (2 zeta f): below it the free split is poorly determined (docs/rotation.md).
DEFAULT_RESOLVE_FACTOR = 1.0
#: Below this many half-power bandwidths the unresolved pair's two residues are taken equal.
EQUAL_RESIDUE_FACTOR = 0.5

#: A tracked pair fit (from the previous update's winner, :func:`trackable`) counts only when
#: the band centred on its result keeps its lines for a centre this many of its sigmas either
#: side: the fit from another start (the one the full search would choose) ends within about
#: that of it, and places the same band.
TRACK_REACH_SIGMA = 0.5


@dataclass(frozen=True)
class WhirlPrior:
    """The model's whirl pair of one mode at ``speed_mps`` [m/s]: ``at_rest_hz``,
    ``backward_hz``, ``forward_hz`` [Hz] (undamped)."""

    speed_mps: float
    at_rest_hz: float
    backward_hz: float
    forward_hz: float

    def __post_init__(self) -> None:
        vals = (self.speed_mps, self.at_rest_hz, self.backward_hz, self.forward_hz)
        if not all(math.isfinite(v) for v in vals) or not (
            self.speed_mps >= 0.0 and 0.0 < self.backward_hz <= self.forward_hz
        ):
            raise ParameterError(f"whirl prior: invalid pair {vals!r}")

    @property
    def split_hz(self) -> float:
        return self.forward_hz - self.backward_hz

    @property
    def ratio(self) -> float:
        """rho = sqrt(fb ff) / f_at_rest of the model at this speed."""
        return math.sqrt(self.backward_hz * self.forward_hz) / self.at_rest_hz


def whirl_priors(rotor: object, speed_mps: float, n_modes: int = 2) -> list[WhirlPrior]:
    """The pairs of the first ``n_modes`` modes of a :class:`model.rotor.RotatingWheelset`."""
    wf = rotor.whirl_frequencies(speed_mps)  # type: ignore[attr-defined]
    return [
        WhirlPrior(
            float(speed_mps),
            float(wf.at_rest_hz[i]),
            float(wf.backward_hz[i]),
            float(wf.forward_hz[i]),
        )
        for i in range(n_modes)
    ]


def at_speed(speed_mps: float | None) -> bool:
    """Whether a mean speed [m/s] calls for the whirl fit (known, finite and > 0)."""
    return speed_mps is not None and math.isfinite(speed_mps) and speed_mps > 0.0


@dataclass(frozen=True)
class PairShape:
    """How one mode's pair is parameterised in a fit (docs/rotation.md; shared by the FRF fit
    and the output-only fit).

    ``resolved``: the parameters are (centre c, split s, zeta), fb, ff = c -/+ s / 2; else
    (geometric mean g, zeta) with the model's split. ``free_residues``: the FRF fit's two
    residues are free (resolved, or the split at least ``EQUAL_RESIDUE_FACTOR`` bandwidths).
    """

    pair: WhirlPrior
    resolved: bool
    free_residues: bool

    @classmethod
    def choose(
        cls, prior: ModePrior, pair: WhirlPrior, resolve_factor: float = DEFAULT_RESOLVE_FACTOR
    ) -> PairShape:
        """The shape for ``prior`` (at rest) and the model's ``pair`` at this speed."""
        s_m = pair.split_hz
        bw = 2.0 * prior.damping_ratio * prior.frequency_hz
        resolved = s_m >= resolve_factor * bw
        return cls(pair, resolved, resolved or s_m >= EQUAL_RESIDUE_FACTOR * bw)

    @property
    def split_hz(self) -> float:
        """The model's split [Hz]."""
        return self.pair.split_hz

    def centre_prior_hz(self, prior: ModePrior) -> float:
        """The pair's expected centre (fb + ff) / 2 [Hz] for the at-rest ``prior``."""
        g_prior = prior.frequency_hz * self.pair.ratio
        return math.sqrt(g_prior**2 + self.split_hz**2 / 4)

    def starts(self, peak_hz: float) -> tuple[float, float, float]:
        """Centres to start from: the peak is one whirl (which one the data say) or the
        pair's centre."""
        s_m = self.split_hz
        return (peak_hz - s_m / 2, peak_hz, peak_hz + s_m / 2)

    def whirls(self, theta: NDArray[np.float64]) -> tuple[float, float, float]:
        """(fb, ff, g) [Hz] of the parameters."""
        if self.resolved:
            c, s = float(theta[0]), float(theta[1])
            fb, ff = c - s / 2, c + s / 2
            return fb, ff, math.sqrt(max(fb * ff, 0.0))
        s_m = self.split_hz
        g = float(theta[0])
        c = math.sqrt(g * g + s_m * s_m / 4)
        return c - s_m / 2, c + s_m / 2, g

    def theta(self, fb: float, ff: float, zeta: float) -> NDArray[np.float64]:
        """The parameters of the whirls ``fb``, ``ff`` [Hz] and damping ratio ``zeta`` (the
        FRF fit's; unresolved: the geometric mean)."""
        if self.resolved:
            return np.array([0.5 * (fb + ff), ff - fb, zeta])
        return np.array([math.sqrt(fb * ff), zeta])

    def start(
        self, centre_hz: float, zeta0: float, inner: tuple[float, float]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(x0, lower, upper, x_scale) of a fit centred at ``centre_hz`` whose whirls stay in
        ``inner`` [Hz] (x0 clipped into the bounds; check lower < upper)."""
        s_m = self.split_hz
        if self.resolved:
            x0 = np.array([centre_hz, s_m, zeta0])
            lo_b = np.array([inner[0] + s_m / 2, 0.3 * s_m, 1e-4])
            hi_b = np.array([inner[1] - s_m / 2, 2.5 * s_m, 0.3])
            x_scale = np.array([zeta0 * centre_hz, zeta0 * centre_hz, zeta0])
        else:
            g0 = math.sqrt(max(centre_hz**2 - s_m**2 / 4, 1e-12))
            x0 = np.array([g0, zeta0])
            lo_b = np.array([inner[0] + s_m / 2, 1e-4])
            hi_b = np.array([inner[1] - s_m / 2, 0.3])
            x_scale = np.array([zeta0 * centre_hz, zeta0])
        return np.clip(x0, lo_b, np.maximum(lo_b, hi_b)), lo_b, hi_b, x_scale

    def at_rest(
        self, theta: NDArray[np.float64], pcov: NDArray[np.float64]
    ) -> tuple[float, float, float]:
        """(at-rest equivalent sqrt(fb ff) / rho, its sigma, sigma of the split (NaN when the
        split is the model's)) [Hz] of the parameters and their covariance."""
        fb, ff, g = self.whirls(theta)
        rho = self.pair.ratio
        if self.resolved:
            # f0 = sqrt(fb ff) / rho with fb = c - s/2, ff = c + s/2: d f0 / d(c, s).
            grad = np.array([(fb + ff) / (2 * g), (fb - ff) / (4 * g)]) / rho
            var = float(grad @ pcov[:2, :2] @ grad)
            sd_split = math.sqrt(max(float(pcov[1, 1]), 0.0))
        else:
            var = float(pcov[0, 0]) / rho**2
            sd_split = math.nan
        return g / rho, math.sqrt(max(var, 0.0)), sd_split


class ModelPairs:
    """The model's pairs of the first ``n_modes`` modes of ``wheelset`` / ``model``
    (:class:`model.rotor.RotatingWheelset`, built on first use) by speed, cached."""

    #: Pairs are computed for the speed rounded to this [m/s] (0.01 m/s moves a pair < 1e-4 Hz).
    SPEED_STEP = 0.01

    def __init__(self, wheelset: WheelsetParams, model: ModelParams, n_modes: int) -> None:
        self.wheelset = wheelset
        self.model = model
        self.n_modes = int(n_modes)
        self._rotor: Any = None
        self._pairs: dict[float, list[WhirlPrior]] = {}

    def __call__(self, speed_mps: float) -> list[WhirlPrior]:
        v = round(float(speed_mps) / self.SPEED_STEP) * self.SPEED_STEP
        if v not in self._pairs:
            if self._rotor is None:
                from ..model import build_model
                from ..model.rotor import RotatingWheelset

                self._rotor = RotatingWheelset(build_model(self.wheelset, self.model))
            if len(self._pairs) > 256:
                self._pairs.clear()
            self._pairs[v] = whirl_priors(self._rotor, v, self.n_modes)
        return self._pairs[v]


@dataclass(frozen=True)
class WhirlEstimate(ModeEstimate):
    """A :class:`ModeEstimate` of a turning mode: ``frequency_hz`` / ``sigma_hz`` are the
    at-rest equivalent; ``backward_hz``, ``forward_hz`` [Hz] the fitted whirls (unresolved:
    from the fitted geometric mean and the model's split), ``sigma_split_hz`` (NaN when the
    split is the model's), ``speed_mps`` [m/s], ``resolved``, ``ratio`` rho(V) used."""

    backward_hz: float = math.nan
    forward_hz: float = math.nan
    sigma_split_hz: float = math.nan
    speed_mps: float = math.nan
    resolved: bool = False
    ratio: float = math.nan


def trackable(
    previous: ModeEstimate | None,
    prior: ModePrior,
    shape: PairShape,
    peak: float,
    fit_halfwidth: float,
) -> bool:
    """Whether the previous update's estimate of this mode may be tracked (the FRF's
    :func:`monitor.whirl._tracked`, the output-only :func:`monitor.oma.mode._tracked_centre`):
    a good pair fit of the same mode and parameterisation (resolved or not), a damping inside
    the bounds, and the coarse peak still within ``WARM_START_FRACTION`` of the fit band's
    half-width (``fit_halfwidth`` half-power bandwidths) of one of its starts (either whirl or
    the pair's centre)."""
    if not (
        isinstance(previous, WhirlEstimate)
        and previous.ok
        and previous.name == prior.name
        and previous.resolved == shape.resolved
        and 0.0 < previous.damping_ratio < 0.3
        and math.isfinite(previous.backward_hz)
        and math.isfinite(previous.forward_hz)
    ):
        return False
    fb, ff = previous.backward_hz, previous.forward_hz
    near = min(abs(peak - fb), abs(peak - 0.5 * (fb + ff)), abs(peak - ff))
    return near <= WARM_START_FRACTION * fit_halfwidth * prior.damping_ratio * peak
