"""The issue's targets, on fewer simulated fleet-years than the bench (two report seeds, not
tuning ones), and the assessment's contract on a small history."""

from __future__ import annotations

import math
from datetime import datetime

import numpy as np
import pytest

from wheelset_monitor.health import ADVISORIES, Assessment, HealthConfig, assess
from wheelset_monitor.health.simulate import Score, score, simulate_fleet
from wheelset_monitor.health.table import Series


@pytest.fixture(scope="module")
def scored() -> list[tuple[Assessment, Score]]:
    out = []
    for seed in (300, 301):  # not among the tuning seeds 0-19
        series, truth = simulate_fleet(seed=seed)
        a = assess(series)
        out.append((a, score(truth, a.rows)))
    return out


def test_targets_on_two_report_seeds(scored: list[tuple[Assessment, Score]]) -> None:
    years = sum(s.healthy_axle_years for _, s in scored)
    false_i = sum(s.false_inspect for _, s in scored)
    leads = np.concatenate([s.leads for _, s in scored])
    hits = sum(s.coverage_hits for _, s in scored)
    cases = sum(s.coverage_cases for _, s in scored)
    assert years > 100
    # <= 1 false INSPECT per 100 healthy axle-years (here: at most 2 in ~130 axle-years)
    assert false_i <= 2, (false_i, years)
    # INSPECT >= 30 days before the floor for >= 85 % of the growing cracks (here >= 80 %)
    assert leads.size >= 40
    assert np.count_nonzero(leads >= 30.0) / leads.size >= 0.80, leads
    # the days-to-error 90 % interval holds the truth in 80-95 % of the cases
    assert cases > 300
    assert 0.78 <= hits / cases <= 0.97, (hits, cases)


def test_advisories_contract(scored: list[tuple[Assessment, Score]]) -> None:
    a = scored[0][0]
    axles = a.axles
    levels = [ADVISORIES.index(x["advisory"]) for x in axles]
    assert levels == sorted(levels, reverse=True)  # worst first
    for x in axles:
        assert x["judged"]
        assert 0.0 <= x["health_index"] <= 1.0
        datetime.fromisoformat(x["since"].replace("Z", "+00:00"))
        assert x["evidence"].endswith(".")
        assert x["evidence"].count(". ") == 0
        assert [m["mode"] for m in x["modes"]] == ["mode_1", "mode_2"]
        for m in x["modes"]:
            lo, hi = m["trend_interval"]
            if m["trend_hz_per_day"] is not None:  # None: too few runs in the last window
                assert lo <= m["trend_hz_per_day"] <= hi
            d, (dlo, dhi) = m["days_to_error"], m["days_to_error_interval"]
            if d is not None and dlo is not None and dhi is not None:
                assert dlo <= d <= dhi
    urgent = [x for x in axles if x["advisory"] == "URGENT"]
    assert urgent
    assert all("out of service" in x["evidence"] for x in urgent)
    healthy = [x for x in axles if x["advisory"] == "NONE"]
    assert len(healthy) > 50
    assert all(x["evidence"].startswith("No sustained") for x in healthy)


def _history(n: int, rng: np.random.Generator, outlier_at: int | None = None) -> Series:
    t = np.asarray(1.7e9 + np.arange(n) * 43200.0, dtype=np.float64)
    temp = 10.0 + 8.0 * np.sin(np.arange(n) / 60.0) + rng.normal(0, 2.0, n)
    f = 89.5 * (1 - 0.00013 * (temp - 20.0)) + rng.normal(0, 0.02, n)
    if outlier_at is not None:
        f[outlier_at] -= 3.0  # a wrong peak: 150 sigma low
    comm = np.arange(n) < 60
    return Series(np.full(n, "/a"), np.full(n, "mode_1"), t, f, np.full(n, 0.02), temp,
                  np.full(n, math.nan), comm, np.zeros(n, bool), True)  # fmt: skip


@pytest.mark.parametrize("where", [300, 599])
def test_one_bad_run_raises_no_advisory(where: int) -> None:
    rng = np.random.default_rng(2)
    a = assess(_history(600, rng, outlier_at=where))
    ax = a.axles[0]
    assert ax["advisory"] == "NONE", ax["evidence"]
    assert set(a.rows["advisory"]) == {"NONE"}
    assert a.rows["flag"][where] == "outlier"
    assert ax["modes"][0]["outliers"] == 1


