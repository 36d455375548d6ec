"""The named choices of a loop and its DSP, in a module that imports nothing heavy.

The configurations, rotor formulations, decouplers and discretisation methods are
enumerations the whole library uses (:mod:`mesg.loop.config`, :mod:`mesg.blocks`,
:mod:`mesg.digital` re-export them from here), and the loop's external signal names,
the waveforms and the bench presets' loops are fixed tuples. The command line offers
exactly these, and reads them from here so that parsing arguments imports neither
numpy, scipy nor numba.
"""

from __future__ import annotations

import enum

INPUTS = ("rate_x", "rate_y", "excite_x", "excite_y")
OUTPUTS = ("pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y")

#: The waveforms of :func:`mesg.digital.inputs.make_waveform`.
WAVEFORMS = ("constant", "step", "ramp", "sine", "chirp", "multisine", "csv")

#: The loop configuration each virtual-bench test preset measures
#: (:data:`mesg.bench.procedures.PRESETS`).
PRESET_CONFIGURATIONS = {"inner-verify": "inner", "outer-verify": "full",
                         "closed-loop": "stiffness", "stiffness": "stiffness"}


class Configuration(enum.StrEnum):
    """Which compensators the loop contains."""

    PLAIN = "plain"          # no Kc, no D, no O
    STIFFNESS = "stiffness"  # Kc only
    INNER = "inner"          # Kc + D
    FULL = "full"            # Kc + D + O

    @property
    def has_inner(self) -> bool:
        return self in (Configuration.INNER, Configuration.FULL)

    @property
    def has_outer(self) -> bool:
        return self is Configuration.FULL


class Formulation(enum.StrEnum):
    """Which rotor model: the physics of Eq. 1 or the paper's block diagram."""

    RIGID_BODY = "rigid-body"
    PAPER = "paper"

    @property
    def code(self) -> int:
        """Integer passed to the compiled kernels."""
        return 0 if self is Formulation.RIGID_BODY else 1


class InnerDecoupler(enum.StrEnum):
    """Which inner-loop decoupler D(s) the inner and full loops use."""

    SEED = "seed"      # seed Eq. 7, D = M/a: exact, leaves the nutation mode undamped
    DAMPED = "damped"  # D with band-limited added damping (robust design)


class OuterDecoupler(enum.StrEnum):
    """Which outer-loop decoupler O(s) the full loop uses."""

    PAPER = "paper"
    RIGID_BODY = "rigid-body"

    @property
    def code(self) -> int:
        """Integer passed to the compiled kernels (0 means no outer decoupler)."""
        return 1 if self is OuterDecoupler.PAPER else 2


class Method(enum.StrEnum):
    """Discretisation method of the DSP blocks."""

    TUSTIN = "tustin"
    ZOH = "zoh"
    MATCHED = "matched"


#: The methods whose result depends on ``DigitalOptions.prewarp_hz`` (Tustin's prewarp,
#: the matched map's gain-matching frequency).
PREWARPED_METHODS = (Method.TUSTIN.value, Method.MATCHED.value)


def values(kind: type[enum.StrEnum]) -> tuple[str, ...]:
    """The values of an enumeration, in order (what an option offers)."""
    return tuple(member.value for member in kind)
