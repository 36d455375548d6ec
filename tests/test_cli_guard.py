"""The stability guard on the command line (issue 16, item 1): no number from an
unstable loop without saying so.

Every command that reports steady-state numbers checks the loop it evaluates, in the
domain it evaluates, before computing: unstable -> exit 3 and one line naming the loop,
the domain and its growth, unless ``--allow-unstable`` (then a warning line and every
output flagged); marginal -> flagged, not refused. ``mesg stability`` exits 0/3/4;
``mesg simulate`` warns before it runs an unstable loop. In-process through
:func:`mesg.cli.main`.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from support.cli import run

import mesg.cli
import mesg.digital.simulate
import mesg.loop
from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import run_preset, turntable, vibration_table
from mesg.cli import main
from mesg.digital import DigitalOptions
from mesg.guard import EXIT_MARGINAL, EXIT_UNSTABLE, loop_stability
from mesg.io.analyzer import read_csv_frf
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params import load_params

# Loops whose verdict does not hang on the design procedure (the controller is given
# explicitly, so no redesign of Gc or D moves them across the boundary):
# * WEAK: a controller far too weak for the negative stiffness; the plain loop (no Kc)
#   is unstable in every domain (the open-loop rotor poles, Re(p) ~ +1736 rad/s).
# * SLOW_DSP: the Table 1 lag-lead run at 10 kHz: continuous and Tustin stable, the ZOH
#   controller's extra half-sample lag makes the DSP unstable (|z| ~ 1.3).
# * MARGINAL: the exact rigid-body O has undamped poles at the nutation (DESIGN §1).
WEAK_TOML = "[controller]\nnum = [1.0e-3]\nden = [1.0, 1.0e3]\n"
SLOW_DSP_TOML = ("[electronics]\nsample_rate_hz = 10000.0\n[controller]\n"
                 "num = [49.44305350357546, 125111.88551037278, 1564394.5875292227]\n"
                 "den = [1.0, 25179.832180891626, 31640.33118254102]\n")
MARGINAL = ["--loop", "full", "--outer", "rigid-body"]
def no_loop(options: list) -> list:
    """``options`` without ``--loop X``: a sweep's --test sets the loop (--loop refused)."""
    i = options.index("--loop")
    return options[:i] + options[i + 2:]


