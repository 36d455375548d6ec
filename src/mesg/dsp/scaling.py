"""Bounds on every row of the DSP program: the basis of its fixed-point formats.

For each row target (node or state) of a :class:`~mesg.dsp.network.DspNetwork`:

* **open loop** (the default source): the DSP alone, driven by any inputs within the
  ADC range (both ADC channels and the excitation, each |u_j| <= range):
  B = sum_j ||h_j||_1 range with ``l1`` scaling — no overflow for *any* input sequence
  within the range, which the L1 norm proves — or sum_j max|H_j| range with ``linf``
  scaling (no overflow for sinusoidal inputs of that amplitude; less conservative,
  saturation guards the rest);
* **closed loop**, for a row whose open-loop norm is infinite because it integrates
  (D's integrator at z = 1, and every row downstream of it): no input-range argument
  can bound an integrator, but the loop around it does — when the feedback part of the
  closed loop is stable. A row that sees a mode on the unit circle the loop does not
  close around (the rigid-body outer decoupler without damping has one) has no bound
  at all and is refused by name. The bound is the same norm of
  the closed digital loop from the case rate and the excitation, for inputs up to the
  **largest sinusoids without DAC saturation** (:func:`largest_sinusoids`): the
  sinusoidal rate (and excitation) amplitude at which a DAC channel reaches its limit at
  the worst frequency, where the loop's gain to the DAC peaks (``rate_range`` and
  ``excite_range`` override them), **or its steady value under constant rates up to
  the measuring range, whichever is larger**. The measuring range is not the largest
  sinusoid: a constant rate loads the DAC less per deg/s than a sinusoid at the worst
  frequency, so the DAC's limit at DC is higher (about six times on Table 1), and a
  row that integrates the rate (the outer decoupler's sections) holds a steady value
  there far above its sinusoid bound. The steady value is G(1) = C (I - A)^-1 b + d of
  the closed loop from each axis's rate, times that axis's measuring range, both axes
  at once with the signs that add (:func:`steady_rate_gains`); a loop with a pole at
  z = 1 (no steady state) keeps its sinusoid bound. That bound is conditional: it
  holds while the loop is linear (an arbitrary waveform of that amplitude can clip
  the DAC, whose clamp then limits the drive) and leaves out the pick-off noise; past
  it the row saturates (never wraps) like an anti-windup clamp.

:func:`row_bounds` returns both kinds in one :class:`Scaling`, which also says for each
row which one set it. :func:`constant_rates` says whether the constant rates up to the
measuring range (the DAC's limit at DC) fit every format: each row's DC gain from the
rate times that range, against the largest value its format holds (with the formats
:func:`row_bounds` sizes, every word holds them).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from mesg.digital.model import DigitalOptions, LinearDiscrete, lure_with_dsp, next_name
from mesg.dsp.network import DspNetwork
from mesg.dsp.norms import impulse_norms, peak_gain, peak_gain_at
from mesg.errors import ConfigurationError
from mesg.loop.config import Loop


class Envelope(enum.StrEnum):
    """Which inputs the bounds hold for."""

    ADC = "adc"     # any DSP input within the ADC range (closed loop only where it must)
    LOOP = "loop"   # the closed loop up to the largest sinusoids, every row


class Norm(enum.StrEnum):
    """How a row's bound is taken from its impulse response."""

    L1 = "l1"
    LINF = "linf"


