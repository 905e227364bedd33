"""GeoTIFF terrain as the certified model sees it, against the raster itself: heights relative
to ``[origin] alt``, an upper envelope of the file's bilinear surface (north-up, rotated,
turned, south-up, coarse), and one clear line for rasters the loader cannot use.

The reference surface is computed here with numpy from the file's pixels and transform
(GDAL's convention: bilinear between pixel centres in the file's CRS), independently of
``uavjax.geo.raster``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pyproj
import pytest
import rasterio
from affine import Affine
from test_geo import ORIGIN, base_doc, write_doc, write_tif
from test_geo import _one_line as one_line

from uavjax import scenarios
from uavjax.export import local_to_geodetic
from uavjax.geo import raster
from uavjax.geo.frame import frame
from uavjax.geo.raster import MAX_GRID_NODES
from uavjax.terrain import height

ROOT = Path(__file__).resolve().parents[1]
D = 1 / 1200  # 3 arc-seconds
# float32 leaves the model's node positions and heights about 0.5 mm off (km units, 10 km
# box, 1 km heights); times slopes of up to ~3 on the rough rasters below, a few mm.
TOL_M = 0.005


def source_surface(tif: Path, fr, x, y) -> np.ndarray:
    """The file's own surface (metres) at local points ``(x, y)`` (km): bilinear between
    pixel centres, in its CRS."""
    with rasterio.open(tif) as src:
        z = src.read(1).astype(np.float64)
        t, crs = src.transform, src.crs
    tr = pyproj.Transformer.from_crs(fr.crs, pyproj.CRS.from_wkt(crs.to_wkt()), always_xy=True)
    sx, sy = tr.transform(np.asarray(x) * 1000.0, np.asarray(y) * 1000.0)
    inv = ~t
    u = inv.a * sx + inv.b * sy + inv.c - 0.5
    v = inv.d * sx + inv.e * sy + inv.f - 0.5
    i, j = np.floor(v).astype(int), np.floor(u).astype(int)
    assert i.min() >= 0 and j.min() >= 0 and i.max() < z.shape[0] - 1 and j.max() < z.shape[1] - 1
    a, b = u - j, v - i
    return ((z[i, j] * (1 - a) + z[i, j + 1] * a) * (1 - b)
            + (z[i + 1, j] * (1 - a) + z[i + 1, j + 1] * a) * b)


def model_m(sc, x, y) -> np.ndarray:
    """The model's ground as an altitude in metres (``origin.alt + z``, what is exported)."""
    return np.asarray(height(np.asarray(x, np.float32), np.asarray(y, np.float32), sc.terrain),
                      np.float64) * 1000.0 + sc.origin[2]


