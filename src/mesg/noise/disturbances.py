"""Deterministic disturbances: how far each tone shows in the rate output, through which
nutation pole it rings there, and what it does to the loop's nutation mode.

Each tone of :class:`mesg.noise.sources.Disturbances` is a phasor on one loop input of
the continuous loop with the noise points (:func:`mesg.noise.inputs.noise_description`):

* rotor imbalance at 1x and 2x the spin frequency: a torque rotating forward with the
  rotor, T = A (cos w t, sin w t), the phasor A (1, -j) on ``torque_noise``;
* motor ripple at ``ripple_harmonic`` x spin: a case-fixed torque A (1, 0);
* angular vibration: a case rate about x, (1, 0) x amplitude on ``rate``. This one is
  the measurand, not a disturbance (:attr:`Tone.rate_input`): its output on the
  sensing channel is the gyro's reading of it (:attr:`Tone.reading_gain`,
  :attr:`Tone.reading_phase_deg`); what it disturbs is the other channel and the tilt.

The steady response at the tone's frequency comes from the closed loop's state space,
y = C (jw I - A)^-1 B u + D u. Two poles are named, as ``mesg stability`` lists them:

* **the loop's nutation mode** (in the feedback): the closed-loop pole pair nearest the
  free rotor's nutation pole (about H/Je) among those with at least
  :data:`ROTOR_SHARE` of their participation in the rotor's states. With the seed's D
  (Eq. 7) D cancels it in the rate's transfer functions and it keeps the free rotor's
  damping (about 0.01): a 2x imbalance on a rotor with Jz = 2 Je falls right on it and
  tilts the rotor without showing in the rate output;
* **O's nutation pole (the free rotor's)**: the seed's outer decoupler O(s) carries the
  nutation poles of the rotor it is built from (the nominal set's) outside the
  feedback, so they stay lightly damped and appear in the rate output only (block
  ``outer`` of ``mesg stability``). None without O (inner, plain, stiffness loops).

O is outside the feedback (nothing in the loop reads its states), so the steady state
splits there: the feedback states x_f = (sI - A_ff)^-1 B_f u, O's states x_o = (sI -
A_oo)^-1 (A_of x_f + B_o u). Each is expanded over its own modes, x = sum_k V_k (sI -
L_k)^-1 (W_k^H V_k)^-1 W_k^H b over the clusters k of equal eigenvalues (V, W right and
left eigenvectors, L the cluster's eigenvalues), a pole and its conjugate summed as one
pair (:class:`ModalTerm`):

* a feedback pair's term in the tilt is C_f of its part of x_f, and in the rate output
  that part through O (C_f + C_o (sI - A_oo)^-1 A_of): the tilt's terms are exactly the
  full loop's modal expansion, and the loop's nutation mode stays apart from O's pole
  even where the two coincide (the seed's D with O built from the true rotor);
* O's pair's term in the rate output is C_o of its part of x_o, O's own expansion of
  what reaches it. O is a resonant section at the nutation, so this term is nearly all
  of the rate output at every frequency: whether the tone is in its resonance is what
  tells a ringing.

A pair's **share** of an output is the projection of its term on the whole, Re(term
conj(y)) / |y|^2: the shares of all pairs of one expansion (and of a direct feedthrough)
add up to 1 exactly. Because the eigenvectors are not orthogonal, a term can be larger
than the whole (a share above 1) where other pairs' terms cancel part of it; the pair
that cancels most is named (:attr:`Tone.tilt_cancelled_by_hz`).

A tone **rings through** a pole (:attr:`Tone.rings_through`) when the pole's pair
carries at least :data:`RINGING_SHARE` of the tone's rate output *and* the tone is in the
pole's resonance: its second-order gain re DC, 1 / |1 - r^2 + 2 j zeta r| with r = f /
f_n, is at least :data:`RESONANCE_GAIN`. A pole's term can carry most of an output far
from the pole (a partial fraction, no ringing), which the second condition leaves out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, matrix_balance

from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.guard import CONTINUOUS, LoopStability, loop_stability
from mesg.loop.config import Loop
from mesg.loop.description import pair
from mesg.noise.propagate import (
    RAD_S_TO_DPH,
    SCALE_REF_HZ,
    SENSING,
    continuous_scale_factor,
)
from mesg.noise.sources import Disturbances
from mesg.params import GyroParams

#: Smallest share of a mode's participation in the rotor's states for it to count as the
#: rotor's nutation (the damped D spreads it over its own states: 0.10 on Table 1; the
#: seed's D: 0.17).
ROTOR_SHARE = 0.05
#: A tone rings through a pole whose pair carries at least this share of its rate
#: output ...
RINGING_SHARE = 0.5
#: ... when the pole's second-order gain re DC at the tone is at least this (6 dB).
RESONANCE_GAIN = 2.0
#: Eigenvalues within this relative distance form one cluster (an isotropic loop's two
#: axes give equal poles; their eigenvectors are not biorthogonal one by one).
CLUSTER_TOLERANCE = 1e-7

LOOP_NUTATION = "the loop's nutation mode"
OUTER_NUTATION = "O's nutation pole (the free rotor's)"


@dataclass(frozen=True)
class NamedPole:
    """A pole the tones are split on (the upper one of its conjugate pair).

    Attributes
    ----------
    name : str
        :data:`LOOP_NUTATION` or :data:`OUTER_NUTATION`.
    value : complex
        rad/s.
    in_feedback : bool
        False for O's pole: outside the feedback, in the rate output only.
    """

    name: str
    value: complex
    in_feedback: bool

    @property
    def frequency_hz(self) -> float:
        """|p| / 2 pi, as ``mesg stability`` lists it."""
        return abs(self.value) / (2 * math.pi)

    @property
    def damping(self) -> float:
        """-Re p / |p|."""
        return float(-self.value.real / abs(self.value))

    def resonance_gain(self, frequency_hz: float) -> float:
        """The pole pair's second-order gain re DC at ``frequency_hz``,
        |p|^2 / |(s - p)(s - conj p)| at s = j 2 pi f."""
        s = 2j * math.pi * frequency_hz
        p = self.value
        return float(abs(p) ** 2 / abs((s - p) * (s - np.conj(p))))


@dataclass(frozen=True)
class ModalTerm:
    """One pole pair's term in a tone's steady response (module docstring).

    Attributes
    ----------
    tilt_rad, rate_out_v : ndarray, shape (2,)
        |term| in the rotor's tilt (x, y), rad, and at rate_out_x, rate_out_y, V.
    tilt_share, rate_out_share : ndarray, shape (2,)
        Its projection on the whole, Re(term conj(y)) / |y|^2 (nan where y = 0).
    resonance_gain : float
        :meth:`NamedPole.resonance_gain` at the tone.
    """

    tilt_rad: np.ndarray
    tilt_share: np.ndarray
    rate_out_v: np.ndarray
    rate_out_share: np.ndarray
    resonance_gain: float


@dataclass(frozen=True)
class Tone:
    """One tone's steady response.

    Attributes
    ----------
    name : str
    frequency_hz : float
    amplitude : float
        N m (torques) or deg/s (vibration).
    unit : str
    rate_out_v : ndarray, shape (2,)
        Amplitude at rate_out_x, rate_out_y, V.
    rate_equivalent_dph : ndarray, shape (2,)
        The same as a rate (over the scale factor at 1 Hz), deg/h.
    tilt_rad : ndarray, shape (2,)
        The rotor's tilt amplitude, x and y, rad.
    nutation : ModalTerm or None
        The loop's nutation mode's term (None when the loop has none).
    outer : ModalTerm or None
        O's nutation pole's term (None without O).
    rings_through : str or None
        :data:`OUTER_NUTATION` or :data:`LOOP_NUTATION` when the tone rings through it
        in the rate output (module docstring), else None.
    tilt_cancelled_by_hz : float
        Where the loop's nutation mode's share of the tilt exceeds 1: the frequency of
        the pole pair whose term cancels most of it (the most negative share); else nan.
    tilt_cancelled_share : float
        That pair's share of the tilt (nan with it).
    rate_input : bool
        The tone is a case rate (the measurand), not a disturbance.
    reading_gain, reading_phase_deg : float
        A rate input's reading on its sensing channel re the 1 Hz response (the scale
        factor): gain and phase, deg; nan for a torque.
    """

    name: str
    frequency_hz: float
    amplitude: float
    unit: str
    rate_out_v: np.ndarray
    rate_equivalent_dph: np.ndarray
    tilt_rad: np.ndarray
    nutation: ModalTerm | None
    outer: ModalTerm | None
    rings_through: str | None
    tilt_cancelled_by_hz: float
    tilt_cancelled_share: float
    rate_input: bool
    reading_gain: float
    reading_phase_deg: float

    @property
    def tilt_axis(self) -> int:
        """The axis of the larger tilt (0 x, 1 y), the one the tables quote."""
        return int(np.argmax(self.tilt_rad))

    @property
    def rate_axis(self) -> int:
        """The rate channel of the larger output (0 rate_out_x, 1 rate_out_y)."""
        return int(np.argmax(self.rate_out_v))

    @property
    def nutation_tilt_rad(self) -> float:
        """The loop's nutation mode's term in the tilt on :attr:`tilt_axis`, rad (nan
        without the mode)."""
        return math.nan if self.nutation is None else \
            float(self.nutation.tilt_rad[self.tilt_axis])

    @property
    def nutation_tilt_share(self) -> float:
        """Its share of the tilt on :attr:`tilt_axis` (nan without the mode)."""
        return math.nan if self.nutation is None else \
            float(self.nutation.tilt_share[self.tilt_axis])


@dataclass(frozen=True)
class DisturbanceReport:
    """Every tone's response, with the poles they were split on."""

    tones: tuple[Tone, ...]
    nutation: NamedPole | None
    outer_nutation: NamedPole | None
    scale_factor: np.ndarray
    stability: LoopStability

    @property
    def nutation_hz(self) -> float:
        """The loop's nutation mode's frequency, Hz (nan without one)."""
        return math.nan if self.nutation is None else self.nutation.frequency_hz

    @property
    def nutation_damping(self) -> float:
        """Its damping ratio (nan without one)."""
        return math.nan if self.nutation is None else self.nutation.damping

    @property
    def disturbance_tones(self) -> tuple[Tone, ...]:
        """The tones that are disturbances (torques)."""
        return tuple(t for t in self.tones if not t.rate_input)

    @property
    def rate_inputs(self) -> tuple[Tone, ...]:
        """The tones that are case rates: the measurand."""
        return tuple(t for t in self.tones if t.rate_input)


