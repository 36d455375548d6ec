"""Bench commands: ``sweep``, ``turntable``, ``vibration-table``, ``import``, ``compare``.

Every one that reports numbers from a steady state checks the stability of the loop it
evaluates first (:func:`mesg.cli.common.check_stability`): the DSP with its ``--method``
on the virtual bench, the model's domain in ``compare``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from mesg.bench.analyzer import SweepSettings
from mesg.bench.procedures import (
    PRESETS,
    preset_loop,
    run_preset,
    suspension_stiffness_from_sweep,
    turntable,
    vibration_table,
)
from mesg.cli.common import (
    GUARD_EPILOG,
    UsageError,
    add_allow_unstable,
    add_digital,
    add_loop,
    build_loop,
    check_stability,
    digital_method,
    flag_csv,
    freq_list_arg,
    points_arg,
    positive_float_arg,
    signed_list_arg,
    stability_flag,
)
from mesg.digital import DigitalOptions, digital_frf
from mesg.errors import ConfigurationError
from mesg.io import frf_to_csv, write_atomic
from mesg.io.analyzer import read_measured
from mesg.io.atomic import OutputFolder
from mesg.io.sweep import overlay_png, sweep_csv, write_json
from mesg.loop import INPUTS, OUTPUTS, closed_loop_frf
from mesg.response import frf_errors


def _noise_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--noise", type=float, default=0.0, metavar="V_PER_RTHZ",
                   help="white pick-off noise density at the ADC, V/sqrt(Hz)")
    p.add_argument("--adc-bits", type=int, default=None)
    p.add_argument("--seed", type=int, default=0, help="noise generator seed")


def add_bench_parsers(sub) -> None:
    """Register the bench subcommands on ``sub``."""
    raw = argparse.RawDescriptionHelpFormatter
    p = sub.add_parser("sweep", help="virtual swept-sine analyzer running a seed procedure",
                       epilog=GUARD_EPILOG, formatter_class=raw)
    add_loop(p)
    add_digital(p, with_domain=False)
    p.add_argument("--test", choices=list(PRESETS), required=True)
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=1.0)
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=1000.0)
    p.add_argument("--points", type=points_arg, default=101)
    p.add_argument("--settle-cycles", type=positive_float_arg("--settle-cycles"), default=5.0)
    p.add_argument("--integrate-cycles", type=positive_float_arg("--integrate-cycles"),
                   default=10.0)
    p.add_argument("--level-mv", type=positive_float_arg("--level-mv"), default=5.0,
                   help="source level, mV peak (seed: below 10 mV)")
    _noise_options(p)
    p.add_argument("--out", metavar="DIR", required=True)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_allow_unstable(p)

    p = sub.add_parser("turntable", help="constant-rate tests: scale factor, linearity, range",
                       epilog=GUARD_EPILOG, formatter_class=raw)
    add_loop(p)
    add_digital(p, with_domain=False)
    p.add_argument("--rates-dps", type=signed_list_arg, default=np.array(
        [-180.0, -120.0, -60.0, -20.0, 20.0, 60.0, 120.0, 180.0]), metavar="R1,R2,...")
    p.add_argument("--out", metavar="FILE", help="summary JSON (default: print only)")
    add_allow_unstable(p)

    p = sub.add_parser("vibration-table", help="sinusoidal rate with installation "
                       "misalignment: where is the decoupling visible?",
                       epilog=GUARD_EPILOG, formatter_class=raw)
    add_loop(p)
    add_digital(p, with_domain=False)
    p.add_argument("--freq-hz", type=freq_list_arg, default=np.array([1.0, 3.0, 10.0, 30.0,
                                                                   100.0]))
    p.add_argument("--amplitude-dps", type=freq_list_arg, default=np.array([10.0]),
                   metavar="A1[,A2...]", help="table rate amplitudes, deg/s (default 10)")
    p.add_argument("--misalignment-db", type=float, default=-80.0)
    _noise_options(p)
    p.add_argument("--out", metavar="FILE", help="summary JSON (default: print only)")
    add_allow_unstable(p)

    p = sub.add_parser("import", help="read an analyzer file (SDF, DSA ASCII, CSV) as an FRF")
    p.add_argument("file")
    p.add_argument("--out", metavar="FILE", help="write the FRF as CSV (default: stdout)")

    p = sub.add_parser("compare", help="a measured FRF against the model: overlay and errors",
                       epilog=GUARD_EPILOG, formatter_class=raw)
    p.add_argument("measured")
    add_loop(p)
    add_digital(p)
    p.add_argument("--path", required=True, metavar="INPUT:OUTPUT",
                   help="the model path the measurement corresponds to, e.g. excite_x:pos_y")
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=None)
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=None)
    p.add_argument("--plot", metavar="PNG")
    add_allow_unstable(p)


def _options(args) -> tuple[DigitalOptions, np.random.Generator]:
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise UsageError(f"mesg {args.command}: --noise {args.noise!r}: expected a finite "
                          "density >= 0")
    try:
        options = DigitalOptions(method=args.method or "tustin", adc_bits=args.adc_bits,
                                 noise_v_per_rthz=args.noise)
    except ConfigurationError as exc:
        raise UsageError(f"mesg {args.command}: {exc}") from None
    return options, np.random.default_rng(args.seed)


class _Progress:
    def __init__(self, quiet: bool):
        self.quiet = quiet or not sys.stderr.isatty()
        self.last = -1

    def __call__(self, done: int, total: int) -> None:
        if self.quiet:
            return
        width = 30
        filled = int(width * done / total)
        sys.stderr.write(f"\rmesg: sweep [{'#' * filled}{'.' * (width - filled)}] "
                         f"{done}/{total}")
        if done == total:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _sweep(args) -> None:
    try:
        settings = SweepSettings(args.f_min, args.f_max, points=args.points,
                                 settle_cycles=args.settle_cycles,
                                 integrate_cycles=args.integrate_cycles,
                                 level_v=1e-3 * args.level_mv)
    except ConfigurationError as exc:
        raise UsageError(f"mesg sweep: {exc}") from None
    options, rng = _options(args)
    base = build_loop(args)
    status = check_stability(args, preset_loop(base, PRESETS[args.test], args.stiffness_comp),
                             options)
    # Locked from here; frf.csv, sweep.png and summary.json are swapped in together.
    with OutputFolder(args.out) as folder:
        _sweep_into(args, folder.path, base, settings, options, rng, status)


def _sweep_into(args, out: Path, base, settings, options, rng, status) -> None:
    loop, result = run_preset(base, args.test, settings,
                              stiffness_comp=args.stiffness_comp, options=options, rng=rng,
                              progress=_Progress(args.quiet))
    status = result.stability or status
    flag = stability_flag(status)
    f = result.frf.frequency_hz
    model = digital_frf(loop, f, options)
    source = result.frf.inputs[0]
    paths = [((source, o), (source, o)) for o in result.frf.outputs if o in OUTPUTS]
    write_atomic(out / "frf.csv", flag_csv(sweep_csv(result), status))
    dense = digital_frf(loop, np.geomspace(f[0], f[-1], 600), options)  # the model's curve
    write_atomic(out / "sweep.png", overlay_png(result.frf, dense, paths,
                                                f"mesg sweep --test {args.test} (virtual "
                                                f"35670A) vs digital model{flag}",
                                                result.saturated))
    errors = {}
    measured_points = ~np.isnan(result.frf.data[:, 0, 0])
    for (_, o), _ in paths:
        with np.errstate(divide="ignore", invalid="ignore"):
            e_db, e_deg = frf_errors(result.frf.path(source, o)[measured_points],
                                     model.path(source, o)[measured_points])
        errors[o] = {"max_abs_db": float(np.max(np.abs(e_db))) if e_db.size else None,
                     "max_abs_deg": float(np.max(np.abs(e_deg))) if e_deg.size else None}
    summary = {"test": args.test, "description": PRESETS[args.test].description,
               "loop": {**{k: v for k, v in result.frf.metadata.items()
                           if k in ("configuration", "model", "stiffness_comp", "outer",
                                    "inner", "parameters", "nominal")},
                        "method": options.method.value},
               "points": int(f.size), "frequency_hz": f.tolist(),
               "saturated_points": int(result.saturated.sum()),
               "contact_points": int(np.sum(result.contact)),
               "contact": np.asarray(result.contact, dtype=bool).tolist(),
               "rotor_lost": result.lost, "simulated_s": result.simulated_s,
               "error_vs_digital_model": errors, "stability": status.to_dict()}
    if args.test == "stiffness":
        stiffness = suspension_stiffness_from_sweep(loop, result)
        summary["suspension_stiffness_n_m_per_rad"] = stiffness.tolist()
    write_json(out / "summary.json", summary)
    lost = (f" ROTOR LOST at point {int(np.argmin(measured_points))} "
            f"({f[np.argmin(measured_points)]:g} Hz): the loop could not hold it (saturation "
            "or an unstable loop); later points are not measured;") if result.lost else ""
    sys.stdout.write(f"{args.test}: {f.size} points, {summary['saturated_points']} with the DAC "
                     f"saturated, {summary['contact_points']} with rotor contact,{lost} "
                     f"{result.simulated_s:.3g} s simulated; wrote frf.csv, "
                     f"sweep.png, summary.json in {args.out}{flag}\n")
    for name, e in errors.items():
        if e["max_abs_db"] is not None:
            sys.stdout.write(f"  {source} -> {name}: max |error| vs digital model "
                             f"{e['max_abs_db']:.3g} dB, {e['max_abs_deg']:.3g} deg{flag}\n")


def _turntable(args) -> None:
    options = DigitalOptions(method=args.method or "tustin")
    loop = build_loop(args)
    status = check_stability(args, loop, options)
    result = turntable(loop, args.rates_dps, options=options)
    status = result.stability or status
    document = {"rates_dps": result.rates_dps.tolist(), "drive_y_v": result.outputs_v.tolist(),
                "saturated": result.saturated.tolist(),
                "contact": np.asarray(result.contact, dtype=bool).tolist(),
                "scale_factor_mv_per_dps": result.scale_factor_mv_per_dps,
                "nonlinearity_pct_fs": result.nonlinearity_pct_fs,
                "asymmetry_pct": result.asymmetry_pct, "range_dps": result.range_dps,
                "stability": status.to_dict()}
    if args.out:
        write_json(args.out, document)
    sys.stdout.write(f"scale factor {result.scale_factor_mv_per_dps:.6g} mV/(deg/s), "
                     f"nonlinearity {result.nonlinearity_pct_fs:.3g} % FS, asymmetry "
                     f"{result.asymmetry_pct:.3g} %, range +-{result.range_dps:.5g} deg/s"
                     f"{stability_flag(status)}\n")
    touching = result.rates_dps[np.asarray(result.contact, dtype=bool)]
    if touching.size:
        sys.stdout.write("rates with rotor contact (left out of the fit): "
                         + ", ".join(f"{r:g}" for r in touching) + " deg/s\n")


def _vibration(args) -> None:
    options, rng = _options(args)
    loop = build_loop(args)
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if np.max(args.freq_hz) >= nyquist:
        raise UsageError(f"mesg vibration-table: --freq-hz {np.max(args.freq_hz):g}: must lie "
                          f"below the Nyquist frequency {nyquist:g} Hz of the DSP")
    status = check_stability(args, loop, options)
    documents = []
    for amplitude in args.amplitude_dps:
        result = vibration_table(loop, args.freq_hz, float(amplitude),
                                 misalignment_db=args.misalignment_db, options=options,
                                 rng=rng)
        documents.append({"frequency_hz": result.frequency_hz.tolist(),
                          "amplitude_dps": result.amplitude_dps,
                          "misalignment_db": result.misalignment_db,
                          "coupling_db": result.coupling_db.tolist(),
                          "loop_coupling_db": result.loop_coupling_db.tolist(),
                          "noise_db": result.noise_db.tolist(),
                          "visible": result.visible.tolist(),
                          "saturated": result.saturated.tolist(),
                          "contact": np.asarray(result.contact, dtype=bool).tolist(),
                          "stability": (result.stability or status).to_dict()})
        for f, c, own, noise, vis, sat, touch in zip(
                result.frequency_hz, result.coupling_db, result.loop_coupling_db,
                result.noise_db, result.visible, result.saturated,
                np.asarray(result.contact, dtype=bool), strict=True):
            if not math.isfinite(c) or sat:
                verdict = "DAC saturated or rotor lost (amplitude beyond the range)"
            elif touch:
                verdict = "rotor touched the electrodes (tilt >= gap/radius)"
            elif vis:
                verdict = "visible"
            elif noise > result.misalignment_db:
                verdict = "hidden by the pick-off noise"
            else:
                verdict = "hidden by the misalignment"
            noise_text = f", noise {noise:7.2f} dB" if math.isfinite(noise) else ""
            sys.stdout.write(f"{amplitude:>7.4g} deg/s {f:>8.4g} Hz: measured {c:7.2f} dB, "
                             f"loop alone {own:7.2f} dB{noise_text}, misalignment "
                             f"{result.misalignment_db:g} dB: {verdict}"
                             f"{stability_flag(result.stability or status)}\n")
    if args.out:
        write_json(args.out, documents[0] if len(documents) == 1 else
                   {"stability": status.to_dict(), "amplitudes": documents})


def _import(args) -> None:
    frf = read_measured(args.file)
    text = frf_to_csv(frf)
    if args.out:
        write_atomic(args.out, text)
        sys.stderr.write(f"mesg: {frf.frequency_hz.size} points "
                         f"({frf.metadata.get('format', '')}, {frf.metadata.get('data_type', '')}) "
                         f"{frf.frequency_hz[0]:g} to {frf.frequency_hz[-1]:g} Hz -> {args.out}\n")
    else:
        sys.stdout.write(text)


def _compare(args) -> None:
    try:
        model_in, model_out = args.path.split(":")
    except ValueError:
        raise UsageError(f"mesg compare: --path {args.path!r}: expected INPUT:OUTPUT, e.g. "
                          "excite_x:pos_y") from None
    if model_in not in INPUTS or model_out not in OUTPUTS:
        raise UsageError(f"mesg compare: --path {args.path!r}: inputs {', '.join(INPUTS)}; "
                          f"outputs {', '.join(OUTPUTS)}")
    measured = read_measured(args.measured)
    if measured.data.shape[1:] != (1, 1):
        if model_in in measured.inputs and model_out in measured.outputs:
            measured = measured.select([model_in], [model_out])  # mesg's own multi-path CSV
        else:
            raise UsageError(
                f"mesg compare: {args.measured} holds paths of {', '.join(measured.inputs)} -> "
                f"{', '.join(measured.outputs)}, not {model_in} -> {model_out}")
    f = measured.frequency_hz
    keep = np.ones(f.size, dtype=bool)
    if args.f_min is not None:
        keep &= f >= args.f_min
    if args.f_max is not None:
        keep &= f <= args.f_max
    method = digital_method(args)
    loop = build_loop(args)
    options = None if args.domain == "continuous" else DigitalOptions(method=method)
    status = check_stability(args, loop, options)
    flag = stability_flag(status)
    note = ""
    if args.domain == "digital":
        nyquist = loop.plant.electronics.sample_rate_hz / 2
        if f[keep].size and f[keep][-1] >= nyquist:
            note = f" (points at or above the DSP's Nyquist frequency {nyquist:g} Hz left out)"
        keep &= f < nyquist
    if not keep.any():
        raise UsageError("mesg compare: no measured point inside the frequency window")
    f = f[keep]
    model = closed_loop_frf(loop, f) if options is None else digital_frf(loop, f, options)
    values = measured.data[keep, 0, 0]
    reference = model.path(model_in, model_out)
    if np.any(reference == 0):
        raise UsageError(f"mesg compare: the model's {model_in} -> {model_out} is exactly 0 "
                          "here (decoupled): compare against a path the model drives")
    e_db, e_deg = frf_errors(values, reference)
    sys.stdout.write(f"{args.measured} vs model {model_in}->{model_out} ({args.domain}), "
                     f"{f.size} points {f[0]:g}-{f[-1]:g} Hz: magnitude error max "
                     f"{np.max(np.abs(e_db)):.3g} dB, rms {np.sqrt(np.mean(e_db**2)):.3g} dB; "
                     f"phase error max {np.max(np.abs(e_deg)):.3g} deg, rms "
                     f"{np.sqrt(np.mean(e_deg**2)):.3g} deg{note}{flag}\n")
    if args.plot:
        from mesg.response import FrequencyResponse

        sub = FrequencyResponse(f, values[:, None, None], ("ch1",), ("ch2",))
        write_atomic(args.plot, overlay_png(sub, model, [(("ch1", "ch2"), (model_in,
                                                                           model_out))],
                                            f"{Path(args.measured).name} vs model "
                                            f"{model_in}→{model_out} ({args.domain}, "
                                            f"loop {args.loop}, {args.model}){flag}"))


#: Bench subcommand name -> handler (see :data:`mesg.cli.COMMANDS`).
BENCH_COMMANDS = {"sweep": _sweep, "turntable": _turntable, "vibration-table": _vibration,
                  "import": _import, "compare": _compare}


def run_bench(args) -> None:
    """Dispatch a bench subcommand."""
    BENCH_COMMANDS[args.command](args)
