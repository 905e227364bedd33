"""Measure where the test suite's convergence limits come from, and that they have teeth.

Every convergence test compares one statistic of a few runs (the median or the mean of
their IGD against the analytic front) with a limit. The limit is not read off our own
output: it is twice the median IGD of the nearest pymoo 0.6 algorithm on the same budget
(population 40, 100 generations, 10 seeds), an implementation we did not write. This script
measures, for every such test:

* the pymoo reference (median and worst over 10 seeds) and the limit it sets;
* the test's own statistic, computed exactly as the test computes it (same keys, same
  runner, the suite's XLA flags), and our spread over 10 runs;
* what a regression scores: the initial population (40 uniform samples, the feasible
  non-dominated ones kept; median over 10 seeds), i.e. an optimiser that makes no progress.
  A limit between the test's statistic and this catches a regression.
* for information, random search on the whole evaluation budget (40 x 101 uniform samples,
  the feasible non-dominated ones). On the two-variable CONSTR it scores about as well as the
  optimisers (its non-dominated set has more than 40 members): IGD on CONSTR cannot tell
  a weak optimiser from dense sampling, only from no progress at all.

Writes ``results/thresholds/thresholds.json`` (read by the tests) and ``thresholds.md``,
with the command, seed, versions and machine.

    python scripts/thresholds.py    # 14 minutes on the 2 loaded cores of 2026-12-15
"""

from __future__ import annotations

import json
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "tests"))

# The suite's compile flags: the statistics below are then the tests' own numbers.
import xla_flags  # noqa: E402

xla_flags.apply()

import jax  # noqa: E402
import numpy as np  # noqa: E402
from helpers import ctp1, igd, scan_runner  # noqa: E402

from uavjax.engine import benchmarks, registry  # noqa: E402
from uavjax.engine.cmoea_ms import make_cmoea_ms  # noqa: E402
from uavjax.engine.moead import make_pps  # noqa: E402
from uavjax.engine.runner import run_algorithm  # noqa: E402

POP, GENS, SEEDS = 40, 100, 10
FACTOR = 2.0  # limit = FACTOR x the pymoo reference median
OUT = os.path.join(ROOT, "results", "thresholds")


# --------------------------------------------------------------------------- problems

def _constr_np(x):
    f = np.stack([x[:, 0], (1 + x[:, 1]) / x[:, 0]], 1)
    g = np.stack([6 - (x[:, 1] + 9 * x[:, 0]), 1 + x[:, 1] - 9 * x[:, 0]], 1)
    return f, g


def _problems():
    """name -> (engine Problem, analytic front, pymoo problem)."""
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.problems import get_problem

    class Constr(PymooProblem):  # Deb's CONSTR, written from its definition
        def __init__(self):
            super().__init__(n_var=2, n_obj=2, n_ieq_constr=2, xl=[0.1, 0.0], xu=[1.0, 5.0])

        def _evaluate(self, x, out, *args, **kwargs):
            out["F"], out["G"] = _constr_np(x)

    ctp, ctp_front = ctp1()
    return {
        "zdt1": (benchmarks.zdt1(10), benchmarks.zdt1_front(), get_problem("zdt1", n_var=10)),
        "constr": (benchmarks.constr(), benchmarks.constr_front(), Constr()),
        "ctp1": (ctp, ctp_front, get_problem("ctp1", n_var=5)),
    }


# --------------------------------------------------------------------------- references

def _pymoo_igd(name, problem, front, seed):
    from pymoo.algorithms.moo.moead import MOEAD
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.algorithms.moo.nsga3 import NSGA3
    from pymoo.optimize import minimize
    from pymoo.util.ref_dirs import get_reference_directions

    dirs = get_reference_directions("das-dennis", 2, n_partitions=POP - 1)
    alg = {"nsga2": lambda: NSGA2(pop_size=POP), "nsga3": lambda: NSGA3(ref_dirs=dirs, pop_size=POP),
           "moead": lambda: MOEAD(dirs, n_neighbors=4, prob_neighbor_mating=0.9)}[name]()
    res = minimize(problem, alg, ("n_gen", GENS), seed=seed, verbose=False)
    F = res.pop.get("F")
    G = res.pop.get("G")
    feas = np.ones(len(F), bool) if G is None or G.size == 0 else (np.maximum(G, 0).sum(1) <= 0)
    return igd(F[feas], front)


