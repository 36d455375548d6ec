"""The digital rebalance loop as built: a 20 kHz DSP around an analog plant.

At each sample instant t_k the DSP

1. reads the ADC: m = Q(Ks theta(t_k) + n_k) (optional quantiser Q, white pick-off
   noise n),
2. runs the difference equations of Gc, D and O (discretised, :mod:`.discretize`):
   e = m - phi_e, u = Gc e, ud = D u, drive = Ka ud, rate_out = O drive,
3. adds the stiffness compensation computed from the measured position,
   c = ud + k Kc m, and writes c to the DAC, which saturates at +-dac_limit:
   v = sat(c),

and the DAC's new value reaches the amplifier (Vc = Ka v) ``compute_delay_samples``
after t_k (an integer part is a delay line of whole samples). The analog plant is
sampled exactly (:func:`.discretize.sample_plant`).

This is a Lur'e system — a linear discrete loop with static nonlinearities at the ADC
and the DAC — and :class:`LureSystem` holds it in exactly the form the compiled engine
(:mod:`mesg.digital.engine`) runs::

    m = Q(Cq x + Dq w)                    ADC
    c = Cs x + Ds w + Fs m                DAC command
    v = sat(c)                            DAC
    y = Cy x + Dy w + Fy m + Gy v         recorded outputs
    x[k+1] = A x + E w + Bq m + Bs v

with w[k] = (rate_x[k], rate_y[k], rate_x[k+1], rate_y[k+1], excite_x[k],
excite_y[k], noise_x[k], noise_y[k]). With Q and sat the identity it is linear, and
:meth:`LureSystem.linear` gives the closed loop whose z-domain frequency response
(:mod:`mesg.digital.frf`) and eigenvalues are the digital FRF and poles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.blocks.decouplers import (
    inner_elements,
    inner_statespace,
    outer_elements,
    outer_statespace,
)
from mesg.blocks.rotor import rotor_statespace
from mesg.digital.discretize import (
    Method,
    SampledPlant,
    Zpk,
    discretize_block,
    matched_siso,
    realize_siso,
    sample_plant,
)
from mesg.errors import ConfigurationError
from mesg.loop.config import OUTPUTS, Loop
from mesg.lti import StateSpaceBlock, connect

W_NAMES = ("rate_x", "rate_y", "rate_next_x", "rate_next_y", "excite_x", "excite_y",
           "noise_x", "noise_y")
Y_NAMES = OUTPUTS + ("dac_x", "dac_y")
# Where each loop input sits in w, at sample offsets 0, 1, ... (a rate enters at k and k + 1).
W_COLUMNS = {"rate_x": (0, 2), "rate_y": (1, 3), "excite_x": (4,), "excite_y": (5,)}
W_NOISE = (6, 7)


def _pair(name: str) -> tuple[str, str]:
    return f"{name}_x", f"{name}_y"


@dataclass(frozen=True)
class DigitalOptions:
    """How the DSP is implemented.

    Attributes
    ----------
    method : Method
        Discretisation of Gc, D and O.
    prewarp_hz : float or None
        Tustin prewarping / matched gain frequency; None = the design's crossover.
    adc_bits : int or None
        ADC resolution; None = no quantisation.
    adc_range_v : float
        ADC full scale, +-range, V.
    noise_v_per_rthz : float
        White pick-off noise density at the ADC input, V/sqrt(Hz) (one-sided, over the
        Nyquist band: per-sample sigma = density sqrt(fs/2)).
    """

    method: Method = Method.TUSTIN
    prewarp_hz: float | None = None
    adc_bits: int | None = None
    adc_range_v: float = 10.0
    noise_v_per_rthz: float = 0.0

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "method", Method(self.method))
        except ValueError:
            raise ConfigurationError(f"method = {self.method!r}: expected one of "
                                     f"{', '.join(m.value for m in Method)}") from None
        if self.adc_bits is not None and not (isinstance(self.adc_bits, int)
                                              and 2 <= self.adc_bits <= 32):
            raise ConfigurationError(f"adc_bits = {self.adc_bits!r}: expected an integer "
                                     "2 to 32, or none")
        for name in ("adc_range_v",):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} = {value!r}: expected a finite value > 0")
        if not (math.isfinite(self.noise_v_per_rthz) and self.noise_v_per_rthz >= 0):
            raise ConfigurationError(f"noise_v_per_rthz = {self.noise_v_per_rthz!r}: expected "
                                     "a finite density >= 0")
        if self.prewarp_hz is not None and not (math.isfinite(self.prewarp_hz)
                                                and self.prewarp_hz > 0):
            raise ConfigurationError(f"prewarp_hz = {self.prewarp_hz!r}: expected > 0 Hz")

    @property
    def adc_step_v(self) -> float:
        """Quantisation step, V (0 without quantisation)."""
        if self.adc_bits is None:
            return 0.0
        return 2.0 * self.adc_range_v / 2**self.adc_bits


@dataclass(frozen=True)
class LinearDiscrete:
    """x[k+1] = A x + B w, y = C x + D w (w and y as in :class:`LureSystem`)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    states: tuple[str, ...]
    period_s: float


