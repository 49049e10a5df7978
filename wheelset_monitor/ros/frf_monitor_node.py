"""frf_monitor_node: forces and accelerations in; both modes tracked on /diagnostics.

Subscribes ``contact_force/left|right`` (WrenchStamped, ``wrench.force.z`` [N]),
``acceleration/left|right`` (Imu, ``linear_acceleration.z`` [m/s^2]) and ``contact_force/batch``,
``acceleration/batch`` (Float64MultiArray N x 3 ``t,left,right``), mixed freely; publishes
``/diagnostics`` every ``diagnostics_period_s`` (``<node>: mode_1``, ``mode_2``, ``inputs``) and
``frf/estimate`` (N x 19, columns FRF_LABELS) every ``frf_period_s`` when it changed.
Optional conditions: ``temperature`` (sensor_msgs/Temperature [deg C]) and ``vehicle/twist``
(TwistStamped ``twist.linear.x`` [m/s]). Processing runs on the samples' stamps; only staleness
uses the node's clock. Topics and parameters: docs/interface.md, docs/parameters.md. The monitor,
its parameters, status rules and state file are :mod:`wheelset_monitor.monitor`'s, as in replay.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Float64MultiArray

from ..errors import InputError
from ..monitor.params import SCHEMA, MonitorSettings, build_frf_monitor, monitor_settings
from ..monitor.state import StateFile
from ..monitor.status import CHANNELS, FRF_LABELS
from ..signals import fill_batch_layout, parse_batch, stamp_to_seconds, to_float64_sequence
from .common import diagnostic_array, signal_qos
from .parameters import NodeParameters
from .runner import run_node

__all__ = ["CHANNELS", "FRF_LABELS", "NODE_NAME", "FrfMonitorNode", "main"]

NODE_NAME = "frf_monitor"


class FrfMonitorNode(Node):
    """ROS adapter of the FRF monitor (topics and parameters: module docstring)."""

    def __init__(self, name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.params = NodeParameters(self, SCHEMA, monitor_settings)
        self.params.on_change = self._apply
        s = self.params.current
        self.monitor = build_frf_monitor(s)
        self._published_segments = -1
        qos = signal_qos(int(s.qos_depth))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_frf = self.create_publisher(Float64MultiArray, "frf/estimate", 10)
        for side in ("left", "right"):
            self.create_subscription(
                WrenchStamped, f"contact_force/{side}", self._force(side), qos
            )
            self.create_subscription(Imu, f"acceleration/{side}", self._accel(side), qos)
        for kind, topic in (("force", "contact_force/batch"), ("accel", "acceleration/batch")):
            resolved = self.resolve_topic_name(topic)
            self.create_subscription(Float64MultiArray, topic, self._batch(kind, resolved), qos)
        # Operating conditions, optional (docs/baselines.md): best effort matches any publisher.
        cond_qos = QoSProfile(
            reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=100
        )
        self.create_subscription(
            Temperature, "temperature", self._condition("temperature"), cond_qos
        )
        self.create_subscription(TwistStamped, "vehicle/twist", self._condition("speed"), cond_qos)
        self._diag_timer = self.create_timer(s.diagnostics_period_s, self._publish_diagnostics)
        self._frf_timer = self.create_timer(s.frf_period_s, self._publish_frf)
        self._state = StateFile(s)
        if self._state.path:
            now_s = self.get_clock().now().nanoseconds * 1e-9
            self.get_logger().info(self._state.resume(self.monitor, s, now_s))
            self._state_timer = self.create_timer(self._state.period_s, self.save_state)

    def save_state(self) -> None:
        """Write the state file now (periodically, and when the node is destroyed)."""
        if self._state.path and (err := self._state.save(self.monitor, self.params.current)):
            self.get_logger().error(err, throttle_duration_sec=10.0)

    def destroy_node(self) -> None:
        self.save_state()
        super().destroy_node()

    # The monitor's parts, as the tests and tools look at them.
    @property
    def pipeline(self) -> Any:
        return self.monitor.pipeline

    @property
    def aligner(self) -> Any:
        return self.monitor.aligner

    def _apply(self, s: MonitorSettings) -> None:
        """An accepted runtime change: a new pipeline and aligner (averages restart)."""
        old = self.params.current
        monitor = build_frf_monitor(s)
        monitor.carry_over(self.monitor)
        self.monitor = monitor
        for key, timer, cb in (
            ("diagnostics_period_s", "_diag_timer", self._publish_diagnostics),
            ("frf_period_s", "_frf_timer", self._publish_frf),
        ):
            if getattr(s, key) != getattr(old, key):
                getattr(self, timer).cancel()
                setattr(self, timer, self.create_timer(getattr(s, key), cb))
        self._published_segments = -1
        self.get_logger().info("parameters changed: FRF monitor restarted")

    def _feed(self, channel: str, t: Any, v: Any, topic: str | None = None) -> bool:
        try:
            self.monitor.push(channel, t, v, topic)
        except InputError as err:
            self.get_logger().warning(str(err), throttle_duration_sec=1.0)
            return False
        return True

    def _force(self, side: str) -> Callable[[WrenchStamped], None]:
        channel = f"force_{side}"

        def cb(msg: WrenchStamped) -> None:
            self.monitor.arrivals += 1
            self._feed(channel, [stamp_to_seconds(msg.header.stamp)], [msg.wrench.force.z])

        return cb

    def _accel(self, side: str) -> Callable[[Imu], None]:
        channel = f"accel_{side}"

        def cb(msg: Imu) -> None:
            self.monitor.arrivals += 1
            t = stamp_to_seconds(msg.header.stamp)
            self._feed(channel, [t], [msg.linear_acceleration.z])

        return cb

    def _condition(self, name: str) -> Callable[[Any], None]:
        """``temperature`` (Temperature.temperature [deg C]) or ``speed`` (TwistStamped
        twist.linear.x [m/s]) samples for the monitor; bad values are counted there."""

        def cb(msg: Any) -> None:
            try:
                t = stamp_to_seconds(msg.header.stamp)
                v = float(msg.temperature if name == "temperature" else msg.twist.linear.x)
            except (AttributeError, TypeError, ValueError):
                self.monitor.count_malformed(name)
                return
            self.monitor.push_condition(name, [t], [v])

        return cb

    def _batch(self, kind: str, topic: str) -> Callable[[Float64MultiArray], None]:
        def cb(msg: Float64MultiArray) -> None:
            self.monitor.arrivals += 1
            try:
                t, left, right = parse_batch(msg, topic)
            except InputError as err:
                self.monitor.count_malformed(topic)
                self.get_logger().warning(str(err), throttle_duration_sec=1.0)
                return
            # Both channels of a batch are pushed before matching can complete a row.
            if self._feed(f"{kind}_left", t, left, topic):
                self._feed(f"{kind}_right", t, right, topic)

        return cb

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now()
        statuses = self.monitor.statuses(now.nanoseconds * 1e-9)
        fq, hw = self.get_fully_qualified_name(), self.params.current.wheelset.id
        self.pub_diag.publish(diagnostic_array(statuses, fq, hw, now.to_msg()))

    def _publish_frf(self) -> None:
        est = self.monitor.pipeline.frf()
        if est is None or est.segments == self._published_segments:
            return
        self._published_segments = est.segments
        data = self.monitor.frf_table()
        msg = Float64MultiArray()
        fill_batch_layout(msg, data.shape[0], FRF_LABELS)
        msg.data = to_float64_sequence(data.reshape(-1))
        self.pub_frf.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``frf_monitor_node``."""

    def started(node: FrfMonitorNode) -> str:
        priors = node.params.current.pipeline.priors
        return f"mode priors {', '.join(f'{p.frequency_hz:.2f}' for p in priors)} Hz"

    return run_node(FrfMonitorNode, args, "frf_monitor_node", __doc__ or "", SCHEMA, started)


if __name__ == "__main__":
    sys.exit(main())
