"""Zones, coordinate systems and export in geographic files: long GeoJSON edges followed in
the local frame (checked against pyproj and shapely, not against the loader's own code), one
line per bad zone file or crs, and GeoJSON across the antimeridian (RFC 7946, 3.1.9)."""

from __future__ import annotations

import json

import numpy as np
import pyproj
import pytest
from shapely.geometry import LineString, Point, Polygon
from test_scenario_files import dumps

from uavjax import export as E
from uavjax import scenarios
from uavjax.geo.zones import CHORD_TOLERANCE_M, MAX_ADDED_VERTICES, ZONE_GROWTH_M
from uavjax.polygons import unpack
from uavjax.scenarios import ScenarioError

GEOD = pyproj.Geod(ellps="WGS84")
# The QA's big.geojson: a 134 x 98 km rectangle in lon/lat whose southern edge (lat 36.62)
# crosses a 27 x 28 km mission box; projected vertex by vertex, that edge bows 262 m.
BIG = [[-85.0, 36.62], [-83.5, 36.62], [-83.5, 37.5], [-85.0, 37.5], [-85.0, 36.62]]


def lonlat_doc(start, end, lower, upper, **over):
    doc = {
        "name": "zones", "crs": "EPSG:4326",
        "path": {"start": start, "end": end, "n_waypoints": 12},
        "bounds": {"lower": lower, "upper": upper},
        "limits": {"h_min": 0.1, "theta_max_deg": 60.0, "alpha_max_deg": 30.0, "l_min": 0.3,
                   "l_max": 5.0},
        "terrain": {"type": "peaks", "peaks": [{"h": 0.2, "o1": 0.0, "o2": 0.0, "L1": 100.0, "L2": 100.0}]},
    }
    doc.update(over)
    return doc


def mission(tmp_path, zones_text=None, start=(-84.25, 36.60, 0.5), **over):
    """A lon/lat mission (the QA's big.toml box) with ``zones_text`` as its zones file."""
    doc = lonlat_doc(list(start), [-84.35, 36.47, 0.6], [-84.4, 36.45, 0.0], [-84.1, 36.7, 3.0], **over)
    if zones_text is not None:
        zf = tmp_path / "z.geojson"
        zf.write_bytes(zones_text if isinstance(zones_text, bytes) else zones_text.encode())
        doc["zones_file"] = "z.geojson"
    p = tmp_path / "m.toml"
    p.write_text(dumps(doc))
    return p


def polygon_fc(ring, name="R-1"):
    return json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": name}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]})


def tmerc(origin):
    """The frame's projection, built here from its published definition."""
    lat0, lon0, _ = origin
    return pyproj.Transformer.from_crs(
        "EPSG:4326", f"+proj=tmerc +lat_0={lat0} +lon_0={lon0} +k_0=1 +x_0=0 +y_0=0 +datum=WGS84", always_xy=True)


def true_boundary_m(ring, origin, n=2001):
    """Points of the ring's true edges (straight in lon/lat, RFC 7946), projected, metres."""
    t = np.linspace(0.0, 1.0, n)
    ring = np.asarray(ring, float)
    pts = np.concatenate([a + t[:, None] * (b - a) for a, b in zip(ring[:-1], ring[1:], strict=True)])
    x, y = tmerc(origin).transform(pts[:, 0], pts[:, 1])
    return np.c_[x, y]


