"""Wall time of ``mesg reproduce`` (warm), with its worker processes and without, and
against another checkout of mesg in the same run.

Issue 11, item 4: the reproduction's figures render in worker processes and its design
comparison's box searches run beside the rest of the analysis. This script times, each
in a fresh interpreter and interleaved round after round after one untimed warm-up round
per case (numba's and the kernels' on-disk caches filled):

* ``mesg reproduce`` (worker processes, one per core);
* ``mesg reproduce --jobs 1`` (everything in one process);
* with ``--baseline SRC``, the ``mesg reproduce`` of the source tree ``SRC`` (e.g. a
  ``git worktree`` of an older commit, its ``src`` folder), run with ``PYTHONPATH=SRC``
  in this same environment;
* with ``--scaling``, ``mesg reproduce --jobs 1`` on one core (``taskset``) beside the
  default, to show what the second core buys.

It prints the best and median of each, the ratio of the default to ``--jobs 1`` and to
the baseline, and checks that the two settings wrote the same bytes (exit 1 if not).

    python benchmarks/bench_reproduce.py [--repeats 3] [--baseline /tmp/base/src] [--json FILE]
"""

from __future__ import annotations

import argparse
import filecmp
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_json

PY = sys.executable
ENTRY = "from mesg.cli import entry; entry()"


def _run(argv: list[str], env: dict) -> float:
    start = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                          check=False)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: "
                         f"{done.stderr.decode(errors='replace').strip()[-400:]}")
    return wall


def _same(a: Path, b: Path) -> bool:
    names = sorted(p.name for p in a.iterdir())
    if names != sorted(p.name for p in b.iterdir()):
        return False
    _, mismatch, errors = filecmp.cmpfiles(a, b, names, shallow=False)
    return not mismatch and not errors


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="timed rounds (default 3)")
    parser.add_argument("--baseline", metavar="SRC",
                        help="another mesg source tree to time beside this one")
    parser.add_argument("--scaling", action="store_true",
                        help="also time --jobs 1 pinned to one core")
    parser.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error("--repeats must be >= 1")
    work = Path(tempfile.mkdtemp(prefix="bench_reproduce_"))
    env = dict(os.environ)
    cases = {"mesg reproduce": ([PY, "-c", ENTRY, "reproduce", "--quiet", "--out",
                                 str(work / "pool")], env),
             "mesg reproduce --jobs 1": ([PY, "-c", ENTRY, "reproduce", "--quiet", "--jobs",
                                          "1", "--out", str(work / "one")], env)}
    if args.scaling and not shutil.which("taskset"):
        print("--scaling: no taskset on this machine; the one-core case is left out")
    if args.scaling and shutil.which("taskset"):
        cases["--jobs 1 on one core (taskset -c 0)"] = (
            ["taskset", "-c", "0", PY, "-c", ENTRY, "reproduce", "--quiet", "--jobs", "1",
             "--out", str(work / "core")], env)
    if args.baseline:
        base_env = {**env, "PYTHONPATH": str(Path(args.baseline).resolve())}
        cases["baseline mesg reproduce"] = ([PY, "-c", ENTRY, "reproduce", "--quiet",
                                             "--out", str(work / "base")], base_env)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    try:
        for argv_, env_ in cases.values():  # warm-up: caches filled, not timed
            _run(argv_, env_)
        times: dict[str, list[float]] = {name: [] for name in cases}
        for _ in range(args.repeats):
            for name, (argv_, env_) in cases.items():
                times[name].append(_run(argv_, env_))
        same = _same(work / "pool", work / "one")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    print(f"mesg reproduce, warm, {args.repeats} interleaved rounds; {os.cpu_count()} CPUs; "
          f"load average {load:.2f} at the start")
    print(f"{'case':<40} {'best s':>8} {'median s':>9}")
    for name, values in times.items():
        print(f"{name:<40} {min(values):>8.2f} {statistics.median(values):>9.2f}")
    best = {name: min(values) for name, values in times.items()}
    ratio_one = best["mesg reproduce"] / best["mesg reproduce --jobs 1"]
    print(f"worker processes / one process: {ratio_one:.2f} of the wall time")
    result = {"repeats": args.repeats, "load_average_start": load, "cpus": os.cpu_count(),
              "times_s": times, "best_s": best, "pool_over_one": ratio_one,
              "identical_files": same}
    if args.baseline:
        ratio = best["mesg reproduce"] / best["baseline mesg reproduce"]
        print(f"this tree / baseline {args.baseline}: {ratio:.2f} of the wall time "
              "(issue 11 target <= 0.55 of the tree the issue measured)")
        result["over_baseline"] = ratio
    print(f"the two settings wrote the same bytes: {'yes' if same else 'NO'}")
    if args.json:
        write_json(args.json, result)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
