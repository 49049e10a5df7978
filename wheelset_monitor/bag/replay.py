"""The replay engine: the deflection and FRF pipelines on a recorded bag (no ROS needed).

:func:`replay_bag` is the stable entry point (``wheelset-monitor replay``, :mod:`..cli.replay`,
and the fleet call it). The bag is streamed (bounded memory however long it is; clean batch
messages in runs of up to 1 s, see :attr:`_Replay.RUN_SPAN_S`) through the same core objects
as the live nodes, built by the same functions from the same validated parameters
(:func:`~wheelset_monitor.deflection.params.build_deflection`,
:func:`~wheelset_monitor.monitor.params.build_frf_monitor`; ``--params FILE`` with the
nodes' sections, ``--set KEY=VALUE``) and fed the same samples in the same order, so the
numbers are the nodes' numbers (but for one rule: an output-only run is averaged over the
whole record, ``oma.record_average``; docs/output-only.md); the /diagnostics statuses are the
nodes' status objects at data time. Options and parameters: :mod:`.replay_params`; the plots'
envelopes: :mod:`.envelope`.

Outputs in ``DIR`` (report.json, the output bag, the plots and with a baseline the diagnosis):
docs/interface.md and docs/bags.md.

Bad input: a missing or broken bag, missing topics, wrong types end in :class:`BagError`
(one ``error:`` line, exit 1). Malformed messages, non-finite values, duplicate or backward
stamps are rejected, counted (``input.rejected`` and the inputs status) and skipped, as the
nodes do: the result covers the good data (a documented partial result).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..deflection import STATIONS, batch_labels
from ..deflection.params import build_deflection
from ..deflection.status import joint_state_rows
from ..diagnosis.report import attach_diagnosis
from ..errors import BagError
from ..monitor.params import build_frf_monitor
from ..monitor.status import FRF_LABELS
from ..status import LEVEL_NAMES, STALE
from .conditions import REPLAY_LEAD_S, ConditionSamples, read_conditions
from .envelope import Envelope, RunningStats
from .explain import explain_report
from .io import (
    BagReader,
    BagWriter,
    SignalBlock,
    iter_signal_blocks,
    sample_rate,
    write_text_atomic,
)
from .messages import ARRAY, JOINT_STATE, BagMessages
from .progress import Progress
from .replay_params import (
    FRF_NODE,
    PipelineParams,
    ReplayOptions,
    frf_parameter_set,
    pipeline_params,
)
from .topics import InputTopics, select_inputs

__all__ = [
    "PipelineParams",
    "ReplayOptions",
    "ReplayResult",
    "frf_parameter_set",
    "pipeline_params",
    "replay",
    "replay_bag",
]


@dataclass
class ReplayResult:
    """What a replay produced: the report (report.json's dict), the files written (None/[]
    when nothing was written), the inputs, timings [s], messages read, the data time of the
    first force sample [s] (None without one)."""

    report: dict[str, Any]
    out_dir: Path | None
    bag: Path | None
    plots: list[Path]
    inputs: InputTopics
    timings: dict[str, float]
    messages: int
    data_start_s: float | None = None


class _Replay:
    """One replay: pipelines, output bag, accumulators (see :func:`replay`)."""

    def __init__(
        self,
        params: PipelineParams,
        inputs: InputTopics,
        writer: BagWriter | None,
        t0: float,
        t1: float,
        sample_rate_hz: float | None,
    ) -> None:
        self.params = params
        self.inputs = inputs
        self.writer = writer
        self.deflection = build_deflection(params.deflection)
        self.frf_settings = frf_parameter_set(params, sample_rate_hz)
        self.frf_params = self.frf_settings.pipeline
        self.monitor = build_frf_monitor(self.frf_settings, recorded=True)
        self.frf = self.monitor.pipeline  # the FRF pipeline (plots and report)
        self.frf_inputs = self.monitor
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
        self.env = Envelope(t0, t1, 2000, 6)
        self.stats = RunningStats()
        # per fit: (t, [(f, sigma, zeta, level, had a verdict) per mode])
        self.tracks: list[tuple[float, list[tuple[float, float, float, int, bool]]]] = []
        self.t_first = math.inf
        self.t_last = -math.inf
        self.force_counts = {"left": 0, "right": 0}
        self._buf: dict[tuple[str, str], list[SignalBlock]] = {}
        self._buffered = 0
        self._profile_names = [f"x={x:.4f}" for x in self.deflection.profile_x]
        self.msgs = BagMessages()
        #: The temperature and vehicle/twist topics (read before the data; issue 12).
        self.conditions = ConditionSamples()
        #: The run of batch messages being gathered (RUN_SPAN_S).
        self._runs: list[SignalBlock] = []
        self._last_t: dict[str, float] = {}
        self._dt = 1.0 / self.frf_params.frf.sample_rate_hz
        #: Data time a run spans at most: RUN_SPAN_S, and half the pairing horizon (the forces
        #: of a run wait in the aligner for its accelerations).
        self._run_span = min(self.RUN_SPAN_S, 0.5 * self.frf_settings.align_horizon_s)
        #: Pipeline calls for batch messages and the messages they took (report "processing").
        self.batch_calls = 0
        self.batch_messages = 0

    # --- input ------------------------------------------------------------------------------
    #: Per-sample messages are gathered per channel and pushed in blocks of this many messages
    #: (the aligners pair by stamp and the integrator is block-invariant, so the numbers are
    #: those of pushing message by message, as the nodes do; see the tests).
    CHUNK = 512

    #: Clean batch messages are gathered into runs of up to this much data time [s] (and
    #: never across the completion of an FRF segment, where the monitor fits): one pipeline
    #: call per run instead of per message. Both pipelines give the numbers of pushing message
    #: by message, bit for bit (the integrator's filters carry their state sample by sample,
    #: the aligner pairs by stamp, the estimator's segments do not depend on the blocks), and
    #: every fit still happens in the push of the message that completes its segment, after
    #: all the messages before it: the statuses written with it are those of the nodes.
    RUN_SPAN_S = 1.0

    def feed(self, blk: SignalBlock | str) -> None:
        """One message of the bag (a ``str``: a message that did not parse, counted)."""
        self.messages += 1
        self.monitor.arrivals += 1
        if isinstance(blk, str):
            self.flush()
            self.rejected_messages += 1
            self.monitor.count_malformed("bag_messages")
            return
        if blk.side != "both":
            self.flush_runs()
            self._buf.setdefault((blk.signal, blk.side), []).append(blk)
            self._buffered += 1
            if self._buffered >= self.CHUNK:
                self.flush()
            return
        self.flush_samples()
        if not self._gather(blk):
            self.flush_runs()
            self._push_batches([blk])
            return
        self._runs.append(blk)
        span = float(blk.t[-1]) - float(self._runs[0].t[0])
        if self._segment_due() or span >= self._run_span:
            self.flush_runs()

    def _segment_due(self) -> bool:
        """Whether the run, pushed now, would give the FRF pipeline the rows that complete its
        next segment (or nearly: two rows early is safe). The run then ends here, so that the
        segment completes in its last message, as it would message by message. The rows it
        adds: the samples up to the latest stamp of both signals (the run is clean: at the
        sample interval, from the last accepted row on); before the first row, a bound."""
        due = self.frf.estimator.samples_to_next_segment
        last_row = self.frf.last_t
        if math.isnan(last_row):
            size = {"force": 0, "accel": 0}
            for b in self._runs:
                size[b.signal] += b.t.size
            return max(size.values()) + 3 * max(b.t.size for b in self._runs) >= due
        both = min(self._last_t.get("force", -math.inf), self._last_t.get("accel", -math.inf))
        rows = round((both - last_row) / self._dt) if math.isfinite(both) else 0
        return rows + 2 >= due

    def _gather(self, blk: SignalBlock) -> bool:
        """Whether a batch message may join a run: the FRF method, finite values, stamps at
        the sample interval (within 25 %) from the last of its signal on. Anything else goes
        through on its own, as the nodes take it."""
        if self.RUN_SPAN_S <= 0.0 or self.monitor.output_only or blk.t.size == 0:
            return False
        t = blk.t
        last = self._last_t.get(blk.signal, math.nan)
        self._last_t[blk.signal] = float(t[-1])
        dt = self._dt
        lo, hi = 0.75 * dt, 1.25 * dt
        ok = math.isnan(last) or lo <= float(t[0]) - last <= hi
        if ok and t.size > 1:
            d = t[1:] - t[:-1]
            ok = lo <= float(d.min()) and float(d.max()) <= hi
        return ok and bool(np.isfinite(blk.values).all())

    def flush(self) -> None:
        """Push what is gathered: a run of batch messages, the per-sample messages."""
        self.flush_runs()
        self.flush_samples()

    def flush_runs(self) -> None:
        """Push the gathered run of batch messages (forces, then accelerations)."""
        if self._runs:
            blks, self._runs = self._runs, []
            self._push_batches(blks)

    def _push_batches(self, blks: list[SignalBlock]) -> None:
        self.batch_calls += 1
        self.batch_messages += len(blks)
        forces = [b for b in blks if b.signal == "force"]
        accels = [b for b in blks if b.signal != "force"]
        fits = 0
        if forces:
            t, v = _joined(forces)
            out = self.deflection.process(t, v[:, 0], v[:, 1])
            self._deflection_run(out, forces, t)
            fits += self.monitor.push("force_left", t, v[:, 0])
            fits += self.monitor.push("force_right", t, v[:, 1])
            self._count("left", t)
            self._count("right", t)
        if accels:
            t, v = _joined(accels)
            fits += self.monitor.push("accel_left", t, v[:, 0])
            fits += self.monitor.push("accel_right", t, v[:, 1])
            self._span(t)
        if fits:
            self._on_fit()

    def _deflection_run(self, out: Any, blks: list[SignalBlock], t: NDArray[np.float64]) -> None:
        """The deflections of a run, written as one message per input message (its samples,
        by stamp: each message's outputs are those of its own samples, as in the node)."""
        if len(blks) == 1 or len(out) == 0:
            self._deflection_batch(out)
            return
        self.env.add(out.t, np.hstack([out.bending_position, out.position]))
        ends = np.array([float(b.t[-1]) for b in blks])
        cuts = np.searchsorted(out.t, ends, side="right")[:-1]
        pcuts = np.searchsorted(out.profile.t, ends, side="right")[:-1]
        for piece in _split_block(out, cuts, pcuts):
            if len(piece):
                self.stats.add(piece.bending_position)  # per message: the same sums
                if self.writer is not None:
                    self._write_batch(piece)

    def flush_samples(self) -> None:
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
            else:
                self._span(t)
            fits += self.monitor.push(f"{signal}_{side}", t, v)
        if fits:
            self._on_fit()

    def _span(self, t: NDArray[np.float64]) -> None:
        """Without forces (output-only), the accelerations give the data's time span."""
        if self.inputs.force == "none" and t.size:
            self.t_first = min(self.t_first, float(t.min()))
            self.t_last = max(self.t_last, float(t.max()))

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
    def _account(self, out: Any) -> None:
        self.env.add(out.t, np.hstack([out.bending_position, out.position]))
        self.stats.add(out.bending_position)

    def _deflection_batch(self, out: Any) -> None:
        if len(out) == 0:
            return
        self._account(out)
        if self.writer is not None:
            self._write_batch(out)

    def _write_batch(self, out: Any) -> None:
        """``out`` on the batch topic, and its profiles."""
        assert self.writer is not None
        _, log = self.msgs.header(float(out.t[-1]))
        data = out.columns()
        raw = self.msgs.table_cdr(data, self.labels)
        if raw is None:
            self.writer.write(self.topic_batch, log, self.msgs.table(data, self.labels))
        else:
            self.writer.write_raw(self.topic_batch, ARRAY, log, memoryview(raw))
        self._profile(out)

    def _deflection_samples(self, out: Any) -> None:
        if len(out) == 0:
            return
        self._account(out)
        if self.writer is None:
            return
        names = list(STATIONS)
        for t, wheels, bending in joint_state_rows(out):
            self._joint_state(self.topic_wheels, t, names, wheels)
            self._joint_state(self.topic_bending, t, names, bending)
        self._profile(out)

    def _joint_state(self, topic: str, t: float, names: list[str], parts: Any) -> None:
        """A JointState on ``topic`` stamped ``t`` (its CDR bytes from a template if it can)."""
        assert self.writer is not None
        arrays = [np.asarray(x, dtype=float) for x in parts]
        raw, log = self.msgs.joint_state_cdr(t, names, arrays)
        if raw is None:
            header, log = self.msgs.header(t)
            self.writer.write(topic, log, self.msgs.joint_state(header, names, arrays))
        else:
            self.writer.write_raw(topic, JOINT_STATE, log, memoryview(raw))

    def _profile(self, out: Any) -> None:
        prof = out.profile
        for i in range(len(prof)):
            parts = (prof.position[i], prof.velocity[i], prof.effort[i])
            self._joint_state(self.topic_profile, float(prof.t[i]), self._profile_names, parts)

    def _on_fit(self) -> None:
        active = self.monitor.active  # the FRF or the output-only pipeline (issue 11)
        est = active.estimates
        if not est:
            return
        t = float(est[0].t)
        levels = {v.name: v.level for v in active.verdicts}
        judged = {v.name for v in active.verdicts if v.verdict}  # the others: no verdict
        self.tracks.append(
            (
                t,
                [
                    (
                        e.frequency_hz,
                        e.sigma_hz,
                        e.damping_ratio,
                        levels.get(e.name, 0),
                        e.name in judged,
                    )
                    for e in est
                ],
            )
        )
        # The node's statuses at data time t (the inputs status with its real level).
        statuses = self.monitor.statuses(t)
        if self.writer is not None:
            msg, log = self.msgs.diagnostics(statuses, self.node_name, self.params.wheelset.id, t)
            self.writer.write("/diagnostics", log, msg)

    def write_frf(self) -> None:
        """The final FRF estimate on ``<ns>/frf/estimate``, columns as the FRF node's."""
        est = self.frf.frf()
        if est is None or self.writer is None:
            return
        table = self.monitor.frf_table()
        _, log = self.msgs.header(max(float(est.t_end), 0.0))
        self.writer.write(self.topic_frf, log, self.msgs.table(table, FRF_LABELS))

    # --- report -----------------------------------------------------------------------------
    def report(self) -> dict[str, Any]:
        modes = self.monitor.report_modes()  # each names its method
        # The worst of the modes' statuses: a flag first, then a mode without a verdict (STALE,
        # never OK), OK only when every mode has an OK verdict.
        names = {str(m.get("status")) for m in modes}
        status = next(
            (s for s in ("ERROR", "WARN", LEVEL_NAMES[STALE]) if s in names),
            "OK" if self.monitor.active.estimates and names else LEVEL_NAMES[STALE],
        )
        ratio = None if self.monitor.output_only else self.frf.report_ratio()  # f2 / f1 (FRF)
        worse = ("OK", "STALE", "WARN", "ERROR")
        if ratio is not None and worse.index(ratio["status"]) > worse.index(status):
            status = ratio["status"]
        mon = self.monitor  # output-only: its own aligner of the two accelerations
        aligner = mon.oma_aligner if mon.output_only else mon.aligner
        detail = {
            "deflection": int(self.deflection.rejected_total),
            "frf_alignment": int(aligner.health.rejected_total),
            "frf_rows": int(sum(self.monitor.active.rejected.values())),
            "messages": int(self.rejected_messages),
        }
        rejected = sum(detail.values())
        dt = 1.0 / self.frf_params.frf.sample_rate_hz
        samples = self.force_samples or (self.monitor.active.samples if self.monitor.output_only
                                         else 0)  # fmt: skip
        duration = self.t_last - self.t_first + dt if samples else 0.0
        return {
            "status": status,
            "wheelset": {"id": self.params.wheelset.id},
            "modes": modes,
            **({"ratio": ratio} if ratio is not None else {}),
            "deflection": self.stats.as_dict(),
            "input": {
                "duration_s": duration,
                "samples": int(samples),
                "rejected": int(rejected),
                "rejected_messages": int(self.rejected_messages),
                "rejected_by": detail,
                "frf_rows": int(self.frf.samples),
                "topics": dict(self.inputs.names),
                "format": {"force": self.inputs.force, "accel": self.inputs.accel},
                "conditions": self.conditions.as_dict(),
            },
            "processing": self.processing(),
        }

    def processing(self) -> dict[str, Any]:
        """What the replay did: the fits and how they started, the fit period, how the batch
        messages were gathered (runs; message by message gives the same numbers)."""
        values = self.monitor.active.input_values()
        out: dict[str, Any] = {
            "method": self.monitor.method_name,
            "update_period_s": float(self.frf_params.update_period_s),
            "updates": int(values.get("fits", 0)),  # the FRF updates with fits of the modes
        }
        for key in ("fits_warm", "fits_from_peak"):  # mode fits by how they started
            if key in values:
                out[f"mode_{key}"] = int(values[key])
        # The average the estimates are of: an output-only run is judged on all its data
        # (oma.record_average "whole": linear), the FRF method on its memory as the node.
        welch = self.monitor.oma.oma if self.monitor.oma is not None and (
            self.monitor.output_only) else self.frf_params.frf  # fmt: skip
        out["averaging"] = str(welch.averaging)
        if welch.averaging != "linear":
            out["memory_s"] = float(welch.memory_s)
        out["batch_messages"] = self.batch_messages
        out["batch_pipeline_calls"] = self.batch_calls
        return out


def _joined(blks: list[SignalBlock]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The stamps and values of consecutive blocks of one signal, one after the other."""
    if len(blks) == 1:
        return blks[0].t, blks[0].values
    return np.concatenate([b.t for b in blks]), np.concatenate([b.values for b in blks])


def _split_block(out: Any, cuts: NDArray[np.intp], pcuts: NDArray[np.intp]) -> list[Any]:
    """A :class:`~wheelset_monitor.deflection.DeflectionBlock` cut into pieces before the
    sample indices ``cuts`` (its profiles before ``pcuts``): views, no copies."""
    prof = out.profile
    bounds = [0, *cuts.tolist(), len(out)]
    pbounds = [0, *pcuts.tolist(), len(prof)]
    pieces = []
    for i in range(len(bounds) - 1):
        s, ps = slice(bounds[i], bounds[i + 1]), slice(pbounds[i], pbounds[i + 1])
        p = replace(prof, **{f: getattr(prof, f)[ps] for f in _PROFILE_FIELDS})
        pieces.append(replace(out, profile=p, **{f: getattr(out, f)[s] for f in _BLOCK_FIELDS}))
    return pieces


_BLOCK_FIELDS = (
    "t", "position", "velocity", "effort", "bending_position", "bending_velocity", "bending_effort"
)  # fmt: skip
_PROFILE_FIELDS = ("t", "position", "velocity", "effort")


def replay(bag: str | Path, out_dir: str | Path, options: ReplayOptions) -> ReplayResult:
    """Replay ``bag`` into ``out_dir`` (see the module docstring; :func:`replay_bag`)."""
    return _run(bag, Path(out_dir), options)


def replay_bag(
    bag_path: str | Path,
    out_dir: str | Path | None,
    *,
    namespace: str | None = None,
    params: str | None = None,
    overrides: Sequence[str] = (),
    baseline: str | None = None,
    topics: Mapping[str, str] | None = None,
    storage: str | None = None,
    plots: bool = False,
    progress: bool = False,
) -> ReplayResult:
    """Replay one wheelset ``namespace`` of one bag; the stable entry point of the engine.

    ``replay_bag(bag_path, out_dir, *, namespace=None, params=None, overrides=(),
    baseline=None, topics=None, storage=None, plots=False, progress=False) -> ReplayResult``

    - ``bag_path``: bag directory or .db3/.mcap file; ``namespace``: of the input topics
      (None: the only one in the bag); ``topics``: ``{role: topic}`` overrides (as ``--topic``).
    - ``params``: a parameter YAML file (the nodes' sections; None: the installed default);
      ``overrides``: ``KEY=VALUE`` items (as ``--set``); ``baseline``: a report.json giving the
      baselines (as ``--baseline``). Unknown parameter names are refused (ParameterError).
    - ``out_dir``: where report.json, the output bag (``storage``: its format, the input's by
      default) and, with ``plots``, the PNGs go; None: nothing is written, the report only.
    - Returns :class:`ReplayResult` (``.report``: report.json's dict; ``.data_start_s``).
      Raises the package's errors only (ParameterError, BagError, InputError).
    """
    options = ReplayOptions(
        params_file=params,
        overrides=tuple(overrides),
        baseline=baseline,
        storage=storage,
        topics=dict(topics or {}),
        namespace=namespace,
        plots=plots,
        progress=progress,
    )
    return _run(bag_path, None if out_dir is None else Path(out_dir), options)


def _run(bag: str | Path, out: Path | None, options: ReplayOptions) -> ReplayResult:
    t_start = time.perf_counter()
    params = pipeline_params(options)
    frf_parameter_set(params)  # bad FRF parameters fail before the bag is opened
    timings: dict[str, float] = {}
    bag_out: Path | None = None
    with BagReader(bag) as reader:
        inputs = select_inputs(bag, reader.topics, options.namespace, options.topics)
        fs = None if params.sample_rate_given else sample_rate(reader, inputs)
        t0, t1 = reader.start_ns * 1e-9, reader.end_ns * 1e-9
        progress = Progress(options.progress, reader.start_ns, reader.end_ns)
        if out is None:
            run = _Replay(params, inputs, None, t0, t1, fs)
            _stream(run, reader, inputs, progress)
        else:
            if out.exists() and not out.is_dir():
                raise BagError(f"output {out}: exists and is not a directory")
            out.mkdir(parents=True, exist_ok=True)
            bag_out = out / "bag"
            if bag_out.exists():
                raise BagError(
                    f"output bag {bag_out}: exists already (not overwriting; --overwrite "
                    "replaces the outputs of an earlier replay)"
                )
            # deferred: the bag is moved into place after the report and plots, so a killed or
            # failed run leaves no output bag that would make the next run refuse
            staged = BagWriter(bag_out, options.storage or reader.storage, deferred=True)
            with staged as writer:
                run = _Replay(params, inputs, writer, t0, t1, fs)
                _stream(run, reader, inputs, progress)
                run.write_frf()
    timings["replay_s"] = time.perf_counter() - t_start
    plots: list[Path] = []
    try:
        report = explain_report(run.report(), run.monitor.active, bag, options)
        attach_diagnosis(report, params.wheelset, out if options.plots else None,
                         run.monitor.active)  # fmt: skip
        if out is not None:
            write_text_atomic(out / "report.json", json.dumps(report, indent=2) + "\n")
            if options.plots:
                from .plots import plot_all  # matplotlib: optional (plots.py says so if missing)

                t_plot = time.perf_counter()
                plots = plot_all(run, out)
                timings["plots_s"] = time.perf_counter() - t_plot
            staged.commit()
    except BaseException:
        if out is not None:
            staged.discard()
        raise
    start = run.t_first if math.isfinite(run.t_first) else None
    return ReplayResult(report, out, bag_out, plots, inputs, timings, run.messages, start)


class _DataClock:
    """The data time the replay has reached, for giving the condition samples with the data:
    a message's median stamp, taken when finite and within JUMP_S of the clock, or when two
    messages in a row agree on a new time (one stray stamp does not move it)."""

    JUMP_S = 600.0

    def __init__(self) -> None:
        self.t = -math.inf
        self._candidate = math.nan

    def see(self, t: NDArray[np.float64]) -> bool:
        """Note a message's stamps; returns whether the clock moved forward."""
        n = t.size
        if not n:
            return False
        if bool((t[1:] >= t[:-1]).all()):  # in order (no NaN): the middle, as np.median's
            x = 0.5 * (float(t[(n - 1) // 2]) + float(t[n // 2]))
        else:
            x = float(np.median(t))
        if not math.isfinite(x):
            return False
        near = abs(x - self.t) <= self.JUMP_S or abs(x - self._candidate) <= self.JUMP_S
        self._candidate = x
        if self.t == -math.inf or near:
            moved = x > self.t
            self.t = x if near or self.t == -math.inf else self.t
            return moved
        return False


def _stream(run: _Replay, reader: BagReader, inputs: InputTopics, progress: Progress) -> None:
    run.conditions = read_conditions(reader, inputs.namespace)
    conditions = run.conditions
    clock = _DataClock()
    for blk in iter_signal_blocks(reader, inputs):
        if not isinstance(blk, str) and clock.see(blk.t):
            conditions.push_until(run.monitor, clock.t + REPLAY_LEAD_S)
        run.feed(blk)
        if not isinstance(blk, str):
            progress.update(blk.log_ns)
    conditions.push_to(run.monitor)
    run.flush()
    if run.monitor.flush():  # the output-only method's final fit on all the data
        run._on_fit()
    progress.done()
