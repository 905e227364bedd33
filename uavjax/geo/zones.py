"""No-fly zones from GeoJSON (RFC 7946), validated with shapely, converted to the local frame.

A ``zones_file`` is a FeatureCollection (or a single Feature) in WGS84 longitude/latitude (an
old-style ``"crs"`` member naming another CRS is honoured). Each feature is one of:

* ``Point`` with a ``radius_m`` property (metres, in (0, 1e9]): a circle, as the scenario's
  ``zones`` table gives them;
* ``Polygon``: its exterior ring (holes are refused: a zone with an allowed island inside is
  not a no-fly zone this model represents). Its edges are straight in the file's coordinates
  (longitude/latitude), which are curves in the local frame (a 134 km edge along a parallel
  at 36.6 deg bows 262 m off its chord), so each edge is densified in those coordinates until
  the local ring is within :data:`CHORD_TOLERANCE_M` of the true edge;
* ``MultiPolygon``: one polygon zone per part.

Every polygon must be valid (shapely's ``is_valid``: no self-intersection, at least three
distinct vertices); an invalid one is refused with shapely's reason and where it lies.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from typing import Any

import numpy as np

from uavjax.geo import GeoError, cut, require
from uavjax.geo.frame import LocalFrame, covering_radius, parse_crs

__all__ = ["ZoneSet", "load_zones", "point_in_polygon", "densify", "CHORD_TOLERANCE_M", "MAX_ADDED_VERTICES",
           "ZONE_GROWTH_M"]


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

    def __init__(self, circles: list, polygons: list, names: list, circle_names: list,
                 polygon_names: list, circle_labels: list | None = None) -> None:
        self.circles, self.polygons, self.names = circles, polygons, names
        # what the exports call them: the feature's name property ("" without one)
        self.circle_names, self.polygon_names = circle_names, polygon_names
        self.circle_labels = circle_labels if circle_labels is not None else ["a Point zone"] * len(circles)

    def reaching(self, lower: Any, upper: Any) -> tuple[ZoneSet, list[tuple[float, str]]]:
        """The zones whose bounding box comes within a margin of the box ``lower..upper``
        (x, y), and for the others ``(distance, label)``, the gap between the two boxes. A
        zone outside the box cannot meet a path, whose waypoints (and so segments) stay in
        it; the margin (a thousandth of the box's largest side, plus 1e-5 of its largest
        coordinate) is far above the excess ``certify`` lets a waypoint have over the box."""
        lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
        margin = 1e-3 * float(np.max(hi - lo)) + 1e-5 * float(np.max(np.abs(np.r_[lo, hi])))

        def gap(x0, y0, x1, y1):
            dx = max(lo[0] - x1, x0 - hi[0], 0.0)
            dy = max(lo[1] - y1, y0 - hi[1], 0.0)
            d = math.hypot(dx, dy)
            return d if d > margin else 0.0

        far, keep_c, keep_p = [], [], []
        for i, (cx, cy, r) in enumerate(self.circles):
            d = gap(cx - r, cy - r, cx + r, cy + r)
            if d == 0.0:
                keep_c.append(i)
            else:
                far.append((d, self.circle_labels[i]))
        for i, ring in enumerate(self.polygons):
            d = gap(*ring.min(axis=0), *ring.max(axis=0))
            if d == 0.0:
                keep_p.append(i)
            else:
                far.append((d, self.names[i]))
        kept = ZoneSet([self.circles[i] for i in keep_c], [self.polygons[i] for i in keep_p],
                       [self.names[i] for i in keep_p], [self.circle_names[i] for i in keep_c],
                       [self.polygon_names[i] for i in keep_p],
                       [self.circle_labels[i] for i in keep_c])
        return kept, far


#: Largest distance (metres) between a zone's true edge and the ring the model is given. 0.5 m
#: is below what a GNSS fix, a published boundary or the autopilot's tracking resolves, and
#: keeps the number of vertices low: the model's cost grows with them.
CHORD_TOLERANCE_M = 0.5
#: Most vertices densification may add to one ring; a ring that needs more is refused.
MAX_ADDED_VERTICES = 1000
#: How far (metres) each polygon zone is grown outwards once densified: between two of its
#: vertices the true edge may bulge up to CHORD_TOLERANCE_M outside the chord, and the ring is
#: then stored in float32 (a few mm at 100 km from the origin, 3 cm at 1000 km). Grown by
#: this much, the model's zone holds the whole true zone, so a path clear of it is clear of
#: the zone the file describes.
ZONE_GROWTH_M = CHORD_TOLERANCE_M + 0.05


def _grown(ring: np.ndarray, d: float) -> np.ndarray:
    """The closed ring ``ring`` offset outwards by ``d`` (its edges moved out in parallel,
    corners mitred: a convex corner stays one vertex, so the ring keeps its size)."""
    Polygon = require("shapely.geometry", "growing a polygon zone").Polygon

    grown = Polygon(ring).buffer(d, join_style="mitre", mitre_limit=10.0)
    return np.asarray(grown.exterior.coords, np.float64)


def _ring_ccw(ring: np.ndarray) -> np.ndarray:
    """Drop the closing vertex; orient counter-clockwise (positive shoelace area)."""
    r = ring[:-1] if np.array_equal(ring[0], ring[-1]) else ring
    area = 0.5 * np.sum(r[:, 0] * np.roll(r[:, 1], -1) - np.roll(r[:, 0], -1) * r[:, 1])
    return r if area > 0 else r[::-1]


class _TooManyVertices(Exception):
    pass


def _chord_gap(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points ``p`` to the segments ``a -> b`` (rows paired)."""
    ab = b - a
    t = np.clip(((p - a) * ab).sum(-1) / np.maximum((ab**2).sum(-1), 1e-300), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - p).T)


