"""mesg.noise.merit.rate_response against independent routes.

The -3 dB bandwidth, the notches, the peak, the phases, the scale factor and the
cross-axis coupling of the rate output are recomputed here from the public FRFs
(``mesg.loop.closed_loop_frf`` — the compiled closed form, not the loop description merit
evaluates — and ``mesg.digital.frf.digital_frf``) and, for Table 1, from the loop rebuilt
in python-control (tests/support/python_control.py). The synthetic responses whose
crossings are known in closed form are tests/noise/test_band_edges.py.

* the bandwidth is the LAST downward -3 dB crossing: |H(f_bw) / H(1 Hz)| = 1/sqrt(2) to
  1e-6 on the independent route, and on a dense grid (0.2 % steps, 0.01 % within +-4 % of
  the nutation frequency H/Je) the normalised response stays below 1/sqrt(2) above it;
* every dip below -3 dB beneath it is a reported notch: the dense grid has exactly as
  many, each edge is a -3 dB point of the independent FRF (to 1e-6) lying in the grid
  step where the grid crosses, the centre is a local minimum there and the depth is the
  independent FRF's magnitude at it; the full loop's one notch is the nutation's (the
  seed's O(s) carries the free nutation poles outside the feedback), the inner loop has
  none;
* the flat band ends at the first crossing (the notch's lower edge);
* the scale factor is H/Kv of the sensing axis (16.17 mV/(deg/s) on Table 1) within
  0.1 %; isotropic loops give equal axes, the anisotropic set (Kv_x < Kv_y) gives
  SF_x = H/Kv_y < SF_y = H/Kv_x;
* the phases at 10, 50, 100 Hz and the coupling (20 log10 cross / sensing at 1 Hz, the
  worse axis) equal the independent route's;
* the digital and the continuous notches agree within 1.5 %; their bandwidths do not
  (2844 against 2283 Hz on Table 1: above 1 kHz the DSP's response rises 4.5 dB, the
  continuous one 2.4 dB), each checked on its own independent FRF.

The sets: Table 1, an anisotropic one (Je, Kv per axis), a 30,000 rpm rotor (Je 9e-13,
whose nutation notch is 2.5 Hz wide at 794 Hz: a plain 1200-point log grid, 0.97 % steps,
stepped over it) and tests/data/other_gyro.toml (30,000 rpm, more gas damping, a
stronger torquer).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest

import mesg
from mesg.digital.frf import digital_frf
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.noise.merit import CONTINUOUS_TOP_HZ, NOTCH_MAX_WIDTH, PHASE_AT_HZ, rate_response
from mesg.params import load_params, params_from_mapping

HALF_POWER = 1 / math.sqrt(2)
#: (input, output) of each axis's sensing path and of its cross path.
SENSING = (("rate_x", "rate_out_y"), ("rate_y", "rate_out_x"))
CROSS = (("rate_x", "rate_out_x"), ("rate_y", "rate_out_y"))
DOMAINS = ("continuous", "digital")
SETS = ("table1", "anisotropic", "fast", "other")

FAST = {"rotor": {"spin_rpm": 30000.0, "Je": 9.0e-13}}
ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.4e-13]}, "electronics": {"Kv": [1.9e-9, 2.0e-9]}}
OTHER = Path(__file__).resolve().parent.parent / "data" / "other_gyro.toml"


def _params(name: str):
    if name == "table1":
        return mesg.load_params()
    with warnings.catch_warnings():  # the fast rotor's Jz/Je > 2 is warned about
        warnings.simplefilter("ignore")
        if name == "other":
            return load_params(OTHER)
        return params_from_mapping(FAST if name == "fast" else ANISOTROPIC)


@pytest.fixture(scope="module")
def loops() -> dict[str, Loop]:
    out = {name: Loop.build(_params(name), LoopOptions("full")) for name in SETS}
    out["table1 inner"] = Loop.build(_params("table1"), LoopOptions("inner"))
    return out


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


def _nutation_hz(loop: Loop) -> float:
    rotor = loop.plant.rotor
    return rotor.H / math.sqrt(rotor.Je[0] * rotor.Je[1]) / (2 * np.pi)


def _dense_grid(loop: Loop, domain: str) -> np.ndarray:
    """1 Hz to the search's top in 0.2 % steps, and 0.01 % steps within +-4 % of the
    nutation frequency (where the full loop's rate response has its notch)."""
    top = _top(loop, domain)
    nutation = _nutation_hz(loop)
    coarse = np.geomspace(1.0, top, int(np.log(top) / np.log(1.002)))
    band = np.geomspace(0.96 * nutation, 1.04 * nutation, 800)
    return np.unique(np.concatenate([coarse, band[band < top]]))


@pytest.fixture(scope="module")
def dense(loops):
    """The independent normalised sensing responses on the dense grid, per (set, domain):
    (grid, |H/H(1 Hz)| of shape (n, 2))."""
    out = {}
    for name, loop in loops.items():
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


def _grid_crossings(f: np.ndarray, normalised: np.ndarray) -> list[tuple[float, float, bool]]:
    """(last grid point before, first after, downward?) of every -3 dB crossing."""
    above = normalised >= HALF_POWER
    k = np.flatnonzero(above[1:] != above[:-1])
    return [(float(f[i]), float(f[i + 1]), bool(above[i])) for i in k]


def _in_step(value: float, step: tuple[float, float, bool]) -> bool:
    return step[0] * (1 - 1e-9) <= value <= step[1] * (1 + 1e-9)


ALL = [(name, domain) for name in (*SETS, "table1 inner") for domain in DOMAINS]


# --------------------------------------------------------------------------------------
# Bandwidth, notches, peak
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("name", "domain"), ALL)
def test_bandwidth_and_notch_edges_are_half_power_points_of_the_independent_frf(
        loops, responses, name, domain):
    r = responses[name, domain]
    assert not r.bandwidth_bounded.any()
    for axis in range(2):
        edges = [r.bandwidth_hz[axis]] + [f for n in r.notches[axis]
                                          for f in (n.lower_hz, n.upper_hz)]
        for f in edges:
            ratio = abs(_normalised_at(loops[name], domain, f, axis))
            assert ratio == pytest.approx(HALF_POWER, abs=1e-6), (axis, f, ratio)


