"""Live nodes fed by ``play`` and the offline ``replay`` of the same bag give the same numbers.

The two real node executables run as subprocesses in a namespace unique to the run with
``use_sim_time``; ``wheelset-monitor play`` publishes the bag with /clock; a listener in this
process records ``/diagnostics`` and ``deflection/batch``. Then ``wheelset-monitor replay`` runs
on the same bag, and the mode estimates and deflections are compared.
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from helpers import REPO, RUN_NS, console_script, run_cli, spin_until, wheelset_monitor_cmd

from wheelset_monitor.bag.io import BagReader

DURATION = 36.0
#: Share of the deflection node's output rows this listener must have received (see below).
LISTENED_SHARE = 0.95
SAMPLES = int(DURATION * 2000)
#: A namespace of this run's own: another run's nodes on the same domain (conftest claims a free
#: one unless the user set ROS_DOMAIN_ID, which is honoured) cannot feed these nodes.
NS = RUN_NS
KEYS = ("frequency_hz", "sigma_hz", "damping_ratio", "shift_hz", "shift_percent", "coherence")


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return env


def _start_node(script: str, module: str) -> subprocess.Popen[str]:
    args = [
        *console_script(script, module),
        "--ros-args",
        "-r",
        f"__ns:={NS}",
        "-p",
        "use_sim_time:=true",
        "--params-file",
        str(REPO / "wheelset_monitor" / "config" / "wheelset_060ea.yaml"),
    ]
    return subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env()
    )


def _stop(proc: subprocess.Popen[str]) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    _, err = proc.communicate()
    return err


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


@pytest.fixture
def domain_context() -> Iterator[Any]:
    """A fresh rclpy Context on this run's ROS_DOMAIN_ID (conftest)."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def test_live_nodes_and_replay_agree(domain_context: Any, tmp_path: Path) -> None:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos

    bag = tmp_path / "bag"
    synth = run_cli(
        "synth", "-o", bag, "--duration", DURATION, "--seed", 11, "--namespace", NS.strip("/")
    )
    assert synth.returncode == 0, synth.stderr

    node = Node("equivalence_listener", context=domain_context)
    diags: list[Any] = []
    rows: list[np.ndarray] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 100)
    node.create_subscription(
        Float64MultiArray,
        f"{NS}/deflection/batch",
        lambda m: rows.append(np.asarray(cast(Any, m).data).reshape(-1, 19)),
        signal_qos(),
    )
    ex = SingleThreadedExecutor(context=domain_context)
    ex.add_node(node)
    deflection = _start_node("deflection_node", "wheelset_monitor.ros.deflection_node")
    frf = _start_node("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node")
    play: subprocess.Popen[str] | None = None
    final: dict[str, Any] = {}

    published: dict[str, str] = {}

    def all_in() -> bool:
        for arr in diags:
            names = {s.name: s for s in arr.status}
            inputs = names.get(f"{NS}/frf_monitor: inputs")
            if inputs is not None and _values(inputs).get("pipeline.rows") == str(SAMPLES):
                final.update(names)
            dn = names.get(f"{NS}/deflection: inputs")
            if dn is not None:
                published.update(_values(dn))
        got = sum(r.shape[0] for r in rows)
        return (
            bool(final)
            and published.get("published.batch_samples") == str(SAMPLES)
            and got >= LISTENED_SHARE * SAMPLES
        )

    try:
        # Both nodes up (their subscriptions seen) before playing.
        def ready() -> bool:
            return (
                node.count_subscribers(f"{NS}/contact_force/batch") >= 2
                and node.count_subscribers(f"{NS}/acceleration/batch") >= 1
                and node.count_publishers(f"{NS}/deflection/batch") >= 1
            )

        assert spin_until(ex, ready, 60.0)
        # The writers' side of the matches (deflection node -> this listener) may lag the
        # readers' side seen here, so the first output batch can be missed: play's own start
        # (a new process) covers that lag, and LISTENED_SHARE allows for it (no sleep here).
        # 5 x real time: the nodes keep up, so their timers (on /clock) see all the data.
        play = subprocess.Popen(
            [
                *wheelset_monitor_cmd(),
                "play",
                str(bag),
                "--rate",
                "5",
                "--tail",
                "5",
                "--wait",
                "30",
                # Its writers stay until the nodes have taken everything (a lagging reader
                # loses what it has not taken when the writer goes): stopped below.
                "--linger",
                "120",
                # Both nodes take the forces: play starts only once both are matched.
                "--subscribers",
                f"{NS}/contact_force/batch=2",
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=_env(),
        )
        done = spin_until(ex, all_in, timeout_s=120.0)
        if play.poll() is None:
            play.send_signal(signal.SIGINT)
        play_err = play.communicate(timeout=30)[1]
        assert play.returncode == 0, play_err
        got = sum(r.shape[0] for r in rows)
        seen = [_values(st).get("pipeline.rows") for a in diags for st in a.status]
        assert done, (got, published, [x for x in seen if x][-3:], play_err)
    finally:
        if play is not None and play.poll() is None:
            play.kill()
            play.wait()
        errs = _stop(deflection) + _stop(frf)
        node.destroy_node()
    assert "Traceback" not in errs, errs

    out = tmp_path / "replay"
    proc = run_cli("replay", bag, "-o", out, "--no-plots")
    assert proc.returncode == 0, proc.stderr
    with BagReader(out / "bag") as reader:
        offline_rows = np.concatenate(
            [
                np.asarray(m.data).reshape(-1, 19)
                for _, _, m in reader.messages([f"{NS}/deflection/batch"])
            ]
        )
        last = [m for _, _, m in reader.messages(["/diagnostics"])][-1]
    offline = {s.name: _values(s) for s in last.status}
    live_rows = np.concatenate(rows)
    assert offline_rows.shape == (SAMPLES, 19)
    # The node processed and published every sample (its own count, above). This listener may
    # miss the first output messages: the node's writer can match it a moment after the
    # listener saw the node, and a volatile writer sends only to matched readers. Every row it
    # did get must be the replay's row with the same stamp, bit for bit.
    assert live_rows.shape[0] >= LISTENED_SHARE * SAMPLES
    index = np.searchsorted(offline_rows[:, 0], live_rows[:, 0])
    assert np.all(index < SAMPLES)
    np.testing.assert_array_equal(offline_rows[index, 0], live_rows[:, 0])
    # Same core, same samples, same blocks: the deflections agree bit for bit.
    np.testing.assert_array_equal(live_rows, offline_rows[index])
    for mode in ("mode_1", "mode_2"):
        name = f"{NS}/frf_monitor: {mode}"
        live = _values(final[name])
        for key in KEYS:  # 9 significant digits in both: agreement to 1e-9 relative
            assert live[key] == offline[name][key], (mode, key, live[key], offline[name][key])
        assert float(live["frequency_hz"]) > 0.0
        assert live["data_time_s"] == offline[name]["data_time_s"]
