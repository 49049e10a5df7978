"""Status levels and status objects shared by the pipelines, the nodes and the replay.

The levels are those of ``diagnostic_msgs/DiagnosticStatus`` (OK 0, WARN 1, ERROR 2, STALE 3),
as ints (a ROS node turns them into the bytes the message takes). A :class:`Status` is what a
node publishes as one ``DiagnosticStatus`` and what the replay writes to its bag:
:meth:`Status.to_key_values` gives the KeyValue pairs. :class:`Activity` tells staleness from
counters that grow while data arrives, on any clock (node time or data time).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

__all__ = [
    "ERROR",
    "LEVEL_NAMES",
    "OK",
    "STALE",
    "WARN",
    "Activity",
    "LevelLog",
    "ReasonLog",
    "Status",
    "describe_counts",
    "format_value",
    "level_name",
]

OK, WARN, ERROR, STALE = 0, 1, 2, 3
#: Level -> name, as in report.json and the summaries.
LEVEL_NAMES: tuple[str, str, str, str] = ("OK", "WARN", "ERROR", "STALE")


def level_name(level: int) -> str:
    """``OK``, ``WARN``, ``ERROR`` or ``STALE``."""
    return LEVEL_NAMES[level]


def format_value(v: float) -> str:
    """A KeyValue string for a float: 9 significant digits, "nan" when unknown."""
    return "nan" if not math.isfinite(v) else f"{v:.9g}"


@dataclass(frozen=True)
class Status:
    """One status: ``name`` (``inputs``, ``mode_1`` ...; a node prefixes its own name),
    ``level``, ``message`` and the KeyValue pairs (strings)."""

    name: str
    level: int
    message: str
    values: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if self.level not in (OK, WARN, ERROR, STALE):
            raise ValueError(f"status {self.name}: level must be 0..3, got {self.level!r}")

    @classmethod
    def of(
        cls,
        name: str,
        level: int,
        message: str,
        values: Mapping[str, str] | Iterable[tuple[str, str]] = (),
    ) -> Status:
        items = values.items() if isinstance(values, Mapping) else values
        return cls(name, level, message, tuple((str(k), str(v)) for k, v in items))

    def to_key_values(self) -> list[tuple[str, str]]:
        """The KeyValue pairs of the ``DiagnosticStatus``."""
        return list(self.values)

    def with_level(self, level: int, message: str) -> Status:
        return Status(self.name, level, message, self.values)


class Activity:
    """Staleness from a counter that grows while input arrives.

    :meth:`note` is given the counter and the time at each report; the input is stale when
    the counter did not move for longer than ``stale_after_s`` (or never moved).
    """

    def __init__(self, stale_after_s: float) -> None:
        self.stale_after_s = float(stale_after_s)
        self._seen = 0
        self.last: float | None = None

    def restart(self) -> None:
        """The counter starts again from 0 (the last time is kept)."""
        self._seen = 0

    def note(self, count: int, now: float) -> bool:
        """Record ``count`` at ``now``; returns whether the input is stale.

        A clock that went back (``now`` before the last input: a ``/clock`` jump back, a
        restarted simulation) restarts the wait from ``now``: staleness is then told after
        ``stale_after_s`` of the new clock, not switched off until the old time comes again.
        """
        if count != self._seen:
            self._seen = count
            self.last = now
        elif self.last is not None and now < self.last:
            self.last = now
        return self.last is None or now - self.last > self.stale_after_s


class ReasonLog:
    """Rejections by reason, as counters that only grow: what grew since the last report and
    when each reason last grew (its age), so a status names each reason by its own count."""

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.moved_at: dict[str, float] = {}

    def update(self, counts: Mapping[str, int], now: float) -> dict[str, int]:
        """Take the current totals; returns the reasons that grew since the last call, by how
        much (a total that fell, e.g. a counter restarted, counts from its new value)."""
        grew: dict[str, int] = {}
        for reason, n in counts.items():
            d = int(n) - self.counts.get(reason, 0)
            if d > 0:
                grew[reason] = d
                self.moved_at[reason] = now
            self.counts[reason] = int(n)
        return grew

    def ages(self, now: float) -> dict[str, float]:
        """Seconds since each reason last grew (on the caller's clock, never negative)."""
        return {r: max(0.0, now - t) for r, t in sorted(self.moved_at.items())}


def describe_counts(counts: Mapping[str, int]) -> str:
    """``"out_of_order 3, unmatched 1"``: reasons by count, largest first."""
    items = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    return ", ".join(f"{r} {n}" for r, n in items)


#: KeyValues a level-change log line quotes, when the status has them.
LOGGED_VALUES = ("frequency_hz", "shift_percent", "z", "sigma_hz", "baseline_hz", "rejected")


class LevelLog:
    """The level of each status by name, and a log line for each change with its numbers:
    ``/axle_1/frf_monitor: mode_1: OK -> ERROR: large shift ... (frequency_hz 88.6,
    shift_percent -1.03, z 9.1, ...)``. The first level of a status is logged unless STALE
    (every status starts so)."""

    def __init__(self) -> None:
        self.levels: dict[str, int] = {}

    def changes(self, statuses: Iterable[Status], prefix: str = "") -> list[tuple[int, str]]:
        """(new level, log line) of each status whose level changed since the last call."""
        out: list[tuple[int, str]] = []
        for st in statuses:
            prev = self.levels.get(st.name)
            self.levels[st.name] = st.level
            if prev == st.level or (prev is None and st.level == STALE):
                continue
            vals = dict(st.values)
            nums = ", ".join(
                f"{k} {vals[k]}" for k in LOGGED_VALUES if vals.get(k) not in (None, "", "nan")
            )
            was = "none" if prev is None else level_name(prev)
            line = f"{prefix}{st.name}: {was} -> {level_name(st.level)}: {st.message}"
            out.append((st.level, line + (f" ({nums})" if nums else "")))
        return out
