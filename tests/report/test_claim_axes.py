"""Every claim of the reproduction says which axis it is (``mesg.reproduction``'s docstring).

One reproduction of an anisotropic gyro (per-axis Je, C, Kv, Kn that differ by a few to
twenty per cent) is checked claim by claim against closed forms evaluated here from the
set's numbers, and against fresh frequency responses and simulations of the loop itself,
so that axis x and axis y cannot be swapped or mixed without a test failing: axis x is a
rate about x rebalanced by the y torquer (rate_x -> rate_out_y, Kv_y) and the excitation
excite_x (pos_x direct, pos_y across); axis y the mirror. The isotropic Table 1 ids and
values are pinned by ``tests/test_reproduction.py`` and the README's claims table.
"""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from mesg.claims import CLAIM_AXES, axis_ids
from mesg.digital.frf import digital_frf
from mesg.digital.inputs import SmoothStep
from mesg.digital.simulate import simulate
from mesg.errors import ConfigurationError
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.mismatch import mismatched
from mesg.params import params_from_mapping
from mesg.report.page import figure_of
from mesg.report.readings import readings
from mesg.report.writer import claims_markdown_table, summary_document
from mesg.reproduction import CLAIMS, FREQUENCY_HZ, STIFFNESS_CASES, reproduce, seed_loop
from mesg.reproduction_loops import AXIS, swapped_axes
from mesg.seed import TABLE1
from mesg.verification import verification_options

# Table 1 with per-axis rotor and torquer values (a valid rigid body: Jz <= Je_x + Je_y).
ANISOTROPIC = {"rotor": {"Je": [7.0e-13, 7.6e-13], "C": [3.8e-11, 4.6e-11]},
               "electronics": {"Kv": [1.8e-9, 2.0e-9], "Kn": [3.2e-6, 3.5e-6]}}
JE, C = ANISOTROPIC["rotor"]["Je"], ANISOTROPIC["rotor"]["C"]
KV, KN = ANISOTROPIC["electronics"]["Kv"], ANISOTROPIC["electronics"]["Kn"]
JZ, KA, KS = TABLE1["Jz"].value, TABLE1["Ka"].value, TABLE1["Ks"].value
DAC = 1.25  # V, mesg's default (DESIGN §1)
OMEGA = TABLE1["spin_rpm"].value * 2 * math.pi / 60
H = JZ * OMEGA
DEG = math.pi / 180

# Claims of one axis: one per axis here (ids _x, _y), the seed's id on an isotropic set.
PER_AXIS = [
    "lambda", "Kc", "negative_stiffness_hz", "scale_factor_mv_per_dps", "range_dps",
    "stiffness_increase_pct", "closed_loop_flatness_db",
    *(f"resonance_peak_db_c{i}" for i in (1, 2, 3)),
    *(f"coupling_1hz_db_{c}_{m}" for c in ("plain", "kc_only", "inner", "full")
      for m in ("paper", "rigid_body")),
    "coupling_1hz_db_full_rigid_body_rigid_outer", "position_attenuation_1hz_db",
    "position_attenuation_10hz_db", "outer_attenuation_10hz_db",
    "digital_position_attenuation_1hz_db", "digital_position_attenuation_10hz_db",
    "digital_coupling_1hz_db_full_paper", "digital_coupling_1hz_db_full_paper_no_prewarp",
    "digital_coupling_1hz_db_full_paper_prewarp_nutation", "measuring_range_digital_dps",
    "max_excitation_10hz_mv",
    *(f"design_position_coupling_{f}hz_db_{d}" for f in (10, 100) for d in ("seed", "damped")),
]
# Claims of the whole rotor or loop: one claim, the seed's id.
WHOLE = ["H", "nutation_hz", "open_loop_growth_per_s", "open_loop_whirl_hz",
         *(f"design_{q}_{d}" for q in ("dac_gain_margin_down_db", "dac_phase_margin_deg",
                                       "box_unstable_corners") for d in ("seed", "damped"))]


@pytest.fixture(scope="module")
def params():
    return params_from_mapping(ANISOTROPIC, source="anisotropic test set")


@pytest.fixture(scope="module")
def rep(params):
    return reproduce(params)


def _db(x) -> float:
    return 20 * math.log10(abs(x))


