"""The four noise input points in the loop's one description, against independent routes:
the torquer's and amplifier's gains, the rotor's rate matrix N(s) (superposition with the
case rate), the excitation (the plain loop's pick-off), the compiled closed-form FRF, and
the digital (z-domain) loop against the continuous one at low frequency."""

import functools
import math

import numpy as np
import pytest
from support.noise_gyros import loop

from mesg.digital.frf import frequency_response_z
from mesg.digital.model import W_COLUMNS, W_NOISE, DigitalOptions
from mesg.loop import Loop, closed_loop_frf
from mesg.loop.description import describe, pair
from mesg.noise.inputs import (
    POINT_NAMES,
    digital_columns,
    noise_description,
    noise_system,
    point,
)

#: Outputs checked: the loop's own and the internal signals the points sit near.
SIGNALS = (pair("rate_out") + pair("drive") + pair("pos") + pair("pos_clean") + pair("torque")
           + pair("torque_clean") + pair("vc") + pair("vc_clean") + pair("dac")
           + pair("dac_clean"))
F = np.geomspace(0.05, 9000.0, 23)


LOOPS = {
    "table1 full": ("table1",),
    "table1 full seed D": ("table1", "full", "rigid-body", "seed"),
    "table1 full paper": ("table1", "full", "paper"),
    "table1 plain": ("table1", "plain"),
    "table1 stiffness": ("table1", "stiffness"),
    "anisotropic full": ("anisotropic",),
    "anisotropic inner seed D": ("anisotropic", "inner", "rigid-body", "seed"),
    "fast full": ("fast",),
}


def rel(measured: np.ndarray, expected: np.ndarray) -> float:
    """Largest error relative to the largest entry of its output row (elements that a
    decoupler cancels to ~1e-13 of their row are compared at the row's scale)."""
    scale = np.max(np.abs(expected), axis=2, keepdims=True)
    return float(np.max(np.abs(measured - expected) / scale))


def responses(lp: Loop, inputs, outputs=SIGNALS, f=F) -> dict[str, np.ndarray]:
    d = noise_description(lp)
    return {name: d.frequency_response(f, inputs=list(pair(name)), outputs=list(outputs))
            for name in inputs}


def rate_matrix(lp: Loop, f: np.ndarray) -> np.ndarray:
    """What the case rate does in the rotor, as a torque: N(s) (rigid body, seed Eq. 1) or
    -M(s)/s (the paper's block form theta = G T - Omega/s), shape (n_f, 2, 2)."""
    r = lp.plant.rotor
    s = 2j * np.pi * f
    je = np.array(r.Je)
    if lp.options.formulation.value == "rigid-body":
        return -np.array([[[je[0] * si, r.H], [-r.H, je[1] * si]] for si in s])
    c, lam = np.array(r.C), np.array(r.lam)
    m = np.array([[[je[0] * si**2 + c[0] * si, r.H * si + lam[0]],
                   [-(r.H * si + lam[1]), je[1] * si**2 + c[1] * si]] for si in s])
    return -m / s[:, None, None]


# ---------------------------------------------------------------------------------------
# The description


def test_points_and_inputs_of_the_description():
    lp = loop()
    d = noise_description(lp)
    assert d.inputs == describe(lp).inputs + tuple(
        n for p in POINT_NAMES for n in pair(f"{p}_noise"))
    assert d.outputs == describe(lp).outputs
    for name, signal in (("pickoff", "pos"), ("torque", "torque"), ("amplifier", "vc"),
                         ("dac", "dac")):
        p = point(name)
        assert p.signal == signal and p.input == f"{name}_noise"
        assert d.producer(f"{signal}_x").name == f"{name}_noise"
        assert f"{signal}_clean_x" in d.signals
    assert point("dac").domain.value == "dsp"
    assert all(point(n).domain.value == "analog" for n in ("pickoff", "torque", "amplifier"))
    with pytest.raises(ValueError, match="noise point 'adc'"):
        point("adc")
    partial = noise_description(lp, ("torque",))
    assert partial.inputs[-2:] == pair("torque_noise") and "pickoff_noise_x" not in partial.inputs


