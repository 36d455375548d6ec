"""Reading and validating parameter files.

A parameter file is TOML with the sections ``[rotor]``, ``[electronics]`` and
``[controller]`` and the paper's symbols as keys (SI units). Every key is optional: a
file overrides the set it is applied to (the embedded Table 1 by default), so a user
writes only what differs. ``H`` and ``lambda`` are derived from the spin rate unless
given.

Validation follows DESIGN §5: the message names the file, the line where it can be
found, the key, the bad value and what is allowed; an unknown key suggests the nearest
valid one. A legal but physically odd value raises a :class:`~mesg.errors.MesgWarning`.
"""

from __future__ import annotations

import copy
import difflib
import math
import re
import tomllib
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from mesg.errors import MesgWarning, ParameterError, ParameterFileError
from mesg.params.model import ControllerSpec, Electronics, GyroParams, Pair, Rotor

DEFAULT_PARAMS_FILE = "params/default.toml"


# Magnitudes outside [TINY, HUGE] describe no gyroscope in SI units, and products of a
# few of them (loop gains, Kn/(Ks Kv Ka), state-space entries) would leave the float range
# or its precision: every dimensional key is refused outside that window.
TINY, HUGE = 1e-30, 1e30


@dataclass(frozen=True)
class _Rule:
    """What one key accepts: a positive/non-negative number, optionally per axis, whose
    magnitude lies in [tiny, maximum] unless it is 0 (tiny = 0: no lower window)."""

    per_axis: bool
    minimum: float  # exclusive when ``strict``
    strict: bool
    unit: str
    maximum: float = HUGE  # inclusive
    tiny: float = TINY  # smallest non-zero magnitude

    def describe(self) -> str:
        op = ">" if self.strict else ">="
        if self.tiny > 0 and self.minimum == 0.0:
            span = f"from {self.tiny:g} to {self.maximum:g}"
            bound = f"> 0, {span}" if self.strict else f">= 0: 0 or {span}"
        else:
            bound = f"{op} {self.minimum:g} and <= {self.maximum:g}"
        shape = "a number or [x, y] of numbers" if self.per_axis else "a number"
        return f"{shape} {bound} ({self.unit})"


_POS = dict(minimum=0.0, strict=True)
_NONNEG = dict(minimum=0.0, strict=False)

_SCHEMA: dict[str, dict[str, _Rule]] = {
    "rotor": {
        "Jz": _Rule(False, unit="kg m^2", **_POS),
        "Je": _Rule(True, unit="kg m^2", **_POS),
        "spin_rpm": _Rule(False, unit="rev/min", **_POS),
        "C": _Rule(True, unit="N m s/rad", **_NONNEG),
        "H": _Rule(False, unit="N m s", **_POS),
        "lambda": _Rule(True, unit="N m/rad", **_NONNEG),
        # Optional geometry (the seed gives none): with both, the largest tilt before
        # the rim touches the electrodes is gap_m / radius_m.
        "gap_m": _Rule(False, unit="m", **_POS),
        "radius_m": _Rule(False, unit="m", **_POS),
    },
    "electronics": {
        "Kv": _Rule(True, unit="N m/V", **_POS),
        "Ka": _Rule(True, unit="V/V", **_POS),
        "Ks": _Rule(True, unit="V/rad", **_POS),
        "Kn": _Rule(True, unit="N m/rad", **_NONNEG),
        "dac_limit_v": _Rule(False, unit="V", **_POS),
        "sample_rate_hz": _Rule(False, unit="Hz", **_POS),
        # Each whole sample is a delay-line state of the digital loop: a bound keeps
        # the model (and its memory) reasonable.
        # A delay below 1e-6 sample (50 ps at 20 kHz) is 0; denormal fractions of a sample
        # would only spoil the DSP model's matrices.
        "compute_delay_samples": _Rule(False, unit="samples", maximum=16.0, tiny=1e-6,
                                       **_NONNEG),
        # Optional pick-off anti-alias filter (the seed gives none); its corner must lie
        # below the Nyquist frequency (checked with the sample rate).
        "antialias_hz": _Rule(False, unit="Hz", **_POS),
        # Optional non-orthogonality of the pick-off axes (0: orthogonal); beyond 0.5 rad
        # (29 deg) the y pick-off would read mostly theta_x.
        "pickoff_skew_rad": _Rule(False, minimum=-0.5, strict=False, unit="rad", maximum=0.5,
                                  tiny=0.0),
    },
    "controller": {
        "stiffness_increase_pct": _Rule(False, unit="%", **_POS),
        "stiffness_ref_hz": _Rule(False, unit="Hz", **_POS),
        # Beyond 1e4 the lead's pole and zero are 100 x the crossover away from it: no
        # more phase to gain (90 deg is the limit), only ill-scaled roots.
        "lead_ratio": _Rule(False, minimum=1.0, strict=True, unit="pole/zero ratio",
                            maximum=1e4, tiny=0.0),
        "lag_zero_hz": _Rule(False, unit="Hz", **_POS),
        "lag_ratio": _Rule(False, minimum=1.0, strict=False, unit="DC boost", maximum=1e6,
                           tiny=0.0),
        # A phase margin is at most 180 deg; a gain margin of 100 dB is a factor 1e5.
        "min_phase_margin_deg": _Rule(False, unit="deg", maximum=180.0, tiny=0.0, **_NONNEG),
        "min_gain_margin_db": _Rule(False, unit="dB", maximum=100.0, tiny=0.0, **_NONNEG),
        "inner_damping_ratio": _Rule(False, unit="c_d / H", maximum=10.0, tiny=1e-6, **_POS),
        "inner_damping_corner": _Rule(False, unit="w_h / nutation", maximum=100.0, tiny=1e-6,
                                      **_POS),
    },
}
_POLY_KEYS = ("num", "den")
# Keys that may be absent from the merged set: derived (H, lambda) or optional geometry.
_OPTIONAL = {"rotor": ("H", "lambda", "gap_m", "radius_m"),
             "electronics": ("antialias_hz", "pickoff_skew_rad")}


