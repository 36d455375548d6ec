"""Where chunks of a tolerance run are evaluated: one interface, three executors.

An executor maps a picklable function over tasks and yields ``(task, result)`` pairs
as they complete, each task exactly once:

* :class:`InProcess` — in this process, in order (the default);
* :class:`LocalProcesses` — a pool of worker processes on this machine (spawned, so a
  worker starts clean of this process's threads); a worker that dies (killed, out of
  memory) breaks the pool: a new pool is started and every task not yet returned is
  submitted again;
* :class:`DaskExecutor` — a dask.distributed cluster: a :class:`~distributed.LocalCluster`
  of ``workers`` processes (one thread each) started and stopped here, or an existing
  cluster at a scheduler address. The scheduler reassigns the tasks of a worker that
  dies; a task that kills several workers in turn fails the run with dask's
  ``KilledWorker``.

Whatever runs a task, its result depends on the task alone (the run's random streams
are per block, :mod:`mesg.tolerance.sampling`), so the results are bit-identical across
executors and numbers of workers; the caller writes each task's result once, so a task
computed twice (a worker lost after finishing but before reporting) is not counted
twice.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Protocol

from mesg.errors import ConfigurationError


class Executor(Protocol):
    """What runs a tolerance run's chunks."""

    #: How many tasks run at once (for the progress line and the chunking).
    workers: int

    def map_unordered(self, function: Callable[[Any], Any], tasks: Iterable[Any]
                      ) -> Iterator[tuple[Any, Any]]:
        """``(task, function(task))`` for every task, as each completes."""
        ...

    def close(self) -> None:
        """Release workers the executor started."""
        ...


class InProcess:
    """Every task in this process, in order."""

    workers = 1

    def map_unordered(self, function, tasks):
        for task in tasks:
            yield task, function(task)

    def close(self) -> None:
        return None

    def __repr__(self) -> str:
        return "in-process"


class LocalProcesses:
    """A pool of ``workers`` spawned processes; a broken pool is replaced and the tasks
    not yet returned resubmitted (at most ``restarts`` times)."""

    def __init__(self, workers: int, restarts: int = 3) -> None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigurationError(f"workers = {workers!r}: expected a whole number >= 1")
        self.workers = workers
        self.restarts = restarts

    def _pool(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_ignore_interrupts)

    def map_unordered(self, function, tasks):
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pending = list(tasks)
        restarts = 0
        while pending:
            pool = self._pool()
            try:
                futures = {pool.submit(function, task): i for i, task in enumerate(pending)}
                done_indices: set[int] = set()
                broken = False
                while futures and not broken:
                    finished, _ = wait(futures, return_when=FIRST_COMPLETED)
                    for future in finished:
                        index = futures.pop(future)
                        try:
                            result = future.result()
                        except BrokenProcessPool:
                            broken = True
                            continue
                        done_indices.add(index)
                        yield pending[index], result
                pending = [t for i, t in enumerate(pending) if i not in done_indices]
                if pending:
                    restarts += 1
                    if restarts > self.restarts:
                        raise RuntimeError(f"the worker pool broke {restarts} times; "
                                           f"{len(pending)} chunks not evaluated")
            except BaseException:
                # Interrupted (Ctrl-C, SIGTERM) or failed: stop the workers now rather than
                # wait for their chunks (shutdown alone leaves them running).
                _terminate(pool)
                raise
            finally:
                pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        return None

    def __repr__(self) -> str:
        return f"{self.workers} local processes"


def _ignore_interrupts() -> None:
    """A pool worker ignores SIGINT: a Ctrl-C reaches the whole process group, and the
    parent, not each worker, decides what stops (and prints one line)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _terminate(pool) -> None:
    """Terminate a process pool's workers (concurrent.futures has no public way)."""
    for process in list(getattr(pool, "_processes", {}).values()):
        with contextlib.suppress(Exception):
            process.terminate()


class DaskExecutor:
    """Tasks on a dask.distributed cluster.

    Parameters
    ----------
    workers : int, optional
        Start a LocalCluster of this many worker processes, one thread each.
    scheduler : str, optional
        Connect to the existing cluster at this address instead (``tcp://host:8786``).
    client : distributed.Client, optional
        Use this client (tests, notebooks); neither started nor closed here.
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 client=None) -> None:
        if sum(x is not None for x in (workers, scheduler, client)) != 1:
            raise ConfigurationError("DaskExecutor: give exactly one of workers, scheduler "
                                     "or client")
        from distributed import Client, LocalCluster

        self._owned: list = []
        if client is None and scheduler is not None:
            try:
                client = Client(scheduler, timeout="10s")
            except OSError as exc:
                raise ConfigurationError(f"--scheduler {scheduler}: cannot reach a dask "
                                         f"scheduler there ({exc})") from None
            except ValueError as exc:  # a malformed address: no port, an unknown scheme
                raise ConfigurationError(f"--scheduler {scheduler}: not a scheduler address "
                                         f"({exc}); expected e.g. tcp://host:8786") from None
            self._owned.append(client)
        elif client is None:
            if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
                raise ConfigurationError(f"workers = {workers!r}: expected a whole number "
                                         ">= 1")
            import logging

            # silence_logs: the cluster's own warnings (a port in use, a worker killed at
            # shutdown) are not the run's; errors still show.
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster)
            self._owned += [client, cluster]
        self.client = client
        self.workers = max(1, len(client.scheduler_info().get("workers", {})) or (workers or 1))

    def map_unordered(self, function, tasks):
        from distributed import as_completed

        tasks = list(tasks)
        futures = {self.client.submit(function, task, pure=False): i
                   for i, task in enumerate(tasks)}
        # The client's own loop: without it as_completed waits on the process's default
        # client, which need not be this one (or alive).
        for future in as_completed(futures, loop=self.client.loop):
            yield tasks[futures[future]], future.result()

    def close(self) -> None:
        for owned in self._owned:
            with contextlib.suppress(Exception):
                owned.close()
        self._owned = []

    def __repr__(self) -> str:
        return f"dask ({self.client.scheduler.address}, {self.workers} workers)"
