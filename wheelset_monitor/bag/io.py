"""rosbags adapter: open, inspect, stream and write ROS 2 bags (sqlite3 and mcap).

Reading uses ``rosbags.rosbag2.Reader``: a bag directory with ``metadata.yaml`` (any version
rosbag2 wrote, split over several files or not) or a bare ``.db3`` / ``.mcap`` file. Messages
come in bag (log) time order, one at a time, so memory stays bounded however long the bag is;
they are deserialised with the Jazzy typestore (bags from older recorders carry no message
definitions) and converted to numbers by :mod:`..signals.messages`, the same functions the
nodes use. Which topics are the inputs: :mod:`.topics` (its names are importable from here too).

Every failure (missing file, truncated or corrupt storage, unreadable metadata, a message that
does not deserialise, missing topics, wrong types) raises :class:`BagError` naming the file, the
topic and the value.
"""

from __future__ import annotations

import contextlib
import heapq
import os
import shutil
import sqlite3
import stat
import struct
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import BagError, InputError
from ..signals.messages import BATCH_LABELS, imu_accel_z, parse_columns, wrench_force_z
from .topics import (
    ARRAY,
    IMU,
    ROLES,
    WRENCH,
    InputTopics,
    TopicSummary,
    parse_topic_overrides,
    select_inputs,
)

__all__ = [
    "ARRAY",
    "IMU",
    "ROLES",
    "STORAGES",
    "WRENCH",
    "BagReader",
    "BagWriter",
    "InputTopics",
    "SignalBlock",
    "Storage",
    "detect_storage",
    "iter_signal_blocks",
    "parse_topic_overrides",
    "sample_rate",
    "select_inputs",
    "staged_path",
    "typestore",
    "write_text_atomic",
]

Storage = Literal["sqlite3", "mcap"]
STORAGES: tuple[str, str] = ("sqlite3", "mcap")

_TYPESTORE: Any = None


