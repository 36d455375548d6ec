"""The physical parameters a grey-box fit may free, and how a fit moves them.

A fit never sees SI values directly: each free parameter ``p`` is moved through a
dimensionless coordinate ``u`` measured from its start ``p0``,

* ``p = p0 exp(u)`` for the quantities that are positive by physics (Je, C, H,
  lambda, Kn, the gains, the spin rate), so that ``u`` is a relative change, every
  parameter weighs alike in the Jacobian whatever its unit, and a fit cannot cross 0;
* ``p = p0 + u`` for the computation delay (samples, may be 0) and the pick-off's
  non-orthogonality (rad, either sign).

Names ending in ``_x`` or ``_y`` move one axis; the bare name (``Je``) moves both axes
by one factor, keeping the start's ratio of x to y (an isotropic rotor stays isotropic).

Two names stand for physical hypotheses rather than stored fields:

* ``gain``, ``gain_x``, ``gain_y`` — the product Kv Ka Ks, which is all an electrical
  test of the loop sees of the three (DESIGN §1: the loop gain is Kv Ka Gc Ks); moved
  through Kv, with Ka and Ks at the start's values.
* ``spin`` — the spin rate: H = Jz w and lambda = C w move together by one factor.

The bounds are physical: a positive quantity stays within a factor
:data:`POSITIVE_RANGE` of its start, the delay within [0, :data:`MAX_DELAY_SAMPLES`]
samples, the skew within +-:data:`MAX_SKEW_RAD`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from mesg.errors import ConfigurationError
from mesg.params.model import GyroParams

#: A positive parameter may move within this factor of its start either way.
POSITIVE_RANGE = 10.0
#: The computation delay a fit may reach, samples.
MAX_DELAY_SAMPLES = 10.0
#: The pick-off non-orthogonality a fit may reach, rad.
MAX_SKEW_RAD = 0.2

_ROTOR_PAIRS = ("Je", "C", "lam")
_ELECTRONICS_PAIRS = ("Kv", "Ka", "Ks", "Kn")


@dataclass(frozen=True)
class Parameter:
    """One free parameter of a fit.

    Attributes
    ----------
    name : str
        As written on the command line (``Je_x``, ``H``, ``gain``, ``delay`` ...).
    unit : str
    log : bool
        True: moved as ``p0 exp(u)``; False: as ``p0 + u``.
    lower, upper : float
        Bounds of ``u``.
    description : str
    """

    name: str
    unit: str
    log: bool
    lower: float
    upper: float
    description: str


def _units() -> dict[str, tuple[str, str]]:
    units = {"Je": ("kg m^2", "radial moment of inertia"),
             "C": ("N m s/rad", "squeeze-film damping"),
             "lam": ("N m/rad", "orthogonal-damping coefficient lambda"),
             "Kv": ("N m/V", "torque-voltage coefficient"),
             "Ka": ("V/V", "amplifier gain"),
             "Ks": ("V/rad", "pick-off sensitivity"),
             "Kn": ("N m/rad", "negative angular stiffness"),
             "gain": ("N m/rad", "loop gain product Kv Ka Ks")}
    out: dict[str, tuple[str, str]] = {}
    for base, (unit, text) in units.items():
        out[base] = (unit, f"{text}, both axes")
        out[f"{base}_x"] = (unit, f"{text}, x")
        out[f"{base}_y"] = (unit, f"{text}, y")
    out["H"] = ("N m s", "spin angular momentum")
    out["spin"] = ("rev/min", "spin rate (moves H and lambda together)")
    out["delay"] = ("samples", "computation delay on top of the zero-order hold")
    out["skew"] = ("rad", "pick-off non-orthogonality")
    return out


_UNITS = _units()
#: Every name a fit accepts.
PARAMETER_NAMES: tuple[str, ...] = tuple(_UNITS)


def parameter(name: str) -> Parameter:
    """The :class:`Parameter` called ``name``.

    Raises
    ------
    ConfigurationError
        An unknown name (the message lists the known ones).
    """
    if name not in _UNITS:
        import difflib

        near = difflib.get_close_matches(name, PARAMETER_NAMES, n=1, cutoff=0.5) or \
            [n for n in PARAMETER_NAMES if n.lower() == name.lower()]
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ConfigurationError(f"parameter {name!r}: {hint}expected one of "
                                 f"{', '.join(PARAMETER_NAMES)}")
    unit, text = _UNITS[name]
    if name == "delay":
        return Parameter(name, unit, False, 0.0, MAX_DELAY_SAMPLES, text)
    if name == "skew":
        return Parameter(name, unit, False, -MAX_SKEW_RAD, MAX_SKEW_RAD, text)
    span = math.log(POSITIVE_RANGE)
    return Parameter(name, unit, True, -span, span, text)


def _split(name: str) -> tuple[str, tuple[int, ...]]:
    """``Je_x`` -> ("Je", (0,)); ``Je`` -> ("Je", (0, 1)); ``H`` -> ("H", ())."""
    for suffix, axes in (("_x", (0,)), ("_y", (1,))):
        if name.endswith(suffix):
            return name[:-2], axes
    if name in _ROTOR_PAIRS + _ELECTRONICS_PAIRS + ("gain",):
        return name, (0, 1)
    return name, ()


def _scaled(pair: tuple[float, float], axes: tuple[int, ...], factor: float
            ) -> tuple[float, float]:
    return tuple(v * factor if i in axes else v for i, v in enumerate(pair))


def start_value(params: GyroParams, name: str) -> float:
    """The value of ``name`` in ``params`` (SI, or samples, rad, rev/min); for a name
    moving both axes, the geometric mean of the two."""
    base, axes = _split(name)
    r, e = params.rotor, params.electronics
    if base == "H":
        return r.H
    if base == "spin":
        return r.spin_rpm
    if base == "delay":
        return e.compute_delay_samples
    if base == "skew":
        return e.pickoff_skew_rad
    if base == "gain":
        pairs = [tuple(kv * ka * ks for kv, ka, ks in zip(e.Kv, e.Ka, e.Ks, strict=True))]
    else:
        pairs = [getattr(r if base in _ROTOR_PAIRS else e, base)]
    values = [pairs[0][i] for i in axes]
    return float(math.prod(values) ** (1 / len(values)))


def apply(params: GyroParams, names: Sequence[str], u: np.ndarray) -> GyroParams:
    """``params`` with each parameter of ``names`` moved by its coordinate in ``u``.

    Parameters
    ----------
    params : GyroParams
        The start.
    names : sequence of str
        Free parameters (:data:`PARAMETER_NAMES`).
    u : ndarray
        One coordinate per name: a log factor (``p = p0 exp(u)``) or an offset.
    """
    rotor, electronics = params.rotor, params.electronics
    for name, value in zip(names, np.asarray(u, dtype=float), strict=True):
        base, axes = _split(name)
        factor = math.exp(value)
        if base in _ROTOR_PAIRS:
            rotor = replace(rotor, **{base: _scaled(getattr(rotor, base), axes, factor)})
        elif base in _ELECTRONICS_PAIRS:
            electronics = replace(electronics, **{
                base: _scaled(getattr(electronics, base), axes, factor)})
        elif base == "gain":
            electronics = replace(electronics, Kv=_scaled(electronics.Kv, axes, factor))
        elif base == "H":
            rotor = replace(rotor, H=rotor.H * factor)
        elif base == "spin":
            rotor = replace(rotor, spin_rpm=rotor.spin_rpm * factor, H=rotor.H * factor,
                            lam=_scaled(rotor.lam, (0, 1), factor))
        elif base == "delay":
            electronics = replace(electronics, compute_delay_samples=(
                electronics.compute_delay_samples + value))
        elif base == "skew":
            electronics = replace(electronics,
                                  pickoff_skew_rad=electronics.pickoff_skew_rad + value)
        else:  # pragma: no cover - names are checked by check_names
            raise ConfigurationError(f"parameter {name!r}: not a fit parameter")
    return replace(params, rotor=rotor, electronics=electronics)


def value_of(start: float, name: str, u: float) -> float:
    """The parameter's value at coordinate ``u`` from ``start``."""
    return start * math.exp(u) if parameter(name).log else start + u


