"""Speed of the certified safe model's kernel against the previous safe model (margin-free,
one fewer sample per segment), interleaved in one process.

    python scripts/bench_safe_model.py --old-tree /path/to/checkout/of/c258da6

Prints paths per second of each and their ratio, per scenario (3000 random paths, the
population of a 30-run sweep); writes nothing."""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from uavjax import problem, scenarios


def _old_evaluate(tree: str):
    spec = importlib.util.spec_from_file_location("old_problem", f"{tree}/uavjax/problem.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["old_problem"] = mod
    spec.loader.exec_module(mod)
    return mod.evaluate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--old-tree", required=True)
    ap.add_argument("--paths", type=int, default=3000)
    ap.add_argument("--reps", type=int, default=20)
    a = ap.parse_args()
    old = jax.jit(_old_evaluate(a.old_tree))
    new = jax.jit(problem.evaluate)
    rng = np.random.default_rng(0)
    maps = {n: scenarios.get(n, "safe") for n in ("scenario1", "scenario3")}
    maps["jacksboro"] = scenarios.load(Path(__file__).resolve().parents[1] / "examples" / "jacksboro.toml")
    for name, sc in maps.items():
        lo, hi = np.asarray(sc.lower), np.asarray(sc.upper)
        p = np.concatenate([np.repeat(np.asarray(sc.start)[None, None], a.paths, 0),
                            rng.uniform(lo, hi, (a.paths, sc.n_waypoints - 2, 3)),
                            np.repeat(np.asarray(sc.end)[None, None], a.paths, 0)], axis=1)
        p = jnp.asarray(p, jnp.float32)
        for f in (old, new):
            jax.block_until_ready(f(p, sc))
        times = {"old": [], "new": []}
        for _ in range(a.reps):
            for k, f in (("old", old), ("new", new)):
                t = time.perf_counter()
                jax.block_until_ready(f(p, sc))
                times[k].append(time.perf_counter() - t)
        mo, mn = np.median(times["old"]), np.median(times["new"])
        print(f"{name}: old safe {a.paths / mo:,.0f} paths/s, certified safe {a.paths / mn:,.0f} "
              f"paths/s, time ratio new/old {mn / mo:.2f} (jax {jax.__version__})")


if __name__ == "__main__":
    main()
