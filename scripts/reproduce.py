"""Reproduce the experiments of Shen et al. 2021 (Drones 5(4):144): Tables 4-7, Figures 6-11.

``python scripts/reproduce.py [--runs 30] [--generations 500] [--pop-size 100] [--seed 0]
[--out results/reproduction] [--only table4,...] [--readings intended,literal-g3] [--jobs N]
[--resume] [--force]``

Configurations (every one ``runs`` independent runs, vmapped, of ``uavjax.optimize``):

* Tables 4-6: the paper's five algorithms on scenarios 1-3 under the paper's constraint model;
* Table 7: the ablations ANSGA-III-PPS-DE and -KNEE on scenarios 2 and 3 (the ANSGA-III-PPS
  rows are the runs of Tables 5 and 6);
* ``safe``: the five algorithms of Tables 4-6 on scenarios 1-3 under the safe (certified)
  constraint model;
* ``printed``: the preference-point family as printed beside ours; ``table7-readings``: the
  other readings of the ablations;
* all of it but the certified rows again under the ``literal-g3`` reading of Formula 9 (the
  hypothesis of ``docs/paper-notes.md``).

Every run's HV is PlatEMO's normalised HV (reference (3.5, 3.5)) of its final population's
feasible first front, 0 when no member is feasible (the paper's N/A); best / mean / worst /
std are over the runs that ended feasible, as the paper reports them. The Wilcoxon rank-sum
test (``scipy.stats.ranksums``, two-sided, normal approximation) compares the HV of all runs
of ANSGA-III-PPS, failed runs scored 0, with those of each other algorithm of the same table
and scenario; its marker follows PlatEMO: ``+`` / ``-`` the other algorithm is significantly
(p < 0.05) better / worse than ANSGA-III-PPS, ``=`` no significant difference.

Outputs under ``--out``: ``tables.md``, ``tables.csv``, ``REPORT.md``, ``figures/*.png``,
``runs/<config>.json`` (one summary per configuration, written as soon as it finishes, so that
``--resume`` skips it) and ``runs/<config>.npz`` (per-run arrays the figures need). Every
file is written atomically.
"""

from __future__ import annotations

import argparse
import csv
import functools
import glob
import io
import json
import math
import os
import platform
import shlex
import shutil
import sys
import tempfile
import time
import zipfile
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import paper_numbers as paper  # noqa: E402

# Kept free of jax imports at module level: spawned workers import this module before their
# XLA flags take effect.
PAPER_ALGORITHMS = ("ansga3-pps", "pps", "ansga3-pm", "nsga2-pm", "ms-pm")
ABLATIONS = ("ansga3-pps-de", "ansga3-pps-knee")
BASE = "ansga3-pps"
READINGS = ("intended", "literal-g3")
SCENARIOS = ("scenario1", "scenario2", "scenario3")
#: The preference-point family: the algorithms whose offspring carry the two departures.
PM_FAMILY = ("ansga3-pps", "ansga3-pm", "nsga2-pm", "ms-pm")
#: Other readings of Table 7's ablations and the paper's row each stands for (the same
#: mapping as ``uavjax.algorithms.uav.ABLATION_READINGS``, kept here free of jax).
ABLATION_READINGS = {"ansga3-pps-de-pm": "ansga3-pps-de", "ansga3-pps-knee-pm": "ansga3-pps-knee",
                     "ansga3-pps-de-vec": "ansga3-pps-de", "ansga3-pps-knee-vec": "ansga3-pps-knee"}
#: Reproduce-only configurations, named ``ALGORITHM+VARIANT``: the registered algorithm with
#: these options. ``printed`` is Formula 16's altitude and Table 3's P_l together; ``point``
#: and ``rate`` are one of the two at a time; ``rate1`` sets the DE ablations' rate to 1
#: (Formula 22 replacing the whole child, or, for the ``-pm`` reading, 20 draws).
VARIANTS = {"printed": {"altitude": "point", "local_rate": 0.5}, "point": {"altitude": "point"},
            "rate": {"local_rate": 0.5}, "rate1": {"local_rate": 1.0}}
VARIANT_LABELS = {"printed": "as printed", "point": "point altitude only",
                  "rate": "P_l 0.5 only", "rate1": "rate 1.0"}
PM_VARIANTS = ("+printed", "+point", "+rate")


class _Names(dict):
    """Display names; ``ALGORITHM+VARIANT`` is the algorithm's name with the variant's label."""

    def __missing__(self, a: str) -> str:
        base, _, v = a.partition("+")
        name = {"ansga3-pps-de-pm": "ANSGA-III-PPS-DE (x, y of drawn waypoints)",
                "ansga3-pps-knee-pm": "ANSGA-III-PPS-KNEE (x, y of drawn waypoints)",
                "ansga3-pps-de-vec": "ANSGA-III-PPS-DE (vector, then Formula 16 z)",
                "ansga3-pps-knee-vec": "ANSGA-III-PPS-KNEE (vector, then Formula 16 z)"}.get(base)
        if not v and name:
            return name
        return f"{self[base]} [{VARIANT_LABELS[v]}]"


NAMES = _Names({
    "ansga3-pps": "ANSGA-III-PPS", "pps": "PPS", "ansga3-pm": "ANSGA-III-PM",
    "nsga2-pm": "NSGA-II-PM", "ms-pm": "MS-PM", "ansga3-pps-de": "ANSGA-III-PPS-DE",
    "ansga3-pps-knee": "ANSGA-III-PPS-KNEE",
})


def split_algorithm(a: str) -> tuple[str, dict[str, Any]]:
    """``"nsga2-pm+printed"`` -> ``("nsga2-pm", {"altitude": "point", "local_rate": 0.5})``."""
    base, _, v = a.partition("+")
    return base, dict(VARIANTS[v]) if v else {}


def paper_row(a: str) -> str:
    """The algorithm of the paper's table a configuration stands beside."""
    base = a.partition("+")[0]
    return ABLATION_READINGS.get(base, base)
ALPHA = 0.05


def tables_spec() -> dict[str, dict[str, Any]]:
    """Table name -> title, readings it is run under, and its rows (scenario, algorithm, model)."""
    spec = {}
    for i, s in enumerate(SCENARIOS):
        spec[f"table{4 + i}"] = {
            "title": f"Table {4 + i}: algorithm comparison, {s} (paper constraint model)",
            "readings": READINGS,
            "rows": [(s, a, "paper") for a in PAPER_ALGORITHMS],
        }
    spec["table7"] = {
        "title": "Table 7: mutation ablations, scenarios 2 and 3 (paper constraint model)",
        "readings": READINGS,
        "rows": [(s, a, "paper") for s in ("scenario2", "scenario3") for a in (BASE, *ABLATIONS)],
    }
    spec["safe"] = {
        "title": "Certified (safe) constraint model (exact no-fly check, dense terrain samples, "
                 "L_max)",
        "readings": ("intended",),
        "rows": [(s, a, "safe") for s in SCENARIOS for a in PAPER_ALGORITHMS],
    }
    spec["printed"] = {
        "title": "The preference-point family as printed (Formula 16's point altitude, Table 3's "
                 "P_l = 0.5), each departure alone, and ours",
        "readings": READINGS,
        "rows": [(s, a + v, "paper") for s in SCENARIOS for a in PM_FAMILY
                 for v in ("", *PM_VARIANTS)],
    }
    spec["table7-readings"] = {
        "title": "Table 7 under other readings of the ablations",
        "readings": READINGS,
        "rows": [(s, a, "paper") for s in ("scenario2", "scenario3")
                 for a in (BASE, *ABLATIONS, *ABLATION_READINGS,
                           *(b + "+rate1" for b in (*ABLATIONS, *ABLATION_READINGS)))],
    }
    return spec


def config_key(reading: str, scenario: str, algorithm: str, model: str) -> str:
    return f"{reading}__{scenario}__{algorithm}__{model}"


def selected_rows(only: list[str] | None, readings: list[str]):
    """``(table, reading, scenario, algorithm, model)`` of every row of the selected tables
    under the selected readings, in table order."""
    for name, t in tables_spec().items():
        if only and name not in only:
            continue
        for reading in t["readings"]:
            if reading in readings:
                for s, a, m in t["rows"]:
                    yield name, reading, s, a, m


def configurations(only: list[str] | None, readings: list[str]) -> list[dict[str, str]]:
    """The distinct configurations the selected tables need, in table order."""
    seen, out = set(), []
    for _, reading, s, a, m in selected_rows(only, readings):
        k = config_key(reading, s, a, m)
        if k not in seen:
            seen.add(k)
            out.append({"key": k, "reading": reading, "scenario": s, "algorithm": a, "model": m})
    return out


# --------------------------------------------------------------------------- one configuration

def _worker_init() -> None:
    from uavjax.provenance import enable_compilation_cache

    enable_compilation_cache()


def _scenario(cfg: dict[str, str]):
    from uavjax import scenarios
    from uavjax.api import with_model

    return with_model(scenarios.get(cfg["scenario"]), cfg["model"], cfg["reading"] == "literal-g3")


def _switch_generation(push: np.ndarray) -> list[int]:
    """Per run: generations completed while still in the push stage (-1 if never left)."""
    out = []
    for row in np.asarray(push, bool):
        idx = np.flatnonzero(~row)
        out.append(int(idx[0]) if idx.size else -1)
    return out


def run_config(cfg: dict[str, str], runs: int, generations: int, pop_size: int, seed: int,
               out: str, bar: bool = False) -> dict[str, Any]:
    """Run one configuration, analyse it, write ``runs/<key>.npz`` then ``runs/<key>.json``
    (the JSON last: its presence marks the configuration done). Returns the summary."""
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.analysis import analyse, hv_stats
    from uavjax.api import optimize
    from uavjax.provenance import atomic_write_json, atomic_write_npz, git_commit
    from uavjax.run import REPORT_EVERY, Progress

    t_wall = time.perf_counter()
    scen = _scenario(cfg)
    problem = UAVProblem(scen, reading_as_data=shares_readings())
    label = f"{cfg['reading']}/{cfg['scenario']}/{cfg['algorithm']}/{cfg['model']}"
    progress = Progress(label) if bar else None
    algorithm, options = split_algorithm(cfg["algorithm"])
    res = optimize(problem, algorithm, pop_size=pop_size, generations=generations,
                   runs=runs, seed=seed, progress=progress,
                   report_every=REPORT_EVERY if bar else None, init="paper", **options)
    t_an = time.perf_counter()
    info = analyse(res, problem)
    analyse_s = time.perf_counter() - t_an
    n_front = int(info["front_mask"].sum())
    summary = {
        **cfg,
        "literal_g3": bool(scen.literal_g3),
        "constraint_model": scen.constraint_model,
        "runs": runs, "generations": generations, "pop_size": pop_size, "seed": seed,
        "hv": info["hv"].tolist(),
        "feasible": info["feasible"].tolist(),
        "knee_certified": info["knee_certified"].tolist(),
        "knee_objectives": info["knee_objectives"].tolist(),
        "median_run": int(info["median_run"]),
        "feasible_runs": int(info["feasible"].sum()),
        "certified_knees": int(info["knee_certified"].sum()),
        "front_members": n_front,
        "front_certified": int(round(info["front_certified_share"] * n_front)),
        "front_certified_share": float(info["front_certified_share"]),
        "hv_stats": hv_stats(info["hv"], info["feasible"]),
        "max_hv": float(info["hv"].max()) if runs else 0.0,
        "switch_generation": (_switch_generation(res.history["push"])
                              if "push" in res.history else None),
        "timings": {"compile_s": res.compile_time, "run_s": res.run_time, "analyse_s": analyse_s},
        "git_commit": git_commit(), "xla_flags": os.environ.get("XLA_FLAGS", ""),
    }
    hist = {f"history_{k}": np.asarray(res.history[k])
            for k in ("hv", "feasible_ratio", "epsilon", "push", "stage") if k in res.history}
    rdir = os.path.join(out, "runs")
    atomic_write_npz(os.path.join(rdir, cfg["key"] + ".npz"), hv=info["hv"],
                     feasible=info["feasible"], knee_index=info["knee_index"],
                     knee_paths=info["knee_paths"], knee_certified=info["knee_certified"],
                     objectives=res.objectives, cv=res.cv, front_mask=info["front_mask"],
                     median_decisions=res.decisions[info["median_run"]], **hist)
    summary["timings"]["wall_s"] = time.perf_counter() - t_wall
    atomic_write_json(os.path.join(rdir, cfg["key"] + ".json"), summary)
    return summary


