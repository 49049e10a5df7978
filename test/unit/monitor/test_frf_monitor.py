"""The core FrfMonitorPipeline: live defaults, chunking, bad rows, parameters, report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.errors import InputError, ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.pipeline import FrfMonitorParams, FrfMonitorPipeline
from wheelset_monitor.status import STALE

MODEL = AssumedModesModel(WheelsetParams())
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]


def _run(seed, duration=60.0, scale=None, **kw):
    spec = SimulationSpec(duration_s=duration, seed=seed, mode_scale=scale or {}, **kw)
    return simulate(MODEL, spec, kinematics=False)


def _feed(pipe, run, block=None):
    if block is None:
        return pipe.push(run.t, run.forces, run.accelerations)
    fits = 0
    for i in range(0, run.t.size, block):
        s = slice(i, i + block)
        fits += pipe.push(run.t[s], run.forces[s], run.accelerations[s])
    return fits


def test_live_defaults_flag_a_half_percent_drop_within_60s(tmp_path):
    """Exponential averaging (60 s memory), verdicts from 30 s, baseline from a commissioning
    report.json: a 0.5 % drop of mode_1 is flagged after 60 s of data, healthy runs are not."""
    commission = FrfMonitorPipeline(FrfMonitorParams.from_flat({"monitor.update_period_s": 60.0}))
    _feed(commission, _run(900, 120.0))
    report = tmp_path / "report.json"
    report.write_text(json.dumps({"status": "OK", "modes": commission.report_modes()}))
    params = FrfMonitorParams.from_flat(
        {"monitor.baseline_report": str(report), "monitor.update_period_s": 10.0}
    )
    assert params.baselines["mode_1"].source == "report"
    assert params.baselines["mode_1"].sigma_hz > 0.0
    assert params.frf.averaging == "exponential"
    for seed in range(910, 916):
        shifted = FrfMonitorPipeline(params)
        _feed(shifted, _run(seed, 60.0, {1: 0.995}), block=2000)
        levels = {v.name: v.level for v in shifted.verdicts}
        assert levels["mode_1"] >= 1, shifted.mode_statuses()[0]
        assert levels["mode_2"] == 0
        healthy = FrfMonitorPipeline(params)
        _feed(healthy, _run(seed + 100, 60.0), block=2000)
        assert healthy.level == 0, healthy.mode_statuses()


def test_no_verdict_before_min_averaging():
    params = FrfMonitorParams.from_flat({"monitor.baseline_hz": [FN[0] * 1.05, FN[1]]})
    pipe = FrfMonitorPipeline(params)
    _feed(pipe, _run(1, 20.0))
    st = pipe.mode_statuses()[0]
    assert st["level"] == STALE  # no verdict is never OK (issue 9)
    assert st["values"]["verdict"] == "held"
    assert "averaging" in st["message"]
    rep = pipe.report_modes()[0]  # 20 s, 5 % off: report.json says STALE and why, not OK
    assert rep["status"] == "STALE"
    assert "no verdict: averaging" in rep["reason"]
    _feed(pipe, _run(2, 16.0, start_time_s=20.0))
    assert pipe.mode_statuses()[0]["level"] == 2  # 5 % off a measured baseline


def test_chunking_gives_identical_statuses():
    run = _run(3, 40.0)
    params = FrfMonitorParams.from_flat({"frf.memory_s": 20.0, "monitor.min_averaging_s": 10.0})
    a, b = FrfMonitorPipeline(params), FrfMonitorPipeline(params)
    _feed(a, run)
    rng = np.random.default_rng(5)
    cuts = np.sort(rng.choice(np.arange(1, run.t.size), size=300, replace=False))
    for s in np.split(np.arange(run.t.size), cuts):
        b.push(run.t[s], run.forces[s], run.accelerations[s])
    assert a.fits == b.fits == 19
    assert a.mode_statuses() == b.mode_statuses()
    assert a.report_modes() == b.report_modes()
    np.testing.assert_array_equal(a.frf().h1, b.frf().h1)


def test_bad_rows_counted_dropouts_split_segments():
    run = _run(4, 30.0)
    t, q, a = run.t.copy(), run.forces.copy(), run.accelerations.copy()
    q[1000, 1] = np.nan  # a NaN: the row is dropped, the stream is split there
    a[20_000, 0] = np.inf
    keep = np.ones(t.size, bool)
    keep[40_000:41_000] = False  # a 0.5 s dropout
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    pipe.push(t[keep], q[keep], a[keep])
    vals = pipe.input_values()
    assert vals["rejected.nonfinite"] == "2"
    assert vals["gaps"] == "3"
    assert vals["rate_mismatch"] == "0"
    assert int(vals["dropped_partial_segment_samples"]) > 0
    assert pipe.samples == keep.sum() - 2
    # Out-of-order and repeated rows are rejected, the rest goes on.
    before = pipe.samples
    t2 = t[-10:] + 30.0
    pipe.push(t2[[0, 1, 1, 0, 2]], q[-5:], a[-5:])
    assert pipe.input_values()["rejected.out_of_order"] == "1"
    assert pipe.input_values()["rejected.duplicate"] == "1"  # (as the aligner counts it)
    assert pipe.samples == before + 3
    # The estimate from the remaining segments is still right.
    est = pipe.estimates
    for m, f in zip(est, FN, strict=True):
        assert m.ok
        assert abs(m.frequency_hz - f) < 0.05 + 5 * m.sigma_hz


def test_rows_at_another_rate_are_refused_as_gaps():
    run = _run(5, 10.0)
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    pipe.push(run.t[::2], run.forces[::2], run.accelerations[::2])  # 1 kHz rows, 2 kHz expected
    assert pipe.rate_mismatch > 4000
    assert pipe.frf() is None
    assert pipe.estimates == []
    assert pipe.mode_statuses()[0]["message"] == "waiting for data"


def test_shape_errors_raise_naming_the_input():
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    with pytest.raises(InputError, match=r"forces \(n, 2\)"):
        pipe.push(np.arange(3.0), np.zeros((3, 1)), np.zeros((3, 2)))


def test_report_modes_follow_the_interface():
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    _feed(pipe, _run(6, 40.0))
    modes = pipe.report_modes()
    json.dumps(modes)
    keys = {"name", "frequency_hz", "sigma_hz", "damping_ratio", "baseline_hz"}
    keys |= {"baseline_source", "shift_hz", "shift_percent", "status"}
    for m, f in zip(modes, FN, strict=True):
        assert set(m) == keys
        assert m["baseline_source"] == "model"
        assert m["baseline_hz"] == pytest.approx(f)
        assert m["status"] == "OK"
        assert abs(m["frequency_hz"] - f) < 0.1
    assert [m["name"] for m in modes] == ["mode_1", "mode_2"]


def test_model_baseline_default_is_only_a_gross_check():
    """A wheelset 6 % stiffer than its model: with the model baseline, no flag; with a
    commissioning baseline, its real shift would be judged against 0.2 %."""
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    _feed(pipe, _run(7, 40.0, {1: 1.06, 2: 1.06}))
    st = {s["name"]: s for s in pipe.mode_statuses()}
    for name, f in zip(("mode_1", "mode_2"), FN, strict=True):
        assert st[name]["level"] == 0
        assert float(st[name]["values"]["shift_percent"]) == pytest.approx(6.0, abs=0.1)
        assert abs(float(st[name]["values"]["frequency_hz"]) - 1.06 * f) < 0.2


@pytest.mark.parametrize(
    ("flat", "match"),
    [
        ({"monitor.baseline_hz": [90.0]}, "monitor.baseline_hz"),
        ({"monitor.baseline_hz": "90"}, "monitor.baseline_hz"),
        ({"tracker.prior_hz": [-1.0, 2.0]}, "tracker.prior_hz"),
        ({"sample_rate_hz": 300.0}, "sample_rate_hz"),
        ({"monitor.update_period_s": 0.0}, "monitor.update_period_s"),
        ({"frf.window": 3}, "frf.window"),
        ({"monitor.baseline_report": "/no/such/report.json"}, "monitor.baseline_report"),
        ({"monitor.min_coherence": "high"}, "monitor.min_coherence"),
        ({"tracker.min_averages": 0.0}, "tracker.min_averages: must be >= 1, got 0.0"),
        ({"tracker.max_chi2": "big"}, "tracker.max_chi2"),
        ({"tracker.sigma_floor_factor": -0.1}, "tracker.sigma_floor_factor"),
    ],
)
def test_bad_parameters_name_the_key(flat, match):
    with pytest.raises(ParameterError, match=match):
        FrfMonitorParams.from_flat(flat)


def test_time_jump_back_resets_like_a_fresh_pipeline():
    """A looped bag: the second pass gives the same numbers as a fresh pipeline."""
    run = _run(8, 20.0)
    params = FrfMonitorParams.from_flat({"monitor.min_averaging_s": 10.0})
    looped, fresh = FrfMonitorPipeline(params), FrfMonitorPipeline(params)
    _feed(looped, run, block=3000)
    assert looped.fits > 0
    _feed(looped, run, block=3000)
    _feed(fresh, run, block=3000)
    assert looped.input_values()["resets"] == "1"
    assert "rejected.out_of_order" not in looped.input_values()
    assert looped.mode_statuses() == fresh.mode_statuses()


@pytest.mark.parametrize("stale_rows", [1, 200])
def test_a_few_stale_rows_do_not_reset_the_averages(stale_rows):
    """Rows stamped long ago in the middle of a live stream (a resent batch, a driver's
    unstamped sample) are rejected; they must not wipe the averages and the verdict levels
    as a looped bag (a new time base that goes on) does."""
    run = _run(11, 24.0)
    params = FrfMonitorParams.from_flat({"monitor.min_averaging_s": 10.0})
    pipe, clean = FrfMonitorPipeline(params), FrfMonitorPipeline(params)
    half = run.t.size // 2
    first = slice(0, half)
    pipe.push(run.t[first], run.forces[first], run.accelerations[first])
    clean.push(run.t[first], run.forces[first], run.accelerations[first])
    old = slice(0, stale_rows)
    pipe.push(run.t[old], run.forces[old], run.accelerations[old])
    for i in range(half, run.t.size, 1000):  # the live stream goes on
        s = slice(i, i + 1000)
        pipe.push(run.t[s], run.forces[s], run.accelerations[s])
        clean.push(run.t[s], run.forces[s], run.accelerations[s])
    values = pipe.input_values()
    assert values["resets"] == "0"
    assert values["rejected.out_of_order"] == str(stale_rows)
    assert values["gaps"] == "0"
    assert pipe.mode_statuses() == clean.mode_statuses()
    assert pipe.estimator.segments == clean.estimator.segments


def test_report_modes_without_an_estimate_are_stale_with_a_reason():
    """Too little data for one Welch segment: no estimate, so the modes are STALE (as the
    node's diagnostics), frequency null, a reason given; the numbers stay null."""
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    run = _run(12, 3.0)  # shorter than a 4 s segment
    _feed(pipe, run)
    assert pipe.estimates == []
    modes = pipe.report_modes()
    json.dumps(modes)
    for m in modes:
        assert m["status"] == "STALE"
        assert m["frequency_hz"] is None
        assert m["sigma_hz"] is None
        assert m["shift_hz"] is None
        assert isinstance(m["reason"], str)
        assert "no estimate" in m["reason"]
        assert f"{run.t.size} rows" in m["reason"]
    # Once estimated, the reason goes and the status is the verdict's.
    _feed(pipe, _run(13, 40.0))
    for m in pipe.report_modes():
        assert m["status"] == "OK"
        assert "reason" not in m


@pytest.mark.parametrize("seed", [20, 21, 22])
def test_six_seconds_live_publish_no_frequency_and_say_why(seed):
    """The reported defect: 6 s of live data (2 Welch segments, n_d 1.9) gave mode_2 at
    182 Hz with sigma 8e-7 Hz in /diagnostics and the report. Now every per-segment fit of the
    first 6 s is no fit: NaN / null frequency and sigma, a reason naming tracker.min_averages
    and the averages seen, report status STALE; at 22 s (n_d 9.1) the fits are published."""
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    run = _run(seed, 22.0)
    fits = checked = 0
    for i in range(0, run.t.size, 2000):
        s = slice(i, i + 2000)
        fits += pipe.push(run.t[s], run.forces[s], run.accelerations[s])
        if run.t[s][-1] > 6.0 or not pipe.estimates:
            continue
        n_d = pipe.frf().n_averages
        checked += 1
        for st in pipe.mode_statuses():
            assert st["values"]["frequency_hz"] == "nan"
            assert st["values"]["sigma_hz"] == "nan"
            assert st["level"] == STALE  # a NaN estimate, no verdict: never OK (issue 9)
            assert st["values"]["verdict"] == "held"
            assert f"{n_d:.2f} independent averages < tracker.min_averages 6" in st["message"]
        for m in pipe.report_modes():
            assert m["frequency_hz"] is None
            assert m["sigma_hz"] is None
            assert m["status"] == "STALE"
            assert "tracker.min_averages" in m["reason"]
    assert fits >= 10
    assert checked == 3  # after 4, 5 and 6 s of data (fits at 4 s and 6 s)
    for e, f in zip(pipe.estimates, FN, strict=True):  # 22 s: n_d 9.1
        assert e.ok, e.message
        assert abs(e.frequency_hz - f) < 5 * e.sigma_hz
        assert e.sigma_hz > 0.005


def test_sanity_settings_are_parameters():
    """tracker.min_averages lowered: 12 s (n_d 4.7) are fitted; the default refuses them."""
    run = _run(23, 12.0)
    default = FrfMonitorPipeline(FrfMonitorParams.from_flat({}))
    _feed(default, run)
    assert all(not e.ok for e in default.estimates)
    low = FrfMonitorPipeline(FrfMonitorParams.from_flat({"tracker.min_averages": 4.0}))
    assert low.params.tracker.min_averages == 4.0
    _feed(low, run)
    assert any(e.ok for e in low.estimates), [e.message for e in low.estimates]


def test_fits_started_from_the_previous_update_equal_fits_from_the_peak():
    """The pipeline starts each update's two fits (the band centred on the coarse peak, then
    on its result) from the previous update's estimate and the first fit's instead of the
    band centres and the prior damping: at every update, also while a 1 % drop of mode_1
    moves into the 20 s average, the numbers equal those of the fits started as before
    (fit_mode without a previous estimate) to 1e-4 of their sigma."""
    from wheelset_monitor.monitor.tracker import fit_mode

    params = FrfMonitorParams.from_flat({"frf.memory_s": 20.0, "monitor.min_averaging_s": 10.0})
    pipe = FrfMonitorPipeline(params)
    tr = pipe.tracker
    compared = 0
    for run in (_run(41, 30.0), _run(42, 30.0, {1: 0.99}, start_time_s=30.0)):
        for i in range(0, run.t.size, 2000):
            s = slice(i, i + 2000)
            if not pipe.push(run.t[s], run.forces[s], run.accelerations[s]):
                continue
            est = pipe.frf()
            for e, prior in zip(pipe.estimates, params.priors, strict=True):
                ref = fit_mode(est, prior, tr.config, tr.window_factor, False, tr.kernel)
                assert e.ok == ref.ok, (e.message, ref.message)
                if not ref.ok:
                    continue
                compared += 1
                assert (e.band_hz, e.points, e.source) == (ref.band_hz, ref.points, ref.source)
                assert abs(e.frequency_hz - ref.frequency_hz) <= 1e-4 * ref.sigma_hz
                assert abs(e.damping_ratio - ref.damping_ratio) <= 1e-4 * ref.sigma_damping
                assert e.sigma_hz == pytest.approx(ref.sigma_hz, rel=1e-6)
                assert e.chi2 == pytest.approx(ref.chi2, rel=1e-9)
    assert compared >= 40
    assert tr.starts["warm"] >= compared - 4
    assert pipe.input_values()["fits_warm"] == str(tr.starts["warm"])
