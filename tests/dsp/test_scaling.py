"""The row bounds of mesg.dsp.scaling on Table 1's full loop (seed D, Tustin).

* which rows are bounded through the closed loop: exactly D's integrators and every
  row downstream of them (found here by walking the rows' sources), none of the
  controller's; with ``envelope="loop"`` every row, no bound above the ADC envelope's;
* the L1 bound is the least one: the worst-case input sequence
  u_j[k] = range sign(h_j[N-1-k]) (from the network's own impulse response) drives u_x,
  simulated by python-control, to the bound within 1e-7 and never beyond; random
  inputs within range stay below every open-loop row's bound;
* the closed-loop bound of an integrator state equals the L1 norms of its impulse
  responses from the case rate (held first-order: it enters at k and k + 1) and the
  excitation, simulated sample by sample, times the linear range; the linear range
  puts the DAC at its limit at the worst frequency;
* every closed-loop row's bound is at least its steady value under constant rates at the
  measuring range (both axes, the signs that add; run in time), and equals it for O's
  sections, which it sets (their sinusoid bound is several times smaller);
* ``linf`` bounds never exceed ``l1`` ones; static rows get |c| range exactly;
* ``closed_loop_system`` with the network is the model's digital loop;
* bad arguments and an unstable loop (ZOH with the seed's D) raise ConfigurationError.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from support.table1 import table1_loop

from mesg.digital.model import W_NAMES, Y_NAMES, DigitalOptions, digital_loop
from mesg.dsp.arithmetic import fixed_design
from mesg.dsp.network import dsp_network
from mesg.dsp.scaling import closed_loop_system, linear_range, row_bounds
from mesg.errors import ConfigurationError

RANGE_V = 10.0
T = 1.0 / 20_000.0
INTEGRATORS = {"inner.ud_x.u_y.1", "inner.ud_y.u_x.1"}


@pytest.fixture(scope="module")
def loop():
    return table1_loop("full", inner="seed")


@pytest.fixture(scope="module")
def network(loop):
    return dsp_network(loop, DigitalOptions())


@pytest.fixture(scope="module")
def adc(loop, network):
    return row_bounds(loop, network, input_range_v=RANGE_V)


@pytest.fixture(scope="module")
def enveloped(loop, network):
    return row_bounds(loop, network, envelope="loop", input_range_v=RANGE_V)


@pytest.fixture(scope="module")
def linf(loop, network):
    return row_bounds(loop, network, norm="linf", input_range_v=RANGE_V)


def _downstream(network, seeds: set[str]) -> set[str]:
    """Every row reading (directly or through other rows) one of ``seeds``."""
    found = set(seeds)
    while True:
        more = found | {r.target for r in network.rows if found & set(r.sources)}
        if more == found:
            return found
        found = more


def _open_loop_rows(network, scaling) -> list[str]:
    return [r.target for r in network.rows if r.target not in scaling.closed_loop]


def test_closed_loop_rows_are_the_integrators_and_downstream(network, adc):
    integrators = {r.target for r in network.updates
                   if dict(zip(r.sources, r.coefficients, strict=True)).get(r.target) == 1.0}
    assert integrators == INTEGRATORS
    expected = _downstream(network, integrators)
    assert adc.closed_loop == frozenset(expected)
    assert {"ud_x", "ud_y", "dac_x", "dac_y", "drive_x", "rate_out_y"} <= adc.closed_loop
    assert any(t.startswith("outer.") for t in adc.closed_loop)  # O integrates D's output
    controller = {s for s in network.states if s.startswith("controller.")}
    assert len(controller) == 4 and not controller & adc.closed_loop
    assert {"err_x", "u_x", "u_y", "stiff_y", "inner.ud_x.u_y.0"}.isdisjoint(adc.closed_loop)
    assert set(adc.bounds) == {r.target for r in network.rows}
    assert all(math.isfinite(b) and b > 0 for b in adc.bounds.values())


def test_scaling_facts(loop, network, adc):
    assert adc.norm.value == "l1" and adc.envelope.value == "adc"
    assert adc.input_range_v == RANGE_V
    rate, excite = linear_range(loop, network)
    assert adc.rate_range == rate and adc.excite_range_v == excite
    assert 0.1 < rate < 10.0 and 0 < excite < 1.0  # rad/s, V
    radius = np.abs(np.linalg.eigvals(closed_loop_system(loop, network).linear().A)).max()
    assert adc.spectral_radius == pytest.approx(radius, rel=1e-12)
    assert 0.999 < radius < 1.0


def test_static_rows_get_their_coefficients_times_the_range(network, adc):
    for row in network.nodes:
        if row.target in ("err_x", "err_y", "stiff_x", "stiff_y"):
            expected = sum(abs(c) for c in row.coefficients) * RANGE_V
            assert adc.bounds[row.target] == pytest.approx(expected, rel=1e-14)
    assert adc.bounds["err_x"] == pytest.approx(2 * RANGE_V, rel=1e-14)


@pytest.fixture(scope="module")
def u_x_response(network):
    """u_x's impulse responses from every input, h[0..N-1], by iterating the network's
    state space (N = 260,000: the lag's pole 0.99994 leaves < 1e-7 of the L1 norm)."""
    ss = network.statespace()
    i = ss.outputs.index("u_x")
    A, B, C, D = ss.A, ss.B, ss.C[[i]], ss.D[[i]]
    steps = 260_000
    h = np.empty((steps, B.shape[1]))
    h[0] = D[0]
    X = B.copy()
    for k in range(1, steps):
        h[k] = C[0] @ X
        X = A @ X
    return (A, B, C, D), h


def test_l1_bound_is_reached_by_the_worst_case_input(network, adc, u_x_response):
    (A, B, C, D), h = u_x_response
    bound = adc.bounds["u_x"]
    assert "u_x" not in adc.closed_loop
    # The partial sums approach the bound from below.
    partial = RANGE_V * np.abs(h).sum()
    assert partial <= bound and partial >= bound * (1 - 1e-7)
    u = RANGE_V * np.sign(h[::-1]).T  # u_j[k] = range sign(h_j[N-1-k])
    assert np.abs(u).max() == RANGE_V
    y = control.forced_response(control.ss(A, B, C, D, T), U=u, squeeze=False).outputs[0]
    assert y[-1] == pytest.approx(bound, rel=1e-7)
    assert np.abs(y).max() <= bound * (1 + 1e-12)
    assert np.abs(y).max() == y[-1]


def test_random_inputs_stay_below_every_open_loop_bound(network, adc):
    ss = network.statespace()
    rows = [ss.outputs.index(t if t in ss.outputs else f"state:{t}")
            for t in _open_loop_rows(network, adc)]
    assert len(rows) >= 12
    rng = np.random.default_rng(5)
    steps = 20_000
    square = RANGE_V * np.sign(np.sin(2 * np.pi * 3.0 * T * np.arange(steps)))
    for u in (RANGE_V * rng.choice([-1.0, 1.0], (4, steps)),
              rng.uniform(-RANGE_V, RANGE_V, (4, steps)),
              np.array([square, square, -square, -square])):  # err = pos - excite = 2 square
        y = control.forced_response(control.ss(ss.A, ss.B, ss.C[rows], ss.D[rows], T),
                                    U=u, squeeze=False).outputs
        for index, target in zip(range(len(rows)), _open_loop_rows(network, adc), strict=True):
            peak = np.abs(y[index]).max()
            assert peak <= adc.bounds[target], target
    # A square wave near the controller's band drives u_x to a good part of its bound.
    assert np.abs(y[_open_loop_rows(network, adc).index("u_x")]).max() > 0.3 * adc.bounds["u_x"]


def _closed_loop_l1(lin, row: int, name: str, steps: int) -> float:
    """sum_k |y_row[k]| for a unit impulse of the loop input ``name`` at k = 0: a rate
    also appears as the next sample's rate at k = -1 (its first-order hold), so the state
    starts at B[:, rate_next]."""
    index = W_NAMES.index(name)
    x = np.zeros(lin.A.shape[0])
    w0 = np.zeros(lin.B.shape[1])
    w0[index] = 1.0
    if name.startswith("rate_"):
        x = lin.B[:, W_NAMES.index(name[:-2] + "_next" + name[-2:])].copy()
    total = abs(lin.C[row] @ x + lin.D[row] @ w0)
    x = lin.A @ x + lin.B @ w0
    c = lin.C[row]
    values = np.empty(steps)
    for k in range(steps):
        values[k] = c @ x
        x = lin.A @ x
    return float(total + math.fsum(np.abs(values)))


def test_closed_loop_bound_of_the_integrator(loop, network, adc):
    lure = closed_loop_system(loop, network)
    lin = lure.linear()
    radius = np.abs(np.linalg.eigvals(lin.A)).max()
    steps = int(math.log(1e-10) / math.log(radius)) + 1  # ~36,000 samples
    for target in ("inner.ud_x.u_y.1", "dac_x"):
        row = lure.outputs.index(target if target in lure.outputs else f"state:{target}")
        expected = (adc.rate_range * sum(_closed_loop_l1(lin, row, n, steps)
                                         for n in ("rate_x", "rate_y"))
                    + adc.excite_range_v * sum(_closed_loop_l1(lin, row, n, steps)
                                               for n in ("excite_x", "excite_y")))
        assert adc.bounds[target] == pytest.approx(expected, rel=1e-8), target


def _steady_by_run(lin, rows: list[int], rates: tuple[float, float],
                   seconds: float = 8.0) -> np.ndarray:
    """The outputs ``rows`` at the end of a run of the linear closed loop from rest under
    constant rates (rad/s) about x and y (each held first-order: its next-sample column
    fed too), scipy.signal.dlsim."""
    from scipy.signal import dlsim

    cols = [W_NAMES.index(n) for n in ("rate_x", "rate_next_x", "rate_y", "rate_next_y")]
    steps = int(seconds / lin.period_s)
    u = np.tile([rates[0], rates[0], rates[1], rates[1]], (steps, 1))
    _, y, _ = dlsim((lin.A, lin.B[:, cols], lin.C[rows], lin.D[np.ix_(rows, cols)],
                     lin.period_s), u)
    return y[-1]


def test_closed_loop_rows_hold_constant_rates_at_the_measuring_range(loop, network, adc):
    """Every closed-loop row's bound is at least its steady value under constant rates at
    the measuring range (both axes at once, the signs that add), run in time; O's
    sections, which integrate the rate, are set by it (their sinusoid bound is far
    below), D's integrator and the DAC commands keep their sinusoid bound."""
    lure = closed_loop_system(loop, network)
    lin = lure.linear()
    targets = sorted(adc.closed_loop)
    rows = [lure.outputs.index(t if t in lure.outputs else f"state:{t}") for t in targets]
    dac = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]
    # the measuring range: the DAC limit over the steady DAC command, per axis
    measuring = [network.dac_limit / np.max(np.abs(_steady_by_run(lin, dac, unit)))
                 for unit in ((1.0, 0.0), (0.0, 1.0))]
    assert adc.measuring_range_rad_s == pytest.approx(measuring, rel=1e-6)
    steady = np.max([np.abs(_steady_by_run(lin, rows, (sx * measuring[0], sy * measuring[1])))
                     for sx in (1, -1) for sy in (1, -1)], axis=0)
    for target, value in zip(targets, steady, strict=True):
        if target in adc.constant_rate_rows:
            assert adc.bounds[target] == pytest.approx(value, rel=1e-5), target
        else:
            assert adc.bounds[target] >= value * (1 - 1e-6), target
    sections = {f"outer.rate_out_{a}.drive_{b}.{k}" for a in "xy" for b in "xy" for k in (0, 1)}
    assert sections <= adc.constant_rate_rows <= adc.closed_loop
    assert not adc.constant_rate_rows & (INTEGRATORS | {"dac_x", "dac_y"})
    # the cross-axis section: its sinusoid bound (the L1 norm times the largest
    # sinusoids) is several times below its steady value at the measuring range
    row = lure.outputs.index("state:outer.rate_out_x.drive_y.0")
    radius = np.abs(np.linalg.eigvals(lin.A)).max()
    steps = int(math.log(1e-10) / math.log(radius)) + 1
    sinusoid = (adc.rate_range * sum(_closed_loop_l1(lin, row, n, steps)
                                     for n in ("rate_x", "rate_y"))
                + adc.excite_range_v * sum(_closed_loop_l1(lin, row, n, steps)
                                           for n in ("excite_x", "excite_y")))
    assert adc.bounds["outer.rate_out_x.drive_y.0"] > 3.0 * sinusoid


