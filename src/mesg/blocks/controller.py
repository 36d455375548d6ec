"""The loop controller Gc(s): a lag-lead, designed from specifications.

The seed says only "a lag-lead compensator" run at 20 kHz. mesg designs one by a fixed
procedure from the specifications in :class:`~mesg.params.ControllerSpec`, on the
*nominal* parameters (what the designer believes), as follows.

1. The design plant is the decoupled axis: with proper stiffness compensation and the
   inner decoupler D(s), each axis of the loop is the return ratio
   g(s) = Kv Ka Ks Gc(s) / (Je s^2 + C s). (Anisotropic sets use the geometric mean of
   the two axes.)
2. Gc(s) = K (s + w_lz)/(s + w_lz/beta) * (1 + s/w_z)/(1 + s/w_p): a lag with zero
   ``lag_zero_hz`` and DC boost beta = ``lag_ratio``, and a lead of ratio
   alpha = ``lead_ratio`` = w_p/w_z centred (w_z = w_c/sqrt(alpha),
   w_p = w_c sqrt(alpha)) on the crossover w_c, where it gives its largest phase.
3. The mid-band gain K is fixed by the stiffness specification: the suspension
   stiffness S_k(w) = |Ks Ka Kv Gc(jw) - (1 - k) Kn| must rise by
   ``stiffness_increase_pct`` from no (k = 0) to proper (k = 1) compensation at
   ``stiffness_ref_hz`` (seed Fig. 11: 30.3 %, which needs a loop stiffness near
   4.3 Kn).
4. Steps 2 and 3 are solved together: w_c is the root of |g(j w_c)| = 1 with K
   re-solved at each trial w_c (Brent's method, nested). With a phase phi of Gc at
   the reference the increase peaks at 1/|sin phi| - 1 (at |loop stiffness| =
   Kn / cos phi); K is the root above that peak. When the specification cannot be met
   for some trial w_c (the lead near the reference adds phase there), the crossover is
   the highest root among the trial crossovers where it can be met; when there is none,
   a DesignError names the most the lag-lead's shape reaches.
5. The result is checked against ``min_phase_margin_deg`` with the sampled loop's
   delay approximated as a pure delay of half a sample (zero-order hold) plus
   ``compute_delay_samples``; a shortfall is a warning, not an error, so that a user
   can still inspect the design. :mod:`mesg.digital` (issue 4) gives the exact figure.

The defaults (lead ratio 10, lag zero 2 Hz with boost 10, computation delay 0.25
sample) give on Table 1 a crossover near 1.27 kHz and about 37 deg of phase margin
with the delay; the seed group's earlier report of at least 15 deg of sampling lag at
crossover is matched by the 0.75 sample of total delay (17 deg at 1.27 kHz).
"""

from __future__ import annotations

import cmath
import math
import warnings
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.optimize import brentq, minimize_scalar

from mesg.blocks.pickoff import antialias_response
from mesg.errors import DesignError, MesgWarning
from mesg.lti import SisoMargins, StateSpaceBlock, Zpk, siso_margins
from mesg.params.model import GyroParams


@njit(cache=True)
def zpk_value(s: complex, gain: float, zeros: np.ndarray, poles: np.ndarray) -> complex:
    """gain * prod(s - zeros) / prod(s - poles)."""
    value = gain + 0j
    for z in zeros:
        value *= s - z
    for p in poles:
        value /= s - p
    return value


@dataclass(frozen=True)
class Controller(Zpk):
    """A SISO controller in zero-pole-gain form (rad/s), applied identically on both
    axes; :class:`~mesg.lti.Zpk` gives its value, polynomials and construction."""

    def statespace(self) -> StateSpaceBlock:
        """Both axes' controllers: inputs err_x/y, outputs u_x/u_y.

        Real first-order sections in cascade, (s - z)/(s - p) = 1 + (p - z)/(s - p),
        which keeps the realisation well scaled; complex roots (explicit Gc only) use
        a companion form of the normalised polynomials.
        """
        real = np.all(np.abs(self.zeros.imag) == 0) and np.all(np.abs(self.poles.imag) == 0)
        if real:
            A, B, C, D = _cascade(self.gain, self.zeros.real, self.poles.real)
        else:
            from scipy.signal import tf2ss
            A, B, C, D = tf2ss(self.num, self.den)
        n = A.shape[0]
        zero = np.zeros((n, n))
        zb = np.zeros((n, 1))
        return StateSpaceBlock(
            np.block([[A, zero], [zero, A]]), np.block([[B, zb], [zb, B]]),
            np.block([[C, zb.T], [zb.T, C]]), np.diag([D.item(), D.item()]),
            ("err_x", "err_y"), ("u_x", "u_y"),
            tuple(f"controller.{axis}{i}" for axis in "xy" for i in range(n)))


