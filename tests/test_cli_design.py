"""The design commands end to end: ``mesg params`` verifies the design on the DSP loop
(exit 4 when it misses its specs), ``mesg stability`` prints the margins at every break
point worst first (exit 0/3/4), ``mesg robustness`` searches a parameter box and maps it
(exit 0/3), and every bad input is one line on stderr with exit 2 (1 for a missing file).

All runs are in-process (``mesg.cli.main``). The expensive ones (``mesg params`` searches
the full default box, 1024 DSP loops and more) run once per module and are shared; the
robustness runs use 1- and 2-dimensional boxes without the local search.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import re

import pytest
from support.cli import run

from mesg.cli import main

BREAK_POINTS = {"dac", "controller", "pickoff"}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
SPEC_GM_DB, SPEC_PM_DEG = 6.0, 30.0
SPIN_30000 = "[rotor]\nspin_rpm = 30000\nJe = 9.0e-13\n"
SMALL_BOX = ["--range", "true.Kv=0.8:1.2", "--range", "estimate.Je=0.95:1.05"]
MAP_BOX = ["--range", "true.Kv=0.8:1.2", "--range", "true.spin_rpm=0.98:1.02"]
FAST = ["robustness", "--local-evaluations", "0"]


def _main(args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def cli():
    """Memoised in-process runs: cli(*args) -> (exit status, stdout, stderr)."""
    cache: dict[tuple[str, ...], tuple[int, str, str]] = {}

    def call(*args):
        key = tuple(str(a) for a in args)
        if key not in cache:
            cache[key] = _main(key)
        return cache[key]

    return call


@pytest.fixture(scope="module")
def spin_30000(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("design") / "spin30000.toml"
    path.write_text(SPIN_30000, encoding="utf-8")
    return str(path)


def assert_one_line(err: str, *fragments: str) -> None:
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert "Traceback" not in err and "internal error" not in err, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)


def table_rows(text: str, title: str) -> list[list[str]]:
    """Rows (domain, break point, ...) of the break-point table that follows ``title``."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if title in line)
    assert "break point" in lines[start + 1], lines[start + 1]
    rows = []
    for line in lines[start + 2:]:
        fields = line.split()
        if len(fields) < 2 or fields[0] not in ("digital", "continuous"):
            break
        rows.append(fields)
    return rows


def failures_in_text(text: str) -> list[str]:
    lines = text.splitlines()
    start = lines.index("meets specs: no")
    return [line[4:] for line in lines[start + 1:] if line.startswith("  - ")]


def clean(value) -> float:
    """A JSON margin: null is 'no crossing on that side', i.e. infinite."""
    return math.inf if value is None else float(value)


def misses_spec(bp: dict, gm: float = SPEC_GM_DB, pm: float = SPEC_PM_DEG) -> bool:
    return (clean(bp["gain_margin_down_db"]) < gm or clean(bp["gain_margin_up_db"]) < gm
            or clean(bp["phase_margin_deg"]) < pm)


# --------------------------------------------------------------------------- mesg params

def test_params_table1_text_says_yes_with_the_break_point_table(cli):
    code, out, err = cli("params")
    assert code == 0, err
    assert out.rstrip().endswith("meets specs: yes")
    assert "verification on the DSP loop (inner decoupler: damped)" in out
    rows = table_rows(out, "margins at every break point, worst first")
    assert {(r[0], r[1]) for r in rows} == {(d, p) for d in ("digital", "continuous")
                                            for p in BREAK_POINTS}
    # "1024 corners, 0 unstable" of the default box, and the box held in full
    assert re.search(r": 1024 corners, 0 unstable;", out), out
    assert "the design holds the whole box" in out


