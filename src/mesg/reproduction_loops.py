"""The loops of the reproduction, as keys: :class:`~mesg.loop.LoopOptions` with the seed's
decouplers (D of Eq. 7, O of Eq. 9), normalised so that one loop has one key.

:func:`seed_loop` builds them; :func:`stiffness_case` is the one place where a
stiffness-compensation ratio k = 0 means the ``plain`` loop (no compensation at all);
:data:`STIFFNESS_CASES` are the seed's Fig. 10 cases C1, C2, C3 (k = 0, 1, 2);
:data:`FIGURE_LOOPS` the configurations of the figures; :func:`loop_label` a short name
for text (never a key).

:class:`Axis` names the signals that read one measuring axis (:data:`AXES`), in mesg's
convention: axis x is a rate about x, rebalanced by the y torquer and read on
rate_out_y, and the excitation excite_x with its direct pos_x and cross pos_y.
mesg's x-only analyses (the mismatch study, the DSP's decoupling floor, the excitation
limit, the simulated range: :mod:`mesg.mismatch`, :mod:`mesg.digital.analyses`) give
axis y as axis x of :func:`swapped_axes`, the set seen in a frame turned by 90 degrees
about the spin axis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from mesg.claims import CLAIM_AXES
from mesg.errors import ConfigurationError
from mesg.loop import Configuration, LoopOptions
from mesg.loop.config import compensated_configuration
from mesg.params import GyroParams

__all__ = ["AXES", "CONFIGURATIONS", "FIGURE_LOOPS", "MODELS", "STIFFNESS_CASES",
           "STIFFNESS_RATIOS", "Axis", "StiffnessCase", "loop_label", "normalized",
           "seed_loop", "stiffness_case", "swapped_axes"]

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


@dataclass(frozen=True)
class Axis:
    """One measuring axis, ``"x"`` or ``"y"``, and the signals that read it.

    A rate about x makes a gyroscopic torque about y, which the y torquer rebalances:
    axis x's rate response is rate_x -> rate_out_y (drive_y before O), its cross-axis
    output rate_out_x; its excitation is excite_x, read directly on pos_x and across on
    pos_y (DESIGN §1, :mod:`mesg.noise.merit`). ``index`` is the axis's own tilt
    channel (its Je, C, lambda, Ks, Kn, Kc), ``torquer`` the channel whose Kv and Ka
    rebalance its rate.
    """

    name: str

    def __post_init__(self) -> None:
        if self.name not in AXES:
            raise ConfigurationError(f"axis {self.name!r}: expected one of {', '.join(AXES)}")

    @property
    def other(self) -> str:
        """The other axis's name."""
        return AXES[1 - self.index]

    @property
    def index(self) -> int:
        """0 for x, 1 for y: the axis's own entry of a per-axis pair."""
        return AXES.index(self.name)

    @property
    def torquer(self) -> int:
        """The entry of the torquer that rebalances a rate about this axis (the other)."""
        return 1 - self.index

    @property
    def rate(self) -> str:
        """The rate input about this axis."""
        return f"rate_{self.name}"

    @property
    def sensing(self) -> str:
        """The rate output that reads this axis's rate (the other axis's)."""
        return f"rate_out_{self.other}"

    @property
    def cross(self) -> str:
        """The rate output that should not see this axis's rate (its own)."""
        return f"rate_out_{self.name}"

    @property
    def drive(self) -> str:
        """The drive that rebalances this axis's rate (the other axis's)."""
        return f"drive_{self.other}"

    @property
    def excite(self) -> str:
        """The excitation of this axis."""
        return f"excite_{self.name}"

    @property
    def pos(self) -> str:
        """The position this axis's excitation moves directly."""
        return f"pos_{self.name}"

    @property
    def pos_cross(self) -> str:
        """The position this axis's excitation should not move (the other's)."""
        return f"pos_{self.other}"

    def text(self) -> str:
        """A phrase for descriptions, e.g. "axis x (rate_x -> rate_out_y)"."""
        return f"axis {self.name} ({self.rate} -> {self.sensing})"


AXES = CLAIM_AXES  # ("x", "y"), the claims' id suffixes
AXIS = {name: Axis(name) for name in AXES}


def swapped_axes(params: GyroParams) -> GyroParams:
    """``params`` seen in a frame turned by 90 degrees about the spin axis (x' = y,
    y' = -x): every per-axis pair swapped, H unchanged, so that axis x of the result is
    axis y of ``params``.

    The rotor (M(s) = [[a_x, b_x], [-b_y, a_y]], N(s)) and the loop (diagonal gains,
    D and O built from M) map onto themselves under the turn with the pairs swapped,
    so every magnitude of axis y here is that of axis x there (``tests`` check it).

    Raises
    ------
    ConfigurationError
        A skewed pick-off (``pickoff_skew_rad``): it skews y's pick-off only, and the
        turned set would need x's skewed.
    """
    r, e = params.rotor, params.electronics
    if e.pickoff_skew_rad != 0.0:
        raise ConfigurationError(
            f"pickoff_skew_rad = {e.pickoff_skew_rad:g}: a skewed pick-off has no "
            "axes-swapped equivalent (mesg skews the y pick-off only)")

    def swap(pair: tuple[float, float]) -> tuple[float, float]:
        return pair[1], pair[0]

    rotor = dataclasses.replace(r, Je=swap(r.Je), C=swap(r.C), lam=swap(r.lam))
    electronics = dataclasses.replace(e, Kv=swap(e.Kv), Ka=swap(e.Ka), Ks=swap(e.Ks),
                                      Kn=swap(e.Kn))
    return dataclasses.replace(params, rotor=rotor, electronics=electronics,
                               source=f"{params.source}, axes swapped (x' = y, y' = -x)")
