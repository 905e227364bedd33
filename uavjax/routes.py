"""Geometric routes around the no-fly zones, flown at altitudes that clear the terrain.

The shortest horizontal route from start to end around a set of discs is made of straight
segments tangent to the discs and arcs along their boundaries (the tangent visibility graph
of circular obstacles). This module builds that graph for a scenario's zones, each disc
inflated so that the route, once resampled to ``N_w`` waypoints, stays outside the zone and
within the turn limit; finds the shortest route and distinct alternatives (other homotopy
classes: passing zones on other sides); and turns a route into a full ``(N_w, 3)`` path whose
altitudes clear the terrain by ``h_min`` plus a margin and respect the climb limit.

Used once per map (NumPy, no JAX), by :mod:`uavjax.mapgen` for the witness that a generated map
is solvable and by :mod:`uavjax.algorithms.seeding` for an initial population that knows the
map. Overlapping zones need no special case: a tangent segment or arc that enters any disc is
not an edge, so the route goes around the union.
"""

from __future__ import annotations

import heapq
import math
from typing import NamedTuple

import numpy as np

from uavjax.scenarios import Scenario
from uavjax.terrain import AnalyticTerrain, GridTerrain
from uavjax.terrain_bounds import height64, to64

__all__ = ["Route", "height_np", "inflated_radii", "routes", "fitted_routes", "route_path",
           "geometric_paths"]

# Relative tolerance of the tangency tests (a tangent touches its own discs exactly).
_TOL = 1e-7
# Spacing (scenario units) of the dense polylines and of the terrain samples along segments.
_DENSE = 0.25
_TERRAIN_STEP = 0.05
# Most points of one dense arc, edge or terrain profile: on a map thousands of times larger
# than the paper's the spacing grows instead of the memory (the witness is certified
# afterwards either way, so a coarser profile can only make a map fail, never pass wrongly).
_MAX_POINTS = 10_000


def _count(length: float, step: float) -> int:
    """Points every ``step`` along ``length``, at most :data:`_MAX_POINTS`."""
    return int(min(math.ceil(length / step), _MAX_POINTS))


class Route(NamedTuple):
    """A horizontal route: ``points (P, 2)`` a dense polyline from start to end, its
    ``length`` and its homotopy ``signature`` (per zone: how many half-turns more than the
    straight line the route winds around the zone's centre, an integer tuple)."""

    points: np.ndarray
    length: float
    signature: tuple


def height_np(x: np.ndarray, y: np.ndarray, terrain: AnalyticTerrain | GridTerrain) -> np.ndarray:
    """:func:`uavjax.terrain.height` in float64 NumPy (no compile per call shape)."""
    return height64(x, y, to64(terrain))


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def inflated_radii(r: np.ndarray, chord: float, margin: float, theta_max: float) -> np.ndarray:
    """Radii ``R`` of the discs the route goes around, for chords of length ``chord``.

    A chord of length ``s`` of a circle of radius ``R`` comes within ``R cos(s / 2R)`` of its
    centre, and consecutive chords turn by about ``s / R``; so ``R`` solves
    ``R cos(s / 2R) = r + margin`` and is at least ``s / (0.8 theta_max)``.
    """
    r = np.asarray(r, np.float64)
    big = np.maximum(r + margin, chord / (0.8 * theta_max))
    for _ in range(30):  # fixed point; s / 2R <= 0.42 rad, so it contracts fast
        big = np.maximum((r + margin) / np.cos(chord / (2 * big)), chord / (0.8 * theta_max))
    return big