def test_linear_range_puts_the_dac_at_its_limit(loop, network, adc):
    lin = closed_loop_system(loop, network).linear()
    w = np.concatenate([np.geomspace(1e-6, math.pi, 6000)])
    z = np.exp(1j * w)
    n = lin.A.shape[0]
    dac = [Y_NAMES.index("dac_x"), Y_NAMES.index("dac_y")]
    worst = 0.0
    for name in ("rate_x", "rate_y"):
        now, later = W_NAMES.index(name), W_NAMES.index(name[:-2] + "_next" + name[-2:])
        M = z[:, None, None] * np.eye(n) - lin.A
        B = lin.B[:, [now, later]]
        X = np.linalg.solve(M, np.broadcast_to(B, (z.size,) + B.shape))
        H = lin.C[dac] @ X + lin.D[np.ix_(dac, [now, later])]
        # (H0 + z H1): the rate at k + 1 enters one sample early.
        total = H[:, :, 0] + z[:, None] * H[:, :, 1]
        worst = max(worst, float(np.abs(total).max()))
    assert worst * adc.rate_range <= network.dac_limit * (1 + 1e-9)
    assert worst * adc.rate_range >= network.dac_limit * (1 - 1e-3)


def test_loop_envelope_is_tighter(network, adc, enveloped):
    assert enveloped.envelope.value == "loop"
    assert enveloped.closed_loop == frozenset(r.target for r in network.rows)
    assert enveloped.rate_range == adc.rate_range
    tighter = 0
    for target in enveloped.bounds:
        if target in adc.closed_loop:  # the same closed-loop computation
            assert enveloped.bounds[target] == pytest.approx(adc.bounds[target], rel=1e-12)
        else:
            assert enveloped.bounds[target] <= adc.bounds[target], target
            tighter += enveloped.bounds[target] < 0.5 * adc.bounds[target]
    assert tighter >= 4  # the ADC range is far beyond what the working loop leaves


