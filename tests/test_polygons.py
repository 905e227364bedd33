"""Polygon zone kernels against shapely (GEOS), an independent geometry engine, and
brute-force sampling."""

from __future__ import annotations

import jax
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from uavjax import polygons as PG


def star(rng, n, cx, cy, r0):
    """A random star-shaped (generally non-convex) counter-clockwise polygon."""
    a = np.sort(rng.uniform(0, 2 * np.pi, n))
    r = r0 * rng.uniform(0.35, 1.0, n)
    return np.c_[cx + r * np.cos(a), cy + r * np.sin(a)]


@pytest.fixture(scope="module")
def polys():
    rng = np.random.default_rng(3)
    ps = [star(rng, 7, 3.0, 3.0, 2.0), star(rng, 12, 7.0, 6.0, 2.5), star(rng, 4, 2.0, 8.0, 1.2),
          np.array([[5.0, 0.5], [9.0, 0.5], [9.0, 2.5], [6.0, 2.5], [6.0, 4.0], [5.0, 4.0]])]
    for p in ps:
        assert Polygon(p).is_valid
    return ps


@pytest.fixture(scope="module")
def packed(polys):
    return PG.pack(polys)


_inside = jax.jit(PG.inside)
_depth = jax.jit(PG.point_depth)
_gap = jax.jit(PG.segment_gap)
_viol = jax.jit(PG.segment_violation)


def test_pack_pads_with_vertex_zero(polys, packed):
    xy, n, rho = packed
    assert xy.shape == (4, 16, 2) and list(n) == [7, 12, 4, 6]
    np.testing.assert_array_equal(xy[2, 4:], np.broadcast_to(xy[2, 0], (12, 2)))
    for p, back in zip(polys, PG.unpack(xy, n), strict=True):
        np.testing.assert_allclose(back, p, atol=1e-6)
    # rho estimates the largest inscribed circle (shapely's, to its tolerance).
    for p, r in zip(polys, rho, strict=True):
        ref = shapely.maximum_inscribed_circle(Polygon(p), 1e-4).length
        assert abs(r - ref) < 0.03 * ref + 0.02


def test_inside_and_depth_against_shapely(polys, packed):
    xy, _, _ = packed
    rng = np.random.default_rng(4)
    q = rng.uniform(0, 10, (4000, 2)).astype(np.float32)
    ins = np.asarray(_inside(q, xy))
    dep = np.asarray(_depth(q, xy))
    for k, p in enumerate(polys):
        poly = Polygon(p)
        ref = np.array([poly.contains(Point(x)) for x in q])
        dist = np.array([poly.exterior.distance(Point(x)) for x in q])
        away = dist > 1e-4  # points on the boundary may go either way in float32
        np.testing.assert_array_equal(ins[away, k], ref[away])
        np.testing.assert_allclose(dep[:, k], np.where(ref, dist, 0.0), atol=2e-5)
        assert ref.sum() > 20  # the cases have teeth


def _random_segments(rng, m):
    a = rng.uniform(-1, 11, (m, 2))
    b = a + rng.normal(0, 2.0, (m, 2))
    return a.astype(np.float32), b.astype(np.float32)


def test_segment_gap_and_exact_check_against_shapely(polys, packed):
    xy, _, _ = packed
    rng = np.random.default_rng(5)
    a, b = _random_segments(rng, 3000)
    gap = np.asarray(_gap(a, b, xy))
    for k, p in enumerate(polys):
        poly = Polygon(p)
        ref = np.array([poly.distance(LineString([u, v])) for u, v in zip(a, b, strict=True)])
        hit = np.array([poly.intersects(LineString([u, v])) for u, v in zip(a, b, strict=True)])
        np.testing.assert_allclose(gap[:, k], ref, atol=2e-5)
        meets, margin = PG.exact_segments(a.astype(np.float64), b.astype(np.float64), p)
        np.testing.assert_array_equal(meets, hit)
        np.testing.assert_allclose(margin[~hit], ref[~hit], atol=1e-9)
        assert np.all(margin[hit] <= 0)
        assert hit.sum() > 100 and (~hit).sum() > 100