def _load_done(cfg: dict[str, str], out: str, runs: int, generations: int, pop_size: int,
               seed: int) -> dict[str, Any] | None:
    base = os.path.join(out, "runs", cfg["key"])
    if not (os.path.exists(base + ".json") and os.path.exists(base + ".npz")):
        return None
    try:
        with open(base + ".json") as fh:
            s = json.load(fh)
    except (OSError, ValueError):
        return None
    same = _budget(s) == (runs, generations, pop_size, seed)
    # The XLA flags too: level 0 (--fast-compile) and the default level give other numbers,
    # which one table must not mix.
    same = same and set(str(s.get("xla_flags", "")).split()) == set(os.environ.get("XLA_FLAGS", "").split())
    if not same:
        return None
    try:  # a copy cut short (a partial rsync) is recomputed, not trusted
        np.load(base + ".npz").close()  # opening reads the archive's directory, at its end
    except (OSError, ValueError, zipfile.BadZipFile):
        return None
    return s


def _line(i: int, n: int, s: dict[str, Any], note: str = "") -> str:
    st = s["hv_stats"]
    mean = "N/A" if st["mean"] is None else f"{st['mean']:.4f}"
    t = s["timings"]
    return (f"[{i:2d}/{n}] {s['reading']:10s} {s['scenario']} {s['algorithm']:16s} {s['model']:5s}"
            f"  feasible {s['feasible_runs']:2d}/{s['runs']}  HV mean {mean}"
            f"  knees certified {s['certified_knees']:2d}  compile {t['compile_s']:5.1f} s"
            f"  run {t['run_s']:6.1f} s  wall {t['wall_s']:6.1f} s{note}")


#: Seconds per generation of 30 runs, measured on scenario 3 on one core of the 2-core machine
#: (2026-12-12): the workers take the longest configurations first, so that they finish
#: together. Only the order depends on these numbers.
COST_PER_GENERATION = {"ansga3-pps": 0.18, "pps": 0.25, "ansga3-pm": 0.23, "nsga2-pm": 0.18,
                       "ms-pm": 0.20, "ansga3-pps-de": 0.11, "ansga3-pps-knee": 0.12}
SAFE_COST_FACTOR = 1.65  # ANSGA-III-PPS: 0.30 s under the safe model
FIG9_KEY = config_key("intended", "scenario2", BASE, "paper")


def _cost(cfg: dict[str, str]) -> float:
    return COST_PER_GENERATION.get(cfg["algorithm"].partition("+")[0], 0.2) * (
        SAFE_COST_FACTOR if cfg["model"] == "safe" else 1.0)


def _figure9_job(summary: dict[str, Any], out: str) -> dict[str, Any]:
    d = _npz(out, summary["key"])
    return figure9_snapshots(summary, None if d is None else d.get("history_hv"))


def shares_readings() -> bool:
    """Whether the g3 reading is data of the compiled programs: in fast-compile runs only
    (smoke runs, whose numbers are not the reproduction's), since as data it changes the last
    bit of some CV sums (``UAVProblem``'s ``reading_as_data``)."""
    return FAST_COMPILE_FLAG in os.environ.get("XLA_FLAGS", "").split()


def program_of(cfg: dict[str, str], readings_shared: bool | None = None) -> tuple[str, ...]:
    """The compiled program a configuration runs: its algorithm (options included), its
    constraint model and, unless ``readings_shared`` (default :func:`shares_readings`), its
    g3 reading. The scenario is the program's data (``uavjax.algorithms.uav.UAVProblem``)."""
    shared = shares_readings() if readings_shared is None else readings_shared
    return (cfg["algorithm"], cfg["model"]) + (() if shared else (cfg["reading"],))


def program_groups(todo: list[dict[str, str]], want_fig9: bool,
                   readings_shared: bool | None = None) -> list[list[dict[str, str]]]:
    """``todo`` in groups of one compiled program each, one worker's job: a worker compiles
    the program once and runs the group's other configurations on it, so that no two workers
    compile the same program. Figure 9's group first (its replay then starts early), then
    the longest first, so that the workers finish together; within a group table order,
    Figure 9's configuration first."""
    groups: dict[tuple[str, str], list[dict[str, str]]] = {}
    for c in todo:
        groups.setdefault(program_of(c, readings_shared), []).append(c)

    def fig9_last(c):
        return c["key"] != FIG9_KEY or not want_fig9

    out = [sorted(g, key=fig9_last) for g in groups.values()]
    out.sort(key=lambda g: (fig9_last(g[0]), -sum(_cost(c) for c in g)))
    return out


def run_group(cfgs: list[dict[str, str]], *params: Any) -> list[dict[str, Any]]:
    """:func:`run_config` on each configuration of ``cfgs`` in turn, in this process."""
    return [run_config(cfg, *params) for cfg in cfgs]


def run_all(cfgs: list[dict[str, str]], args: argparse.Namespace,
            want_fig9: bool = False) -> tuple[dict[str, dict[str, Any]], Any]:
    """Every configuration, skipping those already done when ``--resume``; with several
    workers, the longest first, and Figure 9's replay (when ``want_fig9``) as one more job as
    soon as its configuration is done. Returns the summaries and the replay's result (a
    future's result, or ``None`` when it is left to the caller)."""
    done: dict[str, dict[str, Any]] = {}
    todo = []
    for cfg in cfgs:
        s = _load_done(cfg, args.out, args.runs, args.generations, args.pop_size, args.seed) \
            if args.resume else None
        if s is not None:
            done[cfg["key"]] = s
        else:
            todo.append(cfg)
    n = len(cfgs)
    k = len(done)
    if done:
        print(f"resume: {len(done)} of {n} configurations already done, {len(todo)} to run", flush=True)
    params = (args.runs, args.generations, args.pop_size, args.seed, args.out)
    groups = [[c] for c in todo] if args.keep_order else program_groups(todo, want_fig9)
    if args.jobs <= 1 or len(todo) <= 1:
        _worker_init()
        todo = [c for g in groups for c in g]
        for cfg in todo:
            s = run_config(cfg, *params, bar=not args.quiet and sys.stderr.isatty())
            done[cfg["key"]] = s
            k += 1
            print(_line(k, n, s), flush=True)
        return done, None
    import concurrent.futures as cf
    import multiprocessing as mp

    # At most `jobs` tasks are in flight, so that Figure 9's replay, queued as soon as its
    # configuration is done, runs next rather than after everything submitted before it.
    if args.keep_order:
        groups.sort(key=lambda g: g[0]["key"] != FIG9_KEY or not want_fig9)
    queue: list[tuple[Any, ...]] = [(run_group, g, *params) for g in groups]
    if want_fig9 and FIG9_KEY in done:
        queue.insert(0, (_figure9_job, done[FIG9_KEY], args.out))
    fig9 = None
    with cf.ProcessPoolExecutor(max_workers=args.jobs, mp_context=mp.get_context("spawn"),
                                initializer=_worker_init) as pool:
        running: dict[Any, str] = {}

        def feed():
            while queue and len(running) < args.jobs:
                fn, *fargs = queue.pop(0)
                running[pool.submit(fn, *fargs)] = fn.__name__

        feed()
        while running:
            finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                kind = running.pop(fut)
                if kind == _figure9_job.__name__:
                    fig9 = fut.result()
                    print(f"figure 9 replay done, matches the sweep: "
                          f"{fig9['replay_matches_sweep']}", flush=True)
                    continue
                for s in fut.result():
                    done[s["key"]] = s
                    k += 1
                    print(_line(k, n, s), flush=True)
                    if want_fig9 and s["key"] == FIG9_KEY:
                        queue.insert(0, (_figure9_job, s, args.out))
            feed()
    return done, fig9


# --------------------------------------------------------------------------- statistics, tables

def ranksum(a: list[float], b: list[float]) -> tuple[float | None, str]:
    """Two-sided Wilcoxon rank-sum p-value of ``b`` against ``a`` and PlatEMO's marker for ``b``
    (``+`` better, ``-`` worse, ``=`` no difference at ``ALPHA``); ``(None, "")`` for < 2 runs."""
    from scipy.stats import ranksums

    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.size < 2 or b.size < 2:
        return None, ""
    if np.all(a == a[0]) and np.all(b == a[0]):
        return 1.0, "="
    p = float(ranksums(b, a).pvalue)
    if not math.isfinite(p):
        return None, ""
    if p >= ALPHA:
        return p, "="
    return p, "+" if np.median(b) > np.median(a) or (
        np.median(b) == np.median(a) and b.mean() > a.mean()) else "-"


def build_rows(summaries: dict[str, dict[str, Any]], only: list[str] | None,
               readings: list[str]) -> list[dict[str, Any]]:
    rows = []
    for tname, reading, s, a, m in selected_rows(only, readings):
        summ = summaries.get(config_key(reading, s, a, m))
        if summ is None:
            continue
        base = summaries.get(config_key(reading, s, BASE, m))
        p, mark = (None, "")
        if a != BASE and base is not None:
            p, mark = ranksum(base["hv"], summ["hv"])
        st = summ["hv_stats"]
        pub = paper.HV.get((s, paper_row(a))) if m == "paper" else None
        ran_in_paper = m == "paper" and (s, paper_row(a)) in paper.HV
        rows.append({
            "reading": reading, "table": tname, "scenario": s, "algorithm": a,
            "constraint_model": m, "runs": summ["runs"],
            "generations": summ["generations"],
            "feasible_runs": summ["feasible_runs"],
            "hv_best": st["best"], "hv_mean": st["mean"], "hv_worst": st["worst"],
            "hv_std": st["std"], "hv_max_any_run": summ["max_hv"],
            "paper_feasible": paper.paper_feasible(s, paper_row(a)) if m == "paper" else "",
            "paper_best": pub[0] if pub else None, "paper_mean": pub[1] if pub else None,
            "paper_worst": pub[2] if pub else None, "paper_std": pub[3] if pub else None,
            "paper_na": bool(ran_in_paper and pub is None),
            "knees_certified": summ["certified_knees"],
            "front_members": summ["front_members"],
            "front_certified": summ["front_certified"],
            "front_certified_share": summ["front_certified_share"],
            "ranksum_p_vs_ansga3_pps": p, "ranksum_marker": mark,
            "wall_s": summ["timings"]["wall_s"],
        })
    return rows


