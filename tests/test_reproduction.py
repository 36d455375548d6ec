"""The seed reproduction (:func:`mesg.reproduction.reproduce`) against the physics.

Every claim is checked by a route of its own, never against a number copied from the
output: Table 1 arithmetic, the seed's closed forms (Eq. 5, 6, 7, 9) evaluated here with
numpy, a small numpy solve of the loop equations of DESIGN §1 written out in this file,
and fresh ``closed_loop_frf`` calls on grids of our own. The reproduction is the
session's (``table1_reproduction`` in conftest.py); another gyro's is in
``tests/report/test_other_gyro.py``.
"""

from __future__ import annotations

import math
import re
import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import mesg
from mesg.claims import FLOOR_DB, NOT_EVIDENCE
from mesg.errors import MesgWarning
from mesg.guard import LoopStability
from mesg.loop.statespace import loop_statespace
from mesg.params import params_from_mapping
from mesg.reproduction import (
    FIGURE_LOOPS,
    FREQUENCY_HZ,
    MISMATCH_RANGE,
    SEED_POSITION_ATTENUATION_DB,
    STIFFNESS_CASES,
    rate_coupling_db,
    seed_loop,
)

# Seed Table 1 (inputs, not results) and the inferred DAC limit (DESIGN §1).
TABLE1 = SimpleNamespace(Jz=1.43e-12, Je=7.17e-13, rpm=1.2e4, C=4.21e-11, Kv=1.94e-9,
                         Ka=2.54, Ks=590.0, Kn=3.36e-6, dac=1.25)
OMEGA = TABLE1.rpm * 2.0 * math.pi / 60.0
H = TABLE1.Jz * OMEGA
LAM = TABLE1.C * OMEGA
DEG = math.pi / 180.0

REQUIRED_IDS = [
    "H", "lambda", "Kc", "nutation_hz", "negative_stiffness_hz", "open_loop_growth_per_s",
    "open_loop_whirl_hz", "scale_factor_mv_per_dps", "range_dps",
    "stiffness_increase_pct", "closed_loop_flatness_db", "resonance_peak_db_c1",
    "resonance_peak_db_c2", "resonance_peak_db_c3",
    *(f"coupling_1hz_db_{c}_{m}" for c in ("plain", "kc_only", "inner", "full")
      for m in ("paper", "rigid_body")),
    "coupling_1hz_db_full_rigid_body_rigid_outer", "position_attenuation_1hz_db",
    "position_attenuation_10hz_db", "outer_attenuation_10hz_db",
    "digital_position_attenuation_1hz_db", "digital_position_attenuation_10hz_db",
    "digital_coupling_1hz_db_full_paper", "digital_coupling_1hz_db_full_paper_no_prewarp",
    "digital_coupling_1hz_db_full_paper_prewarp_nutation", "measuring_range_digital_dps",
    "max_excitation_10hz_mv",
]
# Claims of the formulation alone: no loop behind them.
FORMULATION_ONLY = {"H", "lambda", "Kc", "nutation_hz", "negative_stiffness_hz",
                    "open_loop_growth_per_s", "open_loop_whirl_hz"}


@pytest.fixture(scope="module")
def params():
    return mesg.load_params()


@pytest.fixture(scope="module")
def rep(table1_reproduction):
    return table1_reproduction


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


def test_every_claim_carries_its_loops_stability(rep):
    """Formulation-only claims carry none; every other claim one LoopStability per loop
    it came from, and its verdict is the worst of them."""
    for c in rep.claims:
        if c.id in FORMULATION_ONLY:
            assert c.stability == () and c.verdict == "none" and c.evidence, c.id
            continue
        assert c.stability, c.id
        assert all(isinstance(s, LoopStability) for s in c.stability), c.id
        assert all(s.domain in ("continuous", "digital") for s in c.stability), c.id
        verdicts = {s.verdict for s in c.stability}
        assert c.verdict == next(v for v in ("unstable", "marginal", "stable")
                                 if v in verdicts), c.id
        assert c.evidence == ("unstable" not in verdicts), c.id
        if not c.evidence:
            assert c.note.startswith(NOT_EVIDENCE), c.id
    digital = [c for c in rep.claims if c.id.startswith(("digital_", "max_excitation",
                                                         "measuring_range_digital"))]
    assert digital and all(s.domain == "digital" and s.method == "tustin"
                           for c in digital for s in c.stability)


