"""The options the ``mesg`` subcommands share, declared once, and the one place each
library option object is built from parsed arguments.

Option groups: :func:`add_params`, :func:`add_inner`, :func:`add_loop`,
:func:`add_digital` (``--domain``, ``--method``, ``--prewarp-hz``), :func:`add_dsp_noise`
(``--noise``, ``--adc-bits``, ``--adc-range-v``, ``--seed``), :func:`add_allow_unstable`,
:func:`add_max_memory` (``--max-memory``; :func:`within_memory` refuses a job whose
estimate exceeds it, :mod:`mesg.resources`).

Builders: :func:`loop_options` (-> :class:`mesg.loop.LoopOptions`), :func:`build_loop`,
:func:`digital_options` (-> :class:`mesg.digital.DigitalOptions`), :func:`noise_rng`.
An option whose value depends on the configuration is declared with ``default=None``
(its help states the real default), so that a builder can tell it was given and refuse
it, with one line and exit status 2, where it would have no effect.
"""

from __future__ import annotations

import argparse
import math
from typing import TYPE_CHECKING

from mesg.cli.common import (
    CONFIGURATIONS,
    FORMULATIONS,
    INNER_DECOUPLERS,
    METHODS,
    OUTER_DECOUPLERS,
    PREWARPED_METHODS,
    UsageError,
    refuse,
)
from mesg.guard import EXIT_UNSTABLE

if TYPE_CHECKING:
    import numpy as np

    from mesg.digital import DigitalOptions
    from mesg.loop import Loop, LoopOptions

MAX_POINTS = 10_000_000

DEFAULT_LOOP = "full"
DEFAULT_INNER = "damped"
DEFAULT_OUTER = "paper"
DEFAULT_METHOD = "tustin"
DEFAULT_ADC_RANGE_V = 10.0
DEFAULT_SEED = 0


# --------------------------------------------------------------------------------------
# Argument types (argparse ``type=``): each names its option in its error
# --------------------------------------------------------------------------------------

def positive_float_arg(option: str):
    """A finite number > 0."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a number") from None
        if not math.isfinite(value) or value <= 0:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a finite number > 0")
        return value
    return parse


def _whole_number_arg(option: str, low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a whole number "
                                             f">= {low}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a whole number "
                                             f">= {low}")
        return value
    return parse


def bounded_int_arg(option: str, low: int, high: int):
    """An argparse type for ``option``: a whole number from ``low`` to ``high``."""
    def parse(text: str) -> int:
        value = _whole_number_arg(option, low)(text)
        if value > high:
            raise argparse.ArgumentTypeError(f"{option} {text!r}: expected a whole number "
                                             f"from {low} to {high}")
        return value
    return parse


def positive_int_arg(option: str):
    """An argparse type for ``option``: a whole number >= 1."""
    return _whole_number_arg(option, 1)


def nonnegative_int_arg(option: str):
    """An argparse type for ``option``: a whole number >= 0 (a seed)."""
    return _whole_number_arg(option, 0)


def damping_arg(text: str) -> float:
    """``--outer-damping``: a damping ratio 0 <= zeta < 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--outer-damping {text!r}: expected a damping "
                                         "ratio 0 <= ZETA < 1") from None
    if not 0.0 <= value < 1.0:  # also NaN
        raise argparse.ArgumentTypeError(f"--outer-damping {text!r}: expected a damping "
                                         "ratio 0 <= ZETA < 1")
    return value


def ratio_arg(text: str) -> float:
    """``--stiffness-comp``: a finite ratio >= 0."""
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
    """A number of points, 1 to :data:`MAX_POINTS`."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected an integer") from None
    if not 1 <= value <= MAX_POINTS:
        raise argparse.ArgumentTypeError(f"--points {text!r}: expected 1 to {MAX_POINTS}")
    return value


def size_arg(text: str) -> int:
    """``--max-memory``: a size such as 4G or 512M (:func:`mesg.resources.parse_size`)."""
    from mesg.errors import ConfigurationError
    from mesg.resources import parse_size

    try:
        return parse_size(text)
    except ConfigurationError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def freq_list_arg(text: str) -> tuple[float, ...]:
    """Comma-separated finite frequencies > 0 Hz."""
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
    return tuple(values)


def signed_list_arg(text: str) -> tuple[float, ...]:
    """Comma-separated finite numbers."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected numbers separated by commas") \
            from None
    if not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: expected finite numbers")
    return values


