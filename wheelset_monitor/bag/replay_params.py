"""What a replay is asked to do (:class:`ReplayOptions`) and the parameters of its two
pipelines, validated as the nodes validate theirs: the YAML sections of the deflection and the
FRF monitor node (``--params FILE``), the overrides (``--set KEY=VALUE``, refused when they name
no parameter of either node) and ``--baseline``."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..config.params import (
    ModelParams,
    WheelsetParams,
    apply_overrides,
    default_parameters,
    load_parameter_file,
)
from ..config.schema import refuse_unknown
from ..deflection.params import SCHEMA as DEFLECTION_SCHEMA
from ..deflection.params import DeflectionSettings, deflection_settings
from ..errors import ParameterError
from ..monitor.params import SCHEMA as MONITOR_SCHEMA
from ..monitor.params import MonitorSettings, monitor_settings

__all__ = [
    "DEFLECTION_NODE",
    "FRF_NODE",
    "PipelineParams",
    "ReplayOptions",
    "frf_parameter_set",
    "pipeline_params",
]

#: Node names whose YAML sections apply (as ``load_parameter_file(path, node_name)`` does).
DEFLECTION_NODE = "deflection"
FRF_NODE = "frf_monitor"


@dataclass(frozen=True)
class ReplayOptions:
    """What :func:`replay` does. ``overrides``: ``KEY=VALUE`` items (both pipelines).
    ``out_dir`` None in :func:`replay_bag`: nothing is written (the report only)."""

    params_file: str | None = None
    overrides: tuple[str, ...] = ()
    baseline: str | None = None
    storage: str | None = None
    topics: Mapping[str, str] = field(default_factory=dict)
    namespace: str | None = None
    plots: bool = True
    progress: bool = False


@dataclass(frozen=True)
class PipelineParams:
    """Validated parameters of both pipelines (from the YAML sections and the overrides):
    the deflection node's settings and the FRF monitor's flat values (validated again with
    the bag's sample rate by :func:`frf_parameter_set`)."""

    deflection: DeflectionSettings
    frf_values: Mapping[str, Any]
    sample_rate_given: bool

    @property
    def wheelset(self) -> WheelsetParams:
        return self.deflection.wheelset

    @property
    def model(self) -> ModelParams:
        return self.deflection.model


def _flat(path: str | None, node: str, overrides: Sequence[str]) -> dict[str, Any]:
    flat = (
        load_parameter_file(path, node, readers=(DEFLECTION_NODE, FRF_NODE))
        if path is not None
        else default_parameters(node)
    )
    known = (*DEFLECTION_SCHEMA.names, *MONITOR_SCHEMA.names)
    if path is not None:
        refuse_unknown(flat, known, f"in {path}")
    for text in overrides:
        refuse_unknown([text.split("=", 1)[0].strip()], known, f"in --set {text}")
    return apply_overrides(flat, list(overrides))


def _one_wheelset(flat_d: dict[str, Any], flat_f: dict[str, Any], path: str | None) -> None:
    """A replay is one wheelset: the ``wheelset.*`` and ``model.*`` values of both pipelines
    are made one (the report's ``wheelset.id`` and both fits' physics). A value set in one
    node's section only (the other has the default) applies to both; set to two different
    values it is refused naming the key (the nodes may each read their own section)."""
    default: dict[str, Any] | None = None  # read only when two values differ
    for key in sorted(set(flat_d) | set(flat_f)):
        if not key.startswith(("wheelset.", "model.")):
            continue
        if key not in flat_d or key not in flat_f:  # given for one: for both
            flat_d.setdefault(key, flat_f.get(key))
            flat_f.setdefault(key, flat_d.get(key))
            continue
        if flat_d[key] == flat_f[key]:
            continue
        if default is None:
            default = default_parameters(DEFLECTION_NODE)
        if flat_d[key] == default.get(key):
            flat_d[key] = flat_f[key]
        elif flat_f[key] == default.get(key):
            flat_f[key] = flat_d[key]
        else:
            raise ParameterError(
                f"parameter file {path}: {key} differs between the sections of "
                f"{DEFLECTION_NODE} and {FRF_NODE} ({flat_d[key]!r} vs {flat_f[key]!r}); a "
                "replay is one wheelset: give it once (under /**)"
            )


def pipeline_params(options: ReplayOptions) -> PipelineParams:
    """Parameters of both pipelines, validated as the nodes validate theirs (the same
    functions, :func:`deflection_settings` and :func:`monitor_settings`)."""
    flat_d = _flat(options.params_file, DEFLECTION_NODE, options.overrides)
    flat_f = _flat(options.params_file, FRF_NODE, options.overrides)
    _one_wheelset(flat_d, flat_f, options.params_file)
    if options.baseline:
        flat_f["monitor.baseline_report"] = str(options.baseline)
    return PipelineParams(deflection_settings(flat_d), flat_f, "sample_rate_hz" in flat_f)


def frf_parameter_set(
    params: PipelineParams, sample_rate_hz: float | None = None
) -> MonitorSettings:
    """The FRF monitor's validated settings (``sample_rate_hz`` replaces the parameter's)."""
    return monitor_settings(params.frf_values, sample_rate_hz=sample_rate_hz)
