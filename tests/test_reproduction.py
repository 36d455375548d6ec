"""The seed reproduction (:func:`mesg.reproduction.reproduce`) against the physics.

Every claim is checked by a route of its own, never against a number copied from the
output: Table 1 arithmetic, the seed's closed forms (Eq. 5, 6, 7, 9) evaluated here with
numpy, a small numpy solve of the loop equations of DESIGN §1 written out in this file,
and fresh ``closed_loop_frf`` calls on grids of our own. The reproduction is computed
once per module.
"""

from __future__ import annotations

import math
import re
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import mesg
from mesg.errors import MesgWarning
from mesg.params import params_from_mapping
from mesg.reproduction import (
    FREQUENCY_HZ,
    MISMATCH_RANGE,
    SEED_POSITION_ATTENUATION_DB,
    rate_coupling_db,
    reproduce,
)

# Seed Table 1 (inputs, not results) and the inferred DAC limit (DESIGN §1).
TABLE1 = SimpleNamespace(Jz=1.43e-12, Je=7.17e-13, rpm=1.2e4, C=4.21e-11, Kv=1.94e-9,
                         Ka=2.54, Ks=590.0, Kn=3.36e-6, dac=1.25)
OMEGA = TABLE1.rpm * 2.0 * math.pi / 60.0
H = TABLE1.Jz * OMEGA
LAM = TABLE1.C * OMEGA
DEG = math.pi / 180.0

REQUIRED_IDS = [
    "H", "lambda", "Kc", "nutation_hz", "scale_factor_mv_per_dps", "range_dps",
    "stiffness_increase_pct", "closed_loop_flatness_db", "resonance_peak_db_c1",
    "resonance_peak_db_c2", "resonance_peak_db_c3",
    *(f"coupling_1hz_db_{c}_{m}" for c in ("plain", "inner", "full")
      for m in ("paper", "rigid_body")),
    "coupling_1hz_db_full_rigid_body_rigid_outer", "position_attenuation_1hz_db",
    "position_attenuation_10hz_db", "outer_attenuation_10hz_db",
]


@pytest.fixture(scope="module")
def params():
    return mesg.load_params()


@pytest.fixture(scope="module")
def rep(params):
    return reproduce(params)


@pytest.fixture(scope="module")
def gc(rep):
    """Gc(s) from the design's polynomial coefficients, evaluated with np.polyval."""
    num, den = rep.design.controller.num, rep.design.controller.den
    return lambda s: np.polyval(num, s) / np.polyval(den, s)


def _plant(H=H, lam=LAM, Je=TABLE1.Je, C=TABLE1.C, Kn=TABLE1.Kn, Ks=TABLE1.Ks):
    return SimpleNamespace(Je=Je, C=C, H=H, lam=lam, Kv=TABLE1.Kv, Ka=TABLE1.Ka, Ks=Ks, Kn=Kn)


def _ab(p, s):
    return p.Je * s * s + p.C * s, p.H * s + p.lam


def _numpy_loop(f_hz, gc, *, k=1.0, inner=False, model="paper", true=None, nominal=None):
    """The loop of DESIGN §1 solved with numpy at one frequency (isotropic rotor).

    (M + (k Kv Ka Kc_nom Ks - Kn) I + Kv Ka Ks Gc D) theta = N Omega + Kv Ka Gc D phi_e,
    e = Ks theta - phi_e, Vd = Ka Gc D e. Returns functions of the input vectors.
    """
    t = _plant() if true is None else true
    n = t if nominal is None else nominal
    s = 2j * np.pi * f_hz
    a, b = _ab(t, s)
    M = np.array([[a, b], [-b, a]])
    N = -M / s if model == "paper" else -np.array([[t.Je * s, t.H], [-t.H, t.Je * s]])
    an, bn = _ab(n, s)
    D = np.array([[1.0, bn / an], [-bn / an, 1.0]]) if inner else np.eye(2)
    P, g = t.Kv * t.Ka, gc(s)
    kc_nom = n.Kn / (n.Ks * n.Kv * n.Ka)
    L = M + (k * P * kc_nom * t.Ks - t.Kn) * np.eye(2) + P * g * t.Ks * D

    def theta(rate=(0.0, 0.0), excite=(0.0, 0.0)):
        return np.linalg.solve(L, N @ np.asarray(rate) + P * g * D @ np.asarray(excite))

    def drive(rate=(0.0, 0.0), excite=(0.0, 0.0)):
        e = t.Ks * theta(rate, excite) - np.asarray(excite)
        return t.Ka * g * D @ e

    return SimpleNamespace(theta=theta, drive=drive, s=s, a=a, b=b, N=N)


