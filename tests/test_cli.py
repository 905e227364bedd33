"""The command line, as a user runs it: the files it writes, the path it hands out (re-checked
from the written files), export, --pick, --force, --html, the median-HV run, the NOT CERTIFIED
message, and interrupt and resume.

Sweeps are tiny (3 runs x 2 generations, population 8) and run in this process, so that one
compiled sweep serves every test; one test starts the real entry point, one kills it.
"""

import base64
import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from reliability_helpers import (
    assert_one_line,
    cli,
    knee_index,
    main,
    median_run,
    nondominated_feasible,
    ridge,
    tree_digest,
    wall,
    write_scenario,
)

from uavjax import problem as uav_problem
from uavjax import scenarios

TINY = ["--runs", "3", "--generations", "2", "--pop-size", "8", "--quiet"]
FORMATS = "geojson,plan,waypoints"


def test_list_through_the_real_entry_point():
    proc = cli("--list")
    assert proc.returncode == 0, proc.stderr
    for name in ("scenario1", "scenario2", "scenario3", "ansga3-pps", "pps", "ansga3-pm",
                 "nsga2-pm", "ms-pm", "ansga3-pps-de", "ansga3-pps-knee", "nsga3"):
        assert name in proc.stdout


@pytest.fixture(scope="module")
def easy_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("easy")
    scen = write_scenario(d)
    out = d / "run"
    rc, stdout, stderr = main(scen, *TINY, "--export", FORMATS, "--out", out)
    assert rc == 0, stderr
    return {"out": out, "stdout": stdout, "stderr": stderr, "scenario": scenarios.load(scen), "file": scen}


def test_export_without_an_origin_warns_on_the_terminal(tmp_path, capsys):
    """The files carry "do not fly" but the autopilots' planners show no such text."""
    import argparse
    import types

    from test_polish import kinked

    from uavjax import run as cli

    sc1 = scenarios.get("scenario1")
    assert sc1.origin is None
    folder = types.SimpleNamespace(partial=str(tmp_path), out=str(tmp_path))
    args = argparse.Namespace(force=False, algorithm="ansga3-pps")
    cli._export(args, sc1, folder, "scenario1", kinked(sc1), ["plan"], True)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].strip().startswith("WARNING: scenario 'scenario1' has no geographic origin")
    assert err[0].endswith("do not fly these files"), err


def _path_of(decision, scen):
    """Start, the free waypoints in order (x, y, z each), end: built here, not by the package."""
    free = np.asarray(decision, np.float64).reshape(-1, 3)
    return np.vstack([np.asarray(scen.start, np.float64), free, np.asarray(scen.end, np.float64)])


def _reference(out, scen):
    """From the written files alone: per run the feasible front, its knee, the certificates of
    every front member, the knee among the certified ones, and the median-HV run."""
    pops = np.load(out / "populations.npz")
    runs = pops["decisions"].shape[0]
    ref = {"hv": pops["hv"], "median": median_run(pops["hv"]), "runs": []}
    for r in range(runs):
        front = nondominated_feasible(pops["objectives"][r], pops["cv"][r])
        paths = np.stack([_path_of(x, scen) for x in pops["decisions"][r]])
        certified = np.asarray(uav_problem.certify(paths, scen).certified) & front
        k = knee_index(pops["objectives"][r], front) if front.any() else -1
        ck = knee_index(pops["objectives"][r], certified) if certified.any() else -1
        ref["runs"].append({"front": front, "certified": certified, "knee": k, "cknee": ck,
                            "paths": paths, "f": pops["objectives"][r]})
    return ref


def _printed(stdout, label):
    line = next(s for s in stdout.splitlines() if s.strip().startswith(label))
    return line.split(label, 1)[1].split()[0]


