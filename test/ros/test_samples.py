"""Serialized per-sample messages: the fields read from and written into CDR bytes are exactly
those of rclpy's own (de)serializer."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from wheelset_monitor.ros.samples import JointStateRows, wrench_fields

NAMES = ["left_wheel", "right_wheel", "gear"]


@pytest.mark.parametrize("frame_id", ["", "a", "abc", "abcd", "wheel_left", "x" * 13])
def test_wrench_fields_are_rclpys_for_any_frame_id(frame_id: str) -> None:
    rng = np.random.default_rng(len(frame_id))
    for _ in range(20):
        msg = WrenchStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
        msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = rng.standard_normal(3) * 1e5
        msg.wrench.torque.z = 1.0
        got = wrench_fields(serialize_message(msg))
        assert got == (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.wrench.force.z)


@pytest.mark.parametrize(
    ("n", "labels"),
    [(1, "t,left,right"), (200, "t,left,right"), (7, "t,a,b"), (3, ""), (0, "x" * 13)],
)
def test_float64_multiarray_reads_what_rclpy_reads(n: int, labels: str) -> None:
    """A Float64MultiArray read from its CDR bytes (the FRF monitor's batch topics) has the
    layout and data of rclpy's deserializer, for label lengths of every alignment; bytes that
    do not parse go through rclpy's deserializer."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    from wheelset_monitor.ros.samples import float64_multiarray

    rng = np.random.default_rng(n)
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="samples", size=n, stride=3 * n),
        MultiArrayDimension(label=labels, size=3, stride=3),
    ]
    msg.layout.data_offset = 5
    msg.data = rng.normal(size=3 * n).tolist()
    raw = serialize_message(msg)
    got = float64_multiarray(raw)
    ref = deserialize_message(raw, Float64MultiArray)
    assert [(d.label, d.size, d.stride) for d in got.layout.dim] == [
        (d.label, d.size, d.stride) for d in ref.layout.dim
    ]
    assert got.layout.data_offset == ref.layout.data_offset
    assert np.array_equal(np.asarray(got.data), np.asarray(ref.data))
    with pytest.raises(Exception):  # noqa: B017, PT011 - rclpy's own error for cut bytes
        float64_multiarray(raw[: len(raw) // 2])


def test_joint_state_rows_equal_messages_built_field_by_field() -> None:
    rows = JointStateRows(NAMES)
    rng = np.random.default_rng(7)
    values = rng.standard_normal((50, 9)) * np.logspace(-9, 6, 9)
    values[3, 4] = np.nan
    stamps = [(1_797_000_000 + i, int(rng.integers(0, 10**9))) for i in range(50)]
    out = rows.rows(stamps, values)
    assert len(out) == 50
    for i, raw in enumerate(out):
        ref = JointState(name=NAMES)
        ref.header.stamp.sec, ref.header.stamp.nanosec = stamps[i]
        ref.position = values[i, 0:3].tolist()
        ref.velocity = values[i, 3:6].tolist()
        ref.effort = values[i, 6:9].tolist()
        got = deserialize_message(raw, JointState)
        for field, cols in (("position", slice(0, 3)), ("velocity", slice(3, 6))):
            assert np.asarray(getattr(got, field)).tobytes() == values[i, cols].tobytes()
        assert np.asarray(got.effort).tobytes() == values[i, 6:9].tobytes()  # bit for bit
        if i != 3:  # NaN != NaN
            assert got == ref
    assert rows.rows([], np.zeros((0, 9))) == []


def test_input_thread_processes_arrivals_without_an_executor_and_stops_with_the_node(
    ros_context: Context,
) -> None:
    """The node is in no executor: its input thread alone takes, integrates and publishes;
    destroying the node ends the thread."""
    from helpers import deliver_probe
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.signals.messages import seconds_to_stamp_parts

    node = DeflectionNode(context=ros_context)
    peer = Node("peer", context=ros_context)
    qos = signal_qos(1000)
    pubs = [
        peer.create_publisher(WrenchStamped, f"contact_force/{s}", qos) for s in ("left", "right")
    ]
    got: list[JointState] = []
    peer.create_subscription(JointState, "deflection/wheels", got.append, qos)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    thread = node._samples.thread
    assert thread is not None
    assert thread.is_alive()

    def send(k: int) -> None:  # 20 pairs on a 2 kHz grid per probe
        for i in range(20 * k, 20 * k + 20):
            msg = WrenchStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp_parts(100 + i / 2000)
            msg.wrench.force.z = 1e5
            for pub in pubs:
                pub.publish(msg)

    deliver_probe(executor, send, lambda: len(got) > 0, timeout_s=60.0, retry_s=0.5)
    assert node.published_samples >= len(got) > 0
    assert got[-1].name == ["left_wheel", "right_wheel", "gear"]
    node.destroy_node()
    assert not thread.is_alive()
    peer.destroy_node()


def test_the_per_sample_subscriptions_are_the_nodes_own() -> None:
    """The per-sample subscriptions belong to the node (no helper node in the graph): a renamed
    node is one node of that name, and a remapping rule addressed to it moves its input."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from wheelset_monitor.ros.deflection_node import DeflectionNode

    ctx = Context()
    args = ["--ros-args", "-r", "__node:=axle_defl", "-r", "axle_defl:contact_force/left:=/lw"]
    rclpy.init(args=args, context=ctx)
    try:
        node = DeflectionNode(context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        try:
            assert node.get_name() == "axle_defl"
            names = [n for n, _ in node.get_node_names_and_namespaces()]
            assert names.count("axle_defl") == 1, names
            assert not any(n.startswith("axle_defl_") for n in names), names
            topics = {s.topic_name for s in node.subscriptions}
            assert {"/lw", "/contact_force/right", "/contact_force/batch"} <= topics, topics
            taken = [
                s for s in node.subscriptions if s.topic_name in ("/lw", "/contact_force/right")
            ]
            assert len(taken) == 2
            assert not any(executor.can_execute(s) for s in taken)  # the input thread's alone
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_frf_monitor_takes_batches_and_conditions_on_its_thread(ros_context: Context) -> None:
    """The FRF monitor's batch topics and its conditions are its own subscriptions, in no
    executor's wait set: with the node in no executor its thread takes them (batches and
    speed samples counted, in publishing order), and destroying the node ends the thread."""
    from geometry_msgs.msg import TwistStamped
    from helpers import deliver_probe
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode
    from wheelset_monitor.signals import fill_batch_layout, to_float64_sequence
    from wheelset_monitor.signals.messages import seconds_to_stamp_parts

    node = FrfMonitorNode(context=ros_context)
    peer = Node("peer", context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(peer)
    try:
        probe = SingleThreadedExecutor(context=ros_context)
        probe.add_node(node)
        names = ("/contact_force/batch", "/acceleration/batch", "/temperature", "/vehicle/twist")
        taken = [s for s in node.subscriptions if s.topic_name in names]
        assert sorted(s.topic_name for s in taken) == sorted(names)
        assert not any(probe.can_execute(s) for s in taken)  # the input thread's alone
        probe.remove_node(node)
        probe.shutdown()
        thread = node._taker.thread
        assert thread is not None
        assert thread.is_alive()
        # At most every input_period_s (read-only; here its default, 0.5 s).
        assert node._taker._waiter is not None
        assert node._taker._waiter.min_period_s == node.params.current.input_period_s == 0.5
        qos = signal_qos(1000)
        pubs = {
            kind: peer.create_publisher(Float64MultiArray, f"{kind}/batch", qos)
            for kind in ("contact_force", "acceleration")
        }
        best = QoSProfile(
            reliability=ReliabilityPolicy.BEST_EFFORT, history=HistoryPolicy.KEEP_LAST, depth=10
        )
        twist = peer.create_publisher(TwistStamped, "vehicle/twist", best)

        def send(k: int) -> None:  # 0.1 s of 2 kHz batches and one speed sample per probe
            t = 100.0 + 0.1 * k + np.arange(200) / 2000.0
            for pub in pubs.values():
                msg = Float64MultiArray()
                fill_batch_layout(msg, t.size, ("t", "left", "right"))
                rows = np.column_stack([t, np.ones_like(t), np.ones_like(t)])
                msg.data = to_float64_sequence(rows.reshape(-1))
                pub.publish(msg)
            tw = TwistStamped()
            tw.header.stamp.sec, tw.header.stamp.nanosec = seconds_to_stamp_parts(float(t[0]))
            tw.twist.linear.x = 10.0
            twist.publish(tw)

        def taken_all() -> bool:
            mon = node.monitor
            return mon.arrivals >= 4 and mon.pipeline.conditions.channels["speed"].samples >= 2

        deliver_probe(executor, send, taken_all, timeout_s=60.0, retry_s=0.2)
    finally:
        node.destroy_node()
        peer.destroy_node()
    assert not thread.is_alive()
