"""``scripts/reproduce.py --runs 2 --generations 40 --pop-size 40``: table rows, N/A, the paper's numbers,
the rank-sum columns, the figures and the report's provenance.

One subprocess runs a small reproduction (module fixture) of one configuration of each kind,
all on scenario 2: ANSGA-III-PPS under the intended reading (the base every row is tested
against), an ablation (ANSGA-III-PPS-DE), the literal reading of g3, and the safe constraint
model: four compiled programs, fewer than the five of Table 5 alone. Population 40 for 40
generations (not 100 for 20) lets the base configuration end feasible, so that the tables
hold numbers to check, not only N/A. The whole
44-configuration small run takes minutes, which the suite cannot hold. The checks read its
files and recompute what can be recomputed from the per-configuration JSON (statistics,
rank-sum p-values) independently of the script's own table code, and parse the Markdown
table back into numbers.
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
RUNS, GENS, POP = 2, 40, 40
KEYS = ["intended__scenario2__ansga3-pps__paper", "intended__scenario2__ansga3-pps-de__paper",
        "literal-g3__scenario2__ansga3-pps__paper", "intended__scenario2__ansga3-pps__safe"]
SUBSET = ["--only", "table5,table7,safe", "--readings", "intended,literal-g3", "--keys", ",".join(KEYS)]


def _load_script():
    spec = importlib.util.spec_from_file_location("reproduce_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


rep = _load_script()


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("reproduction"))
    cmd = [sys.executable, SCRIPT, "--runs", str(RUNS), "--generations", str(GENS), "--pop-size",
           str(POP), "--out", d, "--quiet", "--jobs", "2", *SUBSET]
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
    expected = {(rd, t, sc, a, m) for t, rd, sc, a, m in rep.selected_rows(None, list(rep.READINGS))
                if rep.config_key(rd, sc, a, m) in KEYS}
    got = {(r["reading"], r["table"], r["scenario"], r["algorithm"], r["constraint_model"])
           for r in rows}
    assert got == expected
    # Table 5 and Table 7 under both readings share the base configuration; the ablation's
    # row is Table 7's, the safe row the safe table's
    assert len(rows) == len(expected) == 6
    assert {r["table"] for r in rows} == {"table5", "table7", "safe"}
    # the full reproduction: 5 x 3 + 6 (Table 7) per reading, 6 safe rows = 48 rows from 44
    # distinct configurations
    assert sum(len(spec["rows"]) * len(spec["readings"]) for spec in rep.tables_spec().values()) == 48
    assert len(rep.configurations(None, list(rep.READINGS))) == 44
    assert out[1].count(" feasible ") == len(KEYS)  # one progress line per configuration
    for k in KEYS:  # each configuration ran under its own model and reading
        s = _summary(out[0], dict(zip(("reading", "scenario", "algorithm", "constraint_model"),
                                      k.split("__"), strict=True)))
        assert s["literal_g3"] == (s["reading"] == "literal-g3")
        assert s["constraint_model"] == k.split("__")[3]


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
    by = {(r["reading"], r["table"], r["algorithm"], r["constraint_model"]): r for r in rows}
    for rd in rep.READINGS:  # the paper's numbers do not depend on our reading of g3
        r = by[(rd, "table5", "ansga3-pps", "paper")]
        assert (r["paper_best"], r["paper_mean"], r["paper_worst"], r["paper_std"]) == (
            "0.723", "0.7144", "0.6518", "0.0214")  # as the CSV writes floats
    r = by[("intended", "table7", "ansga3-pps-de", "paper")]
    assert (r["paper_mean"], r["paper_na"], r["paper_feasible"]) == ("0.6555", "False", ">=1")
    # the paper has no safe model: nothing to put beside it
    r = by[("intended", "safe", "ansga3-pps", "safe")]
    assert r["paper_mean"] == "" and r["paper_feasible"] == "" and r["paper_na"] == "False"


def test_ranksum_columns_recomputed(out, rows):
    others = 0
    for r in rows:
        p, mark = r["ranksum_p_vs_ansga3_pps"], r["ranksum_marker"]
        if r["algorithm"] == "ansga3-pps":
            assert p == "" and mark == ""
            continue
        others += 1
        base = _summary(out[0], {**r, "algorithm": "ansga3-pps"})["hv"]
        other = _summary(out[0], r)["hv"]
        tied = np.all(np.asarray(base + other) == base[0])
        ref = 1.0 if tied else ranksums(other, base).pvalue
        assert math.isclose(float(p), ref, rel_tol=1e-9)
        # With 2 runs against 2 the two-sided p is never below 0.121 (the most separated
        # ranks give |z| = 2 / sqrt(5/3)): no row can be significant, whatever the HVs.
        # (The + and - markers are tested on constructed samples below.)
        assert float(p) > 0.12 and mark == "="
    assert others == 1  # the ablation's row


def test_ranksum_marker_direction():
    lo, hi = [0.1, 0.2, 0.15, 0.12, 0.18, 0.11], [0.6, 0.7, 0.65, 0.62, 0.68, 0.61]
    assert rep.ranksum(lo, hi)[1] == "+"
    assert rep.ranksum(hi, lo)[1] == "-"
    assert rep.ranksum(lo, lo)[1] == "="
    assert rep.ranksum([0.0] * 4, [0.0] * 4) == (1.0, "=")


def _markdown_rows(md):
    """(reading, table title) -> list of the table's body rows, each a list of cells."""
    out, reading, title = {}, None, None
    for line in md.splitlines():
        if line.startswith("## Reading of g3 (Formula 9): "):
            reading = line.split(": ", 1)[1]
        elif line.startswith("### "):
            title = line[4:]
        elif line.startswith("| ") and not line.startswith(("| scenario |", "|---")):
            out.setdefault((reading, title), []).append([c.strip() for c in line.strip("|").split("|")])
    return out


