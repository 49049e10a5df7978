"""Output-only runs judged on all their data: scatter against sigma over many seeds, against a
covariance-driven SSI on the same records, and the 1 % drop found.

    python bench/bench_oma_record.py [--seeds 20] [--lengths 60,150,300] [--speeds 0,100]
                                     [--drop-seeds 40] [--colour 1.0] [--first-seed 5000]

Simulated runs (model.simulate: the 4-DOF model, default forces with a density ~ (f / 50 Hz)^-P
(``--colour``), 20 dB sensor noise), per speed and seed:

- **ours, whole record**: the output-only estimate averaged linearly over the record (what a
  recorded run is judged on), fitted at each of ``--lengths`` (the same record's first T s);
- **ours, 60 s memory**: the exponential average of ``frf.memory_s`` 60 s at the end of the
  longest record (what the replay used before);
- **SSI-COV** (at rest): covariance-driven stochastic subspace identification (Peeters & De
  Roeck 1999; the method of koma-python's ``covssi``): output correlations to lag 2i (i = 200
  block rows), the block Toeplitz matrix's SVD, order 40, the pole nearest each mode with a
  damping ratio in (0, 20 %): the scatter over the seeds is the reference.

Printed per mode: bias, scatter (std over seeds), rms reported sigma, scatter / sigma (its 90 %
range for the number of seeds), and our scatter / SSI scatter. Then ``--drop-seeds`` runs of
the longest length with mode_1 1 % lower, each judged against a commissioning run (another
seed, same length, at rest) by the shift detector (default thresholds): the share of ERROR.
"""

from __future__ import annotations

import argparse
import math
import time
from typing import Any, Literal

import numpy as np
from scipy.stats import chi2 as chi2_dist

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.oma import OmaConfig, OutputOnlyTracker, OutputSpectrumEstimator
from wheelset_monitor.monitor.tracker import Baseline, ModePrior, ShiftDetector
from wheelset_monitor.monitor.whirl import ModelPairs

WS, MP = WheelsetParams(), ModelParams()
MODEL = build_model(WS, MP)
FN = MODEL.natural_frequencies_hz[:2]
PRIORS = [ModePrior(f"mode_{i + 1}", float(FN[i]), 0.02) for i in range(2)]
FS = 2000.0


def run_of(seed: int, vk: float, seconds: float, colour: float, scale: float = 1.0) -> Any:
    spec = SimulationSpec(
        seed=seed, speed_mps=kmh(vk), duration_s=seconds, mode_scale={1: scale} if scale != 1
        else {}, force_colour=(colour, colour),
    )  # fmt: skip
    return simulate(MODEL, spec, kinematics=False)


def ours(
    run: Any, vk: float, lengths: list[float], averaging: Literal["exponential", "linear"]
) -> list[list[Any]]:
    """The estimates of both modes after each of ``lengths`` seconds of ``run``."""
    cfg = OmaConfig(sample_rate_hz=FS, averaging=averaging, memory_s=60.0, wheel_radius_m=0.625)
    tracker = OutputOnlyTracker(PRIORS, cfg, pairs=ModelPairs(WS, MP, 2))
    est = OutputSpectrumEstimator(cfg)
    out: list[list[Any]] = []
    done = 0
    for length in lengths:
        n = round(length * FS)
        t, y = run.t[done:n], run.accelerations[done:n]
        if vk > 0:
            ts = t[::200]
            est.push_speed(ts, np.full(ts.size, kmh(vk)))
        est.push(t, y)
        done = n
        spec = est.estimate()
        assert spec is not None
        out.append(tracker.update(spec))
    return out


def ssi_cov(y: np.ndarray, fs: float, i: int = 200, order: int = 40) -> tuple[Any, Any]:
    """Poles (frequency [Hz], damping ratio) of covariance-driven SSI at one model order."""
    n, l_ = y.shape
    y = y - y.mean(axis=0)
    nfft = 1 << math.ceil(math.log2(2 * n))
    spec = np.fft.rfft(y, nfft, axis=0)
    # R_k[a, b] = E[y_a(t + k) y_b(t)], k = 0 .. 2i
    r = np.fft.irfft(spec[:, :, None] * spec.conj()[:, None, :], nfft, axis=0)[: 2 * i + 1]
    r /= n - np.arange(2 * i + 1)[:, None, None]
    t = np.empty((i * l_, i * l_))
    for p in range(i):
        for q in range(i):
            t[p * l_ : (p + 1) * l_, q * l_ : (q + 1) * l_] = r[i + p - q]
    u, s, _ = np.linalg.svd(t)
    obs = u[:, :order] * np.sqrt(s[:order])
    a = np.linalg.pinv(obs[:-l_]) @ obs[l_:]
    lam = np.linalg.eigvals(a)
    sc = np.log(lam.astype(complex)) * fs
    f = np.abs(sc) / (2 * np.pi)
    z = -sc.real / np.abs(sc)
    return f, z


