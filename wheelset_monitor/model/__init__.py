"""Model: the wheelset's modal model (assumed modes), its finite-element reference, simulation.

Import from here (``from ..model import build_model``); the modules behind these names may be
split or renamed. The plots (``model.plots``, matplotlib) are not imported here.
"""

from .beam import free_free_beta_l, free_free_mode
from .fe import FiniteElementModel, StiffnessLoss
from .modal import (
    LOAD_CASES,
    AssumedModesModel,
    FrfKind,
    ResonanceSet,
    WheelsetModel,
    build_model,
    load_vector,
    normalise_modes,
)
from .simulate import SimulatedRun, SimulationSpec, fft_response, modal_frf_matrix, simulate

__all__ = [
    "LOAD_CASES",
    "AssumedModesModel",
    "FiniteElementModel",
    "FrfKind",
    "ResonanceSet",
    "SimulatedRun",
    "SimulationSpec",
    "StiffnessLoss",
    "WheelsetModel",
    "build_model",
    "fft_response",
    "free_free_beta_l",
    "free_free_mode",
    "load_vector",
    "modal_frf_matrix",
    "normalise_modes",
    "simulate",
]