@pytest.mark.parametrize("name", ["table1 full", "table1 full paper", "anisotropic full"])
def test_inserting_the_points_leaves_the_loop_unchanged(name):
    lp = loop(*LOOPS[name])
    inputs = list(pair("rate") + pair("excite"))
    outputs = list(pair("rate_out") + pair("drive") + pair("pos"))
    plain = describe(lp).frequency_response(F, inputs=inputs, outputs=outputs)
    noisy = noise_description(lp).frequency_response(F, inputs=inputs, outputs=outputs)
    assert rel(noisy, plain) < 1e-12
    fast = closed_loop_frf(lp, F)
    idx_out = [fast.outputs.index(o) for o in outputs]
    idx_in = [fast.inputs.index(i) for i in inputs]
    assert rel(noisy, fast.data[:, idx_out][:, :, idx_in]) < 1e-9


# ---------------------------------------------------------------------------------------
# Continuous: each point against an independent route


@pytest.mark.parametrize("name", list(LOOPS))
def test_amplifier_is_minus_kv_times_torque_and_dac_is_ka_times_amplifier(name):
    lp = loop(*LOOPS[name])
    h = responses(lp, ("torque_noise", "amplifier_noise", "dac_noise"))
    e = lp.plant.electronics
    kv, ka = np.array(e.Kv), np.array(e.Ka)

    def rows(*skip):
        return [i for i, n in enumerate(SIGNALS) if n[:-2] not in skip]

    # torque = -Kv vc + Kn theta: a voltage e at vc is the torque -Kv e, per axis (on
    # every signal but the two between the points: vc itself and the clean torque)
    # (1e-10 on the loop's outputs; 1e-8 on the internal signals, a few volts beside
    # rate outputs of 1e8 V/(N m) in the same solve)
    outputs = rows("vc", "torque_clean", "torque", "dac", "dac_clean", "vc_clean")
    keep = rows("vc", "torque_clean")
    amp, via_torque = h["amplifier_noise"], h["torque_noise"] * -kv
    assert rel(amp[:, outputs], via_torque[:, outputs]) < 1e-10
    assert rel(amp[:, keep], via_torque[:, keep]) < 1e-8
    # vc = Ka dac (every signal but dac itself and the clean vc)
    keep = rows("dac", "vc_clean")
    dac, via_amp = h["dac_noise"], h["amplifier_noise"] * ka
    assert rel(dac[:, outputs], via_amp[:, outputs]) < 1e-10
    assert rel(dac[:, keep], via_amp[:, keep]) < 1e-8
    # each point's signal is its clean signal plus the noise: the difference is I
    for base, signal in (("torque_noise", "torque"), ("amplifier_noise", "vc"),
                         ("dac_noise", "dac")):
        at = [SIGNALS.index(n) for n in pair(signal)]
        clean = [SIGNALS.index(n) for n in pair(f"{signal}_clean")]
        step = h[base][:, at] - h[base][:, clean]
        assert np.allclose(step, np.eye(2), rtol=0, atol=1e-9), base


@pytest.mark.parametrize("name", [n for n in LOOPS if "plain" not in n])
def test_torque_point_times_rate_matrix_is_the_rate_response(name):
    """Superposition: the case rate acts on the loop only through the rotor, as the torque
    N(s) Omega (rigid body) or -M(s) Omega / s (paper form); the rate's own response from
    the compiled closed form (mesg.loop.closed_loop_frf) must be torque -> output times it."""
    lp = loop(*LOOPS[name])
    outputs = list(pair("pos") + pair("drive") + pair("rate_out"))
    h = responses(lp, ("torque_noise",), outputs)["torque_noise"]
    via_torque = h @ rate_matrix(lp, F)
    fast = closed_loop_frf(lp, F)
    rate = fast.data[:, [fast.outputs.index(o) for o in outputs]][:, :, [
        fast.inputs.index(i) for i in pair("rate")]]
    assert rel(via_torque, rate) < 1e-10, name
    general = describe(lp).frequency_response(F, inputs=list(pair("rate")), outputs=outputs)
    assert rel(via_torque, general) < 1e-10, name


