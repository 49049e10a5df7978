"""The integrator's filter bank: the designs per sample interval, the cascades' and FIRs'
state, and one pass of the filters over a run of forces (``Q1 + j Q2``) on a uniform grid.

The all-pole parts run as ``sosfilt`` cascades (the compiled loop of :mod:`.kernel` when it is
checked) with carried state; each mode takes ``y_r = g_r1 Re(v) + g_r2 Im(v)`` of its cascade's
output and two short FIRs give ``eta_r`` and ``eta_r'``. Elementwise arithmetic only, so the
output does not depend on how a record is split into blocks (to round-off).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import sosfilt

from ..model.modal import WheelsetModel
from . import kernel
from .filters import FIR, Design, make_design
from .options import IntegratorOptions

__all__ = ["FilterBank"]

_CHUNK = 65536  # samples filtered per pass (cache-sized)
_FloatArray = NDArray[np.float64]
_ComplexArray = NDArray[np.complex128]


class FilterBank:
    """The filters of ``model``'s modes (options: the band and the rigid high-pass) and their
    state. :attr:`current`: the design in use (None before the second sample of a record)."""

    def __init__(self, model: WheelsetModel, options: IntegratorOptions) -> None:
        self.options = options
        self.n_modes = model.n_dof
        self.n_rigid = model.N_RIGID
        self.omega = np.asarray(model.omega, dtype=float)
        self.zeta = np.asarray(model.modal_damping, dtype=float)
        #: (n_modes, 2): modal force per (Q1, Q2).
        self.participation = np.ascontiguousarray(model.mode_matrix.T @ model.input_matrix)
        self._designs: dict[float, Design] = {}
        self.current: Design | None = None
        # Per chain (see Chain): the sosfilt state of its cascade over Q1 + j Q2, (1, s, 2).
        self._zc: list[_ComplexArray] = []
        self._hist = np.zeros((self.n_modes, FIR - 1))  # last y_r (the FIR taps' memory)
        self._yext = np.empty((self.n_modes, FIR))  # work buffers of the filters
        self._tmp = np.empty(FIR)
        self._vbuf = np.empty((1, FIR), dtype=np.complex128)

    def design_for(self, interval_s: float) -> Design:
        """The filters for sample interval ``interval_s`` [s] (cached)."""
        key = float(f"{interval_s:.12g}")
        d = self._designs.get(key)
        if d is None:
            o = self.options
            d = make_design(
                key,
                self.omega,
                self.zeta,
                self.n_rigid,
                o.band_fraction,
                o.rigid_highpass_hz,
                o.rigid_highpass_damping,
            )
            if len(self._designs) > 32:
                self._designs.clear()
            self._designs[key] = d
        return d

    def steady_state(self, x: complex) -> None:
        """Filter state for the forces ``x`` = Q1 + j Q2 held constant forever."""
        d = self.current
        if d is None:
            raise AssertionError("no design")
        g = self.participation
        self._zc = []
        for c in d.chains:
            self._zc.append(np.ascontiguousarray((c.zi_unit * x)[None], dtype=np.complex128))
            v = x * c.dc_gain  # the cascade's steady output (0 through the rigid high-pass)
            y = g[c.lo : c.hi, 0] * v.real + g[c.lo : c.hi, 1] * v.imag
            self._hist[c.lo : c.hi] = y[:, None]

    def steady_response(self, q: _FloatArray) -> tuple[_FloatArray, _FloatArray]:
        """(eta, eta') (n_modes,) in the steady state under constant forces ``q`` = (Q1, Q2)."""
        p = self.participation @ np.asarray(q, dtype=float)
        eta = np.zeros(self.n_modes)
        nr = self.n_rigid
        eta[nr:] = p[nr:] / self.omega[nr:] ** 2
        return eta, np.zeros(self.n_modes)

    def filter(
        self, q: _ComplexArray, steps: NDArray[np.intp] | None, last_p: complex | None
    ) -> tuple[_FloatArray, _FloatArray]:
        """Run the filters from the current state over the forces ``q`` = Q1 + j Q2 (m,).

        ``steps``: grid steps from the previous sample (forces ``last_p``) to each sample
        (None: all 1); over missing samples the force is interpolated linearly.
        """
        d = self.current
        if d is None or last_p is None:
            raise AssertionError("filter without state")
        sel: NDArray[np.intp] | None = None
        if steps is not None:
            pos = np.cumsum(steps)
            grid = np.arange(1, int(pos[-1]) + 1)
            xp = np.concatenate([[0], pos])
            x = np.empty(grid.size, dtype=np.complex128)
            last = last_p
            x.real = np.interp(grid, xp, np.concatenate([[last.real], q.real]))
            x.imag = np.interp(grid, xp, np.concatenate([[last.imag], q.imag]))
            sel = pos - 1
        else:
            x = q
        m = x.size
        n = self.n_modes
        eta = np.empty((n, m))
        vel = np.empty((n, m))
        # In chunks that stay in the cache (long blocks were up to 2x slower per sample).
        for lo in range(0, m, _CHUNK):
            hi = min(m, lo + _CHUNK)
            self._filter_chunk(d, x[lo:hi], eta[:, lo:hi], vel[:, lo:hi])
        if sel is not None:
            eta, vel = eta[:, sel], vel[:, sel]
        return eta, vel

    def _filter_chunk(
        self, d: Design, x: _ComplexArray, eta: _FloatArray, vel: _FloatArray
    ) -> None:
        """The filters over ``x`` (m,) from the current state, into ``eta``, ``vel`` (n, m)."""
        m = x.size
        n = self.n_modes
        k = FIR - 1
        g = self.participation
        # Each chain: one pass of its all-pole cascade over Q1 + j Q2 (sosfilt, carried state),
        # y_r = g_r1 Re(v) + g_r2 Im(v) per mode, then the short FIRs of eta and eta' over y_r.
        # Work buffers kept between calls (fresh ones each block cost page faults).
        if self._yext.shape[1] < k + m:
            self._yext = np.empty((n, k + max(m, 2 * (self._yext.shape[1] - k))))
            self._tmp = np.empty(self._yext.shape[1])
        yext = self._yext[:, : k + m]
        tmp = self._tmp[:m]
        yext[:, :k] = self._hist
        if self._vbuf.shape[1] < m:
            self._vbuf = np.empty((1, max(m, 2 * self._vbuf.shape[1])), dtype=np.complex128)
        vbuf = self._vbuf[:, :m]
        for i, c in enumerate(d.chains):
            if kernel.SOSFILT is not None:  # in place, on a copy of the input
                np.copyto(vbuf[0], x)
                kernel.SOSFILT(c.sos_c, vbuf, self._zc[i])
                v = vbuf[0]
            else:
                v, zf = sosfilt(c.sos, x, zi=self._zc[i][0])
                self._zc[i] = np.ascontiguousarray(zf[None])
            # y_r = g_r1 Re(v) + g_r2 Im(v), straight into the FIRs' input rows (elementwise:
            # the same rounding whatever the block length).
            vr, vi = v.real, v.imag
            for r in range(c.lo, c.hi):
                y = yext[r, k:]
                np.multiply(vr, g[r, 0], out=y)
                np.multiply(vi, g[r, 1], out=tmp)
                y += tmp
        for c in d.chains:
            for j, r in enumerate(range(c.lo, c.hi)):
                bd, bv = c.disp[j], c.vel[j]
                eta[r] = np.convolve(yext[r, k + 1 - bd.size :], bd, "valid")
                vel[r] = np.convolve(yext[r, k + 1 - bv.size :], bv, "valid")
        self._hist = yext[:, m:].copy()
