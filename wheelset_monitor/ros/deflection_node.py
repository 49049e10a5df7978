"""deflection_node: contact forces in; axle displacement, velocity and bending moment out.

Subscribes ``contact_force/left|right`` (geometry_msgs/WrenchStamped, ``force.z`` [N]) and
``contact_force/batch`` (Float64MultiArray N x 3 ``t,left,right``); publishes
``deflection/wheels`` and ``deflection/bending`` (JointState per paired sample: position [m],
velocity [m/s], effort = bending moment [N m] at ``left_wheel, right_wheel, gear``),
``deflection/batch`` (N x 19 for batch input), ``deflection/profile`` and ``/diagnostics``
(``<node>: inputs``). Parameters: docs/parameters.md. A thin adapter: the pipeline, its
parameters and its status rules are :mod:`wheelset_monitor.deflection`'s, as in the replay.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..deflection import STATIONS, DeflectionBlock, batch_labels
from ..deflection.params import SCHEMA, DeflectionSettings, build_deflection, deflection_settings
from ..deflection.status import DeflectionStatus
from ..errors import InputError
from ..signals import fill_batch_layout, parse_batch, seconds_to_stamp_parts, to_float64_sequence
from .common import diagnostic_array, signal_qos
from .parameters import NodeParameters
from .runner import run_node
from .samples import JointStateRows, SampleTaker

__all__ = ["NODE_NAME", "DeflectionNode", "main"]

NODE_NAME = "deflection"
_BATCH_DRAIN = 50  # queued batch messages handled per executor round
_FLUSH_CHUNK = 200  # samples per side and pipeline call when catching up (0.1 s at 2 kHz)


class DeflectionNode(Node):
    """ROS adapter of the deflection pipeline (topics and parameters: module docstring)."""

    def __init__(self, name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.params = NodeParameters(self, SCHEMA, deflection_settings)
        self.params.on_change = self._apply
        s = self.params.current
        self.pipeline = build_deflection(s)
        self.status = DeflectionStatus(s.stale_after_s)
        self._labels = ",".join(batch_labels())
        self.published_samples = 0  # deflection/wheels messages
        self.published_batch_samples = 0  # rows of deflection/batch
        qos = signal_qos(int(s.qos_depth))
        pub = self.create_publisher
        self.pub_wheels = pub(JointState, "deflection/wheels", qos)
        self.pub_bending = pub(JointState, "deflection/bending", qos)
        self.pub_batch = pub(Float64MultiArray, "deflection/batch", qos)
        self.pub_profile = pub(JointState, "deflection/profile", qos)
        self.pub_diag = pub(DiagnosticArray, "/diagnostics", 10)
        self._samples = SampleTaker(self, ("left", "right"), qos)
        self._batch_sub = self.create_subscription(
            Float64MultiArray, "contact_force/batch", self._on_batch, qos
        )
        self._batch_topic = self.resolve_topic_name("contact_force/batch")
        self._rows = JointStateRows(STATIONS)  # deflection/wheels and /bending, serialized
        self._profile_msg = JointState(name=[f"x={x:.4f}" for x in self.pipeline.profile_x])
        self._diag_timer = self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        self._lock = threading.Lock()  # the pipeline: the input thread against the executor's
        self._samples.start(self.flush, s.flush_period_s)

    @property
    def malformed(self) -> dict[str, int]:
        return self.status.malformed

    def _apply(self, s: DeflectionSettings) -> None:
        """An accepted runtime change: a new pipeline (state restarts), counters kept."""
        with self._lock:
            old, pipe = self.pipeline, build_deflection(s)
            pipe.health = pipe.aligner.health = old.health
            old.health.gap_limit_s = pipe.options.integrator.gap_limit_s
            self.pipeline = pipe
        self.status.stale_after_s = s.stale_after_s
        self._profile_msg = JointState(name=[f"x={x:.4f}" for x in pipe.profile_x])
        if s.diagnostics_period_s != self.params.current.diagnostics_period_s:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        self.get_logger().info("parameters changed: deflection pipeline restarted")

    def flush(self) -> None:
        """Run the queued per-sample input through the pipeline, both sides in alternating
        pieces of ``_FLUSH_CHUNK`` (neither runs ahead by more than the pairing horizon)."""
        with self._lock:
            more = True
            while more:
                more = False
                for side in ("left", "right"):
                    ts, vs = self._samples.take(side, _FLUSH_CHUNK)
                    if ts:
                        more = more or len(ts) == _FLUSH_CHUNK
                        self.status.arrivals += 1
                        self._publish_samples(self.pipeline.push(side, ts, vs))

    def destroy_node(self) -> None:
        self._samples.destroy()
        super().destroy_node()

    def _on_batch(self, msg: Float64MultiArray) -> None:
        """A batch message, then those already queued behind it (one executor round)."""
        sub = self._batch_sub
        for _ in range(_BATCH_DRAIN):
            self._process_batch(msg)
            with sub.handle:
                info = sub.handle.take_message(sub.msg_type, False)
            if info is None:
                return
            msg = info[0]
        self._process_batch(msg)

    def _process_batch(self, msg: Float64MultiArray) -> None:
        with self._lock:
            self.status.arrivals += 1
            try:
                t, left, right = parse_batch(msg, self._batch_topic)
            except InputError as err:
                self.status.count_malformed(self._batch_topic)
                self.get_logger().warning(str(err), throttle_duration_sec=1.0)
                return
            blk = self.pipeline.process(t, left, right)
            if len(blk):
                out = Float64MultiArray()
                fill_batch_layout(out, len(blk), self._labels)
                out.data = to_float64_sequence(blk.columns().reshape(-1))
                self.pub_batch.publish(out)
                self.published_batch_samples += len(blk)
                self._publish_profile(blk)

    def _publish_samples(self, blk: DeflectionBlock) -> None:
        if not len(blk):
            return
        stamps = self._samples.stamps
        prof_parts = [stamps.get(float(t)) for t in blk.profile.t]
        cols = blk.columns()
        parts = [
            stamps.pop(t) if t in stamps else seconds_to_stamp_parts(t)
            for t in cols[:, 0].tolist()
        ]
        wheels = self._rows.rows(parts, cols[:, 1:10])
        for w, b in zip(wheels, self._rows.rows(parts, cols[:, 10:19]), strict=True):
            self.pub_wheels.publish(w)
            self.pub_bending.publish(b)
        self.published_samples += len(blk)
        self._publish_profile(blk, prof_parts)

    def _publish_profile(self, blk: DeflectionBlock, parts: Sequence[Any] = ()) -> None:
        prof, msg = blk.profile, self._profile_msg
        for i in range(len(prof)):
            known = parts[i] if i < len(parts) else None
            sec, nsec = known if known is not None else seconds_to_stamp_parts(float(prof.t[i]))
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.position = to_float64_sequence(prof.position[i])
            msg.velocity = to_float64_sequence(prof.velocity[i])
            msg.effort = to_float64_sequence(prof.effort[i])
            self.pub_profile.publish(msg)

    def _publish_diagnostics(self) -> None:
        with self._lock:
            now = self.get_clock().now()
            published = {
                "wheels": self.published_samples,
                "batch_samples": self.published_batch_samples,
            }
            st = self.status.inputs(self.pipeline, now.nanoseconds * 1e-9, published)
            fq, hw = self.get_fully_qualified_name(), self.params.current.wheelset.id
            self.pub_diag.publish(diagnostic_array([st], fq, hw, now.to_msg()))


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``deflection_node``."""

    def started(node: DeflectionNode) -> str:
        f = node.pipeline.model.natural_frequencies_hz[:2]
        return f"model {', '.join(f'{x:.2f}' for x in f)} Hz"

    return run_node(DeflectionNode, args, "deflection_node", __doc__ or "", SCHEMA, started)


if __name__ == "__main__":
    sys.exit(main())