def test_rate_matrix_differs_between_formulations():
    """The two rate matrices are distinguishable in these loops (the check above can fail):
    the paper form's -M/s is not N(s) where C and lambda matter (below ~5 Hz)."""
    rigid, paper = loop("table1"), loop("table1", "full", "paper")
    h = responses(paper, ("torque_noise",), pair("rate_out"))["torque_noise"]
    wrong = h @ rate_matrix(rigid, F)
    right = describe(paper).frequency_response(F, inputs=list(pair("rate")),
                                               outputs=list(pair("rate_out")))
    assert rel(wrong, right) > 1e-3


@pytest.mark.parametrize("name", ["table1 plain", "table1 full", "anisotropic full"])
def test_pickoff_point_against_the_excitation(name):
    """e = pos + n - phi_e: in the plain loop (no stiffness term reads pos) the pick-off
    noise is minus the excitation everywhere but at pos itself, where it adds once."""
    lp = loop(*LOOPS[name])
    h = responses(lp, ("pickoff_noise", "excite"))
    pick, excite = h["pickoff_noise"], h["excite"]
    pos = [SIGNALS.index(n) for n in pair("pos")]
    others = [i for i in range(len(SIGNALS)) if i not in pos]
    if "plain" in name:
        assert rel(pick[:, others], -excite[:, others]) < 1e-10
        assert rel(pick[:, pos], np.eye(2) - excite[:, pos]) < 1e-10
    else:
        # with stiffness compensation the measured pos also drives k Kc pos: not -excite
        assert rel(pick[:, others], -excite[:, others]) > 1e-2
    # pos = pos_clean + n always
    clean = [SIGNALS.index(n) for n in pair("pos_clean")]
    assert np.allclose(pick[:, pos] - pick[:, clean], np.eye(2), rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------------------
# Digital


@functools.cache
def digital(name: str):
    lp = loop(*LOOPS[name])
    system = noise_system(lp, DigitalOptions())
    return lp, system, system.linear()


def z_responses(name: str, f: np.ndarray, outputs) -> dict[str, np.ndarray]:
    lp, system, linear = digital(name)
    rows = [system.outputs.index(o) for o in outputs]
    out = {}
    for p in POINT_NAMES:
        cols = {f"{p}_{axis}": c for axis, c in zip("xy", digital_columns(system, p),
                                                     strict=True)}
        out[p] = frequency_response_z(linear, f, rows, cols)
    for base in ("rate", "excite"):
        out[base] = frequency_response_z(linear, f, rows,
                                         {n: W_COLUMNS[n] for n in pair(base)})
    return out


DIGITAL_OUT = pair("rate_out") + pair("drive") + pair("pos") + pair("dac")
FZ = np.geomspace(0.1, 9500.0, 17)


def test_digital_columns():
    _, system, _ = digital("table1 full")
    assert digital_columns(system, "pickoff") == ((W_NOISE[0],), (W_NOISE[1],))
    for p in ("torque", "amplifier"):   # analog: held first-order, at k and k + 1
        for axis, cols in zip("xy", digital_columns(system, p), strict=True):
            assert [system.inputs[c] for c in cols] == [f"{p}_noise_{axis}",
                                                       f"{p}_noise_next_{axis}"]
    for axis, cols in zip("xy", digital_columns(system, "dac"), strict=True):
        assert [system.inputs[c] for c in cols] == [f"dac_noise_{axis}"]   # DSP: at k
    with pytest.raises(ValueError, match="noise_v_per_rthz must be 0"):
        noise_system(loop(), DigitalOptions(noise_v_per_rthz=1e-7))


@pytest.mark.parametrize("name", ["table1 full", "table1 full paper", "table1 plain",
                                  "anisotropic full"])
def test_digital_amplifier_is_exactly_minus_kv_times_torque(name):
    """Both analog points, both held first-order, into the same torquer sum: exact."""
    h = z_responses(name, FZ, DIGITAL_OUT)
    kv = np.array(loop(*LOOPS[name]).plant.electronics.Kv)
    assert rel(h["amplifier"], h["torque"] * -kv) < 1e-10


def test_digital_plain_pickoff_is_exactly_minus_excite():
    """The ADC's noise input and the excitation both enter the DSP's error at sample k."""
    h = z_responses("table1 plain", FZ, DIGITAL_OUT)
    assert rel(h["pickoff"], -h["excite"]) < 1e-10
    full = z_responses("table1 full", FZ, DIGITAL_OUT)
    assert rel(full["pickoff"], -full["excite"]) > 1e-2


@pytest.mark.parametrize("name", ["table1 full", "anisotropic full"])
def test_digital_dac_point_is_the_amplifier_point_delayed(name):
    """Not exact digitally: the DAC's noise is a DSP sample held by the DAC (zero-order,
    after the compute delay d), the amplifier's an analog signal held first-order. At low
    frequency the ratio dac / (Ka amplifier) is the delay exp(-j w (d + 1/2) T) on every
    output; it departs by tens of percent near Nyquist."""
    lp = loop(*LOOPS[name])
    e = lp.plant.electronics
    outputs = pair("rate_out") + pair("drive") + pair("pos")   # not dac, which adds n
    h = z_responses(name, FZ, outputs)
    ratio = h["dac"] / (h["amplifier"] * np.array(e.Ka))
    period = 1.0 / e.sample_rate_hz
    delay = np.exp(-2j * np.pi * FZ * (e.compute_delay_samples + 0.5) * period)
    dominant = np.abs(h["dac"]) >= 1e-3 * np.max(np.abs(h["dac"]), axis=2, keepdims=True)
    low = FZ <= 20.0
    err = np.abs(ratio / delay[:, None, None] - 1.0)
    assert np.max(err[low][dominant[low]]) < 1e-3
    assert np.max(np.abs(ratio[low][dominant[low]] - 1.0)) < 2e-2
    # the phase lag grows like f: at 0.1 Hz it is (d + 1/2) 2 pi f T
    phase = -np.angle(ratio[0][dominant[0]])
    assert phase == pytest.approx(2 * np.pi * FZ[0] * (e.compute_delay_samples + 0.5)
                                  * period, rel=0.02)
    assert np.max(np.abs(ratio[FZ > 5000][dominant[FZ > 5000]] - 1.0)) > 0.1


LOW = np.geomspace(0.1, 10.0, 7)
CONTINUOUS_OUT = pair("rate_out") + pair("drive") + pair("pos_clean") + pair("dac")


def digital_vs_continuous(name: str, options: DigitalOptions, f=LOW) -> dict[str, np.ndarray]:
    """Per point, the error of the digital response over the continuous one relative to
    each output row's scale, shape (n_f, 8 rows)."""
    lp = loop(*LOOPS[name])
    system = noise_system(lp, options)
    linear = system.linear()
    rows = [system.outputs.index(o) for o in DIGITAL_OUT]
    continuous = noise_description(lp)
    out = {}
    for p in (*POINT_NAMES, "rate"):   # not the excitation: its decoupled residual is
        if p in POINT_NAMES:           # the DSP's imperfection itself (seed Eq. 12)
            cols = {f"{p}_{a}": c for a, c in zip("xy", digital_columns(system, p),
                                                   strict=True)}
        else:
            cols = {n: W_COLUMNS[n] for n in pair(p)}
        hz = frequency_response_z(linear, f, rows, cols)
        base = f"{p}_noise" if p in POINT_NAMES else p
        hc = continuous.frequency_response(f, inputs=list(pair(base)),
                                           outputs=list(CONTINUOUS_OUT))
        scale = np.max(np.abs(hc), axis=2, keepdims=True)
        out[p] = np.max(np.abs(hz - hc) / scale, axis=2)
    return out


@pytest.mark.parametrize("name", ["table1 full", "table1 full seed D", "table1 full paper",
                                  "table1 plain", "anisotropic full", "fast full"])
def test_digital_points_match_the_continuous_at_low_frequency(name):
    """0.1 to 10 Hz, each output row to 1 % of its scale.

    With the default DSP (Tustin prewarped at the design's crossover, 1.4 kHz on Table 1)
    the rate and drive outputs hold it from every point; the tilt (pos) and the DAC's
    response to the analog points do not quite (up to 2.9 %): prewarping scales the
    DSP's low frequencies by kappa = (w_p T/2) / tan(w_p T/2) = 0.984, and those
    responses are there proportional to s. With the prewarp at 1 Hz every row holds 1 %."""
    default = digital_vs_continuous(name, DigitalOptions())
    for p, err in default.items():
        assert np.max(err[:, :4]) < 1e-2, (name, p, np.max(err[:, :4]))   # rate_out, drive
        assert np.max(err) < 3.5e-2, (name, p, np.max(err))
    low = digital_vs_continuous(name, DigitalOptions(prewarp_hz=1.0))
    for p, err in low.items():
        assert np.max(err) < 1e-2, (name, p, np.max(err))


def test_tustin_prewarp_scales_the_low_frequency_tilt_response():
    """The 2.9 % above is the prewarp's kappa: the full loop's tilt under a torque is
    proportional to s at low frequency (D's integrator), and the DSP sees s kappa."""
    from mesg.digital.model import prewarp_frequency

    lp = loop()
    options = DigitalOptions()
    f = np.array([1e-3])
    system = noise_system(lp, options)
    cols = {f"t_{a}": c for a, c in zip("xy", digital_columns(system, "torque"), strict=True)}
    hz = frequency_response_z(system.linear(), f, [system.outputs.index("pos_x")], cols)
    hc = noise_description(lp).frequency_response(f, inputs=list(pair("torque_noise")),
                                                  outputs=["pos_clean_x"])
    half = math.pi * prewarp_frequency(lp, options) / lp.plant.electronics.sample_rate_hz
    kappa = half / math.tan(half)
    assert abs(hz[0, 0, 1] / hc[0, 0, 1]) == pytest.approx(kappa, abs=2e-3)
    assert kappa < 0.99


def test_digital_and_continuous_differ_at_high_frequency():
    """The low-frequency agreement above is not automatic: near Nyquist the sampled loop
    is another system."""
    f = np.array([5000.0, 9000.0])
    hz = z_responses("table1 full", f, pair("rate_out"))
    hc = noise_description(loop()).frequency_response(f, inputs=list(pair("torque_noise")),
                                                      outputs=list(pair("rate_out")))
    assert rel(hz["torque"], hc) > 0.1


def test_scale_of_the_torque_point_is_one_over_h():
    """At low frequency the full loop rebalances a torque on one axis as a rate: rate_out
    from torque is the scale factor over H (rate = T / H), both domains."""
    lp = loop()
    frf = closed_loop_frf(lp, [1.0])
    sf = abs(frf.data[0, frf.outputs.index("rate_out_x"), frf.inputs.index("rate_y")])
    h = responses(lp, ("torque_noise",), pair("rate_out"), np.array([1.0]))["torque_noise"]
    assert abs(h[0, 0, 0]) == pytest.approx(sf / lp.plant.rotor.H, rel=1e-3)
    hz = z_responses("table1 full", np.array([1.0]), pair("rate_out"))["torque"]
    assert abs(hz[0, 0, 0]) == pytest.approx(sf / lp.plant.rotor.H, rel=2e-3)
    assert math.isclose(sf, lp.plant.rotor.H / lp.plant.electronics.Kv[0], rel_tol=1e-3)
