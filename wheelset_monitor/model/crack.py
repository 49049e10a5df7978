"""An open transverse crack in the axle: its rotational compliance and the cracked models.

A crack is a position ``x`` [m] along the axle and a depth ratio ``a / D`` (0 < a/D < 0.5) of a
straight-fronted edge crack in the solid circular section of diameter D. It is open (a
"breathing" crack closes under compression for part of each turn; an open crack is the upper
bound of its effect, as in the literature the diagnosis is compared with).

Compliance (Dimarogonas & Paipetis 1983, "Analytical methods in rotor dynamics", the strip
method; the same formula as Papadopoulos & Dimarogonas 1987 for the bending term): the section
is cut into strips of width d(xi) parallel to the bending plane; each strip is an edge-cracked
strip of height h = 2 sqrt(R^2 - xi^2) in bending with Tada's factor
F(s) = sqrt(tan(pi s / 2) / (pi s / 2)) (0.923 + 0.199 (1 - sin(pi s / 2))^4) / cos(pi s / 2)
(Tada, Paris & Irwin, The Stress Analysis of Cracks Handbook, edge crack in bending, 0.5 %
for any s). With the stress at the strip's edge sigma = 4 M sqrt(R^2 - xi^2) / (pi R^4),
K_I = sigma sqrt(pi alpha) F(alpha / h) and the strain energy release (1 - nu^2) K_I^2 / E
(plane strain), the added rotation is theta = c M with

    c = 32 (1 - nu^2) / (pi E R^3)
        * int_{-b}^{b} (1 - xi^2) int_0^{alpha(xi)} alpha F^2(alpha / h) dalpha dxi

(lengths over R: alpha(xi) = sqrt(1 - xi^2) - (1 - 2 a/D), h = 2 sqrt(1 - xi^2),
b = sqrt(1 - (1 - 2 a/D)^2)); nu = 0.3 (:data:`POISSON_RATIO`). For a shallow crack
(a/D -> 0) the double integral tends to the closed form 1.122^2 (8 sqrt 2 / 15) (2 a/D)^{5/2}
(:func:`shallow_crack_compliance`).

Models with cracks (docs/crack.md): :class:`CrackedFiniteElementModel`, the FE reference with
each crack a zero-length rotational spring (the reference the diagnosis is judged against), and
:class:`CrackedAssumedModesModel`, the assumed-modes model with a kink function per crack.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from .base import WheelsetModel
from .fe import FiniteElementModel, StiffnessLoss
from .modal import AssumedModesModel

__all__ = [
    "MAX_DEPTH_RATIO",
    "POISSON_RATIO",
    "Crack",
    "CrackedAssumedModesModel",
    "CrackedFiniteElementModel",
    "KinkRitz",
    "crack_compliance",
    "cracked_model",
    "dimensionless_compliance",
    "parse_crack",
    "shallow_crack_compliance",
    "tada_bending_factor",
]

#: Poisson's ratio of the axle steel in the compliance.
POISSON_RATIO = 0.3
#: A crack deeper than this fraction of the diameter is refused (a/D < 0.5: the strip method's
#: domain; deeper, the section is more than half cut).
MAX_DEPTH_RATIO = 0.5

# Gauss-Legendre rules on [0, 1] for the compliance's double integral.
_GX, _GW = np.polynomial.legendre.leggauss(48)
_GX, _GW = 0.5 * (_GX + 1.0), 0.5 * _GW
_G6X, _G6W = np.polynomial.legendre.leggauss(6)


@dataclass(frozen=True)
class Crack:
    """An open straight-fronted crack at ``position_m`` [m], depth ``depth_ratio`` = a / D."""

    position_m: float
    depth_ratio: float

    def check(self, length: float, what: str = "crack") -> Crack:
        """This crack, validated against the axle length ``length`` [m]; errors name ``what``."""
        x, d = float(self.position_m), float(self.depth_ratio)
        if not (math.isfinite(x) and 0.0 < x < length):
            raise ParameterError(
                f"{what}: position {x:g} m must lie inside the axle (0 < x < {length:g} m)"
            )
        if not (math.isfinite(d) and 0.0 < d < MAX_DEPTH_RATIO):
            raise ParameterError(
                f"{what}: depth ratio a/D = {d:g} must be in (0, {MAX_DEPTH_RATIO:g})"
            )
        return Crack(x, d)


def parse_crack(text: str, length: float, what: str = "--crack") -> Crack:
    """``POS:DEPTH`` (m, a/D) -> :class:`Crack`; a clear error naming ``what`` otherwise."""
    pos, sep, depth = str(text).partition(":")
    try:
        if not sep:
            raise ValueError(text)
        crack = Crack(float(pos), float(depth))
    except ValueError:
        raise ParameterError(
            f"{what} {text!r}: expected POS:DEPTH (position [m] along the axle, depth a/D)"
        ) from None
    return crack.check(length, f"{what} {text!r}")


def tada_bending_factor(s: ArrayLike) -> NDArray[np.float64]:
    """Tada's geometry factor F(s) of an edge crack of relative depth s = a/h in bending."""
    s = np.asarray(s, dtype=float)
    t = 0.5 * np.pi * s
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s > 1e-12, np.tan(t) / np.where(t > 0, t, 1.0), 1.0)
    return np.asarray(np.sqrt(ratio) * (0.923 + 0.199 * (1.0 - np.sin(t)) ** 4) / np.cos(t))


