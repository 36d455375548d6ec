"""Benchmark: the exported C of the DSP in closed loop against mesg's Python engine.

Usage::

    python benchmarks/bench_compiled_dsp.py [--steps N] [--prime-mb MB] [--no-driver]
                                            [--json FILE]

The digital full loop on Table 1 (rigid-body formulation, 20 kHz Tustin DSP, ideal ADC),
one process, N samples (default 200000 = 10 s) of a 5 mV, 100 Hz sine on excite_x:

(a) ``mesg.digital.engine.run(pack([system]), w)``: the whole Lur'e loop in numba;
(b) the compiled runner (:mod:`mesg.dsp.compiled`) of ``mesg export`` of the same loop in
    float64, float32, q31 and q15: the analog side in a numba kernel that calls the C
    ``mesg_host_step`` through its function pointer once per sample. Exporting,
    compiling (cc) and building the runner are done once and not timed (their times are
    printed); only ``runner.run`` is;
(c) the cost against the record length: the same at N/4, N and 4N steps, time per step;
(d) the C step alone: a small C driver (compiled with the export's flags) runs
    ``mesg_step_inputs`` (the DSP on pre-converted samples) and ``mesg_host_step`` (volts
    in and out, what the runner calls) N times on the ADC inputs recorded in (b), timed
    with clock_gettime inside the driver; ns per step.

Times are the best of 3 after a warm-up (machines are noisy: read the ratios). Exit
status 1 when the float64 compiled outputs differ from the engine's by more than 1e-12
of an output's peak; 2 when the case is not what it should be (the DAC saturates or the
rotor is lost); 0 otherwise. See benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numba
import numpy as np
from _common import best_of, difference, environment, prime_memory, write_json

import mesg
from mesg.digital.engine import pack, run
from mesg.digital.inputs import Sine
from mesg.digital.model import Y_NAMES, DigitalOptions, digital_loop
from mesg.digital.simulate import initial_state, input_array
from mesg.dsp.codegen import HOST, SOURCE
from mesg.dsp.compiled import CFLAGS, WARNINGS, compile_export, compiler
from mesg.dsp.export import export_dsp, write_export

REPEATS = 3
AGREE_TOL = 1e-12                      # float64 vs engine, of each output's peak
SMALL = Sine(5e-3, 100.0)              # V on excite_x: the CLI's default 5 mV, at 100 Hz
PRECISIONS = ("float64", "float32", "q31", "q15")
BITS = {"q31": 32, "q15": 16}
RECORD = 20_000                        # driver input: 1 s = 100 whole periods of SMALL


DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include "mesg_dsp.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

void mesg_host_step(void *state, const double *in, double *out);

#define N_IN @N_IN@

static mesg_sample to_sample(double volts)
{
#ifdef MESG_LSB_INPUT_V
    double code = floor(volts / MESG_LSB_INPUT_V + 0.5);
    if (code > @TOP@.0) return @TOP@;
    if (code < -@TOP@.0) return -@TOP@;
    return (mesg_sample)code;
#else
    return (mesg_sample)volts;
#endif
}

static double now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

int main(int argc, char **argv)
{
    FILE *file;
    long steps, m, k, j, size;
    int repeats, r;
    double *volts, out[64], best_step = 1e300, best_host = 1e300, t0, t, sum = 0.0;
    mesg_sample *codes;
    mesg_state state;
    mesg_output o;
    if (argc != 4) return 2;
    steps = atol(argv[2]);
    repeats = atoi(argv[3]);
    file = fopen(argv[1], "rb");
    if (!file) return 3;
    fseek(file, 0, SEEK_END);
    size = ftell(file);
    fseek(file, 0, SEEK_SET);
    m = size / (long)(sizeof(double) * N_IN);
    volts = malloc((size_t)(m * N_IN) * sizeof(double));
    codes = malloc((size_t)(m * N_IN) * sizeof(mesg_sample));
    if (!volts || !codes || m < 1) return 4;
    if (fread(volts, sizeof(double), (size_t)(m * N_IN), file) != (size_t)(m * N_IN)) return 5;
    fclose(file);
    for (k = 0; k < m * N_IN; ++k) codes[k] = to_sample(volts[k]);
    for (r = 0; r <= repeats; ++r) {  /* r == 0: the warm-up */
        mesg_reset(&state);
        t0 = now();
        for (k = 0, j = 0; k < steps; ++k) {
            const mesg_sample *c = codes + j * N_IN;
            mesg_step_inputs(&state, @ARGS@, &o);
            sum += (double)o.dac_x;
            if (++j == m) j = 0;
        }
        t = now() - t0;
        if (r > 0 && t < best_step) best_step = t;
        mesg_reset(&state);
        t0 = now();
        for (k = 0, j = 0; k < steps; ++k) {
            mesg_host_step(&state, volts + j * N_IN, out);
            sum += out[0];
            if (++j == m) j = 0;
        }
        t = now() - t0;
        if (r > 0 && t < best_host) best_host = t;
    }
    printf("%.9g %.9g %.17g\n", best_step, best_host, sum);
    free(volts);
    free(codes);
    return 0;
}
"""