TINY_SWEEP = ["--f-min", "10", "--f-max", "20", "--points", "2", "--settle-cycles", "1",
              "--integrate-cycles", "2", "--quiet"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("guard")
    (folder / "weak.toml").write_text(WEAK_TOML)
    (folder / "slow_dsp.toml").write_text(SLOW_DSP_TOML)
    return {"weak": str(folder / "weak.toml"), "slow_dsp": str(folder / "slow_dsp.toml")}


@pytest.fixture(scope="module")
def unstable_continuous(files):
    return ["--loop", "plain", "--params", files["weak"]]


@pytest.fixture(scope="module")
def slow_dsp(files):
    """Loop options of a loop that is stable continuous and with Tustin, not with ZOH."""
    return ["--loop", "inner", "--params", files["slow_dsp"]]


@pytest.fixture(scope="module")
def unstable_digital(slow_dsp):
    return [*slow_dsp, "--method", "zoh"]


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err and "internal error" not in err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def assert_refused(code: int, out: str, err: str, *fragments: str) -> None:
    assert code == EXIT_UNSTABLE == 3, err
    assert out == ""
    assert_one_line(err, "mesg: error:", "unstable", "--allow-unstable", *fragments)


def assert_warned(err: str, verdict: str = "unstable") -> None:
    assert_one_line(err, "mesg: warning:", f"loop {verdict}", f"({verdict.upper()} LOOP)")


def write_measured(tmp_path) -> str:
    path = tmp_path / "measured.csv"
    f = np.geomspace(10, 1000, 5)
    path.write_text("frequency_hz,re,im\n" + "".join(f"{float(x)!r},0.5,0.1\n" for x in f))
    return str(path)


# --------------------------------------------------------------------------------------
# frf
# --------------------------------------------------------------------------------------

def test_frf_refuses_an_unstable_continuous_loop(capsys, tmp_path, unstable_continuous):
    target = tmp_path / "frf.json"
    code, out, err = run(capsys, "frf", *unstable_continuous, "--freq-hz", "1,10",
                         "--out", target)
    assert_refused(code, out, err, "mesg frf", "the plain loop (rigid-body, stiffness-comp 0)",
                   "continuous loop unstable", "largest Re(p) = +")
    assert not target.exists()


def test_frf_allow_unstable_writes_flagged_json(capsys, files, unstable_continuous):
    code, out, err = run(capsys, "frf", *unstable_continuous, "--freq-hz", "1,10",
                         "--format", "json", "--allow-unstable")
    assert code == 0, err
    assert_warned(err)
    assert "plain loop" in err and "continuous" in err
    document = json.loads(out)
    stability = document["metadata"]["stability"]
    assert stability["domain"] == "continuous" and stability["method"] is None
    assert stability["verdict"] == "unstable"
    assert stability["max_real_rad_s"] > 0
    # the numbers themselves are the library's, unchanged
    loop = Loop.build(load_params(files["weak"]), LoopOptions("plain"))
    frf = closed_loop_frf(loop, np.array([1.0, 10.0]))
    for response in document["responses"]:
        h = frf.path(response["input"], response["output"])
        np.testing.assert_array_equal(response["re"], h.real)
        np.testing.assert_array_equal(response["im"], h.imag)


def test_frf_allow_unstable_flags_the_csv_and_mesg_reads_it_back(capsys, tmp_path, files,
                                                                 unstable_continuous):
    target = tmp_path / "frf.csv"
    code, out, err = run(capsys, "frf", *unstable_continuous, "--freq-hz", "1,10",
                         "--out", target, "--allow-unstable")
    assert code == 0, err
    assert out.startswith(f"wrote {target}: CSV")
    assert_warned(err)
    lines = target.read_text().splitlines()
    assert lines[0].startswith("frequency_hz,re(rate_x->pos_x),")
    # after the names, so that loadtxt(skiprows=1, comments="#") reads the table
    assert re.fullmatch(r"# stability: continuous loop unstable: largest Re\(p\) = \+\S+ "
                        r"rad/s \(UNSTABLE LOOP\)", lines[1]), lines[1]
    assert len([line for line in lines if not line.startswith("#")]) == 3
    table = np.loadtxt(target, delimiter=",", comments="#", skiprows=1)
    assert table.shape == (2, 49)
    back = read_csv_frf(target)                                  # the comment is skipped
    loop = Loop.build(load_params(files["weak"]), LoopOptions("plain"))
    np.testing.assert_array_equal(back.data, closed_loop_frf(loop, back.frequency_hz).data)
    code, out, err = run(capsys, "import", target)               # and by mesg import
    assert code == 0, err
    assert out.startswith("frequency_hz,")
    code, out, err = run(capsys, "compare", target, "--path",
                         "excite_x:pos_x")                       # and by compare
    assert code == 0 and err == "", err
    assert "magnitude error max" in out and "LOOP)" not in out


def test_frf_of_a_stable_loop_is_unflagged_but_carries_its_stability(capsys):
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--format", "json")
    assert code == 0 and err == ""
    assert json.loads(out)["metadata"]["stability"]["verdict"] == "stable"
    code, out, err = run(capsys, "frf", "--freq-hz", "1")
    assert code == 0 and err == ""
    assert out.startswith("frequency_hz,")


def test_digital_frf_refused_with_zoh_and_stable_with_tustin(capsys, slow_dsp):
    code, out, err = run(capsys, "frf", *slow_dsp, "--domain", "digital", "--method", "zoh",
                         "--freq-hz", "1,10")
    assert_refused(code, out, err, "inner loop", "digital (zoh) loop unstable",
                   "largest |z| = 1.")
    code, out, err = run(capsys, "frf", *slow_dsp, "--domain", "digital", "--method",
                         "tustin", "--freq-hz", "1,10", "--format", "json")
    assert code == 0 and err == "", err
    stability = json.loads(out)["metadata"]["stability"]
    assert {k: stability[k] for k in ("domain", "method", "verdict")} == {
        "domain": "digital", "method": "tustin", "verdict": "stable"}
    assert stability["max_abs_z"] < 1.0
    # the continuous FRF of the same loop is not refused: its domain is stable
    code, out, err = run(capsys, "frf", *slow_dsp, "--freq-hz", "1,10")
    assert code == 0 and err == "", err


def test_digital_frf_allow_unstable_is_flagged(capsys, unstable_digital):
    code, out, err = run(capsys, "frf", *unstable_digital, "--domain", "digital",
                         "--freq-hz", "10", "--allow-unstable", "--format", "json")
    assert code == 0, err
    assert_warned(err)
    assert "digital (zoh)" in err
    stability = json.loads(out)["metadata"]["stability"]
    assert stability["verdict"] == "unstable" and stability["method"] == "zoh"
    assert stability["max_abs_z"] > 1.0


def test_marginal_loop_is_not_refused_but_flagged(capsys):
    code, out, err = run(capsys, "frf", *MARGINAL, "--freq-hz", "1,10")
    assert code == 0, err
    assert_warned(err, "marginal")
    assert out.splitlines()[1].startswith("# stability: continuous loop marginal")
    assert out.splitlines()[1].endswith("(MARGINAL LOOP)")
    code, out, err = run(capsys, "frf", *MARGINAL, "--freq-hz", "1", "--format", "json")
    assert code == 0
    assert json.loads(out)["metadata"]["stability"]["verdict"] == "marginal"


# The examples of the brief (DESIGN §1 and the seed's D): whether they are unstable
# depends on the current design (Gc and D); the command line must agree with the library
# either way, in the domain and with the method asked for.
@pytest.mark.parametrize("args", [
    ["--loop", "inner", "--stiffness-comp", "0"],
    ["--loop", "inner", "--domain", "digital", "--method", "zoh"],
    ["--loop", "full", "--domain", "digital", "--method", "matched"],
    ["--loop", "inner", "--domain", "digital", "--method", "tustin"],
], ids=["inner-k0", "inner-zoh", "full-matched", "inner-tustin"])
def test_frf_refuses_exactly_what_the_library_finds_unstable(capsys, args):
    options = dict(zip(args[::2], args[1::2], strict=True))
    loop = Loop.build(load_params(), LoopOptions(
        options["--loop"], stiffness_comp=float(options.get("--stiffness-comp", 1.0))))
    digital = options.get("--domain") == "digital"
    status = loop_stability(loop, DigitalOptions(method=options["--method"]) if digital
                            else None)
    code, out, err = run(capsys, "frf", *args, "--freq-hz", "10")
    if status.unstable:
        assert_refused(code, out, err, status.describe())
    else:
        assert code == 0, err
        assert (err == "") == status.stable


# --------------------------------------------------------------------------------------
# stability: exit status from the verdict, the report printed in full
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("case", "verdict", "status"), [
    pytest.param("stable", "stable", 0, id="stable"),
    pytest.param("unstable_continuous", "unstable", EXIT_UNSTABLE, id="unstable"),
    pytest.param("marginal", "marginal", EXIT_MARGINAL, id="marginal"),
    pytest.param("unstable_digital", "unstable", EXIT_UNSTABLE, id="digital-zoh-unstable"),
    pytest.param("slow_dsp_tustin", "stable", 0, id="digital-tustin-stable"),
])
def test_stability_exit_status(capsys, request, case, verdict, status):
    args = {"stable": [], "marginal": MARGINAL,
            "unstable_continuous": request.getfixturevalue("unstable_continuous"),
            "unstable_digital": [*request.getfixturevalue("unstable_digital"), "--domain",
                                 "digital"],
            "slow_dsp_tustin": [*request.getfixturevalue("slow_dsp"), "--domain",
                                "digital"]}[case]
    code, out, err = run(capsys, "stability", *args, "--format", "json")
    assert code == status, err
    assert err == ""
    summary = json.loads(out)
    assert summary["verdict"] == verdict
    assert summary["poles"]
    code, out, err = run(capsys, "stability", *args)
    assert code == status, err
    assert out.startswith("loop: the ")                     # the loop it analysed
    assert out.splitlines()[1].startswith(f"verdict: {verdict}")
    assert len(out.splitlines()) > 3                        # the whole text report


