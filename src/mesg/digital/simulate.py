"""Time-domain simulation of the digital loop, one run or a batch.

:func:`simulate` turns waveforms on the loop's inputs into the sample-by-sample input
array of the Lur'e system, runs the compiled engine and returns every signal of
DESIGN §1 plus the DAC output and a saturation flag per sample, and when the rotor's
rim first touched the electrodes (with ``[rotor] gap_m`` and ``radius_m``; found from
the recorded signals after the run). :func:`simulate_batch` does the same for many
loops (e.g. a Monte-Carlo population of parameter sets) in one call, parallel over the
cores, with results equal to one-at-a-time runs. :func:`simulate_runs` runs one loop
under several sets of stimuli in one batch (a turntable's rates), bitwise as
successive :func:`simulate` calls. :func:`simulate_chunks` runs one loop in
consecutive chunks of samples, continuing each from the previous one's final state,
so that a run of any length is produced (and written, :func:`mesg.io.run.stream_run_csv`)
in bounded memory; its chunks put together equal :func:`simulate`'s result bit for bit.

Pick-off noise is white, drawn from an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mesg.digital.engine import pack, run
from mesg.digital.inputs import Waveform, check_stimuli
from mesg.digital.model import (
    W_COLUMNS,
    W_NAMES,
    W_NOISE,
    Y_NAMES,
    DigitalOptions,
    LureSystem,
    digital_loop,
)
from mesg.errors import ArgumentTypeError, ConfigurationError
from mesg.loop.config import INPUTS, Loop

MAX_STEPS = 50_000_000
#: Samples per chunk of :func:`simulate_chunks` (a few MB of arrays).
CHUNK_STEPS = 1 << 15


@dataclass(frozen=True)
class SimulationResult:
    """Samples of one run.

    Attributes
    ----------
    time_s : ndarray, shape (n,)
    signals : dict of str to ndarray
        Inputs (rate in rad/s, excitation in V) and outputs (:data:`Y_NAMES`, V).
    saturated : ndarray of bool, shape (n,)
        The DAC clipped at that sample.
    lost_at_s : float or None
        When the position reading left the ADC range (rotor at its stops; outputs
        are NaN from there), None if it never did.
    contact_at_s : float or None
        The first sample where the rotor's rim touched the electrodes, radius |theta|
        >= gap on either axis (theta = pos / Ks of the true plant; the run goes on as
        the linear model, flagged), None if it never did or the plant gives no
        ``gap_m``/``radius_m``.
    contact_tilt_rad : float or None
        |theta| at that sample, larger axis, rad.
    max_tilt_rad : float or None
        The contact tilt gap / radius checked against, rad (None: no check).
    """

    time_s: np.ndarray
    signals: dict[str, np.ndarray]
    saturated: np.ndarray
    lost_at_s: float | None = None
    contact_at_s: float | None = None
    contact_tilt_rad: float | None = None
    max_tilt_rad: float | None = None

    @property
    def any_saturated(self) -> bool:
        return bool(self.saturated.any())

    @property
    def contact(self) -> bool:
        """True when the rotor touched the electrodes during the run."""
        return self.contact_at_s is not None


def simulation_steps(loop: Loop, duration_s: float) -> tuple[int, float]:
    """The number of samples of a run of ``duration_s`` and the sample period, s.

    Raises
    ------
    ConfigurationError
        A duration that is not finite and > 0, or of more than :data:`MAX_STEPS` samples.
    """
    return _steps(loop, duration_s)


def _check_call(function: str, loop: Loop, stimuli: Mapping[str, Waveform],
                initial_tilt_rad: tuple[float, float] = (0.0, 0.0)) -> None:
    """The argument checks every simulation entry point makes before it builds anything:
    a Loop, stimuli of waveforms below the Nyquist frequency, a finite initial tilt."""
    if not isinstance(loop, Loop):
        raise ArgumentTypeError(f"{function}: loop = {loop!r}: expected a mesg.Loop")
    from mesg.loop.description import describe

    check_stimuli(stimuli, loop.plant.electronics.sample_rate_hz, function,
                  describe(loop).inputs)
    try:
        tilt = tuple(float(v) for v in initial_tilt_rad)
    except (TypeError, ValueError):
        raise ArgumentTypeError(f"{function}: initial_tilt_rad = {initial_tilt_rad!r}: "
                                "expected two numbers (x, y), rad") from None
    if len(tilt) != 2 or not all(math.isfinite(v) for v in tilt):
        raise ConfigurationError(f"{function}: initial_tilt_rad = {initial_tilt_rad!r}: "
                                 "expected two finite numbers (x, y), rad")


def _steps(loop: Loop, duration_s: float) -> tuple[int, float]:
    T = loop.plant.electronics.sample_period_s
    if not (isinstance(duration_s, int | float) and math.isfinite(duration_s)
            and duration_s > 0):
        raise ConfigurationError(f"duration {duration_s!r} s: expected a finite value > 0")
    if duration_s / T > MAX_STEPS + 0.5:  # before int(): 1e308 / T is not an int
        raise ConfigurationError(f"duration {duration_s:g} s is more than {MAX_STEPS} "
                                 "samples; allowed 1 to that")
    steps = int(round(duration_s / T))
    if steps < 1 or steps > MAX_STEPS:
        raise ConfigurationError(f"duration {duration_s:g} s is {steps} samples; allowed 1 to "
                                 f"{MAX_STEPS}")
    return steps, T


def input_array(stimuli: Mapping[str, Waveform], steps: int, period_s: float,
                noise_sigma: float = 0.0, rng: np.random.Generator | None = None,
                start: int = 0, system: LureSystem | None = None) -> np.ndarray:
    """The (steps, len(w)) input array for the Lur'e system, from sample ``start`` on
    (the samples of a whole run, taken ``steps`` at a time, give the same array).

    ``system`` gives the input layout (:attr:`LureSystem.inputs`, with the inputs an
    optional block adds); without it, the standard :data:`W_NAMES`.
    """
    layout = W_NAMES if system is None else system.inputs
    columns = {}
    for name in stimuli:
        if system is None:
            if name not in INPUTS:
                raise ConfigurationError(f"input {name!r}: expected one of "
                                         f"{', '.join(INPUTS)}")
            columns[name] = W_COLUMNS[name]
        else:
            columns[name] = system.input_columns(name)
    t = np.arange(start, start + steps + 1) * period_s
    w = np.zeros((steps, len(layout)))
    for name, waveform in stimuli.items():
        values = waveform.values(t)
        for offset, column in enumerate(columns[name]):
            w[:, column] = values[offset:offset + steps]
    if noise_sigma > 0:
        if rng is None:
            raise ConfigurationError("pick-off noise needs a numpy.random.Generator (rng=)")
        w[:, list(W_NOISE)] = rng.normal(0.0, noise_sigma, size=(steps, 2))
    return w


def initial_state(system: LureSystem, tilt_rad: tuple[float, float]) -> np.ndarray:
    """State with the rotor tilted by ``tilt_rad`` relative to the case, at rest."""
    x0 = np.zeros(system.A.shape[0])
    for axis, value in zip("xy", tilt_rad, strict=True):
        name = f"rotor.theta_{axis}"
        x0[system.states.index(name)] = value
    return x0


def first_contact(loop: Loop, pos: np.ndarray) -> tuple[int, float] | None:
    """The first sample where the rotor's rim touches the electrodes.

    Parameters
    ----------
    loop : Loop
        Its true plant gives Ks and the geometry (``[rotor] gap_m``, ``radius_m``).
    pos : ndarray, shape (n, 2)
        pos_x and pos_y (Ks theta of the true plant), V; NaN samples never touch.

    Returns
    -------
    (int, float) or None
        The sample index and |theta| there (larger axis, rad), where radius |theta| >=
        gap on either axis first; None when that never happens or without the geometry.
    """
    rotor = loop.plant.rotor
    if rotor.gap_m is None or rotor.radius_m is None:
        return None
    tilt = np.abs(np.asarray(pos, dtype=float)) / np.asarray(loop.plant.electronics.Ks)
    with np.errstate(invalid="ignore"):
        touching = np.any(rotor.radius_m * tilt >= rotor.gap_m, axis=1)
    if not touching.any():
        return None
    index = int(np.argmax(touching))
    return index, float(np.nanmax(tilt[index]))


def _result(loop: Loop, y: np.ndarray, saturated: np.ndarray, lost: int, w: np.ndarray,
            period_s: float) -> SimulationResult:
    signals = {name: y[:, i] for i, name in enumerate(Y_NAMES)}
    for name in INPUTS:
        signals[name] = w[:, W_COLUMNS[name][0]]
    touched = first_contact(loop, np.column_stack([signals["pos_x"], signals["pos_y"]]))
    return SimulationResult(np.arange(y.shape[0]) * period_s, signals, saturated,
                            None if lost < 0 else lost * period_s,
                            contact_at_s=None if touched is None else touched[0] * period_s,
                            contact_tilt_rad=None if touched is None else touched[1],
                            max_tilt_rad=loop.plant.rotor.max_tilt_rad)


def simulate(loop: Loop, duration_s: float, stimuli: Mapping[str, Waveform], *,
             options: DigitalOptions | None = None,
             initial_tilt_rad: tuple[float, float] = (0.0, 0.0),
             rng: np.random.Generator | None = None) -> SimulationResult:
    """Run the digital loop for ``duration_s``.

    Parameters
    ----------
    loop : Loop
    duration_s : float
    stimuli : mapping of input name to Waveform
        Any of rate_x, rate_y (rad/s), excite_x, excite_y (V).
    options : DigitalOptions, optional
        Discretisation, ADC quantisation and pick-off noise.
    initial_tilt_rad : (float, float)
        Rotor tilt relative to the case at t = 0.
    rng : numpy.random.Generator, optional
        Required when the options ask for noise.

    Returns
    -------
    SimulationResult
    """
    _check_call("simulate", loop, stimuli, initial_tilt_rad)
    system = digital_loop(loop, options or DigitalOptions())
    steps, T = _steps(loop, duration_s)
    w = input_array(stimuli, steps, T, system.noise_sigma, rng, system=system)
    y, saturated, lost = run(pack([system]), w[None],
                             initial_state(system, initial_tilt_rad)[None])
    return _result(loop, y[0], saturated[0], int(lost[0]), w, T)


def simulate_batch(loops: Sequence[Loop], duration_s: float, stimuli: Mapping[str, Waveform],
                   *, options: DigitalOptions | None = None,
                   rng: np.random.Generator | None = None) -> list[SimulationResult]:
    """:func:`simulate` for many loops of the same configuration at once, in parallel.

    Each loop gets the same stimuli; noise (if any) is drawn per loop in order from
    ``rng``, exactly as successive :func:`simulate` calls with the same generator would.
    """
    if not loops:
        return []
    for loop in loops:
        _check_call("simulate_batch", loop, stimuli)
    systems = [digital_loop(loop, options or DigitalOptions()) for loop in loops]
    steps, T = _steps(loops[0], duration_s)
    periods = {loop.plant.electronics.sample_period_s for loop in loops}
    if len(periods) != 1:
        raise ConfigurationError("a batch needs one sample rate for all loops")
    ws = np.stack([input_array(stimuli, steps, T, s.noise_sigma, rng, system=s)
                   for s in systems])
    y, saturated, lost = run(pack(systems), ws,
                             np.zeros((len(systems), systems[0].A.shape[0])))
    return [_result(loops[i], y[i], saturated[i], int(lost[i]), ws[i], T)
            for i in range(len(systems))]


def simulate_runs(loop: Loop, duration_s: float,
                  stimuli: Sequence[Mapping[str, Waveform]], *,
                  options: DigitalOptions | None = None,
                  rng: np.random.Generator | None = None) -> list[SimulationResult]:
    """:func:`simulate` of one loop under several sets of stimuli at once — a
    turntable's rates, a family of test signals — as one batch (lane blocks of
    :mod:`mesg.digital.lanes`, on the cores).

    Each result equals ``simulate(loop, duration_s, stimuli[i], options=options,
    rng=rng)`` bit for bit, called in order: noise (if any) is drawn run after run from
    ``rng``. All runs are held in memory at once (inputs and outputs, 16 doubles a
    sample and run).

    Parameters
    ----------
    loop, duration_s, options, rng
        As :func:`simulate` (the runs start at rest).
    stimuli : sequence of mappings of input name to Waveform
        One mapping per run.

    Returns
    -------
    list of SimulationResult
        One per run, in order.
    """
    if isinstance(stimuli, Mapping | str) or not isinstance(stimuli, Sequence):
        raise ArgumentTypeError(f"simulate_runs: stimuli = {type(stimuli).__name__}: "
                                "expected a sequence of mappings, one per run")
    for each in stimuli or [{}]:
        _check_call("simulate_runs", loop, each)
    if not stimuli:
        return []
    system = digital_loop(loop, options or DigitalOptions())
    steps, T = _steps(loop, duration_s)
    ws = np.stack([input_array(each, steps, T, system.noise_sigma, rng, system=system)
                   for each in stimuli])
    x0 = np.repeat(initial_state(system, (0.0, 0.0))[None], len(stimuli), axis=0)
    y, saturated, lost = run(pack([system] * len(stimuli)), ws, x0)
    return [_result(loop, y[i], saturated[i], int(lost[i]), ws[i], T)
            for i in range(len(stimuli))]


@dataclass(frozen=True)
class SimulationChunk:
    """Consecutive samples of a run (:func:`simulate_chunks`).

    Attributes
    ----------
    start : int
        Index of its first sample in the run.
    time_s : ndarray, shape (n,)
    signals : dict of str to ndarray
        As :attr:`SimulationResult.signals`, for these samples.
    saturated : ndarray of bool, shape (n,)
    held : int
        Its first ``held`` samples have outputs; from there the rotor is lost (outputs
        NaN), ``held == n`` when it is not.
    lost_index : int or None
        The run's first sample without outputs, once the rotor is lost (in this chunk
        or an earlier one); None while it is held.
    contact : (int, float) or None
        The run's first contact (sample index, tilt, :func:`first_contact`), once it
        happened (in this chunk or an earlier one).
    """

    start: int
    time_s: np.ndarray
    signals: dict[str, np.ndarray]
    saturated: np.ndarray
    held: int
    lost_index: int | None = None
    contact: tuple[int, float] | None = None


def simulate_chunks(loop: Loop, duration_s: float, stimuli: Mapping[str, Waveform], *,
                    options: DigitalOptions | None = None,
                    initial_tilt_rad: tuple[float, float] = (0.0, 0.0),
                    rng: np.random.Generator | None = None,
                    chunk_steps: int = CHUNK_STEPS) -> Iterator[SimulationChunk]:
    """:func:`simulate`, as consecutive chunks of at most ``chunk_steps`` samples.

    Each chunk continues from the state the previous one ended in (the engine's
    ``final_state``), its inputs are the whole run's (the same waveform values, the
    same noise draws in the same order), so the chunks put together equal
    :func:`simulate`'s result bit for bit while only one chunk is held at a time.
    Once the rotor is lost, the remaining chunks carry NaN outputs without running
    the engine, as :func:`simulate` does.

    Parameters
    ----------
    loop, duration_s, stimuli, options, initial_tilt_rad, rng
        As :func:`simulate`.
    chunk_steps : int
        Samples per chunk, >= 1.

    Yields
    ------
    SimulationChunk
    """
    if not (isinstance(chunk_steps, int) and chunk_steps >= 1):
        raise ConfigurationError(f"chunk_steps = {chunk_steps!r}: expected an integer >= 1")
    _check_call("simulate_chunks", loop, stimuli, initial_tilt_rad)
    system = digital_loop(loop, options or DigitalOptions())
    steps, T = _steps(loop, duration_s)
    packed = pack([system])
    input_array(stimuli, 0, T, system=system)  # the input names
    # A profile that does not cover the run fails now, naming the whole run's span.
    for waveform in stimuli.values():
        waveform.values(np.array([0.0, steps * T]))
    if system.noise_sigma > 0 and rng is None:
        raise ConfigurationError("pick-off noise needs a numpy.random.Generator (rng=)")
    x = initial_state(system, initial_tilt_rad)[None]
    lost: int | None = None
    contact: tuple[int, float] | None = None
    for start in range(0, steps, chunk_steps):
        count = min(chunk_steps, steps - start)
        w = input_array(stimuli, count, T, system.noise_sigma, rng, start=start, system=system)
        if lost is None:
            final = np.empty_like(x)
            y, saturated, gone = run(packed, w[None], x, final)
            y, saturated, x = y[0], saturated[0], final
            if gone[0] >= 0:
                lost = start + int(gone[0])
        else:
            y = np.full((count, len(Y_NAMES)), np.nan)
            saturated = np.zeros(count, dtype=bool)
        signals = {name: y[:, i] for i, name in enumerate(Y_NAMES)}
        for name in INPUTS:
            signals[name] = w[:, W_COLUMNS[name][0]]
        if contact is None:
            touched = first_contact(loop, np.column_stack([signals["pos_x"],
                                                           signals["pos_y"]]))
            if touched is not None:
                contact = (start + touched[0], touched[1])
        held = count if lost is None else max(0, min(count, lost - start))
        yield SimulationChunk(start, np.arange(start, start + count) * T, signals, saturated,
                              held, lost, contact)