class _Graph:
    """Directed tangent graph: node 0 = start, 1 = end, then (tangent point, orientation)."""

    def __init__(self, c, R, start, end, lo, hi):
        self.c, self.R, self.lo, self.hi = c, R, lo, hi
        self.pts: list[tuple[np.ndarray, int, float]] = []  # (xy, disc, angle)
        self.edges: list[tuple] = []  # (u, v, length, kind, payload)
        self.start, self.end = start, end

    def inside_box(self, p):
        return bool(np.all(p >= self.lo - 1e-9) and np.all(p <= self.hi + 1e-9))

    def segment_clear(self, p, q):
        """The segment ``p -> q`` enters no disc (touching allowed)."""
        if self.R.size == 0:
            return True
        d = q - p
        dd = float(d @ d)
        t = np.clip(((self.c - p) @ d) / dd, 0.0, 1.0) if dd > 0 else np.zeros(len(self.R))
        dist = np.linalg.norm(p + t[:, None] * d - self.c, axis=1)
        return bool(np.all(dist >= self.R * (1 - _TOL)))

    def point(self, xy, disc):
        a = math.atan2(xy[1] - self.c[disc, 1], xy[0] - self.c[disc, 0])
        self.pts.append((xy, disc, a))
        return len(self.pts) - 1

    def node(self, pid, orient):
        return 2 + 2 * pid + (0 if orient > 0 else 1)

    def orient(self, pid, d):
        xy, disc, _ = self.pts[pid]
        v = xy - self.c[disc]
        return 1 if float(v[0] * d[1] - v[1] * d[0]) > 0 else -1

    def add_tangent(self, p, pid_p, q, pid_q):
        """Both directions of the straight edge ``p -> q`` if it is clear and in the box."""
        if not (self.inside_box(p) and self.inside_box(q) and self.segment_clear(p, q)):
            return
        d, length = q - p, float(np.linalg.norm(q - p))
        sp = None if pid_p is None else self.orient(pid_p, d)
        sq = None if pid_q is None else self.orient(pid_q, d)
        u = 0 if pid_p is None else self.node(pid_p, sp)
        v = 1 if pid_q is None else self.node(pid_q, sq)
        self.edges.append((u, v, length, "line", (p, q)))
        if pid_p is not None and pid_q is not None:
            self.edges.append((self.node(pid_q, -sq), self.node(pid_p, -sp), length, "line", (q, p)))

    def arc_clear(self, disc, a0, span):
        n = max(2, _count(self.R[disc] * span, _DENSE))
        ang = a0 + span * np.linspace(0, 1, n + 1)
        pts = self.c[disc] + self.R[disc] * np.stack([np.cos(ang), np.sin(ang)], -1)
        if not (np.all(pts >= self.lo - 1e-9) and np.all(pts <= self.hi + 1e-9)):
            return False
        others = np.arange(len(self.R)) != disc
        if not np.any(others):
            return True
        dist = np.linalg.norm(pts[:, None, :] - self.c[None, others], axis=-1)
        return bool(np.all(dist >= self.R[others] * (1 - _TOL)))

    def add_arcs(self):
        for disc in range(len(self.R)):
            ids = [i for i, (_, k, _) in enumerate(self.pts) if k == disc]
            if not ids:
                continue
            ids.sort(key=lambda i: self.pts[i][2])
            for n_i, i in enumerate(ids):
                j = ids[(n_i + 1) % len(ids)]
                span = (self.pts[j][2] - self.pts[i][2]) % (2 * math.pi)
                if len(ids) == 1 or span <= 0 or not self.arc_clear(disc, self.pts[i][2], span):
                    continue
                length = float(self.R[disc] * span)
                arc = (disc, self.pts[i][2], span)
                self.edges.append((self.node(i, 1), self.node(j, 1), length, "arc", arc))
                self.edges.append((self.node(j, -1), self.node(i, -1), length, "arc_cw", arc))


def _build(c, R, start, end, lo, hi) -> _Graph:
    g = _Graph(c, R, start, end, lo, hi)
    Z = len(R)
    g.add_tangent(start, None, end, None)
    for k in range(Z):  # tangents from the start and to the end
        for p, into in ((start, True), (end, False)):
            v = p - c[k]
            d = float(np.linalg.norm(v))
            if d <= R[k]:
                continue
            a, beta = math.atan2(v[1], v[0]), math.acos(R[k] / d)
            for s in (1, -1):
                q = c[k] + R[k] * _unit(a + s * beta)
                pid = g.point(q, k)
                if into:
                    g.add_tangent(start, None, q, pid)
                else:
                    g.add_tangent(q, pid, end, None)
    for i in range(Z):  # the four bitangents of every pair
        for j in range(i + 1, Z):
            v = c[j] - c[i]
            d = float(np.linalg.norm(v))
            a = math.atan2(v[1], v[0])
            for inner in (False, True):
                cosg = (R[i] + R[j]) / d if inner else (R[i] - R[j]) / d
                if not -1 < cosg < 1:
                    continue
                gam = math.acos(cosg)
                for s in (1, -1):
                    p = c[i] + R[i] * _unit(a + s * gam)
                    q = c[j] + R[j] * _unit(a + s * gam + (math.pi if inner else 0.0))
                    g.add_tangent(p, g.point(p, i), q, g.point(q, j))
    g.add_arcs()
    return g


def _dijkstra(n_nodes, edges, weights):
    adj: list[list[int]] = [[] for _ in range(n_nodes)]
    for e, (u, _, _, _, _) in enumerate(edges):
        adj[u].append(e)
    dist = np.full(n_nodes, np.inf)
    prev = np.full(n_nodes, -1)
    dist[0] = 0.0
    heap = [(0.0, 0)]
    while heap:
        du, u = heapq.heappop(heap)
        if du > dist[u]:
            continue
        if u == 1:
            break
        for e in adj[u]:
            v = edges[e][1]
            nd = du + weights[e]
            if nd < dist[v]:
                dist[v], prev[v] = nd, e
                heapq.heappush(heap, (nd, v))
    if not np.isfinite(dist[1]):
        return None
    path, v = [], 1
    while v != 0:
        e = int(prev[v])
        path.append(e)
        v = edges[e][0]
    return path[::-1]


