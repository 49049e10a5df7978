"""Narrow lines in a spectrum: spikes above their neighbourhoods, runs of lines and their centres
(the output-only fit's line detection, docs/output-only.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["clusters", "grow", "nanmean", "spikes"]


def spikes(s: NDArray[np.float64], valid: NDArray[np.bool_], ratio: float) -> NDArray[np.bool_]:
    """Lines at least ``ratio`` times above both neighbourhoods 3-4 lines away."""
    n = s.size
    out = np.zeros(n, dtype=bool)
    if n < 9:
        return out
    x = np.where(valid, s, np.nan)
    left = np.full(n, np.nan)
    right = np.full(n, np.nan)
    with np.errstate(invalid="ignore"):
        left[4:] = nanmean(np.stack([x[1:-3], x[0:-4]]))
        right[:-4] = nanmean(np.stack([x[3:-1], x[4:]]))
        side = np.fmax(left, right)
        return np.asarray(valid & np.isfinite(side) & (s > ratio * side), dtype=bool)


def nanmean(stack: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mean over axis 0 of the finite entries (NaN where none), without warnings."""
    ok = np.isfinite(stack)
    cnt = np.count_nonzero(ok, axis=0)
    tot = np.sum(np.where(ok, stack, 0.0), axis=0)
    return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def grow(mask: NDArray[np.bool_], k: int) -> NDArray[np.bool_]:
    if k <= 0 or not mask.any():
        return mask
    out = mask.copy()
    for j in range(1, k + 1):
        out[j:] |= mask[:-j]
        out[:-j] |= mask[j:]
    return out


def clusters(f: NDArray[np.float64], mask: NDArray[np.bool_]) -> list[float]:
    """Centres [Hz] of runs of True."""
    out: list[float] = []
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return out
    start = prev = int(idx[0])
    for i in [*idx[1:].tolist(), -10]:
        if i != prev + 1:
            out.append(float(0.5 * (f[start] + f[prev])))
            start = i
        prev = i
    return out