def test_run_writes_one_complete_folder(easy_run):
    out = easy_run["out"]
    names = set(os.listdir(out))
    stem = "easy-ansga3-pps"
    assert {"settings.json", "summary.json", "populations.npz", "fronts.png", "convergence.png",
            "knee_top.png", "knee_side.png", "knee_clearance.png", "knee_3d.png",
            f"{stem}.geojson", f"{stem}.plan", f"{stem}.waypoints"} <= names
    assert not [n for n in names if n.startswith(".tmp") or n.endswith(".tmp.npz")]
    assert "checkpoint.npz" not in names and not os.path.exists(f"{out}.partial")
    saved = json.loads((out / "settings.json").read_text())
    assert saved["out"] == str(out) and os.path.isabs(saved["scenario"])
    assert saved["files"] == sorted(names - {"settings.json"})  # what a later run may replace
    for png in ("fronts.png", "convergence.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_knees_recertified_from_the_written_files(easy_run):
    """The counts the CLI printed equal those re-derived from populations.npz with a NumPy
    front and knee and a fresh certify of paths built here."""
    out, scen, stdout = easy_run["out"], easy_run["scenario"], easy_run["stdout"]
    ref = _reference(out, scen)
    knees_ok = sum(bool(r["knee"] >= 0 and r["certified"][r["knee"]]) for r in ref["runs"])
    fronts_ok = sum(bool(r["certified"].any()) for r in ref["runs"])
    feasible = sum(bool(r["front"].any()) for r in ref["runs"])
    assert _printed(stdout, "knee paths certified") == f"{knees_ok}/3"
    assert _printed(stdout, "runs with certified path") == f"{fronts_ok}/3"
    assert _printed(stdout, "runs ended feasible") == f"{feasible}/3"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["certified_knees"] == knees_ok and summary["certified_runs"] == fronts_ok
    saved_ck = np.load(out / "populations.npz")["certified_knee_index"]
    assert saved_ck.tolist() == [r["cknee"] for r in ref["runs"]]
    assert fronts_ok == 3, "the easy map must certify every run, or this test checks nothing"


def test_the_median_hv_run_is_the_one_handed_out(easy_run):
    out, scen = easy_run["out"], easy_run["scenario"]
    ref = _reference(out, scen)
    assert len(set(np.round(ref["hv"], 9))) == 3, "equal HVs would not tell the median from another run"
    summary = json.loads((out / "summary.json").read_text())
    m = ref["median"]
    assert summary["median_run"] == m
    assert summary["chosen"]["run"] == m and summary["chosen"]["member"] == ref["runs"][m]["cknee"]
    expected = ref["runs"][m]["paths"][ref["runs"][m]["cknee"]]
    # The GeoJSON LineString's altitudes are z in metres above the origin's (0 here).
    doc = json.loads((out / "easy-ansga3-pps.geojson").read_text())
    line = next(f for f in doc["features"] if f["geometry"]["type"] == "LineString")
    alts = np.asarray([c[2] for c in line["geometry"]["coordinates"]])
    np.testing.assert_allclose(alts, expected[:, 2] * 1000.0, atol=1e-3)
    lon_lat = np.asarray([c[:2] for c in line["geometry"]["coordinates"]])
    # Another run's knee would differ (the check has teeth): in the plane, and on the map.
    others = [r["paths"][r["cknee"]] for i, r in enumerate(ref["runs"]) if i != m]
    assert all(not np.allclose(o, expected, atol=1e-3) for o in others)
    assert summary["exported"] and np.ptp(lon_lat[1:-1], axis=0).min() > 0


def test_each_export_format_holds_the_chosen_path(easy_run):
    out = easy_run["out"]
    summary = json.loads((out / "summary.json").read_text())
    ref = _reference(out, easy_run["scenario"])
    m = summary["median_run"]
    path = ref["runs"][m]["paths"][summary["chosen"]["member"]]
    # the record holds the path handed out (with --polish, no member of populations.npz)
    np.testing.assert_allclose(summary["chosen"]["path"], path, rtol=1e-6)
    assert summary["command"].startswith("python -m uavjax.run ") and "'" not in summary["command"][:24]
    assert sorted(os.path.basename(f) for f in summary["exported"]) == [
        "easy-ansga3-pps.geojson", "easy-ansga3-pps.plan", "easy-ansga3-pps.waypoints"]
    plan = json.loads((out / "easy-ansga3-pps.plan").read_text())
    assert plan["fileType"] == "Plan"
    plan_alts = [it["params"][6] for it in plan["mission"]["items"]]
    np.testing.assert_allclose(plan_alts, path[1:, 2] * 1000.0, atol=1e-3)
    lines = (out / "easy-ansga3-pps.waypoints").read_text().splitlines()
    assert lines[0] == "QGC WPL 110" and len(lines) == 1 + path.shape[0]
    wp_alts = [float(s.split("\t")[10]) for s in lines[1:]]
    np.testing.assert_allclose(wp_alts, path[:, 2] * 1000.0, atol=1e-3)
    # GeoJSON: the path's line, its altitudes, and its legs measured on the ellipsoid by
    # pyproj's geodesic: the plane's legs up to the projection's scale, below 1.2e-3 on a
    # 300 km map (another member's legs differ by far more).
    import pyproj

    doc = json.loads((out / "easy-ansga3-pps.geojson").read_text())
    line = next(f["geometry"]["coordinates"] for f in doc["features"] if f["geometry"]["type"] == "LineString")
    lon, lat, alt = np.asarray(line, float).T
    np.testing.assert_allclose(alt, path[:, 2] * 1000.0, atol=1e-3)
    _, _, legs = pyproj.Geod(ellps="WGS84").inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    plane = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1) * 1000.0
    np.testing.assert_allclose(legs, plane, rtol=1.2e-3, atol=0.05)
    others = [r["paths"][r["cknee"]] for i, r in enumerate(ref["runs"]) if i != m]
    for o in others:
        assert np.abs(np.linalg.norm(np.diff(o[:, :2], axis=0), axis=1) * 1000.0 - legs).max() > 100.0


