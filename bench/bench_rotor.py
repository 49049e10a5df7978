"""The wheelset at speed: model.rotor against ROSS, and the whirl-pair tracking's numbers.

Part 1 (``--ross``, needs ``ross-rotordynamics``, requirements-bench.txt): whirl frequencies of
the 060EA wheelset at 0-300 km/h from model.rotor (FE, 200 Euler-Bernoulli elements, disc
gyroscopics) and from ROSS (Euler-Bernoulli shaft elements without shear, rotary inertia or
shaft gyroscopics, the same discs, near-free supports of 100 N/m), side by side, with the time
of each.

Part 2 (``--monte-carlo N``): N seeds x 60 s at 2 kHz, 20 dB (the tracker's test setting) at
each speed of ``--speeds`` [km/h], the 4-DOF model: bias, scatter and mean predicted sigma of
the at-rest equivalent of each mode; every seed's verdict against a commissioning run at
another speed (no WARN/ERROR expected); and a 1 % drop of mode_1 at each speed (ERROR
expected).

    python bench/bench_rotor.py --ross
    python bench/bench_rotor.py --monte-carlo 20 --speeds 20,40,80,120,160
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import RotatingWheelset, kmh
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimator
from wheelset_monitor.monitor.tracker import (
    Baseline,
    ModePrior,
    ResonanceTracker,
    ShiftDetector,
)
from wheelset_monitor.monitor.whirl import WhirlTracker

SPEEDS_KMH = (0, 100, 200, 300)


def ross_whirls(ws: WheelsetParams, speeds_kmh: tuple[int, ...], elements: int = 80) -> dict:
    """(backward, forward) of the first two bending modes [Hz] by ROSS at each speed."""
    import ross as rs

    steel = rs.Material(name="steel_060ea", rho=ws.density, E=ws.youngs_modulus, Poisson=0.3)
    pts = sorted({0.0, ws.left_wheel_x, ws.gear_position, ws.right_wheel_x, ws.axle_length})
    lengths = np.diff(pts)
    counts = np.maximum(1, np.round(elements * lengths / ws.axle_length).astype(int))
    shaft, nodes, x = [], {0.0: 0}, 0.0
    for p0, seg, n in zip(pts[:-1], lengths, counts, strict=True):
        for _ in range(n):
            shaft.append(
                rs.ShaftElement(
                    L=seg / n, idl=0.0, odl=ws.axle_diameter, material=steel,
                    shear_effects=False, rotary_inertia=False, gyroscopic=False,
                )
            )  # fmt: skip
            x += seg / n
        nodes[p0 + seg] = len(shaft)
    disks = [
        rs.DiskElement(
            n=nodes[ws.left_wheel_x], m=ws.wheel_mass, Id=ws.wheel_inertia,
            Ip=ws.wheel_polar_inertia,
        ),
        rs.DiskElement(
            n=nodes[ws.right_wheel_x], m=ws.wheel_mass, Id=ws.wheel_inertia,
            Ip=ws.wheel_polar_inertia,
        ),
        rs.DiskElement(
            n=nodes[ws.gear_position], m=ws.gear_mass, Id=ws.gear_inertia,
            Ip=ws.gear_polar_inertia,
        ),
    ]  # fmt: skip
    soft = 100.0  # N/m: near free-free (rigid modes below 0.1 Hz)
    bearings = [
        rs.BearingElement(n=0, kxx=soft, cxx=0.0),
        rs.BearingElement(n=len(shaft), kxx=soft, cxx=0.0),
    ]
    rotor = rs.Rotor(shaft, disks, bearings)
    out = {}
    for v in speeds_kmh:
        spin = kmh(v) / ws.wheel_radius
        modal = rotor.run_modal(speed=spin, num_modes=40, sparse=False)
        wn = np.asarray(modal.wn) / (2 * np.pi)
        wd = np.asarray(modal.whirl_direction())
        lateral = np.array([sh.mode_type == "Lateral" for sh in modal.shapes])
        # Bending only: ROSS's elements also have axial and torsional freedoms; the rigid and
        # nutation modes are below 5 Hz.
        keep = (wn > 20.0) & lateral
        out[v] = (wn[keep], wd[keep])
    return out


def _nearest(freqs: np.ndarray, dirs: np.ndarray, f: float) -> tuple[float, str]:
    i = int(np.argmin(np.abs(freqs - f)))
    return float(freqs[i]), str(dirs[i])[:1]


def part_ross() -> None:
    ws = WheelsetParams()
    t0 = time.perf_counter()
    rot = RotatingWheelset(build_model(ws, fe_elements=200))
    ours = {v: rot.whirl_frequencies(kmh(v)) for v in SPEEDS_KMH}
    t_ours = time.perf_counter() - t0
    try:
        t0 = time.perf_counter()
        theirs = ross_whirls(ws, SPEEDS_KMH)
        t_ross = time.perf_counter() - t0
    except ImportError:
        print("ross-rotordynamics not installed (pip install -r requirements-bench.txt)")
        return
    print("speed      model.rotor backward/forward | ROSS's nearest lateral modes (B/F: its whirl")
    print("           direction) [Hz], mode_1 then mode_2")
    worst = 0.0
    for v in SPEEDS_KMH:
        wf, (freqs, dirs) = ours[v], theirs[v]
        cells = []
        for k in range(2):
            (rb, db), (rf, df) = (
                _nearest(freqs, dirs, wf.backward_hz[k]),
                _nearest(freqs, dirs, wf.forward_hz[k]),
            )
            cells.append(
                f"{wf.backward_hz[k]:7.2f}/{wf.forward_hz[k]:7.2f} | {rb:7.2f}{db}/{rf:7.2f}{df}"
            )
            worst = max(worst, abs(wf.backward_hz[k] - rb), abs(wf.forward_hz[k] - rf))
        print(f"{v:4d} km/h  " + "    ".join(cells))
    print(f"largest difference {worst:.3f} Hz")
    print(
        f"time for the {len(SPEEDS_KMH)} speeds: model.rotor {t_ours:.2f} s (incl. the FE "
        f"model), ROSS {t_ross:.2f} s (80 elements): ratio {t_ross / t_ours:.1f}x"
    )


def part_monte_carlo(n_seeds: int, speeds: list[float]) -> None:
    ws, mp = WheelsetParams(), ModelParams()
    model = build_model(ws, mp)
    fn = model.natural_frequencies_hz[:2]
    cfg = FrfConfig(2000.0, averaging="linear")
    priors = [ModePrior(f"mode_{i + 1}", float(fn[i]), 0.02) for i in range(2)]
    tracker = ResonanceTracker(priors, nperseg=cfg.nperseg, sample_rate_hz=cfg.sample_rate_hz)
    wt = WhirlTracker(tracker, ws, mp)

    def estimate(vk: float, seed: int, scale: dict[int, float] | None = None) -> list:
        spec = SimulationSpec(seed=seed, speed_mps=kmh(vk), mode_scale=scale or {})
        run = simulate(model, spec, kinematics=False)
        est = FrfEstimator(cfg)
        est.push(run.t, run.forces, run.accelerations)
        e = est.estimate()
        assert e is not None
        return wt.update(e, kmh(vk))

    results: dict[float, np.ndarray] = {}
    print(f"{n_seeds} seeds x 60 s, 20 dB, 4-DOF model (truth {fn[0]:.3f} / {fn[1]:.3f} Hz)")
    print("speed     mode_1: bias  scatter  sigma   fit    | mode_2: bias  scatter  sigma   fit")
    for vk in speeds:
        rows = []
        fits = []
        for s in range(n_seeds):
            ests = estimate(vk, 10_000 * int(vk) + s)
            rows.append([[e.frequency_hz, e.sigma_hz] for e in ests])
            fits.append([getattr(e, "resolved", False) for e in ests])
        a = np.array(rows)
        results[vk] = a
        cells = []
        for k in range(2):
            err = a[:, k, 0] - fn[k]
            fit = "pair" if fits[0][k] else "broad"
            cells.append(
                f"{np.nanmean(err):+7.4f} {np.nanstd(err, ddof=1):7.4f} "
                f"{np.nanmean(a[:, k, 1]):7.4f} {fit:>6}"
            )
        fails = int(np.isnan(a[:, :, 0]).sum())
        print(f"{vk:5.0f} km/h  " + "   | ".join(cells) + (f"  ({fails} failed)" if fails else ""))
    # Cross-speed verdicts: every healthy seed at each speed against a commissioning run (seed
    # 999) at each other speed.
    flagged = checked = 0
    for vc in speeds:
        com = estimate(vc, 999)
        base = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in com}
        for vk in speeds:
            if vk == vc:
                continue
            for row in results[vk]:
                det = ShiftDetector(base)
                for name, (f, sig) in zip(("mode_1", "mode_2"), row, strict=True):
                    v = det.update(_mode(name, f, sig))
                    checked += 1
                    flagged += v.level > 0
    print(f"healthy seeds vs commissioning at another speed: {flagged} WARN/ERROR of {checked}")
    # A 1 % drop of mode_1 at each speed against the commissioning run at the first speed.
    com = estimate(speeds[0], 999)
    base = {e.name: Baseline(e.frequency_hz, e.sigma_hz, "report") for e in com}
    levels = []
    for vk in speeds:
        e = estimate(vk, 77, {1: 0.99})[0]
        levels.append(ShiftDetector(base).update(e).level)
    print(
        f"1 % drop of mode_1 at {', '.join(f'{v:g}' for v in speeds)} km/h against "
        f"commissioning at {speeds[0]:g} km/h: levels {levels} (2 = ERROR)"
    )


def _mode(name: str, f: float, sig: float):
    from wheelset_monitor.monitor.tracker import ModeEstimate

    nan = float("nan")
    return ModeEstimate(name, f, sig, 0.02, nan, 0.99, "mimo", (nan, nan), 40, 1.0, 60.0, 0.0,
                        bool(np.isfinite(f)))  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ross", action="store_true", help="compare with ROSS")
    ap.add_argument("--monte-carlo", type=int, default=0, metavar="N", help="seeds per speed")
    ap.add_argument("--speeds", default="20,40,80,120,160", help="km/h for --monte-carlo")
    args = ap.parse_args()
    if not args.ross and not args.monte_carlo:
        args.ross = True
    if args.ross:
        part_ross()
    if args.monte_carlo:
        part_monte_carlo(args.monte_carlo, [float(v) for v in args.speeds.split(",")])


if __name__ == "__main__":
    main()
