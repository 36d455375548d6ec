"""The pick-off's optional anti-alias filter: a second-order Butterworth low-pass between
the capacitive pick-off and the ADC (``[electronics] antialias_hz``; the seed gives none).

H(s) = w^2 / (s^2 + sqrt(2) w s + w^2), w = 2 pi antialias_hz, on each axis, unity gain
at DC. It is hardware the designer builds, so the controller design sees it
(:func:`mesg.blocks.controller.decoupled_axis_loop`) and the loop's description places
it on the signal the ADC reads (:mod:`mesg.loop.description`).
"""

from __future__ import annotations

import math

import numpy as np

from mesg.lti import StateSpaceBlock


def antialias_response(s: np.ndarray, hz: float | None) -> np.ndarray:
    """H(s) of the filter at complex ``s`` (rad/s); 1 when ``hz`` is None (no filter).

    Parameters
    ----------
    s : array_like of complex
    hz : float or None
        The corner, Hz.

    Returns
    -------
    ndarray of complex, shaped like ``s``
    """
    s = np.asarray(s, dtype=complex)
    if hz is None:
        return np.ones_like(s)
    w = 2.0 * math.pi * hz
    return w * w / (s * s + math.sqrt(2.0) * w * s + w * w)


def antialias_statespace(hz: float, inputs: tuple[str, str], outputs: tuple[str, str]
                         ) -> StateSpaceBlock:
    """The filter on both axes as a state space, states in volts (each axis's output and
    its derivative over w, so they scale like the signal).

    Parameters
    ----------
    hz : float
        The corner, Hz.
    inputs, outputs : (str, str)
        The x and y signal names.

    Returns
    -------
    StateSpaceBlock
    """
    w = 2.0 * math.pi * hz
    section = np.array([[0.0, w], [-w, -math.sqrt(2.0) * w]])
    A = np.kron(np.eye(2), section)
    B = np.kron(np.eye(2), np.array([[0.0], [w]]))
    C = np.kron(np.eye(2), np.array([[1.0, 0.0]]))
    states = ("antialias.x", "antialias.dx", "antialias.y", "antialias.dy")
    return StateSpaceBlock(A, B, C, np.zeros((2, 2)), inputs, outputs, states)
