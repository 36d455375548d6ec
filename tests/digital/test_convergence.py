"""The digital FRF approaches the continuous one as the sample rate grows.

The zero-order hold and the computation delay (0.75 sample together) are first-order
in T, so the error at a fixed frequency falls like 1/fs: a 10x faster DSP must cut it
at least 5x. (Tustin's own error is second order.)
"""

from __future__ import annotations

import numpy as np
import pytest

from mesg.digital import DigitalOptions, digital_frf
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import params_from_mapping

FS = (2e4, 2e5, 2e6)
F_HZ = np.array([10.0, 100.0])


@pytest.fixture(scope="module")
def loops():
    out = {}
    for fs in FS:
        p = params_from_mapping({"electronics": {"sample_rate_hz": fs}})
        base = Loop.build(p)
        for cfg in ("plain", "stiffness", "inner", "full"):
            for form in ("rigid-body", "paper"):
                out[fs, cfg, form] = Loop.build(p, LoopOptions(cfg, form),
                                                design=base.design)
    return out


def _error(loop: Loop, method: str) -> np.ndarray:
    """Per frequency: the largest |digital - continuous| over the outputs, relative to
    the largest continuous response to the same input (outputs share the unit V), then
    the worst input."""
    c = closed_loop_frf(loop, F_HZ).data
    d = digital_frf(loop, F_HZ, DigitalOptions(method=method)).data
    return np.max(np.max(np.abs(d - c), axis=1) / np.max(np.abs(c), axis=1), axis=1)


def test_the_design_does_not_depend_on_the_sample_rate(loops):
    crossover = [loops[fs, "full", "rigid-body"].design.crossover_hz for fs in FS]
    assert np.ptp(crossover) < 1e-9 * crossover[0]


_CASES = [pytest.param(m, c, id=f"{m}-{c}")
          for m in ("tustin", "zoh", "matched") for c in ("plain", "stiffness", "inner", "full")]


@pytest.mark.parametrize("formulation", ["rigid-body", "paper"])
@pytest.mark.parametrize("method, configuration", _CASES)
def test_digital_frf_converges_like_one_over_fs(loops, method, configuration, formulation):
    errors = np.array([_error(loops[fs, configuration, formulation], method) for fs in FS])
    # at 20 kHz the difference is real but small (the hold and delay at 10-100 Hz)
    assert np.all(errors[0] > 1e-4) and np.all(errors[0] < 0.2)
    ratios = errors[:-1] / errors[1:]
    assert np.all(ratios >= 5.0), ratios
    assert np.all(ratios <= 20.0), ratios          # roughly 1/fs, not faster
    assert np.all(errors[-1] < 1e-3)
