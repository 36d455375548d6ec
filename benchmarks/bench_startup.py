"""Start-up time of the command line, as a ratio to ``python -c "import numpy"``.

Issue 8, item 7: ``mesg --help`` and argument errors import neither scipy, matplotlib
nor numba, and each subcommand imports only what it uses. This script times, each in a
fresh interpreter (the environment a user's shell gives), in the same run:

* ``python -c "import numpy"`` — the reference (machines are noisy: only ratios to it
  are comparable between machines and runs);
* ``python -c "pass"`` — the interpreter alone;
* ``mesg --help``, ``mesg frf --help`` and an argument error (``mesg frf``);
* ``mesg params`` (loads Table 1, designs and verifies the controller on the DSP loop);
* ``mesg frf --freq-hz 1,10,100`` (the exact continuous FRF of the full loop).

The commands are run interleaved, round after round, after one untimed warm-up round
(which fills numba's on-disk cache and the OS file cache); the best and the median of
the rounds are printed with the ratio of each to ``import numpy`` (best to best). Not a
test: no target is asserted.

    python benchmarks/bench_startup.py [--repeats 7] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

PY = sys.executable

#: label -> argv (each run in a fresh interpreter)
CASES = {
    'python -c "pass"': [PY, "-c", "pass"],
    'python -c "import numpy"': [PY, "-c", "import numpy"],
    "mesg --help": [PY, "-m", "mesg.cli", "--help"],
    "mesg frf --help": [PY, "-m", "mesg.cli", "frf", "--help"],
    "mesg frf (argument error)": [PY, "-m", "mesg.cli", "frf"],
    "mesg params": [PY, "-m", "mesg.cli", "params"],
    "mesg frf --freq-hz 1,10,100": [PY, "-m", "mesg.cli", "frf", "--freq-hz", "1,10,100"],
}
REFERENCE = 'python -c "import numpy"'
# mesg params exits 4 when the design misses its specs; an argument error exits 2
ACCEPTED = {0, 2, 4}


def _time(argv: list[str], env: dict) -> float:
    start = time.perf_counter()
    done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env,
                          check=False)
    wall = time.perf_counter() - start
    if done.returncode not in ACCEPTED:
        raise SystemExit(f"{' '.join(argv)} exited {done.returncode}: "
                         f"{done.stderr.decode(errors='replace').strip()}")
    return wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed rounds (default 7)")
    parser.add_argument("--json", metavar="FILE", help="also write the results here")
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k != "MESG_DEBUG"}
    for argv in CASES.values():           # warm-up: numba cache, file cache
        _time(argv, env)
    walls: dict[str, list[float]] = {label: [] for label in CASES}
    for _ in range(args.repeats):
        for label, argv in CASES.items():
            walls[label].append(_time(argv, env))
    reference = min(walls[REFERENCE])
    rows = {label: {"best_s": min(w), "median_s": statistics.median(w),
                    "ratio_to_import_numpy": min(w) / reference}
            for label, w in walls.items()}
    print(f"start-up, fresh interpreter each, best / median of {args.repeats} rounds "
          f"(python {sys.version.split()[0]}, {os.cpu_count()} CPUs)")
    width = max(map(len, CASES))
    for label, row in rows.items():
        print(f"  {label:<{width}}  {row['best_s'] * 1e3:7.0f} ms  {row['median_s'] * 1e3:7.0f} "
              f"ms   x{row['ratio_to_import_numpy']:.2f} import numpy")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as stream:
            json.dump({"repeats": args.repeats, "results": rows}, stream, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
