"""Waypoint export: the PROJ conversion against pyproj's geodesic and a published geodesic
value, and the three file formats read back (``json``, pymavlink's ``mavwp``, shapely)."""

from __future__ import annotations

import json
import math
import os
import re
from pathlib import Path

import jsonschema
import numpy as np
import pyproj
import pytest
from helpers import clear_altitudes
from pymavlink import mavwp
from shapely.geometry import LineString, Point, shape

from uavjax import export as E
from uavjax import problem, scenarios

ORIGIN = (47.3977419, 8.545594, 488.0)


def route_path(sc, corners, extra=0.7):
    """A path through ``corners`` (x, y), waypoints evenly spaced along it, each ``extra``
    above the highest ground of its two segments (the first waypoint 1.5 higher still, so
    the launch leg clears ``h_min`` at the paper model's samples)."""
    corners = np.asarray(corners, float)
    cum = np.r_[0, np.cumsum(np.hypot(*np.diff(corners, axis=0).T))]
    n = sc.n_waypoints
    s = np.linspace(0, cum[-1], n)
    xy = np.c_[np.interp(s, cum, corners[:, 0]), np.interp(s, cum, corners[:, 1])]
    p = np.c_[xy, clear_altitudes(sc, xy, extra)]
    p[0], p[-1] = np.asarray(sc.start), np.asarray(sc.end)
    return p.astype(np.float32)


CORNERS3 = [(1, 1), (60, 15), (115, 60), (135, 120), (200, 140), (205, 200), (275, 205), (300, 300)]


@pytest.fixture(scope="module")
def sc3():
    return scenarios.get("scenario3").replace(origin=ORIGIN)


@pytest.fixture(scope="module")
def good(sc3):
    p = route_path(sc3, CORNERS3)
    assert bool(problem.certify(p, sc3).certified)
    return p


@pytest.fixture(scope="module")
def bad(sc3):
    """Straight diagonal: through the zones at (100, 100) and (170, 170)."""
    p = route_path(sc3, [(1, 1), (300, 300)])
    assert not bool(problem.certify(p, sc3).nofly_ok)
    return p


# ----------------------------------------------------------------------------- conversion
#
# References independent of the module: pyproj's geodesic (Karney's algorithm, not the
# projection the module uses), a published geodesic test value, and textbook properties of the
# transverse Mercator with unit scale on its central meridian.

GEOD = pyproj.Geod(ellps="WGS84")


def _dms(d, m, s):
    return d + m / 60 + s / 3600


def test_published_geodesic_reference():
    # Flinders Peak -> Buninyong (Vincenty 1975; Geoscience Australia's worked example):
    # 54 972.271 m, forward azimuth 306 deg 52' 05.37". The reference itself, then the module.
    lat1, lon1 = -_dms(37, 57, 3.72030), _dms(144, 25, 29.52440)
    lat2, lon2 = -_dms(37, 39, 10.15610), _dms(143, 55, 35.38390)
    az, _, s = GEOD.inv(lon1, lat1, lon2, lat2)
    assert abs(s - 54972.271) < 1e-3 and abs(az % 360 - _dms(306, 52, 5.37)) < 1e-5
    origin = (lat1, lon1, 0.0)
    p = E.geodetic_to_local(lat2, lon2, 0.0, origin, units="m")
    # 44 km west of the central meridian the scale is 1 + E^2 / 2R^2 at most (2.4e-5), so the
    # frame's straight distance lies within 1.4 m of the geodesic, and above it.
    d = math.hypot(p[0], p[1])
    assert 0.0 <= d - 54972.271 < 54972.271 * (p[0] ** 2 / (2 * 6.371e6**2)) + 1e-3
    # Bearing: grid azimuth = true azimuth - convergence (gamma ~ dlon sin lat, here ~0 at the
    # origin's meridian, growing westward); within 0.2 deg on this line.
    grid_az = math.degrees(math.atan2(p[0], p[1])) % 360
    assert abs(grid_az - az % 360) < 0.2
    lat, lon, _ = E.local_to_geodetic(p, origin, units="m")
    assert GEOD.inv(lon, lat, lon2, lat2)[2] < 1e-3  # back at Buninyong within 1 mm


