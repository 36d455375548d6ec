"""The gyros the noise tests run on: Table 1, an anisotropic one and a 30,000 rpm rotor,
and their loops (cached: each is built once per test process)."""

from __future__ import annotations

import functools
import warnings

import mesg
from mesg.errors import MesgWarning
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping


@functools.cache
def gyro(name: str):
    """``table1``, ``anisotropic`` (Je = [7.0e-13, 7.4e-13], Kv = [1.9e-9, 2.0e-9]) or
    ``fast`` (30,000 rpm, Je 9e-13)."""
    if name == "table1":
        return mesg.load_params()
    with warnings.catch_warnings():   # Jz/Je_x = 2.04: beyond a rigid body, still a test
        warnings.simplefilter("ignore", MesgWarning)
        if name == "anisotropic":
            return params_from_mapping({"rotor": {"Je": [7.0e-13, 7.4e-13]},
                                        "electronics": {"Kv": [1.9e-9, 2.0e-9]}})
        if name == "fast":
            return params_from_mapping({"rotor": {"spin_rpm": 30000.0, "Je": 9.0e-13}})
    raise KeyError(name)


#: Loops the propagation and disturbance tests run on: name -> arguments of :func:`loop`.
LOOPS = {
    "table1 full": ("table1",),
    "table1 full seed D": ("table1", "full", "rigid-body", "seed"),
    "table1 full paper": ("table1", "full", "paper"),
    "table1 plain": ("table1", "plain"),
    "anisotropic full": ("anisotropic",),
    "fast full": ("fast",),
}


@functools.cache
def loop(name: str = "table1", configuration: str = "full", formulation: str = "rigid-body",
         inner: str = "damped", k: float | None = None) -> Loop:
    """The loop of :func:`gyro` ``name`` with these options."""
    return Loop.build(gyro(name), LoopOptions(configuration, formulation, stiffness_comp=k,
                                              inner=inner))
