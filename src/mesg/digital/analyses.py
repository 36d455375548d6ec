"""What digitisation does to the loop: decoupling floor, measuring range, the largest
excitation that does not saturate the DAC (and its limiting path, and contact).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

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
from mesg.guard import DIGITAL, LoopStability, loop_stability
from mesg.loop import Loop, closed_loop_frf
from mesg.response import position_attenuation_db, position_coupling_db, rate_coupling_db


@dataclass(frozen=True)
class DecouplingFloor:
    """Cross-axis coupling of the inner and full loops, continuous and digital.

    Each entry is keyed by the implementation: "continuous", then one name per
    :class:`~mesg.digital.model.DigitalOptions` variant (by default the method names).

    Attributes
    ----------
    frequency_hz : ndarray
    position_db : dict
        Inner loop excite_x -> pos_y over excite_x -> pos_x.
    position_attenuation_db : dict
        Attenuation of that coupling by D against the same implementation without D.
    rate_db : dict
        Full loop (seed O) rate_x -> rate_out_x over rate_x -> rate_out_y.
    stability : dict
        Per implementation, {"inner", "stiffness", "full"}: the
        :class:`~mesg.guard.LoopStability` of each loop behind the numbers, in that
        implementation's domain. A number from an unstable loop is no steady state.
    options : dict
        The DigitalOptions of each digital variant (None for "continuous").
    """

    frequency_hz: np.ndarray
    position_db: dict[str, np.ndarray]
    position_attenuation_db: dict[str, np.ndarray]
    rate_db: dict[str, np.ndarray]
    stability: dict[str, dict[str, LoopStability]] = field(default_factory=dict)
    options: dict[str, DigitalOptions | None] = field(default_factory=dict)


def decoupling_floor(loop: Loop, frequency_hz: np.ndarray,
                     methods: tuple[Method, ...] = tuple(Method),
                     variants: Mapping[str, DigitalOptions] | None = None) -> DecouplingFloor:
    """Coupling of the continuous loop and of its digital implementations.

    Parameters
    ----------
    loop : Loop
        Supplies the parameters, the design, the formulation and the decouplers; its
        configuration is replaced by ``inner`` (positions), ``stiffness`` (the reference
        without D) and ``full`` (rates).
    frequency_hz : ndarray
    methods : tuple of Method
        Digital implementations with default options, keyed by the method's name;
        ignored when ``variants`` is given.
    variants : mapping, optional
        Name to DigitalOptions, e.g. Tustin with different prewarp frequencies.

    Returns
    -------
    DecouplingFloor
    """
    f = np.asarray(frequency_hz, dtype=float)
    loops = {"inner": loop.with_options(configuration="inner"),
             "stiffness": loop.with_options(configuration="stiffness"),
             "full": loop.with_options(configuration="full")}
    if variants is None:
        variants = {method.value: DigitalOptions(method=method) for method in methods}
    implementations: dict[str, DigitalOptions | None] = {"continuous": None, **variants}
    position, attenuation, rate, stability = {}, {}, {}, {}
    for name, options in implementations.items():
        if options is None:
            frf = {key: closed_loop_frf(one, f) for key, one in loops.items()}
            stability[name] = {key: loop_stability(one) for key, one in loops.items()}
        else:
            frf = {key: digital_frf(one, f, options) for key, one in loops.items()}
            stability[name] = {key: loop_stability(one, options, DIGITAL)
                               for key, one in loops.items()}
        with np.errstate(divide="ignore"):  # the continuous coupling may be exactly 0
            position[name] = position_coupling_db(frf["inner"])
            attenuation[name] = position_attenuation_db(frf["stiffness"], frf["inner"])
            rate[name] = rate_coupling_db(frf["full"])
    return DecouplingFloor(f, position, attenuation, rate, stability, implementations)


def max_excitation_v(loop: Loop, frequency_hz: np.ndarray,
                     options: DigitalOptions | None = None) -> np.ndarray:
    """Largest sinusoidal excitation amplitude on excite_x whose steady-state DAC command
    stays within the DAC limit, V, at each frequency (linear loop); the
    ``dac_limited_v`` of :func:`max_excitation`."""
    return max_excitation(loop, frequency_hz, options).dac_limited_v


@dataclass(frozen=True)
class MaxExcitation:
    """The largest sinusoidal excitation on excite_x, what limits it and why.

    The DSP writes c = ud + k Kc m to the DAC: the controller/decoupler path ud and the
    stiffness-compensation path k Kc m (m = the ADC reading = pos with an ideal ADC).
    All values are steady-state amplitudes of the linear digital loop, per frequency.

    Attributes
    ----------
    frequency_hz : ndarray, shape (n,)
    dac_limited_v : ndarray
        Largest excitation amplitude whose DAC command stays within the DAC limit on
        both axes, V.
    controller_path_v : ndarray
        |ud| per volt of excitation, larger axis, V/V.
    stiffness_path_v : ndarray
        |k Kc m| per volt of excitation, larger axis, V/V.
    stiffness_share : ndarray
        The stiffness path's share of the DAC command on the axis that reaches the
        limit first, Re(s conj(c)) / |c|^2 (the controller path's is 1 minus it).
    limiting_path : tuple of str
        "stiffness" or "controller": the path with the larger share at the limit.
    tilt_at_limit_rad : ndarray
        Rotor tilt amplitude |theta| = |pos| / Ks (true plant) at ``dac_limited_v``,
        larger axis, rad.
    contact_limited_v : ndarray or None
        Largest excitation before the rotor's rim touches the electrodes (radius |theta|
        = gap, larger axis), V; None without ``[rotor] gap_m`` and ``radius_m``.
    amplitude_v : ndarray
        The binding limit: the smaller of ``dac_limited_v`` and ``contact_limited_v``, V.
    limit : tuple of str
        "dac" or "contact": which limit binds (contact only when strictly smaller).
    stability : LoopStability
        The digital loop's stability; the steady state means nothing when unstable.
    """

    frequency_hz: np.ndarray
    dac_limited_v: np.ndarray
    controller_path_v: np.ndarray
    stiffness_path_v: np.ndarray
    stiffness_share: np.ndarray
    limiting_path: tuple[str, ...]
    tilt_at_limit_rad: np.ndarray
    contact_limited_v: np.ndarray | None
    amplitude_v: np.ndarray
    limit: tuple[str, ...]
    stability: LoopStability


def max_excitation(loop: Loop, frequency_hz: np.ndarray,
                   options: DigitalOptions | None = None) -> MaxExcitation:
    """The largest excite_x amplitude the digital loop takes, against the DAC limit and,
    when the rotor's gap and radius are given, against contact.

    Parameters
    ----------
    loop : Loop
    frequency_hz : array_like
        Frequencies, Hz, each finite, > 0 and below the Nyquist frequency.
    options : DigitalOptions, optional
        The DSP implementation (the ADC is taken ideal, the DAC unsaturated).

    Returns
    -------
    MaxExcitation

    Raises
    ------
    ConfigurationError
        A frequency outside (0, Nyquist).
    """
    options = options or DigitalOptions()
    f = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    bad = ~(np.isfinite(f) & (f > 0) & (f < nyquist))
    if f.ndim != 1 or f.size == 0 or bad.any():
        shown = f[bad][0] if bad.any() else f.shape
        raise ConfigurationError(f"frequency {shown!r}: the max-excitation analysis needs "
                                 f"frequencies > 0 and below the Nyquist frequency "
                                 f"{nyquist:g} Hz")
    system = digital_loop(loop, options).linear()
    rows = [Y_NAMES.index(name) for name in ("dac_x", "dac_y", "pos_x", "pos_y")]
    h = frequency_response_z(system, f, rows, {"excite_x": W_COLUMNS["excite_x"]})[:, :, 0]
    dac, pos = h[:, :2], h[:, 2:]
    stiffness = pos * np.asarray(loop.stiffness_gain)  # k Kc m, m = pos (ideal ADC)
    controller = dac - stiffness                      # ud
    e = loop.plant.electronics
    binding = np.argmax(np.abs(dac), axis=1)
    at = np.arange(f.size)
    c_bind, s_bind = dac[at, binding], stiffness[at, binding]
    dac_limited = e.dac_limit_v / np.abs(c_bind)
    share = (s_bind * np.conj(c_bind)).real / np.abs(c_bind) ** 2
    tilt_per_v = np.max(np.abs(pos) / np.asarray(e.Ks), axis=1)
    max_tilt = loop.plant.rotor.max_tilt_rad
    contact = None if max_tilt is None else max_tilt / tilt_per_v
    amplitude = dac_limited if contact is None else np.minimum(dac_limited, contact)
    limit = ("dac",) * f.size if contact is None else \
        tuple("contact" if c < d else "dac" for c, d in zip(contact, dac_limited, strict=True))
    return MaxExcitation(
        frequency_hz=f, dac_limited_v=dac_limited,
        controller_path_v=np.max(np.abs(controller), axis=1),
        stiffness_path_v=np.max(np.abs(stiffness), axis=1), stiffness_share=share,
        limiting_path=tuple("stiffness" if s >= 0.5 else "controller" for s in share),
        tilt_at_limit_rad=dac_limited * tilt_per_v, contact_limited_v=contact,
        amplitude_v=amplitude, limit=limit,
        stability=loop_stability(loop, options, DIGITAL))


def measuring_range_dps(loop: Loop, options: DigitalOptions | None = None,
                        rise_s: float = 0.5, hold_s: float = 0.3,
                        tolerance_dps: float = 0.01,
                        rng: np.random.Generator | None = None, *, axis: str = "x",
                        what: str = "measuring range") -> float:
    """The largest constant case rate about ``axis`` (reached smoothly over ``rise_s``,
    then held) that the digital loop rebalances without saturating its DAC, deg/s
    (bisection on simulated runs, around the static limit Ka dac_limit Kv / H of the
    torquer that holds it: the y torquer for a rate about x, the x one about y).
    ``what`` names the search in its error."""
    if axis not in ("x", "y"):
        raise ConfigurationError(f"axis = {axis!r}: expected 'x' or 'y'")
    torquer = 1 if axis == "x" else 0

    def saturates(rate_dps: float) -> bool:
        stimulus = {f"rate_{axis}": SmoothStep(math.radians(rate_dps), rise_s)}
        run = simulate(loop, rise_s + hold_s, stimulus, options=options, rng=rng)
        return run.any_saturated or run.lost_at_s is not None

    e = loop.plant.electronics
    guess = math.degrees(e.Ka[torquer] * e.dac_limit_v * e.Kv[torquer] / loop.plant.rotor.H)
    low, high = 0.5 * guess, 1.5 * guess
    if saturates(low) or not saturates(high):
        raise ConfigurationError(
            f"{what}: the loop does not rebalance half of the static range "
            f"Ka dac_limit Kv/H = {guess:.4g} deg/s without saturating, or still does at 1.5x; "
            "the range search needs a loop near its static limit")
    while high - low > tolerance_dps:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if saturates(mid) else (mid, high)
    return low
