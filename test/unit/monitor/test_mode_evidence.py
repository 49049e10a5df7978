"""Output-only modes must be shown to be modes before a verdict (issue 20, hostile 4): 120 s of
white noise on both accelerometers (a detached sensor) and a healthy wheelset with a sine
sweeping through mode_1's band never get a verdict / never an ERROR; a healthy run still does.
Through the monitor the node and the replay run (FrfMonitor, output-only)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings

MODEL = AssumedModesModel(WheelsetParams())
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
T = 120.0


def _levels(t: np.ndarray, y: np.ndarray, **extra: Any) -> tuple[list[int], list[dict[str, Any]]]:
    m = build_frf_monitor(monitor_settings({
        "monitor.method": "output_only", "monitor.baseline_hz": FN,
        "monitor.baseline_sigma_hz": [0.02, 0.03], **extra,
    }))  # fmt: skip
    assert m.oma is not None
    verdicts: list[int] = []
    for i in range(0, t.size, 4000):
        m.push("accel_left", t[i : i + 4000], y[i : i + 4000, 0])
        m.push("accel_right", t[i : i + 4000], y[i : i + 4000, 1])
        verdicts += [v.level for v in m.oma.verdicts if v.verdict]
    m.flush()
    verdicts += [v.level for v in m.oma.verdicts if v.verdict]  # the final fit's
    return verdicts, m.report_modes()


def test_white_noise_is_no_mode() -> None:
    t = np.arange(int(T * 2000)) / 2000.0
    y = np.random.default_rng(1).standard_normal((t.size, 2))
    verdicts, modes = _levels(t, y)
    assert verdicts == []  # it had verdicts (OK, then ERROR held)
    for m in modes:
        assert m["status"] == "STALE", m
        assert "not shown to be a mode" in m["reason"], m


@pytest.mark.parametrize("seed", [2, 3])
def test_a_sweep_through_the_band_raises_no_error(seed: int) -> None:
    run = simulate(MODEL, SimulationSpec(duration_s=T, seed=seed), kinematics=False)
    t, a = run.t, run.accelerations
    phase = 2 * np.pi * (60.0 * t + 60.0 / (2 * T) * t**2)  # 60 -> 120 Hz over the run
    y = a + 3.0 * np.sin(phase)[:, None] * a.std(axis=0)
    verdicts, _ = _levels(t, y)
    assert 2 not in verdicts  # 4-5 ERRORs at +3 .. +13 % before


def test_a_healthy_run_still_gets_its_verdicts() -> None:
    run = simulate(MODEL, SimulationSpec(duration_s=T, seed=2), kinematics=False)
    verdicts, modes = _levels(run.t, run.accelerations)
    assert verdicts
    assert set(verdicts) == {0}
    assert [m["status"] for m in modes] == ["OK", "OK"]


def _sweep(seed: int, amplitude: float, response: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A healthy run (or, without ``response``, 1 % of it as sensor noise) plus a sine
    sweeping 60 -> 120 Hz over the run at ``amplitude`` times the response's rms."""
    run = simulate(MODEL, SimulationSpec(duration_s=T, seed=seed), kinematics=False)
    t, a = run.t, run.accelerations
    rms = a.std(axis=0)
    phase = 2 * np.pi * (60.0 * t + 60.0 / (2 * T) * t**2)
    base = a if response else 0.01 * rms * np.random.default_rng(seed).standard_normal(a.shape)
    return t, base + amplitude * np.sin(phase)[:, None] * rms


@pytest.mark.parametrize("seed", [2, 3])
def test_a_sweep_ten_times_the_response_raises_no_error(seed: int) -> None:
    verdicts, _ = _levels(*_sweep(seed, 10.0))
    assert 2 not in verdicts  # 2 ERRORs per seed before (the fit followed it up the band)
    assert 0 in verdicts  # mode_2, which the sweep never crosses, keeps its OK verdicts


@pytest.mark.parametrize("seed", [2, 3])
def test_a_sweep_without_a_wheelset_response_raises_no_error(seed: int) -> None:
    verdicts, _ = _levels(*_sweep(seed, 1.0, response=False))
    assert 2 not in verdicts  # 1 and 3 ERRORs before


def test_a_run_fitted_once_at_its_end_is_judged_on_its_line_too() -> None:
    # No fit before the end: no earlier fit to compare with, only one average to judge.
    t, y = _sweep(2, 3.0)
    stop = int(np.searchsorted(t, 70.0))  # the sweep at 95 Hz at the end, past mode_1
    verdicts, modes = _levels(t[:stop], y[:stop], **{"monitor.update_period_s": 1000.0})
    assert 2 not in verdicts  # ERROR at 92.01 Hz (-2.8 %) before
    assert "not stationary" in modes[0].get("reason", ""), modes[0]


def test_healthy_runs_keep_every_verdict_with_the_line_test() -> None:
    for seed in (2, 3):
        run = simulate(MODEL, SimulationSpec(duration_s=T, seed=seed), kinematics=False)
        verdicts, modes = _levels(run.t, run.accelerations)
        assert verdicts.count(0) == 2 * 46, seed  # every fit of both modes (45 + the final)
        assert [m["status"] for m in modes] == ["OK", "OK"]
