"""Output-only mode tracking (monitor.oma) beside the peers a user would otherwise use.

Same simulated runs for every method, in this one run: the paper's wheelset (2 elastic modes),
2 kHz, 20 dB sensor noise, dynamic forces 5 kN rms correlated 0.5 with coloured spectra
(density ~ f^-1 left, f^-1.5 right), ``--duration`` s each, ``--seeds`` seeds:

- ours: ``OutputSpectrumEstimator`` (linear averaging, 4 s Hann, 50 %) + ``OutputOnlyTracker``;
  bias and spread over the seeds, and the mean predicted sigma beside the spread;
- koma-python ``covssi`` (covariance-driven SSI, Hankel, ``i`` block rows, one model order):
  of the poles, the one nearest each mode's prior (within +/- 15 %);
- plain FDD: scipy.signal.csd (same segments) for the 2 x 2 output spectral matrix, first
  singular value, its largest peak line in the search band (no interpolation);
- FRF method (forces known): ``FrfEstimator`` + ``ResonanceTracker`` on the same runs.

Then the detection test of issue 11 (``--detect``): ``--healthy`` healthy and ``--shifted``
runs with mode_1 (and separately mode_2) 1 % lower, each judged by ``ShiftDetector`` (the
monitor's defaults: WARN 4.7 sigma / 0.2 %, ERROR 7 sigma / 0.4 %) against an output-only
commissioning estimate of its own (an independent run of ``--commissioning`` s).

Run: ``python bench/bench_oma.py`` (defaults: 20 seeds x 300 s, about 5 min on one core);
``python bench/bench_oma.py --detect`` adds the detection Monte Carlo (100 + 100 trials).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import math
import time

import numpy as np
from scipy.signal import csd

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.oma import OmaConfig, OutputOnlyTracker, OutputSpectrumEstimator
from wheelset_monitor.monitor.tracker import (
    Baseline,
    DetectorConfig,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
)

FS = 2000.0
MODEL = build_model(WheelsetParams(), ModelParams())
FN = MODEL.natural_frequencies_hz[:2]
PRIORS = [ModePrior("mode_1", float(FN[0])), ModePrior("mode_2", float(FN[1]))]
COLOUR = (1.0, 1.5)


def run_of(seed: int, duration: float, scale: dict[int, float] | None = None):  # type: ignore[no-untyped-def]
    spec = SimulationSpec(duration_s=duration, seed=seed, force_colour=COLOUR,
                          mode_scale=scale or {})  # fmt: skip
    return simulate(MODEL, spec, kinematics=False)


def ours(run, cfg: OmaConfig, tracker: OutputOnlyTracker):  # type: ignore[no-untyped-def]
    est = OutputSpectrumEstimator(cfg)
    est.push(run.t, run.accelerations)
    spec = est.estimate()
    return tracker.update(spec)


def koma_ssi(y: np.ndarray, i: int, order: int) -> list[tuple[float, float]]:
    from koma.oma import covssi

    with contextlib.redirect_stdout(io.StringIO()):
        lam, _phi, _orders = covssi(y, FS, i, [order], showinfo=False)
    lam = np.asarray(lam)
    out = []
    for p in PRIORS:
        wn = np.abs(lam)
        fn = wn / (2 * math.pi)
        zeta = -np.real(lam) / np.where(wn > 0, wn, 1.0)
        ok = (np.abs(fn - p.frequency_hz) < 0.15 * p.frequency_hz) & (zeta > 0) & (zeta < 0.2)
        if not ok.any():
            out.append((math.nan, math.nan))
            continue
        k = np.flatnonzero(ok)[np.argmin(np.abs(fn[ok] - p.frequency_hz))]
        out.append((float(fn[k]), float(zeta[k])))
    return out


def fdd_peak(y: np.ndarray) -> list[float]:
    n = round(4.0 * FS)
    f, g00 = csd(y[:, 0], y[:, 0], fs=FS, nperseg=n, window="hann")
    _, g01 = csd(y[:, 0], y[:, 1], fs=FS, nperseg=n, window="hann")
    _, g11 = csd(y[:, 1], y[:, 1], fs=FS, nperseg=n, window="hann")
    g = np.empty((f.size, 2, 2), dtype=complex)
    g[:, 0, 0], g[:, 0, 1], g[:, 1, 0], g[:, 1, 1] = g00, g01, np.conj(g01), g11
    s1 = np.linalg.svd(g, compute_uv=False)[:, 0]
    out = []
    for p in PRIORS:
        sel = np.flatnonzero(np.abs(f - p.frequency_hz) < 0.15 * p.frequency_hz)
        out.append(float(f[sel[np.argmax(s1[sel])]]))
    return out


def frf_method(run, tracker: ResonanceTracker, cfg: FrfConfig):  # type: ignore[no-untyped-def]
    est = FrfEstimator(cfg)
    est.push(run.t, run.forces, run.accelerations)
    return tracker.update(est.estimate())


def stats(name: str, f: np.ndarray, sig: np.ndarray | None, secs: float, k: int) -> str:
    ok = np.isfinite(f)
    bias = float(np.mean(f[ok]) - FN[k]) if ok.any() else math.nan
    sd = float(np.std(f[ok], ddof=1)) if ok.sum() > 1 else math.nan
    pred = f"{float(np.sqrt(np.mean(sig[ok] ** 2))):8.4f}" if sig is not None else "       -"
    return (f"  {name:28s} mode_{k + 1}: bias {bias:+8.4f} Hz  sd {sd:8.4f} Hz  predicted {pred}"
            f"  fits {int(ok.sum()):3d}/{f.size}  {secs * 1e3:8.1f} ms/run")  # fmt: skip


def compare(seeds: int, duration: float, ssi_i: int, ssi_order: int) -> None:
    cfg = OmaConfig(sample_rate_hz=FS, averaging="linear")
    tracker = OutputOnlyTracker(PRIORS, cfg)
    fcfg = FrfConfig(sample_rate_hz=FS, averaging="linear")
    ftracker = ResonanceTracker(PRIORS, window="hann", nperseg=fcfg.nperseg, sample_rate_hz=FS)
    res: dict[str, list] = {"ours": [], "koma": [], "fdd": [], "frf": []}
    cost = dict.fromkeys(res, 0.0)
    for s in range(seeds):
        run = run_of(1000 + s, duration)
        y = run.accelerations
        t0 = time.process_time()
        res["ours"].append([(e.frequency_hz, e.sigma_hz, e.damping_ratio) for e in
                            ours(run, cfg, tracker)])  # fmt: skip
        t1 = time.process_time()
        res["koma"].append([(f, math.nan, z) for f, z in koma_ssi(y, ssi_i, ssi_order)])
        t2 = time.process_time()
        res["fdd"].append([(f, math.nan, math.nan) for f in fdd_peak(y)])
        t3 = time.process_time()
        res["frf"].append([(e.frequency_hz, e.sigma_hz, e.damping_ratio) for e in
                           frf_method(run, ftracker, fcfg)])  # fmt: skip
        t4 = time.process_time()
        for key, dt in zip(res, (t1 - t0, t2 - t1, t3 - t2, t4 - t3), strict=True):
            cost[key] += dt / seeds
    print(f"{seeds} seeds x {duration:g} s at {FS:g} Hz, 20 dB, forces coloured {COLOUR}, "
          f"correlation 0.5; truth {FN[0]:.4f}, {FN[1]:.4f} Hz")  # fmt: skip
    labels = {
        "ours": "output-only (ours)",
        "koma": f"koma covssi i={ssi_i} order={ssi_order}",
        "fdd": "FDD peak (scipy csd + SVD)",
        "frf": "FRF method (forces known)",
    }
    for key, label in labels.items():
        arr = np.array(res[key], dtype=float)
        for k in range(2):
            sig = arr[:, k, 1] if key in ("ours", "frf") else None
            print(stats(label, arr[:, k, 0], sig, cost[key], k))
        if key in ("ours", "koma", "frf"):
            z = arr[:, 0, 2]
            zz = z[np.isfinite(z)]
            if zz.size > 1:
                zb, zs = np.mean(zz) - 0.02, np.std(zz, ddof=1)
                print(f"  {'':28s} zeta_1 bias {zb:+.5f} sd {zs:.5f}")
    ratio = cost["koma"] / cost["ours"]
    fdd = cost["fdd"] / cost["ours"]
    print(f"  cost: koma covssi / ours = {ratio:.2f}, FDD / ours = {fdd:.2f}"
          f", FRF / ours = {cost['frf'] / cost['ours']:.2f}; ours "
          f"{duration / cost['ours']:.0f}x real time")  # fmt: skip


def detect(healthy: int, shifted: int, duration: float, commissioning: float) -> None:
    cfg = OmaConfig(sample_rate_hz=FS, averaging="linear")
    tracker = OutputOnlyTracker(PRIORS, cfg)
    levels: dict[str, list[int]] = {"healthy": [], "mode_1 -1 %": [], "mode_2 -1 %": []}
    sig: dict[str, list[float]] = {"mode_1": [], "mode_2": []}
    trials = [("healthy", None)] * healthy + [("mode_1 -1 %", 1)] * shifted
    trials += [("mode_2 -1 %", 2)] * shifted
    print(f"detection: {duration:g} s runs against output-only commissioning runs of "
          f"{commissioning:g} s (WARN 4.7 sigma / 0.2 %, ERROR 7 sigma / 0.4 %)",
          flush=True)  # fmt: skip
    for n, (kind, mode) in enumerate(trials):
        base_run = run_of(20000 + 2 * n, commissioning)
        base = ours(base_run, cfg, tracker)
        bl = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in base}
        det = ShiftDetector(bl, DetectorConfig())
        run = run_of(20001 + 2 * n, duration, {mode: 0.99} if mode else None)
        est = ours(run, cfg, tracker)
        worst = max(det.update(e).level if e.ok else 3 for e in est)
        levels[kind].append(worst)
        done = n + 1 == len(trials) or trials[n + 1][0] != kind
        if done:  # each kind's line as soon as it is complete (the run is long)
            a = np.array(levels[kind])
            print(f"  {kind:12s} {a.size:4d} trials: OK {np.sum(a == 0):4d}  WARN "
                  f"{np.sum(a == 1):4d}  ERROR {np.sum(a == 2):4d}  no fit {np.sum(a == 3):3d}",
                  flush=True)  # fmt: skip
        if kind == "healthy":
            for e in est:
                sig[e.name].append(e.sigma_hz)
    for name, s in sig.items():
        if s:
            sm = float(np.sqrt(np.mean(np.square(s))))
            print(f"  {name}: sigma {sm:.4f} Hz in {duration:g} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--duration", type=float, default=300.0)
    ap.add_argument("--ssi-i", type=int, default=200, help="koma covssi block rows (200)")
    ap.add_argument("--ssi-order", type=int, default=40, help="koma covssi model order (40)")
    ap.add_argument("--detect", action="store_true", help="the detection Monte Carlo")
    ap.add_argument("--healthy", type=int, default=100)
    ap.add_argument("--shifted", type=int, default=100)
    ap.add_argument("--commissioning", type=float, default=300.0, metavar="S")
    ap.add_argument("--no-compare", action="store_true")
    args = ap.parse_args()
    if not args.no_compare:
        compare(args.seeds, args.duration, args.ssi_i, args.ssi_order)
    if args.detect:
        detect(args.healthy, args.shifted, args.duration, args.commissioning)


if __name__ == "__main__":
    main()
