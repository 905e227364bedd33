"""Speed, side by side: uavjax against pymoo and against the evaluation floor; scaling curves;
compile time with and without the persistent compilation cache.

    python scripts/bench.py [--quick | --reduced] [--skip-pymoo] [--skip-scaling] [--skip-compile]
                            [--reps 3] [--reps-others 1] [--out results/bench] [--label NAME]
    python scripts/bench.py --compile-breakdown ansga3-pps   # where a cold compile goes

What it measures (one process, compile time always apart from run time):

1. **Against pymoo.** pymoo's NSGA-III (Das-Dennis, 2 objectives, 99 partitions = 100
   directions, population 100) and NSGA-II (population 100) on the scenario-3 model written in
   vectorised NumPy (``scripts/numpy_model.py``, checked equal to the JAX kernel by
   ``tests/test_numpy_model.py``), run after run as pymoo users run them, against uavjax's
   ``ansga3-pps``, ``nsga3`` and ``nsga2`` with all runs in one vmapped call, on the same
   paper model; ``ansga3-pps`` also on the certified ("safe") model the CLI plans on. The pymoo runs
   and the uavjax sweeps are interleaved in rounds; medians over the rounds are reported, in
   seconds per run-generation (``wall / (runs x generations)``).
2. **Against the evaluation floor.** ``uavjax.problem.evaluate`` alone (the optimiser's own
   ``vmap(vmap(UAVProblem.evaluate))``), for each constraint model, on as many paths as the sweep's offspring
   (runs x population x generations), in a ``lax.scan`` of one (runs, population) batch per
   step (the inputs shift every step, so nothing is hoisted out of the loop), and as a
   Python loop of jitted calls; the faster of the two is the floor.
3. **Scaling** (ANSGA-III-PPS, scenario 3): population 100 ... 6400 (one run) and runs
   1 ... 512 (population 100), each configuration in its own subprocess (so peak memory,
   read from ``/proc/<pid>/status`` ``VmHWM``, does not accumulate), with the time per
   generation, the evaluation alone and the non-dominated sort alone on a pool of 2N
   random paths, under a wall-clock cap per configuration (a configuration that does not
   finish is reported as such, with what it reached).
4. **Compile time and the persistent cache**: a fresh process with an empty
   ``UAVJAX_CACHE_DIR`` and a second process with the cache warm, both through
   ``uavjax.provenance.enable_compilation_cache`` as the CLI does.

Writes ``<out>/<label>.json``, ``<out>/<label>.md`` and ``<out>/<label>-scaling.png``
(label: ``cpu-<n>core`` or the accelerator's name; ``--quick`` writes to a temporary folder
unless ``--out`` is given).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)

SCENARIO = "scenario3"
POP = 100
# The constraint models a sweep is timed on. pymoo's NumPy model (``scripts/numpy_model.py``)
# is the paper's, so the comparison with pymoo runs uavjax on the paper model too; the CLI and
# ``uavjax.optimize`` plan on the certified ("safe") model by default, so that is timed as
# well. Each sweep is divided by the evaluation floor of its own model.
MODELS = ("paper", "safe")
# The model of the scaling curves and the compile processes: the one users run.
USER_MODEL = "safe"


# ----------------------------------------------------------------------------- machine


def _git(*args: str) -> str:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except Exception:  # noqa: BLE001 - informational only
        return ""


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _mem_total_gib() -> float | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemTotal"):
                    return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def _version(mod: str) -> str | None:
    try:
        from importlib.metadata import version

        return version(mod)
    except Exception:  # noqa: BLE001
        return None


def machine_info() -> dict:
    import jax

    import uavjax

    dev = jax.devices()[0]
    return {
        # The package measured: PYTHONPATH may point at another commit's export.
        "uavjax_package": os.path.dirname(uavjax.__file__),
        "jax": jax.__version__, "jaxlib": _version("jaxlib"), "numpy": _version("numpy"),
        "pymoo": _version("pymoo"), "python": platform.python_version(),
        "device": f"{dev.platform}: {dev.device_kind}", "n_devices": jax.device_count(),
        "cpu": _cpu_model(), "nproc": os.cpu_count(), "mem_total_gib": _mem_total_gib(),
        "uname": " ".join(platform.uname()),
        "git_commit": _git("rev-parse", "HEAD"),
        "git_dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
    }


def default_label() -> str:
    import jax

    dev = jax.devices()[0]
    if dev.platform == "cpu":
        return f"cpu-{os.cpu_count()}core"
    return re.sub(r"[^a-z0-9]+", "-", f"{dev.platform}-{dev.device_kind}".lower()).strip("-")


def loadavg() -> list[float]:
    return [round(v, 2) for v in os.getloadavg()]


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')} load {loadavg()[0]:.1f}] {msg}", flush=True)


# ----------------------------------------------------------------------------- uavjax


def hv_of(F, cv):
    """PlatEMO's normalised HV (reference (3.5, 3.5)) of final populations ``(R, N, 2)``."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from uavjax.algorithms.uav import HV_REF
    from uavjax.metrics import platemo_hv

    f = jax.jit(jax.vmap(lambda a, c: platemo_hv(a, c, jnp.asarray(HV_REF, jnp.float32))))
    return np.asarray(f(jnp.asarray(F, jnp.float32), jnp.asarray(cv, jnp.float32)))


def time_uavjax(algorithm: str, runs: int, gens: int, seed: int, hv_on: bool,
                model: str) -> dict:
    import numpy as np

    import uavjax

    kw = {} if hv_on else {"hv_ref": None}
    t0 = time.perf_counter()
    r = uavjax.optimize(SCENARIO, algorithm, pop_size=POP, generations=gens, runs=runs,
                        seed=seed, constraint_model=model, **kw)
    wall = time.perf_counter() - t0
    hv = hv_of(r.objectives, r.cv)
    return {
        "impl": "uavjax", "algorithm": algorithm, "hv_record": hv_on, "model": model, "runs": runs,
        "generations": gens, "seed": seed, "compile_s": r.compile_time, "run_s": r.run_time,
        "wall_s": wall, "s_per_run_gen": r.run_time / (runs * gens),
        "final_feasible_frac": float(np.mean(r.cv <= 0)),
        "final_hv_median": float(np.median(hv)), "loadavg": loadavg(),
    }


