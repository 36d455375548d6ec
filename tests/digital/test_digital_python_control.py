"""The digital loop's closed-loop poles agree with the same loop built independently in
python-control.

The independent model is assembled here from python-control primitives only:

* the analog plant (rotor + torquer with its negative stiffness + amplifier) in
  relative coordinates [theta, dtheta] (paper formulation: plus the case-angle
  integrators psi), sampled with ``control.c2d(..., 'zoh')``; with a computation
  delay tau the period is split into two ZOH samplings, c2d(P, tau) and
  c2d(P, T - tau), and the previous DAC value becomes a state;
* Gc, D and O discretised with ``control.sample_system(..., method='bilinear',
  prewarp_frequency=w0)`` (python-control 0.10.2 supports prewarping for
  bilinear/tustin: it samples with T' = 2 tan(w0 T/2)/w0), Gc and D from transfer
  functions, O from its own realisation O = b J M^-1 (isotropic set);
* everything connected by named signals with ``control.interconnect`` in discrete time.

mesg's eigenvalues come from ``digital_loop(loop, DigitalOptions()).linear().A``.
"""

from __future__ import annotations

import math
import warnings

import control
import numpy as np
import pytest
from scipy.linalg import matrix_balance
from scipy.optimize import linear_sum_assignment
from support.crossings import assert_crossings_on

from mesg.digital import DigitalOptions, digital_frf, digital_loop
from mesg.loop import Loop, LoopOptions
from mesg.params import params_from_mapping

CONFIGURATIONS = ("plain", "stiffness", "inner", "full")
INNER = ("seed", "damped")
FORMULATIONS = ("rigid-body", "paper")
OUT = ["pos_x", "pos_y", "drive_x", "drive_y", "rate_out_x", "rate_out_y"]


def _plant_continuous(p, formulation):
    r, e = p.rotor, p.electronics
    Ji = np.diag(1 / np.array(r.Je))
    Z, I2 = np.zeros((2, 2)), np.eye(2)
    Hm = np.array([[0, r.H], [-r.H, 0]])
    Lam = np.array([[0, r.lam[0]], [-r.lam[1], 0]])
    Cd, Kn, Ks = np.diag(r.C), np.diag(e.Kn), np.diag(e.Ks)
    KvKa = np.diag(np.array(e.Kv) * np.array(e.Ka))
    # Je theta'' + (C + Hm) theta' + Lam theta = T = -Kv Ka v + Kn theta  (no case rate)
    if formulation == "rigid-body":
        A = np.block([[Z, I2], [-Ji @ (Lam - Kn), -Ji @ (Cd + Hm)]])
        B = np.vstack([Z, -Ji @ KvKa])
        C = np.hstack([Ks, Z])
    else:
        # theta = theta_G - psi, psi' = Omega; the torquer's Kn acts on theta
        A = np.block([[Z, I2, Z], [-Ji @ (Lam - Kn), -Ji @ (Cd + Hm), -Ji @ Kn], [Z, Z, Z]])
        B = np.vstack([Z, -Ji @ KvKa, Z])
        C = np.hstack([Ks, Z, -Ks])
    return control.ss(A, B, C, np.zeros((2, 2)))


def _plant_discrete(p, formulation):
    e = p.electronics
    T = e.sample_period_s
    tau = e.compute_delay_samples * T
    Pc = _plant_continuous(p, formulation)
    names = {"inputs": ["v_x", "v_y"], "outputs": ["pos_x", "pos_y"], "name": "plant"}
    if tau == 0:
        Pd = control.c2d(Pc, T, "zoh")
        return control.ss(Pd.A, Pd.B, Pd.C, Pd.D, T, **names)
    # v[k-1] until t_k + tau, then v[k]: x[k+1] = P2.A P1.A x + P2.A P1.B v[k-1] + P2.B v[k]
    P1, P2 = control.c2d(Pc, tau, "zoh"), control.c2d(Pc, T - tau, "zoh")
    n = Pc.nstates
    A = np.block([[P2.A @ P1.A, P2.A @ P1.B], [np.zeros((2, n)), np.zeros((2, 2))]])
    B = np.vstack([P2.B, np.eye(2)])
    C = np.hstack([Pc.C, np.zeros((2, 2))])
    return control.ss(A, B, C, np.zeros((2, 2)), T, **names)


