"""Operating conditions and temperature-compensated baselines (core, no ROS).

A wheelset's bending frequencies move with the axle's temperature: steel's Young's modulus
falls by about 0.026 %/K, the frequencies (which go as sqrt(E)) by about 0.013 %/K, so that
-20 to +40 C is 0.8 %, more than the 0.5 % the monitor is there to find. As in structural
health monitoring of bridges (Peeters & De Roeck's Z24, Sohn's Alamosa Canyon, Magalhaes and
Cunha), the healthy frequencies are modelled as a function of the measured conditions and the
residual is tested.

Conditions (:class:`OperatingConditions`): the ``temperature`` [deg C] and ``speed`` [m/s]
samples, averaged with the weights of the FRF estimate's segments, so that each estimate is
reported with the conditions of the data it used. Bad samples (not finite, out of range) are
counted, never fatal; a segment without a sample in its span takes the newest sample not older
than ``MAX_AGE_S``, else it counts as missing and the average is over the others.

Baseline (:func:`fit_baseline`, :class:`CompensatedBaseline`): per quantity q (``mode_1``,
``mode_2``, and the ratio ``ratio`` = f_2 / f_1),

    q = q0 + beta (T - T_ref) [+ kappa (v - v_ref)],

a weighted least-squares fit over the commissioning reports (each weighted by 1 / sigma^2, its
own uncertainty plus the temperature reading's, ``beta sigma_T``) with a Gaussian prior on beta:
``-0.013 %/K x q`` with a relative standard uncertainty of 50 % for the frequencies, 0 with
0.0013 %/K for the ratio (a uniform change of E leaves it unchanged). So two reports (even at
one temperature) already give a usable baseline, and more refine it. The speed term is fitted
only when every report has a speed, there are at least four and they span 5 m/s; its prior is
0 with 0.1 % per m/s. The posterior covariance is scaled by the Birge ratio chi2 / dof when that
exceeds 1 (scatter the reports' sigmas do not explain).

Prediction at the run's conditions: ``expected`` with ``sigma^2 = x C x^T + (beta sigma_T)^2``;
outside the commissioning range the prediction is an extrapolation and says so; without a
temperature it is taken at the middle of the range with the spread of the whole range
(uniform) added.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..model.simulate import E_TEMPERATURE_COEFFICIENT
from .tracker import Baseline, DetectorConfig, ModeEstimate, ModeVerdict, ShiftDetector

__all__ = [
    "BASELINE_FORMAT",
    "CONDITIONS",
    "FREQUENCY_TEMPERATURE_COEFFICIENT",
    "CommissioningReport",
    "CompensatedBaseline",
    "ConditionAverager",
    "Expectation",
    "OperatingConditions",
    "QuantityFit",
    "fit_baseline",
    "load_baseline",
    "read_report",
    "report_ratio",
]

#: ``format`` of a compensated baseline file.
BASELINE_FORMAT = "wheelset_monitor.compensated_baseline"
BASELINE_VERSION = 1
#: (df/dT) / f [1/K] of a bending frequency: half that of E.
FREQUENCY_TEMPERATURE_COEFFICIENT = 0.5 * E_TEMPERATURE_COEFFICIENT
#: Relative standard uncertainty of the prior on beta (frequencies).
PRIOR_RELATIVE_SIGMA = 0.5
#: Standard uncertainty of the ratio's temperature coefficient [1/K, relative to the ratio].
RATIO_PRIOR_SIGMA_PER_K = 0.1 * abs(FREQUENCY_TEMPERATURE_COEFFICIENT)
#: Prior standard uncertainty of the speed coefficient [1/(m/s), relative to the quantity].
SPEED_PRIOR_SIGMA_PER_MPS = 1e-3
#: Default standard uncertainty [K] of a temperature reading as the axle's temperature.
DEFAULT_TEMPERATURE_SIGMA_K = 1.0
#: The speed term needs this many reports with a speed, spanning this much [m/s].
SPEED_MIN_REPORTS, SPEED_MIN_SPAN_MPS = 4, 5.0
#: Mode names and the ratio quantity.
MODES: tuple[str, str] = ("mode_1", "mode_2")
RATIO = "ratio"

#: The fastest a rail vehicle's speed changes [m/s^2]: service braking and traction stay below
#: 1.5, emergency braking about 3; 5 leaves room for a measured speed's noise. A speed that
#: moves faster within one segment is not a speed (a flapping or corrupt source).
MAX_SPEED_RATE_MPS2 = 5.0
#: Spread [m/s] of a speed reading always accepted within one segment (quantisation, noise).
SPEED_SPREAD_FLOOR_MPS = 1.0
#: Share of the averaged weight with an inconsistent speed above which no verdict is given.
MAX_INCONSISTENT_FRACTION = 0.1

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

    ``speed`` is averaged as its magnitude |v|: the whirl pair and the frequencies depend on
    the spin rate, not on the direction of travel (docs/rotation.md). A segment over which the
    speed spreads by more than a rail vehicle can change it (:data:`MAX_SPEED_RATE_MPS2` over
    the segment, plus :data:`SPEED_SPREAD_FLOOR_MPS`) has no speed: it is counted as
    ``inconsistent_segments`` and its weight kept in :attr:`inconsistent_fraction`.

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
            before = np.flatnonzero((self._t <= t0) & (self._t >= t0 - self.MAX_AGE_S))
            value = float(self._v[before[np.argmax(self._t[before])]]) if before.size else math.nan
        if math.isnan(value):
            if self.present and not bad:
                self.missing_segments += 1
        else:
            lam = self.lam
            self._sum = self._sum + value if lam == 1.0 else lam * self._sum + (1 - lam) * value
            self._wsum = self._wsum + 1.0 if lam == 1.0 else lam * self._wsum + (1 - lam)
        lam = self.lam
        b = 1.0 if bad else 0.0
        self._wall = self._wall + 1.0 if lam == 1.0 else lam * self._wall + (1 - lam)
        self._wbad = self._wbad + b if lam == 1.0 else lam * self._wbad + (1 - lam) * b
        self.segments += 1
        # Bounded memory: keep what later segments can still use.
        keep = self._t > t0 - self.MAX_AGE_S
        if not np.all(keep):
            newest_old = np.flatnonzero(~keep)
            last = newest_old[np.argmax(self._t[newest_old])]
            keep[last] = True
            self._t, self._v = self._t[keep], self._v[keep]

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


# --- commissioning reports ----------------------------------------------------------------------
def _read_json(path: Path, what: str) -> Any:
    """A JSON file read with the report reader's limits (size, depth, number length)."""
    from .report import read_json_file

    return read_json_file(path, what)


