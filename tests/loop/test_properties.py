"""Property tests over random valid parameter sets: the exact decouplings hold to the
floating-point floor (at least 250 dB below the sensing response).

The floor is 250 dB away from the rotor's own lightly damped modes. Within a few
per cent of a nutation frequency the 2x2 loop matrix is nearly singular (its
determinant carries the rotor's a^2 + b^2, which D cancels only algebraically), and
double precision resolves the zero coupling only to about eps times the resonance's
amplification: -250 dB is then out of reach for the smallest dampings drawn here
(C = 1e-12, a quality factor near 2000). Those frequencies are checked against that
bound instead (``_floor_db``); Table 1 (damping ratio 0.012) reaches -250 dB even at
its nutation (``test_table1_decouples_to_250_db_at_its_nutation``).

CI runs a fixed (derandomised) set of examples so that a run cannot fail by the draw;
``HYPOTHESIS_PROFILE=explore`` searches 500 new examples per test.
"""

import os
import warnings

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import mesg
from mesg.errors import DesignError, MesgWarning
from mesg.params import params_from_mapping
from mesg.response import db

F_HZ = np.array([0.3, 1.0, 10.0, 100.0, 399.0, 1000.0, 5000.0])
FLOOR_DB = -250.0


def _log_uniform(lo, hi):
    return st.floats(np.log10(lo), np.log10(hi)).map(lambda x: float(10**x))


def _axis(lo, hi, anisotropic):
    if anisotropic:
        return st.tuples(_log_uniform(lo, hi), _log_uniform(lo, hi)).map(list)
    return _log_uniform(lo, hi)


@st.composite
def parameter_sets(draw, anisotropic):
    je = draw(_axis(3e-13, 3e-12, anisotropic))
    je_max = max(je) if isinstance(je, list) else je
    return {
        "rotor": {"Je": je, "Jz": draw(st.floats(1.5, 1.99)) * je_max,
                  "spin_rpm": draw(_log_uniform(5e3, 3e4)),
                  "C": draw(_axis(1e-12, 1e-10, anisotropic))},
        "electronics": {"Kv": draw(_axis(1e-9, 4e-9, anisotropic)),
                        "Ka": draw(_axis(1.5, 4.0, anisotropic)),
                        "Ks": draw(_axis(300.0, 900.0, anisotropic)),
                        "Kn": draw(_axis(1e-6, 6e-6, anisotropic))},
    }


def _loop(mapping, *options, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)  # odd-but-legal draws are fine here
        params = params_from_mapping(mapping)
        try:
            design = mesg.design_controller(params)
        except DesignError:
            assume(False)
    kw.setdefault("inner", "seed")  # the seed's exact decouplings are the properties here
    return mesg.Loop.build(params, mesg.LoopOptions(*options, **kw), design=design)


