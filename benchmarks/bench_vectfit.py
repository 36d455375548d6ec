"""Vector fitting: mesg.ident.rational against scikit-rf's VectorFitting, same data.

Three data sets, each fitted by both with the same number of poles and the same starting
layout (log-spaced complex pairs, one real pole for an odd order), a constant term and no
proportional term:

* ``synthetic``: a known stable rational of order 6 (real poles at 30 Hz and 3 kHz,
  pairs at 100 Hz / damping 0.05 and 2 kHz / damping 0.1), 300 log-spaced points 1 Hz to
  10 kHz, noiseless;
* ``noisy``: the same with complex relative noise of rms 1e-3 (seeded);
* ``HP 35665A``: the real swept-sine file of ../shared/data/analyzer (401 points, 20 Hz
  to 20 kHz), order 5 (the order ``mesg fit --auto`` chooses).

Reported per data set: wall time (best of N after a warm-up call) and the ratio
skrf / mesg; the rms and max relative complex error against the data, and for the
synthetic sets against the truth; the largest relative pole error for the noiseless one.
mesg is run with uniform weights (scikit-rf's least squares are unweighted) and, for
reference, with relative weights 1/|H| (its default in ``mesg fit``), and with its pole
tolerance loosened from 1e-10 to 1e-6 (scikit-rf stops when the largest singular value of
its residue system changes by less than 1e-6, twice). ``--scaling``
times the noiseless fit at 100 to 10000 points.

    python benchmarks/bench_vectfit.py [--repeats 5] [--scaling] [--json FILE]

Needs the ``bench`` extra (``pip install -e .[bench]``: scikit-rf 2.1.0); mesg itself
does not use scikit-rf.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as mesg: one BLAS thread, before numpy
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse  # noqa: E402
import logging  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from _common import write_json  # noqa: E402

from mesg.ident.rational import evaluate_rational, relative_weights, vector_fit  # noqa: E402
from mesg.io.analyzer import read_measured  # noqa: E402

HP = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "analyzer" / \
    "HP35665A_swept_sine_frf.DAT"
TWO_PI = 2 * np.pi
POLES = TWO_PI * np.array([-30.0, -3000.0, -5 + 100j, -5 - 100j, -200 + 2000j, -200 - 2000j])
RESIDUES = TWO_PI * np.array([50.0, 2e5, 300 + 40j, 300 - 40j, -1e4 + 5e3j, -1e4 - 5e3j])
D = 0.5


def truth(f: np.ndarray) -> np.ndarray:
    return evaluate_rational(POLES, RESIDUES, D, 0.0, f)


def best_of(fn, repeats: int) -> tuple[float, object]:
    fn()  # warm-up: imports, caches
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return min(times), result


def skrf_fit(f: np.ndarray, h: np.ndarray, order: int):
    """scikit-rf's VectorFitting on a 1-port network whose S11 is ``h``: (model at f,
    poles with both members of each pair, rad/s)."""
    import skrf
    from skrf.vectorFitting import VectorFitting

    network = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"),
                           s=h.reshape(-1, 1, 1))
    vf = VectorFitting(network)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vf.vector_fit(n_poles_real=order % 2, n_poles_cmplx=order // 2,
                      init_pole_spacing="log", parameter_type="s", fit_constant=True,
                      fit_proportional=False)
    model = vf.get_model_response(0, 0, f)
    poles = np.concatenate([vf.poles, vf.poles[vf.poles.imag > 0].conj()])
    return model, poles


def relative(model: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    e = np.abs(model - reference) / np.abs(reference)
    return float(np.sqrt(np.mean(e ** 2))), float(e.max())


def pole_error(poles: np.ndarray) -> float:
    """Largest relative distance from a true pole to the nearest fitted one."""
    return float(max(np.min(np.abs(poles - p)) / abs(p) for p in POLES))


def compare(name: str, f, h, order: int, repeats: int, exact=None) -> dict:
    t_mesg, fit_u = best_of(lambda: vector_fit(f, h, order), repeats)
    t_rel, fit_r = best_of(lambda: vector_fit(f, h, order, weights=relative_weights(h)),
                           repeats)
    t_loose, fit_l = best_of(lambda: vector_fit(f, h, order, tolerance=1e-6), repeats)
    t_skrf, (model_s, poles_s) = best_of(lambda: skrf_fit(f, h, order), repeats)
    row = {"data": name, "points": int(f.size), "order": order,
           "time_mesg_s": t_mesg, "time_mesg_relative_s": t_rel, "time_skrf_s": t_skrf,
           "skrf_over_mesg": t_skrf / t_mesg, "time_mesg_tol_1e-6_s": t_loose,
           "mesg_tol_1e-6_iterations": fit_l.iterations,
           "mesg_iterations": fit_u.iterations, "mesg_converged": fit_u.converged,
           "mesg_stable": fit_u.stable, "skrf_stable": bool(np.all(poles_s.real < 0))}
    for label, model in (("mesg", fit_u.evaluate(f)), ("mesg_relative", fit_r.evaluate(f)),
                         ("mesg_tol_1e-6", fit_l.evaluate(f)), ("skrf", model_s)):
        row[f"{label}_vs_data_rms"], row[f"{label}_vs_data_max"] = relative(model, h)
        if exact is not None:
            row[f"{label}_vs_truth_rms"], row[f"{label}_vs_truth_max"] = relative(model,
                                                                                  exact)
    if exact is not None and name == "synthetic":
        row["mesg_pole_error"] = pole_error(fit_u.poles)
        row["mesg_relative_pole_error"] = pole_error(fit_r.poles)
        row["skrf_pole_error"] = pole_error(poles_s)
    return row


def show(row: dict) -> None:
    print(f"\n{row['data']}: {row['points']} points, order {row['order']}")
    print(f"  time: mesg {1e3 * row['time_mesg_s']:.2f} ms ({row['mesg_iterations']} "
          f"relocations), mesg relative {1e3 * row['time_mesg_relative_s']:.2f} ms, skrf "
          f"{1e3 * row['time_skrf_s']:.2f} ms; skrf/mesg = {row['skrf_over_mesg']:.2f}")
    loose = row["time_mesg_tol_1e-6_s"]
    print(f"  mesg at tolerance 1e-6 (skrf's default is 1e-6 on its singular values): "
          f"{1e3 * loose:.2f} ms ({row['mesg_tol_1e-6_iterations']} relocations), "
          f"skrf/mesg = {row['time_skrf_s'] / loose:.2f}, rms vs data "
          f"{row['mesg_tol_1e-6_vs_data_rms']:.3g}")
    for what in ("data", "truth"):
        if f"mesg_vs_{what}_rms" not in row:
            continue
        cells = []
        for label in ("mesg", "mesg_relative", "skrf"):
            cells.append(f"{label} {row[f'{label}_vs_{what}_rms']:.3g} / "
                         f"{row[f'{label}_vs_{what}_max']:.3g}")
        ratio = row[f"skrf_vs_{what}_rms"] / row[f"mesg_vs_{what}_rms"]
        print(f"  relative error vs {what} (rms / max): {'; '.join(cells)}; skrf/mesg rms "
              f"= {ratio:.3g}")
    if "mesg_pole_error" in row:
        print(f"  pole error: mesg {row['mesg_pole_error']:.2g}, mesg relative "
              f"{row['mesg_relative_pole_error']:.2g}, skrf {row['skrf_pole_error']:.2g}")
    print(f"  stable: mesg {row['mesg_stable']}, skrf {row['skrf_stable']}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed calls (best of)")
    parser.add_argument("--scaling", action="store_true",
                        help="also time the noiseless fit at 100 to 10000 points")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    logging.getLogger("skrf").setLevel(logging.ERROR)
    logging.getLogger().setLevel(logging.ERROR)
    load = os.getloadavg()
    print(f"load average at start: {load[0]:.2f} (1 min), {os.cpu_count()} CPUs; best of "
          f"{args.repeats}")
    f = np.geomspace(1.0, 1e4, 300)
    exact = truth(f)
    rng = np.random.default_rng(2024)
    noise = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) / np.sqrt(2)
    measured = read_measured(HP)
    rows = [compare("synthetic", f, exact, 6, args.repeats, exact),
            compare("noisy", f, exact * (1 + 1e-3 * noise), 6, args.repeats, exact),
            compare("HP 35665A", measured.frequency_hz, measured.data[:, 0, 0], 5,
                    args.repeats)]
    for row in rows:
        show(row)
    scaling = []
    if args.scaling:
        print("\nscaling (synthetic, noiseless, order 6, uniform weights):")
        print(f"  {'points':>7} {'mesg ms':>9} {'skrf ms':>9} {'skrf/mesg':>9} "
              f"{'mesg rel err':>12} {'skrf rel err':>12}")
        for points in (100, 300, 1000, 3000, 10000):
            g = np.geomspace(1.0, 1e4, points)
            h = truth(g)
            repeats = max(1, args.repeats if points <= 3000 else args.repeats // 2)
            t_m, fit = best_of(lambda g=g, h=h: vector_fit(g, h, 6), repeats)
            t_s, (model_s, _) = best_of(lambda g=g, h=h: skrf_fit(g, h, 6), repeats)
            e_m, e_s = relative(fit.evaluate(g), h)[1], relative(model_s, h)[1]
            scaling.append({"points": points, "time_mesg_s": t_m, "time_skrf_s": t_s,
                            "mesg_max_relative": e_m, "skrf_max_relative": e_s})
            print(f"  {points:>7} {1e3 * t_m:>9.2f} {1e3 * t_s:>9.2f} {t_s / t_m:>9.2f} "
                  f"{e_m:>12.2g} {e_s:>12.2g}")
    end = os.getloadavg()
    print(f"\nload average at end: {end[0]:.2f} (1 min)")
    if args.json:
        import skrf

        write_json(args.json, {"rows": rows, "scaling": scaling, "load_start": load[0],
                               "load_end": end[0], "skrf": skrf.__version__,
                               "numpy": np.__version__})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
