"""Benchmark: mesg's exact closed-loop FRF against python-control's frequency_response.

Usage::

    python benchmarks/bench_frf.py [--points N] [--samples K] [--json FILE]

For the full loop on Table 1 (rigid-body and paper formulations) this times
``mesg.closed_loop_frf`` (after one warm-up call, best of 5) and
``control.frequency_response`` of the same closed loop as a ``control.StateSpace``
(``mesg.loop.statespace.loop_statespace``, diagonally balanced with
``scipy.linalg.matrix_balance`` first, best of 3) on N log-spaced frequencies from
0.1 Hz to 10 kHz, then measures both against the 50-digit mpmath reference of
``tests/support/mp_reference.py`` at K of those frequencies. An entry's error
counts relative to the larger of its magnitude and its componentwise (Skeel)
rounding bound in the block equations (``solution_scale``): a decoupled residue is
a sum of terms of its column's size.

Exit status 1 when mesg's error exceeds 1e-12 relative (1e-13 of the column maximum
for floor entries) or when the speed ratio is below 50; see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import control
import numba
import numpy as np
import scipy
import scipy.linalg
from _common import environment, prime_memory, write_json

import mesg
from mesg.loop.statespace import loop_statespace, to_control
from mesg.lti import StateSpaceBlock

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from support.mp_reference import (  # noqa: E402
    masked_errors,
    mp_closed_loop,
    mp_outer,
    rounding_scale,
    solution_scale,
    to_numpy,
)

F_MIN_HZ, F_MAX_HZ = 0.1, 1.0e4
REL_TOL, FLOOR_TOL = 1e-12, 1e-13
RATIO_TARGET, RATIO_AIM = 50.0, 100.0
MESG_REPEATS, CONTROL_REPEATS = 20, 3  # mesg calls take ~10 ms: more repeats steady the best
FORMULATIONS = ("rigid-body", "paper")


def timed(fn, repeats: int):
    """(wall times of ``repeats`` calls, result of the last call)."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return times, result


def balanced(model: StateSpaceBlock) -> StateSpaceBlock:
    """Diagonal similarity T^-1 A T from scipy.linalg.matrix_balance, B and C with it."""
    _, (scale, _) = scipy.linalg.matrix_balance(model.A, permute=False, separate=True)
    return StateSpaceBlock(model.A * scale[None, :] / scale[:, None],
                           model.B / scale[:, None], model.C * scale[None, :], model.D,
                           model.inputs, model.outputs, model.states)


def run_one(formulation: str, points: int, samples: int, warmup: int = 3) -> dict:
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("full", formulation))
    f = np.geomspace(F_MIN_HZ, F_MAX_HZ, points)
    omega = 2 * np.pi * f

    for _ in range(warmup):  # JIT load or compile, thread pool
        mesg.closed_loop_frf(loop, f)
    mesg_times, frf = timed(lambda: mesg.closed_loop_frf(loop, f), MESG_REPEATS)
    ours = frf.data

    model = loop_statespace(loop)
    sys_ctrl = to_control(balanced(model))
    control_times, resp = timed(lambda: control.frequency_response(sys_ctrl, omega),
                                CONTROL_REPEATS)
    t_mesg, t_ctrl = min(mesg_times), min(control_times)
    theirs = np.moveaxis(np.asarray(resp.complex), -1, 0)  # (n, out, in)
    if theirs.shape != ours.shape:
        raise RuntimeError(f"python-control returned shape {theirs.shape}, mesg {ours.shape}")

    index = np.unique(np.round(np.linspace(0, points - 1, min(samples, points))).astype(int))
    ref = np.array([to_numpy(mp_closed_loop(loop, f[i])) for i in index])
    outer = np.array([to_numpy(mp_outer(loop, f[i])) for i in index])
    scale = np.maximum(rounding_scale(ref, outer),
                       np.array([solution_scale(loop, f[i]) for i in index]))
    mesg_rel, mesg_floor = masked_errors(ours[index], ref, scale=scale)
    ctrl_rel, ctrl_floor = masked_errors(theirs[index], ref, scale=scale)
    worst = int(index[np.argmax([masked_errors(ours[i], ref[k], scale=scale[k])[0]
                                 for k, i in enumerate(index)])])
    return {
        "formulation": formulation, "configuration": "full", "outer": loop.options.outer.value,
        "points": points, "f_min_hz": F_MIN_HZ, "f_max_hz": F_MAX_HZ,
        "states": len(model.states), "samples": int(index.size),
        "mesg_s": t_mesg, "control_s": t_ctrl, "ratio": t_ctrl / t_mesg,
        "mesg_times_s": mesg_times, "control_times_s": control_times,
        "mesg_rel_err": mesg_rel, "mesg_floor_err": mesg_floor,
        "mesg_worst_hz": float(f[worst]),
        "control_rel_err": ctrl_rel, "control_floor_err": ctrl_floor,
    }