@pytest.mark.parametrize("origin", [ORIGIN, (-33.9, 151.2, 0.0), (0.0, 179.95, 10.0), (70.0, -20.0, -5.0)])
def test_round_trip_below_a_millimetre_over_300_km(origin):
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-150, 150, (400, 2)), rng.uniform(-1, 5, 400)]
    pts = np.r_[pts, [[-150, -150, 0], [150, 150, 0], [-150, 150, 1], [150, -150, 2]]]
    lat, lon, alt = E.local_to_geodetic(pts, origin)
    assert np.all((lon >= -180) & (lon < 180))
    np.testing.assert_allclose(alt, origin[2] + 1000 * pts[:, 2], atol=1e-9)
    back = E.geodetic_to_local(lat, lon, alt, origin)
    assert np.max(np.abs(back - pts)) * 1000 < 1e-3  # metres
    # The other way, lat/lon -> local -> lat/lon, measured on the ellipsoid.
    loc = E.geodetic_to_local(lat, lon, alt, origin)
    lat2, lon2, _ = E.local_to_geodetic(loc, origin)
    assert np.max(GEOD.inv(lon, lat, lon2, lat2)[2]) < 1e-3
    lat0, lon0, alt0 = E.local_to_geodetic([0.0, 0.0, 0.0], origin)
    assert GEOD.inv(origin[1], origin[0], lon0, lat0)[2] < 1e-6 and abs(alt0 - origin[2]) < 1e-9


@pytest.mark.parametrize("lat0", [0.0, 45.0, 70.0])
def test_central_meridian_true_and_scale_off_it(lat0):
    origin = (lat0, 10.0, 0.0)
    # Along the central meridian the transverse Mercator keeps length exactly: (0, y) lies
    # y from the origin along the geodesic, due north.
    y = np.array([-150.0, -20.0, 1.0, 75.0, 150.0])
    lat, lon, _ = E.local_to_geodetic(np.c_[0 * y, y, 0 * y], origin)
    az, _, s = GEOD.inv(np.full(5, 10.0), np.full(5, lat0), lon, lat)
    np.testing.assert_allclose(s, 1000 * np.abs(y), atol=1e-3)
    np.testing.assert_allclose(np.abs(lon - 10.0), 0.0, atol=1e-9)
    # Off it, a short north-south step at easting E is longer in the frame by the scale
    # factor k = 1 + E^2 / 2R^2 (+ O(E^4)), R^2 = M N the Gaussian radius (textbook series).
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    sl2 = math.sin(math.radians(lat0)) ** 2
    r2 = a * a * (1 - e2) / (1 - e2 * sl2) ** 2
    for e_km in (30.0, 150.0, -150.0):
        pts = np.array([[e_km, -0.05, 0.0], [e_km, 0.05, 0.0]])
        la, lo, _ = E.local_to_geodetic(pts, origin)
        ground = GEOD.inv(lo[0], la[0], lo[1], la[1])[2]
        k = 100.0 / ground
        assert abs(k - (1 + (1000 * e_km) ** 2 / (2 * r2))) < 2e-6
    # The docs' figure: within 2.8e-4 over a map centred on the origin, 150 km each way.
    assert 1 + (150e3) ** 2 / (2 * r2) - 1 < 2.8e-4


def test_units_metres_and_km_agree():
    a = E.local_to_geodetic([[1234.0, -567.0, 89.0]], ORIGIN, units="m")
    b = E.local_to_geodetic([[1.234, -0.567, 0.089]], ORIGIN, units="km")
    np.testing.assert_allclose(np.r_[a], np.r_[b], atol=1e-10)
    # 1 km north of the origin is 1 km away on the geodesic, due north.
    lat, lon, _ = E.local_to_geodetic([0.0, 1.0, 0.0], ORIGIN)
    az, _, s = GEOD.inv(ORIGIN[1], ORIGIN[0], lon, lat)
    assert abs(s - 1000.0) < 1e-4 and abs(az) < 1e-7


# ----------------------------------------------------------------------------- formats


