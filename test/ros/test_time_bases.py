"""Time bases the FRF monitor node must survive (issue 20, hostile 7), over real Fast DDS: an
earlier time base after a restart from the state file, a backward /clock jump, two rows
stamped far ahead in a row. Launch-free, a fresh Context per test, no sleeps."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from helpers import FrfNodeHarness, spin_until
from helpers import status_values as kv

from wheelset_monitor.config.params import WheelsetParams
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
OK, STALE = b"\x00", b"\x03"
FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 8.0,
    "monitor.baseline_hz": FN,
    "diagnostics_period_s": 0.1,
    "frf_period_s": 0.2,
    "stale_after_s": 1.0,
}


class _Run:
    """Samples for ``publish_run``: ``t``, ``forces``, ``accelerations``."""

    def __init__(self, t: Any, forces: Any, accelerations: Any) -> None:
        self.t, self.forces, self.accelerations = t, forces, accelerations


def _shifted(run: Any, dt: float, s: slice = slice(None)) -> _Run:
    """The samples ``s`` of ``run``, ``dt`` seconds later."""
    return _Run(run.t[s] + dt, run.forces[s], run.accelerations[s])


def test_an_earlier_time_base_after_a_restart_from_the_state_file(
    ros_context: Any, tmp_path: Path
) -> None:
    """A node restarted from its state file, then fed a bag played again from its start (an
    earlier time base): the rows are a new time base (one reset), not rejected forever."""
    state = tmp_path / "state.npz"
    over = {**FAST, "monitor.state_file": str(state), "monitor.state_period_s": 0.5}
    first = _shifted(
        simulate(MODEL, SimulationSpec(duration_s=12.0, seed=2), kinematics=False), 100.0
    )
    h = FrfNodeHarness(ros_context, over)
    try:
        h.publish_run(first)
        h.spin(lambda: h.node.pipeline.estimator.segments >= 4)
    finally:
        h.close()  # destroy_node writes the state file
    assert state.is_file()
    h = FrfNodeHarness(ros_context, over)
    try:
        pipe = h.node.pipeline
        assert pipe.estimator.segments >= 4  # resumed
        again = simulate(MODEL, SimulationSpec(duration_s=12.0, seed=3), kinematics=False)
        h.publish_run(again)  # from t = 0: 100 s before the restored time base
        assert h.node.pipeline.resets == 1
        rows = h.node.pipeline.samples
        rejected = h.node.pipeline.rejected.get("out_of_order", 0)
        # Only the rows held while the jump back was confirmed (1 s) are not counted.
        assert rows >= again.t.size - 2100, (rows, rejected)
        assert rejected == 0
    finally:
        h.close()


def _clock_msg(t: float) -> Any:
    from rosgraph_msgs.msg import Clock

    from wheelset_monitor.signals.messages import seconds_to_stamp_parts

    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = seconds_to_stamp_parts(t)
    return msg


def test_a_backward_clock_jump_does_not_switch_staleness_off(ros_context: Any) -> None:
    """use_sim_time: data while /clock runs, then /clock jumps back 100 s and runs on with no
    input: the statuses go STALE after stale_after_s of the new clock (they stayed OK)."""
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    over = {**FAST, "use_sim_time": True}
    h = FrfNodeHarness(ros_context, over)
    try:
        pub = h.peer.create_publisher(Clock, "/clock", QoSProfile(depth=10))
        assert spin_until(h.executor, lambda: pub.get_subscription_count() > 0, 10.0)
        run = _shifted(
            simulate(MODEL, SimulationSpec(duration_s=6.0, seed=4), kinematics=False), 200.0
        )
        clock = [200.0]

        def tick(dt: float = 0.05) -> None:
            clock[0] += dt
            pub.publish(_clock_msg(clock[0]))

        for i in range(0, run.t.size, 1000):  # the clock follows the data
            s = slice(i, i + 1000)
            h.batch(h.pub_fb, run.t[s], run.forces[s, 0], run.forces[s, 1])
            h.batch(h.pub_ab, run.t[s], run.accelerations[s, 0], run.accelerations[s, 1])
            clock[0] = float(run.t[s][-1]) - 0.05
            tick()
            h.executor.spin_once(timeout_sec=0.0)
        h.spin(lambda: h.node.pipeline.last_t >= float(run.t[-1]) - 1e-9)
        tick()
        st = h.wait_status("inputs", lambda s: s.level != STALE, 10.0)
        assert st.level != STALE
        clock[0] -= 100.0  # the simulation restarted: /clock jumps back, no input follows
        start = len(h.diag)

        def stale_again() -> bool:
            tick()
            st = h.status("inputs", start)
            return st is not None and st.level == STALE

        # 2 s of the new clock (stale_after_s 1 s), 0.05 s per tick; bounded in wall time.
        assert spin_until(h.executor, stale_again, 20.0, step_s=0.01)
        assert clock[0] < 200.0  # told on the new clock, not after the old time came again
    finally:
        h.close()


def test_two_rows_far_ahead_in_a_row_do_not_become_the_time_base(ros_context: Any) -> None:
    """Two rows stamped 50 s ahead, then the stream goes on: the two are rejected as strays,
    the averages are kept (no reset), the verdict stands."""
    h = FrfNodeHarness(ros_context, FAST)
    try:
        run = simulate(MODEL, SimulationSpec(duration_s=20.0, seed=5), kinematics=False)
        n = run.t.size
        h.publish_run(_shifted(run, 0.0, slice(0, n // 2)))
        pipe = h.node.pipeline
        segments = pipe.estimator.segments
        assert segments > 0
        k = n // 2
        t_ahead = run.t[k : k + 2] + 50.0  # two rows 50 s ahead in a row, one batch
        h.batch(h.pub_fb, t_ahead, run.forces[k : k + 2, 0], run.forces[k : k + 2, 1])
        h.batch(
            h.pub_ab, t_ahead, run.accelerations[k : k + 2, 0], run.accelerations[k : k + 2, 1]
        )
        h.publish_run(_shifted(run, 0.0, slice(k, n)))
        pipe = h.node.pipeline
        assert pipe.resets == 0
        assert pipe.estimator.segments > segments  # the averages went on
        assert pipe.last_t < float(run.t[-1]) + 1.0  # the time base is the stream's
        assert h.node.aligner.health.resets == 0, h.node.monitor.rejected_by_reason()
        assert pipe.gaps == 0, (pipe.gaps, pipe.estimator.segments)
        # The two rows of each of the four channels: strays.
        assert h.node.monitor.rejected_by_reason().get("out_of_order", 0) == 8
        st = h.wait_status("mode_1", lambda s: True)
        assert kv(st).get("verdict") == "yes", st.message
        assert st.level == OK, st.message
    finally:
        h.close()


def test_output_only_takes_a_looped_bag_as_a_new_time_base(ros_context: Any) -> None:
    """Accelerations only, then the same 6 s again from their start (a looped bag, a restarted
    simulation): a new time base (one reset), not 12000 of 12000 rows rejected as out of order."""
    h = FrfNodeHarness(ros_context, FAST)
    try:
        run = simulate(MODEL, SimulationSpec(duration_s=6.0, seed=6), kinematics=False)
        h.publish_run(run, forces=False)
        oma = h.node.monitor.oma
        assert oma is not None
        assert h.node.monitor.output_only
        before = oma.samples
        h.publish_run(run, forces=False)  # again from t = 0
        assert oma.resets == 1
        # all but the rows held while the jump back was confirmed (1 s) are taken
        assert oma.samples - before >= run.t.size - 2100, (oma.samples, oma.rejected)
        assert oma.rejected.get("out_of_order", 0) == 0
    finally:
        h.close()
