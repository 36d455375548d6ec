"""Loop commands: ``reproduce``, ``params``, ``frf``, ``stability``, ``simulate``.

Each command is an ``add_*`` function declaring its options and a handler (parsed
arguments -> exit status, None for 0) registered in :data:`mesg.cli.COMMANDS`. The
handlers import the library when they run, so that parsing imports none of it.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

from mesg.cli.common import (
    INPUTS,
    WAVEFORMS,
    UsageError,
    check_stability,
    emit,
    flag_csv,
    frf_out_format,
    loop_heading,
    loop_record,
    refuse,
    stability_flag,
    warn_stability,
)
from mesg.cli.options import (
    add_allow_unstable,
    add_digital,
    add_dsp_noise,
    add_inner,
    add_loop,
    add_max_memory,
    add_params,
    bounded_int_arg,
    build_loop,
    digital_options,
    freq_list_arg,
    load_sets,
    noise_rng,
    points_arg,
    positive_float_arg,
    refuse_unused,
    signed_list_arg,
    within_memory,
)
from mesg.guard import EXIT_MARGINAL, EXIT_UNSTABLE

DEFAULT_POINTS = 200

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

#: Largest --amplitude-dps (deg/s) and --amplitude-mv (mV) of a time run: beyond any
#: table or source, and far past the loop's range; larger values only overflow.
MAX_AMPLITUDE_DPS = 1e6
MAX_AMPLITUDE_MV = 1e6

#: Waveforms that take --freq-hz, and those that take --start-s.
_TONES = ("sine", "chirp", "multisine")
_TIMED = ("step", "ramp")


def check_seed(args) -> None:
    """``--seed``: numpy's generators take seeds >= 0 (a usage error, not numpy's)."""
    seed = getattr(args, "seed", None)
    if seed is not None and seed < 0:
        raise UsageError(f"mesg {args.command}: --seed {seed}: expected an integer >= 0")


def check_run(result) -> None:
    """A time run is finite before it is written or summarised: the time axis and the
    inputs everywhere, the outputs up to the sample where the rotor was lost (from there
    they are NaN by definition: the reading left the ADC range; the summary says so).
    NaN anywhere else is an overflow, refused (:class:`~mesg.errors.NonFiniteResultError`)."""
    from mesg.finite import require_finite

    require_finite("mesg simulate: the run's time_s", result.time_s)
    period = result.time_s[1] - result.time_s[0] if result.time_s.size > 1 else 1.0
    held = result.time_s.size if result.lost_at_s is None else \
        int(round(result.lost_at_s / period))
    for name, values in result.signals.items():
        part = values if name in INPUTS else values[:held]
        require_finite(f"mesg simulate: the run's {name}", part, where=result.time_s,
                       unit="s")


def check_chunk(chunk) -> None:
    """:func:`check_run` for one chunk of a streamed run
    (:class:`~mesg.digital.simulate.SimulationChunk`: outputs up to ``held``)."""
    from mesg.finite import require_finite

    require_finite("mesg simulate: the run's time_s", chunk.time_s)
    for name, values in chunk.signals.items():
        part = values if name in INPUTS else values[:chunk.held]
        require_finite(f"mesg simulate: the run's {name}", part, where=chunk.time_s,
                       unit="s")


# --------------------------------------------------------------------------------------
# reproduce
# --------------------------------------------------------------------------------------

#: mesg.report.workers.MAX_JOBS (not imported here: that package loads matplotlib)
MAX_JOBS = 256


def add_reproduce(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg reproduce``."""
    p.add_argument("--params", metavar="FILE",
                   help="TOML parameter file applied over the embedded seed Table 1 "
                        "(default: Table 1 alone)")
    p.add_argument("--out", metavar="DIR", default="mesg-report", help="output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--jobs", type=bounded_int_arg("--jobs", 1, MAX_JOBS), metavar="N",
                   default=None,
                   help="worker processes for the design comparison and the figures "
                        "(default: the cores available; 1: all in this process; the "
                        "files are the same bytes either way)")


