"""The interface every wheelset model implements, and the modal sums they share.

A model is a free-free second-order system ``M q'' + C q' + K q = B [Q1, Q2]^T`` with two rigid
modes, plus output rows that map the coordinates ``q`` to the displacement, slope and curvature of
the axle at any station ``x`` (:class:`WheelsetModel`). The assumed-modes model
(:mod:`wheelset_monitor.model.modal`) and the finite-element reference
(:mod:`wheelset_monitor.model.fe`) both build on this module and not on each other.

Damping is modal: every elastic mode of the coupled system has the damping ratio
``model.damping_ratio``; the rigid modes are undamped.
"""

from __future__ import annotations

import itertools
from abc import ABC, abstractmethod
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import eigh
from scipy.optimize import brentq

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError, WheelsetMonitorError

__all__ = [
    "LOAD_CASES",
    "PARTICIPATION_TOL",
    "FrfKind",
    "ResonanceSet",
    "WheelsetModel",
    "load_vector",
    "normalise_modes",
    "usable_model",
]

FrfKind = Literal["receptance", "mobility", "accelerance"]

#: Named load cases as (Q1, Q2) weights: symmetric Q1 = Q2 = Q, antisymmetric Q1 = -Q2 = Q.
LOAD_CASES: dict[str, tuple[float, float]] = {
    "left": (1.0, 0.0),
    "right": (0.0, 1.0),
    "symmetric": (1.0, 1.0),
    "antisymmetric": (1.0, -1.0),
}

#: A mode whose participation is below this fraction of the largest is "not excited".
PARTICIPATION_TOL = 1e-6


@contextmanager
def usable_model() -> Iterator[None]:
    """Raise a numerical failure inside the block (values that pass every range but give no
    usable model) as a :class:`ParameterError` naming ``wheelset.*/model.*``; the package's
    own errors pass unchanged."""
    try:
        yield
    except WheelsetMonitorError:
        raise
    except (ArithmeticError, ValueError, MemoryError, np.linalg.LinAlgError) as err:
        raise ParameterError(
            f"parameters wheelset.*/model.*: no usable model ({type(err).__name__}: {err})"
        ) from None


def load_vector(load: str | tuple[float, float] | ArrayLike) -> NDArray[np.float64]:
    """(Q1, Q2) weights of a named load case or of an explicit pair."""
    if isinstance(load, str):
        try:
            return np.array(LOAD_CASES[load], dtype=float)
        except KeyError:
            raise ParameterError(
                f"load case {load!r}: unknown (known: {sorted(LOAD_CASES)} or a (Q1, Q2) pair)"
            ) from None
    vec = np.asarray(load, dtype=float).reshape(-1)
    if vec.shape != (2,) or not np.all(np.isfinite(vec)):
        raise ParameterError(f"load: expected a finite (Q1, Q2) pair, got {load!r}")
    return vec


@dataclass(frozen=True)
class ResonanceSet:
    """Resonances and antiresonances [Hz] of one undamped FRF, ascending."""

    resonances_hz: tuple[float, ...]
    antiresonances_hz: tuple[float, ...]

    def as_dict(self) -> dict[str, list[float]]:
        return {
            "resonances_hz": [round(f, 4) for f in self.resonances_hz],
            "antiresonances_hz": [round(f, 4) for f in self.antiresonances_hz],
        }


