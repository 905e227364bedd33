"""CMOEA-MS: constrained multi-objective evolution in multiple stages (Tian et al. 2021).

Y. Tian, Y. Zhang, Y. Su, X. Zhang, K. C. Tan, Y. Jin, "Balancing objective optimization and
constraint satisfaction in constrained evolutionary multi-objective optimization", IEEE
Trans. Cybern. 52(9), 2022 (online 2021); transcribed from PlatEMO ``CMOEA_MS.m``,
``CalFitness.m``, ``CalSDE.m`` and ``EnvironmentalSelection.m``.

One generation (``N`` parents, ``N`` offspring, pool ``Q`` of ``2N``):

1. mating: binary tournament on the fitness (smaller is better), then SBX + polynomial
   mutation producing both children of each pair (PlatEMO ``OperatorGA``: ``eta_c = 20``,
   ``eta_m = 20``, rate ``1 / D``);
2. the normalised violation of every member of ``Q``:
   ``CV'_i = mean_c max(g_ic, 0) / max_k max(g_kc, 0)`` (a constraint nobody violates adds 0);
3. the stage, decided afresh every generation (it may go back):

   * **stage 2** (constraint satisfaction) when more than ``lambda`` (0.5) of ``Q`` is
     feasible and at least 10 % of the evaluation budget is spent: the fitness is SPEA2's on
     the objectives under constraint dominance by ``CV'`` (lower ``CV'`` dominates; equal
     ``CV'`` falls back to Pareto dominance);
   * **stage 1** (objective optimisation) otherwise: the fitness is SPEA2's on the two
     objectives ``(SDE_i, CV'_i)``, Pareto dominance, no constraints, where ``SDE_i``
     is the shift-based density of Li et al. (IEEE TEVC 2014): objectives min-max normalised
     over ``Q``, every other member ``j`` shifted to ``max(f_j, f_i)``, and
     ``SDE_i = 1 / (d_ik + 2)`` with ``d_ik`` the distance from ``i`` to its ``k``-th
     nearest shifted neighbour, ``k = floor(sqrt(2N))`` (itself at distance 0 excluded);

   SPEA2 fitness (Zitzler et al. 2001) as PlatEMO's ``CalFitness``: ``S_i`` = number of
   members ``i`` dominates, ``R_i = sum_{j dominates i} S_j``,
   ``D_i = 1 / (sigma_i + 2)`` with ``sigma_i`` the cosine distance to the
   ``floor(sqrt(2N))``-th nearest member, ``fitness = R + D`` (``< 1`` iff non-dominated);
4. environmental selection: the members with fitness ``< 1``; if fewer than ``N``, the ``N``
   of smallest fitness; if more, SPEA2 truncation (repeatedly delete the member whose sorted
   cosine distances to the remaining ones, in the objective space, are lexicographically
   smallest).

Fixed-shape notes: the evaluation budget is read as ``N * generations`` (PlatEMO's
``maxFE``), so generation ``t`` (1-based, ``N (t + 1)`` evaluations spent) satisfies the 10 %
rule when ``t + 1 >= 0.1 * generations``; an odd ``N`` makes ``ceil(N / 2)`` pairs and keeps
the first ``N`` children (PlatEMO makes ``N - 1``); the cosine distance involving a zero
vector (undefined, NaN in MATLAB) is taken as 1.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax.engine import operators
from uavjax.engine import options as opts
from uavjax.engine.core import (
    Algorithm,
    Population,
    Problem,
    VariationContext,
    concat,
    take,
    unevaluated,
)
from uavjax.engine.order import kth_smallest


class CMOEAMSState(NamedTuple):
    """State of CMOEA-MS.

    Attributes:
      pop: the population.
      fitness: ``(N,)`` SPEA2 fitness of ``pop`` from the last selection (mating uses it).
      t: generation counter (0 after init).
      stage: ``1`` or ``2``, the stage of the last selection.
    """

    pop: Population
    fitness: jax.Array
    t: jax.Array
    stage: jax.Array


def normalised_cv(g: jax.Array, unevaluable: jax.Array | None = None) -> jax.Array:
    """PlatEMO ``CalCV`` of CMOEA-MS: ``mean_c max(g_c, 0) / max_k max(g_kc, 0)``.

    A violation that is not finite (NaN: the problem could not evaluate the member; ``+inf``)
    counts as twice the largest finite one, worse than any finite violation (at most 1), and
    the column maxima are taken over the finite ones, so that one infinite violation does not
    make every other look satisfied. A member marked in ``unevaluable`` (``(N,)`` bool) gets
    at least 2, whatever its constraints."""
    if g.shape[1] == 0:
        cv = jnp.zeros((g.shape[0],), jnp.float32)
    else:
        gp = jnp.maximum(g, 0.0)
        finite = jnp.isfinite(gp)
        cmax = jnp.max(jnp.where(finite, gp, 0.0), axis=0)
        safe = jnp.where(cmax > 0, cmax, 1.0)
        ratio = jnp.where(cmax > 0, gp / safe, 0.0)
        cv = jnp.mean(jnp.where(finite, ratio, 2.0), axis=1)
    return cv if unevaluable is None else jnp.where(unevaluable, jnp.maximum(cv, 2.0), cv)


def finite_objectives(F: jax.Array) -> jax.Array:
    """``F`` with every non-finite entry (a member the problem could not evaluate) replaced by
    a finite value beyond its column's finite range (``max + (max - min) + 1``), so that
    normalisations, densities and cosine distances stay finite and such a member stays worse
    than every other in that objective."""
    ok = jnp.isfinite(F)
    hi = jnp.max(jnp.where(ok, F, -jnp.inf), axis=0)
    lo = jnp.min(jnp.where(ok, F, jnp.inf), axis=0)
    hi, lo = jnp.where(jnp.isfinite(hi), hi, 0.0), jnp.where(jnp.isfinite(lo), lo, 0.0)
    beyond = hi + (hi - lo) + 1.0
    return jnp.where(ok, F, jnp.where(jnp.isfinite(beyond), beyond, hi))


def shift_density(F: jax.Array) -> jax.Array:
    """Shift-based density estimation, PlatEMO ``CalSDE``: ``1 / (d_k + 2)`` (see module doc)."""
    n = F.shape[0]
    # The range is the finite members'; a non-finite objective (a member the problem could not
    # evaluate) lies beyond it, at 2, so that every other member is shifted onto it there.
    ok = jnp.isfinite(F)
    fmin = jnp.min(jnp.where(ok, F, jnp.inf), axis=0)
    fmax = jnp.max(jnp.where(ok, F, -jnp.inf), axis=0)
    rng = fmax - fmin
    has = rng > 0  # False also for a column without two distinct finite values
    Fn = jnp.where(has, (F - fmin) / jnp.where(has, rng, 1.0), 0.0)
    Fn = jnp.where(ok, Fn, 2.0)
    # shifted[i, j] = member j shifted towards i: max(f_j, f_i) per objective.
    shifted = jnp.maximum(Fn[None, :, :], Fn[:, None, :])
    diff = shifted - Fn[:, None, :]
    sq = jnp.sum(diff * diff, axis=-1)
    d = jnp.sqrt(jnp.where(sq > 0, sq, 1.0)) * (sq > 0)  # finite gradient at 0
    k = math.floor(math.sqrt(n))  # 0-based: the (floor(sqrt(N)) + 1)-th smallest, self first
    dk = kth_smallest(d, k)
    return 1.0 / (dk + 2.0)


def _unit_rows(A: jax.Array) -> jax.Array:
    norm = jnp.sqrt(jnp.sum(A * A, axis=1))
    return A / jnp.where(norm > 0, norm, 1.0)[:, None]


def cosine_distance(A: jax.Array, unit: jax.Array | None = None) -> jax.Array:
    """``1 - cos(a_i, a_j)`` for all pairs (``1`` where a vector is zero).

    Computed elementwise rather than as a matrix product, so that the result is exactly
    symmetric and members with the same unit vector get bitwise identical rows (the
    truncation's tie rule relies on it); the objective count is small, so this costs no more
    than the product. ``unit``: the rows of ``A`` scaled to unit length, if already computed.
    """
    An = _unit_rows(A) if unit is None else unit
    ok = jnp.any(An != 0, axis=1)
    dist = 1.0 - jnp.sum(An[:, None, :] * An[None, :, :], axis=-1)
    return jnp.where(ok[:, None] & ok[None, :], dist, 1.0)


def spea2_fitness(obj: jax.Array, cv: jax.Array | None = None) -> jax.Array:
    """PlatEMO ``CalFitness`` of CMOEA-MS: ``R + D`` (see module doc).

    Args:
      obj: ``(N, K)`` objectives to compare.
      cv: optional ``(N,)``; lower ``cv`` dominates, equal ``cv`` compares ``obj``.
    """
    n = obj.shape[0]
    lt = jnp.any(obj[:, None, :] < obj[None, :, :], axis=-1)
    gt = jnp.any(obj[:, None, :] > obj[None, :, :], axis=-1)
    pareto = lt & ~gt
    if cv is None:
        dom = pareto
    else:
        dom = (cv[:, None] < cv[None, :]) | ((cv[:, None] == cv[None, :]) & pareto)
    dom = dom & ~jnp.eye(n, dtype=bool)
    domf = dom.astype(jnp.float32)
    S = jnp.sum(domf, axis=1)
    R = domf.T @ S  # R_i = sum_j dom[j, i] S_j
    dist = jnp.where(jnp.eye(n, dtype=bool), jnp.inf, cosine_distance(obj))
    k = max(math.floor(math.sqrt(n)) - 1, 0)
    Dk = kth_smallest(dist, k)
    return R + 1.0 / (Dk + 2.0)


def truncation(F: jax.Array, keep: jax.Array, n_keep: int, width: int = 16) -> jax.Array:
    """SPEA2 truncation of PlatEMO's CMOEA-MS ``EnvironmentalSelection``.

    Deletes members from ``keep`` one at a time until ``n_keep`` remain, each time the one
    whose ascending cosine distances to the other remaining members are lexicographically
    smallest (the first such member on a full tie, as MATLAB's stable ``sortrows``). Returns
    the new mask (unchanged if it has ``<= n_keep`` members).

    Exact, without sorting anything: the first column of the comparison (every member's
    nearest remaining distance) is one masked minimum; only the members tied on it (usually
    the two ends of the closest pair) are compared further, ``width`` rows at a time, one
    column per pass (the next larger distance and its multiplicity, as in
    :func:`_lexmin_rows`), and a pass ends as soon as one row is left or the rows left have
    the same unit vector (their rows are then identical, so the first wins). Under ``vmap``
    each loop runs as long as its longest lane, which is why the duplicates a converged
    population is full of must end the comparison at once rather than after every column.
    """
    n = F.shape[0]
    unit = _unit_rows(F)
    D = jnp.where(jnp.eye(n, dtype=bool), jnp.inf, cosine_distance(F, unit))
    n_del = jnp.maximum(jnp.sum(keep, dtype=jnp.int32) - n_keep, 0)

    def victim(alive):
        Da = jnp.where(alive[None, :], D, jnp.inf)
        first = jnp.where(alive, jnp.min(Da, axis=1), jnp.inf)
        cand = alive & (first == jnp.min(first))

        def round_(c):  # the incumbent (lowest index) against the next width - 1 candidates
            inc, rest = c
            new = jnp.nonzero(rest, size=width - 1, fill_value=n)[0]
            idx = jnp.concatenate([inc[None], new])
            ok = idx < n
            idx = jnp.minimum(idx, n - 1)
            win = _lexmin_rows(Da[idx], ok, unit[idx])
            return idx[win], rest & ~jnp.zeros((n,), bool).at[new].set(True, mode="drop")

        f = jnp.argmax(cand)
        inc, _ = jax.lax.while_loop(lambda c: jnp.any(c[1]), round_, (f, cand.at[f].set(False)))
        return inc

    def delete(c):
        k, alive = c
        return k + 1, alive.at[victim(alive)].set(False)

    _, keep = jax.lax.while_loop(lambda c: c[0] < n_del, delete, (jnp.int32(0), keep))
    return keep


def _lexmin_rows(R: jax.Array, cand: jax.Array, unit: jax.Array) -> jax.Array:
    """Index of the row of ``R`` ``(W, n)`` whose ascending sort is lexicographically
    smallest among ``cand`` (the first on a full tie, as MATLAB's ``sortrows``).

    Generates the sorted columns one at a time, each with one ``O(W n)`` pass (the next
    larger value and its multiplicity), and stops when one candidate is left or the
    candidates left share a row of ``unit`` (``(W, M)``), which makes their rows identical.
    """
    W, C = R.shape

    def cond(c):
        col, cand, _, _ = c
        same = jnp.all(jnp.where(cand[:, None], unit == unit[jnp.argmax(cand)], True))
        return (col < C) & (jnp.sum(cand) > 1) & ~same

    def body(c):
        col, cand, v, left = c
        fresh = left == 0
        nxt = jnp.min(jnp.where(R > v[:, None], R, jnp.inf), axis=1)
        cnt = jnp.sum(R == nxt[:, None], axis=1, dtype=jnp.int32)
        v = jnp.where(fresh, nxt, v)
        left = jnp.where(fresh, cnt - 1, left - 1)
        best = jnp.min(jnp.where(cand, v, jnp.inf))
        return col + 1, cand & (v == best), v, left

    init = (jnp.int32(0), cand, jnp.full((W,), -jnp.inf, R.dtype), jnp.zeros((W,), jnp.int32))
    _, cand, _, _ = jax.lax.while_loop(cond, body, init)
    return jnp.argmax(cand)


def environmental_selection(fitness: jax.Array, F: jax.Array, n_keep: int) -> jax.Array:
    """Indices ``(n_keep,)`` of the survivors (PlatEMO CMOEA-MS ``EnvironmentalSelection``).

    Survivors are returned in pool order, as PlatEMO's logical indexing keeps them.
    """
    n = fitness.shape[0]
    nd = fitness < 1.0
    count = jnp.sum(nd, dtype=jnp.int32)
    rank = jnp.argsort(fitness, stable=True)
    best = jnp.zeros((n,), bool).at[rank[:n_keep]].set(True)
    truncated = truncation(F, nd, n_keep)
    keep = jnp.where(count < n_keep, best, jnp.where(count > n_keep, truncated, nd))
    return jnp.argsort(~keep, stable=True)[:n_keep].astype(jnp.int32)


def _stage1_fitness(pop: Population) -> jax.Array:
    """SPEA2 fitness on ``(SDE, CV')``: stage 1's objective optimisation."""
    cvn = normalised_cv(pop.g, unevaluated(pop.f, pop.g))
    return spea2_fitness(jnp.stack([shift_density(pop.f), cvn], axis=1))


def _ga_offspring(problem: Problem, n: int, eta_c: float, eta_m: float):
    """PlatEMO ``OperatorGA``: tournament on the fitness, SBX giving both children, PM."""
    lower, upper = problem.lower, problem.upper
    half = (n + 1) // 2

    def ga(key, pop, fitness):
        k_t, k_x, k_m = jax.random.split(key, 3)
        pool = operators.tournament(k_t, 2 * half, fitness)
        a, b = pop.x[pool[:half]], pop.x[pool[half:]]
        c1, c2 = operators.sbx_pair(k_x, a, b, lower, upper, eta=eta_c)
        kids = jnp.concatenate([c1, c2], axis=0)[:n]
        return operators.polynomial_mutation(k_m, kids, lower, upper, eta=eta_m)

    return ga


#: What :func:`make_cmoea_ms`'s numeric options accept.
_RULES = {"lam": opts.real(0.0, 1.0), "eta_c": opts.real(0.0), "eta_m": opts.real(0.0)}


def make_cmoea_ms(
    problem: Problem,
    pop_size: int,
    generations: int,
    *,
    lam: float = 0.5,
    eta_c: float = 20.0,
    eta_m: float = 20.0,
    variation: Callable | None = None,
    sampler: Callable[[jax.Array, int], jax.Array] | None = None,
    name: str = "cmoea-ms",
) -> Algorithm:
    """CMOEA-MS (Tian et al. 2021; PlatEMO ``CMOEA_MS.m``, GA operators), see the module doc.

    Args:
      problem: the problem.
      pop_size: ``N``.
      generations: ``T_max`` (the 10 % budget rule of the stage switch needs it).
      lam: ``lambda``, the feasible share of the pool above which stage 2 applies.
      eta_c, eta_m: SBX and polynomial mutation distribution indices.
      variation: optional ``variation(key, pop, ctx) -> (N, D)`` replacing tournament + GA;
        ``ctx`` is a :class:`~uavjax.engine.core.VariationContext` with ``push`` always
        ``False``, ``fitness`` ``(N,)`` and ``stage`` set.
      sampler: ``sampler(key, N) -> (N, D)`` initial decisions; default uniform in the box.
      name: name recorded in results.
    """
    opts.check(dict(lam=lam, eta_c=eta_c, eta_m=eta_m), _RULES)
    n = int(pop_size)
    if n < 4:
        raise ValueError(f"make_cmoea_ms needs pop_size >= 4, got {pop_size}")
    sampler = problem.sample if sampler is None else sampler
    ga = _ga_offspring(problem, n, eta_c, eta_m)
    stage1_fitness = _stage1_fitness

    def init(key, data=None):
        pop = problem.evaluate(problem.clip(sampler(key, n)), data)
        return CMOEAMSState(pop=pop, fitness=stage1_fitness(pop), t=jnp.int32(0),
                            stage=jnp.int32(1))

    def step(state: CMOEAMSState, key, data=None):
        if variation is None:
            x = ga(key, state.pop, state.fitness)
        else:
            ctx = VariationContext(t=state.t, push=jnp.bool_(False), data=data,
                                   fitness=state.fitness, stage=state.stage)
            x = problem.clip(variation(key, state.pop, ctx))
        q = concat(state.pop, problem.evaluate(x, data))
        t = state.t + 1
        cvn = normalised_cv(q.g, unevaluated(q.f, q.g))
        stage2 = (jnp.mean((cvn <= 0.0).astype(jnp.float32)) > lam) & (t + 1 >= 0.1 * generations)
        f = finite_objectives(q.f)
        fit = jnp.where(stage2, spea2_fitness(f, cvn), stage1_fitness(q))
        idx = environmental_selection(fit, f, n)
        return CMOEAMSState(pop=take(q, idx), fitness=fit[idx], t=t,
                            stage=jnp.where(stage2, 2, 1).astype(jnp.int32))

    def record(state: CMOEAMSState) -> dict:
        return {"stage": state.stage}

    return Algorithm(name=name, init=init, step=step, population=lambda s: s.pop, record=record,
                     data=problem.data)
