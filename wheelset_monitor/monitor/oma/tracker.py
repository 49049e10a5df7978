"""The output-only tracker: every prior mode fitted on an output spectrum, as its whirl pair at
speed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ...errors import ParameterError
from ..fitkit import (
    LeakageKernel,
    leakage_kernel,
    window_correlation_factor,
)
from ..pairs import (
    DEFAULT_RESOLVE_FACTOR,
    WhirlPrior,
    at_speed,
)
from ..tracker import (
    ModePrior,
    TrackerConfig,
)
from .fit import OutputModeEstimate
from .mode import QuickMemory, locate_mode
from .spectrum import OmaConfig, OutputSpectrum

__all__ = ["OutputOnlyTracker"]


@dataclass
class OutputOnlyTracker:
    """Fits every prior mode on an :class:`OutputSpectrum`. With ``pairs`` (the model's whirl
    pairs by speed, :class:`monitor.pairs.ModelPairs`) and a mean speed > 0 in the spectrum,
    each mode is fitted as its whirl pair (docs/rotation.md), tracked from :attr:`previous`
    (the pipeline's estimates of the previous update) when that is this tracker's last fit of
    the mode (``monitor.oma.mode._tracked_centre``); deterministic: the result depends only on
    the spectrum, :attr:`previous` and the start that won it."""

    priors: Sequence[ModePrior]
    oma: OmaConfig
    config: TrackerConfig = field(default_factory=TrackerConfig)
    pairs: Callable[[float], Sequence[WhirlPrior]] | None = None
    resolve_factor: float = DEFAULT_RESOLVE_FACTOR
    window_factor: float = field(init=False)
    kernel: LeakageKernel = field(init=False)
    #: The estimates of the previous update by mode name (set by the pipeline before each).
    previous: dict[str, OutputModeEstimate] = field(init=False, default_factory=dict)
    #: Pair fits by how they started: "warm" (tracked from :attr:`previous`), "peak".
    starts: dict[str, int] = field(init=False, default_factory=lambda: {"warm": 0, "peak": 0})
    #: Per mode: (time, quick fits) of its last pair fit.
    _quick: dict[str, tuple[float, QuickMemory]] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not self.priors:
            raise ParameterError("tracker: need at least one mode prior")
        self.priors = tuple(self.priors)
        self.window_factor = window_correlation_factor(self.oma.window, self.oma.nperseg)
        self.kernel = leakage_kernel(self.oma.window, self.oma.nperseg, self.oma.sample_rate_hz)

    def update(self, spec: OutputSpectrum) -> list[OutputModeEstimate]:
        if self.pairs is not None and at_speed(spec.speed_mps):
            pairs: Sequence[WhirlPrior | None] = self.pairs(spec.speed_mps)
        else:
            pairs = [None] * len(self.priors)
        out: list[OutputModeEstimate] = []
        for p, pair in zip(self.priors, pairs, strict=True):
            previous = self.previous.get(p.name)
            last = self._quick.get(p.name)
            memory = (
                last[1]
                if last is not None and previous is not None and last[0] == previous.t
                else None
            )
            e, quick, how = locate_mode(
                spec, p, self.config, self.oma, self.window_factor, self.kernel, pair,
                self.resolve_factor, False, previous, memory,
            )  # fmt: skip
            if how:
                self.starts[how] += 1
            if quick is not None:
                self._quick[p.name] = (e.t, quick)
            else:
                self._quick.pop(p.name, None)
            out.append(e)
        return out
