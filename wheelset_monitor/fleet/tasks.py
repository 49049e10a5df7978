"""The work item of a fleet run: one axle (wheelset namespace) of one bag, run on a worker.

A task carries everything the worker needs except the bag, which the worker reads by its path
(a cluster shares the file system the bags are on): the parameter file's text, the overrides,
the baseline's text. Every failure ends in an error row of that bag x axle, never in an
exception out of the task; only a worker that dies (killed, out of memory) leaves the task to
Dask, which runs it again on another worker.
"""

from __future__ import annotations

import json
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import WheelsetMonitorError

__all__ = ["AxleOutcome", "AxleTask", "process_axle"]


@dataclass(frozen=True)
class AxleTask:
    """One bag x axle. ``key``: the run's name (content hash and axle), its folder in OUT/runs."""

    key: str
    bag: str
    bag_hash: str
    namespace: str
    wheelset_id: str
    params_text: str | None
    overrides: tuple[str, ...]
    baseline_text: str | None
    config: str = ""
    commissioning: bool = False
    #: The table's baseline_source when the baseline is not the report's word for it.
    baseline_label: str | None = None

    def base_columns(self) -> dict[str, Any]:
        return {
            "bag": self.bag,
            "bag_hash": self.bag_hash,
            "axle": self.namespace or "/",
            "wheelset_id": self.wheelset_id,
            "config": self.config,
            "commissioning": self.commissioning,
            "report": f"runs/{self.key}/report.json",
        }


@dataclass
class AxleOutcome:
    """What a task gives back: the rows, the report (None if it failed), where and how long."""

    task: AxleTask
    rows: list[dict[str, Any]]
    report: dict[str, Any] | None
    error: str | None
    elapsed_s: float
    worker: str


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return socket.gethostname()


def process_axle(task: AxleTask) -> AxleOutcome:
    """Replay ``task`` (on a worker) and return its rows."""
    from .baseline import mode_sigmas
    from .engine import replay_axle
    from .table import error_row, rows_from_report

    t0 = time.perf_counter()
    worker = _worker_address()
    report: dict[str, Any] | None = None
    error: str | None = None
    try:
        with tempfile.TemporaryDirectory(prefix="wheelset-fleet-") as tmp:
            params_file = baseline = None
            if task.params_text is not None:
                params_file = str(Path(tmp) / "params.yaml")
                Path(params_file).write_text(task.params_text, encoding="utf-8")
            if task.baseline_text is not None:
                baseline = str(Path(tmp) / "baseline.json")
                Path(baseline).write_text(task.baseline_text, encoding="utf-8")
            res = replay_axle(task.bag, task.namespace, params_file, task.overrides, baseline)
        report = res.report
        elapsed = time.perf_counter() - t0
        sigmas = mode_sigmas(task.baseline_text, report)
        rows = rows_from_report(report, task.base_columns(), res.data_start_s, sigmas)
        if not rows:
            raise WheelsetMonitorError(f"bag {task.bag}: the report has no modes")
        for r in rows:
            r.update(elapsed_s=elapsed, worker=worker)
            if task.baseline_label and r["baseline_source"] == "report":
                r["baseline_source"] = task.baseline_label
    except WheelsetMonitorError as err:
        error = _where(task, str(err))
    except OSError as err:
        error = _where(task, f"bag {task.bag}: {err}")
    except Exception as err:  # an unexpected fault: named, not a lost bag
        error = _where(task, f"internal error {type(err).__name__}: {err}")
    if error is not None:
        elapsed = time.perf_counter() - t0
        row = error_row(task.base_columns(), error)
        row.update(elapsed_s=elapsed, worker=worker)
        return AxleOutcome(task, [row], report, error, elapsed, worker)
    return AxleOutcome(task, rows, report, None, elapsed, worker)


def _where(task: AxleTask, text: str) -> str:
    ns = task.namespace or "/"
    return text if ns in text else f"{text} (axle {ns})"


def dumps(obj: Any) -> str:
    return json.dumps(obj, indent=1, allow_nan=False) + "\n"
