"""``scripts/reproduce.py --runs 2 --generations 20``: table rows, N/A, the paper's numbers,
the rank-sum columns, the figures and the report's provenance.

One subprocess runs a small reproduction of Table 5 (the five algorithms on scenario 2, the
intended reading; module fixture): the whole 44-configuration small run took 223-313 s in
three measurements on this 2-core machine, most of it compiling 16 programs, which the
suite's ten-minute budget cannot hold beside the rest. The
checks read its files and recompute what can be recomputed from the per-configuration JSON
(statistics, rank-sum p-values) independently of the script's own table code.
"""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.stats import ranksums

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(ROOT, "scripts", "reproduce.py")
RUNS, GENS = 2, 20
SUBSET = ["--only", "table5", "--readings", "intended"]


def _load_script():
    spec = importlib.util.spec_from_file_location("reproduce_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


rep = _load_script()


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("reproduction"))
    cmd = [sys.executable, SCRIPT, "--runs", str(RUNS), "--generations", str(GENS), "--out", d,
           "--quiet", "--jobs", "2", *SUBSET]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return d, p.stdout


@pytest.fixture(scope="module")
def rows(out):
    with open(os.path.join(out[0], "tables.csv")) as fh:
        return list(csv.DictReader(fh))


def _summary(d, r):
    key = rep.config_key(r["reading"], r["scenario"], r["algorithm"], r["constraint_model"])
    with open(os.path.join(d, "runs", key + ".json")) as fh:
        return json.load(fh)


def test_every_row_present(out, rows):
    expected = {(rd, t, s, a, m) for t, spec in rep.tables_spec().items() for rd in spec["readings"]
                for s, a, m in spec["rows"] if t == "table5" and rd == "intended"}
    got = {(r["reading"], r["table"], r["scenario"], r["algorithm"], r["constraint_model"])
           for r in rows}
    assert got == expected
    assert len(rows) == len(expected) == 5
    # the full reproduction: 5 x 3 + 6 (Table 7) per reading, 6 safe rows = 48 rows from 44
    # distinct configurations
    assert sum(len(spec["rows"]) * len(spec["readings"]) for spec in rep.tables_spec().values()) == 48
    assert len(rep.configurations(None, list(rep.READINGS))) == 44
    assert out[1].count(" feasible ") == 5  # one progress line per configuration


def test_statistics_and_na_match_per_run_hv(out, rows):
    for r in rows:
        s = _summary(out[0], r)
        hv, feas = np.asarray(s["hv"]), np.asarray(s["feasible"], bool)
        assert len(hv) == RUNS and int(r["runs"]) == RUNS
        assert int(r["feasible_runs"]) == feas.sum()
        assert np.all(hv[~feas] == 0.0)  # a failed run scores 0
        if feas.sum() == 0:
            for k in ("hv_best", "hv_mean", "hv_worst", "hv_std"):
                assert r[k] == "N/A"
        else:
            ok = hv[feas]
            assert math.isclose(float(r["hv_mean"]), ok.mean(), rel_tol=1e-9)
            assert math.isclose(float(r["hv_best"]), ok.max(), rel_tol=1e-9)
            assert math.isclose(float(r["hv_worst"]), ok.min(), rel_tol=1e-9)
        assert 0 <= int(r["knees_certified"]) <= int(r["feasible_runs"])
        assert 0 <= int(r["front_certified"]) <= int(r["front_members"])


def test_intended_reading_respects_the_hv_bound(rows):
    # f1 >= 1 and f2 >= h_min for every feasible path under the stated g3.
    bound = (1 - 1 / 3.85) * (1 - 0.5 / 3.85)
    for r in rows:
        if r["reading"] == "intended" and r["constraint_model"] == "paper":
            assert float(r["hv_max_any_run"]) <= bound + 1e-6


