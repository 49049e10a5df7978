"""``wheelset-monitor synth``: its arguments; the bag is made by :mod:`..bag.synth`."""

from __future__ import annotations

import argparse

from ..bag.io import STORAGES

__all__ = ["add_arguments", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", required=True, metavar="BAG", help="bag to create")
    parser.add_argument("--params", metavar="FILE", help="parameter YAML (default: 060EA)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter"
    )
    parser.add_argument(
        "--fe", type=int, metavar="N", help="finite-element reference with N elements"
    )
    parser.add_argument(
        "--stiffness-loss",
        action="append",
        default=[],
        metavar="X0:X1:FACTOR",
        help="EI times FACTOR between X0 and X1 [m] (FE model only; default --fe 200)",
    )
    parser.add_argument(
        "--shift",
        action="append",
        default=[],
        metavar="mode_N=VALUE",
        help="resonance shift of elastic mode N: -0.5%% (percent) or -0.45Hz",
    )
    parser.add_argument("--duration", type=float, default=60.0, metavar="S", help="[s] (60)")
    parser.add_argument("--rate", type=float, default=2000.0, metavar="HZ", help="[Hz] (2000)")
    parser.add_argument(
        "--start-time", type=float, default=100.0, metavar="S", help="first stamp [s] (100)"
    )
    parser.add_argument(
        "--static-load", type=float, default=1e5, metavar="N", help="per wheel [N] (1e5)"
    )
    parser.add_argument(
        "--force-rms", type=float, default=5e3, metavar="N", help="dynamic force rms [N] (5e3)"
    )
    parser.add_argument(
        "--force-band", default="5:400", metavar="LO:HI", help="dynamic force band [Hz] (5:400)"
    )
    parser.add_argument(
        "--force-correlation",
        type=float,
        default=0.5,
        metavar="RHO",
        help="correlation of the two wheels' dynamic forces (0.5)",
    )
    parser.add_argument(
        "--snr", default="20", metavar="DB", help="accelerometer SNR [dB] (20; 'none' = clean)"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (0)")
    parser.add_argument(
        "--format", choices=("batch", "per-sample"), default="batch", help="topics (batch)"
    )
    parser.add_argument(
        "--batch-size", type=int, default=200, metavar="N", help="samples per batch (200)"
    )
    parser.add_argument("--storage", choices=STORAGES, default="sqlite3", help="(sqlite3)")
    parser.add_argument(
        "--compress", action="store_true", help="zstd chunk compression (mcap only)"
    )
    parser.add_argument("--namespace", default="", metavar="NS", help="topic namespace (none)")
    parser.add_argument(
        "--temperature",
        type=float,
        metavar="C",
        help="axle temperature [deg C]: the model's E(T), and a 1 Hz 'temperature' topic",
    )
    parser.add_argument(
        "--force-colour",
        default="0",
        metavar="P[:P2]",
        help="dynamic force density ~ (f / 50 Hz)^-P per wheel (left[:right]; 0 = flat)",
    )
    parser.add_argument(
        "--wheel-order",
        action="append",
        default=[],
        metavar="K=AMP",
        help="a force line [N amplitude] at K x the wheel rotation frequency on each wheel "
        "(needs --speed or --speed-profile; radius wheelset.wheel_radius)",
    )
    parser.add_argument(
        "--speed-profile",
        metavar="T:V,...",
        help="vehicle speed [m/s] at times [s] from the start, linear between: sweeps the "
        "wheel-order lines and is written on 'vehicle/twist' (the model stays at --speed)",
    )
    parser.add_argument(
        "--no-forces",
        action="store_true",
        help="leave the contact-force topics out (accelerations only, as in service)",
    )
    parser.add_argument(
        "--speed",
        type=float,
        metavar="V",
        help="vehicle speed [m/s]: the turning wheelset (whirl pairs; docs/rotation.md), and a "
        "10 Hz 'vehicle/twist' topic (TwistStamped, twist.linear.x)",
    )


def run(args: argparse.Namespace) -> int:
    from ..bag.synth import run as synth

    return synth(args)
