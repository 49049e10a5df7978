"""``wheelset-monitor play``: a bag's messages on live topics, with /clock, nothing lost."""

from __future__ import annotations

import itertools
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import REPO, assert_clean_error, run_cli, spin_until, wheelset_monitor_cmd

from wheelset_monitor.bag.io import BagReader


def _start_play(*args: str | Path) -> subprocess.Popen[str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.Popen(
        [*wheelset_monitor_cmd(), "play", "--tail", "0", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )


def _subscribe(ctx: Any, topics: dict[str, Any]) -> tuple[Any, Any, dict[str, list[Any]]]:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelset_monitor.ros.common import signal_qos

    node = Node("play_listener", context=ctx)
    got: dict[str, list[Any]] = {t: [] for t in topics}
    for topic, cls in topics.items():
        node.create_subscription(cls, topic, got[topic].append, signal_qos())
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    return node, ex, got


@pytest.mark.parametrize(("fmt", "storage"), [("batch", "mcap"), ("per-sample", "sqlite3")])
def test_play_publishes_every_message_with_clock(
    ros_context: Any, tmp_path: Path, fmt: str, storage: str
) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / "bag"
    duration = 2.0 if fmt == "batch" else 0.25
    synth = run_cli(
        "synth", "-o", bag, "--duration", duration, "--format", fmt, "--storage", storage
    )
    assert synth.returncode == 0, synth.stderr
    if fmt == "batch":
        topic, cls = "/axle_7/contact_force/batch", Float64MultiArray
    else:
        topic, cls = "/axle_7/contact_force/left", WrenchStamped
    node, ex, got = _subscribe(ros_context, {topic: cls, "/clock": Clock})
    with BagReader(bag) as reader:
        src = "/contact_force/batch" if fmt == "batch" else "/contact_force/left"
        expected = [reader_msg for _, _, reader_msg in reader.messages([src])]
        start_ns, end_ns = reader.start_ns, reader.end_ns
    proc = _start_play(
        bag, "--rate", "0", "--namespace", "axle_7", "--topic", src, "--wait", "20",
        "--subscribers", "/clock=1",
    )  # fmt: skip

    def clock_ns(c: Any) -> int:
        return int(c.clock.sec) * 10**9 + int(c.clock.nanosec)

    try:
        done = spin_until(
            ex,
            lambda: (
                proc.poll() is not None
                and len(got[topic]) >= len(expected)
                and bool(got["/clock"])
                and clock_ns(got["/clock"][-1]) >= end_ns - 1
            ),
            timeout_s=60.0,
        )
        _out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert done, (len(got[topic]), len(expected), err)
    assert proc.returncode == 0, err
    assert len(got[topic]) == len(expected)
    if fmt == "batch":
        for a, b in zip(got[topic], expected, strict=True):
            np.testing.assert_array_equal(np.asarray(a.data), b.data)
    else:
        z = [m.wrench.force.z for m in got[topic]]
        assert z == [m.wrench.force.z for m in expected]
    clock = [clock_ns(c) for c in got["/clock"]]
    # play waited until this listener's /clock subscription was matched: the first tick is the
    # bag's start, and every tick is there (no loss on a reliable topic).
    assert clock[0] == start_ns
    assert all(b >= a for a, b in itertools.pairwise(clock))
    assert clock[-1] >= end_ns - 1  # the bag's end: its last message + 1 ns


def test_play_topic_selection_and_rename(ros_context: Any, tmp_path: Path) -> None:
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / "bag"
    assert run_cli("synth", "-o", bag, "--duration", 1).returncode == 0
    node, ex, got = _subscribe(
        ros_context, {"/renamed": Float64MultiArray, "/acceleration/batch": Float64MultiArray}
    )
    proc = _start_play(
        bag,
        "--max-rate",
        "--topic",
        "/contact_force/batch=/renamed",
        "--wait",
        "20",
        "--linger",
        "3",
    )
    try:
        assert spin_until(ex, lambda: proc.poll() is not None and len(got["/renamed"]) >= 10, 60)
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert len(got["/renamed"]) == 10  # 2000 samples in batches of 200
    assert got["/acceleration/batch"] == []  # not selected


def test_play_bad_input(tmp_path: Path) -> None:
    assert_clean_error(run_cli("play", tmp_path / "missing"), "missing", "no such file")
    bag = tmp_path / "bag"
    assert run_cli("synth", "-o", bag, "--duration", 0.5).returncode == 0
    assert_clean_error(
        run_cli("play", bag, "--topic", "/nope", "--wait", "0"), "/nope", "/contact_force/batch"
    )


def test_play_loop_until_interrupted(ros_context: Any, tmp_path: Path) -> None:
    import signal

    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / "bag"
    assert run_cli("synth", "-o", bag, "--duration", 0.5).returncode == 0  # 3 batches per topic
    node, ex, got = _subscribe(
        ros_context, {"/contact_force/batch": Float64MultiArray, "/clock": Clock}
    )
    proc = _start_play(
        bag, "--loop", "--max-rate", "--topic", "/contact_force/batch", "--wait", "10",
        "--subscribers", "/clock=1",
    )  # fmt: skip

    def restarted() -> bool:
        # The condition asserted below: a later /clock tick earlier than the one before (the
        # clock went back to the bag's start), after at least two loops of data.
        clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in got["/clock"]]
        return len(got["/contact_force/batch"]) >= 6 and any(
            b < a for a, b in itertools.pairwise(clock)
        )

    try:
        looped = spin_until(ex, restarted, 60)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        node.destroy_node()
    assert looped
    assert proc.returncode == 0, err
    assert "interrupted" in err
    assert "Traceback" not in err
    clock = [c.clock.sec * 10**9 + c.clock.nanosec for c in got["/clock"]]
    assert any(b < a for a, b in itertools.pairwise(clock))  # the clock restarts each loop


def test_play_subscribers_spec_errors(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    assert run_cli("synth", "-o", bag, "--duration", 1).returncode == 0
    for spec, named in (("/contact_force/batch=x", "TOPIC=N"), ("/nope=2", "/nope")):
        proc = run_cli("play", bag, "--subscribers", spec, "--wait", "0")
        assert proc.returncode == 1, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1, proc.stderr
        assert lines[0].startswith("error: --subscribers"), proc.stderr
        assert named in lines[0]
