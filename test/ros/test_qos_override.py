"""The standard QoS override parameters on every subscription (issue 24 item 3), read back from
the ROS graph (``get_subscriptions_info_by_topic``) over real Fast DDS: an override applies to
its topic only, even where subscriptions share one default profile (rclpy overrides the profile
object it is given in place: each subscription gets its own copy); and the documented example,
a best-effort sensor driver, reaches the node once its topic is overridden to best effort."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from helpers import RUN_NS, spin_until

pytest.importorskip("rclpy")


def _graph_qos(executor: Any, peer: Any, topic: str, node_name: str) -> Any:
    """The QoS of ``node_name``'s subscription on ``topic`` as the graph reports it."""
    found: dict[str, Any] = {}

    def seen() -> bool:
        for info in peer.get_subscriptions_info_by_topic(topic):
            if info.node_name == node_name and info.node_namespace == RUN_NS:
                found["qos"] = info.qos_profile
                return True
        return False

    assert spin_until(executor, seen, 20.0), topic
    return found["qos"]


def _override(topic: str, policy: str, value: Any) -> Any:
    from rclpy.parameter import Parameter

    return Parameter(f"qos_overrides.{RUN_NS}/{topic}.subscription.{policy}", value=value)


def test_an_override_changes_its_topic_only(ros_context: Any) -> None:
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    frf = FrfMonitorNode(
        context=ros_context,
        namespace=RUN_NS,
        parameter_overrides=[
            # temperature and vehicle/twist share one default profile (best effort, depth 100)
            _override("temperature", "reliability", "reliable"),
            _override("temperature", "depth", 7),
            _override("acceleration/left", "durability", "transient_local"),
        ],
    )
    defl = DeflectionNode(
        context=ros_context,
        namespace=RUN_NS,
        parameter_overrides=[
            _override("contact_force/left", "reliability", "best_effort"),
            _override("contact_force/left", "history", "keep_last"),
            _override("contact_force/left", "depth", 50),
        ],
    )
    peer = Node("qos_peer", context=ros_context, namespace=RUN_NS)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (frf, defl, peer):
        ex.add_node(n)
    try:
        subs = {s.topic_name: s for s in frf.subscriptions}
        t_qos, w_qos = (
            subs[f"{RUN_NS}/temperature"].qos_profile,
            subs[f"{RUN_NS}/vehicle/twist"].qos_profile,
        )
        assert (t_qos.reliability, t_qos.depth) == (ReliabilityPolicy.RELIABLE, 7)
        assert (w_qos.reliability, w_qos.depth) == (ReliabilityPolicy.BEST_EFFORT, 100)
        assert t_qos is not w_qos
        # The graph (what other processes see):
        g = _graph_qos(ex, peer, f"{RUN_NS}/temperature", "frf_monitor")
        assert g.reliability == ReliabilityPolicy.RELIABLE
        g = _graph_qos(ex, peer, f"{RUN_NS}/vehicle/twist", "frf_monitor")
        assert g.reliability == ReliabilityPolicy.BEST_EFFORT
        g = _graph_qos(ex, peer, f"{RUN_NS}/acceleration/left", "frf_monitor")
        assert g.durability == DurabilityPolicy.TRANSIENT_LOCAL
        g = _graph_qos(ex, peer, f"{RUN_NS}/acceleration/right", "frf_monitor")
        assert (g.durability, g.reliability) == (
            DurabilityPolicy.VOLATILE,
            ReliabilityPolicy.RELIABLE,
        )
        # The deflection node's per-sample subscriptions (taken by its input thread) too.
        g = _graph_qos(ex, peer, f"{RUN_NS}/contact_force/left", "deflection")
        assert g.reliability == ReliabilityPolicy.BEST_EFFORT
        for topic in ("contact_force/right", "contact_force/batch"):
            g = _graph_qos(ex, peer, f"{RUN_NS}/{topic}", "deflection")
            assert g.reliability == ReliabilityPolicy.RELIABLE, topic
        left = defl._samples.subs["left"].qos_profile
        right = defl._samples.subs["right"].qos_profile
        assert (left.depth, right.depth) == (50, 10000)
        # Every subscription declares the four override parameters (read-only, rclpy's).
        for sub in [*frf.subscriptions, *defl.subscriptions]:
            if sub.topic_name.endswith("parameter_events"):
                continue
            for policy in ("reliability", "depth", "durability", "history"):
                name = f"qos_overrides.{sub.topic_name}.subscription.{policy}"
                node = frf if sub in frf.subscriptions else defl
                assert node.has_parameter(name), name
        assert (
            frf.get_parameter(f"qos_overrides.{RUN_NS}/temperature.subscription.depth").value == 7
        )
    finally:
        ex.shutdown()
        for n in (frf, defl, peer):
            n.destroy_node()


