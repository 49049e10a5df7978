"""The options of the modal integrator (:class:`IntegratorOptions`): their defaults and checks
are the rows of :mod:`wheelset_monitor.deflection.schema`, so a value refused here is refused
with the words of the node's and the replay's validation."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..config.schema import number
from ..errors import ParameterError
from ..signals.guard import SignalLimits
from .schema import GAP_ABOVE_INTERVAL, PARAMETERS

__all__ = ["IntegratorOptions"]

#: The fields of IntegratorOptions that are node parameters of the same name.
_ROWS = (
    "gap_limit_s",
    "interval_tolerance",
    "rigid_highpass_hz",
    "rigid_highpass_damping",
    "jump_confirm_s",
)


def _d(name: str) -> float:
    return float(PARAMETERS[name].default)


@dataclass(frozen=True)
class IntegratorOptions:
    """Options of :class:`~wheelset_monitor.deflection.ModalIntegrator` (SI units): the rows
    of the same names (``band_fraction``: the fitted band, a fraction of the sample rate, is
    not a parameter)."""

    gap_limit_s: float = _d("gap_limit_s")  # intervals longer than this reset the state [s]
    interval_tolerance: float = _d("interval_tolerance")  # accepted jitter, relative [1]
    rigid_highpass_hz: float = _d("rigid_highpass_hz")  # corner of the rigid-mode high-pass
    rigid_highpass_damping: float = _d("rigid_highpass_damping")  # of each high-pass section
    band_fraction: float = 0.15  # fitted band, fraction of the sample rate [1]
    jump_confirm_s: float = _d("jump_confirm_s")  # a jump back resets once confirmed [s]
    limits: SignalLimits = field(default_factory=SignalLimits)  # plausible forces and stamps

    def __post_init__(self) -> None:
        for name in _ROWS:
            object.__setattr__(self, name, PARAMETERS[name].check(getattr(self, name)))
        bf = number("band_fraction", self.band_fraction, 0.0, 0.45, lo_open=True, hi_open=True)
        object.__setattr__(self, "band_fraction", bf)
        if not isinstance(self.limits, SignalLimits):
            raise ParameterError(f"integrator limits: expected SignalLimits, got {self.limits!r}")
        values = {"gap_limit_s": self.gap_limit_s}
        values["limits.min_interval_s"] = self.limits.min_interval_s
        GAP_ABOVE_INTERVAL.check(values, PARAMETERS)
