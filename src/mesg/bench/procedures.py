"""The seed's bench procedures as named presets, a turntable and a vibration table.

Swept-sine presets (seed §2.4 and §3, Figs. 5, 7, 10–12), each a loop configuration,
a source and the channels measured:

==============  ===============  =========  ===================================
preset          configuration    source     channel 2
==============  ===============  =========  ===================================
inner-verify    inner            excite_x   pos_y (coupling), pos_x
outer-verify    full             excite_x   drive_y, rate_out_y (and x)
closed-loop     stiffness (k)    excite_x   pos_x
stiffness       stiffness (k)    excite_x   drive_x, pos_x -> suspension stiffness
==============  ===============  =========  ===================================

The presets add a minimum settle time of 0.2 s to the analyzer's 5 cycles: above
about 25 Hz five cycles are shorter than the loop's slowest time constant (80 ms, the
lag) and the previous point's transient would bias the small coupling paths.

The suspension stiffness is computed from the two measured channels as the seed's
stiffness test does: Ka Gc = drive / (pos - excite) (the error signal is pos - excite),
so S = |Ks Kv drive/(pos - excite) - (1 - k) Kn| (DESIGN §2).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from mesg.bench.analyzer import SweepResult, SweepSettings, swept_sine
from mesg.blocks.controller import suspension_stiffness
from mesg.choices import PRESET_CONFIGURATIONS
from mesg.digital.inputs import Sine, SmoothStep, tone
from mesg.digital.model import DigitalOptions
from mesg.digital.simulate import simulate
from mesg.errors import ConfigurationError
from mesg.guard import LoopStability, loop_stability
from mesg.loop import Loop, LoopOptions

PRESET_SETTLE_MIN_S = 0.2


@dataclass(frozen=True)
class Preset:
    """A named swept-sine procedure."""

    name: str
    configuration: str
    source: str
    outputs: tuple[str, ...]
    description: str


PRESETS = {
    "inner-verify": Preset("inner-verify", PRESET_CONFIGURATIONS["inner-verify"], "excite_x",
                           ("pos_y", "pos_x"),
                           "seed Figs. 5, 12: position coupling with D(s)"),
    "outer-verify": Preset("outer-verify", PRESET_CONFIGURATIONS["outer-verify"], "excite_x",
                           ("drive_y", "rate_out_y", "drive_x", "rate_out_x"),
                           "seed Figs. 7, 8: drive and rate output with O(s)"),
    "closed-loop": Preset("closed-loop", PRESET_CONFIGURATIONS["closed-loop"], "excite_x",
                          ("pos_x",),
                          "seed Fig. 10: closed loop for a stiffness-compensation ratio"),
    "stiffness": Preset("stiffness", PRESET_CONFIGURATIONS["stiffness"], "excite_x",
                        ("drive_x", "pos_x"),
                        "seed Fig. 11: suspension stiffness"),
}


def preset_loop(loop: Loop, preset: Preset, stiffness_comp: float | None = None) -> Loop:
    """``loop`` (plant, nominal, design, formulation) in the preset's configuration."""
    configuration = preset.configuration
    if stiffness_comp == 0 and configuration == "stiffness":
        configuration = "plain"
        stiffness_comp = None
    return replace(loop, options=LoopOptions(configuration, loop.options.formulation,
                                             stiffness_comp, loop.options.outer,
                                             loop.options.outer_damping, loop.options.inner))


def run_preset(loop: Loop, name: str, settings: SweepSettings | None = None, *,
               stiffness_comp: float | None = None, options: DigitalOptions | None = None,
               rng: np.random.Generator | None = None,
               progress: Callable[[int, int], None] | None = None
               ) -> tuple[Loop, SweepResult]:
    """Run a preset; returns the loop it measured and the sweep (whose ``stability`` is
    that of the measured loop's DSP, unstable or not: the caller decides what to refuse)."""
    try:
        preset = PRESETS[name]
    except KeyError:
        raise ConfigurationError(f"test {name!r}: expected one of {', '.join(PRESETS)}") \
            from None
    measured = preset_loop(loop, preset, stiffness_comp)
    settings = settings or SweepSettings()
    if settings.settle_min_s < PRESET_SETTLE_MIN_S:
        settings = replace(settings, settle_min_s=PRESET_SETTLE_MIN_S)
    result = swept_sine(measured, preset.source, preset.outputs, settings, options=options,
                        rng=rng, progress=progress)
    return measured, result