def test_params_table1_json_meets_every_dsp_spec(cli):
    code, out, err = cli("params", "--format", "json")
    assert code == 0, err
    v = json.loads(out)["verification"]
    assert v["meets_specs"] is True and v["failures"] == []
    assert v["inner_decoupler"] == "damped"
    assert [s["verdict"] for s in v["stability"]] == ["stable", "stable"]
    gm, pm = v["specs"]["min_gain_margin_db"], v["specs"]["min_phase_margin_deg"]
    assert (gm, pm) == (SPEC_GM_DB, SPEC_PM_DEG)
    digital = [bp for bp in v["break_points"] if bp["domain"] == "digital"]
    assert {bp["point"] for bp in digital} == BREAK_POINTS
    for bp in digital:
        assert clean(bp["gain_margin_down_db"]) >= gm, bp["point"]
        assert clean(bp["gain_margin_up_db"]) >= gm, bp["point"]
        assert clean(bp["phase_margin_deg"]) >= pm, bp["point"]
        # the headline figures are the worst over the loops (axes and whirl modes)
        for loop in bp["loops"]:
            assert clean(loop["gain_margin_down_db"]) >= clean(bp["gain_margin_down_db"])
            assert abs(clean(loop["phase_margin_deg"])) >= clean(bp["phase_margin_deg"])
    box = v["box"]
    assert box["vertices"] == 1024 and box["unstable_vertices"] == 0 and box["stable"]
    assert box["worst_damping"] > 0
    assert v["largest_box_scale"] == 1.0


def test_params_text_table_shows_the_json_numbers(cli):
    """The text table is a rendering of the same verification (worst first)."""
    _, text, _ = cli("params")
    _, out, _ = cli("params", "--format", "json")
    bps = json.loads(out)["verification"]["break_points"]
    rows = table_rows(text, "margins at every break point, worst first")
    assert [(r[0], r[1]) for r in rows] == [(bp["domain"], bp["point"]) for bp in bps]
    for row, bp in zip(rows, bps, strict=True):
        down = "inf" if bp["gain_margin_down_db"] is None else f"{bp['gain_margin_down_db']:.2f}"
        assert row[2] == down, (row, bp["point"])


def test_params_dsp_margins_are_below_the_continuous_ones(cli):
    """The DSP adds lag (hold, 0.25 sample of delay; Tustin prewarped at the crossover keeps
    Gc and D exact there): at every break point its phase margin is at most the continuous
    model's, give or take the prewarping elsewhere (10 deg), and its disk margin too.

    Regression: the DSP return ratio at Gc's output once had the sign of -L (142.8 deg,
    23 dB both ways and a disk margin of 1.66 on Table 1, against 33 deg, 14/9 dB when
    scaling Gc's gain in the DSP)."""
    _, out, _ = cli("params", "--format", "json")
    bps = {(bp["domain"], bp["point"]): bp for bp in
           json.loads(out)["verification"]["break_points"]}
    for point in sorted(BREAK_POINTS):
        digital, continuous = bps["digital", point], bps["continuous", point]
        assert clean(digital["phase_margin_deg"]) <= clean(continuous["phase_margin_deg"]) + 10, \
            point
        assert digital["disk"]["alpha"] <= continuous["disk"]["alpha"] + 0.05, point


def test_params_seed_decoupler_says_no_at_the_dac(cli):
    code, out, err = cli("params", "--inner", "seed")
    assert code == 4, err
    assert "meets specs: no" in out and "meets specs: yes" not in out
    failures = failures_in_text(out)
    dac = [f for f in failures if "break point 'dac'" in f and "gain decrease" in f]
    assert dac, failures
    value = float(re.search(r"gain decrease at [0-9.]+ Hz margin ([0-9.]+) dB < 6 dB",
                            dac[0]).group(1))
    assert 0 < value < SPEC_GM_DB
    # every missed spec is listed, not only the worst: the phase margin there too
    assert any("break point 'dac'" in f and "phase at" in f and "< 30 deg" in f
               for f in failures), failures
    # and the box: a corner is named and the largest box held is below 1
    assert any(f.startswith("box (") and "corners unstable" in f for f in failures), failures
    held = float(re.search(r"largest box held: ([0-9.]+) x", out).group(1))
    assert 0 < held < 1


def test_params_30000_rpm_seed_is_no_because_the_dsp_loop_is_unstable(cli, spin_30000):
    code, out, err = cli("params", "--params", spin_30000, "--inner", "seed")
    assert code == 4, err
    assert "meets specs: no" in out and "meets specs: yes" not in out
    failures = failures_in_text(out)
    assert any("digital" in f and "unstable" in f for f in failures), failures
    code, out, _ = cli("params", "--params", spin_30000, "--inner", "seed", "--format", "json")
    assert code == 4
    v = json.loads(out)["verification"]
    assert v["meets_specs"] is False
    digital = next(s for s in v["stability"] if s["domain"] == "digital")
    assert digital["verdict"] == "unstable" and digital["max_abs_z"] > 1
    # no margins and no box from an unstable loop
    assert v["break_points"] == [] and v["box"] is None


