"""Statistics of bench results: a sweep against its model, the verdicts of a vibration
table, a measured response against the model.

These are the numbers the command line prints (``mesg sweep``, ``mesg vibration-table``,
``mesg compare``); they live here so that a script gets the same numbers as the command
line, as frozen dataclasses, without parsing its output.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mesg.errors import ConfigurationError, MeasuredDataError
from mesg.response import frf_errors

if TYPE_CHECKING:
    from mesg.bench.analyzer import SweepResult
    from mesg.bench.procedures import TurntableResult, VibrationTableResult
    from mesg.digital.model import DigitalOptions
    from mesg.response import FrequencyResponse

__all__ = ["CAUSES", "LOW_SNR_RATIO", "ErrorStatistics", "PathError", "SaturationCauses",
           "StiffnessEstimate", "SweepSummary", "TURNTABLE_AXES", "Verdict", "VibrationVerdict",
           "comparison_window", "error_statistics", "low_snr", "saturation_causes",
           "stiffness_estimate", "summarize_sweep", "axis_turntable", "vibration_verdicts"]


# --------------------------------------------------------------------------------------
# Turntable about either axis
# --------------------------------------------------------------------------------------

#: The rate input of each turntable axis and the torquer drive that rebalances it: a
#: rate about x precesses the rotor about y, so the y torquer (drive_y) holds it, and
#: the other way round.
TURNTABLE_AXES = {"x": ("rate_x", "drive_y"), "y": ("rate_y", "drive_x")}


def axis_turntable(loop, rates_dps: np.ndarray, *, axis: str = "x",
                   options: DigitalOptions | None = None, rise_s: float = 0.5,
                   hold_s: float = 0.3, rng: np.random.Generator | None = None
                   ) -> TurntableResult:
    """:func:`mesg.bench.procedures.turntable` about either axis: constant rates about
    ``axis``, each reached smoothly over ``rise_s`` and held ``hold_s``; the steady
    output is the mean over the last half of the hold of the drive that rebalances it
    (:data:`TURNTABLE_AXES`: drive_y for x, drive_x for y).

    Axis x is :func:`~mesg.bench.procedures.turntable` itself. The scale factor of axis
    ``a`` is +-H / Kv of the other axis's torquer (rate about x: H / Kv_y; about y:
    -H / Kv_x), and its range the largest rate that torquer holds within the DAC.

    Raises
    ------
    ConfigurationError
        ``axis`` is not x or y, or the rates are refused as by the procedure.
    """
    from mesg.bench.procedures import TurntableResult, scale_factor_fit, turntable
    from mesg.digital.analyses import measuring_range_dps
    from mesg.digital.inputs import SmoothStep
    from mesg.digital.model import DigitalOptions as Options
    from mesg.digital.simulate import simulate_runs
    from mesg.finite import require_finite
    from mesg.guard import loop_stability

    if axis not in TURNTABLE_AXES:
        raise ConfigurationError(f"turntable: axis = {axis!r}: expected 'x' or 'y'")
    # the procedure checks the rates and the loop (the same for either axis)
    if axis == "x":
        return turntable(loop, rates_dps, options=options, rise_s=rise_s, hold_s=hold_s,
                         rng=rng)
    rate_input, drive = TURNTABLE_AXES[axis]
    from mesg.bench.procedures import check_turntable

    rates, rise_s, hold_s = check_turntable(loop, rates_dps, options, rise_s, hold_s)
    status = loop_stability(loop, options or Options())
    outputs, saturated, contact = [], [], []
    stimuli = [{rate_input: SmoothStep(math.radians(rate), rise_s)} for rate in rates]
    for first in range(0, len(stimuli), 64):  # memory bounded whatever the list
        for run in simulate_runs(loop, rise_s + hold_s, stimuli[first:first + 64],
                                 options=options, rng=rng):
            tail = run.time_s >= rise_s + hold_s / 2
            outputs.append(float(np.mean(run.signals[drive][tail])))
            saturated.append(run.any_saturated or run.lost_at_s is not None)
            contact.append(run.contact)
    outputs = np.array(outputs)
    ok = ~np.array(saturated) & ~np.array(contact)
    if ok.sum() < 3 or np.unique(rates[ok]).size < 2:
        raise ConfigurationError(f"turntable about {axis}: fewer than 3 rates (2 different) "
                                 "without DAC saturation or rotor contact")
    require_finite(f"turntable: the steady {drive}", outputs[ok], where=rates[ok],
                   unit="deg/s")
    slope, nonlinearity, asymmetry = scale_factor_fit(rates[ok], outputs[ok])
    return TurntableResult(rates, outputs, 1e3 * slope, nonlinearity, asymmetry,
                           measuring_range_dps(loop, options, rise_s, hold_s, rng=rng, axis=axis,
                                               what=f"turntable about {axis}"),
                           np.array(saturated), contact=np.array(contact), stability=status)


# --------------------------------------------------------------------------------------
# Sweep against the model
# --------------------------------------------------------------------------------------

#: A measured point is left out of a sweep's error statistics when the half-width of
#: its 95 % uncertainty is at least this fraction of its magnitude (an SNR under 2,
#: 6 dB): its magnitude is then known to no better than -6/+3.5 dB and its phase to no
#: better than +-30 deg, and a large "error" says nothing about the model.
LOW_SNR_RATIO = 0.5


def low_snr(values: np.ndarray, uncertainty: np.ndarray,
            ratio: float = LOW_SNR_RATIO) -> np.ndarray:
    """Where a measurement's uncertainty is comparable to its value:
    ``uncertainty >= ratio |values|`` (NaN values, the points after a lost rotor, are
    not flagged: they were not measured)."""
    values = np.asarray(values)
    u = np.asarray(uncertainty, dtype=float)
    with np.errstate(invalid="ignore"):
        return np.isfinite(values) & ~(u < ratio * np.abs(values))


@dataclass(frozen=True)
class PathError:
    """The largest error of one measured path against the model, over the points that
    measure the linear loop: not after a lost rotor, not with the DAC saturated or the
    rotor touching, and not where the uncertainty is comparable to the value
    (:func:`low_snr`).

    Attributes
    ----------
    source, output : str
        The path (the sweep's source signal and one measured output).
    max_abs_db, max_abs_deg : float or None
        Largest magnitude (dB) and phase (degrees) error over the compared points; None
        when there is none.
    compared : int
        The points compared.
    low_snr_points, saturated_points, contact_points : int
        The measured points left out, by reason (a point with several reasons counts
        under the first).
    worst_ratio : float or None
        The largest uncertainty / |value| of the low-SNR points (how far the SNR falls
        short: the level must rise by ``worst_ratio / LOW_SNR_RATIO`` to compare them
        all), None without any.
    all_max_abs_db, all_max_abs_deg : float or None
        The same maxima over every measured point, left-out ones included.
    """

    source: str
    output: str
    max_abs_db: float | None
    max_abs_deg: float | None
    compared: int = 0
    low_snr_points: int = 0
    saturated_points: int = 0
    contact_points: int = 0
    worst_ratio: float | None = None
    all_max_abs_db: float | None = None
    all_max_abs_deg: float | None = None

    @property
    def left_out(self) -> int:
        """Measured points not compared."""
        return self.low_snr_points + self.saturated_points + self.contact_points

    def to_dict(self) -> dict:
        """JSON-ready form (``summary.json``'s ``error_vs_digital_model`` entries)."""
        return {"max_abs_db": self.max_abs_db, "max_abs_deg": self.max_abs_deg,
                "compared_points": self.compared,
                "left_out": {"low_snr": self.low_snr_points,
                             "saturated": self.saturated_points,
                             "contact": self.contact_points},
                "low_snr_rule": f"95 % uncertainty >= {LOW_SNR_RATIO:g} |value|",
                "max_abs_db_all_points": self.all_max_abs_db,
                "max_abs_deg_all_points": self.all_max_abs_deg}


@dataclass(frozen=True)
class SweepSummary:
    """What a swept-sine measurement found, against the model of the loop it measured.

    Attributes
    ----------
    points : int
        Frequency points of the sweep.
    saturated_points, contact_points : int
        Points with the DAC saturated, with rotor contact.
    lost_index : int or None
        The first point not measured because the rotor was lost (None when it was not).
    lost_hz : float or None
        Its frequency, Hz.
    errors : tuple of PathError
        One per measured output that is a loop output, in the sweep's order.
    """

    points: int
    saturated_points: int
    contact_points: int
    lost_index: int | None
    lost_hz: float | None
    errors: tuple[PathError, ...]

    def errors_dict(self) -> dict[str, dict]:
        """Output name -> :meth:`PathError.to_dict`."""
        return {e.output: e.to_dict() for e in self.errors}

    @property
    def worst_ratio(self) -> float | None:
        """The largest :attr:`PathError.worst_ratio` (None: no low-SNR point)."""
        ratios = [e.worst_ratio for e in self.errors if e.worst_ratio is not None]
        return max(ratios) if ratios else None


def _largest(values: np.ndarray) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.max(np.abs(values))) if values.size else None


def summarize_sweep(result: SweepResult, model: FrequencyResponse,
                    outputs: tuple[str, ...] | None = None) -> SweepSummary:
    """Counts and the largest error of each path of a sweep against a model.

    The errors are taken over the points that measure the linear loop: the points
    after a lost rotor are not measured; those with the DAC saturated or the rotor
    touching the electrodes, and, path by path, those whose 95 % uncertainty is at least
    :data:`LOW_SNR_RATIO` of the value (:func:`low_snr`), are left out and counted.

    Parameters
    ----------
    result : mesg.bench.analyzer.SweepResult
        The measurement (points after a lost rotor are NaN).
    model : FrequencyResponse
        The model on the sweep's frequencies, with the sweep's source among its inputs
        and each compared output among its outputs.
    outputs : tuple of str, optional
        The outputs to compare; default every output of the sweep that the model has.

    Returns
    -------
    SweepSummary
    """
    f = np.asarray(result.frf.frequency_hz)
    if model.frequency_hz.shape != f.shape or not np.allclose(model.frequency_hz, f,
                                                              rtol=1e-12, atol=0.0):
        raise ConfigurationError("summarize_sweep: the model must be evaluated on the "
                                 f"sweep's {f.size} frequencies")
    source = result.frf.inputs[0]
    if outputs is None:
        outputs = tuple(o for o in result.frf.outputs if o in model.outputs)
    measured = ~np.isnan(result.frf.data[:, 0, 0])
    saturated = measured & np.asarray(result.saturated, dtype=bool)
    contact = measured & ~saturated & np.broadcast_to(
        np.asarray(result.contact, dtype=bool), f.shape)
    errors = []
    for name in outputs:
        row = result.frf.outputs.index(name)
        values = result.frf.path(source, name)
        noisy = low_snr(values, result.uncertainty[:, row, 0]) & measured & ~saturated \
            & ~contact
        keep = measured & ~saturated & ~contact & ~noisy
        with np.errstate(divide="ignore", invalid="ignore"):
            e_db, e_deg = frf_errors(values[measured], model.path(source, name)[measured])
            ratios = result.uncertainty[noisy, row, 0] / np.abs(values[noisy])
        kept = keep[measured]
        errors.append(PathError(
            source, name, _largest(e_db[kept]), _largest(e_deg[kept]),
            compared=int(keep.sum()), low_snr_points=int(noisy.sum()),
            saturated_points=int(saturated.sum()), contact_points=int(contact.sum()),
            worst_ratio=float(np.max(ratios)) if ratios.size else None,
            all_max_abs_db=_largest(e_db), all_max_abs_deg=_largest(e_deg)))
    lost_index = int(np.argmin(measured)) if result.lost else None
    return SweepSummary(points=int(f.size), saturated_points=int(np.sum(result.saturated)),
                        contact_points=int(np.sum(result.contact)), lost_index=lost_index,
                        lost_hz=None if lost_index is None else float(f[lost_index]),
                        errors=tuple(errors))


#: What loses a swept rotor, or saturates its DAC (:attr:`SaturationCauses.cause`).
CAUSES = ("unstable", "level", "range", "quantisation", "noise", "unknown")
#: Frequencies of the linear grid over (0, Nyquist) on which the ADC's and the noise's
#: way to the DAC is evaluated (midpoints: the mean of |H|^2 over it is the noise
#: variance's integral by the midpoint rule).
CAUSE_GRID_POINTS = 2048


@dataclass(frozen=True)
class SaturationCauses:
    """What drove a sweep's DAC to its limit or lost its rotor, each candidate as the
    amplitude it asks for alone in the linear DSP model, against the limit it meets.

    Attributes
    ----------
    dac_limit_v : float
        The DAC's limit, V.
    level_dac_v : float
        The source level through the loop to the DAC at the points concerned (the
        largest), V.
    level_dac_limit_v : float
        The largest source level that keeps that within the DAC's limit there, V.
    level_pos_v, adc_range_v : float
        The source level through the loop to the position pick-off (the largest), and the
        ADC's range +-V whose crossing is what loses the rotor.
    level_pos_limit_v : float
        The largest source level that keeps the position within the ADC's range there.
    adc_step_v : float
        The ADC's quantisation step, V (0: ideal ADC).
    quantisation_dac_v : float
        Half an ADC step on both pick-offs, through the loop to the DAC, at the worst
        frequency (the DAC swing the ADC's rounding can set up alone), V.
    adc_bits_needed : int or None
        The fewest ADC bits over the same range that keep ``quantisation_dac_v`` within the
        DAC's limit (None without quantisation, or beyond 32 bits).
    noise_dac_v : float
        Three standard deviations of the pick-off noise at the DAC, V.
    noise_limit_v_per_rthz : float
        The noise density that keeps that within the DAC's limit (inf without noise
        gain), V/sqrt(Hz).
    unstable : bool
        The DSP loop swept is unstable.
    """

    dac_limit_v: float
    level_dac_v: float
    level_dac_limit_v: float
    level_pos_v: float
    adc_range_v: float
    level_pos_limit_v: float
    adc_step_v: float
    quantisation_dac_v: float
    adc_bits_needed: int | None
    noise_dac_v: float
    noise_limit_v_per_rthz: float
    unstable: bool

    @property
    def ratios(self) -> dict[str, float]:
        """Each candidate's amplitude over the limit it meets (>= 1: enough alone)."""
        return {"level": self.level_dac_v / self.dac_limit_v,
                "range": self.level_pos_v / self.adc_range_v,
                "quantisation": self.quantisation_dac_v / self.dac_limit_v,
                "noise": self.noise_dac_v / self.dac_limit_v}

    @property
    def cause(self) -> str:
        """One of :data:`CAUSES`: ``unstable`` for an unstable loop, else the candidate
        with the largest :attr:`ratios` when it reaches its limit alone, else
        ``unknown``."""
        if self.unstable:
            return "unstable"
        name, ratio = max(self.ratios.items(), key=lambda item: item[1])
        return name if ratio >= 1.0 else "unknown"


def saturation_causes(loop, result: SweepResult, options=None) -> SaturationCauses | None:
    """What saturated the DAC of a sweep, or lost its rotor (None when neither
    happened).

    The candidates, each from the linear DSP model (:func:`mesg.digital.model.
    digital_loop`) at the points where the DAC saturated and the point where the rotor
    was lost: the source level through the loop to the DAC, and to the position
    pick-off (the rotor is lost when the position leaves the ADC's range); the ADC's
    rounding, half a step on both pick-offs, through the loop to the DAC at the worst
    frequency; three standard deviations of the pick-off noise at the DAC. A coarse ADC
    loses the rotor at any level: its rounding alone drives the DAC to the limit, and
    lowering the level does nothing for it.

    Parameters
    ----------
    loop : mesg.Loop
        The loop swept.
    result : mesg.bench.analyzer.SweepResult
    options : mesg.digital.DigitalOptions, optional
        The DSP, ADC and noise of the sweep.

    Returns
    -------
    SaturationCauses or None
    """
    from mesg.digital.frf import frequency_response_z
    from mesg.digital.model import W_COLUMNS, W_NOISE, Y_NAMES, DigitalOptions, digital_loop

    options = options or DigitalOptions()
    f = np.asarray(result.frf.frequency_hz)
    concerned = np.asarray(result.saturated, dtype=bool).copy()
    measured = ~np.isnan(result.frf.data[:, 0, 0])
    if result.lost:
        concerned[int(np.argmin(measured))] = True
    if not concerned.any():
        return None
    e = loop.plant.electronics
    system = digital_loop(loop, options).linear()
    source = result.frf.inputs[0]
    dac = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]
    pos = [Y_NAMES.index("pos_x"), Y_NAMES.index("pos_y")]
    at = f[concerned]
    level = np.asarray(result.level_v, dtype=float)[concerned]
    with np.errstate(all="ignore"):  # a pole on the unit circle: inf, the loop unstable
        to_dac = np.abs(frequency_response_z(system, at, dac, {source: W_COLUMNS[source]}))
        to_pos = np.abs(frequency_response_z(system, at, pos, {source: W_COLUMNS[source]}))
        grid = (np.arange(CAUSE_GRID_POINTS) + 0.5) * (e.sample_rate_hz / 2 /
                                                         CAUSE_GRID_POINTS)
        noise = np.abs(frequency_response_z(system, grid, dac,
                                            {"noise_x": (W_NOISE[0],),
                                             "noise_y": (W_NOISE[1],)}))
    dac_gain, pos_gain = float(to_dac.max()), float(to_pos.max())
    level_dac = float(np.max(level * to_dac.max(axis=(1, 2))))
    level_pos = float(np.max(level * to_pos.max(axis=(1, 2))))
    worst = float(noise.sum(axis=2).max())  # both pick-offs' rounding at once
    step = options.adc_step_v
    needed = None
    if step > 0 and worst > 0:
        bits = math.floor(math.log2(options.adc_range_v * worst / e.dac_limit_v)) + 1
        needed = max(2, bits) if bits <= 32 else None
    sigma = options.noise_v_per_rthz * math.sqrt(e.sample_rate_hz / 2)
    rms_gain = float(np.sqrt(np.max(np.mean(np.sum(noise ** 2, axis=2), axis=0))))
    stability = result.stability
    return SaturationCauses(
        dac_limit_v=e.dac_limit_v, level_dac_v=level_dac,
        level_dac_limit_v=e.dac_limit_v / dac_gain if dac_gain > 0 else math.inf,
        level_pos_v=level_pos, adc_range_v=options.adc_range_v,
        level_pos_limit_v=options.adc_range_v / pos_gain if pos_gain > 0 else math.inf,
        adc_step_v=step, quantisation_dac_v=step / 2 * worst, adc_bits_needed=needed,
        noise_dac_v=3 * sigma * rms_gain,
        noise_limit_v_per_rthz=(e.dac_limit_v / (3 * rms_gain * math.sqrt(
            e.sample_rate_hz / 2)) if rms_gain > 0 else math.inf),
        unstable=stability is not None and stability.unstable)