def parameter_units() -> dict[str, dict[str, str]]:
    """Units of every parameter-file key, by section."""
    return {section: {key: rule.unit for key, rule in rules.items()}
            for section, rules in _SCHEMA.items()}


def _nearest(word: str, choices: list[str]) -> str:
    match = difflib.get_close_matches(word, choices, n=1, cutoff=0.6)
    return f"; did you mean '{match[0]}'?" if match else "."


def _line_of(text: str | None, section: str, key: str | None = None) -> str:
    """' (line N)' where ``key`` is set inside ``[section]`` of ``text`` (or where the
    section starts when ``key`` is None), or ''."""
    if text is None:
        return ""
    current = None
    for number, line in enumerate(text.splitlines(), start=1):
        header = re.match(r"\s*\[\s*([A-Za-z0-9_]+)\s*\]", line)
        if header:
            current = header.group(1)
            if key is None and current == section:
                return f" (line {number})"
        elif key is None and re.match(rf"\s*{re.escape(section)}\s*=", line):
            return f" (line {number})"
        elif current == section and re.match(
                rf"\s*[\"']?{re.escape(key or '')}[\"']?\s*=", line):
            return f" (line {number})"
    return ""


class _Context:
    """Where values come from, for error messages."""

    def __init__(self, name: str, text: str | None):
        self.name = name
        self.text = text

    def where(self, section: str, key: str | None = None) -> str:
        if key is None:
            return f"{self.name}{_line_of(self.text, section)}: [{section}]"
        return f"{self.name}{_line_of(self.text, section, key)}: [{section}] {_shown(key)}"


def _shown(name: str) -> str:
    """A key or section name as printed: quoted when it holds odd characters, so that
    a message stays on one line."""
    return name if re.fullmatch(r"[A-Za-z0-9_]+", name) else repr(name)


def _huge(value: int) -> str:
    digits = str(abs(value))
    return digits if len(digits) < 20 else f"{digits[0]}.{digits[1:4]}e+{len(digits) - 1}"


def _number(value: Any, where: str, rule: _Rule) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{where} = {value!r}: expected {rule.describe()}")
    try:
        number = float(value)
    except OverflowError:
        raise ParameterError(f"{where} = {_huge(value)}: too large for a float; expected "
                             f"{rule.describe()}") from None
    if not math.isfinite(number):
        raise ParameterError(f"{where} = {value!r}: must be finite; expected {rule.describe()}")
    too_small = number <= rule.minimum if rule.strict else number < rule.minimum
    too_small = too_small or (number != 0.0 and abs(number) < rule.tiny)
    if too_small or number > rule.maximum:
        raise ParameterError(f"{where} = {value!r}: out of range; expected {rule.describe()}")
    return number


