"""The output spectrum of the two wheel accelerations: its streaming Welch estimator, each
line averaged with its own weight, wheel-order lines from the speed left out segment by segment
(docs/output-only.md).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import InputError, ParameterError
from ..conditions import MAX_SPEED_RATE_MPS2, SPEED_SPREAD_FLOOR_MPS, speed_unreliable_reason
from ..welch import WELCH_NUMBERS, PowerOutliers, WelchConfig, WelchSegments

__all__ = ["OmaConfig", "OutputSpectrum", "OutputSpectrumEstimator", "wheel_order_mask"]


@dataclass(frozen=True)
class OmaConfig(WelchConfig):
    """Settings of the output-only estimator; errors name the parameter.

    Welch settings as the FRF estimator's (``frf.*`` parameters): ``sample_rate_hz`` [Hz],
    ``segment_s`` [s] (4), ``overlap`` (0.5), ``window`` ("hann"), ``averaging``
    ("exponential" | "linear"), ``memory_s`` [s] (60), ``detrend`` ("linear"), ``fmin_hz``,
    ``fmax_hz`` [Hz]. Output-only settings (``oma.*`` parameters):

    - ``wheel_radius_m`` [m] (0 = unknown: no lines from the speed): rolling radius.
    - ``max_order`` (60): wheel orders k = 1..max_order masked from the speed.
    - ``line_guard_lines`` (2.0): lines masked each side of a wheel-order line or a detected
      line (the Hann main lobe is +/- 2 lines).
    - ``speed_horizon_s`` [s] (2.0): how long a segment waits for the speed covering it.
    - ``spike_ratio`` (3.0): pre-fit spike test: a line this many times above both
      neighbourhoods 3-4 lines away is set aside.
    - ``line_sigma`` (5.0), ``line_min_ratio`` (0.25): post-fit line test (see module doc).
    - ``min_clean_fraction`` (0.5): lines whose clean weight is below this fraction of the
      averaged segments are not fitted.
    - ``fit_halfwidth`` (6.0): half-width of the fit band in units of zeta_prior f (+/- 12 %
      at zeta 2 %; twice the FRF fit's: the background and the excitation's colour are
      unknowns here, and a wide band pins them: sigma at 60 s 0.25 Hz with 3, 0.17 with 6).
    - ``record_average`` ("whole" | "memory"): the average of a recorded run (replay, fleet;
      :func:`monitor.params.build_frf_monitor` with ``recorded``): linear over the whole
      record, or the live node's (``averaging``, ``memory_s``). The estimator reads
      ``averaging``; this only chooses it for a recorded run.
    """

    wheel_radius_m: float = 0.0
    max_order: int = 60
    line_guard_lines: float = 2.0
    speed_horizon_s: float = 2.0
    spike_ratio: float = 3.0
    line_sigma: float = 5.0
    line_min_ratio: float = 0.25
    min_clean_fraction: float = 0.5
    fit_halfwidth: float = 6.0
    record_average: str = "whole"

    def __post_init__(self) -> None:
        self._set_numbers(
            {
                "sample_rate_hz": "sample_rate_hz",
                **WELCH_NUMBERS,
                "wheel_radius_m": "wheelset.wheel_radius",
                **{
                    name: f"oma.{name}"
                    for name in (
                        "line_guard_lines",
                        "speed_horizon_s",
                        "spike_ratio",
                        "line_sigma",
                        "line_min_ratio",
                        "min_clean_fraction",
                        "fit_halfwidth",
                    )
                },
            }
        )
        self._check_welch("sample_rate_hz")
        if not self.wheel_radius_m >= 0.0:
            raise ParameterError(
                f"parameter wheelset.wheel_radius: must be >= 0 (0 = unknown), got "
                f"{self.wheel_radius_m}"
            )
        if isinstance(self.max_order, bool) or not isinstance(self.max_order, int):
            raise ParameterError(
                f"parameter oma.max_order: expected an integer, got {self.max_order!r}"
            )
        if not 1 <= self.max_order <= 10000:
            raise ParameterError(
                f"parameter oma.max_order: must be in 1..10000, got {self.max_order}"
            )
        for name, lo, hi in (
            ("line_guard_lines", 0.0, 50.0),
            ("speed_horizon_s", 0.0, 60.0),
            ("spike_ratio", 1.0, 1e6),
            ("line_sigma", 1.0, 1e6),
            ("line_min_ratio", 0.0, 1e6),
            ("min_clean_fraction", 0.0, 1.0),
            ("fit_halfwidth", 1.0, 20.0),
        ):
            v = getattr(self, name)
            if not lo <= v <= hi:
                raise ParameterError(f"parameter oma.{name}: must be in [{lo}, {hi}], got {v}")
        if self.record_average not in ("whole", "memory"):
            raise ParameterError(
                f"parameter oma.record_average: expected whole or memory, got "
                f"{self.record_average!r}"
            )
        self._check_window()


def wheel_order_mask(
    freqs_hz: NDArray[np.float64],
    frot_range_hz: tuple[float, float],
    max_order: int,
    guard_hz: float,
) -> NDArray[np.bool_]:
    """True at the lines within ``guard_hz`` of [k f_lo, k f_hi] for k = 1..max_order."""
    lo, hi = frot_range_hz
    mask = np.zeros(freqs_hz.size, dtype=bool)
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= 0.0 or freqs_hz.size == 0:
        return mask
    df = freqs_hz[1] - freqs_hz[0] if freqs_hz.size > 1 else 1.0
    f0 = float(freqs_hz[0])
    top = float(freqs_hz[-1])
    for k in range(1, max_order + 1):
        a, b = k * lo - guard_hz, k * hi + guard_hz
        if a > top:
            break
        i0 = max(0, math.ceil((a - f0) / df - 1e-9))
        i1 = min(freqs_hz.size - 1, math.floor((b - f0) / df + 1e-9))
        if i1 >= i0:
            mask[i0 : i1 + 1] = True
    return mask


@dataclass(frozen=True)
class OutputSpectrum:
    """The averaged output spectral matrix and its per-line statistics.

    ``freqs_hz`` (nf,); ``g`` (nf, 2, 2) one-sided cross-spectral densities of (a_left,
    a_right) [(m/s^2)^2/Hz]; ``n_d`` (nf,) independent averages per line (0 where every
    segment was masked); ``clean_fraction`` (nf,) of the averaged weight that was clean;
    ``n_averages`` of an unmasked line; ``segments``; ``averaged_time_s`` [s]; ``t_end`` [s]
    end of the newest segment; ``speed_mps`` weighted mean |speed| of the averaged segments
    (NaN when none was known); ``masked_segments`` segments that masked some line;
    ``unknown_speed_segments`` segments for which no speed was known (with a radius set).
    """

    freqs_hz: NDArray[np.float64]
    g: NDArray[np.complex128]
    n_d: NDArray[np.float64]
    clean_fraction: NDArray[np.float64]
    n_averages: float
    segments: int
    averaged_time_s: float
    t_end: float
    speed_mps: float
    masked_segments: int
    unknown_speed_segments: int
    #: (nf,) mean over the averaged segments of the squared segment power (the trace of a
    #: segment's spectral matrix) over the square of its mean, per line: 2 for a stationary
    #: random response (a segment's power at a line is exponentially distributed), about
    #: 1 / f for a line a sweep crosses in a fraction f of the segments (None: not kept).
    power_dispersion: NDArray[np.float64] | None = None

    @property
    def first_eigenvalue(self) -> NDArray[np.float64]:
        """Largest eigenvalue of G per line (the first singular value of FDD)."""
        a = self.g[:, 0, 0].real
        d = self.g[:, 1, 1].real
        b = np.abs(self.g[:, 0, 1])
        return np.asarray(0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b**2))


@dataclass
class _Pending:
    t0: float
    t1: float
    spec: NDArray[np.complex128]  # (nf, 2)


class OutputSpectrumEstimator:
    """Streaming per-line Welch estimate of the output spectral matrix (module docstring).

    ``push(t, y)`` contiguous samples (split at gaps and call :meth:`discard_partial`),
    ``push_speed(t, v)`` speed samples in time order, ``estimate()`` the current
    :class:`OutputSpectrum` (None before the first segment was averaged).
    """

    #: Speed samples older than this before the oldest pending segment are dropped [s].
    SPEED_KEEP_S = 5.0

    def __init__(self, config: OmaConfig) -> None:
        self.config = config
        self._seg = WelchSegments(config, 2)  # a_l, a_r
        self._keep = self._seg.keep
        self.freqs_hz: NDArray[np.float64] = self._seg.freqs_hz
        self.df = config.sample_rate_hz / config.nperseg
        self._scale = self._seg.scale
        self._overlap = self._seg.overlap_factor
        self._lam = config.forgetting_factor
        #: Called with the end time [s] of each segment right after it was averaged (the
        #: pipeline fits there: the same states whatever the chunking).
        self.on_segment: Callable[[float], None] | None = None
        #: Segments left out as outliers (a spike: :class:`~.welch.PowerOutliers`).
        self.outliers = PowerOutliers()
        self.reset()

    def reset(self) -> None:
        """Forget everything (averages, partial segment, pending segments, speed)."""
        self.outliers.reset()
        nf = self._keep.size
        self._g = np.zeros((nf, 2, 2), dtype=complex)
        self._w = np.zeros(nf)
        self._w2 = np.zeros(nf)
        self._p2 = np.zeros(nf)  # weighted sum of the squared segment power, per line
        self._wall = 0.0  # weight of all segments (clean or not)
        self._wall2 = 0.0
        self._speed_sum = 0.0
        self._speed_w = 0.0
        self._wbad = 0.0
        self._wunk = 0.0  # weight of the segments without a speed once one was seen
        self._speed_seen = False
        #: Segments without a speed after one was seen (the speed topic went silent).
        self.speed_missing_segments = 0
        self.inconsistent_speed_segments = 0
        self.speed_spread: tuple[float, float] | None = None
        self.segments = 0
        self.masked_segments = 0
        self.unknown_speed_segments = 0
        #: Speed samples dropped before the data reached them (more than about
        #: :data:`SPEED_LEAD_S` ahead of it).
        self.speed_dropped_ahead = 0
        self._seg.fill = 0
        self._t_end = math.nan
        self._last_t = -math.inf
        self._pending: list[_Pending] = []
        self._vt: list[float] = []
        self._speed_ahead: tuple[float, float] | None = None
        self._vv: list[float] = []

    def discard_partial(self) -> int:
        """Drop the buffered partial segment (at a gap); returns the samples dropped."""
        return self._seg.discard_partial()

    @property
    def samples_to_next_segment(self) -> int:
        return self._seg.samples_to_next_segment

    @property
    def uses_speed(self) -> bool:
        return self.config.wheel_radius_m > 0.0

    # --- input --------------------------------------------------------------------------------
    def push_speed(self, t: ArrayLike, v: ArrayLike) -> int:
        """Add vehicle speed samples ``t`` (n,) [s], ``v`` (n,) [m/s] (sign ignored). Samples not
        after the previous one are dropped; returns the number kept. Raises InputError on
        mismatched shapes or non-finite values (nothing added)."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        vv = np.asarray(v, dtype=float).reshape(-1)
        if tt.shape != vv.shape:
            raise InputError(f"speed input: expected t (n,), v (n,); got {tt.shape}, {vv.shape}")
        if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(vv))):
            raise InputError("speed input: non-finite sample (NaN or inf) in t or speed")
        kept = 0
        last = self._vt[-1] if self._vt else -math.inf
        for ti, vi in zip(tt.tolist(), np.abs(vv).tolist(), strict=True):
            if not ti > last:
                continue
            if last > -math.inf and ti - last > self.SPEED_JUMP_S:
                # Far ahead: a stray (one wrong stamp would block every later sample) or the
                # speed going on after a pause; held until the next sample tells (issue 20).
                held = self._speed_ahead
                self._speed_ahead = (ti, vi)
                if held is None or not 0.0 < ti - held[0] <= self.SPEED_JUMP_S:
                    continue
                self._vt.append(held[0])
                self._vv.append(held[1])
                kept += 1
            self._speed_ahead = None
            self._vt.append(ti)
            self._vv.append(vi)
            last = ti
            kept += 1
        if kept:
            self._speed_seen = True
            self._drain()
        return kept

    def push(self, t: ArrayLike, y: ArrayLike) -> list[float]:
        """Add contiguous samples ``t`` (n,) [s], ``y`` (n, 2) [m/s^2]; returns the end times of
        the segments completed by this call (they are averaged now or once their speed is
        known). Raises InputError on mismatched shapes or non-finite values."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        yy = np.asarray(y, dtype=float)
        n = tt.size
        if yy.shape != (n, 2):
            raise InputError(
                f"output-only input: expected t (n,), y (n, 2); got {tt.shape}, {yy.shape}"
            )
        if not (np.all(np.isfinite(tt)) and np.all(np.isfinite(yy))):
            raise InputError("output-only input: non-finite sample (NaN or inf) in t or outputs")
        done: list[float] = []
        for buf in self._seg.push(tt, yy):
            t0, t1 = float(buf[0, 0]), float(buf[-1, 0])
            self._pending.append(_Pending(t0, t1, self._seg.spectrum(buf[:, 1:3])))
            done.append(t1)
        if n:
            self._last_t = max(self._last_t, float(tt[-1]))
            self._drain()
        return done

    def flush(self) -> int:
        """Average the segments still waiting for their speed with the speed known so far (at
        the end of a stream); returns how many."""
        n = len(self._pending)
        while self._pending:
            self._average(self._pending.pop(0))
        return n

    @property
    def pending(self) -> int:
        """Completed segments waiting for their speed."""
        return len(self._pending)

    def _drain(self) -> None:
        horizon = self.config.speed_horizon_s
        while self._pending:
            p = self._pending[0]
            if self.uses_speed:
                have = bool(self._vt) and self._vt[-1] >= p.t1
                if not have and self._last_t < p.t1 + horizon:
                    return
            self._pending.pop(0)
            self._average(p)
        self._trim_speed()

    #: A speed sample this far [s] after the last one is held until the next one confirms it.
    SPEED_JUMP_S = 60.0

    #: Speed samples kept behind the newest whatever the data does [s] (the accelerations
    #: may stop while the speed goes on): the pending wait, a segment and the lead the
    #: condition topics may have on the data (ConditionAverager.LEAD_S); and at most this many.
    SPEED_LEAD_S = 120.0
    MAX_SPEED_SAMPLES = 2**17

    def _trim_speed(self) -> None:
        if not self._vt:
            return
        oldest = self._pending[0].t0 if self._pending else self._last_t - self.config.segment_s
        cut = oldest - self.SPEED_KEEP_S
        window = self.SPEED_KEEP_S + self.config.segment_s + self.config.speed_horizon_s
        cut = max(cut, self._vt[-1] - window - self.SPEED_LEAD_S)
        over = len(self._vt) - self.MAX_SPEED_SAMPLES
        if over > 0:
            cut = max(cut, self._vt[over])
        k = 0
        while k < len(self._vt) - 1 and self._vt[k + 1] < cut:
            k += 1
        if k:
            # Samples still ahead of the data when dropped: the data stopped, or a caller
            # pushed the speed far ahead of it (the segments there get no speed).
            self.speed_dropped_ahead += k - bisect.bisect_right(self._vt, self._last_t, 0, k)
            del self._vt[:k]
            del self._vv[:k]

    def _speed_range(self, t0: float, t1: float) -> tuple[float, float] | None:
        """(min, max) |speed| over [t0, t1] from the samples inside and the bracketing ones."""
        if not self._vt:
            return None
        vt = np.asarray(self._vt)
        vv = np.asarray(self._vv)
        horizon = self.config.speed_horizon_s
        i0 = int(np.searchsorted(vt, t0, side="right")) - 1  # last sample <= t0
        i1 = int(np.searchsorted(vt, t1, side="left"))  # first sample >= t1
        lo = max(i0, 0)
        hi = min(i1, vt.size - 1)
        sel = slice(lo, hi + 1)
        ts = vt[sel]
        if ts.size == 0 or ts[-1] < t0 - horizon or ts[0] > t1 + horizon:
            return None
        vals = vv[sel]
        return float(np.min(vals)), float(np.max(vals))

    def _average(self, p: _Pending) -> None:
        cfg = self.config
        if self.outliers.check(p.spec):  # a spike: not averaged; the fits stay on schedule
            self._t_end = p.t1
            if self.on_segment is not None:
                self.on_segment(p.t1)
            return
        nf = self.freqs_hz.size
        clean = np.ones(nf)
        speed = math.nan
        rng = self._speed_range(p.t0, p.t1)
        bad = 0.0
        if rng is not None:  # the mean speed (the whirl fit's) also without a radius
            if rng[1] - rng[0] > MAX_SPEED_RATE_MPS2 * cfg.segment_s + SPEED_SPREAD_FLOOR_MPS:
                bad = 1.0  # not a vehicle's speed over one segment: none for this segment
                self.inconsistent_speed_segments += 1
                self.speed_spread = rng
            else:
                speed = 0.5 * (rng[0] + rng[1])
        unknown = 0.0
        if rng is None and self._speed_seen:
            unknown = 1.0
            self.speed_missing_segments += 1
        if self.uses_speed:
            if rng is None:
                self.unknown_speed_segments += 1
            else:
                two_pi_r = 2.0 * math.pi * cfg.wheel_radius_m
                mask = wheel_order_mask(
                    self.freqs_hz,
                    (rng[0] / two_pi_r, rng[1] / two_pi_r),
                    cfg.max_order,
                    cfg.line_guard_lines * self.df,
                )
                if mask.any():
                    clean[mask] = 0.0
                    self.masked_segments += 1
        spec = p.spec
        g = spec[:, :, None] * spec.conj()[:, None, :] * self._scale
        power = np.sum(np.abs(spec) ** 2, axis=1) * self._scale  # the trace of g
        lam = self._lam
        if lam == 1.0:
            self._g += clean[:, None, None] * g
            self._p2 += clean * power**2
            self._w += clean
            self._w2 += clean
            self._wall += 1.0
            self._wall2 += 1.0
            self._wbad += bad
            self._wunk += unknown
            if math.isfinite(speed):
                self._speed_sum += speed
                self._speed_w += 1.0
        else:
            a = 1.0 - lam
            # Every line forgets at the same rate; only clean lines add: a masked line keeps its
            # average and loses independent averages (n_d) as the memory moves on.
            self._g *= lam
            self._g += (a * clean)[:, None, None] * g
            self._p2 = lam * self._p2 + a * clean * power**2
            self._w = lam * self._w + a * clean
            self._w2 = lam * lam * self._w2 + a * a * clean
            self._wall = lam * self._wall + a
            self._wall2 = lam * lam * self._wall2 + a * a
            self._wbad = lam * self._wbad + a * bad
            self._wunk = lam * self._wunk + a * unknown
            self._speed_sum *= lam
            self._speed_w *= lam
            if math.isfinite(speed):
                self._speed_sum += a * speed
                self._speed_w += a
        self.segments += 1
        self._t_end = p.t1
        if self.on_segment is not None:
            self.on_segment(p.t1)

    # --- output -------------------------------------------------------------------------------
    def speed_unreliable(self) -> str | None:
        """Why the averaged speed cannot be trusted (as the FRF pipeline's: inconsistent, or
        missing after a speed was seen), or None."""
        wall = self._wall if self._wall > 0.0 else math.inf
        return speed_unreliable_reason(
            self.config.segment_s,
            (self._wbad / wall, self.inconsistent_speed_segments, self.speed_spread),
            (self._wunk / wall, self.speed_missing_segments),
            self.config.speed_horizon_s,
        )

    @property
    def speed_buffered(self) -> int:
        """Speed samples held now."""
        return len(self._vt)

    @property
    def t_end(self) -> float:
        """End time [s] of the newest averaged segment (NaN before the first)."""
        return self._t_end

    @property
    def n_averages(self) -> float:
        if self._wall2 == 0.0:
            return 0.0
        return self._wall**2 / self._wall2 / self._overlap

    @property
    def averaged_time_s(self) -> float:
        return self._seg.averaged_time_s(self.segments)

    def estimate(self) -> OutputSpectrum | None:
        if self.segments == 0:
            return None
        w = self._w
        safe = np.where(w > 0.0, w, 1.0)
        g = np.asarray(self._g / safe[:, None, None], dtype=complex)
        g[w <= 0.0] = np.nan
        with np.errstate(divide="ignore", invalid="ignore"):
            n_d = np.where(self._w2 > 0.0, w**2 / np.where(self._w2 > 0, self._w2, 1.0), 0.0)
        n_d = n_d / self._overlap
        frac = np.minimum(w / max(self._wall, 1e-300), 1.0)
        mean_p = np.trace(g, axis1=1, axis2=2).real
        with np.errstate(divide="ignore", invalid="ignore"):
            dispersion = np.asarray(self._p2 / safe / mean_p**2, dtype=float)
        return OutputSpectrum(
            freqs_hz=self.freqs_hz,
            g=g,
            n_d=n_d,
            clean_fraction=frac,
            n_averages=self.n_averages,
            segments=self.segments,
            averaged_time_s=self.averaged_time_s,
            t_end=self._t_end,
            speed_mps=self._speed_sum / self._speed_w if self._speed_w > 0 else math.nan,
            masked_segments=self.masked_segments,
            unknown_speed_segments=self.unknown_speed_segments,
            power_dispersion=dispersion,
        )
