"""Memory of built models by exact content: a box search, a mismatch study or a
population builds the same blocks, the same sampled plant and the same discretised DSP
many times over (1,024 corners of a ten-dimensional box are 32 plants times 32 sets of
estimates), so each is built once and shared.

What is remembered is keyed by exactly what it is a function of — :func:`exact_key`
gives the pickled bytes of those values, so two floats that differ in any bit (0.0 and
-0.0 too) are two keys, and equal keys mean equal inputs — and is shared by every later
build with that key: :class:`Memory` makes its arrays read-only (:func:`freeze`), so
that no caller can change what another one holds.
"""

from __future__ import annotations

import dataclasses
import pickle
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable
from typing import TypeVar

import numpy as np

T = TypeVar("T")


def exact_key(*values: object) -> bytes:
    """The values' pickled bytes: equal for equal inputs, bit for bit.

    Two equal values may pickle differently (one object referenced twice is written
    once); that only costs a build, never returns another input's result.
    """
    return pickle.dumps(values, protocol=pickle.HIGHEST_PROTOCOL)


def freeze(value: object) -> None:
    """Make every array in ``value`` read-only: an array, or those in the fields of a
    dataclass or the items of a tuple or list, recursively (callables are left alone)."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for field in dataclasses.fields(value):
            freeze(getattr(value, field.name))
    elif isinstance(value, tuple | list):
        for item in value:
            freeze(item)


class Memory:
    """A thread-safe least-recently-used store of built values.

    Parameters
    ----------
    size : int
        How many values it keeps (default 256).
    """

    def __init__(self, size: int = 256) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"Memory: size = {size!r}: expected a whole number >= 1")
        self.size = size
        self._values: OrderedDict[Hashable, object] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._values)

    def __contains__(self, key: Hashable) -> bool:
        return key in self._values

    def get(self, key: Hashable, build: Callable[[], T]) -> T:
        """``build()``, or what it returned for the same ``key`` before; what is kept is
        made read-only (:func:`freeze`)."""
        with self._lock:
            if key in self._values:
                self._values.move_to_end(key)
                return self._values[key]  # type: ignore[return-value]
        value = build()
        freeze(value)
        with self._lock:
            self._values[key] = value
            while len(self._values) > self.size:
                self._values.popitem(last=False)
        return value
