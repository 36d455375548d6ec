"""The intervals of an identification under measurement noise, on the virtual bench.

Closed-loop sweeps (k = 1, 15 points 5-800 Hz) of a gyro that is not Table 1, with
white pick-off noise of 1e-5 V/sqrt(Hz) at the ADC (a few per cent of the response at
the top of the band), fitted for Je, H and Kn from a start 15-20 % off:

* over 50 seeded sweeps the true values lie inside the reported 95 % intervals in 93 %
  of the 150 cases (Je 94 %, H 96 %, Kn 88 %; measured on this machine, deterministic
  for the seeds), within the 90-99 % the issue asks;
* four times the integration cycles halve the intervals (1/sqrt(N)): measured ratio
  1.79-1.95 (per parameter) from 10 to 40 cycles;
* the estimates are unbiased: their mean error is within 3 standard errors of 0.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import run_preset
from mesg.blocks.controller import design_controller
from mesg.digital.model import DigitalOptions
from mesg.ident.experiments import experiment_from_sweep
from mesg.ident.greybox import FitSettings, identify
from mesg.loop import Loop
from mesg.params import load_params

pytestmark = pytest.mark.slow

NAMES = ("Je", "H", "Kn")
NOISE = DigitalOptions(noise_v_per_rthz=1e-5)


@pytest.fixture(scope="module")
def bench():
    p = load_params()
    r = p.rotor
    true = replace(p, rotor=replace(r, Je=(9.0e-13, 9.0e-13), H=r.H * 1.3,
                                    C=(3.0e-11, 3.0e-11), lam=(r.lam[0] * 1.2, r.lam[1] * 1.2)),
                   electronics=replace(p.electronics, Kn=(4.0e-6, 4.0e-6)))
    nominal = replace(true, rotor=replace(true.rotor, Je=(9.27e-13, 9.27e-13),
                                          H=true.rotor.H * 0.98))
    design = design_controller(nominal)
    start = replace(true, rotor=replace(true.rotor, Je=(1.08e-12, 1.08e-12),
                                        H=true.rotor.H * 0.85),
                    electronics=replace(true.electronics, Kn=(3.5e-6, 3.5e-6)))
    truth = np.array([true.rotor.Je[0], true.rotor.H, true.electronics.Kn[0]])
    return Loop.build(true, nominal=nominal, design=design), start, truth


def trials(bench, seeds, cycles):
    """(inside, relative_std, log error) per seed and parameter."""
    loop, start, truth = bench
    inside, spread, errors = [], [], []
    for seed in seeds:
        _, sweep = run_preset(loop, "closed-loop",
                              SweepSettings(5, 800, points=15, integrate_cycles=cycles),
                              stiffness_comp=1.0, options=NOISE,
                              rng=np.random.default_rng(seed))
        experiment = experiment_from_sweep(sweep, "closed-loop", stiffness_comp=1.0)
        result = identify([experiment], start, nominal=loop.nominal, design=loop.design,
                          names=NAMES, settings=FitSettings(random_starts=0,
                                                            data_starts=False))
        inside.append((result.lower <= truth) & (truth <= result.upper))
        spread.append(result.relative_std)
        errors.append(np.log(result.values / truth))
    return np.array(inside), np.array(spread), np.array(errors)


def test_95_percent_intervals_cover_the_truth_in_90_to_99_percent(bench):
    inside, _, errors = trials(bench, range(50), cycles=10)
    coverage = inside.mean()
    assert 0.90 <= coverage <= 0.99, (coverage, inside.mean(axis=0))
    assert (inside.mean(axis=0) >= 0.86).all(), inside.mean(axis=0)
    standard_error = errors.std(axis=0) / np.sqrt(len(errors))
    assert (np.abs(errors.mean(axis=0)) < 3 * standard_error).all()


def test_intervals_shrink_as_one_over_root_n(bench):
    _, short, _ = trials(bench, range(100, 108), cycles=10)
    _, long, _ = trials(bench, range(100, 108), cycles=40)
    ratio = short.mean(axis=0) / long.mean(axis=0)
    assert ratio == pytest.approx(np.full(3, 2.0), rel=0.15), ratio