def _densify(g: _Graph, path) -> np.ndarray:
    pts = [g.start]
    for e in path:
        _, _, length, kind, pay = g.edges[e]
        n = max(1, _count(length, _DENSE))
        t = np.linspace(0, 1, n + 1)[1:]
        if kind == "line":
            p, q = pay
            pts.extend(p + t[:, None] * (q - p))
        else:
            disc, a0, span = pay
            ang = a0 + span * t if kind == "arc" else a0 + span * (1 - t)
            pts.extend(g.c[disc] + g.R[disc] * np.stack([np.cos(ang), np.sin(ang)], -1))
    return np.asarray(pts)


def _signature(points: np.ndarray, centres: np.ndarray) -> tuple:
    if centres.size == 0:
        return ()
    v = points[:, None, :] - centres[None]  # (P, Z, 2)
    ang = np.arctan2(v[..., 1], v[..., 0])
    swept = np.sum((np.diff(ang, axis=0) + np.pi) % (2 * np.pi) - np.pi, axis=0)
    direct = (ang[-1] - ang[0] + np.pi) % (2 * np.pi) - np.pi
    return tuple(int(k) for k in np.round((swept - direct) / (2 * np.pi)))


def routes(scenario: Scenario, k: int = 1, chord: float | None = None, margin: float = 0.5,
           penalty: float = 0.6, max_tries: int | None = None) -> list[Route]:
    """Up to ``k`` horizontal routes from start to end in distinct homotopy classes, shortest
    first.

    The first is the shortest route around the inflated discs (Dijkstra on the tangent graph).
    Alternatives come from the penalty method: after each route the lengths of its edges are
    multiplied by ``1 + penalty`` and the search repeated; a route whose signature was seen
    before is dropped. ``chord`` is the expected distance between waypoints (default: 1.3
    times the straight distance over ``N_w - 1``) and ``margin`` the clearance kept outside
    each zone. Returns ``[]`` when no route exists (the zones wall off the end within the box).
    """
    c = np.asarray(scenario.zones_xy, np.float64).reshape(-1, 2)
    r = np.asarray(scenario.zones_r, np.float64).reshape(-1)
    keep = r > 0  # zero-radius zones pad compiled shapes; they constrain nothing
    c, r = c[keep], r[keep]
    start = np.asarray(scenario.start, np.float64)[:2]
    end = np.asarray(scenario.end, np.float64)[:2]
    lo = np.asarray(scenario.lower, np.float64)[:2]
    hi = np.asarray(scenario.upper, np.float64)[:2]
    if chord is None:
        chord = 1.3 * float(np.linalg.norm(end - start)) / (scenario.n_waypoints - 1)
    R = inflated_radii(r, chord, margin, float(scenario.theta_max))
    # The start and end must lie outside the discs: shrink a disc that holds one, never
    # below the zone plus a tenth of the margin.
    for p in (start, end):
        dist = np.linalg.norm(c - p, axis=1) if r.size else np.zeros(0)
        R = np.where(R >= dist, np.maximum(0.999 * dist, r + 0.1 * margin), R)
    g = _build(c, R, start, end, lo, hi)
    n_nodes = 2 + 2 * len(g.pts)
    weights = np.array([e[2] for e in g.edges], np.float64)
    found: dict[tuple, Route] = {}
    for _ in range(max_tries or 4 * k):
        path = _dijkstra(n_nodes, g.edges, weights)
        if path is None:
            break
        pts = _densify(g, path)
        length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
        sig = _signature(pts, c)
        if sig not in found:
            found[sig] = Route(pts, length, sig)
            if len(found) >= k:
                break
        weights[path] *= 1.0 + penalty
    return sorted(found.values(), key=lambda rt: rt.length)[:k]


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points evenly spaced by arc length along a polyline (both ends kept)."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, i]) for i in range(2)], -1)


def _ground(a: np.ndarray, b: np.ndarray, terrain) -> tuple[np.ndarray, np.ndarray]:
    """Parameters ``t`` (0 at ``a``, 1 at ``b``) every ``_TERRAIN_STEP`` (at most
    :data:`_MAX_POINTS`) and the ground there."""
    n = max(2, _count(float(np.linalg.norm(b - a)), _TERRAIN_STEP) + 1)
    t = np.linspace(0.0, 1.0, n)
    q = a + t[:, None] * (b - a)
    return t, height_np(q[:, 0], q[:, 1], terrain)


