"""Constraint-aware non-dominated sorting and crowding distance, fixed-shape and jittable.

Dominance (minimisation): ``a`` dominates ``b`` iff ``a_m <= b_m`` for every objective and
``a_m < b_m`` for at least one. Equal rows therefore do not dominate each other and share a
front.

Constraints follow PlatEMO's ``NDSort(PopObj, PopCon, nSort)`` (Tian et al., PlatEMO,
IEEE CIM 2017; also Algorithm 5 of Shen et al. 2021): the objective vector of every
infeasible member is replaced by ``max(F, axis=0) + CV`` in every objective before the sort.
Feasible members then dominate all infeasible ones (their objectives are no larger than the
column maxima, and ``CV > 0``), infeasible members are ordered by ``CV`` alone, and equal
``CV`` shares a front.

Ranks are computed from the ``(N, N)`` dominance matrix by peeling fronts in a
``lax.while_loop``: each iteration removes the members nobody remaining dominates and updates
the remaining dominator counts with one masked column sum, so a full sort costs
``O(N^2 M)`` for the matrix plus ``O(N^2)`` per front. Infeasible members (``CV > 0``) are
not peeled but ranked by a sort of their CV behind the last peeled front, which is the same
order (see ``nd_rank``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp


def constrained_objectives(
    F: jax.Array,
    cv: jax.Array,
    infeasible: jax.Array | None = None,
    *,
    valid: jax.Array | None = None,
) -> jax.Array:
    """PlatEMO ``NDSort`` treatment of constraints.

    ``F'_i = F_i`` for a feasible member and ``F'_i = max_k F_k + CV_i`` (the column maxima over
    all rows, plus the scalar ``CV_i`` in every objective) for an infeasible one.

    Args:
      F: objectives ``(N, M)``.
      cv: constraint violation ``(N,)``.
      infeasible: which members count as infeasible ``(N,)`` bool; defaults to ``cv > 0``
        (PPS passes its own stage rule here).
      valid: optional ``(N,)`` mask; when given, the column maxima are taken over valid rows
        only (so padding rows cannot shift them).

    Returns:
      ``(N, M)`` objectives to sort on.
    """
    F = jnp.asarray(F)
    cv = jnp.asarray(cv, F.dtype)
    if infeasible is None:
        infeasible = cv > 0
    if valid is None:
        fmax = jnp.max(F, axis=0)
    else:
        fmax = jnp.max(jnp.where(valid[:, None], F, -jnp.inf), axis=0)
        fmax = jnp.where(jnp.isfinite(fmax), fmax, 0.0)
    return jnp.where(infeasible[:, None], fmax[None, :] + cv[:, None], F)


def dominance_matrix(F: jax.Array) -> jax.Array:
    """``D[i, j]`` = member ``i`` dominates member ``j`` (``(N, N)`` bool)."""
    # One (N, N) plane per objective, combined elementwise: reducing an (N, N, M) tensor over
    # its short minor axis costs several times more on XLA's CPU backend.
    le = F[:, 0][:, None] <= F[:, 0][None, :]
    lt = F[:, 0][:, None] < F[:, 0][None, :]
    for m in range(1, F.shape[1]):
        le = le & (F[:, m][:, None] <= F[:, m][None, :])
        lt = lt | (F[:, m][:, None] < F[:, m][None, :])
    return le & lt


# Jitted for direct callers (one program per shape); inlined inside other jitted code.
@functools.partial(jax.jit, static_argnames=("n_stop",))
def nd_rank(
    F: jax.Array,
    cv: jax.Array | None = None,
    infeasible: jax.Array | None = None,
    valid: jax.Array | None = None,
    *,
    n_stop: int | None = None,
) -> jax.Array:
    """Non-dominated front index of every member (0 = first front).

    Sorts ``constrained_objectives(F, cv, infeasible)`` when ``cv`` is given, else ``F``.

    Args:
      F: objectives ``(N, M)``.
      cv: optional constraint violation ``(N,)``.
      infeasible: optional infeasibility mask ``(N,)`` (default ``cv > 0``); only used with
        ``cv``.
      valid: optional ``(N,)`` mask; invalid members get rank ``N`` and dominate nobody.
      n_stop: if given, stop peeling as soon as at least ``n_stop`` members are ranked (like
        PlatEMO's ``nSort``); the members left unranked get rank ``N``. Survival uses it.

    Returns:
      int32 ``(N,)`` ranks.
    """
    F = jnp.asarray(F)
    N = F.shape[0]
    if valid is None:
        valid = jnp.ones((N,), bool)
    else:
        valid = jnp.asarray(valid, bool)
    target = N if n_stop is None else min(int(n_stop), N)
    big = jnp.int32(N)
    if cv is not None:
        cv = jnp.asarray(cv, F.dtype)
        inf_mask = (cv > 0) if infeasible is None else jnp.asarray(infeasible, bool)
        F = constrained_objectives(F, cv, inf_mask, valid=valid)
        # Infeasible members with CV > 0 need no peeling: every other member dominates them
        # (their objectives exceed the column maxima in every objective) and among them
        # dominance is the order of CV, equal CV sharing a front. Ranking them by a sort
        # instead of one peel per distinct CV makes the sort O(N^2) whatever the share of
        # infeasible members, without changing a single rank.
        by_cv = valid & inf_mask & (cv > 0)
        peel = valid & ~by_cv
    else:
        by_cv = jnp.zeros((N,), bool)
        peel = valid
    rank, k_end, n_peeled, done = _peel(F, peel, target, N)
    if cv is None:
        return rank
    # The ascending stable order of CV: top_k of -CV breaks ties by the lower index, as a
    # stable argsort does, and runs without the comparator calls of a multi-operand sort.
    neg_s_cv, order = jax.lax.top_k(-jnp.where(by_cv, cv, jnp.inf), N)
    s_cv = -neg_s_cv
    new_group = jnp.concatenate([jnp.array([True]), s_cv[1:] != s_cv[:-1]])
    group = jnp.cumsum(new_group.astype(jnp.int32)) - 1  # dense rank of CV
    first = jax.lax.cummax(jnp.where(new_group, jnp.arange(N), 0))  # members before the group
    cv_rank = jnp.zeros((N,), jnp.int32).at[order].set(group)
    before = jnp.zeros((N,), jnp.int32).at[order].set(first.astype(jnp.int32))
    ranked = done & (n_peeled + before < target)  # PlatEMO's nSort: stop once enough ranked
    return jnp.where(by_cv, jnp.where(ranked, k_end + cv_rank, big), rank)


def _peel(F: jax.Array, valid: jax.Array, target: int, N: int):
    """Peel fronts of the ``valid`` members; returns ``(rank, fronts peeled, members ranked,
    all valid members ranked)``."""
    D = dominance_matrix(F) & valid[:, None] & valid[None, :]
    # Dominator counts as float32: the per-front update is then one mat-vec.
    Df = D.astype(jnp.float32)
    count0 = jnp.sum(Df, axis=0)
    big = jnp.int32(N)

    def cond(state):
        k, rank, remaining, count, n_ranked = state
        return jnp.any(remaining) & (n_ranked < target)

    def body(state):
        k, rank, remaining, count, n_ranked = state
        front = remaining & (count < 0.5)
        rank = jnp.where(front, k, rank)
        remaining = remaining & ~front
        count = count - front.astype(jnp.float32) @ Df
        n_ranked = n_ranked + jnp.sum(front, dtype=jnp.int32)
        return k + 1, rank, remaining, count, n_ranked

    init = (jnp.int32(0), jnp.full((N,), big, jnp.int32), valid, count0, jnp.int32(0))
    k, rank, remaining, _, n_ranked = jax.lax.while_loop(cond, body, init)
    return rank, k, n_ranked, ~jnp.any(remaining)


def crowding_distance(F: jax.Array, ranks: jax.Array) -> jax.Array:
    """NSGA-II crowding distance within each front (Deb et al., IEEE TEVC 2002).

    For every front and objective ``m``, members sorted by ``f_m``: the two extremes get
    ``inf``; an interior member adds ``(f_m[next] - f_m[prev]) / (max_m - min_m)`` with the
    front's range of ``f_m`` (a zero range adds 0). Fronts of one or two members are all
    ``inf``. Members sharing a rank (including the rank ``N`` of unranked members) form one
    front.

    Args:
      F: objectives ``(N, M)``.
      ranks: int ``(N,)`` front index of each member.

    Returns:
      ``(N,)`` crowding distances (``inf`` on boundaries).
    """
    F = jnp.asarray(F)
    N, M = F.shape
    ranks = jnp.asarray(ranks, jnp.int32)
    n_seg = N + 1
    seg = jnp.clip(ranks, 0, N)

    def one(f):
        order = jnp.lexsort((f, seg))
        fs = f[order]
        rs = seg[order]
        fmin = jax.ops.segment_min(f, seg, num_segments=n_seg)
        fmax = jax.ops.segment_max(f, seg, num_segments=n_seg)
        rng = (fmax - fmin)[rs]
        prev_same = jnp.concatenate([jnp.array([False]), rs[1:] == rs[:-1]])
        next_same = jnp.concatenate([rs[:-1] == rs[1:], jnp.array([False])])
        f_prev = jnp.concatenate([fs[:1], fs[:-1]])
        f_next = jnp.concatenate([fs[1:], fs[-1:]])
        safe = jnp.where(rng > 0, rng, 1.0)
        d = jnp.where(rng > 0, (f_next - f_prev) / safe, 0.0)
        d = jnp.where(prev_same & next_same, d, jnp.inf)
        return jnp.zeros((N,), f.dtype).at[order].set(d)

    return jnp.sum(jax.vmap(one, in_axes=1)(F), axis=0)