def _plotly_traces(text):
    """The traces of the page's figure, decoded from its ``Plotly.newPlot`` call (plotly
    stores number arrays as base64 of their bytes with a dtype)."""
    call = re.search(r'Plotly\.newPlot\(\s*"uavjax-view",\s*', text)
    traces, _ = json.JSONDecoder().raw_decode(text, call.end())

    def values(v):
        if isinstance(v, dict):
            return np.frombuffer(base64.b64decode(v["bdata"]), dtype=np.dtype(v["dtype"]))
        return np.asarray(v, float)

    return {t.get("name"): {k: values(t[k]) for k in ("x", "y", "z") if k in t} for t in traces}


def test_html_view_holds_the_chosen_path_and_the_front(easy_run, tmp_path):
    out = tmp_path / "html"
    rc, stdout, err = main(easy_run["file"], *TINY, "--no-plot", "--html", "--out", out)
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    ref = _reference(easy_run["out"], easy_run["scenario"])  # same seed: the same sweep
    m, member = summary["median_run"], summary["chosen"]["member"]
    assert m == ref["median"] and member == ref["runs"][m]["cknee"]
    page = out / "easy-ansga3-pps.html"
    assert f"view: {page}" in stdout
    tr = _plotly_traces(page.read_text(encoding="utf-8"))
    # the 3-D line is the chosen path as rebuilt here from populations.npz
    path = ref["runs"][m]["paths"][member]
    got = np.stack([tr["chosen path"][k] for k in "xyz"], axis=1)
    np.testing.assert_allclose(got, path, rtol=1e-6, atol=1e-6)
    # the front panel holds the median run's feasible front, the chosen member marked
    r = ref["runs"][m]
    front = np.stack([tr["front"]["x"], tr["front"]["y"]], axis=1)
    np.testing.assert_allclose(np.sort(front, axis=0), np.sort(r["f"][r["front"]], axis=0), rtol=1e-6)
    np.testing.assert_allclose([tr["chosen"]["x"][0], tr["chosen"]["y"][0]], r["f"][member], rtol=1e-6)


@pytest.mark.parametrize("pick", [0, 1])
def test_pick_hands_out_the_kth_certified_member_by_f1(easy_run, tmp_path, pick):
    out = tmp_path / f"pick{pick}"
    rc, _, err = main(easy_run["file"], *TINY, "--no-plot", "--pick", pick, "--export", "geojson", "--out", out)
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    ref = _reference(easy_run["out"], easy_run["scenario"])  # same seed: the same sweep
    r = ref["runs"][ref["median"]]
    members = np.flatnonzero(r["certified"])
    members = members[np.argsort(r["f"][members, 0], kind="stable")]
    assert members.size > pick
    assert summary["chosen"]["member"] == int(members[pick])


