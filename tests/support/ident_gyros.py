"""The gyros the identification tests fit: not Table 1 (a heavier, faster rotor with
less damping and a stiffer negative spring; and an anisotropic one)."""

from __future__ import annotations

from dataclasses import replace

from mesg.params import load_params


def isotropic_gyro():
    """Je 9e-13, spin 1.25 x Table 1's, C 3e-11, Kn 4e-6; H and lambda from the spin."""
    p = load_params()
    r = p.rotor
    w = r.spin_rad_s * 1.25
    return replace(p, rotor=replace(r, Je=(9.0e-13, 9.0e-13), spin_rpm=r.spin_rpm * 1.25,
                                    H=r.Jz * w, C=(3.0e-11, 3.0e-11),
                                    lam=(3.0e-11 * w, 3.0e-11 * w)),
                   electronics=replace(p.electronics, Kn=(4.0e-6, 4.0e-6)))


def anisotropic_gyro():
    """Je (8, 9.5)e-13, C (3, 3.6)e-11, Kn (3.8, 4.3)e-6, spin 1.1 x Table 1's."""
    p = load_params()
    r = p.rotor
    w = r.spin_rad_s * 1.1
    return replace(p, rotor=replace(r, Je=(8.0e-13, 9.5e-13), spin_rpm=r.spin_rpm * 1.1,
                                    H=r.Jz * w, C=(3.0e-11, 3.6e-11),
                                    lam=(3.0e-11 * w, 3.6e-11 * w)),
                   electronics=replace(p.electronics, Kn=(3.8e-6, 4.3e-6)))
