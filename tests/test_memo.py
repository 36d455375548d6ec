"""Memory of built models (mesg.memo): keys exact to the bit, least recently used
evicted, what is kept read-only all the way down."""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest

from mesg.memo import Memory, exact_key, freeze


def test_exact_keys_tell_every_bit_apart():
    assert exact_key(0.0) != exact_key(-0.0)  # equal floats, other bits
    assert exact_key(1.0, "a") == exact_key(1.0, "a")
    assert exact_key(1.0, "a") != exact_key("a", 1.0)
    assert exact_key(float("nan")) == exact_key(float("nan"))
    assert exact_key(np.nextafter(1.0, 2.0)) != exact_key(1.0)


@dataclasses.dataclass(frozen=True)
class _Inner:
    matrix: np.ndarray


@dataclasses.dataclass(frozen=True)
class _Outer:
    inner: _Inner
    arrays: tuple
    build: object


def test_freeze_reaches_nested_dataclasses_tuples_and_lists():
    value = _Outer(_Inner(np.eye(2)), (np.zeros(3), [np.ones(2)]), lambda: np.eye(1))
    freeze(value)
    for array in (value.inner.matrix, value.arrays[0], value.arrays[1][0]):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 5.0
    assert value.build()[0, 0] == 1.0  # a callable is left alone


def test_memory_builds_once_shares_and_evicts_the_least_recently_used():
    memory = Memory(2)
    calls = []

    def build(name):
        calls.append(name)
        return np.full(2, len(calls), dtype=float)

    a = memory.get("a", lambda: build("a"))
    assert memory.get("a", lambda: build("again")) is a and calls == ["a"]
    with pytest.raises(ValueError, match="read-only"):
        a[0] = 0.0
    memory.get("b", lambda: build("b"))
    memory.get("a", lambda: build("again"))  # a is now the most recent
    memory.get("c", lambda: build("c"))      # evicts b
    assert "a" in memory and "c" in memory and "b" not in memory and len(memory) == 2
    memory.get("b", lambda: build("b"))
    assert calls == ["a", "b", "c", "b"]


def test_memory_is_safe_from_several_threads():
    memory = Memory(64)
    results = []

    def work():
        for i in range(200):
            results.append((i % 50, memory.get(i % 50, lambda i=i: (i % 50, np.arange(3)))))

    threads = [threading.Thread(target=work) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    # the threads' appends interleave in any order: each result is checked against its
    # own key
    assert len(results) == 800 and all(key == value[0] for key, value in results)
    assert sorted(key for key, _ in results) == sorted(i % 50 for _ in range(4)
                                                        for i in range(200))


@pytest.mark.parametrize("size", [0, -1, 2.5, True, "3"])
def test_a_memory_needs_a_whole_positive_size(size):
    with pytest.raises(ValueError, match="expected a whole number >= 1"):
        Memory(size)
