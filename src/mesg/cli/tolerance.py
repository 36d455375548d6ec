"""``mesg tolerance``: a Monte Carlo of one fixed design over a population of rotors."""

from __future__ import annotations

import argparse

from mesg.cli.common import UsageError
from mesg.cli.options import positive_int_arg

TOLERANCE_EPILOG = """\
the spec (TOML): [design] (params = nominal set, loop, model, inner, outer, method),
[sampling] seed, [parameters.NAME] distributions (Je, C, spin, H, lambda, Kv, Ka, Ks, Kn,
pickoff_skew, misalignment), [correlations], [[requirements]] (rate_coupling,
position_coupling, position_attenuation, scale_factor, range at frequency_hz;
gain_margin, phase_margin at the DAC and stable in domain = digital (default) or
continuous); examples/tolerance.toml, docs/tolerance.md.

where the samples are evaluated:
  (default)            in this process
  --workers N          a dask LocalCluster of N worker processes started for the run
                       (--executor processes: a local process pool instead)
  --scheduler ADDRESS  an existing dask cluster (tcp://host:8786)
Every number is the same bit for bit whichever runs it. The samples stream to
DIR/samples/*.parquet; an interrupted run continues with --resume. The report
(report.html, report.md, tolerance.json, figures, worst/*.toml) is written at the end.
"""


def add_tolerance(p: argparse.ArgumentParser) -> None:
    """Options of ``mesg tolerance``."""
    p.add_argument("--spec", metavar="FILE", required=True, help="the tolerance spec (TOML)")
    p.add_argument("--samples", type=positive_int_arg("--samples"), required=True, metavar="N",
                   help="how many rotors to draw")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=positive_int_arg("--workers"), metavar="N",
                       help="worker processes on this machine, a dask LocalCluster (default: "
                            "none, the run stays in this process)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="an existing dask.distributed scheduler (default: none)")
    p.add_argument("--executor", choices=["dask", "processes"], default="dask",
                   help="with --workers: dask (default) or a plain local process pool")
    p.add_argument("--chunk-blocks", type=positive_int_arg("--chunk-blocks"), metavar="K",
                   help="blocks of samples per chunk (default: about 8 chunks per worker, "
                        "at most 64 blocks); changes no number")
    p.add_argument("--resume", action="store_true",
                   help="keep the complete chunks of an earlier run of the same spec in DIR")
    p.add_argument("--out", metavar="DIR", required=True, help="the run folder")
    p.add_argument("--quiet", action="store_true", help="no progress line")


def tolerance(args) -> None:
    """``mesg tolerance``."""
    if args.executor == "processes" and args.workers is None:
        raise UsageError("mesg tolerance: --executor processes needs --workers N")
    from mesg.params import load_params
    from mesg.tolerance.executors import DaskExecutor, InProcess, LocalProcesses
    from mesg.tolerance.report import write_tolerance_report
    from mesg.tolerance.run import RunFolder, read_columns, run_tolerance, stderr_progress
    from mesg.tolerance.spec import load_spec

    RunFolder(args.out)  # its refusals come before any work
    spec = load_spec(args.spec)
    nominal = load_params(spec.design.params)
    if args.scheduler is not None:
        executor = DaskExecutor(scheduler=args.scheduler)
    elif args.workers is None:
        executor = InProcess()
    elif args.executor == "processes":
        executor = LocalProcesses(args.workers)
    else:
        executor = DaskExecutor(workers=args.workers)
    try:
        result = run_tolerance(spec, nominal, args.samples, args.out, executor=executor,
                               chunk_blocks=args.chunk_blocks, resume=args.resume,
                               progress=None if args.quiet else stderr_progress)
    finally:
        executor.close()
    data = read_columns(result.folder)
    if not args.quiet:
        stderr_progress("tolerance: writing the report (figures, sensitivities, worst "
                        "cases)", True)
    executor_text = result.executor + (f"; {result.reused} of {result.chunks} chunks kept "
                                       "from an earlier run" if result.reused else "")
    write_tolerance_report(spec, nominal, data, result.folder, executor_text,
                           result.seconds)
    from mesg.tolerance.analysis import yield_table
    from mesg.tolerance.report import percent

    def number(fraction: float) -> str:
        return percent(fraction)[:-2]

    rows = yield_table(spec, data)
    overall = rows[0]
    lo, hi = overall.wilson
    print(f"tolerance: {overall.passes}/{overall.samples} samples meet every requirement: "
          f"yield {number(overall.fraction)} % (95 % Wilson {number(lo)}–{number(hi)} "
          f"%); {result.chunks - result.reused} chunks evaluated, {result.reused} kept, "
          f"{result.seconds:.1f} s, {result.executor}")
    for row in rows[1:]:
        lo, hi = row.wilson
        print(f"  {row.requirement}: {number(row.fraction)} % ({number(lo)}–{number(hi)} %)")
    print(f"report: {args.out}/report.html, tolerance.json, worst/*.toml")
