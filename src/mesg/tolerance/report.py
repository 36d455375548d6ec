"""The report of a tolerance run, written into its run folder.

``tolerance.json`` (everything below, machine-readable), ``report.md`` and a
self-contained ``report.html`` (the style of ``mesg reproduce``'s), the figures
``histograms.png/.svg`` (each requirement's metric over the samples whose loop is
stable, the limit drawn, how many samples were left out said in the panel) and
``sensitivity.png/.svg`` (the first-order index of each dimension on each
requirement), ``nominal.toml`` (the set the design is built from) and
``worst/worst-NN.toml`` (the worst samples' true sets, parameter files the rest of
mesg reads: ``mesg stability --params worst/worst-01.toml --nominal nominal.toml``
with the spec's loop options gives that sample's loop).
"""

from __future__ import annotations

import base64
import html
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mesg import __version__
from mesg.claims import FLOOR_DB, at_floor
from mesg.io import strict_json, write_atomic
from mesg.params.model import GyroParams
from mesg.params.writing import params_toml
from mesg.tolerance.analysis import (
    YIELD,
    Sensitivity,
    YieldRow,
    requirement_margin,
    sensitivity_ranking,
    tighten_first,
    worst_samples,
    yield_table,
)
from mesg.tolerance.evaluate import STATES
from mesg.tolerance.metrics import design_for
from mesg.tolerance.sampling import sample_params
from mesg.tolerance.sensitivity import (
    CouplingSensitivity,
    coupling_sensitivities,
    dimension_spread,
)
from mesg.tolerance.spec import METRICS, ToleranceSpec

WORST = 5
_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;"
          "line-height:1.45}table{border-collapse:collapse;font-size:.85em}"
          "td,th{border:1px solid #ccc;padding:.25em .5em;vertical-align:top}"
          "td.n{text-align:right;white-space:nowrap}img{max-width:100%}"
          "code,pre{background:#f4f4f4}")


@dataclass(frozen=True)
class Findings:
    """What the report says, computed once."""

    yields: list[YieldRow]
    ranking: list[str]
    sensitivities: list[Sensitivity]
    coupling: CouplingSensitivity
    worst: np.ndarray
    stability_counts: dict[str, dict[str, int]]


def findings(spec: ToleranceSpec, nominal: GyroParams, data: dict[str, np.ndarray]
             ) -> Findings:
    """Yield, sensitivities (sampled and closed-form), worst samples and the stability
    counts of a complete run's ``data`` (:func:`mesg.tolerance.run.read_columns`)."""
    ranking, rows = sensitivity_ranking(spec, data)
    coupling = coupling_sensitivities(spec, design_for(spec, nominal), nominal)
    counts = {}
    for domain in ("continuous", "digital"):
        codes = data[f"stability_{domain}"]
        if np.all(codes < 0):
            continue
        counts[domain] = {state: int(np.count_nonzero(codes == i))
                          for i, state in enumerate(STATES)}
    return Findings(yield_table(spec, data), ranking, rows, coupling,
                    worst_samples(data, WORST), counts)


def _stable_values(spec: ToleranceSpec, data: dict, index: int) -> np.ndarray:
    """Requirement ``index``'s metric over the samples whose margin means something
    (:func:`mesg.tolerance.analysis.requirement_margin`)."""
    _, usable = requirement_margin(spec, data, index)
    return data[spec.requirements[index].column][usable]


