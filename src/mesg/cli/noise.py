"""``mesg noise`` and ``mesg datasheet``: the loop's noise, Allan deviation and figures of
merit."""

from __future__ import annotations

import argparse
import sys

from mesg.cli.common import UsageError, check_stability, loop_heading, loop_name
from mesg.cli.options import (
    add_allow_unstable,
    add_digital,
    add_loop,
    build_loop,
    digital_options,
    nonnegative_int_arg,
    positive_float_arg,
    positive_int_arg,
    refuse_unused,
)

DEFAULT_DURATION_S = 200.0
DEFAULT_SEED = 20261216
DEFAULT_BOOTSTRAP = 40
NOISE_EPILOG = """\
the noise model (TOML, --noise-model; default: the embedded one, every key documented in
mesg/noise/default.toml): [noise] pick-off density and 1/f corner, ADC and DAC bits, DAC
and torquer-voltage noise, gas temperature (Brownian torque 4kTC), spin-rate jitter with
the applied rate, flicker and random-walk torques; [disturbances] imbalance at 1x and 2x
spin, motor ripple, angular vibration. docs/noise.md explains each.

writes into DIR: rate_psd, allan, tilt_psd (PNG and SVG), noise.json, noise.md,
spectra.csv (datasheet: also datasheet.json and datasheet.md). The record runs the
compiled 20 kHz loop with every source at once, in bounded memory; --duration 3600 is an
hour (about 2 minutes on 2 cores; at most about 4 hours).
"""


def add_noise(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg noise`` (and ``mesg datasheet``)."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--noise-model", metavar="FILE",
                   help="the noise and disturbance model (TOML; default: the embedded one)")
    p.add_argument("--duration", type=positive_float_arg("--duration"), metavar="S",
                   default=None, help=f"simulated record, s (default: {DEFAULT_DURATION_S:g}; "
                   "the Allan deviation reaches a quarter of it)")
    p.add_argument("--analytic-only", action="store_true",
                   help="the exact spectra and Allan deviation only, no simulated record")
    p.add_argument("--seed", type=nonnegative_int_arg("--seed"), default=None,
                   help=f"the record's and the bootstrap's seed (default: {DEFAULT_SEED})")
    p.add_argument("--bootstrap", type=positive_int_arg("--bootstrap"), default=None,
                   metavar="N", help=f"bootstrap series per IEEE 952 fit, >= 10 (default: "
                   f"{DEFAULT_BOOTSTRAP})")
    add_allow_unstable(p)
    p.add_argument("--out", metavar="DIR", required=True, help="the output folder")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def _progress(quiet: bool):
    if quiet:
        return None
    last = {"stage": None, "tenth": -1}

    def report(stage: str, fraction: float) -> None:
        tenth = int(fraction * 10)
        if stage != last["stage"] or tenth != last["tenth"]:
            last.update(stage=stage, tenth=tenth)
            sys.stderr.write(f"noise: {stage} {100 * fraction:.0f} %\n" if fraction else
                             f"noise: {stage}\n")
            sys.stderr.flush()
    return report


def _analysis(args):
    refuse_unused(args)
    if args.analytic_only:
        for option, value in (("--duration", args.duration), ("--seed", args.seed),
                              ("--bootstrap", args.bootstrap)):
            if value is not None:
                raise UsageError(f"mesg {args.command}: {option} applies to the simulated "
                                 "record, and --analytic-only runs none; drop one")
    if args.bootstrap is None:
        args.bootstrap = DEFAULT_BOOTSTRAP
    if args.bootstrap < 10:
        raise UsageError(f"mesg {args.command}: --bootstrap {args.bootstrap}: expected at "
                         "least 10 series")
    import numpy as np

    from mesg.io.atomic import OutputFolder
    from mesg.noise.analysis import analyse_noise
    from mesg.noise.sources import load_noise

    OutputFolder(args.out)   # its refusals come before the work
    spec = load_noise(args.noise_model)
    options = digital_options(args)
    loop = build_loop(args)
    check_stability(args, loop, options)   # the DSP loop: exit 3
    duration = None if args.analytic_only else (args.duration or DEFAULT_DURATION_S)
    rng = np.random.default_rng(DEFAULT_SEED if args.seed is None else args.seed)
    analysis = analyse_noise(loop, spec, duration_s=duration, rng=rng, options=options,
                             n_bootstrap=args.bootstrap, allow_unstable=args.allow_unstable,
                             progress=_progress(args.quiet))
    return loop, options, analysis, loop_name(loop)


def _write(args, analysis, label, sheet=None) -> None:
    from mesg.io.atomic import OutputFolder
    from mesg.noise.report import write_noise_outputs

    with OutputFolder(args.out) as folder:
        write_noise_outputs(folder.path, analysis, label, sheet)


def noise(args) -> None:
    """``mesg noise``."""
    from mesg.noise.datasheet import DENSITY_UNIT, noise_rows
    from mesg.noise.propagate import SENSING
    from mesg.noise.report import row_line

    loop, _, analysis, label = _analysis(args)
    _write(args, analysis, label)
    d = analysis.digital
    total = d.rate_asd_dph(d.total)
    at = d.index_at(1.0)
    x, y = SENSING["x"], SENSING["y"]
    print(f"noise: {label}: {total[at, x]:.4g} {DENSITY_UNIT} at 1 Hz (about x; about y "
          f"{total[at, y]:.4g}), digital, analytic{d.stability.flag}")
    if analysis.run is not None:
        rows = [row for row in noise_rows(analysis)
                if row.key in ("arw_x", "bias_instability_x", "rrw_x")]
        print(f"record {analysis.run.duration_s:g} s: "
              + "; ".join(row_line(row) for row in rows))
    if analysis.run is not None and analysis.run.saturated_samples:
        print(f"warning: the DAC clipped at {analysis.run.saturated_samples} samples of the "
              "record: the linear analysis does not hold there", file=sys.stderr)
    for name, steps in analysis.dither.items():
        if steps < 1:
            print(f"warning: the {name.upper()} is not dithered ({steps:.2g} steps of noise): "
                  "the additive quantisation model does not hold", file=sys.stderr)
    print(f"written: {args.out}/noise.md, noise.json, spectra.csv, rate_psd, allan, tilt_psd "
          "(PNG and SVG)")


def datasheet(args) -> None:
    """``mesg datasheet``."""
    loop, options, analysis, label = _analysis(args)
    from mesg.noise.datasheet import datasheet as build
    from mesg.noise.report import row_line

    if not args.quiet:
        sys.stderr.write("noise: turntable (nonlinearity, asymmetry, range)\n")
    sheet = build(loop, analysis, options)
    _write(args, analysis, label, sheet)
    for row in sheet.rows:
        print(row_line(row))
    for note in sheet.notes:
        print(f"note: {note}")
    print(f"written: {args.out}/datasheet.md, datasheet.json and the noise outputs: the "
          f"datasheet of {loop_heading(loop, options)}")
