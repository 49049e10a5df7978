"""Receptance plots of the wheelset models: the paper's figures 3, 5, 6, 7, 8 and 9.

Functions take model objects (any `WheelsetModel`) and draw with
matplotlib's Agg backend (no display needed). Magnitudes on a log scale, frequencies in Hz,
receptance in m/N.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from .fe import FiniteElementModel
from .modal import AssumedModesModel, WheelsetModel

__all__ = ["PaperFigureModels", "paper_figure_models", "plot_paper_figures", "plot_receptance"]

_COLOURS = ("tab:blue", "tab:red", "tab:green", "tab:purple")
_STYLES = ("-", "--", ":", "-.")


@dataclass(frozen=True)
class PaperFigureModels:
    """The models of the paper's figures, each a sequence over the compared models.

    ``labels[i]`` names model i (e.g. "assumed modes, N = 2", "FE, 200 elements"); ``no_gear``,
    ``gear`` and ``centred`` hold model i of the wheelset without gear, with the gear at c, and
    with the gear at the centre l/2.
    """

    labels: tuple[str, ...]
    no_gear: tuple[WheelsetModel, ...]
    gear: tuple[WheelsetModel, ...]
    centred: tuple[WheelsetModel, ...]


def paper_figure_models(
    wheelset: WheelsetParams,
    model: ModelParams | None = None,
    fe_elements: int = 200,
    timoshenko: bool = False,
) -> PaperFigureModels:
    """Assumed-modes (``model.elastic_modes``) and finite-element models of the three layouts.

    "No gear" sets the gear's mass and inertia to 0; "centred" moves the gear to l/2.
    """
    opts = model if model is not None else ModelParams()
    layouts = (
        replace(wheelset, gear_mass=0.0, gear_inertia=0.0),
        wheelset,
        replace(wheelset, gear_position=wheelset.axle_length / 2.0),
    )
    beam = "Timoshenko" if timoshenko else "Euler-Bernoulli"
    labels = (
        f"assumed modes, N = {opts.elastic_modes}",
        f"FE, {fe_elements} elements ({beam})",
    )
    am = tuple(AssumedModesModel(ws, opts) for ws in layouts)
    fe = tuple(
        FiniteElementModel(ws, opts, elements=fe_elements, timoshenko=timoshenko) for ws in layouts
    )
    return PaperFigureModels(labels, *((a, f) for a, f in zip(am, fe, strict=True)))


def plot_receptance(
    ax: Any,
    curves: Sequence[tuple[str, WheelsetModel, float, str]],
    freqs_hz: np.ndarray,
    title: str,
    group: int = 1,
) -> None:
    """Draw |receptance| [m/N] of each ``(label, model, x [m], load case)`` on ``ax``.

    ``freqs_hz`` (n,) [Hz]. Each run of ``group`` consecutive curves shares a colour and takes
    the line styles solid, dashed, dotted, dash-dot in turn (one style per compared model).
    """
    for i, (label, model, x, load) in enumerate(curves):
        h = model.frf(freqs_hz, [x], load)[:, 0]
        colour = _COLOURS[(i // group) % len(_COLOURS)]
        style = _STYLES[(i % group) % len(_STYLES)]
        ax.semilogy(freqs_hz, np.abs(h), color=colour, linestyle=style, lw=1.3, label=label)
    ax.set_title(title, fontsize=10)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|receptance| [m/N]")
    ax.set_xlim(float(freqs_hz[0]), float(freqs_hz[-1]))
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7.5, loc="upper right")


def plot_paper_figures(
    models: PaperFigureModels,
    path: str | Path,
    fmin: float = 10.0,
    fmax: float = 300.0,
    points: int = 3000,
) -> Path:
    """Write the paper's receptance figures 3, 5, 6, 7, 8, 9 as one PNG (3 x 2 panels).

    Left column symmetric load (Q1 = Q2), right column antisymmetric (Q1 = -Q2); rows: no gear
    (figs 3, 5), gear at c at the left and right wheel (figs 6, 7), gear at c against the gear
    at the centre, left wheel (figs 8, 9). Each curve is drawn for every compared model
    (solid: the first, dashed: the second). Returns the path written.
    """
    if not 0.0 < fmin < fmax or not np.isfinite(fmax):
        raise ParameterError(f"plot band: need 0 < fmin < fmax, got {fmin}, {fmax}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(path)
    f = np.linspace(fmin, fmax, points)
    names = models.labels
    ws = models.gear[0].wheelset
    c, half = ws.gear_position, ws.axle_length / 2.0
    zeta = models.gear[0].options.damping_ratio
    fig, axes = plt.subplots(3, 2, figsize=(13, 13.5), constrained_layout=True)
    for col, (load, fig_no) in enumerate((("symmetric", (3, 6, 8)), ("antisymmetric", (5, 7, 9)))):
        left, right = ws.left_wheel_x, ws.right_wheel_x
        curves = [
            (f"left wheel, {n}", m, left, load) for n, m in zip(names, models.no_gear, strict=True)
        ]
        plot_receptance(
            axes[0, col], curves, f, f"Fig. {fig_no[0]}: no gear, {load} load", len(names)
        )
        curves = [
            (f"{side} wheel, {n}", m, x, load)
            for side, x in (("left", left), ("right", right))
            for n, m in zip(names, models.gear, strict=True)
        ]
        plot_receptance(
            axes[1, col],
            curves,
            f,
            f"Fig. {fig_no[1]}: gear at c = {c:g} m, {load} load",
            len(names),
        )
        curves = [
            (f"{where}, {n}", m, left, load)
            for where, group in (
                (f"gear at c = {c:g} m", models.gear),
                (f"gear at l/2 = {half:g} m", models.centred),
            )
            for n, m in zip(names, group, strict=True)
        ]
        plot_receptance(
            axes[2, col],
            curves,
            f,
            f"Fig. {fig_no[2]}: gear at c = {c:g} m vs centre, {load} load, left wheel",
            len(names),
        )
    fig.suptitle(
        f"Receptance at the wheels of wheelset {ws.id} (damping ratio {zeta:g}): "
        f"{' vs '.join(names)}",
        fontsize=12,
    )
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
