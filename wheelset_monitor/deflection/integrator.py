"""The streaming modal integrator: contact forces in, modal coordinates out (no clocks).

Each elastic mode is a damped oscillator ``eta'' + 2 zeta w eta' + w^2 eta = p``,
``p = Phi^T B [Q1, Q2]^T``, discretised with its exact poles and a numerator fitted to the
continuous FRF of a band-limited force (:mod:`.filters`); a mode above Nyquist gets a double
real pole instead. The forces enter as one complex signal ``Q1 + j Q2``: the all-pole parts run
as ``sosfilt`` cascades over it (one for the rigid modes, one per pair of elastic modes), each
mode takes ``y_r = g_r1 Re(v) + g_r2 Im(v)`` and two short FIRs give ``eta_r`` and ``eta_r'``.
The rigid modes are seen through a fourth-order high-pass (``rigid_highpass_*``).

Samples first pass the time-base guard (:class:`~wheelset_monitor.signals.TimeBaseGuard`: its
rejections, held jumps back and resets are merged into :attr:`ModalIntegrator.counts`). The
accepted ones are placed on a sample grid (anchor time, steps from it, an interval refined at
the first on-grid sample 16, 32, 64 ... steps on, the same samples whatever the blocks): missing
samples are interpolated, off-grid intervals counted as jitter, 16 agreeing off-grid intervals
re-design the filters for a new rate, a refined interval re-tunes them with their state kept. A
block that continues the grid takes a vectorised fast path; long blocks run in cache-sized
chunks. At the start and after a reset the state is the steady state under the current force.

What each case does to the outputs, the measured accuracy and the parameters:
``docs/deflection.md``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ..model.modal import WheelsetModel
from ..signals.guard import GuardOptions, TimeBaseGuard
from .bank import FilterBank
from .filters import Design, fit_numerator
from .options import IntegratorOptions

__all__ = [
    "COUNT_REASONS",
    "ModalIntegrator",
    "fit_numerator",
]

#: Integrator counters (see the module docstring).
COUNT_REASONS: tuple[str, ...] = (
    "nonfinite",
    "duplicate",
    "out_of_order",
    "time_jump",
    "gap",
    "interval_change",
    "interpolated",
    "jitter",
    "implausible",
    "stamp_range",
    "too_close",
)
_OWN_COUNTS = ("gap", "interval_change", "interpolated", "jitter")
_STREAK = 16  # consecutive off-grid intervals that mean a new sample rate
_RETUNE = 1e-5  # the refined grid interval differs this much (relative): filters re-designed
_FloatArray = NDArray[np.float64]
_ComplexArray = NDArray[np.complex128]


def _refinement_due(k0: int) -> int:
    """Grid steps from the anchor at which the grid is refined next: 16, 32, 64, ..."""
    return max(16, 1 << k0.bit_length())


def _on_grid(dev: _FloatArray, t: _FloatArray) -> NDArray[np.bool_]:
    """Samples at times ``t`` whose distance ``dev`` from the grid is within float resolution."""
    return np.asarray(dev <= 64.0 * np.spacing(np.abs(t)))


def _refined_interval(
    g: float, anchor_t: float, t_on_grid: float, steps: int, tol: float
) -> float | None:
    """The mean interval over ``steps`` grid steps from the anchor to an on-grid sample, or
    None if it is off the current interval ``g`` by more than half the tolerance."""
    g_new = (t_on_grid - anchor_t) / steps
    return g_new if abs(g_new - g) <= 0.5 * tol * g else None


class ModalIntegrator:
    """Streaming response of the modal coordinates to the wheel forces (Q1, Q2).

    ``process(t, q1, q2)`` takes a block of any length and returns the accepted sample times and
    the modal displacements ``eta`` and velocities ``eta'`` (each (n_modes, n)); the state is
    carried between calls, so any split of a record gives the same output (to round-off). Modes
    are in the model's order (two rigid ones first; their outputs high-passed, see the module
    docstring). Counters of rejected, interpolated and reset events: :attr:`counts`.
    """

    def __init__(self, model: WheelsetModel, options: IntegratorOptions | None = None) -> None:
        self.model = model
        self.options = options if options is not None else IntegratorOptions()
        self.n_modes = model.n_dof
        #: The filters and their state (designs, cascades, FIR memory).
        self.bank = FilterBank(model, self.options)
        self._counts: dict[str, int] = dict.fromkeys(_OWN_COUNTS, 0)
        self.resets = 0
        o = self.options
        force = o.limits.max_abs_force_n
        #: Screens every sample before the filters see it (order, strays, jumps, limits).
        self.guard = TimeBaseGuard(
            GuardOptions.from_limits(o.limits, o.gap_limit_s, o.jump_confirm_s, (force, force))
        )
        self._streak: list[float] = []  # consecutive off-grid intervals [s]
        self._last_nominal = -math.inf  # grid time of the last accepted sample [s]
        # The sample grid: anchor time, grid steps from it to the last sample, and its interval
        # refined over the run (stamps near 1.8e9 s are floats with 0.24 us steps, so one
        # interval alone is off by up to 1e-3 T at 2 kHz and the grid would drift).
        self._anchor_t = math.nan
        self._anchor_steps = 0
        self._grid_T = math.nan
        self._last_t = -math.inf
        self._last_p: complex | None = None  # forces Q1 + j Q2 of the last accepted sample
        self._ramp = np.arange(1, 2, dtype=np.float64)  # 1, 2, ... (grown on demand)
        self._dev = np.empty(2)  # work buffer of the fast path

    def design(self, interval_s: float) -> Design:
        """The filters for sample interval ``interval_s`` [s] (cached)."""
        return self.bank.design_for(interval_s)

    def steady_response(self, q: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        """(eta, eta') (n_modes,) in the steady state under constant forces ``q`` = (Q1, Q2)."""
        return self.bank.steady_response(q)

    # --- state --------------------------------------------------------------------------------
    @property
    def interval_s(self) -> float | None:
        """Sample interval of the current design [s] (None before the second sample)."""
        return None if self.bank.current is None else self.bank.current.interval_s

    @property
    def held_samples(self) -> int:
        """Samples held after an unconfirmed jump back in time (see the module docstring)."""
        return self.guard.held

    @property
    def counts(self) -> dict[str, int]:
        """Counters by reason (:data:`COUNT_REASONS`): the guard's rejections, time jumps,
        gaps, interval changes, interpolated and jittered samples."""
        g = self.guard.counts
        own = self._counts
        return {r: g[r] if r in g else own.get(r, self.guard.jumps) for r in COUNT_REASONS}

    def reset(self) -> None:
        """Forget the state: the next sample starts again from the steady state.

        Held samples of an unconfirmed jump back are dropped too (not counted).
        """
        self.guard.forget()
        self._reset_state()

    def _reset_state(self) -> None:
        """The filters' state forgotten (the time base is the guard's)."""
        self._last_t = -math.inf
        self._last_nominal = -math.inf
        self._streak.clear()
        self._last_p = None

    # --- processing ---------------------------------------------------------------------------
    def process(
        self, t: ArrayLike, q1: ArrayLike, q2: ArrayLike
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Integrate a block: times ``t`` [s], forces ``q1``, ``q2`` [N], each shape (n,).

        Returns ``(t_out, eta, eta_dot)``: the accepted times (m,) and the modal displacements
        and velocities (n_modes, m), one column per accepted input sample.
        """
        ta = np.asarray(t, dtype=np.float64).reshape(-1)
        f1 = np.asarray(q1, dtype=np.float64).reshape(-1)
        f2 = np.asarray(q2, dtype=np.float64).reshape(-1)
        if not ta.size == f1.size == f2.size:
            raise InputError(
                f"integrator input: t, q1, q2 must have the same length, got "
                f"{ta.size}, {f1.size}, {f2.size}"
            )
        n = self.n_modes
        if ta.size == 0:
            return ta, np.zeros((n, 0)), np.zeros((n, 0))
        x = np.empty(ta.size, dtype=np.complex128)  # the forces as Q1 + j Q2
        x.real, x.imag = f1, f2
        rows = x.view(np.float64).reshape(-1, 2)
        guard = self.guard
        if (
            self._last_p is not None
            and self.bank.current is not None
            and not guard.held
            and guard.last_t == self._last_t
        ):
            # The usual case first: a block on the grid from the last sample, with steps the
            # guard would pass anyway (checked by the grid test itself), and plausible forces.
            tol = self.options.interval_tolerance
            lo, hi = guard.step_bounds()
            g = self._grid_T
            if (
                g * (1 - 2 * tol) * (1 - tol) >= lo
                and g * (1 + 2 * tol) * (1 + tol) <= hi
                and lo <= float(ta[0]) - self._last_t <= hi  # (the steps after: on the grid)
                and float(ta[-1]) <= guard.options.stamp_max_s
                and guard.values_ok(rows)
            ):
                fast = self._fast_run(ta, x, self.bank.current.interval_s, tol)
                if fast is not None:
                    guard.advance(ta)
                    eta, vel = self._run(*fast)
                    return ta, eta, vel
        pieces = guard.screen(ta, rows)
        if len(pieces) == 1 and not pieces[0].reset:
            p = pieces[0]  # (usually the whole block, as given)
            return self._accepted(p.t, x if p.values is rows else _complex(p.values))
        empty = np.zeros((n, 0))
        out: tuple[_FloatArray, _FloatArray, _FloatArray] = (ta[:0], empty, empty)
        for p in pieces:
            if p.reset:  # a confirmed jump back: start afresh with its samples
                self._reset_state()
                self.resets += 1
            out = self._join(out, self._accepted(p.t, _complex(p.values)))
        return out

    def _accepted(
        self, ta: _FloatArray, x: _ComplexArray
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Samples the guard passed on (finite, plausible, strictly increasing)."""
        if (self._last_p is None or self.bank.current is None) and ta.size > 2:
            # Starting: the first two samples set the state and the design, the rest can then
            # take the fast path (the same output as one pass: the filters are block-invariant).
            head = self._process_block(ta[:2], x[:2])
            if self._last_p is None or self.bank.current is None:
                return self._join(head, self._process_block(ta[2:], x[2:]))
            return self._join(head, self._accepted(ta[2:], x[2:]))
        if self._last_p is not None and self.bank.current is not None:
            # The usual case first: the block continues the last sample on the grid.
            fast = self._fast_run(
                ta, x, self.bank.current.interval_s, self.options.interval_tolerance
            )
            if fast is not None:
                eta, vel = self._run(*fast)
                return ta, eta, vel
        return self._process_block(ta, x)

    def _join(
        self,
        a: tuple[_FloatArray, _FloatArray, _FloatArray],
        b: tuple[_FloatArray, _FloatArray, _FloatArray],
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        if a[0].size == 0:
            return b
        if b[0].size == 0:
            return a
        return np.concatenate([a[0], b[0]]), np.hstack([a[1], b[1]]), np.hstack([a[2], b[2]])

    def _process_block(
        self, ta: _FloatArray, x: _ComplexArray
    ) -> tuple[_FloatArray, _FloatArray, _FloatArray]:
        """Samples passed on by the guard, off the fast path: split into uniform runs."""
        n = self.n_modes
        if ta.size == 0:
            return ta, np.zeros((n, 0)), np.zeros((n, 0))
        runs = self._runs(ta, x)
        outs = [self._run(*run) for run in runs]
        if not outs:
            return np.empty(0), np.zeros((n, 0)), np.zeros((n, 0))
        if len(outs) == 1:
            return runs[0].t, outs[0][0], outs[0][1]
        return (
            np.concatenate([r.t for r in runs]),
            np.hstack([o[0] for o in outs]),
            np.hstack([o[1] for o in outs]),
        )

    def _runs(self, t: _FloatArray, p: _ComplexArray) -> list[_Run]:
        """Split strictly increasing samples into runs on one uniform grid (vectorised)."""
        design_T = self.bank.current.interval_s if self.bank.current is not None else math.nan
        runs: list[_Run] = []
        have_prev = self._last_p is not None
        last = self._last_t if have_prev else -math.inf
        tol = self.options.interval_tolerance
        self._split_uniform(t, p, last, design_T, have_prev, runs, tol)
        return runs

    def _fast_run(
        self, t: _FloatArray, p: _ComplexArray, design_T: float, tol: float
    ) -> _Run | None:
        """The block as one run if it continues the last sample on the grid (the usual case).

        Every sample one grid step after the previous within the tolerance, all finite, the
        design tuned to the grid; grid refinements due in the block (see the module docstring)
        are made here exactly as :meth:`_split_uniform` makes them, unless one needs a re-tune.
        None (and nothing changed): the general path has to split the block.
        """
        g = self._grid_T
        if not abs(g - design_T) <= _RETUNE * design_T:
            return None
        anchor = self._anchor_t
        k0 = self._anchor_steps
        n = t.size
        # Grid times from the anchor (not accumulated: near 1.8e9 s each addition rounds).
        if self._ramp.size < n:
            self._ramp = np.arange(1, max(n, 2 * self._ramp.size) + 1, dtype=np.float64)
            self._dev = np.empty(2 * self._ramp.size)
        steps = np.add(self._ramp[:n], float(k0), out=self._dev[n : 2 * n])  # 1 .. n steps on
        dev = np.multiply(steps, g, out=self._dev[:n])
        dev += anchor
        np.subtract(t, dev, out=dev)
        np.abs(dev, out=dev)
        if not float(dev.max()) <= tol * g:  # (the guard has checked the forces)
            return None
        j = 0  # samples before j are on the grid g (refined up to there)
        while True:
            j_due = j + (_refinement_due(k0) - k0) - 1
            if j_due >= n:
                break
            # The first sample from the due one on that lies on the grid to float resolution
            # (looked for near the due one first: it usually is the due one).
            hit = np.empty(0, dtype=np.intp)
            for lo, hi in ((j_due, min(n, j_due + 64)), (j_due + 64, n)):
                if lo < hi:
                    hit = lo + np.flatnonzero(_on_grid(dev[lo:hi], t[lo:hi]))
                    if hit.size:
                        break
            if not hit.size:
                break
            j_ref = int(hit[0])
            k_ref = k0 + (j_ref - j) + 1
            g_new = _refined_interval(g, anchor, float(t[j_ref]), k_ref, tol)
            if g_new is not None:
                if not abs(g_new - design_T) <= _RETUNE * design_T:
                    return None  # a re-tune: the general path splits the run there
                g = g_new
                rest = slice(j_ref + 1, n)
                dev[rest] = np.abs(t[rest] - (anchor + steps[rest] * g))
                if not bool(np.all(dev[rest] <= tol * g)):
                    return None
            k0, j = k_ref, j_ref + 1
        self._grid_T = g
        self._anchor_steps = self._anchor_steps + n
        self._last_nominal = anchor + float(self._anchor_steps) * g
        return _Run(t, p, None, None, design_T)

    def _split_uniform(
        self,
        t: _FloatArray,
        p: _ComplexArray,
        last: float,
        T: float,
        have_prev: bool,
        runs: list[_Run],
        tol: float,
    ) -> tuple[float, float, bool]:
        """Split strictly increasing samples into runs; returns the new (last, T, have_prev).

        Each interval is placed on the grid as m = max(1, round(dt / T)) steps (m > 1: missing
        samples, interpolated). An interval off the grid by more than ``tol`` T is jitter
        (counted, still placed on the grid); ``_STREAK`` off-grid intervals in a row that agree
        with each other mean the rate has changed: the filters are re-designed for their median.
        """
        gap = self.options.gap_limit_s
        n = t.size
        i = 0
        while i < n:
            mode: str | None = None
            if not have_prev:
                mode = "start"
            else:
                d0 = float(t[i]) - last
                if d0 > gap:
                    self._counts["gap"] += 1
                    self.resets += 1
                    mode = "start"
                elif not math.isfinite(T):
                    mode, T = "redesign", d0  # second sample of the record
            run_mode = mode
            if mode is None and have_prev and abs(self._grid_T - T) > _RETUNE * T:
                # The refined grid interval: re-designed filters, state kept (no transient).
                run_mode, T = "retune", self._grid_T
            parts: list[NDArray[np.intp]] = []
            if mode is not None:
                self._streak.clear()
                parts.append(np.ones(1, dtype=np.intp))
                j, prev, nom = i + 1, float(t[i]), float(t[i])
                self._anchor_t, self._anchor_steps, self._grid_T = float(t[i]), 0, T
            else:
                j, prev, nom = i, last, self._last_nominal
            next_mode: str | None = None
            next_T = T
            while j < n and math.isfinite(T):
                G = self._grid_T
                hi = min(n, j + 8192)
                seg = t[j:hi]
                dt = np.diff(np.concatenate([[prev], seg]))
                # Grid steps from the nominal (grid) time of the previous sample: jitter does
                # not accumulate, missing samples show as steps > 1.
                k0 = self._anchor_steps
                anchor = self._anchor_t
                idx = np.rint((seg - anchor) / G)  # grid steps from the anchor
                m = np.maximum(np.diff(np.concatenate([[float(k0)], idx])), 1.0)
                csf = k0 + np.cumsum(m)
                nominal = anchor + csf * G
                jit = np.abs(seg - nominal) > tol * G
                gaps = np.flatnonzero(dt > gap)
                upto = int(gaps[0]) if gaps.size else dt.size
                # The grid interval is refined at the first sample 16, 32, 64 ... steps from
                # the anchor that is on the grid to float resolution (not jittered): the same
                # samples whatever the blocks.
                cs = csf[:upto]
                exact = _on_grid(np.abs(seg[:upto] - nominal[:upto]), seg[:upto])
                ref = np.flatnonzero((cs >= _refinement_due(k0)) & exact)
                k_ref = int(ref[0]) if ref.size else -1
                if k_ref >= 0:
                    upto = k_ref + 1
                k_redesign = self._streak_scan(jit, dt, upto)
                stop = upto if k_redesign is None else k_redesign
                self._counts["jitter"] += int(np.count_nonzero(jit[:stop]))
                self._counts["jitter"] += 0 if k_redesign is None else 1
                if stop:
                    parts.append(m[:stop].astype(np.intp))
                    prev = float(t[j + stop - 1])
                    nom = float(nominal[stop - 1])
                    self._anchor_steps = int(cs[stop - 1])
                    if k_redesign is None and k_ref == stop - 1:
                        self._last_nominal = nom
                        self._refine_grid(0, float(seg[k_ref]))
                        nom = self._last_nominal
                j += stop
                if k_redesign is None and abs(self._grid_T - T) > _RETUNE * T:
                    break  # re-tune from the next sample on
                if k_redesign is not None:
                    self._counts["interval_change"] += 1
                    next_mode, next_T = "redesign", float(np.median(self._streak))
                    self._streak.clear()
                    break
                if stop < dt.size:
                    break  # a gap: the next run starts there
            if j > i:
                steps = np.concatenate(parts)
                self._counts["interpolated"] += int(np.sum(steps - 1))
                uniform = bool(np.all(steps == 1))
                runs.append(_Run(t[i:j], p[i:j], None if uniform else steps, run_mode, T))
                last = float(t[j - 1])
                self._last_nominal = nom
                have_prev = True
            if next_mode == "redesign" and j < n:
                # The sample that completed the streak starts a run at the new interval.
                T = next_T
                runs.append(_Run(t[j : j + 1], p[j : j + 1], None, "redesign", T))
                last = self._last_nominal = float(t[j])
                self._anchor_t, self._anchor_steps, self._grid_T = last, 0, T
                j += 1
            i = j
        return last, T, have_prev

    def _refine_grid(self, steps: int, t_on_grid: float) -> None:
        """``steps`` more grid steps to an on-grid sample at ``t_on_grid`` [s]: refine the grid.

        The grid interval becomes the mean interval since the anchor (once 16 steps long), and
        the last nominal time moves onto the refined grid.
        """
        self._anchor_steps += steps
        k = self._anchor_steps
        if k >= 16 and math.isfinite(self._anchor_t):
            tol = self.options.interval_tolerance
            g = _refined_interval(self._grid_T, self._anchor_t, t_on_grid, k, tol)
            if g is not None:
                self._grid_T = g
                self._last_nominal = self._anchor_t + k * g

    def _streak_scan(self, jit: NDArray[np.bool_], dt: _FloatArray, upto: int) -> int | None:
        """Track consecutive off-grid intervals; index (< upto) where a re-design is due.

        Due when the last ``_STREAK`` intervals were all off the grid and agree with their
        median within the tolerance (a new rate, not random jitter).
        """
        if not jit[:upto].any():
            if upto:
                self._streak.clear()
            return None
        tol = self.options.interval_tolerance
        for k in range(upto):
            if jit[k]:
                self._streak.append(float(dt[k]))
                if len(self._streak) >= _STREAK:
                    # A new rate only if the intervals agree with each other (not jitter).
                    med = float(np.median(self._streak))
                    if max(abs(d - med) for d in self._streak) <= tol * med:
                        return k
                    del self._streak[0]
            else:
                self._streak.clear()
        return None

    def _run(
        self,
        t: _FloatArray,
        p: _ComplexArray,
        steps: NDArray[np.intp] | None,
        restart: str | None,
        interval_s: float,
    ) -> tuple[_FloatArray, _FloatArray]:
        """Filter one run; returns (eta, eta') at its samples."""
        head: tuple[_FloatArray, _FloatArray] | None = None
        if restart == "start":
            # First sample of a record or after a reset: the steady state under its force.
            first = complex(p[0])
            head = self.steady_response(np.array([first.real, first.imag]))
            self._last_p = first
            self._last_t = float(t[0])
            if self.bank.current is not None:
                self.bank.steady_state(first)
            p, t = p[1:], t[1:]
            if steps is not None:
                steps = steps[1:]
            if p.size == 0:
                return head[0][:, None], head[1][:, None]
        elif restart == "retune":
            self.bank.current = self.bank.design_for(interval_s)
        elif restart == "redesign":
            if self._last_p is None:
                raise AssertionError("redesign without a previous sample")
            self.bank.current = self.bank.design_for(interval_s)
            self.bank.steady_state(self._last_p)
        eta, vel = self.bank.filter(p, steps, self._last_p)
        self._last_p = complex(p[-1])
        self._last_t = float(t[-1])
        if head is not None:
            return np.hstack([head[0][:, None], eta]), np.hstack([head[1][:, None], vel])
        return eta, vel


class _Run(NamedTuple):
    """A run of samples on one uniform grid (see :meth:`ModalIntegrator._runs`)."""

    t: _FloatArray
    p: _ComplexArray  # the forces Q1 + j Q2
    steps: NDArray[np.intp] | None
    restart: str | None
    interval_s: float


def _complex(v: _FloatArray) -> _ComplexArray:
    """(m, 2) float rows (Q1, Q2) as the complex forces Q1 + j Q2 (m,), a view if possible."""
    return np.ascontiguousarray(v).view(np.complex128).reshape(-1)
