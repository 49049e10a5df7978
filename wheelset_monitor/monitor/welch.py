"""Welch settings shared by the FRF and the output-only estimators (``frf.*`` parameters).

:class:`WelchConfig` holds the segment, overlap, window, averaging, memory, detrend and band
settings, checks them (errors name ``frf.<field>``) and derives the segment length, the hop and
the exponential forgetting factor; :class:`~.frf.FrfConfig` and :class:`~.oma.OmaConfig`
extend it with their own settings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from scipy.signal import get_window

from ..errors import ParameterError

__all__ = ["WELCH_NUMBERS", "Averaging", "Detrend", "WelchConfig", "finite_param"]

Averaging = Literal["exponential", "linear"]
Detrend = Literal["constant", "linear"]

#: The numeric Welch fields, each with the parameter its error names (the sample rate is
#: named by the caller).
WELCH_NUMBERS: Mapping[str, str] = {
    "segment_s": "frf.segment_s",
    "overlap": "frf.overlap",
    "memory_s": "frf.memory_s",
    "fmin_hz": "frf.fmin_hz",
    "fmax_hz": "frf.fmax_hz",
}


def finite_param(name: str, value: Any) -> float:
    """``value`` as a float, or a :class:`ParameterError` naming parameter ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ParameterError(f"parameter {name}: expected a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class WelchConfig:
    """Welch settings (see :class:`~.frf.FrfConfig` for their meaning and defaults)."""

    sample_rate_hz: float
    segment_s: float = 4.0
    overlap: float = 0.5
    window: str = "hann"
    averaging: Averaging = "exponential"
    memory_s: float = 60.0
    detrend: Detrend = "linear"
    fmin_hz: float = 1.0
    fmax_hz: float = 500.0

    def _set_numbers(self, names: Mapping[str, str]) -> None:
        """Replace each field of ``names`` (field -> parameter) by its value as a float."""
        for name, key in names.items():
            object.__setattr__(self, name, finite_param(key, getattr(self, name)))

    def _check_welch(self, rate_key: str) -> None:
        """Check the ranges of the Welch settings (after :meth:`_set_numbers`)."""
        if not self.sample_rate_hz > 0.0:
            raise ParameterError(f"parameter {rate_key}: must be > 0, got {self.sample_rate_hz!r}")
        if self.nperseg < 16:
            raise ParameterError(
                f"parameter frf.segment_s: need >= 16 samples per segment, got {self.segment_s!r}"
                f" s at {self.sample_rate_hz} Hz"
            )
        if not 0.0 <= self.overlap <= 0.95:
            raise ParameterError(
                f"parameter frf.overlap: must be in [0, 0.95], got {self.overlap}"
            )
        if self.averaging not in ("exponential", "linear"):
            raise ParameterError(
                f"parameter frf.averaging: expected 'exponential' or 'linear', got "
                f"{self.averaging!r}"
            )
        if self.detrend not in ("constant", "linear"):
            raise ParameterError(
                f"parameter frf.detrend: expected 'constant' or 'linear', got {self.detrend!r}"
            )
        if not self.memory_s >= self.segment_s:
            raise ParameterError(
                f"parameter frf.memory_s: must be >= frf.segment_s ({self.segment_s} s), got "
                f"{self.memory_s!r}"
            )
        if not 0.0 <= self.fmin_hz < self.fmax_hz:
            raise ParameterError(
                f"parameter frf.fmin_hz/fmax_hz: need 0 <= fmin < fmax, got {self.fmin_hz!r}, "
                f"{self.fmax_hz!r}"
            )

    def _check_window(self) -> None:
        try:
            get_window(self.window, 16)
        except (ValueError, TypeError) as err:
            raise ParameterError(f"parameter frf.window: {self.window!r} ({err})") from None

    @property
    def nperseg(self) -> int:
        """Samples per segment."""
        return round(self.segment_s * self.sample_rate_hz)

    @property
    def hop(self) -> int:
        """Samples between segment starts (>= 1)."""
        return max(1, self.nperseg - round(self.overlap * self.nperseg))

    @property
    def forgetting_factor(self) -> float:
        """lambda of the exponential average (1 for linear averaging)."""
        if self.averaging == "linear":
            return 1.0
        m = self.memory_s * self.sample_rate_hz / self.hop
        return (m - 1.0) / (m + 1.0)
