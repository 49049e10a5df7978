"""Nodes under use_sim_time whose /clock stops (``play`` ended) keep saying so on wall time
instead of falling silent (issue 20, new user 3), over real Fast DDS, both nodes."""

from __future__ import annotations

from typing import Any

from helpers import RUN_NS, spin_until

STALE = b"\x03"


def _clock(t: float) -> Any:
    from rosgraph_msgs.msg import Clock

    from wheelset_monitor.signals.messages import seconds_to_stamp_parts

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = seconds_to_stamp_parts(t)
    return msg


def test_both_nodes_report_a_stopped_clock(ros_context) -> None:  # type: ignore[no-untyped-def]
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    from wheelset_monitor.ros.deflection_node import DeflectionNode
    from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

    ns = f"{RUN_NS}_clock"
    params = [Parameter("use_sim_time", value=True), Parameter("diagnostics_period_s", value=0.2)]
    nodes: list[Node] = [
        FrfMonitorNode(context=ros_context, namespace=ns, parameter_overrides=params),
        DeflectionNode(context=ros_context, namespace=ns, parameter_overrides=params),
    ]
    peer = Node("peer", context=ros_context, namespace=ns)
    diag: list[Any] = []
    peer.create_subscription(DiagnosticArray, "/diagnostics", diag.append, 100)
    pub = peer.create_publisher(Clock, "/clock", QoSProfile(depth=10))
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (*nodes, peer):
        ex.add_node(n)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 2, 10.0)
        t = [100.0]

        def names_since(start: int) -> dict[str, Any]:
            return {st.name: st for arr in diag[start:] for st in arr.status}

        def ticking() -> bool:  # /clock runs: both nodes publish on ROS time
            t[0] += 0.05
            pub.publish(_clock(t[0]))
            got = names_since(0)
            return f"{ns}/frf_monitor: inputs" in got and f"{ns}/deflection: inputs" in got

        assert spin_until(ex, ticking, 20.0)
        start = len(diag)  # /clock stops here (play ended)

        def told() -> bool:
            got = names_since(start)
            return all(
                (st := got.get(f"{ns}/{n}: inputs")) is not None
                and st.message.startswith("clock stopped at")
                for n in ("frf_monitor", "deflection")
            )

        assert spin_until(ex, told, 15.0), [st.message for st in names_since(start).values()]
        for st in names_since(start).values():
            if st.message.startswith("clock stopped"):
                assert st.level == STALE
                assert "use_sim_time" in st.message
    finally:
        ex.shutdown()
        for n in (*nodes, peer):
            n.destroy_node()
