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

import math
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


def analytic(h, o1, o2, L1, L2) -> AnalyticTerrain:
    """An :class:`AnalyticTerrain` from five equal-length sequences (cast to float32).

    A peak centre float32 cannot hold exactly moves the peak by up to half a float32 step
    (0.125 m at 4e6), which on its flank lowers the ground. Such a peak is made to cover the
    one given, locally (:func:`_covering_peak`): a little higher and wider about the rounded
    centre (a pit a little shallower and narrower), so the peaks' sum, and the map
    ``max(h1, peaks)``, is nowhere below the one given. Exact float32 centres (every built-in
    map) are kept as given.
    """
    arrs64 = [np.asarray(a, dtype=np.float64).reshape(-1) for a in (h, o1, o2, L1, L2)]
    if len({a.shape for a in arrs64}) != 1:
        raise ValueError(f"AnalyticTerrain fields must have equal length, got {[a.shape for a in arrs64]}")
    arrs = [a.astype(np.float32) for a in arrs64]
    h64, o1_64, o2_64, l1, l2 = arrs64
    dx = np.abs(o1_64 - arrs[1].astype(np.float64))
    dy = np.abs(o2_64 - arrs[2].astype(np.float64))
    moved = (dx > 0) | (dy > 0)
    if np.any(moved):
        with np.errstate(all="ignore"):  # a bad h or L is refused by the callers' checks
            hk, l1k, l2k = _covering_peak(h64, l1, l2, dx, dy)
        ok = moved & np.isfinite(hk) & np.isfinite(l1k) & np.isfinite(l2k) & (l1k > 0) & (l2k > 0)
        # A peak narrow next to its centre's move would need a cover many times its height
        # (or beyond float32): refused rather than left uncovered or made a wall.
        valid = np.isfinite(h64) & np.isfinite(l1) & np.isfinite(l2) & (l1 > 0) & (l2 > 0)
        too_narrow = moved & valid & (h64 > 0) & ~(ok & (np.abs(hk) <= 2.0 * np.abs(h64)))
        if np.any(too_narrow):
            k = int(np.argmax(too_narrow))
            raise ValueError(
                f"peak {k}: too narrow for float32 at its centre ({o1_64[k]:.10g}, {o2_64[k]:.10g}), "
                f"which float32 moves by {np.hypot(dx[k], dy[k]):.3g}: L1 = {l1[k]:.3g}, "
                f"L2 = {l2[k]:.3g} would need a cover more than twice its height; give "
                "coordinates nearer the origin or a wider peak")
        arrs[0] = np.where(ok, hk, arrs[0])
        arrs[3] = np.where(ok, l1k, arrs[3])
        arrs[4] = np.where(ok, l2k, arrs[4])
    return AnalyticTerrain(*(jnp.asarray(a) for a in arrs))


def _covering_peak(h, l1, l2, dx, dy):
    """Float32 ``(h', L1', L2')`` of a peak about the rounded centre that covers (``h > 0``:
    is at or above; a pit, ``h < 0``: at or below in depth) the given peak, whose centre lies
    ``(dx, dy)`` away.

    Per axis, with ``e = min(1/2, d / sqrt(L))``: ``(r - d)^2 >= (1 - e) r^2 - d^2 (1/e - 1)``
    (from ``2 r d <= e r^2 + d^2 / e``), so ``exp(-(r - d)^2 / L) <= exp(d^2 (1/e - 1) / L)
    exp(-r^2 / (L / (1 - e)))``: a peak higher by that factor and wider by ``1 / (1 - e)``
    covers the given one (about ``d / sqrt(L)`` each, 0.6 % for 0.125 m on a peak of
    ``L = 400`` m^2). For a pit, ``(r + d)^2 <= (1 + e) r^2 + d^2 (1 + 1/e)`` gives the
    shallower, narrower one. An axis whose centre did not move is kept."""
    def axis(d, L, sign):
        e = np.where(d > 0, np.minimum(0.5, d / np.sqrt(L)), 0.0)
        inv = np.where(d > 0, 1.0 / np.where(d > 0, e, 1.0), 0.0)
        if sign > 0:
            return np.where(d > 0, d * d * (inv - 1.0) / L, 0.0), L / (1.0 - e)
        return np.where(d > 0, -d * d * (inv + 1.0) / L, 0.0), L / (1.0 + e)

    up = h > 0
    fx_up, l1_up = axis(dx, l1, +1)
    fy_up, l2_up = axis(dy, l2, +1)
    fx_dn, l1_dn = axis(dx, l1, -1)
    fy_dn, l2_dn = axis(dy, l2, -1)
    h_new = h * np.exp(np.where(up, fx_up + fy_up, fx_dn + fy_dn))
    # rounded so as to cover still: a peak up and wider, a pit's depth down and narrower
    h32 = np.where(up, round_up_f32(h_new), -round_down_f32(-h_new))
    l1_32 = np.where(up, round_up_f32(l1_up), round_down_f32(l1_dn))
    l2_32 = np.where(up, round_up_f32(l2_up), round_down_f32(l2_dn))
    return h32.astype(np.float32), l1_32.astype(np.float32), l2_32.astype(np.float32)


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
        if np.any(lift > 0):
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