def _max_real(loop) -> float:
    """Largest real part of the loop's poles from numpy's eigenvalues (not mesg's
    classification); the paper formulation's two case-angle integrators at 0 dropped."""
    poles = np.linalg.eigvals(loop_statespace(loop).A)
    if loop.options.formulation == "paper":
        poles = poles[np.argsort(np.abs(poles))][2:]
    return float(np.max(poles.real))


CLAIM_LOOPS = {  # claim id -> the loops it came from (configuration, model, k, outer)
    "coupling_1hz_db_plain_paper": [("plain", "paper", None, "paper")],
    "coupling_1hz_db_kc_only_rigid_body": [("stiffness", "rigid-body", None, "paper")],
    "coupling_1hz_db_inner_rigid_body": [("inner", "rigid-body", None, "paper")],
    "coupling_1hz_db_full_paper": [("full", "paper", None, "paper")],
    "coupling_1hz_db_full_rigid_body_rigid_outer": [("full", "rigid-body", None,
                                                     "rigid-body")],
    "resonance_peak_db_c3": [("stiffness", "paper", 2.0, "paper")],
    "position_attenuation_1hz_db": [("stiffness", "paper", None, "paper"),
                                    ("inner", "paper", None, "paper")],
}


@pytest.mark.parametrize("claim_id", sorted(CLAIM_LOOPS))
def test_claim_stability_from_the_eigenvalues(rep, claim_id):
    claim = rep.claim(claim_id)
    assert len(claim.stability) == len(CLAIM_LOOPS[claim_id])
    for status, (configuration, model, k, outer) in zip(claim.stability,
                                                        CLAIM_LOOPS[claim_id], strict=True):
        loop = mesg.Loop.build(rep.params, mesg.LoopOptions(
            configuration, model, k, outer, inner="seed"), design=rep.design)
        growth = _max_real(loop)
        assert status.growth == pytest.approx(growth, rel=1e-6, abs=1e-6)
        if outer == "rigid-body":  # O's undamped poles at the nutation: on the axis
            assert status.verdict == "marginal" and abs(growth) < 1e-6
        else:
            assert status.verdict == ("stable" if growth < 0 else "unstable")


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


def test_range_holds_for_the_rigid_body_only(rep):
    """The paper formulation's scale factor is not flat (lambda/s below C/(2 pi Jz)), so
    a static range exists for the rigid body alone."""
    claim = rep.claim("range_dps")
    assert claim.model == "rigid-body"
    f = np.array([0.1, 10.0])
    ratios = {}
    for model in ("paper", "rigid-body"):
        loop = mesg.Loop.build(rep.params, mesg.LoopOptions("stiffness", model, inner="seed"),
                               design=rep.design)
        sf = np.abs(mesg.closed_loop_frf(loop, f).path("rate_x", "drive_y"))
        ratios[model] = sf[0] / sf[1]
    assert ratios["rigid-body"] == pytest.approx(1.0, abs=0.02)
    assert ratios["paper"] > 1.5
    corner = TABLE1.C / (2 * math.pi * TABLE1.Jz)
    assert f"{corner:.3g} Hz" in claim.note


def test_open_loop_poles_at_speed(rep):
    """The rotor with the negative spring and no control, in complex form:
    Je s^2 + C s - Kn -+ i (H s + lambda) = 0 (det(M - Kn I) = 0)."""
    roots = np.concatenate([np.roots([TABLE1.Je, TABLE1.C + sign * 1j * H,
                                      sign * 1j * LAM - TABLE1.Kn]) for sign in (-1, 1)])
    growing = roots[np.argmax(roots.real)]
    assert growing.real > 0  # spin does not stabilise the negative spring
    assert H * H < 4 * TABLE1.Je * TABLE1.Kn
    growth = rep.claim("open_loop_growth_per_s")
    whirl = rep.claim("open_loop_whirl_hz")
    assert growth.value == pytest.approx(growing.real, rel=1e-9)
    assert whirl.value == pytest.approx(abs(growing.imag) / (2 * math.pi), rel=1e-9)
    np.testing.assert_allclose(np.sort_complex(rep.open_loop), np.sort_complex(roots),
                               rtol=1e-9)
    # The non-spinning figure is kept, and its note gives the poles at speed.
    still = rep.claim("negative_stiffness_hz")
    assert still.value == pytest.approx(math.sqrt(TABLE1.Kn / TABLE1.Je) / (2 * math.pi))
    assert f"{growing.real:+.4g}" in still.note
    assert f"{abs(growing.imag) / (2 * math.pi):.4g}" in still.note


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