# --------------------------------------------------------------------------------------
# Option groups
# --------------------------------------------------------------------------------------

def add_params(parser: argparse.ArgumentParser) -> None:
    """``--params``, ``--nominal``."""
    parser.add_argument("--params", metavar="FILE",
                        help="TOML parameter file applied over the embedded seed Table 1 "
                             "(default: Table 1 alone)")
    parser.add_argument("--nominal", metavar="FILE",
                        help="TOML file applied over the --params set: what the designer "
                             "believes (designs Gc, builds Kc, D, O; default: the --params "
                             "set itself)")


def add_inner(parser: argparse.ArgumentParser, always: bool = False) -> None:
    """``--inner``; ``always``: for a command that always has the inner decoupler (its
    default is then given to argparse; otherwise None, so that a loop without D can
    refuse it)."""
    parser.add_argument("--inner", choices=INNER_DECOUPLERS,
                        default=DEFAULT_INNER if always else None,
                        help="inner decoupler D(s) of the inner and full loops: 'damped' "
                             "(the seed's D with band-limited added damping of the hidden "
                             "nutation mode, the robust design) or 'seed' (Eq. 7) "
                             f"(default: {DEFAULT_INNER})")


def add_loop(parser: argparse.ArgumentParser) -> None:
    """The loop: ``--loop``, ``--model``, ``--stiffness-comp``, ``--outer``,
    ``--outer-damping``, ``--inner`` and the parameter files."""
    parser.add_argument("--loop", choices=CONFIGURATIONS, default=None,
                        help="loop configuration: plain (Gc only), stiffness (+ stiffness "
                             "compensation Kc), inner (+ D), full (+ O) "
                             f"(default: {DEFAULT_LOOP})")
    parser.add_argument("--model", choices=FORMULATIONS, default="rigid-body",
                        help="rotor formulation of the true plant")
    parser.add_argument("--stiffness-comp", type=ratio_arg, metavar="K",
                        help="stiffness-compensation ratio: 0 none, 1 proper (default: 0 for "
                             "plain, 1 otherwise)")
    parser.add_argument("--outer", choices=OUTER_DECOUPLERS, default=None,
                        help="outer decoupler O(s), --loop full only (no other loop has "
                             "one): 'paper', the seed's Eq. 9 (exact for the paper model; on "
                             "the rigid body it removes almost nothing), or 'rigid-body', "
                             "exact for the rigid body, with undamped poles at the nutation "
                             "frequency (a marginal loop; see --outer-damping) "
                             f"(default: {DEFAULT_OUTER})")
    parser.add_argument("--outer-damping", type=damping_arg, default=None, metavar="ZETA",
                        help="damping ratio of the rigid-body outer decoupler's nutation "
                             "poles, 0 <= ZETA < 1, with --outer rigid-body only (default: "
                             "0: exact, but the loop is marginal). Its price: the rate "
                             "coupling (rigid-body model) becomes a flat floor of 20 "
                             "log10(ZETA/sqrt(1 - ZETA^2)) dB, about 20 log10 ZETA, from DC "
                             "to about 10 Hz, whatever the inner decoupler: -40 dB at 0.01, "
                             "-26 dB at 0.05, -20 dB at 0.1 (on Table 1 the seed's O gives "
                             "-52 dB at 1 Hz; only ZETA below 0.0024 beats it there)")
    add_inner(parser)
    add_params(parser)


def add_digital(parser: argparse.ArgumentParser, domain: str | None = "continuous") -> None:
    """``--domain`` (with its default ``domain``; None: the command runs the DSP only, no
    ``--domain``), ``--method`` and ``--prewarp-hz``."""
    if domain is not None:
        parser.add_argument("--domain", choices=["continuous", "digital"], default=domain,
                            help="the ideal continuous loop or its 20 kHz DSP implementation")
        parser.set_defaults(domain_default=domain)  # for the wording of refusals
    only = "; digital only" if domain is not None else ""
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="discretisation of Gc, D, O in the DSP (default: tustin, "
                             f"prewarped at the crossover){only}")
    parser.add_argument("--prewarp-hz", type=positive_float_arg("--prewarp-hz"),
                        default=None, metavar="HZ",
                        help="Tustin prewarping / matched gain frequency, below Nyquist "
                             f"(default: the design's crossover); tustin and matched{only}")