def test_long_lonlat_edges_are_followed_within_the_tolerance(tmp_path):
    sc = scenarios.load(mission(tmp_path, polygon_fc(BIG)))
    (ring,) = unpack(np.asarray(sc.poly_xy), np.asarray(sc.poly_n))
    local = Polygon(np.asarray(ring, float) * 1000.0)  # km -> m
    true = true_boundary_m(BIG, sc.origin)
    # Every point of the true edge lies inside the model's zone (it is grown by ZONE_GROWTH_M,
    # more than the chords' bulge and the float32 rounding of the ring) ...
    inside = np.array([local.contains(Point(p)) for p in true])
    assert inside.all(), true[~inside][:3]
    # ... and the zone is no fatter than that growth: each edge's offset, up to a mitred
    # corner of this near-rectangle (sqrt(2) times it).
    true_line = LineString(np.r_[true, true[:1]])
    far = max(true_line.distance(Point(v)) for v in local.exterior.coords)
    assert far <= ZONE_GROWTH_M * 1.5, far
    assert min(true_line.distance(Point(p)) for p in local.exterior.coords) >= ZONE_GROWTH_M - CHORD_TOLERANCE_M - 0.01
    # The check has teeth: the chord between the file's own corners misses the edge by far.
    corners = np.c_[tmerc(sc.origin).transform(*np.asarray(BIG).T)]
    south = true[: len(true) // 4]
    assert LineString(corners[:2]).distance(Point(south[len(south) // 2])) > 200.0
    # Bounded: the densified ring stays small (chord error falls as 1/k^2).
    assert 4 < len(ring) < 4 + 200


def test_start_just_inside_a_long_edge_is_refused(tmp_path):
    # 36.6212 is 133 m north of the edge at 36.62 (pyproj's geodesic): inside the true zone,
    # but outside a zone drawn between the projected corners.
    assert GEOD.inv(-84.25, 36.62, -84.25, 36.6212)[2] == pytest.approx(133.0, abs=1.0)
    with pytest.raises(ScenarioError) as e:
        scenarios.load(mission(tmp_path, polygon_fc(BIG), start=(-84.25, 36.6212, 0.5)))
    assert str(e.value) == (f"{tmp_path / 'm.toml'}: path.start: lies inside the polygon no-fly zone "
                            "feature 0 ('R-1') of zones_file 'z.geojson'")


def test_a_ring_needing_too_many_vertices_is_one_line(tmp_path):
    huge = [[-120.0, 10.0], [-50.0, 10.0], [-50.0, 60.0], [-120.0, 60.0], [-120.0, 10.0]]
    with pytest.raises(ScenarioError) as e:
        scenarios.load(mission(tmp_path, polygon_fc(huge, "huge")))
    msg = str(e.value)
    assert "\n" not in msg and "zones_file: zones_file" in msg and "feature 0 ('huge')" in msg
    assert f"more than {MAX_ADDED_VERTICES} added vertices" in msg


FEATURE = '{"type": "Feature", "properties": %s, "geometry": %s}'
POINT = '{"type": "Point", "coordinates": [-84.3, 36.5]}'


@pytest.mark.parametrize("text, where, what", [
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"name": "z0"}', '{"type": "Polygon", "coordinates": []}')),
     "feature 0 ('z0')", "empty Polygon (no coordinates)"),
    ('{"type": "FeatureCollection", "features": null}', "", "features must be an array of Features, got None"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ("[1]", POINT)),
     "feature 0", "properties must be an object or null, got [1]"),
    ('{"type": "FeatureCollection", "crs": {"properties": "x"}, "features": []}', "", "member crs must be"),
    ('{"type": "FeatureCollection", "crs": "EPSG:32616", "features": []}', "", "member crs must be"),
    ('{"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "EPSG:5703"}}, "features": []}',
     "crs", "is a Vertical CRS, not a horizontal CRS"),
    (b'{"type": "Feature", "properties": {"name": "Z\xfcrich", "radius_m": 50}, "geometry": ' + POINT.encode() + b"}",
     "", "is not UTF-8 text (byte 0xfc at offset 45)"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"name": "z0"}', json.dumps(
        {"type": "Polygon", "coordinates": [[[-84.3, 36.5], [-84.2, 36.5], [-84.2, 95], [-84.3, 36.5]]]}))),
     "feature 0 ('z0')", "latitude 95 is outside -90..90"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"name": "z0"}', json.dumps(
        {"type": "Polygon", "coordinates": [[[179.9, 36.5], [-179.9, 36.5], [-179.9, 36.6], [179.9, 36.5]]]}))),
     "feature 0 ('z0')", "spans more than 180 degrees"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"name": "z0"}', "null")),
     "feature 0 ('z0')", "no geometry (null or missing)"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"radius_m": 1e400}', POINT)),
     "feature 0", "radius_m in (0, 1e9] (metres), got inf"),
    ('{"type": "FeatureCollection", "features": [%s]}' % (FEATURE % ('{"radius_m": 1%s}' % ("0" * 400), POINT)),
     "feature 0", "radius_m in (0, 1e9] (metres), got 1000"),
])
def test_bad_zone_files_are_one_line(tmp_path, text, where, what):
    with pytest.raises(ScenarioError) as e:
        scenarios.load(mission(tmp_path, text))
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{tmp_path / 'm.toml'}: zones_file: ")
    assert "z.geojson" in msg and where in msg and what in msg


