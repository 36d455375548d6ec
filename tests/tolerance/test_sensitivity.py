"""Closed-form first-order sensitivities (mesg.tolerance.sensitivity).

* ``first_order``: its responses equal the batch evaluator's, and its derivatives with
  respect to each of the 17 variables (15 plant-vector entries, pick-off skew, mount
  misalignment) equal Richardson-extrapolated central differences of
  ``mesg.tolerance.evaluate.frf_batch``, at the nominal set and at an anisotropic,
  skewed, misaligned point, for four designs (damped D; seed D; paper formulation with
  the seed's D; damped D with the pick-off's anti-alias filter, h S for S).
* ``coupling_sensitivities``: the slopes of the four coupling ratios against (a) finite
  differences of the batch evaluator's ratios and (b) ``mesg.loop.closed_loop_frf`` of
  the true loop (built here with ``dataclasses.replace``, not with mesg.tolerance), also
  with the anti-alias filter; (c)
  the seed's claim: with the seed's D on the paper formulation the nominal design
  decouples the position path exactly and the coupling grows linearly with a Je error;
  ``predicted`` against the batch evaluator (its error is second order).
* ``dimension_weights`` for relative and absolute dimensions, against hand-computed values
  and against the sampler's own map from deviations to plant vectors.

Finite differences are roundoff-limited: steps are relative (1e-3 of the entry for the
derivatives, 1e-4 of the deviation for the ratios), central, Richardson-extrapolated
(truncation h^4), and the per-frequency tolerance has a roundoff floor of a fixed small
fraction of the response itself (eps |f| / h is 2e-13 |f| per relative unit at h = 1e-3).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mesg.digital.model import DigitalOptions
from mesg.loop import Loop, LoopOptions, closed_loop_frf
from mesg.params.model import C_X, H_SPIN, JE_X, KA_X, KN_X, KS_X, KV_X, LAM_X
from mesg.tolerance.evaluate import frf_batch, prepare
from mesg.tolerance.metrics import design_for
from mesg.tolerance.sampling import Plants, true_plants
from mesg.tolerance.sensitivity import (
    MISALIGNMENT,
    N_VARIABLES,
    PATHS,
    SKEW,
    _ratios,
    coupling_sensitivities,
    dimension_spread,
    dimension_weights,
    first_order,
)
from mesg.tolerance.spec import spec_from_mapping

# Below the lag, near the crossover, the nutation (400 Hz) and above.
FREQUENCIES = np.array([0.05, 1.0, 30.0, 400.0, 2500.0])
OPTIONS = {
    "default": LoopOptions(),
    "seed-D": LoopOptions(inner="seed"),
    "paper-seed-D": LoopOptions(formulation="paper", inner="seed"),
}
SPEC_DESIGNS = {
    "default": {},
    "seed-D": {"inner": "seed"},
    "paper-seed-D": {"inner": "seed", "model": "paper"},
}


def ratios_of(rate_out: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """The four coupling ratios, cross over direct (as sensitivity._ratios), last axis."""
    num, den = _ratios(rate_out, pos)
    return np.stack([a / b for a, b in zip(num, den, strict=True)], -1)


def rotation(a: float) -> np.ndarray:
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@pytest.fixture(scope="module")
def designs(table1, design):
    out = {name: prepare(Loop.build(table1, options, design=design), DigitalOptions(),
                         FREQUENCIES) for name, options in OPTIONS.items()}
    # the pick-off's anti-alias filter h: the ADC reads h S theta
    filtered = replace(table1, electronics=replace(table1.electronics, antialias_hz=9500.0))
    out["antialias"] = prepare(Loop.build(filtered, LoopOptions()), DigitalOptions(),
                               FREQUENCIES)
    return out


NAMES = [*OPTIONS, "antialias"]


def base_point(table1, which: str) -> tuple[np.ndarray, float, float]:
    """(vector, skew, misalignment): the nominal set, or a point where every entry is
    off by up to 3 % per axis, the pick-off skewed and the mount turned."""
    q = table1.plant_vector()  # (the anti-alias filter is not in the vector)
    if which == "nominal":
        return q, 0.0, 0.0
    rng = np.random.default_rng(2026)
    return q * (1.0 + 0.03 * rng.uniform(-1.0, 1.0, q.size)), 0.02, 0.01


def _perturbed_rows(v: np.ndarray, skew: float, mis: float, var: int, steps) -> Plants:
    rows, skews, angles = [], [], []
    for step in steps:
        w, g, a = v.copy(), skew, mis
        if var == SKEW:
            g += step
        elif var == MISALIGNMENT:
            a += step
        else:
            w[var] += step
        rows.append(w)
        skews.append(g)
        angles.append(a)
    return Plants(np.array(rows), np.array(skews), np.array(angles))


# -- first_order -----------------------------------------------------------------------

@pytest.mark.parametrize("point", ["nominal", "anisotropic"])
@pytest.mark.parametrize("name", NAMES)
def test_first_order_responses_equal_the_batch_evaluator(name, point, designs, table1):
    d = designs[name]
    v, skew, mis = base_point(table1, point)
    fo = first_order(d, v, skew, mis)
    batch = frf_batch(d, Plants(v[None], np.array([skew]), np.array([mis])))
    for mine, theirs in ((fo.rate_out, batch.rate_out[0]), (fo.pos, batch.pos[0])):
        scale = np.abs(theirs).max(axis=(-2, -1), keepdims=True)
        assert np.max(np.abs(mine - theirs) / scale) < 1e-12
    assert fo.d_rate_out.shape == fo.d_pos.shape == (N_VARIABLES, FREQUENCIES.size, 2, 2)


@pytest.mark.parametrize("point", ["nominal", "anisotropic"])
@pytest.mark.parametrize("name", NAMES)
def test_first_order_derivatives_equal_finite_differences(name, point, designs, table1):
    """Every one of the 17 variables, both responses: the closed form against a central
    difference of frf_batch at steps h and h/2 (h = 1e-3 of the entry, 1e-3 rad for the
    angles), Richardson-extrapolated. Tolerances: 1e-6 of the variable's largest
    derivative entry over all frequencies, and at each frequency 1e-5 of that
    frequency's largest entry plus a roundoff floor 1e-10 |f| / h_unit."""
    d = designs[name]
    v, skew, mis = base_point(table1, point)
    fo = first_order(d, v, skew, mis)
    for var in range(N_VARIABLES):
        unit = 1.0 if var in (SKEW, MISALIGNMENT) else abs(v[var])
        h = 1e-3 * unit
        b = frf_batch(d, _perturbed_rows(v, skew, mis, var, (h, -h, h / 2, -h / 2)))
        for label, values, derivative in (("rate_out", b.rate_out, fo.d_rate_out[var]),
                                          ("pos", b.pos, fo.d_pos[var])):
            wide = (values[0] - values[1]) / (2 * h)
            narrow = (values[2] - values[3]) / h
            richardson = (4 * narrow - wide) / 3
            error = np.abs(richardson - derivative)
            scale = np.abs(derivative).max()
            if scale == 0.0:  # the misalignment does not reach the position paths
                assert label == "pos" and var == MISALIGNMENT
                np.testing.assert_array_equal(wide, 0.0)
                continue
            assert error.max() <= 1e-6 * scale, (var, label, error.max() / scale)
            per_f = np.abs(derivative).max(axis=(-2, -1))
            floor = 1e-10 * np.abs(values[0]).max(axis=(-2, -1)) / unit
            ratio = error.max(axis=(-2, -1)) / (1e-5 * per_f + floor)
            assert np.all(ratio <= 1.0), (var, label, ratio)


