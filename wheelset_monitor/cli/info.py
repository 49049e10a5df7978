"""``wheelset-monitor info BAG``: what a bag holds, and what ``replay`` would read from it.

Storage, time span, every topic with its type and message count, and per wheelset namespace the
inputs ``replay`` / ``fleet`` take (batch or per-sample forces and accelerations, or
accelerations alone: output-only) and the condition topics; with ``--json`` the same as a
JSON object. Reads the bag's index only (no message is deserialised).
"""

from __future__ import annotations

import argparse
import json
from datetime import datetime, timezone
from typing import Any

from ..errors import BagError

__all__ = ["add_arguments", "bag_info", "format_info", "run"]

#: Optional topics the monitor reads beside the signals (relative to a namespace).
CONDITION_TOPICS = {"temperature": "temperature", "speed": "vehicle/twist"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="bag directory or .db3/.mcap file")
    parser.add_argument("--json", action="store_true", help="print JSON")


def _utc(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, tz=timezone.utc).strftime("%Y-%m-%d %H:%M:%S.%f")


def bag_info(path: str) -> dict[str, Any]:
    """The facts :func:`format_info` prints (also the ``--json`` output)."""
    from ..bag.io import BagReader
    from ..bag.topics import select_inputs, wheelset_namespaces

    with BagReader(path) as reader:
        topics = reader.topics
        start, end = reader.start_ns, reader.end_ns - 1  # rosbags' end: the last + 1 ns
        storage = reader.storage
        count = reader.message_count
    axles: list[dict[str, Any]] = []
    for ns in wheelset_namespaces(topics):
        entry: dict[str, Any] = {"namespace": "/" + ns.strip("/")}
        try:
            inputs = select_inputs(path, topics, ns)
        except BagError as err:
            entry["error"] = str(err)
        else:
            entry["force"] = inputs.force
            entry["accel"] = inputs.accel
            entry["method"] = "frf" if inputs.force != "none" else "output_only"
            entry["topics"] = dict(inputs.names)
        prefix = f"/{ns.strip('/')}/" if ns.strip("/") else "/"
        entry["conditions"] = {
            k: prefix + rel for k, rel in CONDITION_TOPICS.items() if prefix + rel in topics
        }
        axles.append(entry)
    empty = count == 0
    return {
        "bag": str(path),
        "storage": storage,
        "messages": count,
        "start_s": None if empty else start / 1e9,
        "end_s": None if empty else end / 1e9,
        "duration_s": None if empty else round((end - start) / 1e9, 9),
        "start_utc": None if empty else _utc(start),
        "topics": {t: {"type": s.msgtype, "messages": s.count} for t, s in sorted(topics.items())},
        "axles": axles,
    }


def format_info(info: dict[str, Any]) -> str:
    """The text of ``info``: a few lines for a person."""
    lines = [f"bag {info['bag']} ({info['storage']}): {info['messages']} messages"]
    if info["start_s"] is not None:
        lines.append(
            f"  time {info['start_s']:.6f} .. {info['end_s']:.6f} s ({info['duration_s']:g} s), "
            f"starts {info['start_utc']} UTC"
        )
    lines.append("  topics:")
    width = max([len(t) for t in info["topics"]] + [5])
    for t, s in info["topics"].items():
        lines.append(f"    {t:<{width}}  {s['type']:<34} {s['messages']:>8} msgs")
    if not info["topics"]:
        lines.append("    none")
    if not info["axles"]:
        lines.append("  no wheelset inputs under their default names (replay needs --topic)")
    for ax in info["axles"]:
        if "error" in ax:
            lines.append(f"  axle {ax['namespace']}: not replayable: {ax['error']}")
            continue
        cond = ", ".join(f"{k} {v}" for k, v in ax["conditions"].items()) or "none"
        lines.append(
            f"  axle {ax['namespace']}: forces {ax['force']}, accelerations {ax['accel']} "
            f"(method {ax['method']}); conditions: {cond}"
        )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    info = bag_info(args.bag)
    print(json.dumps(info, indent=2) if args.json else format_info(info))
    return 0
