"""A fault in one wheelset's node stays in that wheelset (issue 20, hostile 1): ``wheelset-monitor
run`` with a poisoned baseline in one axle's parameters starts the others, and the failed node
reports ERROR with the reason; a fault in a node's callback at runtime stops that node only.
The real command line, over Fast DDS."""

from __future__ import annotations

import json
import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from helpers import RUN_NS, compensated_baseline, spin_until, wheelset_monitor_cmd

pytest.importorskip("rclpy")
ERROR = b"\x02"


def _poisoned_baseline(tmp_path: Path) -> Path:
    doc = json.loads(compensated_baseline(tmp_path).read_text())
    doc["quantities"]["mode_1"]["dof"] = [1]  # one non-numeric field
    bad = tmp_path / "poisoned.json"
    bad.write_text(json.dumps(doc))
    return bad


def test_a_poisoned_baseline_stops_only_its_wheelset(ros_context: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    a, b = f"{RUN_NS}_fa", f"{RUN_NS}_fb"
    params = tmp_path / "a.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    monitor:\n      baseline_report: {_poisoned_baseline(tmp_path)}\n"
        "    diagnostics_period_s: 0.5\n"
    )
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [*wheelset_monitor_cmd(), "run", "--namespace", a, "--namespace", b,
           "--params", f"{a}={params}"]  # fmt: skip
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    peer = Node("fault_peer", context=ros_context)
    seen: dict[str, Any] = {}

    def keep(msg: DiagnosticArray) -> None:
        seen.update({s.name: s for s in msg.status})

    peer.create_subscription(DiagnosticArray, "/diagnostics", keep, 50)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)
    want = [f"{a}/frf_monitor: mode_1", f"{a}/deflection: inputs", f"{b}/frf_monitor: inputs",
            f"{b}/deflection: inputs"]  # fmt: skip
    try:
        ok = spin_until(ex, lambda: all(n in seen for n in want) or proc.poll() is not None, 120)
        assert proc.poll() is None, proc.communicate(timeout=10)[1]
        assert ok, sorted(seen)
        fault = seen[f"{a}/frf_monitor: mode_1"]
        assert fault.level == ERROR
        assert fault.message.startswith("fault: "), fault.message
        assert "baseline" in fault.message, fault.message
        assert not seen[f"{b}/frf_monitor: inputs"].message.startswith("fault")
        assert not seen[f"{a}/deflection: inputs"].message.startswith("fault")
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        err = proc.communicate(timeout=60)[1]
        ex.shutdown()
        peer.destroy_node()
    assert proc.returncode == 0, err
    assert "Traceback" not in err, err


def test_a_fault_in_a_callback_stops_only_that_node(ros_context: Any) -> None:
    """In-process, as ``run`` spins (its executor loop, real nodes over Fast DDS): a bug in one
    wheelset's FRF monitor callback (injected) replaces that node by a stand-in reporting
    ERROR with the reason; the other wheelsets' nodes keep publishing."""
    import threading

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelset_monitor.ros import run as run_mod
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    a, b = f"{RUN_NS}_ca", f"{RUN_NS}_cb"
    seen: dict[str, Any] = {}
    peer = Node("fault_peer2", context=ros_context)

    def keep(msg: DiagnosticArray) -> None:
        seen.update({s.name: s for s in msg.status})

    peer.create_subscription(DiagnosticArray, "/diagnostics", keep, 50)
    real = FrfMonitorNode._publish_diagnostics

    def broken(self: FrfMonitorNode) -> None:  # the injected bug: in /a's node only
        if self.get_namespace() == a:
            raise ZeroDivisionError("a bug")
        real(self)

    plan = [(ns, ["--ros-args", "-p", "diagnostics_period_s:=0.2"]) for ns in (a, b)]
    result: list[int] = []
    FrfMonitorNode._publish_diagnostics = broken  # type: ignore[method-assign]
    thread = threading.Thread(
        target=lambda: result.append(run_mod._spin_all(plan, lambda: None)), daemon=True
    )
    thread.start()
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)
    try:

        def told() -> bool:
            fa = seen.get(f"{a}/frf_monitor: mode_1")
            return (
                fa is not None and fa.message.startswith("fault: ZeroDivisionError: a bug")
                and f"{b}/frf_monitor: inputs" in seen and f"{a}/deflection: inputs" in seen
            )  # fmt: skip

        assert spin_until(ex, told, 60.0), sorted(seen)
        assert seen[f"{a}/frf_monitor: mode_1"].level == ERROR
        seen.clear()
        assert spin_until(ex, lambda: f"{b}/frf_monitor: inputs" in seen, 10.0)  # runs on
        assert thread.is_alive()
    finally:
        rclpy.try_shutdown()  # the default context run spins on: its loop ends
        thread.join(30)
        FrfMonitorNode._publish_diagnostics = real  # type: ignore[method-assign]
        ex.shutdown()
        peer.destroy_node()
    assert result == [0]
