"""Verify a design on the loop that will run: the DSP, at every break point, over a box.

:func:`verify_design` answers "does this design meet its specifications?" only after it
has checked, in this order,

1. the stability of the loop that runs — the digital (DSP) implementation with the
   default discretisation, the inner decoupler of the design and the stiffness
   compensation — and of its continuous model;
2. the margins at every break point (:data:`mesg.margins.BREAK_POINTS`: the torquer
   command, Gc's output, the pick-off) in the DSP, per axis with the other loop
   closed and per whirl mode, against ``min_gain_margin_db`` both ways and
   ``min_phase_margin_deg`` (the ``[controller]`` specification);
3. robust stability over a parameter box (:data:`mesg.robustness.DEFAULT_BOX` unless
   given): every vertex of the DSP loop stable, then a local search from the worst
   vertex; when the box fails, the largest scaled box that holds.

The answer is "yes" only when all three hold; otherwise every failure is named (the
break point and quantity, or the box corner). Never "yes" on an unstable loop. The
disk margin is reported, not specified (the unstructured bound is conservative).

The loop verified is the ``inner`` configuration (O is outside the loop: it post-
processes the drive voltage and cannot change stability or margins) of the rigid-body
formulation (the physics; the paper's block form is an approximation of it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mesg.blas import one_blas_thread
from mesg.blocks.controller import ControllerDesign
from mesg.blocks.decouplers import InnerDecoupler
from mesg.guard import LoopStability, loop_stability
from mesg.loop.config import Loop, LoopOptions
from mesg.margins import CONTINUOUS, DIGITAL, BreakPointMargins, all_margins
from mesg.params.model import GyroParams
from mesg.robustness import DEFAULT_BOX, BoxResult, ParameterBox, box_search, largest_box

if TYPE_CHECKING:
    from mesg.digital.model import DigitalOptions


@dataclass(frozen=True)
class DesignVerification:
    """What :func:`verify_design` found.

    Attributes
    ----------
    inner : str
        The inner decoupler verified ("damped" or "seed").
    stability : (LoopStability, LoopStability)
        The digital loop's and the continuous model's verdicts.
    margins : tuple of BreakPointMargins
        Every break point in the DSP and, when it is stable, the continuous model,
        worst first; empty when the DSP loop is not stable.
    min_gain_margin_db, min_phase_margin_deg : float
        The specifications checked (in the DSP).
    box : BoxResult or None
        Robust stability over the box (None when the nominal loop is already unstable).
    largest_box_scale : float
        1 when the box holds, else the largest scaling of its log-ranges that does.
    failures : tuple of str
        Each reason the answer is "no"; empty for "yes".
    """

    inner: str
    stability: tuple[LoopStability, LoopStability]
    margins: tuple[BreakPointMargins, ...]
    min_gain_margin_db: float
    min_phase_margin_deg: float
    box: BoxResult | None
    largest_box_scale: float
    failures: tuple[str, ...]

    @property
    def meets_specs(self) -> bool:
        """True only when the loop is stable, every DSP break point meets the margin
        specs and the box holds."""
        return not self.failures

    @property
    def digital_margins(self) -> tuple[BreakPointMargins, ...]:
        """The margins of the DSP loop (those the specs are checked on)."""
        return tuple(m for m in self.margins if m.domain == DIGITAL)


def verification_options(inner: InnerDecoupler | str = InnerDecoupler.DAMPED) -> LoopOptions:
    """The loop :func:`verify_design` checks: inner configuration, rigid body."""
    return LoopOptions("inner", "rigid-body", inner=inner)


@one_blas_thread
def verify_design(nominal: GyroParams, design: ControllerDesign,
                  inner: InnerDecoupler | str = InnerDecoupler.DAMPED,
                  box: ParameterBox = DEFAULT_BOX, plant: GyroParams | None = None,
                  digital_options: DigitalOptions | None = None, points: int = 4000
                  ) -> DesignVerification:
    """Verify ``design`` (made on ``nominal``) on the DSP loop it will run.

    Parameters
    ----------
    nominal : GyroParams
        What the designer believes; builds Kc, D and O.
    design : ControllerDesign
    inner : InnerDecoupler or str
        The inner decoupler of the design.
    box : ParameterBox
        Robust-stability box around ``nominal`` (true values and estimates).
    plant : GyroParams, optional
        The true plant when known to differ from ``nominal``: margins and stability are
        then taken on it, and the box's true ranges are around it (its estimate ranges
        are always around ``nominal``), as in :func:`mesg.robustness.box_search`.
    digital_options : mesg.digital.DigitalOptions, optional
        The DSP implementation (default Tustin prewarped at the crossover).
    points : int
        Grid of the margin searches.

    Returns
    -------
    DesignVerification
    """
    spec = nominal.controller
    options = verification_options(inner)
    loop = Loop.build(nominal if plant is None else plant, options, nominal=nominal,
                      design=design)
    digital = loop_stability(loop, digital_options, domain="digital")
    continuous = loop_stability(loop, domain="continuous")
    failures = []
    if not digital.stable:
        failures.append(f"the {digital.describe()}")
    if not continuous.stable:
        failures.append(f"the {continuous.describe()}")
    margins: tuple[BreakPointMargins, ...] = ()
    box_result, scale = None, 0.0
    if digital.stable:
        gm, pm = spec.min_gain_margin_db, spec.min_phase_margin_deg
        # Margins only of a stable loop: the continuous model's too only when it is.
        domains = (DIGITAL, CONTINUOUS) if continuous.stable else (DIGITAL,)
        margins = all_margins(loop, digital_options, domains, points, gm, pm)
        for m in margins:
            if m.domain != DIGITAL or m.shortfall(gm, pm) >= 1.0:
                continue
            for name, what, value in m.misses(gm, pm):
                unit = "deg" if what.startswith("phase") else "dB"
                limit = pm if unit == "deg" else gm
                failures.append(f"DSP break point '{m.point}' ({name}): {what} margin "
                                f"{value:.3g} {unit} < {limit:g} {unit}")
        box_result = box_search(nominal, design, options, box, "digital", digital_options,
                                plant=plant)
        if box_result.stable:
            scale = 1.0
        else:
            corner = ", ".join(f"{k} x{v:.4g}" for k, v in box_result.worst_point.items()
                               if abs(v - 1.0) > 1e-12)
            scale = largest_box(nominal, design, options, box, "digital", digital_options,
                                plant=plant)
            failures.append(
                f"box ({box.describe()}): {box_result.unstable_vertices} of "
                f"{box_result.vertices} corners unstable in the DSP, worst at {corner} "
                f"(damping {box_result.worst_damping:.3g}); the design holds the box scaled "
                f"to {scale:.3g} of its log-ranges ({box.describe(scale)})")
    return DesignVerification(options.inner.value, (digital, continuous), margins,
                              spec.min_gain_margin_db, spec.min_phase_margin_deg, box_result,
                              scale, tuple(failures))
