"""``wheelset-monitor synth -o BAG``: a synthetic bag of contact forces and wheel accelerations.

The signals come from `model.simulate.simulate` (exact periodic steady state of
the assumed-modes model, or of the finite-element reference with ``--fe N``), with a static load,
broadband dynamic forces, accelerometer noise at a given SNR, and optionally a resonance shift
(``--shift mode_1=-0.5%``: a frequency scale of that mode, shape kept) and/or a local loss of
bending stiffness (``--stiffness-loss X0:X1:FACTOR``, finite-element model only).

Topics and messages are those of ``docs/interface.md`` under ``--namespace`` (default none):
per-sample ``contact_force/left|right`` (WrenchStamped, ``wrench.force.z``) and
``acceleration/left|right`` (Imu, ``linear_acceleration.z``), or batches ``contact_force/batch``
and ``acceleration/batch`` (Float64MultiArray N x 3 ``t,left,right``). A per-sample message is
logged at its stamp, a batch at the stamp of its last sample. What was simulated (command,
parameters, the true natural frequencies) is stored in the bag's ``custom_data`` under
``wheelset_monitor.synth`` (JSON).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..config.params import (
    apply_overrides,
    default_parameters,
    load_parameter_file,
    split_sections,
)
from ..errors import ParameterError
from ..model.modal import WheelsetModel, build_model
from ..model.simulate import SimulatedRun, SimulationSpec, simulate
from ..signals.messages import batch_data, seconds_to_stamp_parts
from .io import BagWriter, msg_type
from .topics import ARRAY, IMU, ROLES, WRENCH

__all__ = [
    "SynthOptions",
    "build_synth_model",
    "parse_shift",
    "parse_stiffness_loss",
    "run",
    "write_run",
]


def parse_shift(items: Sequence[str], model: WheelsetModel) -> dict[int, float]:
    """``mode_N=-0.5%`` / ``mode_N=-0.45Hz`` items -> {N: frequency scale factor}."""
    freqs = model.natural_frequencies_hz
    out: dict[int, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip().lower()
        if not sep or not name.startswith("mode_") or not name[5:].isdigit():
            raise ParameterError(f"--shift {item!r}: expected mode_N=VALUE% or mode_N=VALUEHz")
        mode = int(name[5:])
        if not 1 <= mode <= freqs.size:
            raise ParameterError(
                f"--shift {item!r}: mode {mode} out of range (the model has {freqs.size} "
                "elastic modes)"
            )
        try:
            if value.endswith("%"):
                scale = 1.0 + float(value[:-1]) / 100.0
            elif value.endswith("hz"):
                scale = 1.0 + float(value[:-2]) / float(freqs[mode - 1])
            else:
                raise ValueError(value)
        except ValueError:
            raise ParameterError(
                f"--shift {item!r}: value {value!r} is not a number with % or Hz"
            ) from None
        if not (math.isfinite(scale) and scale > 0.0):
            raise ParameterError(f"--shift {item!r}: the shifted frequency must be > 0")
        out[mode] = scale
    return out


def parse_stiffness_loss(items: Sequence[str]) -> list[tuple[float, float, float]]:
    """``X0:X1:FACTOR`` items -> [(x0 [m], x1 [m], factor)]."""
    out = []
    for item in items:
        parts = item.split(":")
        try:
            x0, x1, factor = (float(p) for p in parts)
        except ValueError:
            raise ParameterError(
                f"--stiffness-loss {item!r}: expected X0:X1:FACTOR (numbers, m, m, -)"
            ) from None
        out.append((x0, x1, factor))
    return out


def _band(text: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in text.split(":"))
    except ValueError:
        raise ParameterError(f"--force-band {text!r}: expected LO:HI in Hz") from None
    return lo, hi


def _snr(text: str) -> float | None:
    if text.strip().lower() in ("none", "inf", "off"):
        return None
    try:
        return float(text)
    except ValueError:
        raise ParameterError(f"--snr {text!r}: expected a number in dB or 'none'") from None


def _colour(text: str) -> tuple[float, float]:
    try:
        vals = [float(v) for v in str(text).split(":")]
    except ValueError:
        raise ParameterError(f"--force-colour {text!r}: expected P or P_LEFT:P_RIGHT") from None
    if len(vals) == 1:
        vals = vals * 2
    if len(vals) != 2:
        raise ParameterError(f"--force-colour {text!r}: expected P or P_LEFT:P_RIGHT")
    return vals[0], vals[1]


def _orders(items: Sequence[str]) -> dict[int, float]:
    out: dict[int, float] = {}
    for item in items:
        k, sep, amp = item.partition("=")
        try:
            order, value = int(k), float(amp)
        except ValueError:
            raise ParameterError(
                f"--wheel-order {item!r}: expected K=AMPLITUDE (integer order, N)"
            ) from None
        if not sep or order < 1 or not (math.isfinite(value) and value >= 0.0):
            raise ParameterError(f"--wheel-order {item!r}: need an order >= 1 and AMPLITUDE >= 0")
        out[order] = value
    return out


def _profile(text: str | None) -> tuple[tuple[float, float], ...]:
    if not text:
        return ()
    out = []
    for part in text.split(","):
        t, sep, v = part.partition(":")
        try:
            out.append((float(t), float(v)))
        except ValueError:
            raise ParameterError(
                f"--speed-profile {text!r}: expected T:V,... (s from the start, m/s)"
            ) from None
        if not sep:
            raise ParameterError(f"--speed-profile {text!r}: expected T:V,...")
    return tuple(out)


def build_synth_model(args: argparse.Namespace) -> WheelsetModel:
    """The model of the parameters (file + overrides), assumed modes or FE (with losses)."""
    flat = load_parameter_file(args.params) if args.params else default_parameters()
    flat = apply_overrides(flat, list(args.set))
    ws, mp = split_sections(flat)
    if getattr(args, "temperature", None) is not None:  # E(T); E is given at 20 C
        from ..config.params import with_changes
        from ..model.simulate import youngs_modulus_at

        ws = with_changes(
            ws, youngs_modulus=youngs_modulus_at(ws.youngs_modulus, args.temperature)
        )
    losses = parse_stiffness_loss(args.stiffness_loss)
    if losses or args.fe is not None:
        from ..model.fe import FiniteElementModel

        return FiniteElementModel(
            ws, mp, elements=args.fe if args.fe is not None else 200, stiffness_loss=losses
        )
    return build_model(ws, mp)


@dataclass(frozen=True)
class SynthOptions:
    """How a run is written: ``format`` "batch"/"per-sample", ``batch_size`` [samples]."""

    format: str = "batch"
    batch_size: int = 200
    storage: str = "sqlite3"
    namespace: str = ""
    compress: bool = False
    forces: bool = True

    def __post_init__(self) -> None:
        if self.format not in ("batch", "per-sample"):
            raise ParameterError(f"--format: expected batch or per-sample, got {self.format!r}")
        if not 1 <= self.batch_size <= 1_000_000:
            raise ParameterError(f"--batch-size: expected 1..1000000, got {self.batch_size!r}")


def _topic(namespace: str, role: str) -> str:
    rel = ROLES[role][0]
    ns = namespace.strip("/")
    return f"/{ns}/{rel}" if ns else f"/{rel}"


def _ns(t: float) -> int:
    sec, nsec = seconds_to_stamp_parts(t)
    return sec * 1_000_000_000 + nsec


def write_run(
    path: str | Path, run: SimulatedRun, options: SynthOptions, custom: dict[str, Any]
) -> int:
    """Write ``run`` as a bag at ``path``; returns the number of messages written."""
    from ..signals.messages import fill_batch_layout

    with BagWriter(path, options.storage, compress=options.compress) as bag:
        bag.set_custom_data("wheelset_monitor.synth", json.dumps(custom))
        conditions = _Conditions(
            _ConditionWriter(bag, run, options.namespace, custom.get("temperature_c")),
            _TwistWriter(bag, run, options.namespace, custom.get("speed_mps")),
        )
        t, q, a = run.t, run.forces, run.accelerations
        n = t.size
        count = 0
        if options.format == "batch":
            Arr, Layout = msg_type(ARRAY), msg_type("std_msgs/msg/MultiArrayLayout")
            Dim = msg_type("std_msgs/msg/MultiArrayDimension")
            ft, at = (
                _topic(options.namespace, "force_batch"),
                _topic(options.namespace, "accel_batch"),
            )
            if options.forces:
                bag.add_topic(ft, ARRAY)
            bag.add_topic(at, ARRAY)
            for i0 in range(0, n, options.batch_size):
                sl = slice(i0, min(n, i0 + options.batch_size))
                log = _ns(float(t[sl][-1]))
                count += conditions.until(log)
                for topic, vals in ((ft, q), (at, a)) if options.forces else ((at, a),):
                    msg = Arr(layout=Layout(dim=[], data_offset=0), data=np.empty(0))
                    fill_batch_layout(msg, t[sl].size, "t,left,right", Dim)
                    msg.data = batch_data(t[sl], vals[sl, 0], vals[sl, 1])
                    bag.write(topic, log, msg)
                    count += 1
            return count + conditions.until(None)
        Wrench, Imu = msg_type(WRENCH), msg_type(IMU)
        Header, Time = msg_type("std_msgs/msg/Header"), msg_type("builtin_interfaces/msg/Time")
        Vec, Wr = msg_type("geometry_msgs/msg/Vector3"), msg_type("geometry_msgs/msg/Wrench")
        Quat = msg_type("geometry_msgs/msg/Quaternion")
        zero = Vec(x=0.0, y=0.0, z=0.0)
        cov = np.zeros(9)
        no_orientation = np.zeros(9)
        no_orientation[0] = -1.0  # REP 145: orientation not provided
        topics = {
            role: _topic(options.namespace, role)
            for role in ("force_left", "force_right", "accel_left", "accel_right")
        }
        if not options.forces:
            del topics["force_left"], topics["force_right"]
        for role, topic in topics.items():
            bag.add_topic(topic, WRENCH if role.startswith("force") else IMU)
        frames = {"left": "left_wheel", "right": "right_wheel"}
        for i in range(n):
            sec, nsec = seconds_to_stamp_parts(float(t[i]))
            log = sec * 1_000_000_000 + nsec
            count += conditions.until(log)
            for k, side in enumerate(("left", "right")):
                hdr = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id=frames[side])
                w = Wrench(
                    header=hdr,
                    wrench=Wr(force=Vec(x=0.0, y=0.0, z=float(q[i, k])), torque=zero),
                )
                if options.forces:
                    bag.write(topics[f"force_{side}"], log, w)
                    count += 1
                m = Imu(
                    header=hdr,
                    orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0),
                    orientation_covariance=no_orientation,
                    angular_velocity=zero,
                    angular_velocity_covariance=cov,
                    linear_acceleration=Vec(x=0.0, y=0.0, z=float(a[i, k])),
                    linear_acceleration_covariance=cov,
                )
                bag.write(topics[f"accel_{side}"], log, m)
                count += 1
        return count + conditions.until(None)


class _ConditionWriter:
    """The ``temperature`` topic (sensor_msgs/Temperature [deg C]) at 1 Hz over the run, written
    in log-time order between the data messages; nothing when ``temperature_c`` is None."""

    TYPE = "sensor_msgs/msg/Temperature"

    def __init__(self, bag: BagWriter, run: SimulatedRun, namespace: str, temperature_c: Any):
        self.bag = bag
        ns = namespace.strip("/")
        self.topic = f"/{ns}/temperature" if ns else "/temperature"
        self.value = None if temperature_c is None else float(temperature_c)
        t0 = float(run.t[0]) if run.t.size else 0.0
        n = math.floor(float(run.t[-1]) - t0) + 1 if self.value is not None else 0
        self.stamps = [t0 + k for k in range(n)]
        self.i = 0
        self.types = (msg_type(self.TYPE), msg_type("std_msgs/msg/Header"))
        self.time = msg_type("builtin_interfaces/msg/Time")
        if n:
            bag.add_topic(self.topic, self.TYPE)

    def until(self, log_ns: int | None) -> int:
        """Write the messages stamped at or before ``log_ns`` (all when None); their count."""
        (Msg, Header), Time = self.types, self.time
        start = self.i
        while self.i < len(self.stamps) and (log_ns is None or _ns(self.stamps[self.i]) <= log_ns):
            sec, nsec = seconds_to_stamp_parts(self.stamps[self.i])
            hdr = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="axle")
            self.bag.write(self.topic, _ns(self.stamps[self.i]), Msg(
                header=hdr, temperature=self.value, variance=0.0))  # fmt: skip
            self.i += 1
        return self.i - start


class _TwistWriter:
    """The ``vehicle/twist`` topic (geometry_msgs/TwistStamped, ``twist.linear.x`` = speed
    [m/s]) at :attr:`RATE_HZ` over the run, in log-time order; nothing when ``speed_mps`` is
    None."""

    TYPE = "geometry_msgs/msg/TwistStamped"
    RATE_HZ = 10.0

    def __init__(self, bag: BagWriter, run: SimulatedRun, namespace: str, speed_mps: Any):
        self.bag = bag
        ns = namespace.strip("/")
        self.topic = f"/{ns}/vehicle/twist" if ns else "/vehicle/twist"
        self.value = None if speed_mps is None else float(speed_mps)
        t0 = float(run.t[0]) if run.t.size else 0.0
        span = float(run.t[-1]) - t0 if run.t.size else 0.0
        given = self.value is not None or bool(run.spec.speed_profile)
        n = math.floor(span * self.RATE_HZ) + 1 if given else 0
        self.stamps = [t0 + k / self.RATE_HZ for k in range(n)]
        # With a speed profile, each message carries the profile's speed at its stamp.
        self.speeds = (
            run.spec.speed_at(np.array(self.stamps) - t0).tolist()
            if run.spec.speed_profile
            else [self.value] * n
        )
        self.i = 0
        if n:
            bag.add_topic(self.topic, self.TYPE)

    def until(self, log_ns: int | None) -> int:
        """Write the messages stamped at or before ``log_ns`` (all when None); their count."""
        Msg, Header = msg_type(self.TYPE), msg_type("std_msgs/msg/Header")
        Time, Twist = msg_type("builtin_interfaces/msg/Time"), msg_type("geometry_msgs/msg/Twist")
        Vec = msg_type("geometry_msgs/msg/Vector3")
        start = self.i
        while self.i < len(self.stamps) and (log_ns is None or _ns(self.stamps[self.i]) <= log_ns):
            sec, nsec = seconds_to_stamp_parts(self.stamps[self.i])
            hdr = Header(stamp=Time(sec=sec, nanosec=nsec), frame_id="base_link")
            v = float(self.speeds[self.i] or 0.0)
            tw = Twist(linear=Vec(x=v, y=0.0, z=0.0), angular=Vec(x=0.0, y=0.0, z=0.0))
            self.bag.write(self.topic, _ns(self.stamps[self.i]), Msg(header=hdr, twist=tw))
            self.i += 1
        return self.i - start


class _Conditions:
    """Several condition writers, each written up to the same log time."""

    def __init__(self, *writers: _ConditionWriter | _TwistWriter) -> None:
        self.writers = writers

    def until(self, log_ns: int | None) -> int:
        return sum(w.until(log_ns) for w in self.writers)


#: builtin_interfaces/Time.sec is an int32: stamps from 2^31 s on cannot be written.
STAMP_LIMIT_S = 2**31


def synthesise(args: argparse.Namespace) -> tuple[SimulatedRun, dict[str, Any]]:
    """Model + spec from the arguments, simulated; also the JSON record of what was done."""
    model = build_synth_model(args)
    start, duration = float(args.start_time), float(args.duration)
    if not (
        math.isfinite(start)
        and math.isfinite(duration)
        and start >= 0.0
        and start + max(duration, 0.0) < STAMP_LIMIT_S
    ):
        raise ParameterError(
            f"--start-time {args.start_time:.12g}: the run's stamps ({start:.12g} .. "
            f"{start + duration:.12g} s) must lie in 0 .. {STAMP_LIMIT_S - 1} s "
            "(a ROS stamp's seconds are a 32-bit integer)"
        )
    speed = getattr(args, "speed", None)
    if speed is not None and not (math.isfinite(speed) and speed >= 0.0):
        raise ParameterError(f"--speed: expected a vehicle speed >= 0 in m/s, got {speed}")
    spec = SimulationSpec(
        duration_s=args.duration,
        sample_rate_hz=args.rate,
        static_load_n=args.static_load,
        force_rms_n=args.force_rms,
        force_band_hz=_band(args.force_band),
        force_correlation=args.force_correlation,
        snr_db=_snr(args.snr),
        seed=args.seed,
        mode_scale=parse_shift(args.shift, model),
        start_time_s=args.start_time,
        speed_mps=getattr(args, "speed", None) or 0.0,
        force_colour=_colour(getattr(args, "force_colour", "0")),
        wheel_orders=_orders(getattr(args, "wheel_order", [])),
        speed_profile=_profile(getattr(args, "speed_profile", None)),
        wheel_radius_m=float(model.wheelset.wheel_radius),
    )
    if spec.wheel_orders and not (spec.speed_profile or spec.speed_mps > 0.0):
        raise ParameterError("--wheel-order: needs --speed V or --speed-profile T:V,...")
    run = simulate(model, spec)
    custom = {
        "argv": list(sys.argv[1:]),
        "model": type(model).__name__,
        "natural_frequencies_hz": [float(f) for f in run.natural_frequencies_hz[:4]],
        "damping_ratios": [float(z) for z in run.damping_ratios[:4]],
        "samples": int(run.t.size),
        "sample_rate_hz": spec.sample_rate_hz,
        "seed": spec.seed,
        "temperature_c": getattr(args, "temperature", None),
        "speed_mps": getattr(args, "speed", None),
        "whirl_hz": None if run.whirl_hz is None else run.whirl_hz[:4].round(6).tolist(),
        "force_colour": list(spec.force_colour),
        "wheel_orders": {str(k): v for k, v in spec.wheel_orders.items()},
        "speed_profile": [list(p) for p in spec.speed_profile],
        "wheel_radius_m": spec.wheel_radius_m,
        "forces": not getattr(args, "no_forces", False),
    }
    return run, custom


def run(args: argparse.Namespace) -> int:
    options = SynthOptions(
        format=args.format,
        batch_size=args.batch_size,
        storage=args.storage,
        namespace=args.namespace,
        compress=args.compress,
        forces=not getattr(args, "no_forces", False),
    )
    sim, custom = synthesise(args)
    count = write_run(args.output, sim, options, custom)
    freqs = ", ".join(f"{f:.3f}" for f in sim.natural_frequencies_hz[:2])
    if sim.whirl_hz is not None:
        freqs += " at rest; at speed " + ", ".join(f"{b:.3f}/{f:.3f}" for b, f in sim.whirl_hz[:2])
    print(
        f"wrote {args.output}: {count} messages, {sim.t.size} samples at {args.rate:g} Hz "
        f"({options.format}, {options.storage}); elastic modes {freqs} Hz",
        file=sys.stderr,
    )
    return 0