def tones_of(loop: Loop, disturbances: Disturbances) -> tuple[tuple[str, float, float, str,
                                                                    str, np.ndarray], ...]:
    """(name, Hz, amplitude, unit, input pair, phasor per unit) of each tone that is on."""
    spin_hz = loop.plant.rotor.spin_rpm / 60.0
    d = disturbances
    rotating = np.array([1.0, -1.0j])
    fixed = np.array([1.0, 0.0j])
    table = (("imbalance_1x", spin_hz, d.imbalance_1x_nm, "N m", "torque_noise", rotating),
             ("imbalance_2x", 2 * spin_hz, d.imbalance_2x_nm, "N m", "torque_noise", rotating),
             ("motor_ripple", d.ripple_harmonic * spin_hz, d.ripple_nm, "N m", "torque_noise",
              fixed),
             ("vibration", d.vibration_hz, d.vibration_dps, "deg/s", "rate", fixed))
    return tuple(t for t in table if t[2] > 0)


def free_nutation_pole(params: GyroParams) -> complex:
    """The free rotor's nutation pole of ``params`` (rigid body, det M(s) = 0), rad/s,
    upper half plane."""
    values = np.linalg.eigvals(rotor_statespace(params, Formulation.RIGID_BODY).A)
    return complex(values[np.argmax(values.imag)])


