"""Each noise source's spectrum through the exact loop, continuous and digital.

A source (:func:`resolve_sources`) is one or more generated channels, each a sum of
power laws (:class:`mesg.noise.generate.PowerLaw`), mapped by a 2 x channels gain onto
the x/y inputs of its noise point (:mod:`mesg.noise.inputs`). With the loop's exact
response H(f) from the point to the outputs (rate_out and pos, both axes), the output's
one-sided PSD from one source is

    S_y(f) = sum_c |H(f) g_c|^2 S_c(f)

(channels independent; a channel that feeds both axes, like the spin jitter, adds
coherently through its gain column g_c). In the **continuous** domain H is the
description's exact response at s = j 2 pi f and S_c the power law's definition
h f^-alpha; in the **digital** domain H is the Lur'e loop's z-domain response
(:func:`mesg.digital.frf.frequency_response_z`) from the input *sequence* — the analog
points held first-order, entering at k and k + 1 — and S_c the exact PSD of the sequence
the generator produces (:func:`mesg.noise.generate.sequence_psd`), so that a simulated
run's spectrum converges to it. The quantisers count as white sequences of variance
step^2 / 12 (the additive model; the runs quantise for real, and the comparison of the
two is a test).

The rate-equivalent noise divides the rate output by the loop's scale factor at
:data:`SCALE_REF_HZ` — |rate_y -> rate_out_x| for the x output, |rate_x -> rate_out_y|
for the y output (the gyroscopic torque of a rate about one axis is rebalanced on the
other) — in the same domain.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import W_COLUMNS, DigitalOptions
from mesg.guard import CONTINUOUS, DIGITAL, LoopStability, loop_stability
from mesg.loop.config import Loop
from mesg.loop.description import pair
from mesg.noise.generate import PowerLaw, definition_psd, sequence_psd
from mesg.noise.inputs import digital_columns, noise_description, noise_system, point
from mesg.noise.sources import SOURCES, NoiseModel

#: Frequency of the scale factor that turns the rate output into a rate, Hz (the seed's
#: measurement frequency; the rigid-body loop's scale factor is flat to well below it).
SCALE_REF_HZ = 1.0
#: The outputs of a propagation: the rate outputs, the rotor's position Ks theta (its
#: tilt), what the ADC reads (the position plus the pick-off noise) and what the DAC
#: writes (the command plus the DAC's noise).
OUTPUTS = pair("rate_out") + pair("pos") + pair("adc") + pair("dac")
#: Fluctuations faster than this count for the dither check of the quantisers, Hz.
DITHER_BAND_HZ = 1.0
RAD_S_TO_DPH = math.degrees(1.0) * 3600.0
#: The rate-output channel (index into the rate columns, 0 = rate_out_x) that reads the
#: case rate about each axis: the gyroscopic torque of a rate about x is rebalanced on y,
#: so "axis x" of a report or datasheet is rate_out_y.
SENSING = {"x": 1, "y": 0}


@dataclass(frozen=True)
class Source:
    """One random source resolved for a loop.

    Attributes
    ----------
    name : str
        A name of :data:`mesg.noise.sources.SOURCES`.
    point : str
        The noise point it enters at.
    channels : tuple of tuple of PowerLaw
        Each generated channel's laws (summed).
    gain : ndarray, shape (2, n_channels)
        From the channels to the point's x and y inputs.
    quantiser : bool
        True for the ADC/DAC quantisation: white in the analysis, a real quantiser in a
        run (nothing is generated for it).
    """

    name: str
    point: str
    channels: tuple[tuple[PowerLaw, ...], ...]
    gain: np.ndarray
    quantiser: bool = False

    @property
    def active(self) -> bool:
        return any(law.h > 0 for laws in self.channels for law in laws) and \
            bool(np.any(self.gain != 0))


def resolve_sources(loop: Loop, noise: NoiseModel, f_low_hz: float) -> tuple[Source, ...]:
    """The sources of ``noise`` acting on ``loop`` (switched-off ones included, inactive).

    Parameters
    ----------
    loop : Loop
        Its true plant gives C (Brownian torque), H (spin jitter), Kv, the sample rate and
        the DAC range.
    noise : NoiseModel
    f_low_hz : float
        The lowest frequency the flicker laws must hold (the run's 1/duration or below).

    Returns
    -------
    tuple of Source
        In the order of :data:`~mesg.noise.sources.SOURCES`.
    """
    plant = loop.plant
    e, rotor = plant.electronics, plant.rotor
    fs = e.sample_rate_hz
    period = 1.0 / fs
    eye = np.eye(2)

    def white(h: float) -> PowerLaw:
        return PowerLaw(h=h, alpha=0)

    def flicker(h: float) -> PowerLaw:
        return PowerLaw(h=h, alpha=1, f_low_hz=f_low_hz)

    def quantisation(step: float) -> PowerLaw:
        return white(2.0 * period * step**2 / 12.0)   # sequence of variance step^2/12

    e_p = noise.pickoff_v_per_rthz ** 2
    adc_step, dac_step = quantiser_steps(loop, noise)
    brownian = noise.brownian_nm2_per_hz(rotor.C)
    omega = np.radians(noise.applied_rate_dps)
    spin_gain = rotor.H * np.array([[-omega[1]], [omega[0]]])
    pickoff = (white(e_p), flicker(e_p * noise.pickoff_corner_hz))
    sources = {
        "pickoff": Source("pickoff", "pickoff", (pickoff, pickoff), eye),
        "adc_quantisation": Source("adc_quantisation", "pickoff",
                                   ((quantisation(adc_step),),) * 2, eye, True),
        "dac": Source("dac", "dac", ((white(noise.dac_v_per_rthz ** 2),),) * 2, eye),
        "dac_quantisation": Source("dac_quantisation", "dac",
                                   ((quantisation(dac_step),),) * 2, eye, True),
        "amplifier": Source("amplifier", "amplifier",
                            ((white(noise.amplifier_v_per_rthz ** 2),),) * 2, eye),
        "brownian": Source("brownian", "torque", tuple((white(h),) for h in brownian), eye),
        "bias": Source("bias", "torque",
                       ((flicker(noise.bias_flicker_nm_per_rthz ** 2),),) * 2, eye),
        "rrw": Source("rrw", "torque",
                      ((PowerLaw(h=noise.rrw_nm_per_rthz ** 2, alpha=2),),) * 2, eye),
        "spin": Source("spin", "torque", ((white(noise.spin_jitter_per_rthz ** 2),),),
                       spin_gain),
    }
    return tuple(sources[name] for name in SOURCES)


def quantiser_steps(loop: Loop, noise: NoiseModel) -> tuple[float, float]:
    """The ADC's and the DAC's quantisation steps, V (0: ideal)."""
    adc = 0.0 if noise.adc_bits == 0 else 2.0 * noise.adc_range_v / 2**noise.adc_bits
    dac = 0.0 if noise.dac_bits == 0 else \
        2.0 * loop.plant.electronics.dac_limit_v / 2**noise.dac_bits
    return adc, dac


def dither_steps(loop: Loop, noise: NoiseModel, options: DigitalOptions | None = None
                 ) -> dict[str, float]:
    """How many quantisation steps the noise spans at each converter: the rms of the
    fluctuations above :data:`DITHER_BAND_HZ` at the ADC's input and the DAC's, without the
    converter's own quantisation error, over the step (smaller axis; inf for an ideal
    converter). Below about 1 the quantisation is
    not noise-like: the additive model of the analysis does not hold (a dead band at
    rest; a run shows it).

    Returns
    -------
    dict
        ``{"adc": ..., "dac": ...}``.
    """
    fs = loop.plant.electronics.sample_rate_hz
    f = np.geomspace(DITHER_BAND_HZ, 0.999 * fs / 2, 2000)
    prop = propagate(loop, noise, f, domain=DIGITAL, options=options)
    steps = quantiser_steps(loop, noise)
    out = {}
    for name, columns, step in (("adc", slice(4, 6), steps[0]), ("dac", slice(6, 8), steps[1])):
        # the signal the converter quantises, without its own quantisation error
        own = prop.sources.index(f"{name}_quantisation")
        signal = prop.total - prop.psd[own]
        rms = np.sqrt(np.trapezoid(signal[:, columns], f, axis=0))
        out[name] = math.inf if step == 0.0 else float(np.min(rms) / step)
    return out


@dataclass(frozen=True)
class NoisePropagation:
    """Each source's one-sided PSD at the loop's outputs.

    Attributes
    ----------
    frequency_hz : ndarray, shape (n_f,)
    domain : str
        ``continuous`` or ``digital``.
    sources : tuple of str
    outputs : tuple of str
        :data:`OUTPUTS`.
    psd : ndarray, shape (n_sources, n_f, 8)
        V^2/Hz at each output.
    scale_factor : ndarray, shape (2,)
        |rate_y -> rate_out_x| and |rate_x -> rate_out_y| at :data:`SCALE_REF_HZ`,
        V/(rad/s).
    ks : ndarray, shape (2,)
        The true pick-off sensitivity per axis, V/rad (pos -> tilt).
    stability : LoopStability
        Of the loop in this domain: a PSD of an unstable loop is no steady state.
    """

    frequency_hz: np.ndarray
    domain: str
    sources: tuple[str, ...]
    outputs: tuple[str, ...]
    psd: np.ndarray
    scale_factor: np.ndarray
    ks: np.ndarray
    stability: LoopStability

    def index_at(self, f_hz: float) -> int:
        """The grid frequency nearest ``f_hz`` (in log frequency)."""
        return int(np.argmin(np.abs(np.log(self.frequency_hz / f_hz))))

    @property
    def total(self) -> np.ndarray:
        """The sum over the sources, shape (n_f, 8), V^2/Hz."""
        return self.psd.sum(axis=0)

    def rate_asd_dph(self, psd: np.ndarray | None = None) -> np.ndarray:
        """Rate-equivalent one-sided amplitude density of the rate outputs, deg/h/sqrt(Hz):
        shape (..., n_f, 2) for the per-source ``psd`` (default) or a total."""
        psd = self.psd if psd is None else psd
        return np.sqrt(psd[..., :2]) / self.scale_factor * RAD_S_TO_DPH

    def tilt_asd(self, psd: np.ndarray | None = None) -> np.ndarray:
        """The rotor's tilt amplitude density, rad/sqrt(Hz), shape (..., n_f, 2)."""
        psd = self.psd if psd is None else psd
        return np.sqrt(psd[..., 2:4]) / self.ks


