"""Performance metrics: exact hypervolume, PlatEMO's normalised HV, IGD and the knee point.

All functions are pure JAX, jittable and vmappable (the runner logs ``platemo_hv`` every
generation). Minimisation throughout.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _check(fn: str, F, mask=None, ref=None) -> None:
    """A ``ValueError`` naming ``fn`` and the argument whose static shape or type does not fit
    ``F (N, M)``: ``ref (M,)``, ``mask (N,)`` of booleans (JAX's broadcasting messages, or a
    silent broadcast, otherwise)."""
    if F.ndim != 2:
        raise ValueError(f"{fn}: F must be (N, M), one row per member, got shape {F.shape}")
    if ref is not None and jnp.shape(ref) != F.shape[1:]:
        raise ValueError(f"{fn}: ref must hold M = {F.shape[1]} values, got shape {jnp.shape(ref)}")
    if mask is not None and (jnp.shape(mask) != F.shape[:1] or jnp.asarray(mask).dtype != bool):
        raise ValueError(f"{fn}: mask must be ({F.shape[0]},) booleans, got shape "
                         f"{jnp.shape(mask)} of {jnp.asarray(mask).dtype}")


def _clip_to_ref(F, ref, mask):
    """Rows that do not strictly dominate ``ref`` (or are masked out) are moved onto ``ref``,
    where they add no volume."""
    _check("hypervolume", F, mask, ref)
    keep = jnp.all(F < ref[None, :], axis=1)
    if mask is not None:
        keep = keep & mask
    return jnp.where(keep[:, None], F, ref[None, :]), keep


def hv2d(F: jax.Array, ref: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Exact 2-D hypervolume dominated by ``F`` and bounded by ``ref`` (jittable sweep).

    Sort by ``f1`` (then ``f2``); with ``y_i = min_{k <= i} f2_k`` the running minimum,
    ``HV = sum_i (x_{i+1} - x_i) (r_2 - y_i)`` where ``x_{N+1} = r_1``. ``O(N log N)``.
    Points not strictly dominating ``ref`` and masked-out points contribute 0.
    """
    F = jnp.asarray(F)
    ref = jnp.asarray(ref, F.dtype)
    G, _ = _clip_to_ref(F, ref, mask)
    order = jnp.lexsort((G[:, 1], G[:, 0]))
    x, y = G[order, 0], G[order, 1]
    ymin = jax.lax.cummin(y)
    x_next = jnp.concatenate([x[1:], ref[:1]])
    return jnp.sum((x_next - x) * (ref[1] - ymin))


def _hv_rec(F, ref, keep):
    """Exact hypervolume by slicing on the last objective (HSO); ``keep`` rows only."""
    M = F.shape[1]
    if M == 2:
        return hv2d(F, ref, keep)
    N = F.shape[0]
    z = jnp.where(keep, F[:, -1], ref[-1])
    order = jnp.argsort(z)
    zs = z[order]
    z_next = jnp.concatenate([zs[1:], ref[-1:]])
    prefix = jnp.arange(N)[None, :] <= jnp.arange(N)[:, None]  # slice k holds sorted 0..k
    Fs, ks = F[order, :-1], keep[order]

    def slice_area(pm):
        return _hv_rec(Fs, ref[:-1], pm & ks)

    areas = jax.vmap(slice_area)(prefix)
    return jnp.sum((z_next - zs) * areas)


