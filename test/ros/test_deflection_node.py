"""The deflection node over real Fast DDS: launch-free, a fresh Context per test, no sleeps."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from helpers import spin_until
from numpy.typing import NDArray
from rclpy.context import Context

from wheelset_monitor.config.params import WheelsetParams, default_config_path
from wheelset_monitor.deflection import (
    DeflectionOptions,
    DeflectionPipeline,
    batch_labels,
)
from wheelset_monitor.model.modal import AssumedModesModel
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout, seconds_to_stamp_parts

WS = WheelsetParams()
MODEL = AssumedModesModel(WS)
X3 = [WS.left_wheel_x, WS.right_wheel_x, WS.gear_position]
FS = 2000.0
F = NDArray[np.float64]


class Harness:
    """The node under test plus a test node publishing forces and collecting outputs."""

    def __init__(self, ctx: Context, overrides: dict[str, Any] | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from wheelset_monitor.ros.common import signal_qos
        from wheelset_monitor.ros.deflection_node import DeflectionNode

        params = [Parameter(k, value=v) for k, v in (overrides or {}).items()]
        self.node = DeflectionNode(context=ctx, parameter_overrides=params)
        self.peer = Node("peer", context=ctx)
        qos = signal_qos(20000)
        self.pub_l = self.peer.create_publisher(WrenchStamped, "contact_force/left", qos)
        self.pub_r = self.peer.create_publisher(WrenchStamped, "contact_force/right", qos)
        self.pub_b = self.peer.create_publisher(Float64MultiArray, "contact_force/batch", qos)
        self.wheels: list[Any] = []
        self.bending: list[Any] = []
        self.batches: list[Any] = []
        self.profiles: list[Any] = []
        self.diag: list[Any] = []
        self.peer.create_subscription(JointState, "deflection/wheels", self.wheels.append, qos)
        self.peer.create_subscription(JointState, "deflection/bending", self.bending.append, qos)
        self.peer.create_subscription(
            Float64MultiArray, "deflection/batch", self.batches.append, qos
        )
        self.peer.create_subscription(JointState, "deflection/profile", self.profiles.append, qos)
        self.peer.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self._wrench = WrenchStamped
        self._array = Float64MultiArray
        assert spin_until(
            self.executor,
            lambda: (
                self.pub_b.get_subscription_count() > 0
                and self.pub_l.get_subscription_count() > 0
                and self.pub_r.get_subscription_count() > 0
                and self.node.pub_batch.get_subscription_count() > 0
                and self.node.pub_wheels.get_subscription_count() > 0
            ),
            10.0,
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()

    def spin(self, cond: Callable[[], bool], timeout: float = 20.0) -> None:
        assert spin_until(self.executor, cond, timeout), "timed out"

    def send_sample(self, side: str, t: float, value: float) -> None:
        msg = self._wrench()
        msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp_parts(t)
        msg.wrench.force.z = float(value)
        (self.pub_l if side == "left" else self.pub_r).publish(msg)

    def send_batch(self, t: F, q1: F, q2: F, label: str = "t,left,right") -> None:
        msg = self._array()
        fill_batch_layout(msg, len(t), label)
        msg.data = batch_data(t, q1, q2).tolist()
        self.pub_b.publish(msg)

    def batch_rows(self) -> F:
        return np.vstack([np.asarray(m.data).reshape(-1, 19) for m in self.batches])

    def inputs_status(self) -> Any:
        name = f"{self.node.get_fully_qualified_name()}: inputs"
        for arr in reversed(self.diag):
            for st in arr.status:
                if st.name == name:
                    return st
        return None


@pytest.fixture
def harness(ros_context: Context) -> Iterator[Harness]:
    h = Harness(ros_context)
    yield h
    h.close()


def _tone(
    f: float, load: tuple[float, float], dur: float = 2.5, ramp: float = 0.8
) -> tuple[F, F, F]:
    t = np.arange(int(dur * FS)) / FS
    env = np.where(t < ramp, 0.5 - 0.5 * np.cos(np.pi * t / ramp), 1.0)
    u = env * np.cos(2 * np.pi * f * t)
    return t, load[0] * u, load[1] * u


def _amplitudes(t: F, y: F, f: float, t_from: float) -> complex:
    sel = t >= t_from
    basis = np.stack([np.cos(2 * np.pi * f * t[sel]), np.sin(2 * np.pi * f * t[sel])], axis=1)
    c = np.linalg.lstsq(basis, y[sel], rcond=None)[0]
    return complex(c[0] - 1j * c[1])


LOADS = {"symmetric": (1.0, 1.0), "antisymmetric": (1.0, -1.0), "left only": (1.0, 0.0)}


def test_batch_sinusoids_match_the_model_frf(harness: Harness) -> None:
    """20-280 Hz through the node (batch topic): displacement and bending moment at both
    wheels and the gear within 1 % and 1 degree of the model's FRF."""
    labels = batch_labels()
    pos = [labels.index(f"{s}.position") for s in ("left_wheel", "right_wheel", "gear")]
    mom = [labels.index(f"{s}.effort") for s in ("left_wheel", "right_wheel", "gear")]
    start = 0.0
    for load_name, load in LOADS.items():
        for f in (20.0, 55.0, 89.5, 140.0, 191.0, 240.0, 280.0):
            t, q1, q2 = _tone(f, load)
            t = t + start
            start = t[-1] + 1.0  # gap: the node restarts for each tone
            harness.batches.clear()
            for k in range(0, t.size, 1000):
                harness.send_batch(t[k : k + 1000], q1[k : k + 1000], q2[k : k + 1000])
            n_want = 19 * t.size

            def all_rows(n: int = n_want) -> bool:
                return sum(len(m.data) for m in harness.batches) == n

            harness.spin(all_rows)
            rows = harness.batch_rows()
            np.testing.assert_array_equal(rows[:, 0], t)
            for cols, want in (
                (pos, MODEL.frf([f], X3, load)[0]),
                (mom, MODEL.moment_frf([f], X3, load)[0]),
            ):
                got = np.array([_amplitudes(t - t[0], rows[:, c], f, 1.5) for c in cols])
                ratio = got / want
                assert np.abs(np.abs(ratio) - 1).max() < 0.01, (load_name, f, ratio)
                assert np.abs(np.angle(ratio, deg=True)).max() < 1.0, (load_name, f, ratio)


