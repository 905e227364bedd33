"""Pieces shared by several test modules."""

from __future__ import annotations

import jax
import numpy as np
from scipy.spatial.distance import cdist

from uavjax import terrain


def scan_runner(alg, gens):
    """One run of ``alg`` as a plain ``lax.scan`` (keys split from the run key), returning the
    final population and the per-generation records: the algorithm alone, without the
    engine's runner."""

    def one(key):
        s = alg.init(key, alg.data)

        def body(s, k):
            s = alg.step(s, k, alg.data)
            return s, alg.record(s)

        s, rec = jax.lax.scan(body, s, jax.random.split(key, gens))
        return alg.population(s), rec

    return one


def igd(F, front):
    """Mean distance from each front point to its nearest member of ``F`` (inf if empty)."""
    return cdist(front, F).min(axis=1).mean() if len(F) else np.inf


def clear_altitudes(sc, xy, extra):
    """Altitude of each free waypoint ``xy[j]``: ``extra`` above the highest ground of the two
    segments meeting there (densely sampled), plus 1.5 on the launch leg's end, capped at 4."""
    n = len(xy)
    z = np.zeros(n)
    tt = np.linspace(0, 1, 200)[:, None]
    for j in range(1, n - 1):
        pts = np.concatenate([xy[j - 1] + tt * (xy[j] - xy[j - 1]), xy[j] + tt * (xy[j + 1] - xy[j])])
        ground = np.asarray(terrain.height(pts[:, 0], pts[:, 1], sc.terrain))
        z[j] = (1.5 if j == 1 else 0.0) + float(ground.max()) + extra
    return np.minimum(z, 4.0)