def test_geojson_read_back(tmp_path, sc3, good):
    fn = E.export_geojson(good, sc3, tmp_path / "p.geojson", properties={"f1": 1.05})
    doc = json.loads(open(fn).read())
    assert doc["type"] == "FeatureCollection"
    feats = doc["features"]
    Z = sc3.zones_r.shape[0]
    assert len(feats) == 1 + Z
    line = feats[0]
    assert line["geometry"]["type"] == "LineString" and line["properties"]["f1"] == 1.05
    assert "warning" not in line["properties"]
    c = np.asarray(line["geometry"]["coordinates"])  # [lon, lat, alt]
    assert c.shape == (sc3.n_waypoints, 3)
    back = E.geodetic_to_local(c[:, 1], c[:, 0], c[:, 2], ORIGIN)
    np.testing.assert_allclose(back, good, atol=1e-6)  # order kept, start first
    for f, (cx, cy), r in zip(feats[1:], np.asarray(sc3.zones_xy), np.asarray(sc3.zones_r), strict=True):
        assert f["geometry"]["type"] == "Polygon"
        ring = np.asarray(f["geometry"]["coordinates"][0])
        assert ring.shape == (65, 2) and np.array_equal(ring[0], ring[-1])
        # Counter-clockwise exterior ring (RFC 7946): positive shoelace area in lon/lat.
        area = 0.5 * np.sum(ring[:-1, 0] * ring[1:, 1] - ring[1:, 0] * ring[:-1, 1])
        assert area > 0
        loc = E.geodetic_to_local(ring[:, 1], ring[:, 0], np.zeros(len(ring)), ORIGIN)
        # The 64-gon circumscribes the circle: vertices at r / cos(pi / 64).
        np.testing.assert_allclose(np.hypot(loc[:, 0] - cx, loc[:, 1] - cy), r / np.cos(np.pi / 64), rtol=1e-6)
        assert f["properties"]["radius_m"] == pytest.approx(1000 * r)
    # Read back by shapely: the path crosses no zone, and the zones hold their circles.
    path = LineString(c[:, :2])
    for f, (cx, cy), r in zip(feats[1:], np.asarray(sc3.zones_xy), np.asarray(sc3.zones_r), strict=True):
        zone = shape(f["geometry"])
        assert zone.is_valid and not path.intersects(zone)
        lat, lon, _ = E.local_to_geodetic([[cx + r, cy, 0.0]], ORIGIN)
        assert zone.contains(Point(lon[0], lat[0])) or zone.exterior.distance(Point(lon[0], lat[0])) < 1e-9
    # The straight diagonal of the bad path does cross them: the check has teeth.
    bad = LineString([c[0, :2], c[-1, :2]])
    assert any(bad.intersects(shape(f["geometry"])) for f in feats[1:])


SCHEMA = json.loads((Path(__file__).parent / "data" / "qgc_plan.schema.json").read_text())


