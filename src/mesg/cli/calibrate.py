"""``mesg calibrate stiffness``: the stiffness-compensation ratio k* from closed-loop
sweeps, and the calibrated parameter file (:mod:`mesg.ident.calibration`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mesg.cli.common import FORMULATIONS, UsageError, check_stability, refuse
from mesg.cli.options import (
    add_digital,
    add_dsp_noise,
    add_params,
    bounded_int_arg,
    digital_options,
    load_sets,
    noise_rng,
    positive_float_arg,
)

#: The calibrations ``mesg calibrate`` offers.
WHAT = ("stiffness",)
#: The seed's Fig. 10 cases C1, C2, C3 (mesg.ident.calibration.SEED_RATIOS, which this
#: module does not import at parse time).
SEED_RATIOS = "0,1,2"
VIRTUAL_SWEEP = {"f_min": 2.0, "f_max": 3000.0, "points": 31, "settle_cycles": 5.0,
                 "integrate_cycles": 10.0, "level_mv": 5.0}
MAX_RATIO = 10.0

CALIBRATE_EPILOG = """\
stiffness:
  Each FILE is a closed-loop sweep (excite_x -> pos_x of the stiffness-compensated loop,
  seed Fig. 10; a stiffness sweep's pos_x is the same) measured with the DSP designed
  from --nominal at its own ratio k (--stiffness-comp, one per file). The plant is
  fitted to all files at once (mesg identify's grey-box fit); k* is the ratio whose net
  spring k Kn_nom G/G_nom - Kn is 0 (G = Kv Ka Ks), with its 95 % interval. One file at
  one k determines it; several k are a check.
  --virtual sweeps the true plant (--params) on the virtual bench at each k instead
  (default 0,1,2: the seed's C1/C2/C3) and also prints the true k*.

scores (10-100 Hz, --band-hz): the largest deviation from 0 dB (flatness: the seed's
  "flat at 0 dB"), the peak-to-peak ripple, and the peak over the sweep with its
  frequency; of each file, of the model at each k and at k*. The flattest k of the model
  is printed too: it lies a little above k* (the rotor's inertia lifts the top of the
  band), which is why k* is fitted, not picked by flatness.
  The stiffness increase (seed Fig. 11) k* gives over no compensation, at the design's
  reference frequency.

--out writes the --nominal set with Kn = k* Kn_nom: with it, k = 1 (Kc = Kn/(Ks Kv Ka))
  is the proper compensation on this gyro; every other value is the nominal's.

refusals (exit 1, one line): a file that is not a closed-loop sweep, Kn not free, a
  fit that misses the data or does not determine k*.
"""


def _ratios(text: str, option: str = "--stiffness-comp") -> list[float]:
    values = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            value = math.nan
        if not 0 <= value <= MAX_RATIO:
            raise UsageError(f"mesg calibrate: {option} {text!r}: item {part.strip()!r}: "
                             f"expected a ratio 0 to {MAX_RATIO:g} (0 none, 1 proper)")
        values.append(value)
    return values


def _band(text: str | None) -> tuple[float, float]:
    if text is None:
        return 10.0, 100.0
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        low = high = math.nan
    if not (0 < low < high and math.isfinite(high)):
        raise UsageError(f"mesg calibrate: --band-hz {text!r}: expected LOW,HIGH in Hz with "
                         "0 < LOW < HIGH")
    return low, high


def add_calibrate(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg calibrate``."""
    p.add_argument("what", choices=WHAT,
                   help="what to calibrate: stiffness (the ratio k of the stiffness "
                        "compensation Kc, seed Figs. 10-11)")
    p.add_argument("files", nargs="*", metavar="FILE",
                   help="closed-loop sweeps: SDF, DSA ASCII, CSV (mesg's sweep CSV with "
                        "its uncertainty), mesg frf JSON (none with --virtual)")
    p.add_argument("--virtual", action="store_true",
                   help="sweep the --params plant on the virtual bench instead of files")
    p.add_argument("--stiffness-comp", metavar="K[,K...]", default=None,
                   help="the ratio k of each FILE, one per file (required with files); with "
                        f"--virtual the ratios swept (default: {SEED_RATIOS}, the seed's "
                        "C1/C2/C3)")
    p.add_argument("--fit", metavar="NAMES", default=None,
                   help="free parameters, comma-separated, Kn among them (default: "
                        "Je,C,H,lam,Kn, those the data do not determine held at the "
                        "nominal; given: fitted as given)")
    p.add_argument("--band-hz", metavar="LOW,HIGH", default=None,
                   help="band of the flatness scores (default: 10,100, the seed's mid band)")
    p.add_argument("--model", choices=FORMULATIONS, default="rigid-body",
                   help="rotor formulation of the model (and of the --virtual plant)")
    add_params(p)
    add_digital(p, domain=None)
    v = VIRTUAL_SWEEP
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=None,
                   help=f"--virtual: first frequency, Hz (default: {v['f_min']:g})")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=None,
                   help=f"--virtual: last frequency, Hz (default: {v['f_max']:g})")
    p.add_argument("--points", type=bounded_int_arg("--points", 2, 2000), default=None,
                   help=f"--virtual: log-spaced points per sweep (default: {v['points']})")
    p.add_argument("--settle-cycles", type=positive_float_arg("--settle-cycles"),
                   default=None, help="--virtual: cycles to settle at each point (default: "
                                      f"{v['settle_cycles']:g})")
    p.add_argument("--integrate-cycles", type=positive_float_arg("--integrate-cycles"),
                   default=None, help="--virtual: cycles integrated at each point "
                                      f"(default: {v['integrate_cycles']:g})")
    p.add_argument("--level-mv", type=positive_float_arg("--level-mv"), default=None,
                   help=f"--virtual: source level, mV peak (default: {v['level_mv']:g})")
    add_dsp_noise(p)
    p.add_argument("--starts", type=bounded_int_arg("--starts", 0, 100), default=0,
                   metavar="N", help="random starts within +-30 %% of --nominal, besides it "
                                     "and the start read off the data (default: 0)")
    p.add_argument("--max-iterations", type=bounded_int_arg("--max-iterations", 5, 100000),
                   default=100, metavar="N", help="per start (default: 100)")
    p.add_argument("--out", metavar="TOML", default=None,
                   help="write the calibrated parameter file (the nominal set with "
                        "Kn = k* Kn_nom; default: print only)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write k*, the scores, the stiffness increase and the fit as JSON "
                        "(default: none)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw the measured curves, the model at each k and at k* (.png or "
                        ".svg; default: none)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (default: one per fit start, on stderr)")


_SWEEP_OPTIONS = ("f_min", "f_max", "points", "settle_cycles", "integrate_cycles",
                  "level_mv", "noise", "adc_bits", "adc_range_v", "seed")


def _check_arguments(args) -> list[float]:
    """The ratios, every argument combination checked before anything is computed."""
    if args.virtual and args.files:
        raise UsageError(f"mesg calibrate: {args.files[0]!r}: --virtual sweeps the --params "
                         "plant; give files or --virtual, not both")
    if not args.virtual:
        if not args.files:
            raise UsageError("mesg calibrate stiffness: no FILE given: give the closed-loop "
                             "sweeps (with --stiffness-comp) or --virtual")
        for name in _SWEEP_OPTIONS:
            if getattr(args, name) is not None:
                option = "--" + name.replace("_", "-")
                raise refuse("calibrate", option, "sets the virtual bench; add --virtual "
                             "(files are measured already)")
        if args.stiffness_comp is None:
            raise UsageError("mesg calibrate: --stiffness-comp is required with files: the "
                             f"ratio k each of the {len(args.files)} was measured at")
        ratios = _ratios(args.stiffness_comp)
        if len(ratios) != len(args.files):
            raise UsageError(f"mesg calibrate: --stiffness-comp {args.stiffness_comp!r}: "
                             f"{len(ratios)} ratio{'s' if len(ratios) != 1 else ''} for "
                             f"{len(args.files)} file{'s' if len(args.files) != 1 else ''}; "
                             "expected one per file")
    else:
        ratios = _ratios(args.stiffness_comp or SEED_RATIOS)
        v = VIRTUAL_SWEEP
        low = v["f_min"] if args.f_min is None else args.f_min
        high = v["f_max"] if args.f_max is None else args.f_max
        if not low < high:
            raise UsageError(f"mesg calibrate: --f-min {low:g} Hz, --f-max {high:g} Hz: "
                             "expected --f-min below --f-max")
        if args.seed is not None and args.seed < 0:
            raise UsageError(f"mesg calibrate: --seed {args.seed}: expected an integer >= 0")
    allowed = {"out": (".toml",), "json": (".json",), "plot": (".png", ".svg")}
    for option, suffixes in allowed.items():
        value = getattr(args, option)
        if value is not None and Path(value).suffix.lower() not in suffixes:
            raise UsageError(f"mesg calibrate: --{option} {value!r}: expected a "
                             f"{' or '.join(suffixes)} file")
    return ratios


def calibrate(args) -> None:
    """``mesg calibrate stiffness``: fit k*, print the scores, write the calibrated set."""
    ratios = _check_arguments(args)
    band = _band(args.band_hz)
    options = digital_options(args)  # refuses --seed without --noise, a bad --noise
    from dataclasses import replace

    from mesg.ident.calibration import calibrate_stiffness, compensation_ratio
    from mesg.ident.greybox import FitSettings
    from mesg.ident.parameters import parse_names
    from mesg.loop import LoopOptions

    plant, nominal = load_sets(args)
    base = LoopOptions("stiffness", args.model)
    model_dsp = replace(options, noise_v_per_rthz=0.0)
    if args.virtual:
        experiments = _virtual(args, plant, nominal, base, ratios, options, model_dsp)
        sources = [e.name for e in experiments]
    else:
        experiments = _from_files(args, nominal, base, ratios, model_dsp)
        sources = list(args.files)

    def say(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"mesg: {line}\n")

    names = parse_names(args.fit) if args.fit is not None else None
    result = calibrate_stiffness(
        experiments, nominal, names=names, hold_undetermined=names is None,
        settings=FitSettings(random_starts=args.starts, max_iterations=args.max_iterations),
        band_hz=band, progress=say)
    truth = compensation_ratio(plant, nominal) if args.virtual else None
    sys.stdout.write(report_text(result, sources, args, truth))
    _write_outputs(args, result, experiments, sources, truth)


def _from_files(args, nominal, base, ratios, model_dsp) -> list:
    from mesg.ident.calibration import PATH
    from mesg.ident.experiments import experiment_from_frf
    from mesg.io.analyzer import read_measured

    nyquist = nominal.electronics.sample_rate_hz / 2
    experiments = []
    for file, k in zip(args.files, ratios, strict=True):
        measured = read_measured(file)
        uncertainty = None
        if measured.metadata.get("format") == "CSV":
            from mesg.io.sweep import read_sweep_columns

            columns = read_sweep_columns(file)
            uncertainty = columns.uncertainty if columns is not None else None
        experiment, dropped = experiment_from_frf(
            measured, "closed-loop", path=PATH, uncertainty=uncertainty, options=base,
            stiffness_comp=k, digital=model_dsp, name=file, nyquist_hz=nyquist)
        if dropped:
            sys.stderr.write(f"mesg: {file}: {dropped} of {measured.frequency_hz.size} points "
                             "left out (not finite, zero, or at or above the DSP's Nyquist "
                             f"frequency {nyquist:g} Hz)\n")
        experiments.append(experiment)
    return experiments


def _virtual(args, plant, nominal, base, ratios, options, model_dsp) -> list:
    from mesg.bench.analyzer import SweepSettings
    from mesg.bench.procedures import PRESETS, preset_loop, run_preset
    from mesg.errors import ConfigurationError
    from mesg.ident.experiments import experiment_from_sweep
    from mesg.loop import Loop

    v = {k: (VIRTUAL_SWEEP[k] if getattr(args, k) is None else getattr(args, k))
         for k in VIRTUAL_SWEEP}
    try:
        settings = SweepSettings(v["f_min"], v["f_max"], points=v["points"],
                                 settle_cycles=v["settle_cycles"],
                                 integrate_cycles=v["integrate_cycles"],
                                 level_v=1e-3 * v["level_mv"])
    except ConfigurationError as exc:
        raise UsageError(f"mesg calibrate: {exc}") from None
    loop = Loop.build(plant, base, nominal=nominal)
    rng = noise_rng(args)
    experiments = []
    for k in ratios:
        check_stability(args, preset_loop(loop, PRESETS["closed-loop"], k), options)
        _, sweep = run_preset(loop, "closed-loop", settings, stiffness_comp=k,
                              options=options, rng=rng)
        experiments.append(experiment_from_sweep(sweep, "closed-loop", options=base,
                                                 stiffness_comp=k, digital=model_dsp,
                                                 name=f"virtual k={k:g}",
                                                 blocks=settings.blocks))
        if not args.quiet:
            sys.stderr.write(f"mesg: swept the closed loop at k = {k:g} "
                             f"({settings.frequencies().size} points)\n")
    return experiments


def _score_row(label: str, score) -> str:
    edge = " (edge)" if score.peak_at_edge else ""
    return (f"  {label:<40} {score.k:>9.6g} {score.deviation_db:>10.4f} "
            f"{score.ripple_db:>10.4f} {score.peak_db:>9.3f} at {score.peak_hz:>7.4g} Hz"
            f"{edge}")


def report_text(result, sources, args, truth: float | None = None) -> str:
    """The printed report: k* and its interval, the scores, the stiffness increase."""
    r = result
    pct = f"{100 * r.confidence:g} %"
    ks = ", ".join(f"{s.k:g}" for s in r.measured)
    lines = [f"stiffness calibration from {len(sources)} closed-loop sweep"
             f"{'s' if len(sources) > 1 else ''} (excite_x -> pos_x at k = {ks}); the DSP "
             f"designed from {args.nominal or args.params or 'Table 1'}",
             f"  fitted {', '.join(r.names)}"
             + (f"; held at the nominal (not determined): {', '.join(r.held)}" if r.held
                else "")
             + f"; reduced chi-square {r.identification.reduced_chi2:.4g}",
             f"  k* = {r.k_star:.10g}  ({pct} [{r.k_lower:.8g}, {r.k_upper:.8g}]): the ratio "
             "of net spring 0 (proper compensation)",
             f"  Kn_cal = k* Kn_nom = {r.kn_calibrated:.8g} N m/rad ({pct} "
             f"[{r.kn_lower:.6g}, {r.kn_upper:.6g}]; nominal {r.kn_nominal:.6g})"]
    if truth is not None:
        lines.append(f"  true k* of the --params plant: {truth:.10g} (estimate "
                     f"{r.k_star / truth - 1:+.2e} relative; "
                     f"{'inside' if r.k_lower <= truth <= r.k_upper else 'OUTSIDE'} the "
                     "interval)")
    low, high = r.band_hz
    lines.append(f"  {'curve |pos_x/excite_x|':<40} {'k':>9} {'|dB| max':>10} "
                 f"{'ripple':>10} {'peak dB':>9}    (flatness over {low:g}-{high:g} Hz)")
    for measured, modelled in zip(r.measured, r.modelled, strict=True):
        lines.append(_score_row(f"{measured.label} ({measured.band_points} in band)",
                                measured))
        lines.append(_score_row("  fitted model", modelled))
    lines.append(_score_row("model at k*", r.predicted))
    lines.append(_score_row("flattest model", r.flattest))
    if r.calibrated_score is not None:
        lines.append(_score_row("calibrated set at k = 1 (Gc redesigned)",
                                r.calibrated_score))
    measured_increase = ", ".join(f"k = {s.k:g}: {p:+.2f} %" for s, p in
                                  zip(r.measured, r.measured_increase_pct, strict=True))
    lines.append(f"  stiffness increase over no compensation at {r.reference_hz:.4g} Hz "
                 f"(Fig. 11): k* gives {r.increase_pct:+.3f} % ({pct} "
                 f"[{r.increase_lower:+.3f}, {r.increase_upper:+.3f}])")
    lines.append(f"    the measured k: {measured_increase}"
                 + (f"; the calibrated set (Gc redesigned) {r.calibrated_increase_pct:+.3f} %"
                    if math.isfinite(r.calibrated_increase_pct) else ""))
    return "\n".join(lines) + "\n"


def _write_outputs(args, result, experiments, sources, truth) -> None:
    written = []
    if args.out:
        from mesg.io.atomic import write_atomic
        from mesg.params.writing import params_toml

        r = result
        header = (f"Stiffness compensation calibrated by mesg calibrate stiffness from "
                  f"{', '.join(sources)}\n"
                  f"(k = {', '.join(f'{s.k:g}' for s in r.measured)}; the DSP designed from "
                  f"{args.nominal or args.params or 'Table 1'}; fitted {', '.join(r.names)}"
                  + (f"; held {', '.join(r.held)}" if r.held else "") + ").\n"
                  f"k* = {r.k_star:.10g}, {100 * r.confidence:g} % [{r.k_lower:.10g}, "
                  f"{r.k_upper:.10g}]: the ratio of net spring 0.\n"
                  f"Kn = k* Kn_nom = {r.kn_calibrated:.10g} N m/rad (nominal "
                  f"{r.kn_nominal:.10g}): with this set k = 1 is proper compensation.\n"
                  "Every other value is the nominal set's.")
        write_atomic(args.out, params_toml(r.calibrated, header))
        written.append(args.out)
    if args.json:
        from mesg.io.sweep import write_json

        write_json(args.json, {"what": args.what, "sources": list(sources),
                               "stiffness_comp": [s.k for s in result.measured],
                               "true_k_star": truth, **result.to_dict()})
        written.append(args.json)
    if args.plot:
        from mesg.ident.calibration import calibration_figure
        from mesg.io.atomic import write_atomic
        from mesg.io.run_plot import figure_format, render

        figure = calibration_figure(result, experiments,
                                    f"mesg calibrate stiffness: k* = {result.k_star:.6g}")
        write_atomic(args.plot, render(figure, figure_format(args.plot)))
        written.append(args.plot)
    if written:
        sys.stdout.write(f"wrote {', '.join(written)}\n")
