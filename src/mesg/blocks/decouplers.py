"""Decoupling compensators, built from the *nominal* parameter set.

Inner-loop decoupler (seed Eq. 7), generalised to an anisotropic rotor and per-axis
electronics so that the torque path stays diagonal::

    D = P^-1 M diag(P / a),  P = diag(Kv Ka)
      = [[1, b_x P_y / (P_x a_y)], [-b_y P_x / (P_y a_x), 1]]

which is the seed's [[1, b/a], [-b/a, 1]] = M/a when isotropic; then M^-1 P D is
diagonal, so the inner loop's positions decouple exactly (seed Eq. 12) when the
nominal set equals the true one. Each off-diagonal term (H s + lambda)/(s (Je s + C))
has a pole at s = 0: the realisation carries it as an integrator state, whose
closed-loop mode the stability analysis reports like any other.

The seed's D cancels the rotor's nutation: in complex form the loop's characteristic
factors as (a - i b)(a + P Gc Ks), so the nutation root of a - i b = 0 stays in the
loop, hidden, with the free rotor's damping (zeta ~ C/H), whatever Gc is, and the
return difference at the torquer command is small there (about 0.1 on Table 1): a few
per cent of gain or spin error destabilise it. The **damped** decoupler
(:attr:`InnerDecoupler.DAMPED`) adds damping inside D::

    D_d = P^-1 (M + Delta I) diag(P / a),   Delta(s) = c_d s * s / (s + w_h)

i.e. D's diagonal becomes 1 + Delta/a_i = 1 + c_d s / ((s + w_h)(Je_i s + C_i)). Then
the characteristic is (a - i b)(a + L a) + L a Delta with L = P Gc Ks / a, whose
nutation root moves, for |L| >> 1, to that of a - i b + Delta: a rotor with the
damping C + c_d |HP| -- the hidden mode becomes controllable and damped by the loop.
The high-pass s/(s + w_h) keeps D exact at low frequency (the position decoupling at
1 Hz is untouched: its residue is Delta/((1 + L)^2 (a - i b)), below the seed
figures by orders); above the corner the extra diagonal term falls as c_d/(Je s).
c_d = ``inner_damping_ratio`` * H (the added term's own damping ratio of the
gyroscopic mode, since zeta ~ c/H) and w_h = ``inner_damping_corner`` * the nominal
nutation frequency, so the design scales to any rotor. The stiffness path is not
touched.

Outer-loop decouplers act on the drive voltage Vd (post-processing, outside the loop):

* ``paper`` (seed Eq. 9): O = Kv^-1 B M^-1 Kv, B = [[0, b_x], [-b_y, 0]] the
  off-diagonal part of M. Isotropic: [[b^2, a b], [-a b, b^2]] / (a^2 + b^2), i.e.
  -i b / (a - i b) in complex form. Exact (full decoupling, seed Eq. 10) for the paper
  formulation.
* ``rigid-body``: O = Kv^-1 Hm N'^-1 Kv with N' = [[Je_x s + c, H], [-H, Je_y s + c]],
  Hm = [[0, H], [-H, 0]]: isotropic -i H / (Je s + c - i H). With c = 0 it is exact for
  the rigid-body formulation, and it equals the paper O built with C = lambda = 0. Its
  poles sit at (-c +- i H)/Je: with c = 0 undamped at the nutation frequency, so as a
  filter it is only marginally stable (it works by cancelling a loop zero there). The
  ``outer_damping`` ratio zeta sets c = zeta H / sqrt(1 - zeta^2), which gives its
  poles exactly that damping ratio (isotropic).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mesg.blocks.rotor import mass_matrix
from mesg.choices import InnerDecoupler, OuterDecoupler
from mesg.errors import ConfigurationError
from mesg.lti import StateSpaceBlock, Zpk
from mesg.params.model import (
    C_X,
    C_Y,
    H_SPIN,
    JE_X,
    JE_Y,
    KA_X,
    KA_Y,
    KV_X,
    KV_Y,
    GyroParams,
)


def damping_coefficient(params: GyroParams, outer_damping: float) -> float:
    """c of the rigid-body outer decoupler for damping ratio ``outer_damping``."""
    if not 0.0 <= outer_damping < 1.0:
        raise ConfigurationError(f"outer_damping = {outer_damping!r}: expected a damping "
                                 "ratio 0 <= zeta < 1")
    return outer_damping * params.rotor.H / math.sqrt(1.0 - outer_damping**2)


def added_damping(nominal: GyroParams, kind: InnerDecoupler) -> tuple[float, float]:
    """(c_d, w_h) of the inner decoupler ``kind`` built on ``nominal``: the added damping,
    N m s/rad, and its high-pass corner, rad/s; (0, 0) for the seed's D."""
    if InnerDecoupler(kind) is InnerDecoupler.SEED:
        return 0.0, 0.0
    spec, r = nominal.controller, nominal.rotor
    nutation = r.H / math.sqrt(r.Je[0] * r.Je[1])
    return spec.inner_damping_ratio * r.H, spec.inner_damping_corner * nutation