def _number(x: Any) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return None
    return float(x)


@dataclass(frozen=True)
class CommissioningReport:
    """What a baseline needs of one report.json: the wheelset, the method, and per mode
    (frequency_hz, sigma_hz, temperature_c, speed_mps or None)."""

    path: str
    wheelset_id: str
    method: str
    modes: Mapping[str, tuple[float, float, float, float | None]]

    @property
    def temperature_c(self) -> float:
        return float(np.mean([m[2] for m in self.modes.values()]))

    @property
    def speed_mps(self) -> float | None:
        v = [m[3] for m in self.modes.values()]
        return (
            None if any(x is None for x in v) else float(np.mean([x for x in v if x is not None]))
        )


def read_report(path: str | Path, names: Sequence[str] = MODES) -> CommissioningReport:
    """A commissioning report.json; :class:`InputError` naming the file and field at fault."""
    p = Path(path)
    doc = _read_json(p, "report")
    if not isinstance(doc, Mapping) or not isinstance(doc.get("modes"), list):
        raise InputError(f"report {p}: field 'modes' missing or not a list")
    ws = doc.get("wheelset")
    wid = ws.get("id") if isinstance(ws, Mapping) else None
    if not isinstance(wid, str) or not wid:
        raise InputError(f"report {p}: field 'wheelset.id' missing (a report of replay names it)")
    by_name = {m.get("name"): m for m in doc["modes"] if isinstance(m, Mapping)}
    modes: dict[str, tuple[float, float, float, float | None]] = {}
    methods = set()
    for name in names:
        m = by_name.get(name)
        if m is None:
            raise InputError(f"report {p}: no mode named {name!r} in 'modes'")
        f, s = _number(m.get("frequency_hz")), _number(m.get("sigma_hz"))
        if f is None or f <= 0.0:
            raise InputError(f"report {p}: modes[{name}].frequency_hz invalid: "
                             f"{m.get('frequency_hz')!r}")  # fmt: skip
        if s is None or s <= 0.0:
            raise InputError(f"report {p}: modes[{name}].sigma_hz invalid: {m.get('sigma_hz')!r}")
        t = _number(m.get("temperature_c"))
        if t is None:
            raise InputError(
                f"report {p}: modes[{name}].temperature_c missing or invalid "
                f"({m.get('temperature_c')!r}): the run had no usable 'temperature' topic"
            )
        v = _number(m.get("speed_mps"))
        modes[name] = (f, s, t, v)
        methods.add(str(m.get("method", "frf")))
    if len(methods) != 1:
        raise InputError(f"report {p}: modes estimated by different methods {sorted(methods)}")
    return CommissioningReport(str(p), wid, methods.pop(), modes)