class WheelsetModel(ABC):
    """A free-free linear model of the wheelset (abstract: matrices and output rows)."""

    #: Number of rigid-body modes (vertical translation and rotation).
    N_RIGID = 2

    def __init__(self, wheelset: WheelsetParams, model: ModelParams | None = None) -> None:
        self.wheelset = wheelset
        self.options = model if model is not None else ModelParams()

    # --- what a subclass provides ---------------------------------------------------------
    @property
    @abstractmethod
    def mass_matrix(self) -> NDArray[np.float64]:
        """M (n x n) [kg, kg m, kg m^2 in the model's coordinates]."""

    @property
    @abstractmethod
    def stiffness_matrix(self) -> NDArray[np.float64]:
        """K (n x n)."""

    @abstractmethod
    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """Rows (len(x) x n) mapping q to w (0), w' (1) or w'' (2) at stations ``x`` [m]."""

    # --- derived ----------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return int(self.mass_matrix.shape[0])

    @cached_property
    def input_matrix(self) -> NDArray[np.float64]:
        """B (n x 2): generalised forces of Q1 (left wheel) and Q2 (right wheel)."""
        ws = self.wheelset
        return np.ascontiguousarray(self.output_rows([ws.left_wheel_x, ws.right_wheel_x]).T)

    @cached_property
    def _modes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m, k = self.mass_matrix, self.stiffness_matrix
        lam, phi = eigh(k, m)
        order = np.argsort(lam)
        lam, phi = lam[order], phi[:, order]
        lam[: self.N_RIGID] = 0.0  # free-free: exactly two rigid modes
        if np.any(lam[self.N_RIGID :] <= 0.0):
            raise ParameterError("model: more than two zero-frequency modes (check parameters)")
        # eigh already mass-normalises; renormalise against round-off.
        return np.sqrt(lam), normalise_modes(phi, m)

    @property
    def omega(self) -> NDArray[np.float64]:
        """Angular natural frequencies of all modes [rad/s] (two zeros first)."""
        return self._modes[0]

    @property
    def mode_matrix(self) -> NDArray[np.float64]:
        """Mass-normalised modes Phi (n x n), columns in the order of :attr:`omega`."""
        return self._modes[1]

    @property
    def natural_frequencies_hz(self) -> NDArray[np.float64]:
        """Natural frequencies of the elastic modes [Hz], ascending."""
        return self.omega[self.N_RIGID :] / (2.0 * np.pi)

    @property
    def modal_damping(self) -> NDArray[np.float64]:
        """Damping ratio of each mode (0 for the rigid modes)."""
        z = np.full(self.n_dof, self.options.damping_ratio)
        z[: self.N_RIGID] = 0.0
        return z

    def mode_shapes(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """Mass-normalised elastic mode shapes at ``x``: (len(x) x n_elastic)."""
        return self.output_rows(x, derivative) @ self.mode_matrix[:, self.N_RIGID :]

    def modal_residues(
        self, x: ArrayLike, load: str | tuple[float, float] | ArrayLike, derivative: int = 0
    ) -> NDArray[np.float64]:
        """Residues a_r (len(x) x n): H(w) = sum_r a_r / (w_r^2 - w^2 + 2 i z_r w_r w)."""
        out = self.output_rows(x, derivative) @ self.mode_matrix  # (nx, n)
        gen = self.mode_matrix.T @ self.input_matrix @ load_vector(load)  # (n,)
        return np.asarray(out * gen[None, :])

    def frf(
        self,
        freqs_hz: ArrayLike,
        x: ArrayLike,
        load: str | tuple[float, float] | ArrayLike = "left",
        kind: FrfKind = "receptance",
        derivative: int = 0,
        damped: bool = True,
    ) -> NDArray[np.complex128]:
        """FRF (n_freq x n_x) at stations ``x`` for the load case, by modal superposition.

        ``kind``: receptance [m/N], mobility [m/s/N] or accelerance [m/s^2/N]. ``derivative``
        1 gives slope per force [rad/N], 2 curvature [1/(m N)] (times EI: bending moment per
        force, see :meth:`moment_frf`).
        """
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        w = 2.0 * np.pi * f
        res = self.modal_residues(np.atleast_1d(np.asarray(x, dtype=float)), load, derivative)
        zr = self.modal_damping if damped else np.zeros(self.n_dof)
        return _modal_sum(w, self.omega, zr, res.T, kind, self.N_RIGID)

    def frf_matrix(
        self, freqs_hz: ArrayLike, x: ArrayLike, kind: FrfKind = "receptance"
    ) -> NDArray[np.complex128]:
        """Full FRF (n_freq x n_x x 2) from (Q1, Q2) to the displacement at ``x``."""
        f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
        w = 2.0 * np.pi * f
        out = self.output_rows(np.atleast_1d(np.asarray(x, dtype=float))) @ self.mode_matrix
        gen = self.mode_matrix.T @ self.input_matrix  # (n, 2)
        # Residues of each (station, input) pair as columns: one matrix product over modes.
        res = (out[:, :, None] * gen[None, :, :]).transpose(1, 0, 2).reshape(gen.shape[0], -1)
        h = _modal_sum(w, self.omega, self.modal_damping, res, kind, self.N_RIGID)
        return h.reshape(f.size, out.shape[0], gen.shape[1])

    def moment_frf(
        self, freqs_hz: ArrayLike, x: ArrayLike, load: str | tuple[float, float] | ArrayLike
    ) -> NDArray[np.complex128]:
        """Bending moment EI w'' per force [N m / N] at stations ``x``."""
        return self.wheelset.bending_stiffness * self.frf(freqs_hz, x, load, derivative=2)

    def resonances(
        self,
        x: float,
        load: str | tuple[float, float] | ArrayLike,
        fmin: float = 10.0,
        fmax: float = 300.0,
    ) -> ResonanceSet:
        """Resonances and antiresonances of the undamped receptance at ``x`` in [fmin, fmax].

        Modes with participation below 1e-6 of the largest are not excited and left out (their
        pole is cancelled by a zero: neither resonance nor antiresonance). Antiresonances are the
        real zeros of sum_r a_r / (w_r^2 - w^2), found by bracketing and root finding to 1e-9 Hz.
        """
        if not 0.0 <= fmin < fmax:
            raise ParameterError(f"frequency band: need 0 <= fmin < fmax, got {fmin}, {fmax}")
        a = self.modal_residues([x], load)[0]
        keep = np.abs(a) > PARTICIPATION_TOL * np.max(np.abs(a))
        a, wr = a[keep], self.omega[keep]
        w2 = wr**2

        def h(w: float) -> float:
            return float(np.sum(a / (w2 - w * w)))

        wlo, whi = 2.0 * np.pi * max(fmin, 1e-6), 2.0 * np.pi * fmax
        poles = np.sort(wr[(wr > wlo) & (wr < whi)])
        edges = np.concatenate([[wlo], poles, [whi]])
        zeros: list[float] = []
        for lo, hi in itertools.pairwise(edges):
            span = hi - lo
            eps = 1e-9 * span
            # Cosine spacing: dense near the poles at the ends of the interval.
            grid = lo + eps + (span - 2 * eps) * 0.5 * (1.0 - np.cos(np.linspace(0, np.pi, 401)))
            vals = np.array([h(g) for g in grid])
            for i in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
                g0, g1 = grid[i], grid[i + 1]
                # A sign change across a pole is not a zero (none inside: poles are the edges).
                root = brentq(h, g0, g1, xtol=1e-12, rtol=1e-14)
                zeros.append(root / (2.0 * np.pi))
        return ResonanceSet(tuple(float(p / (2.0 * np.pi)) for p in poles), tuple(sorted(zeros)))

    def harmonic_profile(
        self,
        x: ArrayLike,
        freq_hz: float,
        load: str | tuple[float, float] | ArrayLike,
        derivative: int = 0,
        elastic_only: bool = False,
    ) -> NDArray[np.complex128]:
        """Complex amplitude of w^(derivative) along ``x`` under a harmonic load at ``freq_hz``."""
        w = 2.0 * np.pi * float(freq_hz)
        res = self.modal_residues(np.atleast_1d(np.asarray(x, dtype=float)), load, derivative)
        wr, zr = self.omega, self.modal_damping
        den = wr**2 - w**2 + 2j * zr * wr * w
        if elastic_only:
            res, den = res[:, self.N_RIGID :], den[self.N_RIGID :]
        return np.asarray(res @ (1.0 / den))

    def static_elastic_profile(
        self, x: ArrayLike, load: str | tuple[float, float] | ArrayLike, derivative: int = 0
    ) -> NDArray[np.float64]:
        """Elastic deflection under a static load (inertia relief): sum_r a_r / w_r^2, r elastic.

        ``derivative`` = 2 times EI is the static bending moment [N m].
        """
        res = self.modal_residues(np.atleast_1d(np.asarray(x, dtype=float)), load, derivative)
        wr = self.omega[self.N_RIGID :]
        return np.asarray(res[:, self.N_RIGID :] @ (1.0 / wr**2))

    def bending_moment_profile(
        self, x: ArrayLike, load: str | tuple[float, float] | ArrayLike, freq_hz: float = 0.0
    ) -> NDArray[np.complex128]:
        """Bending moment EI w'' [N m] along ``x`` for a unit-amplitude load (static if f = 0)."""
        ei = self.wheelset.bending_stiffness
        if freq_hz == 0.0:
            static = self.static_elastic_profile(x, load, derivative=2)
            return np.asarray(ei * static, dtype=np.complex128)
        return ei * self.harmonic_profile(x, freq_hz, load, derivative=2)


def normalise_modes(phi: NDArray[np.float64], m: NDArray[np.float64]) -> NDArray[np.float64]:
    """Modes ``phi`` (n x n_modes) scaled to unit modal mass with M (n x n), and signed so that
    each mode's largest component is positive (reproducible mode shapes)."""
    phi = phi / np.sqrt(np.einsum("ir,ij,jr->r", phi, m, phi))
    idx = np.argmax(np.abs(phi), axis=0)
    return np.asarray(phi * np.sign(phi[idx, np.arange(phi.shape[1])]))


def _modal_receptance_factors(
    w: NDArray[np.float64], wr: NDArray[np.float64], zr: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """1 / (w_r^2 - w^2 + 2 i z_r w_r w): (n_freq x n_modes), built without temporaries.

    An undamped mode exactly at its pole (a zero denominator) gives 0 here: see
    :func:`_modal_sum`, which puts the infinity in.
    """
    den = np.empty((w.size, wr.size), dtype=complex)
    den.real = wr[None, :] ** 2 - w[:, None] ** 2
    den.imag = (2.0 * zr * wr)[None, :] * w[:, None]
    if not np.all(zr > 0.0):
        den[den == 0.0] = np.inf
    return np.asarray(1.0 / den)


def kind_factor(w: NDArray[np.float64], kind: FrfKind) -> NDArray[np.complex128]:
    """1, i w or -w^2: receptance, mobility or accelerance from receptance, (n_freq,)."""
    if kind == "receptance":
        return np.ones(w.size, dtype=complex)
    if kind == "mobility":
        return np.asarray(1j * w)
    if kind == "accelerance":
        return np.asarray(-(w**2) + 0j)
    raise ParameterError(f"FRF kind {kind!r}: expected receptance, mobility or accelerance")


def _modal_sum(
    w: NDArray[np.float64],
    wr: NDArray[np.float64],
    zr: NDArray[np.float64],
    res: NDArray[np.float64],
    kind: FrfKind,
    n_rigid: int,
) -> NDArray[np.complex128]:
    """FRF (n_freq x n_out) = sum_r res[r] kind(w) / (w_r^2 - w^2 + 2 i z_r w_r w).

    ``res`` (n_modes x n_out) residues, the ``n_rigid`` rigid modes first (w_r = 0, undamped).
    The rigid modes share one factor, taken in closed form: -1/w^2 (receptance), -i/w
    (mobility), 1 (accelerance, the mass line), so that f = 0 gives the finite accelerance and
    an infinite (not NaN) receptance and mobility.
    """
    kf = kind_factor(w, kind)
    h = _modal_receptance_factors(w, wr[n_rigid:], zr[n_rigid:]) @ res[n_rigid:]
    if kind != "receptance":
        h *= kf[:, None]
    # An undamped elastic mode exactly at its pole: a signed infinity where it participates
    # (real for receptance and accelerance, imaginary for mobility), not complex 0/0 = NaN.
    undamped = np.flatnonzero(zr[n_rigid:] == 0.0)
    pole = wr[None, n_rigid + undamped] ** 2 == w[:, None] ** 2
    for i, u in zip(*np.nonzero(pole & (w[:, None] > 0.0)), strict=True):
        r = undamped[u]
        sign = np.sign(res[n_rigid + r]) * (-1.0 if kind == "accelerance" else 1.0)
        hit = sign != 0.0
        part, other = (h.imag, h.real) if kind == "mobility" else (h.real, h.imag)
        part[i, hit] = np.inf * sign[hit]
        other[i, hit] = 0.0
    rigid = res[:n_rigid].sum(axis=0)  # (n_out,)
    if kind == "accelerance":
        return np.asarray(h + rigid[None, :])
    zero = w == 0.0
    wsafe = np.where(zero, 1.0, w)[:, None]
    # Rigid term at f = 0: a signed infinity in the real (receptance) or imaginary (mobility)
    # part; built part by part, because inf * complex gives NaN parts.
    inf = np.where(rigid == 0.0, 0.0, np.copysign(np.inf, -rigid))[None, :]
    if kind == "mobility":
        h.imag += np.where(zero[:, None], inf, -rigid[None, :] / wsafe)
    else:
        h.real += np.where(zero[:, None], inf, -rigid[None, :] / wsafe**2)
    return np.asarray(h)
