"""Exact reference: the free-free Euler-Bernoulli axle with its rigid bodies, by transfer matrices.

An independent check of the assumed-modes model and the finite-element model: no discretisation,
no expansion in modes, nothing shared with :mod:`.beam`, :mod:`.modal` or :mod:`.fe`. Between two
stations the undamped harmonic solution of ``EI w'''' = m omega^2 w`` is exact (Krylov-Duncan
functions); a rigid body of mass M and rotary inertia J at a station makes the jumps

    [EI w''']  =  M omega^2 w + Q        [EI w''] = -J omega^2 w'

(from the stationarity of ``omega^2 T - V``, ``T = 1/2 int m w^2 + 1/2 sum (M w_k^2 + J w'_k^2)``
and ``V = 1/2 int EI w''^2``). Free ends (``w'' = w''' = 0`` at both ends) leave a 2x2 system; its
determinant ``D(omega)`` is an entire function of omega whose positive roots are the natural
frequencies. The receptance at x is ``N(omega) / D(omega)`` with ``N`` entire too (Cramer's rule):
its resonances are the roots of ``D`` the load excites, its antiresonances the roots of ``N``.
Roots are bracketed on a fine grid and refined with Brent's method.

The state is scaled, ``y = [w, w'/b, w''/b^2, w'''/b^3]`` with ``b^4 = m omega^2 / EI``, so that a
segment of length L has the matrix ``[[S, T, U, V], [V, S, T, U], [U, V, S, T], [T, U, V, S]]`` of
``S, T, U, V = (cosh +- cos)/2, (sinh +- sin)/2`` at ``b L``, well conditioned in the band.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..config.params import WheelsetParams
from ..errors import ParameterError

__all__ = ["ExactBeamModel", "ExactMode"]

_LOADS: dict[str, tuple[float, float]] = {
    "left": (1.0, 0.0),
    "right": (0.0, 1.0),
    "symmetric": (1.0, 1.0),
    "antisymmetric": (1.0, -1.0),
}


@dataclass(frozen=True)
class ExactMode:
    """One natural mode: frequency, the slope and displacement at each body, generalised mass."""

    frequency_hz: float
    #: (x, w, w') at each body, with the shape scaled so that max |w| over the stations is 1.
    at_bodies: tuple[tuple[float, float, float], ...]
    #: int m w^2 dx + sum M w_k^2 + sum J w'_k^2 [kg] for that scaling.
    generalised_mass: float
    #: int EI w''^2 dx [N/m] for that scaling (omega^2 times the generalised mass).
    strain_stiffness: float


def _stuv(z: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    ch, sh, c, s = np.cosh(z), np.sinh(z), np.cos(z), np.sin(z)
    return 0.5 * (ch + c), 0.5 * (sh + s), 0.5 * (ch - c), 0.5 * (sh - s)


def _field(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """Scaled field matrices, shape (n, 4, 4), for segment lengths b L = ``z`` (shape (n,))."""
    S, T, U, V = _stuv(z)
    rows = [[S, T, U, V], [V, S, T, U], [U, V, S, T], [T, U, V, S]]
    return np.moveaxis(np.array(rows), (0, 1), (1, 2))


class ExactBeamModel:
    """Exact natural frequencies and receptances of the free-free axle with its rigid bodies.

    Built from the raw parameters (axle length, diameter, E, rho; each wheel's and the gear's
    mass, rotary inertia and position), not from any derived property of the other models.
    ``bodies`` overrides the rigid bodies as (x, M, J) triples (e.g. a single body at the centre
    for closed-form checks).
    """

    def __init__(
        self,
        wheelset: WheelsetParams,
        bodies: list[tuple[float, float, float]] | None = None,
    ) -> None:
        ws = wheelset
        self.length = float(ws.axle_length)
        d = float(ws.axle_diameter)
        self.ei = float(ws.youngs_modulus) * math.pi * d**4 / 64.0
        self.m = float(ws.density) * math.pi * d**2 / 4.0
        if bodies is None:
            bodies = [
                (ws.wheel_position, ws.wheel_mass, ws.wheel_inertia),
                (ws.axle_length - ws.wheel_position, ws.wheel_mass, ws.wheel_inertia),
            ]
            if ws.gear_mass > 0.0 or ws.gear_inertia > 0.0:
                bodies.append((ws.gear_position, ws.gear_mass, ws.gear_inertia))
        for x, mass, inertia in bodies:
            if not (0.0 <= x <= self.length and mass >= 0.0 and inertia >= 0.0):
                raise ParameterError(f"exact model: body (x, M, J) = {(x, mass, inertia)} invalid")
        self.bodies = sorted((float(x), float(M), float(J)) for x, M, J in bodies)
        self.left_x = float(ws.wheel_position)
        self.right_x = float(ws.axle_length - ws.wheel_position)

    # --- transfer matrices ------------------------------------------------------------------
    def _beta(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.asarray((self.m * omega**2 / self.ei) ** 0.25, dtype=float)

    def _point(self, b: NDArray[np.float64], mass: float, inertia: float) -> NDArray[np.float64]:
        P = np.broadcast_to(np.eye(4), (b.size, 4, 4)).copy()
        P[:, 2, 1] = -(b**3) * inertia / self.m
        P[:, 3, 0] = b * mass / self.m
        return P

    def _stations(self, x: float | None) -> list[float]:
        pts = {0.0, self.length, *(bx for bx, _, _ in self.bodies)}
        if x is not None:
            pts.add(float(x))
        return sorted(pts)

    def _sweep(
        self, omega: NDArray[np.float64], x: float | None, load: tuple[float, float]
    ) -> tuple[NDArray[np.float64], ...]:
        """Transfer matrix G (n,4,4) and load response h (n,4) to x = l; P and h at x.

        A body at the output station x acts after it (w is continuous; only w'', w''' jump).
        """
        b = self._beta(omega)
        n = b.size
        G = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        h = np.zeros((n, 4))
        P = G.copy()
        hx = h.copy()
        loads = {round(self.left_x, 12): load[0], round(self.right_x, 12): load[1]}
        stations = self._stations(x)
        for i, s in enumerate(stations):
            if i > 0:
                F = _field(b * (s - stations[i - 1]))
                G = F @ G
                h = np.einsum("nij,nj->ni", F, h)
            if x is not None and abs(s - x) < 1e-12:
                P = G.copy()
                hx = h.copy()
            for bx, mass, inertia in self.bodies:
                if abs(bx - s) < 1e-12:
                    Pt = self._point(b, mass, inertia)
                    G = Pt @ G
                    h = np.einsum("nij,nj->ni", Pt, h)
            q = loads.get(round(s, 12), 0.0)
            if q:
                # Unit force Q, scaled state: jump of w'''/b^3 by Q / (EI b^3). The common
                # factor 1 / (EI b^3) (positive) is left out: it changes no root or sign.
                h[:, 3] += q
        return G, h, P, hx

    def determinant(self, omega: NDArray[np.float64]) -> NDArray[np.float64]:
        """D(omega): determinant of the free-end conditions (roots: natural frequencies)."""
        G, _, _, _ = self._sweep(np.atleast_1d(np.asarray(omega, dtype=float)), None, (0.0, 0.0))
        return np.asarray(G[:, 2, 0] * G[:, 3, 1] - G[:, 2, 1] * G[:, 3, 0])

    def numerator(
        self, omega: NDArray[np.float64], x: float, load: str | tuple[float, float]
    ) -> NDArray[np.float64]:
        """N(omega) with receptance w(x) / Q = N / (EI b^3 D) (roots: antiresonances)."""
        q = _LOADS[load] if isinstance(load, str) else (float(load[0]), float(load[1]))
        G, h, P, hx = self._sweep(np.atleast_1d(np.asarray(omega, dtype=float)), x, q)
        a, bb, c, d = G[:, 2, 0], G[:, 2, 1], G[:, 3, 0], G[:, 3, 1]
        # u = [w0, w0'/b] = -adj(G23) h23 / D; w(x) = P[0, 0] u0 + P[0, 1] u1.
        u0 = -(d * h[:, 2] - bb * h[:, 3])
        u1 = -(-c * h[:, 2] + a * h[:, 3])
        # hx[0]: what the loads before x add to w(x) (times D, the common denominator).
        return np.asarray(P[:, 0, 0] * u0 + P[:, 0, 1] * u1 + hx[:, 0] * (a * d - bb * c))

    def receptance(
        self, freqs_hz: NDArray[np.float64], x: float, load: str | tuple[float, float]
    ) -> NDArray[np.float64]:
        """Undamped receptance w(x) / Q [m/N] (real)."""
        w = 2.0 * np.pi * np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        b = self._beta(w)
        return np.asarray(self.numerator(w, x, load) / (self.ei * b**3 * self.determinant(w)))

    # --- roots --------------------------------------------------------------------------------
    @staticmethod
    def _roots(
        fun: Callable[[NDArray[np.float64]], NDArray[np.float64]],
        fmin: float,
        fmax: float,
        step_hz: float,
    ) -> list[float]:
        n = max(math.ceil((fmax - fmin) / step_hz), 2) + 1
        grid = np.linspace(2 * np.pi * fmin, 2 * np.pi * fmax, n)
        vals = fun(grid)
        out: list[float] = []
        for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
            r = brentq(
                lambda w: float(fun(np.array([w]))[0]),
                grid[i],
                grid[i + 1],
                xtol=1e-13,
                rtol=1e-15,
            )
            out.append(r / (2 * np.pi))
        out.extend(grid[np.nonzero(vals == 0.0)[0]] / (2 * np.pi))
        return sorted(out)

    def natural_frequencies_hz(
        self, fmax: float = 1000.0, fmin: float = 1.0, step_hz: float = 0.02
    ) -> NDArray[np.float64]:
        """Elastic natural frequencies in [fmin, fmax] [Hz] (the two rigid modes are at 0)."""
        return np.array(self._roots(self.determinant, fmin, fmax, step_hz))

    def resonances(
        self,
        x: float,
        load: str | tuple[float, float],
        fmin: float = 10.0,
        fmax: float = 300.0,
        step_hz: float = 0.02,
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(resonances, antiresonances) [Hz] of the undamped receptance at ``x`` in the band.

        A natural frequency that is also a root of N (a mode the load does not excite, or whose
        shape is zero at x) is a cancelled pole-zero pair: neither.
        """
        poles = self._roots(self.determinant, fmin, fmax, step_hz)
        zeros = self._roots(lambda w: self.numerator(w, x, load), fmin, fmax, step_hz)
        res = [p for p in poles if not any(abs(z - p) < 1e-6 * p for z in zeros)]
        anti = [z for z in zeros if not any(abs(z - p) < 1e-6 * p for p in poles)]
        return tuple(res), tuple(anti)

    # --- mode shapes --------------------------------------------------------------------------
    def mode(self, frequency_hz: float, quad_points: int = 64) -> ExactMode:
        """Shape at a natural frequency: the body values and the energies (Gauss quadrature)."""
        omega = np.array([2 * np.pi * frequency_hz])
        b = float(self._beta(omega)[0])
        G, _, _, _ = self._sweep(omega, None, (0.0, 0.0))
        A = G[0, 2:4, 0:2]
        # Null vector of the 2x2 end conditions (the row with the larger norm).
        r = A[0] if np.linalg.norm(A[0]) >= np.linalg.norm(A[1]) else A[1]
        y = np.array([r[1], -r[0], 0.0, 0.0])
        gx, gw = np.polynomial.legendre.leggauss(quad_points)
        stations = self._stations(None)
        mass_int = strain_int = 0.0
        at_bodies: list[tuple[float, float, float]] = []
        for i, s in enumerate(stations):
            if i > 0:
                L = s - stations[i - 1]
                xs = 0.5 * L * (gx + 1.0)
                Fq = _field(b * xs)
                yq = Fq @ y
                mass_int += 0.5 * L * float(np.sum(gw * yq[:, 0] ** 2)) * self.m
                strain_int += 0.5 * L * float(np.sum(gw * yq[:, 2] ** 2)) * self.ei * b**4
                y = _field(np.array([b * L]))[0] @ y
            for bx, mass, inertia in self.bodies:
                if abs(bx - s) < 1e-12:
                    at_bodies.append((bx, float(y[0]), float(y[1] * b)))
                    y = self._point(np.array([b]), mass, inertia)[0] @ y
        body_mass = sum(
            M * w**2 + J * th**2
            for (_, M, J), (_, w, th) in zip(self.bodies, at_bodies, strict=True)
        )
        scale = max(abs(w) for _, w, _ in at_bodies) if at_bodies else 1.0
        scale = scale or 1.0
        return ExactMode(
            frequency_hz=float(frequency_hz),
            at_bodies=tuple((x, w / scale, th / scale) for x, w, th in at_bodies),
            generalised_mass=(mass_int + body_mass) / scale**2,
            strain_stiffness=strain_int / scale**2,
        )
