"""Grey-box identification: the physical parameters that make the exact model of each
test meet its measurement, all tests at once.

The fit
-------
Weighted complex least squares (:meth:`mesg.ident.experiments.Experiment.residuals`)
over the free parameters' coordinates (:mod:`mesg.ident.parameters`: log factors for
positive quantities), by scipy's trust-region reflective solver within the physical
bounds, from several starts:

1. the start the user gave (``--params``);
2. from the data: a measured resonance peak against the start model's (the nutation
   mode, H/sqrt(Je_x Je_y)) rescales Je so that the model's peak sits at the measured
   one; the low-frequency level of a drive path against the model's (what the loop
   needs to hold the rotor: the rotor's impedance over the gain Kv Ka Ks) rescales the
   free impedance parameters, or the gain;
3. random starts within +-30 % of the given one (seeded: the same fit every run).

The best converged start wins. Points with a stated uncertainty are then re-weighted as
Student-t errors (that uncertainty is itself an estimate, of 14 degrees of freedom) and
the fit repeated until the weights settle: a point far outside its stated uncertainty —
narrowband noise at a lightly damped mode, which the analyzer's sub-block scatter
understates — no longer pulls the fit, and is named.

What the data determine
-----------------------
At the estimate, a central-difference Jacobian J of the weighted residuals (in the
dimensionless coordinates, so that its singular values compare across units) gives

* the rank: a right singular vector whose singular value is below
  :data:`RANK_TOLERANCE` of the largest is a combination of parameters that leaves
  every response unchanged — e.g. Kv_x against Ka_x, of which every electrical test
  sees only the product; it is named (``Kv_x^1 Ka_x^-1``) and refused, with the bench
  tests that would determine it (their Jacobians at the estimate);
* the covariance s^2 (J^T J)^-1, s^2 the residual variance per degree of freedom (so
  intervals rest on the weights' relative sizes, not on their absolute level, as
  scipy's ``curve_fit`` without ``absolute_sigma``); a parameter whose 95 % interval
  reaches more than a factor :data:`MAX_INTERVAL_FACTOR` either side (a delay or skew:
  spans more than :data:`MAX_INTERVAL_SPAN` of its range) is refused as not determined;
  an estimate on the bound of the search is refused as no minimum;
* the 95 % interval: where the residual sum of squares has risen by t^2 s^2 (Student's
  t of m - n degrees of freedom), searched on the model along the direction the
  covariance says the other parameters follow, from the Jacobian's t sigma (where a
  linear model would reach it); on the log coordinate for positive quantities, so never
  below 0. A weakly determined parameter that the noise pushed to where the response is
  steeper has a narrow Jacobian interval but a wide one here (the "linear" flag says
  which intervals the model's curvature made asymmetric); and the correlation matrix.

The estimate is refused also when the fit did not converge, when its loop is unstable
in any test (a loop that was measured was stable), and when the model still misses the
data of any file, judged against the uncertainty that file stated
(:data:`MAX_REDUCED_CHI2` and a visible misfit, or :data:`MAX_REDUCED_CHI2_ALWAYS`;
:data:`MAX_RMS_DB` / :data:`MAX_RMS_DEG` without uncertainties): then the test, its k,
the path or the nominal set does not describe the file. A parameter most of whose
information comes from one measured point is named (:data:`ONE_POINT_SHARE`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from mesg.blocks.controller import ControllerDesign, design_controller
from mesg.errors import ConfigurationError, MesgError
from mesg.ident.experiments import Experiment
from mesg.ident.parameters import (
    MAX_DELAY_SAMPLES,
    POSITIVE_RANGE,
    apply,
    check_names,
    default_names,
    parameter,
    start_value,
    value_of,
)
from mesg.params.model import GyroParams

#: A singular value of the scaled Jacobian below this fraction of the largest marks a
#: combination of parameters the data do not move: the structural ones measured here sit
#: at 1e-9 to 4e-9 (the differences' rounding), a weakly determined parameter of
#: noiseless data at 1e-6 (lambda_x of an anisotropic rotor): that one is the intervals'
#: business, not the rank's.
RANK_TOLERANCE = 1e-7
#: A positive parameter whose 95 % interval reaches more than this factor below or
#: above its estimate is not determined.
MAX_INTERVAL_FACTOR = 2.0
#: A delay or skew whose 95 % interval spans more than this fraction of its search range
#: (10 samples, 0.4 rad) is not determined.
MAX_INTERVAL_SPAN = 0.25
#: With uncertainties: a reduced chi-square above this, with an rms misfit above
#: MIN_VISIBLE_DB or MIN_VISIBLE_DEG, means the model misses the data (a noiseless
#: virtual sweep states uncertainties below its own settling transients: a chi-square
#: of 100 at 1e-6 dB is a model that describes the data).
MAX_REDUCED_CHI2 = 100.0
MIN_VISIBLE_DB = 0.1
#: ... and above this whatever the misfit in dB (a model 100 uncertainties off).
MAX_REDUCED_CHI2_ALWAYS = 1e4
MIN_VISIBLE_DEG = 1.0
#: Without uncertainties: an rms misfit above these means the model misses the data.
MAX_RMS_DB = 3.0
MAX_RMS_DEG = 20.0
#: An interval is "linear" when both ends found on the model lie within this fraction
#: of the Jacobian's t sigma; otherwise it is marked approximate (asymmetric).
LINEARITY_TOLERANCE = 0.3
#: The search for an interval's end doubles the step at most this often, then bisects.
_LIKELIHOOD_DOUBLINGS = 6
_LIKELIHOOD_BISECTIONS = 5
#: Degrees of freedom of a point's stated uncertainty (8 blocks of a complex ratio):
#: its standardised error is Student-t with these, and weighted as such.
UNCERTAINTY_DOF = 14
#: A parameter more than this share of whose information comes from one measured point
#: is named (its interval rests on that point).
ONE_POINT_SHARE = 0.5
#: Frequencies listed in a note, at most.
MAX_LISTED = 4
#: Re-weighted fits at most (the weights settle in two to four).
REWEIGHT_PASSES = 6
#: A bench test determines a direction of relative parameter change when its log
#: response moves along it by more than this, rms (a 1 % change: 1e-4 of the response,
#: what a swept-sine analyzer resolves with a few hundred cycles).
DETERMINED_SLOPE = 1e-2
#: Relative step of the central differences of the covariance's Jacobian.
JACOBIAN_STEP = 1e-5
_IMPEDANCE = ("Je", "C", "H", "lam", "Kn", "spin")


class IdentificationError(MesgError, ValueError):
    """The data cannot give the parameters asked for: too few points, a fit that did
    not converge, a model that misses the data, an unstable fitted loop."""


class NotIdentifiableError(IdentificationError):
    """Some parameters, or combinations of them, are not determined by the data.

    Attributes
    ----------
    combinations : tuple of str
        Each undetermined combination, written as a product of powers.
    parameters : tuple of str
        The free parameters involved.
    determined_by : tuple of str
        Bench tests whose responses would determine them (empty: none of mesg's; for a
        ``wide`` refusal, the test whose response moves most with them).
    kind : str
        ``"rank"``: combinations along which no response moves; ``"wide"``: parameters
        the data determine only within more than :data:`MAX_INTERVAL_FACTOR`.
    """

    def __init__(self, message: str, combinations: tuple[str, ...],
                 parameters: tuple[str, ...], determined_by: tuple[str, ...],
                 kind: str = "rank") -> None:
        super().__init__(message)
        self.combinations = combinations
        self.parameters = parameters
        self.determined_by = determined_by
        self.kind = kind


@dataclass(frozen=True)
class FitSettings:
    """How :func:`identify` searches.

    Attributes
    ----------
    random_starts : int
        Random starts besides the given one and those from the data.
    data_starts : bool
        Also start from what the data say (the resonance peak, the drive level).
    spread : float
        Random starts lie within a factor 1 +- spread of the given start.
    seed : int
        Seed of the random starts.
    max_iterations : int
        Per start (function evaluations of the solver, Jacobians not counted).
    confidence : float
        Of the reported intervals.
    """

    random_starts: int = 2
    data_starts: bool = True
    spread: float = 0.3
    seed: int = 0
    max_iterations: int = 100
    confidence: float = 0.95

    def __post_init__(self) -> None:
        if not (isinstance(self.random_starts, int) and 0 <= self.random_starts <= 100):
            raise ConfigurationError(f"random_starts = {self.random_starts!r}: expected an "
                                     "integer 0 to 100")
        if not 0 <= self.spread < 1:
            raise ConfigurationError(f"spread = {self.spread!r}: expected 0 <= spread < 1")
        if not (isinstance(self.max_iterations, int) and self.max_iterations >= 5):
            raise ConfigurationError(f"max_iterations = {self.max_iterations!r}: expected "
                                     "an integer >= 5")
        if not 0 < self.confidence < 1:
            raise ConfigurationError(f"confidence = {self.confidence!r}: expected 0 < c < 1")


@dataclass(frozen=True)
class StartOutcome:
    """One start of the search: where it began, where it ended, its cost.

    Attributes
    ----------
    label : str
    cost : float
        Half the weighted residual sum of squares where the start's search ended
        (scipy's ``least_squares`` cost).
    converged : bool
    evaluations : int
    reduced_chi2 : float
        The same per degree of freedom, ``2 cost / (2 M - n)``: with stated
        uncertainties the reduced chi-square against them (comparable with
        :attr:`Identification.stated_reduced_chi2`), else the residual variance of
        log-magnitude and phase (:func:`statistic_name`).
    """

    label: str
    cost: float
    converged: bool
    evaluations: int
    reduced_chi2: float = math.nan


def statistic_name(weighted: bool) -> str:
    """What a residual sum of squares per degree of freedom is called: a reduced
    chi-square against stated uncertainties (``weighted``), else the residual variance of
    ln H (its real part the log-magnitude in nepers, its imaginary part the phase in
    rad)."""
    return "reduced chi-square" if weighted else "residual variance of ln H"


def interval_digits(value: float, lower: float, upper: float, minimum: int = 3) -> int:
    """The significant digits that print ``value`` and the ends of its interval
    ``[lower, upper]`` as different numbers: two more than the decades between the
    value and its nearer end (at least ``minimum``, at most 17, the digits of a double).

    >>> interval_digits(7.17e-13, 7.17e-13 * (1 - 1e-9), 7.17e-13 * (1 + 2e-9))
    11
    """
    values = (value, lower, upper)
    if not all(math.isfinite(v) for v in values):
        return minimum
    nearer = min(abs(value - lower), abs(upper - value))
    scale = max(abs(value), abs(lower), abs(upper))
    digits = minimum
    if nearer > 0 and scale > 0:
        # (less a hair, so that an exact power of ten is not a decade more)
        digits = max(minimum, math.ceil(math.log10(scale / nearer) - 1e-6) + 2)
    digits = min(digits, 17)
    while digits < 17 and (f"{lower:.{digits}g}" == f"{value:.{digits}g}" or
                           f"{upper:.{digits}g}" == f"{value:.{digits}g}"):
        digits += 1  # an end that rounding still merges with the value
    return digits


def interval_text(value: float, lower: float, upper: float, minimum: int = 3) -> str:
    """``value [lower, upper]`` with :func:`interval_digits` digits."""
    d = interval_digits(value, lower, upper, minimum)
    return f"{value:.{d}g} [{lower:.{d}g}, {upper:.{d}g}]"


def residual_change_text(before: float, after: float) -> str:
    """How a residual sum of squares went from ``before`` to ``after``, in words:
    ``falls by 1.23 %``, ``rises by 0.03 %``, or ``does not change`` when the change
    rounds to 0.00 %."""
    change = 100 * (1 - after / before) if before > 0 else 0.0
    if f"{abs(change):.2f}" == "0.00":
        return "does not change"
    return f"{'falls' if change > 0 else 'rises'} by {abs(change):.2f} %"


@dataclass(frozen=True)
class ExperimentFit:
    """How the model meets one experiment, at the start and at the estimate.

    Attributes
    ----------
    name, test : str
    points : int
    rms_db, max_db, rms_deg, max_deg : float
        Misfit at the estimate: 20 log10 |model/data| and the phase of model/data.
    start_rms_db, start_rms_deg : float
        The same at the start.
    reduced_chi2 : float or None
        Of this experiment's weighted residuals (None without uncertainties).
    stability : str
        Of the measured loop on the estimate (stable, marginal).
    """

    name: str
    test: str
    points: int
    rms_db: float
    max_db: float
    rms_deg: float
    max_deg: float
    start_rms_db: float
    start_rms_deg: float
    reduced_chi2: float | None
    stability: str


@dataclass(frozen=True)
class Identification:
    """The result of :func:`identify`.

    Attributes
    ----------
    names : tuple of str
        The free parameters.
    units : tuple of str
    start, estimate : GyroParams
        The start and the plant with the estimates.
    start_values, values, lower, upper : ndarray
        Per name: start, estimate and the ends of its interval.
    relative_std : ndarray
        Standard deviation of each estimate relative to it (of its log coordinate;
        absolute for the delay and skew).
    correlation : ndarray, shape (n, n)
    singular_values : ndarray
        Of the scaled Jacobian, descending.
    reduced_chi2 : float
        Weighted residual sum of squares per degree of freedom, with the weights the fit
        used (the Student-t re-weighting lowers those of points far off their stated
        uncertainty: the intervals are scaled by it).
    dof : int
    confidence : float
    experiments : tuple of ExperimentFit
    starts : tuple of StartOutcome
    evaluations : int
        Model evaluations in all (the Jacobians' included).
    nominal : GyroParams
        The set the measured DSP was designed from.
    fitted, started : tuple of ndarray
        Per experiment, the model of its paths at the estimate and at the start.
    understated : tuple of str
        Warnings on the weights: the points whose Student-t weight fell below a half
        (their error far exceeds their stated uncertainty), and the parameters whose
        information comes mostly from one point (:data:`ONE_POINT_SHARE`), each named.
    fitted_experiments : tuple of Experiment
        The experiments as fitted (uncertainties over the square roots of the weights).
    linear : ndarray of bool
        Per name: both ends of the interval found on the model lie within
        :data:`LINEARITY_TOLERANCE` of the Jacobian's t sigma; False marks an interval
        the model's curvature made asymmetric.
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    start: GyroParams
    estimate: GyroParams
    start_values: np.ndarray
    values: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    relative_std: np.ndarray
    correlation: np.ndarray
    singular_values: np.ndarray
    reduced_chi2: float
    dof: int
    confidence: float
    experiments: tuple[ExperimentFit, ...]
    starts: tuple[StartOutcome, ...]
    evaluations: int
    nominal: GyroParams
    fitted: tuple[np.ndarray, ...]
    started: tuple[np.ndarray, ...]
    linear: np.ndarray
    understated: tuple[str, ...] = ()
    fitted_experiments: tuple = ()
    stated_reduced_chi2: float | None = None
    """The same against the uncertainties the files stated (None without them): the
    experiments' own reduced chi-squares pooled, comparable with theirs."""

    @property
    def condition(self) -> float:
        """Condition number of the scaled Jacobian."""
        return float(self.singular_values[0] / self.singular_values[-1])

    def to_dict(self) -> dict:
        """JSON-ready."""
        return {
            "parameters": {name: {"unit": unit, "start": float(s), "estimate": float(v),
                                  "lower": float(lo), "upper": float(hi),
                                  "relative_std": float(r), "interval_linear": bool(k)}
                           for name, unit, s, v, lo, hi, r, k in zip(
                               self.names, self.units, self.start_values, self.values,
                               self.lower, self.upper, self.relative_std, self.linear,
                               strict=True)},
            "confidence": self.confidence,
            "correlation": self.correlation.tolist(),
            "singular_values": self.singular_values.tolist(),
            "condition": self.condition,
            "reduced_chi2": self.reduced_chi2, "dof": self.dof,
            "stated_reduced_chi2": self.stated_reduced_chi2,
            "experiments": [vars(e) for e in self.experiments],
            "starts": [vars(s) for s in self.starts],
            "evaluations": self.evaluations,
            "notes": list(self.understated),
            "correlation_order": list(self.names),
        }


class _Problem:
    """The stacked residuals of all experiments as a function of the coordinates."""

    def __init__(self, experiments: Sequence[Experiment], start: GyroParams,
                 nominal: GyroParams, design: ControllerDesign, names: tuple[str, ...]):
        self.experiments = tuple(experiments)
        self.start, self.nominal, self.design, self.names = start, nominal, design, names
        self.evaluations = 0

    def plant(self, u: np.ndarray) -> GyroParams:
        return apply(self.start, self.names, u)

    def models(self, u: np.ndarray) -> list[np.ndarray]:
        self.evaluations += 1
        plant = self.plant(u)
        with np.errstate(all="ignore"):
            return [e.model(plant, self.nominal, self.design) for e in self.experiments]

    def residuals(self, u: np.ndarray) -> np.ndarray:
        try:
            models = self.models(u)
        except MesgError:  # a trial plant whose response is not finite: far from data
            return np.full(self.size, 1e150)
        r = np.concatenate([e.residuals(m) for e, m in zip(self.experiments, models,
                                                            strict=True)])
        return np.where(np.isfinite(r), r, 1e150)

    @property
    def size(self) -> int:
        return 2 * sum(e.points for e in self.experiments)

    def jacobian(self, u: np.ndarray, step: float = JACOBIAN_STEP) -> np.ndarray:
        columns = []
        for k in range(u.size):
            du = np.zeros_like(u)
            du[k] = step
            columns.append((self.residuals(u + du) - self.residuals(u - du)) / (2 * step))
        return np.stack(columns, axis=1)


def _bounds(names: tuple[str, ...], start: GyroParams) -> tuple[np.ndarray, np.ndarray]:
    lower, upper = [], []
    for name in names:
        p = parameter(name)
        lo, hi = p.lower, p.upper
        if name == "delay":  # bounds of the delay itself, in samples, moved to u
            lo, hi = lo - start_value(start, name), hi - start_value(start, name)
        lower.append(lo)
        upper.append(hi)
    return np.array(lower), np.array(upper)


def _peak_frequency(f: np.ndarray, values: np.ndarray) -> float | None:
    """The frequency of the sharpest interior maximum of |values| (a resonance), None
    when there is no maximum standing 3 dB above both its neighbourhoods."""
    mag = np.abs(values)
    best, best_height = None, 0.0
    for i in range(2, mag.size - 2):
        if mag[i] >= mag[i - 1] and mag[i] >= mag[i + 1]:
            left, right = mag[:i].min(), mag[i + 1:].min()
            height = mag[i] / max(left, right)
            if height > math.sqrt(2) and height > best_height:
                best, best_height = float(f[i]), height
    return best


def _data_starts(problem: _Problem, names: tuple[str, ...]) -> list[tuple[str, np.ndarray]]:
    """Starts read off the data against the start model (see the module docstring)."""
    u0 = np.zeros(len(names))
    models = problem.models(u0)
    starts = []
    je = [i for i, n in enumerate(names) if n.split("_")[0] == "Je"]
    if je:
        ratios = []
        for e, m in zip(problem.experiments, models, strict=True):
            for k in range(len(e.paths)):
                measured = _peak_frequency(e.frequency_hz, e.data[:, k])
                modelled = _peak_frequency(e.frequency_hz, m[:, k])
                if measured and modelled:
                    ratios.append(modelled / measured)
        if ratios:
            u = u0.copy()
            u[je] = math.log(float(np.median(ratios)))
            starts.append(("the measured resonance peak (H/Je)", u))
    drives = []
    for e, m in zip(problem.experiments, models, strict=True):
        for k, (_, output) in enumerate(e.paths):
            if output.startswith("drive"):
                low = slice(0, max(1, min(5, e.frequency_hz.size // 10)))
                drives.append(float(np.median(np.abs(e.data[low, k] / m[low, k]))))
    if drives and np.isfinite(drives).all() and min(drives) > 0:
        rho = float(np.median(drives))
        u = u0.copy()
        impedance = [i for i, n in enumerate(names) if n.split("_")[0] in _IMPEDANCE]
        gains = [i for i, n in enumerate(names) if n.split("_")[0] in ("gain", "Kv", "Ka",
                                                                       "Ks")]
        if impedance:
            u[impedance] = math.log(rho)
        elif gains:
            u[gains[0]] = -math.log(rho)
        if impedance or gains:
            starts.append(("the low-frequency drive level (impedance / gain)", u))
    return starts


def _combination(vector: np.ndarray, names: tuple[str, ...]) -> tuple[str, tuple[str, ...]]:
    """A null vector as a product of powers (``Kv^1 Ka^-1``) and the names in it."""
    big = np.abs(vector) >= 0.2 * np.abs(vector).max()
    # scaled so that the largest power is 1 in size and the first one named is positive
    ref = np.abs(vector).max() * np.sign(vector[np.flatnonzero(big)[0]])
    terms, involved = [], []
    for name, v, keep in zip(names, vector, big, strict=True):
        if keep:
            power = v / ref
            shown = f"{power:.2g}"
            terms.append(f"{name}^{shown}" if parameter(name).log else f"{shown}·{name}")
            involved.append(name)
    return " ".join(terms), tuple(involved)


def _preset_slopes(problem: _Problem, u: np.ndarray, directions: np.ndarray
                   ) -> dict[str, list[float]]:
    """Per bench preset, the rms slope of its log response along each of ``directions``
    (columns of relative parameter change) at ``u``, on the experiments' band; a preset
    whose response is not finite there is left out."""
    from mesg.bench.procedures import PRESETS
    from mesg.ident.experiments import loop_options_for, path_values
    from mesg.loop.config import Loop

    f = np.unique(np.concatenate([e.frequency_hz for e in problem.experiments]))
    f = np.geomspace(f[0], f[-1], min(60, f.size)) if f.size > 1 else f
    base = problem.experiments[0]
    out = {}
    for name, preset in PRESETS.items():
        options = loop_options_for(name, base.options,
                               1.0 if preset.configuration == "stiffness" else None)
        paths = [(preset.source, o) for o in preset.outputs]

        def response(v, options=options, paths=paths):
            loop = Loop(problem.plant(v), problem.nominal, problem.design, options)
            with np.errstate(all="ignore"):
                return np.log(path_values(loop, f, paths, base.digital).ravel())

        try:
            h0 = response(u)
            slopes = [(response(u + JACOBIAN_STEP * d) - h0) / JACOBIAN_STEP
                      for d in directions.T]
        except MesgError:
            continue
        if all(np.isfinite(x).all() for x in slopes):
            out[name] = [float(np.sqrt(np.mean(np.abs(x) ** 2))) for x in slopes]
    return out


def _tests_determining(problem: _Problem, u: np.ndarray, directions: np.ndarray
                       ) -> tuple[str, ...]:
    """The bench presets whose log response moves along every one of ``directions`` by
    more than :data:`DETERMINED_SLOPE` rms: a direction a preset does not see moves it
    only by the differences' rounding (~1e-9)."""
    return tuple(name for name, slopes in _preset_slopes(problem, u, directions).items()
                 if min(slopes) > DETERMINED_SLOPE)


def _misfit(e: Experiment, model: np.ndarray) -> tuple[float, float, float, float]:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = model / e.data
    db = 20 * np.log10(np.abs(ratio))
    deg = np.degrees(np.angle(ratio))
    return (float(np.sqrt(np.mean(db ** 2))), float(np.max(np.abs(db))),
            float(np.sqrt(np.mean(deg ** 2))), float(np.max(np.abs(deg))))


def identify(experiments: Sequence[Experiment], start: GyroParams, *,
             nominal: GyroParams | None = None, design: ControllerDesign | None = None,
             names: Sequence[str] | None = None, settings: FitSettings | None = None,
             progress: Callable[[str], None] | None = None) -> Identification:
    """Fit the physical parameters ``names`` to every experiment at once.

    Parameters
    ----------
    experiments : sequence of Experiment
        The measurements, each with the model of its test.
    start : GyroParams
        Starting values (and the values of every parameter not freed).
    nominal : GyroParams, optional
        The set the measured DSP was designed from (its Kc, D, O, Gc); default ``start``.
    design : ControllerDesign, optional
        The DSP's controller design; default: designed from ``nominal``.
    names : sequence of str, optional
        Free parameters (:data:`mesg.ident.parameters.PARAMETER_NAMES`); default
        :func:`mesg.ident.parameters.default_names`.
    settings : FitSettings, optional
    progress : callable, optional
        Called with one line as each start ends.

    Returns
    -------
    Identification

    Raises
    ------
    ConfigurationError
        Bad names or settings.
    NotIdentifiableError
        A combination of parameters, or a parameter, the data do not determine (named,
        with the tests that would).
    IdentificationError
        Too few points, no start converged, the fitted loop unstable, or the model
        still missing the data.
    """
    from scipy.optimize import least_squares
    from scipy.special import stdtrit

    experiments = tuple(experiments)
    if not experiments:
        raise ConfigurationError("identify: no experiment given")
    for e in experiments:
        if not isinstance(e, Experiment):
            raise ConfigurationError(f"identify: {e!r} is not a mesg.ident.Experiment")
    settings = settings or FitSettings()
    nominal = start if nominal is None else nominal
    design = design_controller(nominal) if design is None else design
    names = check_names(default_names(start) if names is None else names, start)
    n = len(names)
    points = sum(e.points for e in experiments)
    if points < n + 2:
        raise IdentificationError(
            f"identify: {points} measured points for {n} parameters ({', '.join(names)}): "
            f"expected at least {n + 2} (n + 2); measure more points or free fewer")
    weighted = {e.sigma is not None for e in experiments}
    if len(weighted) > 1:
        raise IdentificationError(
            "identify: "
            + ", ".join(e.name for e in experiments if e.sigma is not None)
            + " carry each point's uncertainty, "
            + ", ".join(e.name for e in experiments if e.sigma is None)
            + " do not: their residuals are on different scales (complex over the "
            "uncertainty, log-magnitude and phase) and one fit cannot weigh them against "
            "each other; fit them separately or give all files with uncertainties")
    problem = _Problem(experiments, start, nominal, design, names)
    lower, upper = _bounds(names, start)
    starts = [("the given start", np.zeros(n))]
    if settings.data_starts:
        starts += _data_starts(problem, names)
    rng = np.random.default_rng(settings.seed)
    for k in range(settings.random_starts):
        u = np.array([rng.uniform(math.log(1 - settings.spread), math.log(1 + settings.spread))
                      if parameter(name).log else 0.5 * settings.spread * rng.uniform(-1, 1)
                      for name in names])
        starts.append((f"random start {k + 1}", u))
    outcomes, best = [], None
    dof_of_start = problem.size - n
    weighted_fit = all(e.sigma is not None for e in experiments)
    for label, u in starts:
        u = np.clip(u, lower + 1e-12, upper - 1e-12)
        fit = least_squares(problem.residuals, u, bounds=(lower, upper), method="trf",
                            x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12,
                            max_nfev=settings.max_iterations)
        converged = bool(fit.status > 0)
        reduced = 2 * float(fit.cost) / dof_of_start
        outcomes.append(StartOutcome(label, float(fit.cost), converged, int(fit.nfev),
                                     reduced))
        if progress is not None:
            against = " against the stated uncertainties" if weighted_fit else ""
            progress(f"start from {label}: ends at {statistic_name(weighted_fit)} "
                     f"{reduced:.4g}{against}"
                     f"{'' if converged else ' (not converged)'}, {fit.nfev} solver "
                     "evaluations")
        if converged and (best is None or fit.cost < best.cost):
            best = fit
    if best is None:
        raise IdentificationError(
            f"identify: no start converged in {settings.max_iterations} iterations "
            f"({len(starts)} starts; best {statistic_name(weighted_fit)} "
            f"{min(o.reduced_chi2 for o in outcomes):.3g}); "
            "raise the iterations, give a closer start (--params) or free fewer parameters")
    original = problem.experiments
    u, understated = _reweight_understated(problem, best.x, lower, upper, settings,
                                           progress)
    r = problem.residuals(u)
    dof = r.size - n
    chi2 = float(r @ r) / dof
    J = problem.jacobian(u)
    _, s, vt = np.linalg.svd(J, full_matrices=False)
    _refuse_rank_deficient(problem, u, s, vt)
    fits, models, start_models = _experiment_fits(problem, u, original)
    at_bound = tuple(n for n, x, lo_u, hi_u in zip(names, u, lower, upper, strict=True)
                     if min(x - lo_u, hi_u - x) < 1e-9 * max(1.0, hi_u - lo_u))
    if at_bound:
        pronoun = "it" if len(at_bound) == 1 else "them"
        raise NotIdentifiableError(
            f"identify: {', '.join(at_bound)} ran to the bound of the search (a factor "
            f"{POSITIVE_RANGE:g} from the start; the delay 0 to {MAX_DELAY_SAMPLES:g} "
            f"samples): the data do not hold {pronoun} there; hold {pronoun} (leave out of "
            "--fit) or give a closer start (--params)", at_bound, at_bound, (), kind="wide")
    covariance = chi2 * (vt.T / s ** 2) @ vt
    std = np.sqrt(np.diag(covariance))
    t = float(stdtrit(dof, 0.5 + settings.confidence / 2))
    starts_values = np.array([start_value(start, name) for name in names])
    values = np.array([value_of(v0, name, x) for v0, name, x in zip(starts_values, names, u,
                                                                     strict=True)])
    logs = np.array([parameter(name).log for name in names])
    wald = t * std
    span = upper - lower
    _refuse_wide(problem, u, _too_wide(logs, wald, wald, span), wald, settings.confidence)
    below, above = _likelihood_ends(problem, u, float(r @ r), covariance, wald,
                                    t * t * chi2, lower, upper)
    widest = np.maximum(below, above)
    _refuse_wide(problem, u, _too_wide(logs, below, above, span), widest,
                 settings.confidence)
    with np.errstate(over="ignore"):
        lo = np.array([value_of(v0, n, x - b) for v0, n, x, b in zip(
            starts_values, names, u, below, strict=True)])
        hi = np.array([value_of(v0, n, x + a) for v0, n, x, a in zip(
            starts_values, names, u, above, strict=True)])
    linear = (np.abs(below / wald - 1) <= LINEARITY_TOLERANCE) & \
        (np.abs(above / wald - 1) <= LINEARITY_TOLERANCE)
    correlation = covariance / np.outer(std, std)
    units = tuple(parameter(name).unit for name in names)
    understated = understated + _resting_on_one_point(problem, J)
    stated = None
    if all(e.sigma is not None for e in original):
        stated = sum(float(part @ part) for part in (
            e.residuals(m) for e, m in zip(original, models, strict=True))) / dof
    return Identification(names, units, start, problem.plant(u), starts_values, values, lo,
                          hi, std, correlation, s, chi2, dof, settings.confidence, fits,
                          tuple(outcomes), problem.evaluations, nominal, models, start_models,
                          linear, understated, problem.experiments, stated)


def _reweight_understated(problem: _Problem, u: np.ndarray, lower: np.ndarray,
                          upper: np.ndarray, settings: FitSettings,
                          progress: Callable[[str], None] | None
                          ) -> tuple[np.ndarray, tuple[str, ...]]:
    """Iteratively re-weighted least squares for a Student-t error: each point with a
    stated uncertainty gets the weight (nu + 2) / (nu + |z|^2), z its standardised
    complex error at the fit (on the typical point's scale: the median |z|^2 is that of
    a chi-square of 2) and nu = :data:`UNCERTAINTY_DOF` the degrees of freedom of that
    uncertainty, until the weights settle (at most :data:`REWEIGHT_PASSES` fits).
    ``problem.experiments`` are replaced by the re-weighted ones.

    Why: a point's uncertainty is itself an estimate (the scatter of 8 sub-blocks), so
    its standardised error is Student-t, not normal: a weight of 1 for every point, as
    plain least squares gives, lets a point whose uncertainty came out far too small
    pull the fit. It happens where noise passes a lightly damped mode: the noise is
    narrowband, correlated over longer than a sub-block, and the scatter understates
    the error several times (measured: 7 sigma at the outer loop's nutation notch, which
    alone pulled C to 2.4 times its value). A typical point (|z|^2 about 2) keeps its
    weight; a 7-sigma one keeps a seventh.

    Returns
    -------
    (ndarray, tuple of str)
        The coordinates and, per point whose weight fell below a half, what it was.
    """
    from scipy.optimize import least_squares

    if all(e.sigma is None for e in problem.experiments):
        return u, ()
    original = problem.experiments
    weights = [None if e.sigma is None else np.ones(e.data.shape) for e in original]
    nu = UNCERTAINTY_DOF
    for _ in range(REWEIGHT_PASSES):
        r = problem.residuals(u)
        offset, errors = 0, []
        for e, e0 in zip(problem.experiments, original, strict=True):
            size = e.points
            part = r[offset:offset + 2 * size]
            offset += 2 * size
            # the error against the point's own stated uncertainty (not the re-weighted)
            errors.append(None if e0.sigma is None else
                          (part[:size] ** 2 + part[size:] ** 2).reshape(e.data.shape)
                          * (e.sigma / e0.sigma) ** 2)
        # on the scale of the typical point (the median |z|^2 over that of chi-square 2,
        # 2 ln 2): the uncertainties' common level is the residual variance's business
        level = float(np.median(np.concatenate([z.ravel() for z in errors
                                                if z is not None]))) / (2 * math.log(2))
        new_weights = [None if z is None else (nu + 2) / (nu + z / max(level, 1e-300))
                       for z in errors]
        change = max(float(np.max(np.abs(w - w0))) for w, w0 in zip(new_weights, weights,
                                                                     strict=True)
                     if w is not None)
        weights = new_weights
        problem.experiments = tuple(
            e if w is None else replace(e, sigma=e.sigma / np.sqrt(w))
            for e, w in zip(original, weights, strict=True))
        if change < 1e-3:
            break
        u = least_squares(problem.residuals, u, bounds=(lower, upper), method="trf",
                          x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12,
                          max_nfev=settings.max_iterations).x
    notes = []
    for e, w in zip(original, weights, strict=True):
        if w is None or not (w < 0.5).any():
            continue
        low = np.argwhere(w < 0.5)
        worst = tuple(low[np.argmin(w[tuple(low.T)])])
        where = ", ".join(f"{e.frequency_hz[i]:.4g} Hz" for i in
                          np.unique(low[:, 0])[:MAX_LISTED])
        more = f" and {len(np.unique(low[:, 0])) - MAX_LISTED} more" \
            if len(np.unique(low[:, 0])) > MAX_LISTED else ""
        ratio = math.sqrt(((nu + 2) / w[worst] - nu) / 2)
        notes.append(f"{e.name}: {len(low)} of {w.size} points far outside their stated "
                     f"uncertainty, down-weighted (at {where}{more}; the worst "
                     f"{ratio:.3g} times the typical point's, at "
                     f"{e.frequency_hz[worst[0]]:.4g} Hz, "
                     f"{e.paths[worst[1]][0]}->{e.paths[worst[1]][1]})")
    if notes and progress is not None:
        progress(f"{len(notes)} point(s) far outside their stated uncertainty, "
                 "down-weighted (Student-t)")
    return u, tuple(notes)


def _resting_on_one_point(problem: _Problem, J: np.ndarray) -> tuple[str, ...]:
    """The parameters more than :data:`ONE_POINT_SHARE` of whose information (the sum
    of squares of their Jacobian column) comes from one measured point (all the paths
    of one experiment at one frequency: one record), each named with that point: its
    interval then rests on that one point's stated uncertainty."""
    info = J ** 2
    notes, offset = [], 0
    shares = []
    for e in problem.experiments:
        size = e.points
        part = info[offset:offset + 2 * size]
        offset += 2 * size
        per_point = (part[:size] + part[size:]).reshape(*e.data.shape, -1).sum(axis=1)
        shares.append((e, per_point))
    total = info.sum(axis=0)
    for j, name in enumerate(problem.names):
        if total[j] <= 0:
            continue
        e, per_point = max(shares, key=lambda item: item[1][:, j].max())
        i = int(np.argmax(per_point[:, j]))
        share = float(per_point[i, j] / total[j])
        if share > ONE_POINT_SHARE:
            notes.append(f"{name}: {100 * share:.0f} % of what the data say of it comes from "
                         f"{e.name} at {e.frequency_hz[i]:.4g} Hz alone; its interval rests "
                         "on that point's stated uncertainty (least reliable at a sharp "
                         "notch or peak)")
    return tuple(notes)


def _likelihood_ends(problem: _Problem, u: np.ndarray, rss: float, covariance: np.ndarray,
                     wald: np.ndarray, target: float, lower: np.ndarray, upper: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """How far each coordinate can move down and up (the others following as the
    covariance says they would) before the residual sum of squares rises by ``target``
    (t^2 s^2: the interval's level), searched on the model itself.

    Along d_j = cov[:, j] / cov[j, j] a model linear in the coordinates rises by exactly
    ``target`` at the Jacobian's t sigma_j (``wald``), so the search starts there: a rise
    below the target doubles the step (at most :data:`_LIKELIHOOD_DOUBLINGS` times, or to
    the bound), then bisects. This catches a weakly determined parameter that the noise
    has pushed to where the response is steeper: there the Jacobian's interval is
    narrow, but the data allow far more (measured: C estimated 2.4x its true value with
    a Jacobian interval of +-12 %)."""
    below, above = np.empty(u.size), np.empty(u.size)
    for j in range(u.size):
        d = covariance[:, j] / covariance[j, j]
        above[j] = _end_along(problem, u, rss, d, target, wald[j], lower, upper)
        below[j] = _end_along(problem, u, rss, -d, target, wald[j], lower, upper)
    return below, above


def _end_along(problem: _Problem, u: np.ndarray, rss: float, d: np.ndarray, target: float,
               step: float, lower: np.ndarray, upper: np.ndarray) -> float:
    """The distance along ``d`` (|d_j| = 1) at which the residual sum of squares has
    risen by ``target``; the distance to the bounds when it does not rise that far."""
    with np.errstate(divide="ignore", invalid="ignore"):
        limits = np.where(d > 0, (upper - u) / d, np.where(d < 0, (lower - u) / d, np.inf))
    reach = float(np.min(limits[limits >= 0], initial=np.inf))

    def rise(delta: float) -> float:
        r = problem.residuals(u + delta * d)
        return float(r @ r) - rss

    low, high, delta = 0.0, None, min(step, reach)
    for _ in range(_LIKELIHOOD_DOUBLINGS):
        if rise(delta) >= target:
            high = delta
            break
        low = delta
        if delta >= reach:
            return reach
        delta = min(2 * delta, reach)
    if high is None:
        return low
    for _ in range(_LIKELIHOOD_BISECTIONS):
        middle = math.sqrt(low * high) if low > 0 else 0.5 * high
        if rise(middle) >= target:
            high = middle
        else:
            low = middle
    return 0.5 * (low + high)


def _experiment_fits(problem: _Problem, u: np.ndarray, original: Sequence[Experiment]
                     ) -> tuple[tuple[ExperimentFit, ...], tuple, tuple]:
    """Each experiment's misfit at the estimate and the start (its reduced chi-square
    against the uncertainties it stated: ``original``, not the re-weighted ones, so that
    a whole file the fit down-weighted shows), and its loop's stability; refused when
    the fitted loop is unstable or the model still misses the data."""
    from mesg.guard import loop_stability

    n = len(problem.names)
    total = 2 * sum(e.points for e in original)
    estimate = problem.plant(u)
    start_models = tuple(problem.models(np.zeros(n)))
    models = tuple(problem.models(u))
    fits = []
    for e, model, model0 in zip(original, models, start_models, strict=True):
        rms_db, max_db, rms_deg, max_deg = _misfit(e, model)
        reduced = None
        if e.sigma is not None:
            part = e.residuals(model)
            reduced = float(part @ part) / max(1.0, part.size * (1 - n / total))
        visible = rms_db > MIN_VISIBLE_DB or rms_deg > MIN_VISIBLE_DEG
        if (e.sigma is not None and (reduced > MAX_REDUCED_CHI2_ALWAYS or (
                reduced > MAX_REDUCED_CHI2 and visible))) or \
                (e.sigma is None and (rms_db > MAX_RMS_DB or rms_deg > MAX_RMS_DEG)):
            raise IdentificationError(
                f"identify: the {e.test} model does not describe {e.name}: after the fit "
                f"its misfit is {rms_db:.3g} dB, {rms_deg:.3g} deg rms"
                + (f", {math.sqrt(reduced):.3g} times its stated uncertainty (rms)"
                   if reduced is not None else f" (at most {MAX_RMS_DB:g} dB, "
                                               f"{MAX_RMS_DEG:g} deg allowed)")
                + "; is it that test and that path, with its k (--stiffness-comp), and the "
                "DSP it ran: built from --nominal, with --domain/--method?")
        status = loop_stability(e.loop(estimate, problem.nominal, problem.design), e.digital)
        if status.unstable:
            raise IdentificationError(
                f"identify: on the fitted plant the {e.test} loop of {e.name} is unstable "
                f"({status.describe()}); a loop that was measured was stable: the fit is "
                "not a physical estimate (give a closer start, or check the test and the "
                "nominal set)")
        s_db, _, s_deg, _ = _misfit(e, model0)
        fits.append(ExperimentFit(e.name, e.test, e.points, rms_db, max_db, rms_deg, max_deg,
                                  s_db, s_deg, reduced, status.verdict))
    return tuple(fits), models, start_models


def _refuse_rank_deficient(problem: _Problem, u: np.ndarray, s: np.ndarray,
                           vt: np.ndarray) -> None:
    """Refuse the combinations along which no response moves, naming them and the bench
    tests that would determine them."""
    deficient = s < RANK_TOLERANCE * s[0]
    if not deficient.any():
        return
    basis = _sparse_basis(vt[deficient])
    combos = [_combination(v, problem.names) for v in basis]
    involved = tuple(dict.fromkeys(p for _, ps in combos for p in ps))
    tests = _tests_determining(problem, u, (basis / np.linalg.norm(basis, axis=1)[:, None]).T)
    which = (f"the {' or '.join(tests)} test would determine it" if tests else
             "no swept-sine test of the bench determines it")
    raise NotIdentifiableError(
        f"identify: the data do not determine {'; '.join(c for c, _ in combos)} (every "
        f"response is unchanged along {'it' if len(combos) == 1 else 'each'}: singular "
        f"value {s[-1] / s[0]:.1e} of the "
        f"largest); hold {_how_many(len(combos))} of {', '.join(involved)} (leave "
        f"{'it' if len(combos) == 1 else 'them'} out of --fit), or measure "
        f"more: {which}", tuple(c for c, _ in combos), involved, tests)


def _too_wide(logs: np.ndarray, below: np.ndarray, above: np.ndarray, span: np.ndarray
              ) -> np.ndarray:
    """Per parameter: its interval reaches more than a factor :data:`MAX_INTERVAL_FACTOR`
    below or above the estimate (positive quantities), or spans more than
    :data:`MAX_INTERVAL_SPAN` of its search range (the delay, the skew)."""
    widest = np.maximum(below, above)
    return np.where(logs, widest > math.log(MAX_INTERVAL_FACTOR),
                    below + above > MAX_INTERVAL_SPAN * span)


def _sparse_basis(null: np.ndarray) -> np.ndarray:
    """The rows of ``null`` (an orthonormal basis of the undetermined directions) in
    reduced row echelon form: the same span, each combination with as few parameters as
    elimination gives (``Kv^1 Ks^-1`` and ``Ka^1 Ks^-1`` rather than two rotations of
    them)."""
    basis = null.copy()
    row = 0
    for column in range(basis.shape[1]):
        if row == basis.shape[0]:
            break
        pivot = row + int(np.argmax(np.abs(basis[row:, column])))
        if abs(basis[pivot, column]) < 1e-3:  # noise of the SVD, not a direction
            continue
        basis[[row, pivot]] = basis[[pivot, row]]
        basis[row] /= basis[row, column]
        for other in range(basis.shape[0]):
            if other != row:
                basis[other] -= basis[other, column] * basis[row]
        row += 1
    basis[np.abs(basis) < 1e-3] = 0.0
    return basis[:row]


def _how_many(count: int) -> str:
    return {1: "one", 2: "two", 3: "three"}.get(count, str(count))


def _refuse_wide(problem: _Problem, u: np.ndarray, wide: np.ndarray, half: np.ndarray,
                 confidence: float) -> None:
    """Refuse the parameters whose interval spans more than the allowed factor, naming
    the bench test whose response moves most with each."""
    if not wide.any():
        return
    involved = tuple(np.array(problem.names)[wide])
    factor = float(np.exp(min(float(half[wide].max()), 700.0)))
    shown = f"{factor:.3g}" if factor < 1e6 else "more than 1e6"
    best = _most_sensitive(problem, u, np.flatnonzero(wide))
    pronoun = "it" if len(involved) == 1 else "them"
    hint = f"; the {best} test's response moves most with {pronoun}" if best else ""
    raise NotIdentifiableError(
        f"identify: the data determine {', '.join(involved)} only within a factor {shown} "
        f"({100 * confidence:g} %); hold {pronoun} (leave out "
        f"of --fit), or measure longer, with more points or over a wider band{hint}",
        involved, involved, (best,) if best else (), kind="wide")


def _most_sensitive(problem: _Problem, u: np.ndarray, indices: np.ndarray) -> str | None:
    """The bench preset whose log response moves most (rms) with the parameters at
    ``indices`` (the smallest of their slopes counts)."""
    best, best_slope = None, 0.0
    for name, slopes in _preset_slopes(problem, u, np.eye(u.size)[:, indices]).items():
        if min(slopes) > best_slope:
            best, best_slope = name, min(slopes)
    return best


#: The delay is added only when it lowers the residual significantly (an F-test at
#: this level) ...
DELAY_TEST_LEVEL = 0.01
#: ... and moves by more than this many samples from the start's (a smaller change is
#: not a delay the data need).
MIN_DELAY_CHANGE = 0.01


@dataclass(frozen=True)
class DelayDecision:
    """Whether the data need a computation delay other than the start's.

    Attributes
    ----------
    kept : bool
        The delay was fitted and kept.
    estimate, lower, upper : float
        The fitted delay and its interval, samples (NaN when the data did not
        determine it).
    p_value : float
        Of the F-test of the residual's drop (NaN when not tested).
    text : str
        The decision in one line.
    """

    kept: bool
    estimate: float
    lower: float
    upper: float
    p_value: float
    text: str


def _stated_rss(experiments: Sequence[Experiment], models: Sequence[np.ndarray]) -> float:
    """The residual sum of squares of ``models`` against the experiments as stated."""
    return float(sum(float(r @ r) for r in (e.residuals(m) for e, m in zip(
        experiments, models, strict=True))))


def identify_with_delay(experiments: Sequence[Experiment], start: GyroParams, *,
                        nominal: GyroParams | None = None,
                        design: ControllerDesign | None = None,
                        names: Sequence[str] | None = None,
                        settings: FitSettings | None = None,
                        progress: Callable[[str], None] | None = None
                        ) -> tuple[Identification, DelayDecision | None]:
    """:func:`identify`, then the same with the computation delay freed too, from its
    estimate; the delay is kept where the data need one: the residual drops by more than
    chance allows (F-test, :data:`DELAY_TEST_LEVEL`) and the delay moves by more than
    :data:`MIN_DELAY_CHANGE` samples. A ``names`` that already holds ``delay`` is fitted
    once (decision None).

    Returns
    -------
    (Identification, DelayDecision or None)
        The identification kept (its start and start models are the given start's).
    """
    from scipy.special import fdtrc

    nominal = start if nominal is None else nominal
    design = design_controller(nominal) if design is None else design
    names = check_names(default_names(start) if names is None else names, start)
    without = identify(experiments, start, nominal=nominal, design=design, names=names,
                       settings=settings, progress=progress)
    if "delay" in names or all(e.digital is None for e in experiments):
        return without, None  # the continuous model has no computation delay
    settings = settings or FitSettings()
    delay0 = start_value(start, "delay")
    try:
        freed = identify(experiments, without.estimate, nominal=nominal, design=design,
                         names=(*names, "delay"),
                         settings=FitSettings(random_starts=0, data_starts=False,
                                              max_iterations=settings.max_iterations,
                                              confidence=settings.confidence))
    except IdentificationError as exc:
        nan = math.nan
        return without, DelayDecision(False, nan, nan, nan, nan, "delay held at "
                                      f"{delay0:g} samples: freeing it, {exc}".replace(
                                          "identify: ", ""))
    # both on the uncertainties the files stated (each fit re-weights its own points)
    rss_without = _stated_rss(experiments, without.fitted)
    rss_with = _stated_rss(experiments, freed.fitted)
    f_statistic = (rss_without - rss_with) / (rss_with / freed.dof) if rss_with > 0 \
        else math.inf
    p_value = float(fdtrc(1, freed.dof, max(f_statistic, 0.0)))
    k = freed.names.index("delay")
    estimate = float(freed.values[k])
    kept = p_value < DELAY_TEST_LEVEL and abs(estimate - delay0) > MIN_DELAY_CHANGE
    interval = interval_text(estimate, float(freed.lower[k]), float(freed.upper[k]), 4)
    interval = interval.replace(" [", " samples [", 1)
    change = residual_change_text(rss_without, rss_with)
    if kept:
        text = (f"delay fitted: {interval}, the start's {delay0:g}; the residual {change} "
                f"(F-test p = {p_value:.2g})")
        starts = np.append(without.start_values, delay0)
        chosen = replace(freed, start=start, start_values=starts, started=without.started,
                         experiments=tuple(
                             replace(e, start_rms_db=s.start_rms_db,
                                     start_rms_deg=s.start_rms_deg)
                             for e, s in zip(freed.experiments, without.experiments,
                                             strict=True)),
                         starts=without.starts + freed.starts,
                         evaluations=without.evaluations + freed.evaluations)
        return chosen, DelayDecision(True, estimate, float(freed.lower[k]),
                                     float(freed.upper[k]), p_value, text)
    why = (f"it moves by only {abs(estimate - delay0):.2g} samples (less than "
           f"{MIN_DELAY_CHANGE:g})" if p_value < DELAY_TEST_LEVEL else
           f"the residual {change}{' only' if change.startswith('falls') else ''} "
           f"(F-test p = {p_value:.2g})")
    text = (f"delay held at {delay0:g} samples: freed, it comes to {interval}, but {why}: "
            "the data do not need it")
    return without, DelayDecision(False, estimate, float(freed.lower[k]),
                                  float(freed.upper[k]), p_value, text)
