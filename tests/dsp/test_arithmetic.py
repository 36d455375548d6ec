"""Number formats and the fixed-point design of mesg.dsp.arithmetic, by their invariants,
on the row bounds of Table 1's full loop and its inner-decoupler loop (seed D):

* every mantissa fits its word; with per-term exponents each is normalised
  (2^(W-2) <= |C| <= 2^(W-1) - 1) and the coefficient's relative error is at most
  2^-(W-1); with one exponent per row, the row's largest term is normalised;
* the accumulator proof: sum_j |C_j| 2^(g_j - L) max|V_j| < 2^62 for every row, and
  L is the finest exponent that allows it (the truncated terms are exactly the finer
  ones);
* every signal's bound fits its format, one exponent tighter would not;
* ``FixedRow.error_bound`` against an integer emulation of the row (products,
  arithmetic right shifts, round half up) over random codes;
* ``quantized_network`` applies C 2^g / LSB(source) (fixed) or the rounded
  significand (floating), and keeps D's integrator at exactly 1.0 in every format;
* ``round_significand`` equals numpy's float32 (p = 24) and float16 (p = 11) casts and
  rounds to nearest, ties to even, for any p;
* bad word lengths, precisions and coefficient modes raise ConfigurationError.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from support.table1 import table1_loop

from mesg.digital.model import DigitalOptions
from mesg.dsp.arithmetic import (
    ACCUMULATOR_BITS,
    Arithmetic,
    Precision,
    arithmetic,
    fixed_design,
    quantized_network,
    round_significand,
    signal_exponent,
)
from mesg.dsp.network import dsp_network
from mesg.dsp.scaling import row_bounds
from mesg.errors import ConfigurationError

WORDS = (8, 16, 24, 32)
RANGE_V = 10.0
INTEGRATORS = ("inner.ud_x.u_y.1", "inner.ud_y.u_x.1")


@pytest.fixture(scope="module", params=["full", "inner"])
def scaled(request):
    """(network, bounds) of a Table 1 loop with the seed's D (row_bounds: ~2-4 s)."""
    loop = table1_loop(request.param, inner="seed")
    network = dsp_network(loop, DigitalOptions())
    scaling = row_bounds(loop, network, input_range_v=RANGE_V)
    assert set(scaling.bounds) == {r.target for r in network.rows}
    return network, dict(scaling.bounds)


def _max_code(word: int) -> int:
    return (1 << (word - 1)) - 1


def _source_codes(design, bounds, source: str) -> int:
    """The largest |code| a source takes within its bound."""
    if source in bounds:
        return math.floor(bounds[source] / design.lsb(source))
    return _max_code(design.word)


@pytest.mark.parametrize("word", WORDS)
def test_term_mantissas_are_normalised(scaled, word):
    network, bounds = scaled
    design = fixed_design(network, bounds, word, RANGE_V)
    assert design.word == word and design.coefficients.value == "term"
    assert [r.target for r in design.rows] == [r.target for r in network.rows]
    top = _max_code(word)
    worst = 0.0
    for row, fixed in zip(network.rows, design.rows, strict=True):
        assert fixed.sources == row.sources
        assert design.row(row.target) is fixed
        for c, m, g, s in zip(row.coefficients, fixed.mantissas, fixed.exponents, row.sources,
                              strict=True):
            assert isinstance(m, int) and isinstance(g, int)
            assert 2 ** (word - 2) <= abs(m) <= top, (row.target, s, m)
            value = c * design.lsb(s)  # the coefficient per code of its source
            assert math.copysign(1.0, m) == math.copysign(1.0, value)
            error = abs(m * 2.0**g - value) / abs(value)
            worst = max(worst, error)
    assert worst <= 2.0 ** -(word - 1)
    assert worst > 2.0 ** -(word + 3)  # a real rounding, not an exact copy


