"""Hostile input to the command line and the API: every failure is one line on stderr naming
the file or the field, exit status 2, no traceback, and the output folder either untouched or
complete.

Almost every case is refused before anything is compiled (the checks run first), in this
process; the few that need a finished sweep share one tiny run folder.
"""

from __future__ import annotations

import json
import os
import stat
import zipfile
from pathlib import Path

import jax
import numpy as np
import pytest
from reliability_helpers import assert_one_line, easy, main, tree_digest, write_scenario

from uavjax import api, scenarios
from uavjax.scenarios import ScenarioError

TINY = ["--runs", "3", "--generations", "2", "--pop-size", "8", "--quiet", "--no-plot"]


# ------------------------------------------------------------------------- arguments

ARGUMENT_CASES = [
    (["--runs", "abc"], ["--runs", "abc"]),
    (["--runs", "0"], ["--runs", ">= 1"]),
    (["--runs", "-3"], ["--runs"]),
    (["--runs", "2.5"], ["--runs", "2.5"]),
    (["--runs", "1000000000000"], ["--runs", "GB"]),
    (["--generations", "0"], ["--generations"]),
    (["--generations", "ten"], ["--generations", "ten"]),
    (["--generations", "1000000000000"], ["--generations", "<="]),
    (["--generations", "1000000000", "--runs", "1000"], ["--generations", "GB"]),
    (["--pop-size", "3"], ["--pop-size", ">= 4"]),
    (["--pop-size", "1000000000"], ["--pop-size", "GB"]),
    (["--pop-size", ""], ["--pop-size"]),
    (["--seed", "-1"], ["--seed", "4294967295"]),
    (["--seed", "4294967296"], ["--seed", "4294967295"]),
    (["--seed", "1" + "0" * 30], ["--seed"]),
    (["--seed", "x"], ["--seed", "x"]),
    (["--chunk", "0"], ["--chunk"]),
    (["--chunk", "many"], ["--chunk"]),
    (["--local-rate", "0"], ["--local-rate"]),
    (["--local-rate", "6"], ["--local-rate"]),
    (["--local-rate", "nan"], ["--local-rate"]),
    (["--local-rate", "fast"], ["--local-rate", "fast"]),
    (["--local-rate", "0.5", "--algorithm", "nsga3"], ["--local-rate", "nsga3"]),
    (["--cpu-devices", "0"], ["--cpu-devices", "1..3"]),
    (["--cpu-devices", "4"], ["--cpu-devices", "1..3", "--runs"]),
    (["--cpu-devices", "two"], ["--cpu-devices", "two"]),
    (["--pick", "xyz"], ["--pick", "xyz"]),
    (["--pick", "-1"], ["--pick"]),
    (["--pick", "8"], ["--pick", "0..7"]),
    (["--pick", "x" * 5000], ["--pick", "..."]),
    (["--export", "kml"], ["--export", "kml", "geojson"]),
    (["--export", ","], ["--export"]),
    (["--export", "geojson,shp"], ["--export", "shp"]),
    (["--algorithm", "nope"], ["--algorithm", "nope", "ansga3-pps"]),
    (["--algorithm", "y" * 10000], ["--algorithm", "..."]),
    (["--model", "strict"], ["--model", "strict"]),
    (["--model", "paper", "--safe"], ["--model", "one choice"]),
    (["--paper-model", "--safe"], ["--model"]),
    (["--model", "safe", "--paper-model"], ["--model"]),
    (["--frobnicate"], ["--frobnicate"]),
    (["scenario9"], ["scenario9", "scenario1"]),
    (["missing-file.toml"], ["missing-file.toml", "no such scenario file"]),
]


@pytest.mark.parametrize("args,needles", ARGUMENT_CASES, ids=[" ".join(a)[:40] for a, _ in ARGUMENT_CASES])
def test_bad_argument_one_line_nothing_created(tmp_path, args, needles):
    out = tmp_path / "out"
    head = [] if args[0].startswith("scenario") or args[0].endswith(".toml") else ["scenario2"]
    # The case's flags come last: argparse keeps the last of a repeated flag.
    rc, stdout, err = main(*head, *TINY, *args, "--out", out)
    assert_one_line(rc, err, *needles)
    assert not stdout and not os.listdir(tmp_path)


def test_cpu_devices_asked_for_once_jax_runs_one_line(tmp_path):
    # JAX takes its CPU device count only before it starts: in this process it runs already
    jax.devices()
    out = tmp_path / "out"
    rc, stdout, err = main("scenario2", *TINY, "--cpu-devices", "2", "--out", out)
    assert_one_line(rc, err, "--cpu-devices", "already running with 1", "on its own")
    assert not stdout and not os.listdir(tmp_path)


def test_no_scenario_one_line():
    rc, _, err = main()
    assert_one_line(rc, err, "scenario")


# ------------------------------------------------------------------- scenario files

def _text(old: str, new: str, base: str | None = None) -> str:
    base = easy() if base is None else base
    assert old in base, old
    return base.replace(old, new)


