"""The FRF monitor node at speed (issue 14), over real Fast DDS: forces and accelerations of the
simulated turning wheelset with a ``vehicle/twist`` topic; the mode statuses on /diagnostics
carry the speed, the fitted whirl pair and the at-rest equivalent near the simulated truth.
(The output-only node at speed: test_oma_node.py.)"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FrfNodeHarness
from helpers import status_values as kv
from whirl_world import MODEL

from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate

SPEED = kmh(100.0)
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.update_period_s": 4.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 30.0,
}


def test_frf_node_at_speed_reports_the_pair(ros_context) -> None:  # type: ignore[no-untyped-def]
    h = FrfNodeHarness(ros_context, FAST, namespace="/axle_1")
    try:
        spec = SimulationSpec(duration_s=24.0, seed=14, speed_mps=SPEED)
        run = simulate(MODEL, spec, kinematics=False)
        assert run.whirl_hz is not None
        h.publish_run(run, speed_mps=SPEED)  # twist at 20 Hz, ahead of the samples
        start = len(h.diag)

        def fresh(suffix: str):  # type: ignore[no-untyped-def]
            return h.status(suffix, start)

        h.spin(
            lambda: all(
                fresh(n) is not None and kv(fresh(n)).get("verdict") == "yes"
                for n in ("mode_1", "mode_2")
            ),
            10.0,
        )
        for k, (name, tol) in enumerate((("mode_1", 0.1), ("mode_2", 0.2))):
            st = fresh(name)
            values = kv(st)
            assert st.level == b"\x00", st.message
            assert float(values["speed_mps"]) == pytest.approx(SPEED, rel=1e-6)
            # the at-rest equivalent, near the simulated at-rest frequency
            err = float(values["frequency_hz"]) - run.natural_frequencies_hz[k]
            assert abs(err) < min(tol, 4 * float(values["sigma_hz"]) + 0.02), (name, err, values)
            # the pair: both whirls near the simulated ones, their split near the model's
            b, f = run.whirl_hz[k]
            assert float(values["backward_hz"]) == pytest.approx(b, abs=2 * tol)
            assert float(values["forward_hz"]) == pytest.approx(f, abs=2 * tol)
            assert float(values["split_hz"]) == pytest.approx(f - b, abs=4 * tol)
        # 100 km/h: mode_1's split (5.1 Hz) exceeds its bandwidth (3.6 Hz), mode_2's (5.2 Hz)
        # does not (7.7 Hz)
        assert kv(fresh("mode_1"))["whirl_fit"] == "pair"
        assert kv(fresh("mode_2"))["whirl_fit"] == "broadened"
        assert np.isfinite(h.node.pipeline.conditions.value("speed"))
    finally:
        h.close()
