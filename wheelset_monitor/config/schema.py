"""The parameter schema: each parameter's name, default, unit, range and description, once.

A :class:`Param` describes one parameter and validates a value of it (:meth:`Param.check`,
raising :class:`ParameterError` that names the parameter, the value and, for a physical limit,
the reason) and says what it accepts as data (:attr:`Param.descriptor`: type, description
with unit, bounds inclusive or not, read-only). A :class:`Schema` is the ordered table of a
node's (or a pipeline's) parameters and the :class:`Relation` (orders) between them, checked
by :meth:`Schema.validate`. The validators (:func:`number`, :func:`integer`, :func:`text`,
:func:`numbers`) are the only hand-written value checks of the parameters; everything else
calls them.

The tables live with what they configure: ``wheelset.*`` and ``model.*`` in
:mod:`wheelset_monitor.config.params`, the deflection node's in
:mod:`wheelset_monitor.deflection.schema`, the FRF monitor's in
:mod:`wheelset_monitor.monitor.params`. ``docs/parameters.md`` is generated from them
(:func:`markdown_table`), and a test keeps it so.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ParameterError

__all__ = [
    "Param",
    "ParamDescriptor",
    "Relation",
    "Schema",
    "did_you_mean",
    "finite_number",
    "integer",
    "markdown_table",
    "number",
    "numbers",
    "refuse_unknown",
    "shown",
    "text",
]


def shown(value: Any) -> str:
    """A value as a user wrote it: ``2.5``, ``'abc'``, ``[1.0, 2.0]`` (no Python type names)."""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        return "[" + ", ".join(shown(v) for v in value) + "]"
    if isinstance(value, str):
        return repr(value)
    if value is None or isinstance(value, (bool, int)):
        return repr(value)
    return f"a {type(value).__name__}"


def _bound(x: float) -> str:
    return f"{x:g}"


def finite_number(name: str, value: Any) -> float:
    """Return ``value`` as a finite float, or raise naming parameter ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"parameter {name}: expected a number, got {shown(value)}")
    try:
        v = float(value)
    except OverflowError:  # an int beyond a double
        raise ParameterError(f"parameter {name}: must be finite, got {value}") from None
    if not math.isfinite(v):
        raise ParameterError(f"parameter {name}: must be finite, got {shown(value)}")
    return v


def interval_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    """``(0, 10]``, ``> 0``, ``>= 0``, ``< 1``, ``any``."""
    if math.isinf(lo) and math.isinf(hi):
        return "any"
    if math.isinf(hi):
        return f"{'>' if lo_open else '>='} {_bound(lo)}"
    if math.isinf(lo):
        return f"{'<' if hi_open else '<='} {_bound(hi)}"
    return f"{'(' if lo_open else '['}{_bound(lo)}, {_bound(hi)}{')' if hi_open else ']'}"


def number(
    name: str,
    value: Any,
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    why_lo: str = "",
    why_hi: str = "",
    unit: str = "",
) -> float:
    """A finite number in the range (``lo_open``/``hi_open``: strict bounds), as float.

    The error says which bound is broken: ``must be > 0``, or ``must be <= 10 m (longer than
    any rail axle)`` where ``why_lo``/``why_hi`` explain a physical limit; the whole interval
    when both bounds are finite and neither has a reason.
    """
    v = finite_number(name, value)
    below = v <= lo if lo_open else v < lo
    above = v >= hi if hi_open else v > hi
    if not (below or above):
        return v
    why = why_lo if below else why_hi
    if why or why_lo or why_hi or math.isinf(lo) or math.isinf(hi):
        if below:
            rule = interval_text(lo, math.inf, lo_open, False)
        else:
            rule = interval_text(-math.inf, hi, False, hi_open)
        if why:
            u = f" {unit}" if unit and unit != "1" else ""
            rule = f"{rule}{u} ({why})"
        raise ParameterError(f"parameter {name}: must be {rule}, got {shown(value)}")
    rule = interval_text(lo, hi, lo_open, hi_open)
    raise ParameterError(f"parameter {name}: must be in {rule}, got {shown(value)}")