def reproduce(args) -> None:
    """``mesg reproduce``: the seed's analysis into a report folder."""
    from mesg.io.atomic import OutputFolder
    from mesg.params import load_params
    from mesg.report.workers import close_pool, worker_pool

    def say(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"mesg: {line}\n")

    start = time.perf_counter()
    params = load_params(args.params)
    # Locked from here: a concurrent run into the same folder fails now, not at the end;
    # the report is built beside the folder and swapped in whole.
    with OutputFolder(args.out) as folder:
        say(f"reproducing the seed's analysis on {params.source}")
        # The pool first: its server's imports run beside the two below.
        pool = worker_pool(args.jobs)
        try:
            from mesg.report import write_report
            from mesg.reproduction import reproduce as run_reproduction

            rep = run_reproduction(params, pool=pool, progress=say)
            say(f"analysis done in {time.perf_counter() - start:.1f} s; writing {args.out}")
            write_report(rep, folder, say, pool=pool)
        except BaseException:  # an error, Ctrl-C, SIGTERM: end the workers at once
            close_pool(pool, abort=True)
            raise
        close_pool(pool)
    say(f"done in {time.perf_counter() - start:.1f} s")


# --------------------------------------------------------------------------------------
# params
# --------------------------------------------------------------------------------------

def add_params_command(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg params``."""
    add_params(p)
    add_inner(p, always=True)
    p.add_argument("--tune", action="store_true",
                   help="search the lead ratio and the damped decoupler's knobs for the "
                        "largest DSP margins (mesg.tuning), then verify that design")
    p.add_argument("--format", choices=["text", "json"], default="text", help="output format")


def params(args) -> int:
    """``mesg params``: parameters, derived values, the design and its verification."""
    from dataclasses import replace

    from mesg.io import strict_json
    from mesg.loop import Loop
    from mesg.summary import format_params_text, params_summary
    from mesg.verification import verify_design

    if args.tune and args.inner != "damped":
        raise UsageError("mesg params: --tune tunes the damped decoupler's knobs with the "
                         "lead; drop --inner seed")
    plant, nominal = load_sets(args)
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
    emit(strict_json.dumps(summary) if args.format == "json" else text)
    return 0 if verification.meets_specs else EXIT_MARGINAL


# --------------------------------------------------------------------------------------
# frf
# --------------------------------------------------------------------------------------

def add_frf(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg frf``."""
    add_loop(p)
    grid = p.add_mutually_exclusive_group(required=True)
    grid.add_argument("--freq-hz", type=freq_list_arg, metavar="F1,F2,...",
                      help="the frequencies, Hz, strictly increasing (no default: give this or "
                           "--f-min)")
    grid.add_argument("--f-min", type=positive_float_arg("--f-min"), metavar="HZ",
                      help="lowest frequency of a log-spaced grid, with --f-max (no default)")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), metavar="HZ",
                   help="highest frequency of the grid, with --f-min (no default)")
    p.add_argument("--points", type=points_arg, default=None, metavar="N",
                   help=f"log-spaced points from --f-min to --f-max (default: {DEFAULT_POINTS})")
    add_digital(p)
    p.add_argument("--format", choices=["csv", "json"],
                   help="output format (default: from --out's suffix, else csv)")
    p.add_argument("--out", metavar="FILE",
                   help="write here (atomically) instead of stdout (default: stdout)")
    add_allow_unstable(p)
    add_max_memory(p)


def _frequencies(args):
    import numpy as np

    if args.freq_hz is not None:
        for option, value in (("--f-max", args.f_max), ("--points", args.points)):
            if value is not None:
                raise refuse("frf", option, "not allowed with --freq-hz")
        from mesg.response import frequency_axis_problem

        problem = frequency_axis_problem(args.freq_hz, "--freq-hz")
        if problem is not None:
            raise UsageError(f"mesg frf: {problem}")
        return np.asarray(args.freq_hz)
    if args.f_max is None:
        raise UsageError("mesg frf: --f-min needs --f-max")
    if args.f_max <= args.f_min:
        raise UsageError(f"mesg frf: --f-max {args.f_max:g}: must exceed --f-min "
                         f"{args.f_min:g}")
    return np.geomspace(args.f_min, args.f_max, args.points or DEFAULT_POINTS)


