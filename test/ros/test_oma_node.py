"""The FRF monitor node with accelerations only (issue 11): output-only statuses over Fast DDS."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FrfNodeHarness
from helpers import status_values as kv

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.update_period_s": 4.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 30.0,
}


def test_accelerations_only_give_output_only_estimates(ros_context) -> None:  # type: ignore[no-untyped-def]
    """No force topic at all: the node is not STALE once data came, every mode status names
    method output_only with a frequency near the model's, and the speed is taken from
    vehicle/twist: the turning wheelset at that speed (issue 14), each mode fitted as its
    whirl pair, reported as the at-rest equivalent with both whirls."""
    h = FrfNodeHarness(ros_context, FAST, namespace="/axle_1")
    node = h.node
    try:
        run = simulate(MODEL, SimulationSpec(duration_s=24.0, seed=4, start_time_s=100.0,
                                             speed_mps=30.0), kinematics=False)  # fmt: skip
        assert run.whirl_hz is not None
        h.publish_run(run, forces=False, speed_mps=30.0)  # twist at 20 Hz, ahead of the samples
        assert node.monitor.output_only

        newest = h.status

        def estimated() -> bool:
            st = newest("mode_1")
            return st is not None and kv(st).get("frequency_hz", "nan") != "nan"

        h.spin(estimated, 30.0)
        for k, name in enumerate(("mode_1", "mode_2")):
            st = newest(name)
            values = kv(st)
            assert values["method"] == "output_only"
            err = float(values["frequency_hz"]) - FN[k]
            assert abs(err) < 4.0 * float(values["sigma_hz"]), values
            assert st.level != b"\x03", st.message
            assert float(values["speed_mps"]) == pytest.approx(30.0)
            b, f = run.whirl_hz[k]  # the whirls move with the at-rest equivalent
            tol = 4.0 * float(values["sigma_hz"]) + 0.2
            assert float(values["backward_hz"]) == pytest.approx(b, abs=tol), values
            assert float(values["forward_hz"]) == pytest.approx(f, abs=tol), values
        # 108 km/h: mode_1's pair is resolved, mode_2's is one broadened peak
        assert kv(newest("mode_1"))["whirl_fit"] == "pair"
        assert kv(newest("mode_2"))["whirl_fit"] == "broadened"
        assert float(kv(newest("mode_1"))["speed_mps"]) == pytest.approx(30.0)
        inputs = newest("inputs")
        assert kv(inputs)["pipeline.method"] == "output_only"
        assert inputs.level == b"\x00", inputs.message
        # Live = offline: the monitor the replay builds, fed the same samples, ends with the
        # same estimates bit for bit (speed and accelerations in another interleaving).
        from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings

        offline = build_frf_monitor(monitor_settings(FAST))
        offline.push_condition("speed", run.t[::100], np.full(run.t[::100].size, 30.0))
        for i in range(0, run.t.size, 1000):
            a = run.accelerations[i : i + 1000]
            offline.push("accel_left", run.t[i : i + 1000], a[:, 0])
            offline.push("accel_right", run.t[i : i + 1000], a[:, 1])
        live = node.monitor.active.estimates
        assert [e.frequency_hz for e in offline.active.estimates] == [e.frequency_hz for e in live]
        assert offline.active.fits == node.monitor.active.fits
    finally:
        h.close()
