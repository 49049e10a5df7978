"""Helpers shared by the tests: spinning until a condition, the real console scripts, bags."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parent.parent
REAL_BAGS = REPO.parent / "shared" / "real-bags"


def console_script(name: str, module: str) -> list[str]:
    """Command of an installed console script (PATH, the venv's bin/ or ament's lib/<pkg>/).

    Falls back to ``python -m module`` (the same ``main``) when the package is not installed,
    e.g. in a source checkout without ``pip install -e .``.
    """
    candidates = [
        shutil.which(name),
        str(Path(sys.executable).parent / name),
        str(Path(sys.prefix) / "lib" / "wheelset_monitor" / name),
    ]
    for c in candidates:
        if c and os.access(c, os.X_OK) and Path(c).is_file():
            return [c]
    return [sys.executable, "-m", module]


def wheelset_monitor_cmd() -> list[str]:
    return console_script("wheelset-monitor", "wheelset_monitor.cli.main")


def run_cli(*args: str | Path, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``wheelset-monitor ARGS`` in a subprocess (repo on PYTHONPATH, loopback DDS)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("MPLBACKEND", "Agg")
    return subprocess.run(
        [*wheelset_monitor_cmd(), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def assert_clean_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 1, one ``error:`` line on stderr naming every needle, no traceback."""
    err = proc.stderr
    assert proc.returncode == 1, (proc.returncode, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def real_bag(tmp_path: Path, name: str) -> Path:
    """A copy (writable: sqlite may want -shm/-wal files) of a bag of shared/real-bags."""
    if not REAL_BAGS.is_dir():
        pytest.skip(f"real rosbag2 bags not found at {REAL_BAGS} (shared/ beside the repo)")
    dst = tmp_path / name
    shutil.copytree(REAL_BAGS / name, dst)
    for p in [dst, *dst.iterdir()]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    return dst


def spin_until(
    executor: Any, condition: Callable[[], bool], timeout_s: float = 10.0, step_s: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout_s`` wall seconds pass."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step_s)
    return True