def test_per_sample_input_gives_per_sample_output_equal_to_the_core(harness: Harness) -> None:
    """Per-sample WrenchStamped in, JointState out, stamped with the sample times, the same
    numbers as the core pipeline (the offline replay's code path)."""
    n = 400
    rng = np.random.default_rng(4)
    t = 10.0 + np.arange(n) / FS
    q = 1e5 + 3000.0 * rng.standard_normal((2, n))
    for i in range(n):
        harness.send_sample("left", t[i], q[0, i])
        harness.send_sample("right", t[i], q[1, i])
        if i % 50 == 0:
            harness.executor.spin_once(timeout_sec=0)
    harness.spin(lambda: len(harness.wheels) == n and len(harness.bending) == n)
    core = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=0.1)).process(
        t, q[0], q[1]
    )
    stamps = np.array([m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in harness.wheels])
    np.testing.assert_allclose(stamps, t, atol=1e-9)
    assert list(harness.wheels[0].name) == ["left_wheel", "right_wheel", "gear"]
    for msgs, fields in (
        (harness.wheels, ("position", "velocity", "effort")),
        (harness.bending, ("bending_position", "bending_velocity", "bending_effort")),
    ):
        for attr, field in zip(("position", "velocity", "effort"), fields, strict=True):
            got = np.array([list(getattr(m, attr)) for m in msgs])
            want = getattr(core, field)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())
    # The profile: 10 per second of data time (the default), at the configured stations.
    harness.spin(lambda: len(harness.profiles) == len(core.profile))
    assert len(core.profile) == 2
    prof = np.array([list(m.position) for m in harness.profiles])
    np.testing.assert_allclose(prof, core.profile.position, rtol=1e-12)
    assert harness.profiles[0].name[0] == "x=0.0000"