def report_ratio(r: CommissioningReport) -> tuple[float, float]:
    """(f_2 / f_1, its standard uncertainty) of a report (the modes' errors independent)."""
    f1, s1 = r.modes[MODES[0]][:2]
    f2, s2 = r.modes[MODES[1]][:2]
    q = f2 / f1
    return q, q * math.hypot(s1 / f1, s2 / f2)


# --- the fit --------------------------------------------------------------------------------
@dataclass(frozen=True)
class Expectation:
    """The baseline's prediction of one quantity at given conditions: ``value``, ``sigma``
    (same unit), ``note`` ("" inside the commissioning range, else what was extrapolated)."""

    value: float
    sigma: float
    note: str = ""

    @property
    def extrapolated(self) -> bool:
        return bool(self.note)


@dataclass(frozen=True)
class QuantityFit:
    """The fit of one quantity: ``terms`` ("q0", "beta" [/K], optionally "kappa" [/(m/s)]),
    ``coefficients``, ``covariance`` (posterior, Birge-scaled), ``chi2`` and ``dof``, ``unit``,
    the prior (``prior_mean``, ``prior_sigma`` of each term; None = none) and the residuals
    per report (value - fit, and in units of each report's sigma)."""

    name: str
    unit: str
    terms: tuple[str, ...]
    coefficients: tuple[float, ...]
    covariance: tuple[tuple[float, ...], ...]
    chi2: float
    dof: int
    birge: float
    prior_mean: tuple[float | None, ...]
    prior_sigma: tuple[float | None, ...]
    residuals: tuple[float, ...]
    normalised_residuals: tuple[float, ...]

    @property
    def beta(self) -> float:
        return self.coefficients[1]

    def sigma_of(self, term: str) -> float:
        i = self.terms.index(term)
        return math.sqrt(max(self.covariance[i][i], 0.0))

    def row(self, dt: float, dv: float) -> NDArray[np.float64]:
        return np.array([1.0, dt, dv][: len(self.terms)])


