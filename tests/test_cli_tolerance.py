"""``mesg tolerance`` end to end, in-process (``mesg.cli.main``).

A small spec (Kv per axis and the mount misalignment; the scale factor and the rate
coupling at 1 Hz; 500 samples in blocks of 128: 4 chunks) is run once in this process
(memoised), then:

* the yield line and the per-requirement lines agree with tolerance.json, the progress
  goes to stderr one line per chunk, the run folder holds the report;
* ``--workers 2 --executor processes`` (and another chunking) gives the same samples bit
  for bit and the same tolerance.json yields, ranking and worst samples;
* ``--resume`` after a run keeps its chunks and redoes a missing one;
* every error is one line on stderr, no traceback, with the exit status of mesg.cli's
  EPILOG (2: bad arguments; 1: a bad file or value) and nothing written;
* ``mesg tolerance --help`` shows --resume and the epilog.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
from pathlib import Path

import pytest
from support.cli import assert_one_line, run

from mesg.cli import main
from mesg.cli.tolerance import TOLERANCE_EPILOG
from mesg.io.atomic import MARKER
from mesg.tolerance.run import read_columns

SAMPLES = 500
SPEC = """\
[sampling]
seed = 3
block = 128

[parameters.Kv]
distribution = "normal"
sigma = 0.02
axes = "each"

[parameters.misalignment]
distribution = "normal"
sigma = 1e-3

[[requirements]]
metric = "scale_factor"
frequency_hz = 1.0
within = 2.0

