"""``mesg identify`` and ``mesg retune``: the physical parameters from measured FRFs, and
the loop rebuilt on them (:mod:`mesg.ident`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mesg.cli.bench_compare import defaults_from_file
from mesg.cli.common import (
    FORMULATIONS,
    INNER_DECOUPLERS,
    OUTER_DECOUPLERS,
    PRESET_CONFIGURATIONS,
    UsageError,
    refuse,
)
from mesg.cli.options import (
    add_digital,
    add_dsp_noise,
    add_params,
    bounded_int_arg,
    damping_arg,
    digital_options,
    noise_rng,
    nonnegative_int_arg,
    points_arg,
    positive_float_arg,
)

IDENTIFY_EPILOG = """\
what is fitted:
  Each FILE is the measurement of one bench test (--test, one per file or one for all):
  inner-verify, outer-verify, closed-loop, stiffness. Its model is the loop that test
  measures, with the DSP designed from --nominal (the set the measured loop ran with;
  default: the start) and the plant's free parameters (--fit) moved from the start
  (--params). A file with signal names (mesg's sweep CSV, mesg frf JSON) gives its
  paths; an analyzer's single channel-2/channel-1 response needs --path.

  Parameters (x/y suffixes move one axis, the bare name both by one factor):
    Je C H lam Kn Kv Ka Ks      physical values (lam: the orthogonal-damping lambda)
    gain                        the product Kv Ka Ks (moved through Kv)
    spin                        the spin rate: H and lam move together
    delay                       the DSP's computation delay, samples
    skew                        the pick-off's non-orthogonality, rad
  Default --fit: Je,C,H,lam,Kn (per axis for an anisotropic start). An electrical test
  sees the rotor only relative to the gain Kv Ka Ks: freeing the gain and every rotor
  parameter together is refused as not identifiable, naming the combination.

weights and intervals:
  mesg's sweep CSV carries each point's 95 % uncertainty: complex least squares
  weighted by it. Other files: log-magnitude and phase, every point alike. The 95 %
  intervals come from the Jacobian at the estimate, scaled by the residual variance.

refusals (exit 1, one line): too few points, a file whose paths the test does not
  measure, no start converged, a parameter or combination the data do not determine
  (named, with the bench tests that would determine it), a fitted loop that is
  unstable, a model that still misses the data after the fit.
"""


def _per_file(text: str | None, count: int, option: str, convert) -> list:
    """A comma-separated option: one value for every file, or one per file."""
    if text is None:
        return [None] * count
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (1, count):
        raise UsageError(f"mesg identify: {option} {text!r}: expected one value, or one per "
                         f"file ({count})")
    values = [convert(p) for p in parts]
    return values * count if len(values) == 1 else values


def _test(text: str) -> str:
    if text not in PRESET_CONFIGURATIONS:
        raise UsageError(f"mesg identify: --test {text!r}: expected one of "
                         f"{', '.join(PRESET_CONFIGURATIONS)}")
    return text


def _ratio(text: str) -> float | None:
    if text in ("", "-", "none"):
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0 <= value <= 10:
        raise UsageError(f"mesg identify: --stiffness-comp {text!r}: expected a ratio 0 to 10 "
                         "(or none for a file whose test has none)")
    return value


def _path(text: str | None) -> tuple[str, str] | None:
    if text in (None, "", "-", "none"):
        return None
    from mesg.cli.common import INPUTS, OUTPUTS

    parts = text.split(":")
    if len(parts) != 2 or parts[0] not in INPUTS or parts[1] not in OUTPUTS:
        raise UsageError(f"mesg identify: --path {text!r}: expected INPUT:OUTPUT with inputs "
                         f"{', '.join(INPUTS)}; outputs {', '.join(OUTPUTS)}")
    return parts[0], parts[1]


def add_identify(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg identify``."""
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="measured FRFs: SDF, DSA ASCII, CSV (mesg's sweep CSV with its "
                        "uncertainty), mesg frf JSON")
    p.add_argument("--test", required=True, metavar="TEST[,TEST...]",
                   help=f"the bench test of each file ({', '.join(PRESET_CONFIGURATIONS)}); "
                        "one for all files or one per file")
    p.add_argument("--stiffness-comp", metavar="K[,K...]", default=None,
                   help="k of the closed-loop and stiffness tests (default 1); one for all "
                        "or one per file, none for a file whose test has none (e.g. "
                        "none,1)")
    p.add_argument("--path", metavar="IN:OUT[,IN:OUT...]", default=None,
                   help="the path an analyzer's single-channel file measured, e.g. "
                        "excite_x:pos_y; one for all files or one per file, none for a "
                        "file with signal names (default: such a file gives its own)")
    p.add_argument("--fit", metavar="NAMES", default=None,
                   help="free parameters, comma-separated (default: Je,C,H,lam,Kn; see "
                        "below)")
    p.add_argument("--delay", choices=["auto", "held"], default="auto",
                   help="auto: after the fit, free the DSP's computation delay too and keep "
                        "it where the data need one (an F-test at 1 %%, and a change over "
                        "0.01 samples); held: keep the --params value (default: auto; "
                        "--fit ...,delay fits it always)")
    p.add_argument("--model", choices=FORMULATIONS, default="rigid-body",
                   help="rotor formulation of the model")
    p.add_argument("--inner", choices=INNER_DECOUPLERS, default=None,
                   help="the inner decoupler the measured inner and full loops ran "
                        "(default: damped)")
    p.add_argument("--outer", choices=OUTER_DECOUPLERS, default=None,
                   help="the outer decoupler the measured full loop ran (default: paper)")
    p.add_argument("--outer-damping", type=damping_arg, default=None, metavar="ZETA",
                   help="its damping, with --outer rigid-body (default: 0)")
    add_params(p)
    add_digital(p, domain="digital")
    p.add_argument("--starts", type=bounded_int_arg("--starts", 0, 100), default=2,
                   metavar="N", help="random starts within +-30 %% of --params, besides it "
                                     "and the starts read off the data (default: 2)")
    p.add_argument("--seed", type=nonnegative_int_arg("--seed"), default=0,
                   help="seed of the random starts (default: 0)")
    p.add_argument("--max-iterations", type=bounded_int_arg("--max-iterations", 5, 100000),
                   default=100, metavar="N", help="per start (default: 100)")
    p.add_argument("--out", metavar="TOML", default=None,
                   help="write the identified set as a parameter file (--params/--nominal "
                        "read it; default: print only)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write the estimates, intervals, correlation and misfits as JSON "
                        "(default: none)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw each path: measured, fitted model, start (.png or .svg; "
                        "default: none)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (default: one per start, on stderr)")
    defaults_from_file(p, FILE_OPTIONS, FILE_FALLBACKS)