@pytest.mark.parametrize("crs, what", [
    ("+proj=longlat +R=1", "crs: PROJ cannot convert '+proj=longlat +R=1' to WGS84"),
    ("EPSG:5703", "crs: 'EPSG:5703' is a Vertical CRS, not a horizontal CRS"),
    ("EPSG:4326+5773", "crs: 'EPSG:4326+5773' is a Compound CRS, not a horizontal CRS"),
    ("EPSG:4979", "crs: 'EPSG:4979' is a Geographic 3D CRS, not a horizontal CRS"),
    ("EPSG:4978", "crs: 'EPSG:4978' is a Geocentric CRS, not a horizontal CRS"),
])
def test_crs_that_is_not_a_horizontal_earth_crs_is_one_line(tmp_path, crs, what):
    with pytest.raises(ScenarioError) as e:
        scenarios.load(mission(tmp_path, crs=crs))
    assert str(e.value).startswith(f"{tmp_path / 'm.toml'}: {what}")
    assert "\n" not in str(e.value)


def test_a_proj_error_that_escapes_is_still_one_line(tmp_path, monkeypatch):
    import uavjax.geo.mission as mission_module

    def boom(*args):
        raise pyproj.exceptions.ProjError("internal failure")

    p = mission(tmp_path)
    monkeypatch.setattr(mission_module, "convert", boom)
    with pytest.raises(ScenarioError) as e:
        scenarios.load(p)
    assert str(e.value) == f"{p}: (geo): PROJ cannot convert the coordinates (internal failure)"


def test_horizontal_crs_still_load(tmp_path):
    # A bound CRS (a datum shift to WGS84) and a sphere are horizontal: they load, and the
    # start lands where pyproj puts it.
    for crs in ("+proj=longlat +ellps=intl +towgs84=-87,-98,-121", "+proj=longlat +R=6371000"):
        sc = scenarios.load(mission(tmp_path, crs=crs))
        lon, lat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(-84.25, 36.60)
        x, y = tmerc(sc.origin).transform(lon, lat)
        assert np.allclose(np.asarray(sc.start)[:2] * 1000, [x, y], atol=0.01)


def test_default_origin_near_a_pole_names_the_bounds(tmp_path):
    doc = lonlat_doc([10.0, 89.55, 0.5], [30.0, 89.85, 1.0], [0.0, 89.5, 0.0], [40.0, 89.9, 4.0])
    p = tmp_path / "pole.toml"
    p.write_text(dumps(doc))
    with pytest.raises(ScenarioError) as e:
        scenarios.load(p)
    assert str(e.value).startswith(f"{p}: bounds: with no [origin], the origin defaults to the middle of the box, "
                                   "which lies at latitude 89.7")
    # With an origin the user chose inside -89..89, the same box loads.
    doc["origin"] = {"lat": 89.0, "lon": 20.0}
    p.write_text(dumps(doc))
    assert scenarios.load(p).origin == (89.0, 20.0, 0.0)


