"""Per-sample WrenchStamped input taken in blocks, with the exact stamps kept for the outputs.

The subscriptions live on a helper node that no executor spins: the owner's timer takes their
queued messages directly (one wake-up per period instead of an executor round, about 100 us,
per message). The exact ``(sec, nanosec)`` of each taken stamp is remembered by its float time,
because a float holds ROS time near 1.8e9 s only to 0.24 us and the outputs carry the input's
stamp.
"""

from __future__ import annotations

import itertools
import time
from typing import Any

from geometry_msgs.msg import WrenchStamped
from rclpy.node import Node

__all__ = ["SampleTaker"]

_STAMPS_KEPT = 100_000  # exact input stamps remembered (about 25 s at 2 kHz)


class SampleTaker:
    """``contact_force/<side>`` subscriptions of ``owner``'s namespace, taken on demand."""

    def __init__(self, owner: Node, sides: tuple[str, ...], qos: Any) -> None:
        self.node = Node(
            f"{owner.get_name()}_samples",
            namespace=owner.get_namespace(),
            context=owner.context,
            start_parameter_services=False,
        )
        self.subs = {
            side: self.node.create_subscription(
                WrenchStamped, f"contact_force/{side}", lambda _: None, qos
            )
            for side in sides
        }
        self.stamps: dict[float, tuple[int, int]] = {}
        # Set to a list to record, per taken message: (side, time, source and received
        # timestamps [ns, system clock], taken [s, system clock]) (the latency benchmark).
        self.trace: list[tuple[str, float, int, int, float]] | None = None

    def take(self, side: str, limit: int) -> tuple[list[float], list[float]]:
        """Up to ``limit`` queued messages of one side: (times [s], forces [N])."""
        sub = self.subs[side]
        ts: list[float] = []
        vs: list[float] = []
        infos: list[dict[str, int]] = []
        with sub.handle:
            for _ in range(limit):
                info = sub.handle.take_message(sub.msg_type, False)
                if info is None:
                    break
                stamp = info[0].header.stamp
                t = stamp.sec + stamp.nanosec * 1e-9
                self.stamps[t] = (stamp.sec, stamp.nanosec)
                ts.append(t)
                vs.append(info[0].wrench.force.z)
                infos.append(info[1])
        if self.trace is not None:
            now = time.time()
            for t, m in zip(ts, infos, strict=True):
                self.trace.append((side, t, m["source_timestamp"], m["received_timestamp"], now))
        if len(self.stamps) > _STAMPS_KEPT:  # those of rejected samples: forget the oldest
            for key in list(itertools.islice(self.stamps, len(self.stamps) // 2)):
                del self.stamps[key]
        return ts, vs

    def destroy(self) -> None:
        self.node.destroy_node()