@dataclass(frozen=True)
class StiffnessEstimate:
    """The suspension stiffness a ``stiffness`` sweep measures, with its uncertainty.

    Attributes
    ----------
    frequency_hz : ndarray
    stiffness : ndarray
        S = |Ks Kv drive/(pos - excite) - (1 - k) Kn|, N m/rad (NaN where not measured).
    uncertainty : ndarray
        Its half-width, N m/rad: the largest change of S while drive and pos - excite
        stay within their 95 % half-widths (|d/q| (e_d + e_q)/(1 - e_q), e the relative
        half-widths; the channels' errors are not independent, so they add); inf where
        pos - excite's half-width reaches its value (S is not determined there).
    low_snr : ndarray of bool
        ``uncertainty >= LOW_SNR_RATIO stiffness``.
    model : ndarray or None
        The same formula on the model's drive and pos (on ``model_frequency_hz``).
    model_frequency_hz : ndarray or None
    """

    frequency_hz: np.ndarray
    stiffness: np.ndarray
    uncertainty: np.ndarray
    low_snr: np.ndarray
    model: np.ndarray | None = None
    model_frequency_hz: np.ndarray | None = None


def _stiffness(ks_kv: float, kn: float, k: float, drive: np.ndarray, pos: np.ndarray
               ) -> np.ndarray:
    from mesg.blocks.controller import suspension_stiffness

    with np.errstate(invalid="ignore", divide="ignore"):
        return suspension_stiffness(ks_kv * drive / (pos - 1.0), kn, k)


