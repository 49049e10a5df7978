"""ROS parameters declared from the schema, validated into a settings object, guarded at runtime.

:class:`NodeParameters` declares every :class:`~wheelset_monitor.config.schema.Param` of a node's
schema (description with unit, range and reason; read-only where the schema says so), refuses
at startup a parameter given to the node (parameters file or ``-p``) that is a parameter of
neither node (with a "did you mean"), and builds the node's settings with the pipeline's own
``build`` function (the one the replay calls). A runtime change is validated and built the
same way; whatever cannot be built is refused with ``successful = False`` and the reason, and
the node keeps its old values and pipeline.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..config.schema import Schema, refuse_unknown
from ..deflection.params import SCHEMA as DEFLECTION_SCHEMA
from ..errors import WheelsetMonitorError
from ..monitor.params import SCHEMA as MONITOR_SCHEMA

__all__ = ["KNOWN_PARAMETERS", "NodeParameters"]

#: Every parameter name that one of the two nodes declares (a shared parameters file may set
#: the other node's parameters too).
KNOWN_PARAMETERS = frozenset(DEFLECTION_SCHEMA.names) | frozenset(MONITOR_SCHEMA.names)

#: Parameters that rclpy itself declares or reads.
_RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")

T = TypeVar("T")


def _plain(value: Any) -> Any:
    """A parameter value as the validators take it (rclpy gives arrays as array.array)."""
    return list(value) if isinstance(value, array.array) else value


class NodeParameters(Generic[T]):
    """Declares, validates and guards a node's parameters (see the module docstring).

    ``build(values) -> settings`` validates the flat values and raises
    :class:`~wheelset_monitor.errors.ParameterError`; ``on_change(settings)`` (set it after
    construction) applies an accepted runtime change and may refuse it by raising too.
    """

    def __init__(
        self, node: Node, schema: Schema, build: Callable[[Mapping[str, Any]], T]
    ) -> None:
        self.node = node
        self._build = build
        self.on_change: Callable[[T], None] | None = None
        given = [
            name
            for name in getattr(node, "_parameter_overrides", {})
            if name not in _RCLPY_PARAMETERS and not name.startswith("qos_overrides.")
        ]
        refuse_unknown(given, KNOWN_PARAMETERS, "(parameters file or -p)")
        self._raw: dict[str, Any] = {}
        for p in schema:
            default = list(p.default) if isinstance(p.default, tuple) else p.default
            desc = ParameterDescriptor(
                description=p.help, dynamic_typing=True, read_only=p.read_only
            )
            self._raw[p.name] = _plain(node.declare_parameter(p.name, default, desc).value)
        self.current: T = build(self._raw)
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        raw = dict(self._raw)
        raw.update((p.name, _plain(p.value)) for p in params if p.name in raw)
        try:
            settings = self._build(raw)
            if self.on_change is not None:
                self.on_change(settings)
        except WheelsetMonitorError as err:
            return self._refuse(str(err))
        except (ArithmeticError, ValueError, MemoryError) as err:  # a numerical failure
            return self._refuse(f"parameters cannot be built: {type(err).__name__}: {err}")
        self._raw = raw
        self.current = settings
        return SetParametersResult(successful=True)

    def _refuse(self, reason: str) -> SetParametersResult:
        self.node.get_logger().warning(f"refused: {reason}")
        return SetParametersResult(successful=False, reason=reason)
