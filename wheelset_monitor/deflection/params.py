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
    AUTOSTART,
    MODEL_PARAMETERS,
    QOS_DEPTH,
    WHEELSET_PARAMETERS,
    split_sections,
)
from ..config.schema import Param, Schema
from ..errors import ParameterError
from ..model.base import usable_model
from ..signals.guard import SignalLimits
from . import DeflectionOptions, DeflectionPipeline, IntegratorOptions

__all__ = ["PARAMETERS", "SCHEMA", "DeflectionSettings", "build_deflection", "deflection_settings"]

_AXLE = WHEELSET_PARAMETERS["wheelset.axle_length"].default

#: The deflection node's parameters besides ``wheelset.*`` and ``model.*``.
PARAMETERS = Schema(
    (
        Param(
            "pair_tolerance_s",
            1e-4,
            "s",
            "left/right stamps closer than this pair",
            lo=0.0,
            lo_open=True,
            hi=1.0,
        ),
        Param(
            "pair_horizon_s",
            0.5,
            "s",
            "how long an unpaired sample waits",
            lo=0.0,
            lo_open=True,
            hi=600.0,
            why_hi="memory: samples held that long",
        ),
        Param(
            "gap_limit_s",
            0.005,
            "s",
            "a longer interval resets the integrator",
            lo=0.0,
            lo_open=True,
            hi=10.0,
        ),
        Param(
            "interval_tolerance",
            0.1,
            "1",
            "accepted interval jitter, relative",
            lo=0.0,
            lo_open=True,
            hi=0.5,
            hi_open=True,
        ),
        Param(
            "jump_confirm_s",
            1.0,
            "s",
            "a jump back in time resets the integrator once the new times went on this long",
            lo=0.0,
            lo_open=True,
            hi=600.0,
            why_hi="memory: samples held that long",
        ),
        Param(
            "rigid_highpass_hz",
            0.2,
            "Hz",
            "corner of the rigid-body high-pass (total outputs)",
            lo=1e-3,
            hi=10.0,
            hi_open=True,
            why_lo="a slower high-pass would take hours to settle",
        ),
        Param(
            "rigid_highpass_damping",
            0.125,
            "1",
            "damping of each high-pass section",
            lo=0.0,
            lo_open=True,
            hi=1.0,
            hi_open=True,
        ),
        Param(
            "profile_stations",
            tuple(round(float(x), 6) for x in np.linspace(0.0, _AXLE, 21)),
            "m",
            "axle stations of deflection/profile, x from the gear end",
            kind="numbers",
        ),
        Param(
            "profile_rate_hz",
            10.0,
            "Hz",
            "profiles per second of data time (0 = no profile)",
            lo=0.0,
            hi=1000.0,
        ),
        Param(
            "diagnostics_period_s",
            1.0,
            "s",
            "period of /diagnostics",
            lo=0.01,
            hi=3600.0,
            why_lo="more often costs a core for nothing",
        ),
        Param(
            "flush_period_s",
            0.005,
            "s",
            "per-sample input is processed as it arrives, at most this often (steady clock)",
            lo=1e-3,
            hi=1.0,
            why_lo="more often costs a core for nothing",
            read_only=True,
        ),
        Param(
            "stale_after_s",
            3.0,
            "s",
            "no input for this long: STALE",
            lo=0.0,
            lo_open=True,
            hi=3600.0,
        ),
        Param(
            "limits.max_abs_force_n",
            2e6,
            "N",
            "a wheel force of larger magnitude is rejected (implausible)",
            lo=0.0,
            lo_open=True,
            hi=1e12,
        ),
        Param(
            "limits.min_interval_s",
            2e-5,
            "s",
            "a stamp closer than this to the last is rejected (too_close)",
            lo=1e-9,
            hi=1e-3,
        ),
        Param(
            "limits.stamp_min_s",
            0.0,
            "s",
            "earlier stamps are rejected (stamp_range)",
            lo=-(2.0**31),
            hi=2.0**31,
        ),
        Param(
            "limits.stamp_max_s",
            float(2**31 - 1),
            "s",
            "later stamps are rejected (stamp_range)",
            lo=-(2.0**31),
            hi=2.0**31,
        ),
        QOS_DEPTH,
        AUTOSTART,
    )
)

#: Every parameter the deflection node declares.
SCHEMA = Schema(WHEELSET_PARAMETERS, MODEL_PARAMETERS, PARAMETERS)


@dataclass(frozen=True)
class DeflectionSettings:
    """Validated parameters of the deflection node: the pipeline's parts and all values."""

    wheelset: Any  # WheelsetParams
    model: Any  # ModelParams
    options: DeflectionOptions
    values: Mapping[str, Any]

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
    return DeflectionSettings(ws, mp, options, values)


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