def _achieved_lines(text: str) -> list[str]:
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if "achieved on the nominal" in line)
    return [lines[start]] + [line for line in lines[start + 1:start + 5]
                             if line.startswith("    ")]


def test_params_flags_the_design_model_numbers_of_an_unstable_loop(cli, spin_30000):
    """The decoupled-axis margins and stiffness increase are a design model's; when the
    loop itself is unstable each such line says so (no number from an unstable loop
    without saying so), and on a stable loop none does."""
    _, out, _ = cli("params", "--params", spin_30000, "--inner", "seed")
    achieved = _achieved_lines(out)
    assert len(achieved) == 5
    assert all(line.endswith("(UNSTABLE LOOP)") for line in achieved), achieved
    _, out, _ = cli("params")
    assert not any("LOOP)" in line for line in _achieved_lines(out))


def test_params_30000_rpm_default_is_yes_only_if_every_dsp_margin_is_met(cli, spin_30000):
    code, out, err = cli("params", "--params", spin_30000, "--format", "json")
    v = json.loads(out)["verification"]
    assert v["meets_specs"] == (not v["failures"])
    assert code == (0 if v["meets_specs"] else 4), err
    digital = [bp for bp in v["break_points"] if bp["domain"] == "digital"]
    missed = {bp["point"] for bp in digital if misses_spec(bp)}
    if v["meets_specs"]:
        assert [s["verdict"] for s in v["stability"]] == ["stable", "stable"]
        assert {bp["point"] for bp in digital} == BREAK_POINTS
        assert not missed
        assert v["box"]["stable"] and v["box"]["unstable_vertices"] == 0
    else:
        named = set()
        for f in v["failures"]:
            point = re.match(r"DSP break point '(\w+)'", f)
            if point:
                named.add(point.group(1))
            else:
                assert f.startswith("box (") or "unstable" in f, f
        # every break point named misses its spec, every one that misses it is named
        assert named == missed, (named, missed, v["failures"])


# ------------------------------------------------------------------------ mesg stability

def test_stability_digital_table1_prints_every_break_point_worst_first(cli):
    code, out, err = cli("stability", "--domain", "digital")
    assert code == 0, err
    rows = table_rows(out, "margins at every break point, worst first")
    assert {r[1] for r in rows} == BREAK_POINTS and {r[0] for r in rows} == {"digital"}
    worst = re.search(r"^worst: .* at the (\w+) \(digital\)$", out, re.M)
    assert worst and worst.group(1) == rows[0][1], out


def test_stability_seed_zoh_is_unstable_and_has_no_margins(cli):
    code, out, err = cli("stability", "--inner", "seed", "--loop", "inner", "--domain",
                         "digital", "--method", "zoh")
    assert code == 3, err
    assert "no margins: the loop is unstable" in out
    assert "margins at every break point" not in out


# ----------------------------------------------------------------------- mesg robustness

def test_robustness_small_box_damped_is_robust(cli):
    code, out, err = cli(*FAST, *SMALL_BOX, "--format", "json")
    assert code == 0, err
    s = json.loads(out)
    assert s["vertices"] == 4 and s["unstable_vertices"] == 0 and s["stable"] is True
    assert s["inner_decoupler"] == "damped" and s["domain"] == "digital"
    assert set(s["worst_point"]) == {"true.Kv", "estimate.Je"}
    assert s["worst_point"] == s["worst_vertex"]  # no local search
    assert 0 < s["worst_damping"] <= s["nominal_damping"]
    assert s["dac_margins_at_worst_point"]["point"] == "dac"


def test_robustness_seed_is_destabilised_by_a_low_torquer_gain(cli):
    code, out, err = cli(*FAST, "--inner", "seed", "--range", "true.Kv=0.8:1.2",
                         "--format", "json")
    assert code == 3, err
    s = json.loads(out)
    assert s["vertices"] == 2 and s["unstable_vertices"] == 1 and s["stable"] is False
    assert s["worst_point"] == {"true.Kv": 0.8}
    assert s["worst_damping"] < 0 < s["nominal_damping"]
    assert s["dac_margins_at_worst_point"] is None  # no margins of an unstable loop
    code, text, _ = cli(*FAST, "--inner", "seed", "--range", "true.Kv=0.8:1.2")
    assert code == 3
    assert "worst point: true.Kv x0.8" in text
    assert "no margins at the worst point: it is unstable" in text
    assert text.rstrip().endswith("robustly stable over the box: no")


