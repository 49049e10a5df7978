"""What makes a replay's report.json explain itself (docs/interface.md, issue 20):

- each mode's ``z``, ``baseline_sigma_hz``, ``coherence`` and ``thresholds`` (the numbers its
  status was decided on: the z and shift thresholds of WARN and ERROR, the coherence and
  averaging a verdict needs);
- ``provenance``: the input bag, the parameter file (or the default one), the overrides, the
  baseline file, the package version, the time the replay ran (UTC) and the command;
- ``input.duration_s`` rounded to the nanosecond of the stamps (``36.0``, not
  ``36.000000000000014``: the sum of float stamps and one sample period).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

__all__ = ["explain_report", "mode_thresholds", "provenance", "round_duration"]


def round_duration(seconds: float) -> float:
    """``seconds`` to 1 ns (the resolution of a ROS stamp)."""
    return round(float(seconds), 9) if math.isfinite(seconds) else seconds


def mode_thresholds(detector: Any, name: str) -> dict[str, float]:
    """The thresholds of mode ``name`` under ``detector`` (a :class:`ShiftDetector`)."""
    c = detector.config
    floor = float(detector.floor_percent(name))
    return {
        "warn_sigma": float(c.warn_sigma),
        "error_sigma": float(c.error_sigma),
        "warn_shift_percent": floor,
        "error_shift_percent": 2.0 * floor,
        "hysteresis_sigma": float(c.hysteresis_sigma),
        "min_coherence": float(c.min_coherence),
        "min_averaging_s": float(c.min_averaging_s),
    }


def _finite(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _explain_modes(modes: Sequence[dict[str, Any]], active: Any) -> None:
    detector = active.detector
    verdicts = {v.name: v for v in active.verdicts}
    estimates = {e.name: e for e in active.estimates}
    for m in modes:
        name = m["name"]
        v, e = verdicts.get(name), estimates.get(name)
        base = detector.baselines.get(name)
        m["z"] = _finite(v.z) if v is not None else None
        m["baseline_sigma_hz"] = float(base.sigma_hz) if base is not None else None
        m["coherence"] = _finite(e.coherence) if e is not None else None
        m["thresholds"] = mode_thresholds(detector, name)


def _path(p: str | Path | None) -> str | None:
    return None if p is None or str(p) == "" else str(Path(p).resolve())


def provenance(
    bag: str | Path,
    params_file: str | None,
    overrides: Sequence[str],
    baseline: str | None,
) -> dict[str, Any]:
    """Where a report came from: input, parameters, baseline, program, time."""
    from .. import __version__

    if params_file:
        params = _path(params_file)
    else:
        from ..config.params import default_config_path

        params = f"default: {default_config_path()}"
    return {
        "bag": _path(bag),
        "parameter_file": params,
        "overrides": list(overrides),
        "baseline_file": _path(baseline),
        "package": "wheelset_monitor",
        "package_version": __version__,
        "ran_at_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "command": " ".join(["wheelset-monitor", *sys.argv[1:]])
        if Path(sys.argv[0]).name in ("wheelset-monitor", "__main__.py")
        else None,
    }


def explain_report(
    report: dict[str, Any], active: Any, bag: str | Path, options: Any
) -> dict[str, Any]:
    """``report`` with the explanations of the module docstring (``active``: the pipeline that
    judged the modes; ``options``: the :class:`ReplayOptions`)."""
    _explain_modes(report.get("modes", []), active)
    inp = report.get("input")
    if isinstance(inp, Mapping) and isinstance(inp.get("duration_s"), float):
        report["input"]["duration_s"] = round_duration(inp["duration_s"])
    report["provenance"] = provenance(
        bag, options.params_file, options.overrides, options.baseline
    )
    return report
