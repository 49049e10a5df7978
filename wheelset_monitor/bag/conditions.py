"""Operating conditions in a bag: the ``temperature`` and ``vehicle/twist`` topics of a wheelset.

``temperature``: sensor_msgs/msg/Temperature, ``temperature`` [deg C] of the axle;
``vehicle/twist``: geometry_msgs/msg/TwistStamped, ``twist.linear.x`` = vehicle speed [m/s];
both relative to the wheelset's namespace, both optional, stamped by their headers. A replay
reads them in one pass before the data (they are small: 1-10 Hz) and gives them to the FRF
pipeline, which averages them over the data of each estimate (:mod:`..monitor.baseline`). They
are given to it in stamp order as the data goes on, at most :data:`REPLAY_LEAD_S` ahead of the
data (:meth:`ConditionSamples.push_until`), as a live node receives them: the monitor keeps only
a bounded window of condition samples, so all of a long record at once would not fit it. A
topic with another type is not used, and the report says so; messages whose value cannot be
read are counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .io import BagReader

__all__ = ["CONDITION_TOPICS", "REPLAY_LEAD_S", "ConditionSamples", "read_conditions"]

#: How far [s] ahead of the data the replay gives the condition samples: more than the
#: output-only method's wait for the speed (``oma.speed_horizon_s`` <= 60 s), less than the
#: monitor's lead allowance (ConditionAverager.LEAD_S, 120 s).
REPLAY_LEAD_S = 61.0

#: channel -> (topic relative to the namespace, message type).
CONDITION_TOPICS: dict[str, tuple[str, str]] = {
    "temperature": ("temperature", "sensor_msgs/msg/Temperature"),
    "speed": ("vehicle/twist", "geometry_msgs/msg/TwistStamped"),
}


def _value(channel: str, msg: Any) -> float:
    if channel == "temperature":
        return float(msg.temperature)
    return float(msg.twist.linear.x)


@dataclass
class ConditionSamples:
    """Stamps [s] and values of each channel found; ``topics`` channel -> topic used;
    ``notes`` channel -> why a topic was not used; ``malformed`` channel -> unreadable count."""

    t: dict[str, np.ndarray] = field(default_factory=dict)
    v: dict[str, np.ndarray] = field(default_factory=dict)
    topics: dict[str, str] = field(default_factory=dict)
    notes: dict[str, str] = field(default_factory=dict)
    malformed: dict[str, int] = field(default_factory=dict)
    #: Per channel, how many samples (in stamp order) were given to the monitor so far.
    given: dict[str, int] = field(default_factory=dict)

    def push_to(self, pipeline: Any) -> None:
        """Give every channel's remaining samples to ``pipeline.push_condition``."""
        self.push_until(pipeline, float("inf"))

    def push_until(self, pipeline: Any, t: float) -> None:
        """Give ``pipeline.push_condition`` each channel's samples stamped up to ``t`` [s] not
        given yet, in stamp order."""
        for ch in self.t:
            if ch not in self.given:  # first call: stamp order (stable: bag order at ties)
                order = np.argsort(self.t[ch], kind="stable")
                self.t[ch], self.v[ch] = self.t[ch][order], self.v[ch][order]
                self.given[ch] = 0
            i = self.given[ch]
            j = int(np.searchsorted(self.t[ch], t, side="right"))
            if j > i:
                pipeline.push_condition(ch, self.t[ch][i:j], self.v[ch][i:j])
                self.given[ch] = j

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for ch in CONDITION_TOPICS:
            if ch in self.topics:
                out[ch] = {"topic": self.topics[ch], "messages": int(self.t[ch].size)}
                if self.malformed.get(ch):
                    out[ch]["malformed"] = self.malformed[ch]
            elif ch in self.notes:
                out[ch] = {"note": self.notes[ch]}
        return out


def read_conditions(reader: BagReader, namespace: str) -> ConditionSamples:
    """The condition topics under ``namespace`` (e.g. "/axle_1" or "")."""
    from ..signals.messages import stamp_to_seconds

    out = ConditionSamples()
    ns = namespace.rstrip("/")
    found = reader.topics
    wanted: dict[str, str] = {}
    for ch, (rel, mtype) in CONDITION_TOPICS.items():
        topic = f"{ns}/{rel}"
        info = found.get(topic)
        if info is None:
            continue
        if info.msgtype != mtype:
            out.notes[ch] = f"topic {topic} has type {info.msgtype}, expected {mtype}: not used"
            continue
        wanted[topic] = ch
    if not wanted:
        return out
    ts: dict[str, list[float]] = {ch: [] for ch in wanted.values()}
    vs: dict[str, list[float]] = {ch: [] for ch in wanted.values()}
    for topic, _log, msg in reader.messages(list(wanted)):
        ch = wanted[topic]
        try:
            t, v = stamp_to_seconds(msg.header.stamp), _value(ch, msg)
        except (AttributeError, TypeError, ValueError):
            out.malformed[ch] = out.malformed.get(ch, 0) + 1
            continue
        ts[ch].append(t)
        vs[ch].append(v)
    for topic, ch in wanted.items():
        out.topics[ch] = topic
        out.t[ch] = np.asarray(ts[ch], dtype=float)
        out.v[ch] = np.asarray(vs[ch], dtype=float)
    return out
