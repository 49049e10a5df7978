"""The forward model of the diagnosis: each mode's shift [%] for a crack at every position and
depth of a grid, from the finite-element reference with the crack's rotational compliance.

:func:`shift_table` computes it once per wheelset (cached): the intact finite-element model
(60 elements, converged to 0.001 Hz for the two modes) and, per position, the kink-Ritz
reduction of :class:`wheelset_monitor.model.crack.KinkRitz` for all depths at once (about a
second for 210 positions x 90 depths). The relative shifts do not depend on E (the compliance
scales as 1/E like the beam's flexibility), so the table holds at any temperature.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ..config.params import WheelsetParams, with_changes
from ..model.crack import MAX_DEPTH_RATIO, KinkRitz, crack_compliance
from ..model.fe import FiniteElementModel

__all__ = ["MODES", "ShiftTable", "shift_table"]

#: The modes the diagnosis uses, in the order of the table's last axis.
MODES: tuple[str, str] = ("mode_1", "mode_2")


@dataclass(frozen=True)
class ShiftTable:
    """``shifts_percent[i, j, k]``: shift [%] of mode k for a crack at ``positions_m[i]`` of
    depth ``depths[j]`` (a/D); ``intact_hz`` the intact model's two frequencies."""

    wheelset: WheelsetParams
    positions_m: NDArray[np.float64]
    depths: NDArray[np.float64]
    shifts_percent: NDArray[np.float64]
    intact_hz: NDArray[np.float64]

    @property
    def position_step_m(self) -> float:
        return float(self.positions_m[1] - self.positions_m[0])


def shift_table(
    wheelset: WheelsetParams,
    position_step_m: float = 0.01,
    depth_step: float = 0.005,
    elements: int = 60,
) -> ShiftTable:
    """The table of :class:`ShiftTable` for ``wheelset`` (positions every ``position_step_m``
    strictly inside the axle, depths every ``depth_step`` up to 0.45). Cached per wheelset;
    E does not change the relative shifts, so wheelsets differing in E alone share one."""
    canonical = with_changes(wheelset, youngs_modulus=WheelsetParams().youngs_modulus)
    return _shift_table(canonical, float(position_step_m), float(depth_step), int(elements))


@lru_cache(maxsize=8)
def _shift_table(
    wheelset: WheelsetParams, position_step_m: float, depth_step: float, elements: int
) -> ShiftTable:
    length = wheelset.axle_length
    n = max(round(length / position_step_m), 4)
    positions = np.asarray((np.arange(n) + 0.5) * (length / n), dtype=np.float64)
    depths = np.arange(depth_step, 0.45 + 1e-9, depth_step)
    depths = np.asarray(depths[depths < MAX_DEPTH_RATIO], dtype=np.float64)
    base = FiniteElementModel(wheelset, elements=elements)
    ritz = KinkRitz(base, modes=16)
    intact = base.natural_frequencies_hz[:2]
    comp = np.array(
        [crack_compliance(d, wheelset.axle_diameter, wheelset.youngs_modulus) for d in depths]
    )
    shifts = np.empty((positions.size, depths.size, 2))
    for i, x in enumerate(positions):
        shifts[i] = 100.0 * (ritz.frequencies_hz(float(x), comp) / intact[None, :] - 1.0)
    return ShiftTable(wheelset, positions, depths, shifts, np.asarray(intact))
