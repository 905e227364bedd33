"""The local metric frame of a scenario, by PROJ (pyproj): forward and inverse.

A scenario's ``(x, y, z)`` are metres or km (its ``units``) in a **transverse Mercator**
projection of the WGS84 ellipsoid centred on the scenario's origin ``(lat0, lon0, alt0)``:
``+proj=tmerc +lat_0=lat0 +lon_0=lon0 +k_0=1 +x_0=0 +y_0=0 +datum=WGS84``. So the origin is
``(0, 0)``, ``y`` is grid north (true north along the central meridian ``lon0``; elsewhere
the grid is turned from true north by the meridian convergence, about ``(lon - lon0) sin
lat``), and ``z`` is the height above the datum, ``alt = alt0 + z`` (metres).

Distortion: the scale is exact along the central meridian and grows with the distance ``E``
east or west of it as ``k = 1 + E^2 / 2R^2 + ...`` (``R`` about 6371 km): 1.1e-5 at 30 km,
2.8e-4 at 150 km, 1.1e-3 at 300 km (``docs/scenario-files.md`` tabulates it). A map whose
origin lies at its centre (the default for files written in latitude and longitude) keeps
the whole of a 300 km map within 2.8e-4. PROJ's transverse Mercator (Poder / Engsager) is
accurate to well under a millimetre within thousands of km of the central meridian, so the
forward-inverse round trip is exact for planning purposes (tested: < 1 mm over 300 km).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from uavjax.geo import GeoError, cut, require

__all__ = ["LocalFrame", "frame", "parse_crs", "UNIT_METRES", "ORIGIN_LAT_LIMIT", "scale_error",
           "covering_radius"]

UNIT_METRES = {"km": 1000.0, "m": 1.0}


def scale_error(easting_m: float) -> float:
    """The transverse Mercator's scale error ``k - 1`` at ``easting_m`` from the central
    meridian, to second order on a sphere of radius 6371 km (the number the docs quote)."""
    return easting_m**2 / (2.0 * 6_371_000.0**2)


#: WGS84's smallest radius of curvature (the meridian's, at the equator), metres.
_R_MIN_M = 6_335_439.0


def covering_radius(easting_m: float, r_m: float) -> float:
    """The radius (metres of the frame) of a circle about the frame image of a point at
    ``easting_m`` that holds the image of the ground circle of radius ``r_m`` about it.

    The projection is conformal and stretches lengths by its scale ``k``, which grows away
    from the central meridian, ``k <= cosh(E / R)`` at easting ``E`` (``R`` the ellipsoid's
    smallest radius); a ground path of length ``r_m`` from the centre maps to one no longer
    than ``k_max r_m``, ``k_max`` at the disc's point farthest from the meridian. Without it a
    20 km zone 110 km east of the meridian sat 3 m short of its ground circle, and a path
    certified in the frame crossed the zone on the ground."""
    return float(r_m) * math.cosh((abs(float(easting_m)) + float(r_m)) / _R_MIN_M) * (1.0 + 1e-12)


def parse_crs(text: Any, field: str = "crs") -> Any:
    """A horizontal :class:`pyproj.CRS` from a user string; :class:`GeoError` naming ``field``
    if PROJ does not know it, if it is not horizontal, or if it cannot reach WGS84.

    Horizontal means a 2-D geographic CRS (longitude, latitude) or a projected one: the file
    gives two coordinates per point and its own heights in ``units``, so a vertical CRS (its
    one axis read as east and north), a geocentric, 3-D or compound CRS would give positions
    that look plausible and are wrong. A CRS of another body (``+R=1``) has no transformation
    to WGS84; PROJ would only say so when the first point is converted."""
    pyproj = require("pyproj", f"{field} (a coordinate reference system)")
    try:
        crs = pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError:
        raise GeoError(f"{field}: PROJ does not know the coordinate reference system {text!r}") from None
    base = crs.source_crs if crs.is_bound and crs.source_crs is not None else crs
    two_d_geographic = base.is_geographic and len(base.axis_info) == 2
    if base.is_compound or not (two_d_geographic or base.is_projected):
        raise GeoError(
            f"{field}: {text!r} is a {crs.type_name}, not a horizontal CRS; give a 2-D geographic "
            "(e.g. 'EPSG:4326') or a projected CRS (heights are z in the scenario's units)"
        )
    try:
        pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    except pyproj.exceptions.ProjError as e:
        raise GeoError(f"{field}: PROJ cannot convert {text!r} to WGS84 ({cut(str(e))})") from None
    return crs


#: The latitudes an origin may have: at the poles east and north are undefined.
ORIGIN_LAT_LIMIT = 89.0


def _check_origin(origin: Sequence[float]) -> tuple[float, float, float]:
    if origin is None or len(origin) != 3:
        raise GeoError(f"origin must be (lat_deg, lon_deg, alt_m), got {origin!r}")
    lat, lon, alt = (float(v) for v in origin)
    lim = ORIGIN_LAT_LIMIT
    if not (-lim <= lat <= lim) or not (-180.0 <= lon <= 180.0) or not math.isfinite(alt):
        # A GeoError (a ValueError) so that a scenario file's loader reports it with the file.
        raise GeoError(
            f"origin latitude must lie in [-89, 89] and longitude in [-180, 180], got {origin!r}"
        )
    return lat, lon, alt


class LocalFrame:
    """The transverse Mercator frame centred on ``origin``, lengths in ``units``.

    Attributes:
      origin: ``(lat_deg, lon_deg, alt_m)`` of the local ``(0, 0, 0)``.
      units: ``"km"`` or ``"m"``; ``scale`` metres per unit.
      crs: the frame as a :class:`pyproj.CRS` (metres), for rasterio and shapely data.
    """

    def __init__(self, origin: Sequence[float], units: str = "km") -> None:
        if units not in UNIT_METRES:
            raise ValueError(f"unknown units {units!r}; expected one of {sorted(UNIT_METRES)}")
        pyproj = require("pyproj", "the local metric frame (geographic coordinates)")
        self.origin = _check_origin(origin)
        self.units = units
        self.scale = UNIT_METRES[units]
        lat0, lon0, _ = self.origin
        self.proj4 = (
            f"+proj=tmerc +lat_0={lat0!r} +lon_0={lon0!r} +k_0=1 +x_0=0 +y_0=0 "
            "+datum=WGS84 +units=m +no_defs +type=crs"
        )
        self.crs = pyproj.CRS.from_proj4(self.proj4)
        self._fwd = pyproj.Transformer.from_crs("EPSG:4326", self.crs, always_xy=True)
        self._inv = pyproj.Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)

    def to_local(self, lat_deg: Any, lon_deg: Any, alt_m: Any = 0.0) -> np.ndarray:
        """WGS84 ``(lat, lon, alt_m)`` -> local ``(..., 3)`` in ``units``."""
        lat = np.asarray(lat_deg, np.float64)
        lon = np.asarray(lon_deg, np.float64)
        e, n = _transform(self._fwd, lon, lat)
        up = np.broadcast_to(np.asarray(alt_m, np.float64) - self.origin[2], np.shape(e))
        return np.stack(np.broadcast_arrays(e, n, up), axis=-1) / self.scale

    def to_geodetic(self, points: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Local ``(..., 3)`` in ``units`` -> WGS84 ``(lat_deg, lon_deg, alt_m)``."""
        p = np.asarray(points, np.float64) * self.scale
        if p.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {p.shape}")
        lon, lat = _transform(self._inv, p[..., 0], p[..., 1])
        lon = (np.asarray(lon) + 180.0) % 360.0 - 180.0
        return np.asarray(lat), lon, self.origin[2] + p[..., 2]

    def from_crs(self, crs: Any, xs: Any, ys: Any) -> tuple[np.ndarray, np.ndarray]:
        """Coordinates ``(xs, ys)`` of ``crs`` (in its axis order east/north, i.e. lon/lat
        for geographic CRSs) -> local horizontal ``(x, y)`` in ``units``."""
        pyproj = require("pyproj", "coordinate conversion")
        try:
            t = pyproj.Transformer.from_crs(crs, self.crs, always_xy=True)
        except pyproj.exceptions.ProjError as e:  # e.g. a CRS of another celestial body
            name = getattr(crs, "name", None) or str(crs)  # a pyproj or a rasterio CRS
            raise GeoError(f"PROJ cannot convert from {name!r} to the local frame ({cut(str(e))})") from None
        x, y = _transform(t, np.asarray(xs, np.float64), np.asarray(ys, np.float64))
        return np.asarray(x) / self.scale, np.asarray(y) / self.scale


def _transform(t: Any, a: Any, b: Any) -> tuple[np.ndarray, np.ndarray]:
    """``t.transform(a, b)``; a point PROJ cannot convert is a :class:`GeoError`."""
    import pyproj

    try:
        u, v = t.transform(a, b, errcheck=True)
    except pyproj.exceptions.ProjError as e:
        raise GeoError(f"PROJ cannot convert the coordinates ({e})") from None
    u, v = np.asarray(u), np.asarray(v)
    if not (np.isfinite(u).all() and np.isfinite(v).all()):
        raise GeoError("PROJ cannot convert the coordinates (outside the projection's domain)")
    return u, v


@functools.lru_cache(maxsize=32)
def _frame(origin: tuple[float, float, float], units: str) -> LocalFrame:
    return LocalFrame(origin, units)


def frame(origin: Sequence[float], units: str = "km") -> LocalFrame:
    """The (cached) :class:`LocalFrame` of ``origin`` and ``units``."""
    return _frame(tuple(float(v) for v in origin), str(units))