def frf(args) -> None:
    """``mesg frf``: the exact frequency response of a loop."""
    from dataclasses import replace

    from mesg.finite import require_finite_frf
    from mesg.io import frf_to_csv, frf_to_json

    refuse_unused(args)
    fmt = frf_out_format("frf", args.out, args.format)
    frequencies = _frequencies(args)
    options = digital_options(args)
    loop = build_loop(args)
    from mesg.resources import digital_states, estimate_frf

    within_memory(args, estimate_frf(frequencies.size, fmt=fmt, digital=options is not None,
                                     n_states=digital_states(loop, options)))
    status = check_stability(args, loop, options)
    if options is None:
        from mesg.loop import closed_loop_frf

        response = closed_loop_frf(loop, frequencies)
    else:
        from mesg.digital import digital_frf

        response = digital_frf(loop, frequencies, options)
    record = loop_record(loop, options)
    response = replace(require_finite_frf(response, "mesg frf"),
                       metadata={**response.metadata, "loop": record["label"],
                                 "outer_damping": record["outer_damping"],
                                 **({} if options is None
                                    else {"prewarp_hz": record["prewarp_hz"]}),
                                 "stability": status.to_dict()})
    emit(frf_to_json(response) if fmt == "json" else flag_csv(frf_to_csv(response), status),
         args.out)
    if args.out is not None:
        print(f"wrote {args.out}: {fmt.upper()}, {frequencies.size} frequencies x "
              f"{len(response.outputs)} outputs x {len(response.inputs)} inputs, "
              f"{record['label']}")


# --------------------------------------------------------------------------------------
# stability
# --------------------------------------------------------------------------------------

STABILITY_EXIT = {"stable": 0, "unstable": EXIT_UNSTABLE, "marginal": EXIT_MARGINAL}