def propagate(loop: Loop, noise: NoiseModel, frequency_hz: np.ndarray, *,
              domain: str = DIGITAL, options: DigitalOptions | None = None,
              f_low_hz: float = 1e-4) -> NoisePropagation:
    """Every source's PSD at the rate outputs and the position, exactly.

    Parameters
    ----------
    loop : Loop
    noise : NoiseModel
    frequency_hz : array_like
        Increasing, > 0 (digital: below the Nyquist frequency).
    domain : {"digital", "continuous"}
    options : DigitalOptions, optional
        The DSP's method and prewarp (digital); its ADC and noise settings are the noise
        model's.
    f_low_hz : float
        Lowest frequency of the flicker laws (digital: the generated sequence's).

    Returns
    -------
    NoisePropagation
    """
    from mesg.errors import ConfigurationError

    f = np.asarray(frequency_hz, dtype=float)
    if f.ndim != 1 or f.size == 0 or not np.all(np.isfinite(f)) or np.any(f <= 0) \
            or np.any(np.diff(f) <= 0):
        raise ConfigurationError("frequency_hz: expected a 1-D increasing axis of finite "
                                 "frequencies > 0 Hz")
    sources = resolve_sources(loop, noise, f_low_hz)
    e = loop.plant.electronics
    if domain == CONTINUOUS:
        response, sf, status = _continuous(loop, f)
    elif domain == DIGITAL:
        if f[-1] >= e.sample_rate_hz / 2:
            raise ConfigurationError(f"frequency {f[-1]:g} Hz: the digital loop's noise is "
                                     f"defined below the Nyquist frequency "
                                     f"{e.sample_rate_hz / 2:g} Hz")
        options = analysis_options(options)
        response, sf, status = _digital(loop, f, options)
    else:
        raise ConfigurationError(f"domain = {domain!r}: expected continuous or digital")
    psd = np.zeros((len(sources), f.size, len(OUTPUTS)))
    for i, source in enumerate(sources):
        if not source.active:
            continue
        h = response[source.point]                    # (n_f, 4, 2)
        for c, laws in enumerate(source.channels):
            if domain == CONTINUOUS:
                s_c = sum(definition_psd(law, f) for law in laws)
            else:
                s_c = sum(sequence_psd(law, f, e.sample_rate_hz) for law in laws)
            transfer = h @ source.gain[:, c]          # (n_f, 4)
            psd[i] += np.abs(transfer) ** 2 * np.asarray(s_c)[:, None]
    return NoisePropagation(f, domain, tuple(s.name for s in sources), OUTPUTS, psd, sf,
                            np.asarray(e.Ks, dtype=float), status)