def typestore() -> Any:
    """The rosbags typestore of ROS 2 Jazzy (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        from rosbags.typesys import Stores, get_typestore

        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


def detect_storage(path: Path) -> Storage:
    """Storage format of a bag directory or bare file (by metadata or suffix)."""
    if path.is_file():
        return "mcap" if path.suffix == ".mcap" else "sqlite3"
    meta = path / "metadata.yaml"
    try:
        text = meta.read_text(encoding="utf-8")
    except OSError:
        return "sqlite3"
    return "mcap" if "storage_identifier: mcap" in text else "sqlite3"


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def refuse_special_files(p: Path) -> None:
    """:class:`BagError` when the bag ``p`` (a file, or a directory's ``metadata.yaml`` and
    storage files) is a FIFO, socket or device: opening one blocks until a writer comes (a
    replay or fleet that hangs in silence), or reads without end."""
    if p.is_dir():
        names = [
            q for q in p.iterdir() if q.name == "metadata.yaml" or q.suffix in (".db3", ".mcap")
        ]
    else:
        names = [p]
    for q in sorted(names):
        try:
            mode = q.stat().st_mode
        except OSError:
            continue  # a dangling link: the reader names it
        if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
            raise BagError(f"bag {p}: {q.name} is {_kind(mode)}, not a regular file")


class BagReader:
    """A bag opened for reading (context manager). Raises :class:`BagError` naming the file.

    ``path``: a bag directory (``metadata.yaml``) or a bare ``.db3``/``.mcap`` file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._reader: Any = None
        self.storage: Storage = "sqlite3"

    def __enter__(self) -> BagReader:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def open(self) -> None:
        from rosbags.rosbag2 import Reader

        p = self.path
        if not p.exists():
            raise BagError(f"bag {p}: no such file or directory")
        refuse_special_files(p)
        if p.is_dir() and not (p / "metadata.yaml").is_file():
            inside = sorted(q.name for q in p.iterdir())[:10]
            raise BagError(f"bag {p}: not a bag directory (no metadata.yaml; found {inside})")
        if p.is_file() and p.suffix not in (".db3", ".mcap"):
            raise BagError(
                f"bag {p}: unrecognised file type {p.suffix!r} "
                "(expected a bag directory, a .db3 or a .mcap file)"
            )
        try:
            reader = Reader(p)
            reader.open()
        except Exception as err:
            raise BagError(f"bag {p}: cannot be opened ({_describe(err)})") from err
        self._reader = reader
        self.storage = detect_storage(p)

    def close(self) -> None:
        if self._reader is not None:
            reader, self._reader = self._reader, None
            try:
                reader.close()
            except Exception as err:
                raise BagError(f"bag {self.path}: error on close ({_describe(err)})") from err

    @property
    def reader(self) -> Any:
        if self._reader is None:
            raise BagError(f"bag {self.path}: not open")
        return self._reader

    @property
    def topics(self) -> dict[str, TopicSummary]:
        """Topic name -> (message type, message count) as the bag's index says."""
        out: dict[str, TopicSummary] = {}
        for conn in self.reader.connections:
            prev = out.get(conn.topic)
            count = int(conn.msgcount) + (prev.count if prev else 0)
            out[conn.topic] = TopicSummary(conn.msgtype, count)
        return out

    @property
    def message_count(self) -> int:
        return int(self.reader.message_count)

    @property
    def start_ns(self) -> int:
        return int(self.reader.start_time)

    @property
    def end_ns(self) -> int:
        return int(self.reader.end_time)

    def raw_messages(
        self, topics: Sequence[str] | None = None
    ) -> Iterator[tuple[str, str, int, bytes]]:
        """(topic, msgtype, log time [ns], CDR bytes) in log-time order; all topics if None."""
        reader = self.reader
        try:
            for conn, t_ns, raw in self._merged(reader, topics):
                yield conn.topic, conn.msgtype, int(t_ns), raw
        except (BagError, GeneratorExit):
            raise
        except Exception as err:
            raise BagError(
                f"bag {self.path}: cannot read messages, the storage is truncated or corrupt "
                f"({_describe(err)})"
            ) from err

    @staticmethod
    def _merged(reader: Any, topics: Sequence[str] | None) -> Iterator[tuple[Any, int, bytes]]:
        """Messages of every storage file, merged by log time.

        rosbags' directory reader matches the connections of metadata.yaml to those stored in
        each file by QoS too, and bags of older rosbag2 versions store other QoS values in the
        file than in metadata.yaml (e.g. deadline 0 vs. 2^31 - 1 s): it then yields nothing.
        Reading each storage file with its own connections avoids that.
        """
        storages = getattr(reader.storage, "storages", None)
        if storages is None:  # a bare .db3 / .mcap file
            storages = [reader.storage]
        iters = []
        for storage in storages:
            conns = [c for c in storage.connections if topics is None or c.topic in topics]
            if conns:
                iters.append(storage.messages(conns))
        if not iters:
            return
        merged = iters[0] if len(iters) == 1 else heapq.merge(*iters, key=lambda m: m[1])
        if getattr(reader.storage.metadata, "compression_mode", None) == "message":
            from rosbags.rosbag2.reader import zstd

            for conn, t_ns, raw in merged:
                yield conn, t_ns, zstd.decompress(raw)
        else:
            yield from merged

    def messages(self, topics: Sequence[str] | None = None) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time [ns], deserialised message) in log-time order."""
        for topic, msgtype, t_ns, raw in self.raw_messages(topics):
            yield topic, t_ns, self.deserialize(topic, msgtype, t_ns, raw)

    def deserialize(self, topic: str, msgtype: str, t_ns: int, raw: bytes) -> Any:
        """One message of :meth:`raw_messages`, deserialised (:class:`BagError` if it does
        not deserialise as ``msgtype``)."""
        try:
            return typestore().deserialize_cdr(raw, msgtype)
        except Exception as err:
            raise BagError(
                f"bag {self.path}: topic {topic}: message at {t_ns} ns does not "
                f"deserialise as {msgtype} ({_describe(err)})"
            ) from err


def _describe(err: BaseException) -> str:
    text = str(err).strip() or type(err).__name__
    if isinstance(err, sqlite3.Error):
        return f"sqlite3: {text}"
    return text


# --- reading the inputs ---------------------------------------------------------------------


@dataclass(frozen=True)
class SignalBlock:
    """Samples of one signal from one message, in message order.

    ``signal``: "force" [N] or "accel" [m/s^2]; ``side``: "both" (a batch: ``values`` (N, 2)
    left, right), "left" or "right" (a per-sample message: ``values`` (1, 1)). ``t`` (N,) [s],
    stamps from the message (header.stamp or the batch's t column); ``log_ns`` the bag's
    record time [ns]; ``msg`` the deserialised message (for adapters that want the message;
    None for a batch read straight from its bytes, see :func:`iter_signal_blocks`).
    """

    signal: str
    side: str
    topic: str
    log_ns: int
    t: NDArray[np.float64]
    values: NDArray[np.float64]
    msg: Any


def iter_signal_blocks(reader: BagReader, inputs: InputTopics) -> Iterator[SignalBlock | str]:
    """Stream the input topics as :class:`SignalBlock`, in bag time order.

    A message that does not parse (layout, sizes) is not fatal: it yields a ``str`` that names
    the topic and the fault (the caller counts it as rejected), as a node would log and go on.
    A batch message whose CDR bytes before its data are those of the last good message of its
    topic (the same layout, labels and size) is read straight from its bytes, without
    deserialising it (``msg`` None): the same values.
    """
    role_of = inputs.role_of()
    known: dict[str, tuple[int, bytes, np.dtype[np.float64], int, int]] = {}
    for topic, msgtype, t_ns, raw in reader.raw_messages(inputs.topics):
        role = role_of[topic]
        signal = "force" if role.startswith("force") else "accel"
        batch = role.endswith("batch")
        hit = known.get(topic) if batch else None
        if hit is not None and len(raw) == hit[0] and raw[: len(hit[1])] == hit[1]:
            _, prefix, dtype, n, k = hit
            rows = np.frombuffer(raw, dtype=dtype, count=n * k, offset=len(prefix)).reshape(n, k)
            yield SignalBlock(signal, "both", topic, t_ns, rows[:, 0], rows[:, 1:3], None)
            continue
        msg = reader.deserialize(topic, msgtype, t_ns, raw)
        try:
            if batch:
                rows = parse_columns(msg, topic, BATCH_LABELS)  # (N, 3): t, left, right
                known.pop(topic, None)
                _learn_layout(known, topic, raw, rows)
                # (left, right) as a view of the rows (no copy), as parse_batch checks them.
                yield SignalBlock(signal, "both", topic, t_ns, rows[:, 0], rows[:, 1:3], msg)
            else:
                tt, v = wrench_force_z(msg) if signal == "force" else imu_accel_z(msg)
                side = role.rsplit("_", 1)[1]
                yield SignalBlock(signal, side, topic, t_ns, np.array([tt]), np.array([[v]]), msg)
        except InputError as err:
            yield str(err)


def _learn_layout(
    known: dict[str, tuple[int, bytes, np.dtype[np.float64], int, int]],
    topic: str,
    raw: bytes,
    rows: NDArray[np.float64],
) -> None:
    """Remember where a good batch message's data lie in its CDR bytes (the data sequence is
    its last field), when reading them from there gives the parsed values exactly."""
    n, k = rows.shape
    off = len(raw) - 8 * n * k
    if off < 4 or len(raw) < 2:
        return
    dtype = np.dtype("<f8" if raw[1] == 1 else ">f8")
    data = np.frombuffer(raw, dtype=dtype, count=n * k, offset=off).reshape(n, k)
    if np.array_equal(data, rows, equal_nan=True):
        known[topic] = (len(raw), bytes(raw[:off]), dtype, n, k)


# --- writing ----------------------------------------------------------------------------------


#: Exceptions of the storage back ends while writing: full disk (sqlite3.OperationalError,
#: OSError ENOSPC/EFBIG), values CDR or SQLite cannot hold (struct.error, OverflowError).
_WRITE_ERRORS = (struct.error, OverflowError, ValueError, sqlite3.Error, OSError)

#: Largest log time a bag can hold (int64 nanoseconds in both storages).
MAX_LOG_NS = 2**63 - 1


def _partial_prefix(path: Path) -> str:
    return f".{path.name}.partial-"


def remove_stale_partials(path: Path) -> None:
    """Remove ``.NAME.partial-PID-*`` siblings of ``path`` left by processes that are gone."""
    prefix = _partial_prefix(path)
    try:
        siblings = list(path.parent.iterdir())
    except OSError:
        return
    for sib in siblings:
        if not sib.name.startswith(prefix):
            continue
        try:
            pid = int(sib.name[len(prefix) :].split("-", 1)[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(sib, ignore_errors=True)
        except (ValueError, PermissionError, OSError):
            continue


class BagWriter:
    """A new bag (context manager) in ``storage`` "sqlite3" or "mcap", Jazzy types, version 9.

    ``compress``: zstd chunk compression (mcap only; ignored for sqlite3). Messages are rosbags
    message objects (:meth:`write`) or CDR bytes (:meth:`write_raw`).

    The bag is written under a temporary name beside ``path`` (``.NAME.partial-PID-*``) and moved
    into place when it is closed after a successful run, so a killed or failed run leaves
    nothing at ``path`` (the next run is not refused, and no reader sees a bag without its
    metadata); leftovers of processes that are gone are removed by the next writer. Every
    storage failure (full disk, a value the storage cannot hold) raises :class:`BagError`
    naming the file.
    """

    def __init__(
        self,
        path: str | Path,
        storage: str = "sqlite3",
        compress: bool = False,
        deferred: bool = False,
    ) -> None:
        if storage not in STORAGES:
            raise BagError(f"--storage: expected one of {list(STORAGES)}, got {storage!r}")
        self.path = Path(path)
        self.storage = storage
        self.compress = compress
        #: deferred: close() finishes the bag but leaves it under its temporary name until
        #: :meth:`commit` (a caller moving several outputs into place together).
        self.deferred = deferred
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._tmp: Path | None = None

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is None:
            self.close()
        else:
            self.discard()

    def open(self) -> None:
        from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer

        if self.path.exists():
            raise BagError(f"output bag {self.path}: exists already (not overwriting)")
        plugin = StoragePlugin.MCAP if self.storage == "mcap" else StoragePlugin.SQLITE3
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)  # as rosbags' Writer does
            remove_stale_partials(self.path)
            self._tmp = Path(
                tempfile.mkdtemp(
                    prefix=f"{_partial_prefix(self.path)}{os.getpid()}-", dir=self.path.parent
                )
            )
            writer = Writer(self._tmp / self.path.name, version=9, storage_plugin=plugin)
            if self.compress and self.storage == "mcap":
                writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            writer.open()
        except Exception as err:
            self.discard()
            raise BagError(
                f"output bag {self.path}: cannot be created ({_describe(err)})"
            ) from err
        self._writer = writer

    def close(self) -> None:
        """Finish the bag and move it into place (on failure nothing is left at ``path``)."""
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
        except Exception as err:
            self.discard()
            raise BagError(f"output bag {self.path}: cannot be closed ({_describe(err)})") from err
        if not self.deferred:
            self.commit()

    def commit(self) -> None:
        """Move the finished bag into place."""
        if self._tmp is None:
            return
        try:
            os.rename(self._tmp / self.path.name, self.path)
        except OSError as err:
            self.discard()
            raise BagError(f"output bag {self.path}: cannot be moved into place ({err})") from err
        self.discard()

    def discard(self) -> None:
        """Drop the bag written so far (after a failure): nothing is left behind."""
        writer, self._writer = self._writer, None
        if writer is not None:
            with contextlib.suppress(Exception):  # the bag is being thrown away
                writer.close()
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def set_custom_data(self, key: str, value: str) -> None:
        """A ``custom_data`` entry of the bag's metadata.yaml (call before :meth:`close`)."""
        if self._writer is None:
            raise BagError(f"output bag {self.path}: not open")
        self._writer.set_custom_data(key, value)

    def add_topic(self, topic: str, msgtype: str) -> None:
        if topic in self._conns:
            return
        try:
            self._conns[topic] = self._writer.add_connection(topic, msgtype, typestore=typestore())
        except Exception as err:
            raise BagError(
                f"output bag {self.path}: topic {topic} ({msgtype}) cannot be added "
                f"({_describe(err)})"
            ) from err

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        """Serialise ``msg`` (a rosbags message object) and write it at log time ``t_ns``."""
        self.add_topic(topic, msg.__msgtype__)
        try:
            raw = typestore().serialize_cdr(msg, msg.__msgtype__)
        except _WRITE_ERRORS as err:
            raise BagError(
                f"output bag {self.path}: a {msg.__msgtype__} message on {topic} cannot be "
                f"written ({_describe(err)}; stamps must lie in 0 .. 2147483647 s)"
            ) from err
        self.write_raw(topic, msg.__msgtype__, t_ns, raw)

    def write_raw(self, topic: str, msgtype: str, t_ns: int, raw: bytes | memoryview) -> None:
        self.add_topic(topic, msgtype)
        try:
            t = int(t_ns)
            if not 0 <= t <= MAX_LOG_NS:
                raise OverflowError(f"log time {float(t):.6g} ns is outside 0 .. 2^63-1 ns")
            self._writer.write(self._conns[topic], t, raw)
        except _WRITE_ERRORS as err:
            raise BagError(
                f"output bag {self.path}: a message on {topic} cannot be written "
                f"({_describe(err)})"
            ) from err


