"""The engine's vocabulary: a constrained problem, a population, an algorithm.

Conventions follow pymoo: minimise every objective; inequality constraints ``g <= 0`` are
satisfied; the constraint violation is ``CV = sum(max(g, 0))``.

An algorithm is a pair of pure functions over a state pytree (the optax / evosax pattern):
``init(key, data) -> state`` and ``step(state, key, data) -> state``, plus ``population(state)``
to read the current population and ``record(state)`` for a fixed-shape dict logged each
generation. ``data`` is the problem's data (a scenario, say), passed to every call as evosax
passes ``params``: a compiled step runs on any data of the same structure. The runner
(:mod:`uavjax.engine.runner`) scans ``step`` over generations and vmaps over runs.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class Population(NamedTuple):
    """A population as arrays with a leading member axis ``N``.

    Attributes:
      x: decisions ``(N, D)``.
      f: objectives ``(N, M)``.
      g: raw inequality constraints ``(N, G)``, ``g <= 0`` satisfied.
      cv: total violation ``(N,)`` = ``sum(max(g, 0))``.
      aux: optional problem-specific pytree with leading axis ``N`` (``None`` if unused);
        selection carries it along with its member.
    """

    x: jax.Array
    f: jax.Array
    g: jax.Array
    cv: jax.Array
    aux: Any = None


def take(pop: Population, idx: jax.Array) -> Population:
    """Members ``idx`` of ``pop`` (every leaf, ``aux`` included, gathered on axis 0)."""
    return jax.tree_util.tree_map(lambda a: a[idx], pop)


def concat(a: Population, b: Population) -> Population:
    """Members of ``a`` followed by those of ``b``."""
    return jax.tree_util.tree_map(lambda u, v: jnp.concatenate([u, v], axis=0), a, b)


def unevaluated(f: jax.Array, g: jax.Array) -> jax.Array:
    """``(N,)`` bool: the members the problem could not evaluate, whose objectives hold NaN or
    an infinity, or whose constraints hold NaN. They are infeasible (``cv = inf``) and the
    worst of all: no comparison with NaN could rank or remove them, and an infinite objective
    would break every normalisation of the objectives. (An infinite violation ``g = +inf`` is
    an evaluation: ``cv`` is then ``inf`` by its sum.)"""
    return jnp.any(~jnp.isfinite(f), axis=-1) | jnp.any(jnp.isnan(g), axis=-1)


def violation(g: jax.Array) -> jax.Array:
    """``CV = sum(max(g, 0))`` over the last axis."""
    return jnp.sum(jnp.maximum(g, 0.0), axis=-1)


def _bound(label: str, value: Any) -> np.ndarray:
    """A bound as float64 (checked, then cast to float32, by the caller), or a ValueError
    naming it."""
    if value is None:  # NumPy would make it a 0-d NaN, reported as a shape
        raise ValueError(f"Problem {label}: must be an array of numbers, got None")
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"Problem {label}: must be an array of numbers, got {str(value)[:60]}") from None


class Problem:
    """A box-bounded constrained multi-objective problem.

    Args:
      evaluate: maps one decision vector ``x (D,)`` to ``(f (M,), g (G,))`` or
        ``(f, g, aux)``; must be jittable and vmappable. ``g <= 0`` is feasible. A problem
        without constraints returns ``g`` of shape ``(0,)``. A member whose ``f`` or ``g``
        holds NaN (``evaluate`` undefined there), or whose ``f`` holds an infinity, gets
        ``cv = inf``: infeasible, and ranked below every member the problem could evaluate,
        in every algorithm. With ``data``
        given it is called as ``evaluate(x, data)``.
      lower, upper: box bounds ``(D,)``.
      name: optional label.
      data: optional pytree of arrays the evaluation reads (e.g. a scenario): the default
        data of the algorithms built on this problem. Algorithms take it as an argument
        (``step(state, key, data)``), never as a constant, so problems that differ only in
        such data share one compiled program.
    """

    def __init__(
        self,
        evaluate: Callable[..., tuple],
        lower: Any,
        upper: Any,
        name: str | None = None,
        data: Any = None,
    ) -> None:
        lower, upper = _bound("lower", lower), _bound("upper", upper)
        if lower.ndim != 1 or upper.shape != lower.shape:
            raise ValueError(
                f"Problem bounds must be 1-D and of equal shape, got lower {lower.shape} "
                f"and upper {upper.shape}"
            )
        if lower.size == 0:
            raise ValueError("Problem needs at least one decision variable")
        for label, b in (("lower", lower), ("upper", upper)):
            bad = ~(np.abs(b) <= np.finfo(np.float32).max)  # NaN, inf, or inf in float32
            if np.any(bad):
                i = int(np.argmax(bad))
                raise ValueError(f"Problem {label}[{i}]: must be a finite float32 number, got "
                                 f"{b[i]:g}" + (" (beyond float32's range, 3.4e38)"
                                                if np.isfinite(b[i]) else ""))
        lower, upper = lower.astype(np.float32), upper.astype(np.float32)
        if np.any(lower > upper):
            bad = int(np.argmax(lower > upper))
            raise ValueError(f"Problem bounds: lower[{bad}] = {lower[bad]} > upper[{bad}] = {upper[bad]}")
        with np.errstate(over="ignore"):
            span = upper - lower
        if not np.all(np.isfinite(span)):
            bad = int(np.argmax(~np.isfinite(span)))
            raise ValueError(f"Problem bounds: upper[{bad}] - lower[{bad}] = {upper[bad]} - ({lower[bad]}) "
                             "overflows float32 (the sample draws lower + u (upper - lower))")
        if not callable(evaluate):
            raise TypeError("Problem evaluate must be callable")
        self._evaluate = evaluate
        self.lower = lower
        self.upper = upper
        self.name = name or getattr(evaluate, "__name__", "problem")
        self.data = data
        # Set by problems whose code is fixed by a hashable key (their data being an
        # argument), so that the runner may reuse compiled sweeps; None = never reused.
        self.cache_key = None
        probe = jax.ShapeDtypeStruct(lower.shape, jnp.float32)
        try:
            if data is None:
                out = jax.eval_shape(evaluate, probe)
            else:
                out = jax.eval_shape(evaluate, probe, data)
        except Exception as e:  # noqa: BLE001 - re-raised with context
            first = (str(e).strip().splitlines() or [""])[0]
            hint = (" (it must be traceable by JAX: jnp operations, no float() or NumPy on its input)"
                    if isinstance(e, jax.errors.JAXTypeError) or "Tracer" in type(e).__name__ + first else "")
            raise ValueError(f"Problem evaluate failed on a decision vector of shape {lower.shape}{hint}: "
                             f"{type(e).__name__}: {first}") from e
        if not isinstance(out, tuple) or len(out) not in (2, 3):
            raise ValueError("Problem evaluate must return (f, g) or (f, g, aux)")
        f, g = out[0], out[1]
        for label, a in (("f", f), ("g", g)):
            if not hasattr(a, "shape"):
                raise ValueError(f"Problem evaluate must return {label} as an array, got "
                                 f"{type(a).__name__} (wrap it in jnp.asarray or jnp.stack)")
            if not jnp.issubdtype(a.dtype, jnp.number) or jnp.issubdtype(a.dtype, jnp.complexfloating):
                raise ValueError(f"Problem evaluate must return {label} as real numbers, got dtype {a.dtype}")
        if len(f.shape) != 1 or f.shape[0] < 1:
            raise ValueError(f"Problem evaluate must return f of shape (M,), got {f.shape}")
        if len(g.shape) != 1:
            raise ValueError(f"Problem evaluate must return g of shape (G,), got {g.shape}")
        self.n_var = int(lower.shape[0])
        self.n_obj = int(f.shape[0])
        self.n_constr = int(g.shape[0])
        self.has_aux = len(out) == 3

    def __repr__(self) -> str:
        return (f"Problem({self.name!r}, n_var={self.n_var}, n_obj={self.n_obj}, "
                f"n_constr={self.n_constr})")

    def evaluate(self, x: jax.Array, data: Any = None) -> Population:
        """Evaluate a batch ``x (N, D)`` into a :class:`Population`.

        ``data`` is the problem's data (required when the problem has data, ignored when it
        has none); inside an algorithm it is the ``data`` argument of ``init`` / ``step``.
        """
        if self.data is None:
            out = jax.vmap(self._evaluate)(x)
        elif data is None:
            raise ValueError(f"problem {self.name!r} has data: evaluate(x, data) needs it")
        else:
            out = jax.vmap(self._evaluate, in_axes=(0, None))(x, data)
        f = jnp.asarray(out[0], jnp.float32)
        g = jnp.asarray(out[1], jnp.float32)
        aux = out[2] if self.has_aux else None
        cv = jnp.where(unevaluated(f, g), jnp.inf, violation(g))
        return Population(x=x, f=f, g=g, cv=cv, aux=aux)

    def clip(self, x: jax.Array) -> jax.Array:
        """Clip decisions into the box."""
        return jnp.clip(x, self.lower, self.upper)

    def sample(self, key: jax.Array, n: int) -> jax.Array:
        """``n`` decision vectors uniform in the box."""
        u = jax.random.uniform(key, (n, self.n_var), dtype=jnp.float32)
        return self.lower + u * (self.upper - self.lower)


class Algorithm(NamedTuple):
    """An algorithm as pure functions over its state pytree.

    Attributes:
      name: registry name.
      init: ``init(key, data) -> state`` (evaluates the initial population).
      step: ``step(state, key, data) -> state``, one generation.
      population: ``population(state) -> Population``, the current population.
      record: ``record(state) -> dict`` of fixed-shape arrays logged every generation
        (e.g. ``epsilon``, ``push``); ``{}`` if nothing beyond the runner's generic record.
      data: the data of the problem the algorithm was built on (``None`` if it has none),
        what the runner passes as ``data`` unless told otherwise.
    """

    name: str
    init: Callable[[jax.Array, Any], Any]
    step: Callable[[Any, jax.Array, Any], Any]
    population: Callable[[Any], Population]
    record: Callable[[Any], dict]
    data: Any = None


class VariationContext(NamedTuple):
    """What a variation operator ``variation(key, pop, ctx) -> (N, D)`` may read besides the
    parents.

    Attributes:
      t: generations completed before this one (0 in the first generation), in every
        algorithm.
      push: bool scalar, ``True`` in a PPS push stage (always ``False`` without PPS).
      data: the problem's data (the ``data`` argument of ``step``).
      parents: MOEA/D only: ``(N, 2)`` the mating partners of each subproblem; else ``None``.
      fitness: CMOEA-MS only: ``(N,)`` the parents' SPEA2 fitness; else ``None``.
      stage: CMOEA-MS only: the stage (1 or 2) of the last selection; else ``None``.
    """

    t: jax.Array
    push: jax.Array
    data: Any = None
    parents: Any = None
    fitness: Any = None
    stage: Any = None
