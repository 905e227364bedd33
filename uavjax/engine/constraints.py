"""Constraint handlers: plain constraint domination and the push-pull search (PPS).

A handler is a :class:`ConstraintHandler`, a NamedTuple of pure functions over its own state
pytree, which an algorithm composes without knowing its kind: ``update`` at the start of each
generation, ``judge`` to say who counts as infeasible, ``stage`` for the variation and the
replacement rules. :data:`DOMINATION` is Deb's constraint domination; :func:`pps` builds the
push-pull search below.

PPS (Fan et al., "Push and pull search for solving constrained multi-objective optimization
problems", Swarm Evol. Comput. 44, 2019; Algorithm 2 and Formulas 13-15 of Shen et al.,
Drones 5(4):144, 2021) runs in two stages:

* **push**: search as if unconstrained (Fan et al.), or with only a chosen subset of the
  constraints deciding feasibility (Shen et al.: the no-fly-zone constraint alone);
* **pull**: an epsilon-relaxed constraint ``CV <= epsilon(T)``, ``epsilon`` shrinking to 0
  by generation ``T_c``.

The switch happens once the ideal and nadir points have stalled (Formulas 13-14):

    r_T = max_i max( |z_i^T - z_i^old| / max(|z_i^old|, Delta),
                     |n_i^T - n_i^old| / max(|n_i^old|, Delta) ) <= delta

with ``z^T = min_j f(x_j)``, ``n^T = max_j f(x_j)`` over the population. On switching,
``epsilon(0) = max CV`` of the population, and from then on (Formula 15)

    epsilon(T) = (1 - tau) epsilon(T - 1)               if rf_T <  alpha
               = epsilon(0) (1 - T / T_c)^cp             if rf_T >= alpha

with ``rf_T`` the feasible share of the population; for ``T >= T_c``, ``epsilon = 0``.

Details fixed from PlatEMO's ``PPS.m`` (written by W. Li, an author of Fan et al.; the
paper's text leaves them open or prints them garbled):

* generations count from 1 (the first update is generation 1);
* the rate compares generation ``T`` with generation ``T - l + 1``, the oldest of the last
  ``l`` records kept in the ring buffer, from ``T = l`` on (before that ``r_T = 1``); the
  paper's Formula 14 reads ``k - l`` in the numerator and ``k - 1`` in the denominator, and
  Algorithm 2 starts at ``T > l``. The denominator uses the older record, with ``|.|`` as
  in the paper (PlatEMO omits the absolute value, which only matters for negative
  objectives);
* on the switching generation, ``epsilon(0)`` is set and Formula 15 is applied at once;
* ``rf_T`` is the share of members with ``CV <= 1e-6`` (``PPSParams.feasible_tol``);
* after ``T_c`` PlatEMO keeps whichever stage it was in (with ``epsilon = 0``); here the
  default ``pull_after_tc=True`` also ends the push stage there, so that every constraint
  decides feasibility in the last ``T_max - T_c`` generations even if the rate never fell
  below ``delta``. ``pull_after_tc=False`` is PlatEMO's behaviour.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from uavjax.engine import options as opts
from uavjax.engine.core import Population


class PPSParams(NamedTuple):
    """PPS settings; defaults are Table 3 of Shen et al. 2021.

    Attributes:
      generations: ``T_max``.
      tc_ratio: ``T_c = tc_ratio * T_max`` (Shen et al. 0.6; PlatEMO PPS 0.9).
      alpha: feasible-share threshold of Formula 15.
      delta: switch threshold on the change rate ``r_T``.
      tau: epsilon reduction of Formula 15 (Shen et al. 0.1; PlatEMO PPS 0.05).
      cp: exponent of Formula 15.
      l: history length of the change rate.
      small: ``Delta`` of Formula 14.
      feasible_tol: ``rf`` counts members with ``CV <= feasible_tol``.
      pull_after_tc: end the push stage at ``T_c`` (see the module docstring).
    """

    generations: int
    tc_ratio: float = 0.6
    alpha: float = 0.95
    delta: float = 0.1
    tau: float = 0.1
    cp: float = 2.0
    l: int = 20
    small: float = 1e-6
    feasible_tol: float = 1e-6
    pull_after_tc: bool = True


#: What each :class:`PPSParams` field accepts (checked by :func:`pps_params`).
PPS_RULES = {
    "tc_ratio": opts.real(0.0, 1.0, lo_open=True),  # T_c > 0: Formula 15 divides by it
    "alpha": opts.real(0.0),  # above 1: never the ramp, always the (1 - tau) branch
    "delta": opts.real(0.0),
    "tau": opts.real(0.0, 1.0),
    "cp": opts.real(0.0),
    "l": opts.integer(1, 1_000_000),  # a buffer of l generations: an allocatable size
    "small": opts.real(0.0, lo_open=True),
    "feasible_tol": opts.real(0.0),
    "pull_after_tc": opts.flag(),
}


class PPSState(NamedTuple):
    """The PPS search state (a pytree).

    Attributes:
      t: generation of the last update (0 before the first).
      push: ``True`` in the push stage.
      epsilon: current ``epsilon(T)``.
      epsilon0: ``epsilon(0)``, the max CV at the switch.
      ideal_hist, nadir_hist: ``(l, M)`` ring buffers; generation ``T`` is at slot
        ``(T - 1) % l``.
      rk: the last change rate ``r_T``.
    """

    t: jax.Array
    push: jax.Array
    epsilon: jax.Array
    epsilon0: jax.Array
    ideal_hist: jax.Array
    nadir_hist: jax.Array
    rk: jax.Array


def pps_init(n_obj: int, params: PPSParams) -> PPSState:
    """The state before generation 1: push stage, ``epsilon = 0``, empty history."""
    z = jnp.zeros((params.l, n_obj), jnp.float32)
    return PPSState(
        t=jnp.int32(0),
        push=jnp.bool_(True),
        epsilon=jnp.float32(0.0),
        epsilon0=jnp.float32(0.0),
        ideal_hist=z,
        nadir_hist=z,
        rk=jnp.float32(1.0),
    )


def pps_update(
    state: PPSState,
    F: jax.Array,
    cv: jax.Array,
    params: PPSParams,
    ideal: jax.Array | None = None,
    valid: jax.Array | None = None,
) -> PPSState:
    """One generation of Algorithm 2 (Shen et al.; lines 10-16 of their Algorithm 1).

    Called once per generation, at its start, on the current population.

    Args:
      state: the state after generation ``T - 1``.
      F: objectives ``(N, M)``.
      cv: total violations ``(N,)``.
      params: settings.
      ideal: optional ``(M,)`` ideal point to record instead of ``min F`` (PlatEMO's MOEA/D
        PPS records its running ideal over every evaluated solution).
      valid: optional ``(N,)`` mask of members to count (default all).

    Returns:
      The state of generation ``T = state.t + 1``.
    """
    t = state.t + 1
    if valid is None:
        valid = jnp.ones(cv.shape, bool)
    # Members the problem could not evaluate (cv = inf, see Problem.evaluate) say nothing of
    # the front's movement or of the largest violation to relax from.
    valid = valid & jnp.isfinite(cv)
    ideal_hist, nadir_hist, rk = _change_rate(state, t, F, params, ideal, valid)
    n_valid = jnp.maximum(jnp.sum(valid.astype(jnp.float32)), 1.0)
    rf = jnp.sum((valid & (cv <= params.feasible_tol)).astype(jnp.float32)) / n_valid
    max_cv = jnp.max(jnp.where(valid, cv, 0.0)).astype(jnp.float32)
    push, eps, eps0 = _stage_and_epsilon(state, t, rk, rf, max_cv, params)
    return PPSState(t=jnp.asarray(t, jnp.int32), push=push, epsilon=eps, epsilon0=eps0,
                    ideal_hist=ideal_hist, nadir_hist=nadir_hist, rk=rk)


def _change_rate(state: PPSState, t, F, params: PPSParams, ideal, valid):
    """Formulas 13-14: generation ``t``'s ideal and nadir points written into the ring
    buffers, and the change rate ``r_t`` against the oldest record kept (1 before ``t = l``).

    Returns ``(ideal_hist, nadir_hist, r_t)``."""
    l = params.l
    z = jnp.min(jnp.where(valid[:, None], F, jnp.inf), axis=0) if ideal is None else ideal
    nad = jnp.max(jnp.where(valid[:, None], F, -jnp.inf), axis=0)
    slot = (t - 1) % l
    ideal_hist = state.ideal_hist.at[slot].set(z.astype(jnp.float32))
    nadir_hist = state.nadir_hist.at[slot].set(nad.astype(jnp.float32))
    old = t % l  # slot of generation t - l + 1, the oldest record kept

    def rate(cur, prev):
        return jnp.max(jnp.abs(cur - prev) / jnp.maximum(jnp.abs(prev), params.small))

    rk = jnp.maximum(rate(ideal_hist[slot], ideal_hist[old]),
                     rate(nadir_hist[slot], nadir_hist[old]))
    rk = jnp.where(t >= l, rk, jnp.float32(1.0)).astype(jnp.float32)
    return ideal_hist, nadir_hist, rk


def _stage_and_epsilon(state: PPSState, t, rk, rf, max_cv, params: PPSParams):
    """Formula 15 and the switch: the stage of generation ``t`` (push until ``r_t <= delta``,
    and, with ``pull_after_tc``, not from ``T_c`` on), ``epsilon(t)`` and ``epsilon(0)``.

    Returns ``(push, epsilon, epsilon0)``."""
    tc = params.tc_ratio * params.generations
    before_tc = t < tc
    switch = before_tc & state.push & (rk <= params.delta)
    push = state.push & ~switch
    eps0 = jnp.where(switch, max_cv, state.epsilon0)
    eps_prev = jnp.where(switch, eps0, state.epsilon)
    shrink = (1.0 - params.tau) * eps_prev
    # (1 - t / T_c) > 0 here since t < T_c, so the power is finite.
    ramp = eps0 * jnp.maximum(1.0 - t / tc, 0.0) ** params.cp
    pulled = jnp.where(rf < params.alpha, shrink, ramp)
    eps = jnp.where(push, state.epsilon, pulled)
    eps = jnp.where(before_tc, eps, 0.0).astype(jnp.float32)
    if params.pull_after_tc:
        push = push & before_tc
    return push, eps, eps0


def pps_feasibility(
    state: PPSState,
    cv: jax.Array,
    g: jax.Array,
    push_constraints: tuple[int, ...] = (),
) -> tuple[jax.Array, jax.Array]:
    """Who counts as infeasible under PPS (Algorithm 5 of Shen et al., lines 4-13).

    * push stage: infeasible iff ``sum_{c in push_constraints} max(g_c, 0) > 0`` (Shen et
      al.: ``g5 > epsilon`` with ``epsilon = 0`` in the push stage); an empty tuple makes
      nobody infeasible, the original unconstrained push of Fan et al.;
    * pull stage: infeasible iff ``CV > epsilon``.

    Returns:
      ``(infeasible (N,) bool, order_cv (N,))``; infeasible members are ordered by the total
      ``CV`` (Algorithm 5 sets ``f := CV + f_max``).
    """
    if push_constraints:
        idx = jnp.asarray(push_constraints, jnp.int32)
        push_cv = jnp.sum(jnp.maximum(g[:, idx], 0.0), axis=1)
        push_bad = push_cv > 0.0
    else:
        push_bad = jnp.zeros(cv.shape, bool)
    # A member the problem could not evaluate (cv = inf) is infeasible in either stage.
    infeasible = jnp.where(state.push, push_bad, cv > state.epsilon) | ~jnp.isfinite(cv)
    return infeasible, cv


class ConstraintHandler(NamedTuple):
    """A constraint handler as pure functions over its state (a pytree).

    Attributes:
      init: ``init(n_obj) -> state``, the state before the first generation.
      update: ``update(state, pop, ideal=None) -> state``, called once per generation, at its
        start, on the current population; ``ideal`` optionally replaces ``min f`` as the
        recorded ideal point (MOEA/D records its running ideal).
      judge: ``judge(state, pop) -> (infeasible (N,) bool, order_cv (N,))``: who counts as
        infeasible, and the violation that orders them behind the feasible.
      stage: ``stage(state) -> (push, epsilon)``: bool scalar, ``True`` while the search
        ignores (some) constraints; the violation tolerated in the other stage.
      record: ``record(state) -> dict`` of scalars logged each generation.
    """

    init: Callable[[int], Any]
    update: Callable[..., Any]
    judge: Callable[[Any, Population], tuple[jax.Array, jax.Array]]
    stage: Callable[[Any], tuple[jax.Array, jax.Array]]
    record: Callable[[Any], dict]


def _domination_judge(state, pop: Population):
    return pop.cv > 0.0, pop.cv


#: Deb's constraint domination: infeasible iff ``CV > 0``, ordered by ``CV``; no state.
DOMINATION = ConstraintHandler(
    init=lambda n_obj: (),
    update=lambda state, pop, ideal=None: state,
    judge=_domination_judge,
    stage=lambda state: (jnp.bool_(False), jnp.float32(0.0)),
    record=lambda state: {},
)


def pps(params: PPSParams, push_constraints: tuple[int, ...] = ()) -> ConstraintHandler:
    """The push-pull search as a handler: :func:`pps_update` and :func:`pps_feasibility`.

    Args:
      params: PPS settings (``params.generations`` is ``T_max``).
      push_constraints: indices of the constraints that decide feasibility in the push stage
        (Shen et al.: the no-fly-zone constraint; ``()`` = the unconstrained push of Fan et al.).
    """
    push_constraints = tuple(int(c) for c in push_constraints)

    def update(state: PPSState, pop: Population, ideal=None) -> PPSState:
        return pps_update(state, pop.f, pop.cv, params, ideal=ideal)

    def judge(state: PPSState, pop: Population):
        return pps_feasibility(state, pop.cv, pop.g, push_constraints)

    return ConstraintHandler(
        init=lambda n_obj: pps_init(n_obj, params),
        update=update,
        judge=judge,
        stage=lambda state: (state.push, state.epsilon),
        record=lambda state: {"epsilon": state.epsilon, "push": state.push},
    )


def pps_params(generations: int, options: dict, **defaults) -> PPSParams:
    """:class:`PPSParams` for ``generations`` from ``defaults`` overridden by the PPS keys of
    ``options`` (``tc_ratio``, ``delta``...), which are removed from ``options``."""
    keys = set(PPSParams._fields) - {"generations"}
    chosen = {**defaults, **{k: options.pop(k) for k in list(options) if k in keys}}
    opts.check(chosen, PPS_RULES)
    if "l" in chosen and not isinstance(chosen["l"], jax.core.Tracer):
        chosen["l"] = int(chosen["l"])  # a buffer length: a shape, so a Python int (not a NumPy
        #                                 or JAX scalar, whole float or not)
    return PPSParams(generations=int(generations), **chosen)
