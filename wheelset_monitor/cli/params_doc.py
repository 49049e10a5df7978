"""``docs/parameters.md`` from the parameter schema: ``python -m wheelset_monitor.cli.params_doc``.

Writes the page to stdout (or to the file given). The tables are the schema's (name, default,
unit, range with the reason of a physical limit, description): a test keeps the page equal to
the output of :func:`render`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..config.params import MODEL_PARAMETERS, WHEELSET_PARAMETERS
from ..config.schema import markdown_table
from ..deflection.params import PARAMETERS as DEFLECTION_PARAMETERS
from ..deflection.params import SCHEMA as DEFLECTION_SCHEMA
from ..monitor.oma import PARAMETERS as OUTPUT_ONLY_PARAMETERS
from ..monitor.params import PARAMETERS as MONITOR_NODE_PARAMETERS
from ..monitor.params import SCHEMA as MONITOR_SCHEMA
from ..monitor.pipeline import PARAMETERS as MONITOR_PIPELINE_PARAMETERS

__all__ = ["main", "render"]

_INTRO = """\
# Parameters

Generated from the parameter schema (`python -m wheelset_monitor.cli.params_doc
docs/parameters.md`); a test keeps this page equal to it. Every parameter is a ROS parameter of
the node that uses it (the same name in a parameter YAML file, `-p NAME:=VALUE`, and
`wheelset-monitor replay --params FILE` / `--set NAME=VALUE`). Both nodes declare `wheelset.*`
and `model.*`. A parameters file may hold the parameters of both nodes; a name that is a
parameter of neither is refused at startup, with the closest known name ("did you mean").

Ranges: `(0, 10]` excludes 0 and includes 10; a limit with a reason in parentheses is a
physical limit (a value beyond it is refused with that reason). A runtime change
(`ros2 param set`, a SetParameters call) is validated and built the same way: a value that is
refused, or a set that does not build a working pipeline, is answered `successful = false`
with the reason, and the node goes on with its old values. Parameters marked read-only take
effect at startup only.
"""

_SECTIONS = (
    ("Wheelset (`wheelset.*`, both nodes)", WHEELSET_PARAMETERS),
    ("Model (`model.*`, both nodes)", MODEL_PARAMETERS),
    ("Deflection node (`deflection`)", DEFLECTION_PARAMETERS),
    ("FRF monitor pipeline (`frf_monitor`)", MONITOR_PIPELINE_PARAMETERS),
    ("FRF monitor node (`frf_monitor`)", MONITOR_NODE_PARAMETERS),
    ("Output-only method (`frf_monitor`; docs/output-only.md)", OUTPUT_ONLY_PARAMETERS),
)

_NOTES = """\
Besides the ranges of each value: the wheels lie on the axle and do not overlap
(`wheel_position` < `axle_length` / 2), the gear lies on the axle; a segment holds at most
524288 samples (`frf.segment_s` x `sample_rate_hz`, memory); both modes' search bands lie
inside [`frf.fmin_hz`, min(`frf.fmax_hz`, Nyquist)]; `align_tolerance_s` (0: a quarter of the
sample interval) is below half the sample interval; profile stations lie on the axle.

Orders between two parameters (checked with the ranges; the error names the one that was moved
off its default, or the larger one):
"""


def render() -> str:
    """The page (Markdown)."""
    parts = [_INTRO]
    for title, schema in _SECTIONS:
        parts.append(f"## {title}\n\n{markdown_table(schema)}")
    orders = [
        f"- `{r.lower}` {'<' if r.strict else '<='} `{r.upper}`"
        for schema in (DEFLECTION_SCHEMA, MONITOR_SCHEMA)
        for r in schema.relations
    ]
    parts.append(f"## Rules between parameters\n\n{_NOTES}\n" + "\n".join(orders) + "\n")
    return "\n".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m wheelset_monitor.cli.params_doc",
        description="Write docs/parameters.md from the parameter schema.",
    )
    ap.add_argument("output", nargs="?", type=Path, help="file to write (default: stdout)")
    args = ap.parse_args(argv)
    text = render()
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        args.output.write_text(text, encoding="utf-8")
    except OSError as err:
        print(f"error: cannot write {args.output}: {err.strerror or err}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
