"""Welch settings shared by the FRF and the output-only estimators (``frf.*`` parameters).

:class:`WelchConfig` holds the segment, overlap, window, averaging, memory, detrend and band
settings, checks them (errors name ``frf.<field>``) and derives the segment length, the hop and
the exponential forgetting factor; :class:`~.frf.FrfConfig` and :class:`~.oma.OmaConfig`
extend it with their own settings. :class:`WelchSegments` is the streaming part both
estimators share: the window, the kept lines, the density scale, Welch's overlap factor, and
the buffering of a contiguous stream into overlapping segments (bit-identical however the
stream is chunked).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError

__all__ = [
    "WELCH_FIELDS",
    "WELCH_NUMBERS",
    "Averaging",
    "Detrend",
    "PowerOutliers",
    "WelchConfig",
    "WelchSegments",
    "finite_param",
    "overlap_factor",
]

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
        from scipy.signal import get_window  # scipy.signal: 0.3 s to import, on first use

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


#: The Welch settings besides the sample rate (``frf.<name>`` parameters), in field order.
WELCH_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(WelchConfig))[1:]


def overlap_factor(window: NDArray[np.float64], n: int, hop: int) -> float:
    """1 + 2 sum_j c_j^2: variance inflation of overlapped Welch segments (Welch 1967, eq. 7)."""
    e = float(np.sum(window**2))
    total = 1.0
    j = 1
    while j * hop < n:
        c = float(np.sum(window[: n - j * hop] * window[j * hop :])) / e
        total += 2.0 * c * c
        j += 1
    return total


class WelchSegments:
    """Segments of a contiguous stream of ``channels`` signals, and their spectra.

    ``window`` (nperseg,), ``keep`` the rfft lines in [fmin_hz, fmax_hz], ``freqs_hz`` theirs,
    ``scale`` the one-sided density factor (as scipy.signal.csd with scaling="density"),
    ``overlap_factor``; :meth:`push` buffers samples (column 0 the times) and yields each
    completed segment; ``fill`` samples of the next one are buffered.
    """

    def __init__(self, config: WelchConfig, channels: int) -> None:
        self.config = config
        from scipy.signal import get_window

        n = config.nperseg
        self.window = np.asarray(get_window(config.window, n, fftbins=True), dtype=float)
        freqs = np.fft.rfftfreq(n, 1.0 / config.sample_rate_hz)
        self.keep = np.flatnonzero((freqs >= config.fmin_hz) & (freqs <= config.fmax_hz))
        if self.keep.size == 0:
            raise ParameterError(
                f"parameter frf.fmin_hz/fmax_hz: no line in [{config.fmin_hz}, "
                f"{config.fmax_hz}] Hz at a spacing of {1.0 / config.segment_s} Hz"
            )
        self.freqs_hz: NDArray[np.float64] = np.asarray(freqs[self.keep], dtype=np.float64)
        self._lines = slice(int(self.keep[0]), int(self.keep[-1]) + 1)  # keep is a range
        # Detrending by projection: the least-squares mean (and line) of a segment in an
        # orthonormal basis of the trend (the fit scipy.signal.detrend makes), removed from the
        # segment's spectrum as the spectra of the windowed basis functions times its
        # coefficients (the rfft is linear): the same spectrum to rounding, without a
        # least-squares solve and a second pass over the segment.
        cols = [np.ones(n)] if config.detrend == "constant" else [np.ones(n), np.arange(n) / n]
        self._trend = np.asarray(np.linalg.qr(np.stack(cols, axis=1))[0], dtype=float)
        self._trend_spec = np.fft.rfft(self._trend * self.window[:, None], axis=0)[self._lines]
        self.scale = 2.0 / (config.sample_rate_hz * float(np.sum(self.window**2)))
        self.overlap_factor = overlap_factor(self.window, n, config.hop)
        self._buf = np.empty((n, 1 + channels))
        self.fill = 0

    def discard_partial(self) -> int:
        """Drop the buffered partial segment (at a gap in the stream); returns samples dropped."""
        dropped, self.fill = self.fill, 0
        return dropped

    @property
    def samples_to_next_segment(self) -> int:
        """Samples still needed to complete the next segment."""
        return self.config.nperseg - self.fill

    def push(
        self, t: NDArray[np.float64], *columns: NDArray[np.float64]
    ) -> Iterator[NDArray[np.float64]]:
        """Buffer ``t`` (n,) and the blocks ``columns`` (n, c_k) side by side; yield the buffer
        (nperseg, 1 + channels) at each completed segment (valid until the next step)."""
        nper, hop = self.config.nperseg, self.config.hop
        buf = self._buf
        n = t.size
        i = 0
        while i < n:
            k = min(n - i, nper - self.fill)
            rows = slice(self.fill, self.fill + k)
            buf[rows, 0] = t[i : i + k]
            c = 1
            for col in columns:
                buf[rows, c : c + col.shape[1]] = col[i : i + k]
                c += col.shape[1]
            self.fill += k
            i += k
            if self.fill == nper:
                yield buf
                keep = nper - hop
                if keep > 0:
                    buf[:keep] = buf[hop:]
                self.fill = keep

    def spectrum(self, seg: NDArray[np.float64]) -> NDArray[np.complex128]:
        """rfft of the detrended, windowed segment (nperseg, c) at the kept lines: (nf, c)."""
        coef = self._trend.T @ seg  # (k, c): the segment's trend in the orthonormal basis
        spec = np.fft.rfft(seg * self.window[:, None], axis=0)[self._lines]
        return np.asarray(spec - self._trend_spec @ coef)

    def averaged_time_s(self, segments: int) -> float:
        """Data time spanned by ``segments`` averaged segments [s] (capped at memory_s when
        exponential)."""
        if segments == 0:
            return 0.0
        cfg = self.config
        span = ((segments - 1) * cfg.hop + cfg.nperseg) / cfg.sample_rate_hz
        return span if cfg.averaging == "linear" else min(span, cfg.memory_s)


class PowerOutliers:
    """A robust outlier test of Welch segments: a segment whose power in any channel (the sum of
    |spectrum|^2 over the kept lines) exceeds :data:`FACTOR` times that channel's median over
    the last :data:`HISTORY` segments is an outlier, and is left out of the averages (a spike
    within the physical limits, e.g. 1e5 m/s^2 on one accelerometer, would otherwise dominate
    the exponential average for minutes and take the verdicts with it).

    The factor: the power of one segment of stationary data over its ~1000-2000 lines scatters
    by a few per cent, and a real change of excitation (track, speed) moves it by a few times
    within a segment; 100 (20 dB) leaves both far inside and catches a spike that carries more
    energy than the whole segment's signal. The median is over every segment (outliers too), so
    a lasting rise of the level is followed after half the history (8 segments) instead of
    being refused for ever. The first :data:`MIN_HISTORY` segments are not tested."""

    FACTOR = 100.0
    HISTORY = 16
    MIN_HISTORY = 4

    def __init__(self) -> None:
        self._hist: list[NDArray[np.float64]] = []
        self.outliers = 0

    def reset(self) -> None:
        self._hist = []

    def check(self, spec: NDArray[np.complex128]) -> bool:
        """Whether the segment of spectrum ``spec`` (nf, channels) is an outlier (counted)."""
        p = np.asarray(np.sum(spec.real**2 + spec.imag**2, axis=0), dtype=np.float64)
        out = False
        if len(self._hist) >= self.MIN_HISTORY:
            med = np.median(np.stack(self._hist), axis=0)
            out = bool(np.any((med > 0.0) & (p > self.FACTOR * med)))
        self._hist.append(p)
        if len(self._hist) > self.HISTORY:
            del self._hist[0]
        if out:
            self.outliers += 1
        return out
