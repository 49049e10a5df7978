"""The deflection node's parameters besides ``wheelset.*`` and ``model.*``: one row each (default,
unit, range, description; :class:`~wheelset_monitor.config.schema.Param`). The options of the
integrator and the pipeline take their defaults and checks from these rows."""

from __future__ import annotations

import numpy as np

from ..config.params import QOS_DEPTH, WHEELSET_PARAMETERS
from ..config.schema import Param, Relation, Schema
from ..signals.guard import LIMIT_PARAMETERS, LIMIT_RELATIONS

__all__ = ["GAP_ABOVE_INTERVAL", "HORIZON_ABOVE_TOLERANCE", "PARAMETERS", "RELATIONS"]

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
        *LIMIT_PARAMETERS,
        QOS_DEPTH,
    )
)

#: The orders between them (each row's own range is in its row).
GAP_ABOVE_INTERVAL = Relation("limits.min_interval_s", "gap_limit_s")
HORIZON_ABOVE_TOLERANCE = Relation("pair_tolerance_s", "pair_horizon_s")
RELATIONS = (GAP_ABOVE_INTERVAL, HORIZON_ABOVE_TOLERANCE, *LIMIT_RELATIONS)
