"""The digital rebalance loop as built: a 20 kHz DSP around an analog plant.

At each sample instant t_k the DSP

1. reads the ADC: m = Q(pos(t_k) + n_k), pos = Ks theta or the anti-alias filter's
   output (optional quantiser Q, white pick-off noise n),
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
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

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
from mesg.loop.description import (
    Block,
    Domain,
    LoopDescription,
    Partition,
    describe,
    pair,
)
from mesg.lti import StateSpaceBlock, connect
from mesg.memo import Memory

W_NAMES = ("rate_x", "rate_y", "rate_next_x", "rate_next_y", "excite_x", "excite_y",
           "noise_x", "noise_y")
Y_NAMES = OUTPUTS + ("dac_x", "dac_y")
# Where each loop input sits in w, at sample offsets 0, 1, ... (a rate enters at k and k + 1).
W_COLUMNS = {"rate_x": (0, 2), "rate_y": (1, 3), "excite_x": (4,), "excite_y": (5,)}
W_NOISE = (6, 7)
W_NOISE_NAMES = ("noise_x", "noise_y")
_NEXT = "_next"


def next_name(name: str) -> str:
    """The name of an analog input's value at the next sample: rate_x -> rate_next_x."""
    return f"{name[:-2]}{_NEXT}{name[-2:]}"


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
    dac_bits : int or None
        DAC resolution over its +-dac_limit_v range (the value written is rounded to a
        step of 2 dac_limit_v / 2**dac_bits after the clamp); None = no quantisation.
    """

    method: Method = Method.TUSTIN
    prewarp_hz: float | None = None
    adc_bits: int | None = None
    adc_range_v: float = 10.0
    noise_v_per_rthz: float = 0.0
    dac_bits: int | None = None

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
        if self.dac_bits is not None and not (isinstance(self.dac_bits, int)
                                              and not isinstance(self.dac_bits, bool)
                                              and 2 <= self.dac_bits <= 32):
            raise ConfigurationError(f"dac_bits = {self.dac_bits!r}: expected an integer "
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
    inputs: tuple[str, ...] = W_NAMES
    #: The DSP's states are ``states[dsp_span[0]:dsp_span[1]]``; the rest (the sampled
    #: plant and the DAC delay line) is the analog side.
    dsp_span: tuple[int, int] = (0, 0)
    #: The recorded outputs, the rows of Cy (Y_NAMES, then a break point's or the
    #: extra outputs of :func:`lure_with_dsp`).
    outputs: tuple[str, ...] = Y_NAMES
    #: The DAC's quantisation step, V (0: none; :attr:`DigitalOptions.dac_bits`).
    dac_step: float = 0.0

    def input_columns(self, name: str) -> tuple[int, ...]:
        """The columns of w that carry the loop input ``name``, at sample offsets 0, 1
        (an analog input, held first-order like the case rate, enters at k and k + 1;
        a DSP input at k only)."""
        if name not in self.inputs or name.startswith("noise_"):
            loop_inputs = [n for n in self.inputs if not (n.startswith("noise_")
                                                          or _NEXT in n)]
            raise ConfigurationError(f"input {name!r}: expected one of "
                                     f"{', '.join(loop_inputs)}")
        later = next_name(name)
        return (self.inputs.index(name),) + ((self.inputs.index(later),)
                                             if later in self.inputs else ())

    def linear(self) -> LinearDiscrete:
        """The loop with an ideal ADC and an unsaturated DAC."""
        to_v_x = self.Cs + self.Fs @ self.Cq
        to_v_w = self.Ds + self.Fs @ self.Dq
        A = self.A + self.Bq @ self.Cq + self.Bs @ to_v_x
        B = self.E + self.Bq @ self.Dq + self.Bs @ to_v_w
        C = self.Cy + self.Fy @ self.Cq + self.Gy @ to_v_x
        D = self.Dy + self.Fy @ self.Dq + self.Gy @ to_v_w
        return LinearDiscrete(A, B, C, D, self.states, self.period_s)


def _siso_matrix(elements: Mapping[tuple[int, int], Zpk], inputs: tuple[str, ...],
                 outputs: tuple[str, ...], name: str) -> StateSpaceBlock:
    """A block of discrete SISO elements, each realised on its own and summed."""
    blocks, sums = [], {row: [] for row in range(len(outputs))}
    for (row, col), h in elements.items():
        A, B, C, D = realize_siso(h)
        tag = f"{name}.e{row}{col}"
        blocks.append(StateSpaceBlock(A, B, C, D, (inputs[col],), (tag,),
                                      tuple(f"{tag}.{i}" for i in range(A.shape[0]))))
        sums[row].append(tag)
    for row, tags in sums.items():
        blocks.append(StateSpaceBlock.gain(np.ones((1, len(tags))), tuple(tags),
                                           (outputs[row],)))
    return connect(blocks, inputs, outputs)


def block_elements(block: Block) -> Mapping[tuple[int, int], Zpk]:
    """A DSP block's SISO elements: its own, or each element of its state space as a
    zero-pole-gain form (a block added without ``elements``)."""
    if block.elements is not None:
        return block.elements()
    from scipy.signal import ss2zpk

    m, out = block.model, {}
    for row in range(len(m.outputs)):
        for col in range(len(m.inputs)):
            zeros, poles, gain = ss2zpk(m.A, m.B[:, col:col + 1], m.C[row:row + 1],
                                        m.D[row:row + 1, col:col + 1])
            if gain != 0.0:
                out[(row, col)] = Zpk(float(gain), np.asarray(zeros, dtype=complex),
                                      np.asarray(poles, dtype=complex))
    return out


def _discretised(block: Block, period_s: float, options: DigitalOptions, prewarp_hz: float
                 ) -> StateSpaceBlock:
    """One DSP block as a difference equation (static blocks unchanged)."""
    model = block.model
    if model.A.shape[0] == 0:
        return model
    if options.method is Method.MATCHED:
        return _siso_matrix({key: matched_siso(h, period_s, prewarp_hz)
                             for key, h in block_elements(block).items()},
                            model.inputs, model.outputs, block.name)
    return discretize_block(model, period_s, options.method, prewarp_hz)


def dsp_block(loop: Loop, name: str, options: DigitalOptions | None = None
              ) -> StateSpaceBlock:
    """One DSP block of the loop's description (``controller``, ``inner``, ``outer``...)
    as the DSP runs it: discretised as ``options`` say, same signal names.

    Parameters
    ----------
    loop : Loop
    name : str
        A block of :func:`~mesg.loop.description.describe` in the DSP domain.
    options : DigitalOptions, optional

    Returns
    -------
    StateSpaceBlock
        The difference equations x[k+1] = A x + B u, y = C x + D u.

    Raises
    ------
    ConfigurationError
        ``name`` is an analog block or no block of the loop.
    """
    options = options or DigitalOptions()
    block = describe(loop).block(name)
    if block.domain is not Domain.DSP:
        raise ConfigurationError(f"block {name!r} is analog; the DSP blocks are "
                                 + ", ".join(b.name for b in describe(loop).blocks
                                             if b.domain is Domain.DSP))
    return _discretised(block, loop.plant.electronics.sample_period_s, options,
                        prewarp_frequency(loop, options))


def prewarp_frequency(loop: Loop, options: DigitalOptions) -> float:
    """The Tustin prewarp / matched gain frequency: the option, else the design's
    crossover; either must lie below the Nyquist frequency."""
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if options.prewarp_hz is not None:
        if options.prewarp_hz >= nyquist:
            raise ConfigurationError(f"prewarp_hz = {options.prewarp_hz:g}: must lie below the "
                                     f"Nyquist frequency {nyquist:g} Hz")
        return options.prewarp_hz
    crossover = loop.design.crossover_hz
    if not math.isfinite(crossover):
        raise ConfigurationError(
            "prewarp_hz: the controller (an explicit Gc) has no gain crossover to serve as "
            "the prewarp frequency; give prewarp_hz explicitly (--prewarp-hz)")
    if not 0 < crossover < nyquist:
        raise ConfigurationError(
            f"prewarp_hz: the design's crossover ({crossover:g} Hz) is not below the Nyquist "
            f"frequency {nyquist:g} Hz, so it cannot serve as the prewarp frequency; give "
            "prewarp_hz explicitly")
    return crossover


def converter_sides(description: LoopDescription) -> Partition:
    """The description split at its converters, checked against the Lur'e form: two ADC
    channels, two DAC channels, the case rate entering the plant and the excitation
    (and a break point's input) the DSP."""
    sides = description.partition()
    if len(sides.adc) != 2 or len(sides.dac) != 2:
        raise ConfigurationError(f"the digital loop needs one ADC and one DAC pair; the "
                                 f"description has ADC {sides.adc}, DAC {sides.dac}")
    if not set(pair("rate")) <= set(sides.analog_inputs):
        raise ConfigurationError(f"the analog plant's inputs must include the case rate; "
                                 f"got {sides.analog_inputs}")
    return sides


#: Discretised DSPs and sampled plants by content: a box search or a population rebuilds
#: the same controller and decouplers, or the same plant, many times.
_REMEMBERED = Memory(256)


def _content(block: Block) -> tuple:
    """What a block's model is, exactly: names, shapes and every bit of its matrices."""
    m = block.model
    return (block.name, m.inputs, m.outputs, m.states,
            *((a.shape, a.dtype.str, a.tobytes()) for a in (m.A, m.B, m.C, m.D)))


def _dsp(loop: Loop, sides: Partition, outputs: tuple[str, ...], options: DigitalOptions
         ) -> StateSpaceBlock:
    """The DSP's difference equations: inputs the ADC readings and the DSP's external
    inputs; outputs the DAC commands and ``outputs``. Remembered by the DSP blocks'
    content (not for the matched map, whose elements come from a callable)."""
    period = loop.plant.electronics.sample_period_s
    prewarp = prewarp_frequency(loop, options)

    def build() -> StateSpaceBlock:
        blocks = [_discretised(b, period, options, prewarp) for b in sides.dsp]
        return connect(blocks, sides.adc + sides.dsp_inputs, sides.dac + outputs)

    if options.method is Method.MATCHED:
        return build()
    key = ("dsp", period, prewarp, options.method.value, sides.adc, sides.dsp_inputs,
           sides.dac, outputs, tuple(_content(b) for b in sides.dsp))
    return _REMEMBERED.get(key, build)


def dsp_statespace(loop: Loop, options: DigitalOptions | None = None,
                   blocks: tuple[str, ...] | None = None) -> StateSpaceBlock:
    """The DSP's difference equations as built: the DSP blocks of ``loop``'s description
    (or only those named in ``blocks``) discretised by ``options``' method and connected;
    inputs the ADC readings and the DSP's external inputs, outputs the DAC commands.

    Parameters
    ----------
    loop : Loop
    options : DigitalOptions, optional
    blocks : tuple of str, optional
        Names of the DSP blocks to keep (e.g. all but ``outer``, which lies outside the
        feedback); default all.

    Returns
    -------
    StateSpaceBlock
        Discrete (x[k+1] = A x + B u).
    """
    options = options or DigitalOptions()
    sides = converter_sides(describe(loop))
    if blocks is not None:
        sides = Partition(sides.analog, tuple(b for b in sides.dsp if b.name in blocks),
                          sides.adc, sides.dac, sides.analog_inputs, sides.dsp_inputs)
    return _dsp(loop, sides, (), options)


def _sampled_plant(loop: Loop, sides: Partition) -> SampledPlant:
    """The analog blocks (rotor, torquer, amplifier, pick-off, ...), the DAC voltage and
    its external inputs (the case rate first) in, the ADC signals out, sampled exactly
    with the DAC's fractional delay; the external inputs are held first-order."""
    e = loop.plant.electronics
    key = ("plant", e.sample_period_s, e.compute_delay_samples % 1.0, sides.dac,
           sides.analog_inputs, sides.adc, tuple(_content(b) for b in sides.analog))
    return _REMEMBERED.get(key, lambda: _sample_analog(loop, sides))


def _sample_analog(loop: Loop, sides: Partition) -> SampledPlant:
    """:func:`_sampled_plant`, computed."""
    e = loop.plant.electronics
    analog = connect([b.model for b in sides.analog], sides.dac + sides.analog_inputs,
                     sides.adc)
    if np.any(analog.D != 0.0):
        raise ConfigurationError("the analog plant has a direct path from the DAC or the "
                                 "case rate to the ADC; the sampled model needs it strictly "
                                 "proper")
    order = [analog.inputs.index(name) for name in sides.analog_inputs]
    fraction = e.compute_delay_samples % 1.0
    return sample_plant(analog.A, analog.B[:, :2], analog.B[:, order], analog.C,
                        analog.states, e.sample_period_s, fraction * e.sample_period_s)


def _assemble(loop: Loop, options: DigitalOptions, break_at: str | None,
              dsp: StateSpaceBlock | None = None, extra_outputs: tuple[str, ...] = (),
              description: LoopDescription | None = None) -> LureSystem:
    """The Lur'e system; with ``break_at`` (a signal pair inside the DSP) its consumers
    read the extra inputs ``<s>_x/y`` (after W_NAMES) and its producer drives the extra
    outputs ``<s>_loop_x/y`` (after Y_NAMES).

    ``dsp`` replaces the DSP's difference equations (another realisation of the same
    blocks, :func:`lure_with_dsp`): its inputs beyond the ADC and DSP inputs are
    appended to w, and ``extra_outputs`` (any of its outputs) to y.

    ``description`` replaces ``describe(loop)``: the same loop with blocks inserted
    (e.g. the noise inputs of :mod:`mesg.noise.inputs`)."""
    if description is None:
        description = describe(loop)
    elif not isinstance(description, LoopDescription):
        raise ConfigurationError(f"description = {description!r}: expected a "
                                 "mesg.loop.description.LoopDescription")
    extra_w: tuple[str, ...] = ()
    extra_y: tuple[str, ...] = ()
    if break_at is not None:
        _check_dsp_signal(description, break_at)
        description = description.broken(break_at)
        extra_w, extra_y = pair(break_at), pair(f"{break_at}_loop")
    sides = converter_sides(description)
    dsp_outputs = tuple(o for o in description.outputs
                        if description.producer(o).domain is Domain.DSP)
    plant = _sampled_plant(loop, sides)
    if dsp is None:
        dsp = _dsp(loop, sides, dsp_outputs, options)
    own_inputs = tuple(n for n in dsp.inputs if n not in sides.adc + sides.dsp_inputs)
    if own_inputs:
        sides = Partition(sides.analog, sides.dsp, sides.adc, sides.dac, sides.analog_inputs,
                          sides.dsp_inputs + own_inputs)
    e = loop.plant.electronics
    whole = int(math.floor(e.compute_delay_samples))
    n_p, n_d, n_c = plant.Phi.shape[0], dsp.A.shape[0], 2 * (whole + 1)
    n = n_p + n_d + n_c
    ip, id_ = slice(0, n_p), slice(n_p, n_p + n_d)
    analog_extra = tuple(n for n in sides.analog_inputs if n not in pair("rate"))
    dsp_extra = tuple(n for n in sides.dsp_inputs if n not in pair("excite") + extra_w)
    w_names = (W_NAMES + analog_extra + tuple(next_name(n) for n in analog_extra) + dsp_extra
               + extra_w)
    col = {name: i for i, name in enumerate(w_names)}

    def w_cols(names) -> list[int]:
        return [col[name] for name in names]

    A = np.zeros((n, n))
    E = np.zeros((n, len(w_names)))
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
    plant_rows = range(n_p)
    E[np.ix_(plant_rows, w_cols(sides.analog_inputs))] = plant.G_rate0 - plant.G_rate1
    E[np.ix_(plant_rows, w_cols(next_name(n) for n in sides.analog_inputs))] = plant.G_rate1
    # DSP: inputs the ADC readings, then its external inputs (excite, a break input).
    adc_in = [dsp.inputs.index(name) for name in sides.adc]
    ext_in = [dsp.inputs.index(name) for name in sides.dsp_inputs]
    A[id_, id_] = dsp.A
    Bq[id_] = dsp.B[:, adc_in]
    E[np.ix_(range(n_p, n_p + n_d), w_cols(sides.dsp_inputs))] = dsp.B[:, ext_in]
    Cq = np.zeros((2, n))
    Cq[:, ip] = plant.C
    Dq = np.zeros((2, len(w_names)))
    Dq[:, w_cols(W_NOISE_NAMES)] = np.eye(2)
    rows = {name: i for i, name in enumerate(dsp.outputs)}
    # Every DSP output as a row of x, of w and of the ADC readings m; each use picks rows.
    dsp_C = np.zeros((len(dsp.outputs), n))
    dsp_C[:, id_] = dsp.C
    dsp_D = np.zeros((len(dsp.outputs), len(w_names)))
    dsp_D[:, w_cols(sides.dsp_inputs)] = dsp.D[:, ext_in]
    dsp_F = dsp.D[:, adc_in]

    def dsp_map(names: tuple[str, ...]):
        r = [rows[name] for name in names]
        return dsp_C[r], dsp_D[r], dsp_F[r]

    Cs, Ds, Fs = dsp_map(sides.dac)
    y_names = Y_NAMES + extra_y + extra_outputs
    Cy = np.zeros((len(y_names), n))
    Dy = np.zeros((len(y_names), len(w_names)))
    Fy = np.zeros((len(y_names), 2))
    Gy = np.zeros((len(y_names), 2))
    for index, name in enumerate(y_names):
        if name in Y_NAMES[len(OUTPUTS):]:  # what the DAC holds, v
            Gy[index, Y_NAMES[len(OUTPUTS):].index(name)] = 1.0
        elif name in sides.adc:  # an analog output the ADC also reads (pos)
            Cy[index, ip] = plant.C[sides.adc.index(name)]
        else:
            C, D, F = dsp_map((name,))
            Cy[index], Dy[index], Fy[index] = C[0], D[0], F[0]
    states = plant.states + dsp.states + tuple(f"dac.delay{j}_{a}" for j in range(whole + 1)
                                               for a in "xy")
    noise_sigma = options.noise_v_per_rthz * math.sqrt(e.sample_rate_hz / 2.0)
    dac_step = 0.0 if options.dac_bits is None else 2.0 * e.dac_limit_v / 2**options.dac_bits
    return LureSystem(A, E, Bq, Bs, Cq, Dq, Cs, Ds, Fs, Cy, Dy, Fy, Gy, states,
                      e.sample_period_s, e.dac_limit_v, options.adc_step_v,
                      options.adc_range_v, noise_sigma, w_names, (n_p, n_p + n_d), y_names,
                      dac_step)


def _check_dsp_signal(description: LoopDescription, signal: str) -> None:
    """A break point inside the DSP: produced and consumed there only (the converters are
    broken in the Lur'e form itself, :func:`mesg.margins.digital_broken_loop`)."""
    if signal not in description.pairs:
        raise ConfigurationError(f"break point {signal!r}: expected a signal of the loop: "
                                 f"{', '.join(description.pairs)}")
    name = pair(signal)[0]
    blocks = (description.producer(name),) + description.consumers(name)
    if any(b.domain is not Domain.DSP for b in blocks):
        raise ConfigurationError(
            f"break point {signal!r}: the DSP loop can be broken inside the DSP or at its "
            f"converters (dac, pickoff); {signal!r} runs through the analog "
            f"{'/'.join(b.name for b in blocks if b.domain is not Domain.DSP)}")


def lure_with_dsp(loop: Loop, dsp: StateSpaceBlock, extra_outputs: tuple[str, ...] = (),
                  options: DigitalOptions | None = None) -> LureSystem:
    """The digital loop with ``dsp`` as the DSP's difference equations.

    Parameters
    ----------
    loop : Loop
    dsp : StateSpaceBlock
        Discrete; inputs the ADC signals, the DSP's inputs (``excite_x``...) and any
        inputs of its own (appended to w after W_NAMES, in its order); outputs at least
        the DAC pair and the DSP's recorded outputs (``drive``, ``rate_out``).
    extra_outputs : tuple of str
        Outputs of ``dsp`` to record after Y_NAMES.
    options : DigitalOptions, optional
        The ADC, noise and quantiser options (the method is ``dsp``'s own).

    Returns
    -------
    LureSystem
    """
    return _assemble(loop, options or DigitalOptions(), None, dsp, tuple(extra_outputs))


def digital_loop(loop: Loop, options: DigitalOptions | None = None, *,
                 description: LoopDescription | None = None) -> LureSystem:
    """The digital implementation of ``loop`` in Lur'e form.

    Parameters
    ----------
    loop : Loop
    options : DigitalOptions, optional
    description : LoopDescription, optional
        The loop's blocks with others inserted (:func:`mesg.loop.description.insert`);
        default :func:`~mesg.loop.description.describe` of ``loop``. The inputs such
        blocks add are appended to w (an analog one at k and k + 1).

    Returns
    -------
    LureSystem
        Inputs :data:`W_NAMES` (then any added), recorded outputs :data:`Y_NAMES`.
    """
    return _assemble(loop, options or DigitalOptions(), break_at=None,
                     description=description)


def digital_broken_system(loop: Loop, signal: str, options: DigitalOptions | None = None
                          ) -> LinearDiscrete:
    """The digital loop broken at a signal pair inside the DSP (``u``, ``ud``, ``err``,
    ...): inputs W_NAMES + ``<signal>_x/y``, outputs Y_NAMES + ``<signal>_loop_x/y``
    (linear: ideal ADC, unsaturated DAC); L = -(extra inputs -> extra outputs).

    Parameters
    ----------
    loop : Loop
    signal : str
        A signal pair produced and consumed inside the DSP, on a feedback loop.
    options : DigitalOptions, optional

    Returns
    -------
    LinearDiscrete

    Raises
    ------
    ConfigurationError
        ``signal`` runs through the analog plant (break the converters with
        :func:`mesg.margins.digital_broken_loop`) or lies on no feedback loop.
    """
    return _assemble(loop, options or DigitalOptions(), break_at=signal).linear()


def digital_return_ratio_system(loop: Loop, options: DigitalOptions | None = None
                                ) -> LinearDiscrete:
    """The digital loop broken at the controller output: inputs W_NAMES + u_x/u_y,
    outputs Y_NAMES + u_loop_x/y (linear: ideal ADC, unsaturated DAC)."""
    return digital_broken_system(loop, "u", options)
