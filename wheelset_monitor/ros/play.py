"""``wheelset-monitor play BAG``: publish a bag's messages on live topics, with ``/clock``.

For nodes running with ``use_sim_time``: the bag's messages go out as recorded (raw CDR bytes,
no re-serialisation) in log-time order, and ``rosgraph_msgs/Clock`` on ``/clock`` follows the
bag's log time (before the first message, at least every ``--clock-period`` of bag time, after
the last one, and on for ``--tail`` seconds at real time, 2 s by default, so that the timers of
``use_sim_time`` nodes fire once all data is in and lagging subscribers catch up).

``--rate R`` plays R times real time; ``--rate 0`` (or ``--max-rate``) as fast as delivery
allows: messages go out in bursts of ``--burst``, each burst waits until every subscriber has
acknowledged it, and the message rate is capped at ``--max-msg-rate`` (4000 msg/s, what a
Python subscriber takes without loss, docs/performance.md), since an acknowledgement means
"received by DDS", not "processed by the node". To make acknowledgements quick, play's own Fast DDS
writers get a 10 ms heartbeat period (an XML profile in ``FASTRTPS_DEFAULT_PROFILES_FILE``,
unless the user has set one); with the default 3 s period every small burst would wait 3 s.

Publishers are reliable, keep-last with a deep queue (``--depth``, 10000). Before publishing,
play waits (at most ``--wait`` s) until every topic has a subscriber (``--subscribers TOPIC=N``:
N of them; ``/clock=N`` for the clock) and until every subscriber the ROS graph already lists,
on the data topics and on ``/clock``, is matched; at the end it waits (at
most ``--wait`` s) until everything is acknowledged, keeps its publishers ``--linger`` s longer
(1 s: a subscriber loses what it has not taken yet when the writer goes away), then exits
(``--loop``: starts again, and the clock jumps back to the bag's start).

``--topic NAME`` (repeatable) plays only those topics, ``--topic NAME=NEW`` renames one on the
way (e.g. into a namespace: ``--topic /contact_force/batch=/axle_1/contact_force/batch``);
``--namespace NS`` prefixes every topic that is played (``/contact_force/batch`` ->
``/NS/contact_force/batch``). A ``/clock`` topic in the bag is not replayed (play makes its own).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import import_module
from pathlib import Path
from typing import Any

from ..bag.io import BagReader
from ..errors import BagError

__all__ = [
    "PlayStats",
    "ensure_fast_heartbeat",
    "message_class",
    "play",
    "run",
]


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name``; raises BagError if not installed."""
    try:
        pkg, kind, name = msgtype.split("/")
        return getattr(import_module(f"{pkg}.{kind}"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"message type {msgtype}: not available in this ROS install") from None


@dataclass
class PlayStats:
    """What was played: messages per topic (output names), loops, wall time [s]."""

    published: dict[str, int]
    loops: int
    wall_s: float
    bag_s: float
    unmatched: list[str]


def _plan(
    topics: dict[str, str], selection: Sequence[str], namespace: str, bag: str
) -> dict[str, str]:
    """{bag topic: output topic} from ``--topic`` items and ``--namespace``."""
    wanted: dict[str, str | None] = {}
    for item in selection:
        name, sep, new = item.partition("=")
        wanted[name.strip()] = new.strip() if sep else None
    unknown = [t for t in wanted if t not in topics]
    if unknown:
        listing = ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"
        raise BagError(f"bag {bag}: topic(s) {unknown} not in the bag; found: {listing}")
    ns = namespace.strip("/")
    out: dict[str, str] = {}
    for topic in topics:
        if topic == "/clock" or (wanted and topic not in wanted):
            continue
        new = wanted.get(topic) or topic
        if ns and not wanted.get(topic):
            new = f"/{ns}/{new.lstrip('/')}"
        out[topic] = new
    return out


def play(
    bag: str,
    rate: float = 1.0,
    loop: bool = False,
    selection: Sequence[str] = (),
    namespace: str = "",
    wait_s: float = 10.0,
    depth: int = 10000,
    burst: int = 200,
    clock_period_s: float = 0.01,
    max_msg_rate: float = 4000.0,
    tail_s: float = 2.0,
    linger_s: float = 1.0,
    context: Any = None,
    should_stop: Callable[[], bool] | None = None,
    min_subscribers: Mapping[str, int] | None = None,
) -> PlayStats:
    """Publish ``bag`` (see the module docstring). rclpy must be initialised (``context``)."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    if not rate >= 0.0:
        raise BagError(f"--rate: must be >= 0, got {rate!r}")
    if depth < 1 or burst < 1:
        raise BagError(f"--depth/--burst: must be >= 1, got {depth}/{burst}")
    qos = QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        durability=DurabilityPolicy.VOLATILE,
    )
    t_wall0 = time.monotonic()
    published: dict[str, int] = {}
    loops = 0
    bag_s = 0.0
    ended = False  # Ctrl-C after the last message
    with BagReader(bag) as reader:
        types = {t: s.msgtype for t, s in reader.topics.items()}
        plan = _plan(types, selection, namespace, bag)
        node = Node(f"wheelset_play_{os.getpid()}", context=context)
        try:
            pubs = {
                topic: node.create_publisher(message_class(types[topic]), new, qos)
                for topic, new in plan.items()
            }
            clock_pub = node.create_publisher(Clock, "/clock", qos)
            published = dict.fromkeys(plan.values(), 0)
            need = dict(min_subscribers or {})
            clock_need = need.pop("/clock", 0)
            for name in need:
                if name not in plan.values():
                    raise BagError(
                        f"--subscribers: topic {name!r} is not played (played: "
                        f"{sorted(plan.values(), key=str)} and /clock)"
                    )

            def matched(pub: Any, topic: str, at_least: int) -> bool:
                # At least N, and every subscription the graph already knows of: the graph can
                # list a reader before the writer has matched it.
                return bool(
                    pub.get_subscription_count() >= max(at_least, node.count_subscribers(topic))
                )

            # Every subscriber must be matched before the first message: a volatile writer
            # sends only to matched readers, so a node matched late misses the start. That
            # holds for /clock as for the data (a use_sim_time node or a listener matched late
            # misses the first ticks): play waits on /clock too.
            _wait_until(
                lambda: (
                    all(matched(p, plan[t], need.get(plan[t], 1)) for t, p in pubs.items())
                    and matched(clock_pub, "/clock", clock_need)
                ),
                wait_s,
            )
            unmatched = [plan[t] for t, p in pubs.items() if p.get_subscription_count() == 0]
            clock = Clock()

            def tick(t_ns: int) -> None:
                clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 1_000_000_000)
                clock_pub.publish(clock)

            period_ns = max(1, int(clock_period_s * 1e9))
            while True:
                start_ns = reader.start_ns
                tick(start_ns)
                wall0 = time.monotonic()
                last_clock = start_ns
                t_ns = start_ns
                for sent, (topic, _, t_ns, raw) in enumerate(reader.raw_messages(list(plan)), 1):
                    if should_stop is not None and should_stop():
                        break
                    if rate > 0.0:
                        due = wall0 + (t_ns - start_ns) * 1e-9 / rate
                        delay = due - time.monotonic()
                        if delay > 0:
                            # Keep /clock moving while waiting for the next message.
                            while t_ns - last_clock > period_ns and delay > 0:
                                last_clock += period_ns
                                due_c = wall0 + (last_clock - start_ns) * 1e-9 / rate
                                time.sleep(max(0.0, due_c - time.monotonic()))
                                tick(last_clock)
                                delay = due - time.monotonic()
                            if delay > 0:
                                time.sleep(delay)
                    if t_ns - last_clock >= period_ns or t_ns < last_clock:
                        tick(t_ns)
                        last_clock = t_ns
                    pubs[topic].publish(raw if isinstance(raw, bytes) else bytes(raw))
                    published[plan[topic]] += 1
                    if rate == 0.0 and sent % burst == 0:
                        for p in pubs.values():
                            p.wait_for_all_acked(_duration(wait_s))
                        if max_msg_rate > 0.0:
                            delay = wall0 + sent / max_msg_rate - time.monotonic()
                            if delay > 0:
                                time.sleep(delay)
                tick(t_ns)
                # Let /clock run on at real time: timers of use_sim_time nodes fire after the
                # last data, and subscribers that lag get the time to take what they were sent
                # before play's writers go away (a node 0.6 s behind lost its last batches).
                pace = 1.0
                wall_tail = time.monotonic()
                bag_s = (reader.end_ns - reader.start_ns) * 1e-9
                loops += 1
                # Every message was published: Ctrl-C from here on only ends the courtesy
                # tail and linger, a clean end (exit 0).
                try:
                    for k in range(1, math.ceil(tail_s / clock_period_s - 1e-9) + 1):
                        if should_stop is not None and should_stop():
                            break
                        delay = wall_tail + k * clock_period_s / pace - time.monotonic()
                        if delay > 0:
                            time.sleep(delay)
                        tick(t_ns + k * period_ns)
                except KeyboardInterrupt:
                    ended = True
                if ended or not loop or (should_stop is not None and should_stop()):
                    break
            if not ended:
                for p in [*pubs.values(), clock_pub]:
                    p.wait_for_all_acked(_duration(wait_s))
                # Acknowledged is not taken: a subscriber loses what it has not taken yet when
                # the writer goes away (observed with Fast DDS), so the writers stay longer.
                with contextlib.suppress(KeyboardInterrupt):
                    time.sleep(max(0.0, linger_s))
        finally:
            node.destroy_node()
    return PlayStats(published, loops, time.monotonic() - t_wall0, bag_s, unmatched)


_HEARTBEAT_XML = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="wheelset_play_publisher" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
    </times>
  </publisher>
</profiles>
"""


def ensure_fast_heartbeat() -> None:
    """Give this process's Fast DDS writers a 10 ms heartbeat (before rclpy.init)."""
    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"):
        return
    import tempfile

    path = Path(tempfile.gettempdir()) / f"wheelset_play_{os.getuid()}_heartbeat.xml"
    if not path.is_file() or path.read_text() != _HEARTBEAT_XML:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(_HEARTBEAT_XML)
        tmp.replace(path)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(path)


def _duration(seconds: float) -> Any:
    from rclpy.duration import Duration

    return Duration(nanoseconds=int(seconds * 1e9))


def _parse_subscribers(specs: Sequence[str]) -> dict[str, int]:
    """``["/a/topic=2", ...]`` -> ``{"/a/topic": 2}`` (BagError naming a bad spec)."""
    out: dict[str, int] = {}
    for spec in specs:
        name, sep, count = spec.rpartition("=")
        try:
            n = int(count)
        except ValueError:
            n = -1
        if not sep or not name or n < 1:
            raise BagError(f"--subscribers: expected TOPIC=N with N >= 1, got {spec!r}")
        out[name if name.startswith("/") else f"/{name}"] = n
    return out


def _wait_until(condition: Callable[[], bool], timeout_s: float) -> bool:
    """Poll ``condition`` (graph state, updated by rclpy's own threads) for ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ensure_fast_heartbeat()
    rate = 0.0 if args.max_rate else float(args.rate)
    ctx = Context()
    # Python's own SIGINT handling: Ctrl-C raises KeyboardInterrupt in the playback loop (rclpy's
    # handler would only shut the context down, which the loop does not watch while sleeping).
    rclpy.init(context=ctx, signal_handler_options=SignalHandlerOptions.NO)
    try:
        stats = play(
            args.bag,
            rate=rate,
            loop=args.loop,
            selection=args.topic,
            namespace=args.namespace,
            wait_s=args.wait,
            depth=args.depth,
            burst=args.burst,
            clock_period_s=args.clock_period,
            max_msg_rate=args.max_msg_rate,
            tail_s=args.tail,
            linger_s=args.linger,
            context=ctx,
            should_stop=lambda: not ctx.ok(),
            min_subscribers=_parse_subscribers(args.subscribers),
        )
    except KeyboardInterrupt:
        print(f"play {args.bag}: interrupted", file=sys.stderr)
        return 0 if args.loop else 1
    finally:
        rclpy.try_shutdown(context=ctx)
    if not args.quiet:
        total = sum(stats.published.values())
        print(
            f"played {args.bag}: {total} messages on {len(stats.published)} topics, "
            f"{stats.bag_s:.3f} s of bag time in {stats.wall_s:.3f} s wall"
            + (f" ({stats.loops} loops)" if stats.loops > 1 else ""),
            file=sys.stderr,
        )
        if stats.unmatched:
            print(f"warning: no subscriber on {stats.unmatched}", file=sys.stderr)
    return 0
