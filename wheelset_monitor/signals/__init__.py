"""Signals: time-base screening, alignment of channels, input health, ROS message <-> numpy.

Import from here (``from ..signals import SampleAligner``); the modules behind these names may be
split or renamed. ``messages`` imports no ROS package at module level.
"""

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
    "REJECT_REASONS",
    "AlignedRows",
    "ChannelHealth",
    "InputHealth",
    "SampleAligner",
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