@dataclass(frozen=True)
class Scaling:
    """Row bounds and where each came from.

    Attributes
    ----------
    bounds : dict of str to float
        Per row target, real units (V for signals, the state's own units).
    closed_loop : frozenset of str
        Rows bounded by the closed loop (they integrate in the open-loop DSP, or the
        envelope is ``loop``).
    norm : Norm
    envelope : Envelope
    input_range_v : float
        The ADC range, the bound of every DSP input.
    rate_range : float
        Case-rate amplitude of the closed-loop bounds, rad/s: by default the largest
        sinusoidal rate without DAC saturation (:func:`largest_sinusoids`).
    excite_range_v : float
        Excitation amplitude of the closed-loop bounds, V (by default likewise).
    spectral_radius : float
        The closed digital loop's largest |z|, the DSP's modes outside the feedback (the
        outer decoupler's) included.
    rate_range_hz, excite_range_hz : float
        The worst frequencies of the default amplitudes, Hz; nan for an amplitude the
        caller gave.
    measuring_range_rad_s : tuple of float
        The constant rate about x and about y, alone, at which a DAC channel reaches its
        limit at DC, rad/s (nan when no row is closed-loop or the loop has no steady
        state).
    constant_rate_rows : frozenset of str
        The closed-loop rows whose bound is their steady value under constant rates at
        the measuring range (it exceeds their sinusoid bound).
    """

    bounds: Mapping[str, float]
    closed_loop: frozenset[str]
    norm: Norm
    envelope: Envelope
    input_range_v: float
    rate_range: float
    excite_range_v: float
    spectral_radius: float
    rate_range_hz: float = math.nan
    excite_range_hz: float = math.nan
    measuring_range_rad_s: tuple[float, float] = (math.nan, math.nan)
    constant_rate_rows: frozenset[str] = frozenset()


@dataclass(frozen=True)
class SinusoidLimit:
    """The largest sinusoids the closed digital loop takes without saturating its DAC.

    Attributes
    ----------
    rate_rad_s, rate_hz : float
        The case-rate amplitude (either axis) at which a DAC channel reaches its limit
        at the worst frequency, and that frequency.
    excite_v, excite_hz : float
        The same for the excitation.
    """

    rate_rad_s: float
    rate_hz: float
    excite_v: float
    excite_hz: float


@dataclass(frozen=True)
class ConstantRates:
    """Whether constant case rates up to the measuring range fit every fixed-point word
    (:func:`constant_rates`).

    Attributes
    ----------
    steady : bool
        False when the closed loop has a pole at z = 1 (a constant rate has no steady
        state: the paper formulation's case angle); the other fields are then nan/empty.
    range_rad_s : tuple of float
        The measuring range about x and about y: the constant rate, alone, at which a
        DAC channel reaches its limit at DC, rad/s.
    fraction : dict of str to float
        Per row, its steady value with both rates at their range at once (worst signs)
        over the largest value its format holds.
    saturates_at_rad_s : tuple of float
        Per axis, the constant rate, alone, at which the first word reaches the end of
        its format (inf when none does), rad/s ...
    saturating_row : tuple of str
        ... and that word ("" for none).
    """

    steady: bool
    range_rad_s: tuple[float, float]
    fraction: Mapping[str, float]
    saturates_at_rad_s: tuple[float, float]
    saturating_row: tuple[str, str]

    @property
    def covered(self) -> bool:
        """Every word holds both rates at their range at once."""
        return self.steady and max(self.fraction.values(), default=0.0) <= 1.0

    @property
    def fullest(self) -> tuple[str, float]:
        """The row nearest the end of its format, and its fraction."""
        row = max(self.fraction, key=self.fraction.get)
        return row, self.fraction[row]


