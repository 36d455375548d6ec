"""Parameter sets of the gyroscope and its rebalance electronics.

An immutable :class:`GyroParams` holds the rotor, the electronics and the controller
specification; :func:`load_params` reads the embedded default (the seed's Table 1) and
applies a user's TOML file over it; :func:`derived` computes the quantities that follow
from a set (H, lambda, Kc, nutation frequency, scale factor, measuring range).
"""

from mesg.params.derived import Derived, derived
from mesg.params.loading import (
    DEFAULT_PARAMS_FILE,
    load_params,
    parameter_units,
    params_from_mapping,
)
from mesg.params.model import ControllerSpec, Electronics, GyroParams, Rotor

__all__ = [
    "DEFAULT_PARAMS_FILE",
    "ControllerSpec",
    "Derived",
    "Electronics",
    "GyroParams",
    "Rotor",
    "derived",
    "load_params",
    "parameter_units",
    "params_from_mapping",
]