def add_stability(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg stability``."""
    add_loop(p)
    add_digital(p)
    p.add_argument("--format", choices=["text", "json"], default="text", help="output format")
    add_max_memory(p)


def stability(args) -> int:
    """``mesg stability``: every pole, the verdict, the margins at each break point."""
    from mesg.io import strict_json
    from mesg.margins import all_margins
    from mesg.summary import format_stability_text, with_break_points

    refuse_unused(args)
    options = digital_options(args)
    loop = build_loop(args)
    if options is None:
        from mesg.stability import stability as continuous_stability
        from mesg.summary import stability_summary

        report = continuous_stability(loop)
        summary = stability_summary(report)
    else:
        from mesg.digital.stability import digital_stability
        from mesg.resources import digital_states, estimate_digital_stability
        from mesg.summary import digital_stability_summary

        within_memory(args, estimate_digital_stability(digital_states(loop, options)))
        report = digital_stability(loop, options)
        summary = digital_stability_summary(report)
    # Margins are defined for a stable feedback loop only (Nyquist about a stable
    # closed loop); O's poles are outside it.
    from mesg.stability import feedback_verdict

    spec = loop.nominal.controller
    feedback_stable = feedback_verdict(report.poles)[0] == "stable"
    margins = all_margins(loop, options, domains=(args.domain,),
                          gain_db=spec.min_gain_margin_db,
                          phase_deg=spec.min_phase_margin_deg) \
        if report.verdict == "stable" or feedback_stable else ()
    summary = {"loop": loop_record(loop, options),
               **with_break_points(summary, margins, spec.min_gain_margin_db,
                                   spec.min_phase_margin_deg)}
    if report.verdict != "stable" and feedback_stable:
        summary["margins_note"] = (f"the loop is {report.verdict} only through O's poles, "
                                   "outside the feedback: the margins below are the "
                                   "feedback loop's")
    emit(strict_json.dumps(summary) if args.format == "json"
         else f"loop: {summary['loop']['label']}\n" + format_stability_text(summary))
    return STABILITY_EXIT[report.verdict]


# --------------------------------------------------------------------------------------
# simulate
# --------------------------------------------------------------------------------------

def add_simulate(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg simulate``."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--input", choices=INPUTS, required=True, help="the input driven")
    p.add_argument("--waveform", choices=WAVEFORMS, default="sine", help="its waveform")
    p.add_argument("--freq-hz", type=freq_list_arg, default=None, metavar="F[,F...]",
                   help="sine: F; chirp: F0,F1; multisine: F1,F2,... (no default; sine, "
                        "chirp and multisine only)")
    amplitude = p.add_mutually_exclusive_group()
    amplitude.add_argument("--amplitude-dps", type=float, metavar="DPS",
                           help="rate amplitude, deg/s (ramp: deg/s per s) (default: 1)")
    amplitude.add_argument("--amplitude-mv", type=float, metavar="MV",
                           help="excitation amplitude, mV (default: 5)")
    p.add_argument("--duration-s", type=positive_float_arg("--duration-s"), default=1.0,
                   help="simulated time, s")
    p.add_argument("--start-s", type=float, default=None,
                   help="step/ramp start time, s (default: 0)")
    p.add_argument("--profile", metavar="CSV", help="--waveform csv: columns time_s and "
                   "the input name (rad/s or V) (no default)")
    add_dsp_noise(p)
    p.add_argument("--initial-tilt-urad", type=signed_list_arg, default=None, metavar="X,Y",
                   help="rotor tilt relative to the case at t = 0, microradians (default: "
                        "0,0)")
    p.add_argument("--out", metavar="FILE", required=True, help="run.csv or run.npz")
    p.add_argument("--plot", metavar="PNG", help="also plot the outputs (default: no plot; "
                   "a plot holds the whole run in memory, a CSV without one is streamed)")
    add_max_memory(p)


def _refuse_unused_waveform_options(args) -> None:
    kind = args.waveform
    if args.freq_hz is not None and kind not in _TONES:
        raise refuse("simulate", "--freq-hz", f"--waveform {kind} has no frequency "
                     f"({', '.join(_TONES)} do)")
    if args.start_s is not None and kind not in _TIMED:
        raise refuse("simulate", "--start-s", f"--waveform {kind} has no start time "
                     f"({', '.join(_TIMED)} do)")
    if args.profile is not None and kind != "csv":
        raise refuse("simulate", "--profile", f"is read by --waveform csv, not {kind}")
    if kind == "csv":
        for option, value in (("--amplitude-dps", args.amplitude_dps),
                              ("--amplitude-mv", args.amplitude_mv)):
            if value is not None:
                raise refuse("simulate", option, "--waveform csv takes its values from "
                             "--profile")


def simulate(args) -> None:
    """``mesg simulate``: a time run of the DSP loop."""
    out_lower = args.out.lower()
    if not out_lower.endswith((".csv", ".npz")):
        raise UsageError(f"mesg simulate: --out {args.out!r}: expected a .csv or .npz file")
    if args.plot is not None and not args.plot.lower().endswith((".png", ".svg")):
        raise UsageError(f"mesg simulate: --plot {args.plot!r}: expected a .png or .svg file")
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
    for name in ("amplitude_dps", "amplitude_mv", "start_s", "noise", "adc_range_v"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise UsageError(f"mesg simulate: --{name.replace('_', '-')} {value!r}: expected "
                             "a finite number")
    for name, largest in (("amplitude_dps", MAX_AMPLITUDE_DPS),
                          ("amplitude_mv", MAX_AMPLITUDE_MV)):
        value = getattr(args, name)
        if value is not None and abs(value) > largest:
            raise UsageError(f"mesg simulate: --{name.replace('_', '-')} {value:g}: expected "
                             f"|value| <= {largest:g}")
    check_seed(args)
    _refuse_unused_waveform_options(args)
    refuse_unused(args)
    amplitude = (math.radians(args.amplitude_dps if args.amplitude_dps is not None else 1.0)
                 if is_rate else 1e-3 * (args.amplitude_mv if args.amplitude_mv is not None
                                         else 5.0))
    options = digital_options(args)

    import mesg.digital.simulate as simulation
    from mesg.digital.inputs import make_waveform, read_profile_csv
    from mesg.errors import ConfigurationError
    from mesg.io.run import write_run, write_run_plot
    from mesg.io.run_summary import SaturationTracker

    profile = read_profile_csv(args.profile, args.input) if args.profile else None
    try:
        waveform = make_waveform(args.waveform, amplitude=amplitude,
                                 frequency_hz=() if args.freq_hz is None else tuple(args.freq_hz),
                                 duration_s=args.duration_s,
                                 start_s=0.0 if args.start_s is None else args.start_s,
                                 profile=profile)
    except ConfigurationError as exc:
        raise UsageError(f"mesg simulate: {exc}") from None
    loop = build_loop(args)
    longest = simulation.MAX_STEPS * loop.plant.electronics.sample_period_s
    if args.duration_s > longest:  # before the library turns 1e308 s into a sample count
        raise UsageError(f"mesg simulate: --duration-s {args.duration_s:g}: expected at most "
                         f"{longest:g} s ({simulation.MAX_STEPS} samples)")
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if args.freq_hz is not None and max(args.freq_hz) >= nyquist:
        raise UsageError(f"mesg simulate: --freq-hz {max(args.freq_hz):g}: must lie below "
                         f"the Nyquist frequency {nyquist:g} Hz of the DSP")
    tilt = (0.0, 0.0)
    if args.initial_tilt_urad is not None:
        if len(args.initial_tilt_urad) != 2:
            raise UsageError(f"mesg simulate: --initial-tilt-urad needs X,Y; got "
                             f"{len(args.initial_tilt_urad)} values")
        tilt = tuple(1e-6 * float(v) for v in args.initial_tilt_urad)
    # A CSV without a plot is simulated and written in chunks, in bounded memory; an NPZ
    # or a plot needs the whole run in memory, which is estimated and refused if too large.
    from mesg.resources import estimate_simulation

    steps, period = simulation.simulation_steps(loop, args.duration_s)
    streamed = out_lower.endswith(".csv") and not args.plot
    within_memory(args, estimate_simulation(steps, output=out_lower[-3:], streamed=streamed,
                                            plot=bool(args.plot)))
    # A time run of an unstable loop is legitimate (to watch the rotor get lost): warn
    # before it, and flag its summary, but run it.
    from mesg.guard import loop_stability

    status = loop_stability(loop, options)
    warn_stability(args.command, loop, status, "running it anyway (no steady state; the rotor "
                   f"may be lost); its summary is flagged{stability_flag(status)}")
    record = loop_record(loop, options)
    run_metadata = {"loop": record.pop("label"), **record, "input": args.input,
                    "waveform": args.waveform, "amplitude": amplitude,
                    "duration_s": args.duration_s, "stability": status.to_dict()}
    if streamed:
        from mesg.io.run import stream_run_csv

        tracker = SaturationTracker()
        result = stream_run_csv(
            _watch_saturation(simulation.simulate_chunks(
                loop, args.duration_s, {args.input: waveform}, options=options,
                initial_tilt_rad=tilt, rng=noise_rng(args)), tracker),
            args.out, steps=steps, period_s=period, waveform=waveform,
            max_tilt_rad=loop.plant.rotor.max_tilt_rad, check=check_chunk,
            metadata=run_metadata)
    else:
        result = simulation.simulate(loop, args.duration_s, {args.input: waveform},
                                     options=options, initial_tilt_rad=tilt,
                                     rng=noise_rng(args))
        check_run(result)
        write_run(result, args.out, metadata=run_metadata)
        held = (result.time_s.size if result.lost_at_s is None
                else int(round(result.lost_at_s / period)))
        tracker = SaturationTracker()
        tracker.add(result.time_s[:held], result.saturated[:held])
    heading = f"simulate: {loop_heading(loop, options)}; {_stimulus_text(args, amplitude)}"
    if args.plot:  # titled as the text is: the loop, the DSP, its verdict when not stable
        # wrapped to the figure's width by the figure itself
        write_run_plot(result, args.plot,
                       f"{args.input} {args.waveform}: {loop_heading(loop, options)}"
                       f"{status.flag}",
                       input_name=args.input,
                       dac_limit_v=loop.plant.electronics.dac_limit_v)
    summary = _run_summary(result, args, waveform, amplitude, tracker.result(),
                           loop.plant.rotor.max_tilt_rad, period)
    if not status.stable:
        summary = "".join(f"{line}{status.flag}\n" for line in
                          [heading, f"loop: the {status.describe()}", *summary.splitlines()])
    else:
        summary = f"{heading}\n{summary}"
    sys.stdout.write(summary)


def _watch_saturation(chunks, tracker):
    """The ``chunks`` of a streamed run, unchanged, each one's saturation flags up to a
    lost rotor fed to ``tracker`` (a :class:`~mesg.io.run_summary.SaturationTracker`)."""
    seen = 0
    for chunk in chunks:
        held = chunk.time_s.size
        if chunk.lost_index is not None:
            held = min(max(chunk.lost_index - seen, 0), held)
        tracker.add(chunk.time_s[:held], chunk.saturated[:held])
        seen += chunk.time_s.size
        yield chunk


def _run_summary(result, args, waveform, amplitude: float, saturation,
                 max_tilt_rad: float, period_s: float) -> str:
    """The summary of a run (in memory or the digest of a streamed one): the waveform's
    figures, then its events in time order (:func:`mesg.io.run_summary.event_lines`).

    A run that lost its rotor gets the figures of its samples before the DAC first
    saturated (before the loss when it never did), labelled as such.
    """
    from mesg.io.run import format_run_summary
    from mesg.io.run_summary import (
        collect_before,
        collect_csv_before,
        event_lines,
        metric_lines,
    )

    lines = format_run_summary(result, args.input, waveform, amplitude).splitlines()
    # format_run_summary ends with its own event lines (lost, contact, DAC saturated),
    # replaced here by the ones in time order with the saturation's times
    events = 1 + (result.lost_at_s is not None) + (result.contact_at_s is not None)
    lines = lines[:-events]
    if result.lost_at_s is not None:
        lost_index = int(round(result.lost_at_s / period_s))
        end = lost_index if saturation.first_index is None else min(
            saturation.first_index, lost_index)
        if hasattr(result, "signals"):
            early = collect_before(result, waveform, end)
        else:
            early = collect_csv_before(args.out, waveform, end, period_s)
        early_lines = metric_lines(early, args.input, amplitude, period_s)
        if early_lines:
            cause = ("the DAC first saturated" if saturation.first_index is not None
                     and saturation.first_index <= lost_index else "the rotor was lost")
            lines.append(f"the run before {cause} (t < {end * period_s:g} s; the figures "
                         "below use only those samples):")
            lines += early_lines
    lines += event_lines(saturation, input_name=args.input, waveform=waveform,
                         lost_at_s=result.lost_at_s, contact_at_s=result.contact_at_s,
                         contact_tilt_rad=result.contact_tilt_rad, max_tilt_rad=max_tilt_rad)
    return "\n".join(lines) + "\n"


def _stimulus_text(args, amplitude: float) -> str:
    """What a time run drove: the input, the waveform with its frequencies, ``amplitude``
    (SI, as it runs: rad/s or V; a ramp's is a slope per second) in the unit given, and
    the start and duration."""
    first = f"input {args.input}: {args.waveform}"
    if args.freq_hz is not None:
        first += f" at {', '.join(f'{f:g}' for f in args.freq_hz)} Hz"
    words = [first]
    value, unit = ((math.degrees(amplitude), "deg/s") if args.input.startswith("rate")
                   else (1e3 * amplitude, "mV"))
    if args.waveform == "csv":
        words.append(f"profile {args.profile}")
    else:
        words.append(f"slope {value:g} {unit} per s" if args.waveform == "ramp"
                     else f"amplitude {value:g} {unit}")
    if args.start_s:
        words.append(f"starting at {args.start_s:g} s")
    words.append(f"{args.duration_s:g} s run")
    return ", ".join(words)
