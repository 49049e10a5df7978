"""``python -m wheelset_monitor.cli.demo`` (``make demo``): the whole system on the bundled bags.

1. The model: natural frequencies and receptance resonances of the paper's wheelset
   (``wheelset-monitor model``) and the receptance figures.
2. Live: the two real node executables (``deflection_node``, ``frf_monitor_node``) in the
   namespace ``/axle_1`` with ``use_sim_time``, fed by ``wheelset-monitor play`` of
   ``bags/commissioning`` with /clock; a listener records /diagnostics and the deflections;
   a summary and ``live_report.json``.
3. Offline: ``wheelset-monitor replay`` of the same bag, and a comparison with the live run.
4. The story: commissioning -> a later healthy run -> a run with mode_1 0.5 % lower, each
   replayed with ``--baseline`` the commissioning report.

Everything is bounded in time (about a minute in all) and the child processes are always
stopped. Outputs go to ``--out`` (default ``out/demo``). DDS stays on loopback.
"""

from __future__ import annotations

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("MPLBACKEND", "Agg")

import argparse
import json
import math
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..status import LEVEL_NAMES

REPO = Path(__file__).resolve().parents[2]
NS = "/axle_1"
STORY = ("commissioning", "later", "shifted")


def console_script(name: str, module: str) -> list[str]:
    """An installed console script, else ``python -m module`` (the same ``main``)."""
    for c in (
        shutil.which(name),
        str(Path(sys.executable).parent / name),
        str(Path(sys.prefix) / "lib" / "wheelset_monitor" / name),
    ):
        if c and Path(c).is_file() and os.access(c, os.X_OK):
            return [c]
    return [sys.executable, "-m", module]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    return env


def _cli(*args: str | Path) -> int:
    """Run ``wheelset-monitor ARGS`` in a subprocess, output shown."""
    cmd = [*console_script("wheelset-monitor", "wheelset_monitor"), *map(str, args)]
    print(f"$ wheelset-monitor {' '.join(map(str, args))}", flush=True)
    return subprocess.run(cmd, env=_env(), check=False, timeout=180).returncode


def _heading(text: str) -> None:
    print(f"\n=== {text} " + "=" * max(0, 72 - len(text)), flush=True)


