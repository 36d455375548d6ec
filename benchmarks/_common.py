"""Helpers shared by the benchmark scripts (run from the repository root)."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import control
import numba
import numpy as np
import scipy

import mesg


def prime_memory(megabytes: int) -> float:
    """Touch ``megabytes`` of fresh memory once and return the seconds it took.

    On a freshly booted VM the first touch of never-used memory costs tens of
    microseconds per page (the host backs it on demand), so the first calls that
    allocate large results can run several times slower than later ones. Touching
    memory up front keeps that one-off cost out of every timing.
    """
    if megabytes <= 0:
        return 0.0
    t0 = time.perf_counter()
    block = np.ones(megabytes * (1 << 20) // 8)
    block.sum()
    del block
    return time.perf_counter() - t0


def environment() -> dict:
    return {"python": platform.python_version(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "numba_threads": numba.get_num_threads(),
            "numpy": np.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
            "control": control.__version__, "mesg": mesg.__version__}


def write_json(path: str | Path, payload: dict) -> None:
    """Write a benchmark's results as JSON, atomically (a temporary beside the target,
    then renamed over it); numpy scalars become floats."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload, indent=2, default=float) + "\n")
    tmp.replace(path)


def best_of(fn, repeats: int = 3, warmup: int = 1):
    """(best wall time, all times, result of the last call) after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), times, result


def difference(theirs: np.ndarray, ours: np.ndarray) -> tuple[float, str]:
    """max over outputs of max_k |theirs - ours| / max_k |ours| (absolute where an
    output is identically zero), and the worst output's name (of the engine's recorded
    outputs, mesg.digital.model.Y_NAMES)."""
    from mesg.digital.model import Y_NAMES

    scale = np.abs(ours).max(axis=0)
    diff = np.abs(theirs - ours).max(axis=0)
    rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), diff)
    if not np.all(np.isfinite(rel)):
        return float("inf"), "non-finite"
    worst = int(np.argmax(rel))
    return float(rel[worst]), Y_NAMES[worst]


#: The ELLPACK single run's rate when issue 11 was filed (its text: 5.3 M steps/s,
#: 178-204 ns/step). This VM's speed changes by up to 6x from day to day; that kernel,
#: unchanged since, is the yardstick the engine's absolute rates are scaled by to compare
#: with the issue's figures (printed beside the rate measured, never instead of it;
#: bench_sweep.py and bench_reproduce.py compare with the issue's tree in one run).
ISSUE_ELLPACK_STEPS_PER_S = 5.3e6