@dataclass(frozen=True)
class CompensatedBaseline:
    """A temperature-compensated baseline (module docstring); JSON via :meth:`to_dict`."""

    wheelset_id: str
    method: str
    reference_temperature_c: float
    reference_speed_mps: float
    temperature_sigma_k: float
    temperature_range_c: tuple[float, float]
    speed_range_mps: tuple[float, float] | None
    fits: Mapping[str, QuantityFit]
    reports: tuple[Mapping[str, Any], ...] = ()
    source_path: str = ""

    # --- prediction ---------------------------------------------------------------------------
    def expected(
        self, name: str, temperature_c: float | None, speed_mps: float | None = None
    ) -> Expectation:
        """The expected value of ``name`` (mode_1, mode_2, ratio) at the conditions."""
        fit = self.fits[name]
        lo, hi = self.temperature_range_c
        notes = []
        extra = 0.0
        if temperature_c is None or not math.isfinite(temperature_c):
            t = 0.5 * (lo + hi)
            extra += (fit.beta * (hi - lo)) ** 2 / 12.0
            notes.append(f"no temperature: expected over the commissioning range "
                         f"{lo:.1f}..{hi:.1f} C")  # fmt: skip
        else:
            t = float(temperature_c)
            if t < lo:
                notes.append(f"extrapolated {lo - t:.1f} K below the commissioning range "
                             f"{lo:.1f}..{hi:.1f} C")  # fmt: skip
            elif t > hi:
                notes.append(f"extrapolated {t - hi:.1f} K above the commissioning range "
                             f"{lo:.1f}..{hi:.1f} C")  # fmt: skip
        dv = 0.0
        if "kappa" in fit.terms and self.speed_range_mps is not None:
            vlo, vhi = self.speed_range_mps
            kappa = fit.coefficients[2]
            if speed_mps is None or not math.isfinite(speed_mps):
                dv = 0.5 * (vlo + vhi) - self.reference_speed_mps
                extra += (kappa * (vhi - vlo)) ** 2 / 12.0
                notes.append(f"no speed: expected over {vlo:.1f}..{vhi:.1f} m/s")
            else:
                dv = float(speed_mps) - self.reference_speed_mps
                if not vlo - 0.5 <= speed_mps <= vhi + 0.5:
                    notes.append(f"speed {speed_mps:.1f} m/s extrapolated beyond the "
                                 f"commissioning range {vlo:.1f}..{vhi:.1f} m/s")  # fmt: skip
        x = fit.row(t - self.reference_temperature_c, dv)
        cov = np.asarray(fit.covariance)
        value = float(x @ np.asarray(fit.coefficients))
        var = float(x @ cov @ x) + (fit.beta * self.temperature_sigma_k) ** 2 + extra
        return Expectation(value, math.sqrt(max(var, 0.0)), "; ".join(notes))

    def baselines_at(
        self, temperature_c: float | None, speed_mps: float | None = None
    ) -> tuple[dict[str, Baseline], dict[str, Expectation]]:
        """The modes' baselines (source "compensated") at the conditions, and the expectations
        of every quantity (the modes and the ratio)."""
        exp = {n: self.expected(n, temperature_c, speed_mps) for n in self.fits}
        return {
            n: Baseline(exp[n].value, exp[n].sigma, "compensated") for n in MODES if n in exp
        }, exp

    # --- JSON ---------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        def fit_doc(f: QuantityFit) -> dict[str, Any]:
            return {
                "unit": f.unit,
                "terms": list(f.terms),
                "coefficients": list(f.coefficients),
                "sigmas": [f.sigma_of(t) for t in f.terms],
                "covariance": [list(r) for r in f.covariance],
                "chi2": f.chi2,
                "dof": f.dof,
                "birge_ratio": f.birge,
                "prior_mean": list(f.prior_mean),
                "prior_sigma": list(f.prior_sigma),
                "residuals": list(f.residuals),
                "normalised_residuals": list(f.normalised_residuals),
            }

        return {
            "format": BASELINE_FORMAT,
            "version": BASELINE_VERSION,
            "model": "q = q0 + beta (T - T_ref) [+ kappa (v - v_ref)]; ratio = f_2 / f_1",
            "wheelset": {"id": self.wheelset_id},
            "method": self.method,
            "reference": {
                "temperature_c": self.reference_temperature_c,
                "speed_mps": self.reference_speed_mps,
            },
            "temperature_sigma_k": self.temperature_sigma_k,
            "range": {
                "temperature_c": list(self.temperature_range_c),
                "speed_mps": list(self.speed_range_mps) if self.speed_range_mps else None,
            },
            "quantities": {n: fit_doc(f) for n, f in self.fits.items()},
            "reports": [dict(r) for r in self.reports],
        }

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any], where: str = "baseline") -> CompensatedBaseline:
        """Parse :meth:`to_dict`'s output; :class:`InputError` naming the field at fault."""

        def need(cond: bool, fld: str, value: Any) -> Any:
            if not cond:
                raise InputError(f"{where}: field {fld!r} missing or invalid: {value!r}")
            return value

        version = doc.get("version")
        need(version == BASELINE_VERSION, "version", version)
        ws = doc.get("wheelset")
        wid: str = need(
            isinstance(ws, Mapping) and isinstance(ws.get("id"), str) and bool(ws.get("id")),
            "wheelset.id",
            ws.get("id") if isinstance(ws, Mapping) else ws,
        )
        ref: Any = doc.get("reference")
        need(isinstance(ref, Mapping), "reference", ref)
        t_ref: float = need(
            _number(ref.get("temperature_c")) is not None,
            "reference.temperature_c",
            ref.get("temperature_c"),
        )
        v_ref = _number(ref.get("speed_mps")) or 0.0
        sig_t: float = need(
            _number(doc.get("temperature_sigma_k")) is not None
            and doc["temperature_sigma_k"] >= 0.0,
            "temperature_sigma_k",
            doc.get("temperature_sigma_k"),
        )
        rng: Any = doc.get("range")
        need(isinstance(rng, Mapping), "range", rng)
        tr = rng.get("temperature_c")
        ok_tr = isinstance(tr, list) and len(tr) == 2 and all(_number(x) is not None for x in tr)
        need(ok_tr and tr[0] <= tr[1], "range.temperature_c", tr)
        vr = rng.get("speed_mps")
        ok_vr = vr is None or (
            isinstance(vr, list) and len(vr) == 2 and all(_number(x) is not None for x in vr)
        )
        need(ok_vr, "range.speed_mps", vr)
        qs: Any = doc.get("quantities")
        need(isinstance(qs, Mapping), "quantities", qs)
        fits: dict[str, QuantityFit] = {}
        for name in (*MODES, RATIO):
            q = qs.get(name)
            need(isinstance(q, Mapping), f"quantities.{name}", q)
            terms = q.get("terms")
            need(terms in (["q0", "beta"], ["q0", "beta", "kappa"]), f"{name}.terms", terms)
            k = len(terms)
            coef = q.get("coefficients")
            need(
                isinstance(coef, list) and len(coef) == k
                and all(_number(c) is not None for c in coef),
                f"quantities.{name}.coefficients", coef,
            )  # fmt: skip
            cov = q.get("covariance")
            try:
                c = np.asarray(cov, dtype=float)
            except (TypeError, ValueError):
                c = np.empty(0)
            need(
                c.shape == (k, k) and bool(np.all(np.isfinite(c)))
                and bool(np.all(np.linalg.eigvalsh(0.5 * (c + c.T)) >= -1e-12 * np.abs(c).max())),
                f"quantities.{name}.covariance", cov,
            )  # fmt: skip
            # Every other field is checked too: a non-numeric one (dof: [1], prior_mean: 5,
            # birge_ratio: {}) is this file's error, not a traceback later (issue 20).
            unit = q.get("unit", "")
            need(isinstance(unit, str), f"quantities.{name}.unit", unit)
            chi2 = q.get("chi2")
            need(chi2 is None or _number(chi2) is not None, f"quantities.{name}.chi2", chi2)
            dof = q.get("dof", 0)
            need(_number(dof) is not None and dof >= 0 and float(dof).is_integer(),
                 f"quantities.{name}.dof", dof)  # fmt: skip
            birge = q.get("birge_ratio", 1.0)
            need(_number(birge) is not None and birge > 0.0, f"quantities.{name}.birge_ratio",
                 birge)  # fmt: skip
            lists: dict[str, tuple[float | None, ...]] = {}
            for key, length, positive in (("prior_mean", k, False), ("prior_sigma", k, True),
                                          ("residuals", None, False),
                                          ("normalised_residuals", None, False)):  # fmt: skip
                val = q.get(key, [None] * k if length else [])
                ok = (
                    isinstance(val, list)
                    and (length is None or len(val) == length)
                    and all(
                        x is None or (_number(x) is not None and (not positive or x > 0.0))
                        for x in val
                    )
                )
                need(ok, f"quantities.{name}.{key}", val)
                lists[key] = tuple(None if x is None else float(x) for x in val)
            fits[name] = QuantityFit(
                name, unit, tuple(terms), tuple(float(x) for x in coef),
                tuple(tuple(float(x) for x in r) for r in c),
                math.nan if chi2 is None else float(chi2), int(dof), float(birge),
                lists["prior_mean"], lists["prior_sigma"],
                tuple(math.nan if x is None else x for x in lists["residuals"]),
                tuple(math.nan if x is None else x for x in lists["normalised_residuals"]),
            )  # fmt: skip
        reports = doc.get("reports", [])
        return cls(
            wid, str(doc.get("method", "frf")), float(t_ref), float(v_ref), float(sig_t),
            (float(tr[0]), float(tr[1])), (float(vr[0]), float(vr[1])) if vr else None, fits,
            tuple(r for r in reports if isinstance(r, Mapping)) if isinstance(reports, list)
            else (), where,
        )  # fmt: skip

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")


