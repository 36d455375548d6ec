"""Bench commands: ``sweep``, ``turntable``, ``vibration-table``, ``import``, ``compare``
(the last in :mod:`mesg.cli.bench_compare`, registered from here).

Every one that reports numbers from a steady state checks the stability of the loop it
evaluates first (:func:`mesg.cli.common.check_stability`): the DSP with its ``--method``
on the virtual bench, the model's domain in ``compare``. The statistics printed are the
library's (:mod:`mesg.bench.summaries`); the handlers import the library when they run.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from dataclasses import replace
from pathlib import Path

from mesg.cli.bench_compare import add_compare, compare  # noqa: F401 - registered here
from mesg.cli.common import (
    OUTPUTS,
    PRESET_CONFIGURATIONS,
    UsageError,
    check_stability,
    emit,
    flag_csv,
    loop_heading,
    loop_record,
    refuse,
)
from mesg.cli.core import check_seed
from mesg.cli.options import (
    DEFAULT_SEED,
    add_allow_unstable,
    add_digital,
    add_dsp_noise,
    add_loop,
    add_max_memory,
    build_loop,
    digital_options,
    freq_list_arg,
    noise_rng,
    points_arg,
    positive_float_arg,
    refuse_unused,
    signed_list_arg,
    within_memory,
)

DEFAULT_RATES_DPS = (-180.0, -120.0, -60.0, -20.0, 20.0, 60.0, 120.0, 180.0)
DEFAULT_VIBRATION_HZ = (1.0, 3.0, 10.0, 30.0, 100.0)


def _numbers(values) -> str:
    return ",".join(f"{v:g}" for v in values)


def _listed(values) -> str:
    return ", ".join(f"{v:g}" for v in values)


# --------------------------------------------------------------------------------------
# sweep
# --------------------------------------------------------------------------------------

def add_sweep(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg sweep``."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--test", choices=list(PRESET_CONFIGURATIONS), required=True,
                   help="the seed procedure (it sets the loop: inner-verify the inner loop, "
                        "outer-verify the full loop, closed-loop and stiffness the "
                        "stiffness-compensated loop)")
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=1.0,
                   help="first frequency, Hz")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=1000.0,
                   help="last frequency, Hz")
    p.add_argument("--points", type=points_arg, default=101, help="log-spaced points")
    p.add_argument("--settle-cycles", type=positive_float_arg("--settle-cycles"), default=5.0,
                   help="cycles to settle at each point before integrating")
    p.add_argument("--integrate-cycles", type=positive_float_arg("--integrate-cycles"),
                   default=10.0, help="cycles integrated at each point")
    p.add_argument("--level-mv", type=positive_float_arg("--level-mv"), default=5.0,
                   help="source level, mV peak (seed: below 10 mV)")
    add_dsp_noise(p)
    p.add_argument("--controller", metavar="SPEC", default=None,
                   help="run the bench against compiled code instead of the Python model of "
                        "the DSP: c:DIR, the folder of mesg export --format c (of the "
                        "loop --test sweeps), compiled with the system C compiler; the "
                        "analog side (--noise, --adc-bits) stays the bench's, the "
                        "discretisation is the export's (default: the Python model)")
    p.add_argument("--out", metavar="DIR", required=True,
                   help="folder for frf.csv, sweep.png, summary.json (and stiffness.png "
                        "for --test stiffness)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_allow_unstable(p)
    add_max_memory(p)


class _Progress:
    def __init__(self, quiet: bool):
        self.quiet = quiet or not sys.stderr.isatty()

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


#: The forms of ``--controller``.
CONTROLLER_FORM = "c:DIR (the folder of mesg export --format c)"


def controller_folder(args) -> str | None:
    """The export folder of ``--controller c:DIR`` (None without it); refuses another
    form, and the DSP options the compiled code fixes (``--method``, ``--prewarp-hz``),
    before anything is imported."""
    spec = getattr(args, "controller", None)
    if spec is None:
        return None
    kind, colon, folder = spec.partition(":")
    if kind != "c" or not colon or not folder:
        raise UsageError(f"mesg {args.command}: --controller {spec!r}: expected "
                         f"{CONTROLLER_FORM}")
    for option, value in (("--method", args.method), ("--prewarp-hz", args.prewarp_hz)):
        if value is not None:
            raise refuse(args.command, option, "the compiled DSP fixes its discretisation "
                         f"(chosen at mesg export); drop {option} with --controller")
    return folder


def sweep(args) -> None:
    """``mesg sweep``: a seed procedure on the virtual analyzer."""
    if args.loop is not None:
        raise refuse("sweep", "--loop", f"--test {args.test} sets the loop (the "
                     f"{PRESET_CONFIGURATIONS[args.test]} loop)")
    folder_c = controller_folder(args)
    # --inner, --outer, --outer-damping are refused where the preset's loop has no such
    # block (the stiffness presets with --stiffness-comp 0 measure the plain loop)
    configuration = PRESET_CONFIGURATIONS[args.test]
    if configuration == "stiffness" and args.stiffness_comp == 0:
        configuration = "plain"
    refuse_unused(args, configuration)
    from mesg.bench.analyzer import SweepSettings
    from mesg.bench.procedures import PRESET_SETTLE_MIN_S, PRESETS, preset_loop
    from mesg.errors import ConfigurationError
    from mesg.io.atomic import OutputFolder

    try:
        settings = SweepSettings(args.f_min, args.f_max, points=args.points,
                                 settle_cycles=args.settle_cycles,
                                 integrate_cycles=args.integrate_cycles,
                                 level_v=1e-3 * args.level_mv)
    except ConfigurationError as exc:
        raise UsageError(f"mesg sweep: {exc}") from None
    check_seed(args)
    options = digital_options(args)
    base = build_loop(args)
    measured = preset_loop(base, PRESETS[args.test], args.stiffness_comp)
    if folder_c is not None:
        from mesg.bench.analyzer import controller_options
        from mesg.dsp.compiled import read_manifest

        manifest = read_manifest(folder_c)  # ExportError (exit 1): not an export folder
        # the model (stability guard, the error vs the digital model) is discretised as
        # the compiled code is; refused here, before compiling, when it is another loop's
        options = controller_options(measured, manifest, replace(
            options, method=manifest.get("method", options.method)),
            where=f"--controller {args.controller}")
    from mesg.resources import estimate_sweep

    within_memory(args, estimate_sweep(
        settings.frequencies(), base.plant.electronics.sample_rate_hz,
        settle_cycles=settings.settle_cycles, integrate_cycles=settings.integrate_cycles,
        settle_min_s=max(settings.settle_min_s, PRESET_SETTLE_MIN_S),
        integrate_min_s=settings.integrate_min_s, blocks=settings.blocks,
        outputs=len(PRESETS[args.test].outputs)))
    status = check_stability(args, measured, options)
    with contextlib.ExitStack() as stack:
        controller = None
        if folder_c is not None:
            import tempfile

            from mesg.dsp.compiled import compile_export

            # the library stays loaded once compiled; its file goes with the folder
            cache = stack.enter_context(tempfile.TemporaryDirectory(prefix="mesg-sweep-"))
            controller = compile_export(folder_c, cache)
        # Locked from here; frf.csv, sweep.png and summary.json are swapped in together.
        with OutputFolder(args.out) as folder:
            _sweep_into(args, folder.path, base, settings, options, noise_rng(args), status,
                        controller)


def _sweep_into(args, out: Path, base, settings, options, rng, status,
                controller=None) -> None:
    import numpy as np

    from mesg.bench.procedures import PRESETS, run_preset
    from mesg.bench.summaries import saturation_causes, stiffness_estimate, summarize_sweep
    from mesg.digital import digital_frf
    from mesg.finite import require_finite, require_finite_document, require_finite_frf
    from mesg.io.bode_figure import stiffness_figure
    from mesg.io.sweep import figure_png, sweep_csv, sweep_png, write_json

    loop, result = run_preset(base, args.test, settings,
                              stiffness_comp=args.stiffness_comp, options=options, rng=rng,
                              progress=_Progress(args.quiet), controller=controller)
    compiled = result.frf.metadata.get("controller")
    what = (f"compiled C {compiled['precision']} controller from {compiled['folder']}"
            if compiled else "")
    status = result.stability or status
    flag = status.flag
    f = result.frf.frequency_hz
    model = digital_frf(loop, f, options)
    source = result.frf.inputs[0]
    outputs = tuple(o for o in result.frf.outputs if o in OUTPUTS)
    measured = ~np.isnan(result.frf.data[:, 0, 0])  # the points after a lost rotor: NaN
    require_finite_frf(replace(result.frf, frequency_hz=f[measured],
                               data=result.frf.data[measured]), "mesg sweep: the measured FRF")
    require_finite("mesg sweep: the measured FRF's uncertainty", result.uncertainty[measured],
                   where=f[measured], unit="Hz")
    emit(flag_csv(sweep_csv(result, _sweep_metadata(args, loop, options)), status),
         out / "frf.csv")
    dense = digital_frf(loop, np.geomspace(f[0], f[-1], 600), options)  # the model's curve
    bench = f"virtual 35670A, compiled C {compiled['precision']}" if compiled else \
        "virtual 35670A"
    written = ["frf.csv", "sweep.png"]
    emit(sweep_png(result, model, dense, outputs, f"mesg sweep --test {args.test} ({bench}) "
                   f"vs digital model{flag}"), out / "sweep.png")
    found = summarize_sweep(result, model, outputs)
    summary = {"test": args.test, "description": PRESETS[args.test].description,
               "loop": {**{k: v for k, v in result.frf.metadata.items()
                           if k in ("configuration", "model", "stiffness_comp", "outer",
                                    "inner", "parameters", "nominal")},
                        "method": options.method.value},
               "points": found.points, "frequency_hz": f.tolist(),
               "saturated_points": found.saturated_points,
               "contact_points": found.contact_points,
               "contact": np.asarray(result.contact, dtype=bool).tolist(),
               "rotor_lost": result.lost, "simulated_s": result.simulated_s,
               "error_vs_digital_model": found.errors_dict(), "stability": status.to_dict()}
    if compiled:
        summary["controller"] = compiled
    causes = saturation_causes(loop, result, options)
    if causes is not None:
        summary["saturation_cause"] = causes.cause
    stiffness = None
    if args.test == "stiffness":
        stiffness = stiffness_estimate(loop, result, dense)
        model_s = stiffness_estimate(loop, result, model).model
        summary["suspension_stiffness_n_m_per_rad"] = [
            float(v) if m else None for v, m in zip(stiffness.stiffness, measured,
                                                    strict=True)]
        summary["suspension_stiffness_uncertainty_n_m_per_rad"] = [
            float(v) if m and np.isfinite(v) else None
            for v, m in zip(stiffness.uncertainty, measured, strict=True)]
        summary["suspension_stiffness_low_snr"] = stiffness.low_snr.tolist()
        summary["model_suspension_stiffness_n_m_per_rad"] = [float(v) for v in model_s]
        emit(figure_png(stiffness_figure(stiffness, f"mesg sweep --test stiffness "
                                         f"({bench}): suspension stiffness{flag}")),
             out / "stiffness.png")
        written.append("stiffness.png")
    write_json(out / "summary.json", require_finite_document("mesg sweep: summary.json",
                                                             summary))
    written.append("summary.json")
    lost = (f" ROTOR LOST at point {found.lost_index} ({found.lost_hz:g} Hz): "
            f"{CAUSE_PHRASES[causes.cause]}; later points are not measured;"
            ) if found.lost_index is not None else ""
    sys.stdout.write(f"{args.test}: {found.points} points, {found.saturated_points} with the "
                     f"DAC saturated, {found.contact_points} with rotor contact,{lost} "
                     f"{result.simulated_s:.3g} s simulated; wrote {', '.join(written)} in "
                     f"{args.out}{flag}\n")
    if compiled:
        sys.stdout.write(f"  controller: the {what} ({compiled['method']}, "
                         f"{compiled['structure']} sections) in place of the Python model "
                         "of the DSP; the plant, DAC, ADC and noise are the bench's\n")
    for e in found.errors:
        sys.stdout.write(f"  {source} -> {e.output}: {_path_error_text(e)}{flag}\n")
    if stiffness is not None:
        sys.stdout.write(_stiffness_text(stiffness, model_s, measured) + flag + "\n")
    if found.worst_ratio is not None:
        sys.stdout.write(_low_snr_hint(args, found.worst_ratio) + flag + "\n")
    if causes is not None:
        sys.stdout.write(f"  hint: {_saturation_hint(args, found, causes, options)}{flag}\n")


def _sweep_metadata(args, loop, options) -> dict:
    """What ``frf.csv``'s header adds to the sweep's own metadata: the test, the loop as
    :func:`mesg.cli.common.loop_record` names it (``loop`` its heading), the source level,
    the ADC and the pick-off noise."""
    record = loop_record(loop, options)
    noisy = bool(options.noise_v_per_rthz)
    return {"test": args.test, "loop": record.pop("label"), **record,
            "level_v": 1e-3 * args.level_mv,
            "adc_bits": options.adc_bits,
            "adc_range_v": options.adc_range_v if options.adc_bits is not None else None,
            "noise_v_per_rthz": options.noise_v_per_rthz,
            "seed": (DEFAULT_SEED if args.seed is None else args.seed) if noisy else None}


#: What lost the rotor, by :attr:`mesg.bench.summaries.SaturationCauses.cause`, as the
#: sweep's first line says it.
CAUSE_PHRASES = {
    "unstable": "the loop swept is unstable",
    "level": "the source level drives the DAC past its limit",
    "range": "the source level drives the position past the ADC's range",
    "quantisation": "the ADC's quantisation drives the DAC past its limit",
    "noise": "the pick-off noise drives the DAC past its limit",
    "unknown": "the loop could not hold it (saturation or an unstable loop)"}


def _saturation_hint(args, found, causes, options) -> str:
    """What saturated the DAC or lost the rotor (:func:`mesg.bench.summaries.
    saturation_causes`), and the option that removes it."""
    limit = f"+-{causes.dac_limit_v:g} V"
    if found.saturated_points:
        what = (f"the DAC saturated at {found.saturated_points} of {found.points} points "
                "(left out of the errors: the clipped loop is not the linear model)")
    else:
        what = f"the rotor was lost at point {found.lost_index} ({found.lost_hz:g} Hz)"
    now = f"(now {args.level_mv:g})"
    cause = causes.cause
    if cause == "level":
        return (f"{what}: the source level drives the DAC to {causes.level_dac_v:.3g} V "
                f"there, over its {limit}: lower --level-mv below "
                f"{1e3 * causes.level_dac_limit_v:.4g} {now}")
    if cause == "range":
        return (f"{what}: the source level drives the position to {causes.level_pos_v:.3g} V "
                f"there, past the ADC's +-{causes.adc_range_v:g} V: lower --level-mv below "
                f"{1e3 * causes.level_pos_limit_v:.4g} {now}")
    if cause == "quantisation":
        more = (f"raise --adc-bits to at least {causes.adc_bits_needed}"
                if causes.adc_bits_needed is not None else "raise --adc-bits")
        return (f"{what}: not the source level (it asks {causes.level_dac_v:.2g} V of the "
                f"DAC) but the ADC's quantisation: half its {causes.adc_step_v:.3g} V step "
                f"(--adc-bits {options.adc_bits} over +-{causes.adc_range_v:g} V) drives "
                f"the DAC to {causes.quantisation_dac_v:.3g} V through the loop, over its "
                f"{limit}, at any level: {more}")
    if cause == "noise":
        return (f"{what}: the pick-off noise (--noise {options.noise_v_per_rthz:g} "
                f"V/sqrt(Hz)) reaches {causes.noise_dac_v:.3g} V at the DAC (3 sigma), "
                f"over its {limit}: lower --noise below {causes.noise_limit_v_per_rthz:.2g}")
    if cause == "unstable":
        return (f"{what}: the DSP loop swept is unstable, its DAC runs to the limit at any "
                "level: change the design or --method (mesg stability --domain digital "
                "names its poles)")
    return (f"{what}: none of the source level ({causes.level_dac_v:.3g} V at the DAC), the "
            f"ADC's quantisation ({causes.quantisation_dac_v:.3g} V) or the pick-off noise "
            f"({causes.noise_dac_v:.3g} V) reaches the DAC's {limit} alone: lower --level-mv "
            f"{now}"
            + (f" or --noise (now {options.noise_v_per_rthz:g} V/sqrt(Hz))"
               if options.noise_v_per_rthz else ""))


def _left_out_text(e) -> str:
    from mesg.bench.summaries import LOW_SNR_RATIO

    reasons = [(e.low_snr_points, "SNR too low, their 95 % uncertainty >= "
                                  f"{100 * LOW_SNR_RATIO:g} % of the value"),
               (e.saturated_points, "the DAC saturated"),
               (e.contact_points, "rotor contact")]
    return "; ".join(f"{n} with {why}" for n, why in reasons if n)


def _path_error_text(e) -> str:
    """One path's line of ``mesg sweep``: the largest error over the compared points,
    and how many were left out and why."""
    if e.max_abs_db is None:
        if not e.left_out:
            return "no point measured (the rotor was lost at the first)"
        return f"no point to compare with the digital model: {_left_out_text(e)}"
    text = f"max |error| vs digital model {e.max_abs_db:.3g} dB, {e.max_abs_deg:.3g} deg"
    if e.left_out:
        text += (f" over {e.compared} point{'s' if e.compared != 1 else ''}; {e.left_out} "
                 f"left out: {_left_out_text(e)}")
    return text


def _stiffness_text(estimate, model, measured) -> str:
    import numpy as np

    good = measured & ~estimate.low_snr
    n_low = int(np.sum(measured & estimate.low_snr))
    if not good.any():
        return (f"  suspension stiffness: not determined at any point ({n_low} with the "
                "uncertainty >= 50 % of the value); see stiffness.png")
    s, u, f = estimate.stiffness[good], estimate.uncertainty[good], \
        estimate.frequency_hz[good]
    with np.errstate(divide="ignore", invalid="ignore"):
        deviation = 100 * np.max(np.abs(s / model[good] - 1.0))
    text = (f"  suspension stiffness {s.min():.4g} to {s.max():.4g} N m/rad over "
            f"{f.min():g}-{f.max():g} Hz (largest uncertainty {np.max(u / s) * 100:.2g} %), "
            f"within {deviation:.2g} % of the digital model; see stiffness.png")
    if n_low:
        text += f" ({n_low} points left out: uncertainty >= 50 % of the value)"
    return text


def _low_snr_hint(args, worst_ratio: float) -> str:
    """What to change for the points whose uncertainty is comparable to their value: the
    uncertainty falls as 1/level and 1/sqrt(integration time)."""
    import math

    from mesg.bench.summaries import LOW_SNR_RATIO

    factor = worst_ratio / LOW_SNR_RATIO
    return (f"  hint: points below the noise floor: raise --level-mv (now {args.level_mv:g})"
            f" about {math.ceil(factor * 10) / 10:g} times, or --integrate-cycles (now "
            f"{args.integrate_cycles:g}) about {math.ceil(factor ** 2):g} times, to bring "
            "the worst within the limit (a path the loop decouples may stay below the noise "
            "whatever the level; a level past the DAC's range saturates it)")


# --------------------------------------------------------------------------------------
# turntable
# --------------------------------------------------------------------------------------

def add_turntable(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg turntable``."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--rates-dps", type=signed_list_arg, default=DEFAULT_RATES_DPS,
                   metavar="R1,R2,...",
                   help=f"table rates, deg/s (default: {_numbers(DEFAULT_RATES_DPS)})")
    p.add_argument("--axis", choices=("x", "y", "both"), default=None,
                   help="the table's axis: rate about x read on drive_y, about y read on "
                        "drive_x (default: both for an anisotropic --params, x otherwise)")
    p.add_argument("--out", metavar="FILE", help="summary JSON (default: print only)")
    add_allow_unstable(p)


def _turntable_document(result, axis: str, status) -> dict:
    """The JSON fields of one axis's turntable result."""
    import math

    import numpy as np

    from mesg.bench.summaries import TURNTABLE_AXES

    rate_input, drive_name = TURNTABLE_AXES[axis]
    # a rate that lost the rotor has no steady output (NaN): null, left out of the fit
    drive = [float(v) if math.isfinite(v) else None for v in result.outputs_v]
    saturated = np.asarray(result.saturated, dtype=bool)
    contact = np.asarray(result.contact, dtype=bool)
    return {"axis": axis, "input": rate_input, "output": drive_name,
            "rates_dps": result.rates_dps.tolist(), f"{drive_name}_v": drive,
            "saturated": saturated.tolist(), "contact": contact.tolist(),
            "fitted_rates_dps": result.rates_dps[~saturated & ~contact].tolist(),
            "saturated_rates_dps": result.rates_dps[saturated].tolist(),
            "lost_rates_dps": result.rates_dps[~np.isfinite(result.outputs_v)].tolist(),
            "scale_factor_mv_per_dps": result.scale_factor_mv_per_dps,
            "nonlinearity_pct_fs": result.nonlinearity_pct_fs,
            # asymmetry needs rates of both signs: null (and "n/a") without
            "asymmetry_pct": (result.asymmetry_pct if math.isfinite(result.asymmetry_pct)
                              else None),
            "range_dps": result.range_dps, "stability": status.to_dict()}


