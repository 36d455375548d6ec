"""``mesg calibrate stiffness``: virtual closed-loop sweeps and sweep CSVs of a gyro that
is not Table 1 calibrated back to its k*, the calibrated file read by mesg and making
k = 1 proper on the true plant; an anisotropic rotor calibrated per axis (both axes
swept; x alone: y reported not calibrated and its nominal Kn kept); sweeps of other
tests refused; the refusals in calibrate's terms; one-line usage errors."""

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
#: An anisotropic rotor under the same (isotropic) NOMINAL: Kn and Kv differ per axis.
ANISOTROPIC = """\
[rotor]
Je = [8.0e-13, 9.0e-13]
C = [3.5e-11, 3.9e-11]
spin_rpm = 1.32e4
[electronics]
Kn = [3.9e-6, 4.2e-6]
Kv = [1.9e-9, 1.97e-9]
"""
#: k*_x, k*_y of ANISOTROPIC under NOMINAL: (Kn/Kv)_i / (Kn/Kv)_nom.
ANISOTROPIC_K = ((3.9 / 3.65) * (1.94 / 1.9), (4.2 / 3.65) * (1.94 / 1.97))


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """The two sets, closed-loop sweep CSVs at k = 1 and 2, and sweeps of other tests."""
    folder = tmp_path_factory.mktemp("calibrate")
    for name, text in (("true", TRUE), ("nominal", NOMINAL), ("anisotropic", ANISOTROPIC)):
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
    # an isotropic rotor: one k*, x swept, the scalar report
    assert "axis y" not in stdout and "fitted Je, C, H, lam, Kn;" in stdout
    assert "(|dB| max, ripple: 10-100 Hz; peak: the whole sweep)" in stdout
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
    assert document["axes"][0]["predicted"]["deviation_db"] < min(
        s["deviation_db"] for s in document["measured"])
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = out.read_text(encoding="utf-8")
    assert text.startswith("# Stiffness compensation calibrated by mesg calibrate "
                           "stiffness from virtual k=0, virtual k=1, virtual k=2")
    assert "# k* = " in text and "k = 1 is proper compensation" in text
    assert document["per_axis"] is False and document["k_lower"] <= document["k_star"]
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
    assert_one_line(stderr, "calibrate: the closed-loop model does not describe",
                    "inner-verify.csv", "check that the file is a closed-loop sweep of "
                    "excite_x -> pos_x at k = 1 (--stiffness-comp, --axis) measured with the "
                    "DSP built from --nominal")
    assert "identify:" not in stderr and "is it that test" not in stderr


def test_kn_must_be_free(capsys, bench):
    code, _, stderr = run(capsys, "calibrate", "stiffness", bench / "closed-loop-1.csv",
                          "--stiffness-comp", "1", "--fit", "Je,H")
    assert code == 1
    assert_one_line(stderr, "mesg: error: calibrate: --fit 'Je,H': Kn (or Kn_x) must be "
                    "free: k* is Kn relative to the gain")
    # refused before any virtual sweep, for the axes that would be swept
    code, _, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                          bench / "anisotropic.toml", "--fit", "Je_x,Kn_y", "--axis", "x")
    assert code == 1 and "swept" not in stderr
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
    (["stiffness", "--virtual", "--axis", "z"], ["--axis 'z'", "expected x or y"]),
    (["stiffness", "--virtual", "--axis", "x,x"], ["an axis named twice"]),
    (["stiffness", "a.csv", "--stiffness-comp", "1", "--axis", "x,y"],
     ["--axis 'x,y'", "2 axes for 1 file;", "one per file or one for all"]),
    (["stiffness", "--virtual", "--fit", "Je,Kn,Foo"], ["--fit 'Je,Kn,Foo'", "'Foo'"]),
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


def test_anisotropic_rotor_calibrated_per_axis(capsys, bench, tmp_path):
    """Both axes swept (the default for an anisotropic --params), the per-axis default
    fit; k*_x, k*_y each inside its interval, Kn written per axis, and the file makes
    k = 1 proper on both axes of the true plant."""
    out, report, plot = tmp_path / "a.toml", tmp_path / "a.json", tmp_path / "a.png"
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                               bench / "anisotropic.toml", "--nominal",
                               bench / "nominal.toml", "--points", "15", "--stiffness-comp",
                               "1", "--out", out, "--json", report, "--plot", plot)
    assert code == 0, stderr
    assert "swept the closed loop at k = 1 (excite_y -> pos_y) (15 points)" in stderr
    assert ("from 2 closed-loop sweeps (excite_x -> pos_x and excite_y -> pos_y at k = 1)"
            in stdout)
    assert "fitted Je_x, Je_y, C_x, C_y, H, lam_x, lam_y, Kn_x, Kn_y" in stdout
    found = [float(v) for v in re.findall(r"axis [xy]: k\* = (\S+)", stdout)]
    assert len(found) == 2
    for value, truth in zip(found, ANISOTROPIC_K, strict=True):
        assert abs(value / truth - 1) < 1e-6
    assert "the axes differ, Kn written per axis" in stdout
    line = next(t for t in stdout.splitlines() if "true k* of the --params plant" in t)
    assert line.count("inside the interval") == 2, line
    assert "stiffness increase over no compensation at" in stdout and "    y: k* gives" in stdout
    document = json.loads(report.read_text(encoding="utf-8"))
    assert document["per_axis"] is True and document["k_star"] is None
    assert document["true_k_star"] == pytest.approx(list(ANISOTROPIC_K), rel=1e-12)
    assert [a["calibrated"] for a in document["axes"]] == [True, True]
    calibrated = load_params(out)
    nominal, true = load_params(bench / "nominal.toml"), load_params(bench / "anisotropic.toml")
    for axis in (0, 1):
        assert calibrated.electronics.Kn[axis] == pytest.approx(
            ANISOTROPIC_K[axis] * nominal.electronics.Kn[axis], rel=1e-6)
    net = Loop.build(true, LoopOptions("stiffness"), nominal=calibrated).net_stiffness
    assert max(abs(n) for n in net) < 1e-6 * max(true.electronics.Kn)
    text = out.read_text(encoding="utf-8")
    assert "# axis x: k* = " in text and "# axis y: k* = " in text
    assert "k = 1 is proper compensation on x and y" in text
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_axis_swept_leaves_y_uncalibrated(capsys, bench, tmp_path):
    out = tmp_path / "x.toml"
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                               bench / "anisotropic.toml", "--nominal",
                               bench / "nominal.toml", "--points", "15", "--stiffness-comp",
                               "1", "--axis", "x", "--out", out, "--quiet")
    assert code == 0, stderr
    assert "(excite_x -> pos_x at k = 1)" in stdout
    found = float(re.search(r"axis x: k\* = (\S+)", stdout).group(1))
    assert abs(found / ANISOTROPIC_K[0] - 1) < 1e-6
    assert ("axis y: not calibrated: no excite_y -> pos_y sweep (the x sweeps see the y "
            "axis only through the gyroscopic coupling)") in stdout
    assert "Kn_y stays the nominal's 3.65e-06 N m/rad" in stdout
    assert "    y: not calibrated" in stdout
    calibrated = load_params(out)
    assert calibrated.electronics.Kn[1] == 3.65e-6
    assert calibrated.electronics.Kn[0] == pytest.approx(found * 3.65e-6, rel=1e-9)
    assert "# axis y: not calibrated: no excite_y -> pos_y sweep" in \
        out.read_text(encoding="utf-8")


