"""Random solvable maps, each with a witness: a certified feasible path built geometrically.

:func:`generate` draws Gaussian peaks (Formula 3 terrain on the paper's base ``h1``), no-fly
zones and a start and end under :class:`MapSettings`, builds a :class:`~uavjax.scenarios.Scenario`
(through :func:`uavjax.scenarios.make`) and a witness path: the shortest route around the
zones (:mod:`uavjax.routes`: tangent lines and arcs, with a clearance margin outside every
zone), resampled to ``N_w`` waypoints, flown ``h_min`` plus a margin above the highest ground
beneath each segment and raised to the climb limit. The witness must pass
:func:`uavjax.problem.certify` and have zero violation under the ``"safe"`` model; a map
without one is drawn again (up to ``max_attempts`` times, then :class:`MapError`).

Everything here is NumPy (one map at a time); the same seed and settings give the same map.
:func:`to_toml` writes a map as a scenario file (``docs/scenario-files.md``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavjax import routes
from uavjax.scenario_file import MAX_MAGNITUDE
from uavjax.scenarios import Scenario, make, separation_problem
from uavjax.terrain import F32_TINY, analytic

__all__ = ["MapSettings", "MapError", "Map", "generate", "generate_many", "to_toml",
           "pad_peaks", "pad_zones", "check_path", "witness", "PLACEMENTS"]

#: Where start and end go: opposite corners of the box (a random diagonal), anywhere in the box
#: at least half the diagonal apart, or at ``start_xy`` / ``end_xy``.
PLACEMENTS = ("corners", "random", "fixed")


class MapError(ValueError):
    """Invalid settings (the message names the field) or no solvable map found."""


@dataclasses.dataclass(frozen=True)
class MapSettings:
    """What a random map may hold. Ranges are ``(low, high)``, drawn uniformly (counts as
    integers, both ends included).

    Attributes:
      size: box extent in x and y (the box is ``[0, size[0]] x [0, size[1]] x [0, z_max]``).
      z_max: ceiling ``Z_max``.
      n_peaks, peak_height, peak_L: number of peaks, their height ``h`` and contour
        parameters ``L1``, ``L2`` (Formula 3: ``h exp(-(x - o1)^2 / L1 - (y - o2)^2 / L2)``).
      n_zones, zone_radius: number of no-fly zones and their radii.
      zone_overlap: zones may overlap one another (they then act as one obstacle).
      zone_gap: least distance of a zone's edge from the start and the end.
      placement: one of :data:`PLACEMENTS`; ``corner_inset`` is the distance of the start and
        end from their corners; ``start_xy``/``end_xy`` for ``"fixed"``.
      start_agl: start altitude above the ground; ``end_agl``: end altitude above
        ``h_min`` over the ground.
      h_min, theta_max_deg, alpha_max_deg, l_min, l_max, n_waypoints, n_samples_safe: limits
        and sizes of the scenario (as in a scenario file).
      witness_margin: altitude margin of the witness above ``h_min``; ``zone_margin``: its
        clearance outside every zone.
      max_attempts: maps drawn before giving up.
    """

    size: tuple[float, float] = (300.0, 300.0)
    z_max: float = 4.0
    n_peaks: tuple[int, int] = (5, 9)
    peak_height: tuple[float, float] = (0.8, 2.8)
    peak_L: tuple[float, float] = (100.0, 300.0)
    n_zones: tuple[int, int] = (4, 8)
    zone_radius: tuple[float, float] = (20.0, 50.0)
    zone_overlap: bool = True
    zone_gap: float = 10.0
    placement: str = "corners"
    corner_inset: float = 1.0
    start_xy: tuple[float, float] | None = None
    end_xy: tuple[float, float] | None = None
    start_agl: float = 0.5
    end_agl: float = 0.5
    h_min: float = 0.5
    theta_max_deg: float = 60.0
    alpha_max_deg: float = 30.0
    l_min: float = 1.5
    l_max: float = 40.0
    n_waypoints: int = 20
    n_samples_safe: int = 20
    witness_margin: float = 0.15
    zone_margin: float = 0.5
    max_attempts: int = 50

    def __post_init__(self) -> None:
        _validate(self)


def _fail(field: str, what: str) -> MapError:
    return MapError(f"map settings: {field}: {what}")


# A value that must be > 0 must stay > 0 in the compiled model, as in a scenario file: XLA on
# CPU flushes float32 subnormals to 0.
_TINY_WHY = f"must be >= {F32_TINY:.3g} in float32 (smaller values are flushed to 0)"


def _normal(v: float) -> bool:
    return float(np.float32(v)) >= F32_TINY


def _range(s: MapSettings, field: str, integer: bool, lo: float, lo_open: bool = False) -> None:
    v = getattr(s, field)
    if not (isinstance(v, (tuple, list)) and len(v) == 2):
        raise _fail(field, f"must be a pair (low, high), got {v!r}")
    for x in v:
        ok_type = isinstance(x, int) if integer else isinstance(x, (int, float))
        if isinstance(x, bool) or not ok_type or not math.isfinite(x):
            raise _fail(field, f"must hold {'integers' if integer else 'finite numbers'}, got {v!r}")
        if x < lo or (lo_open and x == lo):
            raise _fail(field, f"values must be {'>' if lo_open else '>='} {lo:g}, got {v!r}")
        if lo == 0 and lo_open and not _normal(x):
            raise _fail(field, _TINY_WHY + f", got {v!r}")
    if v[0] > v[1]:
        raise _fail(field, f"low {v[0]:g} > high {v[1]:g}")


def _number(s: MapSettings, field: str, lo: float | None = None, hi: float | None = None,
            open_: bool = False) -> None:
    v = getattr(s, field)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _fail(field, f"must be a finite number, got {v!r}")
    if lo is not None and (v < lo or (open_ and v == lo)):
        raise _fail(field, f"must be {'>' if open_ else '>='} {lo:g}, got {v:g}")
    if lo == 0 and open_ and not _normal(v):
        raise _fail(field, _TINY_WHY + f", got {v:g}")
    if hi is not None and (v > hi or (open_ and v == hi)):
        raise _fail(field, f"must be {'<' if open_ else '<='} {hi:g}, got {v:g}")


def _validate(s: MapSettings) -> None:
    if not (isinstance(s.size, (tuple, list)) and len(s.size) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v <= MAX_MAGNITUDE
                    and _normal(v) for v in s.size)):
        raise _fail("size", f"must be two numbers in [{F32_TINY:.3g}, {MAX_MAGNITUDE:g}] (as a "
                            f"scenario file's coordinates), got {s.size!r}")
    _number(s, "z_max", 0, MAX_MAGNITUDE, open_=True)
    _range(s, "n_peaks", True, 0)
    _range(s, "peak_height", False, 0)
    _range(s, "peak_L", False, 0, lo_open=True)
    _range(s, "n_zones", True, 0)
    _range(s, "zone_radius", False, 0, lo_open=True)
    if not isinstance(s.zone_overlap, bool):
        raise _fail("zone_overlap", f"must be true or false, got {s.zone_overlap!r}")
    for f in ("zone_gap", "corner_inset", "start_agl", "end_agl", "h_min",
              "witness_margin", "zone_margin"):
        _number(s, f, 0)
    # A leg of length 0 has no heading, so the turns at its ends could not be checked.
    _number(s, "l_min", 0, open_=True)
    _number(s, "theta_max_deg", 0, 180, open_=True)
    _number(s, "alpha_max_deg", 0, 90, open_=True)
    _number(s, "l_max", s.l_min, open_=True)
    for f, lo in (("n_waypoints", 3), ("n_samples_safe", 1), ("max_attempts", 1)):
        v = getattr(s, f)
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise _fail(f, f"must be an integer >= {lo}, got {v!r}")
    if s.placement not in PLACEMENTS:
        raise _fail("placement", f"must be one of {', '.join(PLACEMENTS)}, got {s.placement!r}")
    if s.placement == "fixed":
        for f in ("start_xy", "end_xy"):
            v = getattr(s, f)
            if not (isinstance(v, (tuple, list)) and len(v) == 2
                    and all(0 <= float(v[i]) <= s.size[i] for i in range(2))):
                raise _fail(f, f"placement 'fixed' needs a point (x, y) inside the box, got {v!r}")
        why = separation_problem((*s.start_xy, 0.0), (*s.end_xy, 0.0), (0.0, 0.0, 0.0), (*s.size, s.z_max))
        if why:
            raise _fail("end_xy", why.replace("path.start", "start_xy"))
    if 2 * s.corner_inset >= min(s.size):
        raise _fail("corner_inset", f"{s.corner_inset:g} leaves no room in a box of {s.size!r}")
    if s.h_min + s.end_agl >= s.z_max:
        raise _fail("end_agl", f"h_min + end_agl = {s.h_min + s.end_agl:g} reaches z_max = {s.z_max:g}")
    diag = math.hypot(*s.size)
    if (s.n_waypoints - 1) * s.l_max < diag / 2:
        raise _fail("l_max", f"{s.n_waypoints - 1} legs of at most {s.l_max:g} cannot cross "
                             f"half the box diagonal ({diag / 2:.4g})")


@dataclasses.dataclass(frozen=True)
class Map:
    """A generated map: the ``scenario`` (safe model), its certified ``witness`` path
    ``(N_w, 3)``, the ``seed`` and ``settings`` that made it and the ``attempts`` (maps drawn,
    the last one kept)."""

    scenario: Scenario
    witness: np.ndarray
    seed: int
    settings: MapSettings
    attempts: int


def _ends(rng: np.random.Generator, s: MapSettings) -> tuple[np.ndarray, np.ndarray]:
    size = np.asarray(s.size, np.float64)
    if s.placement == "fixed":
        return np.asarray(s.start_xy, np.float64), np.asarray(s.end_xy, np.float64)
    if s.placement == "corners":
        corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float64)
        k = int(rng.integers(4))
        a = corners[k] * (size - 2 * s.corner_inset) + s.corner_inset
        b = corners[(k + 2) % 4] * (size - 2 * s.corner_inset) + s.corner_inset
        return a, b
    for _ in range(1000):
        a, b = rng.uniform(0, size), rng.uniform(0, size)
        if np.linalg.norm(a - b) >= 0.5 * np.linalg.norm(size):
            return a, b
    raise MapError("map settings: placement: cannot place start and end half a diagonal apart")


def _zones(rng: np.random.Generator, s: MapSettings, a: np.ndarray, b: np.ndarray) -> list | None:
    size = np.asarray(s.size, np.float64)
    n = int(rng.integers(s.n_zones[0], s.n_zones[1] + 1))
    out: list[tuple[float, float, float]] = []
    for _ in range(200 * max(n, 1)):
        if len(out) == n:
            break
        r = float(rng.uniform(*s.zone_radius))
        c = rng.uniform(0, size)
        if min(np.linalg.norm(c - a), np.linalg.norm(c - b)) < r + s.zone_gap:
            continue
        if not s.zone_overlap and any(math.dist(c, (x, y)) < r + q for x, y, q in out):
            continue
        out.append((float(c[0]), float(c[1]), r))
    return out if len(out) == n else None


def _draw(rng: np.random.Generator, s: MapSettings, name: str) -> Scenario | None:
    a, b = _ends(rng, s)
    zones = _zones(rng, s, a, b)
    if zones is None:
        return None
    # The map's zones are what its file holds: float32 values, so the model's circles are
    # exactly them (a float64 draw would be grown to cover its own rounding).
    zones = [tuple(float(np.float32(v)) for v in zone) for zone in zones]
    k = int(rng.integers(s.n_peaks[0], s.n_peaks[1] + 1))
    size = np.asarray(s.size, np.float64)
    peaks = {
        "h": rng.uniform(*s.peak_height, k),
        "o1": rng.uniform(0.1 * size[0], 0.9 * size[0], k),
        "o2": rng.uniform(0.1 * size[1], 0.9 * size[1], k),
        "L1": rng.uniform(*s.peak_L, k),
        "L2": rng.uniform(*s.peak_L, k),
    }
    # Round to what a scenario file holds (float32), then place the ends on that terrain.
    peaks = {key: np.asarray(v, np.float32).astype(np.float64) for key, v in peaks.items()}
    terrain = analytic(**peaks)
    g = routes.height_np(np.array([a[0], b[0]]), np.array([a[1], b[1]]), terrain)
    start = (a[0], a[1], float(g[0]) + s.start_agl)
    end = (b[0], b[1], float(g[1]) + s.h_min + s.end_agl)
    if end[2] >= s.z_max or start[2] >= s.z_max:
        return None
    return make(
        name=name, terrain=terrain, zones=zones, start=start, end=end,
        lower=(0.0, 0.0, 0.0), upper=(s.size[0], s.size[1], s.z_max), h_min=s.h_min,
        theta_max_deg=s.theta_max_deg, alpha_max_deg=s.alpha_max_deg, l_min=s.l_min,
        l_max=s.l_max, n_waypoints=s.n_waypoints, n_samples_safe=s.n_samples_safe,
        constraint_model="safe",
    )


#: Zones and peaks of the checked scenario are padded to these counts (zero-radius zones and
#: zero-height peaks change nothing), so that one compiled check serves most maps.
_CHECK_ZONES = 8
_CHECK_PEAKS = 9


def pad_zones(scenario: Scenario, count: int) -> Scenario:
    """``scenario`` with zero-radius zones appended up to ``count`` (none removed); no point
    is strictly inside a zero-radius zone, so nothing changes."""
    z = int(scenario.zones_r.shape[0])
    if z >= count:
        return scenario
    xy = np.concatenate([np.asarray(scenario.zones_xy).reshape(z, 2), np.zeros((count - z, 2))])
    r = np.concatenate([np.asarray(scenario.zones_r), np.zeros(count - z)])
    return scenario.replace(zones_xy=jnp.asarray(xy, jnp.float32), zones_r=jnp.asarray(r, jnp.float32))


def _cv(paths, scenario):
    from uavjax import problem

    return problem.evaluate(paths, scenario).cv


_cv_jit = jax.jit(_cv)


def check_path(path: np.ndarray, scenario: Scenario) -> bool:
    """``path`` passes :func:`~uavjax.problem.certify` and has zero violation under the
    scenario's own model (the safe model for generated maps). The model is evaluated on the
    scenario padded to fixed zone and peak counts, so that it compiles once for all maps of
    the same ``N_w``."""
    from uavjax import problem

    path = np.asarray(path, np.float64)[None]
    if not bool(problem.certify(path, scenario).certified[0]):
        return False
    # The name is static (a compile key) and means nothing to the check.
    padded = pad_peaks(pad_zones(scenario, _CHECK_ZONES), _CHECK_PEAKS).replace(name="")
    return float(np.asarray(_cv_jit(jnp.asarray(path, jnp.float32), padded))[0]) == 0.0


def witness(scenario: Scenario, margin: float = 0.15, zone_margin: float = 0.5) -> np.ndarray | None:
    """A certified feasible path of ``scenario`` along its shortest route around the zones,
    or ``None``. The altitude margin is doubled (twice) if the first try fails."""
    for m in (margin, 2 * margin, 4 * margin):
        for p in routes.geometric_paths(scenario, 1, margins=(m,), zone_margin=zone_margin):
            if check_path(p, scenario):
                return p
    return None


def generate(seed: int, settings: MapSettings | None = None, name: str | None = None) -> Map:
    """A random solvable map from ``seed`` (same seed and settings, same map).

    Raises:
      MapError: a seed that is not an integer >= 0, or no map with a witness in
        ``settings.max_attempts`` draws.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise _fail("seed", f"must be an integer >= 0, got {seed!r}")
    s = settings or MapSettings()
    rng = np.random.default_rng(seed)
    label = name or f"map-{seed}"
    for attempt in range(1, s.max_attempts + 1):
        scen = _draw(rng, s, label)
        if scen is None:
            continue
        w = witness(scen, s.witness_margin, s.zone_margin)
        if w is not None:
            return Map(scenario=scen, witness=w, seed=int(seed), settings=s, attempts=attempt)
    raise MapError(
        f"mapgen: no solvable map in {s.max_attempts} draws from seed {seed} (zones too large "
        f"or too many, or peaks above z_max - h_min?); change the settings or max_attempts")


