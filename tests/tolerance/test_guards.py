"""What a tolerance run refuses before it touches the folder, and how it counts loops
that are marginal or unstable."""

from __future__ import annotations

import numpy as np
import pytest

from mesg.errors import ConfigurationError, OutputError
from mesg.io.atomic import MARKER
from mesg.tolerance.evaluate import MARGINAL
from mesg.tolerance.metrics import evaluate_block
from mesg.tolerance.run import read_columns, run_tolerance
from mesg.tolerance.spec import spec_from_mapping


def spec(parameters: dict, requirements: list | None = None, design: dict | None = None,
         **sampling):
    return spec_from_mapping({
        "design": design or {}, "sampling": {"seed": 1, "block": 64, **sampling},
        "parameters": parameters,
        "requirements": requirements or [
            {"metric": "position_coupling", "frequency_hz": 1.0, "max": -20.0}]},
        source="guards.toml")


@pytest.mark.parametrize(("parameters", "fragment"), [
    ({"Je": {"distribution": "normal", "sigma": 1e-13, "relative": False}},
     "[parameters.Je]: an absolute deviation down to -8e-13"),
    ({"Kn": {"distribution": "uniform", "low": -4e-6, "high": 0.0, "relative": False}},
     "expected a value >= 0"),
    ({"spin": {"distribution": "normal", "sigma": 2000.0, "relative": False}},
     "[parameters.spin]"),
    ({"pickoff_skew": {"distribution": "uniform", "low": -0.6, "high": 0.0}},
     "expected within +-0.5 rad"),
])
def test_an_absolute_spread_that_leaves_the_physical_range_is_refused_first(
        tmp_path, table1, parameters, fragment):
    out = tmp_path / "run"
    with pytest.raises(ConfigurationError) as caught:
        run_tolerance(spec(parameters), table1, 100, out)
    assert fragment in str(caught.value) and str(caught.value).startswith("guards.toml: ")
    assert not out.exists()  # refused before the folder was made


def test_an_absolute_spread_inside_the_range_runs(tmp_path, table1):
    s = spec({"Je": {"distribution": "normal", "sigma": 1e-14, "relative": False}})
    run_tolerance(s, table1, 64, tmp_path / "run")
    x = read_columns(tmp_path / "run")["x:Je"]
    assert x.size == 64 and 0.5e-14 < x.std() < 1.5e-14


def test_a_design_that_cannot_be_built_is_refused_before_the_folder(tmp_path, table1):
    out = tmp_path / "run"
    run_tolerance(spec({"Je": {"distribution": "normal", "sigma": 0.01}}), table1, 64, out)
    parts = sorted((out / "samples").iterdir())
    bad = spec({"Je": {"distribution": "normal", "sigma": 0.01}},
               design={"prewarp_hz": 15000.0})  # above the 10 kHz Nyquist frequency
    with pytest.raises(ConfigurationError, match="Nyquist"):
        run_tolerance(bad, table1, 64, out)
    assert sorted((out / "samples").iterdir()) == parts  # the earlier run is intact


def test_another_mesg_output_is_not_taken_for_a_run(tmp_path, table1):
    folder = tmp_path / "report"
    folder.mkdir()
    (folder / MARKER).write_text("mesg\n")
    (folder / "report.html").write_text("<html>a reproduction</html>")
    with pytest.raises(OutputError, match="another mesg output"):
        run_tolerance(spec({"Je": {"distribution": "normal", "sigma": 0.01}}), table1, 64,
                      folder)
    assert (folder / "report.html").read_text() == "<html>a reproduction</html>"


def test_the_digest_does_not_depend_on_how_the_nominal_file_is_named(tmp_path):
    body = {"sampling": {"seed": 1}, "parameters": {"Je": {"distribution": "normal",
                                                          "sigma": 0.01}},
            "requirements": [{"metric": "stable"}]}
    a = spec_from_mapping({**body, "design": {"params": "set.toml"}}, folder=tmp_path)
    b = spec_from_mapping({**body, "design": {"params": "./sub/../set.toml"}},
                          folder=tmp_path)
    c = spec_from_mapping({**body, "design": {"params": "set.toml", "inner": "seed"}},
                          folder=tmp_path)
    assert a.design.params != b.design.params
    assert a.digest() == b.digest() != c.digest()


def test_a_marginal_loop_counts_but_is_not_stable(table1):
    """The undamped rigid-body O is marginal in every sample (its poles sit on the axis,
    outside the feedback): the frequency requirements are judged on its numbers, as the
    guard judges a marginal loop's, and a `stable` requirement fails."""
    s = spec({"Je": {"distribution": "normal", "sigma": 0.001}},
             [{"metric": "position_coupling", "frequency_hz": 1.0, "max": -20.0},
              {"metric": "stable", "domain": "continuous"}],
             design={"outer": "rigid-body", "outer_damping": 0.0})
    columns = evaluate_block(s, table1, 0, 64)
    assert np.all(columns["stability_continuous"] == MARGINAL)
    assert columns["pass:position_coupling_db@1Hz"].all()
    assert not columns["pass:stable_continuous"].any()
    assert not columns["pass"].any()

