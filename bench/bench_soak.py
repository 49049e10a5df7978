"""Soak: long 2 kHz input with faults injected through both pipelines (issue 9, item 7).

In-process (the pipelines the nodes and the replay run, not over DDS): a 60 s simulated run of
the 060EA wheelset is repeated on a continuous time base for ``--duration`` seconds (600 by
default = 1.2 million samples per channel) and pushed per channel in blocks of 1000 samples, as
batch topics arrive. Every 10 s of data one of each fault is injected: a NaN force, an Inf
acceleration, an acceleration of 1e160, a flipped exponent bit in a force, a stray stamp 50 s
ahead, a stale stamp 20 s back, and a burst of 20 extra force samples 1-10 us apart.

Printed: RSS at start and end, wall time, rejected counts by reason (deflection and FRF
monitor), whether every deflection output stayed finite, the statuses seen (each FRF status
checked every 1 s of data: a mode at OK must have had a verdict and a finite frequency), and
the final mode estimates. ``python bench/bench_soak.py [--duration S]``.
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np

from wheelset_monitor.deflection.params import build_deflection, deflection_settings
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.simulate import SimulationSpec, simulate
from wheelset_monitor.monitor.params import build_frf_monitor, monitor_settings
from wheelset_monitor.status import LEVEL_NAMES, OK


def rss_mib() -> float:
    with open("/proc/self/status", encoding="ascii") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def flip_exponent(x: float) -> float:
    return float(np.array([x]).view(np.uint64).__xor__(np.uint64(1 << 61)).view(np.float64)[0])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=600.0, help="seconds of data (600)")
    ap.add_argument("--block", type=int, default=1000)
    args = ap.parse_args()

    from wheelset_monitor.config.params import WheelsetParams

    model = build_model(WheelsetParams())
    base = simulate(model, SimulationSpec(duration_s=60.0, seed=11, start_time_s=0.0))
    fs = 2000.0
    dt = 1.0 / fs
    defl = build_deflection(deflection_settings({}))
    mon = build_frf_monitor(monitor_settings({}))
    rss0 = rss_mib()
    t_wall = time.perf_counter()
    injected: collections.Counter[str] = collections.Counter()
    seen: collections.Counter[str] = collections.Counter()
    dishonest: list[str] = []
    nonfinite_out = 0
    out_rows = 0
    n_total = int(args.duration * fs)
    next_status = 1.0
    for i0 in range(0, n_total, args.block):
        n = min(args.block, n_total - i0)
        k = (np.arange(i0, i0 + n)) % base.t.size
        t = (np.arange(i0, i0 + n) + 100.0 * fs) * dt  # continuous, from 100 s
        f = base.forces[k].copy()
        a = base.accelerations[k].copy()
        tf = {"left": t.copy(), "right": t.copy()}
        ta = {"left": t.copy(), "right": t.copy()}
        block_no = i0 // args.block
        if block_no % 20 == 7 and n > 100:  # once per 10 s of data
            f[10, 0] = np.nan
            a[20, 1] = np.inf
            a[30, 0] = 1e160
            f[40, 1] = flip_exponent(f[40, 1])
            ta["left"][50] += 50.0  # stray ahead
            tf["left"][60] -= 20.0  # stale
            injected.update(["nan", "inf", "1e160", "flipped bit", "stray", "stale", "burst"])
        burst = block_no % 20 == 13 and n > 100
        for side, col in (("left", 0), ("right", 1)):
            tt, ff = tf[side], f[:, col]
            if burst:  # 20 extra samples 1-10 us after sample 70
                extra = tt[70] + np.cumsum(np.linspace(1e-6, 1e-5, 20))
                tt = np.concatenate([tt[:71], extra, tt[71:]])
                ff = np.concatenate([ff[:71], np.full(20, ff[70]), ff[71:]])
            blk = defl.push(side, tt, ff)
            if blk.t.size:
                out_rows += blk.t.size
                for arr in (blk.position, blk.velocity, blk.effort):
                    nonfinite_out += int(np.count_nonzero(~np.isfinite(arr)))
            mon.push(f"force_{side}", tt, ff)
            mon.push(f"accel_{side}", ta[side], a[:, col])
        mon.arrivals += 4
        if t[-1] - 100.0 >= next_status:
            next_status += 1.0
            for st in mon.statuses(float(t[-1])):
                values = dict(st.to_key_values())
                seen[f"{st.name} {LEVEL_NAMES[st.level]}"] += 1
                if st.name.startswith("mode") and st.level == OK:
                    had = st.name in mon.pipeline.detector.levels
                    if not had or values.get("frequency_hz", "nan") == "nan":
                        dishonest.append(f"{t[-1]:.1f} s {st.name}: OK {values}")
    wall = time.perf_counter() - t_wall
    rss1 = rss_mib()
    print(f"soak: {args.duration:g} s of 2 kHz data ({n_total} samples per channel), in-process")
    print(f"  wall {wall:.1f} s ({args.duration / wall:.1f}x real time), RSS {rss0:.1f} MiB at")
    print(f"  start, {rss1:.1f} MiB at the end ({rss1 - rss0:+.1f} MiB)")
    print(f"  faults injected: {dict(injected)}")
    kv = dict(defl.key_values())
    rej = {
        k: v
        for k, v in kv.items()
        if (v not in ("0", "0.000") and "rejected" in k)
        or (k.startswith("integrator.") and v != "0")
    }
    print(f"  deflection: {out_rows} output rows, {nonfinite_out} non-finite values; rejected")
    print(f"    total {defl.rejected_total}: {rej}")
    inputs = next(s for s in mon.statuses(float(t[-1])) if s.name == "inputs")
    ikv = {k: v for k, v in inputs.to_key_values() if v not in ("0", "0.0", "nan", "")}
    print(f"  frf monitor: rejected {mon.rejected_total}; inputs values {ikv}")
    print(f"  statuses seen (every 1 s of data): {dict(sorted(seen.items()))}")
    print(f"  OK without a verdict or with a NaN estimate: {len(dishonest)}")
    for line in dishonest[:5]:
        print("   ", line)
    for e in mon.pipeline.estimates:
        print(
            f"  {e.name}: {e.frequency_hz:.4f} Hz +- {e.sigma_hz:.4f} (model "
            f"{float(model.natural_frequencies_hz[int(e.name[-1]) - 1]):.4f})"
        )
    return 1 if dishonest or nonfinite_out else 0


if __name__ == "__main__":
    raise SystemExit(main())