def test_robustness_worst_point_is_unstable_through_mesg_stability(cli, tmp_path):
    """Independent route: the seed's loop with the true Kv 20 % low (the designer still
    believes Table 1) is unstable for ``mesg stability`` too, and 20 % high is not."""
    nominal = tmp_path / "nominal.toml"
    nominal.write_text("[electronics]\nKv = 1.94e-9\n", encoding="utf-8")
    for factor, status in ((0.8, 3), (1.2, 0)):
        plant = tmp_path / f"kv{factor}.toml"
        plant.write_text(f"[electronics]\nKv = {1.94e-9 * factor!r}\n", encoding="utf-8")
        code, out, err = _main(["stability", "--params", plant, "--nominal", nominal,
                                "--inner", "seed", "--loop", "inner", "--domain", "digital"])
        assert code == status, (factor, err, out[-300:])


def test_robustness_map_writes_a_png_damped(cli, tmp_path):
    png = tmp_path / "map.png"
    code, out, err = cli(*FAST, "--map", "Kv,spin_rpm", *MAP_BOX, "--map-points", 5,
                         "--out", png, "--format", "json")
    assert code == 0, err
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    m = json.loads(out)["map"]
    assert m["dimensions"] == ["true.Kv", "true.spin_rpm"] and m["file"] == str(png)
    assert 0.0 <= m["unstable_fraction"] <= 1.0
    assert m["unstable_fraction"] == 0.0  # the damped design holds the whole default box


def test_robustness_map_seed_has_an_unstable_region(cli, tmp_path):
    png = tmp_path / "seed.png"
    code, out, err = cli(*FAST, "--inner", "seed", "--map", "true.Kv,true.spin_rpm",
                         *MAP_BOX, "--map-points", 5, "--out", png, "--format", "json")
    assert code == 3, err
    assert png.read_bytes()[:8] == PNG_SIGNATURE
    fraction = json.loads(out)["map"]["unstable_fraction"]
    assert 0.0 < fraction < 1.0  # the centre (nominal) is stable
    assert math.isclose(fraction * 25, round(fraction * 25))  # a 5 x 5 grid


def test_robustness_true_ranges_are_around_the_params_set_not_the_nominal(cli, tmp_path):
    """--params is the true plant, --nominal the designer's belief: a true Kv 17.5 % low
    with the seed's D is unstable in the DSP, so a box around it is not robust (it was
    "yes": the true ranges were put around the nominal set and --params was dropped)."""
    true = tmp_path / "low_kv.toml"
    true.write_text("[electronics]\nKv = 1.6e-9\n", encoding="utf-8")
    belief = tmp_path / "nominal_kv.toml"
    belief.write_text("[electronics]\nKv = 1.94e-9\n", encoding="utf-8")
    code, _, _ = cli("stability", "--params", true, "--nominal", belief, "--loop", "inner",
                     "--inner", "seed", "--domain", "digital")
    assert code == 3
    code, out, err = cli(*FAST, "--params", true, "--nominal", belief, "--inner", "seed",
                         "--range", "true.Kv=0.99:1.01")
    assert code == 3, err
    assert "robustly stable over the box: no" in out
    assert "no margins at the worst point: it is unstable" in out


def test_robustness_continuous_domain(cli):
    code, out, err = cli(*FAST, "--domain", "continuous", "--inner", "seed",
                         "--range", "true.Kv=0.8:1.2", "--format", "json")
    # DESIGN: the continuous seed loop goes unstable for a Kv about 7 % low
    assert code == 3, err
    s = json.loads(out)
    assert s["domain"] == "continuous" and s["worst_point"] == {"true.Kv": 0.8}


def test_robustness_box_file_is_the_same_box_as_the_ranges(cli, tmp_path):
    box = tmp_path / "box.toml"
    box.write_text("[true]\nKv = [0.8, 1.2]\n[estimate]\nJe = [0.95, 1.05]\n",
                   encoding="utf-8")
    code, out, err = cli(*FAST, "--box", box, "--format", "json")
    assert code == 0, err
    _, ranges, _ = cli(*FAST, *SMALL_BOX, "--format", "json")
    assert json.loads(out) == json.loads(ranges)


