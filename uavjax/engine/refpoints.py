"""NSGA-III reference points: Das-Dennis sets, normalisation, association, niche counts and the
adaptive reference points of A-NSGA-III, all fixed-shape and jittable.

Sources: Deb & Jain, "An evolutionary many-objective optimization algorithm using
reference-point-based nondominated sorting approach, part I", IEEE TEVC 18(4), 2014 (NSGA-III);
Jain & Deb, "... part II: handling constraints and extending to an adaptive approach", IEEE
TEVC 18(4), 2014 (A-NSGA-III); PlatEMO's ``UniformPoint.m``, ``NSGA-III/
EnvironmentalSelection.m`` and ``A-NSGA-III/Adaptive.m`` for the details the papers leave open;
Algorithm 6 of Shen et al., Drones 5(4):144, 2021.

The adaptive set lives in a fixed-capacity buffer :class:`RefPoints` (points and a validity
mask) so that it can ride in a ``lax.scan`` carry; the number of original points is a static
Python int passed alongside, never part of the pytree. The original points occupy the first
``n_original`` slots and are never removed.
"""

from __future__ import annotations

import itertools
from math import comb
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

#: ASF off-diagonal weight of the extreme-point search (PlatEMO and Deb & Jain use 1e-6).
ASF_EPS = 1e-6
#: Intercepts at or below this (or non-finite) count as a degenerate hyperplane.
INTERCEPT_TINY = 1e-6
#: Reference points equal after rounding to multiples of ``1 / DUPLICATE_SCALE`` are duplicates
#: (PlatEMO: ``unique(round(Z * 1e4) / 1e4, 'rows', 'stable')``).
DUPLICATE_SCALE = 1e4
#: A candidate coordinate below ``-NEGATIVE_TOL`` is negative; smaller float error is clipped.
NEGATIVE_TOL = 1e-6


def _simplex_layer(p: int, m: int) -> np.ndarray:
    """All points with coordinates in ``{0, 1/p, ..., 1}`` summing to 1 (stars and bars)."""
    rows = []
    for bars in itertools.combinations(range(p + m - 1), m - 1):
        cuts = (-1, *bars, p + m - 1)
        rows.append([cuts[i + 1] - cuts[i] - 1 for i in range(m)])
    return np.asarray(rows, dtype=np.float64) / p


def das_dennis(n: int, m: int, *, two_layer: bool = True, floor: float = 1e-6) -> tuple[np.ndarray, float]:
    """Das-Dennis (NBI) reference points with PlatEMO ``UniformPoint`` semantics.

    The number of divisions ``p`` is the largest with ``C(p + m - 1, m - 1) <= n`` (at least 1),
    giving ``H = C(p + m - 1, m - 1)`` points on the unit simplex. When ``p < m`` and
    ``two_layer``, PlatEMO adds an inner layer of ``p2`` divisions (the largest with
    ``H + C(p2 + m - 1, m - 1) <= n``) shrunk as ``w / 2 + 1 / (2 m)``. Coordinates are floored
    at ``floor`` (PlatEMO uses ``max(W, 1e-6)``). Rows are sorted lexicographically, as
    A-NSGA-III in PlatEMO sorts them.

    Args:
      n: requested number of points (the result has the largest count ``<= n`` the rule allows;
        at least the ``m`` corners).
      m: number of objectives (``>= 1``).

    Returns:
      ``(points (H, m) float64, gap)`` with ``gap = 1 / p``, the spacing of the outer layer (the
      ``interval`` that A-NSGA-III adds points at).
    """
    if m < 1:
        raise ValueError(f"das_dennis needs m >= 1, got {m}")
    if m == 1:
        return np.ones((1, 1)), 1.0
    p = 1
    while comb(p + m, m - 1) <= n:
        p += 1
    W = _simplex_layer(p, m)
    if two_layer and p < m:
        p2 = 0
        while comb(p + m - 1, m - 1) + comb(p2 + m, m - 1) <= n:
            p2 += 1
        if p2 > 0:
            W2 = _simplex_layer(p2, m) / 2 + 1 / (2 * m)
            W = np.concatenate([W, W2], axis=0)
    W = np.maximum(W, floor)
    W = W[np.lexsort(W.T[::-1])]
    return W, 1.0 / p


class RefPoints(NamedTuple):
    """A fixed-capacity set of reference points.

    Attributes:
      points: ``(C, M)`` float32; the first ``n_original`` rows are the original set.
      valid: ``(C,)`` bool; invalid rows are free slots and are never associated with.
    """

    points: jax.Array
    valid: jax.Array


