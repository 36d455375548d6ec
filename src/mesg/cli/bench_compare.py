"""``mesg compare``: a measured FRF against the model of the loop it was measured on.

The model's loop is the loop options given; where an option is not given, the loop the
file names (the metadata of mesg's CSV and JSON files, :mod:`mesg.io.file_loop`: its
configuration, rotor model, decouplers, domain and DSP method). An option that
contradicts the file is refused in one line naming both. A file that names no loop (an
analyzer's, an older mesg's) is compared with the defaults, and the printed line says
which loop that was. :func:`loop_from_files` is the rule, shared with ``mesg identify``.

The handlers import the library when they run.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from mesg.cli.common import (
    INPUTS,
    OUTPUTS,
    UsageError,
    check_stability,
    loop_name,
)
from mesg.cli.options import (
    DEFAULT_LOOP,
    add_allow_unstable,
    add_digital,
    add_loop,
    build_loop,
    digital_options,
    positive_float_arg,
    refuse_unused,
)

#: What a loop option of ``compare`` defaults to when the measured file names no loop
#: (the options whose argparse default is a value elsewhere: here None until resolved).
FILE_FALLBACKS = {"loop": DEFAULT_LOOP, "model": "rigid-body", "domain": "continuous"}
#: The options ``compare`` takes from the measured file when they are not given.
FILE_OPTIONS = ("loop", "model", "stiffness_comp", "inner", "outer", "outer_damping",
                "domain", "method", "prewarp_hz")
_FROM_FILE = "the measured file's header (mesg's CSV, JSON)"


def defaults_from_file(parser: argparse.ArgumentParser, dests: Sequence[str],
                       fallbacks: Mapping[str, str]) -> None:
    """Make the options ``dests`` of ``parser`` default to the measured file's loop: an
    argparse default of None (so that a given value can be told from the default), and
    the help saying so; ``fallbacks``: what an option falls back to without one."""
    for action in parser._actions:
        if action.dest not in dests:
            continue
        action.default = None
        text = action.help or ""
        if "(default: " in text:
            action.help = text.replace("(default: ", f"(default: {_FROM_FILE}; else ", 1)
        else:
            fallback = fallbacks.get(action.dest, "none")
            action.help = f"{text} (default: {_FROM_FILE}; else {fallback})"


def read_or_error(path):
    """The FRF of ``path`` (:func:`mesg.io.analyzer.read_measured`) and None, or None
    and the error reading it raised: the options are checked before a bad file is named
    (a usage error, exit 2, comes first)."""
    from mesg.errors import MeasuredDataError
    from mesg.io.analyzer import read_measured

    try:
        return read_measured(path), None
    except MeasuredDataError as exc:
        return None, exc


def loop_from_files(args, command: str, files: Sequence[tuple[str, Mapping]],
                    dests: Sequence[str]) -> dict[str, str]:
    """Take the loop options ``dests`` that are not given from the loops the files name,
    and refuse one that contradicts a file.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options; each of ``dests`` that is None is set from the first file
        naming it.
    command : str
        For the messages.
    files : sequence of (str, mapping)
        Each file's name and :func:`mesg.io.file_loop.named_loop` (key -> value).
    dests : sequence of str
        The options to resolve (attribute names: ``loop``, ``model``, ...).

    Returns
    -------
    dict of str to str
        dest -> the file it was taken from.

    Raises
    ------
    UsageError
        A given option, or the loop an earlier file names, contradicts a file's: one
        line naming both.
    """
    from mesg.io.file_loop import LOOP_KEYS

    keys = [key for key in LOOP_KEYS if key.dest in dests]
    origin = {key.dest: f"{key.option} {key.text(getattr(args, key.dest))}" for key in keys
              if getattr(args, key.dest, None) is not None}
    taken: dict[str, str] = {}
    for name, named in files:
        for key in keys:
            if key.key not in named:
                continue
            value, current = named[key.key], getattr(args, key.dest)
            entry = f"{key.key} = {key.text(value)}"
            if current is None:
                setattr(args, key.dest, value)
                origin[key.dest] = f"{name}'s header ({entry})"
                taken[key.dest] = name
            elif not key.same(current, value):
                fix = (f"drop {key.option} to model the loop the file was measured on"
                       if key.dest not in taken else "give files of one loop")
                raise UsageError(f"mesg {command}: {origin[key.dest]} contradicts {name}'s "
                                 f"header ({entry}): {fix}")
    return taken


def add_compare(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg compare``."""
    p.add_argument("measured", help="the measured FRF (SDF, DSA ASCII, CSV, mesg's CSV)")
    add_loop(p)
    add_digital(p)
    p.add_argument("--path", required=True, metavar="INPUT:OUTPUT",
                   help="the model path the measurement corresponds to, e.g. excite_x:pos_y")
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=None, metavar="HZ",
                   help="compare from here (default: the first measured point)")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=None, metavar="HZ",
                   help="compare up to here (default: the last measured point)")
    p.add_argument("--plot", metavar="PNG", help="also draw the comparison: magnitude, "
                   "unwrapped phase and the error in dB and degrees, to a .png or .svg "
                   "(default: no plot)")
    add_allow_unstable(p)
    defaults_from_file(p, FILE_OPTIONS, FILE_FALLBACKS)


