"""Robust stability over a box of parameters: vertices, worst point, largest box, maps.

A fixed design (Gc designed on the nominal set) meets a real rotor whose parameters
differ from the nominal ones, and its decouplers D, O and the stiffness term Kc are
built from estimates that differ again. A :class:`ParameterBox` gives each parameter a
multiplicative range for the *true* plant and, independently, for the designer's
*estimate* (what builds Kc, D and O); the default (:data:`DEFAULT_BOX`) is spin +-2 %,
Kv +-20 %, Kn +-20 %, Je +-5 %, C x0.5...x2 on both, ten dimensions.

:func:`box_search` evaluates the loop's stability at every vertex (2^10 = 1024 loops for
the default box; the smallest damping ratio is the measure, so a vertex is ranked even
when stable), then searches locally (bounded Powell in log-factor
coordinates) from the worst vertex, since the worst point of a box need not be a vertex
(a nutation mode can be least damped inside). :func:`largest_box` finds by bisection the
largest scaling of the box's log-ranges that keeps every vertex stable.
:func:`stability_map` gives a 2-D map over two of the box's dimensions.

The measure is the smallest damping ratio -Re(p)/|p| of the loop's poles (continuous,
or the s-plane equivalents ln(z)/T of the DSP's poles); negative is unstable.
Spin scales H and lambda (H = Jz omega, lambda = C omega), C scales C and lambda.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from mesg.blas import one_blas_thread
from mesg.blocks.controller import ControllerDesign
from mesg.blocks.rotor import Formulation
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop, LoopOptions
from mesg.params.model import GyroParams

if TYPE_CHECKING:
    from mesg.digital.model import DigitalOptions

BOX_PARAMETERS = ("spin_rpm", "Kv", "Kn", "Je", "C", "Ks", "Ka")
TARGETS = ("true", "estimate")


@dataclass(frozen=True)
class ParameterBox:
    """Multiplicative ranges of parameters, for the true plant and for the estimates.

    Attributes
    ----------
    ranges : tuple of (target, parameter, low, high)
        ``target`` is ``"true"`` or ``"estimate"``; ``low <= 1 <= high`` are factors on
        the nominal value.
    """

    ranges: tuple[tuple[str, str, float, float], ...]

    def __post_init__(self) -> None:
        if not isinstance(self.ranges, tuple) or not self.ranges:
            raise ConfigurationError(f"box ranges = {self.ranges!r}: expected a non-empty "
                                     "tuple of (target, parameter, low, high)")
        seen = set()
        for entry in self.ranges:
            if not (isinstance(entry, tuple) and len(entry) == 4
                    and all(isinstance(v, int | float) and not isinstance(v, bool)
                            for v in entry[2:])):
                raise ConfigurationError(f"box range {entry!r}: expected (target, parameter, "
                                         "low, high) with numeric factors")
            target, parameter, low, high = entry
            name = f"{target}.{parameter}"
            if target not in TARGETS:
                raise ConfigurationError(f"box {name}: target {target!r}: expected one of "
                                         f"{', '.join(TARGETS)}")
            if parameter not in BOX_PARAMETERS:
                raise ConfigurationError(f"box {name}: parameter {parameter!r}: expected one "
                                         f"of {', '.join(BOX_PARAMETERS)}")
            if not (math.isfinite(low) and math.isfinite(high) and 0 < low <= 1 <= high):
                raise ConfigurationError(f"box {name} = [{low!r}, {high!r}]: expected finite "
                                         "factors 0 < low <= 1 <= high")
            if name in seen:
                raise ConfigurationError(f"box {name}: given twice")
            seen.add(name)

    @classmethod
    def symmetric(cls, spreads: dict[str, tuple[float, float]],
                  targets: tuple[str, ...] = TARGETS) -> ParameterBox:
        """The same ranges {parameter: (low, high)} on each target."""
        return cls(tuple((t, p, lo, hi) for t in targets for p, (lo, hi) in spreads.items()))

    @property
    def names(self) -> tuple[str, ...]:
        """``target.parameter`` of each dimension."""
        return tuple(f"{t}.{p}" for t, p, _, _ in self.ranges)

    def log_bounds(self, scale: float = 1.0) -> np.ndarray:
        """(n, 2) log-factor bounds, each range's logs multiplied by ``scale``."""
        return scale * np.log(np.array([[lo, hi] for _, _, lo, hi in self.ranges]))

    def describe(self, scale: float = 1.0) -> str:
        """One line: each dimension and its range (scaled in log by ``scale``)."""
        parts = []
        for name, (lo, hi) in zip(self.names, np.exp(self.log_bounds(scale)), strict=True):
            if abs((hi - 1) - (1 - lo)) < 1e-9:
                parts.append(f"{name} +-{100 * (hi - 1):.3g} %")
            else:
                parts.append(f"{name} x{lo:.3g}..x{hi:.3g}")
        return ", ".join(parts)


