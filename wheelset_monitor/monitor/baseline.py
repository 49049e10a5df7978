"""Temperature-compensated baselines (core, no ROS; docs/baselines.md).

A wheelset's bending frequencies move with the axle's temperature: steel's Young's modulus
falls by about 0.026 %/K, the frequencies (which go as sqrt(E)) by about 0.013 %/K, so that
-20 to +40 C is 0.8 %, more than the 0.5 % the monitor is there to find. The healthy frequencies
are modelled as a function of the measured conditions and the residual is tested
(:func:`fit_baseline`, :class:`CompensatedBaseline`): per quantity q (``mode_1``, ``mode_2``,
and the ratio ``ratio`` = f_2 / f_1),

    q = q0 + beta (T - T_ref) [+ kappa (v - v_ref)],

a weighted least-squares fit over the commissioning reports with a Gaussian prior on beta
(-0.013 %/K x q, 50 % relative uncertainty, for the frequencies; 0 with 0.0013 %/K for the
ratio); the speed term only when at least four reports with a speed span 5 m/s. The posterior
covariance is scaled by the Birge ratio when it exceeds 1. ``expected`` predicts at the run's
conditions, an extrapolation outside the commissioning range says so. The conditions in a run:
:mod:`monitor.conditions`; reading the reports and baseline files: :mod:`monitor.report`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..config.steel import E_TEMPERATURE_COEFFICIENT
from ..errors import InputError
from .detector import Baseline

__all__ = [
    "BASELINE_FORMAT",
    "FREQUENCY_TEMPERATURE_COEFFICIENT",
    "MODES",
    "RATIO",
    "CommissioningReport",
    "CompensatedBaseline",
    "Expectation",
    "QuantityFit",
    "as_number",
    "fit_baseline",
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


def as_number(x: Any) -> float | None:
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
            as_number(ref.get("temperature_c")) is not None,
            "reference.temperature_c",
            ref.get("temperature_c"),
        )
        v_ref = as_number(ref.get("speed_mps")) or 0.0
        sig_t: float = need(
            as_number(doc.get("temperature_sigma_k")) is not None
            and doc["temperature_sigma_k"] >= 0.0,
            "temperature_sigma_k",
            doc.get("temperature_sigma_k"),
        )
        rng: Any = doc.get("range")
        need(isinstance(rng, Mapping), "range", rng)
        tr = rng.get("temperature_c")
        ok_tr = isinstance(tr, list) and len(tr) == 2 and all(as_number(x) is not None for x in tr)
        need(ok_tr and tr[0] <= tr[1], "range.temperature_c", tr)
        vr = rng.get("speed_mps")
        ok_vr = vr is None or (
            isinstance(vr, list) and len(vr) == 2 and all(as_number(x) is not None for x in vr)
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
                and all(as_number(c) is not None for c in coef),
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
            need(chi2 is None or as_number(chi2) is not None, f"quantities.{name}.chi2", chi2)
            dof = q.get("dof", 0)
            need(as_number(dof) is not None and dof >= 0 and float(dof).is_integer(),
                 f"quantities.{name}.dof", dof)  # fmt: skip
            birge = q.get("birge_ratio", 1.0)
            need(as_number(birge) is not None and birge > 0.0, f"quantities.{name}.birge_ratio",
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
                        x is None or (as_number(x) is not None and (not positive or x > 0.0))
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
