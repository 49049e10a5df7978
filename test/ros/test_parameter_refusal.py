"""The ROS paths of an out-of-range parameter: ``-p`` at startup (the real console scripts: exit
1, one ``error:`` line) and a runtime ``set_parameters`` (refused, the reason the same one
error). Both name the refused parameter and its allowed range (the other paths:
test/unit/config/test_parameter_paths.py)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from helpers import RUN_NS, FrfNodeHarness
from rclpy.context import Context


def _node(script: str, ros_args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe, f"console script {script} not installed"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run(
        [exe, "--ros-args", *ros_args], capture_output=True, text=True, timeout=60, env=env,
        cwd=cwd, check=False,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("script", "arg", "line"),
    [
        (
            "frf_monitor_node",
            "monitor.warn_sigma:=0.0",
            "error: parameter monitor.warn_sigma: must be > monitor.hysteresis_sigma (1), got 0.0",
        ),
        (
            "deflection_node",
            "gap_limit_s:=0.00001",
            "error: parameter gap_limit_s: must be > limits.min_interval_s (2e-05), got 1e-05",
        ),
    ],
)
def test_p_at_startup_is_one_error_naming_the_parameter(
    script: str, arg: str, line: str, tmp_path: Path
) -> None:
    proc = _node(script, ["-p", arg], tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    assert [ln for ln in proc.stderr.splitlines() if ln.strip()] == [line]


def test_set_parameters_is_refused_naming_the_parameter(ros_context: Context) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    h = FrfNodeHarness(ros_context)
    try:
        client = h.peer.create_client(SetParameters, f"{RUN_NS}/frf_monitor/set_parameters")
        h.spin(client.service_is_ready)
        msg = Parameter("monitor.warn_sigma", value=0.0).to_parameter_msg()
        fut = client.call_async(SetParameters.Request(parameters=[msg]))
        h.spin(fut.done)
        res = fut.result().results[0]
        assert not res.successful
        assert res.reason == (
            "parameter monitor.warn_sigma: must be > monitor.hysteresis_sigma (1), got 0.0"
        )
        assert h.node.get_parameter("monitor.warn_sigma").value == 4.7
    finally:
        h.close()
