"""Choosing a fit's start cheaply: scout fits at a loose tolerance, decided as the full fits are.

The whirl-pair fits (FRF, :mod:`monitor.whirl`; output-only, :mod:`monitor.oma`) fit each mode
from several starts (the coarse peak as either whirl or the pair's centre), keep the start with
the smallest chi-square, and fit once more on the band centred on its result. The fits from
the starts only choose: their result places the last band, whose lines are a discrete
selection (the lines within the band), and their chi-squares are compared. Converged to the
full tolerance (x and f to 1e-10 / 1e-12 relative) they cost most of an update at speed: a
poor side band converges linearly, 20 and more evaluations, and ends far from the winner.

Scouted, each start's fit stops at :data:`SCOUT_TOLERANCES`; its result decides as the full
fit's would unless the choice is within reach of what the looser tolerance leaves:

- **the winner** (:func:`pick`): the smallest chi-square among the good fits wins when every
  other good fit's chi-square is larger by more than :data:`TIE_RELATIVE` (a relative margin
  far above what the scout leaves of a converged chi-square, see the tests); the winner, and
  the fits tied with it, are then converged fully from their scouts' results (a few
  evaluations) and compared again, so the result that places the last band is a converged one;
- **a failed scout**: when none is good, all are converged fully (a scout never fails where the
  full fit would not in the tests; it may stop just short of a bound that the converged fit
  hits, which the winner's convergence catches).

The last fit starts from the winner's converged result, so the estimate is the full path's to
its tolerance (tested: ``test/unit/monitor/test_scout.py``). :func:`settled` tells whether a
band chosen from a centre stays the same over a reach (for a centre known only to a bound).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol, TypeVar

import numpy as np

__all__ = [
    "REACH_SIGMA",
    "SCOUT_TOLERANCES",
    "TIE_RELATIVE",
    "Scouted",
    "pick",
    "settled",
]

#: Stopping tolerances of a scout fit (MINPACK's relative x and sum-of-squares tests): the
#: last step shorter than 1e-6 of the parameters' scaled norm, or the relative decrease of the
#: sum of squares below 1e-8 (with a sum of squares of a few hundred, a step of about 1e-3 of a
#: sigma); the full fits use 1e-10 / 1e-12.
SCOUT_TOLERANCES: dict[str, Any] = {"xtol": 1e-6, "ftol": 1e-8, "gtol": 1e-12, "max_nfev": 300}
#: Chi-squares closer than this (relative) are a tie: both fits are converged fully.
TIE_RELATIVE = 1e-4
#: A scout's centre lies within this many of its sigmas of the converged centre (measured:
#: below 0.01 in the tests).
REACH_SIGMA = 0.05


class Scouted(Protocol):
    """What :func:`pick` reads of a fit: whether it is good and its reduced chi-square."""

    @property
    def ok(self) -> bool: ...

    @property
    def chi2(self) -> float: ...


F = TypeVar("F", bound=Scouted)


def pick(fits: list[F], refine: Callable[[int], F], converged: Sequence[int] = ()) -> int | None:
    """The index of the good fit with the smallest chi-square, converged fully (None when none
    is good). Scouted fits in ``fits`` are replaced in place by ``refine(i)`` (the same start
    converged fully, best from the scout's result): the winner and the fits tied with it
    (:data:`TIE_RELATIVE`), or all of them when none is good (a scout that failed where the
    full fit would not); then compared again, until the winner is a converged fit. A scout
    stopped just short of a bound counts as good where the converged fit hits the bound: as
    the winner it is converged and drops out; as a loser it does not matter. ``converged``:
    the indices of fits that are full fits already (never refined)."""
    refined: set[int] = set(converged)
    while True:
        good = [i for i, e in enumerate(fits) if e.ok]
        best: int | None = None
        if good:
            best = min(good, key=lambda i: fits[i].chi2)
            c = fits[best].chi2
            ties = [i for i in good if i != best and not fits[i].chi2 > c + TIE_RELATIVE * abs(c)]
            todo = [i for i in (best, *ties) if i not in refined]
        else:
            todo = [i for i in range(len(fits)) if i not in refined]
        if not todo:
            return best
        for i in todo:
            fits[i] = refine(i)
            refined.add(i)


def settled(lines_at: Callable[[float], Sequence[Any]], centre: float, reach: float) -> bool:
    """Whether every discrete selection ``lines_at(c)`` makes (arrays of line indices or
    masks; each an interval of lines whose edges move monotonically with ``c``) is the same
    at ``centre`` - ``reach``, ``centre`` and ``centre`` + ``reach``: then any centre within
    ``reach`` gives the same band."""
    if not (math.isfinite(centre) and math.isfinite(reach)):
        return False
    mid = lines_at(centre)
    for c in (centre - reach, centre + reach):
        other = lines_at(c)
        if len(other) != len(mid):
            return False
        for a, b in zip(mid, other, strict=True):
            if not np.array_equal(np.asarray(a), np.asarray(b)):
                return False
    return True
