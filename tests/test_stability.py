"""Stability of the whole interconnection: verdicts, hidden modes, margins."""

from dataclasses import replace

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from scipy.optimize import linear_sum_assignment
from support.python_control import python_control_loop

import mesg
from mesg.loop.statespace import return_ratio_statespace, to_control
from mesg.stability import stability


def _report(table1, design, *args, **kwargs):
    kwargs.setdefault("inner", "seed")  # the seed's hidden-mode findings are checked here
    return stability(mesg.Loop.build(table1, mesg.LoopOptions(*args, **kwargs),
                                     design=design))


@pytest.mark.parametrize("configuration", ["plain", "stiffness", "inner", "full"])
@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
def test_table1_stable_in_every_configuration_with_proper_compensation(
        table1, design, configuration, formulation):
    report = _report(table1, design, configuration, formulation)
    assert report.verdict == "stable"
    loop_poles = [p for p in report.poles if not p.exogenous]
    assert max(p.value.real for p in loop_poles) < -10.0


def test_plain_loop_stable_without_stiffness_compensation(table1, design):
    report = _report(table1, design, "plain", stiffness_comp=0.0)
    assert report.verdict == "stable"


@pytest.mark.parametrize("gain_factor", [0.5, 1.0, 2.0, 4.0])
def test_inner_loop_without_stiffness_compensation_is_unstable(table1, design, gain_factor):
    # DESIGN §1: with D but no Kc the loop is unstable for lag-leads near the spec:
    # the seed's "stiffness compensation is a precondition".
    controller = replace(design.controller, gain=design.controller.gain * gain_factor)
    loop = mesg.Loop.build(table1, mesg.LoopOptions("inner", stiffness_comp=0.0,
                                                    inner="seed"),
                           design=replace(design, controller=controller))
    report = stability(loop)
    assert report.verdict == "unstable"
    # The input-output responses alone would not show it for every gain; the poles do.
    assert report.max_real > 0


def test_damped_decoupler_keeps_the_uncompensated_inner_loop_stable(table1, design):
    """A finding of the robust design: the damped D makes the hidden nutation mode
    controllable, so the loop no longer needs exact stiffness compensation to stay
    stable (the seed's D, above, goes unstable without it)."""
    loop = mesg.Loop.build(table1, mesg.LoopOptions("inner", stiffness_comp=0.0,
                                                    inner="damped"), design=design)
    assert stability(loop).verdict == "stable"


def test_rigid_body_outer_decoupler_is_marginal_and_damping_makes_it_stable(table1, design):
    exact = _report(table1, design, "full", "rigid-body", outer="rigid-body")
    assert exact.verdict == "marginal"
    outer = [p for p in exact.poles if p.block == "outer"]
    assert len(outer) == 2
    nutation_hz = table1.rotor.H / table1.rotor.Je[0] / (2 * np.pi)
    for pole in outer:
        assert pole.frequency_hz == pytest.approx(nutation_hz, rel=1e-9)
        assert abs(pole.value.real) < 1e-9 * abs(pole.value)
    damped = _report(table1, design, "full", "rigid-body", outer="rigid-body",
                     outer_damping=0.01)
    assert damped.verdict == "stable"
    for pole in (p for p in damped.poles if p.block == "outer"):
        assert pole.damping == pytest.approx(0.01, rel=1e-9)


def test_inner_decoupler_keeps_rotor_modes_as_hidden_modes(table1, design):
    rotor = table1.rotor
    # Nutation and precession of the free rotor: roots of (Je s^2 + C s)^2 + (H s + lam)^2.
    a = np.polynomial.Polynomial([0, rotor.C[0], rotor.Je[0]])
    b = np.polynomial.Polynomial([rotor.lam[0], rotor.H])
    free = (a**2 + b**2).roots()
    paper = _report(table1, design, "inner", "paper")
    rigid = _report(table1, design, "inner", "rigid-body")
    for report in (paper, rigid):
        values = np.array([p.value for p in report.poles])
        for root in free:
            assert np.min(np.abs(values - root)) < 1e-6 * abs(root)
    nutation = [p for p in paper.poles if p.note == "rotor nutation"]
    assert len(nutation) == 2
    assert all(p.hidden for p in nutation)
    assert nutation[0].damping == pytest.approx(0.0117, abs=5e-4)
    assert nutation[0].frequency_hz == pytest.approx(398.86, abs=0.05)
    # In the rigid-body formulation the rate input still reaches them; the excitation
    # (the seed's verification path) does not.
    for pole in (p for p in rigid.poles if p.note):
        assert pole.excited_by == ("rate",)
        assert not pole.hidden