def _f(v: float | None, nd: int = 4) -> str:
    return "N/A" if v is None else f"{v:.{nd}f}"


def _pf(row: dict[str, Any], key: str) -> str:
    """A paper cell: its number, N/A where the paper had no feasible run, '-' where not run."""
    if row["paper_na"]:
        return "N/A"
    v = row[key]
    return "-" if v is None else f"{v:.4f}"


def _share(r: dict[str, Any]) -> str:
    n = r["front_members"]
    return f"{r['front_certified']}/{n} ({100 * r['front_certified'] / n:.0f} %)" if n else "0/0"


def tables_markdown(rows: list[dict[str, Any]], prov: dict[str, Any]) -> str:
    out = io.StringIO()
    w = out.write
    w("# Reproduction of Shen et al. 2021, Tables 4-7\n\n")
    w(f"{prov['runs']} runs x {prov['generations']} generations, population {prov['pop_size']}, "
      f"seed {prov['seed']}; command `{prov['command']}`, commit `{prov['git_commit']}`"
      + (f"; the configurations were run by commit(s) "
         f"{', '.join('`' + c + '`' for c in prov['configuration_commits'])} "
         f"(`--resume` reused {prov['configurations_reused']}, see REPORT.md)"
         if prov.get("configurations_reused") else "") + ".\n\n")
    w("HV: PlatEMO's normalised hypervolume (reference (3.5, 3.5)) of each run's final feasible "
      "first front; best / mean / worst / std over the runs that ended feasible, N/A when none "
      "did (as the paper). Each cell is ours, the paper's in parentheses ('-': not in the paper). "
      "`feasible`: runs with a feasible final member (paper: 0 for its N/A rows, >=1 otherwise). "
      "`knees cert.`: runs whose knee path (Formula 21) passes the exact check `certify`. "
      "`front cert.`: certified share of all final feasible first-front members, over all runs. "
      "`p`: two-sided Wilcoxon rank-sum test (scipy.stats.ranksums) of this row's HV against "
      "ANSGA-III-PPS's over all runs, failed runs scored 0; marker `+`/`-`: significantly "
      f"(p < {ALPHA}) better / worse than ANSGA-III-PPS, `=`: no significant difference.\n\n")
    spec = tables_spec()
    for reading in READINGS:
        rr = [r for r in rows if r["reading"] == reading]
        if not rr:
            continue
        w(f"## Reading of g3 (Formula 9): {reading}\n\n")
        for tname, t in spec.items():
            tr = [r for r in rr if r["table"] == tname]
            if not tr:
                continue
            w(f"### {t['title']}\n\n")
            w("| scenario | algorithm | feasible (paper) | best | mean | worst | std "
              "| knees cert. | front cert. | p vs ANSGA-III-PPS | |\n")
            w("|---|---|---|---|---|---|---|---|---|---|---|\n")
            for r in tr:
                pfeas = f" ({r['paper_feasible']})" if r["paper_feasible"] else ""
                cells = [f"{_f(r['hv_' + k])} ({_pf(r, 'paper_' + k)})"
                         for k in ("best", "mean", "worst", "std")]
                p = "" if r["ranksum_p_vs_ansga3_pps"] is None else f"{r['ranksum_p_vs_ansga3_pps']:.2e}"
                w(f"| {r['scenario']} | {NAMES[r['algorithm']]} | {r['feasible_runs']}/{r['runs']}"
                  f"{pfeas} | " + " | ".join(cells) +
                  f" | {r['knees_certified']}/{r['runs']} | {_share(r)} | {p} | {r['ranksum_marker']} |\n")
            w("\n")
    return out.getvalue()


def tables_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    if not rows:
        return ""
    wr = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    wr.writeheader()
    for r in rows:
        # N/A: no feasible run (ours, or the paper's N/A rows); empty: not computed / not in
        # the paper.
        def cell(k, v):
            if v is not None:
                return v
            if k.startswith("hv_") or (k.startswith("paper_") and r["paper_na"]):
                return "N/A"
            return ""

        wr.writerow({k: cell(k, v) for k, v in r.items()})
    return buf.getvalue()


# --------------------------------------------------------------------------- figures

def _npz(out: str, key: str) -> dict[str, np.ndarray] | None:
    path = os.path.join(out, "runs", key + ".npz")
    if not os.path.exists(path):
        return None
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def _median_knee(d: dict[str, np.ndarray], s: dict[str, Any]):
    m = s["median_run"]
    return d["knee_paths"][m], bool(d["feasible"][m]), bool(d["knee_certified"][m]), m


def _path_title(alg: str, s: dict[str, Any], feas: bool, cert: bool, m: int) -> str:
    hv = s["hv"][m]
    state = ("certified" if cert else "NOT certified") if feas else "no feasible member"
    return f"{NAMES[alg]}: knee of median-HV run {m} (HV {hv:.4f}, {state})"


def _convergence_figure(out: str, key: str, s: dict[str, Any], sub: str) -> str | None:
    """One configuration's convergence curves (median and IQR over its runs): the file
    written, or None for a configuration without a history."""
    from uavjax import plot

    d = _npz(out, key)
    hist = {k[8:]: v for k, v in d.items() if k.startswith("history_")}
    if not hist:
        return None
    keys = [k for k in ("hv", "feasible_ratio", "epsilon", "stage") if k in hist]
    fig = plot.plot_convergence(hist, keys=keys, title=(
        f"{NAMES[s['algorithm']]} on {s['scenario']} ({s['model']} model, {s['reading']} g3): "
        f"median and IQR over {s['runs']} runs"))
    return plot.save(fig, os.path.join(
        out, "figures", "convergence", f"{s['scenario']}-{s['algorithm']}-{s['model']}{sub}.png"))


def make_figures(summaries: dict[str, dict[str, Any]], out: str, readings: list[str],
                 fig9: dict[str, Any] | None, jobs: int = 1) -> list[str]:
    """Figures 6, 7, 8, 10, 11 and convergence curves per reading; Figure 9 from ``fig9``.

    With ``jobs > 1`` the per-configuration convergence curves (one figure per configuration,
    most of the figures of a whole matrix) are drawn by that many worker processes while this
    one draws the rest; the files are the same, listed in the same order."""
    import concurrent.futures as cf
    import multiprocessing as mp

    pool = (cf.ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn"))
            if jobs > 1 else None)
    try:
        files = _draw_figures(summaries, out, readings, fig9, pool)
        done = [f.result() if isinstance(f, cf.Future) else f for f in files]
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    return [f for f in done if f is not None]


def _draw_figures(summaries, out, readings, fig9, pool) -> list:
    """:func:`make_figures`' figures in order: file names, or futures of ``pool`` for the
    convergence curves it draws."""
    import matplotlib.pyplot as plt

    from uavjax import plot

    files: list = []
    fdir = os.path.join(out, "figures")

    def get(reading, s, a, m="paper"):
        key = config_key(reading, s, a, m)
        if key not in summaries:
            return None, None
        d = _npz(out, key)
        return (summaries[key], d) if d is not None else (None, None)

    for reading in readings:
        sub = "" if reading == "intended" else "-literal-g3"
        tag = f" [{reading} g3]"
        from uavjax import scenarios
        from uavjax.api import with_model

        scen = {s: with_model(scenarios.get(s), "paper", reading == "literal-g3") for s in SCENARIOS}

        # Figure 6: side views, scenario 1, every algorithm.
        algs = [a for a in ("ansga3-pps", "ansga3-pm", "pps", "nsga2-pm", "ms-pm")
                if get(reading, "scenario1", a)[0] is not None]
        if algs:
            fig, axs = plt.subplots(len(algs), 1, figsize=(10, 3.6 * len(algs)), layout="constrained",
                                    squeeze=False)
            for ax, a in zip(axs[:, 0], algs, strict=True):
                s, d = get(reading, "scenario1", a)
                p, feas, cert, m = _median_knee(d, s)
                plot.plot_side(scen["scenario1"], p, ax=ax, title=_path_title(a, s, feas, cert, m))
            fig.suptitle("Figure 6: side views of the knee paths, scenario 1" + tag)
            files.append(plot.save(fig, os.path.join(fdir, f"fig6_scenario1_side{sub}.png")))

        # Figure 7: top views, scenario 2.
        algs = [a for a in ("ansga3-pps", "ansga3-pm", "pps") if get(reading, "scenario2", a)[0]]
        if algs:
            fig, axs = plt.subplots(1, len(algs), figsize=(7 * len(algs), 6.3), layout="constrained",
                                    squeeze=False)
            for ax, a in zip(axs[0], algs, strict=True):
                s, d = get(reading, "scenario2", a)
                p, feas, cert, m = _median_knee(d, s)
                plot.plot_top(scen["scenario2"], p, ax=ax, labels=[NAMES[a]], n=120,
                              title=_path_title(a, s, feas, cert, m))
            fig.suptitle("Figure 7: top views, scenario 2" + tag)
            files.append(plot.save(fig, os.path.join(fdir, f"fig7_scenario2_top{sub}.png")))

        # Figure 8: top and side views, scenario 3.
        algs = [a for a in ("ansga3-pps", "ansga3-pm") if get(reading, "scenario3", a)[0]]
        if algs:
            fig = plt.figure(figsize=(15, 6.8 * len(algs)), layout="constrained")
            gs = fig.add_gridspec(len(algs), 2, width_ratios=(1, 1.4))
            for i, a in enumerate(algs):
                s, d = get(reading, "scenario3", a)
                p, feas, cert, m = _median_knee(d, s)
                t = _path_title(a, s, feas, cert, m)
                plot.plot_top(scen["scenario3"], p, ax=fig.add_subplot(gs[i, 0]), labels=[NAMES[a]],
                              n=120, title=t)
                plot.plot_side(scen["scenario3"], p, ax=fig.add_subplot(gs[i, 1]), title=t)
            fig.suptitle("Figure 8: top and side views, scenario 3" + tag)
            files.append(plot.save(fig, os.path.join(fdir, f"fig8_scenario3{sub}.png")))

        # Figure 10: final fronts of the median runs of the ablations.
        panels = [s for s in ("scenario2", "scenario3")
                  if any(get(reading, s, a)[0] for a in (BASE, *ABLATIONS))]
        if panels:
            fig, axs = plt.subplots(1, len(panels), figsize=(7 * len(panels), 5.5),
                                    layout="constrained", squeeze=False)
            for ax, sc in zip(axs[0], panels, strict=True):
                for j, a in enumerate((BASE, *ABLATIONS)):
                    s, d = get(reading, sc, a)
                    if s is None:
                        continue
                    m = s["median_run"]
                    fm = d["front_mask"][m]
                    f = d["objectives"][m][fm]
                    f = f[np.argsort(f[:, 0])]
                    ax.plot(f[:, 0], f[:, 1], "o-", ms=4, lw=1, color=f"C{j}",
                            label=f"{NAMES[a]} (run {m}, HV {s['hv'][m]:.4f}, {fm.sum()} pts)")
                ax.set_xlabel("f1: path length / straight distance")
                ax.set_ylabel("f2: mean clearance (km)")
                ax.set_title(f"{sc}: final feasible front of the median-HV run")
                ax.grid(alpha=0.3)
                ax.legend(fontsize=8)
            fig.suptitle("Figure 10: fronts of ANSGA-III-PPS and its ablations" + tag)
            files.append(plot.save(fig, os.path.join(fdir, f"fig10_ablation_fronts{sub}.png")))

        # Convergence curves: one figure per configuration, and an overlay per scenario.
        for key, s in summaries.items():
            if s["reading"] != reading:
                continue
            files.append(_convergence_figure(out, key, s, sub) if pool is None
                         else pool.submit(_convergence_figure, out, key, s, sub))
        for sc in SCENARIOS:
            algs = [a for a in (*PAPER_ALGORITHMS, *ABLATIONS) if get(reading, sc, a)[0]]
            if not algs:
                continue
            fig, axs = plt.subplots(2, 1, figsize=(9, 7), sharex=True, layout="constrained")
            for j, a in enumerate(algs):
                _, d = get(reading, sc, a)
                for ax, k in zip(axs, ("history_hv", "history_feasible_ratio"), strict=True):
                    if k not in d:
                        continue
                    v = np.asarray(d[k], float)
                    g = np.arange(1, v.shape[1] + 1)
                    q1, med, q3 = np.percentile(v, [25, 50, 75], axis=0)
                    ax.fill_between(g, q1, q3, color=f"C{j}", alpha=0.18, lw=0)
                    ax.plot(g, med, color=f"C{j}", lw=1.6, label=NAMES[a])
            axs[0].set_ylabel("HV (median, IQR band)")
            axs[1].set_ylabel("feasible share of population")
            axs[1].set_xlabel("generation")
            axs[0].legend(fontsize=8)
            for ax in axs:
                ax.grid(alpha=0.3)
            axs[0].set_title(f"Convergence on {sc} (paper model, {reading} g3)")
            files.append(plot.save(fig, os.path.join(fdir, f"convergence_{sc}{sub}.png")))

    # Figure 11: successful runs, both readings side by side.
    groups = [(sc, a) for sc in ("scenario2", "scenario3") for a in (BASE, *ABLATIONS)]
    present = [rd for rd in readings if any(config_key(rd, sc, a, "paper") in summaries
                                            for sc, a in groups)]
    if present:
        fig, axs = plt.subplots(1, 2, figsize=(13, 4.8), layout="constrained")
        for ax, sc_list, ttl in ((axs[0], ("scenario2", "scenario3"), "ablations (paper's Figure 11)"),
                                 (axs[1], SCENARIOS, "every algorithm of Tables 4-7")):
            algs = (BASE, *ABLATIONS) if ax is axs[0] else (*PAPER_ALGORITHMS, *ABLATIONS)
            labels, x0 = [], 0
            width = 0.8 / max(len(present), 1)
            for sc in sc_list:
                for a in algs:
                    ks = [config_key(rd, sc, a, "paper") for rd in present]
                    if not any(k in summaries for k in ks):
                        continue
                    for i, k in enumerate(ks):
                        if k in summaries:
                            v = summaries[k]["feasible_runs"]
                            ax.bar(x0 + i * width, v, width, color=f"C{i}",
                                   label=present[i] if not labels else None)
                    labels.append((x0 + width * (len(present) - 1) / 2, f"{sc[-1]}: {NAMES[a]}"))
                    x0 += 1
            ax.set_xticks([p for p, _ in labels], [t for _, t in labels], rotation=60, ha="right",
                          fontsize=7)
            ax.set_ylabel("runs with a feasible final member")
            ax.set_title(f"Successful runs: {ttl}")
            ax.grid(axis="y", alpha=0.3)
            ax.legend(title="g3 reading", fontsize=8)
        fig.suptitle("Figure 11: number of successful runs (scenario: algorithm)")
        files.append(plot.save(fig, os.path.join(fdir, "fig11_successful_runs.png")))

    if fig9 is not None:
        from uavjax import scenarios

        scen2 = scenarios.get("scenario2")
        fig, axs = plt.subplots(1, 3, figsize=(20, 6.5), layout="constrained")
        for ax, (lab, gen, paths) in zip(axs, fig9["panels"], strict=True):
            plot.plot_top(scen2, paths, ax=ax, labels=[f"member {i}" for i in range(len(paths))],
                          n=120, title=f"{lab} (generation {gen})")
            leg = ax.get_legend()
            if leg is not None:
                leg.remove()
        fig.suptitle(f"Figure 9: ANSGA-III-PPS, first {fig9['members']} members of run "
                     f"{fig9['run']} on scenario 2 (intended g3)")
        files.append(plot.save(fig, os.path.join(fdir, "fig9_stages_scenario2.png")))
    return files