def _cascade(gain: float, zeros: np.ndarray, poles: np.ndarray):
    """Realise gain * prod(s - z)/prod(s - p) (real roots) as a cascade."""
    n = poles.size
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    # Pair each pole with a zero (or with none when the zeros run out): section
    # y = (s - z)/(s - p) x, or y = 1/(s - p) x.
    padded = list(zeros) + [None] * (n - zeros.size)
    if zeros.size > n:
        raise DesignError(f"controller is improper: {zeros.size} zeros, {n} poles")
    # Signal into stage i is  feed_C x + feed_D * input.
    feed_C, feed_D = np.zeros((1, n)), np.array([[1.0]])
    for i, (p, z) in enumerate(zip(poles, padded, strict=True)):
        A[i] += feed_C[0]
        A[i, i] += p
        B[i] = feed_D[0]
        if z is None:
            out_C, out_D = np.zeros((1, n)), np.zeros((1, 1))
            out_C[0, i] = 1.0
        else:
            out_C = feed_C.copy()
            out_C[0, i] += p - z
            out_D = feed_D.copy()
        feed_C, feed_D = out_C, out_D
    C, D = gain * feed_C, gain * feed_D
    return A, B, C, D


def design_plant(params: GyroParams) -> tuple[float, float, float, float]:
    """(Kv Ka Ks, Je, C, Kn) of the decoupled axis the design uses (geometric mean of
    the two axes for an anisotropic set)."""
    e, r = params.electronics, params.rotor

    def mean(pair):
        return math.sqrt(pair[0] * pair[1]) if pair[0] > 0 and pair[1] > 0 else 0.5 * sum(pair)

    gain = mean(tuple(kv * ka * ks for kv, ka, ks in zip(e.Kv, e.Ka, e.Ks, strict=True)))
    return gain, mean(r.Je), mean(r.C), mean(e.Kn)


def decoupled_axis_loop(s: np.ndarray, controller: Controller, params: GyroParams,
                        delay_s: float = 0.0) -> np.ndarray:
    """g(s) = Kv Ka Ks Gc(s) H(s) / (Je s^2 + C s) e^(-s delay), the return ratio of one
    axis with proper stiffness compensation and the inner decoupler; H is the pick-off's
    anti-alias filter when the set has one (:mod:`mesg.blocks.pickoff`), else 1."""
    k_loop, je, c, _ = design_plant(params)
    s = np.asarray(s, dtype=complex)
    return (k_loop * controller(s) / ((je * s + c) * s) * np.exp(-s * delay_s)
            * antialias_response(s, params.electronics.antialias_hz))


def suspension_stiffness(loop_stiffness: np.ndarray, kn: float, k: float) -> np.ndarray:
    """The suspension stiffness S_k = |Ks Ka Kv Gc - (1 - k) Kn| (seed Fig. 11), N m/rad,
    from the loop's own stiffness Ks Ka Kv Gc(jw) (complex, N m/rad) and the torquer's
    negative spring Kn with compensation ratio k."""
    return np.abs(np.asarray(loop_stiffness) - (1.0 - k) * kn)


def stiffness_increase_pct(controller: Controller, params: GyroParams, f_hz: float) -> float:
    """100 (S_1/S_0 - 1) at ``f_hz``: the stiffness gained by proper compensation."""
    k_loop, _, _, kn = design_plant(params)
    value = k_loop * complex(controller(np.array([2j * np.pi * f_hz]))[0])
    return 100.0 * (float(suspension_stiffness(value, kn, 1.0))
                    / float(suspension_stiffness(value, kn, 0.0)) - 1.0)