@pytest.mark.parametrize(("name", "domain"), ALL)
def test_every_crossing_of_the_dense_grid_is_reported(dense, responses, name, domain):
    """The dense grid's last crossing is the bandwidth's (and the response stays below
    -3 dB above it); each earlier dip is one reported notch, its edges in the grid steps
    where the grid crosses; the flat band ends at the first crossing."""
    f, normalised = dense[name, domain]
    r = responses[name, domain]
    for axis in range(2):
        steps = _grid_crossings(f, normalised[:, axis])
        assert steps and steps[-1][2], "the response does not end below -3 dB on the grid"
        assert _in_step(r.bandwidth_hz[axis], steps[-1]), (axis, steps[-1], r.bandwidth_hz)
        assert np.all(normalised[f > steps[-1][1], axis] < HALF_POWER)
        dips = list(zip(steps[:-1:2], steps[1:-1:2], strict=True))
        notches = r.notches[axis]
        assert len(notches) == len(dips), (axis, dips, notches)
        for notch, (down, up) in zip(notches, dips, strict=True):
            assert down[2] and not up[2]
            assert _in_step(notch.lower_hz, down) and _in_step(notch.upper_hz, up)
        assert _in_step(r.flat_to_hz[axis], steps[0])
        assert r.edges[axis].regained == ()


@pytest.mark.parametrize("domain", DOMAINS)
@pytest.mark.parametrize("name", SETS)
def test_the_full_loop_has_one_notch_the_nutation(loops, dense, responses, name, domain):
    """Its centre is a local minimum of the independent FRF with the reported depth, no
    deeper than the dense grid's minimum inside it; it is narrow, sits below the
    bandwidth and is named the nutation: the free rotor's nutation frequency (about
    H/sqrt(Je_x Je_y)) lies inside it in the continuous loop, and within one width of it
    in the DSP, whose Tustin image of O (prewarped at the crossover) has its nutation
    poles 1.5 % higher (404.9 Hz on Table 1: the notch lies between the two)."""
    loop, r = loops[name], responses[name, domain]
    f, normalised = dense[name, domain]
    assert r.nutation_hz == pytest.approx(_nutation_hz(loop), rel=1e-3)
    for axis in range(2):
        (notch,) = r.notches[axis]
        assert notch.origin == "nutation"
        if domain == "continuous":
            assert notch.lower_hz < r.nutation_hz < notch.upper_hz
        else:
            assert notch.lower_hz - notch.width_hz < r.nutation_hz < notch.centre_hz
        assert notch.lower_hz < notch.centre_hz < notch.upper_hz < r.bandwidth_hz[axis]
        assert notch.width_hz == pytest.approx(notch.upper_hz - notch.lower_hz, rel=1e-15)
        assert 0 < notch.width_hz < 0.03 * notch.centre_hz <= NOTCH_MAX_WIDTH * notch.centre_hz
        at = abs(_normalised_at(loop, domain, notch.centre_hz, axis))
        assert notch.depth_db == pytest.approx(20 * math.log10(at), abs=1e-6)
        assert notch.depth_db < -20 * math.log10(math.sqrt(2))
        for step in (1e-4, -1e-4):
            beside = abs(_normalised_at(loop, domain, notch.centre_hz * (1 + step), axis))
            assert beside > at
        inside = (f > notch.lower_hz) & (f < notch.upper_hz)
        assert at <= np.min(normalised[inside, axis]) * (1 + 1e-9)


