"""Simulated fleet histories with known truth, for tuning and measuring the health assessment.

A history: ``days`` of ``runs_per_day`` runs (about 07:00 and 15:00 UTC) for ``n_axles`` axles
of the 060EA wheelset (mode_1 89.53 Hz, mode_2 191.33 Hz at 20 C, each axle within 0.5 %), with

- temperature: a season (-4 C in January to +20 C in July), the time of day (+-3 K), the
  weather (a day-to-day AR(1) common to the fleet, 3.3 K) and each axle's own offset and
  scatter; the reading has 1 K of error; the frequencies follow -0.013 %/K (steel's E(T),
  each axle within 5 %); speed 10-45 m/s (no effect);
- the estimation method: FRF axles (sigma 0.02 Hz, the reported sigma right) and output-only
  axles (sigma 0.2 Hz, the real scatter 15 % above the reported sigma); each run's reported
  sigma varies by 25 %;
- outliers (a wrong peak: 5 to 50 sigma, either side), STALE runs (no estimate), workshop gaps
  (5 to 40 days without runs);
- the first ``commissioning_days`` marked ``commissioning``;
- growing cracks on ``crack_fraction`` of the axles, starting after commissioning: the shift
  of the more affected mode is 0.4 % x ((t - t0) / T_e)^p (T_e 60-180 days, p 1-2), the
  other mode's a fraction 0.1-1 of it (the crack's position decides; docs/model.md), growing on
  past the floor. ``Truth.error_day`` is the day each mode's true shift reaches the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .compensation import FREQUENCY_TEMPERATURE_COEFFICIENT
from .table import Series

__all__ = ["MODE_HZ", "Truth", "simulate_fleet", "true_shift_percent", "write_csv"]

F64 = NDArray[np.float64]
MODE_HZ = (89.5338, 191.3309)
MODES = ("mode_1", "mode_2")
DAY_S = 86400.0
#: 2026-01-01T00:00:00Z
EPOCH_2026 = 1767225600.0


@dataclass(frozen=True)
class Truth:
    """What was simulated, per axle: ``names``, ``output_only``, ``cracked``, ``onset_day``,
    ``growth_days`` (T_e), ``power`` (p), ``weight`` (axle x mode), ``error_day`` (axle x
    mode; inf: never), ``start_s`` (epoch seconds of day 0), ``days``."""

    names: NDArray[np.str_]
    output_only: NDArray[np.bool_]
    cracked: NDArray[np.bool_]
    onset_day: F64
    growth_days: F64
    power: F64
    weight: F64
    error_day: F64
    start_s: float
    days: int
    floor_percent: float


def true_shift_percent(truth: Truth, axle: NDArray[np.int64], mode: NDArray[np.int64],
                       day: F64) -> F64:  # fmt: skip
    """The true (positive: downward) shift [%] of each (axle, mode) at ``day``."""
    x = np.maximum(day - truth.onset_day[axle], 0.0) / truth.growth_days[axle]
    val = truth.floor_percent * truth.weight[axle, mode] * x ** truth.power[axle]
    return np.where(truth.cracked[axle], val, 0.0)


def simulate_fleet(
    n_axles: int = 100,
    days: int = 365,
    runs_per_day: int = 2,
    seed: int = 0,
    crack_fraction: float = 0.3,
    output_only_fraction: float = 0.5,
    outlier_rate: float = 0.01,
    stale_rate: float = 0.03,
    gap_fraction: float = 0.3,
    commissioning_days: float = 30.0,
    floor_percent: float = 0.4,
    start_s: float = EPOCH_2026,
) -> tuple[Series, Truth]:
    """A fleet's history (module docstring) and its truth."""
    rng = np.random.default_rng(seed)
    A, R = n_axles, days * runs_per_day
    names = np.array([f"/sim_{seed}/axle_{i:03d}" for i in range(A)])
    oo = rng.random(A) < output_only_fraction
    cracked = rng.random(A) < crack_fraction
    growth = rng.uniform(60.0, 180.0, A)
    power = rng.uniform(1.0, 2.0, A)
    onset = np.full(A, math.inf)
    lo = commissioning_days + 10.0
    hi = np.maximum(days - growth - 5.0, lo + 1.0)
    onset[cracked] = rng.uniform(lo, hi[cracked])
    main = rng.integers(0, 2, A)
    weight = np.empty((A, 2))
    weight[np.arange(A), main] = 1.0
    weight[np.arange(A), 1 - main] = rng.uniform(0.1, 1.0, A)
    with np.errstate(divide="ignore"):
        err_day = onset[:, None] + growth[:, None] * weight ** (-1.0 / power[:, None])
    err_day = np.where(cracked[:, None], err_day, math.inf)
    truth = Truth(
        names, oo, cracked, onset, growth, power, weight, err_day, start_s, days, floor_percent
    )

    # the runs' times: day x slot, jittered by an hour
    day = np.repeat(np.arange(days, dtype=float), runs_per_day)
    slot = np.tile(np.arange(runs_per_day), days)
    hour = 7.0 + slot * (8.0 if runs_per_day == 2 else 24.0 / runs_per_day)
    hour_a = hour[None, :] + rng.uniform(-1.0, 1.0, (A, R))
    tday = day[None, :] + hour_a / 24.0
    keep = np.ones((A, R), dtype=bool)
    gap = rng.random(A) < gap_fraction
    g0 = rng.uniform(commissioning_days, days, A)
    g1 = g0 + rng.uniform(5.0, 40.0, A)
    keep &= ~(gap[:, None] & (tday >= g0[:, None]) & (tday < g1[:, None]))

    # temperature: season + time of day + weather (fleet) + axle
    weather = np.zeros(days)
    e = rng.normal(0.0, 2.0, days)
    weather[0] = e[0] * 3.3 / 2.0
    for d in range(1, days):  # a year of days, not rows
        weather[d] = 0.8 * weather[d - 1] + e[d]
    season = 8.0 - 12.0 * np.cos(2.0 * math.pi * (tday - 20.0) / 365.25)
    diurnal = 3.0 * np.sin(2.0 * math.pi * (hour_a - 9.0) / 24.0)
    t_true = (
        season + diurnal + weather[np.minimum(tday.astype(int), days - 1)]
        + rng.normal(0.0, 1.5, (A, 1)) + rng.normal(0.0, 1.0, (A, R))
    )  # fmt: skip
    t_read = t_true + rng.normal(0.0, 1.0, (A, R))
    speed = rng.uniform(10.0, 45.0, (A, R))

    sigma_nom = np.where(oo, 0.2, 0.02)
    under = np.where(oo, 1.15, 1.0)
    rows_f, rows_s = [], []
    for m in range(2):
        f20 = MODE_HZ[m] * (1.0 + rng.normal(0.0, 0.005, A))
        beta = FREQUENCY_TEMPERATURE_COEFFICIENT * (1.0 + rng.normal(0.0, 0.05, A))
        shift = true_shift_percent(
            truth, np.repeat(np.arange(A), R), np.full(A * R, m), tday.reshape(-1)
        ).reshape(A, R)
        f_true = f20[:, None] * (1.0 + beta[:, None] * (t_true - 20.0)) * (1.0 - shift / 100.0)
        s_rep = sigma_nom[:, None] * np.exp(rng.normal(0.0, 0.25, (A, R)))
        f_meas = f_true + under[:, None] * s_rep * rng.normal(0.0, 1.0, (A, R))
        out = rng.random((A, R)) < outlier_rate
        size = rng.uniform(5.0, 50.0, (A, R)) * sigma_nom[:, None]
        f_meas = np.where(out, f_meas + np.where(rng.random((A, R)) < 0.5, -size, size), f_meas)
        stale = rng.random((A, R)) < stale_rate
        rows_f.append(np.where(stale, math.nan, f_meas))
        rows_s.append(np.where(stale, math.nan, s_rep))
    comm = tday < commissioning_days
    k = keep.reshape(-1)
    axle = np.repeat(names, R)[k]
    t_s = (start_s + tday.reshape(-1) * DAY_S)[k]

    def both(x: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.concatenate([x.reshape(-1)[k]] * 2)

    f_all = np.concatenate([rf.reshape(-1)[k] for rf in rows_f])
    s_all = np.concatenate([rs.reshape(-1)[k] for rs in rows_s])
    series = Series(
        np.concatenate([axle, axle]),
        np.repeat(np.array(MODES), axle.size),
        np.concatenate([t_s, t_s]),
        f_all,
        s_all,
        both(t_read),
        both(speed),
        np.concatenate([comm.reshape(-1)[k]] * 2),
        ~np.isfinite(f_all),
        True,
    )
    return series, truth


def write_csv(path: str | Path, series: Series) -> int:
    """Write ``series`` as a CSV with every column :func:`.table.read_csv` reads (ISO-8601
    times); returns the number of rows."""
    ts = np.datetime_as_string(
        (series.t_s * 1e3).astype("int64").astype("datetime64[ms]"), unit="ms"
    )

    def num(x: F64, fmt: str) -> NDArray[np.str_]:
        out = np.char.mod(fmt, np.nan_to_num(x))
        return np.where(np.isfinite(x), out, "")

    cols = [
        series.axle.astype(str),
        series.mode.astype(str),
        np.char.add(ts, "Z"),
        num(series.frequency_hz, "%.6f"),
        num(series.sigma_hz, "%.6f"),
        num(series.temperature_c, "%.3f"),
        num(series.speed_mps, "%.3f"),
        np.where(series.commissioning, "true", "false"),
        np.where(series.stale, "STALE", "OK"),
    ]
    line = cols[0]
    for c in cols[1:]:
        line = np.char.add(np.char.add(line, ","), c)
    header = (
        "axle,mode,start_time,frequency_hz,sigma_hz,temperature_c,speed_mps,commissioning,status"
    )
    Path(path).write_text(header + "\n" + "\n".join(line.tolist()) + "\n", encoding="utf-8")
    return int(line.size)


@dataclass(frozen=True)
class Score:
    """The issue's targets measured on one assessment of a simulated history.

    - ``healthy_axle_years``, ``false_inspect``, ``false_watch``: raises (a run from below to
      at-or-above the level) on axles without a crack, after commissioning;
    - ``cracks``: cracked axles whose true shift reaches the floor inside the history, with the
      lead [days] of the first INSPECT (or URGENT) raised after the crack began and before that
      day (``nan``: none);
      ``early_inspect``: INSPECT on a cracked axle before its crack began;
    - ``coverage_hits``, ``coverage_cases``: the days-to-error 90 % interval of a mode whose
      floor is ahead and that is itself at INSPECT or URGENT, holding the true remaining days
      (no interval: a miss), at the axle's first INSPECT and every 7 days after it until the
      floor (``at_inspect_*``: at the first INSPECT only; ``bounded_*``: the cases with a
      bounded interval).
    """

    healthy_axle_years: float
    false_inspect: int
    false_watch: int
    early_inspect: int
    leads: F64
    coverage_hits: int
    coverage_cases: int
    at_inspect_hits: int
    at_inspect_cases: int
    bounded_hits: int = 0
    bounded_cases: int = 0

    @property
    def detected_30(self) -> int:
        return int(np.count_nonzero(self.leads >= 30.0))


def score(truth: Truth, rows: dict[str, NDArray[np.generic]],
          commissioning_days: float = 30.0) -> Score:  # fmt: skip
    """Score an assessment's rows (``Assessment.rows``) against the truth."""
    from .engine import ADVISORIES

    axle_idx = {str(n): i for i, n in enumerate(truth.names)}
    names = rows["axle"].astype(str)
    ai = np.array([axle_idx[a] for a in np.unique(names)])
    inv = np.unique(names, return_inverse=True)[1]
    a_of_row = ai[inv]
    day = (rows["start_time_s"].astype(float) - truth.start_s) / DAY_S
    lvl = np.array([ADVISORIES.index(str(x)) for x in np.unique(rows["advisory"])])[
        np.unique(rows["advisory"].astype(str), return_inverse=True)[1]
    ]
    mode_i = np.where(rows["mode"].astype(str) == MODES[0], 0, 1)
    # axle-level series: the mode_1 rows carry the axle's advisory at their time
    false_i = false_w = early = 0
    years = 0.0
    leads: list[float] = []
    cov_hits = cov_cases = ai_hits = ai_cases = b_hits = b_cases = 0
    for a in np.unique(a_of_row):
        sel = np.flatnonzero(a_of_row == a)
        sel = sel[np.argsort(day[sel], kind="stable")]
        d, lv = day[sel], lvl[sel]
        after = d >= commissioning_days
        # the level before each run, NONE before the first run after commissioning: an axle
        # already at a level when its chart starts raised it then
        prev = np.where(after, np.concatenate([[0], lv[:-1]]), 0)
        prev[np.argmax(after)] = 0
        rise_i = after & (lv >= 2) & (prev < 2)
        rise_w = after & (lv >= 1) & (prev < 1)
        if not truth.cracked[a]:
            years += max(float(d[-1]) - commissioning_days, 0.0) / 365.25
            false_i += int(np.count_nonzero(rise_i))
            false_w += int(np.count_nonzero(rise_w))
            continue
        early += int(np.count_nonzero(rise_i & (d < truth.onset_day[a])))
        e_day = float(np.min(truth.error_day[a]))
        if not e_day <= truth.days:
            continue
        # detected: an INSPECT raised at or after the crack began (one raised before and never
        # cleared is an early, false, INSPECT, not a detection)
        hit = np.flatnonzero(rise_i & (d >= truth.onset_day[a]) & (d < e_day))
        if hit.size == 0:
            leads.append(math.nan)
            continue
        t_ins = float(d[hit[0]])
        leads.append(e_day - t_ins)
        for m in range(2):
            em = float(truth.error_day[a, m])
            if not em <= truth.days:
                continue
            ms = np.flatnonzero((a_of_row == a) & (mode_i == m))
            ms = ms[np.argsort(day[ms], kind="stable")]
            checks = np.arange(t_ins, em, 7.0)
            for c_i, c in enumerate(checks):
                j = ms[np.searchsorted(day[ms], c, side="right") - 1]
                if str(rows["mode_advisory"][j]) not in ("INSPECT", "URGENT"):
                    continue  # the forecast is relied on where the mode itself is flagged
                truth_left = em - day[j]
                lo_ = float(rows["days_to_error_lo"][j])
                hi_ = float(rows["days_to_error_hi"][j])
                inside = bool(np.isfinite(lo_) and lo_ <= truth_left <= hi_)
                cov_cases += 1
                cov_hits += int(inside)
                if math.isfinite(hi_):
                    b_cases += 1
                    b_hits += int(inside)
                if c_i == 0:
                    ai_cases += 1
                    ai_hits += int(inside)
    return Score(years, false_i, false_w, early, np.array(leads), cov_hits, cov_cases,
                 ai_hits, ai_cases, b_hits, b_cases)  # fmt: skip
