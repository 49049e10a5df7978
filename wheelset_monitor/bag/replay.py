"""``wheelset-monitor replay BAG -o DIR``: the deflection and FRF pipelines on a recorded bag.

The bag is streamed message by message (bounded memory however long it is) through the same
core objects as the live nodes: `DeflectionPipeline` (the
deflection node) and `FrfMonitorPipeline` (the FRF monitor
node), built from the same parameters (``--params FILE`` with the nodes' sections, ``--set
KEY=VALUE``) and fed the same samples in the same order, so the numbers are the nodes' numbers.

Outputs in ``DIR``:

- ``report.json`` (docs/interface.md): status, the modes (frequency, sigma, damping, baseline,
  shift, status), the elastic deflection's rms and peak at the wheels and the gear, the input
  (duration, samples, rejected).
- ``bag``: the derived topics, in the input's storage format (``--storage`` to change):
  ``<ns>/deflection/batch`` (batch input) or ``<ns>/deflection/wheels`` and ``.../bending``
  (per-sample input), ``<ns>/deflection/profile``, ``/diagnostics`` (one array per fit, stamped
  with data time) and ``<ns>/frf_monitor/frf`` (the final FRF estimate).
- ``frf.png``, ``modes.png``, ``deflection.png``: plots (see :mod:`.replay_plots`).

Bad input: a missing or broken bag, missing topics, wrong types end in :class:`BagError`
(one ``error:`` line, exit 1). Malformed messages, non-finite values, duplicate or backward
stamps are rejected, counted (``input.rejected`` and the inputs status) and skipped, as the
nodes do: the result covers the good data (a documented partial result).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.params import (
    ModelParams,
    WheelsetParams,
    apply_overrides,
    default_parameters,
    load_parameter_file,
    split_sections,
)
from ..errors import BagError, ParameterError, WheelsetMonitorError
from .io import (
    STORAGES,
    BagReader,
    BagWriter,
    InputTopics,
    SignalBlock,
    iter_signal_blocks,
    msg_type,
    parse_topic_overrides,
    select_inputs,
)

__all__ = [
    "ReplayOptions",
    "ReplayResult",
    "add_arguments",
    "replay",
    "run",
]

#: Node names whose YAML sections apply (as ``load_parameter_file(path, node_name)`` does).
DEFLECTION_NODE = "deflection"
FRF_NODE = "frf_monitor"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", metavar="BAG", help="bag directory or .db3/.mcap file")
    parser.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    parser.add_argument("--params", metavar="FILE", help="parameter YAML (default: 060EA)")
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a parameter"
    )
    parser.add_argument(
        "--baseline", metavar="REPORT.json", help="baselines from a commissioning report"
    )
    parser.add_argument("--storage", choices=STORAGES, help="of the output bag (input's)")
    parser.add_argument(
        "--topic",
        action="append",
        default=[],
        metavar="ROLE=NAME",
        help="input topic of a role: force_batch, accel_batch, force_left, force_right, "
        "accel_left, accel_right",
    )
    parser.add_argument("--namespace", metavar="NS", help="namespace of the input topics (auto)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    parser.add_argument("--progress", action="store_true", help="progress bar (also if a TTY)")
    parser.add_argument("--quiet", action="store_true", help="no summary on stdout")


@dataclass(frozen=True)
class ReplayOptions:
    """What :func:`replay` does. ``overrides``: ``KEY=VALUE`` items (both pipelines)."""

    params_file: str | None = None
    overrides: tuple[str, ...] = ()
    baseline: str | None = None
    storage: str | None = None
    topics: Mapping[str, str] = field(default_factory=dict)
    namespace: str | None = None
    plots: bool = True
    progress: bool = False


@dataclass
class ReplayResult:
    """What a replay produced: the report (dict), the files written, counters, timings [s]."""

    report: dict[str, Any]
    out_dir: Path
    bag: Path
    plots: list[Path]
    inputs: InputTopics
    timings: dict[str, float]
    messages: int


# --- parameters -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PipelineParams:
    """Validated parameters of both pipelines (from the YAML sections and the overrides)."""

    wheelset: WheelsetParams
    model: ModelParams
    deflection: Any  # DeflectionOptions
    deflection_values: Mapping[str, Any]
    frf_values: Mapping[str, Any]
    sample_rate_given: bool


def _flat(path: str | None, node: str, overrides: Sequence[str]) -> dict[str, Any]:
    flat = load_parameter_file(path, node) if path is not None else default_parameters(node)
    return apply_overrides(flat, list(overrides))


def node_values(specs: Sequence[Any], flat: Mapping[str, Any]) -> dict[str, Any]:
    """A node's own parameter values: spec defaults, then ``flat``, each validated."""
    out: dict[str, Any] = {}
    for spec in specs:
        v = flat.get(spec.name, spec.default)
        out[spec.name] = spec.validator(spec.name, v) if spec.validator else v
    return out