def test_box_in_continuous_longitudes_east_of_180(tmp_path):
    # The middle of this box is at 180.3 = -179.7: the default origin takes the wrapped value.
    doc = lonlat_doc([180.15, -16.1, 0.5], [180.45, -15.9, 1.0], [180.1, -16.2, 0.0], [180.5, -15.8, 4.0])
    p = tmp_path / "east.toml"
    p.write_text(dumps(doc))
    sc = scenarios.load(p)
    assert sc.origin[1] == pytest.approx(-179.7) and sc.origin[0] == pytest.approx(-16.0, abs=1e-3)
    x, y = tmerc(sc.origin).transform(180.15 - 360.0, -16.1)
    assert np.allclose(np.asarray(sc.start)[:2] * 1000, [x, y], atol=0.01)


def _anti_scenario(tmp_path):
    doc = lonlat_doc([179.85, -16.1, 0.5], [180.15, -15.9, 1.0], [179.8, -16.2, 0.0], [180.2, -15.8, 4.0],
                     zones=[{"x": 180.0, "y": -16.0, "r": 3.0}])
    p = tmp_path / "anti.toml"
    p.write_text(dumps(doc))
    return scenarios.load(p)


def _continuous(lon):
    """Longitudes near the antimeridian on one continuous scale (-179.9 -> 180.1)."""
    return np.where(np.asarray(lon) < 0, np.asarray(lon) + 360.0, lon)


def test_geojson_across_the_antimeridian_is_cut_there(tmp_path):
    sc = _anti_scenario(tmp_path)
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)
    E.export(path, sc, tmp_path / "out", formats=("geojson",), force=True)  # it crosses the zone
    doc = json.loads((tmp_path / "out" / "path.geojson").read_text())
    line, circle = doc["features"][0]["geometry"], doc["features"][1]["geometry"]
    assert line["type"] == "MultiLineString" and circle["type"] == "MultiPolygon"
    parts = [np.asarray(q, float) for q in line["coordinates"]]
    rings = [np.asarray(poly[0], float) for poly in circle["coordinates"]]
    for q in parts + rings:
        # RFC 7946 3.1.9: no part crosses the antimeridian, and each stays small.
        assert np.all(np.abs(q[:, 0]) <= 180.0) and np.ptp(q[:, 0]) < 0.3
    allpos = np.concatenate(parts)
    assert np.ptp(_continuous(allpos[:, 0])) < 0.35  # 0.3 deg of path, not 360
    # Every position maps back onto the local path: the waypoints to themselves, the cut
    # points (longitude +-180) onto the leg they cut, within the centimetres by which a
    # 3.5 km leg straight in lon/lat (where the cut is made) differs from one straight here.
    back = E.geodetic_to_local(allpos[:, 1], allpos[:, 0], allpos[:, 2], sc.origin, sc.units)
    cut = np.abs(allpos[:, 0]) == 180.0
    assert cut.sum() == 2 and np.allclose(back[~cut], path, atol=1e-6)
    legs = LineString(path[:, :2])
    assert max(legs.distance(Point(b[:2])) for b in back[cut]) < 1e-3  # km
    # The zone's parts: every vertex on or between the circle and its circumscribed 64-gon.
    (cx, cy), r = np.asarray(sc.zones_xy, float)[0], float(np.asarray(sc.zones_r)[0])
    ring = np.concatenate(rings)
    zb = E.geodetic_to_local(ring[:, 1], ring[:, 0], 0.0, sc.origin, sc.units)
    d = np.hypot(zb[:, 0] - cx, zb[:, 1] - cy)
    assert d.min() >= r * (1 - 1e-6) and d.max() <= r / np.cos(np.pi / 64) * (1 + 1e-6)
    # Together the parts cover the zone's area: nothing dropped at the cut.
    area = sum(Polygon(np.c_[_continuous(q[:, 0]), q[:, 1]]).area for q in rings)
    whole = Polygon(np.c_[_continuous(ring[:, 0]), ring[:, 1]]).convex_hull.area
    assert area == pytest.approx(whole, rel=1e-3)


