"""Write the reproduction folder."""

from __future__ import annotations

import html
import json
import math
from collections.abc import Callable
from concurrent.futures import Executor
from pathlib import Path

from mesg import __version__
from mesg.claims import FLOOR_DB, NOT_EVIDENCE, at_floor
from mesg.figures import FIGURE_NAMES
from mesg.io import strict_json, write_atomic
from mesg.io.atomic import OutputFolder
from mesg.report import interactive, page
from mesg.report.readings import INCONSISTENCIES, TITLES, defaults_text, readings
from mesg.report.workers import FORMATS, render_figures
from mesg.reproduction import Reproduction
from mesg.summary import params_summary

FILES = ("summary.json", "report.md", "report.html")


def _number(value: float | None) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return value


def _hypothesis(h) -> dict:
    return {"parameter": h.parameter, "relative_error": h.relative_error, "target": h.target,
            "attenuation_1hz_db": h.attenuation_1hz_db,
            "attenuation_10hz_db": h.attenuation_10hz_db, "stable": h.stable,
            "fits_10hz": h.fits_10hz, "fits_both": h.fits_both,
            "stability": [s.to_dict() for s in h.stability]}


def summary_document(rep: Reproduction) -> dict:
    """The content of ``summary.json``: every claim with the stability of its loops
    (``verdict``, ``evidence``, ``stability``), the mismatch study's hypotheses, the
    DSP variants' verdicts."""
    floor = rep.digital_floor
    return {
        "claims": [{**c.to_dict(), "seed_value": _number(c.seed_value),
                    "value": _number(c.value)} for c in rep.claims],
        "parameters": rep.params.to_mapping(),
        "controller": params_summary(rep.params, rep.params, rep.design)["controller"],
        "mismatch": [{"parameter": m.parameter, "at_seed_relative_error": m.at_seed,
                      "stable_minimum_db": _number(m.stable_minimum_db),
                      "hypotheses": [_hypothesis(h) for h in m.hypotheses]}
                     for m in rep.mismatch],
        "digital": {name: {"label": rep.digital_labels.get(name, name),
                           "prewarp_hz": None if options is None else options.prewarp_hz,
                           "method": None if options is None else options.method.value,
                           "stability": {key: s.to_dict()
                                         for key, s in floor.stability[name].items()}}
                    for name, options in floor.options.items()},
        "version": __version__,
    }


_LOOP_COLUMN = ("The loop column gives the stability of the loops each claim comes from, in "
                f"the domain that produced it; a claim from an unstable loop reads "
                f"'{NOT_EVIDENCE}': its value is kept, no conclusion is drawn from it. "
                "'—' marks a claim of the formulation alone.")


def _fmt(value: float | None, unit: str = "") -> str:
    if value is None or math.isnan(value):
        return "—"
    if unit == "dB" and at_floor(value):
        return f"{'≤ −' if value < 0 else '≥ '}{FLOOR_DB:.0f} (floor)"
    if unit == "dB" and abs(value) < 1e-9:  # an exact 0 dB up to rounding
        return "0"
    if value == 0:
        return "0"
    if abs(value) >= 1e4 or abs(value) < 1e-2:
        return f"{value:.4g}"
    return f"{value:.4g}" if abs(value) < 100 else f"{value:.1f}"


def claims_markdown_table(rep: Reproduction) -> str:
    """The claims as a Markdown table (also used in the README)."""
    rows = ["| id | seed | mesg | unit | model | loop | where | note |",
            "| --- | ---: | ---: | --- | --- | --- | --- | --- |"]
    def cell(text: str) -> str:  # a "|" inside a cell would end it
        return text.replace("|", "\\|")

    for c in rep.claims:
        rows.append(f"| `{c.id}` | {_fmt(c.seed_value)} | {_fmt(c.value, c.unit)} | {c.unit} | "
                    f"{c.model} | {c.stability_text()} | {cell(c.where)} | {cell(c.note)} |")
    return "\n".join(rows) + "\n"


def _markdown(rep: Reproduction, paragraphs: dict[str, str]) -> str:
    summary = params_summary(rep.params, rep.params, rep.design)
    c = summary["controller"]
    out = [f"# mesg reproduction of Sun et al., Sensors 2016, 16, 1747 (mesg {__version__})",
           "", f"Parameters: {rep.params.source}.", "", "## Claims", "", _LOOP_COLUMN, "",
           claims_markdown_table(rep), "## Figures", ""]
    for name in FIGURE_NAMES:
        out += [f"### {TITLES[name]}", "", f"![{TITLES[name]}]({name}.png)", "",
                paragraphs[name], ""]
    out += ["## Parameters", "", "```json", json.dumps(rep.params.to_mapping(), indent=1),
            "```", "", "## Controller", "",
            "Gc(s) = (" + ", ".join(f"{x:.10g}" for x in c["num"]) + ") / ("
            + ", ".join(f"{x:.10g}" for x in c["den"]) + ") (coefficients in s, highest "
            "power first).", "",
            f"Crossover {c['achieved']['crossover_hz']:.5g} Hz, phase margin "
            f"{c['achieved']['continuous']['phase_margin_deg']:.2f}° continuous and "
            f"{c['achieved']['with_delay']['phase_margin_deg']:.2f}° with the "
            f"{1e6 * c['achieved']['delay_s']:.1f} µs sampling delay; stiffness increase "
            f"{c['achieved']['stiffness_increase_pct']:.2f} % at "
            f"{c['achieved']['reference_hz']:.4g} Hz.", "",
            "## Defaults the seed leaves out", ""]
    out += [f"* **{name}.** {text}" for name, text in defaults_text(rep)]
    out += ["", "## The seed's own inconsistencies", ""]
    out += [f"* {text}" for text in INCONSISTENCIES]
    return "\n".join(out) + "\n"


