"""mesg.tolerance.executors: a run on a real dask.distributed LocalCluster and on a pool
of local processes gives the in-process numbers bit for bit, also when a worker is
killed in the middle of the run; DaskExecutor's arguments."""

from __future__ import annotations

import functools
import gc
import os
import signal
import socket
import threading
import time

import numpy as np
import pytest

import mesg
from mesg.errors import ConfigurationError
from mesg.tolerance.executors import DaskExecutor, InProcess, LocalProcesses
from mesg.tolerance.run import SAMPLES, read_columns, run_tolerance
from mesg.tolerance.spec import spec_from_mapping

SAMPLES_N = 2000
BLOCK = 64  # 32 blocks, the last one 16 rows


def make_spec():
    return spec_from_mapping({
        "sampling": {"seed": 4242, "block": BLOCK},
        "parameters": {
            "Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
            "C": {"distribution": "uniform", "low": -0.05, "high": 0.05},
            "Kv": {"distribution": "normal", "sigma": 0.01},
            "Kn": {"distribution": "normal", "sigma": 0.05},
            "pickoff_skew": {"distribution": "uniform", "low": -1e-3, "high": 1e-3},
            "misalignment": {"distribution": "normal", "sigma": 1e-3},
        },
        "correlations": {"Je.x:Je.y": 0.5},
        "requirements": [
            {"metric": "rate_coupling", "frequency_hz": 1.0, "max": -50.0},
            {"metric": "position_attenuation", "frequency_hz": 1.0, "min": 40.0},
            {"metric": "scale_factor", "frequency_hz": 1.0, "within": 2.0},
            {"metric": "stable", "domain": "digital"},
        ]}, source="executor test spec")


def assert_same_columns(ours: dict, theirs: dict) -> None:
    """Every column equal bit for bit (same names, dtypes, NaN where NaN, same bytes)."""
    assert set(ours) == set(theirs)
    for name in ours:
        a, b = ours[name], theirs[name]
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
        assert np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes(), name


# -- picklable helpers (workers import this module by name) ---------------------------------

def _slowly(function, seconds, task):
    """``function(task)`` after a pause: a run long enough to kill a worker in."""
    time.sleep(seconds)
    return function(task)


def _die_once(marker, index, function, task):
    """Kill this worker process the first time chunk ``index`` is evaluated (the
    marker file, created exclusively, says it happened), else ``function(task)``."""
    if task.index == index:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.write(fd, str(os.getpid()).encode())
            os.close(fd)
            os._exit(1)
    return function(task)


class Wrapped:
    """An executor that runs ``wrap(function)`` instead of the run's chunk function (the
    results are the same; only when and where they are computed changes)."""

    def __init__(self, inner, wrap):
        self.inner, self.wrap = inner, wrap
        self.workers = inner.workers

    def map_unordered(self, function, tasks):
        return self.inner.map_unordered(self.wrap(function), tasks)

    def close(self):
        self.inner.close()

    def __repr__(self):
        return repr(self.inner)


# -- fixtures ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def spec():
    return make_spec()


@pytest.fixture(scope="module")
def nominal():
    return mesg.load_params()


@pytest.fixture(scope="module")
def reference(tmp_path_factory, spec, nominal):
    out = tmp_path_factory.mktemp("in_process") / "run"
    run_tolerance(spec, nominal, SAMPLES_N, out, executor=InProcess(), chunk_blocks=3)
    columns = read_columns(out)
    assert np.array_equal(columns["sample"], np.arange(SAMPLES_N))
    return columns


@pytest.fixture(scope="module")
def client():
    """A real LocalCluster of 2 worker processes, one thread each, and its client."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    client = Client(cluster)
    try:
        client.wait_for_workers(2, timeout=60)
        yield client
    finally:
        client.close()
        cluster.close()


def worker_pids(client) -> dict[str, int]:
    return client.run(os.getpid)


def wait_for_workers_except(client, gone: str, n: int = 2, timeout: float = 60.0) -> None:
    """Until the cluster has ``n`` workers again, none of them ``gone``."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        workers = set(client.scheduler_info()["workers"])
        if len(workers) == n and gone not in workers:
            return
        time.sleep(0.1)
    raise AssertionError(f"the cluster did not get {n} workers back within {timeout} s")


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# -- dask ------------------------------------------------------------------------------------

