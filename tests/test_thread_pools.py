"""Pools of threads kept for the process (``mesg.thread_pools``): one per thread count,
kept from call to call, and new ones in a forked child — also when a thread held the
lock at the fork."""

from __future__ import annotations

import multiprocessing
import threading

import pytest

from mesg.thread_pools import ThreadPools


def test_one_pool_per_thread_count_is_kept():
    pools = ThreadPools("mesg-test")
    assert 2 not in pools
    first = pools.get(2)
    assert pools.get(2) is first and 2 in pools and pools.get(1) is not first
    assert first.submit(sum, [1, 2]).result() == 3


def _child(pools, queue):
    queue.put((2 in pools, pools.get(2).submit(int, "7").result()))


@pytest.mark.filterwarnings("ignore:This process.*is multi-threaded:DeprecationWarning")
def test_a_forked_child_makes_new_pools_even_with_the_lock_held():
    pools = ThreadPools("mesg-test")
    pools.get(2).submit(int).result()  # the parent's threads exist
    holding, release = threading.Event(), threading.Event()

    def hold():
        with pools._lock:
            holding.set()
            release.wait(30)

    holder = threading.Thread(target=hold)
    holder.start()
    holding.wait(30)
    context = multiprocessing.get_context("fork")
    queue = context.SimpleQueue()
    try:
        child = context.Process(target=_child, args=(pools, queue))
        child.start()
        child.join(30)
    finally:
        release.set()
        holder.join(30)
    assert child.exitcode == 0 and queue.get() == (False, 7)
