"""Heavy Monte Carlo of the shift detector's statistics (too slow for the test suite).

For each seed: 60 s at 2 kHz of the 060EA model (forces correlated 0.5, accelerometer noise at
``--snr`` dB, 0 by default), linear averaging, both modes fitted; once healthy and once with both
modes lowered by 0.5 % (the same seed: the same forces and noise). Baseline: the simulated truth
(sigma 0), so z = (f - f_true) / sigma_hz is the estimator's own standardised error.

Printed (and written as JSON with ``--json FILE``), per mode:

- bias, Monte Carlo spread, mean sigma_hz, rms z (1 if sigma_hz is honest);
- false alarms with the floors off (``min_shift_percent`` 0) at gates z >= 2, 3 and the default
  4.7, against the Gaussian tail 2 (1 - Phi(g)) and its 99 % binomial interval;
- detection of the -0.5 % shift with the floors off and with the default floors, against the
  rate predicted from each fit's own sigma_hz (sum of Phi(|shift| / sigma - g)), and the
  README's figure (flagged seeds out of all).

Every fit's numbers go to ``--jsonl FILE`` as they come (a partial run is still usable).
Run: ``python bench/bench_stats.py --seeds 1000`` (about 1.3 s per seed and run on one core).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
from scipy.stats import binom, norm

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model import AssumedModesModel, SimulationSpec, simulate
from wheelset_monitor.monitor import (
    Baseline,
    DetectorConfig,
    FrfConfig,
    FrfEstimator,
    ModeEstimate,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
)

MODEL = AssumedModesModel(WheelsetParams())
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
NAMES = ("mode_1", "mode_2")
SHIFT = 0.995
GATES = (2.0, 3.0, 4.7)
SEED0 = 50_000


def fit(seed: int, snr_db: float, scale: dict[int, float]) -> list[dict[str, Any]]:
    cfg = FrfConfig(2000.0, averaging="linear")
    tracker = ResonanceTracker(
        [ModePrior(n, f, MODEL.options.damping_ratio) for n, f in zip(NAMES, FN, strict=True)],
        nperseg=cfg.nperseg,
        sample_rate_hz=cfg.sample_rate_hz,
    )
    run = simulate(
        MODEL, SimulationSpec(snr_db=snr_db, seed=seed, mode_scale=scale), kinematics=False
    )
    est = FrfEstimator(cfg)
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    out = []
    for k, m in enumerate(tracker.update(e) if e is not None else []):
        out.append(
            {
                "seed": seed,
                "mode": NAMES[k],
                "shifted": bool(scale),
                "ok": bool(m.ok),
                "f": m.frequency_hz,
                "sigma": m.sigma_hz,
                "truth": FN[k] * scale.get(k + 1, 1.0),
            }
        )
    return out


def flagged(rows: list[dict[str, Any]], config: DetectorConfig) -> int:
    n = 0
    for r in rows:
        det = ShiftDetector({r["mode"]: Baseline(FN[NAMES.index(r["mode"])], 0.0, "parameters")},
                            config)  # fmt: skip
        est = ModeEstimate(
            r["mode"], r["f"], r["sigma"], 0.02, 1e-4, 0.99, "mimo", (0.0, 1.0), 40, 1.0,
            60.0, 60.0, True,
        )  # fmt: skip
        n += det.update(est).level > 0
    return n


def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, name in enumerate(NAMES):
        healthy = [r for r in rows if r["mode"] == name and not r["shifted"] and r["ok"]]
        shifted = [r for r in rows if r["mode"] == name and r["shifted"] and r["ok"]]
        failed = sum(1 for r in rows if r["mode"] == name and not r["ok"])
        f = np.array([r["f"] for r in healthy])
        s = np.array([r["sigma"] for r in healthy])
        z = (f - FN[k]) / s
        n = len(healthy)
        m: dict[str, Any] = {
            "healthy_fits": n,
            "shifted_fits": len(shifted),
            "failed_fits": failed,
            "bias_hz": float(f.mean() - FN[k]),
            "spread_hz": float(f.std(ddof=1)),
            "mean_sigma_hz": float(s.mean()),
            "rms_z": float(np.sqrt(np.mean(z**2))),
            "false_alarms": {},
            "detection": {},
        }
        for g in GATES:
            cfg = DetectorConfig(warn_sigma=g, error_sigma=max(g, 7.0), min_shift_percent=0.0,
                                 hysteresis_sigma=min(1.0, 0.5 * g))  # fmt: skip
            p = 2.0 * norm.sf(g)
            lo, hi = binom.interval(0.99, n, p)
            m["false_alarms"][f"z>={g}"] = {
                "observed": flagged(healthy, cfg),
                "expected": n * p,
                "interval_99": [int(lo), int(hi)],
            }
        fs = np.array([r["f"] for r in shifted])
        ss = np.array([r["sigma"] for r in shifted])
        true_shift = FN[k] * (1.0 - SHIFT)
        zs = (FN[k] - fs) / ss
        for label, cfg in (
            ("floors off, z>=4.7", DetectorConfig(min_shift_percent=0.0)),
            ("defaults (0.2 % floor)", DetectorConfig()),
        ):
            predicted = norm.sf(4.7 - true_shift / ss) + norm.cdf(-4.7 - true_shift / ss)
            m["detection"][label] = {
                "observed": flagged(shifted, cfg),
                "of": len(shifted),
                "predicted_floors_off": float(predicted.sum()),
                "predicted_sd": float(np.sqrt(np.sum(predicted * (1 - predicted)))),
            }
        m["shifted_rms_z_about_truth"] = float(np.sqrt(np.mean(((fs - FN[k] * SHIFT) / ss) ** 2)))
        m["shifted_median_z"] = float(np.median(zs))
        out[name] = m
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1000)
    ap.add_argument("--snr", type=float, default=0.0)
    ap.add_argument("--jsonl", type=Path, help="append every fit here as it comes")
    ap.add_argument("--json", type=Path, help="write the summary here")
    ap.add_argument("--from-jsonl", type=Path, help="summarise a (partial) earlier run only")
    args = ap.parse_args(argv)
    rows: list[dict[str, Any]] = []
    # What one Monte Carlo sample costs (was a timing assert in the unit suite): simulate 60 s
    # at 2 kHz beside scipy.signal.lsim of the same modal state space on the same forces.
    from scipy.signal import lsim

    spec = SimulationSpec(snr_db=None, seed=1)
    simulate(MODEL, spec, kinematics=False)
    t0 = time.perf_counter()
    run = simulate(MODEL, spec, kinematics=False)
    t_sim = time.perf_counter() - t0
    n = MODEL.n_dof
    minv = np.linalg.inv(MODEL.mass_matrix)
    a_ss = np.block(
        [[np.zeros((n, n)), np.eye(n)], [-minv @ MODEL.stiffness_matrix, np.zeros((n, n))]]
    )
    b_ss = np.vstack([np.zeros((n, 2)), minv @ MODEL.input_matrix])
    c_ss = np.hstack([np.eye(n), np.zeros((n, n))])
    t0 = time.perf_counter()
    lsim((a_ss, b_ss, c_ss, np.zeros((n, 2))), run.forces - run.forces.mean(0), run.t - run.t[0])
    t_lsim = time.perf_counter() - t0
    print(
        f"simulate 60 s at 2 kHz: {1e3 * t_sim:.1f} ms; scipy.signal.lsim of the undamped modal "
        f"state space on the same forces: {1e3 * t_lsim:.1f} ms ({t_lsim / t_sim:.1f}x)",
        file=sys.stderr,
    )
    if args.from_jsonl:
        rows = [json.loads(line) for line in args.from_jsonl.read_text().splitlines() if line]
    else:
        t0 = time.monotonic()
        sink = args.jsonl.open("a") if args.jsonl else None
        for i in range(args.seeds):
            seed = SEED0 + i
            for scale in ({}, {1: SHIFT, 2: SHIFT}):
                for r in fit(seed, args.snr, scale):
                    r["snr_db"] = args.snr
                    rows.append(r)
                    if sink:
                        sink.write(json.dumps(r) + "\n")
                        sink.flush()
            if (i + 1) % 50 == 0:
                print(f"{i + 1} seeds, {time.monotonic() - t0:.0f} s", file=sys.stderr)
    seeds = len({r["seed"] for r in rows})
    result = {"seeds": seeds, "snr_db": rows[0].get("snr_db", args.snr) if rows else args.snr}
    result.update(summary(rows))
    text = json.dumps(result, indent=1)
    print(text)
    if args.json:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