def _tustin(sys_c, T, w0, inputs, outputs, name):
    sd = control.sample_system(sys_c, T, method="bilinear", prewarp_frequency=w0)
    return control.ss(sd.A, sd.B, sd.C, sd.D, T, inputs=inputs, outputs=outputs, name=name)


def _gain(M, inputs, outputs, T, name):
    M = np.atleast_2d(np.asarray(M, dtype=float))
    return control.ss(np.zeros((0, 0)), np.zeros((0, M.shape[1])), np.zeros((M.shape[0], 0)),
                      M, T, inputs=inputs, outputs=outputs, name=name)


def python_control_loop(loop: Loop, broken_at_dac: bool = False):
    """The digital loop (tustin DSP) as a python-control discrete interconnection:
    inputs excite_x/y, outputs OUT; or, broken at the DAC, inputs v_x/y (what the DAC
    holds) and outputs c_x/y (what the DSP commands)."""
    command = ["c_x", "c_y"] if broken_at_dac else ["v_x", "v_y"]
    p, q, opts = loop.plant, loop.nominal, loop.options
    T = p.electronics.sample_period_s
    w0 = 2 * math.pi * loop.design.crossover_hz
    c = loop.design.controller
    gc = control.ss(control.tf(np.real(c.num), np.real(c.den)))
    systems = [_plant_discrete(p, opts.formulation),
               control.summing_junction(["pos_x", "-excite_x"], "err_x", dt=T, name="sx"),
               control.summing_junction(["pos_y", "-excite_y"], "err_y", dt=T, name="sy"),
               _tustin(gc, T, w0, ["err_x"], ["u_x"], "Gx"),
               _tustin(gc, T, w0, ["err_y"], ["u_y"], "Gy")]
    r, en = q.rotor, q.electronics
    px, py = en.Kv[0] * en.Ka[0], en.Kv[1] * en.Ka[1]
    if opts.configuration.has_inner:
        # D12 = (py/px) (H s + lam_x)/(s (Je_y s + C_y)), normalised by Je; D21 likewise
        d12 = control.ss(control.tf([py / px * r.H / r.Je[1], py / px * r.lam[0] / r.Je[1]],
                                    [1, r.C[1] / r.Je[1], 0]))
        d21 = control.ss(control.tf([-px / py * r.H / r.Je[0], -px / py * r.lam[1] / r.Je[0]],
                                    [1, r.C[0] / r.Je[0], 0]))
        systems += [_tustin(d12, T, w0, ["u_y"], ["d12"], "D12"),
                    _tustin(d21, T, w0, ["u_x"], ["d21"], "D21")]
        extra = {"x": [], "y": []}
        if opts.inner.value == "damped":
            # Diagonal 1 + c_d s/((s + w_h)(Je s + C)), c_d = ratio H, w_h = corner H/Je.
            c_d = q.controller.inner_damping_ratio * r.H
            w_h = q.controller.inner_damping_corner * r.H / math.sqrt(r.Je[0] * r.Je[1])
            for i, axis in enumerate("xy"):
                dd = control.ss(control.tf([c_d / r.Je[i], 0.0],
                                           np.polymul([1.0, w_h], [1.0, r.C[i] / r.Je[i]])))
                systems.append(_tustin(dd, T, w0, [f"u_{axis}"], [f"dd_{axis}"], f"DD{axis}"))
                extra[axis] = [f"dd_{axis}"]
        systems += [control.summing_junction(["u_x", "d12", *extra["x"]], "ud_x", dt=T,
                                             name="sdx"),
                    control.summing_junction(["u_y", "d21", *extra["y"]], "ud_y", dt=T,
                                             name="sdy")]
    else:
        systems.append(_gain(np.eye(2), ["u_x", "u_y"], ["ud_x", "ud_y"], T, "noD"))
    kc = loop.stiffness_gain
    systems += [_gain([[1.0, kc[0]]], ["ud_x", "pos_x"], [command[0]], T, "cmdx"),
                _gain([[1.0, kc[1]]], ["ud_y", "pos_y"], [command[1]], T, "cmdy"),
                _gain(np.diag(p.electronics.Ka), ["ud_x", "ud_y"], ["drive_x", "drive_y"], T,
                      "Ka")]
    if opts.configuration.has_outer:
        # O = [[b^2, ab], [-ab, b^2]]/(a^2 + b^2) = b J M^-1 with J = [[0, 1], [-1, 0]]:
        # x = M^-1 u (Je x'' + (C + H J) x' + lam J x = u), y = J (H x' + lam x)
        assert r.Je[0] == r.Je[1] and r.C[0] == r.C[1] and px == py, "isotropic set only"
        J = np.array([[0.0, 1.0], [-1.0, 0.0]])
        Z, I2 = np.zeros((2, 2)), np.eye(2)
        je, cc, lam = r.Je[0], r.C[0], r.lam[0]
        A = np.block([[Z, I2], [-lam * J / je, -(cc * I2 + r.H * J) / je]])
        B = np.vstack([Z, I2 / je])
        C = J @ np.hstack([lam * I2, r.H * I2])
        systems.append(_tustin(control.ss(A, B, C, np.zeros((2, 2))), T, w0,
                               ["drive_x", "drive_y"], ["rate_out_x", "rate_out_y"], "O"))
    else:
        systems.append(_gain(np.eye(2), ["drive_x", "drive_y"], ["rate_out_x", "rate_out_y"],
                             T, "noO"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # python-control's notes on unused signals
        if broken_at_dac:
            return control.interconnect(systems, inplist=["v_x", "v_y"], outlist=command,
                                        dt=T)
        return control.interconnect(systems, inplist=["excite_x", "excite_y"], outlist=OUT,
                                    dt=T)


def _match(mesg_z: np.ndarray, reference_z: np.ndarray) -> float:
    """Largest relative distance |z_mesg - z_ref|/|z_ref| over the best one-to-one
    pairing."""
    assert mesg_z.size == reference_z.size
    cost = np.abs(mesg_z[:, None] - reference_z[None, :]) / np.abs(reference_z[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


@pytest.fixture(scope="module")
def loops():
    """Loops on Table 1 with delay 0 and with the default 0.25 sample (one design each),
    with the seed's D and with the damped one (the default)."""
    out = {}
    for delay in (0.0, 0.25):
        p = params_from_mapping({"electronics": {"compute_delay_samples": delay}})
        base = Loop.build(p)
        for cfg in CONFIGURATIONS:
            for form in FORMULATIONS:
                for inner in INNER:
                    out[delay, cfg, form, inner] = Loop.build(
                        p, LoopOptions(cfg, form, inner=inner), design=base.design)
    return out


@pytest.mark.parametrize("inner", INNER)
@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("configuration", CONFIGURATIONS)
def test_poles_agree_with_python_control_without_delay(loops, configuration, formulation,
                                                       inner):
    loop = loops[0.0, configuration, formulation, inner]
    reference = control.poles(python_control_loop(loop))
    z = np.linalg.eigvals(digital_loop(loop, DigitalOptions()).linear().A)
    # mesg keeps the last DAC value as two states even with no delay; they feed nothing
    # (z = 0) and the independent model has no such states.
    order = np.argsort(np.abs(z))
    assert np.all(np.abs(z[order[:2]]) < 1e-12)
    assert np.abs(z[order[2]]) > 0.1
    assert _match(z[order[2:]], reference) < 1e-8
    if formulation == "paper":   # the case-angle integrators, z = 1 in both
        assert np.sum(np.abs(z - 1.0) < 1e-12) == 2
        assert np.sum(np.abs(reference - 1.0) < 1e-12) == 2


@pytest.mark.parametrize("inner", INNER)
@pytest.mark.parametrize("formulation", FORMULATIONS)
@pytest.mark.parametrize("configuration", CONFIGURATIONS)
def test_poles_agree_with_python_control_with_the_default_delay(loops, configuration,
                                                                formulation, inner):
    """Default 0.25 sample of computation delay: the independent model splits the period
    into two zero-order-hold samplings and carries the previous DAC value."""
    loop = loops[0.25, configuration, formulation, inner]
    reference = control.poles(python_control_loop(loop))
    z = np.linalg.eigvals(digital_loop(loop, DigitalOptions()).linear().A)
    assert _match(z, reference) < 1e-8
    # the delay matters: the delay-free loop's poles are elsewhere
    z0 = np.linalg.eigvals(digital_loop(loops[0.0, configuration, formulation, inner]
                                        ).linear().A)
    assert np.max(np.abs(np.sort(np.abs(z)) - np.sort(np.abs(z0)))) > 1e-3


@pytest.mark.parametrize("inner", INNER)
@pytest.mark.parametrize("configuration", ["stiffness", "full"])
@pytest.mark.parametrize("delay", [0.0, 0.25])
def test_excitation_response_agrees_with_python_control(loops, configuration, delay, inner):
    """The same independent model gives the digital FRF from the excitation inputs."""
    loop = loops[delay, configuration, "rigid-body", inner]
    sys = python_control_loop(loop)
    f = np.array([1.0, 10.0, 100.0, 400.0, 1000.0, 5000.0])
    z = np.exp(2j * np.pi * f * sys.dt)
    A, (scale, _) = matrix_balance(sys.A, permute=False, separate=True)
    B, C = sys.B / scale[:, None], sys.C * scale[None, :]
    ref = np.array([C @ np.linalg.solve(zz * np.eye(A.shape[0]) - A, B) + sys.D for zz in z])
    frf = digital_frf(loop, f).select(["excite_x", "excite_y"], OUT).data
    big = np.abs(ref) > 1e-6 * np.max(np.abs(ref))   # skip entries at the rounding floor
    assert np.max(np.abs(frf - ref)[big] / np.abs(ref[big])) < 1e-7


@pytest.mark.parametrize("inner", INNER)
def test_dac_break_point_margins_agree_with_python_control(loops, inner):
    """Margins at the torquer command (the DAC) in the DSP, against this module's
    independent python-control model broken at the same point (x axis, y loop closed).

    python-control's own ``stability_margins`` is no reference here: on this 20-state
    discrete loop it reports crossings near 3.2 kHz where |L| is far from 1 (its
    polynomial route loses the digits). So every crossing mesg reports is checked on the
    independent model's frequency response -- |L| = 1 with the reported phase margin at
    a gain crossing, L real negative with the reported gain margin at a phase crossing --
    and a dense grid of that response (100k points) must show no crossing mesg missed.
    """
    from mesg.margins import break_point_margins, gain_margins

    loop = loops[0.25, "inner", "rigid-body", inner]
    ours = break_point_margins(loop, "dac", "digital").axes[0]
    broken = python_control_loop(loop, broken_at_dac=True)
    A, B, C, D = broken.A, broken.B, broken.C, broken.D
    assert np.all(D == 0)  # the DAC value acts from the next sample on
    lx = control.ss(A + B[:, [1]] @ C[[1], :], B[:, [0]], -C[[0], :], [[0.0]], broken.dt)

    def theirs(f_hz):
        return np.atleast_1d(control.frequency_response(
            lx, 2 * np.pi * np.atleast_1d(f_hz)).complex).ravel()

    nyquist = 0.5 / broken.dt
    assert_crossings_on(ours, theirs, np.geomspace(0.05, nyquist * (1 - 1e-6), 100_000))
    down, up = gain_margins(ours)
    if inner == "seed":  # the measurement: under 2 dB of gain decrease near 420 Hz
        assert down < 2.0
    else:
        assert down > 6.0 and up > 6.0