def add_dsp_noise(parser: argparse.ArgumentParser) -> None:
    """The ADC and the pick-off noise of a time run: ``--noise``, ``--adc-bits``,
    ``--adc-range-v``, ``--seed``."""
    parser.add_argument("--noise", type=float, default=None, metavar="V_PER_RTHZ",
                        help="white pick-off noise density at the ADC, V/sqrt(Hz) "
                             "(default: 0, no noise)")
    parser.add_argument("--adc-bits", type=int, default=None, metavar="BITS",
                        help="ADC resolution, 2 to 32 bits (default: ideal, no quantisation)")
    parser.add_argument("--adc-range-v", type=float, default=None, metavar="V",
                        help=f"ADC full scale +-V, with --adc-bits (default: "
                             f"{DEFAULT_ADC_RANGE_V:g})")
    parser.add_argument("--seed", type=int, default=None,
                        help=f"noise generator seed, with --noise (default: {DEFAULT_SEED})")


def add_allow_unstable(parser: argparse.ArgumentParser) -> None:
    """``--allow-unstable``, on every command that refuses the results of an unstable loop."""
    parser.add_argument("--allow-unstable", action="store_true",
                        help="give the results even when the loop is unstable in the domain "
                             "evaluated, every output flagged (UNSTABLE LOOP), instead of "
                             f"exiting with status {EXIT_UNSTABLE}")


def add_max_memory(parser: argparse.ArgumentParser) -> None:
    """``--max-memory``, on every command that estimates its job before running it."""
    parser.add_argument("--max-memory", type=size_arg, default=None, metavar="SIZE",
                        help="refuse (exit 1, or 2 when the arguments alone make the job "
                             "that large) a job whose estimated peak memory exceeds SIZE, "
                             "e.g. 8G, 512M (default: 4G, or half the physical memory if "
                             "less)")


# --------------------------------------------------------------------------------------
# Builders
# --------------------------------------------------------------------------------------

def within_memory(args, estimate):
    """``estimate`` (a :class:`mesg.resources.MemoryEstimate`) when it is within
    ``--max-memory``; otherwise the refusal: a :class:`~mesg.errors.ResourceError`
    (exit 1) when a parameter file is involved, a usage error (exit 2) when the
    arguments alone make the job that large."""
    from mesg.errors import ResourceError
    from mesg.resources import require_within

    try:
        return require_within(estimate, getattr(args, "max_memory", None))
    except ResourceError as exc:
        message = f"mesg {args.command}: {exc}"
        if getattr(args, "params", None) or getattr(args, "nominal", None):
            raise ResourceError(message, estimate=exc.estimate, limit=exc.limit) from None
        raise UsageError(message) from None



def load_sets(args) -> tuple:
    """The true plant (``--params``) and the designer's set (``--nominal`` over it)."""
    from mesg.params import load_params

    plant = load_params(args.params)
    nominal = load_params(args.nominal, base=plant) if args.nominal else plant
    return plant, nominal


def _loop_refusals(args, configuration: str | None) -> str:
    """Refuse the loop options the loop does not have; the configuration measured."""
    config = configuration or args.loop or DEFAULT_LOOP
    if args.inner is not None and config not in ("inner", "full"):
        raise refuse(args.command, f"--inner {args.inner}", f"the {config} loop has no "
                     "inner decoupler (only the inner and full loops have D)")
    if config != "full":
        for option, value in (("--outer", args.outer), ("--outer-damping",
                                                          args.outer_damping)):
            if value is not None:
                raise refuse(args.command, f"{option} {value:g}" if option ==
                             "--outer-damping" else f"{option} {value}",
                             f"the {config} loop has no outer decoupler (only the full "
                             "loop has O)")
    if args.outer_damping is not None and args.outer != "rigid-body":
        given = "--outer paper" if args.outer else "--outer paper (the default)"
        raise refuse(args.command, f"--outer-damping {args.outer_damping:g}",
                     f"{given} has no damping to set: --outer-damping damps the rigid-body "
                     "outer decoupler only; add --outer rigid-body")
    return config