# ----------------------------------------------------------------------------- pymoo


def time_pymoo(algorithm: str, runs: int, gens: int, seed: int) -> dict:
    """``runs`` pymoo runs one after another (seeds ``seed, seed + 1, ...``)."""
    import numpy as np
    import numpy_model
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.optimize import minimize
    from pymoo.util.ref_dirs import get_reference_directions

    from uavjax import scenarios

    problem = numpy_model.PathProblem(scenarios.get(SCENARIO))
    walls, feas, hvs, n_eval = [], [], [], 0
    for i in range(runs):
        if algorithm == "nsga3":
            alg = NSGA3(ref_dirs=get_reference_directions("das-dennis", 2, n_partitions=99),
                        pop_size=POP)
        else:
            alg = NSGA2(pop_size=POP)
        t0 = time.perf_counter()
        res = minimize(problem, alg, ("n_gen", gens), seed=seed + i, verbose=False)
        walls.append(time.perf_counter() - t0)
        F, CV = res.pop.get("F"), res.pop.get("CV").reshape(-1)
        feas.append(float(np.mean(CV <= 0)))
        hvs.append(float(hv_of(F[None], CV[None])[0]))
        n_eval += res.algorithm.evaluator.n_eval
    total = sum(walls)
    return {
        "impl": "pymoo", "algorithm": algorithm, "model": "paper", "runs": runs, "generations": gens,
        "seed": seed, "compile_s": 0.0, "run_s": total, "wall_s": total,
        "run_walls_s": walls, "s_per_run_gen": total / (runs * gens), "n_eval": n_eval,
        "final_feasible_frac": float(np.mean(feas)), "final_hv_median": float(np.median(hvs)),
        "loadavg": loadavg(),
    }


# ----------------------------------------------------------------------------- evaluation floor


def batched_evaluate(prob):
    """``ev(x (R, N, D), data) -> Population``: the optimiser's evaluation of a generation,
    ``vmap`` over runs of ``Problem.evaluate``, with the problem's data (the scenario) an
    argument as in the compiled loop (not a constant XLA could fold)."""
    import jax

    def ev(x, data):
        return jax.vmap(prob.evaluate, in_axes=(0, None))(x, data)

    return ev


