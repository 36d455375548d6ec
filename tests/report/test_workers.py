"""The report's worker processes (mesg.report.workers): figures rendered by a real
forkserver pool are the bytes of a rendering in this process, a worker's warnings are
raised again in the parent, and a design-comparison
row computed in a worker is the session reproduction's; one job means no pool; a pool
that breaks or cannot take work leaves it to this process; bad job counts are refused.
(Every figure through the command, pool against ``--jobs 1``:
tests/report/test_report.py::test_rerun_gives_identical_bytes; a SIGKILLed command
leaves no worker behind: tests/io/test_kills.py.)"""

from __future__ import annotations

import subprocess
import sys
import warnings
from concurrent.futures import Executor, Future
from concurrent.futures.process import BrokenProcessPool

import numpy as np
import pytest

from mesg.errors import ArgumentTypeError, ConfigurationError, MesgWarning
from mesg.report import workers

NAMES = ("fig10_closed_loop", "pole_map")


def test_one_job_is_no_pool():
    assert workers.worker_pool(1) is None
    assert workers.default_jobs() >= 1


def test_a_real_pool_renders_the_bytes_of_this_process(table1_reproduction):
    pool = workers.worker_pool(2)
    assert pool is not None
    try:
        pooled = dict(workers.render_figures(table1_reproduction, NAMES, pool))
        # a warning raised in a worker is raised again here, for the caller's filters
        (future,) = workers.submit_soon(pool, [(warnings.warn, "from a worker", MesgWarning)])
        with pytest.warns(MesgWarning, match="from a worker"):
            assert workers.result_or_compute(future, print, "not called") is None
    finally:
        pool.shutdown()
    here = dict(workers.render_figures(table1_reproduction, NAMES, None))
    assert list(pooled) == list(NAMES)
    for name in NAMES:
        assert set(pooled[name]) == {"png", "svg"}
        assert pooled[name]["png"][:8] == b"\x89PNG\r\n\x1a\n"
        assert pooled[name]["png"] == here[name]["png"], name
        assert pooled[name]["svg"] == here[name]["svg"], name


class _Broken(Executor):
    """A pool whose workers died: every future fails as a broken process pool does."""

    def submit(self, fn, /, *args, **kwargs):
        future: Future = Future()
        future.set_exception(BrokenProcessPool("a worker was killed"))
        return future


def test_a_broken_pool_leaves_the_figures_to_this_process(table1_reproduction):
    with pytest.warns(MesgWarning, match="a worker process stopped"):
        rendered = list(workers.render_figures(table1_reproduction, NAMES[:1], _Broken()))
    assert [name for name, _ in rendered] == [NAMES[0]]
    assert rendered[0][1]["png"] == workers.render(table1_reproduction, NAMES[0])["png"]


class _Full(Executor):
    """A pool that cannot start another process (the system's process limit)."""

    def submit(self, fn, /, *args, **kwargs):
        raise BlockingIOError("Resource temporarily unavailable")


def test_a_pool_that_takes_no_work_leaves_it_to_this_process(table1_reproduction):
    with pytest.warns(MesgWarning, match="cannot take work"):
        rendered = dict(workers.render_figures(table1_reproduction, NAMES[:1], _Full()))
    assert rendered[NAMES[0]]["svg"] == workers.render(table1_reproduction, NAMES[0])["svg"]


@pytest.mark.parametrize("jobs, error, message", [
    (0, ConfigurationError, "jobs = 0: expected 1 to 256"),
    (257, ConfigurationError, "jobs = 257: expected 1 to 256"),
    (2.5, ArgumentTypeError, "jobs = 2.5: expected a whole number"),
    ("2", ArgumentTypeError, "jobs = '2': expected a whole number"),
    (True, ArgumentTypeError, "jobs = True: expected a whole number")])
def test_bad_job_counts_are_refused(jobs, error, message):
    with pytest.raises(error, match=message):
        workers.worker_pool(jobs)


def test_the_command_refuses_too_many_jobs_in_one_line(tmp_path):
    from mesg.cli.core import MAX_JOBS

    assert MAX_JOBS == workers.MAX_JOBS
    done = subprocess.run([sys.executable, "-m", "mesg.cli", "reproduce", "--jobs", "2147483648",
                           "--out", str(tmp_path / "rep")], capture_output=True, text=True,
                          check=False)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--jobs '2147483648': expected a whole number from 1 to 256" \
        in lines[0]
    assert "Traceback" not in done.stderr and not (tmp_path / "rep").exists()


def test_a_design_row_from_a_worker_is_the_reproductions(table1_reproduction):
    """The reproduction's pool route: the damped decoupler's row (its 1024-corner box
    search) computed in a worker process equals the session's in-process one."""
    from mesg.reproduction_design import comparison_of, design_row

    rep = table1_reproduction
    grid = rep.design_comparison.frequency_hz
    pool = workers.worker_pool(2)
    try:
        (future,) = workers.submit_soon(pool, [(design_row, rep.params, rep.design, "damped",
                                                 grid)])
        row, curves = workers.result_or_compute(future, design_row, rep.params, rep.design,
                                                "damped", grid)
    finally:
        workers.close_pool(pool)
    expected = rep.design_comparison.rows["damped"]
    assert row.unstable_corners == expected.unstable_corners and row.corners == 1024
    assert row.damping == expected.damping and row.pm == expected.pm
    assert row.coupling == expected.coupling
    for key in curves:
        assert np.array_equal(curves[key], rep.design_comparison.return_difference[key])
    # rows computed anywhere make the comparison
    again = comparison_of([(rep.design_comparison.rows["seed"], {}), (row, curves)], grid)
    assert again.rows["damped"] is row and np.array_equal(again.frequency_hz, grid)


