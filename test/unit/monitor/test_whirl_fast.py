"""The fast whirl-pair fits equal the reference fits (the former code paths, kept callable).

FRF (monitor.whirl): the exact-Jacobian Levenberg-Marquardt fit of every start and the refined
fit (its iterations from the first fit's result), against scipy's trust-region fit with a
finite-difference Jacobian on the dense residual (whirl_reference.py), on short simulated runs
of the turning wheelset at a few speeds and seeds, resolved and broadened pairs; output-only
(monitor.oma): the grid-smoothed terms with the exact Jacobian against the line-by-line sums
with scipy's finite differences. Every estimate within 1e-4 of its sigma (output-only 1e-3:
its Levenberg-Marquardt runs stop at tolerances designed for that).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from whirl_reference import fit_pair_reference
from whirl_world import FRF_CFG as CFG
from whirl_world import MP, OMA_CFG, PAIRS, PRIORS, WS, frf_estimate, frf_tracker, run_at

from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.monitor.frf import FrfEstimator
from wheelset_monitor.monitor.oma import (
    OutputOnlyTracker,
    OutputSpectrum,
    OutputSpectrumEstimator,
    OutputWhirlEstimate,
    fit_output_mode,
)
from wheelset_monitor.monitor.pairs import WhirlEstimate
from wheelset_monitor.monitor.tracker import ResonanceTracker
from wheelset_monitor.monitor.whirl import WhirlTracker, fit_whirl_pair

TOL_SIGMA = 1e-4


def _close(
    a: WhirlEstimate, b: WhirlEstimate, chi2_rel: float = 1e-6, tol_sigma: float = TOL_SIGMA
) -> None:
    """Equal to ``tol_sigma`` of the reference's sigma; chi2 to ``chi2_rel`` (the output-only
    fits' Levenberg-Marquardt runs stop at xtol 1e-6, ftol 1e-8, designed for 1e-3 of a sigma,
    and each pass weights the next by its model: their chi2 agree to a few 1e-6)."""
    assert a.ok == b.ok, (a.message, b.message)
    if not a.ok:
        return
    assert a.resolved == b.resolved
    for k in ("frequency_hz", "backward_hz", "forward_hz"):
        assert abs(getattr(a, k) - getattr(b, k)) <= tol_sigma * a.sigma_hz, k
    assert abs(a.sigma_hz - b.sigma_hz) <= tol_sigma * a.sigma_hz
    assert abs(a.damping_ratio - b.damping_ratio) <= tol_sigma * a.sigma_damping
    assert math.isclose(a.chi2, b.chi2, rel_tol=chi2_rel), (a.chi2, b.chi2)
    assert a.band_hz == b.band_hz
    assert a.points == b.points


@pytest.mark.parametrize(("vk", "seed"), [(30, 1), (80, 2), (140, 3)])
def test_frf_pair_fit_equals_the_reference(vk: int, seed: int) -> None:
    e = frf_estimate(run_at(vk, seed, duration_s=30.0))
    tr = frf_tracker()
    for prior, pair in zip(PRIORS, PAIRS(kmh(vk)), strict=True):
        args = (e, prior, pair, tr.config, tr.window_factor, False, tr.kernel)
        ref, fast = fit_whirl_pair(*args, band_fit=fit_pair_reference), fit_whirl_pair(*args)
        assert ref.ok, ref.message
        _close(ref, fast)
        # The symmetric FRF (two paths) too.
        args = (e, prior, pair, tr.config, tr.window_factor, True, tr.kernel)
        _close(fit_whirl_pair(*args, band_fit=fit_pair_reference), fit_whirl_pair(*args))


@pytest.mark.parametrize(("vk", "seed"), [(40, 4), (120, 5)])
def test_output_only_pair_fit_equals_the_reference(vk: int, seed: int) -> None:
    """Output-only (monitor.oma): the pair's kernel-smoothed terms from one fine grid against
    the line-by-line sums (``reference=True``)."""
    ocfg = OMA_CFG
    run = run_at(vk, seed, duration_s=40.0)
    o = OutputSpectrumEstimator(ocfg)
    ts = run.t[::200]
    o.push_speed(ts, np.full(ts.size, kmh(vk)))
    o.push(run.t, run.accelerations)
    o.flush()
    spec = o.estimate()
    assert spec is not None
    _oma_pairs_equal_the_reference(spec, chi2_rel=2e-5)


def _oma_pairs_equal_the_reference(spec: OutputSpectrum, chi2_rel: float) -> None:
    """Both modes' pair fits on ``spec``, the pipeline's (from a fresh tracker's kernel and
    window) against the reference path's (``reference=True``), to 1e-3 of a sigma."""
    trk = OutputOnlyTracker(PRIORS, OMA_CFG, pairs=PAIRS)
    for prior, pair in zip(PRIORS, PAIRS(spec.speed_mps), strict=True):
        args = (spec, prior, trk.config, OMA_CFG, trk.window_factor, trk.kernel, pair)
        ref, fast = fit_output_mode(*args, reference=True), fit_output_mode(*args)
        assert isinstance(ref, OutputWhirlEstimate), ref.message
        assert isinstance(fast, OutputWhirlEstimate), fast.message
        _close(ref, fast, chi2_rel=chi2_rel, tol_sigma=1e-3)