def dimensionless_compliance(depth_ratio: float) -> float:
    """The strip method's double integral (see the module docstring) for a/D = ``depth_ratio``:
    c = 32 (1 - nu^2) / (pi E R^3) times this. Gauss-Legendre, 48 x 48 points, with the
    substitution xi = b sin(u) that takes the square root at the crack's ends out."""
    d = float(depth_ratio)
    if not 0.0 <= d < MAX_DEPTH_RATIO:
        raise ParameterError(f"crack depth ratio a/D must be in [0, {MAX_DEPTH_RATIO}), got {d!r}")
    if d == 0.0:
        return 0.0
    e = 1.0 - 2.0 * d  # distance of the crack front from the centre, over R
    b = math.sqrt(1.0 - e * e)
    u = 0.5 * np.pi * _GX  # xi = b sin u, u in [0, pi/2]
    xi = b * np.sin(u)
    dxi = b * np.cos(u) * 0.5 * np.pi * _GW
    root = np.sqrt(1.0 - xi * xi)
    alpha_max = root - e  # crack depth in the strip
    h = 2.0 * root
    alpha = alpha_max[:, None] * _GX[None, :]
    f = tada_bending_factor(alpha / h[:, None])
    inner = np.sum(_GW[None, :] * alpha * f * f, axis=1) * alpha_max
    return float(2.0 * np.sum(dxi * (1.0 - xi * xi) * inner))  # both halves of the crack


def crack_compliance(
    depth_ratio: float, diameter: float, youngs_modulus: float, poisson: float = POISSON_RATIO
) -> float:
    """Rotational compliance c [rad / (N m)] of an open crack of depth ``depth_ratio`` (a/D)
    in a solid shaft of ``diameter`` [m] and modulus ``youngs_modulus`` [Pa]."""
    r = 0.5 * float(diameter)
    scale = 32.0 * (1.0 - poisson**2) / (math.pi * float(youngs_modulus) * r**3)
    return scale * dimensionless_compliance(depth_ratio)


def shallow_crack_compliance(
    depth_ratio: float, diameter: float, youngs_modulus: float, poisson: float = POISSON_RATIO
) -> float:
    """The closed-form limit of :func:`crack_compliance` for a shallow crack (a/D -> 0):
    F -> 1.122, the crack's front a parabola, c -> scale 1.122^2 (8 sqrt 2 / 15) (2 a/D)^{5/2}."""
    r = 0.5 * float(diameter)
    scale = 32.0 * (1.0 - poisson**2) / (math.pi * float(youngs_modulus) * r**3)
    return float(
        scale * 1.122**2 * 8.0 * math.sqrt(2.0) / 15.0 * (2.0 * float(depth_ratio)) ** 2.5
    )


