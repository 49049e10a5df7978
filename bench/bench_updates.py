"""Every update of many simulated runs, this code against another checkout's (the 0.1-sigma rule).

Issue 21 lets a faster fit move an estimate by at most 0.1 of its sigma from the reference
fits at every update. The replays of ``bench_speed.py --parts diff`` compare the few bags of
the speed benchmark; this compares every 2 s update of the statistics' runs (the runs of
``bench_whirl_sigma.py``: 060EA 4-DOF model, default forces, 20 dB, seeds 10000 x speed + s),
both methods, each update tracked from the one before as the pipelines track. Each code runs
in its own process (``--base DIR``: its checkout on PYTHONPATH) and writes every estimate;
the comparison prints, per method and speed, the estimates compared, the largest
|df| / sigma_base, how many are over 0.1 and where, and the estimates finite on one side only.

    python bench/bench_updates.py                      # against 75c9808, 20 seeds x 60 s
    python bench/bench_updates.py --base ../ref        # against a checkout, the same runs
    python bench/bench_updates.py --base ../ref --method oma --duration 300 --seeds 10 \\
        --speeds 0,100

The child's code uses only what every version since issue 21 was filed has (the trackers'
``update`` and ``previous``), so ``--base`` may be the code of that day. Numbers in
docs/performance.md (at speed).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
#: The code of the day issue 21 was filed: every start fitted from its band's centre at every
#: update (the reference fits of its 0.1-sigma rule).
REFERENCE_REV = "75c9808"


def emit(method: str, speeds: list[float], seeds: int, duration_s: float, out: Path) -> None:
    """Every update's (frequency, sigma) per mode (None: no fit) of each run, to ``out``."""
    import numpy as np

    from wheelset_monitor.config.params import ModelParams, WheelsetParams
    from wheelset_monitor.model.modal import build_model
    from wheelset_monitor.model.rotor import kmh
    from wheelset_monitor.model.simulate import SimulationSpec, simulate
    from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
    from wheelset_monitor.monitor.oma import OmaConfig, OutputOnlyTracker, OutputSpectrumEstimator
    from wheelset_monitor.monitor.pairs import ModelPairs
    from wheelset_monitor.monitor.tracker import ModePrior, ResonanceTracker
    from wheelset_monitor.monitor.whirl import WhirlTracker

    ws, mp = WheelsetParams(), ModelParams()
    model = build_model(ws, mp)
    fn = model.natural_frequencies_hz[:2]
    priors = [ModePrior(f"mode_{i + 1}", float(fn[i]), 0.02) for i in range(2)]
    step = 4000  # 2 s at 2 kHz
    result: dict[str, list[list[Any]]] = {}
    for vk in speeds:
        v = kmh(vk)
        for s in range(seeds):
            spec = SimulationSpec(seed=10_000 * int(vk) + s, speed_mps=v, duration_s=duration_s)
            run = simulate(model, spec, kinematics=False)
            rows: list[list[Any]] = []
            if method == "frf":
                cfg = FrfConfig(2000.0, averaging="linear")
                tr = ResonanceTracker(priors, nperseg=cfg.nperseg, sample_rate_hz=2000.0)
                wt = WhirlTracker(tr, ws, mp)
                est = FrfEstimator(cfg)
                for i in range(0, run.t.size, step):
                    sl = slice(i, i + step)
                    est.push(run.t[sl], run.forces[sl], run.accelerations[sl])
                    e = est.estimate()
                    if e is None or e.n_averages < tr.config.min_averages:
                        continue
                    res = wt.update(e, v if vk > 0 else None)
                    tr.previous = {x.name: x for x in res}
                    rows.append([(x.frequency_hz, x.sigma_hz) if x.ok else None for x in res])
            else:
                ocfg = OmaConfig(sample_rate_hz=2000.0, averaging="linear", wheel_radius_m=0.625)
                trk = OutputOnlyTracker(priors, ocfg, pairs=ModelPairs(ws, mp, 2))
                o = OutputSpectrumEstimator(ocfg)
                for i in range(0, run.t.size, step):
                    # The speed with the data, as a replay reads them: the estimator keeps
                    # about 120 s of speed ahead of its data (a run's whole speed pushed first
                    # leaves a 300 s run's first half without one).
                    if vk > 0:
                        ts = run.t[i : i + step : 200]
                        o.push_speed(ts, np.full(ts.size, v))
                    o.push(run.t[i : i + step], run.accelerations[i : i + step])
                    if i + step >= run.t.size:
                        o.flush()
                    sp = o.estimate()
                    if sp is None or sp.n_averages < trk.config.min_averages:
                        continue
                    res = trk.update(sp)
                    trk.previous = {x.name: x for x in res}
                    rows.append([(x.frequency_hz, x.sigma_hz) if x.ok else None for x in res])
            result[f"{vk:g}/{s}"] = rows
    out.write_text(json.dumps(result))


