"""The two ranges ``mesg export`` reports for fixed point (mesg.dsp.scaling): the largest
sinusoidal rate without DAC saturation at the worst frequency (the closed-loop rows'
envelope, formerly printed as the "loop linear range"), and whether constant rates up
to the measuring range (the DAC's limit at DC) fit every fixed-point word.

* the largest sinusoid: the DAC gain at the reported worst frequency times the amplitude
  is the DAC limit, and no frequency of an independent dense grid has a larger gain;
* the measuring range: the DAC limit over the steady DAC command of the closed loop run
  in time under a constant rate (scipy.signal.dlsim; the rate and the next sample's
  rate columns both fed: a constant held rate), close to the static Ka dac_limit Kv / H
  of each axis (Table 1 and an anisotropic gyro, whose axes differ);
* a row's saturation threshold: the linear closed loop run in time under a constant
  rate 1 % below and above it ends below and above the row's full scale;
* end to end: the compiled Q31 export (Table 1, seed D) under a constant rate 10 %
  below the first threshold stays within its a-priori error bound at every output; at
  five times the threshold (still inside the measuring range) a saturated word throws
  the cross-axis rate output ten times beyond it;
* the manifest and the console say it under the new names, never "linear range".
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest
from support.cli import run
from support.table1 import table1_loop

from mesg.digital.engine import pack
from mesg.digital.engine import run as engine_run
from mesg.digital.inputs import SmoothStep
from mesg.digital.model import W_NAMES, Y_NAMES, DigitalOptions, digital_loop
from mesg.digital.simulate import input_array
from mesg.dsp.compiled import compile_export
from mesg.dsp.export import export_dsp, full_scale, write_export
from mesg.dsp.network import dsp_network
from mesg.dsp.scaling import (
    closed_loop_system,
    constant_rates,
    largest_sinusoids,
    linear_range,
)
from mesg.errors import MesgWarning
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping

#: An anisotropic 18,000 rpm gyro: its axes' measuring ranges differ (Kv per axis).
ANISOTROPIC = {"rotor": {"Jz": 2.0e-12, "Je": [1.00e-12, 1.06e-12], "spin_rpm": 18000.0,
                         "C": [3.0e-11, 3.6e-11], "gap_m": 3e-6, "radius_m": 1.5e-3},
               "electronics": {"Kv": [2.1e-9, 1.95e-9], "Kn": [4.0e-6, 4.2e-6]},
               "controller": {"lead_ratio": 30, "inner_damping_ratio": 0.2}}


@functools.cache
def loop(name: str) -> Loop:
    if name == "table1":
        return table1_loop("full")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MesgWarning)
        return Loop.build(params_from_mapping(ANISOTROPIC), LoopOptions("full"))


@functools.cache
def export(name: str, precision: str = "q31"):
    return export_dsp(loop(name), precision)


def _closed(name: str):
    lp = loop(name)
    return closed_loop_system(lp, dsp_network(lp, DigitalOptions())).linear()


def _held_rate_columns(name: str, lin) -> list[int]:
    """The columns of a case rate about ``name``'s axis and of its next sample."""
    return [W_NAMES.index(name), W_NAMES.index(name[:-2] + "_next" + name[-2:])]


def _steady(lin, rate: str, rows: list[int], seconds: float = 8.0) -> np.ndarray:
    """The outputs ``rows`` at the end of a run of the linear closed loop from rest
    under a constant unit rate (scipy.signal.dlsim), per rad/s."""
    from scipy.signal import dlsim

    cols = _held_rate_columns(rate, lin)
    steps = int(seconds / lin.period_s)
    _, y, _ = dlsim((lin.A, lin.B[:, cols], lin.C[rows], lin.D[np.ix_(rows, cols)],
                     lin.period_s), np.ones((steps, 2)))
    return y[-1]


