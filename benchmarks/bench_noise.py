"""Benchmark: a long noise record of the digital loop with every source, and its analysis.

Usage::

    python benchmarks/bench_noise.py [--duration S] [--json FILE]

(a) ``mesg.noise.run.noise_run`` of Table 1's default loop (full, rigid body, Tustin DSP)
    with the default noise model — every source at once, the 24-bit ADC and 20-bit DAC
    quantising — for ``--duration`` seconds (default 3600: 7.2e7 samples at 20 kHz):
    wall time, samples per second, simulated seconds per wall second, and the process's
    peak resident memory (``resource.getrusage``) before and after, which shows that the
    record is kept in bounded memory (streaming Welch, block averages).
(b) The same loop and noise, 2**17 samples, through the two routes python-control and
    scipy offer: ``scipy.signal.dlsim`` of the linear loop (``noise_system(...).linear()``,
    the inputs filled by the same generators) against mesg's engine on the same inputs
    — their outputs must agree to 1e-9 of the output's scale with the quantisers off
    (exit 1 otherwise); the ratio is the per-sample time.
(c) The analysis of the record: the overlapping Allan deviation of the block averages
    and the IEEE 952 fit with its bootstrap (``mesg.noise.analysis.analyse_noise``'s
    steps), wall time.

No speed target is asserted.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from dataclasses import replace

for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import numpy as np  # noqa: E402
from _common import environment, write_json  # noqa: E402

import mesg  # noqa: E402
from mesg.digital.engine import pack, run  # noqa: E402
from mesg.loop import Loop  # noqa: E402
from mesg.noise.run import _feeds, noise_run, run_options  # noqa: E402
from mesg.noise.sources import load_noise  # noqa: E402


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3600.0)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    loop = Loop.build(mesg.load_params())
    spec = load_noise()
    noise_run(loop, spec.noise, 2.0, np.random.default_rng(0))   # compile and cache
    before = peak_mb()
    t0 = time.perf_counter()
    record = noise_run(loop, spec.noise, args.duration, np.random.default_rng(1))
    wall = time.perf_counter() - t0
    after = peak_mb()
    samples = int(round((args.duration + 2.0) * loop.plant.electronics.sample_rate_hz))
    print(f"(a) {args.duration:g} s record ({samples:.3g} samples, every source): "
          f"{wall:.1f} s wall, {samples / wall / 1e6:.2f} M samples/s, "
          f"{args.duration / wall:.1f}x real time; peak RSS {before:.0f} MB before, "
          f"{after:.0f} MB after; {record.averages.shape[0]} block averages kept, "
          f"{record.saturated_samples} saturated samples")

    # (b) scipy.signal.dlsim on the same linear loop and inputs
    from scipy.signal import dlsim

    from mesg.noise.inputs import noise_system

    quiet = replace(spec.noise, adc_bits=0, dac_bits=0)
    system = noise_system(loop, run_options(quiet, None))
    n = 1 << 17
    w = np.zeros((n, len(system.inputs)))
    for feed in _feeds(loop, quiet, system, 1e-3, np.random.default_rng(2)):
        feed.fill(w, n)
    packed = pack([system])
    t0 = time.perf_counter()
    y_mesg, _, _ = run(packed, w[None])
    t_mesg = time.perf_counter() - t0
    linear = system.linear()
    t0 = time.perf_counter()
    _, y_scipy, _ = dlsim((linear.A, linear.B, linear.C, linear.D, linear.period_s), w)
    t_scipy = time.perf_counter() - t0
    scale = np.max(np.abs(y_scipy), axis=0)
    error = float(np.max(np.abs(y_mesg[0] - y_scipy) / np.where(scale > 0, scale, 1.0)))
    print(f"(b) {n} samples: mesg engine {t_mesg * 1e9 / n:.0f} ns/sample, scipy dlsim "
          f"{t_scipy * 1e9 / n:.0f} ns/sample: {t_scipy / t_mesg:.1f}x; largest difference "
          f"{error:.2e} of the output's scale")

    # (c) the analysis of the record, its fit from where the command line's starts
    from mesg.noise.allan import allan_deviation, fit_ieee952
    from mesg.noise.analysis import analyse_noise
    from mesg.noise.propagate import RAD_S_TO_DPH, propagate

    fit_from = analyse_noise(loop, spec, duration_s=None, rng=np.random.default_rng(0),
                             frequency_hz=np.array([1.0])).fit_from_tau_s
    t0 = time.perf_counter()
    sf = propagate(loop, spec.noise, np.array([1.0])).scale_factor
    rates = record.averages * (RAD_S_TO_DPH / sf)
    adev = allan_deviation(rates[:, 0], record.average_rate_hz)
    t_adev = time.perf_counter() - t0
    coarse = 2 ** int(np.floor(np.log2(fit_from * record.average_rate_hz)))
    slow = rates[:rates.shape[0] // coarse * coarse, 0].reshape(-1, coarse).mean(axis=1)
    t0 = time.perf_counter()
    fit = fit_ieee952(allan_deviation(slow, record.average_rate_hz / coarse,
                                      tau_s=adev.tau_s[adev.tau_s >= fit_from]),
                      rng=np.random.default_rng(3), n_bootstrap=40)
    t_fit = time.perf_counter() - t0
    values = {t: fit.value(t) for t in ("N", "B", "K")}
    print(f"(c) Allan deviation of {rates.shape[0]} averages at {adev.tau_s.size} taus "
          f"({adev.tau_s[0]:.3g}-{adev.tau_s[-1]:.4g} s): {t_adev:.1f} s; IEEE 952 fit "
          f"with 40 bootstrap series: {t_fit:.1f} s; N {values['N'][0]:.4g}, "
          f"B {values['B'][0]:.4g}, K {values['K'][0]:.4g} deg/h units; peak RSS "
          f"{peak_mb():.0f} MB")
    if args.json:
        write_json(args.json, {"environment": environment(), "duration_s": args.duration,
                               "record_wall_s": wall, "peak_rss_mb": [before, after],
                               "mesg_ns_per_sample": t_mesg * 1e9 / n,
                               "dlsim_ns_per_sample": t_scipy * 1e9 / n,
                               "max_difference": error, "adev_s": t_adev, "fit_s": t_fit})
    return 0 if error < 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
