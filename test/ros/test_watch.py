"""``wheelset-monitor watch [NAMESPACE]`` against a real FRF monitor node (issue 9, item 6)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path

import pytest
from helpers import RUN_NS, assert_clean_error, run_cli, start_node_process, stop_node_process

from wheelset_monitor.ros.watch import Row, format_table

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def node() -> Iterator[str]:
    """A real frf_monitor_node in its own namespace (publishing STALE "no input")."""
    exe = shutil.which("frf_monitor_node", path=str(Path(sys.executable).parent))
    assert exe, "console script frf_monitor_node not installed"
    ns = f"{RUN_NS}_watch"
    args = ["--ros-args", "-r", f"__ns:={ns}", "-p", "diagnostics_period_s:=0.5"]
    proc = start_node_process(exe, args)
    try:
        yield ns
    finally:
        stop_node_process(proc)


def test_watch_shows_the_nodes_statuses(node: str) -> None:
    proc = run_cli("watch", node, "--count", "2", "--timeout", "90")
    assert proc.returncode == 0, proc.stderr
    tables = [t for t in proc.stdout.split("\n\n") if t.strip()]
    assert len(tables) == 2, proc.stdout
    last = tables[-1].splitlines()
    assert last[0].startswith(f"{node}  /diagnostics")
    assert last[1].split()[:8] == [
        "status",
        "level",
        "freq",
        "Hz",
        "base",
        "Hz",
        "shift",
        "%",
    ]
    rows = {ln.split()[0] + " " + ln.split()[1]: ln for ln in last[3:]}
    assert set(rows) == {f"{node}/frf_monitor: {s}" for s in ("inputs", "mode_1", "mode_2")}
    for name, line in rows.items():
        assert line.split()[2] == "STALE", line  # no input yet: never OK
        if name.endswith("mode_1"):
            assert "89.5338" in line  # the baseline column
            assert "stale: no input" in line  # the reason


def test_watch_another_namespace_times_out_with_one_line(node: str) -> None:
    proc = run_cli("watch", f"{node}_nobody", "--once", "--timeout", "3")
    assert_clean_error(proc, f"{node}_nobody", "no /diagnostics", "3 s")


def test_format_table_levels_numbers_reasons() -> None:
    rows = {
        "/a/frf_monitor: mode_1": Row(
            "/a/frf_monitor: mode_1",
            2,
            "shift -1.02 % (z -9.1)",
            {"frequency_hz": "88.62", "shift_percent": "-1.02", "method": "frf", "verdict": "yes"},
        ),
        "/a/frf_monitor: mode_2": Row("/a/frf_monitor: mode_2", 3, "waiting", {}),
    }
    text = format_table(rows).splitlines()
    assert text[2].split() == [
        "/a/frf_monitor:",
        "mode_1",
        "ERROR",
        "88.6200",
        "-1.0200",
        "frf",
        "yes",
        "shift",
        "-1.02",
        "%",
        "(z",
        "-9.1)",
    ]
    assert text[3].split()[2:] == ["STALE", "waiting"]


def test_watch_without_rclpy_is_one_error_line() -> None:
    code = textwrap.dedent(
        """
        import importlib.abc, sys
        class NoRos(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("rclpy", "diagnostic_msgs"):
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None
        sys.meta_path.insert(0, NoRos())
        from wheelset_monitor.cli.main import main
        sys.exit(main(["watch", "--once"]))
        """
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60
    )
    assert_clean_error(proc, "watch needs the module 'rclpy'")


def _start_node(script: str, ns: str, period: float) -> subprocess.Popen[bytes]:
    exe = shutil.which(script, path=str(Path(sys.executable).parent))
    assert exe, f"console script {script} not installed"
    args = ["--ros-args", "-r", f"__ns:={ns}", "-p", f"diagnostics_period_s:={period}"]
    return start_node_process(exe, args)


def _wait_for_publishers(ns: str, n: int, timeout_s: float = 60.0) -> None:
    """Until ``n`` nodes of ``ns`` publish /diagnostics (the ROS graph, seen from a probe) and
    each has published once: a node still starting (its publisher made, its pipeline being
    configured, its imports loading the two cores) is not yet what a watch is tested against."""
    import time

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        probe = Node("probe", context=ctx)
        heard: set[str] = set()

        def on_diag(msg: DiagnosticArray) -> None:
            heard.update(
                st.name.split(":", 1)[0] for st in msg.status if st.name.startswith(ns + "/")
            )

        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 50)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(probe)
        deadline = time.monotonic() + timeout_s
        while True:
            infos = probe.get_publishers_info_by_topic("/diagnostics")
            if sum(i.node_namespace == ns for i in infos) >= n and len(heard) >= n:
                break
            assert time.monotonic() < deadline, f"not {n} /diagnostics publishers in {ns}"
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def two_nodes() -> Iterator[str]:
    """An FRF monitor (every 0.3 s) and a deflection node (every 2 s) in one namespace."""
    ns = f"{RUN_NS}_watch2"
    procs = [_start_node("frf_monitor_node", ns, 0.3), _start_node("deflection_node", ns, 2.0)]
    try:
        _wait_for_publishers(ns, 2)  # both running (a watch can only wait for nodes that exist)
        yield ns
    finally:
        for p in procs:
            p.terminate()  # both at once: their shutdowns overlap
        for p in procs:
            stop_node_process(p, terminate=False)


def _tables(out: str) -> list[list[str]]:
    return [t.splitlines() for t in out.split("\n\n") if t.strip()]


def test_watch_once_waits_for_every_node_of_the_namespace(two_nodes: str) -> None:
    """Issue 20: --once printed the first message (the FRF monitor's, every 0.3 s) without the
    deflection node's (every 2 s); --count counted messages. Now each table has every status of
    the namespace, and --count 2 prints two such tables. The nodes are named (--expect, one
    relative, one absolute): a CI run on a loaded machine discovered the FRF monitor after the
    2 s the watch then waited for discovery, and its tables lacked it."""
    ns = two_nodes
    want = {f"{ns}/frf_monitor: {s}" for s in ("inputs", "mode_1", "mode_2")}
    want.add(f"{ns}/deflection: inputs")
    proc = run_cli(
        "watch", ns, "--count", "2", "--timeout", "60",
        "--expect", "frf_monitor", "--expect", f"{ns}/deflection",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    tables = _tables(proc.stdout)
    assert len(tables) == 2, proc.stdout
    for table in tables:
        rows = {" ".join(ln.split()[:2]) for ln in table[3:]}
        assert rows == want, table


def test_watch_names_an_expected_node_that_never_speaks(node: str) -> None:
    """--expect a node that does not run: the table of those heard, then one error line naming
    the one not heard; a name outside the namespace and an empty name are refused."""
    proc = run_cli(
        "watch", node, "--once", "--timeout", "10", "--discovery", "0", "--expect", "ghost"
    )  # fmt: skip
    assert_clean_error(proc, f"{node}/ghost", "within 10 s")
    assert f"{node}/frf_monitor: mode_1" in proc.stdout  # the others were shown
    for bad, words in (("/elsewhere/x", ("'/elsewhere/x'", "not in the watched")), ("", ("''",))):
        proc = run_cli("watch", node, "--once", "--expect", bad)
        assert_clean_error(proc, "--expect", *words)
    proc = run_cli("watch", node, "--once", "--discovery", "-1")
    assert_clean_error(proc, "--discovery", "-1")


def _watch_proc(ns: str, ignore_sigint: bool = False) -> subprocess.Popen[str]:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)

    def child() -> None:
        if ignore_sigint:  # as a background job of a non-interactive shell starts it
            signal.signal(signal.SIGINT, signal.SIG_IGN)

    from helpers import wheelset_monitor_cmd

    return subprocess.Popen(
        [*wheelset_monitor_cmd(), "watch", ns],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=child,
    )


@pytest.mark.parametrize(("sig", "ignored"), [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_watch_ends_cleanly_on_sigterm_and_on_an_inherited_ignored_sigint(
    node: str, sig: int, ignored: bool
) -> None:
    """SIGTERM ended watch with 143; started with SIGINT ignored it ran on after Ctrl-C."""
    proc = _watch_proc(node, ignore_sigint=ignored)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # the first table's title: watch is running
        assert first.startswith(node), first
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, (proc.returncode, err)
    assert "Traceback" not in err, err