def init_refpoints(points, capacity: int) -> RefPoints:
    """Buffer of ``capacity`` slots holding ``points (H, M)`` first and ``capacity - H`` free ones.

    Pass ``n_original = H`` (a Python int) to :func:`adapt`.
    """
    points = np.asarray(points, dtype=np.float32)
    H, M = points.shape
    if capacity < H:
        raise ValueError(f"RefPoints capacity {capacity} < number of points {H}")
    buf = np.zeros((capacity, M), np.float32)
    buf[:H] = points
    valid = np.zeros((capacity,), bool)
    valid[:H] = True
    return RefPoints(jnp.asarray(buf), jnp.asarray(valid))


def normalise(F: jax.Array, mask: jax.Array, ideal: jax.Array) -> jax.Array:
    """NSGA-III normalisation (Deb & Jain 2014, Sec. IV-C; PlatEMO NSGA-III ``LastSelection``).

    ``T = F - ideal``. For each axis ``i`` the extreme point is the masked member minimising
    ``ASF_i(t) = max_j t_j / w_ij`` with ``w = I + 1e-6``. The hyperplane through the ``M``
    extreme points, ``E b = 1``, has intercepts ``a = 1 / b``. If the system is singular or the
    intercepts are non-finite, ``<= 1e-6`` or fail the residual check (PlatEMO falls back only
    on NaN; pymoo also on tiny/negative ones, which we follow: a tiny intercept would blow one objective up), the
    intercepts fall back to ``max T`` over masked rows per objective. A zero intercept is
    replaced by 1 so no division by zero occurs. Returns ``T / a`` for every row (rows outside
    ``mask`` are normalised with the same ``a`` but do not influence it).

    Args:
      F: objectives ``(N, M)``.
      mask: ``(N,)`` bool, the rows that define extremes and intercepts (``S_t``).
      ideal: ``(M,)`` ideal point to translate by.
    """
    F = jnp.asarray(F)
    N, M = F.shape
    T = F - ideal[None, :]
    w = jnp.eye(M, dtype=F.dtype) + ASF_EPS
    asf = jnp.max(T[None, :, :] / w[:, None, :], axis=-1)  # (M, N)
    asf = jnp.where(mask[None, :], asf, jnp.inf)
    E = T[jnp.argmin(asf, axis=1)]  # (M, M) extreme points, one per row
    ones = jnp.ones((M,), F.dtype)
    # Solve only a well-posed system; the where before the solve keeps NaN out of it.
    det = jnp.linalg.det(E)
    scale = jnp.maximum(jnp.prod(jnp.linalg.norm(E, axis=1)), 1e-30)
    well = jnp.abs(det) > 1e-6 * scale
    E_safe = jnp.where(well, E, jnp.eye(M, dtype=F.dtype))
    b = jnp.linalg.solve(E_safe, ones)
    resid_ok = jnp.all(jnp.abs(E_safe @ b - ones) < 1e-3)
    b_ok = jnp.all(jnp.isfinite(b)) & jnp.all(b > 0)
    a = 1.0 / jnp.where(b > 0, b, 1.0)
    ok = well & resid_ok & b_ok & jnp.all(jnp.isfinite(a)) & jnp.all(a > INTERCEPT_TINY)
    worst = jnp.max(jnp.where(mask[:, None], T, -jnp.inf), axis=0)
    worst = jnp.where(jnp.isfinite(worst), worst, 1.0)
    a = jnp.where(ok, a, worst)
    a = jnp.where(a > 0, a, 1.0)
    return T / a[None, :]


def _perpendicular_sq(Fn: jax.Array, points: jax.Array) -> jax.Array:
    """``(N, C)`` squared distance from each ``Fn_i`` to the line through the origin and ``points_j``:

    ``d^2 = || f - (f . u) u ||^2`` with ``u = z / ||z||`` (computed on the residual vector, not as
    ``|f|^2 - (f.u)^2``, to keep float32 precision for near-zero distances).
    """
    nz = jnp.linalg.norm(points, axis=1)
    u = points / jnp.where(nz > 0, nz, 1.0)[:, None]
    proj = Fn @ u.T  # (N, C)
    # Sum over the (small, static) objective axis as separate (N, C) planes: ~6x faster on
    # CPU than reducing an (N, C, M) tensor over its minor axis.
    sq = jnp.zeros_like(proj)
    for m in range(Fn.shape[1]):
        sq = sq + (Fn[:, m][:, None] - proj * u[:, m][None, :]) ** 2
    return sq


