"""Scenario files: uavjax.scenarios.load, its validation, the shipped TOML files, and the
Jacksboro example on real ground."""

from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

import jax
import numpy as np
import pytest

from uavjax import problem, scenarios, terrain
from uavjax.scenarios import ScenarioError

ROOT = Path(__file__).resolve().parents[1]
JACKSBORO = ROOT / "examples" / "jacksboro.toml"


# --------------------------------------------------------------------------- a tiny writer


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, (int, str)):
        return json.dumps(v) if isinstance(v, str) else str(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def dumps(doc: dict) -> str:
    """TOML for a dict: scalars and arrays on top, then one [section] per sub-table."""
    top = [f"{k} = {_toml_value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    sec = []
    for k, v in doc.items():
        if isinstance(v, dict):
            sec.append(f"\n[{k}]")
            sec += [f"{kk} = {_toml_value(vv)}" for kk, vv in v.items()]
    return "\n".join(top + sec) + "\n"


BASE = {
    "name": "tiny",
    "zones": [{"x": 50.0, "y": 20.0, "r": 10.0}],
    "path": {"start": [1.0, 1.0, 0.5], "end": [90.0, 90.0, 3.0], "n_waypoints": 8},
    "bounds": {"lower": [0.0, 0.0, 0.0], "upper": [100.0, 100.0, 5.0]},
    "limits": {"h_min": 0.5, "theta_max_deg": 60.0, "alpha_max_deg": 30.0, "l_min": 1.5,
               "l_max": 40.0},
    "terrain": {"type": "peaks", "peaks": [{"h": 1.0, "o1": 50.0, "o2": 50.0, "L1": 100.0, "L2": 100.0}]},
}

GRID_BASE = copy.deepcopy(BASE)
GRID_BASE["terrain"] = {"type": "grid", "file": "g.npz"}


def _write(tmp_path: Path, doc: dict | str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(doc if isinstance(doc, str) else dumps(doc))
    return p


def _grid_npz(tmp_path: Path, name: str = "g.npz", **over) -> None:
    arrs = {"x": np.array([0.0, 50.0, 100.0]), "y": np.array([0.0, 100.0]),
            "z": np.zeros((2, 3)) + 0.2}
    arrs.update(over)
    arrs = {k: v for k, v in arrs.items() if v is not None}
    np.savez(tmp_path / name, **arrs)


# --------------------------------------------------------------------------- good files


@pytest.mark.parametrize("name", scenarios.names())
def test_shipped_files_are_the_builtins(name):
    path = scenarios.data_file(name)
    assert path.is_file()
    loaded = scenarios.load(path)
    assert loaded.constraint_model == "paper"
    assert scenarios.equal(loaded, scenarios.get(name))


def test_default_model_is_safe_and_fields(tmp_path):
    sc = scenarios.load(_write(tmp_path, BASE))
    assert sc.constraint_model == "safe" and not sc.literal_g3
    assert sc.name == "tiny" and sc.n_waypoints == 8 and sc.n_samples == 5 and sc.units == "km"
    assert float(sc.theta_max) == pytest.approx(math.pi / 3)
    np.testing.assert_array_equal(np.asarray(sc.zones_xy), [[50, 20]])
    assert isinstance(sc.terrain, terrain.AnalyticTerrain)
    doc = copy.deepcopy(BASE)
    doc.update(constraint_model="paper", literal_g3=True, units="m")
    doc["origin"] = {"lat": 36.5, "lon": -84.4}
    sc = scenarios.load(_write(tmp_path, doc))
    assert sc.constraint_model == "paper" and sc.literal_g3 and sc.units == "m"
    assert sc.origin == (36.5, -84.4, 0.0)
    hash(sc.origin)
    # Without a name, the file's stem names the scenario; without zones there are none.
    del doc["name"], doc["zones"]
    sc = scenarios.load(_write(tmp_path, doc, "my_map.toml"))
    assert sc.name == "my_map" and sc.zones_r.shape == (0,)


def test_grid_file_relative_to_toml(tmp_path):
    sub = tmp_path / "maps"
    sub.mkdir()
    _grid_npz(sub, z=np.array([[0.2, 0.4, 0.2], [0.0, 1.0, 0.0]]))
    doc = copy.deepcopy(GRID_BASE)
    doc["terrain"]["z_scale"] = 2.0
    sc = scenarios.load(_write(sub, doc))
    assert isinstance(sc.terrain, terrain.GridTerrain)
    # (50, 50): halfway between 0.4 and 1.0, times z_scale 2: 1.4.
    assert float(terrain.height(50.0, 50.0, sc.terrain)) == pytest.approx(1.4)


# --------------------------------------------------------------------------- malformed files


def _set(doc, dotted, value):
    d = doc
    keys = dotted.split(".")
    for k in keys[:-1]:
        d = d[int(k)] if isinstance(d, list) else d[k]
    last = keys[-1]
    if isinstance(d, list):
        d[int(last)] = value
    elif value is _DEL:
        del d[last]
    else:
        d[last] = value


_DEL = object()

# (change to BASE, the field named in the message, a fragment of what is wrong)
BAD = [
    ("limits", _DEL, "limits", "missing required key"),
    ("limits.h_min", _DEL, "limits.h_min", "missing required key"),
    ("path.start", _DEL, "path.start", "missing required key"),
    ("colour", "red", "colour", "unknown key"),
    ("limits.h_max", 3.0, "limits.h_max", "unknown key"),
    ("zones.0.z", 3.0, "zones[0].z", "unknown key"),
    ("limits.h_min", "0.5", "limits.h_min", "must be a number"),
    ("limits.l_min", True, "limits.l_min", "must be a number"),
    ("path.start", [1.0, 2.0], "path.start", "array of 3 numbers"),
    ("path.end", [90.0, "north", 3.0], "path.end[1]", "must be a number"),
    ("limits.l_min", math.nan, "limits.l_min", "must be finite"),
    ("zones.0.x", math.inf, "zones[0].x", "must be finite"),
    ("bounds.upper", [100.0, -math.inf, 5.0], "bounds.upper[1]", "must be finite"),
    ("zones.0.r", -5.0, "zones[0].r", "must be > 0"),
    ("limits.h_min", -0.5, "limits.h_min", "must be >= 0"),
    ("limits.l_min", -1.0, "limits.l_min", "must be >= 0"),
    ("limits.theta_max_deg", 200.0, "limits.theta_max_deg", "must be < 180"),
    ("limits.alpha_max_deg", 0.0, "limits.alpha_max_deg", "must be > 0"),
    ("limits.l_max", 1.0, "limits.l_max", "must be > l_min"),
    ("path.start", [-1.0, 1.0, 0.5], "path.start", "outside the bounds"),
    ("path.end", [90.0, 90.0, 6.0], "path.end", "outside the bounds"),
    ("path.start", [50.0, 15.0, 3.0], "path.start", "inside no-fly zone zones[0]"),
    ("path.end", [45.0, 25.0, 3.0], "path.end", "inside no-fly zone zones[0]"),
    ("path.start", [1.0, 1.0, 0.1], "path.start", "below the ground"),
    ("path.end", [90.0, 90.0, 0.0], "path.end", "less than h_min = 0.5 above the ground"),
    ("constraint_model", "strict", "constraint_model", "must be one of 'paper', 'safe'"),
    ("literal_g3", "yes", "literal_g3", "must be true or false"),
    ("units", "miles", "units", "must be one of 'km', 'm'"),
    ("origin", {"lat": 100.0, "lon": 0.0}, "origin.lat", "must be <= 89"),
    ("origin", {"lon": 0.0}, "origin.lat", "missing required key"),
    ("path.n_waypoints", 2, "path.n_waypoints", "must be >= 3"),
    ("path.n_waypoints", 20.5, "path.n_waypoints", "must be an integer"),
    ("path.n_samples", 0, "path.n_samples", "must be >= 1"),
    ("bounds.lower", [0.0, 0.0, 6.0], "bounds.upper[2]", "must be > lower"),
    ("terrain.type", "voxels", "terrain.type", "must be one of 'peaks', 'grid'"),
    ("terrain.peaks", [], "terrain.peaks", "non-empty array"),
    ("terrain.peaks.0.L1", 0.0, "terrain.peaks[0].L1", "must be > 0"),
    ("terrain.peaks.0.h", "high", "terrain.peaks[0].h", "must be a number"),
    ("zones", {"x": 1.0}, "zones", "must be an array of tables"),
    ("name", 7, "name", "must be a string"),
    ("limits.l_max", 10.0, "limits.l_max", "7 legs of at most 10 cannot span the 125.89 from start to end"),
]


@pytest.mark.parametrize("dotted, value, field, what", BAD, ids=[f"{b[0]}-{i}" for i, b in enumerate(BAD)])
def test_malformed_file(tmp_path, dotted, value, field, what):
    doc = copy.deepcopy(BASE)
    _set(doc, dotted, value)
    path = _write(tmp_path, doc)
    with pytest.raises(ScenarioError) as ei:
        scenarios.load(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: {field}: "), msg
    assert what in msg, msg


GRID_BAD = [
    ({"z": np.zeros((3, 3))}, "z must have shape (len(y), len(x)) = (2, 3), got (3, 3)"),
    ({"x": np.array([0.0, 50.0, 50.0])}, "x must be strictly increasing, but x[2] = 50 <= x[1] = 50"),
    ({"y": np.array([10.0, 0.0])}, "y must be strictly increasing"),
    ({"z": None}, "has no array 'z'"),
    ({"z": np.array([[0.0, np.nan, 0.0], [0.0, 0.0, 0.0]])}, "NaN or infinite"),
    ({"x": np.array([5.0])}, "at least 2 nodes"),
]


@pytest.mark.parametrize("arrays, what", GRID_BAD)
def test_malformed_grid(tmp_path, arrays, what):
    _grid_npz(tmp_path, **arrays)
    path = _write(tmp_path, GRID_BASE)
    with pytest.raises(ScenarioError) as ei:
        scenarios.load(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: terrain.file: ") and what in msg, msg


def test_missing_and_unreadable_files(tmp_path):
    path = _write(tmp_path, GRID_BASE)  # g.npz was never written
    with pytest.raises(ScenarioError, match=r"terrain\.file: elevation file not found: .*g\.npz"):
        scenarios.load(path)
    (tmp_path / "g.npz").mkdir()  # something there, but no file: said so, not "not found"
    with pytest.raises(ScenarioError, match=r"terrain\.file: elevation file is a folder, not a file: .*g\.npz"):
        scenarios.load(path)
    (tmp_path / "g.npz").rmdir()
    (tmp_path / "g.npz").write_text("not a zip")
    # said so, not NumPy's "This file contains pickled (object) data. If you trust t..."
    with pytest.raises(ScenarioError, match=r"terrain\.file: cannot read .* as \.npz: not a \.npz "
                                            r"archive \(it does not begin as a zip file does\)"):
        scenarios.load(path)
    doc = copy.deepcopy(GRID_BASE)
    doc["terrain"]["format"] = "geotiff"
    with pytest.raises(ScenarioError, match=r"terrain\.format: must be one of 'xyz', 'matplotlib'"):
        scenarios.load(_write(tmp_path, doc))
    missing = tmp_path / "nope.toml"
    with pytest.raises(ScenarioError, match=r"nope\.toml: \(file\): no such scenario file"):
        scenarios.load(missing)
    bad = _write(tmp_path, "name = 'x'\n[path\nstart = 1\n", "broken.toml")
    with pytest.raises(ScenarioError, match=r"broken\.toml: \(syntax\): not valid TOML"):
        scenarios.load(bad)
    # ScenarioError is a ValueError, so callers catching ValueError see it.
    assert issubclass(ScenarioError, ValueError)


# --------------------------------------------------------------------------- Jacksboro

# A hand-made route for examples/jacksboro.toml: climb out of the valley to 1.3 km (above
# every ridge + h_min), pass east of the zone at (22, 9), east and north of the one at
# (15, 16), north of the one at (8, 23), sink to the end. Turns up to 56 deg, climbs up to
# 10.9 deg, legs 1.9-2.2 km.
ROUTE = np.array([
    [27.0, 3.0, 0.45], [26.07, 4.86, 0.843], [25.42, 6.8, 1.235], [25.213, 8.869, 1.3],
    [25.006, 10.938, 1.3], [23.196, 11.902, 1.3], [21.337, 12.832, 1.3], [19.477, 13.761, 1.3],
    [18.802, 15.533, 1.3], [18.536, 17.595, 1.3], [18.27, 19.657, 1.3], [16.729, 20.627, 1.3],
    [14.733, 21.207, 1.3], [12.736, 21.786, 1.3], [11.212, 23.05, 1.3], [9.965, 24.713, 1.3],
    [8.579, 26.211, 1.3], [6.719, 27.14, 1.207], [4.86, 28.07, 0.979], [3.0, 29.0, 0.75],
])


@pytest.fixture(scope="module")
def jacksboro():
    return scenarios.load(JACKSBORO)


@pytest.fixture(scope="module")
def dem():
    """matplotlib's own copy of the DEM, the source the example was converted from: a load
    error here is a failure (matplotlib is a dependency and ships its sample data)."""
    import matplotlib.cbook as cbook

    d = cbook.get_sample_data("jacksboro_fault_dem.npz")
    return {k: np.asarray(d[k]) for k in d.files}


def test_jacksboro_loads(jacksboro, dem):
    sc = jacksboro
    assert isinstance(sc.terrain, terrain.GridTerrain)
    assert sc.constraint_model == "safe" and sc.units == "km"
    assert sc.origin == (36.44625, -84.41375, 0.0)
    # Shape, spacing and heights against the source DEM, converted as the example file says
    # (metres to km; 111.2 km per degree, times cos(latitude) east-west, as matplotlib's
    # hill-shading example does).
    elev = dem["elevation"].astype(float)
    assert sc.terrain.z.shape == elev.shape == (344, 403)
    assert float(sc.terrain.y[1] - sc.terrain.y[0]) == pytest.approx(111.2 * float(dem["dy"]), rel=1e-5)
    east = 111.2 * float(dem["dx"]) * math.cos(math.radians(float(dem["ymin"])))
    assert float(sc.terrain.x[1] - sc.terrain.x[0]) == pytest.approx(east, rel=1e-5)
    assert float(sc.terrain.x[-1]) == pytest.approx(402 * east, rel=1e-4)
    assert float(sc.terrain.z.min()) == pytest.approx(elev.min() / 1000, rel=1e-6)
    assert float(sc.terrain.z.max()) == pytest.approx(elev.max() / 1000, rel=1e-6)


def test_jacksboro_grid_is_matplotlibs_dem(jacksboro, dem, tmp_path):
    elev = dem["elevation"].astype(float)
    # Row 0 of the DEM is the northern edge; the grid's last row. Node (i, j) in km.
    np.testing.assert_allclose(np.asarray(jacksboro.terrain.z), elev[::-1] / 1000, rtol=1e-6)
    # The same file read straight from matplotlib gives the same nodes and the same heights
    # raised by at most 2 mm: its node coordinates are computed in float64 and float32 moves
    # them, which the heights make up for (the example's .npz holds float32 nodes).
    text = JACKSBORO.read_text().replace('file = "jacksboro_dem.npz"', 'file = "matplotlib:jacksboro_fault_dem.npz"')
    text = text.replace('format = "xyz"', 'format = "matplotlib"')
    direct = scenarios.load(_write(tmp_path, text, "jb.toml"))
    a, b = direct.terrain, jacksboro.terrain
    np.testing.assert_array_equal(np.asarray(a.x), np.asarray(b.x))
    np.testing.assert_array_equal(np.asarray(a.y), np.asarray(b.y))
    lift = np.asarray(a.z, np.float64) - np.asarray(b.z, np.float64)
    assert lift.min() >= 0 and lift.max() < 3e-6, (lift.min(), lift.max())
    flat = direct.replace(name=jacksboro.name, terrain=b)
    assert scenarios.equal(flat, jacksboro)


def test_jacksboro_is_feasible_and_certified(jacksboro):
    sc = jacksboro
    e = jax.jit(problem.evaluate)(ROUTE.astype(np.float32), sc)
    assert float(e.cv) == 0.0
    c = problem.certify(ROUTE, sc)
    assert bool(c.certified), c.reasons()
    # The direct line is not: it crosses all three zones and the ridges at any altitude <= 1.
    line = np.linspace(np.asarray(sc.start), np.asarray(sc.end), sc.n_waypoints)
    c = problem.certify(line, sc)
    assert not c.nofly_ok and not c.clearance_ok


def test_an_approximately_placed_map_says_so_in_every_export(jacksboro, tmp_path, capsys):
    """examples/jacksboro.toml's grid is in matplotlib's 111200 m-per-degree frame, not the
    exporters' transverse Mercator: its exports land up to 186 m off. [origin].approximate
    (and format = "matplotlib" with an origin) make every exported file and the CLI say so."""
    import argparse
    import types

    from uavjax import export as E
    from uavjax import run as cli
    from uavjax.scenario_file import MATPLOTLIB_PLACEMENT

    assert MATPLOTLIB_PLACEMENT in jacksboro.placement_warning
    files = E.export(ROUTE, jacksboro, tmp_path / "out", formats=("geojson", "plan", "waypoints"))
    doc = json.loads((tmp_path / "out" / "path.geojson").read_text())
    assert "placed on the Earth only approximately" in json.dumps(doc)
    assert "placed on the Earth only approximately" in (tmp_path / "out" / "path.plan").read_text()
    assert any(f.endswith(".waypoints.warning.txt") for f in files)
    # an explicit origin does not lift the warning: the approximation is in x and y
    E.export(ROUTE, jacksboro, tmp_path / "out2", formats=("geojson",), origin=tuple(jacksboro.origin))
    assert "placed on the Earth only approximately" in (tmp_path / "out2" / "path.geojson").read_text()
    folder = types.SimpleNamespace(partial=str(tmp_path / "cli"), out=str(tmp_path / "cli"))
    os.makedirs(folder.partial)
    cli._export(argparse.Namespace(force=False, algorithm="a"), jacksboro, folder, "j", ROUTE, ["plan"], True)
    err = capsys.readouterr().err.strip()
    assert err.startswith("WARNING: the local frame is placed on the Earth only approximately")
    assert err.endswith("do not fly these files")
    # an exact placement has none; an empty reason is refused
    sc1 = scenarios.get("scenario1").replace(origin=(36.0, -84.0, 0.0))
    assert sc1.placement_warning == ""
    text = JACKSBORO.read_text().replace(
        'approximate = "matplotlib\'s conversion of degrees, 111200 m per degree"', 'approximate = " "')
    with pytest.raises(ScenarioError, match="origin.approximate: must say why"):
        scenarios.load(_write(tmp_path, text, "jb.toml"))