def _pair(rep, claim_id: str) -> tuple[float, float]:
    return tuple(rep.claim(f"{claim_id}_{axis}").value for axis in CLAIM_AXES)


def _mode(s: complex) -> str:
    """A mode as the notes quote it (checked against the notes' own format below)."""
    return f"damping ratio {-s.real / abs(s):.3g} at {abs(s) / (2 * math.pi):.4g} Hz"


# --- the ids ------------------------------------------------------------------------


def test_axis_ids():
    assert axis_ids("range_dps", True) == {"x": "range_dps"}
    assert axis_ids("range_dps", False) == {"x": "range_dps_x", "y": "range_dps_y"}


def test_every_one_axis_claim_is_made_per_axis_and_the_whole_loop_once(rep):
    ids = [c.id for c in rep.claims]
    assert len(ids) == len(set(ids))
    for claim_id in PER_AXIS:
        assert claim_id not in ids, claim_id
        for axis in CLAIM_AXES:
            assert f"{claim_id}_{axis}" in ids, claim_id
            assert rep.axis_claim(claim_id, axis).id == f"{claim_id}_{axis}"
    for claim_id in WHOLE:
        assert claim_id in ids and f"{claim_id}_x" not in ids, claim_id
    # every claim is accounted for: per axis, whole, or a mismatch hypothesis (per axis)
    known = {f"{c}_{a}" for c in PER_AXIS for a in CLAIM_AXES} | set(WHOLE)
    rest = [i for i in ids if i not in known]
    assert rest and all(re.fullmatch(r"mismatch_\w+_10hz_db_[xy]", i) for i in rest), rest


def test_the_axis_convention(rep):
    """axis x: rate_x -> rate_out_y (drive_y), excite_x -> pos_x / pos_y."""
    x, y = AXIS["x"], AXIS["y"]
    assert (x.rate, x.sensing, x.cross, x.drive, x.excite, x.pos, x.pos_cross) == (
        "rate_x", "rate_out_y", "rate_out_x", "drive_y", "excite_x", "pos_x", "pos_y")
    assert (y.rate, y.sensing, y.drive, y.pos_cross, y.index, y.torquer) == (
        "rate_y", "rate_out_x", "drive_x", "pos_x", 1, 0)
    with pytest.raises(ConfigurationError, match="axis 'z'"):
        AXIS["x"].__class__("z")
    for axis in CLAIM_AXES:  # descriptions name the axis's own signals
        assert f"rate_{axis} -> drive_{'y' if axis == 'x' else 'x'}" in \
            rep.claim(f"scale_factor_mv_per_dps_{axis}").description
        assert f"excite_{axis} -> pos_{axis}" in \
            rep.claim(f"closed_loop_flatness_db_{axis}").description


# --- the per-channel parameters --------------------------------------------------------


def test_parameters_per_tilt_channel(rep):
    lam = [c * OMEGA for c in C]
    kc = [kn / (KS * kv * KA) for kn, kv in zip(KN, KV, strict=True)]
    still = [math.sqrt(kn / je) / (2 * math.pi) for kn, je in zip(KN, JE, strict=True)]
    for claim_id, expected in (("lambda", lam), ("Kc", kc), ("negative_stiffness_hz", still)):
        values = _pair(rep, claim_id)
        np.testing.assert_allclose(values, expected, rtol=1e-12, err_msg=claim_id)
        assert abs(values[0] / values[1] - 1) > 3e-3, claim_id  # the axes differ
    assert rep.claim("H").value == pytest.approx(H, rel=1e-12)


def test_nutation_is_one_mode_of_both_axes_with_the_free_rotors_damping(rep):
    """H/sqrt(Je_x Je_y); its damping from det M(s) = 0 written out here:
    (Je_x s^2 + C_x s)(Je_y s^2 + C_y s) + (H s + lambda_x)(H s + lambda_y) = 0."""
    claim = rep.claim("nutation_hz")
    assert claim.value == pytest.approx(H / math.sqrt(JE[0] * JE[1]) / (2 * math.pi), rel=1e-12)
    lam = [c * OMEGA for c in C]
    quartic = np.polyadd(np.polymul([JE[0], C[0], 0.0], [JE[1], C[1], 0.0]),
                         np.polymul([H, lam[0]], [H, lam[1]]))
    roots = np.roots(quartic)
    nutation = roots[np.argmax(roots.imag)]
    assert abs(nutation) / (2 * math.pi) == pytest.approx(claim.value, rel=5e-3)
    assert _mode(nutation) in claim.note
    # lambda roughly halves the damping of (-C + iH)/Je: the real part is about
    # -C/Je + C/Jz (Table 1-like Jz ~ 2 Je)
    mean_c, mean_je = math.sqrt(C[0] * C[1]), math.sqrt(JE[0] * JE[1])
    assert -nutation.real == pytest.approx(mean_c / mean_je - mean_c / JZ, rel=0.05)


