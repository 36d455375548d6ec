"""The reproduction's design claims: the seed's inner decoupler beside mesg's default.

The seed's figures are reproduced with its own D (Eq. 7) and O (Eq. 9). mesg's default
inner decoupler is the damped one (:mod:`mesg.blocks.decouplers`), chosen because the
seed's D leaves the rotor's nutation in the loop with the free rotor's damping. These
claims put the two side by side on the DSP loop that runs (inner configuration, rigid
body, Tustin at 20 kHz, the same Gc): the margins at the torquer command, the smallest
pole damping ratio, how many corners of the default parameter box are unstable, and
what the damping costs in position decoupling. Each carries its DSP loop's stability;
the notes are computed from the numbers. The return difference |1 + L| of each whirl
mode at the torquer command shows why: the seed's D leaves it near the nutation at a
fraction of 1, which a few per cent of gain or spin error close.

The nutation mode of each loop is named by what it is (:func:`nutation_modes`): in the
continuous loop with the seed's D it is the free rotor's nutation pole itself (D cancels
it: a hidden mode, :func:`mesg.reproduction.free_nutation_pole`); with the damped D it
is that pole continued as D's added damping c_d grows from 0 to its value; in the DSP it
is the continuous mode continued as the sample rate falls from 64 times its value to it
(s = ln z / T). The smallest damping of any DSP pole (``DesignRow.damping``) is quoted
apart from it, and the notes say when the two are the same pole. Damping ratios are
quoted to three digits, frequencies to four (:func:`mode_text`).

Axes: the margins are the worst of the x, y (and, isotropic, whirl) loops at the torquer
command, and the note names the loop that sets them; the position coupling is per
excitation axis (excite_x -> pos_y over excite_x -> pos_x for x), one claim per axis on
an anisotropic set (:func:`mesg.claims.axis_ids`); the box and the poles are the whole
loop's.

:func:`design_comparison` computes; the registry :data:`DESIGN_CLAIMS` (included in
:data:`mesg.reproduction.CLAIMS`) turns the comparison into claims.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mesg.blocks.controller import ControllerDesign
from mesg.blocks.rotor import Formulation, rotor_statespace
from mesg.claims import CLAIM_AXES, NOT_EVIDENCE, Claim, ClaimRegistry, make_claim
from mesg.digital.frf import digital_frf
from mesg.digital.model import DigitalOptions, digital_loop
from mesg.errors import ConfigurationError
from mesg.guard import DIGITAL, LoopStability, loop_stability
from mesg.loop import Loop
from mesg.loop.statespace import loop_statespace
from mesg.margins import break_point_margins, digital_return_ratio, gain_margins
from mesg.params import GyroParams
from mesg.response import db
from mesg.robustness import DEFAULT_BOX, box_search, worst_damping
from mesg.verification import verification_options

if TYPE_CHECKING:
    from mesg.reproduction import Reproduction

DECOUPLERS = ("seed", "damped")
COUPLING_HZ = (10.0, 100.0)
FAST_SAMPLING = 64.0  # the DSP's nutation mode is continued from 64 x the sample rate
WHERE = "§2.3-2.4, Eq. 7 (the seed's D); mesg's robust design"
DESIGN_CLAIMS = ClaimRegistry("design")


def damping_ratio(pole: complex) -> float:
    """-Re(s)/|s| of a pole (rad/s)."""
    return -pole.real / abs(pole)


def mode_text(pole: complex) -> str:
    """A mode as every note and reading quotes it: "damping ratio 0.0117 at 398.9 Hz"."""
    if not np.isfinite(pole):
        return "not tracked"
    return f"damping ratio {damping_ratio(pole):.3g} at {abs(pole) / (2 * math.pi):.4g} Hz"


def free_nutation_pole(params: GyroParams) -> complex:
    """The free rotor's nutation pole, rad/s (upper half plane): the root of
    det M(s) = 0 near iH/sqrt(Je_x Je_y), from the rigid-body rotor's state space
    (lambda = C omega included; no torquer spring, no loop). Isotropic: the root of
    Je s^2 + (C - iH) s - i lambda = 0 near iH/Je, damping ratio about
    C (Jz - Je)/(Jz H).

    Parameters
    ----------
    params : GyroParams

    Returns
    -------
    complex
    """
    values = np.linalg.eigvals(rotor_statespace(params, Formulation.RIGID_BODY).A)
    upper = values[values.imag > 0]
    return complex(upper[np.argmax(np.abs(upper))])


def follow_mode(start: complex, eigenvalues: Callable[[float], np.ndarray],
                smallest_step: float = 1.0 / 4096) -> complex:
    """One eigenvalue followed along a family ``eigenvalues(t)``, t from 0 to 1.

    Starts at the eigenvalue of ``eigenvalues(0)`` nearest ``start``; each step takes
    the eigenvalue nearest the last one, and is halved until that one is unambiguous
    (nearer than a quarter of the next nearest), so that the mode followed is the one
    continued, not a neighbour it passes.

    Parameters
    ----------
    start : complex
    eigenvalues : callable
        t -> every eigenvalue at t (any number of them).
    smallest_step : float

    Returns
    -------
    complex
        The eigenvalue at t = 1.

    Raises
    ------
    ConfigurationError
        No unambiguous step down to ``smallest_step`` (two modes meet).
    """
    def nearest(values: np.ndarray, target: complex) -> complex | None:
        distance = np.abs(values - target)
        order = np.argsort(distance)
        if order.size > 1 and distance[order[0]] > 0.25 * distance[order[1]]:
            return None
        return complex(values[order[0]])

    current = nearest(eigenvalues(0.0), start)
    t, step = 0.0, 0.125
    while current is not None and t < 1.0:
        step = min(step, 1.0 - t)
        found = nearest(eigenvalues(t + step), current)
        if found is None:
            step /= 2.0
            if step < smallest_step:
                break
            continue
        current, t, step = found, t + step, min(2.0 * step, 0.25)
    if current is None or t < 1.0:
        raise ConfigurationError(f"the mode followed from {start:.6g} rad/s meets another "
                                 f"at t = {t:.4g}: not continued")
    return current


def nutation_modes(params: GyroParams, design: ControllerDesign, inner: str
                   ) -> tuple[complex, complex]:
    """The nutation mode of the DSP design loop (:func:`verification_options`: inner
    configuration, rigid body) with the inner decoupler ``inner``, continuous and in the
    DSP (rad/s, upper half plane; the DSP's as s = ln z / T).

    Continuous: the free rotor's nutation pole, the mode the seed's D keeps (hidden);
    for the damped D continued from there as its c_d grows from 0
    (``inner_damping_ratio`` scaled by t). DSP: the continuous mode continued as the
    sample rate falls from :data:`FAST_SAMPLING` times its value to it. A mode that
    meets another on the way is nan (:func:`follow_mode`).
    """
    options = verification_options(inner)
    spec = params.controller

    def continuous(t: float) -> np.ndarray:
        if t == 0.0 or options.inner.value == "seed":
            loop = Loop.build(params, verification_options("seed"), design=design)
        else:
            scaled = dataclasses.replace(params, controller=dataclasses.replace(
                spec, inner_damping_ratio=t * spec.inner_damping_ratio))
            loop = Loop.build(scaled, options, design=design)
        return np.linalg.eigvals(loop_statespace(loop).A)

    fs = params.electronics.sample_rate_hz

    def sampled(t: float) -> np.ndarray:
        rate = fs * FAST_SAMPLING ** (1.0 - t)
        faster = dataclasses.replace(params, electronics=dataclasses.replace(
            params.electronics, sample_rate_hz=rate))
        z = np.linalg.eigvals(digital_loop(Loop.build(faster, options, design=design),
                                           DigitalOptions()).linear().A)
        z = z[np.abs(z) > 1e-300]  # pure delays (z = 0)
        return np.log(z) * rate

    try:
        mode = follow_mode(free_nutation_pole(params), continuous)
    except ConfigurationError:
        return complex(math.nan, math.nan), complex(math.nan, math.nan)
    try:
        return mode, follow_mode(mode, sampled)
    except ConfigurationError:
        return mode, complex(math.nan, math.nan)


@dataclass(frozen=True)
class DesignRow:
    """One inner decoupler's DSP loop.

    Attributes
    ----------
    status : LoopStability
    damping : float
        The smallest damping ratio of any DSP pole (s = ln z / T).
    down, up, pm : float
        The margins at the torquer command, the worst of the loops (nan when the loop
        is not stable); ``down_loop``, ``up_loop``, ``pm_loop`` name the loop that sets
        each ("x", "y", "forward whirl", "backward whirl"; "" without margins).
    unstable_corners, corners : int
        The default box's unstable corners, of how many.
    coupling : dict
        (axis, f_hz) -> position coupling excite -> pos across over direct, dB, at
        :data:`COUPLING_HZ` (axis "x": excite_x -> pos_y over excite_x -> pos_x).
    nutation_continuous, nutation_digital : complex
        The loop's nutation mode, rad/s, continuous and in the DSP
        (:func:`nutation_modes`).
    """

    status: LoopStability
    damping: float
    down: float
    up: float
    pm: float
    unstable_corners: int
    corners: int
    coupling: dict[tuple[str, float], float]
    nutation_continuous: complex = complex(math.nan, math.nan)
    nutation_digital: complex = complex(math.nan, math.nan)
    down_loop: str = ""
    up_loop: str = ""
    pm_loop: str = ""

    @property
    def nutation_is_least_damped(self) -> bool:
        """The DSP's nutation mode is the pole of smallest damping."""
        return bool(np.isfinite(self.nutation_digital)) and math.isclose(
            damping_ratio(self.nutation_digital), self.damping, rel_tol=1e-6, abs_tol=1e-9)


@dataclass(frozen=True)
class DesignComparison:
    """The seed's D beside the damped D on the DSP loop.

    Attributes
    ----------
    rows : dict
        decoupler ("seed", "damped") -> its :class:`DesignRow`.
    frequency_hz : ndarray
    return_difference : dict
        (decoupler, "forward" | "backward") -> |1 + L| of that whirl mode at the torquer
        command, on ``frequency_hz`` (isotropic sets; empty otherwise).
    stability : dict
        decoupler -> LoopStability of its DSP loop.
    """

    rows: dict[str, DesignRow]
    frequency_hz: np.ndarray
    return_difference: dict[tuple[str, str], np.ndarray]
    stability: dict


def design_comparison(params: GyroParams, design: ControllerDesign,
                      frequency_hz: np.ndarray) -> DesignComparison:
    """The rows and return-difference curves comparing the seed's D with the damped D
    on the DSP loop of ``params`` (``frequency_hz`` below Nyquist)."""
    return comparison_of([design_row(params, design, inner, frequency_hz)
                          for inner in DECOUPLERS], frequency_hz)


def comparison_of(parts, frequency_hz: np.ndarray) -> DesignComparison:
    """The comparison from :func:`design_row`'s results, one per decoupler of
    :data:`DECOUPLERS` in that order (computed anywhere, e.g. in worker processes)."""
    rows = {inner: row for inner, (row, _) in zip(DECOUPLERS, parts, strict=True)}
    curves = {key: value for _, part in parts for key, value in part.items()}
    return DesignComparison(rows, np.asarray(frequency_hz, dtype=float), curves,
                            {inner: row.status for inner, row in rows.items()})


def design_row(params: GyroParams, design: ControllerDesign, inner: str,
               frequency_hz: np.ndarray
               ) -> tuple[DesignRow, dict[tuple[str, str], np.ndarray]]:
    """One decoupler's row of :func:`design_comparison` (its box search is most of the
    work) and its return-difference curves (isotropic sets; empty otherwise)."""
    options = verification_options(inner)
    loop = Loop.build(params, options, design=design)
    status = loop_stability(loop, domain=DIGITAL)
    down = up = pm = math.nan
    setting = {"down": "", "up": "", "pm": ""}
    if status.stable:
        dac = break_point_margins(loop, "dac", DIGITAL)
        down, up, pm = dac.gain_margin_down_db, dac.gain_margin_up_db, dac.phase_margin_deg
        setting = _setting_loops(dac, down, up, pm)
    box = box_search(params, design, options, DEFAULT_BOX, DIGITAL, local_evaluations=0)
    frf = digital_frf(loop, np.array(COUPLING_HZ))
    coupling = {}
    for axis, other in zip(CLAIM_AXES, CLAIM_AXES[::-1], strict=True):
        values = db(frf.path(f"excite_{axis}", f"pos_{other}")
                    / frf.path(f"excite_{axis}", f"pos_{axis}"))
        coupling.update({(axis, f): float(v) for f, v in zip(COUPLING_HZ, values,
                                                              strict=True)})
    continuous, sampled = nutation_modes(params, design, inner)
    row = DesignRow(status, worst_damping(loop, DIGITAL), down, up, pm,
                    box.unstable_vertices, box.vertices, coupling, continuous, sampled,
                    setting["down"], setting["up"], setting["pm"])
    curves = {}
    if params.isotropic:
        L = digital_return_ratio(loop, "dac")(frequency_hz)
        for name, sign in (("forward", 1.0), ("backward", -1.0)):
            curves[inner, name] = np.abs(1.0 + L[:, 0, 0] + sign * 1j * L[:, 1, 0])
    return row, curves


def _setting_loops(dac, down: float, up: float, pm: float) -> dict[str, str]:
    """Which loop ("x", "y", a whirl) sets each worst margin of ``dac``."""
    loops = [("x", dac.axes[0]), ("y", dac.axes[1])]
    if dac.whirl is not None:
        loops += [("forward whirl", dac.whirl[0]), ("backward whirl", dac.whirl[1])]

    def first(test) -> str:
        return next((name for name, m in loops if test(m)), "")

    return {"down": first(lambda m: gain_margins(m)[0] == down),
            "up": first(lambda m: gain_margins(m)[1] == up),
            "pm": first(lambda m: any(abs(c.margin) == pm for c in m.gain_crossings))}


@DESIGN_CLAIMS.register
def _design_claims(rep: Reproduction) -> list[Claim]:
    rows = rep.design_comparison.rows
    spec = rep.params.controller
    loops = "x and y" + (" and whirl" if rep.params.isotropic else "")
    claims = []
    for inner, row in rows.items():
        other = rows["damped" if inner == "seed" else "seed"]
        label = "the seed's D (Eq. 7)" if inner == "seed" else "the damped D (mesg's default)"
        stability = (row.status,)
        claims += [
            make_claim(f"design_dac_gain_margin_down_db_{inner}",
                       f"DSP loop with {label}: smallest gain decrease at the torquer "
                       f"command that destabilises, the worst of the {loops} loops", None,
                       row.down, "dB", WHERE, "rigid-body",
                       _margin_note(rep, row, other, inner), stability),
            make_claim(f"design_dac_phase_margin_deg_{inner}",
                       f"DSP loop with {label}: smallest phase margin at the torquer command, "
                       f"the worst of the {loops} loops", None, row.pm, "deg", WHERE,
                       "rigid-body", _spec_note(row, spec), stability),
            make_claim(f"design_box_unstable_corners_{inner}",
                       f"DSP loop with {label}: unstable corners of the default box "
                       f"({DEFAULT_BOX.describe()})", None, float(row.unstable_corners),
                       f"of {row.corners}", WHERE, "rigid-body", _damping_note(row),
                       stability),
        ]
        for axis in rep.claim_axes:
            for f_hz in COUPLING_HZ:
                claims.append(make_claim(
                    rep.axis_id(f"design_position_coupling_{f_hz:g}hz_db_{inner}", axis),
                    f"DSP inner loop with {label}: position coupling {axis.excite} -> "
                    f"{axis.pos_cross} over {axis.excite} -> {axis.pos} at {f_hz:g} Hz",
                    None, row.coupling[axis.name, f_hz], "dB", WHERE, "rigid-body",
                    _coupling_note(row, other, inner, f_hz, axis.name), stability))
    return claims


def _least_damped(row: DesignRow) -> str:
    """Whether the DSP's nutation mode is its least damped pole, as the notes say it."""
    if row.nutation_is_least_damped:
        return "no DSP pole is less damped"
    return f"the least damped DSP pole has damping ratio {row.damping:.3g}"


def _damping_note(row: DesignRow) -> str:
    text = (f"smallest damping ratio of any DSP pole (s = ln z / T) {row.damping:.3g} at "
            "nominal")
    if row.nutation_is_least_damped:
        return text + ": the nutation mode"
    return text + f"; the nutation mode: {mode_text(row.nutation_digital)}"


def _spec_note(row: DesignRow, spec) -> str:
    """The margins against the specification, saying whether they meet it."""
    if not row.status.stable:
        return f"no margins: {row.status.describe()}"
    misses = []
    if min(row.down, row.up) < spec.min_gain_margin_db:
        misses.append(f"gain margin {min(row.down, row.up):.3g} dB < "
                      f"{spec.min_gain_margin_db:g} dB")
    if row.pm < spec.min_phase_margin_deg:
        misses.append(f"phase margin {row.pm:.3g} deg < {spec.min_phase_margin_deg:g} deg")
    verdict = ("meets the specification" if not misses
               else "misses the specification: " + ", ".join(misses))
    return (f"gain increase {row.up:.3g} dB; {verdict} ({spec.min_phase_margin_deg:g} deg, "
            f"{spec.min_gain_margin_db:g} dB both ways)")


def _margin_note(rep: Reproduction, row: DesignRow, other: DesignRow, inner: str) -> str:
    fs_khz = rep.params.electronics.sample_rate_hz / 1e3
    corners = f"{row.unstable_corners} of {row.corners} box corners unstable"
    setting = f"; set by the {row.down_loop} loop" if row.down_loop else ""
    if inner == "seed":
        free = free_nutation_pole(rep.params)
        own = (" (the free rotor's nutation pole: D cancels it, a hidden mode)"
               if abs(row.nutation_continuous - free) <= 1e-6 * abs(free) else "")
        return (f"the seed's D leaves the nutation mode lightly damped: "
                f"{mode_text(row.nutation_continuous)} in the continuous loop{own}, "
                f"{mode_text(row.nutation_digital)} in the {fs_khz:g} kHz DSP "
                f"(s = ln z / T); {_least_damped(row)}; {corners}{setting}")
    if not (row.status.stable and other.status.stable):
        return (f"{corners}; not compared with the seed's D: one of the two DSP loops is "
                f"unstable ({NOT_EVIDENCE}){setting}")
    mine, theirs = (damping_ratio(r.nutation_digital) for r in (row, other))
    if not (math.isfinite(mine) and math.isfinite(theirs)):
        effect = "the nutation mode is not followed to compare its damping (it meets another)"
    elif mine > theirs:
        effect = "damping inside D makes the nutation mode controllable and damped"
    else:
        effect = "damping inside D does not raise the nutation mode's damping here"
    return (f"{effect}: {mode_text(row.nutation_digital)} in the {fs_khz:g} kHz DSP "
            f"({mode_text(row.nutation_continuous)} continuous) against "
            f"{mode_text(other.nutation_digital)} with the seed's D; {_least_damped(row)}; "
            f"{corners} against {other.unstable_corners}{setting}")


def _coupling_note(row: DesignRow, other: DesignRow, inner: str, f_hz: float,
                   axis: str) -> str:
    difference = row.coupling[axis, f_hz] - other.coupling[axis, f_hz]
    if inner == "seed":
        return "exact in the continuous model (Eq. 12); the DSP's digitisation floor"
    if not (row.status.stable and other.status.stable):
        return "not compared with the seed's D: one of the two DSP loops is unstable"
    lowest = COUPLING_HZ[0]
    low = row.coupling[axis, lowest] - other.coupling[axis, lowest]
    return (f"{difference:+.1f} dB against the seed's D: the price of the added damping"
            + (", which D's high-pass keeps small at low frequency" if abs(low) < 1.0 else
               f", {low:+.1f} dB even at {lowest:g} Hz"))
