"""The FRF monitor node publishes '<node>: diagnosis' over real rclpy when it has a measured
baseline: STALE before the modes' verdicts, then the crack's verdict and candidates; no such
status against the model's baselines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from helpers import FrfNodeHarness
from helpers import status_values as kv

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.crack import CrackedFiniteElementModel
from wheelset_monitor.model.fe import FiniteElementModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

WS = WheelsetParams()
STALE, ERROR = b"\x03", b"\x02"
OVER = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 5.0,
}


def test_node_publishes_the_crack_diagnosis(ros_context, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    f0 = FiniteElementModel(WS, elements=30).natural_frequencies_hz[:2]
    base = tmp_path / "commissioning.json"
    base.write_text(json.dumps({"modes": [
        {"name": "mode_1", "frequency_hz": f0[0], "sigma_hz": 0.02},
        {"name": "mode_2", "frequency_hz": f0[1], "sigma_hz": 0.02},
    ]}))  # fmt: skip
    h = FrfNodeHarness(ros_context, {**OVER, "monitor.baseline_report": str(base)}, "/axle_1")
    try:
        waiting = h.wait_status("diagnosis", lambda s: True, 10.0)
        assert waiting.level == STALE
        assert "waiting" in waiting.message
        model = CrackedFiniteElementModel(WS, None, 30, [(1.0, 0.22)])
        h.publish_run(simulate(model, SimulationSpec(duration_s=24.0, seed=5), kinematics=False))
        st = h.wait_status("diagnosis", lambda s: kv(s).get("verdict") == "crack", 20.0)
        values = kv(st)
        assert st.level == ERROR, st.message
        assert st.hardware_id == WS.id
        assert "inspect" in st.message
        assert float(values["candidate_1_position_m"]) == pytest.approx(1.0, abs=0.12)
        lo, hi = (float(v) for v in values["candidate_1_depth_interval"].split(","))
        assert lo - 0.01 <= 0.22 <= hi + 0.01
        assert values["candidate_1_region"] == "mid-span"
        assert 0.0 < float(values["min_detectable_depth_ratio"]) < 0.2
    finally:
        h.close()


def test_no_diagnosis_status_against_the_models_baselines(ros_context) -> None:  # type: ignore[no-untyped-def]
    h = FrfNodeHarness(ros_context, OVER, "/axle_2")
    try:
        h.wait_status("mode_1", lambda s: True, 10.0)
        h.wait_status("inputs", lambda s: True, 10.0)
        assert h.status("diagnosis") is None
    finally:
        h.close()