def hv3d(F: jax.Array, ref: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Exact 3-D hypervolume, jittable: slices between consecutive ``f3`` values, each slice's
    area an exact :func:`hv2d` of the points below it. ``O(N^2 log N)``."""
    F = jnp.asarray(F)
    ref = jnp.asarray(ref, F.dtype)
    _, keep = _clip_to_ref(F, ref, mask)
    return _hv_rec(F, ref, keep)


def hypervolume(F: jax.Array, ref: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Exact hypervolume for any ``M >= 2`` (``hv2d``, ``hv3d``, and the same slicing
    recursion beyond; cost ``O(N^(M-1) log N)``, so keep ``M`` small)."""
    F = jnp.asarray(F)
    _check("hypervolume", F, mask, ref)
    M = F.shape[1]
    if M == 1:
        ref = jnp.asarray(ref, F.dtype)
        _, keep = _clip_to_ref(F, ref, mask)
        return jnp.max(jnp.where(keep, ref[0] - F[:, 0], 0.0))
    if M == 2:
        return hv2d(F, ref, mask)
    ref = jnp.asarray(ref, F.dtype)
    _, keep = _clip_to_ref(F, ref, mask)
    return _hv_rec(F, ref, keep)


def platemo_hv(F: jax.Array, cv: jax.Array, ref: jax.Array) -> jax.Array:
    """Hypervolume as PlatEMO's ``Metrics/HV.m`` reports it (the paper's HV).

    ``HV.m`` takes ``Population.best`` (the feasible members, ``cv <= 0``, of the first
    non-dominated front), ``fmin = min(min f, 0)`` per objective, ``f' = (f - fmin) /
    (1.1 (ref - fmin))``, drops points with any ``f' > 1`` and returns the exact hypervolume to
    ``(1, ..., 1)``; no feasible member gives 0. Restricting to the first front changes neither
    ``fmin`` (each objective's minimum over the feasible set is attained on its first front)
    nor the volume (dominated points add none), so the feasible set is used directly.
    Jittable (``O(N log N)`` for ``M = 2``).
    """
    F = jnp.asarray(F)
    ref = jnp.asarray(ref, F.dtype)
    M = F.shape[1]
    feas = jnp.asarray(cv) <= 0
    fmin = jnp.min(jnp.where(feas[:, None], F, jnp.inf), axis=0)
    fmin = jnp.where(jnp.isfinite(fmin), jnp.minimum(fmin, 0.0), 0.0)
    den = 1.1 * (ref - fmin)
    den = jnp.where(den > 0, den, 1.0)
    Fp = (F - fmin[None, :]) / den[None, :]
    keep = feas & jnp.all(Fp <= 1.0, axis=1)
    score = hypervolume(Fp, jnp.ones((M,), F.dtype), keep)
    return jnp.where(jnp.any(feas), score, 0.0)


def igd(F: jax.Array, front: jax.Array, mask: jax.Array | None = None) -> jax.Array:
    """Inverted generational distance: mean over the reference ``front (K, M)`` of the Euclidean
    distance to the nearest (masked) member of ``F``. ``inf`` when no member is masked in."""
    F = jnp.asarray(F)
    front = jnp.asarray(front, F.dtype)
    _check("igd", F, mask)
    if front.ndim != 2 or front.shape[1] != F.shape[1] or front.shape[0] == 0:
        raise ValueError(f"igd: front must be (K, {F.shape[1]}) with K >= 1, got shape {front.shape}")
    if F.shape[0] == 0:  # no member at all: as with none masked in
        return jnp.asarray(jnp.inf, F.dtype)
    d = jnp.linalg.norm(front[:, None, :] - F[None, :, :], axis=-1)  # (K, N)
    if mask is not None:
        d = jnp.where(mask[None, :], d, jnp.inf)
    return jnp.mean(jnp.min(d, axis=1))


def knee(F: jax.Array, mask: jax.Array) -> jax.Array:
    """Knee point of Formula 21 (Shen et al. 2021): among the members with ``mask`` (the feasible
    non-dominated set), the index minimising ``sum_m (f_m - min_m) / (max_m - min_m)`` with
    min and max over that set; an objective of zero range contributes 0. Ties: lowest index.
    Members with a NaN or infinite objective are left out of the set (one such member made
    that objective's range non-finite, so the others lost it, and could itself be chosen).
    Returns 0 when ``mask`` is empty (check ``mask.any()``)."""
    F = jnp.asarray(F)
    _check("knee", F, mask)
    if F.shape[0] == 0:
        return jnp.int32(0)
    mask = jnp.asarray(mask, bool) & jnp.all(jnp.isfinite(F), axis=1)
    lo = jnp.min(jnp.where(mask[:, None], F, jnp.inf), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], F, -jnp.inf), axis=0)
    rng = hi - lo
    ok = jnp.isfinite(rng) & (rng > 0)
    safe = jnp.where(ok, rng, 1.0)
    lo = jnp.where(jnp.isfinite(lo), lo, 0.0)
    s = jnp.sum(jnp.where(ok[None, :], (F - lo[None, :]) / safe[None, :], 0.0), axis=1)
    s = jnp.where(mask, s, jnp.inf)
    return jnp.argmin(s).astype(jnp.int32)
