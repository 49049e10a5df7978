"""Verdicts against the expected frequency (issue 12), through the FRF monitor pipeline that the
node and replay run: six commissioning runs at -15..35 C give a compensated baseline; healthy
runs 5 K beyond that range on both sides raise nothing, a 0.5 % drop of either mode is an ERROR
at either end; the same runs against one report at 15 C show why compensation is needed.

Lean and deterministic (fixed seeds, 60 s runs, one fit per run); the Monte Carlo over many
seeds and temperatures is bench/bench_baseline.py (numbers in docs/baselines.md)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.model import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate, youngs_modulus_at
from wheelset_monitor.monitor import FrfMonitorParams, FrfMonitorPipeline, ShiftDetector
from wheelset_monitor.monitor.baseline import CommissioningReport, fit_baseline
from wheelset_monitor.monitor.tracker import Baseline

DURATION = 60.0
COMMISSIONING_C = (-15.0, -5.0, 5.0, 15.0, 25.0, 35.0)
WS, MP = WheelsetParams(), ModelParams()


def run(temp_c: float | None, seed: int, scale: dict[int, float], baseline: str = "") -> Any:
    """A 60 s run at temp_c (None: no temperature topic) through a fresh pipeline."""
    t_sim = 20.0 if temp_c is None else temp_c
    ws_t = with_changes(WS, youngs_modulus=youngs_modulus_at(WS.youngs_modulus, t_sim))
    sim = simulate(
        build_model(ws_t, MP),
        SimulationSpec(duration_s=DURATION, seed=seed, mode_scale=scale),
        kinematics=False,
    )
    flat: dict[str, Any] = {"monitor.update_period_s": DURATION - 0.1}
    if baseline:
        flat["monitor.baseline_report"] = baseline
    pipe = FrfMonitorPipeline(FrfMonitorParams.from_flat(flat, WS, MP))
    if temp_c is not None:
        ts = np.arange(0.0, DURATION, 1.0)
        # a bad reading among them: counted, not used
        assert pipe.push_condition("temperature", [*ts, 30.5], [*np.full(ts.size, temp_c), 1e4])
    pipe.push(sim.t, sim.forces, sim.accelerations)
    return pipe


@pytest.fixture(scope="module")
def baselines(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, dict[str, Baseline]]:
    reports = []
    single: dict[str, Baseline] = {}
    for i, t in enumerate(COMMISSIONING_C):
        modes = {
            m["name"]: (m["frequency_hz"], m["sigma_hz"], m["temperature_c"], None)
            for m in run(t, 500 + i, {}).report_modes()
        }
        assert all(v[2] == pytest.approx(t, abs=1e-9) for v in modes.values())
        reports.append(CommissioningReport(f"c{t:+.0f}", WS.id, "frf", modes))
        if t == 15.0:
            single = {n: Baseline(v[0], v[1], "report") for n, v in modes.items()}
    path = tmp_path_factory.mktemp("baseline") / "baseline.json"
    fit_baseline(reports).save(path)
    return str(path), single


CASES = [
    # (temperature, damage, compensated level of a damaged mode, single-report levels of
    # mode_1, mode_2): 35 K colder than 15 C is +0.46 %, 25 K warmer -0.33 %
    (-20.0, {}, 0, (2, 2)),
    (40.0, {}, 0, (1, 1)),
    (-20.0, {1: 0.995}, 2, (0, 2)),  # mode_1 -0.5 % on a cold day: missed, mode_2 false
    (40.0, {2: 0.995}, 2, (1, 2)),
]


@pytest.mark.parametrize(("temp", "scale", "want", "want_single"), CASES)
def test_compensated_vs_single_report(
    baselines: tuple[str, dict[str, Baseline]],
    temp: float,
    scale: dict[int, float],
    want: int,
    want_single: tuple[int, int],
) -> None:
    path, single = baselines
    pipe = run(temp, 7, scale, path)
    levels = {v.name: v.level for v in pipe.verdicts}
    assert all(v.verdict for v in pipe.verdicts)
    damaged = {f"mode_{k}" for k in scale}
    for name, level in levels.items():
        assert level == (want if name in damaged else 0), (name, pipe.verdicts)
    st = {s["name"]: s for s in pipe.mode_statuses()}
    for name in levels:
        vals = st[name]["values"]
        assert vals["baseline_source"] == "compensated"
        assert float(vals["temperature_c"]) == pytest.approx(temp, abs=1e-6)
        assert vals["baseline_extrapolated"] == "yes"
        assert "extrapolated 5.0 K" in st[name]["message"], st[name]["message"]
    rep = {m["name"]: m for m in pipe.report_modes()}
    assert rep["mode_1"]["temperature_c"] == pytest.approx(temp, abs=1e-9)
    assert pipe.input_values()["temperature.rejected.out_of_range"] == "1"
    # The ratio: unchanged by temperature, moved by a drop of one mode.
    ratio = pipe.conditions.ratio_verdict
    assert ratio is not None
    assert ratio.level == (2 if scale else 0), ratio
    # The same estimates against one report at 15 C.
    det = ShiftDetector(single)
    against_one = [det.update(e) for e in pipe.estimates]
    assert tuple(v.level for v in against_one) == want_single, against_one


def test_without_temperature_no_false_alarm(baselines: tuple[str, dict[str, Baseline]]) -> None:
    """No temperature topic: the expected frequency over the whole range, no false alarm."""
    pipe = run(None, 11, {}, baselines[0])
    assert [v.level for v in pipe.verdicts] == [0, 0]
    st = pipe.mode_statuses()[0]
    assert "no temperature" in st["message"]
    assert "temperature_c" not in st["values"]
    assert "temperature_c" not in pipe.report_modes()[0]
    b = float(st["values"]["baseline_sigma_hz"])
    assert b > 0.2 * abs(-1.3e-4 * 89.5) * 50.0 / math.sqrt(12.0)


def test_baseline_of_another_wheelset_is_refused(
    baselines: tuple[str, dict[str, Baseline]], tmp_path: Path
) -> None:
    from wheelset_monitor.errors import ParameterError

    other = with_changes(WS, id="another-axle")
    with pytest.raises(ParameterError, match=r"monitor\.baseline_report"):
        FrfMonitorParams.from_flat({"monitor.baseline_report": baselines[0]}, other, MP)