def test_a_shared_profile_would_carry_the_override(ros_context: Any) -> None:
    """Why each subscription gets its own copy: with one profile object for two topics, rclpy's
    override of the first changes the second's too (this is rclpy's behaviour, measured)."""
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64

    from wheelset_monitor.ros.managed import own_qos, qos_options

    node = Node(
        "shared_qos", context=ros_context, namespace=RUN_NS,
        parameter_overrides=[_override("a", "reliability", "best_effort")],
    )  # fmt: skip
    try:
        shared = QoSProfile(depth=10)
        node.create_subscription(
            Float64, "a", lambda _: None, shared, qos_overriding_options=qos_options()
        )
        b = node.create_subscription(
            Float64, "b", lambda _: None, shared, qos_overriding_options=qos_options()
        )
        assert b.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT  # carried over
        base = QoSProfile(depth=10)
        node.create_subscription(
            Float64, "a2", lambda _: None, own_qos(base), qos_overriding_options=qos_options()
        )
        c = node.create_subscription(
            Float64, "c", lambda _: None, own_qos(base), qos_overriding_options=qos_options()
        )
        assert c.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert base.reliability == ReliabilityPolicy.RELIABLE
    finally:
        node.destroy_node()


def test_best_effort_sensor_driver_reaches_the_node_with_an_override(ros_context: Any) -> None:
    """docs/ros.md's example: a driver publishing ``acceleration/batch`` best effort is not
    matched by the node's reliable subscription; with ``qos_overrides.<ns>/acceleration/batch.
    subscription.reliability: best_effort`` it is, and its samples arrive."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode
    from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

    peer = Node("sensor_driver", context=ros_context, namespace=RUN_NS)
    pub = peer.create_publisher(Float64MultiArray, "acceleration/batch", qos_profile_sensor_data)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(peer)

    def node(**kw: Any) -> Any:
        n = FrfMonitorNode(context=ros_context, namespace=RUN_NS, **kw)
        ex.add_node(n)
        return n

    plain = node()
    try:
        # The reliable subscription sees the best-effort publisher in the graph but never matches.
        assert spin_until(
            ex,
            lambda: len(peer.get_subscriptions_info_by_topic(f"{RUN_NS}/acceleration/batch")) == 1,
        )
        ex.spin_once(timeout_sec=0.2)
        assert pub.get_subscription_count() == 0
    finally:
        ex.remove_node(plain)
        plain.destroy_node()
    fixed = node(
        parameter_overrides=[_override("acceleration/batch", "reliability", "best_effort")]
    )
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() == 1, 20.0)
        t = np.arange(100) / 2000.0
        msg = Float64MultiArray()
        fill_batch_layout(msg, t.size, "t,left,right")
        msg.data = batch_data(t, np.zeros(t.size), np.zeros(t.size)).tolist()

        def arrived() -> bool:
            pub.publish(msg)  # best effort: sent again until one arrives
            return bool(fixed.monitor.arrivals > 0)

        assert spin_until(ex, arrived, 20.0)
    finally:
        ex.shutdown()
        fixed.destroy_node()
        peer.destroy_node()