def histogram_figure(spec: ToleranceSpec, data: dict):
    """One panel per requirement: the metric's histogram (stable loops only), the
    limit, the passing side shaded; stability requirements as counts."""
    from matplotlib.figure import Figure

    reqs = spec.requirements
    cols = min(3, len(reqs))
    rows = -(-len(reqs) // cols)
    # Fixed margins, not a layout engine: constrained layout costs seconds per figure.
    fig = Figure(figsize=(4.4 * cols, 3.4 * rows))
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.14 / rows, top=1 - 0.09 / rows,
                        wspace=0.3, hspace=0.55)
    n = data["sample"].size
    for i, r in enumerate(reqs):
        ax = fig.add_subplot(rows, cols, i + 1)
        if r.metric == "stable":
            codes = data[f"stability_{r.domain}"]
            counts = [int(np.count_nonzero(codes == k)) for k in range(3)]
            ax.bar(STATES, counts, color=["tab:green", "tab:orange", "tab:red"])
            ax.set_ylabel("samples")
            ax.set_title(f"{r.domain} loop ({n} samples)", fontsize=9)
            continue
        values = _stable_values(spec, data, i)
        left_out = n - values.size
        infinite = int(np.count_nonzero(np.isinf(values)))
        values = values[np.isfinite(values)]
        unit = METRICS[r.metric][1]
        bins = min(60, max(10, int(math.sqrt(max(values.size, 1)))))
        if r.metric == "scale_factor":  # each axis, not the farther one (bimodal)
            _, usable = requirement_margin(spec, data, i)
            at = r.column.split("@")[1]
            for axis, colour in (("x", "tab:blue"), ("y", "tab:purple")):
                ax.hist(data[f"scale_factor_{axis}_pct@{at}"][usable], bins=bins,
                        color=colour, alpha=0.55, label=f"rate about {axis}")
            ax.legend(fontsize=7)
        elif values.size:
            ax.hist(values, bins=bins, color="tab:blue", alpha=0.8)
        kind = METRICS[r.metric][0]
        limits = [r.limit] if kind != "within" else [-r.limit, r.limit]
        for limit in limits:
            ax.axvline(limit, color="tab:red", lw=1.5)
        lo, hi = ax.get_xlim()
        if kind == "max":
            ax.axvspan(lo, r.limit, color="tab:green", alpha=0.08)
        elif kind == "min":
            ax.axvspan(r.limit, hi, color="tab:green", alpha=0.08)
        else:
            ax.axvspan(-r.limit, r.limit, color="tab:green", alpha=0.08)
        ax.set_xlim(lo, hi)
        where = (f"at {r.frequency_hz:g} Hz" if r.frequency_hz is not None
                 else f"at the DAC, {r.domain}")
        ax.set_xlabel(f"{r.metric} {where} ({unit})")
        ax.set_ylabel("samples")
        note = f"; {left_out} unstable loops left out" if left_out else ""
        note += f"; {infinite} with no crossing (inf)" if infinite else ""
        ax.set_title(f"{r.label}{note}", fontsize=8)
    return fig


def sensitivity_figure(spec: ToleranceSpec, result: Findings):
    """The first-order variance index of each dimension on the verdict (all
    requirements, black) and on each requirement's margin, most influential first."""
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    labels = [YIELD, *[r.label for r in spec.requirements]]
    names = result.ranking
    table = {(s.dimension, s.requirement): s for s in result.sensitivities}
    rows_of_legend = -(-len(labels) // 2)
    height = 3.2 + 0.22 * rows_of_legend
    fig = Figure(figsize=(min(14.0, max(7.0, 1.0 * len(names) + 2)), height))
    fig.subplots_adjust(left=0.07, right=0.99, top=0.92,
                        bottom=(0.9 + 0.22 * rows_of_legend) / height)
    ax = fig.add_subplot()
    width = 0.8 / len(labels)
    colours = colormaps["tab20"]
    for k, label in enumerate(labels):
        values = [0.0 if math.isnan(table[n, label].first_order) else
                  table[n, label].first_order for n in names]
        colour = "black" if label == YIELD else colours((k - 1) % 20)
        ax.bar(np.arange(len(names)) + (k - (len(labels) - 1) / 2) * width, values, width,
               label=label, color=colour)
    ax.set_xticks(np.arange(len(names)), names, fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("first-order index")
    ax.set_title("what drives the yield and each requirement (most influential first)",
                 fontsize=9)
    fig.legend(*ax.get_legend_handles_labels(), loc="lower center", ncol=2, fontsize=7,
               frameon=False)
    return fig


def _figure_bytes(fig, fmt: str) -> bytes:
    import matplotlib

    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "mesg"}):
        fig.savefig(buffer, format=fmt, dpi=110,
                    metadata={"Software": None} if fmt == "png" else
                    {"Date": None, "Creator": None})
    return buffer.getvalue()


