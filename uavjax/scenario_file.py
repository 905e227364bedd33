"""Scenario files (TOML): read, check field by field, build a :class:`~uavjax.scenarios.Scenario`.

The format is documented in ``docs/scenario-files.md``. Every check raises
:class:`~uavjax.scenarios.ScenarioError` with ``"<file>: <field>: <what is wrong>"``; fields
are dotted TOML paths (``"limits.h_min"``, ``"zones[2].r"``, ``"terrain.peaks[0].L1"``).
Everything the model will compute in float32 is checked here, so that no value reaches the
compiled code that would overflow there or collapse to zero.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

# The latitudes an origin may have (the frame and the exporters refuse the poles, where east
# and north are undefined); checked at load time so a file fails early. No geo package needed.
from uavjax.geo import cut
from uavjax.geo.frame import ORIGIN_LAT_LIMIT
from uavjax.scenarios import (
    CONSTRAINT_MODELS,
    UNITS,
    Scenario,
    ScenarioError,
    covering_circles,
    h1_precision_problem,
    make,
    separation_problem,
)
from uavjax.terrain import F32_TINY as _F32_TINY
from uavjax.terrain import (
    AnalyticTerrain,
    GridTerrain,
    analytic,
    flush_subnormal,
    grid,
    height,
    round_down_f32,
    round_up_f32,
)

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10 needs the tomli backport
    import tomli as tomllib

#: Largest magnitude of any length or coordinate: squares of differences must stay well
#: inside float32's range (3.4e38), and the geometry squares them.
MAX_MAGNITUDE = 1e9
#: Largest counts of waypoints and samples (the memory check bounds their product with the
#: population; these bound each alone).
MAX_WAYPOINTS = 1000
MAX_SAMPLES = 10_000
#: Longest value quoted in a message.
_QUOTE = 60

_KEYS = {
    "": {"name", "constraint_model", "literal_g3", "units", "origin", "path", "bounds",
         "limits", "terrain", "zones", "crs", "zones_file"},
    "origin": {"lat", "lon", "alt", "approximate"},
    "path": {"start", "end", "n_waypoints", "n_samples", "n_samples_safe"},
    "bounds": {"lower", "upper"},
    "limits": {"h_min", "theta_max_deg", "alpha_max_deg", "l_min", "l_max"},
    "terrain.peaks": {"type", "peaks"},
    "terrain.grid": {"type", "file", "format", "xy_scale", "z_scale"},
    "terrain.geotiff": {"type", "file", "nodata", "resolution"},
    "peak": {"h", "o1", "o2", "L1", "L2"},
    "zone": {"x", "y", "r", "name"},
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


def _cut(text: str, limit: int = _QUOTE) -> str:
    return cut(text, limit)


def _qpath(path: Any) -> str:
    """A quoted file name; a long one keeps its end, where the file's own name is."""
    text = repr(str(path))
    return text if len(text) <= 200 else "'..." + text[-196:]


def _short(value: Any) -> str:
    """``repr(value)``, cut: a message quotes what the user wrote, but not 50 MB of it."""
    return _cut(repr(value))


def _tname(v: Any) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(v), type(v).__name__)


