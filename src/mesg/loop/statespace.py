"""One state-space model of the whole loop interconnection.

Every block keeps its own states — the rotor, both axes' controllers, the inner
decoupler's integrators and the outer decoupler's filter — so the closed loop's
eigenvalues include the modes that the decouplers cancel in the input-output
responses (the rotor's nutation and precession hidden behind D's zeros). Stability is
judged from these, never from a transfer function.

States are named ``block.state``; the model exports to ``control.StateSpace`` with
its signal names (:func:`to_control`).
"""

from __future__ import annotations

import numpy as np

from mesg.blocks.decouplers import inner_statespace, outer_statespace
from mesg.blocks.rotor import rotor_statespace
from mesg.errors import ConfigurationError
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.lti import StateSpaceBlock, connect


def _pair(name: str) -> tuple[str, str]:
    return f"{name}_x", f"{name}_y"


# Signals where the loop can be broken (each a pair _x, _y), and what they are.
BREAK_SIGNALS = {
    "dac": "the torquer command: the DAC, where Gc D and the stiffness term meet",
    "controller": "Gc's output, before D",
    "pickoff": "the position pick-off output (the ADC)",
}
_BREAK_SIGNAL_NAMES = {"dac": "dac", "controller": "u", "pickoff": "pos"}


def _blocks(loop: Loop) -> list[StateSpaceBlock]:
    """The loop's blocks joined by named signals: theta -> pos (pick-off) -> err -> u (Gc)
    -> ud (D) -> dac = ud + stiff (the DSP's output, stiff = k Kc pos) -> vc = Ka dac
    (amplifier) -> torque; drive = Ka ud is the rate output before O."""
    plant, opts = loop.plant, loop.options
    e = plant.electronics
    gain = StateSpaceBlock.gain
    return [
        rotor_statespace(plant, opts.formulation),
        gain(np.diag(e.Ks), _pair("theta"), _pair("pos")),
        gain(np.hstack([np.eye(2), -np.eye(2)]), _pair("pos") + _pair("excite"), _pair("err")),
        loop.design.controller.statespace(),
        inner_statespace(loop.nominal, opts.inner) if opts.configuration.has_inner
        else gain(np.eye(2), _pair("u"), _pair("ud")),
        gain(np.diag(e.Ka), _pair("ud"), _pair("drive")),
        gain(np.diag(loop.stiffness_gain), _pair("pos"), _pair("stiff")),
        gain(np.hstack([np.eye(2), np.eye(2)]), _pair("ud") + _pair("stiff"), _pair("dac")),
        gain(np.diag(e.Ka), _pair("dac"), _pair("vc")),
        gain(np.hstack([-np.diag(e.Kv), np.diag(e.Kn)]), _pair("vc") + _pair("theta"),
             _pair("torque")),
        outer_statespace(loop.nominal, opts.outer, opts.outer_damping)
        if opts.configuration.has_outer else gain(np.eye(2), _pair("drive"), _pair("rate_out")),
    ]


def _renamed_outputs(block: StateSpaceBlock, old: str, new: str) -> StateSpaceBlock:
    outputs = tuple(new + name[len(old):] if name in _pair(old) else name
                    for name in block.outputs)
    return StateSpaceBlock(block.A, block.B, block.C, block.D, block.inputs, outputs,
                           block.states)


def broken_statespace(loop: Loop, point: str) -> StateSpaceBlock:
    """The loop broken at a named signal: the signal's producer drives ``<s>_loop_x/y``
    (outputs) and its consumers are fed from ``<s>_x/y`` (inputs); the return ratio is
    L = -(inputs -> outputs), the closed loop (I + L)^-1.

    Parameters
    ----------
    loop : Loop
    point : str
        A key of :data:`BREAK_SIGNALS`.
    """
    if point not in BREAK_SIGNALS:
        raise ConfigurationError(f"break point {point!r}: expected one of "
                                 f"{', '.join(BREAK_SIGNALS)}")
    signal = _BREAK_SIGNAL_NAMES[point]
    blocks = [_renamed_outputs(b, signal, f"{signal}_loop") if set(_pair(signal))
              & set(b.outputs) else b for b in _blocks(loop)]
    return connect(blocks, _pair(signal) + _pair("rate") + _pair("excite"),
                   _pair(f"{signal}_loop"))


def loop_statespace(loop: Loop) -> StateSpaceBlock:
    """The closed loop as one state space.

    Parameters
    ----------
    loop : Loop

    Returns
    -------
    StateSpaceBlock
        Inputs :data:`~mesg.loop.INPUTS`, outputs :data:`~mesg.loop.OUTPUTS`, SI units
        (rates in rad/s, voltages in V). States: rotor (4, or 6 in the paper
        formulation), controller (2 per axis), inner decoupler (4), outer decoupler
        (4 paper, 2 rigid-body).
    """
    return connect(_blocks(loop), INPUTS, OUTPUTS)


def return_ratio_statespace(loop: Loop) -> StateSpaceBlock:
    """The loop broken at the controller output: L with inputs u_x/u_y (fed to D)
    and outputs the negated controller output, so that the closed loop is
    (I + L)^-1 — the state-space twin of :func:`mesg.loop.frf.loop_return_ratio`."""
    broken = broken_statespace(loop, "controller")
    return StateSpaceBlock(broken.A, broken.B, -broken.C, -broken.D, broken.inputs,
                           ("l_out_x", "l_out_y"), broken.states)


def to_control(model: StateSpaceBlock):
    """Export to ``control.StateSpace`` with input, output and state names."""
    import control

    return control.ss(model.A, model.B, model.C, model.D, inputs=list(model.inputs),
                      outputs=list(model.outputs), states=list(model.states))