def eval_floor(runs: int, gens: int, seed: int = 0, loop: bool = True,
               model: str = USER_MODEL) -> dict:
    """``evaluate`` alone on ``runs x POP x gens`` paths of ``model``: scan and loop of jitted
    calls."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem

    prob = UAVProblem(scenarios.get(SCENARIO, constraint_model=model))
    ev = batched_evaluate(prob)
    data = prob.data
    lo, hi = np.asarray(prob.lower), np.asarray(prob.upper)
    rng = np.random.default_rng(seed)
    x0 = jnp.asarray(lo + rng.random((runs, POP, lo.size)) * (hi - lo), jnp.float32)
    # A tiny shift per step: every step evaluates new paths, so XLA cannot hoist the work.
    dx = jnp.asarray(1e-4 * (hi - lo), jnp.float32)

    def total(pop):
        return sum(jnp.sum(a) for a in jax.tree_util.tree_leaves((pop.f, pop.g, pop.cv, pop.aux)))

    def scan_all(x0, dx, data):
        def body(acc, t):
            return acc + total(ev(x0 + t.astype(jnp.float32) * dx, data)), None

        return jax.lax.scan(body, jnp.float32(0), jnp.arange(gens))[0]

    t0 = time.perf_counter()
    scan_c = jax.jit(scan_all).lower(x0, dx, data).compile()
    scan_compile = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(scan_c(x0, dx, data))
    scan_s = time.perf_counter() - t0

    if not loop:
        return {"model": model, "paths": runs * POP * gens, "batch": [runs, POP], "steps": gens,
                "scan_compile_s": scan_compile, "scan_s": scan_s, "loop_s": None,
                "floor_s": scan_s, "loadavg": loadavg()}
    one = jax.jit(ev)
    xs = [x0, x0 + dx]
    jax.block_until_ready(one(xs[0], data))
    jax.block_until_ready(one(xs[1], data))
    t0 = time.perf_counter()
    outs = None
    for t in range(gens):
        outs = one(xs[t % 2], data)
    jax.block_until_ready(outs)
    loop_s = time.perf_counter() - t0
    return {"model": model, "paths": runs * POP * gens, "batch": [runs, POP], "steps": gens,
            "scan_compile_s": scan_compile, "scan_s": scan_s, "loop_s": loop_s,
            "floor_s": min(scan_s, loop_s), "loadavg": loadavg()}


# ----------------------------------------------------------------------------- workers


def worker_scale(pop: int, runs: int, gens: int, cap: int) -> None:
    """One scaling configuration; prints JSON lines as it goes (the parent may kill it)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    import uavjax
    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.engine import sorting

    def emit(**kw):
        print(json.dumps(kw), flush=True)

    # The model ``uavjax.optimize`` below runs by default, so that the evaluation and sort
    # columns are pieces of the generation beside them.
    prob = UAVProblem(scenarios.get(SCENARIO, constraint_model=USER_MODEL))
    lo, hi = np.asarray(prob.lower), np.asarray(prob.upper)
    rng = np.random.default_rng(0)
    ev = jax.jit(batched_evaluate(prob))
    data = prob.data

    # Evaluation alone of one generation's offspring (runs x pop paths).
    x = jnp.asarray(lo + rng.random((runs, pop, lo.size)) * (hi - lo), jnp.float32)
    jax.block_until_ready(ev(x, data))
    reps, t0 = 0, time.perf_counter()
    while reps < 3 or time.perf_counter() - t0 < 1.0:
        jax.block_until_ready(ev(x, data))
        reps += 1
    emit(event="eval", eval_s=(time.perf_counter() - t0) / reps)

    # The non-dominated sort alone on a pool of 2 pop random paths per run (the early,
    # mostly infeasible generations: every distinct CV is its own front), peeled until pop
    # members are ranked as the survival does. First 1 and 33 fronts, which give the cost of
    # the dominance matrix and of one front; the full sort only if its estimate fits the cap.
    xp = jnp.asarray(lo + rng.random((runs, 2 * pop, lo.size)) * (hi - lo), jnp.float32)
    pool = ev(xp, data)
    f, cv = pool.f, pool.cv

    def time_sort(n_stop):
        fn = jax.jit(jax.vmap(lambda a, c: sorting.nd_rank(a, c, n_stop=n_stop)))
        c = fn.lower(f, cv).compile()
        jax.block_until_ready(c(f, cv))
        best, spent = float("inf"), 0.0
        for _ in range(5):  # the fastest of up to 5 calls (sub-millisecond calls are noisy)
            t0 = time.perf_counter()
            ranks = np.asarray(jax.block_until_ready(c(f, cv)))
            dt = time.perf_counter() - t0
            best, spent = min(best, dt), spent + dt
            if spent > 0.5:
                break
        fronts = int(np.max(np.where(ranks < 2 * pop, ranks, -1))) + 1
        return best, fronts

    t1, n1 = time_sort(1)
    t33, n33 = time_sort(min(33, pop))
    per_front = max(t33 - t1, 0.0) / max(n33 - n1, 1)
    est = t1 + per_front * pop  # when every ranked member is its own front (the worst case)
    emit(event="sort_parts", sort_1front_s=t1, sort_per_front_s=per_front, sort_est_s=est)
    if est < 0.25 * cap:
        ts, fronts = time_sort(pop)
        emit(event="sort", sort_s=ts, sort_fronts=fronts)
    if est > 0.5 * cap:
        emit(event="skipped", reason=f"the sort alone would take about {est:.0f} s per "
             f"generation (estimated), more than half the {cap:.0f} s cap")
        # Still check that one generation compiles and what memory it would need.
        from uavjax.engine import registry
        from uavjax.engine.runner import run_keys

        alg = registry.build("ansga3-pps", prob, pop, gens)
        keys = run_keys(0, runs)
        t0 = time.perf_counter()
        state = jax.eval_shape(jax.vmap(alg.init, in_axes=(0, None)), keys, alg.data)
        step_c = jax.jit(jax.vmap(alg.step, in_axes=(0, 0, None))).lower(
            state, keys, alg.data).compile()
        ma = step_c.memory_analysis()
        emit(event="step_compiled", compile_s=time.perf_counter() - t0,
             temp_mb=None if ma is None else ma.temp_size_in_bytes / 2**20,
             argument_mb=None if ma is None else ma.argument_size_in_bytes / 2**20,
             output_mb=None if ma is None else ma.output_size_in_bytes / 2**20)
        return

    stamps = []

    def progress(done, total):
        now = time.perf_counter()
        stamps.append(now)
        emit(event="gen", done=done, t=now)

    t_start = time.perf_counter()
    emit(event="start", t=t_start)
    r = uavjax.optimize(SCENARIO, "ansga3-pps", pop_size=pop, generations=gens, runs=runs,
                        seed=0, hv_ref=None, progress=progress, constraint_model=USER_MODEL)
    gaps = np.diff(stamps) if len(stamps) > 1 else np.array([])
    emit(event="done", compile_s=r.compile_time, run_s=r.run_time,
         s_per_gen=r.run_time / gens,
         s_per_gen_gaps=float(np.median(gaps)) if gaps.size else None,
         final_feasible_frac=float(np.mean(r.cv <= 0)))


def worker_compile(runs: int, gens: int) -> None:
    """Compile (and run) one configuration with the CLI's persistent cache."""
    t0 = time.perf_counter()
    import uavjax
    import uavjax.provenance

    uavjax.provenance.enable_compilation_cache()
    t_import = time.perf_counter() - t0
    r = uavjax.optimize(SCENARIO, "ansga3-pps", pop_size=POP, generations=gens, runs=runs, seed=0,
                        constraint_model=USER_MODEL)
    print(json.dumps({"import_s": t_import, "compile_s": r.compile_time, "run_s": r.run_time,
                      "process_s": time.perf_counter() - t0}), flush=True)


def _hlo_ops(compiled) -> dict:
    """Instruction, while-loop, sort and fusion counts of a compiled program's optimised HLO."""
    text = compiled.as_text()
    opcodes = re.findall(r"^\s+\S+ = \S+ (\w[\w-]*)\(", text, flags=re.M)
    top = sorted(set(opcodes), key=opcodes.count, reverse=True)[:4]
    return {"ops": len(re.findall(r"^\s+\S+ = ", text, flags=re.M)),
            "while": text.count(" while("), "sort": text.count(" sort("),
            "fusion": text.count(" fusion("),
            "top": ", ".join(f"{op} {opcodes.count(op)}" for op in top)}


def _lower_compile(fn, *args) -> dict:
    """Seconds to trace and lower ``fn`` (to StableHLO) and to compile it (XLA), apart;
    ``fn`` is jitted unless it already is."""
    import jax

    t = time.perf_counter()
    lowered = (fn if hasattr(fn, "lower") else jax.jit(fn)).lower(*args)
    t_lower = time.perf_counter() - t
    t = time.perf_counter()
    compiled = lowered.compile()
    return {"lower_s": t_lower, "compile_s": time.perf_counter() - t, **_hlo_ops(compiled)}