def node_shift_lift(x64, y64, z, x32, y32) -> np.ndarray | float:
    """How far the bilinear surface on nodes ``(x32, y32)`` can lie below the one on
    ``(x64, y64)``, the same heights ``z``, as a raise of each node ``(ny, nx)`` (0.0 when no
    node moved).

    Within a cell the rounded grid maps each point to a point of the given grid at most
    ``(dx, dy)`` away (the largest moves of a node coordinate: the cell's ends' moves,
    interpolated), in that cell or a neighbour. A bilinear cell changes by at most its
    steepest edge slope per unit along each axis, so a cell's points can be low by at most
    ``gx dx + gy dy`` with the steepest slopes of the 3 x 3 cells about it. Each node is raised
    by the largest of that over the 5 x 5 cells about it, which holds for the four cells it
    corners; a cell's surface is then raised by at least its own bound everywhere (bilinear
    weights are >= 0 and sum to 1). Local: a cliff raises the ground near it, not the map."""
    dx = float(np.max(np.abs(np.asarray(x64, np.float64) - np.asarray(x32, np.float64))))
    dy = float(np.max(np.abs(np.asarray(y64, np.float64) - np.asarray(y32, np.float64))))
    if dx == 0.0 and dy == 0.0:
        return 0.0
    z = np.asarray(z, np.float64)
    with np.errstate(all="ignore"):  # a bad grid is refused by the caller's checks
        sx = np.abs(np.diff(z, axis=1)) / np.diff(np.asarray(x64, np.float64))[None, :]  # (ny, nx-1)
        sy = np.abs(np.diff(z, axis=0)) / np.diff(np.asarray(y64, np.float64))[:, None]  # (ny-1, nx)
        cell = np.maximum(sx[:-1], sx[1:]) * dx + np.maximum(sy[:, :-1], sy[:, 1:]) * dy  # (ny-1, nx-1)
    cell = np.where(np.isfinite(cell), cell, 0.0)
    # node (j, i) corners cells (j-1..j, i-1..i); their 3 x 3 neighbourhoods: cells j-2..j+1
    ny, nx = z.shape
    pad = np.pad(cell, ((2, 2), (2, 2)))  # zeros beyond the grid: no cell there
    lift = np.zeros((ny, nx))
    for a in range(4):
        for b in range(4):
            lift = np.maximum(lift, pad[a:a + ny, b:b + nx])
    return lift


def round_down_f32(v) -> np.ndarray:
    """The greatest float32 values ``<= v`` (float64 input, elementwise)."""
    return -round_up_f32(-np.asarray(v, np.float64))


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


def h1_error_bound(x_max: float, y_max: float) -> float:
    """A bound of ``|h1_float32 - h1_exact|`` for ``|x| <= x_max``, ``|y| <= y_max``.

    Each of :func:`h1`'s arguments (``y / 180 + 1.5 pi``, ``x / 16``, ``0.3 m``, ``0.01 m``,
    ``y / 36``) is computed in float32, at a float32 point itself a rounding of the exact one
    (a sample of a segment), to within eight roundings, ``|a| 2^-21``, which moves its sine or
    cosine by as much; the polynomials add 1.5 ulp of 1 each and the sum of the
    five weighted terms (at most 2.31 in magnitude) five roundings. The arguments' part grows
    with the coordinates: 4e-6 on the paper's 300 km maps (in km). Infinite where an argument
    reaches 1e5, beyond which :func:`_reduced`'s argument reduction loses its precision."""
    x, y = abs(float(x_max)), abs(float(y_max))
    m = math.sqrt(((x / 16.0) ** 2 + (y / 36.0) ** 2) / 5.0)
    if max(y / 180.0 + 1.5 * math.pi, x / 16.0, 0.3 * m, y / 36.0) >= 1e5:
        return math.inf
    args = (y / 180.0 + 1.5 * math.pi) + 0.1 * x / 16.0 + 0.9 * 0.3 * m + 0.01 * 0.01 * m + 0.3 * y / 36.0
    return 2.0 ** -21 * args + 2.31 * 1.5 * 2.0 ** -24 + 5 * 2.31 * 2.0 ** -24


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
