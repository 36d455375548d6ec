"""``mesg calibrate stiffness``: the stiffness-compensation ratio k* of each axis from
closed-loop sweeps, and the calibrated parameter file (:mod:`mesg.ident.calibration`)."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from mesg.cli.common import FORMULATIONS, UsageError, check_stability, refuse
from mesg.cli.options import (
    add_digital,
    add_dsp_noise,
    add_params,
    bounded_int_arg,
    digital_options,
    load_sets,
    noise_rng,
    positive_float_arg,
)

#: The calibrations ``mesg calibrate`` offers.
WHAT = ("stiffness",)
#: The seed's Fig. 10 cases C1, C2, C3 (mesg.ident.calibration.SEED_RATIOS, which this
#: module does not import at parse time).
SEED_RATIOS = "0,1,2"
VIRTUAL_SWEEP = {"f_min": 2.0, "f_max": 3000.0, "points": 31, "settle_cycles": 5.0,
                 "integrate_cycles": 10.0, "level_mv": 5.0}
MAX_RATIO = 10.0
#: The closed-loop path of each axis (mesg.ident.calibration.PATHS).
AXIS_PATHS = {"x": ("excite_x", "pos_x"), "y": ("excite_y", "pos_y")}
#: The tests whose sweeps calibrate accepts (the others are mesg identify's).
OWN_TESTS = ("closed-loop", "stiffness")

CALIBRATE_EPILOG = """\
stiffness:
  Each FILE is a closed-loop sweep (excite_x -> pos_x of the stiffness-compensated loop,
  seed Fig. 10; a stiffness sweep's pos_x is the same; or the same test on the y axis,
  excite_y -> pos_y, --axis y) measured with the DSP designed from --nominal at its own
  ratio k (--stiffness-comp, one per file). The plant is fitted to all files at once
  (mesg identify's grey-box fit); k*_i is the ratio whose net spring on axis i,
  k Kn_nom,i G_i/G_nom,i - Kn_i, is 0 (G = Kv Ka Ks), with its 95 % interval. One file
  at one k determines it; several k are a check.
  --virtual sweeps the true plant (--params) on the virtual bench at each k instead
  (default 0,1,2: the seed's C1/C2/C3; both axes for an anisotropic --params or
  --nominal, x for an isotropic one) and also prints the true k*.

axes: the loop has one k for both axes; Kc_i is built per axis from --nominal. An axis
  is calibrated when its Kn is free and the files sweep it. The bare Kn (the isotropic
  default) moves both axes by one factor: one k*, and sweeps of x calibrate y too.
  With per-axis names (Kn_x, Kn_y: the default for an anisotropic --params or
  --nominal) each axis has its own k*; an axis no file sweeps is reported as not
  calibrated and keeps the nominal's Kn.

scores: of each file, of the model at each k and at k*, the largest deviation from
  0 dB over 10-100 Hz (--band-hz; flatness: the seed's "flat at 0 dB") and the
  peak-to-peak ripple there; and the peak over the whole sweep with its frequency (the
  closed loop's resonance near crossover, above the band). The flattest k of the model
  is printed too: it lies a little above k* (the rotor's inertia lifts the top of the
  band), which is why k* is fitted, not picked by flatness.
  The stiffness increase (seed Fig. 11) k* gives over no compensation, per axis, at the
  design's reference frequency.

--out writes the --nominal set with Kn_i = k*_i Kn_nom,i (one Kn when the axes share
  one k*: the bare Kn fitted, or both axes calibrated on an isotropic --nominal with
  k*_y/k*_x within its interval of 1): with it, k = 1 (Kc = Kn/(Ks Kv Ka)) is the
  proper compensation on this gyro; every other value is the nominal's.

refusals (exit 1, one line): a file that is not a closed-loop sweep, Kn not free, a
  fit that misses the data or does not determine k*.
"""


def _ratios(text: str, option: str = "--stiffness-comp") -> list[float]:
    values = []
    for part in text.split(","):
        try:
            value = float(part)
        except ValueError:
            value = math.nan
        if not 0 <= value <= MAX_RATIO:
            raise UsageError(f"mesg calibrate: {option} {text!r}: item {part.strip()!r}: "
                             f"expected a ratio 0 to {MAX_RATIO:g} (0 none, 1 proper)")
        values.append(value)
    return values


def _band(text: str | None) -> tuple[float, float]:
    if text is None:
        return 10.0, 100.0
    try:
        low, high = (float(v) for v in text.split(","))
    except ValueError:
        low = high = math.nan
    if not (0 < low < high and math.isfinite(high)):
        raise UsageError(f"mesg calibrate: --band-hz {text!r}: expected LOW,HIGH in Hz with "
                         "0 < LOW < HIGH")
    return low, high


def _axes(text: str | None, args) -> list[int] | None:
    """--axis as axis indices: per FILE (one for all repeated), or the axes --virtual
    sweeps; None when not given."""
    if text is None:
        return None
    parts = [part.strip() for part in text.split(",")]
    if any(part not in AXIS_PATHS for part in parts):
        raise UsageError(f"mesg calibrate: --axis {text!r}: expected x or y, "
                         "comma-separated")
    axes = [tuple(AXIS_PATHS).index(part) for part in parts]
    if args.virtual:
        if len(set(axes)) != len(axes):
            raise UsageError(f"mesg calibrate: --axis {text!r}: an axis named twice; "
                             "with --virtual, the axes swept: x, y or x,y")
        return sorted(axes)
    if len(axes) == 1:
        return axes * len(args.files)
    if len(axes) != len(args.files):
        count = len(args.files)
        raise UsageError(f"mesg calibrate: --axis {text!r}: {len(axes)} axes for {count} "
                         f"file{'s' if count != 1 else ''}; expected one per file or one "
                         "for all")
    return axes


def add_calibrate(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg calibrate``."""
    p.add_argument("what", choices=WHAT,
                   help="what to calibrate: stiffness (the ratio k of the stiffness "
                        "compensation Kc, seed Figs. 10-11)")
    p.add_argument("files", nargs="*", metavar="FILE",
                   help="closed-loop sweeps: SDF, DSA ASCII, CSV (mesg's sweep CSV with "
                        "its uncertainty), mesg frf JSON (none with --virtual)")
    p.add_argument("--virtual", action="store_true",
                   help="sweep the --params plant on the virtual bench instead of files")
    p.add_argument("--stiffness-comp", metavar="K[,K...]", default=None,
                   help="the ratio k of each FILE, one per file (required with files); with "
                        f"--virtual the ratios swept (default: {SEED_RATIOS}, the seed's "
                        "C1/C2/C3)")
    p.add_argument("--axis", metavar="AXIS[,AXIS...]", default=None,
                   help="files: the axis each FILE sweeps, x (excite_x -> pos_x) or y "
                        "(excite_y -> pos_y), one per file or one for all (default: the "
                        "file's signal names; x for an analyzer's unnamed response); "
                        "--virtual: the axes swept, x, y or x,y (default: x,y for an "
                        "anisotropic --params or --nominal, x for an isotropic one)")
    p.add_argument("--fit", metavar="NAMES", default=None,
                   help="free parameters, comma-separated, Kn among them (default: "
                        "Je,C,H,lam,Kn, per axis (Je_x,Je_y,...,Kn_x,Kn_y) for an "
                        "anisotropic --params or --nominal, those the data do not "
                        "determine held at the nominal; given: fitted as given)")
    p.add_argument("--band-hz", metavar="LOW,HIGH", default=None,
                   help="band of the flatness scores (default: 10,100, the seed's mid band)")
    p.add_argument("--model", choices=FORMULATIONS, default="rigid-body",
                   help="rotor formulation of the model (and of the --virtual plant)")
    add_params(p)
    add_digital(p, domain=None)
    v = VIRTUAL_SWEEP
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=None,
                   help=f"--virtual: first frequency, Hz (default: {v['f_min']:g})")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=None,
                   help=f"--virtual: last frequency, Hz (default: {v['f_max']:g})")
    p.add_argument("--points", type=bounded_int_arg("--points", 2, 2000), default=None,
                   help=f"--virtual: log-spaced points per sweep (default: {v['points']})")
    p.add_argument("--settle-cycles", type=positive_float_arg("--settle-cycles"),
                   default=None, help="--virtual: cycles to settle at each point (default: "
                                      f"{v['settle_cycles']:g})")
    p.add_argument("--integrate-cycles", type=positive_float_arg("--integrate-cycles"),
                   default=None, help="--virtual: cycles integrated at each point "
                                      f"(default: {v['integrate_cycles']:g})")
    p.add_argument("--level-mv", type=positive_float_arg("--level-mv"), default=None,
                   help=f"--virtual: source level, mV peak (default: {v['level_mv']:g})")
    add_dsp_noise(p)
    p.add_argument("--starts", type=bounded_int_arg("--starts", 0, 100), default=0,
                   metavar="N", help="random starts within +-30 %% of --nominal, besides it "
                                     "and the start read off the data (default: 0)")
    p.add_argument("--max-iterations", type=bounded_int_arg("--max-iterations", 5, 100000),
                   default=100, metavar="N", help="per start (default: 100)")
    p.add_argument("--out", metavar="TOML", default=None,
                   help="write the calibrated parameter file (the nominal set with "
                        "Kn_i = k*_i Kn_nom,i on each calibrated axis; default: print only)")
    p.add_argument("--json", metavar="FILE", default=None,
                   help="write k*, the scores, the stiffness increase and the fit as JSON "
                        "(default: none)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw the measured curves, the model at each k and at k* (.png or "
                        ".svg; default: none)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (default: one per fit start, on stderr)")


_SWEEP_OPTIONS = ("f_min", "f_max", "points", "settle_cycles", "integrate_cycles",
                  "level_mv", "noise", "adc_bits", "adc_range_v", "seed")


def _check_arguments(args) -> list[float]:
    """The ratios, every argument combination checked before anything is computed."""
    if args.virtual and args.files:
        raise UsageError(f"mesg calibrate: {args.files[0]!r}: --virtual sweeps the --params "
                         "plant; give files or --virtual, not both")
    if not args.virtual:
        if not args.files:
            raise UsageError("mesg calibrate stiffness: no FILE given: give the closed-loop "
                             "sweeps (with --stiffness-comp) or --virtual")
        for name in _SWEEP_OPTIONS:
            if getattr(args, name) is not None:
                option = "--" + name.replace("_", "-")
                raise refuse("calibrate", option, "sets the virtual bench; add --virtual "
                             "(files are measured already)")
        if args.stiffness_comp is None:
            raise UsageError("mesg calibrate: --stiffness-comp is required with files: the "
                             f"ratio k each of the {len(args.files)} was measured at")
        ratios = _ratios(args.stiffness_comp)
        if len(ratios) != len(args.files):
            raise UsageError(f"mesg calibrate: --stiffness-comp {args.stiffness_comp!r}: "
                             f"{len(ratios)} ratio{'s' if len(ratios) != 1 else ''} for "
                             f"{len(args.files)} file{'s' if len(args.files) != 1 else ''}; "
                             "expected one per file")
    else:
        ratios = _ratios(args.stiffness_comp or SEED_RATIOS)
        v = VIRTUAL_SWEEP
        low = v["f_min"] if args.f_min is None else args.f_min
        high = v["f_max"] if args.f_max is None else args.f_max
        if not low < high:
            raise UsageError(f"mesg calibrate: --f-min {low:g} Hz, --f-max {high:g} Hz: "
                             "expected --f-min below --f-max")
        if args.seed is not None and args.seed < 0:
            raise UsageError(f"mesg calibrate: --seed {args.seed}: expected an integer >= 0")
    allowed = {"out": (".toml",), "json": (".json",), "plot": (".png", ".svg")}
    for option, suffixes in allowed.items():
        value = getattr(args, option)
        if value is not None and Path(value).suffix.lower() not in suffixes:
            raise UsageError(f"mesg calibrate: --{option} {value!r}: expected a "
                             f"{' or '.join(suffixes)} file")
    return ratios


def _names(args, plant, nominal) -> tuple[tuple[str, ...], bool]:
    """The free parameters and whether they are the default set: the rotor and Kn, per
    axis when --nominal or --params is anisotropic (the plant must be free to differ
    between axes wherever either set says it does)."""
    from mesg.errors import ConfigurationError
    from mesg.ident.parameters import check_names, default_names, parse_names

    if args.fit is None:
        return default_names(nominal if not nominal.isotropic else plant), True
    names = parse_names(args.fit)
    try:
        check_names(names, nominal)
    except ConfigurationError as exc:
        raise UsageError(f"mesg calibrate: --fit {args.fit!r}: {exc}") from None
    return names, False


def _check_kn_free(args, names, axes) -> None:
    """Refuse, before any sweep, names that leave the Kn of every swept axis fixed."""
    from mesg.errors import ConfigurationError
    from mesg.ident.calibration import kn_names

    allowed = kn_names(axes)
    if not set(names) & set(allowed):
        raise ConfigurationError(f"calibrate: --fit {args.fit!r}: {allowed[0]} (or "
                                 f"{' or '.join(allowed[1:])}) must be free: k* is Kn "
                                 "relative to the gain")


def calibrate(args) -> None:
    """``mesg calibrate stiffness``: fit k*, print the scores, write the calibrated set."""
    ratios = _check_arguments(args)
    band = _band(args.band_hz)
    axes = _axes(args.axis, args)
    options = digital_options(args)  # refuses --seed without --noise, a bad --noise
    from dataclasses import replace

    from mesg.errors import MesgError
    from mesg.ident.calibration import calibrate_stiffness, compensation_ratio
    from mesg.ident.greybox import FitSettings
    from mesg.loop import LoopOptions

    plant, nominal = load_sets(args)
    names, default = _names(args, plant, nominal)
    base = LoopOptions("stiffness", args.model)
    model_dsp = replace(options, noise_v_per_rthz=0.0)
    if args.virtual:
        if axes is None:
            axes = [0] if plant.isotropic and nominal.isotropic else [0, 1]
        _check_kn_free(args, names, axes)
        experiments = _virtual(args, plant, nominal, base, ratios, axes, options, model_dsp)
    else:
        experiments = _from_files(args, nominal, base, ratios, axes, model_dsp)
        _check_kn_free(args, names, sorted({_axis_of(e) for e in experiments}))
    sources = [_source(e, experiments) for e in experiments]

    def say(line: str) -> None:
        if not args.quiet:
            sys.stderr.write(f"mesg: {line}\n")

    try:
        result = calibrate_stiffness(
            experiments, nominal, names=names, hold_undetermined=default,
            settings=FitSettings(random_starts=args.starts,
                                 max_iterations=args.max_iterations),
            band_hz=band, progress=say)
    except MesgError as error:
        raise refusal(error, args, names, plant, nominal, experiments) from None
    truth = tuple(compensation_ratio(plant, nominal, axis) for axis in (0, 1)) \
        if args.virtual else None
    sys.stdout.write(report_text(result, sources, args, truth))
    _write_outputs(args, result, experiments, sources, truth)


def _axis_of(experiment) -> int:
    from mesg.ident.calibration import experiment_axes

    return experiment_axes(experiment)[0]


def _source(experiment, experiments) -> str:
    """The experiment's name, with its axis when the files sweep both."""
    both = len({_axis_of(e) for e in experiments}) > 1
    axis = "xy"[_axis_of(experiment)]
    name = experiment.name
    return f"{name} ({axis})" if both and f" {axis} " not in f" {name} " else name


def _file_axis(measured) -> int:
    """The axis a file sweeps by its signal names: x unless it holds y's path only."""
    pairs = {(i, o) for i in measured.inputs for o in measured.outputs}
    return 1 if AXIS_PATHS["y"] in pairs and AXIS_PATHS["x"] not in pairs else 0


def _from_files(args, nominal, base, ratios, axes, model_dsp) -> list:
    from mesg.ident.calibration import closed_loop_experiment
    from mesg.io.analyzer import read_measured

    nyquist = nominal.electronics.sample_rate_hz / 2
    experiments = []
    for index, (file, k) in enumerate(zip(args.files, ratios, strict=True)):
        measured = read_measured(file)
        uncertainty = None
        if measured.metadata.get("format") == "CSV":
            from mesg.io.sweep import read_sweep_columns

            columns = read_sweep_columns(file)
            uncertainty = columns.uncertainty if columns is not None else None
        axis = axes[index] if axes is not None else _file_axis(measured)
        experiment, dropped = closed_loop_experiment(
            measured, axis, uncertainty=uncertainty, options=base, stiffness_comp=k,
            digital=model_dsp, name=file, nyquist_hz=nyquist)
        if dropped:
            sys.stderr.write(f"mesg: {file}: {dropped} of {measured.frequency_hz.size} points "
                             "left out (not finite, zero, or at or above the DSP's Nyquist "
                             f"frequency {nyquist:g} Hz)\n")
        experiments.append(experiment)
    return experiments


def _virtual(args, plant, nominal, base, ratios, axes, options, model_dsp) -> list:
    from mesg.bench.analyzer import SweepSettings, swept_sine
    from mesg.bench.procedures import PRESET_SETTLE_MIN_S, PRESETS, preset_loop
    from mesg.errors import ConfigurationError
    from mesg.ident.calibration import closed_loop_sweep_experiment
    from mesg.loop import Loop

    v = {k: (VIRTUAL_SWEEP[k] if getattr(args, k) is None else getattr(args, k))
         for k in VIRTUAL_SWEEP}
    try:
        settings = SweepSettings(v["f_min"], v["f_max"], points=v["points"],
                                 settle_cycles=v["settle_cycles"],
                                 integrate_cycles=v["integrate_cycles"],
                                 level_v=1e-3 * v["level_mv"],
                                 settle_min_s=PRESET_SETTLE_MIN_S)
    except ConfigurationError as exc:
        raise UsageError(f"mesg calibrate: {exc}") from None
    loop = Loop.build(plant, base, nominal=nominal)
    rng = noise_rng(args)
    experiments = []
    for k in ratios:
        measured = preset_loop(loop, PRESETS["closed-loop"], k)
        check_stability(args, measured, options)
        for axis in axes:
            source, output = AXIS_PATHS["xy"[axis]]
            sweep = swept_sine(measured, source, (output,), settings, options=options,
                               rng=rng)
            name = f"virtual k={k:g}" if axes == [0] else f"virtual {'xy'[axis]} k={k:g}"
            experiments.append(closed_loop_sweep_experiment(
                sweep, axis, options=base, stiffness_comp=k, digital=model_dsp, name=name,
                blocks=settings.blocks))
            if not args.quiet:
                which = "" if axes == [0] else f" ({source} -> {output})"
                sys.stderr.write(f"mesg: swept the closed loop at k = {k:g}{which} "
                                 f"({settings.frequencies().size} points)\n")
    return experiments


# --------------------------------------------------------------------------------------
# Refusals in calibrate's terms
# --------------------------------------------------------------------------------------

_PER_AXIS_FIELDS = (("rotor", "Je"), ("rotor", "C"), ("rotor", "lam"), ("electronics", "Kv"),
                    ("electronics", "Ka"), ("electronics", "Ks"), ("electronics", "Kn"))
_GAINS = ("Kv", "Ka", "Ks")


def _base_and_axes(name: str) -> tuple[str, tuple[int, ...]]:
    """``Je_x`` -> ("Je", (0,)); ``Je`` -> ("Je", (0, 1)); ``H`` -> ("H", (0,)) (a name
    without axes keyed on axis 0, as :func:`_held_differences` lists it)."""
    for suffix, axes in (("_x", (0,)), ("_y", (1,))):
        if name.endswith(suffix):
            return name[:-2], axes
    return name, (0, 1) if any(name == field for _, field in _PER_AXIS_FIELDS) or \
        name == "gain" else (0,)


def _anisotropic_fields(params) -> list[str]:
    return [name for block, name in _PER_AXIS_FIELDS
            if len(set(getattr(getattr(params, block), name))) > 1]


def _held_differences(plant, nominal, names) -> list[str]:
    """The values of the --params plant that differ from --nominal's and that no free
    name moves (the gains left out when the rotor is free: every electrical test sees
    the rotor relative to the gain, so a free rotor absorbs them)."""
    moved = set()
    for name in names:
        base, axes = _base_and_axes(name)
        if base == "spin":  # H and both axes' lambda
            moved |= {("H", 0), ("lam", 0), ("lam", 1)}
        moved |= {("Kv" if base == "gain" else base, axis) for axis in axes}
    rotor_free = any(_base_and_axes(n)[0] in ("Je", "C", "H", "lam", "Kn", "spin")
                     for n in names)
    out = []
    for block, field in _PER_AXIS_FIELDS:
        if rotor_free and field in _GAINS:
            continue
        true, believed = getattr(getattr(plant, block), field), \
            getattr(getattr(nominal, block), field)
        out += [f"{field}_{'xy'[axis]}" for axis in (0, 1)
                if true[axis] != believed[axis] and (field, axis) not in moved]
    for label, true, believed in (
            ("H", plant.rotor.H, nominal.rotor.H),
            ("delay", plant.electronics.compute_delay_samples,
             nominal.electronics.compute_delay_samples),
            ("skew", plant.electronics.pickoff_skew_rad, nominal.electronics.pickoff_skew_rad)):
        if true != believed and (label, 0) not in moved:
            out.append(label)
    return out


def _misfit_advice(args, names, plant, nominal, experiment) -> str:
    """What calibrate's user can change when the fitted model misses a sweep."""
    listed = ", ".join(names)
    if args.virtual:
        why = ("these are mesg's own sweeps of the --params plant with the DSP built from "
               f"--nominal, so the fit's free parameters ({listed}) cannot describe this "
               "rotor")
        bare = [n for n in names if n in ("Je", "C", "lam", "Kn", "Kv", "Ka", "Ks", "gain")]
        uneven, owner = _anisotropic_fields(plant), "the --params plant's"
        if not uneven:
            uneven, owner = _anisotropic_fields(nominal), "the --nominal set's"
        if bare and uneven:
            from mesg.ident.parameters import default_names

            per_axis = ",".join(default_names(plant if not plant.isotropic else nominal))
            return (f"{why}: {owner} {', '.join(uneven)} differ between axes, and "
                    f"{', '.join(bare)} move both axes by one factor; free them per axis "
                    f"(--fit {per_axis})")
        held = _held_differences(plant, nominal, names)
        if held:
            return (f"{why}: the fit holds at --nominal's values what differs in the "
                    f"--params plant: {', '.join(held)}; add them to --fit")
        return f"{why}; free more of the plant (--fit)"
    from mesg.ident.calibration import PATHS, experiment_axes

    source, output = PATHS[experiment_axes(experiment)[0]] if experiment is not None \
        else PATHS[0]
    k = f" at k = {experiment.options.k:g}" if experiment is not None else ""
    return (f"check that the file is a closed-loop sweep of {source} -> {output}{k} "
            "(--stiffness-comp, --axis) measured with the DSP built from --nominal "
            "(--domain/--method), or free more of the plant (--fit; per axis, _x/_y, for "
            "an anisotropic rotor)")


def refusal(error, args, names, plant, nominal, experiments):
    """``error`` of the calibration in calibrate's terms: no internal command name, the
    cause the user can act on, and only advice that calibrate can take (it fits
    closed-loop sweeps, from --nominal as the start).

    Returns
    -------
    MesgError
        Of the same class (a NotIdentifiableError keeps its attributes).
    """
    from mesg.ident.greybox import IdentificationError, NotIdentifiableError

    text = str(error)
    for prefix in ("identify: ", "calibrate_stiffness: "):
        text = text.removeprefix(prefix)
    text = text.replace("give a closer start (--params)",
                        "give a closer start (--nominal: the fit starts there)")
    text = text.replace("raise the iterations", "raise --max-iterations")
    if "does not describe" in text and "; is it that test" in text:
        head = text.split("; is it that test")[0]
        named = next((e for e in experiments if f"describe {e.name}:" in head), None)
        text = f"{head}; {_misfit_advice(args, names, plant, nominal, named)}"
    elif isinstance(error, NotIdentifiableError):
        others = [t for t in error.determined_by if t not in OWN_TESTS]
        if others and ", or measure more: " in text:
            text = (text.split(", or measure more: ")[0]
                    + f"; calibrate fits closed-loop sweeps only, which do not determine "
                    f"{'it' if len(error.combinations) == 1 else 'them'} (mesg identify "
                    f"with the {' or '.join(others)} sweep would)")
        elif others and "; the " in text and " test's response moves most with" in text:
            text = (text.split("; the ")[0]
                    + f"; of mesg's tests the {others[0]} sweep would determine "
                    f"{'it' if len(error.parameters) == 1 else 'them'} best (mesg "
                    "identify takes it; calibrate fits closed-loop sweeps only)")
    text = f"calibrate: {text}"
    if isinstance(error, NotIdentifiableError):
        return NotIdentifiableError(text, error.combinations, error.parameters,
                                    error.determined_by, error.kind)
    if isinstance(error, IdentificationError):
        return IdentificationError(text)
    try:
        return type(error)(text)
    except TypeError:  # an error class that takes more than a message: as it came
        return error


# --------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------

def _score_row(label: str, score) -> str:
    edge = " (edge)" if score.peak_at_edge else ""
    return (f"  {label:<40} {score.k:>9.6g} {score.deviation_db:>10.4f} "
            f"{score.ripple_db:>10.4f} {score.peak_db:>9.3f} at {score.peak_hz:>7.4g} Hz"
            f"{edge}")


def _kn_text(values) -> str:
    return f"{values[0]:.8g}" if values[0] == values[1] else \
        f"[{values[0]:.8g}, {values[1]:.8g}]"


def _truth_text(truth: float, estimate: tuple[float, float, float], calibrated: bool) -> str:
    """The true k* against ``estimate`` (k*, lower, upper)."""
    k, low, high = estimate
    if math.isnan(k):
        return f"{truth:.10g} (not fitted)"
    place = "inside" if low <= truth <= high else "OUTSIDE"
    what = "estimate" if calibrated else "not calibrated; the coupling's estimate"
    return f"{truth:.10g} ({what} {k / truth - 1:+.2e} relative; {place} the interval)"


def _fitted(axis) -> tuple[float, float, float]:
    return axis.k_star, axis.k_lower, axis.k_upper


def _k_text(k: float, low: float, high: float, pct: str) -> str:
    """``k  (95 % [low, high])`` with the digits that tell the ends from ``k`` (a
    noiseless virtual calibration's interval is 1e-9 wide: [1, 1] at 8 digits)."""
    from mesg.ident.greybox import interval_digits

    d = interval_digits(k, low, high, minimum=8)
    return f"{k:.{max(d, 10)}g}  ({pct} [{low:.{d}g}, {high:.{d}g}])"


def _one_k_lines(r, pct: str, truth) -> list[str]:
    k, low, high = r.one_k_star
    x, y = r.axes
    lines = [f"  k* = {_k_text(k, low, high, pct)}: the ratio of net spring 0 "
             "(proper compensation)"]
    if r.ratio is not None:  # both fitted per axis; they agree
        q, q_low, q_high = r.ratio
        lines.append(f"    of k*_x = {_k_text(x.k_star, x.k_lower, x.k_upper, pct)}"
                     f" and k*_y = {_k_text(y.k_star, y.k_lower, y.k_upper, pct)}, "
                     f"which agree (k*_y/k*_x = {q:.6g}, {pct} [{q_low:.6g}, {q_high:.6g}]): "
                     "one Kn, their least-variance combination")
    nominal = (x.kn_nominal, y.kn_nominal)
    written = (x.kn_calibrated, y.kn_calibrated)
    if nominal[0] == nominal[1]:
        spans, nominal_text = f"[{x.kn_lower:.6g}, {x.kn_upper:.6g}]", f"{nominal[0]:.6g}"
    else:
        spans = (f"x [{x.kn_lower:.6g}, {x.kn_upper:.6g}], "
                 f"y [{y.kn_lower:.6g}, {y.kn_upper:.6g}]")
        nominal_text = f"[{nominal[0]:.6g}, {nominal[1]:.6g}]"
    lines.append(f"  Kn_cal = k* Kn_nom = {_kn_text(written)} N m/rad ({pct} {spans}; "
                 f"nominal {nominal_text})")
    if truth is not None:
        if truth[0] == truth[1]:
            lines.append("  true k* of the --params plant: "
                         f"{_truth_text(truth[0], r.one_k_star, True)}")
        else:
            lines.append("  true k* of the --params plant: x "
                         f"{_truth_text(truth[0], r.one_k_star, True)}, y "
                         f"{_truth_text(truth[1], r.one_k_star, True)}"
                         + ("" if r.ratio is not None else
                            "; the axes differ: fit them per axis (--fit with Kn_x,Kn_y)"))
    return lines


def _per_axis_lines(r, pct: str, truth) -> list[str]:
    lines = []
    for a in r.axes:
        if a.calibrated:
            lines.append(f"  axis {a.axis}: k* = {_k_text(a.k_star, a.k_lower, a.k_upper, pct)}"
                         f"; Kn_cal = k* Kn_nom = {a.kn_calibrated:.8g} "
                         f"N m/rad ({pct} [{a.kn_lower:.6g}, {a.kn_upper:.6g}]; nominal "
                         f"{a.kn_nominal:.6g})")
            continue
        fitted = "" if math.isnan(a.k_star) else (
            f"; the fit's value {a.k_star:.6g} ({pct} [{a.k_lower:.6g}, {a.k_upper:.6g}]) "
            "is not written")
        lines.append(f"  axis {a.axis}: not calibrated: {a.status}{fitted}; Kn_{a.axis} "
                     f"stays the nominal's {a.kn_nominal:.6g} N m/rad")
    lines.append("  k*: the ratio of net spring 0 (proper compensation) of each axis")
    if r.ratio is not None and all(a.calibrated for a in r.axes):
        q, q_low, q_high = r.ratio
        lines[-1] += (f"; k*_y/k*_x = {q:.6g} ({pct} [{q_low:.6g}, {q_high:.6g}]): "
                      + ("the axes differ, Kn written per axis" if not q_low <= 1 <= q_high
                         else "Kn written per axis (the --nominal set is anisotropic)"))
    if truth is not None:
        x, y = r.axes
        lines.append("  true k* of the --params plant: x "
                     f"{_truth_text(truth[0], _fitted(x), x.calibrated)}, y "
                     f"{_truth_text(truth[1], _fitted(y), y.calibrated)}")
    return lines


def _increase_lines(r, pct: str) -> list[str]:
    def axis_text(a) -> tuple[str, str]:
        if not a.calibrated:
            return "not calibrated", ""
        measured = ", ".join(f"k = {k:g}: {p:+.2f} %" for k, p in
                             zip(r.ratios, a.measured_increase_pct, strict=True))
        gives = (f"k* gives {a.increase_pct:+.3f} % ({pct} [{a.increase_lower:+.3f}, "
                 f"{a.increase_upper:+.3f}])")
        return gives, measured + (
            f"; the calibrated set (Gc redesigned) {a.calibrated_increase_pct:+.3f} %"
            if math.isfinite(a.calibrated_increase_pct) else "")

    x, y = (axis_text(a) for a in r.axes)
    heading = (f"  stiffness increase over no compensation at {r.reference_hz:.4g} Hz "
               "(Fig. 11)")
    if x == y:  # one k* on an isotropic estimate: the axes' figures are one
        return [f"{heading}: {x[0]}", f"    the measured k: {x[1]}"]
    lines = [f"{heading}, per axis:"]
    for a, (gives, measured) in zip(r.axes, (x, y), strict=True):
        lines.append(f"    {a.axis}: {gives}" + (f"; the measured k: {measured}" if measured
                                                  else ""))
    return lines


def _chi2_text(identification) -> str:
    """The fit's statistics, each named: against the stated uncertainties and with the
    Student-t weights of the fit (which scale the intervals)."""
    fitted = f"{identification.reduced_chi2:.4g} with the Student-t weights of the fit"
    if identification.stated_reduced_chi2 is None:
        return f"; residual variance of ln H {identification.reduced_chi2:.4g}"
    return (f"; reduced chi-square {identification.stated_reduced_chi2:.4g} against the "
            f"stated uncertainties, {fitted}")


def report_text(result, sources, args, truth: tuple[float, float] | None = None) -> str:
    """The printed report: k* per axis (or the one k*) with its interval, the scores,
    the stiffness increase."""
    from mesg.ident.calibration import PATHS

    r = result
    pct = f"{100 * r.confidence:g} %"
    swept = [a for a in (0, 1) if r.axes[a].swept]
    paths = " and ".join(f"{PATHS[a][0]} -> {PATHS[a][1]}" for a in swept)
    ks = ", ".join(f"{k:g}" for k in r.ratios)
    lines = [f"stiffness calibration from {len(sources)} closed-loop sweep"
             f"{'s' if len(sources) > 1 else ''} ({paths} at k = {ks}); the DSP "
             f"designed from {r.identification.nominal.source}",
             f"  fitted {', '.join(r.names)}"
             + (f"; held at the nominal (not determined): {', '.join(r.held)}" if r.held
                else "")
             + _chi2_text(r.identification)]
    lines += _one_k_lines(r, pct, truth) if r.one_k_star is not None else \
        _per_axis_lines(r, pct, truth)
    low, high = r.band_hz
    label = "curve |pos_x/excite_x|" if swept == [0] else \
        "curve |pos_y/excite_y|" if swept == [1] else "curve |pos_i/excite_i|"
    lines.append(f"  {label:<40} {'k':>9} {'|dB| max':>10} {'ripple':>10} {'peak dB':>9}"
                 f"    (|dB| max, ripple: {low:g}-{high:g} Hz; peak: the whole sweep)")
    for axis in swept:
        a = r.axes[axis]
        if len(swept) > 1:
            lines.append(f"  axis {a.axis}: {PATHS[axis][0]} -> {PATHS[axis][1]}")
        for measured, modelled in zip(r.measured, r.modelled, strict=True):
            if measured.axis == a.axis:
                lines.append(_score_row(f"{measured.label} ({measured.band_points} in band)",
                                        measured))
                lines.append(_score_row("  fitted model", modelled))
        suffix = "" if r.one_k_star is not None else f"_{a.axis}"
        if a.predicted is not None:
            lines.append(_score_row(f"model at k*{suffix} ({a.predicted.band_points} in band)",
                                    a.predicted))
            lines.append(_score_row(f"flattest model ({a.flattest.band_points} in band)",
                                    a.flattest))
        if a.calibrated_score is not None:
            lines.append(_score_row("calibrated set at k = 1 (Gc redesigned)",
                                    a.calibrated_score))
    lines += _increase_lines(r, pct)
    return "\n".join(lines) + "\n"


def _header(result, sources, args) -> str:
    """The comment block of the calibrated parameter file."""
    r = result
    pct = f"{100 * r.confidence:g} %"
    lines = [f"Stiffness compensation calibrated by mesg calibrate stiffness from "
             f"{', '.join(sources)}",
             f"(k = {', '.join(f'{k:g}' for k in r.ratios)}; the DSP designed from "
             f"{r.identification.nominal.source}; fitted {', '.join(r.names)}"
             + (f"; held {', '.join(r.held)}" if r.held else "") + ")."]
    if r.one_k_star is not None:
        k, low, high = r.one_k_star
        x, y = r.axes
        lines += [f"k* = {k:.10g}, {pct} [{low:.10g}, {high:.10g}]: the ratio of net "
                  "spring 0.",
                  f"Kn = k* Kn_nom = {_kn_text((x.kn_calibrated, y.kn_calibrated))} N m/rad "
                  f"(nominal {_kn_text((x.kn_nominal, y.kn_nominal))}): with this set k = 1 "
                  "is proper compensation."]
    else:
        for a in r.axes:
            if a.calibrated:
                lines.append(f"axis {a.axis}: k* = {a.k_star:.10g}, {pct} [{a.k_lower:.10g}, "
                             f"{a.k_upper:.10g}]; Kn_{a.axis} = k* Kn_nom = "
                             f"{a.kn_calibrated:.10g} N m/rad (nominal {a.kn_nominal:.10g}).")
            else:
                lines.append(f"axis {a.axis}: not calibrated: {a.status}; Kn_{a.axis} is the "
                             f"nominal's {a.kn_nominal:.10g} N m/rad.")
        calibrated = [a.axis for a in r.axes if a.calibrated]
        lines.append(f"With this set k = 1 is proper compensation on "
                     f"{' and '.join(calibrated)}.")
    lines.append("Every other value is the nominal set's.")
    return "\n".join(lines)


def _write_outputs(args, result, experiments, sources, truth) -> None:
    written = []
    if args.out:
        from mesg.io.atomic import write_atomic
        from mesg.params.writing import params_toml

        write_atomic(args.out, params_toml(result.calibrated, _header(result, sources, args)))
        written.append(args.out)
    if args.json:
        from mesg.io.sweep import write_json

        write_json(args.json, {"what": args.what, "sources": list(sources),
                               "true_k_star": None if truth is None else (
                                   truth[0] if truth[0] == truth[1] else list(truth)),
                               **result.to_dict()})
        written.append(args.json)
    if args.plot:
        from mesg.ident.calibration import calibration_figure
        from mesg.io.atomic import write_atomic
        from mesg.io.run_plot import figure_format, render

        if result.one_k_star is not None:
            title = f"mesg calibrate stiffness: k* = {result.k_star:.6g}"
        else:
            title = "mesg calibrate stiffness: " + ", ".join(
                f"k*_{a.axis} = {a.k_star:.6g}" if a.calibrated else
                f"{a.axis} not calibrated" for a in result.axes)
        figure = calibration_figure(result, experiments, title)
        write_atomic(args.plot, render(figure, figure_format(args.plot)))
        written.append(args.plot)
    if written:
        sys.stdout.write(f"wrote {', '.join(written)}\n")