def figure9_snapshots(summary: dict[str, Any], sweep_hv: np.ndarray | None,
                      members: int = 10) -> dict[str, Any]:
    """Populations of the median-HV ANSGA-III-PPS run on scenario 2 at initialisation, at the
    end of the push stage and at ``T = T_c``.

    The sweep keeps only final populations, so the run is re-run by the same runner, with the
    same keys and batch, for fewer generations: the algorithm is built for the sweep's full
    ``T_max`` (so ``T_c = 0.6 T_max`` and every other parameter is the sweep's) and the runner
    draws generation ``t``'s randomness from ``fold_in(run_key, t)``, so a run stopped at
    ``T`` is the prefix of the sweep. This is checked, not assumed: the re-runs' per-generation
    HV records must equal the sweep's over their length (``REPORT.md`` states the outcome).
    The initial population comes from the algorithm's ``init`` with the runner's init keys.
    """
    import jax

    from uavjax.algorithms.uav import HV_REF, UAVProblem
    from uavjax.engine import registry
    from uavjax.engine.runner import run_algorithm, run_keys

    cfg = {k: summary[k] for k in ("reading", "scenario", "algorithm", "model")}
    problem = UAVProblem(_scenario(cfg))
    G, R, seed = summary["generations"], summary["runs"], summary["seed"]
    alg = registry.build(BASE, problem, summary["pop_size"], G)
    run = int(summary["median_run"])
    keys = run_keys(seed, R)
    init_keys = jax.vmap(lambda k: jax.random.fold_in(k, 0x7FFFFFFF))(keys)
    state = jax.jit(jax.vmap(alg.init, in_axes=(0, None)))(init_keys, alg.data)
    snap = {0: np.asarray(jax.vmap(alg.population)(state).x)[run]}
    sw = (summary.get("switch_generation") or [-1] * R)[run]
    tc = int(math.ceil(0.6 * G))
    sw = tc if sw < 0 else max(sw, 1)
    prefix_ok, max_diff = True, 0.0
    stops = sorted({sw, tc})
    for stop in stops:
        # chunks of the shorter length: both re-runs run one compiled program (the longer one's
        # last chunk masked), and chunked runs equal one scan bit for bit
        res = run_algorithm(alg, stop, R, seed, hv_ref=HV_REF, chunk=stops[0])
        snap[stop] = res.decisions[run]
        if sweep_hv is not None:
            a, b = np.asarray(res.history["hv"]), np.asarray(sweep_hv)[:, :stop]
            prefix_ok &= bool(np.array_equal(a, b))
            max_diff = max(max_diff, float(np.max(np.abs(a - b))))
    to_paths = problem.to_paths
    panels = [("(a) initial population", 0, np.asarray(to_paths(snap[0][:members]))),
              ("(b) end of the push stage", sw, np.asarray(to_paths(snap[sw][:members]))),
              ("(c) T = T_c", tc, np.asarray(to_paths(snap[tc][:members])))]
    return {"panels": panels, "run": run, "members": members, "switch": sw, "tc": tc,
            "replay_matches_sweep": prefix_ok if sweep_hv is not None else None,
            "replay_max_hv_diff": max_diff}


# --------------------------------------------------------------------------- report

def _rank(rows: list[dict[str, Any]], key: str = "hv_mean") -> list[str]:
    """Algorithms by mean HV, best first; rows without a feasible run last, in table order."""
    ok = [r for r in rows if r[key] is not None]
    na = [r for r in rows if r[key] is None]
    return [r["algorithm"] for r in sorted(ok, key=lambda r: -r[key])] + [r["algorithm"] for r in na]


def _same_ranking(order: list[str], rows: dict, porder: list[str], prows: dict) -> bool:
    """Same ranked algorithms with numbers, and the same set of N/A algorithms."""
    ours = [a for a in order if rows[a]["hv_mean"] is not None]
    theirs = [a for a in porder if prows[a]["hv_mean"] is not None]
    return ours == theirs


def _rank_text(order: list[str], rows: dict[str, dict[str, Any]], key: str) -> str:
    parts = []
    for a in order:
        v = rows[a][key]
        parts.append(f"{NAMES[a]} {'N/A' if v is None else f'{v:.4f}'}")
    return " > ".join(parts)


CONSTRAINTS = ("g1 turn angle", "g2 climb angle", "g3 terrain", "g4 segment length",
               "g5 no-fly")


@functools.cache
def _evaluator(reading: str, scenario: str, model: str):
    import jax

    from uavjax.algorithms.uav import UAVProblem

    cfg = {"reading": reading, "scenario": scenario, "model": model}
    problem = UAVProblem(_scenario(cfg))
    return jax.jit(lambda x: problem.evaluate(x, problem.data))


def _violations_text(row: dict[str, Any], out: str) -> str:
    """Measured: the share of the median-HV run's final members violating each constraint
    (re-evaluated from ``runs/<key>.npz``)."""
    import jax.numpy as jnp

    key = config_key(row["reading"], row["scenario"], row["algorithm"], row["constraint_model"])
    d = _npz(out, key)
    if d is None:
        return ""
    g = np.asarray(_evaluator(row["reading"], row["scenario"], row["constraint_model"])(
        jnp.asarray(d["median_decisions"])).g)
    share = (g > 0).mean(axis=0)
    parts = [f"{name} {100 * v:.0f} %" for name, v in zip(CONSTRAINTS, share, strict=True) if v > 0]
    return ("Measured: of the final members of its median-HV run, the share violating each "
            "constraint is " + (", ".join(parts) if parts else "none") + ".")


def _report_ranking(w, main: dict, disagreements: list[str]) -> None:
    """Ranking of the algorithms per scenario (Tables 4-6)."""
    # Ranking.
    w("## Ranking of the algorithms per scenario (mean HV, Tables 4-6)\n\n")
    for sc in SCENARIOS:
        pr = {a: {"algorithm": a, "hv_mean": (paper.HV[(sc, a)] or (None, None))[1]}
              for a in PAPER_ALGORITHMS}
        porder = _rank([pr[a] for a in PAPER_ALGORITHMS])
        w(f"- **{sc}**, paper: {_rank_text(porder, pr, 'hv_mean')}\n")
        for rd in READINGS:
            rr = {a: main[rd][(sc, a)] for a in PAPER_ALGORITHMS if (sc, a) in main[rd]}
            if len(rr) < len(PAPER_ALGORITHMS):
                continue
            order = _rank(list(rr.values()))
            same = _same_ranking(order, rr, porder, pr)
            top = rr[order[0]]["hv_mean"] is not None and order[0] == porder[0]
            if rr[order[0]]["hv_mean"] is None:
                verdict = "no feasible run at all, no ranking"
            elif same:
                verdict = "same order as the paper"
            else:
                verdict = "order differs, " + ("same best algorithm" if top else "best algorithm differs")
            w(f"  - ours ({rd}): {_rank_text(order, rr, 'hv_mean')}: {verdict}\n")
            marks = [f"{NAMES[a]} {rr[a]['ranksum_marker']}" for a in PAPER_ALGORITHMS[1:]]
            w(f"    rank-sum vs ANSGA-III-PPS: {', '.join(marks)}\n")
            if not top and rd == "intended" and rr[order[0]]["hv_mean"] is not None:
                b = rr[order[0]]
                disagreements.append(
                    f"{sc}: {NAMES[order[0]]} has a higher mean HV than ANSGA-III-PPS under the "
                    f"intended reading ({_f(b['hv_mean'])} vs {_f(rr[BASE]['hv_mean'])}, "
                    f"rank-sum {b['ranksum_marker'] or '?'} p = {_f(b['ranksum_p_vs_ansga3_pps'], 3)}). "
                    "Most likely reason: in our model every algorithm but PPS shares the same "
                    "preference-point mutation, which does most of the work, so the constraint "
                    "handling (PPS vs constraint domination) matters less than the paper found; "
                    "and the paper's margins were measured under a g3 that (per the hypothesis "
                    "below) did not bind.")
    w("\n")


