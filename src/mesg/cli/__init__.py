"""The ``mesg`` command line: parses, calls the library, prints or writes.

Every error the library raises on purpose (:class:`~mesg.errors.MesgError`) and every
argument error becomes one line on stderr and a non-zero exit status (2 for bad
arguments, 1 for bad input files or values, 3 for a result refused because its loop is
unstable — :mod:`mesg.guard`); warnings print as one line each. No traceback is shown:
an unexpected failure prints one line too and exits 70 (``MESG_DEBUG=1`` re-raises it).

Each subcommand is a handler in :data:`COMMANDS` (name -> function of the parsed
arguments returning the exit status, ``None`` for 0).
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from mesg import __version__
from mesg.cli.bench import BENCH_COMMANDS, add_bench_parsers
from mesg.cli.common import (
    GUARD_EPILOG,
    Parser,
    UsageError,
    add_allow_unstable,
    add_digital,
    add_inner,
    add_loop,
    add_params,
    build_loop,
    check_stability,
    digital_method,
    flag_csv,
    freq_list_arg,
    load_sets,
    parse_frequencies,
    points_arg,
    positive_float_arg,
    signed_list_arg,
    stability_flag,
    warn_stability,
)
from mesg.cli.design import DESIGN_COMMANDS, add_design_parsers
from mesg.digital import DigitalOptions, digital_frf
from mesg.digital.inputs import WAVEFORMS, make_waveform, read_profile_csv
from mesg.digital.simulate import simulate
from mesg.digital.stability import digital_stability
from mesg.errors import ConfigurationError, MesgError
from mesg.guard import EXIT_MARGINAL, EXIT_UNSTABLE, UnstableLoopError, loop_stability
from mesg.io import frf_to_csv, frf_to_json, strict_json, write_atomic
from mesg.io.atomic import OutputFolder
from mesg.io.run import format_run_summary, write_run, write_run_plot
from mesg.loop import INPUTS, Loop, closed_loop_frf
from mesg.margins import all_margins
from mesg.params import load_params
from mesg.report import write_report
from mesg.reproduction import reproduce
from mesg.stability import stability
from mesg.summary import (
    digital_stability_summary,
    format_params_text,
    format_stability_text,
    params_summary,
    stability_summary,
    with_break_points,
)
from mesg.verification import verify_design

EPILOG = f"""\
exit status:
  0    done (results of a marginal loop are printed and written, flagged)
  1    bad input file or value (one line on stderr)
  2    bad arguments
  {EXIT_UNSTABLE}    unstable loop: frf, sweep, turntable, vibration-table and compare refuse
       results of a loop that is unstable in the domain they evaluate (continuous, or
       the DSP with its --method) unless --allow-unstable (then flagged "(UNSTABLE
       LOOP)"); stability exits {EXIT_UNSTABLE} on an unstable verdict
  {EXIT_MARGINAL}    stability: marginal verdict; params: the design misses its specs
  70   internal error (one line on stderr)
  130  interrupted
simulate runs an unstable loop (to watch the rotor get lost), with a warning first.

environment:
  MESG_DEBUG=1  an internal error re-raises and shows its traceback instead of one line
