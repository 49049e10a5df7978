"""Whirl-pair tracking at speed, many seeds: bias, scatter against the reported sigma, verdicts.

For the FRF method (monitor.whirl) and the output-only method (monitor.oma with the model's
pairs) on simulated runs of the turning wheelset (model.simulate at speed: the 4-DOF model,
default forces, 20 dB), per speed: the at-rest equivalent's bias and scatter over the seeds,
the root-mean-square reported sigma, their ratio (with its 90 % range from the number of
seeds), how the pair was fitted (pair / broadened), failed fits. With ``--detect``: every
healthy run at each speed judged against a commissioning run (another seed) at every other
speed (WARN/ERROR counted), and a 1 % drop of mode_1 at each speed against the commissioning
run at the first speed (levels: 2 = ERROR). The numbers are in docs/rotation.md.

    python bench/bench_whirl_sigma.py --method frf --seeds 40
    python bench/bench_whirl_sigma.py --method oma --seeds 40 --duration 60
    python bench/bench_whirl_sigma.py --method oma --seeds 10 --duration 300 --detect
    python bench/bench_whirl_sigma.py --method frf --cost --seeds 3 --speeds 0,60,120
    python bench/bench_whirl_sigma.py --method frf --seeds 40 --detect --update-s 2

``--cost``: the CPU time of one tracker update (both modes) on the same estimates, at speed
against at rest (speed 0 in ``--speeds``), and at speed the fast pair fits against the
reference fits (the former code path, ``reference=True``), with the largest difference of
the estimates in units of their sigma.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import chi2 as chi2_dist

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.oma import (
    OmaConfig,
    OutputOnlyTracker,
    OutputSpectrumEstimator,
    fit_output_mode,
)
from wheelset_monitor.monitor.pairs import ModelPairs
from wheelset_monitor.monitor.tracker import (
    Baseline,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
)
from wheelset_monitor.monitor.whirl import WhirlTracker, fit_whirl_pair

# The reference whirl-pair fit lives with the tests that check the fast one against it.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test" / "unit" / "monitor"))
from whirl_reference import fit_pair_reference

WS, MP = WheelsetParams(), ModelParams()
MODEL = build_model(WS, MP)
FN = MODEL.natural_frequencies_hz[:2]
PRIORS = [ModePrior(f"mode_{i + 1}", float(FN[i]), 0.02) for i in range(2)]


def _push_speed(o: OutputSpectrumEstimator, t: Any, vk: float) -> None:
    """The vehicle's speed at 10 Hz over the data ``t`` about to be pushed: with the data, as a
    replay reads them (the estimator keeps about 120 s of speed ahead of its data, so a run's
    whole speed pushed first would leave a 300 s run's first half without one)."""
    if vk > 0:
        ts = t[::200]
        o.push_speed(ts, np.full(ts.size, kmh(vk)))


class Method:
    """One method's estimates of one simulated run: fitted once at its end, or with
    ``update_s`` > 0 at every ``update_s`` of data as the pipelines fit (each update's
    estimates the tracker's previous ones: a pair tracked from the start that won,
    docs/rotation.md), the last update's estimates returned."""

    def __init__(self, name: str, duration_s: float, update_s: float = 0.0) -> None:
        self.name = name
        self.duration_s = duration_s
        self.update_s = update_s
        if name == "frf":
            self.cfg = FrfConfig(2000.0, averaging="linear")
            tr = ResonanceTracker(PRIORS, nperseg=self.cfg.nperseg, sample_rate_hz=2000.0)
            self.whirl = WhirlTracker(tr, WS, MP)
        else:
            self.ocfg = OmaConfig(sample_rate_hz=2000.0, averaging="linear", wheel_radius_m=0.625)
            self.oma = OutputOnlyTracker(PRIORS, self.ocfg, pairs=ModelPairs(WS, MP, 2))

    def estimate(
        self,
        vk: float,
        seed: int,
        scale: dict[int, float] | None = None,
        duration_s: float | None = None,
    ) -> list[Any]:
        dur = duration_s if duration_s is not None else self.duration_s
        spec = SimulationSpec(seed=seed, speed_mps=kmh(vk), mode_scale=scale or {}, duration_s=dur)
        run = simulate(MODEL, spec, kinematics=False)
        if self.update_s > 0:
            return self.updates(run, vk)
        return self.fit(self.spectrum(run, vk), vk)

    def updates(self, run: Any, vk: float) -> list[Any]:
        """The estimates of the last of the updates every ``update_s`` of ``run``, each
        tracked from the one before (as the pipelines track: the tracker's ``previous``)."""
        step = round(self.update_s * 2000.0)
        out: list[Any] = []
        if self.name == "frf":
            tr = self.whirl.tracker
            tr.previous = {}
            self.whirl._won.clear()
            est = FrfEstimator(self.cfg)
            for i in range(0, run.t.size, step):
                s = slice(i, i + step)
                est.push(run.t[s], run.forces[s], run.accelerations[s])
                e = est.estimate()
                if e is None or e.n_averages < tr.config.min_averages:
                    continue
                out = self.whirl.update(e, kmh(vk) if vk > 0 else None)
                tr.previous = {x.name: x for x in out}
            return out
        o = OutputSpectrumEstimator(self.ocfg)
        self.oma.previous = {}
        self.oma._quick.clear()
        for i in range(0, run.t.size, step):
            _push_speed(o, run.t[i : i + step], vk)
            o.push(run.t[i : i + step], run.accelerations[i : i + step])
            if i + step >= run.t.size:
                o.flush()
            spec = o.estimate()
            if spec is None or spec.n_averages < self.oma.config.min_averages:
                continue
            out = self.oma.update(spec)
            self.oma.previous = {x.name: x for x in out}
        return out

    def spectrum(self, run: Any, vk: float) -> Any:
        """The method's estimate (FRF or output spectrum) of a simulated run."""
        if self.name == "frf":
            est = FrfEstimator(self.cfg)
            est.push(run.t, run.forces, run.accelerations)
            e = est.estimate()
            assert e is not None
            return e
        o = OutputSpectrumEstimator(self.ocfg)
        for i in range(0, run.t.size, 4000):
            _push_speed(o, run.t[i : i + 4000], vk)
            o.push(run.t[i : i + 4000], run.accelerations[i : i + 4000])
        o.flush()
        spec_o = o.estimate()
        assert spec_o is not None
        return spec_o

    def fit(self, spec: Any, vk: float, reference: bool = False) -> list[Any]:
        """Both modes' estimates of the method's tracker; ``reference``: the pair fits by the
        former code path."""
        if self.name == "frf":
            if not reference or vk <= 0:
                return self.whirl.update(spec, kmh(vk) if vk > 0 else None)
            t = self.whirl.tracker
            return [
                fit_whirl_pair(spec, p, pair, t.config, t.window_factor, False, t.kernel,
                               band_fit=fit_pair_reference)
                for p, pair in zip(t.priors, self.whirl.pairs(kmh(vk)), strict=True)
            ]  # fmt: skip
        if not reference or vk <= 0:
            return self.oma.update(spec)
        o = self.oma
        assert o.pairs is not None
        return [
            fit_output_mode(spec, p, o.config, o.oma, o.window_factor, o.kernel, pair,
                            reference=True)
            for p, pair in zip(o.priors, o.pairs(spec.speed_mps), strict=True)
        ]  # fmt: skip


def cost(m: Method, speeds: list[float], seeds: int) -> None:
    """``--cost`` (module docstring)."""
    print(
        f"method {m.name}: CPU s per tracker update (both modes), {seeds} seeds x "
        f"{m.duration_s:g} s; fast and reference (former) pair fits on the same estimates"
    )
    print(
        "speed | fast [s] | reference [s] | reference / fast | fast / at rest | "
        "max |difference| / sigma"
    )
    rest = math.nan
    for vk in speeds:
        t_fast = t_ref = 0.0
        worst = 0.0
        for s in range(seeds):
            run = simulate(
                MODEL,
                SimulationSpec(seed=500 + s, speed_mps=kmh(vk), duration_s=m.duration_s),
                kinematics=False,
            )
            spec = m.spectrum(run, vk)
            if vk > 0:  # the model's pairs at this speed, computed once, outside the timing
                if m.name == "frf":
                    m.whirl.pairs(kmh(vk))
                else:
                    assert m.oma.pairs is not None
                    m.oma.pairs(spec.speed_mps)
            c0 = time.process_time()
            fast = m.fit(spec, vk)
            c1 = time.process_time()
            ref = m.fit(spec, vk, reference=True) if vk > 0 else fast
            c2 = time.process_time()
            t_fast += c1 - c0
            t_ref += c2 - c1 if vk > 0 else c1 - c0
            for a, b in zip(ref, fast, strict=True):
                if a.ok and b.ok:
                    keys = ("frequency_hz", "sigma_hz", "backward_hz", "forward_hz")
                    d = max(abs(getattr(a, k, 0.0) - getattr(b, k, 0.0)) for k in keys)
                    worst = max(worst, d / a.sigma_hz)
                elif a.ok != b.ok:
                    worst = math.inf
        t_fast, t_ref = t_fast / seeds, t_ref / seeds
        if vk == 0:
            rest = t_fast
        print(f"{vk:4.0f} km/h | {t_fast:.3f} | {t_ref:.3f} | {t_ref / t_fast:4.1f} | "
              f"{t_fast / rest:4.1f} | {worst:.1e}", flush=True)  # fmt: skip


def _ratio_range(n: int) -> tuple[float, float]:
    """90 % range of sd_hat / sd for n Gaussian samples."""
    lo = math.sqrt(chi2_dist.ppf(0.05, n - 1) / (n - 1))
    hi = math.sqrt(chi2_dist.ppf(0.95, n - 1) / (n - 1))
    return lo, hi


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", choices=("frf", "oma"), default="frf")
    ap.add_argument("--seeds", type=int, default=40)
    ap.add_argument("--duration", type=float, default=60.0, help="run length [s]")
    ap.add_argument("--speeds", default="0,20,30,40,50,60,80,100,120,140,160", help="km/h")
    ap.add_argument("--detect", action="store_true", help="cross-speed verdicts, 1 %% drop")
    ap.add_argument("--drop-seeds", type=int, default=3, help="seeds of the 1 %% drop (--detect)")
    ap.add_argument("--cost", action="store_true", help="CPU time per update (docstring)")
    ap.add_argument(
        "--commission", type=float, default=0.0, help="commissioning run length [s] (--duration)"
    )
    ap.add_argument(
        "--update-s",
        type=float,
        default=0.0,
        help="fit at every UPDATE_S s of data, each tracked from the one before (the pipelines' "
        "way; default 0: once, at the end)",
    )
    args = ap.parse_args()
    speeds = [float(v) for v in args.speeds.split(",")]
    m = Method(args.method, args.duration, args.update_s)
    if args.cost:
        cost(m, speeds, args.seeds)
        return
    lo, hi = _ratio_range(args.seeds)
    print(
        f"method {args.method}: {args.seeds} seeds x {args.duration:g} s, 20 dB, 4-DOF model "
        f"(truth {FN[0]:.3f} / {FN[1]:.3f} Hz); ratio = scatter / rms sigma (90 % range of a "
        f"{args.seeds}-seed ratio: {lo:.2f}-{hi:.2f})"
    )
    print("speed | mode: bias scatter sigma ratio fit failed")
    results: dict[float, list[list[Any]]] = {}
    t0 = time.perf_counter()
    for vk in speeds:
        rows, kinds, runs = [], [], []
        for s in range(args.seeds):
            ests = m.estimate(vk, 10_000 * int(vk) + s)
            runs.append(ests)
            rows.append([[e.frequency_hz if e.ok else math.nan, e.sigma_hz] for e in ests])
            kinds.append([getattr(e, "resolved", None) for e in ests])
        a = np.array(rows, dtype=float)
        results[vk] = runs
        cells = []
        for k in range(2):
            ok = np.isfinite(a[:, k, 0])
            err = a[ok, k, 0] - FN[k]
            sig = float(np.sqrt(np.mean(a[ok, k, 1] ** 2)))
            sd = float(np.std(err, ddof=1))
            kk = {x[k] for x in kinds}
            fit = "rest" if kk == {None} else "/".join(
                sorted("pair" if x else "broad" for x in kk if x is not None)
            )  # fmt: skip
            cells.append(
                f"mode_{k + 1}: {np.mean(err):+.3f} {sd:.3f} {sig:.3f} {sd / sig:4.2f} "
                f"{fit:>5} {int((~ok).sum())}"
            )
        print(f"{vk:4.0f} km/h | " + " | ".join(cells), flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")
    if not args.detect:
        return
    com_s = args.commission or args.duration
    print(f"commissioning runs of {com_s:g} s (seed 999), checks of {args.duration:g} s")
    flagged = checked = held = 0
    for vc in speeds:
        com = m.estimate(vc, 999, duration_s=com_s)
        base = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in com}
        for vk in speeds:
            if vk == vc:
                continue
            for ests in results[vk]:
                det = ShiftDetector(base)  # the method's own estimates (coherence gate too)
                for e in ests:
                    if not e.ok:
                        continue
                    checked += 1
                    v = det.update(e)
                    flagged += v.level > 0
                    held += not v.verdict
    print(
        f"healthy runs vs commissioning at another speed: {flagged} WARN/ERROR of {checked} "
        f"({held} without a verdict)"
    )
    com = m.estimate(speeds[0], 999, duration_s=com_s)
    base = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in com}
    print(
        f"1 % drop of mode_1 ({args.drop_seeds} seeds) against commissioning at "
        f"{speeds[0]:g} km/h: per speed, the levels (2 = ERROR, -1 no fit), the count of "
        "each and the z of each run"
    )
    for vk in speeds:
        levels, zs = [], []
        for s in range(args.drop_seeds):
            e = m.estimate(vk, 77 + s, {1: 0.99})[0]
            v = ShiftDetector(base).update(e) if e.ok else None
            levels.append(v.level if v is not None else -1)
            zs.append(v.z if v is not None else math.nan)
        counts = ", ".join(f"{n} {k}" for k, n in (("ERROR", levels.count(2)),
                                                  ("WARN", levels.count(1)),
                                                  ("OK", levels.count(0))))  # fmt: skip
        print(f"{vk:4.0f} km/h | {counts} | z " + " ".join(f"{z:.1f}" for z in zs), flush=True)


if __name__ == "__main__":
    main()