def test_exact_check_edge_cases():
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    segs = np.array([
        [[-1, 1], [3, 1]],        # straight through
        [[-1, 2], [3, 2]],        # along the top edge (collinear overlap)
        [[2, 3], [3, 2]],         # misses the corner (2, 2) by 1/sqrt(2)
        [[1, 3], [3, 1]],         # touches the corner (2, 2)
        [[0.5, 0.5], [1.5, 1.5]], # wholly inside
        [[-1, -1], [-0.5, 3]],    # outside, left
    ])
    meets, margin = PG.exact_segments(segs[:, 0], segs[:, 1], sq)
    assert list(meets) == [True, True, False, True, True, False]
    assert margin[2] == pytest.approx(np.sqrt(0.5)) and margin[4] == pytest.approx(-1.0)  # deepest at (1, 1)


def test_violation_zero_outside_and_growing_with_depth(polys, packed):
    xy, _, rho = packed
    rng = np.random.default_rng(6)
    a, b = _random_segments(rng, 2000)
    path = np.stack([a, b], axis=1)  # 2000 one-segment paths
    c, contact = (np.asarray(v)[:, 0] for v in _viol(path, xy, rho, 1e-5))
    for k, p in enumerate(polys):
        poly = Polygon(p)
        hit = np.array([poly.intersects(LineString([u, v])) for u, v in zip(a, b, strict=True)])
        dist = np.array([poly.distance(LineString([u, v])) for u, v in zip(a, b, strict=True)])
        clear = dist > 1e-4
        assert np.all(c[clear, k] == 0) and np.all(c[hit, k] >= PG.EPS)
        np.testing.assert_array_equal(contact[clear | hit, k], hit[clear | hit])
        # Brute-force depth: the deepest of the same 9 points along the segment, by shapely.
        t = np.linspace(0, 1, PG.N_DEPTH + 1)
        for i in np.flatnonzero(hit)[:40]:
            pts = a[i] + t[:, None] * (b[i] - a[i])
            d = max(poly.exterior.distance(Point(x)) if poly.contains(Point(x)) else 0.0 for x in pts)
            ref = PG.EPS + (1 - PG.EPS) * min(1.0, d / rho[k])
            assert c[i, k] == pytest.approx(ref, abs=2e-5)
    # Deeper is more: a chord moved towards the square's middle scores more.
    sq = PG.pack([np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])])
    ys = np.array([3.9, 3.0, 2.0], np.float32)
    chords = np.stack([np.c_[np.full(3, -1.0), ys], np.c_[np.full(3, 5.0), ys]], 1).astype(np.float32)
    v = np.asarray(_viol(chords, sq[0], sq[2], 1e-5)[0])[:, 0, 0]
    assert v[0] < v[1] < v[2] and v[2] == pytest.approx(1.0, abs=0.02)


def test_padding_does_not_change_results(polys):
    xy8, _, rho8 = PG.pack(polys[2:3])
    xy24, _, rho24 = PG.pack(polys[2:3], v_min=24)
    assert xy8.shape[1] == 8 and xy24.shape[1] == 24
    rng = np.random.default_rng(7)
    a, b = _random_segments(rng, 500)
    path = np.stack([a, b], axis=1)
    np.testing.assert_array_equal(np.asarray(_gap(a, b, xy8)), np.asarray(_gap(a, b, xy24)))
    np.testing.assert_array_equal(np.asarray(_viol(path, xy8, rho8, 1e-5)[0]),
                                  np.asarray(_viol(path, xy24, rho24, 1e-5)[0]))


def test_boundary_point_lies_on_the_boundary_near_the_waypoint(polys, packed):
    xy, _, rho = packed
    rng = np.random.default_rng(8)
    q = rng.uniform(0, 10, (300, 2)).astype(np.float32)
    k = rng.integers(0, len(polys), 300)
    boundary_point = jax.jit(PG.boundary_point)  # one program, not one per operation
    bp0 = np.asarray(boundary_point(jax.random.key(0), q, xy, rho, k, spread=0.0))
    bp = np.asarray(boundary_point(jax.random.key(1), q, xy, rho, k))
    for i in range(300):
        ring = Polygon(polys[k[i]]).exterior
        assert ring.distance(Point(bp[i])) < 1e-4
        near = ring.interpolate(ring.project(Point(q[i])))
        np.testing.assert_allclose(bp0[i], [near.x, near.y], atol=1e-4)
    # With the spread the points scatter along the ring around the nearest point.
    moved = np.linalg.norm(bp - bp0, axis=1)
    assert np.median(moved) > 0.05
    # With a margin the point lies that far outside.
    out = np.asarray(boundary_point(jax.random.key(1), q, xy, rho, k, margin=0.1))
    for i in range(0, 300, 7):
        poly = Polygon(polys[k[i]])
        assert not poly.contains(Point(out[i])) or poly.exterior.distance(Point(out[i])) < 1e-4