def pipeline_params(options: ReplayOptions) -> PipelineParams:
    """Parameters of both pipelines, validated as the nodes validate theirs."""
    from ..ros.common import ParameterSet
    from ..ros.deflection_node import PARAMETERS as DEFL_PARAMETERS
    from ..ros.deflection_node import options_from
    from ..ros.frf_monitor_node import PARAMETERS as FRF_PARAMETERS

    flat_d = _flat(options.params_file, DEFLECTION_NODE, options.overrides)
    flat_f = _flat(options.params_file, FRF_NODE, options.overrides)
    known = {s.name for s in DEFL_PARAMETERS} | {s.name for s in FRF_PARAMETERS}
    for text in options.overrides:
        key = text.split("=", 1)[0].strip()
        if not key.startswith(("wheelset.", "model.")) and key not in known:
            raise ParameterError(
                f"--set {text}: unknown parameter {key!r} (wheelset.*, model.* or a node "
                f"parameter: {sorted(known)})"
            )
    ws, mp = split_sections(flat_d)
    values = node_values(DEFL_PARAMETERS, flat_d)
    defl = options_from(ParameterSet(ws, mp, values))
    if options.baseline:
        flat_f["monitor.baseline_report"] = str(options.baseline)
    frf_values = node_values(FRF_PARAMETERS, flat_f)
    return PipelineParams(ws, mp, defl, values, frf_values, "sample_rate_hz" in flat_f)


def frf_parameter_set(params: PipelineParams, sample_rate_hz: float | None = None) -> Any:
    """The FRF node's validated ParameterSet (``sample_rate_hz`` replaces the parameter's)."""
    from ..ros.common import ParameterSet
    from ..ros.frf_monitor_node import _check

    values = dict(params.frf_values)
    if sample_rate_hz is not None:
        values["sample_rate_hz"] = float(sample_rate_hz)
    pset = ParameterSet(params.wheelset, params.model, values)
    _check(pset)
    return pset


# --- the run ----------------------------------------------------------------------------------


