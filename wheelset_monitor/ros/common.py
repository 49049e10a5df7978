"""QoS of the signal topics and /diagnostics messages from status objects (rclpy side).

The status levels and rules live in the core (:mod:`wheelset_monitor.status`, the pipelines'
status objects); this module only turns a :class:`~wheelset_monitor.status.Status` into a
``diagnostic_msgs/DiagnosticStatus`` (whose level is bytes, not an int).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..status import ERROR, OK, STALE, WARN, Status

__all__ = ["diagnostic_array", "level_byte", "level_int", "signal_qos"]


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