def analysis_options(options: DigitalOptions | None) -> DigitalOptions:
    """The DSP implementation of the analysis: ``options``' method and prewarp with an
    ideal ADC and DAC and no noise of their own (the noise model supplies those)."""
    options = options or DigitalOptions()
    return DigitalOptions(method=options.method, prewarp_hz=options.prewarp_hz)


def _continuous(loop: Loop, f: np.ndarray):
    description = noise_description(loop)
    names = [n for p in ("pickoff", "torque", "amplifier", "dac")
             for n in pair(point(p).input)]
    # the rotor's own position is the pick-off before its noise; the ADC reads pos
    signals = pair("rate_out") + pair("pos_clean") + pair("pos") + pair("dac")
    h = description.frequency_response(f, inputs=names, outputs=list(signals))
    _require_finite(h, f, "continuous")
    response = {p: h[:, :, 2 * k:2 * k + 2]
                for k, p in enumerate(("pickoff", "torque", "amplifier", "dac"))}
    return response, continuous_scale_factor(description), loop_stability(loop, None,
                                                                           CONTINUOUS)


def _digital(loop: Loop, f: np.ndarray, options: DigitalOptions):
    system = noise_system(loop, options)
    linear = system.linear()
    signals = pair("rate_out") + pair("pos") + pair("pos") + pair("dac")
    rows = [system.outputs.index(name) for name in signals]
    cols = {}
    for p in ("pickoff", "torque", "amplifier", "dac"):
        for axis, columns in zip("xy", digital_columns(system, p), strict=True):
            cols[f"{p}_{axis}"] = columns
    with np.errstate(all="ignore"):
        h = frequency_response_z(linear, f, rows, cols)
    _require_finite(h, f, "digital")
    h[:, 4:6, 0:2] += np.eye(2)   # the ADC reads the position plus the pick-off noise
    response = {p: h[:, :, 2 * k:2 * k + 2]
                for k, p in enumerate(("pickoff", "torque", "amplifier", "dac"))}
    rate_cols = {name: W_COLUMNS[name] for name in pair("rate")}
    ref = frequency_response_z(linear, np.array([SCALE_REF_HZ]),
                               [system.outputs.index(n) for n in pair("rate_out")],
                               rate_cols)[0]
    return response, channel_scale_factor(ref), loop_stability(loop, options, DIGITAL)


def channel_scale_factor(ref: np.ndarray) -> np.ndarray:
    """Each rate-output channel's scale factor from the 2x2 rate -> rate_out response at
    :data:`SCALE_REF_HZ`: |rate_y -> rate_out_x| and |rate_x -> rate_out_y|, V/(rad/s)."""
    return np.abs(np.array([ref[0, 1], ref[1, 0]]))


def continuous_scale_factor(description) -> np.ndarray:
    """:func:`channel_scale_factor` of a continuous loop description."""
    ref = description.frequency_response([SCALE_REF_HZ], inputs=list(pair("rate")),
                                         outputs=list(pair("rate_out")))[0]
    return channel_scale_factor(ref)


def _require_finite(h: np.ndarray, f: np.ndarray, domain: str) -> None:
    """Refuse a response with a NaN or infinity (a frequency on a pole, an overflow)."""
    from mesg.errors import NonFiniteResultError

    bad = ~np.all(np.isfinite(h), axis=(1, 2))
    if np.any(bad):
        raise NonFiniteResultError(f"the {domain} noise propagation: the loop's response "
                                   f"is not finite at {f[np.argmax(bad)]:g} Hz (a pole "
                                   "there, or an overflow)")