def stiffness_estimate(loop, result: SweepResult, model: FrequencyResponse | None = None,
                       source: str = "excite_x") -> StiffnessEstimate:
    """The suspension stiffness of a ``stiffness`` sweep (the seed's stiffness test:
    Ka Gc = drive / (pos - excite), :func:`mesg.bench.procedures.
    suspension_stiffness_from_sweep`), its uncertainty, and the model's.

    Parameters
    ----------
    loop : mesg.Loop
        The loop measured (its plant's Ks, Kv, Kn and its compensation ratio k).
    result : mesg.bench.analyzer.SweepResult
        A sweep of ``drive_x`` and ``pos_x`` from ``source``.
    model : FrequencyResponse, optional
        The model's response (any frequencies) with the same two paths.

    Returns
    -------
    StiffnessEstimate
    """
    e = loop.plant.electronics
    ks_kv, kn, k = e.Ks[0] * e.Kv[0], e.Kn[0], loop.options.k
    frf = result.frf
    drive, pos = frf.path(source, "drive_x"), frf.path(source, "pos_x")
    u_drive = result.uncertainty[:, frf.outputs.index("drive_x"), 0]
    u_pos = result.uncertainty[:, frf.outputs.index("pos_x"), 0]
    value = _stiffness(ks_kv, kn, k, drive, pos)
    with np.errstate(invalid="ignore", divide="ignore"):
        # |d'/q' - d/q| <= |d/q| (e_d + e_q)/(1 - e_q), e the relative half-widths of
        # d = drive and q = pos - excite: the bound where both lie within theirs
        e_d, e_q = u_drive / np.abs(drive), u_pos / np.abs(pos - 1.0)
        loop_part = ks_kv * np.abs(drive / (pos - 1.0))
        spread = np.where(e_q < 1.0, loop_part * (e_d + e_q) / (1.0 - e_q), np.inf)
    measured = np.isfinite(value)
    spread = np.where(measured, spread, np.nan)
    with np.errstate(invalid="ignore"):
        noisy = measured & ~(spread < LOW_SNR_RATIO * value)
    curve = model_f = None
    if model is not None:
        model_f = np.asarray(model.frequency_hz)
        curve = _stiffness(ks_kv, kn, k, model.path(source, "drive_x"),
                           model.path(source, "pos_x"))
    return StiffnessEstimate(np.asarray(frf.frequency_hz), value, spread, noisy, curve,
                             model_f)


