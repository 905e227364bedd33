"""Cost of the progress bar, and proof that the compiled loop stays compiled.

    python scripts/progress_overhead.py [--scenario scenario3] [--runs 30] [--generations 500] [--reps 3]

Runs the same ANSGA-III-PPS sweep with the progress callback off and on, interleaved
(off, on, off, on, ...), and prints each run time and the median ratio on/off. The first
call of each variant compiles; every later call must report a compile time of ~0 (the runner
reuses the compiled sweep in-process), which the script checks.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import uavjax
from uavjax.provenance import git_commit, machine, versions


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenario3")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--generations", type=int, default=500)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=None, help="write the figures as JSON here")
    args = ap.parse_args()
    calls = {"n": 0}

    def progress(done, total):
        calls["n"] += 1

    times = {"off": [], "on": []}
    compiles = {"off": [], "on": []}
    t0 = time.perf_counter()
    for rep in range(args.reps + 1):  # the first round compiles both variants
        for mode in ("off", "on"):
            r = uavjax.optimize(args.scenario, "ansga3-pps", runs=args.runs,
                                generations=args.generations, seed=rep,
                                progress=progress if mode == "on" else None)
            compiles[mode].append(r.compile_time)
            if rep > 0:
                times[mode].append(r.run_time)
            print(f"rep {rep} progress {mode:3s}: compile {r.compile_time:6.2f} s, run {r.run_time:7.2f} s",
                  flush=True)
    ratio = statistics.median(a / b for a, b in zip(times["on"], times["off"], strict=True))
    recompiled = [c for m in compiles for c in compiles[m][1:] if c > 0.5]
    out = {
        "command": "python scripts/progress_overhead.py " + " ".join(sys.argv[1:]),
        "scenario": args.scenario, "runs": args.runs, "generations": args.generations,
        "run_s_off": times["off"], "run_s_on": times["on"],
        "median_ratio_on_over_off": ratio,
        "compile_s": compiles, "recompiled_calls": len(recompiled),
        "progress_callbacks": calls["n"],
        "versions": versions(), "machine": machine(), "git_commit": git_commit(),
        "load_average": os.getloadavg(), "wall_s": time.perf_counter() - t0,
    }
    print(f"median run time with progress / without: {ratio:.3f}")
    print(f"calls after the first that compiled again: {len(recompiled)}")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump(out, fh, indent=2)
    return 0 if not recompiled else 1


if __name__ == "__main__":
    sys.exit(main())
