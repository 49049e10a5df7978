"""``wheelset-monitor replay BAG -o DIR``: arguments, the call of the engine, the summary.

The engine is :func:`wheelset_monitor.bag.replay.replay_bag`; this module only maps the
command line onto it and prints a few lines for a person.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from ..bag.io import STORAGES
from ..bag.topics import parse_topic_overrides
from ..errors import BagError, WheelsetMonitorError

if TYPE_CHECKING:  # the engine (scipy, the pipelines) is imported by run() only
    from ..bag.replay import ReplayResult

__all__ = ["add_arguments", "format_summary", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="bag directory or .db3/.mcap file")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--params", metavar="FILE", help="parameter YAML (default: 060EA)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter"
    )
    parser.add_argument(
        "--baseline",
        metavar="FILE",
        help="a commissioning report.json, or a compensated BASELINE.json (docs/baselines.md)",
    )
    parser.add_argument("--storage", choices=STORAGES, help="of the output bag (input's)")
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="ROLE=NAME",
        help="input topic of a role: force_batch, accel_batch, force_left, force_right, "
        "accel_left, accel_right",
    )
    parser.add_argument("--namespace", metavar="NS", help="namespace of the input topics (auto)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--progress", action="store_true", help="progress bar (also if a TTY)")
    parser.add_argument("--quiet", action="store_true", help="no summary on stdout")


def format_summary(result: ReplayResult) -> str:
    """A few lines for a person: status, modes, deflection, input."""
    r = result.report
    lines = [f"status {r['status']}"]
    for m in r["modes"]:
        f = m["frequency_hz"]
        if f is None:
            lines.append(f"  {m['name']}: no estimate ({m['status']})")
            continue
        lines.append(
            f"  {m['name']}: {f:9.4f} Hz +- {m['sigma_hz']:.4f}  baseline {m['baseline_hz']:.4f}"
            f" ({m['baseline_source']})  shift {m['shift_hz']:+.4f} Hz "
            f"({m['shift_percent']:+.3f} %)  {m['status']}"
        )
    for name, d in r["deflection"].items():
        if d["rms_m"] is not None:
            lines.append(
                f"  bending {name:12s} rms {d['rms_m'] * 1e6:8.3f} um  peak "
                f"{d['peak_m'] * 1e6:8.3f} um"
            )
    i = r["input"]
    lines.append(
        f"  input {i['duration_s']:.3f} s, {i['samples']} samples, {i['rejected']} rejected"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..bag.replay import replay_bag

    try:
        result = replay_bag(
            args.bag,
            args.output,
            namespace=args.namespace,
            params=args.params,
            overrides=tuple(args.set),
            baseline=args.baseline,
            topics=parse_topic_overrides(args.topic),
            storage=args.storage,
            plots=not args.no_plots,
            progress=bool(args.progress or sys.stderr.isatty()),
        )
    except WheelsetMonitorError:
        raise
    except OSError as err:
        raise BagError(f"replay of {args.bag}: {err}") from err
    if not args.quiet:
        print(format_summary(result))
        print(f"wrote {result.out_dir}/report.json, {result.bag}, {len(result.plots)} plots")
    return 0