class _Modes:
    """The eigen-decomposition of a state matrix (balanced), its eigenvalues clustered
    and the clusters paired with their conjugates, and each pair's part of a steady
    state."""

    def __init__(self, A: np.ndarray, states: tuple[str, ...]):
        balanced, (scale, _) = matrix_balance(A, permute=False, separate=True)
        self.scale = scale
        self.values, self.left, self.right = eig(balanced, left=True, right=True)
        weights = np.abs(self.left.conj() * self.right)
        self.weights = weights / weights.sum(axis=0, keepdims=True)
        self.blocks = np.array([name.split(".")[0] for name in states])
        self.pairs = self._pairs()

    def _clusters(self) -> list[np.ndarray]:
        values, free = self.values, np.ones(self.values.size, dtype=bool)
        clusters = []
        for i in range(values.size):
            if not free[i]:
                continue
            near = free & (np.abs(values - values[i])
                           <= CLUSTER_TOLERANCE * max(abs(values[i]), 1.0))
            free &= ~near
            clusters.append(np.flatnonzero(near))
        return clusters

    def _pairs(self) -> list[tuple[np.ndarray, ...]]:
        """Clusters grouped with their conjugates: a real cluster alone."""
        clusters, used, pairs = self._clusters(), set(), []
        for k, members in enumerate(clusters):
            if k in used:
                continue
            used.add(k)
            value = self.values[members[0]]
            if abs(value.imag) <= CLUSTER_TOLERANCE * abs(value):
                pairs.append((members,))
                continue
            partner = min((j for j in range(len(clusters)) if j not in used),
                          key=lambda j: abs(self.values[clusters[j][0]] - np.conj(value)))
            used.add(partner)
            pairs.append((members, clusters[partner]))
        return pairs

    def upper(self) -> list[int]:
        """The eigenvalues in the upper half plane."""
        return [i for i in range(self.values.size) if self.values[i].imag > 0]

    def share(self, index: int, block: str) -> float:
        """The participation of eigenvalue ``index`` in the states of ``block``."""
        return float(self.weights[self.blocks == block, index].sum())

    def pair_of(self, index: int) -> int:
        """The pair that holds eigenvalue ``index``."""
        return next(k for k, p in enumerate(self.pairs) if any(index in c for c in p))

    def pair_hz(self, k: int) -> float:
        """A pair's frequency |p| / 2 pi, Hz."""
        return float(abs(self.values[self.pairs[k][0][0]]) / (2 * math.pi))

    def state_terms(self, s: complex, b: np.ndarray) -> np.ndarray:
        """Each pair's part of the steady state (sI - A)^-1 b, shape (pairs, states):
        V (sI - L)^-1 (W^H V)^-1 W^H b per cluster, a pair's clusters summed."""
        b = b / self.scale
        out = np.zeros((len(self.pairs), b.size), dtype=complex)
        for k, clusters in enumerate(self.pairs):
            for members in clusters:
                v, w = self.right[:, members], self.left[:, members]
                coefficients = np.linalg.solve(w.conj().T @ v, w.conj().T @ b)
                out[k] += v @ (coefficients / (s - self.values[members]))
        return out * self.scale[None, :]