def generate_many(seeds: Any, settings: MapSettings | None = None) -> list[Map]:
    """:func:`generate` for every seed."""
    return [generate(int(sd), settings) for sd in seeds]


def pad_peaks(scenario: Scenario, count: int) -> Scenario:
    """``scenario`` with zero-height peaks appended up to ``count`` (none removed): each adds
    exactly 0, and maps with different peak counts share compiled code. The heights agree to
    float32 rounding, not always bit for bit: the program compiled for more peaks may round
    a sum or an exponential of the others differently (by an ulp)."""
    t = scenario.terrain
    k = int(t.h.shape[0])
    if k >= count:
        return scenario
    pad = count - k
    fill = {"h": 0.0, "o1": 0.0, "o2": 0.0, "L1": 1.0, "L2": 1.0}
    cols = {f: np.concatenate([np.asarray(getattr(t, f)), np.full(pad, v)]) for f, v in fill.items()}
    return scenario.replace(terrain=analytic(**cols))


def _num(v: float) -> str:
    return repr(float(v))


def to_toml(m: Map | Scenario, comment: str | None = None) -> str:
    """A scenario file (``docs/scenario-files.md``) of a generated map; loading it gives the
    same scenario (every number is written as the exact float32 value)."""
    scen = m.scenario if isinstance(m, Map) else m
    s = m.settings if isinstance(m, Map) else None
    theta = s.theta_max_deg if s else math.degrees(float(scen.theta_max))
    alpha = s.alpha_max_deg if s else math.degrees(float(scen.alpha_max))
    t = scen.terrain
    lines = []
    if comment:
        lines += [f"# {c}" for c in comment.splitlines()]
    lines += [f'name = "{scen.name}"', f'constraint_model = "{scen.constraint_model}"',
              f'units = "{scen.units}"', "", "zones = ["]
    for (x, y), r in zip(np.asarray(scen.zones_xy), np.asarray(scen.zones_r), strict=True):
        if r > 0:
            lines.append(f"  {{ x = {_num(x)}, y = {_num(y)}, r = {_num(r)} }},")
    vec = lambda a: "[" + ", ".join(_num(v) for v in np.asarray(a)) + "]"  # noqa: E731
    lines += ["]", "", "[path]", f"start = {vec(scen.start)}", f"end = {vec(scen.end)}",
              f"n_waypoints = {scen.n_waypoints}", f"n_samples = {scen.n_samples}",
              f"n_samples_safe = {scen.n_samples_safe}", "", "[bounds]",
              f"lower = {vec(scen.lower)}", f"upper = {vec(scen.upper)}", "", "[limits]",
              f"h_min = {_num(scen.h_min)}", f"theta_max_deg = {_num(theta)}",
              f"alpha_max_deg = {_num(alpha)}", f"l_min = {_num(scen.l_min)}",
              f"l_max = {_num(scen.l_max)}", "", "[terrain]", 'type = "peaks"', "peaks = ["]
    for h, o1, o2, l1, l2 in zip(*(np.asarray(a) for a in t), strict=True):
        if h > 0:
            lines.append(f"  {{ h = {_num(h)}, o1 = {_num(o1)}, o2 = {_num(o2)}, "
                         f"L1 = {_num(l1)}, L2 = {_num(l2)} }},")
    if not any(np.asarray(t.h) > 0):  # a file needs at least one peak; this one adds 0
        lines.append("  { h = 0.0, o1 = 0.0, o2 = 0.0, L1 = 1.0, L2 = 1.0 },")
    lines.append("]")
    return "\n".join(lines) + "\n"
