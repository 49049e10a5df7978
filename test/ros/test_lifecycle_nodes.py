"""Both nodes as managed (lifecycle) nodes over real rclpy and Fast DDS (issue 24 item 1).

The standard lifecycle services (``~/get_state``, ``~/change_state``) driven from another node:
configure builds the pipeline, activate starts processing and publishing, deactivate stops both
(input is taken and counted, not processed), cleanup frees the pipeline, shutdown finalizes;
``autostart`` false leaves a node unconfigured; ``run`` hosts managed nodes; 100 cycles do not
grow the process's memory.
"""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import RUN_NS, spin_until, wheelset_monitor_cmd

pytest.importorskip("rclpy")


class Peer:
    """A node that drives another's lifecycle through its services and feeds it batches."""

    def __init__(self, ctx: Any, node: Any) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from lifecycle_msgs.srv import ChangeState, GetState
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import Float64MultiArray

        from wheelset_monitor.ros.common import signal_qos

        self.node = node
        self.peer = Node("lifecycle_peer", context=ctx, namespace=RUN_NS)
        fq = node.get_fully_qualified_name()
        self.fq = fq
        self.change = self.peer.create_client(ChangeState, f"{fq}/change_state")
        self.get = self.peer.create_client(GetState, f"{fq}/get_state")
        self.diag: list[Any] = []
        self.peer.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 100)
        self.pub = self.peer.create_publisher(
            Float64MultiArray, "contact_force/batch", signal_qos(100)
        )
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(node)
        self.executor.add_node(self.peer)
        assert spin_until(
            self.executor,
            lambda: (
                self.change.service_is_ready()
                and self.get.service_is_ready()
                and self.pub.get_subscription_count() > 0
            ),
            20.0,
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()

    def call(self, client: Any, request: Any) -> Any:
        fut = client.call_async(request)
        assert spin_until(self.executor, fut.done, 20.0)
        return fut.result()

    def state(self) -> str:
        from lifecycle_msgs.srv import GetState

        return str(self.call(self.get, GetState.Request()).current_state.label)

    def transition(self, label: str) -> bool:
        from lifecycle_msgs.msg import Transition
        from lifecycle_msgs.srv import ChangeState

        ids = {
            "configure": Transition.TRANSITION_CONFIGURE,
            "activate": Transition.TRANSITION_ACTIVATE,
            "deactivate": Transition.TRANSITION_DEACTIVATE,
            "cleanup": Transition.TRANSITION_CLEANUP,
            "shutdown": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
        }
        req = ChangeState.Request()
        req.transition.id = ids[label]
        return bool(self.call(self.change, req).success)

    def send_batch(self, t0: float, n: int = 100) -> None:
        from std_msgs.msg import Float64MultiArray

        from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

        t = t0 + np.arange(n) / 2000.0
        msg = Float64MultiArray()
        fill_batch_layout(msg, n, "t,left,right")
        msg.data = batch_data(t, np.full(n, 1e5), np.full(n, 1e5)).tolist()
        self.pub.publish(msg)

    def statuses_of_node(self) -> int:
        return sum(1 for a in self.diag for s in a.status if s.name.startswith(f"{self.fq}: "))


def _inputs_kv(arr: Any, fq: str) -> dict[str, str]:
    for st in arr.status:
        if st.name == f"{fq}: inputs":
            return {v.key: v.value for v in st.values}
    return {}


@pytest.fixture
def frf_peer(ros_context: Any) -> Iterator[Peer]:
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    params = [Parameter("autostart", value=False), Parameter("diagnostics_period_s", value=0.05)]
    node = FrfMonitorNode(context=ros_context, namespace=RUN_NS, parameter_overrides=params)
    p = Peer(ros_context, node)
    try:
        yield p
    finally:
        p.close()


def test_frf_monitor_lifecycle_through_its_services(frf_peer: Peer) -> None:
    from std_srvs.srv import Trigger

    p, node = frf_peer, frf_peer.node
    # Unconfigured (autostart false): parameters declared, no monitor, input counted only.
    assert p.state() == "unconfigured"
    assert node.get_parameter("autostart").value is False
    assert node._monitor is None
    reset = p.peer.create_client(Trigger, f"{p.fq}/reset")
    assert spin_until(p.executor, reset.service_is_ready, 10.0)
    answer = p.call(reset, Trigger.Request())
    assert (answer.success, answer.message) == (
        False,
        "not configured (state unconfigured): no verdicts",
    )
    p.send_batch(0.0)
    assert spin_until(p.executor, lambda: node.inactive_inputs == 1)
    # configure: the monitor is built; still no processing, no output.
    assert p.transition("configure")
    assert p.state() == "inactive"
    mon = node.monitor
    p.send_batch(1.0)
    assert spin_until(p.executor, lambda: node.inactive_inputs == 2)
    assert mon.arrivals == 0
    assert p.statuses_of_node() == 0
    # activate: /diagnostics published, input processed.
    assert p.transition("activate")
    assert p.state() == "active"
    assert spin_until(p.executor, lambda: p.statuses_of_node() > 0)
    p.send_batch(2.0)
    assert spin_until(p.executor, lambda: mon.arrivals == 1)
    assert node.inactive_inputs == 2
    # deactivate: no processing, no publishing (timers gone, publishers disabled).
    assert p.transition("deactivate")
    assert p.state() == "inactive"
    assert not node.pub_diag.is_activated
    assert node._timers
    assert all(t.is_canceled() for t in node._timers)
    seen = p.statuses_of_node()
    p.send_batch(3.0)
    assert spin_until(p.executor, lambda: node.inactive_inputs == 3)
    assert mon.arrivals == 1
    node._publish_diagnostics()  # even a direct call publishes nothing while inactive
    p.executor.spin_once(timeout_sec=0.05)
    assert p.statuses_of_node() == seen
    # activate again: the same monitor goes on; inputs reports what was not processed.
    assert p.transition("activate")
    p.send_batch(4.0)
    assert spin_until(p.executor, lambda: mon.arrivals == 2)
    n = len(p.diag)
    assert spin_until(p.executor, lambda: any(_inputs_kv(a, p.fq) for a in p.diag[n:]))
    kv = next(kv for a in p.diag[n:] if (kv := _inputs_kv(a, p.fq)))
    assert kv["inactive_inputs"] == "3"
    assert p.transition("deactivate")
    # cleanup frees the monitor; configure builds a new one.
    assert p.transition("cleanup")
    assert p.state() == "unconfigured"
    assert node._monitor is None
    assert p.transition("configure")
    assert node.monitor is not mon
    assert node.monitor.arrivals == 0
    assert p.transition("cleanup")
    assert p.transition("shutdown")
    assert p.state() == "finalized"


def test_a_refused_configure_leaves_the_node_unconfigured(frf_peer: Peer) -> None:
    """A configure that cannot build answers false and names the reason in the log."""
    p, node = frf_peer, frf_peer.node
    node.build = _failing_build  # the one way to reach a build error with valid parameters
    assert not p.transition("configure")
    assert p.state() == "unconfigured"
    assert node._configure_error == "parameter frf.segment_s: cannot build (test)"


def _failing_build(settings: Any) -> None:
    from wheelset_monitor.errors import ParameterError

    raise ParameterError("parameter frf.segment_s: cannot build (test)")


def test_deflection_node_per_sample_input_is_counted_while_inactive(ros_context: Any) -> None:
    from geometry_msgs.msg import WrenchStamped
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.ros.deflection_node import DeflectionNode

    node = DeflectionNode(
        context=ros_context,
        namespace=RUN_NS,
        parameter_overrides=[Parameter("autostart", value=False)],
    )
    p = Peer(ros_context, node)
    try:
        pubs = {
            s: p.peer.create_publisher(WrenchStamped, f"contact_force/{s}", signal_qos(1000))
            for s in ("left", "right")
        }
        assert spin_until(
            p.executor, lambda: all(x.get_subscription_count() for x in pubs.values())
        )

        def send(k0: int, n: int) -> None:
            for k in range(k0, k0 + n):
                for pub in pubs.values():
                    msg = WrenchStamped()
                    msg.header.stamp.sec, msg.header.stamp.nanosec = 100, k * 500_000
                    msg.wrench.force.z = 1e5
                    pub.publish(msg)

        assert p.state() == "unconfigured"
        assert node.pipeline is None
        send(0, 20)  # taken by the node's input thread, dropped and counted
        assert spin_until(p.executor, lambda: node.inactive_inputs == 40)
        assert p.transition("configure")
        assert p.transition("activate")
        assert node.pipeline is not None
        send(20, 400)
        assert spin_until(p.executor, lambda: node.published_samples > 0)
        assert node.inactive_inputs == 40
        assert p.transition("deactivate")
        # What the input thread had not taken yet at deactivate is dropped and counted too.
        before, base = node.published_samples, node.inactive_inputs
        send(420, 20)
        assert spin_until(p.executor, lambda: node.inactive_inputs >= base + 40)
        assert node.published_samples == before
        assert p.transition("cleanup")
        assert node.pipeline is None
    finally:
        p.close()


def _rss_kib() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise AssertionError("no VmRSS in /proc/self/status")


@pytest.mark.parametrize("which", ["frf_monitor", "deflection"])
def test_100_cycles_do_not_grow_memory(ros_context: Any, which: str) -> None:
    """configure / activate / deactivate / cleanup x 100 in-process, after 10 warm-up cycles:
    the Python heap (tracemalloc: numpy's buffers included) holds less than 256 KiB more (one
    FRF monitor kept per cycle would be 1.8 MiB each, one deflection pipeline about 10 KiB),
    and the resident set less than 48 MiB more (the allocator's high-water mark wanders by
    about 20 MiB over builds of the FRF monitor without a trend: bench/bench_lifecycle.py)."""
    import gc
    import tracemalloc

    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    cls = FrfMonitorNode if which == "frf_monitor" else DeflectionNode
    node = cls(
        context=ros_context,
        namespace=RUN_NS,
        parameter_overrides=[Parameter("autostart", value=False)],
    )
    ok = TransitionCallbackReturn.SUCCESS

    def cycle() -> None:
        for step in ("configure", "activate", "deactivate", "cleanup"):
            assert getattr(node, f"trigger_{step}")() == ok, step

    try:
        for _ in range(10):
            cycle()
        gc.collect()
        rss0 = _rss_kib()
        tracemalloc.start()
        try:
            heap0 = tracemalloc.get_traced_memory()[0]
            for _ in range(100):
                cycle()
            gc.collect()
            heap = tracemalloc.get_traced_memory()[0] - heap0
        finally:
            tracemalloc.stop()
        rss = _rss_kib() - rss0
        assert node.lifecycle_state == "unconfigured"
        assert heap < 256 * 1024, f"{which}: the heap grew {heap / 1024:.0f} KiB in 100 cycles"
        assert rss < 48 * 1024, f"{which}: RSS grew {rss} KiB over 100 cycles"
    finally:
        node.destroy_node()


def test_run_hosts_managed_nodes(ros_context: Any, tmp_path: Path) -> None:
    """``run`` with ``autostart: false`` in the parameters file: both nodes of the namespace
    wait unconfigured and are brought up through their lifecycle services; SIGINT: exit 0."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ns = f"{RUN_NS}_run"
    params = tmp_path / "managed.yaml"
    params.write_text("/**:\n  ros__parameters:\n    autostart: false\n")
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    cmd = [*wheelset_monitor_cmd(), "run", "--namespace", ns, "--params", f"{ns}={params}"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    peer = Node("run_lifecycle_peer", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)
    try:
        for name in ("deflection", "frf_monitor"):
            get = peer.create_client(GetState, f"{ns}/{name}/get_state")
            change = peer.create_client(ChangeState, f"{ns}/{name}/change_state")

            def ready(g: Any = get, c: Any = change) -> bool:
                return bool(g.service_is_ready() and c.service_is_ready())

            assert spin_until(ex, ready, 120.0), proc.poll()

            def call(client: Any, req: Any) -> Any:
                fut = client.call_async(req)
                assert spin_until(ex, fut.done, 20.0)
                return fut.result()

            assert call(get, GetState.Request()).current_state.label == "unconfigured"
            for tid in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
                req = ChangeState.Request()
                req.transition.id = tid
                assert call(change, req).success
            assert call(get, GetState.Request()).current_state.label == "active"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
        assert "Traceback" not in err
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        ex.shutdown()
        peer.destroy_node()


@pytest.mark.parametrize("which", ["frf_monitor", "deflection"])
def test_shutdown_from_active_finalizes(ros_context: Any, which: str, tmp_path: Path) -> None:
    """autostart (the default) leaves the node active; shutdown from there stops, frees and
    finalizes it (the FRF monitor writes its state file on the way)."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    state = tmp_path / "state.json"
    if which == "frf_monitor":
        over = [Parameter("monitor.state_file", value=str(state))]
        node: Any = FrfMonitorNode(context=ros_context, namespace=RUN_NS, parameter_overrides=over)
    else:
        node = DeflectionNode(context=ros_context, namespace=RUN_NS)
    try:
        assert node.lifecycle_state == "active"
        assert node.active
        assert node.trigger_shutdown() == TransitionCallbackReturn.SUCCESS
        assert node.lifecycle_state == "finalized"
        assert not node.active
        assert not node.configured
        assert all(t.is_canceled() for t in node._timers)
        if which == "frf_monitor":
            assert node._monitor is None
            assert state.is_file()
        else:
            assert node.pipeline is None
    finally:
        node.destroy_node()
