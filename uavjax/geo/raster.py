"""GeoTIFF elevation (rasterio) reprojected to a scenario's local frame as a GridTerrain.

:func:`read_geotiff` opens the file with its CRS, cuts the window that covers the mission's
box (plus a margin) so that a large file is never read whole, and resamples that window
bilinearly (``rasterio.warp.reproject``) onto a regular grid of the local transverse Mercator
frame (:mod:`uavjax.geo.frame`) with nodes every ``resolution``. Heights are converted from
the file's vertical units (metres unless the band says feet) to the scenario's units.

Nodata: cells flagged nodata (or NaN) are an error by default, naming where they lie; a
scenario may instead give a number to fill them with (in the file's vertical units).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from uavjax.geo import GeoError, require
from uavjax.geo.frame import LocalFrame
from uavjax.terrain import GridTerrain, grid

__all__ = ["read_geotiff", "VERTICAL_UNITS"]

VERTICAL_UNITS = {"": 1.0, "m": 1.0, "metre": 1.0, "meter": 1.0, "metres": 1.0, "meters": 1.0,
                  "ft": 0.3048, "foot": 0.3048, "feet": 0.3048,
                  "us survey foot": 1200.0 / 3937.0, "ftus": 1200.0 / 3937.0}


def _default_fail(field: str, what: str) -> GeoError:
    return GeoError(f"{field}: {what}")


def _source_pixel_m(src: Any, frame: LocalFrame, cx: float, cy: float) -> float:
    """The file's pixel size in metres near the local point ``(cx, cy)`` (the smaller axis)."""
    warp = require("rasterio.warp", "GeoTIFF terrain")
    lat, lon, _ = frame.to_geodetic([cx, cy, 0.0])
    (sx,), (sy,) = warp.transform("EPSG:4326", src.crs, [float(lon)], [float(lat)])
    a = src.transform
    px = [sx, sx + a.a, sx]
    py = [sy, sy, sy + a.e]
    lx, ly = frame.from_crs(src.crs, px, py)
    return float(min(math.hypot(lx[1] - lx[0], ly[1] - ly[0]),
                     math.hypot(lx[2] - lx[0], ly[2] - ly[0]))) * frame.scale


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
    try:
        src = rasterio.open(path)
    except rasterio.errors.RasterioIOError as e:
        raise fail("terrain.file", f"cannot read {str(path)!r} as a GeoTIFF ({e})") from None
    with src:
        to_units = VERTICAL_UNITS[_vertical_unit(src, path, fail)] / frame.scale
        target = _target_grid(src, frame, lower, upper, resolution, margin)
        dst = _resample(src, frame, target, nodata, path, fail)
    x0, y0, nx, ny, res = target
    z = dst[::-1] * to_units  # rows north-down in the raster, y increasing in the grid
    xs = x0 + res * np.arange(nx)
    ys = y0 + res * np.arange(ny)
    _check_nodata(z, xs, ys, frame, path, fail)
    return grid(xs, ys, z)


def _vertical_unit(src: Any, path: Any, fail) -> str:
    """Band 1's vertical unit, a key of :data:`VERTICAL_UNITS`; an error for a file without a
    CRS or with a unit not listed."""
    if src.crs is None:
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} has no coordinate reference system (CRS); "
                   "georeference it first (e.g. gdal_edit.py -a_srs EPSG:4326)")
    unit = (src.units[0] or "").strip().lower() if src.units else ""
    if unit not in VERTICAL_UNITS:
        raise fail("terrain.file", f"GeoTIFF {str(path)!r} band 1 has vertical units {unit!r}; "
                   f"expected one of {sorted(k for k in VERTICAL_UNITS if k)}")
    return unit