class _File:
    """Typed access to a parsed TOML document, raising ScenarioError with file and field."""

    def __init__(self, path: Any) -> None:
        self.path = _qpath(path)[1:-1]

    def fail(self, field: str, what: str) -> ScenarioError:
        return ScenarioError(f"{self.path}: {field}: {what}")

    def table(self, value: Any, field: str, kind: str) -> dict:
        if not isinstance(value, dict):
            raise self.fail(field, f"must be a table, got {_tname(value)}")
        prefix = f"{field}." if field else ""
        unknown = sorted(set(value) - _KEYS[kind])
        if unknown:
            raise self.fail(prefix + _cut(str(unknown[0])),
                            f"unknown key (allowed here: {', '.join(sorted(_KEYS[kind]))})")
        missing = sorted(_REQUIRED[kind] - set(value))
        if missing:
            raise self.fail(prefix + missing[0], "missing required key")
        return value

    def number(self, value: Any, field: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, hi_open: bool = False, mag: float = MAX_MAGNITUDE) -> float:
        """A finite number within ``[-mag, mag]`` (and ``lo``/``hi``); a bound that is open at
        0 also refuses values that are 0 to the model in float32 (rounded or flushed to 0)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(field, f"must be a number, got {_tname(value)} {_short(value)}")
        if isinstance(value, int) and abs(value) > mag:
            raise self.fail(field, f"must lie within +-{mag:g}, got {_short(value)}")
        v = float(value)
        if not math.isfinite(v):
            raise self.fail(field, f"must be finite, got {value!r}")
        if abs(v) > mag:
            raise self.fail(field, f"must lie within +-{mag:g} (float32 computations square it), got {v:g}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise self.fail(field, f"must be {'>' if lo_open else '>='} {lo:g}, got {v:g}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise self.fail(field, f"must be {'<' if hi_open else '<='} {hi:g}, got {v:g}")
        if lo == 0 and lo_open and not float(np.float32(v)) >= _F32_TINY:
            # XLA on CPU flushes float32 subnormals to 0, so a positive value below the
            # smallest normal one is 0 to the model.
            raise self.fail(field, f"must be >= {_F32_TINY:.3g} in float32 (smaller values are "
                                   f"flushed to 0), got {v:g}")
        return v

    def integer(self, value: Any, field: str, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(field, f"must be an integer, got {_tname(value)} {_short(value)}")
        if value < lo:
            raise self.fail(field, f"must be >= {lo}, got {_short(value)}")
        if value > hi:
            raise self.fail(field, f"must be <= {hi}, got {_short(value)}")
        return int(value)

    def vec3(self, value: Any, field: str) -> tuple[float, float, float]:
        if not isinstance(value, list) or len(value) != 3:
            raise self.fail(field, f"must be an array of 3 numbers [x, y, z], got {_short(value)}")
        return tuple(self.number(v, f"{field}[{i}]") for i, v in enumerate(value))

    def string(self, value: Any, field: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str):
            raise self.fail(field, f"must be a string, got {_tname(value)} {_short(value)}")
        if choices is not None and value not in choices:
            raise self.fail(field, f"must be one of {', '.join(repr(c) for c in choices)}, got {_short(value)}")
        return value

    def boolean(self, value: Any, field: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(field, f"must be true or false, got {_tname(value)} {_short(value)}")
        return value


def _as_modelled(given: float, model: float) -> str:
    """A note when the model's radius is not the one the file gives."""
    return "" if float(np.float32(given)) == model else f", the model's for the given {given:g}: grown to hold it"


def _missing(file: Path) -> str:
    """Why ``file`` is not a file to read: absent, or something else there (a folder, a FIFO)."""
    if not file.exists():
        return "not found"
    return "is a folder, not a file" if file.is_dir() else "is not a regular file"


def _nonempty(f: _File, name: str) -> str:
    """A scenario's name titles its plots and files: blank, they would have none."""
    if not name.strip():
        raise f.fail("name", f"must not be blank, got {name!r} (leave it out to use the file's name)")
    return name


