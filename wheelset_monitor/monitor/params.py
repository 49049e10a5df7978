"""The FRF monitor node's parameters (one table) and the one function that builds its monitor.

:data:`PARAMETERS` are the node's own parameters besides ``wheelset.*``, ``model.*`` and the
pipeline's (:data:`wheelset_monitor.monitor.pipeline.PARAMETERS`); :data:`SCHEMA` is everything
the node declares. :func:`monitor_settings` validates a flat mapping of values into
:class:`MonitorSettings`; :func:`build_frf_monitor` builds the :class:`FrfMonitor` (aligner,
pipeline, status rules) of those settings. The live node and the offline replay both call
these two, so they run the same monitor from the same validated values.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..config.params import (
    AUTOSTART,
    MODEL_PARAMETERS,
    QOS_DEPTH,
    WHEELSET_PARAMETERS,
    WheelsetParams,
    split_sections,
)
from ..config.schema import Param, Relation, Schema
from ..errors import ParameterError, WheelsetMonitorError
from ..model.base import usable_model
from ..model.modal import WheelsetModel
from .oma import PARAMETERS as OMA_PARAMETERS
from .oma import OutputOnlyPipeline, oma_config
from .pipeline import PARAMETERS as PIPELINE_PARAMETERS
from .pipeline import FrfMonitorParams, FrfMonitorPipeline
from .status import FrfMonitor

__all__ = [
    "PARAMETERS",
    "RELATIONS",
    "SCHEMA",
    "MonitorSettings",
    "build_frf_monitor",
    "monitor_settings",
]

_FLOOR = "more often costs a core for nothing"

#: The FRF monitor node's own parameters (besides wheelset.*, model.* and the pipeline's).
PARAMETERS = Schema(
    (
        Param(
            "align_tolerance_s",
            0.0,
            "s",
            "stamps of one sample closer than this pair; 0 = 0.25 / sample_rate_hz",
            lo=0.0,
            hi=1.0,
        ),
        Param(
            "align_horizon_s",
            2.0,
            "s",
            "how long an unpaired sample waits (data time; keep it above a batch's duration)",
            lo=0.0,
            lo_open=True,
            hi=600.0,
            why_hi="memory: samples held that long",
        ),
        Param(
            "diagnostics_period_s",
            1.0,
            "s",
            "period of /diagnostics (node clock)",
            lo=0.01,
            hi=1.0,
            why_lo=_FLOOR,
            why_hi="/diagnostics at least once a second",
        ),
        Param(
            "frf_period_s",
            1.0,
            "s",
            "period of frf/estimate (node clock)",
            lo=0.01,
            hi=3600.0,
            why_lo=_FLOOR,
        ),
        Param(
            "input_period_s",
            0.5,
            "s",
            "the batch topics and the conditions are taken in blocks at most this often (steady "
            "clock): an input waits up to one period, each block costs about 0.2 ms of CPU",
            lo=0.01,
            hi=1.0,
            why_lo=_FLOOR,
            why_hi="a fit is every 2 s hop: input later than that delays it",
            read_only=True,
        ),
        Param(
            "stale_after_s",
            3.0,
            "s",
            "no input for this long: STALE (node clock)",
            lo=0.0,
            lo_open=True,
            hi=3600.0,
        ),
        Param(
            "monitor.state_file",
            "",
            "",
            "file the FRF state (averages, last estimates, raised levels) is kept in and resumed "
            "from after a restart of the same wheelset and parameters; empty = off",
            kind="text",
            read_only=True,
        ),
        Param(
            "monitor.state_period_s",
            10.0,
            "s",
            "period of writing the state file (node clock; also written at shutdown)",
            lo=0.1,
            hi=3600.0,
            why_lo="a file write that often costs disk and a core for nothing",
        ),
        QOS_DEPTH,
        AUTOSTART,
    )
)

#: The orders between the FRF monitor's parameters (each row's own range is in its row; the
#: detector's thresholds are ordered in their own table, ``monitor.tables.DETECTOR_RELATIONS``).
RELATIONS = (
    Relation("frf.segment_s", "frf.memory_s", strict=False),
    Relation("frf.fmin_hz", "frf.fmax_hz"),
    Relation("monitor.confirm_k", "monitor.confirm_n", strict=False),
)

#: Every parameter the FRF monitor node declares.
SCHEMA = Schema(
    WHEELSET_PARAMETERS,
    MODEL_PARAMETERS,
    PIPELINE_PARAMETERS,
    PARAMETERS,
    OMA_PARAMETERS,
    relations=RELATIONS,
)


@dataclass(frozen=True)
class MonitorSettings:
    """Validated parameters of the FRF monitor node (``align_tolerance_s`` resolved): the
    pipeline's, and the node's own as typed fields; ``values`` (and ``settings[name]``) has
    every parameter by its dotted name."""

    pipeline: FrfMonitorParams
    align_tolerance_s: float
    values: Mapping[str, Any]
    align_horizon_s: float
    stale_after_s: float
    diagnostics_period_s: float
    frf_period_s: float
    input_period_s: float
    qos_depth: int
    method: str
    baseline_report: str
    state_file: str
    state_period_s: float

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    @property
    def wheelset(self) -> WheelsetParams:
        return self.pipeline.wheelset


def monitor_settings(
    flat: Mapping[str, Any],
    *,
    sample_rate_hz: float | None = None,
    model: WheelsetModel | None = None,
) -> MonitorSettings:
    """Validate ``flat`` (dotted names; missing ones take their defaults, others are ignored).

    ``sample_rate_hz`` replaces the parameter (the replay's rate measured from the bag);
    ``model``: the built model for the priors (built from ``wheelset.*``/``model.*`` if None).
    Raises :class:`ParameterError` naming the parameter and the value.
    """
    values = SCHEMA.validate(flat)
    if sample_rate_hz is not None:
        values["sample_rate_hz"] = SCHEMA["sample_rate_hz"].check(float(sample_rate_hz))
    ws, mp = split_sections(
        {k: v for k, v in values.items() if k.startswith(("wheelset.", "model."))}
    )
    with usable_model():
        params = FrfMonitorParams.from_flat(values, ws, mp, model)
    fs = float(values["sample_rate_hz"])
    tol = float(values["align_tolerance_s"]) or 0.25 / fs
    if not tol < 0.5 / fs:
        raise ParameterError(
            f"parameter align_tolerance_s: must be below half the sample interval "
            f"({0.5 / fs:g} s), got {tol:g}"
        )
    if not values["align_horizon_s"] > tol:
        raise ParameterError(
            f"parameter align_horizon_s: must be > align_tolerance_s ({tol:g} s), got "
            f"{values['align_horizon_s']:g}"
        )
    settings = MonitorSettings(
        params,
        tol,
        values,
        align_horizon_s=float(values["align_horizon_s"]),
        stale_after_s=float(values["stale_after_s"]),
        diagnostics_period_s=float(values["diagnostics_period_s"]),
        frf_period_s=float(values["frf_period_s"]),
        input_period_s=float(values["input_period_s"]),
        qos_depth=int(values["qos_depth"]),
        method=str(values["monitor.method"]),
        baseline_report=str(values["monitor.baseline_report"] or ""),
        state_file=str(values["monitor.state_file"]),
        state_period_s=float(values["monitor.state_period_s"]),
    )
    _output_only_config(settings)  # oma.* and the Welch settings together (issue 11)
    return settings


def _output_only_config(settings: MonitorSettings, recorded: bool = False) -> Any:
    """The output-only settings; ``recorded`` (a replay or fleet run) with ``oma.record_average``
    "whole": averaged linearly over the whole record (issue 20: a recorded run is judged on all
    its data; the live node keeps ``frf.averaging`` / ``frf.memory_s`` to follow a change)."""
    frf = settings.pipeline.frf
    welch = {
        k: getattr(frf, k)
        for k in ("segment_s", "overlap", "window", "averaging", "memory_s", "detrend",
                  "fmin_hz", "fmax_hz")
    }  # fmt: skip
    if recorded and settings.values.get("oma.record_average", "whole") == "whole":
        welch["averaging"] = "linear"
    radius = float(getattr(settings.pipeline.wheelset, "wheel_radius", 0.0))
    return oma_config(frf.sample_rate_hz, welch, settings.values, radius)


def build_frf_monitor(settings: MonitorSettings, recorded: bool = False) -> FrfMonitor:
    """The :class:`FrfMonitor` of ``settings`` (the node's and, with ``recorded``, the replay's:
    the output-only average of a recorded run, :func:`_output_only_config`)."""
    try:
        pipeline = FrfMonitorPipeline(settings.pipeline)
    except WheelsetMonitorError:
        raise
    except (ArithmeticError, ValueError, MemoryError) as err:
        raise ParameterError(
            f"parameters frf.*/tracker.*: no usable FRF monitor ({type(err).__name__}: {err})"
        ) from None
    # The output-only method (issue 11): forced, or in "auto" until forces are seen.
    method = settings.method
    baseline_method = settings.pipeline.baseline_method  # read with the baselines, once
    oma = None
    if method != "frf":
        p = settings.pipeline
        oma = OutputOnlyPipeline(
            _output_only_config(settings, recorded), p.priors, p.tracker, p.baselines,
            p.detector,
            p.update_period_s, baseline_method, pipeline.whirl.model_pairs,
        )  # fmt: skip
    return FrfMonitor(
        pipeline,
        settings.align_tolerance_s,
        settings.align_horizon_s,
        settings.stale_after_s,
        oma=oma,
        method=method,
        baseline_method=baseline_method,
    )
