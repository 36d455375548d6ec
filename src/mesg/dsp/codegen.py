"""C99 for the DSP side of the loop, generated from its :class:`~mesg.dsp.network.DspNetwork`.

:func:`generate` returns four files:

* ``mesg_dsp.h`` — the interface: ``mesg_state`` (the network's states, no dynamic
  memory), ``mesg_output``, ``mesg_reset``, ``mesg_step(state, adc_x, adc_y, out)`` once
  per sample and ``mesg_step_inputs`` with the DSP's other inputs (the excitation of the
  verification tests); the sample type and every signal's scale; in comments the
  precision, Q format per signal, the rounding, the loop, the sample rate and the
  parameter set the DSP was built from;
* ``mesg_dsp.c`` — straight-line code, one accumulation per row of the network, in its
  order; the DAC clamp; the coefficients as exact hexadecimal literals (floating point)
  or integer mantissas with their shifts (fixed point), each with its decimal value in a
  comment;
* ``mesg_host.c`` — a host-side adapter for testing and for the virtual bench (volts in
  and out as ``double``, codes converted with rounding and saturation); not for the
  target;
* ``mesg_dsp.json`` — the same facts for programs: precision, signals and their
  scales, the loop, the parameters.

The generated code is valid C99 that compiles with ``-std=c99 -Wall -Wextra -Werror
-pedantic`` and runs clean under ``-fsanitize=address,undefined`` (the tests check
both). Fixed point needs ``>>`` on negative values to be arithmetic (a static check
refuses a compiler where it is not; GCC and Clang define it so). Floating point should
be compiled without contraction into fused multiply-adds (``-ffp-contract=off``) for
results equal to mesg's bounds, which assume every product and sum rounded on its own.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mesg.dsp.arithmetic import Arithmetic, FixedDesign, Precision, arithmetic
from mesg.dsp.network import DspNetwork, Row, Structure
from mesg.errors import ConfigurationError

HEADER, SOURCE, HOST, MANIFEST = "mesg_dsp.h", "mesg_dsp.c", "mesg_host.c", "mesg_dsp.json"
FILES = (HEADER, SOURCE, HOST, MANIFEST)


@dataclass(frozen=True)
class ExportContext:
    """What the generated files say about where they came from (comments, manifest)."""

    loop: Mapping[str, object]
    parameters: Mapping[str, object]
    version: str
    scaling: Mapping[str, object]


def identifier(name: str) -> str:
    """A C identifier for a signal or state name."""
    text = re.sub(r"[^0-9A-Za-z_]", "_", name)
    return text if not text[0].isdigit() else f"s_{text}"


def _hex(value: float, single: bool) -> str:
    if single:
        value = float(np.float32(value))
        return f"{value.hex()}f" if value != 0.0 else "0.0f"
    return value.hex() if value != 0.0 else "0.0"


def _c_double(value: float) -> str:
    """A C double literal that reads back as ``value`` exactly (Python's shortest
    round-trip repr is valid C: 20000.0, 1e-05)."""
    return repr(float(value))


#: How the header names each structure.
_STRUCTURE_WORDS = {Structure.COUPLED: "coupled (modal) state-space form",
                    Structure.DIRECT: "direct form I (b0..b2, a1, a2)"}


#: What the standard loop's DSP outputs are (DESIGN section 1), for the header.
_MEANING = {"dac": "torquer command to the DAC (ud + k Kc pos), clamped to "
                   "+-MESG_DAC_LIMIT_V",
            "drive": "drive voltage Vd = Ka ud, the rate output before O",
            "rate_out": "rate output O Vd, the decoupled rate measurement"}


def q_format(word: int, exponent: int) -> str:
    """Qm.n of a ``word``-bit code with LSB 2^exponent (m may be negative)."""
    fraction = -exponent
    return f"Q{word - 1 - fraction}.{fraction}"


def _signal_types(arith: Arithmetic) -> tuple[str, str]:
    if arith.floating:
        return ("double", "double") if arith.bits == 53 else ("float", "float")
    return ("int32_t", "int64_t") if arith.bits == 32 else ("int16_t", "int64_t")


class _Names:
    """C expressions for the signals a row reads."""

    def __init__(self, network: DspNetwork):
        self.inputs = {name: f"in_{identifier(name)}" for name in network.inputs}
        self.states = {name: f"x[{i}]" for i, name in enumerate(network.states)}
        self.nodes = {r.target: f"n_{identifier(r.target)}" for r in network.nodes}
        self.next = {name: f"next[{i}]" for i, name in enumerate(network.states)}

    def read(self, name: str) -> str:
        for table in (self.inputs, self.states, self.nodes):
            if name in table:
                return table[name]
        raise ConfigurationError(f"codegen: row reads unknown signal {name!r}")

    def write(self, row: Row) -> str:
        return self.nodes.get(row.target) or self.next[row.target]


def _float_row(row: Row, names: _Names, single: bool) -> list[str]:
    target = names.write(row)
    if not row.sources:
        return [f"    {target} = {'0.0f' if single else '0.0'};"]
    lines = [f"    /* {row.target} */"]
    for j, (source, c) in enumerate(zip(row.sources, row.coefficients, strict=True)):
        term = f"({_hex(c, single)}) * {names.read(source)}"
        op = "=" if j == 0 else "+="
        lines.append(f"    acc {op} {term};  /* {c:.17g} */")
    lines.append(f"    {target} = acc;")
    return lines


def _fixed_row(row, names: _Names, word: int) -> list[str]:
    target = names.write(row)
    lines = [f"    /* {row.target}: {q_format(word, row.exponent)}, bound {row.bound:.6g} */"]
    if not any(row.mantissas):
        return lines + [f"    {target} = 0;"]
    first = True
    for source, mantissa, shift in zip(row.sources, row.mantissas, row.shifts, strict=True):
        if mantissa == 0:
            continue
        product = f"(int64_t){mantissa} * {names.read(source)}"
        if shift > 0:
            term = f"{product} * INT64_C({1 << shift})"
        elif shift < 0:
            term = f"({product}) >> {-shift}"
        else:
            term = product
        lines.append(f"    acc {'=' if first else '+='} {term};")
        first = False
    s = row.output_shift
    if s > 0:
        value = f"(acc + INT64_C({1 << (s - 1)})) >> {s}"
    elif s < 0:  # clamp first: a left shift of a sum past the word would overflow
        limit = ((1 << (word - 1)) - 1 >> -s) + 1
        value = (f"(acc > INT64_C({limit}) ? INT64_C({limit}) : acc < -INT64_C({limit}) ? "
                 f"-INT64_C({limit}) : acc) * INT64_C({1 << -s})")
    else:
        value = "acc"
    lines.append(f"    {target} = mesg_saturate({value});")
    return lines


def bound_rows(bound) -> list[tuple[str, float, float, float]]:
    """(output, coefficient part, roundoff worst case, roundoff sigma) of a bound, V."""
    from mesg.digital.model import Y_NAMES

    return [(name, float(bound.coefficient[i]), float(bound.roundoff.worst_case[i]),
             float(bound.roundoff.sigma[i])) for i, name in enumerate(Y_NAMES)]


def _header(network: DspNetwork, arith: Arithmetic, design: FixedDesign | None,
            context: ExportContext, bound=None) -> str:
    sample, _ = _signal_types(arith)
    rows = {r.target: r for r in design.rows} if design else {}
    extra = [n for n in network.inputs if n not in network.adc]
    lines = ["/* mesg_dsp.h -- the DSP side of a spinning-rotor gyro's rebalance loop.",
             f" * Generated by mesg {context.version}; do not edit: regenerate with",
             f" *   mesg export --format c --precision {arith.name} ...",
             " *",
             f" * Precision: {arith.name}. Sample rate: {1.0 / network.period_s:.17g} Hz "
             f"(call mesg_step once per sample).",
             f" * Discretisation: {network.method.value}, prewarp / match frequency "
             f"{network.prewarp_hz:.10g} Hz.",
             " * Structure: every SISO element of Gc, D and O as a cascade of first- and "
             "second-order",
             f" *   sections in {_STRUCTURE_WORDS[network.structure]}; one accumulation per "
             f"node and state; {network.multiply_adds} multiply-adds per sample.",
             " * Loop: " + json.dumps(dict(context.loop), sort_keys=True),
             " * Scaling: " + json.dumps(dict(context.scaling), sort_keys=True)]
    if design is not None:
        lines += [" * Fixed point: every signal a two's-complement code, value = code * LSB; "
                  "products exact,",
                  " *   summed in a 64-bit accumulator (every partial sum below 2^61 by the "
                  "norm bound);",
                  " *   rounding to nearest, ties toward +infinity; saturation, never wrap.",
                  f" *   Qm.n: a {arith.bits}-bit code with n fraction bits, LSB = 2^-n of "
                  "the signal's unit",
                  f" *   (V; m + n = {arith.bits - 1}; a negative n is an LSB above 1, "
                  "a negative m a signal below 1/2).",
                  f" *   DSP inputs: LSB = {design.input_lsb:.17g} V (full scale = the ADC "
                  f"range +-{design.input_range:g} V)."]
    else:
        lines += [" * Floating point: every product and sum rounded on its own "
                  "(compile with -ffp-contract=off);",
                  " *   every sample in volts (the MESG_LSB_* macros are 1)."]
    if bound is not None:
        lines += [f" * Error against the exact DSP in closed loop, for case rates within "
                  f"+-{bound.rate_range:.4g} rad/s and",
                  f" *   excitations within +-{bound.excite_range_v:.4g} V (the largest "
                  "sinusoids without DAC saturation)"
                  + _constant_rates_clause(bound) + ", per output, V:",
                  " *   coefficient quantisation <= C, roundoff <= R (guaranteed), "
                  "roundoff sigma S (white-noise model):"]
        for name, c, r, sigma in bound_rows(bound):
            lines.append(f" *   {name:12s} C {c:.3e}  R {r:.3e}  S {sigma:.3e}")
    lines += [" * Parameter set the DSP was designed from (the nominal set):"]
    for section, values in context.parameters.items():
        lines.append(f" *   [{section}] " + ", ".join(f"{k} = {v}" for k, v in values.items()))
    lines += [" * Coefficients, row by row in evaluation order (x[i] the state of mesg_state,",
              " * x[i]' its next value; decimal to 10 digits; the exact values, and the",
              " * fixed-point mantissas and shifts, are in mesg_dsp.c"
              + ("; each row's Q format in brackets" if design is not None else "") + "):"]
    index = {name: f"x[{i}]" for i, name in enumerate(network.states)}
    for row in network.rows:
        target = f"{index[row.target]}'" if row.target in index else row.target
        if design is not None:
            target += f" ({q_format(arith.bits, rows[row.target].exponent)})"
        terms = " + ".join(f"{c:.10g} {index.get(src, src)}"
                           for src, c in zip(row.sources, row.coefficients, strict=True))
        lines.append(f" *   {target} = {terms or '0'}")
    lines += [" */", "#ifndef MESG_DSP_H", "#define MESG_DSP_H", "", "#include <stdint.h>", "",
              f"#define MESG_PRECISION \"{arith.name}\"",
              f"#define MESG_FIXED_POINT {0 if arith.floating else 1}",
              f"#define MESG_SAMPLE_RATE_HZ {_c_double(1.0 / network.period_s)}",
              f"#define MESG_N_STATES {max(1, len(network.states))}",
              f"#define MESG_DAC_LIMIT_V {_c_double(network.dac_limit)}", "",
              f"typedef {sample} mesg_sample;", "",
              "/* The loop's memory: the states of the sections (see mesg_dsp.c). */",
              "typedef struct {", "    mesg_sample x[MESG_N_STATES];", "} mesg_state;", "",
              "typedef struct {"]
    for name in network.outputs:
        what = _MEANING.get(name[:-2], "recorded output") if name not in network.dac else \
            _MEANING["dac"]
        fmt = f", {q_format(arith.bits, rows[name].exponent)}" if design else ", V"
        lines.append(f"    mesg_sample {identifier(name)};  /* {what}{fmt} */")
    lines += ["    unsigned saturated;  /* bit i set: DAC channel i clamped this sample */",
              "} mesg_output;", ""]
    lines.append("/* Volts per code (floating point: 1, the samples are volts). */")
    lines.append(f"#define MESG_LSB_INPUT_V "
                 f"{_c_double(design.input_lsb if design else 1.0)}")
    for name in network.outputs:
        lines.append(f"#define MESG_LSB_{identifier(name).upper()}_V "
                     f"{_c_double(2.0 ** rows[name].exponent if design else 1.0)}")
    lines.append("/* The DAC clamp, in each DAC output's codes (volts in floating point). */")
    for name in network.dac:
        limit = design.dac_code_limit[name] if design else _c_double(network.dac_limit)
        lines.append(f"#define MESG_DAC_LIMIT_{identifier(name).upper()} {limit}")
    lines.append("")
    adc = ", ".join(f"mesg_sample {a}" for a in ("adc_x", "adc_y"))
    others = "".join(f", mesg_sample {identifier(n)}" for n in extra)
    lines += ["/* Zero the loop's memory (at power-up and before a new run). */",
              "void mesg_reset(mesg_state *state);", "",
              f"/* One sample: the ADC readings ({', '.join(network.adc)}) in, the DAC "
              "command and the",
              " * recorded outputs out; the other DSP inputs held at zero. */",
              f"void mesg_step(mesg_state *state, {adc}, mesg_output *out);", "",
              f"/* One sample with the DSP's other inputs ({', '.join(extra) or 'none'}). */",
              f"void mesg_step_inputs(mesg_state *state, {adc}{others}, mesg_output *out);",
              "", "#endif /* MESG_DSP_H */", ""]
    return "\n".join(lines)


def _source(network: DspNetwork, arith: Arithmetic, design: FixedDesign | None) -> str:
    _, accumulator = _signal_types(arith)
    names = _Names(network)
    extra = [n for n in network.inputs if n not in network.adc]
    lines = ["/* mesg_dsp.c -- generated by mesg; see mesg_dsp.h. */", "",
             '#include "mesg_dsp.h"', ""]
    if design is not None:
        top = (1 << (arith.bits - 1)) - 1
        lines += ["/* Fixed point shifts negative values right: require an arithmetic shift. */",
                  "typedef char mesg_requires_arithmetic_shift[((-1 >> 1) == -1) ? 1 : -1];",
                  "",
                  f"static mesg_sample mesg_saturate({accumulator} v)", "{",
                  f"    if (v > {top}) return {top};",
                  f"    if (v < -{top}) return -{top};",
                  "    return (mesg_sample)v;", "}", ""]
    lines += ["void mesg_reset(mesg_state *state)", "{", "    int i;",
              "    for (i = 0; i < MESG_N_STATES; ++i) state->x[i] = 0;", "}", ""]
    inputs = ", ".join(f"mesg_sample {names.inputs[n]}" for n in network.inputs)
    lines += [f"void mesg_step_inputs(mesg_state *state, {inputs}, mesg_output *out)", "{",
              "    const mesg_sample *x = state->x;",
              "    mesg_sample next[MESG_N_STATES];", f"    {accumulator} acc;",
              "    unsigned saturated = 0;", "    int i;"]
    for r in network.nodes:
        lines.append(f"    mesg_sample {names.nodes[r.target]};")
    read = {s for r in network.rows for s in r.sources}
    lines += ["    (void)x;"] + [f"    (void){names.inputs[n]};" for n in network.inputs
                                 if n not in read]
    rows = design.rows if design is not None else network.rows
    lines.append("")
    for row in rows:
        if design is not None:
            lines += _fixed_row(row, names, arith.bits)
        else:
            lines += _float_row(row, names, arith.bits == 24)
    if not network.states:
        lines.append("    next[0] = 0;")
    lines += ["    for (i = 0; i < MESG_N_STATES; ++i) state->x[i] = next[i];"]
    for bit, name in enumerate(network.dac):
        node = names.nodes[name]
        if design is not None:
            limit = str(design.dac_code_limit[name])
        else:
            limit = _hex(network.dac_limit, arith.bits == 24)
        field = identifier(name)
        flag = f"saturated |= {1 << bit}u;"
        lines += [f"    if ({node} > {limit}) {{ out->{field} = {limit}; {flag} }}",
                  f"    else if ({node} < -{limit}) {{ out->{field} = -{limit}; {flag} }}",
                  f"    else out->{field} = {node};"]
    for name in network.outputs:
        if name not in network.dac:
            lines.append(f"    out->{identifier(name)} = {names.nodes[name]};")
    lines += ["    out->saturated = saturated;", "}", ""]
    zeros = "".join(", 0" for _ in extra)
    lines += ["void mesg_step(mesg_state *state, mesg_sample adc_x, mesg_sample adc_y, "
              "mesg_output *out)", "{", f"    mesg_step_inputs(state, adc_x, adc_y{zeros}, out);",
              "}", ""]
    return "\n".join(lines)


def _host(network: DspNetwork, arith: Arithmetic, design: FixedDesign | None) -> str:
    """Volts in, volts out: the adapter the tests and the virtual bench call."""
    sample, _ = _signal_types(arith)
    lines = ["/* mesg_host.c -- host-side adapter (double volts in and out) for tests and the",
             " * virtual bench; generated by mesg. Not for the target. */", "",
             '#include "mesg_dsp.h"', "", "#include <math.h>", "#include <stddef.h>", "",
             "size_t mesg_host_state_size(void) { return sizeof(mesg_state); }", "",
             "void mesg_host_reset(void *state) { mesg_reset((mesg_state *)state); }", ""]
    if design is not None:
        top = (1 << (arith.bits - 1)) - 1
        lines += ["static mesg_sample mesg_host_code(double volts)", "{",
                  "    double code = floor(volts / MESG_LSB_INPUT_V + 0.5);",
                  "    if (code != code) return 0;  /* NaN: no reading (the cast would be "
                  "undefined) */",
                  f"    if (code > {top}.0) return {top};",
                  f"    if (code < -{top}.0) return -{top};",
                  "    return (mesg_sample)code;", "}", ""]
        convert = "mesg_host_code"
    else:
        convert = f"({sample})"
    args = ", ".join(f"{convert}(in[{i}])" for i in range(len(network.inputs)))
    lines += [f"/* in: {', '.join(network.inputs)} (V); out: "
              f"{', '.join(network.outputs)} (V), then the saturation bits. */",
              "void mesg_host_step(void *state, const double *in, double *out)", "{",
              "    mesg_output o;",
              f"    mesg_step_inputs((mesg_state *)state, {args}, &o);"]
    for i, name in enumerate(network.outputs):
        field = identifier(name)
        scale = f" * MESG_LSB_{field.upper()}_V" if design is not None else ""
        lines.append(f"    out[{i}] = (double)o.{field}{scale};")
    lines += [f"    out[{len(network.outputs)}] = (double)o.saturated;", "}", ""]
    return "\n".join(lines)


def _manifest(network: DspNetwork, arith: Arithmetic, design: FixedDesign | None,
              context: ExportContext, bound=None) -> str:
    rows = {r.target: r for r in design.rows} if design else {}
    signals = {}
    for row in network.rows:
        signals[row.target] = ({"lsb_v": 2.0 ** rows[row.target].exponent,
                                "q_format": q_format(arith.bits, rows[row.target].exponent),
                                "bound": rows[row.target].bound}
                               if design else {"lsb_v": 1.0})
        if row.target in network.states:
            signals[row.target]["state_index"] = network.states.index(row.target)
    data = {"format": "mesg-dsp-export", "version": 1, "generator": f"mesg {context.version}",
            "precision": arith.name, "sample_rate_hz": 1.0 / network.period_s,
            "method": network.method.value, "prewarp_hz": network.prewarp_hz,
            "dac_limit_v": network.dac_limit, "inputs": list(network.inputs),
            "adc": list(network.adc), "outputs": list(network.outputs),
            "dac": list(network.dac), "states": len(network.states),
            "multiply_adds": network.multiply_adds, "signals": signals,
            "input_lsb_v": design.input_lsb if design else None,
            "loop": dict(context.loop), "scaling": dict(context.scaling),
            "parameters": dict(context.parameters),
            "error_bound_v": None if bound is None else {
                "rate_within_rad_s": bound.rate_range,
                "excitation_within_v": bound.excite_range_v,
                "constant_rates_within_rad_s": [
                    None if math.isnan(v) else v for v in bound.measuring_range_rad_s],
                "outputs": {name: {"coefficient": c, "roundoff": r, "roundoff_sigma": sd}
                            for name, c, r, sd in bound_rows(bound)}}}
    return json.dumps(data, indent=2, sort_keys=True, allow_nan=False) + "\n"


def _constant_rates_clause(bound) -> str:
    """" and constant rates within +-x, +-y rad/s about x, y (the measuring range)" when
    the bound covers them, else ""."""
    rx, ry = bound.measuring_range_rad_s
    if math.isnan(rx):
        return ""
    return (f" and constant rates within +-{rx:.4g}, +-{ry:.4g} rad/s about x, y (the "
            "measuring range)")


def generate(network: DspNetwork, precision: Precision | str, context: ExportContext,
             design: FixedDesign | None = None, bound=None) -> dict[str, str]:
    """The exported files for one precision.

    Parameters
    ----------
    network : DspNetwork
    precision : Precision or str
    context : ExportContext
    design : FixedDesign, optional
        Required for ``q31`` and ``q15`` (the formats and integer coefficients).
    bound : mesg.dsp.bounds.ImplementationBound, optional
        The error bound against the exact DSP, written into the header and manifest.

    Returns
    -------
    dict of str to str
        File name -> text, for :data:`FILES`.
    """
    arith = arithmetic(precision)
    if not arith.floating and (design is None or design.word != arith.bits):
        raise ConfigurationError(f"precision {arith.name}: needs its fixed-point design")
    if arith.floating:
        design = None
    for value in (network.dac_limit, network.period_s, network.prewarp_hz):
        if not math.isfinite(value):
            raise ConfigurationError(f"codegen: a non-finite loop constant {value!r}")
    if not all(math.isfinite(c) for r in network.rows for c in r.coefficients):
        raise ConfigurationError("codegen: a non-finite coefficient; the design is broken")
    return {HEADER: _header(network, arith, design, context, bound),
            SOURCE: _source(network, arith, design),
            HOST: _host(network, arith, design),
            MANIFEST: _manifest(network, arith, design, context, bound)}
