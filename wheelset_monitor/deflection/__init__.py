"""Deflection: the wheelset's bending deflection integrated from the contact forces.

Import from here (``from ..deflection import DeflectionPipeline``); the modules behind these names
may be split or renamed.
"""

from .integrator import (
    COUNT_REASONS,
    STATIONS,
    WHEEL_FIELDS,
    DeflectionBlock,
    DeflectionOptions,
    DeflectionPipeline,
    DeflectionProfile,
    IntegratorOptions,
    ModalIntegrator,
    batch_labels,
    fit_numerator,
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
