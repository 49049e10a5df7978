"""ROS parameters declared from the schema, validated into a settings object, guarded at runtime.

:func:`descriptor` turns one schema row into the ``ParameterDescriptor`` ROS tools show (``ros2
param describe``): the description with its unit, the range as ``floating_point_range`` /
``integer_range`` (rclpy itself refuses a ``set_parameters`` outside it, with the reason), the
accepted values and the reason of a physical limit in ``additional_constraints``, ``read_only``
where a change needs a restart. :class:`NodeParameters` declares every
:class:`~wheelset_monitor.config.schema.Param` of a node's schema with it, refuses
at startup a parameter given to the node (parameters file or ``-p``) that is a parameter of
neither node (with a "did you mean"), and builds the node's settings with the pipeline's own
``build`` function (the one the replay calls). A runtime change is validated and built the
same way; whatever cannot be built is refused with ``successful = False`` and the reason, and
the node keeps its old values and pipeline.
"""

from __future__ import annotations

import array
import sys
from collections.abc import Callable, Mapping
from typing import Any, Generic, TypeVar

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..config.schema import Param, Schema, refuse_unknown
from ..deflection.params import SCHEMA as DEFLECTION_SCHEMA
from ..errors import WheelsetMonitorError
from ..monitor.params import SCHEMA as MONITOR_SCHEMA

__all__ = ["KNOWN_PARAMETERS", "NodeParameters", "descriptor"]

#: Every parameter name that one of the two nodes declares (a shared parameters file may set
#: the other node's parameters too).
KNOWN_PARAMETERS = frozenset(DEFLECTION_SCHEMA.names) | frozenset(MONITOR_SCHEMA.names)

#: Parameters that rclpy itself declares or reads.
_RCLPY_PARAMETERS = ("use_sim_time", "start_type_description_service")

T = TypeVar("T")

_DOUBLE_MAX = sys.float_info.max  # an open end of a floating_point_range


def descriptor(p: Param) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of schema row ``p``, from the row's own
    :attr:`~wheelset_monitor.config.schema.Param.descriptor` (type, description, unit, bounds
    with their inclusive flags, choices, count, read-only; see the module docstring).

    ``floating_point_range`` for a number with a bound (an unbounded end is the largest double;
    rclpy's range is closed, so an excluded end such as ``> 0`` is in the range and refused by
    the node's own check, with the reason, as ``additional_constraints`` says);
    ``integer_range`` (step 1) for an integer; none for text, flags and lists (a list's bound
    is per element: in ``additional_constraints``). Typing stays dynamic, as before:
    ``-p wheelset.axle_length:=2`` (an integer for a number) is accepted.
    """
    d = p.descriptor
    unit = f" [{d.unit}]" if d.unit and d.unit != "1" else ""
    constraints = f"{p.range_text}{p.reasons}"
    if not (d.min_inclusive and d.max_inclusive) and d.type == "double":
        constraints += " (an excluded end is refused by the node's check)"
    if d.read_only:
        constraints += "; read-only: set at startup (a change needs a restart)"
    desc = ParameterDescriptor(
        name=d.name,
        description=f"{p.description}{unit}",
        additional_constraints=constraints,
        read_only=d.read_only,
        dynamic_typing=True,
    )
    if d.type == "double" and (d.minimum is not None or d.maximum is not None):
        desc.floating_point_range = [
            FloatingPointRange(
                from_value=d.minimum if d.minimum is not None else -_DOUBLE_MAX,
                to_value=d.maximum if d.maximum is not None else _DOUBLE_MAX,
                step=0.0,
            )
        ]
    elif d.type == "integer" and d.minimum is not None and d.maximum is not None:
        desc.integer_range = [
            IntegerRange(from_value=int(d.minimum), to_value=int(d.maximum), step=1)
        ]
    return desc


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
        overrides: Mapping[str, Any] = getattr(node, "_parameter_overrides", {})
        self._raw: dict[str, Any] = {}
        for p in schema:
            if p.name in overrides:  # our message (name, value, reason) before rclpy's range
                p.check(_plain(overrides[p.name].value))
            default = list(p.default) if isinstance(p.default, tuple) else p.default
            value = node.declare_parameter(p.name, default, descriptor(p)).value
            self._raw[p.name] = _plain(value)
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
