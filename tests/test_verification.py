"""Design verification (mesg.verification): the default design holds in the DSP at every
break point and over the default box; "meets specs: yes" never on an unstable loop."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import mesg
from mesg.errors import DesignError, MesgWarning
from mesg.guard import loop_stability
from mesg.margins import DIGITAL, break_point_margins
from mesg.params import params_from_mapping
from mesg.robustness import DEFAULT_BOX, ParameterBox, box_loop, box_search
from mesg.verification import verification_options, verify_design

pytestmark = pytest.mark.slow  # box searches and margin grids: seconds per test


@pytest.fixture(scope="module")
def verified(table1, design):
    return design, verify_design(table1, design)


def test_table1_default_design_meets_the_margin_specs_at_every_dsp_break_point(verified):
    _, v = verified
    assert v.meets_specs, v.failures
    assert v.inner == "damped"
    assert all(s.stable for s in v.stability)
    digital = v.digital_margins
    assert {m.point for m in digital} == {"dac", "controller", "pickoff"}
    for m in digital:
        assert m.gain_margin_down_db >= 6.0
        assert m.gain_margin_up_db >= 6.0
        assert m.phase_margin_deg >= 30.0


def test_table1_default_design_is_stable_over_the_default_box(table1, verified):
    """Every corner of the default box, and the worst point the local search finds, is
    stable in the DSP -- checked here again with the labelled verdict of the guard."""
    design, v = verified
    assert v.box is not None and v.box.box == DEFAULT_BOX
    assert v.box.vertices == 2 ** len(DEFAULT_BOX.ranges)
    assert v.box.unstable_vertices == 0
    assert v.box.worst_damping > 0
    worst = np.log([v.box.worst_point[n] for n in DEFAULT_BOX.names])
    loop = box_loop(DEFAULT_BOX, worst, table1, design, verification_options())
    assert loop_stability(loop, domain="digital").stable
    assert v.largest_box_scale == 1.0


# The seed's D already fails this 4-corner box (the default box's 1024 corners cost ten
# times more; `mesg params --inner seed` checks those in tests/test_cli_design.py).
KV_BOX = ParameterBox((("true", "Kv", 0.8, 1.2), ("estimate", "Kv", 0.8, 1.2)))


def test_seed_decoupler_fails_and_names_where(table1, verified):
    design, _ = verified
    v = verify_design(table1, design, "seed", box=KV_BOX)
    assert not v.meets_specs
    assert any("'dac'" in f and "gain decrease" in f for f in v.failures)
    box = [f for f in v.failures if f.startswith("box")]
    assert box and "corners unstable" in box[0]
    assert 0 < v.largest_box_scale < 1  # it holds only a smaller box, and says which
    assert "holds the box scaled" in box[0]


def test_30000_rpm_regression(fast_rotor, fast_rotor_verified):
    """Issue 16: spin 30,000 rpm, Je 9e-13. The old check said "meets specs" (39.9 deg
    with the delay) while the DSP loop with the seed's D is unstable (|z| = 1.000675 near
    821 Hz). Now: "no", because the DSP loop is unstable."""
    design, damped = fast_rotor_verified
    seed = verify_design(fast_rotor, design, "seed")
    assert not seed.meets_specs
    assert not seed.stability[0].stable
    assert "unstable" in seed.failures[0]
    assert seed.stability[0].growth == pytest.approx(1.000675, abs=5e-4)
    assert damped.inner == "damped"
    assert damped.stability[0].stable  # the damped D stabilises it ...
    if not damped.meets_specs:  # ... and the answer names what it still misses
        assert all("break point" in f or f.startswith("box") for f in damped.failures)


def test_an_injected_box_corner_failure_is_named(table1, verified):
    """A box that reaches where the design breaks (Kv 60 % low) is reported unstable with
    its corner, and the largest box held is smaller than the one asked for."""
    design, _ = verified
    box = ParameterBox((("true", "Kv", 0.4, 1.0),))
    result = box_search(table1, design, verification_options(), box, local_evaluations=0)
    loop = box_loop(box, np.log([0.4]), table1, design, verification_options())
    assert result.unstable_vertices == (0 if loop_stability(loop, domain="digital").stable
                                        else 1)
    v = verify_design(table1, design, box=box)
    if result.unstable_vertices:
        assert not v.meets_specs
        assert "true.Kv x0.4" in v.failures[-1]
        assert v.largest_box_scale < 1.0


@st.composite
def gyros(draw):
    """Valid rotors around Table 1: spin, inertia, damping and electronics spread."""
    spin = draw(st.floats(6000.0, 40000.0))
    je = draw(st.floats(5.0e-13, 1.2e-12))
    jz = je * draw(st.floats(1.2, 1.95))
    return {"rotor": {"spin_rpm": spin, "Je": je, "Jz": jz,
                      "C": 4.21e-11 * draw(st.floats(0.3, 3.0))},
            "electronics": {"Kv": 1.94e-9 * draw(st.floats(0.5, 2.0)),
                            "Kn": 3.36e-6 * draw(st.floats(0.5, 2.0)),
                            "Ks": 590.0 * draw(st.floats(0.5, 2.0))}}


# The property checks stability and margins, not the box: a one-corner-pair box keeps
# it affordable (the default box is checked on Table 1 above).
SMALL_BOX = ParameterBox((("true", "Kv", 0.99, 1.01),))


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(gyros())
def test_yes_implies_a_stable_dsp_loop_with_the_reported_margins(mapping):
    """For random valid gyros: "yes" implies the DSP loop is stable and every break point
    meets the specs -- recomputed on a grid twice as dense -- and otherwise the answer is
    "no" with a reason."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)
        params = params_from_mapping(mapping)
        try:
            design = mesg.design_controller(params)
        except DesignError:
            return
    v = verify_design(params, design, box=SMALL_BOX)
    loop = mesg.Loop.build(params, verification_options(), design=design)
    digital = loop_stability(loop, domain="digital")
    if not v.meets_specs:
        assert all(isinstance(f, str) and f for f in v.failures)
        return
    assert digital.stable
    spec = params.controller
    for point in ("dac", "controller", "pickoff"):
        dense = break_point_margins(loop, point, DIGITAL, points=8000)
        assert dense.gain_margin_down_db >= spec.min_gain_margin_db - 1e-6
        assert dense.gain_margin_up_db >= spec.min_gain_margin_db - 1e-6
        assert dense.phase_margin_deg >= spec.min_phase_margin_deg - 1e-6
        reported = next(m for m in v.digital_margins if m.point == point)
        for ours, theirs in ((reported.gain_margin_down_db, dense.gain_margin_down_db),
                             (reported.phase_margin_deg, dense.phase_margin_deg)):
            assert (math.isinf(ours) and math.isinf(theirs)) or ours == pytest.approx(
                theirs, abs=1e-6)


