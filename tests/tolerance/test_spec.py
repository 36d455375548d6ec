"""The tolerance spec (mesg.tolerance.spec): a valid spec from a mapping and from a file,
the requirement's column, label and margin, the digest, and every refusal naming its
section, key and bad value."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from mesg.errors import ConfigurationError, ParameterFileError
from mesg.tolerance.spec import (
    DEFAULT_BLOCK,
    DesignSpec,
    Requirement,
    design_options,
    load_spec,
    spec_from_mapping,
)

BASE = {
    "design": {"loop": "full", "model": "rigid-body", "inner": "damped", "outer": "paper",
               "method": "tustin"},
    "sampling": {"seed": 20261216},
    "parameters": {
        "Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
        "C": {"distribution": "truncnormal", "sigma": 0.05, "low": -0.1, "high": 0.1},
        "spin": {"distribution": "uniform", "low": -0.01, "high": 0.01},
        "Kv": {"distribution": "lognormal", "sigma": 0.01, "mean": 0.001},
        "pickoff_skew": {"distribution": "uniform", "low": -1e-3, "high": 1e-3},
        "misalignment": {"distribution": "normal", "sigma": 1e-4},
    },
    "correlations": {"Je.x:Je.y": 0.8},
    "requirements": [
        {"metric": "rate_coupling", "frequency_hz": 10.0, "max": -40.0},
        {"metric": "position_coupling", "frequency_hz": 1.0, "max": -20.0},
        {"metric": "position_attenuation", "frequency_hz": 10.0, "min": 15.0},
        {"metric": "scale_factor", "frequency_hz": 1.0, "within": 0.5},
        {"metric": "stable", "domain": "digital"},
        {"metric": "stable", "domain": "continuous"},
    ],
}

SPEC_TOML = """\
[design]
params = "nominal.toml"
loop = "inner"
inner = "seed"

[sampling]
seed = 7
block = 256

[parameters.H]
distribution = "normal"
sigma = 0.01

[parameters.Ks]
distribution = "normal"
sigma = 5.0
relative = false

