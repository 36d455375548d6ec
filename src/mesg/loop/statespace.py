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

from mesg.errors import ConfigurationError
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.loop.description import describe, pair
from mesg.lti import StateSpaceBlock

# Signals where the loop's margins are taken (each a pair _x, _y), and what they are;
# any other signal of the description (:attr:`~mesg.loop.description.LoopDescription.pairs`)
# can be broken too.
BREAK_SIGNALS = {
    "dac": "the torquer command: the DAC, where Gc D and the stiffness term meet",
    "controller": "Gc's output, before D",
    "pickoff": "the position pick-off output (the ADC)",
}
_BREAK_SIGNAL_NAMES = {"dac": "dac", "controller": "u", "pickoff": "pos"}


def break_signal(point: str) -> str:
    """The signal pair a break point names: a key of :data:`BREAK_SIGNALS` or a signal
    pair of the loop's description (``err``, ``ud``, ``torque``...)."""
    return _BREAK_SIGNAL_NAMES.get(point, point)


def broken_statespace(loop: Loop, point: str) -> StateSpaceBlock:
    """The loop broken at a named signal: the signal's producer drives ``<s>_loop_x/y``
    (outputs) and its consumers are fed from ``<s>_x/y`` (inputs, followed by the loop's
    own); the return ratio is L = -(first two inputs -> outputs), the closed loop
    (I + L)^-1.

    Parameters
    ----------
    loop : Loop
    point : str
        A key of :data:`BREAK_SIGNALS`, or any signal pair of
        :func:`~mesg.loop.description.describe` (e.g. ``err``, ``ud``, ``torque``).
    """
    description = describe(loop)
    signal = break_signal(point)
    if signal not in description.pairs:
        raise ConfigurationError(f"break point {point!r}: expected one of "
                                 f"{', '.join(BREAK_SIGNALS)} or a signal of the loop: "
                                 f"{', '.join(description.pairs)}")
    broken = description.broken(signal)
    return broken.statespace(outputs=pair(f"{signal}_loop"))


def loop_statespace(loop: Loop) -> StateSpaceBlock:
    """The closed loop as one state space, from the loop's one description
    (:func:`~mesg.loop.description.describe`).

    Parameters
    ----------
    loop : Loop

    Returns
    -------
    StateSpaceBlock
        Inputs :data:`~mesg.loop.INPUTS`, outputs :data:`~mesg.loop.OUTPUTS`, SI units
        (rates in rad/s, voltages in V). States: rotor (4, or 6 in the paper
        formulation), the anti-alias filter when present (4), controller (2 per axis),
        inner decoupler (4, 8 damped), outer decoupler (4 paper, 2 rigid-body).
    """
    return describe(loop).statespace(INPUTS, OUTPUTS)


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
