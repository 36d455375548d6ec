"""The one description of the rebalance loop: named blocks joined by named signals.

:func:`describe` lists the loop's blocks — each a :class:`Block`: a name, the domain it
runs in (the analog plant or the DSP) and its continuous-time state space with named
signals. Every model of the loop is derived from that one list:

* the **state-space interconnection** (poles, hidden modes, export):
  :meth:`LoopDescription.statespace`, used by :func:`mesg.loop.loop_statespace`;
* the **exact frequency response**, any input to any output:
  :meth:`LoopDescription.frequency_response` — each block's response at each
  frequency, then the signal equations solved per frequency. The compiled closed form
  (:mod:`mesg.loop.frf`) stays as the fast path for the standard blocks and is tested
  against this general route;
* the **loop broken at any named signal**: :meth:`LoopDescription.broken` (margins);
* the **DSP model** (:mod:`mesg.digital.model`): the ``dsp`` blocks discretised by the
  chosen method, the ``analog`` blocks connected and sampled exactly with the DAC's
  delay. Signals that run from an analog block to a DSP block are what the ADC samples;
  signals from a DSP block to an analog one are what the DAC holds. Both are found from
  the domains, not written down twice.

Signals come in axis pairs ``<name>_x``, ``<name>_y``. The standard loop (DESIGN §1)::

    rotor      analog  torque, rate      -> theta     M theta = T + N Omega
    pickoff    analog  theta             -> pos       Ks theta
    error      dsp     pos, excite       -> err       e = pos - phi_e
    controller dsp     err               -> u         Gc
    inner      dsp     u                 -> ud        D (identity without it)
    drive      dsp     ud                -> drive     Vd = Ka ud, the rate output
    stiffness  dsp     pos               -> stiff     k Kc pos
    command    dsp     ud, stiff         -> dac       the torquer command (DAC)
    amplifier  analog  dac               -> vc        Ka
    torquer    analog  vc, theta         -> torque    -Kv Vc + Kn theta
    outer      dsp     drive             -> rate_out  O (identity without it)

with the optional pick-off anti-alias filter (``antialias``, analog, pickoff_raw -> pos)
inserted after ``pickoff`` when ``[electronics] antialias_hz`` is given.

How to add a block
------------------
1. Write a function that returns its :class:`Block`: the continuous state space with
   named input and output pairs (a :class:`~mesg.lti.StateSpaceBlock`), its domain,
   and — for a DSP block with dynamics whose element-wise matched pole-zero form should
   not be derived from the state space — its ``elements``. Take its parameters from the
   true plant for analog hardware, from the nominal set for what the designer builds.
2. An optional block (present when its parameter is given) is one function of the loop
   returning an :class:`Insertion` — the signal it sits on, the name its input takes —
   or None, added to :data:`OPTIONAL_BLOCKS` (as :func:`_antialias_insertion`).
   Nothing else changes: the FRF, the state space, the DSP model, the break points and
   the stability analysis all read the list, and a loop with an optional block takes
   the general route instead of the compiled closed form (:func:`has_fast_path`). (A
   block every loop has goes into the list in :func:`describe` and, since the compiled
   closed form must then know it too, into :mod:`mesg.loop.frf`, whose agreement with
   the general route ``tests/loop/test_description.py`` checks.)
3. Test it: its own response against a closed form, the loop with it against an
   independent route (python-control's ``interconnect`` of the same blocks), and what it
   does to the physics (e.g. the phase it costs at crossover).

A block may also bring new *external inputs* (a disturbance torque, a noise source):
its :class:`Insertion` names them, the description's inputs grow by them, the general
FRF takes them like any input, and the DSP model appends them to its input vector
(after :data:`mesg.digital.model.W_NAMES`, an analog one at two instants like the case
rate), so :func:`mesg.digital.simulate.simulate` drives them by name.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from mesg.blocks.decouplers import (
    inner_elements,
    inner_statespace,
    outer_elements,
    outer_statespace,
)
from mesg.blocks.pickoff import antialias_statespace
from mesg.blocks.rotor import rotor_statespace
from mesg.errors import ConfigurationError
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.lti import StateSpaceBlock, Zpk, connect, solve_each
from mesg.memo import Memory, exact_key


class Domain(enum.StrEnum):
    """Where a block runs: the analog plant (sampled exactly in the DSP model) or the DSP
    (discretised)."""

    ANALOG = "analog"
    DSP = "dsp"


def pair(name: str) -> tuple[str, str]:
    """The two axes' signal names of ``name``.

    Parameters
    ----------
    name : str
        A signal pair's name, e.g. ``pos``.

    Returns
    -------
    (str, str)
        ``(name_x, name_y)``.
    """
    return f"{name}_x", f"{name}_y"


@dataclass(frozen=True, eq=False)
class Block:
    """One block of the loop.

    Attributes
    ----------
    name : str
        Unique within the loop; prefixes the block's state names.
    domain : Domain
    model : StateSpaceBlock
        Continuous-time state space with named inputs and outputs.
    elements : callable returning a mapping of (row, column) to Zpk, optional
        The block's SISO elements in rad/s, for the element-wise matched pole-zero map
        of a DSP block (derived from ``model`` when omitted). A callable, so that the
        roots are found only when the matched map needs them.
    """

    name: str
    domain: Domain
    model: StateSpaceBlock
    elements: Callable[[], Mapping[tuple[int, int], Zpk]] | None = field(default=None)

    def renamed(self, old: str, new: str) -> Block:
        """The block with its output pair ``old`` renamed ``new``."""
        names = dict(zip(pair(old), pair(new), strict=True))
        m = self.model
        model = StateSpaceBlock(m.A, m.B, m.C, m.D, m.inputs,
                                tuple(names.get(n, n) for n in m.outputs), m.states)
        return Block(self.name, self.domain, model, self.elements)


@dataclass(frozen=True, eq=False)
class LoopDescription:
    """Blocks joined by signal name, with the loop's external inputs and outputs.

    Every block input is an external input or the output of exactly one block
    (checked on construction).
    """

    blocks: tuple[Block, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]

    def __post_init__(self) -> None:
        producers: dict[str, str] = {}
        names = set()
        for block in self.blocks:
            if block.name in names:
                raise ConfigurationError(f"block name {block.name!r} is used twice")
            names.add(block.name)
            for signal in block.model.outputs:
                if signal in producers:
                    raise ConfigurationError(f"signal {signal!r} is produced by blocks "
                                             f"{producers[signal]!r} and {block.name!r}")
                producers[signal] = block.name
        for signal in self.inputs:
            if signal in producers:
                raise ConfigurationError(f"external input {signal!r} is also produced by "
                                         f"block {producers[signal]!r}")
        for block in self.blocks:
            for signal in block.model.inputs:
                if signal not in producers and signal not in self.inputs:
                    raise ConfigurationError(f"input {signal!r} of block {block.name!r} is "
                                             "connected to nothing")
        for signal in self.outputs:
            if signal not in producers:
                raise ConfigurationError(f"output {signal!r} is produced by no block; "
                                         f"signals: {', '.join(producers)}")

    def producer(self, signal: str) -> Block:
        """The block whose output is ``signal``."""
        for block in self.blocks:
            if signal in block.model.outputs:
                return block
        raise ConfigurationError(f"signal {signal!r}: produced by no block; signals: "
                                 f"{', '.join(self.signals)}")

    def consumers(self, signal: str) -> tuple[Block, ...]:
        """The blocks that read ``signal``."""
        return tuple(b for b in self.blocks if signal in b.model.inputs)

    @property
    def signals(self) -> tuple[str, ...]:
        """Every block output, in block order."""
        return tuple(s for b in self.blocks for s in b.model.outputs)

    @property
    def pairs(self) -> tuple[str, ...]:
        """The names of the signal pairs (``pos`` for pos_x, pos_y), in block order."""
        out = []
        for signal in self.signals:
            base = signal[:-2]
            if signal.endswith("_x") and base + "_y" in self.signals and base not in out:
                out.append(base)
        return tuple(out)

    def block(self, name: str) -> Block:
        """The block called ``name``."""
        for block in self.blocks:
            if block.name == name:
                return block
        raise ConfigurationError(f"block {name!r}: expected one of "
                                 f"{', '.join(b.name for b in self.blocks)}")

    def statespace(self, inputs: Sequence[str] | None = None,
                   outputs: Sequence[str] | None = None) -> StateSpaceBlock:
        """The interconnection as one state space, states in block order.

        Parameters
        ----------
        inputs, outputs : sequence of str, optional
            Default: the description's own.
        """
        return connect([b.model for b in self.blocks],
                       self.inputs if inputs is None else tuple(inputs),
                       self.outputs if outputs is None else tuple(outputs))

    def broken(self, signal: str) -> LoopDescription:
        """The loop broken at the signal pair ``signal``: its producer drives
        ``<signal>_loop_x/y`` (the first outputs) and its consumers are fed from
        ``<signal>_x/y`` (the first inputs). The return ratio is
        L = -(inputs -> outputs); the closed loop is (I + L)^-1.

        Parameters
        ----------
        signal : str
            A signal pair of the loop (:attr:`pairs`) on a feedback loop.

        Returns
        -------
        LoopDescription
            Inputs ``<signal>_x/y`` then the loop's own; outputs ``<signal>_loop_x/y``
            then the loop's own other than ``signal``.

        Raises
        ------
        ConfigurationError
            ``signal`` is not a signal pair of the loop, or lies on no feedback loop.
        """
        if signal not in self.pairs:
            raise ConfigurationError(f"break point {signal!r}: expected a signal of the loop: "
                                     f"{', '.join(self.pairs)}")
        producer = self.producer(pair(signal)[0])
        if not self._feeds_back(signal, producer):
            raise ConfigurationError(f"break point {signal!r}: not on a feedback loop (it "
                                     "only leads to the outputs); break a signal inside the "
                                     "loop, e.g. dac, u, pos")
        blocks = tuple(b.renamed(signal, f"{signal}_loop") if b is producer else b
                       for b in self.blocks)
        outputs = tuple(o for o in self.outputs if o not in pair(signal))
        return LoopDescription(blocks, pair(signal) + self.inputs,
                               pair(f"{signal}_loop") + outputs)

    def _feeds_back(self, signal: str, producer: Block) -> bool:
        """Whether ``signal`` reaches its own producer again through the blocks."""
        seen: set[str] = set()
        frontier = list(pair(signal))
        while frontier:
            name = frontier.pop()
            for block in self.consumers(name):
                if block is producer:
                    return True
                if block.name not in seen:
                    seen.add(block.name)
                    frontier.extend(block.model.outputs)
        return False

    def frequency_response(self, frequency_hz: np.ndarray,
                           inputs: Sequence[str] | None = None,
                           outputs: Sequence[str] | None = None) -> np.ndarray:
        """The exact response from ``inputs`` to ``outputs`` at each frequency, shape
        (n_freq, n_out, n_in): each block's own response, then the signal equations
        z = H(s) (F z + G w) solved per frequency (one small dense solve each).

        A frequency at a pole of a block (D's integrator at 0 Hz) gives inf/nan.

        Parameters
        ----------
        frequency_hz : array_like
            Frequencies, Hz.
        inputs : sequence of str, optional
            A subset of the loop's inputs (the others held at zero); default all.
        outputs : sequence of str, optional
            Any signals of the loop; default the loop's outputs.

        Returns
        -------
        ndarray of complex, shape (n_freq, n_out, n_in)

        Raises
        ------
        ConfigurationError
            An unknown input or output.
        """
        s = 2j * np.pi * np.atleast_1d(np.asarray(frequency_hz, dtype=float))
        return self.response_at(s, inputs, outputs)

    def response_at(self, s: np.ndarray, inputs: Sequence[str] | None = None,
                    outputs: Sequence[str] | None = None) -> np.ndarray:
        """As :meth:`frequency_response`, at complex ``s`` (rad/s). External inputs not
        listed in ``inputs`` are held at zero."""
        inputs = self.inputs if inputs is None else tuple(inputs)
        outputs = self.outputs if outputs is None else tuple(outputs)
        signals = self.signals
        for name in inputs:
            if name not in self.inputs:
                raise ConfigurationError(f"input {name!r}: expected one of the loop's inputs "
                                         f"{', '.join(self.inputs)}")
        for name in outputs:
            if name not in signals:
                raise ConfigurationError(f"output {name!r}: expected a signal of the loop: "
                                         f"{', '.join(signals)}")
        s = np.atleast_1d(np.asarray(s, dtype=complex))
        index = {name: i for i, name in enumerate(signals)}
        external = {name: i for i, name in enumerate(inputs)}
        n_z = len(signals)
        # H: block outputs from block inputs (block-diagonal); F, G: block inputs from
        # signals and from the external inputs.
        lhs = np.tile(np.eye(n_z, dtype=complex), (s.size, 1, 1))
        rhs = np.zeros((s.size, n_z, len(inputs)), dtype=complex)
        for block in self.blocks:
            m = block.model
            h = _block_response(m, s)  # (n, p, m)
            rows = [index[o] for o in m.outputs]
            for col, name in enumerate(m.inputs):
                if name in index:
                    lhs[:, rows, index[name]] -= h[:, :, col]
                elif name in external:
                    rhs[:, rows, external[name]] += h[:, :, col]
        with np.errstate(all="ignore"):
            z = solve_each(lhs, rhs, np.nan)
        return z[:, [index[o] for o in outputs], :]

    def partition(self) -> Partition:
        """The analog and DSP sides and the converters between them (see the module
        docstring).

        Returns
        -------
        Partition

        Raises
        ------
        ConfigurationError
            An external input feeds both sides.
        """
        analog = tuple(b for b in self.blocks if b.domain is Domain.ANALOG)
        dsp = tuple(b for b in self.blocks if b.domain is Domain.DSP)

        def produced(blocks):
            return [s for b in blocks for s in b.model.outputs]

        def consumed(blocks):
            return {s for b in blocks for s in b.model.inputs}

        adc = tuple(s for s in produced(analog) if s in consumed(dsp))
        dac = tuple(s for s in produced(dsp) if s in consumed(analog))
        analog_inputs = tuple(s for s in self.inputs if s in consumed(analog))
        dsp_inputs = tuple(s for s in self.inputs if s in consumed(dsp))
        both = set(analog_inputs) & set(dsp_inputs)
        if both:
            raise ConfigurationError(f"input {sorted(both)[0]!r} feeds both the analog plant "
                                     "and the DSP; split it into two signals")
        return Partition(analog, dsp, adc, dac, analog_inputs, dsp_inputs)


@dataclass(frozen=True, eq=False)
class Partition:
    """The loop split at its converters: ``adc`` signals run from the analog blocks to
    the DSP, ``dac`` signals from the DSP to the analog blocks."""

    analog: tuple[Block, ...]
    dsp: tuple[Block, ...]
    adc: tuple[str, ...]
    dac: tuple[str, ...]
    analog_inputs: tuple[str, ...]
    dsp_inputs: tuple[str, ...]


def _block_response(model: StateSpaceBlock, s: np.ndarray) -> np.ndarray:
    """C (sI - A)^-1 B + D of one block at every s, shape (n, p, m); nan at a pole."""
    with np.errstate(all="ignore"):
        return model.frequency_response(s, singular=np.nan)


# ---------------------------------------------------------------------------------------
# The blocks of the rebalance loop


def _gain(name: str, domain: Domain, matrix: np.ndarray, inputs: Sequence[str],
          outputs: Sequence[str]) -> Block:
    return Block(name, domain, StateSpaceBlock.gain(matrix, inputs, outputs))


def _antialias(hz: float) -> Block:
    """The pick-off's anti-alias filter (:mod:`mesg.blocks.pickoff`), pickoff_raw -> pos."""
    return Block("antialias", Domain.ANALOG,
                 antialias_statespace(hz, pair("pickoff_raw"), pair("pos")))


def _controller(loop: Loop) -> Block:
    c = loop.design.controller
    gc = Zpk(c.gain, c.zeros, c.poles)
    return Block("controller", Domain.DSP, c.statespace(), lambda: {(0, 0): gc, (1, 1): gc})


def _inner(loop: Loop) -> Block:
    opts = loop.options
    if not opts.configuration.has_inner:
        return _gain("inner", Domain.DSP, np.eye(2), pair("u"), pair("ud"))
    return Block("inner", Domain.DSP, inner_statespace(loop.nominal, opts.inner),
                 lambda: inner_elements(loop.nominal, opts.inner))


def _outer(loop: Loop) -> Block:
    opts = loop.options
    if not opts.configuration.has_outer:
        return _gain("outer", Domain.DSP, np.eye(2), pair("drive"), pair("rate_out"))
    return Block("outer", Domain.DSP,
                 outer_statespace(loop.nominal, opts.outer, opts.outer_damping),
                 lambda: outer_elements(loop.nominal, opts.outer, opts.outer_damping))


@dataclass(frozen=True, eq=False)
class Insertion:
    """An optional block placed on a signal pair of the standard loop: the block that
    produced ``signal`` now drives ``upstream``, and ``block`` maps ``upstream`` (and
    the new external input pairs ``inputs`` it reads, e.g. a disturbance torque or a
    noise source) to ``signal``, so every consumer of ``signal`` sees its output."""

    signal: str
    upstream: str
    block: Block
    inputs: tuple[str, ...] = ()


def _antialias_insertion(loop: Loop) -> Insertion | None:
    """The pick-off anti-alias filter between the pick-off and the ADC, when
    ``[electronics] antialias_hz`` is given."""
    hz = loop.plant.electronics.antialias_hz
    return None if hz is None else Insertion("pos", "pickoff_raw", _antialias(hz))


#: The optional blocks: each a function of the loop returning its :class:`Insertion`,
#: or None when the loop has no such block. A loop with any of them takes the general
#: route (:func:`has_fast_path`).
OPTIONAL_BLOCKS: tuple[Callable[[Loop], Insertion | None], ...] = (_antialias_insertion,)


def _insertions(loop: Loop) -> list[Insertion]:
    return [i for make in OPTIONAL_BLOCKS if (i := make(loop)) is not None]


#: The loop's blocks by exactly what they are built from (:mod:`mesg.memo`): the plant's
#: (and the drive output's, scaled by the true Ka) by the true set and the formulation,
#: the DSP's by the nominal set, the controller and the options. A box search's corners
#: share them: 1,024 corners of the default box are 32 plants and 32 sets of estimates.
_BLOCKS = Memory(512)


def describe(loop: Loop) -> LoopDescription:
    """The loop's blocks and signals (the table in the module docstring), with the
    optional blocks of :data:`OPTIONAL_BLOCKS` that the loop has.

    Parameters
    ----------
    loop : Loop

    Returns
    -------
    LoopDescription
        External inputs :data:`~mesg.loop.INPUTS`, outputs :data:`~mesg.loop.OUTPUTS`.
    """
    c = loop.design.controller
    rotor, pickoff, drive, amplifier, torquer = _BLOCKS.get(
        ("plant", exact_key(loop.plant, loop.options.formulation)),
        lambda: _plant_blocks(loop))
    error, controller, inner, stiffness, command, outer = _BLOCKS.get(
        ("dsp", exact_key(loop.nominal, loop.options, c.gain, c.zeros.dtype.str,
                          c.zeros.size, c.poles.dtype.str, c.poles.size),
         c.zeros.tobytes(), c.poles.tobytes()),
        lambda: _dsp_blocks(loop))
    blocks = (rotor, pickoff, error, controller, inner, drive, stiffness, command,
              amplifier, torquer, outer)
    return insert(LoopDescription(blocks, INPUTS, OUTPUTS), _insertions(loop))


def _plant_blocks(loop: Loop) -> tuple[Block, ...]:
    """The blocks that depend on the true set: rotor, pickoff, drive, amplifier, torquer."""
    plant = loop.plant
    e = plant.electronics
    analog = Domain.ANALOG
    return (Block("rotor", analog, rotor_statespace(plant, loop.options.formulation)),
            _gain("pickoff", analog, e.pickoff_matrix(), pair("theta"), pair("pos")),
            # The rate output Vd = Ka ud is scaled by the true Ka (the amplifier's real
            # gain, as the seed's drive voltage is measured after it), not a nominal value.
            _gain("drive", Domain.DSP, np.diag(e.Ka), pair("ud"), pair("drive")),
            _gain("amplifier", analog, np.diag(e.Ka), pair("dac"), pair("vc")),
            _gain("torquer", analog, np.hstack([-np.diag(e.Kv), np.diag(e.Kn)]),
                  pair("vc") + pair("theta"), pair("torque")))


def _dsp_blocks(loop: Loop) -> tuple[Block, ...]:
    """The blocks the DSP computes from the nominal set, the controller and the options:
    error, controller, inner, stiffness, command, outer."""
    dsp = Domain.DSP
    return (_gain("error", dsp, np.hstack([np.eye(2), -np.eye(2)]),
                  pair("pos") + pair("excite"), pair("err")),
            _controller(loop),
            _inner(loop),
            _gain("stiffness", dsp, np.diag(loop.stiffness_gain), pair("pos"), pair("stiff")),
            _gain("command", dsp, np.hstack([np.eye(2), np.eye(2)]),
                  pair("ud") + pair("stiff"), pair("dac")),
            _outer(loop))


def insert(description: LoopDescription, insertions: Sequence[Insertion]) -> LoopDescription:
    """``description`` with each insertion's block placed on its signal pair, in order:
    the signal's producer now drives ``upstream``, the block maps it (and its new
    external inputs, appended to the description's) to the signal.

    Parameters
    ----------
    description : LoopDescription
    insertions : sequence of Insertion

    Returns
    -------
    LoopDescription
        Same outputs; inputs extended by the insertions' input pairs.

    Raises
    ------
    ConfigurationError
        An insertion on a signal that no block produces.
    """
    blocks, inputs = list(description.blocks), description.inputs
    for insertion in insertions:
        at = next((i for i, b in enumerate(blocks) if pair(insertion.signal)[0]
                   in b.model.outputs), None)
        if at is None:
            raise ConfigurationError(f"insertion of block {insertion.block.name!r} on "
                                     f"{insertion.signal!r}: no block produces that signal")
        blocks[at] = blocks[at].renamed(insertion.signal, insertion.upstream)
        blocks.insert(at + 1, insertion.block)
        inputs += tuple(name for base in insertion.inputs for name in pair(base))
    return LoopDescription(tuple(blocks), inputs, description.outputs)


def has_fast_path(loop: Loop) -> bool:
    """Whether the compiled closed form (:mod:`mesg.loop.frf`) covers ``loop``: true for
    the standard blocks, false when the loop has any of :data:`OPTIONAL_BLOCKS` or a
    non-orthogonal pick-off (the closed form takes Ks diagonal).

    Parameters
    ----------
    loop : Loop

    Returns
    -------
    bool
    """
    return not _insertions(loop) and loop.plant.electronics.pickoff_skew_rad == 0.0
