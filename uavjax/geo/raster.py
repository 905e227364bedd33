"""GeoTIFF elevation (rasterio) on a scenario's local frame as a GridTerrain.

:func:`read_geotiff` opens the file with its CRS, cuts the window that covers the mission's
box (plus a margin) so that a large file is never read whole, and puts it on a regular grid
of the local transverse Mercator frame (:mod:`uavjax.geo.frame`) with nodes every
``resolution``, as an upper envelope of the file's own bilinear surface (:func:`_envelope`:
the certified model must not sit below the DEM). Heights are converted from the file's
vertical units (metres unless the band says feet) to the scenario's units, relative to the
origin's altitude.

Nodata: cells flagged nodata (or NaN) are an error by default, naming where they lie; a
scenario may instead give a number to fill them with (in the file's vertical units). A
height below :data:`VOID_BELOW_M` (an untagged void marker) is an error.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from uavjax.geo import GeoError, require
from uavjax.geo.frame import LocalFrame
from uavjax.terrain import GridTerrain, grid, round_up_f32

__all__ = ["read_geotiff", "VERTICAL_UNITS", "MAX_GRID_NODES", "MAX_WINDOW_PIXELS", "VOID_BELOW_M"]

VERTICAL_UNITS = {"": 1.0, "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
                  "ft": 0.3048, "foot": 0.3048, "feet": 0.3048,
                  "us survey foot": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0}


def _default_fail(field: str, what: str) -> GeoError:
    return GeoError(f"{field}: {what}")


def _source_pixel(src: Any, frame: LocalFrame, cx: float, cy: float, fail) -> tuple[float, float]:
    """The file's pixel near the local point ``(cx, cy)``: the shorter of its two sides in
    metres, and its area in square metres. Both pixel vectors of the affine transform are
    used, so that a raster turned by 90 degrees (``a = e = 0``) or south-up has its true size."""
    warp = require("rasterio.warp", "GeoTIFF terrain")
    lat, lon, _ = frame.to_geodetic([cx, cy, 0.0])
    (sx,), (sy,) = warp.transform("EPSG:4326", src.crs, [float(lon)], [float(lat)])
    a = src.transform
    px = [sx, sx + a.a, sx + a.b]  # one step along a row (column + 1), one down a column
    py = [sy, sy + a.d, sy + a.e]
    lx, ly = frame.from_crs(src.crs, px, py)
    u = ((lx[1] - lx[0]) * frame.scale, (ly[1] - ly[0]) * frame.scale)
    v = ((lx[2] - lx[0]) * frame.scale, (ly[2] - ly[0]) * frame.scale)
    size = float(min(math.hypot(*u), math.hypot(*v)))
    if not (math.isfinite(size) and size > 0):
        raise fail("terrain.file", f"GeoTIFF has a degenerate pixel (transform {tuple(a)[:6]}); "
                   "give terrain.resolution or fix its georeference")
    return size, abs(float(u[0] * v[1] - u[1] * v[0]))


def read_geotiff(
    path: Any,
    frame: LocalFrame,
    lower: Any,
    upper: Any,
    *,
    nodata: str | float = "error",
    resolution: float | None = None,
    margin: float | None = None,
    fail: Callable[[str, str], Exception] = _default_fail,
) -> GridTerrain:
    """The GeoTIFF at ``path`` as a :class:`GridTerrain` over the box ``lower..upper``.

    The grid's bilinear surface is an upper envelope of the file's own bilinear surface
    (see :func:`_envelope`), and its heights are relative to the frame's origin:
    ``z = (elevation_m - origin alt_m) / frame.scale``, so that ``alt = origin.alt + z`` (what
    the exporters write) gives back the file's elevation.

    Args:
      path: the GeoTIFF (band 1 is the elevation).
      frame: the scenario's :class:`LocalFrame`; the grid is in its ``units``.
      lower, upper: the mission box ``(x, y, ...)`` in the frame's units.
      nodata: ``"error"`` or a fill height in the file's vertical units.
      resolution: node spacing in the frame's units (default: the file's pixel size there).
      margin: extra ground around the box in the frame's units (default 2 % of the box's
        larger side plus two nodes), so that bilinear cells at the box's edge are full.
      fail: builds the exception for ``(field, what)`` (the scenario loader names its file).
    """
    rasterio = require("rasterio", "terrain.type = \"geotiff\"")
    with warnings.catch_warnings():
        # A file without a georeference warns on stderr here; _vertical_unit says so in one line.
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        try:
            src = rasterio.open(path)
        except rasterio.errors.RasterioIOError as e:
            raise fail("terrain.file", f"cannot read {str(path)!r} as a GeoTIFF ({e})") from None
    with src:
        _check_fill(nodata, src, fail)
        if src.driver != "GTiff":
            raise fail("terrain.file", f"{str(path)!r} is a {src.driver} raster, not a GeoTIFF; "
                       "convert it (e.g. gdal_translate -of GTiff IN OUT.tif)")
        unit_m = VERTICAL_UNITS[_vertical_unit(src, path, fail)]
        target = _target_grid(src, frame, lower, upper, resolution, margin, fail)
        try:
            z_file = _resample(src, frame, target, nodata, unit_m, path, fail)
        except rasterio.errors.RasterioIOError as e:  # the header read, the pixels did not
            why = e.__cause__ or e.__context__ or e
            raise fail("terrain.file", f"cannot read the pixels of {str(path)!r}: the file is "
                       f"damaged or cut short ({str(why).strip() or type(why).__name__})") from None
    x0, y0, nx, ny, res = target
    # Heights above the datum become heights above the origin (frame.origin[2] is metres,
    # as the exporters read it).
    z = (z_file * unit_m - frame.origin[2]) / frame.scale
    xs = x0 + res * np.arange(nx)
    ys = y0 + res * np.arange(ny)
    _check_nodata(z, xs, ys, frame, path, fail, lower, upper)
    return grid(xs, ys, round_up_f32(z))  # the envelope must not lose its margin in the cast


def _check_fill(nodata: str | float, src: Any, fail) -> None:
    """Refuse a ``terrain.nodata`` fill that is a void marker or deeper than any ground: taken
    for the file's nodata value, it would turn unknown ground (SRTM's voids lie mostly on
    steep peaks) into a pit, and the envelope around it into towers."""
    if nodata == "error":
        return
    v = float(nodata)
    unit = (src.units[0] or "").strip().lower() if src.units else ""
    deep = v * VERTICAL_UNITS.get(unit, 1.0) < VOID_BELOW_M
    if v in VOID_MARKERS or deep or (src.nodata is not None and v == src.nodata and v < 0):
        raise fail("terrain.nodata", f"{v:g} is a no-data marker{' (the file tags its voids so)' if v == src.nodata else ''}"
                   f"{', deeper than any ground' if deep else ''}, not a height: terrain.nodata is "
                   "the height the file's voids are filled with (e.g. the highest ground near them)")


def _band_scaling(src: Any, path: Any, fail) -> tuple[float, float]:
    """Band 1's ``scale_factor`` and ``add_offset``: a height is ``raw * scale + offset``."""
    scale = float(src.scales[0]) if src.scales else 1.0
    offset = float(src.offsets[0]) if src.offsets else 0.0
    if not (math.isfinite(scale) and math.isfinite(offset) and scale != 0.0):
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} band 1 has scale {scale:g} and offset "
                   f"{offset:g}; a height is raw * scale + offset, so both must be finite, scale not 0")
    return scale, offset


