"""A virtual swept-sine dynamic signal analyzer, modelled on the Agilent 35670A.

The seed measures its loop with a 35670A in swept-sine mode (seed §3). At each point
of the sweep the analyzer steps its source to the next frequency, waits a settle time,
then integrates both channels over an integration time, correlating each with the
source frequency; the result is channel 2 / channel 1. This module runs exactly that
procedure on the time-domain engine (:mod:`mesg.digital`), so the virtual measurement
has the digital loop's sampling, delay, noise, quantisation and saturation, and the
state carries over from one point to the next as on the bench.

Correlation is a least-squares fit of a sine, a cosine and an offset over the
integration window, which is exact for any window length (a plain correlation leaks
when the window is not a whole number of cycles). The uncertainty comes from splitting
the window into ``blocks`` equal parts: the standard error of the block estimates,
times Student's t for the stated confidence, bounds the error of the ratio.

With ``controller`` (a :class:`mesg.dsp.compiled.CompiledDsp`, the output of ``mesg
export`` compiled), the bench runs against the compiled C code instead of the Python
model of the DSP: the analog side of the loop (sampled plant, DAC, ADC, noise) is the
same, the DSP is the C code (:meth:`~mesg.dsp.compiled.CompiledDsp.runner`), so the
bench measures what the DSP would do. :func:`mesg.dsp.compiled.controller_options`
checks that the compiled DSP fits the loop swept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from mesg.digital.engine import pack, run
from mesg.digital.inputs import fit_sine
from mesg.digital.model import W_COLUMNS, Y_NAMES, DigitalOptions, digital_loop
from mesg.digital.simulate import MAX_STEPS, first_contact, initial_state, input_array
from mesg.dsp.compiled import controller_facts, controller_options
from mesg.errors import ArgumentTypeError, ConfigurationError
from mesg.finite import require_instance
from mesg.guard import LoopStability, loop_stability
from mesg.loop.config import INPUTS, Loop
from mesg.loop.frf import loop_metadata
from mesg.response import FrequencyResponse

if TYPE_CHECKING:
    from mesg.dsp.compiled import CompiledDsp

MAX_SOURCE_V = 5.0  # the 35670A's source, V peak
MIN_SOURCE_V = 1e-12  # below it the measured ratio of two fits underflows


@dataclass(frozen=True)
class SweepSettings:
    """Swept-sine settings (35670A presets where the seed is silent).

    Attributes
    ----------
    f_start_hz, f_stop_hz : float
    points : int
        Points per sweep (ignored when ``points_per_decade`` is given).
    points_per_decade : float or None
    spacing : str
        "log" or "linear".
    settle_cycles, integrate_cycles : float
        Settle and integration time in cycles of the point's frequency (35670A preset 5
        and 5; the seed's procedure is not stated, mesg uses 5 and 10).
    settle_min_s, integrate_min_s : float
        Lower bounds in seconds (the analyzer's "or seconds, whichever is longer").
    level_v : float
        Source amplitude, V peak (seed §3.2: keep the excitation below 10 mV).
    auto_level : bool
        Adjust the source at each point so that the reference channel's amplitude is
        within ``auto_level_tolerance_db`` of ``auto_level_target_v``.
    auto_level_target_v, auto_level_tolerance_db : float
    blocks : int
        Sub-blocks of the integration window for the uncertainty estimate.
    confidence : float
        Confidence of the reported uncertainty (two-sided).
    """

    f_start_hz: float = 1.0
    f_stop_hz: float = 1000.0
    points: int = 101
    points_per_decade: float | None = None
    spacing: str = "log"
    settle_cycles: float = 5.0
    integrate_cycles: float = 10.0
    settle_min_s: float = 0.0
    integrate_min_s: float = 0.0
    level_v: float = 0.005
    auto_level: bool = False
    auto_level_target_v: float = 0.005
    auto_level_tolerance_db: float = 2.0
    blocks: int = 8
    confidence: float = 0.95

    def __post_init__(self) -> None:
        def positive(name: str) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not (math.isfinite(value) and value > 0):
                raise ConfigurationError(f"{name} = {value!r}: expected a finite value > 0")

        for name in ("f_start_hz", "f_stop_hz", "settle_cycles", "integrate_cycles",
                     "level_v", "auto_level_target_v", "auto_level_tolerance_db"):
            positive(name)
        for name in ("settle_min_s", "integrate_min_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ConfigurationError(f"{name} = {value!r}: expected a finite value >= 0")
        if self.f_stop_hz <= self.f_start_hz:
            raise ConfigurationError(f"f_stop_hz = {self.f_stop_hz!r}: must exceed f_start_hz "
                                     f"= {self.f_start_hz!r}")
        if self.spacing not in ("log", "linear"):
            raise ConfigurationError(f"spacing = {self.spacing!r}: expected 'log' or 'linear'")
        if self.points_per_decade is None and not (isinstance(self.points, int)
                                                   and 1 <= self.points <= 100_000):
            raise ConfigurationError(f"points = {self.points!r}: expected an integer 1 to "
                                     "100000")
        if self.points_per_decade is not None:
            positive("points_per_decade")
        if self.level_v < MIN_SOURCE_V or self.auto_level_target_v < MIN_SOURCE_V:
            raise ConfigurationError(f"level_v = {self.level_v!r}, auto_level_target_v = "
                                     f"{self.auto_level_target_v!r}: expected at least "
                                     f"{MIN_SOURCE_V:g} V (smaller levels underflow the "
                                     "measured ratio)")
        if self.level_v > MAX_SOURCE_V:
            raise ConfigurationError(f"level_v = {self.level_v!r}: the source gives at most "
                                     f"{MAX_SOURCE_V} V peak")
        if not (isinstance(self.blocks, int) and 2 <= self.blocks <= 64):
            raise ConfigurationError(f"blocks = {self.blocks!r}: expected an integer 2 to 64")
        if not 0 < self.confidence < 1:
            raise ConfigurationError(f"confidence = {self.confidence!r}: expected 0 < c < 1")

    def frequencies(self) -> np.ndarray:
        """The sweep's frequencies, Hz."""
        if self.points_per_decade is not None:
            decades = math.log10(self.f_stop_hz / self.f_start_hz)
            n = max(2, int(round(decades * self.points_per_decade)) + 1)
        else:
            n = self.points
        if n == 1:
            return np.array([self.f_start_hz])
        if self.spacing == "log":
            return np.geomspace(self.f_start_hz, self.f_stop_hz, n)
        return np.linspace(self.f_start_hz, self.f_stop_hz, n)


@dataclass(frozen=True)
class SweepResult:
    """A virtual swept-sine measurement.

    Attributes
    ----------
    frf : FrequencyResponse
        Channel 2 / channel 1: input the source signal, outputs the measured signals.
    uncertainty : ndarray, shape like ``frf.data``
        Half-width of the confidence interval of each complex ratio (absolute).
    saturated : ndarray of bool, shape (n,)
        The DAC clipped during the point.
    lost : bool
        The rotor left the pick-off range; the points from there on are NaN.
    level_v : ndarray, shape (n,)
        The source level used at each point (auto-level may change it): at the point
        where the rotor was lost, the level that lost it; 0 after it.
    simulated_s : float
        Total simulated time of the sweep.
    contact : ndarray of bool, shape (n,)
        The rotor's rim touched the electrodes during the point (settle or integration:
        radius |theta| >= gap on either axis, :func:`mesg.digital.simulate.first_contact`);
        all False without ``[rotor] gap_m`` and ``radius_m``.
    stability : LoopStability or None
        The stability of the DSP loop swept (:func:`mesg.guard.loop_stability`); an
        unstable or marginal loop's sweep is returned all the same, flagged by this.
    """

    frf: FrequencyResponse
    uncertainty: np.ndarray
    saturated: np.ndarray
    lost: bool
    level_v: np.ndarray
    simulated_s: float
    contact: np.ndarray
    stability: LoopStability | None = None


#: Above it a block's fit is least squares on the data, not the normal equations
#: (measured: condition 4e2 at a quarter cycle per block costs 7e-13, 3e7 at 1/64 costs
#: 2.5e-8 against lstsq).
_MAX_NORMAL_CONDITION = 1e5


@njit(cache=True)
def _block_sums(t, signals, omega, edges):  # pragma: no cover - compiled
    """One pass over the record: per block, the normal-equation sums of the model
    y ~ a sin(w t) + b cos(w t) + offset for every signal (sin and cos computed once per
    sample, not once per fit). Returns (blocks, 3, 3) and (blocks, signals, 3)."""
    n_blocks = edges.size - 1
    gram = np.zeros((n_blocks, 3, 3))
    rhs = np.zeros((n_blocks, signals.shape[0], 3))
    for b in range(n_blocks):
        for i in range(edges[b], edges[b + 1]):
            s = math.sin(omega * t[i])
            c = math.cos(omega * t[i])
            basis = (s, c, 1.0)
            for p in range(3):
                for q in range(3):
                    gram[b, p, q] += basis[p] * basis[q]
                for k in range(signals.shape[0]):
                    rhs[b, k, p] += basis[p] * signals[k, i]
    return gram, rhs


def _fits(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Complex amplitudes a + i b from the normal equations, (..., signals)."""
    solution = np.linalg.solve(gram[:, None, :, :], rhs[..., None])[..., 0]
    return solution[..., 0] + 1j * solution[..., 1]


def _ratio_and_uncertainty(t, reference, responses, f_hz, blocks, confidence):
    """Each response's ratio to the reference over the whole window and its confidence
    half-width from the spread of ``blocks`` sub-window estimates: every fit from one
    compiled pass of normal-equation sums (the whole window's sums are the blocks'), a
    3x3 solve each (the ratios equal the per-fit least squares to about 1e-14), except a
    block so short against a cycle that its normal equations are ill conditioned, which
    is fitted by least squares."""
    signals = np.ascontiguousarray(np.vstack([reference, *responses]), dtype=np.float64)
    edges = np.linspace(0, t.size, blocks + 1).astype(np.int64)
    gram, rhs = _block_sums(np.ascontiguousarray(t, dtype=np.float64), signals,
                            2 * math.pi * f_hz, edges)
    whole = _fits(gram.sum(axis=0)[None], rhs.sum(axis=0)[None])[0]
    ratio = whole[1:] / whole[0]
    fits = _fits(gram, rhs)
    # A block much shorter than a cycle makes the normal equations ill conditioned (their
    # condition is the square of the data's): that block is fitted by least squares.
    for b in np.flatnonzero(np.linalg.cond(gram) > _MAX_NORMAL_CONDITION):
        lo, hi = edges[b], edges[b + 1]
        fits[b] = [fit_sine(t[lo:hi], x[lo:hi], f_hz) for x in signals]
    per_block = fits[:, 1:] / fits[:, :1]
    spread = np.sqrt(np.var(per_block.real, axis=0, ddof=1)
                     + np.var(per_block.imag, axis=0, ddof=1))
    from scipy.special import stdtrit  # Student's t quantile (what scipy.stats.t.ppf
    # calls), without importing scipy.stats (0.6 s)

    factor = stdtrit(blocks - 1, 0.5 + confidence / 2) / math.sqrt(blocks)
    return ratio, factor * spread


def swept_sine(loop: Loop, source: str, outputs: Sequence[str],
               settings: SweepSettings | None = None, *,
               options: DigitalOptions | None = None, reference: str | None = None,
               rng: np.random.Generator | None = None,
               progress: Callable[[int, int], None] | None = None,
               controller: CompiledDsp | None = None) -> SweepResult:
    """Measure ``outputs`` / ``source`` with the virtual analyzer.

    Parameters
    ----------
    loop : Loop
    source : str
        The loop input the analyzer's source drives (excite_x, ..., or a rate for a
        rate table), V or rad/s.
    outputs : sequence of str
        Signals on channel 2 (any of :data:`mesg.digital.model.Y_NAMES`).
    settings : SweepSettings, optional
    options : DigitalOptions, optional
        DSP implementation, noise, quantisation.
    reference : str, optional
        The auto-level reference channel (an output name); required with auto-level.
    rng : numpy.random.Generator, optional
        Required with noise.
    progress : callable, optional
        ``progress(done, total)`` after each point.
    controller : mesg.dsp.compiled.CompiledDsp, optional
        Run the compiled C code of an export as the DSP instead of the Python model
        (:mod:`mesg.dsp.compiled`). It must be the DSP of ``loop``
        (:func:`mesg.dsp.compiled.controller_options`: same configuration, decouplers, signals and
        discretisation; the runner: same sample rate and DAC limit); ``options`` keep
        the analog side (ADC, noise), their method must be the export's (None: the
        export's). The stability guard still analyses the model loop with the export's
        discretisation; the metadata's ``controller`` records the compiled code.

    Returns
    -------
    SweepResult

    Raises
    ------
    ExportError
        ``controller`` does not fit ``loop``.
    """
    require_instance("swept_sine", "loop", loop, Loop,
                     "a mesg.Loop (mesg.Loop.build(params, options))")
    settings = settings or SweepSettings()
    require_instance("swept_sine", "settings", settings, SweepSettings,
                     "a mesg.bench.SweepSettings or None")
    if options is not None:
        require_instance("swept_sine", "options", options, DigitalOptions,
                         "a mesg.digital.DigitalOptions or None")
    if controller is not None:
        from mesg.dsp.compiled import CompiledDsp

        require_instance("swept_sine", "controller", controller, CompiledDsp,
                         "a mesg.dsp.compiled.CompiledDsp (compile_export(folder)) or None")
        options = controller_options(loop, controller.manifest, options,
                                     where=f"the compiled DSP {controller.folder}")
    options = options or DigitalOptions()
    if isinstance(outputs, str):
        raise ArgumentTypeError(f"swept_sine: outputs = {outputs!r}: expected a sequence "
                                "of output names, e.g. ('pos_y',)")
    if source not in INPUTS:
        raise ConfigurationError(f"source {source!r}: expected one of {', '.join(INPUTS)}")
    for name in outputs:
        if name not in Y_NAMES:
            raise ConfigurationError(f"output {name!r}: expected one of {', '.join(Y_NAMES)}")
    if settings.auto_level and reference not in Y_NAMES:
        raise ConfigurationError(f"auto-level needs a reference channel among "
                                 f"{', '.join(Y_NAMES)}, got {reference!r}")
    status = loop_stability(loop, options)
    system = digital_loop(loop, options)
    if controller is None:
        packed = pack([system])

        def step(w, x, final):
            return run(packed, w, x, final)

        x = initial_state(system, (0.0, 0.0))[None]
    else:
        runner = controller.runner(system)  # ExportError: another sample rate or DAC limit
        step = runner.run
        x = runner.initial_state(initial_state(system, (0.0, 0.0)))[None]
    fs = loop.plant.electronics.sample_rate_hz
    T = 1.0 / fs
    frequencies = settings.frequencies()
    if frequencies[-1] >= fs / 2:
        raise ConfigurationError(f"f_stop_hz = {frequencies[-1]:g}: must lie below the Nyquist "
                                 f"frequency {fs / 2:g} Hz")
    longest = (settings.settle_cycles + settings.integrate_cycles) / float(frequencies[0])
    allowed = MAX_STEPS * T - settings.settle_min_s - settings.integrate_min_s
    if not longest <= allowed:  # also inf: settle or integrate cycles at 1e308
        raise ConfigurationError(
            f"swept_sine: the point at {frequencies[0]:g} Hz takes "
            f"{settings.settle_cycles:g} + {settings.integrate_cycles:g} cycles = "
            f"{longest:g} s, over the {allowed:g} s one run allows; raise f_start_hz or "
            "lower the cycles")
    rows = [Y_NAMES.index(name) for name in outputs]
    clock = 0.0
    data = np.full((frequencies.size, len(outputs), 1), np.nan + 0j)
    uncertainty = np.full(data.shape, np.nan)
    saturated = np.zeros(frequencies.size, dtype=bool)
    contact = np.zeros(frequencies.size, dtype=bool)
    pos_rows = [Y_NAMES.index("pos_x"), Y_NAMES.index("pos_y")]
    levels = np.zeros(frequencies.size)
    level = settings.level_v
    phase = 0.0  # the source is phase-continuous across frequency steps
    lost = False
    for index, f_hz in enumerate(frequencies):
        n_settle = max(1, int(round(max(settings.settle_cycles / f_hz,
                                        settings.settle_min_s) * fs)))
        n_int = max(4 * settings.blocks, int(round(max(settings.integrate_cycles / f_hz,
                                                       settings.integrate_min_s) * fs)))
        for _attempt in range(8 if settings.auto_level else 1):
            used = level
            stimulus = _Continuous(used, f_hz, phase)
            w = input_array({source: stimulus}, n_settle + n_int, T, system.noise_sigma, rng)
            final = np.empty_like(x)
            y, sat, gone = step(w[None], x, final)
            t = clock + np.arange(n_settle + n_int) * T
            if gone[0] >= 0:
                lost = True
                levels[index] = used  # the level that lost it (what its cause is judged by)
                saturated[index] = bool(sat[0].any())
                contact[index] = first_contact(loop, y[0][:, pos_rows]) is not None
                break
            window = slice(n_settle, None)
            if settings.auto_level:
                got = abs(fit_sine(t[window], y[0, window, Y_NAMES.index(reference)], f_hz))
                error_db = 20 * math.log10(got / settings.auto_level_target_v) if got > 0 \
                    else -math.inf
                if abs(error_db) <= settings.auto_level_tolerance_db or not math.isfinite(
                        error_db):
                    break
                level = min(MAX_SOURCE_V, level * settings.auto_level_target_v / got)
        if lost:
            break
        source_signal = w[:, W_COLUMNS[source][0]]
        ratio, spread = _ratio_and_uncertainty(
            t[window], source_signal[window], [y[0, window, r] for r in rows], f_hz,
            settings.blocks, settings.confidence)
        data[index, :, 0] = ratio
        uncertainty[index, :, 0] = spread
        saturated[index] = bool(sat[0].any())
        contact[index] = first_contact(loop, y[0][:, pos_rows]) is not None
        levels[index] = used
        x = final
        phase += 2 * math.pi * f_hz * (n_settle + n_int) * T
        clock = t[-1] + T
        if progress is not None:
            progress(index + 1, frequencies.size)
    metadata = {"instrument": "virtual swept-sine analyzer (35670A model)",
                "source": source, **loop_metadata(loop), "method": options.method.value,
                "settle_cycles": settings.settle_cycles,
                "integrate_cycles": settings.integrate_cycles,
                "confidence": settings.confidence, "stability": status.to_dict()}
    if controller is not None:
        metadata["controller"] = controller_facts(controller)
    frf = FrequencyResponse(frequencies, data, (source,), tuple(outputs), metadata)
    return SweepResult(frf, uncertainty, saturated, lost, levels, clock, contact=contact,
                       stability=status)


@dataclass(frozen=True)
class _Continuous:
    """The source over one point, on the segment's own clock (t from 0):
    level sin(phase + 2 pi f t), starting at the phase where the previous point ended."""

    level: float
    frequency_hz: float
    phase_rad: float

    def values(self, t: np.ndarray) -> np.ndarray:
        # level sin(phase + (2 pi f) t), the same operations in place (no temporaries)
        out = np.multiply(2 * math.pi * self.frequency_hz, np.asarray(t, dtype=np.float64))
        np.add(self.phase_rad, out, out=out)
        np.sin(out, out=out)
        return np.multiply(self.level, out, out=out)
