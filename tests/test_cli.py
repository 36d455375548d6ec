"""The ``mesg`` command line: errors as one line and an exit status, never a traceback;
the documented output formats; the same numbers as the library.

Most runs are in-process (``mesg.cli.main`` with ``capsys``); two are real subprocesses,
to show what reaches a terminal.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from support.cli import run

import mesg

INPUTS = ["rate_x", "rate_y", "excite_x", "excite_y"]
OUTPUTS = ["pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y"]

# Seed Table 1, for independent arithmetic.
JZ, JE, RPM, C = 1.43e-12, 7.17e-13, 1.2e4, 4.21e-11
KV, KA, KS, KN = 1.94e-9, 2.54, 590.0, 3.36e-6
OMEGA = RPM * 2.0 * math.pi / 60.0
H = JZ * OMEGA
SCALE_MV_PER_DPS = H / KV * 1e3 * math.pi / 180.0
RANGE_DPS = KA * 1.25 / (H / KV) * 180.0 / math.pi

HEADER = "# parameter file under test\n\n"
KEY_LINE = 4


def write(tmp_path, text: str, name: str = "params.toml") -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.endswith("\n"), repr(err)
    assert err.count("\n") == 1, repr(err)
    assert "Traceback" not in err
    assert "internal error" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------------------
# Bad parameter files: (file text, message fragments); exit 1, one line
# --------------------------------------------------------------------------------------

def _value(section: str, key: str, toml_value: str) -> str:
    return f"{HEADER}[{section}]\n{key} = {toml_value}\n"


LINE = f"(line {KEY_LINE})"

FILE_RULES = [
    pytest.param("[rotr]\nJz = 1.43e-12\n", ["unknown section [rotr]", "did you mean 'rotor'"],
                 id="unknown-section"),
    pytest.param(_value("rotor", "Jee", "7e-13"), [LINE, "Jee", "did you mean 'Je'"],
                 id="unknown-key"),
    pytest.param(_value("rotor", "Je", '"big"'), [LINE, "Je = 'big'", "> 0"], id="string"),
    pytest.param(_value("electronics", "Ka", "true"), [LINE, "Ka = True", "> 0"], id="bool"),
    pytest.param(_value("electronics", "Kv", "{ a = 1 }"), [LINE, "Kv = {'a': 1}"],
                 id="table"),
    pytest.param(_value("rotor", "Je", "nan"), [LINE, "Je = nan", "finite"], id="nan"),
    pytest.param(_value("rotor", "Jz", "inf"), [LINE, "Jz = inf", "finite"], id="inf"),
    pytest.param(_value("rotor", "Jz", "0"), [LINE, "Jz = 0", "> 0"], id="Jz-0"),
    pytest.param(_value("rotor", "Je", "-7.17e-13"), [LINE, "Je = -7.17e-13", "> 0"],
                 id="Je-neg"),
    pytest.param(_value("electronics", "Kv", "0"), [LINE, "Kv = 0", "> 0"], id="Kv-0"),
    pytest.param(_value("electronics", "Ka", "-2.54"), [LINE, "Ka = -2.54", "> 0"],
                 id="Ka-neg"),
    pytest.param(_value("electronics", "Ks", "0"), [LINE, "Ks = 0", "> 0"], id="Ks-0"),
    pytest.param(_value("rotor", "spin_rpm", "0"), [LINE, "spin_rpm = 0", "> 0"],
                 id="spin-0"),
    pytest.param(_value("electronics", "dac_limit_v", "-1.25"),
                 [LINE, "dac_limit_v = -1.25", "> 0"], id="dac-neg"),
    pytest.param(_value("electronics", "sample_rate_hz", "0"),
                 [LINE, "sample_rate_hz = 0", "> 0"], id="fs-0"),
    pytest.param(_value("rotor", "C", "-1e-11"), [LINE, "C = -1e-11", ">= 0"], id="C-neg"),
    pytest.param(_value("electronics", "compute_delay_samples", "-1"),
                 [LINE, "compute_delay_samples = -1", ">= 0"], id="delay-neg"),
    pytest.param(_value("rotor", "Je", "[7e-13, 7e-13, 7e-13]"),
                 [LINE, "Je = [7e-13, 7e-13, 7e-13]", "exactly 2", "got 3"], id="pair-len"),
    pytest.param(_value("rotor", "Jz", "[1.43e-12, 1.43e-12]"),
                 [LINE, "Jz = [1.43e-12, 1.43e-12]", "a number > 0"], id="list-for-scalar"),
    pytest.param("[rotor]\nJz = 1.43e-12\nJe = = 3\n", ["TOML syntax error", "line 3"],
                 id="toml-syntax"),
    pytest.param("[controller]\nnum = [1.0, 2.0]\n", ["num", "'den' is missing"],
                 id="num-without-den"),
    pytest.param("[controller]\nnum = [1.0, 2.0, 3.0]\nden = [1.0, 4.0]\n",
                 ["(line 2)", "num", "proper", "degree 2", "degree 1"], id="improper"),
    pytest.param("[controller]\nnum = [0.0, 1.0]\nden = [1.0, 4.0]\n",
                 ["(line 2)", "num = [0.0, 1.0]", "leading coefficient"], id="leading-zero"),
]


@pytest.mark.parametrize(("text", "fragments"), FILE_RULES)
def test_bad_params_file(capsys, tmp_path, text, fragments):
    path = write(tmp_path, text)
    code, out, err = run(capsys, "params", "--params", path)
    assert code == 1
    assert out == ""
    assert_one_line(err, "mesg: error:", path, *fragments)


@pytest.mark.parametrize("command", [
    ["frf", "--freq-hz", "1"],
    ["stability"],
])
def test_bad_params_file_in_every_command(capsys, tmp_path, command):
    path = write(tmp_path, _value("rotor", "Jee", "7e-13"))
    code, out, err = run(capsys, *command, "--params", path)
    assert code == 1
    assert out == ""
    assert_one_line(err, path, LINE, "Jee", "did you mean 'Je'")


def test_bad_nominal_file(capsys, tmp_path):
    plant = write(tmp_path, "[electronics]\nKs = 600.0\n", "true.toml")
    nominal = write(tmp_path, _value("electronics", "Kn", "nan"), "nominal.toml")
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--params", plant,
                         "--nominal", nominal)
    assert code == 1
    assert out == ""
    assert_one_line(err, "nominal.toml", LINE, "Kn = nan")


def test_missing_params_file(capsys, tmp_path):
    path = str(tmp_path / "absent.toml")
    code, out, err = run(capsys, "params", "--params", path)
    assert code == 1
    assert out == ""
    assert_one_line(err, path, "no such parameter file")


def test_directory_as_params_file(capsys, tmp_path):
    code, _, err = run(capsys, "params", "--params", str(tmp_path))
    assert code == 1
    assert_one_line(err, str(tmp_path), "cannot read parameter file")


def test_odd_value_prints_a_one_line_warning(capsys, tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1.6e-12\n")
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--params", path)
    assert code == 0
    assert out.startswith("frequency_hz,")
    lines = err.splitlines()
    assert lines and all(line.startswith("mesg: warning: ") for line in lines)
    assert "exceeds 2" in err and "Traceback" not in err


def test_error_with_newline_in_key_is_one_line(capsys, tmp_path):
    path = write(tmp_path, '[rotor]\n"Je\\nx" = 1\n')
    code, _, err = run(capsys, "params", "--params", path)
    assert code == 1
    assert_one_line(err, "unknown key")


def test_zero_negative_stiffness_is_not_an_internal_error(capsys, tmp_path):
    path = write(tmp_path, "[electronics]\nKn = 0\n")
    code, _, err = run(capsys, "params", "--params", path)
    assert code in (0, 1)
    assert "internal error" not in err


def test_huge_integer_is_a_file_error(capsys, tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1" + "0" * 400 + "\n")
    code, _, err = run(capsys, "params", "--params", path)
    assert code == 1
    assert_one_line(err, "Jz")


def test_zero_negative_stiffness_with_explicit_controller(capsys, tmp_path):
    path = write(tmp_path, "[electronics]\nKn = 0\n[controller]\nnum = [1.0e3]\n"
                 "den = [1.0, 1.0e4]\n")
    code, out, err = run(capsys, "params", "--params", path, "--format", "json")
    assert code in (0, 4), err  # 4: this arbitrary Gc may miss the margin specs
    summary = json.loads(out)
    assert summary["verification"]["meets_specs"] == (code == 0)
    assert summary["derived"]["Kc"] == [0.0, 0.0]
    assert summary["controller"]["designed"] is False


@pytest.mark.parametrize(("text", "verdict"), [
    # C = 0: D's b/a is an integrator and the hidden nutation modes are undamped, so the
    # loop is marginal: accepted, its FRF flagged (one warning line, a "#" comment line).
    ("[rotor]\nC = 0\n", "marginal"),
    ("[electronics]\ncompute_delay_samples = 0\n", "stable"),
])
def test_zero_values_accepted(capsys, tmp_path, text, verdict):
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--params", write(tmp_path, text))
    assert code == 0, err
    if verdict == "stable":
        assert err == ""
        assert out.startswith("frequency_hz,")
    else:
        assert_one_line(err, "mesg: warning:", "continuous loop marginal", "(MARGINAL LOOP)")
        header, comment = out.splitlines()[:2]
        assert comment.startswith("# stability: continuous loop marginal")
        assert header.startswith("frequency_hz,")


# --------------------------------------------------------------------------------------
# Bad arguments
# --------------------------------------------------------------------------------------

ARGUMENT_ERRORS = [
    pytest.param(["frf", "--loop", "bogus", "--freq-hz", "1"], ["--loop", "'bogus'", "plain"],
                 id="loop-bogus"),
    pytest.param(["frf", "--f-min", "0", "--f-max", "10"], ["--f-min", "'0'", "> 0"],
                 id="f-min-0"),
    pytest.param(["frf", "--f-min", "1", "--f-max", "10", "--points", "0"],
                 ["--points", "'0'", "1 to"], id="points-0"),
    pytest.param(["frf", "--freq-hz", "1,abc"], ["--freq-hz", "'abc'", "number"],
                 id="freq-hz-abc"),
    pytest.param(["frf", "--freq-hz", "1", "--stiffness-comp", "-1"],
                 ["--stiffness-comp", "'-1'", ">= 0"], id="stiffness-comp-neg"),
    pytest.param(["stability", "--model", "flexible"], ["--model", "'flexible'", "rigid-body"],
                 id="model-bogus"),
    pytest.param(["frf", "--freq-hz", "1", "--format", "xml"], ["--format", "'xml'", "csv"],
                 id="format-bogus"),
    pytest.param(["frf"], ["--freq-hz", "--f-min"], id="no-grid"),
    pytest.param(["bogus"], ["'bogus'"], id="command-bogus"),
]


@pytest.mark.parametrize(("args", "fragments"), ARGUMENT_ERRORS)
def test_bad_argument(capsys, args, fragments):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert out == ""
    assert_one_line(err, *fragments)


# Errors in how arguments combine: caught after parsing.
ARGUMENT_COMBINATIONS = [
    pytest.param(["frf", "--f-min", "10", "--f-max", "1"], ["--f-max 1", "--f-min 10"],
                 id="f-max-below-f-min"),
    pytest.param(["frf", "--f-min", "10", "--f-max", "10"], ["--f-max 10", "--f-min 10"],
                 id="f-max-equal-f-min"),
    pytest.param(["frf", "--f-min", "10"], ["--f-min", "--f-max"], id="f-min-alone"),
    pytest.param(["frf", "--freq-hz", "1", "--f-max", "10"], ["--f-max", "--freq-hz"],
                 id="f-max-with-freq-hz"),
    pytest.param(["frf", "--loop", "plain", "--stiffness-comp", "1", "--freq-hz", "1"],
                 ["plain", "stiffness_comp = 1"], id="plain-with-stiffness-comp"),
    pytest.param(["stability", "--outer", "rigid-body", "--outer-damping", "1"],
                 ["--outer-damping '1'", "0 <= ZETA < 1"], id="outer-damping-1"),
]


@pytest.mark.parametrize(("args", "fragments"), ARGUMENT_COMBINATIONS)
def test_bad_argument_combination(capsys, args, fragments):
    code, out, err = run(capsys, *args)
    assert code != 0
    assert out == ""
    assert_one_line(err, *fragments)


@pytest.mark.parametrize("args", [
    ["frf", "--f-min", "10", "--f-max", "1"],
    ["frf", "--loop", "plain", "--stiffness-comp", "1", "--freq-hz", "1"],
])
def test_bad_argument_combination_exits_2(capsys, args):
    code, _, _ = run(capsys, *args)
    assert code == 2


def test_out_into_missing_folder(capsys, tmp_path):
    target = tmp_path / "missing" / "frf.json"
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--out", str(target))
    assert code == 1
    assert out == ""
    assert_one_line(err, str(target), "does not exist")
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------
# Success paths
# --------------------------------------------------------------------------------------

def test_params_text(capsys):
    code, out, err = run(capsys, "params")
    assert code == 0 and err == ""
    lines = [line for line in out.splitlines() if line.strip().startswith("scale factor")]
    assert len(lines) == 1
    assert "mV/(deg/s)" in lines[0]
    assert rel(float(lines[0].split()[2]), SCALE_MV_PER_DPS) < 1e-5
    assert "measuring range" in out and "nutation" in out


def test_params_json(capsys):
    code, out, err = run(capsys, "params", "--format", "json")
    assert code == 0 and err == ""
    summary = json.loads(out)
    controller = summary["controller"]
    num, den = controller["num"], controller["den"]
    assert isinstance(num, list) and isinstance(den, list)
    assert all(isinstance(x, float) for x in num + den)
    assert den[0] == 1.0
    assert len(num) <= len(den)
    design = mesg.design_controller(mesg.load_params()).controller
    np.testing.assert_allclose(num, design.num.real, rtol=1e-15)
    np.testing.assert_allclose(den, design.den.real, rtol=1e-15)
    d = summary["derived"]
    assert rel(d["H"], H) < 1e-14
    assert rel(d["lambda"][0], C * OMEGA) < 1e-14
    assert rel(d["Kc"][0], KN / (KS * KV * KA)) < 1e-14
    assert rel(d["nutation_hz"], H / JE / (2 * math.pi)) < 1e-14
    assert rel(d["negative_stiffness_hz"][1], math.sqrt(KN / JE) / (2 * math.pi)) < 1e-14
    assert rel(d["scale_factor_mv_per_dps"][0], SCALE_MV_PER_DPS) < 1e-14
    assert rel(d["range_dps"][1], RANGE_DPS) < 1e-14
    assert summary["parameters"]["rotor"]["Jz"] == JZ


def test_params_json_with_nominal(capsys, tmp_path):
    nominal = write(tmp_path, "[rotor]\nC = 5.0e-11\n", "nominal.toml")
    code, out, err = run(capsys, "params", "--format", "json", "--nominal", nominal)
    assert code == 0, err
    summary = json.loads(out)
    assert summary["parameters"]["rotor"]["C"] == C
    assert summary["nominal_parameters"]["rotor"]["C"] == 5.0e-11
    assert rel(summary["nominal_parameters"]["rotor"]["lambda"], 5.0e-11 * OMEGA) < 1e-15
    assert "nominal.toml" in summary["nominal_source"]
    # the nominal set's error against the true one, and what it builds
    assert summary["nominal_errors"]["rotor"]["C"] == pytest.approx(5.0e-11 / C - 1,
                                                                    rel=1e-12)
    assert summary["nominal_errors"]["rotor"]["Je"] == 0.0
    assert rel(summary["nominal_derived"]["lambda"][0], 5.0e-11 * OMEGA) < 1e-15
    assert rel(summary["derived"]["lambda"][0], C * OMEGA) < 1e-15
    assert summary["built_from_nominal"]["net_stiffness_at_k1_n_m_per_rad"] == [0.0, 0.0]


def _frf_from_json(text: str):
    document = json.loads(text)
    assert set(document) >= {"frequency_hz", "responses"}
    responses = document["responses"]
    assert isinstance(responses, list) and len(responses) == 24
    for response in responses:
        assert set(response) == {"input", "output", "re", "im"}
    pairs = [(r["input"], r["output"]) for r in responses]
    assert sorted(pairs) == sorted(itertools.product(INPUTS, OUTPUTS))
    return document


def _assert_same(document, frf):
    np.testing.assert_array_equal(document["frequency_hz"], frf.frequency_hz)
    for response in document["responses"]:
        expected = frf.path(response["input"], response["output"])
        np.testing.assert_allclose(response["re"], expected.real, rtol=1e-15, atol=0)
        np.testing.assert_allclose(response["im"], expected.imag, rtol=1e-15, atol=0)


def test_frf_json_schema_and_values(capsys):
    code, out, err = run(capsys, "frf", "--loop", "full", "--model", "paper",
                         "--freq-hz", "1,10", "--format", "json")
    assert code == 0 and err == ""
    document = _frf_from_json(out)
    assert document["frequency_hz"] == [1.0, 10.0]
    for response in document["responses"]:
        assert len(response["re"]) == len(response["im"]) == 2
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "paper"))
    _assert_same(document, mesg.closed_loop_frf(loop, np.array([1.0, 10.0])))


def test_frf_csv_log_grid(capsys):
    code, out, err = run(capsys, "frf", "--f-min", "1", "--f-max", "1000", "--points", "7")
    assert code == 0 and err == ""
    rows = [r for r in csv.reader(io.StringIO(out)) if not r[0].startswith("#")]
    header, body = rows[0], rows[1:]
    expected_header = ["frequency_hz"]
    for i in INPUTS:
        for o in OUTPUTS:
            expected_header += [f"re({i}->{o})", f"im({i}->{o})"]
    assert header == expected_header
    assert len(header) == 1 + 48
    assert len(body) == 7
    values = np.array(body, dtype=float)
    f = values[:, 0]
    np.testing.assert_allclose(f, np.geomspace(1.0, 1000.0, 7), rtol=1e-15)
    np.testing.assert_allclose(np.diff(np.log10(f)), 0.5, rtol=1e-12)
    frf = mesg.closed_loop_frf(mesg.Loop.build(mesg.load_params()), f)
    for column, name in enumerate(header[1:], start=1):
        part, path = name[:2], name[3:-1]
        i, o = path.split("->")
        expected = frf.path(i, o)
        np.testing.assert_allclose(values[:, column],
                                   expected.real if part == "re" else expected.imag,
                                   rtol=1e-15, atol=0)


def test_frf_out_json_is_inferred_and_atomic(capsys, tmp_path):
    target = tmp_path / "frf.json"
    target.write_text("old content\n")
    code, out, err = run(capsys, "frf", "--freq-hz", "1,10", "--out", str(target))
    assert code == 0 and err == ""
    assert out == (f"wrote {target}: JSON, 2 frequencies x 6 outputs x 4 inputs, the full "
                   "loop (rigid-body, stiffness-comp 1, inner damped, outer paper), "
                   "continuous; parameters: default (seed Table 1)\n")
    _frf_from_json(target.read_text())
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frf.json"]


def test_frf_out_csv(capsys, tmp_path):
    target = tmp_path / "frf.csv"
    code, out, err = run(capsys, "frf", "--freq-hz", "1,10", "--out", str(target))
    assert code == 0 and err == "" and out.startswith(f"wrote {target}: CSV, 2 frequencies")
    text = target.read_text()
    assert text.startswith("frequency_hz,re(rate_x->pos_x),im(rate_x->pos_x),")
    assert len([line for line in text.splitlines() if not line.startswith("#")]) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["frf.csv"]


@pytest.mark.parametrize("args, fragments", [
    (("--out", "x.txt"), ("--out 'x.txt'", "extension '.txt'", "expected .csv or .json")),
    (("--out", "x"), ("extension '(none)'",)),
    (("--format", "json", "--out", "x.csv"),
     ("--format json with --out 'x.csv'", "the extension says csv", "--format csv")),
    (("--format", "csv", "--out", "X.JSON"), ("the extension says json",)),
])
def test_frf_out_extension_must_name_the_format(capsys, tmp_path, monkeypatch, args, fragments):
    """Refused in one line before anything runs, and nothing written (a JSON in a .csv
    was written silently)."""
    monkeypatch.chdir(tmp_path)
    code, out, err = run(capsys, "frf", "--freq-hz", "1,10", *args)
    assert code == 2 and out == ""
    assert_one_line(err, "mesg frf:", *fragments)
    assert list(tmp_path.iterdir()) == []


def test_nominal_file_changes_the_frf(capsys, tmp_path):
    nominal = write(tmp_path, "[rotor]\nC = 8.0e-11\n", "nominal.toml")
    args = ["frf", "--freq-hz", "1,10,100", "--format", "json"]
    code, without, _ = run(capsys, *args)
    assert code == 0
    code, with_nominal, err = run(capsys, *args, "--nominal", nominal)
    assert code == 0, err
    a, b = json.loads(without), json.loads(with_nominal)
    ra = np.array([r["re"] + r["im"] for r in a["responses"]])
    rb = np.array([r["re"] + r["im"] for r in b["responses"]])
    assert not np.allclose(ra, rb, rtol=1e-6, atol=0)
    plant = mesg.load_params()
    loop = mesg.Loop.build(plant, nominal=mesg.load_params(nominal, base=plant))
    _assert_same(b, mesg.closed_loop_frf(loop, np.array([1.0, 10.0, 100.0])))


@pytest.mark.parametrize(("args", "verdict", "status"), [
    pytest.param([], "stable", 0, id="defaults"),
    pytest.param(["--loop", "inner", "--stiffness-comp", "0", "--inner", "seed"], "unstable",
                 3, id="inner-without-compensation"),
    pytest.param(["--loop", "inner", "--stiffness-comp", "0"], "stable", 0,
                 id="damped-inner-without-compensation"),
    pytest.param(["--loop", "full", "--model", "rigid-body", "--outer", "rigid-body"],
                 "marginal", 4, id="exact-rigid-body-outer"),
])
def test_stability_verdict(capsys, args, verdict, status):
    # the exit status follows the verdict (0 stable, 3 unstable, 4 marginal)
    code, out, err = run(capsys, "stability", *args, "--format", "json")
    assert code == status and err == ""
    summary = json.loads(out)
    assert summary["verdict"] == verdict
    assert summary["poles"]


def test_stability_text(capsys):
    code, out, err = run(capsys, "stability")
    assert code == 0 and err == ""
    lines = out.splitlines()
    assert lines[0] == ("loop: the full loop (rigid-body, stiffness-comp 1, inner damped, "
                        "outer paper), continuous; parameters: default (seed Table 1)")
    assert lines[1].startswith("verdict: stable")


# --------------------------------------------------------------------------------------
# Real subprocesses: what reaches a terminal
# --------------------------------------------------------------------------------------

def _subprocess(tmp_path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHONWARNINGS")}
    return subprocess.run([sys.executable, "-m", "mesg.cli", *args], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env)


def test_subprocess_bad_file_has_no_traceback(tmp_path):
    path = write(tmp_path, _value("rotor", "Jee", "7e-13"))
    result = _subprocess(tmp_path, "params", "--params", path)
    assert result.returncode == 1
    assert result.stdout == ""
    assert_one_line(result.stderr, "mesg: error:", path, LINE, "did you mean 'Je'")


def test_subprocess_bad_argument_and_success(tmp_path):
    result = _subprocess(tmp_path, "frf", "--freq-hz", "1,abc")
    assert result.returncode == 2
    assert_one_line(result.stderr, "'abc'")
    result = _subprocess(tmp_path, "frf", "--freq-hz", "1", "--out", "frf.json")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""
    _frf_from_json((tmp_path / "frf.json").read_text())


def test_a_sigterm_wrapped_by_an_import_is_still_a_termination(capsys, monkeypatch):
    """SIGTERM during numpy's or numba's import arrives wrapped (RuntimeError from a
    class's __set_name__, ImportError from numpy): exit 143 and 'terminated', not an
    internal error (seen under load in the kill tests)."""
    import mesg.cli as cli

    def wrapped(args):
        try:
            raise cli.Terminated
        except cli.Terminated as exc:
            raise RuntimeError("Error calling __set_name__ on 'cached_property'") from exc

    monkeypatch.setattr(cli, "_run", wrapped)
    assert cli.main(["params"]) == 143
    assert capsys.readouterr().err == "mesg: terminated\n"


def test_an_unknown_option_points_at_its_subcommands_help(capsys):
    """`mesg robustness --loop full` pointed at `mesg --help`, which does not list
    robustness's options."""
    code, out, err = run(capsys, "robustness", "--loop", "full")
    assert code == 2 and out == ""
    assert_one_line(err, "mesg robustness: unrecognized arguments: --loop full",
                    "(see 'mesg robustness --help')")


def test_a_loop_marginal_only_through_o_keeps_its_feedback_margins(capsys):
    """The rigid-body O with zeta 0 has undamped poles outside the feedback: the verdict
    stays marginal (EXIT_MARGINAL), and the margins printed are the
    feedback loop's, the same as with a damped O (they were withheld: "no margins")."""
    from mesg.guard import EXIT_MARGINAL

    code, out, _ = run(capsys, "stability", "--loop", "full", "--outer", "rigid-body")
    assert code == EXIT_MARGINAL
    assert "the loop is marginal only through O's poles, outside the feedback" in out
    margins = out[out.index("continuous margins at every break point"):]
    code, damped, _ = run(capsys, "stability", "--loop", "full", "--outer", "rigid-body",
                          "--outer-damping", "0.05")
    assert code == 0
    assert margins == damped[damped.index("continuous margins at every break point"):]
    code, out, _ = run(capsys, "stability", "--loop", "full", "--outer", "rigid-body",
                       "--format", "json")
    summary = json.loads(out)
    assert summary["verdict"] == "marginal" and len(summary["break_points"]) == 3
