"""The figure of a stability map (:class:`mesg.robustness.StabilityMap`)."""

from __future__ import annotations

import numpy as np

from mesg.io.atomic import write_atomic
from mesg.robustness import StabilityMap


def write_map_png(result: StabilityMap, path: str, title: str) -> None:
    """Draw the smallest pole damping ratio over the map's two dimensions, the unstable
    region hatched and the stability boundary (damping 0) drawn, and write a PNG
    atomically."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x, y = (100.0 * (f - 1.0) for f in result.factors)
    figure, axes = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    levels = np.linspace(min(-0.05, float(np.min(result.damping))),
                         max(0.05, float(np.max(result.damping))), 25)
    mesh = axes.contourf(x, y, result.damping, levels=levels, cmap="RdYlGn")
    figure.colorbar(mesh, ax=axes, label="smallest pole damping ratio")
    if np.min(result.damping) < 0 < np.max(result.damping):
        axes.contour(x, y, result.damping, levels=[0.0], colors="k", linewidths=1.5)
        axes.contourf(x, y, result.damping, levels=[levels[0], 0.0], colors="none",
                      hatches=["//"])
    axes.plot([0], [0], "k+", markersize=12, label="nominal")
    axes.set_xlabel(f"{result.names[0]} error (%)")
    axes.set_ylabel(f"{result.names[1]} error (%)")
    unstable = np.mean(result.damping <= 0)
    axes.set_title(f"{title}\n{result.domain}: {100 * unstable:.0f} % of the map unstable "
                   "(hatched; black line: damping 0)", fontsize=9)
    axes.legend(loc="upper right", fontsize=8)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png")
    plt.close(figure)
    write_atomic(path, buffer.getvalue())
