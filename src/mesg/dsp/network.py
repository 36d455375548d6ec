"""The DSP side of the loop as a program of accumulations: what the generated code runs.

:func:`dsp_network` takes the loop's description (:func:`mesg.loop.description.describe`)
and turns its DSP blocks into a :class:`DspNetwork`: inputs (the ADC readings, then the
DSP's external inputs such as the excitation), state variables, and **rows**. A row is
one accumulation ``target = sum_j coefficient_j * source_j`` and the one place where an
implementation rounds:

* a **node** row computes a signal of the description (``err_x``, ``u_x``, ``ud_x``,
  ``drive_x``, ``dac_x``, ``rate_out_x``...) from the inputs, the current states and
  nodes computed before it (the rows are in evaluation order; inside the DSP there is no
  algebraic loop, the loop closes through the plant);
* an **update** row computes a state's value at the next sample from the same.

A static block (the error, the stiffness compensation k Kc, the drive gain Ka, the DAC
command sum) gives one node row per output. A block with dynamics (Gc, D, O) is taken
element by element — each SISO element of its continuous design is discretised by the
loop's method (Tustin prewarped, ZOH, or matched, all maps of the transfer function, so
element-wise equals the block-wise discretisation the Python DSP model runs) and realised
by :func:`mesg.digital.discretize.realize_siso`: a cascade of first-order sections and
second-order sections in **coupled (modal) form** [[sigma, omega], [-omega, sigma]].

Why that structure and not direct-form biquads: the hard cases of this loop are poles on
or near z = 1 — D's integrator at exactly z = 1, O's lightly damped or undamped pair at
the nutation frequency (a few per cent of the Nyquist band). A direct form stores
a1 = -2 r cos(theta) and a2 = r^2, whose quantisation moves a pole at small theta by
about delta/(2 sin theta) in angle; the coupled form stores r cos(theta) and r sin(theta)
directly, so a pole moves by the coefficient's own quantum in any direction (a uniform
grid of realisable poles), and the integrator's 1 is exact in every precision (with each
coefficient its own exponent; one exponent per row can round it away at short words). Each
state is a row of two to four terms, so every state gets its own scale (the per-node
norm scaling of :mod:`mesg.dsp.scaling`).

The DAC output is the ``dac`` node clamped to +-``dac_limit`` (the DAC limit is part of
the DSP side, as on the target). :meth:`DspNetwork.statespace` gives the network as a
discrete state space with every node and state as an output and, optionally, an
injection input at every row (the roundoff model of :mod:`mesg.dsp.bounds`);
:meth:`DspNetwork.with_coefficients` the same network with other (quantised)
coefficients.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from mesg.choices import Method
from mesg.digital.discretize import discretize_block, matched_siso, realize_siso, series
from mesg.digital.model import DigitalOptions, block_elements, converter_sides, prewarp_frequency
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop
from mesg.loop.description import Block, describe
from mesg.lti import StateSpaceBlock, Zpk

#: Coefficients equal to this are structural zeros of a realisation (a modal section's
#: B = [0, 1], a gain matrix's off-diagonal) and are not stored; only exact zeros are
#: dropped (np.poly's roundoff is cleaned where it arises, :func:`_clean`).
_ZERO = 0.0


class Structure(enum.StrEnum):
    """How each SISO element of a dynamic DSP block is realised."""

    COUPLED = "coupled"   # sections in coupled (modal) state-space form (the default)
    DIRECT = "direct"     # direct-form I biquads b0..b2, a1, a2 (CMSIS-DSP's form)


@dataclass(frozen=True)
class Row:
    """One accumulation: ``target = sum(coefficients[j] * value(sources[j]))``."""

    target: str
    sources: tuple[str, ...]
    coefficients: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.sources) != len(self.coefficients):
            raise ConfigurationError(f"row {self.target!r}: {len(self.sources)} sources, "
                                     f"{len(self.coefficients)} coefficients")


@dataclass(frozen=True)
class DspNetwork:
    """The DSP side of the loop as rows (see the module docstring).

    Attributes
    ----------
    inputs : tuple of str
        ``adc`` first (the ADC channels, e.g. ``pos_x``, ``pos_y``), then the DSP's
        external inputs (``excite_x``, ``excite_y``).
    adc : tuple of str
    states : tuple of str
    nodes : tuple of Row
        In evaluation order.
    updates : tuple of Row
        One per state, in the order of ``states``.
    outputs : tuple of str
        Node names the DSP delivers: the DAC pair first, then the recorded outputs.
    dac : tuple of str
        The DAC command nodes (clamped to +-``dac_limit`` on output).
    dac_limit : float
        V.
    period_s : float
    method : Method
    prewarp_hz : float
    """

    inputs: tuple[str, ...]
    adc: tuple[str, ...]
    states: tuple[str, ...]
    nodes: tuple[Row, ...]
    updates: tuple[Row, ...]
    outputs: tuple[str, ...]
    dac: tuple[str, ...]
    dac_limit: float
    period_s: float
    method: Method
    prewarp_hz: float
    blocks: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    structure: Structure = Structure.COUPLED

    @property
    def rows(self) -> tuple[Row, ...]:
        """Every row: the nodes, then the updates."""
        return self.nodes + self.updates

    @property
    def node_names(self) -> tuple[str, ...]:
        return tuple(r.target for r in self.nodes)

    @property
    def multiply_adds(self) -> int:
        """Multiply-adds per sample."""
        return sum(len(r.sources) for r in self.rows)

    def feedback_states(self) -> tuple[str, ...]:
        """The states the DAC command depends on (the rest, e.g. the outer decoupler's,
        only feed recorded outputs: their modes are outside the loop)."""
        by_target = {r.target: r for r in self.rows}
        needed, pending = set(), list(self.dac)
        while pending:
            name = pending.pop()
            if name in needed or name not in by_target:
                continue
            needed.add(name)
            pending += by_target[name].sources
        return tuple(s for s in self.states if s in needed)

    def with_coefficients(self, coefficients: Sequence[Sequence[float]]) -> DspNetwork:
        """The same network with each row's coefficients replaced (in :attr:`rows` order)."""
        rows = self.rows
        if len(coefficients) != len(rows):
            raise ConfigurationError(f"with_coefficients: {len(coefficients)} rows given, "
                                     f"the network has {len(rows)}")
        new = []
        for row, values in zip(rows, coefficients, strict=True):
            values = tuple(float(v) for v in values)
            if len(values) != len(row.sources):
                raise ConfigurationError(f"with_coefficients: row {row.target!r} has "
                                         f"{len(row.sources)} terms, got {len(values)}")
            new.append(replace(row, coefficients=values))
        n = len(self.nodes)
        return replace(self, nodes=tuple(new[:n]), updates=tuple(new[n:]))

    def statespace(self, injections: bool = False) -> StateSpaceBlock:
        """The network as x[k+1] = A x + B u, y = C x + D u.

        Parameters
        ----------
        injections : bool
            Add one input per row, ``inject:<target>``, added to that row's result (the
            rounding error of an implementation), and one per input, ``inject:<input>``
            (its conversion error).

        Returns
        -------
        StateSpaceBlock
            Inputs :attr:`inputs` (then the injections); outputs every node (by name),
            then every state as ``state:<name>``. The states are :attr:`states`.
        """
        n, m0 = len(self.states), len(self.inputs)
        extra = [f"inject:{name}" for name in self.inputs] + \
            [f"inject:{r.target}" for r in self.rows] if injections else []
        m = m0 + len(extra)
        column = {name: i for i, name in enumerate(self.inputs)}
        state_index = {name: i for i, name in enumerate(self.states)}
        # Each signal as (row of C over states, row of D over inputs).
        value: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for name, j in column.items():
            c, d = np.zeros(n), np.zeros(m)
            d[j] = 1.0
            if injections:
                d[m0 + j] = 1.0
            value[name] = (c, d)
        for name, i in state_index.items():
            c = np.zeros(n)
            c[i] = 1.0
            value[name] = (c, np.zeros(m))
        injection = {r.target: m0 + len(self.inputs) + k for k, r in enumerate(self.rows)}

        def evaluate(row: Row) -> tuple[np.ndarray, np.ndarray]:
            c, d = np.zeros(n), np.zeros(m)
            for source, coefficient in zip(row.sources, row.coefficients, strict=True):
                sc, sd = value[source]
                c += coefficient * sc
                d += coefficient * sd
            return c, d

        for row in self.nodes:
            c, d = evaluate(row)
            if injections:
                d[injection[row.target]] += 1.0
            value[row.target] = (c, d)
        A, B = np.zeros((n, n)), np.zeros((n, m))
        for row in self.updates:
            c, d = evaluate(row)
            i = state_index[row.target]
            A[i], B[i] = c, d
            if injections:
                B[i, injection[row.target]] += 1.0
        outputs = self.node_names + tuple(f"state:{s}" for s in self.states)
        C = np.array([value[r.target][0] for r in self.nodes] + list(np.eye(n)))
        D = np.array([value[r.target][1] for r in self.nodes] + [np.zeros(m)] * n)
        return StateSpaceBlock(A, B, C.reshape(len(outputs), n), D.reshape(len(outputs), m),
                               self.inputs + tuple(extra), outputs, self.states)