#: The loop options ``identify`` takes from the files' headers when they are not given
#: (the configuration and k are each file's test's).
FILE_OPTIONS = ("model", "inner", "outer", "outer_damping", "domain", "method",
                "prewarp_hz")
#: What they fall back to when no file names them.
FILE_FALLBACKS = {"model": "rigid-body", "domain": "digital"}


def _loops_of_files(args, tests: list[str], ks: list) -> tuple[list, list, dict]:
    """Read the files and take what their headers name (:func:`mesg.cli.bench_compare.
    loop_from_files`): the loop options not given, and each stiffness test's k when
    ``--stiffness-comp`` gives none; refuse what contradicts them. Returns the files'
    FRFs, the loops they name (None for a file that names none) and the options taken."""
    from mesg.cli.bench_compare import loop_from_files, read_or_error
    from mesg.io.file_loop import KEYS, named_loop

    reads = [read_or_error(file) for file in args.files]
    named = [None if m is None else named_loop(m.metadata, file)
             for file, (m, _) in zip(args.files, reads, strict=True)]
    taken = loop_from_files(args, "identify", [(f, n) for f, n in zip(args.files, named,
                                                                       strict=True) if n],
                            FILE_OPTIONS)
    for dest, fallback in FILE_FALLBACKS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, fallback)
    key = KEYS["stiffness_comp"]
    for i, (file, test, loop) in enumerate(zip(args.files, tests, named, strict=True)):
        if loop is None or PRESET_CONFIGURATIONS[test] != "stiffness" or \
                "stiffness_comp" not in loop:
            continue
        if ks[i] is None:
            ks[i] = loop["stiffness_comp"]
        elif not key.same(ks[i], loop["stiffness_comp"]):
            raise UsageError(f"mesg identify: --stiffness-comp {ks[i]:g} contradicts "
                             f"{file}'s header (stiffness_comp = {loop['stiffness_comp']:g}):"
                             " drop it to model the loop the file was measured on")
    return reads, named, taken