def _random_igd(problem, front, seed, n):
    """IGD of the feasible non-dominated members of ``n`` uniform samples."""
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(problem.xl, float), np.asarray(problem.xu, float)
    x = lo + rng.random((n, lo.size)) * (hi - lo)
    out = problem.evaluate(x, return_values_of=["F", "G"])
    F, G = out[0], out[1]
    ok = np.ones(len(F), bool) if G is None or np.size(G) == 0 else (np.maximum(G, 0).sum(1) <= 0)
    F = F[ok]
    nd = np.array([not np.any(np.all(F <= f, 1) & np.any(F < f, 1)) for f in F], bool)
    return igd(F[nd], front)


# --------------------------------------------------------------------------- ours

def _ours_registry(alg_name, problem, front, runs):
    """Per-run IGD of ``run_algorithm(.., runs, seed=0)``: test_algorithms' computation (its 4
    runs are the first 4 of these, runs being ``fold_in(PRNGKey(0), i)``)."""
    res = run_algorithm(registry.build(alg_name, problem, POP, GENS), GENS, runs=runs, seed=0)
    return [igd(res.objectives[r][res.cv[r] <= 0], front) for r in range(runs)]


def _ours_scan(make, problem, front, keys):
    """Per-run IGD of the scan runner on ``keys``: test_moead's and test_cmoea_ms's computation."""
    pops, _ = jax.jit(jax.vmap(scan_runner(make(problem, POP, GENS), GENS)))(keys)
    f, cv = np.asarray(pops.f), np.asarray(pops.cv)
    return [igd(f[r][cv[r] <= 0], front) for r in range(len(keys))]


#: test id -> (problem, pymoo reference, how we run, test statistic, the test's keys)
CASES = {
    **{f"test_algorithms::{p}-{a}": (p, ref, ("registry", a), "median", 4)
       for p, a, ref in [("zdt1", "nsga2", "nsga2"), ("zdt1", "nsga3", "nsga3"),
                         ("zdt1", "ansga3", "nsga3"), ("zdt1", "ansga3-pps-generic", "nsga3"),
                         ("constr", "nsga2", "nsga2"), ("constr", "nsga3", "nsga3"),
                         ("constr", "ansga3", "nsga3")]},
    "test_moead::zdt1": ("zdt1", "moead", ("scan", make_pps), "median", 0),
    "test_moead::constr": ("constr", "nsga2", ("scan", make_pps), "median", 1),
    "test_cmoea_ms::zdt1": ("zdt1", "nsga2", ("scan", make_cmoea_ms), "median", 0),
    "test_cmoea_ms::ctp1": ("ctp1", "nsga2", ("scan", make_cmoea_ms), "median", 0),
}


def _measure_case(test, spec, probs, refs, rand, initial):
    pname, ref, (kind, how), stat, arg = spec
    prob, front, _ = probs[pname]
    if kind == "registry":
        spread = _ours_registry(how, prob, front, SEEDS)
        in_test = spread[:arg]
    else:  # the test's 3 runs on split(PRNGKey(arg), 3); the spread on 10 other keys
        in_test = _ours_scan(how, prob, front, jax.random.split(jax.random.PRNGKey(arg), 3))
        spread = _ours_scan(how, prob, front, jax.random.split(jax.random.PRNGKey(1000 + arg), SEEDS))
    value = float(np.median(in_test) if stat == "median" else np.mean(in_test))
    pm = refs[(pname, ref)]
    limit = FACTOR * float(np.median(pm))
    return {
        "problem": pname, "statistic": f"{stat} IGD of {len(in_test)} runs",
        "pymoo_reference": ref, "pymoo_median": float(np.median(pm)), "pymoo_worst": float(np.max(pm)),
        "limit": limit, "test_value": value, "test_runs_igd": [float(v) for v in in_test],
        "ours_median_10": float(np.median(spread)), "ours_worst_10": float(np.max(spread)),
        "initial_population_median": float(np.median(initial[pname])),
        "random_search_median": float(np.median(rand[pname])),
        "passes": value < limit, "no_progress_fails": float(np.median(initial[pname])) > limit,
        "random_search_fails": float(np.median(rand[pname])) > limit,
    }


