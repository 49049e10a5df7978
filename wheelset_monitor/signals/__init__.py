"""Signals: the time-base guard, alignment of channels, input health, ROS message <-> numpy.

Import from here (``from ..signals import SampleAligner``); the modules behind these names may be
split or renamed. ``messages`` imports no ROS package at module level.
"""

from .guard import GUARD_REASONS, GuardOptions, Piece, SignalLimits, TimeBaseGuard
from .messages import (
    BATCH_LABELS,
    batch_data,
    columns_data,
    fill_batch_layout,
    imu_accel_z,
    parse_batch,
    parse_columns,
    seconds_to_stamp_parts,
    stamp_to_seconds,
    to_float64_sequence,
    wrench_force_z,
)
from .timebase import REJECT_REASONS, AlignedRows, ChannelHealth, InputHealth, SampleAligner

__all__ = [
    "BATCH_LABELS",
    "GUARD_REASONS",
    "REJECT_REASONS",
    "AlignedRows",
    "ChannelHealth",
    "GuardOptions",
    "InputHealth",
    "Piece",
    "SampleAligner",
    "SignalLimits",
    "TimeBaseGuard",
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