def _report_feasibility(w, main: dict, prov: dict[str, Any], disagreements: list[str]) -> None:
    """The feasibility pattern of Tables 4-7 against the paper's N/A rows."""
    # Feasibility pattern.
    w("## Feasibility pattern (runs with a feasible final member, of "
      f"{prov['runs']})\n\n")
    w("The paper: NSGA-II-PM and MS-PM never feasible in scenarios 2 and 3, PPS never in "
      "scenario 3, every other configuration feasible at least once.\n\n")
    w("| scenario | algorithm | paper | ours (intended) | ours (literal g3) | agrees (intended) "
      "| knees certified (intended) |\n|---|---|---|---|---|---|---|\n")
    for (sc, a), pub in paper.HV.items():
        ri, rl = main["intended"].get((sc, a)), main["literal-g3"].get((sc, a))
        if ri is None and rl is None:
            continue
        pz = pub is None
        agree = "" if ri is None else ("yes" if (ri["feasible_runs"] == 0) == pz else "**no**")
        w(f"| {sc} | {NAMES[a]} | {'0 (N/A)' if pz else '>=1'} | "
          f"{'' if ri is None else ri['feasible_runs']} | {'' if rl is None else rl['feasible_runs']} | "
          f"{agree} | {'' if ri is None else ri['knees_certified']} |\n")
        if ri is None or (ri["feasible_runs"] == 0) == pz:
            continue
        if pz:
            cert = ri["knees_certified"]
            why = (f"{cert} of its {ri['feasible_runs']} feasible knee paths pass the exact "
                   "check" + (", so at least some of these paths are genuinely safe: our "
                              "baseline is stronger than the paper's (it shares our "
                              "clearance-aware preference-point mutation, and our ceiling is "
                              "4 km, see paper-notes)" if cert else
                              ": the feasibility comes from the sampling loophole (paths "
                              "stepping over zones between the 5 samples per segment), which "
                              "the paper's own runs may have been spared by a different "
                              "variation or ceiling"))
            disagreements.append(f"{sc}: {NAMES[a]} ends feasible in {ri['feasible_runs']} runs, "
                                 f"the paper in none. {why}.")
        else:
            lit = rl["feasible_runs"] if rl else None
            if lit is None:  # the literal reading did not run: nothing to say of it
                why = "The literal g3 reading was not run"
            elif lit:
                why = (f"Under the literal g3 it is feasible in {lit} runs, so the "
                       "terrain-clearance constraint as the text states it is what blocks it; "
                       "the paper's runs did not enforce it (see the hypothesis)")
            else:
                why = "It fails under the literal g3 too, so g3 is not what blocks it"
            disagreements.append(f"{sc}: {NAMES[a]} never ends feasible in our runs, in the "
                                 f"paper at least once. {why}. {_violations_text(ri, prov['out'])}")
    w("\n")


def _report_hv(w, main: dict, disagreements: list[str]) -> None:
    """HV levels under both readings of g3, and the hypothesis."""
    bound = paper.HV_BOUND_INTENDED
    # HV levels and the hypothesis.
    w("## HV levels under both readings of g3, and the hypothesis\n\n")
    w(f"Under the intended g3 a feasible path has f1 >= 1 and f2 >= h_min = 0.5, so no run can "
      f"score above (1 - 1/3.85)(1 - 0.5/3.85) = {bound:.4f}; the paper reports means of "
      "0.70-0.73 for ANSGA-III-PPS.\n\n")
    w("| reading | max HV of any run | ANSGA-III-PPS mean s1 / s2 / s3 | paper | "
      "mean abs. difference to the paper (rows with numbers) |\n|---|---|---|---|---|\n")
    diffs = {}
    for rd in READINGS:
        rr = main[rd]
        if not rr:
            continue
        mx = max(r["hv_max_any_run"] for r in rr.values())
        means = " / ".join(_f(rr[(sc, BASE)]["hv_mean"]) if (sc, BASE) in rr else "-" for sc in SCENARIOS)
        pm = " / ".join(_f(paper.HV[(sc, BASE)][1]) for sc in SCENARIOS)
        d = [abs(r["hv_mean"] - r["paper_mean"]) for r in rr.values()
             if r["hv_mean"] is not None and r["paper_mean"] is not None]
        diffs[rd] = float(np.mean(d)) if d else None
        w(f"| {rd} | {mx:.4f} | {means} | {pm} | {_f(diffs[rd])} ({len(d)} rows) |\n")
    w("\n")
    ri = main["intended"]
    if ri:
        mx = max(r["hv_max_any_run"] for r in ri.values())
        if mx <= bound + 1e-6:
            w(f"- Intended reading: the highest HV of any run is {mx:.4f} <= {bound:.4f}, as the "
              "bound requires; every published ANSGA-III-PPS value (best, mean and worst) "
              "lies above it.\n")
        else:
            w(f"- Intended reading: a run scores {mx:.4f} > {bound:.4f}, above the bound. That is "
              "only possible if a member counted feasible has clearance below h_min at a "
              "sample, i.e. a defect in our g3 or in the bound's premises; investigate.\n")
        sd = [r["hv_mean"] - r["paper_mean"] for r in ri.values()
              if r["hv_mean"] is not None and r["paper_mean"] is not None]
        if sd and abs(float(np.mean(sd))) > 0.01:
            below = float(np.mean(sd)) < 0
            disagreements.append(
                f"HV level (intended reading): our means are {'below' if below else 'above'} the "
                f"paper's by {abs(float(np.mean(sd))):.4f} on average over {len(sd)} rows. "
                + (f"Most likely reason: the paper's values exceed the {bound:.4f} that any path "
                   "keeping h_min above the terrain can reach, so its runs cannot have enforced "
                   "the clearance as stated (the hypothesis of the notes)." if below else
                   "Most likely reason: a defect in our model or metric; investigate."))
    rl = main["literal-g3"]
    if rl and diffs.get("literal-g3") is not None and diffs.get("intended") is not None:
        mxl = max(r["hv_max_any_run"] for r in rl.values())
        closer = diffs["literal-g3"] < diffs["intended"]
        above = mxl > bound
        w(f"- Literal reading: highest HV {mxl:.4f} ({'above' if above else 'not above'} the "
          f"bound); mean distance to the paper's means {_f(diffs['literal-g3'])} vs "
          f"{_f(diffs['intended'])} under the intended reading: the literal reading is "
          f"{'closer to' if closer else 'not closer to'} the published numbers.\n")
        over = [a for a in (*PAPER_ALGORITHMS, *ABLATIONS)
                if any(r["hv_max_any_run"] > bound for (sc, b), r in rl.items() if b == a)]
        w("- Per algorithm, mean HV intended -> literal (scenarios 1 / 2 / 3): " + "; ".join(
            f"{NAMES[a]} " + " / ".join(
                f"{_f(ri[(sc, a)]['hv_mean'], 3)} -> {_f(rl[(sc, a)]['hv_mean'], 3)}"
                for sc in SCENARIOS if (sc, a) in ri and (sc, a) in rl)
            for a in PAPER_ALGORITHMS) + ".\n")
        w(f"- Algorithms with a run above the bound under the literal reading: "
          f"{', '.join(NAMES[a] for a in over) or 'none'}.\n")
        if closer and above and BASE not in over:
            verdict = (
                "partly supported. The bound holds under the intended reading and the published "
                "values lie above it; under the literal reading runs do exceed it and the rows "
                f"move closer to the paper, but only for {', '.join(NAMES[a] for a in over)}. "
                "ANSGA-III-PPS and the other algorithms that use our preference-point mutation "
                "hardly move, because that mutation's altitude rule (a departure, "
                "docs/paper-notes.md) puts every mutated waypoint h_min above the terrain along "
                "its segments whatever g3 says, so for them this test cannot tell the readings "
                "apart; the family with Formula 16's altitude instead is measured in \"Literal "
                "g3 with Formula 16's point altitude\" below")
        elif closer and above:
            verdict = ("supported: the published HV levels are out of reach under the stated "
                       "constraint and within reach when g3 does not bind")
        else:
            verdict = ("not supported by these runs: the literal reading does not bring the "
                       "HV levels closer to the paper's")
        w(f"- Hypothesis: {verdict}.\n")
    w("\n")


def _report_certification(w, rows: list[dict[str, Any]], main: dict) -> None:
    """What the paper's sampling lets through, and the certified (safe) rows."""
    # Certification.
    w("## What the paper's sampling lets through (certification)\n\n")
    w("| reading | table | feasible runs | knee paths certified | feasible front members "
      "certified |\n|---|---|---|---|---|\n")
    for rd in READINGS:
        for tname in tables_spec():
            tr = [r for r in rows if r["reading"] == rd and r["table"] == tname]
            if not tr:
                continue
            fr = sum(r["feasible_runs"] for r in tr)
            kc = sum(r["knees_certified"] for r in tr)
            fm = sum(r["front_members"] for r in tr)
            fc = sum(r["front_certified"] for r in tr)
            w(f"| {rd} | {tname} | {fr} | {kc} | {fc}/{fm}"
              f"{'' if not fm else f' ({100 * fc / fm:.0f} %)'} |\n")
    w("\nUnder the literal g3 certification still checks the stated clearance, so its "
      "certified counts show how many of those paths a real aircraft could fly.\n\n")
    safe = [r for r in rows if r["table"] == "safe"]
    if safe:
        w("### Safe constraint model\n\n| scenario | algorithm | feasible | HV mean | knees "
          "certified | paper-model knees certified |\n|---|---|---|---|---|---|\n")
        for r in safe:
            pm = main["intended"].get((r["scenario"], r["algorithm"]))
            w(f"| {r['scenario']} | {NAMES[r['algorithm']]} | {r['feasible_runs']}/{r['runs']} | "
              f"{_f(r['hv_mean'])} | {r['knees_certified']}/{r['runs']} | "
              f"{'' if pm is None else str(pm['knees_certified']) + '/' + str(pm['runs'])} |\n")
        w("\n")