def test_geojson_path_that_does_not_cross_keeps_every_waypoint(tmp_path):
    # Away from the antimeridian the LineString is the waypoints, one position each, a
    # repeated waypoint included (export --force writes any path).
    sc = _anti_scenario(tmp_path)
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)[:5]
    path = np.insert(path, 2, path[2], axis=0)  # waypoint 2 twice
    E.export(path, sc, tmp_path / "out", formats=("geojson",), force=True)
    line = json.loads((tmp_path / "out" / "path.geojson").read_text())["features"][0]["geometry"]
    assert line["type"] == "LineString" and len(line["coordinates"]) == len(path)
    pos = np.asarray(line["coordinates"], float)
    np.testing.assert_allclose(E.geodetic_to_local(pos[:, 1], pos[:, 0], pos[:, 2], sc.origin, sc.units),
                               path, atol=1e-6)


def test_plan_and_waypoints_across_the_antimeridian_stay_in_range(tmp_path):
    sc = _anti_scenario(tmp_path)
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)
    E.export(path, sc, tmp_path / "out", formats=("plan", "waypoints"), force=True)
    plan = json.loads((tmp_path / "out" / "path.plan").read_text())
    ll = np.array([plan["mission"]["plannedHomePosition"][:2]] + [it["params"][4:6] for it in plan["mission"]["items"]])
    rows = [ln.split("\t") for ln in (tmp_path / "out" / "path.waypoints").read_text().splitlines()[1:]]
    wl = np.array([[float(r[8]), float(r[9])] for r in rows])
    for lat_lon, atol in ((ll, 1e-6), (wl, 2e-6)):  # .waypoints keeps 8 decimals
        # Autopilots want -180..180 per point; the points still land on the path.
        assert np.all(np.abs(lat_lon[:, 1]) <= 180.0) and (lat_lon[:, 1] < 0).any() and (lat_lon[:, 1] > 0).any()
        back = E.geodetic_to_local(lat_lon[:, 0], lat_lon[:, 1], 0.0, sc.origin, sc.units)
        assert np.allclose(back[:, :2], path[:, :2], atol=atol)


def test_plan_polygon_fence_across_the_antimeridian_is_cut_there(tmp_path):
    # An autopilot tests a polygon fence in plain latitude/longitude: a zone across 180 goes
    # as its parts on either side, clockwise, in -180..180, together the zone itself.
    ring = [[179.95, -16.05], [180.05, -16.05], [180.05, -15.95], [179.95, -15.95], [179.95, -16.05]]
    (tmp_path / "z.geojson").write_text(polygon_fc(ring))
    doc = lonlat_doc([179.85, -16.1, 0.5], [180.15, -15.9, 1.0], [179.8, -16.2, 0.0], [180.2, -15.8, 4.0],
                     zones_file="z.geojson")
    p = tmp_path / "anti.toml"
    p.write_text(dumps(doc))
    sc = scenarios.load(p)
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)
    E.export(path, sc, tmp_path / "out", formats=("plan",), force=True)
    fences = json.loads((tmp_path / "out" / "path.plan").read_text())["geoFence"]["polygons"]
    assert len(fences) == 2 and all(f["inclusion"] is False for f in fences)
    parts = [np.asarray(f["polygon"], float) for f in fences]  # [lat, lon]
    for q in parts:
        assert np.all(np.abs(q[:, 1]) <= 180.0) and np.ptp(q[:, 1]) < 0.2
        x, y = q[:, 1], q[:, 0]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) < 0  # clockwise
    assert {bool(np.all(q[:, 1] > 0)) for q in parts} == {True, False}  # one part each side
    # Together the parts are the zone the model holds (the file's ring, grown by 0.55 m).
    area = sum(Polygon(np.c_[_continuous(q[:, 1]), q[:, 0]]).area for q in parts)
    whole = Polygon(np.c_[_continuous(np.asarray(ring)[:, 0]), np.asarray(ring)[:, 1]]).area
    assert area == pytest.approx(whole, rel=1e-3)


