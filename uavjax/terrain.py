"""Terrain models behind one call, :func:`height`.

Two terrain types, both immutable pytrees of ``float32`` arrays, so a scenario carries its
terrain into ``jit``/``vmap`` as data:

* :class:`AnalyticTerrain`: the paper's equivalent digital map (Shen et al., Drones 2021,
  Section 2.1.1, Formulas 2-4) with the peaks of Table 1 as the fields.
* :class:`GridTerrain`: a gridded elevation model, bilinear between grid nodes and clamped to
  the edge outside the grid.

``height(x, y, terrain)`` dispatches on the terrain's Python type, which is static under
``jit`` (a pytree's node type is part of its structure), so each type compiles its own kernel.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["AnalyticTerrain", "GridTerrain", "UniformGridTerrain", "height", "h1", "h2",
           "analytic", "grid"]


class AnalyticTerrain(NamedTuple):
    """The peaks of Formula 3, one entry per peak ``k`` (Table 1), each ``(K,)`` float32.

    Attributes:
      h: peak heights ``h(k)``.
      o1, o2: peak centres ``(o1(k), o2(k))``.
      L1, L2: contour parameters; Formula 3 divides the squared offset by them.
    """

    h: jax.Array
    o1: jax.Array
    o2: jax.Array
    L1: jax.Array
    L2: jax.Array


class GridTerrain(NamedTuple):
    """A gridded elevation model ``z[i, j]`` = height at ``(x[j], y[i])``.

    Attributes:
      x: strictly increasing node abscissae ``(nx,)``, ``nx >= 2``.
      y: strictly increasing node ordinates ``(ny,)``, ``ny >= 2``.
      z: heights ``(ny, nx)`` (row = y, column = x, the layout of ``numpy.meshgrid`` and of
        image-like DEM files).

    Outside ``[x[0], x[-1]] x [y[0], y[-1]]`` the query is clamped to the nearest edge, so the
    surface extends as a constant along the outward normal of each side (and as the corner
    value beyond the corners); its gradient there is zero in the clamped direction.
    """

    x: jax.Array
    y: jax.Array
    z: jax.Array


class UniformGridTerrain(GridTerrain):
    """A :class:`GridTerrain` whose nodes are evenly spaced along each axis (to float32
    rounding), as :func:`grid` finds on the host. Same fields, same heights bit for bit; the
    type only tells :func:`height` that a node index can be computed instead of searched
    (the type is static under ``jit``, the arrays stay data)."""

    __slots__ = ()


#: ``L`` of the flat "peak" that carries :func:`analytic`'s lift: ``exp(-d^2 / L)`` is 1 in
#: float32 for any distance on a map (below 1e9), so the peak adds its height everywhere.
FLAT_L = 1e30


def analytic(h, o1, o2, L1, L2) -> AnalyticTerrain:
    """An :class:`AnalyticTerrain` from five equal-length sequences (cast to float32).

    A peak centre float32 cannot hold exactly moves the peak by up to half a float32 step
    (0.125 m at 4e6), which on its flank lowers the ground by the slope times the move. When
    any centre moves, one flat peak (``L = FLAT_L``) of height
    ``sum_k |h_k| sqrt(2 / (e min(L1_k, L2_k))) |move_k|`` (each peak's steepest slope times its
    move) is added, so the peaks' sum, and the map ``max(h1, peaks)``, is nowhere below the
    one given. Exact float32 centres (every built-in map) are kept as given.
    """
    arrs64 = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (h, o1, o2, L1, L2)]
    if len({a.shape for a in arrs64}) != 1:
        raise ValueError(f"AnalyticTerrain fields must have equal length, got {[a.shape for a in arrs64]}")
    arrs = [a.astype(np.float32) for a in arrs64]
    h64, o1_64, o2_64, l1, l2 = arrs64
    move = np.hypot(o1_64 - arrs[1].astype(np.float64), o2_64 - arrs[2].astype(np.float64))
    if move.size and np.any(move > 0):
        with np.errstate(all="ignore"):  # a bad L is refused by the callers' checks
            slope = np.abs(h64) * np.sqrt(2.0 / (np.e * np.minimum(l1, l2)))
        lift = float(np.nansum(np.where(move > 0, slope * move, 0.0)))
        if np.isfinite(lift) and lift > 0:
            extra = np.array([round_up_f32(lift), 0.0, 0.0, FLAT_L, FLAT_L], np.float32)
            arrs = [np.append(a, v) for a, v in zip(arrs, extra, strict=True)]
    return AnalyticTerrain(*(jnp.asarray(a) for a in arrs))


#: float32's smallest normal number: XLA on CPU flushes smaller magnitudes (subnormals) to 0.
F32_TINY = float(np.finfo(np.float32).tiny)


def flush_subnormal(a: np.ndarray) -> np.ndarray:
    """``a`` (float32) with its subnormal values set to 0, as XLA on CPU computes with them."""
    return np.where(np.abs(a) < F32_TINY, np.float32(0), a)


def grid(x, y, z) -> GridTerrain:
    """A :class:`GridTerrain` from node coordinates and heights (cast to float32, checked).

    Node coordinates that float32 cannot hold exactly move the surface sideways by up to the
    rounding, which on a slope lowers it; the heights are then raised by :func:`node_shift_lift`
    (and rounded up) so that the model's surface is nowhere below the one given. Exact float32
    coordinates (every example map) keep their heights as given, rounded to nearest.
    """
    x64 = np.asarray(x, dtype=np.float64).reshape(-1)
    y64 = np.asarray(y, dtype=np.float64).reshape(-1)
    x = x64.astype(np.float32)
    y = y64.astype(np.float32)
    z_given = np.asarray(z)
    z = z_given.astype(np.float32)
    if x.size >= 2 and y.size >= 2 and z.shape == (y.size, x.size) and np.isrealobj(z_given):
        lift = node_shift_lift(x64, y64, z_given, x, y)
        if lift > 0:
            z = round_up_f32(z_given.astype(np.float64) + lift)
    if x.size < 2 or y.size < 2:
        raise ValueError(f"GridTerrain needs at least 2 nodes per axis, got nx={x.size}, ny={y.size}")
    if z.shape != (y.size, x.size):
        raise ValueError(f"GridTerrain z must have shape (ny, nx) = {(y.size, x.size)}, got {z.shape}")
    if not (np.all(np.diff(flush_subnormal(x)) >= F32_TINY) and np.all(np.diff(flush_subnormal(y)) >= F32_TINY)):
        raise ValueError(f"GridTerrain x and y must be strictly increasing in float32, by steps of at least "
                         f"{F32_TINY:.3g} (XLA on CPU flushes smaller values to 0)")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y)) and np.all(np.isfinite(z))):
        raise ValueError("GridTerrain x, y and z must be finite")
    kind = UniformGridTerrain if _evenly_spaced(x) and _evenly_spaced(y) else GridTerrain
    return kind(jnp.asarray(x), jnp.asarray(y), jnp.asarray(z))


def node_shift_lift(x64, y64, z, x32, y32) -> float:
    """How far the bilinear surface on nodes ``(x32, y32)`` can lie below the one on
    ``(x64, y64)``, the same heights ``z``: ``Gx dx + Gy dy``, with ``dx``, ``dy`` the largest
    moves of a node coordinate and ``Gx``, ``Gy`` the steepest slope along a grid line.

    Within a cell the rounded grid maps each point to a point of the given grid at most
    ``(dx, dy)`` away (the move of a cell's ends, interpolated), and a bilinear surface changes
    by at most the steepest edge slope per unit along each axis, so adding this to every
    height keeps the rounded surface above the given one. 0 when no node moved."""
    dx = float(np.max(np.abs(np.asarray(x64, np.float64) - np.asarray(x32, np.float64))))
    dy = float(np.max(np.abs(np.asarray(y64, np.float64) - np.asarray(y32, np.float64))))
    if dx == 0.0 and dy == 0.0:
        return 0.0
    z = np.asarray(z, np.float64)
    with np.errstate(all="ignore"):  # a bad grid is refused by the caller's checks
        gx = np.nanmax(np.abs(np.diff(z, axis=1)) / np.diff(np.asarray(x64, np.float64))[None, :])
        gy = np.nanmax(np.abs(np.diff(z, axis=0)) / np.diff(np.asarray(y64, np.float64))[:, None])
    lift = gx * dx + gy * dy
    return float(lift) if np.isfinite(lift) else 0.0


def round_up_f32(v) -> np.ndarray:
    """The least float32 values ``>= v`` (float64 input, elementwise): a height or a radius
    that must not lose its margin in the cast."""
    v = np.asarray(v, np.float64)
    r = v.astype(np.float32)
    return np.where(r.astype(np.float64) < v, np.nextafter(r, np.float32(np.inf)), r)


# Nodes count as evenly spaced when each lies within this fraction of a cell of its place on
# the uniform grid through the end nodes: the computed cell index is then off by at most one,
# which one comparison with each neighbouring node corrects (see `_uniform_cell`).
_UNIFORM_TOLERANCE = 0.25


def _evenly_spaced(nodes: np.ndarray) -> bool:
    """True when every node is within ``_UNIFORM_TOLERANCE`` cells of ``x0 + k dx``."""
    v = nodes.astype(np.float64)
    k = np.arange(v.size)
    step = (v[-1] - v[0]) / (v.size - 1)
    return bool(np.max(np.abs(v - (v[0] + k * step))) <= _UNIFORM_TOLERANCE * step)


# Cody-Waite split of pi/2: the first part has 8 significant bits, so k * _PIO2_1 is exact in
# float32 for |k| < 2^16 and the reduced argument keeps full precision for |x| below ~1e5.
_PIO2_1, _PIO2_2, _PIO2_3 = 1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8


def _reduced(x: jax.Array):
    """``x = k pi/2 + r`` with ``|r| <= pi/4``: the minimax polynomials of ``sin r`` and
    ``cos r`` on that interval (Cephes' single-precision coefficients) and ``k mod 4``.

    XLA's CPU backend evaluates ``jnp.sin``/``jnp.cos`` element by element (measured 18x
    slower than this on a million points), and ``h1`` makes five such calls per point, more
    than the whole of the peaks' exponentials. The error is within about 1.5 float32 ulp of
    the true value for ``|x| < 1e5``; beyond, the result stays finite and within [-1, 1]
    (``r`` is clamped), which no map of realistic size reaches.
    """
    k = jnp.round(x * jnp.float32(2.0 / np.pi))
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    r = jnp.clip(r, -0.8, 0.8)
    z = r * r
    s = r + r * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * -1.9515295891e-4))
    c = 1.0 - 0.5 * z + z * z * (4.166664568298827e-2
                                 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5))
    return s, c, k - 4.0 * jnp.floor(k * 0.25)


def fast_sin(x: jax.Array) -> jax.Array:
    """``sin x`` in float32 by :func:`_reduced` (quadrant ``q``: sin r, cos r, -sin r, -cos r)."""
    s, c, q = _reduced(x)
    v = jnp.where((q == 1.0) | (q == 3.0), c, s)
    return jnp.where(q >= 2.0, -v, v)


def fast_cos(x: jax.Array) -> jax.Array:
    """``cos x`` in float32 by :func:`_reduced` (quadrant ``q``: cos r, -sin r, -cos r, sin r)."""
    s, c, q = _reduced(x)
    v = jnp.where((q == 1.0) | (q == 3.0), s, c)
    return jnp.where((q == 1.0) | (q == 2.0), -v, v)


def h1(x: jax.Array, y: jax.Array) -> jax.Array:
    """The original digital terrain, Formula 2 as printed.

    ``h1 = sin(y/180 + 1.5 pi) + 0.1 sin(x/16) + 0.9 cos(0.3 m) + 0.01 sin(0.01 m)
    + 0.3 cos(y/36)`` with ``m = sqrt(((x/16)^2 + (y/36)^2) / 5)``, the sines and cosines by
    :func:`fast_sin` / :func:`fast_cos`.
    """
    # The sqrt argument is >= 0; its gradient at the origin (x = y = 0) would be infinite, so
    # the argument is floored before the root (a change of < 1e-9 in m, none in h1).
    m = jnp.sqrt(jnp.maximum(((x / 16.0) ** 2 + (y / 36.0) ** 2) / 5.0, 1e-18))
    return (
        fast_sin(y / 180.0 + 1.5 * jnp.pi)
        + 0.1 * fast_sin(x / 16.0)
        + 0.9 * fast_cos(0.3 * m)
        + 0.01 * fast_sin(0.01 * m)
        + 0.3 * fast_cos(y / 36.0)
    )


def h2(x: jax.Array, y: jax.Array, terrain: AnalyticTerrain) -> jax.Array:
    """The peaks, Formula 3: ``sum_k h_k exp(-(x - o1_k)^2 / L1_k - (y - o2_k)^2 / L2_k)``."""
    x = jnp.asarray(x)
    y = jnp.asarray(y)
    # The peaks are few and their count is static: a Python loop keeps every operation
    # elementwise over the points, which XLA's CPU vectoriser handles far better than a
    # reduction over a short minor axis (measured about 2x on 285k points).
    total = jnp.zeros(jnp.broadcast_shapes(x.shape, y.shape), jnp.result_type(x, y, jnp.float32))
    for k in range(terrain.h.shape[0]):
        e = -((x - terrain.o1[k]) ** 2) / terrain.L1[k] - ((y - terrain.o2[k]) ** 2) / terrain.L2[k]
        total = total + terrain.h[k] * jnp.exp(e)
    return total


def _searched_cell(nodes: jax.Array, q: jax.Array) -> jax.Array:
    """The last node ``<= q``, kept inside ``[0, n-2]`` so that the right node exists."""
    return jnp.clip(jnp.searchsorted(nodes, q, side="right") - 1, 0, nodes.shape[0] - 2)


def _uniform_cell(nodes: jax.Array, q: jax.Array) -> jax.Array:
    """:func:`_searched_cell` for nodes within a quarter cell of evenly spaced ones (checked
    by :func:`grid`) and ``q`` inside ``[nodes[0], nodes[-1]]``: the index from the mean
    spacing is then off by at most one, and comparing ``q`` with the two nodes of that cell
    moves it to the searched index exactly. Binary search costs a dependent gather per
    halving (nine on a 400-node axis); this costs two.

    The correction runs as a loop (two passes, the second a no-op) for XLA:CPU's sake: a
    loop's result is kept in memory, so the index is computed once; as plain elementwise code
    XLA would recompute it, gathers included, inside each of the gathers that use it."""
    n = nodes.shape[0]
    step = (nodes[-1] - nodes[0]) / (n - 1)
    i = jnp.clip(jnp.floor((q - nodes[0]) / step).astype(jnp.int32), 0, n - 2)

    def correct(_, i):
        i = i - (nodes[i] > q).astype(jnp.int32) + (nodes[i + 1] <= q).astype(jnp.int32)
        return jnp.clip(i, 0, n - 2)

    return jax.lax.fori_loop(0, 2, correct, i)


def _grid_height(x: jax.Array, y: jax.Array, t: GridTerrain) -> jax.Array:
    """Bilinear interpolation on a rectilinear grid, clamped to the edge."""
    xg, yg, zg = t.x, t.y, t.z
    xc = jnp.clip(x, xg[0], xg[-1])
    yc = jnp.clip(y, yg[0], yg[-1])
    cell = _uniform_cell if isinstance(t, UniformGridTerrain) else _searched_cell
    i = cell(xg, xc)
    j = cell(yg, yc)
    x0, x1 = xg[i], xg[i + 1]
    y0, y1 = yg[j], yg[j + 1]
    # Strictly increasing nodes (checked by `grid` and the scenario loader): x1 > x0.
    u = (xc - x0) / (x1 - x0)
    v = (yc - y0) / (y1 - y0)
    # Flat indices: four 1-D gathers run faster on XLA:CPU than four 2-D ones (same values).
    nx = xg.shape[0]
    zf = zg.reshape(-1)
    k = j * nx + i
    z00 = zf[k]
    z01 = zf[k + 1]
    z10 = zf[k + nx]
    z11 = zf[k + nx + 1]
    return (1 - v) * ((1 - u) * z00 + u * z01) + v * ((1 - u) * z10 + u * z11)


# Jitted for direct callers (one program per shape, not each primitive on its own); inlined
# where it is called inside another jitted function.
@jax.jit
def height(x: jax.Array, y: jax.Array, terrain: AnalyticTerrain | GridTerrain) -> jax.Array:
    """Terrain height at ``(x, y)``, for any broadcastable ``x`` and ``y``.

    * :class:`AnalyticTerrain`: the equivalent digital map, Formula 4,
      ``map(x, y) = max(h1(x, y), h2(x, y))`` (Formulas 2 and 3).
    * :class:`GridTerrain`: bilinear interpolation, clamped to the grid's edge.

    Pure and differentiable (almost everywhere); finite for finite input of magnitude below
    about 1e18 (beyond that ``(x/16)^2`` overflows float32).
    """
    x, y = jnp.broadcast_arrays(jnp.asarray(x, jnp.float32), jnp.asarray(y, jnp.float32))
    if isinstance(terrain, AnalyticTerrain):
        return jnp.maximum(h1(x, y), h2(x, y, terrain))
    if isinstance(terrain, GridTerrain):
        return _grid_height(x, y, terrain)
    raise TypeError(f"unknown terrain type {type(terrain).__name__}")
