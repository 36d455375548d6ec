"""Residual cross-coupling and installation misalignment from angular-vibration-table runs.

The seed's future work (§2.3, §4): on a turntable the loop's own rate coupling is buried
under the installation misalignment (about -80 dB); an angular vibration table, whose
frequency can be raised, should let the two be told apart and the D/O residuals be
calibrated. This module does the telling apart.

Physics
-------
Let T(jw) be the 2x2 rate response of the digital loop (inputs rate_x, rate_y; outputs
rate_out_x, rate_out_y; :func:`mesg.digital.frf.digital_frf`). The table turns the gyro
at Omega_x = A sin wt; a misalignment eps (a small rotation of the gyro's input axis off
the table axis) adds eps Omega_x about y, in phase and at every frequency (geometry has
no dynamics). The complex tones of the two outputs are then

    x = A (T_xx + s eps T_xy),   y = A (T_yx + s eps T_yy)

with s = +1 for the normal mounting and s = -1 for the gyro indexed 180 deg about its
input axis on the fixture (the fixture's tilt is then seen with the opposite sign about
the gyro's y; its x, spin and everything inside the gyro stay as they were). The
estimator works on the ratio r = x / y, which needs neither the table's amplitude nor
its phase reference (a vibration table's reference sensor is the least trusted signal
of the bench; the two gyro channels come through one acquisition). With

    c = T_xx / T_yx  (the loop's own coupling, what the table reads with eps = 0),
    g = T_xy / T_yx  (the y channel's sensing over the x channel's: -1 when isotropic),
    h = T_yy / T_yx  (the y channel's own coupling, = c when isotropic),

the ratio is exactly r = (c + s eps g) / (1 + s eps h), i.e. **exactly linear** in the
unknowns c and eps once written as

    r = c + s eps (g - r h).

g comes from the model: eps is measured relative to the model's ratio of the two axes'
scale factors (calibrate them first, ``mesg turntable``). h enters only through the
second-order term eps r h (about -130 dB); it is taken as the model's h moved by the
same amount as the separated c moved from the model's c (exact for an isotropic loop,
where h = c), which removes a relative error of order |r (c - c_model)| (2e-5 of eps
with Kn 3 % off the nominal set) from eps.

Is one mounting enough?  Only through the model. A free curve c(w) absorbs any eps
(c' = c + eps' g), so one mounting separates the two only if c is described by the
model: c = c_model(w; p), p the true-plant parameters relative to the nominal set D, O
and Kc were built from. Every D/O residual the model has (errors of H, Je, lambda, C,
Kn, the gains, the delay, the pick-off skew) vanishes as w -> 0 (the rebalance loop's
coupling needs the rotor to move: the Jacobian columns rise about +20 dB/decade and are
mostly in quadrature), while the misalignment is flat and in phase; on Table 1 with
3-100 Hz the misalignment's variance grows only about 2x from two mountings to one.
But a flat in-phase coupling that the model lacks -- the gyro's own case-to-rotor axis
misalignment, torquer-electrode non-orthogonality, a cross-talk of the drive
electronics -- is indistinguishable from eps in one mounting and is read as
misalignment without a trace in the residuals. Hence the standard bench remedy is
implemented and preferred: with both mountings eps follows from the difference and c
from the sum, frequency by frequency, with no model of c at all (the separation below
is model-free; g and h still come from the model). What the reversal separates is
precisely "fixed to the fixture" (eps) from "fixed to the gyro" (c, which then also
holds the gyro's own axis misalignment as an in-phase floor). A single mounting is
accepted, named as model-based in the verdict.

The physical description
------------------------
The residual coupling is also fitted as the model's coupling with the true plant
moved from the nominal set by relative errors dp (``parameters``, names of
:mod:`mesg.ident.parameters`; default what D, O and Kc are built from: H, Je, lambda,
C, Kn):
weighted nonlinear least squares (Gauss-Newton, the Jacobian by central differences of
the exact z-domain model) jointly with eps, intervals from the LS covariance (the
measurement uncertainties if given, else the residual scatter with Student-t quantiles).
Identifiability: the singular values of the column-scaled Jacobian; a direction below
:data:`RCOND` of the largest is a combination the frequencies cannot separate, named
by its parameters and signs (on Table 1 up to 100 Hz: ``H + Je`` -- the ratio r sees
Je/H, not Je and H apart) and left without a number. A combination that involves eps
means eps cannot be separated: refused (one frequency in one mounting is the simplest
case: 2 real data for more unknowns).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from mesg.digital.frf import digital_frf
from mesg.digital.inputs import Sine, tone
from mesg.digital.model import DigitalOptions
from mesg.digital.simulate import MAX_STEPS, simulate_runs
from mesg.errors import ConfigurationError, MeasuredDataError, MesgError
from mesg.files import read_csv_table
from mesg.finite import real_number, require_instance
from mesg.ident.greybox import IdentificationError
from mesg.ident.parameters import apply, check_names, parameter
from mesg.io.analyzer import cell_numbers
from mesg.loop import Loop
from mesg.response import check_frequency_axis

__all__ = ["DEFAULT_PARAMETERS", "RCOND", "IdentificationError", "VibrationData",
           "VibrationIdentification", "identify_vibration", "read_vibration_csv",
           "run_vibration_table"]

#: What D, O and Kc are built from (relative errors of the true plant): without Kn, a
#: compensation error is absorbed by H and Je moving together (measured: both 25 % off
#: for a true Kn 5 % off the nominal set, on Table 1 at 3-100 Hz).
DEFAULT_PARAMETERS = ("H", "Je", "lam", "C", "Kn")
#: Relative singular value (column-scaled Jacobian) below which a direction has no
#: effect on the data the model can resolve (its finite differences are good to about
#: 1e-10): a combination the frequencies cannot separate whatever the noise.
RCOND = 1e-8
#: Prior standard deviation of each parameter's log factor (true plant over nominal).
PRIOR_SIGMA = 0.5
#: Central-difference step of the Jacobian, in log factor (relative error).
_FD_STEP = 1e-5
#: A parameter whose unit vector has more than this share in a non-separable direction
#: gets no number.
_NULL_SHARE = 0.1
#: Neighbouring DFT bins (each side) whose residual amplitudes estimate a tone's noise.
_NOISE_BINS = 8
#: A parameter combination whose 95 % half-width exceeds this (log factor: a factor 2
#: either way) is named as not separated at these frequencies and this noise.
_WIDE = math.log(2.0)
_MOUNTING_NAMES = {1: "normal", -1: "reversed"}
_Z95 = 1.959963984540054


@dataclass(frozen=True)
class VibrationData:
    """Complex vibration-table tones, one row per mounting.

    Attributes
    ----------
    frequency_hz : ndarray, shape (n,)
    mountings : tuple of int
        +1 normal, -1 reversed (gyro indexed 180 deg about its input axis: the
        misalignment's sign flips), one per row, each at most once.
    cross, sensing : ndarray of complex, shape (m, n)
        Tones of rate_out_x and rate_out_y (any common reference: only x / y is used).
    cross_sigma, sensing_sigma : ndarray, shape (m, n), or None
        Standard deviation of each complex tone (total, both components), if known.
    source : str
    """

    frequency_hz: np.ndarray
    mountings: tuple[int, ...]
    cross: np.ndarray
    sensing: np.ndarray
    cross_sigma: np.ndarray | None = None
    sensing_sigma: np.ndarray | None = None
    source: str = "data"

    def __post_init__(self) -> None:
        where = f"vibration data ({self.source})"
        f = check_frequency_axis(self.frequency_hz, "frequency_hz")
        mountings = tuple(int(m) for m in self.mountings)
        if not mountings or any(m not in (1, -1) for m in mountings) \
                or len(set(mountings)) != len(mountings):
            raise ConfigurationError(f"{where}: mountings = {self.mountings!r}: expected +1 "
                                     "(normal) and/or -1 (reversed), each at most once")
        shape = (len(mountings), f.size)
        arrays = {}
        for name in ("cross", "sensing", "cross_sigma", "sensing_sigma"):
            value = getattr(self, name)
            if value is None and name.endswith("sigma"):
                arrays[name] = None
                continue
            a = np.asarray(value, dtype=float if name.endswith("sigma") else complex)
            if a.shape != shape:
                raise ConfigurationError(f"{where}: {name} has shape {a.shape}; expected "
                                         f"{shape} (mountings, frequencies)")
            if not np.all(np.isfinite(a)):
                raise ConfigurationError(f"{where}: {name} holds a non-finite value")
            if name.endswith("sigma") and np.any(a <= 0):
                raise ConfigurationError(f"{where}: {name} holds a value <= 0; expected "
                                         "standard deviations > 0")
            arrays[name] = a
        if np.any(arrays["sensing"] == 0):
            raise ConfigurationError(f"{where}: a sensing tone is 0: no ratio")
        if (arrays["cross_sigma"] is None) != (arrays["sensing_sigma"] is None):
            raise ConfigurationError(f"{where}: give both cross_sigma and sensing_sigma or "
                                     "neither")
        object.__setattr__(self, "frequency_hz", f)
        object.__setattr__(self, "mountings", mountings)
        for name, a in arrays.items():
            object.__setattr__(self, name, a)

    @property
    def ratio(self) -> np.ndarray:
        """r = cross / sensing, shape (m, n)."""
        return self.cross / self.sensing

    @property
    def ratio_sigma(self) -> np.ndarray | None:
        """Standard deviation of r (first order), shape (m, n); None without sigmas."""
        if self.cross_sigma is None:
            return None
        r = self.ratio
        return np.hypot(self.cross_sigma, np.abs(r) * self.sensing_sigma) / np.abs(self.sensing)


@dataclass(frozen=True)
class VibrationIdentification:
    """Misalignment and residual coupling separated from vibration-table runs.

    Attributes
    ----------
    frequency_hz : ndarray
    mountings : tuple of int
    method : str
        ``reversal`` (both mountings: model-free sum/difference) or ``model`` (one
        mounting: through the model's shapes only).
    misalignment : complex
        eps, the fraction of the table rate about the gyro's y in the normal mounting
        (real and positive: +y in phase with the table rate).
    misalignment_halfwidth : (float, float)
        95 % half-widths of its real and imaginary parts.
    misalignment_db, misalignment_db_interval
        20 log10 |eps| and its 95 % interval (lower -inf when it includes 0).
    misalignment_phase_deg : float
    coupling : ndarray of complex
        The loop's own coupling c(w) = T_xx / T_yx, separated.
    coupling_halfwidth : ndarray
        95 % half-width of each component of c, along the worst direction.
    coupling_db_interval : ndarray, shape (n, 2)
    misalignment_term : ndarray of complex
        What the misalignment adds to the measured ratio, eps (g - r h), normal mounting.
    model_coupling : ndarray of complex
        The nominal model's coupling (plant = nominal set).
    fitted_coupling : ndarray of complex
        The physical description's coupling, c_model(w; dp).
    parameters : tuple of str
    parameter_errors : ndarray
        Relative error of the true plant over the nominal set, exp(u) - 1; NaN where not
        separable.
    parameter_intervals : ndarray, shape (p, 2)
        95 % intervals of those (NaN where not separable).
    fitted_misalignment : complex
        eps of the physical description's joint fit (equal to ``misalignment`` when
        one mounting; a cross-check of the model with two).
    unseparated : tuple of str
        Combinations the runs cannot separate, named without a number: directions
        without effect at these frequencies (:data:`RCOND`), and parameter combinations
        whose 95 % interval reaches beyond a factor 2 either way at this noise. A
        parameter with a share in one of them has no estimate (NaN).
    condition_number : float
        Of the column-scaled Jacobian of the physical fit.
    dof : int
        Real degrees of freedom of the separation's residual.
    chi2_per_dof : float
        Weighted residual per degree of freedom (1 expected with given sigmas).
    sigma_from : str
        ``uncertainties`` or ``residuals``.
    verdict : str
    """

    frequency_hz: np.ndarray
    mountings: tuple[int, ...]
    method: str
    misalignment: complex
    misalignment_halfwidth: tuple[float, float]
    misalignment_db: float
    misalignment_db_interval: tuple[float, float]
    misalignment_phase_deg: float
    coupling: np.ndarray
    coupling_halfwidth: np.ndarray
    coupling_db_interval: np.ndarray
    misalignment_term: np.ndarray
    model_coupling: np.ndarray
    fitted_coupling: np.ndarray
    parameters: tuple[str, ...]
    parameter_errors: np.ndarray
    parameter_intervals: np.ndarray
    fitted_misalignment: complex
    unseparated: tuple[str, ...]
    condition_number: float
    dof: int
    chi2_per_dof: float
    sigma_from: str
    verdict: str

    @property
    def coupling_db(self) -> np.ndarray:
        """20 log10 |c(w)|."""
        return 20 * np.log10(np.abs(self.coupling))

    def to_dict(self) -> dict:
        """A JSON-ready mapping (complex as [re, im], non-finite as None)."""
        def num(v):
            v = float(v)
            return v if math.isfinite(v) else None

        def cpx(z):
            return [num(np.real(z)), num(np.imag(z))]

        return {
            "method": self.method, "mountings": [_MOUNTING_NAMES[m] for m in self.mountings],
            "frequency_hz": self.frequency_hz.tolist(),
            "misalignment": cpx(self.misalignment),
            "misalignment_halfwidth": [num(v) for v in self.misalignment_halfwidth],
            "misalignment_db": num(self.misalignment_db),
            "misalignment_db_interval": [num(v) for v in self.misalignment_db_interval],
            "misalignment_phase_deg": num(self.misalignment_phase_deg),
            "coupling": [cpx(z) for z in self.coupling],
            "coupling_db": [num(v) for v in self.coupling_db],
            "coupling_halfwidth": [num(v) for v in self.coupling_halfwidth],
            "coupling_db_interval": [[num(a), num(b)] for a, b in self.coupling_db_interval],
            "model_coupling": [cpx(z) for z in self.model_coupling],
            "fitted_coupling": [cpx(z) for z in self.fitted_coupling],
            "parameters": list(self.parameters),
            "parameter_errors": [num(v) for v in self.parameter_errors],
            "parameter_intervals": [[num(a), num(b)] for a, b in self.parameter_intervals],
            "fitted_misalignment": cpx(self.fitted_misalignment),
            "unseparated": list(self.unseparated),
            "condition_number": num(self.condition_number), "dof": self.dof,
            "chi2_per_dof": num(self.chi2_per_dof), "sigma_from": self.sigma_from,
            "verdict": self.verdict}


# --------------------------------------------------------------------------------------
# The model: c, g, h of a loop whose true plant is the nominal set moved by u
# --------------------------------------------------------------------------------------

def _ratios(loop: Loop, f: np.ndarray, options: DigitalOptions | None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    frf = digital_frf(loop, f, options)
    i, o = frf.inputs.index, frf.outputs.index
    d = frf.data
    t_xx, t_xy = d[:, o("rate_out_x"), i("rate_x")], d[:, o("rate_out_x"), i("rate_y")]
    t_yx, t_yy = d[:, o("rate_out_y"), i("rate_x")], d[:, o("rate_out_y"), i("rate_y")]
    return t_xx / t_yx, t_xy / t_yx, t_yy / t_yx


def loop_ratios(loop: Loop, frequency_hz: np.ndarray, options: DigitalOptions | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c, g, h) of ``loop``'s DSP: its own coupling T_xx/T_yx, the sensing ratio
    T_xy/T_yx and the y coupling T_yy/T_yx (module docstring).

    Parameters
    ----------
    loop : Loop
    frequency_hz : array_like
    options : DigitalOptions, optional

    Returns
    -------
    tuple of three complex ndarrays
    """
    require_instance("loop_ratios", "loop", loop, Loop, "a mesg.Loop")
    return _ratios(loop, check_frequency_axis(np.atleast_1d(frequency_hz)), options)


def _model(loop: Loop, names: tuple[str, ...], u: np.ndarray) -> Loop:
    return replace(loop, plant=apply(loop.nominal, names, u))


# --------------------------------------------------------------------------------------
# The virtual table
# --------------------------------------------------------------------------------------

def _tone_and_sigma(t: np.ndarray, y: np.ndarray, f_hz: float, cycles: int,
                    noisy: bool) -> tuple[complex, float]:
    """The tone at f (:func:`mesg.digital.inputs.tone`) and, with noise, the standard
    deviation of that estimate from the residual's amplitudes at the neighbouring DFT
    bins f (1 + m / cycles) (locally white noise: each bin's amplitude has the tone's
    error distribution)."""
    value = tone(t, y, f_hz, periods=cycles)
    if not noisy:
        return value, math.nan
    keep = t >= t[-1] - cycles / f_hz
    t, y = t[keep], y[keep]
    w = 2 * math.pi * f_hz
    e = y - (value.real * np.sin(w * t) + value.imag * np.cos(w * t))
    e = e - e.mean()
    power = []
    for m in range(-_NOISE_BINS, _NOISE_BINS + 1):
        if m == 0 or cycles + m < 1:
            continue
        phase = 2 * math.pi * f_hz * (1 + m / cycles) * t
        basis = np.column_stack([np.sin(phase), np.cos(phase)])
        coef = np.linalg.lstsq(basis, e, rcond=None)[0]
        power.append(coef @ coef)
    return value, float(math.sqrt(np.mean(power)))


def run_vibration_table(loop: Loop, frequency_hz: np.ndarray, amplitude_dps: float, *,
                        misalignment_db: float = -80.0, misalignment_sign: int = 1,
                        mountings: Sequence[int] = (1, -1),
                        options: DigitalOptions | None = None,
                        rng: np.random.Generator | None = None, cycles: int = 10,
                        settle_s: float = 1.0) -> VibrationData:
    """The virtual angular vibration table, returning the complex tones.

    Each run drives rate_x = A sin(2 pi f t) and rate_y = s eps A sin(2 pi f t) with
    eps = ``misalignment_sign`` 10^(misalignment_db / 20) and s the mounting, through
    :func:`mesg.digital.simulate.simulate_runs` (the mountings of one frequency in one
    batch); the tones of rate_out_x and rate_out_y are read over the last ``cycles``
    periods after ``settle_s``. The default settle (1 s, about 12 time constants of the
    lag) brings the tones to about 1e-12 of the z-domain FRF on Table 1; the 0.3 s of
    :func:`mesg.bench.procedures.vibration_table` leaves about 3e-5 of eps.

    Parameters
    ----------
    loop : Loop
        The loop on the table (its plant is the truth).
    frequency_hz : array_like
    amplitude_dps : float
        Table rate amplitude, deg/s.
    misalignment_db, misalignment_sign
        |eps| in dB and its sign.
    mountings : sequence of int
        +1 normal, -1 reversed.
    options : DigitalOptions, optional
        The DSP (with pick-off noise: the tones get standard deviations).
    rng : numpy.random.Generator, optional
        For the noise.
    cycles : int
    settle_s : float

    Returns
    -------
    VibrationData
    """
    require_instance("run_vibration_table", "loop", loop, Loop, "a mesg.Loop")
    if options is not None:
        require_instance("run_vibration_table", "options", options, DigitalOptions,
                         "a mesg.digital.DigitalOptions or None")
    amplitude = math.radians(real_number("run_vibration_table", "amplitude_dps",
                                         amplitude_dps, positive=True, unit="deg/s"))
    misalignment_db = real_number("run_vibration_table", "misalignment_db", misalignment_db,
                                  maximum=0.0, unit="dB")
    if misalignment_sign not in (1, -1):
        raise ConfigurationError(f"run_vibration_table: misalignment_sign = "
                                 f"{misalignment_sign!r}: expected +1 or -1")
    if isinstance(cycles, bool) or not isinstance(cycles, int) or cycles < 1:
        raise ConfigurationError(f"run_vibration_table: cycles = {cycles!r}: expected an "
                                 "integer >= 1")
    settle_s = real_number("run_vibration_table", "settle_s", settle_s, minimum=0, unit="s")
    f = check_frequency_axis(np.atleast_1d(np.asarray(frequency_hz, dtype=float)))
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if f[-1] >= nyquist:
        raise ConfigurationError(f"run_vibration_table: frequency {f[-1]:g} Hz: must lie "
                                 f"below the Nyquist frequency {nyquist:g} Hz of the DSP")
    longest = MAX_STEPS * loop.plant.electronics.sample_period_s - settle_s
    if f[0] * longest < cycles:
        raise ConfigurationError(f"run_vibration_table: frequency {f[0]:g} Hz: {cycles} "
                                 f"cycles after {settle_s:g} s exceed a run's {longest:g} s")
    mountings = tuple(int(m) for m in mountings)
    eps = misalignment_sign * 10 ** (misalignment_db / 20)
    noisy = options is not None and options.noise_v_per_rthz > 0
    shape = (len(mountings), f.size)
    cross, sensing = np.zeros(shape, complex), np.zeros(shape, complex)
    sx, sy = np.full(shape, math.nan), np.full(shape, math.nan)
    for k, f_hz in enumerate(f):
        stimuli = [{"rate_x": Sine(amplitude, f_hz), "rate_y": Sine(m * eps * amplitude, f_hz)}
                   for m in mountings]
        runs = simulate_runs(loop, settle_s + cycles / f_hz, stimuli, options=options, rng=rng)
        for j, run in enumerate(runs):
            if run.lost_at_s is not None or run.any_saturated:
                raise ConfigurationError(
                    f"run_vibration_table at {f_hz:g} Hz, {amplitude_dps:g} deg/s: the "
                    "DAC saturated or the rotor was lost: no linear tones; lower the "
                    "amplitude")
            tail = run.time_s >= settle_s
            t = run.time_s[tail]
            cross[j, k], sx[j, k] = _tone_and_sigma(t, run.signals["rate_out_x"][tail], f_hz,
                                                    cycles, noisy)
            sensing[j, k], sy[j, k] = _tone_and_sigma(t, run.signals["rate_out_y"][tail],
                                                      f_hz, cycles, noisy)
    return VibrationData(f, mountings, cross, sensing, sx if noisy else None,
                         sy if noisy else None, source="virtual vibration table")


# --------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------

_CSV_GROUPS = {1: ("cross_re", "cross_im", "sensing_re", "sensing_im"),
               -1: ("reversed_cross_re", "reversed_cross_im", "reversed_sensing_re",
                    "reversed_sensing_im")}
_CSV_SIGMAS = {1: ("cross_sigma", "sensing_sigma"),
               -1: ("reversed_cross_sigma", "reversed_sensing_sigma")}


def read_vibration_csv(path: str | Path) -> VibrationData:
    """Vibration-table tones from CSV.

    One row per table frequency: ``frequency_hz`` (increasing, > 0), then for the normal
    mounting ``cross_re, cross_im, sensing_re, sensing_im`` (the complex tones of
    rate_out_x and rate_out_y, any common reference) and/or, for the gyro reversed
    (indexed 180 deg about its input axis), the same four prefixed ``reversed_``.
    Optional standard deviations of each complex tone: ``cross_sigma, sensing_sigma``
    (and ``reversed_...``), both or neither per mounting, for every mounting or none.

    Raises
    ------
    MeasuredDataError
        A one-line message naming the file, the line and the column.
    """
    table = read_csv_table(path, noun="vibration-table CSV", error=MeasuredDataError)
    header = table.header
    if not table.rows:
        raise MeasuredDataError(f"{table.source}: needs a header row and at least one data "
                                "row")
    if "frequency_hz" not in header:
        raise MeasuredDataError(f"{table.where()}: no 'frequency_hz' column; header has "
                                f"{', '.join(header)}")
    known = {"frequency_hz", *sum(_CSV_GROUPS.values(), ()), *sum(_CSV_SIGMAS.values(), ())}
    unknown = [c for c in header if c not in known]
    if unknown:
        raise MeasuredDataError(f"{table.where()}: unknown column {unknown[0]!r}; expected "
                                "frequency_hz, cross_re, cross_im, sensing_re, sensing_im "
                                "(and reversed_..., optional ..._sigma)")
    mountings = []
    for m, group in _CSV_GROUPS.items():
        present = [c in header for c in group]
        if any(present) and not all(present):
            missing = group[present.index(False)]
            raise MeasuredDataError(f"{table.where()}: column {missing!r} missing; a "
                                    f"mounting needs all of {', '.join(group)}")
        if all(present):
            mountings.append(m)
        elif any(c in header for c in _CSV_SIGMAS[m]):
            raise MeasuredDataError(f"{table.where()}: {_CSV_SIGMAS[m][0]} without the "
                                    f"{_MOUNTING_NAMES[m]} mounting's tones")
    if not mountings:
        raise MeasuredDataError(f"{table.where()}: no tones; expected cross_re, cross_im, "
                                "sensing_re, sensing_im and/or reversed_cross_re, ...")
    sigma_given = [all(c in header for c in _CSV_SIGMAS[m]) for m in mountings]
    for m in mountings:
        present = [c in header for c in _CSV_SIGMAS[m]]
        if any(present) and not all(present):
            raise MeasuredDataError(f"{table.where()}: {_CSV_SIGMAS[m][present.index(False)]!r}"
                                    " missing: give both sigmas of a mounting or neither")
    if any(sigma_given) and not all(sigma_given):
        raise MeasuredDataError(f"{table.where()}: sigmas for one mounting only; give them "
                                "for every mounting or none")
    values, lines = cell_numbers(table)
    col = {name: values[:, i] for i, name in enumerate(header)}
    f = col["frequency_hz"]
    for i in range(f.size):
        if not f[i] > 0 or (i and not f[i] > f[i - 1]):
            raise MeasuredDataError(f"{table.where(lines[i])}: frequency_hz = {f[i]:g}: must "
                                    "be > 0 and exceed the previous row's")
    cross = np.array([col[_CSV_GROUPS[m][0]] + 1j * col[_CSV_GROUPS[m][1]] for m in mountings])
    sensing = np.array([col[_CSV_GROUPS[m][2]] + 1j * col[_CSV_GROUPS[m][3]]
                        for m in mountings])
    zero = np.argwhere(sensing == 0)
    if zero.size:
        j, k = zero[0]
        raise MeasuredDataError(f"{table.where(lines[k])}: {_CSV_GROUPS[mountings[j]][2]} and "
                                "_im are 0: no sensing tone to divide by")
    sigmas = None
    if all(sigma_given):
        sigmas = [np.array([col[_CSV_SIGMAS[m][i]] for m in mountings]) for i in (0, 1)]
        bad = np.argwhere(np.stack(sigmas) <= 0)
        if bad.size:
            i, j, k = bad[0]
            raise MeasuredDataError(f"{table.where(lines[k])}: {_CSV_SIGMAS[mountings[j]][i]}"
                                    f" = {sigmas[i][j, k]:g}: expected a value > 0")
    return VibrationData(f, tuple(mountings), cross, sensing,
                         None if sigmas is None else sigmas[0],
                         None if sigmas is None else sigmas[1], source=table.source)


# --------------------------------------------------------------------------------------
# The estimation
# --------------------------------------------------------------------------------------

def _quantile(dof: int, absolute: bool) -> float:
    if absolute:
        return _Z95
    from scipy.special import stdtrit  # Student's t quantile, without scipy.stats

    return float(stdtrit(dof, 0.975))


@dataclass(frozen=True)
class _Fit:
    u: np.ndarray
    eps: complex
    cov: np.ndarray  # (p + 2, p + 2), posterior covariance of (u, eps re, eps im)
    null: np.ndarray  # rows: scaled directions without effect
    condition: float
    c: np.ndarray
    dc: np.ndarray  # (n, p)
    g: np.ndarray
    h: np.ndarray
    res: np.ndarray  # weighted complex residual (m, n)
    s2: float  # noise variance per real residual component (weighted units)
    dof: int


def _combination(vector: np.ndarray, labels: Sequence[str]) -> str:
    """A null direction as signs and names (``H + Je``), no numbers."""
    v = vector / vector[np.argmax(np.abs(vector))]
    terms = [(("+" if x > 0 else "-"), labels[i]) for i, x in enumerate(v)
             if abs(x) >= 0.25]
    text = " ".join(f"{s} {name}" for s, name in terms)
    return text[2:] if text.startswith("+ ") else text


def _physical_fit(model: Loop, names: tuple[str, ...], f: np.ndarray, r: np.ndarray,
                  weight: np.ndarray, s: np.ndarray, options, absolute: bool,
                  max_iter: int = 30) -> _Fit:
    """Gauss-Newton on the weighted complex residual w (r - c(u) - s eps (g - r h)),
    unknowns u (log factors of the true plant over the nominal set) and eps (re, im).

    The Jacobian (central differences of the exact model for u, analytic for eps) has
    its columns scaled to unit norm; directions below :data:`RCOND` of the largest
    singular value are left out of the steps and returned as ``null`` (those of the data
    alone). u carries the prior N(0, :data:`PRIOR_SIGMA`^2) (the true plant within about
    a factor 1.6 of the nominal set): a combination the data do not determine stays near
    the nominal value with about its prior width instead of wandering into an unstable
    loop. The noise variance per real residual component is 1/2 with given sigmas;
    without, it is estimated from the residual of a first fit without the prior, then
    the fit is repeated with it. Levenberg-Marquardt steps within the parameters'
    bounds (:mod:`mesg.ident.parameters`), kept only if they lower the cost, until a
    step gains less than 1e-10 of it or moves the unknowns by less than 1e-10.
    """
    p = len(names)
    n_real = r.size * 2

    def residual(u, eps, lam):
        try:
            c, g, h = _ratios(_model(model, names, u), f, options)
        except (MesgError, OverflowError):  # a step into an unstable or absurd loop
            return None, math.inf, math.inf
        res = weight * (r - c[None, :] - s[:, None] * eps * (g[None, :] - r * h[None, :]))
        data = float(np.sum(np.abs(res) ** 2))
        return (c, g, h, res), data + lam * float(u @ u), data

    def jacobian(u, eps, g, h, lam):
        cols, dc = [], np.zeros((f.size, p), complex)
        for j in range(p):
            du = np.zeros(p)
            du[j] = _FD_STEP
            cp, gp, hp = _ratios(_model(model, names, u + du), f, options)
            cm, gm, hm = _ratios(_model(model, names, u - du), f, options)
            dc[:, j] = (cp - cm) / (2 * _FD_STEP)
            da = ((gp - gm)[None, :] - r * (hp - hm)[None, :]) / (2 * _FD_STEP)
            cols.append((weight * (-dc[None, :, j] - s[:, None] * eps * da)).ravel())
        a = g[None, :] - r * h[None, :]
        cols.append((weight * (-s[:, None] * a)).ravel())
        cols.append((weight * (-1j * s[:, None] * a)).ravel())
        Z = np.column_stack(cols)
        R = np.vstack([Z.real, Z.imag, np.sqrt(lam) * np.eye(p, p + 2)])
        scale = np.linalg.norm(R[:n_real], axis=0)
        scale[scale == 0] = 1.0
        U, S, Vt = np.linalg.svd(R / scale, full_matrices=False)  # rows >= p + 2
        data_s, data_vt = np.linalg.svd(R[:n_real] / scale, full_matrices=True)[1:]
        if data_s.size < p + 2:  # fewer real data than unknowns
            data_s = np.concatenate([data_s, np.zeros(p + 2 - data_s.size)])
        return dc, U, S, Vt, scale, (data_s, data_vt)

    bounds = np.array([[parameter(x).lower, parameter(x).upper] for x in names]).reshape(p, 2)

    def solve(u, eps, lam):
        """Levenberg-Marquardt at a fixed prior weight (in the scaled coordinates)."""
        state, cost, data_cost = residual(u, eps, lam)
        mu = 0.0  # Gauss-Newton first; damped only when a step fails
        for _ in range(max_iter):
            _, U, S, Vt, scale, _ = jacobian(u, eps, state[1], state[2], lam)
            e = np.concatenate([state[3].ravel().real, state[3].ravel().imag,
                                np.sqrt(lam) * u])
            ue = U.T @ e
            kept = S >= RCOND * S[0]
            for _ in range(8):
                filt = np.where(kept, S / (S ** 2 + mu), 0.0)
                step = -(Vt.T @ (filt * ue)) / scale
                trial_u = np.clip(u + step[:p], bounds[:, 0], bounds[:, 1])
                trial_eps = eps + complex(step[p], step[p + 1])
                trial, trial_cost, trial_data = residual(trial_u, trial_eps, lam)
                if trial_cost < cost:
                    break
                mu = max(mu * 100, 1e-12)
            else:
                break
            gain = cost - trial_cost
            moved = max(np.max(np.abs(trial_u - u), initial=0.0),
                        abs(trial_eps - eps) / max(abs(trial_eps), 1e-300))
            u, eps, state, cost, data_cost = trial_u, trial_eps, trial, trial_cost, trial_data
            mu = mu / 100 if mu > 1e-12 else 0.0
            if gain <= 1e-10 * (cost + gain) or moved < 1e-10:
                break
        return u, eps, state, data_cost

    dof = n_real - p - 2
    u, eps, state, data_cost = solve(np.zeros(p), 0j,
                                     0.5 / PRIOR_SIGMA ** 2 if absolute else 0.0)
    s2 = 0.5
    if not absolute:  # the noise from the unregularised fit, then the fit with the prior
        s2 = data_cost / max(dof, 1)
        u, eps, state, data_cost = solve(u, eps, s2 / PRIOR_SIGMA ** 2)
        s2 = data_cost / max(dof, 1)
    lam = s2 / PRIOR_SIGMA ** 2
    dc, U, S, Vt, scale, data_vt = jacobian(u, eps, state[1], state[2], lam)
    rank = int(np.sum(S >= RCOND * S[0]))
    cov = s2 * (Vt[:rank].T / S[:rank] ** 2) @ Vt[:rank] / np.outer(scale, scale)
    data_s, data_vt = data_vt
    null = data_vt[data_s < RCOND * data_s[0]]
    condition = float(data_s[0] / data_s[-1]) if data_s[-1] > 0 else math.inf
    c, g, h, res = state
    return _Fit(u, eps, cov, null, condition, c, dc, g, h, res, s2, dof)


def identify_vibration(loop: Loop, data: VibrationData, *,
                       parameters: Sequence[str] = DEFAULT_PARAMETERS,
                       options: DigitalOptions | None = None) -> VibrationIdentification:
    """Separate the misalignment from the loop's own coupling (module docstring).

    Parameters
    ----------
    loop : Loop
        The model: its **nominal** set is what is known (D, O, Kc and Gc were built from
        it); the plant is never read (the fit starts from plant = nominal).
    data : VibrationData
        Measured or virtual tones (:func:`run_vibration_table`,
        :func:`read_vibration_csv`).
    parameters : sequence of str
        Plant parameters freed in the physical description (:mod:`mesg.ident.parameters`
        names; relative errors). May be empty with two mountings.
    options : DigitalOptions, optional
        The DSP's discretisation (noise is not used).

    Returns
    -------
    VibrationIdentification

    Raises
    ------
    IdentificationError
        The runs cannot separate the misalignment: too few real data for the unknowns,
        or a combination of the misalignment with the loop's parameters has no effect
        at the frequencies given (named), or no degrees of freedom left to estimate the
        noise without uncertainties.
    """
    require_instance("identify_vibration", "loop", loop, Loop, "a mesg.Loop")
    require_instance("identify_vibration", "data", data, VibrationData,
                     "a mesg.ident.vibration.VibrationData")
    if options is not None:
        require_instance("identify_vibration", "options", options, DigitalOptions,
                         "a mesg.digital.DigitalOptions or None")
    names = check_names(parameters, loop.nominal) if len(parameters) else ()
    model = replace(loop, plant=loop.nominal)
    f, r = data.frequency_hz, data.ratio
    s = np.asarray(data.mountings, dtype=float)
    m, n = r.shape
    p = len(names)
    sigma = data.ratio_sigma
    absolute = sigma is not None
    weight = 1.0 / sigma if absolute else np.ones_like(r.real)
    reversal = m == 2
    n_real = 2 * m * n
    labels = [*names, "misalignment (in phase)", "misalignment (quadrature)"]
    setup = (f"{'both mountings' if reversal else 'one mounting'} at {n} frequenc"
             f"{'y' if n == 1 else 'ies'}")
    if not reversal and n_real < p + 2:
        raise IdentificationError(
            f"identify_vibration: {setup}: {n_real} real data for {p + 2} unknowns "
            f"(misalignment re/im{''.join(', ' + x for x in names)}): the loop's coupling "
            "and the misalignment cannot be separated; add frequencies or a reversed "
            "mounting")
    model_c = _ratios(model, f, options)[0]
    fit = (_physical_fit(model, names, f, r, weight, s, options, absolute)
           if p or not reversal else None)
    unseparated: list[str] = []
    if fit is not None:
        for v in fit.null:
            if not reversal and np.max(np.abs(v[p:])) > _NULL_SHARE:
                raise IdentificationError(
                    f"identify_vibration: {setup}: the combination "
                    f"'{_combination(v, labels)}' has no effect on the data: the loop's "
                    "coupling and the misalignment cannot be separated; add lower "
                    "frequencies or a reversed mounting")
            unseparated.append(_combination(v, labels))
        fit_dof = fit.dof
        fit_chi2 = float(np.sum(np.abs(fit.res) ** 2))
        if not absolute and fit_dof < 1 and not reversal:
            raise IdentificationError(
                f"identify_vibration: {setup}: {n_real} real data for {p + 2} unknowns "
                "leave no degrees of freedom to estimate the noise; give uncertainties "
                "or more frequencies")
        fcov = fit.cov
        g, h = fit.g, fit.h
    else:
        _, g, h = _ratios(model, f, options)
        fcov, fit_dof = np.zeros((2, 2)), 0
    a = g[None, :] - r * h[None, :]
    if reversal:  # model-free: r_mk = c_k + s_m eps a_mk, a complex linear LS
        A = np.zeros((m * n, n + 1), complex)
        for j in range(m):
            A[j * n:(j + 1) * n, :n] = np.eye(n)
            A[j * n:(j + 1) * n, n] = s[j] * a[j]
        w = weight.ravel()
        sol = np.linalg.lstsq(w[:, None] * A, w * r.ravel(), rcond=None)[0]
        # h, the y channel's own coupling, moves with the x channel's: once more with
        # h + (c - c_model) (exact for an isotropic loop, where h = c)
        c_ref = model_c if fit is None else fit.c
        a = g[None, :] - r * (h + sol[:n] - c_ref)[None, :]
        for j in range(m):
            A[j * n:(j + 1) * n, n] = s[j] * a[j]
        sol = np.linalg.lstsq(w[:, None] * A, w * r.ravel(), rcond=None)[0]
        chi2 = float(np.sum(np.abs(w * (r.ravel() - A @ sol)) ** 2))
        dof = 2 * (m * n - n - 1)
        if not absolute and dof < 1:
            raise IdentificationError(f"identify_vibration: {setup}: no degrees of freedom "
                                      "left to estimate the noise; give uncertainties or "
                                      "more frequencies")
        wa = w[:, None] * A
        var = np.real(np.diag(np.linalg.inv(wa.conj().T @ wa)))
        # per real component (circular): with sigmas (the rms of |error| of a complex
        # value) half the complex variance; without, the residual's variance per real
        # component, chi2 / dof (dof counts real components)
        var = var * (0.5 if absolute else chi2 / dof)
        coupling, eps = sol[:n], complex(sol[n])
        eps_cov = np.eye(2) * var[n]
        c_cov = [np.eye(2) * v for v in var[:n]]
    else:
        coupling, eps, dof, chi2 = fit.c, fit.eps, fit_dof, fit_chi2
        eps_cov = fcov[-2:, -2:]
        j2 = np.stack([fit.dc.real, fit.dc.imag], axis=1)  # (n, 2, p)
        c_cov = [j2[i] @ fcov[:p, :p] @ j2[i].T for i in range(n)]
    k = _quantile(dof, absolute)
    errors, intervals = np.full(p, math.nan), np.full((p, 2), math.nan)
    if p:
        k_fit = _quantile(fit_dof, absolute) if fit_dof > 0 else k
        pcov = fcov[:p, :p]
        lam, vec = np.linalg.eigh(pcov)
        wide = [vec[:, i] for i in range(p) if k_fit * math.sqrt(max(lam[i], 0)) > _WIDE]
        for v in wide:
            unseparated.append(_combination(v, names))
        blind = [v[:p] / (np.linalg.norm(v[:p]) or 1.0) for v in fit.null] + wide
        for j in range(p):
            if any(abs(v[j]) > _NULL_SHARE for v in blind):
                continue
            half = k_fit * math.sqrt(max(pcov[j, j], 0.0))
            errors[j] = math.expm1(fit.u[j])
            intervals[j] = (math.expm1(fit.u[j] - half), math.expm1(fit.u[j] + half))
    eps_db, eps_db_iv = _db_interval(eps, eps_cov, k)
    halfwidth = np.array([k * math.sqrt(max(np.linalg.eigvalsh(v)[-1], 0.0)) for v in c_cov])
    c_db_iv = np.array([_db_interval(z, v, k)[1] for z, v in zip(coupling, c_cov,
                                                                 strict=True)])
    unseparated = list(dict.fromkeys(unseparated))
    row = data.mountings.index(1) if 1 in data.mountings else 0
    return VibrationIdentification(
        frequency_hz=f, mountings=data.mountings, method="reversal" if reversal else "model",
        misalignment=eps,
        misalignment_halfwidth=(k * math.sqrt(eps_cov[0, 0]), k * math.sqrt(eps_cov[1, 1])),
        misalignment_db=eps_db, misalignment_db_interval=eps_db_iv,
        misalignment_phase_deg=math.degrees(math.atan2(eps.imag, eps.real)),
        coupling=np.asarray(coupling), coupling_halfwidth=halfwidth,
        coupling_db_interval=c_db_iv, misalignment_term=eps * a[row],
        model_coupling=model_c, fitted_coupling=model_c if fit is None else fit.c,
        parameters=names, parameter_errors=errors, parameter_intervals=intervals,
        fitted_misalignment=eps if fit is None else fit.eps,
        unseparated=tuple(unseparated),
        condition_number=1.0 if fit is None else fit.condition, dof=int(dof),
        chi2_per_dof=chi2 / dof if dof > 0 else math.nan,
        sigma_from="uncertainties" if absolute else "residuals",
        verdict=_verdict(reversal, eps_db_iv, unseparated, setup))


def _db_interval(z: complex, cov2: np.ndarray, k: float) -> tuple[float, tuple[float, float]]:
    """20 log10 |z| and the 95 % interval of |z| along z's direction."""
    mag = abs(z)
    if mag == 0:
        return -math.inf, (-math.inf, math.inf)
    d = np.array([z.real, z.imag]) / mag
    half = k * math.sqrt(max(float(d @ cov2 @ d), 0.0))
    low = 20 * math.log10(mag - half) if mag > half else -math.inf
    return 20 * math.log10(mag), (low, 20 * math.log10(mag + half))


def _verdict(reversal: bool, eps_iv, unseparated, setup: str) -> str:
    how = ("separated by reversal (sum and difference of the two mountings: model-free)"
           if reversal else "separated through the model's shapes only (one mounting: a "
           "flat in-phase coupling the model lacks would read as misalignment; remount "
           "reversed to check)")
    text = f"{setup}: misalignment {how}"
    if not math.isfinite(eps_iv[0]):
        text += "; its interval includes 0 (not resolved above the noise)"
    if unseparated:
        text += "; cannot separate " + "; ".join(unseparated)
    return text
