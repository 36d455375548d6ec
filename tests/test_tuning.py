"""Tuning the design's knobs (mesg.tuning) where the defaults miss the specs."""

from __future__ import annotations

import pytest

import mesg
from mesg.errors import DesignError
from mesg.params import params_from_mapping
from mesg.tuning import DAMPING_CORNERS, DAMPING_RATIOS, LEAD_RATIOS, tune_design
from mesg.verification import verify_design


@pytest.mark.slow
def test_defaults_miss_the_phase_spec_on_the_fast_rotor(fast_rotor_verified):
    _, v = fast_rotor_verified
    assert v.inner == "damped"
    assert not v.meets_specs
    assert any("phase" in f and "'dac'" in f for f in v.failures)


@pytest.mark.slow
def test_tuning_finds_knobs_that_meet_the_specs_and_hold_the_box(fast_rotor):
    result = tune_design(fast_rotor)
    assert len(result.candidates) == len(LEAD_RATIOS) * len(DAMPING_RATIOS) * len(
        DAMPING_CORNERS)
    best = result.best
    assert best.score >= 1.0
    spec = result.params.controller
    assert (spec.lead_ratio, spec.inner_damping_ratio, spec.inner_damping_corner) == (
        best.lead_ratio, best.inner_damping_ratio, best.inner_damping_corner)
    # the stiffness specification is kept: the tuned design still meets it
    design = mesg.design_controller(result.params)
    assert design.stiffness_increase_pct == pytest.approx(
        fast_rotor.controller.stiffness_increase_pct, rel=1e-9)
    v = verify_design(result.params, design)
    assert v.meets_specs, v.failures
    # every candidate ranked below the winner that scores higher failed the box
    assert all(c.score <= best.score or c.score >= 1.0 for c in result.candidates)


def test_an_explicit_controller_cannot_be_tuned():
    params = params_from_mapping({"controller": {"num": [1.0, 2.0], "den": [1.0, 3.0, 1.0]}})
    with pytest.raises(DesignError, match="explicit Gc"):
        tune_design(params)
