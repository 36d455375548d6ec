"""Benchmark: mesg's compiled Lur'e engine against python-control's time responses.

Usage::

    python benchmarks/bench_engine.py [--steps N] [--batch B] [--batch-steps M]
                                      [--inter-steps K] [--prime-mb MB] [--json FILE]

The digital full loop on Table 1 (rigid-body formulation, 20 kHz DSP), one process:

(a) one run of N samples (default 200000 = 10 s) of a small sine on excite_x, through
    ``mesg.digital.engine.run`` and through ``control.forced_response`` of the same
    discrete linear loop (``LureSystem.linear()`` as a ``control.ss``); the DAC stays
    unsaturated, and both must give the same outputs;
(b) K samples (default 2000) of a large sine that saturates the DAC, through the
    engine and through ``control.input_output_response`` of an ``interconnect`` of the
    linear rest of the loop (``control.ss``) and a static ``control.nlsys`` DAC
    saturation; both must give the same outputs;
(c) B parameter sets (default 64; Je and C per axis varied by up to +-3 %) for M
    samples (default 20000), as one parallel batch against B sequential single runs;
    the batch must equal the single runs bitwise.

Times are the best of 3 after a warm-up. Prints steps/s and the ratios against the
targets (engine >= 100x forced_response, >= 1000x the interconnection) and says which
are met; a missed target does not change the exit status. Exit status 1 when outputs
disagree (max |difference| > 1e-9 of an output's largest magnitude, or a batch that
differs from its single runs), 2 when a case is not what it should be (the small case
saturates, the large one does not, or the rotor is lost). See benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings

import control
import numba
import numpy as np
from _common import (
    ISSUE_ELLPACK_STEPS_PER_S,
    best_of,
    difference,
    environment,
    prime_memory,
    write_json,
)

import mesg
from mesg.digital import lanes
from mesg.digital.engine import pack, run
from mesg.digital.inputs import Sine
from mesg.digital.model import W_NAMES, Y_NAMES, DigitalOptions, LureSystem, digital_loop
from mesg.digital.simulate import input_array, simulate_batch
from mesg.params import params_from_mapping

REPEATS = 3
AGREE_TOL = 1e-9                       # of each output's largest magnitude
FORCED_TARGET, INTERCONNECT_TARGET = 100.0, 1000.0
SMALL = Sine(5e-3, 100.0)              # V on excite_x: the CLI's default 5 mV, at 100 Hz
LARGE = Sine(0.76, 200.0)              # V on excite_x: clips the DAC near each peak
SPREAD = 0.03                          # +- relative spread of Je and C in the batch
SEED = 20260101


def engine_once(packed, w: np.ndarray):
    """One run through the engine: (y, saturated, lost) of the single system."""
    y, saturated, lost = run(packed, w[None])
    return y[0], saturated[0], int(lost[0])


def interconnection(system: LureSystem):
    """The loop as python-control's interconnect: the linear rest of the loop (ideal
    ADC m = Cq x + Dq w substituted) with the DAC output v as an input and the DAC
    command c as an output, closed through a static nlsys saturation c -> v."""
    s, T, limit = system, system.period_s, system.dac_limit
    A = s.A + s.Bq @ s.Cq
    B = np.hstack([s.E + s.Bq @ s.Dq, s.Bs])
    C = np.vstack([s.Cs + s.Fs @ s.Cq, s.Cy + s.Fy @ s.Cq])
    D = np.vstack([np.hstack([s.Ds + s.Fs @ s.Dq, np.zeros((2, 2))]),
                   np.hstack([s.Dy + s.Fy @ s.Dq, s.Gy])])
    linear = control.ss(A, B, C, D, T, inputs=list(W_NAMES) + ["v_x", "v_y"],
                        outputs=["c_x", "c_y"] + list(Y_NAMES), name="linear")
    dac = control.nlsys(None, lambda t, x, u, params: np.clip(u, -limit, limit),
                        inputs=["c_x", "c_y"], outputs=["v_x", "v_y"], dt=T, name="dac")
    return control.interconnect([linear, dac], inplist=[f"linear.{n}" for n in W_NAMES],
                                outlist=[f"linear.{n}" for n in Y_NAMES],
                                inputs=list(W_NAMES), outputs=list(Y_NAMES), name="loop")


def part_a(system: LureSystem, steps: int) -> dict:
    """One long unsaturated run: engine vs control.forced_response."""
    T = system.period_s
    w = input_array({"excite_x": SMALL}, steps, T)
    packed = pack([system])
    t_eng, times_eng, (y, saturated, lost) = best_of(lambda: engine_once(packed, w))
    # the ELLPACK kernel the straight-line one replaces for single runs (it must agree
    # bitwise)
    from mesg.digital.straight import kernel_for

    straight_ran = kernel_for(packed) is not None  # else both rows are the ELLPACK kernel
    t_ell, _, (y_ell, _, _) = with_engine("ellpack",
                                          lambda: best_of(lambda: engine_once(packed, w)))
    t_fast, _, fast = best_of(lambda: run(packed, w[None], fastmath=True))
    fast_rel, _ = difference(fast[0][0], y)

    lin = system.linear()
    sys_ct = control.ss(lin.A, lin.B, lin.C, lin.D, lin.period_s)
    time_s = np.arange(steps) * T
    # warm-up on a short record (imports, caches), then the full record best of 3
    control.forced_response(sys_ct, time_s[:1000], w[:1000].T)
    t_ct, times_ct, resp = best_of(lambda: control.forced_response(sys_ct, time_s, w.T),
                                   warmup=0)
    rel, worst = difference(np.asarray(resp.outputs).T, y)
    return {"steps": steps, "excitation": f"excite_x {SMALL.amplitude * 1e3:g} mV "
            f"{SMALL.frequency_hz:g} Hz", "saturated_samples": int(saturated.sum()),
            "lost_at": lost, "engine_s": t_eng, "engine_times_s": times_eng,
            "engine_steps_per_s": steps / t_eng, "ellpack_s": t_ell,
            "ellpack_steps_per_s": steps / t_ell, "straight_over_ellpack": t_ell / t_eng,
            "straight_bitwise": bool(np.array_equal(y, y_ell)), "straight_ran": straight_ran,
            "fastmath_s": t_fast, "fastmath_steps_per_s": steps / t_fast,
            "fastmath_max_rel_diff": fast_rel,
            "control_s": t_ct, "control_times_s": times_ct,
            "control_steps_per_s": steps / t_ct, "ratio": t_ct / t_eng,
            "max_rel_diff": rel, "worst_output": worst}


def part_b(system: LureSystem, steps: int, long_steps: int) -> dict:
    """A short saturating run: engine vs control.input_output_response of the
    interconnection; the engine's rate also on the same input over ``long_steps``."""
    T = system.period_s
    w = input_array({"excite_x": LARGE}, steps, T)
    packed = pack([system])
    t_short, times_short, (y, saturated, lost) = best_of(lambda: engine_once(packed, w))

    w_long = input_array({"excite_x": LARGE}, long_steps, T)
    t_long, times_long, (_, sat_long, lost_long) = best_of(lambda: engine_once(packed, w_long))

    model = interconnection(system)
    time_s = np.arange(steps) * T
    control.input_output_response(model, time_s[:10], w[:10].T)  # warm-up
    t_ct, times_ct, resp = best_of(lambda: control.input_output_response(model, time_s, w.T),
                                   warmup=0)
    rel, worst = difference(np.asarray(resp.outputs).T, y)
    return {"steps": steps, "excitation": f"excite_x {LARGE.amplitude:g} V "
            f"{LARGE.frequency_hz:g} Hz", "saturated_samples": int(saturated.sum()),
            "lost_at": lost, "engine_s": t_short, "engine_times_s": times_short,
            "engine_steps_per_s": steps / t_short, "long_steps": long_steps,
            "long_saturated_samples": int(sat_long[:lost_long if lost_long >= 0 else None]
                                          .sum()),
            "long_lost_at": lost_long, "engine_long_s": t_long, "engine_long_times_s": times_long,
            "engine_long_steps_per_s": long_steps / t_long,
            "control_s": t_ct, "control_times_s": times_ct, "control_steps_per_s": steps / t_ct,
            "ratio": (t_ct / steps) / (t_long / long_steps) if lost_long < 0
            else (t_ct / t_short), "ratio_same_input": t_ct / t_short,
            "max_rel_diff": rel, "worst_output": worst}