def _fit_quantity(
    name: str,
    unit: str,
    y: NDArray[np.float64],
    s: NDArray[np.float64],
    dt: NDArray[np.float64],
    dv: NDArray[np.float64] | None,
    beta_prior: tuple[float, float],
    kappa_prior: tuple[float, float],
    temperature_sigma_k: float,
) -> QuantityFit:
    cols = [np.ones_like(y), dt] + ([dv] if dv is not None else [])
    X = np.stack(cols, axis=1)
    priors_m: list[float | None] = [None, beta_prior[0]]
    priors_s: list[float | None] = [None, beta_prior[1]]
    if dv is not None:
        priors_m.append(kappa_prior[0])
        priors_s.append(kappa_prior[1])
    s_eff = np.sqrt(s**2 + (beta_prior[0] * temperature_sigma_k) ** 2)
    w = 1.0 / s_eff**2
    A = X.T @ (w[:, None] * X)
    b = X.T @ (w * y)
    for i, (m, sd) in enumerate(zip(priors_m, priors_s, strict=True)):
        if m is not None and sd is not None:
            A[i, i] += 1.0 / sd**2
            b[i] += m / sd**2
    cov = np.linalg.inv(A)
    coef = cov @ b
    res = y - X @ coef
    chi2 = float(np.sum((res / s_eff) ** 2))
    n_prior = 0
    for i, (m, sd) in enumerate(zip(priors_m, priors_s, strict=True)):
        if m is not None and sd is not None:
            chi2 += float(((coef[i] - m) / sd) ** 2)
            n_prior += 1
    dof = int(y.size + n_prior - X.shape[1])
    birge = max(1.0, chi2 / dof) if dof > 0 else 1.0
    cov = cov * birge
    return QuantityFit(
        name, unit, ("q0", "beta", "kappa")[: X.shape[1]], tuple(float(c) for c in coef),
        tuple(tuple(float(x) for x in r) for r in cov), chi2, dof, birge, tuple(priors_m),
        tuple(priors_s), tuple(float(r) for r in res), tuple(float(r) for r in res / s_eff),
    )  # fmt: skip


