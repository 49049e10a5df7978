"""A fit whose unbounded Levenberg-Marquardt run runs away is decided by the bounded fit, and a
fit that still cannot be computed is a rejected fit with its reason, never an exception.

The output-only whirl-pair fit frees the log of the forward whirl's residue relative to the
backward one's, ln r (bounds +-0.5), and tries the unbounded Levenberg-Marquardt first. As r
grows the pair is one whirl and the linear coefficients absorb the scale: the model fades along
ln r (its derivative falls as the ratio's effect does), so the Gauss-Newton step in ln r grows
as that effect shrinks, and on a long at-speed record (tens of thousands of such evaluations)
one step jumped past ln r = 709: ``math.exp`` raised OverflowError and ended the replay (issue
20). Seen mid-fit on three 10-minute records at 100 km/h: ln r up to 41 and down to -73.

Here the same mechanism on a residual whose parameter enters through exp and fades slowly: the
unbounded run overflows deterministically (the failure before the fix); the bounded fit then
decides, and its minimum at the bound is what the pair fit rejects ("fit hit a bound").
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from wheelset_monitor.monitor.fitkit import fit_in_bounds

W = np.linspace(0.0, 1.0, 20)
P = 0.02  # how slowly the model fades along the parameter
TOLS = {"xtol": 1e-10, "ftol": 1e-12, "gtol": 1e-12, "max_nfev": 200}


def _fun(x: np.ndarray) -> np.ndarray:
    r = math.exp(float(x[0]))  # a ratio parameterised by its log, as the pair's
    return np.asarray(1.0 + W / r**P)


def _jac(x: np.ndarray) -> np.ndarray:
    r = math.exp(float(x[0]))
    return np.asarray((-P * W / r**P)[:, None])


def test_a_runaway_unbounded_run_is_decided_by_the_bounded_fit() -> None:
    seen: list[float] = []

    def fun(x: np.ndarray) -> np.ndarray:
        seen.append(float(x[0]))
        return _fun(x)

    lo, hi = np.array([-0.5]), np.array([0.5])
    sol = fit_in_bounds(fun, _jac, np.array([0.0]), lo, hi, np.array([0.1]), TOLS)
    assert max(seen) > 700.0  # the unbounded run did run away
    assert lo[0] <= float(sol.x[0]) <= hi[0]
    assert float(sol.x[0]) == pytest.approx(hi[0], abs=1e-12)  # at the bound: rejected
    assert np.all(np.isfinite(sol.fun))
