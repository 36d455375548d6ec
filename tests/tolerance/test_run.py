"""mesg.tolerance.run in process: the Parquet run folder, its columns, chunking, prefix
and resume properties, and the folder's safety checks."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import mesg
from mesg.errors import ConfigurationError, OutputError
from mesg.io.atomic import MARKER
from mesg.tolerance.run import (
    MANIFEST,
    MAX_SAMPLES,
    SAMPLES,
    RunFolder,
    read_columns,
    run_tolerance,
)
from mesg.tolerance.spec import spec_from_mapping

SAMPLES_N = 300  # block 64: blocks 0..4, the last one 44 rows (a short block)
BLOCK = 64

FREQUENCY_COLUMNS = ("rate_coupling_db@1Hz", "position_coupling_db@1Hz",
                     "position_attenuation_db@1Hz", "scale_factor_x_pct@1Hz",
                     "scale_factor_y_pct@1Hz", "scale_factor_pct@1Hz")
PASS_COLUMNS = ("pass:rate_coupling_db@1Hz", "pass:position_attenuation_db@1Hz",
                "pass:scale_factor_pct@1Hz", "pass:stable_digital")
X_COLUMNS = ("x:Je.x", "x:Je.y", "x:C", "x:Kv", "x:Ks", "x:pickoff_skew", "x:misalignment")


def mapping(seed: int = 20261216, block: int = BLOCK) -> dict:
    return {
        "sampling": {"seed": seed, "block": block},
        "parameters": {
            "Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
            "C": {"distribution": "uniform", "low": -0.05, "high": 0.05},
            "Kv": {"distribution": "normal", "sigma": 0.01},
            "Ks": {"distribution": "truncnormal", "sigma": 0.01, "low": -0.02, "high": 0.02},
            "pickoff_skew": {"distribution": "uniform", "low": -1e-3, "high": 1e-3},
            "misalignment": {"distribution": "normal", "sigma": 1e-3},
        },
        "correlations": {"Je.x:Je.y": 0.5},
        "requirements": [
            {"metric": "rate_coupling", "frequency_hz": 1.0, "max": -50.0},
            {"metric": "position_attenuation", "frequency_hz": 1.0, "min": 40.0},
            {"metric": "scale_factor", "frequency_hz": 1.0, "within": 2.0},
            {"metric": "stable", "domain": "digital"},
        ],
    }


def assert_same_columns(ours: dict, theirs: dict, rows: slice | None = None) -> None:
    """Every column equal bit for bit (same names, dtypes, NaN where NaN, same bytes)."""
    assert set(ours) == set(theirs)
    for name in ours:
        a = ours[name]
        b = theirs[name] if rows is None else theirs[name][rows]
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
        assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes(), name


@pytest.fixture(scope="module")
def nominal():
    return mesg.load_params()


@pytest.fixture(scope="module")
def spec():
    return spec_from_mapping(mapping(), source="test spec")


@pytest.fixture(scope="module")
def reference(tmp_path_factory, spec, nominal):
    """A run of SAMPLES_N samples, one block per chunk: (folder, result, columns)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    result = run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=1)
    return out, result, read_columns(out)


def part_files(folder: Path) -> list[str]:
    return sorted(p.name for p in (folder / SAMPLES).glob("part-*.parquet"))


# -- the columns -----------------------------------------------------------------------