def _projection(term: np.ndarray, whole: np.ndarray) -> np.ndarray:
    """Re(term conj(whole)) / |whole|^2 elementwise (nan where whole = 0)."""
    magnitude = np.abs(whole) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(magnitude > 0, (term * np.conj(whole)).real / magnitude, math.nan)


def _modal_term(term: np.ndarray, y: np.ndarray, ks: np.ndarray, pole: NamedPole,
                frequency_hz: float) -> ModalTerm:
    """A pole pair's term (rate_out_x, rate_out_y, pos_x, pos_y) against the whole."""
    return ModalTerm(np.abs(term[2:]) / ks, _projection(term[2:], y[2:]), np.abs(term[:2]),
                     _projection(term[:2], y[:2]), pole.resonance_gain(frequency_hz))


class _Split:
    """The loop's state space split at O: the feedback states and O's states, which
    nothing in the feedback reads (A[feedback, outer] = 0), so that the steady state is
    x_f = (sI - A_ff)^-1 B_f u, x_o = (sI - A_oo)^-1 (A_of x_f + B_o u)."""

    def __init__(self, model, inputs: list[int], outputs: tuple[str, ...]):
        outer = np.array([name.startswith("outer.") for name in model.states])
        self.f, self.o = np.flatnonzero(~outer), np.flatnonzero(outer)
        A = model.A
        if self.o.size and np.any(A[np.ix_(self.f, self.o)] != 0.0):
            # the description's O reads drive and writes rate_out only: never reached
            raise RuntimeError("internal: the outer decoupler's states feed the loop back")
        self.A, self.B = A, model.B[:, inputs]
        self.C, self.D = model.C, model.D[:, inputs]
        self.outputs = outputs
        names = tuple(model.states)
        self.feedback = _Modes(A[np.ix_(self.f, self.f)], tuple(names[i] for i in self.f))
        self.outer = None if not self.o.size else \
            _Modes(A[np.ix_(self.o, self.o)], tuple(names[i] for i in self.o))

    def through_outer(self, s: complex) -> np.ndarray:
        """The outputs per unit of feedback state at s: C_f + C_o (sI - A_oo)^-1 A_of."""
        gain = self.C[:, self.f].astype(complex)
        if self.o.size:
            a_oo = self.A[np.ix_(self.o, self.o)]
            gain = gain + self.C[:, self.o] @ np.linalg.solve(
                s * np.eye(self.o.size) - a_oo, self.A[np.ix_(self.o, self.f)])
        return gain

    def response(self, s: complex, u: np.ndarray):
        """(y, each feedback pair's term in y, each O pair's term in y or None)."""
        bu = self.B @ u
        loop_terms = self.feedback.state_terms(s, bu[self.f])      # (pairs, n_f)
        x_f = loop_terms.sum(axis=0)
        terms = loop_terms @ self.through_outer(s).T               # (pairs, outputs)
        y = self.through_outer(s) @ x_f + self.D @ u
        outer_terms = None
        if self.o.size:
            into_outer = self.A[np.ix_(self.o, self.f)] @ x_f + bu[self.o]
            outer_terms = self.outer.state_terms(s, into_outer) @ self.C[:, self.o].T
            y = y + self.C[:, self.o] @ np.linalg.solve(
                s * np.eye(self.o.size) - self.A[np.ix_(self.o, self.o)], bu[self.o])
        return y, terms, outer_terms


