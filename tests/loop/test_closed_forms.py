"""The loop's exact FRF against the seed's closed forms (Eq. 4, 8, 10, 12) and the
complex (isotropic) form — each evaluated here from its own formula, not from mesg's
kernel."""

import numpy as np
import pytest
from support.table1 import table1_loop

import mesg
from mesg.response import db

F_HZ = np.geomspace(0.05, 9e3, 61)
S = 2j * np.pi * F_HZ


def _loop(configuration, formulation, **options):
    """The seed's loop: these are the seed's closed forms, which its D makes exact."""
    return table1_loop(configuration, formulation, **options)


def _table1():
    p = mesg.load_params()
    r, e = p.rotor, p.electronics
    return dict(Je=r.Je[0], C=r.C[0], H=r.H, lam=r.lam[0], Kv=e.Kv[0], Ka=e.Ka[0],
                Ks=e.Ks[0], Kn=e.Kn[0])


def _gc(loop, s):
    c = loop.design.controller
    return np.polyval(c.num, s) / np.polyval(c.den, s)


def _mat(p11, p12, p21, p22):
    return np.stack([np.stack([p11, p12], -1), np.stack([p21, p22], -1)], -2)


def _rel(a, b):
    return np.max(np.abs(a - b) / np.abs(b))


def test_eq10_full_loop_paper_formulation_is_purely_cross_axis():
    loop = _loop("full", "paper")
    t = _table1()
    a, b = t["Je"] * S**2 + t["C"] * S, t["H"] * S + t["lam"]
    gc = _gc(loop, S)
    # Seed Eq. 10 with the amplifier gain Ka that its Eq. 8 carries (Vd is after Ka).
    x = -t["Ka"] * t["Ks"] * gc * b / (a + t["Ks"] * t["Ka"] * gc * t["Kv"]) / S
    frf = mesg.closed_loop_frf(loop, F_HZ)
    assert _rel(frf.path("rate_y", "rate_out_x"), x) < 1e-12
    assert _rel(frf.path("rate_x", "rate_out_y"), -x) < 1e-12
    for rate in ("rate_x", "rate_y"):
        direct = frf.path(rate, "rate_out_" + rate[-1])
        assert np.all(db(direct / x) < -250)


def test_eq8_inner_loop_paper_formulation():
    loop = _loop("inner", "paper")
    t = _table1()
    a, b = t["Je"] * S**2 + t["C"] * S, t["H"] * S + t["lam"]
    gc = _gc(loop, S)[:, None, None]
    one, zero = np.ones_like(a), np.zeros_like(a)
    M = _mat(a, b, -b, a)
    G = np.linalg.inv(M)
    D = _mat(one, b / a, -b / a, one)
    eye = np.eye(2)
    c = t["Ks"] * gc * t["Ka"]
    expected = c * D @ np.linalg.inv(eye + c * t["Kv"] * D @ G) * (-1.0 / S)[:, None, None]
    frf = mesg.closed_loop_frf(loop, F_HZ)
    got = frf.select(["rate_x", "rate_y"], ["drive_x", "drive_y"]).data
    assert np.max(np.abs(got - expected) / np.abs(expected).max(axis=(1, 2),
                                                                 keepdims=True)) < 1e-12
    del zero


def test_eq4_stiffness_loop_paper_formulation():
    loop = _loop("stiffness", "paper")
    t = _table1()
    a, b = t["Je"] * S**2 + t["C"] * S, t["H"] * S + t["lam"]
    gc = _gc(loop, S)[:, None, None]
    G = np.linalg.inv(_mat(a, b, -b, a))
    c = t["Ks"] * gc
    # Eq. 4 gives V before the amplifier: V = Ks Gc (I + Ks Gc Ka Kv G)^-1 (-1/s) Omega.
    v = c * np.linalg.inv(np.eye(2) + c * t["Ka"] * t["Kv"] * G) * (-1.0 / S)[:, None, None]
    got = mesg.closed_loop_frf(loop, F_HZ).select(["rate_x", "rate_y"],
                                                  ["drive_x", "drive_y"]).data
    assert np.max(np.abs(got - t["Ka"] * v) / np.abs(t["Ka"] * v).max(axis=(1, 2),
                                                                       keepdims=True)) < 1e-12


