"""Check reported margin crossings on an independent model's frequency response."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest


def assert_crossings_on(ours, theirs: Callable[[np.ndarray], np.ndarray],
                        grid_hz: np.ndarray) -> None:
    """Every crossing of ``ours`` (a :class:`mesg.lti.SisoMargins`) holds on ``theirs``
    (frequency in Hz -> complex L): |L| = 1 with the reported phase margin at a gain
    crossing, L real negative with the reported gain margin at a phase crossing; and the
    dense ``grid_hz`` of ``theirs`` shows as many crossings as ``ours`` reports there."""
    for c in ours.gain_crossings:
        value = theirs(c.frequency_hz)[0]
        assert abs(value) == pytest.approx(1.0, abs=1e-6)
        assert (np.degrees(np.angle(value)) + 360) % 360 - 180 == pytest.approx(c.margin,
                                                                                abs=1e-4)
    for c in ours.phase_crossings:
        if c.frequency_hz == 0.0:
            continue
        value = theirs(c.frequency_hz)[0]
        assert value.real < 0 and abs(value.imag) < 1e-6 * abs(value)
        assert -20 * np.log10(abs(value)) == pytest.approx(c.margin, abs=1e-5)
    value = theirs(grid_hz)
    magnitude = np.log(np.abs(value))
    assert len(ours.gain_crossings) == np.count_nonzero(
        np.sign(magnitude[:-1]) != np.sign(magnitude[1:]))
    changes = np.flatnonzero(np.sign(value.imag[:-1]) != np.sign(value.imag[1:]))
    negative = [i for i in changes if value.real[i] < 0 and value.real[i + 1] < 0]
    inside = [c for c in ours.phase_crossings if grid_hz[0] < c.frequency_hz < grid_hz[-1]]
    assert len(inside) == len(negative)
