"""Cost of FRF estimation and resonance tracking per second of data, beside reference libraries.

The same 60 s of simulated data (4 channels: Q1, Q2, a_left, a_right; 20 dB; forces correlated
0.5) at 2 kHz and at 10 kHz, measured side by side in this run:

- ours, streaming: ``FrfEstimator`` fed 1 s blocks (exponential averaging), and the whole
  ``FrfMonitorPipeline`` (estimator + both mode fits after every completed 2 s hop, the
  default ``monitor.update_period_s`` 1 s; and with fits every 10 s of data);
- ours, offline: linear averaging of the whole array + one fit of both modes;
- peer, batch: scipy.signal.csd for the 2 x 2 H1 (Gxx, Gyx; same segments, window, detrend),
  then sdypy-EMA's LSCF poles picked nearest the priors (sdypy-EMA ``Model.get_poles`` +
  ``select_closest_poles``);
- peer, online: pyFRF ``FRF.add_data`` per segment (MIMO H1, Hann, linear averaging; pyFRF
  has no overlap in add_data, so it sees half as many segments).

Prints a table: seconds of CPU per second of data, the real-time factor (RTF = data seconds per
CPU second) and the cost relative to ours offline (the same estimate as the batch peers), then
the mode estimates against the simulated truth: one run at each rate, and bias / spread over
10 seeds at 2 kHz for our fit and for LSCF on the same FRFs.

Run: ``python bench/bench_frf.py`` (about 20-60 s).
"""

from __future__ import annotations

import contextlib
import io
import os
import time
import warnings
from collections.abc import Callable
from typing import Any

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
from scipy.signal import csd

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.pipeline import FrfMonitorParams, FrfMonitorPipeline
from wheelset_monitor.monitor.tracker import ModePrior, ResonanceTracker

DURATION = 60.0
#: A reporting cadence on data time (monitor.update_period_s) for the third pipeline row.
REPORT_PERIOD_S = 10.0
SEGMENT_S = 4.0
MODEL = AssumedModesModel(WheelsetParams())
FN = MODEL.natural_frequencies_hz[:2]
MODES = ("mode_1", "mode_2")


def best_of(fn: Callable[[], Any], repeat: int = 3) -> tuple[float, Any]:
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def ours_streaming(
    run: Any, fs: float
) -> tuple[float, float, float, list[tuple[float, float]], dict[str, str]]:
    """(estimator-only cost, full pipeline cost, pipeline cost with a fit every
    REPORT_PERIOD_S of data) [CPU s] for the whole run in 1 s blocks, the pipeline's last
    estimates and its input values (how the fits started)."""
    n = round(fs)

    def estimator() -> None:
        est = FrfEstimator(FrfConfig(fs, segment_s=SEGMENT_S))
        for i in range(0, run.t.size, n):
            s = slice(i, i + n)
            est.push(run.t[s], run.forces[s], run.accelerations[s])

    flat = {"sample_rate_hz": fs, "frf.segment_s": SEGMENT_S, "monitor.baseline_hz": list(FN)}
    params = FrfMonitorParams.from_flat(flat)
    slow = FrfMonitorParams.from_flat(flat | {"monitor.update_period_s": REPORT_PERIOD_S})

    def pipeline(p: FrfMonitorParams = params) -> FrfMonitorPipeline:
        pipe = FrfMonitorPipeline(p)
        for i in range(0, run.t.size, n):
            s = slice(i, i + n)
            pipe.push(run.t[s], run.forces[s], run.accelerations[s])
        return pipe

    t_est, _ = best_of(estimator)
    t_pipe, pipe = best_of(pipeline)
    t_slow, _ = best_of(lambda: pipeline(slow))
    est = [(e.frequency_hz, e.sigma_hz) for e in pipe.estimates]
    return t_est, t_pipe, t_slow, est, pipe.input_values()


