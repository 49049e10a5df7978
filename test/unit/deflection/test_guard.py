"""The time-base guard and plausibility limits: each finding of issue 9 (items 1 and 2) as a test,
and property-based tests over the guard, the aligner and the pipelines."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.deflection import DeflectionPipeline, ModalIntegrator
from wheelset_monitor.errors import WheelsetMonitorError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.signals import SampleAligner
from wheelset_monitor.signals.guard import GuardOptions, SignalLimits, TimeBaseGuard

DT = 1.0 / 2000.0
WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
PROPS = settings(
    max_examples=50, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _forces(n: int, t0: float = 100.0, seed: int = 0):
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(n) * DT
    q1 = 1e5 + 5e3 * rng.standard_normal(n)
    q2 = 1e5 + 5e3 * rng.standard_normal(n)
    return t, q1, q2


def _run_pipe(t, q1, q2, chunk=None):
    pipe = DeflectionPipeline(WS, model=MODEL)
    chunk = chunk or t.size
    blocks = [
        pipe.process(t[i : i + chunk], q1[i : i + chunk], q2[i : i + chunk])
        for i in range(0, t.size, chunk)
    ]
    tt = np.concatenate([b.t for b in blocks])
    eff = np.vstack([b.bending_effort for b in blocks])
    return pipe, tt, eff


# --- findings ---------------------------------------------------------------------------------
def test_stamps_nanoseconds_apart_never_reach_a_filter_design():
    """24 force stamps 1-10 ns apart near t = 100 s: rejected as too_close (was a
    ZeroDivisionError in fit_numerator); the grid stays at 2 kHz."""
    t, q1, q2 = _forces(2000)
    rng = np.random.default_rng(1)
    burst = t[999] + np.cumsum(rng.uniform(1e-9, 1e-8, 24))
    tt = np.insert(t, 1000, burst)
    a = np.insert(q1, 1000, np.full(24, 1e5))
    b = np.insert(q2, 1000, np.full(24, 1e5))
    for chunk in (None, 1, 7):
        pipe, got_t, _ = _run_pipe(tt, a, b, chunk)
        np.testing.assert_array_equal(got_t, t)
        assert pipe.integrator.counts["too_close"] == 24
        assert pipe.integrator.interval_s == pytest.approx(DT, rel=1e-6)


def test_a_microsecond_burst_does_not_move_the_grid():
    """A 20-sample burst 1-10 us apart must not move the grid to 100 kHz - 1 MHz."""
    t, q1, q2 = _forces(4000)
    rng = np.random.default_rng(2)
    burst = t[1999] + np.cumsum(rng.uniform(1e-6, 1e-5, 20))
    tt = np.insert(t, 2000, burst)
    a = np.insert(q1, 2000, np.full(20, 1e5))
    b = np.insert(q2, 2000, np.full(20, 1e5))
    pipe, got_t, eff = _run_pipe(tt, a, b)
    assert pipe.integrator.interval_s == pytest.approx(DT, rel=1e-3)
    assert pipe.integrator.counts["interval_change"] == 0
    assert pipe.integrator.counts["too_close"] == 20
    assert np.all(np.isfinite(eff))
    assert got_t[-1] == t[-1]


@pytest.mark.parametrize("chunk", [None, 1, 100])
def test_a_stray_ahead_then_a_stale_one_withhold_nothing(chunk):
    """A stray stamp 50 s ahead then a stale one 20 s ahead (was: 42001 deflection samples
    withheld for 21 s): both rejected, every other sample output at once, the same numbers as
    without them."""
    t, q1, q2 = _forces(6000)
    tt = np.insert(t, [3000, 3000], [t[2999] + 50.0, t[2999] + 20.0])
    a = np.insert(q1, [3000, 3000], [1e5, 1e5])
    b = np.insert(q2, [3000, 3000], [1e5, 1e5])
    pipe, got_t, eff = _run_pipe(tt, a, b, chunk)
    _, want_t, want = _run_pipe(t, q1, q2, chunk)
    np.testing.assert_array_equal(got_t, want_t)
    np.testing.assert_array_equal(eff, want)
    assert pipe.integrator.held_samples == 0
    assert pipe.integrator.counts["out_of_order"] == 2
    assert pipe.integrator.resets == 0


def test_held_samples_never_wait_longer_than_the_confirm_time():
    """Strays, stale samples and a looped record mixed: at any time the held samples span at
    most jump_confirm_s of data time plus one step (a hold ahead is one sample)."""
    t, q1, q2 = _forces(8000)
    tt = np.concatenate([t[:3000], [t[2999] + 50.0, t[10], t[2999] + 20.0], t[:5000]])
    a = np.concatenate([q1[:3000], [1e5] * 3, q1[:5000]])
    b = np.concatenate([q2[:3000], [1e5] * 3, q2[:5000]])
    it = ModalIntegrator(MODEL)
    out = 0
    for i in range(tt.size):
        out += it.process(tt[i : i + 1], a[i : i + 1], b[i : i + 1])[0].size
        assert it.held_samples <= 1.0 / DT + 2
    assert it.counts["time_jump"] == 1
    assert out == 3000 + 5000  # nothing of the second pass lost


@pytest.mark.parametrize("channel", [0, 1, 3])
def test_a_far_future_sample_on_one_of_four_channels_loses_no_rows(channel):
    """One sample stamped far ahead on one of the FRF monitor's four per-sample channels (was:
    3000 of 4000 rows unmatched): only that sample is rejected, every row pairs."""
    names = ["force_left", "force_right", "accel_left", "accel_right"]
    t = 50.0 + np.arange(4000) * DT
    vals = np.sin(t[:, None] * np.arange(1, 5))
    al = SampleAligner(names, DT / 4, horizon_s=2.0)
    rows = []
    for i in range(t.size):
        for c, name in enumerate(names):
            if i == 1000 and c == channel:
                rows.append(al.push(name, [t[i] + 300.0], [0.5]))
            rows.append(al.push(name, [t[i]], [vals[i, c]]))
    got = np.concatenate([r.t for r in rows])
    np.testing.assert_array_equal(got, t)
    assert al.health.rejected_total == 1
    assert al.health.channels[names[channel]].rejected == {"out_of_order": 1}


def _missing(t, q1, q2, i):
    keep = np.ones(t.size, bool)
    keep[i] = False
    return t[keep], q1[keep], q2[keep]


@pytest.mark.parametrize("bad", [1.7e308, -1.7e308, 1e160, np.inf, np.nan, 2.5e6])
def test_one_absurd_force_gives_the_outputs_of_a_missing_sample(bad):
    """One force of 1.7e308 N (was: every later deflection NaN): rejected (implausible or
    nonfinite), the outputs are those of the record without that sample, bit for bit."""
    t, q1, q2 = _forces(4000)
    a = q1.copy()
    a[1500] = bad
    pipe, got_t, eff = _run_pipe(t, a, q2)
    _, want_t, want = _run_pipe(*_missing(t, q1, q2, 1500))
    np.testing.assert_array_equal(got_t, want_t)
    np.testing.assert_array_equal(eff, want)
    c = pipe.integrator.counts
    assert c["implausible"] + c["nonfinite"] == 1


def _flip(x: float, bit: int) -> float:
    (u,) = struct.unpack("<Q", struct.pack("<d", x))
    return struct.unpack("<d", struct.pack("<Q", u ^ (1 << bit)))[0]


@pytest.mark.parametrize("bit", range(52, 63))
def test_a_flipped_exponent_bit_costs_at_most_a_second(bit):
    """A flipped exponent bit in a 1e5 N sample (was: bending output > 1 % wrong for 32 s):
    either beyond the force limit (rejected: a missing sample) or a plausible force whose
    transient has decayed below 1 % of the bending moment within 1 s."""
    t, q1, q2 = _forces(8000)
    q1[:] = 1e5 + 5e3 * np.sin(2 * np.pi * 90.0 * t)
    a = q1.copy()
    a[2000] = _flip(1e5, bit)
    pipe, _, got = _run_pipe(t, a, q2)
    if pipe.integrator.counts["implausible"]:  # rejected: exactly a missing sample
        _, _, want = _run_pipe(*_missing(t, q1, q2, 2000))
        np.testing.assert_array_equal(got, want)
        return
    _, _, want = _run_pipe(t, q1, q2)
    late = t >= t[2000] + 1.0
    err = np.abs(got[late] - want[late]).max() / np.abs(want).max()
    assert err < 0.01


def test_one_huge_acceleration_gives_the_estimate_of_a_missing_row():
    """One acceleration of 1e160 (was: both modes NaN, status OK, for the rest of the run):
    rejected as implausible, the estimates are those of the run without that row."""
    from wheelset_monitor.model.simulate import SimulationSpec, simulate
    from wheelset_monitor.monitor import FrfMonitorParams, FrfMonitorPipeline

    run = simulate(MODEL, SimulationSpec(duration_s=24.0, seed=3), kinematics=False)
    t, q, acc = run.t, run.forces, run.accelerations
    bad = acc.copy()
    bad[5000, 0] = 1e160
    params = FrfMonitorParams.from_flat({"monitor.update_period_s": 2.0}, model_obj=MODEL)
    a, b = FrfMonitorPipeline(params), FrfMonitorPipeline(params)
    a.push(t, q, bad)
    keep = np.ones(t.size, bool)
    keep[5000] = False
    b.push(t[keep], q[keep], acc[keep])
    assert a.input_values()["rejected.implausible"] == "1"
    assert a.mode_statuses() == b.mode_statuses()
    assert a.estimates
    assert all(math.isfinite(e.frequency_hz) for e in a.estimates)


def test_limits_are_validated_by_name():
    with pytest.raises(WheelsetMonitorError, match=r"limits\.max_abs_force_n"):
        SignalLimits(max_abs_force_n=0.0)
    with pytest.raises(WheelsetMonitorError, match=r"limits\.min_interval_s"):
        SignalLimits(min_interval_s=-1.0)
    with pytest.raises(
        WheelsetMonitorError, match=r"limits\.stamp_max_s: must be > limits\.stamp_min_s \(5\)"
    ):
        SignalLimits(stamp_min_s=5.0, stamp_max_s=1.0)


# --- properties -------------------------------------------------------------------------------
_EVENTS = st.lists(
    st.tuples(
        st.sampled_from(
            [
                "next",
                "next",
                "next",
                "next",
                "gap",
                "stray",
                "stale",
                "dup",
                "nan",
                "burst",
                "loop",
                "huge",
            ]
        ),
        st.integers(1, 40),
    ),
    min_size=1,
    max_size=25,
)


def _stream(events, seed=0):
    """Times and values of a 2 kHz stream with the faults ``events`` injected."""
    rng = np.random.default_rng(seed)
    t, v = [], []
    now = 1000.0
    for kind, k in events:
        if kind in ("next", "gap", "loop"):
            if kind == "gap":
                now += k * 0.01
            if kind == "loop":
                now -= 5.0
            for _ in range(k):
                now += DT
                t.append(now)
                v.append(1e5 + 1e3 * rng.standard_normal())
        elif kind == "stray":
            t.append(now + k * 3.0)
            v.append(1e5)
        elif kind == "stale":
            t.append(now - k * 2.0)
            v.append(1e5)
        elif kind == "dup" and t:
            t.append(t[-1])
            v.append(v[-1])
        elif kind == "nan":
            t.append(now + DT / 2 if k % 2 else math.nan)
            v.append(math.nan if k % 2 else 1e5)
        elif kind == "burst":
            t.extend(now + np.arange(1, k + 1) * 1e-8)
            v.extend([1e5] * k)
        elif kind == "huge":
            now += DT
            t.append(now)
            v.append(1e200 * (-1) ** k)
    return np.asarray(t), np.asarray(v)


@PROPS
@given(events=_EVENTS, chunk=st.integers(1, 50))
def test_guard_passes_only_good_increasing_samples_and_counts_the_rest(events, chunk):
    t, v = _stream(events)
    opts = GuardOptions(back_s=0.005, confirm_s=0.05, value_limits=(2e6,))
    g = TimeBaseGuard(opts)
    passed = 0
    last = -math.inf
    for i in range(0, t.size, chunk):
        for p in g.screen(t[i : i + chunk], v[i : i + chunk, None]):
            assert np.all(np.isfinite(p.t))
            assert np.all(np.abs(p.values) <= 2e6)
            if not p.reset:
                assert p.t[0] > last
            assert np.all(np.diff(p.t) >= opts.min_interval_s)
            last = float(p.t[-1])
            passed += p.t.size
    assert passed + g.held + sum(g.counts.values()) == t.size


@PROPS
@given(events=_EVENTS, chunk=st.integers(1, 64))
def test_deflection_pipeline_outputs_are_finite_whatever_the_faults(events, chunk):
    t, v = _stream(events)
    pipe = DeflectionPipeline(WS, model=MODEL)
    n_out = 0
    try:
        for i in range(0, t.size, chunk):
            blk = pipe.process(t[i : i + chunk], v[i : i + chunk], v[i : i + chunk][::-1])
            assert np.all(np.isfinite(blk.columns()))
            n_out += len(blk)
    except WheelsetMonitorError:
        pass  # the package's own errors only
    c = pipe.integrator.counts
    rejected = sum(c[r] for r in pipe.integrator.guard.counts)
    assert n_out + rejected + pipe.integrator.held_samples == t.size


@PROPS
@given(events=_EVENTS, order=st.permutations(range(3)))
def test_aligner_rows_are_ordered_finite_and_every_sample_accounted(events, order):
    t, v = _stream(events)
    names = ["a", "b", "c"]
    al = SampleAligner(names, DT / 4, horizon_s=0.5, value_limits=(2e6, 2e6, 2e6))
    rows = []
    for i in range(0, t.size, 9):
        for c in order:
            rows.append(al.push(names[c], t[i : i + 9], v[i : i + 9]))
    rt = np.concatenate([np.empty(0)] + [r.t for r in rows])
    rv = np.concatenate([np.empty((0, 3))] + [r.values for r in rows])
    assert np.all(np.isfinite(rv))
    assert np.all(np.abs(rv) <= 2e6)
    # Within one time base the rows increase (a confirmed reset may start over).
    assert np.count_nonzero(np.diff(rt) <= 0) <= al.health.resets
    for name in names:
        h = al.health.channels[name]
        waiting = al.pending[name] + al.held[name]
        assert rt.size + h.rejected_total + waiting == t.size, name


_FRF_PARAMS = None


def _frf_params():
    global _FRF_PARAMS
    if _FRF_PARAMS is None:
        from wheelset_monitor.monitor import FrfMonitorParams

        _FRF_PARAMS = FrfMonitorParams.from_flat(
            {"frf.segment_s": 0.5, "monitor.update_period_s": 0.5}, model_obj=MODEL
        )
    return _FRF_PARAMS


@settings(max_examples=25, deadline=None)
@given(events=_EVENTS, chunk=st.integers(1, 400), col=st.integers(0, 3))
def test_frf_pipeline_never_takes_a_bad_row_and_counts_every_one(events, chunk, col):
    """Faults in one column of the FRF monitor's rows: no exception but the package's own, the
    averaged FRF stays finite, every row is accepted, rejected (by reason) or held."""
    from wheelset_monitor.monitor import FrfMonitorPipeline

    t, v = _stream(events)
    rng = np.random.default_rng(4)
    rows = 1e3 * rng.standard_normal((t.size, 4)) + np.array([1e5, 1e5, 0.0, 0.0])
    rows[:, col] = np.where(np.abs(v) > 1e10, v, rows[:, col]) if col >= 2 else v
    pipe = FrfMonitorPipeline(_frf_params())
    try:
        for i in range(0, t.size, chunk):
            s = slice(i, i + chunk)
            pipe.push(t[s], rows[s, :2], rows[s, 2:])
    except WheelsetMonitorError:
        pass
    assert np.all(np.isfinite(pipe.estimator._g))  # the averaged spectra
    for e in pipe.estimates:
        assert math.isfinite(e.frequency_hz) or not e.ok
    vals = pipe.input_values()
    assert pipe.samples + int(vals["rejected_rows"]) + int(vals["held_rows"]) == t.size
