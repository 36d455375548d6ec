"""A measured FRF together with the exact model of the test that produced it.

An :class:`Experiment` is what identification fits: the measured points of one or more
paths of one loop configuration, their uncertainty when the file carries it, and how to
compute the same paths from a candidate plant — the loop the bench measured, with the
DSP that ran (its controller, Kc, D and O are designed from the *nominal* set and are
known; the plant is what is unknown), in the domain the data come from (the digital
loop by default: a sweep of the 20 kHz DSP is the z-domain response, not the
continuous one).

Weights. A file with each point's 95 % confidence half-width (mesg's sweep CSV, from
the analyzer's 8 blocks) is fitted as complex least squares weighted by the standard
error that half-width implies; a file without one by its log-magnitude and phase
(ln(model/data)), i.e. by relative error, every point alike.

Each point's own uncertainty is itself an estimate: from 8 blocks, its variance has 14
degrees of freedom and scatters by +-38 %. Used as weights as they are, the points whose
uncertainty happens to come out low are over-weighted, and the intervals come out too
narrow (measured: the true value inside the 95 % interval of one parameter in 73-82 % of
trials). The variances are therefore pooled over :data:`SIGMA_POOL` neighbouring points
of the path (a running mean of log sigma^2, corrected for that mean's bias for a
chi-square of 14 degrees of freedom): the noise level varies smoothly with frequency,
and the pooled weights have about 100 degrees of freedom (coverage 93 %; see
``tests/ident/test_greybox_noise.py``). A pooled value never goes below the point's own
(a point beside a notch must not borrow its smooth neighbours' smaller uncertainty).
The uncertainty is floored at :data:`SIGMA_FLOOR` of the value: a noiseless virtual
sweep states uncertainties at the level of the model's own rounding, which no model
evaluation can meet.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mesg.bench.procedures import PRESETS, preset_options
from mesg.blocks.controller import ControllerDesign
from mesg.digital.model import DigitalOptions
from mesg.errors import ConfigurationError, MeasuredDataError
from mesg.loop.config import INPUTS, OUTPUTS, Loop, LoopOptions
from mesg.params.model import GyroParams
from mesg.response import FrequencyResponse

#: Smallest standard error used as a weight, relative to the measured value.
SIGMA_FLOOR = 1e-10
#: Points of a path (centred, fewer at the ends) whose variances are pooled.
SIGMA_POOL = 7
#: Blocks and confidence of the uncertainty in mesg's sweep CSV (mesg sweep's analyzer).
SWEEP_BLOCKS = 8
SWEEP_CONFIDENCE = 0.95
#: The DSP as mesg's bench runs it by default (DigitalOptions is frozen: one shared value).
DEFAULT_DSP = DigitalOptions()


@dataclass(frozen=True)
class Experiment:
    """One measured test, with the model of it.

    Attributes
    ----------
    name : str
        For messages and reports (the file name).
    test : str
        The bench preset it is (:data:`mesg.bench.procedures.PRESETS`).
    options : LoopOptions
        The loop configuration the test measured.
    frequency_hz : ndarray, shape (n,)
    paths : tuple of (str, str)
        ``(input, output)`` per measured path.
    data : ndarray of complex, shape (n, len(paths))
    sigma : ndarray, shape (n, len(paths)), or None
        Standard error of each complex point (the rms of |error|); None: weighted by
        relative error.
    digital : DigitalOptions or None
        The DSP's implementation; None: the continuous model.
    """

    name: str
    test: str
    options: LoopOptions
    frequency_hz: np.ndarray
    paths: tuple[tuple[str, str], ...]
    data: np.ndarray
    sigma: np.ndarray | None = None
    digital: DigitalOptions | None = DEFAULT_DSP

    @property
    def points(self) -> int:
        """Complex points (frequencies x paths)."""
        return int(self.data.size)

    def loop(self, plant: GyroParams, nominal: GyroParams, design: ControllerDesign) -> Loop:
        """The loop this test measured, on ``plant`` with the DSP of ``nominal``."""
        return Loop(plant, nominal, design, self.options)

    def model(self, plant: GyroParams, nominal: GyroParams, design: ControllerDesign
              ) -> np.ndarray:
        """The model of the measured paths on ``plant``, shape of :attr:`data`."""
        return path_values(self.loop(plant, nominal, design), self.frequency_hz,
                           self.paths, self.digital)

    def residuals(self, model: np.ndarray) -> np.ndarray:
        """The weighted residual of ``model`` against the data, real, 2 per point."""
        if self.sigma is not None:
            r = (model - self.data) / (self.sigma / math.sqrt(2.0))
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                r = np.log(model / self.data)
            # a model exactly 0 where the data are not (a decoupled path): a large but
            # finite residual, so that the optimiser moves away rather than stops
            r = np.where(np.isfinite(r), r, -700.0 + 0j)
        return np.concatenate([r.real.ravel(), r.imag.ravel()])


def path_values(loop: Loop, frequency_hz: np.ndarray, paths: Sequence[tuple[str, str]],
                digital: DigitalOptions | None) -> np.ndarray:
    """The loop's response on ``paths`` at ``frequency_hz``, shape (n, len(paths))."""
    if digital is None:
        from mesg.loop.frf import closed_loop_frf

        frf = closed_loop_frf(loop, frequency_hz)
    else:
        from mesg.digital.frf import digital_frf

        frf = digital_frf(loop, frequency_hz, digital)
    columns = [frf.data[:, OUTPUTS.index(o), INPUTS.index(i)] for i, o in paths]
    return np.stack(columns, axis=1)


