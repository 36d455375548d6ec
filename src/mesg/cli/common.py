"""What every ``mesg`` subcommand shares: the parser and its help layout, the one-line
usage error, the names the options offer, and the stability guard's messages.

Nothing here imports numpy, scipy, matplotlib or numba: ``mesg --help`` and argument
errors are answered from this module and :mod:`mesg.cli.options` alone (the handlers
import the library when they run).
"""

from __future__ import annotations

import argparse
import re
import sys
from typing import TYPE_CHECKING

from mesg.choices import (  # noqa: F401 - INPUTS ... re-exported for the option groups
    INPUTS,
    OUTPUTS,
    PRESET_CONFIGURATIONS,
    PREWARPED_METHODS,
    WAVEFORMS,
    Configuration,
    Formulation,
    InnerDecoupler,
    Method,
    OuterDecoupler,
    values,
)
from mesg.guard import EXIT_UNSTABLE, LoopStability, guard_loop, loop_label

if TYPE_CHECKING:
    from mesg.digital import DigitalOptions
    from mesg.loop import Loop

# The names the options offer: the library's own, from the module that imports nothing
# heavy (parsing arguments must not load the numerical core).
CONFIGURATIONS = values(Configuration)
FORMULATIONS = values(Formulation)
INNER_DECOUPLERS = values(InnerDecoupler)
OUTER_DECOUPLERS = values(OuterDecoupler)
METHODS = values(Method)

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


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and epilogs as written; each option's default appended to its help
    ("(default: ...)") unless the help already states it or there is none to state (a
    flag, a required option, an option whose absence the help explains)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" in text or not action.option_strings or action.required
                or action.default in (None, False, argparse.SUPPRESS)):
            return text
        return f"{text} (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse that reports an error as one line instead of usage + message, shows each
    option's default (:class:`HelpFormatter`), and reads a value such as ``-60,20,60`` or
    ``-inf`` as a value, not as an option."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d|\.\d|inf)[\w.,+\-]*$")

    def error(self, message: str):  # noqa: D102 - argparse API
        raise UsageError(f"{self.prog}: {message} (see '{self.prog} --help')")


def refuse(command: str, option: str, reason: str) -> UsageError:
    """The usage error of an option that has no effect where it was given."""
    return UsageError(f"mesg {command}: {option}: {reason}")


# --------------------------------------------------------------------------------------
# The stability guard, as the command line words it (the test is mesg.guard.guard_loop)
# --------------------------------------------------------------------------------------

def stability_flag(status: LoopStability | None) -> str:
    """`` (UNSTABLE LOOP)`` or `` (MARGINAL LOOP)`` for a printed line; empty when stable."""
    return "" if status is None else status.flag


def warn_stability(command: str, loop: Loop, status: LoopStability, consequence: str) -> None:
    """One warning line on stderr for a loop that is not stable (nothing when it is)."""
    if not status.stable:
        sys.stderr.write(f"mesg: warning: mesg {command}, {loop_label(loop)}: the "
                         f"{status.describe()}; {consequence}\n")


def check_stability(args, loop: Loop, options: DigitalOptions | None = None) -> LoopStability:
    """:func:`mesg.guard.guard_loop` for a command that prints or writes steady-state
    numbers: refused (exit status 3) unless ``--allow-unstable``; an unstable (allowed) or
    marginal loop gets one warning line, and the caller flags every output."""
    status = guard_loop(loop, options, what=f"mesg {args.command}, {loop_label(loop)}",
                        allow_unstable=getattr(args, "allow_unstable", False))
    warn_stability(args.command, loop, status, "its results are flagged" + status.flag)
    return status


def flag_csv(text: str, status: LoopStability | None) -> str:
    """CSV text with a leading ``# stability: ...`` comment line when the loop is not stable
    (mesg's CSV readers skip ``#`` lines); unchanged when stable."""
    if status is None or status.stable:
        return text
    return f"# stability: {status.describe()}{status.flag}\n{text}"


def emit(text: str, out: str | None = None) -> None:
    """Print ``text``, or write it atomically to ``out``."""
    if out is None:
        sys.stdout.write(text)
    else:
        from mesg.io.atomic import write_atomic

        write_atomic(out, text)