def _report_ablations(w, main: dict, prov: dict[str, Any], disagreements: list[str]) -> None:
    """Table 7 under the first reading of the ablations."""
    # Ablations.
    w("## Ablations (Table 7)\n\n")
    for sc in ("scenario2", "scenario3"):
        for rd in READINGS:
            rr = {a: main[rd][(sc, a)] for a in (BASE, *ABLATIONS) if (sc, a) in main[rd]}
            if len(rr) < 3:
                continue
            order = _rank(list(rr.values()))
            pr = {a: {"algorithm": a, "hv_mean": paper.HV[(sc, a)][1]} for a in (BASE, *ABLATIONS)}
            porder = _rank(list(pr.values()))
            w(f"- {sc} ({rd}): {_rank_text(order, rr, 'hv_mean')} "
              f"(paper: {_rank_text(porder, pr, 'hv_mean')}); successful runs "
              + ", ".join(f"{NAMES[a]} {rr[a]['feasible_runs']}" for a in rr) + "\n")
            if rd == "intended":
                for a in ABLATIONS:
                    r, pub = rr.get(a), paper.HV.get((sc, a))
                    if r is None or pub is None or (r["hv_mean"] is not None
                                                    and r["hv_mean"] >= pub[1] - 0.1):
                        continue
                    disagreements.append(
                        f"{sc}, Table 7: {NAMES[a]} is far below the paper (mean HV "
                        f"{_f(r['hv_mean'])} vs {pub[1]:.4f}, {r['feasible_runs']}/{r['runs']} "
                        "runs feasible). " + _violations_text(r, prov["out"]) + " The ablations "
                        "replace the preference-point mutation, whose Formula 17 midpoint is "
                        "what straightens turns, and share neither of the two departures that "
                        "made it reach feasibility; the paper's DE settings beyond F and P_l "
                        "are not given.")
            if rd == "intended" and order[0] != porder[0] and rr[order[0]]["hv_mean"] is not None:
                disagreements.append(
                    f"{sc}, Table 7: {NAMES[order[0]]} beats the preference-point mutation. Most "
                    "likely reason: under a binding g3 the DE variants' altitude is not tied to "
                    "map + h_min, and our DE operators are our reading of Formulas 22-23 "
                    "(binomial crossover at P_l), not the paper's code.")
    w("\n")


def _report_figure9(w, fig9: dict[str, Any] | None) -> None:
    """Whether Figure 9's re-runs are the sweep's own."""
    if fig9 is not None:
        w("## Figure 9\n\n")
        m = fig9["replay_matches_sweep"]
        w(f"Median-HV run {fig9['run']} of ANSGA-III-PPS on scenario 2, re-run by the runner "
          f"with the sweep's keys and stopped early: the push stage ended after generation "
          f"{fig9['switch']}, T_c = {fig9['tc']}. The re-runs' per-generation HV "
          + ("equals the sweep's exactly: they are its prefix, so the figure shows the sweep's "
             "own populations" if m else
             f"differs from the sweep's (max difference {fig9['replay_max_hv_diff']:.3g}): the "
             "figure shows a run of the same algorithm and settings, not exactly the sweep's")
          + ".\n\n")


def _report_timing(w, summaries: dict[str, dict[str, Any]], prov: dict[str, Any]) -> None:
    """Summed and per-configuration timings, and the invocation's record."""
    w("\n## Timing\n\n")
    tot = {"compile_s": 0.0, "run_s": 0.0, "wall_s": 0.0}
    for s in summaries.values():
        for k in tot:
            tot[k] += s["timings"][k]
    w(f"{len(summaries)} configurations; summed per configuration: compile {tot['compile_s']:.0f} s, "
      f"run {tot['run_s']:.0f} s, wall {tot['wall_s']:.0f} s.\n\n")
    w("Per configuration (seconds; compile 10-20 s where the compilation cache held the program "
      "from another scenario; two workers share the machine):\n\n"
      "| configuration | runs x generations | compile | run | run per generation | wall |\n"
      "|---|---|---|---|---|---|\n")
    for key, sm in summaries.items():
        t = sm["timings"]
        w(f"| `{key}` | {sm['runs']} x {sm['generations']} | {t['compile_s']:.1f} | "
          f"{t['run_s']:.1f} | {t['run_s'] / sm['generations']:.3f} | {t['wall_s']:.1f} |\n")
    w("\n")
    sw = prov.get("sweep")
    if prov.get("configurations_reused"):
        w(f"This invocation reused {prov['configurations_reused']} configurations (`--resume`) "
          f"and took {prov['wall_time_s']:.0f} s. ")
        if sw:
            w(f"The invocation that ran them, `{sw['command']}` at commit `{sw['git_commit']}` "
              f"(started {sw['started']}, {sw['jobs']} workers), took {sw['wall_time_s']:.0f} s, "
              "tables and figures included."
              + (" Its record marks uncommitted changes to uavjax/ or scripts/, checked when it "
                 "ended, not when it started." if sw.get("git_uncommitted_changes") else ""))
        w(f" The configurations record commit(s) {', '.join(prov['configuration_commits'])}."
          "\n\n")
    else:
        w(f"The whole command took {prov['wall_time_s']:.0f} s with {prov['jobs']} worker(s), "
          "tables and figures included.\n\n")


def make_report(rows: list[dict[str, Any]], summaries: dict[str, dict[str, Any]],
                prov: dict[str, Any], fig9: dict[str, Any] | None, files: list[str]) -> str:
    out = io.StringIO()
    w = out.write
    w("# Reproduction report: Shen et al. 2021, ANSGA-III-PPS\n\n")
    w("Generated by `scripts/reproduce.py` from the measured numbers (no number in this file is "
      "typed by hand). Tables: `tables.md` / `tables.csv`; figures: `figures/`.\n\n")
    w("## Provenance\n\n```\n")
    for k in ("command", "seed", "runs", "generations", "pop_size", "jobs", "xla_flags", "git_commit",
              "git_uncommitted_changes",
              "started", "wall_time_s", "load_average_start", "load_average_end"):
        w(f"{k:20s} {prov.get(k)}\n")
    w(f"{'versions':20s} {json.dumps(prov['versions'])}\n")
    w(f"{'machine':20s} {json.dumps(prov['machine'])}\n```\n\n")
    if prov["runs"] != paper.RUNS or prov["generations"] != 500 or prov["pop_size"] != 100:
        small = prov["runs"] * prov["generations"] <= FAST_COMPILE_MAX
        w(f"**Not the paper's budget** ({prov['runs']} runs x {prov['generations']} generations, "
          f"population {prov['pop_size']}; the paper: 30 x 500, 100): "
          + ("a smoke run, its numbers say nothing about the paper.\n\n" if small else
             f"a REDUCED run. Feasible counts are out of {prov['runs']}, not 30; a count of 0 "
             f"here bounds the share of feasible runs only loosely (0 of {prov['runs']}).\n\n"))

    main = {rd: {(r["scenario"], r["algorithm"]): r for r in rows
                 if r["reading"] == rd and r["table"] in ("table4", "table5", "table6", "table7")}
            for rd in READINGS}
    disagreements: list[str] = []

    _report_ranking(w, main, disagreements)
    _report_feasibility(w, main, prov, disagreements)
    _report_hv(w, main, disagreements)
    _report_certification(w, rows, main)
    _report_ablations(w, main, prov, disagreements)
    _report_figure9(w, fig9)
    report_printed(rows, w)
    report_ablation_readings(rows, w, prov["out"])
    report_clearance(rows, w)

    w("## Disagreements with the paper, and their most likely reasons\n\n")
    if disagreements:
        for d in disagreements:
            w(f"- {d}\n")
    else:
        w("- none found.\n")
    _report_timing(w, summaries, prov)
    w("## Figures\n\n")
    for f in files:
        w(f"- `{os.path.relpath(f, prov['out'])}`\n")
    return out.getvalue()


# --------------------------------------------------------------------------- report: second pass

def _by_table(rows: list[dict[str, Any]], table: str) -> dict[tuple[str, str, str], dict]:
    return {(r["reading"], r["scenario"], r["algorithm"]): r for r in rows if r["table"] == table}


def _fc(r: dict[str, Any] | None) -> str:
    """A compact cell: feasible runs, mean HV, certified knees."""
    if r is None:
        return ""
    return f"{r['feasible_runs']}/{r['runs']}, {_f(r['hv_mean'])}, cert. {r['knees_certified']}"


#: The paper's feasibility pattern within the preference-point family: never feasible.
PAPER_NEVER = {(sc, a) for sc in ("scenario2", "scenario3") for a in ("nsga2-pm", "ms-pm")}


def _pattern(t: dict, rd: str, v: str) -> tuple[int, int, int, int] | None:
    """Under variant ``v``: (paper-N/A rows with 0 feasible runs, such rows run, paper-feasible
    rows with >= 1 feasible run, such rows run), over the preference-point family."""
    zero = never = ok = ever = 0
    for sc in SCENARIOS:
        for a in PM_FAMILY:
            r = t.get((rd, sc, a + v))
            if r is None:
                continue
            if (sc, a) in PAPER_NEVER:
                never += 1
                zero += r["feasible_runs"] == 0
            else:
                ever += 1
                ok += r["feasible_runs"] >= 1
    return (zero, never, ok, ever) if never + ever else None


def report_printed(rows: list[dict[str, Any]], w) -> None:
    """The preference-point family as printed, each departure alone, and ours."""
    t = _by_table(rows, "printed")
    if not t:
        return
    w("## The configuration as printed, beside ours\n\n")
    w("Each cell: runs with a feasible final member, mean HV of those runs, knee paths "
      "certified. *As printed*: Formula 16's altitude `map + h_min` and Table 3's P_l = 0.5 "
      "(10 draws per child); *ours*: the `segment` altitude and 20 draws.\n\n")
    w("| reading | scenario | algorithm | paper | ours | as printed | point altitude only | "
      "P_l 0.5 only |\n|---|---|---|---|---|---|---|---|\n")
    for rd in READINGS:
        for sc in SCENARIOS:
            for a in PM_FAMILY:
                cells = [t.get((rd, sc, a + v)) for v in ("", *PM_VARIANTS)]
                if all(c is None for c in cells):
                    continue
                pub = paper.HV.get((sc, a))
                w(f"| {rd} | {sc} | {NAMES[a]} | "
                  f"{'0 (N/A)' if pub is None else f'>=1, {pub[1]:.4f}'} | "
                  + " | ".join(_fc(c) for c in cells) + " |\n")
    w("\n**Feasibility pattern** (the paper: NSGA-II-PM and MS-PM never feasible on scenarios "
      "2 and 3, ANSGA-III-PPS and ANSGA-III-PM always at least once):\n\n")
    for rd in READINGS:
        for v in ("", *PM_VARIANTS):
            pat = _pattern(t, rd, v)
            if pat is None:
                continue
            zero, never, ok, ever = pat
            label = "ours" if not v else VARIANT_LABELS[v[1:]]
            holds = zero == never and ok == ever
            w(f"- {rd}, {label}: {zero} of {never} NSGA-II-PM / MS-PM rows on scenarios 2-3 "
              f"never feasible, {ok} of {ever} other rows feasible at least once: the pattern "
              f"{'holds' if holds else 'does not hold'} in the rows run.\n")
    w("\n**Ranking within the family** (mean HV, rows with a feasible run first):\n\n")
    for rd in READINGS:
        for sc in SCENARIOS:
            for v in ("", *PM_VARIANTS):
                rr = {a + v: t[(rd, sc, a + v)] for a in PM_FAMILY if (rd, sc, a + v) in t}
                if len(rr) < 2:
                    continue
                order = _rank(list(rr.values()))
                pr = {b: {"algorithm": b, "hv_mean": (paper.HV[(sc, b)] or (None, None))[1]}
                      for b in (a.partition("+")[0] for a in rr)}
                porder = _rank(list(pr.values()))
                same = [a.partition("+")[0] for a in order] == porder
                w(f"- {rd}, {sc}, {'ours' if not v else VARIANT_LABELS[v[1:]]}: "
                  f"{_rank_text(order, rr, 'hv_mean')} (paper: {_rank_text(porder, pr, 'hv_mean')})"
                  f": {'same order' if same else 'order differs'}\n")
    w("\n")


