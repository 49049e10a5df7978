"""``wheelset-monitor fleet`` on a real Dask cluster: a ``dask scheduler`` and ``dask worker``
processes on 127.0.0.1, the real command line, bags written by ``synth``. The table must equal
per-bag ``replay`` to 1e-9; bad bags give error rows while the others are processed; a rerun
skips what is done; a worker killed in the middle of a run has its work done by another."""

from __future__ import annotations

import heapq
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from helpers import REPO, run_cli, wheelset_monitor_cmd

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")

from wheelset_monitor.bag.io import BagReader, BagWriter, msg_type
from wheelset_monitor.cli.main import main as cli_main
from wheelset_monitor.fleet import read_parquet

DAY = 86400.0
T0 = 1_796_000_000.0  # 2026-11-30: calendar times for the trend
DURATION = 20.0
#: Verdicts on 20 s records (9 segments of 4 s, 7.3 independent averages), fleet and replay.
SETS = ("--set", "monitor.min_averaging_s=10")
NUMERIC = (
    "frequency_hz",
    "sigma_hz",
    "damping_ratio",
    "baseline_hz",
    "shift_hz",
    "shift_percent",
)
WAIT_S = 60.0
#: The options of the fleet runs over the fixture's folder: commissioning from each axle's
#: first run, and /axle_2's own wheelset.id.
FLEET_ARGS = ("--commissioning", "1", "--axle-set", "/axle_2:wheelset.id=LOCO7-A2", *SETS)


def _synth(path: Path, *args: Any) -> None:
    assert cli_main(["synth", "-o", str(path), "--duration", str(DURATION), *map(str, args)]) == 0


