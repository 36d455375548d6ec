"""The rebalance loop assembled from its blocks.

* :mod:`~mesg.loop.config` — configurations (plain, stiffness, inner, full), the
  formulation, stiffness-compensation ratio and outer decoupler, and the signal names.
* :mod:`~mesg.loop.frf` — exact continuous-time frequency responses, batched over
  frequency, every input to every output.
* :mod:`~mesg.loop.statespace` — one state-space model of the whole interconnection,
  whose poles include the modes the decouplers cancel.
"""

from mesg.loop.config import INPUTS, OUTPUTS, Configuration, Loop, LoopOptions
from mesg.loop.frf import closed_loop_frf, loop_return_ratio
from mesg.loop.statespace import loop_statespace

__all__ = ["INPUTS", "OUTPUTS", "Configuration", "Loop", "LoopOptions", "closed_loop_frf",
           "loop_return_ratio", "loop_statespace"]
