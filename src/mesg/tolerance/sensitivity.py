"""First-order sensitivities of the couplings to each parameter's error, in closed form.

The seed finds that the couplings grow *linearly* with the decouplers' parameter
errors. With the design fixed on the nominal set and the true plant p = p0 + dp, the
closed loop of :mod:`mesg.tolerance.evaluate` (L theta = b, L = M + diag(net) +
P k Kc dS + P D Gc S) has the exact first-order change

    d theta = L^-1 (db - dL theta),   d pos = dS theta + S d theta,
    d rate_out = O (dKa D Gc pos + Ka D Gc d pos) R(a) + O Ka D Gc pos dR(a)

with dL, db the derivatives of M, N, the net spring, P and S (h S with the pick-off's
anti-alias filter h) with respect to each
entry of the plant vector, the pick-off skew and the misalignment, written out below
(M and N are affine in Je, C, H, lambda; P, S and the net spring in Kv, Ka, Ks, Kn). A
coupling ratio r = a / b (cross over direct path) changes by dr = (da b - a db) / b^2,
so its first-order model is r(e) = r0 + sum_i S_i e_i: where the nominal design
decouples exactly (r0 = 0) the coupling is |sum_i S_i e_i|, linear in the errors.

:func:`coupling_sensitivities` gives S_i for each spec dimension (per unit of its
deviation: relative, or rad for the angles) at each frequency, for the rate coupling
(rate about x and about y) and the position coupling (excitation on x and on y); the
tests check them against finite differences of the batch evaluator and against
:func:`mesg.loop.closed_loop_frf` at perturbed points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.blocks.rotor import mass_matrix, rate_matrix
from mesg.params.model import (
    C_X,
    H_SPIN,
    JE_X,
    KA_X,
    KN_X,
    KS_X,
    KV_X,
    LAM_X,
    GyroParams,
)
from mesg.tolerance.evaluate import Design
from mesg.tolerance.sampling import entry_scale, vector_entries
from mesg.tolerance.spec import ToleranceSpec

#: The variables of the first-order model: the 15 plant-vector entries, then the skew
#: and the misalignment.
SKEW, MISALIGNMENT = 15, 16
N_VARIABLES = 17


def _matrices(design: Design, p: np.ndarray, skew: float, j: int):
    """M, N, P, Ka, S, dS, net, D Gc, O at frequency index j."""
    s = complex(design.s[j])
    M = np.array(mass_matrix(s, p), dtype=complex).reshape(2, 2)
    N = np.array(rate_matrix(s, p, design.formulation), dtype=complex).reshape(2, 2)
    P = np.diag([p[KV_X] * p[KA_X], p[KV_X + 1] * p[KA_X + 1]]).astype(complex)
    Ka = np.diag([p[KA_X], p[KA_X + 1]]).astype(complex)
    # The ADC reads h S theta (h: the anti-alias filter, 1 without).
    h = design.antialias[j]
    S0 = np.array([[p[KS_X], 0.0], [p[KS_X + 1] * math.sin(skew),
                                    p[KS_X + 1] * math.cos(skew)]], dtype=complex)
    S = h * S0
    dS = h * (S0 - np.diag([p[KS_X], p[KS_X + 1]]))
    q = design.nominal_vector
    k = design.loop.options.k
    net = np.diag([k * q[KN_X + a] * (p[KV_X + a] * p[KA_X + a] * p[KS_X + a])
                   / (q[KV_X + a] * q[KA_X + a] * q[KS_X + a]) * h - p[KN_X + a]
                   for a in range(2)]).astype(complex)
    DGc = design.inner[j] * design.gc[j]
    return M, N, P, Ka, S, dS, net, DGc, design.outer[j]


def _partials(design: Design, p: np.ndarray, skew: float, j: int, var: int):
    """(dM, dN, dP, dKa, dS, d(dS), dnet) with respect to variable ``var``."""
    s = design.s[j]
    z = np.zeros((2, 2), dtype=complex)
    dM, dN, dP, dKa, dSm, ddS, dnet = (z.copy() for _ in range(7))
    q = design.nominal_vector
    k = design.loop.options.k
    h = design.antialias[j]
    rigid = design.formulation == 0
    if var in (JE_X, JE_X + 1):
        a = var - JE_X
        dM[a, a] = s * s
        dN[a, a] = -s
    elif var in (C_X, C_X + 1):
        a = var - C_X
        dM[a, a] = s
        if not rigid:
            dN[a, a] = -1.0
    elif var == H_SPIN:
        dM[0, 1], dM[1, 0] = s, -s
        dN[:] = (np.array([[0, -1], [1, 0]]) if rigid else -dM / s)
    elif var in (LAM_X, LAM_X + 1):
        a = var - LAM_X
        if a == 0:
            dM[0, 1] = 1.0
        else:
            dM[1, 0] = -1.0
        if not rigid:
            dN[:] = -dM / s
    elif var in (KV_X, KV_X + 1, KA_X, KA_X + 1, KS_X, KS_X + 1):
        base = {KV_X: KV_X, KV_X + 1: KV_X, KA_X: KA_X, KA_X + 1: KA_X, KS_X: KS_X,
                KS_X + 1: KS_X}[var]
        a = var - base
        gain_nom = q[KV_X + a] * q[KA_X + a] * q[KS_X + a]
        others = p[KV_X + a] * p[KA_X + a] * p[KS_X + a] / p[var]
        dnet[a, a] = k * q[KN_X + a] * others / gain_nom * h
        if base == KV_X:
            dP[a, a] = p[KA_X + a]
        elif base == KA_X:
            dP[a, a] = p[KV_X + a]
            dKa[a, a] = 1.0
        else:
            if a == 0:
                dSm[0, 0] = 1.0
            else:
                dSm[1, 0], dSm[1, 1] = math.sin(skew), math.cos(skew)
                ddS[1, 0], ddS[1, 1] = math.sin(skew), math.cos(skew) - 1.0
    elif var in (KN_X, KN_X + 1):
        dnet[var - KN_X, var - KN_X] = -1.0
    elif var == SKEW:
        ks_y = p[KS_X + 1]
        dSm[1, 0], dSm[1, 1] = ks_y * math.cos(skew), -ks_y * math.sin(skew)
        ddS[:] = dSm
    return dM, dN, dP, dKa, h * dSm, h * ddS, dnet


@dataclass(frozen=True)
class FirstOrder:
    """The responses of the nominal sample and their derivatives.

    Attributes
    ----------
    rate_out, pos : ndarray, shape (nf, 2, 2)
        As :class:`mesg.tolerance.evaluate.BatchFrf` for one sample.
    d_rate_out, d_pos : ndarray, shape (N_VARIABLES, nf, 2, 2)
        Derivatives with respect to each variable (plant-vector entries, skew,
        misalignment), per unit of the variable.
    """

    rate_out: np.ndarray
    pos: np.ndarray
    d_rate_out: np.ndarray
    d_pos: np.ndarray


def first_order(design: Design, vector: np.ndarray, skew: float = 0.0,
                misalignment: float = 0.0) -> FirstOrder:
    """The closed-form derivatives of the responses at one plant (module docstring).

    Parameters
    ----------
    design : Design
    vector : ndarray, shape (15,)
        The plant vector (usually the nominal set's).
    skew, misalignment : float
        rad.

    Returns
    -------
    FirstOrder
    """
    p = np.asarray(vector, dtype=float)
    nf = design.s.size
    rate_out = np.empty((nf, 2, 2), dtype=complex)
    pos = np.empty((nf, 2, 2), dtype=complex)
    d_rate = np.empty((N_VARIABLES, nf, 2, 2), dtype=complex)
    d_pos = np.empty((N_VARIABLES, nf, 2, 2), dtype=complex)
    ca, sa = math.cos(misalignment), math.sin(misalignment)
    rot = np.array([[ca, -sa], [sa, ca]])
    d_rot = np.array([[-sa, -ca], [ca, -sa]])
    kkc = np.diag(design.stiffness).astype(complex)
    for j in range(nf):
        M, N, P, Ka, S, dS, net, DGc, Out = _matrices(design, p, skew, j)
        L = M + net + P @ kkc @ dS + P @ DGc @ S
        theta_rate = np.linalg.solve(L, N)
        b_exc = P @ DGc
        theta_exc = np.linalg.solve(L, b_exc)
        pos_rate = S @ theta_rate
        rate_case = Out @ Ka @ DGc @ pos_rate
        rate_out[j] = rate_case @ rot
        pos[j] = S @ theta_exc
        for var in range(N_VARIABLES):
            if var == MISALIGNMENT:
                d_rate[var, j] = rate_case @ d_rot
                d_pos[var, j] = 0.0
                continue
            dM, dN, dP, dKa, dSm, ddS, dnet = _partials(design, p, skew, j, var)
            dL = dM + dnet + dP @ kkc @ dS + P @ kkc @ ddS + dP @ DGc @ S + P @ DGc @ dSm
            dth_rate = np.linalg.solve(L, dN - dL @ theta_rate)
            dth_exc = np.linalg.solve(L, dP @ DGc - dL @ theta_exc)
            dpos_rate = dSm @ theta_rate + S @ dth_rate
            d_rate[var, j] = Out @ (dKa @ DGc @ pos_rate + Ka @ DGc @ dpos_rate) @ rot
            d_pos[var, j] = dSm @ theta_exc + S @ dth_exc
    return FirstOrder(rate_out, pos, d_rate, d_pos)


def dimension_weights(spec: ToleranceSpec, nominal: GyroParams) -> np.ndarray:
    """d(variable) / d(deviation) of each spec dimension at zero deviation, shape
    (n_dimensions, N_VARIABLES): relative dimensions move their entries by the entry's
    value, absolute ones by the entry's sensitivity (:mod:`mesg.tolerance.sampling`)."""
    p = nominal.plant_vector()
    out = np.zeros((len(spec.dimensions), N_VARIABLES))
    for i, dim in enumerate(spec.dimensions):
        if dim.parameter == "pickoff_skew":
            out[i, SKEW] = 1.0
            continue
        if dim.parameter == "misalignment":
            out[i, MISALIGNMENT] = 1.0
            continue
        for axis in dim.axes:
            for index in vector_entries(dim.parameter, axis):
                out[i, index] = p[index] if dim.relative else entry_scale(dim.parameter, index,
                                                                     nominal)
    return out


@dataclass(frozen=True)
class CouplingSensitivity:
    """First-order model of the four coupling ratios at the design's frequencies.

    Attributes
    ----------
    frequencies_hz : ndarray, shape (nf,)
    paths : tuple of str
        ``rate x``, ``rate y`` (rate_out cross over sensing, for a rate about x / y),
        ``position x``, ``position y`` (pos cross over direct, for excite_x / excite_y).
    nominal : ndarray, shape (nf, 4), complex
        The ratios r0 of the nominal sample.
    slopes : ndarray, shape (n_dimensions, nf, 4), complex
        dr / d(deviation) per dimension.
    dimensions : tuple of str
    """

    frequencies_hz: np.ndarray
    paths: tuple[str, ...]
    nominal: np.ndarray
    slopes: np.ndarray
    dimensions: tuple[str, ...]

    def predicted(self, x: np.ndarray) -> np.ndarray:
        """The first-order ratios r0 + sum_i S_i x_i for deviations ``x`` (n, n_dims),
        shape (n, nf, 4)."""
        return self.nominal[None] + np.einsum("nd,dfp->nfp", np.atleast_2d(x), self.slopes)


PATHS = ("rate x", "rate y", "position x", "position y")


def _ratios(rate_out: np.ndarray, pos: np.ndarray) -> tuple[tuple, tuple]:
    """(numerators, denominators) of the four ratios (each (nf,) or (k, nf))."""
    num = (rate_out[..., 0, 0], rate_out[..., 1, 1], pos[..., 1, 0], pos[..., 0, 1])
    den = (rate_out[..., 1, 0], rate_out[..., 0, 1], pos[..., 0, 0], pos[..., 1, 1])
    return num, den


def coupling_sensitivities(spec: ToleranceSpec, design: Design, nominal: GyroParams
                           ) -> CouplingSensitivity:
    """The closed-form first-order sensitivities of the coupling ratios to each spec
    dimension, at the nominal set (module docstring).

    Parameters
    ----------
    spec : ToleranceSpec
    design : Design
        Built on ``nominal`` (:func:`mesg.tolerance.metrics.design_for`).
    nominal : GyroParams

    Returns
    -------
    CouplingSensitivity
    """
    fo = first_order(design, nominal.plant_vector(), nominal.electronics.pickoff_skew_rad)
    weights = dimension_weights(spec, nominal)
    d_rate = np.einsum("dv,vfab->dfab", weights, fo.d_rate_out)
    d_pos = np.einsum("dv,vfab->dfab", weights, fo.d_pos)
    num, den = _ratios(fo.rate_out, fo.pos)
    dnum, dden = _ratios(d_rate, d_pos)
    r0 = np.stack([a / b for a, b in zip(num, den, strict=True)], -1)
    slopes = np.stack([(da * b - a * db) / (b * b)
                       for a, b, da, db in zip(num, den, dnum, dden, strict=True)], -1)
    return CouplingSensitivity(design.frequencies_hz, PATHS, r0, slopes, spec.names)


def dimension_spread(spec: ToleranceSpec) -> np.ndarray:
    """Each dimension's standard deviation of its deviation (normal, lognormal: sigma;
    uniform: (high - low)/sqrt(12); truncnormal: sigma, an upper bound), for reading a
    sensitivity as the coupling one spread of that parameter alone gives."""
    out = []
    for d in spec.dimensions:
        dist = d.distribution
        out.append((dist.high - dist.low) / math.sqrt(12.0) if dist.kind == "uniform"
                   else dist.sigma)
    return np.array(out)