def test_first_order_misalignment_is_a_rotation(designs, table1):
    """d rate_out / d a = rate_case dR/da exactly; at a = 0, dR/da = [[0, -1], [1, 0]]:
    the rate-about-y column becomes minus the rate-about-x one, and conversely."""
    d = designs["default"]
    fo = first_order(d, table1.plant_vector())
    np.testing.assert_array_equal(fo.d_rate_out[MISALIGNMENT][..., 0], fo.rate_out[..., 1])
    np.testing.assert_array_equal(fo.d_rate_out[MISALIGNMENT][..., 1], -fo.rate_out[..., 0])
    np.testing.assert_array_equal(fo.d_pos[MISALIGNMENT], 0.0)


# -- coupling_sensitivities ------------------------------------------------------------

EACH = {name: {"distribution": "normal", "sigma": 0.01, "axes": "each"}
        for name in ("Je", "C", "lambda", "Kv", "Ka", "Ks", "Kn")}
EACH.update(spin={"distribution": "normal", "sigma": 0.01},
            H={"distribution": "normal", "sigma": 0.01},
            pickoff_skew={"distribution": "normal", "sigma": 1e-3},
            misalignment={"distribution": "normal", "sigma": 1e-3})
# one draw for both axes, absolute deviations, lognormal and uniform marginals
COMMON = {"Je": {"distribution": "normal", "sigma": 0.01},
          "C": {"distribution": "normal", "sigma": 1e-12, "relative": False},
          "spin": {"distribution": "normal", "sigma": 10.0, "relative": False},
          "lambda": {"distribution": "lognormal", "sigma": 0.01},
          "Kv": {"distribution": "uniform", "low": -0.01, "high": 0.01},
          "Ka": {"distribution": "normal", "sigma": 0.01, "relative": False},
          "Ks": {"distribution": "lognormal", "sigma": 0.01},
          "Kn": {"distribution": "normal", "sigma": 1e-7, "relative": False}}