def population(loop, batch: int) -> list:
    """``batch`` loops whose plants have Je and C (per axis) scaled by factors drawn
    uniformly from [1 - SPREAD, 1 + SPREAD]; the controller is the nominal design."""
    rng = np.random.default_rng(SEED)
    rotor = loop.plant.rotor
    loops = []
    for _ in range(batch):
        f = rng.uniform(1 - SPREAD, 1 + SPREAD, size=4)
        plant = params_from_mapping({"rotor": {
            "Je": [rotor.Je[0] * f[0], rotor.Je[1] * f[1]],
            "C": [rotor.C[0] * f[2], rotor.C[1] * f[3]]}}, source="bench_engine population")
        loops.append(mesg.Loop.build(plant, loop.options, nominal=loop.nominal,
                                     design=loop.design))
    return loops


def part_c(loop, batch: int, steps: int) -> dict:
    """One parallel batch vs ``batch`` sequential single runs."""
    loops = population(loop, batch)
    systems = [digital_loop(lp, DigitalOptions()) for lp in loops]
    T = systems[0].period_s
    w = input_array({"excite_x": SMALL}, steps, T)
    ws = np.broadcast_to(w, (batch,) + w.shape).copy()
    packed_all = pack(systems)
    singles = [pack([s]) for s in systems]

    t_batch, times_batch, (y_b, sat_b, lost_b) = best_of(lambda: run(packed_all, ws))

    def sequential():
        return [run(p, w[None]) for p in singles]

    t_seq, times_seq, seq = best_of(sequential)
    y_s = np.concatenate([r[0] for r in seq])
    sat_s = np.concatenate([r[1] for r in seq])
    lost_s = np.concatenate([r[2] for r in seq])
    equal = bool(np.array_equal(y_b, y_s) and np.array_equal(sat_b, sat_s)
                 and np.array_equal(lost_b, lost_s))

    # the same batch on the engines the lane blocks replace, and on one thread
    t_single, _, single = best_of(lambda: with_engine("single", lambda: run(packed_all, ws)))
    t_ellpack, _, ellpack = best_of(lambda: with_engine("ellpack", lambda: run(packed_all, ws)))
    t_one, one, t_two, per_cpu = thread_scaling(packed_all, ws)
    engines_equal = all(np.array_equal(r[0], y_b, equal_nan=True)
                        and np.array_equal(r[1], sat_b)
                        and np.array_equal(r[2], lost_b) for r in (single, ellpack, one))
    groups = lanes.plan(packed_all)

    stimuli = {"excite_x": SMALL}
    duration = steps * T
    t_sim, times_sim, results = best_of(lambda: simulate_batch(loops, duration, stimuli))
    sim_equal = all(np.array_equal(np.column_stack([r.signals[n] for n in Y_NAMES]), y_b[i])
                    for i, r in enumerate(results))
    total = batch * steps
    return {"batch": batch, "steps": steps, "spread": SPREAD, "seed": SEED,
            "threads": numba.get_num_threads(),
            "saturated_samples": int(sat_b.sum()), "lost": int((lost_b >= 0).sum()),
            "batch_s": t_batch, "batch_times_s": times_batch,
            "batch_steps_per_s": total / t_batch,
            "sequential_s": t_seq, "sequential_times_s": times_seq,
            "sequential_steps_per_s": total / t_seq, "speedup": t_seq / t_batch,
            "simulate_batch_s": t_sim, "simulate_batch_times_s": times_sim,
            "simulate_batch_steps_per_s": total / t_sim,
            "batch_equals_sequential": equal, "simulate_batch_equals_batch": bool(sim_equal),
            "single_kernels_s": t_single, "single_kernels_steps_per_s": total / t_single,
            "ellpack_s": t_ellpack, "ellpack_steps_per_s": total / t_ellpack,
            "one_thread_s": t_one, "one_thread_steps_per_s": total / t_one,
            "two_threads_s": t_two, "thread_speedup": t_one / t_two,
            "cpu_alone_s": per_cpu,
            "thread_ceiling": (sum(1 / t for t in per_cpu.values()) * min(per_cpu.values())
                               if len(per_cpu) >= 2 else float("nan")),
            "engines_equal": bool(engines_equal),
            "lane_groups": [{"members": len(m), "entries": g.entries, "masked": g.masked}
                            for g, m in groups]}


