"""``wheelset-monitor play`` options by value: --rate pacing, --clock-period, --depth, --burst,
--max-msg-rate, and a per-sample mcap bag played."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from helpers import REPO, run_cli, spin_until, wheelset_monitor_cmd

from wheelset_monitor.bag.io import BagReader

FORCE = "/contact_force/batch"


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """2 s, batches of 100 samples: 20 force messages 0.05 s apart."""
    path = tmp_path_factory.mktemp("play") / "bag"
    proc = run_cli("synth", "-o", path, "--duration", 2, "--batch-size", 100)
    assert proc.returncode == 0, proc.stderr
    return path


def _play(ctx: Any, bag: Path, *args: str, clock: bool = True) -> dict[str, Any]:
    """Play ``bag`` (forces only) to a listener; receipt times and the publisher's QoS."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos

    with BagReader(bag) as reader:
        stamps = [t for _, t, _ in reader.messages([FORCE])]
    node = Node("play_options_listener", context=ctx)
    got: list[tuple[float, Any]] = []
    ticks: list[int] = []
    node.create_subscription(
        Float64MultiArray, FORCE, lambda m: got.append((time.monotonic(), m)), signal_qos()
    )
    node.create_subscription(
        Clock,
        "/clock",
        lambda c: ticks.append(cast(Any, c).clock.sec * 10**9 + cast(Any, c).clock.nanosec),
        1000,
    )
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    cmd = [*wheelset_monitor_cmd(), "play", str(bag), "--topic", FORCE, "--tail", "0"]
    cmd += ["--wait", "30", "--linger", "2", "--subscribers", "/clock=1", *args]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    qos: list[Any] = []
    try:

        def publisher_seen() -> bool:
            info = node.get_publishers_info_by_topic(FORCE)
            if info and not qos:
                qos.append(info[0].qos_profile)
            return bool(qos)

        assert spin_until(ex, publisher_seen, 60.0)
        done = spin_until(ex, lambda: proc.poll() is not None and len(got) >= len(stamps), 90.0)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert done, (len(got), len(stamps), err)
    assert proc.returncode == 0, err
    assert len(got) == len(stamps)
    return {
        "recv": np.array([t for t, _ in got]),
        "stamps": np.array(stamps),
        "ticks": np.array(ticks),
        "qos": qos[0],
    }


def test_rate_paces_and_clock_period_spaces_the_ticks(ros_context: Any, bag: Path) -> None:
    r = _play(ros_context, bag, "--rate", "2", "--clock-period", "0.05", "--depth", "50")
    bag_span = (r["stamps"][-1] - r["stamps"][0]) * 1e-9  # 0.95 s
    wall = r["recv"][-1] - r["recv"][0]
    # Twice real time: 0.475 s of wall; never faster (messages are not sent before they are
    # due), and at most 1 s late in all under load.
    assert 0.95 * bag_span / 2 <= wall <= bag_span / 2 + 1.0, wall
    # /clock: every 0.05 s of bag time while waiting for the next message (here, the message
    # spacing: never a longer gap).
    d = np.diff(r["ticks"])
    assert np.all(d >= 0)
    assert d.max() <= 50_000_000
    assert np.median(d[d > 0]) == 50_000_000
    with BagReader(bag) as reader:
        assert r["ticks"][0] == reader.start_ns  # play waited for this /clock subscriber
    assert r["qos"].reliability == 1  # RELIABLE (the history depth is not in the graph)


def test_default_clock_period_and_faster_rate(ros_context: Any, bag: Path) -> None:
    r = _play(ros_context, bag, "--rate", "5")
    bag_span = (r["stamps"][-1] - r["stamps"][0]) * 1e-9
    wall = r["recv"][-1] - r["recv"][0]
    assert 0.95 * bag_span / 5 <= wall <= bag_span / 5 + 1.0, wall
    d = np.diff(r["ticks"])
    # Every 10 ms of bag time; when play runs late (a loaded machine) it skips the ticks it
    # is late for, but never more than to the next message (50 ms of bag time apart). At 5x a
    # tick is due every 2 ms of wall time: a CI run skipped so many that the median gap was
    # 15 ms, so the period is asserted as the smallest gap (ticks on time at least once).
    assert d[d > 0].min() == 10_000_000
    assert d.max() <= 50_000_000


def test_burst_and_max_msg_rate(ros_context: Any, bag: Path) -> None:
    # As fast as delivery allows, capped at 20 msg/s in bursts of 5: the messages come in
    # bursts of 5, 0.25 s apart (the cap is kept at each burst's end).
    r = _play(ros_context, bag, "--max-rate", "--burst", "5", "--max-msg-rate", "20")
    n = r["recv"].size
    gaps = np.diff(r["recv"])
    between = gaps[4::5]  # after messages 5, 10, ...
    within = np.delete(gaps, np.arange(4, gaps.size, 5))
    assert between.size == n // 5 - 1
    assert between.min() > within.max(), (between, within.max())
    assert r["recv"][-1] - r["recv"][0] >= 0.95 * 0.25 * (n // 5 - 1)


def test_depth_and_burst_are_checked(bag: Path) -> None:
    for opt in ("--depth", "--burst"):
        proc = run_cli("play", bag, opt, "0", "--wait", "0")
        assert proc.returncode == 1, proc.stderr
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1, proc.stderr
        assert lines[0] == "error: --depth/--burst: must be >= 1, got " + (
            "0/200" if opt == "--depth" else "10000/0"
        )


def test_per_sample_mcap_is_played(ros_context: Any, tmp_path: Path) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelset_monitor.ros.common import signal_qos

    path = tmp_path / "bag"
    proc = run_cli(
        "synth", "-o", path, "--duration", 0.1, "--format", "per-sample", "--storage", "mcap"
    )
    assert proc.returncode == 0, proc.stderr
    with BagReader(path) as reader:
        want = [m.wrench.force.z for _, _, m in reader.messages(["/contact_force/right"])]
    node = Node("mcap_listener", context=ros_context)
    got: list[float] = []
    node.create_subscription(
        WrenchStamped,
        "/contact_force/right",
        lambda m: got.append(cast(Any, m).wrench.force.z),
        signal_qos(),
    )
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    play = subprocess.Popen(
        [*wheelset_monitor_cmd(), "play", str(path), "--max-rate", "--tail", "0", "--wait", "30",
         "--topic", "/contact_force/right"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    try:
        done = spin_until(ex, lambda: play.poll() is not None and len(got) >= len(want), 90.0)
        _, err = play.communicate(timeout=30)
    finally:
        if play.poll() is None:
            play.kill()
            play.wait()
        node.destroy_node()
    assert done, (len(got), len(want), err)
    assert play.returncode == 0, err
    assert len(want) == 200
    assert got == want