def main() -> int:
    from uavjax.provenance import git_commit, machine, versions

    t0 = time.perf_counter()
    probs = _problems()
    need = sorted({(spec[0], spec[1]) for spec in CASES.values()})
    refs = {k: [_pymoo_igd(k[1], probs[k[0]][2], probs[k[0]][1], s) for s in range(SEEDS)] for k in need}
    print(f"pymoo references in {time.perf_counter() - t0:.0f} s", flush=True)
    rand = {p: [_random_igd(probs[p][2], probs[p][1], s, POP * (GENS + 1)) for s in range(SEEDS)]
            for p in probs}
    initial = {p: [_random_igd(probs[p][2], probs[p][1], s, POP) for s in range(SEEDS)] for p in probs}
    cases = {}
    for test, spec in CASES.items():
        t = time.perf_counter()
        cases[test] = _measure_case(test, spec, probs, refs, rand, initial)
        c = cases[test]
        print(f"{test:42s} test {c['test_value']:.4f}  limit {c['limit']:.4f}  "
              f"(pymoo {c['pymoo_reference']} median {c['pymoo_median']:.4f})  "
              f"ours 10-run median {c['ours_median_10']:.4f} worst {c['ours_worst_10']:.4f}  "
              f"no progress {c['initial_population_median']:.3f}  random {c['random_search_median']:.3f}  [{time.perf_counter() - t:.0f} s]", flush=True)
    import pymoo

    prov = {
        "command": "python scripts/thresholds.py", "seeds": f"pymoo and random search 0..{SEEDS - 1}; "
        "ours: as each test, spread on runs 0..9 (registry) or split(PRNGKey(1000 + k), 10) (scan)",
        "budget": {"pop_size": POP, "generations": GENS}, "factor": FACTOR,
        "git_commit": git_commit(), "versions": {**versions(), "pymoo": pymoo.__version__},
        "machine": machine(), "xla_flags": os.environ["XLA_FLAGS"],
        "wall_time_s": round(time.perf_counter() - t0, 1),
    }
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, "thresholds.json"), "w") as fh:
        json.dump({"provenance": prov, "cases": cases}, fh, indent=1)
    with open(os.path.join(OUT, "thresholds.md"), "w") as fh:
        fh.write(_markdown(prov, cases))
    bad = [t for t, c in cases.items() if not (c["passes"] and c["no_progress_fails"])]
    print(f"wrote {OUT}/thresholds.json in {prov['wall_time_s']:.0f} s; "
          f"cases without a working limit: {bad or 'none'}")
    return 0


def _markdown(prov, cases) -> str:
    lines = ["# Convergence limits of the test suite", "",
             f"Command `{prov['command']}`, commit `{prov['git_commit']}`, {prov['wall_time_s']} s. "
             f"Budget: population {POP}, {GENS} generations. Limit = {FACTOR} x the median IGD of "
             f"the named pymoo {prov['versions']['pymoo']} algorithm over {SEEDS} seeds. "
             "`test`: the statistic the test asserts below the limit, computed as the test does. "
             "`no progress`: the initial population (40 uniform samples), what an optimiser "
             "that does not optimise returns; `random`: random search on the whole budget "
             "(40 x 101 samples); medians of 10 seeds.", "",
             f"Versions: {json.dumps(prov['versions'])}; machine: {json.dumps(prov['machine'])}.", "",
             "| test | statistic | pymoo ref. (median / worst) | limit | test | ours, 10 runs (median / worst) "
             "| no progress | random |",
             "|---|---|---|---|---|---|---|---|"]
    for t, c in cases.items():
        lines.append(f"| {t} | {c['statistic']} | {c['pymoo_reference']} {c['pymoo_median']:.4f} / "
                     f"{c['pymoo_worst']:.4f} | {c['limit']:.4f} | {c['test_value']:.4f} | "
                     f"{c['ours_median_10']:.4f} / {c['ours_worst_10']:.4f} | "
                     f"{c['initial_population_median']:.3f} | {c['random_search_median']:.3f} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