_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
          "line-height:1.45}table{border-collapse:collapse;font-size:.85em}"
          "td,th{border:1px solid #ccc;padding:.25em .5em;vertical-align:top}"
          "td.n{text-align:right;white-space:nowrap}img{max-width:100%}"
          "code,pre{background:#f4f4f4}"
          "#claims{width:100%}"
          "th{background:#f4f4f4;position:sticky;top:0}"
          "th button{font:inherit;font-weight:bold;border:0;background:none;padding:0;"
          "cursor:pointer;white-space:nowrap}"
          "th[aria-sort=ascending] button::after{content:' \\25B2'}"
          "th[aria-sort=descending] button::after{content:' \\25BC'}"
          "th[aria-sort=none] button::after{content:' \\21C5';color:#aaa}"
          "section{margin-top:2.5em}section:target h3{background:#fff3c4}"
          ".plot{width:100%;margin:.5em 0}details.static summary{cursor:pointer;color:#555;"
          "font-size:.9em}")


def _html(rep: Reproduction, paragraphs: dict[str, str], pngs: dict[str, bytes]) -> str:
    e = html.escape
    summary = params_summary(rep.params, rep.params, rep.design)
    specs = interactive.plot_specs(rep)
    figures = "".join(page.figure_section(name, TITLES[name], specs.get(name, []), pngs[name],
                                          paragraphs[name]) for name in FIGURE_NAMES)
    defaults = "".join(f"<li><b>{e(n)}.</b> {e(t)}</li>" for n, t in defaults_text(rep))
    seed = "".join(f"<li>{e(t)}</li>" for t in INCONSISTENCIES)
    return (
        "<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
        "<meta name=viewport content='width=device-width,initial-scale=1'>"
        f"<title>mesg reproduction</title><style>{_STYLE}</style></head><body>"
        f"<h1>mesg reproduction of Sun et al., Sensors 2016, 16, 1747</h1>"
        f"<p>mesg {e(__version__)}; parameters: {e(rep.params.source)}.</p>"
        f"<h2>Claims</h2><p>{e(_LOOP_COLUMN)} Click a column's header to sort by it (again: "
        "descending, a third time: the table's order); the figure column links to the "
        "figure a claim belongs to.</p>"
        f"{page.claims_table(rep.claims, _fmt, TITLES)}"
        "<h2>Figures</h2><p>Each figure is drawn interactively (drag to zoom, double-click "
        "to reset, hover for values, click a legend entry to hide its curve); its PNG, as "
        "in report.md, is folded under it.</p>"
        f"{figures}"
        f"<h2>Parameters and controller</h2><pre>{e(json.dumps(summary['parameters'], indent=1))}"
        f"</pre><pre>{e(json.dumps(summary['controller'], indent=1))}</pre>"
        f"<h2>Defaults the seed leaves out</h2><ul>{defaults}</ul>"
        f"<h2>The seed's own inconsistencies</h2><ul>{seed}</ul>"
        f"{page.scripts([p for plots in specs.values() for p in plots])}</body></html>\n")


def write_report(rep: Reproduction, out_dir: str | Path | OutputFolder,
                 progress: Callable[[str], None] | None = None, *,
                 pool: Executor | None = None) -> list[Path]:
    """Write figures (PNG and SVG), ``summary.json``, ``report.md`` and ``report.html``.

    Parameters
    ----------
    rep : Reproduction
    out_dir : path or OutputFolder
        Created if missing (its parent must exist), replaced whole when it exists (built
        beside it and swapped in, :class:`mesg.io.atomic.OutputFolder`); an open
        OutputFolder is written into and swapped in by its owner.
    progress : callable, optional
        Called with a short line as each file is written.
    pool : concurrent.futures.Executor, optional
        Worker processes that render the figures side by side
        (:func:`mesg.report.workers.worker_pool`); the files are the same bytes as
        without one (default: rendered in this process).

    Returns
    -------
    list of Path
        Every file written, under its final name.
    """
    if not isinstance(out_dir, OutputFolder):
        with OutputFolder(out_dir) as folder:
            return write_report(rep, folder, progress, pool=pool)
    out = out_dir.path
    say = progress or (lambda line: None)
    written: list[Path] = []
    pngs: dict[str, bytes] = {}
    for name, files in render_figures(rep, FIGURE_NAMES, pool):
        for fmt in FORMATS:
            written.append(write_atomic(out / f"{name}.{fmt}", files[fmt]))
        pngs[name] = files["png"]
        say(f"figure {name}")
    paragraphs = readings(rep)
    written.append(write_atomic(out / "summary.json", strict_json.dumps(summary_document(rep))))
    written.append(write_atomic(out / "report.md", _markdown(rep, paragraphs)))
    written.append(write_atomic(out / "report.html", _html(rep, paragraphs, pngs)))
    say(f"summary.json, report.md, report.html in {out_dir.given}")
    return [out_dir.given / path.name for path in written]