class _Envelope:
    """Min/max of a signal per time bucket: a plot of any length in bounded memory."""

    def __init__(self, t0: float, t1: float, width: int, columns: int) -> None:
        self.t0 = t0
        self.span = max(t1 - t0, 1e-9)
        self.width = width
        self.lo = np.full((width, columns), np.inf)
        self.hi = np.full((width, columns), -np.inf)

    def add(self, t: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        if t.size == 0:
            return
        k = np.clip(((t - self.t0) / self.span * self.width).astype(int), 0, self.width - 1)
        np.minimum.at(self.lo, k, v)
        np.maximum.at(self.hi, k, v)

    def series(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        ok = np.isfinite(self.lo[:, 0])
        t = self.t0 + (np.arange(self.width) + 0.5) / self.width * self.span
        return t[ok], self.lo[ok], self.hi[ok]


class _Stats:
    """Running rms and peak of the bending deflection at the three stations."""

    def __init__(self) -> None:
        self.n = 0
        self.sum2 = np.zeros(3)
        self.peak = np.zeros(3)

    def add(self, v: NDArray[np.float64]) -> None:
        if v.size:
            self.n += v.shape[0]
            self.sum2 += np.sum(v * v, axis=0)
            self.peak = np.maximum(self.peak, np.max(np.abs(v), axis=0))

    def as_dict(self) -> dict[str, dict[str, float | None]]:
        from ..deflection import STATIONS

        out: dict[str, dict[str, float | None]] = {}
        for i, name in enumerate(STATIONS):
            rms = math.sqrt(self.sum2[i] / self.n) if self.n else None
            out[name] = {"rms_m": rms, "peak_m": float(self.peak[i]) if self.n else None}
        return out


class _FrfInputs:
    """Pairs forces and accelerations into the FRF pipeline's rows exactly as the FRF node does
    (:class:`~wheelset_monitor.ros.frf_monitor_node.FrfMonitorNode`): one
    :class:`SampleAligner` over the four channels; a batch pushes its left, then its right
    column, and rows go to the pipeline as soon as they are complete."""

    def __init__(self, pipeline: Any, tolerance_s: float, horizon_s: float) -> None:
        from ..ros.frf_monitor_node import CHANNELS
        from ..signals.timebase import SampleAligner

        self.pipeline = pipeline
        self.aligner = SampleAligner(list(CHANNELS), tolerance_s, horizon_s)
        self.health = self.aligner.health

    def push(self, channel: str, t: NDArray[np.float64], v: NDArray[np.float64]) -> int:
        rows = self.aligner.push(channel, t, v)
        if len(rows) == 0:
            return 0
        return int(self.pipeline.push(rows.t, rows.values[:, 0:2], rows.values[:, 2:4]))


class _Replay:
    """One replay: pipelines, output bag, accumulators (see :func:`replay`)."""

    def __init__(
        self,
        params: PipelineParams,
        inputs: InputTopics,
        writer: BagWriter,
        t0: float,
        t1: float,
        sample_rate_hz: float | None,
    ) -> None:
        from ..deflection import DeflectionPipeline, batch_labels
        from ..monitor.pipeline import FrfMonitorPipeline
        from ..ros.frf_monitor_node import _tolerance, monitor_params

        self.params = params
        self.inputs = inputs
        self.writer = writer
        self.deflection = DeflectionPipeline(params.wheelset, params.model, params.deflection)
        pset = frf_parameter_set(params, sample_rate_hz)
        self.frf_params = monitor_params(pset)
        self.frf = FrfMonitorPipeline(self.frf_params)
        self.frf_inputs = _FrfInputs(self.frf, _tolerance(pset), float(pset["align_horizon_s"]))
        self.labels = ",".join(batch_labels())
        ns = inputs.namespace.rstrip("/")
        self.topic_batch = f"{ns}/deflection/batch"
        self.topic_wheels = f"{ns}/deflection/wheels"
        self.topic_bending = f"{ns}/deflection/bending"
        self.topic_profile = f"{ns}/deflection/profile"
        self.topic_frf = f"{ns}/frf/estimate"
        self.node_name = f"{ns}/{FRF_NODE}"
        self.rejected_messages = 0
        self.messages = 0
        self.env = _Envelope(t0, t1, 2000, 6)
        self.stats = _Stats()
        self.tracks: list[tuple[float, list[tuple[float, float, float, int]]]] = []
        self.t_first = math.inf
        self.t_last = -math.inf
        self.force_counts = {"left": 0, "right": 0}
        self._buf: dict[tuple[str, str], list[SignalBlock]] = {}
        self._buffered = 0
        self._profile_names = [f"x={x:.4f}" for x in self.deflection.profile_x]
        self._last_fits = 0
        t = msg_type
        self.JointState = t("sensor_msgs/msg/JointState")
        self.Header = t("std_msgs/msg/Header")
        self.Time = t("builtin_interfaces/msg/Time")
        self.Array = t("std_msgs/msg/Float64MultiArray")
        self.Layout = t("std_msgs/msg/MultiArrayLayout")
        self.Dim = t("std_msgs/msg/MultiArrayDimension")

    # --- input ------------------------------------------------------------------------------
    #: Per-sample messages are gathered per channel and pushed in blocks of this many messages
    #: (the aligners pair by stamp and the integrator is block-invariant, so the numbers are
    #: those of pushing message by message, as the nodes do; see the tests).
    CHUNK = 512

    def feed(self, blk: SignalBlock | str) -> None:
        self.messages += 1
        if isinstance(blk, str):
            self.rejected_messages += 1
            return
        if blk.side != "both":
            self._buf.setdefault((blk.signal, blk.side), []).append(blk)
            self._buffered += 1
            if self._buffered >= self.CHUNK:
                self.flush()
            return
        self.flush()
        if blk.signal == "force":
            out = self.deflection.process(blk.t, blk.values[:, 0], blk.values[:, 1])
            self._deflection_batch(out)
            fits = self.frf_inputs.push("force_left", blk.t, blk.values[:, 0])
            fits += self.frf_inputs.push("force_right", blk.t, blk.values[:, 1])
            self._count("left", blk.t)
            self._count("right", blk.t)
        else:
            fits = self.frf_inputs.push("accel_left", blk.t, blk.values[:, 0])
            fits += self.frf_inputs.push("accel_right", blk.t, blk.values[:, 1])
        if fits:
            self._on_fit()

    def flush(self) -> None:
        """Push the gathered per-sample messages: forces (left, right), then accelerations."""
        if not self._buffered:
            return
        buf, self._buf, self._buffered = self._buf, {}, 0
        fits = 0
        for signal, side in (
            ("force", "left"),
            ("force", "right"),
            ("accel", "left"),
            ("accel", "right"),
        ):
            blks = buf.get((signal, side))
            if not blks:
                continue
            t = np.concatenate([b.t for b in blks])
            v = np.concatenate([b.values[:, 0] for b in blks])
            if signal == "force":
                self._deflection_samples(self.deflection.push(side, t, v))
                self._count(side, t)
            fits += self.frf_inputs.push(f"{signal}_{side}", t, v)
        if fits:
            self._on_fit()

    def _count(self, side: str, t: NDArray[np.float64]) -> None:
        self.force_counts[side] += t.size
        if t.size:
            self.t_first = min(self.t_first, float(t.min()))
            self.t_last = max(self.t_last, float(t.max()))

    @property
    def force_samples(self) -> int:
        """Force samples received (per wheel; the larger count of the two)."""
        return max(self.force_counts.values())

    # --- outputs ----------------------------------------------------------------------------
    def _stamp(self, t: float) -> tuple[Any, int]:
        from ..signals.messages import seconds_to_stamp_parts

        sec, nsec = seconds_to_stamp_parts(t)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=""), (
            sec * 1_000_000_000 + nsec
        )

    def _account(self, out: Any) -> None:
        self.env.add(out.t, np.hstack([out.bending_position, out.position]))
        self.stats.add(out.bending_position)

    def _deflection_batch(self, out: Any) -> None:
        from ..signals.messages import fill_batch_layout

        if len(out) == 0:
            return
        self._account(out)
        _header, log = self._stamp(float(out.t[-1]))
        msg = self.Array(layout=self.Layout(dim=[], data_offset=0), data=np.empty(0))
        fill_batch_layout(msg, len(out), self.labels, self.Dim)
        msg.data = np.ascontiguousarray(out.columns()).reshape(-1)
        self.writer.write(self.topic_batch, log, msg)
        self._profile(out)

    def _deflection_samples(self, out: Any) -> None:
        from ..deflection import STATIONS

        if len(out) == 0:
            return
        self._account(out)
        cols = np.ascontiguousarray(out.columns())
        names = list(STATIONS)
        for row in cols:
            header, log = self._stamp(float(row[0]))
            w = self.JointState(
                header=header, name=names, position=row[1:4], velocity=row[4:7], effort=row[7:10]
            )
            b = self.JointState(
                header=header,
                name=names,
                position=row[10:13],
                velocity=row[13:16],
                effort=row[16:19],
            )
            self.writer.write(self.topic_wheels, log, w)
            self.writer.write(self.topic_bending, log, b)
        self._profile(out)

    def _profile(self, out: Any) -> None:
        prof = out.profile
        for i in range(len(prof)):
            header, log = self._stamp(float(prof.t[i]))
            msg = self.JointState(
                header=header,
                name=self._profile_names,
                position=np.ascontiguousarray(prof.position[i]),
                velocity=np.ascontiguousarray(prof.velocity[i]),
                effort=np.ascontiguousarray(prof.effort[i]),
            )
            self.writer.write(self.topic_profile, log, msg)

    def _on_fit(self) -> None:
        est = self.frf.estimates
        if not est:
            return
        t = float(est[0].t)
        levels = {v.name: v.level for v in self.frf.verdicts}
        self.tracks.append(
            (
                t,
                [
                    (e.frequency_hz, e.sigma_hz, e.damping_ratio, levels.get(e.name, 0))
                    for e in est
                ],
            )
        )
        self.writer.write("/diagnostics", self._stamp(t)[1], self._diagnostics(t))

    def _diagnostics(self, t: float) -> Any:
        Status = msg_type("diagnostic_msgs/msg/DiagnosticStatus")
        KeyValue = msg_type("diagnostic_msgs/msg/KeyValue")
        Array = msg_type("diagnostic_msgs/msg/DiagnosticArray")
        hw = self.params.wheelset.id
        status = []
        for s in self.frf.mode_statuses():
            status.append(
                Status(
                    level=int(s["level"]),
                    name=f"{self.node_name}: {s['name']}",
                    message=str(s["message"]),
                    hardware_id=hw,
                    values=[KeyValue(key=k, value=v) for k, v in s["values"].items()],
                )
            )
        inputs = {**self.frf.input_values(), "rejected_messages": str(self.rejected_messages)}
        status.append(
            Status(
                level=0,
                name=f"{self.node_name}: inputs",
                message="replay",
                hardware_id=hw,
                values=[KeyValue(key=k, value=v) for k, v in inputs.items()],
            )
        )
        header, _ = self._stamp(t)
        return Array(header=header, status=status)

    def write_frf(self) -> None:
        """The final FRF estimate on ``<ns>/frf/estimate``, columns as the FRF node's."""
        from ..ros.frf_monitor_node import FRF_LABELS
        from ..signals.messages import fill_batch_layout

        est = self.frf.frf()
        if est is None:
            return
        cols = [est.freqs_hz]
        for i in range(2):
            for j in range(2):
                h = est.h1[:, i, j]
                coh = np.where(est.identifiable, est.coherence[:, i, j], math.nan)
                cols += [np.abs(h), np.angle(h), coh]
        for i in range(2):
            h = est.h_sym[:, i]
            cols += [np.abs(h), np.angle(h), est.coherence_sym[:, i]]
        data = np.stack(cols, axis=1)
        msg = self.Array(layout=self.Layout(dim=[], data_offset=0), data=np.empty(0))
        fill_batch_layout(msg, data.shape[0], FRF_LABELS, self.Dim)
        msg.data = np.ascontiguousarray(data).reshape(-1)
        _, log = self._stamp(max(float(est.t_end), 0.0))
        self.writer.write(self.topic_frf, log, msg)

    # --- report -----------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        modes = self.frf.report_modes()
        if not self.frf.estimates:
            status = "STALE"
        else:
            status = ["OK", "WARN", "ERROR"][min(2, self.frf.level)]
        detail = {
            "deflection": int(self.deflection.rejected_total),
            "frf_alignment": int(self.frf_inputs.health.rejected_total),
            "frf_rows": int(sum(self.frf.rejected.values())),
            "messages": int(self.rejected_messages),
        }
        rejected = sum(detail.values())
        dt = 1.0 / self.frf_params.frf.sample_rate_hz
        duration = self.t_last - self.t_first + dt if self.force_samples else 0.0
        return {
            "status": status,
            "wheelset": {"id": self.params.wheelset.id},
            "modes": modes,
            "deflection": self.stats.as_dict(),
            "input": {
                "duration_s": duration,
                "samples": int(self.force_samples),
                "rejected": int(rejected),
                "rejected_messages": int(self.rejected_messages),
                "rejected_by": detail,
                "frf_rows": int(self.frf.samples),
                "topics": dict(self.inputs.names),
                "format": {"force": self.inputs.force, "accel": self.inputs.accel},
            },
        }


def _round_rate(fs: float) -> float:
    """A rate from stamp differences, to 6 significant digits (2000.0, not 1999.99999998)."""
    return float(f"{fs:.6g}")


def _sample_rate(reader: BagReader, inputs: InputTopics) -> float:
    """Sample rate [Hz] of the force input, from the first messages."""
    stamps: list[float] = []
    for blk in iter_signal_blocks(reader, inputs):
        if isinstance(blk, str) or blk.signal != "force":
            continue
        if blk.side == "both" and blk.t.size >= 2:
            return _round_rate(float(1.0 / np.median(np.diff(blk.t))))
        if blk.side in ("left", "both"):
            stamps.extend(blk.t.tolist())
        if len(stamps) >= 16:
            return _round_rate(float(1.0 / np.median(np.diff(stamps))))
    raise BagError(f"bag {reader.path}: not enough force samples to tell the sample rate")


class _Progress:
    """A one-line progress bar on stderr (bag log time), no dependency."""

    def __init__(self, enabled: bool, t0_ns: int, t1_ns: int) -> None:
        self.enabled = enabled
        self.t0, self.span = t0_ns, max(1, t1_ns - t0_ns)
        self.last = 0.0
        self.start = time.monotonic()

    def update(self, t_ns: int) -> None:
        now = time.monotonic()
        if not self.enabled or (now - self.last < 0.2 and self.last > 0.0):
            return
        self.last = now
        frac = min(1.0, max(0.0, (t_ns - self.t0) / self.span))
        bar = "#" * int(frac * 30)
        rate = (t_ns - self.t0) * 1e-9 / max(now - self.start, 1e-9)
        sys.stderr.write(f"\rreplay [{bar:<30}] {100 * frac:5.1f} %  {rate:6.1f} x real time")
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            self.last = 0.0
            self.update(self.t0 + self.span)
            sys.stderr.write("\n")
            sys.stderr.flush()


def replay(bag: str | Path, out_dir: str | Path, options: ReplayOptions) -> ReplayResult:
    """Replay ``bag`` into ``out_dir`` (see the module docstring)."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    params = pipeline_params(options)
    frf_parameter_set(params)  # bad FRF parameters fail before the bag is opened
    timings: dict[str, float] = {}
    with BagReader(bag) as reader:
        inputs = select_inputs(bag, reader.topics, options.namespace, options.topics)
        fs = None if params.sample_rate_given else _sample_rate(reader, inputs)
        storage = options.storage or reader.storage
        if out.exists() and not out.is_dir():
            raise BagError(f"output {out}: exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
        bag_out = out / "bag"
        if bag_out.exists():
            raise BagError(f"output bag {bag_out}: exists already (not overwriting)")
        t0, t1 = reader.start_ns * 1e-9, reader.end_ns * 1e-9
        progress = _Progress(options.progress, reader.start_ns, reader.end_ns)
        with BagWriter(bag_out, storage) as writer:
            run = _Replay(params, inputs, writer, t0, t1, fs)
            for blk in iter_signal_blocks(reader, inputs):
                run.feed(blk)
                if not isinstance(blk, str):
                    progress.update(blk.log_ns)
            run.flush()
            progress.done()
            run.write_frf()
    timings["replay_s"] = time.perf_counter() - t_start
    report = run.report()
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    plots: list[Path] = []
    if options.plots:
        from .plots import plot_all

        t_plot = time.perf_counter()
        plots = plot_all(run, out)
        timings["plots_s"] = time.perf_counter() - t_plot
    return ReplayResult(report, out, bag_out, plots, inputs, timings, run.messages)


def format_summary(result: ReplayResult) -> str:
    """A few lines for a person: status, modes, deflection, input."""
    r = result.report
    lines = [f"status {r['status']}"]
    for m in r["modes"]:
        f = m["frequency_hz"]
        if f is None:
            lines.append(f"  {m['name']}: no estimate ({m['status']})")
            continue
        lines.append(
            f"  {m['name']}: {f:9.4f} Hz +- {m['sigma_hz']:.4f}  baseline {m['baseline_hz']:.4f}"
            f" ({m['baseline_source']})  shift {m['shift_hz']:+.4f} Hz "
            f"({m['shift_percent']:+.3f} %)  {m['status']}"
        )
    for name, d in r["deflection"].items():
        if d["rms_m"] is not None:
            lines.append(
                f"  bending {name:12s} rms {d['rms_m'] * 1e6:8.3f} um  peak "
                f"{d['peak_m'] * 1e6:8.3f} um"
            )
    i = r["input"]
    lines.append(
        f"  input {i['duration_s']:.3f} s, {i['samples']} samples, {i['rejected']} rejected"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    options = ReplayOptions(
        params_file=args.params,
        overrides=tuple(args.set),
        baseline=args.baseline,
        storage=args.storage,
        topics=parse_topic_overrides(args.topic),
        namespace=args.namespace,
        plots=not args.no_plots,
        progress=bool(args.progress or sys.stderr.isatty()),
    )
    try:
        result = replay(args.bag, args.output, options)
    except WheelsetMonitorError:
        raise
    except OSError as err:
        raise BagError(f"replay of {args.bag}: {err}") from err
    if not args.quiet:
        print(format_summary(result))
        print(f"wrote {result.out_dir / 'report.json'}, {result.bag}, {len(result.plots)} plots")
    return 0
