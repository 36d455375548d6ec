"""The DSP program of mesg.dsp.network against independent routes to the same equations.

* **the network is the model**: the frequency response of ``DspNetwork.statespace()``
  equals that of the Python DSP model's own difference equations
  (``mesg.digital.model._dsp``, built block by block from ``discretize_block`` /
  ``matched_siso`` and ``connect``), for every configuration, inner decoupler, method
  and structure, on Table 1, an anisotropic set and a mismatched (true vs nominal) pair;
  block by block too, through the injection inputs (``inject:u_x`` reaches D's
  elements, ``inject:drive_x`` O's), against ``dsp_block``;
* **the rows are the state space**: the rows run as a program (an interpreter written
  here) give the same sequences as python-control's ``forced_response`` of the
  network's state space, and as that of the model's;
* **structure**: no algebraic loop, one update row per state, the D integrator's
  self-coefficient exactly 1.0 in coupled form, no stored structural zeros,
  ``feedback_states`` against the reachability of the state-space matrices;
* **sections**: O_xx's slow pole pair shares its section with the double zero it
  nearly cancels, the sections multiply back to the element, and a Tustin element
  equals the element at the prewarped bilinear map (a closed-form check).
"""

from __future__ import annotations

import itertools
import math
import warnings

import control
import numpy as np
import pytest
from support.table1 import table1, table1_design

import mesg
from mesg.choices import Method
from mesg.digital.model import DigitalOptions, _dsp, block_elements, converter_sides, dsp_block
from mesg.dsp.network import Row, discrete_element, dsp_network, sections
from mesg.errors import ConfigurationError
from mesg.loop.description import describe
from mesg.lti import Zpk

T = 1.0 / 20_000.0
# 100 frequencies from 1 Hz to 0.45 fs.
FREQUENCIES = np.linspace(1.0, 0.45 / T, 100)
Z = np.exp(2j * np.pi * FREQUENCIES * T)

# Coupled form: measured <= 1.4e-11 (matched, full loop; ~1e-13 for Tustin and ZOH).
COUPLED_TOL = 1e-10
# Direct form: the FRF of float64 direct-form biquads is itself only this accurate.
# Perturbing every coefficient of the full loop's direct network by half an ulp moves its
# response by ~3e-9 of its peak (O's slow pair and double zero, 1e-3 from z = 1, stored
# as polynomial coefficients); measured agreement: Tustin 1.8e-9, matched 3.1e-10. ZOH
# also takes its zeros from scipy's ss2zpk (polynomial roots, sqrt(eps) for the near
# double zero), measured 4.5e-8: see the report on discrete_zpk.
DIRECT_TOL = {Method.TUSTIN: 1e-8, Method.MATCHED: 1e-8, Method.ZOH: 2e-7}

ANISOTROPIC_TOML = """\
[rotor]
Je = [7.17e-13, 7.4e-13]
C = [4.21e-11, 4.5e-11]
[electronics]
Ks = [590.0, 610.0]
Kn = [3.36e-6, 3.45e-6]
Kv = [1.94e-9, 1.99e-9]
Ka = [2.54, 2.6]
"""


def _loop(configuration: str, inner: str = "seed", formulation: str = "rigid-body"):
    return mesg.Loop.build(table1(), mesg.LoopOptions(configuration, formulation, inner=inner),
                           design=table1_design())


@pytest.fixture(scope="module")
def anisotropic(tmp_path_factory):
    path = tmp_path_factory.mktemp("params") / "anisotropic.toml"
    path.write_text(ANISOTROPIC_TOML)
    params = mesg.load_params(path)
    assert not params.isotropic and params.rotor.Je == (7.17e-13, 7.4e-13)
    return params


def _model(loop, options):
    """The Python DSP model's difference equations, inputs pos, excite; outputs dac,
    drive, rate_out (whatever the configuration records)."""
    sides = converter_sides(describe(loop))
    network = dsp_network(loop, options)
    recorded = tuple(o for o in network.outputs if o not in sides.dac)
    return _dsp(loop, sides, recorded, options)


