"""Monitor: the 2x2 FRF estimate, the tracking of both modes and the shift detector.

Import from here (``from ..monitor import FrfMonitorPipeline``); the modules behind these names may
be split or renamed.
"""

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