def test_the_slowest_figures_are_figures_and_go_first():
    from mesg.figures import FIGURE_NAMES

    assert set(workers.SLOWEST_FIGURES) <= set(FIGURE_NAMES)
    assert len(set(workers.SLOWEST_FIGURES)) == len(workers.SLOWEST_FIGURES)
    order = sorted(FIGURE_NAMES, key=workers._render_rank)
    assert tuple(order[:len(workers.SLOWEST_FIGURES)]) == workers.SLOWEST_FIGURES
    # the others keep report order behind them (a stable sort)
    rest = [n for n in FIGURE_NAMES if n not in workers.SLOWEST_FIGURES]
    assert order[len(workers.SLOWEST_FIGURES):] == rest


def test_figures_are_handed_out_slowest_first_and_returned_in_report_order(
        table1_reproduction):
    names = ("fig10_closed_loop", "scale_factor", "robust_design", "pole_map")
    pool = _Slow()
    pool.release.set()
    rendered = [name for name, _ in workers.render_figures(table1_reproduction, names, pool)]
    assert [args[-1] for args in pool.order] == ["pole_map", "scale_factor",
                                                 "fig10_closed_loop", "robust_design"]
    assert rendered == list(names)


def test_a_pool_starts_without_the_writer_the_figures_or_matplotlib():
    """mesg reproduce starts its pool before importing the analysis and the writer, so
    that the pool's server imports them beside it: the workers module needs neither,
    and a pool's server is running as soon as the pool exists."""
    code = ("import sys\n"
            "from mesg.report import workers\n"
            "heavy = sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib' or m in "
            "('mesg.report.writer', 'mesg.plots', 'mesg.reproduction', 'scipy'))\n"
            "pool = workers.worker_pool(2)\n"
            "from multiprocessing import forkserver\n"
            "running = forkserver._forkserver._forkserver_pid is not None\n"
            "workers.close_pool(pool)\n"
            "print(heavy, running)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, check=True)
    assert done.stdout.strip() == "[] True", done.stdout + done.stderr


def test_the_report_package_imports_its_writer_on_first_use():
    import mesg.report

    assert mesg.report.write_report is mesg.report.writer.write_report
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        mesg.report.not_a_name  # noqa: B018


class _Slow(Executor):
    """A pool whose submit blocks until released (a forkserver still importing), then
    runs the work here, recording the order it was given."""

    def __init__(self):
        import threading

        self.release = threading.Event()
        self.order: list = []

    def submit(self, fn, /, *args, **kwargs):
        assert self.release.wait(30)
        self.order.append(args[1:])
        future: Future = Future()
        try:
            future.set_result(fn(*args))
        except Exception as error:  # noqa: BLE001 - as a pool's future holds it
            future.set_exception(error)
        return future


def test_submit_soon_returns_before_the_pool_takes_the_work():
    pool = _Slow()
    futures = workers.submit_soon(pool, [(divmod, 7, 2), (divmod, 9, 4), (pow, 2, 10)])
    assert len(futures) == 3 and not any(f.done() for f in futures)  # the pool still blocks
    pool.release.set()
    assert [workers.result_or_compute(f, print, "not called") for f in futures] == \
        [(3, 1), (2, 1), 1024]
    assert pool.order == [(7, 2), (9, 4), (2, 10)]  # submitted in the order given
    assert workers.submit_soon(None, [(divmod, 7, 2)]) == [None]


def test_work_the_pool_refuses_through_submit_soon_is_computed_here():
    (future,) = workers.submit_soon(_Full(), [(divmod, 7, 2)])
    with pytest.warns(MesgWarning, match=r"cannot take work \(Resource temporarily "
                                         r"unavailable\); computing in this process"):
        assert workers.result_or_compute(future, divmod, 7, 2) == (3, 1)
    (future,) = workers.submit_soon(_Broken(), [(divmod, 7, 2)])
    with pytest.warns(MesgWarning, match="a worker process stopped"):
        assert workers.result_or_compute(future, divmod, 7, 2) == (3, 1)


def test_an_error_in_work_from_submit_soon_is_raised_in_the_caller():
    pool = _Slow()
    pool.release.set()
    (future,) = workers.submit_soon(pool, [(divmod, 7, 0)])
    with pytest.raises(ZeroDivisionError):
        workers.result_or_compute(future, print, "not called")


def test_aborting_a_pool_ends_its_running_workers():
    """close_pool(abort=True) ends a worker in the middle of its work (Ctrl-C, SIGTERM):
    the workers' list is taken before shutdown() drops it."""
    import time

    pool = workers.worker_pool(2)
    future = pool.submit(time.sleep, 60)
    deadline = time.monotonic() + 60
    while not future.running() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert future.running()
    processes = list(pool._processes.values())
    started = time.monotonic()
    workers.close_pool(pool, abort=True)
    for process in processes:
        process.join(10)
        assert not process.is_alive()
    assert time.monotonic() - started < 10  # not the 60 s of the work


def test_a_malformed_call_fails_its_future_and_the_rest_still_run():
    pool = _Slow()
    pool.release.set()
    bad, good = workers.submit_soon(pool, [(), (divmod, 7, 2)])
    with pytest.raises(ValueError):
        bad.result(timeout=10)
    assert workers.result_or_compute(good, print, "not called") == (3, 1)
