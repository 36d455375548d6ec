"""JSON that is JSON: NaN and infinities (undefined results) become null.

Python's json writes NaN/Infinity by default, which strict parsers (browsers,
jq, most languages) reject. Every JSON file and JSON output of mesg goes through
:func:`dumps`.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def strict(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, recursively."""
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [strict(v) for v in value]
    return value


def dumps(document: Any) -> str:
    """Indented strict JSON text with a final newline."""
    return json.dumps(strict(document), indent=1, allow_nan=False) + "\n"
