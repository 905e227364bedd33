"""Robustness benchmark: does the planner find a certified path on random maps it was never
tuned for, with and without seeding?

    python scripts/robustness.py                       # 50 maps x 10 runs x 300 generations
    python scripts/robustness.py --maps 5 --runs 4 --generations 100 --out /tmp/rb   # smoke

Maps come from :func:`uavjax.mapgen.generate` with the fixed seeds in :data:`MAP_SEEDS` and
:data:`SETTINGS` (5-9 peaks, 4-8 zones, start and end at opposite corners), under the safe
model. Every map is padded to 9 peaks and 8 zones (zero-height peaks, zero-radius zones:
nothing changes), so that all maps, and the paper's three scenarios, share one compiled
program per initialisation; the runs of one map are vmapped.

A run is *solved* when its final first front holds a member that passes
:func:`uavjax.problem.certify`; its reported point is the knee of the certified front members.
The first feasible generation is read from the per-generation feasible ratio (generation 0:
the initial population, which for a seeded run holds the seeds, checked feasible before the
run); its time is that many generations of the measured run time (plus the seeding time).

Jobs run in this order: the paper scenarios (both inits), then map by map (seeded, then the
paper init on every ``--paper-every``-th map); ``--deadline`` skips what would not end in time.

Results: ``<out>/robustness.json`` (every run) and ``<out>/summary.md``, rewritten after every
configuration, so that an interrupted sweep leaves what it completed. ``--resume`` skips the
configurations already in the JSON (same sizes only).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np

#: The 50 map seeds of the benchmark (fixed; other seeds make maps it has not seen).
MAP_SEEDS = tuple(range(1000, 1050))
PAPER_SCENARIOS = ("scenario1", "scenario2", "scenario3")
INITS = ("seeded", "paper")
PAD_PEAKS = 9
ALGORITHM = "ansga3-pps"
POP = 100


def settings():
    from uavjax import mapgen

    return mapgen.MapSettings(n_peaks=(5, 9), n_zones=(4, 8), placement="corners")


def _first_front(f, cv):
    """Members of the constrained first front (feasible non-dominated, or the least-violating
    members when none is feasible)."""
    feas = cv <= 0
    if not feas.any():
        return np.flatnonzero(cv == cv.min())
    idx = np.flatnonzero(feas)
    ff = f[idx]
    dom = np.all(ff[:, None] <= ff[None], -1) & np.any(ff[:, None] < ff[None], -1)
    return idx[~dom.any(0)]


def _certified(paths, scen):
    """certify on ``paths (B, N_w, 3)``."""
    from uavjax import problem

    return np.asarray(problem.certify(paths, scen).certified, bool).reshape(len(paths))


def analyse_runs(res, prob, scen, seed_feasible: bool, seed_time: float) -> list[dict]:
    from uavjax.metrics import knee

    paths = np.asarray(prob.to_paths(res.decisions), np.float64)
    gens = res.history["feasible_ratio"].shape[1]
    per_gen = res.run_time / gens
    out = []
    for i in range(res.decisions.shape[0]):
        f, cv = res.objectives[i], res.cv[i]
        front = _first_front(f, cv)
        cert = _certified(paths[i, front], scen)
        ok = front[cert]
        ratio = res.history["feasible_ratio"][i]
        if seed_feasible:
            first = 0
        elif (ratio > 0).any():
            first = int(np.argmax(ratio > 0)) + 1
        else:
            first = None
        run = {"solved": bool(ok.size), "n_front": int(front.size), "n_certified": int(ok.size),
               "first_feasible_gen": first,
               "first_feasible_s": None if first is None else first * per_gen + seed_time,
               "hv": float(res.history["hv"][i, -1]),
               "final_feasible": bool((cv <= 0).any())}
        if ok.size:
            k = int(knee(f[ok], np.ones(ok.size, bool)))
            run["knee_f"] = [float(v) for v in f[ok][k]]
        out.append(run)
    return out


def run_config(scen, init, runs, gens, seed):
    import uavjax
    from uavjax import problem as uav_problem
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.api import with_init

    t0 = time.perf_counter()
    prob = with_init(UAVProblem(scen), init, POP)
    seed_time = time.perf_counter() - t0 if init == "seeded" else 0.0
    seed_feasible = False
    if prob.seeds is not None:
        cv = uav_problem.evaluate(prob.to_paths(prob.seeds), prob.scenario).cv
        seed_feasible = bool((np.asarray(cv) == 0).any())
    res = uavjax.optimize(prob, ALGORITHM, pop_size=POP, generations=gens, runs=runs, seed=seed,
                          init=init)
    rows = analyse_runs(res, prob, scen, seed_feasible, seed_time)
    return {"runs": rows, "compile_s": res.compile_time, "run_s": res.run_time,
            "seed_s": seed_time, "n_seeds": 0 if prob.seeds is None else int(prob.seeds.shape[0]),
            "seeds_feasible": seed_feasible}


def _git(*args):
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def environment() -> dict:
    import jax

    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"commit": _git("rev-parse", "HEAD"), "dirty": bool(_git("status", "--porcelain", "--", "uavjax", "scripts")),
            "python": platform.python_version(), "jax": jax.__version__, "numpy": np.__version__,
            "machine": f"{platform.machine()}, {os.cpu_count()} CPU(s), {cpu}",
            "devices": [str(d) for d in jax.devices()]}


def _median(v):
    v = [x for x in v if x is not None]
    return float(np.median(v)) if v else None


def summary_md(data: dict) -> str:
    a = data["args"]
    lines = ["# Robustness on random solvable maps", "",
             f"Command: `{data['command']}`", "",
             f"Commit {data['env']['commit']}" + (" (with uncommitted changes)" if data["env"]["dirty"] else "")
             + f"; {data['env']['machine']}; Python {data['env']['python']}, JAX {data['env']['jax']}, "
             f"NumPy {data['env']['numpy']}; started {data['started']}, last write {data['updated']}.", "",
             f"{ALGORITHM}, population {POP}, safe model, {a['runs']} runs x {a['generations']} "
             f"generations per map (run seed {a['seed']}); paper scenarios: {a['paper_runs']} runs.",
             f"Map settings: `{data['settings']}`.",
             f"Map seeds: {', '.join(str(s) for s in data['map_seeds'])}.", ""]
    maps = data["maps"]
    for init in INITS:
        done = [m for m in maps.values() if init in m]
        if not done:
            continue
        solved = [sum(r["solved"] for r in m[init]["runs"]) for m in done]
        R = len(done[0][init]["runs"])
        dist = {k: solved.count(k) for k in range(R + 1)}
        firsts = [r["first_feasible_gen"] for m in done for r in m[init]["runs"]]
        times = [r["first_feasible_s"] for m in done for r in m[init]["runs"]]
        good = sum(s >= math.ceil(0.9 * R) for s in solved)
        lines += [f"## init = {init}: {len(done)} maps", "",
                  f"- maps with >= {math.ceil(0.9 * R)}/{R} runs solved: **{good} of {len(done)}**",
                  f"- runs solved: {sum(solved)} of {R * len(done)}",
                  f"- median first feasible generation: {_median(firsts)} "
                  f"(runs that never had one: {sum(x is None for x in firsts)}); median time: "
                  f"{_fmt(_median(times))} s",
                  "", "| runs solved | " + " | ".join(str(k) for k in range(R + 1)) + " |",
                  "|---|" + "---|" * (R + 1),
                  "| maps | " + " | ".join(str(dist[k]) for k in range(R + 1)) + " |", ""]
    both = [(s, m) for s, m in maps.items() if all(i in m for i in INITS)]
    if both:
        lines += ["## HV per map (mean over runs; final population, reference (3.5, 3.5))", "",
                  "| map seed | zones | peaks | solved seeded | solved paper | HV seeded | HV paper |",
                  "|---|---|---|---|---|---|---|"]
        for s, m in both:
            hs = [np.mean([r["hv"] for r in m[i]["runs"]]) for i in INITS]
            ns = [sum(r["solved"] for r in m[i]["runs"]) for i in INITS]
            lines.append(f"| {s} | {m['zones']} | {m['peaks']} | {ns[0]} | {ns[1]} | {hs[0]:.4f} | {hs[1]:.4f} |")
        hv = np.array([[np.mean([r["hv"] for r in m[i]["runs"]]) for i in INITS] for _, m in both])
        lines += ["", f"Median over these {len(both)} maps: HV seeded {np.median(hv[:, 0]):.4f}, "
                  f"paper {np.median(hv[:, 1]):.4f}; seeded higher on {int((hv[:, 0] > hv[:, 1]).sum())}, "
                  f"lower on {int((hv[:, 0] < hv[:, 1]).sum())}.", ""]
    if data["paper"]:
        lines += ["## The paper's scenarios (safe model; same run seeds for both inits)", "",
                  "| scenario | HV seeded (mean) | HV paper (mean) | runs solved seeded | runs solved paper |",
                  "|---|---|---|---|---|"]
        for name, m in data["paper"].items():
            if all(i in m for i in INITS):
                hs = [np.mean([r["hv"] for r in m[i]["runs"]]) for i in INITS]
                ns = [sum(r["solved"] for r in m[i]["runs"]) for i in INITS]
                R = len(m["seeded"]["runs"])
                lines.append(f"| {name} | {hs[0]:.4f} | {hs[1]:.4f} | {ns[0]}/{R} | {ns[1]}/{R} |")
        lines.append("")
    commits = sorted({v.get("commit", "unknown") for table in (maps, data["paper"])
                      for m in table.values() for k, v in m.items() if k in INITS})
    lines += [f"Configurations were run by commit(s): {', '.join(commits)} (per configuration in "
              "robustness.json).", ""]
    if data.get("note"):
        lines += [data["note"], ""]
    return "\n".join(lines)


def _fmt(v):
    return "n/a" if v is None else f"{v:.3g}"


def _write(out, data):
    data["updated"] = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    tmp = os.path.join(out, "robustness.json.tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1)
    os.replace(tmp, os.path.join(out, "robustness.json"))
    with open(os.path.join(out, "summary.md"), "w") as fh:
        fh.write(summary_md(data))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", type=int, default=len(MAP_SEEDS), help="first N map seeds")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--generations", type=int, default=300)
    p.add_argument("--paper-runs", type=int, default=5, help="runs on each paper scenario (0: skip)")
    p.add_argument("--inits", default="seeded,paper", help="which initialisations, in order")
    p.add_argument("--paper-every", type=int, default=1, metavar="K",
                   help="with both inits, run the paper init on every K-th map only")
    p.add_argument("--seed", type=int, default=0, help="run seed (the same for both inits)")
    p.add_argument("--out", default="results/robustness")
    p.add_argument("--deadline", default=None, metavar="HH:MM",
                   help="UTC time after which no configuration is started that would not end by then")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--summary-only", action="store_true", help="rewrite summary.md from the JSON")
    return p.parse_args(argv)


def _deadline(text):
    if text is None:
        return None
    now = datetime.datetime.now(datetime.UTC)
    h, m = (int(v) for v in text.split(":"))
    return now.replace(hour=h, minute=m, second=0, microsecond=0).timestamp()


def main(argv=None) -> int:
    args = parse_args(argv)
    from uavjax import mapgen, scenarios

    inits = [i for i in args.inits.split(",") if i]
    if any(i not in INITS for i in inits) or not 1 <= args.maps <= len(MAP_SEEDS) or args.paper_every < 1:
        print(f"robustness: --inits must list {INITS}, --maps be 1..{len(MAP_SEEDS)}, --paper-every >= 1",
              file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "robustness.json")
    if args.summary_only:
        with open(path) as fh:
            data = json.load(fh)
        with open(os.path.join(args.out, "summary.md"), "w") as fh:
            fh.write(summary_md(data))
        return 0
    now = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    data = {"command": "python " + " ".join(sys.argv), "args": vars(args), "started": now,
            "env": environment(), "settings": repr(settings()),
            "map_seeds": list(MAP_SEEDS[:args.maps]), "maps": {}, "paper": {}}
    if args.resume and os.path.exists(path):
        with open(path) as fh:
            old = json.load(fh)
        data["maps"], data["paper"] = old["maps"], old["paper"]
    end = _deadline(args.deadline)
    cost: dict[str, float] = {}  # seconds of the last configuration per init (for the deadline)

    def due(init, n=1):
        return end is not None and time.time() + n * cost.get(init, 0.0) > end

    jobs = []
    if args.paper_runs:
        jobs += [("paper", name, init) for name in PAPER_SCENARIOS for init in inits]
    for j, s in enumerate(MAP_SEEDS[:args.maps]):
        jobs += [("maps", str(s), init) for init in inits
                 if init != "paper" or len(inits) == 1 or j % args.paper_every == 0]
    skipped = []
    for kind, name, init in jobs:
        table = data[kind]
        if init in table.get(name, {}):
            continue
        if due(init):
            skipped.append(f"{kind}/{name}/{init}")
            continue
        t0 = time.perf_counter()
        if kind == "paper":
            scen = scenarios.get(name, constraint_model="safe")
            entry = table.setdefault(name, {})
            runs = args.paper_runs
        else:
            m = mapgen.generate(int(name), settings())
            scen = m.scenario
            entry = table.setdefault(name, {"zones": int(scen.zones_r.shape[0]),
                                            "peaks": int(scen.terrain.h.shape[0]),
                                            "attempts": m.attempts})
            runs = args.runs
        entry[init] = run_config(mapgen.pad_peaks(scen, PAD_PEAKS), init, runs, args.generations, args.seed)
        entry[init]["commit"] = data["env"]["commit"]
        cost[init] = time.perf_counter() - t0 - entry[init]["compile_s"]
        solved = sum(r["solved"] for r in entry[init]["runs"])
        print(f"{kind}/{name}/{init}: {solved}/{runs} solved, HV {np.mean([r['hv'] for r in entry[init]['runs']]):.4f}, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
        data["note"] = ""
        _write(args.out, data)
    if skipped:
        data["note"] = (f"Not run (the deadline {args.deadline} UTC came first): {len(skipped)} "
                        f"configurations: {', '.join(skipped)}.")
    _write(args.out, data)
    return 0


if __name__ == "__main__":
    sys.exit(main())