def compile_breakdown(algorithm: str, runs: int, gens: int, chunk: int) -> dict:
    """Where a cold compile goes: the runner's two programs (``init`` and one chunk of
    ``advance``, as the CLI builds them, with the HV record and the progress callback) traced
    and lowered apart from XLA's compile, and for ansga3-pps the step's pieces of
    ``scripts/profile_step.py`` compiled one by one (30 runs vmapped, as in the sweep)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from uavjax.algorithms.uav import HV_REF
    from uavjax.api import as_problem, with_init
    from uavjax.engine import registry, runner

    prob = with_init(as_problem(SCENARIO, None), "seeded", POP)
    alg = registry.build(algorithm, prob, POP, gens)
    leaves, data_def = jax.tree_util.tree_flatten(alg.data)
    keys = runner.run_keys(0, runs)
    init_keys = jax.vmap(lambda k: jax.random.fold_in(k, 0x7FFFFFFF))(keys)
    init, advance = runner._sweep_functions(alg, gens, chunk, np.asarray(HV_REF, np.float32),
                                            data_def, True)
    out = {"algorithm": algorithm, "runs": runs, "chunk": chunk,
           "init": _lower_compile(init, init_keys, leaves)}
    state = jax.eval_shape(init, init_keys, leaves)
    out["advance"] = _lower_compile(advance, state, jnp.int32(0), keys, leaves, jnp.int32(0))
    if algorithm != "ansga3-pps":
        return out
    from profile_step import pieces  # noqa: PLC0415

    p = pieces(prob, POP, gens)
    h = jax.eval_shape(p["pps"], state)
    off_x = jax.eval_shape(p["offspring"], keys, state, h)
    pool, infeasible, order_cv, ideal = jax.eval_shape(
        p["pool_judge"], state, h, jax.eval_shape(p["evaluate"], off_x))
    idx = jax.eval_shape(p["select"], keys, pool, order_cv, infeasible, state.selection, ideal)
    fn = jax.eval_shape(p["take_norm"], pool, idx, ideal)[1]
    args = {"pps": (state,), "offspring": (keys, state, h), "evaluate": (off_x,),
            "pool_judge": (state, h, jax.eval_shape(p["evaluate"], off_x)),
            "select": (keys, pool, order_cv, infeasible, state.selection, ideal),
            "take_norm": (pool, idx, ideal), "adapt": (state.selection, fn)}
    out["pieces"] = {k: _lower_compile(p[k], *a) for k, a in args.items()}
    return out


def print_breakdown(rec: dict) -> None:
    print(f"{rec['algorithm']}, {rec['runs']} runs, chunk {rec['chunk']}, load {loadavg()}")
    rows = [("init", rec["init"]), ("advance", rec["advance"])]
    rows += [(f"  piece {k}", v) for k, v in rec.get("pieces", {}).items()]
    for name, r in rows:
        print(f"{name:22s} lower {r['lower_s']:6.2f} s  XLA {r['compile_s']:6.2f} s  "
              f"ops {r['ops']:6d}  while {r['while']:3d}  sort {r['sort']:2d}  "
              f"fusion {r['fusion']:4d}  ({r['top']})")


def _vmhwm_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("VmHWM"):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def run_worker(args: list[str], timeout: float, env: dict | None = None) -> dict:
    """Run a worker subprocess; collect its JSON lines, peak RSS and whether it finished."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=ROOT)
    events: list[dict] = []
    peak = [0.0]

    def read():
        for line in proc.stdout:
            line = line.strip()
            if line.startswith("{"):
                try:
                    events.append(json.loads(line))
                except json.JSONDecodeError:
                    pass

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    timed_out = False
    while proc.poll() is None:
        m = _vmhwm_mb(proc.pid)
        if m is not None:
            peak[0] = max(peak[0], m)
        if time.perf_counter() - t0 > timeout:
            timed_out = True
            proc.kill()
            break
        time.sleep(0.2)
    proc.wait()
    reader.join(timeout=5)
    err = proc.stderr.read() if proc.stderr else ""
    return {"events": events, "peak_rss_mb": round(peak[0], 1), "timed_out": timed_out,
            "returncode": proc.returncode, "wall_s": time.perf_counter() - t0,
            "stderr_tail": "" if proc.returncode == 0 else err[-2000:]}


# ----------------------------------------------------------------------------- sections


