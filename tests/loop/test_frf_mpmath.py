"""mesg's exact loop FRF and return ratio against an independent 50-digit reference.

The reference (:mod:`support.mp_reference`) solves the block equations of DESIGN §1 as
one linear system in mpmath; it shares no code with :mod:`mesg.loop.frf`. Every entry
whose magnitude exceeds 1e-9 of the largest entry of its input column must agree to
1e-12 relative; the others (couplings at the floating-point floor) to 1e-13 of that
column maximum.

One refinement for the rate_out rows (O applied to the drive voltage, outside the
loop): where O Vd cancels — the small residual coupling of an anisotropic or
off-nominally compensated full loop, or next to the undamped nutation pole of the
exact rigid-body O — no double-precision evaluation can beat eps (|O| |Vd|)_ij, so
that is the denominator there (:func:`support.mp_reference.rounding_scale`); elsewhere
it equals |entry| and the rule is unchanged.
"""

from __future__ import annotations

import functools

import mpmath
import numpy as np
import pytest
from support import mp_reference as ref
from support.mp_reference import (
    masked_errors,
    mp_closed_loop,
    mp_outer,
    mp_return_ratio,
    rounding_scale,
    to_numpy,
)

import mesg
from mesg.params import params_from_mapping

REL_TOL = 1e-12
FLOOR_TOL = 1e-13
# 399 Hz sits next to the nutation frequency H/Je (398.9 Hz, Table 1); 1.27 kHz is
# near the crossover.
FREQUENCIES_HZ = np.array([0.1, 1.0, 31.6, 399.0, 1270.0, 1.0e4])

ANISOTROPIC = {
    "rotor": {"Je": [7.17e-13, 7.5e-13], "C": [4.21e-11, 3.9e-11]},
    "electronics": {"Ks": [590.0, 600.0], "Kn": [3.36e-6, 3.2e-6], "Kv": [1.94e-9, 1.9e-9],
                    "Ka": [2.54, 2.6]},
}
# A true plant that differs from the nominal Table 1 the designer uses.
MISMATCHED_PLANT = {
    "rotor": {"Jz": 1.44e-12, "Je": [7.3e-13, 7.22e-13], "C": [3.9e-11, 4.5e-11]},
    "electronics": {"Kv": [1.9e-9, 1.97e-9], "Ks": [585.0, 596.0], "Kn": [3.5e-6, 3.3e-6]},
}

PARAM_SETS = ("table1", "anisotropic", "mismatched")

# (configuration, outer decoupler, outer damping ratio)
VARIANTS = (
    ("plain", "paper", 0.0),
    ("stiffness", "paper", 0.0),
    ("inner", "paper", 0.0),
    ("full", "paper", 0.0),
    ("full", "rigid-body", 0.0),
    ("full", "rigid-body", 0.05),
)
FORMULATIONS = ("rigid-body", "paper")


@functools.cache
def base_loop(name: str) -> mesg.Loop:
    table1 = mesg.load_params()
    if name == "table1":
        return mesg.Loop.build(table1)
    if name == "anisotropic":
        return mesg.Loop.build(params_from_mapping(ANISOTROPIC, source="anisotropic"))
    if name == "mismatched":
        plant = params_from_mapping(MISMATCHED_PLANT, source="mismatched plant")
        return mesg.Loop.build(plant, mesg.LoopOptions(), nominal=table1)
    raise KeyError(name)


def make_loop(name: str, configuration: str, formulation: str, outer: str = "paper",
              outer_damping: float = 0.0, stiffness_comp: float | None = None,
              inner: str = "seed") -> mesg.Loop:
    """Loop.build(plant, options, nominal=...) without designing Gc again (the design
    depends on the nominal set only)."""
    options = mesg.LoopOptions(configuration, formulation, stiffness_comp=stiffness_comp,
                               outer=outer, outer_damping=outer_damping, inner=inner)
    loop = base_loop(name)
    return mesg.Loop(loop.plant, loop.nominal, loop.design, options)


def check(actual: np.ndarray, reference: np.ndarray, what: str, scale=None,
          rel_floor: float = 1e-9) -> None:
    rel, floor = masked_errors(actual, reference, scale=scale, rel_floor=rel_floor)
    assert rel <= REL_TOL and floor <= FLOOR_TOL, (
        f"{what}: max relative error {rel:.2e} (tol {REL_TOL:g}), max floor error "
        f"{floor:.2e} of the column maximum (tol {FLOOR_TOL:g})")


def check_closed_loop(loop: mesg.Loop, actual: np.ndarray, f: float, what: str,
                      rel_floor: float = 1e-9) -> None:
    reference = to_numpy(mp_closed_loop(loop, f))
    check(actual, reference, f"{what} at {f:g} Hz",
          scale=rounding_scale(reference, to_numpy(mp_outer(loop, f))), rel_floor=rel_floor)


def test_reference_is_not_trivial():
    """The mismatched set really is mismatched, the anisotropic set anisotropic."""
    assert not base_loop("anisotropic").plant.isotropic
    loop = base_loop("mismatched")
    assert loop.plant != loop.nominal
    assert base_loop("table1").nominal is base_loop("table1").plant


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("configuration, outer, outer_damping", VARIANTS)
@pytest.mark.parametrize("name", PARAM_SETS)
def test_closed_loop_matches_mpmath(name, configuration, outer, outer_damping, formulation):
    loop = make_loop(name, configuration, formulation, outer, outer_damping)
    frf = mesg.closed_loop_frf(loop, FREQUENCIES_HZ)
    assert frf.data.shape == (FREQUENCIES_HZ.size, 6, 4)
    assert tuple(frf.inputs) == mesg.INPUTS and tuple(frf.outputs) == mesg.OUTPUTS
    for i, f in enumerate(FREQUENCIES_HZ):
        check_closed_loop(loop, frf.data[i], f, f"{name} {configuration} {formulation} "
                          f"outer={outer} zeta={outer_damping}")


