"""Frozen, validated parameters of the wheelset and of its model, and their YAML files.

The keys (``wheelset.*`` and ``model.*``; see ``docs/parameters.md``) are read from a ROS 2
parameter YAML file (``/**: ros__parameters: ...``), from ROS parameters, or from ``--set
KEY=VALUE`` overrides. Each is described once, in :data:`WHEELSET_PARAMETERS` and
:data:`MODEL_PARAMETERS` (the schema: default, unit, range, description); the dataclasses take
their defaults and their checks from there. Every invalid value raises :class:`ParameterError`
naming the parameter and the value.
"""

from __future__ import annotations

import contextlib
import functools
import math
import re
import stat
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

import yaml

from ..errors import ParameterError
from .schema import Param, Schema, did_you_mean, finite_number

__all__ = [
    "AUTOSTART",
    "MAX_FILE_BYTES",
    "MAX_FILE_NAMES",
    "MODEL_PARAMETERS",
    "QOS_DEPTH",
    "WHEELSET_PARAMETERS",
    "ModelParams",
    "WheelsetParams",
    "apply_overrides",
    "check_parameter_file_size",
    "default_config_path",
    "default_parameters",
    "finite_number",
    "flatten",
    "load_parameter_file",
    "parse_override",
    "split_sections",
    "with_changes",
]

#: ``qos_depth``: the queue depth of the signal topics (a parameter of both nodes).
QOS_DEPTH = Param(
    "qos_depth",
    10000,
    "messages",
    "queue depth of the signal topics",
    kind="integer",
    lo=1,
    hi=1_000_000,
    read_only=True,
)

#: ``autostart``: a managed node configures and activates itself at start (both nodes).
AUTOSTART = Param(
    "autostart",
    True,
    "",
    "configure and activate at start (false: wait in 'unconfigured' for a lifecycle manager)",
    kind="bool",
    read_only=True,
)

_MASS = "heavier than a locomotive"
_INERTIA = "beyond any wheel or gear"

#: ``wheelset.*``: the geometry and inertia of a driving wheelset (the paper's 060EA).
WHEELSET_PARAMETERS = Schema(
    (
        Param("wheelset.id", "060EA-axle-1", "", "hardware_id in diagnostics", kind="text", lo=1),
        Param(
            "wheelset.axle_length",
            2.11,
            "m",
            "axle length l",
            lo=0.3,
            why_lo="shorter than any rail axle",
            hi=10.0,
            why_hi="longer than any rail axle",
        ),
        Param(
            "wheelset.axle_diameter",
            0.1991,
            "m",
            "axle diameter d",
            lo=0.01,
            why_lo="thinner than any rail axle",
            hi=2.0,
            why_hi="thicker than any rail axle",
        ),
        Param(
            "wheelset.youngs_modulus",
            2.1e11,
            "Pa",
            "Young's modulus E",
            lo=1e9,
            why_lo="softer than any axle material",
            hi=1e13,
            why_hi="stiffer than any solid",
        ),
        Param(
            "wheelset.density",
            7850.0,
            "kg/m^3",
            "density rho",
            lo=100.0,
            why_lo="lighter than any axle material",
            hi=1e5,
            why_hi="denser than any metal",
        ),
        Param(
            "wheelset.wheel_mass",
            500.0,
            "kg",
            "mass of each wheel M_r",
            lo=0.0,
            lo_open=True,
            hi=1e5,
            why_hi=_MASS,
        ),
        Param(
            "wheelset.wheel_inertia",
            48.82,
            "kg m^2",
            "rotary inertia of each wheel J_r",
            lo=0.0,
            hi=1e5,
            why_hi=_INERTIA,
        ),
        Param(
            "wheelset.wheel_position",
            0.305,
            "m",
            "wheel position a from each axle end",
            lo=0.0,
            why_lo="wheel off the axle",
        ),
        Param(
            "wheelset.gear_mass",
            350.0,
            "kg",
            "gear mass M_c (0 = no gear)",
            lo=0.0,
            hi=1e5,
            why_hi=_MASS,
        ),
        Param(
            "wheelset.gear_inertia",
            17.0,
            "kg m^2",
            "gear rotary inertia J_c",
            lo=0.0,
            hi=1e5,
            why_hi=_INERTIA,
        ),
        Param(
            "wheelset.gear_position",
            0.52,
            "m",
            "gear position c from x = 0",
            lo=0.0,
            why_lo="gear off the axle",
        ),
        Param(
            "wheelset.wheel_polar_inertia",
            48.82,
            "kg m^2",
            "polar inertia of each wheel about the axle (docs/rotation.md)",
            lo=0.0,
            hi=1e5,
            why_hi=_INERTIA,
        ),
        Param(
            "wheelset.gear_polar_inertia",
            17.0,
            "kg m^2",
            "polar inertia of the gear about the axle (docs/rotation.md)",
            lo=0.0,
            hi=1e5,
            why_hi=_INERTIA,
        ),
        Param(
            "wheelset.wheel_radius",
            0.625,
            "m",
            "wheel rolling radius (spin = speed / radius)",
            lo=0.0,
            lo_open=True,
            hi=2.0,
            why_hi="larger than any rail wheel",
        ),
    )
)