def test_kc_only_coupling_paper_is_eq6_exact(rep, gc):
    """Seed Eq. 6, middle expression: (1 + c G11)/(c G12), c = Ks Ka Kv Gc, G of Eq. 5:
    the ideal torquer of Eq. 4, i.e. Kn cancelled by Kc (the seed's Fig. 4 curve)."""
    s = 2j * math.pi * 1.0
    a, b = _ab(_plant(), s)
    delta = a * a + b * b
    g11, g12 = a / delta, -b / delta
    c = TABLE1.Ks * TABLE1.Ka * TABLE1.Kv * gc(s)
    eq6 = _db((1.0 + c * g11) / (c * g12))
    claim = rep.claim("coupling_1hz_db_kc_only_paper")
    assert claim.value == pytest.approx(eq6, abs=1e-6)
    assert claim.seed_value == -56.2


@pytest.mark.parametrize("model", ["paper", "rigid-body"])
def test_coupling_from_the_loop_equations_plain_is_k0(rep, gc, model):
    """``plain`` has no stiffness compensation (k = 0), ``kc_only`` proper (k = 1)."""
    suffix = model.replace("-", "_")
    values = {}
    for label, k in (("plain", 0.0), ("kc_only", 1.0)):
        v = _numpy_loop(1.0, gc, k=k, model=model).drive(rate=(1.0, 0.0))
        values[label] = _db(v[0] / v[1])
        assert rep.claim(f"coupling_1hz_db_{label}_{suffix}").value == pytest.approx(
            values[label], abs=1e-6)
    # They differ: the negative spring is in the plain loop.
    assert abs(values["plain"] - values["kc_only"]) > 0.05
    plain = rep.claim(f"coupling_1hz_db_plain_{suffix}")
    assert plain.seed_value is None and "k = 0" in plain.description


def test_inner_coupling_rigid_body_is_je_s_over_h(rep):
    """With D = M/a, Vd is proportional to N Omega: coupling Je w / H (DESIGN: -52 dB)."""
    expected = _db(TABLE1.Je * 2 * math.pi * 1.0 / H)
    claim = rep.claim("coupling_1hz_db_inner_rigid_body")
    value = claim.value
    assert value == pytest.approx(expected, abs=0.1)
    assert value == pytest.approx(-52.0, abs=0.5)
    assert f"Je s/H = {expected:.1f} dB" in claim.note
    # ... and +20 dB/decade (the seed's "proportional to frequency") across 0.1-10 Hz.
    frf = rep.response(seed_loop("inner", "rigid-body"))
    curve = rate_coupling_db(frf)
    log_f = np.log10(frf.frequency_hz)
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
    assert rep.claim(claim_id).value < -FLOOR_DB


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
    assert rep.claim(f"position_attenuation_{f_hz:g}hz_db").value > FLOOR_DB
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


def test_responses_are_keyed_by_their_loop_options(rep):
    """One key per loop: the figures' nine configurations and C3 (C1 and C2 are the plain
    and stiffness loops); each response is that loop's FRF, rebuilt here from its key."""
    expected = {mesg.LoopOptions(c, m, None, o, inner="seed")
                for c, m, o in [(c, m, "paper") for c in ("plain", "stiffness", "inner", "full")
                                for m in ("paper", "rigid-body")]
                + [("full", "rigid-body", "rigid-body")]}
    expected.add(mesg.LoopOptions("stiffness", "paper", 2.0, inner="seed"))
    assert set(rep.responses) == expected == set(rep.loops)
    assert set(rep.stability) == set(FIGURE_LOOPS) == expected - {
        mesg.LoopOptions("stiffness", "paper", 2.0, inner="seed")}
    f = FREQUENCY_HZ[::300]
    for options, frf in rep.responses.items():
        np.testing.assert_array_equal(frf.frequency_hz, FREQUENCY_HZ)
        fresh = mesg.closed_loop_frf(mesg.Loop.build(rep.params, options, design=rep.design), f)
        np.testing.assert_allclose(frf.data[::300], fresh.data, rtol=1e-9, atol=1e-300)
    # The accessors normalise: an explicit default k, an outer of a loop without O.
    c2 = mesg.LoopOptions("stiffness", "paper", 1.0, inner="seed")
    assert rep.response(c2) is rep.responses[mesg.LoopOptions("stiffness", "paper",
                                                              inner="seed")]
    assert rep.loop_status(mesg.LoopOptions("inner", "paper", outer="rigid-body",
                                            inner="seed")) is rep.loops[seed_loop("inner")]
    assert [(c.name, c.k, c.options.configuration.value) for c in STIFFNESS_CASES] == [
        ("C1", 0.0, "plain"), ("C2", 1.0, "stiffness"), ("C3", 2.0, "stiffness")]
    with pytest.raises(KeyError, match="inner/paper/inner=damped"):
        rep.response(mesg.LoopOptions("inner", "paper"))  # mesg's damped D: not computed


