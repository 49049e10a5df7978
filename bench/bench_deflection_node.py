"""The deflection node end to end over Fast DDS (separate processes: source, node, sink).

1. Per-sample input at 2 kHz on both wheels (WrenchStamped, stamped on a regular 2 kHz grid
   of wall-clock time, published on schedule): delivered count of ``deflection/wheels`` and
   ``deflection/bending`` (lossless?) and the latency from the sample stamp to the sink's
   reception, measured three ways in one run:
   - the floor: the same source and sink with the sink subscribed to ``contact_force/left|right``
     directly (no node): what the transport, the source and the sink cost by themselves;
   - through the node's console script (``deflection_node``), as deployed;
   - through the same node class run in a process of this script with time stamps taken at each
     stage of the node's own code path (the message info of every taken sample, the pairing, the
     integrator, each publish): the latency decomposition.
   Reception is the middleware's receive time stamp of each message (``received_timestamp``,
   system clock, as the sample stamps), so the sink's own polling adds nothing to the latency;
   the sink's take delay is reported apart.
2. Batch input (Float64MultiArray of 1000 samples, as fast as the transport takes it):
   throughput in samples/s through the node (``contact_force/batch`` -> ``deflection/batch``)
   against the bare transport measured in the same run (the same source and sink code, the sink
   subscribed to ``contact_force/batch`` directly, no node).

The 1-minute load average is printed with every phase: the machine is shared.
Run: python bench/bench_deflection_node.py [--seconds 10] [--flush-period-s 0.01]
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))

import argparse
import gc
import json
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

NS = "/bench_axle"
FS = 2000.0
WARMUP_END = 1e6  # data times below this are warm-up [s]; measured data has wall-clock times
N_BATCH = 1000
SETTLE_S = 2.0  # per-sample warm-up after the first data reached the sink [s]
NODE_ARGS: list[str] = []
CFG = (
    Path(__file__).resolve().parent.parent / "wheelset_monitor" / "config" / "wheelset_060ea.yaml"
)
SAMPLE_TOPICS = {
    "samples": (("wheels", "deflection/wheels"), ("bending", "deflection/bending")),
    "bare-samples": (("left", "contact_force/left"), ("right", "contact_force/right")),
}


def _stamp(raw: bytes) -> float:
    """header.stamp [s] of a serialized stamped message (little-endian CDR)."""
    if raw[1] != 1:
        raise ValueError("expected little-endian CDR")
    sec, nsec = struct.unpack_from("<iI", raw, 4)
    return float(sec + nsec * 1e-9)


def sink(mode: str, expected: int, timeout: float, out_path: str) -> None:
    """Subscribe, count, time; print one JSON line at the end (per-sample: arrays to out_path).

    The sink polls its subscriptions (every 5 ms per-sample, 0.5 ms batch) and takes all queued
    messages (no executor: rclpy's executor costs about 100 us per message and would make the
    sink the bottleneck); latency is taken from the middleware's receive stamp, not the poll.
    """
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos

    rclpy.init()
    node = Node("bench_sink", namespace=NS)
    qos = signal_qos(20000)
    if mode in SAMPLE_TOPICS:
        mtype = JointState if mode == "samples" else WrenchStamped
        subs = {
            k: node.create_subscription(mtype, t, lambda m: None, qos)
            for k, t in SAMPLE_TOPICS[mode]
        }
        width = 0
    else:
        topic, width = ("deflection/batch", 19) if mode == "node" else ("contact_force/batch", 3)
        subs = {"batch": node.create_subscription(Float64MultiArray, topic, lambda m: None, qos)}
    deadline = time.time() + 20.0
    while any(s.get_publisher_count() == 0 for s in subs.values()) and time.time() < deadline:
        time.sleep(0.01)  # discovery
    print("READY", flush=True)
    rec: dict[str, list[tuple[float, int, float]]] = {k: [] for k in subs}
    measured = dict.fromkeys(subs, 0)
    count = 0
    first = last = 0.0
    got = False
    start = np.inf  # per-sample: the first measured stamp (the source writes it to stdin)
    deadline = time.time() + timeout
    # Per-sample latency is the middleware's receive stamp, so the sink can poll slowly (less
    # CPU taken from the node on a shared machine); batch throughput needs fast polling.
    poll = 0.005 if width == 0 else 0.0005
    cpu0, wall0 = time.process_time(), time.time()
    while count < expected and time.time() < deadline:
        taken = 0
        for key, sub in subs.items():
            with sub.handle:
                while True:
                    info = sub.handle.take_message(sub.msg_type, width == 0)
                    if info is None:
                        break
                    taken += 1
                    now = time.time()
                    if not got:
                        print("GOT", flush=True)  # the path is up (writers matched)
                        got = True
                    if width == 0:
                        stamp = _stamp(info[0])
                        rec[key].append((stamp, info[1]["received_timestamp"], now))
                        measured[key] += stamp >= start
                        continue
                    data = info[0].data
                    if data[0] < WARMUP_END:
                        continue
                    if count == 0:
                        first = now
                    count += len(data) // width
                    last = now
        if width == 0:
            if start == np.inf and select.select([sys.stdin], [], [], 0)[0]:
                start = float(sys.stdin.readline()) - 0.25 / FS
                measured = {k: sum(x[0] >= start for x in r) for k, r in rec.items()}
            count = min(measured.values())
        if not taken:
            time.sleep(poll)  # poll period of the sink
    res: dict[str, float] = {"count": count, "first": first, "last": last}
    res["cpu_percent"] = 100.0 * (time.process_time() - cpu0) / (time.time() - wall0)
    if width == 0:
        arrays = {}
        for key, r in rec.items():
            a = np.asarray(r, dtype=float).reshape(-1, 3)
            arrays.update({f"{key}_stamp": a[:, 0], f"{key}_recv": a[:, 1] * 1e-9})
            arrays[f"{key}_take"] = a[:, 2]
            res[f"{key}_count"] = len(r)
        np.savez(out_path, **arrays)
    print(json.dumps(res), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def traced_node(out_path: str) -> None:
    """The deflection node class, spun as its console script does, with a time stamp taken at
    each stage of its code path; the records go to ``out_path`` at exit (SIGINT)."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from wheelset_monitor.ros import samples
    from wheelset_monitor.ros.deflection_node import DeflectionNode

    profile = os.environ.get("BENCH_PROFILE")  # a file: cProfile stats of the input thread
    if profile:
        import cProfile

        run = samples.SampleTaker._run

        def profiled(*args: Any) -> None:
            prof = cProfile.Profile()
            try:
                prof.runcall(run, *args)
            finally:
                prof.dump_stats(profile)

        samples.SampleTaker._run = profiled  # type: ignore[method-assign]
    rclpy.init(args=["deflection_node", *_node_ros_args()])
    from wheelset_monitor.ros.runner import freeze_startup_objects

    node = DeflectionNode()
    rec = _instrument(node)
    started: dict[int, float] = {}

    def on_gc(phase: str, info: dict[str, int]) -> None:  # collector pauses (time, gen, s)
        if phase == "start":
            started[0] = time.perf_counter()
        else:
            rec["gc"].append((time.time(), info["generation"], time.perf_counter() - started[0]))

    rec["gc"] = []
    gc.callbacks.append(on_gc)
    freeze_startup_objects()  # as the console script does before it spins
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        take = np.asarray([(s == "right", *x) for s, *x in rec["take"]], float)
        out = {"take": take.reshape(-1, 6)}
        out["gc"] = np.asarray(rec["gc"], float).reshape(-1, 3)
        for key in ("paired", "integrated", "wheels", "bending"):
            pairs = [(t, when) for when, ts in rec[key] for t in ts]
            out[key] = np.asarray(pairs, float).reshape(-1, 2)
        np.savez(out_path, **out)
        node.destroy_node()
        rclpy.try_shutdown()