def test_plan_read_back(tmp_path, sc3, good):
    fn = E.export_plan(good, sc3, tmp_path / "p.plan", cruise_speed=22.0)
    doc = json.loads(open(fn).read())
    jsonschema.validate(doc, SCHEMA)  # QGroundControl's documented plan format
    broken = json.loads(json.dumps(doc))
    del broken["mission"]["plannedHomePosition"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(broken, SCHEMA)
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1, "QGroundControl")
    assert "uavjax_warning" not in doc
    m = doc["mission"]
    for key in ("version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                "plannedHomePosition", "items", "globalPlanAltitudeMode"):
        assert key in m, key
    assert m["version"] == 2 and m["cruiseSpeed"] == 22.0
    home = m["plannedHomePosition"]
    np.testing.assert_allclose(E.geodetic_to_local(*home, ORIGIN), good[0], atol=1e-6)
    items = m["items"]
    assert len(items) == sc3.n_waypoints - 1
    for j, it in enumerate(items, start=1):
        assert it["type"] == "SimpleItem" and it["command"] == 16 and it["frame"] == 0
        assert it["doJumpId"] == j and it["autoContinue"] is True
        assert it["AltitudeMode"] == 2 and it["AMSLAltAboveTerrain"] is None
        assert len(it["params"]) == 7
        lat, lon, alt = it["params"][4:]
        assert it["Altitude"] == alt
        np.testing.assert_allclose(E.geodetic_to_local(lat, lon, alt, ORIGIN), good[j], atol=1e-6)
    fence = doc["geoFence"]
    assert fence["version"] == 2 and fence["polygons"] == []
    circles = fence["circles"]
    assert len(circles) == sc3.zones_r.shape[0]
    for c, (cx, cy), r in zip(circles, np.asarray(sc3.zones_xy), np.asarray(sc3.zones_r), strict=True):
        assert c["inclusion"] is False and c["version"] == 1
        assert c["circle"]["radius"] == pytest.approx(1000 * r)
        lat, lon = c["circle"]["center"]
        np.testing.assert_allclose(E.geodetic_to_local(lat, lon, 0.0, ORIGIN)[:2], [cx, cy], atol=1e-6)
    assert doc["rallyPoints"] == {"version": 2, "points": []}


def _parse_wpl(fn):
    with open(fn, newline="") as fh:
        lines = fh.read().splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = []
    for line in lines[1:]:
        f = line.split("\t")
        assert len(f) == 12
        rows.append([int(f[0]), int(f[1]), int(f[2]), int(f[3]), *map(float, f[4:11]), int(f[11])])
    return rows


def test_waypoints_read_back(tmp_path, sc3, good):
    written = E.export_waypoints(good, sc3, tmp_path / "p.waypoints")
    assert written == [os.fspath(tmp_path / "p.waypoints")]
    # MAVLink's own loader (pymavlink's mavwp) reads every waypoint back.
    loader = mavwp.MAVWPLoader()
    assert loader.load(written[0]) == sc3.n_waypoints
    for j in range(sc3.n_waypoints):
        w = loader.wp(j)
        assert (w.seq, w.frame, w.command, w.current, w.autocontinue) == (j, 0, 16, int(j == 0), 1)
        np.testing.assert_allclose(E.geodetic_to_local(w.x, w.y, w.z, ORIGIN), good[j], atol=2e-5)
    rows = _parse_wpl(written[0])
    assert len(rows) == sc3.n_waypoints
    for j, r in enumerate(rows):
        assert r[0] == j and r[1] == (1 if j == 0 else 0) and r[2] == 0 and r[3] == 16 and r[11] == 1
        # 8 decimals of a degree ~ 1 mm; altitude to 1 mm.
        np.testing.assert_allclose(E.geodetic_to_local(r[8], r[9], r[10], ORIGIN), good[j], atol=2e-5)


# ----------------------------------------------------------------------------- front door


def test_export_certified_writes_all(tmp_path, sc3, good):
    files = E.export(good, sc3, tmp_path, stem="knee")
    assert sorted(os.path.basename(f) for f in files) == ["knee.geojson", "knee.plan", "knee.waypoints"]
    assert sorted(os.listdir(tmp_path)) == ["knee.geojson", "knee.plan", "knee.waypoints"]  # no temp files
    assert "uavjax_warning" not in json.loads(open(tmp_path / "knee.plan").read())


def test_export_refused_then_forced(tmp_path, sc3, bad):
    with pytest.raises(E.ExportRefused, match="nofly") as exc:
        E.export(bad, sc3, tmp_path / "out")
    assert "no-fly zone" in str(exc.value) and "force" in str(exc.value)
    assert not (tmp_path / "out").exists()  # nothing written before the refusal
    files = E.export(bad, sc3, tmp_path / "out", force=True)
    names = sorted(os.path.basename(f) for f in files)
    assert names == ["path.geojson", "path.plan", "path.waypoints", "path.waypoints.warning.txt"]
    gj = json.loads(open(tmp_path / "out" / "path.geojson").read())
    assert "not certified" in gj["features"][0]["properties"]["warning"]
    assert "not certified" in json.loads(open(tmp_path / "out" / "path.plan").read())["uavjax_warning"]
    assert "not certified" in open(tmp_path / "out" / "path.waypoints.warning.txt").read()
    assert len(_parse_wpl(tmp_path / "out" / "path.waypoints")) == sc3.n_waypoints


def test_export_without_origin_warns(tmp_path, good):
    sc = scenarios.get("scenario3")  # built-in: no geographic origin
    assert sc.origin is None
    files = E.export(good, sc, tmp_path, formats="geojson,plan".split(","))
    assert len(files) == 2
    gj = json.loads(open(tmp_path / "path.geojson").read())
    assert "no geographic origin" in gj["features"][0]["properties"]["warning"]
    # An explicit origin replaces the placeholder and the warning.
    E.export(good, sc, tmp_path / "o", formats=["plan"], origin=ORIGIN)
    assert "uavjax_warning" not in json.loads(open(tmp_path / "o" / "path.plan").read())
    with pytest.raises(ValueError, match="unknown export format"):
        E.export(good, sc, tmp_path, formats=["kml"])


# A scenario-3 member moved so that segment 15 passes 1.3 cm inside zone 2 (centre (225, 250),
# radius 45 km); its float32 rounding, 250 km from the origin, lies outside the zone.
_GRAZING = np.array([
    [1.0, 1.0, 0.5], [13.833579063415527, 20.86634063720703, 0.8320643305778503],
    [26.667158126831055, 40.73268127441406, 0.9177371263504028],
    [39.500736236572266, 60.599021911621094, 0.9852379560470581],
    [52.33431625366211, 80.46536254882812, 0.9852379560470581],
    [65.16789245605469, 100.33170318603516, 0.6934280395507812],
    [78.34832763671875, 119.94487762451172, 0.7022296190261841],
    [99.2986068725586, 129.66065979003906, 0.7080019116401672],
    [122.68951416015625, 133.15890502929688, 0.7080019116401672],
    [146.08042907714844, 136.65713500976562, 0.6904592514038086],
    [169.47132873535156, 140.15538024902344, 0.8335530757904053],
    [190.7899932861328, 149.1583709716797, 0.8335530757904053],
    [205.82102966308594, 167.4121551513672, 0.7767533659934998],
    [222.20130920410156, 184.38543701171875, 0.6325324177742004],
    [239.85191345214844, 200.1280059814453, 0.6000477075576782],
    [256.8103498771342, 216.32606688057822, 0.6000000238418579],
    [269.5584577872904, 236.02942076241416, 0.6000000238418579],
    [280.1557312011719, 257.0617370605469, 0.6000000238418579],
    [290.077880859375, 278.5308837890625, 0.6000000238418579], [300.0, 300.0, 1.0]])


def test_export_certifies_the_array_it_writes(tmp_path):
    # It certified a float32 copy and wrote the float64 path: this one was exported unforced.
    sc = scenarios.get("scenario3", "safe")
    assert not bool(problem.certify(_GRAZING, sc).certified)
    assert bool(problem.certify(_GRAZING.astype(np.float32), sc).certified)  # the case bites
    # the zone itself, by its own numbers: segment 15 passes inside the circle
    c, r = np.array([225.0, 250.0]), 45.0
    a, b = _GRAZING[15, :2], _GRAZING[16, :2]
    t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
    assert np.linalg.norm(a + t * (b - a) - c) < r
    with pytest.raises(E.ExportRefused, match="no-fly zone 2"):
        E.export(_GRAZING, sc, tmp_path / "out", origin=(33.2, -98.2, 300.0))
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kw, what", [
    (dict(formats=None), "formats: must be names from"), (dict(formats=[]), "formats: no export format given"),
    (dict(stem="../escape"), "stem: must be a plain file name"), (dict(stem=""), "stem: must be a plain file name"),
    (dict(cruise_speed=float("nan")), "cruise_speed: must be a finite speed > 0"),
    (dict(cruise_speed=-5), "cruise_speed: must be a finite speed > 0"),
    (dict(properties={"n_waypoints": 3}), "properties: ['n_waypoints'] are the exporter's own"),
])
def test_export_arguments_that_would_write_wrong_files_are_refused(tmp_path, kw, what):
    sc = scenarios.get("scenario1", "safe")
    path = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), sc.n_waypoints)
    with pytest.raises(ValueError, match=re.escape(what)):
        E.export(path, sc, tmp_path / "out", force=True, **kw)
    assert not (tmp_path / "out").exists() and os.listdir(tmp_path) == []
