"""The ``mesg`` command line: parses, calls the library, prints or writes.

Every error the library raises on purpose (:class:`~mesg.errors.MesgError`) and every
argument error becomes one line on stderr and a non-zero exit status (2 for bad
arguments, 1 for bad input files or values); warnings print as one line each. No
traceback is ever shown: an unexpected failure prints one line too and exits 70.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
import time
import warnings
from collections.abc import Sequence

import numpy as np

from mesg import __version__
from mesg.blocks.decouplers import OuterDecoupler
from mesg.blocks.rotor import Formulation
from mesg.digital import DigitalOptions, Method, digital_frf
from mesg.digital.inputs import WAVEFORMS, make_waveform, read_profile_csv
from mesg.digital.simulate import simulate
from mesg.digital.stability import digital_stability
from mesg.errors import ConfigurationError, MesgError, MesgWarning
from mesg.io import frf_to_csv, frf_to_json, strict_json, write_atomic
from mesg.io.run import format_run_summary, write_run, write_run_plot
from mesg.loop import INPUTS, Configuration, Loop, LoopOptions, closed_loop_frf
from mesg.params import load_params
from mesg.report import prepare_output_dir, write_report
from mesg.reproduction import reproduce
from mesg.stability import stability
from mesg.summary import (
    digital_stability_summary,
    format_params_text,
    format_stability_text,
    params_summary,
    stability_summary,
)

MAX_POINTS = 10_000_000


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    """argparse that reports an error as one line instead of usage + message, and reads
    a value such as ``-60,20,60`` or ``-inf`` as a value, not as an option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|inf)[\w.,+\-]*$")

    def error(self, message: str):  # noqa: D102 - argparse API
        raise _UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def _positive_float(option: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a finite number > 0")
        return value
    return parse


def _ratio(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--stiffness-comp {text!r}: expected a number "
                                         "(0 none, 1 proper)") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"--stiffness-comp {text!r}: expected a finite "
                                         "ratio >= 0 (0 none, 1 proper)")
    return value


def _points(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected an integer") from None
    if not 1 <= value <= MAX_POINTS:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected 1 to {MAX_POINTS}")
    return value


def _freq_list(text: str) -> np.ndarray:
    values = []
    for item in text.split(","):
        try:
            value = float(item)
        except ValueError:
            raise argparse.ArgumentTypeError(f"--freq-hz item {item!r}: expected a number") \
                from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"--freq-hz item {item!r}: expected a finite "
                                             "frequency > 0 Hz")
        values.append(value)
    return np.array(values)


def _add_params(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", metavar="FILE",
                        help="TOML parameter file applied over the embedded seed Table 1")
    parser.add_argument("--nominal", metavar="FILE",
                        help="TOML file applied over the --params set: what the designer "
                             "believes (designs Gc, builds Kc, D, O)")


