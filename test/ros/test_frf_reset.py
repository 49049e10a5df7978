"""``~/reset`` (std_srvs/Trigger) of the FRF monitor over real Fast DDS (issue 23 item 5): an
ERROR raised by a shifted run stays latched when the data returns to the baseline, and the
acknowledgement through the service releases it to the level the data gives now."""

from __future__ import annotations

from typing import Any

import pytest
from helpers import RUN_NS, FrfNodeHarness, spin_until, status_values

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

pytest.importorskip("rclpy")

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
OK, ERROR = b"\x00", b"\x02"
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.baseline_hz": FN,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 5.0,
}


def test_latched_error_is_acknowledged_through_reset(ros_context: Any) -> None:
    from std_srvs.srv import Trigger

    h = FrfNodeHarness(ros_context, FAST)
    try:
        client = h.peer.create_client(Trigger, f"{RUN_NS}/frf_monitor/reset")
        assert spin_until(h.executor, client.service_is_ready, 10.0)

        def reset() -> Any:
            fut = client.call_async(Trigger.Request())
            h.spin(fut.done)
            return fut.result()

        answer = reset()
        assert (answer.success, answer.message) == (True, "no latched ERROR")
        # A 2 % drop of mode_1: ERROR.
        spec = SimulationSpec(duration_s=24.0, seed=3, mode_scale={1: 0.98})
        h.publish_run(simulate(MODEL, spec, kinematics=False))
        h.wait_status("mode_1", lambda s: s.level == ERROR)
        # Back at the baseline for longer than the memory: the ERROR stays, latched.
        healthy = simulate(
            MODEL, SimulationSpec(duration_s=40.0, seed=4, start_time_s=24.0), kinematics=False
        )
        h.publish_run(healthy)
        end = float(healthy.t[-1])
        st = h.wait_status("mode_1", lambda s: float(status_values(s)["data_time_s"]) >= end - 2.0)
        assert st.level == ERROR
        assert st.message.startswith("large shift latched until reset; now within"), st.message
        assert abs(float(status_values(st)["shift_percent"])) < 0.2  # the data is healthy
        # Acknowledged: released at once (the status is published with the answer).
        answer = reset()
        assert answer.success
        assert answer.message == "acknowledged the latched ERROR of mode_1 OK now"
        st = h.wait_status("mode_1", lambda s: True)
        assert st.level == OK, st.message
        assert st.message.startswith("acknowledged; OK now"), st.message
        assert reset().message == "no latched ERROR"
    finally:
        h.close()
