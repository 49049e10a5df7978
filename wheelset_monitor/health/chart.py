"""The sequential chart: a one-sided CUSUM of the standardised compensated residuals, robust to
outliers, run over many series at once (a loop over run index, numpy over the series).

Per series (axle x mode), over its runs after commissioning that have an estimate,

    z_t = -(f_t - expected_t) / run_sigma_t            (positive: the frequency fell)
    S_t = max(0, S_{t-1} + w_t - k - c_b baseline_sigma_t / run_sigma_t)

- ``k`` is half the design shift (``design_shift_percent`` of the baseline, in run sigmas),
  kept within [k_min, k_max]: the chart is tuned to a shift of 2k;
- the last term widens the reference by the baseline's own (systematic) uncertainty: a shift
  smaller than what commissioning could tell apart accumulates nothing;
- outliers: a run with |z - level| > k + ``outlier_sigma`` (level: an EWMA of the accepted
  z) is held back; the next run with an estimate decides: beyond the level on the same side
  and within ``outlier_sigma`` of the held one, both are used (a real step), otherwise the held
  one is discarded as an outlier. So one bad run never moves the chart, and two wrong peaks in
  a row count only when they agree. Used values are winsorised to level +- (k +
  ``winsor_sigma``), so that two agreeing wrong peaks add at most 2 x ``winsor_sigma`` (5),
  below the least threshold ``h_min`` (6);
- runs without an estimate (STALE, missing) leave S unchanged: gaps do not count.

The decision threshold h comes from Siegmund's approximation of the CUSUM's in-control average
run length for N(0, 1) data, ARL0(h, k) = (exp(2kb) - 2kb - 1) / (2k^2) with b = h + 1.166,
solved for the ARL0 that gives the stated false-alarm rate per axle-year at the stated run rate
(:func:`threshold`). The dead zone and the winsorising only lengthen the in-control run length,
so the stated rate is an upper bound for data the compensation describes; the rate measured on
the simulated fleet is in docs/health.md.

The EWMA chart beside it (``kind="ewma"``) is the measured alternative (bench/bench_health.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["ChartParams", "ChartResult", "run_chart", "siegmund_arl", "threshold"]

F64 = NDArray[np.float64]

#: Flags of a row in the chart.
NOT_CHARTED, USED, OUTLIER, CONFIRMED = 0, 1, 2, 3


@dataclass(frozen=True)
class ChartParams:
    """The chart's robustness parameters (module docstring)."""

    kind: str = "cusum"
    outlier_sigma: float = 5.0
    winsor_sigma: float = 2.5
    level_lambda: float = 0.1
    ewma_lambda: float = 0.05


@dataclass(frozen=True)
class ChartResult:
    """Per series x run: the chart statistic after the run, the robust level (EWMA of the used
    z), the flag (0 not charted, 1 used, 2 outlier, 3 used after a confirmed step)."""

    stat: F64
    level: F64
    flag: NDArray[np.int8]


def siegmund_arl(h: F64 | float, k: F64 | float) -> F64:
    """Siegmund's approximation of a one-sided CUSUM's in-control ARL (N(0,1) data)."""
    hh = np.asarray(h, dtype=float)
    kk = np.asarray(k, dtype=float)
    b = hh + 1.166
    x = np.minimum(2.0 * kk * b, 700.0)
    return np.asarray((np.expm1(x) - x) / (2.0 * kk**2), dtype=float)


def threshold(k: F64 | float, arl0: float) -> F64:
    """The h with :func:`siegmund_arl` (h, k) = ``arl0`` (vectorised bisection)."""
    kk = np.atleast_1d(np.asarray(k, dtype=float))
    lo = np.zeros_like(kk)
    hi = np.full_like(kk, 200.0)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        above = siegmund_arl(mid, kk) >= arl0
        hi = np.where(above, mid, hi)
        lo = np.where(above, lo, mid)
    return np.asarray(hi, dtype=float)


def run_chart(
    z: F64, valid: NDArray[np.bool_], dead: F64, k: F64, params: ChartParams = ChartParams()
) -> ChartResult:
    """The chart over ``z`` (series x run, padded), where ``valid``; ``dead`` the extra
    reference per run (baseline sigma / run sigma times c_b), ``k`` per series."""
    ns, n = z.shape
    stat = np.zeros((ns, n))
    level_out = np.zeros((ns, n))
    flag = np.zeros((ns, n), dtype=np.int8)
    S = np.zeros(ns)
    lev = np.zeros(ns)
    pend_z = np.full(ns, math.nan)
    pend_dead = np.zeros(ns)
    pend_col = np.full(ns, -1, dtype=np.int64)
    lam = params.level_lambda
    ewma = params.kind == "ewma"
    elam = params.ewma_lambda
    cut = k + params.outlier_sigma
    wcap = k + params.winsor_sigma
    rows = np.arange(ns)

    def step(S: F64, zz: F64, dd: F64, use: NDArray[np.bool_]) -> tuple[F64, F64]:
        zw = np.clip(zz, lev - wcap, lev + wcap)
        new = (1.0 - elam) * S + elam * (zw - dd) if ewma else np.maximum(0.0, S + zw - k - dd)
        return np.where(use, new, S), np.where(use, (1.0 - lam) * lev + lam * zw, lev)

    for j in range(n):
        ok = valid[:, j]
        if not ok.any():
            stat[:, j], level_out[:, j] = S, lev
            continue

        zj = np.where(ok, z[:, j], 0.0)
        dj = dead[:, j]
        d = zj - lev
        suspect = ok & (np.abs(d) > cut)
        has_pend = np.isfinite(pend_z)
        same_side = np.sign(np.nan_to_num(pend_z) - lev) == np.sign(d)
        agree = np.abs(zj - np.nan_to_num(pend_z)) <= params.outlier_sigma
        confirmed = suspect & has_pend & same_side & agree
        # a held run is decided by this run: used (confirmed) or an outlier
        decided = ok & has_pend
        if decided.any():
            S, lev = step(S, np.nan_to_num(pend_z), pend_dead, confirmed)
            r = rows[decided]
            flag[r, pend_col[r]] = np.where(confirmed[r], CONFIRMED, OUTLIER)
            pend_z = np.where(decided, math.nan, pend_z)
        hold = suspect & ~confirmed
        use = ok & ~hold
        S, lev = step(S, zj, dj, use)
        flag[use, j] = np.where(confirmed[use], CONFIRMED, USED)
        pend_z = np.where(hold, zj, pend_z)
        pend_dead = np.where(hold, dj, pend_dead)
        pend_col = np.where(hold, j, pend_col)
        stat[:, j], level_out[:, j] = S, lev
    if ewma:  # the statistic above the reference k, in units of the EWMA's sigma
        stat = np.maximum(stat - k[:, None], 0.0) / math.sqrt(elam / (2.0 - elam))
    # a run still held at the end is provisionally an outlier (the next run decides)
    r = rows[np.isfinite(pend_z)]
    flag[r, pend_col[r]] = OUTLIER
    return ChartResult(stat, level_out, flag)
