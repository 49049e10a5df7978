"""Helpers shared by the tests: spinning until a condition, the real console scripts, bags."""

from __future__ import annotations

import fcntl
import os
import secrets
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

#: The ROS 2 docs' safe domain IDs on Linux (above 101 the ports reach the ephemeral range).
SAFE_DOMAINS = range(102)
_DOMAIN_LOCKS: list[Any] = []

#: A namespace of this test process's own for the node harnesses (instead of a bare /axle_1):
#: two runs that share a domain (a user's fixed ROS_DOMAIN_ID) cannot feed each other's nodes.
RUN_NS = f"/axle_1_{os.getpid()}_{secrets.token_hex(3)}"


def claim_ros_domain(lock_dir: Path | None = None) -> int:
    """``ROS_DOMAIN_ID`` if set (validated), else a free domain in 0-101 held by a file lock.

    The lock (``flock`` on ``<tmp>/wheelset_monitor_ros_domains/<id>.lock``) is held until this
    process exits; the kernel drops it when the process dies, so a crashed run frees its domain.
    Domains are tried from 101 downwards (people who set an ID by hand mostly pick small ones).
    """
    given = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if given:
        if not given.isdigit() or int(given) > 232:
            raise RuntimeError(f"ROS_DOMAIN_ID={given!r}: expected an integer 0-232")
        return int(given)
    lock_dir = lock_dir or Path(os.environ.get("TMPDIR", "/tmp")) / "wheelset_monitor_ros_domains"
    lock_dir.mkdir(parents=True, exist_ok=True)
    for domain in reversed(SAFE_DOMAINS):
        fh = open(lock_dir / f"{domain}.lock", "a+")  # noqa: SIM115 (held for the process)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        _DOMAIN_LOCKS.append(fh)
        return domain
    raise RuntimeError(f"no free ROS domain in 0-101 (all locked in {lock_dir})")


def in_ci() -> bool:
    """True under a CI run (``CI`` set to a true value, as CI services do)."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes", "on")


def missing_fixture(reason: str) -> None:
    """Skip for a developer; under ``CI`` a missing fixture (real bags, colcon) FAILS."""
    if in_ci():
        pytest.fail(f"{reason} (CI is set: a missing fixture is a failure, not a skip)")
    pytest.skip(reason)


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
    if not (REAL_BAGS / name).is_dir():
        missing_fixture(f"real rosbag2 bag {name} not found in {REAL_BAGS} (beside the repo)")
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


def deliver_probe(
    executor: Any,
    send: Callable[[int], None],
    received: Callable[[], bool],
    timeout_s: float = 90.0,
    retry_s: float = 2.0,
) -> int:
    """Send probe ``k`` = 0, 1, ... every ``retry_s`` s (spinning between) until ``received()``.

    Discovery is not symmetric: a publisher can see a subscription in another process before
    that subscription has matched the publisher, and a reliable volatile reader drops what it is
    sent before then. A test that must lose nothing first proves the path with a probe the far
    side reports. Returns the number of probes sent; fails the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    k = 0
    while time.monotonic() < deadline:
        send(k)
        k += 1
        if spin_until(executor, received, min(retry_s, max(deadline - time.monotonic(), 0.0))):
            return k
    raise AssertionError(f"no probe arrived in {timeout_s:.0f} s ({k} sent)")
