"""Polygon zones in the model, in certify, in the preference-point mutation and in the exports:
against shapely (GEOS) and hand-made cases."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import jsonschema
import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon, shape
from test_export import SCHEMA

from uavjax import export as E
from uavjax import polygons as PG
from uavjax import problem, scenarios, terrain
from uavjax.algorithms import polygon_variation as PV
from uavjax.algorithms import uav_variation as UV

L_SHAPE = np.array([[4.0, 2.0], [8.0, 2.0], [8.0, 4.0], [6.0, 4.0], [6.0, 8.0], [4.0, 8.0]])
TRIANGLE = np.array([[1.5, 6.0], [3.0, 6.5], [2.0, 8.0]])


def make(model="safe", circles=(), polys=(L_SHAPE, TRIANGLE)):
    flat = terrain.grid([0.0, 10.0], [0.0, 10.0], np.zeros((2, 2)))
    return scenarios.make(
        name="poly", terrain=flat, zones=circles, polygons=list(polys),
        start=(0.5, 0.5, 1.0), end=(9.5, 9.5, 1.0), lower=(0, 0, 0), upper=(10, 10, 3),
        h_min=0.2, theta_max_deg=179.0, alpha_max_deg=60.0, l_min=0.01, l_max=20.0,
        n_waypoints=5, n_samples=8, n_samples_safe=8, constraint_model=model,
        origin=(36.5, -84.3, 0.0),
    )


_ev = jax.jit(problem.evaluate)
_step = jax.jit(UV.mutation_step, static_argnames=("params",))
_zone_point = jax.jit(PV.zone_point)
_outside = jax.jit(PV.outside_polygons)


def random_paths(sc, rng, n):
    free = np.c_[rng.uniform(0, 10, (n * 3, 2)), np.full(n * 3, 1.0)].reshape(n, 3, 3)
    s = np.broadcast_to(np.asarray(sc.start), (n, 1, 3))
    e = np.broadcast_to(np.asarray(sc.end), (n, 1, 3))
    return np.concatenate([s, free, e], axis=1).astype(np.float32)


def test_scenario_carries_padded_polygons():
    sc = make()
    assert sc.poly_xy.shape == (2, 8, 2) and list(np.asarray(sc.poly_n)) == [6.0, 3.0]
    assert scenarios.equal(sc, make())
    assert not scenarios.equal(sc, make(polys=(L_SHAPE,)))
    # Without polygons the scenario has none, and evaluates as before.
    assert make(polys=()).poly_xy.shape[0] == 0


def test_safe_model_exact_and_certified_by_construction():
    sc = make()
    rng = np.random.default_rng(0)
    paths = random_paths(sc, rng, 600)
    ev = _ev(paths, sc)
    g5 = np.asarray(ev.constraints)[:, 4]
    cert = problem.certify(paths, sc)
    # shapely decides independently whether a path's horizontal polyline meets a polygon.
    zones = [Polygon(L_SHAPE), Polygon(TRIANGLE)]
    hit = np.array([any(LineString(p[:, :2]).intersects(z) for z in zones) for p in paths])
    assert 100 < hit.sum() < 590  # both kinds of path occur
    np.testing.assert_array_equal(np.asarray(cert.nofly_ok), ~hit)
    # The model: g5 > 0 on every path that meets a zone (no sampling gap), and a path the
    # model calls clear passes certify's no-fly check (certified by construction).
    assert np.all(g5[hit] > 0)
    assert np.all(np.asarray(cert.nofly_ok)[g5 == 0])
    clear = np.array([min(LineString(p[:, :2]).distance(z) for z in zones) for p in paths])
    assert np.all(g5[clear > 1e-3] == 0)


def test_corner_cut_between_depth_points_still_counts():
    sc = make(polys=(L_SHAPE,))
    # A segment on the line x - y = 5.99, clipping the L's corner (8, 2) by 7 mm (the L
    # lies in x - y <= 6): no depth point lies inside, yet the segment enters the zone.
    p = np.array([[0.5, 0.5, 1], [5.89, -0.1, 1], [9.89, 3.9, 1], [9.5, 8.0, 1], [9.5, 9.5, 1]])
    a, b = p[1, :2], p[2, :2]
    assert LineString([a, b]).intersects(Polygon(L_SHAPE))
    t = np.linspace(0, 1, PG.N_DEPTH + 1)
    assert not any(Polygon(L_SHAPE).contains(Point(a + s * (b - a))) for s in t)
    ev = _ev(p.astype(np.float32), sc)
    assert float(ev.segment_nofly[1]) == pytest.approx(PG.EPS, rel=1e-4)
    c = problem.certify(p, sc)
    assert not c.nofly_ok and int(c.nofly_zone) == 0 and int(c.nofly_segment) == 1
    assert "no-fly polygon 0" in c.reasons()[0]


def test_circles_and_polygons_share_the_mean():
    sc = make(circles=[(7.0, 7.5, 1.0)], polys=(L_SHAPE,))
    # One segment through the circle's centre (term 1) and through the L's deepest region.
    p = np.array([[0.5, 0.5, 1], [5.0, 1.0, 1], [5.0, 7.5, 1], [9.0, 7.5, 1], [9.5, 9.5, 1]], np.float32)
    ev = _ev(p, sc)
    c5 = np.asarray(ev.segment_nofly)
    rho = float(sc.poly_rho[0])
    # Segment 1 runs up the L's vertical bar at x = 5, 1 from both walls: depth 1.
    assert c5[1] == pytest.approx(PG.EPS + (1 - PG.EPS) * min(1.0, 1.0 / rho), rel=1e-4)
    # Segment 2 (y = 7.5, x 5 -> 9) meets the circle through its centre (1) and the L (its
    # deepest point on the segment: x = 5, 0.5 from the top wall) -> mean of the two.
    want_poly = PG.EPS + (1 - PG.EPS) * 0.5 / rho
    assert c5[2] == pytest.approx((1.0 + want_poly) / 2, rel=1e-3)
    c = problem.certify(p, sc)
    assert not c.nofly_ok and float(c.nofly_margin) < 0


def test_paper_model_samples_score_depth():
    sc = make(model="paper", polys=(L_SHAPE,))
    p = np.array([[0.5, 0.5, 1], [5.0, 1.0, 1], [5.0, 7.5, 1], [9.0, 8.0, 1], [9.5, 9.5, 1]], np.float32)
    ev = _ev(p, sc)
    q = np.asarray(p)
    poly = Polygon(L_SHAPE)
    rho = float(sc.poly_rho[0])
    for j in range(4):  # Formula 11's counterpart: mean of depth / rho over the samples inside
        t = np.arange(1, sc.n_samples + 1) / sc.n_samples
        pts = q[j, :2] + t[:, None] * (q[j + 1, :2] - q[j, :2])
        vals = [poly.exterior.distance(Point(x)) / rho for x in pts if poly.contains(Point(x))]
        want = np.mean(vals) if vals else 0.0
        assert float(ev.segment_nofly[j]) == pytest.approx(want, abs=1e-5)
    assert float(ev.segment_nofly[1]) > 0


def test_mutation_points_on_the_polygon_boundary():
    sc = make(polys=(L_SHAPE, TRIANGLE))
    rng = np.random.default_rng(1)
    inside_l = np.c_[rng.uniform(4.2, 5.8, 50), rng.uniform(2.2, 7.8, 50)].astype(np.float32)
    circle = jnp.zeros_like(inside_l)  # no circles: the circle point must never be chosen
    xp = np.asarray(_zone_point(jax.random.key(0), inside_l, circle, sc))
    ring = Polygon(L_SHAPE).exterior
    assert max(ring.distance(Point(x)) for x in xp) < 1e-4
    assert not np.asarray(_outside(inside_l, sc)).any()
    assert np.asarray(_outside(np.array([[9.0, 9.0]], np.float32), sc)).all()
    # With a circle the waypoint is deeper in, the circle's point is kept.
    sc2 = make(circles=[(5.0, 5.0, 3.0)], polys=(L_SHAPE,))
    w = np.array([[5.0, 5.0]], np.float32)  # the circle's centre (ratio 0), inside the L too
    assert np.array_equal(np.asarray(_zone_point(jax.random.key(0), w, jnp.ones((1, 2)), sc2)), [[1.0, 1.0]])


def test_mutation_step_uses_the_polygon_rule():
    sc = make(polys=(L_SHAPE,))
    n, n_w = 16, sc.n_waypoints
    rng = np.random.default_rng(2)
    paths = np.broadcast_to(np.asarray([sc.start, [5, 3, 1], [5, 5, 1], [5, 7, 1], sc.end], np.float32), (n, n_w, 3)).copy()
    paths[:, 1:-1, :2] += rng.normal(0, 0.2, (n, n_w - 2, 2)).astype(np.float32)
    none = jnp.zeros((n, n_w), bool)
    params = UV.DEFAULT_PARAMS._replace(F=0.0)  # x' = x_p: the new waypoint is the preference point
    out, _, q5b, info = _step(jax.random.key(3), jnp.asarray(paths), jnp.asarray(paths),
                                         none, none, none, none, jnp.asarray(False), sc, params)
    rule = np.asarray(info["rule"])
    assert np.all(rule == UV.RULE_NOFLY)
    ring = Polygon(L_SHAPE).exterior
    assert max(ring.distance(Point(x)) for x in np.asarray(info["xp"])) < 1e-4


def test_polygon_exports_read_back(tmp_path):
    sc = make(polys=(L_SHAPE, TRIANGLE))
    p = np.array([[0.5, 0.5, 1], [9.0, 0.8, 1], [9.3, 5.0, 1], [9.4, 8.0, 1], [9.5, 9.5, 1]], np.float32)
    assert bool(problem.certify(p, sc).nofly_ok)
    plan = json.loads(open(E.export_plan(p, sc, tmp_path / "p.plan")).read())
    jsonschema.validate(plan, SCHEMA)
    fences = plan["geoFence"]["polygons"]
    assert len(fences) == 2 and all(f["inclusion"] is False for f in fences)
    for f, ring in zip(fences, (L_SHAPE, TRIANGLE), strict=True):
        ll = np.asarray(f["polygon"])  # [lat, lon], clockwise on the map
        x, y = ll[:, 1], ll[:, 0]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0
        back = E.geodetic_to_local(ll[:, 0], ll[:, 1], 0.0, sc.origin)[:, :2]
        np.testing.assert_allclose(back[::-1], ring, atol=1e-6)
    gj = json.loads(open(E.export_geojson(p, sc, tmp_path / "p.geojson")).read())
    path = LineString(np.asarray(gj["features"][0]["geometry"]["coordinates"])[:, :2])
    zones = [shape(f["geometry"]) for f in gj["features"][1:]]
    assert len(zones) == 2 and all(z.is_valid for z in zones)
    assert not any(path.intersects(z) for z in zones)
    straight = LineString([path.coords[0], path.coords[-1]])
    assert any(straight.intersects(z) for z in zones)


def test_top_view_draws_the_polygons():
    from matplotlib.patches import Polygon as MplPolygon

    from uavjax import plot

    fig = plot.plot_top(make(polys=(L_SHAPE, TRIANGLE)), None)
    drawn = [p for p in fig.axes[0].patches if isinstance(p, MplPolygon)]
    assert len(drawn) == 4  # fill and hatched outline of each
    np.testing.assert_allclose(drawn[0].get_xy()[:6], L_SHAPE, atol=1e-6)
