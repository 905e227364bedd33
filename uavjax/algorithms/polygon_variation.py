"""The preference-point mutation's polygon counterpart of Formula 18 (Shen et al., Drones
2021, Section 2.2.2), kept apart from :mod:`uavjax.algorithms.uav_variation`, which calls
the two functions here through a one-line hook each.

Formula 18 moves a waypoint that violates a no-fly zone towards a point on the rim of the
circle it is deepest in, at its bearing plus a Gaussian angle. For a polygon zone the
counterpart is a point on the polygon's boundary near the waypoint: the nearest boundary
point, moved along the ring by a Gaussian share of the perimeter
(:func:`uavjax.polygons.boundary_point`). With both kinds present the zone the waypoint is
relatively deepest in wins, on one scale: ``d / r`` for a circle, ``1 - depth / rho`` inside
and ``1 + dist / rho`` outside for a polygon (both 1 on the boundary, 0 at the deepest point).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax import polygons as PG

__all__ = ["zone_point", "outside_polygons", "SPREAD"]

SPREAD = 0.125  # Gaussian share of the perimeter, about the circle's spread of one radian / 8


def _circle_ratio(xy: jax.Array, scenario) -> jax.Array:
    if scenario.zones_r.shape[0] == 0:
        return jnp.full(xy.shape[0], jnp.inf)
    d = jnp.linalg.norm(xy[:, None, :] - scenario.zones_xy, axis=-1)
    r = scenario.zones_r
    return jnp.min(jnp.where(r > 0, d / jnp.where(r > 0, r, 1.0), jnp.inf), axis=1)


def zone_point(key: jax.Array, xy: jax.Array, circle_point: jax.Array, scenario,
               margin: float = 0.0) -> jax.Array:
    """Formula 18's preference point for waypoints ``xy (N, 2)`` with polygon zones too:
    ``circle_point`` (the circles' Formula 18) where a circle is the relatively deepest zone,
    else the polygon boundary point. Without polygons it returns ``circle_point``."""
    if PG.n_polygons(scenario) == 0:
        return circle_point
    rel = PG.relative_depth(xy, scenario.poly_xy, scenario.poly_rho)  # (N, P)
    k = jnp.argmin(rel, axis=1)
    poly_pt = PG.boundary_point(key, xy, scenario.poly_xy, scenario.poly_rho, k,
                                spread=SPREAD, margin=margin)
    use_poly = jnp.min(rel, axis=1) < _circle_ratio(xy, scenario)
    return jnp.where(use_poly[:, None], poly_pt, circle_point)


def outside_polygons(xy: jax.Array, scenario) -> jax.Array:
    """True where the points ``(..., 2)`` lie outside every polygon zone."""
    if PG.n_polygons(scenario) == 0:
        return jnp.ones(xy.shape[:-1], bool)
    return ~jnp.any(PG.inside(xy, scenario.poly_xy), axis=-1)