@dataclass(frozen=True)
class LureSystem:
    """The digital loop in Lur'e form (see the module docstring)."""

    A: np.ndarray
    E: np.ndarray
    Bq: np.ndarray
    Bs: np.ndarray
    Cq: np.ndarray
    Dq: np.ndarray
    Cs: np.ndarray
    Ds: np.ndarray
    Fs: np.ndarray
    Cy: np.ndarray
    Dy: np.ndarray
    Fy: np.ndarray
    Gy: np.ndarray
    states: tuple[str, ...]
    period_s: float
    dac_limit: float
    adc_step: float
    adc_limit: float
    noise_sigma: float

    def linear(self) -> LinearDiscrete:
        """The loop with an ideal ADC and an unsaturated DAC."""
        to_v_x = self.Cs + self.Fs @ self.Cq
        to_v_w = self.Ds + self.Fs @ self.Dq
        A = self.A + self.Bq @ self.Cq + self.Bs @ to_v_x
        B = self.E + self.Bq @ self.Dq + self.Bs @ to_v_w
        C = self.Cy + self.Fy @ self.Cq + self.Gy @ to_v_x
        D = self.Dy + self.Fy @ self.Dq + self.Gy @ to_v_w
        return LinearDiscrete(A, B, C, D, self.states, self.period_s)


def _gain(matrix, inputs, outputs) -> StateSpaceBlock:
    return StateSpaceBlock.gain(matrix, inputs, outputs)


def _siso_matrix(elements: dict[tuple[int, int], Zpk], inputs: tuple[str, str],
                 outputs: tuple[str, str], name: str) -> StateSpaceBlock:
    """A 2x2 block of discrete SISO elements, each realised on its own and summed."""
    blocks, sums = [], {0: [], 1: []}
    for (row, col), h in elements.items():
        A, B, C, D = realize_siso(h)
        tag = f"{name}.e{row}{col}"
        blocks.append(StateSpaceBlock(A, B, C, D, (inputs[col],), (tag,),
                                      tuple(f"{tag}.{i}" for i in range(A.shape[0]))))
        sums[row].append(tag)
    for row in (0, 1):
        blocks.append(_gain(np.ones((1, len(sums[row]))), tuple(sums[row]), (outputs[row],)))
    return connect(blocks, inputs, outputs)


def _matched_blocks(loop: Loop, period_s: float, match_hz: float):
    """Gc, D and O discretised element by element with the matched pole-zero map."""
    nominal, opts = loop.nominal, loop.options
    c = loop.design.controller
    gc = matched_siso(Zpk(c.gain, c.zeros, c.poles), period_s, match_hz)
    controller = _siso_matrix({(0, 0): gc, (1, 1): gc}, _pair("err"), _pair("u"), "controller")
    inner = None
    if opts.configuration.has_inner:
        inner = _siso_matrix({key: matched_siso(h, period_s, match_hz)
                              for key, h in inner_elements(nominal, opts.inner).items()},
                             _pair("u"), _pair("ud"), "inner")
    outer = None
    if opts.configuration.has_outer:
        elements = outer_elements(nominal, opts.outer, opts.outer_damping)
        outer = _siso_matrix({key: matched_siso(h, period_s, match_hz)
                              for key, h in elements.items()},
                             _pair("drive"), _pair("rate_out"), "outer")
    return controller, inner, outer


