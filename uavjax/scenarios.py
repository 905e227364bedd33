"""Scenarios: terrain, no-fly zones, start, end, box and limits, as one immutable pytree.

A :class:`Scenario` is a registered dataclass: its arrays are pytree leaves (so it passes into
``jit``/``vmap`` as data, not as baked-in constants) and its sizes and switches
(``n_waypoints``, ``n_samples``, ``constraint_model``, ...) are static metadata, part of the
compiled function's cache key.

The paper's three scenarios (Shen et al., Drones 2021, Section 4.1, Tables 1-3, as read in
``docs/paper-notes.md``) are built in: :func:`get` and :func:`names`. Scenario files (TOML)
are read by :func:`load` (:mod:`uavjax.scenario_file`); the three built-ins also ship as ``uavjax/data/scenarioN.toml``.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.terrain import F32_TINY, AnalyticTerrain, GridTerrain, analytic, round_up_f32

__all__ = [
    "Scenario",
    "ScenarioError",
    "get",
    "names",
    "load",
    "equal",
    "make",
    "data_file",
    "CONSTRAINT_MODELS",
    "MIN_SEPARATION",
    "check",
    "check_model",
]

CONSTRAINT_MODELS = ("paper", "safe")


def _static(default: Any = dataclasses.MISSING) -> Any:
    return dataclasses.field(default=default, metadata={"static": True})


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True, eq=False)
class Scenario:
    """One planning problem.

    Data fields (float32 arrays, pytree leaves):
      terrain: :class:`~uavjax.terrain.AnalyticTerrain` or :class:`~uavjax.terrain.GridTerrain`.
      zones_xy: no-fly zone centres ``(Z, 2)`` (``Z`` may be 0); zones are vertical cylinders
        that cannot be overflown.
      zones_r: their radii ``(Z,)``.
      start, end: fixed first and last waypoints ``(3,)``.
      lower, upper: box ``(3,)`` of every free waypoint's ``(x, y, z)``; ``upper[2]`` is
        ``Z_max``.
      h_min: terrain clearance; theta_max: turn limit; alpha_max: climb limit (both RADIANS);
      l_min, l_max: segment length limits (``l_max`` only in the ``safe`` model).
      poly_xy, poly_n, poly_rho: polygon no-fly zones (:mod:`uavjax.polygons`): vertices
        ``(P, V, 2)`` counter-clockwise, padded with each ring's vertex 0, their counts
        ``(P,)`` (float32 like every leaf) and depth scales ``(P,)``; ``P = 0`` by default.

    Static fields:
      name; n_waypoints ``N_w`` (start and end included); n_samples ``N_m`` (paper model,
      per segment); constraint_model ``"paper"`` or ``"safe"``; literal_g3 (Formula 9 as
      printed); n_samples_safe (terrain samples per segment in the safe model); origin
      ``(lat_deg, lon_deg, alt)`` of the local ``(0, 0, 0)`` or ``None``; units of x, y, z;
      placement_warning: why the local frame is only approximately where ``origin`` puts it
      on the Earth ("" when it is exact): every export then carries it; zone_names,
      polygon_names: what the exports call each zone (the files' names; fewer names than
      zones: the rest are numbered).

    Equality is identity (``eq=False``: the fields are arrays); compare with :func:`equal`.
    """

    terrain: AnalyticTerrain | GridTerrain
    zones_xy: jax.Array
    zones_r: jax.Array
    start: jax.Array
    end: jax.Array
    lower: jax.Array
    upper: jax.Array
    h_min: jax.Array
    theta_max: jax.Array
    alpha_max: jax.Array
    l_min: jax.Array
    l_max: jax.Array
    name: str = _static()
    n_waypoints: int = _static(20)
    n_samples: int = _static(5)
    constraint_model: str = _static("paper")
    literal_g3: bool = _static(False)
    n_samples_safe: int = _static(20)
    origin: tuple | None = _static(None)
    units: str = _static("km")
    placement_warning: str = _static("")
    zone_names: tuple = _static(())
    polygon_names: tuple = _static(())
    # Polygon no-fly zones (uavjax.polygons): vertices (P, V, 2) padded with each ring's
    # vertex 0, vertex counts (P,), depth scales (P,). Data leaves; none by default.
    poly_xy: Any = dataclasses.field(default_factory=lambda: np.zeros((0, 8, 2), np.float32))
    poly_n: Any = dataclasses.field(default_factory=lambda: np.zeros((0,), np.float32))
    poly_rho: Any = dataclasses.field(default_factory=lambda: np.zeros((0,), np.float32))

    @property
    def n_free(self) -> int:
        """Number of free waypoints, ``N_w - 2``."""
        return self.n_waypoints - 2

    @property
    def n_var(self) -> int:
        """Number of decision variables, ``3 (N_w - 2)``."""
        return 3 * (self.n_waypoints - 2)

    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (e.g. ``constraint_model="safe"``)."""
        return dataclasses.replace(self, **changes)