@dataclass(frozen=True)
class FileLoop:
    """Where the model's loop came from, for the printed line.

    Attributes
    ----------
    named : dict or None
        The loop the measured file names (:func:`mesg.io.file_loop.named_loop`).
    taken : dict of str to str
        The options taken from it (:func:`loop_from_files`).
    loop_given : bool
        ``--loop`` was given.
    sets : (str, str) or None
        The parameter sets the file names (:func:`mesg.io.file_loop.parameter_sets`).
    """

    named: dict | None
    taken: dict
    loop_given: bool
    sets: tuple[str, str] | None

    def note(self, loop) -> str:
        """Where the loop came from when ``--loop`` was not given (the file's header, or
        the default when it names none), and the parameter sets when the file names
        others than the model's."""
        note = ""
        if self.taken:
            note = f"; the loop from the file's header: {loop_name(loop)}"
        elif not self.loop_given and self.named is None:
            note = (f"; loop assumed: {loop_name(loop)}, the default (the file names no "
                    "loop; give --loop)")
        model = (loop.plant.source, loop.nominal.source)
        if self.sets is not None and self.sets != model:
            note += (f"; the file's header names the parameters {_sets(self.sets)}, the "
                     f"model's are {_sets(model)}")
        return note


def _sets(pair: tuple[str, str]) -> str:
    return pair[0] if pair[0] == pair[1] else f"{pair[0]} (nominal {pair[1]})"


def compare(args) -> None:
    """``mesg compare``: a measured FRF against the model, errors and overlay."""
    try:
        model_in, model_out = args.path.split(":")
    except ValueError:
        raise UsageError(f"mesg compare: --path {args.path!r}: expected INPUT:OUTPUT, e.g. "
                         "excite_x:pos_y") from None
    if model_in not in INPUTS or model_out not in OUTPUTS:
        raise UsageError(f"mesg compare: --path {args.path!r}: inputs {', '.join(INPUTS)}; "
                         f"outputs {', '.join(OUTPUTS)}")
    if args.plot is not None and Path(args.plot).suffix.lower() not in (".png", ".svg"):
        raise UsageError(f"mesg compare: --plot {args.plot!r}: expected a .png or .svg file")
    from mesg.io.file_loop import named_loop, parameter_sets

    measured, unreadable = read_or_error(args.measured)
    named = None if measured is None else named_loop(measured.metadata, args.measured)
    loop_given = args.loop is not None
    taken = loop_from_files(args, "compare", [(args.measured, named)] if named else [],
                            FILE_OPTIONS)
    for dest, fallback in FILE_FALLBACKS.items():
        if getattr(args, dest) is None:
            setattr(args, dest, fallback)
    refuse_unused(args)
    options = digital_options(args)
    if unreadable is not None:
        raise unreadable
    origin = FileLoop(named, taken, loop_given, parameter_sets(measured.metadata))
    _compare(args, measured, model_in, model_out, options, origin)