def _margin(root: complex, discrete: bool) -> float:
    """How far a pole sits from the stability boundary (the unit circle or the
    imaginary axis), relative to its size."""
    if discrete:
        return abs(1.0 - abs(root))
    return abs(root.real) / max(abs(root), 1e-300)


def _take_complex(zeros: list[complex], near: complex, is_real) -> complex:
    best = min((z for z in zeros if not is_real(z)), key=lambda z: abs(z - near))
    zeros.remove(best)
    return best


def sections(h: Zpk, discrete: bool) -> list[Zpk]:
    """``h`` as a cascade of first- and second-order sections (their product is ``h``;
    the gain sits in the first).

    Each complex pole pair takes the zeros nearest to it (a complex pair, else two real
    zeros, else one), each real pole the nearest real zero left, so that a pole and a
    zero that nearly cancel share a section (O's slow pair and its double zero: paired
    elsewhere, the other section amplifies by 10^5 what this one attenuates again);
    complex zeros go to complex poles first, so that none is left without a pair. The
    second-order sections come first, from the best damped to the most lightly damped
    (whose resonance then filters the rounding of the others instead of amplifying
    theirs), then the first-order ones, likewise: a section never has more input taps
    than the one before it has outputs (the direct form shares them).
    """
    poles = [complex(p) for p in h.poles if p.imag >= 0 or abs(p.imag) <= 1e-12 * abs(p)]
    zeros = [complex(z) for z in h.zeros if z.imag >= 0 or abs(z.imag) <= 1e-12 * abs(z)]
    if len(h.zeros) > len(h.poles):
        raise ConfigurationError("an improper transfer function (more zeros than poles) "
                                 "cannot be realised")

    def is_real(r: complex) -> bool:
        return abs(r.imag) <= 1e-12 * max(1.0, abs(r))

    def take(near: complex, real_only: bool) -> complex | None:
        pool = [z for z in zeros if is_real(z) or not real_only]
        if not pool:
            return None
        best = min(pool, key=lambda z: abs(z - near))
        zeros.remove(best)
        return best

    groups = []
    pairs = sorted((p for p in poles if not is_real(p)), key=lambda r: -_margin(r, discrete))
    for index, p in enumerate(pairs):
        # Complex zeros must go to complex poles: when as many complex zero pairs are
        # left as complex pole pairs, this pair takes the nearest complex one.
        complex_left = sum(1 for z in zeros if not is_real(z))
        z1 = take(p, real_only=False) if complex_left < len(pairs) - index else \
            _take_complex(zeros, p, is_real)
        if z1 is None:
            chosen = []
        elif not is_real(z1):
            chosen = [z1, z1.conjugate()]
        else:
            z2 = take(p, real_only=True)
            chosen = [z1] + ([z2] if z2 is not None else [])
        groups.append(([p, p.conjugate()], chosen))
    for p in sorted((p for p in poles if is_real(p)), key=lambda r: -_margin(r, discrete)):
        z = take(p, real_only=True)
        groups.append(([p.real], [z.real] if z is not None else []))
    leftover = [r for z in zeros for r in ((z,) if is_real(z) else (z, z.conjugate()))]
    if leftover:
        if any(not is_real(z) for z in leftover) or not groups:
            raise ConfigurationError(
                "a transfer function with complex zeros but fewer complex poles cannot be "
                "realised in sections here; use method 'tustin' or 'zoh'")
        for group in groups:  # a real zero left over goes where there is room
            while leftover and len(group[1]) < len(group[0]):
                group[1].append(leftover.pop().real)
    out = [Zpk(1.0, np.asarray(z, complex), np.asarray(p, complex)) for p, z in groups]
    if not out:
        return [Zpk(float(h.gain), np.zeros(0, complex), np.zeros(0, complex))]
    out[0] = Zpk(float(h.gain), out[0].zeros, out[0].poles)
    return out


