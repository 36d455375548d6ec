"""``mesg reproduce --params`` on a gyro that is not Table 1's says nothing that holds only
of Table 1.

One end-to-end run of the command on ``tests/data/other_gyro.toml`` (30000 rpm, other
Je, C and Kv); its report, summary.json and the Reproduction it rendered (caught on its
way to the writer) are checked against numbers computed here from the file's values:
every number quoted is this gyro's, the seed's numbers are still listed beside ours,
agreement with the seed is never claimed where the numbers differ, and a loop is called
stable only where its eigenvalues say so.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

import mesg
from mesg.claims import NOT_EVIDENCE
from mesg.cli import main
from mesg.digital.model import DigitalOptions
from mesg.guard import DIGITAL, loop_stability
from mesg.seed import SEED, TABLE1, is_table1

DATA = Path(__file__).resolve().parent.parent / "data" / "other_gyro.toml"
DEG = math.pi / 180.0
FORMULATION_ONLY = {"H", "lambda", "Kc", "nutation_hz", "negative_stiffness_hz",
                    "open_loop_growth_per_s", "open_loop_whirl_hz"}


def _values(overrides: dict) -> dict:
    """Table 1 with the file's overrides: the inputs of the numbers below."""
    base = {name: value.value for name, value in TABLE1.items()}
    base["dac"] = 1.25
    for section in overrides.values():
        base.update(section)
    return base


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    import mesg.report.writer as writer

    folder = tmp_path_factory.mktemp("other") / "rep"
    seen = []
    honest = writer.readings

    def caught(rep):
        seen.append(rep)
        return honest(rep)

    out, err = io.StringIO(), io.StringIO()
    with pytest.MonkeyPatch.context() as patch, contextlib.redirect_stdout(out), \
            contextlib.redirect_stderr(err):
        patch.setattr(writer, "readings", caught)
        status = main(["reproduce", "--params", str(DATA), "--out", str(folder)])
    assert (status, out.getvalue()) == (0, ""), err.getvalue()
    assert len(seen) == 1
    return {"rep": seen[0], "folder": folder, "progress": err.getvalue().splitlines(),
            "summary": json.loads((folder / "summary.json").read_text(encoding="utf-8")),
            "markdown": (folder / "report.md").read_text(encoding="utf-8"),
            "html": (folder / "report.html").read_text(encoding="utf-8")}


@pytest.fixture(scope="module")
def own():
    """This gyro's numbers, from the file's values."""
    v = _values(tomllib.loads(DATA.read_text(encoding="utf-8")))
    omega = v["spin_rpm"] * 2 * math.pi / 60
    h = v["Jz"] * omega
    return {"H": h, "lambda": v["C"] * omega, "Kc": v["Kn"] / (v["Ks"] * v["Kv"] * v["Ka"]),
            "nutation_hz": h / v["Je"] / (2 * math.pi),
            "scale_factor_mv_per_dps": h / v["Kv"] * 1e3 * DEG,
            "range_dps": v["Ka"] * v["dac"] * v["Kv"] / h / DEG,
            "je_s_over_h_db": 20 * math.log10(v["Je"] * 2 * math.pi / h), "values": v}


def _table1_tokens() -> dict[str, str]:
    """Numbers that hold of Table 1 alone, formatted as the notes format them."""
    t = {name: value.value for name, value in TABLE1.items()}
    h = t["Jz"] * t["spin_rpm"] * 2 * math.pi / 60
    return {
        "H/Kv": f"{h / t['Kv'] * 1e3 * DEG:.2f}",                                # 16.17
        "range": f"{t['Ka'] * 1.25 * t['Kv'] / h / DEG:.1f}",                    # 196.4
        "rounded range": f"{t['Ka'] * 1.25 * t['Kv'] / 1.80e-9 / DEG:.2f}",      # 196.06
        "Je s/H": f"{20 * math.log10(t['Je'] * 2 * math.pi / h):.0f} dB",        # -52 dB
        "sqrt(Kn/Je)": f"{math.sqrt(t['Kn'] / t['Je']) / (2 * math.pi):.1f}",    # 344.5
        "nutation": f"{h / t['Je'] / (2 * math.pi):.1f} Hz",                     # 398.9 Hz
        "precession corner": f"{t['C'] / (2 * math.pi * t['Jz']):.3g} Hz",      # 4.69 Hz
    }