RATIO_FREQUENCIES = (0.1, 1.0, 30.0, 400.0)


def tol_spec(parameters: dict, design: dict):
    return spec_from_mapping({
        "design": design, "sampling": {"seed": 1}, "parameters": parameters,
        "requirements": [{"metric": "rate_coupling", "frequency_hz": f, "max": -40.0}
                         for f in RATIO_FREQUENCIES]}, source="sensitivity spec")


def deviation_unit(dim, nominal) -> float:
    """A natural size of one dimension's deviation: 1 for relative ones and the angles,
    the nominal value for absolute ones (rpm, N m s/rad, ...)."""
    if dim.relative or dim.parameter in ("pickoff_skew", "misalignment"):
        return 1.0
    r, e = nominal.rotor, nominal.electronics
    return {"C": r.C[0], "spin": r.spin_rpm, "Ka": e.Ka[0], "Kn": e.Kn[0]}[dim.parameter]


def true_set(nominal, dim, x: float):
    """The true parameter set of deviation ``x`` of one spec dimension, built from its
    physical meaning with dataclasses.replace (not with mesg.tolerance.sampling); the
    misalignment is not a parameter (the caller rotates the rate input)."""
    r, e = nominal.rotor, nominal.electronics
    lognormal = dim.distribution.kind == "lognormal"

    def moved(value: float) -> float:
        if not dim.relative:
            return value + x
        return value * (math.exp(x) if lognormal else 1.0 + x)

    def pair(values, axes) -> tuple[float, float]:
        return tuple(moved(v) if i in axes else v for i, v in enumerate(values))

    p = dim.parameter
    if p == "pickoff_skew":
        return replace(nominal, electronics=replace(e, pickoff_skew_rad=e.pickoff_skew_rad + x))
    if p == "Je":
        return replace(nominal, rotor=replace(r, Je=pair(r.Je, dim.axes)))
    if p == "H":
        return replace(nominal, rotor=replace(r, H=moved(r.H)))
    if p == "lambda":
        return replace(nominal, rotor=replace(r, lam=pair(r.lam, dim.axes)))
    if p == "C":
        c = pair(r.C, dim.axes)
        omega = r.spin_rad_s  # lambda = C omega moves with C
        lam = tuple(c[i] * omega if i in dim.axes else r.lam[i] for i in range(2))
        return replace(nominal, rotor=replace(r, C=c, lam=lam))
    if p == "spin":
        rpm = moved(r.spin_rpm)
        omega = rpm * 2.0 * math.pi / 60.0
        return replace(nominal, rotor=replace(r, spin_rpm=rpm, H=r.Jz * omega,
                                              lam=(r.C[0] * omega, r.C[1] * omega)))
    return replace(nominal, electronics=replace(e, **{p: pair(getattr(e, p), dim.axes)}))


def true_ratios(loop: Loop, nominal, dim, x: float) -> np.ndarray:
    """The four ratios of the true loop of deviation ``x`` by closed_loop_frf, (nf, 4)."""
    misalignment = x if dim.parameter == "misalignment" else 0.0
    params = nominal if dim.parameter == "misalignment" else true_set(nominal, dim, x)
    built = Loop.build(params, loop.options, nominal=nominal, design=loop.design)
    data = closed_loop_frf(built, np.array(RATIO_FREQUENCIES)).data
    return ratios_of(data[:, 4:6, 0:2] @ rotation(misalignment), data[:, 0:2, 2:4])


