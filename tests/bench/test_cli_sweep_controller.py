"""``mesg sweep --controller c:DIR``: the virtual bench against the compiled C of ``mesg
export``, in-process through :func:`mesg.cli.main`; its refusals are one line with the
documented exit status (2 for arguments, 1 for a folder that is not an export or is the
export of another loop)."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import shutil

import numpy as np
import pytest
from support.cli import assert_one_line, run

from mesg.cli import main
from mesg.io.atomic import MARKER

pytestmark = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc")),
                                reason="no C compiler")

SWEEP = ["sweep", "--test", "inner-verify", "--points", "5", "--f-min", "10", "--f-max",
         "300", "--settle-cycles", "3", "--integrate-cycles", "4", "--quiet"]


def _mesg(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """``mesg export`` of the inner loop in Q15 and of the full loop in float64."""
    root = tmp_path_factory.mktemp("exports")
    for name, loop, precision in (("inner15", "inner", "q15"), ("full64", "full", "float64")):
        code, _, err = _mesg("export", "--loop", loop, "--format", "c", "--precision",
                             precision, "--out", root / name)
        assert code == 0, err
    return root


@pytest.fixture(scope="module")
def swept(exports, tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "q15"
    code, stdout, stderr = _mesg(*SWEEP, "--controller", f"c:{exports / 'inner15'}",
                                 "--out", out)
    return out, code, stdout, stderr


def test_the_compiled_controller_is_swept(swept, exports):
    out, code, stdout, stderr = swept
    assert code == 0, stderr
    assert stderr == ""
    assert sorted(p.name for p in out.iterdir()) == sorted([MARKER, "frf.csv", "summary.json",
                                                            "sweep.png"])
    lines = stdout.splitlines()
    assert lines[0].startswith("inner-verify: 5 points, 0 with the DAC saturated")
    assert lines[1].startswith("  controller: the compiled C q15 controller from "
                               f"{exports / 'inner15'} (tustin, coupled sections)")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"]["kind"] == "compiled C"
    assert summary["controller"]["precision"] == "q15"
    assert summary["controller"]["folder"] == str(exports / "inner15")
    assert summary["controller"]["configuration"] == "inner"
    assert summary["loop"]["method"] == "tustin"
    assert summary["points"] == 5
    with open(out / "frf.csv", newline="") as stream:
        rows = [r for r in csv.reader(stream) if not r[0].startswith("#")]
    table = np.array(rows[1:], dtype=float)
    assert table.shape[0] == 5 and np.all(np.isfinite(table))


def test_the_model_sweep_says_nothing_of_a_controller(tmp_path, capsys):
    code, stdout, err = run(capsys, *SWEEP[:4], "2", *SWEEP[5:], "--out", tmp_path / "m")
    assert code == 0, err
    assert "controller" not in stdout
    assert "controller" not in json.loads((tmp_path / "m" / "summary.json").read_text())


@pytest.mark.parametrize("spec", ["py:DIR", "DIR", "c:", "C:DIR"])
def test_another_controller_form_is_a_usage_error(spec, tmp_path, capsys):
    code, out, err = run(capsys, *SWEEP, "--controller", spec, "--out", tmp_path / "o")
    assert code == 2
    assert_one_line(err, "--controller", "expected c:DIR")
    assert not (tmp_path / "o").exists()


def test_a_folder_that_is_not_an_export_is_refused(tmp_path, capsys):
    code, out, err = run(capsys, *SWEEP, "--controller", f"c:{tmp_path / 'nowhere'}",
                         "--out", tmp_path / "o")
    assert code == 1
    assert_one_line(err, "nowhere", "not a folder")
    (tmp_path / "empty").mkdir()
    code, out, err = run(capsys, *SWEEP, "--controller", f"c:{tmp_path / 'empty'}",
                         "--out", tmp_path / "o")
    assert code == 1
    assert_one_line(err, "missing", "mesg export")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("option", [["--method", "zoh"], ["--method", "tustin"],
                                    ["--prewarp-hz", "1000"]])
def test_the_compiled_dsp_fixes_its_discretisation(option, exports, tmp_path, capsys):
    code, out, err = run(capsys, *SWEEP, "--controller", f"c:{exports / 'inner15'}",
                         *option, "--out", tmp_path / "o")
    assert code == 2
    assert_one_line(err, option[0], "the compiled DSP fixes its discretisation")


def test_the_export_of_another_loop_is_refused(exports, tmp_path, capsys):
    code, out, err = run(capsys, *SWEEP, "--controller", f"c:{exports / 'full64'}",
                         "--out", tmp_path / "o")
    assert code == 1
    assert_one_line(err, "DSP of the full loop", "the inner loop")
    assert not (tmp_path / "o").exists()
