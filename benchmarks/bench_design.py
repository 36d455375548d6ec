"""Benchmark: designing and verifying a gyro (``mesg params``), a robustness box search,
and mesg's per-vertex DSP stability check against the same loop built in python-control.

Usage::

    python benchmarks/bench_design.py [--repeats N] [--vertices K] [--no-tune] [--json FILE]

(a) For Table 1 and a second gyro (20,000 rpm, Je = 8e-13 kg m^2): the controller design
    (``mesg.design_controller``), the margins at every break point (``all_margins``), the
    whole verification (``verify_design``: DSP and continuous stability, margins, the
    default box, the largest box when it fails) and ``mesg params --format json`` end to
    end (in-process ``mesg.cli.main``, output discarded); best of N after one warm-up.
    With ``--tune`` left on, ``mesg params --tune`` on the second gyro once.
(b) ``box_search`` over the default box (10 dimensions, 1024 vertices) on Table 1's
    design, vertices only and with the default local search (300 evaluations), per
    evaluation of the stability measure (counted); best of N.
(c) The per-vertex check: ``mesg.robustness.worst_damping(loop, "digital")`` (build the
    DSP loop, eigenvalues, smallest damping ratio) against the same sampled loop built
    independently in python-control (the plant with ``c2d(..., 'zoh')`` split at the
    computation delay, Gc and D with ``sample_system(..., 'bilinear', prewarp)``,
    ``interconnect``; ``python_control_loop`` of tests/digital/test_digital_python_control.py)
    and ``control.poles``, at K vertices of the default box; the two damping ratios must
    agree. Ratio = python-control time / mesg time.

Exit status 1 when the two per-vertex checks disagree (damping ratios more than 1e-6
apart, or a different stable/unstable verdict); see benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

# One BLAS thread, as the mesg command line has (mesg/__init__.py), for both tools: set
# before numpy loads. With OpenBLAS's default threads on 2 cores the per-vertex check
# measured ~55 ms instead of ~1.3 ms (its small solves wake the threads every call).
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import control  # noqa: E402
import numpy as np  # noqa: E402
from _common import environment, write_json  # noqa: E402

import mesg  # noqa: E402
import mesg.robustness as robustness  # noqa: E402
from mesg.cli import main as mesg_main  # noqa: E402
from mesg.digital.model import DigitalOptions, digital_loop  # noqa: E402
from mesg.loop import Loop  # noqa: E402
from mesg.margins import all_margins  # noqa: E402
from mesg.params import params_from_mapping  # noqa: E402
from mesg.robustness import DEFAULT_BOX, box_loop, box_search, worst_damping  # noqa: E402
from mesg.verification import verification_options, verify_design  # noqa: E402

_TESTS = Path(__file__).resolve().parent.parent / "tests"
sys.path[:0] = [str(_TESTS), str(_TESTS / "digital")]  # the test helpers import support.*
from test_digital_python_control import python_control_loop  # noqa: E402

GYROS = {"Table 1": {}, "20000 rpm, Je 8e-13": {"rotor": {"spin_rpm": 20000, "Je": 8.0e-13}}}
AGREE_TOL = 1e-6


def best(fn, repeats: int, warmup: int = 1):
    """(best wall time, all times, last result) of ``repeats`` calls after ``warmup``."""
    result = None
    for _ in range(warmup):
        result = fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), times, result


def quiet_main(argv: list[str]) -> int:
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        return mesg_main(argv)


def toml_of(mapping: dict) -> str:
    return "".join(f"[{section}]\n" + "".join(f"{k} = {v!r}\n" for k, v in body.items())
                   for section, body in mapping.items())


def bench_params(name: str, mapping: dict, folder: str, repeats: int) -> dict:
    params = params_from_mapping(mapping)
    t_design, design_times, design = best(lambda: mesg.design_controller(params), repeats)
    loop = Loop.build(params, verification_options(), design=design)
    t_margins, _, _ = best(lambda: all_margins(loop), repeats)
    t_verify, verify_times, verification = best(lambda: verify_design(params, design),
                                                repeats)
    argv = ["params", "--format", "json"]
    if mapping:
        path = os.path.join(folder, "gyro.toml")
        Path(path).write_text(toml_of(mapping), encoding="utf-8")
        argv += ["--params", path]
    t_cli, cli_times, status = best(lambda: quiet_main(argv), repeats)
    box = verification.box
    return {"gyro": name, "parameters": mapping, "design_s": t_design,
            "margins_s": t_margins, "verify_s": t_verify, "verify_times_s": verify_times,
            "cli_s": t_cli, "cli_times_s": cli_times, "cli_status": status,
            "design_times_s": design_times, "meets_specs": verification.meets_specs,
            "failures": list(verification.failures),
            "box_vertices": None if box is None else box.vertices,
            "box_unstable": None if box is None else box.unstable_vertices,
            "largest_box_scale": verification.largest_box_scale, "argv": argv}


def bench_tune(mapping: dict, folder: str) -> dict:
    path = os.path.join(folder, "tune.toml")
    Path(path).write_text(toml_of(mapping), encoding="utf-8")
    argv = ["params", "--params", path, "--tune", "--format", "json"]
    t0 = time.perf_counter()
    status = quiet_main(argv)
    return {"argv": argv, "cli_s": time.perf_counter() - t0, "cli_status": status}


class Counting:
    """Counts the calls of :func:`mesg.robustness.worst_damping` while active."""

    def __init__(self):
        self.calls = 0

    def __enter__(self):
        def counted(*args, **kwargs):
            self.calls += 1
            return worst_damping(*args, **kwargs)

        robustness.worst_damping = counted
        return self

    def __exit__(self, *exc):
        robustness.worst_damping = worst_damping


def bench_box(repeats: int) -> dict:
    nominal = mesg.load_params()
    options = verification_options()
    design = mesg.design_controller(nominal)
    out = {"box": DEFAULT_BOX.describe(), "dimensions": len(DEFAULT_BOX.ranges)}
    for label, budget in (("vertices", 0), ("search", 300)):
        with Counting() as counter:
            t, times, result = best(lambda b=budget: box_search(nominal, design, options,
                                                                DEFAULT_BOX, "digital", None,
                                                                b), repeats, warmup=0)
        evaluations = counter.calls // repeats
        out[label] = {"local_evaluations": budget, "s": t, "times_s": times,
                      "evaluations": evaluations, "per_evaluation_s": t / evaluations,
                      "vertices": result.vertices, "unstable_vertices": result.unstable_vertices,
                      "worst_vertex_damping": result.worst_vertex_damping,
                      "worst_damping": result.worst_damping, "stable": result.stable}
    return out


def _damping(z: np.ndarray, period: float) -> float:
    z = z[np.abs(z) > 1e-300]
    s = np.log(z.astype(complex)) / period
    return float(np.min(-s.real / np.abs(s)))


def bench_vertex(count: int, repeats: int) -> dict:
    nominal = mesg.load_params()
    options = verification_options()
    design = mesg.design_controller(nominal)
    rng = np.random.default_rng(16)
    bounds = DEFAULT_BOX.log_bounds()
    picks = rng.integers(0, 2, size=(count, len(DEFAULT_BOX.ranges)))
    loops = [box_loop(DEFAULT_BOX, bounds[np.arange(len(bounds)), p], nominal, design, options)
             for p in picks]
    period = nominal.electronics.sample_period_s
    dsp = DigitalOptions()

    def ours():
        return [worst_damping(loop, "digital") for loop in loops]

    def theirs():
        return [_damping(control.poles(python_control_loop(loop)), period) for loop in loops]

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_mesg, mesg_times, z_mesg = best(ours, repeats)
        t_ctrl, ctrl_times, z_ctrl = best(theirs, repeats)
        # where the time goes: building the sampled model, then its eigenvalues
        t_mesg_build, _, built = best(lambda: [digital_loop(loop, dsp).linear()
                                               for loop in loops], repeats)
        t_mesg_eig, _, _ = best(lambda: [np.linalg.eigvals(m.A) for m in built], repeats)
        t_ctrl_build, _, systems = best(lambda: [python_control_loop(loop) for loop in loops],
                                        repeats)
        t_ctrl_eig, _, _ = best(lambda: [control.poles(s) for s in systems], repeats)
    z_mesg, z_ctrl = np.array(z_mesg), np.array(z_ctrl)
    return {"vertices": count, "states": int(built[0].A.shape[0]),
            "mesg_s": t_mesg / count, "control_s": t_ctrl / count, "ratio": t_ctrl / t_mesg,
            "mesg_build_s": t_mesg_build / count, "mesg_eig_s": t_mesg_eig / count,
            "control_build_s": t_ctrl_build / count, "control_poles_s": t_ctrl_eig / count,
            "mesg_times_s": mesg_times, "control_times_s": ctrl_times,
            "max_damping_difference": float(np.max(np.abs(z_mesg - z_ctrl))),
            "verdicts_agree": bool(np.all((z_mesg > 0) == (z_ctrl > 0))),
            "unstable_vertices": int(np.sum(z_mesg <= 0)),
            "damping_range": [float(z_mesg.min()), float(z_mesg.max())]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3,
                        help="timed calls per figure after one warm-up (best is kept; "
                             "default 3; the box search runs --repeats times, no warm-up)")
    parser.add_argument("--vertices", type=int, default=32,
                        help="box vertices in the per-vertex comparison (default 32)")
    parser.add_argument("--no-tune", action="store_true", help="skip mesg params --tune")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.vertices < 1:
        parser.error("--repeats and --vertices must be >= 1")

    warnings.simplefilter("ignore", mesg.errors.MesgWarning)
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory() as folder:
        gyros = [bench_params(name, mapping, folder, args.repeats)
                 for name, mapping in GYROS.items()]
        tune = None if args.no_tune else bench_tune(GYROS["20000 rpm, Je 8e-13"], folder)
    box = bench_box(args.repeats)
    vertex = bench_vertex(args.vertices, args.repeats)
    load_end = os.getloadavg()

    print(f"{os.cpu_count()} CPUs, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
          f"; load average {load_start[0]:.2f} at the start, "
          f"{load_end[0]:.2f} at the end; best of {args.repeats}")
    print("(a) mesg params: design and verification on the DSP loop (inner, damped D)")
    header = (f"  {'gyro':<20} {'design s':>9} {'margins s':>9} {'verify s':>9} "
              f"{'mesg params s':>13}  verdict")
    print(header)
    for g in gyros:
        verdict = "meets specs" if g["meets_specs"] else f"no ({len(g['failures'])} failures)"
        print(f"  {g['gyro']:<20} {g['design_s']:>9.4f} {g['margins_s']:>9.3f} "
              f"{g['verify_s']:>9.3f} {g['cli_s']:>13.3f}  {verdict}, exit {g['cli_status']}; "
              f"box {g['box_unstable']}/{g['box_vertices']} unstable")
    if tune is not None:
        print(f"  mesg params --tune on the second gyro: {tune['cli_s']:.2f} s (one run), "
              f"exit {tune['cli_status']}")
    print(f"(b) box_search, default box ({box['dimensions']} dimensions), Table 1")
    for label in ("vertices", "search"):
        b = box[label]
        print(f"  {label:<8} local {b['local_evaluations']:>3}: {b['s']:.3f} s, "
              f"{b['evaluations']} evaluations, {1e3 * b['per_evaluation_s']:.2f} ms each; "
              f"{b['unstable_vertices']} of {b['vertices']} vertices unstable, worst damping "
              f"{b['worst_damping']:.4f}")
    v = vertex
    print(f"(c) per-vertex DSP stability check, {v['vertices']} vertices of the default box, "
          f"{v['states']} states")
    print(f"  mesg worst_damping          {1e3 * v['mesg_s']:8.3f} ms  (build "
          f"{1e3 * v['mesg_build_s']:.3f}, eigvals {1e3 * v['mesg_eig_s']:.3f})")
    print(f"  python-control c2d + poles  {1e3 * v['control_s']:8.3f} ms  (build "
          f"{1e3 * v['control_build_s']:.3f}, poles {1e3 * v['control_poles_s']:.3f})")
    print(f"  ratio python-control / mesg {v['ratio']:8.1f}x; damping ratios agree to "
          f"{v['max_damping_difference']:.1e}, verdicts agree: {v['verdicts_agree']}")
    print(f"  the default box's 1024 vertices at python-control's rate: "
          f"{1024 * v['control_s']:.1f} s (mesg: {box['vertices']['s']:.2f} s)")

    failures = []
    if v["max_damping_difference"] > AGREE_TOL or not v["verdicts_agree"]:
        failures.append(f"FAIL agreement: damping ratios differ by "
                        f"{v['max_damping_difference']:.2e} (limit {AGREE_TOL:g}); verdicts "
                        f"agree: {v['verdicts_agree']}")
    for line in failures:
        print(line)
    if not failures:
        print("OK: mesg's and python-control's per-vertex checks agree")
    if args.json:
        payload = {"benchmark": "design, verification and robustness cost",
                   "repeats": args.repeats, "load_average": [load_start, load_end],
                   "environment": environment(), "params": gyros, "tune": tune,
                   "box_search": box, "per_vertex": vertex, "failures": failures,
                   "ok": not failures}
        write_json(args.json, payload)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
