"""monitor.state_file in a hostile place (issue 20): two monitors on one state file (the second
is refused, naming the lock; a process and a node in the same process alike) and a state file
that cannot be written (a read-only place: ``inputs`` is WARN with the reason, never OK). Real
rclpy nodes over Fast DDS, and a real node process."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from helpers import RUN_NS, FrfNodeHarness, assert_clean_error, status_values

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

WARN = 1


def _node_process(state: Path, ns: str) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [exe, "--ros-args", "-r", f"__ns:={ns}", "-p", f"monitor.state_file:={state}"]
    return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=90, check=False)


def test_a_second_monitor_on_one_state_file_is_refused(ros_context: Any, tmp_path: Path) -> None:
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    state = tmp_path / "frf_state.npz"
    h = FrfNodeHarness(ros_context, {"monitor.state_file": str(state)}, f"{RUN_NS}_lock_a")
    try:
        with pytest.raises(ParameterError, match="is in use by another monitor"):
            FrfMonitorNode(
                context=ros_context,
                namespace=f"{RUN_NS}_lock_b",
                parameter_overrides=[Parameter("monitor.state_file", value=str(state))],
            )
        proc = _node_process(state, f"{RUN_NS}_lock_c")
        line = assert_clean_error(proc, str(state), "in use by another monitor")
        assert str(os.getpid()) in line  # the process that holds it
    finally:
        h.close()
    # Released with the node: the next monitor takes the file (and resumes it).
    h = FrfNodeHarness(ros_context, {"monitor.state_file": str(state)}, f"{RUN_NS}_lock_d")
    h.close()


def _read_only_state(tmp_path: Path) -> Path:
    if os.geteuid() != 0:
        d = tmp_path / "ro"
        d.mkdir()
        d.chmod(0o555)
        return d / "frf_state.npz"
    return Path("/sys/wheelset_monitor_frf_state.npz")  # sysfs: no new files, even for root


def test_inputs_is_not_ok_when_the_state_file_cannot_be_kept(
    ros_context: Any, tmp_path: Path
) -> None:
    state = _read_only_state(tmp_path)
    overrides = {
        "monitor.state_file": str(state),
        "monitor.state_period_s": 0.5,
        "diagnostics_period_s": 0.2,
    }
    h = FrfNodeHarness(ros_context, overrides, f"{RUN_NS}_ro")
    try:
        run = simulate(
            AssumedModesModel(WheelsetParams()),
            SimulationSpec(duration_s=6.0, seed=5),
            kinematics=False,
        )
        h.publish_run(run)
        st = h.wait_status("inputs", lambda s: status_values(s).get("state_file", "ok") != "ok")
        assert st.level == bytes([WARN]), (st.level, st.message)
        assert str(state) in st.message
        assert str(state) in status_values(st)["state_file"]
    finally:
        h.close()