def test_open_loop_bound_is_the_anisotropic_gyroscopic_one(rep):
    """The undamped rotor with negative springs is held by spin alone iff
    H^2 > (sqrt(Je_x Kn_y) + sqrt(Je_y Kn_x))^2: checked on the rotor's own poles with
    C = lambda = 0 and the spin 2 % either side of the bound."""
    from mesg.reproduction import gyroscopic_bound, open_loop_poles

    bound = (math.sqrt(JE[0] * KN[1]) + math.sqrt(JE[1] * KN[0])) ** 2
    note = rep.claim("open_loop_growth_per_s").note
    assert f"(sqrt(Je_x Kn_y) + sqrt(Je_y Kn_x))^2 = {bound:.3g}" in note
    assert f"H^2 = {H * H:.3g} <" in note
    for factor, held in ((1.02, True), (0.98, False)):
        spin = math.sqrt(factor * bound) / JZ * 60 / (2 * math.pi)
        undamped = params_from_mapping({"rotor": {"Je": JE, "C": 0.0, "spin_rpm": spin},
                                        "electronics": {"Kn": KN}})
        assert gyroscopic_bound(undamped) == pytest.approx(bound, rel=1e-12)
        growth = float(np.max(open_loop_poles(undamped).real))
        if held:
            assert abs(growth) < 1e-6 * float(np.max(np.abs(open_loop_poles(undamped))))
        else:
            assert growth > 1.0


# --- per rate axis ---------------------------------------------------------------------


def test_range_and_scale_factor_use_the_other_axiss_torquer(rep):
    """axis x: Ka dac Kv_y / H and H / Kv_y; axis y: the x torquer's."""
    range_x, range_y = (KA * DAC * KV[1] / H / DEG, KA * DAC * KV[0] / H / DEG)
    np.testing.assert_allclose(_pair(rep, "range_dps"), (range_x, range_y), rtol=1e-12)
    np.testing.assert_allclose(_pair(rep, "scale_factor_mv_per_dps"),
                               (H / KV[1] * 1e3 * DEG, H / KV[0] * 1e3 * DEG), rtol=1e-4)
    # the static and the simulated range are the same axis now (both within 0.1 %)
    np.testing.assert_allclose(_pair(rep, "measuring_range_digital_dps"),
                               (range_x, range_y), rtol=1e-3)
    assert "Kv_y" in rep.claim("range_dps_x").description
    assert "H/Kv_x = " in rep.claim("scale_factor_mv_per_dps_y").note


def test_axis_y_range_holds_in_a_simulation_of_the_loop_itself(rep, params):
    """Axis y's simulated range came from the axes-swapped set: a rate about y on the
    set's own DSP loop just below it rebalances, just above it saturates."""
    loop = Loop.build(params, seed_loop("inner", "rigid-body"), design=rep.design)
    limit = rep.claim("measuring_range_digital_dps_y").value
    for factor, saturates in ((0.995, False), (1.005, True)):
        run = simulate(loop, 0.8, {"rate_y": SmoothStep(math.radians(factor * limit), 0.5)})
        assert (run.any_saturated or run.lost_at_s is not None) == saturates, factor