def _merge(dst: Path, *srcs: Path) -> None:
    """One bag holding the messages of several (two wheelset namespaces in one recording)."""
    readers = [BagReader(s) for s in srcs]
    for r in readers:
        r.open()
    try:
        with BagWriter(dst, "sqlite3") as w:
            streams = [r.raw_messages() for r in readers]
            for topic, msgtype, t_ns, raw in heapq.merge(*streams, key=lambda m: m[2]):
                w.write_raw(topic, msgtype, t_ns, raw)
    finally:
        for r in readers:
            r.close()


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Good bags of two axles over four days (one of them holding both axles, /axle_1 there
    1 % low in mode_1), a truncated bag, a bag without the monitor's topics, a file that is
    no bag."""
    tmp = tmp_path_factory.mktemp("fleet-bags")
    root = tmp / "fleet"
    root.mkdir()
    b: dict[str, Path] = {}
    b["a1_d1"] = root / "a1_d1"
    _synth(b["a1_d1"], "--namespace", "axle_1", "--seed", 1, "--start-time", T0 + DAY)
    b["a1_d2"] = root / "a1_d2"
    _synth(b["a1_d2"], "--namespace", "axle_1", "--seed", 2, "--start-time", T0 + 2 * DAY)
    parts = tmp / "parts"
    _synth(
        parts / "x1",
        "--namespace",
        "axle_1",
        "--seed",
        3,
        "--start-time",
        T0 + 3 * DAY,
        "--shift",
        "mode_1=-1%",
    )
    _synth(parts / "x2", "--namespace", "axle_2", "--seed", 4, "--start-time", T0 + 3 * DAY)
    b["both"] = root / "both_d3"
    _merge(b["both"], parts / "x1", parts / "x2")
    # truncated: the storage file cut to 40 % (a recorder that lost power)
    b["truncated"] = root / "truncated"
    shutil.copytree(b["a1_d2"], b["truncated"])
    db = next(b["truncated"].glob("*.db3"))
    db.write_bytes(db.read_bytes()[: int(db.stat().st_size * 0.4)])
    # a bag of other topics only
    b["other"] = root / "other"
    with BagWriter(b["other"], "sqlite3") as w:
        String = msg_type("std_msgs/msg/String")
        for i in range(3):
            w.write("/chatter", int((T0 + i) * 1e9), String(data=f"hello {i}"))
    # not a bag at all
    b["garbage"] = root / "garbage.db3"
    b["garbage"].write_bytes(b"this is no sqlite database\n" * 10)
    return b


def _dask(*args: str) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe), *args] if exe.is_file() else [sys.executable, "-m", "dask", *args]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(REPO), env.get("PYTHONPATH")) if p)
    env["MPLBACKEND"] = "Agg"
    return env


class Cluster:
    """A real dask scheduler and workers on 127.0.0.1 (processes of their own)."""

    def __init__(self, tmp: Path) -> None:
        self.tmp = tmp
        self.file = tmp / "scheduler.json"
        self.procs: list[subprocess.Popen[bytes]] = []
        log = (tmp / "scheduler.log").open("wb")
        self.procs.append(
            subprocess.Popen(
                _dask(
                    "scheduler",
                    "--host",
                    "127.0.0.1",
                    "--port",
                    "0",
                    "--no-dashboard",
                    "--scheduler-file",
                    str(self.file),
                ),
                stdout=log,
                stderr=subprocess.STDOUT,
                env=_env(),
            )
        )
        deadline = time.monotonic() + WAIT_S
        while not (self.file.is_file() and self.file.stat().st_size > 0):
            assert self.procs[0].poll() is None, (tmp / "scheduler.log").read_text()
            assert time.monotonic() < deadline, "the scheduler wrote no scheduler file"
            time.sleep(0.05)  # a bounded poll of a file another process writes
        self.address = json.loads(self.file.read_text())["address"]
        from distributed import Client

        self.client = Client(self.address, timeout="30s")

    def add_worker(self, name: str) -> None:
        log = (self.tmp / f"{name}.log").open("wb")
        self.procs.append(
            subprocess.Popen(
                _dask(
                    "worker",
                    "--scheduler-file",
                    str(self.file),
                    "--nthreads",
                    "1",
                    "--memory-limit",
                    "1GiB",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--name",
                    name,
                ),
                stdout=log,
                stderr=subprocess.STDOUT,
                env=_env(),
            )
        )

    def wait_for_workers(self, n: int) -> None:
        self.client.wait_for_workers(n, timeout=WAIT_S)

    def close(self) -> None:
        try:
            self.client.shutdown()  # the scheduler closes its workers, then itself
        finally:
            self.client.close()
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    c = Cluster(tmp_path_factory.mktemp("dask"))
    try:
        c.add_worker("w1")
        c.add_worker("w2")
        c.wait_for_workers(2)
        yield c
    finally:
        c.close()


def _fleet(*args: Any) -> subprocess.CompletedProcess[str]:
    return run_cli("fleet", *args, timeout=300)


@pytest.fixture(scope="module")
def first(
    bags: dict[str, Path], cluster: Cluster, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]]:
    out = tmp_path_factory.mktemp("fleet-out") / "out"
    proc = _fleet(bags["a1_d1"].parent, "-o", out, "--scheduler", cluster.address, *FLEET_ARGS)
    return out, proc, read_parquet(out / "results.parquet")


def _replay(bag: Path, ns: str, out: Path, *args: Any) -> dict[str, Any]:
    argv = ["replay", str(bag), "-o", str(out), "--namespace", ns, "--no-plots", "--quiet"]
    assert cli_main([*argv, *SETS, *map(str, args)]) == 0
    return dict(json.loads((out / "report.json").read_text()))


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-9)


def test_table_equals_replay_per_bag(
    bags: dict[str, Path],
    first: tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]],
    tmp_path: Path,
) -> None:
    out, proc, rows = first
    assert proc.returncode == 1, proc.stderr  # bad inputs: exit 1 after the others
    good = [r for r in rows if r["error"] is None]
    # 4 bag x axle runs, 2 modes each
    runs = {(r["bag"], r["axle"]) for r in good}
    assert runs == {
        (str(bags["a1_d1"]), "/axle_1"),
        (str(bags["a1_d2"]), "/axle_1"),
        (str(bags["both"]), "/axle_1"),
        (str(bags["both"]), "/axle_2"),
    }
    assert len(good) == 8
    # commissioning: each axle's first run against the model, the later ones against the
    # baseline the fleet wrote from it; replay with that baseline gives the same numbers
    refs = {
        (bags["a1_d1"], "/axle_1"): (),
        (bags["a1_d2"], "/axle_1"): ("--baseline", out / "baselines" / "axle_1.json"),
        (bags["both"], "/axle_1"): ("--baseline", out / "baselines" / "axle_1.json"),
        (bags["both"], "/axle_2"): ("--set", "wheelset.id=LOCO7-A2"),
    }
    for i, ((bag, ns), extra) in enumerate(refs.items()):
        report = _replay(bag, ns, tmp_path / f"ref{i}", *extra)
        mine = {r["mode"]: r for r in good if r["bag"] == str(bag) and r["axle"] == ns}
        assert set(mine) == {m["name"] for m in report["modes"]}
        for m in report["modes"]:
            row = mine[m["name"]]
            for col in NUMERIC:
                assert _close(row[col], m[col]), (bag, ns, m["name"], col, row[col], m[col])
            assert row["status"] == m["status"]
            assert _close(row["duration_s"], report["input"]["duration_s"])
            assert row["method"] == m.get("method", "frf")
            assert row["commissioning"] == (ns == "/axle_2" or not extra)
            assert row["wheelset_id"] == ("LOCO7-A2" if ns == "/axle_2" else "060EA-axle-1")
        # the run's report.json is replay's report
        stored = json.loads((out / mine["mode_1"]["report"]).read_text())
        assert [m["frequency_hz"] for m in stored["modes"]] == [
            m["frequency_hz"] for m in report["modes"]
        ]
    # data start: the first sample's stamp, calendar time
    d1 = next(r for r in good if r["bag"] == str(bags["a1_d1"]))
    assert d1["start_time_s"] == pytest.approx(T0 + DAY, abs=1e-6)
    assert d1["start_time"].year == 2026
    # the 1 % drop of /axle_1 on day 3 is an ERROR against its commissioning baseline
    shifted = next(
        r
        for r in good
        if r["bag"] == str(bags["both"]) and r["axle"] == "/axle_1" and r["mode"] == "mode_1"
    )
    assert shifted["status"] == "ERROR", shifted
    assert shifted["baseline_source"] == "commissioning"
    assert shifted["z"] > 7.0
    assert shifted["z"] == pytest.approx(
        abs(shifted["shift_hz"]) / math.hypot(shifted["sigma_hz"], shifted["baseline_sigma_hz"])
    )
    summary = (out / "summary.md").read_text()
    flagged = summary.split("## Axles flagged")[1].split("## All axles")[0]
    assert "/axle_1" in flagged
    assert "ERROR" in flagged
    assert "/axle_2" not in flagged
    assert (out / "trend" / "axle_1.png").stat().st_size > 10_000
    assert (out / "trend" / "axle_2.png").stat().st_size > 10_000
    # fleet's health assessment at its end (docs/health.md)
    health = json.loads((out / "advisories.json").read_text())
    assert {a["axle"] for a in health["axles"]} == {"/axle_1", "/axle_2"}
    assert (out / "health.parquet").is_file()
    assert (out / "report.html").is_file()
    assert "health: 2 axles" in proc.stdout


def test_bad_bags_give_error_rows(
    bags: dict[str, Path],
    first: tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]],
) -> None:
    out, proc, rows = first
    errors = {r["bag"]: r for r in rows if r["error"] is not None}
    assert set(errors) == {str(bags[k]) for k in ("truncated", "other", "garbage")}, errors
    for r in errors.values():
        assert r["status"] == "FAILED"
        assert r["frequency_hz"] is None
        assert r["bag"] in r["error"]
    assert "/chatter" in errors[str(bags["other"])]["error"]  # names what the bag holds
    assert "not a database" in errors[str(bags["garbage"])]["error"]
    err_lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(err_lines) == 1, proc.stderr
    assert "3 input(s) failed" in err_lines[0]
    assert "Traceback" not in proc.stderr
    assert "Failed inputs (3)" in (out / "summary.md").read_text()


def test_rerun_skips_done_and_adds_new(
    bags: dict[str, Path],
    cluster: Cluster,
    first: tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]],
    tmp_path: Path,
) -> None:
    out, _, rows = first
    before = {(r["bag_hash"], r["axle"], r["mode"]): r for r in rows if r["error"] is None}
    # the same content under another name, and a new recording of /axle_2
    shutil.copytree(bags["a1_d2"], tmp_path / "renamed")
    _synth(tmp_path / "new", "--namespace", "axle_2", "--seed", 6, "--start-time", T0 + 4 * DAY)
    proc = _fleet(
        bags["a1_d1"].parent,
        tmp_path / "renamed",
        tmp_path / "new",
        "-o",
        out,
        "--scheduler",
        cluster.address,
        "--no-plots",
        *FLEET_ARGS,
    )
    assert proc.returncode == 1, proc.stderr
    assert "5 bag x axle runs, 1 duplicate bags: 1 processed, 4 done before, 3 failed" in (
        proc.stdout
    ), proc.stdout
    after = read_parquet(out / "results.parquet")
    good = [r for r in after if r["error"] is None]
    assert len(good) == 10
    for r in good:  # what was done is untouched (the same worker, time and numbers)
        key = (r["bag_hash"], r["axle"], r["mode"])
        if key in before:
            assert r == before[key]
    new = [r for r in good if r["bag"] == str(tmp_path / "new")]
    assert {r["baseline_source"] for r in new} == {"commissioning"}


def test_killed_worker_work_is_retried(
    bags: dict[str, Path],
    cluster: Cluster,
    first: tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]],
    tmp_path: Path,
) -> None:
    """A worker process killed (SIGKILL) while it replays: its nanny restarts it, the scheduler
    gives the run to a worker again, the table is complete and the same."""
    _, _, rows = first
    out = tmp_path / "out"
    inputs = [bags["a1_d2"], bags["both"]]
    cmd = [*wheelset_monitor_cmd(), "fleet", *map(str, inputs), "-o", str(out), "--no-plots"]
    cmd += ["--scheduler", cluster.address, *SETS]
    env = _env()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    killed = None
    try:
        deadline = time.monotonic() + WAIT_S
        while killed is None and time.monotonic() < deadline and proc.poll() is None:
            busy = [w for w, keys in cluster.client.processing().items() if keys]
            if busy:
                pids = cluster.client.run(os.getpid, workers=busy[:1])
                (addr, pid), *_ = pids.items()
                os.kill(pid, signal.SIGKILL)
                killed = addr
            else:
                time.sleep(0.02)  # a bounded poll of the scheduler's state
        _stdout, stderr = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    assert killed is not None, "no worker was busy to be killed"
    assert proc.returncode == 0, stderr.decode()
    got = read_parquet(out / "results.parquet")
    assert len(got) == 6
    assert all(r["error"] is None for r in got)
    ref = {(r["bag_hash"], r["axle"], r["mode"]): r for r in rows if r["error"] is None}
    for r in got:  # the estimates (the baselines differ: no commissioning here)
        want = ref[(r["bag_hash"], r["axle"], r["mode"])]
        for col in ("frequency_hz", "sigma_hz", "damping_ratio"):
            assert _close(r[col], want[col]), (col, r, want)


def _set_allowed_failures(cluster: Cluster, n: int) -> int:
    """Set the running scheduler's ``allowed_failures``; returns the value it had."""

    def swap(dask_scheduler: Any, n: int = n) -> int:
        old = int(dask_scheduler.allowed_failures)
        dask_scheduler.allowed_failures = n
        return old

    return int(cluster.client.run_on_scheduler(swap))


