"""The exported C compiled and run in closed loop (``mesg.dsp.compiled``) against the
model: float64 equals the engine (:func:`mesg.digital.engine.run`); float32, Q31 and
Q15 stay within the error bounds of ``mesg.dsp.bounds`` sample by sample, and those
bounds are not vacuous (their looseness is measured and held to a ceiling).

The loop is Table 1's full loop (damped D, the ``mesg export`` default); float64 also
runs on the seed's inner loop (its hidden nutation mode at |z| = 0.99998). Three
stimuli of 20000 samples (1 s): a sine (a 37 Hz, 0.01 rad/s rate about x and a 413 Hz,
2 mV excitation on y), a step (0.05 rad/s about y at 0.1 s, 1 mV on excite_x at 0.4 s)
and a multisine (rates at 3, 110 and 970 Hz, excitations at 60, 455 and 2500 Hz). Every
export, compiled library, runner and bound is built once per module.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest
from support.table1 import table1_loop

from mesg.digital.engine import pack
from mesg.digital.engine import run as engine_run
from mesg.digital.inputs import MultiSine, Sine, Step
from mesg.digital.model import Y_NAMES, digital_loop
from mesg.digital.simulate import input_array
from mesg.dsp.arithmetic import arithmetic, quantized_network
from mesg.dsp.bounds import coefficient_error, roundoff_bound, row_errors
from mesg.dsp.compiled import compile_export
from mesg.dsp.export import export_dsp, write_export
from mesg.errors import ExportError
from mesg.loop import Loop
from mesg.params import params_from_mapping

STEPS = 20_000
STIMULI = {
    "sine": {"rate_x": Sine(0.01, 37.0), "excite_y": Sine(0.002, 413.0)},
    "step": {"rate_y": Step(0.05, 0.1), "excite_x": Step(0.001, 0.4)},
    "multisine": {"rate_x": MultiSine((0.004, 0.004, 0.004), (3.0, 110.0, 970.0)),
                  "excite_x": MultiSine((5e-4, 5e-4, 5e-4), (60.0, 455.0, 2500.0),
                                        (0.3, 1.1, 2.0))},
}
LOOPS = {"full": ("full", "damped"), "inner-seed": ("inner", "seed")}
#: (precision, fixed-point envelope) of the bound tests; q15 also with the default
#: ADC envelope (its bounds are far looser, the samplewise check must hold all the same).
IMPLEMENTATIONS = {"float32": ("float32", "adc"), "q31": ("q31", "loop"),
                   "q15": ("q15", "loop"), "q15-adc": ("q15", "adc")}
POS, DRIVE, RATE, DAC = ((0, 1), (2, 3), (4, 5), (6, 7))
assert Y_NAMES[4:6] == ("rate_out_x", "rate_out_y") and Y_NAMES[6:] == ("dac_x", "dac_y")


@functools.cache
def _loop(name: str) -> Loop:
    configuration, inner = LOOPS[name]
    return table1_loop(configuration, inner=inner)


@functools.cache
def _system(name: str):
    return digital_loop(_loop(name))


@functools.cache
def _inputs(loop: str, stimulus: str) -> np.ndarray:
    system = _system(loop)
    return input_array(STIMULI[stimulus], STEPS, system.period_s, system=system)


@functools.cache
def _reference(loop: str, stimulus: str) -> np.ndarray:
    y, _, lost = engine_run(pack([_system(loop)]), _inputs(loop, stimulus)[None])
    assert lost[0] == -1
    return y[0]


@pytest.fixture(scope="module")
def compiled(tmp_path_factory):
    """compiled(loop, precision, envelope) -> (export, runner), built once."""
    root = tmp_path_factory.mktemp("compiled")
    cache = root / "lib"
    made: dict[tuple[str, str, str], tuple] = {}

    def get(loop: str, precision: str, envelope: str = "adc"):
        key = (loop, precision, envelope)
        if key not in made:
            export = export_dsp(_loop(loop), precision, envelope=envelope)
            folder = write_export(export, root / "-".join(key))
            made[key] = (export, compile_export(folder, cache=cache).runner(_system(loop)))
        return made[key]

    return get


@pytest.fixture(scope="module")
def analysis(compiled):
    """analysis(implementation, stimulus) -> dict of the full loop's runs and bounds."""
    done: dict[tuple[str, str], dict] = {}

    def get(implementation: str, stimulus: str) -> dict:
        key = (implementation, stimulus)
        if key not in done:
            precision, envelope = IMPLEMENTATIONS[implementation]
            export, runner = compiled("full", precision, envelope)
            w = _inputs("full", stimulus)
            y_c, saturated, lost = runner.run(w[None])
            assert lost[0] == -1 and not saturated.any()
            arith = arithmetic(precision)
            qnet = quantized_network(export.network, arith, export.design)
            y_exact, y_q, peaks = coefficient_error(_loop("full"), export.network, qnet, w)
            eps, var = row_errors(qnet, arith, export.design, peaks)
            bound = roundoff_bound(_loop("full"), qnet, eps, var, steps=STEPS)
            done[key] = {"y_c": y_c[0], "y_ref": _reference("full", stimulus),
                         "y_exact": y_exact, "y_q": y_q, "bound": bound}
        return done[key]

    return get


