"""``wheelset-monitor model``: natural frequencies, resonances and receptance plots.

Builds the assumed-modes model (default: the paper's 4-DOF model) or the finite-element
reference (``--fe N``, ``--converged``) from a parameter file plus ``--set`` overrides, and
prints the elastic natural frequencies and the resonances/antiresonances of the undamped
receptance at each wheel for symmetric and antisymmetric load, as a table or as JSON
(``docs/interface.md``). ``--plot FILE.png`` draws the paper's receptance figures.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..config.params import (
    ModelParams,
    WheelsetParams,
    apply_overrides,
    default_parameters,
    load_parameter_file,
    parse_override,
    split_sections,
)
from ..errors import ParameterError
from ..model.modal import WheelsetModel, build_model

__all__ = [
    "CONVERGED_ELEMENTS",
    "add_arguments",
    "crack_report",
    "load_params",
    "model_report",
    "run",
]

#: Most elastic modes ModelParams accepts.
MAX_ELASTIC_MODES = 200

#: Elements of the finite-element model behind ``--converged`` (converged to 0.01 Hz).
CONVERGED_ELEMENTS = 200

LOADS = ("symmetric", "antisymmetric")
WHEELS = ("left", "right")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of the ``model`` verb."""
    parser.add_argument(
        "--params",
        metavar="FILE",
        help="ROS 2 parameter YAML file (default: the installed config/wheelset_060ea.yaml)",
    )
    parser.add_argument(
        "--set",
        metavar="KEY=VALUE",
        action="append",
        default=[],
        dest="overrides",
        help="override a parameter, e.g. wheelset.gear_position=1.055 (repeatable)",
    )
    which = parser.add_mutually_exclusive_group()
    which.add_argument(
        "--elastic-modes",
        metavar="N",
        type=int,
        help="assumed-modes model with N elastic modes (default: model.elastic_modes, 2)",
    )
    which.add_argument(
        "--fe",
        metavar="N",
        type=int,
        help="finite-element reference with N elements instead of assumed modes",
    )
    which.add_argument(
        "--converged",
        action="store_true",
        help=f"shortcut for --fe {CONVERGED_ELEMENTS} (converged to 0.01 Hz)",
    )
    parser.add_argument(
        "--timoshenko",
        action="store_true",
        help="Timoshenko beam (shear, rotary inertia of the axle); needs --fe or --converged",
    )
    parser.add_argument("--fmin", metavar="HZ", type=float, default=10.0, help="default 10")
    parser.add_argument("--fmax", metavar="HZ", type=float, default=300.0, help="default 300")
    parser.add_argument("--json", action="store_true", help="print JSON (docs/interface.md)")
    parser.add_argument(
        "--plot",
        metavar="FILE.png",
        help="write the paper's receptance figures 3, 5-9 (model vs FE reference) to FILE.png "
        "(with --campbell: the Campbell diagram)",
    )
    parser.add_argument(
        "--speed",
        metavar="V",
        type=float,
        help="vehicle speed [m/s]: natural frequencies of the turning wheelset (both whirls of "
        "each mode; docs/rotation.md)",
    )
    parser.add_argument(
        "--crack",
        metavar="POS:DEPTH",
        action="append",
        default=[],
        help="an open crack at POS [m] of depth DEPTH = a/D (repeatable; docs/crack.md): the "
        "cracked wheelset's frequencies and their shifts",
    )
    parser.add_argument(
        "--crack-map",
        action="store_true",
        help="each mode's shift [%%] against the crack's position for depths 0.1, 0.2, 0.3 "
        "(the finite-element reference unless --elastic-modes N; with --plot FILE.png)",
    )
    parser.add_argument(
        "--campbell",
        metavar="VMAX",
        type=float,
        help="Campbell diagram from 0 to VMAX [m/s]: table (and --plot FILE.png)",
    )


def load_params(
    params_file: str | None, overrides: list[str], elastic_modes: int | None = None
) -> tuple[WheelsetParams, ModelParams]:
    """Parameters from ``params_file`` (or the default config, or built-in defaults) + overrides.

    Only ``wheelset.*`` and ``model.*`` keys may be overridden; anything else is an error.
    """
    flat = load_parameter_file(params_file) if params_file is not None else default_parameters()
    for text in overrides:
        key, _ = parse_override(text)
        if not key.startswith(("wheelset.", "model.")):
            raise ParameterError(
                f"--set {text}: unknown parameter {key!r} (expected wheelset.* or model.*)"
            )
    flat = apply_overrides(flat, overrides)
    if elastic_modes is not None:
        flat["model.elastic_modes"] = elastic_modes
    return split_sections(flat)