def threshold_table() -> list[dict]:
    """The FRF's routes against the points, warm (best of 5 x 20 calls each): the vector
    C kernel on one thread and split between threads (what
    ``mesg.loop.frf.VECTOR_THREADS_MIN_POINTS`` is set from), and the numba kernel's
    serial and parallel drivers (``PARALLEL_MIN_POINTS``; below 4096 points the serial
    one was the route when issue 11 was filed); then, at 1e5 points, a reused ``out=``
    buffer against a fresh one and one requested path against all 24."""
    import timeit

    import mesg.loop.frf as frf

    loop = mesg.Loop.build(mesg.load_params())
    rows = []
    keep = frf.PARALLEL_MIN_POINTS, frf.VECTOR_THREADS_MIN_POINTS
    engine = os.environ.get("MESG_ENGINE")

    def best(f) -> float:
        mesg.closed_loop_frf(loop, f)
        return min(timeit.repeat(lambda: mesg.closed_loop_frf(loop, f), number=20,
                                 repeat=5)) / 20

    try:
        for n in (16, 32, 64, 128, 256, 1024, 4096, 16384):
            f = np.geomspace(F_MIN_HZ, F_MAX_HZ, n)
            row = {"points": n}
            for key, vector_threshold in (("vector_serial_s", 10**12),
                                          ("vector_threads_s", 1)):
                frf.VECTOR_THREADS_MIN_POINTS = vector_threshold
                row[key] = best(f)
            os.environ["MESG_ENGINE"] = "ellpack"  # the numba kernel
            for key, threshold in (("numba_serial_s", 10**12), ("numba_parallel_s", 1)):
                frf.PARALLEL_MIN_POINTS = threshold
                row[key] = best(f)
            _restore(engine)
            row["route_s"] = min(row["vector_serial_s"], row["vector_threads_s"])
            row["over_numba_serial"] = row["numba_serial_s"] / row["route_s"]
            rows.append(row)
    finally:
        frf.PARALLEL_MIN_POINTS, frf.VECTOR_THREADS_MIN_POINTS = keep
        _restore(engine)
    f = np.geomspace(F_MIN_HZ, F_MAX_HZ, 100_000)
    buffer = np.empty((f.size, 6, 4), complex)
    fresh = min(timeit.repeat(lambda: mesg.closed_loop_frf(loop, f), number=5, repeat=3)) / 5
    reused = min(timeit.repeat(lambda: mesg.closed_loop_frf(loop, f, out=buffer), number=5,
                               repeat=3)) / 5
    one = min(timeit.repeat(lambda: mesg.closed_loop_frf(
        loop, f, inputs=["excite_x"], outputs=["pos_y"]), number=5, repeat=3)) / 5
    rate = min(timeit.repeat(lambda: mesg.closed_loop_frf(
        loop, f, inputs=["rate_x"], outputs=["rate_out_y"]), number=5, repeat=3)) / 5
    rows.append({"points": f.size, "fresh_s": fresh, "out_buffer_s": reused,
                 "one_path_s": one, "one_rate_path_s": rate})
    return rows