def test_exit_statuses_are_3_and_4():
    assert (EXIT_UNSTABLE, EXIT_MARGINAL) == (3, 4)


# --------------------------------------------------------------------------------------
# the virtual bench and compare
# --------------------------------------------------------------------------------------

def test_sweep_refuses_an_unstable_dsp_loop(capsys, tmp_path, unstable_digital):
    out_dir = tmp_path / "zoh"
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", *no_loop(unstable_digital),
                         *TINY_SWEEP, "--out", out_dir)
    assert_refused(code, out, err, "mesg sweep", "inner loop", "digital (zoh)", "|z|")
    assert not out_dir.exists()                   # refused before anything is written


def test_sweep_checks_the_preset_loop_not_the_command_line_loop(capsys, tmp_path):
    # --outer rigid-body is marginal through O alone: inner-verify sweeps the inner loop
    # (no O), so --loop and --outer are refused there (they would change nothing), and it
    # is not flagged; outer-verify sweeps the full loop and is.
    for given in (["--loop", "full"], ["--outer", "rigid-body"]):
        code, out, err = run(capsys, "sweep", "--test", "inner-verify", *given,
                             *TINY_SWEEP, "--out", tmp_path / "refused")
        assert code == 2 and out == "", err
        assert_one_line(err, f"mesg sweep: {' '.join(given)}: " if given[0] == "--outer"
                        else f"mesg sweep: {given[0]}: ", "inner")
    assert not (tmp_path / "refused").exists()
    code, out, err = run(capsys, "sweep", "--test", "inner-verify",
                         *TINY_SWEEP, "--out", tmp_path / "inner")
    assert code == 0 and err == "", err
    assert "LOOP)" not in out
    summary = json.loads((tmp_path / "inner" / "summary.json").read_text())
    assert summary["stability"]["verdict"] == "stable"
    assert (tmp_path / "inner" / "frf.csv").read_text().startswith("frequency_hz,")
    code, out, err = run(capsys, "sweep", "--test", "outer-verify", *no_loop(MARGINAL),
                         *TINY_SWEEP, "--out", tmp_path / "m")
    assert code == 0, err
    assert_warned(err, "marginal")
    assert out.splitlines()[0].endswith("(MARGINAL LOOP)")
    summary = json.loads((tmp_path / "m" / "summary.json").read_text())
    assert summary["stability"]["verdict"] == "marginal"
    assert summary["stability"]["method"] == "tustin"


