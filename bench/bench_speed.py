"""Speed at speed: the whole-process cost of a wheelset at 100 km/h against one at rest, side by
side with the code before, and how far every update's results moved.

    python bench/bench_speed.py --base DIR [--bags DIR] [--minutes 10] [--runs 3]
                                [--parts replay,diff,live,fleet]

``--base DIR``: a checkout of the code before (``git worktree add --detach DIR main``); its
runs get ``PYTHONPATH=DIR``, ours this repository. Bags (2 kHz batch topics, mcap) are made by
the real ``wheelset-monitor synth`` into ``--bags`` (kept, reused when present):

- ``rest``: at rest with forces;
- ``speed_frf``: 100 km/h (27.78 m/s) with forces and ``vehicle/twist``;
- ``speed_oma``: 100 km/h from the accelerations alone (FE wheelset, 200 elements: the turning
  wheelset with gyroscopic coupling; polar inertias and wheel radius of the 060EA file).

Parts:

- ``replay``: ``wheelset-monitor replay BAG -o DIR`` (plots included) from start to exit, ours
  and the code before in turn (A B A B ...), ``--runs`` each: wall and CPU seconds (user +
  system of the child), the load average before each run; best of the runs, the real-time
  factor, and the ratio of ours to the code before (wall of the best runs, CPU of the medians).
- ``diff``: every fit of the two replays (the ``/diagnostics`` statuses of the output bags, one
  array per fit, 9 significant digits): |f_ours - f_before| / sigma_before per mode and update,
  the largest and the share above 0.1 sigma; the same for sigma itself (relative).
- ``live``: the FRF monitor node (the real ``frf_monitor_node`` process) fed by ``wheelset-
  monitor play --rate R`` of a ``--live-s`` seconds long 100 km/h bag (both methods): the
  node's CPU seconds (from /proc, counted from when its start-up is done: its CPU time stopped
  growing) per second of data, i.e. its share of one core at real time. ``--live-clock wall``:
  the node on its own clock as on a vehicle (no ``use_sim_time``: play's /clock does not
  wake it).
- ``fleet``: ``wheelset-monitor fleet --workers 1`` and ``--workers 2`` on ``--fleet-bags``
  10-minute bags at 100 km/h with forces: per-worker throughput (data seconds per wall second
  and worker, the cluster's start included), the rows' own ``elapsed_s``, and the 2-worker
  wall-time scaling.

The machine is shared: every figure is printed with the load average before it.
"""

from __future__ import annotations

import argparse
import math
import os
import resource
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))
#: The children's working directory: not a checkout (``python -m`` puts the working directory
#: first on the path, before PYTHONPATH: run from a checkout, both codes would be that one).
NEUTRAL = tempfile.gettempdir()

SPEED = 27.78  # 100 km/h [m/s]
BAGS: dict[str, tuple[str, ...]] = {
    "rest": ("--seed", "1"),
    "speed_frf": ("--seed", "2", "--speed", str(SPEED)),
    "speed_oma": ("--seed", "3", "--speed", str(SPEED), "--no-forces", "--fe", "200"),
}


def load() -> float:
    return os.getloadavg()[0]


def env_for(code: Path) -> dict[str, str]:
    return dict(
        os.environ,
        PYTHONPATH=str(code),
        MPLBACKEND="Agg",
        PYTHONDONTWRITEBYTECODE="1",
        ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
    )


def cli(code: Path, *args: str | Path, check: bool = True) -> tuple[float, float, str]:
    """Run ``python -m wheelset_monitor ARGS`` with ``code`` on the path: (wall s, CPU s,
    stdout)."""
    cmd = [sys.executable, "-m", "wheelset_monitor", *map(str, args)]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(
        cmd, env=env_for(code), capture_output=True, text=True, check=False, cwd=NEUTRAL
    )
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if check and proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-5:])
        raise SystemExit(f"{' '.join(map(str, args))} (code {code}) failed:\n{tail}")
    return wall, cpu, proc.stdout


