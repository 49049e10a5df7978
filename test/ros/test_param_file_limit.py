"""An absurd parameter file is refused before rcl parses it (issue 20, hostile 10).

rcl's parser is quadratic in the names and runs inside rclpy.init, which no signal
interrupts: a 300,000-name file kept a node starting for over 12 minutes, deaf to SIGTERM
and SIGINT. The real console scripts must refuse it at once, with one ``error:`` line naming
the file and the limit (docs/robustness.md). Bounded by the subprocess timeout, no sleeps.
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from helpers import assert_clean_error, console_script, run_cli

from wheelset_monitor.config.params import MAX_FILE_BYTES, MAX_FILE_NAMES

#: Well above the half-second the refusal takes, far below what rcl needed (minutes).
BOUND_S = 30.0


def _big_file(tmp_path: Path) -> Path:
    """300,000 names under ``/**`` (12 MB): qos overrides, which the node does not refuse."""
    p = tmp_path / "huge.yaml"
    lines = ["/**:", "  ros__parameters:"]
    lines += [f"    qos_overrides./t{i}.publisher.depth: 5" for i in range(300_000)]
    p.write_text("\n".join(lines) + "\n")
    return p


def _many_names(tmp_path: Path) -> Path:
    """20,000 names in flow style, 300 kB: under the byte limit, over the names limit."""
    p = tmp_path / "many.yaml"
    names = ", ".join(f"qos_overrides./t{i}.publisher.depth: 5" for i in range(20_000))
    p.write_text("/**: {ros__parameters: {" + names + "}}\n")
    assert p.stat().st_size < MAX_FILE_BYTES
    return p


def _node(path: Path) -> tuple[subprocess.CompletedProcess[str], float]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [*console_script("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node")]
    t0 = time.monotonic()
    proc = subprocess.run(
        [*cmd, "--ros-args", "--params-file", str(path)],
        capture_output=True, text=True, timeout=BOUND_S, env=env, check=False,
    )  # fmt: skip
    return proc, time.monotonic() - t0


@pytest.mark.parametrize(
    ("make", "limit"), [(_big_file, MAX_FILE_BYTES), (_many_names, MAX_FILE_NAMES)]
)
def test_node_refuses_an_absurd_parameter_file_at_once(
    make: Callable[[Path], Path], limit: int, tmp_path: Path
) -> None:
    path = make(tmp_path)
    proc, took = _node(path)
    line = assert_clean_error(proc, str(path), str(limit))
    assert "start-up" in line, line
    assert took < BOUND_S


def test_run_refuses_an_absurd_parameter_file_at_once(tmp_path: Path) -> None:
    path = _big_file(tmp_path)
    proc = run_cli("run", "--namespace", "/ax1", "--params", f"/ax1={path}", timeout=BOUND_S)
    assert_clean_error(proc, str(path), str(MAX_FILE_BYTES))


def test_a_complete_file_is_far_below_the_limits() -> None:
    shipped = Path(__file__).parents[2] / "wheelset_monitor" / "config" / "wheelset_060ea.yaml"
    text = shipped.read_bytes()
    assert len(text) * 50 < MAX_FILE_BYTES
    assert text.count(b":") * 50 < MAX_FILE_NAMES