def _network_vs_model(loop, method, structure) -> np.ndarray:
    """Largest |H_network - H_model| per output, relative to that output's largest |H|
    (over the frequencies and inputs)."""
    options = DigitalOptions(method=method)
    with warnings.catch_warnings():  # scipy's BadCoefficients in the direct form's ZOH zeros
        warnings.simplefilter("ignore")
        network = dsp_network(loop, options, structure)
    ss = network.statespace()
    model = _model(loop, options)
    assert set(model.inputs) == set(network.inputs) == {"pos_x", "pos_y", "excite_x",
                                                        "excite_y"}
    assert model.outputs == network.outputs
    cols = [ss.inputs.index(n) for n in model.inputs]
    rows = [ss.outputs.index(n) for n in model.outputs]
    H = ss.frequency_response(Z)[:, rows][:, :, cols]
    H_model = model.frequency_response(Z)
    scale = np.abs(H_model).max(axis=(0, 2))
    assert np.all(scale > 0)
    return np.abs(H - H_model).max(axis=(0, 2)) / scale


def _tolerance(method: str, structure: str) -> float:
    return COUPLED_TOL if structure == "coupled" else DIRECT_TOL[Method(method)]


CASES = [("plain", "seed"), ("stiffness", "seed"), ("inner", "seed"), ("inner", "damped"),
         ("full", "seed"), ("full", "damped")]


@pytest.mark.parametrize("structure", ["coupled", "direct"])
@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
@pytest.mark.parametrize(("configuration", "inner"), CASES)
def test_network_frequency_response_equals_the_model(configuration, inner, method, structure):
    error = _network_vs_model(_loop(configuration, inner), method, structure)
    assert error.max() <= _tolerance(method, structure), error


@pytest.mark.parametrize("structure", ["coupled", "direct"])
@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
def test_network_equals_the_model_anisotropic_and_mismatched(anisotropic, method, structure):
    """An anisotropic rotor (D's diagonal gets dynamics of its own), the paper
    formulation, and a plant that differs from the nominal set the DSP is built on
    (either way round)."""
    nominal = table1()
    loops = [
        mesg.Loop.build(anisotropic, mesg.LoopOptions("full", "rigid-body", inner="damped")),
        mesg.Loop.build(anisotropic, mesg.LoopOptions("full", "paper", inner="seed")),
        mesg.Loop.build(nominal, mesg.LoopOptions("full", "rigid-body", inner="damped"),
                        nominal=anisotropic),
        mesg.Loop.build(anisotropic, mesg.LoopOptions("full", "rigid-body", inner="seed"),
                        nominal=nominal),
    ]
    # The mismatch is real: the DSP follows the nominal set, not the plant.
    assert loops[2].nominal is anisotropic and loops[2].plant is nominal
    for loop in loops:
        error = _network_vs_model(loop, method, structure)
        assert error.max() <= _tolerance(method, structure), (loop.options, error)


def test_mismatched_network_follows_the_nominal_set(anisotropic):
    """The DSP's blocks (Gc, D, O, k Kc) are built from the nominal set: a loop whose
    plant differs has the same rows as the matched loop on the nominal set, but for the
    recorded drive voltage, the true amplifier's Ka ud (and another network than the
    plant's own)."""
    options = mesg.LoopOptions("full", "rigid-body", inner="seed")
    design = table1_design()
    mismatched = dsp_network(mesg.Loop.build(anisotropic, options, nominal=table1(),
                                             design=design))
    matched = dsp_network(mesg.Loop.build(table1(), options, design=design))
    own = dsp_network(mesg.Loop.build(anisotropic, options))
    for mine, theirs in zip(mismatched.rows, matched.rows, strict=True):
        if mine.target in ("drive_x", "drive_y"):
            axis = "xy".index(mine.target[-1])
            assert mine.coefficients == (anisotropic.electronics.Ka[axis],)
        else:
            assert mine == theirs
    assert own.rows != matched.rows


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
def test_blocks_through_injections_equal_dsp_block(method):
    """inject:u_x and inject:u_y reach ud through D alone, inject:drive_x/y reach
    rate_out through O alone: those columns of the network are D and O, element by
    element, as ``dsp_block`` discretises them; inject:<input> is the input itself."""
    loop = _loop("full", "damped")
    options = DigitalOptions(method=method)
    ss = dsp_network(loop, options).statespace(injections=True)
    H = ss.frequency_response(Z)
    for name, ins, outs in (("inner", ("u_x", "u_y"), ("ud_x", "ud_y")),
                            ("outer", ("drive_x", "drive_y"), ("rate_out_x", "rate_out_y"))):
        block = dsp_block(loop, name, options)
        assert block.inputs == ins and block.outputs == outs
        H_block = block.frequency_response(Z)
        cols = [ss.inputs.index(f"inject:{n}") for n in ins]
        rows = [ss.outputs.index(n) for n in outs]
        mine = H[:, rows][:, :, cols]
        scale = np.abs(H_block).max(axis=(0, 2))[None, :, None]
        assert np.max(np.abs(mine - H_block) / scale) <= 1e-10, name
    for name in ("pos_x", "pos_y", "excite_x", "excite_y"):
        i, j = ss.inputs.index(name), ss.inputs.index(f"inject:{name}")
        assert np.array_equal(ss.B[:, i], ss.B[:, j]) and np.array_equal(ss.D[:, i], ss.D[:, j])
    # excite_x enters through err_x = pos_x - excite_x only: inject:err_x is -excite_x.
    i, j = ss.inputs.index("excite_x"), ss.inputs.index("inject:err_x")
    assert np.array_equal(ss.B[:, j], -ss.B[:, i]) and np.array_equal(ss.D[:, j], -ss.D[:, i])


