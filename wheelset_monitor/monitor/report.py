"""Reading report files (report.json) and baseline files: the one reader, one set of rules.

Every file is read once, with limits on its size, nesting depth and numbers (a 400-digit
number, a list where a name belongs, 100 000 levels of nesting, latin-1 text or a FIFO each give
one :class:`InputError` naming the file, never a hang or a traceback): :func:`read_json_file`,
and :func:`parse_json_text` for a file's text already in memory (the fleet ships it to its
workers). On top: a commissioning report as baselines (:func:`baselines_from_report`) or as the
input of a compensated baseline (:func:`read_report`), and a ``--baseline`` /
``monitor.baseline_report`` file of either kind with the method of its estimates
(:func:`read_baseline`).
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import InputError
from .baseline import (
    BASELINE_FORMAT,
    MODES,
    CommissioningReport,
    CompensatedBaseline,
    as_number,
)
from .detector import Baseline

__all__ = [
    "MAX_DEPTH",
    "MAX_REPORT_BYTES",
    "BaselineFile",
    "baselines_from_report",
    "load_baseline",
    "parse_json_text",
    "read_baseline",
    "read_json_file",
    "read_report",
    "read_text_file",
]

#: Largest report file read [bytes].
MAX_REPORT_BYTES = 4 * 1024 * 1024
#: Deepest nesting of lists and objects accepted.
MAX_DEPTH = 32
#: Longest number literal accepted (digits and signs; a float needs at most 25 or so).
_MAX_NUMBER_CHARS = 40


def _number(text: str) -> float:
    if len(text) > _MAX_NUMBER_CHARS:
        raise ValueError(f"number with {len(text)} characters")
    return float(text)


def _depth(doc: Any) -> int:
    """Nesting depth of a parsed document (iterative: no recursion limit)."""
    deepest = 0
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, (list, dict)):
            deepest = max(deepest, d)
            if d > MAX_DEPTH:
                return d
            items = node.values() if isinstance(node, dict) else node
            stack.extend((v, d + 1) for v in items)
    return deepest


def _text_depth(text: str) -> int:
    """Largest bracket nesting of JSON text, outside strings (checked before parsing)."""
    depth = deepest = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_DEPTH:
                    return deepest
        elif ch in "]}":
            depth -= 1
    return deepest


def read_json_file(path: str | Path, what: str = "report") -> Any:
    """The JSON document in ``path``: a regular file of at most :data:`MAX_REPORT_BYTES`, UTF-8,
    nesting at most :data:`MAX_DEPTH`, numbers of at most 40 characters. Anything else raises
    :class:`InputError` naming ``what`` and the file."""
    return parse_json_text(read_text_file(path, what), f"{what} {Path(path)}")


def read_text_file(path: str | Path, what: str = "report") -> str:
    """The text of ``path``: a regular file of at most :data:`MAX_REPORT_BYTES`, UTF-8 (opened
    without blocking: a FIFO is refused, not waited on); :class:`InputError` naming ``what``
    and the file otherwise."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as err:
        raise InputError(f"{what} {p}: cannot be read ({err.strerror})") from err
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise InputError(f"{what} {p}: not a regular file")
        if info.st_size > MAX_REPORT_BYTES:
            raise InputError(
                f"{what} {p}: {info.st_size} bytes, larger than {MAX_REPORT_BYTES} bytes"
            )
        with os.fdopen(fd, "rb", closefd=False) as f:
            raw = f.read(MAX_REPORT_BYTES + 1)
    except OSError as err:
        raise InputError(f"{what} {p}: cannot be read ({err.strerror})") from err
    finally:
        os.close(fd)
    if len(raw) > MAX_REPORT_BYTES:
        raise InputError(f"{what} {p}: larger than {MAX_REPORT_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(f"{what} {p}: not UTF-8 text (byte {err.start})") from err
    return text


def parse_json_text(text: str, where: str) -> Any:
    """The JSON document of ``text`` (a file's, read by :func:`read_json_file` or kept in
    memory) under the same rules: at most :data:`MAX_REPORT_BYTES`, nesting at most
    :data:`MAX_DEPTH`, numbers of at most 40 characters; :class:`InputError` starting with
    ``where`` otherwise."""
    if len(text) > MAX_REPORT_BYTES:
        raise InputError(f"{where}: larger than {MAX_REPORT_BYTES} bytes")
    if _text_depth(text) > MAX_DEPTH:
        raise InputError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    try:
        doc = json.loads(text, parse_int=_number, parse_float=_number, parse_constant=_number)
    except (ValueError, RecursionError) as err:
        raise InputError(f"{where}: not valid JSON ({err})") from err
    if _depth(doc) > MAX_DEPTH:
        raise InputError(f"{where}: nested deeper than {MAX_DEPTH} levels")
    return doc


def baselines_from_report(path: str | Path, names: Sequence[str]) -> dict[str, Baseline]:
    """Baselines from a commissioning ``report.json`` (docs/interface.md): ``frequency_hz`` and, if
    present, ``sigma_hz`` of each mode in ``names``. Raises :class:`InputError` naming the file
    and the field at fault."""
    p = Path(path)
    return _report_baselines(read_json_file(p, "baseline report"), p, names)


def _report_baselines(doc: Any, p: Path, names: Sequence[str]) -> dict[str, Baseline]:
    """:func:`baselines_from_report` of the document ``doc`` read from ``p``."""
    modes = doc.get("modes") if isinstance(doc, Mapping) else None
    if not isinstance(modes, list):
        raise InputError(f"baseline report {p}: field 'modes' missing or not a list")
    by_name = {
        m["name"]: m for m in modes if isinstance(m, Mapping) and isinstance(m.get("name"), str)
    }
    out: dict[str, Baseline] = {}
    for name in names:
        m = by_name.get(name)
        if m is None:
            raise InputError(f"baseline report {p}: no mode named {name!r} in 'modes'")
        f = m.get("frequency_hz")
        if (
            isinstance(f, bool)
            or not isinstance(f, (int, float))
            or not math.isfinite(f)
            or f <= 0
        ):
            raise InputError(f"baseline report {p}: modes[{name}].frequency_hz invalid: {f!r}")
        s = m.get("sigma_hz", 0.0)
        if s is None or isinstance(s, bool) or not isinstance(s, (int, float)):
            s = 0.0
        if not math.isfinite(s) or s < 0:
            raise InputError(f"baseline report {p}: modes[{name}].sigma_hz invalid: {s!r}")
        out[name] = Baseline(float(f), float(s), "report")
    return out


def read_report(path: str | Path, names: Sequence[str] = MODES) -> CommissioningReport:
    """A commissioning report.json; :class:`InputError` naming the file and field at fault."""
    p = Path(path)
    doc = read_json_file(p, "report")
    if not isinstance(doc, Mapping) or not isinstance(doc.get("modes"), list):
        raise InputError(f"report {p}: field 'modes' missing or not a list")
    ws = doc.get("wheelset")
    wid = ws.get("id") if isinstance(ws, Mapping) else None
    if not isinstance(wid, str) or not wid:
        raise InputError(f"report {p}: field 'wheelset.id' missing (a report of replay names it)")
    by_name = {m.get("name"): m for m in doc["modes"] if isinstance(m, Mapping)}
    modes: dict[str, tuple[float, float, float, float | None]] = {}
    methods = set()
    for name in names:
        m = by_name.get(name)
        if m is None:
            raise InputError(f"report {p}: no mode named {name!r} in 'modes'")
        f, s = as_number(m.get("frequency_hz")), as_number(m.get("sigma_hz"))
        if f is None or f <= 0.0:
            raise InputError(f"report {p}: modes[{name}].frequency_hz invalid: "
                             f"{m.get('frequency_hz')!r}")  # fmt: skip
        if s is None or s <= 0.0:
            raise InputError(f"report {p}: modes[{name}].sigma_hz invalid: {m.get('sigma_hz')!r}")
        t = as_number(m.get("temperature_c"))
        if t is None:
            raise InputError(
                f"report {p}: modes[{name}].temperature_c missing or invalid "
                f"({m.get('temperature_c')!r}): the run had no usable 'temperature' topic"
            )
        v = as_number(m.get("speed_mps"))
        modes[name] = (f, s, t, v)
        methods.add(str(m.get("method", "frf")))
    if len(methods) != 1:
        raise InputError(f"report {p}: modes estimated by different methods {sorted(methods)}")
    return CommissioningReport(str(p), wid, methods.pop(), modes)


@dataclass(frozen=True)
class BaselineFile:
    """A baseline file as read once: its ``baselines`` (a report's, by mode name, or a
    compensated baseline) and the ``method`` of the estimates it holds (a compensated
    baseline's ``method``; a report's modes' if they name one method, else "frf")."""

    path: str
    baselines: dict[str, Baseline] | CompensatedBaseline
    method: str


def _method(doc: Mapping[str, Any]) -> str:
    if "method" in doc:  # a compensated baseline (docs/baselines.md) says it once
        return str(doc["method"])
    modes = doc.get("modes")
    methods = {str(m.get("method", "frf")) for m in modes or [] if isinstance(m, Mapping)}
    return methods.pop() if len(methods) == 1 else "frf"


def read_baseline(path: str | Path, names: Sequence[str] = MODES) -> BaselineFile:
    """A baseline file, read once: a commissioning report.json (its modes' frequency_hz and
    sigma_hz, as :func:`baselines_from_report`) or a compensated baseline (``format``
    :data:`BASELINE_FORMAT`). :class:`InputError` naming the file and field at fault."""
    p = Path(path)
    doc = read_json_file(p, "baseline")
    if isinstance(doc, Mapping) and doc.get("format") == BASELINE_FORMAT:
        return BaselineFile(
            str(p), CompensatedBaseline.from_dict(doc, f"baseline {p}"), _method(doc)
        )
    return BaselineFile(str(p), _report_baselines(doc, p, names), _method(doc))


def load_baseline(
    path: str | Path, names: Sequence[str] = MODES
) -> dict[str, Baseline] | CompensatedBaseline:
    """The baselines of :func:`read_baseline`."""
    return read_baseline(path, names).baselines