def test_stability_verdicts_and_hidden_nutation(rep):
    rigid_outer = seed_loop("full", "rigid-body", outer="rigid-body")
    for options, report in rep.stability.items():
        expected = "marginal" if options == rigid_outer else "stable"
        assert report.verdict == expected, options
    # D keeps the true rotor's modes in the loop: the roots of det M(s) = 0, i.e.
    # (Je s^2 + C s)^2 + (H s + lambda)^2 (seed Eq. 5's Delta).
    je, c = TABLE1.Je, TABLE1.C
    roots = np.roots([je * je, 2 * je * c, c * c + H * H, 2 * H * LAM, LAM * LAM])
    nutation_roots = roots[np.abs(roots) > 2 * math.pi * 100]
    kept = [p.value for p in rep.stability_report(seed_loop("inner")).poles
            if p.note == "rotor nutation"]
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


def _loops(rep, parameter, error):
    nominal = _mismatched_nominal(rep.params, parameter, error)
    return [mesg.Loop.build(rep.params, mesg.LoopOptions(configuration, inner="seed"),
                            nominal=nominal, design=rep.design)
            for configuration in ("stiffness", "inner")]


def _attenuation(rep, parameter, error, f_hz=1.0):
    f = np.array([f_hz])
    paths = [mesg.closed_loop_frf(loop, f).path("excite_x", "pos_y")[0]
             for loop in _loops(rep, parameter, error)]
    return _db(paths[0] / paths[1])


def _numpy_attenuation(gc, parameter, error, f_hz=1.0):
    key = {"lambda": "lam"}.get(parameter, parameter)
    nominal = _plant(**{key: getattr(_plant(), key) * (1.0 + error)})
    without_d = _numpy_loop(f_hz, gc, nominal=nominal).theta(excite=(1.0, 0.0))[1]
    with_d = _numpy_loop(f_hz, gc, inner=True, nominal=nominal).theta(excite=(1.0, 0.0))[1]
    return _db(without_d / with_d)


def _digital_max_abs_z(loop, options=None) -> float:
    """Largest |z| of the DSP loop from numpy's eigenvalues; the paper formulation's two
    case-angle integrators (z = 1) dropped."""
    from mesg.digital.model import DigitalOptions, digital_loop

    z = np.linalg.eigvals(digital_loop(loop, options or DigitalOptions()).linear().A)
    if loop.options.formulation == "paper":
        z = z[np.argsort(np.abs(z - 1.0))][2:]
    return float(np.max(np.abs(z)))


def test_mismatch_study_searches_both_signs(rep):
    assert {r.parameter for r in rep.mismatch} == {"Je", "C", "H", "lambda", "Kn", "Ks"}
    for result in rep.mismatch:
        e = result.relative_error
        assert e[0] == pytest.approx(MISMATCH_RANGE[0])
        assert e[-1] == pytest.approx(MISMATCH_RANGE[1])
        assert np.all(np.diff(e) > 0) and (e < 0).sum() == (e > 0).sum()
        assert result.stable.shape == e.shape
        assert set(result.at_seed) == {"simulated", "measured"}


@pytest.mark.parametrize("parameter", ["Je", "C", "H", "lambda", "Kn", "Ks"])
def test_mismatch_grid_and_its_stability(rep, gc, parameter):
    result = next(r for r in rep.mismatch if r.parameter == parameter)
    # Spot checks at both ends and next to 0 on either side: attenuation from fresh FRFs
    # and from the loop equations written out here, stability from numpy's eigenvalues.
    half = result.relative_error.size // 2
    for i in (0, half - 1, half, -1):
        error = float(result.relative_error[i])
        assert result.attenuation_db[i] == pytest.approx(_attenuation(rep, parameter, error),
                                                         abs=1e-6)
        assert result.attenuation_db[i] == pytest.approx(
            _numpy_attenuation(gc, parameter, error), abs=1e-3)
        growth = max(_max_real(loop) for loop in _loops(rep, parameter, error))
        assert bool(result.stable[i]) == (growth < 0), (parameter, error, growth)
    values = result.attenuation_db[result.stable]
    if values.size:
        assert result.stable_minimum_db == pytest.approx(float(values.min()))


def _hypotheses(rep):
    return [h for r in rep.mismatch for h in r.hypotheses]


