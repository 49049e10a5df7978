"""Per-sample messages in blocks: WrenchStamped input taken serialized, JointState output
serialized a block at a time, the exact input stamps kept for the outputs.

The subscriptions are the owner node's (its name, namespace and remapping rules apply), in a
callback group that no executor runs (:class:`TakenByThread`): a thread of the taker waits in
the middleware's wait set and, when input arrives, calls the owner's flush, which takes all that
is queued as one block (at most one block per ``min_period_s``; an executor round per message or
per timer tick would cost 0.1-0.5 ms). A message is taken serialized and only ``header.stamp``
and ``wrench.force.z`` are read from its CDR bytes (about 3 us instead of 25-50 us for a Python
message; any encoding other than plain little-endian CDR goes through rclpy's deserializer).
The exact ``(sec, nanosec)`` of each taken stamp is remembered by its float time, because a
float holds ROS time near 1.8e9 s only to 0.24 us and the outputs carry the input's stamp.

:class:`JointStateRows` serializes JointState messages with fixed names a block at a time: rclpy
serializes one template, and each row is the template with the stamp and the values written at
their offsets (found from the template), published as bytes (``Publisher.publish`` takes a
serialized message) instead of a Python message per sample (about 20 us instead of 50 us each).
"""

from __future__ import annotations

import contextlib
import itertools
import struct
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.callback_groups import CallbackGroup
from rclpy.guard_condition import GuardCondition
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from .managed import own_qos, qos_options

__all__ = [
    "JointStateRows",
    "MessageTaker",
    "SampleTaker",
    "TakenByThread",
    "float64_multiarray",
    "wrench_fields",
]

_STAMPS_KEPT = 100_000  # exact input stamps remembered (about 25 s at 2 kHz)
_CDR_LE = b"\x00\x01"  # encapsulation of plain little-endian CDR
_HEAD = struct.Struct("<iII")  # stamp.sec, stamp.nanosec, frame_id length
_DOUBLE = struct.Struct("<d")


def wrench_fields(raw: bytes) -> tuple[int, int, float]:
    """``(stamp.sec, stamp.nanosec, wrench.force.z)`` of a serialized WrenchStamped."""
    if raw[:2] == _CDR_LE and len(raw) >= 16:
        sec, nsec, n = _HEAD.unpack_from(raw, 4)
        off = 16 + n  # after frame_id; the doubles are aligned to 8 from the end of the
        off += -(off - 4) % 8  # 4-byte encapsulation header; force.z is the third
        if off + 24 <= len(raw):
            return sec, nsec, _DOUBLE.unpack_from(raw, off + 16)[0]
    msg = deserialize_message(raw, WrenchStamped)
    return msg.header.stamp.sec, msg.header.stamp.nanosec, msg.wrench.force.z


class _Dim:
    """A ``MultiArrayDimension`` read from CDR bytes (``label``, ``size``, ``stride``)."""

    __slots__ = ("label", "size", "stride")

    def __init__(self, label: str, size: int, stride: int) -> None:
        self.label, self.size, self.stride = label, size, stride


class _Layout:
    __slots__ = ("data_offset", "dim")

    def __init__(self, dim: list[_Dim], data_offset: int) -> None:
        self.dim, self.data_offset = dim, data_offset


class _Array:
    """A ``Float64MultiArray`` read from CDR bytes: ``layout`` and ``data`` (a read-only
    float64 view of the bytes), what :func:`signals.parse_batch` reads of a message."""

    __slots__ = ("data", "layout")

    def __init__(self, layout: _Layout, data: np.ndarray) -> None:
        self.layout, self.data = layout, data


_U32 = struct.Struct("<I")
_SIZE_STRIDE = struct.Struct("<II")


