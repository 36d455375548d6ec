"""The rebalance loop built independently in python-control, for the tests that check
mesg against it (tests/loop/test_python_control.py, tests/test_stability.py).

The model is assembled from python-control's own primitives and named-signal
``interconnect``: the rotor in *absolute* coordinates (rotor angle alpha = theta + phi
with the case angle phi = integral of the rate, a different realisation from mesg's),
controllers, D and O as SISO transfer functions normalised by Je (python-control's
MIMO transfer-function algebra is unusable at these scales, DESIGN §6), then
balanced before ``frequency_response``.
"""

from __future__ import annotations

import control
import numpy as np
from scipy.linalg import matrix_balance

import mesg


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


def python_control_loop(loop, broken_at_dac: bool = False):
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


def balanced_frequency_response(sys, f_hz):
    A, (scale, _) = matrix_balance(sys.A, permute=False, separate=True)
    balanced = control.ss(A, sys.B / scale[:, None], sys.C * scale[None, :], sys.D)
    response = control.frequency_response(balanced, 2 * np.pi * f_hz)
    return np.moveaxis(response.complex, -1, 0)  # (n_freq, n_out, n_in)