def test_update_injections_enter_their_own_state():
    network = dsp_network(_loop("full"))
    ss = network.statespace(injections=True)
    n_in = len(network.inputs)
    assert ss.inputs == (network.inputs + tuple(f"inject:{n}" for n in network.inputs)
                         + tuple(f"inject:{r.target}" for r in network.rows))
    assert ss.B.shape[1] == 2 * n_in + len(network.rows)
    for i, state in enumerate(network.states):
        column = ss.inputs.index(f"inject:{state}")
        expected = np.zeros(len(network.states))
        expected[i] = 1.0
        assert np.array_equal(ss.B[:, column], expected)
        assert not np.any(ss.D[:, column])
    plain = network.statespace()
    assert np.array_equal(ss.A, plain.A) and np.array_equal(ss.B[:, :n_in], plain.B)


# --------------------------------------------------------------------------------------
# The rows as a program
# --------------------------------------------------------------------------------------

def _run_rows(network, u: np.ndarray) -> dict[str, np.ndarray]:
    """Run the rows literally, sample by sample: nodes in order, then every update from
    the same (old) states. Returns each node's sequence and each state's."""
    states = dict.fromkeys(network.states, 0.0)
    record = {name: [] for name in network.node_names + network.states}
    for k in range(u.shape[1]):
        value = dict(zip(network.inputs, u[:, k], strict=True)) | states
        for row in network.nodes:
            value[row.target] = sum(c * value[s] for s, c in
                                    zip(row.sources, row.coefficients, strict=True))
        for name in network.node_names:
            record[name].append(value[name])
        for name in network.states:
            record[name].append(states[name])
        states = {row.target: sum(c * value[s] for s, c in
                                  zip(row.sources, row.coefficients, strict=True))
                  for row in network.updates}
    return {name: np.asarray(v) for name, v in record.items()}


@pytest.mark.parametrize(("structure", "method"), [("coupled", "tustin"), ("coupled", "matched"),
                                                   ("direct", "tustin"), ("coupled", "zoh")])
def test_rows_run_as_a_program_equal_python_control(structure, method):
    loop = _loop("full", "damped")
    options = DigitalOptions(method=method)
    network = dsp_network(loop, options, structure)
    ss = network.statespace()
    rng = np.random.default_rng(7)
    steps = 400
    u = rng.uniform(-1.0, 1.0, (len(network.inputs), steps))
    program = _run_rows(network, u)
    response = control.forced_response(control.ss(ss.A, ss.B, ss.C, ss.D, T), U=u)
    for index, name in enumerate(ss.outputs):
        mine = program[name.removeprefix("state:")]
        theirs = response.outputs[index]
        scale = max(np.abs(theirs).max(), 1e-300)
        assert np.max(np.abs(mine - theirs)) <= 1e-11 * scale, name
    # ...and python-control on the model's own difference equations.
    model = _model(loop, options)
    cols = [network.inputs.index(n) for n in model.inputs]
    reference = control.forced_response(
        control.ss(model.A, model.B, model.C, model.D, T), U=u[cols])
    for index, name in enumerate(model.outputs):
        theirs = reference.outputs[index]
        assert np.max(np.abs(program[name] - theirs)) <= 1e-9 * np.abs(theirs).max(), name


# --------------------------------------------------------------------------------------
# Structure
# --------------------------------------------------------------------------------------

STRUCTURE_CASES = list(itertools.product(["inner", "full"], ["seed", "damped"],
                                         ["tustin", "zoh", "matched"], ["coupled", "direct"]))


