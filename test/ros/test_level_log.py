"""The nodes log every level change with its numbers (issue 20, new user 8): the real
frf_monitor_node process over Fast DDS, its log read back."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from helpers import RUN_NS, deliver_probe, spin_until

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

WS = WheelsetParams()
FN = [float(f) for f in AssumedModesModel(WS).natural_frequencies_hz[:2]]
NS = f"{RUN_NS}_levels"


def test_level_changes_are_logged_with_their_numbers(ros_context: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import level_int, signal_qos

    params = tmp_path / "p.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    monitor:\n      baseline_hz: [{FN[0] * 1.05}, {FN[1]}]\n"
        "      min_averaging_s: 16.0\n    frf:\n      memory_s: 20.0\n"
        "    diagnostics_period_s: 0.2\n    stale_after_s: 2.0\n"
    )
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    log = tmp_path / "node.log"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    with open(log, "wb") as fh:
        node = subprocess.Popen(
            [exe, "--ros-args", "-r", f"__ns:={NS}", "--params-file", str(params)],
            env=env, stdout=fh, stderr=subprocess.STDOUT,
        )  # fmt: skip
    peer = Node("peer", context=ros_context, namespace=NS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)
    levels: dict[str, int] = {}
    rows = [0]

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name.startswith(f"{NS}/frf_monitor: "):
                levels[st.name.rsplit(": ", 1)[1]] = level_int(st.level)
                for kv in st.values:
                    if kv.key == "pipeline.rows":
                        rows[0] = max(rows[0], int(kv.value))

    peer.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    qos = signal_qos(20000)
    pub_f = peer.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    pub_a = peer.create_publisher(Float64MultiArray, "acceleration/batch", qos)
    try:
        assert spin_until(
            ex, lambda: pub_f.get_subscription_count() > 0 and pub_a.get_subscription_count() > 0,
            90.0,
        ), log.read_text()  # fmt: skip
        run = simulate(AssumedModesModel(WS), SimulationSpec(duration_s=20.0, seed=3),
                       kinematics=False)  # fmt: skip

        def send(i: int) -> None:
            s = slice(i, i + 1000)
            for pub, v in ((pub_f, run.forces[s]), (pub_a, run.accelerations[s])):
                msg = Float64MultiArray()
                fill_batch_layout(msg, v.shape[0], "t,left,right")
                msg.data = batch_data(run.t[s], v[:, 0], v[:, 1]).tolist()
                pub.publish(msg)

        deliver_probe(ex, lambda _k: send(0), lambda: rows[0] > 0)
        for i in range(1000, run.t.size, 1000):
            send(i)
            ex.spin_once(timeout_sec=0.0)
        # mode_1 5 % below its baseline: ERROR; then the input stops: inputs STALE.
        assert spin_until(ex, lambda: levels.get("mode_1") == 2, 120.0), log.read_text()
        assert spin_until(ex, lambda: levels.get("inputs") == 3, 30.0)
        assert levels["mode_1"] == 2  # the raised ERROR stays visible while stale
    finally:
        node.terminate()
        node.wait(timeout=30)
        ex.shutdown()
        peer.destroy_node()
    text = log.read_text()
    lines = [ln for ln in text.splitlines() if "-> " in ln]
    error = [ln for ln in lines if "mode_1: STALE -> ERROR: large shift" in ln]
    assert len(error) == 1, text
    assert "[ERROR]" in error[0], error[0]
    for key in ("frequency_hz ", "shift_percent -", "z ", "sigma_hz ", "baseline_hz "):
        assert key in error[0], error[0]
    assert any("inputs: OK -> STALE: no input" in ln for ln in lines), text
    assert not any("mode_1: ERROR -> " in ln for ln in lines), text
