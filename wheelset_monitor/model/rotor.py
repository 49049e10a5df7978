"""The wheelset at speed: both bending planes coupled by the gyroscopic moments of the bodies.

The axle turns at ``Omega = V / wheel_radius`` [rad/s] (vehicle speed V [m/s]). Each rigid body
k (wheels, gear) with polar moment of inertia ``Ip_k`` about the axle then exerts the gyroscopic
moment ``Ip_k Omega`` times its tilting rate in the other plane (disc gyroscopics only: the
axle's own polar inertia and the beam's rotary inertia are left out, as in the at-rest model).
Vertical (z) and lateral (y) bending share the at-rest model's mass, stiffness and damping. In
the at-rest model's mass-normalised modes ``eta`` (of any :class:`WheelsetModel`: the
assumed-modes model or the finite-element reference) the equations are

    eta_z'' + D eta_z' + Omega g eta_y' + Lambda eta_z = Phi^T B Q
    eta_y'' + D eta_y' - Omega g eta_z' + Lambda eta_y = 0,

``Lambda = diag(w_r^2)``, ``D = diag(2 zeta_r w_r)`` (the at-rest modal damping, non-rotating),
``g = Phi^T (sum_k Ip_k s_k s_k^T) Phi`` with ``s_k`` the slope row at body k. With the complex
coordinate r = eta_z + i eta_y the two planes become one n-dimensional system
``r'' + (D - i Omega g) r' + Lambda r = Q``: a whirl at +w (forward, with the spin) solves
``(Lambda + w Omega g - w^2) u = 0`` and one at -w the same with -Omega (backward). The forward
whirl of each bending mode is stiffened, the backward one softened; the split grows linearly
with speed. Vertical forces give the vertical response

    H_z(w) = (P_+(w)^-1 + P_-(w)^-1) / 2,   P_+-(w) = Lambda - w^2 + i w D +- w Omega g,

which is real-time-invariant (an axisymmetric rotor in the fixed frame): its Welch FRF is
well defined and has both whirls of each mode as poles.

At speed 0 everything reduces to the at-rest model exactly.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigvals

from ..config.params import finite_number
from ..errors import ParameterError
from .modal import FrfKind, WheelsetModel

__all__ = [
    "DEFAULT_MODES",
    "RotatingWheelset",
    "WhirlFrequencies",
    "kmh",
    "spin_rad_s",
]


#: At-rest modes (rigid included) that span the coupled system by default: the whirls of the
#: first two bending modes of the 200-element FE model agree with all 402 modes to 1e-4 Hz
#: from 10 modes on (docs/rotation.md).
DEFAULT_MODES = 42


def kmh(speed_kmh: float) -> float:
    """Speed in km/h -> m/s."""
    return float(speed_kmh) / 3.6


def spin_rad_s(speed_mps: float, wheel_radius_m: float) -> float:
    """Axle spin Omega = V / R [rad/s] of a wheelset rolling at ``speed_mps`` [m/s]."""
    return float(speed_mps) / float(wheel_radius_m)


def _speed(value: float) -> float:
    v = finite_number("speed_mps", value)
    if v < 0.0:
        raise ParameterError(f"parameter speed_mps: must be >= 0 (m/s), got {value!r}")
    return v


@dataclass(frozen=True)
class WhirlFrequencies:
    """Undamped whirl frequencies [Hz] of the elastic modes at one speed, ascending by mode.

    ``at_rest_hz`` (n,): the at-rest natural frequencies (each a double mode: two planes);
    ``backward_hz``, ``forward_hz`` (n,): the two whirls of each mode at ``speed_mps`` [m/s];
    ``spin_rad_s``: the axle's spin; ``nutation_hz``: the rigid-body forward precession
    Ip_total Omega / Id_total (0 at rest), below the elastic band.
    """

    speed_mps: float
    spin_rad_s: float
    at_rest_hz: NDArray[np.float64]
    backward_hz: NDArray[np.float64]
    forward_hz: NDArray[np.float64]
    nutation_hz: float

    @property
    def geometric_mean_hz(self) -> NDArray[np.float64]:
        """sqrt(backward forward) of each mode [Hz]."""
        return np.asarray(np.sqrt(self.backward_hz * self.forward_hz))

    @property
    def split_hz(self) -> NDArray[np.float64]:
        """forward - backward of each mode [Hz]."""
        return np.asarray(self.forward_hz - self.backward_hz)

    def all_hz(self) -> NDArray[np.float64]:
        """Both whirls of every mode, ascending (at rest each double mode once)."""
        if self.spin_rad_s == 0.0:
            return np.asarray(self.at_rest_hz.copy())
        return np.asarray(np.sort(np.concatenate([self.backward_hz, self.forward_hz])))


class RotatingWheelset:
    """A :class:`WheelsetModel` turning about its axle (see the module docstring).

    ``modes``: how many at-rest modes (rigid included) span the coupled system; ``None`` keeps
    all of them, which is the base model's exact gyroscopic model. Polar inertias and the wheel
    radius come from the base model's :class:`WheelsetParams`
    (``wheel_polar_inertia``, ``gear_polar_inertia``, ``wheel_radius``).
    """

    def __init__(
        self,
        base: WheelsetModel,
        modes: int | None = None,
        polar: Sequence[tuple[float, float]] | None = None,
    ) -> None:
        self.base = base
        n = base.n_dof
        if modes is not None and (
            isinstance(modes, bool) or not isinstance(modes, int) or not modes > base.N_RIGID
        ):
            raise ParameterError(
                f"rotor modes: expected an integer > {base.N_RIGID} (or None), got {modes!r}"
            )
        self.n_modes = min(n, DEFAULT_MODES) if modes is None else min(int(modes), n)
        self._polar = None if polar is None else [(float(x), float(ip)) for x, ip in polar]

    # --- the coupled system in modal coordinates --------------------------------------------
    @property
    def wheelset_radius_m(self) -> float:
        return float(self.base.wheelset.wheel_radius)

    def polar_bodies(self) -> list[tuple[float, float]]:
        """(x [m], polar inertia [kg m^2]) of each body that spins with the axle."""
        if self._polar is not None:
            return list(self._polar)
        ws = self.base.wheelset
        out = [
            (ws.left_wheel_x, ws.wheel_polar_inertia),
            (ws.right_wheel_x, ws.wheel_polar_inertia),
        ]
        if ws.gear_polar_inertia > 0.0:
            out.append((ws.gear_position, ws.gear_polar_inertia))
        return out

    @cached_property
    def _basis(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(Phi (n_dof x n), omega (n,), g (n x n)) of the kept at-rest modes."""
        b = self.base
        phi = b.mode_matrix[:, : self.n_modes]
        om = b.omega[: self.n_modes].copy()
        # The rigid subspace as translation + rotation about the centre of mass (the base's two
        # rigid columns may be any mixture of them): translation has no slope and decouples.
        rig = phi[:, : b.N_RIGID]
        slope = b.output_rows([0.5 * b.wheelset.axle_length], 1)[0] @ rig  # (2,)
        if b.N_RIGID == 2 and np.linalg.norm(slope) > 0.0:
            rot = np.array([[slope[1], slope[0]], [-slope[0], slope[1]]]) / np.linalg.norm(slope)
            phi = phi.copy()
            phi[:, : b.N_RIGID] = rig @ rot
        gp = np.zeros((b.n_dof, b.n_dof))
        for x, ip in self.polar_bodies():
            s = b.output_rows([x], 1)[0]
            gp += ip * np.outer(s, s)
        g = phi.T @ gp @ phi
        return phi, om, 0.5 * (g + g.T)

    @property
    def gyroscopic_matrix(self) -> NDArray[np.float64]:
        """g (n x n) [1]: the polar inertias in the kept modes (times Omega: rad/s)."""
        return self._basis[2]

    def _omega_zeta(
        self,
        mode_scale: Mapping[int, float] | None,
        mode_damping: Mapping[int, float] | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        om = self._basis[1].copy()
        zr = self.base.modal_damping[: self.n_modes].copy()
        nr = self.base.N_RIGID
        n_el = om.size - nr
        for name, table in (("mode_scale", mode_scale), ("mode_damping", mode_damping)):
            for mode in table or {}:
                if not 1 <= mode <= n_el:
                    raise ParameterError(
                        f"parameter simulation.{name}: mode {mode} out of range (the rotor "
                        f"model has {n_el} elastic modes)"
                    )
        for mode, s in (mode_scale or {}).items():
            om[nr + mode - 1] *= s
        for mode, z in (mode_damping or {}).items():
            zr[nr + mode - 1] = z
        return om, zr

    # --- frequencies ------------------------------------------------------------------------
    def whirl_frequencies(
        self, speed_mps: float, mode_scale: Mapping[int, float] | None = None
    ) -> WhirlFrequencies:
        """Undamped backward and forward whirl of every kept elastic mode at ``speed_mps``.

        Roots of det(Lambda + w Omega g - w^2) = 0 (linearised: w [u; v] = [[0, I],
        [Lambda, Omega g]] [u; v]); positive roots are forward whirls, negative ones backward.
        The four roots of the rigid modes (0, 0, 0 and the nutation) are the smallest ones.
        """
        v = _speed(speed_mps)
        om, _ = self._omega_zeta(mode_scale, None)
        nr = self.base.N_RIGID
        at_rest = om[nr:] / (2.0 * math.pi)
        spin = spin_rad_s(v, self.wheelset_radius_m)
        n_el = om.size - nr
        if spin == 0.0:
            return WhirlFrequencies(v, 0.0, at_rest, at_rest.copy(), at_rest.copy(), 0.0)
        g = self.gyroscopic_matrix
        # Scaled: w = s x with s = the largest w_r, for conditioning of the companion matrix.
        s = float(np.max(om))
        n = om.size
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = np.diag((om / s) ** 2)
        a[n:, n:] = (spin / s) * g
        roots = np.real(eigvals(a)) * s
        pos = np.sort(roots[roots > 0.0])
        neg = np.sort(-roots[roots < 0.0])
        forward = pos[-n_el:] / (2.0 * math.pi)
        backward = neg[-n_el:] / (2.0 * math.pi)
        # Rigid tilt: Id_total w^2 = Ip_total Omega w (modal g of the unit rotation, rigid).
        nut = float(spin * g[1, 1] / (2.0 * math.pi)) if nr == 2 else 0.0
        return WhirlFrequencies(v, spin, at_rest, backward, forward, nut)

    def campbell(
        self, speeds_mps: ArrayLike, n_modes: int = 2
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(speeds (k,), backward (k, n_modes), forward (k, n_modes)) [m/s, Hz, Hz]."""
        vs = np.atleast_1d(np.asarray(speeds_mps, dtype=float))
        bw = np.empty((vs.size, n_modes))
        fw = np.empty((vs.size, n_modes))
        for i, v in enumerate(vs):
            wf = self.whirl_frequencies(float(v))
            bw[i] = wf.backward_hz[:n_modes]
            fw[i] = wf.forward_hz[:n_modes]
        return vs, bw, fw

    # --- responses --------------------------------------------------------------------------
    @property
    def mode_matrix(self) -> NDArray[np.float64]:
        """The kept at-rest modes (n_dof x n), the coordinates of :meth:`modal_response`: the
        base's mass-normalised modes, its two rigid ones as translation + rotation."""
        return self._basis[0]

    def modal_response(
        self,
        freqs_hz: ArrayLike,
        forces: ArrayLike,
        speed_mps: float,
        mode_scale: Mapping[int, float] | None = None,
        mode_damping: Mapping[int, float] | None = None,
        chunk: int = 8192,
    ) -> NDArray[np.complex128]:
        """Vertical modal coordinates (n_freq, n, k) of generalised vertical forces ``forces``
        (n_freq, n, k) (``mode_matrix.T @ B @ Q`` per frequency), in :attr:`mode_matrix`.

        ``(P_+^-1 + P_-^-1) / 2`` solved frequency by frequency (in chunks). The translation
        mode (no slope, no gyroscopic coupling) is taken in closed form; at f = 0 the rigid modes
        contribute nothing (as in :func:`model.simulate.modal_frf_matrix`).
        """
        v = _speed(speed_mps)
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        w = 2.0 * math.pi * f
        rhs_all = np.asarray(forces, dtype=complex)
        g = self._basis[2]
        om, zr = self._omega_zeta(mode_scale, mode_damping)
        if rhs_all.shape[:2] != (f.size, om.size) or rhs_all.ndim != 3:
            raise ParameterError(
                f"rotor forces: expected shape ({f.size}, {om.size}, k), got {rhs_all.shape}"
            )
        spin = spin_rad_s(v, self.wheelset_radius_m)
        nr = self.base.N_RIGID
        # Translation (column 0 of a free-free model) in closed form; the rest solved.
        t0 = 1 if nr >= 1 else 0
        gg = spin * g[t0:, t0:]
        lam = om[t0:] ** 2
        dmp = 2.0 * zr[t0:] * om[t0:]
        n = lam.size
        q = np.zeros(rhs_all.shape, dtype=complex)
        eye = np.eye(n)
        for i0 in range(0, f.size, chunk):
            ww = w[i0 : i0 + chunk]
            rhs = rhs_all[i0 : i0 + chunk, t0:]
            diag = lam[None, :] - ww[:, None] ** 2 + 1j * ww[:, None] * dmp[None, :]
            base = diag[:, :, None] * eye[None, :, :]
            zero = ww == 0.0
            if nr == 2 and np.any(zero):
                # f = 0: the rigid tilt is singular; its static response is left out.
                base[zero, 0, 0] = 1.0
            if spin == 0.0:
                sol = rhs / base.diagonal(axis1=1, axis2=2)[..., None]
            else:
                gw = ww[:, None, None] * gg[None, :, :]
                sol = 0.5 * (np.linalg.solve(base + gw, rhs) + np.linalg.solve(base - gw, rhs))
            if nr == 2 and np.any(zero):
                sol[zero, 0, :] = 0.0
            q[i0 : i0 + chunk, t0:] = sol
            if t0:
                with np.errstate(divide="ignore"):
                    trans = np.where(zero, 0.0, -1.0 / np.where(zero, 1.0, ww) ** 2)
                q[i0 : i0 + chunk, 0] = trans[:, None] * rhs_all[i0 : i0 + chunk, 0]
        return q

    def frf_matrix(
        self,
        freqs_hz: ArrayLike,
        x: ArrayLike,
        speed_mps: float,
        kind: FrfKind = "receptance",
        mode_scale: Mapping[int, float] | None = None,
        mode_damping: Mapping[int, float] | None = None,
        chunk: int = 8192,
    ) -> NDArray[np.complex128]:
        """Vertical FRF (n_freq, n_x, 2) from the vertical forces (Q1, Q2) to w at ``x``
        (:meth:`modal_response` of unit forces). ``kind`` receptance, mobility, accelerance:
        times 1, i w, -w^2."""
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        phi = self._basis[0]
        out = self.base.output_rows(xs, 0) @ phi  # (nx, n)
        gen = phi.T @ self.base.input_matrix  # (n, 2)
        rhs = np.broadcast_to(gen.astype(complex), (f.size, *gen.shape))
        q = self.modal_response(f, rhs, speed_mps, mode_scale, mode_damping, chunk)
        h: NDArray[np.complex128] = np.einsum("xn,fnj->fxj", out, q)
        w = 2.0 * math.pi * f
        if kind == "receptance":
            return h
        if kind == "mobility":
            return np.asarray(h * (1j * w)[:, None, None])
        if kind == "accelerance":
            return np.asarray(h * (-(w**2))[:, None, None])
        raise ParameterError(f"FRF kind {kind!r}: expected receptance, mobility or accelerance")