def _instrument(node: Any) -> dict[str, list[Any]]:
    """Record (time after, sample times) around the node's own calls: the pairing
    (``pipeline.aligner.push``), the integrator, the two per-sample publishers; the taker
    records each taken message's stamps itself."""
    rec: dict[str, list[Any]] = {k: [] for k in ("paired", "integrated", "wheels", "bending")}
    node._samples.trace = rec["take"] = []
    pipe = node.pipeline

    def after(key: str, fn: Callable[..., Any], times: Callable[[Any], Any]) -> Any:
        def wrapped(*args: Any) -> Any:
            res = fn(*args)
            rec[key].append(
                (time.time(), times(res if key in ("paired", "integrated") else args[0]))
            )
            return res

        return wrapped

    pipe.aligner.push = after("paired", pipe.aligner.push, lambda r: np.array(r.t))
    pipe.integrator.process = after(
        "integrated", pipe.integrator.process, lambda r: np.array(r[0])
    )

    def msg_time(m: Any) -> tuple[float]:
        if isinstance(m, bytes):
            return (_stamp(m),)
        return (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,)

    node.pub_wheels.publish = after("wheels", node.pub_wheels.publish, msg_time)
    node.pub_bending.publish = after("bending", node.pub_bending.publish, msg_time)
    return rec


