"""The assessment's files: ``health.parquet`` (one row per axle x mode x run; through pyarrow),
``advisories.json`` and, on request, ``report.html`` (:mod:`.html`)."""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..errors import InputError
from .engine import Assessment

__all__ = [
    "FORMAT",
    "advisories_doc",
    "fleet_health",
    "summary_lines",
    "write_advisories",
    "write_html",
    "write_outputs",
    "write_parquet",
]

FORMAT = "wheelset_monitor.health"
VERSION = 1


def _atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _clean(x: Any) -> Any:
    """JSON without NaN or infinities (null instead)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    return x


def advisories_doc(a: Assessment, sources: Sequence[str] = ()) -> dict[str, Any]:
    """The advisories.json document (docs/interface.md)."""
    by_level = dict.fromkeys(("NONE", "WATCH", "INSPECT", "URGENT"), 0)
    for ax in a.axles:
        by_level[ax["advisory"]] += 1
    cfg = a.config
    doc: dict[str, Any] = _clean({
        "format": FORMAT,
        "version": VERSION,
        "generated": datetime.now(tz=timezone.utc).isoformat().replace("+00:00", "Z"),
        "inputs": list(sources),
        "method": {
            "chart": cfg.chart.kind,
            "floor_percent": cfg.floor_percent,
            "runs_per_day": cfg.runs_per_day,
            "design_false_inspect_per_axle_year": cfg.inspect_rate,
            "design_false_watch_per_axle_year": cfg.watch_rate,
            "window_days": cfg.window_days,
            "interval": 0.9,
            "settings": cfg.describe(),
        },
        "counts": dict(a.counts, **{f"advisory_{k}": v for k, v in by_level.items()}),
        "axles": a.axles,
    })  # fmt: skip
    return doc


def write_advisories(a: Assessment, path: Path, sources: Sequence[str] = ()) -> None:
    _atomic(path, json.dumps(advisories_doc(a, sources), indent=1) + "\n")


def write_html(a: Assessment, path: Path, sources: Sequence[str] = ()) -> None:
    from .html import render_html

    _atomic(path, render_html(a, sources))


def write_parquet(a: Assessment, path: Path) -> None:
    """health.parquet: the columns of :attr:`Assessment.rows`, ``start_time`` as a UTC
    timestamp beside ``start_time_s``."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as err:
        raise InputError(
            f"{path}: writing parquet needs the module 'pyarrow', not installed (pip install "
            "'wheelset_monitor[fleet]')"
        ) from err
    cols: dict[str, Any] = {}
    t = a.rows["start_time_s"].astype(float)
    cols["start_time"] = pa.array((t * 1e6).astype("int64"), type=pa.int64()).cast(
        pa.timestamp("us", tz="UTC")
    )
    for name, arr in a.rows.items():
        if arr.dtype == object or arr.dtype.kind in "US":
            cols[name] = pa.array(arr.astype(str).tolist(), type=pa.string())
        elif arr.dtype == bool:
            cols[name] = pa.array(arr, type=pa.bool_())
        else:
            v = np.asarray(arr, dtype=float)
            cols[name] = pa.array(v, type=pa.float64(), mask=~np.isfinite(v) & ~np.isinf(v))
    first = ("axle", "mode", "start_time")
    order = list(first) + [c for c in cols if c not in first]
    table = pa.table({c: cols[c] for c in order})
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def write_outputs(
    a: Assessment, out: Path, html: bool = False, sources: Sequence[str] = ()
) -> list[Path]:
    """advisories.json, health.parquet and (``html``) report.html in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "advisories.json"]
    write_advisories(a, paths[0], sources)
    if html:
        paths.append(out / "report.html")
        write_html(a, paths[-1], sources)
    paths.append(out / "health.parquet")
    write_parquet(a, paths[-1])
    return paths


def summary_lines(a: Assessment, paths: Sequence[Path], dt: float) -> list[str]:
    """What ``health`` (and ``fleet`` at its end) prints: one line per axle not at NONE, the
    counts, the files."""
    out = [f"{ax['advisory']:<8} {ax['axle']}: {ax['evidence']}" for ax in a.axles
           if ax["advisory"] != "NONE"]  # fmt: skip
    levels = [ax["advisory"] for ax in a.axles]
    summary = ", ".join(f"{lv} {levels.count(lv)}" for lv in ("URGENT", "INSPECT", "WATCH",
                                                              "NONE"))  # fmt: skip
    c = a.counts
    out.append(
        f"health: {c['axles']} axles, {c['rows']} rows ({c['stale']} without an estimate, "
        f"{c['outliers']} outliers, {c['duplicates']} duplicates): {summary}; {dt:.1f} s"
    )
    out.append("wrote " + ", ".join(str(p) for p in paths))
    return out


def fleet_health(out: Path, html: bool = True, log: TextIO | None = None) -> str | None:
    """The assessment of a fleet's ``OUT/results.parquet`` into ``OUT`` (advisories.json,
    health.parquet, report.html), run by ``fleet`` at its end. Never raises for what the table
    holds: returns a note (also printed to ``log``) when no assessment could be made."""
    from ..errors import WheelsetMonitorError
    from .engine import HealthConfig, assess
    from .table import read_parquet

    t0 = time.perf_counter()
    try:
        table = read_parquet(out / "results.parquet")
        if len(table) == 0:
            note = "health: no estimates in results.parquet yet, nothing assessed"
        else:
            a = assess(table, HealthConfig())
            paths = write_outputs(a, out, html=html, sources=[str(out / "results.parquet")])
            if log is not None:
                for line in summary_lines(a, paths, time.perf_counter() - t0):
                    print(line, file=log)
            return None
    except (WheelsetMonitorError, OSError) as err:
        note = f"health: not assessed ({err})"
    if log is not None:
        print(note, file=log)
    return note