def _taken_text(args, taken: dict[str, str]) -> str:
    """The line naming the loop options taken from the files' headers, file by file."""
    from mesg.io.file_loop import LOOP_KEYS

    by_file: dict[str, list[str]] = {}
    for key in LOOP_KEYS:
        if key.dest in taken:
            by_file.setdefault(taken[key.dest], []).append(
                f"{key.option} {key.text(getattr(args, key.dest))}")
    return "  loop options from the files' headers: " + "; ".join(
        f"{', '.join(options)} ({file})" for file, options in by_file.items()) + "\n"


#: How a composed parameter set's name joins its files (:func:`mesg.params.load_params`
#: with a base: ``"g.toml + nom18k.toml"``).
COMPOSED = " + "
#: The name of the embedded Table 1 set.
TABLE_1 = "default (seed Table 1)"
#: Differences listed in the nominal-mismatch warning, at most.
MAX_DIFFERENCES = 3


def recorded_sets(file: str, metadata: dict) -> tuple[str, str, str] | None:
    """The true plant's and the nominal set's names that made ``file``, and where they
    were read: its ``# parameters``/``# nominal`` header lines, else the ``summary.json``
    a sweep wrote beside its ``frf.csv`` (``"loop": {"parameters", "nominal"}``); None
    when neither names them."""
    from mesg.io.file_loop import parameter_sets

    sets = parameter_sets(metadata)
    if sets is not None:
        return (*sets, "its header")
    summary = Path(file).parent / "summary.json"
    if Path(file).name != "frf.csv" or not summary.is_file():
        return None
    import json

    try:
        loop = json.loads(summary.read_text(encoding="utf-8")).get("loop")
    except (OSError, ValueError, AttributeError):
        return None
    sets = parameter_sets(loop) if isinstance(loop, dict) else None
    return None if sets is None else (*sets, str(summary))


def _composed_set(name: str, beside: Path):
    """The parameter set a composed name reads as (``a.toml + b.toml``: b over a), each
    file found from the working directory or from ``beside`` and its parent (where a
    sweep's folder sits); None when a part cannot be read."""
    from mesg.errors import MesgError
    from mesg.params import load_params

    params = None
    for part in name.split(COMPOSED):
        if part == TABLE_1:
            params = load_params(None, base=params)
            continue
        found = next((c for c in (Path(part), beside / part, beside.parent / part)
                      if c.is_file()), None)
        if found is None:
            return None
        try:
            params = load_params(found, base=params)
        except MesgError:
            return None
    return params


def _differences(recorded: dict, assumed: dict, prefix: str = "") -> list[str]:
    """The entries of two :meth:`mesg.params.GyroParams.to_mapping` that differ, as
    ``controller.lead_ratio 30 against 15 assumed`` (the file's value first)."""
    found = []
    for key in sorted(set(recorded) | set(assumed)):
        a, b = recorded.get(key), assumed.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found += _differences(a, b, f"{prefix}{key}.")
        elif a != b:
            found.append(f"{prefix}{key} {'none' if a is None else format_value(a)} "
                         f"against {'none' if b is None else format_value(b)} assumed")
    return found


