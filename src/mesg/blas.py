"""One BLAS thread for mesg's many small dense solves.

mesg's matrices have a few dozen states; a multi-threaded BLAS (OpenBLAS's default on a
multi-core machine) spends more time waking its threads than computing: a digital-loop
build measured 80 ms with the default threads on a 2-core machine, 2 ms with one.
``mesg/__init__.py`` sets the environment for that when mesg is imported before numpy
(the command line); :func:`single_threaded` does it at run time, for programs that
imported numpy first, around the analyses that build thousands of small models (box
searches, verification, tuning, margins).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from typing import TypeVar

F = TypeVar("F", bound=Callable)


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """Limit the BLAS libraries loaded in this process to one thread inside the block."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def one_blas_thread(function: F) -> F:
    """Decorator: run ``function`` under :func:`single_threaded`."""
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with single_threaded():
            return function(*args, **kwargs)

    return wrapper  # type: ignore[return-value]