def _node_ros_args() -> list[str]:
    return [
        "--ros-args",
        "--params-file",
        str(CFG),
        "-r",
        f"__ns:={NS}",
        "--log-level",
        "warn",
        *NODE_ARGS,
    ]


def _start_node(trace: str = "") -> subprocess.Popen[bytes]:
    if trace:
        return subprocess.Popen([sys.executable, __file__, "--role", "node", "--out", trace])
    exe = shutil.which("deflection_node", path=str(Path(sys.executable).parent))
    if exe is None:
        raise RuntimeError("console script deflection_node not found (pip install -e .)")
    return subprocess.Popen([exe, *_node_ros_args()])


def _stop(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _start_sink(mode: str, expected: int, timeout: float, out: str = "") -> subprocess.Popen[str]:
    cmd = [sys.executable, __file__, "--role", "sink", "--mode", mode]
    cmd += ["--expected", str(expected), "--timeout", str(timeout), "--out", out]
    return subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)


def _wait_ready(proc: subprocess.Popen[str]) -> None:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    if line.strip() != "READY":
        raise RuntimeError(f"sink did not start: {line!r}")


def _warm_up(proc: subprocess.Popen[str], send: Callable[[int], None]) -> None:
    """Send warm-up data (times < WARMUP_END, not counted) until the sink has received some:
    a DDS writer matches a new reader some time after the reader sees the writer, and
    volatile samples published before that are not delivered to it."""
    assert proc.stdout is not None
    deadline = time.time() + 20.0
    k = 0
    while time.time() < deadline:
        send(k)
        k += 1
        ready, _, _ = select.select([proc.stdout], [], [], 0.01)
        if ready:
            line = proc.stdout.readline()
            if line.strip() == "GOT":
                return
            raise RuntimeError(f"sink: {line!r}")
    raise RuntimeError("no data through the path within 20 s")


