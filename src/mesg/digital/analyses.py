"""What digitisation does to the loop: decoupling floor, measuring range, the largest
excitation that does not saturate the DAC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital.discretize import Method
from mesg.digital.frf import digital_frf, frequency_response_z
from mesg.digital.inputs import SmoothStep
from mesg.digital.model import (
    W_COLUMNS,
    Y_NAMES,
    DigitalOptions,
    digital_loop,
)
from mesg.digital.simulate import simulate
from mesg.errors import ConfigurationError
from mesg.loop import Loop, closed_loop_frf
from mesg.response import position_attenuation_db, position_coupling_db, rate_coupling_db


@dataclass(frozen=True)
class DecouplingFloor:
    """Cross-axis coupling of the inner and full loops, continuous and digital.

    Attributes
    ----------
    frequency_hz : ndarray
    position_db : dict
        "continuous" and each method: inner loop excite_x -> pos_y over excite_x -> pos_x.
    position_attenuation_db : dict
        Attenuation of that coupling by D against the same implementation without D.
    rate_db : dict
        Full loop (seed O) rate_x -> rate_out_x over rate_x -> rate_out_y.
    """

    frequency_hz: np.ndarray
    position_db: dict[str, np.ndarray]
    position_attenuation_db: dict[str, np.ndarray]
    rate_db: dict[str, np.ndarray]


def decoupling_floor(loop: Loop, frequency_hz: np.ndarray,
                     methods: tuple[Method, ...] = tuple(Method)) -> DecouplingFloor:
    """Coupling of the continuous loop and of its digital implementations.

    ``loop`` supplies the parameters, the design and the formulation; its
    configuration is replaced by ``inner`` (positions), ``stiffness`` (the reference
    without D) and ``full`` (rates).
    """
    f = np.asarray(frequency_hz, dtype=float)
    inner = loop.with_options(configuration="inner")
    plain = loop.with_options(configuration="stiffness")
    full = loop.with_options(configuration="full")
    responses = {"continuous": (closed_loop_frf(inner, f), closed_loop_frf(plain, f),
                                closed_loop_frf(full, f))}
    for method in methods:
        options = DigitalOptions(method=method)
        responses[method.value] = (digital_frf(inner, f, options),
                                   digital_frf(plain, f, options),
                                   digital_frf(full, f, options))
    position, attenuation, rate = {}, {}, {}
    with np.errstate(divide="ignore"):  # the continuous coupling may be exactly 0
        for name, (with_d, without_d, full_frf) in responses.items():
            position[name] = position_coupling_db(with_d)
            attenuation[name] = position_attenuation_db(without_d, with_d)
            rate[name] = rate_coupling_db(full_frf)
    return DecouplingFloor(f, position, attenuation, rate)


def max_excitation_v(loop: Loop, frequency_hz: np.ndarray,
                     options: DigitalOptions | None = None) -> np.ndarray:
    """Largest sinusoidal excitation amplitude on excite_x whose steady-state DAC command
    stays within the DAC limit, V, at each frequency (linear loop)."""
    system = digital_loop(loop, options or DigitalOptions()).linear()
    rows = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]
    h = frequency_response_z(system, np.asarray(frequency_hz, dtype=float), rows,
                             {"excite_x": W_COLUMNS["excite_x"]})[:, :, 0]
    return loop.plant.electronics.dac_limit_v / np.max(np.abs(h), axis=1)


def measuring_range_dps(loop: Loop, options: DigitalOptions | None = None,
                        rise_s: float = 0.5, hold_s: float = 0.3,
                        tolerance_dps: float = 0.01,
                        rng: np.random.Generator | None = None) -> float:
    """The largest constant case rate about x (reached smoothly over ``rise_s``, then
    held) that the digital loop rebalances without saturating its DAC, deg/s
    (bisection on simulated runs)."""
    def saturates(rate_dps: float) -> bool:
        stimulus = {"rate_x": SmoothStep(math.radians(rate_dps), rise_s)}
        run = simulate(loop, rise_s + hold_s, stimulus, options=options, rng=rng)
        return run.any_saturated or run.lost_at_s is not None

    e = loop.plant.electronics
    guess = math.degrees(e.Ka[1] * e.dac_limit_v * e.Kv[1] / loop.plant.rotor.H)
    low, high = 0.5 * guess, 1.5 * guess
    if saturates(low) or not saturates(high):
        raise ConfigurationError(
            "measuring range: the loop does not rebalance half of the static range "
            f"Ka dac_limit Kv/H = {guess:.4g} deg/s without saturating, or still does at 1.5x; "
            "the range search needs a loop near its static limit")
    while high - low > tolerance_dps:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if saturates(mid) else (mid, high)
    return low