def test_the_box_is_around_the_true_plant_when_one_is_given(table1, verified):
    """verify_design(plant=...) takes stability and margins on the plant, and its box's
    true ranges are around the plant too (as mesg robustness --params/--nominal): the
    box's centre is the verified loop."""
    from mesg.robustness import worst_damping

    design, _ = verified
    plant = params_from_mapping({"electronics": {"Kv": 1.94e-9 * 0.9}})
    box = ParameterBox((("true", "Kv", 0.95, 1.05),))
    v = verify_design(table1, design, box=box, plant=plant)
    loop = mesg.Loop.build(plant, verification_options(), nominal=table1, design=design)
    assert v.box is not None
    assert v.box.nominal_damping == pytest.approx(worst_damping(loop, DIGITAL))


def test_a_failure_names_a_margin_that_misses_the_given_specs():
    """With specs other than 6 dB / 30 deg, each DSP break-point failure names a margin
    that really is below its spec (the worst relative to the specs checked, not to
    6 dB / 30 deg): Table 1 has about 8.6 dB and 31 deg at the torquer command, so with
    9 dB / 25 deg the gain margin fails and the phase margin does not."""
    import re

    params = params_from_mapping({"controller": {"min_gain_margin_db": 9.0,
                                                 "min_phase_margin_deg": 25.0}})
    design = mesg.design_controller(params)
    v = verify_design(params, design, box=ParameterBox((("true", "Kv", 0.99, 1.01),)))
    failures = [f for f in v.failures if f.startswith("DSP break point")]
    assert failures, v.failures
    for failure in failures:
        value, unit, limit = re.search(r"margin ([0-9.e+-]+) (dB|deg) < ([0-9.]+) ", failure
                                       ).groups()
        assert float(value) < float(limit), failure
        assert unit == "dB", failure


def test_no_continuous_margins_from_an_unstable_continuous_model(table1, verified,
                                                                 monkeypatch):
    """Margins are taken about a stable loop only: when the DSP loop is stable but the
    continuous model is not, the verification keeps the DSP's margins and drops the
    continuous ones (they would be numbers from an unstable loop)."""
    import mesg.verification as verification
    from mesg.guard import LoopStability

    design, _ = verified

    def stability(loop, options=None, domain=None):
        if domain == "continuous":
            return LoopStability("continuous", "unstable", 1.0)
        return loop_stability(loop, options, domain)

    monkeypatch.setattr(verification, "loop_stability", stability)
    v = verify_design(table1, design, box=ParameterBox((("true", "Kv", 0.99, 1.01),)))
    assert not v.meets_specs and "continuous loop unstable" in v.failures[0]
    assert v.margins and {m.domain for m in v.margins} == {DIGITAL}