def test_a_map_reaching_a_pole_is_refused_and_a_ring_round_one_is_not_exported(tmp_path):
    """Origin 89 N, box to y = 124 km: past the pole (at y ~ 111.7 km). Such a box was loaded,
    ran, and then shapely raised a TopologyException exporting a zone round the pole."""
    text = tmp_path / "pole.toml"
    doc = {"name": "pole", "units": "km", "zones": [{"x": 0.0, "y": 111.7, "r": 1.0}],
           "origin": {"lat": 89.0, "lon": 0.0, "alt": 0.0},
           "path": {"start": [-3.0, 102.0, 0.5], "end": [3.0, 121.0, 0.5], "n_waypoints": 6},
           "bounds": {"lower": [-6.0, 100.0, 0.0], "upper": [6.0, 124.0, 2.0]},
           "limits": {"h_min": 0.1, "theta_max_deg": 60.0, "alpha_max_deg": 30.0, "l_min": 0.5,
                      "l_max": 8.0},
           "terrain": {"type": "peaks", "peaks": [{"h": 0.2, "o1": 5.0, "o2": -5.0, "L1": 10.0, "L2": 10.0}]}}
    text.write_text(dumps(doc))
    with pytest.raises(scenarios.ScenarioError) as e:
        scenarios.load(text)
    assert str(e.value).endswith("bounds.upper[1]: y = 124 km from the origin's latitude 89 reaches 90.12, "
                                 "past the north pole; the map must not reach a pole")
    # the same box short of the pole loads (origin 89 with y to 100 km reaches 89.90)
    doc["bounds"]["upper"][1], doc["bounds"]["lower"][1] = 100.0, -30.0
    doc["path"] = {"start": [-3.0, -28.0, 0.5], "end": [3.0, -2.0, 0.5], "n_waypoints": 6}
    doc["zones"] = [{"x": 0.0, "y": -15.0, "r": 1.0}]
    text.write_text(dumps(doc))
    sc = scenarios.load(text)
    # Built in code, the same zone round the pole is refused by the exporter in one line.
    polar = sc.replace(zones_xy=np.array([[0.0, 111.7]], np.float32), zones_r=np.array([1.0], np.float32))
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 6)
    with pytest.raises(ValueError, match="^a no-fly zone encloses the north pole, which a latitude/longitude"):
        E.export(path, polar, tmp_path / "out", formats=("geojson",), force=True)


@pytest.mark.parametrize("where", ["geojson", "toml"])
def test_a_circle_zone_holds_its_ground_circle_far_from_the_meridian(tmp_path, where):
    """A 20 km zone 110 km east of the frame's meridian: the frame stretches lengths by
    1 + E^2 / 2R^2 there, and the model's circle (radius 20 km in the frame) sat 3 m inside the
    ground circle, so a path certified in the frame crossed the zone on the ground. Every
    point of the model circle, taken back to the ground by the frame's published projection,
    must lie at least 20 km (geodesic, WGS84) from the centre."""
    centre = (11.9, 45.0)
    doc = lonlat_doc([9.2, 44.2, 0.5], [11.8, 45.8, 0.6], [9.0, 44.0, 0.0], [12.0, 46.0, 3.0])
    doc["limits"]["l_max"] = 40.0
    if where == "geojson":
        (tmp_path / "z.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": [
            {"type": "Feature", "properties": {"radius_m": 20000.0},
             "geometry": {"type": "Point", "coordinates": list(centre)}}]}))
        doc["zones_file"] = "z.geojson"
    else:
        doc["zones"] = [{"x": centre[0], "y": centre[1], "r": 20.0}]  # km, the file's units
    p = tmp_path / "wide.toml"
    p.write_text(dumps(doc))
    sc = scenarios.load(p)
    (cx, cy), r = np.asarray(sc.zones_xy, np.float64)[0], float(np.asarray(sc.zones_r)[0])
    assert cx > 100.0  # the case has teeth: far east of the meridian (scale error 1.5e-4)
    a = np.linspace(0.0, 2.0 * np.pi, 7200, endpoint=False)
    lon, lat = tmerc(sc.origin).transform(1000.0 * (cx + r * np.cos(a)), 1000.0 * (cy + r * np.sin(a)),
                                          direction="INVERSE")
    _, _, d = pyproj.Geod(ellps="WGS84").inv(np.full(a.size, centre[0]), np.full(a.size, centre[1]), lon, lat)
    assert d.min() >= 20000.0 and d.max() < 20000.0 * 1.001, (d.min(), d.max())


