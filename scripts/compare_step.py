"""One generation of an algorithm, a baseline commit's package against the working tree's, in
one process, interleaved (the ratio is what a shared, noisy machine can measure).

    python scripts/compare_step.py --baseline COMMIT [--algorithm ansga3-pps] [--runs 30]
        [--warm 30] [--reps 20] [--scenario scenario3]

Both packages are imported into this process one after the other (the baseline exported with
``git archive``); each advances its own 30-run state by ``--warm`` generations, then the two
steps are timed alternately. Prints the minimum and median per version and the median of the
per-repetition ratios baseline / working tree.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time

import jax
from baseline_tree import export_package

ROOT = __file__.rsplit("/scripts/", 1)[0]


def load(path: str, scenario: str, algorithm: str, runs: int, warm: int):
    for m in [m for m in sys.modules if m == "uavjax" or m.startswith("uavjax.")]:
        del sys.modules[m]
    sys.path.insert(0, path)
    try:
        import uavjax
        from uavjax import scenarios
        from uavjax.algorithms.uav import UAVProblem
        from uavjax.engine import registry
        from uavjax.engine.runner import run_keys
    finally:
        sys.path.pop(0)
    prob = UAVProblem(scenarios.get(scenario))
    alg = registry.build(algorithm, prob, 100, 500)
    keys = run_keys(0, runs)
    if hasattr(alg, "data"):  # the problem's data is an argument of init and step
        data = alg.data
        step_d = jax.jit(jax.vmap(alg.step, in_axes=(0, 0, None)))
        state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(keys, data)

        def step(state, keys):
            return step_d(state, keys, data)
    else:  # a package from before that change
        step = jax.jit(jax.vmap(alg.step))
        state = jax.jit(jax.vmap(alg.init))(keys)
    for i in range(warm):
        state = step(state, jax.vmap(lambda k, i=i: jax.random.fold_in(k, i))(keys))
    jax.block_until_ready(step(state, keys))
    return uavjax.__file__, step, state, keys


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", required=True)
    ap.add_argument("--algorithm", default="ansga3-pps")
    ap.add_argument("--scenario", default="scenario3")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--warm", type=int, default=30)
    ap.add_argument("--reps", type=int, default=20)
    args = ap.parse_args()
    print(f"jax {jax.__version__}, jaxlib {jax.lib.__version__}, {jax.devices()[0]}")
    versions = {}
    with tempfile.TemporaryDirectory() as tmp:
        export_package(args.baseline, tmp, ROOT, "compare_step")
        for name, path in (("baseline", tmp), ("working tree", ROOT)):
            versions[name] = load(path, args.scenario, args.algorithm, args.runs, args.warm)
            print(f"{name}: {versions[name][0]}")
        times = {k: [] for k in versions}
        for _ in range(args.reps):
            for k, (_, step, state, keys) in versions.items():
                t = time.perf_counter()
                jax.block_until_ready(step(state, keys))
                times[k].append(1e3 * (time.perf_counter() - t))
    for k, v in times.items():
        print(f"{k:14s} min {min(v):8.1f} ms   median {statistics.median(v):8.1f} ms")
    ratios = [a / b for a, b in zip(times["baseline"], times["working tree"], strict=True)]
    print(f"{args.algorithm}, {args.runs} runs, after {args.warm} generations: baseline / "
          f"working tree = {statistics.median(ratios):.2f} (median of {args.reps} per-rep ratios)")


if __name__ == "__main__":
    main()