def driver_times(folder: Path, manifest: dict, record: np.ndarray, steps: int,
                 work: Path) -> dict:
    """ns per step of mesg_step_inputs and of mesg_host_step alone (the C driver)."""
    n_in = len(manifest["inputs"])
    top = (1 << (BITS.get(manifest["precision"], 16) - 1)) - 1
    source = (DRIVER.replace("@N_IN@", str(n_in)).replace("@TOP@", str(top))
              .replace("@ARGS@", ", ".join(f"c[{i}]" for i in range(n_in))))
    driver_c = work / f"driver_{manifest['precision']}.c"
    driver_c.write_text(source)
    exe = work / f"driver_{manifest['precision']}"
    flags = [f for f in CFLAGS if f not in ("-fPIC", "-shared")]
    command = [compiler(), *flags, *WARNINGS, f"-I{folder}", "-o", str(exe), str(driver_c),
               str(folder / SOURCE), str(folder / HOST), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    data = work / f"inputs_{manifest['precision']}.bin"
    np.ascontiguousarray(record, dtype=np.float64).tofile(data)
    done = subprocess.run([str(exe), str(data), str(steps), str(REPEATS)], check=True,
                          capture_output=True, text=True)
    step_s, host_s, _ = (float(v) for v in done.stdout.split())
    return {"steps": steps, "record": int(record.shape[0]), "repeats": REPEATS,
            "step_s": step_s, "host_s": host_s, "step_ns": 1e9 * step_s / steps,
            "host_ns": 1e9 * host_s / steps, "command": " ".join(command)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200_000,
                        help="samples of each run, default 200000 (10 s); the scaling runs "
                             "N/4 and 4N too")
    parser.add_argument("--prime-mb", type=int, default=512,
                        help="memory to touch once before timing, MB (default 512; 0 = off)")
    parser.add_argument("--no-driver", action="store_true",
                        help="skip (d), the C driver that times the step function alone")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if args.steps < 4000:
        parser.error("--steps must be >= 4000")

    warnings.simplefilter("ignore", mesg.errors.MesgWarning)
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    prime_s = prime_memory(args.prime_mb)
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "rigid-body"))
    system = digital_loop(loop, DigitalOptions())
    T = system.period_s
    n = args.steps
    lengths = (n // 4, n, 4 * n)
    inputs = {steps: input_array({"excite_x": SMALL}, steps, T)[None] for steps in lengths}
    packed = pack([system])
    lure0 = initial_state(system, (0.0, 0.0))

    runs: dict[str, dict] = {}
    t_eng, times_eng, (y_eng, sat_eng, lost_eng) = best_of(lambda: run(packed, inputs[n]))
    runs["engine"] = {"what": "mesg.digital.engine.run (numba, whole loop)", "s": t_eng,
                      "times_s": times_eng, "steps_per_s": n / t_eng,
                      "saturated_samples": int(sat_eng.sum()), "lost_at": int(lost_eng[0])}
    scaling = {"engine": {}}
    for steps in lengths:
        t, _, _ = best_of(lambda s=steps: run(packed, inputs[s]))
        scaling["engine"][steps] = 1e9 * t / steps

    drivers: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="bench-compiled-") as tmp:
        work = Path(tmp)
        for precision in PRECISIONS:
            t0 = time.perf_counter()
            folder = write_export(export_dsp(loop, precision), work / precision)
            t_export = time.perf_counter() - t0
            t0 = time.perf_counter()
            dsp = compile_export(folder, work / "lib")
            t_cc = time.perf_counter() - t0
            runner = dsp.runner(system)
            x0 = runner.initial_state(lure0)[None]
            t0 = time.perf_counter()
            runner.run(inputs[n][:, :1000], x0)  # numba compiles the kernel for this library
            t_jit = time.perf_counter() - t0
            t, times, (y, sat, lost) = best_of(lambda r=runner, x=x0: r.run(inputs[n], x))
            rel, worst = difference(y[0], y_eng[0])
            runs[precision] = {"what": f"compiled C {precision} (runner.run)", "s": t,
                               "times_s": times, "steps_per_s": n / t,
                               "ratio_to_engine": t_eng / t,
                               "saturated_samples": int(sat.sum()), "lost_at": int(lost[0]),
                               "max_rel_diff_vs_engine": rel, "worst_output": worst,
                               "export_s": t_export, "cc_s": t_cc, "numba_compile_s": t_jit,
                               "multiply_adds": dsp.manifest["multiply_adds"],
                               "dsp_states": dsp.manifest["states"],
                               "analog_states": runner.n_analog}
            scaling[precision] = {}
            for steps in lengths:
                ts, _, _ = best_of(lambda r=runner, x=x0, s=steps: r.run(inputs[s], x))
                scaling[precision][steps] = 1e9 * ts / steps
            if not args.no_driver:
                # the ADC inputs the runner fed the C code: pos_x, pos_y (ideal ADC, no
                # noise), then the excitations the DSP reads
                names = dsp.manifest["inputs"]
                cols = [y[0, :RECORD, Y_NAMES.index(nm)] if nm in dsp.manifest["adc"]
                        else inputs[n][0, :RECORD, system.inputs.index(nm)] for nm in names]
                drivers[precision] = driver_times(folder, dsp.manifest,
                                                  np.column_stack(cols), n, work)

    print(f"digital full loop, Table 1, rigid-body, {system.A.shape[0]} states, "
          f"{1 / system.period_s:g} Hz, {SMALL.amplitude * 1e3:g} mV {SMALL.frequency_hz:g} "
          f"Hz on excite_x; best of {REPEATS} after a warm-up; {os.cpu_count()} CPUs, "
          f"{numba.get_num_threads()} numba threads; primed {args.prime_mb} MB in "
          f"{prime_s:.2f} s; load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} at the "
          "start")
    header = (f"{'run':<44} {'steps':>8} {'best s':>8} {'steps/s':>12} {'x engine':>9} "
              f"{'vs engine':>9}")
    print(header)
    print("-" * len(header))
    for r in runs.values():
        ratio = f"{r.get('ratio_to_engine', 1.0):.2f}"
        agree = f"{r['max_rel_diff_vs_engine']:.1e}" if "max_rel_diff_vs_engine" in r else "-"
        print(f"{r['what']:<44} {n:>8} {r['s']:>8.4f} {r['steps_per_s']:>12,.0f} "
              f"{ratio:>9} {agree:>9}")
    print()
    print("one-off costs, s: " + "; ".join(
        f"{p}: export {runs[p]['export_s']:.3f}, cc {runs[p]['cc_s']:.2f}, numba kernel "
        f"{runs[p]['numba_compile_s']:.2f}" for p in PRECISIONS))
    print()
    print(f"time per step, ns, against the record length (best of {REPEATS}):")
    print(f"{'':<10}" + "".join(f"{s:>12}" for s in lengths) + f"{'4N / (N/4)':>12}")
    for name, per in scaling.items():
        values = [per[s] for s in lengths]
        print(f"{name:<10}" + "".join(f"{v:>12.1f}" for v in values)
              + f"{values[2] / values[0]:>12.2f}")
    if drivers:
        print()
        print(f"the C alone (a C driver, {n} steps on the recorded ADC inputs, best of "
              f"{REPEATS}; clock_gettime):")
        print(f"{'':<10}{'mesg_step_inputs ns':>20}{'mesg_host_step ns':>19}"
              f"{'runner ns':>11}{'analog+call ns':>16}")
        for p, d in drivers.items():
            runner_ns = 1e9 * runs[p]["s"] / n
            print(f"{p:<10}{d['step_ns']:>20.1f}{d['host_ns']:>19.1f}{runner_ns:>11.1f}"
                  f"{runner_ns - d['host_ns']:>16.1f}")
    print()

    failures, problems = [], []
    for name, r in runs.items():
        if r["saturated_samples"] or r["lost_at"] >= 0:
            problems.append(f"{name}: the DAC saturated in {r['saturated_samples']} samples "
                            f"or the rotor was lost (at {r['lost_at']}); the case must stay "
                            "linear")
    rel64 = runs["float64"]["max_rel_diff_vs_engine"]
    print(f"float64 compiled vs engine: max |difference| = {rel64:.1e} of the output's peak "
          f"(worst {runs['float64']['worst_output']}; limit {AGREE_TOL:g}); not judged: "
          + ", ".join(f"{p} {runs[p]['max_rel_diff_vs_engine']:.1e} "
                      f"({runs[p]['worst_output']})" for p in PRECISIONS[1:]))
    if not rel64 <= AGREE_TOL:
        failures.append(f"FAIL: the float64 compiled outputs differ from the engine's by "
                        f"{rel64:.2e} of the peak in {runs['float64']['worst_output']} "
                        f"(limit {AGREE_TOL:g})")
    for line in problems:
        print(f"SETUP {line}")
    for line in failures:
        print(line)
    if not failures and not problems:
        print("OK: the float64 compiled loop agrees with the engine")

    if args.json:
        payload = {"benchmark": "compiled C DSP in closed loop vs the digital engine",
                   "limits": {"agreement": AGREE_TOL}, "repeats": REPEATS,
                   "prime_mb": args.prime_mb, "load_average_start": list(load),
                   "environment": environment(), "steps": n,
                   "excitation": f"excite_x {SMALL.amplitude * 1e3:g} mV "
                                 f"{SMALL.frequency_hz:g} Hz",
                   "runs": runs,
                   "ns_per_step": {k: {str(s): v for s, v in per.items()}
                                   for k, per in scaling.items()},
                   "c_driver": drivers, "failures": failures, "problems": problems,
                   "ok": not failures and not problems}
        write_json(args.json, payload)
    if failures:
        return 1
    return 2 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
