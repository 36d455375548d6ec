"""Stability of the whole interconnection, and its margins.

The verdict comes from every eigenvalue of the closed loop's state space
(:func:`mesg.loop.loop_statespace`), including the modes that the decouplers cancel in
the input-output responses. Each pole is labelled with

* the block it belongs to — the largest share of its participation factors
  |v_k w_k| (right and left eigenvectors), which do not depend on state scaling;
* whether it is *hidden*: uncontrollable from the loop inputs or unobservable at its
  outputs (Popov-Belevitch-Hautus test on the eigenvectors, after balancing and
  normalising B's columns and C's rows).

The paper formulation's -Omega/s is an integrator of the case rate (the case angle):
its two poles at s = 0 are driven by the input alone and are reported as *exogenous*,
outside the verdict.

Verdicts: ``unstable`` if a loop pole has Re p > tol, ``marginal`` if the largest real
part is within tol of 0 (e.g. the undamped rigid-body outer decoupler), else
``stable``; tol = 1e-9 |p| + 1e-12 rad/s.

Margins are taken with the loop broken at the controller output (the DAC), where the
digital controller meets the analog plant (:func:`mesg.loop.loop_return_ratio`):
loop-at-a-time SISO margins of each axis, l_x = L_xx - L_xy L_yx / (1 + L_yy), and
the balanced MIMO disk margin, each in continuous time and with the sampled loop's
delay (hold + computation) as a pure delay below the Nyquist frequency.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eig, matrix_balance

from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.loop.config import Loop
from mesg.loop.frf import loop_return_ratio
from mesg.loop.statespace import loop_statespace
from mesg.lti import (
    DiskMargin,
    SisoMargins,
    StateSpaceBlock,
    disk_margin,
    loop_at_a_time,
    siso_margins,
)

HIDDEN_TOLERANCE = 1e-7
_INPUT_GROUPS = {"rate": [0, 1], "excite": [2, 3]}  # columns of loop_statespace's B


@dataclass(frozen=True)
class Pole:
    """One closed-loop eigenvalue.

    Attributes
    ----------
    value : complex
        rad/s.
    frequency_hz : float
        |value| / 2 pi.
    damping : float
        -Re(value)/|value| (1 for a pole at 0).
    block : str
        The block whose states participate most (rotor, controller, inner, outer).
    hidden : bool
        Uncontrollable or unobservable from the loop's inputs and outputs.
    excited_by : tuple of str
        Which input groups ("rate", "excite") reach the mode; a mode cancelled in the
        excitation path only (the rigid body's nutation behind D) lists "rate" alone.
    exogenous : bool
        The paper formulation's case-angle integrator; not a loop mode.
    note : str
        "rotor nutation" or "rotor precession" when the pole is one of the true
        rotor's open-loop modes, kept in the loop by a cancellation; else "".
    z : complex or None
        For a discrete-time loop, the eigenvalue itself; ``value`` is then its
        s-plane equivalent ln(z)/T (-inf for z = 0), so that frequency, damping and the
        verdict read the same in both domains.
    period_s : float or None
        The sampling period of a discrete-time loop.
    """

    value: complex
    frequency_hz: float
    damping: float
    block: str
    hidden: bool
    excited_by: tuple[str, ...]
    exogenous: bool
    note: str = ""
    z: complex | None = None
    period_s: float | None = None


@dataclass(frozen=True)
class AxisMargins:
    """Loop-at-a-time margins of one axis, continuous and with the sampling delay."""

    axis: str
    continuous: SisoMargins
    with_delay: SisoMargins


@dataclass(frozen=True)
class StabilityReport:
    """Poles, verdict and margins of one loop."""

    poles: tuple[Pole, ...]
    verdict: str
    max_real: float
    axes: tuple[AxisMargins, ...]
    disk: DiskMargin
    disk_with_delay: DiskMargin
    delay_s: float
    decoupled: bool

    @property
    def stable(self) -> bool:
        """True for the verdict ``stable``."""
        return self.verdict == "stable"


def _participation(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    values, left, right = eig(A, left=True, right=True)
    weights = np.abs(left.conj() * right)
    weights /= weights.sum(axis=0, keepdims=True)
    return values, left, right, weights


def rotor_modes(loop: Loop) -> dict[str, np.ndarray]:
    """Open-loop modes of the true rotor, roots of det M(s) = 0, as
    {"rotor nutation": ..., "rotor precession": ...} (each the conjugate pair)."""
    model = rotor_statespace(loop.plant, Formulation.RIGID_BODY)
    values = np.linalg.eigvals(model.A)
    values = values[np.argsort(np.abs(values))]
    return {"rotor precession": values[:2], "rotor nutation": values[2:]}


def classify_poles(model: StateSpaceBlock, known: dict[str, np.ndarray] | None = None,
                   period_s: float | None = None,
                   input_groups: dict[str, list[int]] | None = None) -> tuple[Pole, ...]:
    """Eigenvalues of ``model.A`` with their block, hidden and exogenous labels.

    Parameters
    ----------
    model : StateSpaceBlock
        A closed loop from :func:`mesg.loop.loop_statespace`.
    known : dict, optional
        Named reference poles (rad/s); a pole within 1e-6 relative of one is noted
        with its name.
    period_s : float, optional
        Sampling period when ``model`` is a discrete-time loop (eigenvalues are z).
    input_groups : dict, optional
        Input-group name to the columns of ``model.B`` it covers; default rate and
        excitation of :func:`mesg.loop.loop_statespace`.

    Returns
    -------
    tuple of Pole
        Sorted by frequency.
    """
    A_bal, (scale, _) = matrix_balance(model.A, permute=False, separate=True)
    B = model.B / scale[:, None]
    C = model.C * scale[None, :]
    B = B / np.maximum(np.linalg.norm(B, axis=0, keepdims=True), 1e-300)
    C = C / np.maximum(np.linalg.norm(C, axis=1, keepdims=True), 1e-300)
    eigenvalues, left, right, weights = _participation(A_bal)
    if eigenvalues.size == 0:  # a static loop: no poles
        return ()
    values = eigenvalues if period_s is None else _s_equivalent(eigenvalues, period_s)
    groups = _INPUT_GROUPS if input_groups is None else input_groups
    # Every pole's measures at once (a pole per column of left, right and weights).
    state_blocks = [name.split(".")[0] for name in model.states]
    blocks = list(dict.fromkeys(state_blocks))
    exogenous_states = np.array([name.startswith("rotor.psi") for name in model.states])
    left_norm = np.linalg.norm(left, axis=0)
    reach = {group: np.linalg.norm(left.conj().T @ B[:, cols], axis=1) / left_norm
             for group, cols in groups.items() if max(cols) < B.shape[1]}
    controllable = np.max(list(reach.values()), axis=0)
    observable = np.linalg.norm(C @ right, axis=0) / np.linalg.norm(right, axis=0)
    # each block's share, its states' weights added in state order
    share = np.zeros((len(blocks), len(values)))
    np.add.at(share, [blocks.index(block) for block in state_blocks], weights)
    exogenous = weights[exogenous_states].sum(axis=0) > 0.5
    poles = []
    for i, value in enumerate(values):
        note = next((name for name, refs in (known or {}).items()
                     if np.isfinite(value) and np.min(np.abs(refs - value)) < 1e-6 * abs(value)),
                    "")
        magnitude = abs(value)
        finite = np.isfinite(magnitude) and magnitude > 0
        poles.append(Pole(
            value=complex(value), frequency_hz=magnitude / (2 * np.pi),
            damping=float(-value.real / magnitude) if finite else 1.0,
            block=blocks[int(np.argmax(share[:, i]))],
            hidden=bool(min(controllable[i], observable[i]) < HIDDEN_TOLERANCE),
            excited_by=tuple(g for g, r in reach.items() if r[i] >= HIDDEN_TOLERANCE),
            exogenous=bool(exogenous[i]), note=note,
            z=None if period_s is None else complex(eigenvalues[i]), period_s=period_s))
    return tuple(sorted(poles, key=lambda p: (p.frequency_hz, p.value.imag)))


def _s_equivalent(z: np.ndarray, period_s: float) -> np.ndarray:
    with np.errstate(divide="ignore"):
        real = np.log(np.abs(z)) / period_s  # -inf for z = 0 (a pure delay)
    return real + 1j * (np.angle(z) / period_s)


def verdict(poles: tuple[Pole, ...]) -> tuple[str, float]:
    """('stable' | 'marginal' | 'unstable', largest real part) over the loop poles."""
    loop_poles = [p for p in poles if not p.exogenous]
    if not loop_poles:
        return "stable", float("-inf")
    worst = max(loop_poles, key=lambda p: p.value.real - _tolerance(p))
    max_real = max(p.value.real for p in loop_poles)
    if worst.value.real > _tolerance(worst):
        return "unstable", max_real
    if worst.value.real >= -_tolerance(worst):
        return "marginal", max_real
    return "stable", max_real


def feedback_verdict(poles: tuple[Pole, ...]) -> tuple[str, float]:
    """:func:`verdict` over the poles inside the feedback: O (block ``outer``) filters
    the drive into the rate output outside the loop, so its poles (the rigid-body O's
    undamped nutation pair) make the loop marginal without touching its margins."""
    return verdict(tuple(p for p in poles if p.block != "outer"))


def _tolerance(pole: Pole) -> float:
    if not np.isfinite(pole.value):
        return 0.0
    return float(pole_tolerance(np.array([pole.value]), pole.period_s)[0])


def pole_tolerance(values: np.ndarray, period_s: float | None) -> np.ndarray:
    """How close to the stability boundary a pole's real part (rad/s) counts as on it
    (marginal): 1e-9 |p| + 1e-12, plus for a DSP pole (``period_s`` given) the
    resolution of ln|z|/T, since |z| is known to a few ulps (4e-12 rad/s at 20 kHz) and
    a marginal DSP mode must not read as unstable. 0 where a value is not finite.

    Parameters
    ----------
    values : ndarray of complex
        Continuous poles, or the s-plane equivalents ln(z)/T of DSP poles.
    period_s : float or None

    Returns
    -------
    ndarray of float, shaped like ``values``
    """
    resolution = 0.0 if period_s is None else 64 * np.finfo(float).eps / period_s
    with np.errstate(invalid="ignore"):
        tol = 1e-9 * np.abs(values) + 1e-12 + resolution
    return np.where(np.isfinite(values), tol, 0.0)


def stability(loop: Loop, points: int = 4000) -> StabilityReport:
    """Poles, verdict and margins of ``loop``.

    Parameters
    ----------
    loop : Loop
    points : int
        Log-spaced frequencies bracketing margin crossings and sampling the disk margin.

    Returns
    -------
    StabilityReport
    """
    poles = classify_poles(loop_statespace(loop), rotor_modes(loop))
    state, max_real = verdict(poles)
    fs = loop.plant.electronics.sample_rate_hz
    delay = loop.plant.electronics.loop_delay_s
    band = (1e-2, 50.0 * fs)

    def ratio(s: np.ndarray, with_delay: bool) -> np.ndarray:
        L = loop_return_ratio(loop, s)
        return L * np.exp(-s * delay)[:, None, None] if with_delay else L

    def axis_loop(index: int, with_delay: bool):
        return lambda s: loop_at_a_time(ratio(s, with_delay), index)

    axes = tuple(
        AxisMargins(axis, siso_margins(axis_loop(i, False), *band, points),
                    siso_margins(axis_loop(i, True), band[0], fs / 2, points))
        for i, axis in enumerate("xy"))
    f = np.geomspace(*band, points)
    f_delay = np.geomspace(band[0], fs / 2, points)
    L = ratio(2j * np.pi * f, False)
    off = np.abs(L[:, [0, 1], [1, 0]]) / np.abs(L[:, [0, 1], [0, 1]])
    return StabilityReport(
        poles=poles, verdict=state, max_real=max_real, axes=axes,
        disk=disk_margin(f, L),
        disk_with_delay=disk_margin(f_delay, ratio(2j * np.pi * f_delay, True)),
        delay_s=delay, decoupled=bool(np.max(off) < 1e-9))