FILE_CASES = [
    ("h_min huge integer", _text("h_min = 0.5", "h_min = 1" + "0" * 400), "limits.h_min"),
    ("upper beyond float32", _text("upper = [300.0, 300.0, 4.0]", "upper = [1e39, 1e39, 1e39]"), "bounds.upper[0]"),
    ("l_max beyond float32", _text("l_max = 500.0", "l_max = 1e39"), "limits.l_max"),
    ("l_max inf", _text("l_max = 500.0", "l_max = inf"), "limits.l_max"),
    ("h_min nan", _text("h_min = 0.5", "h_min = nan"), "limits.h_min"),
    ("n_waypoints 1e12", _text("n_waypoints = 8", "n_waypoints = 1000000000000"), "path.n_waypoints"),
    ("n_samples_safe 1e9", _text("n_samples_safe = 20", "n_samples_safe = 1000000000"), "path.n_samples_safe"),
    ("n_waypoints 2", _text("n_waypoints = 8", "n_waypoints = 2"), "path.n_waypoints"),
    ("n_waypoints float", _text("n_waypoints = 8", "n_waypoints = 8.0"), "path.n_waypoints"),
    ("start equals end", _text("end = [300.0, 300.0, 3.5]", "end = [1.0, 1.0, 3.0]"), "path.end"),
    ("start next to end", _text("end = [300.0, 300.0, 3.5]", "end = [1.1, 1.0, 3.0]"), "path.end"),
    ("origin at the pole", _text("lat = 36.0", "lat = 90.0"), "origin.lat"),
    ("origin at -89.5", _text("lat = 36.0", "lat = -89.5"), "origin.lat"),
    ("origin lon 181", _text("lon = -84.0", "lon = 181.0"), "origin.lon"),
    ("peak L1 rounds to 0", _text("L1 = 50.0", "L1 = 1e-50"), "terrain.peaks[0].L1"),
    ("peak h string", _text("h = 0.1", 'h = "tall"'), "terrain.peaks[0].h"),
    ("zero radius zone", easy() + "\n[[zones]]\nx = 100.0\ny = 100.0\nr = 0.0\n", "zones[0].r"),
    ("model strict", 'constraint_model = "strict"\n' + easy(), "constraint_model"),
    ("literal_g3 yes", 'literal_g3 = "yes"\n' + easy(), "literal_g3"),
    ("unknown key", 'x' * 3000 + ' = 1\n' + easy(), "unknown key"),
    ("huge start array", _text("start = [1.0, 1.0, 3.0]", "start = [" + ", ".join(["1.0"] * 200_000) + "]"), "path.start"),
    ("not TOML", "{", "(syntax)"),
    ("empty file", "", "missing required key"),
    ("missing limits", easy().split("[limits]")[0], "limits"),
    ("start outside box", _text("start = [1.0, 1.0, 3.0]", "start = [-5.0, 1.0, 3.0]"), "path.start"),
    ("theta 180", _text("theta_max_deg = 179.99", "theta_max_deg = 180.0"), "limits.theta_max_deg"),
]


@pytest.mark.parametrize("label,text,field", FILE_CASES, ids=[c[0] for c in FILE_CASES])
def test_bad_scenario_file_one_line_naming_file_and_field(tmp_path, label, text, field):
    scen = write_scenario(tmp_path, text, "s.toml")
    out = tmp_path / "out"
    rc, _, err = main(scen, *TINY, "--out", out)
    line = assert_one_line(rc, err, "s.toml", field)
    assert len(line) < 400
    assert not out.exists() and not os.path.exists(f"{out}.partial")


def test_upper_case_toml_is_read_as_a_file_and_other_files_are_named(tmp_path):
    # A .TOML file is a scenario file (its bad field is reported, so it was read); a file
    # with another suffix is not taken for a built-in's misspelling without saying why.
    scen = write_scenario(tmp_path, _text("h_min = 0.5", "h_min = nan"), "s.TOML")
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "s.TOML", "limits.h_min")
    txt = write_scenario(tmp_path, easy(), "s.txt")
    rc, _, err = main(txt, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "s.txt", "must end in .toml")


def test_non_utf8_file_names_the_file(tmp_path):
    scen = write_scenario(tmp_path, easy().encode() + b"\n# caf\xfc\n", "latin.toml")
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "latin.toml", "UTF-8")


def test_scenario_folder_instead_of_file(tmp_path):
    (tmp_path / "dir.toml").mkdir()
    rc, _, err = main(tmp_path / "dir.toml", *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "dir.toml", "not a regular file")


def _grid_file(tmp_path, x, y, z, scale: str = "") -> str:
    np.savez(tmp_path / "dem.npz", x=np.asarray(x), y=np.asarray(y), z=np.asarray(z))
    grid = f'[terrain]\ntype = "grid"\nfile = "dem.npz"\n{scale}'
    text = easy()
    return text[: text.index("[terrain]")] + grid


GRID_CASES = [
    ("xy_scale 1e-300", dict(x=[0.0, 1.0, 2.0], y=[0.0, 1.0]), "xy_scale = 1e-300\n", "terrain.xy_scale"),
    # Positive in float32 but subnormal: XLA on CPU flushes it to 0, and the heights were NaN.
    ("xy_scale subnormal", dict(x=[0.0, 50.0, 100.0], y=[0.0, 100.0]), "xy_scale = 1e-40\n", "terrain.xy_scale"),
    ("x steps subnormal", dict(x=[0.0, 1e-39, 2e-39], y=[0.0, 1.0]), "", "flushed to 0"),
    ("x distinct only in float64", dict(x=[0.0, 1.0, 1.0 + 1e-12], y=[0.0, 1.0]), "", "float32"),
    ("x decreasing", dict(x=[0.0, 2.0, 1.0], y=[0.0, 1.0]), "", "strictly increasing"),
    ("z scaled past 1e9", dict(x=[0.0, 1.0, 2.0], y=[0.0, 1.0]), "z_scale = 1e12\n", "terrain.z_scale"),
    # a grid beside the box made the whole map its edge height (a DEM in the crs's numbers)
    ("grid outside the box", dict(x=[5000.0, 5001.0, 5002.0], y=[0.0, 1.0]), "", "none of the box"),
]