def equal(a: Scenario, b: Scenario) -> bool:
    """True iff ``a`` and ``b`` have the same static fields and bit-equal arrays."""
    la, ta = jax.tree_util.tree_flatten(a)
    lb, tb = jax.tree_util.tree_flatten(b)
    if ta != tb:
        return False
    return all(
        np.asarray(u).shape == np.asarray(v).shape
        and np.asarray(u).dtype == np.asarray(v).dtype
        and np.array_equal(np.asarray(u), np.asarray(v))
        for u, v in zip(la, lb, strict=True)
    )


def _f32(a: Any, shape: tuple | None = None) -> jax.Array:
    arr = np.asarray(a, dtype=np.float32)
    if shape is not None:
        arr = arr.reshape(shape)
    return jnp.asarray(arr)


def covering_circles(zones: Any) -> tuple[np.ndarray, np.ndarray]:
    """Circles ``[(x, y, r), ...]`` as float32 ``(Z, 2)`` centres and ``(Z,)`` radii, each
    model circle holding the circle as given: the centre is rounded to float32 and the radius
    grown by the distance it moved, then rounded up. At coordinates of a few hundred units the
    centre moves by micro-units, but a projected frame in metres (eastings of 4e6) loses up to
    0.25 m, and a model zone that small of the given one would certify a path through its
    edge. Exact float32 input (every built-in map) is kept bit for bit."""
    z = np.asarray(zones, dtype=np.float64).reshape(-1, 3)
    xy = z[:, :2].astype(np.float32)
    moved = np.hypot(*(z[:, :2] - xy.astype(np.float64)).T) if len(z) else np.zeros(0)
    return xy.reshape(-1, 2), round_up_f32(z[:, 2] + moved).reshape(-1)


def make(
    *,
    name: str,
    terrain: AnalyticTerrain | GridTerrain,
    zones: Any = (),
    start: Any,
    end: Any,
    lower: Any,
    upper: Any,
    h_min: float,
    theta_max_deg: float,
    alpha_max_deg: float,
    l_min: float,
    l_max: float,
    n_waypoints: int = 20,
    n_samples: int = 5,
    n_samples_safe: int = 20,
    constraint_model: str = "paper",
    literal_g3: bool = False,
    origin: tuple | None = None,
    units: str = "km",
    polygons: Any = (),
    placement_warning: str = "",
    zone_names: Any = (),
    polygon_names: Any = (),
) -> Scenario:
    """Build a :class:`Scenario` from plain numbers (angles in DEGREES, zones as
    ``[(x, y, r), ...]``, polygon zones as counter-clockwise rings ``[(n_i, 2), ...]``).
    Every array is cast to float32 the same way, so a built-in and a file describing it give
    bit-equal scenarios."""
    check_model(constraint_model)
    zones_xy, zones_r = covering_circles(zones)
    return Scenario(
        terrain=terrain,
        zones_xy=jnp.asarray(zones_xy),
        zones_r=jnp.asarray(zones_r),
        start=_f32(start, (3,)),
        end=_f32(end, (3,)),
        lower=_f32(lower, (3,)),
        upper=_f32(upper, (3,)),
        h_min=_f32(h_min, ()),
        theta_max=_f32(math.radians(float(theta_max_deg)), ()),
        alpha_max=_f32(math.radians(float(alpha_max_deg)), ()),
        l_min=_f32(l_min, ()),
        l_max=_f32(l_max, ()),
        name=str(name),
        n_waypoints=int(n_waypoints),
        n_samples=int(n_samples),
        constraint_model=constraint_model,
        literal_g3=bool(literal_g3),
        n_samples_safe=int(n_samples_safe),
        origin=None if origin is None else tuple(origin),
        units=str(units),
        placement_warning=str(placement_warning),
        zone_names=tuple(str(n) for n in zone_names),
        polygon_names=tuple(str(n) for n in polygon_names),
        **_poly_fields(polygons),
    )


