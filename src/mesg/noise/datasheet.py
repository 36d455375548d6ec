"""The gyro's figures of merit in one table, in the units a datasheet carries.

:func:`datasheet` gathers, for one loop and one noise model:

* from the noise analysis (:func:`mesg.noise.analysis.analyse_noise`): the angle random
  walk (deg/sqrt(h)), bias instability (deg/h), rate random walk (deg/h/sqrt(h)) of each
  axis, from the IEEE 952 fit of the simulated record with 95 % bootstrap intervals, and
  the same coefficients of the exact analytic Allan deviation beside them; the
  rate-noise density at 1 Hz (deg/h/sqrt(Hz), analytic); the resolution, defined as the
  Allan deviation at 1 s averaging (the 1-sigma rate change distinguishable in 1 s);
* from the exact digital rate response (:mod:`mesg.noise.merit`): the scale factor, the
  -3 dB bandwidth of both axes, the phase at 10/50/100 Hz, the cross-axis coupling;
* from the turntable (:func:`mesg.bench.procedures.turntable`, the simulated DSP): the
  scale factor's nonlinearity (% of full scale), asymmetry (%) and the measuring range.

Each row says where its number came from; numbers of a loop that is not stable in the
domain that produced them carry the verdict (a datasheet of an unstable loop is refused
upstream unless asked for).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mesg.digital.model import DigitalOptions
from mesg.guard import DIGITAL
from mesg.loop.config import Loop
from mesg.noise.analysis import NoiseAnalysis
from mesg.noise.merit import PHASE_AT_HZ, RateResponse
from mesg.noise.propagate import SENSING

#: IEEE 952 coefficient (rate in deg/h) -> datasheet unit.
CONVERSIONS = {"N": (1 / 60.0, "deg/sqrt(h)", "angle random walk"),
               "B": (1.0, "deg/h", "bias instability (IEEE 952 B)"),
               "K": (60.0, "deg/h/sqrt(h)", "rate random walk")}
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
        The 95 % interval where there is one.
    analytic : float or None
        The exact analytic value beside a simulated one.
    source : str
        ``simulation``, ``analytic``, ``frf`` or ``turntable``.
    note : str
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
        for term, (scale, unit, label) in CONVERSIONS.items():
            analytic = analysis.analytic_fit[a].get(term)
            analytic = None if analytic is None or not math.isfinite(analytic) \
                else analytic * scale
            if analysis.run is None:
                rows.append(Row(f"{_key(term)}_{axis}", f"{label}, {axis}", unit, analytic,
                                source="analytic"))
                continue
            value, lower, upper, determined = analysis.run_fit[a].value(term)
            rows.append(Row(f"{_key(term)}_{axis}", f"{label}, {axis}", unit,
                            value * scale if determined else None, lower * scale,
                            upper * scale, analytic, "simulation",
                            "" if determined else "not determined by the record: upper "
                            "bound"))
        rows.append(Row(f"noise_density_1hz_{axis}", f"rate-noise density at "
                        f"{digital.frequency_hz[at_1hz]:.3g} Hz, {axis}", "deg/h/sqrt(Hz)",
                        float(density[a]), source="analytic", note="one-sided"))
        if analysis.run is not None:
            adev = analysis.run_adev[a]
            i = int(np.argmin(np.abs(np.log(adev.tau_s))))
            rows.append(Row(f"resolution_{axis}", f"resolution (Allan deviation at "
                            f"{adev.tau_s[i]:.3g} s), {axis}", "deg/h",
                            float(adev.adev[i]), float(adev.lower[i]), float(adev.upper[i]),
                            float(analysis.analytic_adev[i, a]), "simulation",
                            f"{adev.confidence:.3g} interval"))
    return rows


def _key(term: str) -> str:
    return {"N": "arw", "B": "bias_instability", "K": "rrw"}[term]


def response_rows(response: RateResponse) -> list[Row]:
    """Scale factor, bandwidth and phase per axis, and the coupling."""
    rows = []
    for a, axis in enumerate("xy"):
        rows.append(Row(f"scale_factor_{axis}", f"scale factor, {axis}", "mV/(deg/s)",
                        float(response.scale_factor_mv_per_dps[a]), source="frf",
                        note="at 1 Hz"))
        bounded = bool(response.bandwidth_bounded[a])
        rows.append(Row(f"bandwidth_{axis}", f"-3 dB bandwidth, {axis}", "Hz",
                        float(response.bandwidth_hz[a]), source="frf",
                        note=("above the search's top: a lower bound" if bounded else
                              f"peak {response.peak_db[a]:.2f} dB below it")))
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