def check_names(names: Sequence[str], start: GyroParams) -> tuple[str, ...]:
    """``names`` validated against each other and the start.

    Raises
    ------
    ConfigurationError
        An unknown or repeated name; a name that overlaps another (``Je`` with
        ``Je_x``; ``spin`` with ``H`` or ``lam``; ``gain`` with ``Kv``); a positive
        parameter whose start is 0 (it cannot be moved by a factor).
    """
    names = tuple(names)
    if not names:
        raise ConfigurationError("parameters: none given; expected at least one of "
                                 f"{', '.join(PARAMETER_NAMES)}")
    for name in names:
        parameter(name)
    seen: dict[tuple[str, int], str] = {}
    for name in names:
        base, axes = _split(name)
        touched = [(b, a) for b in _touches(base) for a in (axes or (0,))]
        for key in touched:
            if key in seen:
                raise ConfigurationError(f"parameters: {name!r} overlaps {seen[key]!r}: both "
                                         f"move {_shown(key)}; free one of them")
            seen[key] = name
        if parameter(name).log and start_value(start, name) == 0:
            raise ConfigurationError(f"parameter {name!r}: its start value is 0, which a "
                                     "factor cannot move; give a non-zero start (--params)")
    return names


def _touches(base: str) -> tuple[str, ...]:
    """The stored fields a name moves (for overlap checks)."""
    return {"gain": ("Kv",), "spin": ("H", "lam"), "H": ("H",)}.get(base, (base,))


def _shown(key: tuple[str, int]) -> str:
    base, axis = key
    return base if base in ("H", "delay", "skew") else f"{base}_{'xy'[axis]}"


def default_names(start: GyroParams) -> tuple[str, ...]:
    """The default free parameters: Je, C, H, lambda and Kn (both axes by one factor
    for an isotropic start, per axis otherwise), the gains held."""
    if start.isotropic:
        return ("Je", "C", "H", "lam", "Kn")
    return ("Je_x", "Je_y", "C_x", "C_y", "H", "lam_x", "lam_y", "Kn_x", "Kn_y")


#: The parameter files' spelling of lambda, accepted for the fit's ``lam``.
ALIASES = {"lambda": "lam", "lambda_x": "lam_x", "lambda_y": "lam_y"}


def parse_names(text: str) -> tuple[str, ...]:
    """A comma-separated list of names (``"Je,C,H"``), blanks ignored, ``lambda`` read as
    ``lam``."""
    return tuple(ALIASES.get(part.strip(), part.strip()) for part in text.split(",")
                 if part.strip())

