"""The digital (DSP) implementation of the rebalance loop.

* :mod:`~mesg.digital.discretize` — Tustin, zero-order-hold and matched discretisation
  of the DSP blocks; exact sampling of the analog plant with the DAC's computation delay.
* :mod:`~mesg.digital.model` — the loop as a Lur'e system (linear discrete loop with the
  ADC quantiser and the DAC saturation) and its linear closed loop.
* :mod:`~mesg.digital.frf` — the z-domain frequency response.
* :mod:`~mesg.digital.stability` — discrete poles, verdict, exact sampled-data margins.
* :mod:`~mesg.digital.engine` — the compiled time-domain kernel, single and batched;
  :mod:`~mesg.digital.straight` its C for one loop's non-zero pattern,
  :mod:`~mesg.digital.lanes` the same for a batch, eight members at a time.
* :mod:`~mesg.digital.inputs` — waveforms, CSV rate profiles, the sine fit.
* :mod:`~mesg.digital.simulate` — runs of the loop in time, one or a batch.
* :mod:`~mesg.digital.analyses` — decoupling floor, measuring range, largest
  excitation without saturation.
"""

from mesg.digital.discretize import Method
from mesg.digital.frf import digital_frf
from mesg.digital.model import DigitalOptions, LureSystem, digital_loop

__all__ = ["DigitalOptions", "LureSystem", "Method", "digital_frf", "digital_loop"]
