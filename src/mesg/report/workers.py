"""Worker processes for the reproduction: its figures rendered side by side, and the
slowest part of its analysis beside the rest.

Rendering a report's figures is matplotlib's work in Python — laying out text, drawing
lines, encoding PNG and SVG — one core's worth per figure and independent between
figures, so :func:`render_figures` hands them to a pool of processes (threads would
share one interpreter lock). The pool is a ``forkserver`` one: its server imports mesg
and matplotlib once, while the parent is still computing, and each worker is forked
from that clean server, never from the parent, whose numba and BLAS threads a fork
would copy in an unknown state. Each worker receives the pickled
:class:`~mesg.reproduction.Reproduction` once per task as bytes and unpickles it once
(kept by its digest), and returns the files' bytes; the figures are the same function
of the same data with the same settings, so the bytes equal a serial rendering's
(``tests/report/test_workers.py``).

:func:`figure_pool` opens the pool; ``jobs = 1`` (or a machine of one core) renders in
the calling process instead, and a pool that cannot start falls back to that too,
with a warning.
"""

from __future__ import annotations

import hashlib
import io
import multiprocessing
import os
import pickle
import warnings
from collections.abc import Iterator
from concurrent.futures import Executor, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from mesg.errors import MesgWarning

#: Modules the pool's server imports once, before any worker is forked from it.
PRELOAD = ("mesg.plots", "mesg.reproduction", "mesg.reproduction_design")
FORMATS = ("png", "svg")
_UNPICKLED: dict[str, object] = {}


def default_jobs() -> int:
    """Processes for the figures: the cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def figure_pool(jobs: int | None = None) -> Executor | None:
    """A pool of ``jobs`` worker processes (default :func:`default_jobs`), None for one
    job or when no pool can start (then everything runs in this process)."""
    jobs = default_jobs() if jobs is None else jobs
    if jobs <= 1:
        return None
    try:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return ProcessPoolExecutor(max_workers=jobs, mp_context=context)
    except (OSError, ValueError) as error:
        warnings.warn(f"no worker processes ({error}); the report renders in one process",
                      MesgWarning, stacklevel=2)
        return None


def render(rep, name: str) -> dict[str, bytes]:
    """The files of figure ``name`` of ``rep``: format -> bytes."""
    import matplotlib

    from mesg.plots import FIGURES

    draw = dict(FIGURES)[name]
    figure = draw(rep)
    files = {}
    for fmt in FORMATS:
        buffer = io.BytesIO()
        # A fixed salt makes the SVG's clip-path and marker ids reproducible.
        with matplotlib.rc_context({"svg.hashsalt": "mesg"}):
            figure.savefig(buffer, format=fmt, dpi=110, metadata=_metadata(fmt))
        files[fmt] = buffer.getvalue()
    return files


def _metadata(fmt: str) -> dict:
    # No dates or versions in the files, so reruns give identical bytes.
    return {"Software": None} if fmt == "png" else {"Date": None, "Creator": None}


def _render_pickled(data: bytes, digest: str, name: str) -> dict[str, bytes]:
    """In a worker: :func:`render` of the pickled reproduction (unpickled once)."""
    if digest not in _UNPICKLED:
        _UNPICKLED.clear()
        _UNPICKLED[digest] = pickle.loads(data)
    return render(_UNPICKLED[digest], name)


def render_figures(rep, names: tuple[str, ...], pool: Executor | None
                   ) -> Iterator[tuple[str, dict[str, bytes]]]:
    """Each figure's files, in the order of ``names``, rendered by ``pool``'s workers
    (in this process without a pool, or if the pool breaks)."""
    if pool is None:
        for name in names:
            yield name, render(rep, name)
        return
    data = pickle.dumps(rep, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(data).hexdigest()
    futures = [pool.submit(_render_pickled, data, digest, name) for name in names]
    for index, (name, future) in enumerate(zip(names, futures, strict=True)):
        try:
            yield name, future.result()
        except BrokenProcessPool as error:
            warnings.warn(f"the figure workers stopped ({error}); rendering the rest in "
                          "this process", MesgWarning, stacklevel=2)
            for rest in names[index:]:
                yield rest, render(rep, rest)
            return