#: ``model.*``: the options of the modal model.
MODEL_PARAMETERS = Schema(
    (
        Param(
            "model.elastic_modes",
            2,
            "",
            "number of elastic modes (2 = the paper's model)",
            kind="integer",
            lo=1,
            hi=200,
        ),
        Param(
            "model.damping_ratio",
            0.02,
            "1",
            "modal viscous damping ratio of the elastic modes",
            lo=0.0,
            hi=0.5,
            hi_open=True,
            why_hi="the tracker's resonance fit needs a peak: zeta < 0.5",
        ),
    )
)


def _d(schema: Schema, name: str) -> Any:
    return schema[name].default


def _check_fields(obj: Any, schema: Schema, prefix: str) -> None:
    for f in fields(obj):
        object.__setattr__(obj, f.name, schema[prefix + f.name].check(getattr(obj, f.name)))


def _from_mapping(cls: Any, schema: Schema, prefix: str, values: Mapping[str, Any]) -> Any:
    known = [f.name for f in fields(cls)]
    for key in values:
        if key not in known:
            raise ParameterError(
                f"parameter {prefix}{key}: unknown{did_you_mean(prefix + key, schema.names)}"
            )
    return cls(**dict(values))


@dataclass(frozen=True)
class WheelsetParams:
    """Geometry and inertia of a driving wheelset (SI units; :data:`WHEELSET_PARAMETERS`)."""

    id: str = _d(WHEELSET_PARAMETERS, "wheelset.id")
    axle_length: float = _d(WHEELSET_PARAMETERS, "wheelset.axle_length")
    axle_diameter: float = _d(WHEELSET_PARAMETERS, "wheelset.axle_diameter")
    youngs_modulus: float = _d(WHEELSET_PARAMETERS, "wheelset.youngs_modulus")
    density: float = _d(WHEELSET_PARAMETERS, "wheelset.density")
    wheel_mass: float = _d(WHEELSET_PARAMETERS, "wheelset.wheel_mass")
    wheel_inertia: float = _d(WHEELSET_PARAMETERS, "wheelset.wheel_inertia")
    wheel_position: float = _d(WHEELSET_PARAMETERS, "wheelset.wheel_position")
    gear_mass: float = _d(WHEELSET_PARAMETERS, "wheelset.gear_mass")
    gear_inertia: float = _d(WHEELSET_PARAMETERS, "wheelset.gear_inertia")
    gear_position: float = _d(WHEELSET_PARAMETERS, "wheelset.gear_position")
    wheel_polar_inertia: float = _d(WHEELSET_PARAMETERS, "wheelset.wheel_polar_inertia")
    gear_polar_inertia: float = _d(WHEELSET_PARAMETERS, "wheelset.gear_polar_inertia")
    wheel_radius: float = _d(WHEELSET_PARAMETERS, "wheelset.wheel_radius")

    def __post_init__(self) -> None:
        _check_fields(self, WHEELSET_PARAMETERS, "wheelset.")
        length = self.axle_length
        if not self.wheel_position <= length:
            raise ParameterError(
                f"parameter wheelset.wheel_position: wheel off the axle (0 <= a <= {length} m), "
                f"got {self.wheel_position!r}"
            )
        if not self.wheel_position < length / 2.0:
            raise ParameterError(
                f"parameter wheelset.wheel_position: wheels overlap (a must be < l/2 = "
                f"{length / 2.0} m), got {self.wheel_position!r}"
            )
        if not self.gear_position <= length:
            raise ParameterError(
                f"parameter wheelset.gear_position: gear off the axle (0 <= c <= {length} m), "
                f"got {self.gear_position!r}"
            )

    # Derived section properties -------------------------------------------------------------
    @property
    def area(self) -> float:
        """Cross-section area S [m^2]."""
        return math.pi * self.axle_diameter**2 / 4.0

    @property
    def second_moment(self) -> float:
        """Second moment of area I = pi d^4 / 64 [m^4]."""
        return math.pi * self.axle_diameter**4 / 64.0

    @property
    def bending_stiffness(self) -> float:
        """EI [N m^2]."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass_per_length(self) -> float:
        """m = rho S [kg/m]."""
        return self.density * self.area

    @property
    def left_wheel_x(self) -> float:
        """x of the left wheel (loaded by Q1) [m]."""
        return self.wheel_position

    @property
    def right_wheel_x(self) -> float:
        """x of the right wheel (loaded by Q2) [m]."""
        return self.axle_length - self.wheel_position

    def bodies(self) -> list[tuple[float, float, float]]:
        """Rigid bodies as (x [m], mass [kg], rotary inertia [kg m^2]); the gear if it has mass."""
        out = [
            (self.left_wheel_x, self.wheel_mass, self.wheel_inertia),
            (self.right_wheel_x, self.wheel_mass, self.wheel_inertia),
        ]
        if self.gear_mass > 0.0 or self.gear_inertia > 0.0:
            out.append((self.gear_position, self.gear_mass, self.gear_inertia))
        return out

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> WheelsetParams:
        """Build from ``{"axle_length": ..., ...}`` (keys without the ``wheelset.`` prefix)."""
        result: WheelsetParams = _from_mapping(cls, WHEELSET_PARAMETERS, "wheelset.", values)
        return result


@dataclass(frozen=True)
class ModelParams:
    """Options of the model (:data:`MODEL_PARAMETERS`): elastic modes, modal damping."""

    elastic_modes: int = _d(MODEL_PARAMETERS, "model.elastic_modes")
    damping_ratio: float = _d(MODEL_PARAMETERS, "model.damping_ratio")

    def __post_init__(self) -> None:
        _check_fields(self, MODEL_PARAMETERS, "model.")

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> ModelParams:
        """Build from ``{"elastic_modes": ..., ...}`` (keys without the ``model.`` prefix)."""
        result: ModelParams = _from_mapping(cls, MODEL_PARAMETERS, "model.", values)
        return result


class _ParameterLoader(yaml.SafeLoader):
    """SafeLoader that also reads exponents without a sign (``2.1e11``, ``1e5``) as floats.

    PyYAML follows YAML 1.1, which needs ``2.1e+11``; ROS 2's own parameter-file parser (and YAML
    1.2) reads ``2.1e11`` as a double, so a file that works with a node works here too. Quoted
    scalars stay strings. Aliases (``*name``) are refused: rcl does not expand them, and a
    few of them nested expand a short file into billions of values ("billion laughs").
    """

    def compose_node(self, parent: Any, index: Any) -> Any:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()  # type: ignore[no-untyped-call]
            raise yaml.composer.ComposerError(
                None, None, f"alias *{event.anchor}: aliases are not supported", event.start_mark
            )
        return super().compose_node(parent, index)


_ParameterLoader.yaml_implicit_resolvers = {
    key: list(value) for key, value in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_ParameterLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Flatten nested mappings to dotted keys: ``{"a": {"b": 1}}`` -> ``{"a.b": 1}``."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(flatten(value, f"{name}."))
        else:
            out[name] = value
    return out


#: The most a parameter file may hold: 1 MiB and 10,000 names (a ':' counts as one, an upper
#: bound of the keys in block and flow style). A complete file of both nodes has 81 parameters
#: and a QoS override per topic, about 200 names in 20 kB; the limits are 50 times that. They
#: protect the start-up: rcl's parser checks each name against all before it (quadratic: 1.5 s
#: at 30,000 names, 10 s at 90,000, minutes at 300,000), inside rclpy.init, which no signal can
#: interrupt; at the limit it takes 0.2 s.
MAX_FILE_BYTES = 1 << 20
MAX_FILE_NAMES = 10_000


def check_parameter_file_size(path: str | Path) -> None:
    """Refuse a parameter file beyond :data:`MAX_FILE_BYTES` or :data:`MAX_FILE_NAMES`
    (:class:`ParameterError` naming the file and the limit); called before rcl reads it.

    Only regular files are checked (a missing one is left to the reader's own message)."""
    p = Path(path)
    try:
        st = p.stat()
        if not stat.S_ISREG(st.st_mode):
            return
        if st.st_size > MAX_FILE_BYTES:
            raise ParameterError(
                f"parameter file {p}: {st.st_size} bytes, more than the {MAX_FILE_BYTES} a "
                "parameter file may have (a complete file is about 20 kB; the limit keeps "
                "start-up, which no signal interrupts while rcl parses, under a second)"
            )
        with p.open("rb") as fh:
            names = fh.read(MAX_FILE_BYTES + 1).count(b":")
    except OSError:
        return
    if names > MAX_FILE_NAMES:
        raise ParameterError(
            f"parameter file {p}: {names} names (':'), more than the {MAX_FILE_NAMES} a "
            "parameter file may have (the nodes have 81 parameters; the limit keeps start-up, "
            "which no signal interrupts while rcl parses, under a second)"
        )


def _read_document(p: Path) -> Mapping[Any, Any]:
    """The parsed YAML document of parameter file ``p`` (parsed once per file version: the
    replay and the nodes' checks read the same file for both nodes)."""
    try:
        st = p.stat()
    except OSError as err:
        raise ParameterError(f"parameter file {p}: cannot be read ({err.strerror})") from err
    return _parse_document(str(p), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=16)
def _parse_document(path: str, _mtime_ns: int, _size: int) -> Mapping[Any, Any]:
    p = Path(path)
    check_parameter_file_size(p)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as err:
        raise ParameterError(f"parameter file {p}: cannot be read ({err.strerror})") from err
    except UnicodeDecodeError as err:
        raise ParameterError(
            f"parameter file {p}: not UTF-8 text (byte {err.object[err.start]:#04x} at offset "
            f"{err.start})"
        ) from err
    try:
        doc = yaml.load(text, Loader=_ParameterLoader)  # a SafeLoader subclass
    except yaml.YAMLError as err:
        # One line: PyYAML's own message spans several, with a drawing of the context.
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or str(err).splitlines()[0]
        raise ParameterError(f"parameter file {p}: not valid YAML{where} ({problem})") from err
    if not isinstance(doc, Mapping):
        raise ParameterError(f"parameter file {p}: expected a mapping of node sections")
    return doc


def _applying_sections(doc: Mapping[Any, Any], node_name: str | None) -> list[Any]:
    """The sections of ``doc`` that apply to ``node_name``: ``/**`` (or ``**``) first, then
    the node's own (``name``, ``/**/name``, ``/ns/name``), as ROS applies them."""
    wildcard = [k for k in doc if str(k).strip("/") in ("**", "")]
    specific: list[Any] = []
    if node_name:
        base = node_name.strip("/").split("/")[-1]
        specific = [
            k for k in doc if str(k).strip("/").split("/")[-1] == base and k not in wildcard
        ]
    return wildcard + specific


def _nothing_applies(p: Path, doc: Mapping[Any, Any], readers: Sequence[str | None]) -> str:
    found = ", ".join(repr(str(k)) for k in doc) or "nothing"
    named = [r for r in readers if r]
    whom = f"to the {' or '.join(named)} node" if named else "to every node"
    need = "'/**'" + "".join(f" or '{r}'" for r in named)
    return (
        f"parameter file {p}: no section applies {whom} (found {found}; need a {need} section "
        "with ros__parameters, e.g. '/**: {ros__parameters: {wheelset: {gear_mass: 350.0}}}'; "
        "docs/parameters.md)"
    )


def load_parameter_file(
    path: str | Path, node_name: str | None = None, readers: Sequence[str | None] | None = None
) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file into a flat dotted dict.

    Sections ``/**`` and ``**`` apply to every node; a section named after ``node_name`` (with or
    without a namespace wildcard ``/**/``) is applied on top, as ROS does.

    The one rule of every verb and node (docs/parameters.md): a file from which nothing
    applies is an error. ``readers`` are the nodes the caller reads the file for (default:
    ``node_name`` alone; None: the command line, which needs a ``/**`` section); at least one
    section must apply to one of them, else :class:`ParameterError` names what the file has.
    """
    p = Path(path)
    doc = _read_document(p)
    who: Sequence[str | None] = (node_name,) if readers is None else readers
    if not any(_applying_sections(doc, r) for r in who):
        # Without this, a file of node-specific sections read for no node (the command line),
        # or a file without the '/**: ros__parameters:' wrapper, would silently give the
        # built-in defaults instead of the user's values.
        raise ParameterError(_nothing_applies(p, doc, who))
    merged: dict[str, Any] = {}
    for key in _applying_sections(doc, node_name):
        section = doc[key]
        if not isinstance(section, Mapping) or "ros__parameters" not in section:
            raise ParameterError(f"parameter file {p}: section '{key}' has no ros__parameters")
        params = section["ros__parameters"]
        if not isinstance(params, Mapping):
            raise ParameterError(f"parameter file {p}: {key}.ros__parameters is not a mapping")
        merged.update(flatten(params))
    return merged


def parse_override(text: str) -> tuple[str, Any]:
    """Parse ``KEY=VALUE`` (VALUE as YAML: ``2.1e+11``, ``true``, ``"id"``)."""
    if "=" not in text:
        raise ParameterError(f"override {text!r}: expected KEY=VALUE")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ParameterError(f"override {text!r}: empty KEY")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise ParameterError(f"override {key}: value {raw!r} is not valid YAML") from err
    if isinstance(value, str):
        # PyYAML reads 2.1e11 as a string: accept plain float syntax too.
        with contextlib.suppress(ValueError):
            value = float(value) if value.strip() and _looks_numeric(value) else value
    return key, value


def _looks_numeric(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def apply_overrides(flat: Mapping[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Return ``flat`` with each ``KEY=VALUE`` of ``overrides`` applied."""
    out = dict(flat)
    for text in overrides:
        key, value = parse_override(text)
        out[key] = value
    return out


def split_sections(flat: Mapping[str, Any]) -> tuple[WheelsetParams, ModelParams]:
    """Build the wheelset and model parameters from a flat dotted dict (other keys ignored)."""
    for section in ("wheelset", "model"):
        if section in flat:  # e.g. ``wheelset: 5`` in YAML: not a mapping of parameters
            raise ParameterError(
                f"parameter {section}: expected a mapping of {section}.* parameters, got "
                f"{flat[section]!r}"
            )
    wheel = {k.split(".", 1)[1]: v for k, v in flat.items() if k.startswith("wheelset.")}
    model = {k.split(".", 1)[1]: v for k, v in flat.items() if k.startswith("model.")}
    return WheelsetParams.from_mapping(wheel), ModelParams.from_mapping(model)


def default_config_path() -> Path:
    """Path of ``wheelset_060ea.yaml``: installed share/ (colcon) or the source tree (pip -e)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("wheelset_monitor")) / "config"
        if (share / "wheelset_060ea.yaml").is_file():
            return share / "wheelset_060ea.yaml"
    except Exception:
        pass
    return Path(__file__).resolve().parent / "wheelset_060ea.yaml"


_FALLBACK_SAID: set[str] = set()


def default_parameters(node_name: str | None = None) -> dict[str, Any]:
    """The default parameter file's values, flat (as :func:`load_parameter_file`).

    The file is :func:`default_config_path`, found the same way for every verb. If it is
    missing (a broken install), the built-in defaults apply and one line on stderr says so.
    """
    path = default_config_path()
    if path.is_file():
        return load_parameter_file(path, node_name)
    if str(path) not in _FALLBACK_SAID:
        _FALLBACK_SAID.add(str(path))
        print(
            f"warning: default parameter file {path} not found: using the built-in defaults "
            "(the paper's 060EA wheelset)",
            file=sys.stderr,
        )
    return {}


def with_changes(params: WheelsetParams, **changes: Any) -> WheelsetParams:
    """Return a validated copy of ``params`` with ``changes`` applied."""
    return replace(params, **changes)