def ours_offline(run: Any, fs: float) -> tuple[float, list[tuple[float, float]]]:
    cfg = FrfConfig(fs, segment_s=SEGMENT_S, averaging="linear")
    tracker = ResonanceTracker(
        [ModePrior("mode_1", float(FN[0])), ModePrior("mode_2", float(FN[1]))],
        nperseg=cfg.nperseg,
        sample_rate_hz=fs,
    )

    def go() -> list[tuple[float, float]]:
        est = FrfEstimator(cfg)
        est.push(run.t, run.forces, run.accelerations)
        e = est.estimate()
        assert e is not None
        return [(m.frequency_hz, m.sigma_hz) for m in tracker.update(e)]

    return best_of(go)


def scipy_h1(run: Any, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """2 x 2 H1 = Gyx Gxx^-1 from scipy.signal.csd (same segments as ours): (f, H (nf, 2, 2))."""
    nper = round(SEGMENT_S * fs)
    kw = {"fs": fs, "nperseg": nper, "noverlap": nper // 2, "window": "hann", "detrend": "linear"}
    q, a = run.forces, run.accelerations
    f, g11 = csd(q[:, 0], q[:, 0], **kw)
    _, g22 = csd(q[:, 1], q[:, 1], **kw)
    _, g21 = csd(q[:, 0], q[:, 1], **kw)  # E[X2 X1^*]
    gxx = np.empty((f.size, 2, 2), complex)
    gxx[:, 0, 0], gxx[:, 1, 1], gxx[:, 1, 0], gxx[:, 0, 1] = g11, g22, g21, np.conj(g21)
    gyx = np.empty_like(gxx)
    for i in range(2):
        for j in range(2):
            gyx[:, i, j] = csd(q[:, j], a[:, i], **kw)[1]
    keep = (f >= 1.0) & (f <= 500.0)
    return f[keep], gyx[keep] @ np.linalg.inv(gxx[keep])


def ema_fit(f: np.ndarray, h: np.ndarray) -> list[float]:
    """sdypy-EMA LSCF on the four accelerance paths, 60-230 Hz, poles nearest the priors."""
    import sdypy.EMA as EMA  # type: ignore[import-untyped]

    frf = h.reshape(f.size, 4).T  # (n_paths, nf)
    model = EMA.Model(
        frf=frf, freq=f, lower=60.0, upper=230.0, pol_order_high=30, frf_form="accelerance"
    )
    with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
        warnings.simplefilter("ignore")
        model.get_poles(method="lscf", show_progress=False)
        model.select_closest_poles(list(FN), f_window=10)
    return [float(x) for x in model.nat_freq]


def peer_batch(run: Any, fs: float) -> tuple[float, float, list[float]]:
    t_csd, (f, h) = best_of(lambda: scipy_h1(run, fs))
    t_fit, fits = best_of(lambda: ema_fit(f, h), repeat=2)
    return t_csd, t_fit, fits


def peer_pyfrf(run: Any, fs: float) -> float:
    import pyFRF  # type: ignore[import-untyped]

    nper = round(SEGMENT_S * fs)

    def go() -> np.ndarray:
        frf = None
        for i in range(0, run.t.size - nper + 1, nper):
            exc = run.forces[i : i + nper].T[None, :, :]
            resp = run.accelerations[i : i + nper].T[None, :, :]
            exc = exc - exc.mean(axis=2, keepdims=True)
            if frf is None:
                frf = pyFRF.FRF(int(fs), exc=exc, resp=resp, exc_type="f", resp_type="a",
                                window="hann", weighting="linear")  # fmt: skip
            else:
                frf.add_data(exc, resp)
        assert frf is not None
        return np.asarray(frf.get_FRF(form="accelerance"))

    t, _ = best_of(go, repeat=2)
    return t


def seeds_table(n: int = 10) -> None:
    """Bias and spread [Hz] of ours (offline) and LSCF (scipy H1) over n seeds at 2 kHz, 20 dB."""
    ours, lscf = [], []
    for seed in range(100, 100 + n):
        run = simulate(MODEL, SimulationSpec(seed=seed), kinematics=False)
        ours.append([f for f, _ in ours_offline(run, 2000.0)[1]])
        f, h = scipy_h1(run, 2000.0)
        try:
            lscf.append(ema_fit(f, h))
        except ImportError:
            lscf.append([float("nan")] * 2)
    print(f"\nAccuracy over {n} seeds, 2 kHz, 20 dB, 60 s: bias / spread [Hz]")
    for name, vals in (("ours: VarPro NLS on H1", ours), ("sdypy-EMA LSCF on H1", lscf)):
        v = np.array(vals)
        text = "   ".join(
            f"{m}: {b:+.4f} / {sd:.4f}"
            for m, b, sd in zip(
                ("mode_1", "mode_2"), v.mean(0) - FN, v.std(0, ddof=1), strict=True
            )
        )
        print(f"  {name:<26} {text}")


def main() -> None:
    rows = []
    accuracy = []
    starts: dict[float, tuple[str, str]] = {}
    for fs in (2000.0, 10000.0):
        band = (5.0, 400.0)
        spec = SimulationSpec(duration_s=DURATION, sample_rate_hz=fs, force_band_hz=band, seed=1)
        run = simulate(MODEL, spec, kinematics=False)
        t_est, t_pipe, t_slow, live, inputs = ours_streaming(run, fs)
        starts[fs] = (inputs["fits_warm"], inputs["fits_from_peak"])
        t_off, off = ours_offline(run, fs)
        try:
            t_csd, t_ema, ema = peer_batch(run, fs)
        except ImportError as err:  # pip install -r requirements-bench.txt
            print(f"sdypy-EMA not installed ({err}): LSCF row left out")
            t_csd, _ = best_of(lambda r=run, f=fs: scipy_h1(r, f))
            t_ema, ema = float("nan"), [float("nan")] * 2
        try:
            t_pyfrf = peer_pyfrf(run, fs)
        except Exception as err:  # a missing or failing peer must not hide our numbers
            print(f"pyFRF unavailable at {fs:g} Hz: {err!r}")
            t_pyfrf = float("nan")
        per = {
            "ours: streaming estimator (1 s blocks)": t_est,
            "ours: streaming pipeline (estimator + fits per hop)": t_pipe,
            f"ours: streaming pipeline, fits every {REPORT_PERIOD_S:g} s of data": t_slow,
            "ours: offline linear average + 1 fit": t_off,
            "scipy.signal.csd 2x2 H1 (batch)": t_csd,
            "scipy csd + sdypy-EMA LSCF (batch)": t_csd + t_ema,
            "pyFRF add_data MIMO H1 (online)": t_pyfrf,
        }
        for name, t in per.items():
            rows.append((fs, name, t / DURATION, DURATION / t, t / t_off))
        accuracy.append((fs, "ours streaming (exp. 60 s)", [x[0] for x in live]))
        accuracy.append((fs, "ours offline (linear)", [x[0] for x in off]))
        accuracy.append((fs, "sdypy-EMA LSCF on scipy H1", ema))
    print(f"\nCost per second of data, 4 channels, {DURATION:g} s simulated (CPU time, best of 3)")
    print(f"{'rate':>7}  {'method':<52} {'CPU s / s':>10} {'RTF':>9} {'x offline':>10}")
    for fs, name, per_s, rtf, ratio in rows:
        print(f"{fs:7.0f}  {name:<52} {per_s:10.5f} {rtf:9.0f} {ratio:10.2f}")
    for fs, (warm, peak) in starts.items():
        print(f"{fs:7.0f}  pipeline mode fits started warm / from the peak: {warm} / {peak}")
    seeds_table()
    print(f"\nEstimates [Hz] (truth: mode_1 {FN[0]:.4f}, mode_2 {FN[1]:.4f})")
    for fs, name, vals in accuracy:
        text = ", ".join(f"{v:.4f} ({v - f:+.4f})" for v, f in zip(vals, FN, strict=False))
        print(f"{fs:7.0f}  {name:<32} {text}")


if __name__ == "__main__":
    main()
