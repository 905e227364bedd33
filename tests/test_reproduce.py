"""``scripts/reproduce.py --runs 2 --generations 40 --pop-size 40``: table rows, N/A, the paper's numbers,
the rank-sum columns, the figures and the report's provenance.

One subprocess runs a small reproduction (module fixture) of one configuration of each kind,
all on scenario 2: ANSGA-III-PPS under the intended reading (the base every row is tested
against), an ablation (ANSGA-III-PPS-DE), the literal reading of g3, and the safe constraint
model: three compiled programs (at this size the literal reading is data of the base's
program), fewer than the five of Table 5 alone. Population 40 for 40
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
import shutil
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
SUBSET = ["--only", "table5,table7,safe,printed,table7-readings", "--readings", "intended,literal-g3", "--keys", ",".join(KEYS)]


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
    # Table 5, Table 7, the as-printed table ("ours") and the ablation readings (base row)
    # share the base configuration under both readings; the ablation stands in Table 7 and
    # among the ablation readings; the safe row in the safe table
    assert len(rows) == len(expected) == 11
    assert {r["table"] for r in rows} == {"table5", "table7", "safe", "printed", "table7-readings"}
    # the full reproduction per reading: 5 x 3 (Tables 4-6) + 6 (Table 7) + 3 x 4 x 4 (the
    # family as printed) + 2 x 13 (ablation readings); 15 safe rows: 205 rows from 165
    # distinct configurations
    assert sum(len(spec["rows"]) * len(spec["readings"]) for spec in rep.tables_spec().values()) == 205
    assert len(rep.configurations(None, list(rep.READINGS))) == 165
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
    assert others == 2  # the ablation's rows (Table 7 and the ablation readings)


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
    assert n == len(rows) == 11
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
    with open(os.path.join(out[0], "provenance.json")) as fh:
        prov = json.load(fh)
    assert prov["runs"] == RUNS and prov["generations"] == GENS and prov["pop_size"] == POP
    assert "jax" in prov["versions"] and "scipy" in prov["versions"]
    # the provenance block says what provenance.json says, field by field
    block = text.split("## Provenance\n\n```\n", 1)[1].split("```", 1)[0]
    fields = {line[:20].strip(): line[21:] for line in block.splitlines()}
    assert fields["command"] == prov["command"]
    assert f"scripts/reproduce.py --runs {RUNS} --generations {GENS} --pop-size {POP}" in prov["command"]
    for k in ("seed", "runs", "generations", "pop_size", "jobs", "git_commit", "wall_time_s"):
        assert fields[k] == str(prov[k]), k
    assert json.loads(fields["versions"]) == prov["versions"]
    assert json.loads(fields["machine"]) == prov["machine"]
    assert fields["load_average_start"] == str(prov["load_average_start"])
    sections = [line[3:] for line in text.splitlines() if line.startswith("## ")]
    for want in ("Ranking of the algorithms", "Feasibility pattern", "HV levels",
                 "What the paper's sampling lets through (certification)", "Figure 9",
                 "The configuration as printed, beside ours", "Readings of the ablations",
                 "Is 0.70-0.73 reachable only without enforced clearance?",
                 "Disagreements with the paper"):
        assert any(s.startswith(want) for s in sections), want
    assert "**Not the paper's budget** (2 runs x 40 generations" in text


def test_report_numbers_match_the_runs(out, rows):
    with open(os.path.join(out[0], "REPORT.md")) as fh:
        text = fh.read()
    # the feasibility table: every (scenario, algorithm) of Tables 4-7 that ran, its counts
    # under both readings, and whether it agrees with the paper's N/A pattern
    sec = text.split("## Feasibility pattern", 1)[1].split("\n## ", 1)[0]
    table = [[c.strip() for c in line.strip("|").split("|")] for line in sec.splitlines()
             if line.startswith("| ") and not line.startswith("| scenario |")
             and not line.startswith("|---")]
    main = {(r["reading"], r["scenario"], r["algorithm"]): r for r in rows
            if r["table"] in ("table5", "table7")}
    want = {(sc, a) for _, sc, a in main}
    got = {}
    for sc, name, pub, fi, fl, agree, cert in table:
        (a,) = [k for k, v in rep.NAMES.items() if v == name]
        got[(sc, a)] = (pub, fi, fl, agree, cert)
    assert set(got) == want
    for (sc, a), (pub, fi, fl, agree, cert) in got.items():
        ri, rl = main.get(("intended", sc, a)), main.get(("literal-g3", sc, a))
        assert fi == (ri["feasible_runs"] if ri else "") and fl == (rl["feasible_runs"] if rl else "")
        na = pub == "0 (N/A)"
        assert na == (a == "nsga2-pm" or a == "ms-pm") == (ri["paper_na"] == "True")
        assert agree == ("yes" if (int(ri["feasible_runs"]) == 0) == na else "**no**")
        assert cert == ri["knees_certified"]
    # Figure 9: the switch generation the report states is the median run's in the JSON
    base = _summary(out[0], {"reading": "intended", "scenario": "scenario2",
                             "algorithm": "ansga3-pps", "constraint_model": "paper"})
    run, sw = base["median_run"], base["switch_generation"][base["median_run"]]
    tc = math.ceil(0.6 * GENS)
    sw = tc if sw < 0 else max(sw, 1)
    assert (f"Median-HV run {run} of ANSGA-III-PPS on scenario 2, re-run by the runner with the "
            f"sweep's keys and stopped early: the push stage ended after generation {sw}, "
            f"T_c = {tc}. The re-runs' per-generation HV equals the sweep's exactly") in text


def test_resume_skips_finished_configurations(out):
    d = out[0]
    cmd = [sys.executable, SCRIPT, "--runs", str(RUNS), "--generations", str(GENS), "--pop-size",
           str(POP), "--out", d, "--quiet", "--resume", "--no-figures"]
    p = subprocess.run(cmd + SUBSET, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "4 of 4 configurations already done, 0 to run" in p.stdout


# --------------------------------------------------------------------------- ablation readings

@pytest.fixture(scope="module")
def de_case():
    """A small population on scenario 3, its evaluated parents and the random numbers that
    ``_de_variation`` draws (mating, crossover, donors), recomputed with the same keys."""
    import jax

    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.engine import operators
    from uavjax.engine.core import VariationContext

    problem = UAVProblem(scenarios.get("scenario3"))
    n, nw = 12, problem.scenario.n_waypoints
    # one program, not one per operation
    pop = jax.jit(lambda k, d: problem.evaluate(problem.sample(k, n), d))(jax.random.PRNGKey(3),
                                                                         problem.data)
    key = jax.random.PRNGKey(11)
    k1, k2, k3, k4, k5 = jax.random.split(key, 5)

    @jax.jit
    def draws(pop):
        ia, ib = operators.tournament(k1, n, pop.cv), operators.tournament(k2, n, pop.cv)
        child = operators.single_point_crossover(k3, pop.x[ia].reshape(n, nw - 2, 3),
                                                 pop.x[ib].reshape(n, nw - 2, 3)).reshape(n, -1)
        return child, operators.random_indices(k4, n, n, 3)

    child, r = (np.asarray(a) for a in draws(pop))
    ctx = VariationContext(t=0, push=False, data=problem.data)
    return {"problem": problem, "pop": pop, "key": key, "k5": k5, "child": child,
            "r": r, "ctx": ctx, "x": np.asarray(pop.x, np.float64)}


def _formula16_z(xy, scenario, margin):
    """map(x, y) + h_min + margin by the independent Python terrain model, clipped."""
    from reference_model import peaks, terrain_height

    pk = peaks(scenario.terrain)
    lo, hi = float(scenario.lower[2]), float(scenario.upper[2])
    return np.array([min(max(terrain_height(float(a), float(b), pk) + float(scenario.h_min)
                             + margin, lo), hi) for a, b in xy])


def test_de_pm_reading_moves_only_drawn_waypoints(de_case):
    import jax

    from uavjax.algorithms import uav

    c, problem = de_case, de_case["problem"]
    F, rate, margin = 0.5, 0.5, 1e-3
    var = jax.jit(uav._de_variation(problem, F, rate, False, "pm", margin))
    out = np.asarray(var(c["key"], c["pop"], c["ctx"]), np.float64)
    n, nf = c["child"].shape[0], c["child"].shape[1] // 3
    # the preference-point mutation's count: round(N_w P_l) = 10 draws of a free waypoint
    j = np.asarray(jax.random.randint(c["k5"], (n, 10), 0, nf))
    lo, hi = np.asarray(problem.lower, np.float64), np.asarray(problem.upper, np.float64)
    x, r = c["x"], c["r"]
    v = np.clip(x[r[:, 0]] + F * (x[r[:, 1]] - x[r[:, 2]]), lo, hi).reshape(n, nf, 3)
    child, got = c["child"].reshape(n, nf, 3), out.reshape(n, nf, 3)
    moved_any = 0
    for i in range(n):
        drawn = set(j[i].tolist())
        assert 1 <= len(drawn) <= 10
        for w in range(nf):
            if w in drawn:
                moved_any += 1
                np.testing.assert_allclose(got[i, w, :2], v[i, w, :2], atol=1e-4)
                z = _formula16_z(got[i, w:w + 1, :2], problem.scenario, margin)[0]
                assert abs(got[i, w, 2] - z) < 1e-4, (i, w, got[i, w, 2], z)
            else:
                np.testing.assert_array_equal(got[i, w], child[i, w])
    assert moved_any >= n * 5  # about 8 distinct of 18 per child: the check had cases


def test_de_vector_reading_sets_formula16_altitude_where_de_moved(de_case):
    import jax

    from uavjax.algorithms import uav
    from uavjax.engine import operators

    c, problem = de_case, de_case["problem"]
    var = jax.jit(uav._de_variation(problem, 0.5, 0.5, False, "vector", 1e-3))
    out = np.asarray(var(c["key"], c["pop"], c["ctx"]), np.float64)
    x = c["pop"].x
    r = c["r"]
    de = jax.jit(operators.de_rand_1, static_argnames=("F", "CR"))  # one program, not per op
    u = np.asarray(de(c["k5"], c["child"], x[r[:, 0]], x[r[:, 1]], x[r[:, 2]],
                      problem.lower, problem.upper, F=0.5, CR=0.5), np.float64)
    n, nf = u.shape[0], u.shape[1] // 3
    u, child, got = u.reshape(n, nf, 3), c["child"].reshape(n, nf, 3), out.reshape(n, nf, 3)
    moved = np.any(u != child, axis=-1)
    assert 0 < moved.mean() < 1  # CR 0.5: some waypoints moved, some kept
    np.testing.assert_array_equal(got[..., :2], u[..., :2])  # (x, y) are DE's
    np.testing.assert_array_equal(got[~moved], child[~moved])
    z = _formula16_z(got[moved][:, :2], problem.scenario, 1e-3)
    np.testing.assert_allclose(got[moved][:, 2], z, atol=1e-4)
    # and the first reading is DE/rand/1 with binomial crossover, nothing after it
    first = jax.jit(uav._de_variation(problem, 0.5, 0.5, False))
    np.testing.assert_array_equal(np.asarray(first(c["key"], c["pop"], c["ctx"])),
                                  u.reshape(n, -1).astype(np.float32))


def test_variant_configurations_and_names():
    from uavjax.algorithms.uav import ABLATION_READINGS
    from uavjax.engine.registry import ALGORITHMS

    assert rep.ABLATION_READINGS == ABLATION_READINGS
    assert set(ABLATION_READINGS) <= set(ALGORITHMS)
    assert rep.split_algorithm("nsga2-pm+printed") == ("nsga2-pm", {"altitude": "point",
                                                                    "local_rate": 0.5})
    assert rep.split_algorithm("ms-pm") == ("ms-pm", {})
    assert rep.paper_row("ansga3-pps-knee-vec+rate1") == "ansga3-pps-knee"
    assert rep.NAMES["nsga2-pm+printed"] == "NSGA-II-PM [as printed]"
    algs = {c["algorithm"] for c in rep.configurations(None, list(rep.READINGS))}
    for a in algs:  # every configuration names a registered algorithm and known options
        base, opts = rep.split_algorithm(a)
        assert base in ALGORITHMS and set(opts) <= {"altitude", "local_rate"}
    # the preference-point family as printed, each departure alone and ours, on every
    # scenario, under both readings; the certified model for all five of Tables 4-6
    spec = rep.tables_spec()
    assert len(spec["printed"]["rows"]) == 3 * 4 * 4 and spec["printed"]["readings"] == rep.READINGS
    assert {a for _, a, _ in spec["safe"]["rows"]} == set(rep.PAPER_ALGORITHMS)


def test_program_groups_cover_the_matrix_once_per_program():
    cfgs = rep.configurations(None, list(rep.READINGS))
    assert len(rep.program_groups(list(cfgs), True, readings_shared=False)) == 63
    groups = rep.program_groups(list(cfgs), want_fig9=True, readings_shared=True)
    flat = [c["key"] for g in groups for c in g]
    assert sorted(flat) == sorted(c["key"] for c in cfgs)  # each configuration exactly once
    programs = [{rep.program_of(c, True) for c in g} for g in groups]
    assert all(len(p) == 1 for p in programs)  # one compiled program per group
    assert len({p.pop() for p in programs}) == len(groups)  # and one group per program
    # the g3 reading and the scenario are data: a program serves both readings on all maps
    fam = {c["key"] for c in cfgs if c["algorithm"] == "nsga2-pm" and c["model"] == "paper"}
    assert any({c["key"] for c in g} == fam for g in groups) and len(fam) == 6
    assert groups[0][0]["key"] == rep.FIG9_KEY  # Figure 9's replay can start first
    costs = [sum(rep._cost(c) for c in g) for g in groups[1:]]
    assert costs == sorted(costs, reverse=True)  # then the longest first


def test_every_xla_flag_of_the_script_is_read():
    # XLA reads $XLA_FLAGS only up to the first word that is not a --flag; a bare word once
    # kept the fast-compile flags behind it from being read at all.
    words = " ".join([rep.XLA_FLAGS, *rep.FAST_COMPILE_FLAGS]).split()
    assert words and all(w.startswith("--xla_") and "=" in w for w in words), words
    assert rep.FAST_COMPILE_FLAG in rep.FAST_COMPILE_FLAGS
    # a smoke run compiles as the suite does, for the same reasons (tests/xla_flags.py)
    import xla_flags

    assert set(rep.FAST_COMPILE_FLAGS) == {f"--{k}={v}" for k, v in xla_flags.TEST_FLAGS.items()}


def test_figures_drawn_by_workers_equal_those_drawn_in_process(out, tmp_path):
    # The smoke run draws its convergence curves in worker processes (--jobs 2); drawing every
    # figure again here, in this process, from copies of its run files gives the same bytes.
    d = out[0]
    shutil.copytree(os.path.join(d, "runs"), tmp_path / "runs")
    summaries = {}
    for name in sorted(os.listdir(tmp_path / "runs")):
        if name.endswith(".json"):
            with open(tmp_path / "runs" / name) as fh:
                s = json.load(fh)
            summaries[rep.config_key(s["reading"], s["scenario"], s["algorithm"], s["model"])] = s
    files = rep.make_figures(summaries, str(tmp_path), ["intended", "literal-g3"], None, jobs=1)
    rels = {os.path.relpath(f, tmp_path) for f in files}
    assert sum(r.startswith("figures/convergence/") for r in rels) == len(KEYS)
    theirs = {os.path.relpath(os.path.join(r, f), d) for r, _, fs in os.walk(os.path.join(d, "figures"))
              for f in fs}
    assert rels == theirs - {"figures/fig9_stages_scenario2.png"}
    for rel in sorted(rels):
        with open(tmp_path / rel, "rb") as a, open(os.path.join(d, rel), "rb") as b:
            assert a.read() == b.read(), rel


@pytest.mark.parametrize("argv, needle", [
    (["--seed", "-1"], "--seed must lie in 0..4294967295"),
    (["--jobs", str(max(2, os.cpu_count() or 1) + 1)],
     f"--jobs must be at most {max(2, os.cpu_count() or 1)} (the CPU count, or 2)"),
    (["--only", ""], "--only: empty list"),  # an unset shell variable: the full reproduction
    (["--keys", ""], "--keys: empty list"),
    (["--scenarios", ""], "--scenarios: empty list"),
])
def test_bad_arguments_are_refused_before_any_work(argv, needle, capsys):
    with pytest.raises(SystemExit) as e:
        rep._parse(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and needle in err and err.count("\n") == 1  # one line, no usage


def test_a_bad_out_or_an_empty_selection_is_refused_and_leaves_the_disk_alone(tmp_path, capsys):
    # A file, a path below one, an empty path: tracebacks from os.makedirs before; a selection
    # matching nothing ran and rewrote OUT's tables with no rows.
    (tmp_path / "f").write_text("x")
    done = tmp_path / "done"
    done.mkdir()
    (done / "tables.csv").write_text("rows")
    base = ["--only", "table5", "--no-figures", "--quiet"]
    for argv, needle in ((["--out", str(tmp_path / "f")], "--out: '" + str(tmp_path / "f") + "' is a file"),
                         (["--out", str(tmp_path / "f" / "sub")], "is a file, so"),
                         (["--out", ""], "--out: empty path"),
                         (["--out", str(done), "--readings", "intended", "--scenarios", "scenario1"],
                          "--scenarios: 'scenario1' is not in the selected tables; valid: scenario2"),
                         (["--out", str(done), "--readings", "intended", "--algorithms", "nsga2-pm",
                           "--keys", "intended__scenario2__ansga3-pps__paper"],
                          "the selection (--only, --readings, --keys, --algorithms, --scenarios) "
                          "matches no configuration")):
        with pytest.raises(SystemExit) as e:
            rep._parse(base + argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and needle in err and err.count("\n") == 1, err
    assert sorted(os.listdir(tmp_path)) == ["done", "f"] and (tmp_path / "f").read_text() == "x"
    assert os.listdir(done) == ["tables.csv"] and (done / "tables.csv").read_text() == "rows"


def test_sizes_beyond_the_memory_are_one_line_before_anything_is_written(tmp_path, capsys,
                                                                         monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # main sets its own: undone after
    out = tmp_path / "huge"
    code = rep.main(["--out", str(out), "--only", "table5", "--keys",
                     "intended__scenario2__ansga3-pps__paper", "--runs", "100000000",
                     "--generations", "3", "--pop-size", "16", "--no-figures", "--quiet"])
    # (in this process jax is imported already, which main says first)
    err = capsys.readouterr().err.replace("warning: jax already imported; XLA flags not applied\n", "")
    assert code == 2 and err.startswith("error: --runs: the sweep needs about ") and err.count("\n") == 1
    assert not out.exists()


def test_input_error_crosses_a_process_pool_as_itself():
    import pickle

    from uavjax.api import InputError

    e = pickle.loads(pickle.dumps(InputError("seed", "must be >= 0")))
    assert isinstance(e, InputError) and (e.field, e.what, str(e)) == ("seed", "must be >= 0", "seed: must be >= 0")


def test_another_budget_or_a_foreign_folder_needs_force(out, tmp_path, capsys):
    # The default --out is the committed full run: a smoke command without --out replaced its
    # configurations and rewrote its tables. Another budget, or a folder that is not a
    # reproduction's, is now refused unless --force (parsed only: nothing runs).
    d = out[0]
    base = ["--out", d, "--generations", str(GENS), "--pop-size", str(POP), *SUBSET]
    rep._parse(["--runs", str(RUNS), *base])  # the same budget: a resume or a rerun
    for argv in (["--runs", str(RUNS + 1), *base], ["--runs", str(RUNS + 1), "--resume", *base]):
        with pytest.raises(SystemExit) as e:
            rep._parse(argv)
        err = capsys.readouterr().err
        assert e.value.code == 2 and err.count("\n") == 1
        assert (f"--out: {d!r} holds 4 configurations of another budget or seed (e.g. {RUNS} runs "
                f"x {GENS} generations, population {POP}, seed 0); give another --out, or --force") in err
    assert rep._parse(["--runs", str(RUNS + 1), "--force", *base]).force
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "REPORT.md").write_text("my notes")
    with pytest.raises(SystemExit):
        rep._parse(["--out", str(mine), "--only", "table5"])
    assert "holds other files and no reproduction" in capsys.readouterr().err
    assert (mine / "REPORT.md").read_text() == "my notes"


def test_resume_trusts_only_configurations_of_these_flags_with_a_readable_archive(out, tmp_path,
                                                                                   monkeypatch):
    d = out[0]
    cfg = next(c for c in rep.configurations(["table5"], list(rep.READINGS)) if c["key"] == KEYS[0])
    with open(os.path.join(d, "runs", KEYS[0] + ".json")) as fh:
        flags = json.load(fh)["xla_flags"]
    monkeypatch.setenv("XLA_FLAGS", flags)
    assert rep._load_done(cfg, d, RUNS, GENS, POP, 0) is not None
    # the smoke run compiled at level 0 (--fast-compile auto): not a default-level result
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
    assert rep._load_done(cfg, d, RUNS, GENS, POP, 0) is None
    monkeypatch.setenv("XLA_FLAGS", flags)
    cut = tmp_path / "cut"
    shutil.copytree(os.path.join(d, "runs"), cut / "runs")
    npz = cut / "runs" / (KEYS[0] + ".npz")
    npz.write_bytes(npz.read_bytes()[:2000])  # a copy cut short
    assert rep._load_done(cfg, str(cut), RUNS, GENS, POP, 0) is None


def test_a_reused_run_is_credited_only_to_an_invocation_of_its_budget(tmp_path):
    prov = {"runs": 2, "generations": 10, "pop_size": 16, "seed": 0, "command": "python x --runs 2",
            "sweep": None}
    (tmp_path / "provenance.json").write_text(json.dumps(prov))
    args = rep._parse(["--out", str(tmp_path), "--runs", "2", "--generations", "10",
                       "--pop-size", "16", "--only", "table5"])
    assert rep._earlier_sweep(args)["command"] == "python x --runs 2"
    args.runs = 3  # a killed --runs 3 run left the --runs 2 run's provenance
    assert rep._earlier_sweep(args) is None


def test_ctrl_c_is_one_line_and_a_resume_clears_a_killed_write(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XLA_FLAGS", os.environ.get("XLA_FLAGS", ""))  # main sets its own: undone after
    outdir = tmp_path / "o"
    (outdir / "runs").mkdir(parents=True)
    (outdir / "runs" / ".tmp-abc-x.npz").write_bytes(b"half")

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(rep, "run_all", interrupted)
    code = rep.main(["--out", str(outdir), "--only", "table5", "--keys", KEYS[0], "--runs", "2",
                     "--generations", "3", "--pop-size", "16", "--quiet", "--resume"])
    err = capsys.readouterr().err.replace("warning: jax already imported; XLA flags not applied\n", "")
    assert code == 130 and err == ("interrupted: 0 of 1 configurations done; the same command with "
                                   "--resume continues\n")
    assert os.listdir(outdir / "runs") == []


def test_report_claims_nothing_of_a_reading_that_did_not_run(monkeypatch):
    # "It fails under the literal g3 too" was written when the literal reading never ran.
    monkeypatch.setattr(rep, "_violations_text", lambda row, out: "")
    (sc, a) = next(k for k, v in rep.paper.HV.items() if v is not None)
    rows = {"intended": {(sc, a): {"feasible_runs": 0, "knees_certified": 0}}, "literal-g3": {}}
    said: list[str] = []
    rep._report_feasibility(lambda text: None, rows, {"runs": 2, "out": "x"}, said)
    assert len(said) == 1 and "The literal g3 reading was not run" in said[0]
    assert "too" not in said[0]
    rows["literal-g3"] = {(sc, a): {"feasible_runs": 0, "knees_certified": 0}}
    said.clear()
    rep._report_feasibility(lambda text: None, rows, {"runs": 2, "out": "x"}, said)
    assert "It fails under the literal g3 too" in said[0]
