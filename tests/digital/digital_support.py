"""Shared set-up of tests/digital: now tests/support/table1.py (kept for its importers)."""

from support.table1 import (  # noqa: F401
    DAC_LIMIT_V,
    JE,
    JZ,
    KA,
    KN,
    KS,
    KV,
    OMEGA,
    OUTPUTS,
    RANGE_RAD_S,
    RPM,
    SCALE_V_PER_RAD_S,
    C,
    H,
    relative_error,
    table1,
    table1_design,
    table1_loop,
)