def test_every_hypothesis_reproduces_its_seed_figure_and_its_stability(rep, gc):
    hypotheses = _hypotheses(rep)
    assert hypotheses
    for h in hypotheses:
        target = SEED_POSITION_ATTENUATION_DB[h.target]
        assert MISMATCH_RANGE[0] <= h.relative_error <= MISMATCH_RANGE[1]
        assert _attenuation(rep, h.parameter, h.relative_error) == pytest.approx(target,
                                                                               abs=1e-6)
        assert _numpy_attenuation(gc, h.parameter, h.relative_error) == pytest.approx(
            target, abs=1e-4)
        assert h.attenuation_10hz_db == pytest.approx(
            _numpy_attenuation(gc, h.parameter, h.relative_error, 10.0), abs=1e-4)
        loops = _loops(rep, h.parameter, h.relative_error)
        continuous = [_max_real(loop) < 0 for loop in loops]
        digital = [_digital_max_abs_z(loop) < 1 for loop in loops]
        assert [s.stable for s in h.stability] == continuous + digital, h.label
        assert h.stable == all(continuous + digital)


def test_seed_figures_come_from_unstable_and_stable_hypotheses(rep, gc):
    """Independently of the study: a Kn under-estimate gives 16.85 dB at 1 Hz in an
    unstable loop, the Kn over-estimate that gives it is stable but misses 8.58 dB at
    10 Hz, and the study flags and excludes the first."""
    from scipy.optimize import brentq

    def root(low, high):
        return brentq(lambda e: _numpy_attenuation(gc, "Kn", e) - 16.85, low, high)

    under, over = root(-0.89, -0.05), root(0.05, 5.0)
    assert max(_max_real(loop) for loop in _loops(rep, "Kn", under)) > 0
    assert max(_max_real(loop) for loop in _loops(rep, "Kn", over)) < 0
    assert abs(_numpy_attenuation(gc, "Kn", over, 10.0) - 8.58) > 1.0
    found = [h for h in _hypotheses(rep) if h.parameter == "Kn" and h.target == "simulated"]
    assert sorted(h.relative_error for h in found) == pytest.approx([under, over], abs=1e-4)
    flagged = min(found, key=lambda h: h.relative_error)
    assert not flagged.stable and not flagged.fits_both
    claim = rep.claim("mismatch_kn_under_simulated_10hz_db")
    assert not claim.evidence and claim.note.startswith(NOT_EVIDENCE)
    assert rep.claim("mismatch_kn_over_simulated_10hz_db").evidence
    result = next(r for r in rep.mismatch if r.parameter == "Kn")
    assert result.at_seed["simulated"] == pytest.approx(over, abs=1e-6)
    # The 1 Hz note names the unstable hypothesis only among the excluded.
    note = rep.claim("position_attenuation_1hz_db").note
    candidates, _, excluded = note.partition("excluded")
    assert flagged.label not in candidates.split("16.85 dB")[1] and flagged.label in excluded


def test_fits_both_needs_stability_and_the_10hz_figure(rep):
    for h in _hypotheses(rep):
        assert h.fits_both == (h.stable and abs(h.attenuation_10hz_db - 8.58) <= 1.0)
    both = [h.label for h in _hypotheses(rep) if h.fits_both]
    note = rep.claim("position_attenuation_1hz_db").note
    assert ("no stable hypothesis" in note) == (not both)


def test_an_injected_unstable_hypothesis_is_excluded(rep, monkeypatch):
    """Make every loop with an over-estimated nominal Kn unstable: the study flags those
    hypotheses, at_seed drops them, and the note lists them as excluded only."""
    import mesg.mismatch as study
    from mesg.reproduction import _mismatch_note

    true_kn = rep.params.electronics.Kn[0]
    honest = study.loop_stability

    def injected(loop, options=None, domain=None):
        status = honest(loop, options, domain)
        if loop.nominal.electronics.Kn[0] > true_kn * 1.01:
            return LoopStability(status.domain, "unstable", 1.0 if options is None else 1.1,
                                 status.method)
        return status

    monkeypatch.setattr(study, "loop_stability", injected)
    (result,) = study.mismatch_study(rep.params, rep.design, ("Kn",))
    over = [h for h in result.hypotheses if h.relative_error > 0]
    assert over and all(not h.stable and not h.fits_both for h in over)
    assert not result.stable[result.relative_error > 0.011].any()
    assert all(v is None or v < 0 for v in result.at_seed.values())
    parts = _mismatch_note((result,), math.inf, "").split("; ")
    excluded = [part for part in parts if NOT_EVIDENCE in part]
    candidates = [part for part in parts if " dB (" in part and " from " in part]
    assert excluded and candidates
    for h in over:
        assert any(h.label in part for part in excluded), h.label
        assert not any(h.label in part for part in candidates), h.label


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

    loop = mesg.Loop.build(params, mesg.LoopOptions("inner", "paper", inner="seed"),
                           design=rep.design)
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
    inner = mesg.Loop.build(params, mesg.LoopOptions("inner", inner="seed"), design=rep.design)
    plain = mesg.Loop.build(params, mesg.LoopOptions("stiffness"), design=rep.design)
    att = mesg.db(digital_frf(plain, f).path("excite_x", "pos_y")
                  / digital_frf(inner, f).path("excite_x", "pos_y"))
    # The claim interpolates on the report's grid; the curve is smooth (20 dB/decade).
    assert rep.claim("digital_position_attenuation_1hz_db").value == pytest.approx(att[0],
                                                                                  abs=0.05)
    assert rep.claim("digital_position_attenuation_10hz_db").value == pytest.approx(att[1],
                                                                                   abs=0.05)
    assert 30 < att[0] < 200  # finite in the DSP, unlike the continuous floor


