"""QoS of the signal topics and /diagnostics messages from status objects (rclpy side).

The status levels and rules live in the core (:mod:`wheelset_monitor.status`, the pipelines'
status objects); this module only turns a :class:`~wheelset_monitor.status.Status` into a
``diagnostic_msgs/DiagnosticStatus`` (whose level is bytes, not an int).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.timer import Timer

from ..status import ERROR, OK, STALE, WARN, LevelLog, Status

__all__ = [
    "CLOCK_STOPPED_AFTER_S",
    "clock_watch",
    "diagnostic_array",
    "level_byte",
    "level_int",
    "log_level_changes",
    "signal_qos",
]

#: Wall time [s] the node's ROS clock may stand still (use_sim_time) before the node says so.
CLOCK_STOPPED_AFTER_S = 3.0


def signal_qos(depth: int = 10000) -> QoSProfile:
    """Reliable, keep-last ``depth``, volatile: for sampled signals (no loss at kHz rates)."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        durability=DurabilityPolicy.VOLATILE,
    )


def level_byte(level: int) -> bytes:
    """Diagnostic level int (0 OK .. 3 STALE) -> the bytes DiagnosticStatus.level takes."""
    if level not in (OK, WARN, ERROR, STALE):
        raise ValueError(f"diagnostic level must be 0..3, got {level!r}")
    return bytes([level])


def level_int(level: bytes | int) -> int:
    """DiagnosticStatus.level (bytes, as received) -> int."""
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def diagnostic_array(
    statuses: Iterable[Status], prefix: str, hardware_id: str, stamp: Any
) -> DiagnosticArray:
    """A DiagnosticArray of ``statuses``, each named ``<prefix>: <name>``, stamped ``stamp``."""
    arr = DiagnosticArray(
        status=[
            DiagnosticStatus(
                level=level_byte(st.level),
                name=f"{prefix}: {st.name}",
                message=st.message,
                hardware_id=hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in st.to_key_values()],
            )
            for st in statuses
        ]
    )
    arr.header.stamp = stamp
    return arr


def clock_watch(
    node: Node,
    publisher: Publisher,
    statuses: Callable[[float], list[Status]],
    hardware_id: Callable[[], str],
    period_s: float = 1.0,
) -> Timer:
    """Keep ``/diagnostics`` going when the node's clock stops (``use_sim_time`` and ``/clock``
    stopped: ``play`` ended, a paused simulation). The node's own timers run on ROS time and
    fall silent then; this timer runs on the steady clock and, once the ROS clock has stood
    still for :data:`CLOCK_STOPPED_AFTER_S` of wall time, publishes every ``period_s`` the
    node's ``statuses(now)`` as STALE, saying since when the clock stopped. Without
    ``use_sim_time`` it does nothing."""
    last: list[Any] = [None, 0.0]  # ROS time [ns] last seen moving, wall time then [s]

    def tick() -> None:
        if not node.get_parameter("use_sim_time").value:
            return
        now = node.get_clock().now()
        wall = time.monotonic()
        if last[0] != now.nanoseconds:
            last[0], last[1] = now.nanoseconds, wall
            return
        stood = wall - last[1]
        if stood < CLOCK_STOPPED_AFTER_S:
            return
        t = now.nanoseconds * 1e-9
        why = (
            f"no /clock for {stood:.0f} s (use_sim_time: is a clock published? play --clock)"
            if now.nanoseconds == 0
            else f"clock stopped at {t:.3f} s for {stood:.0f} s (use_sim_time: /clock stopped; "
            f"play ended?)"
        )
        sts = [st.with_level(STALE, f"{why}; last: {st.message}") for st in statuses(t)]
        fq = node.get_fully_qualified_name()
        publisher.publish(diagnostic_array(sts, fq, hardware_id(), now.to_msg()))

    return node.create_timer(period_s, tick, clock=Clock(clock_type=ClockType.STEADY_TIME))


def log_level_changes(node: Node, log: LevelLog, statuses: Iterable[Status]) -> None:
    """Log each status whose level changed, with its numbers (:class:`LevelLog`): an ERROR as
    an error, a WARN as a warning, the rest (back to OK, STALE) as info."""
    logger = node.get_logger()
    for level, line in log.changes(statuses):
        if level == ERROR:
            logger.error(line)
        elif level == WARN:
            logger.warning(line)
        else:
            logger.info(line)
