"""The test harness itself: ROS domains claimed safely, missing fixtures fail under CI."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from helpers import REPO, RUN_NS, SAFE_DOMAINS, claim_ros_domain

CLAIM = textwrap.dedent(
    """
    import os, sys
    sys.path.insert(0, {test!r})
    os.environ.pop("ROS_DOMAIN_ID", None)
    from helpers import claim_ros_domain
    from pathlib import Path
    print(claim_ros_domain(Path({locks!r})), flush=True)
    sys.stdin.read()  # hold the lock until told to exit
    """
)


def _holder(locks: Path) -> tuple[subprocess.Popen[str], int]:
    code = CLAIM.format(test=str(REPO / "test"), locks=str(locks))
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout is not None
    return proc, int(proc.stdout.readline())


def test_user_domain_is_honoured(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", "14")
    assert claim_ros_domain(tmp_path) == 14
    assert list(tmp_path.iterdir()) == []  # no lock taken for a user's domain
    monkeypatch.setenv("ROS_DOMAIN_ID", "x1")
    with pytest.raises(RuntimeError, match="ROS_DOMAIN_ID='x1'"):
        claim_ros_domain(tmp_path)


def test_this_run_has_a_safe_domain() -> None:
    domain = int(os.environ["ROS_DOMAIN_ID"])  # set by conftest before rclpy
    assert 0 <= domain <= 232
    assert RUN_NS.startswith("/axle_1_")
    assert RUN_NS != "/axle_1"


def test_concurrent_runs_get_distinct_free_domains(tmp_path: Path) -> None:
    a, da = _holder(tmp_path)
    b, db = _holder(tmp_path)
    try:
        assert da != db
        assert {da, db} <= set(SAFE_DOMAINS)
        assert (da, db) == (101, 100)  # from the top of the safe range down
        # A run that ends (or dies: the kernel drops its flock) frees its domain.
        a.kill()
        a.wait()
        c, dc = _holder(tmp_path)
        try:
            assert dc == da
        finally:
            c.kill()
            c.wait()
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
                p.wait()


def test_missing_fixture_fails_under_ci_and_skips_otherwise(tmp_path: Path) -> None:
    probe = tmp_path / "test_probe.py"
    probe.write_text(
        "from helpers import missing_fixture\n\n\n"
        "def test_probe():\n    missing_fixture('no real bags here')\n"
    )
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "test"), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(probe)]
    for ci, rc, word in (("true", 1, "failed"), ("", 0, "skipped")):
        env["CI"] = ci
        proc = subprocess.run(
            cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False
        )
        assert proc.returncode == rc, proc.stdout + proc.stderr
        assert f"1 {word}" in proc.stdout, proc.stdout
        if ci:
            assert "CI is set: a missing fixture is a failure" in proc.stdout
