"""Finite-element reference model of the wheelset: a free-free beam of two-node elements.

Each node carries two coordinates, the displacement ``w`` [m] and the section rotation ``psi``
[rad] (``q = [w_0, psi_0, w_1, psi_1, ...]``). The mesh has nodes exactly at x = 0, at both
wheels, at the gear, at the ends of every stiffness-loss span and at x = l; the elements are
distributed over the segments between these points in proportion to their length.

- Euler-Bernoulli (default): cubic Hermite elements, ``psi = w'``, consistent mass, no rotary
  inertia of the beam (as in the paper's model).
- Timoshenko (``timoshenko=True``): the interdependent-interpolation element of Friedman and
  Kosmatka (1993), exact for a uniform static beam element and free of shear locking; shear
  coefficient 0.9, G = E / 2.6, and the rotary inertia ``rho I`` of the beam.

The element matrices are integrated from the same shape functions that :meth:`output_rows`
interpolates with, by Gauss quadrature exact for their polynomial degree. The rigid bodies
(wheels, gear) are lumped at their nodes: mass on ``w``, rotary inertia on ``psi``.

``stiffness_loss`` is a sequence of ``(x_start, x_end, factor)``: EI is multiplied by ``factor``
between ``x_start`` and ``x_end`` [m] (a crack-like local loss of bending stiffness; overlapping
spans multiply). Every segment between mesh points gets at least one element, so a mesh asked
for fewer elements than it has segments gets one per segment (:attr:`elements` tells).

Cubic elements converge fast: for the paper's wheelset 20 elements are within 0.001 Hz of 400.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import cho_factor, cho_solve, eigh

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from .base import WheelsetModel, normalise_modes

__all__ = [
    "MAX_ELEMENTS",
    "SHEAR_COEFFICIENT",
    "SHEAR_MODULUS_RATIO",
    "FiniteElementModel",
    "StiffnessLoss",
]

#: Timoshenko shear coefficient of a solid circular section: Cowper's 6(1+nu)/(7+6nu) = 0.886
#: at Poisson's ratio 0.3, rounded (docs/model.md).
SHEAR_COEFFICIENT = 0.9
#: G = E / SHEAR_MODULUS_RATIO (Poisson's ratio 0.3).
SHEAR_MODULUS_RATIO = 2.6
#: Largest mesh accepted (dense eigen-solution: 2000 elements take about a minute).
MAX_ELEMENTS = 2000
#: Flexibility eigenvalues below this fraction of the largest are re-solved in stiffness form.
_FLEX_RESOLVED = 1e-10

# Gauss-Legendre points on [0, 1]: 5 points integrate degree 9 exactly (the mass integrands are
# of degree 6, the stiffness integrands of degree 2).
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(5)
_GAUSS_X = 0.5 * (_GAUSS_X + 1.0)
_GAUSS_W = 0.5 * _GAUSS_W


@dataclass(frozen=True)
class StiffnessLoss:
    """EI multiplied by ``factor`` (> 0) between ``x_start`` and ``x_end`` [m]."""

    x_start: float
    x_end: float
    factor: float


def _check_losses(
    losses: Iterable[StiffnessLoss | Sequence[float]], length: float
) -> tuple[StiffnessLoss, ...]:
    out = []
    for i, item in enumerate(losses):
        if isinstance(item, StiffnessLoss):
            vals: tuple[float, ...] = (item.x_start, item.x_end, item.factor)
        else:
            try:
                vals = tuple(float(v) for v in item)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"stiffness_loss[{i}]: expected (x_start, x_end, factor), got {item!r}"
                ) from None
        if len(vals) != 3 or not np.all(np.isfinite(vals)):
            raise ParameterError(
                f"stiffness_loss[{i}]: expected finite (x_start, x_end, factor), got {item!r}"
            )
        x0, x1, factor = vals
        if not 0.0 <= x0 < x1 <= length:
            raise ParameterError(
                f"stiffness_loss[{i}]: need 0 <= x_start < x_end <= l = {length} m, "
                f"got {x0!r}, {x1!r}"
            )
        if not factor > 0.0:
            raise ParameterError(f"stiffness_loss[{i}]: factor must be > 0, got {factor!r}")
        out.append(StiffnessLoss(x0, x1, factor))
    return tuple(out)


def _distribute(lengths: NDArray[np.float64], total: int) -> NDArray[np.int64]:
    """Split ``total`` elements over segments in proportion to length, at least one each.

    Largest-remainder rounding, so the sum is ``total`` whenever ``total >= len(lengths)``.
    """
    share = total * lengths / lengths.sum()
    counts: NDArray[np.int64] = np.maximum(np.floor(share).astype(np.int64), 1)
    while counts.sum() < total:
        counts[np.argmax(share - counts)] += 1
    while counts.sum() > total and np.any(counts > 1):
        excess = np.where(counts > 1, counts - share, -np.inf)
        counts[np.argmax(excess)] -= 1
    return counts


def shape_functions(
    xi: NDArray[np.float64], length: NDArray[np.float64], phi: NDArray[np.float64], order: int
) -> NDArray[np.float64]:
    """Interdependent shape functions (Friedman & Kosmatka 1993) and their x-derivatives.

    ``xi`` = (x - x_i) / L in [0, 1], ``length`` = L [m] and ``phi`` = 12 EI / (k G A L^2) (0 for
    Euler-Bernoulli) broadcast together. Returns (..., 4) rows for the element coordinates
    ``[w_i, psi_i, w_j, psi_j]``: ``order`` 0 gives w, 1 gives w', 2 gives psi, 3 gives psi'.
    With phi = 0 they are the cubic Hermite functions and psi = w'.
    """
    L, p = length, phi
    c = 1.0 / (1.0 + p)
    x1, x2, x3 = xi, xi * xi, xi * xi * xi
    one = np.ones_like(x1)
    if order == 0:  # w
        rows = [
            c * (2 * x3 - 3 * x2 - p * x1 + 1 + p),
            c * L * (x3 - (2 + p / 2) * x2 + (1 + p / 2) * x1),
            -c * (2 * x3 - 3 * x2 - p * x1),
            c * L * (x3 - (1 - p / 2) * x2 - (p / 2) * x1),
        ]
    elif order == 1:  # w' = dw/dx
        rows = [
            c * (6 * x2 - 6 * x1 - p * one) / L,
            c * (3 * x2 - (4 + p) * x1 + (1 + p / 2) * one),
            -c * (6 * x2 - 6 * x1 - p * one) / L,
            c * (3 * x2 - (2 - p) * x1 - (p / 2) * one),
        ]
    elif order == 2:  # psi
        rows = [
            6 * c * (x2 - x1) / L,
            c * (3 * x2 - (4 + p) * x1 + (1 + p) * one),
            -6 * c * (x2 - x1) / L,
            c * (3 * x2 - (2 - p) * x1),
        ]
    elif order == 3:  # psi' = dpsi/dx
        rows = [
            6 * c * (2 * x1 - one) / L**2,
            c * (6 * x1 - (4 + p) * one) / L,
            -6 * c * (2 * x1 - one) / L**2,
            c * (6 * x1 - (2 - p) * one) / L,
        ]
    else:
        raise ValueError(f"shape function order must be 0..3, got {order}")
    return np.stack(np.broadcast_arrays(*rows), axis=-1)


class FiniteElementModel(WheelsetModel):
    """Finite-element model with ``elements`` beam elements (Euler-Bernoulli or Timoshenko).

    Same interface as `AssumedModesModel`; ``model.elastic_modes``
    is not used (all 2 (elements + 1) - 2 elastic modes of the mesh are kept).
    """

    DOF_PER_NODE = 2

    def __init__(
        self,
        wheelset: WheelsetParams,
        model: ModelParams | None = None,
        elements: int = 200,
        timoshenko: bool = False,
        stiffness_loss: Iterable[StiffnessLoss | Sequence[float]] = (),
    ) -> None:
        super().__init__(wheelset, model)
        if (
            isinstance(elements, bool)
            or not isinstance(elements, (int, np.integer))
            or not 1 <= elements <= MAX_ELEMENTS
        ):
            raise ParameterError(
                f"fe elements: expected an integer in 1..{MAX_ELEMENTS}, got {elements!r}"
            )
        self.timoshenko = bool(timoshenko)
        self.stiffness_loss = _check_losses(stiffness_loss, wheelset.axle_length)
        self.nodes = self._mesh(int(elements))
        mid = 0.5 * (self.nodes[:-1] + self.nodes[1:])
        factor = np.ones(mid.size)
        for loss in self.stiffness_loss:
            factor[(mid > loss.x_start) & (mid < loss.x_end)] *= loss.factor
        #: EI factor of each element (1 = intact).
        self.element_ei_factor = factor
        self._length = np.diff(self.nodes)
        ws = wheelset
        ei = ws.bending_stiffness * factor
        if self.timoshenko:
            ga = SHEAR_COEFFICIENT * ws.youngs_modulus / SHEAR_MODULUS_RATIO * ws.area
            self._phi = 12.0 * ei / (ga * self._length**2)
        else:
            self._phi = np.zeros_like(self._length)

    # --- mesh ---------------------------------------------------------------------------------
    def _mesh(self, elements: int) -> NDArray[np.float64]:
        ws = self.wheelset
        length = ws.axle_length
        points = [0.0, length, ws.left_wheel_x, ws.right_wheel_x]
        points += [xk for xk, _, _ in ws.bodies()]
        for loss in self.stiffness_loss:
            points += [loss.x_start, loss.x_end]
        pts = np.unique(np.asarray(points, dtype=float))
        # Merge points closer than a part in 1e9 of the axle (e.g. gear at a wheel).
        keep = np.concatenate([[True], np.diff(pts) > 1e-9 * length])
        pts = pts[keep]
        pts[-1] = length
        counts = _distribute(np.diff(pts), elements)
        parts = [
            np.linspace(x0, x1, n + 1)[:-1]
            for x0, x1, n in zip(pts[:-1], pts[1:], counts, strict=True)
        ]
        return np.concatenate([*parts, [length]])

    @property
    def elements(self) -> int:
        """Number of elements of the mesh."""
        return int(self.nodes.size - 1)

    def node_index(self, x: float) -> int:
        """Index of the node at ``x`` [m] (nearest node; exact for the wheels, gear and ends)."""
        return int(np.argmin(np.abs(self.nodes - float(x))))

    def dof(self, node: int, kind: str = "w") -> int:
        """Index in q of a node's displacement (``"w"``) or rotation (``"psi"``)."""
        if kind not in ("w", "psi"):
            raise ValueError(f"dof kind must be 'w' or 'psi', got {kind!r}")
        return self.DOF_PER_NODE * int(node) + (0 if kind == "w" else 1)

    # --- matrices -----------------------------------------------------------------------------
    @cached_property
    def _matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ws = self.wheelset
        L = self._length[:, None]  # (ne, 1)
        p = self._phi[:, None]
        xi = _GAUSS_X[None, :]  # (1, nq)
        wq = (_GAUSS_W[None, :] * L)[..., None, None]  # (ne, nq, 1, 1): dx weights
        nw = shape_functions(xi, L, p, 0)  # (ne, nq, 4)
        dpsi = shape_functions(xi, L, p, 3)
        ei = ws.bending_stiffness * self.element_ei_factor[:, None, None, None]

        def outer(a: NDArray[np.float64]) -> NDArray[np.float64]:
            return a[..., :, None] * a[..., None, :]

        ke = np.sum(wq * ei * outer(dpsi), axis=1)
        me = np.sum(wq * ws.mass_per_length * outer(nw), axis=1)
        if self.timoshenko:
            ga = SHEAR_COEFFICIENT * ws.youngs_modulus / SHEAR_MODULUS_RATIO * ws.area
            gamma = shape_functions(xi, L, p, 1) - shape_functions(xi, L, p, 2)
            psi = shape_functions(xi, L, p, 2)
            ke += np.sum(wq * ga * outer(gamma), axis=1)
            me += np.sum(wq * ws.density * ws.second_moment * outer(psi), axis=1)
        n = self.DOF_PER_NODE * self.nodes.size
        idx = self.DOF_PER_NODE * np.arange(self.elements)[:, None] + np.arange(4)[None, :]
        rows = np.broadcast_to(idx[:, :, None], ke.shape)
        cols = np.broadcast_to(idx[:, None, :], ke.shape)
        k = np.zeros((n, n))
        m = np.zeros((n, n))
        np.add.at(k, (rows, cols), ke)
        np.add.at(m, (rows, cols), me)
        for xk, mk, jk in ws.bodies():
            node = self.node_index(xk)
            m[self.dof(node, "w"), self.dof(node, "w")] += mk
            m[self.dof(node, "psi"), self.dof(node, "psi")] += jk
        # Symmetrise against round-off in the sums.
        return 0.5 * (m + m.T), 0.5 * (k + k.T)

    @cached_property
    def rigid_modes(self) -> NDArray[np.float64]:
        """Exact rigid-body modes (n x 2): translation (w = 1) and rotation (w = x - l/2)."""
        r = np.zeros((self.DOF_PER_NODE * self.nodes.size, 2))
        r[0::2, 0] = 1.0
        r[0::2, 1] = self.nodes - 0.5 * self.wheelset.axle_length
        r[1::2, 1] = 1.0
        return r

    @cached_property
    def _modes(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Modes by a flexibility formulation that keeps the rigid modes exact.

        A plain ``eigh(K, M)`` loses the low elastic modes' accuracy to the stiffness of the fine
        elements (errors ~ eps lambda_max / lambda_1: symmetric and antisymmetric modes of a
        symmetric wheelset mix at 1e-6 with 400 elements). Here the elastic modes are sought in
        the M-orthogonal complement of the exact rigid modes R, with the basis
        T = (I - R (R^T M R)^-1 R^T M) E (E: all coordinates except w at both ends), in which
        T^T K T = K_s is the stiffness of the beam pinned at its ends. The flexibility problem
        (M_T K_s^-1 M_T) y = (1 / lambda) M_T y has the low modes dominant, so they come out to
        round-off.
        """
        m, k = self.mass_matrix, self.stiffness_matrix
        n = m.shape[0]
        r = self.rigid_modes
        s = r.T @ m @ r
        proj = np.eye(n) - r @ np.linalg.solve(s, r.T @ m)  # onto the M-complement of R
        supports = [self.dof(0, "w"), self.dof(self.nodes.size - 1, "w")]
        free = np.setdiff1d(np.arange(n), supports)
        t = proj[:, free]
        m_t = t.T @ m @ t
        k_s = k[np.ix_(free, free)]
        try:
            chol = cho_factor(k_s)
        except np.linalg.LinAlgError as err:
            raise ParameterError("model: the pinned stiffness matrix is singular") from err
        g = m_t @ cho_solve(chol, m_t)
        mu, y = eigh(0.5 * (g + g.T), m_t)
        mu, y = mu[::-1], y[:, ::-1]
        # The highest modes of a fine mesh (mu below ~1e-10 of the largest) are lost in the
        # round-off of this form: re-solve them by Rayleigh-Ritz on the stiffness in the
        # subspace of their vectors (M_T-orthogonal to the resolved ones), where they are the
        # dominant ones.
        good = int(np.count_nonzero(mu > _FLEX_RESOLVED * mu[0]))
        lam = np.empty_like(mu)
        lam[:good] = 1.0 / mu[:good]
        if good < mu.size:
            yb = y[:, good:]
            lam_b, c = eigh(yb.T @ k_s @ yb, yb.T @ m_t @ yb)
            lam[good:], y[:, good:] = lam_b, yb @ c
        if not np.all(lam > 0.0):
            raise ParameterError(
                f"fe elements: {self.elements} elements are too many for double precision "
                "(non-positive eigenvalue)"
            )
        order = np.argsort(lam)
        lam, y = lam[order], y[:, order]
        elastic = t @ y
        # Rigid modes, M-orthonormal: translation and rotation about the centre of mass.
        rigid = r @ np.linalg.inv(np.linalg.cholesky(s)).T
        phi = np.concatenate([rigid, elastic], axis=1)
        phi = normalise_modes(phi, m)
        omega = np.concatenate([np.zeros(self.N_RIGID), np.sqrt(lam)])
        return omega, phi

    @property
    def mass_matrix(self) -> NDArray[np.float64]:
        """Consistent mass matrix plus the lumped bodies (n x n) [kg, kg m, kg m^2]."""
        return self._matrices[0]

    @property
    def stiffness_matrix(self) -> NDArray[np.float64]:
        """Stiffness matrix (n x n) [N/m, N, N m]."""
        return self._matrices[1]

    # --- outputs ------------------------------------------------------------------------------
    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        """Rows (len(x) x n) mapping q to w (0), slope (1) or curvature (2) at ``x`` [m].

        Interpolated with the element shape functions. The slope is the section rotation psi
        (= w' for Euler-Bernoulli) and the curvature is psi' (= w''), so that EI times row 2 is
        the bending moment for both beam theories. At a node the two adjacent elements are
        averaged (curvature jumps between elements; displacement and slope do not).
        """
        if derivative not in (0, 1, 2):
            raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")
        xs = np.atleast_1d(np.asarray(x, dtype=float)).reshape(-1)
        length = self.wheelset.axle_length
        tol = 1e-9 * length
        if np.any((xs < -tol) | (xs > length + tol)) or not np.all(np.isfinite(xs)):
            bad = xs[~((xs >= -tol) & (xs <= length + tol))]
            raise ParameterError(
                f"station x: must lie on the axle (0 <= x <= {length} m), got {float(bad[0])!r}"
            )
        xs = np.clip(xs, 0.0, length)
        order = (0, 2, 3)[derivative]
        rows = np.zeros((xs.size, self.DOF_PER_NODE * self.nodes.size))
        last = self.elements - 1
        hits = np.arange(xs.size)
        for side in ("left", "right"):
            e = np.clip(np.searchsorted(self.nodes, xs, side=side) - 1, 0, last)
            L = self._length[e]
            xi = (xs - self.nodes[e]) / L
            vals = shape_functions(xi, L, self._phi[e], order)  # (nx, 4)
            cols = self.DOF_PER_NODE * e[:, None] + np.arange(4)[None, :]
            np.add.at(rows, (np.broadcast_to(hits[:, None], cols.shape), cols), 0.5 * vals)
        return rows

    def bending_stiffness_at(self, x: ArrayLike) -> NDArray[np.float64]:
        """Local EI [N m^2] at ``x`` (with the stiffness losses; averaged at span ends)."""
        xs = np.atleast_1d(np.asarray(x, dtype=float)).reshape(-1)
        last = self.elements - 1
        f = np.zeros(xs.size)
        for side in ("left", "right"):
            e = np.clip(np.searchsorted(self.nodes, xs, side=side) - 1, 0, last)
            f += 0.5 * self.element_ei_factor[e]
        return np.asarray(self.wheelset.bending_stiffness * f)

    def moment_frf(
        self, freqs_hz: ArrayLike, x: ArrayLike, load: str | tuple[float, float] | ArrayLike
    ) -> NDArray[np.complex128]:
        """Bending moment EI w'' per force [N m / N] at ``x``, with the local EI."""
        scale = self.bending_stiffness_at(x) / self.wheelset.bending_stiffness
        return np.asarray(super().moment_frf(freqs_hz, x, load) * scale[None, :])

    def bending_moment_profile(
        self, x: ArrayLike, load: str | tuple[float, float] | ArrayLike, freq_hz: float = 0.0
    ) -> NDArray[np.complex128]:
        """Bending moment EI w'' [N m] along ``x`` for a unit load, with the local EI."""
        scale = self.bending_stiffness_at(x) / self.wheelset.bending_stiffness
        return np.asarray(super().bending_moment_profile(x, load, freq_hz) * scale)
