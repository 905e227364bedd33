"""What the terrain kernel costs per point, by the length of the array's last axis.

    python scripts/bench_layout.py [--scenario scenario3] [--rows 3000] [--reps 15]

Evaluates ``uavjax.terrain.height`` on random points in arrays ``(rows, 19, m)`` for several
``m`` (the safe model samples each of a path's 19 segments at 21 points; the segment altitude
rule of the mutation evaluates 40 points per draw), and on the same points laid out flat.
Prints nanoseconds per point (minimum and median over ``--reps`` calls, the layouts
alternating) and whether each layout's heights equal the flat layout's bit for bit. On XLA's
CPU backend an elementwise kernel is one loop nest over the array's shape, vectorised along
the last axis; a last axis that is not a multiple of the vector width leaves a remainder of
each row to scalar code (docs/bench.md, "Ninth round").
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np


def main() -> None:
    from uavjax import scenarios
    from uavjax.terrain import height

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="scenario3")
    ap.add_argument("--rows", type=int, default=3000)
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--minor", default="16,20,21,24,32,40,42,48,64")
    args = ap.parse_args()

    terrain = scenarios.get(args.scenario).terrain
    f = jax.jit(height)
    rng = np.random.default_rng(0)
    cases = {}
    for m in (int(v) for v in args.minor.split(",")):
        pts = rng.uniform(0.0, 300.0, size=(2, args.rows, 19, m)).astype(np.float32)
        cases[f"({args.rows}, 19, {m})"] = (jax.numpy.asarray(pts[0]), jax.numpy.asarray(pts[1]))
        cases[f"  flat {args.rows * 19 * m}"] = (jax.numpy.asarray(pts[0].reshape(-1)),
                                                 jax.numpy.asarray(pts[1].reshape(-1)))
    out = {k: np.asarray(f(x, y, terrain)) for k, (x, y) in cases.items()}
    times = {k: [] for k in cases}
    for _ in range(args.reps):
        for k, (x, y) in cases.items():
            t0 = time.perf_counter()
            f(x, y, terrain).block_until_ready()
            times[k].append((time.perf_counter() - t0) / x.size * 1e9)
    names = list(cases)
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, {args.rows} x 19 x m points")
    print(f"{'layout':>20s}  {'min ns/pt':>9s}  {'median':>7s}  same bits as flat")
    for shaped, flat in zip(names[::2], names[1::2], strict=True):
        same = np.array_equal(out[shaped].reshape(-1), out[flat])
        for k in (shaped, flat):
            print(f"{k:>20s}  {min(times[k]):9.2f}  {np.median(times[k]):7.2f}"
                  + (f"  {same}" if k == shaped else ""))


if __name__ == "__main__":
    main()
