"""Values that were accepted and killed later (issue 20, hostile 2): a refit period of 1e-300 /
5e-324 s (OverflowError at the first segment), crafted state-file fields (a crash at startup).
The FRF monitor node over real Fast DDS and the real command line."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import REPO, FrfNodeHarness, assert_clean_error, compensated_baseline, run_cli


@pytest.mark.parametrize("value", ["1e-300", "5e-324"])
def test_a_tiny_refit_period_is_refused_in_replay(tmp_path: Path, value: str) -> None:
    proc = run_cli("replay", REPO / "bags" / "commissioning", "-o", tmp_path / "out",
                   "--set", f"monitor.update_period_s={value}")  # fmt: skip
    assert_clean_error(proc, "monitor.update_period_s", ">= 0.001", value)


def test_a_tiny_refit_period_is_refused_at_runtime(ros_context) -> None:  # type: ignore[no-untyped-def]
    from rclpy.parameter import Parameter

    h = FrfNodeHarness(ros_context, {"diagnostics_period_s": 0.2})
    try:
        res = h.node.set_parameters([Parameter("monitor.update_period_s", value=1e-300)])
        assert not res[0].successful
        assert "monitor.update_period_s" in res[0].reason, res[0].reason
        assert h.node.params.current["monitor.update_period_s"] == 1.0
        h.wait_status("inputs", lambda s: True)  # still publishing
    finally:
        h.close()


@pytest.mark.parametrize(
    ("field", "value"), [("levels", {"mode_1": 99}), ("wsum", "x"), ("segments", -1)]
)
def test_crafted_state_file_fields_start_afresh(ros_context, tmp_path: Path, field, value) -> None:  # type: ignore[no-untyped-def]
    """A state file with one crafted field: the node starts afresh and says why (it crashed)."""
    from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings
    from wheelset_monitor.monitor.state import save_state

    state = tmp_path / "state.npz"
    over = {"monitor.state_file": str(state), "diagnostics_period_s": 0.2}
    s = monitor_settings(over)
    save_state(build_frf_monitor(s), state, s.wheelset.id, s.values)
    with np.load(state) as d:
        g, meta = np.array(d["g"]), json.loads(str(d["meta"]))
    meta[field] = value
    np.savez(state, g=g, meta=np.array(json.dumps(meta)))
    h = FrfNodeHarness(ros_context, over)
    try:
        assert h.node.pipeline.estimator.segments == 0  # afresh
        st = h.wait_status("mode_1", lambda s: True)
        assert st.level == b"\x03"
    finally:
        h.close()


def test_a_poisoned_compensated_baseline_set_at_runtime_is_refused(
    ros_context: Any, tmp_path: Path
) -> None:
    """A compensated baseline with ``dof: [1]`` set at runtime: refused with the field named,
    the node answers and runs on (it gave no reply and exited 1)."""
    from rclpy.parameter import Parameter

    doc = json.loads(compensated_baseline(tmp_path).read_text())
    doc["quantities"]["mode_1"]["dof"] = [1]
    bad = tmp_path / "poisoned.json"
    bad.write_text(json.dumps(doc))
    h = FrfNodeHarness(ros_context, {"diagnostics_period_s": 0.2})
    try:
        res = h.node.set_parameters([Parameter("monitor.baseline_report", value=str(bad))])
        assert not res[0].successful
        assert "quantities.mode_1.dof" in res[0].reason, res[0].reason
        h.wait_status("inputs", lambda s: True)  # still publishing
    finally:
        h.close()
