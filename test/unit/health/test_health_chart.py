"""The health chart's statistics: Siegmund's thresholds against measured run lengths on N(0, 1)
data, and its robustness (one outlier, a confirmed step, runs without an estimate)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.health.chart import (
    CONFIRMED,
    NOT_CHARTED,
    OUTLIER,
    USED,
    run_chart,
    siegmund_arl,
    threshold,
)


def test_threshold_inverts_siegmund() -> None:
    k = np.array([0.5, 1.0, 2.0, 4.0])
    h = threshold(k, 50_000.0)
    assert siegmund_arl(h, k) == pytest.approx(50_000.0, rel=1e-6)
    assert np.all(np.diff(h) < 0)  # a larger reference needs a lower threshold


@pytest.mark.parametrize("k", [0.5, 1.0])
def test_in_control_run_length_is_siegmunds(k: float) -> None:
    """600 series of N(0, 1): the mean run length to the first crossing of h (set for an ARL0
    of 200) is Siegmund's within 15 % (standard error of the mean about 4 %); the robust
    parts (outlier hold, winsorising) only lengthen it."""
    arl0 = 200.0
    h = float(threshold(k, arl0)[0])
    rng = np.random.default_rng(11)
    ns, n = 600, 2500
    z = rng.normal(size=(ns, n))
    res = run_chart(z, np.ones((ns, n), bool), np.zeros((ns, n)), np.full(ns, k))
    crossed = res.stat >= h
    assert crossed.any(axis=1).all()
    first = np.argmax(crossed, axis=1) + 1
    assert float(np.mean(first)) == pytest.approx(arl0, rel=0.15)


def test_one_outlier_does_not_move_the_chart() -> None:
    z = np.zeros((1, 40))
    z[0, 20] = 60.0  # one wrong peak
    res = run_chart(z, np.ones((1, 40), bool), np.zeros((1, 40)), np.array([0.5]))
    assert np.all(res.stat == 0.0)
    assert res.flag[0, 20] == OUTLIER
    assert np.all(np.delete(res.flag[0], 20) == USED)
    # the last run an outlier: held, provisionally an outlier, the chart unmoved
    z2 = np.zeros((1, 10))
    z2[0, -1] = 60.0
    res2 = run_chart(z2, np.ones((1, 10), bool), np.zeros((1, 10)), np.array([0.5]))
    assert res2.stat[0, -1] == 0.0
    assert res2.flag[0, -1] == OUTLIER


def test_a_step_is_confirmed_by_the_next_run() -> None:
    z = np.zeros((1, 30))
    z[0, 15:] = 12.0  # a real step (e.g. a sudden crack growth): every run after it agrees
    res = run_chart(z, np.ones((1, 30), bool), np.zeros((1, 30)), np.array([0.5]))
    assert res.flag[0, 15] == CONFIRMED
    assert res.flag[0, 16] == CONFIRMED
    assert res.stat[0, 15] == 0.0  # held for one run
    assert res.stat[0, 16] > 5.0  # then both count (winsorised to k + 2.5 above the level)
    assert np.all(np.diff(res.stat[0, 16:]) >= 0)  # and the runs after it
    assert res.stat[0, -1] > 40.0
    assert np.all(np.isin(res.flag[0, 15:-1], [USED, CONFIRMED]))  # the last: still held
    # two wrong peaks in a row that disagree are both outliers
    z2 = np.zeros((1, 30))
    z2[0, 10], z2[0, 11] = 20.0, 45.0
    res2 = run_chart(z2, np.ones((1, 30), bool), np.zeros((1, 30)), np.array([0.5]))
    assert np.all(res2.stat == 0.0)
    assert res2.flag[0, 10] == OUTLIER
    assert res2.flag[0, 11] == OUTLIER


def test_runs_without_an_estimate_leave_the_chart() -> None:
    rng = np.random.default_rng(3)
    z = rng.normal(0.8, 1.0, (1, 200))
    valid = np.ones((1, 200), bool)
    valid[0, 50:120] = False  # a workshop stay, STALE runs
    res = run_chart(z, valid, np.zeros((1, 200)), np.array([0.5]))
    assert np.all(res.stat[0, 50:120] == res.stat[0, 49])
    assert np.all(res.flag[0, 50:120] == NOT_CHARTED)
    # the same as the chart over the valid runs alone
    alone = run_chart(z[:, valid[0]], np.ones((1, 130), bool), np.zeros((1, 130)),
                      np.array([0.5]))  # fmt: skip
    assert res.stat[0, -1] == pytest.approx(alone.stat[0, -1])


def test_dead_zone_absorbs_a_baseline_offset() -> None:
    """A constant offset of 1.5 run sigmas (a baseline off by its own uncertainty): with the
    dead zone set to it, the chart crosses h as often as without any offset; without the dead
    zone, all the time."""
    rng = np.random.default_rng(5)
    z = rng.normal(size=(200, 2000))
    k = np.full(200, 0.5)
    ones = np.ones(z.shape, bool)
    h = float(threshold(0.5, 200.0)[0])

    def crossings(res_stat: np.ndarray) -> int:
        up = res_stat >= h
        return int(np.count_nonzero(up[:, 1:] & ~up[:, :-1]))

    plain = crossings(run_chart(z, ones, np.zeros(z.shape), k).stat)
    absorbed = crossings(run_chart(z + 1.5, ones, np.full(z.shape, 1.5), k).stat)
    exposed = crossings(run_chart(z + 1.5, ones, np.zeros(z.shape), k).stat)
    assert plain > 500  # 400,000 runs at an ARL of about 200 (restarts after each crossing)
    assert absorbed == pytest.approx(plain, rel=0.1)
    assert exposed < 300  # it never comes back below h: one crossing per series at most
    assert np.all(run_chart(z + 1.5, ones, np.zeros(z.shape), k).stat[:, -1] > 100)
