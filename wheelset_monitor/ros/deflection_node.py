"""The deflection node: contact forces in, axle displacement, velocity and bending moment out.

A thin adapter over `DeflectionPipeline` (the offline replay
runs the same object, so live and replay numbers agree).

Subscriptions (reliable, deep queues):
  ``contact_force/left``, ``contact_force/right`` (geometry_msgs/WrenchStamped, ``force.z``,
  one sample per message; paired by stamp within ``pair_tolerance_s``) and
  ``contact_force/batch`` (std_msgs/Float64MultiArray, N x 3 ``t,left,right``).
Publications:
  ``deflection/wheels`` and ``deflection/bending`` (sensor_msgs/JointState, names
  ``left_wheel, right_wheel, gear``; position [m], velocity [m/s], effort = bending moment
  [N m]; one message per paired sample, stamped with the sample's time), for per-sample input;
  ``deflection/batch`` (Float64MultiArray N x 19, columns
  :func:`wheelset_monitor.deflection.integrator.batch_labels`) for batch input;
  ``deflection/profile`` (JointState, names ``x=<m>``, the elastic deflection, velocity and
  bending moment along the axle at ``profile_stations``, every ``1 / profile_rate_hz`` of data
  time); ``/diagnostics`` (``<node>: inputs`` status every ``diagnostics_period_s``).
"""

from __future__ import annotations

import itertools
import math
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..config.params import WheelsetParams
from ..deflection import (
    STATIONS,
    DeflectionBlock,
    DeflectionOptions,
    DeflectionPipeline,
    IntegratorOptions,
    batch_labels,
)
from ..errors import InputError, ParameterError
from ..signals.messages import (
    fill_batch_layout,
    parse_batch,
    seconds_to_stamp_parts,
    to_float64_sequence,
)
from .common import (
    ERROR,
    OK,
    STALE,
    WARN,
    NodeParameters,
    ParameterSet,
    ParamSpec,
    diagnostic_status,
    non_negative,
    positive,
    run_node,
    signal_qos,
)

__all__ = ["NODE_NAME", "PARAMETERS", "DeflectionNode", "main", "options_from"]

NODE_NAME = "deflection"
_BATCH_DRAIN = 50  # queued batch messages handled per executor round
_FLUSH_CHUNK = 200  # samples per side and pipeline call when catching up (0.1 s at 2 kHz)
_STAMPS_KEPT = 100_000  # exact input stamps remembered for the outputs (about 25 s at 2 kHz)


def _fraction(name: str, value: Any) -> float:
    v = positive(name, value)
    if not v < 0.5:
        raise ParameterError(f"parameter {name}: must be < 0.5, got {value!r}")
    return v


def _damping(name: str, value: Any) -> float:
    v = positive(name, value)
    if not v < 1.0:
        raise ParameterError(f"parameter {name}: must be in (0, 1), got {value!r}")
    return v


def _stations(name: str, value: Any) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) == 0:
        raise ParameterError(
            f"parameter {name}: expected a non-empty list of x [m], got {value!r}"
        )
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ParameterError(f"parameter {name}: expected numbers, got {list(value)!r}")
        out.append(float(v))
    return tuple(out)