def test_columns_of_a_run(reference):
    out, result, columns = reference
    expected = {"sample", *X_COLUMNS, *FREQUENCY_COLUMNS, "stability_continuous",
                "max_real", "stability_digital", "max_abs_z", *PASS_COLUMNS, "pass",
                "worst_margin"}
    assert expected <= set(columns), sorted(expected - set(columns))
    # every pass: column is one of the spec's requirements
    assert {name for name in columns if name.startswith("pass:")} == set(PASS_COLUMNS)
    for name, values in columns.items():
        assert values.shape == (SAMPLES_N,), name
    assert columns["sample"].dtype == np.int64
    assert np.array_equal(columns["sample"], np.arange(SAMPLES_N))
    assert columns["stability_continuous"].dtype == np.int8
    assert columns["stability_digital"].dtype == np.int8
    assert columns["pass"].dtype == np.bool_
    # every requirement asked for: both stability domains computed
    assert np.all(columns["stability_continuous"] >= 0)
    assert np.all(columns["stability_digital"] >= 0)
    assert np.all(np.isfinite(columns["max_real"])) and np.all(np.isfinite(columns["max_abs_z"]))
    # the deviations vary and are not one value repeated
    for name in X_COLUMNS:
        assert np.unique(columns[name]).size == SAMPLES_N, name
    assert result.samples == SAMPLES_N
    assert result.chunks == -(-SAMPLES_N // BLOCK) == 5
    assert result.reused == 0
    assert result.executor == "in-process"
    assert result.folder == Path(os.path.realpath(out))
    assert part_files(out) == [f"part-{i:06d}.parquet" for i in range(5)]
    assert (out / MARKER).is_file() and (out / MANIFEST).is_file()


def test_read_selected_columns(reference):
    out, _, columns = reference
    some = read_columns(out, ["pass", "x:C"])
    assert set(some) == {"sample", "pass", "x:C"}
    for name in some:
        assert np.array_equal(some[name], columns[name])


def test_pass_is_the_and_of_the_requirements(reference):
    _, _, columns = reference
    every = np.logical_and.reduce([columns[name] for name in PASS_COLUMNS])
    assert np.array_equal(columns["pass"], every)
    # both verdicts occur, so the comparison means something
    assert 0 < columns["pass"].sum() < SAMPLES_N
    # each verdict against its metric, independently of mesg's margins
    stable = columns["stability_continuous"] == 0
    assert np.array_equal(columns["pass:rate_coupling_db@1Hz"],
                          stable & (columns["rate_coupling_db@1Hz"] <= -50.0))
    assert np.array_equal(columns["pass:position_attenuation_db@1Hz"],
                          stable & (columns["position_attenuation_db@1Hz"] >= 40.0))
    assert np.array_equal(columns["pass:scale_factor_pct@1Hz"],
                          stable & (np.abs(columns["scale_factor_pct@1Hz"]) <= 2.0))
    assert np.array_equal(columns["pass:stable_digital"], columns["stability_digital"] == 0)
    assert np.all(columns["worst_margin"][columns["pass"]] >= 0)
    assert np.all(columns["worst_margin"][~columns["pass"]] < 0)


def test_an_unstable_sample_fails_every_frequency_requirement(tmp_path, nominal):
    """Kn up to 4x its nominal value: some continuous loops unstable (and no stability
    requirement on the continuous loop: the flag comes from the frequency rule alone)."""
    wide = spec_from_mapping({
        "sampling": {"seed": 7, "block": BLOCK},
        "parameters": {"Kn": {"distribution": "uniform", "low": -0.5, "high": 3.0}},
        "requirements": [
            {"metric": "rate_coupling", "frequency_hz": 1.0, "max": -50.0},
            {"metric": "scale_factor", "frequency_hz": 10.0, "within": 50.0},
            {"metric": "stable", "domain": "digital"},
        ]})
    run_tolerance(wide, nominal, 200, tmp_path / "run")
    columns = read_columns(tmp_path / "run")
    unstable = columns["stability_continuous"] != 0
    assert 0 < unstable.sum() < unstable.size
    frequency = ("pass:rate_coupling_db@1Hz", "pass:scale_factor_pct@10Hz")
    for name in frequency:
        assert not columns[name][unstable].any(), name
        assert columns[name][~unstable].any(), name
    # their numbers are kept, and some would have met the limit by value alone
    would_pass = unstable & (columns["rate_coupling_db@1Hz"] <= -50.0)
    assert would_pass.any()
    assert np.all(np.isfinite(columns["rate_coupling_db@1Hz"][unstable]))
    assert not columns["pass"][unstable].any()
    assert np.all(columns["worst_margin"][unstable] == -np.inf)
    assert np.array_equal(columns["pass"], np.logical_and.reduce(
        [columns[name] for name in (*frequency, "pass:stable_digital")]))


# -- the same numbers however the run is cut ----------------------------------------------

@pytest.mark.parametrize("chunk_blocks", [1, 2, 5, None])
def test_chunking_changes_no_number(tmp_path, spec, nominal, reference, chunk_blocks):
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run",
                           chunk_blocks=chunk_blocks)
    if chunk_blocks is not None:
        assert result.chunks == -(-5 // chunk_blocks)
        assert len(part_files(tmp_path / "run")) == result.chunks
    assert_same_columns(read_columns(tmp_path / "run"), reference[2])


@pytest.mark.parametrize("samples", [SAMPLES_N + 100, 2 * BLOCK * 5])
def test_a_shorter_run_is_a_prefix_of_a_longer_one(tmp_path, spec, nominal, reference,
                                                   samples):
    """N = 300 ends inside block 4 (44 of its 64 rows): those rows are the full block's
    first rows in a longer run."""
    run_tolerance(spec, nominal, samples, tmp_path / "long", chunk_blocks=3)
    longer = read_columns(tmp_path / "long")
    assert np.array_equal(longer["sample"], np.arange(samples))
    assert_same_columns(reference[2], longer, slice(0, SAMPLES_N))


def test_a_single_sample_run(tmp_path, spec, nominal, reference):
    run_tolerance(spec, nominal, 1, tmp_path / "one")
    assert_same_columns(read_columns(tmp_path / "one"), reference[2], slice(0, 1))


def test_another_seed_gives_other_samples(tmp_path, nominal, reference):
    other = spec_from_mapping(mapping(seed=1))
    run_tolerance(other, nominal, SAMPLES_N, tmp_path / "run")
    columns = read_columns(tmp_path / "run")
    assert not np.any(columns["x:C"] == reference[2]["x:C"])


# -- resume ---------------------------------------------------------------------------------

def damaged_copy(reference, tmp_path) -> Path:
    """The reference run copied, part 1 deleted and part 3 overwritten with garbage."""
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    (out / ".lock").unlink(missing_ok=True)
    (out / SAMPLES / "part-000001.parquet").unlink()
    (out / SAMPLES / "part-000003.parquet").write_bytes(b"PAR1 this is not a parquet file")
    return out


def test_resume_redoes_the_missing_and_broken_chunks_only(tmp_path, spec, nominal, reference):
    out = damaged_copy(reference, tmp_path)
    kept = {name: os.stat(out / SAMPLES / name)
            for name in ("part-000000.parquet", "part-000002.parquet", "part-000004.parquet")}
    calls = []
    result = run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=1, resume=True,
                           progress=lambda line, final: calls.append((line, final)))
    assert result.chunks == 5
    assert result.reused == 3
    assert [final for _, final in calls] == [False, True]
    assert "5/5 chunks" in calls[-1][0] and f"{SAMPLES_N}/{SAMPLES_N} samples" in calls[-1][0]
    for name, before in kept.items():  # the kept files were not rewritten
        after = os.stat(out / SAMPLES / name)
        assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns), name
    assert_same_columns(read_columns(out), reference[2])
    # a complete run resumed: everything kept, nothing evaluated
    again = run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=1, resume=True)
    assert again.reused == 5
    assert_same_columns(read_columns(out), reference[2])


