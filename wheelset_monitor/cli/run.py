"""``wheelset-monitor run``: its arguments; the nodes run in :mod:`..ros.run` (rclpy)."""

from __future__ import annotations

import argparse
import sys

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--namespace",
        action="append",
        required=True,
        metavar="NS",
        help="a wheelset's namespace (repeat: one deflection + one FRF monitor node each)",
    )
    parser.add_argument(
        "--params", action="append", default=[], metavar="NS=FILE", help="parameter file of NS"
    )
    parser.add_argument(
        "--wheelset-id", action="append", default=[], metavar="NS=ID", help="wheelset.id of NS"
    )


def run(args: argparse.Namespace) -> int:
    from ..config.wheelsets import wheelset_plan

    try:
        plan = wheelset_plan(args.namespace, args.params, args.wheelset_id)
    except ValueError as err:  # ParameterError too
        print(f"error: {err}", file=sys.stderr)
        return 1
    from ..ros.run import run as run_nodes

    return run_nodes(plan)
