"""The figure of an identification: each measured path against the fitted model and the
start, magnitude over phase, one column per path (at most :data:`MAX_COLUMNS`; the rest
are in the printed misfits)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mesg.ident.experiments import Experiment

MAX_COLUMNS = 6


def _unwrapped_deg(values: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(np.angle(values)))


def identification_figure(experiments: Sequence[Experiment], fitted: Sequence[np.ndarray],
                          started: Sequence[np.ndarray], title: str):
    """Data (markers), fitted model (line) and start (dashed) of every measured path.

    Parameters
    ----------
    experiments : sequence of Experiment
    fitted, started : sequence of ndarray
        Per experiment, the model at the estimate and at the start (the shape of its
        ``data``).
    title : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    columns = [(e, k, fit[:, k], start[:, k])
               for e, fit, start in zip(experiments, fitted, started, strict=True)
               for k in range(len(e.paths))][:MAX_COLUMNS]
    figure = Figure(figsize=(3.6 * len(columns) + 0.8, 6.4), layout="constrained")
    axes = figure.subplots(2, len(columns), sharex="col", squeeze=False)
    for column, (e, k, fit, start) in enumerate(columns):
        mag, phase = axes[0, column], axes[1, column]
        f = e.frequency_hz
        source, output = e.paths[k]
        data = e.data[:, k]
        mag.semilogx(f, 20 * np.log10(np.abs(data)), "o", ms=3.5, color="C0",
                     label="measured")
        mag.semilogx(f, 20 * np.log10(np.abs(fit)), "-", color="k", lw=1.2,
                     label="fitted model")
        mag.semilogx(f, 20 * np.log10(np.abs(start)), "--", color="C3", lw=1.0,
                     label="start")
        # the model's phase unwrapped from the data's first point, so that the three
        # curves share one branch
        base = _unwrapped_deg(data)
        for values, style, color in ((data, "o", "C0"), (fit, "-", "k"), (start, "--", "C3")):
            curve = _unwrapped_deg(values)
            curve += 360.0 * np.round((base[0] - curve[0]) / 360.0)
            phase.semilogx(f, curve, style, ms=3.5 if style == "o" else 0,
                           color=color, lw=1.0 if style != "o" else 0)
        mag.set_title(f"{e.name}\n{e.test}: {source}→{output}", fontsize=9)
        mag.set_ylabel("magnitude, dB")
        phase.set_ylabel("phase, deg")
        phase.set_xlabel("frequency (Hz)")
        for ax in (mag, phase):
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="best")
    figure.suptitle(title, fontsize=10)
    return figure


def retune_figure(result, title: str):
    """The couplings of each design of a :class:`mesg.ident.retune.RetuneResult`:
    position coupling, D's position attenuation and O's residual, against frequency.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    figure = Figure(figsize=(8, 9), layout="constrained")
    axes = figure.subplots(3, 1, sharex=True)
    panels = (("position_coupling_db", "position coupling, dB\npos_y / pos_x"),
              ("position_attenuation_db", "attenuation by D, dB\npos_y without D / with D "
                                          "(Figs. 6, 12)"),
              ("outer_residual_db", "outer residual, dB\nrate_out_x / rate_out_y"))
    styles = {"before": ("C3", "--", 1.2), "after": ("C0", "-", 2.4),
              "exact": ("k", ":", 1.4)}
    for ax, (quantity, label) in zip(axes, panels, strict=True):
        for design in result.designs:
            color, style, width = styles[design.label]
            flag = "" if design.stable else " (UNSTABLE LOOP: not measured)"
            ax.semilogx(result.frequency_hz, getattr(design, quantity), style, color=color,
                        lw=width, marker="o", ms=3,
                        label=f"{design.label}{flag}")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8, title="DSP built from", title_fontsize=8)
    axes[-1].set_xlabel("frequency (Hz)")
    figure.suptitle(title, fontsize=10)
    return figure
