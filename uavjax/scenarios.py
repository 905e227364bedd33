"""Scenarios: terrain, no-fly zones, start, end, box and limits, as one immutable pytree.

A :class:`Scenario` is a registered dataclass: its arrays are pytree leaves (so it passes into
``jit``/``vmap`` as data, not as baked-in constants) and its sizes and switches
(``n_waypoints``, ``n_samples``, ``constraint_model``, ...) are static metadata, part of the
compiled function's cache key.

The paper's three scenarios (Shen et al., Drones 2021, Section 4.1, Tables 1-3, as read in
``docs/paper-notes.md``) are built in: :func:`get` and :func:`names`. Scenario files (TOML)
are read by :func:`load`; the three built-ins also ship as ``uavjax/data/scenarioN.toml``.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from uavjax.terrain import AnalyticTerrain, GridTerrain, analytic, grid, height

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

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
      ``(lat_deg, lon_deg, alt)`` of the local ``(0, 0, 0)`` or ``None``; units of x, y, z.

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
) -> Scenario:
    """Build a :class:`Scenario` from plain numbers (angles in DEGREES, zones as
    ``[(x, y, r), ...]``, polygon zones as counter-clockwise rings ``[(n_i, 2), ...]``).
    Every array is cast to float32 the same way, so a built-in and a file describing it give
    bit-equal scenarios."""
    if constraint_model not in CONSTRAINT_MODELS:
        raise ValueError(f"constraint_model must be one of {CONSTRAINT_MODELS}, got {constraint_model!r}")
    z = np.asarray(zones, dtype=np.float64).reshape(-1, 3)
    return Scenario(
        terrain=terrain,
        zones_xy=_f32(z[:, :2], (-1, 2)),
        zones_r=_f32(z[:, 2], (-1,)),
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
        **_poly_fields(polygons),
    )


def _poly_fields(polygons: Any) -> dict:
    if polygons is None or len(polygons) == 0:
        return {}
    from uavjax.polygons import pack

    xy, n, rho = pack(polygons)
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


def data_file(name: str) -> Path:
    """Path of the packaged TOML file of a built-in scenario (``uavjax/data/<name>.toml``)."""
    if name not in PAPER_ZONES:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(names())}")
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
    if name not in PAPER_ZONES:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(names())}")
    return make(
        name=name,
        terrain=analytic(**PAPER_PEAKS),
        zones=PAPER_ZONES[name],
        constraint_model=constraint_model,
        literal_g3=literal_g3,
        **PAPER_SETTINGS,
    )


class ScenarioError(ValueError):
    """A malformed scenario file; the message names the file, the field and what is wrong."""


# ----------------------------------------------------------------------------- scenario files
#
# The format is documented in docs/scenario-files.md. Every check below raises ScenarioError
# with "<file>: <field>: <what is wrong>"; fields are dotted TOML paths ("limits.h_min",
# "zones[2].r", "terrain.peaks[0].L1").

_UNITS = ("km", "m")
_KEYS = {
    "": {"name", "constraint_model", "literal_g3", "units", "origin", "path", "bounds",
         "limits", "terrain", "zones", "crs", "zones_file"},
    "origin": {"lat", "lon", "alt"},
    "path": {"start", "end", "n_waypoints", "n_samples", "n_samples_safe"},
    "bounds": {"lower", "upper"},
    "limits": {"h_min", "theta_max_deg", "alpha_max_deg", "l_min", "l_max"},
    "terrain.peaks": {"type", "peaks"},
    "terrain.grid": {"type", "file", "format", "xy_scale", "z_scale"},
    "terrain.geotiff": {"type", "file", "nodata", "resolution"},
    "peak": {"h", "o1", "o2", "L1", "L2"},
    "zone": {"x", "y", "r"},
}
_REQUIRED = {
    "": {"path", "bounds", "limits", "terrain"},
    "origin": {"lat", "lon"},
    "path": {"start", "end"},
    "bounds": {"lower", "upper"},
    "limits": {"h_min", "theta_max_deg", "alpha_max_deg", "l_min", "l_max"},
    "terrain.peaks": {"type", "peaks"},
    "terrain.grid": {"type", "file"},
    "terrain.geotiff": {"type", "file"},
    "peak": {"h", "o1", "o2", "L1", "L2"},
    "zone": {"x", "y", "r"},
}


class _File:
    """Typed access to a parsed TOML document, raising ScenarioError with file and field."""

    def __init__(self, path: Any) -> None:
        self.path = path

    def fail(self, field: str, what: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {field}: {what}")

    def table(self, value: Any, field: str, kind: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(field, f"must be a table, got {_tname(value)}")
        prefix = f"{field}." if field else ""
        unknown = sorted(set(value) - _KEYS[kind])
        if unknown:
            raise self.fail(prefix + unknown[0], f"unknown key (allowed here: {', '.join(sorted(_KEYS[kind]))})")
        missing = sorted(_REQUIRED[kind] - set(value))
        if missing:
            raise self.fail(prefix + missing[0], "missing required key")
        return value

    def number(self, value: Any, field: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, hi_open: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"must be a number, got {_tname(value)} {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(field, f"must be finite, got {value!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(field, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise self.fail(field, f"must be {'<' if hi_open else '<='} {hi:g}, got {v:g}")
        return v

    def integer(self, value: Any, field: str, lo: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"must be an integer, got {_tname(value)} {value!r}")
        if value < lo:
            raise self.fail(field, f"must be >= {lo}, got {value}")
        return int(value)

    def vec3(self, value: Any, field: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(field, f"must be an array of 3 numbers [x, y, z], got {value!r}")
        return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))

    def string(self, value: Any, field: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(field, f"must be a string, got {_tname(value)} {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(field, f"must be one of {', '.join(repr(c) for c in choices)}, got {value!r}")
        return value

    def boolean(self, value: Any, field: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(field, f"must be true or false, got {_tname(value)} {value!r}")
        return value


def _tname(v: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


def _read_grid(f: _File, t: dict, base: Any, units: str) -> GridTerrain:
    """A gridded terrain from an .npz file (path relative to the scenario file)."""
    name = f.string(t["file"], "terrain.file")
    fmt = f.string(t.get("format", "xyz"), "terrain.format", ("xyz", "matplotlib"))
    xy_scale = f.number(t.get("xy_scale", 1.0), "terrain.xy_scale", lo=0, lo_open=True)
    z_scale = f.number(t.get("z_scale", 1.0), "terrain.z_scale", lo=0, lo_open=True)
    if name.startswith("matplotlib:"):
        import matplotlib.cbook as cbook

        try:
            file = Path(cbook.get_sample_data(name.split(":", 1)[1], asfileobj=False))
        except Exception as e:  # noqa: BLE001 - reported with the field
            raise f.fail("terrain.file", f"no matplotlib sample data {name!r} ({e})") from e
    else:
        file = (Path(base).parent / name)
    if not file.is_file():
        raise f.fail("terrain.file", f"elevation file not found: {str(file)!r}")
    try:
        with np.load(file, allow_pickle=False) as npz:
            data = {k: np.asarray(npz[k]) for k in npz.files}
    except Exception as e:  # noqa: BLE001 - reported with the field
        raise f.fail("terrain.file", f"cannot read {str(file)!r} as .npz ({e})") from e

    def need(key: str) -> np.ndarray:
        if key not in data:
            raise f.fail("terrain.file", f"{str(file)!r} has no array {key!r} (format {fmt!r} needs it; it has {sorted(data)})")
        a = data[key]
        if not np.issubdtype(a.dtype, np.number):
            raise f.fail("terrain.file", f"array {key!r} in {str(file)!r} is not numeric")
        if not np.all(np.isfinite(a)):
            raise f.fail("terrain.file", f"array {key!r} in {str(file)!r} has NaN or infinite values")
        return a.astype(np.float64)

    if fmt == "xyz":
        x, y, z = need("x"), need("y"), need("z")
    else:
        x, y, z = _matplotlib_dem(f, need, units)
    if x.ndim != 1 or y.ndim != 1 or x.size < 2 or y.size < 2:
        raise f.fail("terrain.file", f"x and y must be 1-D with at least 2 nodes, got shapes {x.shape}, {y.shape}")
    if z.shape != (y.size, x.size):
        raise f.fail("terrain.file", f"z must have shape (len(y), len(x)) = {(y.size, x.size)}, got {z.shape}")
    for key, a in (("x", x), ("y", y)):
        if not np.all(np.diff(a) > 0):
            k = int(np.argmax(np.diff(a) <= 0))
            raise f.fail("terrain.file", f"{key} must be strictly increasing, but {key}[{k + 1}] = {a[k + 1]:g} <= {key}[{k}] = {a[k]:g}")
    return grid(x * xy_scale, y * xy_scale, z * z_scale)


def _matplotlib_dem(f: _File, need: Any, units: str):
    """Matplotlib's sample DEM layout (``jacksboro_fault_dem.npz``): ``elevation`` rows from
    north to south, spacing ``dx``, ``dy`` in degrees, elevations in metres. The spacing is
    converted to metres as matplotlib's hill-shading example does (``dy = 111200 dy``,
    ``dx = 111200 dx cos(ymin)``); rows are flipped so that y increases northwards from the
    southern edge; x increases eastwards from the western edge; km scenarios get km."""
    elev = need("elevation")
    if elev.ndim != 2:
        raise f.fail("terrain.file", f"elevation must be 2-D, got shape {elev.shape}")
    dx, dy, ymin = float(need("dx")), float(need("dy")), float(need("ymin"))
    if not (dx > 0 and dy > 0):
        raise f.fail("terrain.file", f"dx and dy must be > 0, got {dx:g}, {dy:g}")
    dy_m = 111200.0 * dy
    dx_m = 111200.0 * dx * math.cos(math.radians(ymin))
    to_units = 1e-3 if units == "km" else 1.0
    ny, nx = elev.shape
    x = np.arange(nx) * dx_m * to_units
    y = np.arange(ny) * dy_m * to_units
    return x, y, elev[::-1] * to_units


class _GeoInput:
    """The geographic parts of a scenario file: ``crs``, GeoTIFF terrain and ``zones_file``.

    They need the optional geo packages, imported only when a file uses them; a
    :class:`~uavjax.geo.GeoError` (a missing package or a CRS PROJ does not know) becomes one
    :class:`ScenarioError` line naming the file."""

    def __init__(self, f: _File, doc: dict, path: Path, origin: tuple | None, units: str) -> None:
        self.f, self.doc, self.path, self.origin, self.units = f, doc, path, origin, units
        self.crs = f.string(doc["crs"], "crs") if "crs" in doc else None
        self.zones_file = f.string(doc["zones_file"], "zones_file") if "zones_file" in doc else None
        self.frame = None
        self.zoneset = None

    def _guard(self, fn, *args):
        from uavjax.geo import GeoError

        try:
            return fn(*args)
        except GeoError as e:
            raise ScenarioError(f"{self.f.path}: {e}") from None

    def _frame(self, field: str):
        if self.frame is None:
            if self.origin is None:
                raise self.f.fail(field, "needs a geographic [origin] (or crs) to place the local frame")
            from uavjax.geo.frame import frame

            self.frame = self._guard(frame, self.origin, self.units)
        return self.frame

    def convert(self, start, end, lower, upper, zones):
        if self.crs is None:
            return start, end, lower, upper, zones
        from uavjax.geo.mission import convert

        m = self._guard(convert, self.crs, self.origin, start, end, lower, upper, zones,
                        self.units, self.f.fail)
        self.frame, self.origin = m.frame, m.origin
        return m.start, m.end, m.lower, m.upper, m.zones

    def geotiff(self, te: dict, lower, upper):
        fr = self._frame("terrain")
        name = self.f.string(te["file"], "terrain.file")
        file = self.path.parent / name
        if not file.is_file():
            raise self.f.fail("terrain.file", f"elevation file not found: {str(file)!r}")
        nodata = te.get("nodata", "error")
        if nodata != "error":
            nodata = self.f.number(nodata, "terrain.nodata")
        res = te.get("resolution")
        if res is not None:
            res = self.f.number(res, "terrain.resolution", lo=0, lo_open=True)
        from uavjax.geo.raster import read_geotiff

        return self._guard(lambda: read_geotiff(file, fr, lower, upper, nodata=nodata,
                                                resolution=res, fail=self.f.fail))

    def zone_circles(self) -> list:
        if self.zones_file is None:
            return []
        fr = self._frame("zones_file")
        file = self.path.parent / self.zones_file
        if not file.is_file():
            raise self.f.fail("zones_file", f"file not found: {str(file)!r}")
        from uavjax.geo.zones import load_zones

        self.zoneset = self._guard(load_zones, file, fr, self.f.fail)
        return list(self.zoneset.circles)

    def check_points(self, start, end) -> None:
        """Start and end must lie outside every polygon zone (circles are checked with the
        file's own zones)."""
        if self.zoneset is None:
            return
        from uavjax.geo.zones import point_in_polygon

        for key, pt in (("start", start), ("end", end)):
            for poly, name in zip(self.zoneset.polygons, self.zoneset.names, strict=True):
                if point_in_polygon(pt[0], pt[1], poly):
                    raise self.f.fail(f"path.{key}", f"lies inside the polygon no-fly zone {name} of zones_file {self.zones_file!r}")


def load(path: Any) -> Scenario:
    """Read a scenario file (TOML); the format is in ``docs/scenario-files.md``.

    A file's constraint model is ``"safe"`` unless it says ``constraint_model = "paper"``.
    Angles are in degrees in the file (radians in the returned :class:`Scenario`).

    Raises:
      ScenarioError: the file is missing or malformed: the message names the file, the field
        and what is wrong.
    """
    f = _File(path)
    p = Path(path)
    if not p.is_file():
        raise ScenarioError(f"{path}: (file): no such scenario file")
    try:
        with open(p, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path}: (syntax): not valid TOML: {e}") from e
    f.table(doc, "", "")

    name = f.string(doc.get("name", p.stem), "name")
    model = f.string(doc.get("constraint_model", "safe"), "constraint_model", CONSTRAINT_MODELS)
    literal = f.boolean(doc.get("literal_g3", False), "literal_g3")
    units = f.string(doc.get("units", "km"), "units", _UNITS)
    origin = None
    if "origin" in doc:
        o = f.table(doc["origin"], "origin", "origin")
        origin = (f.number(o["lat"], "origin.lat", lo=-90, hi=90),
                  f.number(o["lon"], "origin.lon", lo=-180, hi=180),
                  f.number(o.get("alt", 0.0), "origin.alt"))

    pa = f.table(doc["path"], "path", "path")
    start = f.vec3(pa["start"], "path.start")
    end = f.vec3(pa["end"], "path.end")
    n_w = f.integer(pa.get("n_waypoints", 20), "path.n_waypoints", 3)
    n_m = f.integer(pa.get("n_samples", 5), "path.n_samples", 1)
    n_s = f.integer(pa.get("n_samples_safe", 20), "path.n_samples_safe", 1)

    b = f.table(doc["bounds"], "bounds", "bounds")
    lower = f.vec3(b["lower"], "bounds.lower")
    upper = f.vec3(b["upper"], "bounds.upper")
    for i, ax in enumerate("xyz"):
        if not lower[i] < upper[i]:
            raise f.fail(f"bounds.upper[{i}]", f"{ax}: upper {upper[i]:g} must be > lower {lower[i]:g}")

    li = f.table(doc["limits"], "limits", "limits")
    h_min = f.number(li["h_min"], "limits.h_min", lo=0)
    theta = f.number(li["theta_max_deg"], "limits.theta_max_deg", lo=0, hi=180, lo_open=True, hi_open=True)
    alpha = f.number(li["alpha_max_deg"], "limits.alpha_max_deg", lo=0, hi=90, lo_open=True, hi_open=True)
    l_min = f.number(li["l_min"], "limits.l_min", lo=0)
    l_max = f.number(li["l_max"], "limits.l_max", lo=0, lo_open=True)
    if not l_max > l_min:
        raise f.fail("limits.l_max", f"must be > l_min = {l_min:g}, got {l_max:g}")

    zones = []
    zl = doc.get("zones", [])
    if not isinstance(zl, list):
        raise f.fail("zones", f"must be an array of tables [[zones]], got {_tname(zl)}")
    for i, z in enumerate(zl):
        fld = f"zones[{i}]"
        z = f.table(z, fld, "zone")
        zones.append((f.number(z["x"], f"{fld}.x"), f.number(z["y"], f"{fld}.y"),
                      f.number(z["r"], f"{fld}.r", lo=0, lo_open=True)))
    # Geographic input (the optional geo extra): convert to the local frame, read GeoTIFF
    # terrain and GeoJSON zones there.
    geo = _GeoInput(f, doc, p, origin, units)
    start, end, lower, upper, zones = geo.convert(start, end, lower, upper, zones)
    origin = geo.origin

    te = doc["terrain"]
    if not isinstance(te, dict):
        raise f.fail("terrain", f"must be a table, got {_tname(te)}")
    kind = f.string(te.get("type"), "terrain.type", ("peaks", "grid", "geotiff")) if "type" in te else None
    if kind is None:
        raise f.fail("terrain.type", "missing required key (\"peaks\", \"grid\" or \"geotiff\")")
    f.table(te, "terrain", f"terrain.{kind}")
    if kind == "peaks":
        pk = te["peaks"]
        if not isinstance(pk, list) or not pk:
            raise f.fail("terrain.peaks", "must be a non-empty array of tables [[terrain.peaks]]")
        cols: dict[str, list[float]] = {k: [] for k in ("h", "o1", "o2", "L1", "L2")}
        for i, row in enumerate(pk):
            fld = f"terrain.peaks[{i}]"
            row = f.table(row, fld, "peak")
            for k in cols:
                lo_open = k in ("L1", "L2")
                cols[k].append(f.number(row[k], f"{fld}.{k}", lo=0 if lo_open else None, lo_open=lo_open))
        ter: AnalyticTerrain | GridTerrain = analytic(**cols)
    elif kind == "geotiff":
        ter = geo.geotiff(te, lower, upper)
    else:
        ter = _read_grid(f, te, p, units)
    zones = zones + geo.zone_circles()


    # Start and end: inside the box, outside every zone, start above the ground (the launch
    # point is exempt from h_min), end at least h_min above it.
    for key, pt in (("start", start), ("end", end)):
        for i, ax in enumerate("xyz"):
            if not lower[i] <= pt[i] <= upper[i]:
                raise f.fail(f"path.{key}", f"{ax} = {pt[i]:g} is outside the bounds [{lower[i]:g}, {upper[i]:g}]")
        for i, (zx, zy, zr) in enumerate(zones):
            dist = math.hypot(pt[0] - zx, pt[1] - zy)
            if dist < zr:
                raise f.fail(f"path.{key}", f"lies inside no-fly zone zones[{i}] (distance {dist:g} from its centre < radius {zr:g})")
    geo.check_points(start, end)
    g_start = float(height(start[0], start[1], ter))
    g_end = float(height(end[0], end[1], ter))
    if start[2] < g_start:
        raise f.fail("path.start", f"z = {start[2]:g} is below the ground ({g_start:.6g} there)")
    if end[2] - g_end < h_min:
        raise f.fail("path.end", f"z = {end[2]:g} is less than h_min = {h_min:g} above the ground ({g_end:.6g} there)")

    # The safe model bounds every leg by l_max: N_w - 1 legs must be able to span the trip.
    span = math.dist(start, end)
    if model == "safe" and (n_w - 1) * l_max < span:
        raise f.fail("limits.l_max", f"{n_w - 1} legs of at most {l_max:g} cannot span the {span:.6g} from start to end (raise l_max or path.n_waypoints)")

    return make(
        name=name, terrain=ter, zones=zones, start=start, end=end, lower=lower, upper=upper,
        h_min=h_min, theta_max_deg=theta, alpha_max_deg=alpha, l_min=l_min, l_max=l_max,
        n_waypoints=n_w, n_samples=n_m, n_samples_safe=n_s, constraint_model=model,
        literal_g3=literal, origin=origin, units=units,
        polygons=geo.zoneset.polygons if geo.zoneset is not None else (),
    )
