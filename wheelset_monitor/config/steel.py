"""Steel's Young's modulus against temperature: the material law of the model (simulation) and
of the monitor's temperature correction of baselines, in one place (without numpy, so the
monitor's baselines need not import the model)."""

from __future__ import annotations

from ..errors import ParameterError
from .params import finite_number

__all__ = ["E_REFERENCE_TEMPERATURE_C", "E_TEMPERATURE_COEFFICIENT", "youngs_modulus_at"]

#: Temperature coefficient of steel's Young's modulus, (dE/dT) / E [1/K]: -0.026 %/K for
#: carbon and low-alloy steels between -50 and +100 C (so the bending frequencies, which go
#: as sqrt(E), move by -0.013 %/K; thermal expansion changes them by +0.0006 %/K, left out).
E_TEMPERATURE_COEFFICIENT = -2.6e-4
#: Temperature [deg C] at which ``wheelset.youngs_modulus`` is given.
E_REFERENCE_TEMPERATURE_C = 20.0


def youngs_modulus_at(youngs_modulus: float, temperature_c: float) -> float:
    """E(T) [Pa] = E (1 + c (T - 20 C)) with c = :data:`E_TEMPERATURE_COEFFICIENT`, ``E`` the
    modulus at :data:`E_REFERENCE_TEMPERATURE_C` and ``temperature_c`` [deg C] in [-100, 300]."""
    e = finite_number("wheelset.youngs_modulus", youngs_modulus)
    t = finite_number("temperature_c", temperature_c)
    if not -100.0 <= t <= 300.0:
        raise ParameterError(f"parameter temperature_c: must be in [-100, 300] C, got {t!r}")
    return e * (1.0 + E_TEMPERATURE_COEFFICIENT * (t - E_REFERENCE_TEMPERATURE_C))
