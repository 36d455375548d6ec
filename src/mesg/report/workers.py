"""Worker processes for the reproduction: its figures rendered side by side, and the
slowest part of its analysis beside the rest.

Rendering a report's figures is matplotlib's work in Python — laying out text, drawing
lines, encoding PNG and SVG — one core's worth per figure and independent between
figures, so :func:`render_figures` hands them to a pool of processes (threads would
share one interpreter lock). The pool is a ``forkserver`` one: its server imports mesg
and matplotlib once, while the parent is still computing, and each worker is forked
from that clean server, never from the parent, whose numba and BLAS threads a fork
would copy in an unknown state. Each worker receives the pickled
:class:`~mesg.reproduction.Reproduction` as bytes, unpickles it once (kept by its
digest) and returns the files' bytes; the figures are the same function of the same
data with the same settings, so the bytes equal a serial rendering's
(``tests/report/test_workers.py``, ``tests/report/test_report.py``). The slowest figures
(:data:`SLOWEST_FIGURES`) are handed out first, so that the last to finish is a short
one; they come back in the order asked for.

:func:`worker_pool` starts the server at once: ``mesg reproduce`` makes its pool before
it imports the analysis and the writer, so that the server's imports run beside its own
(a worker is forked only when they are done, and the first submit waits for that).

Workers ignore Ctrl-C (the parent handles it and ends them: :func:`close_pool`) and
leave within 0.2 s of the parent's death, even by SIGKILL (then the server, which
waits for every holder of its pipe, leaves too), so a killed ``mesg reproduce`` leaves
no process behind. A pool that cannot start, or
that breaks, leaves the work to the calling process with a warning.

From library code: :func:`worker_pool` starts ``multiprocessing``'s forkserver (its
preload list is process-wide state); as with any process pool, a script that uses one
needs its ``if __name__ == "__main__":`` guard (the server imports the main module),
and the pool must be closed (:func:`close_pool`).
"""

from __future__ import annotations

import hashlib
import io
import multiprocessing
import os
import pickle
import signal
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import BrokenExecutor, Executor, Future, ProcessPoolExecutor

from mesg.errors import ArgumentTypeError, ConfigurationError, MesgWarning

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


#: More workers than this is a mistake, not a machine.
MAX_JOBS = 256


def worker_pool(jobs: int | None = None) -> Executor | None:
    """A pool of ``jobs`` worker processes (default :func:`default_jobs`), None for one
    job or when no pool can start (then everything runs in this process). Its server
    starts now, and imports :data:`PRELOAD` while the caller goes on.

    Raises
    ------
    ArgumentTypeError
        ``jobs`` is not a whole number.
    ConfigurationError
        ``jobs`` is below 1 or above :data:`MAX_JOBS`.
    """
    if jobs is not None:
        if isinstance(jobs, bool) or not isinstance(jobs, int):
            raise ArgumentTypeError(f"worker_pool: jobs = {jobs!r}: expected a whole number "
                                    f"from 1 to {MAX_JOBS}")
        if not 1 <= jobs <= MAX_JOBS:
            raise ConfigurationError(f"worker_pool: jobs = {jobs}: expected 1 to {MAX_JOBS}")
    jobs = default_jobs() if jobs is None else jobs
    if jobs <= 1:
        return None
    try:
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context,
                                   initializer=_worker_start, initargs=(os.getpid(),))
        # Started now, the server's imports run beside the caller's; started by the first
        # submit, they would block it (a worker is forked only once they are done).
        from multiprocessing import forkserver

        forkserver.ensure_running()
        return pool
    except (OSError, ValueError) as error:
        warnings.warn(f"no worker processes ({error}); the report renders in one process",
                      MesgWarning, stacklevel=2)
        return None


def close_pool(pool: Executor | None, *, abort: bool = False) -> None:
    """Shut ``pool`` down: wait for its work, or with ``abort`` (an error, Ctrl-C or
    SIGTERM in the parent) cancel what has not started and end the workers at once."""
    if pool is None:
        return
    if not abort:
        pool.shutdown()
        return
    # concurrent.futures has no public way to end running workers before Python 3.14;
    # their list is taken first, as shutdown() drops it
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        try:
            process.terminate()
        except (OSError, AttributeError):
            pass


