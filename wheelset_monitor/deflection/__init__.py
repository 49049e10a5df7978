"""Deflection: the wheelset's bending deflection integrated from the contact forces.

Import from here (``from ..deflection import DeflectionPipeline``); the modules behind these names
may be split or renamed: ``filters`` (filter design), ``kernel`` (scipy's sosfilt loop, checked),
``integrator`` (the streaming modal integrator), ``pipeline`` (forces in, deflections out).
"""

from .filters import fit_numerator
from .integrator import COUNT_REASONS, ModalIntegrator
from .options import IntegratorOptions
from .pipeline import (
    STATIONS,
    WHEEL_FIELDS,
    DeflectionBlock,
    DeflectionOptions,
    DeflectionPipeline,
    DeflectionProfile,
    batch_labels,
)

__all__ = [
    "COUNT_REASONS",
    "STATIONS",
    "WHEEL_FIELDS",
    "DeflectionBlock",
    "DeflectionOptions",
    "DeflectionPipeline",
    "DeflectionProfile",
    "IntegratorOptions",
    "ModalIntegrator",
    "batch_labels",
    "fit_numerator",
]
