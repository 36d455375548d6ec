"""``mesg export``: the DSP side of a loop as C for one precision, written as a folder.

:func:`export_dsp` builds the network (:mod:`.network`), its bounds and, for fixed
point, its formats (:mod:`.scaling`, :mod:`.arithmetic`), and the files
(:mod:`.codegen`); :func:`write_export` writes them as one folder, atomically (a folder
half written is never left behind).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from mesg.digital.model import DigitalOptions
from mesg.dsp.arithmetic import (
    CoefficientScaling,
    FixedDesign,
    Precision,
    arithmetic,
    fixed_design,
    quantized_network,
)
from mesg.dsp.bounds import ImplementationBound, implementation_bound
from mesg.dsp.codegen import ExportContext, generate
from mesg.dsp.compiled import outer_facts
from mesg.dsp.network import DspNetwork, Structure, dsp_network
from mesg.dsp.scaling import (
    ConstantRates,
    Envelope,
    Norm,
    Scaling,
    closed_loop_system,
    constant_rates,
    row_bounds,
)
from mesg.io.atomic import OutputFolder
from mesg.loop.config import Loop
from mesg.loop.frf import loop_metadata


@dataclass(frozen=True)
class Export:
    """An exported DSP: the files and what they were made from."""

    files: dict[str, str]
    network: DspNetwork
    precision: Precision
    scaling: Scaling | None
    design: FixedDesign | None
    bound: ImplementationBound | None = None
    #: The closed loop's largest |z| with the coefficients this precision stores (None
    #: when not computed); at 1 or more the export has no bound and says so.
    quantized_radius: float | None = None
    #: Fixed point: whether constant rates up to the measuring range fit every word.
    constant: ConstantRates | None = None


def export_dsp(loop: Loop, precision: Precision | str, options: DigitalOptions | None = None,
               norm: Norm | str = Norm.L1, envelope: Envelope | str = Envelope.ADC,
               rate_range: float | None = None, excite_range_v: float | None = None, *,
               structure: Structure | str = Structure.COUPLED,
               coefficients: CoefficientScaling | str = CoefficientScaling.TERM,
               flag: str = "", with_bound: bool = True) -> Export:
    """The C export of ``loop``'s DSP side.

    Parameters
    ----------
    loop : Loop
    precision : Precision or str
        ``float64``, ``float32``, ``q31`` or ``q15``.
    options : DigitalOptions, optional
        Discretisation method, prewarp, and the ADC range (the fixed-point inputs' full
        scale).
    norm, envelope, rate_range, excite_range_v
        Fixed-point scaling (:func:`mesg.dsp.scaling.row_bounds`); not used for floating
        point.
    structure : Structure or str
        The sections (:func:`mesg.dsp.network.dsp_network`).
    coefficients : CoefficientScaling or str
        Fixed point: per-term or per-row coefficient exponents.
    flag : str
        The loop's stability flag (`` (UNSTABLE LOOP)``), written into the header; an
        unstable loop gets no error bound (there is none).
    with_bound : bool
        Compute the error bound against the exact DSP
        (:func:`mesg.dsp.bounds.implementation_bound`, a few seconds) and write it into
        the header and the manifest.

    Returns
    -------
    Export

    Raises
    ------
    ConfigurationError
        A bad option, or fixed point for a loop whose bounds do not exist (unstable).
    """
    options = options or DigitalOptions()
    arith = arithmetic(precision)
    network = dsp_network(loop, options, structure)
    scaling = design = bound = constant = None
    scaling_facts: dict[str, object] = {"kind": "none (floating point)"}
    if not arith.floating:
        scaling = row_bounds(loop, network, norm, envelope, options.adc_range_v, rate_range,
                             excite_range_v, options)
        design = fixed_design(network, scaling.bounds, arith.bits, options.adc_range_v,
                              coefficients)
        constant = constant_rates(loop, network, full_scale(design, arith.bits), options)
        scaling_facts = {"norm": scaling.norm.value, "envelope": scaling.envelope.value,
                         "adc_range_v": scaling.input_range_v,
                         **envelope_facts(scaling),
                         "closed_loop_rows": sorted(scaling.closed_loop),
                         "coefficients": design.coefficients.value,
                         "constant_rates": constant_facts(constant)}
    quantized_radius = None
    if with_bound and not flag:
        quantized_radius = _quantized_radius(loop, network, arith, design, options)
    if quantized_radius is not None and quantized_radius < 1.0:
        # floating point: its rounding at the loop's own range (the ADC's is far wider)
        envelope_bounds = scaling or row_bounds(loop, network, Norm.L1, Envelope.LOOP,
                                                options.adc_range_v, rate_range,
                                                excite_range_v, options)
        bound = implementation_bound(loop, network, arith, design, envelope_bounds.bounds,
                                     envelope_bounds.rate_range,
                                     envelope_bounds.excite_range_v, options.adc_range_v,
                                     options, envelope_bounds.measuring_range_rad_s)
    from mesg import __version__

    nominal = loop.nominal.to_mapping()
    loop_facts = {**_plain(loop_metadata(loop)), **outer_facts(loop),
                  "method": options.method.value, "structure": network.structure.value}
    if quantized_radius is not None and quantized_radius >= 1.0:
        loop_facts["quantized_loop"] = (f"UNSTABLE with these coefficients (largest |z| "
                                        f"{radius_text(quantized_radius)}): no error bound; "
                                        "see mesg quantize")
    if flag:
        loop_facts["stability"] = flag.strip(" ()")
    context = ExportContext(loop=loop_facts,
                            parameters=nominal, version=__version__, scaling=scaling_facts)
    files = generate(network, arith.name, context, design, bound)
    return Export(files, network, Precision(arith.name), scaling, design, bound,
                  quantized_radius, constant)


#: What the closed-loop envelope's amplitudes are (the manifest says it beside them).
ENVELOPE_MEANING = ("the largest sinusoidal case rate (and excitation) without DAC "
                    "saturation, at the worst frequency (where the loop's gain to the DAC "
                    "peaks); the closed-loop rows' bounds hold for any waveform within it. "
                    "Not the measuring range: see constant_rates")


def full_scale(design: FixedDesign, word: int) -> dict[str, float]:
    """The largest value each row's format holds, (2^(W-1) - 1) 2^e, real units."""
    top = (1 << (word - 1)) - 1
    return {row.target: top * 2.0 ** row.exponent for row in design.rows}