def _full_paper(rep, **changes):
    return mesg.Loop.build(rep.params, mesg.LoopOptions("full", "paper", inner="seed",
                                                        **changes), design=rep.design)


def test_digital_floor_for_three_prewarps(rep):
    """Tustin without prewarp, prewarped at the crossover (the default), at the
    nutation: each claim from a fresh digital FRF, each loop stable by its eigenvalues."""
    from mesg.digital import digital_frf
    from mesg.digital.model import DigitalOptions

    nutation = H / TABLE1.Je / (2 * math.pi)
    f = np.array([1.0])
    loop = _full_paper(rep)
    for claim_id, prewarp in (("digital_coupling_1hz_db_full_paper", None),
                              ("digital_coupling_1hz_db_full_paper_no_prewarp", 1e-2),
                              ("digital_coupling_1hz_db_full_paper_prewarp_nutation",
                               nutation)):
        options = DigitalOptions(prewarp_hz=prewarp)
        value = float(rate_coupling_db(digital_frf(loop, f, options))[0])
        claim = rep.claim(claim_id)
        assert claim.value == pytest.approx(value, abs=0.1), claim_id
        assert claim.seed_value == -102.0
        assert claim.evidence == (_digital_max_abs_z(loop, options) < 1), claim_id
    floor = rep.digital_floor
    assert floor.options["tustin"].prewarp_hz is None
    assert floor.options["tustin_nutation"].prewarp_hz == pytest.approx(nutation, rel=1e-3)
    # The choice is named, and it matters: tens of dB between the three.
    values = [rep.claim(i).value for i in ("digital_coupling_1hz_db_full_paper",
                                           "digital_coupling_1hz_db_full_paper_no_prewarp",
                                           "digital_coupling_1hz_db_full_paper_prewarp_nutation")]
    assert max(values) - min(values) > 20.0
    assert "crossover" in rep.claim("digital_coupling_1hz_db_full_paper").description
    note = rep.claim("digital_coupling_1hz_db_full_paper").note
    for v in values:
        assert f"{v:.0f} dB" in note


def test_no_number_from_an_unstable_dsp_is_quoted(rep):
    """ZOH and matched leave the hidden nutation mode unstable here (eigenvalues): their
    floors are drawn, flagged, and quoted nowhere."""
    from mesg.digital import digital_frf
    from mesg.digital.model import DigitalOptions
    from mesg.report.readings import defaults_text, readings

    text = " ".join([c.note for c in rep.claims] + list(readings(rep).values())
                    + [t for _, t in defaults_text(rep)])
    loop = _full_paper(rep)
    for method in ("zoh", "matched"):
        options = DigitalOptions(method=method)
        unstable = _digital_max_abs_z(loop, options) > 1
        assert rep.digital_floor.stability[method]["full"].unstable == unstable
        if not unstable:
            continue
        value = float(rate_coupling_db(digital_frf(loop, np.array([1.0]), options))[0])
        assert f"{value:.1f} dB" not in text, method