def disturbance_responses(loop: Loop, disturbances: Disturbances) -> DisturbanceReport:
    """The steady response of the continuous loop to each tone (module docstring).

    Parameters
    ----------
    loop : Loop
    disturbances : Disturbances

    Returns
    -------
    DisturbanceReport
        Its ``stability`` says whether these steady amplitudes exist (an unstable loop
        has none: they are flagged, not refused).
    """
    from mesg.noise.inputs import noise_description

    description = noise_description(loop, ("torque",))
    outputs = pair("rate_out") + pair("pos")
    inputs = pair("torque_noise") + pair("rate")
    model = description.statespace(description.inputs, outputs)
    split = _Split(model, [description.inputs.index(name) for name in inputs], outputs)
    feedback, outer = split.feedback, split.outer
    target = free_nutation_pole(loop.plant)
    rotor = [i for i in feedback.upper() if feedback.share(i, "rotor") >= ROTOR_SHARE]
    nut = min(rotor, key=lambda i: abs(feedback.values[i] - target)) if rotor else None
    out = None
    if outer is not None and outer.upper():
        outer_target = free_nutation_pole(loop.nominal)
        out = min(outer.upper(), key=lambda i: abs(outer.values[i] - outer_target))
    nutation = None if nut is None else \
        NamedPole(LOOP_NUTATION, complex(feedback.values[nut]), True)
    outer_pole = None if out is None else \
        NamedPole(OUTER_NUTATION, complex(outer.values[out]), False)
    ks = np.asarray(loop.plant.electronics.Ks, dtype=float)
    sf = continuous_scale_factor(description)
    tones = []
    for name, hz, amplitude, unit, where, phasor in tones_of(loop, disturbances):
        u = np.zeros(len(inputs), dtype=complex)
        rate_input = where == "rate"
        u[(2 if rate_input else 0):(4 if rate_input else 2)] = phasor * (
            math.radians(amplitude) if rate_input else amplitude)
        s = 2j * math.pi * hz
        y, terms, outer_terms = split.response(s, u)
        rate, tilt = np.abs(y[:2]), np.abs(y[2:]) / ks
        axis, tilt_axis = int(np.argmax(rate)), int(np.argmax(tilt))
        loop_term = None if nut is None else \
            _modal_term(terms[feedback.pair_of(nut)], y, ks, nutation, hz)
        outer_term = None if out is None else \
            _modal_term(outer_terms[outer.pair_of(out)], y, ks, outer_pole, hz)
        ringing = [(term.rate_out_share[axis], pole.name)
                   for term, pole in ((loop_term, nutation), (outer_term, outer_pole))
                   if term is not None and term.rate_out_share[axis] >= RINGING_SHARE
                   and term.resonance_gain >= RESONANCE_GAIN]
        cancelled_hz = cancelled_share = math.nan
        if loop_term is not None and loop_term.tilt_share[tilt_axis] > 1.0:
            shares = _projection(terms[:, 2 + tilt_axis], y[2 + tilt_axis])
            shares[feedback.pair_of(nut)] = math.inf
            k = int(np.argmin(shares))
            cancelled_hz, cancelled_share = feedback.pair_hz(k), float(shares[k])
        gain = phase = math.nan
        if rate_input:
            sense = SENSING["x"]   # the vibration is about x
            ratio = y[sense] / split.response(2j * math.pi * SCALE_REF_HZ, u)[0][sense]
            gain, phase = float(abs(ratio)), float(np.degrees(np.angle(ratio)))
        tones.append(Tone(name, hz, amplitude, unit, rate, rate / sf * RAD_S_TO_DPH, tilt,
                          loop_term, outer_term, max(ringing)[1] if ringing else None,
                          cancelled_hz, cancelled_share, rate_input, gain, phase))
    return DisturbanceReport(tuple(tones), nutation, outer_pole, sf,
                             loop_stability(loop, None, CONTINUOUS))