[[requirements]]
metric = "rate_coupling"
frequency_hz = 1.0
max = -50.0
"""
PERCENT = r"(\d+\.\d\d)"
YIELD_LINE = re.compile(
    rf"tolerance: (\d+)/(\d+) samples meet every requirement: yield {PERCENT} % "
    rf"\(95 % Wilson {PERCENT}–{PERCENT} %\); (\d+) chunks evaluated, (\d+) kept, "
    r"\d+\.\d s, (.+)")
REQUIREMENT_LINE = re.compile(rf"  (.+): {PERCENT} % \({PERCENT}–{PERCENT} %\)")
REPORT_FILES = {"report.html", "report.md", "tolerance.json", "histograms.png",
                "histograms.svg", "sensitivity.png", "sensitivity.svg", "nominal.toml",
                "worst", "run.json", "samples", MARKER, ".lock"}


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("cli-tolerance")
    spec = folder / "spec.toml"
    spec.write_text(SPEC, encoding="utf-8")
    unknown = folder / "unknown.toml"
    unknown.write_text(SPEC.replace("seed = 3\n", "seed = 3\nbogus_key = 1\n"),
                       encoding="utf-8")
    bad_sigma = folder / "bad-sigma.toml"
    bad_sigma.write_text(SPEC.replace("sigma = 0.02", "sigma = -0.02"), encoding="utf-8")
    not_toml = folder / "not-toml.toml"
    not_toml.write_text("[sampling\nseed = 3\n", encoding="utf-8")
    no_params = folder / "no-params.toml"
    no_params.write_text('[design]\nparams = "nowhere.toml"\n\n' + SPEC, encoding="utf-8")
    return {"spec": spec, "unknown": unknown, "bad_sigma": bad_sigma, "not_toml": not_toml,
            "no_params": no_params, "root": folder}


@pytest.fixture(scope="module")
def cli():
    """Memoised runs: cli(capsys, *args) -> (exit status, stdout, stderr)."""
    cache: dict[tuple[str, ...], tuple[int, str, str]] = {}

    def call(capsys, *args):
        key = tuple(str(a) for a in args)
        if key not in cache:
            cache[key] = run(capsys, *key)
        return cache[key]

    return call


@pytest.fixture(scope="module")
def baseline_dir(files) -> Path:
    return files["root"] / "baseline"


def baseline(cli, capsys, files, baseline_dir):
    return cli(capsys, "tolerance", "--spec", files["spec"], "--samples", SAMPLES,
               "--out", baseline_dir)


def _json(folder: Path) -> dict:
    return json.loads((folder / "tolerance.json").read_text(encoding="utf-8"))


def _percent(x: float) -> str:
    from mesg.tolerance.report import percent

    return percent(x)[:-2]


def test_a_run_prints_the_yield_line(cli, capsys, files, baseline_dir):
    code, out, err = baseline(cli, capsys, files, baseline_dir)
    assert code == 0, err
    lines = out.splitlines()
    m = YIELD_LINE.fullmatch(lines[0])
    assert m, lines[0]
    doc = _json(baseline_dir)
    overall = doc["yield"][0]
    assert (int(m[1]), int(m[2])) == (overall["passes"], SAMPLES)
    assert m[3] == _percent(overall["yield"])
    assert (m[4], m[5]) == tuple(map(_percent, overall["wilson_95"]))
    assert (int(m[6]), int(m[7]), m[8]) == (4, 0, "in-process")
    # one line per requirement, in the spec's order, as tolerance.json has them
    assert len(lines) == 1 + len(doc["yield"])  # the yield line, each requirement, report
    for line, row in zip(lines[1:-1], doc["yield"][1:], strict=True):
        r = REQUIREMENT_LINE.fullmatch(line)
        assert r, line
        assert r[1] == row["requirement"] and r[2] == _percent(row["yield"])
        assert (r[3], r[4]) == tuple(map(_percent, row["wilson_95"]))
    assert lines[-1] == f"report: {baseline_dir}/report.html, tolerance.json, worst/*.toml"
    # the spec is not trivial: some samples pass, some fail
    assert 0 < overall["passes"] < SAMPLES
    # progress: one line per chunk on stderr (not a terminal), the last one complete
    progress = err.splitlines()
    assert len(progress) == 5
    assert all(re.match(rf"tolerance: {i + 1}/4 chunks, ", p)
               for i, p in enumerate(progress[:4]))
    assert f"{SAMPLES}/{SAMPLES} samples" in progress[3]
    assert progress[4].startswith("tolerance: writing the report")
    assert {p.name for p in baseline_dir.iterdir()} == REPORT_FILES
    assert len(list((baseline_dir / "worst").glob("worst-*.toml"))) == 5
    assert read_columns(baseline_dir)["sample"].size == SAMPLES


@pytest.mark.slow
def test_local_processes_give_the_in_process_numbers(cli, capsys, files, baseline_dir,
                                                     tmp_path):
    """--workers 2 --executor processes, in chunks of 2 blocks: the same samples bit for
    bit and the same yields, ranking and worst samples as the in-process run."""
    code, _, err = baseline(cli, capsys, files, baseline_dir)
    assert code == 0, err
    folder = tmp_path / "processes"
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", SAMPLES,
                         "--workers", 2, "--executor", "processes", "--chunk-blocks", 2,
                         "--quiet", "--out", folder)
    assert code == 0, err
    assert err == ""  # --quiet
    m = YIELD_LINE.fullmatch(out.splitlines()[0])
    assert m and (int(m[6]), int(m[7]), m[8]) == (2, 0, "2 local processes")
    ours, theirs = _json(folder), _json(baseline_dir)
    assert ours["executor"] == "2 local processes"
    for key in ("yield", "ranking", "worst", "sensitivities", "stability"):
        assert ours[key] == theirs[key], key
    a, b = read_columns(folder), read_columns(baseline_dir)
    assert set(a) == set(b)
    for name in a:
        assert a[name].tobytes() == b[name].tobytes(), name


def test_resume_after_a_run(cli, capsys, files, baseline_dir, tmp_path):
    """--resume on a copy of the complete run with one chunk's file removed: 3 chunks
    kept, 1 evaluated, the same yields; with another sample count it is refused."""
    code, _, err = baseline(cli, capsys, files, baseline_dir)
    assert code == 0, err
    folder = tmp_path / "resumed"
    shutil.copytree(baseline_dir, folder)
    (folder / ".lock").unlink()
    (folder / "samples" / "part-000002.parquet").unlink()
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", SAMPLES,
                         "--resume", "--quiet", "--out", folder)
    assert code == 0, err
    m = YIELD_LINE.fullmatch(out.splitlines()[0])
    assert m and (int(m[6]), int(m[7])) == (1, 3)
    assert _json(folder)["yield"] == _json(baseline_dir)["yield"]
    assert (folder / "samples" / "part-000002.parquet").is_file()
    # nothing to do: every chunk kept
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", SAMPLES,
                         "--resume", "--quiet", "--out", folder)
    assert code == 0, err
    m = YIELD_LINE.fullmatch(out.splitlines()[0])
    assert m and (int(m[6]), int(m[7])) == (0, 4)
    before = sorted(p.name for p in (folder / "samples").iterdir())
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", 400,
                         "--resume", "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", "--resume", "samples", "500", "400")
    assert sorted(p.name for p in (folder / "samples").iterdir()) == before


@pytest.mark.parametrize(("args", "status", "fragments"), [
    (["--spec", "{spec}", "--samples", "0", "--out", "{out}"], 2, ["--samples", "'0'"]),
    (["--spec", "{spec}", "--samples", "many", "--out", "{out}"], 2, ["--samples", "many"]),
    (["--spec", "{spec}", "--samples", "10"], 2, ["--out", "required"]),
    (["--spec", "{missing}", "--samples", "10", "--out", "{out}"], 1,
     ["mesg: error: ", "no such tolerance spec"]),
    (["--spec", "{unknown}", "--samples", "10", "--out", "{out}"], 1,
     ["mesg: error: ", "bogus_key", "unknown key"]),
    (["--spec", "{bad_sigma}", "--samples", "10", "--out", "{out}"], 1,
     ["mesg: error: ", "[parameters.Kv] sigma", "expected > 0"]),
    (["--spec", "{not_toml}", "--samples", "10", "--out", "{out}"], 1,
     ["mesg: error: ", "not valid TOML"]),
    (["--spec", "{no_params}", "--samples", "10", "--out", "{out}"], 1,
     ["mesg: error: ", "nowhere.toml"]),
    (["--spec", "{spec}", "--samples", "10", "--executor", "processes", "--out", "{out}"],
     2, ["--executor processes", "--workers"]),
    (["--spec", "{spec}", "--samples", "10", "--workers", "2", "--scheduler",
      "tcp://127.0.0.1:1", "--out", "{out}"], 2, ["--scheduler", "--workers",
                                                  "not allowed"]),
    (["--spec", "{spec}", "--samples", "10", "--workers", "0", "--out", "{out}"], 2,
     ["--workers", "'0'"]),
    (["--spec", "{spec}", "--samples", "10", "--chunk-blocks", "0", "--out", "{out}"], 2,
     ["--chunk-blocks", "'0'"]),
    (["--spec", "{spec}", "--samples", "10", "--out", "{missing_parent}"], 1,
     ["mesg: error: ", "does not exist"]),
], ids=["samples-0", "samples-word", "no-out", "missing-spec", "unknown-key", "bad-sigma",
        "not-toml", "missing-params", "processes-without-workers", "workers-and-scheduler",
        "workers-0", "chunk-blocks-0", "missing-parent"])
def test_errors_are_one_line(capsys, files, tmp_path, args, status, fragments):
    """One line on stderr, no traceback, the right status, nothing on stdout, no folder
    written."""
    out_dir, missing_parent = tmp_path / "out", tmp_path / "no" / "such" / "run"
    names = {"out": out_dir, "missing": tmp_path / "nosuch.toml",
             "missing_parent": missing_parent, **files}
    argv = ["tolerance", *(a.format(**names) for a in args)]
    code, out, err = run(capsys, *argv)
    assert code == status, (code, err)
    assert out == ""
    assert_one_line(err, *fragments)
    assert not out_dir.exists() and not missing_parent.parent.exists()


def test_processes_without_workers_names_the_command(capsys, files, tmp_path):
    code, _, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", 10,
                       "--executor", "processes", "--out", tmp_path / "out")
    assert code == 2
    assert err.startswith("mesg tolerance: ")


def test_a_foreign_folder_is_refused_untouched(capsys, files, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "notes.txt").write_text("keep me", encoding="utf-8")
    (folder / "sub").mkdir()
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", 10,
                         "--out", folder)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", str(folder), MARKER, "not empty")
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt", "sub"]
    assert (folder / "notes.txt").read_text(encoding="utf-8") == "keep me"
    assert not any((folder / "sub").iterdir())


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_scheduler_at_a_closed_port(capsys, files, tmp_path):
    """Nothing listens there: after dask's 10 s connect timeout, one line naming the
    address, exit 1, no run folder."""
    address = f"tcp://127.0.0.1:{_closed_port()}"
    out_dir = tmp_path / "out"
    code, out, err = run(capsys, "tolerance", "--spec", files["spec"], "--samples", 10,
                         "--scheduler", address, "--out", out_dir)
    assert code == 1 and out == ""
    assert_one_line(err, "mesg: error: ", f"--scheduler {address}", "cannot reach")
    assert not out_dir.exists()


def test_help_mentions_resume_and_the_epilog(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["tolerance", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    for option in ("--spec", "--samples", "--workers", "--scheduler", "--executor",
                   "--chunk-blocks", "--resume", "--out", "--quiet"):
        assert option in text, option
    assert re.search(r"--resume\s+keep the complete chunks", text)
    assert TOLERANCE_EPILOG.strip() in text
    assert "docs/tolerance.md" in text and "where the samples are evaluated:" in text
    # and the command is in mesg's own help
    with pytest.raises(SystemExit):
        main(["--help"])
    assert re.search(r"^\s+tolerance\s+Monte Carlo", capsys.readouterr().out, re.M)
