"""The same loop built independently in python-control agrees with mesg's FRF.

The python-control model (tests/support/python_control.py) is assembled from its own
primitives and named-signal ``interconnect``, in a different realisation from mesg's.
"""

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from support.crossings import assert_crossings_on
from support.python_control import balanced_frequency_response, python_control_loop

import mesg
from mesg.params import params_from_mapping

# Inside the loop bandwidth a state-space evaluation loses digits to cancellation
# (the error signal Ks theta - phi_e, the D integrator's state at low frequency): about
# 1e-8 at 1 Hz, 1e-6 at 0.1 Hz, against mpmath. mesg's closed form does not (see
# test_frf_mpmath.py), so the 1e-9 comparison runs from 10 Hz up and a looser one below.
F_HZ = np.geomspace(10.0, 1e4, 31)
F_LOW_HZ = np.geomspace(0.1, 10.0, 9)

ANISOTROPIC = {"rotor": {"Je": [7.17e-13, 7.6e-13], "C": [4.21e-11, 3.7e-11]},
               "electronics": {"Ks": [590.0, 610.0], "Kn": [3.36e-6, 3.1e-6],
                               "Ka": [2.54, 2.6]}}


def _compare(ours, theirs, floor_ratio: float = 1e-9):
    column_max = np.abs(theirs).max(axis=1, keepdims=True)
    above = np.abs(theirs) > floor_ratio * column_max
    rel = np.abs(ours - theirs) / np.abs(theirs)
    return rel[above].max(), (np.abs(ours - theirs) / column_max)[~above].max(initial=0)


@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
def test_table1_matches_python_control(configuration, formulation):
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions(configuration, formulation,
                                                                inner="seed"))
    model = python_control_loop(loop)
    rel, floor = _compare(mesg.closed_loop_frf(loop, F_HZ).data,
                          balanced_frequency_response(model, F_HZ))
    assert rel < 1e-9
    assert floor < 1e-9
    rel_low, _ = _compare(mesg.closed_loop_frf(loop, F_LOW_HZ).data,
                          balanced_frequency_response(model, F_LOW_HZ))
    assert rel_low < 1e-5


@pytest.mark.parametrize("configuration", ["inner", "full"])
@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
def test_damped_decoupler_matches_python_control(configuration, formulation):
    """The damped D (the default), built independently as python-control transfer
    functions, against mesg's compiled closed form. Its residual couplings (below 1e-6
    of their column; the seed's D makes them exactly 0) come out of a cancellation that
    python-control's state-space evaluation resolves to ~1e-7 relative only (mpmath
    confirms mesg's to 1e-12 in test_frf_mpmath): they are compared as absolute errors
    on the column's scale."""
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions(configuration, formulation,
                                                                inner="damped"))
    rel, floor = _compare(mesg.closed_loop_frf(loop, F_HZ).data,
                          balanced_frequency_response(python_control_loop(loop), F_HZ),
                          floor_ratio=1e-6)
    # python-control resolves the damped loop's entries to ~1e-7 relative at worst (its
    # unbalanced per-frequency solve); mpmath holds mesg's to 1e-12 (test_frf_mpmath).
    # A wiring error in either model would show as O(1).
    assert rel < 1e-6
    assert floor < 1e-9


@pytest.mark.parametrize("outer_damping", [0.0, 0.05])
def test_rigid_body_outer_decoupler_matches_python_control(outer_damping):
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions(
        "full", "rigid-body", outer="rigid-body", outer_damping=outer_damping, inner="seed"))
    theirs = balanced_frequency_response(python_control_loop(loop), F_HZ)
    rel, floor = _compare(mesg.closed_loop_frf(loop, F_HZ).data, theirs)
    assert rel < 1e-9
    assert floor < 1e-9


@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner"])
@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
def test_anisotropic_and_mismatched_set_matches_python_control(configuration, formulation):
    plant = params_from_mapping(ANISOTROPIC)
    # The designer's belief differs from the plant: D, Kc and Gc from these values.
    nominal = params_from_mapping({"rotor": {"C": [5.0e-11, 3.0e-11], "Je": 7.3e-13},
                                   "electronics": {"Kn": 3.3e-6}}, base=plant.to_mapping())
    loop = mesg.Loop.build(plant, mesg.LoopOptions(configuration, formulation),
                           nominal=nominal)
    theirs = balanced_frequency_response(python_control_loop(loop), F_HZ)
    rel, floor = _compare(mesg.closed_loop_frf(loop, F_HZ).data, theirs)
    assert rel < 1e-9
    assert floor < 1e-9


@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_dac_break_point_margins_agree_with_python_control(inner):
    """Continuous margins at the torquer command (the DAC), against the independent
    python-control interconnection broken there (x axis, the y loop closed).

    python-control's stability_margins goes through a transfer function and at these
    coefficient scales misses the crossings near the nutation (it finds one gain
    crossing at 1370 Hz where the loop has three, and misplaces the phase crossings),
    so the reference is the independent model's own frequency response: every crossing
    mesg reports is checked on it (|L| = 1 with the reported phase; L real negative with
    the reported gain margin), and a dense grid of it shows no crossing mesg missed.
    """
    from mesg.margins import break_point_margins, gain_margins

    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner", inner=inner))
    ours = break_point_margins(loop, "dac", "continuous").axes[0]
    broken = python_control_loop(loop, broken_at_dac=True)
    A, (scale, _) = matrix_balance(broken.A, permute=False, separate=True)
    B, C = broken.B / scale[:, None], broken.C * scale[None, :]
    assert np.all(broken.D == 0)
    lx = control.ss(A + B[:, [1]] @ C[[1], :], B[:, [0]], -C[[0], :], [[0.0]])

    def theirs(f_hz):
        return np.atleast_1d(control.frequency_response(
            lx, 2 * np.pi * np.atleast_1d(f_hz)).complex).ravel()

    assert_crossings_on(ours, theirs, np.geomspace(0.05, 1e6, 100_000))
    down, _ = gain_margins(ours)
    assert (down < 2.0) if inner == "seed" else (down > 6.0)