@pytest.fixture(scope="module")
def coupling(table1):
    """(spec, design, CouplingSensitivity, nominal set) per (parameter set, design); and
    the default design on a nominal set with the pick-off's anti-alias filter."""
    out = {}
    filtered = replace(table1, electronics=replace(table1.electronics, antialias_hz=9500.0))
    for pname, parameters in (("each", EACH), ("common", COMMON)):
        for dname, design in SPEC_DESIGNS.items():
            spec = tol_spec(parameters, design)
            d = design_for(spec, table1)
            out[pname, dname] = spec, d, coupling_sensitivities(spec, d, table1), table1
        spec = tol_spec(parameters, {})
        d = design_for(spec, filtered)
        assert d.antialias_hz == 9500.0
        out[pname, "antialias"] = spec, d, coupling_sensitivities(spec, d, filtered), filtered
    return out


@pytest.mark.parametrize("dname", [*SPEC_DESIGNS, "antialias"])
@pytest.mark.parametrize("pname", ["each", "common"])
def test_coupling_slopes_equal_finite_differences_of_the_batch(pname, dname, coupling):
    """(a) Per dimension: Richardson central differences (steps 1e-4 and 5e-5 of the
    deviation's unit) of the batch evaluator's four ratios equal the slopes to 1e-6 of
    the dimension's largest slope, and at each frequency to 1e-6 of that frequency's
    largest plus a roundoff floor 1e-9 |r0|."""
    spec, d, cs, nominal = coupling[pname, dname]
    assert cs.dimensions == spec.names and cs.paths == PATHS
    np.testing.assert_array_equal(cs.frequencies_hz, RATIO_FREQUENCIES)
    assert cs.slopes.shape == (len(spec.names), len(RATIO_FREQUENCIES), 4)
    plants0 = true_plants(spec, nominal, np.zeros((1, len(spec.names))))
    b0 = frf_batch(d, plants0)
    # (an exactly decoupled path's r0 is roundoff, ~1e-15: the ratios are cross over
    # direct, so atol 1e-13 is -260 dB)
    np.testing.assert_allclose(cs.nominal, ratios_of(b0.rate_out, b0.pos)[0], rtol=1e-12,
                               atol=1e-13)
    for k, dim in enumerate(spec.dimensions):
        unit = deviation_unit(dim, nominal)
        h = 1e-4 * unit
        x = np.zeros((4, len(spec.names)))
        x[:, k] = (h, -h, h / 2, -h / 2)
        b = frf_batch(d, true_plants(spec, nominal, x))
        r = ratios_of(b.rate_out, b.pos)
        richardson = (4 * (r[2] - r[3]) / h - (r[0] - r[1]) / (2 * h)) / 3
        slope = cs.slopes[k]
        error = np.abs(richardson - slope)
        assert error.max() <= 1e-6 * np.abs(slope).max(), (dim.name, error.max())
        floor = 1e-9 * np.abs(cs.nominal).max(axis=1) / unit
        bound = 1e-6 * np.abs(slope).max(axis=1) + floor
        assert np.all(error.max(axis=1) <= bound), (dim.name, error.max(axis=1) / bound)


@pytest.mark.parametrize("dname", ["default", "paper-seed-D", "antialias"])
@pytest.mark.parametrize("pname", ["each", "common"])
def test_coupling_slopes_equal_closed_loop_frf_of_the_true_loop(pname, dname, coupling):
    """(b) The true loop at perturbed points (Loop.build of the true set, the nominal's
    design, closed_loop_frf; the misalignment as a rotation of the rate input): the
    nominal ratios to 1e-12, and (r(e) - r(-e)) / 2e at e = 1e-4 of the deviation's unit
    equals the slope to 1e-3 of the dimension's largest slope. (A forward difference
    (r(e) - r0) / e at the same e is off by up to 8e-3 at the 400 Hz nutation, where the
    ratios curve most: their second-order term, not an error of the slopes.)"""
    spec, d, cs, nominal = coupling[pname, dname]
    loop = d.loop
    # the spec's misalignment dimension, or any, for the nominal ratios
    r0 = true_ratios(loop, nominal, spec.dimensions[0], 0.0)
    np.testing.assert_allclose(r0, cs.nominal, rtol=1e-12, atol=1e-13)
    for k, dim in enumerate(spec.dimensions):
        e = 1e-4 * deviation_unit(dim, nominal)
        up, down = true_ratios(loop, nominal, dim, e), true_ratios(loop, nominal, dim, -e)
        slope = (up - down) / (2 * e)
        scale = np.abs(cs.slopes[k]).max()
        assert np.abs(slope - cs.slopes[k]).max() <= 1e-3 * scale, dim.name
        forward = (up - r0) / e  # the slope's direction at least
        assert np.abs(forward - cs.slopes[k]).max() <= 2e-2 * scale, dim.name


