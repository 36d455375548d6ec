"""Benchmark: a tolerance run (mesg.tolerance) in process, its parts, a per-sample Python
loop over the same samples, and the scaling from 1 to 2 dask workers.

Usage::

    python benchmarks/bench_tolerance.py [--samples N] [--quick] [--baseline K]
                                         [--cluster-samples M] [--no-cluster] [--json FILE]

The spec: Table 1's default design (full loop, rigid body, Tustin DSP), 10 random
dimensions (Je per axis, C, spin, Kv per axis, Ka, Ks, Kn, the pick-off skew) and
frequency requirements only (rate_coupling, position_coupling, position_attenuation and
scale_factor at 1 and 10 Hz), the default block of 1024 samples.

(a) ``run_tolerance`` of N samples in this process (the run folder in a temporary folder
    under /tmp), end to end: sampling, the FRF metrics, the continuous stability check
    every sample needs (a sample whose loop is unstable fails every frequency
    requirement), verdicts, Parquet. Then the same N samples in their parts, block by
    block: sampling (``deviations`` + ``true_plants``), the frequency part alone
    (``mesg.tolerance.evaluate.frf_batch`` and the metric columns, no stability) and
    the continuous stability (``stability_batch``). Against a plain Python loop over the
    first K of those samples: per sample its true set (``sample_params``), its ``Loop``
    (the nominal design kept), ``mesg.loop.closed_loop_frf`` of the loop and of the loop
    without D, the same metrics in numpy, and ``mesg.guard.loop_stability`` (continuous).
    Ratio = loop time per sample / batch time per sample.
(b) The digital stability check per sample, batched (``stability_batch(...,
    ("digital",))`` on the N samples) against ``loop_stability(loop, digital options,
    "digital")`` in the loop (K samples), and a run with a ``stable digital``
    requirement added.
(c) The run with the digital requirement, M samples, on a dask ``LocalCluster`` of 1 and
    of 2 worker processes (``DaskExecutor(workers=n)``; after a warm-up run that loads
    mesg and its compiled kernels in the workers; the cluster's start is not timed).

The loop's numbers must agree with the batch's (metrics within 1e-9 dB or %, the same
stability verdicts): exit status 1 otherwise. No speed target is asserted.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

# One BLAS thread, as the mesg command line has (mesg/__init__.py), set before numpy loads:
# the batched eigenvalues of small matrices only slow down with more.
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402
from _common import environment, prime_memory, write_json  # noqa: E402

import mesg  # noqa: E402
from mesg.digital.model import DigitalOptions  # noqa: E402
from mesg.guard import loop_stability  # noqa: E402
from mesg.loop import Loop, closed_loop_frf  # noqa: E402
from mesg.tolerance.evaluate import (  # noqa: E402
    frf_batch,
    position_attenuation_db,
    position_coupling_db,
    range_dps,
    rate_coupling_db,
    sensing_gain,
    stability_batch,
)
from mesg.tolerance.metrics import _nominal_scale_factor, design_for  # noqa: E402
from mesg.tolerance.run import read_columns, run_tolerance  # noqa: E402
from mesg.tolerance.sampling import deviations, sample_params, true_plants  # noqa: E402
from mesg.tolerance.spec import frequency_label, spec_from_mapping  # noqa: E402

FREQUENCIES_HZ = (1.0, 10.0)
#: rate_coupling max, position_coupling max (dB), position_attenuation min (dB),
#: scale_factor within (%) at each frequency: most samples pass, some fail.
LIMITS = {1.0: (-50.0, -60.0, 20.0, 3.0), 10.0: (-38.0, -55.0, 15.0, 3.0)}
AGREE_TOL = 1e-9  # dB or %, the loop's metrics against the batch's
PARAMETERS = {
    "Je": {"distribution": "normal", "sigma": 0.02, "axes": "each"},
    "C": {"distribution": "uniform", "low": -0.05, "high": 0.05},
    "spin": {"distribution": "normal", "sigma": 0.005},
    "Kv": {"distribution": "normal", "sigma": 0.01, "axes": "each"},
    "Ka": {"distribution": "normal", "sigma": 0.01},
    "Ks": {"distribution": "truncnormal", "sigma": 0.01, "low": -0.03, "high": 0.03},
    "Kn": {"distribution": "normal", "sigma": 0.05},
    "pickoff_skew": {"distribution": "uniform", "low": -1e-3, "high": 1e-3},
}
STATES = ("stable", "marginal", "unstable")


def make_spec(digital: bool):
    requirements = []
    for f in FREQUENCIES_HZ:
        requirements += [
            {"metric": "rate_coupling", "frequency_hz": f, "max": LIMITS[f][0]},
            {"metric": "position_coupling", "frequency_hz": f, "max": LIMITS[f][1]},
            {"metric": "position_attenuation", "frequency_hz": f, "min": LIMITS[f][2]},
            {"metric": "scale_factor", "frequency_hz": f, "within": LIMITS[f][3]},
        ]
    if digital:
        requirements.append({"metric": "stable", "domain": "digital"})
    return spec_from_mapping({"sampling": {"seed": 20261216}, "parameters": PARAMETERS,
                              "requirements": requirements},
                             source="bench_tolerance (digital)" if digital
                             else "bench_tolerance")


def timed(fn):
    t0 = time.perf_counter()
    result = fn()
    return time.perf_counter() - t0, result


def block_sizes(samples: int, block: int) -> list[tuple[int, int]]:
    return [(b, min(block, samples - b * block)) for b in range(-(-samples // block))]


def frequency_columns(spec, design, nominal, plants) -> dict[str, np.ndarray]:
    """The frequency metric columns of ``metric_columns`` (couplings, attenuation, scale
    factors, range), without its stability."""
    frf = frf_batch(design, plants)
    reference = _nominal_scale_factor(design, nominal)
    rate = rate_coupling_db(frf.rate_out)
    pos = position_coupling_db(frf.pos)
    attenuation = position_attenuation_db(frf.pos_plain, frf.pos)
    sf_pct = 100.0 * (sensing_gain(frf.rate_out) / reference - 1.0)
    farther = np.take_along_axis(sf_pct, np.argmax(np.abs(sf_pct), -1)[..., None], -1)[..., 0]
    ranges = range_dps(frf.dac, design.loop.plant.electronics.dac_limit_v)
    columns = {}
    for j, f in enumerate(design.frequencies_hz):
        at = f"@{frequency_label(f)}"
        columns[f"rate_coupling_db{at}"] = rate[:, j]
        columns[f"position_coupling_db{at}"] = pos[:, j]
        columns[f"position_attenuation_db{at}"] = attenuation[:, j]
        columns[f"scale_factor_x_pct{at}"] = sf_pct[:, j, 0]
        columns[f"scale_factor_y_pct{at}"] = sf_pct[:, j, 1]
        columns[f"scale_factor_pct{at}"] = farther[:, j]
        columns[f"range_dps{at}"] = ranges[:, j]
    return columns


# -- the per-sample loop ---------------------------------------------------------------------

def _db(x):
    return 20.0 * np.log10(x)


def loop_metrics(loop: Loop, plain: Loop, f: np.ndarray, reference: np.ndarray) -> dict:
    """The metrics of one sample from closed_loop_frf of its loop and of the loop without
    D, in plain numpy (worse axis, as the batch's columns)."""
    frf = closed_loop_frf(loop, f).data  # (nf, 6 outputs, 4 inputs)
    without = closed_loop_frf(plain, f).data
    ro = np.abs(frf[:, 4:6, 0:2])  # rate_out_[x, y] from rate_[x, y]
    pos = np.abs(frf[:, 0:2, 2:4])  # pos_[x, y] from excite_[x, y]
    pos0 = np.abs(without[:, 0:2, 2:4])
    out = {}
    for j, fj in enumerate(f):
        at = f"@{frequency_label(fj)}"
        out[f"rate_coupling_db{at}"] = _db(max(ro[j, 0, 0] / ro[j, 1, 0],
                                               ro[j, 1, 1] / ro[j, 0, 1]))
        out[f"position_coupling_db{at}"] = _db(max(pos[j, 1, 0] / pos[j, 0, 0],
                                                   pos[j, 0, 1] / pos[j, 1, 1]))
        out[f"position_attenuation_db{at}"] = _db(min(pos0[j, 1, 0] / pos[j, 1, 0],
                                                      pos0[j, 0, 1] / pos[j, 0, 1]))
        sf = 100.0 * (np.array([ro[j, 1, 0], ro[j, 0, 1]]) / reference[j] - 1.0)
        out[f"scale_factor_pct{at}"] = sf[np.argmax(np.abs(sf))]
    return out


def per_sample_loop(spec, nominal, design, x: np.ndarray, digital: DigitalOptions | None):
    """(frequency seconds, continuous stability seconds, digital seconds, metrics,
    continuous verdicts, digital verdicts) of the Python loop over the rows of ``x``."""
    f = np.asarray(FREQUENCIES_HZ)
    reference = _nominal_scale_factor(design, nominal)
    options, controller = design.loop.options, design.loop.design
    without_d = "stiffness" if options.configuration.value == "full" else "plain"
    t_freq = t_cont = t_dig = 0.0
    metrics, continuous, digital_states = [], [], []
    for row in x:
        t0 = time.perf_counter()
        true = sample_params(spec, nominal, row, "sample")
        loop = Loop.build(true, options, nominal=nominal, design=controller)
        plain = loop.with_options(configuration=without_d)
        metrics.append(loop_metrics(loop, plain, f, reference))
        t1 = time.perf_counter()
        continuous.append(loop_stability(loop).verdict)
        t2 = time.perf_counter()
        if digital is not None:
            digital_states.append(loop_stability(loop, digital, "digital").verdict)
        t3 = time.perf_counter()
        t_freq += t1 - t0
        t_cont += t2 - t1
        t_dig += t3 - t2
    return t_freq, t_cont, t_dig, metrics, continuous, digital_states


# -- (c) the cluster -------------------------------------------------------------------------

def cluster_run(spec, nominal, samples: int, workers: int, base: Path) -> dict:
    from mesg.tolerance.executors import DaskExecutor

    t_start, executor = timed(lambda: DaskExecutor(workers=workers))
    try:
        threads = sorted(set(executor.client.run(numba.get_num_threads).values()))
        warm = max(2 * workers, 2) * spec.block  # every worker loads mesg and its kernels
        run_tolerance(spec, nominal, warm, base / f"warm-{workers}", executor=executor,
                      chunk_blocks=1)
        seconds, result = timed(lambda: run_tolerance(
            spec, nominal, samples, base / f"cluster-{workers}", executor=executor))
    finally:
        executor.close()
    return {"workers": workers, "samples": samples, "seconds": seconds,
            "samples_per_s": samples / seconds, "chunks": result.chunks,
            "cluster_start_s": t_start, "worker_numba_threads": threads}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=None,
                        help="samples of the in-process run (default 100000)")
    parser.add_argument("--quick", action="store_true",
                        help="a smaller run: 10000 samples, 100 in the loop, 8192 on the "
                             "cluster (unless given)")
    parser.add_argument("--baseline", type=int, default=None,
                        help="samples of the per-sample Python loop (default 300)")
    parser.add_argument("--cluster-samples", type=int, default=None,
                        help="samples of the cluster runs (default 20000)")
    parser.add_argument("--no-cluster", action="store_true", help="skip (c)")
    parser.add_argument("--prime-mb", type=int, default=256,
                        help="memory to touch once before timing, MB (default 256; 0 = off)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    samples = args.samples if args.samples is not None else (10_000 if args.quick
                                                              else 100_000)
    baseline = args.baseline if args.baseline is not None else (100 if args.quick else 300)
    cluster_samples = (args.cluster_samples if args.cluster_samples is not None
                       else (8192 if args.quick else 20_000))
    if samples < 1 or not 1 <= baseline <= samples or cluster_samples < 1:
        parser.error("--samples and --cluster-samples must be >= 1, --baseline from 1 to "
                     "--samples")
    warnings.simplefilter("ignore", mesg.errors.MesgWarning)
    prime_s = prime_memory(args.prime_mb)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    nominal = mesg.load_params()
    spec, spec_digital = make_spec(False), make_spec(True)
    design = design_for(spec, nominal)
    digital_design = design_for(spec_digital, nominal)
    failures: list[str] = []

    with tempfile.TemporaryDirectory(prefix="mesg-bench-tolerance-", dir="/tmp") as tmp:
        base = Path(tmp)
        # warm-up: the compiled kernels (cached on disk), the cached design, pyarrow
        run_tolerance(spec, nominal, 2 * spec.block, base / "warm", chunk_blocks=1)
        run_tolerance(spec_digital, nominal, spec.block, base / "warm-digital")

        # (a) the run, end to end
        t_run, result = timed(lambda: run_tolerance(spec, nominal, samples, base / "run"))
        columns = read_columns(base / "run")
        bytes_on_disk = sum(p.stat().st_size for p in (base / "run").rglob("*.parquet"))

        # (a) its parts, block by block on the same samples
        blocks = block_sizes(samples, spec.block)
        t_sampling, plants = timed(lambda: [
            true_plants(spec, nominal, deviations(spec, b)[:rows]) for b, rows in blocks])
        t_freq, freq = timed(lambda: [frequency_columns(spec, design, nominal, p)
                                      for p in plants])
        t_cont, cont = timed(lambda: [stability_batch(design, p, ("continuous",))
                                      for p in plants])
        # (b) the digital check, batched
        t_dig, dig = timed(lambda: [stability_batch(digital_design, p, ("digital",))
                                    for p in plants])
        t_run_digital, _ = timed(lambda: run_tolerance(spec_digital, nominal, samples,
                                                       base / "run-digital"))
        digital_states = np.concatenate([s.digital for s in dig])
        parts = {k: np.concatenate([c[k] for c in freq]) for k in freq[0]}
        for name, values in parts.items():
            if name not in columns:
                failures.append(f"FAIL: the run has no column {name}")
            elif not np.array_equal(values, columns[name], equal_nan=True):
                failures.append(f"FAIL: the parts' {name} differs from the run's")
        if not np.array_equal(np.concatenate([s.continuous for s in cont]),
                              columns["stability_continuous"]):
            failures.append("FAIL: the parts' continuous stability differs from the run's")

        # (a, b) the per-sample Python loop on the first K samples
        x = np.column_stack([columns[f"x:{name}"][:baseline] for name in spec.names])
        lt_freq, lt_cont, lt_dig, metrics, loop_cont, loop_dig = per_sample_loop(
            spec, nominal, design, x, digital_design.digital)
        worst = {}
        for name in metrics[0]:
            ours = np.array([m[name] for m in metrics])
            worst[name] = float(np.max(np.abs(ours - columns[name][:baseline])))
        worst_name = max(worst, key=worst.get)
        batch_cont = [STATES[s] for s in columns["stability_continuous"][:baseline]]
        batch_dig = [STATES[s] for s in digital_states[:baseline]]
        cont_agree = sum(a == b for a, b in zip(loop_cont, batch_cont, strict=True))
        dig_agree = sum(a == b for a, b in zip(loop_dig, batch_dig, strict=True))
        if not worst[worst_name] <= AGREE_TOL:
            failures.append(f"FAIL agreement: {worst_name} differs by {worst[worst_name]:.2e} "
                            f"between the loop and the batch (limit {AGREE_TOL:g})")
        if cont_agree != baseline or dig_agree != baseline:
            failures.append(f"FAIL agreement: stability verdicts differ (continuous "
                            f"{baseline - cont_agree}, digital {baseline - dig_agree} of "
                            f"{baseline} samples)")

        # (c) the cluster
        cluster = []
        if not args.no_cluster:
            t_inproc_c, _ = timed(lambda: run_tolerance(spec_digital, nominal, cluster_samples,
                                                        base / "cluster-in-process"))
            cluster = [cluster_run(spec_digital, nominal, cluster_samples, n, base)
                       for n in (1, 2)]

    per = {  # seconds per sample
        "run": t_run / samples, "sampling": t_sampling / samples,
        "frequency": t_freq / samples, "continuous": t_cont / samples,
        "digital": t_dig / samples, "run_digital": t_run_digital / samples,
        "loop_frequency": lt_freq / baseline, "loop_continuous": lt_cont / baseline,
        "loop_digital": lt_dig / baseline,
    }
    ratios = {
        "frequency": per["loop_frequency"] / (per["sampling"] + per["frequency"]),
        "continuous": per["loop_continuous"] / per["continuous"],
        "frequency_and_continuous": (per["loop_frequency"] + per["loop_continuous"])
        / per["run"],
        "digital": per["loop_digital"] / per["digital"],
    }

    print(f"tolerance run, Table 1 default design (full loop, rigid body, tustin), "
          f"{len(spec.names)} dimensions, frequency requirements at "
          f"{', '.join(f'{f:g}' for f in FREQUENCIES_HZ)} Hz, block {spec.block}; "
          f"{os.cpu_count()} CPUs, {numba.get_num_threads()} numba threads, load "
          f"{load:.2f}; primed {args.prime_mb} MB in {prime_s:.2f} s")
    header = f"{'':<52} {'samples':>8} {'us/sample':>10} {'samples/s':>11} {'x loop':>7}"
    print(header)
    print("-" * len(header))

    def row(label, n, seconds_per, ratio=None):
        tail = f" {ratio:>6.0f}x" if ratio is not None else ""
        print(f"{label:<52} {n:>8} {1e6 * seconds_per:>10.2f} {1 / seconds_per:>11,.0f}{tail}")

    row("(a) run_tolerance, in process, end to end", samples, per["run"],
        ratios["frequency_and_continuous"])
    row("    sampling (deviations + true_plants)", samples, per["sampling"])
    row("    frequency part (frf_batch + metric columns)", samples, per["frequency"])
    row("    continuous stability (stability_batch)", samples, per["continuous"],
        ratios["continuous"])
    row("    sampling + frequency part", samples, per["sampling"] + per["frequency"],
        ratios["frequency"])
    row("    loop: sample_params, Loop, 2 x closed_loop_frf", baseline,
        per["loop_frequency"])
    row("    loop: loop_stability (continuous)", baseline, per["loop_continuous"])
    row("    loop: both", baseline, per["loop_frequency"] + per["loop_continuous"])
    row("(b) digital stability (stability_batch)", samples, per["digital"], ratios["digital"])
    row("    loop: loop_stability(..., 'digital')", baseline, per["loop_digital"])
    row("    run_tolerance with stable digital, in process", samples, per["run_digital"],
        (per["loop_frequency"] + per["loop_continuous"] + per["loop_digital"])
        / per["run_digital"])
    print(f"x loop: the loop's time per sample over the batch's (the run's against the "
          f"loop's frequency + stability). Run: {result.chunks} chunks, "
          f"{bytes_on_disk / samples:.0f} bytes per sample on disk, "
          f"{columns['pass'].mean():.4f} yield.")
    print(f"agreement on {baseline} samples: worst metric difference {worst[worst_name]:.1e} "
          f"({worst_name}), stability verdicts {cont_agree}/{baseline} continuous, "
          f"{dig_agree}/{baseline} digital")
    if cluster:
        print(f"(c) run_tolerance with stable digital, {cluster_samples} samples: in process "
              f"{t_inproc_c:.2f} s ({cluster_samples / t_inproc_c:,.0f} samples/s)")
        for c in cluster:
            print(f"    LocalCluster, {c['workers']} worker(s) x 1 thread ({c['chunks']} "
                  f"chunks, numba threads per worker {c['worker_numba_threads']}): "
                  f"{c['seconds']:.2f} s, {c['samples_per_s']:,.0f} samples/s (cluster start "
                  f"{c['cluster_start_s']:.1f} s, not timed)")
        speedup = cluster[0]["seconds"] / cluster[1]["seconds"]
        print(f"    2 workers / 1 worker: {speedup:.2f}x")
    for line in failures:
        print(line)
    if not failures:
        print("OK: the per-sample loop agrees with the batch")

    if args.json:
        payload = {"benchmark": "tolerance run in process, its parts, a per-sample loop, "
                                "dask scaling",
                   "samples": samples, "baseline_samples": baseline, "block": spec.block,
                   "dimensions": list(spec.names), "frequencies_hz": list(FREQUENCIES_HZ),
                   "seconds": {"run": t_run, "sampling": t_sampling, "frequency": t_freq,
                               "continuous": t_cont, "digital": t_dig,
                               "run_digital": t_run_digital, "loop_frequency": lt_freq,
                               "loop_continuous": lt_cont, "loop_digital": lt_dig},
                   "seconds_per_sample": per, "ratios": ratios,
                   "agreement": {"worst_metric": worst_name, "worst": worst[worst_name],
                                 "per_metric": worst, "continuous_verdicts": cont_agree,
                                 "digital_verdicts": dig_agree, "limit": AGREE_TOL},
                   "yield": float(columns["pass"].mean()), "chunks": result.chunks,
                   "bytes_per_sample": bytes_on_disk / samples,
                   "cluster": {"samples": cluster_samples,
                               "in_process_s": t_inproc_c if cluster else None,
                               "runs": cluster,
                               "speedup_2_over_1": (cluster[0]["seconds"]
                                                    / cluster[1]["seconds"]
                                                    if cluster else None)},
                   "load_average": load, "prime_mb": args.prime_mb,
                   "environment": environment(), "failures": failures, "ok": not failures}
        write_json(args.json, payload)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
