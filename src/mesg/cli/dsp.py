"""DSP code commands: ``export`` (C for the DSP side) and ``quantize`` (word lengths).

Both build the DSP side of the loop as :mod:`mesg.dsp` does; the handlers import the
library when they run.
"""

from __future__ import annotations

import argparse
import math

from mesg.cli.common import UsageError, check_stability, emit, loop_heading, refuse
from mesg.cli.options import (
    DEFAULT_ADC_RANGE_V,
    add_allow_unstable,
    add_digital,
    add_loop,
    build_loop,
    digital_options,
    positive_float_arg,
    refuse_unused,
)

PRECISIONS = ("float64", "float32", "q31", "q15")
STRUCTURES = ("coupled", "direct")
NORMS = ("l1", "linf")
ENVELOPES = ("adc", "loop")
COEFFICIENTS = ("term", "row")
DEFAULT_WORDS = "8:32"

EXPORT_EPILOG = """\
files written to DIR (replaced whole, atomically):
  mesg_dsp.h     the interface: mesg_state, mesg_output, mesg_reset, mesg_step (once per
                 sample), mesg_step_inputs (with the excitation); in comments the
                 precision, every signal's Q format, the rounding, the loop, the sample
                 rate and the parameter set
  mesg_dsp.c     straight-line C99, no dynamic memory
  mesg_host.c    host adapter (double volts in and out) for tests and mesg sweep
                 --controller c:DIR; not for the target
  mesg_dsp.json  the same facts for programs
fixed point (q31, q15): every node and state has its own binary point from the bound
  --scaling gives (l1: no overflow for any input within --envelope; linf: for
  sinusoids), rounding to nearest (ties up), saturation, never wrap.
"""

QUANTIZE_EPILOG = """\
for each format: the closed loop's largest |z| and its hidden nutation mode (the mode
the inner decoupler cancels), the position and rate decoupling floors at --frequency-hz,
and the roundoff noise at the rate output (white-noise model through the closed loop).
The shortest fixed-point word that is stable, within --max-coupling-loss-db of each
floor of the exact DSP and below --max-noise-dph is named. Unstable formats give no
coupling or noise (there is none): they are marked UNSTABLE.
"""


def _add_scaling(p: argparse.ArgumentParser) -> None:
    p.add_argument("--structure", choices=STRUCTURES, default="coupled",
                   help="sections of each element: coupled-form state space (default) or "
                        "direct-form I biquads (what CMSIS-DSP runs), for comparison")
    p.add_argument("--scaling", choices=NORMS, default=None,
                   help="fixed point: each signal's bound from the L1 norm (no overflow for "
                        "any input) or the L-infinity norm (sinusoids) (default: l1)")
    p.add_argument("--envelope", choices=ENVELOPES, default=None,
                   help="fixed point: bounds for any DSP input within the ADC range (adc; "
                        "rows that integrate from the closed loop) or for the closed loop "
                        "up to the largest sinusoidal rate and excitation without DAC "
                        "saturation (loop) (default: adc)")
    p.add_argument("--coefficients", choices=COEFFICIENTS, default=None,
                   help="fixed point: each coefficient its own exponent (term) or one per "
                        "row, a section's common Q format (row) (default: term)")
    p.add_argument("--adc-range-v", type=positive_float_arg("--adc-range-v"), default=None,
                   metavar="V", help="fixed point: the ADC's full scale +-V, the DSP inputs' "
                                     f"(default: {DEFAULT_ADC_RANGE_V:g})")


def add_export(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg export``."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--format", choices=["c"], default="c", help="the language (C99)")
    p.add_argument("--precision", choices=PRECISIONS, required=True,
                   help="arithmetic of the generated code")
    _add_scaling(p)
    p.add_argument("--out", metavar="DIR", required=True, help="the folder to write")
    add_allow_unstable(p)