def test_plain_loop_has_no_cancelled_modes(table1, design):
    report = _report(table1, design, "plain", stiffness_comp=0.0)
    assert not any(p.hidden for p in report.poles)
    assert not any(p.note for p in report.poles)


def test_paper_formulation_case_angle_integrator_is_exogenous(table1, design):
    report = _report(table1, design, "stiffness", "paper")
    exogenous = [p for p in report.poles if p.exogenous]
    assert len(exogenous) == 2
    assert all(abs(p.value) < 1e-9 for p in exogenous)
    assert report.verdict == "stable"


def _matched_distance(ours: np.ndarray, theirs: np.ndarray) -> float:
    """Largest relative distance from each of ``ours`` to a root of ``theirs``: one to one
    when both have as many, else to the nearest (a repeated pole counted once)."""
    distance = np.abs(ours[:, None] - theirs[None, :]) / np.maximum(np.abs(ours), 1.0)[:, None]
    if len(ours) == len(theirs):
        rows, cols = linear_sum_assignment(distance)
        return float(distance[rows, cols].max())
    return float(distance.min(axis=1).max())


@pytest.mark.filterwarnings("ignore:Unused (input|output):UserWarning")
@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_poles_agree_with_an_independent_python_control_interconnection(table1, design, inner):
    """Every pole mesg reports (hidden modes included) is an eigenvalue of the loop
    assembled independently from python-control blocks and ``interconnect``
    (tests/support/python_control.py: the rotor in absolute coordinates, each block its
    own realisation), and every eigenvalue of that model is one of mesg's poles. Without
    O the two realisations have the same states, so the poles agree one to one; with O
    (four SISO blocks there, one MIMO realisation in mesg) as sets."""
    for configuration in ("plain", "stiffness", "inner", "full"):
        for formulation in ("rigid-body", "paper"):
            loop = mesg.Loop.build(table1, mesg.LoopOptions(configuration, formulation,
                                                            inner=inner), design=design)
            ours = np.array([p.value for p in stability(loop).poles])
            A, _ = matrix_balance(python_control_loop(loop).A, permute=False, separate=True)
            theirs = np.linalg.eigvals(A)
            case = (configuration, formulation)
            if configuration != "full":
                assert len(ours) == len(theirs), case
            assert _matched_distance(ours, theirs) < 1e-9, case
            assert _matched_distance(theirs, ours) < 1e-9, case


def test_decoupled_axis_margins_match_the_design(table1, design):
    report = _report(table1, design, "inner")
    assert report.decoupled
    for axis in report.axes:
        assert axis.continuous.phase_margin_deg == pytest.approx(
            design.margins.phase_margin_deg, abs=1e-9)
        assert axis.with_delay.phase_margin_deg == pytest.approx(
            design.margins_with_delay.phase_margin_deg, abs=1e-9)
    # A pure delay leaves |L| and so the crossover alone: PM drops by 360 f_c tau.
    fc = report.axes[0].continuous.gain_crossings[-1].frequency_hz
    assert report.axes[0].with_delay.phase_margin_deg == pytest.approx(
        report.axes[0].continuous.phase_margin_deg - 360 * fc * report.delay_s, abs=1e-6)
    assert report.axes[0].with_delay.phase_margin_deg >= 30.0


def test_siso_margin_agrees_with_python_control(table1, design):
    loop = mesg.Loop.build(table1, mesg.LoopOptions("inner", inner="seed"), design=design)
    L = to_control(return_ratio_statespace(loop))[0, 0]  # u_x -> -u_x, y loop open
    # Loop-at-a-time on a decoupled loop is the SISO loop itself.
    _, pm, _, _, _, _ = control.stability_margins(L, returnall=False)
    assert pm == pytest.approx(stability(loop).axes[0].continuous.phase_margin_deg, abs=1e-4)


