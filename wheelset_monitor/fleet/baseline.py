"""Baselines per axle: a file for all (``--baseline FILE``), one per wheelset id
(``--baseline DIR``: ``DIR/<wheelset.id>.json``), or from each axle's first runs
(``--commissioning N``).

A commissioning baseline is built from the axle's N commissioning reports:

- when there are at least two and each recorded the axle's temperature, it is the
  temperature-compensated baseline of ``wheelset-monitor baseline``
  (:func:`~wheelset_monitor.monitor.baseline.fit_baseline`): later runs are judged against the
  frequency expected at their temperature;
- otherwise, per mode, the weighted mean of the runs' frequencies (weights 1/sigma^2); its sigma
  is the standard error of that mean, scaled up by the Birge ratio sqrt(chi^2 / (n - 1)) when
  the runs scatter more than their sigmas say (never down), in the form of a report
  (``modes``: ``name``, ``frequency_hz``, ``sigma_hz``).

Either is written as ``OUT/baselines/<axle>.json`` (which replay's ``--baseline`` reads) and kept
for later runs: new bags, even older ones, do not move an axle's baseline (delete the file to
commission again).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError

__all__ = [
    "baseline_sigmas",
    "commissioning_baseline",
    "compensated_commissioning",
    "is_compensated",
    "mode_sigmas",
]


def commissioning_baseline(
    reports: Sequence[Mapping[str, Any]], runs: Sequence[str], names: Sequence[str]
) -> dict[str, Any]:
    """The baseline document from commissioning ``reports`` (``runs``: their names). A mode
    that no report estimated is left out (its runs then keep the model's baseline)."""
    modes = []
    for name in names:
        pairs = []
        for rep in reports:
            for m in rep.get("modes", []):
                f, s = m.get("frequency_hz"), m.get("sigma_hz")
                if m.get("name") != name or f is None or s is None:
                    continue
                if math.isfinite(f) and math.isfinite(s) and s > 0:
                    pairs.append((float(f), float(s)))
        if not pairs:
            continue
        w = [1.0 / s**2 for _, s in pairs]
        sw = sum(w)
        mean = sum(wi * f for wi, (f, _) in zip(w, pairs, strict=True)) / sw
        se = 1.0 / math.sqrt(sw)
        n = len(pairs)
        birge = 1.0
        if n > 1:
            chi2 = sum(wi * (f - mean) ** 2 for wi, (f, _) in zip(w, pairs, strict=True))
            birge = max(1.0, math.sqrt(chi2 / (n - 1)))
        modes.append(
            {
                "name": name,
                "frequency_hz": mean,
                "sigma_hz": se * birge,
                "runs": n,
                "birge_ratio": birge,
            }
        )
    return {"source": "commissioning", "runs": list(runs), "modes": modes}


def _doc(text: str, where: str) -> Any:
    from ..monitor.report import parse_json_text

    return parse_json_text(text, f"baseline {where}")


def is_compensated(text: str | None) -> bool:
    """Whether a baseline file's text is a compensated baseline (not a report)."""
    from ..monitor.baseline import BASELINE_FORMAT
    from ..monitor.report import parse_json_text

    if text is None:
        return False
    try:
        doc = parse_json_text(text, "baseline")
    except InputError:
        return False
    return isinstance(doc, Mapping) and doc.get("format") == BASELINE_FORMAT


def mode_sigmas(text: str | None, report: Mapping[str, Any]) -> dict[str, float]:
    """mode -> standard uncertainty [Hz] of the baseline a run was judged against: a report's
    ``sigma_hz``; a compensated baseline's prediction sigma at the run's conditions."""
    if text is None:
        return {}
    if not is_compensated(text):
        return baseline_sigmas(text, "baseline")
    from ..monitor.baseline import CompensatedBaseline

    cb = CompensatedBaseline.from_dict(_doc(text, "baseline"))
    out = {}
    for m in report.get("modes", []):
        name = str(m.get("name"))
        if name in cb.fits:
            out[name] = cb.expected(name, m.get("temperature_c"), m.get("speed_mps")).sigma
    return out


def compensated_commissioning(paths: Sequence[Path], runs: Sequence[str]) -> dict[str, Any] | None:
    """The compensated baseline of the commissioning reports at ``paths``, or None when they
    do not support one (fewer than two, or a report without a temperature)."""
    from ..monitor.baseline import fit_baseline
    from ..monitor.report import read_report

    if len(paths) < 2:
        return None
    try:
        reports = [read_report(p) for p in paths]
        doc = fit_baseline(reports).to_dict()
    except InputError:
        return None
    doc["runs"] = list(runs)
    return doc


def baseline_sigmas(text: str | None, where: str) -> dict[str, float]:
    """mode -> sigma_hz of a report-shaped baseline file's modes (for z: the report does not
    give the baseline's sigma); {} for a compensated baseline (its sigma depends on the run)."""
    if text is None or is_compensated(text):
        return {}
    doc = _doc(text, where)
    out: dict[str, float] = {}
    modes = doc.get("modes") if isinstance(doc, Mapping) else None
    if not isinstance(modes, list):
        raise InputError(f"baseline {where}: field 'modes' missing or not a list")
    for m in modes:
        if isinstance(m, Mapping) and isinstance(m.get("sigma_hz"), (int, float)):
            out[str(m.get("name"))] = float(m["sigma_hz"])
        elif isinstance(m, Mapping):
            out[str(m.get("name"))] = 0.0
    return out


def baseline_file_for(baseline: Path | None, wheelset_id: str) -> tuple[Path | None, str | None]:
    """The baseline file of an axle: ``baseline`` itself, or ``baseline/<wheelset_id>.json``
    (None if that directory has none for this id); and a note when it has none."""
    if baseline is None:
        return None, None
    if baseline.is_file():
        return baseline, None
    cand = baseline / f"{wheelset_id}.json"
    if cand.is_file():
        return cand, None
    return None, f"no baseline {cand}"
