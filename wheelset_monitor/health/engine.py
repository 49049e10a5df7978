"""The health assessment of a table of frequency estimates (ISO 13374's health, prognosis and
advisory blocks): :func:`assess`.

Per axle x mode (a series): the compensated residual of every run against the axle's own
commissioning (:mod:`.compensation`), the robust CUSUM (:mod:`.chart`), the trend and the days to
the ERROR floor (:mod:`.trend`); per axle: the advisory, its date, its evidence, the health
index. Everything is numpy over all rows at once, except the chart's loop over run index and one
small fit per series. See docs/health.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from datetime import datetime, timezone
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import ParameterError
from .chart import CONFIRMED, OUTLIER, USED, ChartParams, run_chart, threshold
from .compensation import Compensation, compensate
from .table import Series
from .trend import Z90, Trend, windowed_trend

__all__ = ["ADVISORIES", "Assessment", "HealthConfig", "assess"]

F64 = NDArray[np.float64]
ADVISORIES = ("NONE", "WATCH", "INSPECT", "URGENT")
DAY_S = 86400.0


@dataclass(frozen=True)
class HealthConfig:
    """Settings of the assessment (docs/health.md has their meaning and the measured rates).

    - ``floor_percent``: the ERROR floor [%] of a compensated shift (the monitor's 0.4 %).
    - ``runs_per_day``: the run rate the stated false-alarm rates refer to.
    - ``inspect_rate``, ``watch_rate``: design false INSPECT / WATCH per healthy axle-year.
    - ``design_shift_percent``: the shift [%] the chart is tuned to (k = half of it in run
      sigmas, within [``k_min``, ``k_max``]).
    - ``baseline_factor``: the dead zone, in baseline sigmas.
    - ``h_min``: the least CUSUM threshold.
    - ``window_days``, ``min_window_runs``: the trend's window; ``interval_inflation``: the
      trend's uncertainty factor (calibrated on simulated histories).
    - ``urgent_days``: URGENT when the floor is reached, or forecast within this many days
      (the upper end of the 90 % interval).
    - ``commissioning_runs``: a series without rows marked ``commissioning`` is commissioned
      from its first N runs with an estimate.
    - ``temperature_sigma_k``: the temperature reading's uncertainty as the axle's [K].
    - ``scale_prior_runs``: the runs' scatter is re-estimated as the chart goes (differences of
      successive runs), starting from the commissioning's with this weight in runs; 0: off.
    - ``pool_temperature``: the prior on each axle's temperature coefficient from the other
      axles' commissioning (:mod:`.compensation`), instead of the 50 % physics prior.
    - ``h_inspect``, ``h_watch``: fixed thresholds instead of the ones from the rates (used to
      compare charts at equal measured false-alarm rates).
    """

    floor_percent: float = 0.4
    runs_per_day: float = 2.0
    inspect_rate: float = 0.005
    watch_rate: float = 0.1
    design_shift_percent: float = 0.15
    k_min: float = 0.5
    k_max: float = 4.0
    baseline_factor: float = 1.5
    h_min: float = 6.0
    window_days: float = 14.0
    min_window_runs: int = 8
    interval_inflation: float = 1.15
    urgent_days: float = 14.0
    commissioning_runs: int = 20
    temperature_sigma_k: float = 1.0
    pool_temperature: bool = True
    scale_prior_runs: float = 60.0
    chart: ChartParams = field(default_factory=ChartParams)
    h_inspect: float | None = None
    h_watch: float | None = None

    def __post_init__(self) -> None:
        positive = (
            "floor_percent", "runs_per_day", "inspect_rate", "watch_rate",
            "design_shift_percent", "k_min", "k_max", "window_days", "interval_inflation",
        )  # fmt: skip
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"health {name}: must be a positive number, got {v!r}")
        if self.k_min > self.k_max:
            raise ParameterError(f"health k_min {self.k_min} above k_max {self.k_max}")
        if self.commissioning_runs < 2:
            raise ParameterError(
                f"health commissioning_runs: must be >= 2, got {self.commissioning_runs}"
            )
        if self.watch_rate < self.inspect_rate:
            raise ParameterError(
                f"health watch_rate {self.watch_rate}: must be >= inspect_rate "
                f"{self.inspect_rate} (WATCH comes before INSPECT)"
            )

    def describe(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            out[f.name] = v.__dict__ if isinstance(v, ChartParams) else v
        return out


@dataclass
class Assessment:
    """The result: ``rows`` (column -> array, one entry per axle x mode x run, sorted by axle,
    mode, time) for health.parquet, and ``axles`` (the advisories.json entries, sorted by
    advisory, worst first, then health index)."""

    rows: dict[str, NDArray[Any]]
    axles: list[dict[str, Any]]
    config: HealthConfig
    counts: dict[str, int]


def _iso(t: float) -> str | None:
    if not math.isfinite(t):
        return None
    return datetime.fromtimestamp(t, tz=timezone.utc).isoformat().replace("+00:00", "Z")


def _day(t: float) -> str:
    return datetime.fromtimestamp(t, tz=timezone.utc).strftime("%Y-%m-%d")


def _num(x: float, digits: int = 6) -> float | None:
    return round(float(x), digits) if math.isfinite(x) else None


def _ffill_index(valid: NDArray[np.bool_], group_start: NDArray[np.int64]) -> NDArray[np.int64]:
    """For each row, the index of the latest row <= it with ``valid`` in the same group
    (rows sorted by group; ``group_start`` the first index of each row's group), or -1."""
    idx = np.where(valid, np.arange(valid.size), -1)
    last = np.maximum.accumulate(idx) if idx.size else idx
    return np.asarray(np.where(last >= group_start, last, -1), dtype=np.int64)


def _episode_start(cond: NDArray[np.bool_], group_start: NDArray[np.int64]) -> NDArray[np.int64]:
    """For each row, the first index of the run of True ``cond`` it ends (rows sorted by
    group); rows with False: their own index + 1."""
    idx = np.where(~cond, np.arange(cond.size), -1)
    last_false = np.maximum.accumulate(idx) if idx.size else idx
    return np.asarray(np.maximum(last_false + 1, group_start), dtype=np.int64)


def _running_scale(
    z: F64,
    used: NDArray[np.bool_],
    sid: NDArray[np.int64],
    start: NDArray[np.int64],
    prior_runs: float,
    least: F64,
) -> F64:
    """Per row: sqrt of the running mean of (z_i - z_prev)^2 / 2 (capped at 9) over the used
    runs of its series so far, with ``prior_runs`` pseudo-runs at 1 (the commissioning's
    scale), at least ``least`` of the series (the reported sigmas' own scale)."""
    n = z.size
    iu = np.flatnonzero(used)
    scale = np.ones(n)
    if iu.size < 2:
        return scale
    zs, ss = z[iu], sid[iu]
    same = np.r_[False, ss[1:] == ss[:-1]]
    d2 = np.zeros(iu.size)
    d2[1:] = np.minimum((zs[1:] - zs[:-1]) ** 2 / 2.0, 9.0)
    d2 = np.where(same, d2, 0.0)
    cs, cn = np.cumsum(d2), np.cumsum(same.astype(float))
    first = np.flatnonzero(~same)  # the first used run of each series
    grp = np.cumsum(~same) - 1
    cs = cs - cs[first][grp]
    cn = cn - cn[first][grp]
    m = (prior_runs + cs) / (prior_runs + cn)
    su = np.maximum(np.sqrt(m), least[ss])
    # every row: the scale of the latest used run of its series at or before it
    j = _ffill_index(used, start[sid])
    scale = np.where(j >= 0, su[np.searchsorted(iu, np.maximum(j, 0))], 1.0)
    return np.asarray(scale, dtype=np.float64)


def assess(table: Series, cfg: HealthConfig | None = None) -> Assessment:
    """The health of every axle in ``table`` (module docstring)."""
    cfg = cfg or HealthConfig()
    n_in = len(table)
    axle_names, axle_code = np.unique(table.axle, return_inverse=True)
    mode_names, mode_code = np.unique(table.mode, return_inverse=True)
    # sort by axle, mode, time, input order; keep the last of duplicates (a later table wins)
    order = np.lexsort((np.arange(n_in), table.t_s, mode_code, axle_code))
    a_c, m_c, t_s = axle_code[order], mode_code[order], table.t_s[order]
    dup = np.zeros(order.size, dtype=bool)
    if order.size > 1:
        dup[:-1] = (a_c[:-1] == a_c[1:]) & (m_c[:-1] == m_c[1:]) & (t_s[:-1] == t_s[1:])
    order = order[~dup]
    a_c, m_c, t_s = axle_code[order], mode_code[order], table.t_s[order]
    n = order.size
    f = table.frequency_hz[order]
    s = table.sigma_hz[order]
    temp = table.temperature_c[order]
    speed = table.speed_mps[order]
    comm_in = table.commissioning[order]
    stale_in = table.stale[order]
    pair = a_c.astype(np.int64) * len(mode_names) + m_c
    pair_names, sid = np.unique(pair, return_inverse=True)
    sid = sid.astype(np.int64)
    ns = pair_names.size
    s_axle = (pair_names // max(len(mode_names), 1)).astype(np.int64)
    s_mode = (pair_names % max(len(mode_names), 1)).astype(np.int64)
    start = np.searchsorted(sid, np.arange(ns))
    count = np.bincount(sid, minlength=ns)
    pos = np.arange(n) - start[sid]

    has_f = np.isfinite(f) & (f > 0)
    bad_sigma = has_f & ~(np.isfinite(s) & (s > 0))
    usable = has_f & ~bad_sigma & ~stale_in
    # commissioning: the rows marked, or each series' first N usable runs
    marked = np.bincount(sid, weights=(comm_in & usable).astype(float), minlength=ns) > 0
    rank = np.cumsum(usable) - 1
    rank = rank - np.concatenate([[0], np.cumsum(usable)])[start[sid]]
    comm = np.where(marked[sid], comm_in & usable, usable & (rank < cfg.commissioning_runs))
    comp: Compensation = compensate(
        sid, ns, f, s, temp, speed, comm, cfg.temperature_sigma_k, s_mode, cfg.pool_temperature
    )
    expected, bsig, rsig = comp.expected_hz, comp.baseline_sigma_hz, comp.run_sigma_hz
    q0 = np.array([fit.coef[0] if fit is not None else math.nan for fit in comp.fits])
    judged = np.isfinite(q0)
    resid = f - expected
    chartable = usable & ~comm & np.isfinite(expected) & (rsig > 0)
    z = np.where(chartable, -resid / np.where(rsig > 0, rsig, 1.0), 0.0)
    dead = np.where(chartable, cfg.baseline_factor * bsig / np.where(rsig > 0, rsig, 1.0), 0.0)

    # per series: k from the design shift, h from the stated false-alarm rates
    med_rsig = np.full(ns, math.nan)
    for_med = np.flatnonzero(chartable)
    if for_med.size:
        srt = for_med[np.lexsort((rsig[for_med], sid[for_med]))]
        b0 = np.searchsorted(sid[srt], np.arange(ns))
        b1 = np.searchsorted(sid[srt], np.arange(ns), side="right")
        has = b1 > b0
        mid = (b0 + b1 - 1) // 2
        med_rsig[has] = rsig[srt[np.minimum(mid[has], srt.size - 1)]]
    with np.errstate(invalid="ignore", divide="ignore"):
        k = cfg.design_shift_percent / 100.0 * q0 / (2.0 * med_rsig)
    k = np.clip(np.nan_to_num(k, nan=cfg.k_min), cfg.k_min, cfg.k_max)
    modes_of_axle = np.bincount(s_axle, minlength=len(axle_names))[s_axle]
    runs_year = cfg.runs_per_day * 365.25
    arl_i = runs_year * modes_of_axle / cfg.inspect_rate
    arl_w = runs_year * modes_of_axle / cfg.watch_rate
    h_i = np.maximum(np.array([threshold(kk, a)[0] for kk, a in zip(k, arl_i, strict=True)]),
                     cfg.h_min) if ns else np.zeros(0)  # fmt: skip
    h_w = np.array([threshold(kk, a)[0] for kk, a in zip(k, arl_w, strict=True)]) if ns else h_i
    h_w = np.minimum(np.maximum(h_w, 0.5 * cfg.h_min), h_i)
    if cfg.h_inspect is not None:
        h_i = np.full(ns, float(cfg.h_inspect))
    if cfg.h_watch is not None:
        h_w = np.full(ns, float(cfg.h_watch))

    # the chart, series x run
    width = int(count.max()) if ns else 0
    Z = np.zeros((ns, width))
    V = np.zeros((ns, width), dtype=bool)
    D = np.zeros((ns, width))
    Z[sid, pos], V[sid, pos], D[sid, pos] = z, chartable, dead
    res = run_chart(Z, V, D, k, cfg.chart)
    flag = res.flag[sid, pos]
    used = (flag == USED) | (flag == CONFIRMED)
    scale = np.ones(n)
    if cfg.scale_prior_runs > 0:
        # the runs' scatter as the chart goes (the commissioning's Birge ratio from 60 runs is
        # 20 % uncertain, and an understated sigma multiplies the false alarms): from the
        # differences of successive used z (a slow fall cancels), causal, never below 1
        birge = np.array([fit.birge if fit is not None else 1.0 for fit in comp.fits])
        scale = _running_scale(z, used, sid, start, cfg.scale_prior_runs, 1.0 / np.sqrt(birge))
        rsig = rsig * scale
        z = z / scale
        dead = dead / scale
        Z[sid, pos], D[sid, pos] = z, dead
        res = run_chart(Z, V, D, k, cfg.chart)
        flag = res.flag[sid, pos]
        used = (flag == USED) | (flag == CONFIRMED)
    stat = res.stat[sid, pos]

    # trend and days to the floor
    t_days = t_s / DAY_S
    floor_hz = cfg.floor_percent / 100.0 * q0[sid]
    w = np.where(used, 1.0 / np.where(rsig > 0, rsig, 1.0) ** 2, 0.0)
    tr: Trend = windowed_trend(
        sid, t_days, np.where(used, resid, 0.0), w, bsig**2, floor_hz,
        cfg.window_days, cfg.min_window_runs, cfg.interval_inflation,
    )  # fmt: skip

    # per row: the mode's advisory level and health index
    lvl = np.zeros(n, dtype=np.int8)
    lvl[stat >= h_w[sid]] = 1
    lvl[stat >= h_i[sid]] = 2
    reached = np.isfinite(tr.level) & (tr.level + Z90 * tr.level_sigma < -floor_hz)
    soon = np.isfinite(tr.dte_hi) & (tr.dte_hi <= cfg.urgent_days)
    lvl[(lvl == 2) & (reached | soon)] = 3
    # health index: the share of the floor not taken by the fall the data support (the
    # level's one-sided 95 % bound)
    with np.errstate(invalid="ignore"):
        supported = np.maximum(-(tr.level + Z90 * tr.level_sigma), 0.0)
        hi_row = np.clip(1.0 - supported / floor_hz, 0.0, 1.0)

    # per axle over time: the worst of its modes' latest levels
    order_t = np.lexsort((m_c, t_s, a_c))
    a_t = a_c[order_t]
    g_start = np.searchsorted(a_t, a_t)
    axle_lvl_t = np.zeros(n, dtype=np.int8)
    for m in range(len(mode_names)):
        j = _ffill_index(m_c[order_t] == m, g_start)
        axle_lvl_t = np.maximum(axle_lvl_t, np.where(j >= 0, lvl[order_t][np.maximum(j, 0)], 0))
    axle_lvl = np.zeros(n, dtype=np.int8)
    axle_lvl[order_t] = axle_lvl_t

    rows: dict[str, NDArray[Any]] = {
        "axle": axle_names[a_c],
        "mode": mode_names[m_c],
        "start_time_s": t_s,
        "frequency_hz": f,
        "sigma_hz": s,
        "temperature_c": temp,
        "speed_mps": speed,
        "commissioning": comm,
        "expected_hz": expected,
        "baseline_sigma_hz": bsig,
        "run_sigma_hz": rsig,
        "residual_hz": np.where(usable, resid, math.nan),
        "shift_percent": np.where(usable, 100.0 * resid / expected, math.nan),
        "z": np.where(chartable, z, math.nan),
        "flag": np.array(["stale", "used", "outlier", "used"], dtype=object)[flag],
        "cusum": stat,
        "watch_threshold": h_w[sid],
        "inspect_threshold": h_i[sid],
        "trend_hz_per_day": tr.slope,
        "trend_sigma_hz_per_day": tr.slope_sigma,
        "level_hz": tr.level,
        "level_sigma_hz": tr.level_sigma,
        "days_to_error": tr.days_to_error,
        "days_to_error_lo": tr.dte_lo,
        "days_to_error_hi": tr.dte_hi,
        "mode_advisory": np.array(ADVISORIES, dtype=object)[lvl],
        "advisory": np.array(ADVISORIES, dtype=object)[axle_lvl],
        "health_index": hi_row,
    }
    flags = rows["flag"]
    flags[comm] = "commissioning"
    flags[~usable & has_f & ~stale_in] = "rejected"
    flags[~has_f & ~stale_in] = "missing"
    rows["flag"] = flags

    axles = _summaries(
        cfg, axle_names, mode_names, s_axle, s_mode, start, count, judged, k, h_i, h_w, q0,
        rows, axle_lvl_t, order_t, g_start, comp,
    )  # fmt: skip
    counts = {
        "rows": n_in,
        "duplicates": int(np.count_nonzero(dup)),
        "axles": len(axle_names),
        "series": ns,
        "stale": int(np.count_nonzero(stale_in)),
        "outliers": int(np.count_nonzero(flag == OUTLIER)),
        "rejected": int(np.count_nonzero(bad_sigma & ~stale_in)),
    }
    return Assessment(rows, axles, cfg, counts)


def _summaries(
    cfg: HealthConfig,
    axle_names: NDArray[Any],
    mode_names: NDArray[Any],
    s_axle: NDArray[np.int64],
    s_mode: NDArray[np.int64],
    start: NDArray[np.int64],
    count: NDArray[np.int64],
    judged: NDArray[np.bool_],
    k: F64,
    h_i: F64,
    h_w: F64,
    q0: F64,
    rows: Mapping[str, NDArray[Any]],
    axle_lvl_t: NDArray[np.int8],
    order_t: NDArray[np.int64],
    g_start: NDArray[np.int64],
    comp: Compensation,
) -> list[dict[str, Any]]:
    """The advisories.json entries (one per axle), from the last row of each series."""
    t_s = rows["start_time_s"]
    t_sorted = t_s[order_t]
    final_lvl = np.zeros(len(axle_names), dtype=np.int64)
    last_of_axle = np.zeros(len(axle_names), dtype=np.int64)
    ends = np.r_[g_start[1:] != g_start[:-1], True] if g_start.size else np.zeros(0, bool)
    end_idx = np.flatnonzero(ends)
    final_lvl[: end_idx.size] = axle_lvl_t[end_idx]
    last_of_axle[: end_idx.size] = end_idx
    # since: the first row of the final episode at the final level
    fl_row = final_lvl[np.searchsorted(end_idx, np.arange(axle_lvl_t.size))] if end_idx.size else 0
    cond = np.where(fl_row == 0, axle_lvl_t == 0, axle_lvl_t >= fl_row)
    ep = _episode_start(cond, g_start)
    used = np.isin(rows["flag"], ["used"])
    out: list[dict[str, Any]] = []
    for a in range(len(axle_names)):
        series = np.flatnonzero(s_axle == a)
        since = _iso(float(t_sorted[ep[last_of_axle[a]]])) if end_idx.size else None
        modes: list[dict[str, Any]] = []
        hi_vals: list[float] = []
        keys: list[tuple[int, float]] = []  # (level, fall) per mode
        for i in series:
            sl = slice(int(start[i]), int(start[i] + count[i]))
            r = int(start[i] + count[i] - 1)
            u = used[sl]
            slope, ss = (
                float(rows["trend_hz_per_day"][r]),
                float(rows["trend_sigma_hz_per_day"][r]),
            )
            level = float(rows["level_hz"][r])
            hi_r = float(rows["health_index"][r])
            if math.isfinite(hi_r):
                hi_vals.append(hi_r)
            fit = comp.fits[i]
            lvl = ADVISORIES.index(str(rows["mode_advisory"][r]))
            entry: dict[str, Any] = {
                "mode": str(mode_names[s_mode[i]]),
                "advisory": ADVISORIES[lvl],
                "baseline_hz": _num(q0[i]),
                "shift_percent": _num(100.0 * level / q0[i], 4) if math.isfinite(level) else None,
                "shift_interval_percent": [
                    _num(100.0 * (level - Z90 * float(rows["level_sigma_hz"][r])) / q0[i], 4),
                    _num(100.0 * (level + Z90 * float(rows["level_sigma_hz"][r])) / q0[i], 4),
                ],
                "trend_hz_per_day": _num(slope, 7),
                "trend_interval": [_num(slope - Z90 * ss, 7), _num(slope + Z90 * ss, 7)],
                "days_to_error": _num(float(rows["days_to_error"][r]), 1),
                "days_to_error_interval": [
                    _num(float(rows["days_to_error_lo"][r]), 1),
                    _num(float(rows["days_to_error_hi"][r]), 1),
                ],
                "cusum": _num(float(rows["cusum"][r]), 3),
                "watch_threshold": _num(float(h_w[i]), 3),
                "inspect_threshold": _num(float(h_i[i]), 3),
                "reference_k": _num(float(k[i]), 3),
                "runs": int(count[i]),
                "runs_used": int(np.count_nonzero(u)),
                "outliers": int(np.count_nonzero(rows["flag"][sl] == "outlier")),
                "no_estimate": int(np.count_nonzero(np.isin(rows["flag"][sl], ["stale",
                                                                               "missing"]))),
                "commissioning_runs": fit.runs if fit is not None else 0,
                "compensation": (
                    None if fit is None else
                    {"temperature": fit.uses_temperature, "speed": fit.uses_speed,
                     "beta_hz_per_k": _num(float(fit.coef[1]), 6),
                     "birge_ratio": _num(fit.birge, 3)}
                ),
            }  # fmt: skip
            fall = -level / q0[i] if math.isfinite(level) else -math.inf
            keys.append((lvl, fall))
            # the change point: the last run with the chart at 0 before now
            cs = rows["cusum"][sl]
            zero = np.flatnonzero(cs <= 0)
            onset = float(t_s[sl][zero[-1]]) if zero.size else float(t_s[sl][0])
            entry["_onset"] = onset
            modes.append(entry)
        is_judged = bool(np.any(judged[series])) and any(m["runs_used"] > 0 for m in modes)
        level = int(final_lvl[a])
        hi = min(hi_vals) if hi_vals else None
        doc: dict[str, Any] = {
            "axle": str(axle_names[a]),
            "health_index": _num(hi, 3) if hi is not None and is_judged else None,
            "advisory": ADVISORIES[level],
            "since": since,
            "evidence": "",
            "judged": is_judged,
            "last_run": _iso(float(t_sorted[last_of_axle[a]])) if end_idx.size else None,
            "modes": modes,
        }
        worst = max(range(len(keys)), key=lambda j: keys[j]) if keys else None
        doc["evidence"] = _evidence(cfg, doc, modes, worst, is_judged)
        for m in modes:
            m.pop("_onset", None)
        out.append(doc)
    out.sort(
        key=lambda d: (
            -ADVISORIES.index(d["advisory"]),
            d["health_index"] if d["health_index"] is not None else 2.0,
            d["axle"],
        )
    )
    return out


def _evidence(
    cfg: HealthConfig,
    doc: Mapping[str, Any],
    modes: list[dict[str, Any]],
    worst: int | None,
    judged: bool,
) -> str:
    """One sentence a maintenance engineer can act on."""
    if not judged or worst is None:
        n_used = sum(m["runs_used"] for m in modes)
        n_comm = sum(m["commissioning_runs"] for m in modes)
        return (
            f"Not judged: {n_comm} commissioning and {n_used} later runs with an estimate; "
            f"the chart needs a commissioning baseline and runs after it."
        )
    by_mode = {m["mode"]: m for m in modes}
    w = modes[worst]
    level = doc["advisory"]

    def shift(m: Mapping[str, Any]) -> str:
        return "n/a" if m["shift_percent"] is None else f"{m['shift_percent']:+.2f} %"

    def fall(m: Mapping[str, Any]) -> str:
        return "n/a" if m["shift_percent"] is None else f"{abs(m['shift_percent']):.2f} %"

    if level == "NONE":
        parts = ", ".join(f"{name} {shift(m)}" for name, m in by_mode.items())
        ratio = max(
            (m["cusum"] or 0.0) / m["watch_threshold"] for m in modes if m["watch_threshold"]
        )
        return (
            f"No sustained fall: {parts} from the compensated commissioning baseline over the "
            f"last {cfg.window_days:g} days; the chart is at {100 * ratio:.0f} % of the WATCH "
            "level."
        )
    trend = w["trend_hz_per_day"]
    tr = f"trend {trend:+.4f} Hz/day" if trend is not None else "no trend yet"
    chart = f"CUSUM {w['cusum']:.1f}, INSPECT at {w['inspect_threshold']:.1f}"
    since = f"since about {_day(w['_onset'])}"
    if level == "WATCH":
        return (
            f"{w['mode']} is {shift(w)} from its compensated commissioning baseline {since} "
            f"({chart}, {tr}): watch the next runs."
        )
    dte, iv = w["days_to_error"], w["days_to_error_interval"]
    if dte is None:
        fc = "no fall toward the ERROR floor is forecast from the last weeks"
    elif dte == 0:
        fc = f"it has reached the {cfg.floor_percent:g} % ERROR floor"
    else:
        hi = (
            "open" if iv[1] is None or not math.isfinite(iv[1])
            else "over a year" if iv[1] > 365 else f"{iv[1]:.0f}"
        )  # fmt: skip
        lo = "?" if iv[0] is None else f"{iv[0]:.0f}"
        fc = (
            f"the {cfg.floor_percent:g} % ERROR floor is forecast in {dte:.0f} days (90 %: "
            f"{lo} to {hi})"
        )
    act = "take the axle out of service for inspection" if level == "URGENT" else "inspect"
    return (
        f"{w['mode']} has fallen {fall(w)} below its compensated commissioning baseline "
        f"{since} ({chart}, {tr}); {fc}: {act}."
    )
