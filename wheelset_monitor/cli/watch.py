"""``wheelset-monitor watch``: its arguments; the table is drawn by :mod:`..ros.watch`."""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "namespace",
        nargs="?",
        default="/",
        metavar="NAMESPACE",
        help="wheelset namespace, e.g. /axle_1 (default: every node)",
    )
    parser.add_argument("--once", action="store_true", help="print one table and exit")
    parser.add_argument("--count", type=int, metavar="N", help="print N tables and exit")
    parser.add_argument(
        "--timeout",
        type=float,
        metavar="S",
        help="exit 1 when no /diagnostics arrived within S seconds (default: 30 with "
        "--once/--count, else wait)",
    )


def run(args: argparse.Namespace) -> int:
    from ..ros.watch import run as watch

    return watch(args)
