"""How much memory (and time) a job will take, estimated before it runs.

A job that would exhaust the machine is refused before anything is computed or
written: each estimator below returns a :class:`MemoryEstimate` of the peak resident
memory of the whole process (the interpreter and its libraries included, about
:data:`BASE_BYTES`) and of the run time, and :func:`require_within` raises a
:class:`~mesg.errors.ResourceError` whose one-line message holds the estimate, the limit
and how to raise it, when the estimate exceeds the limit.

The default limit (:func:`default_limit`) is 4 GiB, or half the physical memory when
that is less: large enough for every analysis at its defaults and for runs many times
longer than the seed's, small enough that a mistyped argument (``--points 10000000``,
``--f-min 1e-6``) is refused at once instead of pushing a shared machine into swap or
the out-of-memory killer. The command line's ``--max-memory SIZE`` raises or lowers it
(:func:`parse_size`).

The estimates are linear models of the arrays each job allocates, with constants
measured on the jobs themselves (peak RSS of a child process, ``getrusage``), and are
meant to be right within a factor of about 2 (``tests/test_resources.py`` checks that).
Times are for one core of a current x86 machine and are only indicative.

Streamed outputs (``mesg simulate --out run.csv``, :func:`estimate_simulation` with
``streamed=True``) hold one chunk at a time, so their estimate does not grow with the
run's length.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass

from mesg.errors import ConfigurationError, ResourceError

KIB, MIB, GIB, TIB = 1 << 10, 1 << 20, 1 << 30, 1 << 40

#: The default limit's ceiling: 4 GiB.
DEFAULT_LIMIT_BYTES = 4 * GIB

#: Peak RSS of a mesg process before its job's arrays: interpreter, numpy, scipy,
#: numba's compiled kernels (measured: 180 to 220 MiB).
BASE_BYTES = 200 * MIB

#: Samples a streamed time run holds at once (see :func:`mesg.digital.simulate.simulate_chunks`).
STREAM_CHUNK_STEPS = 1 << 15

# Bytes per unit of each job, measured (peak RSS over BASE_BYTES, divided by the units).
_SIM_ARRAYS_PER_SAMPLE = 270      # a run in memory: inputs, outputs, time, NPZ buffer
_SIM_PLOT_PER_SAMPLE = 200        # matplotlib's paths of 8 curves
_SIM_STREAM_PER_SAMPLE = 600      # one chunk: inputs, outputs, its columns
_FRF_PER_POINT = {"csv": 2600, "json": 8600}  # data, columns, the whole text
_SOLVE_COPIES = 3                 # (chunk, n, n) complex: zI - A, LAPACK's copy, work
_DIGITAL_FRF_CHUNK = 512          # frequencies per solve in mesg.digital.frf
_SWEEP_PER_SAMPLE_BASE = 210      # one sweep point: inputs, outputs, time, fits
_SWEEP_PER_SAMPLE_OUTPUT = 5      # each output's least-squares fit (views, mostly)

# Seconds per unit (one core, indicative).
_SIM_SECONDS_PER_SAMPLE = {"npz": 3e-6, "csv": 2.5e-5}
_FRF_SECONDS_PER_POINT = {"csv": 8e-5, "json": 1.3e-4}
_SWEEP_SECONDS_PER_SAMPLE = 1e-6
_SOLVE_SECONDS_PER_N3 = 5e-10     # one complex n x n solve, per n^3 (and the margins' search)


@dataclass(frozen=True)
class MemoryEstimate:
    """The estimated peak memory and run time of one job.

    Attributes
    ----------
    job : str
        What the job is and what makes it large, for the message ("a run of 50000000
        samples held in memory for NPZ").
    bytes : int
        Peak resident memory of the whole process, bytes (:data:`BASE_BYTES` included).
    seconds : float or None
        Indicative run time, s (None: not estimated).
    hint : str
        How to make the job smaller, for the message ("" for none).
    """

    job: str
    bytes: int
    seconds: float | None = None
    hint: str = ""

    def describe(self) -> str:
        """``about 28 GiB of memory (and about 20 min)``."""
        text = f"about {format_size(self.bytes)} of memory"
        if self.seconds is not None and self.seconds >= 60:
            text += f" and about {format_duration(self.seconds)}"
        return text


def format_size(size: float) -> str:
    """``size`` bytes in binary units, 3 significant digits: ``4 GiB``, ``512 MiB``."""
    if size >= 1 << 62:
        return "more than 4 EiB"
    for unit, scale in (("TiB", TIB), ("GiB", GIB), ("MiB", MIB), ("KiB", KIB)):
        if size >= scale:
            return f"{size / scale:.3g} {unit}"
    return f"{size:.0f} B"


def format_duration(seconds: float) -> str:
    """``seconds`` as ``40 s``, ``25 min``, ``3.2 h``, ``12 days`` or ``3e+04 years``."""
    if not math.isfinite(seconds):
        return "forever"
    for unit, scale in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if seconds >= 2 * scale if unit in ("years", "days") else seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds:.2g} s"


_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(i?[bB])?\s*$")


def parse_size(text: str, option: str = "--max-memory") -> int:
    """A memory size: a number of bytes, or a number with a binary suffix K, M, G or T
    (``KiB``, ``MB``, ... alike: all are powers of 1024), e.g. ``4G``, ``512M``,
    ``1.5GiB``, ``1073741824``.

    Raises
    ------
    ConfigurationError
        Not a size, or a size below 1 MiB (no job fits in less), naming ``option``.
    """
    match = _SIZE.match(str(text))
    if not match:
        raise ConfigurationError(f"{option} {text!r}: expected a size such as 4G, 512M or 1.5GiB "
                            "(K, M, G, T: powers of 1024; no suffix: bytes)")
    scale = {"": 1, "k": KIB, "m": MIB, "g": GIB, "t": TIB}[match.group(2).lower()]
    value = float(match.group(1)) * scale
    if not (math.isfinite(value) and value >= MIB):
        raise ConfigurationError(f"{option} {text!r}: expected at least 1M")
    return int(value)


def physical_memory() -> int | None:
    """The machine's physical memory, bytes (None where the system does not say)."""
    try:
        pages, page = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
    return pages * page if pages > 0 and page > 0 else None


def default_limit() -> int:
    """:data:`DEFAULT_LIMIT_BYTES` (4 GiB), or half the physical memory when less."""
    physical = physical_memory()
    return DEFAULT_LIMIT_BYTES if physical is None else min(DEFAULT_LIMIT_BYTES,
                                                            physical // 2)


def require_within(estimate: MemoryEstimate, limit: int | None = None) -> MemoryEstimate:
    """``estimate`` unchanged when it is within ``limit`` bytes (default:
    :func:`default_limit`).

    Raises
    ------
    ResourceError
        One line: the job, its estimate, the limit, how to raise it (and the hint).
    """
    limit = default_limit() if limit is None else int(limit)
    if estimate.bytes <= limit:
        return estimate
    hint = f"; or {estimate.hint}" if estimate.hint else ""
    raise ResourceError(f"{estimate.job} needs {estimate.describe()}, over the memory limit "
                        f"of {format_size(limit)}; raise the limit with --max-memory "
                        f"{_round_up(estimate.bytes)}{hint}", estimate=estimate, limit=limit)


def _round_up(size: int) -> str:
    """A --max-memory value just above ``size``: ``29G``, ``600M``, ``3T``."""
    for suffix, scale in (("T", TIB), ("G", GIB)):
        if size >= 2 * scale or suffix == "G" and size >= GIB:
            return f"{math.ceil(size / scale)}{suffix}"
    return f"{math.ceil(size / MIB)}M"


# --------------------------------------------------------------------------------------
# Estimators, one per large job
# --------------------------------------------------------------------------------------

def estimate_simulation(steps: int, *, output: str = "npz", streamed: bool = False,
                        plot: bool = False) -> MemoryEstimate:
    """A time run of ``steps`` samples written as ``output`` ("csv" or "npz").

    ``streamed``: simulated and written in chunks (CSV without a plot): bounded,
    whatever ``steps``. Otherwise the whole run is held (and ``plot`` adds the figure's
    paths).
    """
    output = output.lower()
    seconds = steps * _SIM_SECONDS_PER_SAMPLE["csv" if output == "csv" else "npz"]
    if streamed:
        return MemoryEstimate(f"a run of {steps} samples streamed to {output.upper()} in "
                              f"chunks of {STREAM_CHUNK_STEPS}",
                              BASE_BYTES + STREAM_CHUNK_STEPS * _SIM_STREAM_PER_SAMPLE,
                              seconds)
    # a CSV written from memory goes out in blocks of rows: no whole text
    per = _SIM_ARRAYS_PER_SAMPLE + (_SIM_PLOT_PER_SAMPLE if plot else 0)
    held = "and plotted" if plot else f"for {output.upper()}"
    hint = ("write CSV without --plot (streamed in bounded memory), or shorten --duration-s"
            if plot or output != "csv" else "shorten --duration-s")
    return MemoryEstimate(f"a run of {steps} samples held in memory {held}",
                          BASE_BYTES + steps * per, seconds, hint)


def estimate_frf(points: int, *, fmt: str = "csv", n_states: int | None = None,
                 digital: bool = False) -> MemoryEstimate:
    """An FRF of every input to every output at ``points`` frequencies, as ``fmt``
    ("csv" or "json") text; ``digital`` with the loop's ``n_states`` adds the z-domain
    solve (:data:`_DIGITAL_FRF_CHUNK` frequencies of (n, n) complex at a time)."""
    fmt = fmt.lower()
    size = BASE_BYTES + points * _FRF_PER_POINT.get(fmt, _FRF_PER_POINT["json"])
    seconds = points * _FRF_SECONDS_PER_POINT.get(fmt, _FRF_SECONDS_PER_POINT["json"])
    if digital and n_states:
        size += _solve_bytes(min(points, _DIGITAL_FRF_CHUNK), n_states)
        seconds += points * n_states ** 3 * _SOLVE_SECONDS_PER_N3
    return MemoryEstimate(f"an FRF at {points} frequencies as {fmt.upper()}", size, seconds,
                          "lower --points")


def estimate_digital_stability(n_states: int, points: int = 4000) -> MemoryEstimate:
    """``stability --domain digital`` of a loop whose DSP model has ``n_states`` states:
    the sampled-data margins solve (zI - A) x = B at :data:`_DIGITAL_FRF_CHUNK`
    frequencies at a time, each an (n, n) complex matrix, over ``points`` frequencies
    per axis and for the disk margin."""
    size = BASE_BYTES + _solve_bytes(min(points, _DIGITAL_FRF_CHUNK), n_states) \
        + n_states * n_states * 16 * 8  # eigenvectors and the labelling of the poles
    seconds = 4 * points * n_states ** 3 * _SOLVE_SECONDS_PER_N3
    return MemoryEstimate(f"the sampled-data margins of a DSP model of {n_states} states",
                          size, seconds, "lower the order of the controller")


def digital_states(loop, options) -> int | None:
    """The number of states of ``loop``'s DSP model (the size of the z-domain solves),
    None for the continuous domain (``options`` None); building it is cheap (a few
    dense matrices), unlike what is then done with it."""
    if options is None:
        return None
    import warnings

    from mesg.digital.model import digital_loop

    with warnings.catch_warnings():  # the job itself warns, if it runs
        warnings.simplefilter("ignore")
        return int(digital_loop(loop, options).A.shape[0])


def _solve_bytes(chunk: int, n: int) -> int:
    return _SOLVE_COPIES * chunk * n * n * 16


def sweep_point_samples(frequencies_hz: Sequence[float], sample_rate_hz: float, *,
                        settle_cycles: float, integrate_cycles: float,
                        settle_min_s: float = 0.0, integrate_min_s: float = 0.0,
                        blocks: int = 8) -> list[float]:
    """Samples simulated at each point of a swept sine (settle + integration), as the
    analyzer counts them (:func:`mesg.bench.analyzer.swept_sine`); floats, so that an
    absurd sweep is counted without overflow."""
    import numpy as np

    f = np.asarray(frequencies_hz, dtype=float)
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # inf: too long
        settle = np.maximum(1.0, np.round(np.maximum(settle_cycles / f, settle_min_s)
                                          * sample_rate_hz))
        integrate = np.maximum(4.0 * blocks, np.round(np.maximum(integrate_cycles / f,
                                                                 integrate_min_s)
                                                      * sample_rate_hz))
        return [float(v) for v in settle + integrate]


def estimate_sweep(frequencies_hz: Sequence[float], sample_rate_hz: float, *,
                   settle_cycles: float, integrate_cycles: float, outputs: int,
                   settle_min_s: float = 0.0, integrate_min_s: float = 0.0,
                   blocks: int = 8) -> MemoryEstimate:
    """A swept sine: each point is simulated whole (settle and integration), so the
    peak is that of the longest point (the lowest frequency); the time is that of all
    the samples."""
    counts = sweep_point_samples(frequencies_hz, sample_rate_hz, settle_cycles=settle_cycles,
                                 integrate_cycles=integrate_cycles, settle_min_s=settle_min_s,
                                 integrate_min_s=integrate_min_s, blocks=blocks)
    longest, total = max(counts), math.fsum(counts) if all(map(math.isfinite, counts)) \
        else math.inf
    per = _SWEEP_PER_SAMPLE_BASE + outputs * _SWEEP_PER_SAMPLE_OUTPUT
    size = BASE_BYTES + longest * per
    return MemoryEstimate(
        f"a sweep whose longest point ({min(frequencies_hz):g} Hz) simulates {longest:.3g} "
        f"samples", int(min(size, 2.0 ** 62)), total * _SWEEP_SECONDS_PER_SAMPLE,
        "raise --f-min or lower --settle-cycles/--integrate-cycles")
