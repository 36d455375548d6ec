"""Stiffness-compensation calibration: the best ratio k from closed-loop sweeps (seed
§3.1, Figs. 10-11), fitted rather than picked, per axis, and the calibrated Kn that
makes k = 1 proper on this gyro.

The physics
-----------
With compensation ratio k the torquer's net spring on axis i is (:attr:`mesg.loop.Loop.
net_stiffness`)

    net_i(k) = k Kn_nom,i G_i/G_nom,i - Kn_i,    G_i = Kv_i Ka_i Ks_i,

so proper compensation of axis i (net 0) is k*_i = (Kn_i/G_i) / (Kn_nom,i/G_nom,i). An
electrical sweep sees the rotor only relative to the gain (:mod:`mesg.ident.greybox`),
which is exactly the ratio k* needs: k* does not depend on how the fit splits Kn from
G. The calibration therefore fits the plant to every closed-loop sweep at once
(:func:`~mesg.ident.greybox.identify`, each sweep with its own k and the DSP it ran) and
reads each k*_i off the estimate; its 95 % interval is the delta method on the fit's
covariance along log k*_i = log Kn_i - log G_i (exact: k* is a product of powers of the
free parameters). One sweep at one k already determines k* (measured: 1e-9 from a
noiseless sweep at k = 0, 1 or 2 alike); several k add information, they are not
needed.

The axes
--------
The loop has one k for both axes and builds Kc_i = Kn_nom,i/G_nom,i per axis: a rotor
whose nominal set is off by different factors on x and y has k*_x != k*_y, and no k
makes both proper. The calibrated set removes that: Kn_cal,i = k*_i Kn_nom,i makes k = 1
proper on each axis.

The closed-loop test sweeps excite_x -> pos_x; the same test on the other axis,
excite_y -> pos_y, calibrates y. An axis is calibrated when its Kn is free (``Kn``,
``Kn_x``, ``Kn_y``) and the data sweep that axis, with one exception: the bare ``Kn``
(with no per-axis gain free) moves both axes by one factor, so k*_x = k*_y by that
hypothesis and the sweeps of one axis calibrate both (an isotropic rotor, one k*).
With per-axis names the x sweeps still see y through the gyroscopic coupling, and the
fit gives a k*_y from them (to 1e-7 on noiseless sweeps); it is reported, not written:
it rests on the model of the coupling being right, which the sweeps of x test only
indirectly. An axis not calibrated keeps the nominal's Kn in the calibrated set.

One Kn or two. With both axes calibrated on an isotropic nominal set, the file keeps
one Kn when the data do not tell the two k* apart: when the interval of k*_y/k*_x (the
delta method along log k*_y - log k*_x, their correlation included) holds 1. That one
k* is their least-variance combination (generalised least squares on the covariance of
log k*_x and log k*_y). Otherwise, and always on an anisotropic nominal set, Kn =
[k*_x Kn_nom,x, k*_y Kn_nom,y].

What is freed. By default the rotor as greybox frees it (Je, C, H, lambda, Kn, per axis
for an anisotropic nominal set: :func:`mesg.ident.parameters.default_names`), not Kn
alone: the closed-loop response above ~100 Hz is shaped by Je and H, and holding a
nominal rotor a few per cent off biases Kn. Measured on the gyro of the tests (nominal
Je 4 %, C 11 %, spin 3 %, Kn 6.4 % and the gain 2 % off; noiseless sweeps at k = 0, 1,
2 over 2-3000 Hz): k* 7.5e-4 off with Kn alone, 2e-5 with Kn and Je, 3e-6 with Kn, Je
and H, 9e-10 with the whole rotor. C and lambda barely move pos_x (C w is ~1e-3 of the
loop stiffness); with measurement noise the fit finds them undetermined, and, for the
default set only, they are then held at the nominal and the fit repeated (reported as
held): what they bias (the 3e-6 above) is far below the noise's interval (~3e-3 at
1e-5 V/sqrt(Hz)). Likewise a per-axis pair (lambda_x, lambda_y on a rotor whose two
lambdas are equal) whose ratio alone the data do not determine is freed as one factor,
its ratio held at the nominal's (reported as ``lam_y/lam_x``). A parameter that moves
the k* of a swept axis is never held. An
explicit ``names`` is fitted as given (refused when undetermined). The fit starts at
the nominal set, with lambda_x and lambda_y 1 % below and above it when both are
free and equal there (:func:`fit_start`: the closed-loop paths cannot tell them
apart, and their equality is a saddle of the fit).

The scores
----------
Each measured curve |pos_i/excite_i|, the model's curve at each measured k and at k*,
scored over the seed's mid band (10-100 Hz):

* flatness: the largest deviation from 0 dB (the seed's "flat at 0 dB", and the
  reproduction's ``closed_loop_flatness_db``) — the score curves are ranked by;
* ripple: the peak-to-peak dB over the band — reported, not ranked by: it hardly
  depends on k (on the test gyro 0.20-0.26 dB from k = 0 to 2, smallest at k = 0),
  because k shifts the mid-band level by the net spring over the loop stiffness, nearly
  uniformly; the shape within the band is the loop's own;
* the peak: the largest dB over the whole sweep, not the band, and its frequency
  (1/|H|^2 interpolated in f^2 around the largest point, exact for a second-order
  resonance), flagged when it is the sweep's edge. The closed loop's resonance peak
  (Fig. 10's, the reproduction's ``resonance_peak_db``) lies near crossover, 1.6-2.3 kHz
  on the gyros of the tests, far above the band; within the band the largest dB is
  already the flatness.

The model is scored on 201 points over the band and 600 over the swept band; a
measurement on its own points. Flatness is not minimised at k* exactly: at net spring
0 the band's top end still rises with the rotor's inertia toward crossover (Je w^2
against the loop stiffness: +0.23 dB at 100 Hz on the test gyro), and a little
over-compensation (a positive spring) cancels part of it, so the flattest k
(:attr:`AxisCalibration.flattest_k`, reported) lies a few per cent above k* (5.4 % on
the test gyro, where it halves the deviation). Picking k by flatness alone, as Fig. 10
suggests, is biased that way; k* is the net spring's zero. The peak need not be
smallest at k* either with mesg's lag-lead (the reproduction's ``resonance_peak_db``).

The stiffness increase (seed Fig. 11) of axis i is its suspension stiffness at the
design's reference frequency over the uncompensated loop's, |K_i Gc - (1 - k/k*_i)
Kn_i| / |K_i Gc - Kn_i| - 1 with K_i = Ks_i Ka_i Kv_i of the estimate
(:func:`mesg.blocks.controller.suspension_stiffness`), with its interval from k*_i's.

The calibrated set is the nominal one with Kn_cal: a DSP built from it has Kc_i = k*_i
Kc_nom,i, so k = 1 is proper on this gyro. Every other value stays the nominal's; a Gc
designed from the set is re-designed on Kn_cal (its stiffness specification then holds
on this gyro), which :attr:`AxisCalibration.calibrated_score` shows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mesg.blocks.controller import (
    ControllerDesign,
    design_controller,
    suspension_stiffness,
)
from mesg.errors import ConfigurationError, MeasuredDataError, MesgError
from mesg.ident.experiments import (
    Experiment,
    experiment_from_frf,
    experiment_from_sweep,
    loop_options_for,
    path_values,
)
from mesg.ident.greybox import FitSettings, Identification, NotIdentifiableError, identify
from mesg.ident.parameters import default_names
from mesg.loop.config import INPUTS, OUTPUTS, Loop
from mesg.params.model import GyroParams
from mesg.response import FrequencyResponse

#: The seed's mid band (§3.1: "flat (at 0 dB) ... from 10 to 100 Hz"), Hz.
BAND_HZ = (10.0, 100.0)
#: The seed's Fig. 10 cases C1, C2, C3 (:data:`mesg.reproduction_loops.STIFFNESS_RATIOS`).
SEED_RATIOS = (0.0, 1.0, 2.0)
#: The axes, and the path the closed-loop test measures on each.
AXES = ("x", "y")
PATHS = (("excite_x", "pos_x"), ("excite_y", "pos_y"))
#: The path of the closed-loop preset (x).
PATH = PATHS[0]
#: Points of the model's curves over the band and over the swept band.
BAND_POINTS = 201
CURVE_POINTS = 600
#: The factor lambda_x starts below and lambda_y above the nominal's when both are free
#: and equal there (:func:`fit_start`).
LAMBDA_SPLIT = 1.01


def k_star_powers(axis: int) -> dict[str, float]:
    """The free parameters that move k*_i = (Kn/G)_i / (Kn/G)_nom,i of ``axis`` (0: x,
    1: y), and the power each enters with (the bare names move both axes)."""
    suffix = f"_{AXES[axis]}"
    powers = {"Kn": 1.0, "Kn" + suffix: 1.0}
    for base in ("gain", "Kv", "Ka", "Ks"):
        powers[base] = powers[base + suffix] = -1.0
    return powers


# --------------------------------------------------------------------------------------
# Scores: pure functions of a curve
# --------------------------------------------------------------------------------------

def _db(values: np.ndarray) -> np.ndarray:
    return 20.0 * np.log10(np.abs(np.asarray(values)))


def flatness(frequency_hz: np.ndarray, values: np.ndarray,
             band_hz: tuple[float, float] = BAND_HZ) -> tuple[float, float, int]:
    """The flatness of a response over a band.

    Parameters
    ----------
    frequency_hz : ndarray, shape (n,)
    values : ndarray of complex, shape (n,)
        The response (V/V).
    band_hz : (float, float)
        Inclusive.

    Returns
    -------
    deviation_db : float
        max |20 log10 |values|| over the points in the band (0 dB is flat).
    ripple_db : float
        Peak-to-peak 20 log10 |values| over them.
    points : int
        The points in the band; with fewer than 2 both scores are NaN.
    """
    f = np.asarray(frequency_hz, dtype=float)
    inside = (f >= band_hz[0]) & (f <= band_hz[1]) & np.isfinite(np.asarray(values))
    if inside.sum() < 2:
        return math.nan, math.nan, int(inside.sum())
    db = _db(np.asarray(values)[inside])
    return float(np.max(np.abs(db))), float(db.max() - db.min()), int(inside.sum())


def peak(frequency_hz: np.ndarray, values: np.ndarray) -> tuple[float, float, bool]:
    """The largest magnitude of a response and where it is.

    At an interior maximum, 1/|values|^2 through it and its two neighbours is
    interpolated as a parabola in f^2, whose vertex gives the value and the frequency:
    exact for a second-order resonance (1/|H|^2 = (1 - r^2)^2 + (2 zeta r)^2 times a
    constant, r = f/fn, is quadratic in f^2), and the local form of any smooth peak.

    Parameters
    ----------
    frequency_hz : ndarray, shape (n,)
        Increasing, > 0.
    values : ndarray of complex, shape (n,)

    Returns
    -------
    peak_db, peak_hz : float
    at_edge : bool
        The largest point is the first or last: the band does not hold the peak.
    """
    f = np.asarray(frequency_hz, dtype=float)
    magnitude = np.abs(np.asarray(values))
    keep = np.isfinite(magnitude) & (magnitude > 0)
    if not keep.any():
        return math.nan, math.nan, True
    f, magnitude = f[keep], magnitude[keep]
    i = int(np.argmax(magnitude))
    grid = (float(20 * math.log10(magnitude[i])), float(f[i]))
    if i == 0 or i == magnitude.size - 1:
        return (*grid, True)
    x = f[i - 1:i + 2] ** 2 / f[i] ** 2  # scaled: the vertex solve stays well conditioned
    y = magnitude[i] ** 2 / magnitude[i - 1:i + 2] ** 2
    a, b, c = np.polyfit(x, y, 2)
    if not a > 0:  # no curvature to interpolate on (a flat top)
        return (*grid, False)
    vertex = float(np.clip(-b / (2 * a), x[0], x[2]))
    lowest = c + b * vertex + a * vertex * vertex
    if not 0 < lowest <= 1:
        return (*grid, False)
    return (grid[0] - 10 * math.log10(lowest), float(f[i] * math.sqrt(vertex)), False)


@dataclass(frozen=True)
class CurveScore:
    """The Fig. 10 scores of one curve |pos_i/excite_i|.

    Attributes
    ----------
    label : str
        The file, or ``model`` / ``model at k*``.
    k : float
        Its compensation ratio.
    deviation_db : float
        Largest |dB| over the band (flatness; NaN with fewer than 2 points there).
    ripple_db : float
        Peak-to-peak dB over the band.
    band_points : int
    peak_db, peak_hz : float
        Largest dB over the whole curve (the sweep, not the band) and its frequency.
    peak_at_edge : bool
        The largest point is the curve's first or last.
    axis : str
        ``x`` (excite_x -> pos_x) or ``y`` (excite_y -> pos_y).
    """

    label: str
    k: float
    deviation_db: float
    ripple_db: float
    band_points: int
    peak_db: float
    peak_hz: float
    peak_at_edge: bool
    axis: str = "x"


def score_curve(frequency_hz: np.ndarray, values: np.ndarray, *, label: str, k: float,
                band_hz: tuple[float, float] = BAND_HZ, axis: str = "x") -> CurveScore:
    """:func:`flatness` and :func:`peak` of one curve as a :class:`CurveScore`."""
    deviation, ripple, points = flatness(frequency_hz, values, band_hz)
    top, where, edge = peak(frequency_hz, values)
    return CurveScore(label, float(k), deviation, ripple, points, top, where, edge, axis)


# --------------------------------------------------------------------------------------
# The experiments of either axis
# --------------------------------------------------------------------------------------

def _as_x_path(frf: FrequencyResponse, uncertainty: dict | None
               ) -> tuple[FrequencyResponse, dict | None]:
    """The excite_y -> pos_y response of ``frf`` named excite_x -> pos_x, so that the
    closed-loop preset's reader (which names x) weighs and screens it; an unnamed
    single response as it is."""
    if not (set(frf.inputs) <= set(INPUTS) and set(frf.outputs) <= set(OUTPUTS)):
        return frf, uncertainty
    source, output = PATHS[1]
    if source not in frf.inputs or output not in frf.outputs:
        held = ", ".join(f"{i} -> {o}" for i in frf.inputs for o in frf.outputs)
        raise MeasuredDataError(f"{frf.metadata.get('source', 'the file')}: holds {held}, "
                                f"not {source} -> {output} (the y axis's closed-loop path)")
    single = frf.select((source,), (output,))
    renamed = FrequencyResponse(single.frequency_hz, single.data, (PATH[0],), (PATH[1],),
                                single.metadata)
    half = None if uncertainty is None else uncertainty.get(PATHS[1])
    return renamed, (None if half is None else {PATH: half})


def closed_loop_experiment(frf: FrequencyResponse, axis: int, *,
                           uncertainty: dict | None = None, **options
                           ) -> tuple[Experiment, int]:
    """The closed-loop :class:`~mesg.ident.experiments.Experiment` of one axis of a
    measured FRF: :func:`~mesg.ident.experiments.experiment_from_frf` of the test
    ``closed-loop`` on excite_x -> pos_x (``axis`` 0) or excite_y -> pos_y (1; the same
    test on the other axis, which the preset does not name).

    Parameters
    ----------
    frf : FrequencyResponse
    axis : int
    uncertainty : dict, optional
        (input, output) -> confidence half-width per point.
    **options
        ``options``, ``stiffness_comp``, ``digital``, ``name``, ``nyquist_hz``,
        ``blocks``, ``confidence`` of :func:`~mesg.ident.experiments.experiment_from_frf`.

    Returns
    -------
    (Experiment, int)
        The experiment and the points left out.

    Raises
    ------
    MeasuredDataError
        A file with signal names that does not hold the axis's path.
    """
    if axis == 0:
        return experiment_from_frf(frf, "closed-loop", path=PATH, uncertainty=uncertainty,
                                   **options)
    renamed, half = _as_x_path(frf, uncertainty)
    experiment, dropped = experiment_from_frf(renamed, "closed-loop", path=PATH,
                                              uncertainty=half, **options)
    return replace(experiment, paths=(PATHS[1],)), dropped


def closed_loop_sweep_experiment(result, axis: int, **options) -> Experiment:
    """The closed-loop :class:`~mesg.ident.experiments.Experiment` of a virtual sweep of
    ``axis`` (:func:`~mesg.ident.experiments.experiment_from_sweep`; for y, a sweep of
    excite_y -> pos_y of the closed-loop preset's loop). ``options``: those of
    :func:`~mesg.ident.experiments.experiment_from_sweep`."""
    if axis == 0:
        return experiment_from_sweep(result, "closed-loop", **options)
    frf = result.frf
    if (frf.inputs, frf.outputs) != ((PATHS[1][0],), (PATHS[1][1],)):
        raise ConfigurationError(f"closed_loop_sweep_experiment: a sweep of "
                                 f"{', '.join(frf.inputs)} -> {', '.join(frf.outputs)}; "
                                 "the y axis's closed-loop sweep is excite_y -> pos_y")
    renamed = FrequencyResponse(frf.frequency_hz, frf.data, (PATH[0],), (PATH[1],),
                                frf.metadata)
    experiment = experiment_from_sweep(replace(result, frf=renamed), "closed-loop",
                                       **options)
    return replace(experiment, paths=(PATHS[1],))


def experiment_axes(experiment: Experiment) -> tuple[int, ...]:
    """The axes whose closed-loop path ``experiment`` measures."""
    return tuple(axis for axis, path in enumerate(PATHS) if path in experiment.paths)


# --------------------------------------------------------------------------------------
# The calibration
# --------------------------------------------------------------------------------------

def _kn_over_gain(params: GyroParams, axis: int) -> float:
    e = params.electronics
    return e.Kn[axis] / (e.Kv[axis] * e.Ka[axis] * e.Ks[axis])


def compensation_ratio(plant: GyroParams, nominal: GyroParams, axis: int = 0) -> float:
    """k*_i = (Kn/G)_i / (Kn/G)_nom,i, G = Kv Ka Ks: the ratio whose net spring on
    ``axis`` (0: x, 1: y) is 0 on ``plant`` with Kc built from ``nominal``."""
    return _kn_over_gain(plant, axis) / _kn_over_gain(nominal, axis)


def calibrated_params(nominal: GyroParams, k_star: float | tuple[float, float]
                      ) -> GyroParams:
    """``nominal`` with Kn_i scaled by k*_i (one ``k_star`` for both axes, or one per
    axis; 1 keeps an axis's): the set whose Kc makes k = 1 proper (every other value
    the nominal's)."""
    factors = (k_star, k_star) if isinstance(k_star, int | float) else tuple(k_star)
    kn = nominal.electronics.Kn
    return replace(nominal, electronics=replace(
        nominal.electronics, Kn=(factors[0] * kn[0], factors[1] * kn[1])))


@dataclass(frozen=True)
class AxisCalibration:
    """The calibration of one axis (:attr:`StiffnessCalibration.axes`).

    Attributes
    ----------
    axis : str
        ``x`` or ``y``.
    calibrated : bool
        k* of this axis is written into the calibrated set.
    status : str
        Why it is not (``""`` when it is): no sweep of the axis, its Kn not free or held.
    swept : bool
        The data hold this axis's closed-loop path.
    k_star, k_lower, k_upper : float
        The fit's k*_i and its interval (NaN when the axis's Kn is not free). For an
        axis not calibrated but fitted, the value the coupling gives: reported, not
        written.
    kn_nominal : float
        Kn_i of the nominal set, N m/rad.
    kn_calibrated, kn_lower, kn_upper : float
        Kn_i of the calibrated set and its interval (the nominal's, and NaN, NaN, on an
        axis not calibrated).
    written_k : float
        Kn_cal,i / Kn_nom,i (1 on an axis not calibrated; the combined k* when one Kn
        is written).
    increase_pct, increase_lower, increase_upper : float
        The suspension-stiffness increase ``written_k`` gives over no compensation, %
        (NaN on an axis not calibrated).
    measured_increase_pct : tuple of float
        The same at each of :attr:`StiffnessCalibration.ratios` (NaN on an axis not
        calibrated).
    predicted : CurveScore or None
        The fitted model at ``written_k`` on this axis's path (None: not swept or not
        calibrated).
    flattest_k : float
        The k whose model curve deviates least from 0 dB over the band (NaN: none).
    flattest : CurveScore or None
    calibrated_score : CurveScore or None
        The model with the DSP built from the calibrated set at k = 1 (Gc re-designed on
        it), this axis's path; None when not swept or when that design fails.
    calibrated_increase_pct : float
        The stiffness increase of that DSP on this axis (NaN on an axis not calibrated
        or when the design fails).
    """

    axis: str
    calibrated: bool
    status: str
    swept: bool
    k_star: float
    k_lower: float
    k_upper: float
    kn_nominal: float
    kn_calibrated: float
    kn_lower: float
    kn_upper: float
    written_k: float
    increase_pct: float
    increase_lower: float
    increase_upper: float
    measured_increase_pct: tuple[float, ...]
    predicted: CurveScore | None
    flattest_k: float
    flattest: CurveScore | None
    calibrated_score: CurveScore | None
    calibrated_increase_pct: float

    def to_dict(self) -> dict:
        """JSON-ready."""
        out = dict(vars(self))
        for key in ("predicted", "flattest", "calibrated_score"):
            out[key] = None if out[key] is None else vars(out[key])
        out["measured_increase_pct"] = list(self.measured_increase_pct)
        return out


@dataclass(frozen=True)
class StiffnessCalibration:
    """The result of :func:`calibrate_stiffness`.

    Attributes
    ----------
    axes : (AxisCalibration, AxisCalibration)
        x and y.
    one_k_star : (float, float, float) or None
        The k* of both axes and its interval when the calibrated set has one k* (the
        fit ties the axes, or both are calibrated on an isotropic nominal and agree);
        None: per axis.
    ratio : (float, float, float) or None
        k*_y/k*_x and its interval when both axes are fitted per axis; None otherwise.
    confidence : float
    band_hz : (float, float)
    measured : tuple of CurveScore
        Per experiment, its own points.
    modelled : tuple of CurveScore
        Per experiment, the fitted model at its k (on its points; peak on the dense
        grid).
    ratios : tuple of float
        The experiments' k, each once, in their order.
    reference_hz : float
        The design's reference frequency of the stiffness increase.
    calibrated : GyroParams
        The nominal set with Kn_cal (:func:`calibrated_params`).
    names, held : tuple of str
        Fitted, and held at the nominal because the data did not determine them (a
        ratio ``X_y/X_x``: X freed as one factor for both axes instead).
    identification : Identification
    frequency_hz : ndarray
        The dense grid of the model curves.
    curves : dict
        The fitted model's pos_i/excite_i on ``frequency_hz``: key (axis, k) at each
        measured k, (axis, ``"k*"``) at the axis's written k*, (axis,
        ``"calibrated"``) for the calibrated set at k = 1 (axis ``"x"`` or ``"y"``).
    """

    axes: tuple[AxisCalibration, AxisCalibration]
    one_k_star: tuple[float, float, float] | None
    ratio: tuple[float, float, float] | None
    confidence: float
    band_hz: tuple[float, float]
    measured: tuple[CurveScore, ...]
    modelled: tuple[CurveScore, ...]
    ratios: tuple[float, ...]
    reference_hz: float
    calibrated: GyroParams
    names: tuple[str, ...]
    held: tuple[str, ...]
    identification: Identification
    frequency_hz: np.ndarray
    curves: dict

    @property
    def swept_axes(self) -> tuple[AxisCalibration, ...]:
        """The axes the data sweep."""
        return tuple(a for a in self.axes if a.swept)

    def _one(self, index: int) -> float:
        if self.one_k_star is None:
            raise ConfigurationError(
                f"this calibration has a k* per axis (k*_x = {self.axes[0].k_star:.6g}, "
                f"k*_y = {self.axes[1].k_star:.6g}): read StiffnessCalibration.axes")
        return self.one_k_star[index]

    @property
    def k_star(self) -> float:
        """The one k* of both axes (refused when each axis has its own)."""
        return self._one(0)

    @property
    def k_lower(self) -> float:
        """Lower end of the one k*'s interval."""
        return self._one(1)

    @property
    def k_upper(self) -> float:
        """Upper end of the one k*'s interval."""
        return self._one(2)

    def to_dict(self) -> dict:
        """JSON-ready (the identification's own :meth:`~Identification.to_dict` under
        ``identification``; ``k_star`` and its interval null when each axis has its
        own)."""
        one = self.one_k_star or (None, None, None)
        x = self.axes[0]
        return {
            "k_star": one[0], "k_lower": one[1], "k_upper": one[2],
            "kn_nominal": x.kn_nominal if self.one_k_star else None,
            "kn_calibrated": x.kn_calibrated if self.one_k_star else None,
            "per_axis": self.one_k_star is None,
            "axes": [a.to_dict() for a in self.axes],
            "ratio_y_over_x": None if self.ratio is None else list(self.ratio),
            "confidence": self.confidence, "band_hz": list(self.band_hz),
            "measured": [vars(s) for s in self.measured],
            "modelled": [vars(s) for s in self.modelled],
            "stiffness_comp": list(self.ratios), "reference_hz": self.reference_hz,
            "calibrated_kn": list(self.calibrated.electronics.Kn),
            "names": list(self.names), "held": list(self.held),
            "identification": self.identification.to_dict(),
        }


def _check(experiments: Sequence[Experiment]) -> None:
    if not experiments:
        raise ConfigurationError("calibrate_stiffness: no experiment given")
    for e in experiments:
        if not isinstance(e, Experiment):
            raise ConfigurationError(f"calibrate_stiffness: {e!r} is not a "
                                     "mesg.ident.Experiment")
        if e.options.configuration.value not in ("stiffness", "plain") or \
                e.options.configuration.has_inner or not experiment_axes(e):
            raise ConfigurationError(
                f"calibrate_stiffness: {e.name} is a {e.test} experiment of the "
                f"{e.options.configuration.value} loop measuring "
                f"{', '.join(f'{i} -> {o}' for i, o in e.paths)}; the calibration fits "
                "closed-loop sweeps (the stiffness loop, excite_x -> pos_x or "
                "excite_y -> pos_y)")


def kn_names(swept: Sequence[int]) -> tuple[str, ...]:
    """The names that free Kn on one of the ``swept`` axes: ``Kn`` and ``Kn_x`` / ``Kn_y``
    (one of them must be free: k* is Kn relative to the gain)."""
    return ("Kn", *(f"Kn_{AXES[axis]}" for axis in swept))


def _check_names(names: Sequence[str], swept: Sequence[int]) -> None:
    allowed = kn_names(swept)
    if not set(names) & set(allowed):
        raise ConfigurationError(
            f"calibrate_stiffness: names {', '.join(names) or '()'}: {allowed[0]} (or "
            f"{' or '.join(allowed[1:])}) must be free: k* is Kn relative to the gain")


def fit_start(nominal: GyroParams, names: Sequence[str]) -> GyroParams:
    """Where the fit starts: ``nominal``, but with lambda_x divided and lambda_y
    multiplied by :data:`LAMBDA_SPLIT` when both are free and the nominal has them equal.

    A closed-loop path pos_i/excite_i sees the two lambdas only as an unordered pair:
    swapping them leaves it unchanged but for rounding (measured on an anisotropic
    rotor: 1e-16 continuous, 3e-15 in the DSP, while the cross path pos_y/excite_x,
    which calibrate does not fit, moves by 15 %). The fit has two equal minima, and
    lambda_x = lambda_y is the saddle between them, where the cost's slope along
    lambda_x - lambda_y vanishes and the solver stops (measured on the trial's rotor
    from noiseless y sweeps: cost 2.3e6 against 740 at either minimum). Which minimum
    the fit lands in does not move k*: Kn agrees in both to 1e-9 (and the calibrated
    set writes the nominal's lambda)."""
    lam = nominal.rotor.lam
    if not {"lam_x", "lam_y"} <= set(names) or lam[0] != lam[1]:
        return nominal
    return replace(nominal, rotor=replace(nominal.rotor, lam=(lam[0] / LAMBDA_SPLIT,
                                                              lam[1] * LAMBDA_SPLIT)))


def _fit(experiments, nominal, design, names, settings, hold, protected, progress
         ) -> tuple[Identification, tuple[str, ...]]:
    """identify from :func:`fit_start`, holding the undetermined parameters that do not
    move a swept axis's k* (``protected``) at the nominal."""
    free, held = list(names), []
    while True:
        try:
            return identify(experiments, fit_start(nominal, free), nominal=nominal,
                            design=design, names=free, settings=settings,
                            progress=progress), _held_names(held)
        except NotIdentifiableError as error:
            pair = _undetermined_axis_ratio(error, free) if hold else None
            if pair is not None:
                free = [pair if n == f"{pair}_x" else n for n in free if n != f"{pair}_y"]
                held.append(f"{pair}_y/{pair}_x")
                if progress is not None:
                    progress(f"held at the nominal (not determined by the data): the ratio "
                             f"{pair}_y/{pair}_x; fitting {', '.join(free)}")
                continue
            wide = error.kind == "wide"  # not a rank deficiency
            if not (hold and wide and len(error.parameters) < len(free)) or \
                    any(p in protected for p in error.parameters):
                raise
            held += [str(p) for p in error.parameters]
            free = [n for n in free if n not in error.parameters]
            if progress is not None:
                progress(f"held at the nominal (not determined by the data): "
                         f"{', '.join(error.parameters)}; fitting {', '.join(free)}")


def _held_names(held: Sequence[str]) -> tuple[str, ...]:
    """``held`` with a ratio X_y/X_x and then X itself both held written X_x, X_y."""
    out = list(held)
    for base in ("Je", "C", "lam"):
        ratio = f"{base}_y/{base}_x"
        if ratio in out and base in out:
            out[out.index(ratio)] = f"{base}_x"
            out[out.index(base)] = f"{base}_y"
    return tuple(out)


def _undetermined_axis_ratio(error: NotIdentifiableError, free: Sequence[str]
                             ) -> str | None:
    """``X`` when all the data leave undetermined is the ratio X_x/X_y of a rotor value
    freed per axis (Je, C, lambda): the fit then frees X for both axes by one factor,
    holding the nominal's ratio. (lambda_x/lambda_y at lambda_x = lambda_y: the closed-
    loop paths see the lambdas as an unordered pair, :func:`fit_start`, and the slope
    along their ratio vanishes where they are equal.)"""
    if error.kind != "rank" or len(error.combinations) != 1:
        return None
    involved = set(error.parameters)
    for base in ("Je", "C", "lam"):
        if involved == {f"{base}_x", f"{base}_y"} <= set(free):
            return base
    return None


def _tied(names: Sequence[str]) -> bool:
    """The names move k*_x and k*_y by one factor (no per-axis Kn or gain free)."""
    x, y = k_star_powers(0), k_star_powers(1)
    return all(x.get(n, 0.0) == y.get(n, 0.0) for n in names)


@dataclass(frozen=True)
class _LogKStar:
    """log k*_x, log k*_y, their covariance and the t factor of the interval."""

    values: np.ndarray
    covariance: np.ndarray
    t: float

    def interval(self, weights: np.ndarray) -> tuple[float, float, float]:
        """exp of weights . log k* with its interval (the delta method)."""
        centre = float(weights @ self.values)
        sigma = math.sqrt(max(float(weights @ self.covariance @ weights), 0.0))
        return (math.exp(centre), math.exp(centre - self.t * sigma),
                math.exp(centre + self.t * sigma))

    def combined(self) -> tuple[float, float, float]:
        """The least-variance combination of the two (equal weights when their
        covariance is singular, e.g. tied)."""
        ones = np.ones(2)
        try:
            solved = np.linalg.solve(self.covariance, ones)
        except np.linalg.LinAlgError:
            solved = ones
        if not (np.all(np.isfinite(solved)) and solved.sum() > 0):
            solved = ones
        return self.interval(solved / solved.sum())


def _shared_k_star(logs: _LogKStar, tied: bool, calibrated: Sequence[bool],
                   isotropic_nominal: bool
                   ) -> tuple[tuple[float, float, float] | None,
                              tuple[float, float, float] | None]:
    """(the one k* of both axes or None, k*_y/k*_x or None), each with its interval.

    One k*: the fit ties the axes (x's, which is y's), or both are calibrated on an
    isotropic nominal set and the interval of k*_y/k*_x holds 1 (their least-variance
    combination). The ratio is given whenever the axes are fitted apart."""
    ratio = None if tied else logs.interval(np.array([-1.0, 1.0]))
    if tied:
        return (logs.interval(np.array([1.0, 0.0])) if any(calibrated) else None), None
    if all(calibrated) and isotropic_nominal and ratio[1] <= 1.0 <= ratio[2]:
        return logs.combined(), ratio
    return None, ratio


def _log_k_star(result: Identification, nominal: GyroParams) -> _LogKStar:
    """The delta method on log k*_i (exact in the fit's log coordinates)."""
    from scipy.special import stdtrit

    gradient = np.array([[k_star_powers(axis).get(n, 0.0) for n in result.names]
                         for axis in range(2)])
    covariance = result.correlation * np.outer(result.relative_std, result.relative_std)
    values = np.log([compensation_ratio(result.estimate, nominal, axis) for axis in (0, 1)])
    t = float(stdtrit(result.dof, 0.5 + result.confidence / 2))
    return _LogKStar(values, gradient @ covariance @ gradient.T, t)


def _axis_increase(design: ControllerDesign, plant: GyroParams, axis: int,
                   fraction: float) -> float:
    """100 (S(fraction)/S(0) - 1) of ``axis`` at the design's reference: ``fraction`` =
    k/k*_i, the share of the axis's proper compensation applied."""
    e = plant.electronics
    gain = e.Kv[axis] * e.Ka[axis] * e.Ks[axis]
    value = gain * complex(design.controller(np.array([2j * np.pi * design.reference_hz]))[0])
    kn = e.Kn[axis]
    return 100.0 * (float(suspension_stiffness(value, kn, fraction))
                    / float(suspension_stiffness(value, kn, 0.0)) - 1.0)


def _kn_scaled(plant: GyroParams, axis: int, factor: float) -> GyroParams:
    kn = list(plant.electronics.Kn)
    kn[axis] *= factor
    return replace(plant, electronics=replace(plant.electronics, Kn=tuple(kn)))


def _status(axis: int, names: Sequence[str], held: Sequence[str], swept: Sequence[int],
            tied: bool) -> str:
    """Why ``axis`` is not calibrated; "" when it is."""
    own = ("Kn", f"Kn_{AXES[axis]}")
    if any(n in held for n in own):
        return f"Kn_{AXES[axis]} not determined by the data (held at the nominal)"
    if not any(n in names for n in own):
        return f"Kn_{AXES[axis]} not free"
    if axis in swept or (tied and swept):
        return ""
    source, output = PATHS[axis]
    return (f"no {source} -> {output} sweep (the {AXES[1 - axis]} sweeps see the "
            f"{AXES[axis]} axis only through the gyroscopic coupling)")


def calibrate_stiffness(experiments: Sequence[Experiment], nominal: GyroParams, *,
                        design: ControllerDesign | None = None,
                        names: Sequence[str] | None = None, hold_undetermined: bool = True,
                        settings: FitSettings | None = None,
                        band_hz: tuple[float, float] = BAND_HZ,
                        progress: Callable[[str], None] | None = None
                        ) -> StiffnessCalibration:
    """The proper stiffness-compensation ratio k* of each axis from closed-loop sweeps.

    Parameters
    ----------
    experiments : sequence of Experiment
        Closed-loop (or stiffness) sweeps, excite_x -> pos_x or excite_y -> pos_y, each
        at its own k (:func:`closed_loop_experiment`, :func:`closed_loop_sweep_experiment`,
        :func:`mesg.ident.experiments.experiment_from_sweep`).
    nominal : GyroParams
        The set the measured DSP was designed from (its Gc and Kc); the fit starts there.
    design : ControllerDesign, optional
        The DSP's controller; default: designed from ``nominal``.
    names : sequence of str, optional
        Free parameters; default :func:`mesg.ident.parameters.default_names` of
        ``nominal`` (the rotor and Kn, per axis for an anisotropic set). Kn, or the Kn
        of a swept axis, must be among them.
    hold_undetermined : bool
        Hold at the nominal, and fit again without, the parameters the data do not
        determine (unless they move a swept axis's k*); False: refuse them.
    settings : FitSettings, optional
        Default: no random start.
    band_hz : (float, float)
        The flatness band (the seed's 10-100 Hz).
    progress : callable, optional
        Called with one line per fit start and per held parameter.

    Returns
    -------
    StiffnessCalibration

    Raises
    ------
    ConfigurationError
        No experiment, one that is not a closed-loop sweep, Kn not free, a bad band.
    NotIdentifiableError, IdentificationError
        From :func:`mesg.ident.greybox.identify` (k* is then not determined).
    """
    experiments = tuple(experiments)
    _check(experiments)
    swept = tuple(sorted({a for e in experiments for a in experiment_axes(e)}))
    names = tuple(default_names(nominal) if names is None else names)
    _check_names(names, swept)
    if not (0 < band_hz[0] < band_hz[1] and math.isfinite(band_hz[1])):
        raise ConfigurationError(f"calibrate_stiffness: band_hz = {band_hz!r}: expected "
                                 "0 < low < high")
    design = design_controller(nominal) if design is None else design
    settings = settings or FitSettings(random_starts=0)
    protected = {n for axis in swept for n in k_star_powers(axis)}
    result, held = _fit(experiments, nominal, design, names, settings, hold_undetermined,
                        protected, progress)
    tied = _tied(result.names)
    logs = _log_k_star(result, nominal)
    fits = [logs.interval(np.eye(2)[axis]) for axis in (0, 1)]
    if tied:  # one factor moves both: equal but for rounding, and one number
        fits[1] = fits[0]
    statuses = [_status(axis, result.names, held, swept, tied) for axis in (0, 1)]
    calibrated_axes = [not s for s in statuses]
    for axis in (0, 1):
        if not any(n in result.names for n in ("Kn", f"Kn_{AXES[axis]}")):
            fits[axis] = (math.nan,) * 3  # the model's assumption, not an estimate
    one, ratio = _shared_k_star(logs, tied, calibrated_axes, nominal.isotropic)
    written = [one[0] if one else (fits[a][0] if calibrated_axes[a] else 1.0)
               for a in (0, 1)]
    written_interval = [(one or fits[a]) if calibrated_axes[a] else (math.nan,) * 3
                        for a in (0, 1)]
    calibrated = calibrated_params(nominal, tuple(written))

    estimate, digital, base = result.estimate, experiments[0].digital, experiments[0].options
    f_lo = min(float(e.frequency_hz[0]) for e in experiments)
    f_hi = max(float(e.frequency_hz[-1]) for e in experiments)
    dense = np.geomspace(f_lo, f_hi, CURVE_POINTS) if f_hi > f_lo else np.array([f_lo])
    band = np.geomspace(band_hz[0], band_hz[1], BAND_POINTS)

    def curve(k: float, f: np.ndarray, axis: int, set_: GyroParams = nominal,
              design_: ControllerDesign = design) -> np.ndarray:
        loop = Loop(estimate, set_, design_, loop_options_for("closed-loop", base, k))
        return path_values(loop, f, (PATHS[axis],), digital)[:, 0]

    def model(k: float, label: str, axis: int, set_: GyroParams = nominal,
              design_: ControllerDesign = design, grid: np.ndarray | None = None
              ) -> tuple[CurveScore, np.ndarray]:
        """The model's score at k on ``axis``: its flatness on ``grid`` (a measured
        curve's own frequencies, so that the two compare point for point; default the
        dense band), its peak on the dense axis."""
        at = band if grid is None else grid
        inner, outer = curve(k, at, axis, set_, design_), curve(k, dense, axis, set_, design_)
        deviation, ripple, points = flatness(at, inner, band_hz)
        top, where, edge = peak(dense, outer)
        return CurveScore(label, float(k), deviation, ripple, points, top, where, edge,
                          AXES[axis]), outer

    curves: dict = {}
    measured, modelled = [], []
    for e in experiments:
        for axis in experiment_axes(e):
            column = e.paths.index(PATHS[axis])
            measured.append(score_curve(e.frequency_hz, e.data[:, column], label=e.name,
                                        k=e.options.k, band_hz=band_hz, axis=AXES[axis]))
            score, curves[AXES[axis], e.options.k] = model(e.options.k, "model", axis,
                                                           grid=e.frequency_hz)
            modelled.append(score)
    ratios = tuple(dict.fromkeys(e.options.k for e in experiments))
    try:
        design_cal = design_controller(calibrated)
    except MesgError:
        design_cal = None
    axes = []
    for axis in (0, 1):
        name, own = AXES[axis], fits[axis][0]
        predicted = flattest = calibrated_score = None
        flattest_k = calibrated_increase = math.nan
        increase = (math.nan,) * 3
        at_k = tuple(math.nan for _ in ratios)
        if calibrated_axes[axis]:
            k_axis = written[axis]
            ends = [_axis_increase(design, _kn_scaled(estimate, axis, r / own), axis, 1.0)
                    for r in written_interval[axis][1:]]
            increase = (_axis_increase(design, estimate, axis, k_axis / own),
                        min(ends), max(ends))
            at_k = tuple(_axis_increase(design, estimate, axis, k / own) for k in ratios)
            if axis in swept:
                predicted, curves[name, "k*"] = model(k_axis, f"model at k*_{name}"
                                                      if one is None else "model at k*",
                                                      axis)
                flattest_k = _flattest(lambda k, a=axis: flatness(band, curve(k, band, a),
                                                                  band_hz)[0], k_axis)
                flattest, _ = model(flattest_k, "flattest model", axis)
                if design_cal is not None:
                    calibrated_score, curves[name, "calibrated"] = model(
                        1.0, "calibrated set, k = 1", axis, calibrated, design_cal)
            if design_cal is not None:
                calibrated_increase = _axis_increase(design_cal, estimate, axis, 1.0)
        kn_nominal = nominal.electronics.Kn[axis]
        axes.append(AxisCalibration(
            name, calibrated_axes[axis], statuses[axis], axis in swept, *fits[axis],
            kn_nominal, calibrated.electronics.Kn[axis],
            written_interval[axis][1] * kn_nominal, written_interval[axis][2] * kn_nominal,
            written[axis], *increase, at_k, predicted, flattest_k, flattest,
            calibrated_score, calibrated_increase))
    return StiffnessCalibration(
        tuple(axes), one, ratio, result.confidence, tuple(band_hz), tuple(measured),
        tuple(modelled), ratios, design.reference_hz, calibrated, result.names, held,
        result, dense, curves)


def _flattest(deviation: Callable[[float], float], k_star: float) -> float:
    """The k in [k*/2, 2 k*] of the smallest model deviation from 0 dB."""
    from scipy.optimize import minimize_scalar

    found = minimize_scalar(deviation, bounds=(0.5 * k_star, 2.0 * k_star), method="bounded",
                            options={"xatol": 1e-5 * k_star})
    return float(found.x)


def calibration_figure(result: StiffnessCalibration, experiments: Sequence[Experiment],
                       title: str):
    """Seed Fig. 10 of a calibration, one row per swept axis: each measured
    |pos_i/excite_i| (markers), the fitted model at its k (line, same colour) and at the
    axis's k* (black), over the swept band and over the flatness band; the legend
    beside the panels, off the data.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    rows = [axis for axis in (0, 1) if result.axes[axis].swept]
    figure = Figure(figsize=(12.5, 4.6 * len(rows)), layout="constrained")
    grid = np.atleast_2d(figure.subplots(len(rows), 2, squeeze=False))
    f = result.frequency_hz
    low, high = result.band_hz
    for row, axis in zip(grid, rows, strict=True):
        name = AXES[axis]
        source, output = PATHS[axis]
        calibration = result.axes[axis]
        own = [(e, s) for e, s in _scored(experiments, result.measured) if s.axis == name]
        for ax, zoom in zip(row, (False, True), strict=True):
            for i, (e, score) in enumerate(own):
                data = e.data[:, e.paths.index(PATHS[axis])]
                color = f"C{i % 10}"
                ax.semilogx(e.frequency_hz, _db(data), "o", ms=3.5, color=color,
                            label=e.name if "k=" in e.name else f"{e.name} (k = {score.k:g})")
                ax.semilogx(f, _db(result.curves[name, score.k]), "-", lw=1.0, color=color)
            if (name, "k*") in result.curves:
                ax.semilogx(f, _db(result.curves[name, "k*"]), "-", lw=2.2, color="k",
                            label=f"model at k*{'' if result.one_k_star else '_' + name} = "
                                  f"{calibration.written_k:.5g}")
            ax.axhline(0.0, color="0.4", lw=0.6)
            ax.axvspan(low, high, color="0.92", zorder=0)
            ax.set_xlabel("frequency (Hz)")
            ax.set_ylabel("magnitude, dB")
            ax.grid(True, which="both", alpha=0.3)
            if zoom:
                ax.set_xlim(low, high)
                inside = (f >= low) & (f <= high)
                values = np.concatenate([_db(c[inside]) for key, c in result.curves.items()
                                         if key[0] == name])
                span = max(0.5, float(np.max(np.abs(values))) * 1.1)
                ax.set_ylim(-span, span)
                ax.set_title(f"{low:g}-{high:g} Hz: deviation from 0 dB", fontsize=9)
                ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                          borderaxespad=0.0)
            else:
                ax.set_title(f"|{output} / {source}|, closed loop (seed Fig. 10)",
                             fontsize=9)
    figure.suptitle(title, fontsize=10)
    return figure


def _scored(experiments: Sequence[Experiment], measured: Sequence[CurveScore]
            ) -> list[tuple[Experiment, CurveScore]]:
    """Each score of ``measured`` with its experiment (an experiment scores once per
    axis it sweeps, in order)."""
    pairs = [(e, axis) for e in experiments for axis in experiment_axes(e)]
    return [(e, score) for (e, _), score in zip(pairs, measured, strict=True)]