def _cracks(cracks: Iterable[Crack | Sequence[float]], length: float) -> tuple[Crack, ...]:
    out: list[Crack] = []
    for i, c in enumerate(cracks):
        if not isinstance(c, Crack):
            try:
                x, d = (float(v) for v in c)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"crack[{i}]: expected (position, depth), got {c!r}"
                ) from None
            c = Crack(x, d)
        out.append(c.check(length, f"crack[{i}] ({c.position_m!r}, {c.depth_ratio!r})"))
    xs = sorted(c.position_m for c in out)
    if any(b - a < 1e-6 * length for a, b in itertools.pairwise(xs)):
        raise ParameterError(f"cracks: two at the same position ({xs})")
    return tuple(sorted(out, key=lambda c: c.position_m))


def _spring_stiffness(ws: WheelsetParams, cracks: Sequence[Crack]) -> NDArray[np.float64]:
    """1 / c [N m / rad] of each crack."""
    return np.array(
        [
            1.0 / crack_compliance(c.depth_ratio, ws.axle_diameter, ws.youngs_modulus)
            for c in cracks
        ]
    )


def _hermite(length: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cubic Hermite beam element matrices for EI = 1 and m = 1 (ne x 4 x 4): stiffness and
    consistent mass, coordinates [w_i, psi_i, w_j, psi_j] (the textbook closed forms)."""
    L = length[:, None, None]
    k = np.array([[12, 6, -12, 6], [6, 4, -6, 2], [-12, -6, 12, -6], [6, 2, -6, 4]], float)
    kp = np.array([[0, 1, 0, 1], [1, 2, 1, 2], [0, 1, 0, 1], [1, 2, 1, 2]], float)  # powers of L
    m = np.array(
        [[156, 22, 54, -13], [22, 4, 13, -3], [54, 13, 156, -22], [-13, -3, -22, 4]], float
    )
    ke = k[None] * L ** (kp[None] - 3.0)
    me = m[None] * L ** (kp[None] + 1.0) / 420.0
    return ke, me


class CrackedFiniteElementModel(FiniteElementModel):
    """The finite-element reference (Euler-Bernoulli) with cracks as zero-length rotational
    springs (module docstring). ``cracks``: :class:`Crack` items or (position, depth) pairs;
    ``stiffness_loss`` as :class:`FiniteElementModel`'s. q = [w_0, psi_0, ..., w_n, psi_n,
    psi_c1+, psi_c2+, ...]: the section rotation just right of each crack comes last.

    A body (wheel, gear) at a crack's node rotates with the mean of both sides' rotations.
    """

    def __init__(
        self,
        wheelset: WheelsetParams,
        model: ModelParams | None = None,
        elements: int = 200,
        cracks: Iterable[Crack | Sequence[float]] = (),
        stiffness_loss: Iterable[StiffnessLoss | Sequence[float]] = (),
    ) -> None:
        #: The cracks, by position.
        self.cracks = _cracks(cracks, wheelset.axle_length)
        super().__init__(
            wheelset, model, elements, timoshenko=False, stiffness_loss=stiffness_loss
        )
        #: Node index of each crack.
        self.crack_nodes = np.array([self.node_index(c.position_m) for c in self.cracks], int)
        #: Rotational stiffness 1 / c [N m / rad] of each crack.
        self.crack_stiffness = _spring_stiffness(wheelset, self.cracks)

    def _mesh(self, elements: int) -> NDArray[np.float64]:
        # The cracks are mesh points: handed to the parent's mesher as spans of no length.
        saved = self.stiffness_loss
        self.stiffness_loss = saved + tuple(
            StiffnessLoss(c.position_m, c.position_m, 1.0) for c in self.cracks
        )
        try:
            return super()._mesh(elements)
        finally:
            self.stiffness_loss = saved

    @property
    def n_coordinates(self) -> int:
        """Length of q: two per node and one per crack."""
        return int(self.DOF_PER_NODE * self.nodes.size + len(self.cracks))

    def crack_dof(self, i: int) -> int:
        """Index in q of the rotation just right of crack ``i``."""
        return int(self.DOF_PER_NODE * self.nodes.size + i)

    def _element_dofs(self) -> NDArray[np.int64]:
        """(elements x 4) indices in q of each element's [w_i, psi_i, w_j, psi_j]."""
        idx = self.DOF_PER_NODE * np.arange(self.elements)[:, None] + np.arange(4)[None, :]
        for i, node in enumerate(self.crack_nodes):
            idx[node, 1] = self.crack_dof(i)  # the element right of the crack
        return idx

    @cached_property
    def _matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ws = self.wheelset
        ke, me = _hermite(self._length)
        ke *= (ws.bending_stiffness * self.element_ei_factor)[:, None, None]
        me *= ws.mass_per_length
        n = self.n_coordinates
        idx = self._element_dofs()
        rows = np.broadcast_to(idx[:, :, None], ke.shape)
        cols = np.broadcast_to(idx[:, None, :], ke.shape)
        k = np.zeros((n, n))
        m = np.zeros((n, n))
        np.add.at(k, (rows, cols), ke)
        np.add.at(m, (rows, cols), me)
        for i, node in enumerate(self.crack_nodes):
            a, b = self.dof(int(node), "psi"), self.crack_dof(i)
            kc = self.crack_stiffness[i]
            k[a, a] += kc
            k[b, b] += kc
            k[a, b] -= kc
            k[b, a] -= kc
        for xk, mk, jk in ws.bodies():
            w = self.output_rows([xk], 0)[0]
            s = self.output_rows([xk], 1)[0]
            m += mk * np.outer(w, w) + jk * np.outer(s, s)
        return 0.5 * (m + m.T), 0.5 * (k + k.T)

    @cached_property
    def rigid_modes(self) -> NDArray[np.float64]:
        """Exact rigid-body modes (n x 2): translation and rotation (every psi = 1)."""
        r = np.zeros((self.n_coordinates, 2))
        nn = self.DOF_PER_NODE * self.nodes.size
        r[:nn, :] = super().rigid_modes
        r[nn:, 1] = 1.0
        return r

    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """As :meth:`FiniteElementModel.output_rows`, with the element right of each crack on
        that crack's rotation (at the crack itself the mean of both sides, as at any node)."""
        base = super().output_rows(x, derivative)
        rows = np.zeros((base.shape[0], self.n_coordinates))
        rows[:, : base.shape[1]] = base
        xs = np.clip(np.atleast_1d(np.asarray(x, dtype=float)).reshape(-1), 0.0, None)
        tol = 1e-9 * self.wheelset.axle_length
        for i, node in enumerate(self.crack_nodes):
            col, new = self.dof(int(node), "psi"), self.crack_dof(i)
            xc = self.nodes[node]
            # Right of the crack the column belongs to the element right of it; at the crack's
            # node half the row is that element's (the two are averaged there), split exactly.
            at = np.abs(xs - xc) <= tol
            share = np.where(xs > xc + tol, 1.0, 0.0)
            if np.any(at):
                right = self._right_half(xs[at], int(node), derivative)
                rows[at, new] += right
                rows[at, col] -= right
            moved = rows[:, col] * share
            rows[:, new] += moved
            rows[:, col] -= moved
        return rows

    def _right_half(
        self, xs: NDArray[np.float64], node: int, derivative: int
    ) -> NDArray[np.float64]:
        """The psi_i entry of half the right element's row at its left node (``xs`` there)."""
        from .fe import shape_functions

        order = (0, 2, 3)[derivative]
        L = np.full(xs.size, self._length[node])
        vals = shape_functions(np.zeros(xs.size), L, np.zeros(xs.size), order)
        return np.asarray(0.5 * vals[:, 1])