@pytest.mark.parametrize("axis, path", [("x", "position x"), ("y", "position y")])
def test_position_coupling_grows_linearly_with_a_je_error(axis, path, coupling, table1):
    """(c) The seed's claim: with its D on the paper formulation the nominal design
    decouples the position path exactly (r0 = 0 to roundoff), and a Je error e gives a
    coupling |r(e)| = |S| |e|: |r(e)| / |e| the same within 1 % for e = +-1e-4, 1e-3,
    1e-2 (at 1, 30 and 400 Hz) and equal to the closed-form slope, all from
    closed_loop_frf of the true loop."""
    spec, d, cs, _ = coupling["each", "paper-seed-D"]
    k, p = spec.names.index(f"Je.{axis}"), PATHS.index(path)
    dim = spec.dimensions[k]
    keep = [RATIO_FREQUENCIES.index(f) for f in (1.0, 30.0, 400.0)]
    slope = np.abs(cs.slopes[k, keep, p])
    assert np.all(slope > 0)
    assert np.all(np.abs(cs.nominal[keep, p]) < 1e-3 * 1e-4 * slope)  # exact decoupling
    growth = []
    for e in (1e-4, 1e-3, 1e-2, -1e-4, -1e-2):
        r = true_ratios(d.loop, table1, dim, e)[keep, p]
        growth.append(np.abs(r) / abs(e))
    growth = np.array(growth)
    np.testing.assert_allclose(growth, np.broadcast_to(slope, growth.shape), rtol=1e-2)
    # and the other position path stays decoupled by the x-only error
    other = PATHS.index("position y" if axis == "x" else "position x")
    r = true_ratios(d.loop, table1, dim, 1e-2)[keep, other]
    assert np.all(np.abs(r) < 1e-6 * 1e-2 * slope)


def test_the_damped_design_does_not_decouple_exactly(coupling):
    """The contrast: with the damped D (the default) the nominal position coupling at the
    nutation is far from 0, so the coupling there is not |S e|."""
    spec, _, cs, _ = coupling["each", "default"]
    assert abs(cs.nominal[RATIO_FREQUENCIES.index(400.0), PATHS.index("position x")]) > 1e-2


@pytest.mark.parametrize("dname", ["default", "paper-seed-D"])
def test_predicted_ratios_have_second_order_errors(dname, coupling, table1):
    """CouplingSensitivity.predicted against the batch evaluator for random deviations of
    every dimension together, t times their spreads: the first-order model's error is
    below 5e-3 of the change it predicts at t = 1e-3 (2e-3 measured; 2 % at t = 0.01, from
    the curvature at the nutation) and shrinks as t^2 (by 3.5 to 4.5 for t halved)."""
    spec, d, cs, _ = coupling["each", dname]
    rng = np.random.default_rng(99)
    z = rng.standard_normal((4, len(spec.names))) * dimension_spread(spec)
    errors = []
    for t in (1e-3, 5e-4):
        x = t * z
        b = frf_batch(d, true_plants(spec, table1, x))
        actual = ratios_of(b.rate_out, b.pos)
        predicted = cs.predicted(x)
        assert predicted.shape == actual.shape == (4, len(RATIO_FREQUENCIES), 4)
        change = np.abs(predicted - cs.nominal[None]).max()
        error = np.abs(predicted - actual).max()
        assert error < 5e-3 * change
        errors.append(error)
    assert 3.5 < errors[0] / errors[1] < 4.5
    # one row as a 1-D vector
    np.testing.assert_array_equal(cs.predicted(z[0])[0], cs.predicted(z[:1])[0])


# -- dimension_weights -----------------------------------------------------------------

