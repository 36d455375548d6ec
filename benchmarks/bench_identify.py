"""Joint grey-box identification on virtual sweeps: wall time, iterations, scaling.

Issue 12's benchmark. A gyro that is not Table 1 (Je 9e-13 kg m^2, C 3e-11 N m s/rad,
spin 1.5e4 rpm, Kn 4e-6 N m/rad) is swept by mesg's virtual analyzer (``run_preset``,
the 20 kHz time-domain loop) in three tests, inner-verify, outer-verify and the closed
loop at k = 1, 2 Hz - 1 kHz, noiseless and with white pick-off noise of 1e-5 V/sqrt(Hz)
(seeded); the DSP was designed from a nominal set 3-5 % off; every point settles at
least 1 s (see SETTLE_MIN_S). The sweeps are made once (their time is reported, not
counted). Then ``mesg.ident.identify`` fits Je, C, H, lam
and Kn of all three files at once from a start 20-30 % off:

* wall time (best of ``--repeats``), with one start (``FitSettings(random_starts=0,
  data_starts=False)``) and with the default settings (the given start, the data starts
  and 2 random starts); the solver's evaluations per start, the model evaluations in all
  (the Jacobians' included), wall time per model evaluation, the largest relative error
  of the estimates and, with noise, the 95 % intervals' relative half-widths;
* how the cost grows: 21, 51, 101 points per sweep (3 files, 5 parameters), 1, 2, 3
  files (closed-loop; + inner-verify; + outer-verify), 3, 5, 9 free parameters (Je H Kn;
  Je C H lam Kn; per axis Je_x Je_y C_x C_y H lam_x lam_y Kn_x Kn_y), with the exponent
  of a power law fitted to each;
* the alternative: the same ``scipy.optimize.least_squares`` call on the same weighted
  residuals (``Experiment.residuals``) with the model computed by python-control's
  ``frequency_response`` of the digital loop's linear state space (the same z-domain
  model; its DSP built by mesg, as anyone would have to), of the continuous loop's state
  space (``loop_statespace(loop)`` as a ``control.ss``: what a MATLAB user with
  ``ss``/``freqresp``/``lsqnonlin`` would write, the wrong domain for a 20 kHz DSP; both
  diagonally balanced first, as MATLAB's freqresp does and slycot's tb05ad does not), and
  mesg's own two models (z-domain, continuous) in the same bare call: per evaluation
  and per fit, one run each;
* a cProfile of one identification, broken down by stage.

    python benchmarks/bench_identify.py [--repeats 3] [--quick] [--json FILE]

Not a test: nothing is asserted. Exit status 0. One BLAS thread (OPENBLAS_NUM_THREADS=1
unless set).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import os
import pstats
import time
import warnings
from dataclasses import replace

# One BLAS thread, as the mesg command line has, set before numpy loads: the fit's small
# matrix functions (the plant's expm, 6-18 states) wake OpenBLAS's threads on every call,
# and with the other core busy a bare fit measured 4.1 s instead of 1.45 s.
for _variable in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import numpy as np  # noqa: E402
from _common import environment  # noqa: E402

from mesg.bench.analyzer import SweepSettings  # noqa: E402
from mesg.bench.procedures import run_preset  # noqa: E402
from mesg.blocks.controller import design_controller  # noqa: E402
from mesg.digital.model import W_COLUMNS, DigitalOptions, digital_loop  # noqa: E402
from mesg.errors import MesgError, MesgWarning  # noqa: E402
from mesg.ident.experiments import experiment_from_sweep  # noqa: E402
from mesg.ident.greybox import FitSettings, IdentificationError, identify  # noqa: E402
from mesg.ident.parameters import apply, parameter, start_value  # noqa: E402
from mesg.io.atomic import write_atomic  # noqa: E402
from mesg.loop import Loop  # noqa: E402
from mesg.loop.config import INPUTS, OUTPUTS  # noqa: E402
from mesg.loop.frf import closed_loop_frf  # noqa: E402
from mesg.params import load_params  # noqa: E402

TESTS = (("closed-loop", 1.0), ("inner-verify", None), ("outer-verify", None))
NAMES = {3: ("Je", "H", "Kn"), 5: ("Je", "C", "H", "lam", "Kn"),
         9: ("Je_x", "Je_y", "C_x", "C_y", "H", "lam_x", "lam_y", "Kn_x", "Kn_y")}
NOISE = DigitalOptions(noise_v_per_rthz=1e-5)
ONE_START = FitSettings(random_starts=0, data_starts=False)
BAND_HZ = (2.0, 1000.0)
#: Settle at least this long on each point: with the presets' 0.2 s the 21-point
#: outer-verify sweep leaves transients of 1e-1 at the rate_out notch near 400 Hz and
#: identify refuses it ("does not describe"); 1 s brings them to ~3e-4.
SETTLE_MIN_S = 1.0


def gyro():
    """(true plant, nominal set 3-5 % off, the DSP's design from the nominal)."""
    p = load_params()
    r = p.rotor
    spin_rpm = 1.5e4
    w = spin_rpm * 2 * math.pi / 60
    true = replace(p, rotor=replace(r, Je=(9.0e-13, 9.0e-13), spin_rpm=spin_rpm, H=r.Jz * w,
                                    C=(3.0e-11, 3.0e-11), lam=(3.0e-11 * w, 3.0e-11 * w)),
                   electronics=replace(p.electronics, Kn=(4.0e-6, 4.0e-6)))
    nominal = apply(true, ("Je", "C", "H", "lam", "Kn"),
                    np.log([1.04, 0.96, 0.97, 1.05, 1.03]))
    return true, nominal, design_controller(nominal)


def start_for(true, names, seed=7):
    """``true`` with each named parameter 20-30 % above or below (seeded)."""
    rng = np.random.default_rng(seed)
    factors = 1 + rng.choice([-1.0, 1.0], len(names)) * rng.uniform(0.2, 0.3, len(names))
    return apply(true, names, np.log(factors))


def make_sweeps(loop, points, noisy, seed=11):
    """One experiment per test of TESTS (in that order) and the time the sweeps took."""
    settings = SweepSettings(*BAND_HZ, points=points, settle_min_s=SETTLE_MIN_S)
    experiments, t0 = [], time.perf_counter()
    for k, (test, ratio) in enumerate(TESTS):
        _, sweep = run_preset(loop, test, settings, stiffness_comp=ratio,
                              options=NOISE if noisy else None,
                              rng=np.random.default_rng(seed + k) if noisy else None)
        experiments.append(experiment_from_sweep(sweep, test, stiffness_comp=ratio))
    return experiments, time.perf_counter() - t0, sweep.simulated_s


def fit(experiments, start, nominal, design, names, settings, repeats):
    """(best wall time, all, Identification or the error's message)."""
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        try:
            result = identify(experiments, start, nominal=nominal, design=design,
                              names=names, settings=settings)
        except IdentificationError as error:
            result = f"{type(error).__name__}: {error}"
        times.append(time.perf_counter() - t0)
    return min(times), times, result


def summary(result, wall, true):
    """A row of the results for an Identification (or a refusal)."""
    if isinstance(result, str):
        return {"wall_s": wall, "refused": result}
    truth = np.array([start_value(true, n) for n in result.names])
    return {"wall_s": wall, "evaluations": result.evaluations,
            "per_start": [s.evaluations for s in result.starts],
            "start_labels": [s.label for s in result.starts],
            "ms_per_evaluation": 1e3 * wall / result.evaluations,
            "max_rel_error": float(np.max(np.abs(result.values / truth - 1))),
            "rel_half_width": ((result.upper - result.lower) / 2 / result.values).tolist(),
            "truth_inside": bool(np.all((result.lower <= truth) & (truth <= result.upper))),
            "reduced_chi2": result.reduced_chi2, "points": sum(e.points
                                                               for e in result.experiments)}


def power_law(x, y):
    """Exponent a of y ~ x^a (least squares in log-log)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


# ---- the alternative: a bare least_squares on the same residuals, other models ----


def model_mesg(e, loop):
    return e.model(loop.plant, loop.nominal, loop.design)


def _columns(e):
    j = INPUTS.index(e.paths[0][0])
    assert all(i == e.paths[0][0] for i, _ in e.paths)
    return j, [OUTPUTS.index(o) for _, o in e.paths]


def balanced(A, B, C):
    """A diagonal similarity from scipy.linalg.matrix_balance (slycot's tb05ad, which
    python-control calls, does not balance; MATLAB's freqresp does)."""
    from scipy.linalg import matrix_balance

    _, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return A * scale[None, :] / scale[:, None], B / scale[:, None], C * scale[None, :]


def model_control_digital(e, loop):
    """python-control's frequency_response of the digital loop's linear state space
    (ideal ADC, unsaturated DAC: what digital_frf evaluates), excitation input only (it
    enters at one sample offset, so its B does not depend on z)."""
    import control

    j, rows = _columns(e)
    lin = digital_loop(loop, e.digital).linear()
    (col,) = W_COLUMNS[INPUTS[j]]
    A, B, C = balanced(lin.A, lin.B[:, [col]], lin.C[rows])
    sys = control.ss(A, B, C, lin.D[rows][:, [col]], lin.period_s)
    response = control.frequency_response(sys, 2 * np.pi * e.frequency_hz)
    return np.asarray(response.complex).reshape(len(rows), -1).T


def model_control_continuous(e, loop):
    """python-control's frequency_response of the continuous loop's state space."""
    import control

    from mesg.loop.statespace import loop_statespace

    j, rows = _columns(e)
    model = loop_statespace(loop)
    A, B, C = balanced(model.A, model.B[:, [j]], model.C[rows])
    sys = control.ss(A, B, C, model.D[rows][:, [j]])
    response = control.frequency_response(sys, 2 * np.pi * e.frequency_hz)
    return np.asarray(response.complex).reshape(len(rows), -1).T


def model_mesg_continuous(e, loop):
    j, rows = _columns(e)
    frf = closed_loop_frf(loop, e.frequency_hz, inputs=[INPUTS[j]],
                          outputs=[OUTPUTS[r] for r in rows])
    return frf.data[:, :, 0]


ALTERNATIVES = {
    "mesg z-domain (Experiment.model)": model_mesg,
    "python-control, digital loop's state space": model_control_digital,
    "python-control, continuous state space": model_control_continuous,
    "mesg continuous (closed_loop_frf)": model_mesg_continuous,
}


def bare_fit(experiments, start, nominal, design, names, model):
    """scipy's least_squares as identify calls it (trf, bounds, 1e-12 tolerances, at most
    100 evaluations), one start, no covariance or checks; the model is ``model``."""
    from scipy.optimize import least_squares

    size = 2 * sum(e.points for e in experiments)
    calls = [0]

    def residuals(u):
        calls[0] += 1
        plant = apply(start, names, u)
        try:
            with np.errstate(all="ignore"):
                r = np.concatenate([e.residuals(model(e, e.loop(plant, nominal, design)))
                                    for e in experiments])
        except MesgError:
            return np.full(size, 1e150)
        return np.where(np.isfinite(r), r, 1e150)

    lower = np.array([parameter(n).lower for n in names])
    upper = np.array([parameter(n).upper for n in names])
    t0 = time.perf_counter()
    result = least_squares(residuals, np.zeros(len(names)), bounds=(lower, upper),
                           method="trf", x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12,
                           max_nfev=100)
    wall = time.perf_counter() - t0
    return wall, calls[0], result


def compare(experiments, true, start, nominal, design, names, repeats):
    rows = {}
    truth = np.array([start_value(true, n) for n in names])
    reference = [model_mesg(e, e.loop(true, nominal, design)) for e in experiments]
    for label, model in ALTERNATIVES.items():
        loops = [e.loop(true, nominal, design) for e in experiments]
        for e, lp in zip(experiments, loops, strict=True):  # warm-up (numba, imports)
            model(e, lp)
        best = math.inf
        for _ in range(max(5, 3 * repeats)):
            t0 = time.perf_counter()
            values = [model(e, lp) for e, lp in zip(experiments, loops, strict=True)]
            best = min(best, time.perf_counter() - t0)
        agreement = max(float(np.max(np.abs(v / r - 1)))
                        for v, r in zip(values, reference, strict=True))
        wall, calls, result = bare_fit(experiments, start, nominal, design, names, model)
        values = np.array([start_value(apply(start, names, result.x), n) for n in names])
        rows[label] = {"ms_per_evaluation": 1e3 * best, "vs_mesg_z_max_rel": agreement,
                       "fit_wall_s": wall, "fit_evaluations": calls, "nfev": int(result.nfev),
                       "njev": int(result.njev), "status": int(result.status),
                       "cost": float(result.cost),
                       "max_rel_error": float(np.max(np.abs(values / truth - 1)))}
    return rows


# ---- profile -------------------------------------------------------------------------

STAGES = (  # (label, file suffix, function): cumulative times, nested as indented
    ("identify (total)", "ident/greybox.py", "identify"),
    ("  least_squares (the search)", "optimize/_lsq/least_squares.py", "least_squares"),
    ("    its finite-difference Jacobians", "optimize/_numdiff.py", "approx_derivative"),
    ("  covariance Jacobian (central, 2n)", "ident/greybox.py", "jacobian"),
    ("  fits and stability checks", "ident/greybox.py", "_experiment_fits"),
    ("    loop_stability", "mesg/guard.py", "loop_stability"),
    ("model evaluations (digital_frf)", "digital/frf.py", "digital_frf"),
    ("  digital loop construction (digital_loop)", "digital/model.py", "digital_loop"),
    ("    describe(loop) (block description)", "loop/description.py", "describe"),
    ("    the DSP's difference equations (_dsp)", "digital/model.py", "_dsp"),
    ("    the sampled plant (_sampled_plant)", "digital/model.py", "_sampled_plant"),
    ("  LureSystem.linear", "digital/model.py", "linear"),
    ("  z-domain solve (frequency_response_z)", "digital/frf.py", "frequency_response_z"),
    ("    numpy.linalg.solve", "numpy/linalg/_linalg.py", "solve"),
    ("    einsum C X", "numpy/_core/einsumfunc.py", "einsum"),
    ("  require_finite_frf", "mesg/finite.py", "require_finite_frf"),
    ("residuals (Experiment.residuals)", "ident/experiments.py", "residuals"),
)


def profile(experiments, start, nominal, design, names):
    profiler = cProfile.Profile()
    profiler.enable()
    result = identify(experiments, start, nominal=nominal, design=design, names=names,
                      settings=ONE_START)
    profiler.disable()
    stats = pstats.Stats(profiler)
    total = None
    rows = []
    for label, suffix, function in STAGES:
        cum, calls = 0.0, 0
        for (filename, _, name), (_, nc, _, ct, _) in stats.stats.items():
            if name == function and filename.replace(os.sep, "/").endswith(suffix):
                cum, calls = cum + ct, calls + nc
        total = cum if total is None else total
        rows.append({"stage": label, "seconds": cum, "calls": calls,
                     "share": cum / total if total else float("nan")})
    text = io.StringIO()
    pstats.Stats(profiler, stream=text).sort_stats("tottime").print_stats(12)
    return rows, text.getvalue(), result.evaluations


# ---- main ----------------------------------------------------------------------------


def table(rows, columns):
    print("| " + " | ".join(c for c, _ in columns) + " |")
    print("|" + "---|" * len(columns))
    for row in rows:
        print("| " + " | ".join(fmt(row) for _, fmt in columns) + " |")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="best of N fits (default 3)")
    parser.add_argument("--quick", action="store_true",
                        help="only the smallest sizes (21 points), one repeat")
    parser.add_argument("--json", metavar="FILE", help="also write the results (atomic)")
    args = parser.parse_args()
    warnings.simplefilter("ignore", MesgWarning)
    repeats = 1 if args.quick else args.repeats
    sizes = (21,) if args.quick else (21, 51, 101)
    main_points = sizes[-1]
    load = os.getloadavg()
    out = {"environment": environment(), "load_before": load, "repeats": repeats,
           "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
           "quick": args.quick}
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; "
          f"{os.cpu_count()} CPUs; OPENBLAS_NUM_THREADS="
          f"{os.environ.get('OPENBLAS_NUM_THREADS')}; best of {repeats}")
    true, nominal, design = gyro()
    loop = Loop.build(true, nominal=nominal, design=design)
    run_preset(loop, "closed-loop", SweepSettings(10, 100, points=3), stiffness_comp=1.0)

    sweeps = {}
    for points in sizes:
        for noisy in (False, True):
            experiments, wall, simulated = make_sweeps(loop, points, noisy)
            sweeps[points, noisy] = experiments
            print(f"sweeps: 3 x {points} points, {'noisy' if noisy else 'noiseless'}: "
                  f"{wall:.2f} s wall ({3 * simulated:.0f} s simulated), not timed below")
            out.setdefault("sweeps", []).append({"points": points, "noisy": noisy,
                                                 "wall_s": wall, "simulated_s": 3 * simulated})
    five = NAMES[5]
    start5 = start_for(true, five)
    print("start, relative to the truth: " + ", ".join(
        f"{n} {start_value(start5, n) / start_value(true, n) - 1:+.3f}" for n in five))

    # (a) the case: 3 files x main_points, 5 parameters
    print(f"\n(a) joint fit of {', '.join(five)}: 3 files x {main_points} points")
    rows = []
    for noisy in (False, True):
        for label, settings in (("one start", ONE_START), ("default", FitSettings())):
            wall, _, result = fit(sweeps[main_points, noisy], start5, nominal, design, five,
                                  settings, repeats)
            row = {"data": "noisy" if noisy else "noiseless", "settings": label,
                   **summary(result, wall, true)}
            rows.append(row)
    out["main"] = rows
    table(rows, [("data", lambda r: r["data"]), ("settings", lambda r: r["settings"]),
                 ("wall s", lambda r: f"{r['wall_s']:.2f}"),
                 ("evaluations per start", lambda r: str(r.get("per_start", "-"))),
                 ("model evaluations", lambda r: str(r.get("evaluations", "refused"))),
                 ("ms / evaluation", lambda r: f"{r.get('ms_per_evaluation', math.nan):.1f}"),
                 ("max rel. error", lambda r: f"{r.get('max_rel_error', math.nan):.1e}"),
                 ("95 % half-width, rel.", lambda r: ", ".join(
                     f"{x:.1e}" for x in r.get("rel_half_width", [])) if r["data"] == "noisy"
                  else "-"),
                 ("truth inside", lambda r: str(r.get("truth_inside", "-")))])

    # (b) scaling, noiseless, one start
    print("\n(b) how the cost grows (noiseless, one start)")
    scaling = []

    def scale(kind, value, experiments, names):
        start = start5 if names == five else start_for(true, names)
        wall, _, result = fit(experiments, start, nominal, design, names, ONE_START, repeats)
        row = {"kind": kind, "value": value, "files": len(experiments),
               "points_per_sweep": experiments[0].frequency_hz.size,
               "complex_points": sum(e.points for e in experiments), "parameters": len(names),
               **summary(result, wall, true)}
        scaling.append(row)

    for points in sizes:
        scale("points", points, sweeps[points, False], five)
    for files in (1, 2, 3):
        scale("files", files, sweeps[main_points, False][:files], five)
    for n in (3, 5, 9):
        scale("parameters", n, sweeps[main_points, False], NAMES[n])
    out["scaling"] = scaling
    table(scaling, [("varied", lambda r: f"{r['kind']} = {r['value']}"),
                    ("files", lambda r: str(r["files"])),
                    ("points/sweep", lambda r: str(r["points_per_sweep"])),
                    ("complex points", lambda r: str(r["complex_points"])),
                    ("parameters", lambda r: str(r["parameters"])),
                    ("wall s", lambda r: f"{r['wall_s']:.2f}"),
                    ("solver evaluations", lambda r: str(r.get("per_start", "-"))),
                    ("model evaluations", lambda r: str(r.get("evaluations", "refused"))),
                    ("ms / evaluation",
                     lambda r: f"{r.get('ms_per_evaluation', math.nan):.1f}"),
                    ("max rel. error", lambda r: f"{r.get('max_rel_error', math.nan):.1e}")])
    fits = {}
    for kind in ("points", "files", "parameters"):
        chosen = [r for r in scaling if r["kind"] == kind and "evaluations" in r]
        if len(chosen) >= 2:
            x = [r["value"] for r in chosen]
            fits[kind] = {"time": power_law(x, [r["wall_s"] for r in chosen]),
                          "evaluations": power_law(x, [r["evaluations"] for r in chosen]),
                          "per_evaluation": power_law(x, [r["ms_per_evaluation"]
                                                          for r in chosen])}
    if len([r for r in scaling if r["kind"] == "points"]) >= 2:
        chosen = [r for r in scaling if r["kind"] == "points"]
        slope, intercept = np.polyfit([r["complex_points"] for r in chosen],
                                      [r["ms_per_evaluation"] for r in chosen], 1)
        fits["per_evaluation_linear_ms"] = {"fixed": float(intercept),
                                            "per_complex_point": float(slope)}
    out["scaling_fits"] = fits
    for kind, f in fits.items():
        if kind == "per_evaluation_linear_ms":
            print(f"ms per evaluation = {f['fixed']:.2f} + {1e3 * f['per_complex_point']:.2f}"
                  " us x complex points (3 files)")
        else:
            print(f"time ~ {kind}^{f['time']:.2f}  (evaluations ~ ^{f['evaluations']:.2f}, "
                  f"time per evaluation ~ ^{f['per_evaluation']:.2f})")

    # (c) the alternative
    print(f"\n(c) the same least_squares, other models: 3 files x {main_points} points, "
          "noiseless, 5 parameters, one run each")
    alternatives = compare(sweeps[main_points, False], true, start5, nominal, design, five,
                           repeats)
    out["alternatives"] = alternatives
    ref = alternatives["mesg z-domain (Experiment.model)"]
    table([{"model": k, **v} for k, v in alternatives.items()],
          [("model", lambda r: r["model"]),
           ("ms / evaluation (3 files)", lambda r: f"{r['ms_per_evaluation']:.2f}"),
           ("x mesg z", lambda r: f"{r['ms_per_evaluation'] / ref['ms_per_evaluation']:.2f}"),
           ("vs mesg z, max rel.", lambda r: f"{r['vs_mesg_z_max_rel']:.1e}"),
           ("fit s", lambda r: f"{r['fit_wall_s']:.2f}"),
           ("x mesg z fit", lambda r: f"{r['fit_wall_s'] / ref['fit_wall_s']:.2f}"),
           ("nfev / njev / evaluations",
            lambda r: f"{r['nfev']} / {r['njev']} / {r['fit_evaluations']}"),
           ("max rel. error", lambda r: f"{r['max_rel_error']:.1e}")])

    # (d) profile
    print(f"\n(d) cProfile of one identification (3 files x {main_points} points, noiseless, "
          "5 parameters, one start; profiling overhead included)")
    stages, text, evaluations = profile(sweeps[main_points, False], start5, nominal, design,
                                        five)
    out["profile"] = {"stages": stages, "evaluations": evaluations, "top_tottime": text}
    table(stages, [("stage", lambda r: r["stage"].replace("  ", "&nbsp;&nbsp;")),
                   ("calls", lambda r: str(r["calls"])),
                   ("s (cumulative)", lambda r: f"{r['seconds']:.3f}"),
                   ("share of identify", lambda r: f"{100 * r['share']:.0f} %")])
    print("\nby own time:\n" + text.split("\n\n", 2)[-1].strip())
    out["load_after"] = os.getloadavg()
    print(f"load average after: {out['load_after'][0]:.2f}")
    if args.json:
        write_atomic(args.json, json.dumps(out, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
