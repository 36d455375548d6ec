"""The stability guard: no number from an unstable loop without saying so.

Every result taken from a steady state — a frequency response, a coupling, an
attenuation, a sweep, a turntable scale factor — is meaningful only when the loop that
produced it is stable *in the domain that produced it* (the continuous model, or the
DSP with its discretisation method). :func:`loop_stability` gives that verdict cheaply
(the eigenvalues of the whole interconnection, hidden modes included, the same verdict
as :func:`mesg.stability.stability` and :func:`mesg.digital.stability.digital_stability`),
as a :class:`LoopStability` that results carry beside their numbers.

:func:`require_stable` is the single place where a caller turns an unstable verdict
into :class:`UnstableLoopError` (the command line's exit status
:data:`EXIT_UNSTABLE`), unless the caller asked for the numbers anyway;
:func:`guard_loop` is the whole test a caller that reports steady-state numbers runs
(verdict, then refusal), and :attr:`LoopStability.flag` the mark its numbers carry.

Exit statuses of the command line that concern stability (documented in the README):

* :data:`EXIT_UNSTABLE` = 3 — the loop a result comes from is unstable (results are
  refused unless ``--allow-unstable``; ``mesg stability`` on an unstable loop);
* :data:`EXIT_MARGINAL` = 4 — ``mesg stability`` on a marginally stable loop (e.g. the
  undamped rigid-body outer decoupler), and a design that does not meet its specs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mesg.errors import MesgError

if TYPE_CHECKING:
    from mesg.digital.model import DigitalOptions
    from mesg.loop.config import Loop

EXIT_UNSTABLE = 3
EXIT_MARGINAL = 4

CONTINUOUS = "continuous"
DIGITAL = "digital"


class UnstableLoopError(MesgError, ArithmeticError):
    """A result was asked of a loop that is unstable in the domain that produces it."""


@dataclass(frozen=True)
class LoopStability:
    """The stability of the loop a result came from.

    Attributes
    ----------
    domain : str
        ``"continuous"`` or ``"digital"``.
    verdict : str
        ``"stable"``, ``"marginal"`` or ``"unstable"``.
    growth : float
        The largest real part of a loop pole, rad/s (continuous), or the largest
        |z| (digital); exogenous poles (the paper formulation's case angle) excluded.
    method : str or None
        The DSP's discretisation method (digital only).
    """

    domain: str
    verdict: str
    growth: float
    method: str | None = None

    @property
    def stable(self) -> bool:
        """True for the verdict ``stable``."""
        return self.verdict == "stable"

    @property
    def unstable(self) -> bool:
        """True for the verdict ``unstable``."""
        return self.verdict == "unstable"

    @property
    def flag(self) -> str:
        """`` (UNSTABLE LOOP)`` or `` (MARGINAL LOOP)`` to append to a printed line; empty
        when stable."""
        return "" if self.stable else f" ({self.verdict.upper()} LOOP)"

    def describe(self) -> str:
        """One phrase: which loop, its verdict and, unless stable, how far from it."""
        where = self.domain if self.method is None else f"{self.domain} ({self.method})"
        if self.verdict == "stable":
            return f"{where} loop stable"
        measure = (f"largest |z| = {self.growth:.6f}" if self.domain == DIGITAL
                   else f"largest Re(p) = {self.growth:+.4g} rad/s")
        return f"{where} loop {self.verdict}: {measure}"

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"domain": self.domain, "method": self.method, "verdict": self.verdict,
                ("max_abs_z" if self.domain == DIGITAL else "max_real_rad_s"): self.growth}


def loop_stability(loop: Loop, options: DigitalOptions | None = None,
                   domain: str | None = None) -> LoopStability:
    """The stability verdict of ``loop`` in one domain.

    Parameters
    ----------
    loop : mesg.loop.Loop
    options : mesg.digital.DigitalOptions, optional
        The DSP implementation; given (or ``domain="digital"``), the verdict is the
        digital loop's.
    domain : {"continuous", "digital"}, optional
        Defaults to digital when ``options`` is given, else continuous.

    Returns
    -------
    LoopStability
    """
    if domain is None:
        domain = CONTINUOUS if options is None else DIGITAL
    if domain == CONTINUOUS:
        from mesg.loop.statespace import loop_statespace
        from mesg.stability import classify_poles, rotor_modes, verdict

        poles = classify_poles(loop_statespace(loop), rotor_modes(loop))
        state, max_real = verdict(poles)
        return LoopStability(CONTINUOUS, state, float(max_real))
    if domain != DIGITAL:
        from mesg.errors import ConfigurationError

        raise ConfigurationError(f"domain = {domain!r}: expected continuous or digital")
    from mesg.digital.model import DigitalOptions
    from mesg.digital.stability import digital_poles
    from mesg.stability import verdict

    options = DigitalOptions() if options is None else options
    poles = digital_poles(loop, options)
    state, _ = verdict(poles)
    max_abs_z = max((abs(p.z) for p in poles if not p.exogenous), default=0.0)
    return LoopStability(DIGITAL, state, float(max_abs_z), options.method.value)


def require_stable(status: LoopStability, what: str, allow_unstable: bool = False) -> None:
    """Raise :class:`UnstableLoopError` when ``status`` is unstable and the caller did
    not allow it.

    Parameters
    ----------
    status : LoopStability
    what : str
        The result that was asked for, for the message ("the frequency response").
    allow_unstable : bool
        Return quietly instead (the caller still flags its numbers).
    """
    if status.unstable and not allow_unstable:
        raise UnstableLoopError(
            f"{what}: the {status.describe()}, so it has no steady state and its numbers "
            "would not be what a measurement shows; use --allow-unstable to get them "
            "anyway (flagged)")


def loop_label(loop: Loop) -> str:
    """The loop as messages name it: configuration, formulation, stiffness-compensation
    ratio, and the inner and outer decouplers when the loop has them (the rigid-body
    outer decoupler with its damping ratio: a marginal loop is often marginal there).

    Examples: ``the full loop (rigid-body, stiffness-comp 1, inner damped, outer
    paper)``, ``the plain loop (paper, stiffness-comp 0)``.
    """
    options = loop.options
    parts = [options.formulation.value, f"stiffness-comp {options.k:g}"]
    if options.configuration.has_inner:
        parts.append(f"inner {options.inner.value}")
    if options.configuration.has_outer:
        outer = f"outer {options.outer.value}"
        if options.outer.value == "rigid-body":
            outer += f" zeta {options.outer_damping:g}"
        parts.append(outer)
    return f"the {options.configuration.value} loop ({', '.join(parts)})"


def guard_loop(loop: Loop, options: DigitalOptions | None = None, *, what: str,
               allow_unstable: bool = False) -> LoopStability:
    """The stability test of a result taken from a steady state: the verdict of ``loop``
    in the domain evaluated (the DSP when ``options`` is given, else the continuous
    model), refused when unstable unless allowed.

    Parameters
    ----------
    loop : mesg.loop.Loop
    options : mesg.digital.DigitalOptions, optional
        The DSP implementation the result comes from; None for the continuous model.
    what : str
        The result asked for, for the refusal's message.
    allow_unstable : bool
        Return an unstable verdict instead of raising (the caller flags its numbers with
        :attr:`LoopStability.flag`).

    Returns
    -------
    LoopStability

    Raises
    ------
    UnstableLoopError
        The loop is unstable and ``allow_unstable`` is false.
    """
    status = loop_stability(loop, options)
    require_stable(status, what, allow_unstable)
    return status
