"""Operating conditions of a run (core, no ROS): the ``temperature`` [deg C] and ``speed`` [m/s]
samples, averaged with the weights of the FRF estimate's segments, so that each estimate is
reported with the conditions of the data it used (:class:`ConditionAverager`); and what the FRF
pipeline holds of them (:class:`OperatingConditions`: the averagers, the compensated baseline
at the conditions of each fit, the ratio test f_2 / f_1). Bad samples (not finite, out of
range) are counted, never fatal; a segment without a sample in its span takes the newest sample
not older than ``MAX_AGE_S``, else it counts as missing and the average is over the others.
The baseline itself: :mod:`monitor.baseline`; docs/baselines.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from .baseline import MODES, RATIO, CompensatedBaseline, Expectation
from .detector import (
    LEVEL_NAMES,
    Baseline,
    DetectorConfig,
    ModeEstimate,
    ModeVerdict,
    ShiftDetector,
)

__all__ = ["CONDITIONS", "ConditionAverager", "OperatingConditions"]

#: Condition channels: name -> (report key, unit, lowest, highest accepted value).
CONDITIONS: dict[str, tuple[str, str, float, float]] = {
    "temperature": ("temperature_c", "deg C", -80.0, 200.0),
    "speed": ("speed_mps", "m/s", -150.0, 150.0),
}


def _fmt(v: float | None) -> str:
    return "nan" if v is None or not math.isfinite(v) else f"{v:.9g}"


# --- conditions -------------------------------------------------------------------------------
class ConditionAverager:
    """One condition channel averaged like the FRF's segments (see the module docstring).

    ``push(t, v)`` takes samples (any order; bad ones counted in ``rejected``);
    ``segment(t_end)`` is called for each completed Welch segment ending at ``t_end`` [s] with
    the estimator's forgetting factor ``lam`` (1 = linear); ``value`` is the weighted mean over
    the segments averaged so far (NaN when none had a value).
    """

    #: A segment without a sample of its own takes the newest one up to this old [s].
    MAX_AGE_S = 60.0

    def __init__(self, name: str, segment_s: float, lam: float) -> None:
        self.name = name
        _, self.unit, self.lo, self.hi = CONDITIONS[name]
        self.segment_s = float(segment_s)
        self.lam = float(lam)
        self.samples = 0
        self.rejected: dict[str, int] = {}
        self.missing_segments = 0
        self._t: NDArray[np.float64] = np.empty(0)
        self._v: NDArray[np.float64] = np.empty(0)
        self.reset()

    @property
    def present(self) -> bool:
        """Whether any sample (good or bad) arrived: the topic exists."""
        return self.samples > 0 or bool(self.rejected)

    def reset(self) -> None:
        """Forget the averages (with the FRF estimator's); samples are kept."""
        self._sum = 0.0
        self._wsum = 0.0
        self.segments = 0

    def push(self, t: ArrayLike, v: ArrayLike) -> int:
        """Add samples (``t`` [s] stamps, ``v`` in the channel's unit); returns how many were
        rejected (not finite, or outside [lo, hi]); those are counted by reason."""
        tt = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
        vv = np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
        if tt.size != vv.size:
            raise InputError(f"{self.name}: {tt.size} stamps for {vv.size} values")
        finite = np.isfinite(tt) & np.isfinite(vv)
        inside = finite & (vv >= self.lo) & (vv <= self.hi)
        bad_nf = int(np.count_nonzero(~finite))
        bad_range = int(np.count_nonzero(finite & ~inside))
        for reason, n in (("nonfinite", bad_nf), ("out_of_range", bad_range)):
            if n:
                self.rejected[reason] = self.rejected.get(reason, 0) + n
        if np.any(inside):
            self._t = np.concatenate([self._t, tt[inside]])
            self._v = np.concatenate([self._v, vv[inside]])
            self.samples += int(np.count_nonzero(inside))
        return bad_nf + bad_range

    def segment(self, t_end: float) -> None:
        """Average in the segment (t_end - segment_s, t_end] with the estimator's weight."""
        t0 = t_end - self.segment_s
        inside = (self._t > t0) & (self._t <= t_end)
        if np.any(inside):
            value = float(np.mean(self._v[inside]))
        else:
            before = np.flatnonzero((self._t <= t0) & (self._t >= t0 - self.MAX_AGE_S))
            value = float(self._v[before[np.argmax(self._t[before])]]) if before.size else math.nan
        if math.isnan(value):
            if self.present:
                self.missing_segments += 1
        else:
            lam = self.lam
            self._sum = self._sum + value if lam == 1.0 else lam * self._sum + (1 - lam) * value
            self._wsum = self._wsum + 1.0 if lam == 1.0 else lam * self._wsum + (1 - lam)
        self.segments += 1
        # Bounded memory: keep what later segments can still use.
        keep = self._t > t0 - self.MAX_AGE_S
        if not np.all(keep):
            newest_old = np.flatnonzero(~keep)
            last = newest_old[np.argmax(self._t[newest_old])]
            keep[last] = True
            self._t, self._v = self._t[keep], self._v[keep]

    @property
    def value(self) -> float:
        """Weighted mean over the averaged segments (NaN when none had a value)."""
        return self._sum / self._wsum if self._wsum > 0.0 else math.nan

    def input_values(self) -> dict[str, str]:
        key = CONDITIONS[self.name][0]
        vals = {
            f"{self.name}.samples": str(self.samples),
            f"{self.name}.missing_segments": str(self.missing_segments),
            f"{self.name}.rejected": str(sum(self.rejected.values())),
            key: _fmt(self.value),
        }
        for reason in sorted(self.rejected):
            vals[f"{self.name}.rejected.{reason}"] = str(self.rejected[reason])
        return vals


@dataclass
class OperatingConditions:
    """What the FRF monitor pipeline holds for issue-12 features: the condition averagers, the
    compensated baseline (if any) and the ratio test. The pipeline calls :meth:`segment` per
    completed Welch segment, :meth:`before_verdicts` at each fit (it sets the detector's
    baselines at the conditions) and :meth:`after_verdicts` (the ratio verdict)."""

    segment_s: float
    lam: float
    detector_config: DetectorConfig
    baselines: Mapping[str, Baseline]
    compensated: CompensatedBaseline | None = None
    channels: dict[str, ConditionAverager] = field(default_factory=dict)
    expectations: dict[str, Expectation] = field(default_factory=dict)
    ratio_verdict: ModeVerdict | None = None
    ratio_value: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self.channels = {n: ConditionAverager(n, self.segment_s, self.lam) for n in CONDITIONS}
        self._ratio_detector = ShiftDetector({}, self.detector_config)
        self.current: dict[str, Baseline] = dict(self.baselines)
        if self.compensated is not None:
            self.current, self.expectations = self.compensated.baselines_at(None, None)

    def push(self, name: str, t: ArrayLike, v: ArrayLike) -> int:
        """Condition samples of channel ``name`` ("temperature" [deg C], "speed" [m/s])."""
        return self.channels[name].push(t, v)

    def segment(self, t_end: float) -> None:
        for ch in self.channels.values():
            ch.segment(t_end)

    def reset(self) -> None:
        for ch in self.channels.values():
            ch.reset()
        self._ratio_detector.levels.clear()
        self.ratio_verdict, self.ratio_value = None, None

    def value(self, name: str) -> float | None:
        """The averaged condition (None when its topic never arrived or had no good value)."""
        ch = self.channels[name]
        v = ch.value
        return v if ch.present and math.isfinite(v) else None

    def before_verdicts(self, detector: ShiftDetector) -> None:
        """Set the detector's baselines to the compensated expectation at the conditions."""
        if self.compensated is None:
            return
        self.current, self.expectations = self.compensated.baselines_at(
            self.value("temperature"), self.value("speed")
        )
        detector.baselines = self.current

    def expected_ratio(self) -> Expectation | None:
        if self.compensated is not None:
            return self.expectations.get(RATIO)
        b1, b2 = (self.baselines.get(n) for n in MODES)
        if b1 is None or b2 is None or b1.source != "report" or b2.source != "report":
            return None
        if not (b1.sigma_hz > 0.0 and b2.sigma_hz > 0.0):
            return None
        q = b2.frequency_hz / b1.frequency_hz
        return Expectation(
            q, q * math.hypot(b1.sigma_hz / b1.frequency_hz, b2.sigma_hz / b2.frequency_hz)
        )

    def after_verdicts(self, estimates: Sequence[ModeEstimate]) -> None:
        """The ratio verdict f_2 / f_1 vs its baseline (report or compensated)."""
        exp = self.expected_ratio()
        by = {e.name: e for e in estimates}
        e1, e2 = by.get(MODES[0]), by.get(MODES[1])
        if exp is None or e1 is None or e2 is None:
            self.ratio_verdict = None
            return
        self._ratio_detector.baselines = {
            RATIO: Baseline(exp.value, exp.sigma, "compensated" if self.compensated else "report")
        }
        ok = e1.ok and e2.ok and math.isfinite(e1.frequency_hz) and math.isfinite(e2.frequency_hz)
        q = e2.frequency_hz / e1.frequency_hz if ok else math.nan
        sq = q * math.hypot(e1.sigma_hz / e1.frequency_hz, e2.sigma_hz / e2.frequency_hz)
        msg = "" if ok else (e1.message if not e1.ok else e2.message)
        est = ModeEstimate(
            RATIO, q, sq, math.nan, math.nan, min(e1.coherence, e2.coherence), e1.source,
            (math.nan, math.nan), 0, math.nan, min(e1.averaged_time_s, e2.averaged_time_s),
            e1.t, ok, msg,
        )  # fmt: skip
        self.ratio_value = (q, sq)
        self.ratio_verdict = self._ratio_detector.update(est)

    # --- outputs ------------------------------------------------------------------------------
    def note(self, name: str) -> str:
        e = self.expectations.get(name)
        return e.note if e is not None else ""

    def message(self, name: str, message: str) -> str:
        """A mode's status message, with the conditions of a compensated verdict."""
        if self.compensated is None or not message or message.startswith("no verdict"):
            return message
        t = self.value("temperature")
        out = message + (f" at {t:.1f} C" if t is not None else "")
        note = self.note(name)
        return f"{out} ({note})" if note else out

    @property
    def level(self) -> int:
        """The ratio verdict's level (0 without one)."""
        v = self.ratio_verdict
        return v.level if v is not None else 0

    def mode_values(self, name: str) -> dict[str, str]:
        """Extra KeyValues of a mode status: the conditions and the baseline's state."""
        out: dict[str, str] = {}
        for ch in CONDITIONS:
            if self.channels[ch].present:
                out[CONDITIONS[ch][0]] = _fmt(self.value(ch))
        if self.compensated is not None:
            e = self.expectations.get(name)
            out["baseline_extrapolated"] = "yes" if e is not None and e.extrapolated else "no"
            out["baseline_note"] = self.note(name)
        return out

    def report_values(self, name: str | None = None) -> dict[str, Any]:
        """Extra keys of each report.json mode: temperature_c, speed_mps when present; with a
        compensated baseline, the mode's baseline_sigma_hz and baseline_note."""
        out: dict[str, Any] = {}
        for ch in CONDITIONS:
            if self.channels[ch].present:
                v = self.value(ch)
                out[CONDITIONS[ch][0]] = None if v is None else round(v, 9)
        if self.compensated is not None and name is not None and name in self.current:
            out["baseline_sigma_hz"] = self.current[name].sigma_hz
            out["baseline_note"] = self.note(name)
        return out

    def input_values(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for ch in self.channels.values():
            if ch.present:
                out |= ch.input_values()
        return out

    def ratio_status(self) -> dict[str, Any] | None:
        """The ratio's status dict (as a mode status), None without a ratio baseline."""
        exp = self.expected_ratio()
        if exp is None:
            return None
        v = self.ratio_verdict
        q, sq = self.ratio_value if self.ratio_value else (math.nan, math.nan)
        values = {
            "ratio": _fmt(q),
            "sigma": _fmt(sq),
            "baseline_ratio": _fmt(exp.value),
            "baseline_sigma": _fmt(exp.sigma),
            "shift_percent": _fmt(v.shift_percent if v else math.nan),
            "z": _fmt(v.z if v else math.nan),
            "baseline_source": "compensated" if self.compensated else "report",
        }
        if v is None:
            return {"name": RATIO, "level": 0, "message": "waiting for data", "values": values,
                    "verdict": False}  # fmt: skip
        if v.verdict:
            words = {0: "within", 1: "shift", 2: "large shift"}[v.level]
            msg = (f"{words}: ratio {q:.6f} vs {values['baseline_source']} {exp.value:.6f} "
                   f"({v.shift_percent:+.3f} %, {v.z:.1f} sigma)")  # fmt: skip
        else:
            msg = v.message
        return {"name": RATIO, "level": v.level, "message": msg, "values": values,
                "verdict": v.verdict or RATIO in self._ratio_detector.levels}  # fmt: skip

    def ratio_report(self) -> dict[str, Any] | None:
        st = self.ratio_status()
        if st is None:
            return None

        def num(s: str) -> float | None:
            x = float(s)
            return x if math.isfinite(x) else None

        vals = st["values"]
        return {
            "name": RATIO,
            "definition": "mode_2 / mode_1",
            "value": num(vals["ratio"]),
            "sigma": num(vals["sigma"]),
            "baseline": num(vals["baseline_ratio"]),
            "baseline_sigma": num(vals["baseline_sigma"]),
            "shift_percent": num(vals["shift_percent"]),
            "status": LEVEL_NAMES[st["level"]] if st["verdict"] else LEVEL_NAMES[3],
            "message": st["message"],
        }
