"""The reproduction's figures as data: one renderer-neutral model per figure.

:mod:`mesg.figures.model` defines the model (panels, axes, curves, markers, reference
lines, the floating-point floor band) and the rules every figure shares (the floor, the
stability flags, the axis limits); :mod:`mesg.figures.curves` and
:mod:`mesg.figures.studies` build each figure's model from a
:class:`~mesg.reproduction.Reproduction`. The renderers only draw a model:
:mod:`mesg.plots` with matplotlib (PNG, SVG), :mod:`mesg.report.interactive` as
plotly.js specs (``report.html``); neither picks curves of its own.
"""

from __future__ import annotations

from collections.abc import Callable

from mesg.errors import NotFoundError
from mesg.figures import curves, studies
from mesg.figures.model import FigureModel
from mesg.reproduction import Reproduction

__all__ = ["FIGURES", "FIGURE_NAMES", "FigureModel", "figure_model"]

#: (name, model function) of every figure, in report order.
FIGURES: tuple[tuple[str, Callable[[Reproduction], FigureModel]], ...] = (
    ("fig4_rate_coupling", curves.fig4_rate_coupling),
    ("fig6_position_coupling", curves.fig6_position_coupling),
    ("fig8_outer_coupling", curves.fig8_outer_coupling),
    ("fig10_closed_loop", curves.fig10_closed_loop),
    ("fig11_stiffness", curves.fig11_stiffness),
    ("scale_factor", curves.scale_factor),
    ("pole_map", studies.pole_map),
    ("mismatch", studies.mismatch),
    ("digital_floor", studies.digital_floor),
    ("max_excitation", studies.max_excitation),
    ("robust_design", studies.robust_design),
)
FIGURE_NAMES = tuple(name for name, _ in FIGURES)


def figure_model(rep: Reproduction, name: str) -> FigureModel:
    """The model of figure ``name`` of ``rep``.

    Parameters
    ----------
    rep : Reproduction
    name : str
        One of :data:`FIGURE_NAMES`.

    Returns
    -------
    FigureModel

    Raises
    ------
    NotFoundError
        ``name`` is not a figure of the reproduction.
    """
    models = dict(FIGURES)
    if name not in models:
        raise NotFoundError(f"figure {name!r}: not a figure of the reproduction; figures: "
                            + ", ".join(FIGURE_NAMES))
    return models[name](rep)