def test_resume_of_an_empty_folder_is_a_fresh_run(tmp_path, spec, nominal, reference):
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "new", chunk_blocks=1,
                           resume=True)
    assert result.reused == 0
    assert_same_columns(read_columns(tmp_path / "new"), reference[2])


def test_an_incomplete_run_cannot_be_read(tmp_path, reference):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    (out / SAMPLES / "part-000002.parquet").unlink()
    with pytest.raises(OutputError, match="--resume"):
        read_columns(out)


def test_a_run_with_a_truncated_part_cannot_be_read(tmp_path, reference):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    part = out / SAMPLES / "part-000002.parquet"
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    with pytest.raises(OutputError, match="--resume"):
        read_columns(out)


def test_no_run_to_read(tmp_path):
    with pytest.raises(OutputError, match="no tolerance run"):
        read_columns(tmp_path)


@pytest.mark.parametrize(("change", "key"), [({"seed": 1}, "digest"),
                                            ({"block": 32}, "digest")])
def test_resume_of_another_spec_is_refused(tmp_path, nominal, reference, change, key):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    manifest = (out / MANIFEST).read_bytes()
    other = spec_from_mapping(mapping(**change))
    with pytest.raises(ConfigurationError, match=key):
        run_tolerance(other, nominal, SAMPLES_N, out, chunk_blocks=1, resume=True)
    # nothing of the earlier run was touched
    assert (out / MANIFEST).read_bytes() == manifest
    assert_same_columns(read_columns(out), reference[2])


@pytest.mark.parametrize(("kwargs", "key"), [({"samples": SAMPLES_N + 1}, "samples"),
                                            ({"chunk_blocks": 2}, "chunk_blocks")])
def test_resume_with_other_samples_or_chunking_is_refused(tmp_path, spec, nominal,
                                                          reference, kwargs, key):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    args = {"samples": SAMPLES_N, "chunk_blocks": 1, **kwargs}
    with pytest.raises(ConfigurationError, match=key):
        run_tolerance(spec, nominal, args["samples"], out, chunk_blocks=args["chunk_blocks"],
                      resume=True)
    assert_same_columns(read_columns(out), reference[2])


def test_resume_on_another_nominal_set_is_refused(tmp_path, spec, reference):
    from mesg.params import params_from_mapping

    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    other = params_from_mapping({"rotor": {"spin_rpm": 20000.0}})
    with pytest.raises(ConfigurationError, match="nominal_set"):
        run_tolerance(spec, other, SAMPLES_N, out, chunk_blocks=1, resume=True)


