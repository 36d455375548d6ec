"""One fixed design against a batch of true plants: exact FRF metrics and stability.

The design — Gc, D, O and the stiffness term k Kc, all built from the nominal set — is
the same for every sample; only the analog plant (rotor, torquer, amplifier, pick-off)
changes. :class:`Design` evaluates the design's blocks once at the requirement
frequencies (from the loop's one description, :func:`mesg.loop.description.describe`),
and per sample the loop is solved in closed form in one compiled, parallel pass
(:func:`frf_batch`)::

    L theta = N Omega + P D Gc phi_e,   pos = S theta,   rate_out = O Ka D Gc pos
    L = M + diag(net) + P k Kc dS + P D Gc S,   S = diag(Ks) + dS

with the true M, N, P = Kv Ka, S (the pick-off with its non-orthogonality) and the
net spring k Kv Ka Kc Ks - Kn written as in :attr:`mesg.loop.Loop.net_stiffness`, so a
sample equal to the nominal set reproduces :func:`mesg.loop.closed_loop_frf`. The
mount misalignment rotates the rate input: the columns of the rate paths are
multiplied by R(a). The loop without D (for the position attenuation) is the same
solve with D = I.

Stability (:func:`stability_batch`) is decided from the eigenvalues of the whole
interconnection, batched over samples: the analog plant's matrices per sample (built
here in closed form, tested against the description's own interconnection), the DSP's
fixed matrices (continuous: the description's DSP blocks; digital: discretised by the
design's method, :func:`mesg.digital.model.dsp_statespace`), and per sample the plant
sampled exactly with the DAC's fractional delay (a batched matrix exponential). The
case-rate integrals of the paper formulation (exogenous) are left out; so is O, which
lies outside the feedback and is the same for every sample: its own poles are found
once (:func:`_outer_stability`) and their verdict joins every sample's (a rigid-body O
without damping makes every sample marginal, as :func:`mesg.guard.loop_stability`
says). The verdict uses the tolerance of :func:`mesg.stability.verdict`.

With the pick-off's anti-alias filter h(s) (``[electronics] antialias_hz``), the ADC —
the error, the stiffness term and the recorded position — reads h S theta: the
closed form above with S replaced by h S.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from mesg.blocks.pickoff import antialias_response
from mesg.blocks.rotor import mass_matrix, rate_matrix
from mesg.digital.model import DigitalOptions
from mesg.loop.config import Loop
from mesg.params.model import KA_X, KA_Y, KN_X, KN_Y, KS_X, KS_Y, KV_X, KV_Y
from mesg.tolerance.sampling import Plants

STABLE, MARGINAL, UNSTABLE = 0, 1, 2
STATES = ("stable", "marginal", "unstable")


@dataclass(frozen=True)
class Design:
    """A fixed design at its requirement frequencies (build with :func:`prepare`)."""

    loop: Loop
    digital: DigitalOptions
    frequencies_hz: np.ndarray
    s: np.ndarray
    gc: np.ndarray  # (nf,)
    inner: np.ndarray  # (nf, 2, 2) D, identity without
    outer: np.ndarray  # (nf, 2, 2) O, identity without
    stiffness: np.ndarray  # (2,) k Kc
    nominal_vector: np.ndarray
    formulation: int
    has_inner: bool
    continuous_dsp: tuple  # (A, B_pos, C_dac, D_dac_pos) of the DSP's feedback part
    digital_dsp: tuple
    antialias_hz: float | None
    antialias: np.ndarray  # (nf,) the anti-alias filter's response (ones without)
    outer_continuous: tuple[int, float]  # O's own verdict and largest real part
    outer_digital: tuple[int, float]  # O's own verdict (discretised) and largest |z|


def _block_matrix(block, s: np.ndarray) -> np.ndarray:
    """A block's 2x2 response at ``s``: from its SISO elements (zero-pole-gain, exact)
    when it has them, else from its state space."""
    if block.elements is None:
        return block.model.frequency_response(s)
    out = np.zeros((s.size, 2, 2), dtype=complex)
    for (row, col), zpk in block.elements().items():
        out[:, row, col] = zpk(s)
    return out


def _feedback_dsp(description, loop: Loop, digital: DigitalOptions | None):
    """The DSP from the ADC (pos) to the DAC command, without O (which lies outside the
    feedback): (A, B_pos, C_dac, D_dac_pos), continuous or discretised."""
    from mesg.digital.model import converter_sides, dsp_statespace
    from mesg.lti import connect

    sides = converter_sides(description)
    feedback = [b for b in sides.dsp if b.name != "outer"]
    if digital is None:
        dsp = connect([b.model for b in feedback], sides.adc + sides.dsp_inputs, sides.dac)
    else:
        dsp = dsp_statespace(loop, digital, tuple(b.name for b in feedback))
    adc = [dsp.inputs.index(n) for n in sides.adc]
    dac = [dsp.outputs.index(n) for n in sides.dac]
    return (dsp.A, dsp.B[:, adc], dsp.C[dac], dsp.D[np.ix_(dac, adc)])


def _outer_stability(loop: Loop, digital: DigitalOptions
                     ) -> tuple[tuple[int, float], tuple[int, float]]:
    """O's own poles, continuous and as the DSP runs it: O lies outside the feedback and
    is the same for every sample, so its verdict is found once and joins each sample's
    (a rigid-body O without damping is marginal in every sample)."""
    from mesg.digital.model import dsp_block
    from mesg.loop.description import describe

    period = loop.plant.electronics.sample_period_s
    out = []
    for model, T in ((describe(loop).block("outer").model, None),
                     (dsp_block(loop, "outer", digital), period)):
        if model.A.shape[0] == 0:
            out.append((STABLE, -math.inf if T is None else 0.0))
            continue
        poles = np.linalg.eigvals(model.A)
        if T is None:
            out.append((int(_verdicts(poles[None], None)[0]), float(poles.real.max())))
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                s = np.log(poles.astype(complex)) / T
            out.append((int(_verdicts(s[None], T)[0]), float(np.abs(poles).max())))
    return out[0], out[1]


def prepare(loop: Loop, digital: DigitalOptions, frequencies_hz: np.ndarray) -> Design:
    """The design of ``loop`` (its nominal set, controller and options) for batch
    evaluation at ``frequencies_hz``.

    Parameters
    ----------
    loop : Loop
        Built on the nominal set (its plant is the nominal sample).
    digital : DigitalOptions
    frequencies_hz : array_like
        Positive, strictly increasing (may be empty: stability only).

    Returns
    -------
    Design
    """
    from mesg.loop.description import describe
    from mesg.loop.frf import frequency_axis

    f = np.asarray(frequencies_hz, dtype=float)
    f, s = (frequency_axis(f) if f.size else (f, f.astype(complex)))
    description = describe(loop)
    blocks = {b.name: b for b in description.blocks}
    c = loop.design.controller
    gc = np.array([c.gain * np.prod(x - c.zeros) / np.prod(x - c.poles) for x in s],
                  dtype=complex)
    opts = loop.options
    return Design(loop, digital, f, s, gc, _block_matrix(blocks["inner"], s),
                  _block_matrix(blocks["outer"], s), np.array(loop.stiffness_gain),
                  loop.nominal.plant_vector(), opts.formulation.code,
                  opts.configuration.has_inner,
                  _feedback_dsp(description, loop, None),
                  _feedback_dsp(description, loop, digital),
                  loop.plant.electronics.antialias_hz,
                  antialias_response(s, loop.plant.electronics.antialias_hz),
                  *_outer_stability(loop, digital))


@njit(cache=True, inline="always")
def _solve2(l11, l12, l21, l22, b1, b2):  # pragma: no cover - compiled
    inv = 1.0 / (l11 * l22 - l12 * l21)
    return (l22 * b1 - l12 * b2) * inv, (l11 * b2 - l21 * b1) * inv


@njit(cache=True, parallel=True)
def _frf_kernel(s_values, vectors, skew, misalignment, gc_values, inner_values, outer_values,
                antialias, filtered, k, stiffness, q, formulation, with_inner, rate_out,
                pos_out, pos_plain, dac_out):  # pragma: no cover - compiled
    n, nf = vectors.shape[0], s_values.size
    gain_nom_x = q[KV_X] * q[KA_X] * q[KS_X]
    gain_nom_y = q[KV_Y] * q[KA_Y] * q[KS_Y]
    kn_nom_x, kn_nom_y = q[KN_X], q[KN_Y]
    for i in prange(n):
        p = vectors[i]
        px, py = p[KV_X] * p[KA_X], p[KV_Y] * p[KA_Y]
        kax, kay = p[KA_X], p[KA_Y]
        ksx, ksy = p[KS_X], p[KS_Y]
        g = skew[i]
        # S = diag(Ks) + dS; cos g - 1 = -2 sin^2(g/2) keeps digits for small g.
        ds21 = ksy * math.sin(g)
        ds22 = -2.0 * ksy * math.sin(0.5 * g) ** 2
        # The net spring as Loop.net_stiffness writes it, so that a matched sample
        # cancels to exactly 0.
        comp_x = k * kn_nom_x * (px * ksx / gain_nom_x)
        comp_y = k * kn_nom_y * (py * ksy / gain_nom_y)
        ca, sa = math.cos(misalignment[i]), math.sin(misalignment[i])
        for j in range(nf):
            s = s_values[j]
            if filtered:  # the ADC reads the pick-off through the anti-alias filter h
                h = antialias[j]
                s11, s21, s22 = ksx * h, ds21 * h, (ksy + ds22) * h
                d21h, d22h = ds21 * h, ds22 * h
                net_x, net_y = comp_x * h - p[KN_X], comp_y * h - p[KN_Y]
            else:
                s11, s21, s22 = ksx + 0j, ds21 + 0j, ksy + ds22 + 0j
                d21h, d22h = ds21 + 0j, ds22 + 0j
                net_x, net_y = comp_x - p[KN_X] + 0j, comp_y - p[KN_Y] + 0j
            m11, m12, m21, m22 = mass_matrix(s, p)
            n11, n12, n21, n22 = rate_matrix(s, p, formulation)
            gc = gc_values[j]
            for plain in range(2 if with_inner else 1):
                if plain == 0:
                    d11, d12 = inner_values[j, 0, 0], inner_values[j, 0, 1]
                    d21, d22 = inner_values[j, 1, 0], inner_values[j, 1, 1]
                else:
                    d11, d12, d21, d22 = 1.0 + 0j, 0j, 0j, 1.0 + 0j
                # P D Gc, then L = M + diag(net) + P k Kc dS + (P D Gc) S.
                a11, a12 = px * d11 * gc, px * d12 * gc
                a21, a22 = py * d21 * gc, py * d22 * gc
                l11 = m11 + net_x + a11 * s11 + a12 * s21
                l12 = m12 + a12 * s22
                l21 = m21 + py * stiffness[1] * d21h + a21 * s11 + a22 * s21
                l22 = m22 + net_y + py * stiffness[1] * d22h + a22 * s22
                for col in range(2):
                    b1 = a11 if col == 0 else a12
                    b2 = a21 if col == 0 else a22
                    t1, t2 = _solve2(l11, l12, l21, l22, b1, b2)
                    if plain == 0:
                        pos_out[i, j, 0, col] = s11 * t1
                        pos_out[i, j, 1, col] = s21 * t1 + s22 * t2
                    else:
                        pos_plain[i, j, 0, col] = s11 * t1
                        pos_plain[i, j, 1, col] = s21 * t1 + s22 * t2
                if plain == 1:
                    continue
                # Rate columns, case axes; then the platform's: G R(a).
                r = np.empty((2, 2), dtype=np.complex128)
                c = np.empty((2, 2), dtype=np.complex128)
                for col in range(2):
                    b1 = n11 if col == 0 else n12
                    b2 = n21 if col == 0 else n22
                    t1, t2 = _solve2(l11, l12, l21, l22, b1, b2)
                    e1, e2 = s11 * t1, s21 * t1 + s22 * t2
                    u1 = gc * (d11 * e1 + d12 * e2)
                    u2 = gc * (d21 * e1 + d22 * e2)
                    v1, v2 = kax * u1, kay * u2
                    r[0, col] = outer_values[j, 0, 0] * v1 + outer_values[j, 0, 1] * v2
                    r[1, col] = outer_values[j, 1, 0] * v1 + outer_values[j, 1, 1] * v2
                    # The DAC command: D Gc e plus the stiffness term k Kc pos.
                    c[0, col] = u1 + stiffness[0] * e1
                    c[1, col] = u2 + stiffness[1] * e2
                for row in range(2):
                    rate_out[i, j, row, 0] = r[row, 0] * ca + r[row, 1] * sa
                    rate_out[i, j, row, 1] = -r[row, 0] * sa + r[row, 1] * ca
                    dac_out[i, j, row, 0] = c[row, 0] * ca + c[row, 1] * sa
                    dac_out[i, j, row, 1] = -c[row, 0] * sa + c[row, 1] * ca


@dataclass(frozen=True)
class BatchFrf:
    """The closed-loop responses of a batch at the design's frequencies.

    Attributes
    ----------
    rate_out : ndarray, shape (n, nf, 2, 2)
        rate_out_[x, y] from the platform's rate_[x, y] (V per rad/s).
    pos : ndarray, shape (n, nf, 2, 2)
        pos_[x, y] from excite_[x, y] (V/V).
    pos_plain : ndarray, shape (n, nf, 2, 2)
        The same without D (zeros when the loop has no D).
    dac : ndarray, shape (n, nf, 2, 2)
        The DAC command dac_[x, y] from the platform's rate_[x, y] (V per rad/s).
    """

    rate_out: np.ndarray
    pos: np.ndarray
    pos_plain: np.ndarray
    dac: np.ndarray


def frf_batch(design: Design, plants: Plants) -> BatchFrf:
    """The batch's responses (:class:`BatchFrf`) in one compiled parallel call.

    Parameters
    ----------
    design : Design
    plants : Plants

    Returns
    -------
    BatchFrf
    """
    n, nf = plants.vectors.shape[0], design.s.size
    shape = (n, nf, 2, 2)
    rate_out = np.empty(shape, dtype=complex)
    dac = np.empty(shape, dtype=complex)
    pos = np.empty(shape, dtype=complex)
    pos_plain = np.zeros(shape, dtype=complex)
    if n and nf:
        _frf_kernel(design.s, np.ascontiguousarray(plants.vectors, dtype=float),
                    np.ascontiguousarray(plants.skew_rad, dtype=float),
                    np.ascontiguousarray(plants.misalignment_rad, dtype=float), design.gc,
                    np.ascontiguousarray(design.inner), np.ascontiguousarray(design.outer),
                    design.antialias, design.antialias_hz is not None, design.loop.options.k,
                    design.stiffness, design.nominal_vector, design.formulation,
                    design.has_inner, rate_out, pos, pos_plain, dac)
    return BatchFrf(rate_out, pos, pos_plain, dac)


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return 20.0 * np.log10(x)


def position_coupling_db(response: np.ndarray) -> np.ndarray:
    """The worse axis's position coupling of pos-from-excite responses (..., 2, 2), dB:
    the larger of |pos_y / pos_x| for excite_x and |pos_x / pos_y| for excite_y (the
    seed's, :func:`mesg.response.position_coupling_db`)."""
    a = np.abs(response)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _db(np.maximum(a[..., 1, 0] / a[..., 0, 0], a[..., 0, 1] / a[..., 1, 1]))


def rate_coupling_db(response: np.ndarray) -> np.ndarray:
    """The worse axis's rate coupling of rate_out-from-rate responses (..., 2, 2), dB:
    cross-axis over sensing output, |rate_out_x / rate_out_y| for a rate about x (whose
    gyroscopic torque is rebalanced on y) and |rate_out_y / rate_out_x| for a rate
    about y (:func:`mesg.response.rate_coupling_db`)."""
    a = np.abs(response)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _db(np.maximum(a[..., 0, 0] / a[..., 1, 0], a[..., 1, 1] / a[..., 0, 1]))


def sensing_gain(response: np.ndarray) -> np.ndarray:
    """|rate_out_y / rate_x| and |rate_out_x / rate_y| of rate_out-from-rate responses
    (..., 2, 2): the scale factor of a rate about x and about y, shape (..., 2)."""
    a = np.abs(response)
    return np.stack([a[..., 1, 0], a[..., 0, 1]], -1)


def range_dps(dac: np.ndarray, dac_limit_v: float) -> np.ndarray:
    """The steady range of DAC-from-rate responses (..., 2, 2): the rate amplitude (deg/s)
    at which the larger DAC command of the worse input axis reaches ``dac_limit_v``
    (the linear bound: no overshoot, no saturation; ``mesg turntable`` and
    :func:`mesg.digital.analyses.measuring_range_dps` simulate the approach)."""
    a = np.abs(dac).max(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        return np.degrees(dac_limit_v / a)


def position_attenuation_db(without_d: np.ndarray, with_d: np.ndarray) -> np.ndarray:
    """How much D reduces the cross-axis position path, worse axis, dB: the smaller of
    |pos_y| (excite_x) and |pos_x| (excite_y) without D over with D
    (:func:`mesg.response.position_attenuation_db`)."""
    a, b = np.abs(without_d), np.abs(with_d)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _db(np.minimum(a[..., 1, 0] / b[..., 1, 0], a[..., 0, 1] / b[..., 0, 1]))


# -- stability ------------------------------------------------------------------------

def analog_plants(design: Design, plants: Plants) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The analog plant of each sample from the DAC voltage to the ADC: (A, B, C) shaped
    (n, m, m), (n, m, 2), (n, 2, m); states theta, dtheta (and the anti-alias filter's),
    without the paper formulation's case-rate integrals (exogenous: nothing feeds them
    back), which leaves the same loop poles.

    Both formulations give the same loop dynamics once the case rate is set to zero,
    Je theta'' + (C + H J) theta' + (Lam - Kn) theta = -Kv Ka v, with
    J = [[0, 1], [-1, 0]] and Lam = [[0, lam_x], [-lam_y, 0]] (per axis rows: Je, C, Kv,
    Ka, Kn of that axis), and pos = S theta (S with the pick-off's skew).
    """
    v = plants.vectors
    n = v.shape[0]
    je = v[:, [0, 1]]
    c = v[:, [2, 3]]
    lam = v[:, [4, 5]]
    h = v[:, 6]
    kv, ka, ks, kn = v[:, [7, 8]], v[:, [9, 10]], v[:, [11, 12]], v[:, [13, 14]]
    A = np.zeros((n, 4, 4))
    A[:, 0, 2] = A[:, 1, 3] = 1.0
    # Rows of the rate states: J^-1 (Kn - Lam) theta - J^-1 (C + H J) theta'.
    A[:, 2, 0] = kn[:, 0] / je[:, 0]
    A[:, 2, 1] = -lam[:, 0] / je[:, 0]
    A[:, 3, 0] = lam[:, 1] / je[:, 1]
    A[:, 3, 1] = kn[:, 1] / je[:, 1]
    A[:, 2, 2] = -c[:, 0] / je[:, 0]
    A[:, 2, 3] = -h / je[:, 0]
    A[:, 3, 2] = h / je[:, 1]
    A[:, 3, 3] = -c[:, 1] / je[:, 1]
    B = np.zeros((n, 4, 2))
    B[:, 2, 0] = -kv[:, 0] * ka[:, 0] / je[:, 0]
    B[:, 3, 1] = -kv[:, 1] * ka[:, 1] / je[:, 1]
    S = np.zeros((n, 2, 2))
    S[:, 0, 0] = ks[:, 0]
    S[:, 1, 0] = ks[:, 1] * np.sin(plants.skew_rad)
    S[:, 1, 1] = ks[:, 1] * np.cos(plants.skew_rad)
    C = np.zeros((n, 2, 4))
    C[:, :, :2] = S
    if design.antialias_hz is None:
        return A, B, C
    from mesg.blocks.pickoff import antialias_statespace

    f = antialias_statespace(design.antialias_hz, ("a_x", "a_y"), ("b_x", "b_y"))
    Aa = np.zeros((n, 8, 8))
    Aa[:, :4, :4] = A
    Aa[:, 4:, 4:] = f.A
    Aa[:, 4:, :4] = f.B @ C
    Ba = np.zeros((n, 8, 2))
    Ba[:, :4] = B
    Ca = np.zeros((n, 2, 8))
    Ca[:, :, 4:] = f.C
    return Aa, Ba, Ca


def _closed(A, B, C, dsp) -> np.ndarray:
    """The closed loop [[A + B Dk C, B Ck], [Bk C, Ak]] of each sample."""
    Ak, Bk, Ck, Dk = dsp
    n, m = A.shape[0], A.shape[1]
    k = Ak.shape[0]
    out = np.zeros((n, m + k, m + k))
    out[:, :m, :m] = A + B @ Dk @ C
    out[:, :m, m:] = B @ Ck
    out[:, m:, :m] = Bk @ C
    out[:, m:, m:] = Ak
    return out


def _integrals(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{A t}, int_0^t e^{A s} ds B) of each sample, from one batched exponential."""
    from scipy.linalg import expm

    n, m, k = B.shape
    augmented = np.zeros((n, m + k, m + k))
    augmented[:, :m, :m] = A * t
    augmented[:, :m, m:] = B * t
    E = expm(augmented)
    return E[:, :m, :m], E[:, :m, m:]


def sampled_plants(design: Design, A: np.ndarray, B: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The analog plants sampled exactly, as :func:`mesg.digital.discretize.sample_plant`
    samples one: (Phi, G_new, G_old, whole) with x[k+1] = Phi x + G_new v[k - whole] +
    G_old v[k - whole - 1], the DAC update the fractional delay after the sample."""
    e = design.loop.plant.electronics
    T = e.sample_period_s
    whole = int(math.floor(e.compute_delay_samples))
    tau = (e.compute_delay_samples % 1.0) * T
    Phi_late, G_late = _integrals(A, B, T - tau)
    if tau > 0:
        Phi_early, G_early = _integrals(A, B, tau)
        return Phi_late @ Phi_early, G_late, Phi_late @ G_early, whole
    return Phi_late, G_late, np.zeros_like(G_late), whole


def digital_closed(design: Design, A, B, C) -> np.ndarray:
    """The DSP loop's state matrix of each sample: the plant sampled exactly (zero-order
    hold, DAC update ``compute_delay_samples`` after the sample, whole samples as a delay
    line), the discretised DSP, the linear converters (as
    :func:`mesg.digital.model.digital_loop`)."""
    Phi, G_new, G_old, whole = sampled_plants(design, A, B)
    Ak, Bk, Ck, Dk = design.digital_dsp
    n, m, k = A.shape[0], A.shape[1], Ak.shape[0]
    chain = 2 * (whole + 1)
    size = m + k + chain
    out = np.zeros((n, size, size))
    ip, ik = slice(0, m), slice(m, m + k)

    def link(j: int) -> slice:
        return slice(m + k + 2 * j, m + k + 2 * j + 2)

    # v = Ck xk + Dk C xp: the DAC command this sample.
    v_p, v_k = Dk @ C, Ck
    out[:, ip, ip] = Phi
    if whole == 0:
        out[:, ip, ip] += G_new @ v_p
        out[:, ip, ik] = G_new @ v_k
    else:
        out[:, ip, link(whole - 1)] = G_new
    out[:, ip, link(whole)] = G_old
    out[:, ik, ip] = Bk @ C
    out[:, ik, ik] = Ak
    out[:, link(0), ip] = v_p
    out[:, link(0), ik] = v_k
    for j in range(1, whole + 1):
        out[:, link(j), link(j - 1)] = np.eye(2)
    return out


#: Samples per eigenvalue task: above this the batch is split over a small thread pool
#: (LAPACK releases the GIL; each matrix's eigenvalues do not depend on the split).
_EIG_SPLIT = 512


def _eigenvalues(matrices: np.ndarray) -> np.ndarray:
    """The eigenvalues of each matrix of the stack, on the process's cores."""
    import os

    cores = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
             else os.cpu_count() or 1)
    workers = min(cores, max(1, matrices.shape[0] // _EIG_SPLIT))
    if workers < 2:
        return np.linalg.eigvals(matrices)
    from concurrent.futures import ThreadPoolExecutor

    parts = np.array_split(matrices, workers)
    with ThreadPoolExecutor(workers) as pool:
        return np.concatenate(list(pool.map(np.linalg.eigvals, parts)))


def _verdicts(poles_s: np.ndarray, period_s: float | None) -> np.ndarray:
    """Stable / marginal / unstable per row of continuous-equivalent poles, with the
    tolerance of :func:`mesg.stability.verdict`."""
    from mesg.stability import pole_tolerance

    tol = pole_tolerance(poles_s, period_s)
    # verdict's own rule: the pole with the largest real part less its tolerance decides.
    real = np.where(np.isnan(poles_s.real), -np.inf, poles_s.real)
    worst = np.argmax(real - tol, axis=-1)[..., None]
    w_real = np.take_along_axis(real, worst, -1)[..., 0]
    w_tol = np.take_along_axis(tol, worst, -1)[..., 0]
    unstable = w_real > w_tol
    marginal = ~unstable & (w_real >= -w_tol)
    return np.where(unstable, UNSTABLE, np.where(marginal, MARGINAL, STABLE)).astype(np.int8)


@dataclass(frozen=True)
class BatchStability:
    """Stability of each sample's loop.

    Attributes
    ----------
    continuous, digital : ndarray of int8, shape (n,)
        :data:`STABLE`, :data:`MARGINAL` or :data:`UNSTABLE`.
    max_real : ndarray, shape (n,)
        Largest real part of the continuous loop's poles, rad/s.
    max_abs_z : ndarray, shape (n,)
        Largest |z| of the DSP loop's poles.
    """

    continuous: np.ndarray
    digital: np.ndarray
    max_real: np.ndarray
    max_abs_z: np.ndarray


def stability_batch(design: Design, plants: Plants, domains: tuple[str, ...] = (
        "continuous", "digital")) -> BatchStability:
    """The stability of every sample's loop, continuous and digital (a domain left out
    of ``domains`` is reported as NaN / :data:`STABLE` without being computed)."""
    A, B, C = analog_plants(design, plants)
    n = A.shape[0]
    continuous = np.zeros(n, dtype=np.int8)
    digital = np.zeros(n, dtype=np.int8)
    max_real = np.full(n, np.nan)
    max_abs_z = np.full(n, np.nan)
    if n and "continuous" in domains:
        poles = _eigenvalues(_closed(A, B, C, design.continuous_dsp))
        verdict, growth = design.outer_continuous
        continuous = np.maximum(_verdicts(poles, None), verdict).astype(np.int8)
        max_real = np.maximum(poles.real.max(axis=-1), growth)
    if n and "digital" in domains:
        z = _eigenvalues(digital_closed(design, A, B, C))
        T = design.loop.plant.electronics.sample_period_s
        with np.errstate(divide="ignore", invalid="ignore"):  # z = 0: a whole-sample delay
            s = np.log(z) / T
        verdict, growth = design.outer_digital
        digital = np.maximum(_verdicts(s, T), verdict).astype(np.int8)
        max_abs_z = np.maximum(np.abs(z).max(axis=-1), growth)
    return BatchStability(continuous, digital, max_real, max_abs_z)