def float64_multiarray(raw: bytes) -> Any:
    """The ``layout`` and ``data`` of a serialized ``std_msgs/Float64MultiArray`` (plain
    little-endian CDR: the doubles viewed in place, no Python float per value); any other
    encoding, or bytes that do not parse, through rclpy's deserializer (whose message has the
    same fields, or whose error names the fault)."""
    if raw[:2] == _CDR_LE:
        try:
            off = 4
            (n_dims,) = _U32.unpack_from(raw, off)
            off += 4
            if n_dims <= 64:
                dims = []
                for _ in range(n_dims):
                    (n,) = _U32.unpack_from(raw, off)
                    off += 4
                    if n < 1 or off + n > len(raw) or raw[off + n - 1] != 0:
                        raise ValueError("label")
                    label = raw[off : off + n - 1].decode()
                    off += n
                    off += -(off - 4) % 4
                    size, stride = _SIZE_STRIDE.unpack_from(raw, off)
                    off += 8
                    dims.append(_Dim(label, size, stride))
                (data_offset, count) = _SIZE_STRIDE.unpack_from(raw, off)
                off += 8
                off += -(off - 4) % 8  # the doubles are aligned to 8 from the CDR body's start
                if off + 8 * count <= len(raw):
                    data = np.frombuffer(raw, dtype="<f8", count=count, offset=off)
                    return _Array(_Layout(dims, data_offset), data)
        except (struct.error, ValueError, UnicodeDecodeError):
            pass
    return deserialize_message(raw, Float64MultiArray)