def _compare(args, measured, model_in: str, model_out: str, options,
             origin: FileLoop) -> None:
    """The comparison itself, the options resolved: the errors printed (with where the
    loop came from, ``origin``), the hint, the plot."""
    import numpy as np

    from mesg.bench.summaries import comparison_window, error_statistics
    from mesg.errors import ConfigurationError
    from mesg.finite import require_finite

    if measured.data.shape[1:] != (1, 1):
        if model_in in measured.inputs and model_out in measured.outputs:
            measured = measured.select([model_in], [model_out])  # mesg's own multi-path CSV
        else:
            raise UsageError(
                f"mesg compare: {args.measured} holds paths of {', '.join(measured.inputs)} -> "
                f"{', '.join(measured.outputs)}, not {model_in} -> {model_out}")
    loop = build_loop(args)
    status = check_stability(args, loop, options)
    flag = status.flag
    nyquist = None if options is None else loop.plant.electronics.sample_rate_hz / 2
    keep, cut = comparison_window(measured.frequency_hz, args.f_min, args.f_max, nyquist)
    note = (f" (points at or above the DSP's Nyquist frequency {nyquist:g} Hz left out)"
            if cut else "")
    if not keep.any():
        raise UsageError("mesg compare: no measured point inside the frequency window")
    f = measured.frequency_hz[keep]
    model = _model_frf(loop, f, options)
    values = measured.data[keep, 0, 0]
    # a sweep CSV of mesg's carries each point's uncertainty and the DAC's saturation:
    # the points it measured below the noise, or saturated, are left out as in sweep
    extras = _sweep_columns(args.measured, measured)
    uncertainty = noisy = saturated = None
    left_out = np.zeros(f.size, dtype=bool)
    reasons = []
    if extras is not None:
        from mesg.bench.summaries import LOW_SNR_RATIO, low_snr

        u = extras.uncertainty.get((model_in, model_out))
        if u is None and len(extras.uncertainty) == 1:
            u = next(iter(extras.uncertainty.values()))
        if u is not None and u.shape == keep.shape:
            uncertainty = u[keep]
            noisy = low_snr(values, uncertainty)
        saturated = None if extras.saturated is None or \
            extras.saturated.shape != keep.shape else extras.saturated[keep]
        if saturated is not None and saturated.any():
            left_out |= saturated
            reasons.append(f"{int(saturated.sum())} with the DAC saturated")
        if noisy is not None and (noisy & ~left_out).any():
            reasons.append(f"{int((noisy & ~left_out).sum())} with SNR too low (95 % "
                           f"uncertainty >= {100 * LOW_SNR_RATIO:g} % of the value)")
            left_out |= noisy
    if left_out.all():
        raise UsageError(f"mesg compare: {args.measured}: no point to compare in the window: "
                         + "; ".join(reasons))
    used = ~left_out
    try:
        stats = error_statistics(f[used], values[used], model.path(model_in, model_out)[used])
    except ConfigurationError:
        raise UsageError(f"mesg compare: the model's {model_in} -> {model_out} is exactly 0 "
                         "here (decoupled): compare against a path the model drives") from None
    for name in ("max_abs_db", "rms_db", "max_abs_deg", "rms_deg"):
        require_finite(f"mesg compare: {args.measured} vs the model: {name}",
                       getattr(stats, name))
    dropped = (f"; {int(left_out.sum())} of {f.size} points left out: " + "; ".join(reasons)
               ) if reasons else ""
    span = (f"{stats.points} points {stats.f_min_hz:g}-{stats.f_max_hz:g} Hz"
            if stats.points > 1 else f"1 point at {stats.f_min_hz:g} Hz")
    sys.stdout.write(f"{args.measured} vs model {model_in}->{model_out} ({args.domain}), "
                     f"{span}: "
                     f"magnitude error max {stats.max_abs_db:.3g} dB, rms {stats.rms_db:.3g} "
                     f"dB; phase error max {stats.max_abs_deg:.3g} deg, rms "
                     f"{stats.rms_deg:.3g} deg{origin.note(loop)}{dropped}{note}{flag}\n")
    if options is None and stats.max_abs_db > 1.0:
        sys.stdout.write(_digital_hint(loop, f[used], values[used], model_in, model_out,
                                       stats.max_abs_db))
    if args.plot:
        from mesg.io.bode_figure import ComparedPath, comparison_figure
        from mesg.io.run_plot import figure_format, render

        curve_f = np.geomspace(f[0], f[-1], 600) if f.size < 600 and f[-1] > f[0] else f
        curve = _model_frf(loop, curve_f, options).path(model_in, model_out)
        path = ComparedPath(f"{model_in}→{model_out}", f, values,
                            model.path(model_in, model_out), curve_f, curve, uncertainty,
                            noisy)
        figure = comparison_figure(
            [path], f"{Path(args.measured).name} vs model {model_in}→{model_out} "
            f"({args.domain}, loop {loop.options.configuration.value}, {args.model}){flag}",
            saturated=saturated)
        from mesg.io.atomic import write_atomic

        write_atomic(args.plot, render(figure, figure_format(args.plot)))


def _digital_hint(loop, f, values, model_in: str, model_out: str, error_db: float) -> str:
    """A hint when the continuous model misses a measurement that the (stable) DSP model
    meets ten times better: a sweep of mesg's bench, or of the real DSP, is the
    digital loop's (``--domain digital``); empty otherwise."""
    from mesg.bench.summaries import error_statistics
    from mesg.digital import digital_frf
    from mesg.digital.model import DigitalOptions
    from mesg.guard import loop_stability

    options = DigitalOptions()
    below = f < loop.plant.electronics.sample_rate_hz / 2  # where the DSP's response is
    if not below.any() or not loop_stability(loop, options).stable:
        return ""
    f, values = f[below], values[below]
    digital = error_statistics(f, values, digital_frf(loop, f, options).path(model_in,
                                                                           model_out))
    if not digital.max_abs_db < 0.1 * error_db:
        return ""
    return (f"hint: against the {loop.plant.electronics.sample_rate_hz / 1e3:g} kHz DSP "
            f"model the magnitude error is {digital.max_abs_db:.3g} dB, not "
            f"{error_db:.3g} dB: the measurement looks like the digital loop's; compare "
            "with --domain digital\n")


def _model_frf(loop, f, options):
    if options is None:
        from mesg.loop import closed_loop_frf

        return closed_loop_frf(loop, f)
    from mesg.digital import digital_frf

    return digital_frf(loop, f, options)


def _sweep_columns(path, measured):
    """A sweep CSV's uncertainty and saturated columns (None for another file)."""
    if measured.metadata.get("format") != "CSV":
        return None
    from mesg.io.sweep import read_sweep_columns

    return read_sweep_columns(path)