def envelope_facts(scaling: Scaling) -> dict[str, object]:
    """The closed-loop envelope as the manifest writes it (:data:`ENVELOPE_MEANING`)."""
    return {"largest_sinusoidal_rate_rad_s": _finite(scaling.rate_range),
            "largest_sinusoidal_rate_hz": _finite(scaling.rate_range_hz),
            "largest_sinusoidal_excitation_v": _finite(scaling.excite_range_v),
            "largest_sinusoidal_excitation_hz": _finite(scaling.excite_range_hz),
            "largest_sinusoid_meaning": ENVELOPE_MEANING}


def constant_facts(constant: ConstantRates) -> dict[str, object]:
    """:class:`~mesg.dsp.scaling.ConstantRates` as the manifest writes it."""
    if not constant.steady:
        return {"steady": False, "covered": False}
    row, fraction = constant.fullest
    return {"steady": True, "covered": constant.covered,
            "measuring_range_rad_s": list(constant.range_rad_s),
            "fullest_row": row, "fullest_fraction_of_full_scale": fraction,
            "saturates_at_rad_s": [_finite(v) for v in constant.saturates_at_rad_s],
            "saturating_row": list(constant.saturating_row),
            "meaning": "measuring range: the constant rate about x (about y), alone, at "
                       "which a DAC channel reaches its limit at DC; fraction: a row's "
                       "steady value with both rates at their range at once over the "
                       "largest value its format holds; saturates_at: the constant rate "
                       "about each axis, alone, at which the first row reaches it"}


def radius_text(radius: float) -> str:
    """"= 1.0000175", or "= 1 (a pole on the unit circle)" within 1e-9 of it."""
    if abs(radius - 1.0) <= 1e-9:
        return "= 1 (a pole on the unit circle)"
    return f"= {radius:.9f}"


def _quantized_radius(loop: Loop, network: DspNetwork, arith, design,
                      options: DigitalOptions) -> float:
    """The closed loop's largest |z| with the coefficients ``arith`` stores."""
    import numpy as np

    quantized = quantized_network(network, arith, design)
    lin = closed_loop_system(loop, quantized, options=options).linear()
    return float(np.max(np.abs(np.linalg.eigvals(lin.A))))


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None



def _plain(metadata: dict) -> dict:
    return {k: v for k, v in metadata.items() if k != "units"}


def write_export(export: Export, folder: str | Path) -> Path:
    """Write an export's files as the folder ``folder`` (replaced whole, atomically).

    Raises
    ------
    OutputError
        The folder cannot be written; nothing is changed then.
    """
    with OutputFolder(folder) as out:
        for name, text in export.files.items():
            (out.path / name).write_text(text, encoding="utf-8")
    return Path(folder)
