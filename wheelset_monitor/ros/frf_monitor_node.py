"""The FRF monitor node: forces and accelerations in, resonance tracking on /diagnostics out.

A thin adapter over `FrfMonitorPipeline` (the offline replay
runs the same object, so live and replay numbers agree). Processing runs on the samples' stamps;
only staleness uses the node's clock (wall time, or /clock under ``use_sim_time``).

Subscriptions (reliable, deep queues), all aligned by stamp into rows (Q1, Q2, a_left,
a_right) with one :class:`SampleAligner` (``align_tolerance_s``; 0 = a quarter of the sample
interval):
  ``contact_force/left|right`` (geometry_msgs/WrenchStamped, ``wrench.force.z`` [N]),
  ``acceleration/left|right`` (sensor_msgs/Imu, ``linear_acceleration.z`` [m/s^2]), one
  message per sample; ``contact_force/batch`` and ``acceleration/batch``
  (std_msgs/Float64MultiArray, N x 3 ``t,left,right``). Per-sample and batch input mix freely.
Publications:
  ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) every ``diagnostics_period_s``: statuses
  ``<fq node name>: mode_1``, ``...: mode_2`` (KeyValues frequency_hz, baseline_hz, shift_hz,
  shift_percent, sigma_hz, damping_ratio, coherence, and more: see
  :meth:`FrfMonitorPipeline.mode_statuses`) and ``...: inputs`` (rates, gaps, rejected samples,
  malformed messages), hardware_id = ``wheelset.id``; all STALE when no input arrived for
  ``stale_after_s``, the modes also when messages arrived but gave no usable rows (NaN values,
  a channel missing) for that long.
  ``frf/estimate`` (std_msgs/Float64MultiArray, N x 19, labelled columns
  :data:`FRF_LABELS`) every ``frf_period_s`` when the estimate changed: per line, the frequency
  [Hz] and for each H1 path (``h11`` = Q1 -> left, ``h12`` = Q2 -> left, ``h21``, ``h22``) and
  each symmetric path (``sym_left``, ``sym_right``: per unit mean wheel force) the accelerance
  magnitude [m/s^2/N], phase [rad] and coherence (ordinary for H1, NaN where the 2 x 2 FRF is
  not identifiable).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node
from sensor_msgs.msg import Imu
from std_msgs.msg import Float64MultiArray

from ..errors import InputError, ParameterError
from ..monitor.pipeline import PARAMETERS as CORE_PARAMETERS
from ..monitor.pipeline import FrfMonitorParams, FrfMonitorPipeline
from ..signals.messages import (
    fill_batch_layout,
    parse_batch,
    stamp_to_seconds,
    to_float64_sequence,
)
from ..signals.timebase import SampleAligner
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

__all__ = ["FRF_LABELS", "NODE_NAME", "PARAMETERS", "FrfMonitorNode", "main"]

NODE_NAME = "frf_monitor"
CHANNELS = ("force_left", "force_right", "accel_left", "accel_right")

#: Columns of ``frf/estimate``.
FRF_LABELS: tuple[str, ...] = (
    "frequency_hz",
    *(
        f"{p}_{q}"
        for p in ("h11", "h12", "h21", "h22", "sym_left", "sym_right")
        for q in ("mag", "phase", "coh")
    ),
)


def _depth(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1_000_000:
        raise ParameterError(f"parameter {name}: expected an integer in 1..1000000, got {value!r}")
    return int(value)


def _diagnostics_period(name: str, value: Any) -> float:
    v = positive(name, value)
    if v > 1.0:
        raise ParameterError(
            f"parameter {name}: must be <= 1 s (/diagnostics at least once a second), got "
            f"{value!r}"
        )
    return v


#: Node parameters besides ``wheelset.*``, ``model.*``: the pipeline's (validated together by
#: FrfMonitorParams) and the node's own.
PARAMETERS: list[ParamSpec] = [
    *(ParamSpec(name, default, text) for name, default, text in CORE_PARAMETERS),
    ParamSpec(
        "align_tolerance_s",
        0.0,
        "stamps of one sample closer than this pair [s]; 0 = 0.25 / sample_rate_hz",
        non_negative,
    ),
    ParamSpec(
        "align_horizon_s",
        2.0,
        "how long an unpaired sample waits [s] (data time; keep it above a batch's duration)",
        positive,
    ),
    ParamSpec(
        "diagnostics_period_s",
        1.0,
        "period of /diagnostics [s] (node clock), in (0, 1]: docs/interface.md asks for at least "
        "one a second",
        _diagnostics_period,
    ),
    ParamSpec("frf_period_s", 1.0, "period of frf/estimate [s] (node clock)", positive),
    ParamSpec("stale_after_s", 3.0, "no input for this long: STALE [s] (node clock)", positive),
    ParamSpec("qos_depth", 10000, "queue depth of the signal topics [messages]", _depth, True),
]


def monitor_params(pset: ParameterSet) -> FrfMonitorParams:
    """The pipeline parameters of a validated node parameter set (raises ParameterError)."""
    return FrfMonitorParams.from_flat(pset.values, pset.wheelset, pset.model)


def _tolerance(pset: ParameterSet) -> float:
    tol = float(pset["align_tolerance_s"])
    return tol if tol > 0.0 else 0.25 / float(pset["sample_rate_hz"])


def _check(pset: ParameterSet) -> None:
    monitor_params(pset)
    tol = _tolerance(pset)
    if not tol < 0.5 / float(pset["sample_rate_hz"]):
        raise ParameterError(
            f"parameter align_tolerance_s: must be below half the sample interval "
            f"({0.5 / float(pset['sample_rate_hz'])} s), got {tol}"
        )
    SampleAligner(list(CHANNELS), tol, float(pset["align_horizon_s"]))


class FrfMonitorNode(Node):
    """ROS adapter of :class:`FrfMonitorPipeline` (topics and parameters: module docstring)."""

    def __init__(self, name: str = NODE_NAME, **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.params = NodeParameters(self, PARAMETERS, check=_check)
        self.params.on_change = self._apply
        pset = self.params.current
        self.pipeline = FrfMonitorPipeline(monitor_params(pset))
        self.aligner = SampleAligner(
            list(CHANNELS), _tolerance(pset), float(pset["align_horizon_s"])
        )
        self.malformed: dict[str, int] = {}
        self._arrivals = 0
        self._seen_arrivals = 0
        self._last_arrival: float | None = None
        self._seen_rows = 0
        self._last_rows: float | None = None
        self._last_rejected = 0
        self._last_mismatch = 0
        self._published_segments = -1
        qos = signal_qos(int(pset["qos_depth"]))
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_frf = self.create_publisher(Float64MultiArray, "frf/estimate", 10)
        for side in ("left", "right"):
            self.create_subscription(
                WrenchStamped, f"contact_force/{side}", self._force_cb(side), qos
            )
            self.create_subscription(Imu, f"acceleration/{side}", self._accel_cb(side), qos)
        self._topics = {
            kind: self.resolve_topic_name(f"{kind}/batch")
            for kind in ("contact_force", "acceleration")
        }
        self.create_subscription(
            Float64MultiArray, "contact_force/batch", lambda m: self._on_batch("force", m), qos
        )
        self.create_subscription(
            Float64MultiArray, "acceleration/batch", lambda m: self._on_batch("accel", m), qos
        )
        self._diag_timer = self.create_timer(
            float(pset["diagnostics_period_s"]), self._publish_diagnostics
        )
        self._frf_timer = self.create_timer(float(pset["frf_period_s"]), self._publish_frf)

    # --- parameters -------------------------------------------------------------------------
    def _apply(self, pset: ParameterSet) -> None:
        """An accepted runtime change: a new pipeline and aligner (averages restart)."""
        old = self.params.current
        self.pipeline = FrfMonitorPipeline(monitor_params(pset))
        health = self.aligner.health
        self.aligner = SampleAligner(
            list(CHANNELS), _tolerance(pset), float(pset["align_horizon_s"])
        )
        self.aligner.health = health
        for key, timer, cb in (
            ("diagnostics_period_s", "_diag_timer", self._publish_diagnostics),
            ("frf_period_s", "_frf_timer", self._publish_frf),
        ):
            if float(pset[key]) != float(old[key]):
                getattr(self, timer).cancel()
                setattr(self, timer, self.create_timer(float(pset[key]), cb))
        self._published_segments = -1
        self._last_mismatch = 0
        self._seen_rows = 0
        self.get_logger().info("parameters changed: FRF monitor restarted")

    # --- input ------------------------------------------------------------------------------
    def _feed(self, channel: str, t: Any, v: Any) -> None:
        self._arrivals += 1
        try:
            rows = self.aligner.push(channel, t, v)
        except InputError as err:
            self.malformed[channel] = self.malformed.get(channel, 0) + 1
            self.get_logger().warning(str(err), throttle_duration_sec=1.0)
            return
        if len(rows):
            self._process(rows.t, rows.values)

    def _process(self, t: np.ndarray, values: np.ndarray) -> None:
        try:
            self.pipeline.push(t, values[:, 0:2], values[:, 2:4])
        except InputError as err:  # cannot happen with aligned rows; never kill the node
            self.get_logger().error(str(err), throttle_duration_sec=1.0)

    def _force_cb(self, side: str) -> Callable[[WrenchStamped], None]:
        channel = f"force_{side}"

        def cb(msg: WrenchStamped) -> None:
            self._feed(channel, [stamp_to_seconds(msg.header.stamp)], [msg.wrench.force.z])

        return cb

    def _accel_cb(self, side: str) -> Callable[[Imu], None]:
        channel = f"accel_{side}"

        def cb(msg: Imu) -> None:
            t = stamp_to_seconds(msg.header.stamp)
            self._feed(channel, [t], [msg.linear_acceleration.z])

        return cb

    def _on_batch(self, kind: str, msg: Float64MultiArray) -> None:
        topic = self._topics["contact_force" if kind == "force" else "acceleration"]
        self._arrivals += 1
        try:
            t, left, right = parse_batch(msg, topic)
        except InputError as err:
            self.malformed[topic] = self.malformed.get(topic, 0) + 1
            self.get_logger().warning(str(err), throttle_duration_sec=1.0)
            return
        # Both channels of a batch are pushed before matching can complete a row.
        for side, values in (("left", left), ("right", right)):
            try:
                rows = self.aligner.push(f"{kind}_{side}", t, values)
            except InputError as err:
                self.malformed[topic] = self.malformed.get(topic, 0) + 1
                self.get_logger().warning(str(err), throttle_duration_sec=1.0)
                return
            if len(rows):
                self._process(rows.t, rows.values)

    # --- output -----------------------------------------------------------------------------
    def _now(self) -> float:
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def _publish_diagnostics(self) -> None:
        now = self._now()
        if self._arrivals != self._seen_arrivals:
            self._seen_arrivals = self._arrivals
            self._last_arrival = now
        if self.pipeline.samples != self._seen_rows:
            self._seen_rows = self.pipeline.samples
            self._last_rows = now
        pset = self.params.current
        stale_after = float(pset["stale_after_s"])
        stale = self._last_arrival is None or now - self._last_arrival > stale_after
        # Messages that give no usable rows (NaN values, one channel missing, all rejected) do
        # not keep the modes' last verdicts fresh: they go STALE too, the inputs say why.
        unusable = self._last_rows is None or now - self._last_rows > stale_after
        fq = self.get_fully_qualified_name()
        hw = pset.wheelset.id
        statuses = []
        for st in self.pipeline.mode_statuses():
            level, text = st["level"], st["message"]
            if stale:
                level, text = STALE, f"stale: no input for {stale_after:g} s; last: {text}"
            elif unusable:
                level, text = STALE, f"stale: no usable input for {stale_after:g} s; last: {text}"
            statuses.append(
                diagnostic_status(f"{fq}: {st['name']}", level, text, hw, st["values"])
            )
        health = self.aligner.health
        rejected = (
            health.rejected_total
            + sum(self.malformed.values())
            + int(self.pipeline.input_values()["rejected_rows"])
        )
        if stale:
            level, text = STALE, "no input"
        elif self.malformed and rejected > self._last_rejected:
            level, text = ERROR, "malformed messages"
        elif rejected > self._last_rejected:
            level, text = WARN, f"{rejected - self._last_rejected} samples rejected"
        elif self.pipeline.rate_mismatch > self._last_mismatch:
            level, text = WARN, "row spacing differs from 1 / sample_rate_hz"
        else:
            level, text = OK, "ok"
        self._last_rejected = rejected
        self._last_mismatch = self.pipeline.rate_mismatch
        values: list[tuple[str, str]] = list(health.key_values())
        values.append(("held", str(sum(self.aligner.held.values()))))
        values += [(f"pipeline.{k}", v) for k, v in self.pipeline.input_values().items()]
        values += [(f"malformed.{k}", str(v)) for k, v in sorted(self.malformed.items())]
        values.append(("rejected", str(rejected)))
        statuses.append(diagnostic_status(f"{fq}: inputs", level, text, hw, values))
        arr = DiagnosticArray(status=statuses)
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)

    def _publish_frf(self) -> None:
        est = self.pipeline.frf()
        if est is None or est.segments == self._published_segments:
            return
        self._published_segments = est.segments
        cols = [est.freqs_hz]
        for i in range(2):
            for j in range(2):
                h = est.h1[:, i, j]
                cols += [np.abs(h), np.angle(h), est.coherence[:, i, j]]
                if not est.identifiable.all():
                    cols[-1] = np.where(est.identifiable, cols[-1], math.nan)
        for i in range(2):
            h = est.h_sym[:, i]
            cols += [np.abs(h), np.angle(h), est.coherence_sym[:, i]]
        data = np.stack(cols, axis=1)
        msg = Float64MultiArray()
        fill_batch_layout(msg, data.shape[0], FRF_LABELS)
        msg.data = to_float64_sequence(data.reshape(-1))
        self.pub_frf.publish(msg)


def main(args: Sequence[str] | None = None) -> int:
    """Console script ``frf_monitor_node``."""
    return run_node(FrfMonitorNode, args if args is not None else sys.argv)


if __name__ == "__main__":
    sys.exit(main())