def test_pick_past_the_front_fails_and_leaves_the_folder(easy_run, tmp_path):
    """--pick beyond the certified members: exit 2, one line, the old folder untouched."""
    ref = _reference(easy_run["out"], easy_run["scenario"])
    n = int(ref["runs"][ref["median"]]["certified"].sum())
    target = tmp_path / "target"
    rc, _, err = main(easy_run["file"], *TINY, "--no-plot", "--out", target)
    assert rc == 0, err
    before = tree_digest(target)
    rc, _, err = main(easy_run["file"], *TINY, "--no-plot", "--seed", "0", "--pick", min(n, 7), "--out", target)
    assert_one_line(rc, err, "--pick")
    assert tree_digest(target) == before and not os.path.exists(f"{target}.partial")


def test_not_certified_front_says_so_and_export_needs_force(tmp_path):
    """Paper model on a wall of ground between two terrain samples: a feasible front, no
    certified member. One NOT CERTIFIED line; --export exits 2 and writes nothing; with
    --force it exports the uncertified knee with a warning."""
    scen = write_scenario(tmp_path, ridge(), "ridge.toml")
    out = tmp_path / "ridge"
    rc, stdout, err = main(scen, *TINY, "--no-plot", "--model", "paper", "--export", "geojson", "--out", out)
    assert_one_line(rc, err, "--export", "no certified path")
    assert sum("NOT CERTIFIED" in s for s in stdout.splitlines()) == 1
    assert "runs with certified path  0/3" in stdout
    # the knees are feasible (the paper model says so) but none is certified
    assert _printed(stdout, "runs ended feasible") == "3/3"
    assert _printed(stdout, "knee paths certified") == "0/3"
    assert not os.path.exists(out) and not os.path.exists(f"{out}.partial")
    rc, stdout, err = main(scen, *TINY, "--no-plot", "--model", "paper", "--export", "geojson",
                           "--force", "--out", out)
    assert rc == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["chosen"]["certified"] is False and summary["certified_runs"] == 0
    assert summary["certified_knees"] == 0
    doc = json.loads((out / "ridge-ansga3-pps.geojson").read_text())
    assert "FORCED EXPORT" in json.dumps(doc)


def test_no_feasible_member_is_reported_and_nothing_is_shown(tmp_path):
    scen = write_scenario(tmp_path, wall(), "wall.toml")
    out = tmp_path / "wall"
    rc, stdout, err = main(scen, *TINY, "--out", out)
    assert rc == 0, err
    assert "NOT CERTIFIED: the median-HV run" in stdout and "no feasible member" in stdout
    assert "runs ended feasible       0/3" in stdout
    names = set(os.listdir(out))
    assert "fronts.png" in names and "knee_top.png" not in names
    summary = json.loads((out / "summary.json").read_text())
    assert summary["chosen"]["member"] is None
    assert summary["per_run"]["first_feasible_generation"] == [None, None, None]


def test_rerun_into_a_folder_leaves_no_file_of_the_earlier_run(easy_run, tmp_path):
    out = tmp_path / "again"
    # a format in any case, given twice, is one file, listed once (as the API reads it)
    assert main(easy_run["file"], *TINY, "--no-plot", "--export", "Plan,,plan", "--out", out)[0] == 0
    assert (out / "easy-ansga3-pps.plan").exists()
    assert json.loads((out / "summary.json").read_text())["exported"] == [str(out / "easy-ansga3-pps.plan")]
    rc, _, err = main(easy_run["file"], *TINY, "--no-plot", "--export", "geojson", "--seed", "4", "--out", out)
    assert rc == 0, err
    names = set(os.listdir(out))
    assert "easy-ansga3-pps.geojson" in names and "easy-ansga3-pps.plan" not in names
    assert json.loads((out / "summary.json").read_text())["settings"]["seed"] == 4


def test_the_default_folder_is_not_taken_from_another_map_of_the_same_name(easy_run, tmp_path,
                                                                           monkeypatch):
    # b/easy.toml replaced a/easy.toml's finished run in results/runs/easy-ansga3-pps-0.
    monkeypatch.chdir(tmp_path)
    other = tmp_path / "b"
    other.mkdir()
    (other / "easy.toml").write_text(easy_run["file"].read_text())
    assert main(easy_run["file"], *TINY, "--no-plot")[0] == 0
    default = tmp_path / "results" / "runs" / "easy-ansga3-pps-0"
    before = tree_digest(default)
    rc, _, err = main(other / "easy.toml", *TINY, "--no-plot")
    assert_one_line(rc, err, "holds the run of another scenario", "give --out")
    assert tree_digest(default) == before
    assert main(easy_run["file"], *TINY, "--no-plot")[0] == 0  # the same map replaces its run


