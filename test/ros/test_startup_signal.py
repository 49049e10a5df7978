"""A SIGINT or SIGTERM that comes while a node process is still starting stops it as it stops a
running one: exit status 0, no ``error:`` line, no traceback.

The signal is sent as soon as the process's middleware participant exists (its Fast DDS
shared-memory segment appears in /dev/shm), i.e. while the node is being built: its
parameters, model, publishers and executor are still to come. Without holding the signals
during start-up, rclpy's handler shut the context down under a publisher being created
("error: cannot create the node ... context is invalid", exit 1) or under the executor being
built (a traceback from its half-built ``__del__``), both seen in CI.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from helpers import RUN_NS, console_script

SHM = Path("/dev/shm")


def _segments() -> set[str]:
    try:
        return {p.name for p in SHM.iterdir() if p.name.startswith("fastrtps_")}
    except OSError:
        return set()


def _signal_while_starting(cmd: list[str], sig: int) -> subprocess.CompletedProcess[str]:
    before = _segments()
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        # Poll (bounded) for the participant's segment; then the signal, at once.
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            if _segments() - before:
                break
            time.sleep(0.0005)  # a poll interval, not a wait for the outcome
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@pytest.mark.parametrize(
    ("script", "module", "sig"),
    [
        ("deflection_node", "wheelset_monitor.ros.deflection_node", signal.SIGINT),
        ("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node", signal.SIGINT),
        ("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node", signal.SIGTERM),
    ],
    ids=["deflection-SIGINT", "frf-SIGINT", "frf-SIGTERM"],
)
def test_signal_during_start_up_is_a_clean_stop(script: str, module: str, sig: int) -> None:
    if not SHM.is_dir():
        pytest.fail("/dev/shm is missing: the test needs Fast DDS's shared-memory segments")
    cmd = [*console_script(script, module), "--ros-args", "-r", f"__ns:={RUN_NS}/startup"]
    for _ in range(3):  # three starts: the signal lands at slightly different stages
        proc = _signal_while_starting(cmd, sig)
        assert proc.returncode == 0, proc.stderr
        assert "Traceback" not in proc.stderr, proc.stderr
        assert "error:" not in proc.stderr, proc.stderr


def test_run_stops_cleanly_when_signalled_while_starting() -> None:
    cmd = [
        *console_script("wheelset-monitor", "wheelset_monitor"),
        "run",
        "--namespace",
        f"{RUN_NS}/startup_a",
        "--namespace",
        f"{RUN_NS}/startup_b",
    ]
    proc = _signal_while_starting(cmd, signal.SIGINT)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert "error:" not in proc.stderr, proc.stderr