def format_value(value) -> str:
    """A parameter value in a warning: a number to 6 digits, a pair as [x, y]."""
    if isinstance(value, list):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def nominal_mismatch(file: str, metadata: dict, nominal) -> str | None:
    """The one-line warning when ``file`` names a nominal set (:func:`recorded_sets`)
    other than ``nominal``, the one identify is about to assume; None when they are the
    same set (by name, or by value when the named files can be read)."""
    recorded = recorded_sets(file, metadata)
    if recorded is None or recorded[1] == nominal.source:
        return None
    _, name, where = recorded
    composed = _composed_set(name, Path(file).parent)
    if composed is not None:
        differ = _differences(composed.to_mapping(), nominal.to_mapping())
        if not differ:
            return None
        how = ("; they differ in " + "; ".join(differ[:MAX_DIFFERENCES])
               + (f" and {len(differ) - MAX_DIFFERENCES} more" if len(differ) >
                  MAX_DIFFERENCES else ""))
    else:
        how = " (its files cannot be read here to compare the values)"
    return (f"mesg: warning: {file} was measured with the DSP built from {name} ({where}), "
            f"identify assumes {nominal.source}{how}; --nominal is applied over --params: "
            "give both so that they compose to the set the loop ran with\n")


def _check_test(file: str, test: str, named, experiment) -> None:
    """Refuse a ``--test`` whose loop is not the one the file's header names."""
    if not named:
        return
    if named.get("test", test) != test:
        raise UsageError(f"mesg identify: --test {test} contradicts {file}'s header (test = "
                         f"{named['test']}): give the test that measured it")
    modelled = experiment.options.configuration.value
    if named["configuration"] != modelled:
        raise UsageError(f"mesg identify: --test {test} (the {modelled} loop) contradicts "
                         f"{file}'s header (configuration = {named['configuration']}): give "
                         "the test that measured it")


def _refuse_unused(args, tests: list[str]) -> None:
    configurations = {PRESET_CONFIGURATIONS[t] for t in tests}
    if args.inner is not None and not configurations & {"inner", "full"}:
        raise refuse("identify", f"--inner {args.inner}", "none of the tests measures a loop "
                     "with the inner decoupler (inner-verify and outer-verify do)")
    if (args.outer is not None or args.outer_damping is not None) and \
            "full" not in configurations:
        option = "--outer" if args.outer is not None else "--outer-damping"
        raise refuse("identify", option, "none of the tests measures the full loop (only "
                     "outer-verify does)")
    if args.outer_damping is not None and args.outer != "rigid-body":
        raise refuse("identify", f"--outer-damping {args.outer_damping:g}", "damps the "
                     "rigid-body outer decoupler only; add --outer rigid-body")
    for option in ("out", "json", "plot"):
        value = getattr(args, option)
        allowed = {"out": (".toml",), "json": (".json",), "plot": (".png", ".svg")}[option]
        if value is not None and Path(value).suffix.lower() not in allowed:
            raise UsageError(f"mesg identify: --{option} {value!r}: expected a "
                             f"{' or '.join(allowed)} file")


