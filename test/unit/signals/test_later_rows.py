"""The pipelines' order check (signals.guard.later_rows) against a plain loop over the rows:
in order, out of order, repeated times, after a reset (no last time)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from wheelset_monitor.signals.guard import later_rows


@given(
    st.lists(st.integers(min_value=0, max_value=30), max_size=40),
    st.one_of(st.just(math.nan), st.integers(min_value=-1, max_value=30).map(float)),
)
def test_later_rows_is_a_running_maximum(times: list[int], last: float) -> None:
    ts = np.array(times, dtype=float)
    want, top = [], last
    for t in times:
        ok = not t <= top
        want.append(ok)
        top = t if ok else top
    assert later_rows(ts, last).tolist() == want


def test_later_rows_in_order_and_not() -> None:
    assert later_rows(np.array([1.0, 2.0, 3.0]), math.nan).tolist() == [True] * 3
    assert later_rows(np.array([1.0, 2.0, 3.0]), 2.0).tolist() == [False, False, True]
    assert later_rows(np.array([1.0, 3.0, 2.0, 4.0]), 0.0).tolist() == [True, True, False, True]
