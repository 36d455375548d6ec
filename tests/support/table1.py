"""Table 1 (seed), one controller design and cached loops on it, for every test module.

Designing the lag-lead takes a few root solves and a loop build a few milliseconds;
every module reuses the one parameter set, the one design and each loop through these
cached builders (the session fixtures ``table1`` and ``design`` of tests/conftest.py
return the same objects). Everything here is immutable.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from mesg.loop import Loop, LoopOptions
from mesg.params import GyroParams, load_params

OUTPUTS = ("pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y")

# Seed Table 1, for arithmetic independent of mesg.params.
JZ, JE, RPM, C = 1.43e-12, 7.17e-13, 1.2e4, 4.21e-11
KV, KA, KS, KN = 1.94e-9, 2.54, 590.0, 3.36e-6
DAC_LIMIT_V = 1.25
OMEGA = RPM * 2.0 * math.pi / 60.0
H = JZ * OMEGA
SCALE_V_PER_RAD_S = H / KV
RANGE_RAD_S = KA * DAC_LIMIT_V * KV / H


@functools.cache
def table1() -> GyroParams:
    return load_params()


@functools.cache
def table1_design():
    return Loop.build(table1()).design


def table1_loop(configuration: str = "full", formulation: str = "rigid-body",
                **options) -> Loop:
    """A loop on Table 1 with the shared design (one build per set of options); the
    seed's D unless ``inner`` is given (the seed loop's exact properties are checked on
    it; the damped D has its own tests)."""
    options.setdefault("inner", "seed")
    return _loop(configuration, formulation, tuple(sorted(options.items())))


@functools.cache
def _loop(configuration: str, formulation: str, options: tuple) -> Loop:
    return Loop.build(table1(), LoopOptions(configuration, formulation, **dict(options)),
                      design=table1_design())


def relative_error(measured, expected) -> float:
    measured, expected = np.asarray(measured), np.asarray(expected)
    return float(np.max(np.abs(measured - expected) / np.abs(expected)))