def test_the_inner_loop_has_no_notch(responses):
    """No O(s), no notch: its bandwidth is its first crossing."""
    for domain in DOMAINS:
        r = responses["table1 inner", domain]
        assert r.notches == ((), ())
        assert np.array_equal(r.flat_to_hz, r.bandwidth_hz)


def test_bandwidth_against_python_control(loops, responses):
    """Table 1's continuous bandwidth and notch edges on the loop rebuilt in
    python-control."""
    from support.python_control import balanced_frequency_response, python_control_loop

    system = python_control_loop(loops["table1"])
    r = responses["table1", "continuous"]
    outputs = ["pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y"]
    inputs = list(mesg.INPUTS)
    for axis, (i, o) in enumerate(SENSING):
        (notch,) = r.notches[axis]
        f = np.array([1.0, r.bandwidth_hz[axis], notch.lower_hz, notch.upper_hz])
        h = balanced_frequency_response(system, f)
        path = h[:, outputs.index(o), inputs.index(i)]
        assert np.abs(path[1:] / path[0]) == pytest.approx([HALF_POWER] * 3, abs=1e-6)


@pytest.mark.parametrize("name", SETS)
def test_digital_and_continuous_notches_agree(responses, name):
    """The DSP's 20 kHz sampling barely moves the nutation notch (within 1.5 %: the
    DSP's O is a Tustin image of the seed's) nor the flat band; the bandwidths, a few kHz
    up where the DSP's hold and delay act, differ by tens of percent (checked each on
    its own FRF above)."""
    c, d = responses[name, "continuous"], responses[name, "digital"]
    assert np.allclose(d.flat_to_hz, c.flat_to_hz, rtol=0.01)
    for axis in range(2):
        assert d.notches[axis][0].centre_hz == pytest.approx(c.notches[axis][0].centre_hz,
                                                             rel=0.015)
    assert np.all(d.bandwidth_hz > 1.1 * c.bandwidth_hz)


@pytest.mark.parametrize(("name", "domain"), ALL)
def test_peak_is_the_largest_gain_below_the_bandwidth(loops, dense, responses, name, domain):
    """No lower than the dense grid's largest value below the bandwidth (it is refined
    between grid points), the independent FRF's value at the reported frequency, and a
    local maximum there."""
    f, normalised = dense[name, domain]
    r = responses[name, domain]
    for axis in range(2):
        inside = (f >= 1.0) & (f <= r.bandwidth_hz[axis])
        grid_peak = 20 * np.log10(max(np.max(normalised[inside, axis]), 1.0))
        assert grid_peak > 1.0                 # every one of these rises before it falls
        assert r.peak_db[axis] >= grid_peak - 1e-9
        assert r.peak_db[axis] == pytest.approx(grid_peak, abs=0.01)
        peak_hz = r.peak_hz[axis]
        at = abs(_normalised_at(loops[name], domain, peak_hz, axis))
        assert r.peak_db[axis] == pytest.approx(20 * math.log10(at), abs=1e-9)
        for step in (1e-3, -1e-3):
            assert abs(_normalised_at(loops[name], domain, peak_hz * (1 + step), axis)) < at


def test_table1_figures(responses):
    """What the datasheet says of Table 1 (docs/noise.md): the DSP's bandwidth 2.84 kHz
    with a 4.5 dB peak near 1.2 kHz; its nutation notch 6.5 dB deep and 7.5 Hz wide at
    402 Hz; the flat band to 396.7 Hz (the old, notch-ending bandwidth)."""
    d = responses["table1", "digital"]
    assert d.bandwidth_hz[0] == pytest.approx(2844, rel=1e-3)
    assert d.peak_db[0] == pytest.approx(4.55, abs=0.01)
    assert d.peak_hz[0] == pytest.approx(1187, rel=0.01)
    (notch,) = d.notches[0]
    assert notch.centre_hz == pytest.approx(401.8, abs=0.1)
    assert notch.depth_db == pytest.approx(-6.54, abs=0.01)
    assert notch.width_hz == pytest.approx(7.54, abs=0.01)
    assert d.flat_to_hz[0] == pytest.approx(396.74, abs=0.01)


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