def densify(ring: np.ndarray, project: Callable, tol: float, max_added: int) -> np.ndarray:
    """The closed ring ``ring`` ``(n + 1, 2)`` of source coordinates, its edges straight in
    those coordinates (RFC 7946: straight in longitude/latitude), as a ring of the local
    frame whose straight edges stay within ``tol`` of the projected true edges.

    ``project(xs, ys) -> (x, y)`` maps source coordinates to the local frame in metres. Each
    edge is cut into ``k`` equal parts (in source coordinates); the projected points at 1/4,
    1/2 and 3/4 of every part must lie within ``tol`` of that part's chord, else ``k`` grows
    (a chord's error falls as ``1 / k^2``) and the test repeats. Three points, not only the
    midpoint, so that an edge whose image bends both ways is not passed by a straight middle.
    Raises :class:`_TooManyVertices` before projecting more than ``max_added`` new vertices.
    Returns the closed local ring (metres), the file's vertices among its vertices."""
    a, b = ring[:-1], ring[1:]
    k = np.ones(len(a), np.int64)
    for _ in range(64):
        if int(k.sum()) - len(a) > max_added:
            raise _TooManyVertices(int(k.sum()) - len(a))
        edge = np.repeat(np.arange(len(a)), k)
        j = np.concatenate([np.arange(n) for n in k])
        # Fractions along each edge: each part's start, then its 1/4, 1/2, 3/4 points.
        f = (j[:, None] + np.array([0.0, 0.25, 0.5, 0.75])) / k[edge][:, None]
        src = a[edge][:, None] + f[..., None] * (b - a)[edge][:, None]
        x, y = project(src[..., 0].ravel(), src[..., 1].ravel())
        q = np.stack([x, y], -1).reshape(len(edge), 4, 2)
        ends = np.concatenate([q[:, 0], q[:1, 0]])  # each part's start, then the ring's first
        gap = np.max([_chord_gap(q[:, m], ends[:-1], ends[1:]) for m in (1, 2, 3)], axis=0)
        worst = np.zeros(len(a))
        np.maximum.at(worst, edge, gap)
        bad = worst > tol
        if not bad.any():
            return ends
        grow = np.ceil(k * np.sqrt(worst / tol) * 1.05).astype(np.int64)
        k = np.where(bad, np.maximum(2 * k, grow), k)
    raise _TooManyVertices(int(k.sum()) - len(a))  # pragma: no cover - k doubles each pass


def _quote(value: Any) -> str:
    return cut(repr(value), 60)


