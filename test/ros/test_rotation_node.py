"""The FRF monitor node at speed (issue 14), over real Fast DDS: forces and accelerations of the
simulated turning wheelset with a ``vehicle/twist`` topic; the mode statuses on /diagnostics
carry the speed, the fitted whirl pair and the at-rest equivalent near the simulated truth.
(The output-only node at speed: test_oma_node.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import spin_until

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model import build_model
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout, seconds_to_stamp_parts

MODEL = build_model(WheelsetParams(), ModelParams())
SPEED = kmh(100.0)
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.update_period_s": 4.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 30.0,
}


def kv(status) -> dict[str, str]:  # type: ignore[no-untyped-def]
    return {v.key: v.value for v in status.values}


def test_frf_node_at_speed_reports_the_pair(ros_context) -> None:  # type: ignore[no-untyped-def]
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
    qos = signal_qos(1000)
    pub_f = peer.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    pub_a = peer.create_publisher(Float64MultiArray, "acceleration/batch", qos)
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
                all(p.get_subscription_count() > 0 for p in (pub_f, pub_a, twist))
                and node.pub_diag.get_subscription_count() > 0
            ),
            10.0,
        )
        spec = SimulationSpec(duration_s=24.0, seed=14, speed_mps=SPEED)
        run = simulate(MODEL, spec, kinematics=False)
        assert run.whirl_hz is not None
        for i in range(0, run.t.size, 1000):
            t = run.t[i : i + 1000]
            for k in range(0, t.size, 100):  # twist at 20 Hz, ahead of the samples
                msg = TwistStamped()
                msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp_parts(
                    float(t[k])
                )
                msg.twist.linear.x = SPEED
                twist.publish(msg)
            for pub, v in ((pub_f, run.forces), (pub_a, run.accelerations)):
                arr = Float64MultiArray()
                fill_batch_layout(arr, t.size, "t,left,right")
                arr.data = batch_data(t, v[i : i + 1000, 0], v[i : i + 1000, 1]).tolist()
                pub.publish(arr)
            ex.spin_once(timeout_sec=0.0)
        last = float(run.t[-1])
        assert spin_until(ex, lambda: node.pipeline.last_t >= last - 1e-9, 30.0)
        start = len(diag)

        def fresh(suffix: str):  # type: ignore[no-untyped-def]
            for arr in reversed(diag[start:]):
                for st in arr.status:
                    if st.name == f"/axle_1/frf_monitor: {suffix}":
                        return st
            return None

        assert spin_until(
            ex,
            lambda: all(
                fresh(n) is not None and kv(fresh(n)).get("verdict") == "yes"
                for n in ("mode_1", "mode_2")
            ),
            10.0,
        )
        for k, (name, tol) in enumerate((("mode_1", 0.1), ("mode_2", 0.2))):
            st = fresh(name)
            values = kv(st)
            assert st.level == b"\x00", st.message
            assert float(values["speed_mps"]) == pytest.approx(SPEED, rel=1e-6)
            # the at-rest equivalent, near the simulated at-rest frequency
            err = float(values["frequency_hz"]) - run.natural_frequencies_hz[k]
            assert abs(err) < min(tol, 4 * float(values["sigma_hz"]) + 0.02), (name, err, values)
            # the pair: both whirls near the simulated ones, their split near the model's
            b, f = run.whirl_hz[k]
            assert float(values["backward_hz"]) == pytest.approx(b, abs=2 * tol)
            assert float(values["forward_hz"]) == pytest.approx(f, abs=2 * tol)
            assert float(values["split_hz"]) == pytest.approx(f - b, abs=4 * tol)
        # 100 km/h: mode_1's split (5.1 Hz) exceeds its bandwidth (3.6 Hz), mode_2's (5.2 Hz)
        # does not (7.7 Hz)
        assert kv(fresh("mode_1"))["whirl_fit"] == "pair"
        assert kv(fresh("mode_2"))["whirl_fit"] == "broadened"
        assert np.isfinite(node.pipeline.conditions.value("speed"))
    finally:
        ex.shutdown()
        node.destroy_node()
        peer.destroy_node()
