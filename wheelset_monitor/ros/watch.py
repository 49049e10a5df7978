"""``wheelset-monitor watch [NAMESPACE]``: the monitor's ``/diagnostics`` as a live table.

One row per status (``<node>: mode_1``, ``mode_2``, ``ratio``, ``inputs``, the deflection node's
status) with its level, frequency, shift, sigma, method, verdict and the message (the reason).
A table is a complete picture: it is drawn once every node of the namespace that publishes
``/diagnostics`` (from the ROS graph and from what arrived) was heard since the last table
(cleared on a terminal, appended otherwise); the nodes still waited for are named on stderr.
The first table waits ``--discovery S`` (3.5 s) for discovery; ``--expect NODE`` names a node
every table must have, found or not (deterministic, for scripts that know what runs).
``--once`` / ``--count N`` stop after one / N tables (for scripts and tests); ``--timeout S``
ends with one ``error:`` line when nothing arrived (naming nodes that run but publish nothing,
e.g. under ``use_sim_time`` after ``/clock`` stopped), or with the table so far and the nodes
not heard. Without NAMESPACE every wheelset is shown. Ctrl-C and SIGTERM end it with exit 0.

rclpy is imported when the verb runs: without it the command line says so in one line.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ..errors import WheelsetMonitorError
from ..status import LEVEL_NAMES

__all__ = ["Row", "format_table", "printable", "run"]

#: Live (no --once/--count): a table is drawn at least this often [s] while something arrives,
#: naming the nodes not heard since the last one.
DRAW_AFTER_S = 5.0
#: The first table waits at least this long [s] after the watch starts (``--discovery``): the
#: nodes of the namespace are found in the ROS graph as discovery goes on (on an idle loopback
#: within about a second), and a node not discovered yet cannot be waited for. Fast DDS sends a
#: participant's first announcements within 0.5 s and then one every 3 s: a node whose first
#: ones a loaded machine lost is found at the next, within 3 s (a CI run missed one at 2 s).
#: ``--expect NODE`` makes the wait deterministic.
DISCOVERY_S = 3.5
#: ... and until no new node of the namespace appeared in the graph for this long [s] (under
#: load discovery trickles in).
GRAPH_SETTLE_S = 1.0
#: How often [s] the nodes still waited for are named on stderr.
NOTE_EVERY_S = 5.0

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


_CONTROL = {c: f"\\x{c:02x}" for c in (*range(0x20), 0x7F, *range(0x80, 0xA0))}


def printable(text: str) -> str:
    """``text`` with every control character (C0, DEL, C1: ESC, BEL, CR, the CSI of
    terminal escapes) written as ``\\xNN``: a status message from any node on the domain
    must not move the cursor, clear the screen or retitle the terminal of the person who
    watches. Tabs and newlines become escapes too (one status, one line)."""
    return text.translate(_CONTROL)


def format_table(rows: Mapping[str, Row], title: str = "") -> str:
    """The table of ``rows`` (by status name), sorted by name; every text from the wire
    through :func:`printable`."""
    rows = {
        printable(n): Row(
            printable(r.name),
            r.level,
            printable(r.message),
            {k: printable(v) for k, v in r.values.items()},
        )
        for n, r in rows.items()
    }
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


def _source(status_name: str) -> str:
    """The node a status comes from: ``/axle_1/frf_monitor`` of ``/axle_1/frf_monitor: mode_1``."""
    return status_name.split(": ", 1)[0]


class _Picture:
    """Which nodes of the namespace publish ``/diagnostics`` (from the graph and from what
    arrived) and which of them were heard since the last table: a table is complete when every
    one was."""

    def __init__(self) -> None:
        self.known: set[str] = set()
        self.heard: set[str] = set()

    def missing(self) -> list[str]:
        return sorted(self.known - self.heard)

    def complete(self) -> bool:
        return bool(self.heard) and not self.missing()


def _publishers(node: Any, namespace: str, me: str) -> set[str]:
    """Fully qualified names of the nodes publishing /diagnostics in ``namespace``."""
    out: set[str] = set()
    for info in node.get_publishers_info_by_topic("/diagnostics"):
        ns = info.node_namespace.rstrip("/")
        fq = f"{ns}/{info.node_name}"
        if fq != me and _in_namespace(fq, namespace):
            out.add(fq)
    return out


def _graph_hint(node: Any, namespace: str, me: str) -> str:
    """For a watch that heard nothing: the nodes of the namespace that run but publish nothing
    (their timers run on ROS time: with use_sim_time they stop when /clock stops)."""
    names = sorted(
        f"{ns.rstrip('/')}/{name}"
        for name, ns in node.get_node_names_and_namespaces()
        if _in_namespace(f"{ns.rstrip('/')}/{name}", namespace)
        and f"{ns.rstrip('/')}/{name}" != me
    )
    if not names:
        return ""
    return (
        f"; nodes {', '.join(names)} run but published nothing (with use_sim_time a node's "
        f"timers stop when /clock stops: after play ended, or without play --clock)"
    )


def _qualified(name: str, namespace: str) -> str:
    """``--expect`` NAME as a fully qualified node name (relative names are in ``namespace``)."""
    name = name.strip()
    if not name or any(c.isspace() for c in name) or name.endswith("/"):
        raise WheelsetMonitorError(f"--expect: expected a node name, got {name!r}")
    if name.startswith("/"):
        if not _in_namespace(name, namespace):
            raise WheelsetMonitorError(
                f"--expect: node {name!r} is not in the watched namespace {namespace!r}"
            )
        return name
    return f"{namespace.rstrip('/')}/{name}"


def _on_sigterm(signum: int, frame: object) -> None:
    """SIGTERM: stop as on Ctrl-C (exit 0)."""
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    namespace = "/" + str(args.namespace).strip("/") if args.namespace != "/" else "/"
    count = 1 if args.once else args.count
    if count is not None and count < 1:
        raise WheelsetMonitorError(f"--count: expected a number of tables >= 1, got {count}")
    timeout = args.timeout if args.timeout is not None else (30.0 if count else None)
    if timeout is not None and not timeout > 0.0:
        raise WheelsetMonitorError(f"--timeout: expected seconds > 0, got {timeout}")
    discovery = DISCOVERY_S if args.discovery is None else args.discovery
    if not 0.0 <= discovery < 3600.0:
        raise WheelsetMonitorError(f"--discovery: expected seconds in [0, 3600), got {discovery}")
    expected = {_qualified(n, namespace) for n in args.expect}

    import rclpy  # the ROS part: a missing rclpy is one error line (cli.main)
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions

    from .common import level_int

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    # Ctrl-C and SIGTERM end the watch cleanly (exit 0), also when started with SIGINT ignored
    # (a background job, nohup: Python keeps an inherited SIG_IGN) and without rclpy's handlers
    # (which end the process with 143 on SIGTERM).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _on_sigterm)
    rows: dict[str, Row] = {}
    picture = _Picture()
    picture.known |= expected
    shown = 0
    tty = sys.stdout.isatty()
    ctx = Context()
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = Node(f"wheelset_watch_{os.getpid()}", context=ctx)
        me = node.get_fully_qualified_name()

        def on_diag(msg: DiagnosticArray) -> None:
            for st in msg.status:
                if _in_namespace(st.name, namespace):
                    rows[st.name] = Row(
                        st.name,
                        level_int(st.level),
                        st.message,
                        {kv.key: kv.value for kv in st.values},
                    )
                    picture.heard.add(_source(st.name))
                    picture.known.add(_source(st.name))

        node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        start = time.monotonic()
        round_start = start  # since the last table
        last_note = start
        graph_changed = start  # when the last /diagnostics publisher of the namespace appeared
        while count is None or shown < count:
            executor.spin_once(timeout_sec=0.1)
            now = time.monotonic()
            found = _publishers(node, namespace, me)
            if not found <= picture.known:
                picture.known |= found
                graph_changed = now
            waited = now - round_start
            # A complete picture: every node of the namespace heard since the last table. Live
            # (no --once/--count) a table is also drawn after DRAW_AFTER_S with what came.
            partial_due = count is None and picture.heard and waited > DRAW_AFTER_S
            settled = shown > 0 or (
                now - start >= discovery and now - graph_changed >= GRAPH_SETTLE_S
            )
            if (settled and picture.complete()) or partial_due:
                shown += 1
                stamp = time.strftime("%H:%M:%S")
                title = f"{namespace}  /diagnostics  {stamp}"
                if picture.missing():
                    title += f"  (waiting for {', '.join(picture.missing())})"
                table = format_table(rows, title)
                sys.stdout.write(("\x1b[H\x1b[2J" if tty else "") + table + "\n\n")
                sys.stdout.flush()
                picture.heard = set()
                round_start = last_note = now
                continue
            if picture.heard and picture.missing() and now - last_note > NOTE_EVERY_S:
                last_note = now
                print(
                    f"watch: waiting for /diagnostics from {', '.join(picture.missing())}",
                    file=sys.stderr,
                )
            if timeout is not None and waited > timeout:
                missing = picture.missing()
                if shown == 0 and not rows:
                    raise WheelsetMonitorError(
                        f"watch {namespace}: no /diagnostics from a node in it within "
                        f"{timeout:g} s (ROS_DOMAIN_ID {os.environ.get('ROS_DOMAIN_ID', '0')})"
                        + _graph_hint(node, namespace, me)
                    )
                if missing:
                    sys.stdout.write(format_table(rows, f"{namespace}  (incomplete)") + "\n\n")
                    sys.stdout.flush()
                    raise WheelsetMonitorError(
                        f"watch {namespace}: no /diagnostics from {', '.join(missing)} within "
                        f"{timeout:g} s (the table above has the others)"
                    )
        executor.shutdown()
        node.destroy_node()
    except KeyboardInterrupt:
        return 0
    finally:
        rclpy.try_shutdown(context=ctx)
    return 0
