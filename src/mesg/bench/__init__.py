"""The virtual test bench: the seed's electrical verification scheme and rate tables.

* :mod:`~mesg.bench.analyzer` — a swept-sine dynamic signal analyzer modelled on the
  Agilent 35670A, running on the time-domain engine.
* :mod:`~mesg.bench.procedures` — the seed's procedures as named presets (inner- and
  outer-loop verification, closed-loop response, suspension stiffness), a turntable
  and an angular vibration table.
* :mod:`~mesg.bench.summaries` — what a sweep, a vibration table and a comparison with
  the model found: error statistics and verdicts, as frozen dataclasses.
"""

from mesg.bench.analyzer import SweepResult, SweepSettings, swept_sine
from mesg.bench.summaries import (
    ErrorStatistics,
    SweepSummary,
    Verdict,
    VibrationVerdict,
    error_statistics,
    summarize_sweep,
    vibration_verdicts,
)

__all__ = ["ErrorStatistics", "SweepResult", "SweepSettings", "SweepSummary", "Verdict",
           "VibrationVerdict", "error_statistics", "summarize_sweep", "swept_sine",
           "vibration_verdicts"]
