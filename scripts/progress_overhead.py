"""Cost of the progress bar, and proof that the compiled loop stays compiled.

    python scripts/progress_overhead.py [--scenario scenario3] [--runs 30] [--generations 500] [--reps 3]
                                        [--cli-runs 2 --cli-generations 10 --cli-pop 16] [--out F]

In one process, runs the same ANSGA-III-PPS sweep with no progress function ("off"), with one
called from inside the compiled loop ("loop") and with one called by the host every 10
generations, as the CLI does ("host"), interleaved, and prints each run time and the median
ratios to "off". The first call of each variant compiles; every later call must report a
compile time of ~0 (the runner reuses the compiled sweep in-process), which the script checks.

Then, across processes: the CLI (`python -m uavjax.run`, small sizes, `--no-plot`) twice with
its bar and twice with `--quiet`, each pair in its own empty `UAVJAX_CACHE_DIR`. The second
process of a pair must load the sweep from the persistent cache (its compile time under a
third of the first's; a program that calls back into Python is never cached), and all four
must write the same populations, which the script checks too.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

import uavjax
from uavjax.provenance import git_commit, machine, versions
from uavjax.run import REPORT_EVERY

VARIANTS = ("off", "loop", "host")


def in_process(args) -> dict:
    calls = {"n": 0}

    def progress(done, total):
        calls["n"] += 1

    kwargs = {"off": {}, "loop": {"progress": progress},
              "host": {"progress": progress, "report_every": REPORT_EVERY}}
    times = {v: [] for v in VARIANTS}
    compiles = {v: [] for v in VARIANTS}
    for rep in range(args.reps + 1):  # the first round compiles every variant
        for v in VARIANTS:
            r = uavjax.optimize(args.scenario, "ansga3-pps", runs=args.runs,
                                generations=args.generations, seed=rep, **kwargs[v])
            compiles[v].append(r.compile_time)
            if rep > 0:
                times[v].append(r.run_time)
            print(f"rep {rep} progress {v:4s}: compile {r.compile_time:6.2f} s, run {r.run_time:7.2f} s",
                  flush=True)
    ratios = {v: statistics.median(a / b for a, b in zip(times[v], times["off"], strict=True))
              for v in ("loop", "host")}
    recompiled = [c for v in compiles for c in compiles[v][1:] if c > 0.5]
    return {"run_s": times, "median_ratio_to_off": ratios, "compile_s": compiles,
            "recompiled_calls": len(recompiled), "progress_callbacks": calls["n"]}


def cli_cache(args) -> dict:
    """Two CLI processes per mode, in a fresh cache each: their compile times and outputs."""
    out: dict = {}
    pops = []
    base = ["--runs", str(args.cli_runs), "--generations", str(args.cli_generations),
            "--pop-size", str(args.cli_pop), "--no-plot"]
    for mode, extra in (("bar", []), ("quiet", ["--quiet"])):
        cache, work = tempfile.mkdtemp(prefix="uavjax-cache-"), tempfile.mkdtemp(prefix="uavjax-cli-")
        try:
            out[mode] = []
            for i in range(2):
                folder = os.path.join(work, f"run{i}")
                cmd = [sys.executable, "-m", "uavjax.run", args.cli_scenario, *base, *extra,
                       "--out", folder]
                p = subprocess.run(cmd, env=dict(os.environ, UAVJAX_CACHE_DIR=cache),
                                   capture_output=True, text=True, timeout=1200)
                if p.returncode != 0:
                    raise SystemExit(f"CLI failed ({p.returncode}): {p.stderr.strip()[-400:]}")
                with open(os.path.join(folder, "summary.json")) as fh:
                    compile_s = json.load(fh)["timings"]["compile_s"]
                with np.load(os.path.join(folder, "populations.npz")) as z:
                    pops.append({k: z[k] for k in z.files})
                out[mode].append(compile_s)
                print(f"CLI {mode:5s} process {i + 1}: compile {compile_s:6.2f} s", flush=True)
        finally:
            shutil.rmtree(cache, ignore_errors=True)
            shutil.rmtree(work, ignore_errors=True)
    same = all(p.keys() == pops[0].keys() and all(np.array_equal(p[k], pops[0][k]) for k in p)
               for p in pops)
    cached = {m: out[m][1] < out[m][0] / 3 for m in out}
    return {"command_args": [args.cli_scenario, *base], "compile_s": out,
            "second_process_loaded_from_cache": cached, "populations_identical": same}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="scenario3")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--generations", type=int, default=500)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--cli-scenario", default="scenario1")
    ap.add_argument("--cli-runs", type=int, default=2)
    ap.add_argument("--cli-generations", type=int, default=10)
    ap.add_argument("--cli-pop", type=int, default=16)
    ap.add_argument("--out", default=None, help="write the figures as JSON here")
    args = ap.parse_args()
    t0 = time.perf_counter()
    load = os.getloadavg()
    record = {"command": "python scripts/progress_overhead.py " + " ".join(sys.argv[1:]),
              "scenario": args.scenario, "runs": args.runs, "generations": args.generations,
              "report_every": REPORT_EVERY, **in_process(args), "cli": cli_cache(args),
              "versions": versions(), "machine": machine(), "git_commit": git_commit(),
              "load_average_start": load, "load_average_end": os.getloadavg(),
              "wall_s": time.perf_counter() - t0}
    for v, r in record["median_ratio_to_off"].items():
        print(f"median run time with progress ({v}) / without: {r:.3f}")
    print(f"calls after the first that compiled again: {record['recompiled_calls']}")
    print(f"second CLI process loaded from the cache: {record['cli']['second_process_loaded_from_cache']}; "
          f"populations identical: {record['cli']['populations_identical']}")
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump(record, fh, indent=2)
    ok = (not record["recompiled_calls"] and record["cli"]["populations_identical"]
          and all(record["cli"]["second_process_loaded_from_cache"].values()))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
