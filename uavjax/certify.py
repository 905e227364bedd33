"""The exact check of a continuous path: :func:`certify` and its :class:`Certificate`.

Whatever model an optimiser used, a path handed to a user is judged here, on every point of
the continuous polyline, not at samples:

* **No-fly zones**: the closest approach of each horizontal segment to each zone's centre,
  in closed form; each polygon zone exactly (orientation tests for edge crossings,
  point-in-polygon for the ends, touching counts: :func:`uavjax.polygons.exact_segments`).
* **Terrain**: on a grid, exactly: every segment is cut where it crosses a grid line; inside
  one bilinear cell the ground along a straight line is a quadratic in the segment
  parameter, so the lowest clearance of each piece lies at one of its ends or at the vertex.
  On the analytic map, by a proof: the clearance of an interval is at least the smaller end
  value minus the curvature bound of :mod:`uavjax.terrain_bounds`; intervals where that
  bound is not conclusive are halved until it is (or until a point is found that fails).
* Turn, climb, segment lengths, the box, and that the path starts and ends where the
  scenario says. A turn next to a segment with no horizontal extent (a repeated waypoint, a
  vertical leg) is undefined and fails (``turn_defined``).

Everything is float64 NumPy (the terrain too), with one stated tolerance: a limit passes
when it holds to within ``tolerance`` (lengths and clearance, in the map's unit) or 1e-3
degrees (angles). ``tolerance = 1e-6 max(1, |z|_max + h_min)``, ``|z|_max`` the path's own largest
altitude (each path of a batch its own; ``Certificate.tolerance`` reports the largest):
millimetres on a km map.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from uavjax.paths import not_real
from uavjax.scenarios import Scenario
from uavjax.terrain import AnalyticTerrain, GridTerrain
from uavjax.terrain_bounds import H1_CURVATURE, height64, peak_curvature, to64

__all__ = ["Certificate", "certify", "TOLERANCE"]

# Relative tolerance of every length/clearance check (times the scenario's height scale).
TOLERANCE = 1e-6
_ANGLE_TOL_DEG = 1e-3
# Work bounds of the terrain proofs: pieces per chunk, and halvings of an interval.
_CHUNK = 1 << 21
_MAX_HALVINGS = 48
_MAX_PENDING = 1 << 22


class Certificate(NamedTuple):
    """Exact check of continuous paths; every array field has the paths' batch shape.

    Segment indices are 0-based (segment ``s`` joins waypoints ``s`` and ``s + 1``), waypoint
    indices count the start as 0. Margins are in the scenario's length unit, negative where
    the limit fails.

    Attributes:
      certified: every check below passes.
      nofly_ok, clearance_ok, turn_ok, climb_ok, length_ok, bounds_ok, endpoints_ok: the
        single checks.
      nofly_margin: min over segments and zones of (closest approach of the horizontal
        segment to the zone's centre) - radius; ``inf`` without zones.
      nofly_segment, nofly_zone: where that minimum lies (-1 without zones). Polygon zones
        count too, numbered after the circles: for them the margin is the exact distance
        of the segment to the polygon, or minus its depth inside where it enters.
      clearance_margin: a proven lower bound of ``min over the path of (pz - h) - required``
        (required = 0 on the launch leg before the first free waypoint, ``h_min`` from it
        on), exact on a grid, within ``tolerance`` of the true minimum on the analytic map.
      clearance_min: the same bound for ``pz - h`` from the first free waypoint on.
      clearance_at: arc length (3-D, from the start) of the point of ``clearance_margin``.
      clearance_segment: its segment.
      clearance_required: the clearance required there (0 on the launch leg, else ``h_min``).
      turn_defined: every segment has horizontal extent (length > ``tolerance``), so every
        turn has a heading on both sides. Where it fails, the turns at the ends of the
        extentless segment count as 180 deg (``turn_ok`` fails too) and ``turn_at`` names
        the first such waypoint.
      turn_max_deg, turn_at: largest horizontal turn and its waypoint (1..N_w-2).
      climb_max_deg, climb_at: steepest segment's climb angle and the segment.
      seg_len_min, seg_len_min_at, seg_len_max, seg_len_max_at: shortest and longest
        segment (3-D) and where.
      bounds_excess: largest distance of a free waypoint coordinate outside the box (0 inside).
      endpoints_error: distance of the path's first and last points from the scenario's
        start and end (the larger of the two).
      limits: the limits checked (``theta_max_deg``, ``alpha_max_deg``, ``h_min``, ``l_min``,
        ``l_max`` (``inf`` unless the safe model), ``zones`` ``((x, y, r), ...)``,
        ``polygons`` (each ring's vertices),
        ``tolerance``, ``units``).
      method: how the terrain was proven (``"grid: exact ..."`` or ``"analytic: ..."``).
    """

    certified: np.ndarray
    nofly_ok: np.ndarray
    clearance_ok: np.ndarray
    turn_ok: np.ndarray
    turn_defined: np.ndarray
    climb_ok: np.ndarray
    length_ok: np.ndarray
    bounds_ok: np.ndarray
    endpoints_ok: np.ndarray
    nofly_margin: np.ndarray
    nofly_segment: np.ndarray
    nofly_zone: np.ndarray
    clearance_margin: np.ndarray
    clearance_min: np.ndarray
    clearance_at: np.ndarray
    clearance_segment: np.ndarray
    clearance_required: np.ndarray
    turn_max_deg: np.ndarray
    turn_at: np.ndarray
    climb_max_deg: np.ndarray
    climb_at: np.ndarray
    seg_len_min: np.ndarray
    seg_len_min_at: np.ndarray
    seg_len_max: np.ndarray
    seg_len_max_at: np.ndarray
    bounds_excess: np.ndarray
    endpoints_error: np.ndarray
    limits: dict
    method: str = ""

    def take(self, index: Any) -> Certificate:
        """The certificate of the paths at ``index`` (any NumPy index into the batch)."""
        return self._replace(**{k: np.asarray(getattr(self, k))[index] for k in self._fields
                                if k not in ("limits", "method")})

    @property
    def tolerance(self) -> float:
        """The absolute tolerance of the length and clearance checks."""
        return float(self.limits["tolerance"])

    def reasons(self, index: Any = ()) -> list[str]:
        """Human-readable reasons why path ``index`` (an index into the batch shape) fails;
        ``[]`` when it is certified."""
        v = {k: np.asarray(getattr(self, k))[index] for k in self._fields
             if k not in ("limits", "method")}
        if np.ndim(v["certified"]) != 0:
            raise ValueError(f"reasons: index must select one path of the batch shape "
                             f"{np.shape(self.certified)}, got {index!r}")
        lim, u = self.limits, self.limits["units"]
        out = []
        if not v["endpoints_ok"]:
            out.append(f"endpoints: the path's start or end lies {float(v['endpoints_error']):.4g} "
                       f"{u} from the scenario's")
        if not v["nofly_ok"] and int(v["nofly_zone"]) >= len(lim["zones"]):
            k = int(v["nofly_zone"]) - len(lim["zones"])
            s = int(v["nofly_segment"])
            out.append(
                f"no-fly polygon {k}{_named(lim.get('polygon_names', ()), k)} "
                f"({len(lim['polygons'][k])} vertices): segment {s} "
                f"(waypoints {s}->{s + 1}) enters it, {-float(v['nofly_margin']):.4g} {u} deep"
            )
        elif not v["nofly_ok"]:
            z = int(v["nofly_zone"])
            zx, zy, zr = lim["zones"][z]
            s = int(v["nofly_segment"])
            out.append(
                f"no-fly zone {z}{_named(lim.get('zone_names', ()), z)} (centre ({zx:g}, {zy:g}), "
                f"radius {zr:g} {u}): segment {s} "
                f"(waypoints {s}->{s + 1}) passes {-float(v['nofly_margin']):.4g} {u} inside it"
            )
        if not v["clearance_ok"]:
            s = int(v["clearance_segment"])
            req = "the ground" if v["clearance_required"] == 0 else f"h_min = {lim['h_min']:g} {u}"
            out.append(
                f"terrain: clearance short of {req} by {-float(v['clearance_margin']):.4g} {u} "
                f"at arc length {float(v['clearance_at']):.4g} {u} (segment {s})"
            )
        if not v["turn_defined"]:
            out.append(
                f"turn: undefined at waypoint {int(v['turn_at'])}: a segment meeting it has no "
                f"horizontal extent beyond the tolerance ({lim['tolerance']:.3g} {u}: a repeated "
                f"waypoint, a vertical leg, or a tolerance as long as the segment), so its heading "
                f"is unknown; counted as 180 deg > theta_max = {lim['theta_max_deg']:g} deg"
            )
        elif not v["turn_ok"]:
            out.append(
                f"turn: {float(v['turn_max_deg']):.4g} deg at waypoint {int(v['turn_at'])} "
                f"exceeds theta_max = {lim['theta_max_deg']:g} deg"
            )
        if not v["climb_ok"]:
            out.append(
                f"climb: {float(v['climb_max_deg']):.4g} deg on segment {int(v['climb_at'])} "
                f"exceeds alpha_max = {lim['alpha_max_deg']:g} deg"
            )
        if not v["length_ok"]:
            # each path has its own tolerance (the limits hold the batch's largest): name
            # whichever limit is crossed, with digits enough to tell it from the limit
            if v["seg_len_min"] < lim["l_min"]:
                out.append(
                    f"length: segment {int(v['seg_len_min_at'])} is {float(v['seg_len_min']):.7g} "
                    f"{u}, shorter than L_min = {lim['l_min']:g} {u}"
                )
            if v["seg_len_max"] > lim["l_max"]:
                out.append(
                    f"length: segment {int(v['seg_len_max_at'])} is {float(v['seg_len_max']):.7g} "
                    f"{u}, longer than L_max = {lim['l_max']:g} {u}"
                )
        if not v["bounds_ok"]:
            out.append(f"bounds: a free waypoint lies {float(v['bounds_excess']):.4g} {u} outside the box")
        return out


# --------------------------------------------------------------------------------- helpers


def _named(names: tuple, i: int) -> str:
    """`` ('name')`` when the scenario's files name zone ``i``, else ``""``."""
    return f" ({names[i]!r})" if i < len(names) and names[i] else ""


def _group_min(group: np.ndarray, values: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per group ``0..n-1``: the smallest value (``inf`` for an empty group) and the index
    of the item holding it (-1 for an empty group)."""
    best = np.full(n, np.inf)
    at = np.full(n, -1)
    if values.size:
        order = np.lexsort((values, group))
        g = group[order]
        first = np.concatenate([[True], g[1:] != g[:-1]])
        best[g[first]] = values[order][first]
        at[g[first]] = order[first]
    return best, at


class _Terrain(NamedTuple):
    """Per path: proven min of clearance - required, where (segment, parameter t), the
    requirement there, and the proven min of the clearance from the first free waypoint."""

    margin: np.ndarray
    segment: np.ndarray
    t: np.ndarray
    required: np.ndarray
    cmin: np.ndarray


def _combine(B: int, S: int, h_min: float, items: list[tuple]) -> _Terrain:
    """Reduce per-item results ``(seg_id, t, value, launch)`` (value = a proven lower bound
    of the clearance on the item, seg_id over ``B * S``) to per-path results."""
    seg = np.concatenate([i[0] for i in items])
    t = np.concatenate([i[1] for i in items])
    val = np.concatenate([i[2] for i in items])
    launch = np.concatenate([i[3] for i in items])
    req = np.where(launch, 0.0, h_min)
    path = seg // S
    margin, k = _group_min(path, val - req, B)
    cmin, _ = _group_min(path[~launch], val[~launch], B)
    ok = k >= 0
    kk = np.where(ok, k, 0)
    return _Terrain(margin, np.where(ok, seg[kk] % S, -1), np.where(ok, t[kk], 0.0),
                    np.where(ok, req[kk], h_min), cmin)


def _points(p: np.ndarray, seg: np.ndarray, t: np.ndarray, S: int) -> np.ndarray:
    """Points ``a + t (b - a)`` of segments ``seg`` (flat over paths x segments)."""
    flat = p.reshape(-1, 3)
    a = flat[seg + seg // S]  # waypoint index of segment s of path b: b * (S + 1) + s
    b = flat[seg + seg // S + 1]
    return a + t[:, None] * (b - a)


def _clearance(p, seg, t, S, terrain) -> np.ndarray:
    q = _points(p, seg, t, S)
    return q[:, 2] - height64(q[:, 0], q[:, 1], terrain)


def _waypoint_items(p: np.ndarray, S: int, terrain) -> tuple:
    """The first free waypoint as a point of its own: it needs ``h_min`` although it ends
    the launch leg (which needs only the ground)."""
    B = p.shape[0]
    seg = np.arange(B) * S
    one = np.ones(B)
    return seg, one, _clearance(p, seg, one, S, terrain), np.zeros(B, bool)


# ------------------------------------------------------------------------------- grid terrain


def _grid_pieces(p: np.ndarray, x: np.ndarray, y: np.ndarray, S: int):
    """Cut every segment where it crosses a grid line: ``(seg_id, t0, t1)`` of the pieces,
    each inside one cell (or one clamped strip outside the grid)."""
    flat = p.reshape(-1, 3)
    idx = np.arange(p.shape[0] * S)
    a, b = flat[idx + idx // S], flat[idx + idx // S + 1]
    ids, ts = [idx, idx], [np.zeros(idx.size), np.ones(idx.size)]
    for axis, nodes in ((0, x), (1, y)):
        lo = np.minimum(a[:, axis], b[:, axis])
        hi = np.maximum(a[:, axis], b[:, axis])
        i0 = np.searchsorted(nodes, lo, side="right")
        cnt = np.maximum(np.searchsorted(nodes, hi, side="left") - i0, 0)
        sid = np.repeat(idx, cnt)
        off = np.arange(sid.size) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        node = nodes[i0[sid] + off]
        ids.append(sid)
        ts.append((node - a[sid, axis]) / (b[sid, axis] - a[sid, axis]))
    sid = np.concatenate(ids)
    t = np.clip(np.concatenate(ts), 0.0, 1.0)
    order = np.lexsort((t, sid))
    sid, t = sid[order], t[order]
    keep = (sid[1:] == sid[:-1]) & (t[1:] > t[:-1])
    return sid[:-1][keep], t[:-1][keep], t[1:][keep]


def _grid_terrain(p: np.ndarray, terrain: GridTerrain, h_min: float) -> _Terrain:
    """Exact minimum clearance on a bilinear grid (see the module's docstring)."""
    B, S = p.shape[0], p.shape[1] - 1
    items = [_waypoint_items(p, S, terrain)]
    # Chunks of paths, so that the pieces of one chunk stay within memory.
    cells = (terrain.x.size + terrain.y.size + 2) * S
    step = max(1, _CHUNK // max(cells, 1))
    for i in range(0, B, step):
        part = p[i:i + step]
        seg, t0, t1 = _grid_pieces(part, terrain.x, terrain.y, S)
        tm = 0.5 * (t0 + t1)
        c0, cm, c1 = (_clearance(part, seg, t, S, terrain) for t in (t0, tm, t1))
        # c(tau) = c0 + a1 tau + a2 tau^2 on tau in [0, 1], through the three values.
        a1 = -3.0 * c0 + 4.0 * cm - c1
        a2 = 2.0 * (c0 - 2.0 * cm + c1)
        convex = a2 > 0
        tau = np.where(convex, -a1 / (2.0 * np.where(convex, a2, 1.0)), 0.0)
        inside = convex & (tau > 0) & (tau < 1)
        cv = np.where(inside, c0 + a1 * tau + a2 * tau * tau, np.inf)
        best = np.minimum(np.minimum(c0, c1), cv)
        tb = np.where(cv <= np.minimum(c0, c1), t0 + tau * (t1 - t0), np.where(c0 <= c1, t0, t1))
        # Pieces of the launch leg need only the ground; its last point, the first free
        # waypoint, is checked against h_min as a point of its own.
        items.append((seg + i * S, tb, best, seg % S == 0))
    return _combine(B, S, h_min, items)


# --------------------------------------------------------------------------- analytic terrain


def _analytic_terrain(p: np.ndarray, terrain: AnalyticTerrain, h_min: float, n0: int,
                      tol: np.ndarray) -> _Terrain:
    """Proven minimum clearance on the analytic map by curvature bounds and halving.

    Branch and bound: an interval is settled once its lower bound is within ``tol`` of the
    lowest point value found on its path so far; the others are halved. The minimum of the
    settled bounds is then a lower bound of the true minimum and within ``tol`` of it.
    Intervals still open when the work bounds run out count with their (weaker) bounds.
    """
    B, S = p.shape[0], p.shape[1] - 1
    flat = p.reshape(-1, 3)
    idx = np.arange(B * S)
    a, b = flat[idx + idx // S], flat[idx + idx // S + 1]
    d = b - a
    dh2 = d[:, 0] ** 2 + d[:, 1] ** 2

    def bound(seg, t0, t1, c0, c1):
        kappa = np.maximum(H1_CURVATURE, peak_curvature(
            a[seg, 0], a[seg, 1], d[seg, 0], d[seg, 1], t0, t1, terrain, xp=np))
        return np.minimum(c0, c1) - kappa * dh2[seg] * (t1 - t0) ** 2 / 8.0

    first = _waypoint_items(p, S, terrain)
    items = [first]
    grid = np.arange(n0 + 1) / n0
    c_nodes = _clearance(p, np.repeat(idx, n0 + 1), np.tile(grid, idx.size), S, terrain)
    c_nodes = c_nodes.reshape(idx.size, n0 + 1)
    req_nodes = np.where((idx[:, None] % S == 0) & (grid[None, :] < 1.0), 0.0, h_min)
    best = np.minimum(_group_min(idx // S, (c_nodes - req_nodes).min(axis=1), B)[0],
                      first[2] - h_min)  # lowest point margin per path
    seg = np.repeat(idx, n0)
    t0, t1 = np.tile(grid[:-1], idx.size), np.tile(grid[1:], idx.size)
    c0, c1 = c_nodes[:, :-1].reshape(-1), c_nodes[:, 1:].reshape(-1)
    for _ in range(_MAX_HALVINGS):
        if seg.size == 0 or 2 * seg.size > _MAX_PENDING:
            break
        launch = seg % S == 0
        req = np.where(launch, 0.0, h_min)
        lb = bound(seg, t0, t1, c0, c1)
        done = lb - req >= best[seg // S] - tol[seg // S]
        items.append((seg[done], np.where(c0 <= c1, t0, t1)[done], lb[done], launch[done]))
        seg, t0, t1, c0, c1, req = (v[~done] for v in (seg, t0, t1, c0, c1, req))
        tm = 0.5 * (t0 + t1)
        cm = _clearance(p, seg, tm, S, terrain)
        items.append((seg, tm, cm, seg % S == 0))
        np.minimum.at(best, seg // S, cm - req)
        seg = np.concatenate([seg, seg])
        t0, t1 = np.concatenate([t0, tm]), np.concatenate([tm, t1])
        c0, c1 = np.concatenate([c0, cm]), np.concatenate([cm, c1])
    if seg.size:  # out of work: the open intervals count with the bounds they have
        items.append((seg, t0, bound(seg, t0, t1, c0, c1), seg % S == 0))
    return _combine(B, S, h_min, items)


# ------------------------------------------------------------------------------- the check


def _nofly(p: np.ndarray, zones_xy: np.ndarray, zones_r: np.ndarray, tol: np.ndarray):
    """Closest approach of each horizontal segment to each zone centre, minus the radius."""
    B = p.shape[0]
    if not zones_r.size:
        return np.full(B, np.inf), np.full(B, -1), np.full(B, -1), np.ones(B, bool)
    a = p[:, :-1, None, :2]
    ab = (p[:, 1:, :2] - p[:, :-1, :2])[:, :, None, :]
    ac = zones_xy - a
    num = (ac * ab).sum(-1)
    den = np.broadcast_to((ab * ab).sum(-1), num.shape)
    t = np.clip(np.divide(num, den, out=np.zeros_like(num), where=den > 0), 0, 1)
    dist = np.linalg.norm(ac - t[..., None] * ab, axis=-1)  # (B, S, Z)
    m = (dist - zones_r).reshape(B, dist.shape[1] * dist.shape[2])  # -1 fails for B = 0
    k = np.argmin(m, axis=-1)
    margin = m[np.arange(B), k]
    seg, zone = np.divmod(k, zones_r.size)
    return margin, seg, zone, margin >= -tol


def _with_polygons(p64, scenario, n_circles, margin, seg, zone, ok):
    """Fold the exact polygon check into the circles' no-fly results (polygon ``k`` is zone
    ``n_circles + k``); the smaller margin names where the no-fly check is worst."""
    from uavjax.polygons import certify_terms

    p_ok, p_margin, p_seg, p_poly = certify_terms(p64, scenario)
    worse = p_margin < margin
    return (np.where(worse, p_margin, margin), np.where(worse, p_seg, seg),
            np.where(worse, n_circles + p_poly, zone), ok & p_ok)


def _polygon_limits(scenario) -> tuple:
    from uavjax.polygons import n_polygons, unpack

    if n_polygons(scenario) == 0:
        return ()
    return tuple(tuple(map(tuple, r.tolist())) for r in unpack(np.asarray(scenario.poly_xy), np.asarray(scenario.poly_n)))


def _scale(scenario: Scenario, p: np.ndarray) -> np.ndarray:
    """The height scale of each path's rounding tolerance, ``(B,)``: its largest altitude plus
    h_min (the magnitudes the float32 model rounds: where the ground is far from the path, the
    clearance is far from the limit). Not the box: a box with no floor (``lower z = -2.5e7``)
    made the tolerance 25 m, and certified paths 20 m inside a zone; and not the batch's
    largest: one high path in a batch loosened every other path's check."""
    z = np.abs(p[..., 2]).max(axis=-1) if p.size else np.zeros(p.shape[0])
    return np.maximum(1.0, z + abs(float(np.asarray(scenario.h_min))))


def _horizontal_scale(p: np.ndarray) -> np.ndarray:
    """Each path's largest horizontal coordinate magnitude, at least 1, ``(B,)``."""
    return np.maximum(1.0, np.abs(p[..., :2]).max(axis=(-1, -2)) if p.size else np.ones(p.shape[0]))


def certify(paths: Any, scenario: Scenario, tolerance: float | None = None) -> Certificate:
    """Exact check of continuous paths ``(..., N_w, 3)``; see the module's docstring.

    Args:
      paths: ``(..., N_w, 3)``, ``N_w >= 3``, finite; an empty batch gives empty fields.
      scenario: the :class:`~uavjax.scenarios.Scenario` (``L_max`` is checked under the
        ``safe`` constraint model only, as the model does).
      tolerance: absolute tolerance of the length and clearance checks, finite and >= 0;
        default ``TOLERANCE * max(1, |z|_max + h_min)``. It is also the least horizontal
        extent a segment needs to have a heading: a tolerance as long as a segment leaves the
        turns at its ends undefined, and the path uncertified.

    Not jittable (the work adapts to the paths); call it on results.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"certify: scenario must be a Scenario (uavjax.scenarios.get or load), got "
                        f"{type(scenario).__name__}")
    p64, batch = _as_paths(paths)
    if tolerance is not None and (isinstance(tolerance, (bool, np.bool_, str)) or np.ndim(tolerance) != 0
                                  or not 0 <= float(tolerance) < math.inf):
        # inf would pass every length, clearance and zone check
        raise ValueError(f"certify: tolerance must be a finite number >= 0, got {tolerance!r}")
    # each path's own (B,); the largest is the one reported
    tol = (TOLERANCE * _scale(scenario, p64) if tolerance is None
           else np.full(p64.shape[0], float(tolerance)))
    tol_max = float(tol.max()) if tol.size else (TOLERANCE if tolerance is None else float(tolerance))
    sc = {k: float(np.asarray(getattr(scenario, k))) for k in
          ("h_min", "theta_max", "alpha_max", "l_min", "l_max")}
    zones_xy, zones_r = _live_zones(scenario)
    l_max = sc["l_max"] if scenario.constraint_model == "safe" else math.inf
    # Polygon zones (uavjax.polygons, exact float64) are numbered after the circles.
    # Zone distances are horizontal: their rounding follows x and y, not the altitude (a
    # path at 2.5e7 m had 25 m of slack 20 m inside a zone). Never looser than before.
    tol_h = tol if tolerance is not None else np.minimum(tol, TOLERANCE * _horizontal_scale(p64))
    nofly = _with_polygons(p64, scenario, zones_r.size, *_nofly(p64, zones_xy, zones_r, tol_h))
    ter, method = _terrain(p64, scenario, sc["h_min"], tol)
    geo = _geometry(p64, scenario, sc, l_max, tol)
    limits = {
        "theta_max_deg": math.degrees(sc["theta_max"]),
        "alpha_max_deg": math.degrees(sc["alpha_max"]), "h_min": sc["h_min"],
        "l_min": sc["l_min"], "l_max": l_max,
        "zones": tuple((float(x), float(y), float(r))
                       for (x, y), r in zip(zones_xy, zones_r, strict=True)),
        "polygons": _polygon_limits(scenario),
        "polygon_names": tuple(getattr(scenario, "polygon_names", ())),
        "zone_names": tuple(getattr(scenario, "zone_names", ())),
        "tolerance": tol_max, "units": scenario.units,
    }
    return _certificate(batch, nofly, ter, _clearance_at(p64, ter), geo, tol, limits, method)


def _as_paths(paths: Any) -> tuple[np.ndarray, tuple]:
    """``paths`` as float64 ``(B, N_w, 3)`` and the batch shape it had; ``ValueError`` on a
    wrong shape or a non-finite coordinate."""
    kind = not_real(paths)
    if kind:
        raise ValueError(f"certify: paths must be real numbers, got an array of {kind}")
    p64 = np.asarray(paths, dtype=np.float64)
    if p64.ndim < 2 or p64.shape[-1] != 3 or p64.shape[-2] < 3:
        raise ValueError(f"paths must have shape (..., N_w, 3) with N_w >= 3, got {p64.shape}")
    batch = p64.shape[:-2]
    p64 = p64.reshape(-1, *p64.shape[-2:])
    if not np.all(np.isfinite(p64)):
        raise ValueError("certify: paths contain NaN or infinite coordinates")
    return p64, batch


def _live_zones(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The circular zones' centres ``(Z, 2)`` and radii ``(Z,)``; the zero-radius zones that
    pad the zone arrays exclude nothing and are left out."""
    zones_xy = np.asarray(scenario.zones_xy, np.float64).reshape(-1, 2)
    zones_r = np.asarray(scenario.zones_r, np.float64).reshape(-1)
    live = zones_r > 0
    return zones_xy[live], zones_r[live]


def _clearance_at(p64: np.ndarray, ter: _Terrain) -> np.ndarray:
    """Arc length (3-D, from the start) of the terrain proof's lowest point on each path."""
    B = p64.shape[0]
    seg_len = np.linalg.norm(p64[:, 1:] - p64[:, :-1], axis=-1)
    cum = np.concatenate([np.zeros((B, 1)), np.cumsum(seg_len, axis=-1)], axis=-1)
    rows = np.arange(B)
    cs = np.maximum(ter.segment, 0)
    return cum[rows, cs] + ter.t * seg_len[rows, cs] if B else np.zeros(0)


def _certificate(batch: tuple, nofly: tuple, ter: _Terrain, clearance_at: np.ndarray, geo: dict,
                 tol: np.ndarray, limits: dict, method: str) -> Certificate:
    """The checks' results, each reshaped to the paths' batch shape."""
    nofly_margin, nofly_segment, nofly_zone, nofly_ok = nofly
    clearance_ok = ter.margin >= -tol
    certified = (nofly_ok & clearance_ok & geo["turn_ok"] & geo["climb_ok"] & geo["length_ok"]
                 & geo["bounds_ok"] & geo["endpoints_ok"])

    def sh(a, dtype=None):
        a = np.asarray(a) if dtype is None else np.asarray(a, dtype)
        return a.reshape(batch)

    return Certificate(
        certified=sh(certified), nofly_ok=sh(nofly_ok), clearance_ok=sh(clearance_ok),
        **{k: sh(geo[k]) for k in ("turn_ok", "turn_defined", "climb_ok", "length_ok", "bounds_ok",
                                   "endpoints_ok")},
        nofly_margin=sh(nofly_margin, float), nofly_segment=sh(nofly_segment, int),
        nofly_zone=sh(nofly_zone, int),
        clearance_margin=sh(ter.margin, float), clearance_min=sh(ter.cmin, float),
        clearance_at=sh(clearance_at, float), clearance_segment=sh(ter.segment, int),
        clearance_required=sh(ter.required, float),
        **{k: sh(geo[k], float) for k in ("turn_max_deg", "climb_max_deg", "seg_len_min",
                                          "seg_len_max", "bounds_excess", "endpoints_error")},
        **{k: sh(geo[k], int) for k in ("turn_at", "climb_at", "seg_len_min_at", "seg_len_max_at")},
        limits=limits,
        method=method,
    )


def _terrain(p64, scenario, h_min, tol):
    """The terrain proof for the scenario's terrain type, and its description."""
    B = p64.shape[0]
    terrain = to64(scenario.terrain)
    if B == 0:
        z = np.zeros(0)
        return _Terrain(z, np.zeros(0, int), z, z, z), ""
    if isinstance(terrain, GridTerrain):
        return (_grid_terrain(p64, terrain, h_min),
                "grid: exact minimum of the piecewise-quadratic clearance between grid lines")
    n0 = max(1, int(scenario.n_samples_safe))
    return (_analytic_terrain(p64, terrain, h_min, n0, tol),
            f"analytic: curvature bound per interval, halved until within the tolerance "
            f"(at most {float(np.max(tol)):.3g} {scenario.units}) of the lowest point")


def _geometry(p64, scenario, sc, l_max, tol) -> dict:
    """Turn, climb, segment lengths, box and end points, with their worst values."""
    B = p64.shape[0]
    rows = np.arange(B)
    d = p64[:, 1:] - p64[:, :-1]
    seg_len = np.linalg.norm(d, axis=-1)
    hlen = np.linalg.norm(d[..., :2], axis=-1)
    u, w = d[:, :-1, :2], d[:, 1:, :2]
    nn = hlen[:, :-1] * hlen[:, 1:]
    cos_t = np.divide((u * w).sum(-1), nn, out=np.ones_like(nn), where=nn > 0)
    turn = np.degrees(np.arccos(np.clip(cos_t, -1, 1)))
    # A leg with no horizontal extent (a repeated waypoint, a vertical leg) has no heading,
    # so the turns at both its ends are unknown: a plane that flies it may leave in any
    # direction. Count them as the worst turn, 180 deg, so such a path is never certified.
    # "No extent" is within the length tolerance: below it the heading is rounding noise.
    flat = hlen <= tol[:, None]
    undefined = flat[:, :-1] | flat[:, 1:]
    turn = np.where(undefined, 180.0, turn)
    climb = np.degrees(np.arctan2(np.abs(d[..., 2]), hlen))
    out = {}
    out["turn_at"] = np.argmax(turn, axis=-1) if B else np.zeros(0, int)
    out["turn_max_deg"] = turn[rows, out["turn_at"]]
    out["climb_at"] = np.argmax(climb, axis=-1) if B else np.zeros(0, int)
    out["climb_max_deg"] = climb[rows, out["climb_at"]]
    out["turn_defined"] = ~undefined.any(axis=-1)
    # Even a theta_max of 180 deg (a Scenario built in code) must not pass an unknown turn.
    out["turn_ok"] = (out["turn_max_deg"] <= math.degrees(sc["theta_max"]) + _ANGLE_TOL_DEG) & out["turn_defined"]
    out["turn_at"] = np.where(out["turn_defined"], out["turn_at"],
                              np.argmax(undefined, axis=-1) if B else out["turn_at"])
    out["climb_ok"] = out["climb_max_deg"] <= math.degrees(sc["alpha_max"]) + _ANGLE_TOL_DEG
    out["turn_at"] = out["turn_at"] + 1
    out["seg_len_min_at"] = np.argmin(seg_len, axis=-1) if B else np.zeros(0, int)
    out["seg_len_max_at"] = np.argmax(seg_len, axis=-1) if B else np.zeros(0, int)
    out["seg_len_min"] = seg_len[rows, out["seg_len_min_at"]]
    out["seg_len_max"] = seg_len[rows, out["seg_len_max_at"]]
    out["length_ok"] = (out["seg_len_min"] >= sc["l_min"] - tol) & (out["seg_len_max"] <= l_max + tol)
    lo = np.asarray(scenario.lower, np.float64)
    hi = np.asarray(scenario.upper, np.float64)
    free = p64[:, 1:-1]
    excess = np.maximum(np.maximum(lo - free, free - hi), 0).reshape(B, free[0].size if B else 0)
    out["bounds_excess"] = excess.max(axis=-1) if B else np.zeros(0)
    out["bounds_ok"] = out["bounds_excess"] <= tol
    start = np.asarray(scenario.start, np.float64)
    end = np.asarray(scenario.end, np.float64)
    err = np.maximum(np.linalg.norm(p64[:, 0] - start, axis=-1), np.linalg.norm(p64[:, -1] - end, axis=-1))
    out["endpoints_error"] = err
    # The end points are float32 in the scenario: allow their rounding, nothing more.
    out["endpoints_ok"] = err <= tol + 1e-6 * max(1.0, float(np.abs(np.concatenate([start, end])).max()))
    return out
