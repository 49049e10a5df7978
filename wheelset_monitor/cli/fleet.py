"""``wheelset-monitor fleet INPUT... -o OUT``: every bag x wheelset namespace on Dask.

See docs/fleet.md. Exit 0 when every input was processed, 1 when any failed (after all the
others were processed; their rows have the error), or on bad options (one ``error:`` line).
"""

from __future__ import annotations

import argparse
import sys
from importlib import import_module
from pathlib import Path

from ..errors import WheelsetMonitorError

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="bag directories, .db3/.mcap files, folders of bags or globs ('fleet/**/2026-12-*')",
    )
    parser.add_argument("-o", "--output", required=True, metavar="OUT", help="output directory")
    parser.add_argument("--params", metavar="FILE", help="parameter YAML (default: 060EA)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter"
    )
    parser.add_argument(
        "--axle-params",
        action="append",
        default=[],
        metavar="SELECTOR=FILE",
        help="parameter YAML of one axle; SELECTOR a namespace (/axle_1) or a wheelset.id",
    )
    parser.add_argument(
        "--axle-set",
        action="append",
        default=[],
        metavar="SELECTOR:KEY=VALUE",
        help="override a parameter of one axle (namespace or wheelset.id)",
    )
    parser.add_argument(
        "--baseline",
        metavar="FILE|DIR",
        help="baseline report for every axle, or a directory of <wheelset.id>.json",
    )
    parser.add_argument(
        "--commissioning",
        type=int,
        default=0,
        metavar="N",
        help="axles without a --baseline file: baseline from their first N runs",
    )
    parser.add_argument(
        "--workers", type=int, metavar="N", help="local worker processes (default: cores)"
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on this Dask scheduler (tcp://host:8786)"
    )
    parser.add_argument(
        "--memory-limit",
        default="2GiB",
        metavar="BYTES",
        help="per local worker (2GiB); a worker above it is restarted, its run retried",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the trend PNGs")
    parser.add_argument("--progress", action="store_true", help="progress bar (also if a TTY)")


def run(args: argparse.Namespace) -> int:
    for module in ("distributed", "pyarrow"):
        try:
            import_module(module)
        except ModuleNotFoundError as err:
            raise WheelsetMonitorError(
                f"fleet needs the module {module!r}, not installed (pip install "
                "'wheelset_monitor[fleet]', or dask[distributed] and pyarrow)"
            ) from err
    from ..fleet import FleetOptions, run_fleet
    from ..fleet.inputs import ParameterLayers

    if args.workers is not None and args.scheduler:
        raise WheelsetMonitorError(
            "--workers and --scheduler: give one (the cluster's workers are started with it)"
        )
    layers = ParameterLayers.from_args(args.params, args.set, args.axle_params, args.axle_set)
    opts = FleetOptions(
        inputs=list(args.inputs),
        out=Path(args.output),
        layers=layers,
        baseline=Path(args.baseline) if args.baseline else None,
        commissioning=int(args.commissioning),
        workers=args.workers,
        scheduler=args.scheduler,
        memory_limit=args.memory_limit,
        progress=bool(args.progress or sys.stderr.isatty()),
        plots=not args.no_plots,
        log=sys.stdout,
    )
    try:
        result = run_fleet(opts)
    except OSError as err:
        raise WheelsetMonitorError(f"fleet {args.output}: {err}") from err
    dup = f", {len(result.duplicates)} duplicate bags" if result.duplicates else ""
    print(
        f"fleet: {result.runs} bag x axle runs{dup}: {result.processed} processed, "
        f"{result.skipped} done before, {result.failed} failed"
    )
    print(
        f"wrote {result.out / 'results.parquet'} ({result.rows} rows), "
        f"{len(result.plots)} trend plots, {result.out / 'summary.md'}"
    )
    tm = result.timings
    print(
        f"time: inspect {tm.get('inspect_s', 0.0):.2f} s, cluster start "
        f"{tm.get('cluster_start_s', 0.0):.2f} s, runs {tm.get('cluster_s', 0.0):.2f} s, "
        f"outputs {tm.get('outputs_s', 0.0):.2f} s, total {tm.get('total_s', 0.0):.2f} s"
    )
    for text in result.failures:
        print(f"FAILED {text}")
    if result.failed:
        print(
            f"error: {result.failed} input(s) failed, the others were processed (see "
            f"{result.out / 'summary.md'}); first: {result.failures[0]}",
            file=sys.stderr,
        )
        return 1
    return 0
