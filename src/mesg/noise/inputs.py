"""Where the noise enters the loop: four input points added to the loop's one description.

Each point is a summing block inserted on a signal pair of
:func:`mesg.loop.description.describe` (:func:`mesg.loop.description.insert`), with a
new external input pair:

============  ==========  =======  =====================================================
point         signal      domain   what adds there
============  ==========  =======  =====================================================
``pickoff``   ``pos``     analog   pick-off and ADC quantisation noise (the ADC input)
``torque``    ``torque``  analog   Brownian, flicker, random-walk and spin-jitter torques
``amplifier`` ``vc``      analog   the torquer voltage at the electrodes
``dac``       ``dac``     dsp      the DAC's noise and quantisation (on its command)
============  ==========  =======  =====================================================

The continuous loop (:func:`noise_description`) has all four. The digital loop
(:func:`noise_system`) has the last three as inputs of its Lur'e form — the analog ones
held first-order between samples like the case rate (entering at k and k + 1), the DAC's
at k, added to the command before the clamp and the DAC's quantiser (so it is held
and delayed like the DAC's value; unlike noise after the DAC it also dithers the DAC's
quantiser and counts toward clipping, which at its size, microvolts against the 1.25 V
range, only the former matters for) — and takes the pick-off point as the ADC's
own noise input ``noise_x/y`` (:data:`mesg.digital.model.W_NOISE`), which is added to the
position inside the ADC's quantiser at each sample instant: the sampled model has no
direct path from an analog input to the ADC, and the ADC reads the position there anyway.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesg.digital.model import W_NOISE_NAMES, DigitalOptions, LureSystem, digital_loop
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop
from mesg.loop.description import (
    Block,
    Domain,
    Insertion,
    LoopDescription,
    describe,
    insert,
    pair,
)
from mesg.lti import StateSpaceBlock


@dataclass(frozen=True)
class NoisePoint:
    """One input point: the signal it sits on, its domain, its input pair's name."""

    name: str
    signal: str
    domain: Domain

    @property
    def input(self) -> str:
        """The base name of its input pair (``torque_noise`` -> torque_noise_x/y)."""
        return f"{self.name}_noise"


POINTS: tuple[NoisePoint, ...] = (
    NoisePoint("pickoff", "pos", Domain.ANALOG),
    NoisePoint("torque", "torque", Domain.ANALOG),
    NoisePoint("amplifier", "vc", Domain.ANALOG),
    NoisePoint("dac", "dac", Domain.DSP),
)
POINT_NAMES = tuple(p.name for p in POINTS)


def point(name: str) -> NoisePoint:
    """The point called ``name`` (one of :data:`POINT_NAMES`)."""
    for p in POINTS:
        if p.name == name:
            return p
    raise ConfigurationError(f"noise point {name!r}: expected one of "
                             f"{', '.join(POINT_NAMES)}")


def _insertion(p: NoisePoint) -> Insertion:
    upstream = f"{p.signal}_clean"
    block = Block(f"{p.name}_noise", p.domain, StateSpaceBlock.gain(
        np.hstack([np.eye(2), np.eye(2)]), pair(upstream) + pair(p.input), pair(p.signal)))
    return Insertion(p.signal, upstream, block, (p.input,))


def noise_description(loop: Loop, points: tuple[str, ...] = POINT_NAMES) -> LoopDescription:
    """The loop's description with the noise input points ``points`` inserted.

    Parameters
    ----------
    loop : Loop
    points : tuple of str
        Names of :data:`POINTS`; default all four.

    Returns
    -------
    LoopDescription
        Inputs: the loop's, then ``<point>_noise_x/y`` per point.
    """
    return insert(describe(loop), [_insertion(point(name)) for name in points])


def noise_system(loop: Loop, options: DigitalOptions) -> LureSystem:
    """The digital loop with the torque, amplifier and DAC noise inputs (the pick-off's is
    the ADC's own ``noise_x/y``).

    The options' own white pick-off noise (``noise_v_per_rthz``) must be 0: the noise run
    fills ``noise_x/y`` itself.
    """
    if options.noise_v_per_rthz != 0.0:
        raise ConfigurationError("noise_system: options.noise_v_per_rthz must be 0; the "
                                 "noise model gives the pick-off noise")
    return digital_loop(loop, options,
                        description=noise_description(loop, ("torque", "amplifier", "dac")))


def digital_columns(system: LureSystem, name: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """The w columns of point ``name`` in :func:`noise_system`'s Lur'e form, per axis:
    ((x at k[, x at k+1]), (y at k[, y at k+1]))."""
    if name == "pickoff":
        return tuple((system.inputs.index(n),) for n in W_NOISE_NAMES)
    return tuple(system.input_columns(n) for n in pair(point(name).input))
