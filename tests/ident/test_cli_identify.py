"""``mesg identify``: virtual sweeps written by ``mesg sweep`` fitted back to the gyro
that made them, the identified set read by the rest of mesg, the real HP 35665A file
refused, and one-line refusals of bad arguments."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from support.cli import assert_one_line, run

from mesg.params import load_params

HP = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "analyzer" / \
    "HP35665A_swept_sine_frf.DAT"

TRUE = """\
[rotor]
Je = 9.0e-13
C = 3.0e-11
spin_rpm = 1.5e4
[electronics]
Kn = 4.0e-6
"""
#: What the measured DSP was designed from: 3-5 % off the true rotor.
NOMINAL = """\
[rotor]
Je = 9.45e-13
C = 3.1e-11
spin_rpm = 1.45e4
[electronics]
Kn = 4.2e-6
"""
#: Where the fit starts: 20-36 % off.
START = """\
[rotor]
Je = 1.15e-12
C = 2.4e-11
spin_rpm = 1.2e4
[electronics]
Kn = 3.0e-6
"""


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory):
    """inner-verify and closed-loop sweep CSVs of the true gyro under the nominal DSP."""
    folder = tmp_path_factory.mktemp("identify")
    for name, text in (("true", TRUE), ("nominal", NOMINAL), ("start", START)):
        (folder / f"{name}.toml").write_text(text, encoding="utf-8")
    from mesg.cli import main

    for test in ("inner-verify", "closed-loop"):
        code = main(["sweep", "--test", test, "--params", str(folder / "true.toml"),
                     "--nominal", str(folder / "nominal.toml"), "--points", "17",
                     "--f-min", "2", "--out", str(folder / test), "--quiet"])
        assert code == 0
    return folder


def test_sweeps_identified_and_written_as_a_parameter_file(capsys, sweeps):
    out, report, plot = sweeps / "identified.toml", sweeps / "id.json", sweeps / "id.png"
    code, stdout, stderr = run(
        capsys, "identify", sweeps / "inner-verify" / "frf.csv",
        sweeps / "closed-loop" / "frf.csv", "--test", "inner-verify,closed-loop",
        "--params", sweeps / "start.toml", "--nominal", sweeps / "nominal.toml",
        "--starts", "0", "--out", out, "--json", report, "--plot", plot)
    assert code == 0, stderr
    assert "identified Je, C, H, lam, Kn from 2 files (51 points, 3 paths)" in stdout
    assert "wrote" in stdout and "start from the given start" in stderr
    true, identified = load_params(sweeps / "true.toml"), load_params(out)
    for got, want in ((identified.rotor.Je[0], true.rotor.Je[0]),
                      (identified.rotor.C[0], true.rotor.C[0]),
                      (identified.rotor.H, true.rotor.H),
                      (identified.rotor.lam[0], true.rotor.lam[0]),
                      (identified.electronics.Kn[0], true.electronics.Kn[0])):
        assert got == pytest.approx(want, rel=1e-6)
    assert identified.electronics.Kv == true.electronics.Kv  # held, written as it was
    document = json.loads(report.read_text(encoding="utf-8"))
    je = document["parameters"]["Je"]
    assert je["lower"] <= je["estimate"] <= je["upper"]
    assert je["estimate"] == pytest.approx(true.rotor.Je[0], rel=1e-6)
    assert len(document["correlation"]) == 5 and document["experiments"][0]["test"] == \
        "inner-verify"
    assert plot.read_bytes().startswith(b"\x89PNG")
    # the identified file is a parameter file the rest of mesg reads
    code, stdout, stderr = run(capsys, "params", "--params", out)
    assert code in (0, 4), stderr


def test_not_identifiable_named_with_exit_1(capsys, sweeps):
    code, stdout, stderr = run(
        capsys, "identify", sweeps / "closed-loop" / "frf.csv", "--test", "closed-loop",
        "--params", sweeps / "true.toml", "--nominal", sweeps / "nominal.toml",
        "--fit", "Je,H,Kv,Ka", "--starts", "0", "--quiet")
    assert code == 1 and stdout == ""
    assert_one_line(stderr, "do not determine Kv^1 Ka^-1", "hold one of Kv, Ka",
                    "outer-verify or stiffness test would determine it")


def test_the_hp_file_is_refused(capsys):
    """The HP 35665A response is not a gyro's: without a path it is refused as an
    unnamed single channel, with one as a model that does not describe it."""
    code, _, stderr = run(capsys, "identify", HP, "--test", "inner-verify")
    assert code == 1
    assert_one_line(stderr, "a single ch2/ch1 response without signal names",
                    "--path INPUT:OUTPUT")
    code, stdout, stderr = run(capsys, "identify", HP, "--test", "inner-verify", "--path",
                               "excite_x:pos_y", "--starts", "0", "--quiet")
    assert code == 1 and stdout == ""
    assert "41 of 401 points left out" in stderr  # above the DSP's 10 kHz Nyquist
    assert_one_line(stderr.splitlines(keepends=True)[-1], "does not describe",
                    "HP35665A_swept_sine_frf.DAT")


def test_a_file_whose_paths_the_test_does_not_measure(capsys, sweeps):
    code, _, stderr = run(capsys, "identify", sweeps / "closed-loop" / "frf.csv", "--test",
                          "outer-verify", "--params", sweeps / "true.toml")
    assert code == 1
    assert_one_line(stderr, "holds excite_x -> pos_x",
                    "the outer-verify test measures excite_x -> drive_y")


@pytest.mark.parametrize("args, fragments", [
    (["--test", "inner-verify,closed-loop"], ["--test", "one per file (1)"]),
    (["--test", "sweep"], ["--test 'sweep'", "inner-verify"]),
    (["--test", "inner-verify", "--stiffness-comp", "0.5"],
     ["--stiffness-comp 0.5", "no stiffness-compensation ratio"]),
    (["--test", "closed-loop", "--stiffness-comp", "x"], ["--stiffness-comp 'x'"]),
    (["--test", "closed-loop", "--outer", "paper"], ["--outer", "only outer-verify"]),
    (["--test", "closed-loop", "--out", "id.txt"], ["--out 'id.txt'", ".toml"]),
    (["--test", "closed-loop", "--path", "excite_x"], ["--path 'excite_x'", "INPUT:OUTPUT"]),
])
def test_bad_arguments_exit_2(capsys, tmp_path, args, fragments):
    code, _, stderr = run(capsys, "identify", tmp_path / "x.csv", *args)
    assert code == 2
    assert_one_line(stderr, *fragments)


def test_unknown_parameter_name_exit_2(capsys, sweeps):
    code, _, stderr = run(capsys, "identify", sweeps / "closed-loop" / "frf.csv", "--test",
                          "closed-loop", "--fit", "Je,Jee")
    assert code == 2
    assert_one_line(stderr, "--fit 'Je,Jee'", "parameter 'Jee'", "Je_x")


def test_saturated_points_are_left_out(capsys, sweeps, tmp_path):
    """A sweep CSV's saturated points are not the linear loop: left out of the fit (a
    point marked saturated and spoiled still gives the true rotor)."""
    import numpy as np

    lines = (sweeps / "closed-loop" / "frf.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    rows = [line.split(",") for line in lines[1:] if not line.startswith("#")]
    rows[5][header.index("re(excite_x->pos_x)")] = "0.5"  # a clipped, wrong point
    rows[5][header.index("saturated")] = "1"
    spoiled = tmp_path / "spoiled.csv"
    spoiled.write_text("\n".join([lines[0], *(",".join(r) for r in rows)]) + "\n",
                       encoding="utf-8")
    out = tmp_path / "id.toml"
    code, stdout, stderr = run(capsys, "identify", spoiled, "--test", "closed-loop",
                               "--params", sweeps / "true.toml", "--nominal",
                               sweeps / "nominal.toml", "--fit", "Je,Kn", "--starts", "0",
                               "--delay", "held", "--out", out, "--quiet")
    assert code == 0, stderr
    assert "(16 points, 1 path)" in stdout
    true, identified = load_params(sweeps / "true.toml"), load_params(out)
    assert np.isclose(identified.rotor.Je[0], true.rotor.Je[0], rtol=1e-6)


def test_files_with_and_without_uncertainty_are_not_mixed(capsys, sweeps, tmp_path):
    from mesg.io.analyzer import read_measured
    from mesg.io.frf_csv import frf_to_csv

    plain = tmp_path / "plain.csv"
    plain.write_text(frf_to_csv(read_measured(sweeps / "inner-verify" / "frf.csv")),
                     encoding="utf-8")
    code, _, stderr = run(capsys, "identify", sweeps / "closed-loop" / "frf.csv", plain,
                          "--test", "closed-loop,inner-verify", "--params",
                          sweeps / "true.toml", "--starts", "0", "--quiet")
    assert code == 1
    assert_one_line(stderr, "carry each point's uncertainty", "plain.csv")
