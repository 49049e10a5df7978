"""Helpers shared by the tests: spinning until a condition, the real console scripts, bags."""

from __future__ import annotations

import fcntl
import os
import secrets
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parent.parent
REAL_BAGS = REPO.parent / "shared" / "real-bags"

#: The ROS 2 docs' safe domain IDs on Linux (above 101 the ports reach the ephemeral range).
SAFE_DOMAINS = range(102)
_DOMAIN_LOCKS: list[Any] = []

#: A namespace of this test process's own for the node harnesses (instead of a bare /axle_1):
#: two runs that share a domain (a user's fixed ROS_DOMAIN_ID) cannot feed each other's nodes.
RUN_NS = f"/axle_1_{os.getpid()}_{secrets.token_hex(3)}"


def claim_ros_domain(lock_dir: Path | None = None) -> int:
    """``ROS_DOMAIN_ID`` if set (validated), else a free domain in 0-101 held by a file lock.

    The lock (``flock`` on ``<tmp>/wheelset_monitor_ros_domains/<id>.lock``) is held until this
    process exits; the kernel drops it when the process dies, so a crashed run frees its domain.
    Domains are tried from 101 downwards (people who set an ID by hand mostly pick small ones).
    """
    given = os.environ.get("ROS_DOMAIN_ID", "").strip()
    if given:
        if not given.isdigit() or int(given) > 232:
            raise RuntimeError(f"ROS_DOMAIN_ID={given!r}: expected an integer 0-232")
        return int(given)
    lock_dir = lock_dir or Path(os.environ.get("TMPDIR", "/tmp")) / "wheelset_monitor_ros_domains"
    lock_dir.mkdir(parents=True, exist_ok=True)
    for domain in reversed(SAFE_DOMAINS):
        fh = open(lock_dir / f"{domain}.lock", "a+")  # noqa: SIM115 (held for the process)
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        _DOMAIN_LOCKS.append(fh)
        return domain
    raise RuntimeError(f"no free ROS domain in 0-101 (all locked in {lock_dir})")


def start_node_process(exe: str, args: list[str]) -> subprocess.Popen[bytes]:
    """A node's console script as a background process of a fixture: loopback only, its
    stderr in a temporary file and Python's fault handler on, so that :func:`stop_node_process`
    can show where it hangs."""
    import tempfile

    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONFAULTHANDLER="1")
    err = tempfile.TemporaryFile()  # noqa: SIM115 (closed by stop_node_process)
    proc = subprocess.Popen([exe, *args], env=env, stdout=subprocess.DEVNULL, stderr=err)
    proc._stderr_file = err  # type: ignore[attr-defined]
    return proc


def stop_node_process(
    proc: subprocess.Popen[bytes], timeout_s: float = 30.0, terminate: bool = True
) -> None:
    """SIGTERM (unless ``terminate`` is False: sent already), then wait up to ``timeout_s``
    for the exit of a fixture's node (the tests of the nodes' own exit on a signal are
    elsewhere). A node that does not exit by then gets SIGABRT (the fault handler writes every
    thread's Python stack to its stderr) and a warning with that stack, not a teardown error:
    a rare hang of the middleware's shutdown (seen once in CI, in 1 of about 6 runs; never
    reproduced in 63 local SIGTERMs at random times) must not hide the results of the tests
    the fixture served."""
    import signal
    import warnings

    err = getattr(proc, "_stderr_file", None)
    if terminate:
        proc.terminate()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        try:
            proc.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        text = ""
        if err is not None:
            err.seek(0)
            text = err.read().decode(errors="replace")[-6000:]
        warnings.warn(
            f"{proc.args!r} did not exit within {timeout_s:.0f} s of SIGTERM; its stacks "
            f"(SIGABRT):\n{text}",
            RuntimeWarning,
            stacklevel=2,
        )
    finally:
        if err is not None:
            err.close()


def in_ci() -> bool:
    """True under a CI run (``CI`` set to a true value, as CI services do)."""
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes", "on")


def missing_fixture(reason: str) -> None:
    """Skip for a developer; under ``CI`` a missing fixture (real bags, colcon) FAILS."""
    if in_ci():
        pytest.fail(f"{reason} (CI is set: a missing fixture is a failure, not a skip)")
    pytest.skip(reason)


def console_script(name: str, module: str) -> list[str]:
    """Command of an installed console script (PATH, the venv's bin/ or ament's lib/<pkg>/).

    Falls back to ``python -m module`` (the same ``main``) when the package is not installed,
    e.g. in a source checkout without ``pip install -e .``.
    """
    candidates = [
        shutil.which(name),
        str(Path(sys.executable).parent / name),
        str(Path(sys.prefix) / "lib" / "wheelset_monitor" / name),
    ]
    for c in candidates:
        if c and os.access(c, os.X_OK) and Path(c).is_file():
            return [c]
    return [sys.executable, "-m", module]


def wheelset_monitor_cmd() -> list[str]:
    return console_script("wheelset-monitor", "wheelset_monitor")