def identify(args) -> None:
    """``mesg identify``: fit, print the estimates, write the identified set."""
    count = len(args.files)
    tests = _per_file(args.test, count, "--test", _test)
    ks = _per_file(args.stiffness_comp, count, "--stiffness-comp", _ratio)
    paths = _per_file(args.path, count, "--path", _path)
    _refuse_unused(args, tests)
    for test, k, name in zip(tests, ks, args.files, strict=True):
        if k is not None and PRESET_CONFIGURATIONS[test] != "stiffness":
            raise refuse("identify", f"--stiffness-comp {k:g}", f"{name}: the {test} test has "
                         "no stiffness-compensation ratio")
    reads, named, taken = _loops_of_files(args, tests, ks)
    options = digital_options(args)
    for _, unreadable in reads:
        if unreadable is not None:
            raise unreadable

    from dataclasses import replace

    import numpy as np

    from mesg.ident.parameters import check_names, parse_names
    from mesg.loop import LoopOptions
    from mesg.params import load_params

    start = load_params(args.params)
    nominal = load_params(args.nominal, base=start) if args.nominal else start
    names = parse_names(args.fit) if args.fit is not None else None
    if names is not None:
        from mesg.errors import ConfigurationError

        try:
            check_names(names, start)
        except ConfigurationError as exc:
            raise UsageError(f"mesg identify: --fit {args.fit!r}: {exc}") from None
    base = LoopOptions("full", args.model, None, args.outer or "paper",
                       args.outer_damping or 0.0, args.inner or "damped")

    from mesg.ident.experiments import experiment_from_frf

    experiments = []
    nyquist = start.electronics.sample_rate_hz / 2
    for file, test, k, path, (measured, _), loop in zip(args.files, tests, ks, paths, reads,
                                                        named, strict=True):
        uncertainty = None
        if measured.metadata.get("format") == "CSV":
            from mesg.io.sweep import read_sweep_columns

            columns = read_sweep_columns(file)
            uncertainty = columns.uncertainty if columns is not None else None
            if columns is not None and columns.saturated is not None and \
                    columns.saturated.shape == measured.frequency_hz.shape:
                # the DAC clipped there: not the linear loop the model is (left out)
                data = measured.data.copy()
                data[columns.saturated] = np.nan
                measured = replace(measured, data=data)
        if k is None and PRESET_CONFIGURATIONS[test] == "stiffness":
            k = 1.0
        experiment, dropped = experiment_from_frf(
            measured, test, path=path, uncertainty=uncertainty, options=base,
            stiffness_comp=k, digital=options, name=file, nyquist_hz=nyquist)
        _check_test(file, test, loop, experiment)
        mismatch = nominal_mismatch(file, measured.metadata, nominal)
        if mismatch is not None:
            sys.stderr.write(mismatch)
        if dropped:
            sys.stderr.write(f"mesg: {file}: {dropped} of {measured.frequency_hz.size} points "
                             "left out (not finite, zero, or at or above the DSP's Nyquist "
                             f"frequency {nyquist:g} Hz)\n")
        experiments.append(experiment)

    from mesg.ident.greybox import FitSettings, identify_with_delay
    from mesg.ident.greybox import identify as run_identify

    def say(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"mesg: {line}\n")

    settings = FitSettings(random_starts=args.starts, seed=args.seed,
                           max_iterations=args.max_iterations)
    decision = None
    if args.delay == "auto":
        result, decision = identify_with_delay(experiments, start, nominal=nominal,
                                               names=names, settings=settings, progress=say)
    else:
        result = run_identify(experiments, start, nominal=nominal, names=names,
                              settings=settings, progress=say)
    sys.stdout.write(report_text(result, experiments, args))
    if taken:
        sys.stdout.write(_taken_text(args, taken))
    if decision is not None:
        sys.stdout.write(f"  {decision.text}\n")
    _write_outputs(args, result, experiments, decision)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def report_text(result, experiments, args) -> str:
    """The printed report: estimates with intervals, correlations, misfits."""
    from mesg.ident.greybox import interval_digits, statistic_name
    from mesg.ident.parameters import parameter
    points = sum(e.points for e in experiments)
    # each row with the digits that tell its interval's ends from its estimate
    texts = []
    for v, lo, hi in zip(result.values, result.lower, result.upper, strict=True):
        d = interval_digits(float(v), float(lo), float(hi), minimum=6)
        texts.append((f"{v:.{d}g}", f"{lo:.{d}g}", f"{hi:.{d}g}"))
    width = [max(len(t[k]) for t in texts) for k in range(3)]
    width[0] = max(width[0], 14)
    interval_width = max(29, width[1] + width[2] + 4)
    lines = [f"identified {', '.join(result.names)} from {len(experiments)} file"
             f"{'s' if len(experiments) > 1 else ''} ({points} points, "
             f"{_count(sum(len(e.paths) for e in experiments), 'path')}); the DSP designed "
             f"from {result.nominal.source}",
             f"  {'parameter':<10} {'start':>12} {'estimate':>{width[0]}} "
             f"{'95 % interval':>{interval_width}}  {'rel. std':>9}  unit"]
    for name, unit, s, (v, lo, hi), r, linear in zip(
            result.names, result.units, result.start_values, texts, result.relative_std,
            result.linear, strict=True):
        mark = " " if linear else "*"
        spread = f"{r:>9.2g}" if parameter(name).log else f"{'abs ' + format(r, '.2g'):>9}"
        ends = f"[{lo:>{width[1]}}, {hi:>{width[2]}}]"
        lines.append(f"  {name:<10} {s:>12.5g} {v:>{width[0]}} {ends:>{interval_width}}"
                     f"{mark} {spread}  {unit}")
    if not result.linear.all():
        lines.append("  * approximate: the residual does not rise at the interval's ends as the "
                     "linearised model says (the response bends within it); measure more to "
                     "narrow it")
    n = len(result.names)
    strong = [(result.names[i], result.names[j], result.correlation[i, j])
              for i in range(n) for j in range(i + 1, n)
              if abs(result.correlation[i, j]) > 0.9]
    if strong:
        lines.append("  strongly correlated (|r| > 0.9): " + ", ".join(
            f"{a}-{b} {r:+.3f}" for a, b, r in strong))
    if result.stated_reduced_chi2 is not None:
        statistic = (f"reduced chi-square {result.stated_reduced_chi2:.4g} against the "
                     "stated uncertainties (as each file's below), "
                     f"{result.reduced_chi2:.4g} with the Student-t weights of the fit "
                     "(which scale the intervals)")
    else:
        statistic = f"{statistic_name(False)} {result.reduced_chi2:.4g}"
    lines.append(f"  fit: {statistic}; {result.dof} degrees "
                 f"of freedom, Jacobian condition {result.condition:.3g}, "
                 f"{result.evaluations} model evaluations, {len(result.starts)} starts "
                 f"(best: {min(result.starts, key=lambda s: s.cost).label})")
    for note in result.understated:
        lines.append(f"  note: {note}")
    for e in result.experiments:
        chi = (f", reduced chi-square {e.reduced_chi2:.3g} against its stated uncertainties"
               if e.reduced_chi2 is not None else "")
        lines.append(f"  {e.name} ({e.test}, {e.points} points): misfit {e.rms_db:.3g} dB, "
                     f"{e.rms_deg:.3g} deg rms (max {e.max_db:.3g} dB, {e.max_deg:.3g} deg; "
                     f"start {e.start_rms_db:.3g} dB, {e.start_rms_deg:.3g} deg){chi}; "
                     f"loop {e.stability}")
    return "\n".join(lines) + "\n"


