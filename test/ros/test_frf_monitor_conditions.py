"""The FRF monitor node with operating conditions and a compensated baseline (issue 12), over
real Fast DDS: the ``temperature`` topic is averaged into the mode statuses, verdicts are against
the frequency expected at that temperature (extrapolated beyond the commissioning range, and
said so), the ratio has its own status, a bad temperature reading is counted."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import FrfNodeHarness
from helpers import status_values as kv
from rclpy.context import Context

from wheelset_monitor.config.params import ModelParams, WheelsetParams, with_changes
from wheelset_monitor.model import build_model
from wheelset_monitor.model.modal import WheelsetModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate, youngs_modulus_at
from wheelset_monitor.monitor.baseline import CommissioningReport, fit_baseline

WS, MP = WheelsetParams(), ModelParams()
OK = b"\x00"


def model_at(temp_c: float) -> WheelsetModel:
    return build_model(
        with_changes(WS, youngs_modulus=youngs_modulus_at(WS.youngs_modulus, temp_c)), MP
    )


def baseline_file(tmp_path: Path) -> Path:
    """A compensated baseline from the model's frequencies at -15..35 C (sigmas of 60 s runs)."""
    reports = []
    for t in (-15.0, 10.0, 35.0):
        f = model_at(t).natural_frequencies_hz[:2]
        modes = {"mode_1": (f[0], 0.015, t, None), "mode_2": (f[1], 0.02, t, None)}
        reports.append(CommissioningReport(f"c{t}", WS.id, "frf", modes))
    path = tmp_path / "baseline.json"
    fit_baseline(reports).save(path)
    return path


def test_temperature_compensated_verdicts_on_diagnostics(
    ros_context: Context, tmp_path: Path
) -> None:
    over = {
        "frf.memory_s": 20.0,
        "monitor.min_averaging_s": 16.0,
        "monitor.baseline_report": str(baseline_file(tmp_path)),
        "diagnostics_period_s": 0.2,
        "stale_after_s": 5.0,
    }
    h = FrfNodeHarness(ros_context, over, namespace="/axle_1")
    node = h.node
    try:
        temp = -20.0  # 5 K below the commissioning range
        run = simulate(model_at(temp), SimulationSpec(duration_s=24.0, seed=3), kinematics=False)
        for k, t in enumerate(np.arange(0.0, 24.0, 1.0)):
            h.condition("temperature", t, math.nan if k == 5 else temp)  # one bad reading
        h.spin(lambda: node.pipeline.conditions.channels["temperature"].samples + 1 >= 24, 10.0)
        h.publish_run(run)
        start = len(h.diag)

        def fresh(suffix: str) -> Any:
            return h.status(suffix, start)

        h.spin(
            lambda: (
                fresh("mode_1") is not None
                and kv(fresh("mode_1")).get("verdict") == "yes"
                and fresh("ratio") is not None
            ),
            10.0,
        )
        for name in ("mode_1", "mode_2"):
            st = fresh(name)
            values = kv(st)
            assert st.level == OK, st.message
            assert float(values["temperature_c"]) == pytest.approx(temp)
            assert values["baseline_source"] == "compensated"
            assert values["baseline_extrapolated"] == "yes"
            assert "extrapolated 5.0 K below" in st.message
            expected = model_at(temp).natural_frequencies_hz[int(name[-1]) - 1]
            assert float(values["baseline_hz"]) == pytest.approx(expected, abs=0.02)
        ratio = fresh("ratio")
        assert ratio.level == OK, ratio.message
        assert "ratio" in kv(ratio)
        inputs = kv(fresh("inputs"))
        assert inputs["pipeline.temperature.rejected.nonfinite"] == "1"
    finally:
        h.close()
