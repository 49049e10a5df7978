"""The turning wheelset the whirl tests share: the 060EA model (assumed modes, 2 elastic modes),
its rotor, the model's whirl pairs, the priors of the two modes and the FRF / output-only
configurations, and the FRF estimate of a simulated run at a speed."""

from __future__ import annotations

from wheelset_monitor.config.params import ModelParams, WheelsetParams
from wheelset_monitor.model.modal import build_model
from wheelset_monitor.model.rotor import RotatingWheelset, kmh
from wheelset_monitor.model.simulate import SimulatedRun, SimulationSpec, simulate
from wheelset_monitor.monitor.frf import FrfConfig, FrfEstimate, FrfEstimator
from wheelset_monitor.monitor.oma import OmaConfig
from wheelset_monitor.monitor.pairs import ModelPairs
from wheelset_monitor.monitor.tracker import ModePrior, ResonanceTracker

WS, MP = WheelsetParams(), ModelParams()
MODEL = build_model(WS, MP)
ROTOR = RotatingWheelset(MODEL)
FN = MODEL.natural_frequencies_hz[:2]  # 89.53, 191.33 Hz at rest
PRIORS = [ModePrior(f"mode_{i + 1}", float(FN[i]), 0.02) for i in range(2)]
PAIRS = ModelPairs(WS, MP, 2)
FRF_CFG = FrfConfig(2000.0, averaging="linear")
OMA_CFG = OmaConfig(sample_rate_hz=2000.0, averaging="linear", wheel_radius_m=0.625)


def frf_tracker() -> ResonanceTracker:
    """A resonance tracker of the two modes on FRF_CFG's lines."""
    return ResonanceTracker(PRIORS, nperseg=FRF_CFG.nperseg, sample_rate_hz=FRF_CFG.sample_rate_hz)


def frf_estimate(run: SimulatedRun) -> FrfEstimate:
    """The FRF estimate (FRF_CFG) of a whole simulated run."""
    est = FrfEstimator(FRF_CFG)
    est.push(run.t, run.forces, run.accelerations)
    e = est.estimate()
    assert e is not None
    return e


def run_at(
    speed_kmh: float,
    seed: int,
    duration_s: float = 60.0,
    mode_scale: dict[int, float] | None = None,
    snr_db: float | None = 20.0,
) -> SimulatedRun:
    """A simulated run (forces and accelerations, no kinematics) at ``speed_kmh``."""
    sim = SimulationSpec(
        duration_s=duration_s,
        seed=seed,
        speed_mps=kmh(speed_kmh),
        mode_scale=mode_scale or {},
        snr_db=snr_db,
    )
    return simulate(MODEL, sim, kinematics=False)
