"""Order statistics without a full sort.

XLA's CPU sort is slow (sorting a ``(30, 200, 200)`` array takes about 150 ms on this project's
2-core machine, against about 20 ms for ``lax.top_k`` with ``k = 16``), and XLA rewrites a
``top_k`` whose result is sliced to a single column back into a full sort. These helpers get
the ``k`` smallest entries of the last axis from ``top_k`` and reduce them with ``min`` (which
keeps the cheap form); their results equal those of ``jnp.sort`` / ``jnp.argsort`` exactly
(``argsort`` up to ties, whose order ``top_k`` breaks by the lower index, as a stable sort does).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def kth_smallest(x: jax.Array, k: int) -> jax.Array:
    """``jnp.sort(x, axis=-1)[..., k]`` (0-based ``k``), via ``top_k``."""
    n = x.shape[-1]
    if not 0 <= k < n:
        raise ValueError(f"kth_smallest: k = {k} is outside 0..{n - 1}")
    return -jnp.min(jax.lax.top_k(-x, k + 1)[0], axis=-1)


def smallest_indices(x: jax.Array, k: int) -> jax.Array:
    """``jnp.argsort(x, axis=-1, stable=True)[..., :k]``, via ``top_k`` (int32)."""
    n = x.shape[-1]
    if not 0 < k <= n:
        raise ValueError(f"smallest_indices: k = {k} is outside 1..{n}")
    return jax.lax.top_k(-x, k)[1].astype(jnp.int32)
