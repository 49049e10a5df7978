"""Diagnosis: from the two modes' shifts to where along the axle a crack is and how deep.

The numerical core (no ROS, no bags): :mod:`.forward` (the shift table of the finite-element
reference with the open crack's compliance), :mod:`.inverse` (the grid posterior and the
verdict), :mod:`.report` (from report.json's modes, the replay's hook). The plot is
:mod:`.plots` (matplotlib, imported on use). docs/crack.md describes the method.
"""

from .forward import MODES, ShiftTable, shift_table
from .inverse import VERDICTS, Candidate, Diagnosis, DiagnosisConfig, ModeShift, diagnose

__all__ = [
    "MODES",
    "VERDICTS",
    "Candidate",
    "Diagnosis",
    "DiagnosisConfig",
    "ModeShift",
    "ShiftTable",
    "diagnose",
    "shift_table",
]
