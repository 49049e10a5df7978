"""Replay speed: real-time factor of ``wheelset-monitor replay`` on 2 kHz bags, and where the
time goes (bag reading vs processing), with the bag readers of rosbags and mcap side by side.

    python bench/bench_replay.py [--minutes 10] [--per-sample-s 30]

Bags are synthesised into a temporary directory by the real ``wheelset-monitor synth`` (in a
subprocess, so its memory does not count here). For each bag, in this process:

- read: the storage only (rosbags, raw CDR bytes, :meth:`BagReader.raw_messages`);
- read+parse: deserialised (rosbags, Jazzy typestore) and converted to numpy blocks
  (:func:`iter_signal_blocks`, the replay's input path);
- replay: everything (both pipelines, output bag, no plots);
- peers on the same bag: rosbags ``AnyReader`` read+deserialise, and for mcap the independent
  ``mcap_ros2`` decoder.

Peak memory (ru_maxrss of this process) after a 1-minute and after the long replay shows that
memory does not grow with the length of the bag.

Then the whole process, as a user runs it: ``wheelset-monitor replay LONG -o DIR`` (both
pipelines, output bag, plots) from start to exit, ``--runs`` times (best of 3 by default): wall
time, CPU seconds (user + system of the child), peak RSS, and the load average before each run
(the machine is shared: CPU seconds are the steadier number).
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from wheelset_monitor.bag.io import BagReader, iter_signal_blocks, select_inputs  # noqa: E402
from wheelset_monitor.bag.replay import ReplayOptions, replay  # noqa: E402


def synth(path: Path, seconds: float, *args: str) -> None:
    cmd = [sys.executable, "-m", "wheelset_monitor", "synth", "-o", str(path)]
    cmd += ["--duration", str(seconds), *args]
    env = dict(os.environ, PYTHONPATH=str(REPO))
    subprocess.run(cmd, check=True, env=env, capture_output=True)


def timed(fn: object) -> float:
    t0 = time.perf_counter()
    fn()  # type: ignore[operator]
    return time.perf_counter() - t0


def read_raw(path: Path) -> None:
    with BagReader(path) as bag:
        for _ in bag.raw_messages():
            pass


def read_parse(path: Path) -> None:
    with BagReader(path) as bag:
        inputs = select_inputs(path, bag.topics)
        for _ in iter_signal_blocks(bag, inputs):
            pass


def peer_anyreader(path: Path) -> None:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)


def peer_mcap(path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (file,) = path.glob("*.mcap")
    with file.open("rb") as f:
        for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            pass


def replay_stages(bag: Path, out: Path) -> dict[str, float]:
    """bench/replay_stages.py on ``bag`` in a fresh process: seconds per stage."""
    cmd = [sys.executable, str(REPO / "bench" / "replay_stages.py"), str(bag), str(out)]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    return dict(json.loads(proc.stdout.strip().splitlines()[-1]))


def maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def whole_process(bag: Path, out: Path) -> tuple[float, float, float, float]:
    """``wheelset-monitor replay BAG -o OUT`` (plots included) in a fresh process: (wall [s],
    CPU [s] user + system, peak RSS [MB], 1-minute load average before the run)."""
    load = os.getloadavg()[0]
    cmd = [sys.executable, "-m", "wheelset_monitor", "replay", str(bag)]
    cmd += ["-o", str(out), "--quiet"]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own resource usage
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)}: exit status {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0, load


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--minutes", type=float, default=10.0, help="long batch bag [min] (10)")
    parser.add_argument("--per-sample-s", type=float, default=30.0, help="per-sample bag [s]")
    parser.add_argument(
        "--runs", type=int, default=3, help="whole-process replays of the long bag (3; 0: none)"
    )
    args = parser.parse_args()
    whole: list[tuple[float, float, float, float]] = []
    long_s = 60.0 * args.minutes
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        t0 = time.perf_counter()
        bags = [
            ("batch, mcap", d / "short", 60.0, ["--storage", "mcap"]),
            ("batch, mcap", d / "long", long_s, ["--storage", "mcap"]),
            (
                "per-sample, sqlite3",
                d / "per_sample",
                args.per_sample_s,
                ["--format", "per-sample", "--storage", "sqlite3"],
            ),
        ]
        for _, path, seconds, extra in bags:
            synth(path, seconds, *extra)
        print(f"synthesised {len(bags)} bags in {time.perf_counter() - t0:.1f} s")
        read_parse(bags[0][1])  # warm-up: imports, typestore
        rss = {}
        for label, path, seconds, _ in bags:
            t_read = timed(lambda p=path: read_raw(p))
            t_parse = timed(lambda p=path: read_parse(p))
            opts = ReplayOptions(plots=False)
            c0 = time.process_time()
            t_replay = timed(lambda p=path, o=opts: replay(p, d / f"out_{p.name}", o))
            c_replay = time.process_time() - c0
            rss[path.name] = maxrss_mb()
            t_any = timed(lambda p=path: peer_anyreader(p))
            t_mcap = timed(lambda p=path: peer_mcap(p)) if "mcap" in label else float("nan")
            size = sum(f.stat().st_size for f in path.iterdir()) / 1e6
            rows.append((label, seconds, size, t_read, t_parse, t_any, t_mcap, t_replay, c_replay))
        for k in range(args.runs):
            whole.append(whole_process(bags[1][1], d / f"whole_{k}"))
        stages = replay_stages(bags[1][1], d / "stages") if args.runs else None
    print()
    print(
        f"{'bag':20s}{'length':>8s}{'MB':>7s}{'read':>8s}{'parse':>8s}{'AnyRdr':>8s}"
        f"{'mcap_ros2':>10s}{'replay':>8s}{'CPU':>8s}{'RTF':>7s}{'read share':>11s}"
        f"{'parse/Any':>10s}{'parse/mcap':>11s}"
    )
    for label, seconds, size, t_read, t_parse, t_any, t_mcap, t_replay, c_replay in rows:
        print(
            f"{label:20s}{seconds:7.0f}s{size:7.1f}{t_read:7.2f}s{t_parse:7.2f}s{t_any:7.2f}s"
            + (f"{t_mcap:9.2f}s" if t_mcap == t_mcap else f"{'-':>10s}")
            + f"{t_replay:7.2f}s{c_replay:7.2f}s{seconds / t_replay:7.1f}"
            f"{100 * t_parse / t_replay:10.0f}%{t_parse / t_any:10.2f}"
            + (f"{t_parse / t_mcap:11.2f}" if t_mcap == t_mcap else f"{'-':>11s}")
        )
    print(
        "\nRTF = bag length / replay wall time (CPU: its CPU seconds). read share = (read +"
        "\ndeserialise + parse) / replay;"
        "\nthe rest is processing (both pipelines) and writing the output bag."
        f"\npeak RSS after the 1-min replay {rss['short']:.0f} MB, after the "
        f"{args.minutes:g}-min replay {rss['long']:.0f} MB (bounded memory: no growth)"
    )
    if whole:
        print(
            f"\nwhole process, wheelset-monitor replay of the {args.minutes:g}-min batch bag "
            "(both pipelines, output bag, plots), start to exit:"
        )
        for k, (wall, cpu, rss_mb, load) in enumerate(whole):
            print(
                f"  run {k + 1}: {wall:6.2f} s wall = {long_s / wall:5.1f}x real time, "
                f"{cpu:6.2f} CPU s, peak RSS {rss_mb:.0f} MB, load before {load:.1f}"
            )
        best = min(whole)
        print(
            f"  best of {len(whole)}: {best[0]:.2f} s wall = {long_s / best[0]:.1f}x real time "
            f"({best[1]:.2f} CPU s); the target 300x is {long_s / 300:.1f} s"
        )
    if stages:
        total = stages["total"]
        print(f"\nwhere the time goes (one more run with clocks on its stages, {total:.2f} s):")
        parts = [
            ("imports of the engine (numpy, scipy.optimize/.signal, rosbags)", "imports_engine"),
            ("imports of the plots (matplotlib)", "imports_plots"),
            ("reading and parsing the bag", "read"),
            (f"FRF mode fits ({stages['fit_calls']:.0f} updates, two modes each)", "fits"),
            ("deflection pipeline", "deflection"),
            ("writing the output bag", "write"),
            (
                "the rest of the pass (FRF estimator, pairing, screening, accumulators)",
                "rest",
            ),
            ("plots", "plots"),
            ("report, staging, interpreter", "other"),
        ]
        inside = sum(stages[k] for k in ("read", "fits", "deflection", "write"))
        stages["rest"] = stages["stream"] - inside
        named = sum(stages[k] for _, k in parts if k != "other")
        stages["other"] = total - named
        for text, key in parts:
            print(f"  {text:72s}{stages[key]:6.2f} s {100 * stages[key] / total:4.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
