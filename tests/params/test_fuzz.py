"""Fuzz of the parameter schema: no valid-looking file reaches an internal error.

Hypothesis writes TOML parameter files that override any key of the schema
(``mesg.params.loading._SCHEMA``, plus an explicit Gc's ``num``/``den``) with values
from plausible (Table 1 scaled by 1e-3 to 1e3, per-axis pairs apart) to extreme but
typed (0, negatives, 1e-300, 1e300, integers beyond a float, NaN and infinity) and
wrongly typed (strings such as "nan", booleans, lists of the wrong length, tables).
Each file, alone or as a ``--nominal`` file over another, goes through the library
path of ``mesg params`` (load, derived values, the loop and its controller design, the
JSON summary) and of a cheap ``mesg frf`` / ``mesg stability`` (a few points of the
continuous and the DSP response, both verdicts). Asserted:

* the only exceptions are :class:`~mesg.errors.MesgError` subclasses, with a one-line
  message;
* the only warnings are :class:`~mesg.errors.MesgWarning` (no numpy overflow or
  invalid-value warning, which would mean a silent inf or NaN);
* when nothing was raised, no number of the result is a silent NaN (or inf): derived
  values, controller, design figures, every reported crossing, the responses.

CI runs a fixed (derandomised) set of examples; ``HYPOTHESIS_PROFILE=explore`` draws
new ones (``max_examples`` 2000).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import tomllib
import warnings
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mesg.errors import MesgError, MesgWarning
from mesg.guard import loop_stability
from mesg.io import strict_json
from mesg.loop.config import Loop
from mesg.loop.frf import closed_loop_frf
from mesg.params import DEFAULT_PARAMS_FILE, derived, load_params
from mesg.params.loading import _SCHEMA
from mesg.summary import params_summary
from mesg.verification import verification_options

DEFAULT = tomllib.loads(
    resources.files("mesg").joinpath(DEFAULT_PARAMS_FILE).read_text(encoding="utf-8"))
# Typical magnitudes of the keys Table 1 leaves out.
TYPICAL = {("rotor", "H"): 1.8e-9, ("rotor", "lambda"): 5.3e-8,
           ("rotor", "gap_m"): 3e-6, ("rotor", "radius_m"): 2e-3}

settings.register_profile("fuzz-ci", max_examples=1200, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("fuzz-explore", max_examples=2000, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
SETTINGS = settings(settings.get_profile(
    "fuzz-explore" if os.environ.get("HYPOTHESIS_PROFILE") == "explore" else "fuzz-ci"))

# ----------------------------------------------------------------------------------
# Strategies
# ----------------------------------------------------------------------------------

EXTREME = [0.0, -0.0, 0, -1.0, -1, 1e-300, 5e-324, 1e300, 1.7976931348623157e308,
           math.nan, math.inf, -math.inf, 1, 10**400,
           # the edges of the accepted magnitudes (mesg.params.loading.TINY, HUGE)
           1e-30, 9.99e-31, 1e30, 1.01e30]
WRONG = [True, False, "nan", "1.0", "", [], [1.0, 2.0, 3.0], [1.0], {"x": 1.0},
         [[1.0, 2.0], 1.0], ["1", 2.0]]


def _typical(section: str, key: str) -> float:
    value = DEFAULT.get(section, {}).get(key, TYPICAL.get((section, key), 1.0))
    return float(value[0] if isinstance(value, list) else value)


def _scaled(typical: float) -> st.SearchStrategy:
    """Plausible: the typical value times 10**[-3, 3] (and now and then exactly it)."""
    return st.one_of(st.just(typical),
                     st.floats(-3.0, 3.0).map(lambda e: float(typical * 10.0**e)))


def _bad() -> st.SearchStrategy:
    """Extreme but typed, or wrongly typed."""
    return st.one_of(st.sampled_from(EXTREME), st.sampled_from(WRONG),
                     st.floats(allow_nan=True, allow_infinity=True))


@st.composite
def _value(draw, section: str, key: str, bad: bool):
    """A plausible number or per-axis pair; ``bad``: an extreme or wrongly typed value
    (for a per-axis key, also in one place of a pair)."""
    typical = _typical(section, key)
    per_axis = _SCHEMA[section][key].per_axis
    if not bad:
        if per_axis and draw(st.booleans()):
            return [draw(_scaled(typical)), draw(_scaled(typical))]
        return draw(_scaled(typical))
    if per_axis and draw(st.booleans()):
        pair = [draw(_scaled(typical)), draw(_bad())]
        return pair if draw(st.booleans()) else pair[::-1]
    return draw(_bad())


def _polynomial() -> st.SearchStrategy:
    coefficient = st.one_of(st.floats(-3.0, 6.0).map(lambda e: float(10.0**e)),
                            st.floats(-3.0, 6.0).map(lambda e: float(-(10.0**e))),
                            st.sampled_from(EXTREME))
    return st.one_of(st.lists(coefficient, min_size=1, max_size=4),
                     st.sampled_from(WRONG))


GEOMETRY = ("gap_m", "radius_m")
GC = ("num", "den")
# What a file may override: every key of the schema; the geometry (both or neither) and
# an explicit Gc's num/den each as one choice, each also alone now and then.
CHOICES = [(section, key) for section, rules in _SCHEMA.items() for key in rules
           if key not in GEOMETRY] + [("rotor", GEOMETRY), ("controller", GC)]


@st.composite
def parameter_files(draw, max_keys: int = 6) -> dict:
    """A TOML-shaped mapping overriding a few keys, at most two of them badly."""
    chosen = draw(st.lists(st.sampled_from(CHOICES), max_size=max_keys, unique=True))
    n_bad = draw(st.sampled_from([0, 0, 0, 1, 1, 2]))
    bad = set(draw(st.permutations(chosen))[:n_bad]) if chosen else set()
    mapping: dict = {}
    for section, key in chosen:
        body = mapping.setdefault(section, {})
        if key == GEOMETRY:
            keys = GEOMETRY if draw(st.integers(0, 9)) else GEOMETRY[:1]
            for name in keys:
                body[name] = draw(_value(section, name, (section, key) in bad))
        elif key == GC:
            # Mostly a plausible lag-lead so that the explicit-Gc path goes deep.
            body["num"] = [2.0e3, 2.5e6, 1.0e9]
            body["den"] = [1.0, 3.0e4, 1.0e7]
            if (section, key) in bad:
                body[draw(st.sampled_from(GC))] = draw(_polynomial())
                if not draw(st.integers(0, 9)):
                    del body[draw(st.sampled_from(GC))]
        else:
            body[key] = draw(_value(section, key, (section, key) in bad))
    return mapping


# ----------------------------------------------------------------------------------
# TOML writer (tomllib only reads)
# ----------------------------------------------------------------------------------

def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_text(mapping: dict) -> str:
    lines = ["# fuzzed parameter file"]
    for section, body in mapping.items():
        lines.append(f"[{section}]")
        lines += [f'"{key}" = {_toml(value)}' if key == "lambda" else f"{key} = {_toml(value)}"
                  for key, value in body.items()]
    return "\n".join(lines) + "\n"


def test_toml_writer_round_trips():
    mapping = {"rotor": {"Je": [1e-300, 5e-324], "lambda": 0.0},
               "electronics": {"Ka": 10**400, "Kv": math.inf, "Ks": "nan"},
               "controller": {"num": [{"x": 1.0}, True]}}
    assert tomllib.loads(toml_text(mapping)) == mapping
    assert math.isnan(tomllib.loads(toml_text({"rotor": {"C": math.nan}}))["rotor"]["C"])


# ----------------------------------------------------------------------------------
# The library path and the checks
# ----------------------------------------------------------------------------------

def _finite(value, what: str) -> None:
    array = np.asarray(value, dtype=complex)
    assert np.all(np.isfinite(array)), f"{what} = {value!r}: not finite without an error"


def _check_margins(margins, what: str) -> None:
    for kind in ("gain_crossings", "phase_crossings"):
        for crossing in getattr(margins, kind):
            _finite([crossing.frequency_hz, crossing.margin], f"{what} {kind}")
    # NaN headline values mean "no crossing" (documented); with a crossing they are numbers.
    if margins.gain_crossings:
        _finite(margins.phase_margin_deg, f"{what} phase margin")
    if margins.phase_crossings:
        _finite(margins.gain_margin_db, f"{what} gain margin")


def _check_results(plant, nominal) -> None:
    """The library path of ``mesg params`` (without the DSP verification's box search),
    a cheap ``mesg frf`` and both stability verdicts, with the result checks."""
    for params in (plant, nominal):
        d = derived(params)
        for name in ("H", "lam", "Kc", "nutation_hz", "negative_stiffness_hz",
                     "precession_corner_hz", "scale_factor_v_per_rad_s",
                     "scale_factor_mv_per_dps", "range_dps"):
            _finite(getattr(d, name), f"derived {name}")
    loop = Loop.build(plant, verification_options(), nominal=nominal)
    design = loop.design
    c = design.controller
    _finite([c.gain, *c.zeros, *c.poles], "controller gain, zeros and poles")
    _finite([design.stiffness_increase_pct, design.delay_s, design.reference_hz],
            "design stiffness increase, delay, reference")
    if design.designed:
        _finite([design.crossover_hz, design.lead_center_hz, design.stiffness_ratio],
                "design crossover, lead centre, stiffness ratio")
    _check_margins(design.margins, "decoupled-axis margins")
    _check_margins(design.margins_with_delay, "decoupled-axis margins with delay")
    strict_json.dumps(params_summary(plant, nominal, design))

    _finite(loop.net_stiffness, "net stiffness")
    _finite(loop.stiffness_gain, "stiffness gain")
    frf = closed_loop_frf(loop, np.array([1.0, 10.0, 100.0, 1000.0]))
    _finite(frf.data, "continuous FRF")
    for domain in ("continuous", "digital"):
        status = loop_stability(loop, domain=domain)
        assert status.verdict in ("stable", "unstable", "marginal")
        _finite(status.growth, f"{domain} growth")
    fs = plant.electronics.sample_rate_hz
    from mesg.digital import DigitalOptions, digital_frf

    dfrf = digital_frf(loop, fs * np.array([1e-4, 1e-2, 0.3]), DigitalOptions())
    _finite(dfrf.data, "digital FRF")


def _run(files: list[dict], folder: Path) -> None:
    paths = []
    for index, mapping in enumerate(files):
        path = folder / f"file{index}.toml"
        path.write_text(toml_text(mapping), encoding="utf-8")
        paths.append(path)
    failed = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with np.errstate(over="warn", invalid="warn", divide="warn", under="ignore"):
            try:
                plant = load_params(paths[0])
                nominal = load_params(paths[1], base=plant) if len(paths) > 1 else plant
                _check_results(plant, nominal)
            except MesgError as exc:
                failed = str(exc)
                assert failed and "\n" not in failed, f"not one line: {failed!r}"
    for w in caught:
        assert "\n" not in str(w.message), f"warning not one line: {w.message!r}"
    # A run that ends in a MesgError may have overflowed on its way there; one that
    # succeeds must not have (the command line would print the numpy warning).
    strange = [w for w in caught if not issubclass(w.category, MesgWarning)]
    assert failed is not None or not strange, [
        f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})" for w in strange]


@pytest.fixture(scope="module")
def folder():
    with tempfile.TemporaryDirectory(prefix="mesg-fuzz-") as name:
        yield Path(name)


@SETTINGS
@given(files=st.one_of(st.tuples(parameter_files()),
                       st.tuples(parameter_files(), parameter_files(3))))
def test_valid_looking_files_raise_only_mesg_errors(files, folder):
    _run(list(files), folder)
