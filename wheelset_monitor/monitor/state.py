"""The FRF monitor's state file: averages, last estimates and raised levels survive a restart.

:func:`save_state` writes the FRF pipeline's averaged spectral matrix (with its weight, its
sum of squared weights and segment count), the last estimates and verdicts, the detector's
levels (so a raised ERROR and its hysteresis go on) and the data-time counters into one
``.npz`` file (numpy, no pickle; its format: docs/robustness.md#state-file), through a temporary
name and :func:`os.replace` (a kill -9 while writing leaves the previous
file). :func:`restore_state` loads it into a freshly built monitor when it was written for the
same wheelset (``wheelset.id``) and the same pipeline parameters (a fingerprint of them);
otherwise it says why it does not resume and the monitor starts afresh. Not kept: a partly
filled segment, the aligner's pending samples, the operating-condition averages and the
output-only method's spectra (they refill within a segment or a fit period).

The file is read with a size limit and only as a regular file.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import stat
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..status import LEVEL_NAMES, OK, WARN, Status
from .detector import ModeEstimate, ModeVerdict
from .frf import FrfAverages
from .pairs import WhirlEstimate
from .params import MonitorSettings
from .pipeline import PipelineState
from .status import FrfMonitor

__all__ = ["NODE_ONLY", "StateFile", "fingerprint", "restore_state", "save_state"]

VERSION = 1
MAX_BYTES = 64 * 1024 * 1024

#: Parameters that do not change what the pipeline computes (a state survives their change).
NODE_ONLY = frozenset(
    {
        "diagnostics_period_s",
        "frf_period_s",
        "input_period_s",
        "stale_after_s",
        "qos_depth",
        "monitor.state_file",
        "monitor.state_period_s",
    }
)

_ESTIMATES: dict[str, type[ModeEstimate]] = {
    "ModeEstimate": ModeEstimate,
    "WhirlEstimate": WhirlEstimate,
}


def fingerprint(values: Mapping[str, Any]) -> str:
    """A hash of the parameters that shape the pipeline (every one but :data:`NODE_ONLY`)."""
    kept = {k: values[k] for k in sorted(values) if k not in NODE_ONLY}
    text = json.dumps(kept, sort_keys=True, default=str)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def _plain(obj: Any) -> Any:
    if isinstance(obj, (tuple, list)):
        return [_plain(x) for x in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _estimate_dict(e: ModeEstimate) -> dict[str, Any]:
    d = {f.name: _plain(getattr(e, f.name)) for f in dataclasses.fields(e)}
    d["__kind__"] = type(e).__name__
    return d


def _estimate(d: dict[str, Any]) -> ModeEstimate:
    cls = _ESTIMATES[str(d.pop("__kind__"))]
    kw: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        v = d[f.name]
        kw[f.name] = tuple(v) if isinstance(v, list) else v
    return cls(**kw)


def _check(ok: bool, field: str, value: Any) -> None:
    if not ok:
        raise ValueError(f"field {field!r}: {value!r}")


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _real(meta: Mapping[str, Any], key: str) -> float:
    """A finite number, or NaN where the file wrote none yet (``first_t`` before any row)."""
    x = meta[key]
    _check(_is_real(x) or (isinstance(x, float) and math.isnan(x)), key, x)
    return float(x)


def _count(meta: Mapping[str, Any], key: str) -> int:
    x = meta[key]
    _check(isinstance(x, int) and not isinstance(x, bool) and x >= 0, key, x)
    return int(x)


def _levels(raw: Any) -> dict[str, int]:
    """The detector's levels: mode name -> 0 (OK), 1 (WARN) or 2 (ERROR)."""
    _check(isinstance(raw, dict), "levels", raw)
    out: dict[str, int] = {}
    for k, v in raw.items():
        _check(isinstance(k, str) and k.startswith("mode_"), "levels", k)
        _check(isinstance(v, int) and not isinstance(v, bool) and v in (0, 1, 2), f"levels.{k}", v)
        out[k] = v
    return out


