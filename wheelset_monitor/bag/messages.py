"""Messages of the replay's output bag (rosbags types), built from the pipelines' objects.

The contents are the nodes' (the same FRF table :func:`~wheelset_monitor.monitor.status.frf_table`,
the same JointState slicing :func:`~wheelset_monitor.deflection.status.joint_state_rows`, the
same status objects); only the message classes differ: rosbags' here, rclpy's in the nodes.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..signals import fill_batch_layout, seconds_to_stamp_parts
from ..status import Status
from .io import msg_type

__all__ = ["BagMessages"]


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