def integer(name: str, value: Any, lo: int, hi: int) -> int:
    """An integer in ``lo..hi``."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(
            f"parameter {name}: expected an integer in {lo}..{hi}, got {shown(value)}"
        )
    return int(value)


def text(name: str, value: Any, choices: Sequence[str] = (), *, non_empty: bool = False) -> str:
    """A string (one of ``choices`` if given; not empty if ``non_empty``)."""
    if not isinstance(value, str) or (non_empty and not value):
        what = "a non-empty string" if non_empty else "a string"
        raise ParameterError(f"parameter {name}: expected {what}, got {shown(value)}")
    if choices and value not in choices:
        options = " or ".join(repr(c) for c in choices)
        raise ParameterError(f"parameter {name}: expected {options}, got {shown(value)}")
    return value


def numbers(
    name: str, value: Any, count: int | None = None, lo: float = -math.inf
) -> tuple[float, ...]:
    """A list of finite numbers >= ``lo`` (exactly ``count`` of them if given; else >= 1)."""
    want = f"{count} numbers" if count else "a non-empty list of numbers"
    if lo > -math.inf:
        want += f" >= {_bound(lo)}"
    ok = isinstance(value, Sequence) and not isinstance(value, (str, bytes))
    ok = ok and (len(value) == count if count else len(value) > 0)
    out: list[float] = []
    if ok:
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                ok = False
                break
            f = float(v)
            if not (math.isfinite(f) and f >= lo):
                ok = False
                break
            out.append(f)
    if not ok:
        raise ParameterError(f"parameter {name}: expected {want}, got {shown(value)}")
    return tuple(out)


#: The ROS 2 parameter type of each :attr:`Param.kind`.
_ROS_TYPES = {
    "number": "double",
    "integer": "integer",
    "text": "string",
    "numbers": "double_array",
}


@dataclass(frozen=True)
class ParamDescriptor:
    """What a parameter accepts, for a declaration (a ROS ``ParameterDescriptor``) or a form.

    ``type``: ``double``, ``integer``, ``string`` or ``double_array``; ``description``: the
    one-line help (description, unit, range and reasons; :attr:`Param.help`); ``unit``: the
    unit alone (``""`` when none, ``"1"`` dimensionless). ``minimum`` / ``maximum``: the
    bounds of a number or an integer (of each element of a ``double_array``), ``None`` when
    unbounded on that side; ``min_inclusive`` / ``max_inclusive``: whether the bound itself is
    accepted (an integer's bounds always are). ``choices``: the accepted strings (empty: any);
    ``count``: the length of a ``double_array`` (None: any non-empty); ``read_only``: a change
    needs a restart (declare it read-only).
    """

    name: str
    type: str
    description: str
    unit: str
    minimum: float | None
    maximum: float | None
    min_inclusive: bool
    max_inclusive: bool
    choices: tuple[str, ...]
    count: int | None
    read_only: bool


@dataclass(frozen=True)
class Param:
    """One parameter. ``kind``: ``number`` (``lo``..``hi``, strict with ``lo_open`` /
    ``hi_open``; ``why_lo`` / ``why_hi``: why a physical limit), ``integer`` (``lo``..``hi``),
    ``text`` (``choices``; ``lo`` > 0: not empty) or ``numbers`` (a list, ``count`` long if
    given, each >= ``lo``).
    ``read_only``: fixed at startup (a ROS read-only parameter)."""

    name: str
    default: Any
    unit: str
    description: str
    kind: str = "number"
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    hi_open: bool = False
    why_lo: str = ""
    why_hi: str = ""
    choices: tuple[str, ...] = ()
    count: int | None = None
    read_only: bool = False

    def check(self, value: Any) -> Any:
        """The validated value (float, int, str or tuple of floats); raises ParameterError."""
        if value is None:
            raise ParameterError(f"parameter {self.name}: not set")
        if self.kind == "number":
            return number(
                self.name,
                value,
                self.lo,
                self.hi,
                lo_open=self.lo_open,
                hi_open=self.hi_open,
                why_lo=self.why_lo,
                why_hi=self.why_hi,
                unit=self.unit,
            )
        if self.kind == "integer":
            return integer(self.name, value, int(self.lo), int(self.hi))
        if self.kind == "text":
            return text(self.name, value, self.choices, non_empty=self.lo > 0)
        if self.kind == "numbers":
            return numbers(self.name, value, self.count, self.lo)
        raise AssertionError(f"parameter {self.name}: unknown kind {self.kind!r}")

    @property
    def range_text(self) -> str:
        """The accepted values in words: ``(0, 10]``, ``'hann'``, ``1..200``, ``2 numbers``."""
        if self.kind == "number":
            return interval_text(self.lo, self.hi, self.lo_open, self.hi_open)
        if self.kind == "integer":
            return f"{int(self.lo)}..{int(self.hi)}"
        if self.kind == "text":
            if self.choices:
                return " or ".join(f"'{c}'" for c in self.choices)
            return "non-empty text" if self.lo > 0 else "text"
        n = f"{self.count} numbers" if self.count else "list of numbers"
        return n + (f" >= {_bound(self.lo)}" if self.lo > -math.inf else "")

    @property
    def descriptor(self) -> ParamDescriptor:
        """Type, description with unit, bounds (inclusive or not) and read-only, as data."""
        bounded = self.kind in ("number", "integer", "numbers")
        lo = self.lo if bounded and math.isfinite(self.lo) else None
        hi = self.hi if bounded and math.isfinite(self.hi) and self.kind != "numbers" else None
        return ParamDescriptor(
            name=self.name,
            type=_ROS_TYPES[self.kind],
            description=self.help,
            unit=self.unit,
            minimum=None if lo is None else float(lo),
            maximum=None if hi is None else float(hi),
            min_inclusive=self.kind == "integer" or not self.lo_open,
            max_inclusive=self.kind == "integer" or not self.hi_open,
            choices=self.choices,
            count=self.count,
            read_only=self.read_only,
        )

    @property
    def help(self) -> str:
        """Description, unit, range and reason on one line (a ROS parameter's description)."""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.description}{unit}; {self.range_text}{self.reasons}"

    @property
    def reasons(self) -> str:
        """`` (below: why; above: why)`` for the limits that have a reason, or ``""``."""
        parts = [
            f"{side}: {w}" for side, w in (("below", self.why_lo), ("above", self.why_hi)) if w
        ]
        return f" ({'; '.join(parts)})" if parts else ""


@dataclass(frozen=True)
class Relation:
    """An order between two parameters of one schema: ``lower < upper`` (``strict``) or
    ``lower <= upper``. When broken, the error names the parameter that was moved off its
    default (``upper`` when both or neither were) and its allowed range in terms of the other's
    value: ``parameter monitor.warn_sigma: must be > monitor.hysteresis_sigma (1), got 0.0``."""

    lower: str
    upper: str
    strict: bool = True

    def check(self, values: Mapping[str, Any], schema: Schema) -> None:
        lo, hi = float(values[self.lower]), float(values[self.upper])
        if lo < hi or (not self.strict and lo == hi):
            return
        moved_lo = values[self.lower] != schema[self.lower].default
        moved_hi = values[self.upper] != schema[self.upper].default
        if moved_lo and not moved_hi:
            op = "<" if self.strict else "<="
            name, other, value = self.lower, self.upper, values[self.lower]
        else:
            op = ">" if self.strict else ">="
            name, other, value = self.upper, self.lower, values[self.upper]
        raise ParameterError(
            f"parameter {name}: must be {op} {other} ({_bound(float(values[other]))}), "
            f"got {shown(value)}"
        )


class Schema:
    """An ordered table of :class:`Param` (unique names) and the :class:`Relation` between
    them (those of the tables given are kept)."""

    def __init__(self, *tables: Iterable[Param], relations: Iterable[Relation] = ()) -> None:
        self._params: dict[str, Param] = {}
        self.relations: tuple[Relation, ...] = ()
        for table in tables:
            for p in table:
                if p.name in self._params:
                    raise AssertionError(f"parameter {p.name}: in the schema twice")
                self._params[p.name] = p
            if isinstance(table, Schema):
                self.relations += table.relations
        for r in relations:
            if r.lower not in self._params or r.upper not in self._params:
                raise AssertionError(f"relation {r}: a parameter outside the schema")
            self.relations += (r,)

    def __iter__(self) -> Iterator[Param]:
        return iter(self._params.values())

    def __contains__(self, name: object) -> bool:
        return name in self._params

    def __getitem__(self, name: str) -> Param:
        return self._params[name]

    def __len__(self) -> int:
        return len(self._params)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._params)

    def defaults(self) -> dict[str, Any]:
        return {p.name: p.default for p in self}

    def descriptors(self) -> tuple[ParamDescriptor, ...]:
        """:attr:`Param.descriptor` of every parameter, in table order."""
        return tuple(p.descriptor for p in self)

    def validate(self, flat: Mapping[str, Any]) -> dict[str, Any]:
        """Every parameter of the schema, validated: ``flat``'s value or the default; then
        the relations between them.

        Keys of ``flat`` outside the schema are ignored here (:func:`refuse_unknown`).
        """
        values = {p.name: p.check(flat.get(p.name, p.default)) for p in self}
        for r in self.relations:
            r.check(values, self)
        return values


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean wheelset.gear_mass?)`` or ``""``."""
    close = difflib.get_close_matches(name, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def refuse_unknown(names: Iterable[str], known: Iterable[str], where: str) -> None:
    """Raise naming the first of ``names`` not in ``known`` (with a "did you mean").

    ``where`` says where the name came from, e.g. ``"in params.yaml"`` or ``"in -p"``.
    """
    known_set = set(known)
    for name in names:
        if name not in known_set:
            raise ParameterError(
                f"parameter {name} {where}: not a parameter of the deflection or the FRF "
                f"monitor node{did_you_mean(name, known_set)}"
            )


def markdown_table(schema: Iterable[Param]) -> str:
    """The table of ``docs/parameters.md``: name, default, unit, range, description."""
    rows = ["| name | default | unit | range | description |", "|---|---|---|---|---|"]
    for p in schema:
        default = shown(list(p.default) if isinstance(p.default, tuple) else p.default)
        if isinstance(p.default, float):
            default = f"{p.default:g}"
        if isinstance(p.default, str):
            default = f'"{p.default}"'
        if p.kind == "numbers" and len(p.default) > 4:
            default = f"{len(p.default)} values"
        text_ = p.description + p.reasons
        if p.read_only:
            text_ += "; read-only (startup only)"
        rng = p.range_text.replace("|", "\\|")
        rows.append(f"| `{p.name}` | {default} | {p.unit} | {rng} | {text_} |")
    return "\n".join(rows) + "\n"
