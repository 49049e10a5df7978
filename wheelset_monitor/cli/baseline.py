"""``wheelset-monitor baseline REPORT... -o BASELINE.json``: a temperature-compensated baseline.

Reads commissioning ``report.json`` files of one wheelset (from ``replay`` of runs with a
``temperature`` topic), fits per mode f = f0 + beta (T - T_ref) (and a speed term where the
reports support one; see :mod:`wheelset_monitor.monitor.baseline`), writes the fit as JSON,
prints the table (quantity, q0, beta with sigma, residuals per report) and writes a plot of
frequency against temperature with the fitted line and its prediction band (``--plot``,
default ``BASELINE.png`` beside the JSON). ``replay --baseline BASELINE.json`` and the FRF
monitor node's ``monitor.baseline_report`` take the file.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..monitor.baseline import (
    DEFAULT_TEMPERATURE_SIGMA_K,
    MODES,
    RATIO,
    CompensatedBaseline,
    fit_baseline,
)
from ..monitor.report import read_report

__all__ = ["add_arguments", "format_table", "plot_baseline", "run"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("reports", nargs="+", metavar="REPORT", help="commissioning report.json")
    parser.add_argument("-o", "--output", required=True, metavar="BASELINE.json", help="output")
    parser.add_argument(
        "--plot", metavar="FILE.png", help="plot of f vs T (default: beside the output)"
    )
    parser.add_argument("--no-plot", action="store_true", help="no plot")
    parser.add_argument(
        "--temperature-sigma",
        type=float,
        default=DEFAULT_TEMPERATURE_SIGMA_K,
        metavar="K",
        help="standard uncertainty of a temperature reading as the axle's [K] "
        f"({DEFAULT_TEMPERATURE_SIGMA_K:g})",
    )
    parser.add_argument("--quiet", action="store_true", help="no table on stdout")


def format_table(b: CompensatedBaseline) -> str:
    """The fit (quantity, q0, beta with sigmas, chi2) and the residuals per report."""
    lo, hi = b.temperature_range_c
    lines = [
        f"baseline of {b.wheelset_id} ({b.method}) from {len(b.reports)} reports: "
        f"T_ref {b.reference_temperature_c:.1f} C, commissioning range {lo:.1f}..{hi:.1f} C, "
        f"temperature sigma {b.temperature_sigma_k:g} K",
        f"{'quantity':9s} {'q0':>24s} {'beta':>28s} {'beta/q0':>12s} {'chi2/dof':>10s}",
    ]
    for name, f in b.fits.items():
        unit = "Hz" if f.unit == "Hz" else ""
        q0, s0 = f.coefficients[0], f.sigma_of("q0")
        beta, sb = f.beta, f.sigma_of("beta")
        digits = 4 if f.unit == "Hz" else 6
        lines.append(
            f"{name:9s} {q0:14.{digits}f} +- {s0:.{digits}f} {unit:2s} "
            f"{beta:+10.{digits + 1}f} +- {sb:.{digits + 1}f} {unit}/K "
            f"{100 * beta / q0:+9.4f} %/K {f.chi2:6.2f}/{f.dof:<3d}"
        )
        if "kappa" in f.terms:
            lines.append(
                f"{'':9s} speed term kappa {f.coefficients[2]:+.5f} +- {f.sigma_of('kappa'):.5f}"
                f" {unit}/(m/s) (v_ref {b.reference_speed_mps:.1f} m/s)"
            )
    lines.append("residuals (value - fit; in sigmas of the report):")
    lines.append(f"{'report':40s} {'T [C]':>7s}  " + "  ".join(f"{n:>18s}" for n in b.fits))
    for r in b.reports:
        cells = []
        for n in MODES:
            m = r["modes"][n]
            cells.append(f"{m['residual_hz']:+8.4f} ({m['normalised_residual']:+5.1f})")
        rr = r["ratio"]
        cells.append(f"{rr['residual']:+.2e} ({rr['residual'] / rr['sigma']:+4.1f})")
        name = str(r["path"])
        name = name if len(name) <= 40 else "..." + name[-37:]
        lines.append(
            f"{name:40s} {r['temperature_c']:7.2f}  " + "  ".join(f"{c:>18s}" for c in cells)
        )
    return "\n".join(lines)


def plot_baseline(b: CompensatedBaseline, path: Path) -> Path:
    """Frequency (and ratio) vs temperature: reports (2 sigma bars), fit, prediction band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [*MODES, RATIO]
    fig, axes = plt.subplots(len(names), 1, figsize=(9, 3.0 * len(names)), squeeze=False)
    lo, hi = b.temperature_range_c
    span = max(hi - lo, 10.0)
    tt = np.linspace(lo - 0.3 * span, hi + 0.3 * span, 200)
    temps = np.array([r["temperature_c"] for r in b.reports], dtype=float)
    for ax, name in zip(axes[:, 0], names, strict=True):
        exp = [b.expected(name, float(t)) for t in tt]
        v = np.array([e.value for e in exp])
        s = np.array([e.sigma for e in exp])
        ax.axvspan(lo, hi, color="0.92", label="commissioning range")
        ax.fill_between(tt, v - 2 * s, v + 2 * s, color="tab:blue", alpha=0.25,
                        label="prediction +-2 sigma")  # fmt: skip
        ax.plot(tt, v, color="tab:blue", lw=1.2, label="fit")
        if name == RATIO:
            y = np.array([r["ratio"]["value"] for r in b.reports], dtype=float)
            e = np.array([r["ratio"]["sigma"] for r in b.reports], dtype=float)
            ax.set_ylabel("f_2 / f_1")
        else:
            y = np.array([r["modes"][name]["frequency_hz"] for r in b.reports], dtype=float)
            e = np.array([r["modes"][name]["sigma_hz"] for r in b.reports], dtype=float)
            ax.set_ylabel(f"{name} [Hz]")
        ax.errorbar(temps, y, yerr=2 * e, fmt="o", color="k", ms=4, capsize=3,
                    label="reports (+-2 sigma)")  # fmt: skip
        f = b.fits[name]
        ax.set_title(
            f"{name}: beta {100 * f.beta / f.coefficients[0]:+.4f} %/K "
            f"(+- {100 * f.sigma_of('beta') / abs(f.coefficients[0]):.4f})",
            fontsize=9,
        )
        ax.grid(True, lw=0.3)
    axes[-1, 0].set_xlabel("axle temperature [deg C]")
    axes[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(f"compensated baseline of {b.wheelset_id} ({b.method})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    sig_t = float(args.temperature_sigma)
    if not (math.isfinite(sig_t) and 0.0 <= sig_t <= 20.0):
        raise InputError(
            f"--temperature-sigma: must be in [0, 20] K, got {args.temperature_sigma}"
        )
    reports = [read_report(p) for p in args.reports]
    base = fit_baseline(reports, sig_t)
    out = Path(args.output)
    if out.is_dir():
        raise InputError(f"output {out}: is a directory (give BASELINE.json)")
    try:
        base.save(out)
    except OSError as err:
        raise InputError(f"output {out}: cannot be written ({err.strerror})") from err
    plot: Any = None
    if not args.no_plot:
        plot = Path(args.plot) if args.plot else out.with_suffix(".png")
        try:
            plot_baseline(base, plot)
        except OSError as err:
            raise InputError(f"plot {plot}: cannot be written ({err.strerror})") from err
    if not args.quiet:
        print(format_table(base))
        print(f"wrote {out}" + (f", {plot}" if plot else ""))
    return 0
