"""Monitor: the 2x2 FRF estimate, the tracking of both modes and the shift detector.

Import from here (``from ..monitor import FrfMonitorPipeline``); the modules behind these names may
be split or renamed.

The names are imported on first use (PEP 562): importing one submodule does not import
the others (a light user, such as the fleet's client, stays light).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from .frf import FrfConfig, FrfEstimate, FrfEstimator, kind_factor
    from .pipeline import FrfMonitorParams, FrfMonitorPipeline
    from .report import baselines_from_report, read_json_file
    from .tracker import (
        ERROR,
        LEVEL_NAMES,
        OK,
        WARN,
        Baseline,
        DetectorConfig,
        ModeEstimate,
        ModePrior,
        ModeVerdict,
        ResonanceTracker,
        ShiftDetector,
        TrackerConfig,
        fit_mode,
        leakage_kernel,
        sigma_bound_hz,
        window_correlation_factor,
    )

__all__ = [
    "ERROR",
    "LEVEL_NAMES",
    "OK",
    "WARN",
    "Baseline",
    "DetectorConfig",
    "FrfConfig",
    "FrfEstimate",
    "FrfEstimator",
    "FrfMonitorParams",
    "FrfMonitorPipeline",
    "ModeEstimate",
    "ModePrior",
    "ModeVerdict",
    "ResonanceTracker",
    "ShiftDetector",
    "TrackerConfig",
    "baselines_from_report",
    "fit_mode",
    "kind_factor",
    "leakage_kernel",
    "read_json_file",
    "sigma_bound_hz",
    "window_correlation_factor",
]

#: The module of each name but the tracker's (imported on first use).
_WHERE: dict[str, str] = {
    **dict.fromkeys(("FrfConfig", "FrfEstimate", "FrfEstimator", "kind_factor"), ".frf"),
    **dict.fromkeys(("FrfMonitorParams", "FrfMonitorPipeline"), ".pipeline"),
    **dict.fromkeys(("baselines_from_report", "read_json_file"), ".report"),
}


def __getattr__(name: str) -> Any:
    if name not in __all__:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_WHERE.get(name, ".tracker"), __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
