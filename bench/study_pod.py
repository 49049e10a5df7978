"""Detection probability against crack depth (POD): both methods, 60 s and 300 s, at rest and
at 100 km/h, cracks at the wheel seat, the gear seat and mid-span.

What is simulated and run, per configuration (method x record length x speed):

1. ``--healthy`` runs (``--long-healthy`` for 300 s) of the healthy wheelset (finite-element
   reference, 30 elements, default forces and noise of ``synth``; FRF: forces and
   accelerations, output-only: accelerations alone, ``--no-forces``; at speed: the turning
   wheelset and a ``vehicle/twist`` topic), each written as a bag by ``synth`` and run through
   ``replay_bag`` (the real pipelines, in process). From them: each mode's bias (mean
   estimate minus the model's frequency), its scatter over the seeds (sample standard
   deviation, sigma_emp) and the rms reported sigma (sigma_rep); and every healthy run judged
   against every other as its baseline by the detector's rule (the false alarms of pairs).
2. ``--cracked`` runs per crack location at two depths chosen from step 1 (predicted
   P(WARN) about 0.5 and about 1; 300 s: the first only), judged by the real pipeline against
   the report of healthy seed 0 as the commissioning baseline: their
   measured shifts against the model's (the finite-element table of the diagnosis) in units
   of sigma_emp sqrt 2, and their actual WARN/ERROR verdicts against the predicted
   probability.
3. The POD curves, from the model's shifts g_k(x, d) and the measured statistics: a mode's
   measured shift is N(g_k, 2 sigma_emp_k^2) (run and baseline alike); the monitor flags it
   when |shift| >= max(z sigma_rep_k sqrt 2, floor) (WARN: z 4.7, floor 0.2 %; ERROR: 7, 0.4 %);
   P(level) = 1 - prod_k P(mode k not flagged) (the modes' errors taken independent). The same
   formula at d = 0 is the predicted false-alarm rate.

Writes the table (``--json FILE``) and the plot (``--plot FILE.png``); docs/crack.md has the
numbers. Cost: one 60 s run is 5-10 s of CPU, one 300 s run 25-50 s (shared 2-core machine).

    python bench/study_pod.py --healthy 6 --long-healthy 4 --cracked 1 \\
        --json docs/crack_pod.json \\
        --plot docs/crack_pod.png
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import norm

from wheelset_monitor.bag.replay import replay_bag
from wheelset_monitor.cli.main import main as cli_main
from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.diagnosis.forward import shift_table
from wheelset_monitor.model.fe import FiniteElementModel

WS = WheelsetParams()
ELEMENTS = 30
SPEED_100 = 100.0 / 3.6
#: Crack locations: the inboard edge of the left wheel seat (the wheel's hub ends ~0.09 m
#: inboard of its plane), the gear seat's edge toward the centre, mid-span.
LOCATIONS = {"wheel seat": WS.wheel_position + 0.09, "gear seat": WS.gear_position + 0.07,
             "mid-span": 0.5 * WS.axle_length}  # fmt: skip
DEPTHS = np.round(np.arange(0.02, 0.301, 0.01), 3)
LEVELS = {"WARN": (4.7, 0.2), "ERROR": (7.0, 0.4)}


def run_once(
    tmp: Path,
    tag: str,
    method: str,
    duration: float,
    speed: float,
    seed: int,
    crack: tuple[float, float] | None,
    baseline: Path | None,
) -> dict[str, Any]:
    bag = tmp / f"{tag}_{seed}"
    argv = ["synth", "-o", str(bag), "--fe", str(ELEMENTS), "--duration", str(duration),
            "--seed", str(seed)]  # fmt: skip
    if method == "output_only":
        argv.append("--no-forces")
    if speed > 0:
        argv += ["--speed", f"{speed:.4f}"]
    if crack is not None:
        argv += ["--crack", f"{crack[0]:.4f}:{crack[1]:.4f}"]
    with contextlib.redirect_stderr(io.StringIO()):
        if cli_main(argv) != 0:
            raise RuntimeError(f"synth {argv} failed")
    res = replay_bag(bag, None, baseline=None if baseline is None else str(baseline))
    return res.report


def stats(reports: list[dict[str, Any]], true_hz: np.ndarray) -> dict[str, Any]:
    f = np.array([[m["frequency_hz"] for m in r["modes"][:2]] for r in reports], float)
    s = np.array([[m["sigma_hz"] for m in r["modes"][:2]] for r in reports], float)
    return {
        "bias_percent": (100 * (np.nanmean(f, axis=0) / true_hz - 1)).tolist(),
        "sigma_emp_percent": (100 * np.nanstd(f, axis=0, ddof=1) / true_hz).tolist(),
        "sigma_rep_percent": (100 * np.sqrt(np.nanmean(s**2, axis=0)) / true_hz).tolist(),
        "failed": int(np.sum(~np.isfinite(f).all(axis=1))),
    }


def pairwise_alarms(reports: list[dict[str, Any]]) -> tuple[dict[str, int], int]:
    """Every healthy run judged against every other as its commissioning baseline, with the
    detector's rule on the reports' numbers (z = |f - f_b| / hypot(sigma, sigma_b) and the
    floor; no hysteresis): the pairs flagged WARN-or-worse and ERROR, and the pairs judged."""
    f = np.array([[m["frequency_hz"] for m in r["modes"][:2]] for r in reports], float)
    s = np.array([[m["sigma_hz"] for m in r["modes"][:2]] for r in reports], float)
    counts = dict.fromkeys(LEVELS, 0)
    n = 0
    for i in range(len(reports)):
        for j in range(len(reports)):
            if i == j or not (np.isfinite(f[i]).all() and np.isfinite(f[j]).all()):
                continue
            n += 1
            pct = 100 * np.abs(f[j] - f[i]) / f[i]
            z = np.abs(f[j] - f[i]) / np.hypot(s[i], s[j])
            for lv, (zt, floor) in LEVELS.items():
                counts[lv] += bool(np.any((z >= zt) & (pct >= floor)))
    return counts, n


def pod(g: np.ndarray, sig_emp: np.ndarray, sig_rep: np.ndarray, level: str) -> np.ndarray:
    """P(level) for shifts g (..., 2) [%]: see the module docstring."""
    z, floor = LEVELS[level]
    thr = np.maximum(z * sig_rep * math.sqrt(2), floor)
    sd = sig_emp * math.sqrt(2)
    miss = norm.cdf((thr - g) / sd) - norm.cdf((-thr - g) / sd)
    return np.asarray(1.0 - np.prod(miss, axis=-1))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--healthy", type=int, default=6, help="healthy seeds per configuration")
    ap.add_argument("--cracked", type=int, default=1, help="seeds per location and depth")
    ap.add_argument("--long-healthy", type=int, default=None, help="healthy seeds, 300 s")
    ap.add_argument("--methods", default="frf,output_only")
    ap.add_argument("--durations", default="60,300")
    ap.add_argument("--speeds", default="0,100", help="km/h")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--plot", metavar="FILE.png")
    ap.add_argument(
        "--from-json", metavar="FILE", help="only print the tables (and --plot) of FILE"
    )
    args = ap.parse_args()
    if args.from_json:
        done = json.loads(Path(args.from_json).read_text())
        if args.plot:
            plot(done, Path(args.plot))
        print(table_md(done))
        print()
        print(pod_md(done))
        return 0
    table = shift_table(WS)
    true_hz = FiniteElementModel(WS, elements=ELEMENTS).natural_frequencies_hz[:2]
    idx = {k: int(np.argmin(np.abs(table.positions_m - x))) for k, x in LOCATIONS.items()}
    # the model's shifts at the study's depths, interpolated in depth on the table's grid
    g = {k: np.stack([np.interp(DEPTHS, table.depths, table.shifts_percent[i, :, m])
                      for m in range(2)], axis=-1) for k, i in idx.items()}  # fmt: skip
    out: dict[str, Any] = {"locations_m": LOCATIONS, "depths": DEPTHS.tolist(),
                           "elements": ELEMENTS, "configs": []}  # fmt: skip
    t_all = time.time()
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for method in args.methods.split(","):
            for dur in (float(v) for v in args.durations.split(",")):
                for vk in (float(v) for v in args.speeds.split(",")):
                    t0 = time.time()
                    speed = vk / 3.6
                    tag = f"{method}_{dur:g}_{vk:g}"
                    n_h = (
                        args.healthy
                        if dur < 200 or args.long_healthy is None
                        else args.long_healthy
                    )
                    healthy = [run_once(tmp, tag, method, dur, speed, s, None, None)
                               for s in range(n_h)]  # fmt: skip
                    base = tmp / f"{tag}_base.json"
                    base.write_text(json.dumps(healthy[0]))
                    st = stats(healthy, true_hz)
                    alarms, pairs = pairwise_alarms(healthy)
                    se, sr = np.array(st["sigma_emp_percent"]), np.array(st["sigma_rep_percent"])
                    curves = {k: {lv: pod(g[k], se, sr, lv).tolist() for lv in LEVELS} for k in g}
                    checks = []
                    for li, (k, x) in enumerate(LOCATIONS.items()):
                        p = np.array(curves[k]["WARN"])
                        for target in (0.5, 0.99) if dur < 200 else (0.5,):
                            j = int(np.argmin(np.abs(p - target)))
                            d = float(DEPTHS[j])
                            for s in range(args.cracked):
                                seed = 100 + s + 10 * j
                                try:
                                    r = run_once(tmp, f"{tag}_c{li}", method, dur, speed, seed,
                                                 (x, d), base)  # fmt: skip
                                except Exception as err:  # recorded, not fatal
                                    checks.append({"location": k, "depth": d, "error": str(err)})
                                    continue
                                shift = np.array(
                                    [m["shift_percent"] for m in r["modes"][:2]], float
                                )
                                resid = (shift - g[k][j]) / (se * math.sqrt(2))
                                checks.append({
                                    "location": k, "depth": d, "seed": seed,
                                    "status": r["status"],
                                    "p_warn": float(p[j]),
                                    "p_error": float(curves[k]["ERROR"][j]),
                                    "shift_percent": shift.tolist(),
                                    "model_shift_percent": g[k][j].tolist(),
                                    "residual_sigma": resid.tolist(),
                                    "verdict": (r.get("diagnosis") or {}).get("verdict"),
                                })  # fmt: skip
                    cfg = {"method": method, "duration_s": dur, "speed_kmh": vk,
                           "healthy_seeds": n_h, **st, "false_alarms": alarms,
                           "judged_healthy": pairs,
                           "predicted_false_alarm": {lv: float(pod(np.zeros(2), se, sr, lv))
                                                     for lv in LEVELS},
                           "pod": curves, "checks": checks,
                           "cpu_s": round(time.time() - t0, 1)}  # fmt: skip
                    out["configs"].append(cfg)
                    print(summary_line(cfg), flush=True)
    out["wall_s"] = round(time.time() - t_all, 1)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    if args.plot:
        plot(out, Path(args.plot))
    print(table_md(out))
    print()
    print(pod_md(out))
    return 0


def d_at(curve: list[float], p: float) -> float | None:
    """The smallest depth with POD >= p (None if none up to 0.3)."""
    for d, v in zip(DEPTHS, curve, strict=True):
        if v >= p:
            return float(d)
    return None


def summary_line(c: dict[str, Any]) -> str:
    se, sr, b = c["sigma_emp_percent"], c["sigma_rep_percent"], c["bias_percent"]
    done = [ch for ch in c["checks"] if "status" in ch]
    ok = sum(ch["status"] in ("WARN", "ERROR") for ch in done)
    exp = sum(ch["p_warn"] for ch in done)
    return (
        f"{c['method']:<12}{c['duration_s']:>5g} s {c['speed_kmh']:>4g} km/h: sigma_emp "
        f"{se[0]:.4f}/{se[1]:.4f} %, sigma_rep {sr[0]:.4f}/{sr[1]:.4f} %, bias {b[0]:+.3f}/"
        f"{b[1]:+.3f} %, false alarms {c['false_alarms']['WARN']}/{c['judged_healthy']}, "
        f"cracked flagged {ok}/{len(done)} (expected {exp:.1f}), {c['cpu_s']:.0f} s"
    )


def table_md(out: dict[str, Any]) -> str:
    """Per configuration: the measured statistics, the false alarms, the depth at 90 % POD."""
    lines = [
        "| method | record | speed | seeds | sigma_emp mode_1 / mode_2 [%] | sigma_rep / "
        "sigma_emp | bias [%] | false alarms: pairs (predicted rate) | a/D at 90 % WARN: "
        "wheel / gear / mid | a/D at 90 % ERROR | cracked runs flagged (expected) | shift "
        "residual rms [sigma] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in out["configs"]:
        se, sr, b = c["sigma_emp_percent"], c["sigma_rep_percent"], c["bias_percent"]
        warn = " / ".join(f"{d_at(c['pod'][k]['WARN'], 0.9) or '>0.3'}" for k in LOCATIONS)
        err = " / ".join(f"{d_at(c['pod'][k]['ERROR'], 0.9) or '>0.3'}" for k in LOCATIONS)
        done = [ch for ch in c["checks"] if "status" in ch]
        flagged = sum(ch["status"] in ("WARN", "ERROR") for ch in done)
        expected = sum(ch["p_warn"] for ch in done)
        res = [
            v for ch in done for v in ch["residual_sigma"] if v is not None and math.isfinite(v)
        ]
        rms = math.sqrt(sum(v * v for v in res) / len(res)) if res else math.nan
        fa = c["predicted_false_alarm"]["WARN"]
        lines.append(
            f"| {c['method']} | {c['duration_s']:g} s | {c['speed_kmh']:g} km/h | "
            f"{c['healthy_seeds']} + {len(done)} | {se[0]:.4f} / {se[1]:.4f} | "
            f"{sr[0] / se[0]:.2f} / {sr[1] / se[1]:.2f} | {b[0]:+.3f} / {b[1]:+.3f} | "
            f"{c['false_alarms']['WARN']} of {c['judged_healthy']} ({fa:.1e}) | {warn} | {err} | "
            f"{flagged} of {len(done)} ({expected:.1f}) | {rms:.2f} |"
        )
    return "\n".join(lines)


def pod_md(out: dict[str, Any], depths: tuple[float, ...] = (0.05, 0.07, 0.09, 0.12, 0.15,
                                                               0.2)) -> str:  # fmt: skip
    """P(WARN) / P(ERROR) at a few depths, per configuration and location."""
    head = " | ".join(f"{d:g} D" for d in depths)
    lines = [f"| method, record, speed | location | {head} |",
             "|---|---|" + "---|" * len(depths)]  # fmt: skip
    ds = list(out["depths"])
    for c in out["configs"]:
        for k in LOCATIONS:
            cells = []
            for d in depths:
                j = min(range(len(ds)), key=lambda i: abs(ds[i] - d))
                cells.append(f"{c['pod'][k]['WARN'][j]:.2f} / {c['pod'][k]['ERROR'][j]:.2f}")
            lines.append(
                f"| {c['method']} {c['duration_s']:g} s {c['speed_kmh']:g} km/h | {k} | "
                + " | ".join(cells)
                + " |"
            )
    return "\n".join(lines)


def plot(out: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 4), sharey=True)
    for ax, loc in zip(axes, LOCATIONS, strict=True):
        for i, c in enumerate(out["configs"]):
            lab = f"{c['method']} {c['duration_s']:g} s {c['speed_kmh']:g} km/h"
            ax.plot(out["depths"], c["pod"][loc]["WARN"], "-", color=f"C{i}", label=lab)
            ax.plot(out["depths"], c["pod"][loc]["ERROR"], ":", color=f"C{i}")
        ax.set_title(f"{loc} (x = {LOCATIONS[loc]:.2f} m)")
        ax.set_xlabel("crack depth a/D")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("probability of WARN (solid), ERROR (dotted)")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
