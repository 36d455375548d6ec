"""Retune the loop on an identified set and show on the virtual bench what it changed.

Retuning is rebuilding everything the DSP takes from the nominal set — Gc's design, Kc,
D and O — from the identified set instead (:meth:`mesg.loop.Loop.build` with it as the
nominal). On the virtual bench the true plant is known, so each design is measured the
way the seed measures it:

* **position coupling**: the inner-verify sweep, excite_x -> pos_y over excite_x ->
  pos_x, dB; the **position attenuation** of D (seed Figs. 6, 12): excite_x -> pos_y of
  the stiffness loop (no D, the same Kc) over that of the inner loop;
* **outer residual**: the outer-verify sweep (seed Fig. 7), excite_x -> rate_out_x over
  excite_x -> rate_out_y, dB: the x output of an x excitation, which O removes (the
  seed's Fig. 8 attenuation, drive_y over rate_out_y, is unchanged by O).

Three designs are measured on the same plant and sweep: *before* (the nominal set the
loop ran with), *after* (the identified set) and *exact* (the true plant itself, the
best any identification can reach). Each loop's stability in the DSP comes first (the
stability guard, :func:`mesg.guard.loop_stability`): the couplings of a loop that is not
stable are not measured (NaN), and say so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import PRESETS, preset_loop, run_preset
from mesg.blocks.controller import design_controller
from mesg.digital.model import DigitalOptions
from mesg.guard import LoopStability, loop_stability
from mesg.loop.config import Loop, LoopOptions
from mesg.params.model import GyroParams

#: The three designs, in the order they are reported.
DESIGNS = ("before", "after", "exact")


@dataclass(frozen=True)
class DesignOnBench:
    """One design measured on the virtual bench.

    Attributes
    ----------
    label : str
        "before", "after" or "exact".
    nominal : GyroParams
        The set the DSP was built from.
    stability : dict of str to LoopStability
        Per test (inner-verify, outer-verify, stiffness), the DSP loop's verdict.
    position_coupling_db, outer_residual_db, position_attenuation_db : ndarray
        (the attenuation as the seed defines it: excite_x -> pos_y without D over with D)
        Per sweep frequency (NaN where the loop was not stable or the rotor was lost).
    """

    label: str
    nominal: GyroParams
    stability: dict
    position_coupling_db: np.ndarray
    outer_residual_db: np.ndarray
    position_attenuation_db: np.ndarray

    @property
    def stable(self) -> bool:
        """Every loop measured is stable."""
        return all(s.stable for s in self.stability.values())


@dataclass(frozen=True)
class RetuneResult:
    """Before, after and exact designs on one plant and one sweep."""

    frequency_hz: np.ndarray
    designs: tuple[DesignOnBench, ...]

    def design(self, label: str) -> DesignOnBench:
        """The design called ``label`` (:data:`DESIGNS`)."""
        return next(d for d in self.designs if d.label == label)

    def worst_gap_db(self, label: str, quantity: str = "position_coupling_db") -> float:
        """The largest |difference| of ``label``'s ``quantity`` from the exact design's,
        dB (NaN when either was not measured at some point)."""
        gap = getattr(self.design(label), quantity) - getattr(self.design("exact"), quantity)
        return float(np.max(np.abs(gap)))


def _ratio_db(sweep, numerator: str, denominator: str) -> np.ndarray:
    frf = sweep.frf
    with np.errstate(divide="ignore", invalid="ignore"):
        return 20 * np.log10(np.abs(frf.path("excite_x", numerator)
                                    / frf.path("excite_x", denominator)))


def _measure(plant: GyroParams, nominal: GyroParams, label: str, options: LoopOptions,
             settings: SweepSettings, digital: DigitalOptions,
             rng: np.random.Generator | None) -> DesignOnBench:
    """Sweep one design's inner-verify, outer-verify and stiffness loops (the last with
    the inner-verify outputs, for the attenuation of D)."""
    from mesg.bench.analyzer import swept_sine
    from mesg.bench.procedures import PRESET_SETTLE_MIN_S

    loop = Loop.build(plant, options, nominal=nominal, design=design_controller(nominal))
    n = settings.frequencies().size
    nothing = np.full(n, np.nan)
    stability: dict[str, LoopStability] = {}
    results = {}
    for test in ("inner-verify", "outer-verify", "stiffness"):
        measured = preset_loop(loop, PRESETS[test], 1.0 if test == "stiffness" else None)
        status = loop_stability(measured, digital)
        stability[test] = status
        if status.unstable:
            results[test] = None
            continue
        if test == "stiffness":  # the coupling without D: the inner-verify channels
            from dataclasses import replace

            results[test] = swept_sine(measured, "excite_x", ("pos_y", "pos_x"),
                                       replace(settings, settle_min_s=max(
                                           settings.settle_min_s, PRESET_SETTLE_MIN_S)),
                                       options=digital, rng=rng)
        else:
            results[test] = run_preset(loop, test, settings, options=digital, rng=rng)[1]
    inner, outer, stiff = (results[t] for t in ("inner-verify", "outer-verify", "stiffness"))
    coupling = _ratio_db(inner, "pos_y", "pos_x") if inner is not None else nothing
    residual = _ratio_db(outer, "rate_out_x", "rate_out_y") if outer is not None else nothing
    attenuation = nothing
    if inner is not None and stiff is not None:  # the seed's: excite_x -> pos_y without D
        with np.errstate(divide="ignore", invalid="ignore"):  # over with D
            attenuation = 20 * np.log10(np.abs(stiff.frf.path("excite_x", "pos_y")
                                               / inner.frf.path("excite_x", "pos_y")))
    return DesignOnBench(label, nominal, stability, coupling, residual, attenuation)


def retune_on_bench(plant: GyroParams, before: GyroParams, after: GyroParams, *,
                    options: LoopOptions | None = None,
                    settings: SweepSettings | None = None,
                    digital: DigitalOptions | None = None,
                    rng: np.random.Generator | None = None) -> RetuneResult:
    """Measure the loop built from ``before``, from ``after`` and from ``plant`` itself
    on the virtual bench whose rotor is ``plant``.

    Parameters
    ----------
    plant : GyroParams
        The bench's true rotor and electronics.
    before, after : GyroParams
        The nominal set the loop ran with, and the identified set.
    options : LoopOptions, optional
        Formulation and decouplers (the configuration is each test's).
    settings : SweepSettings, optional
        The analyzer's sweep (default 1-1000 Hz, 101 points).
    digital : DigitalOptions, optional
        The DSP's implementation and noise (noise needs ``rng``).
    rng : numpy.random.Generator, optional

    Returns
    -------
    RetuneResult
    """
    options = options or LoopOptions()
    settings = settings or SweepSettings()
    digital = digital or DigitalOptions()
    designs = tuple(_measure(plant, nominal, label, options, settings, digital, rng)
                    for label, nominal in zip(DESIGNS, (before, after, plant), strict=True))
    return RetuneResult(settings.frequencies(), designs)