def test_linf_never_exceeds_l1(network, adc, linf):
    assert linf.norm.value == "linf"
    assert linf.closed_loop == adc.closed_loop
    for target, bound in linf.bounds.items():
        assert 0 < bound <= adc.bounds[target] * (1 + 1e-12), target
    assert linf.bounds["err_x"] == pytest.approx(adc.bounds["err_x"], rel=1e-14)
    # u_x: the controller's peak gain from pos_x and from excite_x, times the range.
    ss = network.statespace()
    i = ss.outputs.index("u_x")
    z = np.exp(1j * np.geomspace(1e-7, math.pi, 20_000))
    H = ss.frequency_response(z)[:, i]
    peaks = np.abs(H).max(axis=0)
    assert linf.bounds["u_x"] == pytest.approx(RANGE_V * peaks.sum(), rel=1e-6)
    assert linf.bounds["u_x"] < 0.9 * adc.bounds["u_x"]  # 0.60


def test_closed_loop_system_is_the_digital_loop(loop, network):
    """The closed loop with the network as its DSP has the model's responses from every
    loop input to every recorded output (different realisations, same loop)."""
    lure = closed_loop_system(loop, network)
    assert lure.inputs == W_NAMES
    ss = network.statespace()
    assert lure.outputs == Y_NAMES + tuple(o for o in ss.outputs if o not in network.outputs)
    mine, theirs = lure.linear(), digital_loop(loop).linear()
    z = np.exp(2j * np.pi * np.geomspace(0.1, 9000.0, 60) * T)

    def frf(lin):
        n, rows = lin.A.shape[0], len(Y_NAMES)
        M = z[:, None, None] * np.eye(n) - lin.A
        X = np.linalg.solve(M, np.broadcast_to(lin.B, (z.size,) + lin.B.shape))
        return lin.C[:rows] @ X + lin.D[:rows]

    H, H_model = frf(mine), frf(theirs)
    scale = np.abs(H_model).max(axis=(0, 2))
    assert np.max(np.abs(H - H_model).max(axis=(0, 2)) / scale) <= 1e-10
    injected = closed_loop_system(loop, network, injections=True)
    assert injected.inputs[:len(W_NAMES)] == W_NAMES
    injections = network.statespace(injections=True).inputs[len(network.inputs):]
    assert injected.inputs == W_NAMES + injections
    assert all(n.startswith("inject:") for n in injections)


