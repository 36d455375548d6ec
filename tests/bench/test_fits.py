"""The analyzer's one-pass fits (``_ratio_and_uncertainty``) against per-fit least
squares (``fit_sine``, numpy's lstsq): the ratios and the per-block confidence
half-widths agree, on noisy records, for whole and fractional cycles per block."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mesg.bench.analyzer import _ratio_and_uncertainty
from mesg.digital.inputs import fit_sine


def _by_lstsq(t, reference, responses, f_hz, blocks, confidence):
    from scipy.stats import t as student_t

    ratio = np.array([fit_sine(t, r, f_hz) for r in responses]) / fit_sine(t, reference, f_hz)
    edges = np.linspace(0, t.size, blocks + 1).astype(int)
    per_block = np.array([[fit_sine(t[lo:hi], r[lo:hi], f_hz)
                           / fit_sine(t[lo:hi], reference[lo:hi], f_hz) for r in responses]
                          for lo, hi in zip(edges[:-1], edges[1:], strict=True)])
    spread = np.sqrt(np.var(per_block.real, axis=0, ddof=1)
                     + np.var(per_block.imag, axis=0, ddof=1))
    return ratio, student_t.ppf(0.5 + confidence / 2, blocks - 1) / math.sqrt(blocks) * spread


@pytest.mark.parametrize(("f_hz", "samples", "blocks"), [(37.0, 4000, 4), (1.3, 30000, 4),
                                                        (955.0, 2100, 7)])
def test_one_pass_equals_per_fit_least_squares(f_hz, samples, blocks):
    rng = np.random.default_rng(11)
    t = 0.25 + np.arange(samples) / 20000.0
    reference = 5e-3 * np.sin(2 * np.pi * f_hz * t + 0.4) + 1e-4 * rng.normal(size=samples)
    responses = [0.3 * np.sin(2 * np.pi * f_hz * t - 1.1) + 0.02 + 1e-3 * rng.normal(size=samples),
                 2e-6 * np.cos(2 * np.pi * f_hz * t) + 1e-7 * rng.normal(size=samples)]
    ratio, half_width = _ratio_and_uncertainty(t, reference, responses, f_hz, blocks, 0.95)
    ratio_ref, half_ref = _by_lstsq(t, reference, responses, f_hz, blocks, 0.95)
    assert np.allclose(ratio, ratio_ref, rtol=1e-11, atol=0)
    assert np.allclose(half_width, half_ref, rtol=1e-8, atol=0)
    assert np.all(half_width > 0)


def test_blocks_shorter_than_a_cycle_keep_least_squares_accuracy():
    """integrate_cycles = 1 with 64 blocks: 1/64 cycle per block, normal equations of
    condition 3e7; those blocks are fitted by least squares, so the half-widths still
    equal the per-fit ones to 1e-8."""
    rng = np.random.default_rng(5)
    t = np.arange(20000) / 20000.0
    reference = np.sin(2 * np.pi * 1.0 * t) + 1e-4 * rng.normal(size=t.size)
    responses = [0.5 * np.sin(2 * np.pi * 1.0 * t + 0.3) + 1e-4 * rng.normal(size=t.size)]
    ratio, half_width = _ratio_and_uncertainty(t, reference, responses, 1.0, 64, 0.95)
    ratio_ref, half_ref = _by_lstsq(t, reference, responses, 1.0, 64, 0.95)
    assert np.allclose(ratio, ratio_ref, rtol=1e-11, atol=0)
    assert np.allclose(half_width, half_ref, rtol=1e-8, atol=0)
