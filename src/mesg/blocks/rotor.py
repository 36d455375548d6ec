"""The spinning rotor, seed Eq. 1, in two formulations.

Rigid-body formulation (the physics of Eq. 1)::

    M(s) theta = T + N(s) Omega
    M = [[a_x, b_x], [-b_y, a_y]],  a_i = Je_i s^2 + C_i s,  b_i = H s + lambda_i
    N = -[[Je_x s, H], [-H, Je_y s]]

Paper (block-diagram) formulation, seed Eq. 4-5: theta = G(s) T - Omega/s with
G = M^-1, i.e. N = -M/s. The two agree only when C = lambda = 0: the block diagram
feeds the case rate through the damping terms too, which gives its scale factor a
lambda/s rise below C/(2 pi Jz).

The torquer (seed Eq. 2, with its V_x/V_y typo corrected) is T = -Kv Vc + Kn theta,
the pick-off pos = Ks theta; both are diagonal gains handled by the loop.

The state-space form of the rigid body uses the absolute rate q = dtheta/dt + Omega as
state, so the case angular acceleration never appears as an input derivative:
J dq/dt = T - (C + Hm) q + C Omega - Lambda theta, dtheta/dt = q - Omega.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mesg.choices import Formulation
from mesg.lti import StateSpaceBlock
from mesg.params.model import (
    C_X,
    C_Y,
    H_SPIN,
    JE_X,
    JE_Y,
    LAM_X,
    LAM_Y,
    GyroParams,
)


@njit(cache=True)
def mass_matrix(s: complex, p: np.ndarray) -> tuple[complex, complex, complex, complex]:
    """M(s) of the rotor as (m11, m12, m21, m22)."""
    a_x = (p[JE_X] * s + p[C_X]) * s
    a_y = (p[JE_Y] * s + p[C_Y]) * s
    b_x = p[H_SPIN] * s + p[LAM_X]
    b_y = p[H_SPIN] * s + p[LAM_Y]
    return a_x, b_x, -b_y, a_y


@njit(cache=True)
def rate_matrix(s: complex, p: np.ndarray, formulation: int
                ) -> tuple[complex, complex, complex, complex]:
    """N(s), the case-rate input matrix, as (n11, n12, n21, n22)."""
    if formulation == 0:
        h = p[H_SPIN]
        return -p[JE_X] * s, -h + 0j, h + 0j, -p[JE_Y] * s
    m11, m12, m21, m22 = mass_matrix(s, p)
    return -m11 / s, -m12 / s, -m21 / s, -m22 / s


def rotor_statespace(params: GyroParams, formulation: Formulation) -> StateSpaceBlock:
    """State space of the rotor: inputs torque_x/y (N m) and rate_x/y (rad/s), outputs
    theta_x/y (rad).

    Rigid-body: states theta_x, theta_y, q_x, q_y (q = absolute rate). Paper: states
    theta_x, theta_y, dtheta_x, dtheta_y of G(s) T, plus psi_x, psi_y = integral of
    the case rate, with theta = G T - psi.
    """
    r = params.rotor
    J_inv = np.diag([1.0 / r.Je[0], 1.0 / r.Je[1]])
    damping = np.diag(r.C)
    gyro = np.array([[0.0, r.H], [-r.H, 0.0]])
    spring = np.array([[0.0, r.lam[0]], [-r.lam[1], 0.0]])
    zero, eye = np.zeros((2, 2)), np.eye(2)
    inputs = ("torque_x", "torque_y", "rate_x", "rate_y")
    outputs = ("theta_x", "theta_y")
    if formulation is Formulation.RIGID_BODY:
        A = np.block([[zero, eye], [-J_inv @ spring, -J_inv @ (damping + gyro)]])
        B = np.block([[zero, -eye], [J_inv, J_inv @ damping]])
        C = np.hstack([eye, zero])
        states = ("rotor.theta_x", "rotor.theta_y", "rotor.q_x", "rotor.q_y")
    else:
        A = np.zeros((6, 6))
        A[:4, :4] = np.block([[zero, eye], [-J_inv @ spring, -J_inv @ (damping + gyro)]])
        B = np.zeros((6, 4))
        B[2:4, :2] = J_inv
        B[4:6, 2:] = eye
        C = np.hstack([eye, zero, -eye])
        states = ("rotor.theta_x", "rotor.theta_y", "rotor.dtheta_x", "rotor.dtheta_y",
                  "rotor.psi_x", "rotor.psi_y")
    return StateSpaceBlock(A, B, C, np.zeros((2, 4)), inputs, outputs, states)