def _db(value: float) -> float | None:
    return 20 * math.log10(value) if value > 0 else None


def _floor(value_db: float | None) -> bool:
    """At the floating-point floor (or exactly 0): an exact decoupling, not a number."""
    return value_db is None or at_floor(value_db)


def _coupling_rows(spec: ToleranceSpec, result: Findings) -> list[dict]:
    """Per dimension and frequency: the closed-form slope of each coupling ratio, the
    coupling (dB) that one spread of that dimension alone gives, |r0 + sigma S|, and
    what that spread changes of the nominal coupling |r0|.

    A coupling at the floating-point floor (|dB| >= FLOOR_DB) is flagged ``at_floor``
    and carries ``floor_bound_db``, as the reproduction's claims do; so is a change
    sigma |S| below the floor (the slope is then rounding, not a sensitivity)."""
    c = result.coupling
    spread = dimension_spread(spec)
    rows = []
    for d, name in enumerate(c.dimensions):
        for j, f in enumerate(c.frequencies_hz):
            row = {"dimension": name, "frequency_hz": float(f), "spread": float(spread[d])}
            for k, path in enumerate(c.paths):
                slope = c.slopes[d, j, k]
                nominal_db = _db(abs(c.nominal[j, k]))
                value_db = _db(abs(c.nominal[j, k] + spread[d] * slope))
                step_db = _db(abs(spread[d] * slope))
                row[path] = {"slope_abs": float(abs(slope)),
                             "nominal_db": nominal_db,
                             "nominal_at_floor": _floor(nominal_db),
                             "db_at_one_spread": value_db,
                             "at_floor": _floor(value_db),
                             "change_at_floor": _floor(step_db),
                             "change_db": (None if _floor(nominal_db) or _floor(value_db)
                                           else value_db - nominal_db),
                             "floor_bound_db": -FLOOR_DB}
            rows.append(row)
    return rows


def _coupling_cell(cell: dict) -> str:
    """One path's coupling at one spread, in words when a value is at the floor."""
    bound = f"≤ −{FLOOR_DB:.0f} dB"
    if cell["change_at_floor"]:
        return (f"exact ({bound}), unchanged" if cell["nominal_at_floor"]
                else f"{cell['nominal_db']:.1f} dB, unchanged (change {bound})")
    slope = f"slope {cell['slope_abs']:.3g}"
    if cell["at_floor"]:
        return f"{slope}; exact ({bound})"
    if cell["nominal_at_floor"]:
        return f"{slope}; {cell['db_at_one_spread']:.1f} dB (exact at the nominal set)"
    return (f"{slope}; {cell['db_at_one_spread']:.1f} dB "
            f"({cell['change_db']:+.2f} dB from {cell['nominal_db']:.1f})")


def _metric_value(data: dict, requirement, index: int):
    """A sample's value of a requirement's metric (a stability requirement: the state)."""
    if requirement.metric == "stable":
        code = int(data[f"stability_{requirement.domain}"][index])
        return STATES[code] if code >= 0 else None
    return float(data[requirement.column][index])


def _limiting(spec: ToleranceSpec, data: dict, index: int) -> str:
    """The requirement with the smallest margin for sample ``index`` (its label)."""
    margins = []
    for k, r in enumerate(spec.requirements):
        margin, usable = requirement_margin(spec, data, k)
        value = margin[index] if usable[index] else -np.inf
        if r.metric == "stable":
            value = np.inf if data[f"pass:{r.column}"][index] else -np.inf
        margins.append(value)
    return spec.requirements[int(np.argmin(margins))].label