def fit_baseline(
    reports: Sequence[CommissioningReport],
    temperature_sigma_k: float = DEFAULT_TEMPERATURE_SIGMA_K,
) -> CompensatedBaseline:
    """The compensated baseline of ``reports`` (module docstring). Raises :class:`InputError`
    for fewer than two reports, reports of different wheelsets or methods, or a bad
    ``temperature_sigma_k`` [K]."""
    if len(reports) < 2:
        raise InputError(f"baseline: need at least two commissioning reports, got {len(reports)}")
    if not (math.isfinite(temperature_sigma_k) and 0.0 <= temperature_sigma_k <= 20.0):
        raise InputError(
            f"baseline: temperature sigma must be in [0, 20] K, got {temperature_sigma_k!r}"
        )
    first = reports[0]
    for r in reports[1:]:
        if r.wheelset_id != first.wheelset_id:
            raise InputError(
                f"report {r.path}: wheelset.id {r.wheelset_id!r} differs from "
                f"{first.wheelset_id!r} of {first.path} (one baseline per wheelset)"
            )
        if r.method != first.method:
            raise InputError(
                f"report {r.path}: method {r.method!r} differs from {first.method!r} of "
                f"{first.path} (one baseline per estimation method)"
            )
    temps = np.array([r.temperature_c for r in reports])
    t_ref = round(float(np.mean(temps)), 1)
    speeds = [r.speed_mps for r in reports]
    have_speed = all(v is not None for v in speeds)
    v_arr = np.array([v for v in speeds if v is not None], dtype=float)
    use_speed = (
        have_speed
        and len(reports) >= SPEED_MIN_REPORTS
        and float(np.ptp(v_arr)) >= SPEED_MIN_SPAN_MPS
    )
    v_ref = round(float(np.mean(v_arr)), 1) if use_speed else 0.0
    fits: dict[str, QuantityFit] = {}
    for name in MODES:
        y = np.array([r.modes[name][0] for r in reports])
        s = np.array([r.modes[name][1] for r in reports])
        dt = np.array([r.modes[name][2] for r in reports]) - t_ref
        dv = v_arr - v_ref if use_speed else None
        ybar = float(np.mean(y))
        beta0 = FREQUENCY_TEMPERATURE_COEFFICIENT * ybar
        fits[name] = _fit_quantity(
            name, "Hz", y, s, dt, dv, (beta0, PRIOR_RELATIVE_SIGMA * abs(beta0)),
            (0.0, SPEED_PRIOR_SIGMA_PER_MPS * ybar), temperature_sigma_k,
        )  # fmt: skip
    ratios = np.array([report_ratio(r) for r in reports])
    rbar = float(np.mean(ratios[:, 0]))
    fits[RATIO] = _fit_quantity(
        RATIO, "1", ratios[:, 0], ratios[:, 1], temps - t_ref,
        v_arr - v_ref if use_speed else None, (0.0, RATIO_PRIOR_SIGMA_PER_K * rbar),
        (0.0, SPEED_PRIOR_SIGMA_PER_MPS * rbar), temperature_sigma_k,
    )  # fmt: skip
    docs = []
    for i, r in enumerate(reports):
        docs.append({
            "path": r.path,
            "temperature_c": r.temperature_c,
            "speed_mps": r.speed_mps,
            "modes": {
                n: {"frequency_hz": r.modes[n][0], "sigma_hz": r.modes[n][1],
                    "residual_hz": fits[n].residuals[i],
                    "normalised_residual": fits[n].normalised_residuals[i]}
                for n in MODES
            },
            "ratio": {"value": float(ratios[i, 0]), "sigma": float(ratios[i, 1]),
                      "residual": fits[RATIO].residuals[i]},
        })  # fmt: skip
    return CompensatedBaseline(
        first.wheelset_id, first.method, t_ref, v_ref, float(temperature_sigma_k),
        (float(temps.min()), float(temps.max())),
        (float(v_arr.min()), float(v_arr.max())) if have_speed and v_arr.size else None,
        fits, tuple(docs),
    )  # fmt: skip


