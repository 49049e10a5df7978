"""Pairing of sampled channels by timestamp, and input-health counters (pure, no clocks).

:class:`SampleAligner` pairs K channels (``["left", "right"]``, or
``["force_left", "force_right", "accel_left", "accel_right"]``) whose samples arrive separately
(one ROS message per sample, in any interleaving) into rows ``(t, values[K])`` in time order.
A row is formed when every channel has a sample within ``tolerance_s`` of the reference channel
(the first one); the row is stamped with the reference channel's time. It does what
message_filters' ApproximateTime would, with counts and reasons for everything it drops
(``unmatched``, ``expired``, ``reset`` and the time-base guard's reasons per channel). Keep the
tolerance below half the smallest sample interval and push the channels in interleaved pieces
spanning less than the horizon. The rules: ``docs/robustness.md`` (pairing channels by stamp).

:class:`InputHealth` counts samples, rates, gaps and rejections by channel and reason, in data
time; only staleness uses a clock, and the caller passes its time in.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, ParameterError
from .guard import GUARD_REASONS, GuardOptions, SignalLimits, TimeBaseGuard

__all__ = [
    "REJECT_REASONS",
    "AlignedRows",
    "ChannelHealth",
    "InputHealth",
    "SampleAligner",
]

#: Reasons a sample can be rejected or dropped, as counted by :class:`InputHealth`.
REJECT_REASONS: tuple[str, ...] = (*GUARD_REASONS, "unmatched", "expired", "reset", "gap")

_EMPTY = np.empty(0)


@dataclass
class ChannelHealth:
    """Counters of one input channel (data time)."""

    samples: int = 0  # accepted samples
    first_t: float = math.nan  # time of the first accepted sample [s]
    last_t: float = math.nan  # time of the last accepted sample [s]
    max_gap_s: float = 0.0  # largest interval between accepted samples [s]
    gaps: int = 0  # intervals longer than the gap limit
    rejected: dict[str, int] = field(default_factory=dict)
    # Rate window: samples and start time since the last rate reading.
    _win_n: int = 0
    _win_t0: float = math.nan
    _rate_hz: float = 0.0

    @property
    def rejected_total(self) -> int:
        return sum(self.rejected.values())


class InputHealth:
    """Samples, rates, gaps and rejections of named input channels.

    ``gap_limit_s``: an interval between accepted samples longer than this counts as a gap
    (None: no gap counting). Times are data times [s]; :meth:`mark_arrival` takes the caller's
    clock for staleness.
    """

    def __init__(self, channels: Sequence[str], gap_limit_s: float | None = None) -> None:
        if not channels:
            raise ParameterError("input health: need at least one channel")
        self.channels: dict[str, ChannelHealth] = {c: ChannelHealth() for c in channels}
        self.gap_limit_s = gap_limit_s
        self.last_arrival: float | None = None
        self.resets = 0

    def _get(self, channel: str) -> ChannelHealth:
        try:
            return self.channels[channel]
        except KeyError:
            raise InputError(
                f"channel {channel!r}: unknown (known: {list(self.channels)})"
            ) from None

    def accepted(self, channel: str, t: NDArray[np.float64], also: Sequence[str] = ()) -> None:
        """Record accepted samples at increasing times ``t`` [s] (shape (n,)) of ``channel``
        and of the channels ``also`` (e.g. both wheels of a batch: the intervals once)."""
        if t.size == 0:
            return
        inner: tuple[float, int] | None = None
        if t.size > 1:
            d = t[1:] - t[:-1]  # (np.diff, without its wrapper's cost per block)
            ngaps = int(np.count_nonzero(d > self.gap_limit_s)) if self.gap_limit_s else 0
            inner = float(d.max()), ngaps
        for name in (channel, *also):
            self._accepted(self._get(name), t, inner)

    def _accepted(
        self, h: ChannelHealth, t: NDArray[np.float64], inner: tuple[float, int] | None
    ) -> None:
        t0, t1 = float(t[0]), float(t[-1])
        if h.samples and math.isfinite(h.last_t) and t0 > h.last_t:
            first_gap = t0 - h.last_t
        else:
            first_gap = 0.0
        if inner is not None:
            gmax = max(first_gap, inner[0])
            ngaps = inner[1]
        else:
            gmax = first_gap
            ngaps = 0
        if self.gap_limit_s and first_gap > self.gap_limit_s:
            ngaps += 1
        h.max_gap_s = max(h.max_gap_s, gmax)
        h.gaps += ngaps
        if h.samples == 0:
            h.first_t = t0
        if h._win_n == 0 or not t0 >= h.last_t:
            h._win_t0 = t0
            h._win_n = 0
        h._win_n += t.size
        h.samples += t.size
        h.last_t = t1

    def rejected(self, channel: str, reason: str, n: int = 1) -> None:
        """Count ``n`` samples of ``channel`` rejected or dropped for ``reason``."""
        if n <= 0:
            return
        h = self._get(channel)
        h.rejected[reason] = h.rejected.get(reason, 0) + int(n)

    def mark_arrival(self, now_s: float) -> None:
        """Note that input arrived at the caller's clock time ``now_s`` [s]."""
        self.last_arrival = now_s

    def is_stale(self, now_s: float, stale_after_s: float) -> bool:
        """True if no input arrived in the last ``stale_after_s`` seconds of the caller's clock."""
        return self.last_arrival is None or now_s - self.last_arrival > stale_after_s

    def rate_hz(self, channel: str) -> float:
        """Sample rate [Hz] over the samples since the last call (data time); 0 if unknown.

        With fewer than two new samples the previous reading is returned.
        """
        h = self._get(channel)
        span = h.last_t - h._win_t0
        if h._win_n >= 2 and span > 0.0:
            h._rate_hz = (h._win_n - 1) / span
            h._win_n = 1
            h._win_t0 = h.last_t
        return h._rate_hz

    @property
    def rejected_total(self) -> int:
        return sum(h.rejected_total for h in self.channels.values())

    @property
    def samples_total(self) -> int:
        return sum(h.samples for h in self.channels.values())

    def key_values(self) -> list[tuple[str, str]]:
        """(key, value) pairs for a diagnostics status: per channel samples, rate, gaps, rejects.

        Reading the rates restarts their window (see :meth:`rate_hz`).
        """
        out: list[tuple[str, str]] = []
        for name, h in self.channels.items():
            out.append((f"{name}.samples", str(h.samples)))
            out.append((f"{name}.rate_hz", f"{self.rate_hz(name):.3f}"))
            out.append((f"{name}.last_t", f"{h.last_t:.9f}"))
            out.append((f"{name}.max_gap_s", f"{h.max_gap_s:.6f}"))
            out.append((f"{name}.gaps", str(h.gaps)))
            out.append((f"{name}.rejected", str(h.rejected_total)))
            for reason in sorted(h.rejected):
                out.append((f"{name}.rejected.{reason}", str(h.rejected[reason])))
        out.append(("rejected_total", str(self.rejected_total)))
        out.append(("aligner.resets", str(self.resets)))  # time-base restarts of the aligner
        return out


