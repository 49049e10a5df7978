"""The node console scripts on a machine without ROS 2 (a plain ``pip install .``): one
``error:`` line naming the ``[ros]`` extra, exit 1, no traceback, also for ``--help``.

The real installed scripts run in a subprocess whose ``sitecustomize`` makes every import of
rclpy and the ROS message packages fail as they fail where ROS is not installed.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from helpers import REPO, assert_clean_error, console_script

BLOCKER = """
import importlib.abc, sys
ROS = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
       "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs", "ament_index_python"}
class NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ROS:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None
sys.meta_path.insert(0, NoRos())
"""


@pytest.mark.parametrize("script", ["deflection_node", "frf_monitor_node"])
@pytest.mark.parametrize("args", [[], ["--help"], ["--ros-args", "-p", "x:=1"]])
def test_node_script_without_ros_is_one_error_line(
    script: str, args: list[str], tmp_path: Path
) -> None:
    (tmp_path / "sitecustomize.py").write_text(BLOCKER, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join((str(tmp_path), str(REPO))))
    proc = subprocess.run(
        [*console_script(script, f"wheelset_monitor.ros.{script}"), *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        check=False,
    )
    assert_clean_error(proc, script, "needs ROS 2", "wheelset_monitor[ros]")
    assert proc.stdout == ""