def load_baseline(
    path: str | Path, names: Sequence[str] = MODES
) -> dict[str, Baseline] | CompensatedBaseline:
    """A baseline file: a commissioning report.json (its modes' frequency_hz and sigma_hz, as
    :func:`~.tracker.baselines_from_report`) or a compensated baseline (``format``
    :data:`BASELINE_FORMAT`). :class:`InputError` naming the file and field at fault."""
    from .tracker import baselines_from_report

    p = Path(path)
    doc = _read_json(p, "baseline")
    if isinstance(doc, Mapping) and doc.get("format") == BASELINE_FORMAT:
        return CompensatedBaseline.from_dict(doc, f"baseline {p}")
    return baselines_from_report(p, names)


# --- conditions and verdicts in the pipeline ----------------------------------------------------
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
        """Why the averaged speed cannot be trusted (too much of the average had a speed
        that spread beyond what a vehicle can do within a segment), or None."""
        ch = self.channels["speed"]
        frac = ch.inconsistent_fraction
        if not ch.present or frac <= MAX_INCONSISTENT_FRACTION or ch.spread is None:
            return None
        lo, hi = ch.spread
        return (
            f"speed inconsistent: {lo:.1f}-{hi:.1f} m/s within one {ch.segment_s:g} s segment "
            f"(more than {ch.allowed_spread():.1f} m/s) in {100.0 * frac:.0f} % of the average, "
            f"{ch.inconsistent_segments} segments"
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
        from .tracker import LEVEL_NAMES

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
