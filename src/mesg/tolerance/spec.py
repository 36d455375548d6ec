"""The tolerance spec: what varies, how, the fixed design, and what must hold.

A spec is a TOML file (``mesg tolerance --spec tol.toml``)::

    [design]                       # the one design every sample is built with
    params = "nominal.toml"        # the nominal set (relative to this file); default Table 1
    loop = "full"                  # configuration, model, inner, outer, outer_damping,
    model = "rigid-body"           # stiffness_comp: as the command line's options
    method = "tustin"              # the DSP's discretisation (prewarp_hz optional)

    [sampling]
    seed = 20261216                # the run's one seed (numpy SeedSequence entropy)

    [parameters.Je]                # how the true rotor differs from the nominal set
    distribution = "normal"        # normal | uniform | truncnormal | lognormal
    sigma = 0.02                   # relative (true = nominal (1 + x)) unless relative = false
    axes = "each"                  # each axis its own draw (anisotropy) or "common"

    [parameters.pickoff_skew]      # absolute, rad: the pick-off axes' non-orthogonality
    distribution = "uniform"
    low = -1e-3
    high = 1e-3

    [correlations]
    "Je.x:Je.y" = 0.8              # between the normal scores of two dimensions

    [[requirements]]
    metric = "rate_coupling"       # dB, at frequency_hz, worst axis
    frequency_hz = 1.0
    max = -40.0

Parameters (:data:`PARAMETERS`): the rotor's Je, C (which also scales lambda = C omega),
spin (H and lambda together), H, lambda; the electronics' Kv, Ka, Ks, Kn; and two
angles that are always absolute: ``pickoff_skew`` (rad, enters the loop) and
``misalignment`` (rad, the gyro's rotation in its mount about the spin axis: the case
sees the platform's rates rotated, R(a) Omega).

Distributions of a deviation x (:data:`DISTRIBUTIONS`): ``normal`` (``sigma``, optional
``mean``), ``uniform`` (``low``, ``high``), ``truncnormal`` (``sigma``, ``low``,
``high``, optional ``mean``), ``lognormal`` (``sigma`` of ln, optional ``mean`` of ln;
relative only: true = nominal exp(x)). Every dimension is drawn from a normal score
z (correlated by the ``[correlations]`` matrix through its Cholesky factor, a Gaussian
copula) mapped through the marginal's inverse CDF, so a correlation is exact for
normal marginals and a rank correlation's monotone image otherwise.

A relative deviation must keep the value physical: the spec is refused when a draw
could reach nominal x (1 + x) <= 0 (normal: |mean| + 8 sigma >= 1; uniform, truncnormal:
low <= -1), naming the parameter.

Requirements (:data:`METRICS`), each at the rate output (O Vd in the full loop, Vd
without O) or the position: ``rate_coupling`` (dB, ``max``), ``position_coupling``
(dB, ``max``), ``position_attenuation`` (dB, ``min``; the loop needs the inner
decoupler), ``scale_factor`` (%, ``within``: |SF/SF_nominal - 1| on both axes),
``range`` (deg/s, ``min``: the rate amplitude at ``frequency_hz`` whose DAC command
reaches the DAC limit, the steady linear range), ``gain_margin`` (dB, ``min``: the
smaller of the decrease and increase margins) and ``phase_margin`` (deg, ``min``) at the
DAC break point in ``domain`` (default digital, :mod:`mesg.tolerance.margins`), and
``stable`` (``domain`` = continuous or digital). The frequency metrics are those of the
continuous loop; a sample whose continuous loop is not stable fails every requirement
(its numbers are kept, flagged); a margin requirement also needs the loop of its own
domain stable.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mesg.errors import ConfigurationError, ParameterFileError

#: Parameters a spec can vary: name -> (section of the parameter set, per-axis, unit of an
#: absolute deviation).
PARAMETERS: dict[str, tuple[str, bool, str]] = {
    "Je": ("rotor", True, "kg m^2"),
    "C": ("rotor", True, "N m s/rad"),
    "spin": ("rotor", False, "rev/min"),
    "H": ("rotor", False, "N m s"),
    "lambda": ("rotor", True, "N m/rad"),
    "Kv": ("electronics", True, "N m/V"),
    "Ka": ("electronics", True, "V/V"),
    "Ks": ("electronics", True, "V/rad"),
    "Kn": ("electronics", True, "N m/rad"),
    "pickoff_skew": ("electronics", False, "rad"),
    "misalignment": ("mount", False, "rad"),
}
#: Parameters that are angles about zero: always absolute.
ANGLES = ("pickoff_skew", "misalignment")
DISTRIBUTIONS = ("normal", "uniform", "truncnormal", "lognormal")
METRICS: dict[str, tuple[str, str]] = {
    "rate_coupling": ("max", "dB"),
    "position_coupling": ("max", "dB"),
    "position_attenuation": ("min", "dB"),
    "scale_factor": ("within", "%"),
    "range": ("min", "deg/s"),
    "gain_margin": ("min", "dB"),
    "phase_margin": ("min", "deg"),
    "stable": ("domain", ""),
}
#: Metrics of a whole loop in one domain (no frequency): the margins at the DAC.
MARGIN_METRICS = ("gain_margin", "phase_margin")
DOMAINS = ("continuous", "digital")
_DESIGN_KEYS = ("params", "loop", "model", "inner", "outer", "outer_damping",
                "stiffness_comp", "method", "prewarp_hz")
_SAMPLING_KEYS = ("seed", "block")
#: Samples per random stream (one SeedSequence child each) and per evaluation batch: a
#: sample's numbers depend on its block alone, whatever the chunking or the workers.
DEFAULT_BLOCK = 1024
MAX_BLOCK = 1 << 16
_SIGMA_LIMIT = 8.0  # a relative normal must keep mean - 8 sigma above -1


def frequency_label(f_hz: float) -> str:
    """How a frequency names a result column: ``1Hz``, ``100.00001Hz`` (12 significant
    digits, so that two requirement frequencies never share a column)."""
    return f"{f_hz:.12g}Hz"


@dataclass(frozen=True)
class Distribution:
    """The distribution of one dimension's deviation x."""

    kind: str
    sigma: float = 0.0
    mean: float = 0.0
    low: float = -math.inf
    high: float = math.inf

    def describe(self) -> str:
        """One line: ``normal(sigma=0.02)``, ``uniform(-0.01, 0.01)``..."""
        if self.kind == "uniform":
            return f"uniform({self.low:g}, {self.high:g})"
        mean = f"mean={self.mean:g}, " if self.mean else ""
        if self.kind == "truncnormal":
            return f"truncnormal({mean}sigma={self.sigma:g}, [{self.low:g}, {self.high:g}])"
        return f"{self.kind}({mean}sigma={self.sigma:g})"