def test_a_run_whose_workers_keep_dying_is_a_lost_row(
    bags: dict[str, Path], cluster: Cluster, tmp_path: Path
) -> None:
    """More worker deaths on one run than the scheduler's allowed_failures (0 here, 3 by
    default; the fleet's retries are for errors a task raises, not for deaths): the run becomes
    a FAILED row 'lost on the cluster' naming the bag, and the fleet exits 1 with one error line.
    A real SIGKILL of the worker that processes it."""
    out = tmp_path / "out"
    cmd = [*wheelset_monitor_cmd(), "fleet", str(bags["a1_d2"]), "-o", str(out), "--no-plots"]
    cmd += ["--scheduler", cluster.address, *SETS]
    old = _set_allowed_failures(cluster, 0)
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=_env())
    kills: list[int] = []
    try:
        deadline = time.monotonic() + 2 * WAIT_S
        while time.monotonic() < deadline and proc.poll() is None:
            busy = [w for w, keys in cluster.client.processing().items() if keys]
            # a worker just killed is listed until the scheduler notices: skip it
            pids = (
                cluster.client.run(os.getpid, workers=busy[:1], on_error="ignore") if busy else {}
            )
            if pids:
                pid = next(iter(pids.values()))
                if pid not in kills:
                    os.kill(pid, signal.SIGKILL)
                    kills.append(pid)
                    continue
            time.sleep(0.02)  # a bounded poll of the scheduler's state
        _stdout, stderr = proc.communicate(timeout=240)
    finally:
        _set_allowed_failures(cluster, old)
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
    text = stderr.decode()
    assert proc.returncode == 1, text
    assert len(kills) == 1, kills  # allowed_failures 0: the first death loses the run
    errors = [ln for ln in text.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, text
    assert "Traceback" not in text
    got = read_parquet(out / "results.parquet")
    assert len(got) == 1  # the bag's one axle: a FAILED row naming the cause
    for r in got:
        assert r["status"] == "FAILED", r
        assert "lost on the cluster" in r["error"], r
        assert "KilledWorker" in r["error"], r
        assert str(bags["a1_d2"]) in r["error"], r
    cluster.wait_for_workers(2)  # the nannies restarted the killed workers


def test_local_cluster_memory_limit_and_workers(
    bags: dict[str, Path],
    first: tuple[Path, subprocess.CompletedProcess[str], list[dict[str, Any]]],
    tmp_path: Path,
) -> None:
    """No --scheduler: an embedded LocalCluster of --workers processes, one thread each,
    with the memory limit; the numbers are the cluster's."""
    _, _, rows = first
    out = tmp_path / "out"
    proc = _fleet(
        bags["a1_d1"], "-o", out, "--workers", 1, "--memory-limit", "1GiB", "--no-plots", *SETS
    )
    assert proc.returncode == 0, proc.stderr
    assert "local cluster: 1 worker processes x 1 thread, memory limit 1.00 GiB each" in (
        proc.stdout
    )
    got = read_parquet(out / "results.parquet")
    ref = [r for r in rows if r["bag"] == str(bags["a1_d1"])]
    assert [r["frequency_hz"] for r in got] == [r["frequency_hz"] for r in ref]


def test_bad_parameter_one_error_line(bags: dict[str, Path], tmp_path: Path) -> None:
    proc = _fleet(bags["a1_d1"], "-o", tmp_path / "out", "--set", "monitor.warn_sigma=-1")
    assert proc.returncode == 1
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, proc.stderr
    assert "monitor.warn_sigma" in lines[0]
    assert "Traceback" not in proc.stderr


def test_embedded_cluster_workers_run_quiet(tmp_path: Path) -> None:
    """The embedded cluster's workers run with QUIET_CLUSTER (no 10 ms statistical profiler,
    slower monitors), and the memory limit still reaches them."""
    import dask

    from wheelset_monitor.fleet.run import QUIET_CLUSTER, FleetOptions, _Cluster

    cluster = _Cluster(FleetOptions(inputs=[], out=tmp_path, workers=1, memory_limit="1GiB"))
    try:
        got = cluster.client.run(lambda: {k: dask.config.get(k) for k in QUIET_CLUSTER})
        limits = [w["memory_limit"] for w in cluster.client.scheduler_info()["workers"].values()]
    finally:
        cluster.close()
    assert list(got.values()) == [QUIET_CLUSTER]
    assert limits == [2**30]
    assert dask.config.get("distributed.worker.profile.enabled") is True  # not set here


def test_client_imports_no_fits() -> None:
    """The fleet's client process (inspecting bags, planning, collecting rows) imports neither
    the fits nor the model: scipy.signal, scipy.optimize and the model's modules cost 0.5 s
    of every fleet run's serial start (the monitor package's names are imported on first
    use)."""
    code = """
import sys
import wheelset_monitor.cli.fleet, wheelset_monitor.fleet.run
heavy = [m for m in ("scipy.signal", "scipy.optimize", "wheelset_monitor.model.base",
                     "wheelset_monitor.monitor.frf", "wheelset_monitor.monitor.tracker")
         if m in sys.modules]
print(heavy)
import wheelset_monitor.monitor as mon
assert mon.FrfMonitorPipeline.__name__ == "FrfMonitorPipeline"  # the names still resolve
"""
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]", proc.stdout


def test_worker_needs_no_rclpy(bags: dict[str, Path]) -> None:
    """A worker's task (the fleet's whole per-axle path) in a process where importing rclpy or
    any ROS message package fails."""
    code = f"""
import sys
for m in ("rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "sensor_msgs",
          "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs"):
    sys.modules[m] = None  # import fails
from wheelset_monitor.fleet.engine import check_params
from wheelset_monitor.fleet.tasks import AxleTask, process_axle
check_params(None, ())
task = AxleTask("k", {str(bags["a1_d1"])!r}, "h", "/axle_1", "id", None, (), None)
out = process_axle(task)
assert out.error is None, out.error
print(len(out.rows), out.rows[0]["frequency_hz"])
"""
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=_env(), timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    n, f = proc.stdout.split()
    assert n == "2"
    assert 80.0 < float(f) < 100.0