@njit(cache=True)
def inner_decoupler(s: complex, q: np.ndarray, damping: float, corner: float
                    ) -> tuple[complex, complex, complex, complex]:
    """D(s) from the nominal vector ``q`` as (d11, d12, d21, d22); ``damping`` and
    ``corner`` are (c_d, w_h) of the damped decoupler (0 for the seed's)."""
    a_x, b_x, mb_y, a_y = mass_matrix(s, q)
    p_x = q[KV_X] * q[KA_X]
    p_y = q[KV_Y] * q[KA_Y]
    d11, d22 = 1.0 + 0j, 1.0 + 0j
    if damping != 0.0:
        high_pass = damping * s / (s + corner)
        d11 += high_pass / (q[JE_X] * s + q[C_X])
        d22 += high_pass / (q[JE_Y] * s + q[C_Y])
    return d11, b_x * p_y / (p_x * a_y), mb_y * p_x / (p_y * a_x), d22


@njit(cache=True)
def outer_decoupler(s: complex, q: np.ndarray, kind: int, damping: float
                    ) -> tuple[complex, complex, complex, complex]:
    """O(s) from the nominal vector ``q``: kind 1 = paper (Eq. 9), 2 = rigid-body."""
    if kind == 1:
        a_x, b_x, mb_y, a_y = mass_matrix(s, q)
        b_y = -mb_y
        det = a_x * a_y + b_x * b_y
        o11, o12 = b_x * b_y / det, b_x * a_x / det
        o21, o22 = -b_y * a_y / det, b_x * b_y / det
    else:
        h = q[H_SPIN]
        n11 = q[JE_X] * s + damping
        n22 = q[JE_Y] * s + damping
        det = n11 * n22 + h * h
        o11, o12 = h * h / det, h * n11 / det
        o21, o22 = -h * n22 / det, h * h / det
    # Kv^-1 (.) Kv
    return o11, o12 * q[KV_Y] / q[KV_X], o21 * q[KV_X] / q[KV_Y], o22


def inner_statespace(nominal: GyroParams, kind: InnerDecoupler = InnerDecoupler.SEED
                     ) -> StateSpaceBlock:
    """D(s): inputs u_x/u_y, outputs ud_x/ud_y; two states per off-diagonal term
    (the integrator of its pole at s = 0, then the -C/Je pole), and for the damped
    decoupler two per diagonal term (the high-pass, then the -C/Je pole)."""
    r, e = nominal.rotor, nominal.electronics
    damping, corner = added_damping(nominal, kind)
    p = (e.Kv[0] * e.Ka[0], e.Kv[1] * e.Ka[1])
    A = np.zeros((4, 4))
    B = np.zeros((4, 2))
    C = np.zeros((2, 4))
    # ud_x += (p_y/p_x) (H s + lam_x)/(s (Je_y s + C_y)) u_y ; states 0, 1
    # ud_y -= (p_x/p_y) (H s + lam_y)/(s (Je_x s + C_x)) u_x ; states 2, 3
    for block, (source, gain, lam, je, c) in enumerate(
            ((1, p[1] / p[0], r.lam[0], r.Je[1], r.C[1]),
             (0, -p[0] / p[1], r.lam[1], r.Je[0], r.C[0]))):
        i = 2 * block
        A[i, i + 1] = 1.0
        A[i + 1, i + 1] = -c / je
        B[i + 1, source] = 1.0
        C[block, i] = gain * lam / je
        C[block, i + 1] = gain * r.H / je
    states = ("inner.x_int", "inner.x_vel", "inner.y_int", "inner.y_vel")
    if damping == 0.0:
        return StateSpaceBlock(A, B, C, np.eye(2), ("u_x", "u_y"), ("ud_x", "ud_y"), states)
    # ud_i += c_d s/((s + w_h)(Je_i s + C_i)) u_i: x1' = -w_h x1 + u (the high-pass is
    # u - w_h x1), x2' = -(C/Je) x2 + u - w_h x1, output (c_d/Je) x2.
    A_d, B_d, C_d = np.zeros((4, 4)), np.zeros((4, 2)), np.zeros((2, 4))
    for axis, (je, c) in enumerate(zip(r.Je, r.C, strict=True)):
        i = 2 * axis
        A_d[i, i] = -corner
        A_d[i + 1, i] = -corner
        A_d[i + 1, i + 1] = -c / je
        B_d[i:i + 2, axis] = 1.0
        C_d[axis, i + 1] = damping / je
    return StateSpaceBlock(
        np.block([[A, np.zeros((4, 4))], [np.zeros((4, 4)), A_d]]), np.vstack([B, B_d]),
        np.hstack([C, C_d]), np.eye(2), ("u_x", "u_y"), ("ud_x", "ud_y"),
        states + ("inner.x_hp", "inner.x_damp", "inner.y_hp", "inner.y_damp"))