def _turntable_lines(result, axis: str, flag: str) -> list[str]:
    """The printed lines of one axis's turntable result."""
    import math

    import numpy as np

    from mesg.bench.summaries import TURNTABLE_AXES

    rate_input, drive_name = TURNTABLE_AXES[axis]
    saturated = np.asarray(result.saturated, dtype=bool)
    contact = np.asarray(result.contact, dtype=bool)
    fitted = result.rates_dps[~saturated & ~contact]
    lost = result.rates_dps[~np.isfinite(result.outputs_v)]
    asymmetry = (_rounding(result.asymmetry_pct, "%") if math.isfinite(result.asymmetry_pct)
                 else "n/a (needs positive and negative rates)")
    lines = [f"rate about {axis} ({rate_input}), read on {drive_name}:",
             f"  scale factor {result.scale_factor_mv_per_dps:.6g} mV/(deg/s), "
             f"nonlinearity {_rounding(result.nonlinearity_pct_fs, '% FS')}, "
             f"asymmetry {asymmetry}, fitted over {fitted.size} of {result.rates_dps.size} "
             f"rates ({fitted.min():g} to {fitted.max():g} deg/s){flag}",
             f"  linear range +-{result.range_dps:.5g} deg/s (the largest rate the DAC "
             f"rebalances without saturating){flag}"]
    if saturated.any():
        rates = result.rates_dps[saturated]
        beyond = np.abs(rates) > result.range_dps
        why = ("beyond the range: the DAC clips" if beyond.all() else
               "the DAC clipped (in the run-up or at the rate)")
        lost_note = (f"; the rotor was lost at {_listed(lost)} deg/s" if lost.size else "")
        lines.append(f"  saturated, left out of the fit: {_listed(rates)} deg/s ({why}"
                     f"{lost_note}){flag}")
    touching = result.rates_dps[contact & ~saturated]
    if touching.size:
        lines.append("  rates with rotor contact (left out of the fit): "
                     + ", ".join(f"{r:g}" for r in touching) + " deg/s")
    return lines


