"""Reading report files (report.json): bounded, regular files only, errors naming the file.

A baseline report is read with limits on its size, nesting depth and numbers (a 400-digit
number, a list where a name belongs, 100 000 levels of nesting, latin-1 text or a FIFO each give
one :class:`InputError` naming the file, never a hang or a traceback).
"""

from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError
from .detector import Baseline

__all__ = ["MAX_DEPTH", "MAX_REPORT_BYTES", "baselines_from_report", "read_json_file"]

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
    if _text_depth(text) > MAX_DEPTH:
        raise InputError(f"{what} {p}: nested deeper than {MAX_DEPTH} levels")
    try:
        doc = json.loads(text, parse_int=_number, parse_float=_number, parse_constant=_number)
    except (ValueError, RecursionError) as err:
        raise InputError(f"{what} {p}: not valid JSON ({err})") from err
    if _depth(doc) > MAX_DEPTH:
        raise InputError(f"{what} {p}: nested deeper than {MAX_DEPTH} levels")
    return doc


def baselines_from_report(path: str | Path, names: Sequence[str]) -> dict[str, Baseline]:
    """Baselines from a commissioning ``report.json`` (docs/interface.md): ``frequency_hz`` and, if
    present, ``sigma_hz`` of each mode in ``names``. Raises :class:`InputError` naming the file
    and the field at fault."""
    p = Path(path)
    doc = read_json_file(p, "baseline report")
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
