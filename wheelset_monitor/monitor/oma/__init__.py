"""Output-only (operational) modal tracking: the bending modes from the two wheel accelerations
alone (``monitor.method = "output_only"``; docs/output-only.md, at speed docs/rotation.md).

- :mod:`.spectrum`: the streaming estimate of the 2 x 2 output spectral matrix, wheel-order
  lines from the speed left out line by line;
- :mod:`.lines`: narrow lines in a spectrum (spikes, runs);
- :mod:`.fit`: the fit of one mode or its whirl pair on one band;
- :mod:`.mode`: locating a mode and choosing its band (:func:`fit_output_mode`), tracked from
  the previous update;
- :mod:`.tracker`: every mode of an output spectrum (:class:`OutputOnlyTracker`);
- :mod:`.pipeline`: accelerations and speed in, estimates and verdicts out
  (:class:`OutputOnlyPipeline`).
"""

from .fit import (
    OUTPUT_ONLY,
    OutputModeEstimate,
    OutputWhirlEstimate,
)
from .mode import fit_output_mode
from .pipeline import (
    METHODS,
    PARAMETERS,
    OutputOnlyPipeline,
    check_method,
    oma_config,
)
from .spectrum import OmaConfig, OutputSpectrum, OutputSpectrumEstimator, wheel_order_mask
from .tracker import OutputOnlyTracker

__all__ = [
    "METHODS",
    "OUTPUT_ONLY",
    "PARAMETERS",
    "OmaConfig",
    "OutputModeEstimate",
    "OutputOnlyPipeline",
    "OutputOnlyTracker",
    "OutputSpectrum",
    "OutputSpectrumEstimator",
    "OutputWhirlEstimate",
    "check_method",
    "fit_output_mode",
    "oma_config",
    "wheel_order_mask",
]