def add_quantize(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg quantize``."""
    add_loop(p)
    add_digital(p, domain=None)
    _add_scaling(p)
    p.add_argument("--words", default=DEFAULT_WORDS, metavar="LOW:HIGH",
                   help=f"fixed-point word lengths, bits, 8 to 32 (default: {DEFAULT_WORDS})")
    p.add_argument("--frequency-hz", type=positive_float_arg("--frequency-hz"), default=1.0,
                   metavar="HZ", help="where the decoupling floors are read")
    p.add_argument("--max-coupling-loss-db", type=positive_float_arg("--max-coupling-loss-db"),
                   default=1.0, metavar="DB",
                   help="spec: largest loss of each decoupling floor against the exact DSP")
    p.add_argument("--max-noise-dph", type=positive_float_arg("--max-noise-dph"), default=0.1,
                   metavar="DPH", help="spec: largest roundoff noise at the rate output, "
                                       "deg/h/sqrt(Hz)")
    p.add_argument("--out", metavar="DIR", help="folder for quantize.csv, quantize.json and "
                                                 "quantize.png (default: print only)")
    p.add_argument("--format", choices=["text", "json"], default="text", help="output format")


def _words(text: str) -> tuple[int, ...]:
    try:
        low, high = (int(v) for v in text.split(":"))
    except ValueError:
        raise UsageError(f"mesg quantize: --words {text!r}: expected LOW:HIGH, e.g. 8:32") \
            from None
    if not 8 <= low <= high <= 32:
        raise UsageError(f"mesg quantize: --words {text!r}: expected 8 <= LOW <= HIGH <= 32")
    return tuple(range(low, high + 1))


def _scaling_args(args, fixed: bool) -> dict:
    given = {"--scaling": args.scaling, "--envelope": args.envelope,
             "--coefficients": args.coefficients, "--adc-range-v": args.adc_range_v}
    if not fixed:
        for option, value in given.items():
            if value is not None:
                raise refuse(args.command, option, f"sets the fixed-point scaling; "
                             f"--precision {args.precision} is floating point")
    return {"norm": args.scaling or "l1", "envelope": args.envelope or "adc",
            "coefficients": args.coefficients or "term",
            "adc_range_v": args.adc_range_v or DEFAULT_ADC_RANGE_V}


def export(args) -> None:
    """``mesg export``: C for the DSP side of the loop."""
    refuse_unused(args)
    fixed = args.precision in ("q31", "q15")
    scaling = _scaling_args(args, fixed)
    from dataclasses import replace

    from mesg.dsp.export import export_dsp, write_export
    from mesg.io.atomic import OutputFolder

    OutputFolder(args.out)  # its refusals (a missing parent, a foreign folder) come first
    loop = build_loop(args)
    options = replace(digital_options(args), adc_range_v=scaling["adc_range_v"])
    status = check_stability(args, loop, options)
    result = export_dsp(loop, args.precision, options, scaling["norm"], scaling["envelope"],
                        structure=args.structure, coefficients=scaling["coefficients"],
                        flag=status.flag)
    write_export(result, args.out)
    if result.quantized_radius is not None and result.quantized_radius >= 1.0:
        import sys

        from mesg.dsp.export import radius_text

        sys.stderr.write(f"mesg: warning: mesg export: with {args.precision} coefficients "
                         f"the closed loop is UNSTABLE (largest |z| "
                         f"{radius_text(result.quantized_radius)}); the code is written, "
                         "without an error bound: see mesg quantize for the word lengths "
                         "that hold\n")
    net = result.network
    lines = [f"mesg export: {args.precision} C for the {loop.options.configuration.value} "
             f"loop's DSP ({net.method.value}, {1 / net.period_s:g} Hz){status.flag} -> "
             f"{args.out}",
             f"  {len(net.states)} states, {len(net.rows)} rows, {net.multiply_adds} "
             f"multiply-adds per sample, {args.structure} sections"]
    if result.design is not None:
        sc = result.scaling
        lines.append(f"  scaling {sc.norm.value} over the {sc.envelope.value} envelope "
                     f"(ADC +-{sc.input_range_v:g} V; coefficients per "
                     f"{result.design.coefficients.value})")
        lines.append(f"  largest sinusoidal rate without DAC saturation at the worst "
                     f"frequency: {math.degrees(sc.rate_range):.4g} deg/s{_at(sc.rate_range_hz)}"
                     f" (excitation: {sc.excite_range_v * 1e3:.4g} mV"
                     f"{_at(sc.excite_range_hz)}); the closed-loop rows' bounds hold up to it")
        lines.append(f"  {constant_rates_text(result.constant)}")
        lines.append(f"  {'signal':34s} {'format':>8s} {'bound':>11s}  bound from")
        for row in result.design.rows:
            if row.target in net.node_names:
                origin = ("constant rates" if row.target in sc.constant_rate_rows
                          else "closed loop" if row.target in sc.closed_loop else "ADC range")
                lines.append(f"  {row.target:34s} {_q(row, args.precision):>8s} "
                             f"{row.bound:11.4g}  {origin}")
    if result.bound is not None and result.design is not None:
        worst = float(max(result.bound.total[-2:]))  # the DAC pair
        if worst > net.dac_limit:
            import sys

            sys.stderr.write(f"mesg: warning: mesg export: {args.precision} with the "
                             f"{result.scaling.envelope.value} envelope: the error bound at "
                             f"the DAC ({worst:.3g} V) exceeds its {net.dac_limit:g} V "
                             "limit, the formats are too coarse for this loop (small "
                             "signals round to nothing); try --envelope loop or q31\n")
    if result.bound is not None:
        from mesg.dsp.codegen import bound_rows

        b = result.bound
        constant = ("" if math.isnan(b.measuring_range_rad_s[0]) else
                    " or constant up to the measuring range")
        lines.append(f"  error against the exact DSP in closed loop, case rates within "
                     f"{math.degrees(b.rate_range):.4g} deg/s{constant} and excitations "
                     f"within {b.excite_range_v * 1e3:.4g} mV:")
        lines.append(f"  {'output':12s} {'coefficients':>13s} {'roundoff <=':>12s} "
                     f"{'roundoff sigma':>15s}  (V)")
        for name, c, r, sigma in bound_rows(b):
            lines.append(f"  {name:12s} {c:13.3e} {r:12.3e} {sigma:15.3e}")
    emit("\n".join(lines) + "\n")


def _at(frequency_hz: float) -> str:
    return "" if math.isnan(frequency_hz) else f" at {frequency_hz:.5g} Hz"


def constant_rates_text(constant) -> str:
    """Whether constant rates up to the measuring range fit the fixed-point words, in one
    line (:class:`mesg.dsp.scaling.ConstantRates`)."""
    if not constant.steady:
        return ("constant rates: the closed loop has a pole at z = 1 (no steady state "
                "under a constant rate), so no format holds them for ever")
    rx, ry = (math.degrees(v) for v in constant.range_rad_s)
    head = (f"constant rates up to the measuring range (the DAC's limit at DC: +-{rx:.5g} "
            f"deg/s about x, +-{ry:.5g} deg/s about y)")
    if constant.covered:
        row, fraction = constant.fullest
        return (f"{head}: covered, the formats hold them, every word both at once (the "
                f"fullest, {row}, at {100 * fraction:.3g} % of its format)")
    limits = [f"{row} saturates above {math.degrees(at):.4g} deg/s about {axis}"
              for at, row, axis in zip(constant.saturates_at_rad_s, constant.saturating_row,
                                       "xy", strict=True) if row]
    return (f"{head}: NOT covered: {', '.join(limits) or 'both at once overflow a word'} "
            "(a word saturates, never wraps)")


def _q(row, precision: str) -> str:
    from mesg.dsp.codegen import q_format

    return q_format(32 if precision == "q31" else 16, row.exponent)


def quantize(args) -> None:
    """``mesg quantize``: the loop against word length."""
    refuse_unused(args)
    words = _words(args.words)
    scaling = _scaling_args(args, fixed=True)
    from dataclasses import replace

    from mesg.dsp.arithmetic import Arithmetic
    from mesg.dsp.report import quantize_json, quantize_table, write_quantize
    from mesg.dsp.wordlength import shortest_meeting, word_length_study

    if args.out:
        from mesg.io.atomic import OutputFolder

        OutputFolder(args.out)  # its refusals come before the study
    loop = build_loop(args)
    options = replace(digital_options(args), adc_range_v=scaling["adc_range_v"])
    check_stability(args, loop, options)
    formats = [Arithmetic(True, 24)] + [Arithmetic(False, w) for w in words]
    study = word_length_study(loop, formats, args.frequency_hz, options, scaling["norm"],
                              scaling["envelope"], structure=args.structure,
                              coefficients=scaling["coefficients"])
    best = shortest_meeting(study, args.max_coupling_loss_db, args.max_noise_dph)
    specs = {"max_coupling_loss_db": args.max_coupling_loss_db,
             "max_noise_dph": args.max_noise_dph}
    if args.out:
        write_quantize(study, best, specs, args.out)
    if args.format == "json":
        emit(quantize_json(study, best, specs))
    else:
        # the table's heading, then the loop it studies
        heading, _, table = quantize_table(study, best, specs).partition("\n")
        emit(f"{heading}; of {loop_heading(loop, options)}\n{table}")