def test_max_excitation_is_set_by_the_stiffness_path(rep, params):
    """The DAC command is Gc D e + k Kc pos; in the continuous loop, scaling Gc by 10 or
    100 leaves the limit where the DSP claim puts it (pos ~ the excitation, so the
    command is ~ k Kc phi_e); the note names that path and the rotor's tilt there."""
    import dataclasses

    claim = rep.claim("max_excitation_10hz_mv")
    f = np.array([10.0])
    kc = TABLE1.Kn / (TABLE1.Ks * TABLE1.Kv * TABLE1.Ka)
    for scale in (1.0, 10.0, 100.0):
        design = dataclasses.replace(rep.design, controller=dataclasses.replace(
            rep.design.controller, gain=rep.design.controller.gain * scale))
        loop = mesg.Loop.build(params, mesg.LoopOptions("inner", "paper", inner="seed"),
                               design=design)
        assert _max_real(loop) < 0
        frf = mesg.closed_loop_frf(loop, f)
        command = [frf.path("excite_x", f"drive_{a}")[0] / TABLE1.Ka
                   + kc * frf.path("excite_x", f"pos_{a}")[0] for a in "xy"]
        edge_mv = 1e3 * TABLE1.dac / max(abs(c) for c in command)
        assert edge_mv == pytest.approx(claim.value, rel=5e-3), scale
    assert claim.value == pytest.approx(1e3 * TABLE1.dac / kc, rel=5e-3)
    assert "stiffness path" in claim.note and "higher-gain" not in claim.note
    tilt_mrad = claim.value / TABLE1.Ks  # theta ~ phi_e / Ks inside the bandwidth
    quoted = float(re.search(r"tilts ([\d.]+) mrad", claim.note).group(1))
    assert quoted == pytest.approx(tilt_mrad, rel=0.02)


@pytest.mark.parametrize("gap_mrad", [1.0, 3.0])
def test_max_excitation_note_checks_the_gap(rep, params, gap_mrad):
    """With [rotor] gap_m and radius_m the note says whether the rim touches at the DAC
    limit: tilt = amplitude / Ks (in the bandwidth) against gap / radius."""
    from mesg.reproduction_digital import _excitation_claim

    mapping = params.to_mapping()
    mapping["rotor"].update(gap_m=gap_mrad * 1e-6, radius_m=1e-3)
    with_gap = params_from_mapping({}, base=mapping, source="with gap")

    def build(configuration, model="paper"):
        return mesg.Loop.build(with_gap, mesg.LoopOptions(configuration, model, inner="seed"),
                               design=rep.design)

    claim = _excitation_claim(with_gap, build)
    tilt_mrad = claim.value / TABLE1.Ks
    touches = tilt_mrad >= gap_mrad
    assert ("touches the electrodes" in claim.note) == touches
    assert ("clears the electrodes" in claim.note) == (not touches)
    assert f"{gap_mrad:.3g} mrad" in claim.note


def test_design_comparison_puts_the_seed_d_beside_the_damped_default(rep, params):
    """The report's robust-design claims: the seed's D misses the DSP margin specs and
    leaves box corners unstable, the damped default meets them and holds the box; the
    GM values close the DSP loop onto the unit circle when applied at the DAC."""
    from mesg.digital.model import digital_loop
    from mesg.verification import verification_options

    spec = params.controller

    def value(quantity, inner):
        return rep.claim(f"design_{quantity}_{inner}").value

    assert value("dac_gain_margin_down_db", "seed") < spec.min_gain_margin_db
    assert value("dac_phase_margin_deg", "seed") < spec.min_phase_margin_deg
    assert value("box_unstable_corners", "seed") > 0
    assert value("dac_gain_margin_down_db", "damped") >= spec.min_gain_margin_db
    assert value("dac_phase_margin_deg", "damped") >= spec.min_phase_margin_deg
    assert value("box_unstable_corners", "damped") == 0
    for inner in ("seed", "damped"):
        claim = rep.claim(f"design_dac_gain_margin_down_db_{inner}")
        assert claim.evidence and claim.stability[0].domain == "digital"
        loop = mesg.Loop.build(params, verification_options(inner), design=rep.design)
        lure = digital_loop(loop)
        k = 10 ** (-claim.value / 20)  # a common gain change of both axes (whirl mode)
        A = lure.A + lure.Bq @ lure.Cq + k * lure.Bs @ (lure.Cs + lure.Fs @ lure.Cq)
        assert np.max(np.abs(np.linalg.eigvals(A))) == pytest.approx(1.0, abs=1e-6)
    curves = rep.design_comparison.return_difference
    seed_min = float(np.min(curves["seed", "forward"]))
    damped_min = float(np.min(curves["damped", "forward"]))
    assert seed_min < 0.2 < damped_min  # the dip near the nutation, and its lift


