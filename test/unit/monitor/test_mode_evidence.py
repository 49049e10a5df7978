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


def _levels(t: np.ndarray, y: np.ndarray) -> tuple[list[int], list[dict[str, Any]]]:
    m = build_frf_monitor(monitor_settings({
        "monitor.method": "output_only", "monitor.baseline_hz": FN,
        "monitor.baseline_sigma_hz": [0.02, 0.03],
    }))  # fmt: skip
    assert m.oma is not None
    verdicts: list[int] = []
    for i in range(0, t.size, 4000):
        m.push("accel_left", t[i : i + 4000], y[i : i + 4000, 0])
        m.push("accel_right", t[i : i + 4000], y[i : i + 4000, 1])
        verdicts += [v.level for v in m.oma.verdicts if v.verdict]
    m.flush()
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
