"""Measured against model: the Bode figure of ``mesg sweep`` and ``mesg compare``, and
the suspension-stiffness figure of ``mesg sweep --test stiffness``.

Four panels share the frequency axis: magnitude (dB), phase (degrees, unwrapped), and
the error of each measured path against the model, in dB and in degrees (wrapped to
(-180, 180]). The model is a black line per path (solid, dashed, dotted, dash-dot), the
measurement coloured markers (one colour and shape per path), so the two never share a
colour. With an uncertainty, each point has error bars: the magnitude from
``|H| - u`` to ``|H| + u`` in dB (down to the panel's floor when ``u >= |H|``), the phase
``+-asin(u/|H|)`` (+-180 deg when ``u >= |H|``). Points whose uncertainty is comparable
to their value (:func:`mesg.bench.summaries.low_snr`) are hollow; points with the DAC
saturated are crossed in red, those with rotor contact marked with a plus; the error
panels are scaled to the points that are compared, and a point beyond them is drawn at
the edge as a triangle.

The phase is unwrapped along the model's curve, and each measured point is drawn on the
model's branch (within 180 deg of the model at its frequency): the two are unwrapped
the same way, and the vertical distance between them is the phase error.

Builders return a :class:`matplotlib.figure.Figure` (no pyplot); :func:`to_png` (from
:mod:`mesg.io.run_plot`) renders it with no date or version, so the same input gives
the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mesg.io.run_plot import wrapped_suptitle
from mesg.response import db

__all__ = ["ComparedPath", "comparison_figure", "model_branch_phase_deg",
           "stiffness_figure", "wrap_deg"]

_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:cyan", "tab:olive",
            "tab:pink", "tab:gray")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
_STYLES = ("-", "--", ":", "-.")
#: The model curves are drawn above the measured points (matplotlib's lines and
#: markers default to 2).
MODEL_ZORDER = 3
#: Above this many measured points, the markers are drawn small, thin and half
#: transparent, so that the model line stays visible through them.
DENSE_POINTS = 200


def _marker_size(points: int, index: int, paths: int) -> tuple[float, float, float]:
    """Marker size, edge width and opacity of path ``index`` of ``paths`` with
    ``points`` measured points: each path's markers are smaller than the one drawn
    before it, so that a later path, drawn on top, leaves the earlier one visible
    around it."""
    dense = points > DENSE_POINTS
    base = 2.5 if dense else 4.0
    shrink = 1.0 - 0.45 * index / max(paths - 1, 1)
    return base * (1.0 + 0.6 * (paths > 1)) * shrink, 0.5 if dense else 1.0, \
        0.6 if dense else 1.0


@dataclass(frozen=True)
class ComparedPath:
    """One measured path and the model's.

    Attributes
    ----------
    label : str
        E.g. ``excite_x→pos_y``.
    frequency_hz : ndarray
        The measured points.
    measured : ndarray of complex
        NaN where not measured (after a lost rotor).
    model_at_points : ndarray of complex
        The model at ``frequency_hz``.
    model_frequency_hz, model : ndarray
        The model's curve (a denser grid, or the same points).
    uncertainty : ndarray or None
        95 % half-width of each measured value (absolute).
    low_snr : ndarray of bool or None
        Points whose uncertainty is comparable to the value (hollow, left out).
    """

    label: str
    frequency_hz: np.ndarray
    measured: np.ndarray
    model_at_points: np.ndarray
    model_frequency_hz: np.ndarray
    model: np.ndarray
    uncertainty: np.ndarray | None = None
    low_snr: np.ndarray | None = None


def wrap_deg(values: np.ndarray) -> np.ndarray:
    """Degrees wrapped to (-180, 180]."""
    return -((180.0 - np.asarray(values, dtype=float)) % 360.0 - 180.0)


def _unwrapped_deg(values: np.ndarray) -> np.ndarray:
    phase = np.angle(values)
    finite = np.isfinite(phase)
    out = np.full(phase.shape, np.nan)
    out[finite] = np.degrees(np.unwrap(phase[finite]))
    return out


def model_branch_phase_deg(frequency_hz: np.ndarray, measured: np.ndarray,
                           model_at_points: np.ndarray, model_frequency_hz: np.ndarray,
                           model: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The model's unwrapped phase at the measured points and the measured phase on the
    model's branch, degrees.

    The model's phase is unwrapped along its curve (``model_frequency_hz``, increasing)
    and interpolated (in log frequency) at the measured points to choose the branch of
    the exact ``angle(model_at_points)``; the measured phase is that plus the wrapped
    error ``angle(measured / model_at_points)`` while that error stays clear of ±180°
    (within 150°). A measurement further from the model (another system, a wrong path)
    would jump by 360° wherever its error crosses ±180°, a step the data do not have:
    it is unwrapped along its own points instead, on the branch nearest the model's.
    """
    curve = _unwrapped_deg(model)
    f = np.asarray(frequency_hz, dtype=float)
    ok = np.isfinite(curve)
    exact = np.degrees(np.angle(model_at_points))
    guess = np.interp(np.log(f), np.log(np.asarray(model_frequency_hz)[ok]), curve[ok]) \
        if ok.any() else exact
    at_points = exact + 360.0 * np.round((guess - exact) / 360.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        error = wrap_deg(np.degrees(np.angle(measured / model_at_points)))
    finite = np.isfinite(error)
    if not np.any(np.abs(error[finite]) > 150.0):
        return at_points, at_points + error
    own = _unwrapped_deg(np.asarray(measured))
    both = finite & np.isfinite(own)
    shift = 360.0 * np.round(np.median(at_points[both] - own[both]) / 360.0) if both.any() \
        else 0.0
    return at_points, own + shift


def _bars(values: np.ndarray, u: np.ndarray | None, floor: float):
    """Magnitude (dB) error bars below and above, clipped at ``floor`` dB; phase bars."""
    mag = np.abs(values)
    if u is None:
        return None, None
    with np.errstate(divide="ignore", invalid="ignore"):
        upper = db(mag + u) - db(mag)
        low_value = np.where(u < mag, db(np.maximum(mag - u, 1e-300)), -np.inf)
        lower = db(mag) - np.maximum(low_value, floor)
        phase = np.where(u < mag, np.degrees(np.arcsin(np.minimum(u / mag, 1.0))), 180.0)
    return (np.nan_to_num(np.maximum(lower, 0.0)), np.nan_to_num(upper)), \
        np.nan_to_num(phase, nan=180.0)


def _span(values: list[np.ndarray], pad: float, least: float) -> tuple[float, float] | None:
    finite = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.array([])
    if not finite.size:
        return None
    lo, hi = float(finite.min()), float(finite.max())
    if hi - lo < least:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - least / 2, mid + least / 2
    margin = pad * (hi - lo)
    return lo - margin, hi + margin


def _edge(ax, f, values, limits, colour, marker_up="^", marker_down="v") -> None:
    """Points beyond ``limits`` drawn on the edge as hollow triangles."""
    lo, hi = limits
    above, below = values > hi, values < lo
    for mask, y, marker in ((above, hi, marker_up), (below, lo, marker_down)):
        if mask.any():
            ax.plot(f[mask], np.full(int(mask.sum()), y), marker, ms=5, mfc="none",
                    color=colour, clip_on=False)


def comparison_figure(paths: list[ComparedPath], title: str, *,
                      saturated: np.ndarray | None = None,
                      contact: np.ndarray | None = None, lost_hz: float | None = None):
    """The measured-vs-model figure of ``paths`` (see the module docstring).

    Parameters
    ----------
    paths : list of ComparedPath
        All on the same measured frequencies.
    title : str
    saturated, contact : ndarray of bool, optional
        Per measured point: the DAC saturated, the rotor touched (marked, left out of
        the error panels' scale).
    lost_hz : float, optional
        Where a sweep lost the rotor: a vertical line on every panel (no point measured
        from there).

    Returns
    -------
    matplotlib.figure.Figure
        Four axes: magnitude, phase, error (dB), error (deg).
    """
    from matplotlib.colors import to_rgb
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 10))
    mag, phase, err_db, err_deg = figure.subplots(
        4, 1, sharex=True, gridspec_kw={"height_ratios": [3, 3, 1.6, 1.6]})
    f = np.asarray(paths[0].frequency_hz, dtype=float)
    n = f.size
    saturated = np.zeros(n, bool) if saturated is None else np.asarray(saturated, bool)
    contact = np.zeros(n, bool) if contact is None else np.asarray(contact, bool)
    floor_values = [db(p.model) for p in paths] + [db(p.measured) for p in paths]
    magnitude_span = _span(floor_values, 0.08, 1.0)
    floor = magnitude_span[0] if magnitude_span is not None else -300.0
    compared_db, compared_deg, all_db, all_deg = [], [], [], []
    for i, p in enumerate(paths):
        colour, marker = _COLOURS[i % len(_COLOURS)], _MARKERS[i % len(_MARKERS)]
        style = _STYLES[i % len(_STYLES)]
        noisy = np.zeros(n, bool) if p.low_snr is None else np.asarray(p.low_snr, bool)
        measured_ok = np.isfinite(p.measured)
        mag_bars, phase_bars = _bars(p.measured, p.uncertainty, floor)
        model_phase, measured_phase = model_branch_phase_deg(
            f, p.measured, p.model_at_points, p.model_frequency_hz, p.model)
        model_curve_phase = _unwrapped_deg(p.model)
        # keep the curve on the branch chosen at the points
        if np.any(np.isfinite(model_phase)):
            j = int(np.flatnonzero(np.isfinite(model_phase))[0])
            at = np.interp(np.log(f[j]), np.log(p.model_frequency_hz), model_curve_phase)
            model_curve_phase = model_curve_phase + 360.0 * np.round(
                (model_phase[j] - at) / 360.0)
        # the model above the measured points, so that dense data cannot hide it
        mag.semilogx(p.model_frequency_hz, db(p.model), color="k", ls=style, lw=1.1,
                     label=f"model {p.label}", zorder=MODEL_ZORDER)
        phase.semilogx(p.model_frequency_hz, model_curve_phase, color="k", ls=style, lw=1.1,
                       zorder=MODEL_ZORDER)
        with np.errstate(divide="ignore", invalid="ignore"):
            e_db = db(p.measured / p.model_at_points)
        e_deg = measured_phase - model_phase
        ms, mew, alpha = _marker_size(n, i, len(paths))
        for mask, hollow, suffix in ((measured_ok & ~noisy, False, ""),
                                     (measured_ok & noisy, True, " (SNR too low)")):
            if not mask.any():
                continue
            face = "white" if hollow else colour
            kw = dict(fmt=marker, ms=ms, mew=mew, color=colour, mfc=face, mec=colour,
                      elinewidth=0.7 if n <= DENSE_POINTS else 0.4, capsize=0, ls="none",
                      ecolor=colour, alpha=alpha)
            if hollow:
                kw["ecolor"] = (*to_rgb(colour), 0.35)
            mag.errorbar(f[mask], db(p.measured[mask]),
                         yerr=None if mag_bars is None else
                         np.vstack([mag_bars[0][mask], mag_bars[1][mask]]),
                         label=f"measured {p.label}{suffix}", **kw)
            pb = None if phase_bars is None else phase_bars[mask]
            phase.errorbar(f[mask], measured_phase[mask], yerr=pb, **kw)
            err_db.errorbar(f[mask], e_db[mask], yerr=None if mag_bars is None else
                            np.vstack([mag_bars[0][mask], mag_bars[1][mask]]),
                            label=f"{p.label}{suffix}", **kw)
            err_deg.errorbar(f[mask], e_deg[mask], yerr=pb, **kw)
        used = measured_ok & ~noisy & ~saturated & ~contact
        compared_db.append(e_db[used])
        compared_deg.append(e_deg[used])
        all_db.append(e_db[measured_ok])
        all_deg.append(e_deg[measured_ok])
    # flags on the magnitude panel, at the first path's points
    first = paths[0]
    for mask, style, label in ((saturated, dict(marker="x", color="red", ms=7, mew=1.2),
                                "DAC saturated (left out)"),
                               (contact, dict(marker="+", color="magenta", ms=8, mew=1.2),
                                "rotor contact (left out)")):
        mask = mask & np.isfinite(first.measured)
        if mask.any():
            for p in paths:
                mag.plot(f[mask], db(p.measured[mask]), ls="none",
                         label=label if p is first else None, **style)
    if magnitude_span is not None:
        mag.set_ylim(*magnitude_span)
    if lost_hz is not None:
        for ax in (mag, phase, err_db, err_deg):
            ax.axvline(lost_hz, color="darkred", ls="--", lw=1.0,
                       label="rotor lost: not measured from here" if ax is mag else None)
    # error panels: scaled to the compared points (all points when none is compared)
    for ax, values, every, least, unit in ((err_db, compared_db, all_db, 0.2, "dB"),
                                           (err_deg, compared_deg, all_deg, 2.0, "deg")):
        ax.axhline(0.0, color="k", lw=0.8)
        if not any(v[np.isfinite(v)].size for v in values):
            values = every
        span = _span([*values, np.zeros(1)], 0.15, least)   # 0 (no error) always shown
        if span is not None:
            if unit == "deg":
                span = (max(span[0], -185.0), min(span[1], 185.0))
            ax.set_ylim(*span)
            for i, p in enumerate(paths):
                with np.errstate(divide="ignore", invalid="ignore"):
                    e = db(p.measured / p.model_at_points) if unit == "dB" else \
                        wrap_deg(np.degrees(np.angle(p.measured / p.model_at_points)))
                _edge(ax, f, np.where(np.isfinite(e), e, np.nan), span,
                      _COLOURS[i % len(_COLOURS)])
    mag.set_ylabel("magnitude (dB)")
    phase.set_ylabel("phase (deg, unwrapped)")
    err_db.set_ylabel("error (dB)")
    err_deg.set_ylabel("error (deg)")
    err_deg.set_xlabel("frequency (Hz)")
    for ax in (mag, phase, err_db, err_deg):
        ax.grid(True, which="both", alpha=0.25)
    mag.legend(fontsize=7, ncol=2 if len(paths) > 1 else 1, loc="best")
    if len(paths) > 1:  # which series is which, where they overlap
        err_db.legend(fontsize=7, ncol=min(len(paths), 4), loc="best")
    if any(p.uncertainty is not None for p in paths):
        err_db.set_title("error bars: 95 % uncertainty; hollow: uncertainty >= 50 % of "
                         "the value (left out of the error); triangles: beyond the panel",
                         fontsize=7)
    wrapped_suptitle(figure, title, fontsize=10)
    figure.tight_layout()
    return figure


