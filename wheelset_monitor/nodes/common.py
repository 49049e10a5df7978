"""rclpy helpers shared by the nodes: parameters, QoS, diagnostics and the main() wrapper.

Parameters: every node declares the ``wheelset.*`` and ``model.*`` parameters of
``shared/docs/interface.md`` (defaults from :class:`WheelsetParams` / :class:`ModelParams`) and its
own ones from a list of :class:`ParamSpec`. :class:`NodeParameters` validates them into frozen
objects at startup (a bad value raises :class:`ParameterError`, which :func:`run_node` turns into
one ``error: parameter X: ...`` line on stderr and exit status 1) and guards runtime changes: a
bad value is refused with the reason and the old value kept; a good one is passed to the node's
``on_change`` callback with the new validated objects.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..errors import ParameterError, WheelsetMonitorError
from ..params import ModelParams, WheelsetParams

__all__ = [
    "ERROR",
    "OK",
    "STALE",
    "WARN",
    "NodeParameters",
    "ParamSpec",
    "ParameterSet",
    "diagnostic_status",
    "level_byte",
    "level_int",
    "non_negative",
    "positive",
    "run_node",
    "signal_qos",
]

#: Diagnostic levels as ints; DiagnosticStatus.level takes bytes: use :func:`level_byte`.
OK, WARN, ERROR, STALE = 0, 1, 2, 3

_WHEELSET_UNITS = {
    "id": "hardware_id in diagnostics",
    "axle_length": "axle length l [m]",
    "axle_diameter": "axle diameter d [m]",
    "youngs_modulus": "Young's modulus E [Pa]",
    "density": "density rho [kg/m^3]",
    "wheel_mass": "mass of each wheel M_r [kg]",
    "wheel_inertia": "rotary inertia of each wheel J_r [kg m^2]",
    "wheel_position": "wheel position a from each axle end [m]",
    "gear_mass": "gear mass M_c [kg] (0 = no gear)",
    "gear_inertia": "gear rotary inertia J_c [kg m^2]",
    "gear_position": "gear position c from x = 0 [m]",
}
_MODEL_UNITS = {
    "elastic_modes": "number of elastic modes (2 = the paper's model)",
    "damping_ratio": "modal viscous damping ratio of the elastic modes [1]",
}


# --- validators for ParamSpec ---------------------------------------------------------------
def _as_float(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"parameter {name}: must be finite, got {value!r}")
    return v


def positive(name: str, value: Any) -> float:
    """Validator: a finite number > 0 (returns it as float)."""
    v = _as_float(name, value)
    if not v > 0.0:
        raise ParameterError(f"parameter {name}: must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: Any) -> float:
    """Validator: a finite number >= 0 (returns it as float)."""
    v = _as_float(name, value)
    if not v >= 0.0:
        raise ParameterError(f"parameter {name}: must be >= 0, got {value!r}")
    return v


@dataclass(frozen=True)
class ParamSpec:
    """A node-specific parameter: dotted ``name``, ``default`` (its type is the ROS type),
    ``description`` (with the unit), and ``validator(name, value) -> converted value`` that
    raises :class:`ParameterError` naming the parameter and the value."""

    name: str
    default: Any
    description: str
    validator: Callable[[str, Any], Any] | None = None
    read_only: bool = False


@dataclass(frozen=True)
class ParameterSet:
    """Validated parameters of a node: the wheelset, the model and the node's own values."""

    wheelset: WheelsetParams
    model: ModelParams
    values: Mapping[str, Any]

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


