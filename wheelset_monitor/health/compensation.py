"""Each axle x mode against its own commissioning, compensated for temperature and speed.

The model and priors are those of the compensated baseline (:mod:`..monitor.baseline`,
docs/baselines.md): per axle and mode, over its commissioning runs,

    f = q0 + beta (T - T_ref) [+ kappa (v - v_ref)],

a weighted least-squares fit (weights 1 / (sigma^2 + (beta_prior sigma_T)^2)) with the Gaussian
prior on beta (-0.013 %/K x f, 50 % standard uncertainty) and, where the commissioning runs
support it (at least four with a speed, spanning 5 m/s), the speed term with its prior. Without
temperatures in the commissioning runs the baseline is their weighted mean. The fit is made
robust by one refit without commissioning runs more than 5 robust sigmas off. The reading's
error (``temperature_sigma_k``) would bias beta toward zero (a cold or warm run read as less
so): its share is taken out of the normal equations (the method of moments' correction;
without it a 1 K reading error on a commissioning month with 3.6 K of spread gave beta 7 %
low, 0.045 Hz of mode_2 25 K away, two FRF sigmas).

Two uncertainties are kept apart, because they act differently on a chart:

- ``run_sigma``: what scatters from run to run (the run's own ``sigma_hz`` with the temperature
  reading's ``beta sigma_T``, both scaled by the commissioning's robust Birge ratio: the
  scatter the reported sigmas do not explain);
- ``baseline_sigma``: the prediction's own uncertainty (x C x^T, plus the uniform spread over
  the commissioning range when a run has no temperature), common to many runs: a systematic
  offset that no number of runs averages away. The chart treats it as a dead zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

# The compensated baseline's model constants (monitor.baseline; the same values, tested equal
# in test_health_compensation.py): importing that module would load the monitor's pipelines
# (scipy and the FE model), seconds of start-up the health verb does not need.
#: (df/dT) / f [1/K] of a bending frequency: half that of steel's E.
FREQUENCY_TEMPERATURE_COEFFICIENT = 0.5 * -2.6e-4
#: Relative standard uncertainty of the physics prior on beta.
PRIOR_RELATIVE_SIGMA = 0.5
#: Prior standard uncertainty of the speed coefficient [1/(m/s), relative to the quantity].
SPEED_PRIOR_SIGMA_PER_MPS = 1e-3
#: Default standard uncertainty [K] of a temperature reading as the axle's temperature.
DEFAULT_TEMPERATURE_SIGMA_K = 1.0
#: The speed term needs this many runs with a speed, spanning this much [m/s].
SPEED_MIN_REPORTS, SPEED_MIN_SPAN_MPS = 4, 5.0

__all__ = ["Compensation", "compensate", "fit_series"]

F64 = NDArray[np.float64]
#: Median of a chi-square variable with one degree of freedom (robust Birge ratio).
CHI2_1_MEDIAN = 0.454936423119572
#: Commissioning runs beyond this many robust sigmas are left out of the refit.
COMMISSIONING_OUTLIER = 5.0


@dataclass(frozen=True)
class SeriesFit:
    """The baseline of one axle x mode: coefficients (q0, beta, kappa) [Hz, Hz/K, Hz/(m/s)],
    their covariance, the references and ranges, and the robust Birge ratio."""

    coef: F64
    cov: F64
    t_ref: float
    v_ref: float
    t_range: tuple[float, float]
    v_range: tuple[float, float]
    uses_temperature: bool
    uses_speed: bool
    birge: float
    runs: int
    rejected: int
    beta_prior: float = FREQUENCY_TEMPERATURE_COEFFICIENT
    beta_prior_sigma: float = PRIOR_RELATIVE_SIGMA


@dataclass(frozen=True)
class Compensation:
    """Per row: ``expected_hz``, ``baseline_sigma_hz`` (systematic), ``run_sigma_hz`` (the
    run's scatter), and per series the fits (``fits[i]`` for series ``i``; None: no
    commissioning run with an estimate)."""

    expected_hz: F64
    baseline_sigma_hz: F64
    run_sigma_hz: F64
    fits: list[SeriesFit | None]


def _wls(
    X: F64, y: F64, w: F64, prior_m: F64, prior_s: F64, noise_var: float = 0.0
) -> tuple[F64, F64, F64]:  # coef, cov, residuals
    A = X.T @ (w[:, None] * X)
    b = X.T @ (w * y)
    if noise_var > 0.0 and X.shape[1] > 1:
        # errors in the temperature reading: take their share out of sum w dT^2 (the method
        # of moments' correction of the attenuation), at most half of it
        A[1, 1] -= min(noise_var * float(np.sum(w)), 0.5 * A[1, 1])
    has = np.isfinite(prior_s) & (prior_s > 0)
    A[has, has] += 1.0 / prior_s[has] ** 2
    b[has] += prior_m[has] / prior_s[has] ** 2
    cov: F64 = np.asarray(np.linalg.inv(A), dtype=np.float64)
    coef: F64 = cov @ b
    return coef, cov, y - X @ coef


def fit_series(
    f: F64,
    s: F64,
    t: F64,
    v: F64,
    temperature_sigma_k: float = DEFAULT_TEMPERATURE_SIGMA_K,
    beta_prior: tuple[float, float] = (FREQUENCY_TEMPERATURE_COEFFICIENT, PRIOR_RELATIVE_SIGMA),
) -> SeriesFit:
    """The commissioning fit of one axle x mode (module docstring); ``t``/``v`` NaN where
    unknown; ``beta_prior``: the prior on beta / f [1/K] (mean, relative standard uncertainty).
    Needs at least one run."""
    with_t = np.isfinite(t)
    use_t = int(np.count_nonzero(with_t)) >= 2
    if use_t:
        f, s, t, v = f[with_t], s[with_t], t[with_t], v[with_t]
    with_v = np.isfinite(v)
    use_v = (
        use_t
        and bool(np.all(with_v))
        and f.size >= SPEED_MIN_REPORTS
        and float(np.ptp(v)) >= SPEED_MIN_SPAN_MPS
    )
    t_ref = round(float(np.mean(t)), 1) if use_t else 0.0
    v_ref = round(float(np.mean(v)), 1) if use_v else 0.0
    ybar = float(np.mean(f))
    beta0 = beta_prior[0] * ybar
    cols = [np.ones_like(f)]
    pm, ps = [0.0], [math.inf]
    if use_t:
        cols.append(t - t_ref)
        pm.append(beta0)
        ps.append(beta_prior[1] * abs(beta0))
    if use_v:
        cols.append(v - v_ref)
        pm.append(0.0)
        ps.append(SPEED_PRIOR_SIGMA_PER_MPS * ybar)
    X = np.stack(cols, axis=1)
    s_eff = np.sqrt(s**2 + ((beta0 * temperature_sigma_k) ** 2 if use_t else 0.0))
    w = 1.0 / s_eff**2
    prior_m, prior_s = np.array(pm), np.array(ps)
    nv = temperature_sigma_k**2 if use_t else 0.0
    coef, cov, res = _wls(X, f, w, prior_m, prior_s, nv)
    rejected = 0
    if f.size >= 5:
        zr = res / s_eff
        scale = math.sqrt(max(float(np.median(zr**2)) / CHI2_1_MEDIAN, 1e-12))
        keep = np.abs(zr) <= COMMISSIONING_OUTLIER * scale
        if np.count_nonzero(~keep) > 0 and np.count_nonzero(keep) >= 3:
            rejected = int(np.count_nonzero(~keep))
            coef, cov, res = _wls(X[keep], f[keep], w[keep], prior_m, prior_s, nv)
            s_eff, t, v = s_eff[keep], t[keep], v[keep]
    n = res.size
    if n >= 5:
        birge = float(np.median((res / s_eff) ** 2)) / CHI2_1_MEDIAN
    elif n - X.shape[1] > 0:
        birge = float(np.sum((res / s_eff) ** 2)) / (n - X.shape[1])
    else:
        birge = 1.0
    birge = min(max(birge, 1.0), 100.0)
    cov = cov * birge
    full_coef = np.zeros(3)
    full_cov = np.zeros((3, 3))
    idx = [0] + ([1] if use_t else []) + ([2] if use_v else [])
    full_coef[idx] = coef
    full_cov[np.ix_(idx, idx)] = cov
    return SeriesFit(
        full_coef,
        full_cov,
        t_ref,
        v_ref,
        (float(np.min(t)), float(np.max(t))) if use_t else (math.nan, math.nan),
        (float(np.min(v)), float(np.max(v))) if use_v else (math.nan, math.nan),
        use_t,
        use_v,
        birge,
        n,
        rejected,
        beta_prior[0],
        beta_prior[1],
    )


#: Least number of axles whose commissioning fits pool into the fleet's prior on beta / f.
POOL_MIN_AXLES = 3
#: Least relative spread of beta / f between axles assumed by the pooled prior.
POOL_MIN_SPREAD = 0.02


def _fleet_priors(
    fits: list[SeriesFit | None], group: NDArray[np.int64]
) -> list[tuple[float, float] | None]:
    """The prior on beta / f of each series from the other axles of its group (mode), an
    empirical-Bayes random-effects estimate: steel is steel, so the fleet's commissioning
    (its FRF axles above all) tells an output-only axle its temperature coefficient far better
    than the 50 % physics prior. Per series: the weighted mean of the others' beta / f (weights
    1 / (se^2 + tau^2), tau^2 the DerSimonian-Laird spread between axles), with sd
    sqrt(tau^2 + se(mean)^2) relative to the mean. None (the physics prior) with fewer than
    POOL_MIN_AXLES fits using temperature in the group."""
    out: list[tuple[float, float] | None] = [None] * len(fits)
    for g in np.unique(group):
        idx = [i for i in np.flatnonzero(group == g) if (fi := fits[i]) is not None
               and fi.uses_temperature and fi.coef[0] > 0]  # fmt: skip
        if len(idx) < POOL_MIN_AXLES:
            continue
        c = np.array([fits[i].coef[1] / fits[i].coef[0] for i in idx])  # type: ignore[union-attr]
        se2 = np.array([fits[i].cov[1, 1] / fits[i].coef[0] ** 2 for i in idx])  # type: ignore[union-attr]
        w = 1.0 / se2
        mean_fe = float(np.sum(w * c) / np.sum(w))
        q = float(np.sum(w * (c - mean_fe) ** 2))
        denom = float(np.sum(w) - np.sum(w**2) / np.sum(w))
        tau2 = max(0.0, (q - (len(idx) - 1)) / denom) if denom > 0 else 0.0
        tau2 = max(tau2, (POOL_MIN_SPREAD * abs(mean_fe)) ** 2)
        wr = 1.0 / (se2 + tau2)
        sw, swc = float(np.sum(wr)), float(np.sum(wr * c))
        for j, i in enumerate(idx):  # leave the series itself out
            sw_i, swc_i = sw - wr[j], swc - wr[j] * c[j]
            m = swc_i / sw_i
            sd = math.sqrt(tau2 + 1.0 / sw_i)
            out[i] = (m, sd / abs(m) if m != 0 else PRIOR_RELATIVE_SIGMA)
        # series without a temperature fit of their own: no prior needed
    return out


def compensate(
    series_id: NDArray[np.int64],
    n_series: int,
    f: F64,
    s: F64,
    t: F64,
    v: F64,
    commissioning: NDArray[np.bool_],
    temperature_sigma_k: float = DEFAULT_TEMPERATURE_SIGMA_K,
    group: NDArray[np.int64] | None = None,
    pool: bool = True,
) -> Compensation:
    """The expected frequency and the two sigmas of every row (rows grouped by ``series_id``,
    0..n_series-1); ``commissioning`` marks the rows each series' baseline is fitted to (only
    those with an estimate count)."""
    n = f.size
    good = commissioning & np.isfinite(f) & np.isfinite(s) & (s > 0)
    order = np.argsort(series_id[good], kind="stable")
    gidx = np.flatnonzero(good)[order]
    bounds = np.searchsorted(series_id[gidx], np.arange(n_series + 1))
    fits: list[SeriesFit | None] = []
    coef = np.full((n_series, 3), math.nan)
    cov = np.zeros((n_series, 3, 3))
    t_ref, v_ref = np.zeros(n_series), np.zeros(n_series)
    t_lo, t_hi = np.full(n_series, math.nan), np.full(n_series, math.nan)
    v_lo, v_hi = np.full(n_series, math.nan), np.full(n_series, math.nan)
    use_t, use_v = np.zeros(n_series, bool), np.zeros(n_series, bool)
    birge = np.ones(n_series)
    beta_prior = np.zeros(n_series)
    rows_of = [gidx[bounds[i] : bounds[i + 1]] for i in range(n_series)]
    first = [
        fit_series(f[r], s[r], t[r], v[r], temperature_sigma_k) if r.size else None
        for r in rows_of
    ]
    priors = _fleet_priors(first, group if group is not None else np.zeros(n_series, np.int64))
    for i in range(n_series):  # one small fit per axle x mode
        rows = rows_of[i]
        if rows.size == 0:
            fits.append(None)
            continue
        fit = first[i]
        prior = priors[i]
        if pool and prior is not None:
            fit = fit_series(f[rows], s[rows], t[rows], v[rows], temperature_sigma_k, prior)
        assert fit is not None
        fits.append(fit)
        coef[i], cov[i] = fit.coef, fit.cov
        t_ref[i], v_ref[i] = fit.t_ref, fit.v_ref
        t_lo[i], t_hi[i] = fit.t_range
        v_lo[i], v_hi[i] = fit.v_range
        use_t[i], use_v[i], birge[i] = fit.uses_temperature, fit.uses_speed, fit.birge
        beta_prior[i] = fit.beta_prior * fit.coef[0]
    sid = series_id
    ut, uv = use_t[sid], use_v[sid]
    beta, kappa = coef[sid, 1], coef[sid, 2]
    t_ok = np.isfinite(t)
    v_ok = np.isfinite(v)
    mid_t = 0.5 * (t_lo[sid] + t_hi[sid])
    mid_v = 0.5 * (v_lo[sid] + v_hi[sid])
    dt = np.where(ut, np.where(t_ok, t, mid_t) - t_ref[sid], 0.0)
    dv = np.where(uv, np.where(v_ok, v, mid_v) - v_ref[sid], 0.0)
    extra = np.where(ut & ~t_ok, (beta * (t_hi[sid] - t_lo[sid])) ** 2 / 12.0, 0.0)
    extra += np.where(uv & ~v_ok, (kappa * (v_hi[sid] - v_lo[sid])) ** 2 / 12.0, 0.0)
    X = np.stack([np.ones(n), dt, dv], axis=1)
    expected = np.einsum("ij,ij->i", X, np.nan_to_num(coef[sid]))
    expected = np.where(np.isfinite(coef[sid, 0]), expected, math.nan)
    var_sys = np.einsum("ij,ijk,ik->i", X, cov[sid], X) + extra
    noise_t = np.where(ut & t_ok, (beta_prior[sid] * temperature_sigma_k) ** 2, 0.0)
    run_var = birge[sid] * (s**2 + noise_t)
    return Compensation(
        expected, np.sqrt(np.maximum(var_sys, 0.0)), np.sqrt(np.maximum(run_var, 0.0)), fits
    )
