"""One in-limit spike (1e5 m/s^2 on one accelerometer) no longer takes the verdicts with it
(issue 20, hostile 10): the segments holding it are outliers, left out of the averages; the
modes keep their OK verdict throughout. The FRF monitor node over real Fast DDS."""

from __future__ import annotations

from helpers import FrfNodeHarness
from helpers import status_values as kv

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

MODEL = AssumedModesModel(WheelsetParams())
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.baseline_hz": FN,
    "diagnostics_period_s": 0.05,
    "stale_after_s": 30.0,
}


class _Run:
    def __init__(self, t, forces, accelerations) -> None:  # type: ignore[no-untyped-def]
        self.t, self.forces, self.accelerations = t, forces, accelerations


def test_one_spike_keeps_the_verdicts(ros_context) -> None:  # type: ignore[no-untyped-def]
    h = FrfNodeHarness(ros_context, FAST)
    try:
        run = simulate(MODEL, SimulationSpec(duration_s=56.0, seed=3), kinematics=False)
        a = run.accelerations.copy()
        k = 30 * 2000
        a[k, 0] = 1e5  # within SignalLimits.max_abs_accel_mps2: passes the guard
        h.publish_run(_Run(run.t[:k], run.forces[:k], a[:k]))
        h.wait_status("mode_1", lambda s: kv(s).get("verdict") == "yes" and s.level == b"\x00")
        start = len(h.diag)
        h.publish_run(_Run(run.t[k:], run.forces[k:], a[k:]))
        h.wait_status("mode_1", lambda s: float(kv(s)["data_time_s"]) >= 54.0)
        levels = []
        for arr in h.diag[start:]:
            for st in arr.status:
                if st.name.endswith((": mode_1", ": mode_2")):
                    levels.append((st.level, st.message))
        assert levels
        bad = [x for x in levels if x[0] != b"\x00"]
        assert not bad, f"{len(bad)} of {len(levels)} statuses not OK after the spike: {bad[:3]}"
        inputs = kv(h.status("inputs"))
        assert int(inputs["pipeline.outlier_segments"]) >= 1  # (the window edge may hide it)
    finally:
        h.close()
