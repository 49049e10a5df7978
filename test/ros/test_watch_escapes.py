"""``wheelset-monitor watch`` does not pass terminal escapes from the wire (issue 20): a node
on the domain publishes a status whose name, message and KeyValues hold ESC sequences (clear
screen, retitle the terminal), BEL, CR and a C1 CSI; the real ``watch`` prints them as visible
``\\xNN`` text. Real rclpy publisher over Fast DDS, real command line."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Any

from helpers import RUN_NS, wheelset_monitor_cmd

REPO = Path(__file__).resolve().parents[2]
HOSTILE = "\x1b[2J\x1b]0;owned\x07 ok\rFAKE OK\x9b31m"


def test_watch_prints_control_characters_as_text(ros_context: Any) -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ns = f"{RUN_NS}_esc"
    # named as the statuses it publishes: watch waits for every /diagnostics publisher it sees
    node = Node("frf_monitor", context=ros_context, namespace=ns)
    pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    env = dict(os.environ, PYTHONPATH=str(REPO), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    watch = subprocess.Popen(
        [*wheelset_monitor_cmd(), "watch", ns, "--once", "--timeout", "60"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90.0
        while watch.poll() is None and time.monotonic() < deadline:
            st = DiagnosticStatus(
                name=f"{ns}/frf_monitor: mode_1\x1b[8m", message=HOSTILE, level=DiagnosticStatus.OK
            )
            st.values = [KeyValue(key="method", value="frf\x1b[5m")]
            pub.publish(DiagnosticArray(status=[st]))
            ex.spin_once(timeout_sec=0.1)
        out, err = watch.communicate(timeout=30)
    finally:
        if watch.poll() is None:
            watch.kill()
        ex.shutdown()
        node.destroy_node()
    text = out.decode("utf-8")
    assert watch.returncode == 0, err
    for c in ("\x1b", "\x07", "\r", "\x9b"):
        assert c not in text, repr(text)
    assert "\\x1b[2J\\x1b]0;owned\\x07 ok\\x0dFAKE OK\\x9b31m" in text, text
    assert f"{ns}/frf_monitor: mode_1\\x1b[8m" in text
    assert "frf\\x1b[5m" in text
