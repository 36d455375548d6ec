"""mesg.bench.summaries.stiffness_estimate: the stiffness test's S with its uncertainty,
on sweeps built by hand (closed forms) and a short real one."""

from __future__ import annotations

import numpy as np
import pytest

from mesg.bench.analyzer import SweepResult, SweepSettings
from mesg.bench.procedures import run_preset, suspension_stiffness_from_sweep
from mesg.bench.summaries import LOW_SNR_RATIO, stiffness_estimate
from mesg.digital import DigitalOptions, digital_frf
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params

F = np.array([10.0, 20.0, 40.0])


@pytest.fixture(scope="module")
def loop():
    return Loop.build(load_params(), LoopOptions("stiffness"))


def _sweep(drive, pos, u_drive, u_pos) -> SweepResult:
    data = np.stack([drive, pos], axis=1)[:, :, None].astype(complex)
    u = np.stack([u_drive, u_pos], axis=1)[:, :, None].astype(float)
    from mesg.response import FrequencyResponse

    frf = FrequencyResponse(F, data, ("excite_x",), ("drive_x", "pos_x"))
    return SweepResult(frf, u, np.zeros(3, bool), False, np.full(3, 5e-3), 1.0,
                       np.zeros(3, bool))


def test_the_stiffness_and_its_bound_follow_their_closed_forms(loop):
    e = loop.plant.electronics
    ks_kv = e.Ks[0] * e.Kv[0]
    drive = np.array([1e-3 + 2e-3j, -5e-3j, 4e-3])
    pos = np.array([0.99 + 0.01j, 1.02, 0.9 - 0.1j])
    q = pos - 1.0
    eps_d, eps_q = np.array([0.1, 0.01, 0.3]), np.array([0.1, 0.02, 1.2])
    est = stiffness_estimate(loop, _sweep(drive, pos, eps_d * abs(drive), eps_q * abs(q)))
    k = loop.options.k
    expected = np.abs(ks_kv * drive / q - (1 - k) * e.Kn[0])
    np.testing.assert_allclose(est.stiffness, expected, rtol=1e-13)
    np.testing.assert_allclose(est.stiffness,
                               suspension_stiffness_from_sweep(loop, _sweep(drive, pos, 0 * F,
                                                                            0 * F)),
                               rtol=1e-13)
    bound = ks_kv * np.abs(drive / q) * (eps_d + eps_q) / (1 - eps_q)
    np.testing.assert_allclose(est.uncertainty[:2], bound[:2], rtol=1e-12)
    assert est.uncertainty[2] == np.inf              # pos - excite not determined
    np.testing.assert_array_equal(est.low_snr, est.uncertainty >= LOW_SNR_RATIO * expected)
    assert est.low_snr.tolist() == [False, False, True]


def test_the_bound_holds_for_every_value_within_the_half_widths(loop):
    """Drive and pos - excite anywhere in their uncertainty disks: S never moves by more
    than the bound, and the worst case comes close to it (it is not loose)."""
    rng = np.random.default_rng(7)
    e = loop.plant.electronics
    ks_kv = e.Ks[0] * e.Kv[0]
    drive, q = 2e-3 + 1e-3j, -0.02 + 0.005j
    u_d, u_q = 0.05 * abs(drive), 0.1 * abs(q)
    est = stiffness_estimate(loop, _sweep(np.full(3, drive), np.full(3, 1 + q),
                                          np.full(3, u_d), np.full(3, u_q)))
    n = 200_000
    r_d, r_q = u_d * np.sqrt(rng.random(n)), u_q * np.sqrt(rng.random(n))
    d = drive + r_d * np.exp(2j * np.pi * rng.random(n))
    qq = q + r_q * np.exp(2j * np.pi * rng.random(n))
    k = loop.options.k
    moved = np.abs(np.abs(ks_kv * d / qq - (1 - k) * e.Kn[0]) - est.stiffness[0])
    assert moved.max() <= est.uncertainty[0]
    assert moved.max() >= 0.8 * est.uncertainty[0]


def test_a_real_stiffness_sweep_matches_its_model(loop):
    settings = SweepSettings(20.0, 40.0, points=2, settle_cycles=2, integrate_cycles=4)
    options = DigitalOptions()
    measured, result = run_preset(loop, "stiffness", settings, options=options,
                                  rng=np.random.default_rng(0))
    model = digital_frf(measured, result.frf.frequency_hz, options)
    est = stiffness_estimate(measured, result, model)
    np.testing.assert_allclose(est.stiffness, est.model, rtol=1e-3)
    assert not est.low_snr.any()
    assert np.all(est.uncertainty < 1e-3 * est.stiffness)
    assert np.all((1e-5 < est.stiffness) & (est.stiffness < 2e-5))   # |Ks Ka Kv Gc|
