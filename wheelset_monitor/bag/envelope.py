"""Bounded summaries of a replay's outputs: the plots' per-bucket envelope of a signal of any
length (:class:`Envelope`) and the running rms and peak of the bending deflection at the three
stations (:class:`RunningStats`)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..deflection import STATIONS

__all__ = ["Envelope", "RunningStats"]


class Envelope:
    """Min/max of a signal per time bucket: a plot of any length in bounded memory."""

    def __init__(self, t0: float, t1: float, width: int, columns: int) -> None:
        self.t0 = t0
        self.span = max(t1 - t0, 1e-9)
        self.width = width
        self.lo = np.full((width, columns), np.inf)
        self.hi = np.full((width, columns), -np.inf)

    def add(self, t: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        if t.size == 0:
            return
        k0 = self._bucket(float(t.min()))
        if k0 == self._bucket(float(t.max())):  # the block lies in one bucket (most do)
            np.minimum(self.lo[k0], v.min(axis=0), out=self.lo[k0])
            np.maximum(self.hi[k0], v.max(axis=0), out=self.hi[k0])
            return
        k = np.clip(((t - self.t0) / self.span * self.width).astype(int), 0, self.width - 1)
        step = k[1:] != k[:-1]
        if bool(np.all(k[1:] >= k[:-1])):
            # Times in order (the usual case): each bucket's samples are one run, reduced per
            # run (the same min/max as the scatter below, at a fraction of its cost).
            starts = np.flatnonzero(np.concatenate(([True], step)))
            kk = k[starts]
            self.lo[kk] = np.minimum(self.lo[kk], np.minimum.reduceat(v, starts, axis=0))
            self.hi[kk] = np.maximum(self.hi[kk], np.maximum.reduceat(v, starts, axis=0))
            return
        np.minimum.at(self.lo, k, v)
        np.maximum.at(self.hi, k, v)

    def _bucket(self, t: float) -> int:
        """The bucket of time ``t``: the arithmetic of :meth:`add`'s array expression."""
        return min(max(int((t - self.t0) / self.span * self.width), 0), self.width - 1)

    def series(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        ok = np.isfinite(self.lo[:, 0])
        t = self.t0 + (np.arange(self.width) + 0.5) / self.width * self.span
        return t[ok], self.lo[ok], self.hi[ok]


class RunningStats:
    """Running rms and peak of the bending deflection at the three stations."""

    def __init__(self) -> None:
        self.n = 0
        self.sum2 = np.zeros(3)
        self.peak = np.zeros(3)

    def add(self, v: NDArray[np.float64]) -> None:
        if v.size:
            self.n += v.shape[0]
            self.sum2 += np.sum(v * v, axis=0)
            self.peak = np.maximum(self.peak, np.max(np.abs(v), axis=0))

    def as_dict(self) -> dict[str, dict[str, float | None]]:
        out: dict[str, dict[str, float | None]] = {}
        for i, name in enumerate(STATIONS):
            rms = math.sqrt(self.sum2[i] / self.n) if self.n else None
            out[name] = {"rms_m": rms, "peak_m": float(self.peak[i]) if self.n else None}
        return out
