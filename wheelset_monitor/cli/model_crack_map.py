"""``wheelset-monitor model --crack-map``: each mode's shift [%] against the crack's position
for the depths a/D 0.1, 0.2 and 0.3 (table, ``--json``, ``--plot FILE.png``; docs/crack.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from ..model.modal import build_model

__all__ = ["CRACK_MAP_DEPTHS", "crack_map_report", "run_crack_map"]

#: Depths a/D of ``--crack-map``.
CRACK_MAP_DEPTHS = (0.1, 0.2, 0.3)


def crack_map_report(
    wheelset: WheelsetParams, options: ModelParams, elastic_modes: int | None
) -> dict[str, Any]:
    """``--crack-map``: each mode's shift [%] against the position for the depths of
    :data:`CRACK_MAP_DEPTHS`; the finite-element reference (the diagnosis's table) or, with
    ``elastic_modes``, the assumed-modes model with the crack's kink function."""

    from ..model.crack import KinkRitz, crack_compliance

    comp = [crack_compliance(d, wheelset.axle_diameter, wheelset.youngs_modulus)
            for d in CRACK_MAP_DEPTHS]  # fmt: skip
    if elastic_modes is None:
        from ..diagnosis.forward import shift_table

        table = shift_table(wheelset)
        positions = table.positions_m
        idx = [int(np.argmin(np.abs(table.depths - d))) for d in CRACK_MAP_DEPTHS]
        shifts = table.shifts_percent[:, idx, :]  # (np, 3, 2)
        intact = table.intact_hz
        info: dict[str, Any] = {
            "kind": "finite-element",
            "elements": 60,
            "beam": "euler-bernoulli",
        }
    else:
        base = build_model(wheelset, options)
        ritz = KinkRitz(base, modes=base.n_dof)
        n = max(round(wheelset.axle_length / 0.01), 4)
        positions = np.asarray((np.arange(n) + 0.5) * (wheelset.axle_length / n), float)
        intact = base.natural_frequencies_hz[:2]
        shifts = np.stack(
            [
                100.0 * (ritz.frequencies_hz(float(x), comp) / intact[None, :] - 1.0)
                for x in positions
            ]
        )
        info = {"kind": "assumed-modes", "elastic_modes": options.elastic_modes}
    curves = [
        {
            "mode": f"mode_{k + 1}",
            "depth_ratio": d,
            "shift_percent": [round(float(v), 5) for v in shifts[:, j, k]],
        }
        for k in range(2)
        for j, d in enumerate(CRACK_MAP_DEPTHS)
    ]
    return {
        "crack_map": {
            "model": info,
            "intact_natural_frequencies_hz": [round(float(f), 4) for f in intact],
            "positions_m": [round(float(x), 4) for x in positions],
            "depths": list(CRACK_MAP_DEPTHS),
            "curves": curves,
        }
    }


def run_crack_map(args: argparse.Namespace, wheelset: WheelsetParams, options: ModelParams) -> int:
    """``model --crack-map [--plot FILE.png] [--json]``."""
    if args.fe is not None or args.converged or args.timoshenko:
        raise ParameterError(
            "--crack-map: uses the finite-element reference of the diagnosis (or --elastic-modes "
            "N for the assumed-modes model); drop --fe/--converged/--timoshenko"
        )
    if getattr(args, "crack", None):
        raise ParameterError("--crack-map: maps one crack at every position; drop --crack")
    report = crack_map_report(wheelset, options, args.elastic_modes)
    cmap = report["crack_map"]
    if args.plot:
        out = Path(args.plot)
        if out.suffix.lower() != ".png":
            raise ParameterError(f"--plot {args.plot}: expected a .png file name")
        if not out.parent.is_dir():
            raise ParameterError(f"--plot {args.plot}: directory {out.parent} does not exist")
        _plot_crack_map(out, wheelset, cmap)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    xs = cmap["positions_m"]
    step = max(1, round(0.1 / (xs[1] - xs[0])))
    head = "".join(
        f"{c['mode'] + ' ' + format(c['depth_ratio'], 'g'):>13}" for c in cmap["curves"]
    )
    lines = [
        f"shift [%] of each mode for an open crack of depth a/D at x ({cmap['model']['kind']}; "
        f"intact {', '.join(f'{f:.2f}' for f in cmap['intact_natural_frequencies_hz'])} Hz)",
        f"{'x [m]':>7}{head}",
    ]
    for i in range(step // 2, len(xs), step):
        lines.append(
            f"{xs[i]:>7.3f}" + "".join(f"{c['shift_percent'][i]:>13.3f}" for c in cmap["curves"])
        )
    print("\n".join(lines))
    if args.plot:
        print(f"\nplot written to {args.plot}")
    return 0


def _plot_crack_map(out: Path, wheelset: WheelsetParams, cmap: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6), sharex=True)
    for c in cmap["curves"]:
        ax = axes[0 if c["mode"] == "mode_1" else 1]
        ax.plot(cmap["positions_m"], c["shift_percent"], label=f"a/D = {c['depth_ratio']:g}")
    for ax, name in zip(axes, ("mode_1", "mode_2"), strict=True):
        for x in (wheelset.left_wheel_x, wheelset.right_wheel_x):
            ax.axvline(x, color="0.5", lw=0.8)
        if wheelset.gear_mass > 0.0:
            ax.axvline(wheelset.gear_position, color="0.5", lw=0.8, ls="--")
        ax.set_ylabel(f"{name} shift [%]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("crack position x [m] (wheels: solid lines, gear: dashed)")
    axes[0].set_title(f"open crack: frequency shift against position ({cmap['model']['kind']})")
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=110)
    except OSError as err:
        raise ParameterError(f"--plot {out}: cannot be written ({err.strerror})") from err
    finally:
        plt.close(fig)