def _check_band(fmin: float, fmax: float) -> None:
    if not (math.isfinite(fmin) and math.isfinite(fmax) and 0.0 <= fmin < fmax):
        raise ParameterError(f"--fmin/--fmax: need 0 <= fmin < fmax (finite), got {fmin}, {fmax}")


def describe(model: WheelsetModel) -> dict[str, Any]:
    """The ``"model"`` entry of the JSON output: kind and size of the model."""
    from ..model.fe import FiniteElementModel

    if isinstance(model, FiniteElementModel):
        beam = "timoshenko" if model.timoshenko else "euler-bernoulli"
        return {"kind": "finite-element", "elements": model.elements, "beam": beam}
    # Rayleigh-Ritz: one more assumed mode gives an upper bound of the first mode this model
    # lacks; resonances above it are missing from the model's output.
    n = model.options.elastic_modes
    out: dict[str, Any] = {"kind": "assumed-modes", "elastic_modes": n}
    if n < MAX_ELASTIC_MODES:
        more = build_model(model.wheelset, replace(model.options, elastic_modes=n + 1))
        out["missing_mode_above_hz"] = round(float(more.natural_frequencies_hz[n]), 4)
    return out


def model_report(model: WheelsetModel, fmin: float = 10.0, fmax: float = 300.0) -> dict[str, Any]:
    """The JSON of docs/interface.md, plus the additive keys ``model`` and ``band_hz``."""
    _check_band(fmin, fmax)
    ws = model.wheelset
    stations = {"left": ws.left_wheel_x, "right": ws.right_wheel_x}
    freqs = [round(float(f), 4) for f in model.natural_frequencies_hz if f <= fmax]
    receptance = {
        load: {
            wheel: model.resonances(stations[wheel], load, fmin, fmax).as_dict()
            for wheel in WHEELS
        }
        for load in LOADS
    }
    return {
        "natural_frequencies_hz": freqs,
        "receptance": receptance,
        "model": describe(model),
        "band_hz": [fmin, fmax],
    }


def _fmt(values: list[float]) -> str:
    return ", ".join(f"{v:.2f}" for v in values) if values else "-"


