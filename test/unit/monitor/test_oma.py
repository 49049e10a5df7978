"""Output-only estimator (monitor.oma): chunking, memory, honest sigma over seeds, lines."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as hst

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.errors import InputError, ParameterError
from wheelset_monitor.model.modal import WheelsetModel, build_model
from wheelset_monitor.model.simulate import SimulatedRun, SimulationSpec, simulate
from wheelset_monitor.monitor.oma import (
    OmaConfig,
    OutputModeEstimate,
    OutputOnlyPipeline,
    OutputOnlyTracker,
    OutputSpectrumEstimator,
    wheel_order_mask,
)
from wheelset_monitor.monitor.tracker import Baseline, ModePrior

FS = 2000.0
RADIUS = 0.625


@pytest.fixture(scope="module")
def model() -> WheelsetModel:
    return build_model(WheelsetParams(), ModelParams())


def _priors(model: WheelsetModel) -> list[ModePrior]:
    fn = model.natural_frequencies_hz
    return [ModePrior("mode_1", float(fn[0])), ModePrior("mode_2", float(fn[1]))]


def _fit(
    model: WheelsetModel, run: SimulatedRun, cfg: OmaConfig, speed: float | None = None
) -> list[OutputModeEstimate]:
    est = OutputSpectrumEstimator(cfg)
    if speed is not None:
        est.push_speed(run.t[::200], np.full(run.t[::200].size, speed))
    est.push(run.t, run.accelerations)
    spec = est.estimate()
    assert spec is not None
    return OutputOnlyTracker(_priors(model), cfg).update(spec)


def test_chunking_exact_and_bounded(model: WheelsetModel) -> None:
    """Any split of the stream (and of the speed) gives the same spectrum to the bit; pending
    segments and the speed buffer stay bounded."""
    spec = SimulationSpec(duration_s=40.0, seed=5, speed_profile=((0.0, 30.0), (40.0, 36.0)),
                          wheel_orders={9: 400.0})  # fmt: skip
    run = simulate(model, spec, kinematics=False)
    v = spec.speed_at(run.t - run.t[0])
    cfg = OmaConfig(sample_rate_hz=FS, averaging="exponential", memory_s=20.0,
                    wheel_radius_m=RADIUS)  # fmt: skip
    one = OutputSpectrumEstimator(cfg)
    one.push_speed(run.t[::200], v[::200])
    one.push(run.t, run.accelerations)
    many = OutputSpectrumEstimator(cfg)
    rng = np.random.default_rng(1)
    i = j = 0
    n = run.t.size
    peak_pending = peak_speed = 0
    while i < n:
        k = int(rng.integers(1, 3000))
        # speed arrives a little ahead of the accelerations, as from a bag in log order
        while j < n and run.t[j] <= run.t[min(n - 1, i + k)] + 0.05:
            many.push_speed(run.t[j : j + 200 : 200], v[j : j + 200 : 200])
            j += 200
        many.push(run.t[i : i + k], run.accelerations[i : i + k])
        peak_pending = max(peak_pending, many.pending)
        peak_speed = max(peak_speed, len(many._vt))
        i += k
    # the last segment waits for a speed sample at or after its end: flushed at the end
    assert one.pending == many.pending == 1
    assert one.flush() == many.flush() == 1
    a, b = one.estimate(), many.estimate()
    assert a is not None
    assert b is not None
    assert a.segments == b.segments == 19
    np.testing.assert_array_equal(a.g, b.g)
    np.testing.assert_array_equal(a.n_d, b.n_d)
    assert a.masked_segments == 19
    assert a.unknown_speed_segments == 0
    assert peak_pending <= 2
    assert peak_speed <= 120
    # the swept order-9 line (9 x 7.64..9.17 Hz; every order up to oma.max_order) is masked
    # where it was lately
    f = a.freqs_hz
    assert a.clean_fraction[np.argmin(abs(f - 82.2))] < 0.9
    assert a.n_d[np.argmin(abs(f - 82.2))] < 0.9 * a.n_averages
    assert a.clean_fraction[np.argmin(abs(f - 5.0))] == 1.0  # below the first order


def test_wheel_order_mask_lines() -> None:
    f = np.arange(0.0, 200.0, 0.25)
    m = wheel_order_mask(f, (10.0, 10.0), 3, 0.5)
    assert set(f[m]) == {x + d for x in (10.0, 20.0, 30.0) for d in (-0.5, -0.25, 0.0, 0.25, 0.5)}


def test_sigma_is_honest_over_seeds(model: WheelsetModel) -> None:
    """50 seeds of 60 s (coloured, correlated forces, 20 dB): the predicted sigma of each mode
    agrees with the scatter (pull sd 0.75..1.3) and the bias is below 0.5 sigma."""
    cfg = OmaConfig(sample_rate_hz=FS, averaging="linear")
    tracker = OutputOnlyTracker(_priors(model), cfg)
    fn = model.natural_frequencies_hz
    rows = []
    for seed in range(50):
        sim = SimulationSpec(duration_s=60.0, seed=1000 + seed, force_colour=(1.0, 1.5))
        run = simulate(model, sim, kinematics=False)
        est = OutputSpectrumEstimator(cfg)
        est.push(run.t, run.accelerations)
        spec = est.estimate()
        assert spec is not None
        rows.append([(e.frequency_hz, e.sigma_hz, e.ok) for e in tracker.update(spec)])
    arr = np.array(rows, dtype=float)
    for k in range(2):
        ok = arr[:, k, 2] > 0
        assert ok.sum() >= 48, f"mode_{k + 1}: {int(ok.sum())} of 50 fits"
        f, s = arr[ok, k, 0], arr[ok, k, 1]
        scatter = float(np.std(f, ddof=1))
        pred = float(np.sqrt(np.mean(s**2)))
        assert 0.75 < scatter / pred < 1.3, (k, scatter, pred)
        assert abs(float(np.mean(f)) - fn[k]) < 0.5 * pred, (k, np.mean(f) - fn[k], pred)


def _line_run(
    model: WheelsetModel, seed: int, ratio: float, offset_hz: float = -3.0
) -> tuple[SimulatedRun, SimulatedRun, float, float, float]:
    """A run with an order-9 line ``offset_hz`` from mode_1 at ``ratio`` x the local level of
    the acceleration spectrum (4 s Hann Welch, both channels), and its twin without it."""
    from scipy.signal import welch

    f1 = float(model.natural_frequencies_hz[0])
    fl = f1 + offset_hz
    v = 2.0 * math.pi * RADIUS * fl / 9.0
    base = {"duration_s": 120.0, "seed": seed, "force_colour": (1.0, 1.5), "speed_mps": 0.0,
                "speed_profile": ((0.0, v),), "wheel_radius_m": RADIUS}  # fmt: skip
    r0 = simulate(model, SimulationSpec(**base), kinematics=False)  # type: ignore[arg-type]
    probe = simulate(model, SimulationSpec(**base, wheel_orders={9: 500.0}), kinematics=False)  # type: ignore[arg-type]

    def level(r: SimulatedRun) -> float:
        f, p = welch(r.accelerations, fs=FS, nperseg=8000, axis=0)
        return float(np.sum(p[np.argmin(abs(f - fl))]))

    gain = level(probe) / level(r0) - 1.0
    amp = 500.0 * math.sqrt((ratio - 1.0) / gain)
    r1 = simulate(model, SimulationSpec(**base, wheel_orders={9: amp}), kinematics=False)  # type: ignore[arg-type]
    measured = level(r1) / level(r0)
    return r0, r1, v, fl, measured


def test_line_near_mode_1_is_excluded(model: WheelsetModel) -> None:
    """A line 3 Hz below mode_1 at 30x the local spectral level: found in the data and left
    out (the estimate stays within 1 sigma of the same run without the line); with line
    exclusion off the fit is pulled away or fails; from the speed alone it is masked too."""
    r0, r1, v, fl, measured = _line_run(model, 3, 30.0)
    assert 25.0 < measured < 35.0
    base = OmaConfig(sample_rate_hz=FS, averaging="linear")
    clean = _fit(model, r0, base)[0]
    found = _fit(model, r1, base)[0]
    assert clean.ok
    assert found.ok
    assert abs(found.frequency_hz - clean.frequency_hz) < clean.sigma_hz
    assert any(abs(x - fl) < 0.5 for x in found.lines_hz), found.lines_hz
    off = OmaConfig(sample_rate_hz=FS, averaging="linear", spike_ratio=1e6, line_sigma=1e6)
    pulled = _fit(model, r1, off)[0]
    assert not pulled.ok or abs(pulled.frequency_hz - clean.frequency_hz) > 3 * clean.sigma_hz
    by_speed = OmaConfig(sample_rate_hz=FS, averaging="linear", spike_ratio=1e6, line_sigma=1e6,
                         wheel_radius_m=RADIUS)  # fmt: skip
    masked = _fit(model, r1, by_speed, speed=v)[0]
    assert masked.ok
    assert abs(masked.frequency_hz - clean.frequency_hz) < clean.sigma_hz
    assert any(abs(x - fl) < 0.5 for x in masked.lines_hz), masked.lines_hz


def test_bad_input_and_parameters() -> None:
    cfg = OmaConfig(sample_rate_hz=FS)
    est = OutputSpectrumEstimator(cfg)
    with pytest.raises(InputError, match="output-only input"):
        est.push([0.0, 1.0], np.zeros((2, 3)))
    with pytest.raises(InputError, match="non-finite"):
        est.push([0.0], [[math.nan, 0.0]])
    with pytest.raises(InputError, match="speed input"):
        est.push_speed([0.0], [math.inf])
    with pytest.raises(ParameterError, match=r"wheelset\.wheel_radius"):
        OmaConfig(sample_rate_hz=FS, wheel_radius_m=-1.0)
    with pytest.raises(ParameterError, match=r"oma\.line_sigma"):
        OmaConfig(sample_rate_hz=FS, line_sigma=0.5)
    with pytest.raises(ParameterError, match=r"oma\.max_order"):
        OmaConfig(sample_rate_hz=FS, max_order=0)


def _pipeline(
    model: WheelsetModel,
    baselines: dict[str, Baseline] | None = None,
    method: str | None = None,
    period: float = 1.0,
    **kw: Any,
) -> OutputOnlyPipeline:
    from wheelset_monitor.monitor.oma import OutputOnlyPipeline
    from wheelset_monitor.monitor.tracker import Baseline, DetectorConfig, TrackerConfig

    pri = _priors(model)
    base = baselines or {p.name: Baseline(p.frequency_hz, 0.0, "model") for p in pri}
    cfg = OmaConfig(sample_rate_hz=FS, averaging="linear", **kw)
    return OutputOnlyPipeline(cfg, pri, TrackerConfig(), base, DetectorConfig(), period, method)


def test_pipeline_chunking_statuses_and_method(model: WheelsetModel) -> None:
    """The pipeline gives the same estimates however the rows come; every status and report
    entry names the method; a baseline of the FRF method gives no verdict, and says why."""
    from wheelset_monitor.monitor.tracker import Baseline

    run = simulate(model, SimulationSpec(duration_s=24.0, seed=9), kinematics=False)
    whole = _pipeline(model, period=4.0)
    whole.push(run.t, run.accelerations)
    parts = _pipeline(model, period=4.0)
    for i in range(0, run.t.size, 777):
        parts.push(run.t[i : i + 777], run.accelerations[i : i + 777])
    assert whole.fits == parts.fits > 0
    assert [e.frequency_hz for e in whole.estimates] == [e.frequency_hz for e in parts.estimates]
    for st in whole.mode_statuses():
        assert st["values"]["method"] == "output_only"
    modes = whole.report_modes()
    assert all(m["method"] == "output_only" for m in modes)
    # bad rows are counted, not raised
    whole.push([run.t[-1] + 1.0, run.t[-1] + 2.0], [[math.nan, 0.0], [0.0, 0.0]])
    assert whole.rejected["nonfinite"] == 1
    frf_base = {m["name"]: Baseline(m["frequency_hz"], m["sigma_hz"], "report") for m in modes}
    other = _pipeline(model, frf_base, method="frf", period=1e6)
    other.push(run.t, run.accelerations)
    rep = other.report_modes()
    assert all(m["status"] == "STALE" for m in rep)
    assert all("like with like" in m["reason"] for m in rep)


def test_detection_one_percent_drop(model: WheelsetModel) -> None:
    """Issue 11's detection case on a deterministic small set (the Monte Carlo of 100 + 100
    trials is bench/bench_oma.py --detect): 300 s runs against a 300 s output-only
    commissioning run of another seed: healthy runs are OK, a 1 % drop of mode_1 is ERROR."""
    from wheelset_monitor.monitor.tracker import Baseline

    def run_pipe(
        seed: int,
        scale: dict[int, float] | None = None,
        baselines: dict[str, Baseline] | None = None,
    ) -> OutputOnlyPipeline:
        sim = SimulationSpec(duration_s=300.0, seed=seed, force_colour=(1.0, 1.5),
                             mode_scale=scale or {})  # fmt: skip
        r = simulate(model, sim, kinematics=False)
        # one fit at the end (flush) is the verdict of the run: period beyond the run
        p = _pipeline(model, baselines, method="output_only" if baselines else None, period=1e6)
        p.push(r.t, r.accelerations)
        p.flush()
        return p

    levels: dict[str, list[int]] = {"healthy": [], "shifted": []}
    for k in range(3):
        comm = run_pipe(5000 + k)
        base = {m["name"]: Baseline(m["frequency_hz"], m["sigma_hz"], "report")
                for m in comm.report_modes()}  # fmt: skip
        levels["healthy"].append(run_pipe(6000 + k, None, base).level)
        levels["shifted"].append(run_pipe(7000 + k, {1: 0.99}, base).level)
    assert levels["healthy"] == [0, 0, 0]
    assert levels["shifted"] == [2, 2, 2]


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    hst.lists(
        hst.lists(hst.integers(min_value=0, max_value=40), min_size=0, max_size=12),
        min_size=1,
        max_size=5,
    )
)
def test_pipeline_keeps_rows_that_increase_in_time(
    model: WheelsetModel, blocks: list[list[int]]
) -> None:
    """The pipeline's own check behind the time-base guard (rows the guard passed, here
    given to it directly): a row whose time is not after the last kept row's is rejected as
    out_of_order, in order and across blocks, the same whether a block is in order (the
    vectorised path) or not (row by row): against a plain loop over all rows."""
    pipe = _pipeline(model)
    last, kept, dropped = math.nan, 0, 0
    for block in blocks:
        t = 10.0 + np.array(block, dtype=float) / FS
        for tj in t.tolist():
            if not tj <= last:
                kept, last = kept + 1, tj
            else:
                dropped += 1
        pipe._push_rows(t, np.ones((t.size, 2)))
    assert pipe.samples == kept
    assert pipe.rejected.get("out_of_order", 0) == dropped