class NodeParameters:
    """Declares, validates and guards a node's parameters (see the module docstring).

    ``check(pset)``: an optional cross-parameter validation of the whole set (raise
    :class:`ParameterError`). ``on_change(pset)``: called with the new set after an accepted
    runtime change (before the values are stored by rclpy, which follows immediately).
    """

    def __init__(
        self,
        node: Node,
        specs: Sequence[ParamSpec],
        check: Callable[[ParameterSet], None] | None = None,
    ) -> None:
        self.node = node
        self.specs = {s.name: s for s in specs}
        self._check = check
        self.on_change: Callable[[ParameterSet], None] | None = None
        self._raw: dict[str, Any] = {}
        for f in fields(WheelsetParams):
            self._declare(
                f"wheelset.{f.name}",
                getattr(WheelsetParams(), f.name),
                _WHEELSET_UNITS.get(f.name, ""),
                False,
            )
        for f in fields(ModelParams):
            self._declare(
                f"model.{f.name}",
                getattr(ModelParams(), f.name),
                _MODEL_UNITS.get(f.name, ""),
                False,
            )
        for s in specs:
            self._declare(s.name, s.default, s.description, s.read_only)
        self.current = self._build(self._raw)
        node.add_on_set_parameters_callback(self._on_set)

    def _declare(self, name: str, default: Any, description: str, read_only: bool) -> None:
        desc = ParameterDescriptor(
            description=description, dynamic_typing=True, read_only=read_only
        )
        p = self.node.declare_parameter(name, default, desc)
        self._raw[name] = p.value

    def _build(self, raw: Mapping[str, Any]) -> ParameterSet:
        wheel = {k.split(".", 1)[1]: v for k, v in raw.items() if k.startswith("wheelset.")}
        model = {k.split(".", 1)[1]: v for k, v in raw.items() if k.startswith("model.")}
        ws = WheelsetParams.from_mapping(wheel)
        mp = ModelParams.from_mapping(model)
        values: dict[str, Any] = {}
        for name, spec in self.specs.items():
            v = raw[name]
            if v is None:
                raise ParameterError(f"parameter {name}: not set (got None)")
            values[name] = spec.validator(name, v) if spec.validator else v
        pset = ParameterSet(ws, mp, values)
        if self._check is not None:
            self._check(pset)
        return pset

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        raw = dict(self._raw)
        for p in params:
            if p.name in raw:
                raw[p.name] = p.value
        try:
            pset = self._build(raw)
        except WheelsetMonitorError as err:
            self.node.get_logger().warning(f"refused: {err}")
            return SetParametersResult(successful=False, reason=str(err))
        if self.on_change is not None:
            try:
                self.on_change(pset)
            except WheelsetMonitorError as err:
                self.node.get_logger().warning(f"refused: {err}")
                return SetParametersResult(successful=False, reason=str(err))
        self._raw = raw
        self.current = pset
        return SetParametersResult(successful=True)


def signal_qos(depth: int = 10000) -> QoSProfile:
    """Reliable, keep-last ``depth``, volatile: for sampled signals (no loss at kHz rates)."""
    return QoSProfile(
        reliability=ReliabilityPolicy.RELIABLE,
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        durability=DurabilityPolicy.VOLATILE,
    )


def level_byte(level: int) -> bytes:
    """Diagnostic level int (0 OK .. 3 STALE) -> the bytes DiagnosticStatus.level takes."""
    if level not in (OK, WARN, ERROR, STALE):
        raise ValueError(f"diagnostic level must be 0..3, got {level!r}")
    return bytes([level])


def level_int(level: bytes | int) -> int:
    """DiagnosticStatus.level (bytes, as received) -> int."""
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def diagnostic_status(
    name: str,
    level: int,
    message: str,
    hardware_id: str,
    values: Sequence[tuple[str, str]] | Mapping[str, Any] = (),
) -> Any:
    """A ``diagnostic_msgs/DiagnosticStatus`` with ``KeyValue``s from pairs or a mapping."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    items = values.items() if isinstance(values, Mapping) else values
    return DiagnosticStatus(
        level=level_byte(level),
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=str(k), value=str(v)) for k, v in items],
    )


def run_node(
    node_factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    events_executor: bool = False,
) -> int:
    """main() of a node: init, build, spin until Ctrl-C or shutdown, clean up; exit status.

    A :class:`WheelsetMonitorError` while building the node (a bad parameter) prints one
    ``error: ...`` line on stderr and returns 1. ``events_executor``: spin with
    ``rclpy.experimental.EventsExecutor`` instead of the SingleThreadedExecutor (off by
    default: in rclpy 7.1.6 it kept a core busy while idle and ignored SIGINT/SIGTERM here).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=list(args) if args is not None else None)
    node: Node | None = None
    try:
        node = node_factory()
        if events_executor:
            from rclpy.experimental import EventsExecutor

            executor: Any = EventsExecutor()
        else:
            executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin()
    except WheelsetMonitorError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGTERM shuts the context down under a spinning executor, which then fails to build
        # its wait set (RCLError): a normal shutdown, not an error.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
