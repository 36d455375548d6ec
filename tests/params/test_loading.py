"""Validation and semantics of the parameter loader (``mesg.params``).

Every rule is checked through the public functions ``load_params`` (files) and
``params_from_mapping`` (mappings): the exception class, and a message that names the
key, the bad value, what is allowed and, for a file, the line.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import warnings
from importlib import resources

import pytest

from mesg.errors import MesgWarning, ParameterError, ParameterFileError
from mesg.params import DEFAULT_PARAMS_FILE, derived, load_params, params_from_mapping

# Seed Table 1 (the inputs; everything derived below is computed here independently).
JZ, JE, RPM, C = 1.43e-12, 7.17e-13, 1.2e4, 4.21e-11
KV, KA, KS, KN = 1.94e-9, 2.54, 590.0, 3.36e-6
DAC_LIMIT = 1.25
OMEGA = RPM * 2.0 * math.pi / 60.0

# A file prefix of three lines, so that the key under test sits on line 4.
HEADER = "# parameter file under test\n\n"
KEY_LINE = 4


def file_text(section: str, key: str, toml_value: str) -> str:
    return f"{HEADER}[{section}]\n{key} = {toml_value}\n"


def write(tmp_path, text: str, name: str = "params.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def default_mapping() -> dict:
    text = resources.files("mesg").joinpath(DEFAULT_PARAMS_FILE).read_text(encoding="utf-8")
    return tomllib.loads(text)


# A warning nobody expects is a failure; tests that expect one use pytest.warns.
pytestmark = pytest.mark.filterwarnings("error::mesg.errors.MesgWarning")


def rel(a: float, b: float) -> float:
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------------------
# Exception classes
# --------------------------------------------------------------------------------------

def test_exception_hierarchy():
    assert issubclass(ParameterError, ValueError)
    assert issubclass(ParameterFileError, ParameterError)
    assert issubclass(ParameterFileError, ValueError)


# --------------------------------------------------------------------------------------
# Value rules: (section, key, TOML text of the value, Python value, message fragments)
# --------------------------------------------------------------------------------------

NUMBER_OR_PAIR_POS = "a number or [x, y] of numbers > 0"
NUMBER_OR_PAIR_NONNEG = "a number or [x, y] of numbers >= 0"
NUMBER_POS = "a number > 0"
NUMBER_NONNEG = "a number >= 0"

VALUE_RULES = [
    # wrong type
    pytest.param("rotor", "Je", '"big"', "big", ["Je = 'big'", NUMBER_OR_PAIR_POS, "kg m^2"],
                 id="string-per-axis"),
    pytest.param("rotor", "spin_rpm", '"fast"', "fast", ["spin_rpm = 'fast'", NUMBER_POS,
                                                         "rev/min"], id="string-scalar"),
    pytest.param("electronics", "Ka", "true", True, ["Ka = True", NUMBER_OR_PAIR_POS],
                 id="bool"),
    pytest.param("electronics", "sample_rate_hz", "false", False,
                 ["sample_rate_hz = False", NUMBER_POS], id="bool-scalar"),
    pytest.param("electronics", "Kv", "{ a = 1 }", {"a": 1}, ["Kv = {'a': 1}",
                                                             NUMBER_OR_PAIR_POS], id="table"),
    pytest.param("rotor", "Je", '[7.17e-13, "a"]', [7.17e-13, "a"],
                 ["Je[1] = 'a'", NUMBER_OR_PAIR_POS], id="string-in-pair"),
    # non-finite
    pytest.param("rotor", "Je", "nan", math.nan, ["Je = nan", "finite", NUMBER_OR_PAIR_POS],
                 id="nan"),
    pytest.param("rotor", "Jz", "inf", math.inf, ["Jz = inf", "finite", NUMBER_POS],
                 id="inf"),
    pytest.param("electronics", "Ks", "-inf", -math.inf, ["Ks = -inf", "finite"],
                 id="minus-inf"),
    pytest.param("electronics", "Kn", "nan", math.nan, ["Kn = nan", "finite",
                                                        NUMBER_OR_PAIR_NONNEG], id="nan-Kn"),
    pytest.param("rotor", "C", "[4.21e-11, nan]", [4.21e-11, math.nan],
                 ["C[1] = nan", "finite"], id="nan-in-pair"),
    pytest.param("controller", "lead_ratio", "inf", math.inf, ["lead_ratio = inf", "finite"],
                 id="inf-controller"),
    # zero or negative where impossible
    pytest.param("rotor", "Jz", "0", 0, ["Jz = 0", "out of range", NUMBER_POS], id="Jz-0"),
    pytest.param("rotor", "Jz", "-1.43e-12", -1.43e-12, ["Jz = -1.43e-12", NUMBER_POS],
                 id="Jz-neg"),
    pytest.param("rotor", "Je", "0.0", 0.0, ["Je = 0.0", NUMBER_OR_PAIR_POS], id="Je-0"),
    pytest.param("rotor", "Je", "[7.17e-13, -7.17e-13]", [7.17e-13, -7.17e-13],
                 ["Je[1] = -7.17e-13", NUMBER_OR_PAIR_POS], id="Je-neg-y"),
    pytest.param("electronics", "Kv", "0", 0, ["Kv = 0", NUMBER_OR_PAIR_POS, "N m/V"],
                 id="Kv-0"),
    pytest.param("electronics", "Kv", "[-1.94e-9, 1.94e-9]", [-1.94e-9, 1.94e-9],
                 ["Kv[0] = -1.94e-09", NUMBER_OR_PAIR_POS], id="Kv-neg-x"),
    pytest.param("electronics", "Ka", "-2.54", -2.54, ["Ka = -2.54", NUMBER_OR_PAIR_POS],
                 id="Ka-neg"),
    pytest.param("electronics", "Ka", "0", 0, ["Ka = 0", NUMBER_OR_PAIR_POS], id="Ka-0"),
    pytest.param("electronics", "Ks", "0", 0, ["Ks = 0", NUMBER_OR_PAIR_POS, "V/rad"],
                 id="Ks-0"),
    pytest.param("electronics", "Ks", "-590", -590, ["Ks = -590", NUMBER_OR_PAIR_POS],
                 id="Ks-neg"),
    pytest.param("rotor", "spin_rpm", "0", 0, ["spin_rpm = 0", NUMBER_POS], id="spin-0"),
    pytest.param("rotor", "spin_rpm", "-12000", -12000, ["spin_rpm = -12000", NUMBER_POS],
                 id="spin-neg"),
    pytest.param("electronics", "dac_limit_v", "0", 0, ["dac_limit_v = 0", NUMBER_POS, "V"],
                 id="dac-0"),
    pytest.param("electronics", "dac_limit_v", "-1.25", -1.25, ["dac_limit_v = -1.25",
                                                                NUMBER_POS], id="dac-neg"),
    pytest.param("electronics", "sample_rate_hz", "0", 0, ["sample_rate_hz = 0", NUMBER_POS,
                                                           "Hz"], id="fs-0"),
    pytest.param("electronics", "sample_rate_hz", "-20000.0", -20000.0,
                 ["sample_rate_hz = -20000.0", NUMBER_POS], id="fs-neg"),
    pytest.param("rotor", "H", "0", 0, ["H = 0", NUMBER_POS], id="H-0"),
    # negative where zero is allowed
    pytest.param("rotor", "C", "-4.21e-11", -4.21e-11, ["C = -4.21e-11",
                                                        NUMBER_OR_PAIR_NONNEG], id="C-neg"),
    pytest.param("electronics", "Kn", "-3.36e-6", -3.36e-6, ["Kn = -3.36e-06",
                                                             NUMBER_OR_PAIR_NONNEG],
                 id="Kn-neg"),
    pytest.param("electronics", "compute_delay_samples", "-0.5", -0.5,
                 ["compute_delay_samples = -0.5", NUMBER_NONNEG, "samples"], id="delay-neg"),
    pytest.param("rotor", "lambda", "-1.0", -1.0, ["lambda = -1.0", NUMBER_OR_PAIR_NONNEG],
                 id="lambda-neg"),
    pytest.param("controller", "lead_ratio", "1.0", 1.0, ["lead_ratio = 1.0", "> 1"],
                 id="lead-ratio-1"),
    pytest.param("controller", "lag_zero_hz", "0", 0, ["lag_zero_hz = 0", NUMBER_POS],
                 id="lag-zero-0"),
    # per-axis list of the wrong length
    pytest.param("rotor", "Je", "[7e-13, 7e-13, 7e-13]", [7e-13, 7e-13, 7e-13],
                 ["Je = [7e-13, 7e-13, 7e-13]", "exactly 2", "[x, y]", "got 3"],
                 id="pair-len-3"),
    pytest.param("electronics", "Ks", "[590.0]", [590.0], ["Ks = [590.0]", "exactly 2",
                                                           "got 1"], id="pair-len-1"),
    pytest.param("electronics", "Kn", "[]", [], ["Kn = []", "exactly 2", "got 0"],
                 id="pair-len-0"),
    # a list for a scalar key
    pytest.param("rotor", "Jz", "[1.43e-12, 1.43e-12]", [1.43e-12, 1.43e-12],
                 ["Jz = [1.43e-12, 1.43e-12]", NUMBER_POS], id="list-for-scalar"),
    pytest.param("electronics", "dac_limit_v", "[1.25, 1.25]", [1.25, 1.25],
                 ["dac_limit_v = [1.25, 1.25]", NUMBER_POS], id="list-for-scalar-dac"),
]


@pytest.mark.parametrize(("section", "key", "toml_value", "value", "fragments"), VALUE_RULES)
def test_value_rule_from_mapping(section, key, toml_value, value, fragments):
    with pytest.raises(ParameterError) as info:
        params_from_mapping({section: {key: value}})
    message = str(info.value)
    assert f"[{section}]" in message
    for fragment in fragments:
        assert fragment in message
    assert not isinstance(info.value, ParameterFileError)


@pytest.mark.parametrize(("section", "key", "toml_value", "value", "fragments"), VALUE_RULES)
def test_value_rule_from_file(tmp_path, section, key, toml_value, value, fragments):
    path = write(tmp_path, file_text(section, key, toml_value))
    with pytest.raises(ParameterError) as info:
        load_params(path)
    message = str(info.value)
    assert isinstance(info.value, ValueError)
    assert str(path) in message
    assert f"(line {KEY_LINE})" in message
    assert f"[{section}]" in message
    for fragment in fragments:
        assert fragment in message


def test_line_number_in_a_longer_file(tmp_path):
    text = ("# a longer file\n"            # 1
            "[rotor]\n"                     # 2
            "Jz = 1.43e-12  # kg m^2\n"     # 3
            "Je = 7.17e-13\n"               # 4
            "\n"                            # 5
            "[electronics]\n"               # 6
            "Kv = 1.94e-9\n"                # 7
            "Ka = 2.54\n"                   # 8
            "Ks = [590.0,\n"                # 9
            "      -1.0]\n")                # 10
    with pytest.raises(ParameterError, match=r"\(line 9\): \[electronics\] Ks\[1\] = -1.0"):
        load_params(write(tmp_path, text))


# --------------------------------------------------------------------------------------
# Values that are legal although they look like zeros
# --------------------------------------------------------------------------------------

def test_zero_damping_accepted():
    params = params_from_mapping({"rotor": {"C": 0}})
    assert params.rotor.C == (0.0, 0.0)
    assert params.rotor.lam == (0.0, 0.0)


def test_zero_negative_stiffness_accepted():
    params = params_from_mapping({"electronics": {"Kn": 0}})
    assert params.electronics.Kn == (0.0, 0.0)
    assert derived(params).Kc == (0.0, 0.0)


def test_zero_compute_delay_accepted(tmp_path):
    params = load_params(write(tmp_path, "[electronics]\ncompute_delay_samples = 0\n"))
    assert params.electronics.compute_delay_samples == 0.0
    assert params.electronics.loop_delay_s == pytest.approx(0.5 / 20000.0, rel=1e-15)


# --------------------------------------------------------------------------------------
# Structure: sections and keys
# --------------------------------------------------------------------------------------

STRUCTURE_RULES = [
    pytest.param({"rotr": {"Jz": 1.43e-12}}, "[rotr]\nJz = 1.43e-12\n",
                 ["unknown section [rotr]", "did you mean 'rotor'",
                  "Allowed: [rotor], [electronics], [controller]"], id="section-rotr"),
    pytest.param({"electronic": {"Kv": 1.94e-9}}, "[electronic]\nKv = 1.94e-9\n",
                 ["unknown section [electronic]", "did you mean 'electronics'"],
                 id="section-electronic"),
    pytest.param({"rotor": {"Jee": 7e-13}}, "[rotor]\nJee = 7e-13\n",
                 ["[rotor] Jee", "unknown key", "did you mean 'Je'",
                  "Allowed in [rotor]: Jz, Je, spin_rpm, C, H, lambda"], id="key-Jee"),
    pytest.param({"electronics": {"sample_rate": 2e4}}, "[electronics]\nsample_rate = 2e4\n",
                 ["[electronics] sample_rate", "unknown key", "did you mean 'sample_rate_hz'"],
                 id="key-sample_rate"),
    pytest.param({"controller": {"nom": [1.0]}}, "[controller]\nnom = [1.0]\n",
                 ["[controller] nom", "did you mean 'num'", "num, den"], id="key-nom"),
    pytest.param({"rotor": {"Jz": 1.43e-12, "zzzz": 1}}, "[rotor]\nJz = 1.43e-12\nzzzz = 1\n",
                 ["[rotor] zzzz", "unknown key", "Allowed in [rotor]"], id="key-no-match"),
]


@pytest.mark.parametrize(("mapping", "text", "fragments"), STRUCTURE_RULES)
def test_structure_rule_from_mapping(mapping, text, fragments):
    with pytest.raises(ParameterError) as info:
        params_from_mapping(mapping)
    for fragment in fragments:
        assert fragment in str(info.value)


@pytest.mark.parametrize(("mapping", "text", "fragments"), STRUCTURE_RULES)
def test_structure_rule_from_file(tmp_path, mapping, text, fragments):
    path = write(tmp_path, text)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


def test_unknown_key_names_its_line(tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1.43e-12\n\nJee = 7e-13\n")
    with pytest.raises(ParameterError, match=r"\(line 4\): \[rotor\] Jee: unknown key"):
        load_params(path)


def test_no_suggestion_for_a_far_key():
    with pytest.raises(ParameterError) as info:
        params_from_mapping({"rotor": {"zzzz": 1}})
    assert "did you mean" not in str(info.value)


def test_unknown_section_names_its_line(tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1.43e-12\n\n[rotr]\nJe = 7e-13\n")
    with pytest.raises(ParameterError, match=r"line 4"):
        load_params(path)


def test_section_that_is_not_a_table(tmp_path):
    with pytest.raises(ParameterError) as info:
        load_params(write(tmp_path, "rotor = 5\n"))
    assert "'rotor' must be a table [rotor]" in str(info.value)
    assert "got 5" in str(info.value)


def test_missing_key_in_base():
    base = default_mapping()
    del base["electronics"]["Kv"]
    with pytest.raises(ParameterError) as info:
        params_from_mapping({}, base=base)
    assert "[electronics] Kv: missing" in str(info.value)
    assert "> 0" in str(info.value)


def test_huge_integer_is_a_parameter_error(tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1" + "0" * 400 + "\n")
    with pytest.raises(ParameterError, match=r"\(line 2\): \[rotor\] Jz"):
        load_params(path)


def test_huge_integer_coefficient_is_a_parameter_error():
    with pytest.raises(ParameterError, match=r"num\[0\]"):
        params_from_mapping({"controller": {"num": [10**400], "den": [1.0]}})


# --------------------------------------------------------------------------------------
# File errors
# --------------------------------------------------------------------------------------

def test_toml_syntax_error_gives_the_line(tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1.43e-12\nJe = = 7e-13\n")
    with pytest.raises(ParameterFileError) as info:
        load_params(path)
    message = str(info.value)
    assert str(path) in message
    assert "TOML syntax error" in message
    assert "line 3" in message
    assert isinstance(info.value, ValueError)


def test_missing_file(tmp_path):
    path = tmp_path / "absent.toml"
    with pytest.raises(ParameterFileError) as info:
        load_params(path)
    assert str(path) in str(info.value)
    assert "no such parameter file" in str(info.value)


def test_missing_nominal_file(tmp_path):
    plant = load_params()
    with pytest.raises(ParameterFileError, match="absent.toml: no such parameter file"):
        load_params(tmp_path / "absent.toml", base=plant)


def test_directory_is_a_file_error(tmp_path):
    with pytest.raises(ParameterFileError, match="cannot read parameter file"):
        load_params(tmp_path)


def test_not_utf8_is_a_file_error(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe[rotor]\n")
    with pytest.raises(ParameterFileError, match="cannot read parameter file"):
        load_params(path)


# --------------------------------------------------------------------------------------
# Controller polynomials
# --------------------------------------------------------------------------------------

POLY_RULES = [
    pytest.param("num = [1.0, 2.0]\n", ["needs both num and den", "'den' is missing"],
                 id="num-without-den"),
    pytest.param("den = [1.0, 2.0]\n", ["needs both num and den", "'num' is missing"],
                 id="den-without-num"),
    pytest.param("num = [1.0, 2.0, 3.0]\nden = [1.0, 4.0]\n",
                 ["[controller] num", "proper", "num has degree 2", "den degree 1"],
                 id="improper"),
    pytest.param("num = [0.0, 1.0]\nden = [1.0, 4.0]\n",
                 ["[controller] num = [0.0, 1.0]", "leading coefficient must be non-zero"],
                 id="num-leading-zero"),
    pytest.param("num = [1.0]\nden = [0, 1.0, 4.0]\n",
                 ["[controller] den = [0, 1.0, 4.0]", "leading coefficient must be non-zero"],
                 id="den-leading-zero"),
    pytest.param("num = []\nden = [1.0]\n", ["[controller] num = []", "non-empty list"],
                 id="num-empty"),
    pytest.param('num = "1"\nden = [1.0]\n', ["[controller] num = '1'", "non-empty list",
                                              "highest power first"], id="num-string"),
    pytest.param('num = [1.0, "a"]\nden = [1.0, 2.0]\n',
                 ["[controller] num[1] = 'a'", "finite number"], id="num-item-string"),
    pytest.param("num = [1.0]\nden = [1.0, nan]\n", ["[controller] den[1] = nan",
                                                     "finite number"], id="den-item-nan"),
    pytest.param("num = [true]\nden = [1.0]\n", ["[controller] num[0] = True"],
                 id="num-item-bool"),
]


@pytest.mark.parametrize(("body", "fragments"), POLY_RULES)
def test_controller_polynomial_rule_from_file(tmp_path, body, fragments):
    path = write(tmp_path, "[controller]\n" + body)
    with pytest.raises(ParameterError) as info:
        load_params(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message


@pytest.mark.parametrize(("body", "fragments"), POLY_RULES)
def test_controller_polynomial_rule_from_mapping(body, fragments):
    with pytest.raises(ParameterError) as info:
        params_from_mapping({"controller": tomllib.loads(body)})
    for fragment in fragments:
        assert fragment in str(info.value)


def test_polynomial_error_names_its_line(tmp_path):
    path = write(tmp_path, "[controller]\nden = [1.0, 4.0]\nnum = [0.0, 1.0]\n")
    with pytest.raises(ParameterError, match=r"\(line 3\): \[controller\] num"):
        load_params(path)


@pytest.mark.parametrize(("num", "den"), [([2.0, 3.0], [1.0, 4.0]), ([5.0], [1.0, 4.0, 9.0]),
                                          ([7], [2])])
def test_explicit_controller_accepted(num, den):
    params = params_from_mapping({"controller": {"num": num, "den": den}})
    assert params.controller.explicit
    assert params.controller.num == tuple(float(x) for x in num)
    assert params.controller.den == tuple(float(x) for x in den)


def test_no_explicit_controller_by_default():
    assert not load_params().controller.explicit


# --------------------------------------------------------------------------------------
# Overrides, derived H and lambda, base sets
# --------------------------------------------------------------------------------------

def test_default_is_table_1():
    params = load_params()
    r, e = params.rotor, params.electronics
    assert r.Jz == JZ and r.Je == (JE, JE) and r.spin_rpm == RPM and r.C == (C, C)
    assert e.Kv == (KV, KV) and e.Ka == (KA, KA) and e.Ks == (KS, KS) and e.Kn == (KN, KN)
    assert e.dac_limit_v == DAC_LIMIT
    assert params.isotropic
    assert params == params_from_mapping({}, source=params.source)


def test_subset_override_keeps_the_rest(tmp_path):
    default = load_params()
    params = load_params(write(tmp_path, "[electronics]\nKs = 600.0\n"))
    assert params.electronics == dataclasses.replace(default.electronics, Ks=(600.0, 600.0))
    assert params.rotor == default.rotor
    assert params.controller == default.controller
    assert params.source == str(tmp_path / "params.toml")


def test_a_file_applied_over_itself_is_named_once(tmp_path):
    """`--params f --nominal f` printed 'the DSP designed from f + f'; applying a file
    again changes nothing, so it is named once; another file is added to the name."""
    path = str(write(tmp_path, "[electronics]\nKs = 600.0\n"))
    once = load_params(path)
    twice = load_params(path, base=once)
    assert twice == once and twice.source == once.source == path
    other = tmp_path / "other.toml"
    other.write_text("[rotor]\nC = 5e-11\n")
    composed = load_params(str(other), base=once)
    assert composed.source == f"{path} + {other}"
    assert load_params(str(other), base=composed).source == composed.source


def test_spin_rate_moves_H_and_lambda(tmp_path):
    params = load_params(write(tmp_path, "[rotor]\nspin_rpm = 6000.0\n"))
    omega = 6000.0 * 2.0 * math.pi / 60.0
    assert params.rotor.spin_rpm == 6000.0
    assert rel(params.rotor.H, JZ * omega) < 1e-15
    assert rel(params.rotor.lam[0], C * omega) < 1e-15
    assert rel(params.rotor.lam[1], C * omega) < 1e-15
    assert rel(params.rotor.H, load_params().rotor.H / 2.0) < 1e-15


def test_C_moves_lambda_not_H(tmp_path):
    params = load_params(write(tmp_path, "[rotor]\nC = 8.42e-11\n"))
    assert rel(params.rotor.lam[0], 8.42e-11 * OMEGA) < 1e-15
    assert params.rotor.H == load_params().rotor.H


def test_explicit_H_is_used(tmp_path):
    params = load_params(write(tmp_path, "[rotor]\nH = 2.0e-9\nspin_rpm = 6000.0\n"))
    assert params.rotor.H == 2.0e-9
    # lambda is still derived from the (new) spin rate
    assert rel(params.rotor.lam[0], C * 6000.0 * 2.0 * math.pi / 60.0) < 1e-15
    assert derived(params).H == 2.0e-9


def test_explicit_lambda_is_used(tmp_path):
    params = load_params(write(tmp_path, "[rotor]\nlambda = [5e-8, 6e-8]\nC = 1e-11\n"))
    assert params.rotor.lam == (5e-8, 6e-8)
    assert not params.isotropic


def test_base_argument_nominal_over_true(tmp_path):
    plant = load_params(write(tmp_path, "[electronics]\nKs = 600.0\n", "true.toml"))
    nominal = load_params(write(tmp_path, "[rotor]\nC = 5.0e-11\n", "nominal.toml"),
                          base=plant)
    # the nominal keeps the true set's Ks (not Table 1's) and moves lambda with its C
    assert nominal.electronics.Ks == (600.0, 600.0)
    assert nominal.rotor.C == (5.0e-11, 5.0e-11)
    assert rel(nominal.rotor.lam[0], 5.0e-11 * OMEGA) < 1e-15
    assert nominal.rotor.lam != plant.rotor.lam
    assert nominal.rotor.H == plant.rotor.H
    assert "true.toml" in nominal.source and "nominal.toml" in nominal.source


def test_base_spin_rate_carries_into_nominal(tmp_path):
    plant = load_params(write(tmp_path, "[rotor]\nspin_rpm = 6000.0\n", "true.toml"))
    nominal = load_params(write(tmp_path, "[rotor]\nC = 5.0e-11\n", "nominal.toml"),
                          base=plant)
    omega = 6000.0 * 2.0 * math.pi / 60.0
    assert nominal.rotor.H == plant.rotor.H
    assert rel(nominal.rotor.lam[1], 5.0e-11 * omega) < 1e-15
    faster = load_params(write(tmp_path, "[rotor]\nspin_rpm = 1.2e4\n", "fast.toml"),
                         base=plant)
    assert rel(faster.rotor.H, JZ * OMEGA) < 1e-15


def test_base_with_explicit_H_keeps_it(tmp_path):
    plant = load_params(write(tmp_path, "[rotor]\nH = 2.0e-9\n", "true.toml"))
    nominal = load_params(write(tmp_path, "[rotor]\nspin_rpm = 6000.0\n", "nominal.toml"),
                          base=plant)
    assert nominal.rotor.H == 2.0e-9


def test_base_without_file_returns_base():
    plant = params_from_mapping({"electronics": {"Ks": 600.0}})
    assert load_params(None, base=plant) is plant


def test_nominal_error_names_the_nominal_file(tmp_path):
    plant = load_params()
    path = write(tmp_path, file_text("rotor", "Jee", "1"), "nominal.toml")
    with pytest.raises(ParameterError, match=rf"nominal.toml \(line {KEY_LINE}\).*Jee"):
        load_params(path, base=plant)


def test_params_from_mapping_base():
    base = default_mapping()
    base["electronics"]["Ks"] = 600.0
    params = params_from_mapping({"rotor": {"C": 0.0}}, base=base)
    assert params.electronics.Ks == (600.0, 600.0)
    assert params.rotor.lam == (0.0, 0.0)


def test_mapping_is_not_mutated():
    base = default_mapping()
    data = {"rotor": {"C": 0.0}}
    snapshot = (repr(base), repr(data))
    params_from_mapping(data, base=base)
    assert (repr(base), repr(data)) == snapshot


# --------------------------------------------------------------------------------------
# Anisotropic rotors
# --------------------------------------------------------------------------------------

def test_anisotropic_values_per_axis(tmp_path):
    text = ("[rotor]\nJe = [7.2e-13, 7.3e-13]\nC = [4.0e-11, 4.4e-11]\n"
            "[electronics]\nKs = [580.0, 600.0]\nKn = [3.3e-6, 3.4e-6]\n")
    params = load_params(write(tmp_path, text))
    r, e = params.rotor, params.electronics
    assert r.Je == (7.2e-13, 7.3e-13)
    assert r.C == (4.0e-11, 4.4e-11)
    assert rel(r.lam[0], 4.0e-11 * OMEGA) < 1e-15 and rel(r.lam[1], 4.4e-11 * OMEGA) < 1e-15
    assert e.Ks == (580.0, 600.0) and e.Kn == (3.3e-6, 3.4e-6)
    assert e.Kv == (KV, KV)
    assert not params.isotropic
    d = derived(params)
    assert rel(d.Kc[0], 3.3e-6 / (580.0 * KV * KA)) < 1e-14
    assert rel(d.Kc[1], 3.4e-6 / (600.0 * KV * KA)) < 1e-14
    assert rel(d.negative_stiffness_hz[1], math.sqrt(3.4e-6 / 7.3e-13) / (2 * math.pi)) < 1e-14
    assert rel(d.nutation_hz, JZ * OMEGA / math.sqrt(7.2e-13 * 7.3e-13) / (2 * math.pi)) < 1e-14
    mapping = params.to_mapping()
    assert mapping["rotor"]["Je"] == [7.2e-13, 7.3e-13]
    assert mapping["electronics"]["Kv"] == KV


def test_equal_pair_is_isotropic():
    params = params_from_mapping({"electronics": {"Ka": [2.54, 2.54]}})
    assert params.isotropic


def test_single_axis_difference_is_anisotropic():
    assert not params_from_mapping({"electronics": {"Kv": [1.94e-9, 1.95e-9]}}).isotropic


# --------------------------------------------------------------------------------------
# Physically odd values warn
# --------------------------------------------------------------------------------------

def test_table_1_does_not_warn(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_params()
        load_params(write(tmp_path, "[rotor]\nJz = 1.43e-12\n"))


@pytest.mark.parametrize(("rotor", "fragments", "absent"), [
    pytest.param({"Jz": 1.6e-12}, ["Jz/Je = 2.23 exceeds 2", "Jz <= 2 Je"], None,
                 id="above-2"),
    pytest.param({"Jz": 5.0e-13}, ["Jz/Je = 0.697 < 1", "longer than it is wide"], None,
                 id="below-1"),
    # Je_x + Je_y = 1.317e-12 < Jz = 1.43e-12: the triangle inequality fails
    pytest.param({"Je": [7.17e-13, 6.0e-13]},
                 ["Jz = 1.43e-12 kg m^2 exceeds Je_x + Je_y = 1.317e-12 kg m^2",
                  "no rigid body allows", "triangle inequality"], "Jz/Je", id="above-sum"),
    # a radial moment above the other two together
    pytest.param({"Je": [2.0e-12, 0.5e-12]},
                 ["Je_x = 2e-12 kg m^2 exceeds Je_y + Jz = 1.93e-12 kg m^2"], "Jz = 1.43",
                 id="je-x-above-sum"),
    pytest.param({"Je": [0.5e-12, 2.0e-12]},
                 ["Je_y = 2e-12 kg m^2 exceeds Je_x + Jz = 1.93e-12 kg m^2"], "Je_x =",
                 id="je-y-above-sum"),
    # Jz = 1.43e-12 < sqrt(Je_x Je_y) = 1.475e-12: nutation below the spin rate
    pytest.param({"Je": [1.5e-12, 1.45e-12]},
                 ["Jz = 1.43e-12 kg m^2 < sqrt(Je_x Je_y) = 1.475e-12 kg m^2",
                  "0.97 x the spin rate"], "exceeds", id="below-geometric-mean"),
])
def test_odd_inertia_ratio_warns(rotor, fragments, absent):
    with pytest.warns(MesgWarning) as record:
        params_from_mapping({"rotor": rotor})
    messages = " | ".join(str(w.message) for w in record if w.category is MesgWarning)
    assert len(record) == 1, messages
    for fragment in fragments:
        assert fragment in messages, (fragment, messages)
    if absent:
        assert absent not in messages


def test_odd_inertia_ratio_warns_from_file(tmp_path):
    path = write(tmp_path, "[rotor]\nJz = 1.6e-12\n")
    with pytest.warns(MesgWarning, match="exceeds 2") as record:
        load_params(path)
    assert str(path) in str(record[0].message)


@pytest.mark.parametrize("rotor", [
    pytest.param({"Jz": 2 * JE}, id="thin-disc-2Je"),
    pytest.param({"Jz": 2 * JE * (1 + 0.9e-3)}, id="2Je-within-the-slack"),
    pytest.param({"Jz": JE}, id="sphere"),
    # the user's rotor: Jz/Je_x = 2.2 > 2 but Je_x + Je_y = 1.55e-12 >= Jz = 1.43e-12
    pytest.param({"Je": [6.5e-13, 9.0e-13]}, id="anisotropic-jz-over-2je-x"),
    pytest.param({"Je": [6.5e-13, 9.0e-13], "Jz": 1.55e-12}, id="jz-equal-to-the-sum"),
    pytest.param({"Je": [6.5e-13, 9.0e-13], "Jz": 1.55e-12 * (1 + 0.9e-3)},
                 id="jz-sum-within-the-slack"),
    pytest.param({"Je": [1.93e-12, 0.5e-12]}, id="je-x-equal-to-the-sum"),
    # Jz/Je_x = 0.95 < 1 but Jz = 1.43e-12 > sqrt(Je_x Je_y) = 1.22e-12: nutation above spin
    pytest.param({"Je": [1.5e-12, 1.0e-12]}, id="anisotropic-jz-below-je-x"),
])
def test_a_rigid_body_does_not_warn(rotor):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        params_from_mapping({"rotor": rotor})


@pytest.mark.parametrize(("rotor", "fragment"), [
    pytest.param({"Jz": 2 * JE * (1 + 1.1e-3)}, "Jz/Je = 2 exceeds 2", id="2Je-past-the-slack"),
    pytest.param({"Je": [6.5e-13, 9.0e-13], "Jz": 1.55e-12 * (1 + 1.1e-3)},
                 "exceeds Je_x + Je_y = 1.55e-12 kg m^2", id="jz-sum-past-the-slack"),
    pytest.param({"Je": [1.93e-12 * (1 + 1.1e-3), 0.5e-12]}, "exceeds Je_y + Jz",
                 id="je-x-sum-past-the-slack"),
])
def test_the_rigid_body_boundary_warns_just_past_it(rotor, fragment):
    with pytest.warns(MesgWarning, match="no rigid body allows") as record:
        params_from_mapping({"rotor": rotor})
    assert fragment in str(record[0].message), str(record[0].message)


def test_large_compute_delay_warns():
    with pytest.warns(MesgWarning, match="compute_delay_samples = 1.5 exceeds one sample"):
        params_from_mapping({"electronics": {"compute_delay_samples": 1.5}})


# --------------------------------------------------------------------------------------
# Derived values of Table 1: independent arithmetic, then the seed's rounded figures
# --------------------------------------------------------------------------------------

def test_derived_values_of_table_1():
    d = derived(load_params())
    H = JZ * 2.0 * math.pi * RPM / 60.0
    lam = C * OMEGA
    kc = KN / (KS * KV * KA)
    scale_v_per_rad_s = H / KV
    scale_mv_per_dps = scale_v_per_rad_s * 1e3 * math.pi / 180.0
    range_dps = KA * DAC_LIMIT / scale_v_per_rad_s * 180.0 / math.pi

    assert rel(d.H, H) < 1e-14
    assert all(rel(x, lam) < 1e-14 for x in d.lam)
    assert all(rel(x, kc) < 1e-14 for x in d.Kc)
    assert rel(d.nutation_hz, H / JE / (2 * math.pi)) < 1e-14
    assert all(rel(x, math.sqrt(KN / JE) / (2 * math.pi)) < 1e-14
               for x in d.negative_stiffness_hz)
    assert all(rel(x, C / (2 * math.pi * JZ)) < 1e-14 for x in d.precession_corner_hz)
    assert all(rel(x, scale_v_per_rad_s) < 1e-14 for x in d.scale_factor_v_per_rad_s)
    assert all(rel(x, scale_mv_per_dps) < 1e-14 for x in d.scale_factor_mv_per_dps)
    assert all(rel(x, range_dps) < 1e-14 for x in d.range_dps)


def test_derived_values_match_the_seed():
    d = derived(load_params())
    assert rel(d.H, 1.80e-9) < 2e-3
    assert rel(d.lam[0], 5.29e-8) < 1e-3
    assert rel(d.Kc[0], 1.16) < 5e-3
    assert rel(d.scale_factor_mv_per_dps[0], 16.05) < 1e-2
    assert rel(d.range_dps[0], 196.1) < 3e-3
    # "nutation at twice the spin rate", the seed's 400 Hz peak
    assert rel(d.nutation_hz, 2 * RPM / 60.0) < 5e-3


# --------------------------------------------------------------------------------------
# Rotor geometry (issue 16, "tilt against the gap"): optional [rotor] gap_m, radius_m
# --------------------------------------------------------------------------------------

GAP_M, RADIUS_M = 2.0e-6, 1.1e-3  # an illustrative geometry, not the seed's


def test_table_1_has_no_geometry():
    params = load_params()
    assert params.rotor.gap_m is None and params.rotor.radius_m is None
    assert params.rotor.max_tilt_rad is None
    assert derived(params).max_tilt_rad is None
    assert "gap_m" not in params.to_mapping()["rotor"]
    assert "radius_m" not in params.to_mapping()["rotor"]
    assert "gap_m" not in default_mapping()["rotor"]


def test_default_file_documents_the_geometry_as_a_comment():
    text = resources.files("mesg").joinpath(DEFAULT_PARAMS_FILE).read_text(encoding="utf-8")
    lines = [line.strip() for line in text.splitlines()]
    assert any(line.startswith("# gap_m =") for line in lines)
    assert any(line.startswith("# radius_m =") for line in lines)


def test_geometry_from_a_file_gives_the_contact_tilt(tmp_path):
    params = load_params(write(tmp_path, f"[rotor]\ngap_m = {GAP_M!r}\nradius_m = {RADIUS_M!r}\n"))
    assert params.rotor.gap_m == GAP_M and params.rotor.radius_m == RADIUS_M
    # Edge travel radius * tilt reaches the gap at tilt = gap / radius.
    assert rel(derived(params).max_tilt_rad, GAP_M / RADIUS_M) < 1e-15
    assert rel(params.rotor.max_tilt_rad, GAP_M / RADIUS_M) < 1e-15
    # The rest of Table 1 is untouched.
    assert params.rotor.Jz == JZ and params.electronics.Ks == (KS, KS)


def test_geometry_round_trips_through_to_mapping():
    params = params_from_mapping({"rotor": {"gap_m": GAP_M, "radius_m": RADIUS_M}})
    mapping = params.to_mapping()
    assert mapping["rotor"]["gap_m"] == GAP_M and mapping["rotor"]["radius_m"] == RADIUS_M
    again = params_from_mapping({}, base=mapping)
    assert again.rotor == params.rotor
    assert again.electronics == params.electronics


def test_geometry_survives_a_nominal_file_over_a_base(tmp_path):
    true = params_from_mapping({"rotor": {"gap_m": GAP_M, "radius_m": RADIUS_M}})
    nominal = load_params(write(tmp_path, "[rotor]\ngap_m = 3e-6\n"), base=true)
    assert nominal.rotor.gap_m == 3e-6 and nominal.rotor.radius_m == RADIUS_M
    assert rel(nominal.rotor.max_tilt_rad, 3e-6 / RADIUS_M) < 1e-15


def test_geometry_units():
    from mesg.params import parameter_units

    units = parameter_units()["rotor"]
    assert units["gap_m"] == "m" and units["radius_m"] == "m"


@pytest.mark.parametrize(("key", "toml_value", "fragments"), [
    pytest.param("gap_m", "0", ["gap_m = 0", "out of range",
                                "a number > 0, from 1e-30 to 1e+30 (m)"], id="gap-0"),
    pytest.param("gap_m", "-2e-6", ["gap_m = -2e-06", "a number > 0"], id="gap-neg"),
    pytest.param("radius_m", "nan", ["radius_m = nan", "finite"], id="radius-nan"),
    pytest.param("radius_m", "inf", ["radius_m = inf", "finite"], id="radius-inf"),
    pytest.param("gap_m", '"small"', ["gap_m = 'small'", "a number > 0"], id="gap-string"),
    pytest.param("radius_m", "[1e-3, 1e-3]", ["radius_m = [0.001, 0.001]", "a number > 0"],
                 id="radius-not-per-axis"),
])
def test_bad_geometry_is_refused_with_its_line(tmp_path, key, toml_value, fragments):
    other = "radius_m = 1e-3" if key == "gap_m" else "gap_m = 2e-6"
    text = f"{HEADER}[rotor]\n{key} = {toml_value}\n{other}\n"
    with pytest.raises(ParameterError) as info:
        load_params(write(tmp_path, text))
    message = str(info.value)
    assert f"line {KEY_LINE}" in message and "[rotor]" in message
    for fragment in fragments:
        assert fragment in message, message


@pytest.mark.parametrize(("given", "missing"), [("gap_m", "radius_m"), ("radius_m", "gap_m")])
def test_half_a_geometry_is_refused(tmp_path, given, missing):
    """One of the two alone cannot give the contact tilt: refused, never silently
    unchecked."""
    with pytest.raises(ParameterError) as info:
        load_params(write(tmp_path, file_text("rotor", given, "1e-3")))
    message = str(info.value)
    assert f"line {KEY_LINE}" in message
    assert f"{given}: given without {missing}" in message, message


@pytest.mark.parametrize(("gap", "radius"), [(1e-3, 1e-3), (2e-3, 1e-3)])
def test_gap_not_below_the_radius_warns(gap, radius):
    with pytest.warns(MesgWarning, match="gap_m .* >= radius_m"):
        params = params_from_mapping({"rotor": {"gap_m": gap, "radius_m": radius}})
    assert params.rotor.max_tilt_rad == gap / radius


def test_gap_below_the_radius_does_not_warn():
    # the module's filter turns any MesgWarning into an error
    params = params_from_mapping({"rotor": {"gap_m": 0.999e-3, "radius_m": 1e-3}})
    assert params.rotor.max_tilt_rad == pytest.approx(0.999, rel=1e-15)


def test_design_keys_beside_an_explicit_gc_are_refused(tmp_path):
    """They would be silently ignored: the lag-lead design does not run for an explicit
    Gc. The margin specifications and the damped D's knobs still apply, so they pass."""
    path = tmp_path / "explicit.toml"
    path.write_text("[controller]\nnum = [1.0, 10.0]\nden = [1.0, 1e4]\nlead_ratio = 15\n"
                    "stiffness_increase_pct = 50\n")
    with pytest.raises(ParameterError, match=r"stiffness_increase_pct, lead_ratio have no "
                                             r"effect with an explicit Gc"):
        load_params(path)
    path.write_text("[controller]\nnum = [1.0, 10.0]\nden = [1.0, 1e4]\n"
                    "min_phase_margin_deg = 40\ninner_damping_ratio = 0.3\n")
    p = load_params(path)
    assert p.controller.min_phase_margin_deg == 40 and p.controller.num == (1.0, 10.0)
