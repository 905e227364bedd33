"""Environmental selection: NSGA-II (crowding) and NSGA-III (reference-point niching).

Both take the combined parent + offspring objectives ``F (N2, M)``, the violation ``cv`` and
an optional infeasibility mask (PPS supplies its stage rule; default ``cv > 0``), sort with
PlatEMO's constraint treatment (:func:`uavjax.engine.sorting.constrained_objectives`), and
return the ``n`` survivors' indices (int32 ``(n,)``, ascending). Pure, jittable, vmappable;
fixed shapes throughout.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax.engine.order import kth_smallest
from uavjax.engine.refpoints import RefPoints, associate, niche_counts, normalise
from uavjax.engine.sorting import crowding_distance, nd_rank


def _fronts_until(F, cv, infeasible, n):
    """Ranks (peeled only until ``>= n`` are ranked), the last front's rank and its masks."""
    N2 = F.shape[0]
    if n > N2:
        raise ValueError(f"cannot select n = {n} of {N2} members")
    ranks = nd_rank(F, cv, infeasible, n_stop=n)
    # Rank of the last front: the smallest r with |{rank <= r}| >= n, the n-th smallest rank
    # (ranks <= N2 are exact in float32; top_k instead of a full sort).
    last = kth_smallest(ranks.astype(jnp.float32), n - 1).astype(jnp.int32)
    return ranks, last


def nsga2_select(key: jax.Array, F: jax.Array, cv: jax.Array, infeasible: jax.Array | None,
                 n: int) -> jax.Array:
    """NSGA-II survival (Deb et al., IEEE TEVC 6(2), 2002), constraint-aware.

    Whole fronts in rank order while they fit; the front that overflows is truncated by
    crowding distance, largest first, ties (e.g. several ``inf`` boundaries) broken uniformly
    at random.

    Args:
      key: PRNG key for the ties.
      F: ``(N2, M)`` objectives; cv: ``(N2,)``; infeasible: ``(N2,)`` bool or ``None``.
      n: number of survivors (static).

    Returns:
      int32 ``(n,)`` indices into the ``N2`` members, ascending.
    """
    F = jnp.asarray(F)
    ranks, _ = _fronts_until(F, cv, infeasible, n)
    cd = crowding_distance(F, ranks)
    u = jax.random.uniform(key, ranks.shape)
    order = jnp.lexsort((u, -cd, ranks))
    return jnp.sort(order[:n]).astype(jnp.int32)


def _preceded_by(keys, n):
    """``(n, n)`` bool: column ``j`` comes before row ``i`` in the lexicographic order of the
    key tuples (``(n,)`` arrays, most significant first), the member index breaking ties.
    An ``n x n`` comparison instead of a multi-operand sort, which XLA's CPU backend runs
    through a compiled comparator call per comparison; each row is then reduced along the
    minor axis, the cheap direction there."""
    idx = jnp.arange(n)
    less = idx[None, :] < idx[:, None]
    for k in reversed(keys):
        less = (k[None, :] < k[:, None]) | ((k[None, :] == k[:, None]) & less)
    return less


