"""False alarms and detection with a temperature-compensated baseline vs a single report.

Monte Carlo over seeds and axle temperatures -20..+40 C (the model's E(T): -0.026 %/K on E):

1. six commissioning runs (-15, -5, 5, 15, 25, 35 C; 60 s each, 20 dB, forces correlated 0.5)
   through :class:`FrfMonitorPipeline` with their temperature, -> report modes -> the
   compensated baseline (``fit_baseline``, as ``wheelset-monitor baseline`` does);
2. test runs at every 5 K from -20 to +40 C (5 K beyond the commissioning range on both sides),
   healthy and with a 0.5 % drop of mode_1 or of mode_2 (``SimulationSpec.mode_scale``), each
   through a pipeline holding the compensated baseline (``monitor.baseline_report``), the same
   pipeline the node and replay run; the same estimates judged against a single commissioning
   report at 15 C (the detector alone, as ``--baseline REPORT.json`` would).

Prints the verdict counts per temperature, the false-alarm rates (WARN or ERROR on a healthy
run) with their 95 % upper bound, the detection rates, and the distribution of z on healthy
runs (its standard deviation should be at most 1: the sigmas are honest).

Run: ``python bench/bench_baseline.py [--seeds N] [--commissioning-sets K]`` (2-4 s per run:
``--seeds 6 --commissioning-sets 2``, 480 runs, took 28 min on a shared 2-core machine; the
defaults, 12 x 3, about three times that). Results: docs/baselines.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.model import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate, youngs_modulus_at
from wheelset_monitor.monitor import FrfMonitorParams, FrfMonitorPipeline, ShiftDetector
from wheelset_monitor.monitor.baseline import CommissioningReport, fit_baseline
from wheelset_monitor.monitor.tracker import Baseline

COMMISSIONING_C = (-15.0, -5.0, 5.0, 15.0, 25.0, 35.0)
TEST_C = tuple(float(t) for t in range(-20, 45, 5))
DURATION = 60.0
MODES = ("mode_1", "mode_2")
#: One fit at the end of each run (the first segment's attempt is refused: too few averages).
FLAT = {"monitor.update_period_s": DURATION - 0.1}


def run_pipeline(
    temp_c: float, seed: int, scale: dict[int, float], baseline_file: str = ""
) -> FrfMonitorPipeline:
    """One simulated run at ``temp_c`` through a fresh pipeline, with its temperature."""
    ws = WheelsetParams()
    ws_t = with_changes(ws, youngs_modulus=youngs_modulus_at(ws.youngs_modulus, temp_c))
    mp = ModelParams()
    sim = simulate(
        build_model(ws_t, mp),
        SimulationSpec(duration_s=DURATION, seed=seed, mode_scale=scale),
        kinematics=False,
    )
    flat: dict[str, Any] = dict(FLAT)
    if baseline_file:
        flat["monitor.baseline_report"] = baseline_file
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat(flat, ws, mp))
    ts = np.arange(math.floor(sim.t[0]), sim.t[-1] + 1.0)
    pipe.push_condition("temperature", ts, np.full(ts.size, temp_c))
    pipe.push(sim.t, sim.forces, sim.accelerations)
    return pipe


def commissioning(seed0: int) -> tuple[list[CommissioningReport], dict[str, Baseline]]:
    reports = []
    single: dict[str, Baseline] = {}
    for i, t in enumerate(COMMISSIONING_C):
        pipe = run_pipeline(t, seed0 + i, {})
        modes = {}
        for m in pipe.report_modes():
            modes[m["name"]] = (m["frequency_hz"], m["sigma_hz"], m["temperature_c"], None)
        reports.append(
            CommissioningReport(f"commissioning-{t:+.0f}C", "060EA-axle-1", "frf", modes)
        )
        if t == 15.0:
            single = {n: Baseline(modes[n][0], modes[n][1], "report") for n in MODES}
    return reports, single


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--commissioning-sets", type=int, default=3)
    args = ap.parse_args()
    cases = {"healthy": {}, "mode_1 -0.5 %": {1: 0.995}, "mode_2 -0.5 %": {2: 0.995}}
    counts: dict[tuple[str, str], list[int]] = {}  # (baseline kind, case) -> [OK, WARN, ERROR]
    per_temp: dict[tuple[str, str, float], list[int]] = {}
    z_healthy: list[float] = []
    z_ratio: list[float] = []
    beyond: list[float] = []
    t0 = time.perf_counter()
    runs = 0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.commissioning_sets):
            reports, single = commissioning(10_000 * (k + 1))
            runs += len(reports)
            base = fit_baseline(reports)
            path = str(Path(tmp) / f"baseline-{k}.json")
            base.save(path)
            b1 = base.fits["mode_1"]
            print(
                f"commissioning set {k}: mode_1 beta {100 * b1.beta / b1.coefficients[0]:+.4f} "
                f"+- {100 * b1.sigma_of('beta') / b1.coefficients[0]:.4f} %/K",
                flush=True,
            )
            for seed in range(args.seeds):
                for temp in TEST_C:
                    for case, scale in cases.items():
                        pipe = run_pipeline(temp, 1000 * k + seed, scale, path)
                        runs += 1
                        comp = [v.level for v in pipe.verdicts]
                        det = ShiftDetector(single)
                        one = [det.update(e).level for e in pipe.estimates]
                        ratio = pipe.conditions.ratio_verdict
                        for kind, levels in (("compensated", comp), ("single report", one)):
                            lv = max(levels)
                            counts.setdefault((kind, case), [0, 0, 0])[lv] += 1
                            per_temp.setdefault((kind, case, temp), [0, 0, 0])[lv] += 1
                        if case == "healthy":
                            z_healthy += [v.z for v in pipe.verdicts if math.isfinite(v.z)]
                            if ratio is not None and math.isfinite(ratio.z):
                                z_ratio.append(ratio.z)
                            if not COMMISSIONING_C[0] <= temp <= COMMISSIONING_C[-1]:
                                beyond += [v.z for v in pipe.verdicts]
            print(f"  set {k} done: {runs} runs, {time.perf_counter() - t0:.0f} s", flush=True)
    print()
    print("verdicts per temperature (OK/WARN/ERROR), compensated | single report at 15 C:")
    print(f"{'T [C]':>6s}  " + "  ".join(f"{c:>27s}" for c in cases))
    for temp in TEST_C:
        cells = []
        for case in cases:
            a = per_temp[("compensated", case, temp)]
            b = per_temp[("single report", case, temp)]
            cells.append(f"{a[0]:3d}/{a[1]:2d}/{a[2]:3d} | {b[0]:3d}/{b[1]:2d}/{b[2]:3d}")
        print(f"{temp:6.0f}  " + "  ".join(f"{c:>27s}" for c in cells))
    print()
    summary: dict[str, Any] = {"runs": runs, "seconds": time.perf_counter() - t0}
    for kind in ("compensated", "single report"):
        h = counts[(kind, "healthy")]
        n = sum(h)
        fa = h[1] + h[2]
        # exact one-sided 95 % upper bound of a binomial rate (Clopper-Pearson; 3/n at 0)
        from scipy.stats import beta as beta_dist

        ub = float(beta_dist.ppf(0.95, fa + 1, n - fa)) if fa < n else 1.0
        det = {c: counts[(kind, c)][2] / sum(counts[(kind, c)]) for c in cases if c != "healthy"}
        print(
            f"{kind:14s}: false alarms {fa}/{n} = {fa / n:.4f} (95 % upper bound {ub:.4f}); "
            + ", ".join(f"ERROR on {c}: {r:.3f}" for c, r in det.items())
        )
        summary[kind] = {"false_alarms": fa, "healthy_runs": n, "upper_95": ub, "detection": det}
    z = np.array(z_healthy)
    zb = np.array(beyond)
    print(
        f"healthy z (compensated, both modes): n {z.size}, rms {math.sqrt(np.mean(z**2)):.2f}, "
        f"max {z.max():.2f}, > 3: {np.mean(z > 3):.4f}; 5 K beyond the range: rms "
        f"{math.sqrt(np.mean(zb**2)):.2f}, max {zb.max():.2f}"
    )
    if z_ratio:
        zr = np.array(z_ratio)
        print(f"healthy ratio z: rms {math.sqrt(np.mean(zr**2)):.2f}, max {zr.max():.2f}")
    summary["z_rms"] = float(math.sqrt(np.mean(z**2)))
    summary["z_max"] = float(z.max())
    print(json.dumps(summary), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
