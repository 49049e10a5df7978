"""The replay's data clock takes a message's median stamp as np.median does, by a shortcut when
the stamps are in order (bag/replay.py: _DataClock.see)."""

from __future__ import annotations

import numpy as np
import pytest

from wheelset_monitor.bag.replay import _DataClock


@pytest.mark.parametrize("n", [1, 2, 3, 4, 200, 201])
def test_median_stamp_is_numpys(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(50):
        t = np.sort(rng.normal(1.8e9, 10.0, n))
        for stamps in (t, rng.permutation(t)):
            clock = _DataClock()
            assert clock.see(stamps)
            assert clock.t == float(np.median(stamps))  # bit for bit
        if n > 2:
            bad = t.copy()
            bad[n // 2] = np.nan  # np.median: NaN, so the clock does not move
            clock = _DataClock()
            assert not clock.see(bad)
            assert clock.t == -np.inf
