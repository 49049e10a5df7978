"""Fleet throughput: ``wheelset-monitor fleet`` on 1 and 2 local Dask workers against the peer a
user would otherwise run, one ``wheelset-monitor replay`` per bag, one after the other.

    python bench/bench_fleet.py [--bags 16] [--seconds 60] [--hour-s 3600] [--keep DIR]

Bags (one axle, 2 kHz batch topics, sqlite3) are synthesised by the real ``wheelset-monitor
synth``. All runs are the real command line in a subprocess, in one session, side by side:

- peer: ``replay BAG -o DIR --no-plots --quiet`` for each bag, sequentially (process start,
  imports and the derived bag included, as a user's shell loop would pay);
- fleet with ``--workers 1`` and ``--workers 2`` (embedded LocalCluster, a fresh OUT each):
  wall time, and from the table the work done on the workers (``elapsed_s``);
- the cost of one hour of one axle's data: a ``--hour-s`` long bag through ``fleet --workers
  1``: worker seconds per hour of data, and the real-time factor.

Overhead per bag = (fleet wall - cluster start - sum of worker times) / bags, with one worker
(what the fleet adds around each replay: scheduling, results, table, plots).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

T0 = 1_796_000_000.0


def cli(*args: str | Path) -> tuple[float, subprocess.CompletedProcess[str]]:
    cmd = [sys.executable, "-m", "wheelset_monitor", *map(str, args)]
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    dt = time.perf_counter() - t
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, args))} failed:\n{proc.stderr}")
    return dt, proc


def fleet(bags: list[Path], out: Path, workers: int) -> dict[str, float]:
    from wheelset_monitor.fleet import read_parquet

    shutil.rmtree(out, ignore_errors=True)
    wall, proc = cli("fleet", *bags, "-o", out, "--workers", str(workers), "--no-plots")
    rows = read_parquet(out / "results.parquet")
    runs = {r["bag_hash"]: r["elapsed_s"] for r in rows}
    m = re.search(r"cluster start ([0-9.]+) s", proc.stdout)
    start = float(m.group(1)) if m else float("nan")
    return {"wall": wall, "work": sum(runs.values()), "runs": float(len(runs)), "start": start}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bags", type=int, default=16)
    ap.add_argument("--seconds", type=float, default=60.0, help="length of each bag [s]")
    ap.add_argument("--hour-s", type=float, default=3600.0, help="length of the long bag [s]")
    ap.add_argument("--keep", type=Path, help="keep the bags here (reused if present)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-fleet-"))
    root = args.keep or tmp
    root.mkdir(parents=True, exist_ok=True)
    try:
        bags = []
        t = time.perf_counter()
        for i in range(args.bags):
            b = root / f"bag_{args.seconds:g}s_{i:02d}"
            if not (b / "metadata.yaml").is_file():
                cli("synth", "-o", b, "--duration", str(args.seconds), "--seed", str(i),
                    "--namespace", "axle_1", "--start-time", str(T0 + i * 3600))  # fmt: skip
            bags.append(b)
        print(f"{args.bags} bags of {args.seconds:g} s ready in {time.perf_counter() - t:.1f} s")

        # the peer: one replay per bag, one after the other
        t = time.perf_counter()
        for i, b in enumerate(bags):
            cli("replay", b, "-o", tmp / f"replay_{i}", "--no-plots", "--quiet")
        peer = time.perf_counter() - t
        f1 = fleet(bags, tmp / "fleet_1", 1)
        f2 = fleet(bags, tmp / "fleet_2", 2)
        c1, c2 = f1["start"], f2["start"]
        n = args.bags
        print()
        print(f"{'':34s} {'wall [s]':>9s} {'per bag [s]':>12s} {'vs replay loop':>15s}")
        print(f"{'replay loop (sequential)':34s} {peer:9.2f} {peer / n:12.3f} {1.0:14.2f}x")
        for name, f in (("fleet --workers 1", f1), ("fleet --workers 2", f2)):
            print(f"{name:34s} {f['wall']:9.2f} {f['wall'] / n:12.3f} {peer / f['wall']:14.2f}x")
        print()
        print(f"speed-up 2 workers vs 1: {f1['wall'] / f2['wall']:.2f}x (wall)")
        print(f"worker time per bag (replay in the worker): 1 worker {f1['work'] / n:.3f} s, "
              f"2 workers {f2['work'] / n:.3f} s")  # fmt: skip
        print(f"cluster start: 1 worker {c1:.2f} s, 2 workers {c2:.2f} s")
        over = (f1["wall"] - c1 - f1["work"]) / n
        print(f"overhead per bag (1 worker: wall - cluster start - worker time, / bags): "
              f"{over:.3f} s")  # fmt: skip

        if args.hour_s > 0:
            hb = root / f"bag_{args.hour_s:g}s"
            t = time.perf_counter()
            if not (hb / "metadata.yaml").is_file():
                cli("synth", "-o", hb, "--duration", str(args.hour_s), "--seed", "99",
                    "--namespace", "axle_1", "--start-time", str(T0))  # fmt: skip
            size = sum(p.stat().st_size for p in hb.iterdir()) / 2**20
            print(f"\nlong bag: {args.hour_s:g} s, {size:.0f} MiB, ready in "
                  f"{time.perf_counter() - t:.1f} s")  # fmt: skip
            fh = fleet([hb], tmp / "fleet_hour", 1)
            per_hour = fh["work"] * 3600.0 / args.hour_s
            print(f"one axle, {args.hour_s:g} s of data: worker {fh['work']:.1f} s "
                  f"({per_hour:.1f} worker s per hour of data, {args.hour_s / fh['work']:.0f}x "
                  f"real time), fleet wall {fh['wall']:.1f} s")  # fmt: skip
            from wheelset_monitor.fleet import read_parquet

            rows = read_parquet(tmp / "fleet_hour" / "results.parquet")
            for r in rows:
                print(f"  {r['mode']}: {r['frequency_hz']:.4f} +- {r['sigma_hz']:.4f} Hz "
                      f"{r['status']}")  # fmt: skip
        load = os.getloadavg()
        print(f"\nload average during the run: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} "
              f"on {os.cpu_count()} cores")  # fmt: skip
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