def covering_polygons(polygons: Any) -> list[np.ndarray]:
    """Polygon rings whose float32 form holds the ring as given: a ring whose vertices
    float32 moves (by up to ``d``) is grown outwards by ``2.01 d`` (the move, and the grown
    ring's own rounding) with mitred corners (shapely, the geo extra; without it such a ring
    is refused). Exact float32 rings (a zones file's, in a frame centred on the map, up to
    mm; every ring built from float32 values) are kept as given."""
    out = []
    for k, ring in enumerate(polygons):
        r = np.asarray(ring, np.float64).reshape(-1, 2)
        move = float(np.max(np.hypot(*(r - r.astype(np.float32).astype(np.float64)).T))) if r.size else 0.0
        if move > 0:
            from uavjax.geo import GeoError
            from uavjax.geo.zones import _grown, _ring_ccw

            try:
                r = _ring_ccw(_grown(np.vstack([r, r[:1]]), 2.01 * move))
            except GeoError as e:  # the geo extra missing
                raise ValueError(f"polygon {k}: float32 moves its vertices by up to {move:.3g}, and "
                                 f"growing it to cover that needs shapely ({e}); give its vertices "
                                 "relative to a nearby origin") from None
        out.append(r)
    return out


def _poly_fields(polygons: Any) -> dict:
    if polygons is None or len(polygons) == 0:
        return {}
    from uavjax.polygons import pack

    xy, n, rho = pack(covering_polygons(polygons))
    return {"poly_xy": jnp.asarray(xy), "poly_n": jnp.asarray(n, jnp.float32), "poly_rho": jnp.asarray(rho)}


# Table 1 as reconstructed in the notes (rows 1-4 lost L2 in extraction: L2 = L1 there).
PAPER_PEAKS = {
    "h": (0.70, 1.75, 1.80, 2.34, 2.50, 3.20, 2.50),
    "o1": (50.0, 160.0, 70.0, 130.0, 100.0, 100.0, 175.0),
    "o2": (60.0, 100.0, 30.0, 20.0, 160.0, 100.0, 170.0),
    "L1": (140.0, 170.0, 170.0, 160.0, 220.0, 280.0, 220.0),
    "L2": (140.0, 170.0, 170.0, 160.0, 280.0, 150.0, 280.0),
}

# Table 2: no-fly zones (x, y, r).
PAPER_ZONES = {
    "scenario1": (),
    "scenario2": ((100, 255, 50), (240, 150, 50), (100, 100, 25), (225, 250, 25)),
    "scenario3": (
        (120, 240, 50), (175, 75, 50), (225, 250, 45), (50, 175, 35),
        (240, 150, 35), (75, 60, 25), (170, 170, 25), (100, 100, 25),
    ),
}

# Shared settings of the paper's scenarios (Section 4.1, Table 3; Z_max = 4 per the notes).
PAPER_SETTINGS = {
    "start": (1.0, 1.0, 0.5),
    "end": (300.0, 300.0, 1.0),
    "lower": (0.0, 0.0, 0.0),
    "upper": (300.0, 300.0, 4.0),
    "h_min": 0.5,
    "theta_max_deg": 60.0,
    "alpha_max_deg": 30.0,
    "l_min": 1.5,
    "l_max": 40.0,
    "n_waypoints": 20,
    "n_samples": 5,
    "n_samples_safe": 20,
}


def names() -> list[str]:
    """Names of the built-in scenarios."""
    return list(PAPER_ZONES)


def _check_name(name: str) -> None:
    """A ValueError listing the built-ins unless ``name`` is one (and saying so when it is a
    file whose name does not end in .toml)."""
    if name not in PAPER_ZONES:
        hint = " (a file, but a scenario file's name must end in .toml)" if os.path.isfile(name) else ""
        raise ValueError(f"unknown scenario {name!r}{hint}; valid names: {', '.join(names())}")


def data_file(name: str) -> Path:
    """Path of the packaged TOML file of a built-in scenario (``uavjax/data/<name>.toml``)."""
    _check_name(name)
    return Path(__file__).parent / "data" / f"{name}.toml"