def _read_json(path: Any, fail: Callable[[str, str], Exception]) -> Any:
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise fail("zones_file", f"cannot read {str(path)!r} ({e.strerror or e})") from None
    try:
        # RFC 7946 forbids a byte-order mark, but readers "MAY ignore" one: Windows tools write it
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:  # RFC 7946 (section 11) requires UTF-8
        raise fail("zones_file", f"{str(path)!r} is not UTF-8 text (byte 0x{raw[e.start]:02x} at offset "
                                 f"{e.start}); GeoJSON must be UTF-8 (RFC 7946)") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise fail("zones_file", f"cannot read {str(path)!r} as GeoJSON ({e})") from None


def _source_crs(doc: Any, path: Any, fail: Callable[[str, str], Exception]) -> Any:
    """RFC 7946 has no ``crs`` member (WGS84 lon/lat); the 2008 form ``{"type": "name",
    "properties": {"name": "<CRS>"}}`` is honoured. Any other ``crs`` is refused rather than
    ignored: coordinates in another CRS read as lon/lat would put the zones elsewhere."""
    crs = "EPSG:4326"
    if isinstance(doc, dict) and "crs" in doc and doc["crs"] is not None:
        c = doc["crs"]
        props = c.get("properties") if isinstance(c, dict) else None
        name = props.get("name") if isinstance(props, dict) else None
        if not isinstance(name, str):
            raise fail("zones_file", f"{str(path)!r}: member crs must be {{\"type\": \"name\", \"properties\": "
                                     f"{{\"name\": \"<CRS>\"}}}} (or absent: WGS84 lon/lat), got {_quote(c)}")
        crs = name
    try:
        return parse_crs(crs, f"zones_file {str(path)!r} crs")
    except GeoError as e:
        raise fail("zones_file", str(e)) from None


def _features(doc: Any, path: Any, fail: Callable[[str, str], Exception]) -> list:
    """The features of a GeoJSON Feature or FeatureCollection."""
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        return [doc]
    if isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise fail("zones_file", f"{str(path)!r}: features must be an array of Features, got {_quote(feats)}")
        return feats
    raise fail("zones_file", f"{str(path)!r} is not a GeoJSON Feature or FeatureCollection")


def _local_ring(ring: np.ndarray, project: Callable, geographic: bool, where: str,
                fail: Callable[[str, str], Exception]) -> np.ndarray:
    """The closed ring ``ring`` of the file's coordinates, densified (:func:`densify`), in
    the local frame (metres)."""
    if geographic:
        jump = np.abs(np.diff(ring[:, 0]))
        if (jump > 180.0).any():
            e = int(np.argmax(jump > 180.0))
            raise fail("zones_file", (
                f"{where}: the edge from longitude {ring[e, 0]:g} to {ring[e + 1, 0]:g} spans more "
                "than 180 degrees; GeoJSON edges are straight in lon/lat, so it goes the long way "
                "round: write continuous longitudes (e.g. 180.2 for -179.8)"))
    try:
        return densify(ring, project, CHORD_TOLERANCE_M, MAX_ADDED_VERTICES)
    except _TooManyVertices as e:
        raise fail("zones_file", (
            f"{where}: following its edges within {CHORD_TOLERANCE_M:g} m in the local frame "
            f"needs more than {MAX_ADDED_VERTICES} added vertices ({e} at the last try): the zone "
            "is too large or too far from the origin for the local frame; clip it to the "
            "mission area or split it")) from None