@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("configuration, outer", [("inner", "paper"), ("full", "paper"),
                                                  ("full", "rigid-body")])
@pytest.mark.parametrize("name", PARAM_SETS)
def test_damped_decoupler_matches_mpmath(name, configuration, outer, formulation):
    """The damped D (the default) through the compiled kernel, against the mpmath
    reference built from its definition P^-1 (M + Delta I) diag(P/a).

    Its cross-axis position coupling is no longer exactly 0 but about 1e-9 of the
    column at 1 Hz (the added damping, suppressed by (1 + L)^2), which the closed form
    obtains through a cancellation: that entry is held to 1e-13 of its column's
    largest entry (absolute), every entry above 1e-6 of it to 1e-12 relative."""
    loop = make_loop(name, configuration, formulation, outer, inner="damped")
    assert loop.inner_damping[0] > 0
    frf = mesg.closed_loop_frf(loop, FREQUENCIES_HZ)
    for i, f in enumerate(FREQUENCIES_HZ):
        check_closed_loop(loop, frf.data[i], f, f"{name} {configuration} {formulation} "
                          f"outer={outer} damped D", rel_floor=1e-6)


@pytest.mark.parametrize("configuration, stiffness_comp",
                         [("stiffness", 0.7), ("inner", 1.3), ("full", 0.0)])
@pytest.mark.parametrize("name", PARAM_SETS)
def test_closed_loop_off_nominal_compensation(name, configuration, stiffness_comp):
    loop = make_loop(name, configuration, "rigid-body", stiffness_comp=stiffness_comp)
    frf = mesg.closed_loop_frf(loop, FREQUENCIES_HZ)
    for i, f in enumerate(FREQUENCIES_HZ):
        check_closed_loop(loop, frf.data[i], f, f"{name} {configuration} k={stiffness_comp}")


@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
@pytest.mark.parametrize("name", PARAM_SETS)
def test_return_ratio_matches_mpmath(name, configuration):
    loop = make_loop(name, configuration, "rigid-body")
    ratio = mesg.loop_return_ratio(loop, 2j * np.pi * FREQUENCIES_HZ)
    assert ratio.shape == (FREQUENCIES_HZ.size, 2, 2)
    for i, f in enumerate(FREQUENCIES_HZ):
        check(ratio[i], to_numpy(mp_return_ratio(loop, f)),
              f"{name} {configuration} return ratio at {f:g} Hz")


def test_reference_routines_agree():
    """The reference's two routines close on each other: with the loop broken at the
    controller output, u = -(I + L)^-1 Gc phi_e, so the closed loop from excitation to
    drive is -Gc Ka D (I + L)^-1 (a check of the reference itself)."""
    for name, configuration in (("anisotropic", "inner"), ("mismatched", "full"),
                                ("table1", "stiffness")):
        loop = make_loop(name, configuration, "paper")
        for f in (1.0, 399.0, 1.0e4):
            with mpmath.workdps(ref.DPS):
                s = mpmath.mpc(0, 2 * mpmath.pi * f)
                L = ref.mp_return_ratio_at_s(loop, s)
                closed = ref.mp_closed_loop_at_s(loop, s)
                D = ref._Set(loop.nominal).inner(s) if loop.options.configuration.has_inner \
                    else mpmath.eye(2)
                Ka = mpmath.diag([mpmath.mpf(v) for v in loop.plant.electronics.Ka])
                gc = ref._controller(loop, s)
                drive = -gc * Ka * D * mpmath.inverse(mpmath.eye(2) + L)
                err = max(abs(drive[i, j] - closed[2 + i, 2 + j]) for i in range(2)
                          for j in range(2))
                assert err <= mpmath.mpf(10) ** (-40) * mpmath.norm(drive), (name, f)


def test_solution_scale_resolves_a_decoupled_residue():
    """Near 1 Hz the full rigid-body loop's excite_y -> pos_x entry is a residue of
    about 3e-9 of its column, left where D's decoupling (the damped D, mesg's
    default) cancels terms of the column's size: its Skeel bound is 1e5-1e6 times
    the entry, and mesg's error is within 1e-12 of the larger of the two everywhere
    (``bench_frf``'s rule)."""
    loop = make_loop("table1", "full", "rigid-body", inner="damped")
    f = 1.001
    reference = to_numpy(mp_closed_loop(loop, f))
    scale = ref.solution_scale(loop, f)
    assert np.all(scale >= 0.5 * np.abs(reference))
    residue = abs(reference[0, 3]) / np.abs(reference[:, 3]).max()
    assert 1e-9 < residue < 1e-8
    assert scale[0, 3] > 1e5 * abs(reference[0, 3])
    actual = mesg.closed_loop_frf(loop, np.array([f])).data[0]
    bound = np.maximum(np.abs(reference), scale)
    assert np.max(np.abs(actual - reference) / bound) < 1e-12