settings.register_profile("ci", max_examples=25, deadline=None, derandomize=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("explore", max_examples=500, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
SETTINGS = settings(settings.get_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci")))


def _floor_db(params, f_hz: np.ndarray) -> np.ndarray:
    """-250 dB, relaxed near a nutation frequency by the resonance's amplification
    |a|^2 / |a^2 + b^2| (per axis, the worse of the two), which bounds how far double
    precision can resolve a zero there."""
    r = params.rotor
    s = 2j * np.pi * f_hz
    worst = np.ones_like(f_hz)
    for je, c, lam in zip(r.Je, r.C, r.lam, strict=True):
        a, b = je * s**2 + c * s, r.H * s + lam
        worst = np.maximum(worst, np.abs(a) ** 2 / np.abs(a**2 + b**2))
    return FLOOR_DB + 20 * np.log10(worst)


def _rate_coupling_db(frf):
    """The worse axis's rate coupling at each frequency, dB."""
    worst = np.full(frf.frequency_hz.shape, -np.inf)
    for axis, other in (("x", "y"), ("y", "x")):
        direct = frf.path(f"rate_{axis}", f"rate_out_{axis}")
        sensing = frf.path(f"rate_{axis}", f"rate_out_{other}")
        worst = np.maximum(worst, db(direct / sensing))
    return worst


@SETTINGS
@given(mapping=st.one_of(parameter_sets(False), parameter_sets(True)))
def test_paper_formulation_full_loop_decouples_rate_to_the_floor(mapping):
    loop = _loop(mapping, "full", "paper")
    frf = mesg.closed_loop_frf(loop, F_HZ)
    assert np.all(_rate_coupling_db(frf) < _floor_db(loop.plant, F_HZ))


@SETTINGS
@given(mapping=parameter_sets(False))
def test_rigid_body_with_rigid_outer_decouples_rate_to_the_floor(mapping):
    # Exact for an isotropic rotor; for an anisotropic one the rigid-body outer
    # decoupler leaves M h M^-1 (h the per-axis loop) and is not exact.
    loop = _loop(mapping, "full", "rigid-body", outer="rigid-body")
    frf = mesg.closed_loop_frf(loop, F_HZ)
    assert np.all(_rate_coupling_db(frf) < _floor_db(loop.plant, F_HZ))


@SETTINGS
@given(mapping=st.one_of(parameter_sets(False), parameter_sets(True)),
       formulation=st.sampled_from(["paper", "rigid-body"]))
def test_inner_loop_decouples_positions_to_the_floor(mapping, formulation):
    loop = _loop(mapping, "inner", formulation)
    frf = mesg.closed_loop_frf(loop, F_HZ)
    for axis, other in (("x", "y"), ("y", "x")):
        ratio = frf.path(f"excite_{axis}", f"pos_{other}") / frf.path(f"excite_{axis}",
                                                                      f"pos_{axis}")
        assert np.all(db(ratio) < _floor_db(loop.plant, F_HZ))


def test_floor_bound_is_250_db_away_from_the_rotor_modes():
    # The relaxation only bites near a nutation: everywhere else the bound is -250 dB.
    params = params_from_mapping({"rotor": {"C": 1e-12}})
    nutation = params.rotor.H / params.rotor.Je[0] / (2 * np.pi)
    far = np.array([1.0, 10.0, 100.0, 5000.0])
    assert np.all(_floor_db(params, far) < FLOOR_DB + 0.1)
    # |a|^2/|a^2 + b^2| = x^2/|x^2 - 1| off resonance, x = f / f_nutation: 2.5 dB at 2x.
    assert _floor_db(params, np.array([2 * nutation]))[0] < FLOOR_DB + 2.6
    assert _floor_db(params, np.array([nutation]))[0] > FLOOR_DB + 40.0


def test_table1_decouples_to_250_db_at_its_nutation():
    params = mesg.load_params()
    nutation = params.rotor.H / params.rotor.Je[0] / (2 * np.pi)
    f = np.array([nutation * 0.999, nutation, 399.0, nutation * 1.001])
    frf = mesg.closed_loop_frf(mesg.Loop.build(params, mesg.LoopOptions("full", "paper",
                                                                       inner="seed")), f)
    assert np.all(_rate_coupling_db(frf) < FLOOR_DB)


@SETTINGS
@given(mapping=parameter_sets(True),
       configuration=st.sampled_from(["plain", "stiffness", "inner", "full"]),
       formulation=st.sampled_from(["paper", "rigid-body"]))
def test_state_space_interconnection_has_the_same_frequency_response(
        mapping, configuration, formulation):
    loop = _loop(mapping, configuration, formulation)
    f = np.array([5.0, 50.0, 500.0, 3000.0])
    ours = mesg.closed_loop_frf(loop, f).data
    theirs = mesg.loop_statespace(loop).frequency_response(2j * np.pi * f)
    column_max = np.abs(theirs).max(axis=1, keepdims=True)
    assert np.max(np.abs(ours - theirs) / column_max) < 1e-7