def get(name: str, constraint_model: str = "paper", literal_g3: bool = False) -> Scenario:
    """A built-in scenario (``"scenario1"``, ``"scenario2"``, ``"scenario3"``).

    Args:
      name: scenario name, see :func:`names`.
      constraint_model: ``"paper"`` (Formulas 5-11 as read in the notes, the default for the
        reproduction) or ``"safe"`` (exact segment-circle no-fly test, dense terrain samples,
        launch leg, ``L_max``, length-weighted f2).
      literal_g3: evaluate Formula 9 exactly as printed (see the notes' hypothesis).

    Raises:
      ValueError: unknown name (the message lists the valid ones) or constraint model.
    """
    _check_name(name)
    return make(
        name=name,
        terrain=analytic(**PAPER_PEAKS),
        zones=PAPER_ZONES[name],
        constraint_model=constraint_model,
        literal_g3=literal_g3,
        **PAPER_SETTINGS,
    )


class ScenarioError(ValueError):
    """A malformed scenario (file); the message names the file, the field and what is wrong."""


#: The start and the end must lie at least this share of the box's diagonal apart: f1
#: divides the path length by their distance.
MIN_SEPARATION = 1e-3


def check_model(model: Any) -> str:
    """``model`` if it is one of :data:`CONSTRAINT_MODELS`, else ``ValueError`` (the one
    place the constraint-model names are checked)."""
    if not isinstance(model, str) or model not in CONSTRAINT_MODELS:
        shown = repr(model) if len(repr(model)) <= 40 else repr(model)[:37] + "..."
        raise ValueError(f"constraint_model must be one of {', '.join(map(repr, CONSTRAINT_MODELS))}, got {shown}")
    return model


def separation_problem(start: Any, end: Any, lower: Any, upper: Any) -> str | None:
    """Why ``start`` and ``end`` are too close for the objectives (``None`` if they are not):
    their distance must be at least :data:`MIN_SEPARATION` of the box's diagonal."""
    dist = math.dist(map(float, start), map(float, end))
    need = MIN_SEPARATION * math.dist(map(float, lower), map(float, upper))
    if dist >= need and dist > 0:
        return None
    return (f"lies {dist:.6g} from path.start; the two must be at least {need:.6g} apart "
            f"({MIN_SEPARATION:g} of the box's diagonal: f1 divides by their distance)")


def check(scenario: Scenario) -> Scenario:
    """``scenario`` if its arrays are finite, ``l_min > 0``, ``0 < alpha_max < pi/2`` and its
    start and end far enough apart, else :class:`ScenarioError` naming the field (for
    scenarios built in code; files are checked, field by field, when they are loaded)."""
    for name in ("zones_xy", "zones_r", "start", "end", "lower", "upper", "h_min", "theta_max",
                 "alpha_max", "l_min", "l_max"):
        a = np.asarray(getattr(scenario, name), np.float64)
        if not np.all(np.isfinite(a)):
            raise ScenarioError(f"scenario {scenario.name!r}: {name}: must be finite, got {np.array2string(a, threshold=6)}")
    for name, leaf in zip(scenario.terrain._fields, scenario.terrain, strict=True):
        if not np.all(np.isfinite(np.asarray(leaf, np.float64))):
            raise ScenarioError(f"scenario {scenario.name!r}: terrain.{name}: has NaN or infinite values")
    # Every leg the model calls feasible is then at least l_min cos(alpha_max) > 0 long
    # horizontally: it has a heading, so certify can measure the turns at its ends.
    l_min = float(np.asarray(scenario.l_min, np.float64))
    if not float(np.float32(l_min)) >= F32_TINY:  # below it XLA on CPU computes with 0
        raise ScenarioError(f"scenario {scenario.name!r}: l_min: must be > 0 (a leg of length 0 has "
                            f"no heading, so its turns cannot be checked), got {l_min:g}")
    alpha = float(np.asarray(scenario.alpha_max, np.float64))
    if not 0 < alpha < math.pi / 2:
        raise ScenarioError(f"scenario {scenario.name!r}: alpha_max: must lie strictly between 0 and "
                            f"pi/2 radians (90 deg), got {alpha:.9g}")
    _check_limits(scenario)
    why = separation_problem(scenario.start, scenario.end, scenario.lower, scenario.upper)
    if why:
        raise ScenarioError(f"scenario {scenario.name!r}: end: {why}")
    if isinstance(scenario.terrain, AnalyticTerrain):
        why = h1_precision_problem(scenario.lower, scenario.upper, scenario.h_min)
        if why:
            raise ScenarioError(f"scenario {scenario.name!r}: bounds: {why}")
    return scenario


