"""``wheelset-monitor run``: two wheelsets' deflection and FRF monitor nodes in one process over
Fast DDS; each namespace's nodes answer their own input; SIGINT / SIGTERM stop all (exit 0)."""

from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import deliver_probe, spin_until, wheelset_monitor_cmd

pytest.importorskip("rclpy")


def _start(tmp_path: Path, *args: str) -> subprocess.Popen[str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [*wheelset_monitor_cmd(), "run", *args]
    return subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_two_wheelsets_in_one_process(ros_context: Any, tmp_path: Path, sig: int) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.config.params import default_config_path
    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

    cfg = str(default_config_path())
    proc = _start(
        tmp_path, "--namespace", "/axle_1", "--namespace", "axle_2",
        "--params", f"/axle_1={cfg}", "--wheelset-id", "/axle_2=W-2",
    )  # fmt: skip
    peer = rclpy.create_node("run_peer", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    qos = signal_qos(100)
    got: dict[str, list[Any]] = {"/axle_1": [], "/axle_2": []}
    pubs = {}
    for ns, box in got.items():
        pubs[ns] = peer.create_publisher(Float64MultiArray, f"{ns}/contact_force/batch", qos)
        peer.create_subscription(Float64MultiArray, f"{ns}/deflection/batch", box.append, qos)
    try:
        expected = {
            (ns, n) for ns in got for n in ("deflection", "frf_monitor")
        }  # fmt: skip

        def all_nodes() -> bool:
            have = {(ns, n) for n, ns in peer.get_node_names_and_namespaces()}
            return expected <= have and all(p.get_subscription_count() > 0 for p in pubs.values())

        assert spin_until(executor, all_nodes, 120.0), proc.poll()

        def send(t: np.ndarray) -> None:
            for k, pub in enumerate(pubs.values()):
                msg = Float64MultiArray()
                fill_batch_layout(msg, t.size, "t,left,right")
                q = np.full(t.size, 1.0e5 * (k + 1))
                msg.data = batch_data(t, q, q).tolist()
                pub.publish(msg)

        def rows(ns: str) -> int:  # output rows of the data proper (the probes are before 10 s)
            return sum(
                int(np.count_nonzero(np.asarray(m.data).reshape(-1, 19)[:, 0] >= 10.0))
                for m in got[ns]
            )

        # One-row probes at t = 0, 0.5 ms, ... until both axles answered one; the data at 10 s.
        deliver_probe(
            executor,
            lambda k: send(np.array([k * 0.0005])),
            lambda: all(len(b) > 0 for b in got.values()),
        )
        send(10.0 + np.arange(200) / 2000.0)
        assert spin_until(
            executor, lambda: rows("/axle_1") >= 200 and rows("/axle_2") >= 200, 60.0
        )
    finally:
        proc.send_signal(sig)
        err = proc.communicate(timeout=60)[1]
        executor.shutdown()
        peer.destroy_node()
    assert proc.returncode == 0, err
    assert rows("/axle_1") == 200
    assert rows("/axle_2") == 200
    # Each namespace's own nodes answered: the static loads differ by a factor of 2.
    d1 = np.asarray(got["/axle_1"][-1].data).reshape(-1, 19)[-1, 1]
    d2 = np.asarray(got["/axle_2"][-1].data).reshape(-1, 19)[-1, 1]
    assert d2 == pytest.approx(2.0 * d1, rel=0.05)
    for ns, wheelset in (("/axle_1", "060EA-axle-1"), ("/axle_2", "W-2")):
        for node in ("deflection", "frf_monitor"):
            assert f"[{ns[1:]}.{node}]: started: namespace {ns}, wheelset {wheelset}" in err, err
    assert "Traceback" not in err, err


def test_bad_arguments_are_one_error_line(tmp_path: Path) -> None:
    for args, needle in (
        (["--namespace", "/a", "--params", "/b=x.yaml"], "namespace /b is not one of"),
        (["--namespace", "/a", "--params", f"/a={tmp_path / 'none.yaml'}"], "no such file"),
        (["--namespace", "/a", "--namespace", "a"], "given twice"),
    ):
        proc = _start(tmp_path, *args)
        err = proc.communicate(timeout=120)[1]
        assert proc.returncode == 1, err
        lines = err.strip().splitlines()
        assert len(lines) == 1, err
        assert lines[0].startswith("error: "), err
        assert needle in lines[0], err
