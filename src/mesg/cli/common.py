"""Argument parsing helpers shared by the ``mesg`` subcommands, and the stability guard
every command that reports steady-state numbers passes (no command logic)."""

from __future__ import annotations

import argparse
import math
import re
import sys

import numpy as np

from mesg.blocks.decouplers import InnerDecoupler, OuterDecoupler
from mesg.blocks.rotor import Formulation
from mesg.digital import Method
from mesg.errors import ConfigurationError
from mesg.guard import EXIT_UNSTABLE, LoopStability, loop_stability, require_stable
from mesg.loop import Configuration, Loop, LoopOptions
from mesg.params import load_params

MAX_POINTS = 10_000_000

GUARD_EPILOG = f"""\
stability guard:
  The loop this command evaluates is checked first, in the domain evaluated (the
  continuous model; or the DSP with its --method, which is what the virtual bench runs).
  Unstable: one line on stderr naming the loop, the domain and the largest Re(p) or |z|,
  and exit status {EXIT_UNSTABLE} (nothing is computed or written), unless --allow-unstable:
  then it runs, warns on stderr, and flags every output: "(UNSTABLE LOOP)" on printed
  lines, "stability" in JSON (FRF metadata, summaries), a leading "# stability: ..."
  comment line in CSV. A marginal loop is not refused but flagged the same way
  ("(MARGINAL LOOP)").

exit status: 0 done, 1 bad input file or value, 2 bad arguments,
  {EXIT_UNSTABLE} the loop is unstable (refused; see above)
"""


class UsageError(Exception):
    """A bad argument or argument combination: one line, exit status 2."""


