"""A tolerance run streamed to Parquet, resumable, on any executor.

The run folder (``--out DIR``) holds::

    .mesg-output                the marker: mesg wrote this folder (else it is refused)
    run.json                    the manifest: spec digest, samples, block, chunking
    samples/part-000012.parquet one file per chunk, one row per sample (the columns of
                                :mod:`mesg.tolerance.metrics`), written atomically

and, once the run is complete, the report (:mod:`mesg.tolerance.report`). A chunk is a
run of whole blocks; the driver writes each chunk's file once, when its result comes
back, so memory holds one chunk at a time whatever the run's size, a chunk computed
twice is written once, and a run that stops (killed, a lost cluster) is resumed with
``--resume``: the chunks whose file is complete are kept, the others evaluated. The
folder is locked for the run (a second run of the same folder fails at once).
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mesg.errors import ConfigurationError, OutputError
from mesg.io.atomic import MARKER, checked_output_folder, exclusive_lock, write_atomic
from mesg.params.model import GyroParams
from mesg.tolerance.executors import Executor, InProcess
from mesg.tolerance.metrics import evaluate_block
from mesg.tolerance.spec import ToleranceSpec

MANIFEST = "run.json"
SAMPLES = "samples"
_MARKER_TEXT = ("This folder was written by mesg tolerance; mesg replaces or resumes it "
                "when it runs on it again.\n")
#: The largest run accepted (rows are 8 bytes per column: 1e9 samples is a few hundred GB).
MAX_SAMPLES = 10**9


@dataclass(frozen=True)
class ChunkTask:
    """One chunk: blocks ``first_block`` .. ``first_block + blocks - 1`` of a run of
    ``samples`` samples (picklable: what a worker receives)."""

    spec: ToleranceSpec
    nominal: GyroParams
    index: int
    first_block: int
    blocks: int
    samples: int

    @property
    def rows(self) -> int:
        """How many samples the chunk holds."""
        start = self.first_block * self.spec.block
        return min(self.samples, start + self.blocks * self.spec.block) - start


def evaluate_chunk(task: ChunkTask) -> dict[str, np.ndarray]:
    """Every column of the chunk's samples, block by block (what a worker runs)."""
    parts = []
    for b in range(task.first_block, task.first_block + task.blocks):
        rows = min(task.spec.block, task.samples - b * task.spec.block)
        if rows <= 0:
            break
        parts.append(evaluate_block(task.spec, task.nominal, b, rows))
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0]}