def parse_range(text: str) -> tuple[str, str, float, float]:
    """``TARGET.PARAMETER=LOW:HIGH`` (or ``PARAMETER=...`` for the true value) as a
    range of :class:`ParameterBox`; e.g. ``true.Kv=0.8:1.2``, ``estimate.Je=0.95:1.05``.

    Raises
    ------
    ConfigurationError
        Not of that form, or the factors are not numbers.
    """
    name, sep, values = text.partition("=")
    low, sep2, high = values.partition(":")
    target, dot, parameter = name.strip().rpartition(".")
    if not sep or not sep2 or not parameter:
        raise ConfigurationError(f"box range {text!r}: expected TARGET.PARAMETER=LOW:HIGH, "
                                 "e.g. true.Kv=0.8:1.2")
    try:
        factors = float(low), float(high)
    except ValueError:
        raise ConfigurationError(f"box range {text!r}: LOW and HIGH must be numbers (factors "
                                 "on the nominal value)") from None
    return (target if dot else "true"), parameter, *factors


def load_box(path: str) -> ParameterBox:
    """A box from a TOML file: sections ``[true]`` and ``[estimate]``, each key a
    parameter of :data:`BOX_PARAMETERS` with ``[low, high]`` factors, e.g.
    ``[true]  Kv = [0.8, 1.2]``.

    Raises
    ------
    ParameterFileError
        Missing, unreadable or not TOML.
    ConfigurationError
        An unknown section or parameter, or a value that is not two factors.
    """
    import tomllib

    from mesg.errors import ParameterFileError

    try:
        with open(path, "rb") as handle:
            data = tomllib.load(handle)
    except OSError as exc:
        raise ParameterFileError(f"{path}: cannot read the box file ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterFileError(f"{path}: not valid TOML ({exc})") from None
    ranges = []
    for target, body in data.items():
        if target not in TARGETS or not isinstance(body, dict):
            raise ConfigurationError(f"{path}: [{target}]: expected sections "
                                     f"{', '.join('[' + t + ']' for t in TARGETS)}")
        for parameter, value in body.items():
            if not (isinstance(value, list) and len(value) == 2
                    and all(isinstance(v, int | float) and not isinstance(v, bool)
                            for v in value)):
                raise ConfigurationError(f"{path}: [{target}] {parameter} = {value!r}: "
                                         "expected [low, high] factors")
            ranges.append((target, parameter, float(value[0]), float(value[1])))
    if not ranges:
        raise ConfigurationError(f"{path}: the box has no ranges")
    try:
        return ParameterBox(tuple(ranges))
    except ConfigurationError as exc:
        raise ConfigurationError(f"{path}: {exc}") from None


DEFAULT_BOX = ParameterBox.symmetric({"spin_rpm": (0.98, 1.02), "Kv": (0.8, 1.2),
                                      "Kn": (0.8, 1.2), "Je": (0.95, 1.05), "C": (0.5, 2.0)})


def scaled_params(params: GyroParams, factors: dict[str, float]) -> GyroParams:
    """``params`` with parameters multiplied by ``factors``.

    Parameters
    ----------
    params : GyroParams
    factors : dict
        {parameter: factor}, each parameter one of :data:`BOX_PARAMETERS` and each
        factor finite and positive. Spin scales H and lambda with it (H = Jz omega,
        lambda = C omega), C scales lambda.

    Returns
    -------
    GyroParams

    Raises
    ------
    ConfigurationError
        An unknown parameter or a factor that is not finite and positive.
    """
    for name, factor in factors.items():
        if name not in BOX_PARAMETERS:
            raise ConfigurationError(f"scaled parameter {name!r}: expected one of "
                                     f"{', '.join(BOX_PARAMETERS)}")
        if not (isinstance(factor, int | float) and not isinstance(factor, bool)
                and math.isfinite(factor) and factor > 0):
            raise ConfigurationError(f"scale factor of {name} = {factor!r}: expected a "
                                     "finite factor > 0")
    r, e = params.rotor, params.electronics
    spin, c = factors.get("spin_rpm", 1.0), factors.get("C", 1.0)
    je = factors.get("Je", 1.0)
    rotor = replace(r, spin_rpm=r.spin_rpm * spin, H=r.H * spin,
                    Je=(r.Je[0] * je, r.Je[1] * je), C=(r.C[0] * c, r.C[1] * c),
                    lam=(r.lam[0] * c * spin, r.lam[1] * c * spin))

    def pair(values, name):
        f = factors.get(name, 1.0)
        return (values[0] * f, values[1] * f)

    electronics = replace(e, Kv=pair(e.Kv, "Kv"), Kn=pair(e.Kn, "Kn"), Ks=pair(e.Ks, "Ks"),
                          Ka=pair(e.Ka, "Ka"))
    return replace(params, rotor=rotor, electronics=electronics,
                   source=f"{params.source} scaled")


def box_loop(box: ParameterBox, log_factors: np.ndarray, nominal: GyroParams,
             design: ControllerDesign, options: LoopOptions,
             plant: GyroParams | None = None) -> Loop:
    """The loop at one point of the box (log-factors per dimension): the true plant is
    ``plant`` (default ``nominal``) times the ``true`` factors, the estimates that build
    Kc, D and O are ``nominal`` times the ``estimate`` factors."""
    if np.shape(log_factors) != (len(box.ranges),):
        raise ConfigurationError(f"box point of shape {np.shape(log_factors)}: expected one "
                                 f"log-factor per dimension, ({len(box.ranges)},)")
    true, estimate = {}, {}
    for (target, parameter, _, _), value in zip(box.ranges, log_factors, strict=True):
        (true if target == "true" else estimate)[parameter] = math.exp(value)
    return Loop(scaled_params(nominal if plant is None else plant, true),
                scaled_params(nominal, estimate), design,
                options)


def worst_damping(loop: Loop, domain: str, digital_options: DigitalOptions | None = None) -> float:
    """The smallest damping ratio -Re(p)/|p| over the loop's poles (digital: of their
    s-plane equivalents ln(z)/T); negative means unstable.

    Scale-free, unlike the largest real part, which a slow well-damped mode (the lag's)
    dominates while the lightly damped nutation mode is what a parameter error moves.
    The paper formulation's case angle (an exogenous integrator, s = 0 or z = 1) is not
    a loop pole and is left out, as in :func:`mesg.guard.loop_stability`.

    Parameters
    ----------
    loop : Loop
    domain : {"continuous", "digital"}
    digital_options : mesg.digital.DigitalOptions, optional
        The DSP implementation (digital only; default Tustin).

    Returns
    -------
    float
        In [-1, 1]; 0 for a pole at the origin (an undamped integrator).

    Raises
    ------
    ConfigurationError
        An unknown domain.
    """
    # The paper formulation's case angle needs the labelled poles to be left out; the
    # rigid body has none, and its bare eigenvalues are what the box search can afford.
    exogenous = loop.options.formulation is Formulation.PAPER
    if domain == "continuous":
        from mesg.loop.statespace import loop_statespace

        model = loop_statespace(loop)
        if exogenous:
            from mesg.stability import classify_poles

            values = np.array([p.value for p in classify_poles(model) if not p.exogenous])
        else:
            values = np.linalg.eigvals(model.A)
    elif domain == "digital":
        from mesg.digital.model import DigitalOptions, digital_loop

        digital_options = digital_options or DigitalOptions()
        if exogenous:
            from mesg.digital.stability import digital_poles

            z = np.array([p.z for p in digital_poles(loop, digital_options)
                          if not p.exogenous])
        else:
            z = np.linalg.eigvals(digital_loop(loop, digital_options).linear().A)
        z = z[np.abs(z) > 1e-300]  # pure delays (z = 0) are infinitely damped
        values = np.log(z) * loop.plant.electronics.sample_rate_hz
    else:
        raise ConfigurationError(f"domain = {domain!r}: expected continuous or digital")
    magnitude = np.abs(values)
    # A pole at the origin (an undamped integrator) counts as damping 0: marginal; so
    # does one that only rounding moved off it (|p| below 1e-9 of the fastest pole).
    origin = magnitude <= 1e-9 * np.max(magnitude, initial=0.0)
    damping = np.where(origin, 0.0, -values.real / np.maximum(magnitude, 1e-300))
    return float(np.min(damping)) if damping.size else 1.0


@dataclass(frozen=True)
class BoxResult:
    """Worst stability over a box.

    Attributes
    ----------
    box : ParameterBox
    domain : str
    vertices : int
        Vertices evaluated.
    unstable_vertices : int
    worst_vertex : dict
        {dimension: factor} of the vertex with the smallest damping ratio.
    worst_vertex_damping : float
        Its smallest pole damping ratio (negative: unstable).
    worst_point : dict
        {dimension: factor} found by the local search from the worst vertex.
    worst_damping : float
        Its smallest damping ratio (<= worst_vertex_damping).
    nominal_damping : float
    """

    box: ParameterBox
    domain: str
    vertices: int
    unstable_vertices: int
    worst_vertex: dict[str, float]
    worst_vertex_damping: float
    worst_point: dict[str, float]
    worst_damping: float
    nominal_damping: float

    @property
    def stable(self) -> bool:
        """Every vertex and the worst point found are stable."""
        return self.unstable_vertices == 0 and self.worst_damping > 0


def _named(box: ParameterBox, log_factors: np.ndarray) -> dict[str, float]:
    return {name: float(math.exp(v)) for name, v in zip(box.names, log_factors, strict=True)}


def _vertices(box: ParameterBox, scale: float = 1.0):
    bounds = box.log_bounds(scale)
    for corner in itertools.product((0, 1), repeat=len(box.ranges)):
        yield bounds[np.arange(len(box.ranges)), list(corner)]


@one_blas_thread
def box_search(nominal: GyroParams, design: ControllerDesign, options: LoopOptions,
               box: ParameterBox = DEFAULT_BOX, domain: str = "digital",
               digital_options: DigitalOptions | None = None, local_evaluations: int = 300,
               plant: GyroParams | None = None) -> BoxResult:
    """The worst stability of a fixed design over ``box``.

    Parameters
    ----------
    nominal : GyroParams
        The set the design was made for (the box's factors apply to it).
    design : ControllerDesign
    options : LoopOptions
    box : ParameterBox
    domain : {"digital", "continuous"}
    digital_options : mesg.digital.DigitalOptions, optional
    local_evaluations : int
        Budget of the local search from the worst vertex (0: none).
    plant : GyroParams, optional
        The true plant when known to differ from ``nominal``: the ``true`` factors
        apply to it (default: to ``nominal``).

    Returns
    -------
    BoxResult
    """
    from scipy.optimize import minimize

    def damping(log_factors: np.ndarray) -> float:
        return worst_damping(box_loop(box, log_factors, nominal, design, options, plant),
                             domain, digital_options)

    worst, worst_value, count, unstable = None, math.inf, 0, 0
    for vertex in _vertices(box):
        value = damping(vertex)
        count += 1
        unstable += value <= 0
        if value < worst_value:
            worst, worst_value = vertex, value
    point, point_value = worst, worst_value
    if local_evaluations > 0 and len(box.ranges):
        bounds = box.log_bounds()
        result = minimize(lambda x: damping(np.clip(x, bounds[:, 0], bounds[:, 1])), worst,
                          method="Powell", bounds=[tuple(b) for b in bounds],
                          options={"maxfev": local_evaluations, "xtol": 1e-3, "ftol": 1e-6})
        if result.fun < point_value:
            point, point_value = np.clip(result.x, bounds[:, 0], bounds[:, 1]), float(result.fun)
    return BoxResult(box, domain, count, int(unstable), _named(box, worst), float(worst_value),
                     _named(box, point), float(point_value),
                     damping(np.zeros(len(box.ranges))))


def box_holds(nominal: GyroParams, design: ControllerDesign, options: LoopOptions,
              box: ParameterBox = DEFAULT_BOX, domain: str = "digital",
              digital_options: DigitalOptions | None = None,
              scale: float = 1.0, plant: GyroParams | None = None) -> bool:
    """True when every vertex of the box (log-ranges times ``scale``) is stable; stops at
    the first unstable one. ``plant`` as in :func:`box_search`."""
    for vertex in _vertices(box, scale):
        loop = box_loop(box, vertex, nominal, design, options, plant)
        if worst_damping(loop, domain, digital_options) <= 0:
            return False
    return True


@one_blas_thread
def largest_box(nominal: GyroParams, design: ControllerDesign, options: LoopOptions,
                box: ParameterBox = DEFAULT_BOX, domain: str = "digital",
                digital_options: DigitalOptions | None = None, max_scale: float = 1.0,
                steps: int = 6,
                plant: GyroParams | None = None) -> float:
    """The largest s in [0, max_scale] (to 1/2^steps) such that every vertex of the box
    whose log-ranges are multiplied by s is stable; 0 when the nominal loop is not.
    ``plant`` as in :func:`box_search`."""
    def holds(scale: float) -> bool:
        return box_holds(nominal, design, options, box, domain, digital_options, scale,
                         plant)

    if holds(max_scale):
        return max_scale
    low, high = 0.0, max_scale
    for _ in range(steps):
        mid = 0.5 * (low + high)
        low, high = (mid, high) if holds(mid) else (low, mid)
    return low


@dataclass(frozen=True)
class StabilityMap:
    """The smallest pole damping ratio over a grid of two box dimensions, the others at
    nominal.

    Attributes
    ----------
    names : (str, str)
    factors : (ndarray, ndarray)
        Factors along each dimension.
    damping : ndarray, shape (len(factors[1]), len(factors[0]))
        Smallest damping ratio; negative is unstable.
    domain : str
    """

    names: tuple[str, str]
    factors: tuple[np.ndarray, np.ndarray]
    damping: np.ndarray
    domain: str


def map_indices(box: ParameterBox, names: tuple[str, str]) -> tuple[int, int]:
    """The indices in ``box`` of two different map dimensions ``names``.

    Raises
    ------
    ConfigurationError
        Not two names, a name that is not a dimension of ``box``, or the same twice.
    """
    if isinstance(names, str) or len(names) != 2:
        raise ConfigurationError(f"map dimensions {names!r}: expected two of "
                                 f"{', '.join(box.names)}")
    for name in names:
        if name not in box.names:
            raise ConfigurationError(f"map dimension {name!r}: not a dimension of the box; "
                                     f"expected two of {', '.join(box.names)}")
    if names[0] == names[1]:
        raise ConfigurationError(f"map dimensions {names[0]!r} and {names[1]!r}: must differ")
    return box.names.index(names[0]), box.names.index(names[1])


@one_blas_thread
def stability_map(nominal: GyroParams, design: ControllerDesign, options: LoopOptions,
                  box: ParameterBox, names: tuple[str, str], points: int = 21,
                  domain: str = "digital", digital_options: DigitalOptions | None = None,
                  plant: GyroParams | None = None) -> StabilityMap:
    """The smallest damping ratio over ``names`` (two of ``box.names``) on a log grid
    of ``points`` (at least 2) per axis, the other dimensions at nominal; ``plant`` as
    in :func:`box_search`."""
    if points < 2:
        raise ConfigurationError(f"map points = {points!r}: expected at least 2 per axis")
    index = map_indices(box, names)
    bounds = box.log_bounds()
    axes = [np.linspace(*bounds[i], points) for i in index]
    damping = np.empty((points, points))
    for row, y in enumerate(axes[1]):
        for col, x in enumerate(axes[0]):
            point = np.zeros(len(box.ranges))
            point[index[0]], point[index[1]] = x, y
            loop = box_loop(box, point, nominal, design, options, plant)
            damping[row, col] = worst_damping(loop, domain, digital_options)
    return StabilityMap(tuple(names), (np.exp(axes[0]), np.exp(axes[1])), damping, domain)
