"""``wheelset-monitor run``: every wheelset of a locomotive in one process.

For each ``--namespace NS`` one :class:`DeflectionNode` and one :class:`FrfMonitorNode` (the
classes of the ``deflection_node`` and ``frf_monitor_node`` scripts) in namespace NS, all on
one single-threaded executor. Per wheelset, ``--params NS=FILE`` (a node parameter file, as
for the scripts: ``/**/deflection:`` / ``/**/frf_monitor:`` or ``/**:`` sections) and
``--wheelset-id NS=ID``. SIGINT and SIGTERM shut the context down: every node is destroyed and
the exit status is 0. Bad arguments: one ``error:`` line, exit status 1.
"""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

__all__ = ["run"]


def _per_ns(items: list[str], option: str, namespaces: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        ns, sep, value = item.partition("=")
        ns = "/" + ns.strip("/")
        if not sep or not value:
            raise ValueError(f"{option} {item!r}: expected NS=VALUE")
        if ns not in namespaces:
            raise ValueError(f"{option} {item!r}: namespace {ns} is not one of --namespace")
        if ns in out:
            raise ValueError(f"{option}: namespace {ns} given twice")
        out[ns] = value
    return out


def _plan(args: argparse.Namespace) -> list[tuple[str, list[str]]]:
    """(namespace, node-local ROS arguments) per wheelset; ValueError on bad arguments."""
    namespaces = ["/" + ns.strip("/") for ns in args.namespace]
    for ns in namespaces:
        if ns == "/":
            raise ValueError("--namespace: the root namespace '/' is not a wheelset's")
    if len(set(namespaces)) != len(namespaces):
        raise ValueError(f"--namespace: given twice in {' '.join(args.namespace)}")
    files = _per_ns(args.params, "--params", namespaces)
    ids = _per_ns(args.wheelset_id, "--wheelset-id", namespaces)
    plan = []
    for ns in namespaces:
        ros: list[str] = ["--ros-args"]
        if ns in files:
            path = files[ns]
            if not os.path.isfile(path):
                raise ValueError(f"--params {ns}={path}: no such file")
            ros += ["--params-file", path]
        if ns in ids:
            ros += ["-p", f"wheelset.id:={ids[ns]}"]
        plan.append((ns, ros))
    return plan


def run(args: argparse.Namespace) -> int:
    try:
        plan = _plan(args)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    from .sigmask import signals_held  # before the imports that start threads

    with signals_held() as release:  # a signal during start-up stops at release()
        return _spin_all(plan, release)


def _spin_all(plan: list[tuple[str, list[str]]], release: Any) -> int:
    """rclpy.init, every wheelset's two nodes on one executor, spin until shut down."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from ..errors import WheelsetMonitorError
    from .deflection_node import DeflectionNode
    from .frf_monitor_node import FrfMonitorNode
    from .runner import explain_ros_error, freeze_startup_objects

    rclpy.init(args=None)  # SIGINT and SIGTERM shut this context down
    nodes: list[Any] = []
    try:
        executor = SingleThreadedExecutor()
        for ns, ros in plan:
            for cls in (DeflectionNode, FrfMonitorNode):
                try:
                    node = cls(namespace=ns, cli_args=ros)
                except RuntimeError as err:  # rcl refused the arguments (file, -p rule)
                    print(f"error: {ns}: {explain_ros_error(err)}", file=sys.stderr)
                    return 1
                nodes.append(node)
                executor.add_node(node)
                node.get_logger().info(
                    f"started: namespace {ns}, wheelset {node.get_parameter('wheelset.id').value}"
                )
        freeze_startup_objects()
        release()
        executor.spin()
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
