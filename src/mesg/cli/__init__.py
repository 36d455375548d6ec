"""The ``mesg`` command line: parses, calls the library, prints or writes.

Every error the library raises on purpose (:class:`~mesg.errors.MesgError`) and every
argument error becomes one line on stderr and a non-zero exit status (2 for bad
arguments, 1 for bad input files or values, 3 for a result refused because its loop is
unstable — :mod:`mesg.guard`); warnings print as one line each. No traceback is shown:
an unexpected failure prints one line too and exits 70 (``--traceback`` or
``MESG_DEBUG=1`` re-raises it).

Each subcommand is one row of :data:`COMMANDS`: its help line, its epilog, the function
declaring its options and its handler (parsed arguments -> exit status, None for 0).
Parsing imports neither the numerical core nor scipy, matplotlib or numba; a handler
imports what it uses when it runs.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NoReturn

from mesg import __version__
from mesg.cli import bench, core, design, dsp, ident, noise, tolerance
from mesg.cli import calibrate as calibrate_command
from mesg.cli import fit as fit_command
from mesg.cli.common import GUARD_EPILOG, HelpFormatter, Parser, UsageError
from mesg.errors import MesgError
from mesg.guard import EXIT_MARGINAL, EXIT_UNSTABLE, UnstableLoopError

EPILOG = f"""\
exit status:
  0    done (results of a marginal loop are printed and written, flagged)
  1    bad input file or value (one line on stderr)
  2    bad arguments, or an option that has no effect where it is given (one line)
  {EXIT_UNSTABLE}    unstable loop: frf, sweep, turntable, vibration-table and compare refuse
       results of a loop that is unstable in the domain they evaluate (continuous, or
       the DSP with its --method) unless --allow-unstable (then flagged "(UNSTABLE
       LOOP)"); stability exits {EXIT_UNSTABLE} on an unstable verdict
  {EXIT_MARGINAL}    stability: marginal verdict; params: the design misses its specs
  70   internal error (one line on stderr; --traceback or MESG_DEBUG=1 shows it whole)
  130  interrupted
simulate runs an unstable loop (to watch the rotor get lost), with a warning first.

debugging:
  --traceback   an internal error re-raises and shows its traceback instead of one line
                (before or after the subcommand: mesg --traceback frf ...)
  MESG_DEBUG=1  the same, from the environment
"""


@dataclass(frozen=True)
class Command:
    """One subcommand: what ``mesg --help`` says of it, its options, its handler."""

    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int | None]
    epilog: str | None = None


#: Subcommand name -> :class:`Command`; the one table of the command line.
COMMANDS: dict[str, Command] = {
    "reproduce": Command("rebuild the seed paper's analysis: figures, claims, report",
                         core.add_reproduce, core.reproduce),
    "params": Command("parameters, derived values, the controller and its verification on "
                      "the DSP loop (exit 4 when it misses its specs)",
                      core.add_params_command, core.params),
    "frf": Command("exact frequency responses of a loop", core.add_frf, core.frf,
                   GUARD_EPILOG),
    "stability": Command("every pole of the interconnection, verdict, margins",
                         core.add_stability, core.stability, core.STABILITY_EPILOG),
    "simulate": Command("time-domain run of the 20 kHz digital loop", core.add_simulate,
                        core.simulate, core.SIMULATE_EPILOG),
    "sweep": Command("virtual swept-sine analyzer running a seed procedure", bench.add_sweep,
                     bench.sweep, GUARD_EPILOG),
    "turntable": Command("constant-rate tests: scale factor, linearity, range",
                         bench.add_turntable, bench.turntable, GUARD_EPILOG),
    "vibration-table": Command("sinusoidal rate with installation misalignment: where is "
                               "the decoupling visible?", bench.add_vibration, bench.vibration,
                               GUARD_EPILOG),
    "import": Command("read an analyzer file (SDF, DSA ASCII, CSV) as an FRF",
                      bench.add_import, bench.import_file),
    "compare": Command("a measured FRF against the model: overlay and errors",
                       bench.add_compare, bench.compare, GUARD_EPILOG),
    "identify": Command("the physical parameters (Je, C, H, lambda, Kn, gains, delay) from "
                        "measured FRFs, several tests at once: estimates with intervals, "
                        "what the data cannot determine", ident.add_identify, ident.identify,
                        ident.IDENTIFY_EPILOG),
    "retune": Command("rebuild Kc, D and O from an identified set and measure on the virtual "
                      "bench the couplings before, after and with the exact parameters",
                      ident.add_retune, ident.retune, ident.RETUNE_EPILOG),
    "calibrate": Command("stiffness: the compensation ratio k* (net spring 0) from "
                         "closed-loop sweeps at several k, their scores, the stiffness "
                         "increase, the calibrated parameter file",
                         calibrate_command.add_calibrate, calibrate_command.calibrate,
                         calibrate_command.CALIBRATE_EPILOG),
    "fit": Command("a stable rational model of a measured path by vector fitting: "
                   "--order N or --auto", fit_command.add_fit, fit_command.fit,
                   fit_command.FIT_EPILOG),
    "export": Command("the DSP side of the loop as C99 (float64, float32, Q31, Q15)",
                      dsp.add_export, dsp.export, dsp.EXPORT_EPILOG),
    "quantize": Command("what each word length does to the loop: hidden mode, decoupling, "
                        "roundoff noise; the shortest that meets the specs",
                        dsp.add_quantize, dsp.quantize, dsp.QUANTIZE_EPILOG),
    "robustness": Command("worst-case stability and margins of the design over a parameter "
                          "box (vertices, then a local search), and 2-D stability maps",
                          design.add_robustness, design.robustness, design.ROBUSTNESS_EPILOG),
    "tolerance": Command("Monte Carlo of one fixed design over a population of rotors: "
                         "yield, what drives it, worst cases (in-process, processes, dask)",
                         tolerance.add_tolerance, tolerance.tolerance,
                         tolerance.TOLERANCE_EPILOG),
    "noise": Command("every noise source through the exact loop and a simulated record: "
                     "spectra, Allan deviation, IEEE 952 coefficients, disturbance tones",
                     noise.add_noise, noise.noise, noise.NOISE_EPILOG),
    "datasheet": Command("the figures of merit in one table: ARW, bias instability, RRW, "
                         "resolution, bandwidth, peak, notches, phase, scale factor, "
                         "nonlinearity, asymmetry, coupling, range", noise.add_noise,
                         noise.datasheet, noise.NOISE_EPILOG),
}

_TRACEBACK_HELP = "show the traceback of an internal error instead of one line (as MESG_DEBUG=1)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``mesg``, built from :data:`COMMANDS`."""
    parser = Parser(prog="mesg", description="Torque-rebalance loops of dual-axis "
                    "spinning-rotor gyroscopes (default: the MESG of Sun et al. 2016).",
                    epilog=EPILOG, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"mesg {__version__}")
    parser.add_argument("--traceback", action="store_true", help=_TRACEBACK_HELP)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.help, description=command.help,
                           epilog=command.epilog, formatter_class=HelpFormatter)
        command.add_arguments(p)
        # also accepted after the subcommand; SUPPRESS keeps the global one when absent
        p.add_argument("--traceback", action="store_true", default=argparse.SUPPRESS,
                       help=_TRACEBACK_HELP)
    return parser


