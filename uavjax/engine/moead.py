"""PPS on MOEA/D: the original push-pull search of Fan et al. 2019 (PlatEMO ``PPS.m``).

MOEA/D (Zhang & Li, IEEE TEVC 2007) decomposes the problem into ``N`` scalar subproblems,
one per Das-Dennis weight vector ``w_i`` (PlatEMO ``UniformPoint``, coordinates floored at
``1e-6``), each with the Tchebycheff function

    g(x | w, z) = max_m |f_m(x) - z_m| w_m

and a neighbourhood ``B(i)`` of the ``T`` closest weight vectors (``T = ceil(N / 10)``,
itself included). One generation visits the subproblems ``i = 1..N`` in order; for each,
following PlatEMO ``PPS.m`` (written by W. Li, an author of Fan et al.):

1. the mating pool ``P`` is a random permutation of ``B(i)`` with probability
   ``neighbour_prob`` (PlatEMO's ``delta``, 0.9), else of the whole population;
2. one offspring ``y = x_i + F (x_P1 - x_P2)`` (PlatEMO ``OperatorDE``: ``CR = 1``,
   ``F = 0.5``) then polynomial mutation (``eta_m = 20``, rate ``1 / D``), evaluated;
3. the ideal point ``z`` becomes ``min(z, f(y))`` (a running minimum over every evaluated
   solution, infeasible ones included);
4. ``y`` replaces the first ``nr`` (2) members ``j`` of ``P``, in ``P``'s order, for which

   * push stage: ``g(y | w_j) <= g(x_j | w_j)`` (constraints ignored);
   * pull stage (the improved epsilon constraint handling of Fan et al.):
     ``(g(y) <= g(x_j) and ((CV_j <= eps and CV_y <= eps) or CV_j == CV_y)) or CV_y < CV_j``.

The sequence is inherently sequential (subproblem ``i + 1`` may mate with what subproblem
``i`` just wrote), so a generation is a ``lax.fori_loop`` over the subproblems whose body
makes, evaluates and places one offspring; all random draws of the generation are made
before the loop. ``batched=True`` selects a documented variant: all ``N`` offspring are made
from the population at the start of the generation and evaluated in one batch, and only the
replacement (cheap) stays sequential; it is faster on accelerators but is not PlatEMO's
algorithm.

At the start of each generation the constraint handler is updated with ``z`` as the recorded
ideal point; the default handler is PPS (:func:`~uavjax.engine.constraints.pps`) with the
population's maximum as the nadir and PlatEMO's settings (:data:`PLATEMO_PPS`):
``T_c = 0.9 T_max``, ``tau = 0.05``, ``alpha = 0.95``, ``delta = 0.1`` on the change rate,
``l = 20``, ``cp = 2``, and the stage left as it is after ``T_c`` (``pull_after_tc=False``).
Any other :class:`~uavjax.engine.constraints.ConstraintHandler` composes the same way: its
``stage`` gives the replacement rule (push or pull) and the pull stage's ``eps``.

**Archive and output.** PlatEMO keeps an archive of at most ``N`` feasible non-dominated
solutions (``archive.m``): each generation the archive and the population are pooled, the
members with every ``g <= 0`` kept, their first non-dominated front taken, and, if it holds
more than ``N``, the ``N`` of largest crowding distance (one sort, not iterative). PlatEMO's
output population at the end is this archive. Here the archive is a fixed-capacity
population with a validity mask, and :attr:`Algorithm.population` returns it with the empty
slots filled by the current population's members in the same slots. Those fillers are
infeasible, dominated by the archive, or copies of archive members (every feasible
non-dominated population member enters the archive unless crowding truncates it), so the
first front of the feasible members, and every metric on it, is the archive's. One
departure: PlatEMO's pool holds a member twice when it sits in both the archive and the
population, and NDSort keeps both copies; here exact duplicates (equal decisions) are kept
once, so the archive's ``N`` slots hold distinct solutions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.engine import core, operators, sorting
from uavjax.engine import options as opts
from uavjax.engine.constraints import ConstraintHandler, pps, pps_params
from uavjax.engine.core import Algorithm, Population, Problem, VariationContext, concat, take
from uavjax.engine.refpoints import das_dennis

#: PlatEMO ``PPS.m``'s push-pull settings (the keyword arguments of :func:`pps_params`).
PLATEMO_PPS = {"tc_ratio": 0.9, "alpha": 0.95, "delta": 0.1, "tau": 0.05, "cp": 2.0, "l": 20,
               "pull_after_tc": False}


class PPSMoeadState(NamedTuple):
    """State of MOEA/D-PPS.

    Attributes:
      pop: the ``N`` subproblems' current solutions (member ``i`` is subproblem ``i``'s).
      z: running ideal point ``(M,)``.
      handler: the constraint handler's state (the push-pull state by default).
      arch: archive population ``(N, ...)``.
      arch_valid: ``(N,)`` which archive slots hold a solution.
      t: generations completed.
    """

    pop: Population
    z: jax.Array
    handler: Any
    arch: Population
    arch_valid: jax.Array
    t: jax.Array


def tchebycheff(F: jax.Array, W: jax.Array, z: jax.Array) -> jax.Array:
    """``max_m |F_m - z_m| W_m`` row-wise (``F``, ``W`` broadcastable to ``(K, M)``); +inf
    for a member the problem could not evaluate (NaN), so that any other replaces it."""
    v = jnp.max(jnp.abs(F - z) * W, axis=-1)
    return jnp.where(jnp.isnan(v), jnp.inf, v)


def archive_update(
    arch: Population,
    arch_valid: jax.Array,
    pop: Population,
    capacity: int,
    dedupe: bool = True,
) -> tuple[Population, jax.Array]:
    """PlatEMO ``PPS/archive.m`` with fixed shapes (see the module docstring).

    Pools ``arch`` (valid slots) and ``pop``, keeps feasible (``CV <= 0``, i.e. every
    ``g <= 0``) members of the first non-dominated front, and truncates to ``capacity`` by
    descending crowding distance (stable: ties keep pool order).

    Returns:
      ``(archive (capacity, ...), valid (capacity,))``.
    """
    cand = concat(arch, pop)
    n = cand.cv.shape[0]
    ok = jnp.concatenate([arch_valid, jnp.ones(pop.cv.shape, bool)]) & (cand.cv <= 0.0)
    if dedupe:
        same = jnp.all(cand.x[:, None, :] == cand.x[None, :, :], axis=-1)
        earlier = jnp.arange(n)[:, None] < jnp.arange(n)[None, :]  # [i, j]: i before j
        dup = jnp.any(same & earlier & ok[:, None], axis=0)
        ok = ok & ~dup
    ranks = sorting.nd_rank(cand.f, valid=ok)
    front = ok & (ranks == 0)
    crowd = sorting.crowding_distance(cand.f, jnp.where(front, 0, 1))
    key = jnp.where(front, -crowd, jnp.inf)
    order = jnp.argsort(key, stable=True)[:capacity]
    return take(cand, order), front[order]


def _neighbours(W: np.ndarray, T: int) -> np.ndarray:
    """``(N, N)`` bool: ``[i, j]`` when ``w_j`` is among the ``T`` closest to ``w_i``."""
    n = W.shape[0]
    dist = np.linalg.norm(W[:, None, :] - W[None, :, :], axis=-1)
    B = np.argsort(dist, axis=1, kind="stable")[:, :T]
    is_nb = np.zeros((n, n), bool)
    is_nb[np.arange(n)[:, None], B] = True
    return is_nb


def _mating_pools(key, is_nb: jax.Array, T: int, neighbour_prob: float):
    """Row ``i``: subproblem ``i``'s mating pool first (permuted neighbours with probability
    ``neighbour_prob``, else everyone), then the rest, so that each row is a permutation and
    scatters stay distinct. Returns ``(P (N, N) int32, pool_len (N,))``."""
    k_nb, k_perm = key
    n = is_nb.shape[0]
    use_nb = jax.random.uniform(k_nb, (n,)) < neighbour_prob
    u = jax.random.uniform(k_perm, (n, n))
    u = jnp.where(use_nb[:, None] & ~is_nb, 1.0 + u, u)
    return jnp.argsort(u, axis=1).astype(jnp.int32), jnp.where(use_nb, T, n)


def _replaced(pop: Population, off: Population, p, w, z, stage, in_pool, nr: int):
    """``(N,)`` bool: the subproblems of pool ``p`` that offspring ``off`` replaces.

    The first ``nr`` members of ``p`` (in ``p``'s order, within ``in_pool``) that ``off``
    betters: push stage, a Tchebycheff value at most theirs; pull stage, Fan et al.'s
    improved epsilon rule with the handler's ``eps``.
    """
    push, eps = stage
    # A member the problem could not evaluate (a NaN constraint beside finite objectives
    # too) never replaces one it could, not even in the push stage, which ignores violations.
    g_old = jnp.where(core.unevaluated(pop.f[p], pop.g[p]), jnp.inf, tchebycheff(pop.f[p], w, z))
    g_new = jnp.where(core.unevaluated(off.f, off.g), jnp.inf, tchebycheff(off.f, w, z))
    cv_old, cv_new = pop.cv[p], off.cv[0]
    better = g_old >= g_new
    pull = (better & (((cv_old <= eps) & (cv_new <= eps)) | (cv_old == cv_new))) | (cv_new < cv_old)
    cond = jnp.where(push, better, pull) & in_pool
    sel = cond & (jnp.cumsum(cond.astype(jnp.int32)) <= nr)
    return jnp.zeros(pop.cv.shape, bool).at[p].set(sel)


def _put(replace: jax.Array, pop: Population, off: Population) -> Population:
    """``pop`` with the members under ``replace`` set to the single member ``off``."""

    def put(a, o):
        return jnp.where(replace.reshape(replace.shape + (1,) * (a.ndim - 1)), o, a)

    return jax.tree_util.tree_map(put, pop, off)


class _Moead(NamedTuple):
    """The fixed parts of one MOEA/D-PPS (what :func:`make_pps` settles before any run)."""

    problem: Problem
    W: jax.Array  # (N, M) weight vectors
    is_nb: jax.Array  # (N, N) neighbourhoods
    T: int
    nr: int
    neighbour_prob: float
    constraints: ConstraintHandler
    de: Callable  # de(key, x_i, x_a, x_b) -> y, the default offspring of one subproblem
    batched: bool
    dedupe: bool
    variation: Callable | None
    sampler: Callable


def _init(mo: _Moead, key, data=None) -> PPSMoeadState:
    n = mo.W.shape[0]
    pop = mo.problem.evaluate(mo.problem.clip(mo.sampler(key, n)), data)
    arch, valid = archive_update(pop, jnp.zeros((n,), bool), pop, n, mo.dedupe)
    return PPSMoeadState(pop=pop, z=jnp.nanmin(pop.f, axis=0), handler=mo.constraints.init(pop.f.shape[1]),
                         arch=arch, arch_valid=valid, t=jnp.int32(0))


def _offspring_batch(mo: _Moead, key, state: PPSMoeadState, h, P, data) -> Population:
    """All ``N`` offspring from the population at the start of the generation, evaluated."""
    if mo.variation is not None:
        ctx = VariationContext(t=state.t, push=mo.constraints.stage(h)[0], data=data,
                               parents=P[:, :2])
        xo = mo.problem.clip(mo.variation(key, state.pop, ctx))
    else:
        keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(P.shape[0]))
        x = state.pop.x
        xo = jax.vmap(mo.de)(keys, x, x[P[:, 0]], x[P[:, 1]])
    return mo.problem.evaluate(xo, data)


def _step(mo: _Moead, state: PPSMoeadState, key, data=None) -> PPSMoeadState:
    """One generation: the handler's update, the mating pools, then the subproblems in order."""
    n = mo.W.shape[0]
    ar = jnp.arange(n)
    k_nb, k_perm, k_off = jax.random.split(key, 3)
    h = mo.constraints.update(state.handler, state.pop, ideal=state.z)
    stage = mo.constraints.stage(h)
    P, pool_len = _mating_pools((k_nb, k_perm), mo.is_nb, mo.T, mo.neighbour_prob)
    batch = _offspring_batch(mo, k_off, state, h, P, data) if mo.batched else None

    def visit(i, carry):  # subproblem i: one offspring, evaluated, placed
        pop, z = carry
        p = P[i]
        if mo.batched:
            off = take(batch, i[None])
        else:
            y = mo.de(jax.random.fold_in(k_off, i), pop.x[i], pop.x[p[0]], pop.x[p[1]])
            off = mo.problem.evaluate(y[None], data)
        z = jnp.fmin(z, off.f[0])
        replace = _replaced(pop, off, p, mo.W[p], z, stage, ar < pool_len[i], mo.nr)
        return _put(replace, pop, off), z

    pop, z = jax.lax.fori_loop(0, n, visit, (state.pop, state.z))
    arch, valid = archive_update(state.arch, state.arch_valid, pop, n, mo.dedupe)
    return PPSMoeadState(pop=pop, z=z, handler=h, arch=arch, arch_valid=valid, t=state.t + 1)


def _population(state: PPSMoeadState) -> Population:
    """The archive, its empty slots filled by the population's members in the same slots."""

    def pick(a, p):
        return jnp.where(state.arch_valid.reshape(state.arch_valid.shape + (1,) * (a.ndim - 1)), a, p)

    return jax.tree_util.tree_map(pick, state.arch, state.pop)


def _record(mo: _Moead, state: PPSMoeadState) -> dict:
    return {**mo.constraints.record(state.handler),
            "archive_size": jnp.sum(state.arch_valid, dtype=jnp.int32)}


def _de_offspring(problem: Problem, F: float, CR: float, eta_m: float, pm_prob):
    """PlatEMO ``OperatorDE`` (``y = x_i + F (x_a - x_b)``, no ``jrand``) then PM."""
    lower, upper = problem.lower, problem.upper

    def de(key, x_i, x_a, x_b):
        k1, k2 = jax.random.split(key)
        y = operators.de_rand_1(k1, x_i[None], x_i[None], x_a[None], x_b[None], lower, upper,
                                F=F, CR=CR, jrand=False)
        return operators.polynomial_mutation(k2, y, lower, upper, eta=eta_m, prob=pm_prob)[0]

    return de


#: What :func:`make_pps`'s numeric and boolean options accept.
_RULES = {
    "T": opts.integer(2, optional=True), "nr": opts.integer(1),
    "neighbour_prob": opts.real(0.0, 1.0), "F": opts.real(0.0), "CR": opts.real(0.0, 1.0),
    "eta_m": opts.real(0.0), "pm_prob": opts.real(0.0, 1.0, optional=True),
    "batched": opts.flag(), "dedupe_archive": opts.flag(),
}


def make_pps(
    problem: Problem,
    pop_size: int,
    generations: int,
    *,
    T: int | None = None,
    nr: int = 2,
    neighbour_prob: float = 0.9,
    F: float = 0.5,
    CR: float = 1.0,
    eta_m: float = 20.0,
    pm_prob: float | None = None,
    constraints: ConstraintHandler | None = None,
    batched: bool = False,
    dedupe_archive: bool = True,
    variation: Callable | None = None,
    sampler: Callable[[jax.Array, int], jax.Array] | None = None,
    name: str = "pps",
) -> Algorithm:
    """MOEA/D with push-pull search (Fan et al. 2019; PlatEMO ``PPS.m``), see the module doc.

    Args:
      problem: the problem.
      pop_size: requested ``N`` (at least the number of objectives ``M >= 2``); the
        population has as many members as Das-Dennis weight vectors ``<= pop_size`` (PlatEMO
        ``UniformPoint``; exactly ``pop_size`` for ``M = 2``).
      generations: ``T_max`` (sets ``T_c = tc_ratio T_max`` of the default handler).
      T: neighbourhood size (default ``ceil(N / 10)``, at least 2).
      nr: most subproblems one offspring may replace.
      neighbour_prob: probability of mating within the neighbourhood (PlatEMO's ``delta``).
      F, CR: DE scale factor and crossover rate.
      eta_m, pm_prob: polynomial mutation index and per-variable rate (default ``1 / D``).
      constraints: the constraint handler; default PPS with :data:`PLATEMO_PPS`.
      batched: make and evaluate the generation's offspring in one batch (a variant, see the
        module docstring).
      dedupe_archive: keep exact duplicates out of the archive.
      variation: optional ``variation(key, pop, ctx) -> (N, D)``: row ``i`` is subproblem
        ``i``'s offspring, made from the population at the start of the generation (implies
        ``batched``); ``ctx`` is a :class:`~uavjax.engine.core.VariationContext` whose
        ``parents`` ``(N, 2)`` are the two mating partners PlatEMO would use.
      sampler: ``sampler(key, N) -> (N, D)`` initial decisions; default uniform in the box.
      name: name recorded in results.
    """
    opts.check(dict(T=T, nr=nr, neighbour_prob=neighbour_prob, F=F, CR=CR, eta_m=eta_m,
                    pm_prob=pm_prob, batched=batched, dedupe_archive=dedupe_archive), _RULES)
    m = problem.n_obj
    if m < 2:  # one weight vector whatever the population: no decomposition to make
        raise opts.OptionError(f"needs at least 2 objectives (MOEA/D decomposes the front), the "
                               f"problem has {m}")
    if int(pop_size) < m:  # Das-Dennis gives at least the m corners
        raise opts.OptionError(f"pop_size must be at least the number of objectives ({m}) for "
                               f"its weight vectors, got {pop_size}")
    W, _ = das_dennis(int(pop_size), m)
    n = int(W.shape[0])
    if n < 3:
        raise opts.OptionError(f"needs at least 3 weight vectors, got {n} for pop_size={pop_size}")
    T = max(2, math.ceil(n / 10)) if T is None else int(T)
    if not 2 <= T <= n:  # n is known only now: the option's rule checked the rest
        raise opts.OptionError(f"option T: must be an integer in [2, {n}] (the population), got {T}")
    if constraints is None:
        constraints = pps(pps_params(generations, {}, **PLATEMO_PPS))
    mo = _Moead(problem=problem, W=jnp.asarray(W, jnp.float32), is_nb=jnp.asarray(_neighbours(W, T)),
                T=T, nr=nr, neighbour_prob=neighbour_prob, constraints=constraints,
                de=_de_offspring(problem, F, CR, eta_m, pm_prob),
                batched=batched or variation is not None, dedupe=dedupe_archive,
                variation=variation, sampler=problem.sample if sampler is None else sampler)
    return Algorithm(name=name, init=functools.partial(_init, mo), step=functools.partial(_step, mo),
                     population=_population, record=functools.partial(_record, mo),
                     data=problem.data)
