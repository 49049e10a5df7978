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

__all__ = [
    "CONDITIONS",
    "MAX_INCONSISTENT_FRACTION",
    "MAX_MISSING_FRACTION",
    "MAX_SPEED_RATE_MPS2",
    "SPEED_MAX_AGE_S",
    "SPEED_SPREAD_FLOOR_MPS",
    "ConditionAverager",
    "OperatingConditions",
    "speed_unreliable_reason",
]

#: The fastest a rail vehicle's speed changes [m/s^2]: service braking and traction stay below
#: 1.5, emergency braking about 3; 5 leaves room for a measured speed's noise. A speed that
#: moves faster within one segment is not a speed (a flapping or corrupt source).
MAX_SPEED_RATE_MPS2 = 5.0
#: Spread [m/s] of a speed reading always accepted within one segment (quantisation, noise).
SPEED_SPREAD_FLOOR_MPS = 1.0
#: Share of the averaged weight with an inconsistent speed above which no verdict is given.
MAX_INCONSISTENT_FRACTION = 0.1
#: Share of the averaged weight without a speed (the speed topic seen, then silent) above which
#: no verdict is given: the whirl pairs would be fitted at a speed the wheelset may have left.
MAX_MISSING_FRACTION = 0.1
#: A segment without a speed sample of its own takes the newest one up to this old [s] (the
#: output-only estimator's ``oma.speed_horizon_s`` default): in 2 s of service braking the speed
#: changes by 3 m/s, and mode_2's whirl fit moves by about 0.03 Hz per km/h.
SPEED_MAX_AGE_S = 2.0

#: Condition channels: name -> (report key, unit, lowest, highest accepted value).
CONDITIONS: dict[str, tuple[str, str, float, float]] = {
    "temperature": ("temperature_c", "deg C", -80.0, 200.0),
    "speed": ("speed_mps", "m/s", -150.0, 150.0),
}


def speed_unreliable_reason(
    segment_s: float,
    inconsistent: tuple[float, int, tuple[float, float] | None],
    missing: tuple[float, int],
    max_age_s: float,
) -> str | None:
    """The no-verdict reason of an averaged speed (both methods), or None: more than
    :data:`MAX_INCONSISTENT_FRACTION` of the average's weight with a speed that spread beyond
    what a vehicle can do within a segment (``inconsistent``: that share, the segments, the
    last spread), else more than :data:`MAX_MISSING_FRACTION` without a speed sample within
    ``max_age_s`` after the speed topic was seen (``missing``: that share, the segments)."""
    frac, n_bad, spread = inconsistent
    if frac > MAX_INCONSISTENT_FRACTION and spread is not None:
        lo, hi = spread
        allowed = MAX_SPEED_RATE_MPS2 * segment_s + SPEED_SPREAD_FLOOR_MPS
        return (
            f"speed inconsistent: {lo:.1f}-{hi:.1f} m/s within one {segment_s:g} s segment "
            f"(more than {allowed:.1f} m/s) in {100.0 * frac:.0f} % of the average, {n_bad} "
            "segments"
        )
    frac, n_missing = missing
    if frac <= MAX_MISSING_FRACTION:
        return None
    return (
        f"speed unknown in {100.0 * frac:.0f} % of the average ({n_missing} segments without a "
        f"speed sample within {max_age_s:g} s: the speed topic was seen, then went silent)"
    )


def _fmt(v: float | None) -> str:
    return "nan" if v is None or not math.isfinite(v) else f"{v:.9g}"


