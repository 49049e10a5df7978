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
   Independent false alarms: healthy run 2i+1 against run 2i (disjoint pairs), with their
   95 % Clopper-Pearson interval (the ordered pairs share runs, so they give no bound).
2. ``--cracked`` runs (``--long-cracked`` for 300 s) per crack location at two depths chosen
   from step 1 (predicted P(WARN) about 0.5 and about 1; 300 s: the first only), in balanced
   rounds, each with its own noise seed (10000 + 1000 location + 100 depth + round, disjoint
   from the healthy seeds 0..n-1) and its own commissioning run (healthy seed k mod n for the
   k-th cracked run), judged by the real pipeline: their measured shifts against the model's
   (the finite-element table of the diagnosis) in units of sigma_emp sqrt 2, and their actual
   WARN/ERROR verdicts (the measured POD, with Clopper-Pearson intervals) against the
   predicted probability. Nothing is tuned on the cracked runs: the depths come from the
   healthy runs, the thresholds are the detector's defaults.
3. The POD curves, from the model's shifts g_k(x, d) and the measured statistics: a mode's
   measured shift is N(g_k, 2 sigma_emp_k^2) (run and baseline alike); the monitor flags it
   when |shift| >= max(z sigma_rep_k sqrt 2, floor) (WARN: z 4.7, floor 0.2 %; ERROR: 7, 0.4 %);
   P(level) = 1 - prod_k P(mode k not flagged) (the modes' errors taken independent). The same
   formula at d = 0 is the predicted false-alarm rate.

Writes the table (``--json FILE``, after every configuration) and the plot (``--plot
FILE.png``); docs/crack.md has the numbers. ``--budget-s`` bounds a configuration's wall time
(healthy runs: 55 % of it, at least 4). Cost (shared 2-core machine, niced): one 60 s run at
rest 1-3 s, at 100 km/h 20-30 s; a 300 s run 6-10 s at rest, 100-200 s at speed. Split over
processes and joined with ``--from-json`` (docs/crack.md says the commands):

    python bench/study_pod.py --healthy 24 --cracked 4 --methods frf --durations 60 \\
        --speeds 100 --budget-s 1380 --json A.json
    python bench/study_pod.py --from-json A.json B.json ... --json docs/crack_pod.json \\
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
from wheelset_monitor.errors import WheelsetMonitorError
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


def _judged(
    reports: list[dict[str, Any]], pairs: list[tuple[int, int]]
) -> tuple[dict[str, int], int]:
    """Run j judged against run i as its baseline, for each (i, j) of ``pairs`` whose runs
    both have finite numbers, by the detector's rule on the reports' numbers (z = |f - f_b| /
    hypot(sigma, sigma_b) and the floor; no hysteresis): the pairs flagged per level and the
    pairs judged."""
    f = np.array([[m["frequency_hz"] for m in r["modes"][:2]] for r in reports], float)
    s = np.array([[m["sigma_hz"] for m in r["modes"][:2]] for r in reports], float)
    counts = dict.fromkeys(LEVELS, 0)
    n = 0
    for i, j in pairs:
        if not (np.isfinite(f[i]).all() and np.isfinite(f[j]).all()):
            continue
        n += 1
        pct = 100 * np.abs(f[j] - f[i]) / f[i]
        z = np.abs(f[j] - f[i]) / np.hypot(s[i], s[j])
        for lv, (zt, floor) in LEVELS.items():
            counts[lv] += bool(np.any((z >= zt) & (pct >= floor)))
    return counts, n


def pairwise_alarms(reports: list[dict[str, Any]]) -> tuple[dict[str, int], int]:
    """Every healthy run judged against every other as its commissioning baseline
    (:func:`_judged`): the pairs flagged WARN-or-worse and ERROR, and the pairs judged."""
    k = range(len(reports))
    return _judged(reports, [(i, j) for i in k for j in k if i != j])


def disjoint_alarms(reports: list[dict[str, Any]]) -> dict[str, int]:
    """Independent judgments for a rate with confidence bounds: run 2i+1 against run 2i as its
    baseline (disjoint pairs, so no run enters twice): the pairs flagged per level and
    ``judged``."""
    counts, n = _judged(reports, [(i, i + 1) for i in range(0, len(reports) - 1, 2)])
    return {**counts, "judged": n}


def clopper_pearson(k: int, n: int, conf: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) two-sided ``conf`` interval of a rate k of n."""
    from scipy.stats import beta

    if n == 0:
        return (0.0, 1.0)
    a = (1 - conf) / 2
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a, k + 1, n - k))
    return lo, hi


def sigma_factor(n: int) -> list[float]:
    """The 90 % interval of the true sigma over a sample sigma of n seeds (chi-square)."""
    from scipy.stats import chi2

    if n < 2:
        return [math.nan, math.nan]
    return [math.sqrt((n - 1) / chi2.ppf(0.95, n - 1)), math.sqrt((n - 1) / chi2.ppf(0.05, n - 1))]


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
    ap.add_argument(
        "--budget-s", type=float, default=None, help="wall-time budget per configuration [s]"
    )
    ap.add_argument("--long-cracked", type=int, default=None, help="cracked seeds, 300 s")
    ap.add_argument("--methods", default="frf,output_only")
    ap.add_argument("--durations", default="60,300")
    ap.add_argument("--speeds", default="0,100", help="km/h")
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--plot", metavar="FILE.png")
    ap.add_argument(
        "--from-json",
        metavar="FILE",
        nargs="+",
        help="only print the tables (and --plot) of FILE (several: their configurations "
        "together, e.g. of runs split over processes; --json FILE writes them as one)",
    )
    ap.add_argument(
        "--false-alarm-pairs",
        type=int,
        metavar="N",
        help="only the real pipeline's false alarms: per configuration up to N disjoint pairs "
        "of healthy runs (seeds 20000 + 2i as commissioning, 20001 + 2i judged by replay "
        "against it, hysteresis and all); written as 'real_false_alarms' (--json)",
    )
    args = ap.parse_args()
    if args.false_alarm_pairs:
        return false_alarm_main(args)
    if args.from_json:
        parts = [json.loads(Path(f).read_text()) for f in args.from_json]
        fa = [c for d in parts for c in d.get("real_false_alarms", [])]
        parts = [d for d in parts if d.get("configs")]
        done = {**parts[0], "configs": [c for d in parts for c in d["configs"]],
                "wall_s": max(d.get("wall_s", 0.0) for d in parts)}  # fmt: skip
        for c in done["configs"]:
            for f in fa:
                if (f["method"], f["duration_s"], f["speed_kmh"]) == (
                    c["method"],
                    c["duration_s"],
                    c["speed_kmh"],
                ):
                    c["real_false_alarms"] = f
        done["configs"].sort(key=lambda c: (c["method"], c["duration_s"], c["speed_kmh"]))
        if args.json and len(parts) > 1:
            Path(args.json).write_text(json.dumps(done, indent=1) + "\n")
        if args.plot:
            plot(done, Path(args.plot))
        print(table_md(done))
        print()
        print(pod_md(done))
        print()
        print(checks_md(done))
        return 0
    true_hz = FiniteElementModel(WS, elements=ELEMENTS).natural_frequencies_hz[:2]
    # the model's shifts at the study's depths, interpolated in depth on the table's grid
    g = model_shifts()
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
                    # a time budget (--budget-s): the healthy runs get 55 % of it (at
                    # least 4 runs), the cracked runs the rest, in balanced rounds
                    t_stop = t0 + args.budget_s if args.budget_s else math.inf
                    healthy = []
                    for s in range(n_h):
                        if s >= 4 and time.time() > t0 + 0.55 * (t_stop - t0):
                            break
                        healthy.append(run_once(tmp, tag, method, dur, speed, s, None, None))
                    n_h = len(healthy)
                    st = stats(healthy, true_hz)
                    alarms, pairs = pairwise_alarms(healthy)
                    se, sr = np.array(st["sigma_emp_percent"]), np.array(st["sigma_rep_percent"])
                    curves = {k: {lv: pod(g[k], se, sr, lv).tolist() for lv in LEVELS} for k in g}
                    checks = []
                    n_c = (
                        args.cracked
                        if dur < 200 or args.long_cracked is None
                        else args.long_cracked
                    )
                    k_run = 0
                    targets = (0.5, 0.99) if dur < 200 else (0.5,)
                    plan = [(s, li, k, x, ti, target) for s in range(n_c)
                            for li, (k, x) in enumerate(LOCATIONS.items())
                            for ti, target in enumerate(targets)]  # fmt: skip
                    for s, li, k, x, ti, target in plan:
                        if time.time() > t_stop:
                            break
                        p = np.array(curves[k]["WARN"])
                        j = int(np.argmin(np.abs(p - target)))
                        d = float(DEPTHS[j])
                        # its own noise seed and its own commissioning run: healthy
                        # seed k_run mod n_h (round robin over the healthy runs)
                        seed = 10000 + 1000 * li + 100 * ti + s
                        b_seed = k_run % n_h
                        k_run += 1
                        base = tmp / f"{tag}_base{b_seed}.json"
                        if not base.exists():
                            base.write_text(json.dumps(healthy[b_seed]))
                        try:
                            r = run_once(tmp, f"{tag}_c{li}", method, dur, speed, seed,
                                         (x, d), base)  # fmt: skip
                        except Exception as err:  # recorded, not fatal
                            checks.append({"location": k, "depth": d, "error": str(err)})
                            continue
                        shift = np.array([m["shift_percent"] for m in r["modes"][:2]], float)
                        resid = (shift - g[k][j]) / (se * math.sqrt(2))
                        checks.append({
                            "location": k, "depth": d, "seed": seed,
                            "baseline_seed": b_seed,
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
                           "false_alarms_disjoint": disjoint_alarms(healthy),
                           "sigma_emp_factor_90": sigma_factor(n_h - st["failed"]),
                           "predicted_false_alarm": {lv: float(pod(np.zeros(2), se, sr, lv))
                                                     for lv in LEVELS},
                           "pod": curves, "checks": checks,
                           "cpu_s": round(time.time() - t0, 1)}  # fmt: skip
                    out["configs"].append(cfg)
                    print(summary_line(cfg), flush=True)
                    if args.json:  # after each configuration: a partial run keeps its results
                        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    out["wall_s"] = round(time.time() - t_all, 1)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1) + "\n")
    if args.plot:
        plot(out, Path(args.plot))
    print(table_md(out))
    print()
    print(pod_md(out))
    print()
    print(checks_md(out))
    return 0


def false_alarm_main(args: argparse.Namespace) -> int:
    """The real pipeline's verdicts on healthy runs: per configuration, disjoint pairs (a
    commissioning run and a judged run, each its own seed), the judged run replayed against
    the commissioning run's report.json as its baseline; under ``--budget-s`` per
    configuration."""
    res: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for method in args.methods.split(","):
            for dur in (float(v) for v in args.durations.split(",")):
                for vk in (float(v) for v in args.speeds.split(",")):
                    t0 = time.time()
                    tag = f"fa_{method}_{dur:g}_{vk:g}"
                    statuses: list[str] = []
                    refused: list[str] = []
                    for i in range(args.false_alarm_pairs):
                        if args.budget_s and time.time() > t0 + args.budget_s:
                            break
                        b = run_once(tmp, tag, method, dur, vk / 3.6, 20000 + 2 * i, None, None)
                        base = tmp / f"{tag}_b{i}.json"
                        base.write_text(json.dumps(b))
                        try:
                            r = run_once(tmp, tag, method, dur, vk / 3.6, 20001 + 2 * i, None,
                                         base)  # fmt: skip
                        except WheelsetMonitorError as err:
                            # a commissioning run in which a mode had no verdict is refused as
                            # a baseline (as a user's would be): counted, no verdict judged
                            refused.append(f"seed {20000 + 2 * i}: {err}")
                            continue
                        statuses.append(str(r["status"]))
                    n = len(statuses)
                    cfg = {"method": method, "duration_s": dur, "speed_kmh": vk, "judged": n,
                           "WARN": sum(v in ("WARN", "ERROR") for v in statuses),
                           "ERROR": sum(v == "ERROR" for v in statuses),
                           "statuses": statuses, "refused_baselines": refused,
                           "wall_s": round(time.time() - t0, 1)}  # fmt: skip
                    res.append(cfg)
                    print(f"{tag}: WARN+ {cfg['WARN']} / ERROR {cfg['ERROR']} of {n} "
                          f"(commissioning runs refused as baselines: {len(refused)})",
                          flush=True)  # fmt: skip
                    if args.json:
                        Path(args.json).write_text(
                            json.dumps({"configs": [], "real_false_alarms": res}, indent=1) + "\n"
                        )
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


def _fa_cell(c: dict[str, Any], lv: str) -> str:
    """False alarms of one level: all ordered pairs, then the disjoint (independent) pairs with
    their 95 % Clopper-Pearson interval, and the predicted rate."""
    dj = c.get("false_alarms_disjoint")
    cell = f"{c['false_alarms'][lv]} of {c['judged_healthy']}"
    if dj:
        lo, hi = clopper_pearson(int(dj[lv]), int(dj["judged"]))
        cell += f"; {dj[lv]} of {dj['judged']} [{lo:.2f}, {hi:.2f}]"
    return cell + f" ({c['predicted_false_alarm'][lv]:.0e})"


def _d90(c: dict[str, Any], g: dict[str, np.ndarray], level: str, loc: str) -> str:
    """The depth at 90 % POD, with its range from sigma_emp's 90 % interval."""
    se, sr = np.array(c["sigma_emp_percent"]), np.array(c["sigma_rep_percent"])
    vals = []
    for f in [1.0, *c.get("sigma_emp_factor_90", [])]:
        v = d_at(pod(g[loc], se * f, sr, level).tolist(), 0.9) if math.isfinite(f) else None
        vals.append("> 0.3" if v is None else f"{v:.2f}")
    return vals[0] + (f" ({vals[1]}-{vals[2]})" if len(vals) == 3 else "")


