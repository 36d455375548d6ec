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
from pathlib import Path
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
  lines, "stability" in JSON (FRF metadata, summaries), a "# stability: ..."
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


# --------------------------------------------------------------------------------------
# The loop a result comes from, as a heading names it
# --------------------------------------------------------------------------------------

def loop_name(loop: Loop) -> str:
    """The loop's blocks: configuration, formulation, stiffness-compensation ratio, and
    the inner and outer decouplers when the loop has them (:func:`mesg.guard.loop_label`).
    """
    return loop_label(loop)


def _prewarp_hz(loop: Loop, options: DigitalOptions) -> float | None:
    """The prewarp / gain-match frequency in force (None when it cannot be resolved:
    the library refuses that loop with its own message)."""
    from mesg.digital.model import prewarp_frequency
    from mesg.errors import ConfigurationError

    try:
        return prewarp_frequency(loop, options)
    except ConfigurationError:
        return None


def domain_text(loop: Loop, options: DigitalOptions | None) -> str:
    """``continuous``, or the DSP as it is built: ``digital (tustin prewarped at 1253 Hz,
    the design's crossover; 20000 Hz, compute delay 0.25 samples)``, with the ADC's
    word length and the pick-off noise when there are any."""
    if options is None:
        return "continuous"
    method = options.method.value
    words = [method]
    if method in PREWARPED_METHODS:
        hz = _prewarp_hz(loop, options)
        if hz is not None:
            how = " prewarped" if method == "tustin" else ", gain matched"
            words = [f"{method}{how} at {hz:.4g} Hz"
                     + (", the design's crossover" if options.prewarp_hz is None else "")]
    e = loop.plant.electronics
    details = [f"{e.sample_rate_hz:g} Hz", f"compute delay {e.compute_delay_samples:g} samples"]
    if options.adc_bits is not None:
        details.append(f"ADC {options.adc_bits} bits over +-{options.adc_range_v:g} V")
    if options.noise_v_per_rthz:
        details.append(f"pick-off noise {options.noise_v_per_rthz:g} V/sqrt(Hz)")
    return f"digital ({words[0]}; {', '.join(details)})"


def sets_text(loop: Loop) -> str:
    """The parameter sets: ``parameters: SOURCE``, or the true plant's and the nominal
    set's (which designs Gc and builds Kc, D and O) when they differ."""
    plant, nominal = loop.plant, loop.nominal
    if nominal is plant or nominal.source == plant.source:
        return f"parameters: {plant.source}"
    return (f"true plant: {plant.source}; nominal (designs Gc, builds Kc, D, O): "
            f"{nominal.source}")


def loop_heading(loop: Loop, options: DigitalOptions | None = None) -> str:
    """Everything that names the loop a result comes from, in one line: its blocks
    (:func:`loop_name`), the domain (:func:`domain_text`) and the parameter sets
    (:func:`sets_text`)."""
    return f"{loop_name(loop)}, {domain_text(loop, options)}; {sets_text(loop)}"


def loop_record(loop: Loop, options: DigitalOptions | None = None) -> dict:
    """:func:`loop_heading` as JSON-ready fields (``label`` is the heading itself)."""
    o = loop.options
    record = {"label": loop_heading(loop, options),
              "configuration": o.configuration.value, "model": o.formulation.value,
              "stiffness_comp": o.k,
              "inner": o.inner.value if o.configuration.has_inner else None,
              "outer": o.outer.value if o.configuration.has_outer else None,
              "outer_damping": o.outer_damping if o.configuration.has_outer
              and o.outer.value == "rigid-body" else None,
              "domain": "continuous" if options is None else "digital",
              "parameters": loop.plant.source, "nominal": loop.nominal.source}
    if options is not None:
        e = loop.plant.electronics
        record.update(method=options.method.value,
                      prewarp_hz=_prewarp_hz(loop, options)
                      if options.method.value in PREWARPED_METHODS else None,
                      sample_rate_hz=e.sample_rate_hz,
                      compute_delay_samples=e.compute_delay_samples)
    return record


def flag_csv(text: str, status: LoopStability | None) -> str:
    """CSV text with a ``# stability: ...`` comment line right after the column names
    when the loop is not stable (mesg's CSV readers skip ``#`` lines, and
    ``loadtxt(skiprows=1, comments="#")`` still reads the table); unchanged when
    stable."""
    if status is None or status.stable:
        return text
    names, _, rest = text.partition("\n")
    return f"{names}\n# stability: {status.describe()}{status.flag}\n{rest}"


FRF_FILE_FORMATS = {".csv": "csv", ".json": "json"}
"""The extensions of mesg's FRF files and the format each holds."""


def frf_out_format(command: str, out: str | None, given: str | None = None) -> str:
    """``csv`` or ``json`` for an FRF written to ``out`` (``given``: the ``--format``
    asked for; csv on stdout without either). A UsageError before anything runs for
    another extension, or an extension that contradicts ``given``."""
    if out is None:
        return given or "csv"
    suffix = Path(out).suffix.lower()
    if suffix not in FRF_FILE_FORMATS:
        raise UsageError(f"mesg {command}: --out {out!r}: extension {suffix or '(none)'!r}: "
                         f"expected {' or '.join(FRF_FILE_FORMATS)} (mesg's FRF CSV or JSON)")
    implied = FRF_FILE_FORMATS[suffix]
    if given is not None and given != implied:
        raise UsageError(f"mesg {command}: --format {given} with --out {out!r}: the "
                         f"extension says {implied}; give a .{given} file or --format "
                         f"{implied}")
    return implied


def emit(text: str, out: str | None = None) -> None:
    """Print ``text``, or write it atomically to ``out``."""
    if out is None:
        sys.stdout.write(text)
    else:
        from mesg.io.atomic import write_atomic

        write_atomic(out, text)