def _cell(text):
    """'0.6181 (0.7144)' -> (0.6181, '0.7144'); 'N/A (N/A)' -> (None, 'N/A')."""
    ours, paper = text.split(" (", 1)
    return (None if ours == "N/A" else float(ours)), paper.rstrip(")")


def test_tables_markdown_agrees_with_the_csv(out, rows):
    with open(os.path.join(out[0], "tables.md")) as fh:
        tables = _markdown_rows(fh.read())
    spec = rep.tables_spec()
    assert set(tables) == {(r["reading"], spec[r["table"]]["title"]) for r in rows}
    n = numeric = 0
    for r in rows:
        body = tables[(r["reading"], spec[r["table"]]["title"])]
        (cells,) = [c for c in body if c[1] == rep.NAMES[r["algorithm"]]]
        assert cells[0] == r["scenario"]
        assert cells[2].split(" ")[0] == f"{r['feasible_runs']}/{r['runs']}"
        for i, k in enumerate(("best", "mean", "worst", "std")):
            ours, paper = _cell(cells[3 + i])
            want = None if r["hv_" + k] == "N/A" else float(r["hv_" + k])
            assert (ours is None) == (want is None), (r["algorithm"], k)
            if want is not None:
                assert abs(ours - want) <= 5e-5  # printed to 4 decimals
                numeric += 1
            if r["paper_" + k] not in ("", "N/A"):
                assert math.isclose(float(paper), float(r["paper_" + k]), abs_tol=5e-5)
            else:
                assert paper == ("N/A" if r["paper_na"] == "True" else "-")
        assert cells[7] == f"{r['knees_certified']}/{r['runs']}"
        p = r["ranksum_p_vs_ansga3_pps"]
        assert (cells[9] == "") == (p == "")
        if p:
            assert math.isclose(float(cells[9]), float(p), rel_tol=5e-3)
        n += 1
    assert n == len(rows) == 6
    assert numeric >= 8  # the base configuration's rows in Tables 5 and 7 carry numbers


def test_figures_decode_to_drawn_images(out):
    from matplotlib.image import imread

    fdir = os.path.join(out[0], "figures")
    expected = ["fig7_scenario2_top.png", "fig7_scenario2_top-literal-g3.png",
                "convergence_scenario2.png", "convergence_scenario2-literal-g3.png",
                "fig10_ablation_fronts.png", "fig10_ablation_fronts-literal-g3.png",
                "fig9_stages_scenario2.png", "fig11_successful_runs.png"]
    conv = sorted(os.listdir(os.path.join(fdir, "convergence")))
    assert conv == sorted(["scenario2-ansga3-pps-paper.png", "scenario2-ansga3-pps-de-paper.png",
                           "scenario2-ansga3-pps-paper-literal-g3.png", "scenario2-ansga3-pps-safe.png"])
    for name in expected + [os.path.join("convergence", c) for c in conv]:
        img = imread(os.path.join(fdir, name))  # raises unless a decodable PNG
        assert img.ndim == 3 and min(img.shape[:2]) >= 200, (name, img.shape)
        # drawn on: a fair share of the pixels differ from the background, in several colours
        rgb = img[..., :3].reshape(-1, 3)
        background = np.median(rgb, axis=0)
        drawn = np.abs(rgb - background).max(axis=1) > 0.1
        assert drawn.mean() > 0.01, (name, drawn.mean())
        q = np.round(rgb[drawn] * 7).astype(int) @ np.array([64, 8, 1])  # 8 levels a channel
        assert np.count_nonzero(np.bincount(q, minlength=512)) >= 3, name


def test_report_provenance_and_content(out):
    with open(os.path.join(out[0], "REPORT.md")) as fh:
        text = fh.read()
    for k in ("command", "seed", "git_commit", "versions", "machine", "wall_time_s",
              "load_average_start", f"scripts/reproduce.py --runs {RUNS} --generations {GENS} --pop-size {POP}"):
        assert k in text, k
    for section in ("Ranking of the algorithms", "Feasibility pattern", "HV levels",
                    "certification", "Disagreements", "Not the paper's budget", "Figure 9"):
        assert section in text, section
    # The Figure 9 re-runs are exact prefixes of the sweep.
    assert "equals the sweep's exactly" in text
    with open(os.path.join(out[0], "provenance.json")) as fh:
        prov = json.load(fh)
    assert prov["runs"] == RUNS and prov["generations"] == GENS and prov["pop_size"] == POP
    assert "jax" in prov["versions"] and "scipy" in prov["versions"]


def test_resume_skips_finished_configurations(out):
    d = out[0]
    cmd = [sys.executable, SCRIPT, "--runs", str(RUNS), "--generations", str(GENS), "--pop-size",
           str(POP), "--out", d, "--quiet", "--resume", "--no-figures"]
    p = subprocess.run(cmd + SUBSET, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "4 of 4 configurations already done, 0 to run" in p.stdout