def _seed_O(p, s):
    """Seed Eq. 9."""
    a, b = _ab(p, s)
    return np.array([[b * b, a * b], [-a * b, b * b]]) / (a * a + b * b)


def _db(x):
    return 20.0 * math.log10(abs(x))


# --- the claim table ------------------------------------------------------------------


def test_default_parameters_are_table1(params):
    r, e = params.rotor, params.electronics
    assert (r.Jz, r.Je[0], r.spin_rpm, r.C[0]) == (TABLE1.Jz, TABLE1.Je, TABLE1.rpm, TABLE1.C)
    assert (e.Kv[0], e.Ka[0], e.Ks[0], e.Kn[0], e.dac_limit_v) == (
        TABLE1.Kv, TABLE1.Ka, TABLE1.Ks, TABLE1.Kn, TABLE1.dac)


def test_claim_ids_are_unique_and_complete(rep):
    ids = [c.id for c in rep.claims]
    assert len(ids) == len(set(ids))
    assert set(REQUIRED_IDS) <= set(ids)
    for c in rep.claims:
        assert c.model in ("paper", "rigid-body", "both"), c.id
        assert c.description and c.unit and c.where and c.note, c.id
        assert math.isfinite(c.value), c.id
    with pytest.raises(KeyError):
        rep.claim("no such claim")


TABLE1_DERIVED = {
    "H": H,
    "lambda": LAM,
    "Kc": TABLE1.Kn / (TABLE1.Ks * TABLE1.Kv * TABLE1.Ka),
    "nutation_hz": H / TABLE1.Je / (2 * math.pi),
    "negative_stiffness_hz": math.sqrt(TABLE1.Kn / TABLE1.Je) / (2 * math.pi),
    "range_dps": TABLE1.Ka * TABLE1.dac * TABLE1.Kv / H / DEG,
}


@pytest.mark.parametrize("claim_id", sorted(TABLE1_DERIVED))
def test_table1_arithmetic(rep, claim_id):
    assert rep.claim(claim_id).value == pytest.approx(TABLE1_DERIVED[claim_id], rel=1e-12)


def test_table1_values_near_the_seed(rep):
    """DESIGN §1: H 1.797e-9, lambda 5.29e-8, Kc 1.156, nutation 399 Hz, range 196 deg/s."""
    for claim_id, rel in (("H", 0.005), ("lambda", 0.001), ("Kc", 0.005),
                          ("nutation_hz", 0.005), ("range_dps", 0.005)):
        claim = rep.claim(claim_id)
        assert claim.value == pytest.approx(claim.seed_value, rel=rel), claim_id


def test_scale_factor_is_h_over_kv_at_the_lowest_frequency(rep, gc):
    claim = rep.claim("scale_factor_mv_per_dps")
    h_over_kv = H / TABLE1.Kv * 1e3 * DEG
    assert claim.value == pytest.approx(h_over_kv, rel=1e-4)
    # The same point from the loop equations: rigid body, Kc only, rate about x -> drive_y.
    loop = _numpy_loop(FREQUENCY_HZ[0], gc, model="rigid-body")
    mine = abs(loop.drive(rate=(1.0, 0.0))[1]) * 1e3 * DEG
    assert claim.value == pytest.approx(mine, rel=1e-9)
    assert f"{FREQUENCY_HZ[0]:g} Hz" in claim.description


def test_stiffness_increase_from_the_controller_polynomials(rep, params, gc):
    claim = rep.claim("stiffness_increase_pct")
    ref = params.controller.stiffness_ref_hz
    loop_stiffness = TABLE1.Ks * TABLE1.Ka * TABLE1.Kv * gc(2j * math.pi * ref)
    mine = 100.0 * (abs(loop_stiffness) / abs(loop_stiffness - TABLE1.Kn) - 1.0)
    assert claim.value == pytest.approx(mine, abs=1e-9)
    assert claim.value == pytest.approx(30.3, abs=1e-6)  # the design specification
    quoted = [float(x) for x in re.findall(r"(\d+(?:\.\d+)?)\s*Hz", claim.note)]
    assert any(x == pytest.approx(ref, rel=1e-3) for x in quoted), claim.note


