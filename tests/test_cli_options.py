"""The command line's options: every one documented with its default, one table of
subcommands, one builder of each option object, and options that would have no effect
refused (one line, exit status 2, nothing computed or written)."""

from __future__ import annotations

import argparse

import pytest
from support.cli import run

from mesg.cli import COMMANDS, build_parser
from mesg.cli.options import digital_options, loop_options
from mesg.digital import DigitalOptions, Method
from mesg.loop import LoopOptions


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_one_table_of_subcommands():
    parser = build_parser()
    assert set(_subparsers(parser)) == set(COMMANDS)
    for name, command in COMMANDS.items():
        assert callable(command.run) and command.help, name


def _options(parser):
    for action in parser._actions:
        if action.option_strings and not isinstance(action, (argparse._HelpAction,
                                                             argparse._VersionAction)):
            yield action


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_option_has_help_and_shows_its_default(name):
    sub = _subparsers(build_parser())[name]
    formatter = sub._get_formatter()
    for action in _options(sub):
        assert action.help, (name, action.option_strings)
        shown = formatter._get_help_string(action)
        flag = isinstance(action, argparse._StoreTrueAction)
        if not (flag or action.required):
            assert "default" in shown, (name, action.option_strings, shown)
        if action.default not in (None, False, argparse.SUPPRESS):
            # the stated default is the real one when argparse holds it
            assert "%(default)" in shown or str(action.default) in shown or \
                "default:" in shown, (name, action.option_strings, shown)


def _help(*argv: str, capsys) -> str:
    with pytest.raises(SystemExit):
        build_parser().parse_args([*argv, "--help"])
    return " ".join(capsys.readouterr().out.split())  # lines unwrapped


def test_help_shows_the_defaults(capsys):
    text = _help("sweep", capsys=capsys)
    assert "log-spaced points (default: 101)" in text
    assert "source level, mV peak (seed: below 10 mV) (default: 5.0)" in text
    assert "ADC full scale +-V, with --adc-bits (default: 10)" in text
    text = _help("frf", capsys=capsys)
    assert "full (+ O) (default: full)" in text
    assert "--f-max (default: 200)" in text
    assert "(default: continuous)" in text