def test_a_point_outside_the_box_under_crs_says_the_numbers_are_local(tmp_path):
    """path.end written lat-first gave "x = 538.701 is outside the bounds [-13.9, 13.9]":
    numbers that appear nowhere in the file."""
    doc = lonlat_doc([-84.25, 36.60, 0.5], [36.47, -84.35, 0.6], [-84.4, 36.45, 0.0], [-84.1, 36.7, 3.0])
    p = tmp_path / "swapped.toml"
    p.write_text(dumps(doc))
    with pytest.raises(scenarios.ScenarioError) as e:
        scenarios.load(p)
    msg = str(e.value)
    assert "path.end: x = " in msg and "converted from the crs 'EPSG:4326'" in msg and "\n" not in msg


def test_exported_zones_keep_their_names(tmp_path):
    """The GeoJSON export called every zone "no-fly zone i" / "no-fly polygon i", so an
    operator could not tell which fence was which restricted area."""
    ring = [[-84.30, 36.55], [-84.28, 36.55], [-84.28, 36.57], [-84.30, 36.57], [-84.30, 36.55]]
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "R-4009 quarry"}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"radius_m": 300.0}, "geometry": {"type": "Point", "coordinates": [-84.2, 36.5]}}]}
    (tmp_path / "z.geojson").write_text(json.dumps(fc))
    doc = lonlat_doc([-84.25, 36.60, 0.5], [-84.35, 36.47, 0.6], [-84.4, 36.45, 0.0], [-84.1, 36.7, 3.0],
                     zones_file="z.geojson", zones=[{"x": -84.15, "y": 36.65, "r": 0.4, "name": "stadium"}])
    p = tmp_path / "named.toml"
    p.write_text(dumps(doc))
    sc = scenarios.load(p)
    assert sc.zone_names == ("stadium", "") and sc.polygon_names == ("R-4009 quarry",)
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)
    E.export(path, sc, tmp_path / "out", formats=("geojson",), force=True)
    feats = json.loads((tmp_path / "out" / "path.geojson").read_text())["features"]
    assert [f["properties"]["name"] for f in feats[1:]] == ["stadium", "no-fly zone 1", "R-4009 quarry"]


def test_a_zones_file_with_a_byte_order_mark_is_read(tmp_path):
    """The scenario file's BOM was read, the zones file's refused as invalid JSON."""
    ring = [[-84.30, 36.55], [-84.28, 36.55], [-84.28, 36.57], [-84.30, 36.57], [-84.30, 36.55]]
    plain = mission(tmp_path, polygon_fc(ring))
    sc_plain = scenarios.load(plain)
    (tmp_path / "z.geojson").write_bytes(b"\xef\xbb\xbf" + polygon_fc(ring).encode())
    assert scenarios.equal(scenarios.load(plain), sc_plain)


