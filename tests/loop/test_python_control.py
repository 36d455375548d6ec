"""The same loop built independently in python-control agrees with mesg's FRF.

The python-control model is assembled here from its own primitives and named-signal
``interconnect``: the rotor in *absolute* coordinates (rotor angle alpha = theta + phi
with the case angle phi = integral of the rate, a different realisation from mesg's),
controllers, D and O as SISO transfer functions normalised by Je (python-control's
MIMO transfer-function algebra is unusable at these scales, DESIGN §6), then
balanced before ``frequency_response``.
"""

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from support.crossings import assert_crossings_on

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


def _rotor(p, formulation):
    r = p.rotor
    J_inv = np.diag(1 / np.array(r.Je))
    C = np.diag(r.C)
    Hm = np.array([[0, r.H], [-r.H, 0]])
    Lam = np.array([[0, r.lam[0]], [-r.lam[1], 0]])
    Z, E2 = np.zeros((2, 2)), np.eye(2)
    if formulation == "rigid-body":
        # x = [theta, q = dtheta + Omega]: J q' = T - (C + Hm) q + C Omega - Lam theta
        A = np.block([[Z, E2], [-J_inv @ Lam, -J_inv @ (Hm + C)]])
        B = np.block([[Z, -E2], [J_inv, J_inv @ C]])
        Cm = np.hstack([E2, Z])
    else:
        # M theta = T - M Omega / s with psi = integral of Omega, x = [theta, q, psi]:
        # J q' = T - (C + Hm) q - Lam (theta + psi),  theta' = q - Omega
        A = np.block([[Z, E2, Z], [-J_inv @ Lam, -J_inv @ (Hm + C), -J_inv @ Lam], [Z, Z, Z]])
        B = np.block([[Z, -E2], [J_inv, Z], [Z, E2]])
        Cm = np.hstack([E2, Z, Z])
    return control.ss(A, B, Cm, np.zeros((2, 4)), inputs=["Tx", "Ty", "rate_x", "rate_y"],
                      outputs=["thx", "thy"], name="rotor")


def _tf(num, den, inp, out, name):
    return control.ss(control.tf(num, den), inputs=inp, outputs=out, name=name)


