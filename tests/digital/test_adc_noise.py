"""ADC quantisation and pick-off noise, against the linear theory of the digital loop.

A uniform quantiser with step q adds (for a signal that moves over many steps, or with
a little dither) white error of variance q^2/12 at the ADC, exactly where the pick-off
noise enters (w columns noise_x/y); its effect on an output is then
q/sqrt(12) * ||H_noise->output||_2, the H2 norm of the discrete closed loop, computed
here from the discrete Lyapunov equation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from digital_support import table1_loop
from scipy.linalg import solve_discrete_lyapunov

from mesg.digital import DigitalOptions, digital_loop
from mesg.digital.inputs import Sine
from mesg.digital.model import Y_NAMES
from mesg.digital.simulate import simulate

FS = 20_000.0
NOISE_COLUMNS = [6, 7]


@pytest.fixture(scope="module")
def loop():
    return table1_loop("full", "rigid-body")


def _h2(loop, outputs: list[str]) -> np.ndarray:
    """||noise_x, noise_y -> output||_2 per output (root of the summed squared impulse
    responses of both noise inputs)."""
    lin = digital_loop(loop, DigitalOptions()).linear()
    rows = [Y_NAMES.index(name) for name in outputs]
    B = lin.B[:, NOISE_COLUMNS]
    C, D = lin.C[rows], lin.D[np.ix_(rows, NOISE_COLUMNS)]
    P = solve_discrete_lyapunov(lin.A, B @ B.T)
    return np.sqrt(np.diag(C @ P @ C.T + D @ D.T))


def _difference_rms(loop, bits: int, dither_density: float) -> np.ndarray:
    stimulus = {"excite_x": Sine(8e-3, 30.0)}
    ideal = simulate(loop, 1.0, stimulus, options=DigitalOptions(noise_v_per_rthz=dither_density),
                     rng=np.random.default_rng(11))
    quantised = simulate(loop, 1.0, stimulus,
                         options=DigitalOptions(adc_bits=bits, noise_v_per_rthz=dither_density),
                         rng=np.random.default_rng(11))
    assert not quantised.any_saturated and quantised.lost_at_s is None
    half = int(0.5 * FS)
    return np.array([np.std(quantised.signals[n][half:] - ideal.signals[n][half:])
                     for n in ("drive_x", "drive_y")])


@pytest.mark.parametrize("bits", [12, 24])
def test_quantisation_error_in_the_drive_matches_the_step(loop, bits):
    """With dither of 0.6 q (the same noise in both runs), the drive differs from the
    unquantised run by q/sqrt(12) * ||H||_2 within 10 %."""
    step = DigitalOptions(adc_bits=bits).adc_step_v
    assert step == pytest.approx(20.0 / 2**bits, rel=1e-15)
    dither = 0.6 * step / math.sqrt(FS / 2)      # density giving sigma = 0.6 q per sample
    measured = _difference_rms(loop, bits, dither)
    predicted = step / math.sqrt(12.0) * _h2(loop, ["drive_x", "drive_y"])
    assert np.all(np.abs(measured / predicted - 1.0) < 0.1), (measured, predicted)


def test_quantisation_without_dither(loop):
    """No dither: 12 bits (4.9 mV steps against an 8 mV excitation) still give a drive
    error of the quantisation step's size, and 24 bits one about 2^12 times smaller."""
    predicted = [DigitalOptions(adc_bits=b).adc_step_v / math.sqrt(12.0)
                 * _h2(loop, ["drive_x", "drive_y"]) for b in (12, 24)]
    coarse, fine = _difference_rms(loop, 12, 0.0), _difference_rms(loop, 24, 0.0)
    assert np.all((coarse / predicted[0] > 0.7) & (coarse / predicted[0] < 1.4))
    assert np.all((fine / predicted[1] > 0.7) & (fine / predicted[1] < 1.4))
    assert np.all(fine < 1e-3 * coarse)


def test_pick_off_noise_scales_linearly(loop):
    """The loop at rest with white pick-off noise of density d: std(pos_x) = d sqrt(fs/2)
    ||H_noise->pos_x||_2, linear in d (same generator seed)."""
    gain = _h2(loop, ["pos_x"])[0]
    stds = []
    densities = (1e-6, 3e-6, 1e-5)
    for d in densities:
        run = simulate(loop, 2.0, {}, options=DigitalOptions(noise_v_per_rthz=d),
                       rng=np.random.default_rng(7))
        assert not run.any_saturated
        stds.append(np.std(run.signals["pos_x"][int(0.5 * FS):]))
    per_density = np.array(stds) / np.array(densities)
    assert np.ptp(per_density) < 1e-9 * per_density[0]          # linear
    predicted = math.sqrt(FS / 2) * gain
    assert abs(per_density[0] / predicted - 1.0) < 0.05          # and the right size
    # without noise the loop at rest stays exactly at rest
    quiet = simulate(loop, 0.1, {})
    assert np.all(quiet.signals["pos_x"] == 0.0)


def test_noise_needs_a_generator(loop):
    from mesg.errors import ConfigurationError

    with pytest.raises(ConfigurationError, match="Generator"):
        simulate(loop, 0.01, {}, options=DigitalOptions(noise_v_per_rthz=1e-6))