def _realize(parts: list[Zpk]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    system = realize_siso(parts[0])
    for part in parts[1:]:
        system = series(system, realize_siso(part))
    return system


def discrete_element(h: Zpk, period_s: float, method: Method, prewarp_hz: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One continuous SISO element as the DSP runs it: (A, B, C, D) of the difference
    equation, ``method`` as in :mod:`mesg.digital.discretize`.

    Matched maps the roots and realises the result in :func:`sections` (each by
    :func:`~mesg.digital.discretize.realize_siso`, as the Python DSP model realises its
    matched elements). Tustin and ZOH discretise the element's continuous sectioned
    realisation with the function the model applies to whole blocks
    (:func:`~mesg.digital.discretize.discretize_block`); both are maps of the transfer
    function, so element by element they equal the block-wise result, and a modal
    section [[sigma, omega], [-omega, sigma]] stays one (its Cayley transform and its
    exponential are scaled rotations), the poles the exact eigenvalues of its block.
    """
    if method is Method.MATCHED:
        return _realize(sections(matched_siso(h, period_s, prewarp_hz), discrete=True))
    A, B, C, D = _realize(sections(h, discrete=False))
    if A.shape[0] == 0:
        return A, B, C, D
    names = tuple(f"s{i}" for i in range(A.shape[0]))
    d = discretize_block(StateSpaceBlock(A, B, C, D, ("u",), ("y",), names), period_s,
                         method, prewarp_hz)
    return d.A, d.B, d.C, d.D


def _order(blocks: Sequence[Block], available: set[str]) -> list[Block]:
    """The DSP blocks in evaluation order: each after the blocks producing its inputs."""
    pending, ordered = list(blocks), []
    while pending:
        ready = [b for b in pending if set(b.model.inputs) <= available]
        if not ready:
            names = ", ".join(b.name for b in pending)
            raise ConfigurationError(f"the DSP blocks {names} form an algebraic loop or read "
                                     "a signal no block produces")
        for b in ready:
            ordered.append(b)
            available |= set(b.model.outputs)
            pending.remove(b)
    return ordered


def _row(target: str, sources: Sequence[str], coefficients: Sequence[float]) -> Row:
    kept = [(s, float(c)) for s, c in zip(sources, coefficients, strict=True) if c != _ZERO]
    return Row(target, tuple(s for s, _ in kept), tuple(c for _, c in kept))


def discrete_zpk(h: Zpk, period_s: float, method: Method, prewarp_hz: float) -> Zpk:
    """One continuous SISO element's discrete transfer function (``method`` as in
    :func:`discrete_element`; ZOH's zeros found from its state space)."""
    if method is Method.MATCHED:
        return matched_siso(h, period_s, prewarp_hz)
    if method is Method.TUSTIN:
        from scipy.signal import bilinear_zpk

        w0 = 2 * math.pi * prewarp_hz
        warped = 2.0 * math.tan(w0 * period_s / 2.0) / w0
        z, p, k = bilinear_zpk(h.zeros, h.poles, h.gain, 1.0 / warped)
        return Zpk(float(np.real(k)), np.asarray(z, complex), np.asarray(p, complex))
    from scipy.signal import ss2zpk

    A, B, C, D = discrete_element(h, period_s, method, prewarp_hz)
    if A.shape[0] == 0:
        return Zpk(float(D[0, 0]), np.zeros(0, complex), np.zeros(0, complex))
    z, p, k = ss2zpk(A, B, C, D)
    return Zpk(float(k), np.asarray(z, complex), np.asarray(p, complex))


def _clean(coefficients: np.ndarray) -> np.ndarray:
    """Polynomial coefficients with the roundoff of np.poly set to 0 (the zeros +-1 give
    [1, 1e-16, -1]: a term 2^-53 of the others, which fixed point would shift right by
    more than its word)."""
    return np.where(np.abs(coefficients) <= 1e-14 * np.max(np.abs(coefficients)), 0.0,
                    coefficients)


def _direct_rows(tag: str, source: str, h: Zpk) -> tuple[list[str], list[Row], list[Row], str]:
    """An element as direct-form I biquads: y = b0 x + b1 x1 + b2 x2 - a1 y1 - a2 y2 per
    section, the delayed values as states (a section's input taps are the previous
    section's output taps). Returns states, node rows, update rows, the output node."""
    states, nodes, updates = [], [], []
    x = source
    taps: list[str] = []
    for i, section in enumerate(sections(h, discrete=True)):
        num = _clean(np.real(np.poly(section.zeros))) * section.gain if section.zeros.size \
            else np.array([section.gain])
        den = _clean(np.real(np.poly(section.poles)))
        order = den.size - 1
        num = np.concatenate([np.zeros(order + 1 - num.size), num])
        if not taps:  # the element's input taps
            taps = [f"{tag}.x{j}" for j in range(1, order + 1)]
            states += taps
            updates += [_row(t, [x if j == 0 else taps[j - 1]], [1.0])
                        for j, t in enumerate(taps)]
        y = f"{tag}.s{i}"
        out_taps = [f"{y}.y{j}" for j in range(1, order + 1)]
        sources = [x] + taps[:order]
        coefficients = list(num[:1]) + list(num[1:])
        nodes.append(_row(y, sources + out_taps, coefficients + list(-den[1:])))
        states += out_taps
        updates += [_row(t, [y if j == 0 else out_taps[j - 1]], [1.0])
                    for j, t in enumerate(out_taps)]
        x, taps = y, out_taps
    return states, nodes, updates, x


def _dynamic_rows(block: Block, period_s: float, method: Method, prewarp_hz: float,
                  structure: Structure = Structure.COUPLED
                  ) -> tuple[list[str], list[Row], list[Row]]:
    """States, output rows and update rows of a block with dynamics, element by element."""
    model = block.model
    if structure is Structure.DIRECT:
        return _direct_block(block, period_s, method, prewarp_hz)
    states, updates = [], []
    outputs: dict[int, tuple[list[str], list[float]]] = {
        i: ([], []) for i in range(len(model.outputs))}
    for (row, col), h in sorted(block_elements(block).items()):
        A, B, C, D = discrete_element(h, period_s, method, prewarp_hz)
        names = [f"{block.name}.{model.outputs[row]}.{model.inputs[col]}.{i}"
                 for i in range(A.shape[0])]
        u = model.inputs[col]
        for i, name in enumerate(names):
            updates.append(_row(name, names + [u], list(A[i]) + [B[i, 0]]))
        states += names
        srcs, coefs = outputs[row]
        srcs += names + [u]
        coefs += list(C[0]) + [D[0, 0]]
    rows = []
    for i, (srcs, coefs) in outputs.items():
        merged: dict[str, float] = {}
        for s, c in zip(srcs, coefs, strict=True):
            merged[s] = merged.get(s, 0.0) + c
        rows.append(_row(model.outputs[i], list(merged), list(merged.values())))
    return states, rows, updates


def _direct_block(block: Block, period_s: float, method: Method, prewarp_hz: float
                  ) -> tuple[list[str], list[Row], list[Row]]:
    """A dynamic block in direct form: every element a biquad cascade, each output the
    sum of its elements' last sections."""
    model = block.model
    states, nodes, updates = [], [], []
    sums: dict[int, list[tuple[str, float]]] = {i: [] for i in range(len(model.outputs))}
    for (row, col), h in sorted(block_elements(block).items()):
        hd = discrete_zpk(h, period_s, method, prewarp_hz)
        u = model.inputs[col]
        if hd.poles.size == 0:
            sums[row].append((u, float(hd.gain)))
            continue
        tag = f"{block.name}.{model.outputs[row]}.{u}"
        new_states, new_nodes, new_updates, out = _direct_rows(tag, u, hd)
        states += new_states
        nodes += new_nodes
        updates += new_updates
        sums[row].append((out, 1.0))
    for i, terms in sums.items():
        nodes.append(_row(model.outputs[i], [t for t, _ in terms], [c for _, c in terms]))
    return states, nodes, updates


def dsp_network(loop: Loop, options: DigitalOptions | None = None,
                structure: Structure | str = Structure.COUPLED) -> DspNetwork:
    """The DSP side of ``loop`` as a :class:`DspNetwork`.

    Parameters
    ----------
    loop : Loop
    options : DigitalOptions, optional
        The discretisation method and prewarp frequency (the ADC, noise and quantiser
        options belong to the analog side and are not used).
    structure : Structure or str
        ``coupled`` (the default, see the module docstring) or ``direct`` (direct-form I
        biquads, for comparison: what a hand-coded CMSIS-style implementation runs).

    Returns
    -------
    DspNetwork

    Raises
    ------
    ConfigurationError
        The loop has no DSP blocks between an ADC and a DAC pair, or a DSP element
        cannot be realised in sections.
    """
    options = options or DigitalOptions()
    try:
        structure = Structure(structure)
    except ValueError:
        raise ConfigurationError(f"structure {structure!r}: expected one of "
                                 f"{', '.join(s.value for s in Structure)}") from None
    description = describe(loop)
    sides = converter_sides(description)
    e = loop.plant.electronics
    prewarp = prewarp_frequency(loop, options)
    inputs = sides.adc + sides.dsp_inputs
    states: list[str] = []
    nodes: list[Row] = []
    updates: list[Row] = []
    blocks: dict[str, tuple[str, ...]] = {}
    for block in _order(sides.dsp, set(inputs)):
        model = block.model
        if model.A.shape[0] == 0:
            rows = [_row(name, model.inputs, model.D[i]) for i, name in enumerate(model.outputs)]
        else:
            new_states, rows, new_updates = _dynamic_rows(block, e.sample_period_s,
                                                          options.method, prewarp, structure)
            states += new_states
            updates += new_updates
        nodes += rows
        blocks[block.name] = tuple(r.target for r in rows)
    produced = {r.target for r in nodes}
    recorded = tuple(o for o in description.outputs if o in produced and o not in sides.dac)
    return DspNetwork(tuple(inputs), tuple(sides.adc), tuple(states), tuple(nodes),
                      tuple(updates), tuple(sides.dac) + recorded, tuple(sides.dac),
                      e.dac_limit_v, e.sample_period_s, options.method, prewarp, blocks,
                      structure)