def test_first_feasible_generation_is_recorded(easy_run):
    summary = json.loads((easy_run["out"] / "summary.json").read_text())
    pops = np.load(easy_run["out"] / "populations.npz")
    ratio = pops["history_feasible_ratio"]
    expected = [int(np.flatnonzero(r > 0)[0]) + 1 if (r > 0).any() else None for r in ratio]
    assert summary["per_run"]["first_feasible_generation"] == expected
    assert all(g == 1 for g in expected)  # the easy map is feasible from the first generation
    walls = summary["per_run"]["first_feasible_wall_s"]
    assert all(w is not None and w >= 0 for w in walls)
    assert "first feasible generation median 1 (range 1-1)" in easy_run["stdout"]


def test_killed_run_resumes_to_the_uninterrupted_result(tmp_path):
    """A sweep killed (SIGKILL) after its first checkpoint, resumed from another working
    folder (its --out was relative) with --export added, ends with exactly the populations of
    an uninterrupted sweep; nothing temporary is left and OUT.partial is gone. Both sweeps are
    split over two CPU devices (one run each), so the sharded checkpoint is what is resumed;
    a resume that asks for another device count is refused."""
    # 60 generations in chunks of 3: after the first checkpoint 19 chunks remain (a second or
    # more of work even on an idle machine), so the kill, polled every 10 ms, lands mid-sweep.
    gens = 60
    args = ["scenario1", "--runs", "2", "--generations", str(gens), "--pop-size", "16", "--quiet",
            "--no-plot", "--chunk", "3", "--seed", "3", "--cpu-devices", "2"]
    cpu = {"JAX_PLATFORMS": "cpu"}  # --cpu-devices splits the runs where JAX runs on the CPU
    full = tmp_path / "full"
    proc = cli(*args, "--out", full, env=cpu)
    assert proc.returncode == 0, proc.stderr

    env = dict(os.environ, PYTHONUNBUFFERED="1", **cpu)
    p = subprocess.Popen([sys.executable, "-m", "uavjax.run", *args, "--out", "rel/cut"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=tmp_path)
    cut = tmp_path / "rel" / "cut"
    ckpt = tmp_path / "rel" / "cut.partial" / "checkpoint.npz"
    t0 = time.time()
    while not ckpt.exists() and p.poll() is None and time.time() - t0 < 240:
        time.sleep(0.01)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert ckpt.exists()
    assert p.returncode == -signal.SIGKILL  # killed mid-sweep, not finished
    assert not cut.exists()  # nothing half-written in the output folder itself
    with np.load(ckpt) as data:
        t_saved = json.loads(bytes(data["meta"]).decode())["t"]
    assert 0 < t_saved < gens
    other = cli("--resume", cut, "--cpu-devices", "1", cwd=tmp_path)
    assert other.returncode == 2 and "--cpu-devices 1 differs" in other.stderr, other.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    resumed = cli("--resume", cut, "--quiet", "--export", "waypoints", "--force", cwd=elsewhere,
                  env=cpu)
    assert resumed.returncode == 0, resumed.stderr
    assert not os.listdir(elsewhere)  # no stray folder where the resume ran
    a = np.load(full / "populations.npz")
    b = np.load(cut / "populations.npz")
    np.testing.assert_array_equal(a["decisions"], b["decisions"])
    np.testing.assert_array_equal(a["history_feasible_ratio"], b["history_feasible_ratio"])
    for run in (full, cut):
        summary = json.loads((run / "summary.json").read_text())
        assert summary["machine"]["devices"] == ["cpu:0", "cpu:1"]
    # the sweep's command, and the resume's flags that made the outputs (the export here)
    assert "resumed_with" not in json.loads((full / "summary.json").read_text())
    assert summary["resumed_with"].startswith("python -m uavjax.run --resume ")
    assert summary["resumed_with"].endswith("--quiet --export waypoints --force")
    names = os.listdir(cut)
    assert "scenario1-ansga3-pps.waypoints" in names
    assert not [n for n in names if n.startswith(".tmp") or n.endswith(".tmp.npz") or n == "checkpoint.npz"]
    assert not (tmp_path / "rel" / "cut.partial").exists()


def test_convergence_plot_marks_the_first_feasible_generations():
    from uavjax import plot

    g = np.arange(1, 41, dtype=float)
    hist = {"hv": np.stack([g / 40, g / 50, g / 60]), "feasible_ratio": np.stack([g > 5, g > 9, g > 30]) * 1.0}
    fig = plot.plot_convergence(hist, first_feasible=[6, 10, None])
    for ax in fig.axes:
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        median = [ln for lab, ln in lines.items() if lab.startswith("first feasible, median")]
        ticks = [ln for ln in ax.get_lines() if ln.get_marker() == "v"]
        if ax is fig.axes[0]:
            assert median and median[0].get_label() == "first feasible, median (gen 8)"
        vlines = [ln for ln in ax.get_lines() if list(ln.get_xdata()) == [8.0, 8.0]]
        assert vlines, "median line missing on a panel"
        assert ticks and list(ticks[0].get_xdata()) == [6.0, 10.0]
    fig2 = plot.plot_convergence(hist, first_feasible=[None, None, None])
    assert "no run held a feasible member" in [t.get_text() for t in fig2.axes[0].texts]


def test_not_certified_median_run_names_the_runs_that_are(monkeypatch, capsys):
    """With 2 runs, the lower median is the worse run; when it has no certified path but the
    other has, the line says so (a tester read "no certified path" as "the map is unsolvable")."""
    import argparse

    import uavjax.analysis
    from uavjax import run as cli

    monkeypatch.setattr(uavjax.analysis, "choose_path", lambda *a: (None, {"member": None}))
    args = argparse.Namespace(pick="knee", force=False)
    info = {"median_run": 0, "front_certified": np.array([False, True]),
            "feasible": np.array([False, True])}
    assert cli._choose(args, None, info, None)[0] is None
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("  NOT CERTIFIED: the median-HV run (run 0) ended with no feasible")
    assert out[1].startswith("  (runs 1 of 2 hold a certified path; the median-HV run is the one "
                             "handed out, the lower of the middle two"), out
    info = {**info, "front_certified": np.array([False, False, False]),
            "feasible": np.array([False, False, False])}
    cli._choose(args, None, info, None)
    assert len(capsys.readouterr().out.splitlines()) == 1  # none certified: no second line


def test_fronts_mark_no_knee_for_a_run_with_no_feasible_member(tmp_path, monkeypatch):
    """fronts.png drew a knee star on runs that never became feasible."""
    import types

    from uavjax import plot
    from uavjax import run as cli

    seen = {}
    monkeypatch.setattr(plot, "plot_front", lambda *a, **k: seen.update(k) or plot.plt.figure())
    monkeypatch.setattr(plot, "save", lambda fig, path: plot.plt.close(fig))
    result = types.SimpleNamespace(objectives=np.ones((2, 4, 2)), cv=np.array([[0.0] * 4, [1.0] * 4]),
                                   history={})
    info = {"median_run": 0, "certified_knee_index": np.array([-1, -1]), "knee_index": np.array([2, 3]),
            "feasible": np.array([True, False]), "front_mask": np.ones((2, 4), bool)}
    cli._plots(str(tmp_path), scenarios.get("scenario1"), result, info, None)
    np.testing.assert_array_equal(seen["knee_index"], [2, -1])


def test_machine_record_names_the_cpu_and_memory():
    # Timings are committed beside the machine that made them: "x86_64" alone did not say it.
    from uavjax.provenance import machine

    m = machine()
    with open("/proc/meminfo") as fh:
        total_kib = next(int(line.split()[1]) for line in fh if line.startswith("MemTotal:"))
    assert abs(m["memory_gib"] - total_kib / 2**20) < 0.2
    with open("/proc/cpuinfo") as fh:
        models = {line.split(":", 1)[1].strip() for line in fh if line.startswith("model name")}
    import platform

    # (an ARM kernel gives no "model name": the platform's word stands in)
    assert m["processor"] in (models or {platform.processor() or platform.machine()})
    assert m["cpu_count"] >= 1
