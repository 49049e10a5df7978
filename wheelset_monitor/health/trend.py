"""Trend and prognosis: a weighted straight line through each run's recent window of used
compensated residuals, and the days until it reaches the ERROR floor.

For every row i, over the used runs of its series with t in (t_i - W, t_i] (W =
``window_days``), weights 1 / run_sigma^2: the slope b [Hz/day] and the level a at t_i with
their covariance from the weighted least squares, scaled by the window's Birge ratio (when the
residuals scatter more than their sigmas say) and by ``inflation`` (calibrated on simulated
histories, docs/health.md); the level's variance also holds the baseline's systematic
variance. All windows at once from cumulative sums (no loop over rows).

Days to the floor: the floor is reached where a + b d = -F (F = floor x the baseline frequency).
The 90 % interval is Fieller's: the d with (a + F + b d)^2 <= z^2 var(a + b d), z = 1.645,
bounded when the slope is significantly negative (b^2 > z^2 var b); otherwise it is open,
[d_lo, inf) (Fieller's set is unbounded when the slope is not significant): "not before d_lo
days", and no point forecast unless the line falls. A level already beyond the floor has 0
days.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Trend", "windowed_trend"]

F64 = NDArray[np.float64]
Z90 = 1.6448536269514722


@dataclass(frozen=True)
class Trend:
    """Per row: slope [Hz/day] and its standard uncertainty, the level [Hz] at the row's time
    and its standard uncertainty, the runs in the window, and the days to the floor with the
    90 % interval (NaN: not forecast; ``dte_hi`` inf: unbounded)."""

    slope: F64
    slope_sigma: F64
    level: F64
    level_sigma: F64
    runs: NDArray[np.int64]
    days_to_error: F64
    dte_lo: F64
    dte_hi: F64


def _window_sums(key: F64, start: NDArray[np.int64], values: list[F64]) -> list[F64]:
    out = []
    for v in values:
        c = np.concatenate([[0.0], np.cumsum(v)])
        end = np.arange(1, key.size + 1)
        out.append(c[end] - c[start])
    return out


def windowed_trend(
    series_id: NDArray[np.int64],
    t_days: F64,
    y: F64,
    w: F64,
    baseline_var: F64,
    floor_hz: F64,
    window_days: float,
    min_runs: int,
    inflation: float = 1.0,
) -> Trend:
    """The trend of every row (rows sorted by series, then time; ``w`` 0 for rows not used)."""
    n = t_days.size
    # per-series centred time (numerically kinder cumulative sums)
    counts = np.bincount(series_id, minlength=int(series_id.max()) + 1 if n else 0)
    t0 = np.bincount(series_id, weights=t_days, minlength=counts.size) / np.maximum(counts, 1)
    tau = t_days - t0[series_id]
    key = series_id.astype(np.float64) * 1e7 + tau
    start = np.searchsorted(key, key - window_days, side="right")
    ww = np.where(w > 0, w, 0.0)
    yy = np.where(w > 0, y, 0.0)
    used = (w > 0).astype(np.float64)
    s0, s1, s2, sy, sty, syy, cnt = _window_sums(
        key, start, [ww, ww * tau, ww * tau**2, ww * yy, ww * tau * yy, ww * yy**2, used]
    )
    runs = np.rint(cnt).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        tbar = s1 / s0
        stt = s2 - s1 * s1 / s0
        span_ok = stt > 1e-9 * np.maximum(s0, 1e-300)
        ok = (runs >= max(min_runs, 3)) & (s0 > 0) & span_ok
        b = (sty - s1 * sy / s0) / stt
        ybar = sy / s0
        chi2 = syy - sy * sy / s0 - b * b * stt
        birge = np.maximum(1.0, chi2 / np.maximum(runs - 2, 1)) * inflation**2
        dt = tau - tbar
        a = ybar + b * dt
        var_b = birge / stt
        var_a = birge * (1.0 / s0 + dt * dt / stt) + baseline_var
        cov_ab = birge * dt / stt
    nan = np.full(n, math.nan)
    slope = np.where(ok, b, nan)
    level = np.where(ok, a, nan)
    sb = np.where(ok, np.sqrt(np.abs(var_b)), nan)
    sa = np.where(ok, np.sqrt(np.abs(var_a)), nan)
    # Fieller: A d^2 + 2 B d + C <= 0
    g = a + floor_hz
    z2 = Z90 * Z90
    A = b * b - z2 * var_b
    B = g * b - z2 * cov_ab
    C = g * g - z2 * var_a
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(B * B - A * C, 0.0))
        r1 = (-B - disc) / A
        r2 = (-B + disc) / A
        point = -g / b
    # the point forecast: where the line reaches the floor (0 when it is beyond already)
    beyond = ok & (g <= 0)
    dte = np.where(ok & (b < 0), np.maximum(point, 0.0), nan)
    dte = np.where(beyond, 0.0, dte)
    # the 90 % set for d >= 0: significant slope (A > 0): [r1, r2] clipped at 0, falling or
    # rising (the line is more than z sigma away from flat: the floor is reached only on the
    # falling side); otherwise unbounded: [0 or the larger root, inf)
    sig = ok & (A > 0)
    lo_s = np.maximum(np.minimum(r1, r2), 0.0)
    hi_s = np.maximum(np.maximum(r1, r2), 0.0)
    lo = np.where(sig & (b < 0), lo_s, nan)
    hi = np.where(sig & (b < 0), hi_s, nan)
    # a significant rise beyond the floor already: the floor is behind (0, 0); a significant
    # rise above it: never (NaN)
    lo = np.where(sig & (b > 0) & beyond, 0.0, lo)
    hi = np.where(sig & (b > 0) & beyond, 0.0, hi)
    open_set = ok & ~sig
    lo_o = np.where(C <= 0, 0.0, np.where(A < 0, np.maximum(np.maximum(r1, r2), 0.0), nan))
    lo = np.where(open_set, lo_o, lo)
    hi = np.where(open_set, math.inf, hi)
    # beyond the floor already: from 0 to 0 when significantly beyond, else to where the band
    # leaves the floor (a falling line) or open
    lo = np.where(beyond, 0.0, lo)
    hi = np.where(beyond, np.where(C > 0, 0.0, np.where(sig & (b < 0), hi_s, math.inf)), hi)
    return Trend(slope, sb, level, sa, runs, dte, lo, hi)