def _add_loop(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--loop", choices=[c.value for c in Configuration], default="full")
    parser.add_argument("--model", choices=[f.value for f in Formulation],
                        default="rigid-body", help="rotor formulation of the true plant")
    parser.add_argument("--stiffness-comp", type=_ratio, metavar="K",
                        help="stiffness-compensation ratio: 0 none, 1 proper (default: 0 for "
                             "plain, 1 otherwise)")
    parser.add_argument("--outer", choices=[o.value for o in OuterDecoupler], default="paper",
                        help="outer decoupler of the full loop: the seed's Eq. 9 (exact for "
                             "the paper model) or the one exact for the rigid body")
    parser.add_argument("--outer-damping", type=float, default=0.0, metavar="ZETA",
                        help="damping ratio of the rigid-body outer decoupler (default 0)")
    _add_params(parser)


def _add_digital(parser: argparse.ArgumentParser, with_domain: bool = True) -> None:
    if with_domain:
        parser.add_argument("--domain", choices=["continuous", "digital"],
                            default="continuous",
                            help="the ideal continuous loop or its 20 kHz DSP implementation")
    parser.add_argument("--method", choices=[m.value for m in Method], default=None,
                        help="discretisation of Gc, D, O in the DSP (default tustin, "
                             "prewarped at the crossover); digital only")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mesg``."""
    parser = _Parser(prog="mesg", description="Torque-rebalance loops of dual-axis "
                     "spinning-rotor gyroscopes (default: the MESG of Sun et al. 2016).")
    parser.add_argument("--version", action="version", version=f"mesg {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("reproduce", help="rebuild the seed paper's analysis: figures, claims, "
                       "report")
    p.add_argument("--params", metavar="FILE",
                   help="TOML parameter file applied over the embedded seed Table 1")
    p.add_argument("--out", metavar="DIR", default="mesg-report",
                   help="output folder (default ./mesg-report)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")

    p = sub.add_parser("params", help="parameters, derived values and the controller")
    _add_params(p)
    p.add_argument("--format", choices=["text", "json"], default="text")

    p = sub.add_parser("frf", help="exact frequency responses of a loop")
    _add_loop(p)
    grid = p.add_mutually_exclusive_group(required=True)
    grid.add_argument("--freq-hz", type=_freq_list, metavar="F1,F2,...")
    grid.add_argument("--f-min", type=_positive_float("--f-min"), metavar="HZ")
    p.add_argument("--f-max", type=_positive_float("--f-max"), metavar="HZ")
    p.add_argument("--points", type=_points, default=200, metavar="N",
                   help="log-spaced points from --f-min to --f-max (default 200)")
    _add_digital(p)
    p.add_argument("--format", choices=["csv", "json"],
                   help="output format (default: from --out's suffix, else csv)")
    p.add_argument("--out", metavar="FILE", help="write here (atomically) instead of stdout")

    p = sub.add_parser("stability", help="every pole of the interconnection, verdict, margins")
    _add_loop(p)
    _add_digital(p)
    p.add_argument("--format", choices=["text", "json"], default="text")

    p = sub.add_parser("simulate", help="time-domain run of the 20 kHz digital loop")
    _add_loop(p)
    _add_digital(p, with_domain=False)
    p.add_argument("--input", choices=list(INPUTS), required=True)
    p.add_argument("--waveform", choices=list(WAVEFORMS), default="sine")
    p.add_argument("--freq-hz", type=_freq_list, default=None, metavar="F[,F...]",
                   help="sine: F; chirp: F0,F1; multisine: F1,F2,...")
    amplitude = p.add_mutually_exclusive_group()
    amplitude.add_argument("--amplitude-dps", type=float, metavar="DPS",
                           help="rate amplitude, deg/s (ramp: deg/s per s)")
    amplitude.add_argument("--amplitude-mv", type=float, metavar="MV",
                           help="excitation amplitude, mV")
    p.add_argument("--duration-s", type=_positive_float("--duration-s"), default=1.0)
    p.add_argument("--start-s", type=float, default=0.0, help="step/ramp start time, s")
    p.add_argument("--profile", metavar="CSV", help="--waveform csv: columns time_s and "
                   "the input name (rad/s or V)")
    p.add_argument("--noise", type=float, default=0.0, metavar="V_PER_RTHZ",
                   help="white pick-off noise density at the ADC, V/sqrt(Hz)")
    p.add_argument("--adc-bits", type=int, default=None, help="ADC resolution (default ideal)")
    p.add_argument("--adc-range-v", type=float, default=10.0, help="ADC full scale +-V")
    p.add_argument("--seed", type=int, default=0, help="noise generator seed")
    p.add_argument("--out", metavar="FILE", required=True, help="run.csv or run.npz")
    p.add_argument("--plot", metavar="PNG", help="also plot the outputs")

    from mesg.cli.bench import add_bench_parsers

    add_bench_parsers(sub)
    return parser


def _load(args) -> tuple:
    plant = load_params(args.params)
    nominal = load_params(args.nominal, base=plant) if args.nominal else plant
    return plant, nominal


def _method(args) -> str:
    """The discretisation method; refused with the continuous domain, where it would be
    silently meaningless."""
    if getattr(args, "domain", "digital") == "continuous" and args.method is not None:
        raise _UsageError(f"mesg {args.command}: --method {args.method} applies to the digital "
                          "loop; add --domain digital")
    return args.method or "tustin"


def _warn_if_unstable(loop: Loop, options) -> None:
    """An unstable digital loop has no steady-state response: say so next to the FRF."""
    from mesg.digital.model import digital_loop

    z = np.linalg.eigvals(digital_loop(loop, options).linear().A)
    worst = float(np.max(np.abs(z)))
    if worst > 1.0 + 1e-9:
        warnings.warn(f"the digital loop ({options.method.value}) is unstable (largest |z| = "
                      f"{worst:.6f}): its frequency response is not what a measurement would "
                      "show; see mesg stability --domain digital", MesgWarning, stacklevel=2)


def _loop(args) -> Loop:
    try:
        options = LoopOptions(args.loop, args.model, args.stiffness_comp, args.outer,
                              args.outer_damping)
    except ConfigurationError as exc:
        raise _UsageError(f"mesg {args.command}: {exc}") from None
    plant, nominal = _load(args)
    return Loop.build(plant, options, nominal=nominal)


def _frequencies(args) -> np.ndarray:
    if args.freq_hz is not None:
        if args.f_max is not None:
            raise _UsageError("mesg frf: --f-max: not allowed with --freq-hz")
        if np.any(np.diff(args.freq_hz) <= 0):
            raise _UsageError(f"mesg frf: --freq-hz {','.join(f'{f:g}' for f in args.freq_hz)}"
                              ": frequencies must be strictly increasing")
        return args.freq_hz
    if args.f_max is None:
        raise _UsageError("mesg frf: --f-min needs --f-max")
    if args.f_max <= args.f_min:
        raise _UsageError(f"mesg frf: --f-max {args.f_max:g}: must exceed --f-min "
                          f"{args.f_min:g}")
    return np.geomspace(args.f_min, args.f_max, args.points)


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
    prepare_output_dir(args.out)
    say(f"reproducing the seed's analysis on {params.source}")
    rep = reproduce(params)
    say(f"analysis done in {time.perf_counter() - start:.1f} s; writing {args.out}")
    write_report(rep, args.out, say)
    say(f"done in {time.perf_counter() - start:.1f} s")


def _simulate(args) -> None:
    out_lower = args.out.lower()
    if not out_lower.endswith((".csv", ".npz")):
        raise _UsageError(f"mesg simulate: --out {args.out!r}: expected a .csv or .npz file")
    is_rate = args.input.startswith("rate")
    if is_rate and args.amplitude_mv is not None:
        raise _UsageError("mesg simulate: --amplitude-mv is for excite_x/excite_y; use "
                          "--amplitude-dps for a rate input")
    if not is_rate and args.amplitude_dps is not None:
        raise _UsageError("mesg simulate: --amplitude-dps is for rate_x/rate_y; use "
                          "--amplitude-mv for an excitation")
    amplitude = (math.radians(args.amplitude_dps if args.amplitude_dps is not None else 1.0)
                 if is_rate else 1e-3 * (args.amplitude_mv if args.amplitude_mv is not None
                                         else 5.0))
    for name in ("amplitude_dps", "amplitude_mv", "start_s", "noise", "adc_range_v"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise _UsageError(f"mesg simulate: --{name.replace('_', '-')} {value!r}: expected "
                              "a finite number")
    profile = read_profile_csv(args.profile, args.input) if args.profile else None
    try:
        waveform = make_waveform(args.waveform, amplitude=amplitude,
                                 frequency_hz=() if args.freq_hz is None else tuple(args.freq_hz),
                                 duration_s=args.duration_s, start_s=args.start_s,
                                 profile=profile)
        options = DigitalOptions(method=_method(args), adc_bits=args.adc_bits,
                                 adc_range_v=args.adc_range_v, noise_v_per_rthz=args.noise)
    except ConfigurationError as exc:
        raise _UsageError(f"mesg simulate: {exc}") from None
    loop = _loop(args)
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if args.freq_hz is not None and np.max(args.freq_hz) >= nyquist:
        raise _UsageError(f"mesg simulate: --freq-hz {np.max(args.freq_hz):g}: must lie below "
                          f"the Nyquist frequency {nyquist:g} Hz of the DSP")
    result = simulate(loop, args.duration_s, {args.input: waveform}, options=options,
                      rng=np.random.default_rng(args.seed))
    write_run(result, args.out)
    if args.plot:
        write_run_plot(result, args.plot, f"{args.input} {args.waveform}, {args.loop} loop, "
                       f"{args.model}")
    sys.stdout.write(format_run_summary(result, args.input, waveform, amplitude))


def _run(args) -> None:
    if args.command == "reproduce":
        _reproduce(args)
    elif args.command == "params":
        plant, nominal = _load(args)
        loop = Loop.build(plant, nominal=nominal)
        summary = params_summary(plant, nominal, loop.design)
        _emit(strict_json.dumps(summary) if args.format == "json"
              else format_params_text(summary), None)
    elif args.command == "frf":
        frequencies = _frequencies(args)
        method = _method(args)
        loop = _loop(args)
        if args.domain == "continuous":
            frf = closed_loop_frf(loop, frequencies)
        else:
            options = DigitalOptions(method=method)
            _warn_if_unstable(loop, options)
            frf = digital_frf(loop, frequencies, options)
        fmt = args.format or ("json" if args.out and args.out.lower().endswith(".json")
                              else "csv")
        _emit(frf_to_json(frf) if fmt == "json" else frf_to_csv(frf), args.out)
    elif args.command == "stability":
        method = _method(args)
        loop = _loop(args)
        if args.domain == "continuous":
            summary = stability_summary(stability(loop))
        else:
            summary = digital_stability_summary(
                digital_stability(loop, DigitalOptions(method=method)))
        _emit(strict_json.dumps(summary) if args.format == "json"
              else format_stability_text(summary), None)
    elif args.command == "simulate":
        _simulate(args)
    else:
        from mesg.cli.bench import run_bench

        run_bench(args)


def _one_line(message: str) -> str:
    return message.replace("\r", "\\r").replace("\n", "\\n")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mesg`` console script; returns the exit status."""
    def show_warning(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(f"mesg: warning: {message}\n")

    parser = build_parser()
    with warnings.catch_warnings():
        warnings.showwarning = show_warning
        try:
            args = parser.parse_args(argv)
            _run(args)
        except _UsageError as exc:
            sys.stderr.write(f"{exc}\n")
            return 2
        except MesgError as exc:
            sys.stderr.write(f"mesg: error: {_one_line(str(exc))}\n")
            return 1
        except KeyboardInterrupt:
            sys.stderr.write("mesg: interrupted\n")
            return 130
        except BrokenPipeError:
            return 0
        except Exception as exc:  # noqa: BLE001 - the CLI never shows a traceback
            sys.stderr.write(f"mesg: internal error: {type(exc).__name__}: {exc}\n")
            return 70
    return 0


