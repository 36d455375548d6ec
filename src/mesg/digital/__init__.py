"""The digital (DSP) implementation of the rebalance loop.

* :mod:`~mesg.digital.discretize` — Tustin, zero-order-hold and matched discretisation
  of the DSP blocks; exact sampling of the analog plant with the DAC's computation delay.
* :mod:`~mesg.digital.model` — the loop as a Lur'e system (linear discrete loop with the
  ADC quantiser and the DAC saturation), its z-domain FRF and linear closed loop.
"""

from mesg.digital.discretize import Method
from mesg.digital.model import DigitalOptions, LureSystem, digital_frf, digital_loop

__all__ = ["DigitalOptions", "LureSystem", "Method", "digital_frf", "digital_loop"]
