"""A fleet run: plan the bag x axle runs, run them on Dask, write the table, trends and summary.

Layout of ``OUT``::

    results.parquet            one row per bag x axle x mode (table.COLUMNS)
    summary.md                 the axles flagged, with their latest numbers; failures
    trend/<axle>.png           each mode's frequency over calendar time
    runs/<hash>-<axle>/        report.json and rows.json of each bag x axle
    baselines/<axle>.json      commissioning baselines (--commissioning N)
    hashes.json                content hashes by path, size and mtime (a cache)

A run is done when ``runs/<key>/rows.json`` holds rows without error made with the same
parameters and baseline (``config``); a rerun submits the others only. Each finished run is
written when it completes (as_completed), so an interrupted run loses only the runs in flight.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TextIO

from ..bag.io import write_text_atomic
from ..errors import InputError, WheelsetMonitorError
from ..monitor.report import read_text_file
from .baseline import (
    baseline_file_for,
    baseline_sigmas,
    commissioning_baseline,
    compensated_commissioning,
    is_compensated,
)
from .engine import bag_namespaces, check_params
from .inputs import AxleParams, HashCache, ParameterLayers, expand_inputs
from .table import axle_slug, error_row, write_parquet
from .tasks import AxleOutcome, AxleTask, dumps, process_axle

__all__ = ["FleetError", "FleetOptions", "FleetResult", "axle_slug", "run_fleet"]

MODE_NAMES = ("mode_1", "mode_2")


class FleetError(WheelsetMonitorError):
    """The fleet run cannot start (cluster, output directory)."""


@dataclass
class FleetOptions:
    """What :func:`run_fleet` does (the command line's options)."""

    inputs: Sequence[str]
    out: Path
    layers: ParameterLayers = field(default_factory=ParameterLayers)
    baseline: Path | None = None
    commissioning: int = 0
    workers: int | None = None
    scheduler: str | None = None
    memory_limit: str = "2GiB"
    progress: bool = False
    plots: bool = True
    retries: int = 1
    log: TextIO | None = None


@dataclass
class FleetResult:
    """Counts of a fleet run and where its outputs are."""

    out: Path
    runs: int = 0
    processed: int = 0
    skipped: int = 0
    failed: int = 0
    rows: int = 0
    duplicates: list[tuple[str, str]] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)
    plots: list[Path] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    cluster: str = ""


def _digest(*parts: str | None) -> str:
    h = hashlib.blake2b(digest_size=8)
    for p in parts:
        h.update(b"\1" if p is None else p.encode() + b"\0")
    return h.hexdigest()


# --- the runs on disk -------------------------------------------------------------------------


def _load_runs(out: Path) -> dict[str, list[dict[str, Any]]]:
    runs: dict[str, list[dict[str, Any]]] = {}
    for f in sorted((out / "runs").glob("*/rows.json")):
        try:
            rows = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # a run cut short while being written: done again
        if isinstance(rows, list) and rows:
            runs[f.parent.name] = rows
    return runs


def _write_run(out: Path, key: str, rows: list[dict[str, Any]], report: Any) -> None:
    d = out / "runs" / key
    d.mkdir(parents=True, exist_ok=True)
    if report is not None:
        (d / "report.json").write_text(dumps(report), encoding="utf-8")
    else:
        (d / "report.json").unlink(missing_ok=True)
    tmp = d / "rows.json.tmp"
    tmp.write_text(dumps(rows), encoding="utf-8")
    tmp.replace(d / "rows.json")


def _is_done(rows: list[dict[str, Any]] | None, config: str) -> bool:
    if not rows:
        return False
    return all(r.get("error") is None and r.get("config") == config for r in rows)


# --- progress ---------------------------------------------------------------------------------


