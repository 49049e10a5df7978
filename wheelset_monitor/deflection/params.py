"""The deflection node's parameters (one table) and the one function that builds its pipeline.

:data:`PARAMETERS` are the node's own parameters besides ``wheelset.*`` and ``model.*``;
:data:`SCHEMA` is everything the node declares. :func:`deflection_settings` validates a flat
mapping of values (a node's parameters, or a parameter file plus ``--set`` in the replay) into
:class:`DeflectionSettings`; :func:`build_deflection` builds the :class:`DeflectionPipeline` of
those settings. The live node and the offline replay both call these two, so they run the same
pipeline from the same validated values.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config.params import (
    MODEL_PARAMETERS,
    WHEELSET_PARAMETERS,
    ModelParams,
    WheelsetParams,
    split_sections,
)
from ..config.schema import Schema
from ..errors import ParameterError
from ..model.base import usable_model
from ..signals.guard import SignalLimits
from . import DeflectionOptions, DeflectionPipeline, IntegratorOptions
from .schema import PARAMETERS, RELATIONS

__all__ = ["PARAMETERS", "SCHEMA", "DeflectionSettings", "build_deflection", "deflection_settings"]

#: Every parameter the deflection node declares.
SCHEMA = Schema(
    WHEELSET_PARAMETERS,
    MODEL_PARAMETERS,
    PARAMETERS,
    relations=RELATIONS,
)


@dataclass(frozen=True)
class DeflectionSettings:
    """Validated parameters of the deflection node: the pipeline's parts and all values."""

    wheelset: WheelsetParams
    model: ModelParams
    options: DeflectionOptions
    values: Mapping[str, Any]
    stale_after_s: float
    diagnostics_period_s: float
    flush_period_s: float
    qos_depth: int

    def __getitem__(self, name: str) -> Any:
        return self.values[name]


def deflection_settings(flat: Mapping[str, Any]) -> DeflectionSettings:
    """Validate ``flat`` (dotted names; missing ones take their defaults, others are ignored).

    Raises :class:`ParameterError` naming the parameter and the value.
    """
    values = SCHEMA.validate(flat)
    ws, mp = split_sections(
        {k: v for k, v in values.items() if k.startswith(("wheelset.", "model."))}
    )
    rate = float(values["profile_rate_hz"])
    options = DeflectionOptions(
        integrator=IntegratorOptions(
            gap_limit_s=values["gap_limit_s"],
            interval_tolerance=values["interval_tolerance"],
            jump_confirm_s=values["jump_confirm_s"],
            rigid_highpass_hz=values["rigid_highpass_hz"],
            rigid_highpass_damping=values["rigid_highpass_damping"],
            limits=SignalLimits(
                max_abs_force_n=values["limits.max_abs_force_n"],
                min_interval_s=values["limits.min_interval_s"],
                stamp_min_s=values["limits.stamp_min_s"],
                stamp_max_s=values["limits.stamp_max_s"],
            ),
        ),
        pair_tolerance_s=values["pair_tolerance_s"],
        pair_horizon_s=values["pair_horizon_s"],
        profile_stations=tuple(values["profile_stations"]),
        profile_interval_s=1.0 / rate if rate > 0.0 else None,
    )
    return DeflectionSettings(
        ws,
        mp,
        options,
        values,
        stale_after_s=float(values["stale_after_s"]),
        diagnostics_period_s=float(values["diagnostics_period_s"]),
        flush_period_s=float(values["flush_period_s"]),
        qos_depth=int(values["qos_depth"]),
    )


def build_deflection(settings: DeflectionSettings) -> DeflectionPipeline:
    """The :class:`DeflectionPipeline` of ``settings`` (the node's and the replay's).

    Values that pass every range but still give no usable model (a numerical failure of the
    modal analysis) raise :class:`ParameterError` with the reason, never another exception.
    """
    with usable_model():
        pipe = DeflectionPipeline(settings.wheelset, settings.model, settings.options)
    f = pipe.model.natural_frequencies_hz
    if not np.all(np.isfinite(f)) or not all(math.isfinite(x) for x in pipe.profile_x):
        raise ParameterError(
            "parameters wheelset.*/model.*: the model's frequencies are not finite"
        )
    return pipe
