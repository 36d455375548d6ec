"""The page parts of ``report.html``: the sortable claims table, the link from each claim
to its figure, each figure's section and the scripts that draw its plots.

The plots (:mod:`mesg.report.interactive`) are drawn by plotly.js, whose bundle (shipped
in the ``plotly`` package) is embedded in the page, which stays one offline file. The
PNG of each figure stays under its plots as the static fallback (what prints, and what
shows where JavaScript is off).
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
from collections.abc import Callable, Sequence

from mesg.claims import Claim, at_floor
from mesg.io import strict_json
from mesg.report.interactive import FIGURE_NAMES, Plot

# --- claims -> figures --------------------------------------------------------------------

# Claims named for a figure of mesg's own (no seed figure number, or one the seed figure
# shares with another): by id prefix, first match.
_BY_PREFIX = (("mismatch_", "mismatch"), ("digital_", "digital_floor"),
              ("design_", "robust_design"), ("max_excitation", "max_excitation"),
              ("position_attenuation_", "fig6_position_coupling"))
_BY_SECTION = (("§2.1", "scale_factor"),)  # the seed section a figure of mesg's rebuilds


def figure_of(claim: Claim, names: Sequence[str] = FIGURE_NAMES) -> str | None:
    """The figure a claim belongs to, or None (a claim of the formulation alone: Table 1,
    the equations).

    The rules, first match: the claim id's prefix (:data:`_BY_PREFIX`: the mismatch
    study, the DSP, the design comparison, the excitation limit, the position
    attenuation); the seed figures named in ``where`` ("Fig. 4", "Figs. 6, 12"), the
    first that is a figure ``fig<N>_...`` of ``names``; the seed section in ``where``
    (:data:`_BY_SECTION`).

    Parameters
    ----------
    claim : Claim
    names : sequence of str
        The figures there are (default: :data:`mesg.figures.FIGURE_NAMES`).

    Returns
    -------
    str or None
    """
    for prefix, name in _BY_PREFIX:
        if claim.id.startswith(prefix) and name in names:
            return name
    seed_figures = {int(m.group(1)): name for name in names
                    if (m := re.match(r"fig(\d+)_", name))}
    for group in re.findall(r"\bFigs?\.\s*(\d+(?:\s*,\s*\d+)*)", claim.where):
        for number in re.findall(r"\d+", group):
            if int(number) in seed_figures:
                return seed_figures[int(number)]
    for section, name in _BY_SECTION:
        if section in claim.where and name in names:
            return name
    return None


# --- HTML ---------------------------------------------------------------------------------

_COLUMNS = (("id", "text"), ("seed", "num"), ("mesg", "num"), ("unit", "text"),
            ("model", "text"), ("loop", "text"), ("where", "text"), ("figure", "text"),
            ("note", "text"))


def sort_value(value: float | None, unit: str) -> str:
    """A number cell's sort key (``data-v``): the value; ±Infinity for a figure at the
    floating-point floor (beyond every finite value on its side); "" for none (sorted
    last either way)."""
    if value is None or math.isnan(value):
        return ""
    if (unit == "dB" and at_floor(value)) or math.isinf(value):
        return "Infinity" if value > 0 else "-Infinity"
    return repr(float(value))


def claims_table(claims: Sequence[Claim], fmt: Callable[[float | None, str], str],
                 titles: dict[str, str]) -> str:
    """The claims as a sortable HTML table, each row linked to its figure.

    Parameters
    ----------
    claims : sequence of Claim
    fmt : callable
        (value, unit) -> the cell text (the writer's, shared with ``report.md``).
    titles : dict
        Figure name -> its title (the link's tooltip).

    Returns
    -------
    str
        ``<table id=claims class=sortable>``: a header button per column
        (``data-type`` "num" or "text"), a ``data-i`` row index for the table's order, a
        ``data-v`` sort key on number cells (:func:`sort_value`).
    """
    e = html.escape

    def breakable(text: str) -> str:  # a long id wraps after an underscore, nowhere else
        return e(text).replace("_", "_<wbr>")

    head = "".join(f"<th data-type={kind} aria-sort=none><button type=button>{name}</button>"
                   "</th>" for name, kind in _COLUMNS)
    rows = []
    for i, c in enumerate(claims):
        name = figure_of(c)
        link = "—" if name is None else (f"<a href='#{name}' title='{e(titles.get(name, name))}'>"
                                         f"{breakable(name)}</a>")
        rows.append(
            f"<tr data-i={i}><td><code>{breakable(c.id)}</code></td>"
            f"<td class=n data-v='{sort_value(c.seed_value, '')}'>{e(fmt(c.seed_value, ''))}</td>"
            f"<td class=n data-v='{sort_value(c.value, c.unit)}'>{e(fmt(c.value, c.unit))}</td>"
            f"<td>{e(c.unit)}</td><td>{e(c.model)}</td><td>{e(c.stability_text())}</td>"
            f"<td>{e(c.where)}</td><td>{link}</td><td>{e(c.note)}</td></tr>")
    return (f"<table id=claims class=sortable><thead><tr>{head}</tr></thead>"
            f"<tbody>{''.join(rows)}</tbody></table>")


def figure_section(name: str, title: str, plots: Sequence[Plot], png: bytes,
                   paragraph: str) -> str:
    """One figure: its anchor (``id`` = the figure name), title, interactive plots, the
    PNG (open until the plots are drawn, then folded away) and its reading."""
    e = html.escape
    divs = "".join(f"<div class=plot id='{e(p.div)}'></div>" for p in plots)
    image = (f"<img alt='{e(title)}' src='data:image/png;base64,"
             f"{base64.b64encode(png).decode()}'>")
    if plots:
        image = (f"<details class=static open><summary>static figure (PNG, as in report.md)"
                 f"</summary>{image}</details>")
    return (f"<section id='{e(name)}'><h3>{e(title)}</h3>{divs}{image}<p>{e(paragraph)}</p>"
            "</section>")


def plotly_js() -> str:
    """The plotly.js bundle of the installed ``plotly`` package (minified, ~4.8 MB)."""
    from importlib import resources  # (and plotly's own __init__) when a page is written

    return (resources.files("plotly") / "package_data" / "plotly.min.js").read_text(
        encoding="utf-8")


def plots_json(plots: Sequence[Plot]) -> str:
    """The plots as strict JSON (no NaN or Infinity: null), safe inside ``<script>``
    (every "<" escaped)."""
    specs = [{"div": p.div, "figure": p.figure, "data": list(p.data), "layout": p.layout}
             for p in plots]
    text = json.dumps(strict_json.strict(specs), allow_nan=False, ensure_ascii=False,
                      separators=(",", ":"))
    return text.replace("<", "\\u003c")


# One plot per task, in page order: the page is shown and answers while they draw.
_DRAW = """(function(){
var node=document.getElementById('mesg-plots');
if(!node||typeof Plotly==='undefined')return;
var config={displaylogo:false,responsive:true,toImageButtonOptions:{format:'svg'}};
var specs=JSON.parse(node.textContent),next=0;
function draw(){if(next>=specs.length)return;var s=specs[next++];
var div=document.getElementById(s.div);
Plotly.newPlot(div,s.data,s.layout,config).then(function(){
var fallback=div.parentNode.querySelector('details.static');
if(fallback)fallback.open=false;});
setTimeout(draw,0);}
setTimeout(draw,0);})();"""

_SORT = """(function(){
var table=document.getElementById('claims');if(!table)return;
var body=table.tBodies[0],heads=table.tHead.rows[0].cells;
function order(r){return Number(r.getAttribute('data-i'));}
function key(r,col,num){var c=r.cells[col];
if(!num)return c.textContent.trim().toLowerCase();
var v=c.getAttribute('data-v');return v===null||v===''?null:Number(v);}
Array.prototype.forEach.call(heads,function(th,col){
th.querySelector('button').addEventListener('click',function(){
var num=th.getAttribute('data-type')==='num',now=th.getAttribute('aria-sort');
var next=now==='ascending'?'descending':now==='descending'?'none':'ascending';
Array.prototype.forEach.call(heads,function(h){h.setAttribute('aria-sort','none');});
th.setAttribute('aria-sort',next);
var sign=next==='descending'?-1:1,rows=Array.prototype.slice.call(body.rows);
rows.sort(function(a,b){if(next==='none')return order(a)-order(b);
var x=key(a,col,num),y=key(b,col,num);
if(x===null||y===null)return x===y?order(a)-order(b):(x===null?1:-1);
var d=num?(x<y?-1:(x>y?1:0)):x.localeCompare(y);
return d*sign||order(a)-order(b);});
rows.forEach(function(r){body.appendChild(r);});});});})();"""


def scripts(plots: Sequence[Plot]) -> str:
    """The page's scripts: the plot specs (JSON), the plotly.js bundle, the code that
    draws the plots and the one that sorts the claims table."""
    return (f"<script type='application/json' id=mesg-plots>{plots_json(plots)}</script>"
            f"<script>{plotly_js()}</script><script>{_DRAW}</script><script>{_SORT}</script>")