def staged_path(path: Path) -> Path:
    """The temporary name beside ``path`` a file is written under before :func:`os.replace`."""
    return path.with_name(f"{_partial_prefix(path)}{os.getpid()}{path.suffix}")


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary name (a killed run leaves no half file)."""
    tmp = staged_path(path)
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def msg_type(name: str) -> Any:
    """The rosbags class of a message type (``"std_msgs/msg/Float64MultiArray"``)."""
    return typestore().types[name]


def _round_rate(fs: float) -> float:
    """A rate from stamp differences, to 6 significant digits (2000.0, not 1999.99999998)."""
    return float(f"{fs:.6g}")


def sample_rate(reader: BagReader, inputs: InputTopics) -> float:
    """Sample rate [Hz] of the force input, from the first messages."""
    stamps: list[float] = []
    for blk in iter_signal_blocks(reader, inputs):
        if isinstance(blk, str) or blk.signal != ("accel" if inputs.force == "none" else "force"):
            continue
        if blk.side == "both" and blk.t.size >= 2:
            return _round_rate(float(1.0 / np.median(np.diff(blk.t))))
        if blk.side in ("left", "both"):
            stamps.extend(blk.t.tolist())
        if len(stamps) >= 16:
            return _round_rate(float(1.0 / np.median(np.diff(stamps))))
    raise BagError(f"bag {reader.path}: not enough force samples to tell the sample rate")