def test_why_not_exact_names_what_in_the_parameters_breaks_the_exact_decouplings(table1):
    """The notes' reason is computed from the set in use (was 'anisotropic or mismatched
    set' whatever the cause)."""
    from mesg.params import params_from_mapping
    from mesg.reproduction import why_not_exact

    assert why_not_exact(table1) == "rounding of this parameter set"
    filtered = params_from_mapping({"electronics": {"antialias_hz": 9000.0}})
    assert "9000 Hz pick-off filter" in why_not_exact(filtered)
    assert "anisotropic" not in why_not_exact(filtered)
    skewed = params_from_mapping({"rotor": {"Je": [7.17e-13, 7.6e-13]},
                                  "electronics": {"antialias_hz": 9000.0}})
    assert why_not_exact(skewed).startswith("an anisotropic set and the 9000 Hz")


# --- the nutation's damping, quoted as what it is ----------------------------------------


def _quote(pole: complex) -> str:
    """How the notes quote a mode (three digits of damping ratio, four of frequency)."""
    return f"damping ratio {-pole.real / abs(pole):.3g} at {abs(pole) / (2 * math.pi):.4g} Hz"


def _least_damped(values: np.ndarray) -> complex:
    values = values[np.abs(values) > 0]
    return complex(values[np.argmin(-values.real / np.abs(values))])


def test_free_rotor_nutation_damping_from_its_closed_form(rep):
    """The free rotor's nutation pole is the root of Je s^2 + (C - iH) s - i lambda = 0
    near iH/Je (det M(s) = 0 in complex form, DESIGN §1). Its damping ratio is about
    C (Jz - Je)/(Jz H): lambda = C omega moves the real part from -C/Je to about
    -C/Je + C/Jz, half the (-C + iH)/Je of a rotor without it on Table 1 (Jz ~ 2 Je).
    The nutation claim, the pole map and the seed's design note quote that pole."""
    from mesg.report.readings import readings

    roots = np.roots([TABLE1.Je, TABLE1.C - 1j * H, -1j * LAM])
    free = complex(roots[np.argmax(np.abs(roots))])
    zeta = -free.real / abs(free)
    assert zeta == pytest.approx(TABLE1.C * (TABLE1.Jz - TABLE1.Je) / (TABLE1.Jz * H), rel=0.01)
    without_lambda = (-TABLE1.C + 1j * H) / TABLE1.Je
    assert -without_lambda.real / abs(without_lambda) == pytest.approx(2 * zeta, rel=0.01)
    seed_row = rep.design_comparison.rows["seed"]
    assert seed_row.nutation_continuous == pytest.approx(free, rel=1e-9)
    for text in (rep.claim("nutation_hz").note,
                 rep.claim("design_dac_gain_margin_down_db_seed").note,
                 readings(rep)["pole_map"]):
        assert _quote(free) in text


@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_each_loops_nutation_mode_is_its_least_damped_pole(rep, params, inner):
    """The design comparison's nutation modes against numpy's eigenvalues of the loop that
    runs (inner configuration, rigid body): continuous, and the 20 kHz DSP's as
    s = ln z / T. On Table 1 the mode followed is the least damped pole of either loop,
    which is what the notes say."""
    from mesg.digital.model import digital_loop
    from mesg.verification import verification_options

    row = rep.design_comparison.rows[inner]
    loop = mesg.Loop.build(params, verification_options(inner), design=rep.design)
    continuous = _least_damped(np.linalg.eigvals(loop_statespace(loop).A))
    z = np.linalg.eigvals(digital_loop(loop).linear().A)
    sampled = _least_damped(np.log(z[np.abs(z) > 1e-300]) * params.electronics.sample_rate_hz)
    for mine, theirs in ((row.nutation_continuous, continuous),
                         (row.nutation_digital, sampled)):
        assert mine.real == pytest.approx(theirs.real, rel=1e-6)
        assert abs(mine.imag) == pytest.approx(abs(theirs.imag), rel=1e-6)
    assert row.damping == pytest.approx(-sampled.real / abs(sampled), rel=1e-9)
    assert row.nutation_is_least_damped
    note = rep.claim(f"design_dac_gain_margin_down_db_{inner}").note
    assert f"{_quote(sampled)} in the 20 kHz DSP" in note
    assert _quote(continuous) in note
    nutation_hz = H / TABLE1.Je / (2 * math.pi)
    if inner == "seed":  # the DSP moves the free rotor's mode only a little
        assert abs(sampled) / (2 * math.pi) == pytest.approx(nutation_hz, rel=0.05)
    else:  # the damped D moves it down and damps it
        assert abs(continuous) / (2 * math.pi) < 0.8 * nutation_hz
        assert -continuous.real / abs(continuous) > 0.3