def niche_levels(key: jax.Array, cand: jax.Array, assoc: jax.Array, dist: jax.Array,
                 rho0: jax.Array, K: jax.Array) -> jax.Array:
    """Deb & Jain's niching (Algorithm 4) in one pass: which ``K`` of the last-front
    candidates ``cand`` survive, given their references ``assoc``, distances ``dist`` and the
    niche counts ``rho0`` of the fronts already kept.

    The sequential procedure repeatedly takes a reference of least current niche count that
    still has a candidate (uniformly among ties) and from it the closest candidate when its
    count is 0, else a uniformly random one, and increments the count. Each reference ``j``
    therefore gives its candidates in a pick order, the closest first when ``rho0_j = 0`` and
    otherwise uniformly random, and its ``o``-th pick (0-based) happens at count level
    ``rho0_j + o``. Levels are consumed in increasing order, and within a level every
    reference holds at most one pick, taken in uniformly random order. So the survivors are the
    ``K`` candidates with the smallest ``(level, u)``, ``u`` uniform: the same distribution of
    survivors, without a loop of ``K`` iterations. A partly consumed last level keeps a
    uniformly random subset of its picks, as the sequential procedure does.

    Returns ``(N2,)`` bool, the chosen candidates.
    """
    n2 = cand.shape[0]
    k_order, k_level = jax.random.split(key)
    # 32 random bits per member: ties (which the member index would break) have probability
    # about N2^2 / 2^33.
    v = jax.random.bits(k_order, (n2,), jnp.uint32)
    u = jax.random.bits(k_level, (n2,), jnp.uint32)
    same = (assoc[:, None] == assoc[None, :]) & cand[:, None] & cand[None, :]
    rho = rho0[assoc]
    # The closest candidate of a reference with rho0 = 0 (first index on equal distance).
    first = (rho == 0) & cand & ~jnp.any(same & _preceded_by((dist,), n2), axis=1)
    prio = jnp.where(first, 0, 1)
    o = jnp.sum(same & _preceded_by((prio, v), n2), axis=1, dtype=jnp.int32)
    level = jnp.where(cand, rho + o, n2 + rho0.shape[0])
    rank = jnp.sum(cand[None, :] & _preceded_by((level, u), n2), axis=1, dtype=jnp.int32)
    return cand & (rank < K)


def nsga3_select(
    key: jax.Array,
    F: jax.Array,
    cv: jax.Array,
    infeasible: jax.Array | None,
    n: int,
    refs: RefPoints,
    ideal: jax.Array | None = None,
) -> jax.Array:
    """NSGA-III survival (Deb & Jain, IEEE TEVC 18(4), 2014, Algorithms 1-4), constraint-aware
    as in PlatEMO (sort on :func:`constrained_objectives`, niche on the raw objectives).

    1. Fronts ``F_1, F_2, ...`` until ``|S_t| >= n``; ``F_l`` is the last. ``P_{t+1}`` = the
       fronts before ``F_l``; ``K = n - |P_{t+1}|`` members of ``F_l`` remain to choose.
    2. Normalise ``F`` over ``S_t`` (:func:`normalise`; ideal = the given one, else
       ``min F`` over ``S_t``).
    3. Associate every member with its nearest valid reference line (:func:`associate`).
    4. Niche counts ``rho_j`` over ``P_{t+1}``.
    5. ``K`` times: among the references that still have an unchosen ``F_l`` member
       associated, take one with the smallest ``rho_j`` (uniformly random among equal minima);
       if ``rho_j = 0`` choose its candidate with the smallest perpendicular distance, else a
       uniformly random candidate; ``rho_j += 1``. Done in one pass by :func:`niche_levels`,
       which gives the same distribution of survivors.

    Step 5 restricts the draw to references with candidates. PlatEMO's ``LastSelection``
    draws among all non-excluded minima and excludes a reference when it has no candidate,
    then redraws; since an excluded reference never regains candidates, the two give the same
    distribution of choices.

    Args:
      key: PRNG key for the random ties.
      F: ``(N2, M)`` objectives; cv: ``(N2,)``; infeasible: ``(N2,)`` bool or ``None``
        (default ``cv > 0``).
      n: number of survivors (static).
      refs: reference points (only valid ones are used).
      ideal: optional ``(M,)`` ideal point (PlatEMO passes the min of the feasible objectives
        seen so far).

    Returns:
      int32 ``(n,)`` indices, ascending.
    """
    F = jnp.asarray(F)
    C = refs.points.shape[0]
    ranks, last = _fronts_until(F, cv, infeasible, n)
    nxt = ranks < last
    cand = ranks == last
    s_t = nxt | cand
    if ideal is None:
        ideal = jnp.min(jnp.where(s_t[:, None], F, jnp.inf), axis=0)
    Fn = normalise(F, s_t, ideal)
    assoc, dist = associate(Fn, refs.points, refs.valid)
    rho0 = niche_counts(assoc, nxt, C)
    K = n - jnp.sum(nxt, dtype=jnp.int32)
    selected = nxt | niche_levels(key, cand, assoc, dist, rho0, K)
    return jnp.nonzero(selected, size=n, fill_value=0)[0].astype(jnp.int32)