def _restore(engine: str | None) -> None:
    if engine is None:
        os.environ.pop("MESG_ENGINE", None)
    else:
        os.environ["MESG_ENGINE"] = engine


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--threshold", action="store_true",
                        help="only measure the routes against the points (what "
                             "VECTOR_THREADS_MIN_POINTS and PARALLEL_MIN_POINTS are set "
                             "from), the out= buffer and one requested path against all 24")
    parser.add_argument("--points", type=int, default=100_000,
                        help="number of log-spaced frequencies (default 100000)")
    parser.add_argument("--samples", type=int, default=40,
                        help="frequencies checked against mpmath (default 40)")
    parser.add_argument("--warmup", type=int, default=1,
                        help="untimed mesg calls before timing (default 1)")
    parser.add_argument("--prime-mb", type=int, default=512,
                        help="memory to touch once before timing, MB (default 512; 0 = off)")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if args.threshold:
        import mesg.loop.frf as frf

        warnings.simplefilter("ignore", mesg.errors.MesgWarning)
        rows = threshold_table()
        print(f"compiled FRF, full loop, Table 1, warm; {numba.get_num_threads()} threads; "
              f"VECTOR_THREADS_MIN_POINTS = {frf.VECTOR_THREADS_MIN_POINTS}, "
              f"PARALLEL_MIN_POINTS = {frf.PARALLEL_MIN_POINTS} (numba)")
        print(f"{'points':>7} {'C 1 thread':>11} {'C threads':>10} {'numba 1':>9} "
              f"{'numba par':>10} {'best C / numba 1':>17}   (ms per call)")
        for row in rows[:-1]:
            print(f"{row['points']:>7} {1e3 * row['vector_serial_s']:>11.4f} "
                  f"{1e3 * row['vector_threads_s']:>10.4f} {1e3 * row['numba_serial_s']:>9.4f} "
                  f"{1e3 * row['numba_parallel_s']:>10.4f} {row['over_numba_serial']:>16.2f}x")
        last = rows[-1]
        print(f"{last['points']} points: a fresh result {1e3 * last['fresh_s']:.2f} ms, "
              f"a reused out= buffer {1e3 * last['out_buffer_s']:.2f} ms; one path "
              f"(excite_x -> pos_y) {1e3 * last['one_path_s']:.2f} ms, one rate path "
              f"(rate_x -> rate_out_y, through O) {1e3 * last['one_rate_path_s']:.2f} ms")
        if args.json:
            write_json(args.json, {"threshold": rows, "environment": environment()})
        return 0
    if args.points < 2 or args.samples < 1 or args.warmup < 1:
        parser.error("--points must be >= 2, --samples and --warmup >= 1")

    warnings.simplefilter("ignore", mesg.errors.MesgWarning)
    prime_s = prime_memory(args.prime_mb)
    results = [run_one(form, args.points, args.samples, args.warmup) for form in FORMULATIONS]
    from mesg.loop import frf_vector

    route = ("the vector C kernel (mesg.loop.frf_vector)" if frf_vector.kernel() is not None
             else "the numba kernel (no C compiler, or MESG_ENGINE=ellpack)")

    print(f"full loop, Table 1, {args.points} log-spaced points "
          f"{F_MIN_HZ:g} Hz - {F_MAX_HZ:g} Hz; errors vs mpmath (50 digits) at "
          f"{results[0]['samples']} of them; {os.cpu_count()} CPUs, "
          f"{numba.get_num_threads()} threads; primed {args.prime_mb} MB in "
          f"{prime_s:.2f} s; mesg's route: {route}")
    header = (f"{'formulation':<11} {'points':>7} {'mesg s':>9} {'control s':>9} {'ratio':>7}"
              f"  {'mesg rel':>8} {'floor':>8}  {'control rel':>11} {'floor':>8}")
    print(header)
    print("-" * len(header))
    for r in results:
        print(f"{r['formulation']:<11} {r['points']:>7} {r['mesg_s']:>9.4f} "
              f"{r['control_s']:>9.4f} {r['ratio']:>7.1f}  {r['mesg_rel_err']:>8.1e} "
              f"{r['mesg_floor_err']:>8.1e}  {r['control_rel_err']:>11.1e} "
              f"{r['control_floor_err']:>8.1e}")
    print("rel: max relative error of entries above 1e-9 of their input column's maximum,"
          " over the larger of the entry and its Skeel rounding bound; floor: max error"
          " of the others, in units of that maximum.")

    failures = []
    for r in results:
        name = r["formulation"]
        if r["mesg_rel_err"] > REL_TOL or r["mesg_floor_err"] > FLOOR_TOL:
            failures.append(f"FAIL accuracy ({name}): mesg relative error "
                            f"{r['mesg_rel_err']:.2e} (limit {REL_TOL:g}), floor error "
                            f"{r['mesg_floor_err']:.2e} (limit {FLOOR_TOL:g}); worst at "
                            f"{r['mesg_worst_hz']:.4g} Hz")
        if r["ratio"] < RATIO_TARGET:
            failures.append(f"FAIL speed ({name}): python-control/mesg = {r['ratio']:.1f}, "
                            f"below the target {RATIO_TARGET:g}")
        elif r["ratio"] < RATIO_AIM:
            print(f"note ({name}): ratio {r['ratio']:.1f} meets the target "
                  f"{RATIO_TARGET:g} but not the aim {RATIO_AIM:g}")
    for line in failures:
        print(line)
    if not failures:
        print("OK: mesg within accuracy limits and at least "
              f"{RATIO_TARGET:g}x faster than python-control")

    if args.json:
        payload = {"benchmark": "closed_loop_frf vs control.frequency_response",
                   "limits": {"rel": REL_TOL, "floor": FLOOR_TOL, "ratio": RATIO_TARGET},
                   "repeats": {"mesg": MESG_REPEATS, "control": CONTROL_REPEATS},
                   "warmup_calls": args.warmup, "prime_mb": args.prime_mb, "route": route,
                   "environment": environment(), "results": results,
                   "failures": failures, "ok": not failures}
        write_json(args.json, payload)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