def test_sweep_allow_unstable_flags_summary_csv_and_lines(capsys, tmp_path, unstable_digital):
    out_dir = tmp_path / "zoh"
    code, out, err = run(capsys, "sweep", "--test", "inner-verify", *no_loop(unstable_digital),
                         *TINY_SWEEP, "--out", out_dir, "--allow-unstable")
    assert code == 0, err
    assert_warned(err)
    summary = json.loads((out_dir / "summary.json").read_text())
    assert summary["stability"]["verdict"] == "unstable"
    assert summary["stability"]["domain"] == "digital"
    assert summary["stability"]["method"] == "zoh"
    assert summary["stability"]["max_abs_z"] > 1.0
    lines = out.splitlines()
    assert lines and all(line.endswith("(UNSTABLE LOOP)") for line in lines), out
    first = (out_dir / "frf.csv").read_text().splitlines()[1]
    assert first.startswith("# stability: digital (zoh) loop unstable")
    assert first.endswith("(UNSTABLE LOOP)")


@pytest.mark.parametrize("command", [
    ["turntable", "--rates-dps", "-20,20,60"],
    ["vibration-table", "--freq-hz", "10"],
])
def test_turntable_and_vibration_table_refuse_an_unstable_dsp_loop(capsys, tmp_path,
                                                                    unstable_digital,
                                                                    command):
    target = tmp_path / "summary.json"
    code, out, err = run(capsys, *command, *unstable_digital, "--out", target)
    assert_refused(code, out, err, f"mesg {command[0]}", "digital (zoh)")
    assert not target.exists()


