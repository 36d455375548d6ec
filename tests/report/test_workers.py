"""The report's worker processes (mesg.report.workers): figures rendered by a real
forkserver pool are the bytes of a rendering in this process; one job means no pool; a
pool that breaks leaves the rest to this process. (Every figure through the command,
pool against ``--jobs 1``: tests/report/test_report.py::test_rerun_gives_identical_bytes.)"""

from __future__ import annotations

from concurrent.futures import Executor, Future
from concurrent.futures.process import BrokenProcessPool

import pytest

from mesg.errors import MesgWarning
from mesg.report import workers

NAMES = ("fig10_closed_loop", "pole_map")


def test_one_job_is_no_pool():
    assert workers.figure_pool(1) is None
    assert workers.default_jobs() >= 1


def test_a_real_pool_renders_the_bytes_of_this_process(table1_reproduction):
    pool = workers.figure_pool(2)
    assert pool is not None
    try:
        pooled = dict(workers.render_figures(table1_reproduction, NAMES, pool))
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
    with pytest.warns(MesgWarning, match="figure workers stopped"):
        rendered = list(workers.render_figures(table1_reproduction, NAMES[:1], _Broken()))
    assert [name for name, _ in rendered] == [NAMES[0]]
    assert rendered[0][1]["png"] == workers.render(table1_reproduction, NAMES[0])["png"]