@pytest.mark.parametrize("chunk_blocks", [None, 1])
def test_dask_gives_the_in_process_numbers(tmp_path, spec, nominal, reference, client,
                                           chunk_blocks):
    executor = DaskExecutor(client=client)
    assert executor.workers == 2
    calls = []
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run", executor=executor,
                           chunk_blocks=chunk_blocks,
                           progress=lambda line, final: calls.append(final))
    executor.close()  # a client given is not closed by the executor
    assert client.status == "running"
    assert result.executor.startswith("dask (") and "2 workers" in result.executor
    # default chunking: about 8 chunks per worker, 32 blocks -> 2 blocks per chunk
    assert result.chunks == (16 if chunk_blocks is None else 32)
    assert calls == [False] * (result.chunks - 1) + [True]
    assert len(list((tmp_path / "run" / SAMPLES).glob("part-*.parquet"))) == result.chunks
    assert_same_columns(read_columns(tmp_path / "run"), reference)


def test_dask_worker_killed_mid_run(tmp_path, spec, nominal, reference, client):
    """SIGKILL one of the two workers after the first chunk comes back: the scheduler
    gives its chunks to the other (and to the worker the nanny restarts); every sample
    is written exactly once with the in-process numbers."""
    pids = worker_pids(client)
    victim = sorted(pids)[0]
    killed = {}

    def progress(line, final):
        if not killed:
            killed["remaining"] = 32 - int(line.split()[1].split("/")[0])
            os.kill(pids[victim], signal.SIGKILL)
        killed.setdefault("finals", []).append(final)

    executor = Wrapped(DaskExecutor(client=client),
                       lambda f: functools.partial(_slowly, f, 0.1))
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run", executor=executor,
                           chunk_blocks=1, progress=progress)
    try:
        assert killed["remaining"] >= 20  # the kill came early in the run
        assert not pid_alive(pids[victim])
        assert result.chunks == 32 and result.reused == 0
        # each chunk written once: one progress call each, the last one final
        assert killed["finals"] == [False] * 31 + [True]
        columns = read_columns(tmp_path / "run")
        assert np.array_equal(columns["sample"], np.arange(SAMPLES_N))
        assert_same_columns(columns, reference)
    finally:
        wait_for_workers_except(client, victim)


def test_dask_after_the_kill_still_gives_the_same_numbers(tmp_path, spec, nominal, reference,
                                                          client):
    """The restored cluster (runs after the kill test in this module) is fine."""
    client.wait_for_workers(2, timeout=60)
    run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run",
                  executor=DaskExecutor(client=client))
    assert_same_columns(read_columns(tmp_path / "run"), reference)


def test_a_folder_is_locked_during_a_dask_run(tmp_path, spec, nominal, reference, client):
    """A second run of the folder while a dask run writes it fails at once (the first
    run's progress callback holds it until the second has been refused)."""
    from mesg.errors import OutputError

    out = tmp_path / "run"
    started, tried = threading.Event(), threading.Event()
    errors = []

    def progress(line, final):
        if not started.is_set():
            started.set()
            tried.wait(60)

    def first():
        try:
            run_tolerance(spec, nominal, SAMPLES_N, out, executor=DaskExecutor(client=client),
                          progress=progress)
        except Exception as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    thread = threading.Thread(target=first, daemon=True)
    thread.start()
    try:
        assert started.wait(60)
        for resume in (False, True):
            with pytest.raises(OutputError, match="another mesg run"):
                run_tolerance(spec, nominal, SAMPLES_N, out, resume=resume)
    finally:
        tried.set()
        thread.join(60)
    assert not thread.is_alive() and not errors
    assert_same_columns(read_columns(out), reference)


# -- local processes ---------------------------------------------------------------------------

def test_local_processes_give_the_in_process_numbers(tmp_path, spec, nominal, reference):
    calls = []
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run",
                           executor=LocalProcesses(2), chunk_blocks=4,
                           progress=lambda line, final: calls.append(final))
    assert result.executor == "2 local processes"
    assert result.chunks == 8
    assert calls == [False] * 7 + [True]
    assert_same_columns(read_columns(tmp_path / "run"), reference)


def test_local_process_killed_mid_run(tmp_path, spec, nominal, reference):
    """A worker process dies (os._exit) the first time chunk 3 of 8 is evaluated: the
    broken pool is replaced, the chunks not yet returned are evaluated again, each
    chunk is written once."""
    marker = tmp_path / "killed"
    finals = []
    executor = Wrapped(LocalProcesses(2),
                       lambda f: functools.partial(_die_once, str(marker), 3, f))
    result = run_tolerance(spec, nominal, SAMPLES_N, tmp_path / "run", executor=executor,
                           chunk_blocks=4, progress=lambda line, final: finals.append(final))
    assert marker.is_file()  # the worker did die
    dead = int(marker.read_text())
    assert dead != os.getpid() and not pid_alive(dead)
    assert result.chunks == 8
    assert finals == [False] * 7 + [True]
    columns = read_columns(tmp_path / "run")
    assert np.array_equal(columns["sample"], np.arange(SAMPLES_N))
    assert_same_columns(columns, reference)


