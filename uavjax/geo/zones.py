"""No-fly zones from GeoJSON (RFC 7946), validated with shapely, converted to the local frame.

A ``zones_file`` is a FeatureCollection (or a single Feature) in WGS84 longitude/latitude (an
old-style ``"crs"`` member naming another CRS is honoured). Each feature is one of:

* ``Point`` with a ``radius_m`` property (metres, > 0): a circle, as the scenario's
  ``zones`` table gives them;
* ``Polygon``: its exterior ring (holes are refused: a zone with an allowed island inside is
  not a no-fly zone this model represents); each vertex is converted to the local frame and
  the edges between them are straight there;
* ``MultiPolygon``: one polygon zone per part.

Every polygon must be valid (shapely's ``is_valid``: no self-intersection, at least three
distinct vertices); an invalid one is refused with shapely's reason and where it lies.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any

import numpy as np

from uavjax.geo import GeoError, require
from uavjax.geo.frame import LocalFrame, parse_crs

__all__ = ["ZoneSet", "load_zones", "point_in_polygon"]


def point_in_polygon(x: float, y: float, poly: np.ndarray) -> bool:
    """Crossing-number test: is ``(x, y)`` inside the ring ``poly`` ``(n, 2)`` (or on it)?"""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(((x - a[:, 0]) * ab[:, 0] + (y - a[:, 1]) * ab[:, 1]) / np.maximum((ab**2).sum(1), 1e-300), 0, 1)
    if np.min(np.hypot(a[:, 0] + t * ab[:, 0] - x, a[:, 1] + t * ab[:, 1] - y)) == 0.0:
        return True
    cross = (a[:, 1] > y) != (b[:, 1] > y)
    xs = a[:, 0] + (y - a[:, 1]) * ab[:, 0] / np.where(ab[:, 1] == 0, 1.0, ab[:, 1])
    return bool(np.sum(cross & (x < xs)) % 2)


class ZoneSet:
    """Zones read from a file: ``circles`` ``[(x, y, r), ...]`` and ``polygons`` (a list of
    ``(n, 2)`` float64 arrays, counter-clockwise, not closed), local frame, scenario units;
    ``names`` of the polygons (the feature's ``name`` property or ``feature <i>``)."""

    def __init__(self, circles: list, polygons: list, names: list) -> None:
        self.circles, self.polygons, self.names = circles, polygons, names


def _ring_ccw(ring: np.ndarray) -> np.ndarray:
    """Drop the closing vertex; orient counter-clockwise (positive shoelace area)."""
    r = ring[:-1] if np.array_equal(ring[0], ring[-1]) else ring
    area = 0.5 * np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1])
    return r if area > 0 else r[::-1]


def load_zones(path: Any, frame: LocalFrame, fail: Callable[[str, str], Exception]) -> ZoneSet:
    """Read ``path`` (GeoJSON) into a :class:`ZoneSet` in ``frame``'s coordinates."""
    shapely = require("shapely", "zones_file (GeoJSON no-fly zones)")
    from shapely.geometry import shape
    from shapely.validation import explain_validity

    try:
        with open(path, encoding="utf-8") as fh:
            doc = json.load(fh)
    except (OSError, json.JSONDecodeError) as e:
        raise fail("zones_file", f"cannot read {str(path)!r} as GeoJSON ({e})") from None
    crs = "EPSG:4326"
    if isinstance(doc, dict) and isinstance(doc.get("crs"), dict):
        crs = doc["crs"].get("properties", {}).get("name", crs)
    try:
        src_crs = parse_crs(crs, f"zones_file {str(path)!r} crs")
    except GeoError as e:
        raise fail("zones_file", str(e)) from None
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        feats = [doc]
    elif isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        feats = doc.get("features", [])
    else:
        raise fail("zones_file", f"{str(path)!r} is not a GeoJSON Feature or FeatureCollection")
    circles, polys, names = [], [], []
    for i, ft in enumerate(feats):
        props = (ft.get("properties") or {}) if isinstance(ft, dict) else {}
        label = f"feature {i}" + (f" ({props['name']!r})" if "name" in props else "")
        where = f"zones_file {str(path)!r} {label}"
        try:
            geom = shape(ft["geometry"])
        except Exception as e:  # noqa: BLE001 - any malformed geometry, reported in one line
            raise fail("zones_file", f"{where}: malformed geometry ({e})") from None
        if geom.geom_type == "Point":
            r = props.get("radius_m")
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not r > 0:
                raise fail("zones_file", f"{where}: a Point zone needs a property radius_m > 0 (metres), got {r!r}")
            x, y = frame.from_crs(src_crs, [geom.x], [geom.y])
            circles.append((float(x[0]), float(y[0]), float(r) / frame.scale))
            continue
        if geom.geom_type not in ("Polygon", "MultiPolygon"):
            raise fail("zones_file", f"{where}: geometry {geom.geom_type} is not a zone (Point with radius_m, Polygon or MultiPolygon)")
        if not geom.is_valid:
            raise fail("zones_file", f"{where}: invalid polygon: {explain_validity(geom)}")
        parts = list(geom.geoms) if geom.geom_type == "MultiPolygon" else [geom]
        for k, part in enumerate(parts):
            if len(part.interiors):
                raise fail("zones_file", f"{where}: polygon with a hole; give the zone without holes")
            ring = np.asarray(part.exterior.coords, np.float64)[:, :2]
            x, y = frame.from_crs(src_crs, ring[:, 0], ring[:, 1])
            polys.append(_ring_ccw(np.c_[x, y]))
            names.append(label + (f" part {k}" if len(parts) > 1 else ""))
    del shapely
    return ZoneSet(circles, polys, names)