class CrackedAssumedModesModel(AssumedModesModel):
    """The assumed-modes model with one kink function (x - x_c)_+ per crack (module docstring):
    q = [w0, theta0, T_1 .. T_N, phi_1 ..], phi_i the rotation jump at crack i."""

    def __init__(
        self,
        wheelset: WheelsetParams,
        model: ModelParams | None = None,
        cracks: Iterable[Crack | Sequence[float]] = (),
    ) -> None:
        super().__init__(wheelset, model)
        #: The cracks, by position.
        self.cracks = _cracks(cracks, wheelset.axle_length)
        #: Rotational stiffness 1 / c [N m / rad] of each crack.
        self.crack_stiffness = _spring_stiffness(wheelset, self.cracks)

    @property
    def _n_smooth(self) -> int:
        return self.N_RIGID + self.options.elastic_modes

    @cached_property
    def _matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ws = self.wheelset
        length, mbar, ei = ws.axle_length, ws.mass_per_length, ws.bending_stiffness
        ns, nc = self._n_smooth, len(self.cracks)
        n = ns + nc
        m = np.zeros((n, n))
        k = np.zeros((n, n))
        # The bare beam's smooth part, as the parent's (orthogonal free-free modes).
        m[0, 0] = mbar * length
        m[1, 1] = mbar * length**3 / 12.0
        m[2:ns, 2:ns] = np.eye(ns - 2) * mbar * length
        k[2:ns, 2:ns] = np.diag(ei * (self.beta_l / length) ** 4 * length)
        # The kinks' mass: int m g_i f dx over [x_i, l], by Gauss-Legendre on each piece between
        # the kinks (the integrands are smooth there).
        if nc:
            pts = np.array([c.position_m for c in self.cracks] + [length])
            gx, gw = np.polynomial.legendre.leggauss(96)
            xs_l, ws_l = [], []
            for a, b in itertools.pairwise(pts):
                xs_l.append(a + (b - a) * 0.5 * (gx + 1.0))
                ws_l.append((b - a) * 0.5 * gw)
            xq, wq = np.concatenate(xs_l), np.concatenate(ws_l)
            rows = self.output_rows(xq, 0)  # (nq, n): smooth functions and kinks
            kinks = rows[:, ns:]
            m[ns:, :] += mbar * (kinks * wq[:, None]).T @ rows
            m[:, ns:] = m[ns:, :].T
            k[ns:, ns:] = np.diag(self.crack_stiffness)
        for xk, mk, jk in ws.bodies():
            phi = self.output_rows([xk], 0)[0]
            dphi = self.output_rows([xk], 1)[0]
            m += mk * np.outer(phi, phi) + jk * np.outer(dphi, dphi)
        return 0.5 * (m + m.T), k

    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """The smooth functions' rows and each kink's: (x - x_c)_+, its slope H(x - x_c) (1/2
        at the crack), no curvature (the crack's rotation is not the beam's bending)."""
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        smooth = super().output_rows(xs, derivative)
        cracks = getattr(self, "cracks", ())
        rows = np.zeros((xs.size, smooth.shape[1] + len(cracks)))
        rows[:, : smooth.shape[1]] = smooth
        for i, c in enumerate(cracks):
            d = xs - c.position_m
            if derivative == 0:
                rows[:, smooth.shape[1] + i] = np.maximum(d, 0.0)
            elif derivative == 1:
                rows[:, smooth.shape[1] + i] = np.where(d > 0, 1.0, np.where(d == 0, 0.5, 0.0))
        return rows


