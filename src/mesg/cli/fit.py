"""``mesg fit``: a stable rational model of one measured path (vector fitting).

For paths that have no physical model, and as starting values for grey-box
identification: the library's :func:`mesg.ident.rational.vector_fit` (``--order N``) or
:func:`mesg.ident.rational.auto_fit` (``--auto``). The handler imports the library when it
runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mesg.cli.common import UsageError, refuse
from mesg.cli.options import bounded_int_arg, positive_float_arg

#: Largest order the command line accepts (a measured FRF that needs more poles than this
#: is better split into bands).
MAX_ORDER = 200
#: Default ``--max-order`` of ``--auto``.
DEFAULT_MAX_ORDER = 20

FIT_EPILOG = """\
order:
  --order N   exactly N poles (real poles and complex pairs; the fit decides which)
  --auto      the smallest order whose weighted rms residual is within 2x of the best
              of the orders tried (1, 2, ...); the search stops at the numerical floor
              (1e-10 relative), after 4 orders without a 2x improvement, or at
              --max-order (and at points - 2)
the model is H(s) = sum r_k/(s - p_k) + d, stable (poles flipped into the left half
plane); --weight relative fits the relative complex error (1/|H|), uniform the absolute.
"""


def add_fit(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg fit``."""
    p.add_argument("file", help="the measured FRF (SDF, DSA ASCII, CSV, mesg's CSV or JSON)")
    p.add_argument("--path", metavar="INPUT:OUTPUT", default=None,
                   help="the path to fit, for a file with several (mesg's sweep CSV), e.g. "
                        "excite_x:pos_y (default: the file's only path)")
    order = p.add_mutually_exclusive_group(required=True)
    order.add_argument("--order", type=bounded_int_arg("--order", 1, MAX_ORDER),
                       metavar="N", help=f"number of poles, 1 to {MAX_ORDER} (no default: "
                                         "give --order or --auto)")
    order.add_argument("--auto", action="store_true",
                       help="choose the order from the data (see below)")
    p.add_argument("--max-order", type=bounded_int_arg("--max-order", 1, MAX_ORDER),
                   metavar="N", default=None,
                   help=f"with --auto: the largest order tried (default {DEFAULT_MAX_ORDER})")
    p.add_argument("--f-min", type=positive_float_arg("--f-min"), default=None, metavar="HZ",
                   help="fit from here (default: the first measured point)")
    p.add_argument("--f-max", type=positive_float_arg("--f-max"), default=None, metavar="HZ",
                   help="fit up to here (default: the last measured point)")
    p.add_argument("--weight", choices=("relative", "uniform", "uncertainty"),
                   default="relative",
                   help="relative: the complex error relative to |H| (even over decades); "
                        "uniform: the absolute error; uncertainty: over each point's "
                        "standard error from a sweep CSV's 95 %% uncertainty column, and "
                        "--auto stops at the noise level (default: relative)")
    p.add_argument("--out", metavar="JSON", default=None,
                   help="write the model (poles, residues, d, residuals, source, band) as "
                        "JSON (default: not written)")
    p.add_argument("--plot", metavar="PNG", default=None,
                   help="draw data and fit: magnitude, phase and the residual in dB and "
                        "degrees, to a .png or .svg (default: no plot)")


def _parse_path(text: str) -> tuple[str, str]:
    inp, colon, out = text.partition(":")
    if not colon or not inp or not out or ":" in out:
        raise UsageError(f"mesg fit: --path {text!r}: expected INPUT:OUTPUT, e.g. "
                         "excite_x:pos_y")
    return inp, out


def _select(args, measured):
    """(input, output, complex values) of the path to fit."""
    paths = [(i, o) for o in measured.outputs for i in measured.inputs]
    listed = ", ".join(f"{i}:{o}" for i, o in paths)
    if args.path is None:
        if len(paths) != 1:
            raise UsageError(f"mesg fit: {args.file} holds {len(paths)} paths ({listed}): "
                             "choose one with --path INPUT:OUTPUT")
        inp, out = paths[0]
    else:
        inp, out = _parse_path(args.path)
        if (inp, out) not in paths:
            raise UsageError(f"mesg fit: --path {args.path!r}: {args.file} holds {listed}")
    return inp, out, measured.path(inp, out)


