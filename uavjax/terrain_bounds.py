"""How far the ground can rise between two points where it was evaluated.

The certified ("safe") constraint model checks the terrain at a finite number of points per
segment and must still guarantee the clearance of every point between them. This module
holds the bounds that make that guarantee, in two forms: JAX kernels for the model (one
margin per segment, fixed shapes) and float64 NumPy for :mod:`uavjax.certify` (per interval,
for adaptive refinement).

Along a segment ``p(t) = a + t (b - a)``, ``t in [0, 1]``, the altitude is linear in ``t``, so
the clearance ``c(t) = z(t) - h(t)`` can only dip below the chord of its end values where the
ground bulges upward:

* **Analytic terrain** ``h = max(h1, h2)``. If every piece satisfies ``h_i'' >= -M`` along the
  segment (``'`` = derivative in ``t``), then ``h_i(t) <= chord_i(t) + M (t - t0)(t1 - t)/2``
  and ``min_[t0, t1] c >= min(c(t0), c(t1)) - M (t1 - t0)^2 / 8``: the maximum of two functions
  inherits the bound, because ``z - max(h1, h2) = min(z - h1, z - h2)``. With ``D`` the
  horizontal length of the segment, ``M = D^2 kappa``, ``kappa`` a bound on the downward
  curvature of the ground per unit of horizontal distance squared (:data:`H1_CURVATURE` for the
  base terrain, :func:`peak_curvature` for the peaks).
* **Grid terrain** (bilinear cells). The surface is not twice differentiable across cell
  edges (a ridge along a grid line has an unbounded downward curvature there), so the model
  uses a slope bound instead: with ``G`` the largest gradient norm of any cell,
  ``min_[t0, t1] c >= min(c(t0), c(t1)) - G D (t1 - t0) / 2``. :mod:`uavjax.certify` does not
  need a bound on grids: along a line inside one cell the surface is a quadratic in ``t``,
  which it minimises exactly.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.terrain import AnalyticTerrain, GridTerrain

__all__ = [
    "H1_CURVATURE",
    "FLOAT_MARGIN",
    "segment_margin",
    "peak_curvature",
    "grid_slope",
    "height64",
]

# A bound on -d^2 h1 / ds^2 along any horizontal direction (h1 = the base terrain of the
# analytic map, in the map's own units), the sum of one bound per term:
#   sin(y/180 + 1.5 pi)           (1/180)^2                  = 3.09e-5
#   0.1 sin(x/16)                 0.1 / 16^2                 = 3.91e-4
#   0.9 cos(0.3 m)                0.9 * 0.3^2 / (16^2 * 5)   = 6.33e-5
#   0.01 sin(0.01 m)              0.01 * 0.01^2 / (16^2 * 5) = 7.8e-10
#   0.3 cos(y/36)                 0.3 / 36^2                 = 2.31e-4
# For the radial terms phi(m), m = |A p| with A = diag(1/16, 1/36) / sqrt(5), the Hessian in
# the scaled coordinates has eigenvalues phi''(m) and phi'(m)/m, both >= -|phi| coefficient
# times the square of the inner frequency (sin(u)/u <= 1); the directional second derivative
# in the map's coordinates is then at least that times |A u|^2 <= 1/1280. The kink of
# sin(0.01 m) at the origin is convex (a cone pointing down into the ground), which lowers
# the ground, never raises it above the bound. Sum: 7.16e-4, rounded up.
H1_CURVATURE = 7.2e-4

# Relative safety margin of the float32 model over the float64 check: each sample of the
# certified model must clear its requirement by this much more (times max(1, |h| + h_min)),
# which covers the float32 rounding of the terrain and the path, with room to spare.
FLOAT_MARGIN = 1e-5
# The margin itself is computed in float32: a relative allowance for its rounding.
_ROUNDING = 1.0 + 1e-3


def _peak_weights(t: AnalyticTerrain, xp=jnp):
    """Per peak: the curvature bound at its centre, ``2 |h_k| max(1/L1_k, 1/L2_k)``, and
    whether it may be localised (a positive peak's downward curvature decays as
    ``exp(-q)``; a pit's upward rim is bounded globally)."""
    inv = xp.maximum(1.0 / t.L1, 1.0 / t.L2)
    return 2.0 * xp.abs(t.h) * inv, t.h > 0


def peak_curvature(ax, ay, dx, dy, t0, t1, terrain, xp=jnp):
    """A bound on the downward curvature (per horizontal distance squared) of the peaks
    ``h2`` over the part ``t in [t0, t1]`` of the horizontal segment ``(ax, ay) + t (dx, dy)``.

    For a positive peak ``g = h exp(-q)`` restricted to a line, ``g'' = g (q'^2 - q'') >=
    -g q''`` and ``q'' = 2 / L_eff <= 2 max(1/L1, 1/L2)`` per unit length squared, so
    ``-g'' <= 2 h max(1/L1, 1/L2) exp(-q_min)``, ``q_min`` the smallest ``q`` on the interval
    (a quadratic in ``t``, minimised in closed form). Pits (``h < 0``) count with their
    global bound. Works for JAX (``xp=jnp``) and float64 NumPy (``xp=np``) arrays of any
    broadcastable shape; the peaks form a trailing axis that is summed.
    """
    w, local = _peak_weights(terrain, xp)
    ex = ax[..., None] - terrain.o1
    ey = ay[..., None] - terrain.o2
    dxk = dx[..., None]
    dyk = dy[..., None]
    qa = dxk**2 / terrain.L1 + dyk**2 / terrain.L2
    qb = 2.0 * (ex * dxk / terrain.L1 + ey * dyk / terrain.L2)
    pos = qa > 0
    ts = xp.where(pos, -qb / (2.0 * xp.where(pos, qa, 1.0)), 0.0)
    ts = xp.clip(ts, t0[..., None], t1[..., None])
    # q at the closest point, from its offsets (no cancellation of large terms in float32).
    px = ex + ts * dxk
    py = ey + ts * dyk
    qmin = px * px / terrain.L1 + py * py / terrain.L2
    return xp.sum(xp.where(local, w * xp.exp(-qmin), w), axis=-1)


def grid_slope(terrain: GridTerrain, xp=jnp):
    """The largest gradient norm of the bilinear surface over all cells (a Lipschitz
    constant of the ground, clamping outside the grid only lowers it). Inside a cell
    ``dh/dx`` is linear in ``v`` alone and ``dh/dy`` in ``u`` alone, so ``|grad h|^2`` is
    convex and its maximum lies at a corner."""
    z = terrain.z
    gx = (z[:, 1:] - z[:, :-1]) / (terrain.x[1:] - terrain.x[:-1])  # (ny, nx-1)
    gy = (z[1:, :] - z[:-1, :]) / (terrain.y[1:] - terrain.y[:-1])[:, None]  # (ny-1, nx)
    gx2 = xp.maximum(gx[1:, :] ** 2, gx[:-1, :] ** 2)  # (ny-1, nx-1): both rows of a cell
    gy2 = xp.maximum(gy[:, 1:] ** 2, gy[:, :-1] ** 2)  # both columns of a cell
    return xp.sqrt(xp.max(gx2 + gy2))


@functools.partial(jax.jit, static_argnames=("n",))  # one program per shape for direct callers
def segment_margin(a_xy: jax.Array, b_xy: jax.Array, terrain, n: int) -> jax.Array:
    """How far below the smallest sample clearance the clearance of segment ``a -> b`` can
    fall between ``n + 1`` evenly spaced samples (``t = m / n``, both ends included).

    ``a_xy``, ``b_xy``: ``(..., 2)``; returns ``(...)``. Analytic terrain:
    ``kappa D^2 / (8 n^2)``, ``kappa = max(H1_CURVATURE, peak_curvature over the segment)``;
    grid terrain: ``G D / (2 n)``.
    """
    d = b_xy - a_xy
    dh2 = jnp.sum(d * d, axis=-1)
    if isinstance(terrain, AnalyticTerrain):
        zero = jnp.zeros(dh2.shape, dh2.dtype)
        kappa = peak_curvature(a_xy[..., 0], a_xy[..., 1], d[..., 0], d[..., 1], zero,
                               zero + 1.0, terrain)
        return _ROUNDING * jnp.maximum(kappa, H1_CURVATURE) * dh2 / (8.0 * n * n)
    if isinstance(terrain, GridTerrain):
        pos = dh2 > 0
        dh = jnp.where(pos, jnp.sqrt(jnp.where(pos, dh2, 1.0)), 0.0)
        return _ROUNDING * grid_slope(terrain) * dh / (2.0 * n)
    raise TypeError(f"unknown terrain type {type(terrain).__name__}")


# ------------------------------------------------------------------------- float64 heights


def _h1_64(x, y):
    m = np.sqrt(((x / 16.0) ** 2 + (y / 36.0) ** 2) / 5.0)
    return (np.sin(y / 180.0 + 1.5 * math.pi) + 0.1 * np.sin(x / 16.0) + 0.9 * np.cos(0.3 * m)
            + 0.01 * np.sin(0.01 * m) + 0.3 * np.cos(y / 36.0))


def _h2_64(x, y, t):
    total = np.zeros(np.broadcast_shapes(np.shape(x), np.shape(y)))
    for k in range(t.h.shape[0]):
        total += t.h[k] * np.exp(-((x - t.o1[k]) ** 2) / t.L1[k] - ((y - t.o2[k]) ** 2) / t.L2[k])
    return total


def _grid64(x, y, t):
    xc = np.clip(x, t.x[0], t.x[-1])
    yc = np.clip(y, t.y[0], t.y[-1])
    i = np.clip(np.searchsorted(t.x, xc, side="right") - 1, 0, t.x.size - 2)
    j = np.clip(np.searchsorted(t.y, yc, side="right") - 1, 0, t.y.size - 2)
    u = (xc - t.x[i]) / (t.x[i + 1] - t.x[i])
    v = (yc - t.y[j]) / (t.y[j + 1] - t.y[j])
    z = t.z
    return ((1 - v) * ((1 - u) * z[j, i] + u * z[j, i + 1])
            + v * ((1 - u) * z[j + 1, i] + u * z[j + 1, i + 1]))


def to64(terrain):
    """The terrain's arrays as float64 NumPy (same type, for the ``*64`` functions)."""
    return type(terrain)(*(np.asarray(a, np.float64) for a in terrain))


def height64(x, y, terrain) -> np.ndarray:
    """:func:`uavjax.terrain.height` in float64 NumPy, on a terrain from :func:`to64`."""
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if isinstance(terrain, AnalyticTerrain):
        return np.maximum(_h1_64(x, y), _h2_64(x, y, terrain))
    if isinstance(terrain, GridTerrain):
        return _grid64(x, y, terrain)
    raise TypeError(f"unknown terrain type {type(terrain).__name__}")