def report_ablation_readings(rows: list[dict[str, Any]], w, out: str) -> None:
    """Table 7 under each reading of the ablations, and which reading comes closest; for a
    reading with no feasible run, what its median run's final members violate."""
    t = _by_table(rows, "table7-readings")
    if not t:
        return
    w("## Readings of the ablations (Table 7)\n\n")
    w("`child`: DE with binomial crossover on all coordinates of the crossover child (our "
      "first reading); `x, y of drawn waypoints`: the mutant's (x, y) at the waypoints the "
      "preference-point mutation would draw, Formula 16's altitude; `vector, then Formula 16 "
      "z`: DE on all coordinates, then `map + h_min` at every waypoint it changed; `rate "
      "1.0`: binomial rate 1 (Formula 22 replaces the whole child) or 20 draws instead of "
      "Table 3's 0.5.\n\n")
    w("| reading of g3 | scenario | configuration | paper row | feasible | mean HV (paper) "
      "| best HV (paper) | abs. mean difference |\n|---|---|---|---|---|---|---|---|\n")
    for (rd, sc, a), r in t.items():
        pub = paper.HV.get((sc, paper_row(a)))
        diff = "" if r["hv_mean"] is None or pub is None else f"{abs(r['hv_mean'] - pub[1]):.4f}"
        w(f"| {rd} | {sc} | {NAMES[a]} | {NAMES[paper_row(a)]} | {r['feasible_runs']}/{r['runs']} "
          f"| {_f(r['hv_mean'])} ({_pf(r, 'paper_mean')}) | {_f(r['hv_best'])} "
          f"({_pf(r, 'paper_best')}) | {diff} |\n")
    w("\n")
    for rd in READINGS:
        for sc in ("scenario2", "scenario3"):
            base = t.get((rd, sc, BASE))
            for target in ABLATIONS:
                cand = [r for (r_, s_, a), r in t.items()
                        if r_ == rd and s_ == sc and paper_row(a) == target]
                if not cand:
                    continue
                pub = paper.HV[(sc, target)]
                ok = [r for r in cand if r["hv_mean"] is not None]
                if ok:
                    best = min(ok, key=lambda r: (abs(r["hv_mean"] - pub[1]), -r["feasible_runs"]))
                    w(f"- {rd}, {sc}, {NAMES[target]} (paper mean {pub[1]:.4f}): closest "
                      f"reading {NAMES[best['algorithm']]}, {best['feasible_runs']}/"
                      f"{best['runs']} feasible, mean {_f(best['hv_mean'])} (of {len(cand)} "
                      "readings run).\n")
                else:
                    w(f"- {rd}, {sc}, {NAMES[target]}: none of the {len(cand)} readings run "
                      "ends feasible.\n")
                for r in cand:
                    if r["feasible_runs"] == 0:
                        w(f"  - {NAMES[r['algorithm']]}: {_violations_text(r, out)}\n")
            if base is not None:
                others = [r for (r_, s_, a), r in t.items() if r_ == rd and s_ == sc and a != BASE]
                beaten = [r for r in others if (r["hv_mean"] or 0.0) < (base["hv_mean"] or 0.0)
                          and r["feasible_runs"] <= base["feasible_runs"]]
                w(f"- {rd}, {sc}, ablation effect (the paper: the preference-point mutation "
                  f"has the highest HV and the most successful runs): ANSGA-III-PPS "
                  f"{base['feasible_runs']}/{base['runs']}, mean {_f(base['hv_mean'])}, at least "
                  f"as good in both on {len(beaten)} of {len(others)} ablation readings.\n")
    w("\n")


def report_clearance(rows: list[dict[str, Any]], w) -> None:
    """Is the paper's 0.70-0.73 reachable only when the clearance is not enforced?"""
    bound = paper.HV_BOUND_INTENDED
    lit = [r for r in rows if r["reading"] == "literal-g3" and r["table"] == "printed"
           and r["algorithm"].endswith(("+point", "+printed"))]
    if lit:
        w("## Literal g3 with Formula 16's point altitude\n\n")
        w("| scenario | configuration | feasible | mean HV (paper) | max HV of any run | "
          f"above {bound:.4f} | knees certified |\n|---|---|---|---|---|---|---|\n")
        for r in lit:
            w(f"| {r['scenario']} | {NAMES[r['algorithm']]} | {r['feasible_runs']}/{r['runs']} | "
              f"{_f(r['hv_mean'])} ({_pf(r, 'paper_mean')}) | {r['hv_max_any_run']:.4f} | "
              f"{'yes' if r['hv_max_any_run'] > bound else 'no'} | "
              f"{r['knees_certified']}/{r['runs']} |\n")
        w("\n")
    # one row per configuration (a configuration can stand in several tables)
    uniq = list({(r["reading"], r["scenario"], r["algorithm"], r["constraint_model"]): r
                 for r in rows}.values())
    groups = {
        "intended g3, paper model (clearance enforced at the samples)":
            [r for r in uniq if r["reading"] == "intended" and r["constraint_model"] == "paper"],
        "certified (safe) model (clearance enforced everywhere)":
            [r for r in uniq if r["constraint_model"] == "safe"],
        "literal g3 (clearance not enforced)": [r for r in uniq if r["reading"] == "literal-g3"],
    }
    groups = {k: v for k, v in groups.items() if v}
    if not groups:
        return
    w("## Is 0.70-0.73 reachable only without enforced clearance?\n\n")
    top = {}
    for label, rr in groups.items():
        best = max(rr, key=lambda r: r["hv_max_any_run"])
        means = [r["hv_mean"] for r in rr if r["hv_mean"] is not None]
        top[label] = best["hv_max_any_run"]
        w(f"- {label}: {len(rr)} configurations; highest HV of any run "
          f"{best['hv_max_any_run']:.4f} ({NAMES[best['algorithm']]}, {best['scenario']}); "
          f"highest mean {_f(max(means) if means else None)}; runs at >= 0.70: "
          f"{sum(r['hv_max_any_run'] >= 0.70 for r in rr)} configurations with one.\n")
    enforced = [v for k, v in top.items() if "not enforced" not in k]
    free = [v for k, v in top.items() if "not enforced" in k]
    if enforced and free:
        yes = max(enforced) < 0.70 <= max(free)
        w(f"- Answer: {'yes' if yes else 'not shown by these runs'}. With the clearance "
          f"enforced no run exceeds {max(enforced):.4f} (the bound is {bound:.4f}); without it "
          f"the best run reaches {max(free):.4f}.\n")
    w("\n")


# --------------------------------------------------------------------------- main

class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line, exit status 2 (its usage block is
    for --help)."""

    def error(self, message: str):
        print(f"error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    p = _Parser(prog="python scripts/reproduce.py", description=__doc__.split("\n")[0])
    p.add_argument("--runs", type=int, default=30)
    p.add_argument("--generations", type=int, default=500)
    p.add_argument("--pop-size", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=os.path.join("results", "reproduction"))
    p.add_argument("--only", default=None,
                   help="comma list of tables to run: " + ",".join(tables_spec()))
    p.add_argument("--readings", default=",".join(READINGS),
                   help="comma list of g3 readings: intended,literal-g3")
    p.add_argument("--keys", default=None,
                   help="comma list of configuration keys (READING__SCENARIO__ALGORITHM__MODEL) "
                        "to keep of the selected tables, e.g. for a small smoke run")
    p.add_argument("--algorithms", default=None,
                   help="comma list of algorithms (variants included, e.g. nsga2-pm+printed) to "
                        "keep of the selected tables")
    p.add_argument("--scenarios", default=None,
                   help=f"comma list of scenarios to keep: {','.join(SCENARIOS)}")
    p.add_argument("--jobs", type=int, default=2,
                   help="worker processes, one configuration each (default 2: one per core)")
    p.add_argument("--resume", action="store_true", help="skip configurations already in OUT/runs/")
    p.add_argument("--force", action="store_true",
                   help="write into an OUT that holds configurations of another budget or seed "
                        "(they are replaced; its old figures are removed) or other files")
    p.add_argument("--keep-order", action="store_true",
                   help="run the configurations in the order given (--keys order, else table "
                        "order) instead of longest first: for a reduced run cut short by time")
    p.add_argument("--fast-compile", choices=("auto", "on", "off"), default="auto",
                   help="compile with XLA's optimisation level 0 (about half the compile time, "
                        "4-5x the run time); auto: on when runs x generations <= "
                        f"{FAST_COMPILE_MAX} (a smoke run, where compiling is most of the time)")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    a = p.parse_args(argv)
    for name, low in (("runs", 1), ("generations", 1), ("pop_size", 4), ("jobs", 1)):
        if getattr(a, name) < low:
            p.error(f"--{name.replace('_', '-')} must be >= {low}")
    most = max(2, os.cpu_count() or 1)  # the default, 2, stands on a one-core machine too
    if a.jobs > most:
        # Each worker is a process that imports JAX and compiles: more than the cores only
        # adds memory (a full matrix would start 63).
        p.error(f"--jobs must be at most {most} (the CPU count, or 2), got {a.jobs}")
    if not 0 <= a.seed < 2**32:
        p.error(f"--seed must lie in 0..{2**32 - 1} (the key takes a 32-bit seed), got {a.seed}")
    for opt in ("only", "keys", "algorithms", "scenarios", "readings"):
        # An empty list (an unset shell variable, say) would select everything: hours of work.
        if getattr(a, opt) is not None and not [s for s in getattr(a, opt).split(",") if s]:
            p.error(f"--{opt}: empty list; leave the flag out to select all")
    a.only = [s for s in (a.only or "").split(",") if s] or None
    bad = [s for s in (a.only or []) if s not in tables_spec()]
    if bad:
        p.error(f"--only: unknown table {bad[0]!r}; valid: {', '.join(tables_spec())}")
    a.keys = [s for s in (a.keys or "").split(",") if s] or None
    cands = configurations(a.only, [r for r in READINGS])
    for opt, valid in (("algorithms", {c["algorithm"] for c in cands}),
                       ("scenarios", {c["scenario"] for c in cands})):
        val = [s for s in (getattr(a, opt) or "").split(",") if s] or None
        bad = [s for s in (val or []) if s not in valid]
        if bad:
            p.error(f"--{opt}: {bad[0]!r} is not in the selected tables; valid: "
                    f"{', '.join(sorted(valid))}")
        setattr(a, opt, val)
    a.readings = [s for s in a.readings.split(",") if s]
    bad = [s for s in a.readings if s not in READINGS]
    if bad or not a.readings:
        p.error(f"--readings: unknown reading {bad[0] if bad else ''!r}; valid: {', '.join(READINGS)}")
    known = {c["key"] for c in configurations(a.only, a.readings)}
    bad = [k for k in (a.keys or []) if k not in known]
    if bad:
        p.error(f"--keys: {bad[0]!r} is not a configuration of the selected tables and readings")
    if not selected(a):
        # Run, it would rewrite OUT's tables and report with no rows.
        p.error("the selection (--only, --readings, --keys, --algorithms, --scenarios) matches "
                "no configuration")
    why = _out_problem(a.out) or ("" if a.force else _out_taken(a))
    if why:
        p.error(f"--out: {why}")
    return a


def _budget(s: dict) -> tuple:
    """``(runs, generations, pop_size, seed)`` of a configuration's or a provenance's record."""
    return (s.get("runs"), s.get("generations"), s.get("pop_size"), s.get("seed"))


def _asked(a: argparse.Namespace) -> tuple:
    """The budget and seed the flags ask for, as :func:`_budget` gives a record's."""
    return (a.runs, a.generations, a.pop_size, a.seed)


