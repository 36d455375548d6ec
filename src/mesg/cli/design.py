"""Design commands: ``robustness`` (worst case over a parameter box, and 2-D maps).

The handler imports the library when it runs (see :data:`mesg.cli.COMMANDS`).
"""

from __future__ import annotations

import argparse
import sys

from mesg.cli.common import UsageError, loop_record, refuse
from mesg.cli.options import (
    add_digital,
    add_inner,
    add_params,
    digital_options,
    load_sets,
    points_arg,
    refuse_unused,
)
from mesg.guard import EXIT_UNSTABLE

MAX_MAP_POINTS = 201  # 40,401 loops, about two minutes
DEFAULT_MAP_POINTS = 21

ROBUSTNESS_EPILOG = """\
The box gives each parameter a range of factors, for the true plant (true.NAME: factors
on the --params set) and, independently, for the estimates that build Kc, D and O
(estimate.NAME: factors on the --nominal set, which is the --params set without it);
NAME is one of spin_rpm, Kv, Kn, Je, C, Ks, Ka. Default box: spin +-2 %, Kv +-20 %,
Kn +-20 %, Je +-5 %, C x0.5..x2, on both. A box file is TOML:

  [true]
  Kv = [0.8, 1.2]
  [estimate]
  Je = [0.95, 1.05]

exit status: 0 every vertex and the worst point found are stable, 3 some are not.
"""