"""

STABILITY_EPILOG = f"""\
exit status: 0 stable, {EXIT_UNSTABLE} unstable, {EXIT_MARGINAL} marginal (the text or JSON
report is printed in full in every case), 1 bad input file or value, 2 bad arguments
"""

SIMULATE_EPILOG = """\
An unstable loop (in the DSP, with its --method) is run all the same — a time run of an
unstable loop shows how the rotor is lost — after one warning line on stderr, and the
summary printed says "(UNSTABLE LOOP)" on each line (a marginal one "(MARGINAL LOOP)").
exit status: 0 done, 1 bad input file or value, 2 bad arguments
"""

_RAW = argparse.RawDescriptionHelpFormatter


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mesg``."""
    parser = Parser(prog="mesg", description="Torque-rebalance loops of dual-axis "
                     "spinning-rotor gyroscopes (default: the MESG of Sun et al. 2016).",
                    epilog=EPILOG, formatter_class=_RAW)
    parser.add_argument("--version", action="version", version=f"mesg {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    p = sub.add_parser("reproduce", help="rebuild the seed paper's analysis: figures, claims, "
                       "report")
    p.add_argument("--params", metavar="FILE",
                   help="TOML parameter file applied over the embedded seed Table 1")
    p.add_argument("--out", metavar="DIR", default="mesg-report",
                   help="output folder (default ./mesg-report)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    p = sub.add_parser("params", help="parameters, derived values, the controller and its "
                       "verification on the DSP loop (exit 4 when it misses its specs)")
    add_params(p)
    add_inner(p)
    p.add_argument("--tune", action="store_true",
                   help="search the lead ratio and the damped decoupler's knobs for the "
                        "largest DSP margins (mesg.tuning), then verify that design")
    p.add_argument("--format", choices=["text", "json"], default="text")

    p = sub.add_parser("frf", help="exact frequency responses of a loop",
                       epilog=GUARD_EPILOG, formatter_class=_RAW)
    add_loop(p)
    grid = p.add_mutually_exclusive_group(required=True)
    grid.add_argument("--freq-hz", type=freq_list_arg, metavar="F1,F2,...")
    grid.add_argument("--f-min", type=positive_float_arg("--f-min"), metavar="HZ")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), metavar="HZ")
    p.add_argument("--points", type=points_arg, default=200, metavar="N",
                   help="log-spaced points from --f-min to --f-max (default 200)")
    add_digital(p)
    p.add_argument("--format", choices=["csv", "json"],
                   help="output format (default: from --out's suffix, else csv)")
    p.add_argument("--out", metavar="FILE", help="write here (atomically) instead of stdout")
    add_allow_unstable(p)

    p = sub.add_parser("stability", help="every pole of the interconnection, verdict, margins",
                       epilog=STABILITY_EPILOG, formatter_class=_RAW)
    add_loop(p)
    add_digital(p)
    p.add_argument("--format", choices=["text", "json"], default="text")

    p = sub.add_parser("simulate", help="time-domain run of the 20 kHz digital loop",
                       epilog=SIMULATE_EPILOG, formatter_class=_RAW)
    add_loop(p)
    add_digital(p, with_domain=False)
    p.add_argument("--input", choices=list(INPUTS), required=True)
    p.add_argument("--waveform", choices=list(WAVEFORMS), default="sine")
    p.add_argument("--freq-hz", type=freq_list_arg, default=None, metavar="F[,F...]",
                   help="sine: F; chirp: F0,F1; multisine: F1,F2,...")
    amplitude = p.add_mutually_exclusive_group()
    amplitude.add_argument("--amplitude-dps", type=float, metavar="DPS",
                           help="rate amplitude, deg/s (ramp: deg/s per s)")
    amplitude.add_argument("--amplitude-mv", type=float, metavar="MV",
                           help="excitation amplitude, mV")
    p.add_argument("--duration-s", type=positive_float_arg("--duration-s"), default=1.0)
    p.add_argument("--start-s", type=float, default=0.0, help="step/ramp start time, s")
    p.add_argument("--profile", metavar="CSV", help="--waveform csv: columns time_s and "
                   "the input name (rad/s or V)")
    p.add_argument("--noise", type=float, default=0.0, metavar="V_PER_RTHZ",
                   help="white pick-off noise density at the ADC, V/sqrt(Hz)")
    p.add_argument("--adc-bits", type=int, default=None, help="ADC resolution (default ideal)")
    p.add_argument("--adc-range-v", type=float, default=10.0, help="ADC full scale +-V")
    p.add_argument("--seed", type=int, default=0, help="noise generator seed")
    p.add_argument("--initial-tilt-urad", type=signed_list_arg, default=None, metavar="X,Y",
                   help="rotor tilt relative to the case at t = 0, microradians")
    p.add_argument("--out", metavar="FILE", required=True, help="run.csv or run.npz")
    p.add_argument("--plot", metavar="PNG", help="also plot the outputs")

    add_bench_parsers(sub)
    add_design_parsers(sub)
    return parser


def _emit(text: str, out: str | None) -> None:
    if out is None:
        sys.stdout.write(text)
    else:
        write_atomic(out, text)


def _reproduce(args) -> None:
    def say(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"mesg: {line}\n")

    start = time.perf_counter()
    params = load_params(args.params)
    # Locked from here: a concurrent run into the same folder fails now, not at the end;
    # the report is built beside the folder and swapped in whole.
    with OutputFolder(args.out) as folder:
        say(f"reproducing the seed's analysis on {params.source}")
        rep = reproduce(params)
        say(f"analysis done in {time.perf_counter() - start:.1f} s; writing {args.out}")
        write_report(rep, folder, say)
    say(f"done in {time.perf_counter() - start:.1f} s")


