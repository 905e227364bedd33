"""Waypoint export: GeoJSON, QGroundControl ``.plan`` and MAVLink ``QGC WPL 110`` files.

A path lives in the scenario's local frame: ``x`` east, ``y`` north, ``z`` up, in the
scenario's ``units`` (km for the paper's maps), with the local origin ``(0, 0, 0)`` at the
scenario's geographic ``origin = (lat_deg, lon_deg, alt_m)``. :func:`local_to_geodetic` maps
it to WGS84 latitude, longitude and altitude above mean sea level with PROJ (pyproj, the
optional ``geo`` extra): the local frame is a transverse Mercator centred on the origin
(:mod:`uavjax.geo.frame`); ``docs/export.md`` states its distortion.

Safety: :func:`export` runs :func:`uavjax.problem.certify` first and refuses
(:class:`ExportRefused`) a path that certification rejects, naming the failing limits, unless
``force=True``; a forced file then carries the reason in a warning field (GeoJSON property
``"warning"``, ``.plan`` top-level key ``"uavjax_warning"``, and for ``.waypoints``, a format
that has no comment syntax, a sidecar ``<stem>.waypoints.warning.txt``). Every file is written
atomically (a temporary file in the same folder, then ``os.replace``), so a crash leaves
either the old file or the new one, never half of one.

Altitudes are exported as AMSL (MAVLink ``MAV_FRAME_GLOBAL`` = 0, QGroundControl
``AltitudeMode`` 2 "absolute"): the model's ``z`` and its terrain heights are both heights
above the scenario's datum, so ``alt = origin_alt + z`` is the faithful mapping; a
relative-to-home frame would make every altitude depend on where the vehicle is armed.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from uavjax.engine.inputs import is_real_number
from uavjax.provenance import atomic_write_bytes

__all__ = [
    "ExportRefused",
    "DEFAULT_ORIGIN",
    "FORMATS",
    "local_to_geodetic",
    "geodetic_to_local",
    "export_geojson",
    "export_plan",
    "export_waypoints",
    "export",
]

# Placeholder origin for a scenario without one (the paper's maps have no place on Earth).
# Exports with it carry a warning: the positions are real numbers, but not a real place.
DEFAULT_ORIGIN = (0.0, 0.0, 0.0)

FORMATS = ("geojson", "plan", "waypoints")

_UNIT_METRES = {"km": 1000.0, "m": 1.0}

# MAVLink enums used here.
MAV_CMD_NAV_WAYPOINT = 16
MAV_FRAME_GLOBAL = 0  # lat/lon WGS84, altitude AMSL
QGC_ALTITUDE_MODE_ABSOLUTE = 2  # QGroundControlQmlGlobal::AltitudeModeAbsolute
MAV_AUTOPILOT_PX4 = 12
MAV_TYPE_FIXED_WING = 1


class ExportRefused(ValueError):
    """Certification rejected the path; the message names the failing limits."""


# --------------------------------------------------------------------------- conversion


def _unit_metres(units: str) -> float:
    try:
        return _UNIT_METRES[units]
    except KeyError:
        raise ValueError(f"unknown units {units!r}; expected one of {sorted(_UNIT_METRES)}") from None


def local_to_geodetic(
    points: Any, origin: Sequence[float], units: str = "km"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local ``(x east, y north, z up)`` -> WGS84 ``(lat_deg, lon_deg, alt_m)``, by PROJ.

    The local frame is the scenario's transverse Mercator centred on ``origin``
    (:class:`uavjax.geo.frame.LocalFrame`; its distortion is stated there and in
    ``docs/export.md``); ``alt = origin_alt + z`` in metres.

    Args:
      points: ``(K, 3)`` (or ``(3,)``) local coordinates in ``units``.
      origin: ``(lat_deg, lon_deg, alt_m)`` of the local ``(0, 0, 0)``.
      units: ``"km"`` or ``"m"``.

    Returns:
      ``(lat_deg, lon_deg, alt_m)``, float64 arrays of shape ``(K,)`` (or scalars' shape).
    """
    from uavjax.geo.frame import frame

    _unit_metres(units)
    return frame(origin, units).to_geodetic(points)