def thread_scaling(packed, ws, rounds: int = 2 * REPEATS):
    """The batch on 2 threads, on 1 thread, and on 1 thread pinned to each of the first
    two CPUs in turn, the four interleaved ``rounds`` times (best of each): the gain
    from the second thread, and the gain the two CPUs' own speeds allow in the same
    minutes. (On a VM one virtual CPU can run at half the other's speed for minutes
    while the host is busy; no second thread then gains 1.8x.)"""
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    threads = numba.get_num_threads()
    times: dict[str, list[float]] = {"two": [], "one": []}
    one = None
    for _ in range(rounds):
        t0 = time.perf_counter()
        run(packed, ws)
        times["two"].append(time.perf_counter() - t0)
        numba.set_num_threads(1)
        try:
            t0 = time.perf_counter()
            one = run(packed, ws)
            times["one"].append(time.perf_counter() - t0)
            for cpu in cpus[:2] if len(cpus) >= 2 else []:
                os.sched_setaffinity(0, {cpu})
                try:
                    t0 = time.perf_counter()
                    run(packed, ws)
                    times.setdefault(f"cpu{cpu}", []).append(time.perf_counter() - t0)
                finally:
                    os.sched_setaffinity(0, cpus)
        finally:
            numba.set_num_threads(threads)
    per_cpu = {name: min(t) for name, t in times.items() if name.startswith("cpu")}
    return min(times["one"]), one, min(times["two"]), per_cpu