def format_table(model: WheelsetModel, report: dict[str, Any]) -> str:
    """Readable text of :func:`model_report`."""
    ws = model.wheelset
    info = report["model"]
    if info["kind"] == "finite-element":
        title = f"finite elements, {info['elements']} elements ({info['beam']} beam)"
    else:
        n = info["elastic_modes"]
        title = f"assumed modes, {n} elastic modes" + (" (the paper's model)" if n == 2 else "")
    gear = (
        f"gear {ws.gear_mass:g} kg at c = {ws.gear_position:g} m"
        if ws.gear_mass > 0.0 or ws.gear_inertia > 0.0
        else "no gear"
    )
    fmin, fmax = report["band_hz"]
    lines = [
        f"wheelset {ws.id}: l = {ws.axle_length:g} m, d = {ws.axle_diameter:g} m, "
        f"wheels at a = {ws.wheel_position:g} m, {gear}",
        f"model: {title}",
        "",
        f"natural frequencies of the elastic modes up to {fmax:g} Hz [Hz]: "
        f"{_fmt(report['natural_frequencies_hz'])}",
        "",
        f"undamped receptance at the wheels, {fmin:g}-{fmax:g} Hz:",
    ]
    # The resonance column is as wide as its longest entry (many modes with a high --fmax).
    width = 3 + max(
        [len("resonances [Hz]")]
        + [
            len(_fmt(e["resonances_hz"]))
            for r in report["receptance"].values()
            for e in r.values()
        ]
    )
    lines.append(
        f"{'load case':<15}{'wheel':<7}{'x [m]':>7}   {'resonances [Hz]':<{width}}"
        "antiresonances [Hz]"
    )
    stations = {"left": ws.left_wheel_x, "right": ws.right_wheel_x}
    for load in LOADS:
        for wheel in WHEELS:
            entry = report["receptance"][load][wheel]
            lines.append(
                f"{load:<15}{wheel:<7}{stations[wheel]:>7.3f}   "
                f"{_fmt(entry['resonances_hz']):<{width}}{_fmt(entry['antiresonances_hz'])}"
            )
    if fmax >= info.get("missing_mode_above_hz", math.inf):
        lines += [
            "",
            f"warning: --fmax {fmax:g} Hz reaches beyond this model: it has no mode "
            f"{info['elastic_modes'] + 1} (about {info['missing_mode_above_hz']:.0f} Hz or "
            "lower), so resonances there are missing; use more --elastic-modes or --converged",
        ]
    if info["kind"] == "assumed-modes" and info["elastic_modes"] <= 4:
        lines += [
            "",
            "note: few assumed modes overestimate the frequencies (the paper's 2-mode model: "
            "+2.5 % and +7.6 % for its wheelset); --converged gives the finite-element "
            "reference",
        ]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    """Run the verb; ParameterError propagates to cli.main (one ``error:`` line, exit 1)."""
    _check_band(args.fmin, args.fmax)
    fe = CONVERGED_ELEMENTS if args.converged else args.fe
    if args.timoshenko and fe is None:
        raise ParameterError(
            "--timoshenko: needs the finite-element model (--fe N or --converged)"
        )
    speed, vmax = _check_speeds(getattr(args, "speed", None), getattr(args, "campbell", None))
    wheelset, options = load_params(args.params, args.overrides, args.elastic_modes)
    if getattr(args, "crack_map", False):
        from .model_crack_map import run_crack_map

        return run_crack_map(args, wheelset, options)
    model = build_model(wheelset, options, fe_elements=fe, timoshenko=args.timoshenko)
    report = model_report(model, args.fmin, args.fmax)
    if getattr(args, "crack", None):
        model, report = crack_report(args, model, report, fe)
    rotor = None
    if speed is not None or vmax is not None:
        from ..model.rotor import RotatingWheelset

        rotor = RotatingWheelset(model)
    if rotor is not None and speed is not None:
        report.update(rotation_report(rotor, speed, args.fmax))
    if rotor is not None and vmax is not None:
        report["campbell"] = campbell_report(rotor, vmax, args.fmax)
    if args.plot:
        if getattr(args, "crack", None):
            raise ParameterError(
                "--plot with --crack: not drawn (use --crack-map --plot FILE.png for the "
                "shifts along the axle)"
            )
        if rotor is not None and vmax is not None:
            plot_campbell(args.plot, report["campbell"], describe_title(report))
        else:
            _plot(args.plot, wheelset, options, fe, args.timoshenko, args.fmin, args.fmax)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(format_table(model, report))
        print(format_rotation(report))
        if "shift_percent" in report:
            print(format_crack(report))
        if args.plot:
            print(f"\nplot written to {args.plot}")
    return 0


def _check_speeds(speed: float | None, vmax: float | None) -> tuple[float | None, float | None]:
    if speed is not None and not (math.isfinite(speed) and speed >= 0.0):
        raise ParameterError(f"--speed: expected a speed >= 0 in m/s, got {speed}")
    if vmax is not None and not (math.isfinite(vmax) and vmax > 0.0):
        raise ParameterError(f"--campbell: expected a top speed > 0 in m/s, got {vmax}")
    return speed, vmax


def rotation_report(rotor: Any, speed_mps: float, fmax: float) -> dict[str, Any]:
    """At ``speed_mps``: ``natural_frequencies_hz`` with both whirls of each mode (ascending, up
    to ``fmax``) and a ``rotation`` entry with the pairs (the receptance entries stay those of
    the wheelset at rest)."""
    wf = rotor.whirl_frequencies(speed_mps)
    keep = [i for i in range(wf.at_rest_hz.size) if wf.backward_hz[i] <= fmax]
    modes = [
        {
            "name": f"mode_{i + 1}",
            "at_rest_hz": round(float(wf.at_rest_hz[i]), 4),
            "backward_hz": round(float(wf.backward_hz[i]), 4),
            "forward_hz": round(float(wf.forward_hz[i]), 4),
            "geometric_mean_hz": round(float(wf.geometric_mean_hz[i]), 4),
        }
        for i in keep
    ]
    return {
        "natural_frequencies_hz": [round(float(f), 4) for f in wf.all_hz() if f <= fmax],
        "rotation": {
            "speed_mps": speed_mps,
            "speed_kmh": round(3.6 * speed_mps, 3),
            "spin_rad_s": round(wf.spin_rad_s, 4),
            "wheel_radius_m": rotor.wheelset_radius_m,
            "nutation_hz": round(wf.nutation_hz, 4),
            "modes": modes,
            "receptance_at_speed_mps": 0.0,
        },
    }