def test_rate_coupling_per_axis_from_fresh_responses(rep):
    """rate_x -> rate_out_x over rate_x -> rate_out_y (axis x) and the mirror, at 1 Hz;
    the rigid body's inner loop leaves Je_i s Kv_j / (H Kv_i)."""
    f = np.array([1.0])
    for configuration, label in (("plain", "plain"), ("stiffness", "kc_only"),
                                 ("inner", "inner"), ("full", "full")):
        for model in ("paper", "rigid-body"):
            frf = closed_loop_frf(rep.loop(seed_loop(configuration, model)), f)
            claim_id = f"coupling_1hz_db_{label}_{model.replace('-', '_')}"
            x = _db(frf.path("rate_x", "rate_out_x")[0] / frf.path("rate_x", "rate_out_y")[0])
            y = _db(frf.path("rate_y", "rate_out_y")[0] / frf.path("rate_y", "rate_out_x")[0])
            if label == "full" and model == "paper":  # exact: the floating-point floor
                assert min(_pair(rep, claim_id)) < -250
                continue
            np.testing.assert_allclose(_pair(rep, claim_id), (x, y), atol=1e-9,
                                       err_msg=claim_id)
    inner = _pair(rep, "coupling_1hz_db_inner_rigid_body")
    closed = (_db(JE[0] * 2 * math.pi * KV[1] / (H * KV[0])),
              _db(JE[1] * 2 * math.pi * KV[0] / (H * KV[1])))
    np.testing.assert_allclose(inner, closed, atol=0.05)
    assert abs(inner[0] - inner[1]) > 0.5
    assert f"Je_y s Kv_x/(H Kv_y) = {closed[1]:.1f} dB" in \
        rep.claim("coupling_1hz_db_inner_rigid_body_y").note


# --- per excitation axis ---------------------------------------------------------------


def test_stiffness_increase_per_channel(rep):
    """100 (|g_i| / |g_i - Kn_i| - 1), g_i = Ks Ka Kv_i Gc(j 2 pi f_ref), Gc from the
    design's polynomials."""
    num, den = rep.design.controller.num, rep.design.controller.den
    s = 2j * math.pi * rep.design.reference_hz
    gc = np.polyval(num, s) / np.polyval(den, s)
    expected = [100 * (abs(KS * KA * kv * gc) / abs(KS * KA * kv * gc - kn) - 1)
                for kv, kn in zip(KV, KN, strict=True)]
    values = _pair(rep, "stiffness_increase_pct")
    np.testing.assert_allclose(values, expected, rtol=1e-9)
    assert abs(values[0] - values[1]) > 0.3
    assert "geometric mean" in rep.claim("stiffness_increase_pct_x").note


def test_closed_loop_paths_per_axis(rep):
    """Fig. 10's excite_i -> pos_i, Figs. 6/12's excite_i -> pos_j and Fig. 8's outer
    attenuation, each axis from its own path."""
    for case in STIFFNESS_CASES:
        frf = closed_loop_frf(rep.loop(case.options), FREQUENCY_HZ)
        peaks = [float(np.max(20 * np.log10(np.abs(frf.path(f"excite_{a}", f"pos_{a}")))))
                 for a in CLAIM_AXES]
        np.testing.assert_allclose(_pair(rep, f"resonance_peak_db_{case.name.lower()}"), peaks,
                                   atol=1e-9)
        assert abs(peaks[0] - peaks[1]) > 1e-3
    band = np.geomspace(10.0, 100.0, 401)
    frf = closed_loop_frf(rep.loop(seed_loop("stiffness")), band)
    flat = [float(np.max(np.abs(20 * np.log10(np.abs(frf.path(f"excite_{a}", f"pos_{a}"))))))
            for a in CLAIM_AXES]
    np.testing.assert_allclose(_pair(rep, "closed_loop_flatness_db"), flat, atol=1e-12)
    f = np.array([10.0])
    inner = closed_loop_frf(rep.loop(seed_loop("inner")), f)
    full = closed_loop_frf(rep.loop(seed_loop("full")), f)
    outer = [_db(inner.path("excite_x", "drive_y")[0] / full.path("excite_x", "rate_out_y")[0]),
             _db(inner.path("excite_y", "drive_x")[0] / full.path("excite_y", "rate_out_x")[0])]
    np.testing.assert_allclose(_pair(rep, "outer_attenuation_10hz_db"), outer, atol=1e-9)
    assert "the x output of a y excitation is unchanged" in \
        rep.claim("outer_attenuation_10hz_db_y").note


