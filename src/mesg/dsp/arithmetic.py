"""Precisions, Q formats and coefficient quantisation of a :class:`~mesg.dsp.network.DspNetwork`.

Floating point (``float64``, ``float32``, or any significand length for the word-length
study): coefficients rounded to nearest in that format, every row evaluated in it.

Fixed point (``q31``, ``q15``, or any word length W from 8 to 32), one rule for every
row of the network:

* every signal (node, state) is a W-bit two's-complement code V with its own binary
  point: value = V 2^e, e = ceil(log2(B / (2^(W-1) - 1))) from the row's bound B
  (:mod:`mesg.dsp.scaling`), so no value within its bound saturates; the DSP inputs
  (ADC and excitation) are codes with full scale = the ADC range, LSB = range / 2^(W-1);
* each term's coefficient, per code of its source (c times the source's LSB), is a
  W-bit mantissa C with its own exponent g (best precision: 2^(W-2) <= |C| < 2^(W-1));
* a row sums the exact products C_j V_j (at most 2W - 2 bits) in a 64-bit accumulator
  whose LSB 2^L is the finest product's when the sum's bound allows, else as fine as
  keeps every partial sum below 2^61 (then the finer products are shifted right,
  truncating — counted in the error bound); the proof is the bound itself:
  sum_j |c_j| B_j <= 2^(61 + L). A saturated code is at most twice its signal's
  bound (e = ceil(...)), so even past the bounds a partial sum stays below 2^62: no
  signed overflow for any input;
* the sum is rounded to the row's format to nearest, ties toward +infinity (add half an
  LSB, arithmetic shift right), and **saturated** to +-(2^(W-1) - 1), never wrapped;
* the DAC output is the command clamped to the largest code within +-dac_limit.

:class:`FixedRow` holds one row's integers; :func:`fixed_design` all of them;
:func:`quantized_network` the network with the coefficients the implementation
actually applies (for the closed-loop analyses of :mod:`mesg.dsp.wordlength` and the
error bound of :mod:`mesg.dsp.bounds`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mesg.dsp.network import DspNetwork
from mesg.errors import ConfigurationError

#: Partial sums stay below 2^(ACCUMULATOR_BITS - 1) in the 64-bit accumulator for
#: values within their bounds, below 2^ACCUMULATOR_BITS for any codes (saturated ones
#: are at most twice a bound), with a guard bit for the rounding offset and the sign.
ACCUMULATOR_BITS = 62


class Precision(enum.StrEnum):
    """The precisions ``mesg export`` generates C for."""

    FLOAT64 = "float64"
    FLOAT32 = "float32"
    Q31 = "q31"
    Q15 = "q15"


class CoefficientScaling(enum.StrEnum):
    """How fixed-point coefficients get their binary point."""

    TERM = "term"   # each coefficient its own exponent (best precision)
    ROW = "row"     # one exponent per row, set by its largest coefficient (a section's
                    # common Q format, as CMSIS-DSP's biquads): small ones lose bits


@dataclass(frozen=True)
class Arithmetic:
    """A number format: ``floating`` with ``bits`` significand bits, or ``fixed`` with a
    ``bits``-bit word."""

    floating: bool
    bits: int

    def __post_init__(self) -> None:
        low, high = (8, 53) if self.floating else (8, 32)  # a float64 model: p <= 53
        if not (isinstance(self.bits, int) and low <= self.bits <= high):
            kind = "significand" if self.floating else "word"
            raise ConfigurationError(f"{kind} length {self.bits!r}: expected an integer "
                                     f"{low} to {high}")

    @property
    def name(self) -> str:
        if self.floating:
            return {53: "float64", 24: "float32"}.get(self.bits, f"float(p={self.bits})")
        return {32: "q31", 16: "q15"}.get(self.bits, f"fixed{self.bits}")

    @property
    def unit_roundoff(self) -> float:
        """u = 2^-p (floating point)."""
        return 2.0 ** -self.bits

    @property
    def max_code(self) -> int:
        """2^(W-1) - 1 (fixed point)."""
        return (1 << (self.bits - 1)) - 1


def arithmetic(precision: Precision | str) -> Arithmetic:
    """The :class:`Arithmetic` of an exported precision."""
    try:
        precision = Precision(precision)
    except ValueError:
        raise ConfigurationError(f"precision {precision!r}: expected one of "
                                 f"{', '.join(p.value for p in Precision)}") from None
    return {Precision.FLOAT64: Arithmetic(True, 53), Precision.FLOAT32: Arithmetic(True, 24),
            Precision.Q31: Arithmetic(False, 32), Precision.Q15: Arithmetic(False, 16)}[precision]


def round_significand(value: float, bits: int) -> float:
    """``value`` rounded to nearest (ties to even) with a ``bits``-bit significand."""
    if bits == 53 or value == 0.0 or not math.isfinite(value):
        return float(value)
    if bits == 24:
        return float(np.float32(value))
    mantissa, exponent = math.frexp(value)
    return math.ldexp(round(mantissa * 2.0**bits), exponent - bits)


def signal_exponent(bound: float, word: int) -> int:
    """e such that |value| <= bound fits in a ``word``-bit code with LSB 2^e."""
    max_code = (1 << (word - 1)) - 1
    if not (math.isfinite(bound) and bound > 0):
        raise ConfigurationError(f"signal bound {bound!r}: a fixed-point format needs a finite "
                                 "bound > 0")
    return math.ceil(math.log2(bound / max_code))


def _mantissa(value: float, word: int) -> tuple[int, int]:
    """(C, g) with value ~ C 2^g, 2^(W-2) <= |C| <= 2^(W-1) - 1 (0 -> (0, 0))."""
    if value == 0.0:
        return 0, 0
    g = math.floor(math.log2(abs(value))) - (word - 2)
    code = round(value / 2.0**g)
    if abs(code) > (1 << (word - 1)) - 1:  # rounded up to 2^(W-1): one more exponent
        g += 1
        code = round(value / 2.0**g)
    return int(code), g


@dataclass(frozen=True)
class FixedRow:
    """One row in fixed point: ``target`` code = sat(round(sum_j C_j V_j 2^(g_j - L)
    / 2^(e - L)))."""

    target: str
    sources: tuple[str, ...]
    mantissas: tuple[int, ...]
    exponents: tuple[int, ...]      # g_j
    accumulator_exponent: int       # L
    exponent: int                   # e of the target
    bound: float                    # the target's bound, real units
    truncated_terms: int            # terms shifted right into the accumulator

    @property
    def shifts(self) -> tuple[int, ...]:
        """g_j - L per term (>= 0: exact; < 0: truncated)."""
        return tuple(g - self.accumulator_exponent for g in self.exponents)

    @property
    def output_shift(self) -> int:
        """e - L: the rounding right shift (<= 0: exact, a left shift)."""
        return self.exponent - self.accumulator_exponent

    def error_bound(self) -> float:
        """Largest |implemented - exact sum of the implemented products|, real units."""
        rounding = 2.0 ** (self.exponent - 1) if self.output_shift > 0 else 0.0
        return rounding + self.truncated_terms * 2.0**self.accumulator_exponent


@dataclass(frozen=True)
class FixedDesign:
    """A network in one fixed-point word length.

    Attributes
    ----------
    word : int
    rows : tuple of FixedRow
        In :attr:`DspNetwork.rows` order.
    input_lsb : float
        LSB of every DSP input code (ADC and excitation), V: range / 2^(W-1).
    input_range : float
        The ADC range the inputs' full scale equals, V.
    dac_code_limit : dict of str to int
        The DAC clamp per DAC node, codes.
    """

    word: int
    rows: tuple[FixedRow, ...]
    input_lsb: float
    input_range: float
    dac_code_limit: Mapping[str, int]
    coefficients: CoefficientScaling = CoefficientScaling.TERM

    def row(self, target: str) -> FixedRow:
        return next(r for r in self.rows if r.target == target)

    def lsb(self, signal: str) -> float:
        """The real value of one code of ``signal`` (an input, node or state)."""
        for r in self.rows:
            if r.target == signal:
                return 2.0**r.exponent
        return self.input_lsb


def fixed_design(network: DspNetwork, bounds: Mapping[str, float], word: int,
                 input_range_v: float,
                 coefficients: CoefficientScaling | str = CoefficientScaling.TERM
                 ) -> FixedDesign:
    """The fixed-point implementation of ``network`` in ``word``-bit codes.

    Parameters
    ----------
    network : DspNetwork
    bounds : mapping of str to float
        The bound of every row target, real units (:func:`mesg.dsp.scaling.row_bounds`).
    word : int
        8 to 32.
    input_range_v : float
        The ADC range: the DSP inputs' full scale.
    coefficients : CoefficientScaling or str
        ``term`` (each coefficient its own exponent) or ``row`` (one per row).

    Returns
    -------
    FixedDesign
    """
    Arithmetic(False, word)
    try:
        coefficients = CoefficientScaling(coefficients)
    except ValueError:
        raise ConfigurationError(f"coefficient scaling {coefficients!r}: expected one of "
                                 f"{', '.join(c.value for c in CoefficientScaling)}") from None
    max_code = (1 << (word - 1)) - 1
    input_lsb = input_range_v / 2.0 ** (word - 1)
    # A row without terms (k = 0's stiffness compensation) is identically zero: any
    # format holds it.
    exponent = {r.target: signal_exponent(bounds[r.target], word) if r.sources else 0
                for r in network.rows}

    def lsb(name: str) -> float:
        return 2.0 ** exponent[name] if name in exponent else input_lsb

    def bound(name: str) -> float:
        return bounds[name] if name in exponent else input_lsb * max_code

    rows = []
    for row in network.rows:
        values = [c * lsb(s) for s, c in zip(row.sources, row.coefficients, strict=True)]
        if coefficients is CoefficientScaling.ROW and any(values):
            g = _mantissa(max(values, key=abs), word)[1]
            parts = [(int(round(v / 2.0**g)), g) for v in values]
        else:
            parts = [_mantissa(v, word) for v in values]
        exps = tuple(g for _, g in parts)
        total = sum(abs(m) * 2.0**g / lsb(s) * bound(s)
                    for (m, g), s in zip(parts, row.sources, strict=True))
        finest = min((g for m, g in parts if m != 0), default=exponent[row.target])
        needed = math.ceil(math.log2(total)) - ACCUMULATOR_BITS + 1 if total > 0 else finest
        L = max(finest, needed)
        truncated = sum(1 for m, g in parts if m != 0 and g < L)
        # A product (below 2^62) shifted right by 62 bits or more is below one
        # accumulator LSB: dropped (0, still counted as truncated, whose bound is that
        # LSB), not shifted by its word's width or more (undefined in C).
        parts = [(0, g) if g - L <= -ACCUMULATOR_BITS else (m, g) for m, g in parts]
        mantissas = tuple(m for m, _ in parts)
        rows.append(FixedRow(row.target, row.sources, mantissas, exps, L, exponent[row.target],
                             bounds[row.target], truncated))
    dac_limit = {name: min(max_code, math.floor(network.dac_limit / 2.0 ** exponent[name]))
                 for name in network.dac}
    return FixedDesign(word, tuple(rows), input_lsb, input_range_v, dac_limit, coefficients)


def quantized_network(network: DspNetwork, arith: Arithmetic,
                      design: FixedDesign | None = None) -> DspNetwork:
    """``network`` with the coefficients ``arith`` actually applies.

    Floating point: each coefficient rounded to its significand. Fixed point (``design``
    required): C_j 2^g_j / LSB(source_j), the value a code of the source contributes
    divided back by the source's LSB.
    """
    if arith.floating:
        return network.with_coefficients([[round_significand(c, arith.bits)
                                           for c in r.coefficients] for r in network.rows])
    if design is None or design.word != arith.bits:
        raise ConfigurationError("quantized_network: fixed point needs the FixedDesign of "
                                 "the same word length")
    return network.with_coefficients([[m * 2.0**g / design.lsb(s)
                                       for m, g, s in zip(r.mantissas, r.exponents, r.sources,
                                                          strict=True)]
                                      for r in design.rows])
