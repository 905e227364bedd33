"""Gradient polish of one path with optax: shorten it without breaking any limit.

The evolutionary search ends with good but slightly wavy paths. :func:`polish` refines the
chosen one by Adam (Kingma & Ba 2015, ``optax.adam``) on

    L(P) = f1(P) + mu * sum_i (g_i(P) + g_i(P)^2) + mu * (e(P) + e(P)^2),
    e(P) = max(f2(P) - (1 - 1e-4) f2(P0), 0)

with ``f1``, ``f2``, ``g_1..g_5`` from :func:`uavjax.problem.evaluate` under the scenario's
own constraint model, ``P0`` the input path and ``mu`` the ``penalty``. Each ``g_i`` is
already a hinge (0 where satisfied), so the penalty is 0 on the feasible set and pulls back
into it wherever a step leaves it: the linear part is an exact penalty (a large enough ``mu``
makes the constrained optimum a stationary point), the quadratic part smooths the pull. The
last term stops the shortening from raising the mean clearance ``f2`` above its start value.

* Only the free waypoints move (the start and end are fixed). They are optimised in
  box-normalised coordinates ``u = (p - lower) / (upper - lower)``, so one learning rate
  means the same fraction of the box on every axis, and are clipped to ``[0, 1]`` after every
  step (projected gradient), so every iterate lies in the box.
* ``steps`` Adam steps, learning rate ``lr`` with a cosine decay to 0, in one ``lax.scan``
  under ``jit`` (no Python loop; compiled once per scenario structure and ``steps``).
* The penalty and the feasibility test add to the scenario's own constraints a second
  evaluation under the certified ``safe`` model (exact zone test, proven terrain margin
  between its samples, launch leg only above the ground) with at least ``dense_samples``
  (40) samples per segment, and ``L_max`` only if the scenario's model has it. An iterate
  feasible there passes :func:`~uavjax.certify.certify` by construction; shortening a path
  is exactly what slips it between the paper model's 5 samples per segment.
* The scan keeps the best *acceptable* iterate: feasible (``cv == 0`` under the scenario's
  model and under the certified one) and no worse than the input on either objective
  (``f1 <= f1_0`` and ``f2 <= f2_0``), so the polished path weakly dominates the input and
  never trades one objective for the other. Among acceptable iterates the one with the
  smallest ``f1`` wins.
* Safety: if the input passes :func:`uavjax.problem.certify`, the polished path must pass it
  too (the paper model checks terrain and zones only at samples, and shortening a path is
  exactly what slips it between them), else it is rejected.

The result says whether the polished path was accepted; if not, ``path`` is the input,
unchanged, and the ``after_*`` fields describe the rejected candidate.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from uavjax.problem import certify, evaluate
from uavjax.scenarios import Scenario

__all__ = ["PolishResult", "polish", "acceptable"]


class PolishResult(NamedTuple):
    """Outcome of :func:`polish`.

    Attributes:
      path: ``(N_w, 3)`` the polished path if accepted, else the input path.
      before_objectives, after_objectives: ``(2,)`` ``(f1, f2)`` of the input and of the
        candidate (the best acceptable iterate, or the last iterate if none was acceptable).
      before_cv, after_cv: their constraint violations under the scenario's model.
      accepted: whether ``path`` is the candidate.
      candidate: ``(N_w, 3)`` the candidate, accepted or not.
      before_certified, after_certified: :func:`~uavjax.problem.certify` of input and
        candidate.
      reason: one line saying why the candidate was accepted or rejected.
    """

    path: np.ndarray
    before_objectives: np.ndarray
    after_objectives: np.ndarray
    before_cv: float
    after_cv: float
    accepted: bool
    candidate: np.ndarray
    before_certified: bool
    after_certified: bool
    reason: str


def acceptable(f: jax.Array, cv: jax.Array, f0: jax.Array) -> jax.Array:
    """The acceptance rule: feasible (``cv == 0``) and no objective worse than ``f0``."""
    return (cv == 0.0) & jnp.all(f <= f0, axis=-1)


def _certified_twin(scenario: Scenario, dense_samples: int) -> Scenario:
    """The scenario under the certified model, sampled at least ``dense_samples`` times per
    segment; ``L_max`` only where the scenario's own model has it."""
    return scenario.replace(
        constraint_model="safe",
        n_samples_safe=max(scenario.n_samples_safe, dense_samples),
        l_max=scenario.l_max if scenario.constraint_model == "safe" else jnp.float32(1e30),
    )


def _box(scenario: Scenario):
    """``to_path(u)`` from box-normalised free waypoints, and the inverse map of a path."""
    lo = scenario.lower.astype(jnp.float32)
    span = scenario.upper.astype(jnp.float32) - lo
    span = jnp.where(span > 0, span, 1.0)  # a flat box axis stays put (its u is clipped)
    start = scenario.start.astype(jnp.float32)[None]
    end = scenario.end.astype(jnp.float32)[None]

    def to_path(u):
        return jnp.concatenate([start, lo + u * span, end], axis=0)

    return to_path, lambda free: (free - lo) / span