@pytest.mark.parametrize("name", ["table1", "anisotropic"])
def test_largest_sinusoid_puts_the_dac_at_its_limit_at_its_frequency(name):
    lp = loop(name)
    network = dsp_network(lp, DigitalOptions())
    limit = largest_sinusoids(lp, network)
    assert linear_range(lp, network) == (limit.rate_rad_s, limit.excite_v)
    lin = _closed(name)
    n = lin.A.shape[0]
    dac = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]

    def gain(w: np.ndarray) -> np.ndarray:
        z = np.exp(1j * w)
        worst = np.zeros(w.size)
        for rate in ("rate_x", "rate_y"):
            cols = _held_rate_columns(rate, lin)
            X = np.linalg.solve(z[:, None, None] * np.eye(n) - lin.A,
                                np.broadcast_to(lin.B[:, cols], (w.size, n, 2)))
            H = lin.C[dac] @ X + lin.D[np.ix_(dac, cols)]
            worst = np.maximum(worst, np.abs(H[:, :, 0] + z[:, None] * H[:, :, 1]).max(axis=1))
        return worst

    at = np.array([2 * math.pi * limit.rate_hz * lin.period_s])
    assert gain(at)[0] * limit.rate_rad_s == pytest.approx(network.dac_limit, rel=1e-9)
    # a finer grid finds the peak a little higher: the amplitude is a grid's (4096
    # log-spaced points and the poles' angles), within 1e-4 of the true peak here
    grid = np.geomspace(1e-6, math.pi, 20000)
    assert np.max(gain(grid)) * limit.rate_rad_s <= network.dac_limit * (1 + 1e-4)
    assert 100.0 < limit.rate_hz < 0.5 / lin.period_s   # the loop's peak, not DC


@pytest.mark.parametrize("name", ["table1", "anisotropic"])
def test_measuring_range_is_the_dac_limit_at_dc(name):
    lp = loop(name)
    network = dsp_network(lp, DigitalOptions())
    constant = export(name).constant
    lin = _closed(name)
    dac = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]
    plant = lp.plant
    for axis, rate in enumerate(("rate_x", "rate_y")):
        dc = _steady(lin, rate, dac)
        assert constant.range_rad_s[axis] == pytest.approx(
            network.dac_limit / np.max(np.abs(dc)), rel=1e-6)
        # a rate about x is rebalanced on y: Ka dac_limit Kv_y / H (and x for y)
        other = 1 - axis
        static = (plant.electronics.Ka[other] * network.dac_limit
                  * plant.electronics.Kv[other] / plant.rotor.H)
        assert constant.range_rad_s[axis] == pytest.approx(static, rel=0.01)
    if name == "anisotropic":
        assert constant.range_rad_s[0] / constant.range_rad_s[1] == pytest.approx(
            1.95 / 2.1, rel=0.01)


@pytest.mark.parametrize("name", ["table1", "anisotropic"])
def test_a_row_saturates_where_constant_rates_say(name):
    """The first word's threshold about x: the linear closed loop run in time (a
    constant rate, long enough for the slowest mode) ends 1 % below its full scale at
    0.99 of it and 1 % above at 1.01; its fraction is the steady value under both axes'
    rates at their range, with the signs that add."""
    lp = loop(name)
    ex = export(name)
    constant = ex.constant
    scale = full_scale(ex.design, 32)
    row = constant.saturating_row[0]
    lin = _closed(name)
    out = set(ex.network.statespace().outputs)
    lure = closed_loop_system(lp, ex.network)
    k = lure.outputs.index(row if row in out else f"state:{row}")
    cols = _held_rate_columns("rate_x", lin)
    b = lin.B[:, cols].sum(axis=1)
    steps = int(5.0 / lin.period_s)
    for factor in (0.99, 1.01):
        rate = factor * constant.saturates_at_rad_s[0]
        x = np.zeros(lin.A.shape[0])
        for _ in range(steps):
            x = lin.A @ x + b * rate
        value = abs(lin.C[k] @ x + lin.D[k, cols].sum() * rate)
        assert value == pytest.approx(factor * scale[row], rel=2e-3)
    gains = [abs(_steady(lin, rate_name, [k])[0]) for rate_name in ("rate_x", "rate_y")]
    expected = (gains[0] * constant.range_rad_s[0] + gains[1] * constant.range_rad_s[1])
    assert constant.fraction[row] == pytest.approx(expected / scale[row], rel=1e-6)