def test_per_sample_output_stamps_equal_epoch_input_stamps_to_the_nanosecond(
    harness: Harness,
) -> None:
    """ROS time near 1.8e9 s: a float holds it only to 0.24 us, the stamps must still match."""
    n = 200
    parts = [divmod(1_797_000_000_123_456_789 + k * 500_000, 1_000_000_000) for k in range(n)]
    for i, (sec, nsec) in enumerate(parts):
        for side, pub in (("left", harness.pub_l), ("right", harness.pub_r)):
            msg = harness._wrench()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
            msg.wrench.force.z = 1e5 + 1e3 * (i % 7) + (side == "left")
            pub.publish(msg)
    harness.spin(lambda: len(harness.wheels) == n and len(harness.bending) == n)
    harness.spin(lambda: len(harness.profiles) >= 1)
    for msgs in (harness.wheels, harness.bending):
        got = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs]
        assert got == parts
    for m in harness.profiles:
        assert (m.header.stamp.sec, m.header.stamp.nanosec) in parts


def test_static_load_and_noise_ten_simulated_minutes_through_the_node(harness: Harness) -> None:
    """10 minutes at 2 kHz as batch messages: no drift, mean elastic deflection = inertia
    relief, nothing lost."""
    rng = np.random.default_rng(8)
    static = 1e5
    n_msg, n_per = 200, 6000
    labels = batch_labels()
    el = [labels.index(f"{s}.bending_position") for s in ("left_wheel", "right_wheel", "gear")]
    sums = np.zeros(3)
    count = 0
    first_last = []
    drained = 0
    for k in range(n_msg):
        t = (k * n_per + np.arange(n_per)) / FS
        q = static + 5000.0 * rng.standard_normal((2, n_per))
        harness.send_batch(t, q[0], q[1])
        if k % 10 == 9 or k == n_msg - 1:

            def received(k: int = k, d: int = drained) -> bool:
                return d + len(harness.batches) == k + 1

            harness.spin(received, 30.0)
            drained += len(harness.batches)
            for m in harness.batches:
                rows = np.asarray(m.data).reshape(-1, 19)
                count += rows.shape[0]
                if count > 60 * FS:  # skip the first minute
                    sums += rows[:, el].sum(axis=0)
                first_last.append(rows[:, el].mean(axis=0))
            harness.batches.clear()
    assert count == n_msg * n_per  # lossless
    mean = sums / (count - 60 * FS)
    want = MODEL.static_elastic_profile(X3, (static, static))
    np.testing.assert_allclose(mean, want, rtol=2e-3)
    np.testing.assert_allclose(first_last[-1], first_last[1], rtol=5e-3)


def test_bad_inputs_counted_and_good_data_kept(harness: Harness) -> None:
    t = 5.0 + np.arange(40) / FS
    good = 0
    for i in range(t.size):
        if i == 10:
            harness.send_sample("left", t[i], float("nan"))  # rejected, partner unmatched
            harness.send_sample("right", t[i], 1.0)
            continue
        harness.send_sample("left", t[i], 1000.0)
        harness.send_sample("right", t[i], 1000.0)
        good += 1
        if i == 20:
            harness.send_sample("left", t[i], 5.0)  # duplicate stamp
            harness.send_sample("left", t[i - 5], 5.0)  # out of order
    # A malformed batch: wrong column label.
    harness.send_batch(t[:3] + 10, np.ones(3), np.ones(3), label="t,l,r")
    # An empty batch (N = 0): refused and counted too, not taken silently.
    harness.send_batch(np.empty(0), np.empty(0), np.empty(0))
    harness.spin(lambda: len(harness.wheels) == good)
    harness.spin(lambda: harness.node.malformed.get("/contact_force/batch", 0) == 2)
    # An array published before the last rejection was counted may still be in flight: wait
    # (bounded) for the first one that has counted the malformed batch.
    harness.diag.clear()

    def counted() -> bool:
        st = harness.inputs_status()
        return st is not None and any(
            v.key == "malformed./contact_force/batch" and v.value == "2" for v in st.values
        )

    harness.spin(counted, 5.0)
    st = harness.inputs_status()
    kv = {v.key: v.value for v in st.values}
    assert kv["left.rejected.nonfinite"] == "1"
    assert kv["left.rejected.duplicate"] == "1"
    assert kv["left.rejected.out_of_order"] == "1"
    assert kv["right.rejected.unmatched"] == "1"
    assert kv["malformed./contact_force/batch"] == "2"
    assert st.level in (b"\x01", b"\x02")
    assert st.hardware_id == WS.id
    # Still publishing good data afterwards.
    t2 = t[-1] + np.arange(1, 11) / FS
    for ti in t2:
        harness.send_sample("right", ti, 10.0)
        harness.send_sample("left", ti, 10.0)
    harness.spin(lambda: len(harness.wheels) == good + 10)


