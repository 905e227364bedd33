"""Pieces shared by several test modules."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.spatial.distance import cdist

from uavjax import terrain
from uavjax.engine.core import Problem

_THRESHOLDS = Path(__file__).resolve().parents[1] / "results" / "thresholds" / "thresholds.json"


def convergence_limit(test_id: str) -> float:
    """The IGD limit of a convergence test, as measured by ``scripts/thresholds.py``: twice the
    median of the nearest pymoo algorithm on the same budget (results/thresholds/thresholds.md
    lists each limit beside our own numbers and what an optimiser without progress scores)."""
    with open(_THRESHOLDS) as fh:
        return float(json.load(fh)["cases"][test_id]["limit"])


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


def ctp1(n_var=5):
    """CTP1 with two constraints as in pymoo (a, b from its recursion)."""
    a, b = np.zeros(3), np.zeros(3)
    a[0] = b[0] = 1.0
    step = alpha = 1 / 3
    for j in range(2):
        beta = a[j] * np.exp(-b[j] * alpha)
        a[j + 1] = (a[j] + beta) / 2
        b[j + 1] = -1 / alpha * np.log(beta / a[j + 1])
        alpha += step
    a, b = a[1:], b[1:]
    aj, bj = jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)

    def evaluate(x):
        g = 1.0 + jnp.sum(x[1:])
        f1 = x[0]
        f2 = g * jnp.exp(-f1 / g)
        return jnp.stack([f1, f2]), aj * jnp.exp(-bj * f1) - f2

    f1 = np.linspace(0, 1, 1000)
    front = np.stack([f1, np.maximum(np.exp(-f1), np.max(a[:, None] * np.exp(-b[:, None] * f1), 0))], 1)
    return Problem(evaluate, np.zeros(n_var), np.ones(n_var), name="ctp1"), front
