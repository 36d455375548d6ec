"""What a number format does to the loop, against word length: ``mesg quantize``.

For each arithmetic (floating point with p significand bits, fixed point with W-bit
words, scaled as :mod:`mesg.dsp.scaling` and :mod:`mesg.dsp.arithmetic` say) the closed
digital loop is rebuilt with the coefficients that format stores
(:func:`~mesg.dsp.arithmetic.quantized_network`) and judged:

* **poles**: the largest |z| of the closed loop, and the mode nearest the nutation
  frequency — the hidden mode the inner decoupler cancels, which the loop cannot damp
  when the cancellation is exact (seed D): its |z| and damping ratio. A coefficient
  error that unbalances the cancellation moves it, possibly outside the unit circle;
* **decoupling**: the position coupling |pos_y / pos_x| under an x excitation and the
  rate coupling |rate_out_y / rate_out_x| under an x rate, at ``frequency_hz``, in dB —
  the floors the decouplers reach — and the loss against the exact DSP;
* **roundoff noise** at the rate output: the white-noise model of every row's rounding
  (LSB^2 / 12 fixed, (gamma_n sum |c| B)^2 / 3 floating, with the row bounds B of the
  scaling) through the closed loop (its L2 norms), as a density over the Nyquist band,
  V/sqrt(Hz) and, through the DC scale factor, deg/h/sqrt(Hz).

:func:`word_length_study` runs a list of formats; :func:`shortest_meeting` picks the
shortest word that is stable, loses at most ``max_coupling_loss_db`` of each decoupling
floor and adds at most ``max_noise_dph`` of noise. Nothing is reported from an unstable
closed loop without saying so: its coupling and noise are None and its verdict says
unstable.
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
    fixed_design,
    quantized_network,
)
from mesg.dsp.network import DspNetwork, Structure, dsp_network
from mesg.dsp.norms import impulse_norms
from mesg.dsp.scaling import Envelope, Norm, Scaling, closed_loop_system, row_bounds
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop
from mesg.params import derived

DEG_PER_H = 180.0 / math.pi * 3600.0
#: The output that measures a rate about x (rebalanced on the y axis).
RATE_OUTPUT = "rate_out_y"


@dataclass(frozen=True)
class FormatResult:
    """One arithmetic's effect on the loop (see the module docstring).

    ``position_coupling_db``, ``rate_coupling_db`` and the noise are None when the
    closed loop is unstable (no such number exists).
    """

    arithmetic: Arithmetic
    spectral_radius: float
    hidden_mode_radius: float
    hidden_mode_hz: float
    hidden_mode_damping: float
    position_coupling_db: float | None
    rate_coupling_db: float | None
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
    scaling: Scaling | None
    scale_factor_v_per_rad_s: float
    structure: Structure = Structure.COUPLED
    coefficients: CoefficientScaling = CoefficientScaling.TERM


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
                      options: DigitalOptions | None):
    """(linear closed loop, eigenvalues of the whole loop, of the feedback part only:
    without the modes of DSP blocks outside the loop, e.g. the outer decoupler's)."""
    lure = closed_loop_system(loop, quantized, options=options)
    lin = lure.linear()
    outside = set(network.states) - set(network.feedback_states())
    keep = [i for i, name in enumerate(lure.states) if name not in outside]
    return lin, np.linalg.eigvals(lin.A), np.linalg.eigvals(lin.A[np.ix_(keep, keep)])


def _db_ratio(numerator: complex, denominator: complex) -> float:
    """20 log10 |numerator / denominator|, floored at -400 dB (an exact zero)."""
    if denominator == 0:
        return math.inf
    ratio = abs(numerator) / abs(denominator)
    return 20 * math.log10(ratio) if ratio > 1e-20 else -400.0


def _couplings(lin, frequency_hz: float) -> tuple[float, float]:
    """Position coupling |pos_y / pos_x| under excite_x, and rate coupling
    |rate_out_x / rate_out_y| under rate_x (a rate about x is rebalanced on y, so
    rate_out_y is its measurement), dB."""
    rows = [Y_NAMES.index(n) for n in ("pos_x", "pos_y", "rate_out_x", "rate_out_y")]
    cols = {"excite_x": W_COLUMNS["excite_x"], "rate_x": W_COLUMNS["rate_x"]}
    H = frequency_response_z(lin, np.array([frequency_hz]), rows, cols)[0]
    return _db_ratio(H[1, 0], H[0, 0]), _db_ratio(H[2, 1], H[3, 1])


def _scale_factor(loop: Loop, network: DspNetwork, options: DigitalOptions | None) -> float:
    lin = closed_loop_system(loop, network, options=options).linear()
    rows = [Y_NAMES.index(RATE_OUTPUT)]
    H = frequency_response_z(lin, np.array([1e-3]), rows, {"rate_x": W_COLUMNS["rate_x"]})
    return float(abs(H[0, 0, 0]))


def _noise_gains(loop: Loop, network: DspNetwork, options: DigitalOptions | None
                 ) -> dict[str, float]:
    """||h||_2 from each injection point to the rate output (the exact network's; the formats'
    coefficients differ from it by their quantum, a second-order change of the noise)."""
    lure = closed_loop_system(loop, network, injections=True, options=options)
    lin = lure.linear()
    names = list(network.inputs) + [r.target for r in network.rows]
    cols = [lure.inputs.index(f"inject:{n}") for n in names]
    row = [lure.outputs.index(RATE_OUTPUT)]
    norms = impulse_norms(lin.A, lin.B[:, cols], lin.C[row], lin.D[np.ix_(row, cols)])
    return dict(zip(names, norms.l2[0], strict=True))


def _variances(network: DspNetwork, arith: Arithmetic, scaling: Scaling | None,
               design) -> dict[str, float]:
    if arith.floating:
        u = arith.unit_roundoff
        bound = scaling.bounds if scaling is not None else {}
        out = {}
        for name in network.inputs:
            out[name] = 0.0 if arith.bits == 53 else (u * scaling.input_range_v) ** 2 / 3.0
        for row in network.rows:
            n = len(row.sources)
            eps = n * u / (1 - n * u) * sum(
                abs(c) * (bound.get(s, scaling.input_range_v))
                for s, c in zip(row.sources, row.coefficients, strict=True))
            out[row.target] = eps**2 / 3.0
        return out
    out = {name: design.input_lsb**2 / 12.0 for name in network.inputs}
    for row in design.rows:
        q = 2.0**row.exponent if row.output_shift > 0 else 0.0
        out[row.target] = (q**2 + row.truncated_terms * 4.0**row.accumulator_exponent) / 12.0
    return out


def evaluate_format(loop: Loop, network: DspNetwork, arith: Arithmetic, scaling: Scaling,
                    frequency_hz: float, gains: dict[str, float], scale_factor: float,
                    hidden_reference: complex, options: DigitalOptions | None = None,
                    input_range_v: float = 10.0,
                    coefficients: CoefficientScaling | str = CoefficientScaling.TERM
                    ) -> FormatResult:
    """One arithmetic's :class:`FormatResult` (``hidden_reference``: the exact loop's
    hidden-mode eigenvalue, followed to the nearest of this format's)."""
    design = None if arith.floating else fixed_design(network, scaling.bounds, arith.bits,
                                                      input_range_v, coefficients)
    quantized = quantized_network(network, arith, design)
    lin, whole, feedback = _loop_eigenvalues(loop, network, quantized, options)
    radius = float(np.max(np.abs(whole)))
    e = loop.plant.electronics
    hidden = _hidden_mode(feedback, hidden_reference, e.sample_period_s)
    if radius >= 1.0:
        return FormatResult(arith, radius, *hidden, None, None, None, None)
    position, rate = _couplings(lin, frequency_hz)
    variance = _variances(network, arith, scaling, design)
    sigma = math.sqrt(sum(gains[n] ** 2 * v for n, v in variance.items()))
    density = sigma / math.sqrt(e.sample_rate_hz / 2.0)
    return FormatResult(arith, radius, *hidden, position, rate, density,
                        density / scale_factor * DEG_PER_H)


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
        Where the decoupling floors are read.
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
    _, whole, feedback = _loop_eigenvalues(loop, network, network, options)
    radius = float(np.max(np.abs(whole)))
    if radius >= 1.0:
        raise ConfigurationError(f"the exact digital loop is unstable (largest |z| = "
                                 f"{radius:.6f}); a word-length study needs a stable design")
    scaling = row_bounds(loop, network, norm, envelope, options.adc_range_v, options=options)
    gains = _noise_gains(loop, network, options)
    scale_factor = _scale_factor(loop, network, options)
    hidden = _nutation_eigenvalue(feedback, derived(loop.plant).nutation_hz,
                                  loop.plant.electronics.sample_period_s)
    args = (scaling, frequency_hz, gains, scale_factor, hidden, options,
            options.adc_range_v, coefficients)
    reference = evaluate_format(loop, network, Arithmetic(True, 53), *args)
    results = tuple(evaluate_format(loop, network, a, *args) for a in formats)
    return WordLengthStudy(reference, results, frequency_hz, scaling, scale_factor,
                           network.structure, CoefficientScaling(coefficients))


def shortest_meeting(study: WordLengthStudy, max_coupling_loss_db: float = 1.0,
                     max_noise_dph: float = 0.1, floating: bool = False) -> FormatResult | None:
    """The shortest format of ``study`` (fixed point, or floating with ``floating``) that
    is stable, within ``max_coupling_loss_db`` of each of the exact DSP's decoupling
    floors and adds at most ``max_noise_dph`` deg/h/sqrt(Hz); None if none does."""
    ref = study.reference
    meeting = []
    for r in study.results:
        if r.arithmetic.floating != floating or not r.stable:
            continue
        if r.position_coupling_db - ref.position_coupling_db > max_coupling_loss_db:
            continue
        if r.rate_coupling_db - ref.rate_coupling_db > max_coupling_loss_db:
            continue
        if r.noise_dph_rthz > max_noise_dph:
            continue
        meeting.append(r)
    return min(meeting, key=lambda r: r.arithmetic.bits, default=None)
