"""The generational template shared by NSGA-II, NSGA-III, A-NSGA-III and their PPS variants.

The template composes three parts passed in, without knowing their kinds (as optax chains
``GradientTransformation``s and pymoo takes ``survival=``): a constraint handler
(:class:`~uavjax.engine.constraints.ConstraintHandler`), a variation operator and a
:class:`Survival`. One generation (Algorithm 1 of Shen et al. 2021, lines 10-23):

1. the constraint handler updates its state from the current population (for PPS:
   Algorithm 2, the push/pull switch and the epsilon schedule of Formulas 13-15);
2. the variation operator makes ``N`` offspring from the population;
3. parents and offspring are pooled (``2N``) and the handler says who counts as infeasible
   (constraint domination: ``CV > 0``; PPS push: the chosen constraints only; PPS pull:
   ``CV > epsilon``); infeasible members are ranked behind feasible ones by their CV
   (PlatEMO's NDSort treatment);
4. environmental selection keeps ``N``: NSGA-II (ranks then crowding distance, Deb et al.
   2002), NSGA-III (reference-point niching, Deb & Jain 2014) or A-NSGA-III (the same with
   adaptive reference points, Jain & Deb 2014).

Algorithms differ only in which pieces they compose (see :mod:`uavjax.engine.algorithms` and
:mod:`uavjax.algorithms.uav`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from uavjax.engine import operators, refpoints, sorting, survival
from uavjax.engine.constraints import DOMINATION, ConstraintHandler
from uavjax.engine.core import Algorithm, Population, Problem, VariationContext, concat, take

Variation = Callable[[jax.Array, Population, VariationContext], jax.Array]


class Survival(NamedTuple):
    """An environmental selection as pure functions over its own state (a pytree).

    Attributes:
      init: ``init(pop_size, n_obj) -> state`` (reference points, or ``()``).
      select: ``select(key, pool, infeasible, order_cv, ideal, state, n) -> (idx, state)``:
        the ``n`` survivors of the pooled parents and offspring (int32 indices, ascending)
        and the next state. ``ideal`` is the best objective value seen among members counted
        feasible, ``inf`` where none was.
      record: ``record(state) -> dict`` of scalars logged each generation.
    """

    init: Callable[[int, int], Any]
    select: Callable[..., tuple[jax.Array, Any]]
    record: Callable[[Any], dict]


@functools.cache
def _reference_layout(pop_size: int, n_obj: int):
    """Das-Dennis points for ``N`` members, their gap and count (fixed by ``N`` and ``M``)."""
    points, gap = refpoints.das_dennis(pop_size, n_obj)
    return points, gap, int(points.shape[0])


def _or_min(ideal: jax.Array, f: jax.Array) -> jax.Array:
    # Until some member counts as feasible, the ideal point is that of the members at hand.
    return jnp.where(jnp.isfinite(ideal), ideal, jnp.nanmin(f, axis=0))


def _nsga2_select(key, pool, infeasible, order_cv, ideal, state, n):
    return survival.nsga2_select(key, pool.f, order_cv, infeasible, n), state


def _nsga3_select(key, pool, infeasible, order_cv, ideal, refs, n):
    idx = survival.nsga3_select(key, pool.f, order_cv, infeasible, n, refs, _or_min(ideal, pool.f))
    return idx, refs


def _ansga3_select(key, pool, infeasible, order_cv, ideal, refs, n):
    """NSGA-III survival, then the reference points adapted to the survivors (Jain & Deb)."""
    idx, refs = _nsga3_select(key, pool, infeasible, order_cv, ideal, refs, n)
    f = pool.f[idx]
    _, gap, n_original = _reference_layout(n, f.shape[1])
    fn = refpoints.normalise(f, jnp.ones((n,), bool), _or_min(ideal, f))
    return idx, refpoints.adapt(refs, fn, gap, n_original)


def _refs_init(pop_size: int, n_obj: int, extra: int):
    points, _, n_original = _reference_layout(pop_size, n_obj)
    return refpoints.init_refpoints(points, n_original + extra * pop_size)


#: NSGA-II (Deb et al. 2002): ranks, then crowding distance.
NSGA2 = Survival(init=lambda pop_size, n_obj: (), select=_nsga2_select, record=lambda s: {})

#: NSGA-III (Deb & Jain 2014): reference-point niching on Das-Dennis points.
NSGA3 = Survival(init=lambda pop_size, n_obj: _refs_init(pop_size, n_obj, 0),
                 select=_nsga3_select, record=lambda s: {})

#: A-NSGA-III (Jain & Deb 2014): NSGA-III with adaptive reference points. After each
#: adaptation at most ``N`` added points survive (unassociated ones are removed); the slack of
#: ``2N`` slots holds the candidates of the expansion rounds before removal.
ANSGA3 = Survival(init=lambda pop_size, n_obj: _refs_init(pop_size, n_obj, 2),
                  select=_ansga3_select,
                  record=lambda refs: {"n_refs": jnp.sum(refs.valid.astype(jnp.int32))})


class GAState(NamedTuple):
    pop: Population
    t: jax.Array  # generations completed
    handler: Any  # the constraint handler's state
    selection: Any  # the survival's state
    ideal: jax.Array  # (M,) best objective values seen among members counted feasible


def ga_variation(problem: Problem, tournament_on: str = "cv", eta_c: float = 20.0,
                 eta_m: float = 20.0) -> Variation:
    """Binary tournament, SBX and polynomial mutation (PlatEMO's ``OperatorGAhalf``).

    ``tournament_on="cv"`` compares CV (PlatEMO NSGA-III); ``"rank_crowding"`` compares
    constrained non-dominated rank, then crowding distance (PlatEMO NSGA-II).
    """

    def variation(key, pop, ctx):
        k1, k2, k3, k4 = jax.random.split(key, 4)
        n = pop.x.shape[0]
        if tournament_on == "rank_crowding":
            ranks = sorting.nd_rank(pop.f, pop.cv)
            crowd = sorting.crowding_distance(pop.f, ranks)
            crit = (ranks.astype(jnp.float32), -crowd)
        else:
            crit = (pop.cv,)
        ia = operators.tournament(k1, n, *crit)
        ib = operators.tournament(k2, n, *crit)
        child = operators.sbx(k3, pop.x[ia], pop.x[ib], problem.lower, problem.upper, eta=eta_c)
        return operators.polynomial_mutation(k4, child, problem.lower, problem.upper, eta=eta_m)

    return variation


def _update_ideal(ideal, pop, infeasible):
    f = jnp.where(infeasible[:, None], jnp.inf, pop.f)
    return jnp.minimum(ideal, jnp.min(f, axis=0))


def make_ga(
    problem: Problem,
    pop_size: int,
    *,
    name: str,
    survival: Survival,
    constraints: ConstraintHandler = DOMINATION,
    variation: Variation | None = None,
    sampler: Callable[[jax.Array, int], jax.Array] | None = None,
) -> Algorithm:
    """Compose a generational algorithm from its parts.

    Args:
      problem: the problem.
      pop_size: ``N``.
      name: registry name recorded in results.
      survival: the environmental selection, e.g. :data:`NSGA2`, :data:`NSGA3`,
        :data:`ANSGA3`.
      constraints: the constraint handler, e.g.
        :data:`~uavjax.engine.constraints.DOMINATION` or
        :func:`~uavjax.engine.constraints.pps`.
      variation: ``variation(key, pop, ctx) -> offspring decisions (N, D)``, ``ctx`` a
        :class:`~uavjax.engine.core.VariationContext`. Default: tournament on CV + SBX + PM.
      sampler: ``sampler(key, N) -> (N, D)`` initial decisions; default uniform in the box.
    """
    n, m = int(pop_size), problem.n_obj
    variation = ga_variation(problem) if variation is None else variation
    sampler = problem.sample if sampler is None else sampler
    selection0 = survival.init(n, m)

    def init(key, data=None):
        pop = problem.evaluate(problem.clip(sampler(key, n)), data)
        h = constraints.init(m)
        infeasible, _ = constraints.judge(h, pop)
        ideal = _update_ideal(jnp.full((m,), jnp.inf, jnp.float32), pop, infeasible)
        return GAState(pop=pop, t=jnp.int32(0), handler=h, selection=selection0, ideal=ideal)

    def step(state: GAState, key, data=None):
        k_var, k_sel = jax.random.split(key)
        h = constraints.update(state.handler, state.pop)
        push, _ = constraints.stage(h)
        ctx = VariationContext(t=state.t, push=push, data=data)
        x = problem.clip(variation(k_var, state.pop, ctx))
        pool = concat(state.pop, problem.evaluate(x, data))
        infeasible, order_cv = constraints.judge(h, pool)
        ideal = _update_ideal(state.ideal, pool, infeasible)
        idx, selection = survival.select(k_sel, pool, infeasible, order_cv, ideal,
                                         state.selection, n)
        return GAState(pop=take(pool, idx), t=state.t + 1, handler=h, selection=selection,
                       ideal=ideal)

    def record(state: GAState) -> dict:
        return {**constraints.record(state.handler), **survival.record(state.selection)}

    return Algorithm(name=name, init=init, step=step, population=lambda s: s.pop, record=record,
                     data=problem.data)