@dataclass(frozen=True)
class Dimension:
    """One random dimension: a parameter (or one axis of it) and its distribution.

    Attributes
    ----------
    name : str
        ``Je`` (both axes, one draw), ``Je.x`` / ``Je.y`` (one axis each), ``spin``...
    parameter : str
        A key of :data:`PARAMETERS`.
    axes : tuple of int
        The axes this draw sets: (0, 1), (0,) or (1,).
    relative : bool
        True: value = nominal (1 + x) (lognormal: nominal exp(x)); False: nominal + x.
    distribution : Distribution
    """

    name: str
    parameter: str
    axes: tuple[int, ...]
    relative: bool
    distribution: Distribution


@dataclass(frozen=True)
class Requirement:
    """One requirement a sample must meet.

    Attributes
    ----------
    metric : str
        A key of :data:`METRICS`.
    frequency_hz : float or None
        Where the frequency metrics are read (None for ``stable``).
    limit : float or None
        ``max`` / ``min`` / ``within`` value (None for ``stable``).
    domain : str
        ``stable``'s domain (continuous or digital); "continuous" for the others.
    """

    metric: str
    frequency_hz: float | None
    limit: float | None
    domain: str = "continuous"

    @property
    def column(self) -> str:
        """The metric's column in the results: ``rate_coupling_db@1Hz``, ``stable_digital``."""
        if self.metric == "stable":
            return f"stable_{self.domain}"
        unit = METRICS[self.metric][1].replace("%", "pct").replace("/", "p").lower()
        if self.metric in MARGIN_METRICS:
            return f"{self.metric}_{unit}_{self.domain}"
        if self.metric == "range":
            return f"range_dps@{frequency_label(self.frequency_hz)}"
        return f"{self.metric}_{unit}@{frequency_label(self.frequency_hz)}"

    @property
    def label(self) -> str:
        """What the requirement asks, in words: ``rate_coupling <= -40 dB at 1 Hz``."""
        if self.metric == "stable":
            return f"{self.domain} loop stable"
        kind, unit = METRICS[self.metric]
        op = {"max": "<=", "min": ">=", "within": "within +-"}[kind]
        if self.metric in MARGIN_METRICS:
            return f"{self.metric} at the DAC ({self.domain}) {op} {self.limit:g} {unit}"
        return f"{self.metric} {op} {self.limit:g} {unit} at {self.frequency_hz:g} Hz"

    def margin(self, value: np.ndarray) -> np.ndarray:
        """How far ``value`` is inside the requirement (>= 0 passes), in its unit
        (``stable``: 1 stable, -1 not)."""
        kind = METRICS[self.metric][0]
        if kind == "max":
            return self.limit - value
        if kind == "min":
            return value - self.limit
        if kind == "within":
            return self.limit - np.abs(value)
        return np.where(value, 1.0, -1.0)