def pick(f: np.ndarray, z: np.ndarray, target: float) -> float:
    ok = (z > 0) & (z < 0.2) & (np.abs(f - target) < 0.1 * target)
    if not ok.any():
        return math.nan
    cand = f[ok]
    return float(cand[np.argmin(np.abs(cand - target))])


def ratio_range(n: int) -> tuple[float, float]:
    return (
        math.sqrt(chi2_dist.ppf(0.05, n - 1) / (n - 1)),
        math.sqrt(chi2_dist.ppf(0.95, n - 1) / (n - 1)),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--lengths", default="60,150,300")
    ap.add_argument("--speeds", default="0,100", help="km/h")
    ap.add_argument("--drop-seeds", type=int, default=40)
    ap.add_argument(
        "--first-seed",
        type=int,
        default=5000,
        help="healthy runs' seeds: N, N+1, ... (tune on one set, report on another)",
    )
    ap.add_argument("--colour", type=float, default=1.0, help="force density exponent P")
    args = ap.parse_args()
    lengths = [float(x) for x in args.lengths.split(",")]
    longest = max(lengths)
    lo, hi = ratio_range(args.seeds)
    print(
        f"{args.seeds} seeds, 4-DOF model (truth {FN[0]:.3f} / {FN[1]:.3f} Hz), 20 dB, "
        f"force colour {args.colour:g}; 90 % range of a scatter/sigma ratio: {lo:.2f}-{hi:.2f}"
    )
    t0 = time.perf_counter()
    for vk in [float(v) for v in args.speeds.split(",")]:
        lin: list[list[list[Any]]] = []
        exp: list[list[Any]] = []
        ssi: list[list[float]] = []
        for s in range(args.seeds):
            run = run_of(args.first_seed + s, vk, longest, args.colour)
            lin.append(ours(run, vk, lengths, "linear"))
            exp.append(ours(run, vk, [longest], "exponential")[0])
            if vk == 0:
                f, z = ssi_cov(run.accelerations, FS)
                ssi.append([pick(f, z, float(FN[k])) for k in range(2)])
        print(f"\n{vk:g} km/h | mode | what | bias Hz | scatter Hz | rms sigma Hz | scatter/sigma "
              "| failed")  # fmt: skip
        ssi_sd = [math.nan, math.nan]
        if ssi:
            a = np.array(ssi)
            for k in range(2):
                ok = np.isfinite(a[:, k])
                ssi_sd[k] = float(np.std(a[ok, k], ddof=1))
                bias = np.mean(a[ok, k]) - FN[k]
                print(f"| | mode_{k + 1} | SSI-COV {longest:g} s | {bias:+.3f} | {ssi_sd[k]:.3f} "
                      f"| - | - | {int((~ok).sum())} |")  # fmt: skip
        for j, length in enumerate([*lengths, -1.0]):
            for k in range(2):
                ests = [r[j][k] for r in lin] if length > 0 else [r[k] for r in exp]
                fr = np.array([e.frequency_hz if e.ok else math.nan for e in ests])
                sg = np.array([e.sigma_hz if e.ok else math.nan for e in ests])
                ok = np.isfinite(fr)
                err = fr[ok] - FN[k]
                sd = float(np.std(err, ddof=1)) if ok.sum() > 1 else math.nan
                rs = float(np.sqrt(np.mean(sg[ok] ** 2))) if ok.any() else math.nan
                what = f"ours {length:g} s" if length > 0 else f"ours 60 s memory at {longest:g} s"
                vs = f" ({sd / ssi_sd[k]:.2f}x SSI)" if math.isfinite(ssi_sd[k]) and (
                    length == longest) else ""  # fmt: skip
                print(f"| | mode_{k + 1} | {what} | {np.mean(err):+.3f} | {sd:.3f}{vs} | "
                      f"{rs:.3f} | {sd / rs:.2f} | {int((~ok).sum())} |", flush=True)  # fmt: skip
    print(f"({time.perf_counter() - t0:.0f} s)")
    if args.drop_seeds <= 0:
        return
    com = ours(run_of(999, 0.0, longest, args.colour), 0.0, [longest], "linear")[0]
    base = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in com}
    for vk in [float(v) for v in args.speeds.split(",")]:
        levels = []
        for s in range(args.drop_seeds):
            e = ours(run_of(7000 + s, vk, longest, args.colour, 0.99), vk, [longest], "linear")
            m1 = e[-1][0]
            levels.append(ShiftDetector(base).update(m1).level if m1.ok else -1)
        lv = np.array(levels)
        print(f"1 % drop of mode_1 at {vk:g} km/h, {longest:g} s runs against commissioning at "
              f"rest ({base['mode_1'].frequency_hz:.3f} +- {base['mode_1'].sigma_hz:.3f} Hz): "
              f"ERROR {int((lv == 2).sum())} / {lv.size}, WARN {int((lv == 1).sum())}, OK "
              f"{int((lv == 0).sum())}, no fit {int((lv < 0).sum())}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