# --------------------------------------------------------------------------------------
# Vibration table
# --------------------------------------------------------------------------------------

class Verdict(enum.StrEnum):
    """Why the loop's own cross-coupling is, or is not, visible at one point."""

    SATURATED = "saturated"
    CONTACT = "contact"
    VISIBLE = "visible"
    HIDDEN_BY_NOISE = "hidden-by-noise"
    HIDDEN_BY_MISALIGNMENT = "hidden-by-misalignment"

    @property
    def text(self) -> str:
        """The phrase ``mesg vibration-table`` prints."""
        return _VERDICT_TEXT[self]


_VERDICT_TEXT = {
    Verdict.SATURATED: "DAC saturated or rotor lost (amplitude beyond the range)",
    Verdict.CONTACT: "rotor touched the electrodes (tilt >= gap/radius)",
    Verdict.VISIBLE: "visible",
    Verdict.HIDDEN_BY_NOISE: "hidden by the pick-off noise",
    Verdict.HIDDEN_BY_MISALIGNMENT: "hidden by the misalignment",
}


@dataclass(frozen=True)
class VibrationVerdict:
    """One point of a vibration table and its verdict.

    Attributes
    ----------
    frequency_hz : float
    amplitude_dps : float
        Table rate amplitude, deg/s.
    coupling_db : float
        The measured cross-coupling (NaN when not measured).
    loop_coupling_db : float
        The loop's own cross-coupling (the model's, no misalignment).
    noise_db : float
        The pick-off noise floor in the same units (-inf or NaN without noise).
    misalignment_db : float
        The installation misalignment.
    verdict : Verdict
    """

    frequency_hz: float
    amplitude_dps: float
    coupling_db: float
    loop_coupling_db: float
    noise_db: float
    misalignment_db: float
    verdict: Verdict