def test_no_decoupling_coupling_paper_is_eq6_exact(rep, gc):
    """Seed Eq. 6, middle expression: (1 + c G11)/(c G12), c = Ks Ka Kv Gc, G of Eq. 5."""
    s = 2j * math.pi * 1.0
    a, b = _ab(_plant(), s)
    delta = a * a + b * b
    g11, g12 = a / delta, -b / delta
    c = TABLE1.Ks * TABLE1.Ka * TABLE1.Kv * gc(s)
    eq6 = _db((1.0 + c * g11) / (c * g12))
    assert rep.claim("coupling_1hz_db_plain_paper").value == pytest.approx(eq6, abs=1e-6)


def test_no_decoupling_coupling_rigid_body_from_the_loop_equations(rep, gc):
    v = _numpy_loop(1.0, gc, model="rigid-body").drive(rate=(1.0, 0.0))
    assert rep.claim("coupling_1hz_db_plain_rigid_body").value == pytest.approx(
        _db(v[0] / v[1]), abs=1e-6)


def test_inner_coupling_rigid_body_is_je_s_over_h(rep):
    """With D = M/a, Vd is proportional to N Omega: coupling Je w / H (DESIGN: -52 dB)."""
    expected = _db(TABLE1.Je * 2 * math.pi * 1.0 / H)
    value = rep.claim("coupling_1hz_db_inner_rigid_body").value
    assert value == pytest.approx(expected, abs=0.1)
    assert value == pytest.approx(-52.0, abs=0.5)
    # ... and +20 dB/decade (the seed's "proportional to frequency") across 0.1-10 Hz.
    curve = rate_coupling_db(rep.responses["inner/rigid-body"])
    log_f = np.log10(rep.responses["inner/rigid-body"].frequency_hz)
    at = [float(np.interp(x, log_f, curve)) for x in (-1.0, 0.0, 1.0)]
    assert np.diff(at) == pytest.approx([20.0, 20.0], abs=0.1)


def test_inner_coupling_paper_is_a_over_b(rep):
    """Paper form, N = -M/s: Vd is proportional to D e_x, so the ratio is D11/D21 = -a/b."""
    a, b = _ab(_plant(), 2j * math.pi * 1.0)
    assert rep.claim("coupling_1hz_db_inner_paper").value == pytest.approx(_db(a / b),
                                                                           abs=1e-6)


@pytest.mark.parametrize("claim_id", ["coupling_1hz_db_full_paper",
                                      "coupling_1hz_db_full_rigid_body_rigid_outer"])
def test_exact_outer_decouplers_reach_the_floating_point_floor(rep, claim_id):
    assert rep.claim(claim_id).value < -250.0


def test_seed_outer_decoupler_removes_almost_nothing_on_the_rigid_body(rep):
    full = rep.claim("coupling_1hz_db_full_rigid_body").value
    inner = rep.claim("coupling_1hz_db_inner_rigid_body").value
    assert abs(full - inner) < 1.0
    # Analytically: rate_out = O(s) Vd with Vd proportional to N e_x (DESIGN §1).
    s = 2j * math.pi * 1.0
    N = -np.array([[TABLE1.Je * s, H], [-H, TABLE1.Je * s]])
    v = _seed_O(_plant(), s) @ N[:, 0]
    assert full == pytest.approx(_db(v[0] / v[1]), abs=1e-6)


@pytest.mark.parametrize("f_hz", [1.0, 10.0])
def test_position_attenuation_is_the_floating_point_floor(rep, gc, f_hz):
    assert rep.claim(f"position_attenuation_{f_hz:g}hz_db").value > 250.0
    # The coupling D removes is real: the loop without D, solved here, agrees with the
    # reproduction's I1 curve.
    mine = _numpy_loop(f_hz, gc).theta(excite=(1.0, 0.0))[1] * TABLE1.Ks
    frf = mesg.closed_loop_frf(mesg.Loop.build(rep.params, mesg.LoopOptions("stiffness"),
                                               design=rep.design), np.array([f_hz]))
    assert abs(frf.path("excite_x", "pos_y")[0]) == pytest.approx(abs(mine), rel=1e-9)