def test_dimension_weights_relative(table1):
    spec = tol_spec(EACH, {})
    w = dimension_weights(spec, table1)
    assert w.shape == (len(spec.names), N_VARIABLES)
    q = table1.plant_vector()
    expected = np.zeros_like(w)
    entries = {"Je.x": [JE_X], "Je.y": [JE_X + 1], "C.x": [C_X, LAM_X], "C.y": [C_X + 1, LAM_X + 1],
               "lambda.x": [LAM_X], "lambda.y": [LAM_X + 1], "Kv.x": [KV_X],
               "Kv.y": [KV_X + 1], "Ka.x": [KA_X], "Ka.y": [KA_X + 1], "Ks.x": [KS_X],
               "Ks.y": [KS_X + 1], "Kn.x": [KN_X], "Kn.y": [KN_X + 1],
               "spin": [H_SPIN, LAM_X, LAM_X + 1], "H": [H_SPIN]}
    for name, indices in entries.items():
        for index in indices:
            expected[spec.names.index(name), index] = q[index]
    expected[spec.names.index("pickoff_skew"), SKEW] = 1.0
    expected[spec.names.index("misalignment"), MISALIGNMENT] = 1.0
    np.testing.assert_array_equal(w, expected)


def test_dimension_weights_absolute(table1):
    """Absolute dimensions move their entry by 1 per unit, and what moves with it by its
    physical derivative: spin (rpm) moves H = Jz omega and lambda = C omega by Jz and C
    times 2 pi / 60; C moves lambda by omega."""
    spec = tol_spec(COMMON, {})
    w = dimension_weights(spec, table1)
    r = table1.rotor
    q = table1.plant_vector()
    rpm = 2.0 * math.pi / 60.0
    row = {name: w[spec.names.index(name)] for name in spec.names}
    assert row["spin"][H_SPIN] == pytest.approx(r.Jz * rpm, rel=1e-12)
    np.testing.assert_allclose(row["spin"][[LAM_X, LAM_X + 1]], np.array(r.C) * rpm,
                               rtol=1e-12)
    assert np.count_nonzero(row["spin"]) == 3
    np.testing.assert_array_equal(row["C"][[C_X, C_X + 1]], [1.0, 1.0])
    np.testing.assert_allclose(row["C"][[LAM_X, LAM_X + 1]], r.spin_rad_s, rtol=1e-12)
    assert np.count_nonzero(row["C"]) == 4
    np.testing.assert_array_equal(row["Ka"][[KA_X, KA_X + 1]], [1.0, 1.0])
    np.testing.assert_array_equal(row["Kn"][[KN_X, KN_X + 1]], [1.0, 1.0])
    # relative, common to both axes; lognormal: d(exp x)/dx = 1 at 0
    np.testing.assert_array_equal(row["Je"][[JE_X, JE_X + 1]], q[[JE_X, JE_X + 1]])
    np.testing.assert_array_equal(row["lambda"][[LAM_X, LAM_X + 1]], q[[LAM_X, LAM_X + 1]])
    np.testing.assert_array_equal(row["Ks"][[KS_X, KS_X + 1]], q[[KS_X, KS_X + 1]])
    for name in ("Je", "lambda", "Kv", "Ka", "Ks", "Kn"):
        assert np.count_nonzero(row[name]) == 2, name


@pytest.mark.parametrize("pname", ["each", "common"])
def test_dimension_weights_are_the_samplers_derivative(pname, table1):
    """The weights are d(true plant) / d(deviation) of mesg.tolerance.sampling at 0."""
    spec = tol_spec(EACH if pname == "each" else COMMON, {})
    w = dimension_weights(spec, table1)
    for k, dim in enumerate(spec.dimensions):
        h = 1e-6 * deviation_unit(dim, table1)
        x = np.zeros((2, len(spec.names)))
        x[:, k] = (h, -h)
        p = true_plants(spec, table1, x)
        derivative = np.concatenate([(p.vectors[0] - p.vectors[1]) / (2 * h),
                                     [(p.skew_rad[0] - p.skew_rad[1]) / (2 * h),
                                      (p.misalignment_rad[0] - p.misalignment_rad[1]) / (2 * h)]])
        scale = np.abs(w[k]).max()
        np.testing.assert_allclose(derivative, w[k], rtol=1e-6, atol=1e-9 * scale,
                                   err_msg=dim.name)
