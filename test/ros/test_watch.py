"""``wheelset-monitor watch [NAMESPACE]`` against a real FRF monitor node (issue 9, item 6)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import RUN_NS, assert_clean_error, run_cli

from wheelset_monitor.ros.watch import Row, format_table

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def node() -> Iterator[str]:
    """A real frf_monitor_node in its own namespace (publishing STALE "no input")."""
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    ns = f"{RUN_NS}_watch"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = ["--ros-args", "-r", f"__ns:={ns}", "-p", "diagnostics_period_s:=0.5"]
    proc = subprocess.Popen(
        [exe, *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        yield ns
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_watch_shows_the_nodes_statuses(node: str) -> None:
    proc = run_cli("watch", node, "--count", "2", "--timeout", "90")
    assert proc.returncode == 0, proc.stderr
    tables = [t for t in proc.stdout.split("\n\n") if t.strip()]
    assert len(tables) == 2, proc.stdout
    last = tables[-1].splitlines()
    assert last[0].startswith(f"{node}  /diagnostics")
    assert last[1].split()[:8] == [
        "status",
        "level",
        "freq",
        "Hz",
        "base",
        "Hz",
        "shift",
        "%",
    ]
    rows = {ln.split()[0] + " " + ln.split()[1]: ln for ln in last[3:]}
    assert set(rows) == {f"{node}/frf_monitor: {s}" for s in ("inputs", "mode_1", "mode_2")}
    for name, line in rows.items():
        assert line.split()[2] == "STALE", line  # no input yet: never OK
        if name.endswith("mode_1"):
            assert "89.5338" in line  # the baseline column
            assert "stale: no input" in line  # the reason


def test_watch_another_namespace_times_out_with_one_line(node: str) -> None:
    proc = run_cli("watch", f"{node}_nobody", "--once", "--timeout", "3")
    assert_clean_error(proc, f"{node}_nobody", "no /diagnostics", "3 s")


def test_format_table_levels_numbers_reasons() -> None:
    rows = {
        "/a/frf_monitor: mode_1": Row(
            "/a/frf_monitor: mode_1",
            2,
            "shift -1.02 % (z -9.1)",
            {"frequency_hz": "88.62", "shift_percent": "-1.02", "method": "frf", "verdict": "yes"},
        ),
        "/a/frf_monitor: mode_2": Row("/a/frf_monitor: mode_2", 3, "waiting", {}),
    }
    text = format_table(rows).splitlines()
    assert text[2].split() == [
        "/a/frf_monitor:",
        "mode_1",
        "ERROR",
        "88.6200",
        "-1.0200",
        "frf",
        "yes",
        "shift",
        "-1.02",
        "%",
        "(z",
        "-9.1)",
    ]
    assert text[3].split()[2:] == ["STALE", "waiting"]


def test_watch_without_rclpy_is_one_error_line() -> None:
    code = textwrap.dedent(
        """
        import importlib.abc, sys
        class NoRos(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("rclpy", "diagnostic_msgs"):
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None
        sys.meta_path.insert(0, NoRos())
        from wheelset_monitor.cli.main import main
        sys.exit(main(["watch", "--once"]))
        """
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert_clean_error(proc, "watch needs the module 'rclpy'")