def _altitudes(scenario: Scenario, xy: np.ndarray, margin: float) -> np.ndarray:
    """Altitudes of the waypoints ``xy (N_w, 2)`` (see :func:`route_path`)."""
    n_w = len(xy)
    h_min = float(scenario.h_min)
    z0, z_end = float(scenario.start[2]), float(scenario.end[2])
    prof = [_ground(xy[j], xy[j + 1], scenario.terrain) for j in range(n_w - 1)]
    top = np.array([float(np.max(g)) for _, g in prof])
    z = np.empty(n_w)
    z[0], z[-1] = z0, z_end
    z[1:-1] = np.maximum(top[:-1], top[1:]) + h_min + margin
    # The two legs with a fixed end: the line from the fixed end must clear the ground
    # everywhere (the launch leg needs only the ground before the first free waypoint).
    t, g = prof[0]
    t, g = t[1:], g[1:]
    z[1] = max(z[1], float(np.max((g + h_min * (t == 1) + margin * t - z0 * (1 - t)) / t)))
    t, g = prof[-1]
    t, g = t[:-1], g[:-1]
    z[-2] = max(z[-2], float(np.max((g + h_min + margin * (1 - t) - z_end * t) / (1 - t))))
    hlen = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    slope = math.tan(float(scenario.alpha_max)) * 0.98
    for _ in range(2 * n_w):  # raise the lower end of every too-steep segment
        new = z.copy()
        new[:-1] = np.maximum(new[:-1], new[1:] - slope * hlen)
        new[1:] = np.maximum(new[1:], new[:-1] - slope * hlen)
        new[0], new[-1] = z0, z_end
        if np.array_equal(new, z):
            break
        z = new
    return z


def route_path(scenario: Scenario, route: Route, margin: float = 0.1) -> np.ndarray | None:
    """A full path ``(N_w, 3)`` along ``route``, or ``None`` if it cannot fly below ``Z_max``
    or its segments break ``L_min`` (or ``L_max`` in the safe model).

    The route is resampled to ``N_w`` waypoints evenly spaced by arc length. Each free
    waypoint flies ``h_min + margin`` above the highest ground on its two adjacent segments
    (sampled every 0.05 units), so that every segment, a straight line between two such
    altitudes, clears the highest ground beneath it; the two legs that end at the fixed start
    or end are raised at their free end until the whole line clears. Then waypoints are
    raised (never lowered, which keeps that clearance) until no segment is steeper than the
    climb limit.
    """
    xy = _resample(route.points, scenario.n_waypoints)
    xy[0] = np.asarray(scenario.start, np.float64)[:2]
    xy[-1] = np.asarray(scenario.end, np.float64)[:2]
    z = _altitudes(scenario, xy, margin)
    lo = np.asarray(scenario.lower, np.float64)
    hi = np.asarray(scenario.upper, np.float64)
    if np.any(z[1:-1] > hi[2]) or np.any(z[1:-1] < lo[2]):
        return None
    path = np.concatenate([xy, z[:, None]], axis=1)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if np.any(seg < float(scenario.l_min)) or (
            scenario.constraint_model == "safe" and np.any(seg > float(scenario.l_max))):
        return None
    return path


def fitted_routes(scenario: Scenario, k: int, zone_margin: float = 0.5) -> list[Route]:
    """Up to ``k`` shortest distinct routes, each found with a disc inflation that fits its
    own waypoint spacing (shortest first).

    The inflation depends on the distance between waypoints, which depends on the route's
    length: a route is kept only when its waypoints are no farther apart than the inflation
    assumed; longer routes are searched again with a larger inflation.
    """
    n_seg = scenario.n_waypoints - 1
    first = routes(scenario, 1, margin=zone_margin)
    if not first:
        return []
    chord = 1.02 * first[0].length / n_seg
    kept: dict[tuple, Route] = {}
    for _ in range(k + 1):
        longer = []
        for rt in routes(scenario, k, chord=chord, margin=zone_margin):
            if rt.signature in kept:
                continue
            if rt.length / n_seg <= chord:
                kept[rt.signature] = rt
            else:
                longer.append(rt.length / n_seg)
        if len(kept) >= k or not longer:
            break
        chord = 1.02 * min(longer)
    return sorted(kept.values(), key=lambda r: r.length)[:k]


def geometric_paths(scenario: Scenario, k: int, margins: tuple[float, ...] = (0.1,),
                    zone_margin: float = 0.5) -> list[np.ndarray]:
    """Paths ``(N_w, 3)`` along up to ``k`` routes of :func:`fitted_routes`, the first
    ``margin`` for every route, then the next (margin-major order); a route that cannot fly
    at a margin (``Z_max``, ``L_min``, ``L_max``) is left out there."""
    rts = fitted_routes(scenario, k, zone_margin)
    out = []
    for m in margins:
        for rt in rts:
            p = route_path(scenario, rt, m)
            if p is not None:
                out.append(p)
    return out