class TakenByThread(CallbackGroup):
    """A callback group no executor runs: its subscriptions are left out of every executor's
    wait set (``Executor.can_execute``), and the thread of a :class:`SampleTaker` takes them."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        return None


class _Taker:
    """What both takers share: the thread that calls the owner's flush when input arrives
    (:class:`_Waiter`), and their end (the thread, then the subscriptions)."""

    node: Node
    _waiter: _Waiter | None = None

    def _subscriptions(self) -> list[Any]:
        raise NotImplementedError

    def _forget(self) -> None:
        raise NotImplementedError

    def start(self, flush: Callable[[], None], min_period_s: float) -> None:
        """Call ``flush`` from a thread of this taker when input arrives, at most once every
        ``min_period_s`` (steady clock): the thread sleeps in the middleware's wait (no executor
        round, and no wake-up while no input comes)."""
        self._waiter = _Waiter(self.node, self._subscriptions(), flush, min_period_s)

    @property
    def thread(self) -> threading.Thread | None:
        """The input thread (None before :meth:`start` and after :meth:`destroy`)."""
        return self._waiter.thread if self._waiter is not None else None

    def destroy(self) -> None:
        if self._waiter is not None:
            self._waiter.stop()
            self._waiter = None
        for sub in self._subscriptions():  # the owner's: gone before the owner is
            self.node.destroy_subscription(sub)
        self._forget()


class SampleTaker(_Taker):
    """``contact_force/<side>`` subscriptions of ``owner``, taken on demand (not by callbacks)."""

    def __init__(self, owner: Node, sides: tuple[str, ...], qos: Any) -> None:
        self.node = owner
        self._group = TakenByThread()
        self._waiter: _Waiter | None = None
        self.subs = {
            side: owner.create_subscription(
                WrenchStamped,
                f"contact_force/{side}",
                lambda _: None,
                own_qos(qos),  # each its own: the QoS override parameters apply in place
                raw=True,
                callback_group=self._group,
                qos_overriding_options=qos_options(),
            )
            for side in sides
        }
        self.stamps: dict[float, tuple[int, int]] = {}
        # Set to a list to record, per taken message: (side, time, source and received
        # timestamps [ns, system clock], take call started and returned [s, system clock]), for
        # the latency benchmark.
        self.trace: list[tuple[str, float, int, int, float, float]] | None = None

    def take(self, side: str, limit: int) -> tuple[list[float], list[float]]:
        """Up to ``limit`` queued messages of one side: (times [s], forces [N])."""
        sub = self.subs[side]
        ts: list[float] = []
        vs: list[float] = []
        infos: list[dict[str, int]] = []
        started = time.time()
        with sub.handle:
            for _ in range(limit):
                info = sub.handle.take_message(sub.msg_type, True)
                if info is None:
                    break
                sec, nsec, force = wrench_fields(info[0])
                t = sec + nsec * 1e-9
                self.stamps[t] = (sec, nsec)
                ts.append(t)
                vs.append(force)
                infos.append(info[1])
        if self.trace is not None:
            now = time.time()
            for t, m in zip(ts, infos, strict=True):
                src, recv = m["source_timestamp"], m["received_timestamp"]
                self.trace.append((side, t, src, recv, started, now))
        if len(self.stamps) > _STAMPS_KEPT:  # those of rejected samples: forget the oldest
            for key in list(itertools.islice(self.stamps, len(self.stamps) // 2)):
                del self.stamps[key]
        return ts, vs

    def drop(self, side: str) -> int:
        """Take every queued message of one side without reading it; returns how many."""
        sub = self.subs.get(side)
        if sub is None:
            return 0
        n = 0
        with sub.handle:
            while sub.handle.take_message(sub.msg_type, True) is not None:
                n += 1
        return n

    def _subscriptions(self) -> list[Any]:
        return list(self.subs.values())

    def _forget(self) -> None:
        self.subs = {}


class MessageTaker(_Taker):
    """Subscriptions of ``owner`` (its name, namespace, remapping and QoS override parameters
    apply) whose messages a thread of the taker takes in blocks, in the order they were
    published, instead of an executor round per message (:class:`TakenByThread`)."""

    def __init__(
        self, owner: Node, topics: Sequence[tuple[Any, str, Any, Callable[[bytes], Any] | None]]
    ) -> None:
        """``topics``: (message type, topic, QoS profile, reader) of each subscription; a
        reader (such as :func:`float64_multiarray`) takes its messages serialized and reads
        them from their bytes, None: rclpy's Python messages."""
        self.node = owner
        self._group = TakenByThread()
        self._waiter: _Waiter | None = None
        self._readers = [reader for *_, reader in topics]
        self.subs = [
            owner.create_subscription(
                msg_type,
                topic,
                lambda _: None,
                own_qos(qos),  # each its own: the QoS override parameters apply in place
                raw=reader is not None,
                callback_group=self._group,
                qos_overriding_options=qos_options(),
            )
            for msg_type, topic, qos, reader in topics
        ]

    def take(self, limit: int = 10_000) -> list[tuple[int, Any]]:
        """Every queued message (at most ``limit`` per subscription) as (index of its
        subscription, message), in the order of their source timestamps (the publishers'
        order; stable across topics)."""
        got: list[tuple[int, int, int, Any]] = []
        for k, sub in enumerate(self.subs):
            reader = self._readers[k]
            with sub.handle:
                for n in range(limit):
                    info = sub.handle.take_message(sub.msg_type, reader is not None)
                    if info is None:
                        break
                    msg = info[0] if reader is None else reader(info[0])
                    got.append((int(info[1].get("source_timestamp", 0)), k, n, msg))
        got.sort(key=lambda x: (x[0], x[1], x[2]))
        return [(k, msg) for _, k, _, msg in got]

    def _subscriptions(self) -> list[Any]:
        return list(self.subs)

    def _forget(self) -> None:
        self.subs = []


