"""Tune the design's free knobs until the DSP loop meets its margin specs.

The stiffness specification fixes the controller's mid-band gain (and so, with the
lead, the crossover); what remains free is the lead's ratio and the damped
decoupler's two knobs. They pull against each other, which is why a fixed default
cannot fit every rotor:

* a larger ``lead_ratio`` adds phase at crossover (the DSP's hold and computation delay
  take about 17 deg there) but moves the crossover up, closer to the delay;
* a larger ``inner_damping_ratio`` damps the hidden nutation mode harder (gain margin
  down at the torquer command) but its diagonal term costs phase at crossover;
* a higher ``inner_damping_corner`` keeps D exact further up but acts less at the
  nutation.

:func:`tune_design` evaluates a grid of the three (:data:`LEAD_RATIOS`,
:data:`DAMPING_RATIOS`, :data:`DAMPING_CORNERS`) on the DSP loop broken at the torquer
command -- the break point that decides on every rotor tried -- picks the one whose
smallest margin relative to the specs is largest (ties: the smaller lead ratio, then the
smaller damping) among those that also hold the robust-stability box (asked in rank
order of the candidates that meet the margin specs, since a vertex sweep costs seconds),
and returns the parameter set with those knobs, to be verified in full by
:func:`mesg.verification.verify_design`. A grid rather than an optimiser: the
margins jump where a crossing appears or vanishes, and 36 candidates cost seconds.
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from mesg.blas import one_blas_thread
from mesg.blocks.controller import design_controller
from mesg.errors import DesignError, MesgWarning
from mesg.guard import loop_stability
from mesg.loop.config import Loop
from mesg.margins import DIGITAL, break_point_margins
from mesg.params.model import GyroParams
from mesg.robustness import DEFAULT_BOX, ParameterBox, box_holds
from mesg.verification import verification_options

if TYPE_CHECKING:
    from mesg.digital.model import DigitalOptions

LEAD_RATIOS = (10.0, 15.0, 20.0, 30.0)
DAMPING_RATIOS = (0.2, 0.35, 0.5)
DAMPING_CORNERS = (0.3, 0.6, 1.0)


@dataclass(frozen=True)
class TuningCandidate:
    """One point of the tuning grid and its worst margin at the DSP's torquer command.

    Attributes
    ----------
    lead_ratio, inner_damping_ratio, inner_damping_corner : float
    score : float
        min(GM down, GM up)/spec and PM/spec at the torquer command (below 1 misses the
        specs); -inf for an unstable loop or an impossible design.
    """

    lead_ratio: float
    inner_damping_ratio: float
    inner_damping_corner: float
    score: float


@dataclass(frozen=True)
class TuningResult:
    """The tuned parameter set and every candidate tried, best first."""

    params: GyroParams
    candidates: tuple[TuningCandidate, ...]

    @property
    def best(self) -> TuningCandidate:
        """The chosen candidate (first in ``candidates``)."""
        return self.candidates[0]


def _with_knobs(params: GyroParams, lead: float, ratio: float, corner: float) -> GyroParams:
    controller = replace(params.controller, lead_ratio=lead, inner_damping_ratio=ratio,
                         inner_damping_corner=corner)
    return replace(params, controller=controller,
                   source=f"{params.source} (tuned: lead_ratio {lead:g}, inner_damping_ratio "
                          f"{ratio:g}, inner_damping_corner {corner:g})")


@one_blas_thread
def tune_design(nominal: GyroParams, digital_options: DigitalOptions | None = None,
                points: int = 1500,
                box: ParameterBox = DEFAULT_BOX) -> TuningResult:
    """Search the knobs for the design whose DSP loop has the largest margins.

    Parameters
    ----------
    nominal : GyroParams
        The designer's set; its stiffness specification and margin specs are kept.
    digital_options : mesg.digital.DigitalOptions, optional
    points : int
        Grid of each candidate's margin search (the winner is verified on a finer one).
    box : ParameterBox
        Of the candidates meeting the margin specs, the best that holds this box wins.

    Returns
    -------
    TuningResult
        ``params`` carries the best knobs (or is ``nominal`` unchanged if no candidate
        gives a stable loop).
    """
    spec = nominal.controller
    if spec.explicit:
        raise DesignError("[controller] num/den: an explicit Gc has no knobs to tune; "
                          "remove num and den to design the lag-lead")
    candidates, designs = [], {}
    for lead, ratio, corner in itertools.product(LEAD_RATIOS, DAMPING_RATIOS,
                                                 DAMPING_CORNERS):
        params = _with_knobs(nominal, lead, ratio, corner)
        score = -math.inf
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", MesgWarning)
                design = designs[lead, ratio, corner] = design_controller(params)
            loop = Loop.build(params, verification_options(), design=design)
            if loop_stability(loop, digital_options, domain=DIGITAL).stable:
                score = break_point_margins(loop, "dac", DIGITAL, digital_options,
                                            points).shortfall(spec.min_gain_margin_db,
                                                              spec.min_phase_margin_deg)
        except DesignError:
            pass
        candidates.append(TuningCandidate(lead, ratio, corner, score))
    ranked = sorted(candidates, key=lambda c: (-c.score, c.lead_ratio, c.inner_damping_ratio))
    # Of the candidates that meet the margin specs, the first (best) that also holds the
    # box; the box costs a vertex sweep, so it is asked of those only, in rank order.
    best = ranked[0]
    for candidate in ranked:
        if candidate.score < 1.0:
            break
        knobs = (candidate.lead_ratio, candidate.inner_damping_ratio,
                 candidate.inner_damping_corner)
        if box_holds(_with_knobs(nominal, *knobs), designs[knobs], verification_options(),
                     box, DIGITAL, digital_options):
            best = candidate
            break
    ranked.remove(best)
    ranked.insert(0, best)
    tuned = nominal if not math.isfinite(best.score) else _with_knobs(
        nominal, best.lead_ratio, best.inner_damping_ratio, best.inner_damping_corner)
    return TuningResult(tuned, tuple(ranked))