def _read_document(f: _File, p: Path) -> dict:
    if not p.is_file():
        raise f.fail("(file)", "no such scenario file" if not p.exists() else "not a regular file")
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise f.fail("(file)", f"cannot be read ({e.strerror or e})") from None
    try:
        # utf-8-sig: a byte-order mark (as Windows editors save UTF-8) is not TOML, but it is
        # no error of the user's either
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise f.fail("(encoding)", f"not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise f.fail("(syntax)", f"not valid TOML: {_cut(str(e), 120)}") from None


def _read_grid_arrays(f: _File, t: dict, base: Path, units: str, fmt: str):
    """``x, y, z`` (float64) of the grid file named by ``terrain.file``, in the file's units."""
    name = f.string(t["file"], "terrain.file")
    if name.startswith("matplotlib:"):
        import matplotlib.cbook as cbook

        try:
            file = Path(cbook.get_sample_data(name.split(":", 1)[1], asfileobj=False))
        except Exception as e:  # noqa: BLE001 - reported with the field
            raise f.fail("terrain.file", f"no matplotlib sample data {_short(name)} ({_short(str(e))})") from None
    else:
        file = base.parent / name
    if not file.is_file():
        raise f.fail("terrain.file", f"elevation file {_missing(file)}: {_qpath(file)}")
    try:
        with open(file, "rb") as fh:
            head = fh.read(4)
    except OSError as e:
        raise f.fail("terrain.file", f"cannot read {_qpath(file)}: {e.strerror}") from None
    if not head.startswith(b"PK"):  # NumPy would say "pickled data" of any other file
        raise f.fail("terrain.file", f"cannot read {_qpath(file)} as .npz: not a .npz archive (it "
                                     "does not begin as a zip file does)")
    try:
        with np.load(file, allow_pickle=False) as npz:
            data = {k: np.asarray(npz[k]) for k in npz.files}
    except Exception as e:  # noqa: BLE001 - reported with the field
        raise f.fail("terrain.file", f"cannot read {_qpath(file)} as .npz ({_short(str(e))})") from None

    def need(key: str) -> np.ndarray:
        if key not in data:
            raise f.fail("terrain.file", f"{_qpath(file)} has no array {key!r} (format {fmt!r} needs it; it has {_short(sorted(data))})")
        a = data[key]
        if not np.issubdtype(a.dtype, np.number):
            raise f.fail("terrain.file", f"array {key!r} in {_qpath(file)} is not numeric")
        if np.issubdtype(a.dtype, np.complexfloating):
            raise f.fail("terrain.file", f"array {key!r} in {_qpath(file)} is complex ({a.dtype}), not real")
        if not np.all(np.isfinite(a)):
            raise f.fail("terrain.file", f"array {key!r} in {_qpath(file)} has NaN or infinite values")
        return a.astype(np.float64)

    if fmt == "xyz":
        return need("x"), need("y"), need("z")
    return _matplotlib_dem(f, need, units)


def _grid_format(doc: dict) -> str | None:
    """The ``terrain.format`` of a grid terrain (checked by then), else ``None``."""
    t = doc.get("terrain")
    return t.get("format", "xyz") if isinstance(t, dict) and t.get("type") == "grid" else None


def _read_grid(f: _File, t: dict, base: Path, units: str, alt_m: float = 0.0) -> GridTerrain:
    """A gridded terrain from an .npz file (path relative to the scenario file), checked as
    the model will hold it: in float32, after scaling. An ``"xyz"`` file's z is already the
    local z; matplotlib's DEM holds elevations above sea level, which become heights above
    the origin (``alt_m``, metres, as the frame and the exporters take ``origin.alt``)."""
    fmt = f.string(t.get("format", "xyz"), "terrain.format", ("xyz", "matplotlib"))
    xy_scale = f.number(t.get("xy_scale", 1.0), "terrain.xy_scale", lo=0, lo_open=True)
    z_scale = f.number(t.get("z_scale", 1.0), "terrain.z_scale", lo=0, lo_open=True)
    x, y, z = _read_grid_arrays(f, t, base, units, fmt)
    if x.ndim != 1 or y.ndim != 1 or x.size < 2 or y.size < 2:
        raise f.fail("terrain.file", f"x and y must be 1-D with at least 2 nodes, got shapes {x.shape}, {y.shape}")
    if z.shape != (y.size, x.size):
        raise f.fail("terrain.file", f"z must have shape (len(y), len(x)) = {(y.size, x.size)}, got {z.shape}")
    scaled = {"x": x * xy_scale, "y": y * xy_scale, "z": z * z_scale}
    if fmt == "matplotlib" and alt_m:
        scaled["z"] = scaled["z"] - alt_m * _per_metre(units)
    for key, a in scaled.items():
        field = "terrain.z_scale" if key == "z" else "terrain.xy_scale"
        if not np.all(np.abs(a) <= MAX_MAGNITUDE):
            raise f.fail(field, f"scaled {key} reaches {np.max(np.abs(a)):g}, beyond +-{MAX_MAGNITUDE:g}")
    for key in ("x", "y"):
        a32 = flush_subnormal(scaled[key].astype(np.float32))
        if not np.all(np.diff(a32) >= _F32_TINY):
            k = int(np.argmax(np.diff(a32) < _F32_TINY))
            raise f.fail("terrain.file", f"{key} must be strictly increasing, but {key}[{k + 1}] = {a32[k + 1]:.9g}"
                                         f" <= {key}[{k}] = {a32[k]:.9g} (in float32, after scaling, by steps of "
                                         f"at least {_F32_TINY:.3g}; smaller ones are flushed to 0)")
    try:
        return grid(scaled["x"], scaled["y"], scaled["z"])
    except ValueError as e:  # the terrain's own checks, should any remain
        raise f.fail("terrain.file", _cut(str(e), 120)) from None


def _per_metre(units: str) -> float:
    """Scenario units per metre (the file's ``units``: km or m)."""
    return 1e-3 if units == "km" else 1.0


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
    to_units = _per_metre(units)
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
        except RuntimeError as e:
            # pyproj's ProjError is a RuntimeError: the geo code turns the ones it expects into
            # GeoErrors naming the field; one that escapes still gets one line, not a traceback.
            if not type(e).__module__.startswith("pyproj"):
                raise
            raise ScenarioError(f"{self.f.path}: (geo): PROJ cannot convert the coordinates ({_cut(str(e), 120)})") from None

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
            raise self.f.fail("terrain.file", f"elevation file {_missing(file)}: {str(file)!r}")
        nodata = te.get("nodata", "error")
        if nodata != "error":
            nodata = self.f.number(nodata, "terrain.nodata")
        res = te.get("resolution")
        if res is not None:
            res = self.f.number(res, "terrain.resolution", lo=0, lo_open=True)
        from uavjax.geo.raster import read_geotiff

        return self._guard(lambda: read_geotiff(file, fr, lower, upper, nodata=nodata,
                                                resolution=res, fail=self.f.fail))

    def zone_circles(self, lower, upper) -> list:
        """The zones file's circles; its polygons are kept in ``self.zoneset``. Zones wholly
        outside the mission box are dropped (no path meets them, and each costs the model);
        a file none of whose zones reaches the box is refused, as most likely misread."""
        if self.zones_file is None:
            return []
        fr = self._frame("zones_file")
        file = self.path.parent / self.zones_file
        if not file.is_file():
            raise self.f.fail("zones_file", f"file {_missing(file)}: {str(file)!r}")
        from uavjax.geo.zones import load_zones

        zs = self._guard(load_zones, file, fr, self.f.fail)
        self.zoneset, far = zs.reaching(lower, upper)
        if far and not (self.zoneset.circles or self.zoneset.polygons):
            d, label = min(far)
            raise self.f.fail("zones_file", (
                f"none of the {len(far)} zones of {str(file)!r} reaches the mission box: the "
                f"nearest, {label}, lies {d:.4g} {self.units} outside it. Are its positions "
                "[lon, lat] (RFC 7946; a crs member naming EPSG:4326 is read lon, lat too) or "
                "[easting, northing]? If no zone applies to this mission, leave zones_file out"))
        return list(self.zoneset.circles)

    def circle_labels(self) -> list[str]:
        """What an error calls each of the zones file's circles."""
        if self.zoneset is None:
            return []
        return [f"{label} of zones_file {self.zones_file!r}" for label in self.zoneset.circle_labels]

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


def _read_header(f: _File, doc: dict, p: Path) -> dict:
    out = {
        "name": _nonempty(f, f.string(doc.get("name", p.stem), "name")),
        "constraint_model": f.string(doc.get("constraint_model", "safe"), "constraint_model", CONSTRAINT_MODELS),
        "literal_g3": f.boolean(doc.get("literal_g3", False), "literal_g3"),
        "units": f.string(doc.get("units", "km"), "units", UNITS),
        "origin": None,
    }
    if "origin" in doc:
        o = f.table(doc["origin"], "origin", "origin")
        lim = ORIGIN_LAT_LIMIT
        out["origin"] = (f.number(o["lat"], "origin.lat", lo=-lim, hi=lim),
                         f.number(o["lon"], "origin.lon", lo=-180, hi=180),
                         f.number(o.get("alt", 0.0), "origin.alt"))
        if "approximate" in o:
            why = f.string(o["approximate"], "origin.approximate")
            if not why.strip():
                raise f.fail("origin.approximate", "must say why the placement is approximate, got an empty string")
            out["placement_warning"] = placement_warning(why)
    return out


#: How matplotlib's hill-shading example turns its DEM's degrees into metres; the reason a
#: grid read with ``format = "matplotlib"`` is placed only approximately.
MATPLOTLIB_PLACEMENT = "matplotlib's conversion of degrees, 111200 m per degree"


def placement_warning(why: str) -> str:
    """The warning every export of an approximately placed scenario carries."""
    return (f"the local frame is placed on the Earth only approximately ({why}), not in the "
            "transverse Mercator frame the exporters convert with: exported latitudes and "
            "longitudes are off by up to hundreds of metres on a map tens of km wide; do not fly "
            "this file")


def _read_path_and_box(f: _File, doc: dict) -> dict:
    pa = f.table(doc["path"], "path", "path")
    out = {
        "start": f.vec3(pa["start"], "path.start"),
        "end": f.vec3(pa["end"], "path.end"),
        "n_waypoints": f.integer(pa.get("n_waypoints", 20), "path.n_waypoints", 3, MAX_WAYPOINTS),
        "n_samples": f.integer(pa.get("n_samples", 5), "path.n_samples", 1, MAX_SAMPLES),
        "n_samples_safe": f.integer(pa.get("n_samples_safe", 20), "path.n_samples_safe", 1, MAX_SAMPLES),
    }
    b = f.table(doc["bounds"], "bounds", "bounds")
    lower, upper = f.vec3(b["lower"], "bounds.lower"), f.vec3(b["upper"], "bounds.upper")
    for i, ax in enumerate("xyz"):
        if not lower[i] < upper[i]:
            raise f.fail(f"bounds.upper[{i}]", f"{ax}: upper {upper[i]:g} must be > lower {lower[i]:g}")
    out.update(lower=lower, upper=upper)
    return out


def _read_limits(f: _File, doc: dict) -> dict:
    li = f.table(doc["limits"], "limits", "limits")
    out = {
        "h_min": f.number(li["h_min"], "limits.h_min", lo=0),
        "theta_max_deg": f.number(li["theta_max_deg"], "limits.theta_max_deg", lo=0, hi=180,
                                  lo_open=True, hi_open=True),
        "alpha_max_deg": f.number(li["alpha_max_deg"], "limits.alpha_max_deg", lo=0, hi=90,
                                  lo_open=True, hi_open=True),
        # l_min > 0 and alpha_max < 90 deg give every feasible leg a horizontal length of at
        # least l_min cos(alpha_max) > 0, so its heading, and the turns at its ends, exist.
        "l_min": f.number(li["l_min"], "limits.l_min", lo=0),
        "l_max": f.number(li["l_max"], "limits.l_max", lo=0, lo_open=True),
    }
    if not float(np.float32(out["l_min"])) >= _F32_TINY:  # the rule of number()'s open 0
        raise f.fail("limits.l_min", f"must be > 0 (a leg of length 0 has no heading, so certify cannot "
                                     f"check the turns at its ends; at least {_F32_TINY:.3g} in float32, "
                                     f"below which values are flushed to 0), got {out['l_min']:g}")
    if not float(np.float32(math.radians(out["alpha_max_deg"]))) < math.pi / 2:
        raise f.fail("limits.alpha_max_deg", f"must be < 90 in float32, got {out['alpha_max_deg']!r} (rounds to 90)")
    if not out["l_max"] > out["l_min"]:
        raise f.fail("limits.l_max", f"must be > l_min = {out['l_min']:g}, got {out['l_max']:g}")
    return out


def _read_terrain(f: _File, doc: dict, p: Path, units: str, geo: _GeoInput, lower,
                  upper) -> AnalyticTerrain | GridTerrain:
    te = doc["terrain"]
    if not isinstance(te, dict):
        raise f.fail("terrain", f"must be a table, got {_tname(te)}")
    if "type" not in te:
        raise f.fail("terrain.type", "missing required key (\"peaks\", \"grid\" or \"geotiff\")")
    kind = f.string(te.get("type"), "terrain.type", ("peaks", "grid", "geotiff"))
    f.table(te, "terrain", f"terrain.{kind}")
    if kind == "grid":
        g = _read_grid(f, te, p, units, geo.origin[2] if geo.origin else 0.0)
        _check_grid_meets_box(f, g, lower, upper, geo)
        return g
    if kind == "geotiff":
        return geo.geotiff(te, lower, upper)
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
    try:
        return analytic(**cols)
    except ValueError as e:  # "peak k: ...": a peak float32 cannot hold where it stands
        k, why = str(e).split(": ", 1)
        raise f.fail(f"terrain.peaks[{k.split()[-1]}]", why) from None


def _check_grid_meets_box(f: _File, g: GridTerrain, lower, upper, geo: _GeoInput) -> None:
    """A grid covering part of the box is clamped beyond its edge; one that covers none of it
    would make the whole map one edge height (a grid written in the file's ``crs``, read in
    the local frame, did so: a path through a 1000 m hill was certified)."""
    gx, gy = np.asarray(g.x, np.float64), np.asarray(g.y, np.float64)
    if gx[-1] >= lower[0] and gx[0] <= upper[0] and gy[-1] >= lower[1] and gy[0] <= upper[1]:
        return
    frame_note = (" (under crs, a grid's x and y are in the local frame, metres or km from the "
                  "origin, not in the crs)" if geo.crs is not None else "")
    raise f.fail("terrain.file", f"the grid covers x {gx[0]:.6g}..{gx[-1]:.6g}, y {gy[0]:.6g}..{gy[-1]:.6g}, "
                                 f"none of the box x {lower[0]:.6g}..{upper[0]:.6g}, y {lower[1]:.6g}..{upper[1]:.6g}"
                                 f"{frame_note}")


def _check_h1_precision(f: _File, s: dict) -> None:
    """An analytic map far from its origin: see :func:`scenarios.h1_precision_problem`."""
    why = h1_precision_problem(s["lower"], s["upper"], s["h_min"])
    if why:
        raise f.fail("bounds", why)


def _read_zones(f: _File, doc: dict) -> tuple[list[tuple[float, float, float]], list[str]]:
    """The ``[[zones]]`` circles and their names ("" for one without)."""
    zl = doc.get("zones", [])
    if not isinstance(zl, list):
        raise f.fail("zones", f"must be an array of tables [[zones]], got {_tname(zl)}")
    zones, names = [], []
    for i, z in enumerate(zl):
        fld = f"zones[{i}]"
        z = f.table(z, fld, "zone")
        zones.append((f.number(z["x"], f"{fld}.x"), f.number(z["y"], f"{fld}.y"),
                      f.number(z["r"], f"{fld}.r", lo=0, lo_open=True)))
        names.append(f.string(z.get("name", ""), f"{fld}.name"))
    return zones, names


def _zone_names(names: list[str], geo: _GeoInput) -> dict:
    """What the exports call the zones: the ``[[zones]]``' ``names``, then the zones file's
    features' names; "" for a zone without one (numbered in the exports), and no names at
    all for a file that gives none, so that it stays equal to the same map built in code."""
    zs = geo.zoneset
    circles = tuple(names) + tuple(zs.circle_names if zs is not None else ())
    polygons = tuple(zs.polygon_names if zs is not None else ())
    return {"zone_names": circles if any(circles) else (),
            "polygon_names": polygons if any(polygons) else ()}


def _check_endpoints(f: _File, s: dict, zones: list, ter: Any, crs: str | None = None,
                     file_zones: list[str] = ()) -> None:
    """Start and end: inside the box, outside every zone, far enough apart; the start above
    the ground (the launch point is exempt from h_min), the end at least h_min above it.
    Under a ``crs`` the numbers are the local frame's, which the file never shows: said so."""
    lower, upper = s["lower"], s["upper"]
    frame = (f" (local frame x east, y north in {s['units']}, converted from the crs {crs!r}; "
             "is the point written [lon, lat] or [easting, northing] as the crs orders it?)"
             if crs is not None else "")
    for key in ("start", "end"):
        pt = s[key]
        for i, ax in enumerate("xyz"):
            if not lower[i] <= pt[i] <= upper[i]:
                raise f.fail(f"path.{key}", f"{ax} = {pt[i]:g} is outside the bounds "
                                            f"[{lower[i]:g}, {upper[i]:g}]{frame if i < 2 else ''}")
        # as the model holds them: float32 start and circles grown to cover their rounding
        # (a start just outside the given circle but inside the grown one fails every path)
        cxy, cr = covering_circles(zones)
        p32 = np.asarray(pt[:2], np.float32).astype(np.float64)
        for i, ((zx, zy), zr) in enumerate(zip(cxy.astype(np.float64), cr.astype(np.float64), strict=True)):
            dist = math.hypot(p32[0] - zx, p32[1] - zy)
            if dist < zr:
                # the file's own zones come first; the zones file's circles follow them
                n_own = len(zones) - len(file_zones)
                name = f"zones[{i}]" if i < n_own else file_zones[i - n_own]
                raise f.fail(f"path.{key}", f"lies inside no-fly zone {name} (distance {dist:g} from its centre < "
                                            f"radius {zr:g}{_as_modelled(zones[i][2], zr)})")
    why = separation_problem(s["start"], s["end"], lower, upper)
    if why:
        raise f.fail("path.end", why)
    g_start = float(height(s["start"][0], s["start"][1], ter))
    g_end = float(height(s["end"][0], s["end"][1], ter))
    if s["start"][2] < g_start:
        raise f.fail("path.start", f"z = {s['start'][2]:g} is below the ground ({g_start:.6g} there)")
    if s["end"][2] - g_end < s["h_min"]:
        raise f.fail("path.end", f"z = {s['end'][2]:g} is less than h_min = {s['h_min']:g} above the ground ({g_end:.6g} there)")


# Metres per degree of latitude are at least this (at the equator), so a box's north-south
# extent over it bounds how far in latitude the map reaches from its origin.
_M_PER_DEG_LAT_MIN = 110_574.0


def _check_latitude_reach(f: _File, s: dict) -> None:
    """A map placed on the Earth must not reach a pole: a zone round it has no
    latitude/longitude polygon, and east and north are undefined there. The reach is
    bounded above (the shortest degree of latitude), so a box refused may fall just short."""
    if s["origin"] is None:
        return
    scale = 1000.0 if s["units"] == "km" else 1.0
    lat0 = s["origin"][0]
    for key, y in (("bounds.upper", s["upper"][1]), ("bounds.lower", s["lower"][1])):
        reach = lat0 + y * scale / _M_PER_DEG_LAT_MIN
        if abs(reach) >= 90.0:
            raise f.fail(f"{key}[1]", f"y = {y:g} {s['units']} from the origin's latitude {lat0:g} reaches "
                                      f"{reach:.2f}, past the {'north' if reach > 0 else 'south'} pole; "
                                      "the map must not reach a pole")


def load(path: Any) -> Scenario:
    """Read a scenario file (TOML); the format is in ``docs/scenario-files.md``.

    A file's constraint model is ``"safe"`` unless it says ``constraint_model = "paper"``.
    Angles are in degrees in the file (radians in the returned :class:`Scenario`).

    Raises:
      ScenarioError: the file is missing, unreadable or malformed: the message names the
        file, the field and what is wrong (quoted values cut to a readable length).
    """
    f = _File(path)
    p = Path(path)
    doc = _read_document(f, p)
    f.table(doc, "", "")
    s = _read_header(f, doc, p)
    s.update(_read_path_and_box(f, doc))
    s.update(_read_limits(f, doc))
    zones, zone_names = _read_zones(f, doc)
    # Geographic input (the optional geo extra): convert to the local frame, read GeoTIFF
    # terrain and GeoJSON zones there.
    geo = _GeoInput(f, doc, p, s["origin"], s["units"])
    s["start"], s["end"], s["lower"], s["upper"], zones = geo.convert(
        s["start"], s["end"], s["lower"], s["upper"], zones)
    s["origin"] = geo.origin
    _check_latitude_reach(f, s)
    ter = _read_terrain(f, doc, p, s["units"], geo, s["lower"], s["upper"])
    if s["origin"] is not None and _grid_format(doc) == "matplotlib":
        s.setdefault("placement_warning", placement_warning(MATPLOTLIB_PLACEMENT))
    zones = zones + geo.zone_circles(s["lower"], s["upper"])
    _check_endpoints(f, s, zones, ter, geo.crs, geo.circle_labels())
    geo.check_points(s["start"], s["end"])
    # The safe model bounds every leg by l_max: N_w - 1 legs must be able to span the trip.
    span = math.dist(s["start"], s["end"])
    if s["constraint_model"] == "safe" and (s["n_waypoints"] - 1) * s["l_max"] < span:
        raise f.fail("limits.l_max", f"{s['n_waypoints'] - 1} legs of at most {s['l_max']:g} cannot span the {span:.6g} from start to end (raise l_max or path.n_waypoints)")
    if isinstance(ter, AnalyticTerrain):
        _check_h1_precision(f, s)
    polygons = geo.zoneset.polygons if geo.zoneset is not None else ()
    # The box as float32 holds it, inside the one given: nearest rounding could move an edge
    # outwards by half a float32 step (0.25 m at 5e6), and waypoints clipped to it with it.
    s["lower"] = [float(v) for v in round_up_f32(s["lower"])]
    s["upper"] = [float(v) for v in round_down_f32(s["upper"])]
    return make(terrain=ter, zones=zones, polygons=polygons, **s, **_zone_names(zone_names, geo))