def _peak(y: np.ndarray) -> np.ndarray:
    return np.max(np.abs(y), axis=0)


@pytest.mark.parametrize("stimulus", STIMULI)
@pytest.mark.parametrize("loop", LOOPS)
def test_float64_equals_the_engine(compiled, loop, stimulus):
    """The float64 C in closed loop gives the engine's outputs to 1e-12 of each output's
    peak (measured: at most 5e-13, on the full loop's rate outputs; 7e-14 on the seed
    inner loop), without a DAC clamp or a lost rotor."""
    _, runner = compiled(loop, "float64")
    y, saturated, lost = runner.run(_inputs(loop, stimulus)[None])
    y_ref = _reference(loop, stimulus)
    assert y.shape == (1, STEPS, len(Y_NAMES)) and saturated.shape == (1, STEPS)
    assert lost[0] == -1 and not saturated.any()
    peak = _peak(y_ref)
    assert np.all(peak > 0)
    error = _peak(y[0] - y_ref)
    assert np.all(error <= 1e-12 * peak), dict(zip(Y_NAMES, error / peak, strict=True))


@pytest.mark.parametrize("precision", ["float64", "q15"])
def test_a_run_continues_from_its_final_state(compiled, precision):
    """Two segments, the second from the first's final state (analog side and the C
    mesg_state), give exactly the one run; a run from initial_state(zero) is the run
    from the default start."""
    _, runner = compiled("full", precision)
    w = _inputs("full", "multisine")[None]
    whole, sat_whole, lost_whole = runner.run(w)
    x0 = runner.initial_state(np.zeros(_system("full").A.shape[0]))[None]
    assert np.array_equal(runner.run(w, x0)[0], whole)
    middle = np.empty((1, runner.n_x))
    first, sat_first, lost_first = runner.run(w[:, :7_001], x0, final_state=middle)
    second, sat_second, lost_second = runner.run(w[:, 7_001:], middle.copy())
    assert lost_whole[0] == lost_first[0] == lost_second[0] == -1
    assert np.array_equal(np.concatenate([first, second], axis=1), whole)
    assert np.array_equal(np.concatenate([sat_first, sat_second], axis=1), sat_whole)
    assert np.any(middle[0, runner.n_analog:] != 0.0)  # the C state was carried over


@pytest.mark.filterwarnings("ignore:.*phase margin:mesg.errors.MesgWarning")
def test_runner_refuses_another_sample_rate_or_dac_limit(compiled):
    """The compiled DSP runs at the rate it was exported for: a loop sampled at 10 kHz,
    or with another DAC limit, is refused with an ExportError naming both values."""
    export, runner = compiled("full", "float64")
    dsp = runner.dsp
    slow = Loop.build(params_from_mapping({"electronics": {"sample_rate_hz": 10000.0}}))
    with pytest.raises(ExportError, match=r"20000 Hz.*10000 Hz"):
        dsp.runner(digital_loop(slow))
    weak = Loop.build(params_from_mapping({"electronics": {"dac_limit_v": 1.0}}))
    with pytest.raises(ExportError, match=r"1\.25 V.*1 V"):
        dsp.runner(digital_loop(weak))