def loop_options_for(test: str, base: LoopOptions | None = None,
                 stiffness_comp: float | None = None) -> LoopOptions:
    """The loop configuration of a bench preset, the other options from ``base``.

    Raises
    ------
    ConfigurationError
        An unknown test, or a stiffness-compensation ratio for a test that has none.
    """
    if test not in PRESETS:
        raise ConfigurationError(f"test {test!r}: expected one of {', '.join(PRESETS)}")
    configuration = PRESETS[test].configuration
    if stiffness_comp is not None and configuration != "stiffness":
        raise ConfigurationError(f"test {test!r}: it measures the {configuration} loop, "
                                 "which has no stiffness-compensation ratio to set")
    return preset_options(base or LoopOptions(), PRESETS[test], stiffness_comp)


def measured_paths(frf: FrequencyResponse, test: str,
                   path: tuple[str, str] | None = None) -> tuple[tuple[str, str], ...]:
    """The paths of ``frf`` that ``test`` measures.

    A file with mesg's signal names (a sweep CSV, ``mesg frf`` JSON) gives its own; a
    single-path file of an analyzer (channel 2 over channel 1) needs ``path``.

    Raises
    ------
    MeasuredDataError
        A file whose paths ``test`` does not measure, a several-path file without any
        of them, or a single-path analyzer file without ``path``.
    """
    preset = PRESETS[test]
    measures = {(preset.source, o) for o in preset.outputs}
    named = [(i, o) for i in frf.inputs for o in frf.outputs if i in INPUTS and o in OUTPUTS]
    what = f"the {test} test measures {preset.source} -> {', '.join(preset.outputs)}"
    if path is not None:
        if path not in measures:
            raise MeasuredDataError(f"--path {path[0]}:{path[1]}: {what}")
        if named and path not in named:
            raise MeasuredDataError(f"{frf.metadata.get('source', 'the file')}: holds "
                                    f"{_listed(named)}, not {path[0]} -> {path[1]}")
        return (path,)
    if not named:
        raise MeasuredDataError(f"{frf.metadata.get('source', 'the file')}: a single "
                                f"{frf.outputs[0]}/{frf.inputs[0]} response without "
                                f"signal names; give the path it measured (--path "
                                f"INPUT:OUTPUT; {what})")
    chosen = tuple(p for p in named if p in measures)
    if not chosen:
        raise MeasuredDataError(f"{frf.metadata.get('source', 'the file')}: holds "
                                f"{_listed(named)}; {what}")
    return chosen


def _listed(paths) -> str:
    return ", ".join(f"{i} -> {o}" for i, o in paths)


