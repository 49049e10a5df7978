"""Lifecycle transitions of both managed nodes: their duration, and memory over many cycles.

For each node (``deflection``, ``frf_monitor``, ``autostart`` false) in this process, over
Fast DDS (localhost):

- the duration of each transition (configure, activate, deactivate, cleanup), in the node
  (``trigger_*``, what the transition itself costs) and through the ``~/change_state`` service
  from another node (what a lifecycle manager waits for: request, transition, response), as
  median and max over ``--cycles`` cycles;
- the resident set size (VmRSS) after 10 warm-up cycles and after ``--cycles`` more, side by
  side, and the Python heap's growth over ``--cycles`` more (tracemalloc, numpy's buffers
  included): a pipeline or timer kept per cycle would show as growth (the RSS of the FRF
  monitor's node wanders by up to about 20 MiB over cycles, the allocator's high-water mark
  over its 1.8 MiB of buffers built and freed, without a trend; the heap shows what is kept).

Run: ``python bench/bench_lifecycle.py [--cycles 100]`` (set ROS_DOMAIN_ID). Target (issue 24):
every transition < 100 ms on the development machine, no growth over 100 cycles.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import time
import tracemalloc
from typing import Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.node import Node
from rclpy.parameter import Parameter

from wheelset_monitor.ros.deflection_node import DeflectionNode
from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

STEPS = ("configure", "activate", "deactivate", "cleanup")
IDS = {
    "configure": Transition.TRANSITION_CONFIGURE,
    "activate": Transition.TRANSITION_ACTIVATE,
    "deactivate": Transition.TRANSITION_DEACTIVATE,
    "cleanup": Transition.TRANSITION_CLEANUP,
}


def rss_kib() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS")


def in_node(node: Any, cycles: int) -> dict[str, list[float]]:
    """Durations [ms] of the node's own transitions (trigger_*)."""
    out: dict[str, list[float]] = {s: [] for s in STEPS}
    for _ in range(cycles):
        for step in STEPS:
            t0 = time.perf_counter()
            ret = getattr(node, f"trigger_{step}")()
            out[step].append(1e3 * (time.perf_counter() - t0))
            assert ret == TransitionCallbackReturn.SUCCESS, (step, ret)
    return out


def via_service(ex: Any, client: Any, cycles: int) -> dict[str, list[float]]:
    """Durations [ms] of ~/change_state calls, request to response."""
    out: dict[str, list[float]] = {s: [] for s in STEPS}
    for _ in range(cycles):
        for step in STEPS:
            req = ChangeState.Request()
            req.transition.id = IDS[step]
            t0 = time.perf_counter()
            fut = client.call_async(req)
            deadline = t0 + 10.0
            while not fut.done():
                if time.perf_counter() > deadline:
                    raise RuntimeError(f"{step}: no answer in 10 s")
                ex.spin_once(timeout_sec=0.01)
            out[step].append(1e3 * (time.perf_counter() - t0))
            assert fut.result().success, step
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100)
    args = ap.parse_args()
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        print(f"{args.cycles} cycles of {', '.join(STEPS)} per node (autostart false)")
        head = f"{'node':12} {'transition':11} {'in node median/max [ms]':>24} "
        print(head + f"{'via service median/max [ms]':>28}")
        mem: list[str] = []
        for cls in (DeflectionNode, FrfMonitorNode):
            node = cls(context=ctx, parameter_overrides=[Parameter("autostart", value=False)])
            peer = Node("bench_lifecycle_manager", context=ctx)
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            ex.add_node(peer)
            client = peer.create_client(
                ChangeState, f"{node.get_fully_qualified_name()}/change_state"
            )
            while not client.service_is_ready():
                ex.spin_once(timeout_sec=0.05)
            in_node(node, 10)  # warm-up
            gc.collect()
            rss0 = rss_kib()
            own = in_node(node, args.cycles)
            gc.collect()
            rss1 = rss_kib()
            srv = via_service(ex, client, args.cycles)
            gc.collect()
            rss2 = rss_kib()
            tracemalloc.start()
            heap0 = tracemalloc.get_traced_memory()[0]
            in_node(node, args.cycles)
            gc.collect()
            heap = tracemalloc.get_traced_memory()[0] - heap0
            tracemalloc.stop()
            name = node.get_name()
            for step in STEPS:
                a, b = own[step], srv[step]
                print(
                    f"{name:12} {step:11} {statistics.median(a):11.2f} / {max(a):8.2f}   "
                    f"{statistics.median(b):13.2f} / {max(b):8.2f}"
                )
            mem.append(
                f"{name:12} RSS after warm-up {rss0 / 1024:7.1f} MiB, after {args.cycles} "
                f"cycles in node {rss1 / 1024:7.1f} MiB ({(rss1 - rss0) / 1024:+.1f}), after "
                f"{args.cycles} via service {rss2 / 1024:7.1f} MiB ({(rss2 - rss1) / 1024:+.1f}); "
                f"heap {heap / 1024:+.1f} KiB over {args.cycles} more"
            )
            ex.shutdown()
            node.destroy_node()
            peer.destroy_node()
        print("\n".join(mem))
    finally:
        rclpy.try_shutdown(context=ctx)


if __name__ == "__main__":
    main()
