"""The noise analysis of one loop: analytic spectra and Allan deviations, a simulated
run beside them, and the IEEE 952 coefficients of both.

:func:`analyse_noise` is what ``mesg noise`` renders:

1. the **analytic** one-sided PSD of every source at the rate outputs, continuous and
   digital (:func:`mesg.noise.propagate.propagate`), in deg/h/sqrt(Hz) over the scale
   factor, and the digital total's exact Allan deviation
   (:func:`mesg.noise.allan.allan_variance_from_psd`, from a log-log interpolant of the
   PSD on a dense grid, which the tests check against the direct integral);
2. a **run** of the digital loop with every source (:func:`mesg.noise.run.noise_run`):
   its Welch PSD and the overlapping Allan deviation of its rate output with confidence
   intervals (:func:`mesg.noise.allan.allan_deviation`);
3. the **IEEE 952 fit** of the run's Allan deviation from the tau where the model
   describes the exact curve (:func:`fit_start`) on, with bootstrap intervals
   (:func:`mesg.noise.allan.fit_ieee952`, on the block averages averaged again to that
   tau's octave, so that the bootstrap regenerates a short series), and of the analytic
   one (exact: the analytic curve has no scatter, so its coefficients carry no interval);
4. the quantisers' dither check and the disturbance tones.

Units: rates in deg/h. IEEE 952's N (deg/h sqrt(s)) is quoted as the angle random walk
N / 60 in deg/sqrt(h), K (deg/h/sqrt(s)) as the rate random walk 60 K in deg/h/sqrt(h),
B in deg/h. N relates to the one-sided density of white rate noise as N = ASD / sqrt(2)
(IEEE 952's PSDs are two-sided).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError
from mesg.guard import CONTINUOUS, DIGITAL, guard_loop
from mesg.loop.config import Loop
from mesg.noise.allan import (
    AllanDeviation,
    IEEE952Fit,
    allan_deviation,
    allan_variance_from_psd,
    fit_ieee952,
    model_adev,
)
from mesg.noise.disturbances import DisturbanceReport, disturbance_responses
from mesg.noise.merit import RateResponse, rate_response
from mesg.noise.propagate import RAD_S_TO_DPH, NoisePropagation, dither_steps, propagate
from mesg.noise.run import DEFAULT_SETTLE_S, NoiseRun, noise_run, run_options
from mesg.noise.sources import NoiseSpec

#: Points per decade of the dense analytic grid the Allan deviation integrates.
GRID_PER_DECADE = 400
#: The IEEE 952 model describes the sensor's noise, not the loop's dynamics (the ripples
#: of the Allan deviation at a few ms, a lightly damped mode's ringing): it is fitted from
#: the shortest tau (an octave of the record's) from which it describes the exact
#: analytic Allan deviation within FIT_RESIDUAL at every tau, and never below
#: FIT_FROM_BANDWIDTHS / (the end of the rate output's flat band: its first -3 dB
#: crossing, the lower edge of the nutation notch on the seed's full loop).
FIT_FROM_BANDWIDTHS = 10.0
FIT_RESIDUAL = 0.001
#: Terms fitted: the record's taus start at the block average (1 ms by default), where
#: angle quantisation (Q) and rate ramp (R) are out of reach; they are fitted too, and
#: reported as not determined when the data do not show them.
FIT_TERMS = ("Q", "N", "B", "K", "R")


@dataclass(frozen=True)
class NoiseAnalysis:
    """Everything ``mesg noise`` reports.

    Attributes
    ----------
    spec : NoiseSpec
        The noise model analysed.
    continuous, digital : NoisePropagation
        The analytic spectra on the plotting grid.
    tau_s : ndarray
        The Allan deviations' averaging times (octaves of the block average), s.
    analytic_adev : ndarray, shape (n_tau, 2)
        The digital total's exact Allan deviation at the run's taus, deg/h.
    fit_from_tau_s : float
        The shortest tau the IEEE 952 fits use (:func:`fit_start`).
    fit_residual : float
        The analytic fit's largest relative residual from there on (at most
        :data:`FIT_RESIDUAL` unless no start reached it).
    analytic_fit : tuple of dict
        Per axis, the IEEE 952 coefficients of ``analytic_adev``
        (:func:`fit_curve`: no intervals, the curve is exact).
    run : NoiseRun or None
        None when the analysis ran without a simulation.
    run_adev : tuple of AllanDeviation
        Per axis, of the run's rate output in deg/h.
    run_fit : tuple of IEEE952Fit
        Per axis, with bootstrap intervals.
    run_rate_psd : ndarray, shape (n_f, 2)
        The run's Welch PSD of the rate outputs as a rate, (deg/h)^2/Hz.
    dither : dict
        :func:`mesg.noise.propagate.dither_steps`.
    disturbances : DisturbanceReport
    response : RateResponse
        The digital rate response (bandwidth, notches, phase, scale factor, coupling)
        the datasheet reports; the end of its flat band bounds the fit's start.
    """

    spec: NoiseSpec
    continuous: NoisePropagation
    digital: NoisePropagation
    tau_s: np.ndarray
    analytic_adev: np.ndarray
    fit_from_tau_s: float
    fit_residual: float
    analytic_fit: tuple[dict[str, float], ...]
    run: NoiseRun | None
    run_adev: tuple[AllanDeviation, ...]
    run_fit: tuple[IEEE952Fit, ...]
    run_rate_psd: np.ndarray | None
    dither: dict[str, float]
    disturbances: DisturbanceReport
    response: RateResponse


def psd_function(loop: Loop, spec: NoiseSpec, options: DigitalOptions | None,
                 f_low_hz: float) -> tuple[Callable[[np.ndarray], np.ndarray], NoisePropagation]:
    """The digital total rate-equivalent PSD per axis, (deg/h)^2/Hz, as a vectorised
    function of f (log-log interpolation on a grid of :data:`GRID_PER_DECADE` points per
    decade from f_low_hz / 10 to Nyquist; the power law continued below)."""
    fs = loop.plant.electronics.sample_rate_hz
    top = fs / 2 * (1 - 1e-9)
    low = f_low_hz / 10.0
    n = int(GRID_PER_DECADE * math.log10(top / low)) + 2
    grid = np.geomspace(low, top, n)
    prop = propagate(loop, spec.noise, grid, domain=DIGITAL, options=options,
                     f_low_hz=f_low_hz)
    rate = (prop.rate_asd_dph(prop.total)) ** 2           # (n, 2)
    log_f, log_s = np.log(grid), np.log(np.maximum(rate, 1e-300))
    slope = (log_s[1] - log_s[0]) / (log_f[1] - log_f[0])

    def psd(f: np.ndarray) -> np.ndarray:
        f = np.asarray(f, dtype=float)
        x = np.log(np.clip(f, 1e-300, top))
        out = np.empty(f.shape + (2,))
        for axis in range(2):
            inside = np.exp(np.interp(x, log_f, log_s[:, axis]))
            below = np.exp(log_s[0, axis] + slope[axis] * (x - log_f[0]))
            out[..., axis] = np.where(x < log_f[0], below, inside)
        return out

    return psd, prop


def analyse_noise(loop: Loop, spec: NoiseSpec, *, duration_s: float | None,
                  rng: np.random.Generator, options: DigitalOptions | None = None,
                  frequency_hz: np.ndarray | None = None, decimation: int = 20,
                  n_bootstrap: int = 40, allow_unstable: bool = False,
                  progress: Callable[[str, float], None] | None = None) -> NoiseAnalysis:
    """The noise analysis (module docstring).

    Parameters
    ----------
    loop : Loop
    spec : NoiseSpec
    duration_s : float or None
        Length of the simulated record, s; None for the analytic part only.
    rng : numpy.random.Generator
        The run's and the bootstrap's generator.
    options : DigitalOptions, optional
        The DSP's method and prewarp.
    frequency_hz : ndarray, optional
        Plotting grid; default 400 log-spaced points from 1e-3 Hz to 0.99 Nyquist.
    decimation : int
        Samples per block average of the Allan series.
    n_bootstrap : int
        Bootstrap series per axis fit.
    allow_unstable : bool
    progress : callable, optional
        ``progress(stage, fraction)``.

    Returns
    -------
    NoiseAnalysis
    """
    fs = loop.plant.electronics.sample_rate_hz
    say = progress or (lambda stage, fraction: None)
    f = np.geomspace(1e-3, 0.99 * fs / 2, 400) if frequency_hz is None else frequency_hz
    record = 200.0 if duration_s is None else duration_s
    f_low = 0.1 / (record + DEFAULT_SETTLE_S)
    # the DSP loop's spectra are no steady state if it is unstable: refused unless allowed
    guard_loop(loop, run_options(spec.noise, options), what="the noise analysis",
               allow_unstable=allow_unstable)
    say("analytic spectra", 0.0)
    continuous = propagate(loop, spec.noise, f, domain=CONTINUOUS, options=options,
                           f_low_hz=f_low)
    digital = propagate(loop, spec.noise, f, domain=DIGITAL, options=options, f_low_hz=f_low)
    psd, _ = psd_function(loop, spec, options, f_low)
    n_blocks = int(record * fs) // decimation
    m = 2 ** np.arange(int(math.floor(math.log2(max(n_blocks // 4, 1)))) + 1)
    tau = m * decimation / fs
    say("analytic Allan deviation", 0.0)
    analytic = np.column_stack([np.sqrt(allan_variance_from_psd(
        lambda x, a=axis: psd(x)[..., a], tau, fs)) for axis in range(2)])
    response = rate_response(loop, DIGITAL, options)
    flat_to = float(np.min(response.flat_to_hz))
    start, residual = fit_start(tau, analytic, FIT_FROM_BANDWIDTHS / flat_to)
    if start is None:
        raise ConfigurationError(
            f"duration_s = {record:g}: the Allan deviation reaches {tau[-1]:.3g} s, which "
            f"leaves fewer than {len(FIT_TERMS) + 1} taus above ten times the loop's "
            f"response time ({FIT_FROM_BANDWIDTHS / flat_to:.3g} s) for the IEEE 952 "
            "terms; record longer")
    fit_from = float(tau[start])
    fitted = np.arange(tau.size) >= start
    analytic_fit = tuple(fit_curve(tau[fitted], analytic[fitted, a], FIT_TERMS)
                         for a in range(2))
    dither = dither_steps(loop, spec.noise, options)
    disturbances = disturbance_responses(loop, spec.disturbances)
    if duration_s is None:
        return NoiseAnalysis(spec, continuous, digital, tau, analytic, fit_from, residual,
                             analytic_fit, None, (), (), None, dither, disturbances,
                             response)
    run = noise_run(loop, spec.noise, duration_s, rng, options=options,
                    decimation=decimation, f_low_hz=f_low, allow_unstable=allow_unstable,
                    progress=lambda x: say("simulated run", x))
    if run.lost_at_s is not None:
        raise ConfigurationError(
            f"the noise run lost the rotor at {run.lost_at_s:.4g} s (its position left the "
            "ADC range): the noise drives the loop out of its linear range, so there is no "
            "steady noise record; lower the sources or check the loop")
    to_rate = RAD_S_TO_DPH / digital.scale_factor
    rates = run.averages * to_rate
    say("Allan deviation and IEEE 952 fit", 0.0)
    run_adev = tuple(allan_deviation(rates[:, a], run.average_rate_hz, tau_s=tau)
                     for a in range(2))
    # The fit (and its bootstrap, which regenerates the series) needs the taus from
    # fit_from on only: the block averages averaged again to the largest octave of the
    # block at or below fit_from give the same taus at a fraction of the cost.
    coarse = 2 ** int(math.floor(math.log2(max(fit_from * run.average_rate_hz, 1.0))))
    n_coarse = rates.shape[0] // coarse
    slow = rates[:n_coarse * coarse].reshape(n_coarse, coarse, 2).mean(axis=1)
    run_fit = tuple(fit_ieee952(allan_deviation(slow[:, a], run.average_rate_hz / coarse,
                                                tau_s=tau[fitted]),
                                FIT_TERMS, rng=rng, n_bootstrap=n_bootstrap)
                    for a in range(2))
    return NoiseAnalysis(spec, continuous, digital, tau, analytic, fit_from, residual,
                         analytic_fit, run,
                         run_adev, run_fit, run.psd[:, :2] * to_rate ** 2, dither,
                         disturbances, response)



def fit_start(tau_s: np.ndarray, analytic: np.ndarray, shortest_s: float
              ) -> tuple[int | None, float]:
    """Where the IEEE 952 fits start: the first tau at or above ``shortest_s`` from which
    the model fitted to the exact curve (:func:`fit_curve`, both axes) is within
    :data:`FIT_RESIDUAL` of it at every tau, keeping at least one tau more than there are
    terms; if no start reaches that, the one with the smallest residual.

    Returns
    -------
    (int or None, float)
        The start's index (None: too few taus above ``shortest_s``) and the fit's
        largest relative residual from there.
    """
    best: tuple[int | None, float] = (None, math.inf)
    for i in range(tau_s.size - len(FIT_TERMS)):
        if tau_s[i] < shortest_s * (1 - 1e-9):
            continue
        residual = 0.0
        for a in range(analytic.shape[1]):
            values = fit_curve(tau_s[i:], analytic[i:, a], FIT_TERMS)
            model = model_adev(values, tau_s[i:])
            residual = max(residual, float(np.max(np.abs(model / analytic[i:, a] - 1))))
        if residual <= FIT_RESIDUAL:
            return i, residual
        if residual < best[1]:
            best = (i, residual)
    return best


def fit_curve(tau_s: np.ndarray, adev: np.ndarray, terms=FIT_TERMS) -> dict[str, float]:
    """The IEEE 952 coefficients of an exact Allan-deviation curve: non-negative least
    squares on the variance with equal relative weights (no scatter to weight by).

    Parameters
    ----------
    tau_s, adev : ndarray
        The curve (same unit as the coefficients' rate).
    terms : sequence of {"Q", "N", "B", "K", "R"}

    Returns
    -------
    dict
        Term -> coefficient (0 where the curve shows none of it).
    """
    from scipy.optimize import nnls

    tau = np.asarray(tau_s, dtype=float)
    var = np.asarray(adev, dtype=float) ** 2
    unit = {t: model_adev({t: 1.0}, tau) ** 2 for t in terms}
    a = np.column_stack([unit[t] / var for t in terms])
    scale = np.linalg.norm(a, axis=0)
    c, _ = nnls(a / scale, np.ones_like(var))
    return {t: float(math.sqrt(v)) for t, v in zip(terms, c / scale, strict=True)}
