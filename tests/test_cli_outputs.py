"""What a user sees (issue 10): every printed result says what it holds.

* ``mesg params --nominal``: the true plant and the nominal set side by side, each
  parameter's relative error, the derived values of both, and what the nominal set
  builds (Kc, D, O) with the net spring its Kc leaves in the true plant; H and lambda
  once; the JSON holds the same.
* ``mesg stability``, ``simulate``, ``robustness``, ``quantize``: a line naming the loop
  (configuration, formulation, k, decouplers, domain and DSP settings, parameter sets).
* Loop options that would be ignored are refused (exit 2, one line naming the option,
  its value and what is allowed), and ``--outer-damping``'s help states its measured
  price, which is checked here against the library.

In-process through :func:`mesg.cli.main`.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from support.cli import assert_one_line, run

from mesg.cli import build_parser, main
from mesg.cli.common import domain_text, loop_heading, loop_name, loop_record
from mesg.digital import DigitalOptions
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import load_params
from mesg.response import rate_coupling_db
from mesg.summary import format_params_text, params_summary

# Seed Table 1, and the designer's belief of the tests: Je 11.6 % high, Kn 10.7 % low.
JE, KV, KA, KS, KN = 7.17e-13, 1.94e-9, 2.54, 590.0, 3.36e-6
JE_NOM, KN_NOM = 8.0e-13, 3.0e-6
NOMINAL_TOML = f"[rotor]\nJe = {JE_NOM!r}\n[electronics]\nKn = {KN_NOM!r}\n"
TABLE1 = "default (seed Table 1)"


@pytest.fixture(scope="module")
def nominal_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("outputs") / "belief.toml"
    path.write_text(NOMINAL_TOML, encoding="utf-8")
    return str(path)


def _row(text: str, name: str) -> list[str]:
    """The fields after ``name`` of the one line of ``text`` that starts with it."""
    rows = [line for line in text.splitlines() if line.startswith(f"  {name} ")]
    assert len(rows) == 1, (name, rows)
    return rows[0][len(name) + 2:].split()


# --------------------------------------------------------------------------------------
# mesg params --nominal
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def two_sets(nominal_file):
    plant = load_params()
    nominal = load_params(nominal_file, base=plant)
    loop = Loop.build(plant, nominal=nominal)
    return params_summary(plant, nominal, loop.design, inner="damped")


def test_params_text_shows_true_and_nominal_with_the_error(two_sets, nominal_file):
    text = format_params_text(two_sets)
    lines = text.splitlines()
    assert lines[0] == f"true plant (what runs): {TABLE1}"
    assert lines[1] == ("nominal set (what the designer believes: designs Gc, builds Kc, D, "
                        f"O): {TABLE1} + {nominal_file}")
    assert lines[2].split() == ["true", "nominal", "nominal", "error", "unit"]
    # each parameter: true value, nominal value, relative error, unit
    assert _row(text, "Je") == ["7.17e-13", "8e-13", "+11.6", "%", "kg", "m^2"]
    assert _row(text, "Kn") == ["3.36e-06", "3e-06", "-10.7", "%", "N", "m/rad"]
    assert _row(text, "Ks") == ["590", "590", "V/rad"]            # equal: no error
    # H and lambda once, marked as derived from the spin rate
    assert _row(text, "H") == ["1.79699e-09", "1.79699e-09", "N", "m", "s", "(=", "Jz", "x",
                               "spin)"]
    assert sum(line.split()[:1] == ["H"] for line in lines) == 1
    assert sum(line.split()[:1] == ["lambda"] for line in lines) == 1
    assert "(= Jz x spin)" in text and "(= C x spin)" in text
    # derived: the true Kc and the nominal one, which the loop uses
    kc_true, kc_nom = KN / (KS * KV * KA), KN_NOM / (KS * KV * KA)
    assert _row(text, "Kc = Kn/(Ks Kv Ka)")[:4] == [f"{kc_true:.6g}", f"{kc_nom:.6g}",
                                                     "-10.7", "%"]
    assert _row(text, "Kc (the loop's, k = 1)")[:3] == [f"{kc_nom:.6g}", "V/V,", "the"]
    net = _row(text, "net spring at k = 1")
    assert float(net[0]) == pytest.approx(KN_NOM - KN, rel=1e-12)   # -3.6e-7 N m/rad
    assert "-10.7 % of Kn" in text
    assert "from the nominal set's Je, C, H, lambda" in text


def test_params_text_of_one_set_says_it_is_both(capsys):
    plant = load_params()
    loop = Loop.build(plant)
    text = format_params_text(params_summary(plant, plant, loop.design, inner="seed"))
    assert text.splitlines()[0] == f"parameters: {TABLE1} (the true plant and the nominal set)"
    assert _row(text, "Je") == ["7.17e-13", "kg", "m^2"]
    assert sum(line.split()[:1] == ["H"] for line in text.splitlines()) == 1
    assert "net spring" not in text and "nominal error" not in text
    assert "damped D" not in text            # the seed's D adds no damping


def test_params_json_holds_both_sets_their_errors_and_what_the_nominal_builds(two_sets):
    errors = two_sets["nominal_errors"]
    assert errors["rotor"]["Je"] == pytest.approx((JE_NOM - JE) / JE, rel=1e-12)
    assert errors["electronics"]["Kn"] == pytest.approx((KN_NOM - KN) / KN, rel=1e-12)
    assert errors["rotor"]["Jz"] == 0.0 and errors["electronics"]["Kv"] == 0.0
    assert "controller" not in errors
    assert two_sets["derived"]["Kc"][0] == pytest.approx(KN / (KS * KV * KA), rel=1e-14)
    assert two_sets["nominal_derived"]["Kc"][0] == pytest.approx(KN_NOM / (KS * KV * KA),
                                                                 rel=1e-14)
    built = two_sets["built_from_nominal"]
    assert built["Kc"] == two_sets["nominal_derived"]["Kc"]
    assert built["net_stiffness_at_k1_n_m_per_rad"][1] == pytest.approx(KN_NOM - KN,
                                                                        rel=1e-12)
    assert built["net_stiffness_at_k1_of_kn"][0] == pytest.approx(KN_NOM / KN - 1,
                                                                  rel=1e-12)
    # the damped D's knobs scale with the nominal set: c_d = 0.35 H, corner 0.6 x nutation
    nominal = two_sets["nominal_derived"]
    assert built["inner_damping_c_d_n_m_s_per_rad"] == pytest.approx(0.35 * nominal["H"])
    assert built["inner_damping_corner_hz"] == pytest.approx(0.6 * nominal["nutation_hz"])
    json.dumps(two_sets, allow_nan=False)


def test_params_json_errors_per_axis_and_where_they_do_not_apply(tmp_path):
    plant = load_params()
    anisotropic = tmp_path / "aniso.toml"
    anisotropic.write_text("[rotor]\nJe = [7.17e-13, 7.5e-13]\nC = 0.0\n")
    nominal = load_params(anisotropic, base=plant)
    # a true C of 4.21e-11 against a believed 0: -100 %; per axis where either is
    s = params_summary(plant, nominal, Loop.build(plant, nominal=nominal).design)
    assert s["nominal_errors"]["rotor"]["C"] == -1.0
    je = s["nominal_errors"]["rotor"]["Je"]
    assert je[0] == 0.0 and je[1] == pytest.approx(7.5e-13 / JE - 1, rel=1e-12)
    # the other way round, a true 0 has no relative error: null (n/a in the text)
    s = params_summary(nominal, plant, Loop.build(nominal, nominal=plant).design)
    assert s["nominal_errors"]["rotor"]["C"] is None
    assert "n/a" in _row(format_params_text(s), "C")


def test_params_cli_with_nominal_prints_both_sets(capsys, nominal_file):
    code, out, err = run(capsys, "params", "--nominal", nominal_file)
    assert code in (0, 4), err
    assert out.startswith(f"true plant (what runs): {TABLE1}\n")
    assert _row(out, "Je")[:4] == ["7.17e-13", "8e-13", "+11.6", "%"]
    assert re.search(r"^meets specs: (yes|no)$", out, re.M)


# --------------------------------------------------------------------------------------
# The loop a result comes from, named
# --------------------------------------------------------------------------------------

def test_loop_name_has_every_block_the_loop_has():
    plant = load_params()
    assert loop_name(Loop.build(plant, LoopOptions("plain"))) == \
        "the plain loop (rigid-body, stiffness-comp 0)"
    assert loop_name(Loop.build(plant, LoopOptions("stiffness", "paper", 2.0))) == \
        "the stiffness loop (paper, stiffness-comp 2)"
    assert loop_name(Loop.build(plant, LoopOptions("inner", inner="seed"))) == \
        "the inner loop (rigid-body, stiffness-comp 1, inner seed)"
    assert loop_name(Loop.build(plant, LoopOptions("full", outer="rigid-body",
                                                   outer_damping=0.05))) == \
        "the full loop (rigid-body, stiffness-comp 1, inner damped, outer rigid-body zeta 0.05)"


def test_domain_text_names_the_dsp_settings():
    loop = Loop.build(load_params())
    crossover = loop.design.crossover_hz
    assert domain_text(loop, None) == "continuous"
    assert domain_text(loop, DigitalOptions()) == (
        f"digital (tustin prewarped at {crossover:.4g} Hz, the design's crossover; "
        "20000 Hz, compute delay 0.25 samples)")
    assert domain_text(loop, DigitalOptions("matched", 300.0, adc_bits=12)) == (
        "digital (matched, gain matched at 300 Hz; 20000 Hz, compute delay 0.25 samples, "
        "ADC 12 bits over +-10 V)")
    assert domain_text(loop, DigitalOptions("zoh")).startswith("digital (zoh; 20000 Hz")


def test_stability_text_first_line_names_the_loop_and_the_nominal_set(capsys, nominal_file):
    code, out, err = run(capsys, "stability", "--loop", "inner", "--inner", "seed",
                         "--model", "paper", "--nominal", nominal_file)
    lines = out.splitlines()
    assert lines[0] == ("loop: the inner loop (paper, stiffness-comp 1, inner seed), "
                        f"continuous; true plant: {TABLE1}; nominal (designs Gc, builds Kc, "
                        f"D, O): {TABLE1} + {nominal_file}")
    assert lines[1].startswith("verdict: ")
    assert code in (0, 3, 4), err


def test_stability_json_and_text_name_the_digital_loop(capsys):
    args = ["stability", "--outer", "rigid-body", "--outer-damping", "0.05", "--domain",
            "digital", "--method", "tustin", "--prewarp-hz", "400"]
    code, out, err = run(capsys, *args, "--format", "json")
    assert code == 0, err
    record = json.loads(out)["loop"]
    assert record["outer"] == "rigid-body" and record["outer_damping"] == 0.05
    assert record["domain"] == "digital" and record["method"] == "tustin"
    assert record["prewarp_hz"] == 400.0 and record["sample_rate_hz"] == 20000.0
    assert record["label"] == (
        "the full loop (rigid-body, stiffness-comp 1, inner damped, outer rigid-body zeta "
        "0.05), digital (tustin prewarped at 400 Hz; 20000 Hz, compute delay 0.25 samples); "
        f"parameters: {TABLE1}")
    code, out, err = run(capsys, *args)
    assert out.splitlines()[0] == f"loop: {record['label']}"


def test_frf_json_metadata_names_the_loop(capsys):
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--format", "json", "--outer",
                         "rigid-body", "--outer-damping", "0.1")
    assert code == 0, err
    meta = json.loads(out)["metadata"]
    assert meta["outer_damping"] == 0.1
    assert meta["loop"].startswith("the full loop (rigid-body, stiffness-comp 1, inner "
                                   "damped, outer rigid-body zeta 0.1), continuous;")


@pytest.mark.parametrize("domain", [[], ["--domain", "digital", "--method", "matched"]],
                         ids=["continuous", "digital"])
def test_frf_csv_header_and_json_metadata_are_the_same(capsys, tmp_path, domain):
    """The CSV's metadata block (mesg.io.csv_header) and the JSON's metadata: the same
    keys and values, the loop's, and each CSV column's unit."""
    from mesg.io.analyzer import read_csv_header

    args = ["frf", "--loop", "full", "--outer", "rigid-body", "--outer-damping", "0.05",
            "--model", "paper", "--freq-hz", "1,30", *domain]
    code, out, err = run(capsys, *args, "--format", "json")
    assert code == 0, err
    meta = json.loads(out)["metadata"]
    target = tmp_path / "frf.csv"
    code, _, err = run(capsys, *args, "--out", target)
    assert code == 0, err
    header = read_csv_header(target)
    assert header.kind == "frequency response"
    assert header.metadata == meta
    assert (meta["configuration"], meta["model"], meta["outer"], meta["outer_damping"]) == \
        ("full", "paper", "rigid-body", 0.05)
    assert meta["domain"] == ("digital" if domain else "continuous")
    if domain:
        assert meta["method"] == "matched" and meta["prewarp_hz"] > 0
    names = target.read_text(encoding="utf-8").splitlines()[0].split(",")
    units = dict(zip(names, header.column_units, strict=True))
    assert units["frequency_hz"] == "Hz"
    assert units["re(rate_y->rate_out_x)"] == "V/(rad/s)"
    assert units["im(excite_x->pos_y)"] == "V/V"


def test_simulate_csv_names_its_units(capsys, tmp_path):
    from mesg.io.analyzer import read_csv_header

    target = tmp_path / "run.csv"
    code, _, err = run(capsys, "simulate", "--input", "rate_y", "--waveform", "step",
                       "--duration-s", "0.01", "--out", target)
    assert code == 0, err
    header = read_csv_header(target)
    assert header.kind == "simulation run"
    assert header.metadata["units"]["rate_y"] == "rad/s"
    assert header.metadata["units"]["dac_x"] == "V"
    names = target.read_text(encoding="utf-8").splitlines()[0].split(",")
    assert dict(zip(names, header.column_units, strict=True))["time_s"] == "s"
    table = np.loadtxt(target, delimiter=",", comments="#", skiprows=1)
    assert table.shape == (200, len(names))


def test_simulate_summary_starts_with_the_loop_and_the_stimulus(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--loop", "stiffness", "--input", "excite_y",
                         "--waveform", "step", "--start-s", "0.002", "--amplitude-mv", "2",
                         "--duration-s", "0.01", "--method", "zoh", "--out",
                         tmp_path / "run.npz")
    assert code == 0, err
    first = out.splitlines()[0]
    assert first == ("simulate: the stiffness loop (rigid-body, stiffness-comp 1), digital "
                     "(zoh; 20000 Hz, compute delay 0.25 samples); parameters: "
                     f"{TABLE1}; input excite_y: step, amplitude 2 mV, starting at 0.002 s, "
                     "0.01 s run")


def test_robustness_names_its_loop_and_flags_unstable_dampings(capsys):
    code, out, err = run(capsys, "robustness", "--inner", "seed", "--range",
                         "true.Kv=0.8:1.2", "--local-evaluations", "0")
    assert code == 3, err
    lines = out.splitlines()
    assert lines[0].startswith("loop: the inner loop (rigid-body, stiffness-comp 1, inner "
                               "seed), digital (tustin prewarped at ")
    damping = next(line for line in lines if line.startswith("smallest pole damping"))
    worst = float(re.search(r"worst point (-?[\d.e+-]+)", damping).group(1))
    assert worst < 0 and damping.endswith("worst point "
                                          f"{worst:.4g} (UNSTABLE LOOP)"), damping
    nominal = re.search(r"nominal (\S+), worst vertex", damping)
    assert nominal and float(nominal.group(1)) > 0          # stable: not flagged


def test_loop_record_of_a_loop_without_decouplers():
    record = loop_record(Loop.build(load_params(), LoopOptions("plain")))
    assert record["inner"] is None and record["outer"] is None
    assert record["outer_damping"] is None and record["domain"] == "continuous"
    assert "method" not in record
    assert record["label"] == loop_heading(Loop.build(load_params(), LoopOptions("plain")))


# --------------------------------------------------------------------------------------
# Loop options that would be ignored are refused
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("args", "message"), [
    pytest.param(["--outer", "paper", "--outer-damping", "0.05"],
                 "mesg stability: --outer-damping 0.05: --outer paper has no damping to set: "
                 "--outer-damping damps the rigid-body outer decoupler only; add --outer "
                 "rigid-body", id="damping-with-outer-paper"),
    pytest.param(["--outer-damping", "0.05"],
                 "mesg stability: --outer-damping 0.05: --outer paper (the default) has no "
                 "damping to set: --outer-damping damps the rigid-body outer decoupler only; "
                 "add --outer rigid-body", id="damping-with-the-default-outer"),
    pytest.param(["--loop", "plain", "--outer", "rigid-body"],
                 "mesg stability: --outer rigid-body: the plain loop has no outer decoupler "
                 "(only the full loop has O)", id="rigid-body-outer-plain"),
    pytest.param(["--loop", "stiffness", "--outer", "paper"],
                 "mesg stability: --outer paper: the stiffness loop has no outer decoupler "
                 "(only the full loop has O)", id="paper-outer-stiffness"),
    pytest.param(["--loop", "inner", "--outer", "rigid-body", "--outer-damping", "0.1"],
                 "mesg stability: --outer rigid-body: the inner loop has no outer decoupler "
                 "(only the full loop has O)", id="rigid-body-outer-inner"),
    pytest.param(["--loop", "plain", "--inner", "damped"],
                 "mesg stability: --inner damped: the plain loop has no inner decoupler "
                 "(only the inner and full loops have D)", id="inner-plain"),
    pytest.param(["--outer", "rigid-body", "--outer-damping", "-0.1"],
                 "mesg stability: argument --outer-damping: --outer-damping '-0.1': expected "
                 "a damping ratio 0 <= ZETA < 1 (see 'mesg stability --help')",
                 id="negative-damping"),
    pytest.param(["--outer", "rigid-body", "--outer-damping", "nan"],
                 "mesg stability: argument --outer-damping: --outer-damping 'nan': expected "
                 "a damping ratio 0 <= ZETA < 1 (see 'mesg stability --help')",
                 id="nan-damping"),
])
def test_a_loop_option_without_effect_is_refused(capsys, args, message):
    code, out, err = run(capsys, "stability", *args)
    assert code == 2 and out == ""
    assert_one_line(err)
    assert err == message + "\n"


def test_the_same_options_on_frf_and_noise_are_refused(capsys, tmp_path):
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--outer-damping", "0.3")
    assert code == 2 and out == ""
    assert_one_line(err, "mesg frf: --outer-damping 0.3: --outer paper (the default)")
    code, out, err = run(capsys, "noise", "--loop", "inner", "--outer", "rigid-body",
                         "--analytic-only", "--out", tmp_path / "n")
    assert code == 2 and out == ""
    assert_one_line(err, "mesg noise: --outer rigid-body: the inner loop has no outer")
    assert not (tmp_path / "n").exists()


def _help(command: str, capsys) -> str:
    with pytest.raises(SystemExit):
        build_parser().parse_args([command, "--help"])
    return " ".join(capsys.readouterr().out.split())


def test_outer_damping_help_states_its_price(capsys):
    text = _help("stability", capsys)
    assert "20 log10(ZETA/sqrt(1 - ZETA^2)) dB" in text
    assert "-40 dB at 0.01, -26 dB at 0.05, -20 dB at 0.1" in text
    assert "the seed's O gives -52 dB at 1 Hz; only ZETA below 0.0024 beats it" in text
    assert "--loop full only (no other loop has one)" in text


@pytest.mark.parametrize("inner", ["damped", "seed"])
def test_the_price_in_the_help_is_what_the_loop_gives(inner):
    """The rigid-body O with damping zeta: the rate coupling is a flat floor of
    20 log10(zeta / sqrt(1 - zeta^2)) dB (= 20 log10 c/H, c its damping coefficient)
    from DC to 10 Hz, whatever D; the seed's O gives -52 dB at 1 Hz on Table 1."""
    plant = load_params()
    f = np.array([0.1, 1.0, 10.0])
    for zeta, shown in ((0.01, -40.0), (0.05, -26.0), (0.1, -20.0)):
        loop = Loop.build(plant, LoopOptions("full", outer="rigid-body", outer_damping=zeta,
                                             inner=inner))
        coupling = rate_coupling_db(closed_loop_frf(loop, f))
        floor = 20 * math.log10(zeta / math.sqrt(1 - zeta**2))
        np.testing.assert_allclose(coupling, floor, atol=0.05)
        assert round(floor) == shown
    seed_o = rate_coupling_db(closed_loop_frf(Loop.build(plant, LoopOptions(inner=inner)),
                                              np.array([1.0])))[0]
    assert round(seed_o) == -52
    for zeta, beats in ((0.0024, True), (0.0025, False)):
        loop = Loop.build(plant, LoopOptions("full", outer="rigid-body", outer_damping=zeta,
                                             inner=inner))
        assert (rate_coupling_db(closed_loop_frf(loop, np.array([1.0])))[0] < seed_o) == beats