def _deviation_text(spec: ToleranceSpec, name: str, value: float) -> str:
    """A deviation as a reader takes it: relative in %, lognormal as a factor, angles in
    mrad, other absolute values in their unit."""
    from mesg.tolerance.spec import PARAMETERS

    dim = next(d for d in spec.dimensions if d.name == name)
    if dim.distribution.kind == "lognormal":
        return f"{name} x{math.exp(value):.4g}"
    if dim.relative:
        return f"{name} {100 * value:+.3g} %"
    if dim.parameter in ("pickoff_skew", "misalignment"):
        return f"{name} {1e3 * value:+.3g} mrad"
    return f"{name} {value:+.3g} {PARAMETERS[dim.parameter][2]}"


def _worst_rows(spec: ToleranceSpec, data: dict, result: Findings) -> list[dict]:
    out = []
    for rank, index in enumerate(result.worst, start=1):
        row = {"rank": rank, "sample": int(data["sample"][index]),
               "file": f"worst/worst-{rank:02d}.toml",
               "limited_by": _limiting(spec, data, index),
               "worst_margin": float(data["worst_margin"][index]),
               "deviations": {n: float(data[f"x:{n}"][index]) for n in spec.names},
               "passes": {r.column: bool(data[f"pass:{r.column}"][index])
                          for r in spec.requirements},
               "metrics": {r.column: _metric_value(data, r, index)
                           for r in spec.requirements}}
        out.append(row)
    return out


def document(spec: ToleranceSpec, nominal: GyroParams, data: dict, result: Findings,
             executor: str, seconds: float) -> dict:
    """``tolerance.json``."""
    quantiles = {}
    for index, r in enumerate(spec.requirements):
        if r.metric == "stable":
            continue
        values = _stable_values(spec, data, index)
        finite = values[np.isfinite(values)]
        if finite.size:
            q = np.quantile(finite, [0.0, 0.01, 0.5, 0.99, 1.0])
            quantiles[r.column] = dict(zip(("min", "p1", "median", "p99", "max"),
                                           map(float, q), strict=True))
            quantiles[r.column]["infinite"] = int(values.size - finite.size)
    return {
        "mesg": __version__, "spec": spec.source, "digest": spec.digest(),
        "nominal": nominal.source, "samples": int(data["sample"].size),
        "seed": spec.seed, "block": spec.block, "executor": executor,
        "seconds": seconds,
        "design": dict(spec.design.__dict__),
        "dimensions": [{"name": d.name, "parameter": d.parameter, "relative": d.relative,
                        "distribution": d.distribution.describe()} for d in spec.dimensions],
        "yield": [row.to_dict() for row in result.yields],
        "stability": result.stability_counts,
        "quantiles_of_stable_samples": quantiles,
        "ranking": result.ranking,
        "tighten_first": tighten_first(spec, result.ranking, result.sensitivities),
        "sensitivities": [s.to_dict() for s in result.sensitivities],
        "coupling_sensitivities": _coupling_rows(spec, result),
        "worst": _worst_rows(spec, data, result),
    }


def percent(fraction: float) -> str:
    """A fraction as a percentage with the digits that keep it apart from 0 % and 100 %
    (99.997 %, not 100.00 %, for 29,999 of 30,000)."""
    for digits in range(2, 15):
        text = f"{100 * fraction:.{digits}f}"
        if not ((float(text) == 100.0 and fraction < 1.0)
                or (float(text) == 0.0 and fraction > 0.0)):
            return text + " %"
    return f"{100 * fraction:.17g} %"


def _percent(row: YieldRow) -> tuple[str, str, str]:
    lo, hi = row.wilson
    c_lo, c_hi = row.clopper_pearson
    return (percent(row.fraction), f"{percent(lo)[:-2]} – {percent(hi)}",
            f"{percent(c_lo)[:-2]} – {percent(c_hi)}")