class Parser(argparse.ArgumentParser):
    """argparse that reports an error as one line instead of usage + message, and reads
    a value such as ``-60,20,60`` or ``-inf`` as a value, not as an option."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|inf)[\w.,+\-]*$")

    def error(self, message: str):  # noqa: D102 - argparse API
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def positive_float_arg(option: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a finite number > 0")
        return value
    return parse


def ratio_arg(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--stiffness-comp {text!r}: expected a number "
                                         "(0 none, 1 proper)") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"--stiffness-comp {text!r}: expected a finite "
                                         "ratio >= 0 (0 none, 1 proper)")
    return value


def points_arg(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected an integer") from None
    if not 1 <= value <= MAX_POINTS:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected 1 to {MAX_POINTS}")
    return value


def freq_list_arg(text: str) -> np.ndarray:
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


def add_params(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--params", metavar="FILE",
                        help="TOML parameter file applied over the embedded seed Table 1")
    parser.add_argument("--nominal", metavar="FILE",
                        help="TOML file applied over the --params set: what the designer "
                             "believes (designs Gc, builds Kc, D, O)")


def add_loop(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--loop", choices=[c.value for c in Configuration], default="full")
    parser.add_argument("--model", choices=[f.value for f in Formulation],
                        default="rigid-body", help="rotor formulation of the true plant")
    parser.add_argument("--stiffness-comp", type=ratio_arg, metavar="K",
                        help="stiffness-compensation ratio: 0 none, 1 proper (default: 0 for "
                             "plain, 1 otherwise)")
    parser.add_argument("--outer", choices=[o.value for o in OuterDecoupler], default="paper",
                        help="outer decoupler of the full loop: the seed's Eq. 9 (exact for "
                             "the paper model) or the one exact for the rigid body")
    parser.add_argument("--outer-damping", type=float, default=0.0, metavar="ZETA",
                        help="damping ratio of the rigid-body outer decoupler (default 0)")
    add_inner(parser)
    add_params(parser)


def add_inner(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--inner", choices=[d.value for d in InnerDecoupler],
                        default=InnerDecoupler.DAMPED.value,
                        help="inner decoupler D(s) of the inner and full loops: 'damped' "
                             "(default: the seed's D with band-limited added damping of the "
                             "hidden nutation mode, the robust design) or 'seed' (Eq. 7)")


def add_digital(parser: argparse.ArgumentParser, with_domain: bool = True) -> None:
    if with_domain:
        parser.add_argument("--domain", choices=["continuous", "digital"],
                            default="continuous",
                            help="the ideal continuous loop or its 20 kHz DSP implementation")
    parser.add_argument("--method", choices=[m.value for m in Method], default=None,
                        help="discretisation of Gc, D, O in the DSP (default tustin, "
                             "prewarped at the crossover); digital only")


def load_sets(args) -> tuple:
    plant = load_params(args.params)
    nominal = load_params(args.nominal, base=plant) if args.nominal else plant
    return plant, nominal


def digital_method(args) -> str:
    """The discretisation method; refused with the continuous domain, where it would be
    silently meaningless."""
    if getattr(args, "domain", "digital") == "continuous" and args.method is not None:
        raise UsageError(f"mesg {args.command}: --method {args.method} applies to the digital "
                          "loop; add --domain digital")
    return args.method or "tustin"


def add_allow_unstable(parser: argparse.ArgumentParser) -> None:
    """``--allow-unstable``, on every command that refuses the results of an unstable loop."""
    parser.add_argument("--allow-unstable", action="store_true",
                        help="give the results even when the loop is unstable in the domain "
                             "evaluated, every output flagged (UNSTABLE LOOP), instead of "
                             f"exiting with status {EXIT_UNSTABLE}")


def loop_name(loop: Loop) -> str:
    """The loop as the command line names it: configuration, formulation, k, and the
    inner decoupler when the loop has one."""
    options = loop.options
    inner = f", inner {options.inner.value}" if options.configuration.has_inner else ""
    return (f"the {options.configuration.value} loop ({options.formulation.value}, "
            f"stiffness-comp {options.k:g}{inner})")


def stability_flag(status: LoopStability | None) -> str:
    """`` (UNSTABLE LOOP)`` or `` (MARGINAL LOOP)`` for a printed line; empty when stable."""
    if status is None or status.stable:
        return ""
    return f" ({status.verdict.upper()} LOOP)"


def warn_stability(command: str, loop: Loop, status: LoopStability, consequence: str) -> None:
    """One warning line on stderr for a loop that is not stable (nothing when it is)."""
    if not status.stable:
        sys.stderr.write(f"mesg: warning: mesg {command}, {loop_name(loop)}: the "
                         f"{status.describe()}; {consequence}\n")


def check_stability(args, loop: Loop, options=None) -> LoopStability:
    """The guard of a command that prints or writes numbers from a steady state: the
    stability of ``loop`` in the domain evaluated (continuous, or the DSP when ``options``
    is given), checked before anything is computed.

    Unstable: :class:`~mesg.guard.UnstableLoopError` (exit status 3) unless
    ``--allow-unstable``; unstable (allowed) or marginal: one warning line, and the caller
    flags every output with the returned status.
    """
    status = loop_stability(loop, options)
    require_stable(status, f"mesg {args.command}, {loop_name(loop)}",
                   getattr(args, "allow_unstable", False))
    warn_stability(args.command, loop, status,
                   "its results are flagged" + stability_flag(status))
    return status


def flag_csv(text: str, status: LoopStability | None) -> str:
    """CSV text with a leading ``# stability: ...`` comment line when the loop is not stable
    (mesg's CSV readers skip ``#`` lines); unchanged when stable."""
    if status is None or status.stable:
        return text
    return f"# stability: {status.describe()}{stability_flag(status)}\n{text}"


def build_loop(args) -> Loop:
    try:
        options = LoopOptions(args.loop, args.model, args.stiffness_comp, args.outer,
                              args.outer_damping, args.inner)
    except ConfigurationError as exc:
        raise UsageError(f"mesg {args.command}: {exc}") from None
    plant, nominal = load_sets(args)
    return Loop.build(plant, options, nominal=nominal)


def parse_frequencies(args) -> np.ndarray:
    if args.freq_hz is not None:
        if args.f_max is not None:
            raise UsageError("mesg frf: --f-max: not allowed with --freq-hz")
        if np.any(np.diff(args.freq_hz) <= 0):
            raise UsageError(f"mesg frf: --freq-hz {','.join(f'{f:g}' for f in args.freq_hz)}"
                              ": frequencies must be strictly increasing")
        return args.freq_hz
    if args.f_max is None:
        raise UsageError("mesg frf: --f-min needs --f-max")
    if args.f_max <= args.f_min:
        raise UsageError(f"mesg frf: --f-max {args.f_max:g}: must exceed --f-min "
                          f"{args.f_min:g}")
    return np.geomspace(args.f_min, args.f_max, args.points)


def signed_list_arg(text: str) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers separated by commas") \
            from None
    if not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"{text!r}: expected finite numbers")
    return values