@dataclass(frozen=True)
class ControllerDesign:
    """A controller and what it achieves on the nominal decoupled axis.

    Attributes
    ----------
    controller : Controller
    designed : bool
        False for an explicit Gc from the parameter file.
    crossover_hz : float
        Gain crossover of the decoupled-axis loop (continuous), Hz.
    margins : SisoMargins
        Continuous decoupled-axis loop.
    margins_with_delay : SisoMargins
        The same with the sampled loop's delay (hold + computation) as a pure delay.
    delay_s : float
        That delay.
    stiffness_increase_pct : float
        Achieved at ``reference_hz``.
    reference_hz : float
    stiffness_ratio : float
        |Kv Ka Ks Gc| / Kn at ``reference_hz``: loop stiffness in units of Kn.
    lead_center_hz, lead_ratio, lag_zero_hz, lag_ratio : float
        The lag-lead's shape (nan for an explicit Gc).
    meets_specs : bool
        Phase margin with delay >= the specification.
    """

    controller: Controller
    designed: bool
    crossover_hz: float
    margins: SisoMargins
    margins_with_delay: SisoMargins
    delay_s: float
    stiffness_increase_pct: float
    reference_hz: float
    stiffness_ratio: float
    lead_center_hz: float
    lead_ratio: float
    lag_zero_hz: float
    lag_ratio: float
    min_phase_margin_deg: float

    @property
    def meets_specs(self) -> bool:
        """True when the phase margin with the sampling delay meets the spec."""
        return self.margins_with_delay.phase_margin_deg >= self.min_phase_margin_deg


def _lag_lead(k_mid: float, wc: float, alpha: float, w_lz: float, beta: float) -> Controller:
    wz, wp = wc / math.sqrt(alpha), wc * math.sqrt(alpha)
    # K (s + w_lz)/(s + w_lz/beta) (1 + s/wz)/(1 + s/wp) = K wp/wz (s+w_lz)(s+wz)/(...)
    return Controller(k_mid * wp / wz, np.array([-w_lz, -wz], dtype=complex),
                      np.array([-w_lz / beta, -wp], dtype=complex))


class _Unreachable(DesignError):
    """The stiffness specification cannot be met with the lead at one trial crossover."""

    def __init__(self, best_pct: float):
        super().__init__(f"at most {best_pct:.3g} %")
        self.best_pct = best_pct


def _largest_increase_pct(shape: complex) -> float:
    """The largest stiffness increase, %, of a loop stiffness of phase arg(shape) at the
    reference over every gain: max |kS| / |kS - Kn| - 1 = 1/|sin phi| - 1 when
    cos phi > 0 (at k|S| = Kn / cos phi); 0 (reached at infinite gain) otherwise."""
    phi = cmath.phase(shape)
    if math.cos(phi) <= 0:
        return 0.0
    sine = abs(math.sin(phi))
    return math.inf if sine == 0 else 100.0 * (1.0 / sine - 1.0)


def _reachable_crossover(crossover_error, designable_pct, lo: float, hi: float, pct: str,
                         shape_text: str, no_crossover: str) -> float:
    """The highest crossover (rad/s) between exp(lo) and exp(hi) among the trial
    crossovers where the stiffness specification can be met. DesignError when there is
    none, naming the largest increase any crossover in the band reaches."""
    grid = np.linspace(lo, hi, 241)
    errors: list[float | None] = []
    for log_wc in grid:
        try:
            errors.append(crossover_error(log_wc))
        except _Unreachable:
            errors.append(None)
    for i in range(grid.size - 1, 0, -1):
        a, b = errors[i - 1], errors[i]
        if a is not None and b is not None and np.sign(a) != np.sign(b):
            try:
                return math.exp(brentq(crossover_error, grid[i - 1], grid[i], xtol=1e-14))
            except _Unreachable:
                continue
    reached = [designable_pct(x) for x in grid]
    i = int(np.argmax(reached))
    if not reached[i] > 0:
        raise DesignError(no_crossover)
    best = minimize_scalar(lambda x: -designable_pct(x), method="bounded",
                           bounds=(grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]),
                           options={"xatol": 1e-9})
    most, log_wc = max((reached[i], grid[i]), (-best.fun, best.x))
    digits = 2 - math.floor(math.log10(most))
    most = math.ceil(most * 10**digits) / 10**digits  # rounded up: an upper bound
    f_hz = math.exp(log_wc) / (2 * math.pi)
    raise DesignError(f"{pct}: the lag-lead cannot reach it; at most {most:.3g} % with "
                      f"{shape_text} Hz (with the crossover at {f_hz:.4g} Hz; the loop's "
                      "phase phi at the reference limits the increase to 1/|sin phi| - 1)")