class _Waiter:
    """The thread of a taker: it waits in the middleware's wait set for ``subs`` (the GIL
    released) and calls ``flush`` when one is ready, at most once every ``min_period_s``
    (input arriving meanwhile joins the block); a failed flush is logged, never the end."""

    def __init__(
        self, node: Node, subs: list[Any], flush: Callable[[], None], min_period_s: float
    ) -> None:
        self.node = node
        self.min_period_s = float(min_period_s)
        self._stop = GuardCondition(None, None, context=node.context)
        self.thread = threading.Thread(target=self._run, args=(subs, flush), daemon=True)
        self.thread.start()

    def _run(self, subs: list[Any], flush: Callable[[], None]) -> None:
        ctx, stop, min_period_s = self.node.context, self._stop, self.min_period_s
        wait_set = _rclpy.WaitSet(len(subs), 1, 0, 0, 0, 0, ctx.handle)
        last = -float("inf")
        while ctx.ok():
            try:
                with contextlib.ExitStack() as handles:
                    for handle in (*(sub.handle for sub in subs), stop.handle, ctx.handle):
                        handles.enter_context(handle)
                    wait_set.clear_entities()
                    for sub in subs:
                        wait_set.add_subscription(sub.handle)
                    wait_set.add_guard_condition(stop.handle)
                    wait_set.wait(200_000_000)  # [ns]; the GIL is released while waiting
                    if wait_set.get_ready_entities("guard_condition"):
                        return
                    if not wait_set.get_ready_entities("subscription"):
                        continue
            except Exception:
                if ctx.ok():
                    raise
                return  # shut down while waiting
            pause = last + min_period_s - time.monotonic()
            if pause > 0.0:
                time.sleep(pause)  # the rate limit: input arriving meanwhile joins this block
            last = time.monotonic()
            try:
                flush()
            except Exception:  # a failed block must not stop the input thread
                log = self.node.get_logger()
                log.error(f"flush failed:\n{traceback.format_exc()}", throttle_duration_sec=1.0)

    def stop(self) -> None:
        self._stop.trigger()
        self.thread.join(timeout=5.0)
        self._stop.destroy()


class JointStateRows:
    """Serialized ``sensor_msgs/JointState`` messages named ``names``, one per row of values."""

    def __init__(self, names: Sequence[str]) -> None:
        k = len(names)
        marks = [1.0 + (i + 1) * 2.0**-40 for i in range(3 * k)]  # distinct, exact doubles
        msg = JointState(name=list(names))
        msg.header.stamp.sec, msg.header.stamp.nanosec = 0x1234567, 0x7654321
        msg.position, msg.velocity, msg.effort = marks[:k], marks[k : 2 * k], marks[2 * k :]
        raw = serialize_message(msg)
        order = "<" if raw[1] & 1 else ">"  # the host's CDR byte order
        ints = np.array([0x1234567, 0x7654321], dtype=f"{order}i4").tobytes()
        heads = [raw.find(ints[i : i + 4]) for i in (0, 4)]
        offsets = [raw.find(np.array(marks[i * k], f"{order}f8").tobytes()) for i in range(3)]
        self.names = ["sec", "nanosec", "position", "velocity", "effort"]
        self._dtype = np.dtype(
            {
                "names": self.names,
                "formats": [f"{order}i4", f"{order}u4"] + [(f"{order}f8", (k,))] * 3,
                "offsets": heads + offsets,
                "itemsize": len(raw),
            }
        )
        if -1 in heads + offsets or deserialize_message(raw, JointState) != msg:
            raise RuntimeError("JointState template: fields not found")
        self._template = np.frombuffer(raw, np.uint8)
        self.width = k

    def rows(self, stamps: Sequence[tuple[int, int]], values: np.ndarray) -> list[bytes]:
        """One serialized message per row: ``stamps`` (sec, nanosec), ``values`` n x 3k
        (position, velocity, effort of each name)."""
        n, size, k = len(stamps), self._template.size, self.width
        buf = np.tile(self._template, (n, 1))
        rec = buf.view(self._dtype).reshape(n)
        if n:
            rec["sec"], rec["nanosec"] = np.asarray(stamps, dtype=np.int64).T
            for i, field in enumerate(self.names[2:]):
                rec[field] = values[:, i * k : (i + 1) * k]
        raw = buf.tobytes()
        return [raw[i * size : (i + 1) * size] for i in range(n)]