def test_a_run_without_resume_replaces_an_earlier_one(tmp_path, spec, nominal, reference):
    out = tmp_path / "run"
    other = spec_from_mapping(mapping(seed=5))
    first = run_tolerance(other, nominal, 7 * BLOCK + 3, out, chunk_blocks=1)
    assert first.chunks == 8
    result = run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=1)
    assert result.reused == 0
    assert part_files(out) == [f"part-{i:06d}.parquet" for i in range(5)]
    assert_same_columns(read_columns(out), reference[2])
    # the same spec again without resume: evaluated again, not reused
    again = run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=2)
    assert again.reused == 0 and again.chunks == 3
    assert part_files(out) == [f"part-{i:06d}.parquet" for i in range(3)]
    assert_same_columns(read_columns(out), reference[2])


# -- the progress callback ------------------------------------------------------------------

def test_progress_once_per_chunk_final_last(tmp_path, spec, nominal):
    calls = []
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run", chunk_blocks=2,
                           progress=lambda line, final: calls.append((line, final)))
    assert result.chunks == 3
    assert [final for _, final in calls] == [False, False, True]
    for i, (line, _) in enumerate(calls, start=1):
        assert f"{i}/3 chunks" in line
    assert f"{SAMPLES_N}/{SAMPLES_N} samples" in calls[-1][0]


# -- the folder -------------------------------------------------------------------------------

def test_a_folder_not_written_by_mesg_is_refused_untouched(tmp_path, spec, nominal):
    folder = tmp_path / "project"
    (folder / "src").mkdir(parents=True)
    (folder / "notes.txt").write_text("keep me\n")
    (folder / "src" / "code.py").write_text("print()\n")
    before = sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))
    with pytest.raises(OutputError, match=MARKER):
        run_tolerance(spec, nominal, 10, folder)
    with pytest.raises(OutputError, match=MARKER):
        run_tolerance(spec, nominal, 10, folder, resume=True)
    assert sorted(str(p.relative_to(folder)) for p in folder.rglob("*")) == before
    assert (folder / "notes.txt").read_text() == "keep me\n"
    assert (folder / "src" / "code.py").read_text() == "print()\n"


def test_an_empty_existing_folder_is_used(tmp_path, spec, nominal):
    (tmp_path / "empty").mkdir()
    run_tolerance(spec, nominal, 10, tmp_path / "empty")
    assert (tmp_path / "empty" / MARKER).is_file()
    assert read_columns(tmp_path / "empty")["sample"].size == 10


def test_other_unusable_folders_are_refused(tmp_path, spec, nominal, monkeypatch):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        run_tolerance(spec, nominal, 10, tmp_path / "file")
    assert (tmp_path / "file").read_text() == "x"
    with pytest.raises(OutputError, match="does not exist"):
        run_tolerance(spec, nominal, 10, tmp_path / "missing" / "run")
    assert not (tmp_path / "missing").exists()
    with pytest.raises(OutputError):
        run_tolerance(spec, nominal, 10, "")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    for path in (".", work, tmp_path):
        with pytest.raises(OutputError, match="current folder"):
            run_tolerance(spec, nominal, 10, path)
    assert list(work.iterdir()) == []


def test_a_locked_folder_is_refused(tmp_path, spec, nominal, reference):
    out = tmp_path / "run"
    shutil.copytree(reference[0], out)
    with RunFolder(out):
        for resume in (False, True):
            with pytest.raises(OutputError, match="another mesg run"):
                run_tolerance(spec, nominal, SAMPLES_N, out, chunk_blocks=1, resume=resume)
        # the refused run deleted nothing of the run in the folder
        assert part_files(out) == [f"part-{i:06d}.parquet" for i in range(5)]
    assert_same_columns(read_columns(out), reference[2])
    # the lock is released with the holder
    run_tolerance(spec, nominal, 10, out)
    assert read_columns(out)["sample"].size == 10


@pytest.mark.parametrize("samples", [0, -1, True, False, 1.0, "10", None, MAX_SAMPLES + 1])
def test_bad_sample_counts_are_refused(tmp_path, spec, nominal, samples):
    with pytest.raises(ConfigurationError, match="samples"):
        run_tolerance(spec, nominal, samples, tmp_path / "run")
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize("chunk_blocks", [0, -2, True, 1.5])
def test_bad_chunk_blocks_are_refused(tmp_path, spec, nominal, chunk_blocks):
    with pytest.raises(ConfigurationError, match="chunk_blocks"):
        run_tolerance(spec, nominal, 10, tmp_path / "run", chunk_blocks=chunk_blocks)
    assert not (tmp_path / "run").exists()
