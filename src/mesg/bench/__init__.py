"""The virtual test bench: the seed's electrical verification scheme and rate tables.

* :mod:`~mesg.bench.analyzer` — a swept-sine dynamic signal analyzer modelled on the
  Agilent 35670A, running on the time-domain engine.
* :mod:`~mesg.bench.procedures` — the seed's procedures as named presets (inner- and
  outer-loop verification, closed-loop response, suspension stiffness), a turntable
  and an angular vibration table.
"""

from mesg.bench.analyzer import SweepResult, SweepSettings, swept_sine

__all__ = ["SweepResult", "SweepSettings", "swept_sine"]