def argmin_first(x: jax.Array, axis: int = -1) -> jax.Array:
    """Index of the first minimum along ``axis`` (int32), as ``jnp.argmin`` for NaN-free input.

    Two plain reductions (min, then min of the matching indices): on CPU this is several
    times faster than XLA's variadic argmin reduce, which dominated association time.
    """
    n = x.shape[axis]
    m = jnp.min(x, axis=axis, keepdims=True)
    shape = [1] * x.ndim
    shape[axis] = n
    ar = jnp.arange(n, dtype=jnp.int32).reshape(shape)
    return jnp.min(jnp.where(x == m, ar, n), axis=axis).astype(jnp.int32)


def associate(Fn: jax.Array, points: jax.Array, valid: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Associate each member with its nearest reference line (Deb & Jain 2014, Algorithm 3).

    Returns ``(assoc (N,) int32, dist (N,))``: the index of the valid reference point whose
    line is perpendicularly closest, and that distance. Invalid points are never chosen; ties
    go to the lowest index.
    """
    # Squared distances: same order, and the square root is taken on N values only.
    d = jnp.where(valid[None, :], _perpendicular_sq(Fn, points), jnp.inf)
    return argmin_first(d, axis=1), jnp.sqrt(jnp.min(d, axis=1))


def niche_counts(assoc: jax.Array, mask: jax.Array, capacity: int) -> jax.Array:
    """``rho_j`` = number of members with ``mask`` associated with reference ``j`` (int32 ``(C,)``)."""
    return jnp.zeros((capacity,), jnp.int32).at[assoc].add(mask.astype(jnp.int32))


def _same_rows(a: jax.Array, b: jax.Array) -> jax.Array:
    """``(len(a), len(b))``: the integer rows agree in every coordinate."""
    eq = a[:, 0][:, None] == b[:, 0][None, :]
    for j in range(1, a.shape[1]):
        eq = eq & (a[:, j][:, None] == b[:, j][None, :])
    return eq


def _rounded(points: jax.Array) -> jax.Array:
    """The integer rows PlatEMO's duplicate test compares (``round(Z * 1e4)``)."""
    return jnp.round(points * DUPLICATE_SCALE).astype(jnp.int32)


def _candidates(pts, expand, offs, E):
    """The ``E * M`` candidate rows spawned by the ``expand`` points, in slot order, and which
    of them pass the sign test (a coordinate below ``-NEGATIVE_TOL`` drops the row; smaller
    negatives are clipped to 0)."""
    C, M = pts.shape
    src = jnp.nonzero(expand, size=E, fill_value=C)[0]
    cand = (pts[jnp.minimum(src, C - 1)][:, None, :] + offs[None, :, :]).reshape(E * M, M)
    ok = jnp.repeat(src < C, M) & jnp.all(cand >= -NEGATIVE_TOL, axis=1)
    return jnp.maximum(cand, 0.0), ok


def _new_rows(cand, ok, pts, val):
    """PlatEMO's stable ``unique`` after rounding: a candidate is new unless it rounds to a
    point of the set or to an earlier candidate that passed the sign test."""
    kc, keys = _rounded(cand), _rounded(pts)
    earlier = jnp.arange(kc.shape[0])[:, None] > jnp.arange(kc.shape[0])[None, :]
    dup = jnp.any(_same_rows(kc, keys) & val[None, :], axis=1)
    dup = dup | jnp.any(_same_rows(kc, kc) & earlier & ok[None, :], axis=1)
    return ok & ~dup


def _proposal(pts, val, rho, expand, offs, E):
    """The candidates the ``expand`` points with ``rho >= 2`` spawn and which of them are new
    (``(E * M, M)`` rows and ``(E * M,)`` bool)."""
    cand, ok = _candidates(pts, expand & (rho >= 2), offs, E)
    return cand, _new_rows(cand, ok, pts, val)


class _Grow(NamedTuple):
    """The addition loop's carry: the set, its niche counts and the next round's proposal."""

    pts: jax.Array
    val: jax.Array
    rho: jax.Array
    cand: jax.Array
    new: jax.Array
    it: jax.Array


def _grow_round(g: _Grow, Fn, mask, offs, E) -> _Grow:
    """One addition round: the proposed new points take free slots in candidate order (none
    left: dropped), members re-associate, and the points just added propose the next round."""
    C = g.pts.shape[0]
    free = jnp.nonzero(~g.val, size=g.new.shape[0], fill_value=C)[0]
    slot = jnp.where(g.new, free[jnp.clip(jnp.cumsum(g.new) - 1, 0, free.shape[0] - 1)], C)
    pts = g.pts.at[slot].set(g.cand, mode="drop")
    val = g.val.at[slot].set(True, mode="drop")
    fresh = jnp.zeros((C,), bool).at[slot].set(True, mode="drop")
    rho = niche_counts(associate(Fn, pts, val)[0], mask, C)
    return _Grow(pts, val, rho, *_proposal(pts, val, rho, fresh, offs, E), g.it + 1)


def adapt(
    refs: RefPoints,
    Fn_selected: jax.Array,
    gap: float,
    n_original: int,
    *,
    mask: jax.Array | None = None,
    max_rounds: int | None = None,
) -> RefPoints:
    """A-NSGA-III addition and deletion of reference points (Jain & Deb 2014, Sec. VII;
    PlatEMO ``A-NSGA-III/Adaptive.m``; Algorithm 6 of Shen et al. 2021).

    Followed exactly from ``Adaptive.m``:

    1. ``rho`` = niche counts of the selected members over all current (valid) points.
    2. While some point has ``rho >= 2`` (``>=``, as PlatEMO; the paper's text says "more than
       one") and the last round changed the set: every point (original or added) with
       ``rho >= 2`` spawns ``M`` points ``z - gap / M + gap e_j`` (an ``M``-simplex of side
       ``gap`` centred on ``z``); candidates with a negative coordinate are dropped, then
       duplicates (of the existing set or of earlier candidates: PlatEMO's stable ``unique``
       after rounding to 1e-4, done here by comparing the candidates with the set and with
       each other) are dropped; ``rho`` is recomputed on the enlarged set.
    3. Finally every added point (index ``>= n_original``) with ``rho == 0`` is removed. The
       original points are never removed.

    The loop is cut short without changing its result. Points are only added while it runs,
    so a member's association can only move to a new point and a point's ``rho`` can only
    fall: a point with ``rho >= 2`` that was already there a round ago had ``rho >= 2`` then
    and spawned the same candidates, which are now all in the set (or negative, or found the
    buffer full). Only the points added by the last round can add anything, so a round
    expands those alone; and each round computes the next one's new candidates, so the loop
    stops as soon as there are none (or the buffer is full) instead of running, and
    re-associating the members in, a last round that adds nothing.

    ``gap`` is PlatEMO's ``interval``, the spacing ``1 / p`` of the original Das-Dennis set
    (:func:`das_dennis` returns it).

    Deviations forced by fixed shapes: new points go to free slots in candidate order; when the
    buffer is full, further additions are dropped (silently; size ``capacity`` generously,
    e.g. ``2 * H + M``). Coordinates in ``[-1e-6, 0)`` are float error and clipped to 0 rather
    than dropped. PlatEMO associates on the raw objectives of the survivors
    (``Population.objs``); Jain & Deb on the normalised ones: the caller chooses by what it
    passes as ``Fn_selected``.

    Args:
      refs: current buffer.
      Fn_selected: ``(N, M)`` objectives of the selected population to associate.
      gap: the spacing of added points.
      n_original: number of original points (the first rows of the buffer), a Python int.
      mask: optional ``(N,)`` bool, the members that count.
      max_rounds: bound on addition rounds (default ``C``; each round that continues adds at
        least one point, so the bound never binds before the buffer is full).

    Returns:
      The updated :class:`RefPoints`.
    """
    points, valid = refs
    C, M = points.shape
    N = Fn_selected.shape[0]
    mask = jnp.ones((N,), bool) if mask is None else mask
    rounds = C if max_rounds is None else int(max_rounds)
    offs = gap * jnp.eye(M, dtype=points.dtype) - gap / M  # row j = gap e_j - gap / M
    # At most N // 2 points have rho >= 2 (the counts sum to at most N), so a round's
    # candidates fit E * M rows.
    E = max(N // 2, 1)
    rho = niche_counts(associate(Fn_selected, points, valid)[0], mask, C)
    g = _Grow(points, valid, rho, *_proposal(points, valid, rho, valid, offs, E), jnp.int32(0))

    def more(g):
        return jnp.any(g.new) & jnp.any(~g.val) & (g.it < rounds)

    g = jax.lax.while_loop(more, lambda g: _grow_round(g, Fn_selected, mask, offs, E), g)
    val = g.val & ~((jnp.arange(C) >= n_original) & (g.rho == 0))
    return RefPoints(g.pts, val)