def scaling(cfg: dict) -> list[dict]:
    configs = [(p, 1) for p in cfg["pops"]] + [(POP, r) for r in cfg["runs_list"] if (POP, r) != (POP, 1) or POP not in cfg["pops"]]
    rows = []
    for pop, runs in configs:
        gens = cfg["scale_gens"].get((pop, runs), cfg["scale_gens_default"])
        log(f"scaling: pop {pop} runs {runs} ({gens} generations, cap {cfg['scale_timeout']} s)")
        out = run_worker(["scale", str(pop), str(runs), str(gens), str(int(cfg["scale_timeout"]))],
                         cfg["scale_timeout"])
        ev = {e["event"]: e for e in out["events"] if e["event"] != "gen"}
        stamps = [e["t"] for e in out["events"] if e["event"] == "gen"]
        row = {"pop": pop, "runs": runs, "generations": gens, "peak_rss_mb": out["peak_rss_mb"],
               "timed_out": out["timed_out"], "returncode": out["returncode"],
               "wall_s": out["wall_s"], "generations_done": len(stamps),
               "eval_s": ev.get("eval", {}).get("eval_s"),
               "sort_s": ev.get("sort", {}).get("sort_s"),
               "sort_fronts": ev.get("sort", {}).get("sort_fronts"),
               "sort_1front_s": ev.get("sort_parts", {}).get("sort_1front_s"),
               "sort_per_front_s": ev.get("sort_parts", {}).get("sort_per_front_s"),
               "sort_est_s": ev.get("sort_parts", {}).get("sort_est_s"),
               "loadavg": loadavg()}
        if "done" in ev:
            d = ev["done"]
            row.update(status="ok", compile_s=d["compile_s"], run_s=d["run_s"],
                       s_per_gen=d["s_per_gen"], s_per_gen_gaps=d["s_per_gen_gaps"])
        else:
            gaps = [b - a for a, b in zip(stamps, stamps[1:], strict=False)]
            status = ("skipped" if "skipped" in ev else "timed out" if out["timed_out"]
                      else f"failed (rc {out['returncode']})")
            row.update(status=status,
                       s_per_gen_gaps=statistics.median(gaps) if gaps else None,
                       s_per_gen=None, stderr_tail=out["stderr_tail"])
            if "skipped" in ev:
                row["note"] = ev["skipped"]["reason"]
                sc_ = ev.get("step_compiled")
                if sc_:
                    row["step_compiled"] = sc_
                    row["note"] += (f"; one generation's step alone compiled in {sc_['compile_s']:.1f} s, "
                                    f"XLA temporaries {_f(sc_['temp_mb'], '.0f')} MB")
            elif "start" in ev and not stamps:
                row["note"] = (f"no generation finished within {cfg['scale_timeout']} s "
                               f"(compile + init + first generation)")
        rows.append(row)
        log(f"  -> {row['status']}: s/gen {row['s_per_gen'] or row['s_per_gen_gaps']}, "
            f"eval {row['eval_s']}, sort {row['sort_s']}, peak {row['peak_rss_mb']} MB")
    return rows


def compile_cache(cfg: dict) -> dict:
    cache = tempfile.mkdtemp(prefix="uavjax-bench-cache-")
    env = dict(os.environ, UAVJAX_CACHE_DIR=cache)
    out = {"runs": cfg["runs"], "generations": cfg["compile_gens"], "cache_dir": "(temporary)"}
    try:
        for name in ("cold", "warm"):
            log(f"compile: {name} process")
            r = run_worker(["compile", str(cfg["runs"]), str(cfg["compile_gens"])], 600, env)
            res = next((e for e in r["events"] if "compile_s" in e), None)
            out[name] = res if res else {"error": r["stderr_tail"]}
            log(f"  -> {out[name]}")
    finally:
        shutil.rmtree(cache, ignore_errors=True)
    return out


def sweeps(cfg: dict, skip_pymoo: bool) -> tuple[list[dict], list[dict]]:
    """Rounds of interleaved [pymoo run, uavjax sweep] pairs, and the evaluation floor."""
    rows, floors = [], []
    for rep in range(cfg["reps"]):
        seed = cfg["seed"] + rep
        others = rep < cfg["reps_others"]
        plan = []
        if not skip_pymoo:
            plan.append(("pymoo", "nsga3", False, "paper"))
        plan += [("uavjax", "ansga3-pps", False, model) for model in MODELS]
        if others:
            plan.append(("uavjax", "nsga3", False, "paper"))
            if not skip_pymoo:
                plan.append(("pymoo", "nsga2", False, "paper"))
            plan.append(("uavjax", "nsga2", False, "paper"))
            plan.append(("uavjax", "ansga3-pps", True, USER_MODEL))
        for impl, alg, hv, model in plan:
            log(f"round {rep + 1}/{cfg['reps']}: {impl} {alg}, {model} model"
                f"{' (HV record on)' if hv else ''}")
            if impl == "pymoo":
                r = time_pymoo(alg, cfg["pymoo_runs"], cfg["pymoo_gens"], seed * 1000)
            else:
                r = time_uavjax(alg, cfg["runs"], cfg["gens"], seed, hv, model)
            r["round"] = rep
            rows.append(r)
            log(f"  -> {r['s_per_run_gen'] * 1e3:.3f} ms per run-generation "
                f"(run {r['run_s']:.1f} s, compile {r['compile_s']:.1f} s)")
        for model in MODELS:
            log(f"round {rep + 1}: evaluation floor, {model} model")
            fl = eval_floor(cfg["runs"], cfg["gens"], seed, loop=rep == 0, model=model)
            fl["round"] = rep
            floors.append(fl)
            log(f"  -> scan {fl['scan_s']:.2f} s, loop {_f(fl['loop_s'], '.2f')} s")
    return rows, floors


# ----------------------------------------------------------------------------- summary


def _median(xs):
    xs = [x for x in xs if x is not None]
    return statistics.median(xs) if xs else None


