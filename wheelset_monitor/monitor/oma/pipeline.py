"""The output-only pipeline: accelerations (and speed) in, mode estimates and verdicts out, with
the FRF pipeline's outputs (docs/output-only.md).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...errors import InputError, ParameterError
from ...signals.guard import GuardOptions, TimeBaseGuard, later_rows
from ...status import STALE
from ..pairs import WhirlPrior
from ..rows import by_mode, fit_values, report_head, status_head, status_level, whirl_report
from ..tables import OUTPUT_ONLY_PARAMETERS as PARAMETERS
from ..tracker import (
    LEVEL_NAMES,
    Baseline,
    DetectorConfig,
    ModePrior,
    ModeVerdict,
    ShiftDetector,
    TrackerConfig,
)
from ..welch import WELCH_FIELDS
from .fit import OUTPUT_ONLY, OutputModeEstimate
from .spectrum import OmaConfig, OutputSpectrum, OutputSpectrumEstimator
from .tracker import OutputOnlyTracker

__all__ = ["METHODS", "PARAMETERS", "OutputOnlyPipeline", "check_method", "oma_config"]

METHODS = ("auto", "frf", OUTPUT_ONLY)


def check_method(value: Any) -> str:
    """``monitor.method`` validated (auto, frf or output_only)."""
    if value not in METHODS:
        raise ParameterError(
            f"parameter monitor.method: expected one of {', '.join(METHODS)}, got {value!r}"
        )
    return str(value)


def oma_config(
    sample_rate_hz: float,
    welch: Mapping[str, Any],
    flat: Mapping[str, Any],
    wheel_radius_m: float,
) -> OmaConfig:
    """An :class:`OmaConfig` from the FRF's Welch settings (``welch``: segment_s, overlap,
    window, averaging, memory_s, detrend, fmin_hz, fmax_hz), the ``oma.*`` keys of ``flat``
    (defaults from :data:`PARAMETERS`) and the wheel radius [m] (0: unknown)."""
    v = PARAMETERS.defaults() | {k: flat[k] for k in PARAMETERS.names if k in flat}
    check_method(v["monitor.method"])
    return OmaConfig(
        sample_rate_hz=sample_rate_hz,
        wheel_radius_m=wheel_radius_m,
        **{k: welch[k] for k in WELCH_FIELDS},
        **{k[4:]: v[k] for k in PARAMETERS.names if k.startswith("oma.")},
    )


def _fmt(v: float) -> str:
    return "nan" if not math.isfinite(v) else f"{v:.9g}"


class ModeEvidence:
    """Whether a fitted output-only mode is shown to be a mode, before it gets a verdict.

    Without the forces nothing says that a peak of the output spectra is a resonance: white
    noise on a detached sensor gave a 'mode' with a dominance just above the gate, a sine
    sweeping through the band one with dominance 0.98 (and a false ERROR). Beside the
    dominance gate (both accelerometers see it together: ``monitor.min_coherence``), a fit is
    taken as a mode only when

    - its damping ratio is that of a wheelset's bending mode: within [1/4, 4] times the prior's
      (0.5-8 % for the default 2 %; a sine has none, a fit to a noise bump any);
    - its line is stationary: a segment's power at the fitted line scatters as a random
      response's does (:attr:`OutputSpectrum.power_dispersion`, mean square over squared
      mean, 2 for a stationary response) and not as a line a sweep crosses in a few segments
      (about 1 / f for a fraction f): at most :data:`DISPERSION_FACTOR` times the larger of 2
      and the median over the spectrum's lines (broadband bursts, e.g. a switch, raise every
      line alike). Healthy fits at most 3.8, the sweeps' ERROR fits 9.9-18.5 (output-only.md);
      one average tells, so a run fitted once at its end has this test too;
    - it is stable: every fit of the last :data:`STABLE_S` of data time with a frequency
      (whether it passed the test above or was rejected) lies within 3 combined sigmas plus
      0.1 % of it (a sweep drags the fit away and back, a noise peak jumps; a real mode's
      estimates from overlapping averages move by far less than a sigma).

    Otherwise the estimate is not ok, with the reason (``no verdict: not shown to be a mode:
    ...``); the detector then gives no verdict (a mode never shown is STALE).
    """

    STABLE_S = 20.0
    DAMPING_FACTOR = 4.0
    DISPERSION_FACTOR = 3.0

    def __init__(self, search_fraction: float) -> None:
        self.search_fraction = float(search_fraction)
        self._history: dict[str, list[tuple[float, float, float]]] = {}

    def reset(self) -> None:
        self._history = {}

    def problem(self, e: OutputModeEstimate, spec: OutputSpectrum, prior: ModePrior) -> str | None:
        """Why ``e`` is not shown to be a mode by its damping, or None."""
        z0, z = prior.damping_ratio, e.damping_ratio
        lo, hi = z0 / self.DAMPING_FACTOR, z0 * self.DAMPING_FACTOR
        if not lo <= z <= hi:
            return f"damping ratio {z:.4f} outside [{lo:.4f}, {hi:.4f}] (a bending mode's)"
        disp = spec.power_dispersion
        if disp is not None and disp.size:
            k = int(np.argmin(np.abs(spec.freqs_hz - e.frequency_hz)))
            floor = max(2.0, float(np.nanmedian(disp)))
            if float(disp[k]) > self.DISPERSION_FACTOR * floor:
                return (
                    f"not stationary: the segments' power at {spec.freqs_hz[k]:.2f} Hz "
                    f"scatters {float(disp[k]):.1f} (mean square / squared mean; a random "
                    f"response's is 2, at most {self.DISPERSION_FACTOR * floor:.1f}): a swept "
                    "line, not a mode"
                )
        return None

    def judge(
        self, e: OutputModeEstimate, spec: OutputSpectrum, prior: ModePrior
    ) -> OutputModeEstimate:
        """``e``, or ``e`` made not ok with the reason it is not shown to be a mode."""
        hist = self._history.setdefault(e.name, [])
        if math.isfinite(e.frequency_hz) and math.isfinite(e.sigma_hz):
            hist.append((e.t, e.frequency_hz, e.sigma_hz))  # every fit with a number
        while hist and hist[0][0] < e.t - self.STABLE_S:
            del hist[0]
        if not e.ok or not math.isfinite(e.frequency_hz):
            return e
        why = self.problem(e, spec, prior)
        if why is None:
            recent = hist[:-1]
            if recent:  # (a run fitted once, at its end, has no earlier fit to compare)
                worst = max(
                    abs(fi - e.frequency_hz)
                    / (3.0 * math.hypot(si, e.sigma_hz) + 1e-3 * e.frequency_hz)
                    for _, fi, si in recent
                )
                if worst > 1.0:
                    why = (
                        f"not stable: the fits of the last {self.STABLE_S:g} s move by "
                        f"{worst:.1f} x their tolerance (3 sigma + 0.1 %)"
                    )
        if why is None:
            return e
        return dataclasses.replace(e, ok=False, message=f"not shown to be a mode: {why}")


class OutputOnlyPipeline:
    """Accelerations (and speed) in, mode estimates and verdicts out, output-only.

    The counterpart of the FRF monitor pipeline with the same outputs (``estimates``,
    ``verdicts``, ``mode_statuses()``, ``input_values()``, ``report_modes()``, ``level``),
    each naming ``method = "output_only"``. Rows: ``push(t, accelerations)`` (t (n,) [s],
    accelerations (n, 2) [m/s^2]); non-finite or not-increasing rows are rejected and counted;
    a spacing off 1 / sample_rate_hz by more than 25 % is a gap (the partial segment is
    dropped). Speed: ``push_speed(t, v)``. Fits on data time every ``update_period_s``.

    ``baseline_method``: the method of the baselines' report (None: the model or parameters).
    A report of another method gives no verdict ("compares like with like"): the mode's
    message says why.
    """

    GAP_TOLERANCE = 0.25

    def __init__(
        self,
        oma: OmaConfig,
        priors: Sequence[ModePrior],
        tracker: TrackerConfig,
        baselines: Mapping[str, Baseline],
        detector: DetectorConfig,
        update_period_s: float = 1.0,
        baseline_method: str | None = None,
        pairs: Callable[[float], Sequence[WhirlPrior]] | None = None,
    ) -> None:
        self.oma = oma
        self.priors = tuple(priors)
        self.baselines = dict(baselines)
        self.baseline_method = baseline_method
        self.estimator = OutputSpectrumEstimator(oma)
        self.estimator.on_segment = self._on_segment
        self._new_fits = 0
        self.tracker = OutputOnlyTracker(self.priors, oma, tracker, pairs)
        self.detector = ShiftDetector(self.baselines, detector)
        self.update_period_s = float(update_period_s)
        self.estimates: list[OutputModeEstimate] = []
        self.verdicts: list[ModeVerdict] = []
        self.samples = 0
        self.gaps = 0
        self.fits = 0
        self.speed_samples = 0
        self.rejected: dict[str, int] = {}
        self.dropped_partial = 0
        self.resets = 0
        self._last_t = math.nan
        self._next_fit = -math.inf
        # The time-base guard of the FRF pipeline's (its reasons counted here): a jump back
        # held until it spans 1 s, then a new time base; a step ahead confirmed likewise.
        self.guard = TimeBaseGuard(GuardOptions(1.0, 1.0, confirm_ahead=True), self._reject)
        #: Whether each fitted mode is shown to be a mode before it gets a verdict (issue 20).
        self._evidence = ModeEvidence(tracker.search_fraction)

    @property
    def comparable(self) -> bool:
        """Whether the baselines are of this method (or from the model/parameters)."""
        return self.baseline_method in (None, OUTPUT_ONLY)

    # --- input ------------------------------------------------------------------------------
    def push_speed(self, t: ArrayLike, v: ArrayLike) -> int:
        """Vehicle speed samples [s], [m/s]; non-finite ones are rejected and counted."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        vv = np.asarray(v, dtype=float).reshape(-1)
        if tt.shape != vv.shape:
            raise InputError(f"speed input: expected t (n,), v (n,); got {tt.shape}, {vv.shape}")
        good = np.isfinite(tt) & np.isfinite(vv)
        self._reject("speed_nonfinite", int(tt.size - np.count_nonzero(good)))
        self._new_fits = 0
        self.speed_samples += self.estimator.push_speed(tt[good], vv[good])
        return self._new_fits

    def push(self, t: ArrayLike, accelerations: ArrayLike) -> int:
        """Add rows; returns the fits made. Mismatched shapes raise InputError. A jump back
        by more than 1 s that goes on for 1 s is a new time base (a looped bag, a restarted
        simulation): the averages restart with it (``resets``), as in the FRF pipeline."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        a = np.asarray(accelerations, dtype=float)
        if a.shape != (tt.size, 2):
            raise InputError(
                f"output-only input: expected t (n,), accelerations (n, 2); got {tt.shape}, "
                f"{a.shape}"
            )
        fits = 0
        self._new_fits = 0
        for piece in self.guard.screen(tt, a):
            if piece.reset:
                self.reset()
                self.resets += 1
            fits += self._push_rows(piece.t, piece.values)
        return fits

    def _push_rows(self, tt: NDArray[np.float64], a: NDArray[np.float64]) -> int:
        good = np.isfinite(tt) & np.all(np.isfinite(a), axis=1)
        self._reject("nonfinite", int(tt.size - np.count_nonzero(good)))
        idx = np.flatnonzero(good)
        if idx.size == 0:
            return 0
        # Times must increase (as the FRF pipeline's).
        keep = later_rows(tt[idx], self._last_t)
        if not keep.all():
            self._reject("out_of_order", int(idx.size - np.count_nonzero(keep)))
            idx = idx[keep]
            if idx.size == 0:
                return 0
        ts, ys = tt[idx], a[idx]
        dt = 1.0 / self.oma.sample_rate_hz
        prev = np.concatenate(([self._last_t], ts[:-1]))
        brk = ~(np.abs((ts - prev) / dt - 1.0) <= self.GAP_TOLERANCE)
        if math.isnan(self._last_t):
            brk[0] = False
        starts = np.concatenate(([0], np.flatnonzero(brk)))
        starts = np.unique(starts)
        ends = np.append(starts[1:], ts.size)
        self._new_fits = 0
        for s0, s1 in zip(starts.tolist(), ends.tolist(), strict=True):
            if brk[s0]:
                self.gaps += 1
                self.dropped_partial += self.estimator.discard_partial()
            self.estimator.push(ts[s0:s1], ys[s0:s1])
        self._last_t = float(ts[-1])
        self.samples += int(ts.size)
        return self._new_fits

    def flush(self) -> int:
        """At the end of a stream: average the segments waiting for speed, and fit on all the
        data unless the latest fit saw it all already; returns the fits made."""
        self._new_fits = 0
        self.estimator.flush()
        spec_end = self.estimator.t_end
        if self.estimator.segments and (not self.estimates or self.estimates[0].t < spec_end):
            self._next_fit = -math.inf  # a final fit on everything averaged
            self._on_segment(spec_end)
        return self._new_fits

    def _reject(self, reason: str, n: int) -> None:
        if n > 0:
            self.rejected[reason] = self.rejected.get(reason, 0) + n

    def _on_segment(self, t_end: float) -> None:
        """After each averaged segment whose end reached the next multiple of the period."""
        if not t_end >= self._next_fit:
            return
        spec = self.estimator.estimate()
        if spec is None:
            return
        # A pair is tracked from its previous estimate when that is the tracker's last fit.
        self.tracker.previous = {e.name: e for e in self.estimates}
        self.estimates = self.tracker.update(spec)
        why = self.estimator.speed_unreliable()
        if why is not None:  # no verdict on a speed that is not one (issue 20)
            self.estimates = [
                dataclasses.replace(e, ok=False, message=why) for e in self.estimates
            ]
        self.estimates = [self._evidence.judge(e, spec, p) for e, p in
                          zip(self.estimates, self.priors, strict=True)]  # fmt: skip
        self.verdicts = [self._judge(e) for e in self.estimates]
        self.fits += 1
        self._new_fits += 1
        period = self.update_period_s
        self._next_fit = (math.floor(t_end / period) + 1.0) * period

    def _judge(self, e: OutputModeEstimate) -> ModeVerdict:
        if not self.comparable:
            prev = self.detector.levels.get(e.name, 0)
            return ModeVerdict(
                e.name, prev, f"no verdict: the baseline report is of method "
                f"{self.baseline_method!r}, this estimate is {OUTPUT_ONLY!r} (a verdict compares "
                "like with like: commission output-only)", math.nan, math.nan, math.nan, False,
            )  # fmt: skip
        return self.detector.update(e)

    def reset(self) -> None:
        self.estimator.reset()
        self._evidence.reset()
        self.detector.levels.clear()
        self.estimates, self.verdicts = [], []
        self._last_t = math.nan
        self._next_fit = -math.inf

    # --- output -----------------------------------------------------------------------------
    @property
    def last_t(self) -> float:
        return self._last_t

    @property
    def level(self) -> int:
        return max((v.level for v in self.verdicts), default=0)

    def spectrum(self) -> OutputSpectrum | None:
        return self.estimator.estimate()

    def mode_statuses(self) -> list[dict[str, Any]]:
        """As the FRF pipeline's, with ``method`` "output_only"; ``coherence`` is the mode's
        dominance; ``lines_hz`` the lines left out of the fit band."""
        out: list[dict[str, Any]] = []
        for prior, e, v in by_mode(self.priors, self.estimates, self.verdicts):
            base = self.baselines[prior.name]
            values = {
                **status_head(e, v, base),
                "method": OUTPUT_ONLY,
                "baseline_source": base.source,
                "baseline_method": self.baseline_method or base.source,
                "baseline_sigma_hz": _fmt(base.sigma_hz),
                "prior_hz": _fmt(prior.frequency_hz),
                "averaged_time_s": _fmt(e.averaged_time_s) if e else "0",
            }
            if e is not None and v is not None:
                lines = " ".join(f"{x:.2f}" for x in e.lines_hz)
                values |= fit_values(e, v, {"lines_hz": lines, "speed_mps": _fmt(e.speed_mps)})
                level = status_level(prior.name, e, v, self.detector.levels)
                msg = v.message
            else:
                level, msg = STALE, "waiting for data"
            out.append({"name": prior.name, "level": level, "message": msg, "values": values})
        return out

    def input_values(self) -> dict[str, str]:
        est = self.estimator
        vals = {
            "method": OUTPUT_ONLY,
            "rows": str(self.samples),
            "segments": str(est.segments),
            "pending_segments": str(est.pending),
            "masked_segments": str(est.masked_segments),
            "unknown_speed_segments": str(est.unknown_speed_segments),
            "speed_missing_segments": str(est.speed_missing_segments),
            "inconsistent_speed_segments": str(est.inconsistent_speed_segments),
            "outlier_segments": str(est.outliers.outliers),
            "speed_samples": str(self.speed_samples),
            "speed_buffered": str(est.speed_buffered),
            "speed_dropped_ahead": str(est.speed_dropped_ahead),
            "gaps": str(self.gaps),
            "dropped_partial_segment_samples": str(self.dropped_partial),
            "fits": str(self.fits),
            "resets": str(self.resets),
            "averaged_time_s": _fmt(est.averaged_time_s),
            "last_t": _fmt(self._last_t),
        }
        for reason in sorted(self.rejected):
            vals[f"rejected.{reason}"] = str(self.rejected[reason])
        vals["rejected_rows"] = str(sum(self.rejected.values()))
        return vals

    def report_modes(self) -> list[dict[str, Any]]:
        """report.json ``modes`` (interface.md) with ``method``; no verdict: STALE + reason."""
        out: list[dict[str, Any]] = []
        for prior, e, v in by_mode(self.priors, self.estimates, self.verdicts):
            base = self.baselines[prior.name]
            mode = report_head(prior.name, e, v, base, OUTPUT_ONLY, self.baseline_method)
            mode["lines_hz"] = list(e.lines_hz) if e else []
            if e is not None and math.isfinite(e.speed_mps):
                mode["speed_mps"] = e.speed_mps
            mode |= whirl_report(e)
            if e is None or v is None:
                mode["reason"] = (
                    f"no estimate: {self.samples} rows, {self.estimator.segments} segments"
                )
            elif mode["frequency_hz"] is None or not v.verdict:
                mode["reason"] = v.message if not v.verdict else e.message
                if prior.name not in self.detector.levels or mode["frequency_hz"] is None:
                    mode["status"] = LEVEL_NAMES[3]  # no verdict, or no number: never OK
            out.append(mode)
        return out
