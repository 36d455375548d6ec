"""The virtual bench against the compiled C of an export (``swept_sine(...,
controller=...)``, :mod:`mesg.dsp.compiled`).

The reference is the same bench on the Python model of the DSP: the analog side (the
sampled plant, the DAC, the ADC) is the same in both, so a float64 export must give the
model's sweep to roundoff, a Q15 one a sweep that differs by its quantisation. Each
export is compiled once per module; the closed-loop kernel is compiled by numba once per
library (a few seconds each: four libraries here).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import replace

import numpy as np
import pytest

from mesg.bench.analyzer import SweepSettings, controller_options, swept_sine
from mesg.bench.procedures import PRESETS, preset_loop, run_preset
from mesg.digital import DigitalOptions
from mesg.dsp.compiled import compile_export, read_manifest
from mesg.dsp.export import export_dsp, write_export
from mesg.errors import ArgumentTypeError, ExportError
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping

pytestmark = pytest.mark.skipif(not any(shutil.which(c) for c in ("cc", "gcc")),
                                reason="no C compiler")

OUTPUTS = ("pos_y", "pos_x")
#: 7 points 10..300 Hz, short settle and integration: ~1.6 s simulated per sweep.
SETTINGS = SweepSettings(10.0, 300.0, points=7, settle_cycles=3.0, integrate_cycles=4.0,
                         settle_min_s=0.02)
FLOAT64_RTOL = 1e-9            # per point, |compiled - model| / |model| (measured <= 1e-12)
#: Q15 at a 50 mV source: |compiled - model| / |model| of excite_x -> pos_x within 5 % between
#: 20 and 120 Hz (measured 0.1 % to 1.3 %; 4 % to 34 % at the default 5 mV, where the
#: source is 16 ADC codes of the Q15 input and u_x's LSB is 1/8 V).
Q15_LEVEL_V = 0.05
Q15_MID_BAND_HZ = (20.0, 120.0)
Q15_RTOL = 0.05


@pytest.fixture(scope="module")
def inner(table1):
    """The loop inner-verify sweeps (the inner loop of the default options)."""
    return preset_loop(Loop.build(table1, LoopOptions("full")), PRESETS["inner-verify"])


@pytest.fixture(scope="module")
def folders(tmp_path_factory, inner, table1):
    """Export folders: the inner loop in float64 and Q15, the full loop in float64."""
    root = tmp_path_factory.mktemp("exports")
    full = Loop.build(table1, LoopOptions("full"))
    made = {}
    for name, loop, precision in (("inner64", inner, "float64"), ("inner15", inner, "q15"),
                                  ("full64", full, "float64")):
        made[name] = write_export(export_dsp(loop, precision), root / name)
    return made


@pytest.fixture(scope="module")
def compiled(folders, tmp_path_factory):
    cache = tmp_path_factory.mktemp("libraries")
    return {name: compile_export(folder, cache) for name, folder in folders.items()}


@pytest.fixture(scope="module")
def model_sweep(inner):
    return swept_sine(inner, "excite_x", OUTPUTS, SETTINGS)


@pytest.fixture(scope="module")
def float64_sweep(inner, compiled):
    return swept_sine(inner, "excite_x", OUTPUTS, SETTINGS, controller=compiled["inner64"])


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| / |b| per point (the relative error of each measured complex ratio)."""
    return np.abs(a - b) / np.abs(b)


def test_float64_export_equals_the_python_model(float64_sweep, model_sweep):
    got, want = float64_sweep.frf.data, model_sweep.frf.data
    assert np.all(np.isfinite(got))
    rel = _relative(got, want)
    assert np.all(rel <= FLOAT64_RTOL), rel[:, :, 0]
    # ... and it is the compiled code that ran: another realisation of the DSP (coupled
    # sections in C), so not bit for bit the model's sums
    assert not np.array_equal(got, want)
    assert not float64_sweep.lost and not float64_sweep.saturated.any()
    np.testing.assert_array_equal(float64_sweep.level_v, model_sweep.level_v)
    assert float64_sweep.simulated_s == model_sweep.simulated_s


def test_q15_export_differs_by_its_quantisation(inner, compiled):
    settings = replace(SETTINGS, level_v=Q15_LEVEL_V)
    model = swept_sine(inner, "excite_x", OUTPUTS, settings)
    q15 = swept_sine(inner, "excite_x", OUTPUTS, settings, controller=compiled["inner15"])
    assert np.all(np.isfinite(q15.frf.data)) and not q15.lost
    assert not q15.saturated.any()
    pos_x = OUTPUTS.index("pos_x")
    rel = _relative(q15.frf.data[:, pos_x, 0], model.frf.data[:, pos_x, 0])
    assert np.all(rel > 1e-9), rel                      # not the model
    f = q15.frf.frequency_hz
    mid = (f >= Q15_MID_BAND_HZ[0]) & (f <= Q15_MID_BAND_HZ[1])
    assert mid.sum() == 3
    assert np.all(rel[mid] <= Q15_RTOL), rel
    assert q15.frf.metadata["controller"]["precision"] == "q15"