@pytest.mark.parametrize("label,xy,scale,needle", GRID_CASES, ids=[c[0] for c in GRID_CASES])
def test_bad_grid_names_the_file_and_field(tmp_path, label, xy, scale, needle):
    z = np.ones((len(xy["y"]), len(xy["x"])))
    scen = write_scenario(tmp_path, _grid_file(tmp_path, xy["x"], xy["y"], z, scale), "g.toml")
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "g.toml", "terrain.", needle)


def test_grid_with_nan_heights(tmp_path):
    z = np.ones((2, 3))
    z[1, 1] = np.nan
    scen = write_scenario(tmp_path, _grid_file(tmp_path, [0.0, 1.0, 2.0], [0.0, 1.0], z), "g.toml")
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "g.toml", "terrain.file", "NaN")


def test_grid_with_complex_heights(tmp_path):
    # NumPy would drop the imaginary part with a warning; the loader refuses the array.
    z = np.ones((2, 3)) + 1j
    scen = write_scenario(tmp_path, _grid_file(tmp_path, [0.0, 1.0, 2.0], [0.0, 1.0], z), "g.toml")
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "o")
    assert_one_line(rc, err, "g.toml", "terrain.file", "array 'z'", "complex")


def test_loader_latitude_range_is_the_exporters():
    """The loader refuses exactly the origins the exporters refuse."""
    from uavjax import export
    from uavjax.scenario_file import ORIGIN_LAT_LIMIT

    export.local_to_geodetic(np.zeros((1, 3)), (ORIGIN_LAT_LIMIT, 0.0, 0.0))
    export.local_to_geodetic(np.zeros((1, 3)), (-ORIGIN_LAT_LIMIT, 0.0, 0.0))
    for lat in (ORIGIN_LAT_LIMIT + 1e-6, -ORIGIN_LAT_LIMIT - 1e-6):
        with pytest.raises(ValueError):
            export.local_to_geodetic(np.zeros((1, 3)), (lat, 0.0, 0.0))


# ------------------------------------------------------------------------ output folders

def test_out_is_a_file(tmp_path):
    (tmp_path / "f").write_text("keep")
    rc, _, err = main("scenario2", *TINY, "--out", tmp_path / "f")
    assert_one_line(rc, err, "--out", "is a file")
    assert (tmp_path / "f").read_text() == "keep"


def test_out_below_a_file(tmp_path):
    (tmp_path / "f").write_text("keep")
    rc, _, err = main("scenario2", *TINY, "--out", tmp_path / "f" / "sub")
    assert_one_line(rc, err, "--out", "is a file")


def test_out_dangling_symlink(tmp_path):
    os.symlink(tmp_path / "nowhere", tmp_path / "link")
    rc, _, err = main("scenario2", *TINY, "--out", tmp_path / "link")
    assert_one_line(rc, err, "--out", "dangling")
    assert not (tmp_path / "nowhere").exists()


def test_out_a_folder_of_the_users_is_never_replaced(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    rc, _, err = main("scenario2", *TINY, "--out", mine)
    assert_one_line(rc, err, "--out", "not a uavjax run folder")
    assert tree_digest(mine) == {"thesis.tex": tree_digest(mine)["thesis.tex"]}


def test_out_where_nothing_can_be_created():
    rc, _, err = main("scenario2", *TINY, "--out", "/proc/uavjax-cannot-be-here/run")
    assert_one_line(rc, err, "--out")


def _read_only(monkeypatch, folder):
    """``folder`` read-only as far as the permission checks can tell: chmod, and, since root
    (which this suite may run as) ignores modes, ``os.access`` answering as for a user."""
    folder.chmod(stat.S_IRUSR | stat.S_IXUSR)
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, *a, **k: (
        False if os.path.abspath(p) == str(folder) and mode & os.W_OK else real(p, mode, *a, **k)))


def test_out_not_writable(tmp_path, monkeypatch):
    ro = tmp_path / "ro"
    ro.mkdir()
    _read_only(monkeypatch, ro)
    rc, _, err = main("scenario2", *TINY, "--out", ro / "run")
    assert_one_line(rc, err, "--out", "ro", "not writable")
    assert not os.listdir(ro)


def test_out_existing_run_folder_not_writable(shared_run, monkeypatch):
    before = tree_digest(shared_run)
    _read_only(monkeypatch, shared_run)
    try:
        rc, _, err = main(shared_run.parent / "easy.toml", *TINY, "--out", shared_run)
    finally:
        shared_run.chmod(0o755)
    assert_one_line(rc, err, "--out", "not writable")
    assert tree_digest(shared_run) == before


def test_resume_folder_not_writable(tmp_path, monkeypatch):
    out, part = _partial(tmp_path)
    _read_only(monkeypatch, part)
    try:
        rc, _, err = main("--resume", out)
    finally:
        part.chmod(0o755)
    assert_one_line(rc, err, "--resume", "not writable")