def rough(shape, seed=0):
    """Heights with relief at every scale down to one pixel: 300..900 m."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:shape[0], 0:shape[1]]
    return 600.0 + 150.0 * np.sin(c / 9.0) * np.cos(r / 7.0) + rng.uniform(-150.0, 150.0, shape)


def box_points(n=20000, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, 9.0, n), rng.uniform(0.0, 9.0, n)


def lonlat_tif(path, z=None, south_up=False):
    """A 3 arc-second EPSG:4326 raster over the test box (180 x 144 pixels)."""
    lon0, lat0 = -84.32, 36.6
    z = rough((144, 180)) if z is None else z
    if south_up:  # row 0 is the southern edge; e > 0
        t = Affine(D, 0.0, lon0, 0.0, D, lat0 - D * z.shape[0])
        return write_tif(path, z[::-1], t, "EPSG:4326")
    return write_tif(path, z, Affine(D, 0.0, lon0, 0.0, -D, lat0), "EPSG:4326")


def load(tmp_path, tif_name="dem.tif", toml="m.toml", **terrain):
    return scenarios.load(write_doc(tmp_path, base_doc(terrain={"type": "geotiff", "file": tif_name, **terrain}), toml))


# --------------------------------------------------------------------------- origin altitude


def test_ground_is_elevation_minus_origin_alt(tmp_path):
    # A raster aligned with the frame (so the model is the file's surface): with a non-zero
    # [origin] alt, origin.alt + z of the ground must give the DEM's elevation back, and so
    # must the exporters' altitude of a point on the ground.
    fr = frame(ORIGIN, "km")
    res = 0.1
    xs = np.arange(-1.0, 10.0 + 1e-9, res)
    z = rough((xs.size, xs.size), seed=3)
    t = Affine(res * 1000, 0.0, (xs[0] - res / 2) * 1000, 0.0, -res * 1000, (xs[-1] + res / 2) * 1000)
    tif = write_tif(tmp_path / "dem.tif", z, t, fr.crs)
    x, y = box_points(2000)
    ref = source_surface(tif, fr, x, y)
    ground = {}
    for alt in (0.0, 250.0, -40.0):
        doc = base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": res},
                       origin={"lat": ORIGIN[0], "lon": ORIGIN[1], "alt": alt})
        doc["path"]["start"][2], doc["path"]["end"][2] = 1.0, 1.0
        sc = scenarios.load(write_doc(tmp_path, doc))
        assert sc.origin[2] == alt
        np.testing.assert_allclose(model_m(sc, x, y), ref, atol=TOL_M)
        ground[alt] = np.asarray(sc.terrain.z, np.float64)
        zl = np.asarray(height(x, y, sc.terrain), np.float64)
        _, _, alt_out = local_to_geodetic(np.c_[x, y, zl], sc.origin, "km")
        np.testing.assert_allclose(alt_out, ref, atol=TOL_M)
    # The shift is the origin's altitude itself, in km, at every node.
    np.testing.assert_allclose(ground[250.0], ground[0.0] - 0.25, atol=1e-6)
    np.testing.assert_allclose(ground[-40.0], ground[0.0] + 0.04, atol=1e-6)


def test_matplotlib_dem_is_relative_to_origin_alt_xyz_is_local(tmp_path):
    # matplotlib's DEM holds elevations above sea level, so it moves with origin.alt like a
    # GeoTIFF; an "xyz" grid is in local coordinates already and stays put.
    text = (ROOT / "examples" / "jacksboro.toml").read_text()
    assert "alt = 0.0" in text and 'file = "jacksboro_dem.npz"' in text
    (tmp_path / "jacksboro_dem.npz").write_bytes((ROOT / "examples" / "jacksboro_dem.npz").read_bytes())
    mpl = text.replace('file = "jacksboro_dem.npz"', 'file = "matplotlib:jacksboro_fault_dem.npz"')
    mpl = mpl.replace('format = "xyz"', 'format = "matplotlib"')
    z = {}
    for name, body in (("xyz0", text), ("xyz1", text.replace("alt = 0.0", "alt = 100.0")),
                       ("mpl0", mpl), ("mpl1", mpl.replace("alt = 0.0", "alt = 100.0"))):
        (tmp_path / f"{name}.toml").write_text(body)
        z[name] = np.asarray(scenarios.load(tmp_path / f"{name}.toml").terrain.z, np.float64)
    np.testing.assert_array_equal(z["xyz1"], z["xyz0"])
    np.testing.assert_allclose(z["mpl1"], z["mpl0"] - 0.1, atol=1e-6)
    # matplotlib's nodes are computed in float64 and move when rounded to float32, so its
    # heights are raised by the slope times that move (2 mm here); the example's .npz holds
    # float32 nodes and is not raised (tests/test_float32_frame.py)
    lift = z["mpl0"] - z["xyz0"]
    assert lift.min() >= 0 and lift.max() < 3e-6, (lift.min(), lift.max())


# --------------------------------------------------------------------------- upper envelope


def _assert_envelope(sc, tif, fr):
    """The model never below the file's surface at 20000 random points of the box; and the
    points show that a plain bilinear resample would have been below it (the test bites)."""
    x, y = box_points()
    ref = source_surface(tif, fr, x, y)
    got = model_m(sc, x, y)
    assert np.min(got - ref) >= -TOL_M, f"model below the DEM by {-np.min(got - ref):.4f} m"
    # The plain resample: the file's surface sampled at the model's nodes, bilinear between.
    gx, gy = np.asarray(sc.terrain.x, np.float64), np.asarray(sc.terrain.y, np.float64)
    X, Y = np.meshgrid(gx, gy)
    nodes = source_surface(tif, fr, X.ravel(), Y.ravel()).reshape(X.shape)
    i = np.clip(np.searchsorted(gx, x) - 1, 0, gx.size - 2)
    j = np.clip(np.searchsorted(gy, y) - 1, 0, gy.size - 2)
    a, b = (x - gx[i]) / (gx[i + 1] - gx[i]), (y - gy[j]) / (gy[j + 1] - gy[j])
    plain = (nodes[j, i] * (1 - a) + nodes[j, i + 1] * a) * (1 - b) + (nodes[j + 1, i] * (1 - a) + nodes[j + 1, i + 1] * a) * b
    assert np.min(plain - ref) < -20.0


def test_envelope_lon_lat_raster(tmp_path):
    fr = frame(ORIGIN, "km")
    tif = lonlat_tif(tmp_path / "dem.tif")
    _assert_envelope(load(tmp_path), tif, fr)


def test_envelope_coarse_resolution(tmp_path):
    fr = frame(ORIGIN, "km")
    tif = lonlat_tif(tmp_path / "dem.tif")
    _assert_envelope(load(tmp_path, resolution=0.25), tif, fr)


def test_envelope_rotated_raster(tmp_path):
    # 90 m pixels turned by 20 degrees in the frame's own CRS, centred on the box.
    fr = frame(ORIGIN, "km")
    n, px = 200, 90.0
    rot = Affine.rotation(20.0) @ Affine.scale(px, -px)
    cx, cy = rot.a * n / 2 + rot.b * n / 2, rot.d * n / 2 + rot.e * n / 2
    t = Affine.translation(4500.0 - cx, 4500.0 - cy) @ rot
    tif = write_tif(tmp_path / "dem.tif", rough((n, n), seed=5), t, fr.crs)
    _assert_envelope(load(tmp_path), tif, fr)


def test_plane_is_kept_exactly(tmp_path):
    # The envelope adds nothing where the file is a plane of the local frame.
    fr = frame(ORIGIN, "km")
    lon = -84.32 + D * (np.arange(180) + 0.5)
    lat = 36.6 - D * (np.arange(144) + 0.5)
    LON, LAT = np.meshgrid(lon, lat)
    loc = fr.to_local(LAT, LON)
    tif = lonlat_tif(tmp_path / "dem.tif", z=300.0 + 20.0 * loc[..., 0] - 7.0 * loc[..., 1])
    sc = load(tmp_path)
    x, y = box_points(2000)
    np.testing.assert_allclose(model_m(sc, x, y), source_surface(tif, fr, x, y), atol=0.02)


def _cell_brute(data, P0, A, B, z, step=1 / 64):
    """The largest ``S - B0`` over the grid cell ``(u, v) = P0 + s A + t B`` (``s, t`` in
    [0, 1]; ``z`` its corners' heights), by plain numpy sampling: a lattice in pixel
    coordinates aligned to the pixel-centre lines (where ``S`` has its kinks), and the
    cell's edges with their exact crossings of those lines. Between samples ``S - B0`` is
    smooth, so the lattice misses a maximum only by curvature x step^2."""
    def s_at(u, v):
        j, i = np.floor(u).astype(int), np.floor(v).astype(int)
        a, b = u - j, v - i
        return ((data[i, j] * (1 - a) + data[i, j + 1] * a) * (1 - b)
                + (data[i + 1, j] * (1 - a) + data[i + 1, j + 1] * a) * b)

    corners = np.array([P0, P0 + A, P0 + B, P0 + A + B])
    lo, hi = np.floor(corners.min(0) / step) * step, corners.max(0)
    U, V = np.meshgrid(np.arange(lo[0], hi[0] + step, step), np.arange(lo[1], hi[1] + step, step))
    st = np.linalg.solve(np.c_[A, B], np.stack([U.ravel() - P0[0], V.ravel() - P0[1]]))
    keep = np.all((st >= 0) & (st <= 1), axis=0)
    s, t = st[0, keep], st[1, keep]
    for (sa, ta), (sb, tb) in (((0, 0), (1, 0)), ((1, 0), (1, 1)), ((0, 1), (1, 1)), ((0, 0), (0, 1))):
        pa, pb = P0 + sa * A + ta * B, P0 + sb * A + tb * B
        lam = [np.linspace(0, 1, 2001)]
        for q in (0, 1):
            if pb[q] != pa[q]:
                k = np.arange(np.ceil(min(pa[q], pb[q])), np.floor(max(pa[q], pb[q])) + 1)
                lam.append((k - pa[q]) / (pb[q] - pa[q]))
        lam = np.concatenate(lam)
        s, t = np.r_[s, sa + (sb - sa) * lam], np.r_[t, ta + (tb - ta) * lam]
    u, v = P0[0] + s * A[0] + t * B[0], P0[1] + s * A[1] + t * B[1]
    b0 = (z[0] * (1 - s) + z[1] * s) * (1 - t) + (z[2] * (1 - s) + z[3] * s) * t
    return float(np.max(s_at(u, v) - b0))


@pytest.mark.parametrize("scale, shear", [(0.7, 0.0), (2.3, 0.0), (1.0, 0.95)])
def test_cell_search_is_the_cells_true_maximum(scale, shear):
    # The per-cell search against dense sampling: never below it (the envelope's safety
    # rests on that), and above it by no more than the sampling can miss (the envelope is
    # tight: a bound such as "highest pixel minus lowest node" fails this by metres). Cells
    # smaller than a pixel (0.7) and spanning several (2.3), on a grid turned by 20 degrees;
    # and sheared (a GeoTIFF's transform may be), the one case where S - B0 can peak inside
    # a piece (its Hessian is otherwise trace-free, never negative definite).
    data = rough((40, 40), seed=11)
    th = np.deg2rad(20.0)
    A = scale * np.array([np.cos(th), np.sin(th)])
    B = scale * np.array([-np.sin(th) + shear, np.cos(th)])
    j, i = np.mgrid[0:7, 0:7].astype(np.float64)
    fc, fr = 8.3 + A[0] * i + B[0] * j, 5.6 + A[1] * i + B[1] * j
    b0 = raster._bilinear(data, fc, fr)
    got = raster._cell_excess(data, fc, fr, b0).reshape(6, 6)
    brute = np.array([[_cell_brute(data, np.array([fc[r, c], fr[r, c]]), A, B,
                                   (b0[r, c], b0[r, c + 1], b0[r + 1, c], b0[r + 1, c + 1]))
                       for c in range(6)] for r in range(6)])
    brute = np.maximum(brute, 0.0)
    assert np.max(brute) > 5.0  # the cells do need lifting: the test has teeth
    # Sampling misses at most |d2 S| step^2 / 8; neighbouring pixels differ by < 600 m.
    gap = 4 * 600.0 * (1 / 64) ** 2 / 8
    assert np.all(got >= brute - 1e-9)
    assert np.all(got <= brute + gap), np.max(got - brute)


def test_cell_search_keeps_nodata():
    # A pixel without data (NaN) inside a cell makes that cell's excess NaN (so the loader
    # names it), and leaves the other cells alone.
    data = rough((20, 20), seed=3)
    data[9, 9] = np.nan
    j, i = np.mgrid[0:7, 0:7].astype(np.float64)
    fc, fr = 2.2 + 2.5 * i, 2.1 + 2.5 * j
    b0 = raster._bilinear(data, fc, fr)
    got = raster._cell_excess(data, fc, fr, b0).reshape(6, 6)
    # Centre (9, 9) sits at u = v = 9: in cell (2, 2) (2.2 + 2.5 * 2 = 7.2 .. 9.7).
    assert np.isnan(got[2, 2]) and np.isfinite(got).sum() >= 30


# --------------------------------------------------------------------------- orientations


def test_south_up_and_turned_rasters_equal_north_up(tmp_path):
    # The same heights stored south-up (e > 0) and turned by 90 degrees (a = e = 0, pixel
    # vectors swapped): the same terrain as the north-up file, node for node, at the same
    # default spacing (the file's pixel, ~74 m east-west here).
    z = rough((144, 180), seed=7)
    lonlat_tif(tmp_path / "north.tif", z)
    lonlat_tif(tmp_path / "south.tif", z, south_up=True)
    # Turned: row r of the new file is column r of the north-up one, x = lon0 + D row.
    write_tif(tmp_path / "turned.tif", np.ascontiguousarray(z.T), Affine(0.0, D, -84.32, -D, 0.0, 36.6), "EPSG:4326")
    north = load(tmp_path, "north.tif", "n.toml")
    dx = float(np.diff(np.asarray(north.terrain.x))[0])
    assert 0.070 < dx < 0.078
    for name in ("south.tif", "turned.tif"):
        other = load(tmp_path, name, "o.toml")
        assert np.asarray(other.terrain.z).shape == np.asarray(north.terrain.z).shape
        np.testing.assert_array_equal(np.asarray(other.terrain.x), np.asarray(north.terrain.x))
        np.testing.assert_allclose(np.asarray(other.terrain.z), np.asarray(north.terrain.z), atol=1e-6)


# --------------------------------------------------------------------------- refusals


def test_tiny_resolution_refused_with_grid_size(tmp_path):
    lonlat_tif(tmp_path / "dem.tif")
    msg = one_line(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "resolution": 1e-5}),
                   r"terrain.resolution: a spacing of 1e-05 km would make a grid of .* nodes")
    assert f"above the limit of {MAX_GRID_NODES:,}" in msg
    # 9.4 km (box and margin) / 1e-5 km per axis: some 8.8e11 nodes, named in the message.
    size = float(msg.split(" = ")[1].split(" nodes")[0])
    assert 5e11 < size < 2e12


def test_untagged_void_refused(tmp_path):
    z = rough((144, 180))
    z[60:64, 80:90] = -32768.0
    lonlat_tif(tmp_path / "dem.tif", z)
    one_line(tmp_path, base_doc(), r"terrain.file: GeoTIFF .*dem.tif' has 40 cells of height -32768 .* no nodata tag")
    # Tagged, the same cells are nodata: an error naming terrain.nodata, or filled.
    write_tif(tmp_path / "dem.tif", z, Affine(D, 0.0, -84.32, 0.0, -D, 36.6), "EPSG:4326", nodata=-32768.0)
    one_line(tmp_path, base_doc(), r"terrain.nodata: GeoTIFF .* leaves [0-9]+ nodes of the terrain grid "
             r"without data .*, the first inside the box near local")
    sc = load(tmp_path, nodata=500.0)
    assert float(np.asarray(sc.terrain.z).min()) > 0.2


def test_raster_not_covering_the_box_refused(tmp_path):
    # A turned raster whose footprint misses the eastern part of the box: refused by the box
    # check (in pixel coordinates), not left to nodata or a crash.
    z = rough((144, 100))
    write_tif(tmp_path / "dem.tif", np.ascontiguousarray(z.T), Affine(0.0, D, -84.32, -D, 0.0, 36.55), "EPSG:4326")
    one_line(tmp_path, base_doc(), r"bounds: the mission box \(with its margin: 2 % of the box and two cells of "
             r"[0-9.]+ km, the grid spacing, terrain.resolution\) covers x -84.3.* outside the raster")


def test_damaged_or_foreign_rasters_are_one_line_naming_the_file(tmp_path, recwarn):
    # A TIFF written without a georeference has none; a GeoTIFF cut after its header reads
    # its georeference but not its pixels; a PNG under a .tif name opens through another GDAL
    # driver; a stub cut inside its header does not open. Each is one line naming
    # terrain.file and the file, with no rasterio warning beside it.
    write_tif(tmp_path / "dem.tif", rough((20, 30)), Affine.identity(), None)
    recwarn.clear()  # rasterio warns when writing it; reading it must not
    one_line(tmp_path, base_doc(), r"terrain.file: GeoTIFF '.*dem.tif' has neither a coordinate "
             r"reference system \(CRS\) nor a geotransform")
    lonlat_tif(tmp_path / "good.tif")
    data = (tmp_path / "good.tif").read_bytes()
    (tmp_path / "dem.tif").write_bytes(data[: len(data) // 3])
    one_line(tmp_path, base_doc(), r"terrain.file: cannot read the pixels of '.*dem.tif': the file "
             r"is damaged or cut short \(.*\)")
    import matplotlib.pyplot as plt

    plt.imsave(tmp_path / "dem.tif", rough((20, 30)), format="png")
    one_line(tmp_path, base_doc(), r"terrain.file: '.*dem.tif' is a PNG raster, not a GeoTIFF")
    (tmp_path / "dem.tif").write_bytes(data[:200])
    one_line(tmp_path, base_doc(), r"terrain.file: cannot read '.*dem.tif' as a GeoTIFF \(")
    assert not [w for w in recwarn if "Georeferenced" in type(w.message).__name__]


def _unwrapped_surface(tif: Path, fr, x, y, centre_lon: float) -> np.ndarray:
    """:func:`source_surface` for a geographic raster whose longitudes leave -180..180: PROJ's
    longitudes are put within half a turn of ``centre_lon`` here, by the test's own modulo."""
    with rasterio.open(tif) as src:
        z = src.read(1).astype(np.float64)
        t, crs = src.transform, src.crs
    tr = pyproj.Transformer.from_crs(fr.crs, pyproj.CRS.from_wkt(crs.to_wkt()), always_xy=True)
    sx, sy = tr.transform(np.asarray(x) * 1000.0, np.asarray(y) * 1000.0)
    sx = (np.asarray(sx) - centre_lon + 180.0) % 360.0 + centre_lon - 180.0
    inv = ~t
    u, v = inv.a * sx + inv.b * sy + inv.c - 0.5, inv.d * sx + inv.e * sy + inv.f - 0.5
    i, j = np.floor(v).astype(int), np.floor(u).astype(int)
    assert i.min() >= 0 and j.min() >= 0 and i.max() < z.shape[0] - 1 and j.max() < z.shape[1] - 1
    a, b = u - j, v - i
    return ((z[i, j] * (1 - a) + z[i, j + 1] * a) * (1 - b)
            + (z[i + 1, j] * (1 - a) + z[i + 1, j + 1] * a) * b)


@pytest.mark.parametrize("lon0", [179.8, -180.2], ids=["east-of-180", "west-of-minus-180"])
def test_geographic_raster_across_the_antimeridian(tmp_path, lon0):
    # GDAL writes a raster across 180 in continuous longitudes (179.8..180.2, or
    # -180.2..-179.8); PROJ gives the box's in -180..180, so the box seemed to span the globe
    # and was refused. Read where it is, the model is an envelope of the file there.
    origin = (51.95, 180.0 if lon0 > 0 else -180.0, 0.0)
    r, c = np.mgrid[0:144, 0:480]
    z = 600.0 + 150.0 * np.sin(c / 9.0) * np.cos(r / 7.0)  # smooth: the envelope hugs it
    tif = write_tif(tmp_path / "dem.tif", z, Affine(D, 0.0, lon0, 0.0, -D, 52.05), "EPSG:4326")
    doc = base_doc(origin={"lat": origin[0], "lon": origin[1], "alt": 0.0},
                   path={"start": [-4.0, 1.0, 0.9], "end": [4.0, 2.0, 1.2], "n_waypoints": 8,
                         "n_samples_safe": 20},
                   bounds={"lower": [-5.0, 0.0, 0.0], "upper": [5.0, 4.0, 3.0]})
    sc = scenarios.load(write_doc(tmp_path, doc))
    fr = frame(origin, "km")
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-5.0, 5.0, 20000), rng.uniform(0.0, 4.0, 20000)
    ref = _unwrapped_surface(tif, fr, x, y, lon0 + 0.2)
    assert np.min(model_m(sc, x, y) - ref) >= -TOL_M
    assert np.max(model_m(sc, x, y) - ref) < 5.0  # this file's surface, not another place's


