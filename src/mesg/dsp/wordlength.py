"""What a number format does to the loop, against word length: ``mesg quantize``.

For each arithmetic (floating point with p significand bits, fixed point with W-bit
words, scaled as :mod:`mesg.dsp.scaling` and :mod:`mesg.dsp.arithmetic` say) the closed
digital loop is rebuilt with the coefficients that format stores
(:func:`~mesg.dsp.arithmetic.quantized_network`) and judged:

* **poles**: the largest |z| of the closed loop, and the **hidden mode**: the exact
  loop's mode nearest the nutation frequency (of its lightly damped modes), followed to
  the nearest eigenvalue of each format. With the seed's D it is the nutation mode the
  decoupler cancels and the loop cannot damp; with the damped D it is the same mode,
  now damped by the loop. A coefficient error that unbalances the cancellation moves
  it, possibly outside the unit circle;
* **decoupling** at ``frequency_hz``: the position coupling |pos_y / pos_x| under an
  x excitation and the rate coupling |rate_out_x / rate_out_y| under an x rate (a rate
  about x is measured on y), dB, as :mod:`mesg.response` defines them; the **position
  attenuation**, how far D lowers the position coupling against the exact DSP without
  D (the stiffness-compensated loop; seed Figs. 6, 12); an exact zero reads -400 dB;
* **roundoff noise** at the rate output: every row's rounding as white noise (LSB^2/12
  in fixed point; floating point (gamma_n sum |c| B)^2 / 3 with the row bounds B of the
  scaling, i.e. at the envelope's edge, :func:`mesg.dsp.bounds.row_errors`), through
  the closed loop to ``rate_out_y``: its one-sided density at ``frequency_hz``,
  sqrt(sum_r |H_r|^2 var_r 2 T), V/sqrt(Hz), and through the DC scale factor
  deg/h/sqrt(Hz) — the floor a rate measurement near that frequency sees (a band
  average would count what O's resonance does near the nutation frequency).

:func:`word_length_study` runs a list of formats; :func:`shortest_meeting` picks the
shortest word from which on every longer word studied is stable, loses at most
``max_coupling_loss_db`` of each decoupling floor and adds at most ``max_noise_dph`` of
noise (a word that passes between failing ones is not a design margin). Nothing is
reported from an unstable closed loop without saying so: its couplings and noise are
None and its verdict says unstable.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import W_COLUMNS, Y_NAMES, DigitalOptions
from mesg.dsp.arithmetic import (
    Arithmetic,
    CoefficientScaling,
    FixedDesign,
    fixed_design,
    quantized_network,
)
from mesg.dsp.bounds import row_errors
from mesg.dsp.network import DspNetwork, Structure, dsp_network
from mesg.dsp.scaling import Envelope, Norm, Scaling, closed_loop_system, row_bounds
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop
from mesg.params import derived
from mesg.response import (
    FrequencyResponse,
    position_attenuation_db,
    position_coupling_db,
    rate_coupling_db,
)

DEG_PER_H = 180.0 / math.pi * 3600.0
#: The output that measures a rate about x (rebalanced on the y axis).
RATE_OUTPUT = "rate_out_y"
#: What an exact zero of a coupling reads, dB.
EXACT_DB = -400.0
_PATHS = ("pos_x", "pos_y", "rate_out_x", "rate_out_y")


@dataclass(frozen=True)
class FormatResult:
    """One arithmetic's effect on the loop (see the module docstring).

    The couplings, the attenuation and the noise are None when the closed loop is
    unstable (no such number exists).
    """

    arithmetic: Arithmetic
    spectral_radius: float
    hidden_mode_radius: float
    hidden_mode_hz: float
    hidden_mode_damping: float
    position_coupling_db: float | None
    rate_coupling_db: float | None
    position_attenuation_db: float | None
    noise_v_rthz: float | None
    noise_dph_rthz: float | None

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0


@dataclass(frozen=True)
class WordLengthStudy:
    """The exact DSP (float64 model) and each format."""

    reference: FormatResult
    results: tuple[FormatResult, ...]
    frequency_hz: float
    scaling: Scaling
    scale_factor_v_per_rad_s: float
    structure: Structure = Structure.COUPLED
    coefficients: CoefficientScaling = CoefficientScaling.TERM


@dataclass(frozen=True)
class _Context:
    """What every format is judged against (computed once, from the exact network)."""

    loop: Loop
    network: DspNetwork
    scaling: Scaling
    frequency_hz: float
    hidden_reference: complex
    noise_gains: dict[str, float]      # |H(f)| from each injection to the rate output
    without_d: FrequencyResponse | None
    scale_factor: float
    options: DigitalOptions
    coefficients: CoefficientScaling


def _nutation_eigenvalue(eigenvalues: np.ndarray, nutation_hz: float, period_s: float
                         ) -> complex:
    """The exact loop's hidden mode: of its lightly damped modes (|z| > 0.5, upper half
    plane), the one whose frequency is nearest the nutation frequency."""
    target = 2 * math.pi * nutation_hz * period_s
    upper = eigenvalues[(eigenvalues.imag > 0) & (np.abs(eigenvalues) > 0.5)]
    if upper.size == 0:
        raise ConfigurationError("the loop has no oscillatory mode to follow as the hidden "
                                 "nutation mode")
    return complex(upper[np.argmin(np.abs(np.angle(upper) - target))])


def _hidden_mode(eigenvalues: np.ndarray, reference: complex, period_s: float
                 ) -> tuple[float, float, float]:
    """(|z|, frequency Hz, damping ratio) of the mode nearest ``reference`` in the z-plane
    (the exact loop's hidden mode, followed as the coefficients change)."""
    z = eigenvalues[np.argmin(np.abs(eigenvalues - reference))]
    s = np.log(z) / period_s
    return float(abs(z)), float(abs(s.imag) / (2 * math.pi)), float(-s.real / abs(s))


def _loop_eigenvalues(loop: Loop, network: DspNetwork, quantized: DspNetwork,
                      options: DigitalOptions):
    """(linear closed loop, eigenvalues of the whole loop, of the feedback part only:
    without the modes of DSP blocks outside the loop, e.g. the outer decoupler's)."""
    lure = closed_loop_system(loop, quantized, options=options)
    lin = lure.linear()
    outside = set(network.states) - set(network.feedback_states())
    keep = [i for i, name in enumerate(lure.states) if name not in outside]
    return lin, np.linalg.eigvals(lin.A), np.linalg.eigvals(lin.A[np.ix_(keep, keep)])


def _response(lin, loop: Loop, frequency_hz: float) -> FrequencyResponse:
    """The closed loop's excite_x and rate_x columns at one frequency."""
    cols = {"excite_x": W_COLUMNS["excite_x"], "rate_x": W_COLUMNS["rate_x"]}
    rows = [Y_NAMES.index(name) for name in _PATHS]
    data = frequency_response_z(lin, np.array([frequency_hz]), rows, cols)
    return FrequencyResponse(np.array([frequency_hz]), data, tuple(cols), _PATHS, {})


def _finite_db(values: np.ndarray) -> float:
    value = float(values[0])
    return max(value, EXACT_DB) if not math.isnan(value) else EXACT_DB


def _noise_gains(loop: Loop, network: DspNetwork, frequency_hz: float,
                 options: DigitalOptions) -> dict[str, float]:
    """|H(f)| from each injection point to the rate output (the exact network's; a
    format's coefficients differ from it by their quantum, a second-order change of the
    noise)."""
    lure = closed_loop_system(loop, network, injections=True, options=options)
    lin = lure.linear()
    names = list(network.inputs) + [r.target for r in network.rows]
    cols = {n: (lure.inputs.index(f"inject:{n}"),) for n in names}
    H = frequency_response_z(lin, np.array([frequency_hz]),
                             [lure.outputs.index(RATE_OUTPUT)], cols)[0, 0]
    return dict(zip(names, np.abs(H), strict=True))


def _design(context: _Context, arith: Arithmetic) -> FixedDesign | None:
    if arith.floating:
        return None
    return fixed_design(context.network, context.scaling.bounds, arith.bits,
                        context.scaling.input_range_v, context.coefficients)


def _evaluate(context: _Context, arith: Arithmetic) -> FormatResult:
    """One arithmetic's :class:`FormatResult`."""
    loop, network = context.loop, context.network
    design = _design(context, arith)
    quantized = quantized_network(network, arith, design)
    lin, whole, feedback = _loop_eigenvalues(loop, network, quantized, context.options)
    radius = float(np.max(np.abs(whole)))
    period = loop.plant.electronics.sample_period_s
    hidden = _hidden_mode(feedback, context.hidden_reference, period)
    if radius >= 1.0:
        return FormatResult(arith, radius, *hidden, None, None, None, None, None)
    frf = _response(lin, loop, context.frequency_hz)
    attenuation = None if context.without_d is None else \
        _finite_db(position_attenuation_db(context.without_d, frf))
    peaks = {**context.scaling.bounds,
             **dict.fromkeys(network.inputs, context.scaling.input_range_v)}
    _, variance = row_errors(quantized, arith, design, peaks)
    density = math.sqrt(sum(context.noise_gains[n] ** 2 * v for n, v in variance.items())
                        * 2.0 * period)
    return FormatResult(arith, radius, *hidden, _finite_db(position_coupling_db(frf)),
                        _finite_db(rate_coupling_db(frf)), attenuation, density,
                        density / context.scale_factor * DEG_PER_H)


def word_length_study(loop: Loop, formats: Sequence[Arithmetic], frequency_hz: float = 1.0,
                      options: DigitalOptions | None = None, norm: Norm | str = Norm.L1,
                      envelope: Envelope | str = Envelope.ADC, *,
                      structure: Structure | str = Structure.COUPLED,
                      coefficients: CoefficientScaling | str = CoefficientScaling.TERM
                      ) -> WordLengthStudy:
    """Every format of ``formats`` on ``loop``'s DSP (see the module docstring).

    Parameters
    ----------
    loop : Loop
    formats : sequence of Arithmetic
    frequency_hz : float
        Where the decoupling floors and the noise density are read.
    options : DigitalOptions, optional
        Discretisation, and the ADC range (the fixed-point inputs' full scale).
    norm, envelope
        Fixed-point scaling (:func:`mesg.dsp.scaling.row_bounds`).
    structure : Structure or str
        The sections (:func:`mesg.dsp.network.dsp_network`).
    coefficients : CoefficientScaling or str
        Fixed-point coefficient exponents, per term or per row.

    Raises
    ------
    ConfigurationError
        The exact DSP's closed loop is unstable (nothing to quantise), or a bad option.
    """
    options = options or DigitalOptions()
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if not (math.isfinite(frequency_hz) and 0 < frequency_hz < nyquist):
        raise ConfigurationError(f"frequency {frequency_hz!r} Hz: expected between 0 and the "
                                 f"Nyquist frequency {nyquist:g} Hz")
    network = dsp_network(loop, options, structure)
    lin, whole, feedback = _loop_eigenvalues(loop, network, network, options)
    radius = float(np.max(np.abs(whole)))
    if radius >= 1.0:
        from mesg.dsp.export import radius_text

        where = ("" if float(np.max(np.abs(feedback))) < 1.0 else
                 " in its feedback")
        raise ConfigurationError(
            f"the exact digital loop has a mode on or outside the unit circle{where} "
            f"(largest |z| {radius_text(radius)}); a word-length study needs a stable "
            "design" + ("" if where else " (the outer decoupler's poles: give it damping, "
                        "--outer-damping)"))
    scaling = row_bounds(loop, network, norm, envelope, options.adc_range_v, options=options)
    without_d = None
    if loop.options.configuration.has_inner:
        plain = loop.with_options(configuration="stiffness")
        plain_network = dsp_network(plain, options, structure)
        plain_lin = closed_loop_system(plain, plain_network, options=options).linear()
        without_d = _response(plain_lin, plain, frequency_hz)
    sf = frequency_response_z(lin, np.array([1e-3]), [Y_NAMES.index(RATE_OUTPUT)],
                              {"rate_x": W_COLUMNS["rate_x"]})
    context = _Context(loop, network, scaling, frequency_hz,
                       _nutation_eigenvalue(feedback, derived(loop.plant).nutation_hz,
                                            loop.plant.electronics.sample_period_s),
                       _noise_gains(loop, network, frequency_hz, options), without_d,
                       float(abs(sf[0, 0, 0])), options, CoefficientScaling(coefficients))
    reference = _evaluate(context, Arithmetic(True, 53))
    results = tuple(_evaluate(context, a) for a in formats)
    return WordLengthStudy(reference, results, frequency_hz, scaling,
                           context.scale_factor, network.structure, context.coefficients)


def _meets(result: FormatResult, reference: FormatResult, max_coupling_loss_db: float,
           max_noise_dph: float) -> bool:
    if not result.stable:
        return False
    for key in ("position_coupling_db", "rate_coupling_db"):
        if getattr(result, key) - getattr(reference, key) > max_coupling_loss_db:
            return False
    return result.noise_dph_rthz <= max_noise_dph


def shortest_meeting(study: WordLengthStudy, max_coupling_loss_db: float = 1.0,
                     max_noise_dph: float = 0.1, floating: bool = False) -> FormatResult | None:
    """The shortest format of ``study`` (fixed point, or floating with ``floating``)
    from which on every longer one studied is stable, within ``max_coupling_loss_db``
    of each of the exact DSP's decoupling floors and adds at most ``max_noise_dph``
    deg/h/sqrt(Hz); None if the longest fails."""
    candidates = sorted((r for r in study.results if r.arithmetic.floating == floating),
                        key=lambda r: r.arithmetic.bits)
    best = None
    for result in reversed(candidates):
        if not _meets(result, study.reference, max_coupling_loss_db, max_noise_dph):
            break
        best = result
    return best