def test_seed_outer_decoupler_leaves_the_excitation_coupling_unchanged(rep):
    """With D the drive of an x excitation is Ka Gc e_x (1, -b/a) (Eq. 7, positions
    decoupled); Eq. 9's O maps it to (0, -b/a): the y output is exactly unchanged."""
    s = 2j * math.pi * 10.0
    a, b = _ab(_plant(), s)
    column = np.array([1.0, -b / a])
    out = _seed_O(_plant(), s) @ column
    assert abs(out[0]) < 1e-12 * abs(b / a)
    assert abs(out[1] / column[1] - 1.0) < 1e-12
    assert abs(rep.claim("outer_attenuation_10hz_db").value) < 1e-9


def test_closed_loop_flatness(rep):
    f = np.geomspace(10.0, 100.0, 2001)
    loop = mesg.Loop.build(rep.params, mesg.LoopOptions("stiffness"), design=rep.design)
    deviation = np.max(np.abs(mesg.db(mesg.closed_loop_frf(loop, f).path("excite_x",
                                                                            "pos_x"))))
    claim = rep.claim("closed_loop_flatness_db")
    assert claim.value == pytest.approx(deviation, abs=0.01)
    assert claim.value < 0.5  # "flat at 0 dB from 10 to 100 Hz" (seed §3.1)


def test_resonance_peaks(rep):
    f = np.geomspace(1.0, 2000.0, 200_001)
    peaks = {}
    for name, options in (("c1", mesg.LoopOptions("plain")),
                          ("c2", mesg.LoopOptions("stiffness", stiffness_comp=1.0)),
                          ("c3", mesg.LoopOptions("stiffness", stiffness_comp=2.0))):
        loop = mesg.Loop.build(rep.params, options, design=rep.design)
        peaks[name] = float(np.max(mesg.db(mesg.closed_loop_frf(loop, f).path("excite_x",
                                                                               "pos_x"))))
        assert rep.claim(f"resonance_peak_db_{name}").value == pytest.approx(peaks[name],
                                                                             abs=0.02)
    # The C2 note says whether the seed's "smallest peak with proper compensation" holds.
    smallest = min(peaks, key=peaks.get)
    assert ("not reproduced" in rep.claim("resonance_peak_db_c2").note) == (smallest != "c2")


# --- responses and stability ----------------------------------------------------------


def test_response_keys(rep):
    expected = {f"{c}/{m}" for c in ("plain", "stiffness", "inner") for m in ("paper",
                                                                             "rigid-body")}
    expected |= {"full/paper/outer=paper", "full/rigid-body/outer=paper",
                 "full/rigid-body/outer=rigid-body", "C1", "C2", "C3"}
    assert set(rep.responses) == expected
    for frf in rep.responses.values():
        np.testing.assert_array_equal(frf.frequency_hz, FREQUENCY_HZ)


def test_stability_verdicts_and_hidden_nutation(rep):
    for key, report in rep.stability.items():
        expected = "marginal" if key == "full/rigid-body/outer=rigid-body" else "stable"
        assert report.verdict == expected, key
    # D keeps the true rotor's modes in the loop: the roots of det M(s) = 0, i.e.
    # (Je s^2 + C s)^2 + (H s + lambda)^2 (seed Eq. 5's Delta).
    je, c = TABLE1.Je, TABLE1.C
    roots = np.roots([je * je, 2 * je * c, c * c + H * H, 2 * H * LAM, LAM * LAM])
    nutation_roots = roots[np.abs(roots) > 2 * math.pi * 100]
    kept = [p.value for p in rep.stability["inner/paper"].poles if p.note == "rotor nutation"]
    assert len(kept) == 2
    for pole in kept:
        assert np.min(np.abs(nutation_roots - pole)) < 1e-6 * abs(pole)


# --- the mismatch study ---------------------------------------------------------------


def _mismatched_nominal(params, parameter, error):
    mapping = params.to_mapping()
    section = "rotor" if parameter in mapping["rotor"] else "electronics"
    mapping[section][parameter] = mapping[section][parameter] * (1.0 + error)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)
        return params_from_mapping({}, base=mapping)


def _attenuation(rep, parameter, error, f_hz=1.0):
    nominal = _mismatched_nominal(rep.params, parameter, error)
    f = np.array([f_hz])
    paths = []
    for configuration in ("stiffness", "inner"):
        loop = mesg.Loop.build(rep.params, mesg.LoopOptions(configuration), nominal=nominal,
                               design=rep.design)
        paths.append(mesg.closed_loop_frf(loop, f).path("excite_x", "pos_y")[0])
    return _db(paths[0] / paths[1])


