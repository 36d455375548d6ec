"""The batch margins at the DAC and the steady range against mesg's own one-loop routes.

mesg.margins.break_point_margins evaluates the loop broken at the DAC from its own
state-space interconnection (continuous: the description broken at the signal; digital:
the Lur'e system broken at its converter) with its own crossing search; the batch kernel
builds the same return ratio from modal forms and searches its own grid. Both must give
the same gain (decrease, increase) and phase margins per sample.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from mesg.digital.model import DigitalOptions
from mesg.loop import Loop, LoopOptions
from mesg.loop.description import describe
from mesg.margins import break_point_margins, gain_margins
from mesg.params import params_from_mapping
from mesg.tolerance.evaluate import frf_batch, prepare, range_dps
from mesg.tolerance.margins import margins_batch
from mesg.tolerance.sampling import Plants


def true_params(nominal, v, skew=0.0):  # noqa: D103
    rotor = replace(nominal.rotor, Je=tuple(v[0:2]), C=tuple(v[2:4]), lam=tuple(v[4:6]),
                    H=float(v[6]))
    electronics = replace(nominal.electronics, Kv=tuple(v[7:9]), Ka=tuple(v[9:11]),
                          Ks=tuple(v[11:13]), Kn=tuple(v[13:15]), pickoff_skew_rad=skew)
    return replace(nominal, rotor=rotor, electronics=electronics)


def perturbed(nominal, n, seed, spread=0.02):
    rng = np.random.default_rng(seed)
    v = np.tile(nominal.plant_vector(), (n, 1))
    v[1:] *= 1.0 + spread * rng.standard_normal((n - 1, v.shape[1]))
    return v


def true_loop(loop, v, skew=0.0):
    return Loop.build(true_params(loop.nominal, v, skew), loop.options, nominal=loop.nominal,
                      design=loop.design)


def reference(loop, v, skew, domain, digital):
    """break_point_margins' headline: the axes' loops, and the whirl loops when the loop
    is isotropic; and the axes' loops alone."""
    ref = break_point_margins(true_loop(loop, v, skew), "dac", domain, digital)
    axes = (min(gain_margins(m)[0] for m in ref.axes),
            min(gain_margins(m)[1] for m in ref.axes),
            min((abs(c.margin) for m in ref.axes for c in m.gain_crossings),
                default=np.inf))
    return (ref.gain_margin_down_db, ref.gain_margin_up_db, ref.phase_margin_deg), axes


def close(a, b, tol):
    return (np.isinf(a) and np.isinf(b)) or abs(a - b) <= tol


CASES = {
    "default": ({}, LoopOptions(), DigitalOptions()),
    "seed D": ({}, LoopOptions(inner="seed"), DigitalOptions()),
    "paper, seed D": ({}, LoopOptions(formulation="paper", inner="seed"), DigitalOptions()),
    "inner loop, zoh": ({}, LoopOptions(configuration="inner"), DigitalOptions(method="zoh")),
    "anti-alias, 1.25-sample delay": (
        {"electronics": {"antialias_hz": 8000.0, "compute_delay_samples": 1.25,
                         "sample_rate_hz": 40000.0}}, LoopOptions(), DigitalOptions()),
    "no delay": ({"electronics": {"compute_delay_samples": 0.0}}, LoopOptions(),
                 DigitalOptions()),
    # An explicit lead without an integrator: L(0) is real and negative, a phase crossing
    # at 0 Hz (the negative spring's gain-decrease limit) that only the band start shows.
    "plain, explicit lead": (
        {"controller": {"num": [2.0 / (2 * np.pi * 150), 2.0],
                        "den": [1 / (2 * np.pi * 1500), 1.0]}},
        LoopOptions(configuration="plain"), DigitalOptions(prewarp_hz=500.0)),
    "stiffness, explicit lead": (
        {"controller": {"num": [2.0 / (2 * np.pi * 150), 2.0],
                        "den": [1 / (2 * np.pi * 1500), 1.0]}},
        LoopOptions(configuration="stiffness"), DigitalOptions(prewarp_hz=500.0)),
    # Two identical axes' controllers but an anisotropic rotor: K's eigenvectors are
    # ill-conditioned here (cond 1e17), its Hessenberg form is not.
    "anisotropic C, seed D": ({"rotor": {"C": [4.4e-11, 4.2e-11]}},
                              LoopOptions(inner="seed"), DigitalOptions()),
}


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("domain", ["digital", "continuous"])
def test_margins_equal_break_point_margins(case, domain):
    mapping, options, digital = CASES[case]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        nominal = params_from_mapping(mapping)
    loop = Loop.build(nominal, options)
    design = prepare(loop, digital, np.array([1.0]))
    vectors = perturbed(nominal, 4, seed=len(case))
    skew = np.array([0.0, 0.0, 0.01, -0.02])
    batch = margins_batch(design, Plants(vectors, skew, np.zeros(4)), domain)
    for i in range(4):
        (down, up, phase), axes = reference(loop, vectors[i], skew[i], domain, digital)
        if i == 0 and nominal.isotropic:  # isotropic: the loci are the whirl loops
            assert close(batch.gain_down_db[i], down, 1e-6), (i, batch.gain_down_db[i], down)
            assert close(batch.gain_up_db[i], up, 1e-6), (i, batch.gain_up_db[i], up)
            assert close(batch.phase_deg[i], phase, 1e-5), (i, batch.phase_deg[i], phase)
        else:  # anisotropic: the loci add to the axes' loops, never more margin
            for ours, theirs in zip((batch.gain_down_db[i], batch.gain_up_db[i],
                                     batch.phase_deg[i]), axes, strict=True):
                assert ours <= theirs + 1e-6, (i, ours, theirs)
    assert np.array_equal(batch.gain_db, np.minimum(batch.gain_down_db, batch.gain_up_db))