def _other_budgets(a: argparse.Namespace) -> list[tuple]:
    """The ``(runs, generations, pop_size, seed)`` of each configuration in ``OUT/runs/``
    made with another budget or seed than ``a``'s."""
    runs_dir = os.path.join(a.out, "runs")
    other = []
    for name in sorted(os.listdir(runs_dir)) if os.path.isdir(runs_dir) else []:
        if name.endswith(".json") and not name.startswith("."):
            try:
                with open(os.path.join(runs_dir, name)) as fh:
                    b = _budget(json.load(fh))
            except (OSError, ValueError, AttributeError):
                continue
            if b != _asked(a):
                other.append(b)
    return other


def _out_taken(a: argparse.Namespace) -> str:
    """Why writing into ``a.out`` needs ``--force`` (``""`` if it does not): it holds
    configurations of another budget or seed (the default ``--out`` is the committed full
    run), or it is a folder of other files."""
    out = a.out
    if not os.path.isdir(out) or not os.listdir(out):
        return ""
    runs_dir = os.path.join(out, "runs")
    other = _other_budgets(a)
    if other:
        r, g, n, sd = other[0]
        return (f"{out!r} holds {len(other)} configurations of another budget or seed (e.g. {r} "
                f"runs x {g} generations, population {n}, seed {sd}); give another --out, or "
                "--force to replace them")
    if not os.path.isdir(runs_dir) and not os.path.exists(os.path.join(out, "provenance.json")):
        return (f"{out!r} holds other files and no reproduction (no runs/, no provenance.json); "
                "give a new or empty folder, or --force to write there")
    return ""


def selected(a: argparse.Namespace) -> list[dict]:
    """The configurations the parsed flags select, in table order."""
    return [c for c in configurations(a.only, a.readings)
            if (a.keys is None or c["key"] in a.keys)
            and (a.algorithms is None or c["algorithm"] in a.algorithms)
            and (a.scenarios is None or c["scenario"] in a.scenarios)]


def _out_problem(out: str) -> str:
    """Why ``out`` cannot be the output folder (``""`` if it can): it is empty, a file, below
    a file, or in a folder nothing can be written to (tried with a temporary file, which
    leaves nothing: permission bits do not bind root, an immutable folder does)."""
    if not out:
        return "empty path"
    if os.path.exists(out) and not os.path.isdir(out):
        return f"{out!r} is a file, not a folder"
    probe = os.path.abspath(out)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe):
        return f"{probe!r} is a file, so {out!r} cannot be made below it"
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as e:
        return f"cannot write in {probe!r} ({e.strerror or e})"
    return ""


#: XLA flags of every process of a reproduction (the main one and the workers alike, so that
#: the numbers do not depend on ``--jobs``): one thread per process. Measured on the 2-core
#: machine under load: single-threaded 0.25 s per generation of 30 runs vs 0.38 s with XLA's
#: thread pool, and two single-threaded workers 1.2x the throughput of one.
#: Every word here must be a ``--flag``: XLA reads ``$XLA_FLAGS`` only up to the first word
#: that is not one, so the fast-compile flags after a bare word would go unread. They are also
#: put ahead of any flags the caller set, for the same reason.
XLA_FLAGS = "--xla_cpu_multi_thread_eigen=false"
#: ``--fast-compile auto`` switches XLA's backend optimisation level to 0 up to this many
#: run-generations per configuration. Measured on ANSGA-III-PPS, 30 runs: compile 9.6 s
#: against 18.3 s, run 0.82 s against 0.18 s per generation.
FAST_COMPILE_MAX = 2000
FAST_COMPILE_FLAG = "--xla_backend_optimization_level=0"
#: With level 0, the CPU backend's older elementwise emitters instead of its fusion emitters
#: roughly halve the compile again. They must emit one LLVM module: split into parts, as XLA
#: does by default, their level-0 code made NSGA-III diverge (docs/testing.md, "Optimisation
#: levels"). The values then differ from plain level 0's by a float32 step at most. The same
#: set as the test suite's (``tests/xla_flags.py``; a test keeps the two equal).
FAST_COMPILE_FLAGS = (FAST_COMPILE_FLAG, "--xla_cpu_use_fusion_emitters=false",
                      "--xla_cpu_parallel_codegen_split_count=1")


def _earlier_sweep(args: argparse.Namespace) -> dict | None:
    """The record of the invocation that ran the configurations a ``--resume`` only reused:
    the earlier provenance's, if it is of this budget and seed (a run killed before it wrote
    its own leaves another invocation's there), else ``None`` (unknown)."""
    try:
        with open(os.path.join(args.out, "provenance.json")) as fh:
            prev = json.load(fh)
        if _budget(prev) != _asked(args):
            return None
        return prev.get("sweep") or {k: prev.get(k) for k in (
            "command", "started", "wall_time_s", "git_commit", "git_uncommitted_changes",
            "jobs", "xla_flags", "load_average_start", "load_average_end")}
    except (OSError, ValueError, AttributeError):
        return None


def _memory_problem(cfgs: list[dict], args: argparse.Namespace) -> str:
    """The one-line reason the sizes do not fit in memory for some selected scenario (``""``
    if they fit), checked before anything is written or a worker starts."""
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.api import InputError, check_memory

    for cfg in {(c["scenario"], c["model"], c["reading"]): c for c in cfgs}.values():
        scen = _scenario(cfg)
        try:
            check_memory(args.runs, args.pop_size, args.generations, UAVProblem(scen).n_var, scen)
        except InputError as e:
            flag = {"runs": "--runs", "pop_size": "--pop-size", "generations": "--generations"}
            return f"{flag.get(e.field, e.field)}: {e.what} ({cfg['scenario']}, {cfg['model']} model)"
    return ""


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    if "jax" in sys.modules:
        print("warning: jax already imported; XLA flags not applied", file=sys.stderr)
    old = os.environ.get("XLA_FLAGS", "")
    flags = XLA_FLAGS
    if args.fast_compile == "on" or (args.fast_compile == "auto"
                                     and args.runs * args.generations <= FAST_COMPILE_MAX):
        flags += " " + " ".join(FAST_COMPILE_FLAGS)
    missing = [f for f in flags.split() if f not in old.split()]
    if missing:
        os.environ["XLA_FLAGS"] = " ".join([*missing, *old.split()])
    t0 = time.perf_counter()
    started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    load0 = os.getloadavg()
    cfgs = selected(args)
    why = _memory_problem(cfgs, args)
    if why:
        print(f"error: {why}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    if args.keep_order and args.keys:
        cfgs.sort(key=lambda c: args.keys.index(c["key"]))
    print(f"{len(cfgs)} configurations, {args.runs} runs x {args.generations} generations each, "
          f"{args.jobs} worker(s)", flush=True)
    want_fig9 = not args.no_figures and any(c["key"] == FIG9_KEY for c in cfgs)
    n_reused = sum(1 for c in cfgs if args.resume and _load_done(
        c, args.out, args.runs, args.generations, args.pop_size, args.seed) is not None)
    replaced = bool(_other_budgets(args))
    if args.resume:  # what a killed write left: never read, but nothing else would remove it
        for tmp in glob.glob(os.path.join(glob.escape(args.out), "runs", ".tmp-*")):
            os.remove(tmp)
    try:
        summaries, fig9 = run_all(cfgs, args, want_fig9)
    except KeyboardInterrupt:
        n_done = sum(_load_done(c, args.out, args.runs, args.generations, args.pop_size,
                                args.seed) is not None for c in cfgs)
        print(f"interrupted: {n_done} of {len(cfgs)} configurations done; the same command "
              "with --resume continues", file=sys.stderr)
        return 130
    summaries = {c["key"]: summaries[c["key"]] for c in cfgs}

    from uavjax.provenance import (
        atomic_write_bytes,
        atomic_write_json,
        git_commit,
        machine,
        versions,
    )

    sweep = _earlier_sweep(args) if n_reused == len(cfgs) else None

    prov = {
        "command": "python scripts/reproduce.py " + " ".join(shlex.quote(a) for a in (
            sys.argv[1:] if argv is None else argv)),
        "seed": args.seed, "runs": args.runs, "generations": args.generations,
        "pop_size": args.pop_size, "jobs": args.jobs, "out": args.out,
        "git_commit": git_commit(), "versions": {**versions(), "scipy": _scipy_version()},
        "git_uncommitted_changes": _git_dirty(), "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "machine": {**machine(), "python_build": platform.python_implementation()},
        "started": started, "load_average_start": [round(x, 2) for x in load0],
        "configurations_reused": n_reused, "sweep": sweep,
        "configuration_commits": sorted({s.get("git_commit") or "?" for s in summaries.values()}),
    }
    rows = build_rows(summaries, args.only, args.readings)

    files: list[str] = []
    if args.force and replaced:
        # The figures of the budget just replaced would stand beside the new tables.
        shutil.rmtree(os.path.join(args.out, "figures"), ignore_errors=True)
    if not args.no_figures:
        k9 = FIG9_KEY
        if k9 in summaries and fig9 is None:
            t9 = time.perf_counter()
            fig9 = _figure9_job(summaries[k9], args.out)
            print(f"figure 9 replay: {time.perf_counter() - t9:.1f} s, matches the sweep: "
                  f"{fig9['replay_matches_sweep']}", flush=True)
        t_fig = time.perf_counter()
        files = make_figures(summaries, args.out, args.readings, fig9, jobs=args.jobs)
        print(f"{len(files)} figures in {time.perf_counter() - t_fig:.1f} s", flush=True)
    prov["wall_time_s"] = round(time.perf_counter() - t0, 1)
    prov["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    atomic_write_bytes(os.path.join(args.out, "tables.md"), tables_markdown(rows, prov).encode())
    atomic_write_bytes(os.path.join(args.out, "tables.csv"), tables_csv(rows).encode())
    atomic_write_bytes(os.path.join(args.out, "REPORT.md"),
                       make_report(rows, summaries, prov, fig9, files).encode())
    atomic_write_json(os.path.join(args.out, "provenance.json"), prov)
    print(f"wrote {args.out}/ (tables.md, tables.csv, REPORT.md, figures/) in "
          f"{prov['wall_time_s']:.0f} s", flush=True)
    return 0


def _git_dirty() -> bool | None:
    """Whether the package or the scripts differ from the commit (so the commit alone does not
    name the code that ran)."""
    import subprocess

    try:
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        p = subprocess.run(["git", "status", "--porcelain", "--", "uavjax", "scripts"], cwd=root,
                           capture_output=True, text=True, timeout=10)
        return bool(p.stdout.strip()) if p.returncode == 0 else None
    except Exception:  # noqa: BLE001 - provenance only
        return None


def _scipy_version() -> str:
    import scipy

    return scipy.__version__


if __name__ == "__main__":
    sys.exit(main())