def _spin_until(executor: Any, condition: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def _stop(procs: Sequence[subprocess.Popen[str]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def live_run(bag: Path, params: Path, out: Path, rate: float) -> dict[str, Any] | None:
    """Nodes + play of ``bag``; returns the live results (None if the nodes did not finish)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray

    from ..bag.io import BagReader
    from ..ros.common import signal_qos

    with BagReader(bag) as reader:
        samples = sum(
            int(np.asarray(m.data).size // 3)
            for _, _, m in reader.messages([f"{NS}/contact_force/batch"])
        )
    ros = ["--ros-args", "-r", f"__ns:={NS}", "-p", "use_sim_time:=true"]
    ros += ["--params-file", str(params)]
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    procs: list[subprocess.Popen[str]] = []
    ctx = Context()
    rclpy.init(context=ctx)
    node = Node("demo_listener", context=ctx)
    diags: list[Any] = []
    rows: list[np.ndarray] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 100)

    def on_rows(msg: Any) -> None:
        rows.append(np.asarray(msg.data).reshape(-1, 19))

    node.create_subscription(Float64MultiArray, f"{NS}/deflection/batch", on_rows, signal_qos())
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    final: dict[str, Any] = {}
    try:
        for script, module in (
            ("deflection_node", "wheelset_monitor.ros.deflection_node"),
            ("frf_monitor_node", "wheelset_monitor.ros.frf_monitor_node"),
        ):
            log = (logs / f"{script}.log").open("w")
            cmd = [*console_script(script, module), *ros]
            print(f"$ {script} {' '.join(ros)}", flush=True)
            procs.append(subprocess.Popen(cmd, stdout=log, stderr=log, text=True, env=_env()))

        def ready() -> bool:
            return (
                node.count_subscribers(f"{NS}/contact_force/batch") >= 2
                and node.count_subscribers(f"{NS}/acceleration/batch") >= 1
                and node.count_publishers(f"{NS}/deflection/batch") >= 1
            )

        if not _spin_until(ex, ready, 60.0):
            print("demo: the nodes did not come up within 60 s (see logs/)", file=sys.stderr)
            return None
        _spin_until(ex, lambda: False, 1.0)  # the writers' side of the matches may lag
        play_cmd = [*console_script("wheelset-monitor", "wheelset_monitor"), "play"]
        # The writers stay (--linger) until the nodes have taken everything: a lagging reader
        # loses what it has not taken when the writer goes. Stopped below once all is in.
        play_cmd += [str(bag), "--rate", str(rate), "--linger", "300"]
        # Both nodes take the forces: play starts only once both are matched.
        play_cmd += ["--subscribers", f"{NS}/contact_force/batch=2"]
        print(f"$ wheelset-monitor play {bag} --rate {rate}", flush=True)
        play = subprocess.Popen(play_cmd, env=_env(), text=True)
        procs.append(play)
        t0 = time.monotonic()

        published: dict[str, str] = {}

        def done() -> bool:
            for arr in diags[-4:]:
                names = {s.name: s for s in arr.status}
                inputs = names.get(f"{NS}/frf_monitor: inputs")
                if inputs is not None and _values(inputs).get("pipeline.rows") == str(samples):
                    final.update(names)
                dn = names.get(f"{NS}/deflection: inputs")
                if dn is not None:
                    published.update(_values(dn))
            got = sum(r.shape[0] for r in rows)
            # The deflection node's own count says it processed and published every sample;
            # this listener may miss its first outputs (the node's writer can match it a
            # moment late), so most of them are enough here.
            return (
                bool(final)
                and published.get("published.batch_samples") == str(samples)
                and got >= 0.95 * samples
            )

        finished = _spin_until(ex, done, 60.0 + 36.0 / max(rate, 0.5))
        print(f"live run: {time.monotonic() - t0:.1f} s wall", flush=True)
        if not finished:
            got = sum(r.shape[0] for r in rows)
            print(f"demo: live run incomplete ({got} of {samples} samples)", file=sys.stderr)
            return None
    finally:
        _stop(procs)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    live = np.concatenate(rows)
    return {"statuses": final, "rows": live, "samples": samples}


def _live_report(live: dict[str, Any]) -> dict[str, Any]:
    """report.json-like summary of the live run (from /diagnostics and deflection/batch)."""
    from ..deflection import STATIONS

    modes = []
    worst = 0
    for mode in ("mode_1", "mode_2"):
        st = live["statuses"][f"{NS}/frf_monitor: {mode}"]
        v = _values(st)
        level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
        worst = max(worst, level)

        def num(key: str, vals: dict[str, str] = v) -> float | None:
            x = float(vals[key])
            return x if math.isfinite(x) else None

        modes.append(
            {
                "name": mode,
                "frequency_hz": num("frequency_hz"),
                "sigma_hz": num("sigma_hz"),
                "damping_ratio": num("damping_ratio"),
                "baseline_hz": num("baseline_hz"),
                "baseline_source": v["baseline_source"],
                "shift_hz": num("shift_hz"),
                "shift_percent": num("shift_percent"),
                "status": LEVEL_NAMES[level],
            }
        )
    bending = live["rows"][:, 10:13]
    deflection = {
        name: {
            "rms_m": float(np.sqrt(np.mean(bending[:, i] ** 2))),
            "peak_m": float(np.max(np.abs(bending[:, i]))),
        }
        for i, name in enumerate(STATIONS)
    }
    return {
        "status": LEVEL_NAMES[worst],
        "modes": modes,
        "deflection": deflection,
        "input": {"duration_s": live["samples"] / 2000.0, "samples": live["samples"]},
        # False when the listener missed some deflection rows (then no rms comparison).
        "complete": int(live["rows"].shape[0]) == int(live["samples"]),
    }


def _compare(live: dict[str, Any], offline: dict[str, Any]) -> float:
    """Print live vs offline; returns the largest relative difference."""
    worst = 0.0
    print(f"{'':22s}{'live':>18s}{'offline':>18s}{'rel. diff':>12s}")
    for lm, om in zip(live["modes"], offline["modes"], strict=True):
        for key in ("frequency_hz", "sigma_hz", "damping_ratio"):
            a, b = lm[key], om[key]
            if a is None or b is None:
                print(f"{lm['name'] + ' ' + key:22s}{a!s:>18s}{b!s:>18s}")
                continue
            rel = abs(a - b) / max(abs(b), 1e-300)
            worst = max(worst, rel)
            print(f"{lm['name'] + ' ' + key:22s}{a:18.9g}{b:18.9g}{rel:12.1e}")
    for name, d in live["deflection"].items() if live["complete"] else ():
        a, b = d["rms_m"], offline["deflection"][name]["rms_m"]
        rel = abs(a - b) / b
        worst = max(worst, rel)
        print(f"{name + ' bending rms':22s}{a:18.9g}{b:18.9g}{rel:12.1e}")
    return worst


def _story_table(reports: dict[str, dict[str, Any]]) -> None:
    print(
        f"{'run':15s}{'mode':8s}{'f [Hz]':>11s}{'sigma':>8s}{'baseline':>11s}"
        f"{'shift [%]':>11s}  status"
    )
    for run, rep in reports.items():
        for m in rep["modes"]:
            f = m["frequency_hz"]
            print(
                f"{run:15s}{m['name']:8s}{f:11.4f}{m['sigma_hz']:8.4f}{m['baseline_hz']:11.4f}"
                f"{m['shift_percent']:+11.3f}  {m['status']} ({m['baseline_source']})"
            )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m wheelset_monitor.cli.demo", description=__doc__
    )
    parser.add_argument("--out", default="out/demo", help="output directory (out/demo)")
    parser.add_argument("--bags", default=str(REPO / "bags"), help="the sample bags")
    parser.add_argument("--params", default=None, help="parameter YAML (config/ 060EA)")
    parser.add_argument("--rate", type=float, default=5.0, help="play rate for the live run (5)")
    parser.add_argument("--no-live", action="store_true", help="skip the live nodes")
    args = parser.parse_args(argv)
    from ..config.params import default_config_path

    t_start = time.monotonic()
    out = Path(args.out)
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    bags = Path(args.bags)
    params = Path(args.params) if args.params else default_config_path()
    status = 0

    _heading("1. the model (the paper's 060EA wheelset, 4-DOF assumed modes)")
    status |= _cli("model", "--params", params, "--plot", out / "receptance.png")

    missing = [b for b in STORY if not (bags / b).exists()]
    if missing:
        print(f"demo: sample bags {missing} not found in {bags}", file=sys.stderr)
        return 1

    live = None
    if not args.no_live:
        _heading(f"2. live: both nodes in {NS} (use_sim_time) fed by play of commissioning")
        live = live_run(bags / "commissioning", params, out, args.rate)
        if live is None:
            status = 1
        else:
            live_rep = _live_report(live)
            (out / "live_report.json").write_text(json.dumps(live_rep, indent=2) + "\n")
            _story_table({"live": live_rep})
            for name, d in live_rep["deflection"].items():
                print(f"  bending {name:12s} rms {d['rms_m'] * 1e6:8.3f} um")

    _heading("3. offline: replay of the same bag")
    reports: dict[str, dict[str, Any]] = {}
    status |= _cli(
        "replay", bags / "commissioning", "-o", out / "commissioning", "--params", params
    )
    reports["commissioning"] = json.loads((out / "commissioning" / "report.json").read_text())
    if live is not None:
        worst = _compare(_live_report(live), reports["commissioning"])
        from ..bag.io import BagReader

        with BagReader(out / "commissioning" / "bag") as reader:
            offline_rows = np.concatenate(
                [
                    np.asarray(m.data).reshape(-1, 19)
                    for _, _, m in reader.messages([f"{NS}/deflection/batch"])
                ]
            )
        live_rows = live["rows"]
        index = np.clip(np.searchsorted(offline_rows[:, 0], live_rows[:, 0]), 0, None)
        index = np.minimum(index, offline_rows.shape[0] - 1)
        same = bool(np.array_equal(offline_rows[index], live_rows))
        if not same:
            status = 1
        print(
            f"largest relative difference live vs offline: {worst:.1e} (mode values carry 9 "
            f"digits on /diagnostics); deflection time series identical: {same} "
            f"({live_rows.shape[0]} of {offline_rows.shape[0]} rows heard by the listener)"
        )

    _heading("4. the story: commissioning -> later run -> shifted run (--baseline)")
    base = out / "commissioning" / "report.json"
    for name in STORY[1:]:
        status |= _cli(
            "replay", bags / name, "-o", out / name, "--params", params, "--baseline", base
        )
        reports[name] = json.loads((out / name / "report.json").read_text())
    print()
    _story_table(reports)
    print(
        f"\nplots: {out}/receptance.png, {out}/<run>/frf.png, modes.png, deflection.png; "
        f"reports: {out}/<run>/report.json"
    )
    print(f"demo finished in {time.monotonic() - t_start:.0f} s, status {status}")
    return status


if __name__ == "__main__":
    sys.exit(main())