def _write_outputs(args, result, experiments, decision=None) -> None:
    written = []
    if args.out:
        from mesg.ident.greybox import interval_digits
        from mesg.io.atomic import write_atomic
        from mesg.params.writing import params_toml

        estimates = []
        for n, u, v, lo, hi, linear in zip(result.names, result.units, result.values,
                                           result.lower, result.upper, result.linear,
                                           strict=True):
            d = interval_digits(float(v), float(lo), float(hi), minimum=6)
            estimates.append(f"{n} = {v:.{max(d, 10)}g} {u}, 95 % [{lo:.{d}g}, {hi:.{d}g}]"
                             + ("" if linear else " (approximate: asymmetric)"))
        header = (f"Identified by mesg identify from {', '.join(args.files)}\n"
                  f"(tests: {args.test}; free: {', '.join(result.names)}; the DSP designed "
                  f"from {result.nominal.source}).\n"
                  + "\n".join(estimates)
                  + "".join(f"\nnote: {note}" for note in result.understated))
        write_atomic(args.out, params_toml(result.estimate, header))
        written.append(args.out)
    if args.json:
        from mesg.io.sweep import write_json

        write_json(args.json, {"files": list(args.files), "tests": args.test,
                               **result.to_dict(),
                               "delay": None if decision is None else vars(decision)})
        written.append(args.json)
    if args.plot:
        from mesg.ident.figure import identification_figure
        from mesg.io.atomic import write_atomic
        from mesg.io.run_plot import figure_format, render

        figure = identification_figure(experiments, result.fitted, result.started,
                                       f"mesg identify: {', '.join(result.names)}")
        write_atomic(args.plot, render(figure, figure_format(args.plot)))
        written.append(args.plot)
    if written:
        sys.stdout.write(f"wrote {', '.join(written)}\n")


