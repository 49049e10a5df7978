"""Health over time: the issue's targets on simulated fleet histories, and the speed.

    python bench/bench_health.py                      # report seeds 400-419, both charts, speed
    python bench/bench_health.py --seeds 0-39 --no-ewma --set h_min=6   # tuning

Each seed is a year of two runs a day for 100 axles (wheelset_monitor.health.simulate: seasonal
temperature, FRF and output-only axles, outliers, STALE runs, gaps, growing cracks). Printed:
false INSPECT and WATCH per 100 healthy axle-years, the cracks with INSPECT at least 30 days
before their true shift reaches the 0.4 % floor, the days-to-error 90 % interval's coverage;
then the EWMA chart at the threshold that gives it the CUSUM's measured false WATCH rate on the
tuning seeds; then `health` (CSV read, assessment, health.parquet, advisories.json, report.html)
over 200,000 rows. The defaults were tuned on seeds 0-39; report on others (400-419).
"""

from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from wheelset_monitor.health import HealthConfig, assess
from wheelset_monitor.health.chart import ChartParams
from wheelset_monitor.health.simulate import Score, score, simulate_fleet, write_csv


def seeds_of(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b or a) + 1))
    return out


def measure(cfg: HealthConfig, seeds: list[int]) -> dict[str, Any]:
    tot: dict[str, Any] = {"years": 0.0, "fi": 0, "fw": 0, "early": 0, "leads": []}
    for k in ("ch", "cc", "ah", "ac", "bh", "bc"):
        tot[k] = 0
    for seed in seeds:
        series, truth = simulate_fleet(seed=seed)
        a = assess(series, cfg)
        sc: Score = score(truth, a.rows)
        tot["years"] += sc.healthy_axle_years
        tot["fi"] += sc.false_inspect
        tot["fw"] += sc.false_watch
        tot["early"] += sc.early_inspect
        tot["leads"].extend(sc.leads.tolist())
        tot["ch"] += sc.coverage_hits
        tot["cc"] += sc.coverage_cases
        tot["ah"] += sc.at_inspect_hits
        tot["ac"] += sc.at_inspect_cases
        tot["bh"] += sc.bounded_hits
        tot["bc"] += sc.bounded_cases
    leads = np.array(tot["leads"], dtype=float)
    tot["cracks"] = int(leads.size)
    tot["d30"] = int(np.count_nonzero(leads >= 30.0))
    tot["never"] = int(np.count_nonzero(~np.isfinite(leads)))
    tot["median_lead"] = float(np.nanmedian(leads)) if np.isfinite(leads).any() else math.nan
    return tot


def upper95(k: int, exposure: float) -> float:
    """One-sided 95 % upper bound of a Poisson rate (k events in ``exposure``)."""
    from scipy.stats import chi2

    return float(chi2.ppf(0.95, 2 * (k + 1)) / 2.0 / exposure)


def show(name: str, t: dict[str, Any]) -> None:
    y = t["years"]
    print(
        f"{name:<8} false INSPECT {t['fi']:3d} in {y:6.0f} healthy axle-years = "
        f"{100 * t['fi'] / y:.2f} per 100 (95 % upper {100 * upper95(t['fi'], y):.2f}); "
        f"false WATCH {t['fw'] / y:.3f}/axle-year; INSPECT before the crack began {t['early']}"
    )
    print(
        f"{'':<8} cracks INSPECT >= 30 days before the floor: {t['d30']}/{t['cracks']} = "
        f"{100 * t['d30'] / max(t['cracks'], 1):.1f} % (never before it: {t['never']}; median "
        f"lead {t['median_lead']:.0f} days)"
    )
    print(
        f"{'':<8} days-to-error 90 % interval holds the truth: {t['ch']}/{t['cc']} = "
        f"{100 * t['ch'] / max(t['cc'], 1):.1f} % (weekly from INSPECT); at INSPECT "
        f"{100 * t['ah'] / max(t['ac'], 1):.1f} % of {t['ac']}; bounded intervals "
        f"{100 * t['bh'] / max(t['bc'], 1):.1f} % of {t['bc']}"
    )


def speed(rows_target: int = 200_000) -> None:
    from wheelset_monitor.health.output import write_outputs
    from wheelset_monitor.health.table import read_csv

    n_axles = 140  # a year of two runs a day, two modes, less the gaps: about 200,000 rows
    series, _ = simulate_fleet(n_axles=n_axles, seed=7)
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / "history.csv"
        n = write_csv(csv, series)
        t0 = time.perf_counter()
        table = read_csv(csv)
        t1 = time.perf_counter()
        a = assess(table)
        t2 = time.perf_counter()
        write_outputs(a, Path(tmp) / "out", html=True)
        t3 = time.perf_counter()
        html_mb = (Path(tmp) / "out" / "report.html").stat().st_size / 1e6
    print(
        f"speed    {n} rows ({n_axles} axles): read CSV {t1 - t0:.2f} s, assess {t2 - t1:.2f} s, "
        f"write parquet + json + html ({html_mb:.1f} MB) {t3 - t2:.2f} s; total "
        f"{t3 - t0:.2f} s (target < 30 s)"
    )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="400-419", help="report seeds (default 400-419)")
    p.add_argument("--tune-seeds", default="0-9", help="seeds the EWMA threshold is set on")
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    p.add_argument("--no-ewma", action="store_true")
    p.add_argument("--no-speed", action="store_true")
    args = p.parse_args()
    cfg = HealthConfig()
    for item in args.set:
        key, _, value = item.partition("=")
        cfg = replace(cfg, **{key: type(getattr(cfg, key))(value)})
    seeds = seeds_of(args.seeds)
    print(f"seeds {args.seeds}: {len(seeds)} simulated years of 100 axles, 2 runs a day")
    t0 = time.perf_counter()
    show("CUSUM", measure(cfg, seeds))
    print(f"{'':<8} ({time.perf_counter() - t0:.1f} s)")
    if not args.no_ewma:
        # the EWMA at the least INSPECT threshold (in EWMA sigmas) with no more false INSPECT
        # than the CUSUM on the tuning seeds; WATCH at half of it
        tune = seeds_of(args.tune_seeds)
        budget = measure(cfg, tune)["fi"]
        best = None
        for c in (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0):
            ew = replace(cfg, chart=ChartParams(kind="ewma"), h_watch=0.5 * c, h_inspect=c)
            if measure(ew, tune)["fi"] <= budget:
                best = c
                break
        if best is None:
            print("EWMA: no threshold reached the CUSUM's false INSPECT count", file=sys.stderr)
        else:
            ew = replace(cfg, chart=ChartParams(kind="ewma"), h_watch=0.5 * best, h_inspect=best)
            print(
                f"EWMA (lambda 0.05; INSPECT at {best} EWMA sigmas above k, the least with no "
                f"more false INSPECT than the CUSUM's {budget} on seeds {args.tune_seeds})"
            )
            show("EWMA", measure(ew, seeds))
    if not args.no_speed:
        speed()
    return 0


if __name__ == "__main__":
    sys.exit(main())
