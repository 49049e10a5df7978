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
unbounded run overflowed deterministically (the failure before the fix); it now stops at its
first point more than ``LEFT_BOUNDS_SPANS`` spans outside the bounds (a minimum out there does
not count anyway, issue 21: the evaluations it spent getting there cost 6 % of a replay at
100 km/h), the bounded fit then decides, and its minimum at the bound is what the pair fit
rejects ("fit hit a bound").
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from wheelset_monitor.monitor.fitkit import LEFT_BOUNDS_SPANS, finite, fit_in_bounds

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
    far = hi[0] + LEFT_BOUNDS_SPANS * (hi[0] - lo[0])
    # The unbounded run goes to ln r = 709 and beyond (an overflow) when let run; it stops
    # at its first point that far out, before the model is evaluated there.
    assert max(seen) <= far
    assert lo[0] <= float(sol.x[0]) <= hi[0]
    assert float(sol.x[0]) == pytest.approx(hi[0], abs=1e-12)  # at the bound: rejected
    assert np.all(np.isfinite(sol.fun))


def test_an_unbounded_run_into_an_overflow_is_decided_by_the_bounded_fit() -> None:
    """A residual that is not finite where the unbounded run goes (a resonance whose damping
    ran to zero: its term overflows) stops that run at its first such evaluation
    (FloatingPointError from fitkit.finite) and the bounded fit decides. Before, MINPACK went
    on with the NaNs, and the output-only fit's lstsq on them (LAPACK's SVD iterating to its
    limit, printing "DLASCL parameter number 4 had an illegal value") made a 60 s record take
    minutes to replay."""
    outside: list[float] = []

    def fun(x: np.ndarray) -> np.ndarray:
        if float(x[0]) < 0.5:  # the model's domain ends here (as an overflow)
            outside.append(float(x[0]))
            return np.full(W.size, np.nan)
        return np.asarray(x[0] * (1.0 + W))  # the unbounded minimum: x = 0

    def jac(x: np.ndarray) -> np.ndarray:
        return np.asarray((1.0 + W)[:, None])

    lo, hi = np.array([0.6]), np.array([2.0])
    sol = fit_in_bounds(fun, jac, np.array([1.0]), lo, hi, np.array([0.1]), TOLS)
    assert len(outside) == 1  # the unbounded run stopped at its first step out
    assert np.all(np.isfinite(sol.fun))
    assert float(sol.x[0]) == pytest.approx(0.6, abs=1e-9)  # the bounded minimum
    with pytest.raises(FloatingPointError, match="not finite"):
        finite(np.array([1.0, np.inf]))


def test_an_output_only_record_whose_fit_overflowed_replays_quietly(tmp_path: Path) -> None:
    """The record that found it (study_pod's false-alarm seed 20010: 60 s, accelerations alone,
    100 km/h, FE 30 elements): its replay printed numpy overflow warnings and LAPACK's DLASCL
    line and ran for minutes (over 3 CPU minutes when stopped); now a few seconds, no stderr
    noise, both modes estimated."""
    import json
    import time

    from helpers import run_cli

    bag = tmp_path / "bag"
    proc = run_cli("synth", "-o", bag, "--fe", "30", "--duration", "60", "--seed", "20010",
                   "--no-forces", "--speed", "27.7778")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    t0 = time.monotonic()
    proc = run_cli("replay", bag, "-o", tmp_path / "out", "--no-plots")
    assert proc.returncode == 0, proc.stderr
    assert time.monotonic() - t0 < 60.0
    for noise in ("RuntimeWarning", "DLASCL", "overflow"):
        assert noise not in proc.stderr, proc.stderr
    modes = json.loads((tmp_path / "out" / "report.json").read_text())["modes"]
    assert all(m["frequency_hz"] is not None for m in modes[:2]), modes


def test_without_the_far_stop_the_run_overflows_and_the_bounded_fit_still_decides(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The same fit with the far stop out of reach: the unbounded run goes past ln r = 700
    (to its overflow), and the bounded fit decides as before."""
    import wheelset_monitor.monitor.fitkit as fitkit

    monkeypatch.setattr(fitkit, "LEFT_BOUNDS_SPANS", 1e9)
    seen: list[float] = []

    def fun(x: np.ndarray) -> np.ndarray:
        seen.append(float(x[0]))
        return _fun(x)

    lo, hi = np.array([-0.5]), np.array([0.5])
    sol = fitkit.fit_in_bounds(fun, _jac, np.array([0.0]), lo, hi, np.array([0.1]), TOLS)
    assert max(seen) > 700.0
    assert float(sol.x[0]) == pytest.approx(hi[0], abs=1e-12)
