"""``wheelset-monitor VERB``: the command line (model, synth, replay, play, watch, run, ...).

Three layers, as in rosbags: each verb's arguments and ``run(args) -> int`` in its module here
in ``cli/`` (imported explicitly, when that verb is chosen); :func:`main`, which turns the
package's errors into one ``error:`` line and exit status 1; core functions that raise (in
``bag/``, ``ros/``, ...). Exit 0 on success, 1 on bad input, 2 on bad usage (argparse).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Protocol, cast

from .. import __version__
from ..errors import WheelsetMonitorError


class Verb(Protocol):
    """A verb's module in ``cli/``: its arguments and what it runs (exit status)."""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


# Each verb's module is imported when that verb runs (or its help is shown), not before: a verb
# pays only for the imports it uses. The modules in cli/ import their heavy parts in run().
def _model() -> ModuleType:
    from . import model

    return model


def _synth() -> ModuleType:
    from . import synth

    return synth


def _replay() -> ModuleType:
    from . import replay

    return replay


def _play() -> ModuleType:
    from . import play

    return play


def _watch() -> ModuleType:
    from . import watch

    return watch


def _run() -> ModuleType:
    from . import run

    return run


def _baseline() -> ModuleType:
    from . import baseline

    return baseline


def _fleet() -> ModuleType:
    from . import fleet

    return fleet


#: verb -> (its module in cli/, help).
VERBS: dict[str, tuple[Callable[[], ModuleType], str]] = {
    "model": (_model, "frequencies, resonances, receptance plots"),
    "synth": (_synth, "write a synthetic bag of forces and accelerations"),
    "replay": (_replay, "run the deflection and FRF pipelines on a bag"),
    "play": (_play, "publish a bag on live topics with /clock"),
    "watch": (_watch, "the monitor's /diagnostics live as a table"),
    "run": (_run, "every wheelset's nodes in one process (--namespace ...)"),
    "baseline": (_baseline, "temperature-compensated baseline from reports"),
    "fleet": (_fleet, "every bag x axle on a Dask cluster: table, trends"),
}


#: Top-level modules that come with ROS 2 (or the "ros" extra), not with the package.
ROS_MODULES = frozenset(
    {
        "rclpy",
        "rcl_interfaces",
        "builtin_interfaces",
        "std_msgs",
        "sensor_msgs",
        "geometry_msgs",
        "diagnostic_msgs",
        "rosgraph_msgs",
        "ament_index_python",
    }
)


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every verb; with ``only``, just that verb's module is imported (the
    others keep their name and help): a verb pays only for the imports it uses."""
    parser = argparse.ArgumentParser(
        prog="wheelset-monitor",
        description="Bending vibration of railway driving wheelsets: model, bags, replay.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="verb", required=True, metavar="VERB")
    for verb, (load, text) in VERBS.items():
        p = sub.add_parser(verb, help=text, description=text)
        if only is not None and verb != only:
            continue
        mod = cast(Verb, load())
        mod.add_arguments(p)
        p.set_defaults(func=mod.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``wheelset-monitor``; returns the exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    verb = next((w for w in words if not w.startswith("-")), "")
    args = build_parser(verb if verb in VERBS else "").parse_args(words)
    try:
        status = int(args.func(args))
        sys.stdout.flush()
        return status
    except BrokenPipeError:
        # The reader of stdout went away (``| head``): no traceback, and none at exit either
        # (Python's documented recipe: point stdout at devnull before the final flush).
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except WheelsetMonitorError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 1
    except ModuleNotFoundError as err:
        # An optional part that is not installed (rclpy for play on a machine without ROS).
        missing = err.name or ""
        if not missing:
            raise
        if missing.split(".")[0] == "wheelset_monitor":  # a part left out of this build
            print(f"error: verb {args.verb!r} is not available in this build", file=sys.stderr)
            return 1
        hint = (
            " (ROS 2 Jazzy: source its setup.bash, or pip install 'wheelset_monitor[ros]')"
            if missing.split(".")[0] in ROS_MODULES
            else ""
        )
        print(
            f"error: {args.verb} needs the module {missing!r}, not installed{hint}",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