def run_cli(*args: object, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``wheelset-monitor ARGS`` in a subprocess (repo on PYTHONPATH, loopback DDS)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("MPLBACKEND", "Agg")
    return subprocess.run(
        [*wheelset_monitor_cmd(), *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        check=False,
    )


def assert_clean_error(proc: subprocess.CompletedProcess[str], *needles: str) -> str:
    """Exit 1, one ``error:`` line on stderr naming every needle, no traceback."""
    err = proc.stderr
    assert proc.returncode == 1, (proc.returncode, err)
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def real_bag(tmp_path: Path, name: str) -> Path:
    """A copy (writable: sqlite may want -shm/-wal files) of a bag of shared/real-bags."""
    if not (REAL_BAGS / name).is_dir():
        missing_fixture(f"real rosbag2 bag {name} not found in {REAL_BAGS} (beside the repo)")
    dst = tmp_path / name
    shutil.copytree(REAL_BAGS / name, dst)
    for p in [dst, *dst.iterdir()]:
        p.chmod(0o755 if p.is_dir() else 0o644)
    return dst


def spin_until(
    executor: Any, condition: Callable[[], bool], timeout_s: float = 10.0, step_s: float = 0.01
) -> bool:
    """Spin ``executor`` until ``condition()`` holds or ``timeout_s`` wall seconds pass."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=step_s)
    return True


def deliver_probe(
    executor: Any,
    send: Callable[[int], None],
    received: Callable[[], bool],
    timeout_s: float = 90.0,
    retry_s: float = 2.0,
) -> int:
    """Send probe ``k`` = 0, 1, ... every ``retry_s`` s (spinning between) until ``received()``.

    Discovery is not symmetric: a publisher can see a subscription in another process before
    that subscription has matched the publisher, and a reliable volatile reader drops what it is
    sent before then. A test that must lose nothing first proves the path with a probe the far
    side reports. Returns the number of probes sent; fails the test after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    k = 0
    while time.monotonic() < deadline:
        send(k)
        k += 1
        if spin_until(executor, received, min(retry_s, max(deadline - time.monotonic(), 0.0))):
            return k
    raise AssertionError(f"no probe arrived in {timeout_s:.0f} s ({k} sent)")


def status_values(status: Any) -> dict[str, str]:
    """A DiagnosticStatus's KeyValues as a dict."""
    return {v.key: v.value for v in status.values}


class FrfNodeHarness:
    """An FRF monitor node and a peer node in one Context and executor, over real Fast DDS:
    the peer publishes the node's inputs (per-sample, batch, and the condition topics
    ``temperature`` and ``vehicle/twist``) and collects ``/diagnostics`` and ``frf/estimate``.
    The node and the peer share one process, so a matched publisher is a matched path."""

    def __init__(
        self, ctx: Any, overrides: dict[str, Any] | None = None, namespace: str = RUN_NS
    ) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped, WrenchStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Imu, Temperature
        from std_msgs.msg import Float64MultiArray

        from wheelset_monitor.ros.common import signal_qos
        from wheelset_monitor.ros.frf_monitor_node import FrfMonitorNode

        # The tests exchange with the node step by step (an input, then its effect): its input
        # taken every 0.1 s, not the default 0.5 s, unless a test says otherwise.
        over = {"input_period_s": 0.1, **(overrides or {})}
        params = [Parameter(k, value=v) for k, v in over.items()]
        self.namespace = namespace
        self.node = FrfMonitorNode(context=ctx, parameter_overrides=params, namespace=namespace)
        self.peer = Node("peer", context=ctx, namespace=namespace)
        qos = signal_qos(20000)
        pub = self.peer.create_publisher
        self.pub_f = {s: pub(WrenchStamped, f"contact_force/{s}", qos) for s in ("left", "right")}
        self.pub_a = {s: pub(Imu, f"acceleration/{s}", qos) for s in ("left", "right")}
        self.pub_fb = pub(Float64MultiArray, "contact_force/batch", qos)
        self.pub_ab = pub(Float64MultiArray, "acceleration/batch", qos)
        self.pub_c = {
            "temperature": pub(Temperature, "temperature", qos),
            "vehicle/twist": pub(TwistStamped, "vehicle/twist", qos),
        }
        self.diag: list[Any] = []
        self.frf: list[Any] = []
        self.peer.create_subscription(DiagnosticArray, "/diagnostics", self.diag.append, 100)
        self.peer.create_subscription(Float64MultiArray, "frf/estimate", self.frf.append, 10)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)
        self.executor.add_node(self.peer)
        self.Wrench, self.Imu, self.Array = WrenchStamped, Imu, Float64MultiArray
        self.Temperature, self.Twist = Temperature, TwistStamped
        pubs = [*self.pub_f.values(), *self.pub_a.values(), self.pub_fb, self.pub_ab]
        pubs += list(self.pub_c.values())
        assert spin_until(
            self.executor,
            lambda: (
                all(p.get_subscription_count() > 0 for p in pubs)
                and self.node.pub_diag.get_subscription_count() > 0
                and self.node.pub_frf.get_subscription_count() > 0
            ),
            10.0,
        )

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.peer.destroy_node()

    def spin(self, cond: Callable[[], bool], timeout: float = 20.0) -> None:
        assert spin_until(self.executor, cond, timeout)

    def batch(self, pub: Any, t: Any, left: Any, right: Any, label: str = "t,left,right") -> None:
        from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

        msg = self.Array()
        fill_batch_layout(msg, len(t), label)
        msg.data = batch_data(t, left, right).tolist()
        pub.publish(msg)

    def condition(self, topic: str, t: float, value: float) -> None:
        """One ``temperature`` [deg C] or ``vehicle/twist`` (linear.x [m/s]) message at ``t``."""
        from wheelset_monitor.signals.messages import seconds_to_stamp_parts

        msg = self.Temperature() if topic == "temperature" else self.Twist()
        msg.header.stamp.sec, msg.header.stamp.nanosec = seconds_to_stamp_parts(float(t))
        if topic == "temperature":
            msg.temperature = value
        else:
            msg.twist.linear.x = value
        self.pub_c[topic].publish(msg)

    def publish_run(
        self,
        run: Any,
        block: int = 1000,
        forces: bool = True,
        speed_mps: float | None = None,
        speed_every: int = 100,
    ) -> None:
        """Batches of ``block`` samples (forces unless ``forces`` is False, accelerations),
        spinning in between; with ``speed_mps`` a ``vehicle/twist`` every ``speed_every``
        samples, ahead of the block's samples. Returns when the node has taken the last row."""
        n = run.t.size
        # The node takes its batches on its own thread: wait until it has taken every one.
        taken = self._batches_taken() + len(range(0, n, block)) * (2 if forces else 1)
        speed = self.node.pipeline.conditions.channels["speed"]
        sent = speed.samples
        for i in range(0, n, block):
            s = slice(i, min(i + block, n))
            if speed_mps is not None:
                for t in run.t[s][::speed_every]:
                    self.condition("vehicle/twist", t, speed_mps)
                    sent += 1
                # As a speed source in real time: each twist taken before the next burst (a
                # whole run's twists at once overflow the best-effort queue of depth 100, and
                # a segment without a speed sample within 2 s withholds the verdicts).
                self.spin(lambda want=sent: speed.samples >= want, 10.0)  # type: ignore[misc]
            if forces:
                self.batch(self.pub_fb, run.t[s], run.forces[s, 0], run.forces[s, 1])
            self.batch(self.pub_ab, run.t[s], run.accelerations[s, 0], run.accelerations[s, 1])
            self.executor.spin_once(timeout_sec=0.0)
        self.spin(lambda: self._batches_taken() >= taken, 30.0)

    def _batches_taken(self) -> int:
        """Input messages the node has taken (processed, or counted while not active); read
        under the node's lock (its thread processes a block under it)."""
        with self.node._lock:
            mon = self.node._monitor
            return (mon.arrivals if mon is not None else 0) + self.node.inactive_inputs

    def status(self, suffix: str, fresh_after: int = 0) -> Any:
        """The newest DiagnosticStatus named '<fq name>: suffix' (received after index)."""
        name = f"{self.namespace}/frf_monitor: {suffix}"
        for arr in reversed(self.diag[fresh_after:]):
            for st in arr.status:
                if st.name == name:
                    return st
        return None

    def wait_status(self, suffix: str, pred: Callable[[Any], bool], timeout: float = 20.0) -> Any:
        """The first status named ``suffix`` received from now on for which ``pred`` holds."""
        start = len(self.diag)
        found: dict[str, Any] = {}

        def cond() -> bool:
            st = self.status(suffix, start)
            if st is not None and pred(st):
                found["st"] = st
                return True
            return False

        self.spin(cond, timeout)
        return found["st"]


def batch_msg(t: Any, left: Any, right: Any) -> Any:
    """A rosbags Float64MultiArray batch ``t,left,right`` (as a bag stores it)."""
    import numpy as np

    from wheelset_monitor.bag.io import ARRAY, msg_type
    from wheelset_monitor.signals.messages import batch_data, fill_batch_layout

    arr = msg_type(ARRAY)(
        layout=msg_type("std_msgs/msg/MultiArrayLayout")(dim=[], data_offset=0), data=np.empty(0)
    )
    fill_batch_layout(arr, len(t), "t,left,right", msg_type("std_msgs/msg/MultiArrayDimension"))
    arr.data = batch_data(t, left, right)
    return arr


def compensated_baseline(tmp_path: Path) -> Path:
    """A compensated baseline (``baseline -o``'s format) of the default wheelset fitted from
    three FRF commissioning runs at -10, 10 and 30 deg C, saved as ``tmp_path/baseline.json``."""
    from wheelset_monitor.config.params import WheelsetParams
    from wheelset_monitor.monitor.baseline import CommissioningReport, fit_baseline

    ws = WheelsetParams()
    reports = [
        CommissioningReport(
            f"c{t}", ws.id, "frf",
            {"mode_1": (89.5 + 0.01 * t, 0.015, t, None), "mode_2": (191.3, 0.02, t, None)},
        )
        for t in (-10.0, 10.0, 30.0)
    ]  # fmt: skip
    path = tmp_path / "baseline.json"
    fit_baseline(reports).save(path)
    return path
