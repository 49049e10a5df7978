"""``wheelset-monitor run``: every wheelset of a locomotive in one process.

For each ``--namespace NS`` one :class:`DeflectionNode` and one :class:`FrfMonitorNode` (the
classes of the ``deflection_node`` and ``frf_monitor_node`` scripts) in namespace NS, all on
one single-threaded executor. Per wheelset, ``--params NS=FILE`` (a node parameter file, as
for the scripts: ``/**/deflection:`` / ``/**/frf_monitor:`` or ``/**:`` sections) and
``--wheelset-id NS=ID``. SIGINT and SIGTERM shut the context down: every node is destroyed and
the exit status is 0. Bad arguments: one ``error:`` line, exit status 1.

A fault stays in its wheelset: a node that cannot be built (a poisoned baseline in its
parameters) or whose callback raises (a bug, a value no check foresaw) is replaced by a
:class:`FaultNode` of the same name, which publishes that node's statuses as ERROR with the
reason every second; every other node runs on. The log says which node failed and why.
"""

from __future__ import annotations

import sys
from typing import Any

from ..config.wheelsets import shared_ids

__all__ = ["run"]


def run(plan: list[tuple[str, list[str]]]) -> int:
    """Spin every wheelset of ``plan`` (:func:`..config.wheelsets.wheelset_plan`)."""
    from .sigmask import signals_held  # before the imports that start threads

    with signals_held() as release:  # a signal during start-up stops at release()
        return _spin_all(plan, release)


#: Statuses a faulted node's stand-in publishes, by node name.
FAULT_STATUSES: dict[str, tuple[str, ...]] = {
    "deflection": ("inputs",),
    "frf_monitor": ("mode_1", "mode_2", "inputs"),
}


def _fault_node_class() -> Any:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node

    from ..status import ERROR, Status
    from .common import diagnostic_array

    class FaultNode(Node):
        """Stands in for a node that failed: its statuses as ERROR with ``reason``, every
        second on the steady clock (also under use_sim_time without /clock)."""

        def __init__(self, name: str, namespace: str, reason: str, hardware_id: str) -> None:
            super().__init__(name, namespace=namespace)
            self.reason = reason
            self.hardware_id = hardware_id
            self.pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
            self.names = FAULT_STATUSES.get(name, ("inputs",))
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(1.0, self.publish, clock=steady)
            self.publish()

        def publish(self) -> None:
            text = f"fault: {self.reason} (this node stopped; the other wheelsets run on)"
            sts = [Status.of(n, ERROR, text) for n in self.names]
            fq = self.get_fully_qualified_name()
            self.pub.publish(
                diagnostic_array(sts, fq, self.hardware_id, self.get_clock().now().to_msg())
            )

    return FaultNode


def _reason(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def _culprit(err: BaseException, nodes: list[Any]) -> Any:
    """The node of ``nodes`` whose code raised ``err`` (innermost frame with it as ``self``)."""
    found = None
    tb = err.__traceback__
    while tb is not None:
        obj = tb.tb_frame.f_locals.get("self")
        if any(obj is n for n in nodes):
            found = obj
        tb = tb.tb_next
    return found


def _spin_all(plan: list[tuple[str, list[str]]], release: Any) -> int:
    """rclpy.init, every wheelset's two nodes on one executor, spin until shut down."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ..errors import WheelsetMonitorError
    from .deflection_node import DeflectionNode
    from .frf_monitor_node import FrfMonitorNode
    from .runner import explain_ros_error, freeze_startup_objects

    rclpy.init(args=None)  # SIGINT and SIGTERM shut this context down
    fault_node = _fault_node_class()
    nodes: list[Any] = []
    executor = SingleThreadedExecutor()

    def stand_in(name: str, ns: str, why: str, hw: str) -> None:
        stub = fault_node(name, ns, why, hw)
        stub.get_logger().error(f"fault: {why}; reporting ERROR, the other wheelsets run on")
        nodes.append(stub)
        executor.add_node(stub)

    try:
        for ns, ros in plan:
            wheelset_id = next(
                (a.split(":=", 1)[1] for a in ros if a.startswith("wheelset.id:=")), ""
            )
            for cls, name in ((DeflectionNode, "deflection"), (FrfMonitorNode, "frf_monitor")):
                try:
                    node = cls(namespace=ns, cli_args=ros)
                except Exception as err:
                    if type(err).__name__ == "RCLError":  # rcl refused the arguments
                        print(f"error: {ns}: {explain_ros_error(err)}", file=sys.stderr)
                        return 1
                    # e.g. a poisoned baseline in this axle's parameters: this node reports
                    # ERROR, the rest start
                    why = str(err) if isinstance(err, WheelsetMonitorError) else _reason(err)
                    stand_in(name, ns, why, wheelset_id)
                    continue
                nodes.append(node)
                executor.add_node(node)
                node.get_logger().info(
                    f"started: namespace {ns}, wheelset {node.get_parameter('wheelset.id').value}"
                )
        ids = {  # a fault's stand-in has no parameters: its wheelset is named by its partner
            n.get_namespace(): str(n.get_parameter("wheelset.id").value)
            for n in nodes
            if n.has_parameter("wheelset.id")
        }
        warning = shared_ids(ids)
        if warning:
            print(f"warning: {warning}", file=sys.stderr, flush=True)
        freeze_startup_objects()
        release()
        while rclpy.ok():
            try:
                executor.spin()
            except (KeyboardInterrupt, ExternalShutdownException):
                raise
            except Exception as err:
                if not rclpy.ok():
                    raise
                node = _culprit(err, nodes)
                if node is None:
                    raise
                # A fault in one node's callback: that node stops, a stand-in reports it.
                name, ns = node.get_name(), node.get_namespace()
                hw = str(node.get_parameter("wheelset.id").value)
                executor.remove_node(node)
                nodes.remove(node)
                node.destroy_node()
                stand_in(name, ns, _reason(err), hw)
    except WheelsetMonitorError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGTERM shuts the context down under the spinning executor (its wait set then fails
        # with RCLError): a normal shutdown.
        if rclpy.ok():
            raise
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
