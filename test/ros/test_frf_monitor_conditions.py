"""The FRF monitor node with operating conditions and a compensated baseline (issue 12), over
real Fast DDS: the ``temperature`` topic is averaged into the mode statuses, verdicts are against
the frequency expected at that temperature (extrapolated beyond the commissioning range, and
said so), the ratio has its own status, a bad temperature reading is counted."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from helpers import spin_until

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.model import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate, youngs_modulus_at
from wheelset_monitor.monitor.baseline import CommissioningReport, fit_baseline
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout, seconds_to_stamp_parts

WS, MP = WheelsetParams(), ModelParams()
OK = b"\x00"


def model_at(temp_c: float):
    return build_model(
        with_changes(WS, youngs_modulus=youngs_modulus_at(WS.youngs_modulus, temp_c)), MP
    )


def baseline_file(tmp_path: Path) -> Path:
    """A compensated baseline from the model's frequencies at -15..35 C (sigmas of 60 s runs)."""
    reports = []
    for t in (-15.0, 10.0, 35.0):
        f = model_at(t).natural_frequencies_hz[:2]
        modes = {"mode_1": (f[0], 0.015, t, None), "mode_2": (f[1], 0.02, t, None)}
        reports.append(CommissioningReport(f"c{t}", WS.id, "frf", modes))
    path = tmp_path / "baseline.json"
    fit_baseline(reports).save(path)
    return path


def kv(status) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


def test_temperature_compensated_verdicts_on_diagnostics(ros_context, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Temperature
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    over = {
        "frf.memory_s": 20.0,
        "monitor.min_averaging_s": 16.0,
        "monitor.baseline_report": str(baseline_file(tmp_path)),
        "diagnostics_period_s": 0.2,
        "stale_after_s": 5.0,
    }
    node = FrfMonitorNode(
        context=ros_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in over.items()],
        namespace="/axle_1",
    )
    peer = Node("peer", context=ros_context, namespace="/axle_1")
    qos = signal_qos(20000)
    pub_f = peer.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    pub_a = peer.create_publisher(Float64MultiArray, "acceleration/batch", qos)
    pub_t = peer.create_publisher(Temperature, "temperature", qos)
    diag: list = []
    peer.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 100)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(peer)
    try:
        assert spin_until(
            ex,
            lambda: (
                all(p.get_subscription_count() > 0 for p in (pub_f, pub_a, pub_t))
                and node.pub_diag.get_subscription_count() > 0
            ),
            10.0,
        )
        temp = -20.0  # 5 K below the commissioning range
        run = simulate(model_at(temp), SimulationSpec(duration_s=24.0, seed=3), kinematics=False)
        for k, t in enumerate(np.arange(0.0, 24.0, 1.0)):
            msg = Temperature()
            sec, nsec = seconds_to_stamp_parts(float(t))
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.temperature = math.nan if k == 5 else temp  # one bad reading
            pub_t.publish(msg)
        assert spin_until(ex, lambda: node.pipeline.conditions.channels["temperature"].samples
                          + 1 >= 24, 10.0)  # fmt: skip
        for i in range(0, run.t.size, 1000):
            s = slice(i, i + 1000)
            for pub, v in ((pub_f, run.forces), (pub_a, run.accelerations)):
                m = Float64MultiArray()
                fill_batch_layout(m, run.t[s].size, "t,left,right")
                m.data = batch_data(run.t[s], v[s, 0], v[s, 1]).tolist()
                pub.publish(m)
            ex.spin_once(timeout_sec=0.0)
        last = float(run.t[-1])
        assert spin_until(ex, lambda: node.pipeline.last_t >= last - 1e-9, 30.0)
        start = len(diag)

        def fresh(suffix: str):
            for arr in reversed(diag[start:]):
                for st in arr.status:
                    if st.name == f"/axle_1/frf_monitor: {suffix}":
                        return st
            return None

        assert spin_until(
            ex,
            lambda: (
                fresh("mode_1") is not None
                and kv(fresh("mode_1")).get("verdict") == "yes"
                and fresh("ratio") is not None
            ),
            10.0,
        )
        for name in ("mode_1", "mode_2"):
            st = fresh(name)
            values = kv(st)
            assert st.level == OK, st.message
            assert float(values["temperature_c"]) == pytest.approx(temp)
            assert values["baseline_source"] == "compensated"
            assert values["baseline_extrapolated"] == "yes"
            assert "extrapolated 5.0 K below" in st.message
            expected = model_at(temp).natural_frequencies_hz[int(name[-1]) - 1]
            assert float(values["baseline_hz"]) == pytest.approx(expected, abs=0.02)
        ratio = fresh("ratio")
        assert ratio.level == OK, ratio.message
        assert "ratio" in kv(ratio)
        inputs = kv(fresh("inputs"))
        assert inputs["pipeline.temperature.rejected.nonfinite"] == "1"
    finally:
        ex.shutdown()
        node.destroy_node()
        peer.destroy_node()