def _parse(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


def test_the_builders_give_the_library_defaults():
    args = _parse("frf", "--freq-hz", "1")
    assert digital_options(args) is None
    assert loop_options(args) == LoopOptions()
    args = _parse("sweep", "--test", "inner-verify", "--out", "x")
    assert digital_options(args) == DigitalOptions()


def test_the_builders_carry_every_option():
    args = _parse("simulate", "--input", "excite_x", "--freq-hz", "100", "--out", "r.npz",
                  "--method", "matched", "--prewarp-hz", "300", "--noise", "1e-6",
                  "--adc-bits", "12", "--adc-range-v", "5", "--seed", "3")
    assert digital_options(args) == DigitalOptions(Method.MATCHED, 300.0, 12, 5.0, 1e-6)
    args = _parse("stability", "--loop", "full", "--model", "paper", "--stiffness-comp",
                  "0.5", "--outer", "rigid-body", "--outer-damping", "0.2", "--inner", "seed",
                  "--domain", "digital", "--method", "zoh")
    assert loop_options(args) == LoopOptions("full", "paper", 0.5, "rigid-body", 0.2, "seed")
    assert digital_options(args) == DigitalOptions(Method.ZOH)


SIM = ["simulate", "--input", "excite_x", "--duration-s", "0.01"]
SWEEP = ["sweep", "--test", "inner-verify", "--points", "2", "--quiet"]

# (arguments, fragments of the one-line reason)
REFUSED = [
    pytest.param(["frf", "--freq-hz", "1", "--method", "zoh"],
                 ["--method zoh", "add --domain digital"], id="method-continuous"),
    pytest.param(["frf", "--freq-hz", "1", "--prewarp-hz", "100"],
                 ["--prewarp-hz", "digital loop"], id="prewarp-continuous"),
    pytest.param(["frf", "--freq-hz", "1", "--domain", "digital", "--method", "zoh",
                  "--prewarp-hz", "100"], ["--prewarp-hz", "zoh", "tustin and matched"],
                 id="prewarp-zoh"),
    pytest.param(["frf", "--freq-hz", "1,2", "--points", "5"], ["--points", "--freq-hz"],
                 id="points-with-freq-hz"),
    pytest.param(["frf", "--freq-hz", "1", "--loop", "plain", "--inner", "seed"],
                 ["--inner", "plain loop has no inner decoupler"], id="inner-plain"),
    pytest.param(["stability", "--loop", "inner", "--outer", "rigid-body"],
                 ["--outer", "inner loop has no outer decoupler"], id="outer-inner"),
    pytest.param(["stability", "--loop", "stiffness", "--outer-damping", "0.1"],
                 ["--outer-damping", "no outer decoupler"], id="outer-damping-stiffness"),
    pytest.param(["stability", "--outer-damping", "0.1"],
                 ["--outer-damping", "add --outer rigid-body"], id="outer-damping-paper"),
    pytest.param([*SIM, "--freq-hz", "10", "--adc-range-v", "5"],
                 ["--adc-range-v", "add --adc-bits"], id="adc-range-without-bits"),
    pytest.param([*SIM, "--freq-hz", "10", "--seed", "4"], ["--seed", "add --noise"],
                 id="seed-without-noise"),
    pytest.param([*SIM, "--freq-hz", "10", "--start-s", "0.1"],
                 ["--start-s", "--waveform sine has no start time"], id="start-s-sine"),
    pytest.param([*SIM, "--waveform", "step", "--freq-hz", "10"],
                 ["--freq-hz", "--waveform step has no frequency"], id="freq-hz-step"),
    pytest.param([*SIM, "--freq-hz", "10", "--profile", "p.csv"],
                 ["--profile", "--waveform csv"], id="profile-without-csv"),
    pytest.param([*SIM, "--waveform", "csv", "--profile", "p.csv", "--amplitude-mv", "2"],
                 ["--amplitude-mv", "--profile"], id="amplitude-with-csv"),
    pytest.param([*SWEEP, "--loop", "full"], ["--loop", "--test inner-verify sets the loop"],
                 id="sweep-loop"),
    pytest.param([*SWEEP, "--outer", "rigid-body"], ["--outer", "inner loop"],
                 id="sweep-outer-inner-verify"),
    pytest.param(["sweep", "--test", "closed-loop", "--inner", "seed", "--quiet"],
                 ["--inner", "stiffness loop"], id="sweep-inner-closed-loop"),
    pytest.param(["sweep", "--test", "stiffness", "--stiffness-comp", "0", "--inner", "seed"],
                 ["--inner", "plain loop"], id="sweep-inner-plain"),
    pytest.param(["turntable", "--method", "zoh", "--prewarp-hz", "100"],
                 ["--prewarp-hz", "zoh"], id="turntable-prewarp-zoh"),
    pytest.param(["vibration-table", "--seed", "1"], ["--seed", "add --noise"],
                 id="vibration-seed"),
    pytest.param(["compare", "m.csv", "--path", "excite_x:pos_x", "--method", "zoh"],
                 ["--method", "add --domain digital"], id="compare-method"),
    pytest.param(["robustness", "--map-points", "5"], ["--map-points", "give --map"],
                 id="map-points-without-map"),
    pytest.param(["robustness", "--domain", "continuous", "--prewarp-hz", "50"],
                 ["--prewarp-hz", "drop --domain continuous"], id="robustness-prewarp"),
]


@pytest.mark.parametrize(("args", "fragments"), REFUSED)
def test_an_option_without_effect_is_refused(capsys, tmp_path, monkeypatch, args, fragments):
    monkeypatch.chdir(tmp_path)  # nothing may be written
    code, out, err = run(capsys, *args, *([] if args[0] in ("frf", "stability", "turntable",
                                                             "vibration-table", "compare",
                                                             "robustness")
                                          else ["--out", "out.npz" if args[0] == "simulate"
                                                else "sweep-out"]))
    assert code == 2, err
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert err.startswith(f"mesg {args[0]}: ")
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    assert list(tmp_path.iterdir()) == []


def test_the_same_options_with_effect_are_accepted(capsys, tmp_path):
    # the counterparts of some refusals above run
    code, out, err = run(capsys, "frf", "--freq-hz", "1", "--domain", "digital", "--method",
                         "matched", "--prewarp-hz", "100")
    assert code == 0, err
    code, out, err = run(capsys, "stability", "--outer", "rigid-body", "--outer-damping",
                         "0.3", "--format", "json")
    assert code in (0, 4), err
    code, out, err = run(capsys, *SIM, "--waveform", "step", "--start-s", "0.002",
                         "--noise", "1e-7", "--seed", "2", "--adc-bits", "14",
                         "--adc-range-v", "5", "--out", tmp_path / "run.npz")
    assert code == 0, err