def make_bags(where: Path, minutes: float) -> dict[str, Path]:
    where.mkdir(parents=True, exist_ok=True)
    out: dict[str, Path] = {}
    for name, extra in BAGS.items():
        path = where / f"{name}.mcap"
        if not path.exists():
            t0 = time.perf_counter()
            cli(REPO, "synth", "-o", path, "--storage", "mcap", "--duration", str(60 * minutes),
                *extra)  # fmt: skip
            print(f"synthesised {name} in {time.perf_counter() - t0:.0f} s", flush=True)
        out[name] = path
    return out


def part_replay(
    bags: dict[str, Path], base: Path, runs: int, outs: Path, seconds: float
) -> dict[str, Path]:
    """Whole-process replays, ours and the code before in turn; returns our and the base's
    last output directories per bag (for ``diff``)."""
    print(f"\n## whole-process replay of {seconds:.0f} s bags, plots included, {runs} runs each")
    print("| bag | code | wall best s | RTF best | wall median s | CPU median s | load |")
    print("|---|---|---|---|---|---|---|")
    keep: dict[str, Path] = {}
    for name, bag in bags.items():
        res: dict[str, list[tuple[float, float, float]]] = {"ours": [], "before": []}
        for _ in range(runs):
            for who, code in (("ours", REPO), ("before", base)):
                out = outs / f"{name}_{who}"
                shutil.rmtree(out, ignore_errors=True)
                ld = load()
                wall, cpu, _ = cli(code, "replay", bag, "-o", out, check=False)
                if not (out / "report.json").exists():
                    wall = cpu = math.nan  # it failed (the code before on the OMA bag)
                res[who].append((wall, cpu, ld))
                keep[f"{name}_{who}"] = out
        for who in ("ours", "before"):
            rows = res[who]
            walls = [w for w, _, _ in rows]
            finite = [w for w in walls if math.isfinite(w)]
            best = min(finite) if finite else math.nan
            cpus = [c for _, c, _ in rows if math.isfinite(c)]
            lds = [ld for _, _, ld in rows]
            med_cpu = statistics.median(cpus) if cpus else math.nan
            med_wall = statistics.median(finite) if finite else math.nan
            print(f"| {name} | {who} | {best:.2f} | {seconds / best:.0f}x | {med_wall:.2f} | "
                  f"{med_cpu:.2f} | {min(lds):.1f}-{max(lds):.1f} |", flush=True)  # fmt: skip
        b_ours = min((w for w, _, _ in res["ours"] if math.isfinite(w)), default=math.nan)
        b_base = min((w for w, _, _ in res["before"] if math.isfinite(w)), default=math.nan)
        c_ours = statistics.median([c for _, c, _ in res["ours"]])
        c_base = statistics.median([c for _, c, _ in res["before"]])
        print(f"| {name} | ours / before | {b_ours / b_base:.2f} (wall, best) | | | "
              f"{c_ours / c_base:.2f} (CPU, median) | |", flush=True)  # fmt: skip
    return keep


def fits_of(out_dir: Path) -> dict[str, list[tuple[float, float, float]]]:
    """Every fit's (data time, frequency_hz, sigma_hz) per mode from a replay's /diagnostics."""
    from wheelset_monitor.bag.io import BagReader

    fits: dict[str, list[tuple[float, float, float]]] = {}
    with BagReader(out_dir / "bag") as reader:
        for _, t_ns, arr in reader.messages(["/diagnostics"]):
            for st in arr.status:
                vals = {kv.key: kv.value for kv in st.values}
                if "frequency_hz" not in vals or "sigma_hz" not in vals:
                    continue
                name = st.name.rsplit(":", 1)[-1].strip().split("/")[-1]
                fits.setdefault(name, []).append(
                    (t_ns * 1e-9, float(vals["frequency_hz"]), float(vals["sigma_hz"]))
                )
    return fits


