"""A locomotive in one process against one process per node, side by side in one run.

N wheelsets (default 6), each fed 2 kHz batch input on both topics (``contact_force/batch`` and
``acceleration/batch``, Float64MultiArray N x 3, 100-sample batches at 20 Hz, paced at real
time) from this process over Fast DDS (localhost). Two hosts, one after the other on the same
data:

- ``one process``: ``wheelset-monitor run --namespace /w1 ... --namespace /wN`` (2N nodes on one
  executor);
- ``2N processes``: ``deflection_node`` and ``frf_monitor_node`` per wheelset
  (``--ros-args -r __ns:=/wK``).

Measured over the publishing window only (start-up excluded): CPU seconds of the host
process(es) (utime + stime from /proc), the resident set size at the end (sum of VmRSS), and
the deflection/batch rows received per wheelset against the rows sent (lossless = equal).

Run: ``python bench/bench_run.py [--wheelsets 6] [--duration 20]`` (set ROS_DOMAIN_ID).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray

from wheelset_monitor.ros.common import signal_qos
from wheelset_monitor.signals.messages import batch_data, fill_batch_layout, to_float64_sequence

FS = 2000.0
BATCH = 100
TICK = os.sysconf("SC_CLK_TCK")


def _exe(name: str) -> str:
    exe = shutil.which(name, path=str(Path(sys.executable).parent))
    if exe is None:
        raise SystemExit(f"error: {name} not found beside {sys.executable}")
    return exe


def _cpu_s(pids: list[int]) -> float:
    total = 0
    for pid in pids:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / TICK


def _rss_mib(pids: list[int]) -> float:
    kib = 0
    for pid in pids:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                kib += int(line.split()[1])
    return kib / 1024.0


def _messages(duration: float, seed: int) -> list[tuple[list[float], list[float]]]:
    """(force batch data, accel batch data) per 100-sample batch: static load + noise."""
    rng = np.random.default_rng(seed)
    n = round(duration * FS)
    t = np.arange(n) / FS
    q = 1.0e5 + 5.0e3 * rng.standard_normal((n, 2))
    a = 0.5 * rng.standard_normal((n, 2))
    out = []
    for i in range(0, n, BATCH):
        s = slice(i, i + BATCH)
        f = to_float64_sequence(batch_data(t[s], q[s, 0], q[s, 1]).reshape(-1))
        y = to_float64_sequence(batch_data(t[s], a[s, 0], a[s, 1]).reshape(-1))
        out.append((f, y))
    return out


def _one(label: str, cmds: list[list[str]], namespaces: list[str], batches: list) -> dict:
    env = dict(os.environ)
    logs = [tempfile.TemporaryFile() for _ in cmds]  # noqa: SIM115  (stderr, shown if it fails)
    procs = [
        subprocess.Popen(c, env=env, stdout=subprocess.DEVNULL, stderr=log)
        for c, log in zip(cmds, logs, strict=True)
    ]
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("bench_run_feeder", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    qos = signal_qos(10000)
    rows = dict.fromkeys(namespaces, 0)
    pubs = []
    for ns in namespaces:
        pf = node.create_publisher(Float64MultiArray, f"{ns}/contact_force/batch", qos)
        pa = node.create_publisher(Float64MultiArray, f"{ns}/acceleration/batch", qos)
        pubs.append((pf, pa))

        def count(msg: Float64MultiArray, ns: str = ns) -> None:
            rows[ns] += len(msg.data) // 19

        node.create_subscription(Float64MultiArray, f"{ns}/deflection/batch", count, qos)
    try:
        deadline = time.monotonic() + 300.0
        while not all(
            pf.get_subscription_count() >= 2 and pa.get_subscription_count() >= 1
            for pf, pa in pubs
        ):
            if time.monotonic() > deadline or any(p.poll() is not None for p in procs):
                raise SystemExit(f"error: {label}: the nodes did not come up")
            ex.spin_once(timeout_sec=0.05)
        pids = [p.pid for p in procs]
        cpu0, w0 = _cpu_s(pids), time.monotonic()
        period = BATCH / FS
        for k, (f, y) in enumerate(batches):
            while time.monotonic() < w0 + k * period:  # pacing at real time
                ex.spin_once(timeout_sec=max(0.0, w0 + k * period - time.monotonic()))
            for pf, pa in pubs:
                mf, ma = Float64MultiArray(), Float64MultiArray()
                fill_batch_layout(mf, BATCH, "t,left,right")
                fill_batch_layout(ma, BATCH, "t,left,right")
                mf.data, ma.data = f, y
                pf.publish(mf)
                pa.publish(ma)
        sent = len(batches) * BATCH
        deadline = time.monotonic() + 120.0
        while min(rows.values()) < sent and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        wall = time.monotonic() - w0
        cpu = _cpu_s(pids) - cpu0
        rss = _rss_mib(pids)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
        codes = []
        for p in procs:
            try:
                codes.append(p.wait(timeout=60))
            except subprocess.TimeoutExpired:  # seen once: Fast DDS deadlocked destroying the
                p.kill()  # participant while 11 others were leaving (main thread in
                p.wait()  # DomainParticipant::set_listener, a discovery callback blocked)
                codes.append(-999)
        for c, code, log in zip(cmds, codes, logs, strict=True):
            log.seek(0)
            text = log.read().decode(errors="replace")
            log.close()
            if code == -999:
                print(f"{label}: {' '.join(c)} did not exit 60 s after SIGINT", file=sys.stderr)
            elif code != 0:
                tail = "\n    ".join(text.strip().splitlines()[-15:])
                print(f"{label}: {' '.join(c)} exited {code}:\n    {tail}", file=sys.stderr)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    return {
        "label": label,
        "processes": len(procs),
        "cpu_s": cpu,
        "wall_s": wall,
        "rss_mib": rss,
        "received": min(rows.values()),
        "sent": sent,
        "exit": codes,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheelsets", type=int, default=6)
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of data per wheelset")
    a = ap.parse_args()
    namespaces = [f"/w{k + 1}" for k in range(a.wheelsets)]
    batches = _messages(a.duration, 1)
    wm = _exe("wheelset-monitor")
    one = [[wm, "run", *[x for ns in namespaces for x in ("--namespace", ns)]]]
    many = [
        [_exe(script), "--ros-args", "-r", f"__ns:={ns}"]
        for ns in namespaces
        for script in ("deflection_node", "frf_monitor_node")
    ]
    results = [
        _one("one process (run)", one, namespaces, batches),
        _one(f"{2 * a.wheelsets} processes", many, namespaces, batches),
    ]
    print(
        f"{a.wheelsets} wheelsets x {a.duration:g} s of 2 kHz batch input on both topics "
        f"(load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
    )
    print(f"{'host':<20} {'procs':>5} {'CPU s':>7} {'CPU/data s':>10} {'RSS MiB':>8} "
          f"{'rows recv/sent':>16} {'exit':>6}")  # fmt: skip
    for r in results:
        print(
            f"{r['label']:<20} {r['processes']:>5} {r['cpu_s']:>7.2f} "
            f"{r['cpu_s'] / a.duration:>10.3f} {r['rss_mib']:>8.1f} "
            f"{r['received']:>7}/{r['sent']:<8} {max(r['exit']):>6}"
        )
    base, alt = results[1], results[0]
    print(
        f"one process / {base['processes']} processes: CPU {alt['cpu_s'] / base['cpu_s']:.2f}x, "
        f"RSS {alt['rss_mib'] / base['rss_mib']:.2f}x"
    )


if __name__ == "__main__":
    main()
