"""The reference residual of the FRF tracker's band fit: the dense real form of the projected
residual (the former code path), against which the per-line normal equations and the exact
Jacobian of `monitor.tracker._VarPro` are checked: ``fit_band(..., dense=dense_residual)`` fits
with it and scipy's finite differences."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from wheelset_monitor.monitor.fitkit import LeakageKernel

__all__ = ["dense_residual"]


def dense_residual(
    w: NDArray[np.float64],
    kernel: LeakageKernel | None,
    wmat: NDArray[np.complex128],
    hw: NDArray[np.complex128],
    slope: NDArray[np.float64],
) -> Callable[[NDArray[np.float64]], NDArray[np.float64]]:
    """theta (f_n [Hz], zeta) -> the whitened residual, the linear parameters solved densely."""
    m, npath = hw.shape

    def solve(theta: NDArray[np.float64]) -> NDArray[np.float64]:
        # The dense real form of the projected residual (the reference of `_VarPro`).
        if kernel is not None:
            # The window-smoothed mode term: sum_j K_j d(w + nu_j).
            wj = w[:, None] + 2.0 * np.pi * kernel[0][None, :]  # (m, J)
            kj = kernel[1][None, :]
        else:
            wj, kj = w[:, None], np.ones((1, 1))
        wn = 2.0 * np.pi * theta[0]
        d = np.sum(kj * (wj**2 / (wn**2 - wj**2 + 2j * theta[1] * wn * wj)), axis=1)
        b = np.stack([d, np.ones_like(d), slope + 0j], axis=1)  # (m, 3)
        # Column (p, k) of the whitened design: W_f[:, p] b_k(f); rows (f, q).
        cols = (wmat[:, :, :, None] * b[:, None, None, :]).reshape(m * npath, npath * 3)
        a_mat = np.block([[cols.real, -cols.imag], [cols.imag, cols.real]])
        rhs = np.concatenate([hw.real.reshape(-1), hw.imag.reshape(-1)])
        sol = np.linalg.solve(a_mat.T @ a_mat, a_mat.T @ rhs)
        return np.asarray(rhs - a_mat @ sol)

    return solve