def _scan(
    free0: jax.Array,
    scenario: Scenario,
    lr: jax.Array,
    penalty: jax.Array,
    steps: int,
    dense_samples: int,
):
    dense = _certified_twin(scenario, dense_samples)
    to_path, to_u = _box(scenario)
    ev0 = evaluate(to_path(to_u(free0)), scenario)
    f0 = ev0.objectives

    def loss(u):
        path = to_path(u)
        ev = evaluate(path, scenario)
        g = ev.constraints + evaluate(path, dense).constraints
        # The f2 guard aims a hair below f2_0, so that rounding does not decide acceptance.
        f2_excess = jnp.maximum(ev.objectives[1] - f0[1] * (1.0 - 1e-4), 0.0)
        value = ev.objectives[0] + penalty * (jnp.sum(g + g * g) + f2_excess + f2_excess**2)
        # cv of both models: an iterate counts as feasible only if both are 0.
        return value, ev._replace(cv=jnp.sum(g))

    opt = optax.chain(
        optax.scale_by_adam(),
        optax.scale_by_schedule(optax.cosine_decay_schedule(1.0, max(steps, 1))),
        optax.scale(-1.0),
    )
    u0 = jnp.clip(to_u(free0), 0.0, 1.0)

    def keep(u, ev, best_u, best_f1):
        better = acceptable(ev.objectives, ev.cv, f0) & (ev.objectives[0] < best_f1)
        return jnp.where(better, u, best_u), jnp.where(better, ev.objectives[0], best_f1)

    def step(carry, _):
        u, state, best_u, best_f1 = carry
        (_, ev), grad = jax.value_and_grad(loss, has_aux=True)(u)
        best_u, best_f1 = keep(u, ev, best_u, best_f1)
        upd, state = opt.update(grad, state, u)
        u = jnp.clip(u + lr * upd, 0.0, 1.0)
        return (u, state, best_u, best_f1), None

    # The input itself is the initial "best" only in value (f1_0): an iterate must beat it.
    carry = (u0, opt.init(u0), u0, f0[0])
    (u, _, best_u, best_f1), _ = jax.lax.scan(step, carry, None, length=steps)
    _, ev_last = loss(u)
    best_u, best_f1 = keep(u, ev_last, best_u, best_f1)
    found = best_f1 < f0[0]
    cand_u = jnp.where(found, best_u, u)
    ev_c = evaluate(to_path(cand_u), scenario)
    return to_path(cand_u), found, ev0.objectives, ev0.cv, ev_c.objectives, ev_c.cv


_scan_jit = jax.jit(_scan, static_argnames=("steps", "dense_samples"))


def polish(
    path: Any,
    scenario: Scenario,
    steps: int = 300,
    lr: float = 2e-3,
    penalty: float = 10.0,
    dense_samples: int = 40,
) -> PolishResult:
    """Refine ``path`` ``(N_w, 3)`` by Adam on ``f1`` plus a constraint penalty (see module doc).

    Args:
      path: ``(N_w, 3)``, start first, end last (they are kept as the scenario's).
      scenario: the scenario; its ``constraint_model`` defines feasibility.
      steps: Adam steps (static: one compilation per value).
      lr: peak learning rate, as a fraction of the box per step (2e-3 = 0.6 km on a 300 km
        axis, 8 m on a 4 km ceiling); cosine-decayed to 0.
      penalty: ``mu``, weight of the constraint penalty (and of the ``f2`` guard).
      dense_samples: terrain samples per segment of the certification-like second evaluation
        of the constraints (static).

    Returns:
      :class:`PolishResult`.
    """
    p = np.asarray(path, np.float32)
    if p.shape != (scenario.n_waypoints, 3):
        raise ValueError(f"path must have shape ({scenario.n_waypoints}, 3), got {p.shape}")
    from uavjax.engine.inputs import is_integer, is_real_number

    if not is_integer(steps) or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    if not is_integer(dense_samples) or dense_samples < 1:
        raise ValueError(f"dense_samples must be an integer >= 1, got {dense_samples!r}")
    if not (is_real_number(lr) and 0 < float(lr) < np.inf):
        raise ValueError(f"lr must be a finite number > 0, got {lr!r}")
    if not (is_real_number(penalty) and 0 <= float(penalty) < np.inf):
        raise ValueError(f"penalty must be a finite number >= 0, got {penalty!r}")
    if not np.all(np.isfinite(p)):
        raise ValueError("path has NaN or infinite coordinates")
    cand, found, f0, cv0, f1_, cv1 = _scan_jit(
        jnp.asarray(p[1:-1]), scenario, jnp.float32(lr), jnp.float32(penalty), steps=int(steps),
        dense_samples=int(dense_samples),
    )
    cand = np.asarray(cand)
    f0, f1_ = np.asarray(f0), np.asarray(f1_)
    cv0, cv1 = float(cv0), float(cv1)
    cert = certify(np.stack([p, cand]), scenario)
    before_cert, after_cert = (bool(c) for c in np.asarray(cert.certified))
    ok, reason = _verdict(bool(found), before_cert, after_cert, cert, f0, f1_, cv1)
    return PolishResult(
        path=cand if ok else p,
        before_objectives=f0,
        after_objectives=f1_,
        before_cv=cv0,
        after_cv=cv1,
        accepted=ok,
        candidate=cand,
        before_certified=before_cert,
        after_certified=after_cert,
        reason=reason,
    )


def _verdict(found, before_cert, after_cert, cert, f0, f1_, cv1) -> tuple[bool, str]:
    """Accept the candidate or say in one line why not."""
    if not found:
        return False, ("rejected: no iterate was feasible and better on f1 without a worse f2"
                       f" (last iterate cv = {cv1:.4g}, f = ({f1_[0]:.4f}, {f1_[1]:.4f}))")
    if before_cert and not after_cert:
        return False, ("rejected: the input is certified but the polished path is not ("
                       + "; ".join(cert.reasons(1)) + ")")
    return True, f"accepted: f1 {f0[0]:.4f} -> {f1_[0]:.4f}, f2 {f0[1]:.4f} -> {f1_[1]:.4f}, cv 0"