def add_robustness(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg robustness``."""
    add_params(p)
    add_inner(p, always=True)
    add_digital(p, domain="digital")
    box = p.add_mutually_exclusive_group()
    box.add_argument("--box", metavar="FILE",
                     help="TOML box file (see below; default: the default box)")
    box.add_argument("--range", action="append", metavar="TARGET.NAME=LOW:HIGH",
                     help="a box range, e.g. true.Kv=0.8:1.2 (repeat; replaces the default "
                          "box)")
    p.add_argument("--local-evaluations", type=int, default=300, metavar="N",
                   help="budget of the local search from the worst vertex (0 for vertices "
                        "only)")
    p.add_argument("--map", metavar="A,B", help="also map the smallest pole damping over two "
                   "box dimensions (e.g. true.spin_rpm,true.Kv; a bare NAME means true.NAME), "
                   "the others nominal; needs --out (default: no map)")
    p.add_argument("--map-points", type=points_arg, default=None, metavar="N",
                   help=f"grid points per map axis, with --map (default: {DEFAULT_MAP_POINTS})")
    p.add_argument("--out", metavar="PNG",
                   help="where the map figure goes, with --map (default: none)")
    p.add_argument("--format", choices=["text", "json"], default="text", help="output format")


def _box(args):
    from mesg.errors import ConfigurationError
    from mesg.robustness import DEFAULT_BOX, ParameterBox, load_box, parse_range

    try:
        if args.box:
            return load_box(args.box)
        if args.range:
            return ParameterBox(tuple(parse_range(text) for text in args.range))
    except ConfigurationError as exc:
        option = "--box" if args.box else "--range"
        raise UsageError(f"mesg robustness: {option}: {exc}") from None
    return DEFAULT_BOX


def robustness(args) -> int:
    """``mesg robustness``: the design's worst case over a parameter box, and maps."""
    refuse_unused(args)
    if args.map and not args.out:
        raise UsageError("mesg robustness: --map needs --out FILE.png")
    if args.out and not args.map:
        raise UsageError("mesg robustness: --out is the map figure; give --map A,B")
    if args.out and not args.out.lower().endswith(".png"):
        raise UsageError(f"mesg robustness: --out {args.out!r}: expected a .png file")
    if args.local_evaluations < 0:
        raise UsageError(f"mesg robustness: --local-evaluations {args.local_evaluations}: "
                         "expected >= 0")
    if args.map_points is not None and not args.map:
        raise refuse("robustness", "--map-points", "sets the grid of the map; give --map A,B")
    map_points = DEFAULT_MAP_POINTS if args.map_points is None else args.map_points
    digital = digital_options(args)

    from mesg.errors import ConfigurationError
    from mesg.io import strict_json
    from mesg.loop import Loop, LoopOptions
    from mesg.margins import break_point_margins
    from mesg.robustness import box_loop, box_search, map_indices, stability_map
    from mesg.summary import break_point_summary, format_break_points

    box = _box(args)
    names = None
    if args.map:
        names = tuple(n if "." in n else f"true.{n}" for n in args.map.split(","))
        if not 2 <= map_points <= MAX_MAP_POINTS:
            raise UsageError(f"mesg robustness: --map-points {map_points}: expected 2 to "
                             f"{MAX_MAP_POINTS} points per axis (each point is one loop "
                             "evaluation, a few ms)")
        try:  # checked here, before the box search, as stability_map will check it
            map_indices(box, names)
        except ConfigurationError as exc:
            raise UsageError(f"mesg robustness: --map {args.map!r}: {exc}") from None
    plant, nominal = load_sets(args)
    options = LoopOptions("inner", "rigid-body", inner=args.inner)
    design = Loop.build(nominal, options).design
    result = box_search(nominal, design, options, box, args.domain, digital,
                        args.local_evaluations, plant=plant)
    import numpy as np

    worst_log = np.log([result.worst_point[n] for n in box.names])
    worst_loop = box_loop(box, worst_log, nominal, design, options, plant)
    margins = None
    if result.worst_damping > 0:
        margins = break_point_margins(worst_loop, "dac", args.domain, digital)
    summary = {
        "loop": loop_record(Loop.build(plant, options, nominal=nominal, design=design),
                            digital),
        "box": box.describe(), "domain": args.domain, "inner_decoupler": args.inner,
        "vertices": result.vertices, "unstable_vertices": result.unstable_vertices,
        "stable": result.stable, "nominal_damping": result.nominal_damping,
        "worst_vertex": result.worst_vertex, "worst_vertex_damping": result.worst_vertex_damping,
        "worst_point": result.worst_point, "worst_damping": result.worst_damping,
        "dac_margins_at_worst_point": None if margins is None else break_point_summary(margins),
    }
    if names is not None:
        from mesg.robustness_figure import write_map_png

        grid = stability_map(nominal, design, options, box, names, map_points,
                             args.domain, digital, plant)
        write_map_png(grid, args.out, f"{nominal.source}, inner decoupler {args.inner}",
                      plant=plant, nominal=nominal)
        summary["map"] = {"dimensions": list(names), "file": args.out,
                          "unstable_fraction": float(np.mean(grid.damping <= 0))}
    if args.format == "json":
        sys.stdout.write(strict_json.dumps(summary))
    else:
        sys.stdout.write(_format(summary, format_break_points))
    return 0 if result.stable else EXIT_UNSTABLE


def _format(summary: dict, format_break_points) -> str:
    def point(values: dict) -> str:
        moved = [f"{k} x{v:.4g}" for k, v in values.items() if abs(v - 1) > 1e-12]
        return ", ".join(moved) or "nominal"

    def damping(value: float) -> str:
        return f"{value:.4g}" + (" (UNSTABLE LOOP)" if value <= 0 else "")

    lines = [f"loop: {summary['loop']['label']} (the box's true.NAME factors act on the "
             "true plant, estimate.NAME on the nominal set)",
             f"box ({summary['domain']}, inner decoupler {summary['inner_decoupler']}): "
             f"{summary['box']}",
             f"vertices: {summary['vertices']}, unstable: {summary['unstable_vertices']}",
             f"smallest pole damping ratio (<= 0: unstable): nominal "
             f"{damping(summary['nominal_damping'])}, worst vertex "
             f"{damping(summary['worst_vertex_damping'])}, worst point "
             f"{damping(summary['worst_damping'])}",
             f"worst point: {point(summary['worst_point'])}"]
    margins = summary["dac_margins_at_worst_point"]
    if margins is None:
        lines.append("no margins at the worst point: it is unstable")
    else:
        lines += format_break_points([margins], "margins at the torquer command at the worst "
                                     "point (of stability; for reference, not a spec check):")
    if "map" in summary:
        m = summary["map"]
        lines.append(f"map {','.join(m['dimensions'])}: {100 * m['unstable_fraction']:.0f} % "
                     f"unstable; figure {m['file']}")
    lines.append(f"robustly stable over the box: {'yes' if summary['stable'] else 'no'}")
    return "\n".join(lines) + "\n"

