"""Scenario files written in geographic (or any PROJ) coordinates, converted at load.

With ``crs = "EPSG:4326"`` (or any CRS PROJ knows) at the top of a scenario file,
``path.start``, ``path.end``, ``bounds.lower`` / ``bounds.upper`` and ``zones[*].x`` /
``.y`` are in that CRS, east first (longitude, latitude for EPSG:4326, whatever the CRS's
official axis order); heights ``z`` and zone radii stay in the scenario's ``units``. They are
converted to the local transverse Mercator frame (:mod:`uavjax.geo.frame`) centred on
``[origin]``, which defaults to the centre of the bounds at altitude 0. The local box is the
smallest axis-aligned box holding the image of the file's box (its edges densified, since
they are curved in the frame).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from uavjax.geo.frame import LocalFrame, frame, parse_crs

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
    """Convert the file's coordinates (in ``crs_text``) to the local frame."""
    crs = parse_crs(crs_text, "crs")
    if origin is None:
        cx, cy = (lower[0] + upper[0]) / 2, (lower[1] + upper[1]) / 2
        import pyproj

        lon, lat = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True).transform(cx, cy)
        if not np.isfinite([lon, lat]).all():
            raise fail("bounds", f"the centre of the bounds ({cx:g}, {cy:g}) has no place on Earth in {crs_text!r}")
        origin = (float(lat), float(lon), 0.0)
    fr = frame(origin, units)

    def pt(v, field):
        x, y = fr.from_crs(crs, [v[0]], [v[1]])
        if not np.isfinite([x[0], y[0]]).all():
            raise fail(field, f"({v[0]:g}, {v[1]:g}) cannot be converted from {crs_text!r} to the local frame")
        return (float(x[0]), float(y[0]), float(v[2]))

    s, e = pt(start, "path.start"), pt(end, "path.end")
    t = np.linspace(0.0, 1.0, 65)
    (x0, y0), (x1, y1) = lower[:2], upper[:2]
    ex = np.r_[x0 + (x1 - x0) * t, np.full(65, x1), x1 - (x1 - x0) * t, np.full(65, x0)]
    ey = np.r_[np.full(65, y0), y0 + (y1 - y0) * t, np.full(65, y1), y1 - (y1 - y0) * t]
    bx, by = fr.from_crs(crs, ex, ey)
    if not (np.isfinite(bx).all() and np.isfinite(by).all()):
        raise fail("bounds", f"the box cannot be converted from {crs_text!r} to the local frame")
    lo = (float(bx.min()), float(by.min()), float(lower[2]))
    hi = (float(bx.max()), float(by.max()), float(upper[2]))
    zl = []
    for i, (zx, zy, zr) in enumerate(zones):
        x, y, _ = pt((zx, zy, 0.0), f"zones[{i}]")
        zl.append((x, y, zr))
    return GeoMission(fr, s, e, lo, hi, zl)