def _resample(src: Any, frame: LocalFrame, target: tuple, nodata, path: Any, fail) -> np.ndarray:
    """The file's heights resampled bilinearly onto the target grid ``(x0, y0, nx, ny,
    spacing)`` of the local frame: ``(ny, nx)``, rows north-down, NaN where there is no data
    (nodata cells filled with ``nodata`` first unless it is ``"error"``)."""
    warp = require("rasterio.warp", "terrain.type = \"geotiff\"")
    from affine import Affine

    x0, y0, nx, ny, res = target
    m = frame.scale
    left, bottom = x0 * m, y0 * m
    right, top = (x0 + (nx - 1) * res) * m, (y0 + (ny - 1) * res) * m
    data, wt = _read_window(src, frame, (left, bottom, right, top), path, fail)
    if nodata != "error":
        data = np.where(np.isnan(data), float(nodata), data)
    dst = np.full((ny, nx), np.nan)
    dt = Affine(res * m, 0.0, left - res * m / 2, 0.0, -res * m, top + res * m / 2)
    warp.reproject(data, dst, src_transform=wt, src_crs=src.crs, src_nodata=np.nan,
                   dst_transform=dt, dst_crs=frame.crs, dst_nodata=np.nan,
                   resampling=warp.Resampling.bilinear)
    return dst


def _check_nodata(z: np.ndarray, xs: np.ndarray, ys: np.ndarray, frame: LocalFrame, path: Any,
                  fail) -> None:
    """An error naming the first grid node without a height (and how many there are)."""
    bad = ~np.isfinite(z)
    if bad.any():
        j, i = np.argwhere(bad)[0]
        lat, lon, _ = frame.to_geodetic([xs[i], ys[j], 0.0])
        raise fail("terrain.nodata", f"GeoTIFF {str(path)!r} has {int(bad.sum())} nodata cells under the "
                   f"mission box, the first near local ({xs[i]:.6g}, {ys[j]:.6g}), lat {float(lat):.6f}, "
                   f"lon {float(lon):.6f}; give terrain.nodata = <fill height> to fill them")


def _target_grid(src: Any, frame: LocalFrame, lower: Any, upper: Any, resolution, margin):
    """The local grid covering the box plus its margin: ``(x0, y0, nx, ny, spacing)``, nodes
    on multiples of the spacing (so two boxes share nodes)."""
    lo = np.asarray(lower, np.float64)[:2]
    hi = np.asarray(upper, np.float64)[:2]
    cx, cy = (lo + hi) / 2
    res = resolution if resolution else _source_pixel_m(src, frame, cx, cy) / frame.scale
    pad = 0.02 * float(np.max(hi - lo)) + 2 * res if margin is None else margin
    x0 = math.floor((lo[0] - pad) / res) * res
    y0 = math.floor((lo[1] - pad) / res) * res
    nx = math.ceil((hi[0] + pad - x0) / res) + 1
    ny = math.ceil((hi[1] + pad - y0) / res) + 1
    return x0, y0, nx, ny, res


def _read_window(src: Any, frame: LocalFrame, box_m: tuple, path: Any, fail) -> tuple:
    """Band 1 over the window of the file that covers ``box_m`` (local metres, left bottom
    right top) plus two cells, nodata as NaN, and the window's transform. A box reaching
    beyond the raster is an error."""
    warp = require("rasterio.warp", "terrain.type = \"geotiff\"")
    from rasterio.windows import Window, from_bounds

    sb = warp.transform_bounds(frame.crs, src.crs, *box_m, densify_pts=64)
    rb = src.bounds
    if sb[0] < rb.left or sb[2] > rb.right or sb[1] < rb.bottom or sb[3] > rb.top:
        raise fail("bounds", f"the mission box (with its margin) covers {_fmt(sb)} in the GeoTIFF's "
                   f"CRS, outside the raster {str(path)!r}, which covers {_fmt(tuple(rb))}")
    win = from_bounds(*sb, transform=src.transform)
    c0, r0 = max(0, math.floor(win.col_off) - 2), max(0, math.floor(win.row_off) - 2)
    c1 = min(src.width, math.ceil(win.col_off + win.width) + 2)
    r1 = min(src.height, math.ceil(win.row_off + win.height) + 2)
    win = Window(c0, r0, c1 - c0, r1 - r0)
    band = src.read(1, window=win, masked=True).astype(np.float64)
    return band.filled(np.nan), src.window_transform(win)


def _fmt(b: tuple) -> str:
    return f"x {b[0]:.6g}..{b[2]:.6g}, y {b[1]:.6g}..{b[3]:.6g}"