def _tracked_against_reference(
    tr: ResonanceTracker,
    vk: float,
    seed: int,
    duration_s: float,
    step: int,
    until_s: float | None = None,
) -> Iterator[tuple[WhirlEstimate, WhirlEstimate]]:
    """(reference, tracked) per mode at every ``step`` samples of a run through the whirl
    tracker of ``tr`` (fed its previous estimates as the pipeline feeds it: a pair may be
    tracked from them, skipping the other starts' fits); the reference fitted from every
    start. Up to ``until_s`` of the run (all of it: None)."""
    run = run_at(vk, seed, duration_s=duration_s)
    wt = WhirlTracker(tr, WS, MP)
    est = FrfEstimator(CFG)
    end = run.t.size if until_s is None else round(until_s * 2000)
    for i in range(0, end, step):
        est.push(run.t[i : i + step], run.forces[i : i + step], run.accelerations[i : i + step])
        e = est.estimate()
        if e is None or e.n_averages < tr.config.min_averages:
            continue
        fast = wt.update(e, kmh(vk))
        tr.previous = {x.name: x for x in fast}
        for prior, pair, b in zip(PRIORS, wt.pairs(kmh(vk)), fast, strict=True):
            a = fit_whirl_pair(e, prior, pair, tr.config, tr.window_factor, False, tr.kernel,
                               band_fit=fit_pair_reference)  # fmt: skip
            assert isinstance(a, WhirlEstimate)
            assert isinstance(b, WhirlEstimate)
            yield a, b


def test_tracker_updates_equal_the_reference() -> None:
    """A run of FRF updates through the whirl tracker against the reference fit of each update
    from every start."""
    tr, compared = frf_tracker(), 0
    for a, b in _tracked_against_reference(tr, 100, 9, 32.0, 8000):
        _close(a, b)
        compared += a.ok
    assert compared >= 6
    assert tr.starts["warm"] >= 2  # tracked
    assert tr.starts["peak"] + tr.starts["warm"] >= compared


def test_broadened_pairs_are_never_tracked() -> None:
    """At 100 km/h mode_2 is a broadened pair, mode_1 a resolved one. Through 2 s updates
    (the tracker fed its previous estimates, as the pipeline feeds it) the broadened pair is
    fitted from every start at every update: equal to the reference fit to 1e-4 of its sigma
    where tracked it moved by 0.32 sigma (updates 6 and 7 of this run: the pair's centre start
    fell into the near minimum and won); the resolved pair tracked, within 0.1 sigma. The run
    is one of the statistics' (bench_updates.py), its first 32 s."""
    tr, compared = frf_tracker(), 0
    for a, b in _tracked_against_reference(tr, 100, 1_000_003, 60.0, 4000, until_s=32.0):
        assert a.ok == b.ok
        if b.resolved:
            assert abs(a.frequency_hz - b.frequency_hz) <= 0.1 * a.sigma_hz
        else:
            _close(a, b)
            compared += a.ok
    assert compared >= 6
    assert tr.starts["warm"] >= 2  # mode_1 tracked


#: Tracked output-only updates against the full search: within this of the sigma (the
#: issue's bound for a faster path; the final band placed from another start's quick fit).
TRACK_TOL_SIGMA = 0.1


@pytest.mark.parametrize(("vk", "seed"), [(100, 11)])
def test_output_only_tracker_updates_equal_the_full_search(vk: int, seed: int) -> None:
    """Output-only updates every 4 s of a running spectrum: the tracker fed its previous
    estimates (as the pipeline feeds it: each pair tracked from the start that won) against
    one never fed them (every start's quick fit at every update). A pair is tracked once its
    sigma is small against the line spacing (the final band settled within half a sigma):
    the second half of a long run."""
    ocfg = OMA_CFG
    run = run_at(vk, seed, duration_s=240.0)
    o = OutputSpectrumEstimator(ocfg)
    tracked = OutputOnlyTracker(PRIORS, ocfg, pairs=PAIRS)
    full = OutputOnlyTracker(PRIORS, ocfg, pairs=PAIRS)
    step, compared, moved = 8000, 0, 0.0
    for i in range(0, run.t.size, step):
        _push_speed(o, run.t[i : i + step], vk)
        o.push(run.t[i : i + step], run.accelerations[i : i + step])
        spec = o.estimate()
        if spec is None or spec.n_averages < tracked.config.min_averages or i < run.t.size // 2:
            continue
        a, b = full.update(spec), tracked.update(spec)
        tracked.previous = {x.name: x for x in b}
        for x, y in zip(a, b, strict=True):
            assert x.ok == y.ok, (x.message, y.message)
            if x.ok:
                moved = max(moved, abs(x.frequency_hz - y.frequency_hz) / x.sigma_hz)
                compared += 1
    assert compared >= 20
    assert full.starts["warm"] == 0
    assert full.starts["peak"] >= compared
    assert tracked.starts["warm"] >= 5, tracked.starts
    assert moved <= TRACK_TOL_SIGMA