[[requirements]]
metric = "position_coupling"
frequency_hz = 100.0
max = -30.0
"""


def changed(*edits) -> dict:
    """BASE with edits ((section, key, value) sets, (section, key, None) with the key
    removed; section a dotted path, or an int for a requirement)."""
    data = copy.deepcopy(BASE)
    for path, key, value in edits:
        body = data
        for part in path:
            body = body[part]
        if value is _DROP:
            del body[key]
        else:
            body[key] = value
    return data


_DROP = object()


def refused(data: dict, *fragments: str, error=ConfigurationError) -> str:
    with pytest.raises(error) as caught:
        spec_from_mapping(data, source="tol.toml")
    message = str(caught.value)
    assert message.startswith("tol.toml: "), message
    for fragment in fragments:
        assert fragment in message, (fragment, message)
    assert "\n" not in message
    return message


# -- a valid spec ---------------------------------------------------------------------

def test_a_valid_mapping_gives_its_dimensions_in_order():
    spec = spec_from_mapping(BASE, source="tol.toml")
    assert spec.names == ("Je.x", "Je.y", "C", "spin", "Kv", "pickoff_skew", "misalignment")
    je_x, je_y, c, spin, kv, skew, mis = spec.dimensions
    assert (je_x.parameter, je_x.axes, je_y.axes) == ("Je", (0,), (1,))
    assert c.axes == (0, 1) and spin.axes == (0,) and skew.axes == (0,)
    assert je_x.relative and c.relative and spin.relative and kv.relative
    assert not skew.relative and not mis.relative  # angles: always absolute
    assert je_x.distribution.kind == "normal" and je_x.distribution.sigma == 0.02
    assert (c.distribution.low, c.distribution.high, c.distribution.sigma) == (-0.1, 0.1, 0.05)
    assert (spin.distribution.low, spin.distribution.high) == (-0.01, 0.01)
    assert (kv.distribution.kind, kv.distribution.mean) == ("lognormal", 0.001)
    assert spec.seed == 20261216 and spec.block == DEFAULT_BLOCK
    assert spec.source == "tol.toml"
    expected = np.eye(7)
    expected[0, 1] = expected[1, 0] = 0.8
    np.testing.assert_array_equal(spec.correlation, expected)
    assert spec.design == DesignSpec()  # every value given equals the default
    loop, digital = design_options(spec.design)
    assert loop.configuration.value == "full" and loop.inner.value == "damped"
    assert digital.method.value == "tustin"


def test_distribution_describe():
    spec = spec_from_mapping(BASE)
    described = [d.distribution.describe() for d in spec.dimensions]
    assert described == ["normal(sigma=0.02)", "normal(sigma=0.02)",
                         "truncnormal(sigma=0.05, [-0.1, 0.1])", "uniform(-0.01, 0.01)",
                         "lognormal(mean=0.001, sigma=0.01)", "uniform(-0.001, 0.001)",
                         "normal(sigma=0.0001)"]


def test_requirements_columns_labels_and_frequencies():
    spec = spec_from_mapping(BASE)
    columns = [r.column for r in spec.requirements]
    assert columns == ["rate_coupling_db@10Hz", "position_coupling_db@1Hz",
                       "position_attenuation_db@10Hz", "scale_factor_pct@1Hz",
                       "stable_digital", "stable_continuous"]
    labels = [r.label for r in spec.requirements]
    assert labels == ["rate_coupling <= -40 dB at 10 Hz", "position_coupling <= -20 dB at 1 Hz",
                      "position_attenuation >= 15 dB at 10 Hz",
                      "scale_factor within +- 0.5 % at 1 Hz", "digital loop stable",
                      "continuous loop stable"]
    assert spec.requirements[0] == Requirement("rate_coupling", 10.0, -40.0, "continuous")
    assert spec.requirements[4] == Requirement("stable", None, None, "digital")
    f = spec.frequencies_hz
    assert f.dtype == float
    np.testing.assert_array_equal(f, [1.0, 10.0])  # sorted, each once


def test_frequencies_are_sorted_without_repeats():
    reqs = [{"metric": "rate_coupling", "frequency_hz": 300.0, "max": -40.0},
            {"metric": "position_coupling", "frequency_hz": 0.5, "max": -40.0},
            {"metric": "scale_factor", "frequency_hz": 300.0, "within": 1.0},
            {"metric": "position_attenuation", "frequency_hz": 20.0, "min": 3.0},
            {"metric": "stable"}]
    spec = spec_from_mapping(changed(((), "requirements", reqs)))
    np.testing.assert_array_equal(spec.frequencies_hz, [0.5, 20.0, 300.0])
    assert spec.requirements[-1].domain == "digital"  # stable's default domain
    only_stable = spec_from_mapping(changed(((), "requirements", [{"metric": "stable"}])))
    assert only_stable.frequencies_hz.size == 0


@pytest.mark.parametrize(("metric", "limit", "values", "margins"), [
    ("rate_coupling", ("max", -40.0), [-50.0, -40.0, -30.0], [10.0, 0.0, -10.0]),
    ("position_attenuation", ("min", 15.0), [20.0, 15.0, 5.0], [5.0, 0.0, -10.0]),
    ("scale_factor", ("within", 0.5), [0.2, -0.2, -0.7, 0.5], [0.3, 0.3, -0.2, 0.0]),
])
def test_requirement_margin(metric, limit, values, margins):
    body = {"metric": metric, "frequency_hz": 1.0, limit[0]: limit[1]}
    spec = spec_from_mapping(changed(((), "requirements", [body])))
    (requirement,) = spec.requirements
    assert requirement.limit == limit[1]
    np.testing.assert_allclose(requirement.margin(np.array(values)), margins, atol=1e-15)


def test_stable_requirement_margin_is_plus_or_minus_one():
    requirement = Requirement("stable", None, None, "continuous")
    np.testing.assert_array_equal(requirement.margin(np.array([True, False, True])),
                                  [1.0, -1.0, 1.0])


def test_load_spec_resolves_params_against_its_folder(tmp_path):
    folder = tmp_path / "specs"
    folder.mkdir()
    path = folder / "tol.toml"
    path.write_text(SPEC_TOML, encoding="utf-8")
    spec = load_spec(path)
    assert Path(spec.design.params) == folder / "nominal.toml"
    assert spec.design.loop == "inner" and spec.design.inner == "seed"
    assert spec.seed == 7 and spec.block == 256
    assert spec.names == ("H", "Ks")
    assert spec.dimensions[0].axes == (0,) and spec.dimensions[0].relative
    assert spec.dimensions[1].axes == (0, 1) and not spec.dimensions[1].relative
    assert spec.dimensions[1].distribution.sigma == 5.0
    assert spec.source == str(path) and spec.text == SPEC_TOML
    assert [r.column for r in spec.requirements] == ["position_coupling_db@100Hz"]
    # An absolute params path is kept; a mapping without a folder keeps it as given.
    absolute = str(tmp_path / "elsewhere.toml")
    path.write_text(SPEC_TOML.replace('"nominal.toml"', repr(absolute).replace("'", '"')),
                    encoding="utf-8")
    assert load_spec(path).design.params == absolute
    loose = spec_from_mapping(changed((("design",), "params", "sub/nominal.toml")))
    assert loose.design.params == "sub/nominal.toml"
    # spec_from_mapping resolves against the folder it is given.
    inside = spec_from_mapping(changed((("design",), "params", "a.toml")), folder=folder)
    assert inside.design.params == str(folder / "a.toml")


def test_load_spec_refuses_a_missing_or_non_toml_file(tmp_path):
    with pytest.raises(ParameterFileError, match="missing.toml"):
        load_spec(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[sampling\nseed = 1\n", encoding="utf-8")
    with pytest.raises(ParameterFileError, match=r"bad\.toml: not valid TOML"):
        load_spec(bad)
    with pytest.raises(ParameterFileError):
        load_spec(tmp_path)  # a folder is not a spec file


def test_load_spec_refusals_name_the_file(tmp_path):
    path = tmp_path / "tol.toml"
    path.write_text(SPEC_TOML.replace('distribution = "normal"\nsigma = 0.01',
                                      'distribution = "normal"\nsigma = -0.01'),
                    encoding="utf-8")
    with pytest.raises(ConfigurationError) as caught:
        load_spec(path)
    message = str(caught.value)
    assert message.startswith(str(path)) and "[parameters.H] sigma = -0.01" in message


# -- the digest ------------------------------------------------------------------------

def test_digest_follows_seed_and_sigma_only():
    spec = spec_from_mapping(BASE)
    digest = spec.digest()
    assert len(digest) == 16 and int(digest, 16) >= 0
    assert spec_from_mapping(copy.deepcopy(BASE)).digest() == digest
    # Where it came from and its text do not decide the samples.
    assert spec_from_mapping(BASE, source="other.toml", text="# a comment").digest() == digest
    assert spec_from_mapping(changed((("sampling",), "seed", 20261217))).digest() != digest
    sigma = changed((("parameters", "Je"), "sigma", 0.021))
    assert spec_from_mapping(sigma).digest() != digest
    assert spec_from_mapping(changed((("correlations",), "Je.x:Je.y", 0.7))).digest() != digest
    assert spec_from_mapping(changed((("sampling",), "block", 512))).digest() != digest
    limit = copy.deepcopy(BASE)
    limit["requirements"][0]["max"] = -41.0
    assert spec_from_mapping(limit).digest() != digest
    assert spec_from_mapping(changed((("design",), "inner", "seed"))).digest() != digest


# -- refusals --------------------------------------------------------------------------

def test_unknown_top_level_section():
    refused(changed(((), "sample", {"seed": 1})), "sample: unknown key", "sampling")


def test_unknown_parameter():
    refused(changed((("parameters",), "Jx", {"distribution": "normal", "sigma": 0.1})),
            "[parameters.Jx]", "unknown parameter", "Je, C, spin")


def test_unknown_key_in_a_parameter_table():
    refused(changed((("parameters", "Je"), "sd", 0.1)), "[parameters.Je] sd: unknown key")


def test_empty_parameters():
    refused(changed(((), "parameters", {})), "[parameters]", "no parameter varies")


def test_parameter_not_a_table():
    refused(changed((("parameters",), "Je", 0.02)), "[parameters.Je] must be a table")


@pytest.mark.parametrize("kind", ["gauss", 3])
def test_bad_distribution(kind):
    refused(changed((("parameters", "Je"), "distribution", kind)),
            "[parameters.Je] distribution = ", repr(kind),
            "normal, uniform, truncnormal, lognormal")


def test_missing_distribution():
    refused(changed((("parameters", "Je"), "distribution", _DROP)),
            "[parameters.Je] distribution: missing", "normal, uniform, truncnormal, lognormal")


def test_missing_sigma():
    refused(changed((("parameters", "Je"), "sigma", _DROP)),
            "[parameters.Je] sigma: missing", "normal distribution needs sigma")


def test_missing_uniform_bound():
    refused(changed((("parameters", "spin"), "high", _DROP)),
            "[parameters.spin] high: missing", "low, high")


def test_parameter_of_another_distribution():
    refused(changed((("parameters", "spin"), "sigma", 0.1)),
            "[parameters.spin] sigma: not a parameter of a uniform distribution")


@pytest.mark.parametrize("sigma", [0.0, -0.02])
def test_sigma_not_positive(sigma):
    refused(changed((("parameters", "Je"), "sigma", sigma)),
            f"[parameters.Je] sigma = {sigma!r}", "expected > 0")


@pytest.mark.parametrize("sigma", [math.nan, math.inf, "0.02", True])
def test_sigma_not_a_finite_number(sigma):
    refused(changed((("parameters", "Je"), "sigma", sigma)),
            f"[parameters.Je] sigma = {sigma!r}", "finite number")


@pytest.mark.parametrize(("low", "high"), [(0.01, 0.01), (0.02, -0.01)])
def test_low_not_below_high(low, high):
    refused(changed((("parameters", "spin"), "low", low), (("parameters", "spin"), "high", high)),
            f"[parameters.spin] low = {low!r}, high = {high!r}", "expected low < high")


def test_truncnormal_interval_out_of_reach():
    refused(changed((("parameters", "C"), "low", 0.4), (("parameters", "C"), "high", 0.5)),
            "[parameters.C]", "more than 6 sigma")


@pytest.mark.parametrize(("sigma", "mean"), [(0.125, 0.0), (0.1, 0.2), (0.1, -0.2)])
def test_relative_normal_reaching_zero(sigma, mean):
    edits = [(("parameters", "Je"), "sigma", sigma), (("parameters", "Je"), "mean", mean)]
    refused(changed(*edits), "[parameters.Je]", "relative normal", f"sigma {sigma:g}",
            "|mean| + 8 sigma < 1")


def test_relative_normal_just_inside_is_accepted():
    spec = spec_from_mapping(changed((("parameters", "Je"), "sigma", 0.1249)))
    assert spec.dimensions[0].distribution.sigma == 0.1249
    # The same sigma absolute is not limited.
    absolute = changed((("parameters", "Je"), "sigma", 1e-13),
                       (("parameters", "Je"), "relative", False))
    assert not spec_from_mapping(absolute).dimensions[0].relative


@pytest.mark.parametrize(("parameter", "low"), [("spin", -1.0), ("spin", -1.5), ("C", -1.0)])
def test_relative_low_at_or_below_minus_one(parameter, low):
    edits = [(("parameters", parameter), "low", low)]
    if parameter == "C":  # keep the interval within 6 sigma of the mean
        edits.append((("parameters", parameter), "sigma", 0.3))
    refused(changed(*edits), f"[parameters.{parameter}] low = {low:g}", "low > -1")


def test_absolute_uniform_below_minus_one_is_accepted():
    edits = [(("parameters", "spin"), "low", -50.0), (("parameters", "spin"), "high", 50.0),
             (("parameters", "spin"), "relative", False)]
    spin = spec_from_mapping(changed(*edits)).dimensions[3]
    assert (spin.name, spin.relative, spin.distribution.low) == ("spin", False, -50.0)


@pytest.mark.parametrize("angle", ["pickoff_skew", "misalignment"])
def test_angle_with_relative_true(angle):
    refused(changed(((("parameters", angle)), "relative", True)),
            f"[parameters.{angle}] relative = true", "absolute")


def test_relative_not_a_bool():
    refused(changed((("parameters", "Je"), "relative", "yes")),
            "[parameters.Je] relative = 'yes'", "true or false")


def test_lognormal_absolute():
    refused(changed((("parameters", "Kv"), "relative", False)),
            "[parameters.Kv]", "lognormal", "relative = true")
    refused(changed((("parameters", "pickoff_skew"), "distribution", "lognormal"),
                    (("parameters", "pickoff_skew"), "low", _DROP),
                    (("parameters", "pickoff_skew"), "high", _DROP),
                    (("parameters", "pickoff_skew"), "sigma", 0.1)),
            "[parameters.pickoff_skew]", "lognormal")


@pytest.mark.parametrize("parameter", ["spin", "H", "pickoff_skew"])
def test_axes_each_on_a_parameter_without_axes(parameter):
    data = changed((("parameters",), parameter,
                    {"distribution": "normal", "sigma": 0.01, "axes": "each"}))
    refused(data, f"[parameters.{parameter}] axes = 'each'", "no per-axis values")


def test_axes_not_common_or_each():
    refused(changed((("parameters", "Je"), "axes", "both")),
            "[parameters.Je] axes = 'both'", "common", "each")


@pytest.mark.parametrize("key", ["Je:Je.y", "Je.x-Je.y", "Je.x:Je.x", "Je.x:Je.y:C", "C:Ks"])
def test_bad_correlation_key(key):
    data = changed(((), "correlations", {key: 0.5}))
    refused(data, f"[correlations] {key!r}", "two different dimensions",
            "Je.x, Je.y, C, spin")


@pytest.mark.parametrize("rho", [1.0, -1.0, 1.5])
def test_correlation_out_of_range(rho):
    refused(changed((("correlations",), "Je.x:Je.y", rho)),
            f"[correlations] 'Je.x:Je.y' = {rho!r}", "-1 < rho < 1")


def test_correlation_not_a_number():
    refused(changed((("correlations",), "Je.x:Je.y", "0.5")),
            "[correlations] 'Je.x:Je.y' = '0.5'", "finite number")


def test_correlation_pair_given_twice():
    refused(changed(((), "correlations", {"Je.x:Je.y": 0.5, "Je.y:Je.x": 0.5})),
            "[correlations] 'Je.y:Je.x'", "given twice")


def test_correlation_pair_given_twice_first_as_zero():
    refused(changed(((), "correlations", {"Je.x:Je.y": 0.0, "Je.y:Je.x": 0.5})),
            "[correlations] 'Je.y:Je.x'", "given twice")


def test_correlation_matrix_not_positive_definite():
    # Each pair is legal, the three together are not (0.9, 0.9, -0.9).
    data = changed(((), "correlations", {"Je.x:Je.y": 0.9, "Je.x:C": 0.9, "Je.y:C": -0.9}))
    refused(data, "[correlations]", "not positive definite")


def test_correlation_matrix_positive_definite_accepted():
    data = changed(((), "correlations", {"Je.x:Je.y": 0.9, "Je.x:C": 0.9, "Je.y:C": 0.85}))
    spec = spec_from_mapping(data)
    assert spec.correlation[1, 2] == spec.correlation[2, 1] == 0.85
    assert spec.correlation[0, 2] == 0.9
    np.testing.assert_array_equal(spec.correlation, spec.correlation.T)


@pytest.mark.parametrize("metric", ["rate", "coupling", None])
def test_requirement_unknown_metric(metric):
    data = copy.deepcopy(BASE)
    data["requirements"][1] = {"metric": metric, "frequency_hz": 1.0, "max": -20.0}
    refused(data, "[[requirements]] #2 metric = ", repr(metric), "rate_coupling")


def test_requirement_missing_frequency():
    data = copy.deepcopy(BASE)
    del data["requirements"][0]["frequency_hz"]
    refused(data, "[[requirements]] #1 frequency_hz: missing", "rate_coupling needs")


def test_requirement_missing_limit():
    data = copy.deepcopy(BASE)
    del data["requirements"][2]["min"]
    refused(data, "[[requirements]] #3 min: missing")


def test_requirement_wrong_limit_key():
    data = copy.deepcopy(BASE)
    data["requirements"][0] = {"metric": "rate_coupling", "frequency_hz": 1.0, "min": -40.0}
    refused(data, "[[requirements]] #1 min: unknown key", "metric, frequency_hz, max")


@pytest.mark.parametrize("f", [0.0, -1.0])
def test_requirement_frequency_not_positive(f):
    data = copy.deepcopy(BASE)
    data["requirements"][0]["frequency_hz"] = f
    refused(data, f"[[requirements]] #1 frequency_hz = {f!r}", "> 0 Hz")


@pytest.mark.parametrize("within", [0.0, -0.5])
def test_requirement_within_not_positive(within):
    data = copy.deepcopy(BASE)
    data["requirements"][3]["within"] = within
    refused(data, f"[[requirements]] #4 within = {within!r}", "> 0 %")


@pytest.mark.parametrize("loop", ["stiffness", "plain"])
def test_position_attenuation_on_a_loop_without_d(loop):
    data = changed((("design",), "loop", loop))
    for key in ("inner", "outer"):  # a D or O setting on a loop without it is refused first
        data["design"].pop(key, None)
    refused(data, "[[requirements]] #3", "position_attenuation",
            f"[design] loop = {loop!r}", "no D")


def test_position_attenuation_on_the_inner_loop_is_accepted():
    data = changed((("design",), "loop", "inner"))
    data["design"].pop("outer")  # the inner loop has no O to set
    spec = spec_from_mapping(data)
    assert spec.design.loop == "inner"
    assert spec.requirements[2].column == "position_attenuation_db@10Hz"


def test_stable_requirement_bad_domain_or_key():
    data = copy.deepcopy(BASE)
    data["requirements"][4]["domain"] = "discrete"
    refused(data, "[[requirements]] #5 domain = 'discrete'", "continuous or digital")
    data["requirements"][4] = {"metric": "stable", "max": 1.0}
    refused(data, "[[requirements]] #5 max: unknown key")


def test_duplicate_requirement():
    data = copy.deepcopy(BASE)
    data["requirements"].append({"metric": "rate_coupling", "frequency_hz": 10.0, "max": -30.0})
    refused(data, "[[requirements]]", "rate_coupling_db@10Hz is required twice")
    data = copy.deepcopy(BASE)
    data["requirements"].append({"metric": "stable", "domain": "digital"})
    refused(data, "stable_digital is required twice")


def test_no_requirements():
    refused(changed(((), "requirements", _DROP)), "[[requirements]]", "at least one")
    refused(changed(((), "requirements", [])), "[[requirements]]", "at least one")


def test_missing_seed():
    refused(changed((("sampling",), "seed", _DROP)), "[sampling] seed: missing")
    refused(changed(((), "sampling", _DROP)), "[sampling] seed: missing")


@pytest.mark.parametrize("seed", [-1, 1.5, "7", True, 2**63])
def test_bad_seed(seed):
    refused(changed((("sampling",), "seed", seed)), f"[sampling] seed = {seed!r}",
            "whole number")


@pytest.mark.parametrize("block", [0, 1 << 17, 2.0])
def test_bad_block(block):
    refused(changed((("sampling",), "block", block)), f"[sampling] block = {block!r}")


def test_unknown_sampling_key():
    refused(changed((("sampling",), "samples", 1000)), "[sampling] samples: unknown key")


@pytest.mark.parametrize(("key", "value", "fragment"), [
    ("loop", "fool", "loop = 'fool'"),
    ("model", "elastic", "model = 'elastic'"),
    ("inner", "exact", "inner = 'exact'"),
    ("outer", "none", "outer = 'none'"),
    ("method", "euler", "euler"),
    ("outer_damping", 1.5, "outer_damping = 1.5"),
    ("stiffness_comp", -1.0, "stiffness_comp = -1.0"),
    ("loop", 3, "[design] loop = 3"),
    ("params", "", "[design] params = ''"),
    ("colour", "red", "[design] colour: unknown key"),
])
def test_bad_design(key, value, fragment):
    message = refused(changed((("design",), key, value)), fragment)
    assert "[design]" in message


def test_design_not_a_table():
    refused(changed(((), "design", "full")), "[design] must be a table")


@pytest.mark.parametrize(("changes", "fragments"), [
    ({"loop": "inner", "outer": "rigid-body"},
     ("[design] outer = 'rigid-body' with loop = 'inner'", "only the full loop")),
    ({"loop": "inner", "outer": "paper"},  # the default, but named: as the CLI refuses it
     ("[design] outer = 'paper' with loop = 'inner'", "only the full loop")),
    ({"loop": "full", "outer": "rigid-body", "outer_damping": 0.0, "inner": "seed"}, None),
    ({"loop": "full", "outer": "paper", "outer_damping": 0.05},
     ("[design] outer_damping = 0.05", "outer = 'paper'", "rigid-body outer decoupler")),
    ({"loop": "stiffness", "inner": "damped"},
     ("[design] inner = 'damped' with loop = 'stiffness'", "drop inner")),
])
def test_a_design_setting_the_loop_would_ignore_is_refused(changes, fragments):
    data = copy.deepcopy(BASE)
    data["design"] = {key: value for key, value in data["design"].items()
                      if key not in ("inner", "outer", "outer_damping")}
    data["design"].update(changes)
    if fragments is None:  # a setting the loop uses is taken
        assert spec_from_mapping(data).design.outer == changes["outer"]
    else:
        refused(data, *fragments)


def test_the_rigid_body_outer_decoupler_takes_its_damping():
    data = copy.deepcopy(BASE)
    data["design"].update(loop="full", outer="rigid-body", outer_damping=0.05)
    assert spec_from_mapping(data).design.outer_damping == 0.05