def test_raster_in_0_to_360_longitudes_equals_the_same_in_minus_180_to_180(tmp_path):
    z = rough((144, 180))
    lonlat_tif(tmp_path / "dem.tif", z)
    west = load(tmp_path)
    write_tif(tmp_path / "east.tif", z, Affine(D, 0.0, -84.32 + 360.0, 0.0, -D, 36.6), "EPSG:4326")
    east = load(tmp_path, tif_name="east.tif", toml="east.toml")
    np.testing.assert_allclose(np.asarray(east.terrain.z), np.asarray(west.terrain.z), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(east.terrain.x), np.asarray(west.terrain.x))


def test_nodata_only_in_the_margin_says_so(tmp_path):
    # One tagged nodata pixel west of the box, under the grid's margin only: the error said
    # "under the mission box"; it now says where the node lies.
    z = rough((144, 180))
    z[70, 21] = -9999.0  # about 0.2-0.4 km west of the box's west edge, within the grid's margin
    write_tif(tmp_path / "dem.tif", z, Affine(D, 0.0, -84.32, 0.0, -D, 36.6), "EPSG:4326", nodata=-9999.0)
    msg = one_line(tmp_path, base_doc(), r"terrain.nodata: .* the first outside the box, in the margin near local \(-")
    x = float(msg.split("near local (")[1].split(",")[0])
    assert -1.0 < x < 0.0  # west of the box (x >= 0), within its margin


