"""The word-length study (``mesg.dsp.wordlength``): what it reports against routes that
do not go through it — the decoupling floors and the attenuation by D against the
digital FRF of the loops with and without D, the hidden mode against the seed D's
exact digital poles — and the rule that picks the shortest word."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support.table1 import table1_loop

from mesg.digital import DigitalOptions, digital_frf
from mesg.dsp.arithmetic import Arithmetic
from mesg.dsp.wordlength import (
    FormatResult,
    WordLengthStudy,
    shortest_meeting,
    word_length_study,
)
from mesg.response import position_attenuation_db, position_coupling_db, rate_coupling_db

FREQUENCY_HZ = 1.0


@pytest.fixture(scope="module")
def study():
    loop = table1_loop("full", inner="damped")
    return loop, word_length_study(loop, [Arithmetic(False, w) for w in (12, 16, 24)],
                                   FREQUENCY_HZ)


def test_exact_row_is_the_digital_frf(study):
    """The exact DSP's couplings and attenuation equal those of mesg.digital_frf of the
    full loop and of the stiffness-compensated loop without D (the same definitions,
    mesg.response), to 1e-6 dB."""
    loop, result = study
    f = np.array([FREQUENCY_HZ])
    with_d = digital_frf(loop, f, DigitalOptions())
    without_d = digital_frf(loop.with_options(configuration="stiffness"), f, DigitalOptions())
    ref = result.reference
    assert ref.position_coupling_db == pytest.approx(position_coupling_db(with_d)[0], abs=1e-6)
    assert ref.rate_coupling_db == pytest.approx(rate_coupling_db(with_d)[0], abs=1e-6)
    assert ref.position_attenuation_db == pytest.approx(
        position_attenuation_db(without_d, with_d)[0], abs=1e-6)
    assert ref.position_attenuation_db > 60


def test_longer_words_approach_the_exact_dsp(study):
    """Couplings converge to the exact DSP's as the word grows (24 bits within 0.01 dB),
    the noise falls about 6 dB per bit (a factor 2^8 from 16 to 24 bits, +-20 %)."""
    _, result = study
    by_bits = {r.arithmetic.bits: r for r in result.results}
    ref = result.reference
    assert all(r.stable for r in by_bits.values())
    assert abs(by_bits[24].position_coupling_db - ref.position_coupling_db) < 0.01
    assert abs(by_bits[24].rate_coupling_db - ref.rate_coupling_db) < 0.01
    ratio = by_bits[16].noise_dph_rthz / by_bits[24].noise_dph_rthz
    assert 0.8 * 256 < ratio < 1.2 * 256
    assert ref.noise_dph_rthz < by_bits[24].noise_dph_rthz


def test_hidden_mode_is_the_seed_ds_nutation_mode():
    """With the seed's D the hidden mode is the lightly damped nutation mode the exact
    digital loop keeps: its |z| is the largest of the loop's modes near the nutation
    frequency (the exact digital poles), damping well below 0.1."""
    loop = table1_loop("inner", inner="seed")
    result = word_length_study(loop, [Arithmetic(False, 16)], FREQUENCY_HZ)
    from mesg.digital.model import digital_loop

    poles = np.linalg.eigvals(digital_loop(loop).linear().A)
    T = loop.plant.electronics.sample_period_s
    near = poles[np.abs(np.abs(np.angle(poles)) / (2 * math.pi * T) - 411.7) < 50]
    ref = result.reference
    assert ref.hidden_mode_radius == pytest.approx(np.max(np.abs(near)), abs=1e-9)
    assert 0 < ref.hidden_mode_damping < 0.1 and 400 < ref.hidden_mode_hz < 420


def _result(bits: int, stable: bool = True, noise: float = 0.01, coupling: float = -100.0,
            floating: bool = False) -> FormatResult:
    return FormatResult(Arithmetic(floating, bits), 0.99 if stable else 1.01, 0.9, 400.0, 0.1,
                        coupling if stable else None, -50.0 if stable else None,
                        80.0 if stable else None, 1e-9 if stable else None,
                        noise if stable else None)


def _study(results) -> WordLengthStudy:
    return WordLengthStudy(_result(53, floating=True), tuple(results), 1.0, None, 1.0)


def test_shortest_word_is_one_from_which_every_longer_passes():
    """A word that passes between failing ones is not the answer: 11 bits passes but 12
    fails, so the shortest from which all longer pass is 13; the longest failing gives
    None; couplings lost by more than the spec and noise over it fail."""
    results = [_result(10, noise=1.0), _result(11), _result(12, stable=False),
               _result(13), _result(14)]
    assert shortest_meeting(_study(results)).arithmetic.bits == 13
    assert shortest_meeting(_study(results[:3])) is None
    lossy = [_result(12, coupling=-98.5), _result(13, coupling=-99.5), _result(14)]
    assert shortest_meeting(_study(lossy), max_coupling_loss_db=1.0).arithmetic.bits == 13
    noisy = [_result(12, noise=0.2), _result(13, noise=0.05)]
    assert shortest_meeting(_study(noisy), max_noise_dph=0.1).arithmetic.bits == 13

