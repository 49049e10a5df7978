"""The FRF monitor as the node and the replay run it: four channels in, statuses and tables out.

:class:`FrfMonitor` pairs the four per-sample or batch channels (:data:`CHANNELS`) into rows
with one :class:`SampleAligner`, pushes them into the :class:`FrfMonitorPipeline`, counts
malformed messages, and applies the status rules: :meth:`FrfMonitor.statuses` gives the
``mode_1``, ``mode_2`` and ``inputs`` statuses of ``/diagnostics`` for a time ``now`` (the node's
clock live, data time in the replay). :func:`frf_table` is the ``frf/estimate`` table (columns
:data:`FRF_LABELS`). Build one with :func:`wheelset_monitor.monitor.params.build_frf_monitor`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..signals.timebase import SampleAligner
from ..status import ERROR, OK, STALE, WARN, Activity, Status
from .frf import FrfEstimate
from .oma import OUTPUT_ONLY, OutputOnlyPipeline
from .pipeline import FrfMonitorPipeline
from .rows import ModePipeline

__all__ = ["CHANNELS", "FRF_LABELS", "FrfMonitor", "frf_table"]

#: The aligned channels, in the order of the pipeline's rows (forces Q1, Q2; accelerations).
CHANNELS: tuple[str, str, str, str] = ("force_left", "force_right", "accel_left", "accel_right")

#: Columns of ``frf/estimate``: per line the frequency [Hz] and, for each H1 path (``h11`` = Q1
#: -> left, ``h12`` = Q2 -> left, ``h21``, ``h22``) and each symmetric path (``sym_left``,
#: ``sym_right``: per unit mean wheel force), the accelerance magnitude [m/s^2/N], phase [rad]
#: and coherence (ordinary for H1, NaN where the 2 x 2 FRF is not identifiable).
FRF_LABELS: tuple[str, ...] = (
    "frequency_hz",
    *(
        f"{p}_{q}"
        for p in ("h11", "h12", "h21", "h22", "sym_left", "sym_right")
        for q in ("mag", "phase", "coh")
    ),
)


def frf_table(est: FrfEstimate) -> NDArray[np.float64]:
    """The (lines, 19) table of ``frf/estimate`` (columns :data:`FRF_LABELS`)."""
    cols = [est.freqs_hz]
    for i in range(2):
        for j in range(2):
            h = est.h1[:, i, j]
            coh = np.where(est.identifiable, est.coherence[:, i, j], math.nan)
            cols += [np.abs(h), np.angle(h), coh]
    for i in range(2):
        h = est.h_sym[:, i]
        cols += [np.abs(h), np.angle(h), est.coherence_sym[:, i]]
    return np.ascontiguousarray(np.stack(cols, axis=1))


class FrfMonitor:
    """Aligner + pipeline + status rules (see the module docstring)."""

    def __init__(
        self,
        pipeline: FrfMonitorPipeline,
        align_tolerance_s: float,
        align_horizon_s: float,
        stale_after_s: float,
        *,
        oma: OutputOnlyPipeline | None = None,
        method: str = "frf",
        baseline_method: str | None = None,
    ) -> None:
        self.pipeline = pipeline
        lim = pipeline.limits
        f, a = lim.max_abs_force_n, lim.max_abs_accel_mps2
        self.aligner = SampleAligner(
            list(CHANNELS),
            align_tolerance_s,
            align_horizon_s,
            value_limits=(f, f, a, a),
            limits=lim,
        )
        #: The output-only method (issue 11): ``method`` "output_only" always, "auto" until the
        #: first force sample; its own aligner pairs the two accelerations.
        self.oma = oma
        self.method = method
        self.baseline_method = baseline_method
        self.forces_seen = False
        self.oma_aligner = SampleAligner(
            ["accel_left", "accel_right"],
            align_tolerance_s,
            align_horizon_s,
            value_limits=(a, a),
            limits=lim,
        )
        self.malformed: dict[str, int] = {}
        self.arrivals = 0
        self._input = Activity(stale_after_s)
        self._rows = Activity(stale_after_s)
        self._last_rejected = 0
        self._last_mismatch = 0

    def carry_over(self, old: FrfMonitor) -> None:
        """Keep ``old``'s input counters (a runtime parameter change restarts the rest)."""
        after = self._input.stale_after_s
        self.aligner.health = old.aligner.health
        self.oma_aligner.health = old.oma_aligner.health
        self.malformed = old.malformed
        self.arrivals = old.arrivals
        self._input, self._rows = old._input, old._rows
        self._rows.restart()  # the new pipeline counts its rows from 0
        self._input.stale_after_s = self._rows.stale_after_s = after
        self._last_rejected = old._last_rejected

    # --- input ------------------------------------------------------------------------------
    def push(self, channel: str, t: ArrayLike, v: ArrayLike, topic: str | None = None) -> int:
        """Samples of one channel (``topic``: where they came from, for the malformed count);
        returns the number of fits made. A malformed input is counted, not raised."""
        fits = 0
        is_force = channel.startswith("force")
        if self.oma is not None and not is_force and self.output_only:
            try:
                pair = self.oma_aligner.push(channel, t, v)
            except InputError:
                self.count_malformed(topic or channel)
                raise
            if len(pair):
                fits += self.oma.push(pair.t, pair.values)
        if self.method == OUTPUT_ONLY:
            return fits  # forces, if any, are not used
        if is_force and np.size(t):
            self.forces_seen = True
        try:
            rows = self.aligner.push(channel, t, v)
        except InputError:
            self.count_malformed(topic or channel)
            raise
        if len(rows) == 0:
            return fits
        try:
            return fits + self.pipeline.push(rows.t, rows.values[:, 0:2], rows.values[:, 2:4])
        except InputError:  # cannot happen with aligned rows
            self.count_malformed(topic or channel)
            raise

    def push_condition(self, name: str, t: ArrayLike, v: ArrayLike) -> int:
        """Operating-condition samples (``name`` "temperature" [deg C] or "speed" [m/s]) for the
        pipeline; returns how many were rejected (counted there, never raised)."""
        if name == "speed" and self.oma is not None and self.output_only:
            try:
                self.oma.push_speed(t, v)
            except InputError:
                self.count_malformed("speed")
        return self.pipeline.push_condition(name, t, v)

    @property
    def output_only(self) -> bool:
        """Whether the output-only method is the one that reports (forced, or "auto" with no
        force sample so far)."""
        return self.oma is not None and (self.method == OUTPUT_ONLY or not self.forces_seen)

    @property
    def active(self) -> ModePipeline:
        """The pipeline that reports: the output-only one or the FRF one."""
        if self.oma is not None and self.output_only:
            return self.oma
        return self.pipeline

    @property
    def method_name(self) -> str:
        return OUTPUT_ONLY if self.output_only else "frf"

    def flush(self) -> int:
        """At the end of a stream (replay): the output-only pipeline's final fit."""
        return self.oma.flush() if self.oma is not None and self.output_only else 0

    def _unlike(self) -> str | None:
        """Why the active method's verdicts cannot be given, or None."""
        b = self.baseline_method
        if b is None or b == self.method_name:
            return None
        return (
            f"no verdict: the baseline report is of method {b!r}, this estimate is "
            f"{self.method_name!r} (a verdict compares like with like)"
        )

    def report_modes(self) -> list[dict[str, Any]]:
        """report.json ``modes`` of the reporting method, each with ``method``."""
        if self.output_only:
            assert self.oma is not None
            return self.oma.report_modes()
        modes = self.pipeline.report_modes()
        why = self._unlike()
        for m in modes:
            m["method"] = "frf"
            if why is not None:
                m["status"], m["reason"] = "STALE", why
        return modes

    def mark_input(self, now: float) -> None:
        """Count input as seen at ``now`` (a resumed state's verdicts stand until stale)."""
        self._input.note(self.arrivals, now)
        self._input.last = now
        self._rows.note(self.pipeline.samples, now)
        self._rows.last = now

    def count_malformed(self, where: str) -> None:
        self.malformed[where] = self.malformed.get(where, 0) + 1

    @property
    def rejected_total(self) -> int:
        """Samples and messages rejected so far (alignment, pipeline rows, malformed)."""
        if self.output_only:
            assert self.oma is not None
            return (
                self.oma_aligner.health.rejected_total
                + sum(self.malformed.values())
                + sum(self.oma.rejected.values())
            )
        return (
            self.aligner.health.rejected_total
            + sum(self.malformed.values())
            + sum(self.pipeline.rejected.values())
        )

    # --- statuses ---------------------------------------------------------------------------
    def statuses(self, now: float) -> list[Status]:
        """``mode_1``, ``mode_2``, (``ratio``,) ``inputs`` at time ``now`` [s] (node clock or
        data time); ``ratio`` (mode_2 / mode_1) when the baseline gives one.

        All STALE when no input arrived for ``stale_after_s``, the modes also when input
        arrived but gave no usable rows (NaN values, a channel missing) for that long.
        """
        if self.output_only:
            return self._output_only_statuses(now)
        stale = self._input.note(self.arrivals, now)
        unusable = self._rows.note(self.pipeline.samples, now)
        after = self._input.stale_after_s
        out: list[Status] = []
        why = self._unlike()
        for st in self.pipeline.mode_statuses():
            level, text = st["level"], st["message"]
            st["values"] = {**st["values"], "method": "frf"}
            if why is not None:
                level, text = STALE, why
            if stale:
                level, text = STALE, f"stale: no input for {after:g} s; last: {text}"
            elif unusable:
                level, text = STALE, f"stale: no usable input for {after:g} s; last: {text}"
            out.append(Status.of(st["name"], level, text, st["values"]))
        ratio = self.pipeline.ratio_status()  # f2 / f1 against its baseline (issue 12)
        if ratio is not None:
            level, text = ratio["level"], ratio["message"]
            if stale or unusable:
                level, text = STALE, f"stale: no usable input for {after:g} s; last: {text}"
            elif not ratio["verdict"]:
                level = STALE
            out.append(Status.of("ratio", level, text, ratio["values"]))
        pipe = self.pipeline
        if pipe.rate_mismatch > self._last_mismatch:
            fine = WARN, "row spacing differs from 1 / sample_rate_hz"
        else:
            fine = OK, "ok"
        self._last_mismatch = pipe.rate_mismatch
        out.append(self._inputs_status(stale, fine, self.aligner, pipe.input_values()))
        return out

    def _inputs_status(
        self,
        stale: bool,
        fine: tuple[int, str],
        aligner: SampleAligner,
        input_values: dict[str, str],
    ) -> Status:
        """``inputs``: no input, malformed messages, rejected samples, else ``fine``."""
        rejected = self.rejected_total
        if stale:
            level, text = STALE, "no input"
        elif self.malformed and rejected > self._last_rejected:
            level, text = ERROR, "malformed messages"
        elif rejected > self._last_rejected:
            level, text = WARN, f"{rejected - self._last_rejected} samples rejected"
        else:
            level, text = fine
        self._last_rejected = rejected
        values: list[tuple[str, str]] = list(aligner.health.key_values())
        values.append(("held", str(sum(aligner.held.values()))))
        values += [(f"pipeline.{k}", v) for k, v in input_values.items()]
        values += [(f"malformed.{k}", str(v)) for k, v in sorted(self.malformed.items())]
        values.append(("rejected", str(rejected)))
        return Status.of("inputs", level, text, values)

    def _output_only_statuses(self, now: float) -> list[Status]:
        """The statuses of the output-only method (the same rules; no ``ratio``)."""
        oma = self.oma
        assert oma is not None
        stale = self._input.note(self.arrivals, now)
        unusable = self._rows.note(oma.samples, now)
        after = self._input.stale_after_s
        out: list[Status] = []
        for st in oma.mode_statuses():
            level, text = st["level"], st["message"]
            if stale:
                level, text = STALE, f"stale: no input for {after:g} s; last: {text}"
            elif unusable:
                level, text = STALE, f"stale: no usable input for {after:g} s; last: {text}"
            out.append(Status.of(st["name"], level, text, st["values"]))
        fine = OK, "ok (output-only: accelerations alone)"
        out.append(self._inputs_status(stale, fine, self.oma_aligner, oma.input_values()))
        return out

    def frf_table(self) -> Any:
        """The current ``frf/estimate`` table, or None before the first segment."""
        est = self.pipeline.frf()
        return None if est is None else frf_table(est)
