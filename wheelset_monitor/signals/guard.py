"""One time-base guard for every sampled stream: plausibility, order, strays, jumps (pure).

:class:`TimeBaseGuard` screens a stream of samples ``(t, values[k])`` before anything stateful
sees them, and passes on only samples that are finite, within their physical limits
(:class:`SignalLimits`) and strictly later than the last one passed on, by at least the interval
floor. The integrator, the FRF monitor pipeline and each channel of the :class:`SampleAligner`
use it, so that the same rules hold everywhere. A stray stamped ahead or a jump back is *held*
until the stream tells what it was (a gap or a stray; a new time base after ``confirm_s`` or
stale samples): no single stray or stale sample is passed on, and no other sample is lost or
withheld because of one. With ``confirm_ahead`` a step ahead is a gap only once the samples
after it span as long as the step exceeded the expected one (at most ``confirm_s``): two samples
50 s ahead in a row are strays, not the time base. The rules: docs/robustness.md.

:meth:`TimeBaseGuard.screen` returns :class:`Piece` s: runs of passed-on samples in time order;
``reset`` marks a piece that starts a confirmed new time base (the consumer resets its state
first). Rejections are counted in :attr:`TimeBaseGuard.counts` (and reported to ``on_reject``).
The rules per sample, reason by reason: ``docs/robustness.md`` (the time-base guard).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..config.schema import Param, Relation, Schema
from ..errors import ParameterError

__all__ = [
    "GUARD_REASONS",
    "GuardOptions",
    "Piece",
    "SignalLimits",
    "TimeBaseGuard",
    "later_rows",
]

#: Reasons the guard rejects a sample for.
GUARD_REASONS: tuple[str, ...] = (
    "nonfinite",
    "implausible",
    "stamp_range",
    "duplicate",
    "out_of_order",
    "too_close",
)

_FloatArray = NDArray[np.float64]
_BURST = 0.25  # a step below this fraction of the typical interval is too close
_MEAN_OVER = 8  # samples of the running mean interval
_SMALL = 16  # blocks up to this size are checked with plain floats


def _positive(name: str, value: float, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name}: expected a number, got {value!r}")
    v = float(value)
    if not (v > 0.0 and (math.isfinite(v) or (allow_inf and v == math.inf))):
        raise ParameterError(f"parameter {name}: must be > 0, got {value!r}")
    return v


#: The ``limits.*`` parameters of the deflection node (rows of its schema): the fields of
#: :class:`SignalLimits` of the same names take their defaults and checks from them.
LIMIT_PARAMETERS = Schema(
    (
        Param(
            "limits.max_abs_force_n",
            2e6,
            "N",
            "a wheel force of larger magnitude is rejected (implausible)",
            lo=0.0,
            lo_open=True,
            hi=1e12,
        ),
        Param(
            "limits.min_interval_s",
            2e-5,
            "s",
            "a stamp closer than this to the last is rejected (too_close)",
            lo=1e-9,
            hi=1e-3,
        ),
        Param(
            "limits.stamp_min_s",
            0.0,
            "s",
            "earlier stamps are rejected (stamp_range)",
            lo=-(2.0**31),
            hi=2.0**31,
        ),
        Param(
            "limits.stamp_max_s",
            float(2**31 - 1),
            "s",
            "later stamps are rejected (stamp_range)",
            lo=-(2.0**31),
            hi=2.0**31,
        ),
    )
)
#: stamp_min_s < stamp_max_s.
LIMIT_RELATIONS = (Relation("limits.stamp_min_s", "limits.stamp_max_s"),)
_LIMIT_FIELDS = ("max_abs_force_n", "min_interval_s", "stamp_min_s", "stamp_max_s")


def _limit(name: str) -> float:
    return float(LIMIT_PARAMETERS["limits." + name].default)


@dataclass(frozen=True)
class SignalLimits:
    """Physical limits of the input samples; beyond them a sample is rejected (SI units).

    ``max_abs_force_n``: |wheel contact force| (a 060EA wheel carries about 1e5 N, impacts a few
    times that). ``max_abs_accel_mps2``: |axle-box acceleration| (1e5 m/s^2: 10 000 g).
    ``stamp_min_s``/``stamp_max_s``: the sample times a ROS stamp can carry (int32 seconds).
    ``min_interval_s``: the interval floor (20 us: 50 kHz); closer samples are rejected.
    """

    max_abs_force_n: float = _limit("max_abs_force_n")
    max_abs_accel_mps2: float = 1.0e5
    stamp_min_s: float = _limit("stamp_min_s")
    stamp_max_s: float = _limit("stamp_max_s")
    min_interval_s: float = _limit("min_interval_s")

    def __post_init__(self) -> None:
        values: dict[str, float] = {}
        for f in _LIMIT_FIELDS:
            name = "limits." + f
            values[name] = LIMIT_PARAMETERS[name].check(getattr(self, f))
            object.__setattr__(self, f, values[name])
        for r in LIMIT_RELATIONS:
            r.check(values, LIMIT_PARAMETERS)
        # (not a node parameter: the FRF monitor's accelerations)
        _positive("limits.max_abs_accel_mps2", self.max_abs_accel_mps2, allow_inf=True)


@dataclass(frozen=True)
class GuardOptions:
    """Options of :class:`TimeBaseGuard` [s] (see the module docstring).

    ``value_limits``: per value column the largest accepted |value| (inf: none); ``back_s``: a
    time this much before the last is held as a possible new time base (less: ``out_of_order``);
    ``confirm_s``: how long held samples must go on to become the time base; ``ahead_factor``:
    a step more than this many last intervals ahead is held until the next sample.
    """

    back_s: float
    confirm_s: float
    value_limits: tuple[float, ...] = ()
    ahead_factor: float = 2.5
    #: Confirm a step ahead like a jump back (for as long as the step, at most confirm_s)
    #: instead of by the next sample: for a consumer whose state a false gap would cost (the
    #: FRF monitor's averages), at the price of holding the samples after a gap that long.
    confirm_ahead: bool = False
    min_interval_s: float = 2.0e-5
    stamp_min_s: float = 0.0
    stamp_max_s: float = float(2**31 - 1)

    def __post_init__(self) -> None:
        _positive("back_s", self.back_s)
        _positive("confirm_s", self.confirm_s)
        _positive("min_interval_s", self.min_interval_s)
        if not (math.isfinite(self.ahead_factor) and self.ahead_factor > 1.0):
            raise ParameterError(f"guard ahead_factor: must be > 1, got {self.ahead_factor!r}")
        for v in self.value_limits:
            _positive("value limit", v, allow_inf=True)
        if not self.stamp_min_s < self.stamp_max_s:
            raise ParameterError("guard stamp range: need stamp_min_s < stamp_max_s")

    @classmethod
    def from_limits(
        cls,
        limits: SignalLimits,
        back_s: float,
        confirm_s: float,
        value_limits: Sequence[float] = (),
        confirm_ahead: bool = False,
    ) -> GuardOptions:
        return cls(
            back_s=back_s,
            confirm_s=confirm_s,
            value_limits=tuple(float(v) for v in value_limits),
            confirm_ahead=confirm_ahead,
            min_interval_s=limits.min_interval_s,
            stamp_min_s=limits.stamp_min_s,
            stamp_max_s=limits.stamp_max_s,
        )


@dataclass(frozen=True)
class Piece:
    """Samples passed on: ``t`` (m,) strictly increasing, ``values`` (m, k); ``reset``: the
    first sample of a confirmed new time base (reset the state before taking them)."""

    t: _FloatArray
    values: _FloatArray
    reset: bool = False

    def __len__(self) -> int:
        return int(self.t.size)


class TimeBaseGuard:
    """Screen one stream of samples (see the module docstring).

    ``on_reject(reason, n)`` (optional) is called for every rejection, besides :attr:`counts`.
    """

    def __init__(
        self,
        options: GuardOptions,
        on_reject: Callable[[str, int], None] | None = None,
    ) -> None:
        self.options = options
        self.on_reject = on_reject
        self.counts: dict[str, int] = dict.fromkeys(GUARD_REASONS, 0)
        #: Confirmed jumps back to a new time base.
        self.jumps = 0
        self._limits: _FloatArray | None = None
        if options.value_limits and any(math.isfinite(v) for v in options.value_limits):
            self._limits = np.asarray(options.value_limits, dtype=np.float64)
        self._one_limit = self._limits is not None and bool(
            np.all(self._limits == self._limits[0])
        )
        self._dbuf = np.empty(0)  # work buffer of the interval check
        self._last = -math.inf  # time of the last sample passed on
        self._dt = math.nan  # the typical interval: a running mean of those passed on
        # Held samples: their times and values (lists of pieces), the direction of the hold.
        self._held_t: list[_FloatArray] = []
        self._held_v: list[_FloatArray] = []
        self._held_n = 0
        self._held_first = math.nan
        self._held_last = math.nan
        self._held_back = False

    # --- state --------------------------------------------------------------------------------
    @property
    def last_t(self) -> float:
        """Time of the last sample passed on (-inf before any, or after :meth:`forget`)."""
        return self._last

    @property
    def held(self) -> int:
        """Samples held (a possible jump back or a step ahead not yet told apart)."""
        return self._held_n

    @property
    def holds_back(self) -> bool:
        """Samples of a possible jump back are held."""
        return bool(self._held_n and self._held_back)

    @property
    def held_back_span(self) -> float:
        """Data time [s] spanned by held samples of a jump back (0 if none)."""
        if not (self._held_n and self._held_back):
            return 0.0
        return self._held_last - self._held_first

    def forget(self) -> None:
        """Forget the time base and drop held samples (not counted): the next sample starts."""
        self._last = -math.inf
        self._dt = math.nan
        self._drop_held()

    def resume(self, last_t: float) -> None:
        """Take ``last_t`` [s] as the time of the last sample passed on (a state restored from
        a file): samples before it are then a jump back (a new time base once confirmed), not
        rejected one by one as out of order."""
        self._drop_held()
        self._dt = math.nan
        self._last = float(last_t) if math.isfinite(last_t) else -math.inf

    def adopt(self) -> Piece | None:
        """Take the held jump back as the time base now (the caller confirmed it): its samples,
        or None (nothing held back; the time base is forgotten)."""
        if not (self._held_n and self._held_back):
            self.forget()
            return None
        piece = self._release(reset=True)
        self.jumps += 1
        return piece

    def _reject(self, reason: str, n: int = 1) -> None:
        if n > 0:
            self.counts[reason] += n
            if self.on_reject is not None:
                self.on_reject(reason, n)

    def _drop_held(self) -> None:
        self._held_t, self._held_v = [], []
        self._held_n = 0
        self._held_first = self._held_last = math.nan

    def _hold(self, t: _FloatArray, v: _FloatArray, back: bool) -> None:
        if not self._held_n:
            self._held_first = float(t[0])
            self._held_back = back
        self._held_t.append(t.copy())  # the caller may reuse its arrays
        self._held_v.append(v.copy())
        self._held_n += int(t.size)
        self._held_last = float(t[-1])

    def _release(self, reset: bool) -> Piece:
        t = np.concatenate(self._held_t) if len(self._held_t) > 1 else self._held_t[0]
        v = np.concatenate(self._held_v) if len(self._held_v) > 1 else self._held_v[0]
        self._drop_held()
        self._dt = float(t[-1] - t[0]) / (t.size - 1) if t.size > 1 else math.nan
        self._last = float(t[-1])
        return Piece(t, v, reset)

    def _floor(self) -> float:
        """A step below this from the last sample is too close (a burst of stamps)."""
        floor = self.options.min_interval_s
        return max(floor, _BURST * self._dt) if self._dt > 0 else floor

    def _ahead(self) -> float:
        """A step beyond this from the last sample is held (a gap or a stray ahead)."""
        back = self.options.back_s
        return min(back, self.options.ahead_factor * self._dt) if self._dt > 0 else back

    # --- screening ----------------------------------------------------------------------------
    def screen(
        self, t: _FloatArray, values: _FloatArray, confirm_s: float | None = None
    ) -> list[Piece]:
        """Screen samples ``t`` (n,) with ``values`` (n, k); returns the pieces passed on.

        ``confirm_s`` overrides the option for this call (the aligner asks for longer while the
        other channels have not jumped back too).
        """
        n = t.size
        if n == 0:
            return []
        o = self.options
        if n <= _SMALL and not self._held_n and self._last > -math.inf:
            # A few samples (the live nodes' blocks): the usual case checked with plain floats.
            tl = t.tolist()
            if o.stamp_min_s <= tl[0] and tl[-1] <= o.stamp_max_s and self._values_ok(values):
                lo, hi = self._floor(), self._ahead()
                prev = last = self._last
                for x in tl:
                    if not lo <= x - prev <= hi:  # (NaN fails)
                        break
                    prev = x
                else:
                    mean = (prev - last) / n
                    dt = self._dt
                    self._dt = mean if not dt > 0 else dt + (mean - dt) * (n / _MEAN_OVER)
                    if n >= _MEAN_OVER:
                        self._dt = mean
                    self._last = prev
                    return [Piece(t, values)]
        elif (
            not self._held_n
            and self._last > -math.inf
            and float(t[0]) >= o.stamp_min_s
            and float(t[-1]) <= o.stamp_max_s
            and self._values_ok(values)
            and self._run(t) == n
        ):
            # The usual case: the block goes on from the last sample (its times are then
            # finite and increasing, so within the stamp range of its ends).
            self._pass(t, 0, n, [])
            return [Piece(t, values)]
        good = self._plausible(t, values)
        if good is not None:
            t, values = t[good], values[good]
            n = t.size
            if n == 0:
                return []
        confirm = self.options.confirm_s if confirm_s is None else confirm_s
        out: list[Piece | tuple[int, int]] = []
        i = 0
        while i < n:
            if not self._held_n:
                k = self._run(t[i:])
                if k:
                    self._pass(t, i, i + k, out)
                    i += k
                    continue
            i = self._one(t, values, i, confirm, out)
        return _pieces(t, values, out)

    def step_bounds(self) -> tuple[float, float]:
        """(lo, hi): a step from the last sample within them goes on from it (nothing held)."""
        return self._floor(), self._ahead()

    def advance(self, t: _FloatArray) -> None:
        """Take ``t`` as passed on without screening it: for a caller that has checked the
        samples itself (finite, plausible values, every step within :meth:`step_bounds`)."""
        n = t.size
        last = float(t[-1])
        mean = (last - self._last) / n
        dt = self._dt
        self._dt = mean if (n >= _MEAN_OVER or not dt > 0) else dt + (mean - dt) * (n / _MEAN_OVER)
        self._last = last

    def values_ok(self, v: _FloatArray) -> bool:
        """Every value finite and within its limit."""
        return self._values_ok(v)

    def _values_ok(self, v: _FloatArray) -> bool:
        """Every value finite and within its limit (a few reductions; NaN fails them all)."""
        lim = self._limits
        if v.size == 0:
            return True
        if lim is None:
            return math.isfinite(float(np.sum(v)))
        if self._one_limit:
            flat = v.reshape(-1)
            bound = float(lim[0])
            if flat.size <= 4 * _SMALL:  # (a few samples: plain floats are faster)
                return all(-bound <= x <= bound for x in flat.tolist())  # NaN fails
            return bool(flat.max() <= bound) and bool(flat.min() >= -bound)
        for c in range(v.shape[1]):
            col = v[:, c]
            if not (bool(col.max() <= lim[c]) and bool(col.min() >= -lim[c])):
                return False
        return True

    def _plausible(self, t: _FloatArray, v: _FloatArray) -> NDArray[np.bool_] | None:
        """None if every sample is plausible, else the mask of those that are (rest counted)."""
        o = self.options
        lim = self._limits
        with np.errstate(invalid="ignore"):
            tmin, tmax = float(t.min()), float(t.max())
        if tmin >= o.stamp_min_s and tmax <= o.stamp_max_s and self._values_ok(v):
            return None
        finite = np.isfinite(t) & np.all(np.isfinite(v), axis=1)
        good: NDArray[np.bool_] = finite.copy()
        self._reject("nonfinite", int(t.size - np.count_nonzero(finite)))
        if lim is not None:
            with np.errstate(invalid="ignore"):
                ok = np.all(np.abs(v) <= lim, axis=1)
            bad = good & ~ok
            self._reject("implausible", int(np.count_nonzero(bad)))
            good &= ok
        with np.errstate(invalid="ignore"):
            in_range = (t >= o.stamp_min_s) & (t <= o.stamp_max_s)
        bad = good & ~in_range
        self._reject("stamp_range", int(np.count_nonzero(bad)))
        good &= in_range
        return good

    def _run(self, t: _FloatArray) -> int:
        """Length of the prefix of ``t`` that goes on from the last sample (nothing held)."""
        last = self._last
        if last == -math.inf:
            return 1  # the first sample of a time base
        d0 = float(t[0]) - last
        lo, hi = self._floor(), self._ahead()
        if not (lo <= d0 <= hi):
            return 0
        n = t.size
        if n == 1:
            return 1
        if n <= _SMALL:
            tl = t.tolist()
            for k in range(1, n):
                if not (lo <= tl[k] - tl[k - 1] <= hi):
                    return k
            return n
        if self._dbuf.size < n - 1:
            self._dbuf = np.empty(max(n - 1, 2 * self._dbuf.size))
        d = np.subtract(t[1:], t[:-1], out=self._dbuf[: n - 1])
        if float(d.min()) >= lo and float(d.max()) <= hi:  # (NaN fails both)
            return n
        bad = np.flatnonzero(~((d >= lo) & (d <= hi)))
        return 1 + (int(bad[0]) if bad.size else d.size)

    def _pass(self, t: _FloatArray, i: int, j: int, out: list[Piece | tuple[int, int]]) -> None:
        """Pass on samples i:j (they go on from the last one)."""
        if self._last > -math.inf:
            m = j - i
            mean = (float(t[j - 1]) - self._last) / m
            if m >= _MEAN_OVER or not self._dt > 0:
                self._dt = mean
            else:
                self._dt += (mean - self._dt) * (m / _MEAN_OVER)
        self._last = float(t[j - 1])
        if out and isinstance(out[-1], tuple) and out[-1][1] == i:
            out[-1] = (out[-1][0], j)
        else:
            out.append((i, j))

    def _one(
        self,
        t: _FloatArray,
        v: _FloatArray,
        i: int,
        confirm: float,
        out: list[Piece | tuple[int, int]],
    ) -> int:
        """Decide sample i by the rules (the slow path); returns the next index."""
        o = self.options
        tj = float(t[i])
        last = self._last
        floor = o.min_interval_s
        ahead = self._ahead()
        d = tj - last
        one = (t[i : i + 1], v[i : i + 1])
        if d > 0.0 and d < self._floor():
            self._reject("too_close")
            return i + 1
        if 0.0 < d <= ahead:  # the stream goes on from L: anything held was stray or stale
            if self._held_n:
                self._reject("out_of_order", self._held_n)
                self._drop_held()
            self._pass(t, i, i + 1, out)
            return i + 1
        if self._held_n:
            hl = self._held_last
            step = tj - hl
            if self._held_back:
                if step > 0.0 and tj <= last:
                    if step < floor:
                        self._reject("too_close")
                        return i + 1
                    # Goes on from the held jump back: hold the run that does, confirm on span.
                    j = i + 1
                    n = t.size
                    while j < n:
                        s = float(t[j]) - float(t[j - 1])
                        if not (floor <= s and float(t[j]) <= last):
                            break
                        j += 1
                    span = t[i:j] - self._held_first
                    hit = np.flatnonzero(span >= confirm)
                    k = i + int(hit[0]) + 1 if hit.size else j
                    self._hold(t[i:k], v[i:k], back=True)
                    if hit.size:
                        out.append(self._release(reset=True))
                        self.jumps += 1
                    return k
            else:
                gap = self._held_first - last
                if floor <= step <= max(ahead, o.ahead_factor * gap):
                    # Goes on from the held step ahead: a gap once the samples after it span
                    # as long as the step went beyond the expected one (at most confirm_s);
                    # then all are passed on. Until then the stream going on from L tells
                    # they were strays (two or more samples stamped ahead in a row).
                    self._hold(*one, back=False)
                    need = min(o.confirm_s, gap - ahead) if o.confirm_ahead else 0.0
                    if self._held_last - self._held_first >= need:
                        out.append(self._release(reset=False))
                    return i + 1
            if step == 0.0:
                self._reject("duplicate")
                return i + 1
            if not self._held_back and self._held_first <= tj < hl:
                self._reject("out_of_order")  # out of order within the held run ahead
                return i + 1
            new_back = tj < last - o.back_s
            new_ahead = d > ahead
            restart = self._held_n == 1 or (self._held_back and step < -o.back_s)
            if (new_back or new_ahead) and (restart or new_ahead):
                # A single held sample is replaced by the next odd one; a held jump back that
                # jumps back again starts over; a step ahead of L drops a held jump back.
                self._reject("out_of_order", self._held_n)
                self._drop_held()
                self._hold(*one, back=new_back)
                return i + 1
            self._reject("out_of_order")
            return i + 1
        if last == -math.inf:  # (not reached: the run takes it) the first sample
            self._pass(t, i, i + 1, out)
            return i + 1
        if d == 0.0:
            self._reject("duplicate")
        elif d > ahead:
            self._hold(*one, back=False)
        elif tj < last - o.back_s:
            self._hold(*one, back=True)
            if confirm <= 0.0:
                out.append(self._release(reset=True))
                self.jumps += 1
        else:
            self._reject("out_of_order")
        return i + 1


def _pieces(t: _FloatArray, v: _FloatArray, out: list[Piece | tuple[int, int]]) -> list[Piece]:
    """The passed-on samples as pieces: adjacent index ranges of the input joined (a single
    range stays a view of the input)."""
    pieces: list[Piece] = []
    ranges: list[tuple[int, int]] = []

    def flush() -> None:
        if not ranges:
            return
        if len(ranges) == 1:
            i, j = ranges[0]
            pieces.append(Piece(t[i:j], v[i:j]))
        else:
            idx = np.concatenate([np.arange(i, j) for i, j in ranges])
            pieces.append(Piece(t[idx], v[idx]))
        ranges.clear()

    for item in out:
        if isinstance(item, Piece):
            flush()
            pieces.append(item)
        else:
            ranges.append(item)
    flush()
    return pieces


def later_rows(ts: NDArray[np.float64], last: float) -> NDArray[np.bool_]:
    """Which of the times ``ts`` (finite) are strictly later than ``last`` (NaN: none yet) and
    than every time kept before them (the pipelines' own order check behind the guard). The
    latest time kept before a row is the latest of ``last`` and all rows before it (a row not
    kept is no later than that), so one running maximum decides every row (``fmax``: NaN
    ignored)."""
    before = np.fmax.accumulate(np.concatenate(([last], ts[:-1])))
    return np.asarray(~(ts <= before))  # NaN-safe: the first row after a reset