@pytest.mark.parametrize(("configuration", "inner", "method", "structure"), STRUCTURE_CASES)
def test_no_algebraic_loop_and_one_update_per_state(configuration, inner, method, structure):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        network = dsp_network(_loop(configuration, inner), DigitalOptions(method=method),
                              structure)
    assert network.structure.value == structure and network.method.value == method
    assert network.inputs[:2] == network.adc == ("pos_x", "pos_y")
    assert network.inputs[2:] == ("excite_x", "excite_y")
    assert network.outputs[:2] == network.dac == ("dac_x", "dac_y")
    assert set(network.outputs) <= set(network.node_names)
    assert network.dac_limit == table1().electronics.dac_limit_v
    assert network.period_s == T
    available = set(network.inputs) | set(network.states)
    for row in network.nodes:
        assert set(row.sources) <= available, row.target  # inputs, states, earlier nodes
        assert row.target not in available
        available.add(row.target)
    assert tuple(r.target for r in network.updates) == network.states
    assert len(set(network.states)) == len(network.states)
    known = set(network.inputs) | set(network.states) | set(network.node_names)
    for row in network.rows:
        assert set(row.sources) <= known
        assert len(row.sources) == len(row.coefficients) == len(set(row.sources))
        assert all(c != 0.0 and math.isfinite(c) for c in row.coefficients), row
    assert network.multiply_adds == sum(len(r.sources) for r in network.rows)


@pytest.mark.parametrize("method", ["tustin", "zoh", "matched"])
@pytest.mark.parametrize("inner", ["seed", "damped"])
def test_d_integrator_is_exactly_one_in_coupled_form(inner, method):
    """D12 = b/a with a = s (Je s + C): a pole at s = 0, which every method maps to
    z = 1; in coupled form the integrator's state keeps itself with coefficient 1.0
    exactly (what every precision stores exactly)."""
    network = dsp_network(_loop("full", inner), DigitalOptions(method=method))
    integrators = []
    for row in network.updates:
        own = dict(zip(row.sources, row.coefficients, strict=True)).get(row.target)
        if own == 1.0:
            integrators.append(row.target)
    assert integrators == ["inner.ud_x.u_y.1", "inner.ud_y.u_x.1"]
    # Everything else decays: the other states' self-coefficients are below 1.
    ss = network.statespace()
    others = [i for i, s in enumerate(network.states) if s not in integrators]
    assert np.all(np.abs(np.diag(ss.A)[others]) < 1.0)
    # The closed-form statespace puts eigenvalue 1 on exactly those.
    eig = np.linalg.eigvals(ss.A)
    assert np.sum(np.abs(eig - 1.0) < 1e-12) == 2


def test_feedback_states_are_what_reaches_the_dac():
    """feedback_states against the structure of the matrices: the states from which
    the DAC rows of C are reachable through A."""
    for configuration, inner in (("full", "seed"), ("full", "damped"), ("inner", "seed"),
                                 ("plain", "seed")):
        network = dsp_network(_loop(configuration, inner))
        ss = network.statespace()
        dac = [ss.outputs.index(n) for n in network.dac]
        reach = set(np.flatnonzero(np.any(ss.C[dac] != 0.0, axis=0)))
        while True:
            more = reach | {j for i in reach for j in np.flatnonzero(ss.A[i] != 0.0)}
            if more == reach:
                break
            reach = more
        expected = tuple(s for i, s in enumerate(network.states) if i in reach)
        assert network.feedback_states() == expected
        if configuration == "full":  # O only feeds rate_out: outside the loop
            assert expected and not any(s.startswith("outer.") for s in expected)
            assert any(s.startswith("outer.") for s in network.states)


def test_with_coefficients():
    network = dsp_network(_loop("full"))
    same = network.with_coefficients([r.coefficients for r in network.rows])
    assert same == network
    doubled = network.with_coefficients([[2.0 * c for c in r.coefficients] if r.target == "u_x"
                                         else r.coefficients for r in network.rows])
    H, H2 = (n.statespace().frequency_response(Z[:5]) for n in (network, doubled))
    i, j = network.statespace().outputs.index("u_x"), network.inputs.index("pos_x")
    assert np.allclose(H2[:, i, j], 2.0 * H[:, i, j], rtol=1e-14, atol=0.0)
    with pytest.raises(ConfigurationError, match="rows given"):
        network.with_coefficients([r.coefficients for r in network.rows[:-1]])
    with pytest.raises(ConfigurationError, match="terms"):
        network.with_coefficients([r.coefficients[:-1] for r in network.rows])
    with pytest.raises(ConfigurationError, match="sources"):
        Row("x", ("a", "b"), (1.0,))
    with pytest.raises(ConfigurationError, match="coupled, direct"):
        dsp_network(_loop("full"), structure="lattice")


