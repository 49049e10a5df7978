"""The paper's assumed-modes model of the driving wheelset, and :func:`build_model`.

:class:`AssumedModesModel` is the paper's method (2 rigid modes and N free-free elastic modes,
matrices from the energies); :mod:`wheelset_monitor.model.fe` gives the finite-element reference
with the same interface (:class:`~wheelset_monitor.model.base.WheelsetModel`, re-exported here).
Both build on :mod:`wheelset_monitor.model.base`; the finite-element module does not import this
one.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..config.params import ModelParams, WheelsetParams
from ..errors import ParameterError
from .base import (
    LOAD_CASES,
    PARTICIPATION_TOL,
    FrfKind,
    ResonanceSet,
    WheelsetModel,
    _modal_sum,
    kind_factor,
    load_vector,
    normalise_modes,
)
from .beam import free_free_beta_l, free_free_mode
from .fe import FiniteElementModel

__all__ = [
    "LOAD_CASES",
    "PARTICIPATION_TOL",
    "AssumedModesModel",
    "FrfKind",
    "ResonanceSet",
    "WheelsetModel",
    "_modal_sum",
    "build_model",
    "kind_factor",
    "load_vector",
    "normalise_modes",
]


class AssumedModesModel(WheelsetModel):
    """The paper's assumed-modes model: q = [w0, theta0, T_1 .. T_N].

    w(x) = w0 + (x - l/2) theta0 + sum_n X_n(x) T_n with X_n the bare free-free modes
    (normalised to int X_n^2 = l). ``model.elastic_modes`` = 2 is the paper's 4-DOF model.
    """

    @cached_property
    def beta_l(self) -> NDArray[np.float64]:
        return free_free_beta_l(self.options.elastic_modes)

    @cached_property
    def _matrices(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        ws = self.wheelset
        length, mbar, ei = ws.axle_length, ws.mass_per_length, ws.bending_stiffness
        n = self.N_RIGID + self.options.elastic_modes
        m = np.zeros((n, n))
        k = np.zeros((n, n))
        # Bare beam: rigid modes orthogonal to the elastic ones, elastic ones mutually.
        m[0, 0] = mbar * length
        m[1, 1] = mbar * length**3 / 12.0
        m[2:, 2:] = np.eye(n - 2) * mbar * length
        k[2:, 2:] = np.diag(ei * (self.beta_l / length) ** 4 * length)
        for xk, mk, jk in ws.bodies():
            phi = self.output_rows([xk], 0)[0]
            dphi = self.output_rows([xk], 1)[0]
            m += mk * np.outer(phi, phi) + jk * np.outer(dphi, dphi)
        return m, k

    @property
    def mass_matrix(self) -> NDArray[np.float64]:
        return self._matrices[0]

    @property
    def stiffness_matrix(self) -> NDArray[np.float64]:
        return self._matrices[1]

    def output_rows(self, x: ArrayLike, derivative: int = 0) -> NDArray[np.float64]:
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        length = self.wheelset.axle_length
        rows = np.zeros((xs.size, self.N_RIGID + self.options.elastic_modes))
        if derivative == 0:
            rows[:, 0] = 1.0
            rows[:, 1] = xs - length / 2.0
        elif derivative == 1:
            rows[:, 1] = 1.0
        elif derivative != 2:
            raise ValueError(f"derivative must be 0, 1 or 2, got {derivative}")
        for i, bl in enumerate(self.beta_l):
            rows[:, self.N_RIGID + i] = free_free_mode(float(bl), length, xs, derivative)
        return rows


def build_model(
    wheelset: WheelsetParams,
    model: ModelParams | None = None,
    fe_elements: int | None = None,
    timoshenko: bool = False,
) -> WheelsetModel:
    """The assumed-modes model, or the finite-element reference with ``fe_elements`` elements."""
    if fe_elements is None:
        if timoshenko:
            raise ParameterError("model: Timoshenko beam needs the finite-element model (--fe N)")
        return AssumedModesModel(wheelset, model)
    return FiniteElementModel(wheelset, model, elements=fe_elements, timoshenko=timoshenko)
