"""Config: the parameter schema, the validated wheelset/model parameters, parameter files.

Import from here (``from ..config import WheelsetParams``); the modules behind these names may
be split or renamed. The bottom layer: imports nothing else of the package but its errors.
"""

from .params import (
    MODEL_PARAMETERS,
    WHEELSET_PARAMETERS,
    ModelParams,
    WheelsetParams,
    apply_overrides,
    default_config_path,
    default_parameters,
    load_parameter_file,
    split_sections,
)
from .schema import Param, Schema, finite_number, refuse_unknown

__all__ = [
    "MODEL_PARAMETERS",
    "WHEELSET_PARAMETERS",
    "ModelParams",
    "Param",
    "Schema",
    "WheelsetParams",
    "apply_overrides",
    "default_config_path",
    "default_parameters",
    "finite_number",
    "load_parameter_file",
    "refuse_unknown",
    "split_sections",
]
