"""The streaming integrator and the deflection pipeline against the model's FRFs and references."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.deflection import (
    DeflectionOptions,
    DeflectionPipeline,
    IntegratorOptions,
    ModalIntegrator,
    batch_labels,
)
from wheelset_monitor.errors import InputError, ParameterError
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, fft_response, simulate

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
X3 = [WS.left_wheel_x, WS.right_wheel_x, WS.gear_position]
LOADS = {
    "left": (1.0, 0.0),
    "right": (0.0, 1.0),
    "symmetric": (1.0, 1.0),
    "antisymmetric": (1.0, -1.0),
}


def _tone_response(pipe: DeflectionPipeline, fs: float, f: float, load, dur=2.5, ramp=0.8):
    """Complex amplitude of every wheel output under a unit cosine force, steady state.

    The tone fades in over ``ramp`` (no low-frequency start transient); amplitudes are fitted
    by least squares over the last second.
    """
    t = np.arange(int(dur * fs)) / fs
    env = np.where(t < ramp, 0.5 - 0.5 * np.cos(np.pi * t / ramp), 1.0)
    u = env * np.cos(2 * np.pi * f * t)
    blk = pipe.process(t, load[0] * u, load[1] * u)
    sel = t >= dur - 1.0
    basis = np.stack([np.cos(2 * np.pi * f * t[sel]), np.sin(2 * np.pi * f * t[sel])], axis=1)

    def amp(y):
        c = np.linalg.lstsq(basis, y[sel], rcond=None)[0]
        return c[0] - 1j * c[1]

    return {
        name: np.array([amp(getattr(blk, name)[:, i]) for i in range(3)])
        for name in ("position", "velocity", "effort", "bending_position")
    }


def _assert_match(got, want, amp_tol, deg_tol, what):
    ratio = got / want
    amp_err = np.abs(np.abs(ratio) - 1.0)
    deg_err = np.abs(np.angle(ratio, deg=True))
    assert amp_err.max() < amp_tol, f"{what}: amplitude error {amp_err}"
    assert deg_err.max() < deg_tol, f"{what}: phase error {deg_err} deg"


@pytest.mark.parametrize("load", list(LOADS))
@pytest.mark.parametrize(
    ("fs", "freqs"),
    [
        (2000.0, [20.0, 41.0, 63.0, 88.0, 120.0, 150.0, 190.0, 230.0, 250.0, 280.0]),
        (1000.0, [20.0, 60.0, 89.0, 120.0, 140.0]),
        (10000.0, [20.0, 95.0, 250.0, 600.0, 1000.0, 1400.0]),
    ],
)
def test_sampled_sinusoids_match_the_continuous_frf(fs, freqs, load):
    """1 % and 1 degree (displacement, bending moment); 1 % and 1.5 degree (velocity)."""
    weights = LOADS[load]
    for f in freqs:
        pipe = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=1.0))
        got = _tone_response(pipe, fs, f, weights)
        _assert_match(got["position"], MODEL.frf([f], X3, weights)[0], 0.01, 1.0, f"w {f} Hz")
        _assert_match(
            got["velocity"], MODEL.frf([f], X3, weights, kind="mobility")[0], 0.01, 1.5, f"v {f}"
        )
        _assert_match(got["effort"], MODEL.moment_frf([f], X3, weights)[0], 0.01, 1.0, f"M {f}")
        el = MODEL.harmonic_profile(X3, f, weights, elastic_only=True)
        _assert_match(got["bending_position"], el, 0.01, 1.0, f"w_el {f} Hz")


def test_the_frf_check_can_fail():
    """The check above tells a right response from a wrong one: the pipeline's own response
    at 190 Hz (next to mode_2) fails it against the model's FRF taken 0.5 % higher in
    frequency, the size of the shift the monitor exists to find."""
    load = next(iter(LOADS))
    pipe = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=1.0))
    got = _tone_response(pipe, 2000.0, 190.0, LOADS[load])
    right = MODEL.frf([190.0], X3, LOADS[load])[0]
    _assert_match(got["position"], right, 0.01, 1.0, "right")
    wrong = MODEL.frf([190.0 * 1.005], X3, LOADS[load])[0]
    with pytest.raises(AssertionError, match="error"):
        _assert_match(got["position"], wrong, 0.01, 1.0, "0.5 % off")


def _random_forces(n, fs, seed=3, static=0.0):
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((2, n)) * 2000.0 + static
    return np.arange(n) / fs, q[0], q[1]


def test_any_split_into_blocks_gives_the_same_output():
    t, q1, q2 = _random_forces(20000, 2000.0, static=1e5)
    whole = ModalIntegrator(MODEL)
    _, eta, vel = whole.process(t, q1, q2)
    rng = np.random.default_rng(7)
    cuts = np.unique(np.concatenate([[0, 1, 2, 3, 500, 501], rng.integers(0, t.size, 40)]))
    cuts = np.append(cuts, t.size)
    pieces = ModalIntegrator(MODEL)
    parts = [pieces.process(t[a:b], q1[a:b], q2[a:b]) for a, b in itertools.pairwise(cuts)]
    eta_p = np.hstack([p[1] for p in parts])
    vel_p = np.hstack([p[2] for p in parts])
    scale = np.abs(eta).max(axis=1, keepdims=True)
    assert np.max(np.abs(eta_p - eta) / scale) < 1e-12
    scale_v = np.abs(vel).max(axis=1, keepdims=True)
    assert np.max(np.abs(vel_p - vel) / scale_v) < 1e-12


def test_static_load_and_noise_ten_minutes_no_drift():
    """10 simulated minutes, 100 kN per wheel and 5 kN rms noise: the mean elastic deflection
    is the inertia-relief solution, the rigid part stays bounded and drifts nowhere."""
    fs, minutes = 2000.0, 10
    pipe = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=0.0))
    rng = np.random.default_rng(11)
    n_block = 60 * int(fs)
    el_means, tot = [], []
    static = 1e5
    for k in range(minutes):
        t = (k * n_block + np.arange(n_block)) / fs
        q = static + 5000.0 * rng.standard_normal((2, n_block))
        blk = pipe.process(t, q[0], q[1])
        el_means.append(blk.bending_position.mean(axis=0))
        # Total displacement, decimated to 10 Hz (the rigid part lives below 1 Hz).
        tot.append(blk.position[:: int(fs) // 10])
        if k == 0:
            prof, q_first = blk.profile, q[:, 0]
    want = MODEL.static_elastic_profile(X3, (static, static))
    np.testing.assert_allclose(np.mean(el_means[1:], axis=0), want, rtol=2e-3)
    # The total displacement: the rigid part (a free body under white noise, seen through the
    # high-pass) wanders like a stationary process, with no offset, trend or growth.
    tot_all = np.vstack(tot)
    rms = np.sqrt(np.mean(tot_all**2, axis=0))
    assert np.all(np.abs(tot_all.mean(axis=0)) < 0.5 * rms)
    tt = np.arange(tot_all.shape[0]) / 10.0
    slope = np.polyfit(tt, tot_all, 1)[0]
    assert np.all(np.abs(slope) * 600.0 < rms)
    first, last = np.sqrt(np.mean(tot[1] ** 2, 0)), np.sqrt(np.mean(tot[-1] ** 2, 0))
    assert np.all(last < 3.0 * first)
    # The profile at t = 0 starts in the steady state under the first sample's force (the
    # first sample's, not the mean load: 5 kN of noise is 5 % of it).
    first = MODEL.static_elastic_profile(prof.x, (q_first[0], q_first[1]))
    # Measured: equal to 2e-16 of the peak (it is set from that force), was rtol 0.2.
    np.testing.assert_allclose(prof.position[0], first, rtol=0, atol=1e-12 * np.abs(first).max())


def test_random_forces_against_fft_convolution():
    """Periodic random forces; second period vs the exact periodic response (FFT)."""
    spec = SimulationSpec(
        duration_s=4.0,
        sample_rate_hz=2000.0,
        static_load_n=1e5,
        force_rms_n=5000.0,
        force_band_hz=(10.0, 280.0),
        snr_db=None,
        seed=5,
    )
    run = simulate(MODEL, spec, kinematics=False)
    q = np.asarray(run.forces)  # (N, 2)
    n = q.shape[0]
    fs = spec.sample_rate_hz
    t = np.arange(2 * n) / fs
    pipe = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=1.0))
    blk = pipe.process(t, np.tile(q[:, 0], 2), np.tile(q[:, 1], 2))
    ref_w = fft_response(MODEL, q, fs, X3, elastic_only=True)
    ref_m = WS.bending_stiffness * fft_response(MODEL, q, fs, X3, derivative=2, elastic_only=True)
    got_w = blk.bending_position[n:]
    got_m = blk.bending_effort[n:]
    for got, ref in ((got_w, ref_w), (got_m, ref_m)):
        err = np.sqrt(np.mean((got - ref) ** 2, axis=0)) / np.sqrt(np.mean(ref**2, axis=0))
        assert err.max() < 0.01, err


def _clean(n=4000, fs=2000.0):
    t, q1, q2 = _random_forces(n, fs, seed=1, static=5e4)
    ref = ModalIntegrator(MODEL)
    tr, eta, _ = ref.process(t, q1, q2)
    return t, q1, q2, tr, eta


def test_nonfinite_rejected_state_kept():
    t, q1, q2, _, eta = _clean()
    b1 = q1.copy()
    b1[1000] = np.nan
    b2 = q2.copy()
    b2[2000] = np.inf
    it = ModalIntegrator(MODEL)
    tr, got, _ = it.process(t, b1, b2)
    assert it.counts["nonfinite"] == 2
    assert it.counts["interpolated"] == 2  # the holes are bridged
    assert tr.size == t.size - 2
    keep = np.ones(t.size, bool)
    keep[[1000, 2000]] = False
    np.testing.assert_array_equal(got[:, :999], eta[:, :999])  # untouched before
    err = np.abs(got - eta[:, keep]).max() / np.abs(eta).max()
    assert err < 0.05  # one sample interpolated, state kept: no reset transient


@pytest.mark.parametrize("where", [0, 1, 777, 3999])
def test_duplicates_and_out_of_order_rejected(where):
    t, q1, q2, _, eta = _clean()
    ins = [where, where] if where else [1, 1]
    tt = np.insert(t, ins, [t[ins[0] - 1 if where else 0], t[max(ins[0] - 3, 0)] - 1e-5])
    a = np.insert(q1, ins, [1.5e6, -1.5e6])
    b = np.insert(q2, ins, [1.5e6, -1.5e6])
    it = ModalIntegrator(MODEL)
    tr, got, _ = it.process(tt, a, b)
    assert it.counts["duplicate"] == 1
    # (at the start the earlier time is t[0] - 1e-5 < 0: no ROS stamp can carry it)
    assert it.counts["stamp_range" if where <= 3 else "out_of_order"] == 1
    np.testing.assert_array_equal(tr, t)
    np.testing.assert_allclose(got, eta, rtol=0, atol=1e-12 * np.abs(eta).max())


def test_gap_resets_and_restarts_from_steady_state():
    t, q1, q2, _, _ = _clean()
    t2 = t.copy()
    t2[2000:] += 1.0  # a 1 s gap
    it = ModalIntegrator(MODEL, IntegratorOptions(gap_limit_s=0.01))
    _, got, _ = it.process(t2, q1, q2)
    assert it.counts["gap"] == 1
    assert it.resets == 1
    fresh = ModalIntegrator(MODEL, IntegratorOptions(gap_limit_s=0.01))
    fresh.process(t[:2], q1[:2], q2[:2])  # give it the design, then restart by a gap
    _, want, _ = fresh.process(t2[2000:], q1[2000:], q2[2000:])
    np.testing.assert_allclose(got[:, 2000:], want, rtol=1e-12, atol=1e-15)


def test_time_jump_backwards_resets_like_a_looped_bag():
    t, q1, q2, _, eta = _clean()
    tt = np.concatenate([t, t])
    it = ModalIntegrator(MODEL)
    tr, got, _ = it.process(tt, np.tile(q1, 2), np.tile(q2, 2))
    assert it.counts["time_jump"] == 1
    assert tr.size == 2 * t.size
    np.testing.assert_allclose(got[:, t.size :], eta, rtol=1e-12, atol=1e-14)


def test_missing_samples_bridged_and_interval_change_redesigns():
    t, q1, q2, _, eta = _clean()
    keep = np.ones(t.size, bool)
    keep[1500:1502] = False  # two samples lost
    it = ModalIntegrator(MODEL)
    _, got, _ = it.process(t[keep], q1[keep], q2[keep])
    assert it.counts["interpolated"] == 2
    # Measured 0.17 % of the peak (deterministic input): 3x that (was 10 %).
    err = np.abs(got - eta[:, keep]).max() / np.abs(eta).max()
    assert err < 0.005, err
    # The rate changes from 2 kHz to 2.5 kHz: re-designed after 16 intervals, counted.
    it2 = ModalIntegrator(MODEL)
    it2.process(t[:100], q1[:100], q2[:100])
    t_new = t[99] + np.arange(1, 101) / 2500.0
    it2.process(t_new[:10], q1[100:110], q2[100:110])  # the streak spans calls
    it2.process(t_new[10:], q1[110:200], q2[110:200])
    assert it2.counts["interval_change"] == 1
    assert it2.counts["jitter"] == 16
    assert it2.interval_s == pytest.approx(1 / 2500.0)


@pytest.mark.parametrize("fs", [2000.0, 20000.0])
def test_epoch_time_stamps_are_no_jitter(fs):
    """ROS time near 1.8e9 s is a float with 0.24 us steps: an exact 2 or 20 kHz grid read
    through it is no jitter and no new rate; the grid interval is refined (at the same samples
    whatever the blocks) and the output converges to that of the same record near t = 0."""
    n = int(20 * fs)
    ns = 1_797_000_000_123_456_789 + np.arange(n, dtype=np.int64) * round(1e9 / fs)
    t = (ns // 1_000_000_000).astype(float) + (ns % 1_000_000_000) * 1e-9
    rng = np.random.default_rng(5)
    q = 1e5 + 2000.0 * rng.standard_normal((2, n))
    outs = []
    for block in (n, 8191, 20):
        it = ModalIntegrator(MODEL)
        parts = [
            it.process(t[a : a + block], q[0, a : a + block], q[1, a : a + block])
            for a in range(0, n, block)
        ]
        assert {k: v for k, v in it.counts.items() if v} == {}
        outs.append(np.hstack([p[1] for p in parts]))
    _, ref, _ = ModalIntegrator(MODEL).process(np.arange(n) / fs, q[0], q[1])
    scale = np.abs(ref[2:]).max()
    for eta in outs[1:]:
        assert np.max(np.abs(eta - outs[0])) <= 1e-12 * np.abs(outs[0]).max()
    settled = int(0.5 * fs)
    assert np.max(np.abs(outs[0][2:, settled:] - ref[2:, settled:])) < 1e-4 * scale


def test_jittery_stamps_stay_on_the_grid():
    """Arrival-time stamps (+-30 % jitter): placed on the 2 kHz grid, no re-design, the same
    output as with exact stamps."""
    t, q1, q2, _, eta = _clean()
    rng = np.random.default_rng(9)
    tj = t + rng.uniform(-0.3, 0.3, t.size) / 2000.0
    tj[0] = t[0]
    it = ModalIntegrator(MODEL)
    it.process(t[:2], q1[:2], q2[:2])
    _, got, _ = it.process(tj[2:], q1[2:], q2[2:])
    assert it.counts["interval_change"] == 0
    assert it.counts["jitter"] > 100
    np.testing.assert_allclose(got, eta[:, 2:], rtol=1e-12, atol=1e-12 * np.abs(eta).max())


def test_pipeline_per_sample_equals_batch_and_labels():
    t, q1, q2 = _random_forces(600, 2000.0, seed=2, static=1e5)
    batch = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=0.01))
    want = batch.process(t, q1, q2)
    single = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=0.01))
    rows, profs = [], []
    for i in range(t.size):
        single.push("right", t[i : i + 1], q2[i : i + 1])
        blk = single.push("left", t[i : i + 1], q1[i : i + 1])
        rows.append(blk.columns())
        profs.append(blk.profile.position)
    got = np.vstack(rows)
    np.testing.assert_allclose(got, want.columns(), rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(np.vstack(profs), want.profile.position, rtol=1e-12, atol=1e-18)
    assert len(want.profile) == 30
    assert want.columns().shape == (600, len(batch_labels())) == (600, 19)


def test_options_and_inputs_validated():
    with pytest.raises(ParameterError, match=r"gap_limit_s.*-1"):
        IntegratorOptions(gap_limit_s=-1.0)
    with pytest.raises(ParameterError, match=r"profile_stations.*3\.5"):
        DeflectionPipeline(WS, options=DeflectionOptions(profile_stations=(0.0, 3.5)))
    with pytest.raises(InputError, match="same length"):
        ModalIntegrator(MODEL).process([0.0, 1.0], [1.0], [1.0, 2.0])


def test_converged_model_runs():
    model = AssumedModesModel(WS, ModelParams(elastic_modes=16))
    pipe = DeflectionPipeline(WS, model=model, options=DeflectionOptions(profile_interval_s=1.0))
    got = _tone_response(pipe, 2000.0, 150.0, (1.0, 1.0))
    _assert_match(got["position"], model.frf([150.0], X3, (1.0, 1.0))[0], 0.01, 1.0, "N=16")


@pytest.mark.parametrize(("fs", "f"), [(2000.0, 250.0), (2000.0, 280.0), (500.0, 70.0)])
def test_converged_model_with_modes_above_nyquist(fs, f):
    """16 elastic modes: several lie above fs / 2, where their exact poles alias into the band.

    The bending moment and the elastic deflection still match the model within 1 %, 1 degree.
    """
    model = AssumedModesModel(WS, ModelParams(elastic_modes=16))
    assert model.natural_frequencies_hz.max() > fs / 2.0
    for load in ((1.0, 0.0), (1.0, -1.0)):
        pipe = DeflectionPipeline(
            WS, model=model, options=DeflectionOptions(profile_interval_s=1.0)
        )
        got = _tone_response(pipe, fs, f, load)
        what = f"N=16 {fs} Hz {f} Hz {load}"
        _assert_match(got["effort"], model.moment_frf([f], X3, load)[0], 0.01, 1.0, "M " + what)
        el = model.harmonic_profile(X3, f, load, elastic_only=True)
        _assert_match(got["bending_position"], el, 0.01, 1.0, "w_el " + what)
        _assert_match(got["position"], model.frf([f], X3, load)[0], 0.01, 1.0, "w " + what)


@pytest.mark.parametrize("chunked", [False, True])
@pytest.mark.parametrize("stale", [1, 200])
def test_stale_old_samples_are_rejected_without_a_reset(stale, chunked):
    """A few samples stamped long ago in the middle of the stream (a resent batch, a lagging
    per-sample copy, an unstamped sample): rejected as out_of_order, the state goes on as if
    they had never come, no reset, no output at their times."""
    t, q1, q2, _, eta = _clean()
    at = 2500
    old = slice(0, stale)  # 1.25 s in the past, garbage forces
    tt = np.concatenate([t[:at], t[old], t[at:]])
    a = np.concatenate([q1[:at], np.full(stale, 1.5e6), q1[at:]])
    b = np.concatenate([q2[:at], np.full(stale, -1.5e6), q2[at:]])
    it = ModalIntegrator(MODEL)
    if chunked:  # the stale samples as their own call, the rest in pieces
        cuts = [0, 1000, at, at + stale, at + stale + 7, tt.size]
        parts = [it.process(tt[i:j], a[i:j], b[i:j]) for i, j in itertools.pairwise(cuts)]
        tr = np.concatenate([p[0] for p in parts])
        got = np.hstack([p[1] for p in parts])
    else:
        tr, got, _ = it.process(tt, a, b)
    assert it.counts["time_jump"] == 0
    assert it.counts["gap"] == 0
    assert it.resets == 0
    assert it.counts["out_of_order"] == stale
    np.testing.assert_array_equal(tr, t)
    np.testing.assert_allclose(got, eta, rtol=0, atol=1e-12 * np.abs(eta).max())
    assert it.held_samples == 0


def test_looped_record_is_held_until_confirmed_then_output_in_full():
    """A looped record in pieces: nothing of the second pass is lost; it comes out once it has
    gone on for jump_confirm_s, identical to a fresh integrator, whatever the chunking."""
    t, q1, q2, _, eta = _clean()
    tt, a, b = np.concatenate([t, t]), np.tile(q1, 2), np.tile(q2, 2)
    it = ModalIntegrator(MODEL, IntegratorOptions(jump_confirm_s=0.5))
    tr1, _, _ = it.process(tt[:4100], a[:4100], b[:4100])  # 100 samples of the second pass
    assert tr1.size == 4000
    assert it.held_samples == 100
    assert it.counts["time_jump"] == 0
    rng = np.random.default_rng(3)
    cuts = np.unique(np.concatenate([[4100, 4999, 5000, 5001], rng.integers(4100, 8000, 9)]))
    cuts = np.append(cuts, 8000)
    parts = [it.process(tt[i:j], a[i:j], b[i:j]) for i, j in itertools.pairwise(cuts)]
    tr2 = np.concatenate([p[0] for p in parts])
    got = np.hstack([p[1] for p in parts])
    assert it.counts["time_jump"] == 1
    assert it.resets == 1
    np.testing.assert_array_equal(tr2, t)
    np.testing.assert_allclose(got, eta, rtol=1e-12, atol=1e-14)


def test_the_public_sosfilt_gives_the_same_numbers_as_its_kernel(monkeypatch):
    """The integrator calls scipy's sosfilt loop without its wrapper when that private kernel
    checks out, else sosfilt itself: both give the same numbers, bit for bit."""
    import wheelset_monitor.deflection.kernel as integ

    assert integ.SOSFILT is not None  # this scipy (pinned) has the kernel as expected
    rng = np.random.default_rng(7)
    t = 1.7e9 + np.arange(5000) / 2000.0
    q1, q2 = 1e5 + 5e3 * rng.standard_normal((2, t.size))

    def run():
        it = ModalIntegrator(MODEL)
        parts = [
            it.process(t[i : i + 700], q1[i : i + 700], q2[i : i + 700])
            for i in range(0, t.size, 700)
        ]
        return np.hstack([p[1] for p in parts]), np.hstack([p[2] for p in parts])

    fast = run()
    monkeypatch.setattr(integ, "SOSFILT", None)
    public = run()
    np.testing.assert_array_equal(fast[0], public[0])
    np.testing.assert_array_equal(fast[1], public[1])