def geodetic_to_local(
    lat_deg: Any, lon_deg: Any, alt_m: Any, origin: Sequence[float], units: str = "km"
) -> np.ndarray:
    """Inverse of :func:`local_to_geodetic`: ``(..., 3)`` local ``(x, y, z)`` in ``units``."""
    from uavjax.geo.frame import frame

    _unit_metres(units)
    return frame(origin, units).to_local(lat_deg, lon_deg, alt_m)


# --------------------------------------------------------------------------- helpers


def _atomic_write(filename: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) through the package's one atomic writer."""
    atomic_write_bytes(filename, text.encode("utf-8"))


def _origin_of(scenario: Any, origin: Sequence[float] | None) -> tuple[tuple[float, ...], str | None]:
    """The origin to use and, when it is the placeholder or the scenario is placed only
    approximately on the Earth, the warning to attach."""
    # the approximation is in the map's own x and y, so it holds whatever origin is given
    placement = getattr(scenario, "placement_warning", "") or None
    if origin is not None:
        return tuple(float(v) for v in origin), placement
    if getattr(scenario, "origin", None) is not None:
        return tuple(float(v) for v in scenario.origin), placement
    return DEFAULT_ORIGIN, (
        f"scenario {getattr(scenario, 'name', '?')!r} has no geographic origin; positions are "
        f"relative to the placeholder origin (lat, lon, alt) = {DEFAULT_ORIGIN} and do not "
        "describe a real place: do not fly this file"
    )


def _join_warnings(*warnings: str | None) -> str | None:
    parts = [w for w in warnings if w]
    return "; ".join(parts) if parts else None


