"""Which single-parameter mismatch gives the seed's position-attenuation figures?

The inner loop decouples positions exactly in the ideal continuous model (seed Eq. 12),
so the seed's 16.85 dB (simulated) and 14.36 dB (measured) attenuation at 1 Hz, and its
8.58 dB (measured) at 10 Hz, measure imperfections. This study keeps Gc designed on the
true set and gives one nominal parameter of Kc and D an error at a time, under- and
over-estimated (nominal = true (1 + e), e from :data:`MISMATCH_RANGE`), and asks where
the attenuation excite_x -> pos_y without vs with D reaches the seed's figures.

A hypothesis is evidence only when every loop behind its attenuation is stable: the
loop without D and the loop with D (both carry the mismatched Kc), in the continuous
model and in the DSP (Tustin, mesg's default implementation). Each grid point carries
the continuous verdict, each hypothesis (an error that reproduces a seed figure) all
four (:class:`mesg.guard.LoopStability`). The study costs one compiled FRF at two
frequencies and the eigenvalue-only :func:`mesg.guard.loop_stability` per point.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from mesg.blocks.controller import ControllerDesign
from mesg.digital.model import DigitalOptions
from mesg.errors import MesgWarning
from mesg.guard import DIGITAL, LoopStability, loop_stability
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import GyroParams, params_from_mapping
from mesg.response import position_attenuation_db
from mesg.seed import SEED

MISMATCH_PARAMETERS = ("Je", "C", "H", "lambda", "Kn", "Ks")
MISMATCH_RANGE = (-0.9, 10.0)  # relative error of the nominal searched: -90 % ... +1000 %
SMALLEST_ERROR = 1e-4          # the grid's smallest |error| on either side of 0
GRID_POINTS = 16               # per sign, log-spaced in |error|
SEED_POSITION_ATTENUATION_DB = {  # at 1 Hz (mesg.seed)
    "simulated": SEED["position_attenuation_1hz_simulated_db"].value,
    "measured": SEED["position_attenuation_1hz_measured_db"].value}
SEED_ATTENUATION_10HZ_DB = SEED["position_attenuation_10hz_measured_db"].value  # measured
FIT_TOLERANCE_DB = 1.0  # a hypothesis fits the 10 Hz figure within this


@dataclass(frozen=True)
class Hypothesis:
    """One nominal error that reproduces a seed figure at 1 Hz.

    Attributes
    ----------
    parameter : str
    relative_error : float
        nominal = true (1 + relative_error).
    target : str
        "simulated" (16.85 dB) or "measured" (14.36 dB): the 1 Hz figure it gives.
    attenuation_1hz_db, attenuation_10hz_db : float
        Its position-coupling attenuation at 1 Hz (the target, to the root's
        tolerance) and at 10 Hz (to compare with the measured 8.58 dB).
    stability : tuple of LoopStability
        The loop without D and the loop with D, continuous, then both in the DSP.
    """

    parameter: str
    relative_error: float
    target: str
    attenuation_1hz_db: float
    attenuation_10hz_db: float
    stability: tuple[LoopStability, ...]

    @property
    def stable(self) -> bool:
        """Every loop behind the numbers is stable (continuous and DSP)."""
        return all(s.stable for s in self.stability)

    @property
    def fits_10hz(self) -> bool:
        """Its 10 Hz attenuation is within :data:`FIT_TOLERANCE_DB` of the measured."""
        return abs(self.attenuation_10hz_db - SEED_ATTENUATION_10HZ_DB) <= FIT_TOLERANCE_DB

    @property
    def fits_both(self) -> bool:
        """A stable loop that gives its 1 Hz target and the measured 10 Hz figure."""
        return self.stable and self.fits_10hz

    @property
    def label(self) -> str:
        """E.g. "Kn +44.4 %"."""
        return f"{self.parameter} {100 * self.relative_error:+.3g} %"


@dataclass(frozen=True)
class MismatchResult:
    """Position-coupling attenuation at 1 Hz against one nominal parameter's error.

    Attributes
    ----------
    parameter : str
    relative_error : ndarray
        Errors searched, increasing: under-estimates (< 0), then over-estimates.
    attenuation_db : ndarray
        Attenuation at 1 Hz for each.
    stable : ndarray of bool
        Both continuous loops (without and with D) stable at each error.
    hypotheses : tuple of Hypothesis
        Every error that gives a seed figure at 1 Hz, stable or not, by target and error.
    """

    parameter: str
    relative_error: np.ndarray
    attenuation_db: np.ndarray
    stable: np.ndarray
    hypotheses: tuple[Hypothesis, ...]

    @property
    def at_seed(self) -> dict[str, float | None]:
        """{target: the smallest-|error| *stable* hypothesis, or None}."""
        out: dict[str, float | None] = {}
        for label in SEED_POSITION_ATTENUATION_DB:
            found = [h.relative_error for h in self.hypotheses
                     if h.target == label and h.stable]
            out[label] = min(found, key=abs) if found else None
        return out

    @property
    def stable_minimum_db(self) -> float:
        """The smallest attenuation over the stable grid points (nan if none)."""
        values = self.attenuation_db[self.stable]
        return float(np.min(values)) if values.size else math.nan


def mismatched(params: GyroParams, parameter: str, relative_error: float) -> GyroParams:
    """``params`` with ``parameter`` scaled by 1 + ``relative_error`` (both axes)."""
    mapping = params.to_mapping()
    section = "rotor" if parameter in ("Je", "C", "H", "lambda") else "electronics"
    value = mapping[section][parameter]
    scale = 1.0 + relative_error
    mapping[section][parameter] = [v * scale for v in value] if isinstance(value, list) \
        else value * scale
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)  # a grossly wrong Je is odd but wanted
        return params_from_mapping({}, base=mapping, source=f"{parameter} x {scale:g}")


def mismatch_loops(params: GyroParams, design: ControllerDesign, parameter: str,
                   relative_error: float, formulation: str = "rigid-body"
                   ) -> tuple[Loop, Loop]:
    """The loops without D (Kc only) and with the seed's D, both built on the nominal
    set with ``parameter`` mis-estimated by ``relative_error``, Gc from ``design``."""
    nominal = mismatched(params, parameter, relative_error)
    return tuple(Loop.build(params, LoopOptions(configuration, formulation, inner="seed"),
                            nominal=nominal, design=design)
                 for configuration in ("stiffness", "inner"))


def _attenuation(loops: tuple[Loop, Loop], f_hz: np.ndarray) -> np.ndarray:
    without_d, with_d = loops
    path = {"inputs": ("excite_x",), "outputs": ("pos_y",)}  # the one path it reads
    return position_attenuation_db(closed_loop_frf(without_d, f_hz, **path),
                                   closed_loop_frf(with_d, f_hz, **path))


def mismatch_attenuation(params: GyroParams, design: ControllerDesign, parameter: str,
                         relative_error: float, f_hz: float = 1.0) -> float:
    """Position-coupling attenuation at ``f_hz`` when the nominal ``parameter`` is
    mis-estimated by ``relative_error`` (nominal = true (1 + e); Gc kept from
    ``design``), dB."""
    loops = mismatch_loops(params, design, parameter, relative_error)
    return float(_attenuation(loops, np.array([f_hz]))[0])


def _grid() -> np.ndarray:
    low, high = MISMATCH_RANGE
    under = -np.geomspace(-low, SMALLEST_ERROR, GRID_POINTS)
    over = np.geomspace(SMALLEST_ERROR, high, GRID_POINTS)
    return np.concatenate([under, over])


def _hypothesis(params, design, parameter, error, target, options) -> Hypothesis:
    loops = mismatch_loops(params, design, parameter, error)
    att = _attenuation(loops, np.array([1.0, 10.0]))
    status = tuple(loop_stability(loop) for loop in loops) + \
        tuple(loop_stability(loop, options, DIGITAL) for loop in loops)
    return Hypothesis(parameter, error, target, float(att[0]), float(att[1]), status)


def mismatch_study(params: GyroParams, design: ControllerDesign,
                   parameters: tuple[str, ...] = MISMATCH_PARAMETERS,
                   options: DigitalOptions | None = None) -> tuple[MismatchResult, ...]:
    """Attenuation and stability over the error grid, and every hypothesis.

    Parameters
    ----------
    params : GyroParams
        The true set.
    design : ControllerDesign
        Gc, kept for every hypothesis.
    parameters : tuple of str
        Which nominal parameters to mis-estimate, one at a time.
    options : DigitalOptions, optional
        The DSP whose stability each hypothesis must also have (default: mesg's).

    Returns
    -------
    tuple of MismatchResult
    """
    options = DigitalOptions() if options is None else options
    grid = _grid()
    f = np.array([1.0])
    reference: dict[tuple, LoopStability] = {}  # the loop without D depends on Kc only
    results = []
    for parameter in parameters:
        values, stable = [], []
        for error in grid:
            without_d, with_d = loops = mismatch_loops(params, design, parameter, error)
            values.append(float(_attenuation(loops, f)[0]))
            key = (without_d.stiffness_gain, without_d.net_stiffness)
            if key not in reference:
                reference[key] = loop_stability(without_d)
            stable.append(reference[key].stable and loop_stability(with_d).stable)
        values = np.array(values)
        hypotheses = []
        for label, target in SEED_POSITION_ATTENUATION_DB.items():
            for sign in (-1.0, 1.0):
                side = np.flatnonzero(np.sign(grid) == sign)
                excess = values[side] - target
                for i in np.flatnonzero(np.sign(excess[:-1]) != np.sign(excess[1:])):
                    a, b = np.sort(np.log(np.abs(grid[side[[i, i + 1]]])))
                    root = brentq(lambda x, t=target, p=parameter, s=sign: mismatch_attenuation(
                        params, design, p, s * math.exp(x)) - t, a, b, xtol=1e-12)
                    hypotheses.append(_hypothesis(params, design, parameter,
                                                  sign * math.exp(root), label, options))
        hypotheses.sort(key=lambda h: (h.target != "simulated", h.relative_error))
        results.append(MismatchResult(parameter, grid, values, np.array(stable),
                                      tuple(hypotheses)))
    return tuple(results)