def _pole_lines(fit) -> list[str]:
    lines = []
    for p, hz, zeta in zip(fit.poles, fit.pole_frequency_hz, fit.damping_ratio, strict=True):
        if p.imag < 0:
            continue
        if p.imag == 0:
            lines.append(f"    {hz:.6g} Hz real ({p.real:.6g} rad/s)")
        else:
            lines.append(f"    {hz:.6g} Hz, damping ratio {zeta:.4g} ({p.real:.6g} "
                         f"+/- j{p.imag:.6g} rad/s)")
    return lines


def between_points_text(resonance: tuple[float, float, float, float]) -> str:
    """The warning on one resonance the measured points miss
    (:attr:`mesg.ident.rational.RationalFit.between_points`: frequency, damping ratio,
    half-power width and the gap of the measured points around it)."""
    frequency_hz, damping, width_hz, gap_hz = resonance
    return (f"the pair at {frequency_hz:.4g} Hz, damping {damping:.2g}, is {width_hz:.2g} Hz "
            f"wide and falls between measured points {gap_hz:.3g} Hz apart: its height and "
            "damping are the model's, not the data's")


def not_converged_text(model) -> str:
    """The warning on a model whose pole relocation did not converge."""
    return (f"order {model.order}: the pole relocation did not converge in "
            f"{model.iterations} iterations (the poles still move): the model is the last "
            "iterate, not a fit of that order; try another --order or --auto")


def _figure_title(name: str, inp: str, out: str, model) -> str:
    """The figure's title: what was fitted, and the warnings (not converged, the
    resonances between measured points, marked by frequency)."""
    title = f"{name} {inp}→{out}: rational fit, order {model.order} (model = fit)"
    marks = []
    if not model.converged:
        marks.append("NOT converged")
    if model.between_points:
        marks.append("peak between measured points (the model's, not the data's) at "
                     + ", ".join(f"{r[0]:.4g} Hz" for r in model.between_points))
    return title + ("\n" + "; ".join(marks) if marks else "")


def fit(args) -> None:
    """``mesg fit``: a stable rational model of one measured path, printed and written."""
    if args.max_order is not None and not args.auto:
        raise refuse("fit", "--max-order", "it bounds the --auto search; with --order the "
                     "order is given")
    if args.path is not None:
        _parse_path(args.path)
    if args.f_min is not None and args.f_max is not None and args.f_min >= args.f_max:
        raise UsageError(f"mesg fit: --f-min {args.f_min:g} Hz is not below --f-max "
                         f"{args.f_max:g} Hz")
    if args.out is not None and Path(args.out).suffix.lower() != ".json":
        raise UsageError(f"mesg fit: --out {args.out!r}: expected a .json file")
    if args.plot is not None and Path(args.plot).suffix.lower() not in (".png", ".svg"):
        raise UsageError(f"mesg fit: --plot {args.plot!r}: expected a .png or .svg file")

    import numpy as np

    from mesg.ident.rational import auto_fit, relative_weights, vector_fit
    from mesg.io.analyzer import read_measured

    measured = read_measured(args.file)
    inp, out, values = _select(args, measured)
    f = measured.frequency_hz
    keep = np.ones(f.size, dtype=bool)
    if args.f_min is not None:
        keep &= f >= args.f_min
    if args.f_max is not None:
        keep &= f <= args.f_max
    if not keep.any():
        raise UsageError(f"mesg fit: no measured point of {args.file} inside the frequency "
                         f"window ({f[0]:g} to {f[-1]:g} Hz measured)")
    f, h = f[keep], values[keep]
    sigma = _standard_errors(args, measured, inp, out, keep) \
        if args.weight == "uncertainty" else None
    weights = relative_weights(h) if args.weight == "relative" else \
        (None if sigma is None else 1.0 / sigma)
    if args.auto:
        model = auto_fit(f, h, weights=None if sigma is not None else weights, sigma=sigma,
                         max_order=args.max_order or DEFAULT_MAX_ORDER)
    else:
        model = vector_fit(f, h, args.order, weights=weights)
        from dataclasses import replace

        model = replace(model, order_rule=f"given (--order {args.order})")
    from mesg.io.file_loop import named_loop

    _report(args, inp, out, f, h, model, named_loop(measured.metadata, args.file))


