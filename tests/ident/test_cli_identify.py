"""``mesg identify``: virtual sweeps written by ``mesg sweep`` fitted back to the gyro
that made them, the identified set read by the rest of mesg, the real HP 35665A file
refused, and one-line refusals of bad arguments."""

from __future__ import annotations

import json
import re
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
    # the composed nominal set (--nominal over --params), as sweep names it
    assert f"the DSP designed from {sweeps / 'start.toml'} + {sweeps / 'nominal.toml'}" \
        in stdout
    # the sweeps name true.toml + nominal.toml: the same set by value, so no warning
    assert "warning" not in stderr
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
    _check_statistics(stdout, stderr, document)
    _check_intervals(stdout, document)
    # the identified file is a parameter file the rest of mesg reads
    code, stdout, stderr = run(capsys, "params", "--params", out)
    assert code in (0, 4), stderr


STATISTICS = re.compile(r"fit: reduced chi-square (\S+) against the stated uncertainties "
                        r"\(as each file's below\), (\S+) with the Student-t weights of "
                        r"the fit \(which scale the intervals\); (\d+) degrees of freedom")
START_LINE = re.compile(r"start from the given start: ends at reduced chi-square (\S+) against "
                   r"the stated uncertainties")
ROW = re.compile(r"^  (\w+) +\S+ +(\S+) +\[ *(\S+), +(\S+)\]")


def _check_statistics(stdout: str, stderr: str, document: dict) -> None:
    """The overall reduced chi-squares printed are the fit's two (against the stated
    uncertainties and with the Student-t weights), each named; each start's is twice its
    cost per degree of freedom."""
    stated, weighted, dof = STATISTICS.search(stdout).groups()
    assert float(stated) == pytest.approx(document["stated_reduced_chi2"], rel=1e-3)
    assert float(weighted) == pytest.approx(document["reduced_chi2"], rel=1e-3)
    assert int(dof) == document["dof"]
    for e in document["experiments"]:
        assert f"reduced chi-square {e['reduced_chi2']:.3g} against its stated " \
            "uncertainties" in stdout
    given = document["starts"][0]
    assert given["label"] == "the given start"
    # 51 complex points, 5 free parameters: 97 degrees of freedom
    assert given["reduced_chi2"] == pytest.approx(2 * given["cost"] / (2 * 51 - 5),
                                                  rel=1e-12)
    assert float(START_LINE.search(stderr).group(1)) == pytest.approx(given["reduced_chi2"],
                                                                 rel=1e-3)
    assert "cost" not in stderr


def _check_intervals(stdout: str, document: dict) -> None:
    """Every printed interval's ends differ from the printed estimate (the intervals of
    noiseless sweeps are 1e-8 wide), and read back as the JSON's to their digits."""
    rows = {m.group(1): m.groups()[1:] for m in map(ROW.match, stdout.splitlines()) if m
            and m.group(1) in document["parameters"]}
    assert set(rows) == set(document["parameters"])
    for name, (estimate, lower, upper) in rows.items():
        want = document["parameters"][name]
        assert lower != estimate != upper, (name, rows[name])
        digits = len(lower.split("e")[0].replace(".", "").lstrip("-"))
        for text, key in ((estimate, "estimate"), (lower, "lower"), (upper, "upper")):
            assert float(text) == pytest.approx(want[key], rel=10 ** (1 - digits))
        assert float(lower) < float(estimate) < float(upper)


def test_interval_digits_tell_the_ends_from_the_estimate():
    from mesg.ident.greybox import interval_digits, interval_text

    value = 7.17e-13
    # relative half-widths 1e-9 and 2e-9: two digits past the ninth decade
    assert interval_digits(value, value * (1 - 1e-9), value * (1 + 2e-9)) == 11
    assert interval_text(value, value * (1 - 1e-9), value * (1 + 2e-9)) == \
        "7.17e-13 [7.1699999928e-13, 7.1700000143e-13]"
    assert interval_text(1.5, 1.2, 1.9) == "1.5 [1.2, 1.9]"  # a wide one: the minimum
    assert interval_digits(1.5, 1.2, 1.9, minimum=6) == 6
    # an end that rounding at the decade count still merges: one more digit
    assert interval_digits(0.9999995, 0.9999985, 1.0000005) == 8


def test_residual_change_is_worded_by_its_sign():
    from mesg.ident.greybox import residual_change_text, statistic_name

    assert residual_change_text(100.0, 90.0) == "falls by 10.00 %"
    assert residual_change_text(100.0, 100.03) == "rises by 0.03 %"
    assert residual_change_text(100.0, 100.001) == "does not change"
    assert statistic_name(True) == "reduced chi-square"
    assert statistic_name(False) == "residual variance of ln H"


def test_a_file_measured_under_another_nominal_set_warns(capsys, sweeps):
    """The sweeps ran on a DSP built from true.toml + nominal.toml (their header);
    identify without --nominal assumes true.toml: warned in one line naming both."""
    code, _, stderr = run(capsys, "identify", sweeps / "closed-loop" / "frf.csv", "--test",
                          "closed-loop", "--params", sweeps / "true.toml", "--fit", "Je",
                          "--starts", "0", "--delay", "held", "--quiet")
    warning = stderr.splitlines(keepends=True)[0]
    assert_one_line(warning, "mesg: warning:", f"{sweeps / 'closed-loop' / 'frf.csv'} was "
                    f"measured with the DSP built from {sweeps / 'true.toml'} + "
                    f"{sweeps / 'nominal.toml'} (its header), identify assumes "
                    f"{sweeps / 'true.toml'}; they differ in electronics.Kn 4.2e-06 against "
                    "4e-06 assumed; rotor.C 3.1e-11 against 3e-11 assumed; rotor.H ",
                    "and 3 more;",
                    "--nominal is applied over --params")


def test_a_sweeps_summary_names_the_nominal_set_of_a_csv_without_header(capsys, sweeps,
                                                                         tmp_path):
    """An older sweep's frf.csv has no header: its summary.json beside it names the sets
    (a file not found says so instead of the differences)."""
    folder = tmp_path / "old"
    folder.mkdir()
    lines = (sweeps / "closed-loop" / "frf.csv").read_text(encoding="utf-8").splitlines()
    (folder / "frf.csv").write_text("\n".join(line for line in lines
                                              if not line.startswith("#")) + "\n",
                                    encoding="utf-8")
    summary = {"loop": {"parameters": "bench.toml", "nominal": "bench.toml + dsp.toml"}}
    (folder / "summary.json").write_text(json.dumps(summary), encoding="utf-8")
    code, _, stderr = run(capsys, "identify", folder / "frf.csv", "--test", "closed-loop",
                          "--params", sweeps / "true.toml", "--nominal",
                          sweeps / "nominal.toml", "--fit", "Je", "--starts", "0",
                          "--delay", "held", "--quiet")
    assert code == 0, stderr
    assert_one_line(stderr, "mesg: warning:", "built from bench.toml + dsp.toml "
                    f"({folder / 'summary.json'}), identify assumes {sweeps / 'true.toml'} + "
                    f"{sweeps / 'nominal.toml'} (its files cannot be read here")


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
                          sweeps / "true.toml", "--nominal", sweeps / "nominal.toml",
                          "--starts", "0", "--quiet")
    assert code == 1
    assert_one_line(stderr, "carry each point's uncertainty", "plain.csv")