def _value(value: Any, where: str, rule: _Rule) -> float | Pair:
    if isinstance(value, list):
        if not rule.per_axis:
            raise ParameterError(f"{where} = {value!r}: expected {rule.describe()}")
        if len(value) != 2:
            raise ParameterError(
                f"{where} = {value!r}: a per-axis list needs exactly 2 values [x, y], "
                f"got {len(value)}")
        return (_number(value[0], where + "[0]", rule), _number(value[1], where + "[1]", rule))
    number = _number(value, where, rule)
    return (number, number) if rule.per_axis else number


def _polynomial(value: Any, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise ParameterError(f"{where} = {value!r}: expected a non-empty list of numbers "
                             "(coefficients in s, highest power first)")
    coefficients = []
    for index, item in enumerate(value):
        bad = isinstance(item, bool) or not isinstance(item, int | float)
        try:
            bad = bad or not math.isfinite(float(item))
        except OverflowError:
            bad = True
        if bad:
            shown = _huge(item) if isinstance(item, int) and not isinstance(item, bool) \
                else repr(item)
            raise ParameterError(f"{where}[{index}] = {shown}: expected a finite number")
        if item != 0 and not TINY <= abs(float(item)) <= HUGE:
            raise ParameterError(f"{where}[{index}] = {float(item)!r}: expected 0 or a "
                                 f"magnitude from {TINY:g} to {HUGE:g} (the loop's "
                                 "products of coefficients would leave the float range)")
        coefficients.append(float(item))
    if coefficients[0] == 0.0:
        raise ParameterError(f"{where} = {value!r}: the leading coefficient must be non-zero")
    return tuple(coefficients)


def _check_structure(data: Mapping[str, Any], ctx: _Context) -> None:
    for section, body in data.items():
        if section not in _SCHEMA:
            raise ParameterError(
                f"{ctx.name}{_line_of(ctx.text, section)}: unknown section "
                f"[{_shown(section)}]{_nearest(section, list(_SCHEMA))} "
                f"Allowed: {', '.join('[' + s + ']' for s in _SCHEMA)}")
        if not isinstance(body, Mapping):
            raise ParameterError(f"{ctx.name}{_line_of(ctx.text, section)}: '{section}' must "
                                 f"be a table [{section}], got {body!r}")
        allowed = list(_SCHEMA[section]) + (list(_POLY_KEYS) if section == "controller" else [])
        for key in body:
            if key not in allowed:
                raise ParameterError(
                    f"{ctx.where(section, key)}: unknown key{_nearest(key, allowed)} "
                    f"Allowed in [{section}]: {', '.join(allowed)}")


def _merge(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    merged = copy.deepcopy(dict(base))
    for section, body in override.items():
        merged.setdefault(section, {})
        merged[section].update(body)
    return merged


#: The deepest nesting of arrays and tables a parameter file may use (the schema needs
#: two: a section and a per-axis list). Deeper input is refused before TOML parsing,
#: whose recursion would otherwise fail (a 5,000-deep array) or leave structures that
#: no message can show.
MAX_TOML_DEPTH = 32


def _toml_depth_problem(text: str) -> tuple[int, int] | None:
    """(depth, line) where the brackets ``[``/``{`` of ``text`` first nest deeper than
    MAX_TOML_DEPTH, outside strings and comments, or None."""
    depth, line, i, n = 0, 1, 0, len(text)
    while i < n:
        c = text[i]
        if c == "\n":
            line += 1
        elif c == "#":
            end = text.find("\n", i)
            i = n if end < 0 else end
            continue
        elif c in "\"'":
            quote = c * 3 if text.startswith(c * 3, i) else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                if text[i] == "\\" and c == '"':  # an escape: skip the next character
                    i += 1
                if i < n and text[i] == "\n":
                    if len(quote) == 1:
                        break  # an unterminated string: tomllib names it
                    line += 1
                i += 1
            else:
                i += len(quote)
            while len(quote) == 3 and i < n and text[i] == c:  # """a"""" ends in a quote
                i += 1
            continue
        elif c in "[{":
            depth += 1
            if depth > MAX_TOML_DEPTH:
                return depth, line
        elif c in "]}":
            depth = max(depth - 1, 0)
        i += 1
    return None


def _mapping_depth(data: Any) -> int:
    """The nesting depth of parsed TOML (tables and arrays), without recursion."""
    deepest, stack = 0, [(data, 0)]  # the document itself is level 0
    while stack:
        value, level = stack.pop()
        deepest = max(deepest, level)
        if deepest > MAX_TOML_DEPTH:
            break
        children = value.values() if isinstance(value, dict) else value
        stack.extend((child, level + 1) for child in children
                     if isinstance(child, dict | list))
    return deepest


def _read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """The parsed TOML of ``path`` and its text (read through
    :func:`mesg.files.read_input_text`: a regular file of at most
    :data:`~mesg.files.TOML_LIMIT` bytes; a UTF-8 byte-order mark is dropped)."""
    from mesg.files import TOML_LIMIT, input_name, read_input_text

    name = input_name(path, "parameter file", ParameterFileError)
    text = read_input_text(path, noun="parameter file", max_bytes=TOML_LIMIT,
                           error=ParameterFileError)
    too_deep = _toml_depth_problem(text)
    limit = (f"nested deeper than {MAX_TOML_DEPTH} levels of arrays and tables; at most "
             f"{MAX_TOML_DEPTH} are allowed")
    if too_deep is not None:
        raise ParameterFileError(f"{name} (line {too_deep[1]}): {limit}")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterFileError(f"{name}: TOML syntax error: {exc}") from None
    except RecursionError:
        raise ParameterFileError(f"{name}: {limit}") from None
    if _mapping_depth(data) > MAX_TOML_DEPTH:  # dotted keys (a.b.c... = 1), [a.b.c...]
        raise ParameterFileError(f"{name}: {limit}")
    return data, text


def _default_mapping() -> dict[str, Any]:
    text = resources.files("mesg").joinpath(DEFAULT_PARAMS_FILE).read_text(encoding="utf-8")
    return tomllib.loads(text)


def params_from_mapping(data: Mapping[str, Any], *, base: Mapping[str, Any] | None = None,
                        source: str = "<mapping>", text: str | None = None) -> GyroParams:
    """Build a validated :class:`GyroParams` from a TOML-shaped mapping.

    Parameters
    ----------
    data : mapping
        Sections ``rotor``, ``electronics``, ``controller``; any subset of keys.
    base : mapping, optional
        The mapping ``data`` overrides; the embedded Table 1 when omitted.
    source : str
        Name used in error messages and kept in ``GyroParams.source``.
    text : str, optional
        The file text ``data`` was parsed from, to quote line numbers in errors.

    Returns
    -------
    GyroParams

    Raises
    ------
    ParameterError
        Unknown section or key, wrong type, non-finite or out-of-range value, wrong
        per-axis length, inconsistent controller polynomials.
    """
    ctx = _Context(source, text)
    _check_structure(data, ctx)
    merged = _merge(_default_mapping() if base is None else base, data)

    def get(section: str, key: str) -> Any:
        rule = _SCHEMA[section][key]
        owner = ctx if key in data.get(section, {}) else _Context("base parameters", None)
        return _value(merged[section][key], owner.where(section, key), rule)

    rotor_in, elec_in = merged.get("rotor", {}), merged.get("electronics", {})
    for section, body in (("rotor", rotor_in), ("electronics", elec_in)):
        for key in _SCHEMA[section]:
            if key not in body and key not in _OPTIONAL[section]:
                raise ParameterError(f"{ctx.where(section, key)}: missing; expected "
                                     f"{_SCHEMA[section][key].describe()}")

    spin_rpm = get("rotor", "spin_rpm")
    omega = spin_rpm * 2.0 * math.pi / 60.0
    C = get("rotor", "C")
    # H and lambda follow the spin rate and C unless the merged mapping states them.
    if "H" in rotor_in:
        H = get("rotor", "H")
    else:
        H = _derived_value(get("rotor", "Jz") * omega, "H", "Jz x spin_rpm x 2 pi / 60", ctx)
    if "lambda" in rotor_in:
        lam = get("rotor", "lambda")
    else:
        lam = tuple(_derived_value(c * omega, "lambda", "C x spin_rpm x 2 pi / 60", ctx)
                    for c in C)
    gap, radius = _geometry(rotor_in, get, ctx)
    rotor = Rotor(Jz=get("rotor", "Jz"), Je=get("rotor", "Je"), spin_rpm=spin_rpm, C=C,
                  H=H, lam=lam, gap_m=gap, radius_m=radius)
    electronics = Electronics(
        Kv=get("electronics", "Kv"), Ka=get("electronics", "Ka"), Ks=get("electronics", "Ks"),
        Kn=get("electronics", "Kn"), dac_limit_v=get("electronics", "dac_limit_v"),
        sample_rate_hz=get("electronics", "sample_rate_hz"),
        compute_delay_samples=get("electronics", "compute_delay_samples"),
        antialias_hz=get("electronics", "antialias_hz") if "antialias_hz" in elec_in else None,
        pickoff_skew_rad=(get("electronics", "pickoff_skew_rad")
                          if "pickoff_skew_rad" in elec_in else 0.0))
    if electronics.antialias_hz is not None \
            and electronics.antialias_hz > 1e3 * electronics.sample_rate_hz:
        raise ParameterError(f"{ctx.where('electronics', 'antialias_hz')}: "
                             f"{electronics.antialias_hz:g} Hz; expected at most 1000 x "
                             f"sample_rate_hz = {1e3 * electronics.sample_rate_hz:g} Hz (omit "
                             "the key for no filter)")
    controller = _controller(merged.get("controller", {}), data.get("controller", {}), ctx)
    _below_nyquist(controller, electronics.sample_rate_hz, data, ctx)
    _rotor_within_sampling(rotor, electronics, ctx)
    params = GyroParams(rotor=rotor, electronics=electronics, controller=controller,
                        source=source)
    _warn_if_odd(params, ctx)
    return params


def _derived_value(value: float, key: str, formula: str, ctx: _Context) -> float:
    """A derived H or lambda, held to the rule of its key."""
    rule = _SCHEMA["rotor"][key]
    try:
        return _number(value, f"{ctx.name}: [rotor] {key} = {formula}", rule)
    except ParameterError as exc:
        raise ParameterError(f"{exc} (derived; give {key} or change the keys it comes "
                             "from)") from None


def _geometry(rotor_in: Mapping[str, Any], get: Callable[[str, str], Any], ctx: _Context
              ) -> tuple[float | None, float | None]:
    """``gap_m`` and ``radius_m``: both or neither (the contact check needs the ratio)."""
    given = [key for key in ("gap_m", "radius_m") if key in rotor_in]
    if not given:
        return None, None
    if len(given) == 1:
        other = "radius_m" if given[0] == "gap_m" else "gap_m"
        raise ParameterError(f"{ctx.where('rotor', given[0])}: given without {other}; the "
                             "contact check needs both (largest tilt = gap_m / radius_m): "
                             f"give {other} too, or neither")
    return get("rotor", "gap_m"), get("rotor", "radius_m")


def _controller(merged: Mapping[str, Any], given: Mapping[str, Any], ctx: _Context
                ) -> ControllerSpec:
    specs = {}
    for key, rule in _SCHEMA["controller"].items():
        if key in merged:
            where = ctx.where("controller", key) if key in given else f"base [controller] {key}"
            specs[key] = _value(merged[key], where, rule)
    has_num, has_den = "num" in merged, "den" in merged
    if has_num != has_den:
        missing = "den" if has_num else "num"
        raise ParameterError(f"{ctx.where('controller')}: an explicit Gc needs both num and "
                             f"den; '{missing}' is missing")
    if has_num:
        num = _polynomial(merged["num"], ctx.where("controller", "num"))
        den = _polynomial(merged["den"], ctx.where("controller", "den"))
        if len(num) > len(den):
            raise ParameterError(f"{ctx.where('controller', 'num')}: Gc must be proper; num "
                                 f"has degree {len(num) - 1} > den degree {len(den) - 1}")
        specs["num"], specs["den"] = num, den
        unused = [key for key in _DESIGN_ONLY_KEYS if key in given]
        if unused:
            raise ParameterError(
                f"{ctx.where('controller', unused[0])}: {', '.join(unused)} "
                f"{'has' if len(unused) == 1 else 'have'} no effect with an explicit Gc "
                "(num, den): they specify the lag-lead design; give one or the other")
    return ControllerSpec(**specs)


# The [controller] keys that only the lag-lead design reads; the margin specifications
# and the damped D's knobs apply to an explicit Gc too.
_DESIGN_ONLY_KEYS = ("stiffness_increase_pct", "stiffness_ref_hz", "lead_ratio", "lag_zero_hz",
                     "lag_ratio")


def _below_nyquist(controller: ControllerSpec, fs: float, data: Mapping[str, Any],
                   ctx: _Context) -> None:
    """The controller's frequencies lie below the DSP's Nyquist frequency: the design
    works on the sampled loop's band (its crossover search ends there)."""
    for key in ("stiffness_ref_hz", "lag_zero_hz"):
        value = getattr(controller, key)
        if value < fs / 2:
            continue
        given = key in data.get("controller", {})
        where = ctx.where("controller", key) if given else f"base [controller] {key}"
        raise ParameterError(f"{where} = {value:g}: out of range; expected a number > 0 and "
                             f"below the Nyquist frequency sample_rate_hz / 2 = {fs / 2:g} Hz")


#: How far above the sample rate the rotor's fastest natural rate may lie: the DSP model
#: samples the rotor exactly (a matrix exponential over one period), which loses every
#: digit and then overflows when a mode turns through ~1e3 cycles a sample and more.
RATE_PER_SAMPLE = 1e3


def _rotor_within_sampling(rotor: Rotor, electronics: Electronics, ctx: _Context) -> None:
    """The rotor's nutation, negative-stiffness and damping rates lie at most
    RATE_PER_SAMPLE times the sample rate (ParameterError naming the keys)."""
    two_pi, fs = 2.0 * math.pi, electronics.sample_rate_hz
    je = math.sqrt(rotor.Je[0] * rotor.Je[1])
    rates = [("nutation H / sqrt(Je_x Je_y) / 2 pi", "[rotor] H (Jz x spin) and Je",
              rotor.H / je / two_pi)]
    rates += [(f"negative-stiffness frequency sqrt(Kn / Je)_{axis} / 2 pi",
               "[electronics] Kn and [rotor] Je", math.sqrt(kn / j) / two_pi)
              for axis, kn, j in zip("xy", electronics.Kn, rotor.Je, strict=True)]
    rates += [(f"damping rate (C / Je)_{axis} / 2 pi", "[rotor] C and Je", c / j / two_pi)
              for axis, c, j in zip("xy", rotor.C, rotor.Je, strict=True)]
    for what, keys, hz in rates:
        if not hz <= RATE_PER_SAMPLE * fs:
            raise ParameterError(
                f"{ctx.name}: {keys}: the rotor's {what} = {hz:.4g} Hz; expected at most "
                f"{RATE_PER_SAMPLE:g} x sample_rate_hz = {RATE_PER_SAMPLE * fs:.4g} Hz (the "
                "DSP model samples the rotor exactly)")


#: Relative slack of the rigid-body inertia rule: moments rounded to a few digits (a
#: thin disc's Jz = 2 Je to the last digit given) are not warned about.
INERTIA_SLACK = 1e-3


def inertia_warnings(rotor: Rotor) -> list[str]:
    """What is physically odd about the rotor's principal moments (Jz axial, Je_x and
    Je_y radial), one sentence each; empty when nothing is.

    A rigid body's principal moments obey the triangle inequality: each is at most the
    sum of the other two, Jz <= Je_x + Je_y (Jz <= 2 Je when isotropic: a thin disc is
    the limit), Je_x <= Je_y + Jz and Je_y <= Je_x + Jz (within :data:`INERTIA_SLACK`).
    A rotor with Jz < sqrt(Je_x Je_y) is longer than it is wide: its nutation
    Jz omega / sqrt(Je_x Je_y) lies below the spin rate.
    """
    jx, jy = rotor.Je
    jz = rotor.Jz
    slack = 1.0 + INERTIA_SLACK
    rule = ("principal moments obey the triangle inequality Jz <= Je_x + Je_y, "
            "Je_x <= Je_y + Jz, Je_y <= Je_x + Jz")
    out = []
    if jx == jy:
        if jz > 2.0 * jx * slack:
            out.append(f"Jz/Je = {jz / jx:.3g} exceeds 2, which no rigid body allows "
                       f"(its {rule}; isotropic: Jz <= 2 Je)")
        elif jz < jx:
            out.append(f"Jz/Je = {jz / jx:.3g} < 1: a rotor longer than it is wide; its "
                       "nutation falls below the spin rate")
        return out
    for name, value, others, total in (("Jz", jz, "Je_x + Je_y", jx + jy),
                                       ("Je_x", jx, "Je_y + Jz", jy + jz),
                                       ("Je_y", jy, "Je_x + Jz", jx + jz)):
        if value > total * slack:
            out.append(f"{name} = {value:.4g} kg m^2 exceeds {others} = {total:.4g} kg m^2, "
                       f"which no rigid body allows (its {rule})")
    mean = math.sqrt(jx * jy)
    if jz < mean:
        out.append(f"Jz = {jz:.4g} kg m^2 < sqrt(Je_x Je_y) = {mean:.4g} kg m^2: a rotor "
                   f"longer than it is wide; its nutation (Jz/sqrt(Je_x Je_y) = "
                   f"{jz / mean:.3g} x the spin rate) falls below the spin rate")
    return out


def _warn_if_odd(params: GyroParams, ctx: _Context) -> None:
    r = params.rotor
    for message in inertia_warnings(r):
        warnings.warn(f"{ctx.name}: {message}", MesgWarning, stacklevel=3)
    if r.gap_m is not None and r.radius_m is not None and r.gap_m >= r.radius_m:
        warnings.warn(f"{ctx.name}: gap_m = {r.gap_m:g} m >= radius_m = {r.radius_m:g} m: an "
                      "electrode gap at the rim as large as the rotor's radius is not a "
                      f"physical geometry (contact tilt {r.gap_m / r.radius_m:.3g} rad is "
                      "beyond the small-angle model)", MesgWarning, stacklevel=3)
    e = params.electronics
    if e.antialias_hz is not None and e.antialias_hz >= e.sample_rate_hz / 2:
        warnings.warn(f"{ctx.name}: antialias_hz = {e.antialias_hz:g} Hz is not below the "
                      f"Nyquist frequency {e.sample_rate_hz / 2:g} Hz: it does not stop "
                      "aliasing", MesgWarning, stacklevel=3)
    if e.compute_delay_samples > 1.0:
        warnings.warn(f"{ctx.name}: compute_delay_samples = {e.compute_delay_samples:g} "
                      "exceeds one sample", MesgWarning, stacklevel=3)


def load_params(path: str | Path | None = None, *, base: GyroParams | None = None
                ) -> GyroParams:
    """Load a parameter set.

    Parameters
    ----------
    path : path, optional
        A TOML parameter file. Without it the embedded default (seed Table 1) is
        returned.
    base : GyroParams, optional
        The set the file overrides (the embedded default when omitted). Used to build a
        nominal set as "the true set plus what the designer believes differently".

    Returns
    -------
    GyroParams

    Raises
    ------
    ParameterFileError
        The file is missing, unreadable, not a regular file, larger than
        :data:`mesg.files.TOML_LIMIT`, nested deeper than :data:`MAX_TOML_DEPTH` or
        not valid TOML (the message gives the line).
    ParameterError
        A value is invalid (see :func:`params_from_mapping`).
    """
    base_mapping = None if base is None else _base_mapping(base)
    if path is None:
        if base is not None:
            return base
        return params_from_mapping({}, source="default (seed Table 1)")
    data, text = _read_toml(path)
    path = Path(path)
    if base is None:
        source = str(path)
    elif base.source == str(path) or base.source.endswith(f" + {path}"):
        source = base.source  # a file applied over itself again changes nothing
    else:
        source = f"{base.source} + {path}"
    return params_from_mapping(data, base=base_mapping, source=source, text=text)


def _base_mapping(params: GyroParams) -> dict[str, Any]:
    """A mapping that rebuilds ``params`` exactly, with H and lambda left derived
    when they equal the derived values (so that an override of C or spin_rpm in the
    file still moves them)."""
    mapping = params.to_mapping()
    r = params.rotor
    omega = r.spin_rad_s
    if r.H == r.Jz * omega:
        del mapping["rotor"]["H"]
    if r.lam == (r.C[0] * omega, r.C[1] * omega):
        del mapping["rotor"]["lambda"]
    return mapping