# --------------------------------------------------------------------------------------
# The rigid-body rule of the inertia warning, on the command line
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("rotor", "warned"), [
    pytest.param("Je = [6.5e-13, 9.0e-13]", None, id="anisotropic-within-the-rule"),
    pytest.param("Je = [6.5e-13, 7.0e-13]",
                 "Jz = 1.43e-12 kg m^2 exceeds Je_x + Je_y = 1.35e-12 kg m^2, which no rigid "
                 "body allows", id="anisotropic-beyond-it"),
])
def test_the_inertia_warning_follows_the_triangle_inequality(capsys, tmp_path, rotor,
                                                             warned):
    path = tmp_path / "rotor.toml"
    path.write_text(f"[rotor]\n{rotor}\n", encoding="utf-8")
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--params", path)
    assert code == 0 and out.startswith("frequency_hz,")
    if warned is None:
        assert err == ""
    else:
        assert_one_line(err, f"mesg: warning: {path}: {warned}")


def test_simulate_refuses_a_plot_it_cannot_write_before_it_runs(tmp_path, capsys):
    out = tmp_path / "run.csv"
    code = main(["simulate", "--input", "rate_x", "--waveform", "sine", "--freq-hz", "10",
                 "--amplitude-dps", "1", "--duration-s", "0.05", "--out", str(out),
                 "--plot", str(tmp_path / "run.pdf")])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip() == (f"mesg simulate: --plot {str(tmp_path / 'run.pdf')!r}: expected "
                           "a .png or .svg file")
    assert not out.exists()  # refused before anything ran or was written


def test_params_nominal_notes_how_each_set_resolves_h(tmp_path, capsys):
    nominal = tmp_path / "nominal.toml"
    nominal.write_text("[rotor]\nH = 2.0e-9\n", encoding="utf-8")
    assert main(["params", "--nominal", str(nominal)]) in (0, 4)
    rows = {line.split()[0]: line for line in capsys.readouterr().out.splitlines()
            if line.startswith("  H ") or line.startswith("  lambda ")}
    assert rows["H"].endswith("(true: = Jz x spin; nominal: given, not Jz x spin)")
    assert rows["lambda"].endswith("N m/rad (= C x spin)")  # both sets derive it alike