def _standard_errors(args, measured, inp: str, out: str, keep):
    """Each kept point's standard error from a sweep CSV's 95 % uncertainty column (as
    :mod:`mesg.ident.experiments` converts it: 8 blocks, Student's t), refused for a file
    without one."""
    from scipy.special import stdtrit

    from mesg.ident.experiments import SWEEP_BLOCKS, SWEEP_CONFIDENCE

    columns = None
    if measured.metadata.get("format") == "CSV":
        from mesg.io.sweep import read_sweep_columns

        columns = read_sweep_columns(args.file)
    half = None if columns is None else columns.uncertainty.get((inp, out))
    if half is None:
        raise UsageError(f"mesg fit: --weight uncertainty: {args.file} has no uncertainty "
                         f"column for {inp}->{out} (mesg sweep's frf.csv has unc(...) "
                         "columns); use --weight relative or uniform")
    sigma = half[keep] / stdtrit(SWEEP_BLOCKS - 1, 0.5 + SWEEP_CONFIDENCE / 2)
    if not (sigma > 0).all():
        raise UsageError(f"mesg fit: --weight uncertainty: {args.file} states an uncertainty "
                         "of 0 at some point; use --weight relative or uniform")
    return sigma


def _measured_on(named: dict) -> str:
    """The loop a file's header names, in a few words: ``the inner loop (rigid-body,
    digital tustin)``."""
    words = [named.get("model", "")]
    if named.get("domain"):
        words.append(" ".join(w for w in (named["domain"], named.get("method", "")) if w))
    what = f"the {named['configuration']} loop ({', '.join(w for w in words if w)})"
    return f"{what}, test {named['test']}" if "test" in named else what


def _report(args, inp: str, out: str, f, h, model, named: dict | None = None) -> None:
    """Print the fit (and the loop the file says it measured, ``named``), write its JSON
    and plot."""
    import numpy as np

    from mesg.finite import require_finite_document

    name = Path(args.file).name
    converged = (f"pole relocation converged in {model.iterations} iterations"
                 if model.converged else
                 f"pole relocation NOT converged after {model.iterations} iterations "
                 "(the poles still move: the model is the last iterate)")
    stable = (f"stable: all {model.order} poles in the left half plane" if model.stable
              else "NOT stable")
    warnings = [between_points_text(r) for r in model.between_points]
    if not model.converged:
        warnings.insert(0, not_converged_text(model))
        sys.stderr.write(f"mesg: warning: fit {name} {inp}->{out}: "
                         f"{not_converged_text(model)}\n")
    lines = [f"fit {name} {inp}->{out}: {model.points} points {model.f_min_hz:g}-"
             f"{model.f_max_hz:g} Hz, {args.weight} weighting"
             + (f"; measured on {_measured_on(named)} (the file's header)" if named else ""),
             f"  order {model.order}: {model.order_rule}",
             f"  residual: magnitude rms {model.rms_db:.3g} dB, max {model.max_db:.3g} dB; "
             f"phase rms {model.rms_deg:.3g} deg, max {model.max_deg:.3g} deg; relative "
             f"complex error rms {model.rms_relative:.3g}, max {model.max_relative:.3g} "
             f"(largest at {model.worst_hz:.6g} Hz)",
             f"  {stable}; {converged}",
             "  poles:", *_pole_lines(model),
             f"  d = {model.d:.6g}",
             *(f"  warning: {w}" for w in warnings)]
    if model.candidates:
        lines.append("  orders tried (weighted rms residual): " + ", ".join(
            f"{n}: {r:.3g}" for n, r in model.candidates))
    written = []
    if args.out is not None:
        from mesg.io import strict_json
        from mesg.io.atomic import write_atomic

        document = {"source": str(args.file), "path": {"input": inp, "output": out},
                    "weighting": args.weight, **model.to_dict()}
        if named:
            document["measured_loop"] = named
        write_atomic(args.out, strict_json.dumps(require_finite_document(
            f"mesg fit: {args.out}", document)))
        written.append(args.out)
    if args.plot is not None:
        from mesg.io.atomic import write_atomic
        from mesg.io.bode_figure import ComparedPath, comparison_figure
        from mesg.io.run_plot import figure_format, render

        dense = np.geomspace(f[0], f[-1], 600) if f[-1] > f[0] else f
        figure = comparison_figure(
            [ComparedPath(f"{inp}→{out}", f, h, model.evaluate(f), dense,
                          model.evaluate(dense))],
            _figure_title(name, inp, out, model))
        write_atomic(args.plot, render(figure, figure_format(args.plot)))
        written.append(args.plot)
    if written:
        lines.append(f"  wrote {', '.join(written)}")
    sys.stdout.write("\n".join(lines) + "\n")
