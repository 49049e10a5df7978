"""scipy's sosfilt loop without its Python wrapper, checked bit for bit against sosfilt.

:data:`SOSFILT` is the private kernel if this scipy has it as expected, else None (callers then
use ``scipy.signal.sosfilt`` itself).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import cast

import numpy as np
from scipy.signal import sosfilt

__all__ = ["SOSFILT", "sosfilt_kernel"]


def sosfilt_kernel() -> Callable[..., None] | None:
    """scipy's own sosfilt loop without its Python wrapper, if this scipy has it as expected.

    ``scipy.signal.sosfilt`` spends about 23 of its 25 us per call validating and copying (the
    live node filters blocks of a few samples, 2 calls each); its Cython loop
    ``scipy.signal._sosfilt._sosfilt(sos, x, zi)`` filters ``x`` (n, m) and ``zi`` (n, s, 2) in
    place. It is private, so it is used only if it exists, takes those arguments and gives
    bit for bit what ``sosfilt`` gives on a test case; otherwise ``sosfilt`` itself is used.
    """
    try:
        from scipy.signal._sosfilt import _sosfilt as kernel

        sos = np.array([[0.5, 0.2, 0.1, 1.0, -1.2, 0.5], [1.0, -0.3, 0.0, 1.0, 0.4, 0.1]])
        x = np.arange(7) + 1j * np.arange(7)[::-1]
        zi = np.array([[0.1 + 0.2j, -0.3j], [0.5, 0.25 + 1j]])
        want, want_zf = sosfilt(sos, x, zi=zi)
        got, got_zf = x.reshape(1, -1).copy(), zi.reshape(1, 2, 2).copy()
        kernel(sos.astype(np.complex128), got, got_zf)
        if np.array_equal(got[0], want) and np.array_equal(got_zf[0], want_zf):
            return cast("Callable[..., None]", kernel)
    except Exception:  # any failure (missing, other signature): the public function
        pass
    return None


SOSFILT = sosfilt_kernel()
