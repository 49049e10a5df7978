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
    "Status",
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
        """Record ``count`` at ``now``; returns whether the input is stale."""
        if count != self._seen:
            self._seen = count
            self.last = now
        return self.last is None or now - self.last > self.stale_after_s