# ------------------------------------------------------------------------- bad arguments

BAD = [
    (["--range", "Kv"], 2, ["--range", "'Kv'"]),
    (["--range", "true.Kv=a:b"], 2, ["--range", "'true.Kv=a:b'"]),
    (["--range", "true.Foo=0.9:1.1"], 2, ["--range", "true.Foo", "'Foo'"]),
    (["--range", "true.Kv=1.2:0.8"], 2, ["--range", "true.Kv", "1.2", "0.8"]),
    (["--range", "true.Kv=0.8:1.2", "--range", "true.Kv=0.9:1.1"], 2, ["--range", "true.Kv",
                                                                         "twice"]),
    (["--range", "true.Kv=0.8:1.2", "--map", "Kv", "--out", "m.png"], 2, ["--map", "'Kv'"]),
    (["--range", "true.Kv=0.8:1.2", "--map", "Kv,Kv", "--out", "m.png"], 2,
     ["--map", "'Kv,Kv'"]),
    (["--range", "true.Kv=0.8:1.2", "--map", "Kv,", "--out", "m.png"], 2, ["--map", "'Kv,'"]),
    (["--range", "true.Kv=0.8:1.2", "--map", "Kv,Je", "--out", "m.png"], 2,
     ["--map", "'true.Je'"]),
    (MAP_BOX + ["--map", "Kv,spin_rpm"], 2, ["--map", "--out"]),
    (["--out", "x.txt"], 2, ["--out", "--map"]),
    (MAP_BOX + ["--map", "Kv,spin_rpm", "--out", "x.txt"], 2, ["--out", "'x.txt'"]),
    (MAP_BOX + ["--map", "Kv,spin_rpm", "--out", "m.png", "--map-points", "1"], 2,
     ["--map-points", "1"]),
    (["--domain", "continuous", "--method", "zoh"], 2, ["--method", "zoh", "continuous"]),
    (["--local-evaluations", "-1"], 2, ["--local-evaluations", "-1"]),
]


@pytest.mark.parametrize("args, status, fragments", BAD,
                         ids=[" ".join(a) for a, _, _ in BAD])
def test_bad_arguments_are_one_line(capsys, tmp_path, monkeypatch, args, status, fragments):
    monkeypatch.chdir(tmp_path)  # nothing may be written, and m.png would land here
    code, out, err = run(capsys, *FAST, *args)
    assert code == status, err
    assert_one_line(err, *fragments)
    assert out == ""
    assert list(tmp_path.iterdir()) == []


def test_missing_box_file_is_exit_1(capsys, tmp_path):
    missing = tmp_path / "missing.toml"
    code, out, err = run(capsys, *FAST, "--box", missing)
    assert code == 1
    assert_one_line(err, str(missing), "box file")
    assert out == ""


@pytest.mark.parametrize("text, fragments", [
    ("[bogus]\nKv = [0.8, 1.2]\n", ["[bogus]", "[true], [estimate]"]),
    ("[true]\nFoo = [0.9, 1.1]\n", ["true.Foo", "'Foo'"]),
    ("[true]\nKv = [0.8]\n", ["[true] Kv", "[0.8]"]),
    ("[true]\nKv = [1.2, 0.8]\n", ["true.Kv", "1.2", "0.8"]),
    ("", ["no ranges"]),
])
def test_bad_box_file_names_the_file_and_the_entry(capsys, tmp_path, text, fragments):
    box = tmp_path / "box.toml"
    box.write_text(text, encoding="utf-8")
    code, out, err = run(capsys, *FAST, "--box", box)
    assert code == 2
    assert_one_line(err, "--box", str(box), *fragments)
    assert out == ""


def test_box_file_that_is_not_toml_is_exit_1(capsys, tmp_path):
    box = tmp_path / "box.toml"
    box.write_text("[true\n", encoding="utf-8")
    code, _, err = run(capsys, *FAST, "--box", box)
    assert code == 1
    assert_one_line(err, str(box), "TOML")


def test_box_and_range_together_are_refused(capsys, tmp_path):
    box = tmp_path / "box.toml"
    box.write_text("[true]\nKv = [0.8, 1.2]\n", encoding="utf-8")
    code, _, err = run(capsys, *FAST, "--box", box, "--range", "true.Kv=0.8:1.2")
    assert code == 2
    assert_one_line(err, "--range", "--box")