def test_vibration_table_allow_unstable_flags_every_line(capsys, tmp_path, unstable_digital):
    target = tmp_path / "vib.json"
    code, out, err = run(capsys, "vibration-table", "--freq-hz", "100,300",
                         *unstable_digital, "--allow-unstable", "--out", target)
    assert code == 0, err
    assert_warned(err)
    lines = out.splitlines()
    assert len(lines) == 5  # three header lines: the loop, the ratio, "visible"
    assert all(line.endswith("(UNSTABLE LOOP)") for line in lines), out
    document = json.loads(target.read_text())
    assert document["stability"]["verdict"] == "unstable"


def test_turntable_stable_summary_carries_stability(capsys, tmp_path):
    target = tmp_path / "t.json"
    code, out, err = run(capsys, "turntable", "--rates-dps", "-20,20,60", "--out", target)
    assert code == 0 and err == "", err
    assert "LOOP)" not in out
    assert json.loads(target.read_text())["stability"]["verdict"] == "stable"


def test_compare_refuses_an_unstable_model_and_flags_it_when_allowed(
        capsys, tmp_path, unstable_digital, unstable_continuous, slow_dsp):
    measured = write_measured(tmp_path)
    args = ["compare", measured, "--path", "excite_x:pos_x", "--domain", "digital",
            *unstable_digital]
    code, out, err = run(capsys, *args)
    assert_refused(code, out, err, "mesg compare", "digital (zoh)")
    plot = tmp_path / "cmp.png"
    code, out, err = run(capsys, *args, "--allow-unstable", "--plot", plot)
    assert code == 0, err
    assert_warned(err)
    assert out.count("\n") == 1 and out.rstrip().endswith("(UNSTABLE LOOP)")
    assert plot.read_bytes()[:4] == b"\x89PNG"
    # the model's own domain decides: continuous unstable refused, Tustin stable accepted
    code, out, err = run(capsys, "compare", measured, "--path", "excite_x:pos_x",
                         *unstable_continuous)
    assert_refused(code, out, err, "continuous loop unstable")
    code, out, err = run(capsys, "compare", measured, "--path", "excite_x:pos_x",
                         *slow_dsp, "--domain", "digital")
    assert code == 0 and err == "", err


# --------------------------------------------------------------------------------------
# simulate: warns before it runs, does not refuse
# --------------------------------------------------------------------------------------

def test_simulate_warns_before_running_an_unstable_loop(capsys, tmp_path, monkeypatch,
                                                        unstable_digital):
    seen = {}
    real = mesg.digital.simulate.simulate

    def spy(*args, **kwargs):
        seen["err_before_run"] = capsys.readouterr().err
        return real(*args, **kwargs)

    monkeypatch.setattr(mesg.digital.simulate, "simulate", spy)
    target = tmp_path / "run.npz"
    code, out, err = run(capsys, "simulate", *unstable_digital, "--input", "excite_x",
                         "--freq-hz", "100", "--amplitude-mv", "1", "--duration-s", "0.05",
                         "--out", target)
    assert code == 0, err
    assert_warned(seen["err_before_run"])
    assert "digital (zoh)" in seen["err_before_run"]
    assert "running it anyway" in seen["err_before_run"]
    assert err == ""                                      # nothing more after the run
    assert target.exists()
    lines = out.splitlines()
    assert lines[0].startswith("simulate: the ") and "digital (zoh;" in lines[0]
    assert lines[1].startswith("loop: the digital (zoh) loop unstable: largest |z| = ")
    assert all(line.endswith("(UNSTABLE LOOP)") for line in lines), out
    assert any(line.startswith("DAC saturated:") for line in lines)