def _run(args) -> int:
    return COMMANDS[args.command].run(args) or 0


def _one_line(message: str) -> str:
    return message.replace("\r", "\\r").replace("\n", "\\n")


def _show_tracebacks(args) -> bool:
    return getattr(args, "traceback", False) or \
        os.environ.get("MESG_DEBUG", "") not in ("", "0")


class Terminated(BaseException):
    """SIGTERM arrived: unwind like an interrupt, so that temporaries are removed."""


@contextlib.contextmanager
def _terminate_cleanly(process_entry: bool = False):
    """Turn SIGTERM into :class:`Terminated` while ``main`` runs (main thread only): the
    atomic writers remove their temporaries on the way out, as on SIGINT.

    ``process_entry`` (``main`` of the ``mesg`` process itself, not a call from Python):
    afterwards, a SIGTERM while the interpreter shuts down (a few hundred ms with numba
    loaded) ends the process at once with the command's status, as the command is done
    and its outputs are whole, instead of killing it by the signal or raising in
    finalisation."""
    status = {"code": 143}  # the command's status once it is known

    def handler(signum, frame):
        raise Terminated

    def finished(signum, frame):
        os._exit(status["code"])

    try:
        previous = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        yield status
        return
    try:
        yield status
    finally:
        signal.signal(signal.SIGTERM, finished if process_entry else previous)


def _caused_by(exc: BaseException, kind: type[BaseException]) -> bool:
    """Whether ``kind`` is in the chain of causes and contexts of ``exc``."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, kind):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``mesg ARGV`` (default ``sys.argv[1:]``) and return its exit status; signal
    handlers are restored afterwards (callable from Python, as the tests do)."""
    with _terminate_cleanly() as status:
        status["code"] = _main(argv)
        return status["code"]


def entry() -> NoReturn:
    """The ``mesg`` process (``python -m mesg.cli``; the console script's target): run
    ``main`` on ``sys.argv``, then end the process at once.

    Once the command is done its outputs are written whole and closed; what is left is
    the interpreter's teardown of numba, scipy and matplotlib objects, which takes a few
    hundred ms (longer than ``mesg --help`` itself) and during which a SIGTERM would kill
    the process by the signal. So: flush stdout and stderr, run the ``atexit`` hooks,
    and exit with the status (a SIGTERM after the command also exits with it).
    """
    import atexit

    with _terminate_cleanly(process_entry=True) as status:
        status["code"] = _main(None)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    atexit._run_exitfuncs()
    os._exit(status["code"])


def _parse(argv: Sequence[str] | None) -> argparse.Namespace:
    """The arguments; an unknown option after a subcommand is that subcommand's error,
    pointing at its own help (argparse leaves it to the top-level parser, whose help
    does not list the subcommand's options)."""
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:
        command = getattr(args, "command", None)
        prog = f"mesg {command}" if command else "mesg"
        raise UsageError(f"{prog}: unrecognized arguments: {' '.join(extras)} "
                         f"(see '{prog} --help')")
    return args


def _main(argv: Sequence[str] | None) -> int:
    def show_warning(message, category, filename, lineno, file=None, line=None):
        sys.stderr.write(f"mesg: warning: {message}\n")

    args = None
    with warnings.catch_warnings():
        warnings.showwarning = show_warning
        try:
            args = _parse(argv)
            code = _run(args)
            sys.stdout.flush()  # a closed pipe shows here, inside the handlers below
            return code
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
            if _caused_by(exc, Terminated):
                # SIGTERM inside an import or a class body: Python wraps the Terminated
                # (RuntimeError from __set_name__, numpy's ImportError); it is still one.
                sys.stderr.write("mesg: terminated\n")
                return 143
            if _show_tracebacks(args):
                raise  # ... unless asked to (--traceback, MESG_DEBUG=1)
            sys.stderr.write(f"mesg: internal error: {type(exc).__name__}: {exc}\n")
            return 70