def test_output_only_final_fits_start_where_the_reference_does() -> None:
    """The final band's fits (equal residues and the free ratio) start from the band's centre,
    as the reference's do: started from the chosen quick fit's result, the first update of
    this run (160 km/h, 60 s, 2 s updates, 6 averages) ended 0.75 of its sigma away from the
    reference's estimate, in another minimum of its flat objective."""
    run = run_at(160.0, 1_600_016, duration_s=60.0)
    o = OutputSpectrumEstimator(OMA_CFG)
    trk = OutputOnlyTracker(PRIORS, OMA_CFG, pairs=PAIRS)
    spec = None
    for i in range(0, run.t.size, 4000):
        _push_speed(o, run.t[i : i + 4000], 160.0)
        o.push(run.t[i : i + 4000], run.accelerations[i : i + 4000])
        spec = o.estimate()
        if spec is not None and spec.n_averages >= trk.config.min_averages:
            break
    assert spec is not None
    assert spec.n_averages < 8  # the first update, its objective flat
    # chi2 to 5e-5 here: the flat objective's minimum, 4e-4 of a sigma apart
    _oma_pairs_equal_the_reference(spec, chi2_rel=5e-5)


def _push_speed(o: OutputSpectrumEstimator, t: np.ndarray, vk: float) -> None:
    """The speed at 10 Hz over the data ``t`` about to be pushed, with them as a replay reads
    them (the estimator keeps about 120 s of speed ahead of its data)."""
    ts = t[::200]
    o.push_speed(ts, np.full(ts.size, kmh(vk)))


def _oma_updates(vk: float, seed: int, duration_s: float) -> list[list[float]]:
    """(frequency, sigma) of each mode at every 2 s update of a simulated output-only run, each
    update tracked from the one before (the pipeline's way)."""
    run = run_at(vk, seed, duration_s=duration_s)
    o = OutputSpectrumEstimator(OMA_CFG)
    trk = OutputOnlyTracker(PRIORS, OMA_CFG, pairs=PAIRS)
    out: list[list[float]] = []
    step = 4000
    for i in range(0, run.t.size, step):
        _push_speed(o, run.t[i : i + step], vk)
        o.push(run.t[i : i + step], run.accelerations[i : i + step])
        if i + step >= run.t.size:
            o.flush()
        spec = o.estimate()
        if spec is None or spec.n_averages < trk.config.min_averages:
            continue
        est = trk.update(spec)
        trk.previous = {x.name: x for x in est}
        out.append([v for e in est for v in ((e.frequency_hz, e.sigma_hz) if e.ok else (0, 0))])
    return out


def test_output_only_bounded_fits_are_tight(monkeypatch: pytest.MonkeyPatch) -> None:
    """The output-only fits' Levenberg-Marquardt runs stop at loose tolerances, the bounded fits
    that decide when such a run's minimum is not inside the bounds at tight ones: every update
    of a run within 1e-3 of its sigma of the fits at tight tolerances throughout. The run (40
    km/h, 60 s, 2 s updates) is one where the bounded fit at the loose tolerances stopped short
    of the bound the tight one reaches: its last update moved by 0.32 sigma."""
    from wheelset_monitor.monitor.oma import fit as oma_fit

    ours = _oma_updates(40.0, 400017, 60.0)
    tight = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 200}
    monkeypatch.setattr(oma_fit, "_PAIR_TOLS", tight)
    ref = _oma_updates(40.0, 400017, 60.0)
    assert len(ours) == len(ref) > 20
    for a, b in zip(ours, ref, strict=True):
        for k in (0, 2):
            assert (a[k] == 0) == (b[k] == 0)
            if b[k]:
                assert abs(a[k] - b[k]) <= 1e-3 * b[k + 1], (a, b)
                assert abs(a[k + 1] - b[k + 1]) <= 1e-3 * b[k + 1], (a, b)
