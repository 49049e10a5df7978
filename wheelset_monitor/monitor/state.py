"""The FRF monitor's state file: averages, last estimates and raised levels survive a restart.

:func:`save_state` writes the FRF pipeline's averaged spectral matrix (with its weight and
segment count), the last estimates and verdicts, the detector's levels (so a raised ERROR and
its hysteresis go on) and the data-time counters into one ``.npz`` file (numpy, no pickle),
through a temporary name and :func:`os.replace` (a kill -9 while writing leaves the previous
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
from ..status import LEVEL_NAMES
from .detector import ModeEstimate, ModeVerdict
from .frf import FrfAverages
from .pairs import WhirlEstimate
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
        levels = {str(k): int(v) for k, v in meta["levels"].items()}
    except (KeyError, TypeError, ValueError) as err:
        return False, f"state file {path}: malformed ({err}), not resumed"
    averages = FrfAverages(g, float(meta["wsum"]), int(meta["segments"]), float(meta["t_end"]))
    pipe.restore(
        PipelineState(
            averages, int(meta["samples"]), int(meta["fits"]), float(meta["last_t"]),
            float(meta["first_t"]),
            -math.inf if meta["next_fit"] is None else float(meta["next_fit"]), levels,
            estimates, verdicts,
        )
    )  # fmt: skip
    monitor.forces_seen = bool(meta.get("forces_seen", False)) or monitor.forces_seen
    raised = ", ".join(f"{k} {LEVEL_NAMES[v]}" for k, v in levels.items())
    return True, (
        f"state file {path}: resumed {averages.segments} segments up to t = "
        f"{averages.t_end:.3f} s" + (f", levels {raised}" if raised else "")
    )


class StateFile:
    """The state file of one monitor as its node uses it (``monitor.state_file``, empty = off;
    written every ``monitor.state_period_s`` and at shutdown)."""

    def __init__(self, settings: Any) -> None:
        self.path = str(settings["monitor.state_file"])
        self.period_s = float(settings["monitor.state_period_s"])

    def resume(self, monitor: FrfMonitor, settings: Any, now_s: float) -> str:
        """Restore into ``monitor``; the restored verdicts stand until stale_after_s passes
        without input from ``now_s`` on. Returns what happened (a log line)."""
        resumed, text = restore_state(monitor, self.path, settings.wheelset.id, settings.values)
        if resumed:
            monitor.mark_input(now_s)
        return text

    def save(self, monitor: FrfMonitor, settings: Any) -> str | None:
        """Write the file now; None, or why it could not be written."""
        try:
            save_state(monitor, self.path, settings.wheelset.id, settings.values)
        except OSError as err:
            return f"state file {self.path}: cannot be written ({err.strerror})"
        return None