def cracked_model(
    wheelset: WheelsetParams,
    model: ModelParams | None,
    cracks: Sequence[Crack],
    fe_elements: int | None = None,
) -> WheelsetModel:
    """The assumed-modes model (``fe_elements`` None) or the finite-element reference with
    ``cracks``."""
    if fe_elements is None:
        return CrackedAssumedModesModel(wheelset, model, cracks)
    return CrackedFiniteElementModel(wheelset, model, elements=fe_elements, cracks=cracks)


class KinkRitz:
    """Cracked frequencies from an intact model's modes plus one kink function, fast.

    For a crack at x_c, the Ritz basis is the intact model's lowest ``modes`` modes (rigid
    ones included, mass-orthonormal, stiffness diag(omega^2)) and the kink g(x) = (x - x_c)_+,
    whose coordinate is the crack's rotation jump. A kink is a rigid rotation of the part right
    of the crack, so it strains only the crack's spring: the reduced stiffness is
    diag(omega^2, 1/c) and the mass [[I, a], [a^T, mu]] with a_n = int m g phi_n dx +
    sum_bodies (M g phi_n + J g' phi_n') and mu the kink's own mass. With all the modes of a
    finite-element mesh this is that mesh's cracked model exactly (the basis spans it); with
    the lowest 30 it agrees with :class:`CrackedFiniteElementModel` to a few 1e-4 of the shift
    (test_crack_model). Everything is batched: a map of 200 positions x 90 depths takes
    about a second.
    """

    def __init__(self, model: WheelsetModel, modes: int = 32) -> None:
        self.model = model
        ws = model.wheelset
        n = min(int(modes), model.n_dof)
        self.omega2 = np.asarray(model.omega[:n] ** 2, dtype=float)
        self._phi = model.mode_matrix[:, :n]
        # Quadrature break points: the mesh's nodes (the modes are piecewise cubic between
        # them) and, per crack position, the kink; see :meth:`_kink_mass`.
        nodes = getattr(model, "nodes", None)
        self._nodes = (
            np.asarray(nodes, dtype=float)
            if nodes is not None
            else np.linspace(0.0, ws.axle_length, 65)
        )

    @cached_property
    def _quadrature(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Gauss points and weights on every piece between break points, and the modes there."""
        pts = np.unique(np.concatenate([self._nodes, [0.0, self.model.wheelset.axle_length]]))
        a0, b0 = pts[:-1, None], pts[1:, None]
        xq = (a0 + (b0 - a0) * 0.5 * (_G6X[None, :] + 1.0)).reshape(-1)
        wq = ((b0 - a0) * 0.5 * _G6W[None, :]).reshape(-1)
        return xq, wq, self.model.output_rows(xq, 0) @ self._phi

    def _kink_mass(self, xc: float) -> tuple[NDArray[np.float64], float]:
        """(a, mu) of the kink at ``xc`` (see the class docstring): exact quadrature on the
        pieces right of the piece holding ``xc`` and on that piece's part right of ``xc``."""
        ws = self.model.wheelset
        xq, wq, rows = self._quadrature
        nodes = self._nodes
        right = nodes[nodes > xc]
        nxt = float(right[0]) if right.size else ws.axle_length
        full = xq >= nxt
        xp = xc + (nxt - xc) * 0.5 * (_G6X + 1.0)
        wp = (nxt - xc) * 0.5 * _G6W
        rp = self.model.output_rows(xp, 0) @ self._phi
        g, gp = xq[full] - xc, xp - xc
        mbar = ws.mass_per_length
        a = mbar * ((wq[full] * g) @ rows[full] + (wp * gp) @ rp)
        mu = mbar * float(np.sum(wq[full] * g * g) + np.sum(wp * gp * gp))
        tol = 1e-9 * ws.axle_length
        for xk, mk, jk in ws.bodies():
            if xk < xc - tol:
                continue
            gk = max(xk - xc, 0.0)
            sk = 1.0 if xk > xc + tol else 0.5  # at the crack: the mean of both sides
            w = self.model.output_rows([xk], 0)[0] @ self._phi
            s = self.model.output_rows([xk], 1)[0] @ self._phi
            a = a + mk * gk * w + jk * sk * s
            mu += mk * gk * gk + jk * sk * sk
        return np.asarray(a), mu

    def frequencies_hz(
        self, position_m: float, compliance: ArrayLike, count: int = 2
    ) -> NDArray[np.float64]:
        """The lowest ``count`` elastic natural frequencies [Hz] with a crack of each
        ``compliance`` [rad/(N m)] at ``position_m``: (len(compliance) x count)."""
        c = np.atleast_1d(np.asarray(compliance, dtype=float))
        a, mu = self._kink_mass(float(position_m))
        n = a.size
        # M = L L^T with L = [[I, 0], [a^T, s]]; the standard problem L^-1 K L^-T.
        s = math.sqrt(max(mu - float(a @ a), 1e-300))
        linv = np.zeros((n + 1, n + 1))
        linv[:n, :n] = np.eye(n)
        linv[n, :n] = -a / s
        linv[n, n] = 1.0 / s
        base = linv[:, :n] * self.omega2[None, :] @ linv[:, :n].T  # the modes' part
        kink = np.outer(linv[:, n], linv[:, n])
        with np.errstate(divide="ignore"):
            k = np.where(c > 0, 1.0 / c, np.inf)
        out = np.empty((c.size, count))
        fin = np.isfinite(k)
        if np.any(fin):
            mats = base[None, :, :] + k[fin, None, None] * kink[None, :, :]
            lam = np.linalg.eigvalsh(mats)[:, self.model.N_RIGID : self.model.N_RIGID + count]
            out[fin] = np.sqrt(np.maximum(lam, 0.0)) / (2.0 * np.pi)
        if not np.all(fin):
            out[~fin] = np.sqrt(self.omega2[self.model.N_RIGID : self.model.N_RIGID + count]) / (
                2.0 * np.pi
            )
        return out