def _prewarp_hz(loop: Loop, options: DigitalOptions) -> float:
    """The Tustin prewarp / matched gain frequency: the option, else the design's
    crossover; either must lie below the Nyquist frequency."""
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if options.prewarp_hz is not None:
        if options.prewarp_hz >= nyquist:
            raise ConfigurationError(f"prewarp_hz = {options.prewarp_hz:g}: must lie below the "
                                     f"Nyquist frequency {nyquist:g} Hz")
        return options.prewarp_hz
    crossover = loop.design.crossover_hz
    if not (math.isfinite(crossover) and 0 < crossover < nyquist):
        raise ConfigurationError(
            f"prewarp_hz: the design's crossover ({crossover:g} Hz) is not below the Nyquist "
            f"frequency {nyquist:g} Hz, so it cannot serve as the prewarp frequency; give "
            "prewarp_hz explicitly")
    return crossover


def _dsp(loop: Loop, options: DigitalOptions, broken: bool) -> StateSpaceBlock:
    """The DSP's difference equations: inputs adc_x/y, excite_x/y (and u_x/y when the
    loop is broken at the controller output); outputs the DAC command cmd_x/y, drive,
    rate_out (and u_loop_x/y)."""
    opts = loop.options
    T = loop.plant.electronics.sample_period_s
    prewarp = _prewarp_hz(loop, options)
    u_out = "u_loop" if broken else "u"
    if options.method is Method.MATCHED:
        controller, inner, outer = _matched_blocks(loop, T, prewarp)
        controller = StateSpaceBlock(controller.A, controller.B, controller.C, controller.D,
                                     controller.inputs, _pair(u_out), controller.states)
    else:
        def disc(block):
            return discretize_block(block, T, options.method, prewarp)
        base = loop.design.controller.statespace()
        controller = disc(StateSpaceBlock(base.A, base.B, base.C, base.D, base.inputs,
                                          _pair(u_out), base.states))
        inner = disc(inner_statespace(loop.nominal, opts.inner)) \
            if opts.configuration.has_inner else None
        outer = disc(outer_statespace(loop.nominal, opts.outer, opts.outer_damping)) \
            if opts.configuration.has_outer else None
    ka = np.diag(loop.plant.electronics.Ka)
    blocks = [
        _gain(np.hstack([np.eye(2), -np.eye(2)]), _pair("adc") + _pair("excite"), _pair("err")),
        controller,
        inner if inner is not None else _gain(np.eye(2), _pair("u"), _pair("ud")),
        _gain(ka, _pair("ud"), _pair("drive")),
        _gain(np.diag(loop.stiffness_gain), _pair("adc"), _pair("stiff")),
        _gain(np.hstack([np.eye(2), np.eye(2)]), _pair("ud") + _pair("stiff"), _pair("cmd")),
        outer if outer is not None else _gain(np.eye(2), _pair("drive"), _pair("rate_out")),
    ]
    inputs = _pair("adc") + _pair("excite") + (_pair("u") if broken else ())
    outputs = _pair("cmd") + _pair("drive") + _pair("rate_out") + \
        (_pair("u_loop") if broken else ())
    return connect(blocks, inputs, outputs)


def _sampled_plant(loop: Loop) -> SampledPlant:
    """Rotor + torquer + amplifier, DAC voltage and case rate in, sampled exactly."""
    plant, opts = loop.plant, loop.options
    e = plant.electronics
    rotor = rotor_statespace(plant, opts.formulation)
    B_T, B_rate = rotor.B[:, :2], rotor.B[:, 2:]
    A = rotor.A + B_T @ np.diag(e.Kn) @ rotor.C  # T = -Kv Ka v + Kn theta
    B_drive = -B_T @ np.diag(np.array(e.Kv) * np.array(e.Ka))
    T = e.sample_period_s
    fraction = e.compute_delay_samples % 1.0
    return sample_plant(A, B_drive, B_rate, rotor.C, rotor.states, T, fraction * T)


