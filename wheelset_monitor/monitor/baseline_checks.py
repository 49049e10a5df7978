"""Checks of a baseline before any mode is judged against it (docs/baselines.md).

A baseline that cannot reveal a shift is refused, with the reason, rather than giving OK:

- **another wheelset's** baseline (its ``wheelset.id`` is not this wheelset's): refused, naming
  both ids, unless ``monitor.baseline_wheelset`` is ``any`` (``replay --baseline-any-wheelset``).
- a commissioning report whose mode had **no verdict** in its own run (a ``status`` that is
  not OK, WARN or ERROR: STALE): that run did not show the mode, so its frequency is no
  baseline (a hand-written file of ``name``, ``frequency_hz``, ``sigma_hz`` has no status).
- an **uncertainty that hides every shift**: a baseline (of any source) whose sigma is so large
  that even a perfect estimate could not raise ERROR for a shift smaller than the model
  prior's floor (``error_sigma * sigma > model_min_shift_percent`` of the frequency; 1.43 % of
  the frequency with the defaults 7 and 10 %). Such a baseline flags less than the model prior
  that is used without any baseline, so it can only hide shifts (a sigma of 1000 Hz or 1e300;
  a covariance of 1e300 in a compensated baseline). Honest commissioning sigmas are 0.02-0.2 %.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ..errors import ParameterError
from .baseline import CompensatedBaseline
from .detector import Baseline, DetectorConfig

__all__ = ["ANY_WHEELSET", "check_baseline_file", "check_baselines", "compensated_sigmas"]

#: ``monitor.baseline_wheelset`` value that accepts a baseline of another wheelset.
ANY_WHEELSET = "any"

_PARAM = "parameter monitor.baseline_report"


def _report_doc(path: str) -> Mapping[str, Any] | None:
    from .report import read_json_file

    doc = read_json_file(Path(path), "baseline report")
    return doc if isinstance(doc, Mapping) else None


def check_baseline_file(
    path: str, compensated_id: str | None, wheelset_id: str, which: str
) -> str | None:
    """Refuse the file ``path`` of ``monitor.baseline_report`` when it is another wheelset's
    (``which`` is not :data:`ANY_WHEELSET`) or a report with a mode without a verdict;
    ``compensated_id`` is the id of a compensated baseline (None: a report). Returns the
    baseline's wheelset id (None when the report names none)."""
    if compensated_id is not None:
        other: str | None = compensated_id
    else:
        doc = _report_doc(path) or {}
        ws = doc.get("wheelset")
        wid = ws.get("id") if isinstance(ws, Mapping) else None
        other = wid if isinstance(wid, str) and wid else None
        modes = doc.get("modes")
        for m in modes if isinstance(modes, list) else []:
            if not isinstance(m, Mapping) or m.get("name") not in ("mode_1", "mode_2"):
                continue
            status = m.get("status")  # a hand-written baseline file may have none
            if "status" in m and status not in ("OK", "WARN", "ERROR"):
                why = m.get("reason")
                said = f": {why}" if isinstance(why, str) and why else ""
                raise ParameterError(
                    f"{_PARAM}: {path}: {m['name']} had no verdict in that run "
                    f"(status {status!r}{said}); a baseline must come from a run in which "
                    "every mode was judged"
                )
    if other is not None and other != wheelset_id and which != ANY_WHEELSET:
        raise ParameterError(
            f"{_PARAM}: {path} is the baseline of wheelset {other!r}, this is wheelset.id "
            f"{wheelset_id!r} (another wheelset's baseline is accepted only with "
            f"monitor.baseline_wheelset = '{ANY_WHEELSET}', replay --baseline-any-wheelset)"
        )
    return other


def compensated_sigmas(b: CompensatedBaseline) -> dict[str, tuple[float, float]]:
    """(value, sigma) of each quantity of ``b`` at the ends of its temperature range and at
    its reference speed, the larger sigma of the two: what a run inside the range meets."""
    out: dict[str, tuple[float, float]] = {}
    for name in b.fits:
        ends = [b.expected(name, t, b.reference_speed_mps) for t in b.temperature_range_c]
        worst = max(ends, key=lambda e: e.sigma if math.isfinite(e.sigma) else math.inf)
        out[name] = (worst.value, worst.sigma)
    return out


def check_baselines(
    baselines: Mapping[str, Baseline],
    detector: DetectorConfig,
    where: str,
    extra: Mapping[str, tuple[float, float]] | None = None,
) -> None:
    """Refuse a baseline whose sigma hides every shift the model prior would flag (module
    docstring). ``extra``: further (value, sigma) pairs (a compensated baseline's ratio)."""
    limit = detector.model_min_shift_percent / 100.0 / detector.error_sigma
    items = {n: (b.frequency_hz, b.sigma_hz, b.source) for n, b in baselines.items()}
    for n, (v, s) in (extra or {}).items():
        items[n] = (v, s, "compensated")
    for name, (value, sigma, source) in items.items():
        if not math.isfinite(sigma) or sigma > limit * abs(value):
            raise ParameterError(
                f"{where}: the {source} baseline of {name} ({value:.6g} +- {sigma:.3g}) is too "
                f"uncertain to judge against: with error_sigma {detector.error_sigma:g} even "
                f"a shift of {detector.model_min_shift_percent:g} % (the model prior's floor) "
                f"could not raise ERROR; its sigma must be <= {100.0 * limit:.3g} % of the "
                "value (docs/baselines.md)"
            )