def _prose(run) -> str:
    """Every sentence of the report: the claims' descriptions and notes, the paragraphs
    and the defaults, as report.md has them (tables, text; not the parameter dump)."""
    markdown = run["markdown"]
    return markdown.split("## Parameters")[0] + markdown.split("## Defaults")[1]


def _claim(run, claim_id) -> dict:
    return next(c for c in run["summary"]["claims"] if c["id"] == claim_id)


def test_every_stage_of_the_analysis_reports_its_time(run):
    """The analysis is not silent: a line as each stage ends, with its seconds."""
    lines = run["progress"]
    stages = ("controller designed", "responses and stability of", "mismatch study",
              "kHz DSP", "design comparison", "claims (")
    timed = [line for line in lines if re.search(r"\(\d+\.\d s\)$", line)]
    for stage in stages:
        assert sum(stage in line for line in timed) == 1, (stage, lines)
    order = [next(i for i, line in enumerate(lines) if stage in line) for stage in stages]
    assert order == sorted(order)
    assert order[-1] < next(i for i, line in enumerate(lines) if "figure " in line)
    assert all(line.startswith("mesg: ") for line in lines)


def test_the_file_is_not_table1(run):
    assert not is_table1(run["rep"].params) and is_table1(mesg.load_params())
    assert run["summary"]["parameters"]["rotor"]["spin_rpm"] == 30000.0


@pytest.mark.parametrize("claim_id", ["H", "lambda", "Kc", "nutation_hz",
                                      "scale_factor_mv_per_dps", "range_dps"])
def test_summary_has_this_gyros_numbers_beside_the_seeds(run, own, claim_id):
    claim = _claim(run, claim_id)
    assert claim["value"] == pytest.approx(own[claim_id], rel=1e-4)
    assert claim["seed_value"] == SEED[claim_id].value  # the seed's number still listed
    row = next(line for line in run["markdown"].splitlines()
               if line.startswith(f"| `{claim_id}` |"))
    assert f"| {SEED[claim_id].value:.4g} |" in row or f"| {SEED[claim_id].value:.1f} |" in row


def test_no_table1_only_number_or_phrase(run, own):
    text = _prose(run)
    for name, token in _table1_tokens().items():
        assert token not in text, (name, token)
    for phrase in ("agrees to Table 1's rounding", "Table 1 rounds Jz omega",
                   "Table 1's rounded H", "reproduces the seed's", "the seed reads 400 Hz",
                   "stable in every configuration"):
        assert phrase not in text, phrase
    assert not re.search(r"\bnan\b", text)  # no number from an analysis that had none
    # ... and this gyro's own numbers where the notes quote them.
    notes = {c["id"]: c["note"] for c in run["summary"]["claims"]}
    assert f"H/Kv = {own['scale_factor_mv_per_dps']:.2f}" in notes["scale_factor_mv_per_dps"]
    assert f"{own['je_s_over_h_db']:.1f} dB" in notes["coupling_1hz_db_inner_rigid_body"]
    for claim_id in ("H", "lambda", "Kc", "nutation_hz"):
        assert "differs by" in notes[claim_id] and "not Table 1's" in notes[claim_id]


def test_agreement_is_stated_only_where_the_numbers_agree(run):
    rep = run["rep"]
    text = _prose(run)
    flat = rep.claim("closed_loop_flatness_db").value
    assert ("flat as the seed says" in text) == (flat < 0.5)
    full_rb = rep.claim("coupling_1hz_db_full_rigid_body").value
    inner_rb = rep.claim("coupling_1hz_db_inner_rigid_body").value
    assert ("as the seed's experiment found" in text) == (abs(full_rb - inner_rb) < 3.0)
    peaks = {n: rep.claim(f"resonance_peak_db_{n}").value for n in ("c1", "c2", "c3")}
    reproduced = min(peaks, key=peaks.get) == "c2"
    assert ("not reproduced" in rep.claim("resonance_peak_db_c2").note) == (not reproduced)