def design_controller(params: GyroParams) -> ControllerDesign:
    """Design Gc(s) from ``params.controller`` on the nominal set ``params``.

    Parameters
    ----------
    params : GyroParams
        The nominal parameter set; an explicit ``num``/``den`` in its controller
        section is used as is and only evaluated.

    Returns
    -------
    ControllerDesign

    Raises
    ------
    DesignError
        The stiffness specification cannot be met by any gain (the message gives the
        most this lag-lead reaches), no crossover exists between 1 Hz and the Nyquist
        frequency, or the loop gain leaves the float range.

    Warns
    -----
    MesgWarning
        The phase margin with the sampling delay is below the specification.
    """
    spec = params.controller
    k_loop, je, c, kn = design_plant(params)
    fs = params.electronics.sample_rate_hz
    delay = params.electronics.loop_delay_s
    w_ref = 2 * math.pi * spec.stiffness_ref_hz
    if spec.explicit:
        controller = Controller.from_polynomials(spec.num, spec.den)
        return _summarise(controller, params, False, math.nan, delay)

    if kn <= 0.0:
        raise DesignError("[electronics] Kn = 0: with no negative stiffness the "
                          "[controller] stiffness_increase_pct specification has no meaning; "
                          "give an explicit Gc as [controller] num and den")
    target = spec.stiffness_increase_pct / 100.0
    w_lz, beta, alpha = 2 * math.pi * spec.lag_zero_hz, spec.lag_ratio, spec.lead_ratio
    pct = f"[controller] stiffness_increase_pct = {spec.stiffness_increase_pct:g}"
    shape_text = (f"lead_ratio = {alpha:g}, lag_zero_hz = {spec.lag_zero_hz:g}, "
                  f"lag_ratio = {beta:g} at stiffness_ref_hz = {spec.stiffness_ref_hz:g}")

    def loop_shape(wc: float) -> complex:
        """Kv Ka Ks Gc(j w_ref) per unit mid-band gain, lead centred on ``wc``."""
        shape = k_loop * complex(_lag_lead(1.0, wc, alpha, w_lz, beta)(
            np.array([1j * w_ref]))[0])
        if not (cmath.isfinite(shape) and shape != 0):
            raise DesignError(f"{pct}: the loop stiffness Kv Ka Ks Gc at {shape_text} Hz is "
                              f"{shape!r} per unit gain (out of the float range)")
        return shape

    def gain_for(wc: float) -> float:
        """The mid-band gain meeting the stiffness specification with the lead centred on
        ``wc``."""
        shape = loop_shape(wc)

        def excess(log_k: float) -> float:
            value = math.exp(log_k) * shape
            return abs(value) / abs(value - kn) - 1.0 - target

        # The increase falls from +inf (loop stiffness = Kn) to 0 (infinite gain) when Gc
        # is real at the reference; with a phase phi there it peaks at 1/|sin phi| - 1
        # (at |loop stiffness| = Kn / cos phi), and the design takes the root above it.
        low = math.log(kn / abs(shape)) + 1e-12
        high = low + 60.0
        if excess(high) > 0:
            raise DesignError(f"{pct}: too small to reach; it needs a loop stiffness above "
                              f"e^60 Kn at {shape_text} Hz")
        start = low + 1e-9
        if excess(start) <= 0:
            best = _largest_increase_pct(shape)
            if best <= spec.stiffness_increase_pct:
                raise _Unreachable(best)
            start = math.log(kn / (abs(shape) * math.cos(cmath.phase(shape))))
            if excess(start) <= 0:
                raise _Unreachable(best)
        return math.exp(brentq(excess, start, high, xtol=1e-15))

    def designable_pct(log_wc: float) -> float:
        """The increase of the design whose crossover is exp(log_wc) (the gain that puts
        |g| = 1 there), or -inf when that gain lies below the peak of the increase."""
        wc = math.exp(log_wc)
        shape = loop_shape(wc)
        unit = abs(decoupled_axis_loop(np.array([1j * wc]), _lag_lead(1.0, wc, alpha, w_lz,
                                                                       beta), params)[0])
        value = shape / unit
        cos = math.cos(cmath.phase(shape))
        if cos > 0 and abs(value) < kn / cos:
            return -math.inf
        return 100.0 * (abs(value) / abs(value - kn) - 1.0)

    def crossover_error(log_wc: float) -> float:
        wc = math.exp(log_wc)
        controller = _lag_lead(gain_for(wc), wc, alpha, w_lz, beta)
        value = abs(decoupled_axis_loop(np.array([1j * wc]), controller, params)[0])
        if not (math.isfinite(value) and value > 0):
            raise DesignError(f"{pct}: the decoupled axis's loop gain at a trial crossover of "
                              f"{wc / (2 * math.pi):g} Hz is {value!r} (out of the float range)")
        return math.log(value)

    lo, hi = math.log(2 * math.pi * 1.0), math.log(2 * math.pi * fs / 2)
    if hi <= lo:
        raise DesignError(f"[electronics] sample_rate_hz = {fs:g}: the design searches the "
                          "crossover from 1 Hz to the Nyquist frequency; a designed lag-lead "
                          "needs sample_rate_hz > 2 Hz (or give an explicit Gc as "
                          "[controller] num and den)")
    no_crossover = (f"[controller]: no crossover of the decoupled axis between 1 Hz and the "
                    f"Nyquist frequency {fs / 2:g} Hz for stiffness_increase_pct = "
                    f"{spec.stiffness_increase_pct:g}, lead_ratio = {alpha:g}")
    try:
        if np.sign(crossover_error(lo)) == np.sign(crossover_error(hi)):
            raise DesignError(no_crossover)
        wc = math.exp(brentq(crossover_error, lo, hi, xtol=1e-14))
    except _Unreachable:
        # The stiffness specification cannot be met for some trial crossovers (the lead
        # near the reference adds too much phase there): search where it can.
        wc = _reachable_crossover(crossover_error, designable_pct, lo, hi, pct, shape_text,
                                  no_crossover)
    controller = _lag_lead(gain_for(wc), wc, alpha, w_lz, beta)
    design = _summarise(controller, params, True, wc / (2 * math.pi), delay)
    if not design.meets_specs:
        warnings.warn(
            f"[controller]: phase margin with the sampling delay is "
            f"{design.margins_with_delay.phase_margin_deg:.1f} deg, below "
            f"min_phase_margin_deg = {spec.min_phase_margin_deg:g}", MesgWarning, stacklevel=2)
    return design