def test_the_seeds_d_has_about_one_db_at_the_dac(table1):
    """README: broken at the torquer command, the seed's loop has about 1 dB of gain margin
    in the DSP; the damped default several."""
    plants = Plants(table1.plant_vector()[None], np.zeros(1), np.zeros(1))
    seed = margins_batch(prepare(Loop.build(table1, LoopOptions(inner="seed")),
                                 DigitalOptions(), np.array([1.0])), plants)
    damped = margins_batch(prepare(Loop.build(table1), DigitalOptions(), np.array([1.0])),
                           plants)
    assert 0.5 < seed.gain_db[0] < 2.5
    assert damped.gain_db[0] > 6.0


def test_margins_are_independent_of_the_batch(table1):
    loop = Loop.build(table1)
    design = prepare(loop, DigitalOptions(), np.array([1.0]))
    vectors = perturbed(table1, 40, seed=5)
    plants = Plants(vectors, np.zeros(40), np.zeros(40))
    whole = margins_batch(design, plants)
    part = margins_batch(design, Plants(vectors[17:23], np.zeros(6), np.zeros(6)))
    assert np.array_equal(whole.phase_deg[17:23], part.phase_deg)
    assert np.array_equal(whole.gain_down_db[17:23], part.gain_down_db)


@pytest.mark.parametrize("f_hz", [0.05, 2.0, 30.0])
def test_range_from_the_dac_response(table1, f_hz):
    """The batch's DAC response against the description's general route (any signal of
    the loop), and the range it gives; at a low frequency it approaches the static
    Ka dac_limit Kv / H of mesg.params.derived."""
    from mesg.params.derived import derived

    loop = Loop.build(table1)
    f = np.array([f_hz])
    design = prepare(loop, DigitalOptions(), f)
    vectors = perturbed(table1, 3, seed=8)
    frf = frf_batch(design, Plants(vectors, np.zeros(3), np.zeros(3)))
    for i, v in enumerate(vectors):
        true = Loop.build(true_params(table1, v), loop.options, nominal=table1,
                          design=loop.design)
        ref = describe(true).frequency_response(f, ("rate_x", "rate_y"), ("dac_x", "dac_y"))
        assert np.abs(frf.dac[i] - ref).max() <= 1e-12 * np.abs(ref).max()
    ranges = range_dps(frf.dac, table1.electronics.dac_limit_v)
    if f_hz < 0.1:
        assert ranges[0, 0] == pytest.approx(min(derived(table1).range_dps), rel=2e-3)


@pytest.mark.filterwarnings("ignore::mesg.errors.MesgWarning")
@pytest.mark.parametrize("domain", ["digital", "continuous"])
def test_a_common_gain_change_by_the_margin_reaches_instability(table1, domain):
    """The gain margins of an anisotropic sample, checked without any margin code: the
    torquer gain Kv scales L on both axes at once, so the loop with Kv times the critical
    gain of the limiting loop sits on the stability boundary when a characteristic locus
    limits (and stays stable short of it either way)."""
    from mesg.guard import loop_stability

    loop = Loop.build(table1, LoopOptions(inner="seed"))
    digital = DigitalOptions()
    design = prepare(loop, digital, np.array([1.0]))
    v = table1.plant_vector().copy()
    v[[0, 2, 7]] *= (1.03, 1.05, 1.02)  # Je_x, C_x, Kv_x: anisotropic
    batch = margins_batch(design, Plants(v[None], np.zeros(1), np.zeros(1)), domain)
    _, axes = reference(loop, v, 0.0, domain, digital)
    options = digital if domain == "digital" else None

    def verdict(factor):
        w = v.copy()
        w[7:9] *= factor
        return loop_stability(true_loop(loop, w), options, domain).verdict

    for margin, sign, axis_margin in ((batch.gain_down_db[0], -1, axes[0]),
                                      (batch.gain_up_db[0], 1, axes[1])):
        if not np.isfinite(margin):
            continue
        critical = 10 ** (sign * margin / 20)
        assert verdict(critical ** 0.99) == "stable"  # short of the margin
        if margin < axis_margin - 1e-3:  # a locus limits: the common change reaches it
            assert verdict(critical ** 1.01) == "unstable"