def outer_statespace(nominal: GyroParams, kind: OuterDecoupler, outer_damping: float = 0.0
                     ) -> StateSpaceBlock:
    """O(s): inputs drive_x/drive_y (Vd), outputs rate_out_x/rate_out_y."""
    r, e = nominal.rotor, nominal.electronics
    kv = np.diag(e.Kv)
    kv_inv = np.diag([1.0 / e.Kv[0], 1.0 / e.Kv[1]])
    J_inv = np.diag([1.0 / r.Je[0], 1.0 / r.Je[1]])
    gyro = np.array([[0.0, r.H], [-r.H, 0.0]])
    zero, eye = np.zeros((2, 2)), np.eye(2)
    names = ("drive_x", "drive_y"), ("rate_out_x", "rate_out_y")
    if kind is OuterDecoupler.PAPER:
        spring = np.array([[0.0, r.lam[0]], [-r.lam[1], 0.0]])
        A = np.block([[zero, eye], [-J_inv @ spring, -J_inv @ (np.diag(r.C) + gyro)]])
        B = np.vstack([zero, J_inv @ kv])
        C = kv_inv @ np.hstack([spring, gyro])  # B(s) z = Lambda z + Hm dz/dt
        states = ("outer.z_x", "outer.z_y", "outer.dz_x", "outer.dz_y")
    else:
        c = damping_coefficient(nominal, outer_damping)
        A = -J_inv @ (c * eye + gyro)
        B = J_inv @ kv
        C = kv_inv @ gyro
        states = ("outer.z_x", "outer.z_y")
    return StateSpaceBlock(A, B, C, np.zeros((2, 2)), *names, states)


def inner_elements(nominal: GyroParams, kind: InnerDecoupler = InnerDecoupler.SEED
                   ) -> dict[tuple[int, int], Zpk]:
    """D(s) as SISO transfer functions by (row, column) in rad/s: the diagonal (1, or
    1 + c_d s/((s + w_h)(Je s + C)) when damped) and the two off-diagonal terms, each
    (H s + lambda)/(s (Je s + C)) scaled as in the module docstring (for element-wise
    discretisation)."""
    r, e = nominal.rotor, nominal.electronics
    p = (e.Kv[0] * e.Ka[0], e.Kv[1] * e.Ka[1])
    damping, corner = added_damping(nominal, kind)

    def diagonal(axis: int) -> Zpk:
        if damping == 0.0:
            return Zpk(1.0, np.array([]), np.array([]))
        den = np.polymul([1.0, corner], [1.0, r.C[axis] / r.Je[axis]])
        return Zpk.from_polynomials(np.polyadd(den, [damping / r.Je[axis], 0.0]), den)

    return {(0, 0): diagonal(0), (1, 1): diagonal(1),
            (0, 1): Zpk(p[1] / p[0] * r.H / r.Je[1], np.array([-r.lam[0] / r.H]),
                        np.array([0.0, -r.C[1] / r.Je[1]])),
            (1, 0): Zpk(-p[0] / p[1] * r.H / r.Je[0], np.array([-r.lam[1] / r.H]),
                        np.array([0.0, -r.C[0] / r.Je[0]]))}


def outer_elements(nominal: GyroParams, kind: OuterDecoupler, outer_damping: float = 0.0
                   ) -> dict[tuple[int, int], Zpk]:
    """O(s) as four SISO transfer functions by (row, column), in rad/s."""
    r, e = nominal.rotor, nominal.electronics
    kv = e.Kv
    if OuterDecoupler(kind) is OuterDecoupler.PAPER:
        a_x, a_y = np.array([r.Je[0], r.C[0], 0.0]), np.array([r.Je[1], r.C[1], 0.0])
        b_x, b_y = np.array([r.H, r.lam[0]]), np.array([r.H, r.lam[1]])
        det = np.polyadd(np.polymul(a_x, a_y), np.polymul(b_x, b_y))
        numerators = {(0, 0): np.polymul(b_x, b_y),
                      (0, 1): np.polymul(b_x, a_x) * kv[1] / kv[0],
                      (1, 0): -np.polymul(b_y, a_y) * kv[0] / kv[1],
                      (1, 1): np.polymul(b_x, b_y)}
    else:
        c = damping_coefficient(nominal, outer_damping)
        n_x, n_y = np.array([r.Je[0], c]), np.array([r.Je[1], c])
        det = np.polyadd(np.polymul(n_x, n_y), [r.H**2])
        numerators = {(0, 0): np.array([r.H**2]), (0, 1): r.H * n_x * kv[1] / kv[0],
                      (1, 0): -r.H * n_y * kv[0] / kv[1], (1, 1): np.array([r.H**2])}
    scale = det[0]  # normalised: the coefficients span 1e-26 to 1e-15 otherwise
    return {key: Zpk.from_polynomials(num / scale, det / scale)
            for key, num in numerators.items()}