def experiment_from_frf(frf: FrequencyResponse, test: str, *,
                        path: tuple[str, str] | None = None,
                        uncertainty: dict | None = None,
                        options: LoopOptions | None = None,
                        stiffness_comp: float | None = None,
                        digital: DigitalOptions | None = DEFAULT_DSP,
                        name: str | None = None,
                        nyquist_hz: float | None = None, blocks: int = SWEEP_BLOCKS,
                        confidence: float = SWEEP_CONFIDENCE) -> tuple[Experiment, int]:
    """An :class:`Experiment` of a measured FRF.

    Parameters
    ----------
    frf : FrequencyResponse
        The measurement (:func:`mesg.io.analyzer.read_measured`).
    test : str
        The preset that measured it.
    path : (str, str), optional
        The path to fit (:func:`measured_paths`: required for an analyzer's single
        unnamed path; default for a file with signal names: every path ``test``
        measures).
    uncertainty : dict of (input, output) to ndarray, optional
        The confidence half-width of each point (mesg's sweep CSV,
        :func:`mesg.io.sweep.read_sweep_columns`), converted to a standard error by
        Student's t of ``blocks`` - 1 degrees of freedom at ``confidence``.
    options : LoopOptions, optional
        Formulation, decouplers; the configuration is the test's.
    stiffness_comp : float, optional
        k of a closed-loop or stiffness test.
    digital : DigitalOptions or None
        The DSP's implementation; None fits the continuous model.
    name : str, optional
    nyquist_hz : float, optional
        With a digital model, points at or above it are left out (the DSP's response is
        defined below the Nyquist frequency).
    blocks, confidence
        How the analyzer stated ``uncertainty`` (mesg sweep: 8 blocks, 95 %).

    Returns
    -------
    (Experiment, int)
        The experiment and how many points were left out (not finite, zero, or at or
        above the Nyquist frequency).
    """
    loop_options = loop_options_for(test, options, stiffness_comp)
    chosen = measured_paths(frf, test, path)
    if frf.data.shape[1:] == (1, 1) and not (frf.inputs[0] in INPUTS
                                             and frf.outputs[0] in OUTPUTS):
        columns = [frf.data[:, 0, 0]]  # an analyzer's ch2/ch1, named by ``path``
    else:
        columns = [frf.data[:, frf.outputs.index(o), frf.inputs.index(i)] for i, o in chosen]
    data = np.stack(columns, axis=1)
    sigma = None
    if uncertainty:
        from scipy.special import stdtrit

        factor = stdtrit(blocks - 1, 0.5 + confidence / 2)
        half = [uncertainty.get(p) for p in chosen]
        if all(h is not None and h.shape == (data.shape[0],) for h in half):
            sigma = np.stack(half, axis=1) / factor
    f = frf.frequency_hz
    keep = np.all(np.isfinite(data), axis=1) & (np.all(np.isfinite(sigma) & (sigma > 0),
                                                       axis=1) if sigma is not None else True)
    keep &= np.all(data != 0, axis=1)
    if digital is not None and nyquist_hz is not None:
        keep &= f < nyquist_hz
    label = name or str(frf.metadata.get("source", test))
    if not keep.any():
        raise MeasuredDataError(f"{label}: no point to fit (none is finite, non-zero and "
                                "below the DSP's Nyquist frequency)")
    if sigma is not None:
        # never below the point's own: pooling must not over-weight a point whose own
        # uncertainty is high where the response changes fast (a notch beside smooth
        # neighbours: measured, C fitted to the noise of the outer loop's nutation notch)
        sigma = np.maximum(np.maximum(pooled_sigma(sigma[keep], 2 * (blocks - 1)),
                                      sigma[keep]), SIGMA_FLOOR * np.abs(data[keep]))
    experiment = Experiment(label, test, loop_options, f[keep].copy(), chosen,
                            data[keep].copy(), sigma, digital)
    return experiment, int((~keep).sum())


def pooled_sigma(sigma: np.ndarray, dof: int, width: int = SIGMA_POOL) -> np.ndarray:
    """Standard errors pooled along axis 0 (frequency) over ``width`` neighbouring points.

    The running mean of ln sigma^2 over a centred window (shortened at the ends), plus
    the bias that mean has for a variance estimated with ``dof`` degrees of freedom
    (E ln(chi2_dof / dof) = digamma(dof / 2) - ln(dof / 2)), so that the pooled variance
    is not systematically low.

    Parameters
    ----------
    sigma : ndarray, shape (n, paths)
        Positive, finite.
    dof : int
        Degrees of freedom of each variance (2 (blocks - 1) for a complex ratio).
    width : int
        Odd window length.
    """
    from scipy.special import digamma

    logs = np.log(np.asarray(sigma, dtype=float) ** 2)
    n, half = logs.shape[0], width // 2
    cumulative = np.vstack([np.zeros((1, logs.shape[1])), np.cumsum(logs, axis=0)])
    lo = np.maximum(np.arange(n) - half, 0)
    hi = np.minimum(np.arange(n) + half + 1, n)
    mean = (cumulative[hi] - cumulative[lo]) / (hi - lo)[:, None]
    bias = float(digamma(dof / 2) - math.log(dof / 2))
    return np.exp((mean - bias) / 2)


def experiment_from_sweep(result, test: str, *, options: LoopOptions | None = None,
                          stiffness_comp: float | None = None,
                          digital: DigitalOptions | None = DEFAULT_DSP,
                          name: str | None = None, blocks: int = SWEEP_BLOCKS
                          ) -> Experiment:
    """An :class:`Experiment` of a virtual sweep (:func:`mesg.bench.run_preset`): every
    channel it measured, weighted by its uncertainty (points with the DAC saturated, or
    not measured after a lost rotor, left out); ``blocks``: the sweep's
    :attr:`~mesg.bench.SweepSettings.blocks`."""
    frf = result.frf
    source = frf.inputs[0]
    uncertainty = {(source, o): result.uncertainty[:, k, 0] for k, o in enumerate(frf.outputs)}
    saturated = np.asarray(result.saturated, dtype=bool)
    data = frf.data.copy()
    data[saturated] = np.nan
    kept = FrequencyResponse(frf.frequency_hz, data, frf.inputs, frf.outputs, frf.metadata)
    experiment, _ = experiment_from_frf(
        kept, test, uncertainty=uncertainty,
        options=options, stiffness_comp=stiffness_comp, digital=digital,
        name=name or f"virtual {test}", blocks=blocks,
        confidence=frf.metadata.get("confidence", SWEEP_CONFIDENCE))
    return experiment