def _vertical_unit(src: Any, path: Any, fail) -> str:
    """Band 1's vertical unit, a key of :data:`VERTICAL_UNITS`; an error for a file without a
    CRS or with a unit not listed."""
    if np.issubdtype(np.dtype(src.dtypes[0]), np.complexfloating):
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} band 1 is {src.dtypes[0]}; an elevation "
                   "band must be real")
    if src.transform.is_identity and src.gcps[0]:
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} is georeferenced by ground control points "
                   "only; warp it to a geotransform first (e.g. gdalwarp IN.tif OUT.tif)")
    if src.crs is None:
        if src.transform.is_identity:  # no georeference at all: a stub, or a file cut short
            raise fail("terrain.file", f"GeoTIFF {str(path)!r} has neither a coordinate reference "
                       "system (CRS) nor a geotransform: it is not georeferenced, or is damaged")
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} has no coordinate reference system (CRS); "
                   "georeference it first (e.g. gdal_edit.py -a_srs EPSG:4326)")
    unit = (src.units[0] or "").strip().lower() if src.units else ""
    if unit not in VERTICAL_UNITS:
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} band 1 has vertical units {unit!r}; "
                   f"expected one of {sorted(k for k in VERTICAL_UNITS if k)}")
    return unit


def _check_nodata(z: np.ndarray, xs: np.ndarray, ys: np.ndarray, frame: LocalFrame, path: Any,
                  fail, lower: Any, upper: Any) -> None:
    """An error naming a grid node without a height (one inside the box if there is one),
    whether it lies in the box or in the margin around it, and how many there are. The
    margin's nodes carry the box's edge cells, so they need heights too."""
    bad = ~np.isfinite(z)
    if bad.any():
        X, Y = np.meshgrid(xs, ys)
        inside = (X >= lower[0]) & (X <= upper[0]) & (Y >= lower[1]) & (Y <= upper[1])
        j, i = np.argwhere(bad & inside)[0] if (bad & inside).any() else np.argwhere(bad)[0]
        lat, lon, _ = frame.to_geodetic([xs[i], ys[j], 0.0])
        where = "inside the box" if inside[j, i] else "outside the box, in the margin"
        raise fail("terrain.nodata", f"GeoTIFF {str(path)!r} leaves {int(bad.sum())} nodes of the "
                   "terrain grid without data (under the mission box or the margin the grid keeps "
                   f"around it: 2 % of the box and two cells), the first {where} near local "
                   f"({xs[i]:.6g}, {ys[j]:.6g}), lat {float(lat):.6f}, lon {float(lon):.6f}; give "
                   "terrain.nodata = <fill height> to fill them")