def _numpy_attenuation(gc, parameter, error, f_hz=1.0):
    key = {"lambda": "lam"}.get(parameter, parameter)
    nominal = _plant(**{key: getattr(_plant(), key) * (1.0 + error)})
    without_d = _numpy_loop(f_hz, gc, nominal=nominal).theta(excite=(1.0, 0.0))[1]
    with_d = _numpy_loop(f_hz, gc, inner=True, nominal=nominal).theta(excite=(1.0, 0.0))[1]
    return _db(without_d / with_d)


def test_mismatch_study_covers_the_decoupler_parameters(rep):
    assert {r.parameter for r in rep.mismatch} == {"Je", "C", "H", "lambda", "Kn", "Ks"}
    for result in rep.mismatch:
        assert result.relative_error[0] == pytest.approx(MISMATCH_RANGE[0])
        assert result.relative_error[-1] == pytest.approx(MISMATCH_RANGE[1])
        assert set(result.at_seed) == set(SEED_POSITION_ATTENUATION_DB)
    assert SEED_POSITION_ATTENUATION_DB == {"simulated": 16.85, "measured": 14.36}
    # At least one imperfection of this kind reaches the seed's figure (DESIGN §1).
    assert any(r.at_seed["simulated"] is not None for r in rep.mismatch)


@pytest.mark.parametrize("parameter", ["Je", "C", "H", "lambda", "Kn", "Ks"])
def test_mismatch_at_the_seed_figures(rep, gc, parameter):
    result = next(r for r in rep.mismatch if r.parameter == parameter)
    for label, target in SEED_POSITION_ATTENUATION_DB.items():
        error = result.at_seed[label]
        if error is None:
            assert np.all(result.attenuation_db > target), label
            continue
        assert MISMATCH_RANGE[0] <= error <= MISMATCH_RANGE[1]
        assert _attenuation(rep, parameter, error) == pytest.approx(target, abs=1e-6)
        # The same from the loop equations written out here.
        assert _numpy_attenuation(gc, parameter, error) == pytest.approx(target, abs=1e-4)
    if result.at_seed["simulated"] is None:
        assert np.all(result.attenuation_db > 16.85)
    # The grid itself, spot-checked at both ends and in the middle.
    for i in (0, result.relative_error.size // 2, -1):
        assert result.attenuation_db[i] == pytest.approx(
            _attenuation(rep, parameter, float(result.relative_error[i])), abs=1e-6)


# ----------------------------------------------------------------------------------
# Digital claims, each against an independent route (simulation, closed forms)
# ----------------------------------------------------------------------------------


def test_digital_range_claim_matches_the_dac_limit(rep, params):
    e = params.electronics
    expected = np.degrees(e.Ka[1] * e.dac_limit_v * e.Kv[1] / params.rotor.H)
    assert rep.claim("measuring_range_digital_dps").value == pytest.approx(expected, rel=5e-3)


def test_max_excitation_claim_is_the_saturation_edge_in_simulation(rep, params):
    from mesg.digital.inputs import Sine
    from mesg.digital.simulate import simulate

    loop = mesg.Loop.build(params, mesg.LoopOptions("inner", "paper"), design=rep.design)
    edge_v = 1e-3 * rep.claim("max_excitation_10hz_mv").value

    def saturates(amplitude):
        return simulate(loop, 1.0, {"excite_x": Sine(amplitude, 10.0)}).any_saturated

    # A sine starting at zero settles without overshoot here: 2 % below the edge the
    # DAC never clips, 2 % above it does.
    assert not saturates(0.98 * edge_v)
    assert saturates(1.02 * edge_v)


def test_digital_position_attenuation_claims_follow_the_digital_frf(rep, params):
    from mesg.digital import digital_frf

    f = np.array([1.0, 10.0])
    inner = mesg.Loop.build(params, mesg.LoopOptions("inner"), design=rep.design)
    plain = mesg.Loop.build(params, mesg.LoopOptions("stiffness"), design=rep.design)
    att = mesg.db(digital_frf(plain, f).path("excite_x", "pos_y")
                  / digital_frf(inner, f).path("excite_x", "pos_y"))
    # The claim interpolates on the report's grid; the curve is smooth (20 dB/decade).
    assert rep.claim("digital_position_attenuation_1hz_db").value == pytest.approx(att[0],
                                                                                  abs=0.05)
    assert rep.claim("digital_position_attenuation_10hz_db").value == pytest.approx(att[1],
                                                                                   abs=0.05)
    assert 30 < att[0] < 200  # finite in the DSP, unlike the continuous floor