def test_local_processes_give_up_after_their_restarts(tmp_path):
    """A task that kills every worker breaks the pool each time: after ``restarts``
    new pools the executor fails instead of looping."""
    executor = LocalProcesses(1, restarts=1)
    with pytest.raises(RuntimeError, match="broke"):
        list(executor.map_unordered(os._exit, [1]))


@pytest.mark.parametrize("workers", [0, -1, True, 1.5, None])
def test_local_processes_workers_validated(workers):
    with pytest.raises(ConfigurationError, match="workers"):
        LocalProcesses(workers)


# -- DaskExecutor's arguments ------------------------------------------------------------------

def test_dask_executor_needs_exactly_one_source(client):
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor()
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor(workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor(workers=2, client=client)
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor(scheduler=client.scheduler.address, client=client)
    with pytest.raises(ConfigurationError, match="exactly one"):
        DaskExecutor(workers=1, scheduler="tcp://127.0.0.1:1", client=client)


@pytest.mark.parametrize("workers", [0, -3, True, 2.0])
def test_dask_executor_workers_validated(workers):
    with pytest.raises(ConfigurationError, match="workers"):
        DaskExecutor(workers=workers)


def test_dask_executor_on_a_scheduler_address(tmp_path, spec, nominal, reference, client):
    """--scheduler: a client of its own on an existing cluster, closed by close()."""
    executor = DaskExecutor(scheduler=client.scheduler.address)
    try:
        assert executor.client is not client and executor.workers == 2
        run_tolerance(spec, nominal, 300, tmp_path / "run", executor=executor)
    finally:
        executor.close()
    assert executor.client.status == "closed"
    assert client.status == "running"
    columns = read_columns(tmp_path / "run")
    assert_same_columns(columns, {name: values[:300] for name, values in reference.items()})


def closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_dask_executor_unreachable_scheduler():
    """Nothing listens there: dask retries for its 10 s connect timeout, then a
    ConfigurationError naming the address."""
    address = f"tcp://127.0.0.1:{closed_port()}"
    start = time.perf_counter()
    with pytest.raises(ConfigurationError, match=address):
        DaskExecutor(scheduler=address)
    assert time.perf_counter() - start < 20.0


def _construction_error(address: str) -> tuple[type, str]:
    """The type and text of what ``DaskExecutor(scheduler=address)`` raises, the exception
    itself dropped: a kept traceback keeps distributed's half-built Client alive (and
    pytest keeps a failing test's in ``sys.last_value``), which then is the process's
    default client (see the last test)."""
    try:
        DaskExecutor(scheduler=address)
    except Exception as exc:  # noqa: BLE001 - reported to the caller
        found = type(exc), str(exc)
    else:
        found = type(None), "nothing raised"
    gc.collect()
    return found


@pytest.mark.parametrize("address", ["localhost:notaport", "nosuchscheme://host:8786"])
def test_dask_executor_malformed_scheduler_address(address):
    kind, text = _construction_error(address)
    assert kind is ConfigurationError, f"{kind.__name__}: {text}"
    assert address in text


def test_a_given_client_is_used_whatever_the_default_client(tmp_path, spec, nominal, client):
    """After a failed DaskExecutor(scheduler=...) whose exception is kept (pytest.raises
    here; sys.last_value in an interactive session), a run on a good client must still
    complete. Last in the module: on the bug, a daemon thread stays blocked."""
    with pytest.raises((ValueError, ConfigurationError)) as kept:
        DaskExecutor(scheduler="localhost:notaport")
    done = threading.Event()

    def run():
        try:
            run_tolerance(spec, nominal, 4 * BLOCK, tmp_path / "run",
                          executor=DaskExecutor(client=client), chunk_blocks=1)
        except Exception:  # noqa: BLE001 - on the bug: cancelled when the client closes
            return
        done.set()

    threading.Thread(target=run, daemon=True).start()
    try:
        finished = done.wait(8)
    finally:
        del kept
        gc.collect()
    assert finished, "the run on the given client did not complete within 8 s"
