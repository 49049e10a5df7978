"""The deflection node end to end over Fast DDS (three processes: source, node, sink).

1. Per-sample input at 2 kHz on both wheels (WrenchStamped, stamped on a regular 2 kHz grid
   of wall-clock time, published on schedule): delivered count of ``deflection/wheels``
   (lossless?), latency p50 / p99 from the sample stamp to reception by the sink.
2. Batch input (Float64MultiArray of 1000 samples, as fast as the transport takes it):
   throughput in samples/s through the node (``contact_force/batch`` -> ``deflection/batch``)
   against the bare transport measured in the same run (the same source and sink code, the sink
   subscribed to ``contact_force/batch`` directly, no node).

The node is the real console script (``deflection_node``); source and sink are this script.
Run: python bench/bench_deflection_node.py [--seconds 10]
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))

import argparse
import json
import select
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

NS = "/bench_axle"
WARMUP_END = 1e6  # data times below this are warm-up [s]; measured data has wall-clock times
N_BATCH = 1000
EXTRA_NODE_ARGS: list[str] = []


def sink(mode: str, expected: int, timeout: float) -> None:
    """Subscribe, count, time; print one JSON line at the end.

    The sink polls its subscription every 0.5 ms and takes all queued messages (no executor:
    rclpy's executor costs about 100 us per message and would make the sink the bottleneck).
    """
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from wheelset_monitor.ros.common import signal_qos

    rclpy.init()
    node = Node("bench_sink", namespace=NS)
    qos = signal_qos(10000)
    if mode == "samples":
        sub = node.create_subscription(JointState, "deflection/wheels", lambda m: None, qos)
        width = 0
    else:
        topic, width = ("deflection/batch", 19) if mode == "node" else ("contact_force/batch", 3)
        sub = node.create_subscription(Float64MultiArray, topic, lambda m: None, qos)
    deadline = time.time() + 20.0
    while sub.get_publisher_count() == 0 and time.time() < deadline:
        time.sleep(0.01)  # discovery
    print("READY", flush=True)
    lat: list[float] = []
    count = 0
    first = last = 0.0
    got = False
    deadline = time.time() + timeout
    while count < expected and time.time() < deadline:
        with sub.handle:
            info = sub.handle.take_message(sub.msg_type, False)
        if info is None:
            time.sleep(0.0005)  # poll period of the sink
            continue
        now = time.time()
        msg = info[0]
        if not got:
            print("GOT", flush=True)  # the path is up (writers matched): measure from now
            got = True
        if width == 0:
            stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if stamp < WARMUP_END:
                continue
            lat.append(now - stamp)
            count += 1
        else:
            if msg.data[0] < WARMUP_END:
                continue
            if count == 0:
                first = now
            count += len(msg.data) // width
            last = now
    out: dict[str, float] = {"count": count, "first": first, "last": last}
    if lat:
        ms = 1e3 * np.asarray(lat)
        out.update(p50_ms=float(np.percentile(ms, 50)), p99_ms=float(np.percentile(ms, 99)))
        out.update(max_ms=float(ms.max()))
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _start_sink(mode: str, expected: int, timeout: float) -> subprocess.Popen[str]:
    cmd = [sys.executable, __file__, "--role", "sink", "--mode", mode]
    cmd += ["--expected", str(expected), "--timeout", str(timeout)]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)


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


def _result(proc: subprocess.Popen[str]) -> dict[str, float]:
    out, _ = proc.communicate(timeout=120)
    return dict(json.loads(out.strip().splitlines()[-1]))


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process [s] (Linux /proc; nan elsewhere)."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _start_node() -> subprocess.Popen[bytes]:
    exe = shutil.which("deflection_node", path=str(Path(sys.executable).parent))
    if exe is None:
        raise RuntimeError("console script deflection_node not found (pip install -e .)")
    cfg = (
        Path(__file__).resolve().parent.parent
        / "wheelset_monitor"
        / "config"
        / "wheelset_060ea.yaml"
    )
    cmd = [exe, "--ros-args", "--params-file", str(cfg), "-r", f"__ns:={NS}"]
    cmd += ["--log-level", "warn", *EXTRA_NODE_ARGS]
    return subprocess.Popen(cmd)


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
    qos = signal_qos(10000)
    pub_l = node.create_publisher(WrenchStamped, "contact_force/left", qos)
    pub_r = node.create_publisher(WrenchStamped, "contact_force/right", qos)
    pub_b = node.create_publisher(Float64MultiArray, "contact_force/batch", qos)
    rng = np.random.default_rng(0)
    results: dict[str, dict[str, float]] = {}

    def wait_matched(pub: object, n: int) -> None:
        deadline = time.time() + 20.0
        while pub.get_subscription_count() < n:  # type: ignore[attr-defined]
            if time.time() > deadline:
                raise RuntimeError("publisher not matched")
            time.sleep(0.01)  # discovery only (not a test)

    fs = 2000.0
    n_msgs = max(200, int(seconds * 200))
    total = n_msgs * N_BATCH
    data = []
    for k in range(n_msgs):
        t = (k * N_BATCH + np.arange(N_BATCH)) / fs + 2.0 * WARMUP_END
        f = 1e5 + 5000.0 * rng.standard_normal((2, N_BATCH))
        data.append(to_float64_sequence(batch_data(t, f[0], f[1])))

    def batch_run(mode: str, subscribers: int, pid: int = 0) -> dict[str, float]:
        sink_p = _start_sink(mode, total, 60.0)
        wait_matched(pub_b, subscribers)
        _wait_ready(sink_p)
        msg = Float64MultiArray()
        fill_batch_layout(msg, N_BATCH, "t,left,right")

        def warm(k: int) -> None:
            t = 1.0 + (k * N_BATCH + np.arange(N_BATCH)) / fs
            msg.data = to_float64_sequence(batch_data(t, np.ones(N_BATCH), np.ones(N_BATCH)))
            pub_b.publish(msg)

        _warm_up(sink_p, warm)
        cpu0 = _cpu_seconds(pid) if pid else 0.0
        start = time.time()
        for k in range(n_msgs):
            msg.data = data[k]
            pub_b.publish(msg)
        res = _result(sink_p)
        res["sent"] = total
        res["seconds"] = res["last"] - start
        if pid:
            res["node_cpu_percent"] = 100.0 * (_cpu_seconds(pid) - cpu0) / res["seconds"]
        return res

    # --- 1. bare transport (no node running) ------------------------------------------------
    results["bare"] = batch_run("bare", 1)
    node_proc = _start_node()
    try:
        # --- 2. per-sample at 2 kHz --------------------------------------------------------
        n = int(seconds * fs)
        sink_p = _start_sink("samples", n, seconds + 30.0)
        wait_matched(pub_l, 1)
        wait_matched(pub_r, 1)
        _wait_ready(sink_p)
        q = 1e5 + 5000.0 * rng.standard_normal((2, n))
        ml, mr = WrenchStamped(), WrenchStamped()

        def warm_sample(k: int) -> None:
            for m, p in ((ml, pub_l), (mr, pub_r)):
                m.header.stamp.sec, m.header.stamp.nanosec = seconds_to_stamp_parts(1.0 + k / fs)
                m.wrench.force.z = 1e5
                p.publish(m)

        _warm_up(sink_p, warm_sample)
        cpu0 = _cpu_seconds(node_proc.pid)
        t0 = time.perf_counter() + 0.1
        wall0 = time.time() + 0.1
        late = 0.0
        for i in range(n):
            due = t0 + i / fs
            now = time.perf_counter()
            if due - now > 0.0005:
                time.sleep(due - now - 0.0003)  # pacing (a sensor driver's clock), not a wait
            while True:
                now = time.perf_counter()
                if now >= due:
                    break
            late = max(late, now - due)
            # Stamped by the sensor's sample clock (a regular grid), as the integrator expects.
            stamp = seconds_to_stamp_parts(wall0 + i / fs)
            ml.header.stamp.sec, ml.header.stamp.nanosec = stamp
            mr.header.stamp.sec, mr.header.stamp.nanosec = stamp
            ml.wrench.force.z = float(q[0, i])
            mr.wrench.force.z = float(q[1, i])
            pub_l.publish(ml)
            pub_r.publish(mr)
        node_cpu = 100.0 * (_cpu_seconds(node_proc.pid) - cpu0) / (time.perf_counter() - t0)
        res = _result(sink_p)
        res["sent"] = n
        res["source_max_late_ms"] = 1e3 * late
        res["node_cpu_percent"] = node_cpu
        results["per-sample"] = res
        # --- 3. batch throughput through the node ------------------------------------------
        results["node"] = batch_run("node", 1, node_proc.pid)
    finally:
        node_proc.send_signal(signal.SIGINT)
        try:
            node_proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            node_proc.kill()
            node_proc.wait()
        node.destroy_node()
        rclpy.try_shutdown()
    _report(results, seconds)


def _report(r: dict[str, dict[str, float]], seconds: float) -> None:
    ps = r["per-sample"]
    print(f"deflection node, per-sample WrenchStamped, 2 kHz x 2 wheels, {seconds:.0f} s")
    print(f"{'':24s} {'sent':>8s} {'received':>9s} {'lost':>6s} {'p50 ms':>8s} {'p99 ms':>8s}")
    lost = int(ps["sent"] - ps["count"])
    print(
        f"{'deflection/wheels':24s} {int(ps['sent']):8d} {int(ps['count']):9d} {lost:6d} "
        f"{ps.get('p50_ms', float('nan')):8.3f} {ps.get('p99_ms', float('nan')):8.3f}"
    )
    print(
        f"(node CPU {ps['node_cpu_percent']:.0f} % of one core while sending; "
        f"source max lateness {ps['source_max_late_ms']:.2f} ms)"
    )
    print(f"\nbatch input, Float64MultiArray of {N_BATCH} samples")
    print(f"{'path':32s} {'samples':>9s} {'received':>9s} {'samples/s':>11s} {'ratio':>6s}")
    bare_rate = r["bare"]["count"] / r["bare"]["seconds"]
    for key, name in (
        ("bare", "bare transport (no node)"),
        ("node", "through the deflection node"),
    ):
        x = r[key]
        rate = x["count"] / x["seconds"]
        print(
            f"{name:32s} {int(x['sent']):9d} {int(x['count']):9d} {rate:11.3e} "
            f"{rate / bare_rate:6.2f}"
        )
    print(f"(node CPU {r['node']['node_cpu_percent']:.0f} % of one core during the batch run)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", choices=["source", "sink"], default="source")
    ap.add_argument("--mode", choices=["samples", "bare", "node"], default="samples")
    ap.add_argument("--expected", type=int, default=0)
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    if args.role == "sink":
        sink(args.mode, args.expected, args.timeout)
    else:
        source(args.seconds)


if __name__ == "__main__":
    main()