def test_isotropic_fit_of_an_anisotropic_rotor_is_refused_in_calibrates_terms(capsys, bench):
    """mesg's own sweeps: the message blames the free parameters, not the test, the path,
    k or the DSP, and names the per-axis fit to try."""
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", "--virtual", "--params",
                               bench / "anisotropic.toml", "--nominal",
                               bench / "nominal.toml", "--points", "15", "--stiffness-comp",
                               "1", "--axis", "x", "--fit", "Je,C,H,lam,Kn", "--quiet")
    assert code == 1 and stdout == ""
    assert_one_line(stderr, "mesg: error: calibrate: the closed-loop model does not describe "
                    "virtual k=1: after the fit its misfit is",
                    "; these are mesg's own sweeps of the --params plant with the DSP built "
                    "from --nominal, so the fit's free parameters (Je, C, H, lam, Kn) cannot "
                    "describe this rotor: the --params plant's Je, C, lam, Kv, Kn differ between "
                    "axes, and Je, C, lam, Kn move both axes by one factor; free them per "
                    "axis (--fit Je_x,Je_y,C_x,C_y,H,lam_x,lam_y,Kn_x,Kn_y)")
    assert "identify:" not in stderr and "is it that test" not in stderr


def test_advice_calibrate_cannot_take_is_replaced(capsys, bench):
    """The gains freed per axis with the rotor: not determined by closed-loop sweeps; the
    advice to measure inner-verify or outer-verify becomes what calibrate can do."""
    code, _, stderr = run(capsys, "calibrate", "stiffness", bench / "closed-loop-1.csv",
                          "--stiffness-comp", "1", "--nominal", bench / "nominal.toml",
                          "--fit", "Je_x,Je_y,C_x,C_y,H,lam_x,lam_y,Kn_x,Kn_y,Kv_x,Kv_y",
                          "--quiet")
    assert code == 1
    assert_one_line(stderr, "mesg: error: calibrate: the data do not determine",
                    "(leave them out of --fit); calibrate fits closed-loop sweeps only, "
                    "which do not determine them (mesg identify with the ")
    assert "or measure more" not in stderr and "identify:" not in stderr


def test_files_of_x_under_an_anisotropic_params_calibrate_x_only(capsys, bench, tmp_path):
    """Files sweep x; an anisotropic --params makes the default fit per axis. The true
    rotor's two lambdas are equal, where the closed-loop paths do not determine their
    ratio: held at the nominal's, lambda freed as one factor. y is not calibrated."""
    out = tmp_path / "files.toml"
    code, stdout, stderr = run(capsys, "calibrate", "stiffness", bench / "closed-loop-1.csv",
                               bench / "closed-loop-2.csv", "--stiffness-comp", "1,2",
                               "--params", bench / "anisotropic.toml", "--nominal",
                               bench / "nominal.toml", "--out", out)
    assert code == 0, stderr
    assert "held at the nominal (not determined by the data): the ratio lam_y/lam_x" in stderr
    assert ("fitted Je_x, Je_y, C_x, C_y, H, lam, Kn_x, Kn_y; held at the nominal (not "
            "determined): lam_y/lam_x") in stdout
    found = float(re.search(r"axis x: k\* = (\S+)", stdout).group(1))
    assert abs(found / TRUE_K - 1) < 1e-6
    assert "axis y: not calibrated: no excite_y -> pos_y sweep" in stdout
    assert load_params(out).electronics.Kn == pytest.approx((found * 3.65e-6, 3.65e-6),
                                                            rel=1e-9)


def test_k_star_interval_ends_are_told_from_k_star():
    """A noiseless virtual calibration's interval is 1e-9 wide: at 8 digits it printed
    '95 % [1, 1]'."""
    from mesg.cli.calibrate import _k_text

    assert _k_text(1.0, 1 - 1e-9, 1 + 1e-9, "95 %") == "1  (95 % [0.999999999, 1.000000001])"
    assert _k_text(1.05, 1.04, 1.06, "95 %") == "1.05  (95 % [1.04, 1.06])"