def _simulate(args) -> None:
    out_lower = args.out.lower()
    if not out_lower.endswith((".csv", ".npz")):
        raise UsageError(f"mesg simulate: --out {args.out!r}: expected a .csv or .npz file")
    if args.plot is not None and os.path.realpath(args.plot) == os.path.realpath(args.out):
        raise UsageError(f"mesg simulate: --plot {args.plot!r}: is the --out file; the plot "
                         "needs a file of its own (e.g. run.png)")
    is_rate = args.input.startswith("rate")
    if is_rate and args.amplitude_mv is not None:
        raise UsageError("mesg simulate: --amplitude-mv is for excite_x/excite_y; use "
                          "--amplitude-dps for a rate input")
    if not is_rate and args.amplitude_dps is not None:
        raise UsageError("mesg simulate: --amplitude-dps is for rate_x/rate_y; use "
                          "--amplitude-mv for an excitation")
    amplitude = (math.radians(args.amplitude_dps if args.amplitude_dps is not None else 1.0)
                 if is_rate else 1e-3 * (args.amplitude_mv if args.amplitude_mv is not None
                                         else 5.0))
    for name in ("amplitude_dps", "amplitude_mv", "start_s", "noise", "adc_range_v"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise UsageError(f"mesg simulate: --{name.replace('_', '-')} {value!r}: expected "
                              "a finite number")
    profile = read_profile_csv(args.profile, args.input) if args.profile else None
    try:
        waveform = make_waveform(args.waveform, amplitude=amplitude,
                                 frequency_hz=() if args.freq_hz is None else tuple(args.freq_hz),
                                 duration_s=args.duration_s, start_s=args.start_s,
                                 profile=profile)
        options = DigitalOptions(method=digital_method(args), adc_bits=args.adc_bits,
                                 adc_range_v=args.adc_range_v, noise_v_per_rthz=args.noise)
    except ConfigurationError as exc:
        raise UsageError(f"mesg simulate: {exc}") from None
    loop = build_loop(args)
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if args.freq_hz is not None and np.max(args.freq_hz) >= nyquist:
        raise UsageError(f"mesg simulate: --freq-hz {np.max(args.freq_hz):g}: must lie below "
                          f"the Nyquist frequency {nyquist:g} Hz of the DSP")
    tilt = (0.0, 0.0)
    if args.initial_tilt_urad is not None:
        if len(args.initial_tilt_urad) != 2:
            raise UsageError(f"mesg simulate: --initial-tilt-urad needs X,Y; got "
                             f"{len(args.initial_tilt_urad)} values")
        tilt = tuple(1e-6 * float(v) for v in args.initial_tilt_urad)
    # A time run of an unstable loop is legitimate (to watch the rotor get lost): warn
    # before it, and flag its summary, but run it.
    status = loop_stability(loop, options)
    warn_stability(args.command, loop, status, "running it anyway (no steady state; the rotor "
                   f"may be lost); its summary is flagged{stability_flag(status)}")
    result = simulate(loop, args.duration_s, {args.input: waveform}, options=options,
                      initial_tilt_rad=tilt, rng=np.random.default_rng(args.seed))
    write_run(result, args.out)
    if args.plot:
        write_run_plot(result, args.plot, f"{args.input} {args.waveform}, {args.loop} loop, "
                       f"{args.model}")
    summary = format_run_summary(result, args.input, waveform, amplitude)
    if not status.stable:
        flag = stability_flag(status)
        summary = "".join(f"{line}{flag}\n" for line in
                          [f"loop: the {status.describe()}", *summary.splitlines()])
    sys.stdout.write(summary)


def _params(args) -> int:
    plant, nominal = load_sets(args)
    if args.tune and args.inner != "damped":
        raise UsageError("mesg params: --tune tunes the damped decoupler's knobs with the "
                         "lead; drop --inner seed")
    loop = Loop.build(plant, nominal=nominal)
    verification = verify_design(nominal, loop.design, args.inner, plant=plant)
    tuning, tuning_note = None, ""
    if args.tune and verification.meets_specs:
        tuning_note = ("--tune: the design already meets its specs with the knobs given; "
                       "nothing to tune\n")
    elif args.tune:
        from mesg.tuning import tune_design

        same = plant is nominal
        tuning = tune_design(nominal)
        nominal = tuning.params
        plant = nominal if same else replace(plant, controller=nominal.controller)
        loop = Loop.build(plant, nominal=nominal)
        verification = verify_design(nominal, loop.design, args.inner, plant=plant)
    summary = params_summary(plant, nominal, loop.design, verification)
    if tuning is not None:
        best = tuning.best
        summary["tuning"] = {
            "lead_ratio": best.lead_ratio, "inner_damping_ratio": best.inner_damping_ratio,
            "inner_damping_corner": best.inner_damping_corner,
            "candidates": [{"lead_ratio": c.lead_ratio,
                            "inner_damping_ratio": c.inner_damping_ratio,
                            "inner_damping_corner": c.inner_damping_corner,
                            "score": c.score if math.isfinite(c.score) else None}
                           for c in tuning.candidates]}
    text = format_params_text(summary) + tuning_note
    if tuning is not None:
        best = tuning.best
        text += ("tuned knobs (put them in the [controller] section of your file):\n"
                 if verification.meets_specs else
                 "--tune: no knobs of its grid meet the specs and hold the box; the best it "
                 "found (still 'no' above):\n")
        text += (f"  lead_ratio = {best.lead_ratio:g}\n"
                 f"  inner_damping_ratio = {best.inner_damping_ratio:g}\n"
                 f"  inner_damping_corner = {best.inner_damping_corner:g}\n")
    elif not verification.meets_specs and args.inner == "damped" \
            and not nominal.controller.explicit:
        text += "hint: mesg params --tune searches the lead and damping knobs for the specs\n"
    _emit(strict_json.dumps(summary) if args.format == "json" else text, None)
    return 0 if verification.meets_specs else EXIT_MARGINAL


def _frf(args) -> None:
    frequencies = parse_frequencies(args)
    method = digital_method(args)
    loop = build_loop(args)
    if args.domain == "continuous":
        status = check_stability(args, loop)
        frf = closed_loop_frf(loop, frequencies)
    else:
        options = DigitalOptions(method=method)
        status = check_stability(args, loop, options)
        frf = digital_frf(loop, frequencies, options)
    frf = replace(frf, metadata={**frf.metadata, "stability": status.to_dict()})
    fmt = args.format or ("json" if args.out and args.out.lower().endswith(".json")
                          else "csv")
    _emit(frf_to_json(frf) if fmt == "json" else flag_csv(frf_to_csv(frf), status), args.out)


STABILITY_EXIT = {"stable": 0, "unstable": EXIT_UNSTABLE, "marginal": EXIT_MARGINAL}


def _stability(args) -> int:
    method = digital_method(args)
    loop = build_loop(args)
    options = DigitalOptions(method=method)
    if args.domain == "continuous":
        report = stability(loop)
        summary = stability_summary(report)
    else:
        report = digital_stability(loop, options)
        summary = digital_stability_summary(report)
    # Margins are defined for a stable loop only (Nyquist about a stable closed loop).
    spec = loop.nominal.controller
    margins = all_margins(loop, options, domains=(args.domain,),
                          gain_db=spec.min_gain_margin_db,
                          phase_deg=spec.min_phase_margin_deg) \
        if report.verdict == "stable" else ()
    summary = with_break_points(summary, margins, spec.min_gain_margin_db,
                                spec.min_phase_margin_deg)
    _emit(strict_json.dumps(summary) if args.format == "json"
          else format_stability_text(summary), None)
    return STABILITY_EXIT[report.verdict]


#: Subcommand name -> handler (parsed arguments -> exit status, None for 0).
COMMANDS = {"reproduce": _reproduce, "params": _params, "frf": _frf, "stability": _stability,
            "simulate": _simulate, **BENCH_COMMANDS, **DESIGN_COMMANDS}


def _run(args) -> int:
    return COMMANDS[args.command](args) or 0


def _one_line(message: str) -> str:
    return message.replace("\r", "\\r").replace("\n", "\\n")


class Terminated(BaseException):
    """SIGTERM arrived: unwind like an interrupt, so that temporaries are removed."""


@contextlib.contextmanager
def _terminate_cleanly():
    """Turn SIGTERM into :class:`Terminated` while ``main`` runs (main thread only): the
    atomic writers remove their temporaries on the way out, as on SIGINT."""
    def handler(signum, frame):
        raise Terminated

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mesg`` console script; returns the exit status."""
    def show_warning(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(f"mesg: warning: {message}\n")

    parser = build_parser()
    with warnings.catch_warnings(), _terminate_cleanly():
        warnings.showwarning = show_warning
        try:
            args = parser.parse_args(argv)
            return _run(args)
        except Terminated:
            sys.stderr.write("mesg: terminated\n")
            return 143
        except UsageError as exc:
            sys.stderr.write(f"{exc}\n")
            return 2
        except UnstableLoopError as exc:
            sys.stderr.write(f"mesg: error: {_one_line(str(exc))}\n")
            return EXIT_UNSTABLE
        except MesgError as exc:
            sys.stderr.write(f"mesg: error: {_one_line(str(exc))}\n")
            return 1
        except KeyboardInterrupt:
            sys.stderr.write("mesg: interrupted\n")
            return 130
        except BrokenPipeError:
            return 0
        except Exception as exc:  # noqa: BLE001 - the CLI shows no traceback...
            if os.environ.get("MESG_DEBUG", "") not in ("", "0"):
                raise  # ... unless asked to (MESG_DEBUG=1)
            sys.stderr.write(f"mesg: internal error: {type(exc).__name__}: {exc}\n")
            return 70


