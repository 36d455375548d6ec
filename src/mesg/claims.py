"""One number of the seed beside ours, with the stability of the loop it came from.

A :class:`Claim` taken from a steady state (a frequency response, a coupling, an
attenuation, a simulated range) carries the :class:`~mesg.guard.LoopStability` of every
loop it came from, in the domain that produced it (the continuous model, or the DSP with
its discretisation method). Formulation-only claims (H, lambda, Kc, the nutation
frequency, the open-loop poles) carry none. A claim from an unstable loop keeps its value
but is never evidence: :func:`make_claim` replaces its note by :data:`NOT_EVIDENCE` and
the verdict, so that no conclusion drawn from it is stated.

The reproduction's claims are a :class:`ClaimRegistry`: an ordered list of small
functions, each registered with :meth:`ClaimRegistry.register` and returning one
:class:`Claim` (or a family of them) from the results; the registry's order is the
table's order. Adding a claim is one decorated function in the module whose results it
reads (:mod:`mesg.reproduction`, :mod:`mesg.reproduction_digital`,
:mod:`mesg.reproduction_design`)::

    @CLAIMS.register
    def nutation(rep) -> Claim:
        return make_claim("nutation_hz", ...)

:data:`FLOOR_DB` is the one home of the floating-point floor: a figure in dB beyond it
is rounding noise of an exact zero (an exact decoupling), :func:`at_floor`.

A claim that is a property of one measuring axis is one claim on an isotropic set (both
axes have it; it keeps its seed id, computed on axis x) and one per axis on an
anisotropic set, ids ending ``_x`` and ``_y`` (:func:`axis_ids`); which claims those are,
and why, is in :mod:`mesg.reproduction`'s docstring.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from mesg.errors import ConfigurationError
from mesg.guard import LoopStability

NOT_EVIDENCE = "unstable loop — not evidence"
CLAIM_AXES = ("x", "y")
FLOOR_DB = 250.0  # |x| beyond this many dB: the floating-point floor of an exact zero


def at_floor(value_db: float) -> bool:
    """``value_db`` is the floating-point floor (|value| >= :data:`FLOOR_DB`): an exact
    zero (coupling) or an exact decoupling (attenuation) up to rounding."""
    return abs(value_db) >= FLOOR_DB


@dataclass(frozen=True)
class Claim:
    """One number of the seed beside ours.

    Attributes
    ----------
    id : str
    description : str
    seed_value : float or None
        What the seed states (None where it states no number).
    value : float
        What mesg computes (nan where nothing could be computed, e.g. the simulated
        range of an unstable loop).
    unit : str
    where : str
        Section, table, figure or equation of the seed.
    model : str
        "paper", "rigid-body" or "both" (holds in either formulation).
    note : str
        Why the two differ where they do, in one line.
    stability : tuple of LoopStability
        The loops the value came from; empty for a formulation-only claim.
    """

    id: str
    description: str
    seed_value: float | None
    value: float
    unit: str
    where: str
    model: str
    note: str
    stability: tuple[LoopStability, ...] = ()

    @property
    def verdict(self) -> str:
        """"none" (formulation only), else the worst of its loops: "unstable",
        "marginal" or "stable"."""
        if not self.stability:
            return "none"
        for worst in ("unstable", "marginal"):
            if any(s.verdict == worst for s in self.stability):
                return worst
        return "stable"

    @property
    def evidence(self) -> bool:
        """False when a loop it came from is unstable."""
        return self.verdict != "unstable"

    def stability_text(self) -> str:
        """For tables: "—", "unstable loop — not evidence", or the verdict and the
        domains, e.g. "stable (continuous, digital (tustin))"."""
        if not self.stability:
            return "—"
        if not self.evidence:
            return NOT_EVIDENCE
        domains = list(dict.fromkeys(
            s.domain if s.method is None else f"{s.domain} ({s.method})"
            for s in self.stability))
        return f"{self.verdict} ({', '.join(domains)})"

    @property
    def floor_bound_db(self) -> float | None:
        """For a figure in dB at the floating-point floor (:func:`at_floor`: an exact
        zero or decoupling), the bound it is known by, ``-FLOOR_DB`` (the value is at or
        below it) or ``+FLOOR_DB`` (at or above); None for any other claim: its value
        is a measurement, not rounding noise."""
        if self.unit != "dB" or not at_floor(self.value):
            return None
        return math.copysign(FLOOR_DB, self.value)

    def to_dict(self) -> dict:
        """JSON-ready form (non-finite numbers are left to the writer). ``at_floor`` says
        whether ``value`` is the rounding noise of an exact zero; then ``floor_bound_db``
        is the bound to read instead (as the tables print it: ≤ −250 / ≥ 250)."""
        bound = self.floor_bound_db
        return {"id": self.id, "description": self.description,
                "seed_value": self.seed_value, "value": self.value, "unit": self.unit,
                "at_floor": bound is not None, "floor_bound_db": bound,
                "where": self.where, "model": self.model, "note": self.note,
                "verdict": self.verdict, "evidence": self.evidence,
                "stability": [s.to_dict() for s in self.stability]}


def make_claim(claim_id: str, description: str, seed_value: float | None, value: float,
               unit: str, where: str, model: str, note: str,
               stability: Iterable[LoopStability] = ()) -> Claim:
    """A :class:`Claim`; when a loop in ``stability`` is unstable, its note becomes
    :data:`NOT_EVIDENCE` with the verdicts (the value is kept, ``note`` dropped)."""
    stability = tuple(stability)
    unstable = [s for s in stability if s.unstable]
    if unstable:
        note = (f"{NOT_EVIDENCE} (value kept, no conclusion drawn): "
                + "; ".join(s.describe() for s in unstable))
    return Claim(claim_id, description, seed_value, float(value), unit, where, model,
                 note, stability)


def axis_ids(claim_id: str, isotropic: bool) -> dict[str, str]:
    """The ids of a per-axis claim, by axis.

    Parameters
    ----------
    claim_id : str
        The claim's id on an isotropic set (the seed's, e.g. ``range_dps``).
    isotropic : bool
        Whether the parameter set is isotropic (:attr:`mesg.params.GyroParams.isotropic`).

    Returns
    -------
    dict
        ``{"x": claim_id}`` for an isotropic set (one claim holds for both axes), else
        ``{"x": claim_id + "_x", "y": claim_id + "_y"}``.
    """
    if isotropic:
        return {"x": claim_id}
    return {axis: f"{claim_id}_{axis}" for axis in CLAIM_AXES}


ClaimFunction = Callable[[Any], "Claim | Iterable[Claim]"]


class ClaimRegistry:
    """An ordered list of claim functions (and of other registries, included whole).

    Each function takes the results (a :class:`~mesg.reproduction.Reproduction` whose
    ``claims`` are not yet filled) and returns a :class:`Claim` or an iterable of them.
    :meth:`evaluate` calls them in registration order, which is the claims table's
    order, and refuses duplicate ids.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._entries: list[ClaimFunction | ClaimRegistry] = []

    def register(self, function: ClaimFunction) -> ClaimFunction:
        """Decorator: append ``function`` to the registry (returned unchanged)."""
        self._entries.append(function)
        return function

    def include(self, other: ClaimRegistry) -> ClaimRegistry:
        """Append every claim of ``other`` here, in its order (evaluated lazily, so
        functions registered on ``other`` later are included too)."""
        if other is self:
            raise ConfigurationError(f"claim registry {self.name!r} cannot include itself")
        self._entries.append(other)
        return other

    def functions(self) -> tuple[ClaimFunction, ...]:
        """Every claim function, included registries flattened, in table order."""
        out: list[ClaimFunction] = []
        for entry in self._entries:
            out += entry.functions() if isinstance(entry, ClaimRegistry) else [entry]
        return tuple(out)

    def evaluate(self, results: Any) -> tuple[Claim, ...]:
        """The claims of ``results``, in table order."""
        claims: list[Claim] = []
        for function in self.functions():
            out = function(results)
            claims += [out] if isinstance(out, Claim) else list(out)
        seen: set[str] = set()
        for claim in claims:
            if claim.id in seen:  # a programming error, not a user's
                raise ConfigurationError(f"claim registry {self.name!r}: duplicate claim id "
                                   f"{claim.id!r}")
            seen.add(claim.id)
        return tuple(claims)