def refuse_unused(args, configuration: str | None = None) -> None:
    """Refuse, before anything is imported or computed, every loop and DSP option of the
    command that would have no effect (see :func:`loop_options`,
    :func:`digital_options`); ``configuration`` as in :func:`loop_options`."""
    if hasattr(args, "outer"):
        _loop_refusals(args, configuration)
    if hasattr(args, "method"):
        _digital_settings(args)


def loop_options(args, configuration: str | None = None) -> LoopOptions:
    """The :class:`~mesg.loop.LoopOptions` of the parsed loop options.

    ``configuration``: the one the command measures whatever ``--loop`` says (a sweep
    preset); ``--inner``, ``--outer`` and ``--outer-damping`` are refused where the loop
    has no such block.
    """
    config = _loop_refusals(args, configuration)
    from mesg.loop import LoopOptions

    try:
        return LoopOptions(config, args.model, args.stiffness_comp,
                           args.outer or DEFAULT_OUTER,
                           0.0 if args.outer_damping is None else args.outer_damping,
                           args.inner or DEFAULT_INNER)
    except _configuration_error() as exc:
        raise UsageError(f"mesg {args.command}: {exc}") from None


def build_loop(args, configuration: str | None = None) -> Loop:
    """The :class:`~mesg.loop.Loop` of the parsed loop options and parameter files."""
    options = loop_options(args, configuration)
    from mesg.loop import Loop

    plant, nominal = load_sets(args)
    return Loop.build(plant, options, nominal=nominal)


def digital_options(args) -> DigitalOptions | None:
    """The :class:`~mesg.digital.DigitalOptions` of the parsed DSP options; None for the
    continuous domain (where ``--method`` and ``--prewarp-hz`` are refused).

    Refused where they have no effect: ``--prewarp-hz`` with ``--method zoh``,
    ``--adc-range-v`` without ``--adc-bits``, ``--seed`` without ``--noise``.
    """
    settings = _digital_settings(args)
    if settings is None:
        return None
    from mesg.digital import DigitalOptions

    try:
        return DigitalOptions(**settings)
    except _configuration_error() as exc:
        raise UsageError(f"mesg {args.command}: {exc}") from None


def _digital_settings(args) -> dict | None:
    """Refuse the DSP options without effect; the DigitalOptions fields (None for the
    continuous domain)."""
    command = args.command
    domain = getattr(args, "domain", "digital")
    prewarp = getattr(args, "prewarp_hz", None)
    if domain == "continuous":
        fix = "drop --domain continuous" if getattr(args, "domain_default", None) \
            == "digital" else "add --domain digital"
        if args.method is not None:
            raise UsageError(f"mesg {command}: --method {args.method} applies to the digital "
                             f"loop; {fix}")
        if prewarp is not None:
            raise refuse(command, "--prewarp-hz", f"applies to the digital loop; {fix}")
        return None
    method = args.method or DEFAULT_METHOD
    if prewarp is not None and method not in PREWARPED_METHODS:
        raise refuse(command, "--prewarp-hz", f"--method {method} has no prewarp frequency "
                     "(tustin and matched do)")
    noise, adc_bits, adc_range_v = 0.0, None, DEFAULT_ADC_RANGE_V
    if hasattr(args, "noise"):
        noise = 0.0 if args.noise is None else args.noise
        if not (math.isfinite(noise) and noise >= 0):
            raise UsageError(f"mesg {command}: --noise {noise!r}: expected a finite density "
                             ">= 0")
        adc_bits = args.adc_bits
        if args.adc_range_v is not None:
            if adc_bits is None:
                raise refuse(command, "--adc-range-v", "the ADC's full scale matters only "
                             "when it quantises; add --adc-bits")
            adc_range_v = args.adc_range_v
        if args.seed is not None and noise == 0:
            raise refuse(command, "--seed", "seeds the pick-off noise, and there is none; "
                         "add --noise")
    return {"method": method, "prewarp_hz": prewarp, "adc_bits": adc_bits,
            "adc_range_v": adc_range_v, "noise_v_per_rthz": noise}


def noise_rng(args) -> np.random.Generator:
    """The pick-off noise generator (``--seed``)."""
    import numpy as np

    return np.random.default_rng(DEFAULT_SEED if args.seed is None else args.seed)


def _configuration_error() -> type[Exception]:
    from mesg.errors import ConfigurationError

    return ConfigurationError