def vibration_verdicts(result: VibrationTableResult) -> tuple[VibrationVerdict, ...]:
    """The verdict at each point of a vibration table.

    In order of precedence: the DAC saturated or the rotor was lost (no finite
    coupling); the rotor touched the electrodes; the loop's coupling is visible (as the
    table decided, ``result.visible``); else it is hidden by the pick-off noise when the
    noise floor exceeds the misalignment, otherwise by the misalignment.

    Parameters
    ----------
    result : mesg.bench.procedures.VibrationTableResult

    Returns
    -------
    tuple of VibrationVerdict
        One per frequency, in the table's order.
    """
    contact = np.broadcast_to(np.asarray(result.contact, dtype=bool),
                              np.shape(result.frequency_hz))
    verdicts = []
    for f, c, own, noise, visible, saturated, touched in zip(
            result.frequency_hz, result.coupling_db, result.loop_coupling_db,
            result.noise_db, result.visible, result.saturated, contact, strict=True):
        if not math.isfinite(c) or saturated:
            verdict = Verdict.SATURATED
        elif touched:
            verdict = Verdict.CONTACT
        elif visible:
            verdict = Verdict.VISIBLE
        elif noise > result.misalignment_db:
            verdict = Verdict.HIDDEN_BY_NOISE
        else:
            verdict = Verdict.HIDDEN_BY_MISALIGNMENT
        verdicts.append(VibrationVerdict(float(f), float(result.amplitude_dps), float(c),
                                         float(own), float(noise),
                                         float(result.misalignment_db), verdict))
    return tuple(verdicts)


