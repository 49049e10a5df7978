"""The fleet's table: one row per bag x axle x mode (an input that failed: one row with the
error), its columns, and ``results.parquet`` (Apache Parquet through pyarrow)."""

from __future__ import annotations

import hashlib
import math
import re
from collections.abc import Iterable, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

__all__ = [
    "COLUMNS",
    "axle_slug",
    "error_row",
    "read_parquet",
    "rows_from_report",
    "write_parquet",
]

#: Column -> (pyarrow type name, meaning). Every row has every column (null where unknown).
COLUMNS: dict[str, tuple[str, str]] = {
    "bag": ("string", "path of the bag (as found in this run or the run that processed it)"),
    "bag_hash": ("string", "BLAKE2b-128 of the bag's files: the bag's identity"),
    "axle": ("string", "wheelset namespace in the bag (/axle_1; / for none)"),
    "wheelset_id": ("string", "parameter wheelset.id of that axle"),
    "mode": ("string", "mode_1, mode_2 (null in an error row)"),
    "start_time": ("timestamp", "data time of the first sample (UTC)"),
    "start_time_s": ("float64", "the same, seconds of ROS time"),
    "duration_s": ("float64", "data duration [s]"),
    "method": ("string", "estimation method (frf, or the output-only method)"),
    "frequency_hz": ("float64", "natural frequency [Hz]"),
    "sigma_hz": ("float64", "its standard uncertainty [Hz]"),
    "damping_ratio": ("float64", "damping ratio"),
    "baseline_hz": ("float64", "baseline frequency [Hz]"),
    "baseline_sigma_hz": ("float64", "standard uncertainty of the baseline [Hz]"),
    "baseline_source": ("string", "model, report, parameters, commissioning..."),
    "shift_hz": ("float64", "frequency - baseline [Hz]"),
    "shift_percent": ("float64", "shift [%] of the baseline"),
    "z": ("float64", "|shift| / sqrt(sigma^2 + baseline sigma^2)"),
    "status": ("string", "OK, WARN, ERROR, STALE; FAILED when the input failed"),
    "reason": ("string", "why a mode has no verdict (STALE)"),
    "temperature_c": ("float64", "axle temperature [deg C] (where recorded)"),
    "speed_mps": ("float64", "vehicle speed [m/s] (where recorded)"),
    "error": ("string", "why the input failed (null: it did not)"),
    "commissioning": ("bool", "a commissioning run of --commissioning N"),
    "report": ("string", "the run's report.json, relative to OUT"),
    "config": ("string", "digest of the parameters and baseline the run used"),
    "elapsed_s": ("float64", "processing time on the worker [s]"),
    "worker": ("string", "address of the worker that processed it"),
}


def _num(x: Any) -> float | None:
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float)):
        return None
    return float(x) if math.isfinite(x) else None


def _z(m: Mapping[str, Any], baseline_sigma: float | None) -> float | None:
    if _num(m.get("z")) is not None:
        return _num(m.get("z"))
    shift, sigma = _num(m.get("shift_hz")), _num(m.get("sigma_hz"))
    if shift is None or sigma is None:
        return None
    sc = math.hypot(sigma, baseline_sigma or 0.0)
    return abs(shift) / sc if sc > 0 else None


def rows_from_report(
    report: Mapping[str, Any],
    base: Mapping[str, Any],
    data_start_s: float | None,
    baseline_sigma: Mapping[str, float],
) -> list[dict[str, Any]]:
    """One row per mode of a replay report; ``base``: the columns shared by the rows (bag,
    axle, ...)."""
    duration = _num(report.get("input", {}).get("duration_s"))
    rows = []
    for m in report.get("modes", []):
        name = str(m.get("name"))
        sb = _num(m.get("baseline_sigma_hz"))
        if sb is None and m.get("baseline_source") != "model":
            sb = baseline_sigma.get(name)
        if sb is None and m.get("baseline_source") == "model":
            sb = 0.0
        row: dict[str, Any] = dict.fromkeys(COLUMNS)
        row.update(base)
        values: dict[str, Any] = {
            "mode": name,
            "start_time_s": data_start_s,
            "duration_s": duration,
            "method": str(m.get("method", "frf")),
            "frequency_hz": _num(m.get("frequency_hz")),
            "sigma_hz": _num(m.get("sigma_hz")),
            "damping_ratio": _num(m.get("damping_ratio")),
            "baseline_hz": _num(m.get("baseline_hz")),
            "baseline_sigma_hz": sb,
            "baseline_source": m.get("baseline_source"),
            "shift_hz": _num(m.get("shift_hz")),
            "shift_percent": _num(m.get("shift_percent")),
            "z": _z(m, sb),
            "status": str(m.get("status")),
            "reason": m.get("reason"),
            "temperature_c": _num(m.get("temperature_c")),
            "speed_mps": _num(m.get("speed_mps")),
        }
        row.update(values)
        rows.append(row)
    return rows


def error_row(base: Mapping[str, Any], error: str) -> dict[str, Any]:
    """The row of an input that failed: ``status`` FAILED, ``error`` the message."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update(base)
    row["status"], row["error"] = "FAILED", error
    return row


def _arrow_type(name: str) -> Any:
    import pyarrow as pa

    return {
        "string": pa.string(),
        "float64": pa.float64(),
        "bool": pa.bool_(),
        "timestamp": pa.timestamp("us", tz="UTC"),
    }[name]


def sort_key(row: Mapping[str, Any]) -> tuple[Any, ...]:
    t = row.get("start_time_s")
    return (
        str(row.get("axle") or ""),
        math.inf if t is None else t,
        str(row.get("bag") or ""),
        str(row.get("mode") or ""),
    )


def write_parquet(path: Path, rows: Iterable[Mapping[str, Any]]) -> int:
    """Write ``rows`` (sorted: axle, start time, bag, mode) to ``path`` atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    ordered = sorted(rows, key=sort_key)
    arrays = {}
    for col, (kind, _) in COLUMNS.items():
        if col == "start_time":
            vals: list[Any] = [
                None
                if r.get("start_time_s") is None
                else datetime.fromtimestamp(float(r["start_time_s"]), tz=timezone.utc)
                for r in ordered
            ]
        else:
            vals = [r.get(col) for r in ordered]
        arrays[col] = pa.array(vals, type=_arrow_type(kind))
    table = pa.table(arrays)
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    tmp.replace(path)
    return len(ordered)


def read_parquet(path: str | Path, columns: Sequence[str] | None = None) -> list[dict[str, Any]]:
    """The rows of a results.parquet as dicts."""
    import pyarrow.parquet as pq

    return list(pq.read_table(path, columns=list(columns) if columns else None).to_pylist())


def axle_slug(namespace: str) -> str:
    """A file name for an axle, one per namespace (two axles never share a baseline, plot or
    run key): ``/loco_7/axle_1`` -> ``loco_7.axle_1`` (a ROS name has no ``.``, so
    ``/loco_7_axle_1`` -> ``loco_7_axle_1`` stays apart); the root -> ``root``; any other text
    (not a valid ROS namespace, or ``/root``) -> its letters and a hash, ``x_y-1a2b3c4d``."""
    s = namespace.strip("/")
    if not s:
        return "root"
    if s != "root" and re.fullmatch(r"[A-Za-z0-9_]+(?:/[A-Za-z0-9_]+)*", s):
        return s.replace("/", ".")
    h = hashlib.blake2b(namespace.encode("utf-8", "surrogatepass"), digest_size=4).hexdigest()
    return f"{re.sub(r'[^A-Za-z0-9_]+', '_', s)[:64]}-{h}"
