"""mesg: design, simulate and verify the torque-rebalance loop of dual-axis
spinning-rotor gyroscopes.

The embedded default is the micromachined electrostatically suspended gyroscope of
Sun, Wang, Li and He (Sensors 2016, 16, 1747). Typical use::

    import numpy as np
    import mesg

    plant = mesg.load_params()                       # seed Table 1
    loop = mesg.Loop.build(plant, mesg.LoopOptions("inner", "rigid-body"))
    frf = mesg.closed_loop_frf(loop, np.geomspace(1, 1e3, 500))
    coupling = frf.path("excite_x", "pos_y")
"""

import os

# mesg's matrices are small (a few dozen states): a multi-threaded BLAS spends more time
# waking its threads than computing (a digital-loop build measured 80 ms with OpenBLAS's
# default threads on a 2-core machine, 2 ms with one). Effective only when mesg is
# imported before numpy (the command line); a user's own setting wins.
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

__version__ = "0.1.0"

from mesg.blocks import (  # noqa: E402
    Controller,
    ControllerDesign,
    Formulation,
    InnerDecoupler,
    OuterDecoupler,
    design_controller,
)
from mesg.loop import (  # noqa: E402
    INPUTS,
    OUTPUTS,
    Configuration,
    Loop,
    LoopOptions,
    closed_loop_frf,
    loop_return_ratio,
    loop_statespace,
)
from mesg.params import GyroParams, derived, load_params  # noqa: E402
from mesg.response import FrequencyResponse, db  # noqa: E402
from mesg.stability import StabilityReport, stability  # noqa: E402

__all__ = [
    "INPUTS", "OUTPUTS", "Configuration", "Controller", "ControllerDesign", "Formulation",
    "InnerDecoupler",
    "FrequencyResponse", "GyroParams", "Loop", "LoopOptions", "OuterDecoupler",
    "StabilityReport", "__version__", "closed_loop_frf", "db", "derived",
    "design_controller", "load_params", "loop_return_ratio", "loop_statespace", "stability",
]