def test_constant_rates_inside_the_measuring_range_overflow_the_q31_export():
    """Table 1's Q31 export (seed D, the ADC envelope): below the first threshold the
    compiled code stays within its error bound; at five times it (190 deg/s, inside the
    196 deg/s measuring range) a saturated word of O throws the cross-axis rate output
    ten times beyond the bound. The export says so."""
    ex = export("table1")
    constant = ex.constant
    assert not constant.covered
    threshold = min(constant.saturates_at_rad_s)
    assert 0.1 < threshold / min(constant.range_rad_s) < 0.3
    system = digital_loop(loop("table1"))
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as folder:
        runner = compile_export(write_export(ex, Path(folder) / "q31"),
                                cache=Path(folder) / "lib").runner(system)
        errors = {}
        for factor in (0.9, 5.0):
            w = input_array({"rate_x": SmoothStep(factor * threshold, 0.05)}, 20000,
                            system.period_s, system=system)
            y_c, saturated, lost = runner.run(w[None])
            y_ref, _, _ = engine_run(pack([system]), w[None])
            assert lost[0] == -1 and not saturated.any()     # the DAC never clips
            errors[factor] = np.max(np.abs(y_c[0] - y_ref[0]), axis=0) / ex.bound.total
    assert np.all(errors[0.9] <= 1.0), dict(zip(Y_NAMES, errors[0.9], strict=True))
    assert np.max(errors[5.0][4:6]) > 10.0, dict(zip(Y_NAMES, errors[5.0], strict=True))


def test_constant_rates_without_a_steady_state():
    """The paper formulation's case angle is a pole at z = 1: no steady state."""
    lp = table1_loop("full", "paper")
    network = dsp_network(lp, DigitalOptions())
    result = constant_rates(lp, network, dict.fromkeys((r.target for r in network.rows), 1.0))
    assert not result.steady and not result.covered


def test_manifest_and_console_name_the_two_ranges(capsys, tmp_path):
    code, out, err = run(capsys, "export", "--format", "c", "--precision", "q31", "--out",
                         tmp_path / "q31")
    assert code == 0, err
    import json

    manifest = json.loads((tmp_path / "q31" / "mesg_dsp.json").read_text(encoding="utf-8"))
    scaling = manifest["scaling"]
    assert "rate_range_rad_s" not in scaling and "excite_range_v" not in scaling
    ex = export_dsp(Loop.build(params_from_mapping({}), LoopOptions("full")), "q31",
                    with_bound=False)
    assert scaling["largest_sinusoidal_rate_rad_s"] == pytest.approx(ex.scaling.rate_range)
    assert scaling["largest_sinusoidal_rate_hz"] == pytest.approx(ex.scaling.rate_range_hz)
    facts = scaling["constant_rates"]
    assert facts["covered"] is False and facts["steady"] is True
    assert facts["measuring_range_rad_s"] == pytest.approx(list(ex.constant.range_rad_s))
    assert facts["saturating_row"] == list(ex.constant.saturating_row)
    assert set(manifest["error_bound_v"]) >= {"rate_within_rad_s", "excitation_within_v"}
    lines = out.splitlines()
    assert "linear range" not in out
    sinusoid = next(line for line in lines if "largest sinusoidal rate" in line)
    assert sinusoid == (
        f"  largest sinusoidal rate without DAC saturation at the worst frequency: "
        f"{math.degrees(ex.scaling.rate_range):.4g} deg/s at {ex.scaling.rate_range_hz:.5g} Hz"
        f" (excitation: {ex.scaling.excite_range_v * 1e3:.4g} mV at "
        f"{ex.scaling.excite_range_hz:.5g} Hz); the closed-loop rows' bounds hold up to it")
    constant = next(line for line in lines if line.startswith("  constant rates"))
    r = math.degrees(ex.constant.range_rad_s[0])
    assert f"(the DAC's limit at DC: +-{r:.5g} deg/s about x" in constant
    assert ": NOT covered: " in constant
    assert (f"{ex.constant.saturating_row[0]} saturates above "
            f"{math.degrees(ex.constant.saturates_at_rad_s[0]):.4g} deg/s about x") in constant
    # floating point has no formats, and says nothing of them
    code, out, _ = run(capsys, "export", "--format", "c", "--precision", "float64", "--out",
                       tmp_path / "f64")
    assert code == 0 and "constant rates" not in out and "largest sinusoidal" not in out
    assert export_dsp(loop("table1"), "float64", with_bound=False).constant is None
