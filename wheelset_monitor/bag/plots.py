"""Plots of a replay (matplotlib, Agg backend): readable at a glance.

- ``frf.png``: magnitude of the accelerance (symmetric FRF, per wheel) and its coherence, with
  the tracked resonances (solid) and their baselines (dashed) marked.
- ``modes.png``: each mode's frequency over data time with its +-2 sigma band, the baseline and
  the WARN / ERROR points.
- ``deflection.png``: the bending (elastic) deflection at the wheels and the gear over time
  (min/max envelope per time bucket, so any length of bag fits), in micrometres.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..deflection import STATIONS
from ..errors import BagError
from .io import staged_path

__all__ = ["plot_all"]

_COLOURS = ("tab:blue", "tab:red", "tab:green")


def _figure_class() -> Any:
    """matplotlib's Figure with an Agg canvas, or one clear error when it is not installed.

    No pyplot: a figure drawn straight onto its own Agg canvas is not registered with a GUI
    backend and needs no closing (and pyplot's import is not paid for).
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ModuleNotFoundError:
        raise BagError(
            "the plots need matplotlib, not installed (pip install matplotlib, or --no-plots)"
        ) from None

    def make(**kw: Any) -> Any:
        fig = Figure(**kw)
        FigureCanvasAgg(fig)
        return fig

    return make


def _figure(rows: int, height: float = 3.2) -> tuple[Any, Any]:
    fig = _figure_class()(figsize=(10, height * rows))
    axes = fig.subplots(rows, 1, squeeze=False)
    return fig, axes[:, 0]


#: Margins [in] of every figure: left (the y labels, up to two lines), right, top (the
#: title), bottom (the x label), and the gap between stacked axes (a title each).
_MARGINS_IN = (1.0, 0.25, 0.45, 0.6, 0.6)


def _layout(fig: Any) -> None:
    """Fixed margins in inches (the labels of these plots are known): a third of the cost of
    ``tight_layout``, which lays every text out once more to measure it."""
    w, h = fig.get_size_inches()
    left, right, top, bottom, gap = _MARGINS_IN
    rows = max(len(fig.axes), 1)
    ax_h = (h - top - bottom - (rows - 1) * gap) / rows
    fig.subplots_adjust(
        left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h,
        hspace=gap / ax_h if rows > 1 else 0.0,
    )  # fmt: skip


def _log_y(ax: Any) -> None:
    """Labels of a log axis as plain text (10⁻³, 3×10⁻⁴), on the ticks matplotlib's default
    formatter labels: that one writes them in mathtext, whose parser costs a tenth of a
    second to build in every process."""
    from matplotlib.ticker import LogFormatterSciNotation

    sup = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")

    class Plain(LogFormatterSciNotation):
        def __call__(self, x: float, pos: int | None = None) -> str:
            if not super().__call__(x, pos) or not x > 0:
                return ""  # not a labelled tick
            e = math.floor(math.log10(x) + 1e-9)
            m = round(x / 10.0**e, 6)
            power = f"10{str(e).translate(sup)}"
            return power if m == 1 else f"{m:g}×{power}"

    ax.yaxis.set_major_formatter(Plain())
    ax.yaxis.set_minor_formatter(Plain(labelOnlyBase=False))


def _save(fig: Any, path: Path) -> Path:
    _layout(fig)
    tmp = staged_path(path)  # a killed run leaves no half-written plot under the final name
    try:
        fmt = path.suffix.lstrip(".") or "png"
        # zlib level 1: the same pixels as the default level 6, in a third of the encoding time
        # (the file is about 10 % larger).
        extra = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(tmp, dpi=110, format=fmt, **extra)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def plot_frf(run: Any, path: Path) -> Path | None:
    est = run.frf.frf()
    if est is None:
        return None
    fig, (ax_mag, ax_coh) = _figure(2)
    h, _ = est.h_sym_as("accelerance")
    f = est.freqs_hz
    lo, hi = 10.0, min(400.0, float(f[-1]))
    sel = (f >= lo) & (f <= hi)
    for k, side in enumerate(("left", "right")):
        ax_mag.semilogy(f[sel], np.abs(h[sel, k]), color=_COLOURS[k], lw=1.0, label=side)
        ax_coh.plot(f[sel], est.coherence_sym[sel, k], color=_COLOURS[k], lw=1.0, label=side)
    report = {m["name"]: m for m in run.frf.report_modes()}
    for ax in (ax_mag, ax_coh):
        for m in report.values():
            if m["frequency_hz"] is not None:
                ax.axvline(m["frequency_hz"], color="k", lw=0.8)
            ax.axvline(m["baseline_hz"], color="0.5", lw=0.8, ls="--")
            for key in ("backward_hz", "forward_hz"):  # at speed: the whirl pair (rotation.md)
                if m.get(key) is not None:
                    ax.axvline(m[key], color="k", lw=0.8, ls=":")
        ax.set_xlim(lo, hi)
        ax.grid(True, which="both", alpha=0.3)
    ymax = ax_mag.get_ylim()[1]
    for name, m in report.items():
        if m["frequency_hz"] is not None:
            ax_mag.text(
                m["frequency_hz"],
                ymax,
                f" {name} {m['frequency_hz']:.2f} Hz\n {m['status']}",
                va="top",
                fontsize=8,
            )
    _log_y(ax_mag)
    ax_mag.set_ylabel("|accelerance| [m/s² per N]")
    ax_mag.set_title(
        f"method frf: FRF per unit mean wheel force ({est.averaged_time_s:.0f} s averaged); "
        "solid: tracked resonance, dashed: baseline"
        + (
            "; dotted: whirl pair (solid: at-rest equivalent)"
            if any(m.get("backward_hz") is not None for m in report.values())
            else ""
        )
    )
    ax_mag.legend(loc="lower right")
    ax_coh.set_ylim(0, 1.02)
    ax_coh.set_ylabel("coherence")
    ax_coh.set_xlabel("frequency [Hz]")
    return _save(fig, path)


def _conditions(run: Any) -> str:
    """ ", at -20.0 °C, 22.2 m/s": the averaged conditions of the latest estimate."""
    vals = run.frf.conditions.report_values()
    parts = [f"{vals['temperature_c']:.1f} °C" if vals.get("temperature_c") is not None else ""]
    parts.append(f"{vals['speed_mps']:.1f} m/s" if vals.get("speed_mps") is not None else "")
    text = ", ".join(p for p in parts if p)
    return f", at {text}" if text else ""


def _no_verdict(run: Any, name: str) -> str:
    """Why mode ``name`` ends without a verdict (its report reason), or ""."""
    try:
        modes = run.monitor.report_modes()
    except AttributeError:
        return ""
    for m in modes:
        if m.get("name") == name and m.get("status") == "STALE":
            return str(m.get("reason") or "no verdict")
    return ""


def plot_modes(run: Any, path: Path) -> Path | None:
    if not run.tracks:
        return None
    names = [p.name for p in run.frf.params.priors]
    fig, axes = _figure(len(names), 2.8)
    t = np.array([tr[0] for tr in run.tracks])
    for i, (ax, name) in enumerate(zip(axes, names, strict=True)):
        f = np.array([tr[1][i][0] for tr in run.tracks])
        s = np.array([tr[1][i][1] for tr in run.tracks])
        lvl = np.array([tr[1][i][3] for tr in run.tracks])
        base = run.frf.detector.baselines[name]  # at the latest fit's conditions
        ax.fill_between(t, f - 2 * s, f + 2 * s, color=_COLOURS[0], alpha=0.25, lw=0)
        ax.plot(t, f, color=_COLOURS[0], lw=1.2, label=f"{name} (±2σ band)")
        ax.axhline(
            base.frequency_hz, color="k", ls="--", lw=1.0, label=f"baseline ({base.source})"
        )
        if base.source == "compensated":  # expected at the run's temperature (baselines.md)
            lo, hi = base.frequency_hz - 2 * base.sigma_hz, base.frequency_hz + 2 * base.sigma_hz
            ax.axhspan(lo, hi, color="k", alpha=0.08, lw=0, label="expected ±2σ")
        judged = np.array([len(tr[1][i]) < 5 or bool(tr[1][i][4]) for tr in run.tracks])
        for level, colour, text in ((1, "orange", "WARN"), (2, "red", "ERROR")):
            m = (lvl == level) & judged
            if m.any():
                ax.plot(t[m], f[m], "o", color=colour, ms=3, label=text)
        if (~judged).any():  # fits without a verdict (too little data, low coherence, ...)
            ax.plot(t[~judged], f[~judged], "o", mfc="none", mec="0.45", ms=3.5,
                    label="no verdict")  # fmt: skip
        why = _no_verdict(run, name)
        if why:
            ax.text(0.01, 0.04, f"STALE: {why}"[:110], transform=ax.transAxes, fontsize=7.5,
                    color="0.25", va="bottom")  # fmt: skip
        ok = np.isfinite(f) & np.isfinite(s)
        if ok.any():
            # Robust limits: the typical value and uncertainty, not the first, unsettled fits.
            centre = float(np.median(f[ok]))
            s_typ = float(np.median(s[ok]))
            half = max(6.0 * s_typ, 1.2 * abs(base.frequency_hz - centre), 0.02)
            ax.set_ylim(centre - half, centre + half)
        ax.set_ylabel("frequency [Hz]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    method = getattr(getattr(run, "monitor", None), "method_name", "frf")
    axes[0].set_title(
        f"tracked natural frequencies over data time (method {method})" + _conditions(run)
    )
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_deflection(run: Any, path: Path) -> Path | None:
    t, lo, hi = run.env.series()
    if t.size == 0:
        return None
    fig, axes = _figure(len(STATIONS), 2.4)
    for i, (ax, name) in enumerate(zip(axes, STATIONS, strict=True)):
        ax.fill_between(t, lo[:, i] * 1e6, hi[:, i] * 1e6, color=_COLOURS[i], lw=0.5)
        d = run.stats.as_dict()[name]
        ax.set_ylabel(f"{name}\nbending [µm]")
        ax.set_title(
            f"{name}: rms {d['rms_m'] * 1e6:.2f} µm, peak {d['peak_m'] * 1e6:.2f} µm "
            "(elastic deflection incl. static)",
            fontsize=9,
        )
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return _save(fig, path)


def plot_output_only(run: Any, path: Path) -> Path | None:
    """method output_only: the first eigenvalue of the output spectral matrix, the fitted
    modes and the lines left out of the fit (issue 11); None when the method did not run."""
    mon = getattr(run, "monitor", None)
    if mon is None or not mon.output_only or mon.oma is None:
        return None
    spec = mon.oma.spectrum()
    if spec is None:
        return None
    fig, (ax,) = _figure(1, 4.0)
    f = spec.freqs_hz
    sel = (f >= 10.0) & (f <= min(400.0, float(f[-1])))
    ax.semilogy(f[sel], spec.first_eigenvalue[sel], lw=0.8, label="first eigenvalue of G")
    for m in mon.oma.report_modes():
        if m["frequency_hz"] is not None:
            ax.axvline(m["frequency_hz"], color="C1", lw=1.0)
            ax.text(m["frequency_hz"], ax.get_ylim()[1], f" {m['name']} {m['frequency_hz']:.2f} "
                    f"Hz\n {m['status']}", va="top", fontsize=8)  # fmt: skip
        for key in ("backward_hz", "forward_hz"):  # at speed: the whirl pair (rotation.md)
            if m.get(key) is not None:
                ax.axvline(m[key], color="C1", lw=0.8, ls="--")
        for x in m.get("lines_hz", []):
            ax.axvline(x, color="C3", lw=0.8, ls=":")
    _log_y(ax)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("[(m/s²)²/Hz]")
    pair = any(m.get("backward_hz") is not None for m in mon.oma.report_modes())
    ax.set_title(
        f"method output_only: output spectral matrix ({spec.averaged_time_s:.0f} s averaged); "
        "solid: fitted mode"
        + (" (at-rest equivalent), dashed: whirl pair" if pair else "")
        + ", dotted: lines left out",
        **({"fontsize": 9} if pair else {}),
    )
    return _save(fig, path)


def plot_all(run: Any, out_dir: Path) -> list[Path]:
    """Write the plots into ``out_dir``; returns the files written."""
    made = [
        plot_frf(run, out_dir / "frf.png"),
        plot_output_only(run, out_dir / "output_only.png"),
        plot_modes(run, out_dir / "modes.png"),
        plot_deflection(run, out_dir / "deflection.png"),
    ]
    return [p for p in made if p is not None]
