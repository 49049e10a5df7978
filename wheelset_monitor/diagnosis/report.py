"""The diagnosis of a report: shifts from report.json's modes, and the replay's hook.

- :func:`shifts_from_report`: each mode's shift [%] and its uncertainty from a report's
  ``modes`` (``frequency_hz``, ``sigma_hz``, ``baseline_hz``, ``baseline_sigma_hz`` if given),
  or against other baselines (``--baseline``).
- :func:`has_baseline`: whether the report's baselines are measured ones (not the model's):
  the diagnosis needs a commissioning baseline.
- :func:`attach_diagnosis`: the hook of replay: ``report["diagnosis"]`` when the run has a
  baseline, and ``diagnosis.png`` in the output directory.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..config.params import WheelsetParams
from ..errors import InputError
from .forward import MODES, shift_table
from .inverse import Diagnosis, DiagnosisConfig, ModeShift, diagnose

__all__ = [
    "attach_diagnosis",
    "diagnose_report",
    "has_baseline",
    "monitor_diagnosis",
    "shifts_from_report",
    "status_values",
]


def _num(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def _modes(report: Mapping[str, Any], what: str) -> dict[str, Mapping[str, Any]]:
    modes = report.get("modes")
    if not isinstance(modes, list):
        raise InputError(f"{what}: field 'modes' missing or not a list")
    return {
        str(m["name"]): m
        for m in modes
        if isinstance(m, Mapping) and isinstance(m.get("name"), str)
    }


def has_baseline(report: Mapping[str, Any]) -> bool:
    """True when every one of mode_1, mode_2 has a measured baseline (source not "model")."""
    try:
        by = _modes(report, "report")
    except InputError:
        return False
    return all(n in by and by[n].get("baseline_source") not in (None, "model") for n in MODES)


def shifts_from_report(
    report: Mapping[str, Any],
    baselines: Mapping[str, tuple[float, float]] | None = None,
    what: str = "report",
) -> list[ModeShift]:
    """The shifts of mode_1 and mode_2: against ``baselines`` ({name: (frequency [Hz], sigma
    [Hz])}) if given, else against the report's own ``baseline_hz`` (and
    ``baseline_sigma_hz``, 0 when absent). A mode without an estimate or without a verdict
    (status STALE) gives None values: no diagnosis rests on it."""
    by = _modes(report, what)
    out: list[ModeShift] = []
    for name in MODES:
        m = by.get(name)
        if m is None:
            raise InputError(f"{what}: no mode named {name!r} in 'modes'")
        f, s = _num(m.get("frequency_hz")), _num(m.get("sigma_hz"))
        if baselines is not None and name in baselines:
            fb, sb = baselines[name]
        else:
            fb_v = _num(m.get("baseline_hz"))
            if fb_v is None or fb_v <= 0:
                raise InputError(
                    f"{what}: modes[{name}].baseline_hz invalid: {m.get('baseline_hz')!r}"
                )
            fb, sb = fb_v, _num(m.get("baseline_sigma_hz")) or 0.0
        if f is None or s is None or m.get("status") == "STALE":  # no estimate, no verdict
            out.append(ModeShift(name, None, None))
            continue
        flagged = m.get("status") in ("WARN", "ERROR")
        out.append(ModeShift(name, 100.0 * (f - fb) / fb, 100.0 * math.hypot(s, sb) / fb, flagged))
    return out


def diagnose_report(
    report: Mapping[str, Any],
    wheelset: WheelsetParams,
    baselines: Mapping[str, tuple[float, float]] | None = None,
    config: DiagnosisConfig | None = None,
    what: str = "report",
) -> Diagnosis:
    """The diagnosis of ``report`` for ``wheelset`` (see :func:`shifts_from_report`)."""
    shifts = tuple(shifts_from_report(report, baselines, what))
    return _diagnose(shifts, wheelset, config if config is not None else DiagnosisConfig())


@lru_cache(maxsize=32)
def _diagnose(
    shifts: tuple[ModeShift, ...], wheelset: WheelsetParams, config: DiagnosisConfig
) -> Diagnosis:
    """:func:`diagnose` of the same inputs once (the node asks every diagnostics period)."""
    return diagnose(shifts, shift_table(wheelset), config)


def attach_diagnosis(
    report: dict[str, Any],
    wheelset: WheelsetParams,
    out_dir: Path | None = None,
    pipeline: Any = None,
) -> Diagnosis | None:
    """The replay's hook: with a measured baseline, ``report["diagnosis"]`` and (``out_dir``
    given) ``out_dir/diagnosis.png``. ``pipeline``: the monitor's reporting pipeline (FRF or
    output-only), whose detector's baselines give the baselines' sigmas (the report's modes
    carry their frequencies only) and whose thresholds the WARN rule. Returns the diagnosis,
    None without a baseline."""
    detector = getattr(pipeline, "detector", None)
    if not has_baseline(report):
        return None
    given, config = None, None
    if detector is not None:
        given = {
            n: (float(b.frequency_hz), float(b.sigma_hz))
            for n, b in detector.baselines.items()
            if n in MODES
        }
        config = DiagnosisConfig(
            warn_sigma=float(detector.config.warn_sigma),
            min_shift_percent=float(detector.config.min_shift_percent),
        )
    diag = diagnose_report(report, wheelset, given, config)
    report["diagnosis"] = diag.as_dict()
    if out_dir is not None:
        from .plots import plot_diagnosis

        plot_diagnosis(diag, shift_table(wheelset), out_dir / "diagnosis.png")
    return diag


def monitor_diagnosis(monitor: Any, wheelset: WheelsetParams) -> Diagnosis | None:
    """The diagnosis of a live :class:`~wheelset_monitor.monitor.status.FrfMonitor` (its
    reporting method's modes against its detector's baselines), None without a measured
    baseline or before both modes have a verdict."""
    modes = monitor.report_modes()
    report = {"modes": modes}
    if not has_baseline(report):
        return None
    if any(
        m.get("status") not in ("OK", "WARN", "ERROR") for m in modes if m.get("name") in MODES
    ):
        return None
    return attach_diagnosis(report, wheelset, None, monitor.active)


def status_values(diag: Diagnosis) -> dict[str, str]:
    """The KeyValues of the ``diagnosis`` status: ``verdict``, ``ambiguity``, per candidate
    ``candidate_<i>_position_m``, ``_position_interval_m`` ("lo,hi"), ``_depth_ratio``,
    ``_depth_interval``, ``_probability``, ``_region``, and ``min_detectable_depth_ratio``."""
    vals = {"verdict": diag.verdict, "ambiguity": diag.ambiguity or ""}
    for i, c in enumerate(diag.candidates[:3], 1):
        p = f"candidate_{i}_"
        vals[p + "position_m"] = f"{c.position_m:.3f}"
        vals[p + "position_interval_m"] = ",".join(f"{v:.3f}" for v in c.position_interval_m)
        vals[p + "depth_ratio"] = f"{c.depth_ratio:.4f}"
        vals[p + "depth_interval"] = ",".join(f"{v:.4f}" for v in c.depth_interval)
        vals[p + "probability"] = f"{c.probability:.4f}"
        vals[p + "region"] = c.region
    d = [float(v) for v in diag.detectable_depths if math.isfinite(v)]
    vals["min_detectable_depth_ratio"] = f"{min(d):.4f}" if d else "nan"
    return vals
