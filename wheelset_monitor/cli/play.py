"""``wheelset-monitor play``: its arguments; the bag is played by :mod:`..ros.play` (rclpy)."""

from __future__ import annotations

import argparse

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="bag directory or .db3/.mcap file")
    parser.add_argument(
        "--rate", type=float, default=1.0, metavar="R", help="times real time (1; 0 = max)"
    )
    parser.add_argument("--max-rate", action="store_true", help="as fast as delivery allows")
    parser.add_argument("--loop", action="store_true", help="play again and again")
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="NAME[=NEW]",
        help="play only this topic (optionally renamed); repeatable",
    )
    parser.add_argument("--namespace", default="", metavar="NS", help="prefix of played topics")
    parser.add_argument(
        "--wait", type=float, default=10.0, metavar="S", help="bounded waits [s] (10)"
    )
    parser.add_argument(
        "--subscribers",
        action="append",
        default=[],
        metavar="TOPIC=N",
        help="wait (up to --wait) until TOPIC (as played, or /clock) has N matched subscribers, "
        "e.g. two nodes on one force topic; repeatable (default: 1 on every data topic, and "
        "every subscriber the graph lists, /clock included)",
    )
    parser.add_argument("--depth", type=int, default=10000, help="publisher queue depth (10000)")
    parser.add_argument(
        "--burst", type=int, default=200, help="messages per acknowledged burst at max rate"
    )
    parser.add_argument(
        "--max-msg-rate",
        type=float,
        default=4000.0,
        metavar="N",
        help="message rate cap at max rate [msg/s] (4000)",
    )
    parser.add_argument(
        "--clock-period", type=float, default=0.01, metavar="S", help="/clock period [s] (0.01)"
    )
    parser.add_argument(
        "--tail",
        type=float,
        default=2.0,
        metavar="S",
        help="keep /clock running this long after the last message [s of bag time] (2)",
    )
    parser.add_argument(
        "--linger",
        type=float,
        default=1.0,
        metavar="S",
        help="keep the publishers this long after everything is acknowledged [s] (1)",
    )
    parser.add_argument("--quiet", action="store_true", help="no summary on stderr")


def run(args: argparse.Namespace) -> int:
    from ..ros.play import run as play

    return play(args)