def stiffness_figure(estimate, title: str):
    """Suspension stiffness against frequency: the measured one with its uncertainty
    (hollow where it is comparable to the value), the model's as a line.

    Parameters
    ----------
    estimate : mesg.bench.summaries.StiffnessEstimate
    title : str

    Returns
    -------
    matplotlib.figure.Figure
        One axis, log-log, N m/rad.
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 5))
    ax = figure.subplots(1, 1)
    f = estimate.frequency_hz
    s = estimate.stiffness
    u = estimate.uncertainty
    ok = np.isfinite(s)
    if estimate.model is not None:
        ax.loglog(estimate.model_frequency_hz, estimate.model, color="k", lw=1.1,
                  label="digital model")
    positive = s[ok & (s > 0)]
    top = float(np.max(positive)) if positive.size else 1.0
    bottom = float(np.min(positive)) if positive.size else 1e-12
    if estimate.model is not None:
        finite = estimate.model[np.isfinite(estimate.model) & (estimate.model > 0)]
        if finite.size:
            top, bottom = max(top, float(finite.max())), min(bottom, float(finite.min()))
    floor = bottom / 3.0
    for mask, hollow, label in ((ok & ~estimate.low_snr, False, "measured"),
                                (ok & estimate.low_snr, True,
                                 "measured, uncertainty >= 50 % (not determined)")):
        if not mask.any():
            continue
        lower = np.where(np.isfinite(u[mask]) & (u[mask] < s[mask]), u[mask],
                         s[mask] - floor)
        upper = np.where(np.isfinite(u[mask]), u[mask], 3.0 * top)
        ax.errorbar(f[mask], s[mask], yerr=np.vstack([np.maximum(lower, 0.0), upper]),
                    fmt="o", ms=4, color="tab:blue", mfc="white" if hollow else "tab:blue",
                    elinewidth=0.7, ls="none", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_ylim(floor, 3.0 * top)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("suspension stiffness (N m/rad)")
    ax.grid(True, which="both", alpha=0.25)
    ax.legend(fontsize=8)
    ax.set_title("S = |Ks Kv drive/(pos - excite) - (1 - k) Kn|; error bars: from the "
                 "channels' 95 % uncertainty", fontsize=8)
    wrapped_suptitle(figure, title, fontsize=10)
    figure.tight_layout()
    return figure