def turntable(args) -> None:
    """``mesg turntable``: scale factor, linearity, asymmetry and range, per axis."""
    refuse_unused(args)
    import numpy as np

    from mesg.bench.summaries import axis_turntable
    from mesg.errors import ConfigurationError
    from mesg.finite import require_finite_document
    from mesg.io.sweep import write_json

    options = digital_options(args)
    loop = build_loop(args)
    status = check_stability(args, loop, options)
    if len(args.rates_dps) < 3:
        given = ",".join(f"{r:g}" for r in args.rates_dps)
        raise UsageError(f"mesg turntable: --rates-dps {given}: {len(args.rates_dps)} "
                         "rate(s): give at least 3, e.g. -100,0,100")
    choice = args.axis or ("x" if loop.plant.isotropic else "both")
    axes = ("x", "y") if choice == "both" else (choice,)
    results = {}
    for axis in axes:
        try:
            results[axis] = axis_turntable(loop, np.asarray(args.rates_dps), axis=axis,
                                           options=options)
        except ConfigurationError as exc:
            if axis == "x":
                raise
            raise UsageError(f"mesg turntable: --axis y: {exc}") from None
        status = results[axis].stability or status
    documents = {axis: _turntable_document(result, axis, status)
                 for axis, result in results.items()}
    # one axis: its fields at the top level (as before --axis); both: one block per axis
    document = (next(iter(documents.values())) if len(documents) == 1
                else {"axes": documents, "stability": status.to_dict()})
    document = {"loop": loop_heading(loop, options), **document}
    require_finite_document("mesg turntable", document)
    if args.out:
        write_json(args.out, document)
    lines = [f"turntable: {loop_heading(loop, options)}{status.flag}"]
    if choice == "x" and not loop.plant.isotropic:
        lines.append("axis x only (--axis x): the rotor is anisotropic, --axis y or both "
                     "measures the other axis's scale factor and range")
    for axis, result in results.items():
        lines += _turntable_lines(result, axis, status.flag)
    sys.stdout.write("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------
# vibration-table
# --------------------------------------------------------------------------------------

def add_vibration(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg vibration-table``."""
    add_loop(p)
    add_digital(p, domain=None)
    p.add_argument("--freq-hz", type=freq_list_arg, default=DEFAULT_VIBRATION_HZ,
                   metavar="F1[,F2...]", help="table frequencies, Hz, below Nyquist "
                   f"(default: {_numbers(DEFAULT_VIBRATION_HZ)})")
    p.add_argument("--amplitude-dps", type=freq_list_arg, default=(10.0,),
                   metavar="A1[,A2...]", help="table rate amplitudes, deg/s (default: 10)")
    p.add_argument("--misalignment-db", type=float, default=-80.0, metavar="DB",
                   help="installation misalignment: the fraction of the table rate that "
                        "appears about the other axis, dB")
    add_dsp_noise(p)
    p.add_argument("--identify", action="store_true",
                   help="after the table run, separate the misalignment from the loop's own "
                        "coupling (mesg.ident.vibration): the table is run again with the gyro "
                        "normal and reversed (indexed 180 deg about its input axis), and the "
                        "estimates are printed next to the values the virtual table was given")
    p.add_argument("--single-mounting", action="store_true",
                   help="with --identify: the normal mounting only (the separation then rests "
                        "on the model's shapes alone)")
    p.add_argument("--from-csv", metavar="FILE",
                   help="identify from measured table runs instead (columns frequency_hz, "
                        "cross_re, cross_im, sensing_re, sensing_im and/or reversed_...; "
                        "optional ..._sigma); the loop options give the model (its nominal set) "
                        "(default: none, the virtual table)")
    p.add_argument("--out", metavar="FILE", help="summary JSON (default: print only)")
    add_allow_unstable(p)


def _or_none(values) -> list:
    """Floats of ``values``, None where one is not finite (does not apply)."""
    import math

    return [float(v) if math.isfinite(v) else None for v in values]


def _db(value: float) -> str:
    import math

    return f"{value:7.2f} dB" if math.isfinite(value) else "    n/a   "


#: The margin by which the loop's own coupling must exceed both the misalignment and
#: the noise floor to be "visible" (:func:`mesg.bench.procedures.vibration_table`).
VISIBLE_MARGIN_DB = 6.0


def _vibration_header(loop, options, misalignment_db: float, identify: bool,
                      flag: str) -> list[str]:
    """The lines that say which loop a vibration table ran, which ratio its dB are and
    what "visible" means."""
    eps = 10 ** (misalignment_db / 20)
    lines = [f"vibration-table: {loop_heading(loop, options)}\n",
             f"table: a sine rate about x (rate_x), the misalignment {misalignment_db:g} dB "
             f"adding eps = {eps:.4g} rad of it about y (rate_y); coupling = "
             "|rate_out_x| / |rate_out_y| at the table frequency (the cross-axis output "
             "over the sensing one), dB; \"loop alone\": the same without misalignment "
             "or noise\n",
             f"visible: the loop's own coupling is at least {VISIBLE_MARGIN_DB:g} dB above "
             "both the misalignment and the pick-off noise floor, without DAC saturation "
             "or rotor contact (a change of the loop's decoupling shows on this table)\n"]
    if identify:
        lines.append("identified: eps, the misalignment angle in rad (in phase with the "
                     "table rate, and in quadrature), and the loop's own coupling "
                     "rate_out_x / rate_out_y, dB and deg\n")
    return [line[:-1] + flag + "\n" for line in lines]


def _identification_lines(ident, prefix: str, loop_coupling=None,
                          table_db: float | None = None) -> list[str]:
    """The printed lines of a vibration-table identification."""
    import math

    import numpy as np

    def interval(pair) -> str:
        return "[" + ", ".join(f"{v:.2f}" if math.isfinite(v) else "-inf" for v in pair) + "]"

    eps = ident.misalignment
    given = (f" (table given {table_db:g} dB, +{10 ** (table_db / 20):.4g} rad)"
             if table_db is not None else "")
    lines = [f"{prefix}identified misalignment {ident.misalignment_db:.3f} dB "
             f"{interval(ident.misalignment_db_interval)} 95 %, eps = {eps.real:+.5g} rad "
             f"+- {ident.misalignment_halfwidth[0]:.2g}, quadrature {eps.imag:+.2g} rad "
             f"+- {ident.misalignment_halfwidth[1]:.2g}{given}\n"]
    for i, f_hz in enumerate(ident.frequency_hz):
        c = ident.coupling[i]
        own = ""
        if loop_coupling is not None:
            z = loop_coupling[i]
            own = (f"; loop alone {20 * math.log10(abs(z)):.3f} dB "
                   f"{math.degrees(np.angle(z)):+.1f} deg")
        lines.append(f"{prefix}{f_hz:>8.4g} Hz: own coupling {20 * math.log10(abs(c)):.3f} dB "
                     f"{interval(ident.coupling_db_interval[i])} "
                     f"{math.degrees(np.angle(c)):+.1f} deg{own}; nominal model "
                     f"{20 * math.log10(abs(ident.model_coupling[i])):.3f} dB\n")
    physical = []
    for name, value, (low, high) in zip(ident.parameters, ident.parameter_errors,
                                        ident.parameter_intervals, strict=True):
        physical.append(f"{name} {100 * value:+.3g} % [{100 * low:+.3g}, {100 * high:+.3g}]"
                        if math.isfinite(value) else f"{name} not separated")
    if physical:
        lines.append(f"{prefix}true plant over nominal: {', '.join(physical)}\n")
    lines.append(f"{prefix}identifiability: {ident.verdict} (condition number "
                 f"{ident.condition_number:.3g})\n")
    return lines


def _vibration_from_csv(args, loop, options, status) -> None:
    """``mesg vibration-table --from-csv``: identify from measured table runs."""
    from mesg.ident.vibration import identify_vibration, read_vibration_csv
    from mesg.io.sweep import write_json

    given = [option for option, value, default in (
        ("--freq-hz", args.freq_hz, DEFAULT_VIBRATION_HZ),
        ("--amplitude-dps", args.amplitude_dps, (10.0,)),
        ("--misalignment-db", args.misalignment_db, -80.0)) if value != default]
    given += [f"--{name.replace('_', '-')}" for name in ("noise", "adc_bits", "adc_range_v",
                                                         "seed")
              if getattr(args, name, None) is not None]
    for option in given + (["--identify"] if args.identify else []) + \
            (["--single-mounting"] if args.single_mounting else []):
        raise refuse(args.command, option, "with --from-csv the table runs are the file's "
                     "(no virtual table is run)")
    data = read_vibration_csv(args.from_csv)
    ident = identify_vibration(loop, data, options=options)
    if args.out:
        write_json(args.out, {"source": data.source, "identification": ident.to_dict(),
                              "stability": status.to_dict()})
    sys.stdout.write("".join(_identification_lines(ident, "")))


def vibration(args) -> None:
    """``mesg vibration-table``: where is the loop's own cross-coupling visible? With
    ``--identify`` or ``--from-csv``: the misalignment and the loop's own coupling
    separated (:mod:`mesg.ident.vibration`)."""
    refuse_unused(args)
    import math

    import numpy as np

    from mesg.bench.procedures import vibration_table
    from mesg.bench.summaries import vibration_verdicts
    from mesg.finite import require_finite_document
    from mesg.io.sweep import write_json

    if args.single_mounting and not args.identify:
        raise refuse(args.command, "--single-mounting", "only with --identify")
    check_seed(args)
    options = digital_options(args)
    rng = noise_rng(args)
    loop = build_loop(args)
    if args.from_csv:
        status = check_stability(args, loop, options)
        _vibration_from_csv(args, loop, options, status)
        return
    nyquist = loop.plant.electronics.sample_rate_hz / 2
    if max(args.freq_hz) >= nyquist:
        raise UsageError(f"mesg vibration-table: --freq-hz {max(args.freq_hz):g}: must lie "
                         f"below the Nyquist frequency {nyquist:g} Hz of the DSP")
    status = check_stability(args, loop, options)
    documents, lines = [], []
    for amplitude in args.amplitude_dps:
        result = vibration_table(loop, np.asarray(args.freq_hz), float(amplitude),
                                 misalignment_db=args.misalignment_db, options=options,
                                 rng=rng)
        point_status = result.stability or status
        documents.append({"frequency_hz": result.frequency_hz.tolist(),
                          "amplitude_dps": result.amplitude_dps,
                          "misalignment_db": result.misalignment_db,
                          # NaN where the rotor was lost (flagged saturated),
                          # -inf noise without noise: null (does not apply)
                          "coupling_db": _or_none(result.coupling_db),
                          "loop_coupling_db": _or_none(result.loop_coupling_db),
                          "noise_db": _or_none(result.noise_db),
                          "visible": result.visible.tolist(),
                          "saturated": result.saturated.tolist(),
                          "contact": np.asarray(result.contact, dtype=bool).tolist(),
                          "stability": point_status.to_dict()})
        for v in vibration_verdicts(result):
            noise_text = f", noise {v.noise_db:7.2f} dB" if math.isfinite(v.noise_db) else ""
            lines.append(f"{amplitude:>7.4g} deg/s {v.frequency_hz:>8.4g} Hz: measured "
                         f"{_db(v.coupling_db)}, loop alone {_db(v.loop_coupling_db)}"
                         f"{noise_text}, misalignment {v.misalignment_db:g} dB: "
                         f"{v.verdict.text}{point_status.flag}\n")
        if args.identify:
            from mesg.ident.vibration import (
                identify_vibration,
                loop_ratios,
                run_vibration_table,
            )

            data = run_vibration_table(loop, np.asarray(args.freq_hz), float(amplitude),
                                       misalignment_db=args.misalignment_db,
                                       mountings=(1,) if args.single_mounting else (1, -1),
                                       options=options, rng=rng)
            ident = identify_vibration(loop, data, options=options)
            own = loop_ratios(loop, data.frequency_hz, options)[0]
            documents[-1]["identification"] = {
                **ident.to_dict(), "table_misalignment_db": args.misalignment_db,
                "loop_coupling": [[float(z.real), float(z.imag)] for z in own]}
            lines += _identification_lines(ident, f"{amplitude:>7.4g} deg/s ", own,
                                           args.misalignment_db)
    document = documents[0] if len(documents) == 1 else \
        {"stability": status.to_dict(), "amplitudes": documents}
    require_finite_document("mesg vibration-table", document)
    if args.out:
        write_json(args.out, document)
    # after the runs, which refuse a misalignment out of range before it is used here
    header = _vibration_header(loop, options, args.misalignment_db, args.identify,
                               status.flag)
    sys.stdout.write("".join(header + lines))


# --------------------------------------------------------------------------------------
# import
# --------------------------------------------------------------------------------------

#: What ``mesg import --out`` writes, by the file's extension.
IMPORT_FORMATS = {".csv": "CSV", ".json": "JSON"}


def add_import(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg import``."""
    p.add_argument("file", help="the analyzer file: SDF binary, a DSA ASCII set "
                   "(BASE.HDR/.X/.TXT) or CSV, told apart by their content")
    p.add_argument("--out", metavar="FILE",
                   help="write the FRF here: FILE.csv as mesg's FRF CSV, FILE.json as its "
                        "FRF JSON (default: CSV on stdout)")


def import_out_format(out: str | None) -> str:
    """``csv`` or ``json`` for ``--out`` (csv without it); a UsageError (exit 2, before
    anything is read) for another extension."""
    if out is None:
        return "csv"
    suffix = Path(out).suffix.lower()
    if suffix not in IMPORT_FORMATS:
        raise UsageError(f"mesg import: --out {out!r}: extension {suffix or '(none)'!r}: "
                         f"expected {' or '.join(IMPORT_FORMATS)} (mesg's FRF "
                         f"{' or '.join(IMPORT_FORMATS.values())})")
    return IMPORT_FORMATS[suffix].lower()


def import_file(args) -> None:
    """``mesg import``: an analyzer file as mesg's FRF CSV (or JSON for a .json --out)."""
    kind = import_out_format(args.out)
    from mesg.finite import require_finite_frf
    from mesg.io import frf_to_csv, frf_to_json
    from mesg.io.analyzer import read_measured

    frf = require_finite_frf(read_measured(args.file), f"mesg import: {args.file}")
    text = frf_to_json(frf) if kind == "json" else frf_to_csv(frf)
    if args.out:
        emit(text, args.out)
        what = ", ".join(v for v in (frf.metadata.get("format"), frf.metadata.get("data_type"))
                         if v)
        sys.stderr.write(f"mesg: {frf.frequency_hz.size} points ({what}) "
                         f"{frf.frequency_hz[0]:g} to {frf.frequency_hz[-1]:g} Hz -> {args.out} "
                         f"({kind.upper()})\n")
    else:
        sys.stdout.write(text)


#: A turntable figure in % below this is the rounding of an exactly linear loop (the
#: linear model's relative rounding is ~1e-16; a real nonlinearity is ppm and above).
ROUNDING_PCT = 1e-9


def _rounding(value_pct: float, unit: str) -> str:
    """A turntable nonlinearity or asymmetry; below :data:`ROUNDING_PCT` as the bound,
    not as a number: the simulated loop is linear, and the figure is rounding."""
    if abs(value_pct) < ROUNDING_PCT:
        return f"< {ROUNDING_PCT:g} {unit} (rounding: the loop is linear)"
    return f"{value_pct:.3g} {unit}"