def _check_limits(scenario: Scenario) -> None:
    """The limits, counts, zones and box a scenario built in code must respect, each as the
    scenario files check it: under other values the safe model called paths feasible that
    ``certify`` refused (``h_min < 0``, ``l_max < 0``), or evaluated with no samples at all."""
    from uavjax.engine.inputs import is_integer

    def fail(field: str, what: str) -> None:
        raise ScenarioError(f"scenario {scenario.name!r}: {field}: {what}")

    f = {k: float(np.asarray(getattr(scenario, k), np.float64))
         for k in ("h_min", "theta_max", "l_min", "l_max")}
    if f["h_min"] < 0:
        fail("h_min", f"must be >= 0, got {f['h_min']:g}")
    if not 0 < f["theta_max"] < math.pi:
        fail("theta_max", f"must lie strictly between 0 and pi radians (180 deg), got {f['theta_max']:.9g}")
    if not f["l_max"] > f["l_min"]:
        fail("l_max", f"must be > l_min = {f['l_min']:g}, got {f['l_max']:g}")
    if not (is_integer(scenario.n_waypoints) and scenario.n_waypoints >= 3):
        fail("n_waypoints", f"must be an integer >= 3 (a start, an end and a free waypoint), got {scenario.n_waypoints!r}")
    for name in ("n_samples", "n_samples_safe"):
        n = getattr(scenario, name)
        if not (is_integer(n) and n >= 1):
            fail(name, f"must be an integer >= 1, got {n!r}")
    if scenario.units not in UNITS:
        fail("units", f"must be one of {', '.join(UNITS)}, got {scenario.units!r}")
    r = np.asarray(scenario.zones_r, np.float64).reshape(-1)
    if (r < 0).any():
        fail("zones_r", f"radius {float(r[np.argmax(r < 0)]):g} of zone {int(np.argmax(r < 0))} is negative")
    lo, hi = np.asarray(scenario.lower, np.float64), np.asarray(scenario.upper, np.float64)
    if not (lo[:2] < hi[:2]).all() or not lo[2] <= hi[2]:
        fail("upper", f"must exceed lower on x and y (and not lie below it on z), got lower "
                      f"{lo.tolist()}, upper {hi.tolist()}")
    for key in ("start", "end"):
        pt = np.asarray(getattr(scenario, key), np.float64)
        if not ((lo[:2] <= pt[:2]) & (pt[:2] <= hi[:2])).all():
            fail(key, f"{pt.tolist()} lies outside the box x {lo[0]:g}..{hi[0]:g}, y {lo[1]:g}..{hi[1]:g}")


#: The length units a scenario's coordinates may be in (its exports convert them to metres).
UNITS = ("km", "m")


def h1_precision_problem(lower, upper, h_min: float) -> str:
    """Why an analytic map over the box ``lower``..``upper`` cannot be modelled in float32
    (``""`` if it can): its base surface ``h1`` is a sum of sines of ``x / 16`` and ``y / 36``,
    whose float32 arguments lose precision far from the origin (1.5 cm at eastings of 4e6 m);
    where that error (:func:`uavjax.terrain.h1_error_bound`) could exceed what the safe
    model's margin and certify's tolerance allow together, a path the model calls feasible
    could fail certify (by 1.6 cm, seen)."""
    from uavjax.terrain import h1_error_bound
    from uavjax.terrain_bounds import FLOAT_MARGIN

    lo, hi = np.asarray(lower, np.float64), np.asarray(upper, np.float64)
    x_max, y_max = max(abs(lo[0]), abs(hi[0])), max(abs(lo[1]), abs(hi[1]))
    err = h1_error_bound(x_max, y_max)
    h_min = float(h_min)
    allowed = FLOAT_MARGIN * max(1.0, h_min) + 1e-6 * max(1.0, abs(hi[2]) + h_min)
    if err <= allowed:
        return ""
    why = ("float32 cannot compute its base surface h1 there (sines of arguments past 1e5)"
           if math.isinf(err) else f"its base surface h1 is computed in float32 to within "
           f"{err:.3g} only, more than the model's float32 allowance ({allowed:.3g})")
    return (f"analytic terrain at coordinates up to |x| = {x_max:.6g}, |y| = {y_max:.6g}: {why}; "
            "write coordinates relative to a nearby origin")


def is_file_name(name: str) -> bool:
    """Whether the scenario ``name`` is a file (``.toml``, any case) rather than a built-in."""
    return name.lower().endswith(".toml")


def load(path: Any) -> Scenario:
    """Read a scenario file (TOML); see :func:`uavjax.scenario_file.load`."""
    from uavjax.scenario_file import load as _load

    return _load(path)
