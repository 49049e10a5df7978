"""Baselines per axle: a file for all (``--baseline FILE``), one per wheelset id
(``--baseline DIR``: ``DIR/<wheelset.id>.json``), or from each axle's first runs
(``--commissioning N``).

A commissioning baseline of a mode is the weighted mean of the N runs' frequencies (weights
1/sigma^2); its sigma is the standard error of that mean, scaled up by the Birge ratio
sqrt(chi^2 / (n - 1)) when the runs scatter more than their sigmas say (never down). It is
written as ``OUT/baselines/<axle>.json`` in the form of a report (``modes``: ``name``,
``frequency_hz``, ``sigma_hz``), which replay's ``--baseline`` reads, and kept for later runs:
new bags, even older ones, do not move an axle's baseline (delete the file to commission again).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import InputError

__all__ = ["baseline_sigmas", "commissioning_baseline"]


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


def baseline_sigmas(text: str | None, where: str) -> dict[str, float]:
    """mode -> sigma_hz of a baseline file's modes (for z where the report does not give it)."""
    if text is None:
        return {}
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise InputError(f"baseline {where}: not valid JSON ({err})") from err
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