def test_simulate_of_a_stable_loop_says_nothing_more(capsys, tmp_path, slow_dsp):
    code, out, err = run(capsys, "simulate", *slow_dsp, "--input", "excite_x",
                         "--freq-hz", "100", "--amplitude-mv", "1", "--duration-s", "0.05",
                         "--out", tmp_path / "run.npz")
    assert code == 0 and err == "", err
    assert "LOOP)" not in out and "\nloop:" not in out
    assert out.startswith("simulate: the ")


# --------------------------------------------------------------------------------------
# the library: bench results carry stability, never refuse
# --------------------------------------------------------------------------------------

def test_bench_results_carry_the_stability_of_the_loop_run(files):
    slow = load_params(files["slow_dsp"])
    zoh = DigitalOptions(method="zoh")
    settings = SweepSettings(10.0, 20.0, points=2, settle_cycles=1, integrate_cycles=2)
    measured, result = run_preset(Loop.build(slow, LoopOptions("full")), "inner-verify",
                                  settings, options=zoh)
    assert measured.options.configuration.value == "inner"
    assert result.stability.verdict == "unstable" and result.stability.method == "zoh"
    assert result.frf.metadata["stability"] == result.stability.to_dict()
    marginal = Loop.build(load_params(), LoopOptions("full", outer="rigid-body"))
    _, result = run_preset(marginal, "inner-verify", settings)
    assert result.stability.stable                       # the preset's loop, not ``loop``
    _, result = run_preset(marginal, "outer-verify", settings)
    assert result.stability.verdict == "marginal"
    table = turntable(Loop.build(load_params()), np.array([-20.0, 20.0, 60.0]))
    assert table.stability.stable and table.stability.method == "tustin"
    vib = vibration_table(Loop.build(slow, LoopOptions("inner")), np.array([100.0]), 10.0,
                          options=zoh)
    assert vib.stability.unstable


# --------------------------------------------------------------------------------------
# help text and MESG_DEBUG
# --------------------------------------------------------------------------------------

def _help(capsys, *args: str) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--help"])
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_help_documents_exit_statuses_and_mesg_debug(capsys):
    text = _help(capsys)
    assert "exit status:" in text and "MESG_DEBUG=1" in text
    assert re.search(r"^\s+3\s+unstable loop", text, re.M), text
    assert re.search(r"^\s+4\s+stability: marginal", text, re.M), text
    assert "--allow-unstable" in text
    assert "4 marginal" in _help(capsys, "stability")
    assert "warning line" in _help(capsys, "simulate")
    for command in ("frf", "sweep", "turntable", "vibration-table", "compare"):
        text = _help(capsys, command)
        assert "--allow-unstable" in text and "exit status" in text, command
        assert "3 the loop is unstable" in text, command


def test_internal_error_is_one_line_unless_mesg_debug_or_traceback(capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(mesg.loop, "closed_loop_frf", broken)  # the handler imports it
    monkeypatch.delenv("MESG_DEBUG", raising=False)
    code, out, err = run(capsys, "frf", "--freq-hz", "1")
    assert code == 70
    assert err == "mesg: internal error: RuntimeError: boom\n"
    monkeypatch.setenv("MESG_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        main(["frf", "--freq-hz", "1"])
    monkeypatch.setenv("MESG_DEBUG", "0")
    assert main(["frf", "--freq-hz", "1"]) == 70
    # --traceback does the same, before or after the subcommand
    for argv in (["--traceback", "frf", "--freq-hz", "1"],
                 ["frf", "--freq-hz", "1", "--traceback"]):
        with pytest.raises(RuntimeError, match="boom"):
            main(argv)
    capsys.readouterr()
    assert "--traceback" in _help(capsys) and "MESG_DEBUG=1" in _help(capsys)