def test_diagnostics_level_follows_what_was_rejected_since_the_last_report(
    ros_context: Context,
) -> None:
    """A malformed batch is an ERROR once; a NaN sample later is a WARN, not ERROR again."""
    h = Harness(ros_context, {"diagnostics_period_s": 0.1})
    try:
        t = 1.0 + np.arange(20) / FS
        h.send_batch(t, np.ones(20), np.ones(20), label="t,l,r")
        h.spin(lambda: h.inputs_status() is not None and h.inputs_status().level == b"\x02")
        h.send_batch(t, np.ones(20), np.ones(20))
        h.spin(lambda: h.inputs_status().level == b"\x00")
        q = np.ones(20)
        q[5] = np.nan
        h.send_batch(t + 0.01, q, np.ones(20))
        h.spin(lambda: h.inputs_status().level != b"\x00")
        st = h.inputs_status()
        assert (st.level, st.message) == (b"\x01", "1 samples rejected")
    finally:
        h.close()


def test_lagging_per_sample_copies_do_not_reset_the_integrator(harness: Harness) -> None:
    """Batches, and per-sample copies of the same forces 1 s behind (a backlog): the copies
    are rejected as out_of_order, the integrator is never reset, and deflection/batch is
    exactly what the core gives for the batches alone."""
    h, node = harness, harness.node
    t, q1, q2 = _tone(150.0, (1.0, 1.0), dur=3.0)
    want = DeflectionPipeline(WS, options=DeflectionOptions(profile_interval_s=0.05))
    ref = want.process(t, q1, q2).columns()
    lag, copies = int(1.0 * FS), 0
    for i in range(0, t.size, 200):  # a batch taken, then a lagging per-sample pair
        done = node.published_batch_samples
        h.send_batch(t[i : i + 200], q1[i : i + 200], q2[i : i + 200])
        h.spin(lambda: node.published_batch_samples > done)  # noqa: B023
        if i >= lag:
            k = i - lag + copies
            arrivals = node.status.arrivals
            h.send_sample("left", t[k], q1[k])
            h.send_sample("right", t[k], q2[k])
            copies += 1
            h.spin(lambda: node.status.arrivals >= arrivals + 2)  # noqa: B023
    integ = node.pipeline.integrator
    assert copies >= 15
    assert integ.resets == 0
    assert integ.counts["time_jump"] == 0
    assert integ.counts["out_of_order"] + integ.held_samples == copies
    assert node.published_samples == 0  # no output at the copies' stale times
    h.spin(lambda: sum(len(m.data) for m in h.batches) == ref.size)
    np.testing.assert_array_equal(h.batch_rows(), ref)


