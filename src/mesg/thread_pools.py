"""Pools of threads kept for the process: the engine's batches and the FRF's vector
kernel split their work between threads (ctypes releases the GIL), and starting
threads for every call cost more than the work of a small one (1-5 ms of a 45 ms
batch). A forked child has none of its parent's threads, and a lock one of them held at
the fork would stay held there: the child forgets the pools and makes new ones.
"""

from __future__ import annotations

import os
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor


class ThreadPools:
    """One :class:`~concurrent.futures.ThreadPoolExecutor` per thread count, made on
    first use and kept; callers running at once share them.

    Parameters
    ----------
    prefix : str
        The threads' name prefix (``mesg-engine``: what a profiler shows).
    """

    def __init__(self, prefix: str) -> None:
        self.prefix = prefix
        self._pools: dict[int, ThreadPoolExecutor] = {}
        self._lock = threading.Lock()
        if hasattr(os, "register_at_fork"):
            os.register_at_fork(after_in_child=self._forget)

    def get(self, threads: int) -> ThreadPoolExecutor:
        """The pool of ``threads`` threads."""
        with self._lock:
            if threads not in self._pools:
                import concurrent.futures

                self._pools[threads] = concurrent.futures.ThreadPoolExecutor(
                    max_workers=threads, thread_name_prefix=self.prefix)
            return self._pools[threads]

    def __contains__(self, threads: int) -> bool:
        return threads in self._pools

    def _forget(self) -> None:
        """In a forked child: the parent's threads do not exist there."""
        self._pools = {}
        self._lock = threading.Lock()