def run_code(code: Path, args: argparse.Namespace, method: str, out: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(code), MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--emit", str(out), "--method",
           method, "--speeds", args.speeds, "--seeds", str(args.seeds), "--duration",
           str(args.duration)]  # fmt: skip
    return subprocess.Popen(cmd, env=env, cwd=tempfile.gettempdir())


def compare(ours: dict[str, Any], base: dict[str, Any], method: str) -> None:
    by_speed: dict[str, list[Any]] = {}
    for key in base:
        by_speed.setdefault(key.split("/")[0], []).append(key)
    for speed, keys in by_speed.items():
        n = one = 0
        worst = 0.0
        over: list[str] = []
        for key in keys:
            a, b = ours.get(key, []), base[key]
            if len(a) != len(b):
                over.append(f"{key}: {len(a)} updates against {len(b)}")
            for u, (ra, rb) in enumerate(zip(a, b, strict=False)):
                for m, (p, q) in enumerate(zip(ra, rb, strict=True)):
                    if p is not None and q is not None and math.isfinite(q[1]) and q[1] > 0:
                        n += 1
                        d = abs(p[0] - q[0]) / q[1]
                        worst = max(worst, d)
                        if d > 0.1:
                            over.append(
                                f"seed {key.split('/')[1]} update {u} mode_{m + 1} {d:.2f}"
                            )
                    elif (p is None) != (q is None):
                        one += 1
        print(f"| {method} | {speed} | {len(keys)} | {n} | {worst:.2g} | {len(over)} | {one} | "
              f"{'; '.join(over[:6])}{' ...' if len(over) > 6 else ''} |", flush=True)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", type=Path, help="the other checkout (its repository root)")
    ap.add_argument(
        "--base-rev",
        default=REFERENCE_REV,
        help="without --base: this commit, checked out into a temporary git worktree",
    )
    ap.add_argument("--method", default="frf,oma")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s]")
    ap.add_argument("--speeds", default="0,40,100,160", help="km/h")
    ap.add_argument("--emit", type=Path, help=argparse.SUPPRESS)  # the child's output
    args = ap.parse_args()
    speeds = [float(v) for v in args.speeds.split(",")]
    if args.emit is not None:
        emit(args.method, speeds, args.seeds, args.duration, args.emit)
        return
    with tempfile.TemporaryDirectory() as tmp:
        base = args.base
        if base is None:
            base = Path(tmp) / "base"
            subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", str(base),
                            args.base_rev], check=True, capture_output=True)  # fmt: skip
        try:
            run_all(args, base.resolve(), Path(tmp))
        finally:
            if args.base is None:
                subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force",
                                str(base)], check=False, capture_output=True)  # fmt: skip


def run_all(args: argparse.Namespace, base: Path, tmp: Path) -> None:
    print(f"every 2 s update, {args.seeds} seeds x {args.duration:g} s per speed; ours: {REPO}, "
          f"base: {base}")  # fmt: skip
    print("| method | km/h | runs | estimates | max abs(df) / sigma | > 0.1 sigma | "
          "finite on one side | where |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for method in args.method.split(","):
        a, b = tmp / f"{method}_ours.json", tmp / f"{method}_base.json"
        procs = [run_code(REPO, args, method, a), run_code(base, args, method, b)]
        if any(p.wait() != 0 for p in procs):
            sys.exit(f"error: a child of method {method} failed")
        compare(json.loads(a.read_text()), json.loads(b.read_text()), method)


if __name__ == "__main__":
    main()