#: Most nodes of the resampled grid (2000 x 2000): the model, its cell bounds and the
#: envelope's work arrays grow with it, and a finer grid than this over one mission is a
#: mistyped resolution rather than a wish.
MAX_GRID_NODES = 4_000_000
#: Most pixels of the file's window under the mission (a coarse grid over a fine raster
#: still reads every pixel under the box).
MAX_WINDOW_PIXELS = 64_000_000
#: Heights below this (metres) are no ground: the deepest ocean is about -11 000 m, while
#: SRTM and many DEMs mark voids with -32768 (or -9999 ... -32767) without a nodata tag.
VOID_BELOW_M = -12_000.0
#: Raw values that tools write for "no data" without always tagging it (ESRI grids' -9999,
#: SRTM's -32768, ...): an untagged cell holding one exactly is a void, not ground, even where
#: it would read as a plausible depth (-9999 m lies above the deepest ocean).
VOID_MARKERS = (-9999.0, -99999.0, -32767.0, -32768.0)


def _too_fine(src: Any, frame: LocalFrame, pixels: float, px: float | None) -> str:
    """What to say of a file with ``pixels`` (about ``px`` frame units each) under the box."""
    size = "" if px is None else f" of about {px * frame.scale:.3g} m"
    return (f"GeoTIFF {str(src.name)!r} has about {pixels:,.0f} pixels{size} under the mission box "
            f"and its margin, above the {MAX_WINDOW_PIXELS:,} it reads, whatever terrain.resolution "
            "is; resample it coarser first, keeping the highest ground (e.g. gdalwarp -tr 5 5 -r "
            "max IN.tif OUT.tif for 5 m pixels in a projected CRS)")


def _target_grid(src: Any, frame: LocalFrame, lower: Any, upper: Any, resolution, margin,
                 fail=_default_fail):
    """The local grid covering the box plus its margin: ``(x0, y0, nx, ny, spacing)``, nodes
    on multiples of the spacing (so two boxes share nodes). A grid above
    :data:`MAX_GRID_NODES` is an error naming ``terrain.resolution``."""
    lo = np.asarray(lower, np.float64)[:2]
    hi = np.asarray(upper, np.float64)[:2]
    cx, cy = (lo + hi) / 2
    side_m, area_m2 = _source_pixel(src, frame, cx, cy, fail)
    px = side_m / frame.scale
    res = resolution if resolution else px
    pad = 0.02 * float(np.max(hi - lo)) + 2 * res if margin is None else margin
    # Counted in floats first: a tiny spacing would overflow an integer or memory.
    fx = (hi[0] - lo[0] + 2 * pad) / res + 3
    fy = (hi[1] - lo[1] + 2 * pad) / res + 3
    # The file's pixels under the box (at least this many are read, whatever the spacing): a
    # file too fine for any terrain.resolution is said first, not after following that advice.
    pixels = (hi[0] - lo[0] + 2 * pad) * (hi[1] - lo[1] + 2 * pad) * frame.scale**2 / area_m2
    if not (pixels <= MAX_WINDOW_PIXELS):
        raise fail("terrain.file", _too_fine(src, frame, pixels, px))
    if not (fx * fy <= MAX_GRID_NODES):
        need = res * math.sqrt(fx * fy / MAX_GRID_NODES)
        raise fail("terrain.resolution", f"a spacing of {res:.6g} {frame.units} would make a grid of "
                   f"{fx:.4g} x {fy:.4g} = {fx * fy:.4g} nodes over the box and its margin, above the "
                   f"limit of {MAX_GRID_NODES:,}; give terrain.resolution >= {need:.3g}")
    x0 = math.floor((lo[0] - pad) / res) * res
    y0 = math.floor((lo[1] - pad) / res) * res
    nx = math.ceil((hi[0] + pad - x0) / res) + 1
    ny = math.ceil((hi[1] + pad - y0) / res) + 1
    return x0, y0, nx, ny, res


