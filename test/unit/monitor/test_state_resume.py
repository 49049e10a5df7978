"""A resume from the state file keeps the count of independent averages (the FRF estimator's
summed squared weight), so the sigmas of the first fits after a restart are those of a run that
was never interrupted, not up to ~2.8x too small (the file did not keep it: n_d was 0 after a
resume, then ~200 instead of ~26 at the next segment). Real pipeline, real .npz file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulatedRun, SimulationSpec, simulate
from wheelset_monitor.monitor.params import MonitorSettings, build_frf_monitor, monitor_settings
from wheelset_monitor.monitor.state import restore_state, save_state
from wheelset_monitor.monitor.status import FrfMonitor

RESUME_S = 90.0  # 44 segments of 4 s (overlap 0.5), memory 60 s: a steady exponential average


@pytest.fixture(scope="module")
def run() -> SimulatedRun:
    spec = SimulationSpec(duration_s=100.0, seed=21)
    return simulate(AssumedModesModel(WheelsetParams()), spec, kinematics=False)


def _feed(mon: FrfMonitor, run: SimulatedRun, t0: float, t1: float) -> int:
    a, b = np.searchsorted(run.t, [t0, t1])
    return mon.pipeline.push(run.t[a:b], run.forces[a:b], run.accelerations[a:b])


def _n_d(mon: FrfMonitor) -> float:
    frf = mon.pipeline.frf()
    assert frf is not None
    return frf.n_averages


def _resumed(
    run: SimulatedRun, tmp_path: Path, s: MonitorSettings, older: bool = False
) -> tuple[FrfMonitor, str]:
    first = build_frf_monitor(s)
    _feed(first, run, 0.0, RESUME_S)
    path = tmp_path / "state.npz"
    save_state(first, path, s.wheelset.id, s.values)
    if older:  # a file written before the sum of squared weights was kept
        with np.load(path, allow_pickle=False) as data:
            g, meta = np.array(data["g"]), json.loads(str(data["meta"]))
        del meta["w2sum"]
        np.savez(path, g=g, meta=np.array(json.dumps(meta)))
    mon = build_frf_monitor(s)
    resumed, text = restore_state(mon, path, s.wheelset.id, s.values)
    assert resumed, text
    return mon, text


@pytest.mark.parametrize("older", [False, True])
def test_the_sigmas_after_a_resume_are_those_of_an_uninterrupted_run(
    run: SimulatedRun, tmp_path: Path, older: bool
) -> None:
    s = monitor_settings({})
    whole = build_frf_monitor(s)
    _feed(whole, run, 0.0, RESUME_S)
    mon, text = _resumed(run, tmp_path, s, older)
    assert ("older file" in text) is older, text
    # Right after the resume: the same count of independent averages (~25.6, was 0).
    assert _n_d(mon) == pytest.approx(_n_d(whole), rel=1e-9)
    # The resumed run lost the partial segment (half an overlap), so its next segment ends 2 s
    # after the uninterrupted run's: its n_d then is the uninterrupted one's a segment earlier
    # (exactly), and its first fit's sigmas are within 3 % of the uninterrupted fit at that time
    # (0.4 % and 0.7 % measured; they were 2.8x too small).
    whole_n_d = []
    t = RESUME_S
    while not _feed(mon, run, t, t + 0.5):
        if _feed(whole, run, t, t + 0.5):
            whole_n_d.append(_n_d(whole))
        t += 0.5
    assert _feed(whole, run, t, t + 0.5)
    assert whole_n_d
    assert _n_d(mon) == pytest.approx(whole_n_d[-1], rel=1e-9)
    for e, ref in zip(mon.pipeline.estimates, whole.pipeline.estimates, strict=True):
        assert e.ok
        assert ref.ok
        assert e.sigma_hz == pytest.approx(ref.sigma_hz, rel=0.03), e.name