def test_empty_out_is_refused_not_replaced_by_the_default(tmp_path, monkeypatch):
    """--out "" (an unset shell variable) would otherwise mean results/runs/... here."""
    monkeypatch.chdir(tmp_path)
    scen = write_scenario(tmp_path)
    for args in ([scen, *TINY, "--out", ""], ["--resume", tmp_path / "run", "--out", ""]):
        rc, _, err = main(*args)
        assert_one_line(rc, err, "--out", "must name a folder")
        assert sorted(os.listdir(tmp_path)) == ["easy.toml"]


@pytest.mark.parametrize("value", ["0.0", "1e-40"])  # 1e-40: a float32 subnormal, 0 to XLA
def test_scenario_file_with_l_min_zero_is_refused(tmp_path, value):
    """A leg of length 0 has no heading, so the turns at its ends could not be certified."""
    scen = write_scenario(tmp_path, easy().replace("l_min = 0.001\n", f"l_min = {value}\n"))
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "run")
    assert_one_line(rc, err, "easy.toml", "limits.l_min", "must be > 0")
    assert sorted(os.listdir(tmp_path)) == ["easy.toml"]


def test_out_with_an_interrupted_run_beside_it(tmp_path):
    (tmp_path / "run.partial").mkdir()
    rc, _, err = main("scenario2", *TINY, "--out", tmp_path / "run")
    assert_one_line(rc, err, "run.partial", "--resume")
    assert not (tmp_path / "run").exists()


def test_out_folder_with_a_corrupt_record_is_not_taken_for_a_run(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "settings.json").write_text("{")
    rc, _, err = main("scenario2", *TINY, "--out", tmp_path / "run")
    assert_one_line(rc, err, "not a uavjax run folder")
    assert (tmp_path / "run" / "settings.json").read_text() == "{"


def _finished_run_folder(run) -> dict:
    """``run``: a finished run's folder by hand, its record listing the one file it wrote
    (``summary.json``); returns the record."""
    run.mkdir()
    record = {"argv": ["scenario2"], "out": str(run), "scenario": "scenario2",
              "scenario_fingerprint": "x", "files": ["summary.json"]}
    (run / "settings.json").write_text(json.dumps(record))
    (run / "summary.json").write_text("{}")
    return record


def test_out_run_folder_holding_a_file_of_the_users_is_refused(tmp_path):
    """A run replaces its folder whole: a file the earlier run did not write (listed in its
    record) was deleted with it, silently."""
    run = tmp_path / "run"
    _finished_run_folder(run)
    (run / "myfile.txt").write_text("mine")
    before = tree_digest(run)
    rc, _, err = main("scenario2", *TINY, "--out", run)
    assert_one_line(rc, err, "also holds files the run did not write ('myfile.txt')")
    assert tree_digest(run) == before
    # a record without the list (an older run) is replaced as before; one whose settings.json
    # is not a record says so
    (run / "settings.json").write_text(json.dumps({"not": "a record"}))
    rc, _, err = main("scenario2", *TINY, "--out", run)
    assert_one_line(rc, err, "its settings.json is not a uavjax run record")


# ------------------------------------------------------------------------------ resume

def _partial(tmp_path, scen_file=None, **over) -> tuple:
    """A run record as a fresh run writes it first (no checkpoint yet), by hand."""
    scen_file = scen_file or write_scenario(tmp_path)
    fp = api.data_fingerprint(scenarios.load(scen_file))
    out = tmp_path / "run"
    part = tmp_path / "run.partial"
    part.mkdir()
    argv = [str(scen_file), *TINY, "--out", str(out)]
    record = {"argv": argv, "out": str(out), "cwd": str(tmp_path), "scenario": str(scen_file),
              "scenario_fingerprint": fp, "sweep": {}}
    record.update(over)
    (part / "settings.json").write_text(json.dumps(record))
    return out, part


CORRUPT_RECORDS = [
    ("empty", b"", "empty file"),
    ("open brace", b"{", "not valid JSON"),
    ("a list", b"[]", "not a JSON object"),
    ("binary", b"\xff\xfe\x00", "corrupt run record"),
    ("no argv", json.dumps({"out": "x", "scenario": "s", "scenario_fingerprint": "f"}).encode(), "argv"),
    ("argv not a list", json.dumps({"argv": "scenario1", "out": "x", "scenario": "s",
                                    "scenario_fingerprint": "f"}).encode(), "argv"),
    ("no fingerprint", json.dumps({"argv": [], "out": "x", "scenario": "s"}).encode(), "scenario_fingerprint"),
]


@pytest.mark.parametrize("label,content,needle", CORRUPT_RECORDS, ids=[c[0] for c in CORRUPT_RECORDS])
def test_corrupt_run_record(tmp_path, label, content, needle):
    out, part = _partial(tmp_path)
    (part / "settings.json").write_bytes(content)
    before = tree_digest(part)
    rc, _, err = main("--resume", out)
    assert_one_line(rc, err, "settings.json", needle)
    assert tree_digest(part) == before and not out.exists()


def _valid_npz(path):
    np.savez(path, meta=np.frombuffer(json.dumps({"t": 1, "fingerprint": "x", "n_leaves": 1}).encode(), np.uint8),
             state_0=np.zeros(3))