# --------------------------------------------------------------------------------------
# A measurement against the model
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class ErrorStatistics:
    """Magnitude and phase error of a measured response against a model.

    Attributes
    ----------
    points : int
    f_min_hz, f_max_hz : float
        The frequency span compared.
    max_abs_db, rms_db : float
        Largest and root-mean-square magnitude error, dB.
    max_abs_deg, rms_deg : float
        Largest and root-mean-square phase error, degrees (each wrapped to (-180, 180]).
    """

    points: int
    f_min_hz: float
    f_max_hz: float
    max_abs_db: float
    rms_db: float
    max_abs_deg: float
    rms_deg: float


def error_statistics(frequency_hz: np.ndarray, measured: np.ndarray,
                     model: np.ndarray) -> ErrorStatistics:
    """Error statistics of ``measured`` against ``model`` at the same frequencies.

    Parameters
    ----------
    frequency_hz : ndarray, shape (n,)
    measured, model : ndarray of complex, shape (n,)

    Returns
    -------
    ErrorStatistics

    Raises
    ------
    ConfigurationError
        No point, mismatched shapes, or a model exactly 0 somewhere (a decoupled path:
        the error is not defined).
    MeasuredDataError
        A measured value exactly 0 (its error in dB is not defined).
    """
    f = np.asarray(frequency_hz, dtype=float)
    measured = np.asarray(measured)
    model = np.asarray(model)
    if f.ndim != 1 or measured.shape != f.shape or model.shape != f.shape:
        raise ConfigurationError(f"error_statistics: frequency {f.shape}, measured "
                                 f"{measured.shape} and model {model.shape} must be one "
                                 "array each of the same length")
    if f.size == 0:
        raise ConfigurationError("error_statistics: no point to compare")
    if np.any(model == 0):
        raise ConfigurationError("the model is exactly 0 here (decoupled): compare against "
                                 "a path the model drives")
    if np.any(measured == 0):
        at = float(f[np.flatnonzero(measured == 0)[0]])
        raise MeasuredDataError(f"the measurement is exactly 0 at {at:g} Hz: its error in dB "
                                "is not defined there (the analyzer recorded no response; "
                                "narrow the band with --f-min/--f-max)")
    e_db, e_deg = frf_errors(measured, model)
    return ErrorStatistics(points=int(f.size), f_min_hz=float(f[0]), f_max_hz=float(f[-1]),
                           max_abs_db=float(np.max(np.abs(e_db))),
                           rms_db=float(np.sqrt(np.mean(e_db**2))),
                           max_abs_deg=float(np.max(np.abs(e_deg))),
                           rms_deg=float(np.sqrt(np.mean(e_deg**2))))


def comparison_window(frequency_hz: np.ndarray, f_min_hz: float | None = None,
                      f_max_hz: float | None = None,
                      nyquist_hz: float | None = None) -> tuple[np.ndarray, bool]:
    """Which measured points to compare with a model.

    Parameters
    ----------
    frequency_hz : ndarray, shape (n,)
    f_min_hz, f_max_hz : float, optional
        Keep ``f_min_hz <= f <= f_max_hz``.
    nyquist_hz : float, optional
        A DSP model: keep ``f < nyquist_hz`` too (the z-domain response is periodic).

    Returns
    -------
    keep : ndarray of bool, shape (n,)
    cut : bool
        Whether points inside the ``f_min``/``f_max`` window were left out at Nyquist.
    """
    f = np.asarray(frequency_hz, dtype=float)
    keep = np.ones(f.size, dtype=bool)
    if f_min_hz is not None:
        keep &= f >= f_min_hz
    if f_max_hz is not None:
        keep &= f <= f_max_hz
    cut = False
    if nyquist_hz is not None:
        cut = bool(np.any(keep & (f >= nyquist_hz)))
        keep &= f < nyquist_hz
    return keep, cut