@dataclass(frozen=True)
class AlignedRows:
    """Rows paired by :class:`SampleAligner`: ``t`` (n,) [s], ``values`` (n, K)."""

    t: NDArray[np.float64]
    values: NDArray[np.float64]

    def __len__(self) -> int:
        return int(self.t.size)


class SampleAligner:
    """Pair K channels by timestamp within ``tolerance_s`` (see the module docstring).

    ``horizon_s``: how long (data time) a sample waits for its partners; ``reset_after_s``: a
    backward jump larger than this may be a new time base (default: ``horizon_s``);
    ``confirm_s``: how long (data time) every channel must go on from the earlier time before
    the aligner resets (default: half the horizon; 0 < ``confirm_s`` <= ``horizon_s``).
    ``value_limits``: per channel the largest plausible |value| (default: none);
    ``limits``: the stamp range and the interval floor (default :class:`SignalLimits`).
    """

    def __init__(
        self,
        channels: Sequence[str],
        tolerance_s: float,
        horizon_s: float = 1.0,
        reset_after_s: float | None = None,
        health: InputHealth | None = None,
        confirm_s: float | None = None,
        value_limits: Sequence[float] | None = None,
        limits: SignalLimits | None = None,
    ) -> None:
        if len(channels) < 1 or len(set(channels)) != len(channels):
            raise ParameterError(f"aligner channels: need distinct names, got {list(channels)!r}")
        if not (math.isfinite(tolerance_s) and tolerance_s >= 0.0):
            raise ParameterError(f"aligner tolerance_s: must be >= 0, got {tolerance_s!r}")
        if not (math.isfinite(horizon_s) and horizon_s > tolerance_s):
            raise ParameterError(
                f"aligner horizon_s: must be > tolerance ({tolerance_s}), got {horizon_s!r}"
            )
        self.names = list(channels)
        self._index = {c: i for i, c in enumerate(self.names)}
        self.tolerance_s = float(tolerance_s)
        self.horizon_s = float(horizon_s)
        self.reset_after_s = float(horizon_s if reset_after_s is None else reset_after_s)
        if not (math.isfinite(self.reset_after_s) and self.reset_after_s > 0.0):
            raise ParameterError(f"aligner reset_after_s: must be > 0, got {reset_after_s!r}")
        self.confirm_s = float(0.5 * horizon_s if confirm_s is None else confirm_s)
        if not (math.isfinite(self.confirm_s) and 0.0 < self.confirm_s <= self.horizon_s):
            raise ParameterError(
                f"aligner confirm_s: must be in (0, horizon_s = {horizon_s}], got {confirm_s!r}"
            )
        self.health = health if health is not None else InputHealth(self.names)
        k = len(self.names)
        self._t: list[NDArray[np.float64]] = [_EMPTY] * k
        self._v: list[NDArray[np.float64]] = [_EMPTY] * k
        self._last: list[float] = [-math.inf] * k
        # Per channel, the newest time that expires others' samples: the last sample's, once a
        # sample within horizon_s of it came before it (one stray stamped far ahead, which the
        # channel's next sample shows up, must not expire the other channels' waiting samples).
        self._vouched: list[float] = [-math.inf] * k
        lim = limits if limits is not None else SignalLimits()
        vl = list(value_limits) if value_limits is not None else [math.inf] * k
        if len(vl) != k:
            raise ParameterError(f"aligner value_limits: need {k} (one per channel), got {vl!r}")
        opts = [
            GuardOptions.from_limits(lim, self.reset_after_s, self.confirm_s, (v,)) for v in vl
        ]
        self._guards = [
            TimeBaseGuard(o, self._rejecter(name))
            for o, name in zip(opts, self.names, strict=True)
        ]

    def _rejecter(self, name: str) -> Callable[[str, int], None]:
        def reject(reason: str, n: int) -> None:
            self.health.rejected(name, reason, n)

        return reject

    @property
    def pending(self) -> dict[str, int]:
        """Samples waiting for partners, per channel."""
        return {c: int(self._t[i].size) for i, c in enumerate(self.names)}

    @property
    def held(self) -> dict[str, int]:
        """Samples held after an unconfirmed jump back in time, per channel."""
        return {c: self._guards[i].held for i, c in enumerate(self.names)}

    def reset(self) -> None:
        """Drop all pending and held samples (counted as ``reset``) and forget the channels'
        last times."""
        for i, c in enumerate(self.names):
            self.health.rejected(c, "reset", int(self._t[i].size) + self._guards[i].held)
            self._t[i] = _EMPTY
            self._v[i] = _EMPTY
            self._last[i] = -math.inf
            self._vouched[i] = -math.inf
            self._guards[i].forget()
        self.health.resets += 1

    def push(self, channel: str, t: ArrayLike, values: ArrayLike) -> AlignedRows:
        """Add samples of ``channel`` (times ``t`` [s] and values, shape (n,) each).

        Returns the rows completed by these samples, in time order (possibly none).
        """
        try:
            i = self._index[channel]
        except KeyError:
            raise InputError(f"channel {channel!r}: unknown (known: {self.names})") from None
        ta = np.asarray(t, dtype=np.float64).reshape(-1)
        va = np.asarray(values, dtype=np.float64).reshape(-1)
        if ta.size != va.size:
            raise InputError(
                f"channel {channel}: {ta.size} times but {va.size} values (need one per sample)"
            )
        parts: list[AlignedRows] = []
        if ta.size:
            need = self.confirm_s if self._others_confirm(i) else self.horizon_s
            for piece in self._guards[i].screen(ta, va.reshape(-1, 1), confirm_s=need):
                if piece.reset:  # this channel's jump back is confirmed: a new time base
                    parts.append(self._match())
                    self._confirm_reset(i, float(piece.t[0]))
                self._accept(i, piece.t, piece.values[:, 0])
        parts.append(self._match())
        self._expire()
        if len(parts) == 1:
            return parts[0]
        return AlignedRows(
            np.concatenate([p.t for p in parts]), np.concatenate([p.values for p in parts])
        )

    # --- internals --------------------------------------------------------------------------
    def _accept(self, i: int, t: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        """Append strictly increasing samples after the channel's last accepted time."""
        self.health.accepted(self.names[i], t)
        self._t[i] = np.concatenate((self._t[i], t)) if self._t[i].size else t
        self._v[i] = np.concatenate((self._v[i], v)) if self._v[i].size else v
        prev = float(t[-2]) if t.size > 1 else self._last[i]
        self._last[i] = float(t[-1])
        if not math.isfinite(prev) or self._last[i] - prev <= self.horizon_s:
            self._vouched[i] = self._last[i]
        else:
            self._vouched[i] = max(self._vouched[i], prev)

    def _others_confirm(self, i: int) -> bool:
        """Every other channel holds samples of a jump back spanning at least ``confirm_s``."""
        return all(
            self._guards[c].held_back_span >= self.confirm_s
            for c in range(len(self.names))
            if c != i
        )

    def _confirm_reset(self, i: int, new_t: float) -> None:
        """Channel ``i``'s jump back to ``new_t`` is confirmed: drop the old pending samples;
        the other channels' held samples become their pending ones (their guards take the new
        base); a channel already on the new base (within ``reset_after_s``) keeps its own."""
        for c, name in enumerate(self.names):
            g = self._guards[c]
            if c != i and not g.holds_back and abs(g.last_t - new_t) <= self.reset_after_s:
                continue  # it confirmed this jump itself before
            self.health.rejected(name, "reset", int(self._t[c].size))
            self._t[c], self._v[c] = _EMPTY, _EMPTY
            self._last[c] = -math.inf
            self._vouched[c] = -math.inf
            if c != i:
                if g.held and not g.holds_back:
                    self.health.rejected(name, "reset", g.held)  # a step ahead, undecided
                piece = g.adopt()
                if piece is not None:
                    self._accept(c, piece.t, piece.values[:, 0])
        self.health.resets += 1

    def _match(self) -> AlignedRows:
        k = len(self.names)
        if any(tc.size == 0 for tc in self._t):
            return AlignedRows(_EMPTY, np.empty((0, k)))
        tol = self.tolerance_s
        ref = self._t[0]
        n0 = ref.size
        if all(tc.size == n0 and (tc is ref or np.array_equal(tc, ref)) for tc in self._t[1:]):
            # Every channel holds samples at exactly the reference times (a batch message of
            # both wheels, or forces and accelerations stamped alike): every sample pairs with
            # the one at its own time and nothing is left; the rows the search below would give.
            vals = np.empty((n0, k))
            for c in range(k):
                vals[:, c] = self._v[c]
                self._t[c] = _EMPTY
                self._v[c] = _EMPTY
            return AlignedRows(ref.copy(), vals)
        matched = np.ones(n0, dtype=bool)
        decided = np.ones(n0, dtype=bool)
        near_idx: list[NDArray[np.intp]] = []
        for c in range(1, k):
            tc = self._t[c]
            j = np.searchsorted(tc, ref)
            lo = np.clip(j - 1, 0, tc.size - 1)
            hi = np.clip(j, 0, tc.size - 1)
            near = np.where(np.abs(tc[lo] - ref) <= np.abs(tc[hi] - ref), lo, hi)
            ok = np.abs(tc[near] - ref) <= tol
            matched &= ok
            decided &= ok | (self._last[c] >= ref + tol)
            near_idx.append(near)
        # Only a decided prefix may be consumed (rows must come out in time order).
        undecided = np.flatnonzero(~decided)
        kcut = int(undecided[0]) if undecided.size else n0
        if kcut == 0:
            return AlignedRows(_EMPTY, np.empty((0, k)))
        m = matched[:kcut]
        rows_t = ref[:kcut][m]
        vals = np.empty((rows_t.size, k))
        vals[:, 0] = self._v[0][:kcut][m]
        # Next possible reference time: later samples of the other channels older than it minus
        # the tolerance can never be matched.
        next_ref = float(ref[kcut]) if kcut < n0 else math.nextafter(float(ref[-1]), math.inf)
        self.health.rejected(self.names[0], "unmatched", int(kcut - np.count_nonzero(m)))
        for c in range(1, k):
            used = near_idx[c - 1][:kcut][m]
            vals[:, c] = self._v[c][used]
            tc = self._t[c]
            cut = int(np.searchsorted(tc, next_ref - tol, side="left"))
            if used.size:
                cut = max(cut, int(used[-1]) + 1)
            self.health.rejected(self.names[c], "unmatched", cut - int(used.size))
            self._t[c] = tc[cut:]
            self._v[c] = self._v[c][cut:]
        self._t[0] = ref[kcut:]
        self._v[0] = self._v[0][kcut:]
        return AlignedRows(rows_t, vals)

    def _expire(self) -> None:
        limit = max(self._vouched) - self.horizon_s
        for c in range(len(self.names)):
            tc = self._t[c]
            if tc.size and tc[0] < limit:
                cut = int(np.searchsorted(tc, limit, side="left"))
                self.health.rejected(self.names[c], "expired", cut)
                self._t[c] = tc[cut:]
                self._v[c] = self._v[c][cut:]
