"""rclpy helpers shared by the nodes: parameters, QoS, diagnostics and the main() wrapper.

Parameters: every node declares the ``wheelset.*`` and ``model.*`` parameters of
``shared/docs/interface.md`` (defaults from :class:`WheelsetParams` / :class:`ModelParams`) and its
own ones from a list of :class:`ParamSpec`. :class:`NodeParameters` validates them into frozen
objects at startup (a bad value raises :class:`ParameterError`, which :func:`run_node` turns into
one ``error: parameter X: ...`` line on stderr and exit status 1) and guards runtime changes: a
bad value is refused with the reason and the old value kept; a good one is passed to the node's
``on_change`` callback with the new validated objects.

ROS arguments: before ``rclpy.init``, :func:`check_ros_arguments` checks what rcl would refuse
with a multi-line traceback (a missing, unreadable or malformed ``--params-file``, a ``-p``
rule without ``:=``, with an empty or non-YAML value), naming the file or parameter and the
value; whatever rcl still refuses is reported by :func:`run_node` on one line too.
"""

from __future__ import annotations

import contextlib
import os
import re
import sys
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any

import yaml
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..config.params import ModelParams, WheelsetParams, finite_number, load_parameter_file
from ..errors import ParameterError, WheelsetMonitorError

__all__ = [
    "ERROR",
    "OK",
    "STALE",
    "WARN",
    "NodeParameters",
    "ParamSpec",
    "ParameterSet",
    "check_ros_arguments",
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
def positive(name: str, value: Any) -> float:
    """Validator: a finite number > 0 (returns it as float)."""
    v = finite_number(name, value)
    if not v > 0.0:
        raise ParameterError(f"parameter {name}: must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: Any) -> float:
    """Validator: a finite number >= 0 (returns it as float)."""
    v = finite_number(name, value)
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


# --- ROS arguments and main() ------------------------------------------------------------------
#: ROS arguments that take a value (skipped over when looking for --params-file and -p).
_VALUED_ROS_FLAGS = frozenset(
    {"-r", "--remap", "-e", "--enclave", "--log-level", "--log-config-file", "--log-file-name"}
)


def _ros_tokens(argv: Sequence[str]) -> list[str]:
    """The tokens inside the ``--ros-args ... [--]`` sections of ``argv``."""
    out: list[str] = []
    inside = False
    for tok in argv:
        if tok == "--ros-args":
            inside = True
        elif tok == "--" and inside:
            inside = False
        elif inside:
            out.append(tok)
    return out


def _check_sections(tree: Mapping[Any, Any], path: str, where: str = "") -> None:
    """rcl's layout of a parameter file: node (or namespace) keys down to ``ros__parameters``."""
    for key, section in tree.items():
        name = f"{where}{key}"
        if key == "ros__parameters":
            if not isinstance(section, Mapping):
                raise ParameterError(
                    f"parameter file {path}: {name} must be a mapping of parameters, got "
                    f"{section!r}"
                )
        elif not isinstance(section, Mapping):
            raise ParameterError(
                f"parameter file {path}: {name}: {section!r} is not under a "
                f"'<node>: ros__parameters:' section"
            )
        elif "ros__parameters" in section:
            _check_sections({"ros__parameters": section["ros__parameters"]}, path, f"{name}.")
        else:
            _check_sections(section, path, f"{name}.")


def _check_params_file(path: str) -> None:
    # Reading, UTF-8 and YAML errors, with the file named, as the command line reports them.
    load_parameter_file(path, node_name="")
    with open(path, encoding="utf-8") as fh:
        doc = yaml.safe_load(fh)
    if not isinstance(doc, Mapping) or not doc:
        raise ParameterError(f"parameter file {path}: expected a mapping of node sections")
    _check_sections(doc, path)


def _check_override(flag: str, rule: str) -> None:
    if ":=" not in rule:
        raise ParameterError(f"parameter override {flag} {rule!r}: expected NAME:=VALUE")
    name, value = rule.split(":=", 1)
    if not name:
        raise ParameterError(f"parameter override {flag} {rule!r}: empty NAME")
    if not value.strip():
        raise ParameterError(
            f"parameter {name}: empty value in {flag} {rule!r} (an empty string is written "
            f"{name}:='\"\"')"
        )
    try:
        yaml.safe_load(value)
    except yaml.YAMLError as err:
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ParameterError(
            f"parameter {name}: value {value!r} in {flag} is not valid YAML ({problem})"
        ) from err


def check_ros_arguments(argv: Sequence[str]) -> None:
    """Check the ``--params-file`` and ``-p``/``--param`` arguments of a node's ``argv``.

    Raises :class:`ParameterError` naming the file or parameter and the value for what rcl
    would refuse (it raises a multi-line RCLError) or silently ignore (a file that sets
    nothing): a missing or unreadable file, one that is not UTF-8 YAML, not a mapping of
    ``<node>: ros__parameters:`` sections; a rule without ``:=``, with an empty NAME, an empty
    value or a value that is not YAML.
    """
    toks = _ros_tokens(argv)
    i = 0
    while i < len(toks):
        tok = toks[i]
        if tok in ("--params-file", "-p", "--param"):
            if i + 1 >= len(toks):
                what = "file" if tok == "--params-file" else "NAME:=VALUE"
                raise ParameterError(f"{tok}: no {what} given")
            if tok == "--params-file":
                _check_params_file(toks[i + 1])
            else:
                _check_override(tok, toks[i + 1])
            i += 2
        else:
            i += 2 if tok in _VALUED_ROS_FLAGS else 1


def _one_line(err: BaseException) -> str:
    """An rcl/rclpy error message on one line, without rcl's C source locations."""
    text = str(err).removeprefix("failed to initialize rcl: ")
    text = re.sub(r", at \S+\.c:\d+", "", text)
    text = text.replace(". Error: error not set", "")
    return " ".join(text.split())


@contextlib.contextmanager
def _stderr_held() -> Iterator[None]:
    """Hold what is written to file descriptor 2 (rcl logs there from C) inside the block.

    On a normal exit it is written out; on an exception it is dropped (the caller reports the
    error on one line instead of rcl's log line plus the exception).
    """
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no usable fd 2: nothing to hold
        yield
        return
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                tmp.seek(0)
                data = tmp.read()
                if data:
                    os.write(2, data)


def run_node(
    node_factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    events_executor: bool = False,
) -> int:
    """main() of a node: init, build, spin until Ctrl-C or shutdown, clean up; exit status.

    Bad ROS arguments (:func:`check_ros_arguments`, or anything else ``rclpy.init`` refuses)
    and a :class:`WheelsetMonitorError` while building the node (a bad parameter) print one
    ``error: ...`` line on stderr and return 1. ``events_executor``: spin with
    ``rclpy.experimental.EventsExecutor`` instead of the SingleThreadedExecutor (off by
    default: in rclpy 7.1.6 it kept a core busy while idle and ignored SIGINT/SIGTERM here).
    """
    import rclpy
    from rclpy.exceptions import NameValidationException, ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    argv = list(args) if args is not None else list(sys.argv)
    try:
        check_ros_arguments(argv)
    except WheelsetMonitorError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    try:
        with _stderr_held():
            rclpy.init(args=argv)
    except RuntimeError as err:  # RCLError, UnknownROSArgsError (rclpy's C extension)
        if type(err).__name__ == "UnknownROSArgsError":
            print(f"error: unknown ROS arguments: {_one_line(err)}", file=sys.stderr)
        else:
            print(f"error: ROS arguments: {_one_line(err)}", file=sys.stderr)
        return 1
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
    except (NameValidationException, ParameterException) as err:
        print(f"error: {_one_line(err)}", file=sys.stderr)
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