@pytest.mark.parametrize("stimulus", STIMULI)
@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
def test_compiled_within_the_error_bound(analysis, implementation, stimulus):
    """Sample by sample, |y_C - y_ref| <= |y_q - y_ref| + worst_case (coefficient error
    exactly, roundoff bounded) at every output, with a slack of 1e-11 of the output's
    peak for the float64 arithmetic of the references; and the closed loop with the
    exact network (bounds' own run) is the engine's to 1e-12."""
    a = analysis(implementation, stimulus)
    y_c, y_ref, y_q, bound = a["y_c"], a["y_ref"], a["y_q"], a["bound"]
    peak = _peak(y_ref)
    assert np.all(_peak(a["y_exact"] - y_ref) <= 1e-12 * peak)
    assert bound.worst_case.shape == bound.sigma.shape == (len(Y_NAMES),)
    assert np.all(bound.worst_case > 0) and np.all(np.isfinite(bound.worst_case))
    allowed = np.abs(y_q - y_ref) + bound.worst_case + 1e-11 * peak
    excess = np.abs(y_c - y_ref) - allowed
    assert np.all(excess <= 0), dict(zip(Y_NAMES, excess.max(axis=0), strict=True))


#: Ceilings of worst_case / max|y_C - y_q| (envelope "loop" for fixed point), per output
#: group, from the measurements of the docstring below with about 1.5x headroom.
LOOSENESS = {
    "q31": {POS: 10.0, DRIVE: 10.0, DAC: 10.0, RATE: 80.0},
    "q15": {POS: 10.0, DRIVE: 10.0, DAC: 10.0, RATE: 80.0},
    "float32": {POS: 100.0, DRIVE: 100.0, DAC: 100.0, RATE: 700.0},
}


@pytest.mark.parametrize("stimulus", STIMULI)
@pytest.mark.parametrize("implementation", LOOSENESS)
def test_bound_looseness(analysis, implementation, stimulus):
    """The guaranteed bound is not vacuous: worst_case / max|y_C - y_q|, measured on the
    three stimuli (full loop, fixed point scaled over the loop envelope):

    ======== ========= ========= ========= ===========
    format   pos       drive     dac       rate_out
    ======== ========= ========= ========= ===========
    q31      3.9-6.2   1.6-3.0   1.6-3.0   27-44
    q15      4.2-6.4   1.5-3.0   1.6-3.0   12-53
    float32  26-72     10-53     11-61     223-481
    ======== ========= ========= ========= ===========

    asserted <= 10x for fixed point on pos, drive and dac (O's words, sized for constant
    rates up to the measuring range, are coarser than the sinusoids alone need, and
    their guaranteed roundoff grows with them: the rate outputs went from 27-35 and
    14-41 to the figures above). The rate outputs are looser:
    they are O's output, and the worst case adds every injection's impulse response in
    absolute value, i.e. assumes the rounding errors align in sign with O's lightly
    damped nutation resonance sample after sample, which real rounding never does for
    long. Float32 is looser still: its bound is gamma_n sum |c_j| max|v_j| per row, the
    largest possible relative error at the run's peak values at every sample, while
    float rounding is relative to the values of the moment and not adversarial. (With
    the ADC envelope, Q15's bounds are up to 456x the observed error: its formats leave
    the loop's signals a few LSBs, not tested here.)
    """
    a = analysis(implementation, stimulus)
    observed = _peak(a["y_c"] - a["y_q"])
    assert np.all(observed > 0)
    ratio = a["bound"].worst_case / observed
    assert np.all(ratio >= 1.0)
    for group, ceiling in LOOSENESS[implementation].items():
        for i in group:
            assert ratio[i] <= ceiling, (Y_NAMES[i], ratio[i], ceiling)


#: Ceilings of (max|y_C - y_ref| - max|y_q - y_ref|) / sigma: 6 everywhere but Q15's
#: rate outputs (see test_sigma_model).
SIGMA_CEILING = 6.0
Q15_RATE_CEILING = 15.0