def chunk_tasks(spec: ToleranceSpec, nominal: GyroParams, samples: int, chunk_blocks: int
                ) -> list[ChunkTask]:
    """The run's chunks, in order."""
    blocks = -(-samples // spec.block)
    return [ChunkTask(spec, nominal, i, first, min(chunk_blocks, blocks - first), samples)
            for i, first in enumerate(range(0, blocks, chunk_blocks))]


def _part_name(index: int) -> str:
    return f"part-{index:06d}.parquet"


def _manifest(spec: ToleranceSpec, nominal: GyroParams, samples: int, chunk_blocks: int
              ) -> dict:
    from mesg import __version__

    return {"format": "mesg tolerance run", "version": 1, "mesg": __version__,
            "spec": spec.source, "digest": spec.digest(),
            "nominal": nominal.source, "nominal_set": nominal.to_mapping(),
            "samples": samples, "block": spec.block, "chunk_blocks": chunk_blocks}


def _complete_part(path: Path, rows: int) -> bool:
    import pyarrow.parquet as pq

    try:
        return pq.read_metadata(path).num_rows == rows
    except Exception:  # noqa: BLE001 - a truncated or foreign file is simply redone
        return False


def _write_part(path: Path, columns: dict[str, np.ndarray]) -> None:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    buffer = io.BytesIO()
    pq.write_table(pa.table(columns), buffer, compression="zstd")
    write_atomic(path, buffer.getvalue())


class RunFolder:
    """The run folder, checked and locked (a context manager)."""

    def __init__(self, path: str | Path) -> None:
        given, resolved = checked_output_folder(path)
        if resolved.is_dir() and (resolved / MARKER).is_file() \
                and not (resolved / MANIFEST).is_file() \
                and any(e.name not in (MARKER, ".lock", SAMPLES) for e in resolved.iterdir()):
            raise OutputError(f"{path}: holds another mesg output (no {MANIFEST}: not a "
                              "tolerance run); give a new or empty folder")
        self.given, self.path = given, resolved
        self._lock = None

    def __enter__(self) -> RunFolder:
        try:
            (self.path / SAMPLES).mkdir(parents=True, exist_ok=True)
            (self.path / MARKER).write_text(_MARKER_TEXT, encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"{self.given}: cannot write the run folder ({exc.strerror})") \
                from None
        self._lock = exclusive_lock(self.path / ".lock", self.given)
        return self

    def __exit__(self, *exc) -> None:
        if self._lock is not None:
            self._lock.close()
            self._lock = None

    def manifest(self) -> dict | None:
        """The folder's manifest, or None."""
        try:
            return json.loads((self.path / MANIFEST).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None


@dataclass(frozen=True)
class RunResult:
    """What a run did."""

    folder: Path
    samples: int
    chunks: int
    reused: int
    seconds: float
    executor: str


def _progress_line(done: int, total: int, rows: int, samples: int, started: float) -> str:
    elapsed = time.perf_counter() - started
    rate = rows / elapsed if elapsed > 0 else 0.0
    eta = (samples - rows) / rate if rate > 0 else float("nan")
    return (f"tolerance: {done}/{total} chunks, {rows}/{samples} samples, "
            f"{rate:,.0f} samples/s, {elapsed:.0f} s, about {eta:.0f} s left")


def stderr_progress(line: str, final: bool) -> None:
    """The progress line on stderr: rewritten in place on a terminal, else one line per
    report."""
    if sys.stderr.isatty():
        sys.stderr.write("\r" + line + ("\n" if final else ""))
    else:
        sys.stderr.write(line + "\n")
    sys.stderr.flush()


def run_tolerance(spec: ToleranceSpec, nominal: GyroParams, samples: int, out: str | Path,
                  *, executor: Executor | None = None, chunk_blocks: int | None = None,
                  resume: bool = False,
                  progress: Callable[[str, bool], None] | None = None) -> RunResult:
    """Evaluate ``samples`` samples of ``spec`` into the run folder ``out``.

    Parameters
    ----------
    spec : ToleranceSpec
    nominal : GyroParams
        The set the design is built from (the spec's ``[design] params``).
    samples : int
        1 to :data:`MAX_SAMPLES`.
    out : str or Path
        The run folder (see the module docstring).
    executor : Executor, optional
        Default :class:`InProcess`.
    chunk_blocks : int, optional
        Blocks per chunk; default such that each worker gets about 8 chunks (at least 1
        block, at most 64), or with ``resume`` the earlier run's. It does not change any
        number, only the granularity of the work, the progress and a resume.
    resume : bool
        Keep the complete chunks of an earlier run of the same spec, nominal set,
        samples and chunking; without it an earlier run in ``out`` is replaced.
    progress : callable(line, final), optional
        Called after each chunk (e.g. :func:`stderr_progress`).

    Returns
    -------
    RunResult

    Raises
    ------
    ConfigurationError
        ``samples`` or ``chunk_blocks`` out of range; ``resume`` on a folder that holds
        another run (naming what differs).
    OutputError
        The folder cannot be used (not mesg's, locked, not writable).
    """
    if isinstance(samples, bool) or not isinstance(samples, int) \
            or not 1 <= samples <= MAX_SAMPLES:
        raise ConfigurationError(f"samples = {samples!r}: expected a whole number from 1 to "
                                 f"{MAX_SAMPLES}")
    executor = InProcess() if executor is None else executor
    blocks = -(-samples // spec.block)
    if chunk_blocks is None and resume:  # a resumed run keeps its chunks, whatever runs it
        old = RunFolder(out).manifest()
        if old is not None and isinstance(old.get("chunk_blocks"), int):
            chunk_blocks = old["chunk_blocks"]
    if chunk_blocks is None:
        chunk_blocks = max(1, min(64, -(-blocks // (8 * max(1, executor.workers)))))
    if isinstance(chunk_blocks, bool) or not isinstance(chunk_blocks, int) \
            or chunk_blocks < 1:
        raise ConfigurationError(f"chunk_blocks = {chunk_blocks!r}: expected a whole number "
                                 ">= 1")
    # What can be refused is refused before the folder is touched: an absolute spread
    # that leaves the physical range, a design that cannot be built.
    from mesg.tolerance.metrics import design_for
    from mesg.tolerance.sampling import check_physical

    check_physical(spec, nominal)
    design_for(spec, nominal)
    started = time.perf_counter()
    with RunFolder(out) as folder:
        manifest = _manifest(spec, nominal, samples, chunk_blocks)
        old = folder.manifest()
        parts = folder.path / SAMPLES
        if resume and old is not None:
            for key in ("digest", "nominal_set", "samples", "block", "chunk_blocks", "mesg"):
                if old.get(key) != manifest[key]:
                    raise ConfigurationError(
                        f"--resume {folder.given}: the folder holds a run with another "
                        f"{key} ({old.get(key)!r} there, {manifest[key]!r} now); run without "
                        "--resume to replace it")
        else:
            for entry in parts.glob("part-*.parquet"):
                entry.unlink()
        write_atomic(folder.path / MANIFEST, json.dumps(manifest, indent=2) + "\n")
        tasks = chunk_tasks(spec, nominal, samples, chunk_blocks)
        todo = [t for t in tasks if not _complete_part(parts / _part_name(t.index), t.rows)]
        reused = len(tasks) - len(todo)
        written = {t.index for t in tasks} - {t.index for t in todo}
        rows = sum(t.rows for t in tasks if t.index in written)
        for task, columns in executor.map_unordered(evaluate_chunk, todo):
            if task.index in written:
                continue
            if columns["sample"].size != task.rows:
                raise RuntimeError(f"chunk {task.index}: {columns['sample'].size} rows, "
                                   f"expected {task.rows}")
            _write_part(parts / _part_name(task.index), columns)
            written.add(task.index)
            rows += task.rows
            if progress is not None:
                progress(_progress_line(len(written), len(tasks), rows, samples, started),
                         len(written) == len(tasks))
        missing = [t.index for t in tasks if t.index not in written]
        if missing:
            raise RuntimeError(f"chunks {missing[:5]} were not evaluated")
    return RunResult(folder.path, samples, len(tasks), reused,
                     time.perf_counter() - started, repr(executor))


def read_columns(folder: str | Path, columns: list[str] | None = None
                 ) -> dict[str, np.ndarray]:
    """The run's columns (all, or ``columns``), rows in sample order.

    Raises
    ------
    OutputError
        The folder holds no complete run (missing manifest, missing or short parts, a
        sample missing or twice).
    """
    import pyarrow.parquet as pq

    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        raise OutputError(f"{folder}: no tolerance run here (no readable {MANIFEST})") \
            from None
    import pyarrow as pa

    paths = sorted((folder / SAMPLES).glob("part-*.parquet"))
    if not paths:
        raise OutputError(f"{folder}: the run has no samples yet")
    wanted = None if columns is None else list(dict.fromkeys(["sample", *columns]))
    tables = []
    for path in paths:
        try:
            tables.append(pq.read_table(path, columns=wanted))
        except (pa.ArrowException, OSError) as exc:
            raise OutputError(f"{path}: not a complete part of the run ({exc}); finish "
                              "the run with --resume") from None

    table = pa.concat_tables(tables)
    data = {name: table.column(name).to_numpy() for name in table.column_names}
    order = np.argsort(data["sample"], kind="stable")
    data = {name: values[order] for name, values in data.items()}
    expected = manifest["samples"]
    if data["sample"].size != expected or np.any(data["sample"] != np.arange(expected)):
        raise OutputError(f"{folder}: the run is incomplete ({data['sample'].size} of "
                          f"{expected} samples); finish it with --resume")
    return data
