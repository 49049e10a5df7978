"""Free-free modes of a uniform Euler-Bernoulli beam, evaluated without cancellation.

X_n(x) = cosh(b x) + cos(b x) - s (sinh(b x) + sin(b x)),
s = (cosh bl - cos bl) / (sinh bl - sin bl),
normalised so that int_0^l X_n^2 dx = l (|X_n(0)| = 2). This is the paper's eq. (4) up to a
constant factor. The growing exponentials cancel analytically: with E = exp(-b l),

    (1 - s) exp(b x) = 2 exp(b (x - l)) (cos bl - sin bl - E) / D,
    D = 1 - E^2 - 2 E sin bl,    1 + s = 1 + (1 + E^2 - 2 E cos bl) / D,

so every term is bounded by a small constant for any n (n = 64 and beyond lose no accuracy).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq

__all__ = ["free_free_beta_l", "free_free_mode"]


def free_free_beta_l(n_modes: int) -> NDArray[np.float64]:
    """First ``n_modes`` roots beta_n l of cos(z) cosh(z) = 1 (z > 0): 4.73004, 7.85320, ..."""
    out = np.empty(n_modes)
    for i in range(n_modes):
        centre = (i + 1.5) * math.pi
        # cos z = 1/cosh z, written without overflow.
        out[i] = brentq(
            lambda z: math.cos(z) - 2.0 * math.exp(-z) / (1.0 + math.exp(-2.0 * z)),
            centre - 0.5,
            centre + 0.5,
            xtol=1e-15,
            rtol=4 * np.finfo(float).eps,
            maxiter=200,
        )
    return out


def free_free_mode(
    beta_l: float, length: float, x: ArrayLike, derivative: int = 0
) -> NDArray[np.float64]:
    """Value of the ``derivative``-th x-derivative (0..3) of the free-free mode at ``x`` [m]."""
    if derivative not in (0, 1, 2, 3):
        raise ValueError(f"derivative must be 0..3, got {derivative}")
    xs = np.asarray(x, dtype=float)
    b = beta_l / length
    z = b * xs
    e = math.exp(-beta_l)
    sbl, cbl = math.sin(beta_l), math.cos(beta_l)
    d = 1.0 - e * e - 2.0 * e * sbl
    s = (1.0 + e * e - 2.0 * e * cbl) / d
    grow = 2.0 * np.exp(z - beta_l) * (cbl - sbl - e) / d  # (1 - s) exp(bx)
    decay = (1.0 + s) * np.exp(-z)  # (1 + s) exp(-bx)
    c, sn = np.cos(z), np.sin(z)
    # cosh - s sinh = ((1-s) e^{bx} + (1+s) e^{-bx}) / 2; derivatives alternate the sign of decay.
    if derivative == 0:
        val = 0.5 * (grow + decay) + c - s * sn
    elif derivative == 1:
        val = 0.5 * (grow - decay) - sn - s * c
    elif derivative == 2:
        val = 0.5 * (grow + decay) - c + s * sn
    else:
        val = 0.5 * (grow - decay) + sn + s * c
    return np.asarray(val * b**derivative, dtype=float)