@pytest.mark.parametrize("stimulus", STIMULI)
@pytest.mark.parametrize("implementation", ["float32", "q31", "q15"])
def test_sigma_model(analysis, implementation, stimulus):
    """The white-noise model is the right size: the observed peak error
    max|y_C - y_ref| is at most 6 sigma above the coefficient part max|y_q - y_ref|
    (measured: up to 4.5 sigma for Q31, 1.5 for float32), and not far below the model
    (at least 1 sigma for fixed point, whose roundoff is a full LSB of noise, 0.1 for
    float32, whose rounding is relative and small at small values; measured minima
    1.9 and 0.18).

    Q15's rate outputs under the sine reach 9.8 sigma: the 413 Hz, 2 mV excitation sits
    next to O's nutation resonance and the drive signal it sees is a few Q15 LSBs, so
    the rounding error is correlated with the signal and concentrated at the resonance,
    not white; their ceiling is 15."""
    a = analysis(implementation, stimulus)
    sigma = a["bound"].sigma
    coefficient = _peak(a["y_q"] - a["y_ref"])
    observed = _peak(a["y_c"] - a["y_ref"])
    ceiling = np.full(len(Y_NAMES), SIGMA_CEILING)
    if implementation == "q15":
        ceiling[list(RATE)] = Q15_RATE_CEILING
    assert np.all(observed <= ceiling * sigma + coefficient), \
        dict(zip(Y_NAMES, (observed - coefficient) / sigma, strict=True))
    floor = 0.1 if implementation == "float32" else 1.0
    assert np.all(_peak(a["y_c"] - a["y_q"]) >= floor * sigma), \
        dict(zip(Y_NAMES, _peak(a["y_c"] - a["y_q"]) / sigma, strict=True))


@pytest.mark.parametrize("precision", ["float64", "q15"])
def test_saturation_flags_are_the_engines(compiled, precision):
    """An excitation at 2 kHz large enough to clamp the DAC on most samples (the rotor,
    slow at that frequency, stays in range): the compiled code reports the clamp
    on the samples the engine does (float64: the same samples; Q15 with the loop
    envelope: within 5 % as many, its command being rounded), and its DAC output sits at the limit
    there. (The flag was once read past the C's outputs and never set.)"""
    system = _system("full")
    w = input_array({"excite_x": Sine(0.05, 2000.0)}, STEPS, system.period_s, system=system)
    y_ref, sat_ref, lost_ref = engine_run(pack([system]), w[None])
    assert lost_ref[0] == -1 and 1000 < sat_ref.sum() < STEPS
    _, runner = compiled("full", precision, "adc" if precision == "float64" else "loop")
    y, saturated, lost = runner.run(w[None])
    assert lost[0] == -1
    if precision == "float64":
        assert np.array_equal(saturated, sat_ref)
    else:
        assert abs(int(saturated.sum()) - int(sat_ref.sum())) <= 0.05 * sat_ref.sum()
    dac = y[0, :, DAC[0]:DAC[1] + 1]
    assert np.all(np.max(np.abs(dac[saturated[0]]), axis=1) >= 1.25 * (1 - 2e-3))
    assert np.all(np.abs(dac) <= 1.25)


@pytest.mark.parametrize("stimulus", STIMULI)
@pytest.mark.parametrize("implementation", IMPLEMENTATIONS)
def test_reported_bound_holds(compiled, analysis, implementation, stimulus):
    """What mesg export reports (mesg.dsp.bounds.implementation_bound: the coefficient
    part a priori, for any rate and excitation within the loop's linear range, plus the
    guaranteed roundoff) bounds the compiled code's distance from the engine on every
    stimulus, which all lie within that range; and the a-priori coefficient part bounds
    what the quantised closed loop actually does."""
    precision, envelope = IMPLEMENTATIONS[implementation]
    export, _ = compiled("full", precision, envelope)
    bound = export.bound
    run = analysis(implementation, stimulus)
    observed = _peak(run["y_c"] - run["y_ref"])
    assert np.all(observed <= bound.total * (1 + 1e-9) + 1e-12 * _peak(run["y_ref"])), \
        dict(zip(Y_NAMES, observed / bound.total, strict=True))
    coefficient = _peak(run["y_q"] - run["y_exact"])
    assert np.all(coefficient <= bound.coefficient * (1 + 1e-9) + 1e-15)
    rate = np.max(np.abs(_inputs("full", stimulus)[:, :2]))
    excite = np.max(np.abs(_inputs("full", stimulus)[:, 4:6]))
    assert rate <= bound.rate_range and excite <= bound.excite_range_v