@pytest.mark.parametrize("fill, what", [(-9999.0, "-9999 is a no-data marker (the file tags its voids so)"),
                                        (-32768.0, "-32768 is a no-data marker, deeper than any ground"),
                                        (-20000.0, "-20000 is a no-data marker, deeper than any ground")])
def test_a_no_data_marker_is_refused_as_the_fill_height(tmp_path, fill, what):
    # The loader's own advice ("tag it ... and give terrain.nodata") invited nodata = -9999:
    # the voids became pits, and the envelope beside them towers.
    z = rough((144, 180))
    z[60:64, 80:90] = -9999.0
    write_tif(tmp_path / "dem.tif", z, Affine(D, 0.0, -84.32, 0.0, -D, 36.6), "EPSG:4326", nodata=-9999.0)
    one_line(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", "nodata": fill}),
             "terrain.nodata: " + re.escape(what) + ", not a height")
    sc = load(tmp_path, nodata=900.0)  # a height: the voids filled as high ground
    assert 0.2 < float(np.asarray(sc.terrain.z).min()) and float(np.asarray(sc.terrain.z).max()) < 1.2


def test_complex_gcp_only_and_too_fine_rasters_are_one_line(tmp_path):
    lon0, lat0 = -84.32, 36.6
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=144, width=180, count=1,
                       dtype="complex64", crs="EPSG:4326", transform=Affine(D, 0.0, lon0, 0.0, -D, lat0)) as dst:
        dst.write((rough((144, 180)) + 5000j).astype(np.complex64), 1)
    one_line(tmp_path, base_doc(), r"terrain.file: GeoTIFF '.*dem.tif' band 1 is complex64; an elevation band must be real")
    (tmp_path / "dem.tif").unlink()
    from rasterio.control import GroundControlPoint as GCP

    gcps = [GCP(0, 0, lon0, lat0), GCP(0, 180, lon0 + 180 * D, lat0), GCP(144, 0, lon0, lat0 - 144 * D)]
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=144, width=180, count=1,
                       dtype="float32", gcps=gcps, crs="EPSG:4326") as dst:
        dst.write(rough((144, 180)).astype(np.float32), 1)
    one_line(tmp_path, base_doc(), r"terrain.file: GeoTIFF '.*dem.tif' is georeferenced by ground control points only")
    (tmp_path / "dem.tif").unlink()
    # 0.3 m pixels under the 9 km box: about 9e8 pixels, which no terrain.resolution can make
    # readable; said at once, not after following a resolution advice into a second refusal.
    fr = frame(ORIGIN, "km")
    t = Affine(0.3, 0.0, -500.0, 0.0, -0.3, 9500.0)
    with rasterio.open(tmp_path / "dem.tif", "w", driver="GTiff", height=16, width=16, count=1,
                       dtype="float32", crs=fr.crs, transform=t) as dst:
        dst.write(np.full((16, 16), 400.0, np.float32), 1)
    for terrain in ({}, {"resolution": 0.05}):
        one_line(tmp_path, base_doc(terrain={"type": "geotiff", "file": "dem.tif", **terrain}),
                 r"terrain.file: GeoTIFF .* has about [0-9,]+ pixels of about 0.3 m under the mission "
                 r"box and its margin, above the 64,000,000 it reads, whatever terrain.resolution is")