def rate_input(lin: LinearDiscrete, name: str, inputs: tuple[str, ...]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(B, D) columns of one input sequence: a DSP input's own column, or a case rate
    held first-order (it enters at k and, as ``<name>_next``, at k + 1: the response to
    the sequence r is (H0 + z H1) r = C (zI - A)^-1 (B0 + A B1) + D0 + C B1 when D1 = 0)."""
    j = inputs.index(name)
    later = next_name(name)
    if later not in inputs:
        return lin.B[:, j], lin.D[:, j]
    k = inputs.index(later)
    if np.any(lin.D[:, k] != 0.0):
        raise ConfigurationError(f"{later}: a direct path from the next sample's rate to an "
                                 "output; the closed-loop bound needs it strictly proper")
    return lin.B[:, j] + lin.A @ lin.B[:, k], lin.D[:, j] + lin.C @ lin.B[:, k]


def _outer_rows(network: DspNetwork, outside: set[str]) -> set[str]:
    """Node rows that read the states outside the feedback (the rate output's)."""
    return {r.target for r in network.nodes if set(r.sources) & outside}


def closed_loop_system(loop: Loop, network: DspNetwork, injections: bool = False,
                       options: DigitalOptions | None = None):
    """The closed digital loop with ``network`` as the DSP (all its nodes and states
    recorded after Y_NAMES): a :class:`~mesg.digital.model.LureSystem`."""
    ss = network.statespace(injections)
    extra = tuple(o for o in ss.outputs if o not in network.outputs)
    return lure_with_dsp(loop, ss, extra, options)


def largest_sinusoids(loop: Loop, network: DspNetwork,
                      options: DigitalOptions | None = None) -> SinusoidLimit:
    """The case-rate and excitation amplitudes at which a sinusoid at the worst frequency
    brings a DAC channel to its limit, in the closed loop with ``network``, and those
    frequencies (:class:`SinusoidLimit`)."""
    lure = closed_loop_system(loop, network, options=options)
    lin = lure.linear()
    dac_rows = [lure.outputs.index(name) for name in network.dac]
    found = []
    for names in (("rate_x", "rate_y"), ("excite_x", "excite_y")):
        worst, angle = 0.0, math.nan
        for name in names:
            if name not in lure.inputs:
                continue
            b, d = rate_input(lin, name, lure.inputs)
            peak, where = peak_gain_at(lin.A, b[:, None], lin.C[dac_rows], d[dac_rows, None])
            k = int(np.argmax(peak))
            if peak.flat[k] > worst:
                worst, angle = float(peak.flat[k]), float(where.flat[k])
        found += [network.dac_limit / worst if worst > 0 else math.inf,
                  angle / (2 * math.pi * network.period_s)]
    return SinusoidLimit(*found)


def linear_range(loop: Loop, network: DspNetwork, options: DigitalOptions | None = None
                 ) -> tuple[float, float]:
    """(rate amplitude rad/s, excitation amplitude V) of :func:`largest_sinusoids`."""
    limit = largest_sinusoids(loop, network, options)
    return limit.rate_rad_s, limit.excite_v


def steady_rate_gains(lure, network: DspNetwork, targets: list[str]
                      ) -> tuple[np.ndarray, tuple[float, float]] | None:
    """The closed loop's steady response to constant case rates, and the measuring range.

    Parameters
    ----------
    lure : LureSystem
        The closed digital loop with ``network`` (:func:`closed_loop_system`).
    network : DspNetwork
    targets : list of str
        Row targets (nodes or states).

    Returns
    -------
    (gain, range_rad_s) or None
        ``gain[i, a]``: |G(1)| = |C (I - A)^-1 b + d| from a constant rate about axis a
        (x, y; held first-order, so the rate sequence is constant too) to ``targets[i]``,
        per rad/s; ``range_rad_s``: per axis, the rate, alone, at which the first DAC
        channel reaches the DAC limit at DC. None when the closed loop has a pole at
        z = 1 (a constant rate has no steady state).
    """
    lin = lure.linear()
    n = lin.A.shape[0]
    if np.min(np.abs(np.linalg.eigvals(lin.A) - 1.0)) < 1e-9:
        return None
    out_names = set(network.statespace().outputs)
    rows = [lure.outputs.index(t if t in out_names else f"state:{t}") for t in targets]
    dac_rows = [lure.outputs.index(name) for name in network.dac]
    gains, ranges = [], []
    for name in ("rate_x", "rate_y"):
        b, d = rate_input(lin, name, lure.inputs)
        steady = np.linalg.solve(np.eye(n) - lin.A, b)
        dac = np.abs(lin.C[dac_rows] @ steady + d[dac_rows])
        ranges.append(network.dac_limit / float(np.max(dac)))
        gains.append(np.abs(lin.C[rows] @ steady + d[rows]))
    return np.column_stack(gains), (ranges[0], ranges[1])


def constant_rates(loop: Loop, network: DspNetwork, full_scale: Mapping[str, float],
                   options: DigitalOptions | None = None) -> ConstantRates:
    """Whether constant rates up to the measuring range fit the fixed-point formats.

    The steady closed loop under a constant case rate (held first-order, so the rate
    sequence is constant too) is G(1) = C (I - A)^-1 b + d. The measuring range about
    each axis is the rate at which the first DAC channel reaches the DAC limit there;
    each row's steady value with both rates at their range at once (worst signs) is
    compared with ``full_scale``, the largest value its format holds.

    Parameters
    ----------
    loop : Loop
    network : DspNetwork
    full_scale : mapping of str to float
        Per row target (node or state), the largest value of its format (e.g.
        (2^(W-1) - 1) 2^e).
    options : DigitalOptions, optional

    Returns
    -------
    ConstantRates
    """
    lure = closed_loop_system(loop, network, options=options)
    targets = list(full_scale)
    steady = steady_rate_gains(lure, network, targets)
    if steady is None:
        return ConstantRates(False, (math.nan, math.nan), {}, (math.nan, math.nan), ("", ""))
    gain, ranges = steady
    scale = np.array([full_scale[t] for t in targets])
    fraction = (gain @ np.array(ranges)) / scale
    saturates, which = [], []
    for axis in range(2):
        with np.errstate(divide="ignore"):
            at = np.where(gain[:, axis] > 0, scale / gain[:, axis], math.inf)
        k = int(np.argmin(at))
        saturates.append(float(at[k]))
        which.append(targets[k] if math.isfinite(at[k]) else "")
    return ConstantRates(True, ranges,
                         dict(zip(targets, (float(f) for f in fraction), strict=True)),
                         (saturates[0], saturates[1]), (which[0], which[1]))


def row_bounds(loop: Loop, network: DspNetwork, norm: Norm | str = Norm.L1,
               envelope: Envelope | str = Envelope.ADC,
               input_range_v: float = 10.0, rate_range: float | None = None,
               excite_range_v: float | None = None,
               options: DigitalOptions | None = None) -> Scaling:
    """The bound of every row of ``network`` (see the module docstring).

    Parameters
    ----------
    loop : Loop
    network : DspNetwork
    norm : Norm or str
        ``l1`` (any input within range) or ``linf`` (sinusoids within range).
    envelope : Envelope or str
        ``adc``: open-loop bounds from the ADC range, closed-loop ones only for rows that
        integrate; ``loop``: every row from the closed loop up to the largest sinusoids
        (tighter: the ADC range is far larger than the position a working loop leaves;
        a row that exceeds it saturates). Either way a closed-loop row's bound is at
        least its steady value under constant rates at the measuring range.
    input_range_v : float
        The ADC range, V (the DSP inputs' bound).
    rate_range, excite_range_v : float, optional
        The closed-loop envelope; default the largest sinusoids without DAC saturation
        (:func:`largest_sinusoids`).
    options : DigitalOptions, optional

    Returns
    -------
    Scaling

    Raises
    ------
    ConfigurationError
        A row that integrates while the closed digital loop is unstable (no bound
        exists), or a bad argument.
    """
    try:
        norm = Norm(norm)
    except ValueError:
        raise ConfigurationError(f"scaling {norm!r}: expected one of "
                                 f"{', '.join(n.value for n in Norm)}") from None
    try:
        envelope = Envelope(envelope)
    except ValueError:
        raise ConfigurationError(f"envelope {envelope!r}: expected one of "
                                 f"{', '.join(e.value for e in Envelope)}") from None
    if not (math.isfinite(input_range_v) and input_range_v > 0):
        raise ConfigurationError(f"input range {input_range_v!r} V: expected a finite value > 0")
    ss = network.statespace()
    targets = [r.target for r in network.rows]
    out_index = {name: i for i, name in enumerate(ss.outputs)}
    rows = [out_index[t] if t in out_index else out_index[f"state:{t}"] for t in targets]
    C, D = ss.C[rows], ss.D[rows]
    norms = impulse_norms(ss.A, ss.B, C, D)
    gains = norms.l1 if norm is Norm.L1 else peak_gain(ss.A, ss.B, C, D)
    open_bound = np.where(norms.converged.all(axis=1),
                          gains.sum(axis=1) * input_range_v, np.inf)
    bounds = dict(zip(targets, (float(b) for b in open_bound), strict=True))
    integrating = [t for t, b in bounds.items()
                   if envelope is Envelope.LOOP or not math.isfinite(b)]
    lure = closed_loop_system(loop, network, options=options)
    lin = lure.linear()
    radius = float(np.max(np.abs(np.linalg.eigvals(lin.A))))
    outside = set(network.states) - set(network.feedback_states())
    keep = [i for i, name in enumerate(lure.states) if name not in outside]
    feedback_radius = float(np.max(np.abs(np.linalg.eigvals(lin.A[np.ix_(keep, keep)]))))
    rate_hz = excite_hz = math.nan
    if rate_range is None or excite_range_v is None:
        limit = largest_sinusoids(loop, network, options)
        if rate_range is None:
            rate_range, rate_hz = limit.rate_rad_s, limit.rate_hz
        if excite_range_v is None:
            excite_range_v, excite_hz = limit.excite_v, limit.excite_hz
    for name, value in (("rate range", rate_range), ("excitation range", excite_range_v)):
        if not (math.isfinite(value) and value >= 0):
            raise ConfigurationError(f"{name} {value!r}: expected a finite value >= 0")
    if integrating:
        if feedback_radius >= 1.0:
            raise ConfigurationError(
                f"rows {', '.join(integrating[:3])} integrate, and the closed digital loop "
                f"is unstable (largest |z| = {feedback_radius:.6f}), so no bound exists for "
                "them; a fixed-point format needs a stable loop")
        y_rows = [lure.outputs.index(t if t in out_index else f"state:{t}")
                  for t in integrating]
        cols, feeds = [], []
        for name, amplitude in (("rate_x", rate_range), ("rate_y", rate_range),
                                ("excite_x", excite_range_v), ("excite_y", excite_range_v)):
            if name in lure.inputs:
                cols.append(rate_input(lin, name, lure.inputs))
                feeds.append(amplitude)
        Bc = np.column_stack([b for b, _ in cols])
        Dc = np.column_stack([d for _, d in cols])[y_rows]
        closed = impulse_norms(lin.A, Bc, lin.C[y_rows], Dc)
        gains = closed.l1 if norm is Norm.L1 else peak_gain(lin.A, Bc, lin.C[y_rows], Dc)
        feeds = np.asarray(feeds)
        totals = np.where(np.isinf(gains) & (feeds > 0), np.inf,
                          np.where(feeds > 0, gains, 0.0)) @ np.where(feeds > 0, feeds, 0.0)
        for target, total in zip(integrating, totals, strict=True):
            if not math.isfinite(total):
                hint = (" (the outer decoupler's poles: give it damping, --outer-damping)"
                        if target in outside or target in _outer_rows(network, outside)
                        else "")
                raise ConfigurationError(
                    f"row {target!r}: its response to the case rate in the closed loop "
                    "does not decay within the norms' horizon: it sees a mode on or too "
                    f"near the unit circle{hint}, so it has no bound and no fixed-point "
                    "format exists")
            bounds[target] = float(total)
    measuring = (math.nan, math.nan)
    by_constant_rates: set[str] = set()
    steady = steady_rate_gains(lure, network, integrating) if integrating else None
    if steady is not None:
        gain, measuring = steady
        for target, value in zip(integrating, gain @ np.array(measuring), strict=True):
            if value > bounds[target]:
                bounds[target] = float(value)
                by_constant_rates.add(target)
    return Scaling(bounds, frozenset(integrating), norm, envelope, input_range_v, float(rate_range),
                   float(excite_range_v), radius, rate_hz, excite_hz, measuring,
                   frozenset(by_constant_rates))