def _tables(spec: ToleranceSpec, doc: dict, result: Findings) -> list[tuple[str, list, list]]:
    """(title, header, rows) of the report's tables, shared by Markdown and HTML."""
    yields = [[row.requirement, f"{row.passes}/{row.samples}", *_percent(row)]
              for row in result.yields]
    sens = []
    table = {(s.dimension, s.requirement): s for s in result.sensitivities}
    labels = [YIELD, *[r.label for r in spec.requirements]]
    for name in result.ranking:
        cells = [name]
        for label in labels:
            s = table[name, label]
            cells.append("—" if math.isnan(s.first_order) else
                         f"{s.first_order:.3f} ({s.spearman:+.2f})")
        sens.append(cells)
    coupling = []
    for row in doc["coupling_sensitivities"]:
        cells = [row["dimension"], f"{row['frequency_hz']:g}", f"{row['spread']:.3g}"]
        cells += [_coupling_cell(row[path]) for path in result.coupling.paths]
        coupling.append(cells)
    worst = [[str(w["rank"]), str(w["sample"]), w["limited_by"], f"{w['worst_margin']:.3g}",
              ", ".join(_deviation_text(spec, k, v) for k, v in w["deviations"].items()),
              w["file"]]
             for w in doc["worst"]]
    tables = [
        ("Yield (95 % intervals)", ["requirement", "passes", "yield", "Wilson",
                                    "Clopper-Pearson"], yields),
        ("What to tighten first: first-order index (Spearman) of each spread on the "
         "verdict (all requirements) and on each requirement's margin; most influential "
         "first", ["dimension", *labels], sens),
        ("Closed-form coupling sensitivities at the nominal set: the slope |dr/dx| of each "
         "coupling ratio, the coupling one spread of that parameter alone gives and its "
         f"change from the nominal coupling (a value at the floating-point floor, "
         f"|dB| >= {FLOOR_DB:.0f}, is an exact decoupling and named so)",
         ["dimension", "f (Hz)", "spread", *result.coupling.paths], coupling),
        ("Worst samples: the requirement that limits each and its margin in its unit "
         "(-inf: a stability requirement failed, or the loop a requirement needs is "
         "unstable; those ranked by how unstable)",
         ["rank", "sample", "limited by", "margin", "deviations", "file"], worst),
    ]
    return [t for t in tables if t[2]]  # a table with no rows (no frequency) is left out


def _intro(spec: ToleranceSpec, nominal: GyroParams, doc: dict) -> list[str]:
    counts = "; ".join(f"{domain}: " + ", ".join(f"{v} {k}" for k, v in c.items())
                       for domain, c in doc["stability"].items())
    return [f"mesg {__version__}; spec {spec.source} (digest {doc['digest']}); nominal set "
            f"{nominal.source}; {doc['samples']} samples, seed {spec.seed}, "
            f"{doc['executor']}, {doc['seconds']:.1f} s.",
            f"Design: loop {spec.design.loop}, model {spec.design.model}, inner "
            f"{spec.design.inner}, outer {spec.design.outer}, DSP {spec.design.method}. "
            "Frequency metrics are the continuous loop's; a sample whose continuous loop "
            "is unstable fails every frequency requirement (a margin also needs its "
            "domain's loop stable) and is left out of those histograms and sensitivities. "
            f"Loops: {counts}.",
            doc["tighten_first"],
            "Parameters: " + "; ".join(f"{d['name']} {d['distribution']}"
                                       + ("" if d["relative"] else " (absolute)")
                                       for d in doc["dimensions"]) + "."]


def markdown(spec: ToleranceSpec, nominal: GyroParams, doc: dict, result: Findings) -> str:
    """``report.md``."""
    lines = ["# mesg tolerance analysis", ""]
    for p in _intro(spec, nominal, doc):
        lines += [p, ""]
    for title, header, rows in _tables(spec, doc, result):
        lines += [f"## {title}", "", "| " + " | ".join(header) + " |",
                  "|" + "---|" * len(header)]
        lines += ["| " + " | ".join(cells) + " |" for cells in rows]
        lines.append("")
    lines += ["![histograms](histograms.png)", "", "![sensitivity](sensitivity.png)", ""]
    return "\n".join(lines)