def load_zones(path: Any, frame: LocalFrame, fail: Callable[[str, str], Exception]) -> ZoneSet:
    """Read ``path`` (GeoJSON) into a :class:`ZoneSet` in ``frame``'s coordinates.

    Polygon edges are straight in the file's coordinates (RFC 7946), so each ring is
    densified (:func:`densify`) until the local ring is within :data:`CHORD_TOLERANCE_M` of
    the true edges; every problem is one ``fail("zones_file", ...)`` naming the file and the
    feature."""
    shapely = require("shapely", "zones_file (GeoJSON no-fly zones)")
    from shapely.geometry import Polygon, shape
    from shapely.validation import explain_validity

    doc = _read_json(path, fail)
    src_crs = _source_crs(doc, path, fail)
    feats = _features(doc, path, fail)
    geographic = bool(src_crs.is_geographic)
    circles, polys, names, circle_names, polygon_names, circle_labels = [], [], [], [], [], []
    for i, ft in enumerate(feats):
        if not isinstance(ft, dict):
            raise fail("zones_file", f"zones_file {str(path)!r} feature {i}: not a GeoJSON Feature object, got {_quote(ft)}")
        props = ft.get("properties")
        props = {} if props is None else props
        if not isinstance(props, dict):
            raise fail("zones_file", f"zones_file {str(path)!r} feature {i}: properties must be an object or null, got {_quote(props)}")
        label = f"feature {i}" + (f" ({_quote(props['name'])})" if "name" in props else "")
        shown = props["name"] if isinstance(props.get("name"), str) and props["name"].strip() else ""
        where = f"zones_file {str(path)!r} {label}"
        if ft.get("geometry") is None:
            raise fail("zones_file", f"{where}: no geometry (null or missing)")
        try:
            geom = shape(ft["geometry"])
        except Exception as e:  # noqa: BLE001 - any malformed geometry, reported in one line
            raise fail("zones_file", f"{where}: malformed geometry ({e})") from None
        if geom.is_empty:
            # RFC 7946 lets a reader take empty coordinates as a null geometry; a no-fly zone
            # with no place is more likely a broken export than an intended nothing.
            raise fail("zones_file", f"{where}: empty {geom.geom_type} (no coordinates)")
        coords = shapely.get_coordinates(geom)
        if geographic and not (np.abs(coords[:, 1]) <= 90.0).all():
            bad = coords[np.argmax(~(np.abs(coords[:, 1]) <= 90.0)), 1]
            raise fail("zones_file", f"{where}: latitude {bad:g} is outside -90..90 (positions are [lon, lat])")

        def project(xs, ys, where=where):
            try:
                x, y = frame.from_crs(src_crs, xs, ys)
            except GeoError as e:
                raise fail("zones_file", f"{where}: {e}") from None
            return x * frame.scale, y * frame.scale

        if geom.geom_type == "Point":
            r = props.get("radius_m")
            # Compared, not converted: NaN, infinity and a 400-digit integer all fail it.
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 < r <= 1e9:
                raise fail("zones_file", f"{where}: a Point zone needs a property radius_m in (0, 1e9] (metres), got {_quote(r)}")
            x, y = project([geom.x], [geom.y])  # metres of the frame
            circles.append((float(x[0]) / frame.scale, float(y[0]) / frame.scale,
                            covering_radius(float(x[0]), float(r)) / frame.scale))
            circle_names.append(shown)
            circle_labels.append(label)
            continue
        if geom.geom_type not in ("Polygon", "MultiPolygon"):
            raise fail("zones_file", f"{where}: geometry {geom.geom_type} is not a zone (Point with radius_m, Polygon or MultiPolygon)")
        if not geom.is_valid:
            raise fail("zones_file", f"{where}: invalid polygon: {explain_validity(geom)}")
        parts = list(geom.geoms) if geom.geom_type == "MultiPolygon" else [geom]
        for k, part in enumerate(parts):
            pwhere = where + (f" part {k}" if len(parts) > 1 else "")
            if len(part.interiors):
                raise fail("zones_file", f"{pwhere}: polygon with a hole; give the zone without holes")
            ring = np.asarray(part.exterior.coords, np.float64)[:, :2]
            local = _local_ring(ring, project, geographic, pwhere, fail) / frame.scale
            if not Polygon(local).is_valid:
                raise fail("zones_file", f"{pwhere}: invalid polygon in the local frame: "
                                         f"{explain_validity(Polygon(local))}")
            polys.append(_ring_ccw(_grown(local, ZONE_GROWTH_M / frame.scale)))
            names.append(label + (f" part {k}" if len(parts) > 1 else ""))
            polygon_names.append(shown + (f" part {k}" if shown and len(parts) > 1 else ""))
    return ZoneSet(circles, polys, names, circle_names, polygon_names, circle_labels)
