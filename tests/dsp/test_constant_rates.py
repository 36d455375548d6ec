"""The two ranges ``mesg export`` reports for fixed point (mesg.dsp.scaling): the largest
sinusoidal rate without DAC saturation at the worst frequency (the closed-loop rows'
envelope, formerly printed as the "loop linear range"), and the constant rates up to the
measuring range (the DAC's limit at DC), which every fixed-point word now holds.

* the largest sinusoid: the DAC gain at the reported worst frequency times the amplitude
  is the DAC limit, and no frequency of an independent dense grid has a larger gain;
* the measuring range: the DAC limit over the steady DAC command of the closed loop run
  in time under a constant rate (scipy.signal.dlsim; the rate and the next sample's
  rate columns both fed: a constant held rate), close to the static Ka dac_limit Kv / H
  of each axis (Table 1 and an anisotropic gyro, whose axes differ);
* a row's saturation threshold: the linear closed loop run in time under a constant
  rate 1 % below and above it ends below and above the row's full scale;
* end to end: the closed-loop rows are sized for constant rates up to the measuring
  range too, so the compiled Q31 export (Table 1, seed D) under a constant rate at 0.95
  of the measuring range (one axis, and both at once with either sign) and under 0.95
  of the largest sinusoid at its worst frequency stays within its a-priori error bound
  at every output (before, 190 deg/s threw the cross-axis rate output 107 times beyond
  it: a word of O saturated);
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
from mesg.digital.inputs import Sine, SmoothStep
from mesg.digital.model import W_NAMES, Y_NAMES, DigitalOptions, digital_loop
from mesg.digital.simulate import input_array
from mesg.dsp.arithmetic import arithmetic, quantized_network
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


@pytest.mark.parametrize("precision", ["q31", "q15"])
@pytest.mark.parametrize("name", ["table1", "anisotropic"])
def test_formats_hold_constant_rates_up_to_the_measuring_range(name, precision):
    """Both axes at their measuring range at once fit every word, for either gyro and
    word: a row whose bound the constant rates set fills more than half its format
    (one exponent finer would not hold it), and no word saturates inside the range."""
    ex = export(name, precision)
    constant, scaling = ex.constant, ex.scaling
    assert constant.covered
    assert scaling.measuring_range_rad_s == pytest.approx(constant.range_rad_s, rel=1e-12)
    assert scaling.constant_rate_rows
    for row in scaling.constant_rate_rows:
        assert 0.5 < constant.fraction[row] <= 1.0, row
    for axis in range(2):
        assert constant.saturates_at_rad_s[axis] > constant.range_rad_s[axis]


def _compiled_errors(ex, waveforms: list[dict], steps: int) -> list[np.ndarray]:
    """Per run of ``waveforms`` (inputs by name), the compiled export's largest error
    against the model's loop at every output (:data:`Y_NAMES`), over its error bound;
    the DAC never clips and the rotor is never lost."""
    import tempfile
    from pathlib import Path

    system = digital_loop(loop("table1"))
    errors = []
    with tempfile.TemporaryDirectory() as folder:
        runner = compile_export(write_export(ex, Path(folder) / "export"),
                                cache=Path(folder) / "lib").runner(system)
        for inputs in waveforms:
            w = input_array(inputs, steps, system.period_s, system=system)
            y_c, saturated, lost = runner.run(w[None])
            y_ref, _, _ = engine_run(pack([system]), w[None])
            assert lost[0] == -1 and not saturated.any(), inputs   # the DAC never clips
            errors.append(np.max(np.abs(y_c[0] - y_ref[0]), axis=0) / ex.bound.total)
    return errors


def test_constant_rates_up_to_the_measuring_range_fit_the_q31_export():
    """Table 1's Q31 export (seed D, the ADC envelope): O's cross-axis section states,
    once 107 times beyond the error bound at 190 deg/s, are now sized for the measuring
    range. At 0.95 of it (186.6 deg/s; about x alone, and both axes at once with either
    sign) and under the largest sinusoid at its worst frequency (0.95 of it) the
    compiled code stays within its a-priori error bound at every output; the words
    no longer saturate first inside the measuring range."""
    ex = export("table1")
    constant = ex.constant
    assert constant.covered and constant.fullest[1] <= 1.0
    assert min(constant.saturates_at_rad_s) > min(constant.range_rad_s)
    # the bound also covers the constant rates' coefficient error: the exact and the
    # quantised closed loops' DC gains differ by at most it at the measuring range
    assert ex.bound.measuring_range_rad_s == pytest.approx(constant.range_rad_s, rel=1e-12)
    dc = []
    for network in (ex.network, quantized_network(ex.network, arithmetic("q31"), ex.design)):
        lin = closed_loop_system(loop("table1"), network).linear()
        n, y = lin.A.shape[0], len(Y_NAMES)
        gain = [lin.C[:y] @ np.linalg.solve(np.eye(n) - lin.A, lin.B[:, cols].sum(axis=1))
                + lin.D[:y, cols].sum(axis=1)
                for cols in (_held_rate_columns(r, lin) for r in ("rate_x", "rate_y"))]
        dc.append(np.column_stack(gain))
    difference = np.abs(dc[0] - dc[1]) @ np.array(constant.range_rad_s)
    assert np.all(difference <= ex.bound.coefficient * (1 + 1e-9))
    rx, ry = (0.95 * r for r in constant.range_rad_s)
    rise = 0.05
    limit = ex.scaling
    waveforms = [{"rate_x": SmoothStep(rx, rise)},
                 {"rate_x": SmoothStep(rx, rise), "rate_y": SmoothStep(ry, rise)},
                 {"rate_x": SmoothStep(rx, rise), "rate_y": SmoothStep(-ry, rise)},
                 {"rate_x": Sine(0.95 * limit.rate_range, limit.rate_range_hz)}]
    errors = _compiled_errors(ex, waveforms, 20000)
    for inputs, error in zip(waveforms, errors, strict=True):
        assert np.all(error <= 1.0), (inputs, dict(zip(Y_NAMES, error, strict=True)))
    # the constant rates load the cross-axis rate output's words: its error is the
    # roundoff the bound counts, not nothing
    assert np.max(errors[0][4:6]) > 1e-3, dict(zip(Y_NAMES, errors[0], strict=True))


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
    assert facts["covered"] is True and facts["steady"] is True
    assert facts["measuring_range_rad_s"] == pytest.approx(list(ex.constant.range_rad_s))
    assert facts["saturating_row"] == list(ex.constant.saturating_row)
    assert set(manifest["error_bound_v"]) >= {"rate_within_rad_s", "excitation_within_v"}
    assert manifest["error_bound_v"]["constant_rates_within_rad_s"] == pytest.approx(
        list(ex.constant.range_rad_s), rel=1e-12)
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
    row, fraction = ex.constant.fullest
    assert constant.endswith(
        f": covered, the formats hold them, every word both at once (the fullest, {row}, "
        f"at {100 * fraction:.3g} % of its format)")
    assert "NOT covered" not in out
    error = next(line for line in lines if line.startswith("  error against the exact"))
    assert (f"case rates within {math.degrees(ex.scaling.rate_range):.4g} deg/s or constant "
            "up to the measuring range and excitations") in error
    header = (tmp_path / "q31" / "mesg_dsp.h").read_text(encoding="utf-8")
    rx, ry = ex.constant.range_rad_s
    assert (f" and constant rates within +-{rx:.4g}, +-{ry:.4g} rad/s about x, y (the "
            "measuring range)") in header
    # floating point has no formats, and says nothing of them (its error bound, taken
    # at the loop envelope's rows, covers the constant rates too)
    code, out, _ = run(capsys, "export", "--format", "c", "--precision", "float64", "--out",
                       tmp_path / "f64")
    assert code == 0 and "largest sinusoidal" not in out
    assert not any(line.startswith("  constant rates") for line in out.splitlines())
    assert export_dsp(loop("table1"), "float64", with_bound=False).constant is None
