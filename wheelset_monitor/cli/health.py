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
from typing import TYPE_CHECKING, TextIO

from ..errors import InputError, ParameterError

if TYPE_CHECKING:
    from ..health import HealthConfig

__all__ = ["add_arguments", "run"]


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
    from ..health.output import summary_lines, write_outputs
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
    _print(summary_lines(a, paths, time.perf_counter() - t0), sys.stdout)
    return 0


def _print(lines: list[str], stream: TextIO) -> None:
    for line in lines:
        print(line, file=stream)
