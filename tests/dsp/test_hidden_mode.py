"""The hidden nutation mode against the number format: a case where the section
structure decides stability.

The seed's inner decoupler D cancels the rotor's nutation mode exactly, so the closed
loop cannot damp it: on Table 1's inner loop with the seed D, Tustin prewarped at
3345 Hz, the exact DSP keeps it at 455.5 Hz, |z| = 0.9999787, just inside the unit
circle. Q15 coefficients unbalance the cancellation: with direct-form biquads (a1 =
-2 r cos(theta), a2 = r^2 quantised) the mode moves outside, |z| = 1.0000175; with the
coupled-form sections (r cos(theta), r sin(theta) quantised) it stays at 0.9999789.

Shown twice: by the word-length study's poles, and by the compiled Q15 code in closed
loop, where a 1 mV excitation burst leaves a sustained 455 Hz oscillation of the
position with direct sections (~5e-3 V, held by saturation and the loop's nonlinear
limits) and only the roundoff floor with coupled ones (~6e-7 V).
"""

from __future__ import annotations

import numpy as np
import pytest

from mesg.digital.model import Y_NAMES, DigitalOptions, digital_loop
from mesg.dsp.arithmetic import Arithmetic
from mesg.dsp.compiled import compile_export
from mesg.dsp.export import export_dsp, write_export
from mesg.dsp.wordlength import word_length_study
from mesg.loop import Loop, LoopOptions
from mesg.params import load_params

OPTIONS = DigitalOptions(prewarp_hz=3345.0)
HIDDEN_HZ = 455.5
Q15 = Arithmetic(False, 16)
STEPS = 200_000        # 10 s; the direct form's oscillation is full grown within 2 s
BURST = 2_000          # samples of 1 mV on excite_x at the start
WINDOW = 40_000        # 2 s lock-in windows
BAND_HZ = (450.0, 461.0)


@pytest.fixture(scope="module")
def loop() -> Loop:
    return Loop.build(load_params(), LoopOptions("inner", inner="seed"))


@pytest.fixture(scope="module")
def studies(loop):
    """The word-length study of Q15, per structure."""
    return {s: word_length_study(loop, [Q15], 1.0, OPTIONS, structure=s)
            for s in ("direct", "coupled")}


@pytest.mark.parametrize("structure", ["direct", "coupled"])
def test_exact_dsp_keeps_the_hidden_mode_inside(studies, structure):
    """The exact DSP (float64 model): stable, its hidden mode at 455.5 Hz with
    |z| = 0.9999787 (lightly damped, zeta 1.5e-4), whatever the structure."""
    exact = studies[structure].reference
    assert exact.stable
    assert abs(exact.hidden_mode_hz - HIDDEN_HZ) < 1.0
    assert exact.hidden_mode_radius == pytest.approx(0.9999787, abs=1e-6)
    assert 0 < exact.hidden_mode_damping < 1e-3
    assert exact.spectral_radius < 1.0


def test_q15_direct_form_destabilises_the_hidden_mode(studies):
    """Q15 with direct-form sections: the hidden mode, still within 1 Hz of 455.5 Hz,
    leaves the unit circle (|z| = 1.0000175, negative damping); the study then reports
    no coupling floor and no noise (there is none)."""
    q15 = studies["direct"].results[0]
    assert q15.arithmetic == Q15
    assert not q15.stable
    assert abs(q15.hidden_mode_hz - HIDDEN_HZ) < 1.0
    assert q15.hidden_mode_radius > 1.0 + 1e-5
    assert q15.hidden_mode_radius == pytest.approx(q15.spectral_radius, abs=1e-9)
    assert q15.hidden_mode_damping < 0
    assert q15.position_coupling_db is None and q15.rate_coupling_db is None
    assert q15.noise_v_rthz is None and q15.noise_dph_rthz is None


def test_q15_coupled_form_keeps_the_hidden_mode(studies):
    """Q15 with the coupled-form sections: stable, the hidden mode within 1 Hz of
    455.5 Hz and within 1e-6 of the exact |z| (measured 0.9999789 against 0.9999787)."""
    q15 = studies["coupled"].results[0]
    exact = studies["coupled"].reference
    assert q15.stable and q15.spectral_radius < 1.0
    assert abs(q15.hidden_mode_hz - HIDDEN_HZ) < 1.0
    assert abs(q15.hidden_mode_radius - exact.hidden_mode_radius) < 1e-6
    assert q15.hidden_mode_damping > 0
    assert q15.noise_v_rthz is not None and np.isfinite(q15.noise_v_rthz)


def _amplitudes(signal: np.ndarray, period_s: float) -> np.ndarray:
    """Per WINDOW-sample window: the largest lock-in amplitude of ``signal`` over
    BAND_HZ (a 0.1 Hz grid, Hann window, its mean removed)."""
    frequencies = np.arange(BAND_HZ[0], BAND_HZ[1] + 1e-9, 0.1)
    t = np.arange(WINDOW) * period_s
    window = np.hanning(WINDOW)
    reference = np.exp(-2j * np.pi * np.outer(frequencies, t)) * window
    out = []
    for start in range(0, signal.size - WINDOW + 1, WINDOW):
        segment = signal[start:start + WINDOW]
        segment = segment - segment.mean()
        out.append(np.max(np.abs(reference @ segment)) * 2.0 / window.sum())
    return np.array(out)


@pytest.fixture(scope="module")
def oscillations(loop, tmp_path_factory):
    """structure -> the pos_x amplitude near 455 Hz per 2 s window of the compiled Q15
    DSP in closed loop after the burst (both exports scaled over the loop envelope)."""
    root = tmp_path_factory.mktemp("hidden")
    system = digital_loop(loop, OPTIONS)
    w = np.zeros((1, STEPS, system.E.shape[1]))
    w[0, :BURST, system.inputs.index("excite_x")] = 1e-3
    result = {}
    for structure in ("direct", "coupled"):
        export = export_dsp(loop, "q15", OPTIONS, envelope="loop", structure=structure)
        folder = write_export(export, root / structure)
        runner = compile_export(folder, cache=root / "lib").runner(system)
        y, _, lost = runner.run(w)
        assert lost[0] == -1, structure
        pos = y[0, :, Y_NAMES.index("pos_x")]
        assert np.all(np.isfinite(pos))
        result[structure] = _amplitudes(pos, system.period_s)
    return result


def test_compiled_q15_direct_form_oscillates_at_the_hidden_mode(oscillations):
    """The compiled code agrees with the poles: after the burst, the direct-form Q15 DSP
    keeps a 455 Hz oscillation of pos_x that does not die out (the last window at least
    half the first, and above 1e-3 V), at least 100x the coupled form's, which stays at
    its roundoff floor (below 1e-5 V; measured ~6e-7 V against ~5e-3 V)."""
    direct, coupled = oscillations["direct"], oscillations["coupled"]
    assert direct.size == coupled.size == STEPS // WINDOW
    assert direct[-1] >= 0.5 * direct[0] and direct[-1] > 1e-3, direct
    assert np.all(coupled < 1e-5), coupled
    assert np.all(direct[1:] >= 100.0 * coupled[1:]), (direct, coupled)
