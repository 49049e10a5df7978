"""``wheelset-monitor health TABLE... -o OUT [--html]``: every axle's health over time.

TABLE: a ``results.parquet`` of ``fleet`` (or a fleet's OUT directory), or a CSV with at least
``axle, mode, start_time, frequency_hz, sigma_hz``. Writes ``OUT/advisories.json``,
``OUT/health.parquet`` and with ``--html`` ``OUT/report.html``; prints one line per axle that
is not NONE. See docs/health.md. Exit 0; 1 with one ``error:`` line on bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from ..errors import InputError, ParameterError

if TYPE_CHECKING:
    from ..health import HealthConfig

__all__ = ["add_arguments", "fleet_health", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "tables",
        nargs="+",
        metavar="TABLE",
        help="results.parquet of fleet (or its OUT), or a CSV (axle, mode, start_time, "
        "frequency_hz, sigma_hz[, temperature_c, speed_mps, commissioning, status])",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="output directory")
    parser.add_argument("--html", action="store_true", help="also write OUT/report.html")
    parser.add_argument(
        "--commissioning-runs",
        type=int,
        default=20,
        metavar="N",
        help="an axle x mode without rows marked commissioning: its first N runs (20)",
    )
    parser.add_argument(
        "--runs-per-day",
        type=float,
        default=2.0,
        metavar="R",
        help="the run rate the false-alarm rates are stated for (2)",
    )
    parser.add_argument(
        "--false-inspect",
        type=float,
        default=0.005,
        metavar="RATE",
        help="design false INSPECT per healthy axle-year (0.005)",
    )


def _config(args: argparse.Namespace) -> HealthConfig:
    from ..health import HealthConfig

    return HealthConfig(
        commissioning_runs=int(args.commissioning_runs),
        runs_per_day=float(args.runs_per_day),
        inspect_rate=float(args.false_inspect),
        watch_rate=max(0.1, float(args.false_inspect)),
    )


def run(args: argparse.Namespace) -> int:
    from ..health import assess
    from ..health.output import write_outputs
    from ..health.table import concat, read_table

    t0 = time.perf_counter()
    try:
        cfg = _config(args)
    except ParameterError as err:
        raise InputError(str(err).replace("health ", "--", 1)) from err
    tables = [read_table(p) for p in args.tables]
    table = concat(tables)
    if len(table) == 0:
        raise InputError(f"table {args.tables[0]}: no rows with an axle and a mode")
    a = assess(table, cfg)
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"output {out}: exists and is not a directory")
    try:
        paths = write_outputs(a, out, html=bool(args.html), sources=list(args.tables))
    except OSError as err:
        raise InputError(f"output {out}: {err.strerror or err}") from err
    _print(a.axles, a.counts, paths, time.perf_counter() - t0, sys.stdout)
    return 0


def _print(
    axles: list[dict[str, Any]], counts: dict[str, int], paths: list[Path], dt: float,
    stream: TextIO,
) -> None:  # fmt: skip
    for ax in axles:
        if ax["advisory"] != "NONE":
            print(f"{ax['advisory']:<8} {ax['axle']}: {ax['evidence']}", file=stream)
    levels = [ax["advisory"] for ax in axles]
    summary = ", ".join(f"{lv} {levels.count(lv)}" for lv in ("URGENT", "INSPECT", "WATCH",
                                                              "NONE"))  # fmt: skip
    print(
        f"health: {counts['axles']} axles, {counts['rows']} rows ({counts['stale']} without an "
        f"estimate, {counts['outliers']} outliers, {counts['duplicates']} duplicates): "
        f"{summary}; {dt:.1f} s",
        file=stream,
    )
    print("wrote " + ", ".join(str(p) for p in paths), file=stream)


def fleet_health(out: Path, html: bool = True, log: TextIO | None = None) -> str | None:
    """The assessment of a fleet's ``OUT/results.parquet`` into ``OUT`` (advisories.json,
    health.parquet, report.html), run by ``fleet`` at its end. Never raises for what the table
    holds: returns a note (also printed to ``log``) when no assessment could be made."""
    from ..errors import WheelsetMonitorError
    from ..health import HealthConfig, assess
    from ..health.output import write_outputs
    from ..health.table import read_parquet

    t0 = time.perf_counter()
    try:
        table = read_parquet(out / "results.parquet")
        if len(table) == 0:
            note = "health: no estimates in results.parquet yet, nothing assessed"
        else:
            a = assess(table, HealthConfig())
            paths = write_outputs(a, out, html=html, sources=[str(out / "results.parquet")])
            if log is not None:
                _print(a.axles, a.counts, paths, time.perf_counter() - t0, log)
            return None
    except (WheelsetMonitorError, OSError) as err:
        note = f"health: not assessed ({err})"
    if log is not None:
        print(note, file=log)
    return note