@pytest.mark.parametrize("word", WORDS)
def test_row_mode_shares_one_exponent_per_row(scaled, word):
    network, bounds = scaled
    design = fixed_design(network, bounds, word, RANGE_V, coefficients="row")
    assert design.coefficients.value == "row"
    top = _max_code(word)
    lost = 0
    for row, fixed in zip(network.rows, design.rows, strict=True):
        assert len(set(fixed.exponents)) == 1, row.target
        g = fixed.exponents[0]
        values = [c * design.lsb(s) for c, s in zip(row.coefficients, row.sources, strict=True)]
        largest = max(range(len(values)), key=lambda j: abs(values[j]))
        assert 2 ** (word - 2) <= abs(fixed.mantissas[largest]) <= top
        for m, v in zip(fixed.mantissas, values, strict=True):
            assert abs(m) <= top
            assert abs(m * 2.0**g - v) <= 2.0 ** (g - 1) * (1 + 1e-12)  # nearest at 2^g
            lost += m == 0
    if word == 8 and "rate_out_x" in bounds:  # the full loop's O rows: small terms lost
        assert lost > 0


@pytest.mark.parametrize("mode", ["term", "row"])
@pytest.mark.parametrize("word", WORDS)
def test_accumulator_never_overflows(scaled, word, mode):
    """The proof in the design: every partial sum of |C_j V_j| 2^(g_j - L) over codes
    within their bounds stays below 2^62, and L is as fine as that allows."""
    network, bounds = scaled
    design = fixed_design(network, bounds, word, RANGE_V, coefficients=mode)
    limit = 2.0**ACCUMULATOR_BITS
    for fixed in design.rows:
        L = fixed.accumulator_exponent
        total = sum(abs(m) * 2.0 ** (g - L) * (bounds[s] / design.lsb(s) if s in bounds
                                                else _max_code(word))
                    for m, g, s in zip(fixed.mantissas, fixed.exponents, fixed.sources,
                                       strict=True))
        assert total < limit, fixed.target
        # The integer worst case: every code at its largest, signed with its mantissa.
        acc = 0
        for m, s, shift in zip(fixed.mantissas, fixed.sources, fixed.shifts, strict=True):
            product = abs(m) * _source_codes(design, bounds, s)
            acc += product << shift if shift >= 0 else product >> -shift
            assert acc < 1 << ACCUMULATOR_BITS
        nonzero = [g for m, g in zip(fixed.mantissas, fixed.exponents, strict=True) if m]
        assert fixed.truncated_terms == sum(1 for g in nonzero if g < L)
        if nonzero:
            finest = min(nonzero)
            assert L >= finest
            if L > finest:  # coarser than the finest product only as far as needed
                # (within a bit: the design keeps the sum <= 2^61)
                assert 4.0 * total > limit, fixed.target
        assert fixed.shifts == tuple(g - L for g in fixed.exponents)
        assert fixed.output_shift == fixed.exponent - L


@pytest.mark.parametrize("word", WORDS)
def test_every_bound_fits_its_format(scaled, word):
    network, bounds = scaled
    design = fixed_design(network, bounds, word, RANGE_V)
    top = _max_code(word)
    for fixed in design.rows:
        e, bound = fixed.exponent, fixed.bound
        assert bound == bounds[fixed.target]
        assert bound <= top * 2.0**e
        assert bound > top * 2.0 ** (e - 1)  # the tightest format
        assert e == signal_exponent(bound, word)
        assert design.lsb(fixed.target) == 2.0**e
    assert design.input_lsb == RANGE_V / 2.0 ** (word - 1)
    assert design.input_range == RANGE_V
    for name in network.inputs:
        assert design.lsb(name) == design.input_lsb
    for name in network.dac:  # the largest code within the DAC limit
        code, lsb = design.dac_code_limit[name], design.lsb(name)
        assert 0 < code <= top
        assert code * lsb <= network.dac_limit
        assert code == top or (code + 1) * lsb > network.dac_limit


def _emulate(fixed, codes) -> int:
    """The row in integers: products shifted into the accumulator (arithmetic shifts),
    rounded to the target's format (add half, shift right); no saturation."""
    acc = 0
    for m, v, shift in zip(fixed.mantissas, codes, fixed.shifts, strict=True):
        product = m * v
        acc += product << shift if shift >= 0 else product >> -shift
    out = fixed.output_shift
    if out > 0:
        return (acc + (1 << (out - 1))) >> out
    return acc << -out


