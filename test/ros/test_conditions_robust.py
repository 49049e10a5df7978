"""Operating conditions the FRF monitor node must survive (issue 20, hostile 6 and 8), over real
Fast DDS: condition topics that go on while the signals stopped keep a bounded memory; a
negative speed (running in reverse) is fitted as its magnitude; a speed flapping between 0 and
120 m/s gives no verdict, with its reason."""

from __future__ import annotations

from typing import Any

import pytest
from helpers import FrfNodeHarness
from helpers import status_values as kv

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model import build_model
from wheelset_monitor.model.rotor import kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.conditions import ConditionAverager

MODEL = build_model(WheelsetParams(), ModelParams())
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.update_period_s": 4.0,
    "diagnostics_period_s": 0.2,
    "stale_after_s": 30.0,
}


def test_conditions_going_on_without_signals_keep_a_bounded_memory(ros_context: Any) -> None:
    """Output-only (accelerations for 6 s), then the accelerometers stop while temperature and
    vehicle/twist go on at 20 Hz for 1000 s of data time: the node keeps at most twice its
    window of them (it kept all 20000 of each: 140 MB a day at 100 Hz)."""
    h = FrfNodeHarness(ros_context, FAST)
    try:
        run = simulate(MODEL, SimulationSpec(duration_s=6.0, seed=8), kinematics=False)
        h.publish_run(run, forces=False)
        assert h.node.monitor.output_only
        conditions = h.node.pipeline.conditions.channels
        rate, n = 20.0, 20000
        for k in range(n):
            t = 6.0 + k / rate
            h.condition("temperature", t, 20.0)
            h.condition("vehicle/twist", t, 30.0)
            if k % 100 == 99:  # let the node keep up (best-effort condition topics)
                want = k + 1
                h.spin(lambda w=want: conditions["speed"].samples >= w - 5, 10.0)  # type: ignore[misc]
        h.spin(lambda: conditions["speed"].samples >= n - 5)
        window = ConditionAverager("speed", 4.0, 1.0).keep_s * rate  # samples in the window
        for name in ("temperature", "speed"):
            ch = conditions[name]
            assert ch.samples >= n - 5
            assert ch.buffered <= 2 * window + 2, (name, ch.buffered)
            assert ch.dropped >= ch.samples - ch.buffered
        st = h.wait_status("inputs", lambda s: "pipeline.speed_buffered" in kv(s))
        values = kv(st)
        assert h.node.monitor.oma is not None
        est = h.node.monitor.oma.estimator
        keep_s = est.SPEED_KEEP_S + 4.0 + est.config.speed_horizon_s + est.SPEED_LEAD_S
        assert int(values["pipeline.speed_buffered"]) <= keep_s * rate + 2
        assert int(values["pipeline.speed_samples"]) >= n - 5
    finally:
        h.close()


def _run_at_speed(h: FrfNodeHarness, twist) -> None:  # type: ignore[no-untyped-def]
    """24 s of the turning wheelset at 100 km/h, with ``twist(t)`` published every 0.05 s."""
    run = simulate(MODEL, SimulationSpec(duration_s=24.0, seed=14, speed_mps=kmh(100.0)),
                   kinematics=False)  # fmt: skip
    n = run.t.size
    speed = h.node.pipeline.conditions.channels["speed"]
    sent = 0
    for i in range(0, n, 1000):
        s = slice(i, min(i + 1000, n))
        for t in run.t[s][::100]:
            h.condition("vehicle/twist", t, twist(t))
            sent += 1
        # every twist taken before the samples it covers (the topic is best effort, depth 100)
        h.spin(lambda want=sent: speed.samples >= want, 10.0)  # type: ignore[misc]
        h.batch(h.pub_fb, run.t[s], run.forces[s, 0], run.forces[s, 1])
        h.batch(h.pub_ab, run.t[s], run.accelerations[s, 0], run.accelerations[s, 1])
        h.executor.spin_once(timeout_sec=0.0)
    h.spin(lambda: h.node.pipeline.last_t >= float(run.t[-1]) - 1e-9, 30.0)


def test_running_in_reverse_is_fitted_as_the_speed_magnitude(ros_context: Any) -> None:
    """twist.linear.x = -100 km/h: the whirl pair is fitted as at +100 km/h (the vertical FRF
    is even in the spin rate, docs/rotation.md); it was skipped, biasing the modes by +3.9 %."""
    h = FrfNodeHarness(ros_context, FAST, namespace="/axle_1")
    try:
        v = kmh(100.0)
        _run_at_speed(h, lambda t: -v)
        start = len(h.diag)
        h.spin(lambda: all(
            (st := h.status(n, start)) is not None and kv(st).get("verdict") == "yes"
            for n in ("mode_1", "mode_2")), 10.0)  # fmt: skip
        for k, name in enumerate(("mode_1", "mode_2")):
            st = h.status(name, start)
            values = kv(st)
            assert float(values["speed_mps"]) == pytest.approx(v, rel=1e-6)
            assert values["whirl_fit"] in ("pair", "broadened")
            f = float(values["frequency_hz"])
            assert abs(f - MODEL.natural_frequencies_hz[k]) < 0.2, (name, f, st.message)
            assert st.level == b"\x00", st.message
    finally:
        h.close()


def test_a_speed_flapping_between_0_and_120_gives_no_verdict_with_its_reason(
    ros_context: Any,
) -> None:
    """twist alternating 0 and 120 m/s every 0.1 s: not averaged to 60 m/s; the segments are
    marked inconsistent and the modes get no verdict, saying why."""
    h = FrfNodeHarness(ros_context, FAST, namespace="/axle_1")
    try:
        _run_at_speed(h, lambda t: 120.0 if int(t * 10.0 + 1e-6) % 2 else 0.0)
        start = len(h.diag)
        h.spin(lambda: (st := h.status("mode_1", start)) is not None
               and st.message.startswith("no verdict: speed inconsistent"), 10.0)  # fmt: skip
        st = h.status("mode_1", start)
        assert "0.0-120.0 m/s within one 4 s segment" in st.message, st.message
        assert kv(st)["verdict"] == "held"
        assert h.node.pipeline.conditions.value("speed") is None  # not 60 m/s
        inputs = kv(h.status("inputs", start))
        assert int(inputs["pipeline.speed.inconsistent_segments"]) >= 4
    finally:
        h.close()
