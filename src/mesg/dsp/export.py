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
from mesg.dsp.scaling import Envelope, Norm, Scaling, closed_loop_system, row_bounds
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
    scaling = design = bound = None
    scaling_facts: dict[str, object] = {"kind": "none (floating point)"}
    if not arith.floating:
        scaling = row_bounds(loop, network, norm, envelope, options.adc_range_v, rate_range,
                             excite_range_v, options)
        design = fixed_design(network, scaling.bounds, arith.bits, options.adc_range_v,
                              coefficients)
        scaling_facts = {"norm": scaling.norm.value, "envelope": scaling.envelope.value,
                         "adc_range_v": scaling.input_range_v,
                         "rate_range_rad_s": _finite(scaling.rate_range),
                         "excite_range_v": _finite(scaling.excite_range_v),
                         "closed_loop_rows": sorted(scaling.closed_loop),
                         "coefficients": design.coefficients.value}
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
                                     options)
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
                  quantized_radius)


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
