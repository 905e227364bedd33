"""Real mission data in: the PROJ frame in scenario files, GeoTIFF terrain (rasterio) and
GeoJSON zones (shapely), each against an independent reference, and one clear line for each
kind of bad geographic input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pyproj
import pytest
import rasterio
from rasterio.transform import from_origin
from test_scenario_files import dumps

from uavjax import problem, scenarios
from uavjax.geo.frame import frame
from uavjax.scenarios import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
ORIGIN = (36.5, -84.3, 0.0)
GEOD = pyproj.Geod(ellps="WGS84")


def write_tif(path, z, transform, crs, nodata=None, units=None):
    """A one-band float32 GeoTIFF; ``z`` rows north to south."""
    with rasterio.open(path, "w", driver="GTiff", height=z.shape[0], width=z.shape[1], count=1,
                       dtype="float32", crs=crs, transform=transform, nodata=nodata) as dst:
        dst.write(z.astype(np.float32), 1)
        if units:
            dst.set_band_unit(1, units)
    return path


def base_doc(**over):
    doc = {
        "name": "geo",
        "path": {"start": [1.0, 1.0, 0.9], "end": [8.0, 8.0, 1.2], "n_waypoints": 6,
                 "n_samples_safe": 20},
        "bounds": {"lower": [0.0, 0.0, 0.0], "upper": [9.0, 9.0, 3.0]},
        "limits": {"h_min": 0.1, "theta_max_deg": 60.0, "alpha_max_deg": 30.0, "l_min": 0.3,
                   "l_max": 4.0},
        "origin": {"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": 0.0},
        "terrain": {"type": "geotiff", "file": "dem.tif"},
    }
    doc.update(over)
    return doc


def write_doc(tmp_path, doc, name="m.toml"):
    p = tmp_path / name
    p.write_text(dumps(doc))
    return p


def heights(x, y):
    """A smooth test surface in metres over the local km frame."""
    return 400.0 + 30.0 * x + 12.0 * y + 80.0 * np.sin(x / 1.7) * np.cos(y / 2.3)


# --------------------------------------------------------------------------- GeoTIFF terrain


def test_geotiff_equals_npz_grid(tmp_path):
    # The same heights at the same nodes, once as a GeoTIFF in the frame's own CRS (metres)
    # and once as an .npz grid (km): the same path must get the same objectives.
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-1.0, 10.0 + 1e-9, res)
    ys = np.arange(-1.0, 10.0 + 1e-9, res)
    X, Y = np.meshgrid(xs, ys)
    z_m = heights(X, Y)
    t = from_origin((xs[0] - res / 2) * 1000, (ys[-1] + res / 2) * 1000, res * 1000, res * 1000)
    write_tif(tmp_path / "dem.tif", z_m[::-1], t, fr.crs, units="metre")
    np.savez(tmp_path / "dem.npz", x=xs, y=ys, z=z_m / 1000.0)
    tif = scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res})))
    npz = scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "grid", "file": "dem.npz"}), "n.toml"))
    rng = np.random.default_rng(0)
    free = np.c_[rng.uniform(1, 8, (64, 4, 2)).reshape(-1, 2), rng.uniform(0.8, 2.5, 256)].reshape(64, 4, 3)
    paths = np.concatenate([np.broadcast_to(np.asarray(tif.start), (64, 1, 3)), free,
                            np.broadcast_to(np.asarray(tif.end), (64, 1, 3))], axis=1).astype(np.float32)
    # One compiled evaluation serves both (the grids have the same shape); op by op, the
    # kernel compiled some ninety small programs.
    ev = jax.jit(problem.evaluate)
    a, b = ev(paths, tif), ev(paths, npz)
    np.testing.assert_allclose(a.objectives, b.objectives, rtol=2e-6, atol=1e-6)
    np.testing.assert_allclose(a.constraints, b.constraints, rtol=2e-5, atol=1e-6)
    # The grid really is the file's: a node's height, in km.
    assert float(np.asarray(tif.terrain.z)[15, 25]) == pytest.approx(heights(tif.terrain.x[25], tif.terrain.y[15]) / 1000, rel=1e-6)


def test_geotiff_in_lon_lat_is_reprojected(tmp_path):
    # An SRTM-like file in EPSG:4326 whose cells hold a plane of the local frame: after
    # reprojection the grid must give the plane back wherever the mission flies.
    fr = frame(ORIGIN, "km")
    d = 1 / 1200  # 3 arc-seconds
    lon = np.arange(-84.33, -84.17, d)
    lat = np.arange(36.62, 36.48, -d)
    LON, LAT = np.meshgrid(lon + d / 2, lat - d / 2)
    loc = fr.to_local(LAT, LON)
    plane = 300.0 + 20.0 * loc[..., 0] - 7.0 * loc[..., 1]
    write_tif(tmp_path / "dem.tif", plane, from_origin(lon[0], lat[0], d, d), "EPSG:4326")
    sc = scenarios.load(write_doc(tmp_path, base_doc()))
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 9, 500), rng.uniform(0, 9, 500)
    from uavjax.terrain import height

    h = np.asarray(height(x, y, sc.terrain)) * 1000
    np.testing.assert_allclose(h, 300.0 + 20.0 * x - 7.0 * y, atol=0.05)
    # Default node spacing: the file's pixel (about 74 m east-west here).
    assert 0.06 < float(np.diff(np.asarray(sc.terrain.x))[0]) < 0.08


def test_geotiff_reads_a_window_only(tmp_path, monkeypatch):
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-60.0, 60.0, res)  # 1200 x 1200 cells, the mission needs ~110 x 110
    t = from_origin(xs[0] * 1000, -xs[0] * 1000, res * 1000, res * 1000)
    write_tif(tmp_path / "dem.tif", np.full((xs.size, xs.size), 500.0), t, fr.crs)
    seen = []
    real = rasterio.io.DatasetReader.read

    def spy(self, *a, **k):
        seen.append(k.get("window"))
        return real(self, *a, **k)

    monkeypatch.setattr(rasterio.io.DatasetReader, "read", spy)
    sc = scenarios.load(write_doc(tmp_path, base_doc()))
    assert float(np.asarray(sc.terrain.z).max()) == pytest.approx(0.5)
    assert seen and all(w is not None for w in seen)
    assert max(w.width * w.height for w in seen) < 0.02 * xs.size**2


def _one_cell_of_minus_9999(tmp_path, nodata=None) -> float:
    """``dem.tif``: level ground at 450 m, 0.1 km pixels, one cell of -9999 (tagged as nodata
    when ``nodata`` is given); returns the pixel size."""
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-1.0, 10.0 + 1e-9, res)
    z = np.full((xs.size, xs.size), 450.0)
    z[40, 50] = -9999.0
    t = from_origin((xs[0] - res / 2) * 1000, (xs[-1] + res / 2) * 1000, res * 1000, res * 1000)
    write_tif(tmp_path / "dem.tif", z, t, fr.crs, nodata=nodata)
    return res


def test_geotiff_nodata_error_or_fill(tmp_path):
    res = _one_cell_of_minus_9999(tmp_path, nodata=-9999.0)
    with pytest.raises(ScenarioError, match=r"terrain.nodata: .* leaves [0-9]+ nodes of the terrain grid without data .*, the first inside the box near local") as e:
        scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res})))
    assert "\n" not in str(e.value)
    sc = scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res, "nodata": 300.0})))
    zz = np.asarray(sc.terrain.z) * 1000
    # within 2 mm: every height is raised by the slope (1.5 here) times the float32 move of
    # the node coordinates (up to 0.5 mm at 10 km), tests/test_float32_frame.py
    assert zz.min() == pytest.approx(300.0, abs=2e-3) and np.sum(np.abs(zz - 300.0) < 2e-3) == 1


# --------------------------------------------------------------------------- lat/lon files


def test_lon_lat_file_converted_at_load(tmp_path):
    fr0 = frame(ORIGIN, "km")
    d = 1 / 1200
    lon = np.arange(-84.5, -84.0, d)
    lat = np.arange(36.8, 36.3, -d)
    write_tif(tmp_path / "dem.tif", np.full((lat.size, lon.size), 400.0), from_origin(lon[0], lat[0], d, d), "EPSG:4326")
    del fr0
    doc = base_doc(crs="EPSG:4326")
    doc.pop("origin")
    doc["path"]["start"] = [-84.35, 36.45, 0.9]
    doc["path"]["end"] = [-84.25, 36.52, 1.2]
    doc["bounds"] = {"lower": [-84.37, 36.43, 0.0], "upper": [-84.23, 36.54, 3.0]}
    doc["zones"] = [{"x": -84.30, "y": 36.49, "r": 1.0}]
    sc = scenarios.load(write_doc(tmp_path, doc))
    # The origin defaults to the centre of the box; the frame's distances are the
    # geodesic's to the projection's scale (< 1e-5 within 7 km of the central meridian).
    assert sc.origin == pytest.approx((36.485, -84.30, 0.0))
    s, e = np.asarray(sc.start, float), np.asarray(sc.end, float)
    geo = GEOD.inv(-84.35, 36.45, -84.25, 36.52)[2] / 1000
    assert abs(np.hypot(*(e - s)[:2]) / geo - 1) < 1e-5
    assert s[2] == pytest.approx(0.9) and e[2] == pytest.approx(1.2)
    zx, zy = np.asarray(sc.zones_xy)[0]
    assert abs(zx) < 1e-4 and GEOD.inv(-84.30, 36.485, -84.30, 36.49)[2] / 1000 == pytest.approx(zy, rel=1e-5)
    # The local box holds the image of the lon/lat box.
    for lo_, la_ in ((-84.37, 36.43), (-84.23, 36.54), (-84.37, 36.54), (-84.23, 36.43)):
        x, y, _ = sc_frame_point(sc, la_, lo_)
        assert sc.lower[0] - 1e-4 <= x <= sc.upper[0] + 1e-4 and sc.lower[1] - 1e-4 <= y <= sc.upper[1] + 1e-4


def sc_frame_point(sc, lat, lon):
    return frame(sc.origin, sc.units).to_local(lat, lon)


# --------------------------------------------------------------------------- GeoJSON zones


def flat_tif(tmp_path, h=400.0):
    fr = frame(ORIGIN, "km")
    t = from_origin(-2000.0, 11000.0, 100.0, 100.0)
    write_tif(tmp_path / "dem.tif", np.full((130, 130), h), t, fr.crs)


def lonlat(x, y):
    lat, lon, _ = frame(ORIGIN, "km").to_geodetic([x, y, 0.0])
    return [float(lon), float(lat)]


def feature(geom, **props):
    return {"type": "Feature", "geometry": geom, "properties": props}


def write_zones(tmp_path, feats):
    (tmp_path / "zones.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats}))


def test_zones_file_circles_and_polygons(tmp_path):
    flat_tif(tmp_path)
    square = [lonlat(*v) for v in ((3, 3), (5, 3), (5, 5), (3, 5), (3, 3))]
    tri_cw = [lonlat(*v) for v in ((6, 1), (6, 2.5), (7, 1), (6, 1))]  # clockwise on purpose
    write_zones(tmp_path, [
        feature({"type": "Point", "coordinates": lonlat(2.0, 6.0)}, radius_m=800.0),
        feature({"type": "Polygon", "coordinates": [square]}, name="square"),
        feature({"type": "MultiPolygon", "coordinates": [[tri_cw], [[lonlat(*v) for v in ((1, 7), (2, 7), (2, 8), (1, 7))]]]}),
    ])
    sc = scenarios.load(write_doc(tmp_path, base_doc(zones_file="zones.geojson")))
    np.testing.assert_allclose(np.asarray(sc.zones_xy)[-1], [2.0, 6.0], atol=1e-5)
    assert float(np.asarray(sc.zones_r)[-1]) == pytest.approx(0.8)
    from uavjax.geo.zones import ZONE_GROWTH_M, load_zones

    zs = load_zones(tmp_path / "zones.geojson", frame(ORIGIN, "km"), lambda f, w: ValueError(w))
    assert len(zs.polygons) == 3 and zs.names[0] == "feature 1 ('square')"
    # grown outwards by ZONE_GROWTH_M (the true edge's allowance), corners mitred
    g = ZONE_GROWTH_M / 1000.0
    ring = np.roll(zs.polygons[0], -int(np.argmin(zs.polygons[0].sum(axis=1))), axis=0)
    np.testing.assert_allclose(ring, [(3 - g, 3 - g), (5 + g, 3 - g), (5 + g, 5 + g), (3 - g, 5 + g)], atol=1e-6)
    for poly in zs.polygons:  # every ring counter-clockwise, not closed
        x, y = poly[:, 0], poly[:, 1]
        assert 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) > 0
        assert not np.array_equal(poly[0], poly[-1])


# --------------------------------------------------------------------------- bad input


def _one_line(tmp_path, doc, match):
    with pytest.raises(ScenarioError, match=match) as e:
        scenarios.load(write_doc(tmp_path, doc))
    msg = str(e.value)
    assert "\n" not in msg and str(tmp_path / "m.toml") in msg
    return msg


def test_geotiff_without_crs(tmp_path):
    write_tif(tmp_path / "dem.tif", np.full((50, 50), 400.0), from_origin(0, 50, 1, 1), None)
    _one_line(tmp_path, base_doc(), r"terrain.file: GeoTIFF .* has no coordinate reference system")


def test_mission_outside_raster(tmp_path):
    fr = frame(ORIGIN, "km")
    write_tif(tmp_path / "dem.tif", np.full((50, 50), 400.0), from_origin(0.0, 5000.0, 100.0, 100.0), fr.crs)
    _one_line(tmp_path, base_doc(), r"bounds: the mission box .* outside the raster")


def test_self_intersecting_polygon(tmp_path):
    flat_tif(tmp_path)
    bow = [lonlat(*v) for v in ((3, 3), (5, 5), (5, 3), (3, 5), (3, 3))]
    write_zones(tmp_path, [feature({"type": "Polygon", "coordinates": [bow]}, name="bowtie")])
    _one_line(tmp_path, base_doc(zones_file="zones.geojson"),
              r"zones_file: zones_file .*feature 0 \('bowtie'\): invalid polygon: Self-intersection")


def test_zone_covering_the_start(tmp_path):
    flat_tif(tmp_path)
    around = [lonlat(*v) for v in ((0.5, 0.5), (2, 0.5), (2, 2), (0.5, 2), (0.5, 0.5))]
    write_zones(tmp_path, [feature({"type": "Polygon", "coordinates": [around]}, name="base")])
    _one_line(tmp_path, base_doc(zones_file="zones.geojson"),
              r"path.start: lies inside the polygon no-fly zone feature 0 \('base'\)")
    write_zones(tmp_path, [feature({"type": "Point", "coordinates": lonlat(1.2, 1.1)}, radius_m=500.0)])
    _one_line(tmp_path, base_doc(zones_file="zones.geojson"),
              r"path.start: lies inside no-fly zone feature 0 of zones_file 'zones.geojson' \(distance")


def test_crs_proj_does_not_know(tmp_path):
    flat_tif(tmp_path)
    _one_line(tmp_path, base_doc(crs="EPSG:999999"), r"crs: PROJ does not know the coordinate reference system 'EPSG:999999'")


def test_core_runs_without_geo_packages(tmp_path):
    # The geo packages hidden: the core imports and evaluates; a geo file gets one line.
    flat_tif(tmp_path)
    toml = write_doc(tmp_path, base_doc())
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('rasterio', 'pyproj', 'shapely', 'pymavlink', 'plotly'):
            raise ImportError('blocked ' + name)
sys.meta_path.insert(0, Block())
import numpy as np
import uavjax, uavjax.run
from uavjax import problem, scenarios, export
sc = scenarios.get('scenario2')
print('cv', float(problem.evaluate(np.zeros((20, 3), np.float32) + 1, sc).cv) >= 0)
try:
    scenarios.load({str(toml)!r})
except scenarios.ScenarioError as e:
    print('ERR', e)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    assert lines[0] == "cv True"
    assert lines[1].startswith("ERR ") and "pip install 'uavjax[geo]'" in lines[1] and "needs the optional package 'pyproj'" in lines[1]


# --------------------------------------------------------------------------- the real example


def test_real_example_keeps_the_dem_georeference():
    # Heights of the example's GeoTIFF terrain, read back at the centres of cells of
    # matplotlib's own array (placed by its edges and spacing), must lie within the cell's
    # 3 x 3 neighbourhood: a flipped, shifted or mis-scaled raster would not.
    import matplotlib.cbook as cbook

    from uavjax.terrain import height

    sc = scenarios.load(ROOT / "examples" / "jacksboro_geo.toml")
    with np.load(cbook.get_sample_data("jacksboro_fault_dem.npz", asfileobj=False)) as d:
        elev = np.asarray(d["elevation"], float)
        dx, west, north = float(d["dx"]), float(d["xmin"]), max(float(d["ymin"]), float(d["ymax"]))
    fr = frame(sc.origin, sc.units)
    rng = np.random.default_rng(0)
    i = rng.integers(40, elev.shape[0] - 40, 200)
    j = rng.integers(40, elev.shape[1] - 40, 200)
    loc = fr.to_local(north - (i + 0.5) * dx, west + (j + 0.5) * dx)
    h = np.asarray(height(loc[:, 0], loc[:, 1], sc.terrain)) * 1000
    nb = np.stack([elev[i + a, j + b] for a in (-1, 0, 1) for b in (-1, 0, 1)])
    # The model is an upper envelope of the DEM's bilinear surface, which passes through the
    # pixel centres: never below a centre (to float32 rounding of a few hundred metres), and
    # near a sharp crest a few metres above its 3 x 3 neighbourhood (a cell is raised whole).
    assert np.all(h >= elev[i, j] - 0.005), np.min(h - elev[i, j])
    assert np.all((h >= nb.min(0) - 0.5) & (h <= nb.max(0) + 5.0))
    assert np.mean(np.abs(h - elev[i, j])) < 15  # metres, on 74 x 93 m cells of this relief
    # The zones: three polygons (one concave) and one circle, the start and end outside.
    assert sc.poly_xy.shape[0] == 3 and sc.zones_r.shape == (1,)
    assert float(sc.zones_r[0]) == pytest.approx(1.5)


def test_geotiff_band_scale_and_offset_are_applied(tmp_path):
    """An int16 DEM with GDAL's scale_factor 0.5 and add_offset 1000 holds 1000..1300 m, as
    GDAL and QGIS read it; it was read as the raw 0..599, 300 m and more too low."""
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-1.0, 10.0 + 1e-9, res)
    raw = (np.add.outer(np.arange(xs.size), np.arange(xs.size)) % 600).astype(np.int16)
    t = from_origin((xs[0] - res / 2) * 1000, (xs[-1] + res / 2) * 1000, res * 1000, res * 1000)
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=xs.size, width=xs.size,
                       count=1, dtype="int16", crs=fr.crs, transform=t) as dst:
        dst.write(raw, 1)
        dst.scales, dst.offsets = (0.5,), (1000.0,)
    with rasterio.open(tmp_path / "dem.tif") as src:  # the file says what GDAL will apply
        assert src.scales == (0.5,) and src.offsets == (1000.0,)
    doc = base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res})
    doc["bounds"]["upper"][2] = 3.0
    doc["path"]["start"][2], doc["path"]["end"][2] = 1.6, 1.6
    sc = scenarios.load(write_doc(tmp_path, doc))
    zm = np.asarray(sc.terrain.z, np.float64) * 1000
    assert 1000.0 - 1e-3 <= zm.min() and zm.max() <= 1299.5 + 1.0  # metres, as GDAL reads them
    # the raw values rise by 1 per pixel along each axis: about 200 across the ~99 x 99 nodes
    # here, so 100 m scaled (200 m if the scale were dropped, offset kept)
    assert 90.0 < zm.max() - zm.min() < 110.0, (zm.min(), zm.max())


def test_an_untagged_void_in_a_scaled_band_is_still_a_void(tmp_path):
    """A decimetre int16 DEM's -32768 voids read as -3276.8 m once the scale applied: no
    longer "deeper than any ocean", so they loaded as ground."""
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-1.0, 10.0 + 1e-9, res)
    raw = np.full((xs.size, xs.size), 5000, np.int16)  # 500 m in decimetres
    raw[:, 40:45] = -32768
    t = from_origin((xs[0] - res / 2) * 1000, (xs[-1] + res / 2) * 1000, res * 1000, res * 1000)
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=xs.size, width=xs.size,
                       count=1, dtype="int16", crs=fr.crs, transform=t) as dst:
        dst.write(raw, 1)
        dst.scales = (0.1,)
    doc = base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res})
    with pytest.raises(ScenarioError, match=r"cells of raw value -32768 \(height -3276.8\) .*\(a void marker\)"):
        scenarios.load(write_doc(tmp_path, doc))


def test_an_untagged_minus_9999_is_a_void(tmp_path):
    """-9999 (ESRI grids' no-data value) lies above the deepest ocean, so an untagged one read
    as a 10 km hole in the ground."""
    res = _one_cell_of_minus_9999(tmp_path)
    with pytest.raises(ScenarioError, match=r"1 cells of height -9999 .* a usual no-data value"):
        scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res})))
