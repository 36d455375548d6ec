"""Identify, retune, verify: a gyro that is not Table 1, whose nominal set is 5 % off,
measured on the virtual bench under the loop built from that nominal set; identified
from those sweeps; the loop rebuilt on the identified set and swept again.

Measured: before the retune the couplings are 46-47 dB from the exact-parameter
design's; after it within 1e-7 dB, every loop stable."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from support.cli import assert_one_line, run
from support.ident_gyros import isotropic_gyro as gyro

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import run_preset
from mesg.ident.experiments import experiment_from_sweep
from mesg.ident.greybox import FitSettings, identify
from mesg.ident.retune import retune_on_bench
from mesg.loop import Loop
from mesg.params.writing import params_toml


def five_percent_off(true):
    r = true.rotor
    return replace(true, rotor=replace(r, Je=tuple(v * 1.05 for v in r.Je), H=r.H * 0.95,
                                       C=tuple(v * 1.05 for v in r.C),
                                       lam=tuple(v * 0.95 for v in r.lam)),
                   electronics=replace(true.electronics,
                                       Kn=tuple(v * 1.05 for v in true.electronics.Kn)))


@pytest.fixture(scope="module")
def retuned():
    true = gyro()
    nominal = five_percent_off(true)
    loop = Loop.build(true, nominal=nominal)
    experiments = []
    for test, k in (("inner-verify", None), ("closed-loop", 1.0)):
        _, sweep = run_preset(loop, test, SweepSettings(2, 1000, points=21), stiffness_comp=k)
        experiments.append(experiment_from_sweep(sweep, test, stiffness_comp=k))
    identified = identify(experiments, nominal, nominal=nominal,
                          settings=FitSettings(random_starts=0, data_starts=False))
    result = retune_on_bench(true, nominal, identified.estimate,
                             settings=SweepSettings(1, 1000, points=21))
    return true, nominal, identified, result


def test_after_retuning_the_couplings_are_the_exact_designs(retuned):
    _, _, _, result = retuned
    assert all(d.stable for d in result.designs)
    for quantity in ("position_coupling_db", "position_attenuation_db", "outer_residual_db"):
        assert result.worst_gap_db("after", quantity) < 1.0  # the acceptance
        assert result.worst_gap_db("after", quantity) < 1e-3  # measured: ~1e-7 dB
        assert result.worst_gap_db("before", quantity) > 20.0  # the nominal set was off
    exact = result.design("exact")
    assert np.isfinite(exact.position_coupling_db).all()
    # D removes at least 40 dB of position coupling at 1 Hz once it is retuned
    assert result.design("after").position_attenuation_db[0] > 40.0
    assert result.design("before").position_attenuation_db[0] < 40.0


def test_an_unstable_design_is_not_measured():
    """With the seed's undamped D, a nominal H 10 % high makes the inner loop unstable
    in the DSP: that design is reported unstable, its couplings are NaN (not swept),
    and the retuned one is stable and measured."""
    from mesg.loop import LoopOptions

    true = gyro()
    wild = replace(true, rotor=replace(true.rotor, H=true.rotor.H * 1.1))
    result = retune_on_bench(true, wild, true, options=LoopOptions(inner="seed"),
                             settings=SweepSettings(2, 200, points=5))
    before = result.design("before")
    assert before.stability["inner-verify"].unstable and not before.stable
    assert np.isnan(before.position_coupling_db).all()
    assert np.isnan(before.position_attenuation_db).all()
    assert result.design("after").stable
    assert np.isfinite(result.design("after").position_coupling_db).all()


def test_cli_retune(capsys, tmp_path, retuned):
    true, nominal, identified, _ = retuned
    for name, params in (("true", true), ("nominal", nominal),
                         ("identified", identified.estimate)):
        (tmp_path / f"{name}.toml").write_text(params_toml(params, name), encoding="utf-8")
    out, plot = tmp_path / "retune.json", tmp_path / "retune.png"
    code, stdout, stderr = run(capsys, "retune", "--params", tmp_path / "true.toml",
                               "--nominal", tmp_path / "nominal.toml", "--identified",
                               tmp_path / "identified.toml", "--points", "9", "--f-min", "2",
                               "--json", out, "--plot", plot)
    assert code == 0, stderr
    assert "after: inner-verify stable, outer-verify stable, stiffness stable" in stdout
    # each design named by the set it composes (the file applied over --params)
    plant = tmp_path / "true.toml"
    assert (f"retune on the virtual bench (plant: {plant}), 9 points 2-1000 Hz; the DSP "
            f"built from: before {plant} + {tmp_path / 'nominal.toml'}; after {plant} + "
            f"{tmp_path / 'identified.toml'}; exact the plant {plant}\n") in stdout
    gap = float(stdout.split("worst |after - exact|: position coupling ")[1].split()[0])
    assert gap < 1.0
    assert plot.read_bytes().startswith(b"\x89PNG")
    import json

    designs = json.loads(out.read_text(encoding="utf-8"))["designs"]
    assert [d["label"] for d in designs] == ["before", "after", "exact"]


@pytest.mark.parametrize("args, fragments", [
    (["--identified", "x.toml", "--outer-damping", "0.1"], ["--outer-damping", "rigid-body"]),
    (["--identified", "x.toml", "--plot", "x.pdf"], ["--plot 'x.pdf'", ".png or .svg"]),
    (["--identified", "x.toml", "--points", "0"], ["--points"]),
])
def test_retune_bad_arguments(capsys, args, fragments):
    code, _, stderr = run(capsys, "retune", *args)
    assert code == 2
    assert_one_line(stderr, *fragments)


def test_retune_missing_identified_file(capsys, tmp_path):
    code, _, stderr = run(capsys, "retune", "--identified", tmp_path / "none.toml")
    assert code == 1
    assert_one_line(stderr, "none.toml")