def test_the_swapped_set_mirrors_every_path(rep, params):
    """Axis y of mesg's x-only analyses is axis x of swapped_axes: continuous and DSP
    responses of the set's axis y equal the swapped set's axis x."""
    swapped = swapped_axes(params)
    assert swapped.rotor.Je == (JE[1], JE[0]) and swapped.electronics.Kv == (KV[1], KV[0])
    f = np.array([1.0, 10.0, 100.0, 400.0])
    for configuration in ("stiffness", "inner", "full"):
        options = seed_loop(configuration, "rigid-body")
        here, there = (Loop.build(p, options, design=rep.design) for p in (params, swapped))
        for response, rtol in ((closed_loop_frf, 1e-12), (digital_frf, 1e-8)):
            a, b = response(here, f), response(there, f)
            for (i, o), (i2, o2) in ((("excite_y", "pos_x"), ("excite_x", "pos_y")),
                                     (("rate_y", "rate_out_x"), ("rate_x", "rate_out_y")),
                                     (("rate_y", "rate_out_y"), ("rate_x", "rate_out_x"))):
                np.testing.assert_allclose(np.abs(a.path(i, o)), np.abs(b.path(i2, o2)),
                                           rtol=rtol)
    skewed = dataclasses.replace(params, electronics=dataclasses.replace(
        params.electronics, pickoff_skew_rad=0.01))
    with pytest.raises(ConfigurationError, match="pickoff_skew_rad"):
        swapped_axes(skewed)


def test_axis_y_mismatch_and_dsp_claims_are_the_sets_own_axis_y(rep, params):
    """A y hypothesis recomputed on the set's own loops (excite_y -> pos_x with the
    mismatched nominal set), and the DSP's y attenuation from its own digital FRF."""
    hypotheses = [c for c in rep.claims if c.id.startswith("mismatch_") and c.id.endswith("_y")]
    assert hypotheses
    result = next(h for r in rep.axis_y.mismatch for h in r.hypotheses)
    nominal = mismatched(params, result.parameter, result.relative_error)
    f = np.array([10.0])
    paths = [closed_loop_frf(Loop.build(params, LoopOptions(c, "rigid-body", inner="seed"),
                                        nominal=nominal, design=rep.design), f)
             for c in ("stiffness", "inner")]
    mine = _db(paths[0].path("excite_y", "pos_x")[0] / paths[1].path("excite_y", "pos_x")[0])
    assert result.attenuation_10hz_db == pytest.approx(mine, abs=1e-6)
    sign = "under" if result.relative_error < 0 else "over"
    claim_id = f"mismatch_{result.parameter.lower()}_{sign}_{result.target}_10hz_db_y"
    assert rep.claim(claim_id).value == result.attenuation_10hz_db
    # the DSP's position attenuation of axis y at 10 Hz (a grid point of neither: the
    # floor interpolates, flat to a few hundredths of a dB there)
    dsp = [digital_frf(rep.loop(seed_loop(c)), f) for c in ("stiffness", "inner")]
    att = _db(dsp[0].path("excite_y", "pos_x")[0] / dsp[1].path("excite_y", "pos_x")[0])
    assert rep.claim("digital_position_attenuation_10hz_db_y").value == \
        pytest.approx(att, abs=0.1)


def test_excitation_limit_per_axis(rep):
    """DAC limit / (k Kc_i) bounds each axis's excitation (the stiffness path carries it)."""
    kc = [kn / (KS * kv * KA) for kn, kv in zip(KN, KV, strict=True)]
    values = _pair(rep, "max_excitation_10hz_mv")
    for value, k in zip(values, kc, strict=True):
        assert value == pytest.approx(1e3 * DAC / k, rel=0.01)
    assert values[0] < values[1]  # Kc_x > Kc_y
    assert "excite_y" in rep.claim("max_excitation_10hz_mv_y").description


def test_design_position_coupling_per_axis(rep):
    for inner in ("seed", "damped"):
        loop = Loop.build(rep.params, verification_options(inner), design=rep.design)
        frf = digital_frf(loop, np.array([10.0, 100.0]))
        for axis, other in (("x", "y"), ("y", "x")):
            expected = 20 * np.log10(np.abs(frf.path(f"excite_{axis}", f"pos_{other}")
                                            / frf.path(f"excite_{axis}", f"pos_{axis}")))
            for f_hz, value in zip((10, 100), expected, strict=True):
                claim = rep.claim(f"design_position_coupling_{f_hz}hz_db_{inner}_{axis}")
                assert claim.value == pytest.approx(value, abs=1e-9)


