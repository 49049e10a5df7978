"""``wheelset-monitor diagnose REPORT.json [--baseline B] [--json] [--plot FILE.png]``.

The diagnosis of an existing report (docs/crack.md): the shifts of its modes against their
baselines (the report's own ``baseline_hz`` and ``baseline_sigma_hz``, so the diagnosis equals
the one replay wrote; or ``--baseline``: a commissioning report.json or a compensated
BASELINE.json, evaluated at the report's temperature and speed), judged by the WARN rule of the
report's ``thresholds``; the verdict, the candidates and the smallest detectable depth, as text
or as the ``diagnosis`` JSON of report.json.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..diagnosis.forward import MODES
from ..diagnosis.inverse import DiagnosisConfig
from ..errors import InputError, ParameterError

__all__ = [
    "add_arguments",
    "format_diagnosis",
    "missing_baseline_sigma",
    "report_config",
    "run",
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("report", metavar="REPORT.json", help="a report.json of replay")
    parser.add_argument(
        "--baseline",
        metavar="B",
        help="a commissioning report.json or a compensated BASELINE.json (default: the "
        "report's own baselines, which must be measured ones)",
    )
    parser.add_argument("--params", metavar="FILE", help="parameter YAML (default: 060EA)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter"
    )
    parser.add_argument("--json", action="store_true", help="print the diagnosis as JSON")
    parser.add_argument("--plot", metavar="FILE.png", help="draw the diagnosis to FILE.png")


def _conditions(report: Mapping[str, Any]) -> tuple[float | None, float | None]:
    """The report's mean temperature [deg C] and speed [m/s] over its modes (None if absent)."""
    temps: list[float] = []
    speeds: list[float] = []
    for m in report.get("modes", []) if isinstance(report.get("modes"), list) else []:
        if isinstance(m, Mapping):
            for key, acc in (("temperature_c", temps), ("speed_mps", speeds)):
                v = m.get(key)
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
                    acc.append(float(v))
    t = sum(temps) / len(temps) if temps else None
    v = sum(speeds) / len(speeds) if speeds else None
    return t, v


def _baselines(path: str, report: Mapping[str, Any]) -> dict[str, tuple[float, float]]:
    from ..monitor.baseline import CompensatedBaseline
    from ..monitor.report import load_baseline

    loaded = load_baseline(path)
    if isinstance(loaded, CompensatedBaseline):
        t, v = _conditions(report)
        loaded, _ = loaded.baselines_at(t, v)
    return {n: (b.frequency_hz, b.sigma_hz) for n, b in loaded.items()}


def _num(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def report_config(report: Mapping[str, Any]) -> DiagnosisConfig:
    """The WARN rule the report's own run was judged by: the ``thresholds`` of its modes
    mode_1 and mode_2 (``warn_sigma``; ``warn_shift_percent`` where the mode's baseline was a
    measured one, whose floor is monitor.min_shift_percent), else the defaults (older reports,
    without ``thresholds``). So ``diagnose REPORT.json`` applies the rule the replay did."""
    sigmas: list[float] = []
    floors: list[float] = []
    modes = report.get("modes")
    for m in modes if isinstance(modes, list) else []:
        if not isinstance(m, Mapping) or m.get("name") not in MODES:
            continue
        th = m.get("thresholds")
        if not isinstance(th, Mapping):
            continue
        z, floor = _num(th.get("warn_sigma")), _num(th.get("warn_shift_percent"))
        if z is not None and z >= 0:
            sigmas.append(z)
        if floor is not None and floor >= 0 and m.get("baseline_source") not in (None, "model"):
            floors.append(floor)
    default = DiagnosisConfig()
    return replace(
        default,
        warn_sigma=max(sigmas) if sigmas else default.warn_sigma,
        min_shift_percent=max(floors) if floors else default.min_shift_percent,
    )


def missing_baseline_sigma(report: Mapping[str, Any]) -> list[str]:
    """The modes mode_1, mode_2 of ``report`` without a finite ``baseline_sigma_hz`` (a report
    written before report.json carried it): their baselines count as exact."""
    modes = report.get("modes")
    have = {
        str(m.get("name"))
        for m in (modes if isinstance(modes, list) else [])
        if isinstance(m, Mapping) and _num(m.get("baseline_sigma_hz")) is not None
    }
    return [n for n in MODES if n not in have]


def format_diagnosis(diag: dict[str, Any]) -> str:
    """A few lines for a person."""
    lines = [f"verdict: {diag['verdict']}" + (f" ({diag['ambiguity']} ambiguity)"
                                              if diag.get("ambiguity") else "")]  # fmt: skip
    for s in diag.get("shifts", []):
        if s["shift_percent"] is None:
            lines.append(f"  {s['name']}: no shift (no estimate)")
        else:
            lines.append(
                f"  {s['name']}: shift {s['shift_percent']:+.3f} % +- {s['sigma_percent']:.3f} %"
            )
    for i, c in enumerate(diag["candidates"], 1):
        lo, hi = c["position_interval_m"]
        dlo, dhi = c["depth_interval"]
        lines.append(
            f"  candidate {i}: x = {c['position_m']:.3f} m ({lo:.3f}-{hi:.3f}), a/D = "
            f"{c['depth_ratio']:.3f} ({dlo:.3f}-{dhi:.3f}), p = {c['probability']:.2f}, "
            f"{c['region']}"
        )
    det = diag["detectable_depth_ratio"]
    vals = [d for d in det["depth_ratio"] if d is not None]
    if vals:
        lines.append(
            f"  smallest depth this run would flag: {min(vals):.3f} D (most sensitive section) "
            f"to {max(vals):.3f} D; none near the axle ends"
            if len(vals) < len(det["depth_ratio"])
            else f"  smallest depth this run would flag: {min(vals):.3f}-{max(vals):.3f} D"
        )
    lines.append(diag["reason"])
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ..cli.model import load_params
    from ..diagnosis.forward import shift_table
    from ..diagnosis.report import diagnose_report, has_baseline
    from ..monitor.report import read_json_file

    doc = read_json_file(args.report, "report")
    if not isinstance(doc, Mapping):
        raise InputError(f"report {args.report}: not a JSON object")
    baselines = _baselines(args.baseline, doc) if args.baseline else None
    if baselines is None and not has_baseline(doc):
        raise InputError(
            f"report {args.report}: its baselines are the model's (baseline_source 'model'); "
            "a diagnosis needs a measured one: give --baseline B"
        )
    if args.plot and Path(args.plot).suffix.lower() != ".png":
        raise ParameterError(f"--plot {args.plot}: expected a .png file name")
    if baselines is None and (missing := missing_baseline_sigma(doc)):
        print(
            f"warning: report {args.report}: no baseline_sigma_hz for {', '.join(missing)} "
            "(an older report): its baselines are taken as exact, the intervals are too "
            "narrow; give --baseline B for the commissioning sigmas",
            file=sys.stderr,
        )
    wheelset, _ = load_params(args.params, list(args.set))
    diag = diagnose_report(
        doc, wheelset, baselines, report_config(doc), what=f"report {args.report}"
    )
    if args.plot:
        from ..diagnosis.plots import plot_diagnosis

        plot_diagnosis(diag, shift_table(wheelset), args.plot)
    out = diag.as_dict()
    print(json.dumps(out, indent=2) if args.json else format_diagnosis(out))
    return 0