def _centre_lon(src: Any) -> float | None:
    """The raster's middle longitude, for a raster in a geographic CRS (else ``None``)."""
    if not src.crs.is_geographic:
        return None
    cx, _ = _apply(src.transform, np.array([src.width / 2]), np.array([src.height / 2]))
    return float(cx[0])


def _to_source(frame: LocalFrame, crs: Any, centre_lon: float | None = None):
    """``f(x, y)``: local coordinates (frame units) -> the file's CRS, an error for points
    PROJ cannot convert. PROJ gives longitudes in -180..180; with ``centre_lon`` (a
    geographic raster's middle) each is moved by whole turns to the nearest to it, so a
    raster written in continuous longitudes across 180, or in 0..360, is read where it is."""
    pyproj = require("pyproj", "GeoTIFF terrain")
    t = pyproj.Transformer.from_crs(frame.crs, pyproj.CRS.from_user_input(crs.to_wkt()), always_xy=True)

    def f(x, y):
        u, v = t.transform(np.asarray(x, np.float64) * frame.scale, np.asarray(y, np.float64) * frame.scale)
        u, v = np.asarray(u, np.float64), np.asarray(v, np.float64)
        if not (np.isfinite(u).all() and np.isfinite(v).all()):
            raise GeoError("bounds: PROJ cannot convert the mission box into the GeoTIFF's CRS")
        if centre_lon is not None:
            u = u + 360.0 * np.round((centre_lon - u) / 360.0)
        return u, v

    return f


def _read_window(src: Any, frame: LocalFrame, target: tuple, unit_m: float, path: Any,
                 fail) -> tuple:
    """Band 1 over the window of the file that covers the target grid plus two pixels,
    nodata as NaN, and the window's transform. A grid reaching beyond the raster is an
    error; so is a height below :data:`VOID_BELOW_M` (an untagged void).

    Works in pixel coordinates (``~transform``), so rotated, turned and south-up rasters
    are cut like north-up ones."""
    from rasterio.windows import Window

    x0, y0, nx, ny, res = target
    x1, y1 = x0 + (nx - 1) * res, y0 + (ny - 1) * res
    t = np.linspace(0.0, 1.0, 65)
    bx = np.concatenate([x0 + (x1 - x0) * t, np.full(65, x1), x1 - (x1 - x0) * t, np.full(65, x0)])
    by = np.concatenate([np.full(65, y0), y0 + (y1 - y0) * t, np.full(65, y1), y1 - (y1 - y0) * t])
    sx, sy = _to_source(frame, src.crs, _centre_lon(src))(bx, by)
    col, row = _apply(~src.transform, sx, sy)
    if col.min() < 0 or row.min() < 0 or col.max() > src.width or row.max() > src.height:
        cx, cy = _apply(src.transform, np.array([0, src.width, 0, src.width]), np.array([0, 0, src.height, src.height]))
        sb = (sx.min(), sy.min(), sx.max(), sy.max())
        rb = (cx.min(), cy.min(), cx.max(), cy.max())
        raise fail("bounds", f"the mission box (with its margin: 2 % of the box and two cells of "
                   f"{res:.6g} {frame.units}, the grid spacing, terrain.resolution) covers {_fmt(sb)} "
                   f"in the GeoTIFF's CRS, outside the raster {str(path)!r}, which covers {_fmt(rb)}")
    c0, r0 = max(0, math.floor(col.min()) - 2), max(0, math.floor(row.min()) - 2)
    c1 = min(src.width, math.ceil(col.max()) + 2)
    r1 = min(src.height, math.ceil(row.max()) + 2)
    if (c1 - c0) * (r1 - r0) > MAX_WINDOW_PIXELS:
        raise fail("terrain.file", _too_fine(src, frame, (c1 - c0) * (r1 - r0), None))
    win = Window(c0, r0, c1 - c0, r1 - r0)
    scale, offset = _band_scaling(src, path, fail)
    raw = src.read(1, window=win, masked=True).astype(np.float64).filled(np.nan)
    band = raw * scale + offset  # the heights GDAL and QGIS read (int16 DEMs are often scaled)
    deep = band * unit_m < VOID_BELOW_M
    # An integer band's most negative value is the usual untagged void; once a scale applies
    # (decimetres: -32768 is -3276.8 m) it no longer reads as deeper than any ocean.
    dtype = np.dtype(src.dtypes[0])
    if np.issubdtype(dtype, np.signedinteger):
        deep |= raw == np.iinfo(dtype).min
    deep |= np.isin(raw, VOID_MARKERS)
    if deep.any():
        v = float(raw[deep][0])
        tag = "no nodata tag" if src.nodata is None else f"nodata tagged as {src.nodata:g}, not this"
        what = (f"height {v:g}" if (scale, offset) == (1.0, 0.0)
                else f"raw value {v:g} (height {float(band[deep][0]):g})")
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} has {int(deep.sum())} cells of {what} "
                   f"under the mission box, below {VOID_BELOW_M:g} m (deeper than any ocean), the "
                   f"band type's least value or a usual no-data value (a void marker) and {tag}; tag it "
                   f"(gdal_edit.py -a_nodata {v:g} FILE) and give terrain.nodata = <fill height>, a height such as the highest ground near the voids")
    t = src.transform  # the window's transform: the file's, shifted to pixel (c0, r0)
    wt = type(t)(t.a, t.b, t.c + t.a * c0 + t.b * r0, t.d, t.e, t.f + t.d * c0 + t.e * r0)
    return band, wt


