"""One generation of an algorithm, a baseline commit's package against the working tree's, in
one process, interleaved (the ratio is what a shared, noisy machine can measure).

    python scripts/compare_step.py --baseline COMMIT [--algorithm ansga3-pps] [--runs 30]
        [--warm 30] [--reps 20] [--scenario scenario3] [--model paper|safe] [--offspring]

Both packages are imported into this process one after the other (the baseline exported with
``git archive``); each advances its own 30-run state by ``--warm`` generations, then the two
steps are timed alternately. Prints each version's cold compile of the step (lowering
included; the persistent cache is not enabled here), the minimum and median per version and
the median of the per-repetition ratios baseline / working tree.

``--offspring`` also times the UAV algorithms' offspring alone (crossover + preference-point
mutation, as the step calls it, the problem's data an argument), on the same state, with its
own cold compile, and checks that both versions' offspring are equal bit for bit. ``--model``
picks the scenario's constraint model (default: the scenario's own); ``--scenario`` is a built-in name or a ``.toml`` scenario file.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time

import jax
import numpy as np
from baseline_tree import export_package

ROOT = __file__.rsplit("/scripts/", 1)[0]


def _compiled(fn, args):
    t = time.perf_counter()
    out = fn.lower(*args).compile()
    return out, time.perf_counter() - t


def load(path: str, args) -> dict:
    for m in [m for m in sys.modules if m == "uavjax" or m.startswith("uavjax.")]:
        del sys.modules[m]
    sys.path.insert(0, path)
    try:
        import uavjax
        from uavjax import scenarios
        from uavjax.algorithms import uav
        from uavjax.algorithms import uav_variation as uv
        from uavjax.algorithms.uav import UAVProblem
        from uavjax.engine import registry
        from uavjax.engine.core import VariationContext
        from uavjax.engine.runner import run_keys
    finally:
        sys.path.pop(0)
    if args.scenario.endswith(".toml"):  # a scenario file, under its own model unless told
        sc = scenarios.load(args.scenario)
        sc = sc.replace(constraint_model=args.model) if args.model else sc
    else:
        sc = scenarios.get(args.scenario, args.model) if args.model else scenarios.get(args.scenario)
    prob = UAVProblem(sc)
    alg = registry.build(args.algorithm, prob, 100, 500)
    keys = run_keys(0, args.runs)
    out = {"file": uavjax.__file__}
    if hasattr(alg, "data"):  # the problem's data is an argument of init and step
        data = alg.data
        step_d, out["compile step"] = _compiled(
            jax.jit(jax.vmap(alg.step, in_axes=(0, 0, None))),
            (jax.eval_shape(jax.vmap(alg.init, in_axes=(0, None)), keys, data), keys, data))
        state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(keys, data)

        def step(state, keys):
            return step_d(state, keys, data)
    else:  # a package from before that change
        step = jax.jit(jax.vmap(alg.step))
        state = jax.jit(jax.vmap(alg.init))(keys)
    for i in range(args.warm):
        state = step(state, jax.vmap(lambda k, i=i: jax.random.fold_in(k, i))(keys))
    jax.block_until_ready(step(state, keys))
    out["step"] = (step, (state, keys))
    if args.offspring:
        handler = uav._table3_pps(500, {})
        variation = uav._pm_variation(uv.PMParams(local_rate=uav.LOCAL_RATE))

        def offspring(key, state, data):
            # as the step: its key split, the PPS update, the push flag, the clip
            k_var, _ = jax.random.split(key)
            h = handler.update(state.handler, state.pop)
            ctx = VariationContext(t=state.t, push=handler.stage(h)[0], data=data)
            return prob.clip(variation(k_var, state.pop, ctx))

        a = (keys, state, alg.data)
        off, out["compile offspring"] = _compiled(jax.jit(jax.vmap(offspring, (0, 0, None))), a)
        out["offspring"] = (off, a)
        out["offspring out"] = np.asarray(off(*a))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", required=True)
    ap.add_argument("--algorithm", default="ansga3-pps")
    ap.add_argument("--scenario", default="scenario3")
    ap.add_argument("--model", choices=("paper", "safe"), default=None)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--warm", type=int, default=30)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--offspring", action="store_true")
    args = ap.parse_args()
    print(f"jax {jax.__version__}, jaxlib {jax.lib.__version__}, {jax.devices()[0]}, load "
          f"average {' '.join(open('/proc/loadavg').read().split()[:3])}")
    versions = {}
    with tempfile.TemporaryDirectory() as tmp:
        export_package(args.baseline, tmp, ROOT, "compare_step")
        for name, path in (("baseline", tmp), ("working tree", ROOT)):
            versions[name] = load(path, args)
            v = versions[name]
            print(f"{name}: {v['file']}; cold compile: " + ", ".join(
                f"{k[8:]} {v[k]:.1f} s" for k in v if k.startswith("compile ")))
        pieces = ["step"] + (["offspring"] if args.offspring else [])
        if args.offspring:
            same = np.array_equal(versions["baseline"]["offspring out"],
                                  versions["working tree"]["offspring out"])
            print(f"offspring bit-identical: {same}")
        times = {(k, p): [] for k in versions for p in pieces}
        for _ in range(args.reps):
            for p in pieces:
                for k, v in versions.items():
                    fn, a = v[p]
                    t = time.perf_counter()
                    jax.block_until_ready(fn(*a))
                    times[k, p].append(1e3 * (time.perf_counter() - t))
    for (k, p), v in times.items():
        print(f"{p:10s} {k:14s} min {min(v):8.1f} ms   median {statistics.median(v):8.1f} ms")
    for p in pieces:
        ratios = [a / b for a, b in zip(times["baseline", p], times["working tree", p],
                                        strict=True)]
        print(f"{args.algorithm} {p}, {args.scenario} {args.model or ''}, {args.runs} runs, "
              f"after {args.warm} generations: baseline / working tree = "
              f"{statistics.median(ratios):.2f} (median of {args.reps} per-rep ratios)")
    print(f"load average {' '.join(open('/proc/loadavg').read().split()[:3])}")


if __name__ == "__main__":
    main()
