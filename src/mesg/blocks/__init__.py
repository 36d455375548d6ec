"""Blocks of the rebalance loop, each in its frequency-response and state-space forms.

* :mod:`~mesg.blocks.rotor` — the spinning rotor in the rigid-body and the paper
  (block-diagram) formulations, and the torquer, pick-off and stiffness compensation
  gains around it.
* :mod:`~mesg.blocks.controller` — the lag-lead controller Gc(s) and its design.
* :mod:`~mesg.blocks.decouplers` — the inner-loop decoupler D(s) (seed Eq. 7) and the
  outer-loop decouplers O(s): the seed's (Eq. 9) and the one exact for the rigid body.

Frequency-response evaluators are compiled scalar functions of s and a packed
parameter vector (:meth:`mesg.params.GyroParams.plant_vector`), so that the loop's
kernel calls them per frequency without temporaries; state-space realisations and
(for the decouplers) SISO element forms serve the interconnection and the DSP.
"""

from mesg.blocks.controller import Controller, ControllerDesign, design_controller
from mesg.blocks.decouplers import InnerDecoupler, OuterDecoupler
from mesg.blocks.rotor import Formulation

__all__ = ["Controller", "ControllerDesign", "Formulation", "InnerDecoupler", "OuterDecoupler",
           "design_controller"]