def test_eq6_coupling_ratio():
    # Eq. 6 for a rate about x with stiffness compensation (paper formulation):
    # V_x/V_y = (1 + c G11)/(c G12), c = Ks Ka Kv Gc, G of Eq. 5 (G12 = -(H s + lam)/Delta);
    # the seed's "~ (Je s^2 + C s)/(H s + lambda)" holds in magnitude only roughly
    # (lambda^2 is not small against c C s below ~10 Hz): within a factor 2 here.
    loop = _loop("stiffness", "paper")
    t = _table1()
    f = np.array([1.0, 3.0, 10.0, 30.0])
    s = 2j * np.pi * f
    a, b = t["Je"] * s**2 + t["C"] * s, t["H"] * s + t["lam"]
    delta = a**2 + b**2
    c = t["Ks"] * t["Ka"] * t["Kv"] * _gc(loop, s)
    frf = mesg.closed_loop_frf(loop, f)
    ratio = frf.path("rate_x", "drive_x") / frf.path("rate_x", "drive_y")
    assert _rel(ratio, (1 + c * a / delta) / (c * -b / delta)) < 1e-12
    assert np.all(np.abs(np.log(np.abs(ratio) / np.abs(a / b))) < np.log(2.0))


@pytest.mark.parametrize("formulation", ["paper", "rigid-body"])
def test_eq12_inner_loop_positions_decouple(formulation):
    loop = _loop("inner", formulation)
    t = _table1()
    a = t["Je"] * S**2 + t["C"] * S
    g = t["Kv"] * t["Ka"] * t["Ks"] * _gc(loop, S) / a
    frf = mesg.closed_loop_frf(loop, F_HZ)
    direct = frf.path("excite_x", "pos_x")
    assert _rel(direct, g / (1 + g)) < 1e-12
    assert np.all(db(frf.path("excite_x", "pos_y") / direct) < -250)
    assert np.all(db(frf.path("excite_y", "pos_x") / direct) < -250)


def _complex_form(loop, s, sign):
    """Transfers of the isotropic loop for the axis mode x + sign*i*y (i = sign*1j)."""
    t = _table1()
    i = sign * 1j
    a, b = t["Je"] * s**2 + t["C"] * s, t["H"] * s + t["lam"]
    m = a - i * b
    n = -(t["Je"] * s - i * t["H"]) if loop.options.formulation == "rigid-body" else -m / s
    gc = _gc(loop, s)
    opts = loop.options
    d = m / a if opts.configuration.has_inner else 1.0
    p = t["Kv"] * t["Ka"]
    kc = opts.k * t["Kn"] / (t["Ks"] * t["Kv"] * t["Ka"])
    den = m + p * d * gc * t["Ks"] + p * kc * t["Ks"] - t["Kn"]
    theta_rate, theta_exc = n / den, p * d * gc / den
    drive_rate = t["Ka"] * d * gc * t["Ks"] * theta_rate
    # Ks theta_exc - 1, written without cancellation: -(m + P kc Ks - Kn)/den.
    drive_exc = -t["Ka"] * d * gc * (m + p * kc * t["Ks"] - t["Kn"]) / den
    if opts.configuration.has_outer:
        if opts.outer == "paper":
            o = -i * b / m
        else:
            c = opts.outer_damping * t["H"] / np.sqrt(1 - opts.outer_damping**2)
            o = -i * t["H"] / (t["Je"] * s + c - i * t["H"])
    else:
        o = 1.0
    return {("rate", "pos"): t["Ks"] * theta_rate, ("excite", "pos"): t["Ks"] * theta_exc,
            ("rate", "drive"): drive_rate, ("excite", "drive"): drive_exc,
            ("rate", "rate_out"): o * drive_rate, ("excite", "rate_out"): o * drive_exc}


@pytest.mark.parametrize(("configuration", "formulation", "outer"), [
    *[(c, f, "paper") for c in ("plain", "stiffness", "inner", "full")
      for f in ("paper", "rigid-body")],
    ("full", "paper", "rigid-body"), ("full", "rigid-body", "rigid-body")])
def test_complex_form_equals_real_2x2_form(configuration, formulation, outer):
    loop = _loop(configuration, formulation, outer=outer, outer_damping=0.02)
    plus, minus = _complex_form(loop, S, +1), _complex_form(loop, S, -1)
    frf = mesg.closed_loop_frf(loop, F_HZ)
    for (source, sink), h_plus in plus.items():
        h_minus = minus[(source, sink)]
        p, q = (h_plus + h_minus) / 2, (h_plus - h_minus) / 2j
        block = frf.select([f"{source}_x", f"{source}_y"], [f"{sink}_x", f"{sink}_y"]).data
        expected = _mat(p, -q, q, p)
        scale = np.abs(expected).max(axis=(1, 2), keepdims=True)
        assert np.max(np.abs(block - expected) / scale) < 1e-12, (source, sink)
