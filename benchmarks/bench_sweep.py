"""Wall time of a virtual swept-sine measurement against the time it simulates.

The issue's benchmark: a 101-point 1 Hz - 1 kHz log sweep with 5 settle and 10
integration cycles per point (the inner-verify preset, Table 1, 20 kHz DSP), run on
the compiled engine. Prints the simulated time, the wall time (best of N after a
warm-up) and their ratio, and the engine's samples per second. Not a test: no target
is asserted; the ratio says how much faster than the bench the virtual bench is.

    python benchmarks/bench_sweep.py [--repeats 3] [--scaling] [--baseline SRC] [--json FILE]

``--scaling`` also times the same sweep at 26, 51, 101 and 201 points: how the cost grows
with the points (each point's settle and integration are its own samples; the cost
per simulated sample is what stays constant when the engine dominates).

A real analyzer steps its source from one frequency to the next without stopping it,
so the loop's state carries over from point to point (mesg keeps that: each point
starts from the state the previous one ended in); the points of one sweep are
therefore sequential, and it is independent sweeps (several loops, a population) that
can run as one batch.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import write_json

import mesg
from mesg.bench import SweepSettings
from mesg.bench.procedures import PRESET_SETTLE_MIN_S, run_preset


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scaling", action="store_true",
                        help="also time the sweep at 26, 51, 101 and 201 points")
    parser.add_argument("--baseline", metavar="SRC",
                        help="also time the same sweep with the mesg of another source tree "
                             "(PYTHONPATH=SRC, e.g. a git worktree of an older commit) in "
                             "this run, interleaved, and print this tree's speed over it")
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    if args.baseline:
        return _against(args)
    loop = mesg.Loop.build(mesg.load_params(), mesg.LoopOptions("inner", "rigid-body"))
    settings = SweepSettings(1.0, 1000.0, points=101, settle_cycles=5, integrate_cycles=10)
    fs = loop.plant.electronics.sample_rate_hz
    run_preset(loop, "inner-verify", SweepSettings(10.0, 100.0, points=3))  # compile / warm up
    walls = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        _, result = run_preset(loop, "inner-verify", settings)
        walls.append(time.perf_counter() - start)
    wall = min(walls)
    samples = result.simulated_s * fs
    row = {"points": 101, "settle_cycles": 5, "integrate_cycles": 10,
           "preset_settle_min_s": PRESET_SETTLE_MIN_S, "simulated_s": result.simulated_s,
           "wall_s": wall, "simulated_per_wall": result.simulated_s / wall,
           "samples_per_s": samples / wall}
    print("101-point 1 Hz-1 kHz log sweep, 5 settle + 10 integration cycles (inner-verify, "
          f"settle at least {PRESET_SETTLE_MIN_S} s), {fs:g} Hz DSP")
    print(f"simulated {result.simulated_s:.2f} s in {wall:.3f} s wall (best of "
          f"{args.repeats}): {row['simulated_per_wall']:.1f}x faster than real time, "
          f"{row['samples_per_s'] / 1e6:.2f} M samples/s")
    if args.scaling:
        row["scaling"] = []
        for points in (26, 51, 101, 201):
            grid = SweepSettings(1.0, 1000.0, points=points, settle_cycles=5,
                                 integrate_cycles=10)
            best = float("inf")
            for _ in range(args.repeats):
                start = time.perf_counter()
                _, swept = run_preset(loop, "inner-verify", grid)
                best = min(best, time.perf_counter() - start)
            row["scaling"].append({"points": points, "simulated_s": swept.simulated_s,
                                   "wall_s": best,
                                   "ns_per_sample": 1e9 * best / (swept.simulated_s * fs)})
        print("cost against the points: " + ", ".join(
            f"{r['points']} points {r['wall_s']:.2f} s ({r['simulated_s']:.0f} s simulated, "
            f"{r['ns_per_sample']:.0f} ns/sample)" for r in row["scaling"]))
    if args.json:
        write_json(args.json, row)
    return 0


def _once(repeats: int, src: str | None) -> dict:
    """This script's 101-point measurement in a fresh interpreter, with the mesg of
    ``src`` (None: this environment's)."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(Path(src).resolve())
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / "row.json"
        subprocess.run([sys.executable, __file__, "--repeats", str(repeats), "--json",
                        str(out)], env=env, check=True, stdout=subprocess.DEVNULL)
        return json.loads(out.read_text())


def _against(args) -> int:
    """Two interleaved rounds of this tree's sweep and the baseline's: the speed-up in
    one run (what a target set on another day's machine compares with)."""
    rows = {"this tree": [], "baseline": []}
    for _ in range(2):
        rows["this tree"].append(_once(args.repeats, None))
        rows["baseline"].append(_once(args.repeats, args.baseline))
    best = {name: min(r["wall_s"] for r in found) for name, found in rows.items()}
    simulated = rows["this tree"][0]["simulated_s"]
    for name, wall in best.items():
        print(f"{name:<10} {simulated:.2f} s simulated in {wall:.3f} s wall (best of 2 x "
              f"{args.repeats}): {simulated / wall:.1f}x faster than real time")
    ratio = best["baseline"] / best["this tree"]
    print(f"this tree / baseline {args.baseline}: {ratio:.2f}x as fast")
    if args.json:
        write_json(args.json, {"rounds": rows, "best_wall_s": best, "speedup": ratio})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