def suspension_stiffness_from_sweep(loop: Loop, result: SweepResult) -> np.ndarray:
    """S(f) = |Ks Kv drive/(pos - excite) - (1 - k) Kn| from a ``stiffness`` sweep."""
    e = loop.plant.electronics
    drive = result.frf.path("excite_x", "drive_x")
    pos = result.frf.path("excite_x", "pos_x")
    ka_gc = drive / (pos - 1.0)
    return suspension_stiffness(e.Ks[0] * e.Kv[0] * ka_gc, e.Kn[0], loop.options.k)


@dataclass(frozen=True)
class TurntableResult:
    """Constant-rate tests about x (sensed on y).

    Attributes
    ----------
    rates_dps : ndarray
    outputs_v : ndarray
        Steady drive_y at each rate.
    scale_factor_mv_per_dps : float
        Least-squares slope.
    nonlinearity_pct_fs : float
        Largest residual from the straight line, % of the full-scale output.
    asymmetry_pct : float
        Difference of the positive- and negative-rate slopes over their mean, %.
    range_dps : float
        Largest rate rebalanced without DAC saturation
        (:func:`mesg.digital.analyses.measuring_range_dps`).
    saturated : ndarray of bool
        Whether the DAC saturated at each rate.
    contact : ndarray of bool
        Whether the rotor's rim touched the electrodes at each rate (radius |theta| >=
        gap; all False without ``[rotor] gap_m`` and ``radius_m``). Like saturated rates,
        those are left out of the fit.
    stability : LoopStability or None
        The stability of the DSP loop run (:func:`mesg.guard.loop_stability`).
    """

    rates_dps: np.ndarray
    outputs_v: np.ndarray
    scale_factor_mv_per_dps: float
    nonlinearity_pct_fs: float
    asymmetry_pct: float
    range_dps: float
    saturated: np.ndarray
    contact: np.ndarray
    stability: LoopStability | None = None


def turntable(loop: Loop, rates_dps: np.ndarray, *, options: DigitalOptions | None = None,
              rise_s: float = 0.5, hold_s: float = 0.3,
              rng: np.random.Generator | None = None) -> TurntableResult:
    """Constant rates about x, each reached smoothly and held; the steady drive_y is the
    mean over the last half of the hold."""
    from mesg.digital.analyses import measuring_range_dps

    status = loop_stability(loop, options or DigitalOptions())
    rates = np.asarray(rates_dps, dtype=float)
    if rates.size < 3 or not np.all(np.isfinite(rates)):
        raise ConfigurationError("turntable: give at least 3 finite rates")
    outputs, saturated, contact = [], [], []
    for rate in rates:
        run = simulate(loop, rise_s + hold_s, {"rate_x": SmoothStep(math.radians(rate), rise_s)},
                       options=options, rng=rng)
        tail = run.time_s >= rise_s + hold_s / 2
        outputs.append(float(np.mean(run.signals["drive_y"][tail])))
        saturated.append(run.any_saturated or run.lost_at_s is not None)
        contact.append(run.contact)
    outputs = np.array(outputs)
    ok = ~np.array(saturated) & ~np.array(contact)
    if ok.sum() < 3:
        raise ConfigurationError("turntable: fewer than 3 rates without DAC saturation or "
                                 "rotor contact")
    slope, offset = np.polyfit(rates[ok], outputs[ok], 1)
    residual = outputs[ok] - (slope * rates[ok] + offset)
    full_scale = np.max(np.abs(outputs[ok]))
    pos, neg = ok & (rates > 0), ok & (rates < 0)
    asymmetry = math.nan
    if pos.sum() >= 1 and neg.sum() >= 1:
        s_pos = np.mean(outputs[pos] / rates[pos])
        s_neg = np.mean(outputs[neg] / rates[neg])
        asymmetry = 100.0 * (s_pos - s_neg) / (0.5 * (s_pos + s_neg))
    return TurntableResult(rates, outputs, 1e3 * slope,
                           100.0 * float(np.max(np.abs(residual))) / full_scale,
                           float(asymmetry), measuring_range_dps(loop, options, rng=rng),
                           np.array(saturated), contact=np.array(contact), stability=status)