def test_metadata_records_the_compiled_controller(float64_sweep, model_sweep, folders):
    facts = float64_sweep.frf.metadata["controller"]
    manifest = read_manifest(folders["inner64"])
    assert facts["kind"] == "compiled C"
    assert facts["precision"] == "float64" == manifest["precision"]
    assert facts["folder"] == str(folders["inner64"])
    assert facts["structure"] == "coupled" == manifest["loop"]["structure"]
    assert facts["method"] == "tustin" == manifest["loop"]["method"]
    assert facts["configuration"] == "inner"
    json.dumps(float64_sweep.frf.metadata, allow_nan=False)   # plain JSON
    assert "controller" not in model_sweep.frf.metadata
    # the stability guard is the model loop's, as without the controller
    assert float64_sweep.frf.metadata["stability"] == model_sweep.frf.metadata["stability"]
    assert float64_sweep.stability == model_sweep.stability


def test_auto_level_repeats_a_point_from_the_same_state(inner, compiled):
    """A 50 mV start against a 5 mV target on pos_x re-runs every point once from the
    same state (the C state included): the levels and the ratios are the model's."""
    settings = replace(SETTINGS, points=3, level_v=0.05, auto_level=True,
                       auto_level_target_v=0.005, auto_level_tolerance_db=0.5)
    model = swept_sine(inner, "excite_x", OUTPUTS, settings, reference="pos_x")
    got = swept_sine(inner, "excite_x", OUTPUTS, settings, reference="pos_x",
                     controller=compiled["inner64"])
    assert np.all(model.level_v < 0.01)          # the retries happened
    np.testing.assert_allclose(got.level_v, model.level_v, rtol=1e-9)
    assert np.all(_relative(got.frf.data, model.frf.data) <= FLOAT64_RTOL)


def test_run_preset_threads_the_controller(inner, compiled, table1):
    base = Loop.build(table1, LoopOptions("full"))
    settings = replace(SETTINGS, points=2, f_start_hz=50.0, f_stop_hz=100.0)
    loop, result = run_preset(base, "inner-verify", settings,
                              controller=compiled["inner64"])
    assert loop.options.configuration.value == "inner"
    assert result.frf.metadata["controller"]["folder"] == str(compiled["inner64"].folder)


def test_an_export_of_another_loop_is_refused(inner, compiled):
    with pytest.raises(ExportError, match=r"DSP of the full loop.*swept is the inner loop"):
        swept_sine(inner, "excite_x", OUTPUTS, SETTINGS, controller=compiled["full64"])
    with pytest.raises(ExportError, match="full loop"):
        run_preset(Loop.build(inner.plant, LoopOptions("full"), nominal=inner.nominal),
                   "inner-verify", SETTINGS, controller=compiled["full64"])


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")  # 23.5 deg at 10 kHz
def test_another_sample_rate_is_refused(compiled):
    plant = params_from_mapping({"electronics": {"sample_rate_hz": 10000.0}})
    loop = preset_loop(Loop.build(plant, LoopOptions("full")), PRESETS["inner-verify"])
    with pytest.raises(ExportError, match="20000 Hz, the loop samples at 10000 Hz"):
        swept_sine(loop, "excite_x", OUTPUTS, SETTINGS, controller=compiled["inner64"])


def test_the_export_fixes_the_discretisation(inner, folders):
    manifest = read_manifest(folders["inner64"])
    model = controller_options(inner, manifest)
    assert model.method.value == "tustin"
    assert model.prewarp_hz == manifest["prewarp_hz"]
    kept = controller_options(inner, manifest,
                              DigitalOptions(adc_bits=16, noise_v_per_rthz=1e-7))
    assert (kept.adc_bits, kept.noise_v_per_rthz) == (16, 1e-7)     # the analog side's
    with pytest.raises(ExportError, match="fixes its discretisation: method tustin"):
        controller_options(inner, manifest, DigitalOptions(method="zoh"))
    with pytest.raises(ExportError, match="fixes its discretisation: prewarp"):
        controller_options(inner, manifest, DigitalOptions(prewarp_hz=1000.0))


@pytest.mark.parametrize(("change", "message"), [
    (lambda m: m["loop"].update(inner="seed"), "inner decoupler seed.*has damped"),
    (lambda m: m["loop"].update(stiffness_comp=0.5), "stiffness-compensation ratio 0.5"),
    (lambda m: m.update(outputs=m["outputs"][:-1]), "outputs are dac_x"),
    (lambda m: m.update(inputs=m["inputs"][:2]), "inputs are pos_x, pos_y; the DSP"),
    (lambda m: m.pop("loop"), "does not say which loop"),
    (lambda m: m["loop"].update(outer_damping=0.1), "outer damping 0.1"),
    (lambda m: m["parameters"]["rotor"].update(spin_rpm=12100.0),
     r"another nominal parameter set \(rotor.spin_rpm: 12100.0 against 12000.0\)"),
])
def test_a_dsp_that_does_not_fit_is_refused(inner, folders, change, message):
    manifest = json.loads(json.dumps(read_manifest(folders["inner64"])))
    change(manifest)
    with pytest.raises(ExportError, match=message):
        controller_options(inner, manifest)


def test_the_controller_must_be_a_compiled_dsp(inner, folders):
    with pytest.raises(ArgumentTypeError, match="controller"):
        swept_sine(inner, "excite_x", OUTPUTS, SETTINGS, controller=str(folders["inner64"]))
