"""mesg.noise.merit.rate_response against independent routes.

The -3 dB bandwidth, the phases, the scale factor and the cross-axis coupling of the rate
output are recomputed here from the public FRFs (``mesg.loop.closed_loop_frf`` — the
compiled closed form, not the loop description merit evaluates — and
``mesg.digital.frf.digital_frf``) and, for Table 1, from the loop rebuilt in
python-control (tests/support/python_control.py):

* at the reported bandwidth |H(f_bw) / H(1 Hz)| = 1/sqrt(2) to 1e-6 on the independent
  route, and it is the FIRST such frequency: on a dense grid (with a band of 0.01 %
  steps around the nutation frequency H/Je, where the full loop's response dips) the
  normalised response stays above 1/sqrt(2) from 1 Hz up to it;
* the scale factor is H/Kv of the sensing axis (16.17 mV/(deg/s) on Table 1) within
  0.1 %; isotropic loops give equal axes, the anisotropic set (Kv_x < Kv_y) gives
  SF_x = H/Kv_y < SF_y = H/Kv_x;
* the phases at 10, 50, 100 Hz and the coupling (20 log10 cross / sensing at 1 Hz, the
  worse axis) equal the independent route's;
* the digital and the continuous bandwidths of the full loop agree within 1 %.

The 30,000 rpm rotor (Je 9e-13): its continuous full loop dips below -3 dB in a 2.5 Hz
wide notch at 794 Hz, which a plain 1200-point log grid (0.97 % steps, 7.7 Hz there)
stepped over (2202 Hz was reported); the search grid is now refined across every
lightly damped pole (793.86 Hz; the digital loop's 794.8 Hz).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import mesg
from mesg.digital.frf import digital_frf
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.noise.merit import CONTINUOUS_TOP_HZ, PHASE_AT_HZ, rate_response
from mesg.params import params_from_mapping

HALF_POWER = 1 / math.sqrt(2)
#: (input, output) of each axis's sensing path and of its cross path.
SENSING = (("rate_x", "rate_out_y"), ("rate_y", "rate_out_x"))
CROSS = (("rate_x", "rate_out_x"), ("rate_y", "rate_out_y"))
DOMAINS = ("continuous", "digital")

FAST = {"rotor": {"spin_rpm": 30000.0, "Je": 9.0e-13}}
ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.4e-13]}, "electronics": {"Kv": [1.9e-9, 2.0e-9]}}


def _params(name: str):
    if name == "table1":
        return mesg.load_params()
    with warnings.catch_warnings():  # the fast rotor's Jz/Je > 2 is warned about
        warnings.simplefilter("ignore")
        return params_from_mapping(FAST if name == "fast" else ANISOTROPIC)


@pytest.fixture(scope="module")
def loops() -> dict[str, Loop]:
    return {name: Loop.build(_params(name), LoopOptions("full"))
            for name in ("table1", "fast", "anisotropic")}


@pytest.fixture(scope="module")
def responses(loops):
    return {(name, domain): rate_response(loop, domain)
            for name, loop in loops.items() for domain in DOMAINS}


def _independent(loop: Loop, domain: str, f) -> object:
    f = np.atleast_1d(np.asarray(f, dtype=float))
    if domain == "continuous":
        return closed_loop_frf(loop, f)
    return digital_frf(loop, f)


def _top(loop: Loop, domain: str) -> float:
    return CONTINUOUS_TOP_HZ if domain == "continuous" else \
        0.999 * loop.plant.electronics.sample_rate_hz / 2


def _dense_grid(loop: Loop, domain: str) -> np.ndarray:
    """1 Hz to the search's top in 0.2 % steps, and 0.01 % steps within +-4 % of the
    nutation frequency (where the full loop's rate response has its notch)."""
    top = _top(loop, domain)
    nutation = loop.plant.rotor.H / np.mean(loop.plant.rotor.Je) / (2 * np.pi)
    coarse = np.geomspace(1.0, top, int(np.log(top) / np.log(1.002)))
    band = np.geomspace(0.96 * nutation, 1.04 * nutation, 800)
    return np.unique(np.concatenate([coarse, band[band < top]]))


@pytest.fixture(scope="module")
def dense(loops):
    """The independent normalised sensing responses on the dense grid, per (set, domain):
    (grid, |H/H(1 Hz)| of shape (n, 2))."""
    out = {}
    for name in ("table1", "anisotropic", "fast"):
        loop = loops[name]
        for domain in DOMAINS:
            f = _dense_grid(loop, domain)
            with np.errstate(all="ignore"):
                frf = _independent(loop, domain, f)
            ref = _independent(loop, domain, 1.0)
            out[name, domain] = f, np.column_stack(
                [np.abs(frf.path(i, o) / ref.path(i, o)[0]) for i, o in SENSING])
    return out


def _normalised_at(loop, domain, f_hz, axis) -> complex:
    i, o = SENSING[axis]
    frf = _independent(loop, domain, [1.0, f_hz])
    h = frf.path(i, o)
    return complex(h[1] / h[0])


# --------------------------------------------------------------------------------------
# Bandwidth
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize("domain", DOMAINS)
@pytest.mark.parametrize("name", ["table1", "anisotropic"])
def test_bandwidth_is_the_half_power_point_of_the_independent_frf(loops, responses, name,
                                                                   domain):
    r = responses[name, domain]
    assert not r.bandwidth_bounded.any()
    for axis in range(2):
        ratio = abs(_normalised_at(loops[name], domain, r.bandwidth_hz[axis], axis))
        assert ratio == pytest.approx(HALF_POWER, abs=1e-6), (axis, ratio)


@pytest.mark.parametrize(("name", "domain"), [
    ("table1", "continuous"), ("table1", "digital"), ("anisotropic", "continuous"),
    ("anisotropic", "digital"), ("fast", "digital"),
    ("fast", "continuous")])
def test_bandwidth_is_the_first_half_power_crossing(dense, responses, name, domain):
    """Nowhere between 1 Hz and the reported bandwidth does the independent normalised
    response fall below 1/sqrt(2), and it does within one grid step above it."""
    f, normalised = dense[name, domain]
    r = responses[name, domain]
    for axis in range(2):
        below = np.flatnonzero(normalised[:, axis] < HALF_POWER)
        assert below.size, "the response never falls by 3 dB on the grid"
        first = f[below[0]]
        before = f[below[0] - 1]
        # the crossing lies between the last grid point above and the first below
        assert before * (1 - 1e-9) <= r.bandwidth_hz[axis] <= first * (1 + 1e-9), \
            (axis, before, first, r.bandwidth_hz[axis])


def test_bandwidth_against_python_control(loops, responses):
    """Table 1's continuous bandwidth on the loop rebuilt in python-control."""
    from support.python_control import balanced_frequency_response, python_control_loop

    system = python_control_loop(loops["table1"])
    r = responses["table1", "continuous"]
    outputs = ["pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y"]
    inputs = list(mesg.INPUTS)
    for axis, (i, o) in enumerate(SENSING):
        h = balanced_frequency_response(system, np.array([1.0, r.bandwidth_hz[axis]]))
        path = h[:, outputs.index(o), inputs.index(i)]
        assert abs(path[1] / path[0]) == pytest.approx(HALF_POWER, abs=1e-6)


@pytest.mark.parametrize("name", ["table1", "anisotropic",
                                  "fast"])
def test_digital_and_continuous_bandwidths_agree(responses, name):
    """The DSP's 20 kHz sampling barely moves the full loop's -3 dB point (its notch at
    the nutation frequency, a few hundred Hz): within 1 %."""
    c, d = responses[name, "continuous"], responses[name, "digital"]
    assert np.allclose(d.bandwidth_hz, c.bandwidth_hz, rtol=0.01), \
        (c.bandwidth_hz, d.bandwidth_hz)


@pytest.mark.parametrize("domain", DOMAINS)
def test_peak_is_the_largest_gain_below_the_bandwidth(dense, responses, domain):
    f, normalised = dense["table1", domain]
    r = responses["table1", domain]
    inside = (f >= 1.0) & (f <= r.bandwidth_hz[0])
    peak = 20 * np.log10(max(np.max(normalised[inside, 0]), 1.0))
    assert peak > 0.3                         # the response rises before its notch
    assert r.peak_db[0] == pytest.approx(peak, abs=0.05)
    assert r.peak_db[0] <= peak + 1e-9        # a grid maximum cannot exceed the true one


# --------------------------------------------------------------------------------------
# Scale factor, phase, coupling
# --------------------------------------------------------------------------------------

def _h_over_kv_mv_per_dps(loop: Loop, kv: float) -> float:
    return loop.plant.rotor.H / kv * math.radians(1.0) * 1e3


@pytest.mark.parametrize("domain", DOMAINS)
def test_scale_factor_is_h_over_kv_on_table1(loops, responses, domain):
    r = responses["table1", domain]
    expected = _h_over_kv_mv_per_dps(loops["table1"], loops["table1"].plant.electronics.Kv[0])
    assert expected == pytest.approx(16.17, abs=0.005)
    assert np.allclose(r.scale_factor_mv_per_dps, expected, rtol=1e-3)


@pytest.mark.parametrize("domain", DOMAINS)
def test_scale_factor_is_h_over_kv_on_the_fast_rotor(loops, responses, domain):
    """A set not from Table 1: H = Jz 30,000 rpm, 2.5 times Table 1's."""
    loop = loops["fast"]
    expected = _h_over_kv_mv_per_dps(loop, loop.plant.electronics.Kv[0])
    assert expected == pytest.approx(2.5 * 16.167, rel=1e-3)
    assert np.allclose(responses["fast", domain].scale_factor_mv_per_dps, expected,
                       rtol=1e-3)


@pytest.mark.parametrize("domain", DOMAINS)
def test_anisotropic_scale_factors_follow_the_sensing_torquer(loops, responses, domain):
    """A rate about x is rebalanced by the y torquer: SF_x = H/Kv_y, SF_y = H/Kv_x; with
    Kv_x < Kv_y the y axis reads more."""
    loop = loops["anisotropic"]
    kv_x, kv_y = loop.plant.electronics.Kv
    sf = responses["anisotropic", domain].scale_factor_mv_per_dps
    assert sf[0] == pytest.approx(_h_over_kv_mv_per_dps(loop, kv_y), rel=1e-3)
    assert sf[1] == pytest.approx(_h_over_kv_mv_per_dps(loop, kv_x), rel=1e-3)
    assert sf[1] > sf[0] * 1.04
    assert sf[1] / sf[0] == pytest.approx(kv_y / kv_x, rel=1e-4)


@pytest.mark.parametrize("domain", DOMAINS)
@pytest.mark.parametrize("name", ["table1", "anisotropic", "fast"])
def test_scale_factor_equals_the_independent_frf_at_1hz(loops, responses, name, domain):
    ref = _independent(loops[name], domain, 1.0)
    expected = [abs(ref.path(i, o)[0]) * 1e3 * math.pi / 180 for i, o in SENSING]
    assert np.allclose(responses[name, domain].scale_factor_mv_per_dps, expected,
                       rtol=1e-9)


@pytest.mark.parametrize("domain", DOMAINS)
def test_isotropic_axes_are_equal(responses, domain):
    for name in ("table1", "fast"):
        r = responses[name, domain]
        assert r.scale_factor_mv_per_dps[0] == pytest.approx(r.scale_factor_mv_per_dps[1],
                                                             rel=1e-12)
        assert r.bandwidth_hz[0] == pytest.approx(r.bandwidth_hz[1], rel=1e-9)
        for f in PHASE_AT_HZ:
            assert r.phase_deg[f][0] == pytest.approx(r.phase_deg[f][1], abs=1e-9)


@pytest.mark.parametrize("domain", DOMAINS)
def test_anisotropic_axes_differ(responses, domain):
    """The axes' bandwidths differ by more than the tolerance of the crossing test (so
    that test tells a swap of the axes)."""
    r = responses["anisotropic", domain]
    assert abs(r.bandwidth_hz[1] - r.bandwidth_hz[0]) / r.bandwidth_hz[0] > 5e-4


@pytest.mark.parametrize("domain", DOMAINS)
@pytest.mark.parametrize("name", ["table1", "anisotropic", "fast"])
def test_phases_equal_the_independent_frf(loops, responses, name, domain):
    frf = _independent(loops[name], domain, [1.0, *PHASE_AT_HZ])
    r = responses[name, domain]
    for axis, (i, o) in enumerate(SENSING):
        h = frf.path(i, o)
        for k, f in enumerate(PHASE_AT_HZ):
            expected = math.degrees(np.angle(h[k + 1] / h[0]))
            assert r.phase_deg[f][axis] == pytest.approx(expected, abs=1e-7), (axis, f)


def test_phase_signs_on_table1(loops, responses):
    """The continuous loop lags; the DSP's rate output leads it by about the torque
    path's delay (half a sample of hold + the computation delay: the command must
    anticipate the torque it rebalances), 360 f (0.5 + d) T deg — less its value at 1 Hz,
    as the phases are relative to the response there."""
    e = loops["table1"].plant.electronics
    c, d = responses["table1", "continuous"], responses["table1", "digital"]
    assert all(c.phase_deg[f][0] < 0 for f in PHASE_AT_HZ)
    for f in PHASE_AT_HZ:
        lead = d.phase_deg[f][0] - c.phase_deg[f][0]
        expected = 360 * (f - 1.0) * (0.5 + e.compute_delay_samples) / e.sample_rate_hz
        assert lead == pytest.approx(expected, rel=0.02), f


@pytest.mark.parametrize("domain", DOMAINS)
@pytest.mark.parametrize("name", ["table1", "anisotropic", "fast"])
def test_coupling_is_cross_over_sensing_at_1hz(loops, responses, name, domain):
    ref = _independent(loops[name], domain, 1.0)
    per_axis = [20 * math.log10(abs(ref.path(*CROSS[a])[0]) / abs(ref.path(*SENSING[a])[0]))
                for a in range(2)]
    assert responses[name, domain].coupling_db == pytest.approx(max(per_axis), abs=1e-6)


def test_coupling_of_the_seeds_outer_decoupler_is_the_inner_loops(responses):
    """DESIGN §1: in the rigid-body formulation the inner-loop coupling is about
    Je s / H (-52 dB at 1 Hz on Table 1) and the seed's O removes almost none of it."""
    p = mesg.load_params()
    expected = 20 * math.log10(2 * math.pi * 1.0 * p.rotor.Je[0] / p.rotor.H)
    assert responses["table1", "continuous"].coupling_db == pytest.approx(expected, abs=1.0)


def test_exact_outer_decoupler_removes_the_coupling():
    """The rigid-body O decouples the continuous rigid-body loop (far below -100 dB),
    the seed's O does not (-52 dB): the coupling figure tells them apart."""
    loop = Loop.build(mesg.load_params(), LoopOptions("full", outer="rigid-body",
                                                      outer_damping=0.0))
    assert rate_response(loop, "continuous").coupling_db < -100


def test_stability_is_reported(responses):
    for (name, domain), r in responses.items():
        assert r.domain == domain
        assert r.stability.domain == domain
        assert r.stability.stable, (name, domain)


def test_unknown_domain_is_refused(loops):
    with pytest.raises(ConfigurationError, match="domain"):
        rate_response(loops["table1"], "analog")