def html_report(spec: ToleranceSpec, nominal: GyroParams, doc: dict, result: Findings,
                pngs: dict[str, bytes]) -> str:
    """``report.html``: self-contained (figures embedded)."""
    e = html.escape
    body = "".join(f"<p>{e(p)}</p>" for p in _intro(spec, nominal, doc))
    for title, header, rows in _tables(spec, doc, result):
        head = "".join(f"<th>{e(h)}</th>" for h in header)
        cells = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in row) + "</tr>"
                        for row in rows)
        body += f"<h2>{e(title)}</h2><table><tr>{head}</tr>{cells}</table>"
    for name, data in pngs.items():
        body += (f"<h2>{e(name)}</h2><img alt='{e(name)}' "
                 f"src='data:image/png;base64,{base64.b64encode(data).decode()}'>")
    return ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
            f"<title>mesg tolerance analysis</title><style>{_STYLE}</style></head><body>"
            f"<h1>mesg tolerance analysis</h1>{body}</body></html>\n")


def loop_command(spec: ToleranceSpec, path: str) -> str:
    """The ``mesg stability`` command line of a sample's loop (its true set ``path``,
    the design's options)."""
    d = spec.design
    words = ["mesg stability", f"--params {path}", "--nominal nominal.toml",
             f"--loop {d.loop}", f"--model {d.model}"]
    if d.loop in ("inner", "full"):
        words.append(f"--inner {d.inner}")
    if d.loop == "full":
        words.append(f"--outer {d.outer}")
        if d.outer_damping:
            words.append(f"--outer-damping {d.outer_damping:g}")
    if d.stiffness_comp is not None:
        words.append(f"--stiffness-comp {d.stiffness_comp:g}")
    if any(r.domain == "digital" for r in spec.requirements
           if r.metric in ("stable", "gain_margin", "phase_margin")):
        words.append(f"--domain digital --method {d.method}")
        if d.prewarp_hz is not None:
            words.append(f"--prewarp-hz {d.prewarp_hz:g}")
    return " ".join(words)


def write_tolerance_report(spec: ToleranceSpec, nominal: GyroParams, data: dict,
                           folder: str | Path, executor: str, seconds: float) -> list[Path]:
    """Write the report files into the run folder ``folder`` (each atomically).

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(folder)
    result = findings(spec, nominal, data)
    doc = document(spec, nominal, data, result, executor, seconds)
    written = []
    pngs = {}
    for name, fig in (("histograms", histogram_figure(spec, data)),
                      ("sensitivity", sensitivity_figure(spec, result))):
        for fmt in ("png", "svg"):
            content = _figure_bytes(fig, fmt)
            written.append(write_atomic(folder / f"{name}.{fmt}", content))
            if fmt == "png":
                pngs[name] = content
    written.append(write_atomic(folder / "tolerance.json", strict_json.dumps(doc)))
    written.append(write_atomic(folder / "report.md", markdown(spec, nominal, doc, result)))
    written.append(write_atomic(folder / "report.html",
                                html_report(spec, nominal, doc, result, pngs)))
    written.append(write_atomic(folder / "nominal.toml", params_toml(
        nominal, f"The nominal set of the tolerance run ({nominal.source}): the design's.")))
    worst = folder / "worst"
    worst.mkdir(exist_ok=True)
    for old in worst.glob("worst-*.toml"):
        old.unlink()
    for row in doc["worst"]:
        index = int(np.flatnonzero(data["sample"] == row["sample"])[0])
        x = np.array([data[f"x:{n}"][index] for n in spec.names])
        params = sample_params(spec, nominal, x, f"sample {row['sample']}")
        misalignment = row["deviations"].get("misalignment", 0.0)
        header = (f"Sample {row['sample']} of the tolerance run {spec.source} (rank "
                  f"{row['rank']}, worst margin {row['worst_margin']:.6g}).\n"
                  f"Deviations: {row['deviations']}\n"
                  + (f"Mount misalignment {misalignment:.6g} rad: not a loop parameter (it "
                     "rotates the rate input); the rate metrics include it.\n"
                     if "misalignment" in row["deviations"] else "")
                  + f"Its loop: {loop_command(spec, row['file'])}")
        written.append(write_atomic(folder / row["file"], params_toml(params, header)))
    return written
