"""The lag-lead design meets its specifications, checked from the polynomials."""

import math
import warnings

import control
import numpy as np
import pytest

import mesg
from mesg.blocks.controller import Controller
from mesg.errors import DesignError, MesgWarning
from mesg.params import params_from_mapping


def _axis(params):
    r, e = params.rotor, params.electronics
    return e.Kv[0] * e.Ka[0] * e.Ks[0], r.Je[0], r.C[0], e.Kn[0]


def _g(design, params, f):
    k, je, c, _ = _axis(params)
    s = 2j * np.pi * f
    return k * np.polyval(design.controller.num, s) / np.polyval(design.controller.den, s) \
        / (je * s**2 + c * s)


def test_stiffness_increase_meets_the_seed_figure(table1, design):
    k, _, _, kn = _axis(table1)
    f_ref = table1.controller.stiffness_ref_hz
    s = 2j * np.pi * f_ref
    gc = np.polyval(design.controller.num, s) / np.polyval(design.controller.den, s)
    increase = abs(k * gc) / abs(k * gc - kn) - 1
    assert 100 * increase == pytest.approx(30.3, abs=1e-9)
    assert design.stiffness_ratio == pytest.approx(4.3, abs=0.01)  # DESIGN §2: ~4.3 Kn


def test_lead_is_centred_on_the_decoupled_axis_crossover(table1, design):
    fc = design.crossover_hz
    assert abs(_g(design, table1, fc)) == pytest.approx(1.0, rel=1e-12)
    assert design.lead_center_hz == pytest.approx(fc, rel=1e-9)
    zeros = sorted(-design.controller.zeros.real)
    poles = sorted(-design.controller.poles.real)
    assert poles[1] / zeros[1] == pytest.approx(table1.controller.lead_ratio, rel=1e-12)
    assert math.sqrt(poles[1] * zeros[1]) == pytest.approx(2 * np.pi * fc, rel=1e-9)
    assert zeros[0] == pytest.approx(2 * np.pi * 2.0, rel=1e-12)          # lag zero 2 Hz
    assert zeros[0] / poles[0] == pytest.approx(10.0, rel=1e-12)          # lag boost 10
    assert 1000 < fc < 1500  # DESIGN §2: above 1 kHz (1.27 kHz with lead 10, 1.40 with 15)


def test_phase_margin_with_delay_meets_spec_and_matches_python_control(table1, design):
    k, je, c, _ = _axis(table1)
    num = k * design.controller.num
    den = np.polymul(design.controller.den, [je, c, 0.0])
    # Scale s by 1e4 so the SISO polynomials are well conditioned for python-control.
    scale = 1e4
    g = control.tf(num * scale ** np.arange(len(num) - 1, -1, -1),
                   den * scale ** np.arange(len(den) - 1, -1, -1))
    _, pm, _, _, wgc, _ = control.stability_margins(g, returnall=False)
    assert design.margins.phase_margin_deg == pytest.approx(pm, abs=1e-6)
    assert design.crossover_hz == pytest.approx(wgc * scale / (2 * np.pi), rel=1e-6)
    tau = table1.electronics.loop_delay_s
    assert design.margins_with_delay.phase_margin_deg == pytest.approx(
        pm - 360 * design.crossover_hz * tau, abs=1e-6)
    assert design.margins_with_delay.phase_margin_deg >= 30.0
    assert design.meets_specs


def test_statespace_realisation_matches_polynomials(design):
    block = design.controller.statespace()
    f = np.geomspace(0.1, 1e5, 30)
    s = 2j * np.pi * f
    response = block.frequency_response(s)
    expected = np.polyval(design.controller.num, s) / np.polyval(design.controller.den, s)
    assert np.max(np.abs(response[:, 0, 0] / expected - 1)) < 1e-12
    assert np.max(np.abs(response[:, 1, 0])) == 0.0


def test_explicit_controller_is_used_as_given():
    params = params_from_mapping({"controller": {"num": [50.0, 1.2e5, 1.5e6],
                                                 "den": [1.0, 2.5e4, 3.0e4]}})
    design = mesg.design_controller(params)
    assert not design.designed
    np.testing.assert_allclose(design.controller.num, [50.0, 1.2e5, 1.5e6], rtol=1e-12)
    np.testing.assert_allclose(design.controller.den, [1.0, 2.5e4, 3.0e4], rtol=1e-12)


def test_explicit_controller_with_complex_roots_realises_exactly():
    controller = Controller.from_polynomials((1.0, 2.0, 1e6), (1.0, 3e3, 4e7))
    s = 2j * np.pi * np.geomspace(1, 1e4, 20)
    got = controller.statespace().frequency_response(s)[:, 0, 0]
    expected = np.polyval([1.0, 2.0, 1e6], s) / np.polyval([1.0, 3e3, 4e7], s)
    assert np.max(np.abs(got / expected - 1)) < 1e-10


def test_shortfall_in_phase_margin_warns():
    params = params_from_mapping({"electronics": {"compute_delay_samples": 1.0}})
    with pytest.warns(MesgWarning, match="phase margin"):
        design = mesg.design_controller(params)
    assert not design.meets_specs
    # DESIGN §2: with a full sample of computation delay no lead reaches 30 deg here.
    assert design.margins_with_delay.phase_margin_deg < 30


def test_table1_design_does_not_warn(table1):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mesg.design_controller(table1)


def test_unreachable_crossover_is_a_design_error():
    # A stiffness spec so small that the loop gain crosses over beyond Nyquist.
    params = params_from_mapping({"controller": {"stiffness_increase_pct": 1e-6}})
    with pytest.raises(DesignError, match="crossover"):
        mesg.design_controller(params)
