"""The gyro's figures of merit in one table, in the units a datasheet carries.

:func:`datasheet` gathers, for one loop and one noise model:

* from the noise analysis (:func:`mesg.noise.analysis.analyse_noise`): the angle random
  walk (deg/sqrt(h)), bias instability (deg/h), rate random walk (deg/h/sqrt(h)) of each
  axis, from the IEEE 952 fit of the simulated record with its bootstrap intervals (95 %),
  and the same coefficients of the exact analytic Allan deviation beside them; the
  rate-noise density at 1 Hz (deg/h/sqrt(Hz), analytic); the resolution, defined as the
  Allan deviation at 1 s averaging (the 1-sigma rate change distinguishable in 1 s), with
  its chi-square interval (68.3 %);
* from the exact digital rate response (:mod:`mesg.noise.merit`): the scale factor, the
  -3 dB bandwidth of both axes (where the response stays below -3 dB), the peak below it,
  every narrow notch below it (centre, depth, -3 dB width; the nutation named), the phase
  at 10/50/100 Hz, the cross-axis coupling;
* from the turntable (:func:`mesg.bench.procedures.turntable`, the simulated DSP): the
  scale factor's nonlinearity (% of full scale), asymmetry (%) and the measuring range.

Each row says where its number came from, and each interval its own coverage
(:attr:`Row.coverage`); numbers of a loop that is not stable in the domain that produced
them carry the verdict (a datasheet of an unstable loop is refused upstream unless asked
for). The units are IEEE Std 952's, spelled one way (:data:`IEEE952_UNITS`,
:data:`RATE_UNIT`, :data:`DENSITY_UNIT`) in every output: console, Markdown, JSON and
figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital.model import DigitalOptions
from mesg.guard import DIGITAL
from mesg.loop.config import Loop
from mesg.noise.analysis import NoiseAnalysis
from mesg.noise.merit import NOTCH_MAX_WIDTH, PHASE_AT_HZ, RateResponse
from mesg.noise.propagate import SENSING

#: The rate's unit (rates, Allan deviations, bias instability).
RATE_UNIT = "deg/h"
#: The rate noise's one-sided amplitude density.
DENSITY_UNIT = "deg/h/sqrt(Hz)"
#: IEEE 952 coefficient, fitted on a rate in deg/h against tau in s -> (factor to the
#: datasheet unit, that unit, name). (deg/h) s is an arcsecond; sqrt(s)/h = sqrt(h)/(60 h).
IEEE952_UNITS = {"Q": (1.0, "arcsec", "angle quantisation noise"),
                 "N": (1 / 60.0, "deg/sqrt(h)", "angle random walk"),
                 "B": (1.0, RATE_UNIT, "bias instability"),
                 "K": (60.0, "deg/h/sqrt(h)", "rate random walk"),
                 "R": (3600.0, "deg/h^2", "rate ramp")}
#: The coefficients a datasheet carries.
CONVERSIONS = {term: IEEE952_UNITS[term] for term in ("N", "B", "K")}
TURNTABLE_RATES_FRACTION = (-1.0, -0.5, -0.1, 0.1, 0.5, 1.0)


@dataclass(frozen=True)
class Row:
    """One figure of merit.

    Attributes
    ----------
    key : str
        Stable identifier (``arw_x``, ``bandwidth_y``...).
    label : str
    unit : str
    value : float or None
        None when not determined (``upper`` is then a bound).
    lower, upper : float or None
        The interval where there is one (lower 0 under a bound).
    analytic : float or None
        The exact analytic value beside a simulated one.
    source : str
        ``simulation``, ``analytic``, ``frf`` or ``turntable``.
    note : str
    coverage : float or None
        The interval's coverage probability (0.95 for the IEEE 952 bootstrap, 0.683 for
        the Allan deviation's chi-square bars); None without an interval.
    """

    key: str
    label: str
    unit: str
    value: float | None
    lower: float | None = None
    upper: float | None = None
    analytic: float | None = None
    source: str = "analytic"
    note: str = ""
    coverage: float | None = None


@dataclass(frozen=True)
class Datasheet:
    rows: tuple[Row, ...]
    response: RateResponse
    notes: tuple[str, ...]

    def row(self, key: str) -> Row:
        for r in self.rows:
            if r.key == key:
                return r
        raise KeyError(key)


def noise_rows(analysis: NoiseAnalysis) -> list[Row]:
    """ARW, B, RRW per axis (simulation with intervals and the analytic value), the
    analytic density at 1 Hz and the resolution."""
    rows = []
    digital = analysis.digital
    at_1hz = digital.index_at(1.0)
    density = digital.rate_asd_dph(digital.total)[at_1hz]
    for axis in "xy":
        a = SENSING[axis]   # the rate channel that reads the rate about this axis
        for term, (scale, unit, name) in CONVERSIONS.items():
            # the Allan deviation's floor is 0.664 B: say which B this is
            label = f"{name} (IEEE 952 B)" if term == "B" else name
            analytic = analysis.analytic_fit[a].get(term)
            analytic = None if analytic is None or not math.isfinite(analytic) \
                else analytic * scale
            if analysis.run is None:
                rows.append(Row(f"{_key(term)}_{axis}", f"{label}, {axis}", unit, analytic,
                                source="analytic"))
                continue
            fit = analysis.run_fit[a]
            value, lower, upper, determined = fit.value(term)
            rows.append(Row(f"{_key(term)}_{axis}", f"{label}, {axis}", unit,
                            value * scale if determined else None, lower * scale,
                            upper * scale, analytic, "simulation",
                            "bootstrap interval" if determined else
                            "not determined by the record: upper bound", fit.confidence))
        rows.append(Row(f"noise_density_1hz_{axis}", f"rate-noise density at "
                        f"{digital.frequency_hz[at_1hz]:.3g} Hz, {axis}", DENSITY_UNIT,
                        float(density[a]), source="analytic", note="one-sided"))
        if analysis.run is not None:
            adev = analysis.run_adev[a]
            i = int(np.argmin(np.abs(np.log(adev.tau_s))))
            rows.append(Row(f"resolution_{axis}", f"resolution (Allan deviation at "
                            f"{adev.tau_s[i]:.3g} s), {axis}", RATE_UNIT,
                            float(adev.adev[i]), float(adev.lower[i]), float(adev.upper[i]),
                            float(analysis.analytic_adev[i, a]), "simulation",
                            "chi-square interval (Greenhall's degrees of freedom)",
                            adev.confidence))
    return rows


def _key(term: str) -> str:
    return {"N": "arw", "B": "bias_instability", "K": "rrw"}[term]


def response_rows(response: RateResponse) -> list[Row]:
    """Scale factor, bandwidth, peak, notches and phase per axis, and the coupling."""
    rows = []
    for a, axis in enumerate("xy"):
        edges = response.edges[a]
        rows.append(Row(f"scale_factor_{axis}", f"scale factor, {axis}", "mV/(deg/s)",
                        float(response.scale_factor_mv_per_dps[a]), source="frf",
                        note="at 1 Hz"))
        rows.append(Row(f"bandwidth_{axis}", f"-3 dB bandwidth, {axis}", "Hz",
                        edges.bandwidth_hz, source="frf", note=_bandwidth_note(response, a)))
        rows.append(Row(f"peak_{axis}", f"response peak (re 1 Hz), {axis}", "dB",
                        edges.peak_db, source="frf",
                        note="the largest gain below the bandwidth" if edges.peak_db > 0
                        else "the response does not rise above its value at 1 Hz"))
        rows.append(Row(f"peak_frequency_{axis}", f"response peak frequency, {axis}", "Hz",
                        edges.peak_hz, source="frf"))
        rows += notch_rows(response, a)
        for f in PHASE_AT_HZ:
            rows.append(Row(f"phase_{f:g}hz_{axis}", f"phase at {f:g} Hz, {axis}", "deg",
                            float(response.phase_deg[f][a]), source="frf",
                            note="relative to 1 Hz" + (
                                "; the DSP's command leads the torque it makes by the "
                                "DAC's hold and delay" if response.domain == DIGITAL
                                else "")))
    rows.append(Row("cross_axis_coupling", "cross-axis coupling (worse axis)", "dB",
                    response.coupling_db, source="frf", note="at 1 Hz"))
    return rows


def _bandwidth_note(response: RateResponse, axis: int) -> str:
    edges = response.edges[axis]
    if edges.bounded:
        return f"above -3 dB still at the search's top ({response.top_hz:.4g} Hz): a lower bound"
    parts = [f"the response stays below -3 dB above it (to {response.top_hz:.4g} Hz)"]
    if edges.notches:
        count = len(edges.notches)
        parts.append(f"{count} notch{'es' if count > 1 else ''} below it (rows below)")
    for lower, upper in edges.regained:
        parts.append(f"back above -3 dB from {lower:.4g} to {upper:.4g} Hz after a dip "
                     f"wider than {100 * NOTCH_MAX_WIDTH:.3g} % of its frequency")
    return "; ".join(parts)


def notch_rows(response: RateResponse, axis: int) -> list[Row]:
    """Per notch below the bandwidth of one axis (0 x, 1 y): its centre, depth and -3 dB
    width, keys ``notch_<n>_<axis>``, ``notch_<n>_depth_<axis>``,
    ``notch_<n>_width_<axis>`` (n from 1, ascending in frequency)."""
    name = "xy"[axis]
    notches = response.edges[axis].notches
    rows = []
    for n, notch in enumerate(notches, start=1):
        title = "notch" if len(notches) == 1 else f"notch {n}"
        origin = (f"the free rotor's nutation frequency is {response.nutation_hz:.4g} Hz "
                  "(about H/Je)" if notch.origin == "nutation" else "")
        rows += [
            Row(f"notch_{n}_{name}", f"{title}"
                + (" (the nutation)" if notch.origin == "nutation" else "") + f", {name}",
                "Hz", notch.centre_hz, source="frf",
                note="the response's minimum" + (f"; {origin}" if origin else "")),
            Row(f"notch_{n}_depth_{name}", f"{title} depth (re 1 Hz), {name}", "dB",
                notch.depth_db, source="frf", note="the response at the notch's centre"),
            Row(f"notch_{n}_width_{name}", f"{title} width at -3 dB, {name}", "Hz",
                notch.width_hz, source="frf",
                note=f"from {notch.lower_hz:.5g} to {notch.upper_hz:.5g} Hz")]
    return rows


def turntable_rows(loop: Loop, options: DigitalOptions | None) -> list[Row]:
    """Nonlinearity, asymmetry and range from the simulated turntable (the DSP of
    ``options``, with the noise model's quantisers): rates at
    :data:`TURNTABLE_RATES_FRACTION` of 90 % of the static range Ka dac_limit Kv / H. The
    loop is linear below the DAC's limit, so its nonlinearity is the quantisers' and the
    DSP's rounding alone."""
    from mesg.bench.procedures import turntable

    e = loop.plant.electronics
    static = math.degrees(e.Ka[1] * e.dac_limit_v * e.Kv[1] / loop.plant.rotor.H)
    rates = 0.9 * static * np.array(TURNTABLE_RATES_FRACTION)
    result = turntable(loop, rates, options=options)
    return [Row("nonlinearity", "scale-factor nonlinearity", "% FS",
                result.nonlinearity_pct_fs, source="turntable",
                note=f"rates to +-{0.9 * static:.4g} deg/s"),
            Row("asymmetry", "scale-factor asymmetry", "%", result.asymmetry_pct,
                source="turntable"),
            Row("range", "measuring range", "deg/s", result.range_dps, source="turntable",
                note="largest constant rate without DAC saturation")]


def datasheet(loop: Loop, analysis: NoiseAnalysis, options: DigitalOptions | None = None,
              turntable: bool = True) -> Datasheet:
    """The table of :mod:`mesg.noise.datasheet`.

    Parameters
    ----------
    loop : Loop
    analysis : NoiseAnalysis
        Of the same loop.
    options : DigitalOptions, optional
        The DSP's method and prewarp.
    turntable : bool
        Run the turntable for the linearity rows (a few seconds of simulation).

    Returns
    -------
    Datasheet
    """
    from mesg.noise.run import run_options

    response = analysis.response
    rows = noise_rows(analysis) + response_rows(response)
    if turntable:
        rows += turntable_rows(loop, run_options(analysis.spec.noise, options))
    notes = []
    for name, steps in analysis.dither.items():
        if steps < 1.0:
            notes.append(f"the {name.upper()}'s quantisation is not dithered: the noise spans "
                         f"{steps:.2g} steps at its input (above 1 Hz); the additive "
                         "quantisation model does not hold and the loop sees a dead band")
    if not response.stability.stable:
        notes.append(f"the {response.stability.describe()}: its numbers are no steady state")
    if loop.options.formulation.value == "paper":
        notes.append("the paper formulation's rate response rises as lambda/s below "
                     "C/(2 pi Jz) (an artefact of the block form, DESIGN 1): its scale "
                     "factor at 1 Hz and its bandwidth are not the rigid rotor's")
    return Datasheet(tuple(rows), response, tuple(notes))
