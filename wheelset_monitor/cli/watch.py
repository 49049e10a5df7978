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
    parser.add_argument(
        "--discovery",
        type=float,
        metavar="S",
        default=None,
        help="the first table waits at least S seconds for the nodes of the namespace to be "
        "discovered (default 3.5: Fast DDS announces a participant again every 3 s, so a node "
        "whose first announcements a loaded machine missed is found within that)",
    )
    parser.add_argument(
        "--expect",
        action="append",
        metavar="NODE",
        default=[],
        help="a node every table must have, e.g. frf_monitor (relative to NAMESPACE) or "
        "/axle_1/deflection; repeatable. Tables wait for it whether or not discovery found "
        "it yet: the deterministic choice for scripts that know what runs",
    )


def run(args: argparse.Namespace) -> int:
    from ..ros.watch import run as watch

    return watch(args)
