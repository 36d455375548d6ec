"""Stiffness-compensation calibration: the best ratio k from closed-loop sweeps (seed
§3.1, Figs. 10-11), fitted rather than picked, and the calibrated Kn that makes k = 1
proper on this gyro.

The physics
-----------
With compensation ratio k the torquer's net spring is (:attr:`mesg.loop.Loop.
net_stiffness`)

    net(k) = k Kn_nom G/G_nom - Kn,    G = Kv Ka Ks,

so proper compensation (net 0) is k* = (Kn/G) / (Kn_nom/G_nom). An electrical sweep sees
the rotor only relative to the gain (:mod:`mesg.ident.greybox`), which is exactly the
ratio k* needs: k* does not depend on how the fit splits Kn from G. The calibration
therefore fits the plant to every closed-loop sweep at once (:func:`~mesg.ident.
greybox.identify`, each sweep with its own k and the DSP it ran) and reads k* off the
estimate; its 95 % interval is the delta method on the fit's covariance along
log k* = log Kn_x - log G_x (exact: k* is a product of powers of the free parameters).
One sweep at one k already determines k* (measured: 1e-9 from a noiseless sweep at k
= 0, 1 or 2 alike); several k add information, they are not needed.

What is freed. By default the rotor as greybox frees it (Je, C, H, lambda, Kn), not Kn
alone: the closed-loop response above ~100 Hz is shaped by Je and H, and holding a
nominal rotor a few per cent off biases Kn. Measured on the gyro of the tests (nominal
Je 4 %, C 11 %, spin 3 %, Kn 6.4 % and the gain 2 % off; noiseless sweeps at k = 0, 1,
2 over 2-3000 Hz): k* 7.5e-4 off with Kn alone, 2e-5 with Kn and Je, 3e-6 with Kn, Je
and H, 9e-10 with the whole rotor. C and lambda barely move pos_x (C w is ~1e-3 of the
loop stiffness); with measurement noise the fit finds them undetermined, and, for the
default set only, they are then held at the nominal and the fit repeated (reported as
held): what they bias (the 3e-6 above) is far below the noise's interval (~3e-3 at
1e-5 V/sqrt(Hz)). An explicit ``names`` is fitted as given (refused when undetermined).
Kn (or Kn_x) must be free.

The scores
----------
Each measured curve |pos_x/excite_x|, the model's curve at each measured k and at k*,
scored over the seed's mid band (10-100 Hz):

* flatness: the largest deviation from 0 dB (the seed's "flat at 0 dB", and the
  reproduction's ``closed_loop_flatness_db``) — the score curves are ranked by;
* ripple: the peak-to-peak dB over the band — reported, not ranked by: it hardly
  depends on k (on the test gyro 0.20-0.26 dB from k = 0 to 2, smallest at k = 0),
  because k shifts the mid-band level by the net spring over the loop stiffness, nearly
  uniformly; the shape within the band is the loop's own;
* the peak: the largest dB over the swept band and its frequency (1/|H|^2 interpolated
  in f^2 around the largest point, exact for a second-order resonance), flagged when it
  is the band's edge.

The model is scored on 201 points over the band and 600 over the swept band; a
measurement on its own points. Flatness is not minimised at k* exactly: at net spring
0 the band's top end still rises with the rotor's inertia toward crossover (Je w^2
against the loop stiffness: +0.23 dB at 100 Hz on the test gyro), and a little
over-compensation (a positive spring) cancels part of it, so the flattest k
(:attr:`StiffnessCalibration.flattest_k`, reported) lies a few per cent above k* (5.4 %
on the test gyro, where it halves the deviation). Picking k by flatness alone, as
Fig. 10 suggests, is biased that way; k* is the net spring's zero. The peak need not be
smallest at k* either with mesg's lag-lead (the reproduction's ``resonance_peak_db``).

The stiffness increase (seed Fig. 11) is the suspension stiffness at the design's
reference frequency over the uncompensated loop's, |Ks Ka Kv Gc - (1 - k/k*) Kn| /
|Ks Ka Kv Gc - Kn| - 1 (:func:`mesg.blocks.controller.suspension_stiffness`; at k* it is
:func:`~mesg.blocks.controller.stiffness_increase_pct` on the estimate), with its
interval from k*'s.

The calibrated set is the nominal one with Kn_cal = k* Kn_nom on both axes (the loop has
one ratio k; the closed-loop test excites x): a DSP built from it has Kc = k* Kc_nom, so
k = 1 is proper on this gyro. Every other value stays the nominal's; a Gc designed from
the set is re-designed on Kn_cal (its stiffness specification then holds on this gyro),
which :attr:`StiffnessCalibration.calibrated_score` shows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mesg.blocks.controller import (
    ControllerDesign,
    design_controller,
    design_plant,
    stiffness_increase_pct,
    suspension_stiffness,
)
from mesg.errors import ConfigurationError, MesgError
from mesg.ident.experiments import Experiment, loop_options_for, path_values
from mesg.ident.greybox import FitSettings, Identification, NotIdentifiableError, identify
from mesg.ident.parameters import default_names
from mesg.loop.config import Loop
from mesg.params.model import GyroParams

#: The seed's mid band (§3.1: "flat (at 0 dB) ... from 10 to 100 Hz"), Hz.
BAND_HZ = (10.0, 100.0)
#: The seed's Fig. 10 cases C1, C2, C3 (:data:`mesg.reproduction_loops.STIFFNESS_RATIOS`).
SEED_RATIOS = (0.0, 1.0, 2.0)
#: The path the closed-loop test measures.
PATH = ("excite_x", "pos_x")
#: Points of the model's curves over the band and over the swept band.
BAND_POINTS = 201
CURVE_POINTS = 600
#: Parameters that move k* = (Kn/G)_x / (Kn/G)_nom, and the power they enter with.
_KSTAR_POWERS = {"Kn": 1.0, "Kn_x": 1.0, **{n: -1.0 for b in ("gain", "Kv", "Ka", "Ks")
                                           for n in (b, f"{b}_x")}}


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
    """The Fig. 10 scores of one curve |pos_x/excite_x|.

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
        Largest dB over the curve's band and its frequency.
    peak_at_edge : bool
        The largest point is the band's first or last.
    """

    label: str
    k: float
    deviation_db: float
    ripple_db: float
    band_points: int
    peak_db: float
    peak_hz: float
    peak_at_edge: bool


def score_curve(frequency_hz: np.ndarray, values: np.ndarray, *, label: str, k: float,
                band_hz: tuple[float, float] = BAND_HZ) -> CurveScore:
    """:func:`flatness` and :func:`peak` of one curve as a :class:`CurveScore`."""
    deviation, ripple, points = flatness(frequency_hz, values, band_hz)
    top, where, edge = peak(frequency_hz, values)
    return CurveScore(label, float(k), deviation, ripple, points, top, where, edge)


# --------------------------------------------------------------------------------------
# The calibration
# --------------------------------------------------------------------------------------

def compensation_ratio(plant: GyroParams, nominal: GyroParams) -> float:
    """k* = (Kn/G)_x / (Kn/G)_nom,x, G = Kv Ka Ks: the ratio whose net spring is 0 on
    ``plant`` with Kc built from ``nominal`` (x axis, the one the closed-loop test
    measures)."""
    def ratio(p: GyroParams) -> float:
        e = p.electronics
        return e.Kn[0] / (e.Kv[0] * e.Ka[0] * e.Ks[0])

    return ratio(plant) / ratio(nominal)


def calibrated_params(nominal: GyroParams, k_star: float) -> GyroParams:
    """``nominal`` with Kn scaled by ``k_star`` on both axes: the set whose Kc makes k = 1
    proper (every other value the nominal's)."""
    kn = nominal.electronics.Kn
    return replace(nominal, electronics=replace(nominal.electronics,
                                                Kn=(k_star * kn[0], k_star * kn[1])))


@dataclass(frozen=True)
class StiffnessCalibration:
    """The result of :func:`calibrate_stiffness`.

    Attributes
    ----------
    k_star, k_lower, k_upper : float
        The proper compensation ratio (net spring 0) and its interval.
    confidence : float
    kn_nominal : float
        Kn_x of the nominal set, N m/rad.
    kn_calibrated, kn_lower, kn_upper : float
        k* Kn_nom and its interval (the Kn a Kc built in the nominal's gains needs).
    band_hz : (float, float)
    measured : tuple of CurveScore
        Per experiment, its own points.
    modelled : tuple of CurveScore
        Per experiment, the fitted model at its k (dense).
    predicted : CurveScore
        The fitted model at k*.
    flattest_k : float
        The k whose model curve deviates least from 0 dB over the band.
    flattest : CurveScore
    reference_hz : float
        The design's reference frequency of the stiffness increase.
    increase_pct, increase_lower, increase_upper : float
        The suspension-stiffness increase k* gives over no compensation, %.
    measured_increase_pct : tuple of float
        The same for each experiment's k.
    calibrated : GyroParams
        The nominal set with Kn_cal (:func:`calibrated_params`).
    calibrated_score : CurveScore or None
        The model with the DSP built from ``calibrated`` at k = 1 (Gc re-designed on it);
        None when that design fails.
    calibrated_increase_pct : float
        Its stiffness increase (NaN with ``calibrated_score`` None).
    names, held : tuple of str
        Fitted, and held at the nominal because the data did not determine them.
    identification : Identification
    frequency_hz : ndarray
        The dense grid of the model curves.
    curves : dict of float to ndarray
        k -> the fitted model's pos_x/excite_x on ``frequency_hz`` (each measured k,
        k*, and 1.0 for the calibrated set under key ``"calibrated"``).
    """

    k_star: float
    k_lower: float
    k_upper: float
    confidence: float
    kn_nominal: float
    kn_calibrated: float
    kn_lower: float
    kn_upper: float
    band_hz: tuple[float, float]
    measured: tuple[CurveScore, ...]
    modelled: tuple[CurveScore, ...]
    predicted: CurveScore
    flattest_k: float
    flattest: CurveScore
    reference_hz: float
    increase_pct: float
    increase_lower: float
    increase_upper: float
    measured_increase_pct: tuple[float, ...]
    calibrated: GyroParams
    calibrated_score: CurveScore | None
    calibrated_increase_pct: float
    names: tuple[str, ...]
    held: tuple[str, ...]
    identification: Identification
    frequency_hz: np.ndarray
    curves: dict

    def to_dict(self) -> dict:
        """JSON-ready (the identification's own :meth:`~Identification.to_dict` under
        ``identification``)."""
        return {
            "k_star": self.k_star, "k_lower": self.k_lower, "k_upper": self.k_upper,
            "confidence": self.confidence, "kn_nominal": self.kn_nominal,
            "kn_calibrated": self.kn_calibrated, "kn_lower": self.kn_lower,
            "kn_upper": self.kn_upper, "band_hz": list(self.band_hz),
            "measured": [vars(s) for s in self.measured],
            "modelled": [vars(s) for s in self.modelled],
            "predicted": vars(self.predicted), "flattest_k": self.flattest_k,
            "flattest": vars(self.flattest), "reference_hz": self.reference_hz,
            "stiffness_increase_pct": {"k_star": self.increase_pct,
                                       "lower": self.increase_lower,
                                       "upper": self.increase_upper,
                                       "measured": list(self.measured_increase_pct),
                                       "calibrated_set": self.calibrated_increase_pct},
            "calibrated_score": None if self.calibrated_score is None
            else vars(self.calibrated_score),
            "names": list(self.names), "held": list(self.held),
            "identification": self.identification.to_dict(),
        }


def _check(experiments: Sequence[Experiment], names: Sequence[str] | None) -> None:
    if not experiments:
        raise ConfigurationError("calibrate_stiffness: no experiment given")
    for e in experiments:
        if not isinstance(e, Experiment):
            raise ConfigurationError(f"calibrate_stiffness: {e!r} is not a "
                                     "mesg.ident.Experiment")
        if e.options.configuration.value not in ("stiffness", "plain") or \
                e.options.configuration.has_inner or PATH not in e.paths:
            raise ConfigurationError(
                f"calibrate_stiffness: {e.name} is a {e.test} experiment of the "
                f"{e.options.configuration.value} loop measuring "
                f"{', '.join(f'{i} -> {o}' for i, o in e.paths)}; the calibration fits "
                "closed-loop sweeps (the stiffness loop, excite_x -> pos_x)")
    if names is not None and not set(names) & {"Kn", "Kn_x"}:
        raise ConfigurationError(f"calibrate_stiffness: names {', '.join(names) or '()'}: "
                                 "Kn (or Kn_x) must be free: k* is Kn relative to the gain")


def _fit(experiments, nominal, design, names, settings, hold, progress
         ) -> tuple[Identification, tuple[str, ...]]:
    """identify, holding the undetermined parameters that do not move k* (``hold``)."""
    free, held = list(names), []
    while True:
        try:
            return identify(experiments, nominal, nominal=nominal, design=design,
                            names=free, settings=settings, progress=progress), tuple(held)
        except NotIdentifiableError as error:
            wide = error.kind == "wide"  # not a rank deficiency
            if not (hold and wide and len(error.parameters) < len(free)) or \
                    any(p in _KSTAR_POWERS for p in error.parameters):
                raise
            held += [str(p) for p in error.parameters]
            free = [n for n in free if n not in error.parameters]
            if progress is not None:
                progress(f"held at the nominal (not determined by the data): "
                         f"{', '.join(error.parameters)}; fitting {', '.join(free)}")


def _k_star(result: Identification, nominal: GyroParams) -> tuple[float, float, float]:
    """k* and its interval: the delta method on log k* (exact in the log coordinates)."""
    from scipy.special import stdtrit

    k = compensation_ratio(result.estimate, nominal)
    g = np.array([_KSTAR_POWERS.get(n, 0.0) for n in result.names])
    covariance = result.correlation * np.outer(result.relative_std, result.relative_std)
    sigma = math.sqrt(max(float(g @ covariance @ g), 0.0))
    t = float(stdtrit(result.dof, 0.5 + result.confidence / 2))
    return k, k * math.exp(-t * sigma), k * math.exp(t * sigma)


def _increase(design: ControllerDesign, plant: GyroParams, ratio: float) -> float:
    """100 (S(ratio)/S(0) - 1) at the reference: ``ratio`` = k/k*, the fraction of the
    proper compensation applied (1: :func:`stiffness_increase_pct`)."""
    if ratio == 1.0:
        return stiffness_increase_pct(design.controller, plant, design.reference_hz)
    k_loop, _, _, kn = design_plant(plant)
    value = k_loop * complex(design.controller(np.array([2j * np.pi * design.reference_hz]))[0])
    return 100.0 * (float(suspension_stiffness(value, kn, ratio))
                    / float(suspension_stiffness(value, kn, 0.0)) - 1.0)


def calibrate_stiffness(experiments: Sequence[Experiment], nominal: GyroParams, *,
                        design: ControllerDesign | None = None,
                        names: Sequence[str] | None = None, hold_undetermined: bool = True,
                        settings: FitSettings | None = None,
                        band_hz: tuple[float, float] = BAND_HZ,
                        progress: Callable[[str], None] | None = None
                        ) -> StiffnessCalibration:
    """The proper stiffness-compensation ratio k* from closed-loop sweeps.

    Parameters
    ----------
    experiments : sequence of Experiment
        Closed-loop (or stiffness) sweeps, excite_x -> pos_x, each at its own k
        (:func:`mesg.ident.experiments.experiment_from_sweep`, ``experiment_from_frf``).
    nominal : GyroParams
        The set the measured DSP was designed from (its Gc and Kc); the fit starts there.
    design : ControllerDesign, optional
        The DSP's controller; default: designed from ``nominal``.
    names : sequence of str, optional
        Free parameters; default :func:`mesg.ident.parameters.default_names` (the rotor
        and Kn). Kn or Kn_x must be among them.
    hold_undetermined : bool
        Hold at the nominal, and fit again without, the parameters the data do not
        determine (unless they move k*); False: refuse them.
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
    _check(experiments, names)
    if not (0 < band_hz[0] < band_hz[1] and math.isfinite(band_hz[1])):
        raise ConfigurationError(f"calibrate_stiffness: band_hz = {band_hz!r}: expected "
                                 "0 < low < high")
    design = design_controller(nominal) if design is None else design
    settings = settings or FitSettings(random_starts=0)
    names = tuple(default_names(nominal) if names is None else names)
    result, held = _fit(experiments, nominal, design, names, settings, hold_undetermined,
                        progress)
    k_star, k_lo, k_hi = _k_star(result, nominal)
    estimate, digital, base = result.estimate, experiments[0].digital, experiments[0].options
    f_lo = min(float(e.frequency_hz[0]) for e in experiments)
    f_hi = max(float(e.frequency_hz[-1]) for e in experiments)
    dense = np.geomspace(f_lo, f_hi, CURVE_POINTS) if f_hi > f_lo else np.array([f_lo])
    band = np.geomspace(band_hz[0], band_hz[1], BAND_POINTS)

    def curve(k: float, f: np.ndarray, set_: GyroParams = nominal,
              design_: ControllerDesign = design) -> np.ndarray:
        loop = Loop(estimate, set_, design_, loop_options_for("closed-loop", base, k))
        return path_values(loop, f, (PATH,), digital)[:, 0]

    def model(k: float, label: str, set_: GyroParams = nominal,
              design_: ControllerDesign = design, grid: np.ndarray | None = None
              ) -> tuple[CurveScore, np.ndarray]:
        """The model's score at k: its flatness on ``grid`` (a measured curve's own
        frequencies, so that the two compare point for point; default the dense band),
        its peak on the dense axis."""
        at = band if grid is None else grid
        inner, outer = curve(k, at, set_, design_), curve(k, dense, set_, design_)
        deviation, ripple, points = flatness(at, inner, band_hz)
        top, where, edge = peak(dense, outer)
        return CurveScore(label, float(k), deviation, ripple, points, top, where, edge), outer

    curves: dict = {}
    measured, modelled = [], []
    for e in experiments:
        column = e.paths.index(PATH)
        measured.append(score_curve(e.frequency_hz, e.data[:, column], label=e.name,
                                    k=e.options.k, band_hz=band_hz))
        score, curves[e.options.k] = model(e.options.k, "model", grid=e.frequency_hz)
        modelled.append(score)
    predicted, curves[k_star] = model(k_star, "model at k*")
    flattest_k = _flattest(lambda k: flatness(band, curve(k, band), band_hz)[0], k_star)
    flattest, _ = model(flattest_k, "flattest model")
    calibrated = calibrated_params(nominal, k_star)
    try:
        design_cal = design_controller(calibrated)
        calibrated_score, curves["calibrated"] = model(1.0, "calibrated set, k = 1",
                                                       calibrated, design_cal)
        calibrated_increase = _increase(design_cal, estimate, 1.0)
    except MesgError:
        calibrated_score, calibrated_increase = None, math.nan
    ends = [_increase(design, _kn_scaled(estimate, r), 1.0) for r in (k_lo / k_star,
                                                                      k_hi / k_star)]
    kn = nominal.electronics.Kn[0]
    return StiffnessCalibration(
        k_star, k_lo, k_hi, result.confidence, kn, k_star * kn, k_lo * kn, k_hi * kn,
        tuple(band_hz), tuple(measured), tuple(modelled), predicted, flattest_k, flattest,
        design.reference_hz, _increase(design, estimate, 1.0), min(ends), max(ends),
        tuple(_increase(design, estimate, e.options.k / k_star) for e in experiments),
        calibrated, calibrated_score, calibrated_increase, result.names, held, result,
        dense, curves)


def _kn_scaled(plant: GyroParams, factor: float) -> GyroParams:
    kn = plant.electronics.Kn
    return replace(plant, electronics=replace(plant.electronics,
                                              Kn=(factor * kn[0], factor * kn[1])))


def _flattest(deviation: Callable[[float], float], k_star: float) -> float:
    """The k in [k*/2, 2 k*] of the smallest model deviation from 0 dB."""
    from scipy.optimize import minimize_scalar

    found = minimize_scalar(deviation, bounds=(0.5 * k_star, 2.0 * k_star), method="bounded",
                            options={"xatol": 1e-5 * k_star})
    return float(found.x)


def calibration_figure(result: StiffnessCalibration, experiments: Sequence[Experiment],
                       title: str):
    """Seed Fig. 10 of a calibration: each measured |pos_x/excite_x| (markers), the
    fitted model at its k (line, same colour) and at k* (black), over the swept band and
    over the flatness band.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(11, 4.6), layout="constrained")
    axes = figure.subplots(1, 2)
    f = result.frequency_hz
    low, high = result.band_hz
    for ax, zoom in zip(axes, (False, True), strict=True):
        for i, (e, score) in enumerate(zip(experiments, result.measured, strict=True)):
            data = e.data[:, e.paths.index(PATH)]
            color = f"C{i % 10}"
            ax.semilogx(e.frequency_hz, _db(data), "o", ms=3.5, color=color,
                        label=e.name if "k=" in e.name else f"{e.name} (k = {score.k:g})")
            ax.semilogx(f, _db(result.curves[e.options.k]), "-", lw=1.0, color=color)
        ax.semilogx(f, _db(result.curves[result.k_star]), "-", lw=2.2, color="k",
                    label=f"model at k* = {result.k_star:.5g}")
        ax.axhline(0.0, color="0.4", lw=0.6)
        ax.axvspan(low, high, color="0.92", zorder=0)
        ax.set_xlabel("frequency, Hz")
        ax.grid(True, which="both", alpha=0.3)
        if zoom:
            ax.set_xlim(low, high)
            inside = (f >= low) & (f <= high)
            values = np.concatenate([_db(c[inside]) for c in result.curves.values()])
            span = max(0.5, float(np.max(np.abs(values))) * 1.1)
            ax.set_ylim(-span, span)
            ax.set_title(f"{low:g}-{high:g} Hz: deviation from 0 dB", fontsize=9)
        else:
            ax.set_title("|pos_x / excite_x|, closed loop (seed Fig. 10)", fontsize=9)
            ax.set_ylabel("magnitude, dB")
            ax.legend(fontsize=8, loc="lower left")
    figure.suptitle(title, fontsize=10)
    return figure
