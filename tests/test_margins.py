"""Margins at every break point (mesg.margins), checked by an independent route: the
closed loop's own eigenvalues with the gain at the break point changed by the reported
margin must sit on the stability boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mesg
from mesg.digital.model import DigitalOptions, digital_loop
from mesg.margins import BREAK_POINTS, all_margins, break_point_margins, gain_margins
from mesg.params import params_from_mapping


def _loop(table1, design, inner, plant=None):
    return mesg.Loop.build(table1 if plant is None else plant,
                           mesg.LoopOptions("inner", inner=inner), nominal=table1,
                           design=design)


def _digital_growth_with_gain(loop, gains):
    """Largest |z| of the DSP loop with the DAC command multiplied by diag(gains)."""
    lure = digital_loop(loop, DigitalOptions())
    k = np.diag(gains)
    # x+ = A x + Bq m + Bs v,  m = Cq x,  v = k c,  c = Cs x + Fs m
    A = lure.A + lure.Bq @ lure.Cq + lure.Bs @ k @ (lure.Cs + lure.Fs @ lure.Cq)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_dac_gain_margins_put_a_pole_on_the_unit_circle(table1, design, inner):
    """Scaling the x axis's DAC command by the reported x-axis gain margins (the y loop
    closed and unscaled) puts the DSP loop exactly on the stability boundary."""
    loop = _loop(table1, design, inner)
    margins = break_point_margins(loop, "dac", "digital").axes[0]
    down, up = gain_margins(margins)
    assert math.isfinite(down) and math.isfinite(up)
    for db_change in (-down, up):
        k = 10 ** (db_change / 20)
        assert _digital_growth_with_gain(loop, (k, 1.0)) == pytest.approx(1.0, abs=1e-7)
        # and a little less change keeps it stable
        k_inside = 10 ** (0.98 * db_change / 20)
        assert _digital_growth_with_gain(loop, (k_inside, 1.0)) < 1.0


@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_whirl_gain_margins_scale_both_axes(table1, design, inner):
    """A whirl mode's gain margin is a common gain change of both axes."""
    loop = _loop(table1, design, inner)
    m = break_point_margins(loop, "dac", "digital")
    assert m.whirl is not None
    down = min(gain_margins(w)[0] for w in m.whirl)
    k = 10 ** (-down / 20)
    assert _digital_growth_with_gain(loop, (k, k)) == pytest.approx(1.0, abs=1e-7)


def test_seed_decoupler_margins_at_the_dac_are_the_issue_measurement(table1, design):
    """The independent re-derivation of issue 16 found, broken at the DAC of the Tustin
    DSP loop on Table 1 with the seed's D and the lead-10 design, 1.16 dB of downward
    gain margin and 9.7 deg near 400 Hz; mesg's break point reproduces both."""
    spec = params_from_mapping({"controller": {"lead_ratio": 10.0}})
    loop = mesg.Loop.build(spec, mesg.LoopOptions("inner", inner="seed"))
    m = break_point_margins(loop, "dac", "digital")
    assert m.gain_margin_down_db == pytest.approx(1.16, abs=0.01)
    crossing = min((c for w in m.whirl for c in w.gain_crossings), key=lambda c: abs(c.margin))
    assert abs(crossing.margin) == pytest.approx(9.7, abs=0.05)
    assert crossing.frequency_hz == pytest.approx(399.7, abs=0.5)


@pytest.mark.slow
def test_every_break_point_in_both_domains_worst_first(table1, design):
    margins = all_margins(_loop(table1, design, "damped"))
    assert {(m.point, m.domain) for m in margins} == {
        (p, d) for p in BREAK_POINTS for d in ("digital", "continuous")}
    shortfalls = [m.shortfall(6.0, 30.0) for m in margins]
    assert shortfalls == sorted(shortfalls)


def test_anisotropic_loop_has_no_whirl_margins(design):
    plant = params_from_mapping({"rotor": {"Je": [7.2e-13, 7.6e-13]}})
    loop = mesg.Loop.build(plant, mesg.LoopOptions("inner"))
    m = break_point_margins(loop, "dac", "continuous")
    assert m.whirl is None
    assert m.axes[0].gain_crossings


def test_continuous_dac_margin_matches_closed_loop_eigenvalues(table1, design):
    """Continuous: the x axis's DAC gain scaled by its downward margin puts a pole of the
    state-space interconnection on the imaginary axis."""
    from mesg.loop.statespace import broken_statespace

    loop = _loop(table1, design, "seed")
    down, _ = gain_margins(break_point_margins(loop, "dac", "continuous").axes[0])
    broken = broken_statespace(loop, "dac")
    k = np.diag([10 ** (-down / 20), 1.0])
    # dac = k dac_loop:  x' = A x + B_dac k (C x + D dac)  with D = 0 at the torquer command
    B = broken.B[:, :2]
    assert np.all(broken.D[:, :2] == 0)
    A = broken.A + B @ k @ broken.C
    growth = np.max(np.linalg.eigvals(A).real)
    assert abs(growth) < 1e-6 * np.max(np.abs(np.linalg.eigvals(A)))


@pytest.mark.parametrize("point", BREAK_POINTS)
@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_every_digital_break_point_closes_into_the_dsp_loop(table1, design, inner, point):
    """Closing the broken DSP loop (w = y) gives the digital loop's own eigenvalues --
    which fixes the sign of L -- and closing it through the x axis's reported gain
    margins (the y axis closed) puts it on the unit circle."""
    from mesg.margins import digital_broken_loop

    loop = _loop(table1, design, inner)
    A, B, C, D = digital_broken_loop(loop, point)
    assert np.all(D == 0)
    closed = np.sort_complex(np.linalg.eigvals(A + B @ C))
    reference = np.sort_complex(np.linalg.eigvals(digital_loop(loop).linear().A))
    assert np.max(np.abs(closed - reference)) < 1e-9
    down, up = gain_margins(break_point_margins(loop, point, "digital").axes[0])
    for db_change in (-down, up):
        if not math.isfinite(db_change):
            continue
        k = np.diag([10 ** (db_change / 20), 1.0])
        growth = np.max(np.abs(np.linalg.eigvals(A + B @ k @ C)))
        assert growth == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize("point", BREAK_POINTS)
@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_every_continuous_break_point_closes_into_the_loop(table1, design, inner, point):
    """Closing the broken state space (w = y) gives the closed loop's own eigenvalues at
    every break point, and an isotropic loop's whirl loops L11 +- i L21 are the
    eigenvalues of the 2x2 return ratio there."""
    from mesg.loop.statespace import broken_statespace, loop_statespace
    from mesg.margins import continuous_return_ratio

    loop = _loop(table1, design, inner)
    broken = broken_statespace(loop, point)
    B, D = broken.B[:, :2], broken.D[:, :2]
    closed = broken.A + B @ np.linalg.solve(np.eye(2) - D, broken.C)
    ours = np.sort_complex(np.linalg.eigvals(closed))
    reference = np.sort_complex(np.linalg.eigvals(loop_statespace(loop).A))
    assert np.max(np.abs(ours - reference) / np.maximum(np.abs(reference), 1.0)) < 1e-9
    L = continuous_return_ratio(loop, point)(2j * np.pi * np.array([10.0, 399.0, 1300.0]))
    eigenvalues = np.linalg.eigvals(L)
    for whirl in (L[:, 0, 0] + 1j * L[:, 1, 0], L[:, 0, 0] - 1j * L[:, 1, 0]):
        distance = np.min(np.abs(eigenvalues - whirl[:, None]), axis=1)
        assert np.all(distance <= 1e-9 * np.abs(whirl))