def with_engine(mode: str, call):
    """``call()`` with ``MESG_ENGINE=mode`` (single: no lane blocks; ellpack: no C)."""
    previous = os.environ.get("MESG_ENGINE")
    os.environ["MESG_ENGINE"] = mode
    try:
        return call()
    finally:
        if previous is None:
            del os.environ["MESG_ENGINE"]
        else:
            os.environ["MESG_ENGINE"] = previous


def scaling(loop, members: tuple[int, ...], steps: tuple[int, ...]) -> list[dict]:
    """How the batch's cost grows: ns per member-step over members (at the largest steps)
    and over steps (at 16 members)."""
    loops = population(loop, max(members))
    systems = [digital_loop(lp, DigitalOptions()) for lp in loops]
    T = systems[0].period_s
    rows = []
    for batch, n in [(b, max(steps)) for b in members] + [(16, n) for n in steps]:
        w = input_array({"excite_x": SMALL}, n, T)
        ws = np.broadcast_to(w, (batch,) + w.shape).copy()
        packed = pack(systems[:batch])
        t, _, _ = best_of(lambda: run(packed, ws))  # noqa: B023 - called at once
        rows.append({"members": batch, "steps": n, "s": t,
                     "ns_per_member_step": 1e9 * t / (batch * n)})
    return rows