def test_zones_outside_the_box_are_dropped_and_a_file_of_only_such_zones_is_refused(tmp_path):
    """A zone file written [lat, lon] (or with an EPSG:4326 crs member in its official lat, lon
    order) put its zones thousands of km away, and the run planned through the area meant,
    saying certified. Zones wholly outside the box cannot meet a path and are dropped; a file
    with nothing left is refused, naming the nearest zone and its distance."""
    near = [[-84.30, 36.55], [-84.28, 36.55], [-84.28, 36.57], [-84.30, 36.57], [-84.30, 36.55]]
    far = [[-84.0, 37.0], [-83.9, 37.0], [-83.9, 37.1], [-84.0, 37.1], [-84.0, 37.0]]  # north-east
    only_near = scenarios.load(mission(tmp_path, polygon_fc(near)))
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": n}, "geometry": {"type": "Polygon", "coordinates": [r]}}
        for n, r in (("away", far), ("R-1", near))] + [
        {"type": "Feature", "properties": {"radius_m": 500.0},
         "geometry": {"type": "Point", "coordinates": [-83.0, 36.6]}}]}
    both = scenarios.load(mission(tmp_path, json.dumps(fc)))
    assert scenarios.equal(both, only_near) and both.polygon_names == ("R-1",)
    # A circle centred 0.9 km east of the box reaches into it by its 3 km radius: kept.
    reach = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"radius_m": 3000.0},
         "geometry": {"type": "Point", "coordinates": [-84.09, 36.60]}}]}
    radii = np.asarray(scenarios.load(mission(tmp_path, json.dumps(reach))).zones_r)
    assert np.count_nonzero(radii > 2.9) == 1
    swapped = [[y, x] for x, y in near]
    with pytest.raises(ScenarioError, match=(
            r"zones_file: none of the 1 zones of '.*z.geojson' reaches the mission box: the "
            r"nearest, feature 0 \('R-1'\), lies [0-9.e+]+ km outside it\. Are its positions "
            r"\[lon, lat\]")) as e:
        scenarios.load(mission(tmp_path, polygon_fc(swapped)))
    assert "\n" not in str(e.value)
    # swapped, the square lies thousands of km away (in the Southern Ocean)
    d_km = float(str(e.value).split("lies ")[1].split(" km")[0])
    assert 5000 < d_km < 20000


def test_a_start_inside_a_zones_file_circle_names_the_feature(tmp_path):
    # It was called zones[1], a TOML entry that does not exist (the file's circles follow the
    # TOML's zones in the model's list).
    fc = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "far"}, "geometry": {"type": "Polygon", "coordinates": [
            [[-84.30, 36.55], [-84.28, 36.55], [-84.28, 36.57], [-84.30, 36.57], [-84.30, 36.55]]]}},
        {"type": "Feature", "properties": {"name": "mast", "radius_m": 300.0},
         "geometry": {"type": "Point", "coordinates": [-84.2505, 36.6001]}}]}
    p = mission(tmp_path, json.dumps(fc), zones=[{"x": -84.15, "y": 36.65, "r": 0.4}])
    with pytest.raises(ScenarioError, match=r"path.start: lies inside no-fly zone feature 1 "
                                            r"\('mast'\) of zones_file 'z.geojson' \(distance") as e:
        scenarios.load(p)
    assert "\n" not in str(e.value)
    inline = mission(tmp_path, None, zones=[{"x": -84.15, "y": 36.65, "r": 0.4},
                                            {"x": -84.2505, "y": 36.6001, "r": 0.3}])
    with pytest.raises(ScenarioError, match=r"path.start: lies inside no-fly zone zones\[1\] \("):
        scenarios.load(inline)


def test_certify_names_the_files_zone_a_path_enters(tmp_path):
    # The refusal said "no-fly polygon 0 (4 vertices)", not the zone's name in the file.
    from uavjax.certify import certify

    ring = [[-84.31, 36.525], [-84.29, 36.525], [-84.29, 36.545], [-84.31, 36.545], [-84.31, 36.525]]
    sc = scenarios.load(mission(tmp_path, polygon_fc(ring, name="R-4009 quarry")))
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), 12)
    path[1:-1, 2] = 2.5  # high above the ground: only the zone can fail it
    reasons = certify(path, sc).reasons()
    assert any(r.startswith("no-fly polygon 0 ('R-4009 quarry') (") and "enters it" in r
               for r in reasons), reasons