RETUNE_EPILOG = """\
what it shows:
  The virtual bench's rotor is --params (on the bench the true plant is known). Three
  DSPs run on it, built (Gc, Kc, D, O) from --nominal (before: what the loop ran with),
  from --identified (after: mesg identify's output) and from --params itself (exact:
  the best any identification can reach). Each is swept as the seed does: inner-verify
  (the position coupling pos_y/pos_x), the stiffness loop (excite_x -> pos_y without D
  over with D: the position attenuation of the seed's Figs. 6, 12) and outer-verify
  (rate_out_x/rate_out_y: the x output of an x excitation, what O removes). Exit 3 when
  the loop built from the identified set is not stable.
  Every loop's stability in the DSP comes first; a loop that is not stable is not
  swept, and its numbers are NaN, flagged.
"""


def add_retune(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg retune``."""
    p.add_argument("--identified", required=True, metavar="TOML",
                   help="the identified set (mesg identify --out), applied over --params as "
                        "--nominal is")
    p.add_argument("--model", choices=FORMULATIONS, default="rigid-body",
                   help="rotor formulation of the bench's plant")
    p.add_argument("--inner", choices=INNER_DECOUPLERS, default=None,
                   help="inner decoupler D of every design (default: damped)")
    p.add_argument("--outer", choices=OUTER_DECOUPLERS, default=None,
                   help="outer decoupler O of every design (default: paper)")
    p.add_argument("--outer-damping", type=damping_arg, default=None, metavar="ZETA",
                   help="its damping, with --outer rigid-body (default: 0)")
    add_params(p)
    add_digital(p, domain=None)
    add_dsp_noise(p)
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=1.0, metavar="HZ",
                   help="sweep start (default: 1 Hz)")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=1000.0,
                   metavar="HZ", help="sweep stop (default: 1000 Hz)")
    p.add_argument("--points", type=points_arg, default=31,
                   help="log-spaced points (default: 31)")
    p.add_argument("--verify", action="store_true",
                   help="also verify the retuned design: DSP margins at every break point "
                        "and robust stability over the parameter box (several seconds; "
                        "default: off)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write every design's curves and stability as JSON (default: none)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw the three designs' couplings (.png or .svg; default: none)")


def retune(args) -> int | None:
    """``mesg retune``: before, after and exact designs on the virtual bench."""
    if args.outer_damping is not None and args.outer != "rigid-body":
        raise refuse("retune", f"--outer-damping {args.outer_damping:g}", "damps the "
                     "rigid-body outer decoupler only; add --outer rigid-body")
    for option, allowed in (("json", (".json",)), ("plot", (".png", ".svg"))):
        value = getattr(args, option)
        if value is not None and Path(value).suffix.lower() not in allowed:
            raise UsageError(f"mesg retune: --{option} {value!r}: expected a "
                             f"{' or '.join(allowed)} file")
    options = digital_options(args)
    from mesg.bench.analyzer import SweepSettings
    from mesg.errors import ConfigurationError
    from mesg.ident.retune import retune_on_bench
    from mesg.loop import LoopOptions
    from mesg.params import load_params

    try:
        settings = SweepSettings(args.f_min, args.f_max, points=args.points)
    except ConfigurationError as exc:
        raise UsageError(f"mesg retune: {exc}") from None
    plant = load_params(args.params)
    before = load_params(args.nominal, base=plant) if args.nominal else plant
    after = load_params(args.identified, base=plant)
    base = LoopOptions("full", args.model, None, args.outer or "paper",
                       args.outer_damping or 0.0, args.inner or "damped")
    result = retune_on_bench(plant, before, after, options=base, settings=settings,
                             digital=options, rng=noise_rng(args))
    sys.stdout.write(retune_text(result, args))
    if args.verify:
        sys.stdout.write(_verification_text(plant, after, args.inner or "damped"))
    _write_retune(args, result)
    if not result.design("after").stable:
        from mesg.guard import EXIT_UNSTABLE

        sys.stderr.write("mesg: retune: the loop built from the identified set is not stable "
                         "on the bench (see above)\n")
        return EXIT_UNSTABLE
    return None


def _stability_text(design) -> str:
    return ", ".join(f"{test} {status.verdict}" for test, status in design.stability.items())


def retune_text(result, args) -> str:
    """The printed comparison of the three designs."""
    import numpy as np

    plant = result.design("exact").nominal.source
    f = result.frequency_hz
    lines = [f"retune on the virtual bench (plant: {plant}), "
             f"{f.size} points {f[0]:g}-{f[-1]:g} Hz; the DSP built from: "
             + "; ".join(f"{d.label} " + (f"the plant {plant}" if d.label == "exact" else
                                          d.nominal.source) for d in result.designs)]
    for d in result.designs:
        flag = "" if d.stable else " (UNSTABLE LOOP: its couplings are not measured)"
        lines.append(f"  {d.label}: {_stability_text(d)}{flag}")
    shown = np.unique(np.linspace(0, f.size - 1, min(f.size, 8)).round().astype(int))
    for quantity, heading in (("position_coupling_db", "position coupling pos_y/pos_x, "
                                                       "dB"),
                              ("position_attenuation_db", "position attenuation by D: "
                                                          "excite_x -> pos_y without D over "
                                                          "with D, dB (seed Figs. 6, 12)"),
                              ("outer_residual_db", "outer residual rate_out_x/rate_out_y "
                                                    "of outer-verify (what O removes), "
                                                    "dB")):
        lines.append(f"  {heading}:")
        lines.append("    " + f"{'f, Hz':>9}" + "".join(f"{d.label:>10}"
                                                       for d in result.designs))
        for i in shown:
            lines.append("    " + f"{f[i]:>9.4g}" + "".join(
                f"{getattr(d, quantity)[i]:>10.1f}" for d in result.designs))
    def gap(label: str, quantity: str) -> str:
        value = result.worst_gap_db(label, quantity)
        return f"{value:.3g} dB" if np.isfinite(value) else "not measured (unstable loop)"

    for label in ("before", "after"):
        lines.append(f"  worst |{label} - exact|: position coupling "
                     f"{gap(label, 'position_coupling_db')}, attenuation "
                     f"{gap(label, 'position_attenuation_db')}, outer residual "
                     f"{gap(label, 'outer_residual_db')}")
    return "\n".join(lines) + "\n"


def _verification_text(plant, identified, inner: str) -> str:
    from mesg.blocks.controller import design_controller
    from mesg.verification import verify_design

    verification = verify_design(identified, design_controller(identified), inner,
                                 plant=plant)
    if not verification.failures:
        return ("  the retuned design meets its specifications on the bench's plant: DSP "
                "margins at every break point, robust over the box\n")
    return "  the retuned design misses: " + "; ".join(verification.failures) + "\n"


def _write_retune(args, result) -> None:
    written = []
    if args.json:
        from mesg.io.sweep import write_json

        write_json(args.json, {
            "frequency_hz": result.frequency_hz.tolist(),
            "designs": [{"label": d.label, "stable": d.stable,
                         "stability": {t: s.to_dict() for t, s in d.stability.items()},
                         "position_coupling_db": d.position_coupling_db.tolist(),
                         "position_attenuation_db": d.position_attenuation_db.tolist(),
                         "outer_residual_db": d.outer_residual_db.tolist()}
                        for d in result.designs]})
        written.append(args.json)
    if args.plot:
        from mesg.ident.figure import retune_figure
        from mesg.io.atomic import write_atomic
        from mesg.io.run_plot import figure_format, render

        write_atomic(args.plot, render(retune_figure(result, "mesg retune: before, after "
                                                             "and exact designs on the "
                                                             "virtual bench"),
                                       figure_format(args.plot)))
        written.append(args.plot)
    if written:
        sys.stdout.write(f"wrote {', '.join(written)}\n")
