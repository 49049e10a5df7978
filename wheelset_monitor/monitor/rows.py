"""A mode's status and its report row, one builder for both methods (FRF and output-only), and
:class:`ModePipeline`, what both pipelines offer the monitor that runs them.

A status (``/diagnostics``, :meth:`ModePipeline.mode_statuses`) is ``{"name", "level",
"message", "values"}`` with KeyValue strings; a report row (report.json ``modes``,
docs/interface.md) holds numbers or None. The rules they share: a mode without an estimate and
a verdict is STALE ("waiting for data"); one that never had a verdict, or whose latest fit gave
no frequency, is STALE too, never OK (:func:`status_level`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from typing import Any, Protocol, TypeVar

from ..status import LEVEL_NAMES, STALE, format_value
from .detector import Baseline, ModeEstimate, ModeVerdict
from .pairs import WhirlEstimate
from .tracker import ModePrior

__all__ = [
    "ModePipeline",
    "by_mode",
    "fit_values",
    "number",
    "report_head",
    "status_head",
    "status_level",
    "whirl_report",
    "whirl_values",
]


P = TypeVar("P", bound=ModePrior)
E = TypeVar("E", bound=ModeEstimate)


class ModePipeline(Protocol):
    """What the FRF pipeline (:class:`monitor.pipeline.FrfMonitorPipeline`) and the output-only
    one (:class:`monitor.oma.OutputOnlyPipeline`) both offer: the latest estimates and
    verdicts, the rows taken and rejected, the fits made, the statuses, input counters and
    report rows."""

    fits: int

    @property
    def estimates(self) -> Sequence[ModeEstimate]: ...
    @property
    def verdicts(self) -> Sequence[ModeVerdict]: ...
    @property
    def samples(self) -> int: ...
    @property
    def rejected(self) -> Mapping[str, int]: ...
    @property
    def last_t(self) -> float: ...
    @property
    def level(self) -> int: ...

    def mode_statuses(self) -> list[dict[str, Any]]: ...
    def input_values(self) -> dict[str, str]: ...
    def report_modes(self) -> list[dict[str, Any]]: ...
    def reset(self) -> None: ...


def number(x: float) -> float | None:
    """A report number: ``x`` when finite, else None."""
    return float(x) if math.isfinite(x) else None


def by_mode(
    priors: Sequence[P], estimates: Sequence[E], verdicts: Sequence[ModeVerdict]
) -> Iterator[tuple[P, E | None, ModeVerdict | None]]:
    """Each mode's prior with its latest estimate and verdict (None when it has none)."""
    by_est = {e.name: e for e in estimates}
    by_ver = {v.name: v for v in verdicts}
    for prior in priors:
        yield prior, by_est.get(prior.name), by_ver.get(prior.name)


def status_level(name: str, e: ModeEstimate, v: ModeVerdict, levels: Mapping[str, int]) -> int:
    """The level of a mode with an estimate and a verdict: the verdict's, STALE when the mode
    never had a verdict (not in the detector's ``levels``) or the estimate has no frequency."""
    if name not in levels or not math.isfinite(e.frequency_hz):
        return STALE  # never a verdict, or a NaN estimate: not OK (issue 9)
    return v.level


def status_head(e: ModeEstimate | None, v: ModeVerdict | None, base: Baseline) -> dict[str, str]:
    """The first KeyValues of every mode status: frequency_hz, baseline_hz, shift_hz,
    shift_percent, sigma_hz, damping_ratio, coherence ("nan" where unknown)."""
    return {
        "frequency_hz": format_value(e.frequency_hz) if e else "nan",
        "baseline_hz": format_value(base.frequency_hz),
        "shift_hz": format_value(v.shift_hz) if v else "nan",
        "shift_percent": format_value(v.shift_percent) if v else "nan",
        "sigma_hz": format_value(e.sigma_hz) if e else "nan",
        "damping_ratio": format_value(e.damping_ratio) if e else "nan",
        "coherence": format_value(e.coherence) if e else "nan",
    }


def fit_values(
    e: ModeEstimate, v: ModeVerdict, extra: Mapping[str, str] | None = None
) -> dict[str, str]:
    """The KeyValues of a mode's fit and verdict: z, fit_points, chi2, data_time_s, the
    method's ``extra``, verdict ("yes" or "held"), and the whirl pair's at speed."""
    return {
        "z": format_value(v.z),
        "fit_points": str(e.points),
        "chi2": format_value(e.chi2),
        "data_time_s": format_value(e.t),
        **(extra or {}),
        "verdict": "yes" if v.verdict else "held",
        **whirl_values(e),
    }


_UNSET: Any = object()


def report_head(
    name: str,
    e: ModeEstimate | None,
    v: ModeVerdict | None,
    base: Baseline,
    method: str | None = None,
    baseline_method: str | None = _UNSET,
) -> dict[str, Any]:
    """The first keys of a report.json mode: name, [method,] frequency_hz, sigma_hz,
    damping_ratio, baseline_hz, baseline_source, [baseline_method,] shift_hz, shift_percent,
    status (the verdict's level, STALE without one). ``method`` and ``baseline_method`` are
    written where the output-only rows have them when given."""
    row: dict[str, Any] = {"name": name}
    if method is not None:
        row["method"] = method
    row |= {
        "frequency_hz": number(e.frequency_hz) if e else None,
        "sigma_hz": number(e.sigma_hz) if e else None,
        "damping_ratio": number(e.damping_ratio) if e else None,
        "baseline_hz": base.frequency_hz,
        "baseline_source": base.source,
    }
    if baseline_method is not _UNSET:
        row["baseline_method"] = baseline_method
    row |= {
        "shift_hz": number(v.shift_hz) if v else None,
        "shift_percent": number(v.shift_percent) if v else None,
        "status": LEVEL_NAMES[v.level] if v else LEVEL_NAMES[STALE],
    }
    return row


def whirl_values(e: ModeEstimate | None) -> dict[str, str]:
    """Extra KeyValues of a mode status at speed: ``backward_hz``, ``forward_hz``,
    ``whirl_fit`` ("pair": split fitted; "broadened": the model's split), ``split_hz``; nothing
    for an estimate at rest."""
    if not isinstance(e, WhirlEstimate):
        return {}

    def fmt(x: float) -> str:
        return f"{x:.6g}" if math.isfinite(x) else "nan"

    return {
        "backward_hz": fmt(e.backward_hz),
        "forward_hz": fmt(e.forward_hz),
        "split_hz": fmt(e.forward_hz - e.backward_hz),
        "whirl_fit": "pair" if e.resolved else "broadened",
    }


def whirl_report(e: ModeEstimate | None) -> dict[str, Any]:
    """Extra keys of a report.json mode at speed (as :func:`whirl_values`, numbers or None)."""
    if not isinstance(e, WhirlEstimate):
        return {}
    return {
        "backward_hz": number(e.backward_hz),
        "forward_hz": number(e.forward_hz),
        "split_hz": number(e.forward_hz - e.backward_hz),
        "sigma_split_hz": number(e.sigma_split_hz),
        "whirl_fit": "pair" if e.resolved else "broadened",
        "at_rest_ratio": number(e.ratio),
    }