def part_diff(keep: dict[str, Path], bags: dict[str, Path]) -> None:
    print("\n## every fit against the code before (|df| / sigma_before per update)")
    print("| bag | mode | updates | both finite | max |df|/sigma | > 0.1 sigma | "
          "max |dsigma|/sigma | only one finite |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for name in bags:
        a, b = keep.get(f"{name}_ours"), keep.get(f"{name}_before")
        if a is None or b is None or not (a / "bag").exists() or not (b / "bag").exists():
            print(f"| {name} | - | no output of one of the two | | | | | |")
            continue
        fa, fb = fits_of(a), fits_of(b)
        for mode in sorted(set(fa) | set(fb)):
            ra, rb = fa.get(mode, []), fb.get(mode, [])
            n = min(len(ra), len(rb))
            worst = worst_s = 0.0
            over = both = one = 0
            for (_, f1, s1), (_, f2, s2) in zip(ra[:n], rb[:n], strict=True):
                fin1, fin2 = math.isfinite(f1), math.isfinite(f2)
                if fin1 and fin2 and s2 > 0:
                    both += 1
                    d = abs(f1 - f2) / s2
                    worst = max(worst, d)
                    worst_s = max(worst_s, abs(s1 - s2) / s2)
                    over += d > 0.1
                elif fin1 != fin2:
                    one += 1
            print(f"| {name} | {mode} | {len(ra)}/{len(rb)} | {both} | {worst:.2e} | {over} | "
                  f"{worst_s:.2e} | {one} |", flush=True)  # fmt: skip


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def part_live(
    bags: dict[str, Path],
    base: Path,
    seconds: float,
    rate: float,
    names: list[str],
    clock: str = "sim",
) -> None:
    """The real FRF monitor node fed by ``play`` at ``rate`` x real time; ``clock`` "sim": the
    node on play's /clock (use_sim_time), "wall": on its own clock, as on a vehicle (it does not
    subscribe to /clock, so play's 100 Hz /clock does not wake it)."""
    print(f"\n## live FRF monitor node, 2 kHz batch input, {seconds:.0f} s bags played at "
          f"{rate:g}x, the node's clock: {clock}")  # fmt: skip
    print("| bag (method) | code | node CPU s | data s | share of one core at 1x | load |")
    print("|---|---|---|---|---|---|")
    params = REPO / "wheelset_monitor" / "config" / "wheelset_060ea.yaml"
    for name in names:
        clip = bags[name].with_name(f"{name}_{seconds:.0f}s.mcap")
        if not clip.exists():
            extra = BAGS[name]
            cli(REPO, "synth", "-o", clip, "--storage", "mcap", "--duration", str(seconds),
                *extra)  # fmt: skip
        for who, code in (("ours", REPO), ("before", base)):
            ns = f"/bench_speed_{os.getpid()}"
            node = subprocess.Popen(
                [sys.executable, "-c", "from wheelset_monitor.ros.startup import "
                 "frf_monitor_node; frf_monitor_node()", "--ros-args", "-r", f"__ns:={ns}",
                 "-p", f"use_sim_time:={'true' if clock == 'sim' else 'false'}",
                 "--params-file", str(params)],
                env=env_for(code), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                text=True, cwd=NEUTRAL,
            )  # fmt: skip
            try:
                # Started: its CPU time stops growing (imports, participant, subscriptions
                # done; bounded); play then waits for its subscriptions.
                last, t_end = -1.0, time.monotonic() + 60.0
                while time.monotonic() < t_end and node.poll() is None:
                    c = _cpu_s(node.pid)
                    if c - last < 0.02:
                        break
                    last = c
                    time.sleep(1.0)
                ld = load()
                c0 = _cpu_s(node.pid)
                cli(code, "play", clip, "--namespace", ns, "--rate", str(rate), "--quiet",
                    "--wait", "60", check=False)  # fmt: skip
                c1 = _cpu_s(node.pid)
            finally:
                node.send_signal(signal.SIGINT)
                try:
                    node.wait(30)
                except subprocess.TimeoutExpired:
                    node.kill()
                    node.wait()
            cpu = c1 - c0
            print(f"| {name} | {who} | {cpu:.2f} | {seconds:.0f} | {100 * cpu / seconds:.2f} % "
                  f"| {ld:.1f} |", flush=True)  # fmt: skip


def part_fleet(where: Path, base: Path, n_bags: int, minutes: float) -> None:
    from wheelset_monitor.fleet import read_parquet

    print(f"\n## fleet: {n_bags} bags of {60 * minutes:.0f} s at 100 km/h with forces")
    print("| code | workers | wall s | data s / wall s per worker | rows' elapsed_s (sum) | "
          "2 / 1 workers (wall) | load |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    bags = []
    for i in range(n_bags):
        p = where / f"fleet_{i}.mcap"
        if not p.exists():
            cli(REPO, "synth", "-o", p, "--storage", "mcap", "--duration", str(60 * minutes),
                "--seed", str(100 + i), "--speed", str(SPEED), "--start-time",
                str(1_796_000_000 + 86400 * i))  # fmt: skip
        bags.append(p)
    for who, code in (("ours", REPO), ("before", base)):
        walls: dict[int, float] = {}
        for workers in (1, 2):
            out = where / f"fleet_out_{who}_{workers}"
            shutil.rmtree(out, ignore_errors=True)
            ld = load()
            wall, _, _ = cli(code, "fleet", *bags, "-o", out, "--workers", str(workers),
                             "--no-plots")  # fmt: skip
            rows = read_parquet(out / "results.parquet")
            work = sum(float(r["elapsed_s"]) for r in rows)
            walls[workers] = wall
            runs = len({(r["bag"], r["axle"]) for r in rows})  # rows: one per mode
            rtf = 60 * minutes * runs / wall / workers  # the cluster's start included
            scale = f"{walls[1] / wall:.2f}x" if workers == 2 else ""
            print(f"| {who} | {workers} | {wall:.1f} | {rtf:.0f}x | {work:.1f} | {scale} | "
                  f"{ld:.1f} |", flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="checkout of the code before")
    ap.add_argument("--bags", type=Path, default=Path("/tmp/bench_speed_bags"))
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--parts", default="replay,diff,live,fleet")
    ap.add_argument("--only", default="", help="bags of the replay part (default all)")
    ap.add_argument("--live-s", type=float, default=60.0)
    ap.add_argument("--live-rate", type=float, default=1.0)
    ap.add_argument(
        "--live-clock",
        choices=("sim", "wall"),
        default="sim",
        help="the node on play's /clock (sim) or on its own clock, as on a vehicle (wall)",
    )
    ap.add_argument("--live-bags", default="speed_frf,speed_oma", help="also: rest")
    ap.add_argument("--fleet-bags", type=int, default=4)
    args = ap.parse_args()
    parts = set(args.parts.split(","))
    print(f"load before: {load():.2f} ({os.cpu_count()} cores, shared)", flush=True)
    bags = make_bags(args.bags, args.minutes)
    if args.only:
        bags = {k: v for k, v in bags.items() if k in args.only.split(",")}
    keep: dict[str, Path] = {}
    outs = args.bags / "out"
    if "replay" in parts:
        keep = part_replay(bags, args.base.resolve(), args.runs, outs, 60 * args.minutes)
    elif "diff" in parts:
        keep = {f"{n}_{w}": outs / f"{n}_{w}" for n in bags for w in ("ours", "before")}
    if "diff" in parts:
        part_diff(keep, bags)
    if "live" in parts:
        part_live(make_bags(args.bags, args.minutes), args.base.resolve(), args.live_s,
                  args.live_rate, args.live_bags.split(","), args.live_clock)  # fmt: skip
    if "fleet" in parts:
        part_fleet(args.bags, args.base.resolve(), args.fleet_bags, args.minutes)
    print(f"load after: {load():.2f}")


if __name__ == "__main__":
    main()