def test_runtime_parameter_refused_or_applied(harness: Harness) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(harness.peer, harness.node.get_fully_qualified_name())
    assert spin_until(harness.executor, client.services_are_ready, 10.0)
    for name, bad, why in (
        ("gap_limit_s", -1.0, "must be in (0, 10]"),
        ("jump_confirm_s", 0.0, "must be > 0"),
        ("wheelset.wheel_position", 1.5, "wheels overlap"),
        ("profile_stations", [0.0, 9.0], "off the axle"),
        ("model.elastic_modes", "two", "integer"),
        # Issue 9: values that passed validation and then broke the build (the node gave no
        # reply and exited): refused with the reason, the node keeps running (used below).
        ("wheelset.gear_mass", 1e300, "heavier than a locomotive"),
        ("wheelset.axle_diameter", 1e100, "thicker than any rail axle"),
        ("wheelset.youngs_modulus", 1e-300, "softer than any axle material"),
        ("rigid_highpass_hz", 1e-300, "hours to settle"),
        ("diagnostics_period_s", 1e-6, "costs a core"),
    ):
        fut = client.set_parameters([Parameter(name, value=bad)])
        harness.spin(fut.done, 10.0)
        result = fut.result().results[0]
        assert not result.successful
        assert name.split(".")[-1] in result.reason or name in result.reason
        assert why in result.reason
    assert harness.node.get_parameter("gap_limit_s").value == 0.005
    assert harness.node.get_parameter("wheelset.wheel_position").value == 0.305
    fut = client.set_parameters([Parameter("rigid_highpass_hz", value=0.5)])
    harness.spin(fut.done, 10.0)
    assert fut.result().results[0].successful
    assert harness.node.pipeline.integrator.options.rigid_highpass_hz == 0.5
    fut = client.set_parameters([Parameter("jump_confirm_s", value=0.25)])
    harness.spin(fut.done, 10.0)
    assert fut.result().results[0].successful
    assert harness.node.pipeline.integrator.options.jump_confirm_s == 0.25
    # A longer gap limit applies to the input health too: a 10 ms hole is no gap any more.
    fut = client.set_parameters([Parameter("gap_limit_s", value=0.02)])
    harness.spin(fut.done, 10.0)
    assert fut.result().results[0].successful
    t = np.delete(np.arange(400) / FS, np.arange(200, 219))  # 10 ms without samples
    harness.send_batch(t, np.full(t.size, 1e5), np.full(t.size, 1e5))
    harness.spin(lambda: sum(m.layout.dim[0].size for m in harness.batches) == t.size)
    values = dict(harness.node.pipeline.key_values())
    assert values["integrator.gap"] == "0"
    assert values["integrator.interpolated"] == "19"
    assert values["left.gaps"] == "0", values
    assert values["right.gaps"] == "0", values


def test_use_sim_time_diagnostics_follow_clock(ros_context: Context) -> None:
    from rosgraph_msgs.msg import Clock

    h = Harness(ros_context, {"use_sim_time": True, "stale_after_s": 5.0})
    try:
        pub = h.peer.create_publisher(Clock, "/clock", 10)
        h.spin(lambda: pub.get_subscription_count() > 0)
        sim = [1000.0]

        def tick() -> bool:
            sim[0] += 0.25
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = seconds_to_stamp_parts(sim[0])
            pub.publish(msg)
            return h.inputs_status() is not None

        assert spin_until(h.executor, tick, 10.0)
        arr = h.diag[-1]
        assert arr.header.stamp.sec >= 1000
        assert h.inputs_status().level == b"\x03"  # nothing arrived yet: STALE
    finally:
        h.close()


def _node_exe() -> str:
    exe = shutil.which("deflection_node", path=str(Path(sys.executable).parent))
    assert exe, "console script deflection_node not installed"
    return exe


def _run_node(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    return subprocess.run(
        [_node_exe(), "--ros-args", *args],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
        cwd=tmp_path,
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (
            ["-p", "wheelset.wheel_mass:=-5.0"],
            "parameter wheelset.wheel_mass: must be > 0, got -5.0",
        ),
        (["-p", "gap_limit_s:=0.0"], "parameter gap_limit_s: must be in (0, 10], got 0.0"),
        (["-p", "profile_stations:=[0.1, 7.5]"], "parameter profile_stations: station off"),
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
    assert "Traceback" not in proc.stderr
