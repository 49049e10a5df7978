"""The deflection node's status rules and output slicing (shared by the node and the replay).

:class:`DeflectionStatus` counts arrivals and malformed messages and gives the ``inputs``
status of ``/diagnostics`` for a time ``now`` (node clock live, data time in the replay).
:func:`joint_state_rows` slices a :class:`DeflectionBlock` into the per-sample
``deflection/wheels`` and ``deflection/bending`` JointState contents.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

from ..status import ERROR, OK, STALE, WARN, Activity, Status
from . import DeflectionBlock, DeflectionPipeline

__all__ = ["DeflectionStatus", "JointRow", "joint_state_rows"]

#: (t, wheels (position, velocity, effort), bending (position, velocity, effort)), each part a
#: list of the three stations' values.
JointRow = tuple[
    float,
    tuple[list[float], list[float], list[float]],
    tuple[list[float], list[float], list[float]],
]


def joint_state_rows(blk: DeflectionBlock) -> Iterator[JointRow]:
    """Per sample: the time and the wheels' and bending JointState fields (columns order of
    :func:`~wheelset_monitor.deflection.batch_labels`: t, then 6 x 3 station values)."""
    for row in blk.columns().tolist():
        yield (
            row[0],
            (row[1:4], row[4:7], row[7:10]),
            (row[10:13], row[13:16], row[16:19]),
        )


class DeflectionStatus:
    """Arrivals, malformed messages and the rules of the ``inputs`` status."""

    def __init__(self, stale_after_s: float) -> None:
        self.malformed: dict[str, int] = {}
        self.arrivals = 0
        self._activity = Activity(stale_after_s)
        self._last_rejected = 0
        self._last_malformed = 0

    @property
    def stale_after_s(self) -> float:
        return self._activity.stale_after_s

    @stale_after_s.setter
    def stale_after_s(self, value: float) -> None:
        self._activity.stale_after_s = float(value)

    def count_malformed(self, topic: str) -> None:
        self.malformed[topic] = self.malformed.get(topic, 0) + 1

    def inputs(
        self, pipeline: DeflectionPipeline, now: float, published: Mapping[str, int]
    ) -> Status:
        """The ``inputs`` status: STALE without input for ``stale_after_s``, ERROR after a
        malformed message, WARN after rejected samples (each since the last report), else OK.
        ``published``: output counters (``wheels``, ``batch_samples``)."""
        stale = self._activity.note(self.arrivals, now)
        malformed = sum(self.malformed.values())
        rejected = pipeline.rejected_total + malformed
        if stale:
            level, text = STALE, "no input"
        elif malformed > self._last_malformed:
            level, text = ERROR, "malformed batch messages"
        elif rejected > self._last_rejected:
            level, text = WARN, f"{rejected - self._last_rejected} samples rejected"
        else:
            level, text = OK, "ok"
        self._last_rejected = rejected
        self._last_malformed = malformed
        values = pipeline.key_values()
        values.extend((f"malformed.{k}", str(v)) for k, v in sorted(self.malformed.items()))
        values.append(("rejected", str(rejected)))
        values.extend((f"published.{k}", str(v)) for k, v in published.items())
        return Status.of("inputs", level, text, values)
