"""Flat decision vectors <-> full paths.

The optimisers work on flat vectors of the free waypoints,
``X = (x_2, y_2, z_2, ..., x_{N_w-1}, y_{N_w-1}, z_{N_w-1})`` (the paper's encoding,
Section 2.1.1, without the fixed start and end); the model works on paths ``(N_w, 3)``
with the start first and the end last.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax.scenarios import Scenario

__all__ = ["to_path", "to_decisions", "bounds", "not_real"]


def not_real(paths) -> str:
    """The dtype of ``paths`` when it is complex or boolean (a cast to float would drop the
    imaginary part, or check a 0/1 path), else ``""``. A list of complex numbers fails the
    cast itself."""
    import numpy as np

    kind = getattr(paths, "dtype", None)
    return str(np.dtype(kind)) if kind is not None and np.dtype(kind).kind in "cb" else ""


def to_path(decisions: jax.Array, scenario: Scenario) -> jax.Array:
    """``(..., 3 (N_w - 2))`` decisions -> ``(..., N_w, 3)`` paths (start and end added)."""
    decisions = jnp.asarray(decisions, jnp.float32)
    n_free = scenario.n_waypoints - 2
    if decisions.shape[-1] != 3 * n_free:
        raise ValueError(
            f"decisions must have last axis 3 * (N_w - 2) = {3 * n_free} for scenario "
            f"{scenario.name!r}, got shape {decisions.shape}"
        )
    batch = decisions.shape[:-1]
    free = decisions.reshape(*batch, n_free, 3)
    start = jnp.broadcast_to(scenario.start.astype(jnp.float32), (*batch, 1, 3))
    end = jnp.broadcast_to(scenario.end.astype(jnp.float32), (*batch, 1, 3))
    return jnp.concatenate([start, free, end], axis=-2)


def to_decisions(paths: jax.Array) -> jax.Array:
    """``(..., N_w, 3)`` paths -> ``(..., 3 (N_w - 2))`` decisions (start and end dropped)."""
    paths = jnp.asarray(paths)
    if paths.ndim < 2 or paths.shape[-1] != 3 or paths.shape[-2] < 2:
        raise ValueError(f"paths must have shape (..., N_w, 3) with N_w >= 2, got {paths.shape}")
    free = paths[..., 1:-1, :]
    return free.reshape(*paths.shape[:-2], 3 * free.shape[-2])


def bounds(scenario: Scenario) -> tuple[jax.Array, jax.Array]:
    """Box of the decisions, ``(lower (D,), upper (D,))``: the scenario's ``(x, y, z)`` box
    tiled over the ``N_w - 2`` free waypoints."""
    n_free = scenario.n_waypoints - 2
    return jnp.tile(scenario.lower, n_free), jnp.tile(scenario.upper, n_free)
