"""``diagnosis.png``: the axle with the candidates, the posterior over position, and the
smallest depth the run would have flagged at each position (matplotlib, imported here only)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from .forward import ShiftTable
from .inverse import Diagnosis

__all__ = ["plot_diagnosis"]


def plot_diagnosis(diag: Diagnosis, table: ShiftTable, path: str | Path) -> Path:
    """Draw ``diag`` to ``path`` (PNG); returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    out = Path(path)
    ws = table.wheelset
    length = ws.axle_length
    fig, (ax0, ax1) = plt.subplots(
        2, 1, figsize=(8, 5.5), sharex=True, gridspec_kw={"height_ratios": [1.4, 1]}
    )
    # The axle, the wheels and the gear.
    ax0.add_patch(Rectangle((0, -0.05), length, 0.1, color="0.6"))
    for x in (ws.left_wheel_x, ws.right_wheel_x):
        ax0.add_patch(Rectangle((x - 0.06, -0.45), 0.12, 0.9, color="0.35"))
    if ws.gear_mass > 0.0 or ws.gear_inertia > 0.0:
        ax0.add_patch(Rectangle((ws.gear_position - 0.05, -0.3), 0.1, 0.6, color="0.5"))
    if diag.marginal_position is not None and diag.positions_m is not None:
        p = diag.marginal_position / max(float(np.max(diag.marginal_position)), 1e-300)
        ax0.fill_between(diag.positions_m, 0.5, 0.5 + 0.45 * p, color="C3", alpha=0.5,
                         label="posterior of the crack's position")  # fmt: skip
    for i, c in enumerate(diag.candidates[:4]):
        lo, hi = c.position_interval_m
        ax0.plot([lo, hi], [-0.6 - 0.12 * i] * 2, color="C3", lw=3)
        ax0.plot([c.position_m], [-0.6 - 0.12 * i], "v", color="C3")
        ax0.annotate(
            f"{c.position_m:.2f} m, {c.depth_ratio:.2f} D (p {c.probability:.2f})",
            (hi + 0.02, -0.6 - 0.12 * i), fontsize=7, va="center",
        )  # fmt: skip
    ax0.set_ylim(-1.2, 1.0)
    ax0.set_yticks([])
    title = f"{ws.id}: {diag.verdict}" + (
        f" ({diag.ambiguity} ambiguity)" if diag.ambiguity else ""
    )
    ax0.set_title(title, fontsize=10)
    if diag.candidates:
        ax0.legend(fontsize=7, loc="upper right")
    d = np.asarray(diag.detectable_depths, float)
    ax1.plot(diag.detectable_positions_m, np.where(np.isfinite(d), d, np.nan), "o-", ms=3)
    ax1.set_ylabel("smallest flagged depth a/D")
    ax1.set_xlabel("position along the axle x [m]")
    ax1.set_ylim(0, 0.5)
    ax1.grid(True, alpha=0.3)
    ax1.set_xlim(0, length)
    wrapped = "\n".join(_wrap(diag.reason, 130))
    fig.text(0.01, 0.005, wrapped, fontsize=6.5, va="bottom")
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    try:
        fig.savefig(out, dpi=100)
    except OSError as err:
        raise InputError(f"plot {out}: cannot be written ({err.strerror})") from err
    finally:
        plt.close(fig)
    return out


def _wrap(text: str, width: int) -> list[str]:
    words, lines, line = text.split(), [], ""
    for w in words:
        if len(line) + len(w) + 1 > width and line:
            lines.append(line)
            line = w
        else:
            line = f"{line} {w}".strip()
    if line:
        lines.append(line)
    return lines[: max(1, math.ceil(400 / width))]
