"""What the README's quick start really takes on this machine.

The README states run times; this script measures them, each in a fresh process:

* ``mesg reproduce`` **cold**: empty numba and kernel caches (``NUMBA_CACHE_DIR`` and
  ``MESG_CACHE_DIR`` pointed at new empty folders), as on a fresh clone;
* ``mesg reproduce`` **warm**: the same caches, filled by the cold run (``--repeats``
  times; best and median);
* ``mesg --version`` against ``python -c "import numpy"`` (start-up);
* with ``--tests``, the README's test command's ``python -m pytest`` (the whole suite,
  two workers), and ``-m "not slow"``.

It prints the cores, the load average before each case and the times, and with
``--json FILE`` writes them. The machine's speed varies from run to run (a shared VM):
quote the figures with the date and the load.

    python benchmarks/bench_quickstart.py [--repeats 2] [--tests] [--json FILE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_json

PY = sys.executable
ROOT = Path(__file__).resolve().parent.parent
ENTRY = "from mesg.cli import entry; entry()"


def _timed(command: list[str], env: dict[str, str], cwd: Path) -> float:
    load = os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(command, env=env, cwd=cwd, capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode not in (0,):
        raise SystemExit(f"{' '.join(command)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    print(f"  {elapsed:7.1f} s  (load {load:.2f})  {' '.join(command[-4:])}", flush=True)
    return elapsed


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2, help="warm runs (default 2)")
    parser.add_argument("--tests", action="store_true", help="also time the test suite")
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON")
    args = parser.parse_args()
    results: dict[str, object] = {"cores": os.cpu_count(), "date": time.strftime("%Y-%m-%d")}
    with tempfile.TemporaryDirectory(prefix="mesg-quickstart-") as scratch:
        scratch_path = Path(scratch)
        env = {**os.environ, "NUMBA_CACHE_DIR": str(scratch_path / "numba"),
               "MESG_CACHE_DIR": str(scratch_path / "mesg")}
        reproduce = [PY, "-c", ENTRY, "reproduce", "--quiet", "--out",
                     str(scratch_path / "report")]
        print(f"{os.cpu_count()} cores; mesg reproduce, cold (empty caches):")
        results["reproduce_cold_s"] = _timed(reproduce, env, scratch_path)
        print("mesg reproduce, warm:")
        warm = [_timed(reproduce, env, scratch_path) for _ in range(args.repeats)]
        results["reproduce_warm_s"] = {"best": min(warm), "median": statistics.median(warm)}
        print("start-up:")
        version = min(_timed([PY, "-c", ENTRY, "--version"], env, scratch_path)
                      for _ in range(3))
        numpy = min(_timed([PY, "-c", "import numpy"], env, scratch_path) for _ in range(3))
        results["version_s"], results["import_numpy_s"] = version, numpy
        if args.tests:
            print("the test suite (python -m pytest, as the README runs it):")
            results["tests_s"] = _timed([PY, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                                        env, ROOT)
            results["tests_not_slow_s"] = _timed(
                [PY, "-m", "pytest", "-q", "-m", "not slow", "-p", "no:cacheprovider"], env,
                ROOT)
    warm_best = results["reproduce_warm_s"]["best"]  # type: ignore[index]
    print(f"\nreproduce: cold {results['reproduce_cold_s']:.1f} s, warm {warm_best:.1f} s; "
          f"mesg --version {version:.2f} s (import numpy {numpy:.2f} s)")
    if args.tests:
        print(f"tests: {results['tests_s']:.0f} s all, {results['tests_not_slow_s']:.0f} s "
              "without the slow ones")
    if args.json:
        write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
