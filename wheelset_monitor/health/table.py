"""The input of the health assessment: frequency series as columns of numpy arrays.

Two sources give the same :class:`Series`: the ``results.parquet`` of ``fleet`` (read through
pyarrow, the only place here that imports it) and a CSV with at least the columns
``axle, mode, start_time, frequency_hz, sigma_hz`` and optionally ``temperature_c,
speed_mps, commissioning, status`` (read with the standard library's csv reader and numpy's
conversions: no per-row Python arithmetic). ``start_time`` is ISO-8601 (UTC; a trailing ``Z``
or ``+00:00`` is accepted) or seconds since the epoch.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["OPTIONAL", "REQUIRED", "Series", "concat", "read_csv", "read_parquet", "read_table"]

REQUIRED = ("axle", "mode", "start_time", "frequency_hz", "sigma_hz")
OPTIONAL = ("temperature_c", "speed_mps", "commissioning", "status")
#: Statuses of a row that carries no usable estimate (fleet's table).
NO_ESTIMATE = ("STALE", "FAILED")

F64 = NDArray[np.float64]


@dataclass(frozen=True)
class Series:
    """Rows of frequency estimates: ``axle`` and ``mode`` (object arrays of str), ``t_s``
    (start time, seconds since the epoch, UTC), ``frequency_hz``, ``sigma_hz``,
    ``temperature_c``, ``speed_mps`` (NaN where unknown), ``commissioning`` (bool), ``stale``
    (bool: the source said the row has no verdict: STALE or FAILED) and ``has_commissioning``
    (whether the source had that column at all)."""

    axle: NDArray[np.str_]
    mode: NDArray[np.str_]
    t_s: F64
    frequency_hz: F64
    sigma_hz: F64
    temperature_c: F64
    speed_mps: F64
    commissioning: NDArray[np.bool_]
    stale: NDArray[np.bool_]
    has_commissioning: bool = False

    def __len__(self) -> int:
        return int(self.t_s.size)


def concat(parts: Sequence[Series]) -> Series:
    """The rows of several tables, one after the other."""
    if len(parts) == 1:
        return parts[0]
    return Series(
        np.concatenate([p.axle for p in parts]),
        np.concatenate([p.mode for p in parts]),
        np.concatenate([p.t_s for p in parts]),
        np.concatenate([p.frequency_hz for p in parts]),
        np.concatenate([p.sigma_hz for p in parts]),
        np.concatenate([p.temperature_c for p in parts]),
        np.concatenate([p.speed_mps for p in parts]),
        np.concatenate([p.commissioning for p in parts]),
        np.concatenate([p.stale for p in parts]),
        any(p.has_commissioning for p in parts),
    )


def _floats(values: NDArray[np.str_], where: str, column: str) -> F64:
    """Strings to floats; an empty cell (or nan/null/NA) is NaN; anything else that is not a
    number is an error naming the file, column, row and value."""
    s = np.char.strip(values.astype(str))
    low = np.char.lower(s)
    empty = (s == "") | (low == "nan") | (low == "null") | (low == "na") | (low == "none")
    s = np.where(empty, "nan", s)
    try:
        return s.astype(np.float64)
    except ValueError:
        for i, v in enumerate(s):  # only on the error path: find the culprit
            try:
                float(v)
            except ValueError:
                raise InputError(
                    f"{where}: column {column!r}, row {i + 2}: not a number: {str(v)!r}"
                ) from None
        raise


def _bools(values: NDArray[np.str_], where: str, column: str) -> NDArray[np.bool_]:
    low = np.char.lower(np.char.strip(values.astype(str)))
    true = np.isin(low, ["true", "1", "yes", "t", "y"])
    false = np.isin(low, ["false", "0", "no", "f", "n", "", "nan", "null"])
    bad = ~(true | false)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise InputError(
            f"{where}: column {column!r}, row {i + 2}: not a boolean (true/false): "
            f"{str(values[i])!r}"
        )
    return np.asarray(true, dtype=bool)


def _times(values: NDArray[np.str_], where: str) -> F64:
    """ISO-8601 (UTC) or epoch seconds -> seconds since the epoch."""
    s = np.char.strip(values.astype(str))
    if s.size == 0:
        return np.empty(0)
    try:
        return s.astype(np.float64)
    except ValueError:
        pass
    # numpy parses ISO-8601 without a zone; UTC designators are dropped, other offsets are
    # converted one distinct value at a time (rare).
    bare = np.char.replace(np.char.replace(s, "+00:00", ""), "Z", "")
    bare = np.char.replace(bare, " ", "T")
    try:
        t = bare.astype("datetime64[us]")
        return (t - np.datetime64(0, "us")).astype(np.float64) * 1e-6
    except ValueError:
        pass
    out = np.empty(s.size)
    cache: dict[str, float] = {}
    for i, v in enumerate(s.tolist()):
        if v not in cache:
            try:
                d = datetime.fromisoformat(v.replace("Z", "+00:00"))
            except ValueError:
                raise InputError(
                    f"{where}: column 'start_time', row {i + 2}: not an ISO-8601 time or "
                    f"epoch seconds: {v!r}"
                ) from None
            if d.tzinfo is None:
                d = d.replace(tzinfo=timezone.utc)
            cache[v] = d.timestamp()
        out[i] = cache[v]
    return out


def _check(series: Series, where: str) -> Series:
    """Errors for what cannot be judged at all (naming the column and the first bad row)."""
    bad_t = ~np.isfinite(series.t_s)
    if np.any(bad_t):
        i = int(np.flatnonzero(bad_t)[0])
        raise InputError(f"{where}: column 'start_time', row {i + 2}: missing")
    empty = (series.axle == "") | (series.mode == "")
    if np.any(empty):
        i = int(np.flatnonzero(empty)[0])
        col = "axle" if series.axle[i] == "" else "mode"
        raise InputError(f"{where}: column {col!r}, row {i + 2}: empty")
    return series


def read_csv(path: str | Path) -> Series:
    """A CSV with a header row (module docstring). :class:`InputError` naming the file, the
    column and the row (1 = the header) at fault."""
    p = Path(path)
    where = f"table {p}"
    try:
        with p.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise InputError(f"{where}: empty file (expected a header with {REQUIRED})")
            names = [h.strip() for h in header]
            rows = list(reader)
    except OSError as err:
        raise InputError(f"{where}: cannot be read ({err.strerror or err})") from err
    except (UnicodeDecodeError, csv.Error) as err:
        raise InputError(f"{where}: not a UTF-8 CSV file ({err})") from err
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise InputError(
            f"{where}: missing column(s) {', '.join(missing)} (has: {', '.join(names)})"
        )
    n = len(names)
    lens = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    short = np.flatnonzero(lens != n)
    if short.size:
        i = int(short[0])
        raise InputError(f"{where}: row {i + 2} has {len(rows[i])} fields, the header {n}")
    cols: dict[str, NDArray[np.str_]] = {}
    if rows:
        for name, col in zip(names, zip(*rows, strict=True), strict=True):
            cols[name] = np.array(col, dtype=str)
    else:
        cols = {name: np.empty(0, dtype=str) for name in names}
    size = len(rows)

    def opt(name: str) -> F64:
        return _floats(cols[name], where, name) if name in cols else np.full(size, math.nan)

    status = (
        np.char.upper(np.char.strip(cols["status"]))
        if "status" in cols
        else np.full(size, "", dtype=str)
    )
    return _check(
        Series(
            np.char.strip(cols["axle"]).astype(str),
            np.char.strip(cols["mode"]).astype(str),
            _times(cols["start_time"], where),
            _floats(cols["frequency_hz"], where, "frequency_hz"),
            _floats(cols["sigma_hz"], where, "sigma_hz"),
            opt("temperature_c"),
            opt("speed_mps"),
            _bools(cols["commissioning"], where, "commissioning")
            if "commissioning" in cols
            else np.zeros(size, dtype=bool),
            np.isin(status, NO_ESTIMATE),
            "commissioning" in cols,
        ),
        where,
    )


def read_parquet(path: str | Path) -> Series:
    """A ``results.parquet`` of ``fleet`` (or any parquet file with the CSV's columns)."""
    p = Path(path)
    where = f"table {p}"
    try:
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq
    except ModuleNotFoundError as err:
        raise InputError(
            f"{where}: reading parquet needs the module 'pyarrow', not installed (pip install "
            "'wheelset_monitor[fleet]'), or give a CSV"
        ) from err
    try:
        table = pq.read_table(p)
    except (OSError, pa.ArrowException) as err:
        raise InputError(f"{where}: not a readable parquet file ({err})") from err
    names = table.column_names
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise InputError(
            f"{where}: missing column(s) {', '.join(missing)} (has: {', '.join(names)})"
        )
    if "mode" in names:  # fleet's error rows have no mode: not a frequency estimate
        table = table.filter(pc.is_valid(table.column("mode")))
    size = table.num_rows

    def num(name: str) -> F64:
        if name not in names:
            return np.full(size, math.nan)
        col = table.column(name)
        try:
            col = pc.cast(col, pa.float64())
        except pa.ArrowException as err:
            raise InputError(f"{where}: column {name!r} is not numeric ({col.type})") from err
        return np.asarray(col.to_numpy(zero_copy_only=False), dtype=np.float64)

    def text(name: str) -> NDArray[np.str_]:
        col = pc.fill_null(pc.cast(table.column(name), pa.string()), "")
        return np.asarray(col.to_numpy(zero_copy_only=False), dtype=str)

    tcol = table.column("start_time")
    if pa.types.is_timestamp(tcol.type):
        us = pc.cast(pc.cast(tcol, pa.timestamp("us", tz="UTC")), pa.int64())
        t_s = np.asarray(pc.fill_null(pc.cast(us, pa.float64()), math.nan).to_numpy(), float)
        t_s = t_s * 1e-6
    elif pa.types.is_floating(tcol.type) or pa.types.is_integer(tcol.type):
        t_s = num("start_time")
    else:
        t_s = _times(text("start_time"), where)
    if "start_time_s" in names:  # fleet's rows: its ROS time where start_time is null
        t_s = np.where(np.isfinite(t_s), t_s, num("start_time_s"))
    comm = np.zeros(size, dtype=bool)
    if "commissioning" in names:
        c = table.column("commissioning")
        if pa.types.is_boolean(c.type):
            comm = np.asarray(pc.fill_null(c, False).to_numpy(zero_copy_only=False), dtype=bool)
        else:
            comm = _bools(text("commissioning"), where, "commissioning")
    status = np.char.upper(text("status")) if "status" in names else np.full(size, "")
    return _check(
        Series(
            text("axle"),
            text("mode"),
            t_s,
            num("frequency_hz"),
            num("sigma_hz"),
            num("temperature_c"),
            num("speed_mps"),
            comm,
            np.isin(status, NO_ESTIMATE),
            "commissioning" in names,
        ),
        where,
    )


def read_table(path: str | Path) -> Series:
    """A table by its name: ``.parquet`` through pyarrow, anything else as CSV."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"table {p}: no such file")
    if p.is_dir():
        if (p / "results.parquet").is_file():  # a fleet's OUT
            return read_parquet(p / "results.parquet")
        raise InputError(f"table {p}: a directory without results.parquet")
    if p.suffix.lower() in (".parquet", ".pq"):
        return read_parquet(p)
    return read_csv(p)