CORRUPT_CHECKPOINTS = {
    "zero bytes": lambda p: p.write_bytes(b""),
    "random bytes": lambda p: p.write_bytes(os.urandom(4096)),
    "open brace": lambda p: p.write_bytes(b"{"),
    "truncated": lambda p: (_valid_npz(p), p.write_bytes(p.read_bytes()[:150])),
    "no meta": lambda p: np.savez(p, state_0=np.zeros(3)),
    "meta not JSON": lambda p: np.savez(p, meta=np.frombuffer(b"{", np.uint8)),
    "missing state": lambda p: np.savez(p, meta=np.frombuffer(
        json.dumps({"t": 1, "fingerprint": "x", "n_leaves": 2}).encode(), np.uint8), state_0=np.zeros(3)),
    "pickled object": lambda p: np.savez(p, meta=np.array([{"t": 1}], dtype=object)),
}


@pytest.mark.parametrize("label", list(CORRUPT_CHECKPOINTS))
def test_corrupt_checkpoint(tmp_path, label):
    out, part = _partial(tmp_path)
    ck = part / "checkpoint.npz"
    CORRUPT_CHECKPOINTS[label](ck)
    before = tree_digest(part)
    rc, _, err = main("--resume", out)
    assert_one_line(rc, err, "checkpoint.npz", "corrupt checkpoint")
    assert tree_digest(part) == before and not out.exists()


def test_truncated_checkpoint_really_is_a_broken_zip(tmp_path):
    _, part = _partial(tmp_path)
    CORRUPT_CHECKPOINTS["truncated"](part / "checkpoint.npz")
    with pytest.raises(zipfile.BadZipFile):
        zipfile.ZipFile(part / "checkpoint.npz").testzip()


def test_resume_nothing_there_creates_nothing(tmp_path):
    rc, _, err = main("--resume", tmp_path / "rel" / "run")
    assert_one_line(rc, err, "--resume", "no interrupted run")
    assert not os.listdir(tmp_path)