def test_stability_is_stated_from_the_loops_eigenvalues(run):
    """The DSP loop with mesg's default Tustin is judged here from its own eigenvalues;
    the defaults and the paragraphs call it what it is, and a claim from it is flagged."""
    from mesg.report.readings import defaults_text, readings

    rep = run["rep"]
    inner = mesg.Loop.build(rep.params, mesg.LoopOptions("inner", "paper", inner="seed"),
                            design=rep.design)
    verdict = loop_stability(inner, DigitalOptions(), DIGITAL).verdict
    assert rep.digital_verdicts["tustin"] == verdict
    discretisation = dict(defaults_text(rep))["Discretisation"]
    label = rep.digital_labels["tustin"]
    groups = discretisation.split("The DSP inner loop is ", 1)[1].rstrip(".").split("; ")
    (group,) = [g for g in groups if label in g]
    assert group.split(" with ", 1)[0] == verdict, discretisation
    if verdict != "stable":
        assert "its inner loop is stable" not in readings(rep)["digital_floor"]
    claim = _claim(run, "digital_position_attenuation_1hz_db")
    assert claim["evidence"] == (verdict != "unstable")
    if verdict == "unstable":  # this file's gyro: Tustin at the crossover is not stable
        assert claim["note"].startswith(NOT_EVIDENCE)
        dac = next(line for line in run["markdown"].splitlines() if "**DAC limit.**" in line)
        assert NOT_EVIDENCE in dac and "range is" not in dac


def test_every_loop_claim_carries_its_stability(run):
    """Whatever its verdicts, every loop claim carries one, and a flagged claim states no
    conclusion (its note is the flag alone); a paragraph resting on one says so."""
    from mesg.report.readings import EVIDENCE, readings

    rep = run["rep"]
    for c in rep.claims:
        assert bool(c.stability) == (c.id not in FORMULATION_ONLY), c.id
        if not c.evidence:
            assert c.note.startswith(NOT_EVIDENCE), c.id
            assert "; " not in c.note.split(": ", 1)[0], c.id
    paragraphs = readings(rep)
    for name, ids in EVIDENCE.items():
        if any(not rep.claim(i).evidence for i in ids):
            assert paragraphs[name].startswith(NOT_EVIDENCE), name
    assert any(not c.evidence for c in rep.claims)  # this gyro exercises the flag


def test_open_loop_poles_are_this_gyros(run, own):
    """The spinning rotor with the negative spring, in complex form, from the file."""
    v = own["values"]
    h, lam = own["H"], own["lambda"]
    roots = np.concatenate([np.roots([v["Je"], v["C"] + sign * 1j * h,
                                      sign * 1j * lam - v["Kn"]]) for sign in (-1, 1)])
    growing = roots[np.argmax(roots.real)]
    claim = _claim(run, "open_loop_growth_per_s")
    assert claim["value"] == pytest.approx(growing.real, rel=1e-9)
    assert f"{growing.real:+.4g}" in claim["note"]
    assert ("spin does not stabilise it" in claim["note"]) == (h * h < 4 * v["Je"] * v["Kn"])


def test_the_design_comparison_names_each_loops_own_verdict(run):
    """The seed's D beside the damped D is reported even when one of the two is unstable
    on this gyro: that verdict is the finding. Margins are said to meet or miss the
    specifications; a stable loop is never compared with an unstable one."""
    text = run["markdown"].split("### Why mesg's default D is not the seed's", 1)[1]
    paragraph = text.split("###", 1)[0]
    assert "no conclusion is drawn" not in paragraph
    for label in ("With the seed's D", "With the damped D"):
        sentence = paragraph.split(label, 1)[1].split(". ", 1)[0]
        assert ("meeting the specifications" in sentence or "missing the specifications"
                in sentence or "loop is unstable (" in sentence), sentence
    if "loop is unstable (" in paragraph:
        assert "not compared further" in paragraph and "at a cost of" not in paragraph


def test_every_claim_links_to_a_figure_of_its_page(run):
    """The claim-to-figure mapping reads ids and ``where``, not Table 1: this gyro's claims
    link to figures its page has (the formulation's own to none), and its plot specs
    flag the DSP loops that are unstable here."""
    from mesg.plots import FIGURES
    from mesg.report import interactive, page

    names = [name for name, _ in FIGURES]
    for claim in run["rep"].claims:
        name = page.figure_of(claim)
        assert (name is None) == (claim.id in FORMULATION_ONLY), (claim.id, name)
        assert name is None or (name in names and f"<section id='{name}'>" in run["html"]), \
            (claim.id, name)
    specs = interactive.plot_specs(run["rep"])
    text = page.plots_json([p for figure in specs.values() for p in figure])
    json.loads(text, parse_constant=lambda token: pytest.fail(f"non-JSON {token}"))
    assert NOT_EVIDENCE in text  # this gyro's DSP loop is unstable: its curves say so