@dataclass(frozen=True)
class VibrationTableResult:
    """Sinusoidal rate about x with installation misalignment.

    Attributes
    ----------
    frequency_hz : ndarray
    amplitude_dps : float
    coupling_db : ndarray
        Measured cross-axis coupling |rate_out_x| / |rate_out_y| with the misalignment.
    loop_coupling_db : ndarray
        The loop's own coupling: same measurement without misalignment and without
        noise.
    misalignment_db : float
        The table's coupling, 20 log10 of the cross-rate fraction (seed §2.3: about -80).
    noise_db : ndarray
        The pick-off noise read as a coupling: the noise-only cross output at f over the
        sensing output, same window (-inf without noise). It falls as the amplitude
        rises.
    visible : ndarray of bool
        The loop's coupling is at least 6 dB above both the misalignment and the noise
        floors, and the DAC did not saturate: a change of the decoupling can be seen on
        this table at this amplitude (and the rotor did not touch the electrodes).
    saturated : ndarray of bool
    contact : ndarray of bool
        The rotor's rim touched the electrodes during the misaligned run at that
        frequency (radius |theta| >= gap; all False without ``[rotor] gap_m`` and
        ``radius_m``).
    stability : LoopStability or None
        The stability of the DSP loop run (:func:`mesg.guard.loop_stability`).
    """

    frequency_hz: np.ndarray
    amplitude_dps: float
    coupling_db: np.ndarray
    loop_coupling_db: np.ndarray
    misalignment_db: float
    noise_db: np.ndarray
    visible: np.ndarray
    saturated: np.ndarray
    contact: np.ndarray
    stability: LoopStability | None = None


def vibration_table(loop: Loop, frequency_hz: np.ndarray, amplitude_dps: float, *,
                    misalignment_db: float = -80.0, options: DigitalOptions | None = None,
                    rng: np.random.Generator | None = None, cycles: float = 10.0,
                    settle_s: float = 0.3) -> VibrationTableResult:
    """An angular vibration table driving rate_x = A sin(2 pi f t), mounted with a
    misalignment that adds a fraction 10^(misalignment_db/20) of it about y.

    The misaligned table's cross rate enters the same loop input a real cross rate
    would; the coupling read on the outputs is then the loop's own plus the table's.
    """
    if not (math.isfinite(amplitude_dps) and amplitude_dps > 0):
        raise ConfigurationError(f"amplitude {amplitude_dps!r} deg/s: expected > 0")
    if not (math.isfinite(cycles) and cycles >= 1):
        raise ConfigurationError(f"cycles = {cycles!r}: expected at least 1 integration cycle")
    if not math.isfinite(misalignment_db):
        raise ConfigurationError(f"misalignment {misalignment_db!r} dB: expected a finite "
                                 "value (e.g. -80; -300 for practically none)")
    status = loop_stability(loop, options or DigitalOptions())
    epsilon = 10 ** (misalignment_db / 20)
    amplitude = math.radians(amplitude_dps)
    f = np.asarray(frequency_hz, dtype=float)
    noisy = options is not None and options.noise_v_per_rthz > 0
    measured, own, saturated, noise, contact = [], [], [], [], []
    for f_hz in f:
        duration = settle_s + cycles / f_hz
        values = []
        sensing = math.nan
        for index, cross in enumerate((epsilon, 0.0)):
            stimuli = {"rate_x": Sine(amplitude, f_hz)}
            if cross:
                stimuli["rate_y"] = Sine(cross * amplitude, f_hz)
            # The loop's own coupling is read without noise; the table's with it.
            run_options = options if index == 0 or not noisy else \
                replace(options, noise_v_per_rthz=0.0)
            run = simulate(loop, duration, stimuli, options=run_options, rng=rng)
            tail = run.time_s >= settle_s
            t = run.time_s[tail]
            x = tone(t, run.signals["rate_out_x"][tail], f_hz, periods=int(cycles))
            y = tone(t, run.signals["rate_out_y"][tail], f_hz, periods=int(cycles))
            values.append(20 * math.log10(abs(x) / abs(y)))
            sensing = abs(y)
            if index == 0:
                saturated.append(run.any_saturated or run.lost_at_s is not None)
                contact.append(run.contact)
        if noisy:
            quiet = simulate(loop, duration, {}, options=options, rng=rng)
            tail = quiet.time_s >= settle_s
            x = tone(quiet.time_s[tail], quiet.signals["rate_out_x"][tail], f_hz,
                     periods=int(cycles))
            noise.append(20 * math.log10(abs(x) / sensing))
        else:
            noise.append(-math.inf)
        measured.append(values[0])
        own.append(values[1])
    own, noise, saturated = np.array(own), np.array(noise), np.array(saturated)
    contact = np.array(contact, dtype=bool)
    visible = (own >= np.maximum(misalignment_db, noise) + 6.0) & ~saturated & ~contact
    return VibrationTableResult(f, amplitude_dps, np.array(measured), own, misalignment_db,
                                noise, visible, saturated, contact=contact, stability=status)