@pytest.mark.parametrize("word", [16, 32])
def test_error_bound_holds_for_the_integer_row(scaled, word):
    network, bounds = scaled
    design = fixed_design(network, bounds, word, RANGE_V)
    rng = np.random.default_rng(word)
    tight = 0.0
    for fixed in design.rows:
        L, e = fixed.accumulator_exponent, fixed.exponent
        expected = (2.0 ** (e - 1) if e > L else 0.0) + fixed.truncated_terms * 2.0**L
        assert fixed.error_bound() == expected
        top = [_source_codes(design, bounds, s) for s in fixed.sources]
        for _ in range(60):
            codes = [int(rng.integers(-t, t + 1)) for t in top]
            exact = sum(Fraction(m * v) * Fraction(2) ** g
                        for m, v, g in zip(fixed.mantissas, codes, fixed.exponents,
                                           strict=True))
            implemented = Fraction(_emulate(fixed, codes)) * Fraction(2) ** e
            error = abs(implemented - exact)
            assert error <= Fraction(fixed.error_bound()), fixed.target
            if fixed.error_bound() > 0:
                tight = max(tight, float(error) / fixed.error_bound())
    assert tight > 0.5  # the bound is reached to within a factor 2 somewhere


@pytest.mark.parametrize("word", WORDS)
def test_quantized_network_applies_the_mantissas(scaled, word):
    network, bounds = scaled
    for mode in ("term", "row"):
        design = fixed_design(network, bounds, word, RANGE_V, coefficients=mode)
        quantized = quantized_network(network, Arithmetic(False, word), design)
        assert quantized.states == network.states
        for row, fixed, q in zip(network.rows, design.rows, quantized.rows, strict=True):
            assert q.target == row.target and q.sources == row.sources
            for m, g, s, c_q, c in zip(fixed.mantissas, fixed.exponents, fixed.sources,
                                       q.coefficients, row.coefficients, strict=True):
                assert c_q == m * 2.0**g / design.lsb(s)
                if mode == "term":
                    assert abs(c_q - c) <= 2.0 ** -(word - 1) * abs(c)
        # The integrator's 1 is exact in every word with per-term exponents; with one
        # exponent per row only from 10 bits: its row also holds u_y, whose LSB is ~1800
        # times the state's, and at W = 8, 9 the 1 rounds to 0 (see the report).
        if mode == "term" or word >= 16:
            for name in INTEGRATORS:
                row = next(r for r in quantized.updates if r.target == name)
                assert dict(zip(row.sources, row.coefficients, strict=True))[name] == 1.0


def test_quantized_network_floating_point(scaled):
    network, _ = scaled
    assert quantized_network(network, Arithmetic(True, 53)) == network
    for bits in (24, 12):
        quantized = quantized_network(network, Arithmetic(True, bits))
        for row, q in zip(network.rows, quantized.rows, strict=True):
            assert q.coefficients == tuple(round_significand(c, bits)
                                           for c in row.coefficients)
            if bits == 24:
                assert q.coefficients == tuple(float(np.float32(c)) for c in row.coefficients)
        for name in INTEGRATORS:
            row = next(r for r in quantized.updates if r.target == name)
            assert dict(zip(row.sources, row.coefficients, strict=True))[name] == 1.0
    design = fixed_design(network, scaled[1], 16, RANGE_V)
    with pytest.raises(ConfigurationError, match="same word length"):
        quantized_network(network, Arithmetic(False, 24), design)
    with pytest.raises(ConfigurationError, match="FixedDesign"):
        quantized_network(network, Arithmetic(False, 16))


def test_q31_network_response_is_close(scaled):
    """The coefficient error of Q31 moves the DSP's response by a few 2^-31 (relative
    to each output's largest), Q15 by more: the mantissas mean what they should."""
    network, bounds = scaled
    z = np.exp(2j * np.pi * np.linspace(1.0, 9000.0, 40) / 20_000.0)
    exact = network.statespace().frequency_response(z)
    scale = np.abs(exact).max(axis=(0, 2))
    errors = {}
    for word in (15 + 1, 31 + 1):
        design = fixed_design(network, bounds, word, RANGE_V)
        H = quantized_network(network, Arithmetic(False, word), design) \
            .statespace().frequency_response(z)
        errors[word] = float(np.max(np.abs(H - exact).max(axis=(0, 2)) / scale))
    assert errors[32] < 1e4 * 2.0**-31
    assert errors[16] < 1e4 * 2.0**-15
    assert errors[16] > 100 * errors[32]


