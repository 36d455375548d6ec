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

:func:`design_comparison` computes; the registry :data:`DESIGN_CLAIMS` (included in
:data:`mesg.reproduction.CLAIMS`) turns the comparison into claims.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mesg.blocks.controller import ControllerDesign
from mesg.claims import NOT_EVIDENCE, Claim, ClaimRegistry, make_claim
from mesg.digital.frf import digital_frf
from mesg.guard import DIGITAL, LoopStability, loop_stability
from mesg.loop import Loop
from mesg.margins import break_point_margins, digital_return_ratio
from mesg.params import GyroParams
from mesg.response import position_coupling_db
from mesg.robustness import DEFAULT_BOX, box_search, worst_damping
from mesg.verification import verification_options

if TYPE_CHECKING:
    from mesg.reproduction import Reproduction

DECOUPLERS = ("seed", "damped")
COUPLING_HZ = (10.0, 100.0)
WHERE = "§2.3-2.4, Eq. 7 (the seed's D); mesg's robust design"
DESIGN_CLAIMS = ClaimRegistry("design")


@dataclass(frozen=True)
class DesignRow:
    """One inner decoupler's DSP loop: stability, smallest pole damping, the margins at
    the torquer command (nan when the loop is not stable), the default box's unstable
    corners, and the position coupling at :data:`COUPLING_HZ` (dB)."""

    status: LoopStability
    damping: float
    down: float
    up: float
    pm: float
    unstable_corners: int
    corners: int
    coupling: dict[float, float]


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
    if status.stable:
        dac = break_point_margins(loop, "dac", DIGITAL)
        down, up, pm = dac.gain_margin_down_db, dac.gain_margin_up_db, dac.phase_margin_deg
    box = box_search(params, design, options, DEFAULT_BOX, DIGITAL, local_evaluations=0)
    coupling = position_coupling_db(digital_frf(loop, np.array(COUPLING_HZ)))
    row = DesignRow(status, worst_damping(loop, DIGITAL), down, up, pm,
                    box.unstable_vertices, box.vertices,
                    dict(zip(COUPLING_HZ, coupling, strict=True)))
    curves = {}
    if params.isotropic:
        L = digital_return_ratio(loop, "dac")(frequency_hz)
        for name, sign in (("forward", 1.0), ("backward", -1.0)):
            curves[inner, name] = np.abs(1.0 + L[:, 0, 0] + sign * 1j * L[:, 1, 0])
    return row, curves


@DESIGN_CLAIMS.register
def _design_claims(rep: Reproduction) -> list[Claim]:
    rows = rep.design_comparison.rows
    spec = rep.params.controller
    claims = []
    for inner, row in rows.items():
        other = rows["damped" if inner == "seed" else "seed"]
        label = "the seed's D (Eq. 7)" if inner == "seed" else "the damped D (mesg's default)"
        stability = (row.status,)
        claims += [
            make_claim(f"design_dac_gain_margin_down_db_{inner}",
                       f"DSP loop with {label}: smallest gain decrease at the torquer "
                       "command that destabilises", None, row.down, "dB", WHERE, "rigid-body",
                       _margin_note(row, other, inner), stability),
            make_claim(f"design_dac_phase_margin_deg_{inner}",
                       f"DSP loop with {label}: smallest phase margin at the torquer command",
                       None, row.pm, "deg", WHERE, "rigid-body",
                       _spec_note(row, spec), stability),
            make_claim(f"design_box_unstable_corners_{inner}",
                       f"DSP loop with {label}: unstable corners of the default box "
                       f"({DEFAULT_BOX.describe()})", None, float(row.unstable_corners),
                       f"of {row.corners}", WHERE, "rigid-body",
                       f"smallest pole damping ratio {row.damping:.3g} at nominal",
                       stability),
        ]
        for f_hz in COUPLING_HZ:
            claims.append(make_claim(
                f"design_position_coupling_{f_hz:g}hz_db_{inner}",
                f"DSP inner loop with {label}: position coupling excite_x -> pos_y at "
                f"{f_hz:g} Hz", None, row.coupling[f_hz], "dB", WHERE, "rigid-body",
                _coupling_note(row, other, inner, f_hz), stability))
    return claims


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


def _margin_note(row: DesignRow, other: DesignRow, inner: str) -> str:
    if inner == "seed":
        return (f"the hidden nutation mode keeps the free rotor's damping (smallest pole "
                f"damping {row.damping:.3g}); {row.unstable_corners} of "
                f"{row.corners} box corners unstable")
    if not (row.status.stable and other.status.stable):
        return (f"{row.unstable_corners} of {row.corners} box corners unstable; not compared "
                f"with the seed's D: one of the two DSP loops is unstable ({NOT_EVIDENCE})")
    effect = ("damping inside D makes the nutation controllable" if row.damping > other.damping
              else "damping inside D does not raise the smallest pole damping here")
    return (f"{effect} (smallest pole damping {row.damping:.3g} against {other.damping:.3g}); "
            f"{row.unstable_corners} of {row.corners} box corners unstable against "
            f"{other.unstable_corners}")


def _coupling_note(row: DesignRow, other: DesignRow, inner: str, f_hz: float) -> str:
    difference = row.coupling[f_hz] - other.coupling[f_hz]
    if inner == "seed":
        return "exact in the continuous model (Eq. 12); the DSP's digitisation floor"
    if not (row.status.stable and other.status.stable):
        return "not compared with the seed's D: one of the two DSP loops is unstable"
    lowest = COUPLING_HZ[0]
    small = abs(row.coupling[lowest] - other.coupling[lowest]) < 1.0
    return (f"{difference:+.1f} dB against the seed's D: the price of the added damping"
            + (", which D's high-pass keeps small at low frequency" if small else
               f", {row.coupling[lowest] - other.coupling[lowest]:+.1f} dB even at "
               f"{lowest:g} Hz"))
