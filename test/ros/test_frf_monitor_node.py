"""The FRF monitor node over real Fast DDS: launch-free, a fresh Context per test, no sleeps."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import RUN_NS, FrfNodeHarness, spin_until
from rclpy.context import Context

from wheelset_monitor.config.params import WheelsetParams, default_config_path
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.pipeline import FrfMonitorParams, FrfMonitorPipeline
from wheelset_monitor.signals.messages import seconds_to_stamp_parts

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
FN = [float(f) for f in MODEL.natural_frequencies_hz[:2]]
OK, WARN, ERROR, STALE = b"\x00", b"\x01", b"\x02", b"\x03"

FAST = {
    "frf.memory_s": 20.0,
    "monitor.min_averaging_s": 16.0,
    "monitor.baseline_hz": FN,
    "diagnostics_period_s": 0.2,
    "frf_period_s": 0.2,
    "stale_after_s": 1.0,
}


Harness = FrfNodeHarness  # the node under test and a peer (test/helpers.py)


def kv(status: Any) -> dict[str, str]:
    return {v.key: v.value for v in status.values}


@pytest.fixture
def harness(ros_context: Context) -> Iterator[FrfNodeHarness]:
    h = Harness(ros_context, FAST)
    yield h
    h.close()


def test_batches_ok_then_shift_flagged_then_stale(harness: FrfNodeHarness) -> None:
    h = harness
    healthy = simulate(MODEL, SimulationSpec(duration_s=24.0, seed=1), kinematics=False)
    h.publish_run(healthy)
    st = h.wait_status("mode_1", lambda s: kv(s).get("verdict") == "yes")
    assert st.level == OK, st.message
    assert st.hardware_id == WS.id
    values = kv(st)
    for key in ("frequency_hz", "baseline_hz", "shift_hz", "shift_percent", "sigma_hz"):
        assert key in values
    # Within 3.3 of its own sigma (test_statistics: sigma_hz is honest) of the simulated value.
    assert abs(float(values["frequency_hz"]) - FN[0]) < 3.3 * float(values["sigma_hz"])
    assert float(values["baseline_hz"]) == pytest.approx(FN[0])
    assert 0.0 < float(values["sigma_hz"]) < 0.1
    assert 0.01 < float(values["damping_ratio"]) < 0.03
    assert float(values["coherence"]) > 0.9
    assert h.status("mode_2").level == OK
    # A status array published just before the last batch was processed may still be in
    # flight: wait (bounded) for one that has counted every row, then check it.
    n_rows = str(healthy.t.size)
    inputs = h.wait_status("inputs", lambda s: kv(s).get("pipeline.rows") == n_rows)
    assert inputs.level == OK, inputs.message
    # The FRF for plotting: N x 19 labelled columns, the peak of |H11| near mode_1.
    h.spin(lambda: len(h.frf) > 0)
    msg = h.frf[-1]
    assert msg.layout.dim[1].label.split(",")[:4] == [
        "frequency_hz",
        "h11_mag",
        "h11_phase",
        "h11_coh",
    ]
    data = np.array(msg.data).reshape(msg.layout.dim[0].size, 19)
    band = (data[:, 0] > 30) & (data[:, 0] < 300)
    ref = MODEL.frf_matrix(data[band, 0], [WS.left_wheel_x, WS.right_wheel_x], "accelerance")
    for col, (i, j) in zip((1, 4, 7, 10), ((0, 0), (0, 1), (1, 0), (1, 1)), strict=True):
        rel = np.abs(data[band, col] - np.abs(ref[:, i, j])) / np.abs(ref[:, i, j]).max()
        assert np.median(rel) < 0.03, (i, j)

    # A 2 % drop of mode_1: with a 20 s memory it is flagged after 40 s of new data.
    shifted = simulate(
        MODEL,
        SimulationSpec(duration_s=40.0, seed=2, start_time_s=24.0, mode_scale={1: 0.98}),
        kinematics=False,
    )
    h.publish_run(shifted)
    st = h.wait_status("mode_1", lambda s: s.level in (WARN, ERROR))
    # Once all 40 s are in (20 s memory: the healthy data's weight is down to about 2 %), the
    # shift is the simulated -2 %, within 3.3 sigma and that remaining weight (0.05 %).
    end = float(shifted.t[-1])
    st = h.wait_status("mode_1", lambda s: float(kv(s)["data_time_s"]) >= end - 2.0)
    assert st.level == ERROR, st.message
    pct = float(kv(st)["shift_percent"])
    sigma_pct = 100.0 * float(kv(st)["sigma_hz"]) / FN[0]
    assert abs(pct + 2.0) < 3.3 * sigma_pct + 0.05, (pct, sigma_pct)
    assert h.status("mode_2").level == OK

    # Inputs stop: every status goes STALE on the node clock, except the raised ERROR, which
    # stays visible as ERROR with the age of the last input (issue 20).
    st = h.wait_status("inputs", lambda s: s.level == STALE, timeout=10.0)
    arr = h.diag[-1]
    levels = {s.name.rsplit(": ", 1)[1]: s.level for s in arr.status}
    # the diagnosis of the held ERROR is held too (a crack at mid-span explains -2 %)
    assert levels == {
        "inputs": STALE,
        "mode_1": ERROR,
        "mode_2": STALE,
        "diagnosis": ERROR,
    }, levels
    st = h.status("mode_1")
    assert st.message.startswith("ERROR held, stale: no input for "), st.message
    assert "large shift" in st.message
    assert float(kv(st)["stale_age_s"]) >= 1.0


def test_frf_estimate_is_computed_only_while_subscribed(harness: FrfNodeHarness) -> None:
    """Without a subscriber the node computes no ``frf/estimate`` table (about 4 ms each, a
    tenth of the node's cost at speed); a subscriber matched later gets the current one."""
    from std_msgs.msg import Float64MultiArray

    h = harness
    for sub in list(h.peer.subscriptions):
        if sub.topic_name.endswith("/frf/estimate"):
            h.peer.destroy_subscription(sub)
    h.spin(lambda: h.node.pub_frf.get_subscription_count() == 0)
    h.publish_run(simulate(MODEL, SimulationSpec(duration_s=12.0, seed=3), kinematics=False))
    est = h.node.pipeline.frf()
    assert est is not None
    assert est.segments > 0
    # Several frf_period_s ticks pass (diagnostics and frf/estimate share the 0.2 s period).
    seen = len(h.diag)
    h.spin(lambda: len(h.diag) >= seen + 3)
    assert h.node._published_segments == -1  # no table computed
    got: list[Any] = []
    h.peer.create_subscription(Float64MultiArray, "frf/estimate", got.append, 10)
    h.spin(lambda: len(got) > 0)
    assert h.node._published_segments == est.segments
    assert got[-1].layout.dim[1].size == 19


def test_per_sample_messages_match_the_core_pipeline(ros_context: Context) -> None:
    over = FAST | {"sample_rate_hz": 500.0, "frf.segment_s": 2.0, "frf.fmax_hz": 250.0}
    h = Harness(ros_context, over)
    try:
        run = simulate(
            MODEL,
            SimulationSpec(duration_s=2.6, sample_rate_hz=500.0, force_band_hz=(5.0, 240.0)),
            kinematics=False,
        )
        wr, imu = h.Wrench(), h.Imu()
        for k in range(run.t.size):
            sec, nsec = seconds_to_stamp_parts(float(run.t[k]))
            for msg in (wr, imu):
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            for j, side in enumerate(("left", "right")):
                wr.wrench.force.z = float(run.forces[k, j])
                h.pub_f[side].publish(wr)
                imu.linear_acceleration.z = float(run.accelerations[k, j])
                h.pub_a[side].publish(imu)
            if k % 50 == 0:
                h.executor.spin_once(timeout_sec=0.0)
        last = float(run.t[-1])
        h.spin(lambda: h.node.pipeline.last_t >= last - 1e-9)
        # The stamps went through ROS time (ns): compare with the core fed the same times.
        parts = [seconds_to_stamp_parts(float(x)) for x in run.t]
        t = np.array([float(sec) + float(nsec) * 1e-9 for sec, nsec in parts])
        core = FrfMonitorPipeline(h.node.pipeline.params)
        core.push(t, run.forces, run.accelerations)
        mine, ref = h.node.pipeline.frf(), core.frf()
        assert mine is not None
        assert ref is not None
        assert mine.segments == ref.segments == 1
        np.testing.assert_array_equal(mine.h1, ref.h1)
        h.spin(lambda: len(h.frf) > 0)
        st = h.wait_status("inputs", lambda s: kv(s).get("pipeline.rows") == str(run.t.size))
        assert st.level == OK
        assert kv(st)["rejected"] == "0"
    finally:
        h.close()


def test_bad_inputs_counted_and_good_data_kept(harness: FrfNodeHarness) -> None:
    h = harness
    run = simulate(MODEL, SimulationSpec(duration_s=6.0, seed=3), kinematics=False)
    q, a = run.forces.copy(), run.accelerations.copy()
    q[100, 0] = np.nan  # one NaN force sample: its row is lost, nothing else
    n = run.t.size
    # A malformed batch (wrong labels) on acceleration/batch, then good data.
    h.batch(h.pub_ab, run.t[:10], a[:10, 0], a[:10, 1], label="t,a,b")
    start = len(h.diag)
    for i in range(0, n, 1000):
        s = slice(i, i + 1000)
        h.batch(h.pub_fb, run.t[s], q[s, 0], q[s, 1])
        h.batch(h.pub_ab, run.t[s], a[s, 0], a[s, 1])
    h.spin(lambda: h.node.pipeline.last_t >= run.t[-1] - 1e-9)
    st = h.wait_status("inputs", lambda s: kv(s).get("pipeline.rows") == str(n - 1))
    values = kv(st)
    assert values[f"malformed.{RUN_NS}/acceleration/batch"] == "1"
    assert values["force_left.rejected.nonfinite"] == "1"
    assert int(values["rejected"]) >= 2
    # The NaN splits the stream: the partial segment before it is dropped, averaging goes on.
    assert values["pipeline.gaps"] == "1"
    assert int(values["pipeline.segments"]) == 1
    levels = [s.level for arr in h.diag[start:] for s in arr.status if s.name.endswith(": inputs")]
    assert ERROR in levels  # the period that saw the malformed message
    # Later periods with no new rejections: back to OK; the node kept running.
    h.wait_status("inputs", lambda s: s.level == OK)


def test_input_is_taken_every_input_period_s(harness: FrfNodeHarness) -> None:
    """The input thread takes what arrived at most every ``input_period_s`` (the harness sets
    0.1 s for its step-by-step exchanges; the default, 0.5 s, in test_samples)."""
    waiter = harness.node._taker._waiter
    assert waiter is not None
    assert waiter.min_period_s == harness.node.params.current.input_period_s == 0.1


def test_only_unusable_messages_make_the_modes_stale(harness: FrfNodeHarness) -> None:
    """A sensor that keeps sending NaN must not keep the last verdicts looking current."""
    h = harness
    run = simulate(MODEL, SimulationSpec(duration_s=5.0, seed=6), kinematics=False)
    h.publish_run(run)
    # 5 s of data: no verdict yet, so STALE (never OK) with its reason, but not "stale" input
    st = h.wait_status("mode_1", lambda s: "stale" not in s.message)
    assert st.level == STALE, st.message
    t0 = float(run.t[-1])
    k = [0]
    # The inputs status is WARN for samples rejected since the last status: one published
    # while the NaN batches go on says so (statuses come every diagnostics period, blocks of
    # input every input_period_s: look at every status received, not the newest).
    start = len(h.diag)
    name = f"{h.namespace}/frf_monitor: inputs"

    def warned() -> list[Any]:
        return [st for arr in h.diag[start:] for st in arr.status
                if st.name == name and st.level in (WARN, ERROR)]  # fmt: skip

    def nan_batch_then_check() -> bool:
        k[0] += 1
        t = t0 + (k[0] * 10 + np.arange(10)) / 2000.0
        bad = np.full(10, np.nan)
        n = h.node.monitor.arrivals
        h.batch(h.pub_fb, t, run.forces[:10, 0], run.forces[:10, 1])
        h.batch(h.pub_ab, t, bad, bad)
        assert spin_until(h.executor, lambda: h.node.monitor.arrivals >= n + 2, 5.0)
        mode = h.status("mode_1")
        stale = mode is not None and mode.level == STALE and "no usable input" in mode.message
        return stale and bool(warned())

    h.spin(nan_batch_then_check, timeout=15.0)
    assert "no usable input" in h.status("mode_1").message
    assert h.status("mode_2").level == STALE
    inputs = warned()[-1]  # messages do arrive: the inputs say what is wrong
    assert int(kv(inputs)["accel_left.rejected.nonfinite"]) > 0
    assert "nonfinite" in inputs.message, inputs.message


def test_lagging_per_sample_copies_are_rejected_and_a_loop_still_resets(
    harness: FrfNodeHarness,
) -> None:
    """The live failure: the same signals as batches and, 3 s behind (more than
    align_horizon_s), as per-sample messages. The lagging copies are rejected as out_of_order
    and every batch row is kept, with no reset; played again from the start (a looped bag),
    the aligner and the pipeline reset once each."""
    from wheelset_monitor.ros.frf_monitor_node import CHANNELS

    h = harness
    run = simulate(MODEL, SimulationSpec(duration_s=6.0, seed=8), kinematics=False)
    q, a = run.forces, run.accelerations
    n, lag = run.t.size, 6000
    wrench, imu = h.Wrench(), h.Imu()

    def per_sample(i: int) -> None:
        sec, ns = seconds_to_stamp_parts(float(run.t[i]))
        for side, c in (("left", 0), ("right", 1)):
            wrench.header.stamp.sec, wrench.header.stamp.nanosec = sec, ns
            wrench.wrench.force.z = float(q[i, c])
            h.pub_f[side].publish(wrench)
            imu.header.stamp.sec, imu.header.stamp.nanosec = sec, ns
            imu.linear_acceleration.z = float(a[i, c])
            h.pub_a[side].publish(imu)

    copies = 0
    node = h.node
    for i in range(0, n, 200):  # each batch pair taken, then the lagging copies
        s = slice(i, i + 200)
        arrivals = node.monitor.arrivals
        h.batch(h.pub_fb, run.t[s], q[s, 0], q[s, 1])
        h.batch(h.pub_ab, run.t[s], a[s, 0], a[s, 1])
        h.spin(lambda: node.monitor.arrivals >= arrivals + 2)  # noqa: B023
        if i >= lag:
            arrivals = node.monitor.arrivals
            per_sample(i - lag + copies // 4)
            copies += 4
            h.spin(lambda: node.monitor.arrivals >= arrivals + 4)  # noqa: B023
    health = node.aligner.health
    h.spin(lambda: h.node.pipeline.last_t >= run.t[-1] - 1e-9)
    assert copies >= 60
    assert health.resets == 0
    assert h.node.pipeline.samples == n  # every batch row
    assert h.node.pipeline.resets == 0
    st = h.wait_status("inputs", lambda s: kv(s)["pipeline.rows"] == str(n))
    assert kv(st)["aligner.resets"] == "0"
    rejected = sum(int(kv(st)[f"{c}.rejected.out_of_order"]) for c in CHANNELS)
    assert node.aligner.held == dict.fromkeys(CHANNELS, 1)  # the last copies: no batch after
    assert rejected == copies - 4
    # The same run again from t = 0: a loop, confirmed and reset once.
    h.publish_run(run, block=200)
    assert health.resets == 1
    assert h.node.pipeline.resets == 1
    assert h.node.pipeline.samples > n


def test_unequal_rates_and_one_channel_missing(harness: FrfNodeHarness) -> None:
    h = harness
    run = simulate(MODEL, SimulationSpec(duration_s=3.0, seed=4), kinematics=False)
    q, a = run.forces, run.accelerations
    # Forces at 2 kHz, accelerations at 1 kHz (every other sample): rows at 1 kHz.
    for i in range(0, run.t.size, 1000):  # batches shorter than align_horizon_s
        s = slice(i, i + 1000)
        h.batch(h.pub_fb, run.t[s], q[s, 0], q[s, 1])
        h.batch(h.pub_ab, run.t[s][::2], a[s, 0][::2], a[s, 1][::2])
    h.spin(lambda: h.node.pipeline.samples >= run.t.size // 2 - 2)
    st = h.wait_status("inputs", lambda s: int(kv(s)["pipeline.rate_mismatch"]) > 0)
    assert st.level == WARN
    # Both happen (unmatched force samples are rejected, rows come at 1 kHz): the status names
    # the one of this period, rejections first, in its exact words.
    assert re.fullmatch(
        r"\d+ samples rejected \(unmatched \d+\)|row spacing differs from 1 / sample_rate_hz",
        st.message,
    ), st.message
    assert int(kv(st)["force_left.rejected.unmatched"]) > 1000
    assert h.node.pipeline.frf() is None  # no segment from rows at the wrong rate
    # One channel missing (no right acceleration): no rows; the waiting samples expire.
    rows_before = h.node.pipeline.samples
    later = run.t + 10.0
    h.batch(h.pub_fb, later, q[:, 0], q[:, 1])
    imu = h.Imu()
    for k in range(0, later.size, 4):
        imu.header.stamp.sec, imu.header.stamp.nanosec = seconds_to_stamp_parts(float(later[k]))
        imu.linear_acceleration.z = float(a[k, 0])
        h.pub_a["left"].publish(imu)
    health = h.node.aligner.health
    h.spin(lambda: health.channels["accel_left"].rejected.get("expired", 0) > 0)
    assert health.channels["force_left"].rejected.get("expired", 0) > 0
    assert h.node.pipeline.samples == rows_before
    st = h.wait_status("inputs", lambda s: int(kv(s)["force_left.rejected.expired"]) > 0)
    assert st.level == WARN


def test_runtime_parameters_refused_or_applied(harness: FrfNodeHarness) -> None:
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    h = harness
    client = h.peer.create_client(SetParameters, f"{RUN_NS}/frf_monitor/set_parameters")
    h.spin(client.service_is_ready)
    for name, value, why in (
        # Outside the descriptor's range: refused by rclpy itself, with its reason (issue 24).
        ("frf.overlap", 1.5, "out of range Min: 0.0, Max: 0.95, value: 1.5"),
        ("frf.memory_s", 1e9, "out of range Min: 0.0, Max: 86400.0"),
        # In range, refused by the node's build, with its reason.
        ("monitor.warn_sigma", 9.0, "error_sigma"),
        ("tracker.prior_hz", [90.0], "2 numbers"),
        ("sample_rate_hz", 300.0, "search band"),
        # Issue 9: MemoryError at build time before; refused with the reason now.
        ("frf.segment_s", 500.0, "memory"),
    ):
        fut = client.call_async(
            SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        )
        h.spin(fut.done)
        res = fut.result().results[0]
        assert not res.successful
        assert name in res.reason
        assert why in res.reason
    assert h.node.get_parameter("frf.overlap").value == 0.5
    # Data in the averages before the accepted change ...
    run = simulate(MODEL, SimulationSpec(duration_s=6.0, seed=9), kinematics=False)
    h.publish_run(run, block=500)
    before = h.node.pipeline
    assert before.samples == run.t.size
    assert before.frf() is not None
    assert before.estimator.estimate() is not None
    fut = client.call_async(
        SetParameters.Request(
            parameters=[Parameter("monitor.warn_sigma", value=5.0).to_parameter_msg()]
        )
    )
    h.spin(fut.done)
    assert fut.result().results[0].successful
    assert h.node.pipeline.params.detector.warn_sigma == 5.0
    # ... restarts them (README: "an accepted runtime parameter change restarts the averages"):
    # a new pipeline with no samples and no FRF, then the next data averaged from scratch.
    assert h.node.pipeline is not before
    assert h.node.pipeline.samples == 0
    assert h.node.pipeline.frf() is None
    later = simulate(
        MODEL, SimulationSpec(duration_s=4.5, seed=10, start_time_s=20.0), kinematics=False
    )
    h.publish_run(later, block=500)
    assert h.node.pipeline.samples == later.t.size


def test_use_sim_time_staleness_follows_clock(ros_context: Context) -> None:
    """Under use_sim_time the diagnostics timer and staleness run on /clock, deterministically."""
    from rosgraph_msgs.msg import Clock

    h = Harness(ros_context, FAST | {"use_sim_time": True, "stale_after_s": 2.0})
    try:
        pub = h.peer.create_publisher(Clock, "/clock", 10)
        h.spin(lambda: pub.get_subscription_count() > 0)
        sim = [500.0]

        def advance(dt: float) -> None:
            sim[0] += dt
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = seconds_to_stamp_parts(sim[0])
            pub.publish(msg)

        def tick_until(pred: Callable[[Any], bool], dt: float) -> Any:
            """Advance /clock by dt (> the 0.2 s period), wait for that period's status."""
            for _ in range(40):
                n = len(h.diag)
                advance(dt)

                def published(n: int = n) -> bool:
                    return len(h.diag) > n

                assert spin_until(h.executor, published, 10.0)
                st = h.status("inputs", n)
                if st is not None and pred(st):
                    return st
            raise AssertionError("no such status within 40 clock steps")

        advance(0.0)
        run = simulate(MODEL, SimulationSpec(duration_s=1.0, seed=9), kinematics=False)
        h.publish_run(run)
        # Data arrived at sim time ~500: the next status is not stale ...
        st = tick_until(lambda s: True, 0.25)
        assert st.level != STALE
        assert h.diag[-1].header.stamp.sec >= 500
        # ... until 2 s of sim time pass without input (wall time is irrelevant).
        t_data = sim[0]
        tick_until(lambda s: s.level == STALE, 0.25)
        assert 2.0 <= sim[0] - t_data <= 3.0
    finally:
        h.close()


def _run_node(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.run(
        [exe, "--ros-args", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=tmp_path,
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["-p", "frf.segment_s:=-1.0"], "parameter frf.segment_s"),
        (["-p", "monitor.baseline_report:=/nonexistent/report.json"], "report.json: cannot"),
        (["-p", "wheelset.gear_position:=9.0"], "parameter wheelset.gear_position"),
        (["-p", "diagnostics_period_s:=2.0"], "parameter diagnostics_period_s: must be <= 1"),
    ],
)
def test_bad_parameter_at_startup_exits_1_with_one_error_line(
    args: list[str], needle: str, tmp_path: Path
) -> None:
    proc = _run_node(["--params-file", str(default_config_path()), *args], tmp_path)
    assert proc.returncode == 1, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), lines
    assert needle in lines[0]


def test_params_from_flat_match_node_defaults() -> None:
    """The node declares the core's parameters, and beyond them only the model's and its own
    (node-level); defaults build the same pipeline."""
    from wheelset_monitor.monitor.params import SCHEMA
    from wheelset_monitor.monitor.pipeline import PARAMETERS as CORE

    assert set(CORE.names) <= set(SCHEMA.names)
    extra = set(SCHEMA.names) - set(CORE.names)
    node_level = {"align_horizon_s", "align_tolerance_s", "diagnostics_period_s"}
    node_level |= {"frf_period_s", "input_period_s", "qos_depth", "stale_after_s"}
    node_level |= {"monitor.method"}
    node_level |= {"monitor.state_file", "monitor.state_period_s"}
    node_level |= {"autostart"}
    outside = {n for n in extra if n.split(".")[0] not in ("wheelset", "model", "oma")}
    assert outside == node_level, outside ^ node_level
    p = FrfMonitorParams.from_flat({})
    assert p.priors[0].frequency_hz == pytest.approx(FN[0])
    assert p.baselines["mode_1"].source == "model"