# --------------------------------------------------------------------------------------
# round_significand, formats and validation
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(11)
    values = rng.standard_normal(3000) * 10.0 ** rng.uniform(-12, 12, 3000)
    return [float(v) for v in values]


def test_round_significand_24_is_float32(samples):
    for x in samples:
        assert round_significand(x, 24) == float(np.float32(x))


def test_round_significand_11_is_float16(samples):
    """float16 has an 11-bit significand: within its normal range the generic path
    (not the float32 shortcut) must agree with numpy's cast, ties to even included."""
    normal = [x for x in samples if 2.0**-14 <= abs(x) <= 60000.0]
    assert len(normal) > 300
    halfway = [1.0 + 2.0**-11, 1.0 + 3 * 2.0**-11, -(2.0 + 2.0**-10), 1000.5, 1001.5]
    for x in normal + halfway:
        assert round_significand(x, 11) == float(np.float16(x)), x


@pytest.mark.parametrize("bits", [8, 13, 30, 40, 52])
def test_round_significand_generic(samples, bits):
    for x in samples:
        r = round_significand(x, bits)
        mantissa, exponent = math.frexp(r)
        assert (mantissa * 2.0**bits).is_integer()  # p significand bits
        ulp = 2.0 ** (math.frexp(x)[1] - bits)
        assert abs(r - x) <= ulp / 2  # nearest
    # Ties to even: 1 + 2^-p lies halfway between 1 and 1 + 2^(1-p).
    assert round_significand(1.0 + 2.0**-bits, bits) == 1.0
    assert round_significand(1.0 + 3 * 2.0**-bits, bits) == 1.0 + 2.0 ** (2 - bits)
    assert round_significand(1.0 - 2.0 ** -(bits + 1), bits) == 1.0  # rounds up a binade


def test_round_significand_passes_through():
    for x in (0.0, -0.0, math.inf, -math.inf):
        assert round_significand(x, 12) == x
    assert math.isnan(round_significand(math.nan, 12))
    assert round_significand(math.pi, 53) == math.pi


def test_precisions_and_arithmetic():
    assert arithmetic("float64") == Arithmetic(True, 53)
    assert arithmetic(Precision.FLOAT32) == Arithmetic(True, 24)
    assert arithmetic("q31") == Arithmetic(False, 32)
    assert arithmetic("q15") == Arithmetic(False, 16)
    assert [arithmetic(p).name for p in Precision] == ["float64", "float32", "q31", "q15"]
    assert Arithmetic(False, 24).name == "fixed24" and Arithmetic(True, 12).name == "float(p=12)"
    assert Arithmetic(False, 16).max_code == 32767
    assert Arithmetic(True, 24).unit_roundoff == 2.0**-24
    with pytest.raises(ConfigurationError, match="float64, float32, q31, q15"):
        arithmetic("q7")


@pytest.mark.parametrize(("floating", "bits"), [(False, 7), (False, 33), (False, 0),
                                                (True, 7), (True, 54), (False, 16.0),
                                                (True, "24")])
def test_bad_word_lengths_raise(floating, bits):
    with pytest.raises(ConfigurationError, match="expected an integer"):
        Arithmetic(floating, bits)


def test_fixed_design_refuses_bad_arguments(scaled):
    network, bounds = scaled
    for word in (7, 33, 64):
        with pytest.raises(ConfigurationError, match="word length"):
            fixed_design(network, bounds, word, RANGE_V)
    with pytest.raises(ConfigurationError, match="term, row"):
        fixed_design(network, bounds, 16, RANGE_V, coefficients="column")
    broken = dict(bounds)
    broken[network.rows[0].target] = math.inf
    with pytest.raises(ConfigurationError, match="finite bound"):
        fixed_design(network, broken, 16, RANGE_V)


def test_signal_exponent():
    top = _max_code(16)
    assert signal_exponent(top * 2.0**-10, 16) == -10  # exactly full scale
    assert signal_exponent(top * 2.0**-10 * (1 + 1e-12), 16) == -9
    assert signal_exponent(top * 2.0**-11 * (1 + 1e-12), 16) == -10
    assert signal_exponent(1.0, 8) == math.ceil(math.log2(1.0 / 127))
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ConfigurationError, match="finite bound"):
            signal_exponent(bad, 16)