def test_disk_margin_agrees_with_python_control(table1, design):
    loop = mesg.Loop.build(table1, mesg.LoopOptions("plain", stiffness_comp=0.0),
                           design=design)
    report = stability(loop)
    L = to_control(return_ratio_statespace(loop))[:, :2]
    omega = 2 * np.pi * np.geomspace(1e-2, 1e6, 4000)
    dm, _, dpm = control.disk_margins(L, omega, skew=0.0)
    assert report.disk.alpha == pytest.approx(dm, rel=1e-6)
    assert report.disk.phase_margin_deg == pytest.approx(dpm, rel=1e-6)


def _free_nutation(params):
    """The free rotor's nutation pole from its own equation (a root of det M = 0 on
    the x axis' data, a = j b: Je s^2 + (C - jH) s - j lambda = 0), not from mesg's
    pole computation: (frequency Hz, damping ratio, 1/|re| s)."""
    r = params.rotor
    roots = np.roots([r.Je[0], r.C[0] - 1j * r.H, -1j * r.lam[0]])
    pole = roots[np.argmax(np.abs(roots))]
    return abs(pole) / (2 * np.pi), -pole.real / abs(pole), 1.0 / -pole.real


def _faster_gyro():
    """Table 1 spun at 18,000 rpm with a lighter, less damped rotor (H, lambda follow)."""
    from mesg.params import params_from_mapping

    mapping = mesg.load_params().to_mapping()
    rotor = {"Jz": 1.2e-12, "Je": 6.4e-13, "spin_rpm": 18000.0, "C": 3.0e-11}
    return params_from_mapping({**mapping, "rotor": rotor}, source="18,000 rpm")


@pytest.mark.parametrize("make_params", [mesg.load_params, _faster_gyro])
def test_lightly_damped_output_pole_is_named_beside_the_table(make_params):
    """O(s) carries the free rotor's nutation poles outside the feedback: stable, no
    margin measures them, yet they ring in the rate output. The report names them with
    their decay time (a tester saw nothing flag a damping of 0.004)."""
    from mesg.summary import format_stability_text, lightly_damped_lines, stability_summary

    params = make_params()
    text = format_stability_text(stability_summary(stability(mesg.Loop.build(params))))
    lines = [line for line in text.splitlines() if line.startswith("lightly damped:")]
    f_hz, damping, tau_s = _free_nutation(params)
    assert len(lines) == 1, text
    assert f"{f_hz:.5g} Hz, damping {damping:.3g}, decays as exp(-t/{tau_s * 1e3:.3g} ms)" \
        in lines[0]
    assert "in O, outside the feedback: it rings in the rate output after every change " \
        "of rate" in lines[0]
    poles = [{"re": -1.0, "im": 2 * np.pi * 10, "frequency_hz": 10.0, "damping": 0.016,
              "block": "inner", "hidden": True, "excited_by": [], "exogenous": False},
             {"re": -100.0, "im": 2 * np.pi * 10, "frequency_hz": 10.0, "damping": 0.85,
              "block": "inner", "hidden": False, "excited_by": ["rate"], "exogenous": False}]
    # an undamped pole is named so whatever sign rounding left on it (1e-16 either way)
    for re in (-1e-16, 1e-16):
        marginal = {**poles[0], "re": re, "damping": -re / (2 * np.pi * 400), "hidden": False,
                    "block": "outer", "excited_by": ["excite"], "frequency_hz": 400.0,
                    "im": 2 * np.pi * 400}
        assert lightly_damped_lines([marginal]) == [
            "undamped (marginal): 400 Hz, does not decay; in O, outside the feedback: it "
            "rings in the rate output after every change of excite, and no margin measures it"]
    assert lightly_damped_lines(poles) == [
        "lightly damped: 10 Hz, damping 0.016, decays as exp(-t/1e+03 ms) (10 cycles); a "
        "hidden mode: no input or output of the loop shows it; excited by no input"]


def test_a_loop_without_states_has_no_poles():
    from mesg.lti import StateSpaceBlock
    from mesg.stability import classify_poles

    static = StateSpaceBlock(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((2, 0)), np.eye(2),
                             ("a", "b"), ("c", "d"), ())
    assert classify_poles(static) == ()
