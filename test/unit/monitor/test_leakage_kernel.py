"""The leakage kernel's sampling (fitkit.leakage_kernel): two points per line smooth a
resonance as a dense quadrature of the same |W|^2 does (Poisson's summation formula: the
first alias is at lag 2 T), for the windows a user may set whose |W|^2 has decayed at the
kernel's +/- 4 lines; one point per line does not (the test can tell). Against an
independent reference: scipy's trapezoid rule of the window's DTFT on a 1/64-line grid."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import trapezoid
from scipy.signal import get_window

from wheelset_monitor.monitor.fitkit import KERNEL_PER_LINE, ModeTerm, leakage_kernel

FS, NPERSEG = 2000.0, 8000  # 4 s segments: 0.25 Hz lines


def _dense(window: str, w: np.ndarray, fn: float, zeta: float) -> np.ndarray:
    """sum_j K_j d(w + nu_j) as the integral of |W(nu)|^2 d(w + nu) over +/- 4 lines,
    normalised, from a 1/64-line DTFT (the trapezoid rule)."""
    win = np.asarray(get_window(window, NPERSEG, fftbins=True), dtype=float)
    pad = 64
    j = np.arange(-4 * pad, 4 * pad + 1)
    nu = 2.0 * np.pi * j * FS / (pad * NPERSEG)
    k = np.abs(np.fft.fft(win, n=pad * NPERSEG))[j % (pad * NPERSEG)] ** 2
    wn = 2.0 * np.pi * fn
    wj = w[:, None] + nu[None, :]
    d = wj**2 / (wn**2 - wj**2 + 2j * zeta * wn * wj)
    return np.asarray(trapezoid(k * d, nu, axis=1) / trapezoid(k, nu))


@pytest.mark.parametrize("window", ["hann", "hamming", "blackman", "boxcar", ("tukey", 0.5)])
@pytest.mark.parametrize(("fn", "zeta"), [(87.3, 0.02), (177.8, 0.02), (87.3, 0.005)])
def test_two_points_per_line_smooth_as_a_dense_quadrature(
    window: str, fn: float, zeta: float
) -> None:
    f = fn + np.arange(-40, 41) * FS / NPERSEG  # the lines about the resonance
    w = 2.0 * np.pi * f
    ref = _dense(window, w, fn, zeta)
    scale = float(np.max(np.abs(ref)))
    assert KERNEL_PER_LINE == 2
    ours, _ = ModeTerm(w, leakage_kernel(window, NPERSEG, FS))(fn, zeta)
    err = float(np.max(np.abs(ours - ref))) / scale
    # The cut at +/- 4 lines is the reference's too: what is left is the sums' end points
    # (Hann: 3e-7 of the peak; boxcar, lightly damped: 3e-5), far below a spectrum's noise.
    assert err < 5e-5, (window, err)
    # One point per line aliases at lag T, inside the window's autocorrelation: visibly off.
    coarse, _ = ModeTerm(w, leakage_kernel(window, NPERSEG, FS, per_line=1))(fn, zeta)
    assert float(np.max(np.abs(coarse - ref))) / scale > 10.0 * err