def _apply(a: Any, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
    """The affine map ``a`` on arrays ``(x, y)``."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return a.a * x + a.b * y + a.c, a.d * x + a.e * y + a.f


def _bilinear(data: np.ndarray, fc: np.ndarray, fr: np.ndarray) -> np.ndarray:
    """``data`` bilinear between pixel centres at centre coordinates ``(fc, fr)`` (pixel
    ``(r, c)``'s centre is at ``(c, r)``), the edge value continuing outwards; NaN spreads."""
    h, w = data.shape
    c = np.clip(np.floor(fc), 0, max(w - 2, 0))
    r = np.clip(np.floor(fr), 0, max(h - 2, 0))
    tc = np.clip(fc - c, 0.0, 1.0) if w > 1 else np.zeros_like(fc)
    tr = np.clip(fr - r, 0.0, 1.0) if h > 1 else np.zeros_like(fr)
    # Gathers from the flat array: two to three times faster than 2-D fancy indexing on the
    # envelope's tens of millions of points, same values.
    i = r.astype(np.intp) * w + c.astype(np.intp)
    dc, dr = (1 if w > 1 else 0), (w if h > 1 else 0)
    flat = data.ravel()
    top = flat.take(i) * (1 - tc) + flat.take(i + dc) * tc
    bot = flat.take(i + dr) * (1 - tc) + flat.take(i + (dr + dc)) * tc
    return top * (1 - tr) + bot * tr


def _envelope(data: np.ndarray, wt: Any, frame: LocalFrame, crs: Any, target: tuple,
              centre_lon: float | None = None) -> np.ndarray:
    """Node heights ``(ny, nx)`` (rows south to north) whose bilinear surface lies on or
    above the file's own surface ``S`` (GDAL's convention: bilinear between pixel centres,
    in the file's CRS) everywhere in the grid.

    Why it holds. ``B0``, the file's surface sampled at the nodes, is bilinear on each grid
    cell C. :func:`_cell_excess` gives ``d_C``, the largest ``S - B0`` over C (C cut by the
    lines through pixel centres into pieces on which both surfaces are smooth quadratics;
    the maximum lies on a piece's edge or at its critical point, and all are searched). Each
    node is raised by the largest ``d_C`` of the (up to four) cells touching it; on C the
    raised surface is ``B0`` plus a convex combination of raises that are each ``>= d_C``,
    so it is ``>= S``. A grid aligned with the file's pixels has ``d_C = 0`` (it is the
    file's surface); a plane has ``d_C = 0``. The one approximation, the projection taken as
    affine over one cell, is below a millimetre for any real relief.
    """
    x0, y0, nx, ny, res = target
    xs, ys = x0 + res * np.arange(nx), y0 + res * np.arange(ny)
    X, Y = np.meshgrid(xs, ys)
    sx, sy = _to_source(frame, crs, centre_lon)(X, Y)
    col, row = _apply(~wt, sx, sy)
    fc, fr = col - 0.5, row - 0.5  # pixel-centre coordinates: pixel (r, c) is at (c, r)
    b0 = _bilinear(data, fc, fr)
    # In bands of cell rows: the search holds a few dozen values per cell at once.
    step = max(1, 200_000 // (nx - 1))
    d = np.concatenate([_cell_excess(data, fc[j:j + step + 1], fr[j:j + step + 1], b0[j:j + step + 1])
                        for j in range(0, ny - 1, step)]).reshape(ny - 1, nx - 1)
    lift = np.zeros_like(b0)
    for sj in (slice(None, -1), slice(1, None)):
        for si in (slice(None, -1), slice(1, None)):
            lift[sj, si] = np.maximum(lift[sj, si], d)
    return b0 + lift


def _cell_excess(data: np.ndarray, fc: np.ndarray, fr: np.ndarray, b0: np.ndarray) -> np.ndarray:
    """Per grid cell (flattened, row-major), ``max(0, max over the cell of S - B0)``; NaN
    where a pixel the cell uses has no data.

    A cell is ``(s, t)`` in ``[0, 1]^2``; its pixel coordinates ``(u, v)`` are bilinear in
    the corners' (affine up to the projection's curvature). On a piece between centre lines
    ``S`` is bilinear in ``(u, v)``, ``B0`` bilinear in ``(s, t)``, so ``S - B0`` is a
    quadratic: its maximum over the piece is on the piece's boundary or at its critical
    point. Boundaries lie on the cell's four edges and on the centre lines ``u = k``,
    ``v = l`` crossing it; along each such chord ``S - B0`` is quadratic between crossings,
    so the chord's maximum is at a crossing or at a parabola's vertex. Every candidate is
    evaluated exactly, so the result is a true value of ``S - B0`` and the largest one.

    An edge is shared by two cells, so each is searched once (:func:`_edge_max`), and the
    centre lines and critical points only where they fall inside a cell."""
    ny, nx = fc.shape
    h = _edge_max(data, fc[:, :-1], fr[:, :-1], b0[:, :-1], fc[:, 1:], fr[:, 1:], b0[:, 1:])
    v = _edge_max(data, fc[:-1], fr[:-1], b0[:-1], fc[1:], fr[1:], b0[1:])
    best = np.maximum(np.maximum(h[:-1], h[1:]), np.maximum(v[:, :-1], v[:, 1:]))
    best = np.maximum(best.ravel(), 0.0)
    cells = _Cells(data, fc, fr, b0)
    for Q in (cells.U, cells.V):
        best = cells.centre_line_max(Q, best)
    return cells.critical_max(best)


def _crossings(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """``(n, k)``: where along each segment ``qa -> qb`` (``lam`` in ``[0, 1]``) the
    coordinate crosses an integer; padded with 1 (a segment crosses at most
    ``ceil(|qb - qa|)`` integers strictly between its ends, at ``floor(min) + 1, ...``)."""
    d = np.abs(qb - qa)
    k = max(1, int(np.max(np.ceil(np.where(np.isfinite(d), d, 0.0)), initial=0.0)))
    m = np.floor(np.minimum(qa, qb))[:, None] + np.arange(1, k + 1)[None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (m - qa[:, None]) / (qb - qa)[:, None]
    return np.where(np.isfinite(lam), np.clip(lam, 0.0, 1.0), 1.0)


def _piece_max(at: Callable, lam: np.ndarray) -> np.ndarray:
    """Largest value of ``at`` along each chord, ``at(lam)`` (``(n, m)`` -> ``(n, m)``)
    being a quadratic between consecutive sorted ``lam``: every crossing, midpoint and
    parabola vertex is evaluated."""
    lam = np.sort(lam, axis=1)
    f = at(lam)
    la, lb = lam[:, :-1], lam[:, 1:]
    fa, fb, fm = f[:, :-1], f[:, 1:], at((la + lb) / 2)
    curv = 2 * fa + 2 * fb - 4 * fm  # q(mu) = fa + slope mu + curv mu^2 on the piece
    slope = 4 * fm - 3 * fa - fb
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.where(curv < 0, -slope / (2 * curv), 0.0)
    mu = np.clip(np.nan_to_num(mu), 0.0, 1.0)
    fv = at(la + mu * (lb - la))
    return np.maximum(np.max(f, axis=1), np.maximum(np.max(fm, axis=1), np.max(fv, axis=1)))


def _edge_max(data: np.ndarray, ua, va, za, ub, vb, zb) -> np.ndarray:
    """Largest ``S - B0`` along grid edges from node ``a`` to node ``b`` (arrays of one
    shape; ``u, v`` pixel-centre coordinates, ``z`` = ``B0``): on an edge both are
    interpolated linearly between the nodes. NaN where a pixel has no data."""
    shape = ua.shape
    ua, va, za, ub, vb, zb = (np.ravel(q) for q in (ua, va, za, ub, vb, zb))
    lam = np.concatenate([np.zeros((ua.size, 1)), np.ones((ua.size, 1)),
                          _crossings(ua, ub), _crossings(va, vb)], axis=1)

    def at(lm):
        s = 1 - lm
        return _bilinear(data, ua[:, None] * s + ub[:, None] * lm, va[:, None] * s + vb[:, None] * lm) \
            - (za[:, None] * s + zb[:, None] * lm)

    return _piece_max(at, lam).reshape(shape)


class _Cells:
    """The grid cells of :func:`_cell_excess`: each cell's four corners (``U``, ``V`` in the
    file's pixel-centre coordinates, ``Z`` = ``B0``), flattened, and the file's pixels."""

    def __init__(self, data: np.ndarray, fc: np.ndarray, fr: np.ndarray, b0: np.ndarray,
                 corners: tuple | None = None) -> None:
        def split(a):
            return (a[:-1, :-1].ravel(), a[:-1, 1:].ravel(), a[1:, :-1].ravel(), a[1:, 1:].ravel())

        self.data = data
        self.U, self.V, self.Z = corners if corners else (split(fc), split(fr), split(b0))
        self.n = self.U[0].size

    def take(self, idx: np.ndarray) -> _Cells:
        """The cells ``idx`` only."""
        return _Cells(self.data, None, None, None,
                      tuple(tuple(c[idx] for c in q) for q in (self.U, self.V, self.Z)))

    def excess(self, s, t):
        """S - B0 at cell coordinates (s, t), shaped (n,) or (n, m)."""
        s, t = np.broadcast_arrays(s, t)
        w = ((1 - s) * (1 - t), s * (1 - t), (1 - s) * t, s * t)

        def mix(q):
            qq = [c[:, None] for c in q] if s.ndim == 2 else list(q)
            return qq[0] * w[0] + qq[1] * w[1] + qq[2] * w[2] + qq[3] * w[3]

        return _bilinear(self.data, mix(self.U), mix(self.V)) - mix(self.Z)

    def chord_max(self, sa, ta, sb, tb):
        """Largest S - B0 along the segment (sa, ta) -> (sb, tb) in each cell, each (n,)."""
        def corner_mix(q, s, t):
            return q[0] * (1 - s) * (1 - t) + q[1] * s * (1 - t) + q[2] * (1 - s) * t + q[3] * s * t

        ua, ub = corner_mix(self.U, sa, ta), corner_mix(self.U, sb, tb)
        va, vb = corner_mix(self.V, sa, ta), corner_mix(self.V, sb, tb)
        lam = np.concatenate([np.zeros((self.n, 1)), np.ones((self.n, 1)),
                              _crossings(ua, ub), _crossings(va, vb)], axis=1)
        ds, dt = (sb - sa)[:, None], (tb - ta)[:, None]
        return _piece_max(lambda lm: self.excess(sa[:, None] + ds * lm, ta[:, None] + dt * lm), lam)

    def centre_line_max(self, Q, best):
        """``best`` raised to the largest S - B0 along the lines ``Q = k`` (``Q`` the cells'
        ``U`` or ``V``) that cross each cell, with ``Q`` affine in (s, t) from three corners."""
        a, b = Q[1] - Q[0], Q[2] - Q[0]
        lo = np.floor(np.minimum.reduce(Q))
        span = np.ceil(np.maximum.reduce(Q)) - lo
        k = int(np.max(np.where(np.isfinite(span), span, 0.0), initial=0.0)) + 1
        for i in range(k):
            c = lo + i - Q[0]  # a s + b t = c
            with np.errstate(divide="ignore", invalid="ignore"):
                pts = [(np.zeros(self.n), c / b), (np.ones(self.n), (c - a) / b),
                       (c / a, np.zeros(self.n)), ((c - b) / a, np.ones(self.n))]
            ok = np.stack([np.isfinite(ps) & np.isfinite(pt) & (ps >= -1e-12) & (ps <= 1 + 1e-12)
                           & (pt >= -1e-12) & (pt <= 1 + 1e-12) for ps, pt in pts])
            idx = np.flatnonzero(ok.any(axis=0))
            if idx.size == 0:
                continue
            ok = ok[:, idx]
            S = np.stack([np.clip(np.nan_to_num(ps[idx]), 0, 1) for ps, _ in pts])
            T = np.stack([np.clip(np.nan_to_num(pt[idx]), 0, 1) for _, pt in pts])
            # The crossing's two ends: its extreme points along the line's direction.
            pr = -b[idx] * S + a[idx] * T
            lo_i = np.argmin(np.where(ok, pr, np.inf), axis=0)
            hi_i = np.argmax(np.where(ok, pr, -np.inf), axis=0)
            col = np.arange(idx.size)
            sub = self.take(idx)
            m = sub.chord_max(S[lo_i, col], T[lo_i, col], S[hi_i, col], T[hi_i, col])
            best[idx] = np.maximum(best[idx], m)
        return best

    def critical_max(self, best):
        """``best`` raised to the largest S - B0 at the critical points inside the pieces (a
        strict maximum needs S - B0 concave there)."""
        U, V, Z, data, n = self.U, self.V, self.Z, self.data, self.n
        h, w = data.shape
        au, bu, av, bv = U[1] - U[0], U[2] - U[0], V[1] - V[0], V[2] - V[0]
        qc = Z[0] - Z[1] - Z[2] + Z[3]
        ku0, kv0 = np.floor(np.minimum.reduce(U)), np.floor(np.minimum.reduce(V))
        su, sv = np.ceil(np.maximum.reduce(U)) - ku0, np.ceil(np.maximum.reduce(V)) - kv0
        ku = int(np.max(np.where(np.isfinite(su), su, 0.0), initial=0.0)) + 1 if n else 1
        kv = int(np.max(np.where(np.isfinite(sv), sv, 0.0), initial=0.0)) + 1 if n else 1
        for i in range(ku):
            kc = np.clip(ku0 + i, 0, max(w - 2, 0)).astype(np.intp)
            c1 = np.minimum(kc + 1, w - 1)
            for j in range(kv):
                kr = np.clip(kv0 + j, 0, max(h - 2, 0)).astype(np.intp)
                r1 = np.minimum(kr + 1, h - 1)
                v00, v10, v01, v11 = data[kr, kc], data[kr, c1], data[r1, kc], data[r1, c1]
                be, ga, de = v10 - v00, v01 - v00, v00 - v10 - v01 + v11
                u0, w0 = U[0] - kc, V[0] - kr
                g1 = be * au + ga * av + de * (au * w0 + av * u0) - (Z[1] - Z[0])
                g2 = be * bu + ga * bv + de * (bu * w0 + bv * u0) - (Z[2] - Z[0])
                h11, h22 = 2 * de * au * av, 2 * de * bu * bv
                h12 = de * (au * bv + bu * av) - qc
                det = h11 * h22 - h12 * h12
                with np.errstate(divide="ignore", invalid="ignore"):
                    ss = (-g1 * h22 + g2 * h12) / det
                    tt = (-g2 * h11 + g1 * h12) / det
                inside = np.isfinite(ss) & np.isfinite(tt) & (ss >= 0) & (ss <= 1) & (tt >= 0) & (tt <= 1)
                idx = np.flatnonzero(inside)
                if idx.size:
                    best[idx] = np.maximum(best[idx], self.take(idx).excess(ss[idx], tt[idx]))
        return best


def _resample(src: Any, frame: LocalFrame, target: tuple, nodata, unit_m: float, path: Any,
              fail) -> np.ndarray:
    """The file's heights (its units) on the target grid ``(x0, y0, nx, ny, spacing)`` of
    the local frame as an upper envelope (:func:`_envelope`): ``(ny, nx)``, rows south to
    north, NaN where there is no data (nodata cells filled with ``nodata`` first unless it
    is ``"error"``)."""
    data, wt = _read_window(src, frame, target, unit_m, path, fail)
    if nodata != "error":
        data = np.where(np.isnan(data), float(nodata), data)
    return _envelope(data, wt, frame, src.crs, target, _centre_lon(src))


def _fmt(b: tuple) -> str:
    return f"x {b[0]:.6g}..{b[2]:.6g}, y {b[1]:.6g}..{b[3]:.6g}"
