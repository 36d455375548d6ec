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
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.lti import StateSpaceBlock, connect


def _pair(name: str) -> tuple[str, str]:
    return f"{name}_x", f"{name}_y"


def _blocks(loop: Loop, controller_output: str) -> list[StateSpaceBlock]:
    plant, opts = loop.plant, loop.options
    e = plant.electronics
    gain = StateSpaceBlock.gain
    k_stiff = np.diag([ka * kc for ka, kc in zip(e.Ka, loop.stiffness_gain, strict=True)])
    blocks = [
        rotor_statespace(plant, opts.formulation),
        gain(np.diag(e.Ks), _pair("theta"), _pair("pos")),
        gain(np.hstack([np.eye(2), -np.eye(2)]), _pair("pos") + _pair("excite"), _pair("err")),
        _renamed_outputs(loop.design.controller.statespace(), _pair(controller_output)),
        inner_statespace(loop.nominal) if opts.configuration.has_inner
        else gain(np.eye(2), _pair("u"), _pair("ud")),
        gain(np.diag(e.Ka), _pair("ud"), _pair("drive")),
        gain(k_stiff, _pair("pos"), _pair("stiff")),
        gain(np.hstack([np.eye(2), np.eye(2)]), _pair("drive") + _pair("stiff"), _pair("vc")),
        gain(np.hstack([-np.diag(e.Kv), np.diag(e.Kn)]), _pair("vc") + _pair("theta"),
             _pair("torque")),
        outer_statespace(loop.nominal, opts.outer, opts.outer_damping)
        if opts.configuration.has_outer else gain(np.eye(2), _pair("drive"), _pair("rate_out")),
    ]
    return blocks


def _renamed_outputs(block: StateSpaceBlock, outputs: tuple[str, ...]) -> StateSpaceBlock:
    return StateSpaceBlock(block.A, block.B, block.C, block.D, block.inputs, outputs,
                           block.states)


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
    return connect(_blocks(loop, "u"), INPUTS, OUTPUTS)


def return_ratio_statespace(loop: Loop) -> StateSpaceBlock:
    """The loop broken at the controller output: L with inputs u_x/u_y (fed to D)
    and outputs the negated controller output, so that the closed loop is
    (I + L)^-1 — the state-space twin of :func:`mesg.loop.frf.loop_return_ratio`."""
    blocks = _blocks(loop, "u_loop")
    blocks.append(StateSpaceBlock.gain(-np.eye(2), _pair("u_loop"), _pair("l_out")))
    return connect(blocks, _pair("u") + _pair("rate") + _pair("excite"),
                   _pair("l_out"))


def to_control(model: StateSpaceBlock):
    """Export to ``control.StateSpace`` with input, output and state names."""
    import control

    return control.ss(model.A, model.B, model.C, model.D, inputs=list(model.inputs),
                      outputs=list(model.outputs), states=list(model.states))