def save_state(
    monitor: FrfMonitor, path: str | Path, wheelset_id: str, values: Mapping[str, Any]
) -> None:
    """Write ``monitor``'s FRF state to ``path`` atomically (see the module docstring)."""
    path = Path(path)
    snap = monitor.pipeline.snapshot()
    avg = snap.averages
    meta = {
        "version": VERSION,
        "wheelset_id": wheelset_id,
        "fingerprint": fingerprint(values),
        "wsum": float(avg.wsum),
        "w2sum": None if avg.w2sum is None else float(avg.w2sum),
        "segments": int(avg.segments),
        "t_end": float(avg.t_end),
        "samples": int(snap.samples),
        "fits": int(snap.fits),
        "last_t": float(snap.last_t),
        "first_t": float(snap.first_t),
        "next_fit": float(snap.next_fit) if math.isfinite(snap.next_fit) else None,
        "levels": {k: int(v) for k, v in snap.levels.items()},
        "estimates": [_estimate_dict(e) for e in snap.estimates],
        "verdicts": [dataclasses.asdict(v) for v in snap.verdicts],
        "forces_seen": bool(monitor.forces_seen),
    }
    tmp = path.with_name(f".{path.name}.partial-{os.getpid()}.npz")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, g=avg.g, meta=np.array(json.dumps(meta)))
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def restore_state(
    monitor: FrfMonitor, path: str | Path, wheelset_id: str, values: Mapping[str, Any]
) -> tuple[bool, str]:
    """Load ``path`` into ``monitor`` (freshly built); returns (resumed, what happened)."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return False, f"state file {path}: none yet, starting afresh"
    except OSError as err:
        raise ParameterError(f"parameter monitor.state_file: {path}: {err.strerror}") from err
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"parameter monitor.state_file: {path} is not a regular file")
    if st.st_size > MAX_BYTES:
        return False, f"state file {path}: {st.st_size} bytes > {MAX_BYTES}, not resumed"
    try:
        with np.load(path, allow_pickle=False) as data:
            g = np.array(data["g"])
            meta = json.loads(str(data["meta"]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        return False, f"state file {path}: unreadable ({err}), not resumed"
    if meta.get("version") != VERSION:
        return False, f"state file {path}: version {meta.get('version')!r}, not resumed"
    if meta.get("wheelset_id") != wheelset_id:
        return False, (
            f"state file {path}: written for wheelset {meta.get('wheelset_id')!r}, this is "
            f"{wheelset_id!r}; not resumed"
        )
    if meta.get("fingerprint") != fingerprint(values):
        return False, f"state file {path}: written with other parameters, not resumed"
    pipe = monitor.pipeline
    if g.shape != pipe.snapshot().averages.g.shape or not np.all(np.isfinite(g)):
        return False, f"state file {path}: averages of another shape or not finite, not resumed"
    try:
        estimates = [_estimate(dict(d)) for d in meta["estimates"]]
        verdicts = [ModeVerdict(**v) for v in meta["verdicts"]]
        levels = _levels(meta["levels"])
        for v in verdicts:
            _check(v.level in (0, 1, 2), "verdicts.level", v.level)
        numbers = {k: _real(meta, k) for k in ("wsum", "t_end", "last_t", "first_t")}
        counts = {k: _count(meta, k) for k in ("segments", "samples", "fits")}
        _check(numbers["wsum"] > 0.0 or counts["segments"] == 0, "wsum", meta["wsum"])
        next_fit = meta["next_fit"]
        _check(next_fit is None or _is_real(next_fit), "next_fit", next_fit)
        # absent in files of before 2026-12-24: derived from the segments
        w2sum = _real(meta, "w2sum") if meta.get("w2sum") is not None else None
        _check(w2sum is None or (math.isfinite(w2sum) and w2sum >= 0.0), "w2sum", w2sum)
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        # A crafted or damaged field (levels.mode_1: 99, wsum: "x") is this file's fault: the
        # node starts afresh and says why (it crashed at startup, issue 20).
        return False, f"state file {path}: malformed ({err}), not resumed"
    averages = FrfAverages(g, numbers["wsum"], counts["segments"], numbers["t_end"], w2sum)
    pipe.restore(
        PipelineState(
            averages, counts["samples"], counts["fits"], numbers["last_t"], numbers["first_t"],
            -math.inf if next_fit is None else float(next_fit), levels, estimates, verdicts,
        )
    )  # fmt: skip
    monitor.forces_seen = bool(meta.get("forces_seen", False)) or monitor.forces_seen
    raised = ", ".join(f"{k} {LEVEL_NAMES[v]}" for k, v in levels.items())
    older = "" if w2sum is not None else " (an older file: sum of squared weights from segments)"
    return True, (
        f"state file {path}: resumed {averages.segments} segments up to t = "
        f"{averages.t_end:.3f} s" + (f", levels {raised}" if raised else "") + older
    )


class StateFile:
    """The state file of one monitor as its node uses it (``monitor.state_file``, empty = off;
    written every ``monitor.state_period_s`` and at shutdown)."""

    def __init__(self, settings: MonitorSettings) -> None:
        self.path = settings.state_file
        self.period_s = settings.state_period_s
        self._lock_fd: int | None = None
        self._lock_problem: str | None = None
        self._write_problem: str | None = None

    @property
    def problem(self) -> str | None:
        """Why the state is not being kept (the last write failed, no lock), or None: for the
        inputs status, which is not OK while a restart would lose the averages."""
        return self._write_problem or self._lock_problem

    def lock(self) -> None:
        """Take ``<state file>.lock`` (``flock``, held by this process until :meth:`close` or
        its end, a kill -9 too): a second monitor on the same file would resume and overwrite
        the other's averages and levels, so it is refused (:class:`ParameterError` naming the
        process that holds it). Where no lock file can be made (a read-only directory), the
        monitor runs on and :attr:`problem` says so."""
        import fcntl

        lock = f"{self.path}.lock"
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as err:
            self._lock_problem = f"state file {self.path}: no lock {lock} ({err.strerror})"
            return
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "unknown"
            os.close(fd)
            raise ParameterError(
                f"parameter monitor.state_file: {self.path} is in use by another monitor "
                f"(process {holder} holds {lock}); give each monitor its own state file"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd

    def close(self) -> None:
        """Release the lock (the file stays; an unheld lock file is free)."""
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def resume(self, monitor: FrfMonitor, settings: MonitorSettings, now_s: float) -> str:
        """Take the lock (:meth:`lock`), then restore into ``monitor``; the restored verdicts
        stand until stale_after_s passes without input from ``now_s`` on. Returns what
        happened (a log line)."""
        if self._lock_fd is None:
            self.lock()
        resumed, text = restore_state(monitor, self.path, settings.wheelset.id, settings.values)
        if resumed:
            monitor.mark_input(now_s)
        return text

    def annotate(self, statuses: list[Status]) -> list[Status]:
        """``statuses`` with the state file's problem on ``inputs`` (WARN where it was OK, and
        a KeyValue ``state_file``): a monitor whose state is not kept is not all OK."""
        problem = self.problem
        if not self.path:
            return statuses
        out = []
        for st in statuses:
            if st.name == "inputs":
                kv = (*st.values, ("state_file", problem or "ok"))
                level, text = st.level, st.message
                if problem and level == OK:
                    level, text = WARN, problem
                st = Status(st.name, level, text, kv)
            out.append(st)
        return out

    def save(self, monitor: FrfMonitor, settings: MonitorSettings) -> str | None:
        """Write the file now; None, or why it could not be written."""
        try:
            save_state(monitor, self.path, settings.wheelset.id, settings.values)
        except OSError as err:
            self._write_problem = f"state file {self.path}: cannot be written ({err.strerror})"
            return self._write_problem
        self._write_problem = None  # written (again)
        return None