class _Progress:
    """``fleet [#####     ] 12/40 runs  1 failed  35 s  ETA 1 min 30 s`` on stderr."""

    def __init__(self, enabled: bool, total: int, stream: TextIO = sys.stderr) -> None:
        self.enabled = enabled and total > 0
        self.total = total
        self.done = 0
        self.failed = 0
        self.start = time.monotonic()
        self.stream = stream
        self.last = 0.0

    def step(self, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        self.show(force=self.done == self.total)

    def show(self, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not force and now - self.last < 0.5):
            return
        self.last = now
        el = now - self.start
        frac = self.done / self.total
        eta = el / self.done * (self.total - self.done) if self.done else math.nan
        bar = "#" * int(30 * frac)
        fail = f"  {self.failed} failed" if self.failed else ""
        self.stream.write(
            f"\rfleet [{bar:<30}] {self.done}/{self.total} runs{fail}  {_dur(el)}"
            f"  ETA {_dur(eta)}   "
        )
        if self.done == self.total:
            self.stream.write("\n")
        self.stream.flush()


def _dur(s: float) -> str:
    if not math.isfinite(s):
        return "?"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


# --- the cluster ------------------------------------------------------------------------------


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


#: dask settings of the embedded cluster: no statistical profiler on the workers (it samples the
#: task's stack every 10 ms, for a dashboard nobody sees here), the event loops' tick monitor,
#: system monitor and memory monitor at 1 s / 5 s / 1 s instead of 20 ms / 0.5 s / 0.1 s (they
#: woke every process 50 times a second). The memory limit is still enforced (within 1 s).
QUIET_CLUSTER: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1000ms",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}


class _Cluster:
    """An embedded LocalCluster (worker processes, one thread each) or a scheduler's client."""

    def __init__(self, opts: FleetOptions) -> None:
        import dask
        from distributed import Client, LocalCluster

        self.cluster: Any = None
        if opts.scheduler:
            try:
                self.client = Client(opts.scheduler, timeout="20s")
            except (OSError, TimeoutError, ValueError) as err:
                raise FleetError(f"--scheduler {opts.scheduler}: cannot connect ({err})") from err
            info = self.client.scheduler_info()
            n = len(info.get("workers", {}))
            self.describe = f"scheduler {opts.scheduler} ({n} workers now)"
        else:
            n = opts.workers or _cores()
            if n < 1:
                raise FleetError(f"--workers: must be >= 1, got {n}")
            try:
                with dask.config.set(QUIET_CLUSTER):  # the workers inherit it (their nannies)
                    self.cluster = LocalCluster(
                        n_workers=n,
                        threads_per_worker=1,
                        processes=True,
                        memory_limit=opts.memory_limit,
                        host="127.0.0.1",
                        # a free port: None meant 8787, and a warning on stderr when it is taken
                        dashboard_address=":0",
                        silence_logs=logging.ERROR,
                    )
            except (ValueError, TypeError) as err:
                raise FleetError(f"--memory-limit {opts.memory_limit}: {err}") from err
            self.client = Client(self.cluster)
            limits = {
                w.get("memory_limit", 0)
                for w in self.client.scheduler_info().get("workers", {}).values()
            }
            lim = ", ".join(f"{x / 2**30:.2f} GiB" for x in sorted(limits))
            self.describe = (
                f"local cluster: {n} worker processes x 1 thread, memory limit {lim} each"
            )

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


# --- planning ---------------------------------------------------------------------------------


@dataclass
class _Axle:
    """An axle (namespace) of this run: parameters, baseline, its planned runs."""

    namespace: str
    params: AxleParams
    baseline_text: str | None = None
    baseline_label: str | None = None
    baseline_note: str | None = None
    commissioning_file: Path | None = None
    commissioning_keys: set[str] = field(default_factory=set)
    pending: set[str] = field(default_factory=set)  # commissioning runs not finished
    waiting: list[AxleTask] = field(default_factory=list)  # runs waiting for the baseline
    tie_note: str | None = None  # commissioning runs chosen among runs of the same start
    runs: list[tuple[int, AxleTask]] = field(default_factory=list)  # (bag start, task)


def _resolve_baseline(opts: FleetOptions, ax: _Axle) -> None:
    path, note = baseline_file_for(opts.baseline, ax.params.wheelset_id)
    if path is not None:
        try:
            ax.baseline_text = read_text_file(path, "--baseline")
        except InputError as err:
            raise FleetError(str(err)) from err
        baseline_sigmas(ax.baseline_text, str(path))  # valid JSON with modes, or an error
        return
    ax.baseline_note = note
    if opts.commissioning > 0:
        f = opts.out / "baselines" / f"{axle_slug(ax.namespace)}.json"
        ax.commissioning_file = f
        if f.is_file():
            text, doc = _read_commissioning(f)
            ax.commissioning_keys = set(doc.get("runs", []))
            if doc.get("modes") or is_compensated(text):
                ax.baseline_text, ax.baseline_label = text, "commissioning"


def _read_commissioning(f: Path) -> tuple[str, dict[str, Any]]:
    """The text and document of a commissioning baseline written by an earlier run; one
    that is not a JSON object (a hand edit, a disk error) is an error naming it, never a
    traceback (it is written atomically, so a killed run leaves the previous one)."""
    try:
        text = f.read_text(encoding="utf-8")
        doc = json.loads(text)
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise FleetError(
            f"commissioning baseline {f}: unreadable ({err}); delete it to commission again"
        ) from err
    if not isinstance(doc, dict) or not isinstance(doc.get("runs", []), list):
        raise FleetError(
            f"commissioning baseline {f}: not a baseline document; delete it to commission again"
        )
    return text, doc


def _run_order(run: tuple[int, AxleTask]) -> tuple[int, str, str]:
    """The order of an axle's runs (the first N are its commissioning runs): data start time,
    then, for runs that start at the same time, the bag's path, then its content hash."""
    start, task = run
    return start, task.bag, task.key


def _tie_note(runs: Sequence[tuple[int, AxleTask]], n: int) -> str | None:
    """A note when the N-th and the next run start at the same time (which of them
    commissions is then decided by the bag path, and the summary says so)."""
    if not 0 < n < len(runs) or runs[n - 1][0] != runs[n][0]:
        return None
    tied = [Path(t.bag).name for st, t in runs if st == runs[n][0]]
    chosen = [Path(t.bag).name for _, t in runs[:n]]
    return (
        f"{len(tied)} runs start at the same data time ({', '.join(tied)}): the commissioning "
        f"runs are the first {n} by start time, then bag path: {', '.join(chosen)}"
    )


def _config(ax: _Axle, commissioning: bool) -> str:
    base = None if commissioning else ax.baseline_text
    return _digest(ax.params.digest, base, "commissioning" if commissioning else "")


def _task(ax: _Axle, key: str, bag: str, h: str, params_text: str | None, comm: bool) -> AxleTask:
    base = None if comm else ax.baseline_text
    return AxleTask(
        key=key,
        bag=bag,
        bag_hash=h,
        namespace=ax.namespace,
        wheelset_id=ax.params.wheelset_id,
        params_text=params_text,
        overrides=ax.params.overrides,
        baseline_text=base,
        config=_config(ax, comm),
        commissioning=comm,
        baseline_label=None if comm else ax.baseline_label,
    )


def _say(opts: FleetOptions, text: str) -> None:
    if opts.log is not None:
        print(text, file=opts.log, flush=True)


def run_fleet(opts: FleetOptions) -> FleetResult:
    """Process every bag x axle of ``opts.inputs`` into ``opts.out`` (see the module doc)."""
    t_start = time.perf_counter()
    out = opts.out
    if out.exists() and not out.is_dir():
        raise FleetError(f"output {out}: exists and is not a directory")
    if opts.commissioning < 0:
        raise FleetError(f"--commissioning: must be >= 0, got {opts.commissioning}")
    if opts.baseline is not None and not opts.baseline.exists():
        raise FleetError(f"--baseline {opts.baseline}: no such file or directory")
    (out / "runs").mkdir(parents=True, exist_ok=True)
    result = FleetResult(out)
    params_text = None
    if opts.layers.params_file is not None:
        params_text = Path(opts.layers.params_file).read_text(encoding="utf-8")
    done = _load_runs(out)
    cache = HashCache(out / "hashes.json")
    failed_now: dict[str, list[dict[str, Any]]] = {}

    def fail(key: str, base: dict[str, Any], text: str) -> None:
        row = error_row(base, text)
        _write_run(out, key, [row], None)
        failed_now[key] = [row]
        result.failures.append(text)

    # 1. bags, their hashes and namespaces (on this machine: metadata only, and the hash)
    t0 = time.perf_counter()
    axles: dict[str, _Axle] = {}
    checked: set[tuple[str | None, tuple[str, ...]]] = set()
    seen: dict[str, str] = {}
    n_bags = 0
    for bi in expand_inputs(opts.inputs):
        base = {"bag": str(bi.path)}
        if bi.error is not None:
            fail(f"input-{_digest(str(bi.path))}", base, bi.error)
            continue
        try:
            h = cache.get(bi.path)
        except OSError as err:
            fail(f"input-{_digest(str(bi.path))}", base, f"bag {bi.path}: cannot be read ({err})")
            continue
        if h in seen:
            result.duplicates.append((str(bi.path), seen[h]))
            continue
        seen[h] = str(bi.path)
        n_bags += 1
        base["bag_hash"] = h
        try:
            info = bag_namespaces(bi.path)
        except WheelsetMonitorError as err:
            fail(f"{h[:16]}-bag", base, str(err))
            continue
        for ns in info.namespaces:
            ns_key = ns or "/"
            ax = axles.get(ns_key)
            if ax is None:
                ax = _Axle(ns, opts.layers.for_axle(ns))
                sig = (ax.params.params_file, ax.params.overrides)
                if sig not in checked:  # bad parameters: one error before any work
                    check_params(*sig)
                    checked.add(sig)
                _resolve_baseline(opts, ax)
                axles[ns_key] = ax
            key = f"{h[:16]}-{axle_slug(ns)}"
            ax.runs.append((info.start_ns, _task(ax, key, str(bi.path), h, params_text, False)))
    cache.save()
    result.timings["inspect_s"] = time.perf_counter() - t0
    unused = opts.layers.unmatched({ns: ax.params for ns, ax in axles.items()})
    if unused:
        known = ", ".join(sorted(axles)) or "none"
        ids = ", ".join(sorted({ax.params.wheelset_id for ax in axles.values()})) or "none"
        text = (
            f"{'; '.join(unused)}: the selector matches no axle of the inputs (namespaces: "
            f"{known}; wheelset ids: {ids})"
        )
        if not result.failures:  # nothing else wrong: refused before any work
            raise FleetError(text)
        result.failures.append(text + " (or one of the inputs that could not be read)")

    # 2. which runs are done, which to submit now, which wait for a commissioning baseline
    submit: list[AxleTask] = []
    for ax in axles.values():
        ax.runs.sort(key=_run_order)
        if ax.commissioning_file is not None and not ax.commissioning_keys:
            ax.commissioning_keys = {t.key for _, t in ax.runs[: opts.commissioning]}
            ax.tie_note = _tie_note(ax.runs, opts.commissioning)
        need_baseline = ax.commissioning_file is not None and ax.baseline_text is None
        for _, task in ax.runs:
            result.runs += 1
            comm = task.key in ax.commissioning_keys
            if comm:
                task = _task(ax, task.key, task.bag, task.bag_hash, params_text, True)
            if _is_done(done.get(task.key), task.config):
                result.skipped += 1
                continue
            if need_baseline and not comm:
                ax.waiting.append(task)
                continue
            if comm and need_baseline:
                ax.pending.add(task.key)
            submit.append(task)
    total = len(submit) + sum(len(ax.waiting) for ax in axles.values())

    # 3. the cluster: submit, collect as they complete
    if total:
        t1 = time.perf_counter()
        cluster = _Cluster(opts)
        result.cluster = cluster.describe
        _say(opts, f"fleet: {total} bag x axle runs to do on {cluster.describe}")
        result.timings["cluster_start_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        progress = _Progress(opts.progress, total)
        try:
            from distributed import as_completed

            futures: dict[Any, AxleTask] = {}
            ac = as_completed()

            def send(task: AxleTask) -> None:
                fut = cluster.client.submit(process_axle, task, pure=False, retries=opts.retries)
                futures[fut] = task
                ac.add(fut)

            for task in submit:
                send(task)
            # axles whose commissioning runs were all done before
            for ax in axles.values():
                if ax.waiting and not ax.pending:
                    for task in _commission(opts, ax, done):
                        send(task)
            for fut in ac:
                task = futures.pop(fut)
                try:
                    outcome: AxleOutcome = fut.result()
                except Exception as err:  # the worker died too often (KilledWorker), lost
                    text = f"bag {task.bag} (axle {task.namespace or '/'}): lost on the cluster "
                    text += f"({type(err).__name__}: {err})"
                    row = error_row(task.base_columns(), text)
                    outcome = AxleOutcome(task, [row], None, text, math.nan, "")
                _write_run(out, task.key, outcome.rows, outcome.report)
                done[task.key] = outcome.rows
                if outcome.error is not None:
                    failed_now[task.key] = outcome.rows
                    result.failures.append(outcome.error)
                else:
                    result.processed += 1
                progress.step(outcome.error is not None)
                ax = axles[task.namespace or "/"]
                if task.key in ax.pending:
                    ax.pending.discard(task.key)
                    if not ax.pending:
                        for t in _commission(opts, ax, done):
                            send(t)
        finally:
            cluster.close()
        result.timings["cluster_s"] = time.perf_counter() - t1
    result.failed = len(failed_now)

    # 4. the table, the trends, the summary (of every run in OUT; old failures not seen again
    # in this run are dropped: a failure is retried, or its input is no longer given)
    t2 = time.perf_counter()
    runs = _load_runs(out)
    rows: list[dict[str, Any]] = []
    for key, rr in runs.items():
        if any(r.get("error") for r in rr) and key not in failed_now:
            shutil.rmtree(out / "runs" / key, ignore_errors=True)
            continue
        rows.extend(rr)
    result.rows = write_parquet(out / "results.parquet", rows)
    from ..health.output import fleet_health
    from .report import write_summary, write_trends

    if opts.plots:
        result.plots = write_trends(out / "trend", rows)
    notes = [
        f"{ax.namespace or '/'}: {ax.baseline_note}"
        for ax in axles.values()
        if ax.baseline_note and ax.baseline_text is None
    ]
    notes += [f"{ax.namespace or '/'}: {ax.tie_note}" for ax in axles.values() if ax.tie_note]
    write_summary(out / "summary.md", rows, result, notes)
    fleet_health(out, opts.plots, opts.log)  # advisories.json, health.parquet, report.html
    result.timings["outputs_s"] = time.perf_counter() - t2
    result.timings["total_s"] = time.perf_counter() - t_start
    return result


def _commission(
    opts: FleetOptions, ax: _Axle, done: dict[str, list[dict[str, Any]]]
) -> list[AxleTask]:
    """Build the axle's baseline from its finished commissioning runs, write it, and return
    its waiting runs with that baseline (the model's if no commissioning run estimated)."""
    reports, paths = [], []
    keys = sorted(ax.commissioning_keys)
    for key in keys:
        f = opts.out / "runs" / key / "report.json"
        rows = done.get(key) or []
        if rows and all(r.get("error") is None for r in rows) and f.is_file():
            reports.append(json.loads(f.read_text(encoding="utf-8")))
            paths.append(f)
    doc = compensated_commissioning(paths, keys) or commissioning_baseline(
        reports, keys, MODE_NAMES
    )
    complete = is_compensated(json.dumps(doc)) or len(doc["modes"]) == len(MODE_NAMES)
    if complete and ax.commissioning_file is not None:
        ax.commissioning_file.parent.mkdir(parents=True, exist_ok=True)
        text = dumps(doc)
        write_text_atomic(ax.commissioning_file, text)  # a kill leaves the old one or none
        ax.baseline_text, ax.baseline_label = text, "commissioning"
    else:
        missing = sorted(set(MODE_NAMES) - {m["name"] for m in doc.get("modes", [])})
        ax.baseline_note = (
            f"no estimate of {', '.join(missing)} in the commissioning runs "
            f"({len(reports)} of {len(keys)} succeeded): the model's baseline"
        )
    out = []
    for task in ax.waiting:
        base = ax.baseline_text
        out.append(
            replace(
                task,
                baseline_text=base,
                config=_config(ax, False),
                baseline_label=ax.baseline_label,
            )
        )
    ax.waiting = []
    return out
