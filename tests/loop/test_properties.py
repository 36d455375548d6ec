"""Property tests over random valid parameter sets: the exact decouplings hold to the
floating-point floor (at least 250 dB below the sensing response)."""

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
    return mesg.Loop.build(params, mesg.LoopOptions(*options, **kw), design=design)


SETTINGS = settings(max_examples=25, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])


def _rate_coupling_db(frf):
    worst = -np.inf
    for axis, other in (("x", "y"), ("y", "x")):
        direct = frf.path(f"rate_{axis}", f"rate_out_{axis}")
        sensing = frf.path(f"rate_{axis}", f"rate_out_{other}")
        worst = max(worst, float(np.max(db(direct / sensing))))
    return worst


@SETTINGS
@given(mapping=st.one_of(parameter_sets(False), parameter_sets(True)))
def test_paper_formulation_full_loop_decouples_rate_to_the_floor(mapping):
    frf = mesg.closed_loop_frf(_loop(mapping, "full", "paper"), F_HZ)
    assert _rate_coupling_db(frf) < FLOOR_DB


@SETTINGS
@given(mapping=parameter_sets(False))
def test_rigid_body_with_rigid_outer_decouples_rate_to_the_floor(mapping):
    # Exact for an isotropic rotor; for an anisotropic one the rigid-body outer
    # decoupler leaves M h M^-1 (h the per-axis loop) and is not exact.
    frf = mesg.closed_loop_frf(_loop(mapping, "full", "rigid-body", outer="rigid-body"), F_HZ)
    assert _rate_coupling_db(frf) < FLOOR_DB


@SETTINGS
@given(mapping=st.one_of(parameter_sets(False), parameter_sets(True)),
       formulation=st.sampled_from(["paper", "rigid-body"]))
def test_inner_loop_decouples_positions_to_the_floor(mapping, formulation):
    frf = mesg.closed_loop_frf(_loop(mapping, "inner", formulation), F_HZ)
    for axis, other in (("x", "y"), ("y", "x")):
        ratio = frf.path(f"excite_{axis}", f"pos_{other}") / frf.path(f"excite_{axis}",
                                                                      f"pos_{axis}")
        assert np.max(db(ratio)) < FLOOR_DB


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
