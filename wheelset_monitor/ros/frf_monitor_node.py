"""frf_monitor_node: forces and accelerations in; both modes tracked on /diagnostics.

Subscribes ``contact_force/left|right`` (WrenchStamped, ``wrench.force.z`` [N]),
``acceleration/left|right`` (Imu, ``linear_acceleration.z`` [m/s^2]) and ``contact_force/batch``,
``acceleration/batch`` (Float64MultiArray N x 3 ``t,left,right``), mixed freely; publishes
``/diagnostics`` every ``diagnostics_period_s`` (``<node>: mode_1``, ``mode_2``, ``inputs``) and
``frf/estimate`` (N x 19, columns FRF_LABELS) every ``frf_period_s`` when it changed and has
a subscriber (the table of every line costs about 4 ms, a tenth of the node at speed).
Optional conditions: ``temperature`` (sensor_msgs/Temperature [deg C]) and ``vehicle/twist``
(TwistStamped ``twist.linear.x`` [m/s]). Processing runs on the samples' stamps; only staleness
uses the node's clock. Topics and parameters: docs/interface.md, docs/parameters.md. The monitor,
its parameters, status rules and state file are :mod:`wheelset_monitor.monitor`'s, as in replay.
Service ``~/reset`` (std_srvs/Trigger): acknowledges a latched ERROR (``monitor.latch_error``).
A managed (lifecycle) node (:mod:`wheelset_monitor.ros.managed`; docs/ros.md): the monitor
exists from configure to cleanup, input is processed and output published while active; the
state file is resumed at configure and written at deactivate.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped, WrenchStamped
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.timer import Timer
from sensor_msgs.msg import Imu, Temperature
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from ..errors import InputError
from ..monitor.params import SCHEMA, MonitorSettings, build_frf_monitor, monitor_settings
from ..monitor.state import StateFile
from ..monitor.status import CHANNELS, FRF_LABELS, FrfMonitor
from ..signals import fill_batch_layout, parse_batch, stamp_to_seconds, to_float64_sequence
from ..status import ERROR, OK, STALE, WARN, LevelLog, Status
from .common import clock_watch, diagnostic_array, log_level_changes, signal_qos
from .managed import ManagedNode, own_qos, qos_options
from .runner import run_node
from .samples import MessageTaker, float64_multiarray

__all__ = ["CHANNELS", "FRF_LABELS", "NODE_NAME", "FrfMonitorNode", "main"]

NODE_NAME = "frf_monitor"


class FrfMonitorNode(ManagedNode[MonitorSettings]):
    """ROS adapter of the FRF monitor (topics and parameters: module docstring)."""

    def __init__(self, name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(name, SCHEMA, monitor_settings, **kwargs)
        s = self.params.current
        self._monitor: FrfMonitor | None = None
        self._state: StateFile | None = None
        self._published_segments = -1
        qos = signal_qos(int(s.qos_depth))
        self.pub_diag = self.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_frf = self.create_lifecycle_publisher(Float64MultiArray, "frf/estimate", 10)
        opts = qos_options()
        sub = self.create_subscription
        for side in ("left", "right"):
            topic = f"contact_force/{side}"
            sub(WrenchStamped, topic, self._force(side), own_qos(qos), qos_overriding_options=opts)
            topic = f"acceleration/{side}"
            sub(Imu, topic, self._accel(side), own_qos(qos), qos_overriding_options=opts)
        # The batch topics and the operating conditions (optional, docs/baselines.md: best
        # effort matches any publisher) are taken by a thread in blocks, in their publishing
        # order (ros/samples.py: one wake-up per block, not an executor round per message).
        cond_qos = QoSProfile(
            reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=100
        )
        # The batches are read from their CDR bytes (samples.float64_multiarray).
        taken: list[tuple[Any, str, Any, Any, Callable[[Any], None]]] = [
            (
                Float64MultiArray,
                topic,
                qos,
                float64_multiarray,
                self._batch(kind, self.resolve_topic_name(topic)),
            )
            for kind, topic in (("force", "contact_force/batch"), ("accel", "acceleration/batch"))
        ]
        taken += [
            (Temperature, "temperature", cond_qos, None, self._condition("temperature")),
            (TwistStamped, "vehicle/twist", cond_qos, None, self._condition("speed")),
        ]
        self._taker = MessageTaker(self, [(t, topic, q, r) for t, topic, q, r, _ in taken])
        self._handlers = [cb for *_, cb in taken]
        self.srv_reset = self.create_service(Trigger, "~/reset", self._on_reset)
        self._levels = LevelLog()  # every level change is logged with its numbers
        self.start()
        # The taker's thread takes the batch topics and the conditions at most every
        # input_period_s (read-only): a block is what arrived meanwhile; each wake-up costs
        # about 0.2 ms of Python (the wait set, the handles, the taking).
        self._taker.start(self.flush, s.input_period_s)

    def flush(self) -> None:
        """The queued messages of the taken topics, each to its handler, in publishing order
        (the taker's thread; the monitor under the node's lock)."""
        with self._lock:
            for k, msg in self._taker.take():
                self._handlers[k](msg)

    def destroy_node(self) -> None:
        if self._taker.subs:  # not yet destroyed (start() destroys a node it cannot start)
            self._taker.destroy()
        super().destroy_node()

    @property
    def monitor(self) -> FrfMonitor:
        """The monitor (configured states only)."""
        if self._monitor is None:
            raise RuntimeError(f"{self.get_name()}: not configured (state {self.lifecycle_state})")
        return self._monitor

    # --- lifecycle (ManagedNode) ------------------------------------------------------------
    def build(self, settings: MonitorSettings) -> None:
        self._monitor = build_frf_monitor(settings)
        self._published_segments = -1
        self._state = StateFile(settings)
        if self._state.path:
            now_s = self.get_clock().now().nanoseconds * 1e-9
            self.get_logger().info(self._state.resume(self._monitor, settings, now_s))

    def free(self) -> None:
        self._monitor = None
        if self._state is not None:
            self._state.close()  # the state file's lock: another monitor may take it now
        self._state = None

    def make_timers(self, settings: MonitorSettings) -> list[Timer]:
        timers = [
            self.create_timer(settings.diagnostics_period_s, self._publish_diagnostics),
            self.create_timer(settings.frf_period_s, self._publish_frf),
            # /diagnostics on the steady clock when the ROS clock stops (play ended)
            clock_watch(
                self, self.pub_diag, self.monitor_statuses, lambda: self.params.current.wheelset.id
            ),
        ]
        if self._state is not None and self._state.path:
            timers.append(self.create_timer(self._state.period_s, self.save_state))
        return timers

    def on_inactive_deactivate(self) -> None:
        self.save_state()

    def apply(self, settings: MonitorSettings) -> None:
        """An accepted runtime change: a new pipeline and aligner (averages restart)."""
        monitor = build_frf_monitor(settings)
        monitor.carry_over(self.monitor)
        self._monitor = monitor
        self._published_segments = -1
        self.get_logger().info("parameters changed: FRF monitor restarted")

    def save_state(self) -> None:
        """Write the state file now (periodically, at deactivate and when destroyed)."""
        with self._lock:
            st, mon = self._state, self._monitor
            if st is None or mon is None or not st.path:
                return
            if err := st.save(mon, self.params.current):
                self.get_logger().error(err, throttle_duration_sec=10.0)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """``~/reset``: acknowledge the latched ERRORs (the monitor's rule, as in replay)."""
        with self._lock:
            if self._monitor is None:
                response.success = False
                response.message = f"not configured (state {self.lifecycle_state}): no verdicts"
                return response
            response.success, response.message = True, self._monitor.acknowledge()[1]
        self.get_logger().info(f"~/reset: {response.message}")
        if self._active:
            self._publish_diagnostics()  # the levels now, without waiting for the period
        return response

    # The monitor's parts, as the tests and tools look at them.
    @property
    def pipeline(self) -> Any:
        return self.monitor.pipeline

    @property
    def aligner(self) -> Any:
        return self.monitor.aligner

    def _taking(self) -> FrfMonitor | None:
        """The monitor when input is processed (active); else None and the input counted."""
        mon = self._monitor
        if not self._active or mon is None:
            self.count_inactive()
            return None
        return mon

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
            with self._lock:
                if (mon := self._taking()) is None:
                    return
                mon.arrivals += 1
                self._feed(channel, [stamp_to_seconds(msg.header.stamp)], [msg.wrench.force.z])

        return cb

    def _accel(self, side: str) -> Callable[[Imu], None]:
        channel = f"accel_{side}"

        def cb(msg: Imu) -> None:
            with self._lock:
                if (mon := self._taking()) is None:
                    return
                mon.arrivals += 1
                t = stamp_to_seconds(msg.header.stamp)
                self._feed(channel, [t], [msg.linear_acceleration.z])

        return cb

    def _condition(self, name: str) -> Callable[[Any], None]:
        """``temperature`` (Temperature.temperature [deg C]) or ``speed`` (TwistStamped
        twist.linear.x [m/s]) samples for the monitor; bad values are counted there."""

        def cb(msg: Any) -> None:
            if (mon := self._taking()) is None:
                return
            try:
                t = stamp_to_seconds(msg.header.stamp)
                v = float(msg.temperature if name == "temperature" else msg.twist.linear.x)
            except (AttributeError, TypeError, ValueError):
                mon.count_malformed(name)
                return
            mon.push_condition(name, [t], [v])

        return cb

    def _batch(self, kind: str, topic: str) -> Callable[[Float64MultiArray], None]:
        def cb(msg: Float64MultiArray) -> None:
            if (mon := self._taking()) is None:
                return
            mon.arrivals += 1
            try:
                t, left, right = parse_batch(msg, topic)
            except InputError as err:
                mon.count_malformed(topic)
                self.get_logger().warning(str(err), throttle_duration_sec=1.0)
                return
            # Both channels of a batch are pushed before matching can complete a row.
            if self._feed(f"{kind}_left", t, left, topic):
                self._feed(f"{kind}_right", t, right, topic)

        return cb

    def monitor_statuses(self, now_s: float) -> list[Any]:
        with self._lock:
            return self.monitor.statuses(now_s)

    def _publish_diagnostics(self) -> None:
        with self._lock:
            self._publish_diagnostics_locked()

    def _publish_diagnostics_locked(self) -> None:
        if self._monitor is None:
            return
        now = self.get_clock().now()
        statuses = self.with_inactive(self.monitor.statuses(now.nanoseconds * 1e-9))
        if self._state is not None:  # a state file that cannot be kept is not all OK
            statuses = self._state.annotate(statuses)
        statuses += diagnosis_status(self.monitor, self.params.current.wheelset, statuses)
        log_level_changes(self, self._levels, statuses)
        fq, hw = self.get_fully_qualified_name(), self.params.current.wheelset.id
        self.pub_diag.publish(diagnostic_array(statuses, fq, hw, now.to_msg()))

    def _publish_frf(self) -> None:
        with self._lock:
            self._publish_frf_locked()

    def _publish_frf_locked(self) -> None:
        # Nobody subscribed, nothing computed (a volatile topic: a subscriber matched later
        # gets the next table, as it would have).
        if self._monitor is None or self.pub_frf.get_subscription_count() == 0:
            return
        est = self.monitor.pipeline.frf()
        if est is None or est.segments == self._published_segments:
            return
        self._published_segments = est.segments
        data = self.monitor.frf_table()
        msg = Float64MultiArray()
        fill_batch_layout(msg, data.shape[0], FRF_LABELS)
        msg.data = to_float64_sequence(data.reshape(-1))
        self.pub_frf.publish(msg)


def diagnosis_status(monitor: Any, wheelset: Any, statuses: Sequence[Status]) -> list[Status]:
    """The ``diagnosis`` status (docs/crack.md) from the core's diagnosis of the monitor, as a
    list of none (no measured baseline) or one: STALE while a mode has no verdict or is stale
    (ERROR, "held", when a crack's ERROR is held while stale),
    else OK for no_change, the modes' worst level for crack, WARN for not_a_crack and
    undetermined."""
    from ..diagnosis.report import monitor_diagnosis, status_values

    modes = {s.name: s.level for s in statuses if s.name in ("mode_1", "mode_2")}
    diag = monitor_diagnosis(monitor, wheelset)
    if diag is None:
        if any(b.source != "model" for b in monitor.active.detector.baselines.values()):
            return [
                Status.of("diagnosis", STALE, "no diagnosis: waiting for both modes' verdicts")
            ]
        return []
    if any(level == STALE for level in modes.values()) or len(modes) < 2:
        if diag.verdict == "crack" and ERROR in modes.values():  # a held ERROR stays ERROR
            return [
                Status.of("diagnosis", ERROR, f"held, stale: {diag.reason}", status_values(diag))
            ]
        return [Status.of("diagnosis", STALE, f"stale: {diag.reason}", status_values(diag))]
    level = {"no_change": OK, "crack": max(WARN, *modes.values())}.get(diag.verdict, WARN)
    return [Status.of("diagnosis", level, diag.reason, status_values(diag))]


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``frf_monitor_node``."""

    def started(node: FrfMonitorNode) -> str:
        priors = node.params.current.pipeline.priors
        return f"mode priors {', '.join(f'{p.frequency_hz:.2f}' for p in priors)} Hz"

    return run_node(FrfMonitorNode, args, "frf_monitor_node", __doc__ or "", SCHEMA, started)


if __name__ == "__main__":
    sys.exit(main())