def model_shifts() -> dict[str, np.ndarray]:
    """The model's shifts [%] (depth, mode) at the study's locations and depths."""
    table = shift_table(WS)
    idx = {k: int(np.argmin(np.abs(table.positions_m - x))) for k, x in LOCATIONS.items()}
    return {k: np.stack([np.interp(DEPTHS, table.depths, table.shifts_percent[i, :, m])
                         for m in range(2)], axis=-1) for k, i in idx.items()}  # fmt: skip


def table_md(out: dict[str, Any]) -> str:
    """Per configuration: the measured statistics, the false alarms with their confidence
    bounds, the depth at 90 % POD (range: sigma_emp's 90 % interval), the cracked runs."""
    g = model_shifts()
    lines = [
        "| method | record | speed | seeds | sigma_emp mode_1 / mode_2 [%] (90 % range) | "
        "sigma_rep / sigma_emp | bias [%] | false WARN: pairs; disjoint [95 % CP] (predicted) | "
        "false ERROR: same | real pipeline, WARN+ / ERROR of disjoint pairs [95 % CP of WARN+] | "
        "a/D at 90 % WARN: wheel / gear / mid | a/D at 90 % ERROR | "
        "cracked flagged WARN+ [95 % CP] (expected) | shift residual rms [sigma] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in out["configs"]:
        se, sr, b = c["sigma_emp_percent"], c["sigma_rep_percent"], c["bias_percent"]
        rf = c.get("real_false_alarms")
        if rf:
            rl, rh = clopper_pearson(int(rf["WARN"]), int(rf["judged"]))
            real = f"{rf['WARN']} / {rf['ERROR']} of {rf['judged']} [{rl:.2f}, {rh:.2f}]"
        else:
            real = "-"
        fac = c.get("sigma_emp_factor_90")
        rng = f" (x{fac[0]:.2f}-{fac[1]:.2f})" if fac else ""
        warn = " / ".join(_d90(c, g, "WARN", k) for k in LOCATIONS)
        err = " / ".join(_d90(c, g, "ERROR", k) for k in LOCATIONS)
        done = [ch for ch in c["checks"] if "status" in ch]
        flagged = sum(ch["status"] in ("WARN", "ERROR") for ch in done)
        expected = sum(ch["p_warn"] for ch in done)
        lo, hi = clopper_pearson(flagged, len(done))
        res = [
            v for ch in done for v in ch["residual_sigma"] if v is not None and math.isfinite(v)
        ]
        rms = math.sqrt(sum(v * v for v in res) / len(res)) if res else math.nan
        lines.append(
            f"| {c['method']} | {c['duration_s']:g} s | {c['speed_kmh']:g} km/h | "
            f"{c['healthy_seeds']} + {len(done)} | {se[0]:.4f} / {se[1]:.4f}{rng} | "
            f"{sr[0] / se[0]:.2f} / {sr[1] / se[1]:.2f} | {b[0]:+.3f} / {b[1]:+.3f} | "
            f"{_fa_cell(c, 'WARN')} | {_fa_cell(c, 'ERROR')} | {real} | {warn} | {err} | "
            f"{flagged} of {len(done)} [{lo:.2f}, {hi:.2f}] ({expected:.1f}) | {rms:.2f} |"
        )
    return "\n".join(lines)


def checks_md(out: dict[str, Any]) -> str:
    """The measured POD: per configuration, location and depth the cracked runs (each its own
    seed and its own commissioning run) reaching WARN-or-worse and ERROR, with 95 %
    Clopper-Pearson intervals, against the predicted probabilities."""
    lines = [
        "| method, record, speed | location | a/D | runs | WARN+ measured [95 % CP] "
        "(predicted) | ERROR measured [95 % CP] (predicted) | diagnosis verdicts |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in out["configs"]:
        done = [ch for ch in c["checks"] if "status" in ch]
        keys = sorted({(ch["location"], ch["depth"]) for ch in done},
                      key=lambda t: (list(LOCATIONS).index(t[0]), t[1]))  # fmt: skip
        for loc, d in keys:
            grp = [ch for ch in done if ch["location"] == loc and ch["depth"] == d]
            n = len(grp)
            kw = sum(ch["status"] in ("WARN", "ERROR") for ch in grp)
            ke = sum(ch["status"] == "ERROR" for ch in grp)
            (wl, wh), (el, eh) = clopper_pearson(kw, n), clopper_pearson(ke, n)
            verdicts: dict[str, int] = {}
            for ch in grp:
                verdicts[str(ch.get("verdict"))] = verdicts.get(str(ch.get("verdict")), 0) + 1
            vtxt = ", ".join(f"{v} {m}" for v, m in sorted(verdicts.items()))
            lines.append(
                f"| {c['method']} {c['duration_s']:g} s {c['speed_kmh']:g} km/h | {loc} | "
                f"{d:g} | {n} | {kw}/{n} [{wl:.2f}, {wh:.2f}] ({grp[0]['p_warn']:.2f}) | "
                f"{ke}/{n} [{el:.2f}, {eh:.2f}] ({grp[0]['p_error']:.2f}) | {vtxt} |"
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
            # the measured POD (WARN+): the cracked runs at this location, 95 % CP bars
            done = [ch for ch in c["checks"] if "status" in ch and ch["location"] == loc]
            for d in sorted({ch["depth"] for ch in done}):
                grp = [ch for ch in done if ch["depth"] == d]
                k = sum(ch["status"] in ("WARN", "ERROR") for ch in grp)
                lo, hi = clopper_pearson(k, len(grp))
                fr = k / len(grp)
                ax.errorbar(d + 0.001 * (i - 3.5), fr, yerr=[[fr - lo], [hi - fr]], fmt="o",
                            ms=3, color=f"C{i}", capsize=2, lw=0.8)  # fmt: skip
        ax.set_title(f"{loc} (x = {LOCATIONS[loc]:.2f} m)")
        ax.set_xlabel("crack depth a/D")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("P(WARN) solid, P(ERROR) dotted; dots: runs")
    axes[0].legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
