"""The FRF monitor pipeline: aligned samples in, mode estimates and verdicts out (core, no ROS).

Both the ``frf_monitor_node`` and the offline replay (``wheelset-monitor replay``) drive one
:class:`FrfMonitorPipeline`, so a live run and a replay of the same samples give the same
numbers, bit for bit: processing depends only on the samples and their times, never on a clock
or on how the stream is chunked.

API::

    params = FrfMonitorParams.from_flat(flat, wheelset, model)   # flat: dotted keys (YAML/ROS)
    pipe = FrfMonitorPipeline(params)                           # builds the model for priors
    pipe.push(t, forces, accelerations)   # t (n,) [s]; forces (n, 2) Q1, Q2 [N];
                                          # accelerations (n, 2) left, right [m/s^2]
    pipe.estimates      # list[ModeEstimate] (latest fit of mode_1, mode_2) or [] before the first
    pipe.verdicts       # list[ModeVerdict] (level 0 OK / 1 WARN / 2 ERROR, message, shift)
    pipe.frf()          # FrfEstimate (the current averaged FRF) or None
    pipe.mode_statuses()  # [{"name", "level", "message", "values": {key: str}}] for diagnostics
    pipe.input_values()   # {key: str}: samples, segments, gaps, rejected, ... (data time)
    pipe.report_modes()   # report.json "modes" list (docs/interface.md)
    pipe.level            # worst mode level

Samples must be aligned rows (the node pairs channels with :class:`SampleAligner`). Rows with a
non-finite value or a time not after the previous row are rejected and counted (a jump back by
more than 1 s is held as a possible new time base, :class:`TimeBaseGuard`); a spacing off
1 / ``sample_rate_hz`` by more than 25 % is a gap: the partial Welch segment is dropped and
averaging resumes after it (a stream at another rate is all gaps: ``rate_mismatch``).

Fits are scheduled on data time: after every completed segment whose end time has reached the
next multiple of ``monitor.update_period_s``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.params import ModelParams, WheelsetParams
from ..errors import InputError, ParameterError
from ..model.modal import WheelsetModel, build_model
from ..signals.guard import GuardOptions, SignalLimits, TimeBaseGuard, later_rows
from ..status import LEVEL_NAMES, STALE, format_value
from .baseline import CompensatedBaseline
from .baseline_checks import check_baseline_file, check_baselines, compensated_sigmas
from .conditions import OperatingConditions
from .frf import FrfAverages, FrfConfig, FrfEstimate, FrfEstimator
from .report import read_baseline
from .rows import by_mode, fit_values, report_head, status_head, status_level, whirl_report
from .tables import FRF_PARAMETERS as PARAMETERS
from .tracker import (
    Baseline,
    DetectorConfig,
    ModeEstimate,
    ModePrior,
    ModeVerdict,
    ResonanceTracker,
    ShiftDetector,
    TrackerConfig,
)
from .whirl import WhirlTracker

__all__ = [
    "MAX_SEGMENT_SAMPLES",
    "MODE_NAMES",
    "PARAMETERS",
    "FrfMonitorParams",
    "FrfMonitorPipeline",
    "PipelineState",
    "estimate_from_arrays",
    "format_value",
]

#: Names of the tracked modes (mode_1 near 90 Hz, mode_2 near 191 Hz for the 060EA).
MODE_NAMES: tuple[str, str] = ("mode_1", "mode_2")

#: Samples of one Welch segment above which the buffers (5 x n doubles, 16 complex spectra of
#: n / 2 lines) would take more than about 100 MB.
MAX_SEGMENT_SAMPLES = 2**19


@dataclass(frozen=True)
class FrfMonitorParams:
    """Validated parameters of the pipeline (see :data:`PARAMETERS` for names and units)."""

    wheelset: WheelsetParams
    model: ModelParams
    frf: FrfConfig
    tracker: TrackerConfig
    priors: tuple[ModePrior, ModePrior]
    baselines: Mapping[str, Baseline]
    detector: DetectorConfig
    update_period_s: float
    #: A temperature-compensated baseline (monitor.baseline_report), or None.
    compensated: CompensatedBaseline | None = None
    #: The method of the estimates in monitor.baseline_report (None without one).
    baseline_method: str | None = None

    @classmethod
    def from_flat(
        cls,
        flat: Mapping[str, Any],
        wheelset: WheelsetParams | None = None,
        model: ModelParams | None = None,
        model_obj: WheelsetModel | None = None,
    ) -> FrfMonitorParams:
        """Build from dotted keys (missing keys take their defaults; other keys are ignored).

        ``wheelset``/``model`` default to the paper's. ``model_obj`` (built if None) gives the
        priors and the model baselines: its first two elastic natural frequencies.
        """
        ws = wheelset if wheelset is not None else WheelsetParams()
        mp = model if model is not None else ModelParams()
        v = PARAMETERS.validate(flat)
        fs = v["sample_rate_hz"]
        nper = v["frf.segment_s"] * fs
        if nper > MAX_SEGMENT_SAMPLES:
            raise ParameterError(
                f"parameter frf.segment_s: {v['frf.segment_s']:g} s at sample_rate_hz "
                f"{fs:g} Hz is {nper:.0f} samples per segment, more than {MAX_SEGMENT_SAMPLES} "
                f"(memory: the Welch buffers)"
            )
        frf = FrfConfig(
            sample_rate_hz=fs,
            segment_s=v["frf.segment_s"],
            overlap=v["frf.overlap"],
            window=v["frf.window"],
            averaging=v["frf.averaging"],
            memory_s=v["frf.memory_s"],
            detrend=v["frf.detrend"],
            fmin_hz=v["frf.fmin_hz"],
            fmax_hz=v["frf.fmax_hz"],
            max_condition=v["frf.max_condition"],
        )
        tracker = TrackerConfig(
            **{
                f.name: v[f"tracker.{f.name}"]
                for f in fields(TrackerConfig)
                if f"tracker.{f.name}" in v
            }
        )
        mobj = model_obj if model_obj is not None else build_model(ws, mp)
        fn = mobj.natural_frequencies_hz
        if fn.size < 2:
            raise ParameterError(
                f"parameter model.elastic_modes: need >= 2 elastic modes to track, got {fn.size}"
            )
        prior_hz = v["tracker.prior_hz"]
        zeta = v["tracker.damping_prior"]
        zeta = zeta if zeta > 0.0 else (mp.damping_ratio if mp.damping_ratio > 0 else 0.02)
        priors = tuple(
            ModePrior(name, p if p > 0.0 else float(fn[i]), zeta)
            for i, (name, p) in enumerate(zip(MODE_NAMES, prior_hz, strict=True))
        )
        fmax = min(frf.fmax_hz, fs / 2.0)
        for p in priors:
            hi = p.frequency_hz * (1.0 + tracker.search_fraction)
            lo = p.frequency_hz * (1.0 - tracker.search_fraction)
            if hi > fmax or lo < frf.fmin_hz:
                raise ParameterError(
                    f"parameter frf.fmin_hz/fmax_hz/sample_rate_hz: the search band of {p.name} "
                    f"({lo:.1f}-{hi:.1f} Hz) leaves [{frf.fmin_hz}, {fmax}] Hz (Nyquist of "
                    f"sample_rate_hz {fs} Hz: {fs / 2.0} Hz)"
                )
        base_hz = v["monitor.baseline_hz"]
        base_sig = v["monitor.baseline_sigma_hz"]
        report = v["monitor.baseline_report"]
        try:
            file = read_baseline(report, MODE_NAMES) if report else None
        except InputError as err:
            raise ParameterError(f"parameter monitor.baseline_report: {err}") from err
        loaded = file.baselines if file is not None else {}
        # A report gives fixed baselines; a compensated baseline (monitor.baseline) the
        # expected frequency at the conditions of each fit (here: without conditions).
        compensated = loaded if isinstance(loaded, CompensatedBaseline) else None
        from_report = loaded if isinstance(loaded, dict) else loaded.baselines_at(None)[0]
        if report:  # another wheelset's, or a report mode without a verdict: refused
            check_baseline_file(
                report,
                None if compensated is None else compensated.wheelset_id,
                ws.id,
                v["monitor.baseline_wheelset"],
            )
        baselines: dict[str, Baseline] = {}
        for i, name in enumerate(MODE_NAMES):
            if base_hz[i] > 0.0:
                baselines[name] = Baseline(base_hz[i], base_sig[i], "parameters")
            elif name in from_report:
                baselines[name] = from_report[name]
            else:
                baselines[name] = Baseline(float(fn[i]), base_sig[i], "model")
        # Each monitor.<field> of DetectorConfig (which checks them, naming the parameter).
        detector = DetectorConfig(
            **{f.name: v[f"monitor.{f.name}"] for f in fields(DetectorConfig)}
        )
        check_baselines(  # a sigma that hides every shift: refused
            baselines,
            detector,
            "parameter monitor.baseline_report/baseline_sigma_hz",
            None if compensated is None else compensated_sigmas(compensated),
        )
        upd = v["monitor.update_period_s"]
        return cls(
            ws, mp, frf, tracker, (priors[0], priors[1]), baselines, detector, upd, compensated,
            file.method if file is not None else None,
        )  # fmt: skip


@dataclass(frozen=True)
class PipelineState:
    """What a state file keeps of an :class:`FrfMonitorPipeline` (:meth:`~FrfMonitorPipeline.
    snapshot`): the FRF averages, the rows taken and fits made, the time base (``last_t``,
    ``first_t`` [s], ``next_fit`` [s], -inf: at the next segment), the verdict levels and the
    latest estimates and verdicts."""

    averages: FrfAverages
    samples: int
    fits: int
    last_t: float
    first_t: float
    next_fit: float
    levels: dict[str, int]
    estimates: list[ModeEstimate]
    verdicts: list[ModeVerdict]


class FrfMonitorPipeline:
    """Streaming FRF estimation, resonance tracking and shift detection (module docstring)."""

    #: Relative deviation of a row spacing from 1 / sample_rate_hz that counts as a gap.
    GAP_TOLERANCE = 0.25
    #: A row this much [s] before the latest is a new time base (looped bag): reset.
    RESET_AFTER_S = 1.0

    def __init__(self, params: FrfMonitorParams, limits: SignalLimits | None = None) -> None:
        self.params = params
        self.estimator = FrfEstimator(params.frf)
        self.tracker = ResonanceTracker(
            params.priors,
            params.tracker,
            params.frf.window,
            params.frf.nperseg,
            params.frf.sample_rate_hz,
        )
        #: At speed (vehicle/twist): each mode fitted as its whirl pair (issue 14).
        self.whirl = WhirlTracker(self.tracker, params.wheelset, params.model)
        self.detector = ShiftDetector(params.baselines, params.detector)
        #: Temperature and speed, the compensated baseline and the ratio test (issue 12).
        self.conditions = OperatingConditions(
            params.frf.segment_s,
            params.frf.forgetting_factor,
            params.detector,
            params.baselines,
            params.compensated,
        )
        self.detector.baselines = self.conditions.current
        self.estimates: list[ModeEstimate] = []
        self.verdicts: list[ModeVerdict] = []
        self.samples = 0
        self.gaps = 0
        self.rate_mismatch = 0
        self.rejected: dict[str, int] = {}
        self.fits = 0
        self.resets = 0
        self.dropped_partial = 0
        self._last_t = math.nan
        self._next_fit = -math.inf
        self._first_t = math.nan
        self._single_row_run = False
        # Every row passes the time-base guard first (signals.guard: limits, order, strays,
        # jumps back held until they span RESET_AFTER_S); rows are (t, Q1, Q2, a_left, a_right).
        lim = limits if limits is not None else SignalLimits()
        #: Physical limits of the inputs (also for the per-sample aligner in front).
        self.limits = lim
        f, acc = lim.max_abs_force_n, lim.max_abs_accel_mps2
        back = self.RESET_AFTER_S
        # A step ahead is confirmed by 1 s of rows after it (confirm_ahead): two rows stamped
        # ahead in a row must not become the time base and reset the averages (issue 20).
        self.guard = TimeBaseGuard(
            GuardOptions.from_limits(lim, back, back, (f, f, acc, acc), confirm_ahead=True),
            self._reject,
        )

    # --- input ------------------------------------------------------------------------------
    def push(self, t: ArrayLike, forces: ArrayLike, accelerations: ArrayLike) -> int:
        """Add aligned rows; returns the number of fits made. Bad rows are counted, not raised;
        mismatched shapes raise :class:`InputError` (nothing added)."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        q = np.asarray(forces, dtype=float)
        a = np.asarray(accelerations, dtype=float)
        n = tt.size
        if q.shape != (n, 2) or a.shape != (n, 2):
            raise InputError(
                f"frf monitor input: expected t (n,), forces (n, 2), accelerations (n, 2); got "
                f"{tt.shape}, {q.shape}, {a.shape}"
            )
        if n == 0:
            return 0
        fits = 0
        for piece in self.guard.screen(tt, np.hstack([q, a])):
            if piece.reset:  # a confirmed jump back: start afresh with its rows
                self._forget_state()
                self.resets += 1
            v = piece.values
            fits += self._push_rows(piece.t, v[:, :2], v[:, 2:])
        return fits

    def push_condition(self, name: str, t: ArrayLike, values: ArrayLike) -> int:
        """Operating-condition samples: ``name`` "temperature" [deg C] or "speed" [m/s], ``t``
        their stamps [s]; averaged over the data of each estimate. Returns how many were
        rejected (not finite, out of range: counted in the input values)."""
        return self.conditions.push(name, t, values)

    def _push_rows(
        self, tt: NDArray[np.float64], q: NDArray[np.float64], a: NDArray[np.float64]
    ) -> int:
        """Rows on the current time base: reject bad ones, split at gaps, feed the estimator."""
        n = tt.size
        if n == 0:
            return 0
        dt_nom = 1.0 / self.params.frf.sample_rate_hz
        if not math.isnan(self._last_t):
            # The common case in one pass: every row finite and at the nominal spacing after
            # the previous row (no rejection, no gap): one contiguous run, as below.
            step = np.diff(tt, prepend=self._last_t)
            if bool(np.all(np.abs(step / dt_nom - 1.0) <= self.GAP_TOLERANCE)) and bool(
                np.isfinite(q).all() and np.isfinite(a).all()
            ):
                self._single_row_run = False
                fits = self._push_contiguous(tt, q, a)
                self._last_t = float(tt[-1])
                self.samples += n
                return fits
        good = np.isfinite(tt) & np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(a), axis=1)
        fits = 0
        if not good.all():
            self._reject("nonfinite", int(n - np.count_nonzero(good)))
        # Times must increase; anything else is rejected (checked row by row against the last).
        idx = np.flatnonzero(good)
        if idx.size == 0:
            return 0
        ts = tt[idx]
        keep = later_rows(ts, self._last_t)
        if not keep.all():
            self._reject("out_of_order", int(idx.size - np.count_nonzero(keep)))
            idx = idx[keep]
            ts = tt[idx]
        if idx.size == 0:
            return 0
        prev = np.concatenate(([self._last_t], ts[:-1]))
        dev = np.abs((ts - prev) / dt_nom - 1.0)
        brk = ~(dev <= self.GAP_TOLERANCE)  # True at the first row after a gap (or first row)
        if math.isnan(self._last_t):
            brk[0] = True
        starts = np.flatnonzero(brk)
        if starts.size == 0 or starts[0] != 0:  # the block continues the previous run
            starts = np.insert(starts, 0, 0)
        ends = np.append(starts[1:], idx.size)
        for s0, s1 in zip(starts.tolist(), ends.tolist(), strict=True):
            broken = bool(brk[s0]) and not (s0 == 0 and math.isnan(self._last_t))
            if broken:
                self.gaps += 1
                self.dropped_partial += self.estimator.discard_partial()
                if self._single_row_run:
                    # Two gaps in a row: not a dropout, the rows' rate is not sample_rate_hz.
                    self.rate_mismatch += 1
            self._single_row_run = broken and s1 - s0 == 1
            sel = idx[s0:s1]
            fits += self._push_contiguous(tt[sel], q[sel], a[sel])
        self._last_t = float(ts[-1])
        if math.isnan(self._first_t):
            self._first_t = float(ts[0])
        self.samples += idx.size
        return fits

    def _reject(self, reason: str, n: int) -> None:
        if n > 0:
            self.rejected[reason] = self.rejected.get(reason, 0) + n

    def _push_contiguous(
        self, t: NDArray[np.float64], q: NDArray[np.float64], a: NDArray[np.float64]
    ) -> int:
        fits = 0
        i, n = 0, t.size
        period = self.params.update_period_s
        while i < n:
            k = min(n - i, self.estimator.samples_to_next_segment)
            done = self.estimator.push_checked(t[i : i + k], q[i : i + k], a[i : i + k])
            i += k
            for t_end in done:
                self.conditions.segment(t_end)
                if t_end >= self._next_fit:
                    self._fit()
                    fits += 1
                    self._next_fit = (math.floor(t_end / period) + 1.0) * period
        return fits

    def _fit(self) -> None:
        est = self.estimator.estimate()
        if est is None:
            return
        # Each mode's fit starts from its previous estimate when that is close (tracker).
        self.tracker.previous = {e.name: e for e in self.estimates}
        self.estimates = self.whirl.update(est, self.conditions.value("speed"))
        why = self.conditions.speed_unreliable()
        if why is not None:  # no verdict on a speed that is not one (issue 20)
            self.estimates = [replace(e, ok=False, message=why) for e in self.estimates]
        self.conditions.before_verdicts(self.detector)
        self.verdicts = [self.detector.update(e) for e in self.estimates]
        self.conditions.after_verdicts(self.estimates)
        self.fits += 1

    def reset(self) -> None:
        """Forget the averages, the verdict levels and the time base."""
        self._forget_state()
        self.guard.forget()

    def _forget_state(self) -> None:
        """Forget the averages and the verdict levels (e.g. after a time jump back)."""
        self.estimator.reset()
        self.conditions.reset()
        self.detector.levels.clear()
        self.estimates, self.verdicts = [], []
        self._last_t = math.nan
        self._next_fit = -math.inf

    def snapshot(self) -> PipelineState:
        """The state to resume from (:mod:`monitor.state`; the averages are not copies)."""
        return PipelineState(
            self.estimator.snapshot(), self.samples, self.fits, self._last_t, self._first_t,
            self._next_fit, dict(self.detector.levels), self.estimates, self.verdicts,
        )  # fmt: skip

    def restore(self, state: PipelineState) -> None:
        """Resume from ``state`` (a :meth:`snapshot` of a pipeline with these parameters)."""
        self.estimator.restore(state.averages)
        self.samples = int(state.samples)
        self.fits = int(state.fits)
        self._last_t = float(state.last_t)
        # The guard goes on from the restored time: an earlier time base (the bag played again,
        # a restarted simulation) is then a jump back, confirmed and reset, not out of order
        # forever (issue 20).
        self.guard.resume(self._last_t)
        self._first_t = float(state.first_t)
        self._next_fit = float(state.next_fit)
        self.detector.levels.clear()
        self.detector.levels.update(state.levels)
        self.estimates, self.verdicts = list(state.estimates), list(state.verdicts)

    # --- output -----------------------------------------------------------------------------
    @property
    def last_t(self) -> float:
        """Time [s] of the last accepted row (NaN before any)."""
        return self._last_t

    def frf(self) -> FrfEstimate | None:
        """The current averaged FRF estimate (None before the first segment)."""
        return self.estimator.estimate()

    @property
    def level(self) -> int:
        """Worst level over the modes and the ratio test (0 OK, 1 WARN, 2 ERROR)."""
        return max([v.level for v in self.verdicts] + [self.conditions.level])

    def mode_statuses(self) -> list[dict[str, Any]]:
        """One dict per mode: ``name`` (mode_1 ...), ``level`` (int), ``message``, ``values``
        (KeyValues as strings: frequency_hz, baseline_hz, shift_hz, shift_percent, sigma_hz,
        damping_ratio, coherence, then baseline_source, baseline_sigma_hz, z, frf_source,
        averaged_time_s, fit_points, chi2, data_time_s)."""
        out: list[dict[str, Any]] = []
        for prior, e, v in by_mode(self.params.priors, self.estimates, self.verdicts):
            name = prior.name
            base = self.detector.baselines[name]
            if e is None or v is None:  # no verdict is never OK (issue 9): STALE with why
                level, msg = STALE, "waiting for data"
                head = status_head(None, None, base)
                extra: dict[str, str] = {"frf_source": "", "averaged_time_s": "0"}
            else:
                level = status_level(name, e, v, self.detector.levels)
                msg = self.conditions.message(name, v.message)
                head = status_head(e, v, base)
                extra = {
                    "frf_source": e.source,
                    "averaged_time_s": format_value(e.averaged_time_s),
                    **fit_values(e, v),
                }
            values = {
                **head,
                "baseline_source": base.source,
                "baseline_sigma_hz": format_value(base.sigma_hz),
                "prior_hz": format_value(prior.frequency_hz),
                **extra,
                **self.conditions.mode_values(name),
            }
            out.append({"name": name, "level": level, "message": msg, "values": values})
        return out

    def input_values(self) -> dict[str, str]:
        """Counters of the pipeline's input (data time) as KeyValue strings."""
        est = self.estimator
        vals = {
            "rows": str(self.samples),
            "segments": str(est.segments),
            "outlier_segments": str(est.outliers.outliers),
            "gaps": str(self.gaps),
            "rate_mismatch": str(self.rate_mismatch),
            "dropped_partial_segment_samples": str(self.dropped_partial),
            "fits": str(self.fits),
            # How the mode fits started: from the previous update's estimate, or from the
            # coarse peak (then refined); tracker.fit_mode.
            "fits_warm": str(self.tracker.starts["warm"]),
            "fits_from_peak": str(self.tracker.starts["peak"]),
            "resets": str(self.resets),
            "held_rows": str(self.guard.held),
            "averaged_time_s": format_value(est.averaged_time_s),
            "last_t": format_value(self._last_t),
        }
        for reason in sorted(self.rejected):
            vals[f"rejected.{reason}"] = str(self.rejected[reason])
        vals["rejected_rows"] = str(sum(self.rejected.values()))
        return vals | self.conditions.input_values()

    def report_modes(self) -> list[dict[str, Any]]:
        """The ``modes`` list of report.json (docs/interface.md); unknown numbers are None.

        A mode never estimated (too little usable data for a Welch segment and a fit) has
        ``"status": "STALE"`` (the level the node's diagnostics give "no estimate") and a
        ``"reason"``; so does, with the level of its last verdict (STALE if it never had one,
        e.g. fewer averages than ``tracker.min_averages`` so far), a mode whose latest fit
        gave no frequency, and a mode fitted but without a verdict yet (less than
        ``monitor.min_averaging_s`` of data, low coherence). Modes with a verdict have no
        ``reason`` key.
        """

        out: list[dict[str, Any]] = []
        for prior, e, v in by_mode(self.params.priors, self.estimates, self.verdicts):
            base = self.detector.baselines[prior.name]
            mode = report_head(prior.name, e, v, base)
            mode |= {**self.conditions.report_values(prior.name), **whirl_report(e)}
            if e is None or v is None:
                mode["reason"] = self._no_estimate_reason()
            elif mode["frequency_hz"] is None:
                mode["reason"] = f"no frequency from the latest fit: {e.message or v.message}"
                mode["status"] = LEVEL_NAMES[STALE]  # no number: never OK (issue 20)
            elif prior.name not in self.detector.levels:  # fitted, but never a verdict yet
                mode["status"] = LEVEL_NAMES[STALE]
                mode["reason"] = v.message  # e.g. "no verdict: averaging 22.0 of 30.0 s"
            out.append(mode)
        return out

    def ratio_status(self) -> dict[str, Any] | None:
        """The status of the ratio test mode_2 / mode_1 (as a mode status: name "ratio"), or
        None without a ratio baseline (a report with sigmas, or a compensated baseline)."""
        return self.conditions.ratio_status()

    def report_ratio(self) -> dict[str, Any] | None:
        """report.json's ``ratio`` entry (None without a ratio baseline)."""
        return self.conditions.ratio_report()

    def _no_estimate_reason(self) -> str:
        cfg = self.params.frf
        if self.estimator.segments == 0:
            return (
                f"no estimate: {self.samples} rows accepted, a {cfg.segment_s:g} s Welch "
                f"segment needs {cfg.nperseg} contiguous rows at {cfg.sample_rate_hz:g} Hz"
            )
        return f"no estimate: {self.estimator.segments} segments but no fit yet"


def estimate_from_arrays(
    params: FrfMonitorParams,
    t: ArrayLike,
    forces: ArrayLike,
    accelerations: ArrayLike,
) -> FrfMonitorPipeline:
    """Run a fresh pipeline over whole arrays and return it (convenience for offline use)."""
    pipe = FrfMonitorPipeline(params)
    pipe.push(t, forces, accelerations)
    return pipe
