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

The public names below are imported on first use (PEP 562): ``import mesg`` (and so
``mesg --help``) costs nothing until a name is asked for, and the command line imports
only what its subcommand uses.
"""

import os
import sys
import types

# mesg's matrices are small (a few dozen states): a multi-threaded BLAS spends more time
# waking its threads than computing (a digital-loop build measured 80 ms with OpenBLAS's
# default threads on a 2-core machine, 2 ms with one). Effective only when mesg is
# imported before numpy (the command line); a user's own setting wins.
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

__version__ = "0.1.0"

#: Public name -> the module it lives in (imported on first access).
_LAZY = {
    "Controller": "mesg.blocks",
    "ControllerDesign": "mesg.blocks",
    "Formulation": "mesg.blocks",
    "InnerDecoupler": "mesg.blocks",
    "OuterDecoupler": "mesg.blocks",
    "design_controller": "mesg.blocks",
    "INPUTS": "mesg.loop",
    "OUTPUTS": "mesg.loop",
    "Configuration": "mesg.loop",
    "Loop": "mesg.loop",
    "LoopOptions": "mesg.loop",
    "closed_loop_frf": "mesg.loop",
    "loop_return_ratio": "mesg.loop",
    "loop_statespace": "mesg.loop",
    "GyroParams": "mesg.params",
    "derived": "mesg.params",
    "load_params": "mesg.params",
    "FrequencyResponse": "mesg.response",
    "db": "mesg.response",
    "StabilityReport": "mesg.stability",
    "stability": "mesg.stability",
}

__all__ = [
    "INPUTS", "OUTPUTS", "Configuration", "Controller", "ControllerDesign", "Formulation",
    "InnerDecoupler",
    "FrequencyResponse", "GyroParams", "Loop", "LoopOptions", "OuterDecoupler",
    "StabilityReport", "__version__", "closed_loop_frf", "db", "derived",
    "design_controller", "load_params", "loop_return_ratio", "loop_statespace", "stability",
]


def __getattr__(name: str):
    """Import a public name on first access (PEP 562) and keep it in the module."""
    module_name = _LAZY.get(name)
    if module_name is None:
        raise AttributeError(f"module 'mesg' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


class _Package(types.ModuleType):
    """``mesg`` itself. ``stability`` names both a public function and a submodule;
    importing the submodule binds the package attribute to the module, which would hide
    the function once anything imported :mod:`mesg.stability`. As with the former eager
    imports, ``mesg.stability`` stays the function."""

    @property
    def stability(self):  # noqa: D102 - the function mesg.stability.stability
        from mesg.stability import stability

        return stability

    @stability.setter
    def stability(self, value) -> None:
        pass  # the import system binding the submodule: the function keeps the name


sys.modules[__name__].__class__ = _Package
