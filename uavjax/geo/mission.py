"""Scenario files written in geographic (or any PROJ) coordinates, converted at load.

With ``crs = "EPSG:4326"`` (or any CRS PROJ knows) at the top of a scenario file,
``path.start``, ``path.end``, ``bounds.lower`` / ``bounds.upper`` and ``zones[*].x`` /
``.y`` are in that CRS, east first (longitude, latitude for EPSG:4326, whatever the CRS's
official axis order); heights ``z`` and zone radii stay in the scenario's ``units``. They are
converted to the local transverse Mercator frame (:mod:`uavjax.geo.frame`) centred on
``[origin]``, which defaults to the centre of the bounds at altitude 0 (its longitude wrapped
into -180..180, so a box written in continuous longitudes across the antimeridian works). The local box is the
smallest axis-aligned box holding the image of the file's box (its edges densified, since
they are curved in the frame).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from uavjax.geo import GeoError
from uavjax.geo.frame import ORIGIN_LAT_LIMIT, LocalFrame, covering_radius, frame, parse_crs

__all__ = ["GeoMission", "convert"]


class GeoMission:
    """The converted geometry: ``frame``, ``origin``, ``start``, ``end``, ``lower``,
    ``upper`` (local, scenario units) and ``zones`` ``[(x, y, r), ...]``."""

    def __init__(self, frame: LocalFrame, start, end, lower, upper, zones) -> None:
        self.frame = frame
        self.origin = frame.origin
        self.start, self.end = start, end
        self.lower, self.upper = lower, upper
        self.zones = zones


def convert(
    crs_text: str, origin: tuple | None, start, end, lower, upper, zones, units: str,
    fail: Callable[[str, str], Exception],
) -> GeoMission:
    """Convert the file's coordinates (in ``crs_text``) to the local frame.

    Every problem is ``fail(field, what)`` (or a :class:`~uavjax.geo.GeoError` naming
    ``crs``): a CRS that is not horizontal or cannot reach WGS84, a latitude beyond +-90 in a
    geographic CRS, a default origin too near a pole, a point PROJ cannot convert."""
    crs = parse_crs(crs_text, "crs")
    if crs.is_geographic:
        _check_latitudes(start, end, lower, upper, zones, fail)
    if origin is None:
        origin = _default_origin(crs, crs_text, lower, upper, fail)
    fr = frame(origin, units)

    def to_local(xs, ys, field, what):
        try:
            x, y = fr.from_crs(crs, xs, ys)
        except GeoError as e:
            raise fail(field, f"{what} cannot be converted from crs {crs_text!r} to the local frame ({e})") from None
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise fail(field, f"{what} cannot be converted from crs {crs_text!r} to the local frame")
        return x, y

    def pt(v, field):
        x, y = to_local([v[0]], [v[1]], field, f"({v[0]:g}, {v[1]:g})")
        return (float(x[0]), float(y[0]), float(v[2]))

    s, e = pt(start, "path.start"), pt(end, "path.end")
    t = np.linspace(0.0, 1.0, 65)
    (x0, y0), (x1, y1) = lower[:2], upper[:2]
    ex = np.r_[x0 + (x1 - x0) * t, np.full(65, x1), x1 - (x1 - x0) * t, np.full(65, x0)]
    ey = np.r_[np.full(65, y0), y0 + (y1 - y0) * t, np.full(65, y1), y1 - (y1 - y0) * t]
    bx, by = to_local(ex, ey, "bounds", "the box")
    lo = (float(bx.min()), float(by.min()), float(lower[2]))
    hi = (float(bx.max()), float(by.max()), float(upper[2]))
    zl = []
    for i, (zx, zy, zr) in enumerate(zones):
        x, y, _ = pt((zx, zy, 0.0), f"zones[{i}]")
        # r is a ground distance; the frame stretches it away from its central meridian
        zl.append((x, y, covering_radius(x * fr.scale, zr * fr.scale) / fr.scale))
    return GeoMission(fr, s, e, lo, hi, zl)


def _check_latitudes(start, end, lower, upper, zones, fail) -> None:
    """In a geographic CRS the second coordinate is a latitude: beyond +-90 it is no place
    (PROJ would refuse it later, in a message naming no field)."""
    named = [("path.start[1]", start[1]), ("path.end[1]", end[1]),
             ("bounds.lower[1]", lower[1]), ("bounds.upper[1]", upper[1])]
    named += [(f"zones[{i}].y", z[1]) for i, z in enumerate(zones)]
    for field, lat in named:
        if not -90.0 <= lat <= 90.0:
            raise fail(field, f"latitude {lat:g} is outside -90..90 (the crs is geographic: [lon, lat, z])")


def _default_origin(crs, crs_text: str, lower, upper, fail) -> tuple[float, float, float]:
    """The middle of the box, in WGS84, at altitude 0: where the frame's distortion is least."""
    import pyproj

    cx, cy = (lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2
    try:
        lon, lat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(cx, cy, errcheck=True)
    except pyproj.exceptions.ProjError:
        lon = lat = float("nan")
    if not np.isfinite([lon, lat]).all():
        raise fail("bounds", f"the centre of the bounds ({cx:g}, {cy:g}) has no place on Earth in crs {crs_text!r}")
    # A box written across the antimeridian in continuous longitudes (179.8 .. 180.2) has its
    # middle at 180.0 or beyond: the same meridian as its wrapped value, which the frame takes.
    lon = (float(lon) + 180.0) % 360.0 - 180.0
    if not -ORIGIN_LAT_LIMIT <= lat <= ORIGIN_LAT_LIMIT:
        raise fail("bounds", (
            f"with no [origin], the origin defaults to the middle of the box, which lies at latitude "
            f"{lat:.6g} (crs {crs_text!r}), outside -{ORIGIN_LAT_LIMIT:g}..{ORIGIN_LAT_LIMIT:g} where "
            "east and north are defined; give an [origin] (lat, lon) within that range near the box"))
    return (float(lat), lon, 0.0)
