"""The digital model's memory of discretised DSPs and sampled plants
(mesg.digital.model._REMEMBERED, a mesg.memo.Memory): a loop built again shares them,
read-only, and equals a build from nothing bit for bit; another plant or DSP is built anew; the
matched map is never remembered."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from support.table1 import table1_loop

import mesg.digital.model as model
from mesg.digital import DigitalOptions, digital_loop
from mesg.digital.model import dsp_statespace
from mesg.params import params_from_mapping

_MATRICES = ("A", "E", "Bq", "Bs", "Cq", "Dq", "Cs", "Ds", "Fs", "Cy", "Dy", "Fy", "Gy")


def _same(a, b) -> bool:
    return all(np.array_equal(getattr(a, m).view(np.int64), getattr(b, m).view(np.int64))
               for m in _MATRICES)


@pytest.mark.parametrize("options", [DigitalOptions(), DigitalOptions(method="zoh"),
                                     DigitalOptions(prewarp_hz=500.0)])
def test_a_remembered_build_equals_one_from_nothing(monkeypatch, options):
    loop = table1_loop("full")
    first = digital_loop(loop, options)
    again = digital_loop(loop, options)
    monkeypatch.setattr(model, "_REMEMBERED", type(model._REMEMBERED)())
    fresh = digital_loop(loop, options)
    assert _same(first, fresh) and _same(again, fresh)


def test_what_is_remembered_is_shared_and_read_only():
    loop = table1_loop("inner")
    a, b = dsp_statespace(loop), dsp_statespace(loop)
    assert a is b
    with pytest.raises(ValueError, match="read-only"):
        a.A[0, 0] += 1.0


def test_another_plant_or_prewarp_is_built_anew(monkeypatch):
    loop = table1_loop("full")
    calls = []
    real = model.sample_plant
    monkeypatch.setattr(model, "sample_plant", lambda *a: calls.append(1) or real(*a))
    monkeypatch.setattr(model, "_REMEMBERED", type(model._REMEMBERED)())
    digital_loop(loop)
    digital_loop(loop)
    assert len(calls) == 1
    other = dataclasses.replace(loop, plant=params_from_mapping({"rotor": {"C": 4.3e-11}}))
    digital_loop(other)
    assert len(calls) == 2
    one = dsp_statespace(loop, DigitalOptions(prewarp_hz=400.0))
    two = dsp_statespace(loop, DigitalOptions(prewarp_hz=500.0))
    assert one is not two and not np.array_equal(one.A, two.A)


def test_the_matched_map_is_not_remembered():
    loop = table1_loop("inner")
    options = DigitalOptions(method="matched")
    assert dsp_statespace(loop, options) is not dsp_statespace(loop, options)