def test_design_margins_name_the_loop_that_sets_them(rep):
    from mesg.margins import break_point_margins, gain_margins

    for inner in ("seed", "damped"):
        row = rep.design_comparison.rows[inner]
        loop = Loop.build(rep.params, verification_options(inner), design=rep.design)
        dac = break_point_margins(loop, "dac", "digital")
        assert dac.whirl is None  # anisotropic: per axis only
        assert row.down_loop in CLAIM_AXES
        named = dac.axes[CLAIM_AXES.index(row.down_loop)]
        assert gain_margins(named)[0] == pytest.approx(row.down, rel=1e-12)
        assert f"set by the {row.down_loop} loop" in \
            rep.claim(f"design_dac_gain_margin_down_db_{inner}").note
        assert "worst of the x and y loops" in \
            rep.claim(f"design_dac_gain_margin_down_db_{inner}").description


# --- reports -----------------------------------------------------------------------------


def test_readings_quote_axis_x_and_say_so(rep):
    paragraphs = readings(rep)
    for name in ("fig4_rate_coupling", "fig6_position_coupling", "fig10_closed_loop",
                 "scale_factor", "digital_floor", "max_excitation"):
        assert "(axis x, as drawn; the claims ending _y give axis y)" in paragraphs[name], name
    sf = rep.claim("scale_factor_mv_per_dps_x")
    assert f"{sf.value:.2f} mV/(°/s)" in paragraphs["scale_factor"]
    assert f"H/Kv_y = {H / KV[1] * 1e3 * DEG:.2f}" in paragraphs["scale_factor"]
    assert f"C_y/(2 pi Jz) = {C[1] / (2 * math.pi * JZ):.2f} Hz" in paragraphs["scale_factor"]


def test_a_paragraph_rests_on_both_axes(rep):
    """An unstable loop behind axis y's claim withholds the paragraph as axis x's would."""
    from mesg.guard import LoopStability

    unstable = LoopStability("continuous", "unstable", 5.0)
    claims = tuple(dataclasses.replace(c, stability=(unstable,))
                   if c.id == "closed_loop_flatness_db_y" else c for c in rep.claims)
    paragraphs = readings(dataclasses.replace(rep, claims=claims))
    assert paragraphs["fig10_closed_loop"].startswith("unstable loop — not evidence")
    assert "closed_loop_flatness_db_y" in paragraphs["fig10_closed_loop"]


def test_summary_and_tables_carry_both_axes(rep):
    ids = [c["id"] for c in summary_document(rep)["claims"]]
    assert "range_dps_x" in ids and "range_dps_y" in ids and "range_dps" not in ids
    table = claims_markdown_table(rep)
    assert "| `measuring_range_digital_dps_y` |" in table
    for claim_id in PER_AXIS:  # both axes' claims link to the same figure
        assert figure_of(rep.claim(f"{claim_id}_x")) == figure_of(rep.claim(f"{claim_id}_y"))
        # a claim of the formulation alone has none, one of a loop has one
        assert (figure_of(rep.claim(f"{claim_id}_x")) is None) == \
            (claim_id in ("lambda", "Kc", "negative_stiffness_hz")), claim_id


def test_a_skewed_pick_off_says_axis_y_was_not_run(rep, params):
    """With a skewed pick-off there is no swapped mirror: axis y's claims of the x-only
    analyses are nan and say why; no axis-y hypothesis is claimed."""
    skewed = dataclasses.replace(params, electronics=dataclasses.replace(
        params.electronics, pickoff_skew_rad=0.01))
    claims = {c.id: c for c in CLAIMS.evaluate(dataclasses.replace(rep, params=skewed,
                                                                   axis_y=None))}
    for claim_id in ("measuring_range_digital_dps_y", "max_excitation_10hz_mv_y",
                     "digital_position_attenuation_1hz_db_y",
                     "digital_coupling_1hz_db_full_paper_y"):
        assert math.isnan(claims[claim_id].value), claim_id
        assert "not run for axis y" in claims[claim_id].note, claim_id
        assert math.isfinite(claims[claim_id[:-2] + "_x"].value), claim_id
    assert "mismatch study not run for axis y" in claims["position_attenuation_1hz_db_y"].note
    assert not [i for i in claims if i.startswith("mismatch_") and i.endswith("_y")]
