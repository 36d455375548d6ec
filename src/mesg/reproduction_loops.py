"""The loops of the reproduction, as keys: :class:`~mesg.loop.LoopOptions` with the seed's
decouplers (D of Eq. 7, O of Eq. 9), normalised so that one loop has one key.

:func:`seed_loop` builds them; :func:`stiffness_case` is the one place where a
stiffness-compensation ratio k = 0 means the ``plain`` loop (no compensation at all);
:data:`STIFFNESS_CASES` are the seed's Fig. 10 cases C1, C2, C3 (k = 0, 1, 2);
:data:`FIGURE_LOOPS` the configurations of the figures; :func:`loop_label` a short name
for text (never a key).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mesg.loop import Configuration, LoopOptions
from mesg.loop.config import compensated_configuration

__all__ = ["CONFIGURATIONS", "FIGURE_LOOPS", "MODELS", "STIFFNESS_CASES", "STIFFNESS_RATIOS",
           "StiffnessCase", "loop_label", "normalized", "seed_loop", "stiffness_case"]

STIFFNESS_RATIOS = {"C1": 0.0, "C2": 1.0, "C3": 2.0}
MODELS = ("paper", "rigid-body")
CONFIGURATIONS = ("plain", "stiffness", "inner", "full")


def seed_loop(configuration: str, formulation: str = "paper", k: float | None = None,
              outer: str = "paper") -> LoopOptions:
    """The options of a loop of the reproduction: the seed's D (and O in ``full``).

    The options are normalised so that one loop has one key: a ratio ``k`` equal to
    the configuration's default is dropped, and ``outer`` is kept for ``full`` only."""
    return normalized(LoopOptions(configuration, formulation, k, outer, inner="seed"))


def normalized(options: LoopOptions) -> LoopOptions:
    """``options`` with a default ``stiffness_comp`` dropped, and ``outer`` and ``inner``
    reset where the configuration has no such decoupler: the key of that loop in a
    Reproduction."""
    if options.stiffness_comp is not None and \
            options.stiffness_comp == dataclasses.replace(options, stiffness_comp=None).k:
        options = dataclasses.replace(options, stiffness_comp=None)
    if not options.configuration.has_outer:
        options = dataclasses.replace(options, outer="paper", outer_damping=0.0)
    if not options.configuration.has_inner:
        options = dataclasses.replace(options, inner="seed")
    return options


def stiffness_case(k: float, formulation: str = "paper") -> LoopOptions:
    """The loop of stiffness-compensation ratio ``k`` with no decoupler: ``plain`` for
    k = 0 (no compensation at all), else ``stiffness`` with ratio k."""
    configuration = compensated_configuration("stiffness", k)
    return seed_loop(configuration, formulation,
                     k=None if configuration is Configuration.PLAIN else k)


@dataclass(frozen=True)
class StiffnessCase:
    """One of the seed's Fig. 10 cases: its name (C1, C2, C3), ratio k and loop."""

    name: str
    k: float
    options: LoopOptions


STIFFNESS_CASES = tuple(StiffnessCase(name, k, stiffness_case(k))
                        for name, k in STIFFNESS_RATIOS.items())
# The configurations of the figures (each with its stability report), in report order.
FIGURE_LOOPS = tuple(seed_loop(c, m) for m in MODELS for c in CONFIGURATIONS) + (
    seed_loop("full", "rigid-body", outer="rigid-body"),)


def loop_label(options: LoopOptions) -> str:
    """A short name for text, e.g. ``inner/paper``, ``full/rigid-body/outer=paper``,
    ``stiffness/paper/k=2`` (``/inner=damped`` for a D that is not the seed's)."""
    options = normalized(options)
    label = f"{options.configuration.value}/{options.formulation.value}"
    if options.configuration.has_outer:
        label += f"/outer={options.outer.value}"
    if options.stiffness_comp is not None:
        label += f"/k={options.stiffness_comp:g}"
    if options.configuration.has_inner and options.inner.value != "seed":
        label += f"/inner={options.inner.value}"
    return label