def test_resume_relative_folder_that_is_not_there(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, _, err = main("--resume", "rel/run")
    assert_one_line(rc, err, "--resume")
    assert not os.listdir(tmp_path)


CONFLICTS = [
    (["--generations", "50"], "--generations"),
    (["--runs", "7"], "--runs"),
    (["--pop-size", "12"], "--pop-size"),
    (["--seed", "5"], "--seed"),
    (["--algorithm", "nsga2-pm"], "--algorithm"),
    (["--model", "paper"], "constraint model"),
    (["--paper-model"], "constraint model"),
    (["--literal-g3"], "--literal-g3"),
    (["--local-rate", "0.5"], "--local-rate"),
    (["--cpu-devices", "2"], "--cpu-devices"),
    (["scenario3"], "SCENARIO"),
    (["--out", "/tmp/elsewhere-uavjax"], "--out"),
]


@pytest.mark.parametrize("extra,needle", CONFLICTS, ids=[" ".join(c[0]) for c in CONFLICTS])
def test_resume_refuses_a_changed_sweep(tmp_path, extra, needle):
    out, part = _partial(tmp_path)
    before = tree_digest(part)
    args = ["--resume", str(out), *extra] if extra[0] != "scenario3" else ["scenario3", "--resume", str(out)]
    rc, _, err = main(*args)
    assert_one_line(rc, err, "--resume", needle)
    assert tree_digest(part) == before and not out.exists()


def test_resume_same_values_are_not_a_conflict_but_a_changed_file_is(tmp_path):
    """Repeating the saved sizes is accepted; the scenario file edited under the run (same
    name, other zones) is refused by its data fingerprint."""
    scen = write_scenario(tmp_path)
    out, part = _partial(tmp_path, scen)
    scen.write_text(easy() + "\n[[zones]]\nx = 150.0\ny = 150.0\nr = 10.0\n")
    before = tree_digest(part)
    rc, _, err = main("--resume", out, "--runs", "3", "--generations", "2")
    assert_one_line(rc, err, "--resume", "has changed", "fingerprint")
    assert tree_digest(part) == before


@pytest.mark.parametrize("extra", [["--model", "safe"], ["--safe"], ["--local-rate", "1.0"],
                                   ["--cpu-devices", "1"], ["--algorithm", "ansga3-pps"]],
                         ids=lambda e: " ".join(e))
def test_resume_accepts_a_flag_that_repeats_the_saved_default(tmp_path, extra):
    """The saved run chose neither a model (the file's default, safe, as a real run records
    it) nor a local rate (LOCAL_RATE = 1.0): naming those values is no change. Accepted, the
    resume goes on to the data check, which the edited file fails: no sweep is compiled."""
    scen = write_scenario(tmp_path)
    out, part = _partial(tmp_path, scen, sweep={"constraint_model": "safe"})
    scen.write_text(easy() + "\n[[zones]]\nx = 150.0\ny = 150.0\nr = 10.0\n")
    rc, _, err = main("--resume", out, *extra)
    assert_one_line(rc, err, "--resume", "has changed")


@pytest.mark.parametrize("extra,needle", [(["--model", "paper"], "uses 'safe'"),
                                          (["--local-rate", "0.5"], "--local-rate 0.5 differs")],
                         ids=["model", "local-rate"])
def test_resume_still_refuses_another_value_of_a_defaulted_flag(tmp_path, extra, needle):
    out, part = _partial(tmp_path, sweep={"constraint_model": "safe"})
    before = tree_digest(part)
    rc, _, err = main("--resume", out, *extra)
    assert_one_line(rc, err, "--resume", needle)
    assert tree_digest(part) == before and not out.exists()


def test_resume_while_the_run_still_goes_on(tmp_path):
    from uavjax.run_folder import RunFolder

    out, part = _partial(tmp_path)
    holder = RunFolder(str(out))
    holder.lock()  # as the running process holds it
    try:
        rc, _, err = main("--resume", out)
    finally:
        os.close(holder._lock_fd)
    assert_one_line(rc, err, "run.partial", "in use")


def test_resume_of_a_finished_run(shared_run):
    rc, _, err = main("--resume", shared_run)
    assert_one_line(rc, err, "finished run")


def test_resume_of_an_old_layout_folder(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "checkpoint.npz").write_bytes(b"PK")
    rc, _, err = main("--resume", tmp_path / "old")
    assert_one_line(rc, err, "older uavjax")


def test_resume_applies_export_and_finishes_a_run_with_no_checkpoint(tmp_path):
    """A run killed before its first checkpoint resumes from generation 0; --export given on
    resume applies (the help says so); the folder is complete and the .partial is gone."""
    out, part = _partial(tmp_path)
    rc, stdout, err = main("--resume", out, "--export", "geojson")
    assert rc == 0, err
    assert (out / "easy-ansga3-pps.geojson").exists() and not part.exists()
    assert not [n for n in os.listdir(out) if n.startswith(".tmp") or n == "checkpoint.npz"]


def test_interrupt_keeps_the_checkpoint_and_says_how_to_resume(tmp_path, monkeypatch):
    """Ctrl-C during the sweep: exit 130, one line naming OUT.partial and --resume OUT; OUT
    itself is not created, the checkpoint stays."""
    import uavjax.api

    def interrupted(*args, checkpoint_dir=None, **kwargs):
        (Path(checkpoint_dir) / "checkpoint.npz").write_bytes(b"a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(uavjax.api, "optimize", interrupted)
    out = tmp_path / "run"
    rc, _, err = main(write_scenario(tmp_path), *TINY, "--out", out)
    line = assert_one_line(rc, err, f"{out}.partial", f"--resume {out}", code=130)
    assert line.startswith("interrupted")
    assert not out.exists() and (tmp_path / "run.partial" / "checkpoint.npz").exists()


def test_ctrl_c_between_checkpoints_loses_nothing(tmp_path, monkeypatch):
    """A real sweep interrupted from its progress bar at generation 10, before its first
    checkpoint (every 20): the 10 generations are saved, and the resume writes exactly the
    populations of an uninterrupted run."""
    from uavjax import run as cli_run

    scen = write_scenario(tmp_path)
    sizes = ["--runs", "2", "--generations", "20", "--pop-size", "8", "--chunk", "20", "--no-plot"]
    rc, _, err = main(scen, *sizes, "--out", tmp_path / "whole")
    assert rc == 0, err

    def ctrl_c(bar, done, total):
        if done == 10:
            raise KeyboardInterrupt

    with monkeypatch.context() as m:
        m.setattr(cli_run.Progress, "__call__", ctrl_c)
        rc, _, err = main(scen, *sizes, "--out", tmp_path / "cut")
    assert_one_line(rc, err, f"--resume {tmp_path / 'cut'}", code=130)
    with np.load(tmp_path / "cut.partial" / "checkpoint.npz") as saved:
        assert json.loads(bytes(saved["meta"]).decode())["t"] == 10
    rc, _, err = main("--resume", tmp_path / "cut")
    assert rc == 0, err
    with np.load(tmp_path / "whole" / "populations.npz") as a, np.load(tmp_path / "cut" / "populations.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_interrupt_before_the_first_checkpoint_leaves_the_disk_as_it_was(tmp_path, monkeypatch):
    """Ctrl-C before any checkpoint (say, while compiling): "nothing to resume" is true, so
    the run.partial it had made is gone and a new run into the same folder is not refused."""
    import uavjax.api

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(uavjax.api, "optimize", interrupted)
    scen = write_scenario(tmp_path)
    rc, _, err = main(scen, *TINY, "--out", tmp_path / "run")
    line = assert_one_line(rc, err, "nothing to resume", code=130)
    assert line.startswith("interrupted")
    assert sorted(os.listdir(tmp_path)) == ["easy.toml"]


def test_interrupted_resume_with_no_checkpoint_keeps_its_folder(tmp_path, monkeypatch):
    """The same on a --resume whose checkpoint was deleted: the folder is the user's run and
    stays, and the line says that --resume starts it again."""
    import uavjax.api

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(uavjax.api, "optimize", interrupted)
    out, part = _partial(tmp_path)
    before = tree_digest(part)
    rc, _, err = main("--resume", out)
    assert_one_line(rc, err, f"--resume {out}", "generation 0", code=130)
    assert tree_digest(part) == before and not out.exists()


def test_help_states_what_resume_takes(capsys):
    from uavjax import run as cli_run

    with pytest.raises(SystemExit) as e:
        cli_run.main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    text = " ".join(out.split())
    for flag in ("--export", "--pick", "--force", "--no-plot", "refused if they differ"):
        assert flag in text


# ---------------------------------------------------------------- failures after a run

@pytest.fixture(scope="module")
def shared_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("shared")
    scen = write_scenario(d)
    out = d / "run"
    rc, _, err = main(scen, *TINY, "--out", out)
    assert rc == 0, err
    return out


def test_failed_export_leaves_the_old_folder_as_it_was(shared_run, tmp_path):
    """A wall no path clears: --export is refused after the sweep; the earlier run's folder
    keeps every byte, and no .partial or checkpoint is left beside it."""
    from reliability_helpers import wall

    target = tmp_path / "target"
    import shutil

    shutil.copytree(shared_run, target)
    before = tree_digest(target)
    scen = write_scenario(tmp_path, wall(), "wall.toml")
    rc, _, err = main(scen, *TINY, "--seed", "2", "--export", "geojson", "--out", target)
    assert_one_line(rc, err, "--export")
    assert tree_digest(target) == before
    assert not os.path.exists(f"{target}.partial")
    assert sorted(os.listdir(tmp_path)) == ["target", "wall.toml"]


def test_bad_pick_after_a_finished_run_folder(shared_run, tmp_path):
    """--seed 2 --pick 999 on an existing folder: refused before any write (999 >= pop-size)."""
    before = tree_digest(shared_run)
    rc, _, err = main(shared_run.parent / "easy.toml", *TINY, "--seed", "2", "--pick", "999", "--out", shared_run)
    assert_one_line(rc, err, "--pick")
    assert tree_digest(shared_run) == before


def test_shared_run_folder_is_complete(shared_run):
    names = set(os.listdir(shared_run))
    assert {"settings.json", "summary.json", "populations.npz"} <= names
    assert not [n for n in names if n.startswith(".tmp") or n == "checkpoint.npz"]


# ----------------------------------------------------------------------------- the API

def test_api_sizes_and_seed_are_checked_before_anything_is_built():
    for kwargs, field in ((dict(runs=0), "runs"), (dict(pop_size=3), "pop_size"),
                          (dict(generations=0), "generations"), (dict(seed=-1), "seed"),
                          (dict(seed=2**32), "seed"), (dict(runs=True), "runs"),
                          (dict(runs=10**12), "runs"), (dict(chunk=0), "chunk")):
        with pytest.raises(api.InputError) as e:
            api.optimize("scenario1", **kwargs)
        assert e.value.field == field, (kwargs, str(e.value))


def test_api_memory_estimate_names_the_largest_size():
    with pytest.raises(api.InputError) as e:
        api.check_memory(30, 100, 500, 54, available=10**6)
    assert "GB" in str(e.value)
    assert api.check_memory(30, 100, 500, 54, available=10**12) < 10**12
    with pytest.raises(api.InputError) as e:
        api.check_memory(30, 10**5, 500, 54, available=10**9)
    assert e.value.field == "pop_size"


def _ring(n: int, cx: float = 150.0, cy: float = 60.0, r: float = 5.0) -> np.ndarray:
    t = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    return np.stack([cx + r * np.cos(t), cy + r * np.sin(t)], axis=-1)


@pytest.mark.parametrize("model", ["safe", "paper"])
def test_memory_estimate_counts_polygon_vertices(model):
    """Finding 5: a 4000-vertex ring took 11.6 GB at --runs 2 --pop-size 20 (measured) but
    passed the check, which counted circles only. The polygon term grows with the vertices
    (8 -> 800: 100 times), and at those sizes 2 GB is refused for an 800-vertex ring (2.6 GB
    estimated), not for an octagon."""
    from uavjax.terrain import analytic

    def scen(*polys):
        return scenarios.make(name="rings", terrain=analytic(**scenarios.PAPER_PEAKS), polygons=polys,
                              constraint_model=model, **scenarios.PAPER_SETTINGS)

    s0, s8, s800 = scen(), scen(_ring(8)), scen(_ring(800))
    e0, e8, e800 = (api._eval_floats(s) for s in (s0, s8, s800))
    assert e8 > e0 and (e800 - e0) == 100 * (e8 - e0)
    api.check_memory(2, 20, 2, s0.n_var, s8, available=2 * 10**9)
    with pytest.raises(api.InputError) as e:
        api.check_memory(2, 20, 2, s0.n_var, s800, available=2 * 10**9)
    assert "polygon" in e.value.field


def test_cli_refuses_a_polygon_too_large_for_the_memory(tmp_path, monkeypatch):
    """The same through a zones_file at the default sizes (30 runs of 100: about 36 GB with
    a 400-vertex ring, 0.3 GB without), refused in one line before anything is written or compiled
    (the available memory pinned at 8 GB, so the answer does not depend on this machine)."""
    import pyproj  # noqa: F401 - the geo extra, part of the test extra: missing, it must fail
    import shapely  # noqa: F401
    # A 400-vertex ring of 0.05 deg around (-82.3, 36.45), inside the box, off the diagonal.
    ring = _ring(400, -82.3, 36.45, 0.05).tolist()
    (tmp_path / "ring.geojson").write_text(json.dumps(
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon", "coordinates": [ring + ring[:1]]}}))
    scen = write_scenario(tmp_path, easy().replace("[origin]", 'zones_file = "ring.geojson"\n[origin]'))
    monkeypatch.setattr(api, "available_memory", lambda: 8 * 10**9)
    rc, _, err = main(scen, "--quiet", "--out", tmp_path / "run")
    assert_one_line(rc, err, "polygon", "GB")
    assert sorted(os.listdir(tmp_path)) == ["easy.toml", "ring.geojson"]


def test_api_refuses_nan_paths_and_scenarios():
    s = scenarios.get("scenario1", constraint_model="safe")
    p = np.linspace(np.asarray(s.start), np.asarray(s.end), s.n_waypoints)
    p[3, 1] = np.nan
    with pytest.raises(api.InputError, match=r"paths: coordinate \(3, 1\) is nan"):
        api.evaluate(p, s)
    with pytest.raises(api.InputError, match=r"must have shape"):
        api.evaluate(p[:5], s)
    # beyond the kernel's clip at 1e9 f1 came out 1000x short; complex parts were dropped
    far = np.linspace(np.asarray(s.start), np.asarray(s.end), s.n_waypoints)
    far[3, 1] = 1e12
    with pytest.raises(api.InputError, match=r"paths: coordinate \(3, 1\) is [0-9.]+: NaN, "
                                             r"infinite and beyond \+-1e\+09 coordinates are refused"):
        api.evaluate(far, s)
    with pytest.raises(api.InputError, match=r"paths: must be real numbers, got an array of complex128"):
        api.evaluate(far.astype(complex), s)
    assert np.isfinite(api.evaluate(np.linspace(np.asarray(s.start), np.asarray(s.end),
                                                s.n_waypoints), s).objectives).all()
    loop = np.stack([far, far])
    loop[1, 3, 1] = 1.0
    loop[1, -1] = loop[1, 0]  # f1 of a closed path came out 0, the best value
    with pytest.raises(api.InputError, match=r"paths: path \(1,\) ends where it starts: f1"):
        api.evaluate(np.where(np.abs(loop) > 1e9, 1.0, loop), s)
    with pytest.raises(api.InputError, match="scenario: must be a Scenario .* got NoneType"):
        api.evaluate(p, None)
    bad = s.replace(start=s.start.at[0].set(np.nan))
    with pytest.raises(ScenarioError, match="start: must be finite"):
        api.optimize(bad, runs=1, generations=1, pop_size=4)
    same = s.replace(end=s.start)
    with pytest.raises(ScenarioError, match="end: lies 0 from path.start"):
        api.optimize(same, runs=1, generations=1, pop_size=4)


def test_api_plans_under_the_safe_model_by_default():
    assert api.as_problem("scenario3").scenario.constraint_model == "safe"
    assert api.as_problem("scenario3", "paper").scenario.constraint_model == "paper"
    with pytest.raises(ValueError, match="constraint_model"):
        api.as_problem("scenario3", "strict")


def test_data_fingerprint_sees_data_and_switches_but_not_the_name():
    s = scenarios.get("scenario2", constraint_model="safe")
    fp = api.data_fingerprint(s)
    assert api.data_fingerprint(s.replace(name="other")) == fp
    assert api.data_fingerprint(s.replace(zones_r=s.zones_r.at[0].add(1.0))) != fp
    assert api.data_fingerprint(s.replace(constraint_model="paper")) != fp


def test_small_input_slips_get_a_clear_answer(tmp_path):
    """A UTF-8 byte-order mark (Windows editors) was "Invalid statement (line 1, column 1)";
    a blank name gave plots titled ": top view"; a file in the way of OUT.partial was called
    an interrupted run, and --resume then said there was none."""
    text = easy()
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + text.encode())
    (tmp_path / "plain.toml").write_text(text)
    assert scenarios.equal(scenarios.load(tmp_path / "bom.toml"), scenarios.load(tmp_path / "plain.toml"))
    blank = tmp_path / "blank.toml"
    blank.write_text('name = "  "\n' + "\n".join(ln for ln in text.splitlines() if not ln.startswith("name")))
    with pytest.raises(scenarios.ScenarioError, match=r"blank.toml: name: must not be blank"):
        scenarios.load(blank)
    (tmp_path / "q.partial").write_text("hi")
    rc, _, err = main(str(tmp_path / "plain.toml"), *TINY, "--out", tmp_path / "q")
    assert_one_line(rc, err, "q.partial' is in the way: it is not a folder")
    assert (tmp_path / "q.partial").read_text() == "hi"


def test_list_takes_nothing_else():
    rc, _, err = main("--list", "scenario3")
    assert_one_line(rc, err, "--list: takes nothing else, got scenario3")


def test_a_file_put_into_out_during_a_run_survives_it(tmp_path):
    """The check before a run cannot see a file added while it runs (or before --resume):
    finish() deleted it with the old folder. It now moves into the new one, unlisted, so the
    next run into the folder refuses."""
    from uavjax.run_folder import FolderError, RunFolder

    out = tmp_path / "run"
    record = _finished_run_folder(out)
    folder = RunFolder.for_new_run(str(out))
    folder.start(record)
    with open(os.path.join(folder.partial, "summary.json"), "w") as fh:  # the new run's results
        fh.write('{"new": 1}')
    (out / "notes.txt").write_text("mine")  # added while the run goes on
    folder.finish()
    assert (out / "notes.txt").read_text() == "mine" and json.loads((out / "summary.json").read_text()) == {"new": 1}
    assert "notes.txt" not in json.loads((out / "settings.json").read_text())["files"]
    with pytest.raises(FolderError, match="also holds files the run did not write"):
        RunFolder.for_new_run(str(out))
