"""Messages of the replay's output bag (rosbags types), built from the pipelines' objects.

The contents are the nodes' (the same FRF table :func:`~wheelset_monitor.monitor.status.frf_table`,
the same JointState slicing :func:`~wheelset_monitor.deflection.status.joint_state_rows`, the
same status objects); only the message classes differ: rosbags' here, rclpy's in the nodes.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..signals import fill_batch_layout, seconds_to_stamp_parts
from ..status import Status
from .io import msg_type, typestore

__all__ = ["BagMessages", "CdrTemplate"]


JOINT_STATE = "sensor_msgs/msg/JointState"
ARRAY = "std_msgs/msg/Float64MultiArray"
_STAMP = struct.Struct("<iI")  # builtin_interfaces/Time in little-endian CDR (int32, uint32)
_INT32 = 2**31


def _find_once(raw: bytes, part: bytes) -> int | None:
    at = raw.find(part)
    return at if at >= 0 and raw.find(part, at + 1) < 0 else None


class CdrTemplate:
    """The CDR bytes of messages of one shape that differ only in a stamp and in float64
    arrays of fixed lengths: each message is a copy of rosbags' serialisation of the first
    with those fields written in.

    ``make(sec, nanosec, arrays)`` builds the rosbags message (``arrays``: one per varying
    field, of lengths ``sizes``); ``stamped``: whether it carries ``sec``/``nanosec``. Where
    the fields lie is found in the bytes rosbags writes for a message with marker values, and
    the first real message is checked against rosbags' own bytes; if anything does not match,
    :attr:`ok` is False and the caller serialises with rosbags (:meth:`fill` then raises).
    """

    def __init__(
        self,
        msgtype: str,
        make: Callable[[int, int, Sequence[NDArray[np.float64]]], Any],
        sizes: Sequence[int],
        stamped: bool,
    ) -> None:
        self.msgtype = msgtype
        self._make = make
        self._sizes = tuple(int(n) for n in sizes)
        rng = np.random.default_rng(20261216)
        markers = [k + rng.uniform(1.0, 2.0, n) for k, n in enumerate(self._sizes)]
        sec, nsec = 1_234_567_891, 987_654_321
        raw = self._rosbags(sec, nsec, markers)
        self._offsets = [_find_once(raw, m.astype("<f8").tobytes()) for m in markers]
        self._stamp = _find_once(raw, _STAMP.pack(sec, nsec)) if stamped else -1
        self._raw = raw
        self.ok = all(o is not None for o in self._offsets) and self._stamp is not None
        self._checked = False

    def _rosbags(self, sec: int, nsec: int, arrays: Sequence[NDArray[np.float64]]) -> bytes:
        return bytes(typestore().serialize_cdr(self._make(sec, nsec, arrays), self.msgtype))

    def fill(self, sec: int, nsec: int, arrays: Sequence[NDArray[np.float64]]) -> bytearray:
        """The CDR bytes of the message with this stamp and these arrays."""
        if not self.ok:
            raise AssertionError("CdrTemplate.fill: the template did not match")
        buf = bytearray(self._raw)
        if self._stamp is not None and self._stamp >= 0:
            _STAMP.pack_into(buf, self._stamp, sec, nsec)
        for off, n, a in zip(self._offsets, self._sizes, arrays, strict=True):
            assert off is not None
            part = np.ascontiguousarray(a, dtype="<f8").reshape(-1)
            if part.size != n:
                raise AssertionError(f"CdrTemplate.fill: {part.size} values, the shape has {n}")
            buf[off : off + 8 * n] = part.data.cast("B")
        if not self._checked:  # the first message: the bytes rosbags would write
            self._checked = True
            if buf != self._rosbags(sec, nsec, arrays):
                self.ok = False
                raise AssertionError("CdrTemplate.fill: the template did not match")
        return buf


class BagMessages:
    """Builders of the output messages; each returns ``(message, log time [ns])``."""

    def __init__(self) -> None:
        t = msg_type
        self.JointState = t("sensor_msgs/msg/JointState")
        self.Header = t("std_msgs/msg/Header")
        self.Time = t("builtin_interfaces/msg/Time")
        self.Array = t("std_msgs/msg/Float64MultiArray")
        self.Layout = t("std_msgs/msg/MultiArrayLayout")
        self.Dim = t("std_msgs/msg/MultiArrayDimension")
        self.Status = t("diagnostic_msgs/msg/DiagnosticStatus")
        self.KeyValue = t("diagnostic_msgs/msg/KeyValue")
        self.DiagArray = t("diagnostic_msgs/msg/DiagnosticArray")
        self._templates: dict[tuple[Any, ...], CdrTemplate] = {}
        self._seen: dict[tuple[Any, ...], int] = {}

    def header(self, t: float) -> tuple[Any, int]:
        """A Header stamped ``t`` [s] and the same time in ns (the log time)."""
        sec, nsec = seconds_to_stamp_parts(t)
        stamp = self.Time(sec=sec, nanosec=nsec)
        return self.Header(stamp=stamp, frame_id=""), sec * 1_000_000_000 + nsec

    def table(self, data: NDArray[np.float64], labels: str | Sequence[str]) -> Any:
        """A labelled Float64MultiArray (rows x columns) of ``data``."""
        msg = self.Array(layout=self.Layout(dim=[], data_offset=0), data=np.empty(0))
        fill_batch_layout(msg, data.shape[0], labels, self.Dim)
        msg.data = np.ascontiguousarray(data).reshape(-1)
        return msg

    def joint_state(self, header: Any, names: list[str], parts: Sequence[Any]) -> Any:
        """A JointState of (position, velocity, effort)."""
        p, v, e = (np.ascontiguousarray(x, dtype=float) for x in parts)
        return self.JointState(header=header, name=names, position=p, velocity=v, effort=e)

    # --- CDR bytes straight from templates (the same bytes; see CdrTemplate) ------------------
    def _template(
        self,
        key: tuple[Any, ...],
        msgtype: str,
        make: Callable[[int, int, Sequence[NDArray[np.float64]]], Any],
        sizes: Sequence[int],
        stamped: bool,
    ) -> CdrTemplate | None:
        """The template of a message shape, made the second time the shape is seen (a shape
        seen once, e.g. a short batch, is not worth one)."""
        tpl = self._templates.get(key)
        if tpl is None:
            if self._seen.get(key, 0) < 1:
                if len(self._seen) > 256:
                    self._seen.clear()
                self._seen[key] = 1
                return None
            if len(self._templates) > 16:
                self._templates.clear()
            tpl = self._templates[key] = CdrTemplate(msgtype, make, sizes, stamped)
        return tpl if tpl.ok else None

    def joint_state_cdr(
        self, t: float, names: Sequence[str], parts: Sequence[NDArray[np.float64]]
    ) -> tuple[bytearray | None, int]:
        """The CDR bytes of :meth:`joint_state` stamped ``t`` (None: not templated, build the
        message) and the log time [ns]."""
        sec, nsec = seconds_to_stamp_parts(t)
        log = sec * 1_000_000_000 + nsec
        if not -_INT32 <= sec < _INT32:  # (rosbags' serialisation says why)
            return None, log
        sizes = tuple(int(np.size(x)) for x in parts)
        names = list(names)

        def make(s: int, ns: int, arrays: Sequence[NDArray[np.float64]]) -> Any:
            header = self.Header(stamp=self.Time(sec=s, nanosec=ns), frame_id="")
            return self.joint_state(header, names, arrays)

        tpl = self._template(("joint", *names, *sizes), JOINT_STATE, make, sizes, True)
        if tpl is None:
            return None, log
        try:
            return tpl.fill(sec, nsec, parts), log
        except AssertionError:
            return None, log

    def table_cdr(self, data: NDArray[np.float64], labels: str) -> bytearray | None:
        """The CDR bytes of :meth:`table` (None: not templated, build the message)."""
        rows, cols = data.shape

        def make(s: int, ns: int, arrays: Sequence[NDArray[np.float64]]) -> Any:
            return self.table(arrays[0].reshape(rows, cols), labels)

        tpl = self._template(("table", labels, rows, cols), ARRAY, make, (rows * cols,), False)
        if tpl is None:
            return None
        try:
            return tpl.fill(0, 0, (data,))
        except AssertionError:
            return None

    def diagnostics(
        self, statuses: Iterable[Status], prefix: str, hardware_id: str, t: float
    ) -> tuple[Any, int]:
        """A DiagnosticArray of ``statuses`` named ``<prefix>: <name>``, stamped ``t``."""
        header, log = self.header(t)
        status = [
            self.Status(
                level=int(st.level),
                name=f"{prefix}: {st.name}",
                message=st.message,
                hardware_id=hardware_id,
                values=[self.KeyValue(key=k, value=v) for k, v in st.to_key_values()],
            )
            for st in statuses
        ]
        return self.DiagArray(header=header, status=status), log