# --- conditions -------------------------------------------------------------------------------
class ConditionAverager:
    """One condition channel averaged like the FRF's segments (see the module docstring).

    ``push(t, v)`` takes samples (any order; bad ones counted in ``rejected``);
    ``segment(t_end)`` is called for each completed Welch segment ending at ``t_end`` [s] with
    the estimator's forgetting factor ``lam`` (1 = linear); ``value`` is the weighted mean over
    the segments averaged so far (NaN when none had a value).

    ``speed`` is averaged as its magnitude |v|: the whirl pair and the frequencies depend on
    the spin rate, not on the direction of travel (docs/rotation.md). A segment over which the
    speed spreads by more than a rail vehicle can change it (:data:`MAX_SPEED_RATE_MPS2` over
    the segment, plus :data:`SPEED_SPREAD_FLOOR_MPS`) has no speed: it is counted as
    ``inconsistent_segments`` and its weight kept in :attr:`inconsistent_fraction`. A segment
    without a sample of its own takes the newest one up to :attr:`max_age_s` old (speed:
    :data:`SPEED_MAX_AGE_S`); without one, once the topic was seen, it is counted as
    ``missing_segments`` and its weight kept in :attr:`missing_fraction`.

    Memory is bounded (:data:`KEEP_S`, :data:`MAX_SAMPLES`) whether or not segments complete.
    """

    #: A segment without a sample of its own takes the newest one up to this old [s].
    MAX_AGE_S = 60.0
    #: How far [s] condition samples may run ahead of the data they are averaged with (the live
    #: topics lead the signals by the pairing horizon and the transport; the replay feeds them
    #: :data:`REPLAY_LEAD_S` ahead): samples older than the newest by more than MAX_AGE_S +
    #: segment_s + LEAD_S can serve no later segment and are dropped.
    LEAD_S = 120.0
    #: At most this many samples are kept (the newest): 2 MB; 700 Hz over the kept window.
    MAX_SAMPLES = 2**17

    def __init__(self, name: str, segment_s: float, lam: float) -> None:
        self.name = name
        _, self.unit, self.lo, self.hi = CONDITIONS[name]
        self.segment_s = float(segment_s)
        self.lam = float(lam)
        self.samples = 0
        self.rejected: dict[str, int] = {}
        self.missing_segments = 0
        self.inconsistent_segments = 0
        self.dropped = 0  # samples dropped by the memory bound
        self.spread: tuple[float, float] | None = None  # the last inconsistent segment's
        self._t: NDArray[np.float64] = np.empty(0)
        self._v: NDArray[np.float64] = np.empty(0)
        self._recent: list[float] = []  # stamps of the newest pushes (the bound's reference)
        self._pruned_at = 0
        self.reset()

    @property
    def keep_s(self) -> float:
        """Data time [s] behind the newest sample that is kept."""
        return self.MAX_AGE_S + self.segment_s + self.LEAD_S

    @property
    def buffered(self) -> int:
        """Samples held now."""
        return int(self._t.size)

    @property
    def present(self) -> bool:
        """Whether any sample (good or bad) arrived: the topic exists."""
        return self.samples > 0 or bool(self.rejected)

    def reset(self) -> None:
        """Forget the averages (with the FRF estimator's); samples are kept."""
        self._sum = 0.0
        self._wsum = 0.0
        self._wall = 0.0
        self._wbad = 0.0
        self._wmiss = 0.0
        self.segments = 0

    def accepts(self, t: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Which samples are usable: finite stamp and value within [lo, hi]."""
        with np.errstate(invalid="ignore"):
            return np.isfinite(t) & np.isfinite(v) & (v >= self.lo) & (v <= self.hi)

    def push(self, t: ArrayLike, v: ArrayLike) -> int:
        """Add samples (``t`` [s] stamps, ``v`` in the channel's unit); returns how many were
        rejected (not finite, or outside [lo, hi]); those are counted by reason."""
        tt = np.atleast_1d(np.asarray(t, dtype=float)).reshape(-1)
        vv = np.atleast_1d(np.asarray(v, dtype=float)).reshape(-1)
        if tt.size != vv.size:
            raise InputError(f"{self.name}: {tt.size} stamps for {vv.size} values")
        finite = np.isfinite(tt) & np.isfinite(vv)
        inside = self.accepts(tt, vv)
        bad_nf = int(np.count_nonzero(~finite))
        bad_range = int(np.count_nonzero(finite & ~inside))
        for reason, n in (("nonfinite", bad_nf), ("out_of_range", bad_range)):
            if n:
                self.rejected[reason] = self.rejected.get(reason, 0) + n
        if np.any(inside):
            good_t, good_v = tt[inside], vv[inside]
            if self.name == "speed":
                good_v = np.abs(good_v)
            self._t = np.concatenate([self._t, good_t])
            self._v = np.concatenate([self._v, good_v])
            self.samples += int(good_t.size)
            self._recent = [*self._recent, *good_t[-9:].tolist()][-9:]
            if self._t.size > max(1024, 2 * self._pruned_at):
                self._bound()
        return bad_nf + bad_range

    def _bound(self) -> None:
        """Drop what no later segment can use: samples more than :attr:`keep_s` before the
        newest (the median of the last nine pushed: a stray stamped far ahead moves it not),
        then all but the newest :data:`MAX_SAMPLES`. Run when the buffer doubled since the last
        time (amortised O(1) per sample)."""
        ref = float(np.median(self._recent))
        keep = self._t >= ref - self.keep_s
        if not np.all(keep):
            old = np.flatnonzero(~keep)
            keep[old[np.argmax(self._t[old])]] = True  # the newest older one (MAX_AGE_S rule)
        if np.count_nonzero(keep) > self.MAX_SAMPLES:
            idx = np.flatnonzero(keep)
            cut = np.argsort(self._t[idx], kind="stable")[: idx.size - self.MAX_SAMPLES]
            keep[idx[cut]] = False
        n = int(np.count_nonzero(keep))
        self.dropped += self._t.size - n
        if n < self._t.size:
            self._t, self._v = self._t[keep], self._v[keep]
        self._pruned_at = n

    def allowed_spread(self) -> float:
        """The largest speed spread [m/s] one segment can hold (speed channel)."""
        return MAX_SPEED_RATE_MPS2 * self.segment_s + SPEED_SPREAD_FLOOR_MPS

    def segment(self, t_end: float) -> None:
        """Average in the segment (t_end - segment_s, t_end] with the estimator's weight."""
        t0 = t_end - self.segment_s
        inside = (self._t > t0) & (self._t <= t_end)
        bad = False
        if np.any(inside):
            vals = self._v[inside]
            value = float(np.mean(vals))
            if self.name == "speed":
                lo, hi = float(vals.min()), float(vals.max())
                if hi - lo > self.allowed_spread():
                    bad, value = True, math.nan
                    self.inconsistent_segments += 1
                    self.spread = (lo, hi)
        else:
            before = np.flatnonzero((self._t <= t0) & (self._t >= t0 - self.max_age_s))
            value = float(self._v[before[np.argmax(self._t[before])]]) if before.size else math.nan
        missing = 0.0
        if math.isnan(value):
            if self.present and not bad:
                self.missing_segments += 1
                missing = 1.0
        else:
            lam = self.lam
            self._sum = self._sum + value if lam == 1.0 else lam * self._sum + (1 - lam) * value
            self._wsum = self._wsum + 1.0 if lam == 1.0 else lam * self._wsum + (1 - lam)
        lam = self.lam
        b = 1.0 if bad else 0.0
        self._wall = self._wall + 1.0 if lam == 1.0 else lam * self._wall + (1 - lam)
        self._wbad = self._wbad + b if lam == 1.0 else lam * self._wbad + (1 - lam) * b
        self._wmiss = (
            self._wmiss + missing if lam == 1.0 else lam * self._wmiss + (1 - lam) * missing
        )
        self.segments += 1
        # Bounded memory: keep what later segments can still use.
        keep = self._t > t0 - self.MAX_AGE_S
        if not np.all(keep):
            newest_old = np.flatnonzero(~keep)
            last = newest_old[np.argmax(self._t[newest_old])]
            keep[last] = True
            self._t, self._v = self._t[keep], self._v[keep]

    @property
    def max_age_s(self) -> float:
        """How old [s] a sample may be to stand for a segment without one of its own."""
        return SPEED_MAX_AGE_S if self.name == "speed" else self.MAX_AGE_S

    @property
    def missing_fraction(self) -> float:
        """Share of the averaged segments' weight without a value once the topic was seen."""
        return self._wmiss / self._wall if self._wall > 0.0 else 0.0

    @property
    def inconsistent_fraction(self) -> float:
        """Share of the averaged segments' weight whose speed was inconsistent (0..1)."""
        return self._wbad / self._wall if self._wall > 0.0 else 0.0

    @property
    def value(self) -> float:
        """Weighted mean over the averaged segments (NaN when none had a value)."""
        return self._sum / self._wsum if self._wsum > 0.0 else math.nan

    def input_values(self) -> dict[str, str]:
        key = CONDITIONS[self.name][0]
        vals = {
            f"{self.name}.samples": str(self.samples),
            f"{self.name}.buffered": str(self.buffered),
            f"{self.name}.dropped": str(self.dropped),
            f"{self.name}.missing_segments": str(self.missing_segments),
            f"{self.name}.rejected": str(sum(self.rejected.values())),
            key: _fmt(self.value),
        }
        if self.name == "speed":
            vals["speed.inconsistent_segments"] = str(self.inconsistent_segments)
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

    def speed_unreliable(self) -> str | None:
        """Why the averaged speed cannot be trusted, or None: too much of the average had a
        speed that spread beyond what a vehicle can do within a segment, or had none after the
        topic was seen (:func:`speed_unreliable_reason`)."""
        ch = self.channels["speed"]
        if not ch.present:
            return None
        return speed_unreliable_reason(
            ch.segment_s,
            (ch.inconsistent_fraction, ch.inconsistent_segments, ch.spread),
            (ch.missing_fraction, ch.missing_segments),
            ch.max_age_s,
        )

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
            words = {0: "within", 1: "shift", 2: "large shift"}
            raw = self._ratio_detector.raw_levels.get(RATIO, v.level)  # latch, k of n
            head = words[v.level]
            if v.level > raw:
                head = f"large shift latched until reset; now {words[raw]}"
            msg = (f"{head}: ratio {q:.6f} vs {values['baseline_source']} {exp.value:.6f} "
                   f"({v.shift_percent:+.3f} %, {v.z:.1f} sigma)")  # fmt: skip
            if v.level < raw and "; " in v.message:  # not yet raised: k of n
                msg += "; " + v.message.split("; ", 1)[1]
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