def test_paper_numbers_beside_ours(rows):
    by = {(r["reading"], r["table"], r["scenario"], r["algorithm"]): r for r in rows}
    r = by[("intended", "table5", "scenario2", "ansga3-pps")]
    assert (r["paper_best"], r["paper_mean"], r["paper_worst"], r["paper_std"]) == (
        "0.723", "0.7144", "0.6518", "0.0214")  # as the CSV writes floats
    r = by[("intended", "table5", "scenario2", "nsga2-pm")]
    assert r["paper_mean"] == "N/A" and r["paper_na"] == "True" and r["paper_feasible"] == "0"
    r = by[("intended", "table5", "scenario2", "pps")]
    assert r["paper_mean"] == "0.6639" and r["paper_feasible"] == ">=1"


def test_ranksum_columns_recomputed(out, rows):
    for r in rows:
        p, mark = r["ranksum_p_vs_ansga3_pps"], r["ranksum_marker"]
        if r["algorithm"] == "ansga3-pps":
            assert p == "" and mark == ""
            continue
        base = _summary(out[0], {**r, "algorithm": "ansga3-pps"})["hv"]
        other = _summary(out[0], r)["hv"]
        assert mark in ("+", "-", "=")
        if np.all(np.asarray(base + other) == base[0]):
            assert float(p) == 1.0 and mark == "="
            continue
        ref = ranksums(other, base).pvalue
        assert math.isclose(float(p), ref, rel_tol=1e-9)
        if ref >= 0.05:
            assert mark == "="


def test_ranksum_marker_direction():
    lo, hi = [0.1, 0.2, 0.15, 0.12, 0.18, 0.11], [0.6, 0.7, 0.65, 0.62, 0.68, 0.61]
    assert rep.ranksum(lo, hi)[1] == "+"
    assert rep.ranksum(hi, lo)[1] == "-"
    assert rep.ranksum(lo, lo)[1] == "="
    assert rep.ranksum([0.0] * 4, [0.0] * 4) == (1.0, "=")


def test_tables_markdown(out):
    with open(os.path.join(out[0], "tables.md")) as fh:
        md = fh.read()
    assert "Reading of g3 (Formula 9): intended" in md
    assert rep.tables_spec()["table5"]["title"] in md
    assert "N/A (N/A)" in md or "(N/A)" in md  # a row the paper reports as N/A
    assert "(0.7144)" in md


def test_figures_are_pngs(out):
    fdir = os.path.join(out[0], "figures")
    expected = ["fig7_scenario2_top.png", "convergence_scenario2.png",
                "fig9_stages_scenario2.png", "fig11_successful_runs.png"]
    for name in expected:
        with open(os.path.join(fdir, name), "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n", name
    conv = os.listdir(os.path.join(fdir, "convergence"))
    assert len(conv) == 5


def test_report_provenance_and_content(out):
    with open(os.path.join(out[0], "REPORT.md")) as fh:
        text = fh.read()
    for k in ("command", "seed", "git_commit", "versions", "machine", "wall_time_s",
              "load_average_start", "scripts/reproduce.py --runs 2 --generations 20"):
        assert k in text, k
    for section in ("Ranking of the algorithms", "Feasibility pattern", "HV levels",
                    "certification", "Disagreements", "Not the paper's budget", "Figure 9"):
        assert section in text, section
    # The Figure 9 re-runs are exact prefixes of the sweep.
    assert "equals the sweep's exactly" in text
    with open(os.path.join(out[0], "provenance.json")) as fh:
        prov = json.load(fh)
    assert prov["runs"] == RUNS and prov["generations"] == GENS
    assert "jax" in prov["versions"] and "scipy" in prov["versions"]


def test_resume_skips_finished_configurations(out):
    d = out[0]
    cmd = [sys.executable, SCRIPT, "--runs", str(RUNS), "--generations", str(GENS), "--out", d,
           "--quiet", "--resume", "--no-figures"]
    p = subprocess.run(cmd + SUBSET, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "5 of 5 configurations already done, 0 to run" in p.stdout