# --------------------------------------------------------------------------------------
# Sections
# --------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def outer_xx():
    """O_xx of Table 1 (the paper outer decoupler on the seed set), continuous."""
    loop = _loop("full")
    return block_elements(describe(loop).block("outer"))[(0, 0)]


def test_outer_element_has_the_near_cancelling_slow_pair(outer_xx):
    zeros, poles = np.sort_complex(outer_xx.zeros), np.asarray(outer_xx.poles)
    assert zeros.size == 2 and np.allclose(zeros, -29.44, atol=0.01)
    slow = poles[np.abs(poles) < 100]
    assert slow.size == 2 and np.allclose(slow.real, -29.44, atol=0.01)
    assert np.allclose(np.sort(np.abs(slow.imag)), 0.344, atol=0.001)


def test_sections_pair_the_slow_poles_with_their_double_zero(outer_xx):
    parts = sections(outer_xx, discrete=False)
    assert len(parts) == 2
    slow = [p for p in parts if np.all(np.abs(p.poles) < 100)]
    assert len(slow) == 1
    (section,) = slow
    assert section.zeros.size == 2 and np.allclose(section.zeros, -29.44, atol=0.01)
    assert np.allclose(section.poles.real, -29.44, atol=0.01)
    # Best damped first (the slow pair, damping ratio ~1), the nutation pair last.
    assert parts[0] is section
    fast = parts[1]
    assert fast.zeros.size == 0 and np.allclose(np.abs(fast.poles.imag), 2510, rtol=0.01)
    # The gain sits in the first section.
    assert parts[0].gain == outer_xx.gain and fast.gain == 1.0
    s = 2j * np.pi * np.array([0.1, 1.0, 4.7, 30.0, 399.5, 1000.0, 5000.0]) + \
        np.array([0, 0, -3.0, 0, -10.0, 0, 0])
    product = np.prod([p(s) for p in parts], axis=0)
    assert np.max(np.abs(product / outer_xx(s) - 1.0)) <= 1e-12


def test_sections_of_every_element_multiply_back(outer_xx):
    loop = _loop("full", "damped")
    s = 2j * np.pi * np.geomspace(0.1, 9000.0, 17)
    count = 0
    for name in ("controller", "inner", "outer"):
        for h in block_elements(describe(loop).block(name)).values():
            parts = sections(h, discrete=False)
            # Each section is first or second order and proper.
            for part in parts:
                assert part.poles.size in (0, 1, 2) and part.zeros.size <= part.poles.size
            assert sum(p.poles.size for p in parts) == h.poles.size
            assert sum(p.zeros.size for p in parts) == h.zeros.size
            product = np.prod([p(s) for p in parts], axis=0)
            assert np.max(np.abs(product / h(s) - 1.0)) <= 1e-12
            count += 1
    assert count >= 8


def test_tustin_element_is_the_prewarped_bilinear_map(outer_xx):
    """H_d(z) = H(s) at s = (2/T') (z - 1)/(z + 1), T' = 2 tan(w0 T/2)/w0: the closed
    form of Tustin prewarped at w0, against the coupled realisation."""
    f0 = 1401.7265302492985
    A, B, C, D = discrete_element(outer_xx, T, Method.TUSTIN, f0)
    w0 = 2 * math.pi * f0
    warped = 2 * math.tan(w0 * T / 2) / w0
    s = 2.0 / warped * (Z - 1) / (Z + 1)
    n = A.shape[0]
    H = np.array([(C @ np.linalg.solve(z * np.eye(n) - A, B) + D)[0, 0] for z in Z])
    exact = outer_xx(s)
    assert np.max(np.abs(H - exact)) <= 1e-11 * np.abs(exact).max()
    # Coupled form: each second-order block [[sigma, omega], [-omega, sigma]].
    for i in range(0, n, 2):
        block = A[i:i + 2, i:i + 2]
        assert block[0, 0] == pytest.approx(block[1, 1], rel=1e-14)
        assert block[0, 1] == pytest.approx(-block[1, 0], rel=1e-14)


def test_improper_element_is_refused():
    h = Zpk(1.0, np.array([-1.0, -2.0], complex), np.array([-3.0], complex))
    with pytest.raises(ConfigurationError, match="improper"):
        sections(h, discrete=False)
