"""One number of the seed beside ours, with the stability of the loop it came from.

A :class:`Claim` taken from a steady state (a frequency response, a coupling, an
attenuation, a simulated range) carries the :class:`~mesg.guard.LoopStability` of every
loop it came from, in the domain that produced it (the continuous model, or the DSP with
its discretisation method). Formulation-only claims (H, lambda, Kc, the nutation
frequency, the open-loop poles) carry none. A claim from an unstable loop keeps its value
but is never evidence: :func:`make_claim` replaces its note by :data:`NOT_EVIDENCE` and
the verdict, so that no conclusion drawn from it is stated.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from mesg.guard import LoopStability

NOT_EVIDENCE = "unstable loop — not evidence"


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

    def to_dict(self) -> dict:
        """JSON-ready form (non-finite numbers are left to the writer)."""
        return {"id": self.id, "description": self.description,
                "seed_value": self.seed_value, "value": self.value, "unit": self.unit,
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
