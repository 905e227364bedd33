"""Time the pieces of one ANSGA-III-PPS generation on scenario3 (30 runs, N = 100), vmapped.

    python scripts/profile_step.py [--runs 30]

Prints milliseconds per generation for: evaluating 100 offspring paths per run, the paper's
offspring generation, the non-dominated sort of the 200-member pool, NSGA-III selection, the
adaptive reference-point update, the per-generation HV record, and the whole step.
"""

import argparse
import time

import jax
import jax.numpy as jnp

from uavjax import metrics, scenarios
from uavjax.algorithms.uav import UAVProblem
from uavjax.engine import refpoints, registry, sorting, survival
from uavjax.engine.runner import run_keys


def timeit(fn, *args, reps=20):
    out = fn(*args)
    jax.block_until_ready(out)
    t = time.perf_counter()
    for _ in range(reps):
        out = fn(*args)
    jax.block_until_ready(out)
    return 1e3 * (time.perf_counter() - t) / reps


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--scenario", default="scenario3")
    args = ap.parse_args()
    prob = UAVProblem(scenarios.get(args.scenario))
    alg = registry.build("ansga3-pps", prob, 100, 500)
    keys = run_keys(0, args.runs)
    data = alg.data
    state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(keys, data)
    # advance a little so that the state is typical (pull stage not needed for timing)
    step = jax.jit(jax.vmap(alg.step, in_axes=(0, 0, None)))
    for i in range(30):
        state = step(state, keys + i, data)
    pop = state.pop
    pool_f = jnp.concatenate([pop.f, pop.f + 0.01], axis=1)
    pool_cv = jnp.concatenate([pop.cv, pop.cv], axis=1)
    results = {}
    results["evaluate 100 paths/run"] = timeit(
        jax.jit(jax.vmap(prob.evaluate, in_axes=(0, None))), pop.x, data)
    from uavjax.algorithms import uav_variation as uv

    off = jax.jit(jax.vmap(lambda k, p, d: uv.uav_offspring(k, p, jnp.bool_(False), d, uv.PMParams()),
                           in_axes=(0, 0, None)))
    results["offspring (crossover + mutation)"] = timeit(off, keys, pop, data)
    results["nd_rank 200"] = timeit(jax.jit(jax.vmap(sorting.nd_rank)), pool_f, pool_cv)
    sel = jax.jit(jax.vmap(lambda k, f, c, r: survival.nsga3_select(k, f, c, c > 0, 100, r, None)))
    results["nsga3_select 200->100"] = timeit(sel, keys, pool_f, pool_cv, state.selection)
    pts, gap = refpoints.das_dennis(100, 2)
    fn = jax.vmap(lambda f: refpoints.normalise(f, jnp.ones(f.shape[0], bool), jnp.min(f, 0)))(pop.f)
    ad = jax.jit(jax.vmap(lambda r, f: refpoints.adapt(r, f, gap, pts.shape[0])))
    results["adapt refs"] = timeit(ad, state.selection, fn)
    hv = jax.jit(jax.vmap(lambda f, c: metrics.platemo_hv(f, c, jnp.array([3.5, 3.5]))))
    results["record HV"] = timeit(hv, pop.f, pop.cv)
    results["whole step"] = timeit(step, state, keys, data)
    for k, v in results.items():
        print(f"{k:36s} {v:8.2f} ms")


if __name__ == "__main__":
    main()