def _worker_start(parent: int) -> None:
    """In each worker: Ctrl-C is the parent's to handle; leave when the parent is gone
    (polled: the forkserver hands every worker the fd that would tell it, so neither
    would notice otherwise)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while _alive(parent):
            time.sleep(0.2)
        os._exit(1)

    threading.Thread(target=watch, name="mesg-parent-watch", daemon=True).start()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` still runs (a killed one not yet reaped is a zombie: not
    running, though it still has its pid)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):  # no /proc: the signal test is all there is
        return True


class _NotTaken(BrokenExecutor):
    """The pool refused a submission made by :func:`submit_soon`'s thread."""


def submit_soon(pool: Executor | None, calls: Sequence[tuple]) -> list[Future | None]:
    """A future per ``(function, *args)`` of ``calls``, returned at once; None each
    without a pool.

    The first submit to a new pool waits until its first worker is forked, which a
    forkserver does only once its imports are done (seconds); here a thread makes the
    submissions, in order, while the caller goes on. A submission the pool refuses
    leaves its future failed, and :func:`result_or_compute` computes it here.
    """
    if pool is None:
        return [None] * len(calls)
    futures: list[Future] = [Future() for _ in calls]

    def submit() -> None:
        for call, outer in zip(calls, futures, strict=True):
            try:
                function, *args = call
                inner = pool.submit(_recorded, function, *args)
            except (BrokenExecutor, OSError, RuntimeError) as error:
                outer.set_exception(_NotTaken(str(error)))
                continue
            except BaseException as error:  # raised to the caller, never a lost future
                outer.set_exception(error)
                continue
            inner.add_done_callback(lambda done, outer=outer: _copy(done, outer))

    threading.Thread(target=submit, name="mesg-submit", daemon=True).start()
    return list(futures)


def _copy(done: Future, outer: Future) -> None:
    if done.cancelled():
        outer.cancel()
    elif done.exception() is not None:
        outer.set_exception(done.exception())
    else:
        outer.set_result(done.result())


def result_or_compute(future: Future | None, function, *args):
    """``future``'s result, or ``function(*args)`` computed here when there is no future
    or its worker broke (with a warning); an error the function raised is raised."""
    if future is not None:
        try:
            result, caught = future.result()
        except _NotTaken as error:
            warnings.warn(f"the worker processes cannot take work ({error}); computing in "
                          "this process", MesgWarning, stacklevel=2)
        except (BrokenExecutor, OSError) as error:
            warnings.warn(f"a worker process stopped ({error}); computing in this process",
                          MesgWarning, stacklevel=2)
        else:
            for message, category in caught:  # as if raised here (the CLI's one-line form)
                warnings.warn(message, category, stacklevel=2)
            return result
    return function(*args)


def _recorded(function, *args):
    """In a worker: ``function(*args)`` and the warnings it raised, (message, category),
    for the parent to raise again."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = function(*args)
    return result, [(str(w.message), w.category) for w in caught]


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
    (in this process without a pool, or for what a broken pool could not do)."""
    if pool is None:
        for name in names:
            yield name, render(rep, name)
        return
    data = pickle.dumps(rep, protocol=pickle.HIGHEST_PROTOCOL)
    digest = hashlib.sha256(data).hexdigest()
    order = sorted(names, key=_render_rank)
    futures = dict(zip(order, submit_soon(pool, [(_render_pickled, data, digest, name)
                                                 for name in order]), strict=True))
    for name in names:
        yield name, result_or_compute(futures[name], render, rep, name)


#: The figures that take longest to render, longest first (Table 1's report: 4.5 s, then
#: 2.4 to 2.8 s; the others 1.1 to 1.3 s, on a 2-vCPU VM). They go to the workers first,
#: so that the last figure to finish is a short one.
SLOWEST_FIGURES = ("pole_map", "mismatch", "digital_floor", "fig4_rate_coupling",
                   "scale_factor")


def _render_rank(name: str) -> int:
    return (SLOWEST_FIGURES.index(name) if name in SLOWEST_FIGURES
            else len(SLOWEST_FIGURES))