def summarise(rec: dict) -> dict:
    s: dict = {"sweeps": []}
    groups: dict = {}
    for r in rec.get("sweeps", []):
        # records written before the model was recorded say "?": it cannot be told afterwards
        key = (r["impl"], r["algorithm"], r.get("hv_record", False), r.get("model", "?"))
        groups.setdefault(key, []).append(r)
    for (impl, alg, hv, model), rs in groups.items():
        s["sweeps"].append({
            "impl": impl, "algorithm": alg, "hv_record": hv, "model": model, "reps": len(rs),
            "runs": rs[0]["runs"], "generations": rs[0]["generations"],
            "compile_s": [round(r["compile_s"], 2) for r in rs],
            "run_s_median": _median([r["run_s"] for r in rs]),
            "s_per_run_gen_median": _median([r["s_per_run_gen"] for r in rs]),
            "final_feasible_frac": _median([r["final_feasible_frac"] for r in rs]),
            "final_hv_median": _median([r["final_hv_median"] for r in rs]),
        })
    by = {(x["impl"], x["algorithm"], x["hv_record"], x["model"]): x for x in s["sweeps"]}
    ref = by.get(("pymoo", "nsga3", False, "paper"))
    if ref:
        for x in s["sweeps"]:
            x["speedup_vs_pymoo_nsga3"] = ref["s_per_run_gen_median"] / x["s_per_run_gen_median"]
    ref2 = by.get(("pymoo", "nsga2", False, "paper"))
    if ref2:
        for x in s["sweeps"]:
            x["speedup_vs_pymoo_nsga2"] = ref2["s_per_run_gen_median"] / x["s_per_run_gen_median"]
    s["floors"] = {}
    for model in MODELS:
        fl = [f for f in rec.get("floor", []) if f.get("model") == model]
        if not fl:
            continue
        floor = {"model": model, "paths": fl[0]["paths"],
                 "scan_s_median": _median([f["scan_s"] for f in fl]),
                 "loop_s_median": _median([f["loop_s"] for f in fl]), "reps": len(fl)}
        floor["floor_s"] = min(v for v in (floor["scan_s_median"], floor["loop_s_median"]) if v is not None)
        s["floors"][model] = floor
    for x in s["sweeps"]:
        if x["impl"] == "uavjax" and x["model"] in s["floors"]:
            x["overhead_vs_floor"] = x["run_s_median"] / s["floors"][x["model"]]["floor_s"]
    targets = {}
    main = by.get(("uavjax", "ansga3-pps", False, "paper"))
    if main and ref:
        v = main["speedup_vs_pymoo_nsga3"]
        targets["speedup >= 5x vs pymoo NSGA-III, per run-generation (both on the paper model)"] = {
            "value": round(v, 2), "met": v >= 5}
    for model in MODELS:
        x = by.get(("uavjax", "ansga3-pps", False, model))
        if x and "overhead_vs_floor" in x:
            v = x["overhead_vs_floor"]
            targets[f"30-run sweep <= 2.5x its evaluation floor ({model} model)"] = {
                "value": round(v, 2), "met": v <= 2.5}
    comp = [c for x in s["sweeps"] if x["impl"] == "uavjax" for c in x["compile_s"][:1]]
    sc = [r.get("compile_s") for r in rec.get("scaling", []) if r.get("compile_s") is not None]
    if comp or sc:
        v = max(comp + sc)
        targets["cold compile <= 8 s per algorithm (worst)"] = {"value": round(v, 2), "met": v <= 8}
    cc = rec.get("compile_cache", {})
    if "warm" in cc and "compile_s" in cc.get("warm", {}):
        v = cc["warm"]["compile_s"]
        targets["second invocation does not compile again (warm cache compile)"] = {
            "value": round(v, 2), "met": v < 0.2 * cc["cold"]["compile_s"]}
    s["targets"] = targets
    return s


def _f(x, spec=".3g"):
    return "-" if x is None else format(x, spec)


