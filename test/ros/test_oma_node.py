"""The FRF monitor node with accelerations only (issue 11): output-only statuses over Fast DDS."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import spin_until

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.update_period_s": 4.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 30.0,
}


def kv(status):  # type: ignore[no-untyped-def]
    return {v.key: v.value for v in status.values}


def test_accelerations_only_give_output_only_estimates(ros_context) -> None:  # type: ignore[no-untyped-def]
    """No force topic at all: the node is not STALE once data came, every mode status names
    method output_only with a frequency near the model's, and the speed is taken from
    vehicle/twist: the turning wheelset at that speed (issue 14), each mode fitted as its
    whirl pair, reported as the at-rest equivalent with both whirls."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    params = [Parameter(k, value=v) for k, v in FAST.items()]
    node = FrfMonitorNode(context=ros_context, parameter_overrides=params, namespace="/axle_1")
    peer = Node("peer", context=ros_context, namespace="/axle_1")
    pub = peer.create_publisher(Float64MultiArray, "acceleration/batch", signal_qos(1000))
    twist = peer.create_publisher(TwistStamped, "vehicle/twist", 100)
    diag: list = []
    peer.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 100)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(peer)
    try:
        assert spin_until(
            ex,
            lambda: (
                pub.get_subscription_count() > 0
                and twist.get_subscription_count() > 0
                and node.pub_diag.get_subscription_count() > 0
            ),
            10.0,
        )
        run = simulate(MODEL, SimulationSpec(duration_s=24.0, seed=4, start_time_s=100.0,
                                             speed_mps=30.0), kinematics=False)  # fmt: skip
        assert run.whirl_hz is not None
        for i in range(0, run.t.size, 1000):
            t = run.t[i : i + 1000]
            for k in range(0, t.size, 100):  # twist at 20 Hz, ahead of the accelerations
                msg = TwistStamped()
                sec = int(t[k])
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, round((t[k] - sec) * 1e9)
                msg.twist.linear.x = 30.0
                twist.publish(msg)
            arr = Float64MultiArray()
            fill_batch_layout(arr, t.size, "t,left,right")
            a = run.accelerations[i : i + 1000]
            arr.data = batch_data(t, a[:, 0], a[:, 1]).tolist()
            pub.publish(arr)
            ex.spin_once(timeout_sec=0.0)
        last = float(run.t[-1])
        assert spin_until(ex, lambda: node.monitor.active.last_t >= last - 1e-9, 30.0)
        assert node.monitor.output_only

        def newest(suffix: str):  # type: ignore[no-untyped-def]
            for arr in reversed(diag):
                for st in arr.status:
                    if st.name == f"/axle_1/frf_monitor: {suffix}":
                        return st
            return None

        def estimated() -> bool:
            st = newest("mode_1")
            return st is not None and kv(st).get("frequency_hz", "nan") != "nan"

        assert spin_until(ex, estimated, 30.0)
        for k, name in enumerate(("mode_1", "mode_2")):
            st = newest(name)
            values = kv(st)
            assert values["method"] == "output_only"
            err = float(values["frequency_hz"]) - FN[k]
            assert abs(err) < 4.0 * float(values["sigma_hz"]), values
            assert st.level != b"\x03", st.message
            assert float(values["speed_mps"]) == pytest.approx(30.0)
            b, f = run.whirl_hz[k]  # the whirls move with the at-rest equivalent
            tol = 4.0 * float(values["sigma_hz"]) + 0.2
            assert float(values["backward_hz"]) == pytest.approx(b, abs=tol), values
            assert float(values["forward_hz"]) == pytest.approx(f, abs=tol), values
        # 108 km/h: mode_1's pair is resolved, mode_2's is one broadened peak
        assert kv(newest("mode_1"))["whirl_fit"] == "pair"
        assert kv(newest("mode_2"))["whirl_fit"] == "broadened"
        assert float(kv(newest("mode_1"))["speed_mps"]) == pytest.approx(30.0)
        inputs = newest("inputs")
        assert kv(inputs)["pipeline.method"] == "output_only"
        assert inputs.level == b"\x00", inputs.message
        # Live = offline: the monitor the replay builds, fed the same samples, ends with the
        # same estimates bit for bit (speed and accelerations in another interleaving).
        from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings

        offline = build_frf_monitor(monitor_settings(FAST))
        offline.push_condition("speed", run.t[::100], np.full(run.t[::100].size, 30.0))
        for i in range(0, run.t.size, 1000):
            a = run.accelerations[i : i + 1000]
            offline.push("accel_left", run.t[i : i + 1000], a[:, 0])
            offline.push("accel_right", run.t[i : i + 1000], a[:, 1])
        live = node.monitor.active.estimates
        assert [e.frequency_hz for e in offline.active.estimates] == [e.frequency_hz for e in live]
        assert offline.active.fits == node.monitor.active.fits
    finally:
        ex.shutdown()
        node.destroy_node()
        peer.destroy_node()