def _result(proc: subprocess.Popen[str]) -> dict[str, Any]:
    out, _ = proc.communicate(timeout=120)
    return dict(json.loads(out.strip().splitlines()[-1]))


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process [s] (Linux /proc; nan elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _load() -> float:
    return os.getloadavg()[0]


def source(seconds: float) -> None:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos
    from wheelset_monitor.signals.messages import (
        batch_data,
        fill_batch_layout,
        seconds_to_stamp_parts,
        to_float64_sequence,
    )

    rclpy.init()
    node = Node("bench_source", namespace=NS)
    qos = signal_qos(20000)
    pub_l = node.create_publisher(WrenchStamped, "contact_force/left", qos)
    pub_r = node.create_publisher(WrenchStamped, "contact_force/right", qos)
    pub_b = node.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    rng = np.random.default_rng(0)
    results: dict[str, dict[str, Any]] = {}
    tmp = tempfile.mkdtemp(prefix="bench_deflection_")

    def wait_matched(pub: Any, n: int) -> None:
        deadline = time.time() + 20.0
        while pub.get_subscription_count() < n:
            if time.time() > deadline:
                raise RuntimeError("publisher not matched")
            time.sleep(0.01)  # discovery only (not a test)

    n_msgs = max(200, int(seconds * 200))
    total = n_msgs * N_BATCH
    data = []
    for k in range(n_msgs):
        t = (k * N_BATCH + np.arange(N_BATCH)) / FS + 2.0 * WARMUP_END
        f = 1e5 + 5000.0 * rng.standard_normal((2, N_BATCH))
        data.append(to_float64_sequence(batch_data(t, f[0], f[1])))

    def batch_run(mode: str, pid: int = 0) -> dict[str, Any]:
        load0 = _load()
        sink_p = _start_sink(mode, total, 60.0)
        wait_matched(pub_b, 1)
        _wait_ready(sink_p)
        msg = Float64MultiArray()
        fill_batch_layout(msg, N_BATCH, "t,left,right")

        def warm(k: int) -> None:
            t = 1.0 + (k * N_BATCH + np.arange(N_BATCH)) / FS
            msg.data = to_float64_sequence(batch_data(t, np.ones(N_BATCH), np.ones(N_BATCH)))
            pub_b.publish(msg)

        _warm_up(sink_p, warm)
        cpu0 = _cpu_seconds(pid) if pid else 0.0
        start = time.time()
        for k in range(n_msgs):
            msg.data = data[k]
            pub_b.publish(msg)
        res = _result(sink_p)
        res.update(sent=total, seconds=res["last"] - start, load=(load0, _load()))
        if pid:
            res["node_cpu_percent"] = 100.0 * (_cpu_seconds(pid) - cpu0) / res["seconds"]
        return res

    def sample_run(mode: str, pid: int = 0) -> dict[str, Any]:
        """Per-sample at 2 kHz on both wheels, paced by sleeping (a driver's sample clock), on
        one continuous grid of wall-clock stamps: the samples before the sink has received data
        plus SETTLE_S are warm-up, the next ``n`` are measured."""
        load0 = _load()
        n = int(seconds * FS)
        out = str(Path(tmp) / f"sink_{mode}_{pid}.npz")
        sink_p = _start_sink(mode, n, seconds + 60.0, out)
        assert sink_p.stdin is not None
        assert sink_p.stdout is not None
        wait_matched(pub_l, 1)
        wait_matched(pub_r, 1)
        _wait_ready(sink_p)
        q = 1e5 + 5000.0 * rng.standard_normal((2, n))
        wrench = _WrenchBytes()
        fl = fr = 1e5
        t0 = time.perf_counter() + 0.05
        g0 = time.time() + 0.05
        late = np.zeros(n)
        start = -1
        cpu0 = 0.0
        i = 0
        while start < 0 or i < start + n:
            due = t0 + i / FS
            wait = due - time.perf_counter()
            if wait > 0.0:
                time.sleep(wait)  # pacing (a sensor driver's clock), not a wait for a result
            # Stamped by the sensor's sample clock (a regular grid), as the integrator expects.
            sec, nsec = seconds_to_stamp_parts(g0 + i / FS)
            k = i - start
            if start >= 0 and k >= 0:
                fl, fr = float(q[0, k]), float(q[1, k])
                late[k] = time.perf_counter() - due
            pub_l.publish(wrench(sec, nsec, fl))
            pub_r.publish(wrench(sec, nsec, fr))
            if start < 0 and i % 50 == 0 and select.select([sink_p.stdout], [], [], 0)[0]:
                line = sink_p.stdout.readline()
                if line.strip() != "GOT":
                    raise RuntimeError(f"sink: {line!r}")
                start = i + int(SETTLE_S * FS)
                sink_p.stdin.write(f"{g0 + start / FS!r}\n")
                sink_p.stdin.flush()
            if k == 0:
                cpu0 = _cpu_seconds(pid) if pid else 0.0
                t_start, own0 = time.perf_counter(), time.process_time()
            if start < 0 and i > 20 * FS:
                raise RuntimeError("no data through the path within 20 s")
            i += 1
        own = 100.0 * (time.process_time() - own0) / (time.perf_counter() - t_start)
        res = _result(sink_p)
        res["source_cpu_percent"] = own
        if pid:
            res["node_cpu_percent"] = (
                100.0 * (_cpu_seconds(pid) - cpu0) / (time.perf_counter() - t_start)
            )
        res.update(sent=n, wall0=g0 + start / FS, sink=out, load=(load0, _load()))
        res["source_late_ms"] = (1e3 * np.percentile(late, 99), 1e3 * late.max())
        res["late_s"] = late.tolist()  # publish time - due time, per measured sample
        return res

    try:
        results["bare"] = batch_run("bare")
        results["floor"] = sample_run("bare-samples")
        node_proc = _start_node()
        try:
            results["per-sample"] = sample_run("samples", node_proc.pid)
            results["node"] = batch_run("node", node_proc.pid)
        finally:
            _stop(node_proc)
        trace = str(Path(tmp) / "trace.npz")
        node_proc = _start_node(trace)
        try:
            results["traced"] = sample_run("samples", node_proc.pid)
        finally:
            _stop(node_proc)
        results["traced"]["trace"] = trace
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    _report(results, seconds)
    if os.environ.get("BENCH_KEEP"):
        (Path(tmp) / "results.json").write_text(json.dumps(results))
        print(f"records kept in {tmp}")
    else:
        shutil.rmtree(tmp, ignore_errors=True)


class _WrenchBytes:
    """Serialized WrenchStamped messages from a template rclpy serialized (the source publishes
    bytes: about 20 us per message instead of about 45 us, so it is less often late itself)."""

    def __init__(self) -> None:
        from geometry_msgs.msg import WrenchStamped
        from rclpy.serialization import serialize_message

        msg = WrenchStamped()
        msg.wrench.force.z = 1.2345678e-300
        self.raw = bytearray(serialize_message(msg))
        self.z = self.raw.find(struct.pack("<d", 1.2345678e-300))
        if self.raw[:2] != b"\x00\x01" or self.z < 0:
            raise RuntimeError("unexpected WrenchStamped serialization")

    def __call__(self, sec: int, nsec: int, force: float) -> bytes:
        struct.pack_into("<iI", self.raw, 4, sec, nsec)
        struct.pack_into("<d", self.raw, self.z, force)
        return bytes(self.raw)


def _pct(x: np.ndarray) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    if not x.size:
        return (float("nan"), float("nan"))
    return (float(np.percentile(x, 50)), float(np.percentile(x, 99)))


def _grid(t: np.ndarray, wall0: float, n: int) -> np.ndarray:
    """Sample index on the source's grid (-1: not a measured sample)."""
    k = np.rint((t - wall0) * FS).astype(np.int64)
    return np.where((k >= 0) & (k < n), k, -1)


def _sink_latency(res: dict[str, Any]) -> dict[str, Any]:
    """Per topic: latency stamp -> middleware receive [ms] by sample index, and the sink's take
    delay."""
    n, wall0 = int(res["sent"]), float(res["wall0"])
    z = np.load(res["sink"])
    out: dict[str, Any] = {}
    for key in {k.rsplit("_", 1)[0] for k in z.files}:
        k = _grid(z[f"{key}_stamp"], wall0, n)
        recv = np.full(n, np.nan)
        take = np.full(n, np.nan)
        ok = k >= 0
        recv[k[ok]] = z[f"{key}_recv"][ok]
        take[k[ok]] = z[f"{key}_take"][ok]
        out[key] = (recv, take)
    return out


STAGES = (
    "source: stamp -> published",
    "transport to the node",
    "waiting for the flush",
    "take loop",
    "pairing",
    "integrator",
    "publish (wheels returned)",
    "transport to the sink",
)


def _decompose(res: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Boundaries per sample [s]: stamp, source publish, node receive, take started, taken,
    paired, integrated, wheels published, sink receive (the later of the two wheels at the
    node)."""
    n, wall0 = int(res["sent"]), float(res["wall0"])
    z = np.load(res["trace"])
    b = np.full((9, n), -np.inf)
    b[0] = wall0 + np.arange(n) / FS
    take = z["take"]
    k = _grid(take[:, 1], wall0, n)
    ok = k >= 0
    for row, col in ((1, 2), (2, 3), (3, 4), (4, 5)):
        scale = 1e-9 if col in (2, 3) else 1.0
        np.maximum.at(b[row], k[ok], take[ok, col] * scale)
    for row, key in ((5, "paired"), (6, "integrated"), (7, "wheels")):
        a = z[key]
        k = _grid(a[:, 0], wall0, n)
        ok = k >= 0
        b[row, k[ok]] = a[ok, 1]
    b[8] = _sink_latency(res)["wheels"][0]
    b[~np.isfinite(b)] = np.nan
    return b, np.diff(b, axis=0)


def _report(r: dict[str, dict[str, Any]], seconds: float) -> None:
    print(f"deflection node, per-sample WrenchStamped, 2 kHz x 2 wheels, {seconds:.0f} s each")
    print(
        f"{'':34s} {'sent':>6s} {'recv':>6s} {'lost':>5s} {'p50 ms':>7s} {'p99 ms':>7s}"
        f" {'max ms':>7s} {'p50/p99 from pub':>16s} {'node CPU':>8s} {'load':>9s}"
    )
    rows = (
        ("floor", "no node: contact_force/left|right"),
        ("per-sample", "node: deflection/wheels"),
        ("per-sample", "node: deflection/bending"),
        ("traced", "traced node: deflection/wheels"),
    )
    for key, name in rows:
        x = r[key]
        lat = _sink_latency(x)
        topic = "bending" if name.endswith("bending") else "wheels"
        recvs = [v[0] for v in lat.values()] if key == "floor" else [lat[topic][0]]
        recv = np.fmax.reduce(recvs) if len(recvs) > 1 else recvs[0]
        ms = 1e3 * (recv - (x["wall0"] + np.arange(int(x["sent"])) / FS))
        got = int(np.isfinite(ms).sum())
        p50, p99 = _pct(ms)
        q50, q99 = _pct(ms - 1e3 * np.asarray(x["late_s"]))
        pub = f"{q50:.2f}/{q99:.2f}"
        cpu = f"{x['node_cpu_percent']:.0f} %" if "node_cpu_percent" in x else "-"
        load = f"{x['load'][0]:.1f}-{x['load'][1]:.1f}"
        print(
            f"{name:34s} {int(x['sent']):6d} {got:6d} {int(x['sent']) - got:5d} {p50:7.2f} "
            f"{p99:7.2f} {np.nanmax(ms):7.2f} {pub:>16s} {cpu:>8s} {load:>9s}"
        )
    lates = ", ".join(
        f"{r[k]['source_late_ms'][0]:.2f}/{r[k]['source_late_ms'][1]:.2f}"
        for k in ("floor", "per-sample", "traced")
    )
    print(
        f"(latency = stamp -> the sink's middleware receive stamp; 'from pub': from the source's "
        f"publish call instead, without the source's own lateness (p99/max ms in the three runs: "
        f"{lates}); floor: the later of the two wheels)"
    )
    own = ", ".join(
        f"{r[k]['source_cpu_percent']:.0f} / {r[k]['cpu_percent']:.0f} %"
        for k in ("floor", "per-sample", "traced")
    )
    print(f"(the benchmark's own source / sink CPU in the three runs, of one core: {own})")
    b, d = _decompose(r["traced"])
    total = 1e3 * (b[8] - b[0])
    ok = np.isfinite(total)
    tail = ok & (total >= np.nanpercentile(total, 99))
    print("\nlatency decomposition (traced node), ms per sample")
    print(f"{'stage':34s} {'p50':>7s} {'p99':>7s} {'mean of the slowest 1 %':>24s}")
    for name, x in zip(STAGES, 1e3 * d, strict=True):
        p50, p99 = _pct(x[ok])
        print(f"{name:34s} {p50:7.3f} {p99:7.3f} {np.mean(x[tail]):24.3f}")
    p50, p99 = _pct(total)
    print(
        f"{'total: stamp -> sink receive':34s} {p50:7.3f} {p99:7.3f} {np.mean(total[tail]):24.3f}"
    )
    p50, p99 = _pct(1e3 * (b[7] - b[2])[ok])
    print(f"{'(the node: receive -> published)':34s} {p50:7.3f} {p99:7.3f}")
    recv, take = _sink_latency(r["traced"])["wheels"]
    p50, p99 = _pct(1e3 * (take - recv))
    print(f"{'(sink: receive -> taken, not in total)':34s} {p50:7.3f} {p99:7.3f}")
    z = np.load(r["traced"]["trace"])
    takes = z["take"][:, 5]
    m = takes[_grid(z["take"][:, 1], r["traced"]["wall0"], int(r["traced"]["sent"])) >= 0]
    _, sizes = np.unique(m, return_counts=True)
    pauses = z["gc"]
    for gen in range(3):
        d = 1e3 * pauses[pauses[:, 1] == gen, 2]
        if d.size:
            print(f"(garbage collector, generation {gen}: {d.size} pauses, max {d.max():.2f} ms)")
    if sizes.size:
        print(
            f"(node: {sizes.size} takes with data, samples per take p50 {np.median(sizes):.0f}, "
            f"max {sizes.max()}; load {r['traced']['load'][0]:.1f}-{r['traced']['load'][1]:.1f})"
        )
    print(f"\nbatch input, Float64MultiArray of {N_BATCH} samples")
    print(
        f"{'path':32s} {'samples':>9s} {'received':>9s} {'samples/s':>11s} {'ratio':>6s}"
        f" {'load':>9s}"
    )
    bare_rate = r["bare"]["count"] / r["bare"]["seconds"]
    for key, name in (
        ("bare", "bare transport (no node)"),
        ("node", "through the deflection node"),
    ):
        x = r[key]
        rate = x["count"] / x["seconds"]
        print(
            f"{name:32s} {int(x['sent']):9d} {int(x['count']):9d} {rate:11.3e} "
            f"{rate / bare_rate:6.2f} {x['load'][0]:.1f}-{x['load'][1]:.1f}"
        )
    print(f"(node CPU {r['node']['node_cpu_percent']:.0f} % of one core during the batch run)")


def main() -> None:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--role", choices=["source", "sink", "node"], default="source")
    ap.add_argument(
        "--mode", choices=["samples", "bare-samples", "bare", "node"], default="samples"
    )
    ap.add_argument("--expected", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--out", default="")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument(
        "--flush-period-s", type=float, default=None, help="node parameter flush_period_s"
    )
    args = ap.parse_args()
    if args.flush_period_s is not None:
        NODE_ARGS.extend(["-p", f"flush_period_s:={args.flush_period_s}"])
        os.environ["BENCH_FLUSH_PERIOD_S"] = str(args.flush_period_s)
    elif os.environ.get("BENCH_FLUSH_PERIOD_S"):
        NODE_ARGS.extend(["-p", f"flush_period_s:={os.environ['BENCH_FLUSH_PERIOD_S']}"])
    if args.role == "sink":
        sink(args.mode, args.expected, args.timeout, args.out)
    elif args.role == "node":
        traced_node(args.out)
    else:
        source(args.seconds)


if __name__ == "__main__":
    main()
