"""``mesg calibrate stiffness``: virtual closed-loop sweeps and sweep CSVs of a gyro that
is not Table 1 calibrated back to its k*, the calibrated file read by mesg and making
k = 1 proper on the true plant; sweeps of other tests refused; one-line usage errors."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from support.cli import assert_one_line, run

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import run_preset
from mesg.io.sweep import sweep_csv
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params

#: Not Table 1: lighter, faster, less damped; stiffer negative spring, weaker torquer.
TRUE = """\
[rotor]
Je = 8.0e-13
C = 3.5e-11
spin_rpm = 1.32e4
[electronics]
Kn = 3.9e-6
Kv = 1.9e-9
"""
#: What the DSP was designed from: the rotor 3-11 % off, Kn 6.4 % low, Kv 2 % high.
NOMINAL = """\
[rotor]
Je = 8.3e-13
C = 3.9e-11
spin_rpm = 1.2804e4
[electronics]
Kn = 3.65e-6
Kv = 1.94e-9
"""
TRUE_K = (3.9 / 3.65) * (1.94 / 1.9)


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """The two sets, closed-loop sweep CSVs at k = 1 and 2, and sweeps of other tests."""
    folder = tmp_path_factory.mktemp("calibrate")
    for name, text in (("true", TRUE), ("nominal", NOMINAL)):
        (folder / f"{name}.toml").write_text(text, encoding="utf-8")
    true, nominal = load_params(folder / "true.toml"), load_params(folder / "nominal.toml")
    loop = Loop.build(true, LoopOptions("stiffness"), nominal=nominal)
    for test, k, points in (("closed-loop", 1.0, 15), ("closed-loop", 2.0, 15),
                            ("inner-verify", None, 15), ("outer-verify", None, 3)):
        _, sweep = run_preset(loop, test, SweepSettings(2, 3000, points=points),
                              stiffness_comp=k)
        name = f"{test}-{k:g}.csv" if k is not None else f"{test}.csv"
        (folder / name).write_text(sweep_csv(sweep), encoding="utf-8")
    return folder


def test_virtual_calibration_writes_the_calibrated_set(capsys, bench, tmp_path):
    out, report, plot = tmp_path / "cal.toml", tmp_path / "cal.json", tmp_path / "cal.png"
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                               bench / "true.toml", "--nominal", bench / "nominal.toml",
                               "--points", "15", "--out", out, "--json", report,
                               "--plot", plot)
    assert code == 0, stderr
    assert "swept the closed loop at k = 2 (15 points)" in stderr
    assert "from 3 closed-loop sweeps (excite_x -> pos_x at k = 0, 1, 2)" in stdout
    found = float(re.search(r"k\* = (\S+)", stdout).group(1))
    truth = float(re.search(r"true k\* of the --params plant: (\S+)", stdout).group(1))
    assert truth == pytest.approx(TRUE_K, rel=1e-9)
    assert abs(found / TRUE_K - 1) < 1e-6 and "inside the interval" in stdout
    assert "stiffness increase over no compensation" in stdout
    assert f"wrote {out}, {report}, {plot}" in stdout
    document = json.loads(report.read_text(encoding="utf-8"))
    assert document["true_k_star"] == pytest.approx(TRUE_K, rel=1e-12)
    assert abs(document["k_star"] / TRUE_K - 1) < 1e-6
    assert document["stiffness_comp"] == [0.0, 1.0, 2.0]
    assert document["predicted"]["deviation_db"] < min(
        s["deviation_db"] for s in document["measured"])
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# Stiffness compensation calibrated by mesg calibrate "
                           "stiffness from virtual k=0, virtual k=1, virtual k=2")
    assert "# k* = " in text and "k = 1 is proper compensation" in text
    calibrated, true = load_params(out), load_params(bench / "true.toml")
    nominal = load_params(bench / "nominal.toml")
    assert calibrated.rotor == nominal.rotor
    assert calibrated.electronics.Kn[0] == pytest.approx(document["kn_calibrated"],
                                                         rel=1e-9)
    net = Loop.build(true, LoopOptions("stiffness"), nominal=calibrated).net_stiffness
    assert max(abs(n) for n in net) < 1e-6 * true.electronics.Kn[0]


def test_sweep_files_calibrated(capsys, bench, tmp_path):
    report, plot = tmp_path / "files.json", tmp_path / "files.svg"
    code, stdout, stderr = run(capsys, "calibrate", "stiffness",
                               bench / "closed-loop-1.csv", bench / "closed-loop-2.csv",
                               "--stiffness-comp", "1,2", "--nominal", bench / "nominal.toml",
                               "--json", report, "--plot", plot, "--quiet")
    assert code == 0, stderr
    assert stderr == ""
    assert "true k*" not in stdout  # only the virtual bench knows it
    document = json.loads(report.read_text(encoding="utf-8"))
    assert abs(document["k_star"] / TRUE_K - 1) < 1e-6
    assert document["k_lower"] <= document["k_star"] <= document["k_upper"]
    assert document["sources"] == [str(bench / "closed-loop-1.csv"),
                                   str(bench / "closed-loop-2.csv")]
    assert plot.read_text(encoding="utf-8").lstrip().startswith("<?xml")


def test_a_sweep_of_another_test_is_refused(capsys, bench):
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", bench / "outer-verify.csv",
                               "--stiffness-comp", "1", "--nominal", bench / "nominal.toml")
    assert code == 1 and stdout == ""
    assert_one_line(stderr, "not excite_x -> pos_x")
    # an inner-verify sweep holds pos_x, but of the loop with D: no plant makes the
    # closed-loop model meet it
    code, _, stderr = run(capsys, "calibrate", "stiffness", bench / "inner-verify.csv",
                          "--stiffness-comp", "1", "--nominal", bench / "nominal.toml",
                          "--quiet")
    assert code == 1
    assert_one_line(stderr, "does not describe", "inner-verify.csv")


def test_kn_must_be_free(capsys, bench):
    code, _, stderr = run(capsys, "calibrate", "stiffness", bench / "closed-loop-1.csv",
                          "--stiffness-comp", "1", "--fit", "Je,H")
    assert code == 1
    assert_one_line(stderr, "Kn (or Kn_x) must be free")


@pytest.mark.parametrize(("args", "fragments"), [
    (["stiffness", "a.csv"], ["--stiffness-comp is required"]),
    (["stiffness", "a.csv", "b.csv", "--stiffness-comp", "0,1,2"],
     ["3 ratios for 2 files", "one per file"]),
    (["stiffness", "a.csv", "--virtual"], ["not both"]),
    (["stiffness"], ["no FILE given"]),
    (["stiffness", "a.csv", "--stiffness-comp", "1", "--noise", "1e-5"],
     ["--noise", "add --virtual"]),
    (["stiffness", "a.csv", "--stiffness-comp", "1", "--points", "9"],
     ["--points", "add --virtual"]),
    (["stiffness", "--virtual", "--stiffness-comp", "1,x"], ["item 'x'", "0 to 10"]),
    (["stiffness", "--virtual", "--stiffness-comp", "11"], ["item '11'"]),
    (["stiffness", "--virtual", "--band-hz", "100,10"], ["--band-hz '100,10'"]),
    (["stiffness", "--virtual", "--out", "cal.txt"], ["--out 'cal.txt'", ".toml"]),
    (["stiffness", "--virtual", "--seed", "2"], ["--seed", "add --noise"]),
    (["stiffness", "--virtual", "--f-min", "100", "--f-max", "10"], ["--f-min below"]),
    (["damping", "--virtual"], ["invalid choice", "stiffness"]),
])
def test_usage_errors_are_one_line(capsys, args, fragments):
    code, stdout, stderr = run(capsys, "calibrate", *args)
    assert code == 2 and stdout == ""
    assert_one_line(stderr, *fragments)


def test_noisy_virtual_bench_interval_holds_the_truth(capsys, bench):
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                               bench / "true.toml", "--nominal", bench / "nominal.toml",
                               "--points", "15", "--stiffness-comp", "0.5,1.5",
                               "--noise", "1e-5", "--seed", "4", "--quiet")
    assert code == 0, stderr
    assert "held at the nominal (not determined): C, lam" in stdout
    assert "inside the interval" in stdout
    low, high = (float(v) for v in re.search(r"k\* = \S+ +\(95 % \[(\S+), (\S+)\]\)",
                                             stdout).groups())
    assert low <= TRUE_K <= high and high / low - 1 < 0.03
    assert np.isfinite([low, high]).all()
