"""Loop configurations, options and signal names (DESIGN §1).

A :class:`Loop` bundles what defines one rebalance loop: the true plant, the nominal
set the designer believes (which designs Gc and builds Kc, D and O), the controller
design and the :class:`LoopOptions`. It is immutable and cheap to rebuild with other
options (:meth:`Loop.with_options`).

Configurations set which compensators are present; the stiffness-compensation ratio
k (0 none, 1 proper, <1 under-, >1 over-compensated) defaults to 0 for ``plain`` and 1
otherwise, and may be overridden except for ``plain``, which by definition has none.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

from mesg.blocks.controller import ControllerDesign, design_controller
from mesg.blocks.decouplers import added_damping
from mesg.choices import (  # noqa: F401 - INPUTS, OUTPUTS re-exported (mesg.loop's names)
    INPUTS,
    OUTPUTS,
    Configuration,
    Formulation,
    InnerDecoupler,
    OuterDecoupler,
)
from mesg.errors import ConfigurationError
from mesg.params.derived import derived
from mesg.params.model import GyroParams

#: The largest stiffness-compensation ratio accepted: 1000 times the proper compensation
#: is far past any physical over-compensation, and larger ratios overflow the loop model.
MAX_STIFFNESS_COMP = 1e3


@dataclass(frozen=True)
class LoopOptions:
    """How the loop is configured.

    Attributes
    ----------
    configuration : Configuration
    formulation : Formulation
        Rotor model of the true plant (rigid-body or paper).
    stiffness_comp : float or None
        Ratio k; None takes the configuration's default (0 plain, 1 otherwise).
    outer : OuterDecoupler
        O(s) of the full loop: the seed's (``paper``, exact for the paper formulation)
        or the one exact for the rigid body.
    outer_damping : float
        Damping ratio given to the rigid-body outer decoupler's nutation poles
        (0 = exact, marginally stable).
    inner : InnerDecoupler
        D(s) of the inner and full loops: the damped decoupler of the robust design
        (``damped``, the default) or the seed's Eq. 7 (``seed``), whose exact
        cancellations (seed Eq. 10, 12) the reproduction uses.
    """

    configuration: Configuration = Configuration.FULL
    formulation: Formulation = Formulation.RIGID_BODY
    stiffness_comp: float | None = None
    outer: OuterDecoupler = OuterDecoupler.PAPER
    outer_damping: float = 0.0
    inner: InnerDecoupler = InnerDecoupler.DAMPED

    def __post_init__(self) -> None:
        object.__setattr__(self, "configuration", _enum(Configuration, self.configuration,
                                                        "loop"))
        object.__setattr__(self, "formulation", _enum(Formulation, self.formulation, "model"))
        object.__setattr__(self, "outer", _enum(OuterDecoupler, self.outer, "outer"))
        object.__setattr__(self, "inner", _enum(InnerDecoupler, self.inner, "inner"))
        k = self.stiffness_comp
        if k is not None:
            if isinstance(k, bool) or not isinstance(k, int | float) or not math.isfinite(k) \
                    or not 0 <= k <= MAX_STIFFNESS_COMP:
                raise ConfigurationError(f"stiffness_comp = {k!r}: expected a ratio from 0 to "
                                         f"{MAX_STIFFNESS_COMP:g} (0 none, 1 proper)")
            if self.configuration is Configuration.PLAIN and k != 0:
                raise ConfigurationError(
                    f"stiffness_comp = {k!r} with loop 'plain': the plain loop has no "
                    "stiffness compensation; use loop 'stiffness' for k != 0")
        d = self.outer_damping
        if isinstance(d, bool) or not isinstance(d, int | float) or not 0.0 <= d < 1.0:
            raise ConfigurationError(f"outer_damping = {d!r}: expected a damping ratio "
                                     "0 <= zeta < 1")

    @property
    def k(self) -> float:
        """The stiffness-compensation ratio in force."""
        if self.stiffness_comp is not None:
            return float(self.stiffness_comp)
        return 0.0 if self.configuration is Configuration.PLAIN else 1.0


def compensated_configuration(configuration: Configuration | str, k: float | None
                              ) -> Configuration:
    """The configuration that a stiffness-compensation ratio ``k`` gives a loop without
    decouplers: ``plain`` for ``stiffness`` with k = 0 (no compensation at all is the
    plain loop, which by definition has none), else ``configuration`` itself. The one
    home of "k = 0 means plain".

    Parameters
    ----------
    configuration : Configuration or str
    k : float or None
        The ratio asked for (None: the configuration's default).

    Returns
    -------
    Configuration
    """
    configuration = _enum(Configuration, configuration, "loop")
    if configuration is Configuration.STIFFNESS and k == 0:
        return Configuration.PLAIN
    return configuration


def _enum(kind: type[enum.StrEnum], value: object, option: str):
    try:
        return kind(value)
    except ValueError:
        allowed = ", ".join(m.value for m in kind)
        raise ConfigurationError(f"{option} = {value!r}: expected one of {allowed}") from None


@dataclass(frozen=True)
class Loop:
    """One rebalance loop: true plant, nominal set, controller and options.

    Build with :meth:`build`, which designs the controller on the nominal set.
    """

    plant: GyroParams
    nominal: GyroParams
    design: ControllerDesign
    options: LoopOptions

    @classmethod
    def build(cls, plant: GyroParams, options: LoopOptions | None = None, *,
              nominal: GyroParams | None = None,
              design: ControllerDesign | None = None) -> Loop:
        """Assemble a loop.

        Parameters
        ----------
        plant : GyroParams
            The true parameters.
        options : LoopOptions, optional
            Defaults to the full loop, rigid-body formulation, proper compensation.
        nominal : GyroParams, optional
            What the designer believes; defaults to ``plant``.
        design : ControllerDesign, optional
            Reuse a design (it must come from ``nominal``); designed when omitted.
        """
        nominal = plant if nominal is None else nominal
        return cls(plant, nominal, design_controller(nominal) if design is None else design,
                   LoopOptions() if options is None else options)

    def with_options(self, **changes) -> Loop:
        """The same loop with some :class:`LoopOptions` fields changed."""
        return replace(self, options=replace(self.options, **changes))

    @property
    def net_stiffness(self) -> tuple[float, float]:
        """k Kv Ka Kc Ks - Kn per axis: the torquer's net spring with compensation, N m/rad.

        Written as k Kn_nom (Kv Ka Ks)/(Kv Ka Ks)_nom - Kn so that proper compensation
        of a matched plant cancels to exactly 0 rather than to a rounding residue of
        order eps Kn, which would swamp the rotor's own C s at low frequency.
        """
        true, nom = self.plant.electronics, self.nominal.electronics
        out = []
        for axis in range(2):
            gain = true.Kv[axis] * true.Ka[axis] * true.Ks[axis]
            gain_nom = nom.Kv[axis] * nom.Ka[axis] * nom.Ks[axis]
            out.append(self.options.k * nom.Kn[axis] * (gain / gain_nom) - true.Kn[axis])
        return tuple(out)

    @property
    def inner_damping(self) -> tuple[float, float]:
        """(c_d, w_h) of the loop's inner decoupler: added damping (N m s/rad) and its
        high-pass corner (rad/s); (0, 0) for the seed's D or a loop without D."""
        if not self.options.configuration.has_inner:
            return 0.0, 0.0
        return added_damping(self.nominal, self.options.inner)

    @property
    def stiffness_gain(self) -> tuple[float, float]:
        """k Kc per axis, Kc from the nominal set (V/V from pos to the amplifier input)."""
        return tuple(self.options.k * kc for kc in derived(self.nominal).Kc)