def _assemble(loop: Loop, options: DigitalOptions, broken: bool) -> LureSystem:
    plant, dsp = _sampled_plant(loop), _dsp(loop, options, broken)
    e = loop.plant.electronics
    whole = int(math.floor(e.compute_delay_samples))
    n_p, n_d, n_c = plant.Phi.shape[0], dsp.A.shape[0], 2 * (whole + 1)
    n = n_p + n_d + n_c
    ip, id_ = slice(0, n_p), slice(n_p, n_p + n_d)
    n_extra = 2 if broken else 0
    A = np.zeros((n, n))
    E = np.zeros((n, len(W_NAMES) + n_extra))
    Bq, Bs = np.zeros((n, 2)), np.zeros((n, 2))
    # Delay line: chain[0] = v[k-1], chain[j] = v[k-1-j]. The period after t_k sees
    # v[k - whole - 1] until the fractional delay, then v[k - whole].
    A[ip, ip] = plant.Phi
    chain = [slice(n_p + n_d + 2 * j, n_p + n_d + 2 * j + 2) for j in range(whole + 1)]
    if whole == 0:
        Bs[ip] = plant.G_new
    else:
        A[ip, chain[whole - 1]] = plant.G_new
    A[ip, chain[whole]] = plant.G_old
    Bs[chain[0]] = np.eye(2)
    for j in range(1, whole + 1):
        A[chain[j], chain[j - 1]] = np.eye(2)
    E[ip, 0:2] = plant.G_rate0 - plant.G_rate1
    E[ip, 2:4] = plant.G_rate1
    # DSP: inputs adc (2), excite (2), [u (2)]
    A[id_, id_] = dsp.A
    Bq[id_] = dsp.B[:, 0:2]
    E[id_, 4:6] = dsp.B[:, 2:4]
    if broken:
        E[id_, 8:10] = dsp.B[:, 4:6]
    ks = np.diag(loop.plant.electronics.Ks)
    Cq = np.zeros((2, n))
    Cq[:, ip] = ks @ plant.C
    Dq = np.zeros((2, len(W_NAMES) + n_extra))
    Dq[:, 6:8] = np.eye(2)
    rows = {name: i for i, name in enumerate(dsp.outputs)}

    def dsp_rows(name):
        return [rows[f"{name}_x"], rows[f"{name}_y"]]

    def dsp_map(name):
        r = dsp_rows(name)
        C = np.zeros((2, n))
        C[:, id_] = dsp.C[r]
        D = np.zeros((2, len(W_NAMES) + n_extra))
        D[:, 4:6] = dsp.D[r][:, 2:4]
        if broken:
            D[:, 8:10] = dsp.D[r][:, 4:6]
        return C, D, dsp.D[r][:, 0:2]

    Cs, Ds, Fs = dsp_map("cmd")
    y_names = Y_NAMES + (_pair("u_loop") if broken else ())
    Cy = np.zeros((len(y_names), n))
    Dy = np.zeros((len(y_names), len(W_NAMES) + n_extra))
    Fy = np.zeros((len(y_names), 2))
    Gy = np.zeros((len(y_names), 2))
    Cy[0:2, ip] = ks @ plant.C
    for index, name in ((2, "drive"), (4, "rate_out")) + (((8, "u_loop"),) if broken else ()):
        C, D, F = dsp_map(name)
        Cy[index:index + 2], Dy[index:index + 2], Fy[index:index + 2] = C, D, F
    Gy[6:8] = np.eye(2)
    states = plant.states + dsp.states + tuple(f"dac.delay{j}_{a}" for j in range(whole + 1)
                                               for a in "xy")
    noise_sigma = options.noise_v_per_rthz * math.sqrt(e.sample_rate_hz / 2.0)
    return LureSystem(A, E, Bq, Bs, Cq, Dq, Cs, Ds, Fs, Cy, Dy, Fy, Gy, states,
                      e.sample_period_s, e.dac_limit_v, options.adc_step_v,
                      options.adc_range_v, noise_sigma)


def digital_loop(loop: Loop, options: DigitalOptions | None = None) -> LureSystem:
    """The digital implementation of ``loop`` in Lur'e form.

    Parameters
    ----------
    loop : Loop
    options : DigitalOptions, optional

    Returns
    -------
    LureSystem
        Inputs :data:`W_NAMES`, recorded outputs :data:`Y_NAMES`.
    """
    return _assemble(loop, options or DigitalOptions(), broken=False)


def digital_return_ratio_system(loop: Loop, options: DigitalOptions | None = None
                                ) -> LinearDiscrete:
    """The digital loop broken at the controller output: inputs W_NAMES + u_x/u_y,
    outputs Y_NAMES + u_loop_x/y (linear: ideal ADC, unsaturated DAC)."""
    return _assemble(loop, options or DigitalOptions(), broken=True).linear()