def _path_array(path_xyz: Any) -> np.ndarray:
    p = np.asarray(path_xyz, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise ValueError(f"path must have shape (N_w, 3) with N_w >= 2, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("path has non-finite coordinates")
    return p


def _zones(scenario: Any) -> tuple[np.ndarray, np.ndarray]:
    xy = np.asarray(scenario.zones_xy, np.float64).reshape(-1, 2)
    r = np.asarray(scenario.zones_r, np.float64).reshape(-1)
    return xy, r


def _polygons(scenario: Any) -> list[np.ndarray]:
    """The scenario's polygon zones as counter-clockwise local rings (none if it has none)."""
    xy = getattr(scenario, "poly_xy", None)
    if xy is None or np.asarray(xy).shape[0] == 0:
        return []
    from uavjax.polygons import unpack

    return unpack(np.asarray(xy), np.asarray(scenario.poly_n))


def _circle_ring(cx: float, cy: float, r: float, n: int) -> np.ndarray:
    """Closed counter-clockwise ring of ``n`` vertices (``n + 1`` positions) in the plane,
    circumscribing the circle (vertices at ``r / cos(pi / n)``): the polygon holds the whole
    zone, so a reader that takes it for the zone errs on the safe side."""
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    rr = r / np.cos(np.pi / n)
    ring = np.stack([cx + rr * np.cos(t), cy + rr * np.sin(t)], axis=-1)
    return np.concatenate([ring, ring[:1]], axis=0)


# --------------------------------------------------------------------------- writers


# --------------------------------------------------------------------------- antimeridian
#
# Positions come out of the frame with longitudes in -180..180, so a path or zone that crosses
# the antimeridian jumps from 179.99 to -179.99, and a reader draws a line round the world.
# RFC 7946 section 3.1.9: such a geometry SHOULD be cut in two at the antimeridian, so that
# neither part crosses it. Continuous longitudes (180.01) would keep one part, but the RFC
# names cutting as the interoperable form and readers that assume -180..180 (databases,
# validators, geodesic tools) read every cut part right. Geometries that do not cross are
# written exactly as before.


def _sheet(u: np.ndarray) -> np.ndarray:
    """Which copy of the -180..180 strip a continuous longitude lies in (180 starts copy 1)."""
    return np.floor((np.asarray(u) + 180.0) / 360.0).astype(np.int64)


def _split_line(lon, lat, alt) -> list[list[list[float]]]:
    """A path's ``[lon, lat, alt]`` positions, cut where it crosses the antimeridian: one list
    of positions per part, longitudes in -180..180. The cut points are interpolated linearly
    in longitude and latitude, the straight line GeoJSON draws between the two waypoints."""
    u = np.unwrap(np.asarray(lon, np.float64), period=360.0)
    lat, alt = np.asarray(lat, np.float64), np.asarray(alt, np.float64)
    w = _sheet(u)
    parts, cur = [], [[float(u[0] - 360 * w[0]), float(lat[0]), float(alt[0])]]
    for i in range(1, len(u)):
        cut = False
        for b in range(min(w[i - 1], w[i]) + 1, max(w[i - 1], w[i]) + 1):
            cut = True
            x = -180.0 + 360.0 * b  # the antimeridian between sheet b - 1 and sheet b
            t = (x - u[i - 1]) / (u[i] - u[i - 1])
            la, al = lat[i - 1] + t * (lat[i] - lat[i - 1]), alt[i - 1] + t * (alt[i] - alt[i - 1])
            east = w[i] > w[i - 1]
            cur.append([180.0 if east else -180.0, float(la), float(al)])
            parts.append(cur)
            cur = [[-180.0 if east else 180.0, float(la), float(al)]]
        pos = [float(u[i] - 360 * w[i]), float(lat[i]), float(alt[i])]
        if not (cut and pos == cur[-1]):  # a waypoint on the antimeridian is its own cut point
            cur.append(pos)
    parts.append(cur)
    return [q for q in parts if len(q) >= 2]


def _split_ring(rlon, rlat) -> list[np.ndarray]:
    """A closed ring's parts, cut at the antimeridian: closed counter-clockwise ``(n, 2)``
    rings of ``[lon, lat]``, longitudes in -180..180 (the ring itself when it does not cross)."""
    u = np.unwrap(np.asarray(rlon, np.float64), period=360.0)
    lat = np.asarray(rlat, np.float64)
    if abs(u[-1] - u[0]) > 180.0:  # closed in lon/lat, yet it went once round: a pole inside
        raise ValueError(f"a no-fly zone encloses the {'north' if lat.mean() > 0 else 'south'} pole, "
                         "which a latitude/longitude polygon cannot describe")
    w = _sheet(u)
    if (w == w[0]).all():
        return [np.c_[u - 360.0 * w[0], lat]]
    from shapely.geometry import Polygon, box
    from shapely.geometry.polygon import orient

    poly = Polygon(np.c_[u, lat])
    out = []
    for k in range(int(w.min()), int(w.max()) + 1):
        piece = poly.intersection(box(-180.0 + 360.0 * k, -90.0, 180.0 + 360.0 * k, 90.0))
        for g in getattr(piece, "geoms", [piece]):
            if g.geom_type == "Polygon" and g.area > 0:
                out.append(np.asarray(orient(g, 1.0).exterior.coords) - [360.0 * k, 0.0])
    return out


def _zone_parts(ring, org, units: str) -> list[np.ndarray]:
    """A local zone ring (closed or not) as closed counter-clockwise ``[lon, lat]`` rings,
    cut at the antimeridian (:func:`_split_ring`)."""
    ring = np.asarray(ring, np.float64)
    if not np.array_equal(ring[0], ring[-1]):
        ring = np.concatenate([ring, ring[:1]], axis=0)
    rlat, rlon, _ = local_to_geodetic(np.c_[ring, np.zeros(len(ring))], org, units)
    return _split_ring(rlon, rlat)


def _polygon_feature(parts: list[np.ndarray], properties: dict) -> dict:
    """A GeoJSON ``Polygon`` feature from a zone's parts (:func:`_zone_parts`; a
    ``MultiPolygon`` when it crosses the antimeridian)."""
    rings = [[[[float(a), float(b)] for a, b in r]] for r in parts]
    geometry = ({"type": "Polygon", "coordinates": rings[0]} if len(rings) == 1
                else {"type": "MultiPolygon", "coordinates": rings})
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _geojson_zones(scenario: Any, org, circle_vertices: int) -> list[dict]:
    """The no-fly circles (as circumscribing ``circle_vertices``-gons) and polygon zones
    (closed rings) as GeoJSON features."""
    k = _unit_metres(scenario.units)
    xy, r = _zones(scenario)
    out = []
    for i, ((cx, cy), ri) in enumerate(zip(xy, r, strict=True)):
        ring = _circle_ring(cx, cy, ri, circle_vertices)
        clat, clon, _ = local_to_geodetic([cx, cy, 0.0], org, scenario.units)
        out.append(_polygon_feature(_zone_parts(ring, org, scenario.units), {
            "name": _name(getattr(scenario, "zone_names", ()), i, "no-fly zone"),
            "kind": "no-fly zone",
            "center": [float(clon), float(clat)],
            "radius_m": float(ri * k),
        }))
    for i, ring in enumerate(_polygons(scenario)):
        out.append(_polygon_feature(_zone_parts(ring, org, scenario.units), {
            "name": _name(getattr(scenario, "polygon_names", ()), i, "no-fly polygon"),
            "kind": "no-fly zone"}))
    return out


def _name(names: tuple, i: int, fallback: str) -> str:
    """Zone ``i``'s name from the scenario's files, else ``"<fallback> <i>"``."""
    return names[i] if i < len(names) and names[i] else f"{fallback} {i}"


def _plan_items(lat, lon, alt, acceptance_radius: float) -> list[dict]:
    """One ``SimpleItem`` waypoint per point after the start."""
    return [
        {
            "AMSLAltAboveTerrain": None,
            "Altitude": float(alt[j]),
            "AltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
            "autoContinue": True,
            "command": MAV_CMD_NAV_WAYPOINT,
            "doJumpId": j,
            "frame": MAV_FRAME_GLOBAL,
            "params": [0, float(acceptance_radius), 0, None, float(lat[j]), float(lon[j]), float(alt[j])],
            "type": "SimpleItem",
        }
        for j in range(1, len(lat))
    ]


def _plan_fences(scenario: Any, org) -> tuple[list[dict], list[dict]]:
    """The no-fly circles and polygon zones as QGroundControl exclusion fences."""
    k = _unit_metres(scenario.units)
    xy, r = _zones(scenario)
    circles = []
    for (cx, cy), ri in zip(xy, r, strict=True):
        clat, clon, _ = local_to_geodetic([cx, cy, 0.0], org, scenario.units)
        circles.append({"circle": {"center": [float(clat), float(clon)], "radius": float(ri * k)},
                        "inclusion": False, "version": 1})
    polygons = []
    for ring in _polygons(scenario):
        # The autopilot tests a polygon fence in plain latitude/longitude (PX4's geofence is
        # a point-in-polygon test on the degrees), so a zone across the antimeridian goes as
        # its parts on either side (their union is the zone). QGroundControl's polygon
        # fences list their vertices clockwise, not closed.
        for part in _zone_parts(ring, org, scenario.units):
            polygons.append({
                "inclusion": False,
                "polygon": [[float(b), float(a)] for a, b in part[-2::-1]],
                "version": 1,
            })
    return circles, polygons


def export_geojson(
    path_xyz: Any,
    scenario: Any,
    filename: str | os.PathLike,
    *,
    warning: str | None = None,
    properties: dict | None = None,
    origin: Sequence[float] | None = None,
    circle_vertices: int = 64,
) -> str:
    """Write a GeoJSON (RFC 7946) FeatureCollection.

    Features: first the path as a ``LineString`` of ``[lon, lat, alt_m]`` positions in
    waypoint order (start first; a path that crosses the antimeridian is a
    ``MultiLineString`` cut there, RFC 7946 section 3.1.9, each cut point in both parts), then each no-fly circle as a ``Polygon`` whose exterior ring
    is the ``circle_vertices``-gon circumscribing the circle in the local plane
    (counter-clockwise, closed: ``circle_vertices + 1`` positions, ``[lon, lat]``), then each
    polygon zone (its vertices, counter-clockwise, closed); a zone that crosses the
    antimeridian is a ``MultiPolygon`` of its parts on either side. The path's properties carry
    the scenario name, the origin, the units and, if given, ``warning`` and ``properties``.

    Returns the file name.
    """
    p = _path_array(path_xyz)
    org, origin_warning = _origin_of(scenario, origin)
    warning = _join_warnings(warning, origin_warning)
    lat, lon, alt = local_to_geodetic(p, org, scenario.units)
    parts = _split_line(lon, lat, alt)
    props: dict[str, Any] = {
        "name": "path",
        "scenario": scenario.name,
        "origin": list(org),
        "n_waypoints": int(p.shape[0]),
        "altitude_reference": "AMSL metres",
    }
    if properties:
        props.update(properties)
    if warning:
        props["warning"] = warning
    features = [
        {
            "type": "Feature",
            "geometry": (
                {"type": "LineString", "coordinates": parts[0]} if len(parts) == 1
                else {"type": "MultiLineString", "coordinates": parts}
            ),
            "properties": props,
        }
    ]
    features += _geojson_zones(scenario, org, circle_vertices)
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    _atomic_write(filename, json.dumps(doc, indent=2) + "\n")
    return os.fspath(filename)


def export_plan(
    path_xyz: Any,
    scenario: Any,
    filename: str | os.PathLike,
    *,
    warning: str | None = None,
    cruise_speed: float | None = None,
    hover_speed: float = 5.0,
    firmware_type: int = MAV_AUTOPILOT_PX4,
    vehicle_type: int = MAV_TYPE_FIXED_WING,
    acceptance_radius: float = 0.0,
    origin: Sequence[float] | None = None,
) -> str:
    """Write a QGroundControl plan file (``fileType "Plan"``, version 1, mission version 2).

    * ``plannedHomePosition`` = the path's start ``[lat, lon, alt_m]``.
    * ``items``: one ``SimpleItem`` per waypoint after the start (``N_w - 1`` items, in order):
      command 16 (``MAV_CMD_NAV_WAYPOINT``), frame 0 (``MAV_FRAME_GLOBAL``, AMSL), params
      ``[hold 0, acceptance radius, pass radius 0, yaw null, lat, lon, alt]``, ``AltitudeMode``
      2 (absolute), ``Altitude`` = alt, ``AMSLAltAboveTerrain`` null, ``doJumpId`` 1, 2, ...
    * ``geoFence``: each no-fly circle as an exclusion circle (``inclusion: false``), centre
      ``[lat, lon]``, radius in metres; each polygon zone as an exclusion polygon, its
      vertices ``[lat, lon]`` clockwise (QGroundControl's winding), not closed.
    * ``rallyPoints``: none. No takeoff or landing item is added: the model's path begins and
      ends airborne, and how to get there is the operator's choice.
    * a forced export carries ``"uavjax_warning"`` at the top level (QGroundControl ignores
      unknown top-level keys).

    ``cruise_speed`` (m/s) defaults to 25, a small fixed-wing's cruise. Returns the file name.
    """
    p = _path_array(path_xyz)
    org, origin_warning = _origin_of(scenario, origin)
    warning = _join_warnings(warning, origin_warning)
    lat, lon, alt = local_to_geodetic(p, org, scenario.units)
    items = _plan_items(lat, lon, alt, acceptance_radius)
    circles, fence_polygons = _plan_fences(scenario, org)
    doc: dict[str, Any] = {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": int(firmware_type),
            "vehicleType": int(vehicle_type),
            "globalPlanAltitudeMode": QGC_ALTITUDE_MODE_ABSOLUTE,
            "cruiseSpeed": float(25.0 if cruise_speed is None else cruise_speed),
            "hoverSpeed": float(hover_speed),
            "plannedHomePosition": [float(lat[0]), float(lon[0]), float(alt[0])],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": circles, "polygons": fence_polygons},
        "rallyPoints": {"version": 2, "points": []},
    }
    if warning:
        doc["uavjax_warning"] = warning
    _atomic_write(filename, json.dumps(doc, indent=4) + "\n")
    return os.fspath(filename)


def export_waypoints(
    path_xyz: Any,
    scenario: Any,
    filename: str | os.PathLike,
    *,
    warning: str | None = None,
    acceptance_radius: float = 0.0,
    origin: Sequence[float] | None = None,
) -> list[str]:
    """Write a MAVLink plain-text mission (``QGC WPL 110``), tab-separated.

    Line 1 is ``QGC WPL 110``; then one line per waypoint, ``N_w`` lines:
    ``index current frame command p1 p2 p3 p4 lat lon alt autocontinue`` with index 0 the
    home position (the path's start, ``current`` = 1), the others ``current`` = 0; frame 0
    (``MAV_FRAME_GLOBAL``, AMSL), command 16, ``p1`` hold 0, ``p2`` acceptance radius,
    ``p3`` pass radius 0, ``p4`` yaw 0, autocontinue 1. Latitude and longitude are written
    with 8 decimals (about 1 mm), altitude with 3 (1 mm).

    The format has no comments and no geofence: a ``warning`` goes to a sidecar file
    ``<filename>.warning.txt`` (a stale sidecar from an earlier forced export of the same
    name is removed when there is no warning). Returns the names of the files written.
    """
    p = _path_array(path_xyz)
    org, origin_warning = _origin_of(scenario, origin)
    warning = _join_warnings(warning, origin_warning)
    lat, lon, alt = local_to_geodetic(p, org, scenario.units)
    lines = ["QGC WPL 110"]
    for j in range(p.shape[0]):
        fields = [
            str(j), "1" if j == 0 else "0", str(MAV_FRAME_GLOBAL), str(MAV_CMD_NAV_WAYPOINT),
            "0", f"{float(acceptance_radius):g}", "0", "0",
            f"{lat[j]:.8f}", f"{lon[j]:.8f}", f"{alt[j]:.3f}", "1",
        ]
        lines.append("\t".join(fields))
    filename = os.fspath(filename)
    _atomic_write(filename, "\r\n".join(lines) + "\r\n")
    written = [filename]
    sidecar = filename + ".warning.txt"
    if warning:
        _atomic_write(sidecar, f"WARNING for {os.path.basename(filename)}: {warning}\n")
        written.append(sidecar)
    elif os.path.exists(sidecar):
        os.unlink(sidecar)
    return written


# --------------------------------------------------------------------------- front door


def _failing_limits(cert: Any) -> list[str]:
    """Names of the limits a certificate reports as failed, read from its boolean fields.

    A field ``<limit>_ok`` (or ``<limit>``) that is a False boolean names a failed limit;
    numeric fields are the details and are not read here.
    """
    names = []
    fields = getattr(cert, "_fields", None) or list(vars(cert))
    for name in fields:
        if name == "certified":
            continue
        value = np.asarray(getattr(cert, name))
        if value.dtype == np.bool_ and not bool(np.all(value)):
            names.append(name[:-3] if name.endswith("_ok") else name)
    return names


def _describe(cert: Any) -> str:
    """One line naming the failing limits, from :meth:`Certificate.reasons` where available."""
    fail = _failing_limits(cert)
    msg = "failing limits: " + (", ".join(fail) if fail else "(not named by certify)")
    reasons = cert.reasons() if hasattr(cert, "reasons") else []
    if reasons:
        msg += " (" + "; ".join(reasons) + ")"
    return msg


#: The GeoJSON path's own properties: a user's ``properties`` may not overwrite them.
RESERVED_PROPERTIES = ("name", "scenario", "origin", "n_waypoints", "altitude_reference", "warning")


def _check_export_options(stem: Any, cruise_speed: Any, properties: Any) -> None:
    """A ``ValueError`` for a stem that is empty or a path (the files would land outside
    ``out_dir``, or hidden), a cruise speed that is not a positive finite number (a NaN makes
    the .plan invalid JSON), or properties that would overwrite the exporter's own."""
    if not isinstance(stem, str) or not stem or stem in (".", "..") or os.sep in stem or "/" in stem:
        raise ValueError(f"stem: must be a plain file name (no folder), got {stem!r}")
    if cruise_speed is not None and not (is_real_number(cruise_speed)
                                         and 0 < float(cruise_speed) < math.inf):
        raise ValueError(f"cruise_speed: must be a finite speed > 0 (m/s), got {cruise_speed!r}")
    clash = sorted(set(properties or {}) & set(RESERVED_PROPERTIES))
    if clash:
        raise ValueError(f"properties: {clash} are the exporter's own; name them otherwise")


def export(
    path_xyz: Any,
    scenario: Any,
    out_dir: str | os.PathLike,
    formats: Iterable[str] = FORMATS,
    *,
    force: bool = False,
    stem: str = "path",
    origin: Sequence[float] | None = None,
    properties: dict | None = None,
    cruise_speed: float | None = None,
) -> list[str]:
    """Certify ``path_xyz`` and write it to ``out_dir`` in each of ``formats``.

    Files: ``<stem>.geojson``, ``<stem>.plan``, ``<stem>.waypoints`` (+ its
    ``.warning.txt`` sidecar when there is a warning).

    Safety rule: the path goes through :func:`uavjax.problem.certify` (exact segment-circle
    no-fly test, terrain clearance on every point of the path, turn / climb / length limits). If it is not
    certified, the export is refused with :class:`ExportRefused` naming the failing limits,
    before any file is written, unless ``force=True``; then every file carries the reason as
    its warning. A scenario without a geographic origin (and no ``origin`` given) is exported
    around :data:`DEFAULT_ORIGIN` with a warning saying so (not refused: the files are still
    useful to look at, and the warning says not to fly them).

    Returns the names of the files written.
    """
    from uavjax.problem import certify  # the user's side sits above the model

    if isinstance(formats, str):
        formats = [formats]
    if not isinstance(formats, Iterable) or not all(isinstance(f, str) for f in formats):
        raise ValueError(f"formats: must be names from {', '.join(FORMATS)}, got {formats!r}")
    formats = list(dict.fromkeys(f.strip().lower() for f in formats))  # any case, each once, in order
    if not formats:
        raise ValueError(f"formats: no export format given; choose from {', '.join(FORMATS)}")
    bad = [f for f in formats if f not in FORMATS]
    if bad:
        raise ValueError(f"unknown export format(s) {bad}; choose from {', '.join(FORMATS)}")
    _check_export_options(stem, cruise_speed, properties)
    p = _path_array(path_xyz)
    # The very array the files get: a float32 copy certified near 250 km from the origin
    # moved a path 1.3 cm into a zone past the check.
    cert = certify(p, scenario)
    warning = None
    if not bool(np.asarray(cert.certified)):
        reason = f"path is not certified for scenario {scenario.name!r}: {_describe(cert)}"
        if not force:
            raise ExportRefused(f"export refused: {reason}; pass force=True (--force) to write it anyway")
        warning = f"FORCED EXPORT, {reason}"
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    written: list[str] = []
    for fmt in formats:
        name = os.path.join(out_dir, f"{stem}.{fmt}")
        if fmt == "geojson":
            written.append(
                export_geojson(p, scenario, name, warning=warning, properties=properties, origin=origin)
            )
        elif fmt == "plan":
            written.append(
                export_plan(p, scenario, name, warning=warning, cruise_speed=cruise_speed, origin=origin)
            )
        else:
            written.extend(export_waypoints(p, scenario, name, warning=warning, origin=origin))
    return written