# --------------------------------------------------------------------------------------
# Refusals
# --------------------------------------------------------------------------------------

@pytest.mark.parametrize(("kwargs", "message"), [
    ({"norm": "l2"}, "l1, linf"),
    ({"envelope": "dac"}, "adc, loop"),
    ({"input_range_v": 0.0}, "input range"),
    ({"input_range_v": -1.0}, "input range"),
    ({"input_range_v": math.inf}, "input range"),
    ({"input_range_v": math.nan}, "input range"),
])
def test_bad_arguments_raise(loop, network, kwargs, message):
    with pytest.raises(ConfigurationError, match=message):
        row_bounds(loop, network, **kwargs)


@pytest.fixture(scope="module")
def plain():
    loop = table1_loop("plain")
    network = dsp_network(loop)
    return loop, network, row_bounds(loop, network)


def test_plain_loop_is_bounded_from_the_open_loop(plain):
    loop, network, scaling = plain
    assert scaling.closed_loop == frozenset()
    assert all(math.isfinite(b) for b in scaling.bounds.values())
    assert scaling.bounds["u_x"] > 0 and scaling.bounds["dac_x"] == scaling.bounds["u_x"]
    for name, value in (("rate_range", math.nan), ("excite_range_v", -1.0),
                        ("rate_range", math.inf)):
        with pytest.raises(ConfigurationError, match="range"):
            row_bounds(loop, network, **{name: value})


def test_plain_loop_has_a_fixed_point_design(plain):
    _, network, scaling = plain
    design = fixed_design(network, scaling.bounds, 16, RANGE_V)
    assert len(design.rows) == len(network.rows)


def test_unstable_loop_is_refused():
    """ZOH with the seed's D: the hidden nutation mode leaves the unit circle, and D's
    integrator rows have no bound."""
    loop = table1_loop("full", inner="seed")
    options = DigitalOptions(method="zoh")
    network = dsp_network(loop, options)
    radius = np.abs(np.linalg.eigvals(
        closed_loop_system(loop, network, options=options).linear().A)).max()
    assert radius > 1.005
    with pytest.raises(ConfigurationError, match="unstable") as info:
        row_bounds(loop, network, options=options, rate_range=0.5, excite_range_v=0.01)
    assert f"{radius:.6f}" in str(info.value)
    assert "integrate" in str(info.value) and "ud_x" in str(info.value)
