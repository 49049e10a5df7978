"""monitor.state_file: a kill -9 of the real FRF monitor node neither loses the averages nor
forgets a raised ERROR (issue 9, item 5). Real node processes over Fast DDS, no sleeps."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import RUN_NS, deliver_probe, spin_until
from rclpy.context import Context

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

WS = WheelsetParams()
FN = [float(f) for f in AssumedModesModel(WS).natural_frequencies_hz[:2]]
NS = f"{RUN_NS}_state"
ERROR = 2


def _params(tmp_path: Path, state: Path, wheelset_id: str) -> Path:
    p = tmp_path / f"params_{wheelset_id}.yaml"
    p.write_text(
        "/**:\n  ros__parameters:\n"
        f"    wheelset:\n      id: {wheelset_id}\n"
        f"    monitor:\n      state_file: {state}\n      state_period_s: 0.5\n"
        f"      baseline_hz: [{FN[0] * 1.05}, {FN[1]}]\n      min_averaging_s: 16.0\n"
        "    frf:\n      memory_s: 20.0\n"
        "    diagnostics_period_s: 0.2\n    stale_after_s: 600.0\n"
    )
    return p


def _start(params: Path, log: Path) -> subprocess.Popen[bytes]:
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [exe, "--ros-args", "-r", f"__ns:={NS}", "--params-file", str(params)]
    with open(log, "wb") as fh:
        return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT)


def _levels(state: Path) -> dict[str, int]:
    try:
        with np.load(state, allow_pickle=False) as d:
            return dict(json.loads(str(d["meta"]))["levels"])
    except (OSError, ValueError, KeyError):
        return {}


def test_kill_9_then_resume_keeps_the_error(ros_context: Context, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import level_int, signal_qos

    state = tmp_path / "frf_state.npz"
    params = _params(tmp_path, state, "W9")
    peer = Node("peer", context=ros_context, namespace=NS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)
    diag: list[tuple[float, int, str]] = []  # (stamp, level of mode_1, message)
    rows = [0]  # the node's accepted rows (its inputs status)

    def on_diag(msg: DiagnosticArray) -> None:
        for st in msg.status:
            if st.name == f"{NS}/frf_monitor: inputs":
                kv = {v.key: v.value for v in st.values}
                rows[0] = max(rows[0], int(kv.get("pipeline.rows", "0")))
            if st.name == f"{NS}/frf_monitor: mode_1":
                stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                diag.append((stamp, level_int(st.level), st.message))

    peer.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    qos = signal_qos(20000)
    pub_f = peer.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    pub_a = peer.create_publisher(Float64MultiArray, "acceleration/batch", qos)
    node = _start(params, tmp_path / "node1.log")
    try:
        assert spin_until(
            ex,
            lambda: pub_f.get_subscription_count() > 0 and pub_a.get_subscription_count() > 0,
            90.0,
        ), (tmp_path / "node1.log").read_text()
        run = simulate(
            AssumedModesModel(WS), SimulationSpec(duration_s=20.0, seed=3), kinematics=False
        )

        def send(i: int) -> None:
            s = slice(i, i + 1000)
            for pub, v in ((pub_f, run.forces[s]), (pub_a, run.accelerations[s])):
                msg = Float64MultiArray()
                fill_batch_layout(msg, v.shape[0], "t,left,right")
                msg.data = batch_data(run.t[s], v[:, 0], v[:, 1]).tolist()
                pub.publish(msg)

        # The first batch until the node counts its rows (a resent one is rejected as a repeat).
        deliver_probe(ex, lambda _k: send(0), lambda: rows[0] > 0)
        for i in range(1000, run.t.size, 1000):
            send(i)
            ex.spin_once(timeout_sec=0.0)
        # mode_1 5 % below its baseline: ERROR on /diagnostics, then in the state file.
        assert spin_until(ex, lambda: any(lv == ERROR for _, lv, _ in diag), 120.0), diag[-3:]
        assert spin_until(ex, lambda: _levels(state).get("mode_1") == ERROR, 120.0), _levels(state)
        node.send_signal(signal.SIGKILL)
        node.wait(timeout=30)
        restart = time.time()
        node = _start(params, tmp_path / "node2.log")
        assert spin_until(ex, lambda: any(t >= restart for t, _, _ in diag), 90.0)
        first = next(d for d in diag if d[0] >= restart)
        assert first[1] == ERROR, first  # the first diagnostics after the restart: ERROR
        node.terminate()
        node.wait(timeout=30)
        log = (tmp_path / "node2.log").read_text()
        assert "resumed" in log, log
        assert "not resumed" not in log, log
        # Another wheelset with this state file: says why it does not resume, no ERROR.
        other = _params(tmp_path, state, "OTHER")
        restart = time.time()
        node = _start(other, tmp_path / "node3.log")
        assert spin_until(ex, lambda: any(t >= restart for t, _, _ in diag), 90.0)
        first = next(d for d in diag if d[0] >= restart)
        assert first[1] != ERROR, first
        node.terminate()
        node.wait(timeout=30)
        log = (tmp_path / "node3.log").read_text()
        assert "written for wheelset 'W9', this is 'OTHER'; not resumed" in log, log
    finally:
        if node.poll() is None:
            node.kill()
            node.wait()
        ex.shutdown()
        peer.destroy_node()


@pytest.mark.parametrize("content", [b"", b"garbage" * 100])
def test_unreadable_state_file_is_not_resumed(tmp_path: Path, content: bytes) -> None:
    from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings
    from wheelset_monitor.monitor.state import restore_state, save_state

    s = monitor_settings({})
    mon = build_frf_monitor(s)
    path = tmp_path / "s.npz"
    path.write_bytes(content)
    resumed, text = restore_state(mon, path, s.wheelset.id, s.values)
    assert not resumed
    assert "not resumed" in text
    save_state(mon, path, s.wheelset.id, s.values)  # atomically replaces it
    assert restore_state(build_frf_monitor(s), path, s.wheelset.id, s.values)[0]
    assert [p.name for p in tmp_path.iterdir()] == ["s.npz"]