def _depth(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1_000_000:
        raise ParameterError(f"parameter {name}: expected an integer in 1..1000000, got {value!r}")
    return int(value)


#: Node parameters besides ``wheelset.*`` and ``model.*`` (name, default, description, check).
PARAMETERS: list[ParamSpec] = [
    ParamSpec("pair_tolerance_s", 1e-4, "left/right stamps closer than this pair [s]", positive),
    ParamSpec("pair_horizon_s", 0.5, "how long an unpaired sample waits [s]", positive),
    ParamSpec("gap_limit_s", 0.005, "a longer interval resets the integrator [s]", positive),
    ParamSpec("interval_tolerance", 0.1, "accepted interval jitter, relative [1]", _fraction),
    ParamSpec(
        "jump_confirm_s",
        1.0,
        "a jump back in time resets the integrator once the new times went on this long [s]",
        positive,
    ),
    ParamSpec(
        "rigid_highpass_hz",
        0.2,
        "corner of the rigid-body high-pass (total outputs) [Hz]",
        positive,
    ),
    ParamSpec("rigid_highpass_damping", 0.125, "damping of each high-pass section [1]", _damping),
    ParamSpec(
        "profile_stations",
        [round(float(x), 6) for x in np.linspace(0.0, WheelsetParams().axle_length, 21)],
        "axle stations of deflection/profile, x from the gear end [m]",
        _stations,
    ),
    ParamSpec(
        "profile_rate_hz",
        10.0,
        "profiles per second of data time (0 = no profile) [Hz]",
        non_negative,
    ),
    ParamSpec("diagnostics_period_s", 1.0, "period of /diagnostics [s]", positive),
    ParamSpec(
        "flush_period_s",
        0.01,
        "per-sample input is processed in blocks this often (steady clock) [s]",
        positive,
        True,
    ),
    ParamSpec("stale_after_s", 3.0, "no input for this long: STALE [s]", positive),
    ParamSpec("qos_depth", 10000, "queue depth of the signal topics [messages]", _depth, True),
]


def options_from(pset: ParameterSet) -> DeflectionOptions:
    """The pipeline options of a validated parameter set (raises ParameterError)."""
    v = pset.values
    rate = float(v["profile_rate_hz"])
    return DeflectionOptions(
        integrator=IntegratorOptions(
            gap_limit_s=v["gap_limit_s"],
            interval_tolerance=v["interval_tolerance"],
            jump_confirm_s=v["jump_confirm_s"],
            rigid_highpass_hz=v["rigid_highpass_hz"],
            rigid_highpass_damping=v["rigid_highpass_damping"],
        ),
        pair_tolerance_s=v["pair_tolerance_s"],
        pair_horizon_s=v["pair_horizon_s"],
        profile_stations=tuple(v["profile_stations"]),
        profile_interval_s=1.0 / rate if rate > 0.0 else None,
    )


def _check(pset: ParameterSet) -> None:
    DeflectionPipeline(pset.wheelset, pset.model, options_from(pset))


class DeflectionNode(Node):
    """ROS adapter of :class:`DeflectionPipeline` (topics and parameters: module docstring)."""

    def __init__(self, name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.params = NodeParameters(self, PARAMETERS, check=_check)
        self.params.on_change = self._apply
        pset = self.params.current
        self.pipeline = DeflectionPipeline(pset.wheelset, pset.model, options_from(pset))
        self._labels = ",".join(batch_labels())
        self.malformed: dict[str, int] = {}
        self._arrivals = 0
        self._seen_arrivals = 0
        self._last_arrival: float | None = None
        self._last_rejected = 0
        self._last_malformed = 0
        # Exact (sec, nanosec) of the taken per-sample stamps by their float time: a float
        # holds ROS time near 1.8e9 s only to 0.24 us, the outputs carry the input's stamp.
        self._stamps: dict[float, tuple[int, int]] = {}
        self.published_samples = 0  # per-sample outputs (deflection/wheels messages)
        self.published_batch_samples = 0  # rows of deflection/batch
        qos = signal_qos(int(pset["qos_depth"]))
        self.pub_wheels = self.create_publisher(JointState, "deflection/wheels", qos)
        self.pub_bending = self.create_publisher(JointState, "deflection/bending", qos)
        self.pub_batch = self.create_publisher(Float64MultiArray, "deflection/batch", qos)
        self.pub_profile = self.create_publisher(JointState, "deflection/profile", qos)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # Per-sample subscriptions live on a helper node that no executor spins: the flush
        # timer takes their messages directly, one wake-up per period instead of one executor
        # round per message (rclpy's executor costs about 100 us per message).
        self._input_node = Node(
            f"{self.get_name()}_samples",
            namespace=self.get_namespace(),
            context=self.context,
            start_parameter_services=False,
        )
        self._sample_subs = {
            side: self._input_node.create_subscription(
                WrenchStamped, f"contact_force/{side}", self._on_sample_message, qos
            )
            for side in ("left", "right")
        }
        self._batch_sub = self.create_subscription(
            Float64MultiArray, "contact_force/batch", self._on_batch, qos
        )
        self._batch_topic = self.resolve_topic_name("contact_force/batch")
        self._wheels = JointState(name=list(STATIONS))
        self._bending = JointState(name=list(STATIONS))
        self._set_profile_names()
        self._diag_timer = self.create_timer(
            float(pset["diagnostics_period_s"]), self._publish_diagnostics
        )
        # Per-sample input is processed by a steady-clock timer (independent of use_sim_time)
        # over everything queued, so under load the work is vectorised over many samples and
        # nothing is lost.
        self._flush_timer = self.create_timer(
            float(pset["flush_period_s"]),
            self.flush,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )

    # --- parameters -------------------------------------------------------------------------
    def _apply(self, pset: ParameterSet) -> None:
        """An accepted runtime change: a new pipeline (state restarts), counters kept."""
        old = self.pipeline
        self.pipeline = DeflectionPipeline(pset.wheelset, pset.model, options_from(pset))
        self.pipeline.health = old.health
        self.pipeline.aligner.health = old.health
        old.health.gap_limit_s = self.pipeline.options.integrator.gap_limit_s
        self._set_profile_names()
        period = float(pset["diagnostics_period_s"])
        if abs(period - self.params.current["diagnostics_period_s"]) > 0.0:
            self._diag_timer.cancel()
            self._diag_timer = self.create_timer(period, self._publish_diagnostics)
        self.get_logger().info("parameters changed: deflection pipeline restarted")

    def _set_profile_names(self) -> None:
        self._profile_names = [f"x={x:.4f}" for x in self.pipeline.profile_x]
        self._profile_msg = JointState(name=self._profile_names)

    # --- input ------------------------------------------------------------------------------
    def _on_sample_message(self, msg: WrenchStamped) -> None:
        """Never called (the helper node is not spun); messages are taken in :meth:`flush`."""

    def _take_samples(self, side: str, limit: int = 50000) -> tuple[list[float], list[float]]:
        """Take up to ``limit`` queued WrenchStamped of one side: (times [s], forces [N])."""
        sub = self._sample_subs[side]
        ts: list[float] = []
        vs: list[float] = []
        with sub.handle:
            take = sub.handle.take_message
            for _ in range(limit):
                info = take(sub.msg_type, False)
                if info is None:
                    break
                msg = info[0]
                stamp = msg.header.stamp
                t = stamp.sec + stamp.nanosec * 1e-9
                self._stamps[t] = (stamp.sec, stamp.nanosec)
                ts.append(t)
                vs.append(msg.wrench.force.z)
        if len(self._stamps) > _STAMPS_KEPT:  # those of rejected samples: forget the oldest
            for key in list(itertools.islice(self._stamps, len(self._stamps) // 2)):
                del self._stamps[key]
        return ts, vs

    def flush(self) -> None:
        """Take the queued per-sample input, run the pipeline over it, publish the results.

        Both sides are taken in alternating pieces of at most ``_FLUSH_CHUNK`` samples, so that
        after a backlog neither side runs ahead of the other by more than the pairing horizon.
        """
        more = True
        while more:
            more = False
            for side in ("left", "right"):
                ts, vs = self._take_samples(side, _FLUSH_CHUNK)
                if not ts:
                    continue
                more = more or len(ts) == _FLUSH_CHUNK
                self._arrivals += 1
                blk = self.pipeline.push(side, ts, vs)
                if len(blk):
                    self._publish_samples(blk)

    def destroy_node(self) -> None:
        self._input_node.destroy_node()
        super().destroy_node()

    def _on_batch(self, msg: Float64MultiArray) -> None:
        """A batch message; then the ones already queued behind it (one executor round)."""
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
        self._arrivals += 1
        topic = self._batch_topic
        try:
            t, left, right = parse_batch(msg, topic)
        except InputError as err:
            self.malformed[topic] = self.malformed.get(topic, 0) + 1
            self.get_logger().warning(str(err), throttle_duration_sec=1.0)
            return
        blk = self.pipeline.process(t, left, right)
        if len(blk) == 0:
            return
        out = Float64MultiArray()
        fill_batch_layout(out, len(blk), self._labels)
        out.data = to_float64_sequence(blk.columns().reshape(-1))
        self.pub_batch.publish(out)
        self.published_batch_samples += len(blk)
        self._publish_profile(blk)

    # --- output -----------------------------------------------------------------------------
    def _publish_samples(self, blk: DeflectionBlock) -> None:
        w, b = self._wheels, self._bending
        cols = blk.columns().tolist()
        stamps = self._stamps
        prof_parts = [stamps.get(float(t)) for t in blk.profile.t]
        for row in cols:
            parts = stamps.pop(row[0], None)
            sec, nsec = parts if parts is not None else seconds_to_stamp_parts(row[0])
            w.header.stamp.sec = b.header.stamp.sec = sec
            w.header.stamp.nanosec = b.header.stamp.nanosec = nsec
            w.position, w.velocity, w.effort = row[1:4], row[4:7], row[7:10]
            b.position, b.velocity, b.effort = row[10:13], row[13:16], row[16:19]
            self.pub_wheels.publish(w)
            self.pub_bending.publish(b)
        self.published_samples += len(cols)
        self._publish_profile(blk, prof_parts)

    def _publish_profile(
        self, blk: DeflectionBlock, parts: Sequence[tuple[int, int] | None] = ()
    ) -> None:
        prof = blk.profile
        if len(prof) == 0:
            return
        msg = self._profile_msg
        for i in range(len(prof)):
            known = parts[i] if i < len(parts) else None
            sec, nsec = known if known is not None else seconds_to_stamp_parts(float(prof.t[i]))
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.position = to_float64_sequence(prof.position[i])
            msg.velocity = to_float64_sequence(prof.velocity[i])
            msg.effort = to_float64_sequence(prof.effort[i])
            self.pub_profile.publish(msg)

    def _publish_diagnostics(self) -> None:
        now = self.get_clock().now().nanoseconds * 1e-9
        if self._arrivals != self._seen_arrivals:
            self._seen_arrivals = self._arrivals
            self._last_arrival = now
        pset = self.params.current
        malformed = sum(self.malformed.values())
        rejected = self.pipeline.rejected_total + malformed
        stale = self._last_arrival is None or now - self._last_arrival > pset["stale_after_s"]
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
        values = self.pipeline.key_values()
        values.extend((f"malformed.{k}", str(v)) for k, v in sorted(self.malformed.items()))
        values.append(("rejected", str(rejected)))
        values.append(("published.wheels", str(self.published_samples)))
        values.append(("published.batch_samples", str(self.published_batch_samples)))
        status = diagnostic_status(
            f"{self.get_fully_qualified_name()}: inputs", level, text, pset.wheelset.id, values
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``deflection_node``."""
    return run_node(DeflectionNode, args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