def test_stale_runs_and_gaps_change_nothing_but_counts() -> None:
    rng = np.random.default_rng(4)
    base = _history(600, rng)
    a0 = assess(base)
    f = base.frequency_hz.copy()
    stale = np.zeros(600, bool)
    stale[200:260] = True  # a month of STALE runs: no estimate
    f[stale] = math.nan
    s1 = Series(base.axle, base.mode, base.t_s, f, base.sigma_hz, base.temperature_c,
                base.speed_mps, base.commissioning, stale, True)  # fmt: skip
    a1 = assess(s1)
    assert a1.axles[0]["advisory"] == "NONE"
    assert a1.axles[0]["modes"][0]["no_estimate"] == 60
    assert a1.rows["cusum"][-1] == pytest.approx(a0.rows["cusum"][-1], abs=2.0)
    assert a1.counts["stale"] == 60


def test_commissioning_from_first_runs_when_none_marked() -> None:
    rng = np.random.default_rng(6)
    s = _history(300, rng)
    unmarked = Series(s.axle, s.mode, s.t_s, s.frequency_hz, s.sigma_hz, s.temperature_c,
                      s.speed_mps, np.zeros(300, bool), s.stale, False)  # fmt: skip
    a = assess(unmarked, HealthConfig(commissioning_runs=25))
    assert int(np.count_nonzero(a.rows["commissioning"])) == 25
    assert a.axles[0]["modes"][0]["commissioning_runs"] == 25


def test_a_steady_fall_is_inspected_and_forecast() -> None:
    """An FRF axle falling 0.004 %/day from day 60 (the 0.4 % floor at day 160): INSPECT
    before day 130 and, at day 130, a forecast interval holding the truth (30 days)."""
    rng = np.random.default_rng(8)
    n = 2 * 130
    s = _history(n, rng)
    day = np.arange(n) / 2.0
    fall = np.where(day > 60, 0.004 * (day - 60), 0.0) / 100 * 89.5
    s2 = Series(s.axle, s.mode, s.t_s, s.frequency_hz - fall, s.sigma_hz, s.temperature_c,
                s.speed_mps, s.commissioning, s.stale, True)  # fmt: skip
    a = assess(s2)
    m = a.axles[0]["modes"][0]
    assert a.axles[0]["advisory"] in ("INSPECT", "URGENT")
    first = np.flatnonzero(np.isin(a.rows["advisory"], ["INSPECT", "URGENT"]))[0]
    assert day[first] < 100
    lo, hi = m["days_to_error_interval"]
    assert lo <= 30.0 <= hi, m
    assert m["trend_hz_per_day"] == pytest.approx(-0.004 / 100 * 89.5, rel=0.3)


def test_unjudged_axle_and_rejected_rows() -> None:
    """An axle whose runs all lack an estimate is not judged (no health index, evidence says
    why); rows with a non-positive sigma are rejected and counted, never used."""
    rng = np.random.default_rng(9)
    good = _history(200, rng)
    n = 50
    t_b = np.asarray(1.7e9 + np.arange(n) * 43200.0, dtype=np.float64)
    bad = Series(np.full(n, "/b"), np.full(n, "mode_1"), t_b,
                 np.full(n, math.nan), np.full(n, math.nan), np.full(n, 10.0),
                 np.full(n, math.nan), np.zeros(n, bool), np.ones(n, bool), True)  # fmt: skip
    sig = good.sigma_hz.copy()
    sig[150] = -1.0
    good2 = Series(good.axle, good.mode, good.t_s, good.frequency_hz, sig, good.temperature_c,
                   good.speed_mps, good.commissioning, good.stale, True)  # fmt: skip
    from wheelset_monitor.health.table import concat

    a = assess(concat([good2, bad]))
    by = {x["axle"]: x for x in a.axles}
    assert by["/b"]["judged"] is False
    assert by["/b"]["health_index"] is None
    assert by["/b"]["evidence"].startswith("Not judged")
    assert by["/a"]["judged"] is True
    assert a.counts["rejected"] == 1
    assert a.rows["flag"][np.flatnonzero(a.rows["axle"] == "/a")[150]] == "rejected"
