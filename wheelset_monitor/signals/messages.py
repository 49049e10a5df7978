"""Conversions between ROS messages and numpy arrays, without importing rclpy or rosbags.

Every function is duck-typed on field names, so it works on rclpy message objects and on
messages deserialised by ``rosbags`` alike (both have ``header.stamp.sec``, ``wrench.force.z``,
``layout.dim[i].label`` ...).

Batch layout (``docs/interface.md``): a ``std_msgs/msg/Float64MultiArray`` holding a
row-major N x K matrix with ``layout.dim[0] = (label "samples", size N, stride K N)``,
``layout.dim[1] = (label "<c1>,<c2>,...", size K, stride K)`` and ``data_offset = 0``. The force
and acceleration batches have K = 3 columns ``t,left,right`` (t in seconds of ROS time).
"""

from __future__ import annotations

import array
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = [
    "BATCH_LABELS",
    "batch_data",
    "columns_data",
    "fill_batch_layout",
    "imu_accel_z",
    "parse_batch",
    "parse_columns",
    "seconds_to_stamp_parts",
    "stamp_to_seconds",
    "to_float64_sequence",
    "wrench_force_z",
]

#: Column labels of the force and acceleration batches.
BATCH_LABELS: tuple[str, str, str] = ("t", "left", "right")


def stamp_to_seconds(stamp: Any) -> float:
    """``builtin_interfaces/Time`` (``sec``, ``nanosec``) -> seconds [s] as a float."""
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def seconds_to_stamp_parts(t: float) -> tuple[int, int]:
    """Seconds [s] -> (sec, nanosec) with 0 <= nanosec < 1e9, rounded to the nearest ns."""
    if not math.isfinite(t):
        raise InputError(f"stamp: time must be finite, got {t!r}")
    sec = math.floor(t)
    nanosec = round((t - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec += 1
        nanosec -= 1_000_000_000
    return int(sec), int(nanosec)


def wrench_force_z(msg: Any) -> tuple[float, float]:
    """``geometry_msgs/WrenchStamped`` -> (t [s], vertical force ``wrench.force.z`` [N])."""
    return stamp_to_seconds(msg.header.stamp), float(msg.wrench.force.z)


def imu_accel_z(msg: Any) -> tuple[float, float]:
    """``sensor_msgs/Imu`` -> (t [s], vertical acceleration ``linear_acceleration.z`` [m/s^2])."""
    return stamp_to_seconds(msg.header.stamp), float(msg.linear_acceleration.z)


def _label_text(labels: str | Sequence[str]) -> str:
    return labels if isinstance(labels, str) else ",".join(labels)


def _data_array(data: Any) -> NDArray[np.float64]:
    """Zero-copy float64 view of ``msg.data`` (array.array('d') in rclpy, ndarray in rosbags)."""
    if isinstance(data, np.ndarray):
        return np.ascontiguousarray(data, dtype=np.float64).reshape(-1)
    if isinstance(data, array.array) and data.typecode == "d":
        return np.frombuffer(data, dtype=np.float64)
    return np.asarray(data, dtype=np.float64).reshape(-1)


def parse_columns(msg: Any, topic: str, labels: str | Sequence[str]) -> NDArray[np.float64]:
    """Validate a labelled N x K Float64MultiArray and return its data as an (N, K) array.

    ``labels``: the expected column labels (``"t,left,right"`` or a sequence). Raises
    :class:`InputError` naming ``topic`` and the field and value at fault. The result is a
    read-only view of the message's buffer when possible (no copy).
    """
    want = _label_text(labels)
    k = len(want.split(","))
    try:
        dims = list(msg.layout.dim)
        offset = int(msg.layout.data_offset)
        raw = msg.data
    except AttributeError as err:
        raise InputError(f"topic {topic}: not a Float64MultiArray ({err})") from None
    if len(dims) != 2:
        raise InputError(f"topic {topic}: layout.dim must have 2 entries, got {len(dims)}")
    d0, d1 = dims
    if d0.label != "samples":
        raise InputError(f"topic {topic}: layout.dim[0].label must be 'samples', got {d0.label!r}")
    if d1.label != want:
        raise InputError(f"topic {topic}: layout.dim[1].label must be {want!r}, got {d1.label!r}")
    if int(d1.size) != k:
        raise InputError(f"topic {topic}: layout.dim[1].size must be {k}, got {d1.size}")
    if int(d1.stride) != k:
        raise InputError(f"topic {topic}: layout.dim[1].stride must be {k}, got {d1.stride}")
    n = int(d0.size)
    if n == 0:
        raise InputError(f"topic {topic}: layout.dim[0].size is 0: an empty batch has no samples")
    if int(d0.stride) != k * n:
        raise InputError(
            f"topic {topic}: layout.dim[0].stride must be {k} x size = {k * n}, got {d0.stride}"
        )
    if offset != 0:
        raise InputError(f"topic {topic}: layout.data_offset must be 0, got {offset}")
    data = _data_array(raw)
    if data.size != k * n:
        raise InputError(
            f"topic {topic}: data has {data.size} values, layout says {n} x {k} = {k * n}"
        )
    return data.reshape(n, k)


def parse_batch(
    msg: Any, topic: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """A ``t,left,right`` batch -> (t [s], left, right), each of shape (N,) (views, no copy)."""
    m = parse_columns(msg, topic, BATCH_LABELS)
    return m[:, 0], m[:, 1], m[:, 2]


def columns_data(*columns: ArrayLike) -> NDArray[np.float64]:
    """Interleave K equal-length columns into the flat row-major data of an N x K batch."""
    cols = [np.asarray(c, dtype=np.float64).reshape(-1) for c in columns]
    if not cols:
        raise InputError("batch: need at least one column")
    n = cols[0].size
    for i, c in enumerate(cols):
        if c.size != n:
            raise InputError(f"batch: column {i} has {c.size} values, column 0 has {n}")
    return np.ascontiguousarray(np.stack(cols, axis=1)).reshape(-1)


def batch_data(t: ArrayLike, left: ArrayLike, right: ArrayLike) -> NDArray[np.float64]:
    """Flat row-major data of a ``t,left,right`` batch (length 3 N)."""
    return columns_data(t, left, right)


def to_float64_sequence(flat: NDArray[np.float64]) -> array.array[float]:
    """``array.array('d')`` of ``flat``: what rclpy's ``msg.data`` setter takes fastest."""
    return array.array("d", np.ascontiguousarray(flat, dtype=np.float64).tobytes())


def fill_batch_layout(
    msg: Any, n: int, labels: str | Sequence[str], dimension_type: Any = None
) -> None:
    """Fill ``msg.layout`` for an N x K batch with column ``labels`` (K = number of labels).

    ``dimension_type`` builds a ``MultiArrayDimension`` (``label``, ``size``, ``stride``
    keywords); by default ``std_msgs.msg.MultiArrayDimension`` (the rclpy message, imported
    lazily). With rosbags pass the typestore's class.
    """
    text = _label_text(labels)
    k = len(text.split(","))
    if dimension_type is None:
        from std_msgs.msg import MultiArrayDimension

        dimension_type = MultiArrayDimension
    msg.layout.dim = [
        dimension_type(label="samples", size=int(n), stride=int(k * n)),
        dimension_type(label=text, size=k, stride=k),
    ]
    msg.layout.data_offset = 0