def _python_control_loop(loop, broken_at_dac: bool = False):
    p, q, opts = loop.plant, loop.nominal, loop.options
    e, en = p.electronics, q.electronics
    c = loop.design.controller
    num, den = np.real(c.num), np.real(c.den)
    kc = loop.stiffness_gain
    systems = [_rotor(p, opts.formulation),
               _tf(num, den, "ex", "ux", "Gx"), _tf(num, den, "ey", "uy", "Gy")]
    sums = [
        control.summing_junction(["posx", "-excite_x"], "ex", name="sex"),
        control.summing_junction(["posy", "-excite_y"], "ey", name="sey"),
    ]
    if opts.configuration.has_inner:
        r = q.rotor
        px, py = en.Kv[0] * en.Ka[0], en.Kv[1] * en.Ka[1]
        # D12 = (py/px) b_x / a_y,  D21 = -(px/py) b_y / a_x   (normalised by Je)
        systems += [_tf([py / px * r.H / r.Je[1], py / px * r.lam[0] / r.Je[1]],
                        [1, r.C[1] / r.Je[1], 0], "uy", "d12", "D12"),
                    _tf([-px / py * r.H / r.Je[0], -px / py * r.lam[1] / r.Je[0]],
                        [1, r.C[0] / r.Je[0], 0], "ux", "d21", "D21")]
        extra_x, extra_y = [], []
        if opts.inner.value == "damped":
            # Diagonal 1 + c_d s/((s + w_h)(Je s + C)), c_d = ratio H, w_h = corner H/Je.
            spec = q.controller
            c_d = spec.inner_damping_ratio * r.H
            w_h = spec.inner_damping_corner * r.H / np.sqrt(r.Je[0] * r.Je[1])
            systems += [_tf([c_d / r.Je[i], 0.0], np.polymul([1.0, w_h], [1.0, r.C[i] / r.Je[i]]),
                            f"u{axis}", f"dd{axis}", f"DD{axis}")
                        for i, axis in enumerate("xy")]
            extra_x, extra_y = ["ddx"], ["ddy"]
        sums += [control.summing_junction(["ux", "d12", *extra_x], "udx", name="sdx"),
                 control.summing_junction(["uy", "d21", *extra_y], "udy", name="sdy")]
    else:
        sums += [control.summing_junction(["ux"], "udx", name="sdx"),
                 control.summing_junction(["uy"], "udy", name="sdy")]
    gains = [
        control.ss([], [], [], np.diag(e.Ks), inputs=["thx", "thy"], outputs=["posx", "posy"],
                   name="Ks"),
        control.ss([], [], [], np.diag(e.Ka), inputs=["udx", "udy"],
                   outputs=["drive_x", "drive_y"], name="Ka"),
        control.ss([], [], [], np.hstack([np.eye(2), np.diag(kc)]),
                   inputs=["udx", "udy", "posx", "posy"],
                   outputs=["cx", "cy"] if broken_at_dac else ["dacx", "dacy"], name="cmd"),
        control.ss([], [], [], np.diag(e.Ka), inputs=["dacx", "dacy"],
                   outputs=["vcx", "vcy"], name="Vc"),
        control.ss([], [], [], np.hstack([-np.diag(e.Kv), np.diag(e.Kn)]),
                   inputs=["vcx", "vcy", "thx", "thy"], outputs=["Tx", "Ty"], name="torquer"),
    ]
    if opts.configuration.has_outer:
        r = q.rotor
        kvx, kvy = en.Kv
        if opts.outer == "paper":
            je2 = r.Je[0] * r.Je[1]
            # Isotropic nominal only in this test: O = [[b^2, ab], [-ab, b^2]]/(a^2+b^2).
            je, cc, h, lam = r.Je[0], r.C[0], r.H, r.lam[0]
            den4 = np.array([je**2, 2 * je * cc, cc**2 + h**2, 2 * h * lam, lam**2]) / je2
            bb = np.polymul([h, lam], [h, lam]) / je2
            ab = np.polymul([je, cc, 0], [h, lam]) / je2
        else:
            h, je = r.H, r.Je[0]
            cd = opts.outer_damping * h / np.sqrt(1 - opts.outer_damping**2)
            den4 = np.array([je**2, 2 * je * cd, cd**2 + h**2]) / je**2
            bb = np.array([h**2]) / je**2
            ab = np.array([h * je, h * cd]) / je**2
        systems += [_tf(bb, den4, "drive_x", "o11", "O11"),
                    _tf(ab * kvy / kvx, den4, "drive_y", "o12", "O12"),
                    _tf(-ab * kvx / kvy, den4, "drive_x", "o21", "O21"),
                    _tf(bb, den4, "drive_y", "o22", "O22")]
        sums += [control.summing_junction(["o11", "o12"], "rate_out_x", name="sox"),
                 control.summing_junction(["o21", "o22"], "rate_out_y", name="soy")]
    else:
        sums += [control.summing_junction(["drive_x"], "rate_out_x", name="sox"),
                 control.summing_junction(["drive_y"], "rate_out_y", name="soy")]
    if broken_at_dac:
        return control.interconnect(systems + sums + gains, inplist=["dacx", "dacy"],
                                    outlist=["cx", "cy"])
    return control.interconnect(
        systems + sums + gains, inplist=list(mesg.INPUTS),
        outlist=["posx", "posy", "drive_x", "drive_y", "rate_out_x", "rate_out_y"])


def _frequency_response(sys, f_hz):
    A, (scale, _) = matrix_balance(sys.A, permute=False, separate=True)
    balanced = control.ss(A, sys.B / scale[:, None], sys.C * scale[None, :], sys.D)
    response = control.frequency_response(balanced, 2 * np.pi * f_hz)
    return np.moveaxis(response.complex, -1, 0)  # (n_freq, n_out, n_in)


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
    model = _python_control_loop(loop)
    rel, floor = _compare(mesg.closed_loop_frf(loop, F_HZ).data,
                          _frequency_response(model, F_HZ))
    assert rel < 1e-9
    assert floor < 1e-9
    rel_low, _ = _compare(mesg.closed_loop_frf(loop, F_LOW_HZ).data,
                          _frequency_response(model, F_LOW_HZ))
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
                          _frequency_response(_python_control_loop(loop), F_HZ),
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
    theirs = _frequency_response(_python_control_loop(loop), F_HZ)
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
    theirs = _frequency_response(_python_control_loop(loop), F_HZ)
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
    broken = _python_control_loop(loop, broken_at_dac=True)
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