@dataclass(frozen=True)
class DesignSpec:
    """The fixed design: the nominal set's file and the loop's and DSP's options."""

    params: str | None = None
    loop: str = "full"
    model: str = "rigid-body"
    inner: str = "damped"
    outer: str = "paper"
    outer_damping: float = 0.0
    stiffness_comp: float | None = None
    method: str = "tustin"
    prewarp_hz: float | None = None


@dataclass(frozen=True)
class ToleranceSpec:
    """A validated tolerance spec (:func:`load_spec`, :func:`spec_from_mapping`)."""

    design: DesignSpec
    dimensions: tuple[Dimension, ...]
    correlation: np.ndarray = field(compare=False)
    requirements: tuple[Requirement, ...]
    seed: int
    block: int = DEFAULT_BLOCK
    source: str = "spec"
    text: str = field(default="", compare=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The dimensions' names, in column order."""
        return tuple(d.name for d in self.dimensions)

    @property
    def frequencies_hz(self) -> np.ndarray:
        """The requirement frequencies, sorted, without repeats."""
        return np.array(sorted({r.frequency_hz for r in self.requirements
                                if r.frequency_hz is not None}), dtype=float)

    def digest(self) -> str:
        """A hash of everything that decides the samples and their numbers (a resumed run
        must match it)."""
        # The nominal set's file is not in it: its content is compared on its own (a
        # resumed run may name it by another path).
        design = {k: v for k, v in self.design.__dict__.items() if k != "params"}
        body = {"design": design, "seed": self.seed, "block": self.block,
                "dimensions": [(d.name, d.parameter, d.axes, d.relative,
                                d.distribution.__dict__) for d in self.dimensions],
                "correlation": self.correlation.tolist(),
                "requirements": [r.__dict__ for r in self.requirements]}
        return hashlib.sha256(json.dumps(body, sort_keys=True, default=str).encode()
                              ).hexdigest()[:16]


def load_spec(path: str | Path) -> ToleranceSpec:
    """Read and validate a tolerance spec.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    ToleranceSpec
        ``design.params`` resolved against the spec's folder.

    Raises
    ------
    ParameterFileError
        Missing, unreadable or not TOML.
    ConfigurationError
        Any invalid key or value, naming the section and key.
    """
    from mesg.files import read_input_text

    text = read_input_text(path, noun="tolerance spec", max_bytes=1 << 20,
                           error=ParameterFileError)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterFileError(f"{path}: not valid TOML ({exc})") from None
    return spec_from_mapping(data, source=str(path), folder=Path(path).parent, text=text)


def spec_from_mapping(data: dict, *, source: str = "spec", folder: Path | None = None,
                      text: str = "") -> ToleranceSpec:
    """A :class:`ToleranceSpec` from a TOML-shaped mapping (see the module docstring).

    Raises
    ------
    ConfigurationError
        Naming ``source``, the section and the key, the bad value and what is allowed.
    """
    where = _Where(source)
    _only(data, ("design", "sampling", "parameters", "correlations", "requirements"),
          where, "")
    design = _design(_section(data, "design", where), where, folder)
    sampling = _section(data, "sampling", where)
    _only(sampling, _SAMPLING_KEYS, where, "[sampling]")
    if "seed" not in sampling:
        raise ConfigurationError(f"{where}: [sampling] seed: missing; expected a whole "
                                 "number >= 0 (the run's seed)")
    seed = _integer(sampling["seed"], where, "[sampling] seed", 0, 2**63 - 1)
    block = _integer(sampling.get("block", DEFAULT_BLOCK), where, "[sampling] block", 1,
                     MAX_BLOCK)
    parameters = _section(data, "parameters", where)
    if not parameters:
        raise ConfigurationError(f"{where}: [parameters]: no parameter varies; expected at "
                                 f"least one of {', '.join(PARAMETERS)}")
    dimensions: list[Dimension] = []
    for name, body in parameters.items():
        dimensions.extend(_dimensions(name, body, where))
    correlation = _correlation(_section(data, "correlations", where),
                               tuple(d.name for d in dimensions), where)
    requirements = data.get("requirements", [])
    if not isinstance(requirements, list) or not requirements:
        raise ConfigurationError(f"{where}: [[requirements]]: expected at least one "
                                 f"requirement (metric = {', '.join(METRICS)})")
    reqs = tuple(_requirement(i, body, design, where) for i, body in enumerate(requirements))
    columns = [r.column for r in reqs]
    for column in columns:
        if columns.count(column) > 1:
            raise ConfigurationError(f"{where}: [[requirements]]: {column} is required twice")
    return ToleranceSpec(design, tuple(dimensions), correlation, reqs, seed, block, source,
                         text)


class _Where:
    def __init__(self, source: str) -> None:
        self.source = source

    def __str__(self) -> str:
        return self.source


def _section(data: dict, name: str, where: _Where) -> dict:
    body = data.get(name, {})
    if not isinstance(body, dict):
        raise ConfigurationError(f"{where}: [{name}] must be a table")
    return body


def _only(body: dict, allowed: tuple[str, ...], where: _Where, section: str) -> None:
    for key in body:
        if key not in allowed:
            head = f"{section} " if section else ""
            raise ConfigurationError(f"{where}: {head}{key}: unknown key; expected "
                                     f"{', '.join(allowed)}")


def _number(value, where: _Where, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(float(value)):
        raise ConfigurationError(f"{where}: {key} = {value!r}: expected a finite number")
    return float(value)


def _integer(value, where: _Where, key: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigurationError(f"{where}: {key} = {value!r}: expected a whole number from "
                                 f"{low} to {high}")
    return int(value)


def _design(body: dict, where: _Where, folder: Path | None) -> DesignSpec:
    _only(body, _DESIGN_KEYS, where, "[design]")
    values: dict = {}
    for key in ("loop", "model", "inner", "outer", "method"):
        if key in body:
            if not isinstance(body[key], str):
                raise ConfigurationError(f"{where}: [design] {key} = {body[key]!r}: expected "
                                         "a name")
            values[key] = body[key]
    if "params" in body:
        if not isinstance(body["params"], str) or not body["params"]:
            raise ConfigurationError(f"{where}: [design] params = {body['params']!r}: "
                                     "expected a parameter file's path")
        path = Path(body["params"])
        values["params"] = str(path if folder is None or path.is_absolute()
                               else folder / path)
    for key in ("outer_damping", "stiffness_comp", "prewarp_hz"):
        if key in body:
            values[key] = _number(body[key], where, f"[design] {key}")
    design = DesignSpec(**values)
    try:  # the options are checked where they are defined
        loop, _ = design_options(design)
    except ConfigurationError as exc:
        raise ConfigurationError(f"{where}: [design] {exc}") from None
    # a decoupler setting the loop does not use would be ignored without a word
    if "outer" in body and not loop.configuration.has_outer:
        raise ConfigurationError(f"{where}: [design] outer = {design.outer!r} with loop = "
                                 f"{design.loop!r}: only the full loop has an outer "
                                 "decoupler; use loop = \"full\" or drop outer")
    if "outer_damping" in body and (loop.outer.value != "rigid-body"
                                    or not loop.configuration.has_outer):
        raise ConfigurationError(f"{where}: [design] outer_damping = {design.outer_damping!r}"
                                 f" with loop = {design.loop!r}, outer = {design.outer!r}: "
                                 "only the rigid-body outer decoupler of the full loop has "
                                 "poles to damp; use loop = \"full\", outer = \"rigid-body\"")
    if "inner" in body and not loop.configuration.has_inner:
        raise ConfigurationError(f"{where}: [design] inner = {design.inner!r} with loop = "
                                 f"{design.loop!r}: only the inner and full loops have an "
                                 "inner decoupler; drop inner")
    return design


def design_options(design: DesignSpec):
    """The :class:`~mesg.loop.LoopOptions` and :class:`~mesg.digital.DigitalOptions` of
    ``design``.

    Raises
    ------
    ConfigurationError
        An option out of its allowed set.
    """
    from mesg.digital.model import DigitalOptions
    from mesg.loop.config import LoopOptions, compensated_configuration

    loop = LoopOptions(configuration=compensated_configuration(design.loop,
                                                               design.stiffness_comp),
                       formulation=design.model, stiffness_comp=design.stiffness_comp,
                       outer=design.outer, outer_damping=design.outer_damping,
                       inner=design.inner)
    return loop, DigitalOptions(method=design.method, prewarp_hz=design.prewarp_hz)


def _dimensions(name: str, body, where: _Where) -> list[Dimension]:
    if name not in PARAMETERS:
        raise ConfigurationError(f"{where}: [parameters.{name}]: unknown parameter; expected "
                                 f"one of {', '.join(PARAMETERS)}")
    if not isinstance(body, dict):
        raise ConfigurationError(f"{where}: [parameters.{name}] must be a table")
    key = f"[parameters.{name}]"
    _only(body, ("distribution", "sigma", "mean", "low", "high", "relative", "axes"), where,
          key)
    if "distribution" not in body:
        raise ConfigurationError(f"{where}: {key} distribution: missing; expected one of "
                                 f"{', '.join(DISTRIBUTIONS)}")
    kind = body["distribution"]
    if kind not in DISTRIBUTIONS:
        raise ConfigurationError(f"{where}: {key} distribution = {kind!r}: expected one of "
                                 f"{', '.join(DISTRIBUTIONS)}")
    angle = name in ANGLES
    relative = body.get("relative", not angle)
    if not isinstance(relative, bool):
        raise ConfigurationError(f"{where}: {key} relative = {relative!r}: expected true or "
                                 "false")
    if angle and relative:
        raise ConfigurationError(f"{where}: {key} relative = true: {name} is an angle about "
                                 "0 rad; its deviation is absolute")
    if kind == "lognormal" and not relative:
        raise ConfigurationError(f"{where}: {key}: a lognormal deviation is a factor; "
                                 "it needs relative = true")
    per_axis = PARAMETERS[name][1]
    axes = body.get("axes", "common")
    if axes not in ("common", "each"):
        raise ConfigurationError(f"{where}: {key} axes = {axes!r}: expected common (one "
                                 "draw for both axes) or each (anisotropy)")
    if axes == "each" and not per_axis:
        raise ConfigurationError(f"{where}: {key} axes = 'each': {name} has no per-axis "
                                 "values; expected common")
    distribution = _distribution(kind, body, where, key)
    if relative:
        _check_physical(distribution, where, key)
    if axes == "each":
        return [Dimension(f"{name}.{a}", name, (i,), relative, distribution)
                for i, a in enumerate("xy")]
    return [Dimension(name, name, (0, 1) if per_axis else (0,), relative, distribution)]


def _distribution(kind: str, body: dict, where: _Where, key: str) -> Distribution:
    needs = {"normal": ("sigma",), "lognormal": ("sigma",), "uniform": ("low", "high"),
             "truncnormal": ("sigma", "low", "high")}[kind]
    allowed = needs + (("mean",) if kind != "uniform" else ())
    for name in ("sigma", "mean", "low", "high"):
        if name in body and name not in allowed:
            raise ConfigurationError(f"{where}: {key} {name}: not a parameter of a {kind} "
                                     f"distribution; expected {', '.join(allowed)}")
    for name in needs:
        if name not in body:
            raise ConfigurationError(f"{where}: {key} {name}: missing; a {kind} "
                                     f"distribution needs {', '.join(needs)}")
    values = {n: _number(body[n], where, f"{key} {n}") for n in allowed if n in body}
    if "sigma" in values and values["sigma"] <= 0:
        raise ConfigurationError(f"{where}: {key} sigma = {values['sigma']!r}: expected > 0")
    if "low" in values and not values["low"] < values["high"]:
        raise ConfigurationError(f"{where}: {key} low = {values['low']!r}, high = "
                                 f"{values['high']!r}: expected low < high")
    if kind == "truncnormal":
        mean, sigma = values.get("mean", 0.0), values["sigma"]
        if not values["low"] <= mean + 6 * sigma or not values["high"] >= mean - 6 * sigma:
            raise ConfigurationError(f"{where}: {key}: [low, high] lies more than 6 sigma "
                                     "from the mean; expected an interval the normal reaches")
    return Distribution(kind, **values)


def _check_physical(d: Distribution, where: _Where, key: str) -> None:
    """A relative deviation keeps nominal (1 + x) > 0 (lognormal always does)."""
    if d.kind == "normal" and abs(d.mean) + _SIGMA_LIMIT * d.sigma >= 1.0:
        raise ConfigurationError(
            f"{where}: {key}: relative normal with mean {d.mean:g}, sigma {d.sigma:g} "
            f"reaches nominal (1 + x) <= 0 within {_SIGMA_LIMIT:g} sigma; expected "
            f"|mean| + {_SIGMA_LIMIT:g} sigma < 1 (or truncnormal, lognormal)")
    if d.kind in ("uniform", "truncnormal") and d.low <= -1.0:
        raise ConfigurationError(f"{where}: {key} low = {d.low:g}: a relative deviation "
                                 "needs low > -1 (the value stays > 0)")


def _correlation(body: dict, names: tuple[str, ...], where: _Where) -> np.ndarray:
    matrix = np.eye(len(names))
    given: set[frozenset[str]] = set()
    for key, value in body.items():
        parts = key.split(":")
        if len(parts) != 2 or any(p not in names for p in parts) or parts[0] == parts[1]:
            raise ConfigurationError(f"{where}: [correlations] {key!r}: expected "
                                     "\"A:B\" of two different dimensions of "
                                     f"[parameters]: {', '.join(names)}")
        rho = _number(value, where, f"[correlations] {key!r}")
        if not -1.0 < rho < 1.0:
            raise ConfigurationError(f"{where}: [correlations] {key!r} = {rho!r}: expected "
                                     "-1 < rho < 1")
        i, j = names.index(parts[0]), names.index(parts[1])
        if frozenset(parts) in given:
            raise ConfigurationError(f"{where}: [correlations] {key!r}: the pair is given "
                                     "twice")
        given.add(frozenset(parts))
        matrix[i, j] = matrix[j, i] = rho
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        raise ConfigurationError(f"{where}: [correlations]: the correlation matrix is not "
                                 "positive definite; expected a consistent set of "
                                 "correlations") from None
    return matrix


def _requirement(index: int, body, design: DesignSpec, where: _Where) -> Requirement:
    key = f"[[requirements]] #{index + 1}"
    if not isinstance(body, dict):
        raise ConfigurationError(f"{where}: {key} must be a table")
    metric = body.get("metric")
    if metric not in METRICS:
        raise ConfigurationError(f"{where}: {key} metric = {metric!r}: expected one of "
                                 f"{', '.join(METRICS)}")
    kind = METRICS[metric][0]
    if metric == "stable":
        _only(body, ("metric", "domain"), where, key)
        domain = body.get("domain", "digital")
        if domain not in DOMAINS:
            raise ConfigurationError(f"{where}: {key} domain = {domain!r}: expected "
                                     f"{' or '.join(DOMAINS)}")
        return Requirement(metric, None, None, domain)
    if metric in MARGIN_METRICS:
        _only(body, ("metric", "domain", "min"), where, key)
        domain = body.get("domain", "digital")
        if domain not in DOMAINS:
            raise ConfigurationError(f"{where}: {key} domain = {domain!r}: expected "
                                     f"{' or '.join(DOMAINS)}")
        if "min" not in body:
            raise ConfigurationError(f"{where}: {key} min: missing; {metric} needs min")
        limit = _number(body["min"], where, f"{key} min")
        if not limit >= 0:
            raise ConfigurationError(f"{where}: {key} min = {limit!r}: expected a margin "
                                     ">= 0")
        return Requirement(metric, None, limit, domain)
    _only(body, ("metric", "frequency_hz", kind), where, key)
    for needed in ("frequency_hz", kind):
        if needed not in body:
            raise ConfigurationError(f"{where}: {key} {needed}: missing; {metric} needs "
                                     f"frequency_hz and {kind}")
    f = _number(body["frequency_hz"], where, f"{key} frequency_hz")
    if not f > 0:
        raise ConfigurationError(f"{where}: {key} frequency_hz = {f!r}: expected > 0 Hz")
    limit = _number(body[kind], where, f"{key} {kind}")
    if metric == "range" and not limit > 0:
        raise ConfigurationError(f"{where}: {key} min = {limit!r}: expected a range > 0 "
                                 "deg/s")
    if kind == "within" and not limit > 0:
        raise ConfigurationError(f"{where}: {key} within = {limit!r}: expected > 0 %")
    if metric == "position_attenuation" and design.loop not in ("inner", "full"):
        raise ConfigurationError(f"{where}: {key}: position_attenuation compares the loop "
                                 f"with and without D; [design] loop = {design.loop!r} has "
                                 "no D (expected inner or full)")
    return Requirement(metric, f, limit)