def _rate(x: float) -> str:
    return f"{x:,.0f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200_000,
                        help="samples of the single run (a), default 200000 (10 s)")
    parser.add_argument("--inter-steps", type=int, default=2000,
                        help="samples of the saturating interconnection run (b), default 2000")
    parser.add_argument("--batch", type=int, default=64,
                        help="parameter sets in the batch (c), default 64")
    parser.add_argument("--batch-steps", type=int, default=20_000,
                        help="samples per batch member (c), default 20000")
    parser.add_argument("--prime-mb", type=int, default=1024,
                        help="memory to touch once before timing, MB (default 1024; 0 = off)")
    parser.add_argument("--scaling", action="store_true",
                        help="also time the batch at 8-64 members and 5000-80000 steps")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if min(args.steps, args.inter_steps, args.batch_steps) < 1000 or args.batch < 2:
        parser.error("--steps, --inter-steps and --batch-steps must be >= 1000, "
                     "--batch >= 2")

    warnings.simplefilter("ignore", mesg.errors.MesgWarning)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    prime_s = prime_memory(args.prime_mb)
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", "rigid-body"))
    system = digital_loop(loop, DigitalOptions())
    a = part_a(system, args.steps)
    b = part_b(system, args.inter_steps, args.steps)
    c = part_c(loop, args.batch, args.batch_steps)
    grow = scaling(loop, (8, 16, 32, 64), (5000, 20000, 80000)) if args.scaling else []

    print(f"digital full loop, Table 1, rigid-body, {system.A.shape[0]} states, "
          f"{1 / system.period_s:g} Hz; best of {REPEATS} after a warm-up; "
          f"{os.cpu_count()} CPUs, {numba.get_num_threads()} numba threads; primed "
          f"{args.prime_mb} MB in {prime_s:.2f} s; load average {load:.2f} at the start")
    header = f"{'run':<52} {'steps':>12} {'best s':>9} {'steps/s':>12}"
    print(header)
    print("-" * len(header))
    rows = [
        (f"(a) mesg engine, {a['excitation']}", f"{a['steps']}", a["engine_s"],
         a["engine_steps_per_s"]),
        ("(a) mesg engine, ELLPACK kernel (MESG_ENGINE=ellpack)", f"{a['steps']}",
         a["ellpack_s"], a["ellpack_steps_per_s"]),
        ("(a) mesg engine, fastmath=True", f"{a['steps']}", a["fastmath_s"],
         a["fastmath_steps_per_s"]),
        ("(a) control.forced_response, same linear loop", f"{a['steps']}", a["control_s"],
         a["control_steps_per_s"]),
        (f"(b) mesg engine, {b['excitation']}", f"{b['long_steps']}", b["engine_long_s"],
         b["engine_long_steps_per_s"]),
        ("(b) mesg engine, same, the compared record", f"{b['steps']}", b["engine_s"],
         b["engine_steps_per_s"]),
        ("(b) control.input_output_response, ss + nlsys DAC", f"{b['steps']}", b["control_s"],
         b["control_steps_per_s"]),
        (f"(c) mesg engine, batch of {c['batch']} ({c['threads']} threads)",
         f"{c['batch']}x{c['steps']}", c["batch_s"], c["batch_steps_per_s"]),
        (f"(c) mesg engine, {c['batch']} sequential single runs", f"{c['batch']}x{c['steps']}",
         c["sequential_s"], c["sequential_steps_per_s"]),
        ("(c) same batch, single-run kernels (MESG_ENGINE=single)",
         f"{c['batch']}x{c['steps']}", c["single_kernels_s"], c["single_kernels_steps_per_s"]),
        ("(c) same batch, ELLPACK kernel (MESG_ENGINE=ellpack)", f"{c['batch']}x{c['steps']}",
         c["ellpack_s"], c["ellpack_steps_per_s"]),
        ("(c) same batch, lane blocks on 1 thread", f"{c['batch']}x{c['steps']}",
         c["one_thread_s"], c["one_thread_steps_per_s"]),
        ("(c) simulate_batch (build, pack and run)", f"{c['batch']}x{c['steps']}",
         c["simulate_batch_s"], c["simulate_batch_steps_per_s"]),
    ]
    for name, steps, t, rate in rows:
        print(f"{name:<52} {steps:>12} {t:>9.4f} {_rate(rate):>12}")
    print()

    targets = [
        ("engine / forced_response", a["ratio"], FORCED_TARGET),
        ("engine / interconnection", b["ratio"], INTERCONNECT_TARGET),
    ]
    for name, ratio, target in targets:
        verdict = "met" if ratio >= target else "NOT MET"
        print(f"{name:<28} {ratio:>8.1f}x   target >= {target:g}x: {verdict}")
    print(f"{'straight-line / ELLPACK':<28} {a['straight_over_ellpack']:>8.2f}x   single run, "
          f"bitwise identical: {'yes' if a['straight_bitwise'] else 'NO'} (issue 11 target "
          ">= 3x)")
    print(f"{'fastmath / forced_response':<28} "
          f"{a['control_s'] / a['fastmath_s']:>8.1f}x   (issue 11 target >= 100x; "
          f"{a['fastmath_max_rel_diff']:.1e} of the outputs' scale from the bitwise run)")
    print(f"{'batch / sequential':<28} {c['speedup']:>8.2f}x   on {c['threads']} threads "
          f"(parallel efficiency {c['speedup'] / c['threads']:.0%}; no target)")
    print(f"{'lane blocks / ELLPACK batch':<28} {c['ellpack_s'] / c['batch_s']:>8.2f}x   "
          f"{c['batch_steps_per_s'] / 1e6:.1f} M aggregate steps/s (issue 11 target >= 60 M "
          f"on 2 threads; groups {c['lane_groups']})")
    speed = ISSUE_ELLPACK_STEPS_PER_S / a["ellpack_steps_per_s"]
    c["at_issue_speed_steps_per_s"] = c["batch_steps_per_s"] * speed
    print(f"{'  at the filing speed':<28} {c['at_issue_speed_steps_per_s'] / 1e6:>7.1f}M   "
          f"aggregate steps/s: the batch x {speed:.2f}, the ELLPACK single run's "
          f"{ISSUE_ELLPACK_STEPS_PER_S / 1e6:g} M steps/s when the issue was filed over its "
          f"{a['ellpack_steps_per_s'] / 1e6:.2f} M in this run")
    print(f"{'lane blocks / single kernels':<28} {c['single_kernels_s'] / c['batch_s']:>8.2f}x"
          f"   the same batch, both on {c['threads']} threads")
    print(f"{'2 threads / 1 thread':<28} {c['thread_speedup']:>8.2f}x   lane blocks (issue 11 "
          "target >= 1.8x on an idle machine); the two CPUs alone allow "
          f"{c['thread_ceiling']:.2f}x now (" + ", ".join(
              f"{name} {c['batch'] * c['steps'] / t / 1e6:.1f} M/s"
              for name, t in c["cpu_alone_s"].items()) + ")")
    if grow:
        print("batch cost against the work (ns per member-step): " + ", ".join(
            f"{r['members']}x{r['steps']}: {r['ns_per_member_step']:.1f}" for r in grow))
    print(f"(engine / interconnection on the same {b['steps']}-step record, call overhead "
          f"included: {b['ratio_same_input']:.1f}x)")
    print()

    failures, problems = [], []
    if not a["straight_bitwise"]:
        failures.append("(a) the straight-line kernel differs from the ELLPACK kernel")
    if not a["straight_ran"]:
        problems.append("(a) no straight-line kernel (no C compiler, or MESG_ENGINE=ellpack): "
                        "the engine rows are the ELLPACK kernel's")
    if system.adc_step != 0.0:
        problems.append("the interconnection assumes an ideal ADC (no quantisation)")
    if a["saturated_samples"] or a["lost_at"] >= 0:
        problems.append(f"(a) the small case saturated the DAC in {a['saturated_samples']} "
                        "samples or lost the rotor; it must stay linear")
    if not b["saturated_samples"]:
        problems.append(f"(b) the large case did not saturate the DAC in {b['steps']} "
                        "samples; nothing nonlinear was compared (use more --inter-steps)")
    if b["lost_at"] >= 0:
        problems.append(f"(b) the rotor was lost at sample {b['lost_at']}; the "
                        "interconnection has no ADC range, so the runs cannot agree")
    if c["saturated_samples"] or c["lost"]:
        problems.append("(c) a batch member saturated or lost the rotor")
    print(f"(a) outputs: max |forced_response - engine| = {a['max_rel_diff']:.1e} of the "
          f"output's scale (worst {a['worst_output']}; limit {AGREE_TOL:g}); DAC saturated "
          f"in {a['saturated_samples']} of {a['steps']} samples")
    print(f"(b) outputs: max |interconnection - engine| = {b['max_rel_diff']:.1e} of the "
          f"output's scale (worst {b['worst_output']}; limit {AGREE_TOL:g}); DAC saturated "
          f"in {b['saturated_samples']} of {b['steps']} samples")
    print(f"(c) batch equals the {c['batch']} single runs bitwise: "
          f"{c['batch_equals_sequential']}; simulate_batch equals them: "
          f"{c['simulate_batch_equals_batch']}; the single-run, ELLPACK and one-thread "
          f"batches equal it: {c['engines_equal']}")
    if not c["engines_equal"]:
        failures.append("FAIL (c): the lane-block batch differs from the single-run, "
                        "ELLPACK or one-thread batch")
    for part, r in (("a", a), ("b", b)):
        if not r["max_rel_diff"] <= AGREE_TOL:
            failures.append(f"FAIL ({part}): outputs differ by {r['max_rel_diff']:.2e} of the "
                            f"scale in {r['worst_output']} (limit {AGREE_TOL:g})")
    if not (c["batch_equals_sequential"] and c["simulate_batch_equals_batch"]):
        failures.append("FAIL (c): the batch differs from the single runs")
    for line in problems:
        print(f"SETUP {line}")
    for line in failures:
        print(line)
    if not failures and not problems:
        met = [name for name, ratio, target in targets if ratio >= target]
        print(f"OK: outputs agree; speed targets met: {len(met)} of {len(targets)}")

    if args.json:
        payload = {"benchmark": "digital engine vs control.forced_response and "
                                "control.input_output_response",
                   "limits": {"agreement": AGREE_TOL, "forced_response_ratio": FORCED_TARGET,
                              "interconnection_ratio": INTERCONNECT_TARGET},
                   "repeats": REPEATS, "prime_mb": args.prime_mb, "load_average_start": load,
                   "environment": environment(),
                   "forced_response": a, "interconnection": b, "batch": c, "scaling": grow,
                   "targets_met": {name: ratio >= target for name, ratio, target in targets},
                   "failures": failures, "problems": problems,
                   "ok": not failures and not problems}
        write_json(args.json, payload)
    if failures:
        return 1
    return 2 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
