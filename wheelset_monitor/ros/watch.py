"""``wheelset-monitor watch [NAMESPACE]``: the monitor's ``/diagnostics`` as a live table.

One row per status (``<node>: mode_1``, ``mode_2``, ``ratio``, ``inputs``, the deflection node's
status) with its level, frequency, shift, sigma, method, verdict and the message (the reason).
The table is redrawn on each ``DiagnosticArray`` (cleared on a terminal, appended otherwise).
``--once`` / ``--count N`` stop after one / N arrays (for scripts and tests); ``--timeout S``
ends with one ``error:`` line when nothing arrived. Without NAMESPACE every wheelset is shown.

rclpy is imported when the verb runs: without it the command line says so in one line.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

from ..errors import WheelsetMonitorError
from ..status import LEVEL_NAMES

__all__ = ["Row", "format_table", "run"]

#: KeyValues shown as columns: (key, header, width).
COLUMNS: tuple[tuple[str, str, int], ...] = (
    ("frequency_hz", "freq Hz", 10),
    ("baseline_hz", "base Hz", 10),
    ("shift_percent", "shift %", 8),
    ("sigma_hz", "sigma Hz", 9),
    ("method", "method", 11),
    ("verdict", "verdict", 7),
)


@dataclass
class Row:
    """One status as last received."""

    name: str
    level: int
    message: str
    values: dict[str, str] = field(default_factory=dict)


def _level_name(level: int) -> str:
    return LEVEL_NAMES[level] if 0 <= level < len(LEVEL_NAMES) else f"level {level}"


def _short(value: str, width: int) -> str:
    try:
        x = float(value)
    except ValueError:
        return value[:width]
    if x != x:  # nan
        return "-"
    return f"{x:.{max(1, width - 6)}g}" if abs(x) >= 1e5 else f"{x:.4f}"[:width]


def format_table(rows: Mapping[str, Row], title: str = "") -> str:
    """The table of ``rows`` (by status name), sorted by name."""
    name_w = max([len("status")] + [len(n) for n in rows])
    head = f"{'status':<{name_w}}  {'level':<6}"
    for _, h, w in COLUMNS:
        head += f" {h:>{w}}"
    lines = ([title] if title else []) + [head + "  reason", "-" * (len(head) + 8)]
    for name in sorted(rows):
        r = rows[name]
        line = f"{name:<{name_w}}  {_level_name(r.level):<6}"
        for key, _, w in COLUMNS:
            line += f" {_short(r.values.get(key, ''), w):>{w}}"
        lines.append(f"{line}  {r.message}")
    return "\n".join(lines)


def _in_namespace(name: str, namespace: str) -> bool:
    if namespace == "/":
        return True
    return name.startswith(namespace.rstrip("/") + "/")


def run(args: argparse.Namespace) -> int:
    namespace = "/" + str(args.namespace).strip("/") if args.namespace != "/" else "/"
    count = 1 if args.once else args.count
    if count is not None and count < 1:
        raise WheelsetMonitorError(f"--count: expected a number of tables >= 1, got {count}")
    timeout = args.timeout if args.timeout is not None else (30.0 if count else None)
    if timeout is not None and not timeout > 0.0:
        raise WheelsetMonitorError(f"--timeout: expected seconds > 0, got {timeout}")

    import rclpy  # the ROS part: a missing rclpy is one error line (cli.main)
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from .common import level_int

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rows: dict[str, Row] = {}
    shown = 0
    tty = sys.stdout.isatty()
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = Node(f"wheelset_watch_{os.getpid()}", context=ctx)
        fresh: list[bool] = [False]

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if _in_namespace(st.name, namespace):
                    rows[st.name] = Row(
                        st.name,
                        level_int(st.level),
                        st.message,
                        {kv.key: kv.value for kv in st.values},
                    )
                    fresh[0] = True

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        start = time.monotonic()
        while count is None or shown < count:
            executor.spin_once(timeout_sec=0.1)
            if fresh[0]:
                fresh[0] = False
                shown += 1
                stamp = time.strftime("%H:%M:%S")
                table = format_table(rows, f"{namespace}  /diagnostics  {stamp}")
                sys.stdout.write(("\x1b[H\x1b[2J" if tty else "") + table + "\n\n")
                sys.stdout.flush()
            elif shown == 0 and timeout is not None and time.monotonic() - start > timeout:
                raise WheelsetMonitorError(
                    f"watch {namespace}: no /diagnostics from a node in it within {timeout:g} s "
                    f"(ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')})"
                )
        executor.shutdown()
        node.destroy_node()
    except KeyboardInterrupt:
        return 0
    finally:
        rclpy.try_shutdown(context=ctx)
    return 0