def markdown(rec: dict) -> str:
    m, s, c = rec["machine"], rec["summary"], rec["config"]
    L = [f"# uavjax benchmark: {rec['label']}", "",
         f"- command: `{rec['command']}`", f"- date: {rec['date']}, wall time {rec['wall_s']:.0f} s",
         f"- git commit: `{m['git_commit']}`{' (working tree had uncommitted changes)' if m['git_dirty'] else ''}",
         f"- jax {m['jax']}, jaxlib {m['jaxlib']}, numpy {m['numpy']}, pymoo {m['pymoo']}, python {m['python']}",
         f"- device: {m['device']} x{m['n_devices']}; CPU: {m['cpu']}, {m['nproc']} cores, {m['mem_total_gib']} GiB",
         f"- load average (1, 5, 15 min) at start {rec['loadavg_start']}, at end {rec['loadavg_end']}"
         " (the machine was shared: other processes ran during the measurement)",
         f"- scenario {SCENARIO}, population {POP}, seed {c['seed']}; each uavjax sweep runs the "
         "constraint model of its row and is divided by the evaluation floor of that model; pymoo "
         "runs the paper model; the compile processes and scaling curves run the "
         f"{USER_MODEL} model (the CLI's default)", ""]
    if s["sweeps"]:
        L += ["## Against pymoo", "",
              f"uavjax: {c['runs']} runs x {c['gens']} generations in one vmapped call; pymoo: "
              f"measured on {c['pymoo_runs']} run(s) x {c['pymoo_gens']} generations per round, "
              "run after run. Rounds interleave pymoo and uavjax; medians over the rounds. "
              "Run time excludes compile.", "",
              "| implementation | algorithm | model | HV record | rounds | runs x gens | compile (s) | run (s), median | ms per run-generation | vs pymoo NSGA-III | vs pymoo NSGA-II | run / eval floor | final feasible | final HV (median) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for x in s["sweeps"]:
            L.append(
                f"| {x['impl']} | {x['algorithm']} | {x['model']} | {'on' if x['hv_record'] else 'off'} | {x['reps']} | "
                f"{x['runs']} x {x['generations']} | {', '.join(f'{v:.1f}' for v in x['compile_s'])} | "
                f"{x['run_s_median']:.2f} | {x['s_per_run_gen_median'] * 1e3:.3f} | "
                f"{_f(x.get('speedup_vs_pymoo_nsga3'), '.2f')}x | {_f(x.get('speedup_vs_pymoo_nsga2'), '.2f')}x | "
                f"{_f(x.get('overhead_vs_floor'), '.2f')} | {x['final_feasible_frac']:.2f} | {x['final_hv_median']:.4f} |")
        L += ["", "uavjax compile times are per round: the first compiles, later rounds reuse "
              "the compiled sweep (the runner's in-process cache, or the persistent cache "
              "enabled for this process in a temporary folder).", ""]
    if s.get("floors"):
        L += ["## Against the evaluation floor", ""]
        for f in s["floors"].values():
            L += [f"{f['model'].capitalize()} model: `evaluate` alone (the optimiser's "
                  f"`vmap(vmap(UAVProblem.evaluate))`) on {f['paths']:,} paths ({c['runs']} x {POP} "
                  f"per step x {c['gens']} steps; the sweep evaluates these plus its initial "
                  f"{c['runs']} x {POP}): `lax.scan` {f['scan_s_median']:.2f} s (median of "
                  f"{f['reps']}), loop of jitted calls {_f(f['loop_s_median'], '.2f')} s (once); "
                  f"floor = {f['floor_s']:.2f} s.", ""]
        L += ["The ratio run / floor of each sweep (to the floor of its own model) is in the "
              "table above.", ""]
    if s["targets"]:
        L += ["## Targets", "", "| target | measured | met |", "|---|---|---|"]
        for k, v in s["targets"].items():
            L.append(f"| {k} | {v['value']} | {'yes' if v['met'] else 'no'} |")
        L.append("")
    cc = rec.get("compile_cache")
    if cc:
        L += ["## Compile time and the persistent cache", "",
              f"`ansga3-pps`, {cc['runs']} runs x {POP}, {cc['generations']} generations (the scan "
              "length is part of the compiled program), each in a fresh process through "
              "`uavjax.provenance.enable_compilation_cache` with `UAVJAX_CACHE_DIR` in a temporary folder.", "",
              "| process | compile (s) | import (s) | whole process (s) |", "|---|---|---|---|"]
        for name in ("cold", "warm"):
            v = cc.get(name, {})
            L.append(f"| {name} cache | {_f(v.get('compile_s'), '.2f')} | {_f(v.get('import_s'), '.2f')} | {_f(v.get('process_s'), '.2f')} |")
        L.append("")
    sc = rec.get("scaling")
    if sc:
        L += ["## Scaling (ANSGA-III-PPS, scenario 3)", "",
              "Each configuration in its own process; time per generation = run time / "
              "generations (compile excluded; includes the initial population's evaluation), or, "
              "for a configuration stopped at the cap, the median gap between generations it "
              "finished. `eval` = evaluating one generation's offspring alone; `sort` = "
              "`nd_rank` alone on a pool of 2N random paths (the early, mostly infeasible "
              "generations), peeled until N are ranked; peak RSS from `VmHWM` of the process "
              f"(cap {c['scale_timeout']} s per configuration).", "",
              "| pop | runs | gens | status | compile (s) | s / gen | us / member-gen | eval (s) | sort (s) | sort: matrix + 1 front (s) | sort: per front (ms) | fronts peeled | peak RSS (MB) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
        notes = []
        for r in sc:
            spg = r.get("s_per_gen") or r.get("s_per_gen_gaps")
            per_member = None if spg is None else 1e6 * spg / (r["pop"] * r["runs"])
            status = r["status"] + (f" ({r['generations_done']} gens done)" if r["status"] != "ok" else "")
            sort = _f(r.get("sort_s"), ".3g") if r.get("sort_s") is not None else (
                f"~{r['sort_est_s']:.3g} (est.)" if r.get("sort_est_s") is not None else "-")
            pf = None if r.get("sort_per_front_s") is None else 1e3 * r["sort_per_front_s"]
            L.append(f"| {r['pop']} | {r['runs']} | {r['generations']} | {status} | {_f(r.get('compile_s'), '.1f')} | "
                     f"{_f(spg, '.4g')} | {_f(per_member, '.1f')} | {_f(r.get('eval_s'), '.3g')} | "
                     f"{sort} | {_f(r.get('sort_1front_s'), '.3g')} | {_f(pf, '.3g')} | "
                     f"{_f(r.get('sort_fronts'), 'd')} | {r['peak_rss_mb']:.0f} |")
            if r.get("note"):
                notes.append(f"- pop {r['pop']}, runs {r['runs']}: {r['note']}.")
        L += ["", *notes, "", "`sort (est.)` = matrix + 1 front + N x per-front time (every ranked "
              "member its own front), an estimate from the two partial sorts, not a measurement.", ""]
    return "\n".join(L)


def plot(rec: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sc = rec.get("scaling") or []
    fig, axes = plt.subplots(2, 2, figsize=(10, 8))
    series = [("pop", [r for r in sc if r["runs"] == 1], "population (1 run)"),
              ("runs", [r for r in sc if r["pop"] == POP], f"runs (population {POP})")]
    for col, (key, rows, label) in enumerate(series):
        rows = sorted(rows, key=lambda r: r[key])
        if not rows:
            continue
        xs = [r[key] for r in rows]
        t = [r.get("s_per_gen") or r.get("s_per_gen_gaps") for r in rows]
        ax = axes[0, col]
        for ys, lab, st in ((t, "whole generation", "o-"),
                            ([r.get("eval_s") for r in rows], "evaluation alone", "s--"),
                            ([r.get("sort_s") for r in rows], "ND sort alone (2N pool)", "^:"),
                            ([None if r.get("sort_s") else r.get("sort_est_s") for r in rows],
                             "ND sort alone, estimated", "v:")):
            pts = [(x, y) for x, y in zip(xs, ys, strict=True) if y]
            if pts:
                ax.loglog(*zip(*pts, strict=True), st, label=lab)
        x0, y0 = xs[0], next((y for y in t if y), None)
        if y0:
            for k, lab, ls in ((1, "O(n)", "-"), (2, "O(n^2)", "-."), (3, "O(n^3)", ":")):
                if k == 3 and key != "pop":
                    continue
                ax.loglog(xs, [y0 * (x / x0) ** k for x in xs], color="grey", lw=0.6, ls=ls,
                          label=lab)
        for r in rows:
            if r["status"] != "ok":
                ax.annotate(r["status"], (r[key], (r.get("s_per_gen_gaps") or r.get("sort_s") or y0 or 1)),
                            fontsize=7, color="red")
        ax.set_xlabel(label)
        ax.set_ylabel("seconds per generation")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        ax2 = axes[1, col]
        ax2.semilogx(xs, [r["peak_rss_mb"] for r in rows], "o-")
        ax2.set_xlabel(label)
        ax2.set_ylabel("peak RSS of the process (MB)")
        ax2.grid(True, which="both", alpha=0.3)
        for a_ in (ax, ax2):
            a_.set_xticks(xs, [str(x) for x in xs])
            a_.minorticks_off()
    fig.suptitle(f"uavjax ANSGA-III-PPS scaling, {SCENARIO}, {rec['label']} ({rec['machine']['device']})")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ----------------------------------------------------------------------------- main


def config(a) -> dict:
    if a.reduced:
        # The full 30-run batch and population, 100 generations instead of 500 (the PPS
        # schedule scales with the run length, so push and pull stages keep their shares),
        # pymoo on as many generations; no scaling curves.
        return {"runs": 30, "gens": 100, "reps": a.reps or 2, "reps_others": a.reps_others or 0,
                "pymoo_runs": a.pymoo_runs, "pymoo_gens": 100, "seed": a.seed,
                "pops": [], "runs_list": [], "scale_gens_default": 10, "scale_gens": {},
                "scale_timeout": a.scale_timeout, "compile_gens": 10}
    if a.quick:
        return {"runs": 4, "gens": 20, "reps": a.reps or 2, "reps_others": a.reps_others or 1,
                "pymoo_runs": 1, "pymoo_gens": 20, "seed": a.seed,
                "pops": [100, 400], "runs_list": [1, 8], "scale_gens_default": 5, "scale_gens": {},
                "scale_timeout": 120, "compile_gens": 5}
    return {"runs": 30, "gens": 500, "reps": a.reps or 3, "reps_others": a.reps_others or 1,
            "pymoo_runs": a.pymoo_runs, "pymoo_gens": 500, "seed": a.seed,
            "pops": [100, 400, 1600, 6400], "runs_list": [1, 8, 30, 128, 512],
            "scale_gens_default": 10, "scale_gens": {(1600, 1): 5, (6400, 1): 2},
            "scale_timeout": a.scale_timeout, "compile_gens": 10}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: small sizes (a few minutes)")
    ap.add_argument("--reduced", action="store_true",
                    help="30 runs x 100 generations, pymoo 100 generations, no scaling (~10 min)")
    ap.add_argument("--skip-pymoo", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--skip-compile", action="store_true", help="skip the cold/warm cache processes")
    ap.add_argument("--skip-sweeps", action="store_true", help="skip the pymoo / uavjax sweeps and the floor")
    ap.add_argument("--reps", type=int, default=None, help="rounds of pymoo NSGA-III + uavjax ansga3-pps (default 3)")
    ap.add_argument("--reps-others", type=int, default=None,
                    help="of those rounds, how many also run nsga3, nsga2, pymoo NSGA-II and ansga3-pps with the HV record (default 1)")
    ap.add_argument("--pymoo-runs", type=int, default=1, help="pymoo runs per round (sequential)")
    ap.add_argument("--scale-timeout", type=float, default=240.0, help="seconds per scaling configuration")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--label", default=None)
    ap.add_argument("--compile-breakdown", default=None, metavar="ALGORITHM",
                    help="only: trace/lower vs XLA compile of the runner's programs and the "
                         "step's pieces, with HLO op counts (no persistent cache)")
    ap.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.compile_breakdown:
        print_breakdown(compile_breakdown(a.compile_breakdown, 30, 500, 50))
        return
    if a.worker:
        kind, *vals = a.worker
        if kind == "scale":
            worker_scale(*(int(v) for v in vals))
        elif kind == "compile":
            worker_compile(*(int(v) for v in vals))
        return

    t_wall = time.perf_counter()
    cfg = config(a)
    label = a.label or default_label() + ("-quick" if a.quick else "-reduced" if a.reduced else "")
    out = a.out or (os.path.join(tempfile.gettempdir(), "uavjax-bench-quick") if a.quick
                    else os.path.join(ROOT, "results", "bench"))
    os.makedirs(out, exist_ok=True)
    rec = {"label": label, "command": " ".join(["python", os.path.relpath(__file__, ROOT), *sys.argv[1:]]),
           "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
           "loadavg_start": loadavg(), "machine": machine_info(),
           "config": {k: (v if k != "scale_gens" else {f"{p}x{r}": g for (p, r), g in v.items()})
                      for k, v in cfg.items()}}
    log(f"{label}: {rec['machine']['device']}, jax {rec['machine']['jax']}, commit {rec['machine']['git_commit'][:10]}")

    def save():
        rec["loadavg_end"] = loadavg()
        rec["wall_s"] = time.perf_counter() - t_wall
        rec["summary"] = summarise(rec)
        with open(os.path.join(out, f"{label}.json"), "w") as fh:
            json.dump(rec, fh, indent=2, default=str)
        with open(os.path.join(out, f"{label}.md"), "w") as fh:
            fh.write(markdown(rec))

    if not a.skip_sweeps:
        # Later rounds load their executables from a persistent cache (compile reported apart).
        cache = tempfile.mkdtemp(prefix="uavjax-bench-main-cache-")
        os.environ["UAVJAX_CACHE_DIR"] = cache
        import uavjax.provenance

        uavjax.provenance.enable_compilation_cache()
        rec["sweeps"], rec["floor"] = sweeps(cfg, a.skip_pymoo)
        save()
    if not a.skip_compile:
        rec["compile_cache"] = compile_cache(cfg)
        save()
    if not a.skip_scaling:
        rec["scaling"] = scaling(cfg)
        save()
        plot(rec, os.path.join(out, f"{label}-scaling.png"))
    save()
    log(f"wrote {out}/{label}.json, .md{', -scaling.png' if not a.skip_scaling else ''} "
        f"in {rec['wall_s']:.0f} s")
    print(markdown(rec))


if __name__ == "__main__":
    main()
