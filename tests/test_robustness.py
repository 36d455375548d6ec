"""Robust stability over a parameter box (mesg.robustness): the damping measure in both
domains and formulations, and bad input to the public functions."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import mesg
from mesg.errors import ConfigurationError
from mesg.guard import loop_stability
from mesg.robustness import (
    DEFAULT_BOX,
    ParameterBox,
    box_holds,
    box_loop,
    box_search,
    largest_box,
    scaled_params,
    stability_map,
    worst_damping,
)


@pytest.mark.parametrize("domain", ["continuous", "digital"])
def test_paper_formulation_case_angle_is_not_counted(table1, design, domain):
    """The paper formulation's case angle (theta = G T - Omega/s) is an exogenous
    integrator, at s = 0 / z = 1 exactly: it is not a loop pole, so the damping measure
    of the paper-formulation loop is that of the rigid-body one's loop poles (positive
    for Table 1, whose loop is stable in both), not -1 or 0."""
    options = mesg.LoopOptions("inner", "paper")
    loop = mesg.Loop.build(table1, options, design=design)
    assert loop_stability(loop, domain=domain).stable
    damping = worst_damping(loop, domain)
    assert damping > 0.1
    rigid = worst_damping(mesg.Loop.build(table1, mesg.LoopOptions("inner"), design=design),
                          domain)
    assert damping == pytest.approx(rigid, rel=1e-6)
    box = ParameterBox((("true", "Kv", 0.9, 1.1),))
    assert box_search(table1, design, options, box, domain, local_evaluations=0).stable


BAD_BOXES = [
    ((), "non-empty"),
    ((("true", "Kv", 0.8),), "expected (target, parameter, low, high)"),
    ((("true", "Kv", "0.8", 1.2),), "numeric factors"),
    ((("true", "Kv", math.nan, 1.2),), "nan"),
    ((("true", "Kv", 0.8, math.inf),), "inf"),
    ((("true", "kv", 0.8, 1.2),), "'kv'"),
    ((("truth", "Kv", 0.8, 1.2),), "'truth'"),
    ((("true", "Kv", 1.1, 1.2),), "0 < low <= 1 <= high"),
    (tuple(("true", "Kv", 0.9, 1.1) for _ in range(15)), "given twice"),
]


@pytest.mark.parametrize(("ranges", "fragment"), BAD_BOXES)
def test_a_bad_box_is_a_configuration_error_naming_the_value(ranges, fragment):
    with pytest.raises(ConfigurationError, match="box") as caught:
        ParameterBox(ranges)
    assert fragment in str(caught.value)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize(("factors", "fragment"), [
    ({"kv": 1.1}, "'kv'"), ({"Kv": math.nan}, "nan"), ({"Kv": -1.0}, "-1.0"),
    ({"Kv": 0.0}, "0.0"), ({"Je": "1.1"}, "'1.1'")])
def test_scaled_params_refuses_unknown_names_and_bad_factors(table1, factors, fragment):
    with pytest.raises(ConfigurationError) as caught:
        scaled_params(table1, factors)
    assert fragment in str(caught.value)


def test_box_functions_refuse_a_bad_point_map_or_domain(table1, design):
    options = mesg.LoopOptions("inner", "rigid-body")
    with pytest.raises(ConfigurationError, match=r"\(10,\)"):
        box_loop(DEFAULT_BOX, np.zeros(3), table1, design, options)
    for names in (("true.Kv",), ("true.Kv", "true.Kn", "true.Je"), "true.Kv,true.Kn"):
        with pytest.raises(ConfigurationError, match="map dimensions"):
            stability_map(table1, design, options, DEFAULT_BOX, names, 3)
    with pytest.raises(ConfigurationError, match="map points = 1"):
        stability_map(table1, design, options, DEFAULT_BOX, ("true.Kv", "true.Kn"), 1)
    small = ParameterBox((("true", "Kv", 0.9, 1.1),))
    for call in (lambda: box_search(table1, design, options, small, "analog"),
                 lambda: box_holds(table1, design, options, small, "analog"),
                 lambda: largest_box(table1, design, options, small, "analog")):
        with pytest.raises(ConfigurationError, match="'analog'"):
            call()


def test_true_factors_apply_to_the_given_plant(table1, design):
    """With a true plant that differs from the nominal set, the box's true factors apply
    to the plant and its estimate factors to the nominal set: the box's centre is the
    loop Loop.build(plant, nominal=nominal) itself, not the nominal loop."""
    from mesg.params import params_from_mapping

    plant = params_from_mapping({"electronics": {"Kv": 1.6e-9}})
    options = mesg.LoopOptions("inner", "rigid-body", inner="seed")
    loop = mesg.Loop.build(plant, options, nominal=table1, design=design)
    assert not loop_stability(loop, domain="digital").stable  # 17.5 % low Kv, seed D
    box = ParameterBox((("true", "Kv", 0.99, 1.01), ("estimate", "Je", 0.99, 1.01)))
    centre = box_loop(box, np.zeros(2), table1, design, options, plant)
    assert centre.plant == replace(plant, source=centre.plant.source)
    assert centre.nominal == replace(table1, source=centre.nominal.source)
    result = box_search(table1, design, options, box, local_evaluations=0, plant=plant)
    assert result.nominal_damping == pytest.approx(worst_damping(loop, "digital"))
    assert result.unstable_vertices == 4 and not result.stable
    assert not box_holds(table1, design, options, box, plant=plant)
    assert box_holds(table1, design, options, box)  # around the nominal set it holds


@pytest.mark.parametrize("domain", ["continuous", "digital"])
def test_an_undamped_rotor_is_marginal_not_damping_minus_one(design, domain):
    """C = 0 (so lambda = 0: the rotor for which the paper and rigid-body formulations
    agree) leaves the precession undamped, and D cancels it: hidden poles at s = 0,
    which rounding puts at +-1e-12 rad/s. The measure reads 0 (marginal) there, not -1
    (a strongly unstable real pole), and the box counts it as not stable."""
    from mesg.params import params_from_mapping

    undamped = params_from_mapping({"rotor": {"C": 0.0}})
    options = mesg.LoopOptions("inner", "rigid-body")
    loop = mesg.Loop.build(undamped, options)
    assert worst_damping(loop, domain) == pytest.approx(0.0, abs=1e-9)
    box = ParameterBox((("true", "Kv", 0.99, 1.01),))
    assert not box_search(undamped, loop.design, options, box, domain,
                          local_evaluations=0).stable