def campbell_report(rotor: Any, vmax: float, fmax: float, points: int = 31) -> dict[str, Any]:
    """Whirl frequencies of the modes below ``fmax`` at ``points`` speeds from 0 to ``vmax``."""
    n = int(sum(1 for f in rotor.base.natural_frequencies_hz if f <= fmax)) or 1
    speeds, bw, fw = rotor.campbell([vmax * i / (points - 1) for i in range(points)], n)
    return {
        "speeds_mps": [round(float(v), 4) for v in speeds],
        "modes": [
            {
                "name": f"mode_{i + 1}",
                "backward_hz": [round(float(f), 4) for f in bw[:, i]],
                "forward_hz": [round(float(f), 4) for f in fw[:, i]],
            }
            for i in range(n)
        ],
    }


def describe_title(report: dict[str, Any]) -> str:
    info = report["model"]
    if info["kind"] == "finite-element":
        return f"finite elements ({info['elements']}, {info['beam']})"
    return f"assumed modes ({info['elastic_modes']} elastic)"


def format_rotation(report: dict[str, Any]) -> str:
    """Text of the ``rotation`` and ``campbell`` entries (empty when neither is there)."""
    lines: list[str] = []
    rot = report.get("rotation")
    if rot is not None:
        lines += [
            "",
            f"at {rot['speed_mps']:g} m/s ({rot['speed_kmh']:g} km/h; wheel radius "
            f"{rot['wheel_radius_m']:g} m, spin {rot['spin_rad_s']:.2f} rad/s): "
            f"whirls up to the band's top [Hz]: {_fmt(report['natural_frequencies_hz'])}",
            f"{'mode':<8}{'at rest':>10}{'backward':>10}{'forward':>10}{'sqrt(b f)':>11}",
        ]
        for m in rot["modes"]:
            lines.append(
                f"{m['name']:<8}{m['at_rest_hz']:>10.2f}{m['backward_hz']:>10.2f}"
                f"{m['forward_hz']:>10.2f}{m['geometric_mean_hz']:>11.3f}"
            )
        lines.append(
            f"rigid-body nutation {rot['nutation_hz']:.2f} Hz; the receptance table above is "
            "that of the wheelset at rest"
        )
    camp = report.get("campbell")
    if camp is not None:
        names = [m["name"] for m in camp["modes"]]
        head = "".join(f"{n + ' b':>11}{n + ' f':>11}" for n in names)
        lines += ["", "Campbell diagram [Hz]:", f"{'V [m/s]':>8}{'[km/h]':>8}{head}"]
        step = max(1, (len(camp["speeds_mps"]) - 1) // 10)
        for i in range(0, len(camp["speeds_mps"]), step):
            v = camp["speeds_mps"][i]
            row = "".join(
                f"{m['backward_hz'][i]:>11.2f}{m['forward_hz'][i]:>11.2f}" for m in camp["modes"]
            )
            lines.append(f"{v:>8.1f}{3.6 * v:>8.0f}{row}")
    return "\n".join(lines)


def _kmh(v: Any) -> Any:
    return np.multiply(v, 3.6)


def _mps(v: Any) -> Any:
    return np.divide(v, 3.6)


def plot_campbell(path: str, campbell: dict[str, Any], title: str) -> None:
    """The Campbell diagram (both whirls of every mode against speed) as a PNG."""
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise ParameterError(f"--plot {path}: expected a .png file name")
    if not out.parent.is_dir():
        raise ParameterError(f"--plot {path}: directory {out.parent} does not exist")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    v = list(campbell["speeds_mps"])  # m/s, as --campbell VMAX and the JSON; km/h on top
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, m in enumerate(campbell["modes"]):
        c = f"C{i}"
        ax.plot(v, m["backward_hz"], "--", color=c, label=f"{m['name']} backward")
        ax.plot(v, m["forward_hz"], "-", color=c, label=f"{m['name']} forward")
    ax.set_xlabel("vehicle speed [m/s]")
    top = ax.secondary_xaxis("top", functions=(_kmh, _mps))
    top.set_xlabel("[km/h]")
    ax.set_ylabel("frequency [Hz]")
    ax.set_title(f"Campbell diagram, {title}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    try:
        fig.savefig(out, dpi=110)
    except OSError as err:
        raise ParameterError(f"--plot {path}: cannot be written ({err.strerror})") from err
    finally:
        plt.close(fig)


def _plot(
    path: str,
    wheelset: WheelsetParams,
    options: ModelParams,
    fe: int | None,
    timoshenko: bool,
    fmin: float,
    fmax: float,
) -> None:
    from ..model.plots import paper_figure_models, plot_paper_figures

    out = Path(path)
    if out.suffix.lower() != ".png":
        raise ParameterError(f"--plot {path}: expected a .png file name")
    if not out.parent.is_dir():
        raise ParameterError(f"--plot {path}: directory {out.parent} does not exist")
    elements = fe or CONVERGED_ELEMENTS
    # Some 20 s on a laptop core (the FE reference's receptance at every line): said first,
    # so that the command is not taken for hung.
    print(
        f"--plot {path}: the receptance figures of the model and the FE reference "
        f"({elements} elements), {fmin:g}-{fmax:g} Hz; this takes some 10-30 s ...",
        file=sys.stderr,
        flush=True,
    )
    models = paper_figure_models(wheelset, options, fe_elements=elements, timoshenko=timoshenko)
    try:
        plot_paper_figures(models, out, max(fmin, 1e-3), fmax)
    except OSError as err:
        raise ParameterError(f"--plot {path}: cannot be written ({err.strerror})") from err


# --- cracks (docs/crack.md) -------------------------------------------------------------------


def crack_report(
    args: argparse.Namespace, intact: WheelsetModel, intact_report: dict[str, Any], fe: int | None
) -> tuple[WheelsetModel, dict[str, Any]]:
    """The cracked model of ``--crack`` items and its report: the keys of :func:`model_report`
    for the cracked wheelset, plus ``intact_natural_frequencies_hz``, ``shift_percent`` (each
    listed mode against the intact one) and ``cracks``."""
    from ..model.crack import cracked_model, parse_crack

    if args.timoshenko:
        raise ParameterError("--crack: the crack model is Euler-Bernoulli (drop --timoshenko)")
    ws = intact.wheelset
    cracks = [parse_crack(text, ws.axle_length) for text in args.crack]
    model = cracked_model(ws, intact.options, cracks, fe)
    report = model_report(model, args.fmin, args.fmax)
    freqs = report["natural_frequencies_hz"]
    intact_f = [float(f) for f in intact.natural_frequencies_hz[: len(freqs)]]
    report["intact_natural_frequencies_hz"] = [round(f, 4) for f in intact_f]
    report["shift_percent"] = [
        round(100.0 * (float(f) / f0 - 1.0), 5) for f, f0 in zip(freqs, intact_f, strict=False)
    ]
    from ..model.crack import crack_compliance

    report["cracks"] = [
        {
            "position_m": c.position_m,
            "depth_ratio": c.depth_ratio,
            "compliance_rad_per_nm": crack_compliance(
                c.depth_ratio, ws.axle_diameter, ws.youngs_modulus
            ),
        }
        for c in cracks
    ]
    return model, report


def format_crack(report: dict[str, Any]) -> str:
    """The cracked frequencies against the intact ones."""
    cracks = ", ".join(
        f"x = {c['position_m']:g} m, a/D = {c['depth_ratio']:g}" for c in report["cracks"]
    )
    lines = [
        "",
        f"cracks: {cracks}",
        f"{'mode':<8}{'intact [Hz]':>12}{'cracked [Hz]':>14}{'shift [%]':>11}",
    ]
    for i, (f0, f, sh) in enumerate(
        zip(
            report["intact_natural_frequencies_hz"],
            report["natural_frequencies_hz"],
            report["shift_percent"],
            strict=False,
        )
    ):
        lines.append(f"mode_{i + 1:<3}{f0:>12.3f}{f:>14.3f}{sh:>11.3f}")
    return "\n".join(lines)