def _summarise(controller: Controller, params: GyroParams, designed: bool, lead_hz: float,
               delay: float) -> ControllerDesign:
    spec = params.controller
    fs = params.electronics.sample_rate_hz
    k_loop, _, _, kn = design_plant(params)
    band = (1e-2, 50.0 * fs)
    margins = siso_margins(lambda s: decoupled_axis_loop(s, controller, params), *band)
    # A pure delay stands for the sampling only below the Nyquist frequency.
    delayed = siso_margins(lambda s: decoupled_axis_loop(s, controller, params, delay),
                           band[0], fs / 2)
    crossover = max((c.frequency_hz for c in margins.gain_crossings), default=math.nan)
    ref = spec.stiffness_ref_hz
    gc_ref = abs(complex(controller(np.array([2j * math.pi * ref]))[0]))
    return ControllerDesign(
        controller=controller, designed=designed, crossover_hz=crossover, margins=margins,
        margins_with_delay=delayed, delay_s=delay,
        stiffness_increase_pct=stiffness_increase_pct(controller, params, ref),
        reference_hz=ref, stiffness_ratio=k_loop * gc_ref / kn if kn > 0 else math.inf,
        lead_center_hz=lead_hz,
        lead_ratio=spec.lead_ratio if designed else math.nan,
        lag_zero_hz=spec.lag_zero_hz if designed else math.nan,
        lag_ratio=spec.lag_ratio if designed else math.nan,
        min_phase_margin_deg=spec.min_phase_margin_deg)
