"""``python -m uavjax.run SCENARIO``: independent optimisation runs, a statistics table, and the
certified knee path drawn and exported.

Exit status: 0 on success; 2 on bad input (one line on stderr, no traceback); 130 when
interrupted (the sweep's last checkpoint stays in ``OUT.partial``; continue with
``--resume OUT``).

Every argument, the scenario and the output folder are checked before the first write and
before anything is compiled. A run writes into ``OUT.partial`` beside ``OUT`` and renames it
into place when everything is written: a failed command leaves ``OUT`` as it was, and a
finished folder never mixes files of two runs.
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
import time
from typing import Any

import numpy as np

from uavjax.run_folder import FolderError, RunFolder, open_resume, recorded_scenario

EXIT_USAGE = 2
#: The longest error line printed (a quoted value inside it is cut before that).
_MAX_LINE = 400
#: Generations between the progress bar's updates, made by the host between compiled calls:
#: a bar called from inside the loop would keep the sweep out of the persistent compilation
#: cache, and every run would compile it afresh.
REPORT_EVERY = 10
#: Flags that define the sweep: on ``--resume`` they are refused when they differ from the
#: saved run (the checkpoint belongs to those settings).
SWEEP_FLAGS = ("scenario", "algorithm", "runs", "generations", "pop_size", "seed", "literal_g3",
               "local_rate", "cpu_devices")
_MODEL_FLAGS = ("model", "paper_model", "safe")
#: Flags that only change what is done with the finished sweep: on ``--resume`` they apply.
RESUME_FLAGS = ("export", "pick", "force", "polish", "no_plot", "quiet", "chunk", "html")
_FLAG = {"runs": "--runs", "pop_size": "--pop-size", "generations": "--generations",
         "seed": "--seed", "chunk": "--chunk", "model": "--model", "scenario": "SCENARIO",
         "algorithm": "--algorithm", "literal_g3": "--literal-g3", "local_rate": "--local-rate",
         "cpu_devices": "--cpu-devices",
         "export": "--export", "pick": "--pick", "force": "--force", "polish": "--polish",
         "no_plot": "--no-plot", "quiet": "--quiet", "html": "--html"}


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse that reports a bad argument in one line (its usage block is for --help)."""

    def error(self, message: str):
        raise UsageError(f"{message} (see --help)")


def _cut(text: str, limit: int = 60) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {_cut(repr(text))}") from None


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {_cut(repr(text))}") from None


_RESUME_HELP = (
    "continue the interrupted run whose output folder is DIR (its checkpoint is in DIR.partial). "
    "With --resume, the flags that define the sweep (SCENARIO, --algorithm, --runs, "
    "--generations, --pop-size, --seed, --model, --literal-g3, --local-rate, --cpu-devices) are "
    "refused if they differ from the saved run's; --export, --pick, --force, --polish, --html, --no-plot, "
    "--quiet and --chunk apply to the resumed run. A scenario file changed since the run started is refused.")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m uavjax.run",
        description="Plan gliding-UAV paths with ANSGA-III-PPS (Shen et al. 2021) and its peers. "
                    "The path shown and exported is the knee among the certified members of the "
                    "median-HV run's final front.",
        epilog="Exit status: 0 done; 2 bad input (one line on stderr, nothing written); 130 "
               "interrupted (the checkpoint stays in OUT.partial: continue with --resume OUT).",
    )
    p.add_argument("scenario", nargs="?", help="built-in name (scenario1|2|3) or a .toml file")
    p.add_argument("--list", action="store_true", help="list scenarios and algorithms, then exit")
    p.add_argument("--algorithm", default="ansga3-pps")
    p.add_argument("--runs", type=_int, default=30, help="independent runs (default 30)")
    p.add_argument("--generations", type=_int, default=500, help="per run (default 500)")
    p.add_argument("--pop-size", type=_int, default=100, help="population (default 100)")
    p.add_argument("--seed", type=_int, default=0, help="0..4294967295")
    p.add_argument("--out", default=None, help="output folder (default results/runs/<scenario>-<algorithm>-<seed>/); "
                   "replaced only by a complete run, and only if it is empty or a uavjax run folder")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from uavjax.algorithms.uav import LOCAL_RATE, TABLE3_LOCAL_RATE
    from uavjax.scenarios import CONSTRAINT_MODELS

    p.add_argument("--model", choices=CONSTRAINT_MODELS, default=None,
                   help="constraint model: 'safe' (the default; its feasible paths are certified by "
                        "construction) or 'paper' (Formulas 5-11 as published); a scenario file's "
                        "own constraint_model is used when this is not given")
    p.add_argument("--paper-model", action="store_true", help="same as --model paper")
    p.add_argument("--safe", action="store_true", help="same as --model safe")
    p.add_argument("--literal-g3", action="store_true", help="the printed Formula 9 (hypothesis test)")
    p.add_argument("--export", default=None, help="comma list of geojson,plan,waypoints")
    p.add_argument("--pick", default="knee",
                   help="which member to show and export: 'knee' or an index into the certified "
                        "members of the median-HV run's front, ordered by f1 (0 = lowest f1)")
    p.add_argument("--force", action="store_true",
                   help="with no certified member, use the feasible front instead, and export even "
                        "a path that certify rejects (each file then carries a warning)")
    p.add_argument("--polish", action="store_true", help="refine the chosen path with optax")
    p.add_argument("--paper-init", action="store_true",
                   help="the paper's initial population (uniform in the box), without the seeds "
                        "from geometric routes around the zones")
    p.add_argument("--html", action="store_true",
                   help="write an interactive 3-D view of the chosen path (needs the geo extra)")
    p.add_argument("--resume", default=None, metavar="DIR", help=_RESUME_HELP)
    p.add_argument("--chunk", type=_int, default=50, help="generations between checkpoints")
    p.add_argument("--local-rate", type=_float, default=None,
                   help=f"preference-point mutation draws per child / N_w (default {LOCAL_RATE}; "
                        f"Table 3: {TABLE3_LOCAL_RATE}; the DE ablations' crossover rate, default "
                        f"{TABLE3_LOCAL_RATE})")
    p.add_argument("--cpu-devices", type=_int, default=1, metavar="N",
                   help="when JAX runs on the CPU, split the runs over N CPU devices (default 1): "
                        "on several cores a large sweep runs faster, a tiny one slower. The runs "
                        "are the same search, but their bits depend on the runs per device, so a "
                        "seed reproduces its results only with the same value")
    return p


def _given(argv: list[str]) -> set[str]:
    """The destinations of the flags actually present in ``argv``."""
    p = build_parser()
    for action in p._actions:
        action.default = argparse.SUPPRESS
    return set(vars(p.parse_args(argv)))


def _model_of(args: argparse.Namespace) -> str | None:
    """The one constraint model the flags ask for (``None``: the scenario's default)."""
    asked = {v for v, on in ((args.model, args.model is not None), ("paper", args.paper_model),
                             ("safe", args.safe)) if on}
    if len(asked) > 1:
        raise UsageError("--model: conflicting constraint models asked for (--model, --safe and "
                         "--paper-model are one choice)")
    return asked.pop() if asked else None


def _check_flags(args: argparse.Namespace) -> list[str]:
    """Every argument that can be checked without the scenario; returns the export formats."""
    from uavjax import algorithms_list, api
    from uavjax.algorithms.uav import ALGORITHMS as UAV_ALGORITHMS

    if not args.scenario:
        raise UsageError("give a scenario (scenario1, scenario2, scenario3 or a .toml file); --list shows them")
    try:
        api.check_sizes(args.runs, args.pop_size, args.generations, args.seed, args.chunk)
    except api.InputError as e:
        raise UsageError(f"{_FLAG[e.field]}: {e.what}") from None
    if args.local_rate is not None and not 0 < args.local_rate <= 5:
        raise UsageError(f"--local-rate: must be in (0, 5], got {args.local_rate:g}")
    if not 1 <= args.cpu_devices <= args.runs:
        raise UsageError(f"--cpu-devices: must lie in 1..{args.runs} (--runs: each device takes a "
                         f"share of the runs), got {args.cpu_devices}")
    # The UAV compositions are the ones with the paper's mutation rate (the DE ablations take
    # it as their crossover rate); the generic algorithms have no such option.
    if args.local_rate is not None and args.algorithm not in UAV_ALGORITHMS:
        raise UsageError(f"--local-rate applies to the paper's mutation, not to {_cut(repr(args.algorithm))}")
    if args.pick != "knee":
        try:
            k = int(args.pick)
        except ValueError:
            raise UsageError(f"--pick: must be 'knee' or an integer, got {_cut(repr(args.pick))}") from None
        if not 0 <= k < args.pop_size:
            raise UsageError(f"--pick: must lie in 0..{args.pop_size - 1} (a front has at most --pop-size members), got {k}")
    from uavjax.export import FORMATS

    # any case, each once, in the order given (as uavjax.export.export reads them)
    formats = list(dict.fromkeys(s.strip().lower() for s in (args.export or "").split(",") if s.strip()))
    bad = [s for s in formats if s not in FORMATS]
    if bad or (args.export is not None and not formats):
        raise UsageError(f"--export: unknown format {_cut(repr(bad[0] if bad else args.export))}; valid: {', '.join(FORMATS)}")
    if args.html:  # checked before any work: a missing package must not cost a finished run
        from uavjax.geo import GeoError, require

        try:
            require("plotly", "--html")
        except GeoError as e:
            raise UsageError(str(e)) from None
    if args.algorithm not in algorithms_list():
        raise UsageError(f"--algorithm: unknown algorithm {_cut(repr(args.algorithm))}; valid: {', '.join(algorithms_list())}")
    return formats


def _load_scenario(name: str, model: str | None, literal_g3: bool):
    """The scenario to plan on: built-ins under the safe model unless ``model`` says
    otherwise, files under their own ``constraint_model`` unless ``model`` is given."""
    from uavjax import scenarios
    from uavjax.api import with_model

    try:
        if scenarios.is_file_name(name):
            scen = scenarios.load(name)
        else:
            scen = scenarios.get(name, constraint_model="safe")
        return scenarios.check(with_model(scen, model, True if literal_g3 else None))
    except (ValueError, OSError) as e:
        raise UsageError(str(e)) from None


def _check_memory(args, scen) -> None:
    from uavjax import api

    try:
        api.check_memory(args.runs, args.pop_size, args.generations, scen.n_var, scen)
    except api.InputError as e:
        flag = _FLAG.get(e.field, e.field)
        raise UsageError(f"{flag}: {e.what}") from None


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        return _main(argv)
    except (UsageError, FolderError) as e:
        line = " ".join(str(e).split())
        print(f"error: {_cut(line, _MAX_LINE)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt as e:
        where = e.args[0] if e.args and isinstance(e.args[0], RunFolder) else None
        if where is not None and where.has_checkpoint():
            print(f"interrupted: the last checkpoint is in {where.partial}; continue with "
                  f"--resume {where.out}", file=sys.stderr)
        elif where is not None and not where.created:
            # A resumed run whose checkpoint was deleted: its folder is the user's, and
            # --resume starts that sweep again from generation 0.
            print(f"interrupted before the first checkpoint; --resume {where.out} starts the sweep "
                  "again from generation 0", file=sys.stderr)
        else:
            # Nothing worth keeping was made: remove OUT.partial, or the next plain run would
            # be refused for an "interrupted run" that this message says does not exist.
            if where is not None:
                where.discard_unless_resumable()
            print("interrupted before the first checkpoint; nothing to resume", file=sys.stderr)
        return 130


def _list() -> int:
    from uavjax import scenarios
    from uavjax.engine import registry

    print("scenarios: " + ", ".join(scenarios.names()))
    print("algorithms:")
    for k, v in registry.describe().items():
        print(f"  {k:18s} {v}")
    return 0


def _plan(argv: list[str]) -> tuple[argparse.Namespace, RunFolder, dict | None]:
    """Parse and resolve the command: a fresh run's folder, or the saved run to resume with
    the flags that apply to it."""
    args = build_parser().parse_args(argv)
    if args.list:
        extra = [a for a in argv if a != "--list"]
        if extra:  # "--list scenario3" lists everything: say the rest is not read
            raise UsageError(f"--list: takes nothing else, got {_cut(' '.join(extra), 60)}")
        return args, None, None
    # An empty --out (an unset shell variable) must not fall back to the default folder.
    if args.out is not None and not args.out.strip():
        raise UsageError(f"--out: must name a folder, got {args.out!r}")
    if args.resume is None:
        return args, None, None
    given = _given(argv) - {"resume"}
    folder, saved = open_resume(args.resume)
    try:
        resumed = build_parser().parse_args(saved["argv"])
    except UsageError as e:
        raise UsageError(f"{folder.partial}/settings.json: argv: {e}") from None
    for key in sorted(given & set(SWEEP_FLAGS)):
        if key == "scenario":
            raise UsageError(f"--resume {folder.out}: give no SCENARIO; the run's own ({_cut(saved['scenario'], 80)}) is resumed")
        # Compared as the sweep uses them: a run saved without --local-rate ran at its
        # algorithm's default, and repeating that value changes nothing.
        if _effective(key, args) != _effective(key, resumed):
            raise UsageError(f"--resume {folder.out}: {_FLAG[key]} {_cut(str(getattr(args, key)))} differs from the "
                             f"saved run's {_cut(str(getattr(resumed, key)))}; the sweep's settings cannot change "
                             f"(only {', '.join(_FLAG[k] for k in RESUME_FLAGS)} may)")
    if "out" in given and os.path.abspath(args.out) != folder.out:
        raise UsageError(f"--resume {folder.out}: --out cannot move a resumed run")
    if given & set(_MODEL_FLAGS):
        # The model the sweep ran under (its scenario's default where no flag chose one), so
        # that naming that model again is accepted.
        sweep = saved.get("sweep")
        ran = (sweep.get("constraint_model") if isinstance(sweep, dict) else None) or _model_of(resumed)
        if _model_of(args) != ran:
            raise UsageError(f"--resume {folder.out}: the constraint model cannot change on resume "
                             f"(the run uses {ran!r}, asked for {_model_of(args)!r})")
    for key in given & set(RESUME_FLAGS):
        setattr(resumed, key, getattr(args, key))
    resumed.scenario = saved["scenario"]
    resumed.resume = folder.out
    return resumed, folder, saved


def _effective(key: str, args: argparse.Namespace) -> Any:
    """The value of sweep flag ``key`` that the sweep runs with: ``--local-rate``'s default
    (``None``) read as the rate the algorithm then takes."""
    value = getattr(args, key)
    if key == "local_rate" and value is None:
        from uavjax.algorithms.uav import default_local_rate

        return default_local_rate(args.algorithm)
    return value


def _main(argv: list[str]) -> int:
    args, folder, saved = _plan(argv)
    if args.list:
        return _list()
    model = _model_of(args)
    formats = _check_flags(args)
    _use_cpu_devices(args.cpu_devices)
    scen = _load_scenario(args.scenario, model, args.literal_g3)
    _check_memory(args, scen)
    from uavjax.api import data_fingerprint

    fingerprint = data_fingerprint(scen)
    if folder is None:
        label = os.path.splitext(os.path.basename(args.scenario))[0]
        out = args.out or os.path.join("results", "runs", f"{label}-{args.algorithm}-{args.seed}")
        other = None if args.out else recorded_scenario(out)
        if other is not None and other != _scenario_ref(args.scenario):
            # The default folder is named by the file's name only: a.toml elsewhere, or a
            # built-in of that name, would silently replace another map's finished run.
            raise UsageError(f"--out: the default folder {out!r} holds the run of another scenario "
                             f"({_cut(other, 80)}); give --out to keep both, or delete that folder")
        folder = RunFolder.for_new_run(out)
        folder.start({"argv": argv, "out": folder.out, "cwd": os.getcwd(),
                      "scenario": _scenario_ref(args.scenario),
                      "scenario_fingerprint": fingerprint,
                      "sweep": dict({k: getattr(args, k) for k in SWEEP_FLAGS if k != "scenario"},
                                    constraint_model=scen.constraint_model)})
        args.argv = argv
    else:
        if saved.get("scenario_fingerprint") != fingerprint:
            raise UsageError(f"--resume {folder.out}: the scenario {_cut(saved['scenario'], 80)} has changed since "
                             f"the run started (data fingerprint {fingerprint}, saved {saved.get('scenario_fingerprint')}); "
                             "start a new run")
        args.argv = saved["argv"]
        args.resumed_with = argv  # the flags that made the outputs, recorded beside the sweep's
    try:
        return _run(args, scen, folder, formats, argv)
    except KeyboardInterrupt:
        raise KeyboardInterrupt(folder) from None
    except BaseException:
        folder.discard_unless_resumable()
        raise
    finally:
        folder.release()


def _use_cpu_devices(n: int) -> None:
    """Ask JAX for ``n`` CPU devices (checked by :func:`_check_flags`), over which the runner
    then shards the runs. JAX takes the number only before its backends start; a program that
    ran JAX before calling :func:`main` must have asked for them itself."""
    if n == 1:  # the default: JAX's own choice (one, unless XLA_FLAGS forces more)
        return
    import jax

    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:
        have = len(jax.devices("cpu"))
        if have != n:
            raise UsageError(f"--cpu-devices: JAX is already running with {have} CPU device(s) in "
                             f"this process, so it cannot use {n}; set "
                             f"jax.config.update('jax_num_cpu_devices', {n}) before any JAX "
                             "work, or run the command on its own") from None


def _scenario_ref(name: str) -> str:
    """A built-in's name, or a file's absolute path (so a resume works from anywhere)."""
    from uavjax.scenarios import is_file_name

    return os.path.abspath(name) if is_file_name(name) else name


def _run(args, scen, folder: RunFolder, formats: list[str], argv: list[str]) -> int:
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.api import optimize
    from uavjax.provenance import enable_compilation_cache

    enable_compilation_cache()
    label = os.path.splitext(os.path.basename(args.scenario))[0]
    problem = UAVProblem(scen)
    bar = Progress(f"{label}/{args.algorithm}", enabled=not args.quiet)
    t_wall = time.perf_counter()
    t0 = folder.checkpoint_generation() if args.resume else 0
    extra = {} if args.local_rate is None else {"local_rate": args.local_rate}
    try:
        result = optimize(problem, args.algorithm, pop_size=args.pop_size,
                          generations=args.generations, runs=args.runs, seed=args.seed,
                          progress=bar if not args.quiet else None, report_every=REPORT_EVERY,
                          chunk=args.chunk,
                          checkpoint_dir=folder.partial, resume=t0 > 0,
                          init="paper" if args.paper_init else "seeded", **extra)
    except (FileNotFoundError, ValueError) as e:
        if args.resume:  # a checkpoint of other settings
            raise UsageError(f"--resume {folder.out}: {e}") from None
        raise
    from uavjax import analysis

    info = analysis.analyse(result, problem, result.run_time / max(args.generations - t0, 1))
    print(analysis.format_table(label, args.algorithm, args.runs, info, result, scen.constraint_model))
    chosen, note = _choose(args, result, info, problem)
    polish_report = _polish(args, scen, chosen) if chosen is not None else None
    if polish_report is not None and polish_report["accepted"]:
        chosen = np.asarray(polish_report.pop("path"))
        # The record describes the path handed out: the polished one.
        if isinstance(note, dict) and "certified" in note:
            note = {**note, "certified": polish_report["after_certified"], "polished": True}
    elif polish_report is not None:
        polish_report.pop("path")
    if chosen is not None and isinstance(note, dict):
        # the path drawn and exported, in the scenario's frame: with --polish it is no member
        # of populations.npz, and without --export it was written nowhere
        note = {**note, "path": np.asarray(chosen, np.float64).tolist()}
    summary = _summary(args, label, scen, result, info, note, polish_report, t_wall)
    _write_results(folder, result, info)
    if formats:
        summary["exported"] = _export(args, scen, folder, label, chosen, formats,
                                      bool(info["feasible"][info["median_run"]]))
    from uavjax.provenance import atomic_write_json

    atomic_write_json(os.path.join(folder.partial, "summary.json"), summary)
    if not args.no_plot:
        _plots(folder.partial, scen, result, info, chosen)
    if args.html and chosen is not None:
        print("  view: " + os.path.join(folder.out, os.path.basename(
            _html(folder.partial, f"{label}-{args.algorithm}", scen, result, info, chosen, note))))
    folder.finish()
    print(f"  wrote {folder.out}/")
    return 0


def _choose(args, result, info, problem):
    """The path handed out, and the one line that says why there is none."""
    from uavjax.analysis import ChoiceError, choose_path

    pick = args.pick if args.pick == "knee" else int(args.pick)
    try:
        chosen, note = choose_path(info, result, problem, pick, args.force)
    except ChoiceError as e:
        raise UsageError(f"--pick {e}") from None
    m = info["median_run"]
    if not info["front_certified"][m]:
        why = ("ended with no feasible member" if not info["feasible"][m]
               else "has a feasible front, but no member of it passes certify")
        tail = ("; --force uses its uncertified knee" if info["feasible"][m] and not args.force else "")
        print(f"  NOT CERTIFIED: the median-HV run (run {m}) {why}; no certified path to show or export{tail}")
        others = [int(i) for i in np.flatnonzero(info["front_certified"]) if i != m]
        if others:  # say so: the map is not unsolvable, the median run just did not get there
            n_runs = len(info["front_certified"])
            print(f"  (runs {', '.join(map(str, others[:8]))}{' ...' if len(others) > 8 else ''} of "
                  f"{n_runs} hold a certified path; the median-HV run is the one handed out"
                  f"{', the lower of the middle two' if n_runs % 2 == 0 else ''}: more generations "
                  "or runs make it likelier to be one of them)")
        if chosen is not None:
            print(f"  --force: showing run {m}'s uncertified {'knee' if pick == 'knee' else f'member {pick}'} "
                  f"({_reasons(info['certificate_all'], (m, note['member']))})")
    return chosen, note


def _reasons(cert, index) -> str:
    r = cert.reasons(index)
    return "; ".join(r) if r else "no reason recorded"


def _polish(args, scen, chosen) -> dict | None:
    if not args.polish:
        return None
    from uavjax.polish import polish

    pr = polish(chosen, scen)
    print(f"  polish: f1 {pr.before_objectives[0]:.4f} -> {pr.after_objectives[0]:.4f}, "
          f"f2 {pr.before_objectives[1]:.4f} -> {pr.after_objectives[1]:.4f}, "
          f"cv {float(pr.before_cv):.4g} -> {float(pr.after_cv):.4g}: "
          f"{'kept' if pr.accepted else 'rejected, original path kept'} "
          f"({'' if (pr.after_certified if pr.accepted else pr.before_certified) else 'NOT '}certified)")
    return {
        "accepted": bool(pr.accepted),
        "before_certified": bool(pr.before_certified),
        "after_certified": bool(pr.after_certified),
        "before": {"objectives": np.asarray(pr.before_objectives).tolist(), "cv": float(pr.before_cv)},
        "after": {"objectives": np.asarray(pr.after_objectives).tolist(), "cv": float(pr.after_cv)},
        "path": np.asarray(pr.path),
    }


def _summary(args, label, scen, result, info, note, polish_report, t_wall) -> dict[str, Any]:
    from uavjax.analysis import hv_stats
    from uavjax.provenance import git_commit, machine, versions

    return {
        "command": "python -m uavjax.run " + shlex.join(args.argv),  # pasteable into a shell
        **({"resumed_with": "python -m uavjax.run " + shlex.join(args.resumed_with)}
           if getattr(args, "resumed_with", None) else {}),
        "scenario": label,
        "constraint_model": scen.constraint_model,
        "feasible_means": ("certified by construction" if scen.constraint_model == "safe"
                           else "feasible under the paper's sampled model (not certified)"),
        "literal_g3": scen.literal_g3,
        "algorithm": args.algorithm,
        "settings": result.settings,
        "versions": versions(),
        "machine": machine(),
        "git_commit": git_commit(),
        "per_run": {
            "hv": info["hv"].tolist(),
            "feasible": info["feasible"].tolist(),
            "front_certified": info["front_certified"].tolist(),
            "knee_objectives": info["knee_objectives"].tolist(),
            "knee_certified": info["knee_certified"].tolist(),
            "certified_knee_index": info["certified_knee_index"].tolist(),
            "first_feasible_generation": info["first_feasible"]["generation"],
            "first_feasible_wall_s": info["first_feasible"]["wall_s"],
        },
        "hv_stats": hv_stats(info["hv"], info["feasible"]),
        "feasible_runs": int(info["feasible"].sum()),
        "certified_runs": int(info["front_certified"].sum()),
        "certified_knees": int(info["knee_certified"].sum()),
        "front_certified_share": info["front_certified_share"],
        "median_run": info["median_run"],
        "chosen": note,
        "polish": polish_report,
        "timings": {"compile_s": result.compile_time, "run_s": result.run_time,
                    "wall_s": time.perf_counter() - t_wall},
    }


def _write_results(folder: RunFolder, result, info) -> None:
    from uavjax.provenance import atomic_write_npz

    atomic_write_npz(os.path.join(folder.partial, "populations.npz"), decisions=result.decisions,
                     objectives=result.objectives, constraints=result.constraints, cv=result.cv,
                     knee_index=info["knee_index"], hv=info["hv"],
                     certified_knee_index=info["certified_knee_index"],
                     **{f"history_{k}": v for k, v in result.history.items()})


def _export(args, scen, folder: RunFolder, label: str, chosen, formats: list[str], feasible: bool) -> list[str]:
    if chosen is None:
        hint = ("--force exports the uncertified knee" if feasible
                else "the run has no feasible member, so not even --force has a path to export")
        raise UsageError(f"--export: no certified path in the median-HV run (see the NOT CERTIFIED line); "
                         f"nothing written ({hint})")
    from uavjax import export as uav_export

    try:
        files = uav_export.export(chosen, scen, folder.partial, formats=tuple(formats), force=args.force,
                                  stem=f"{label}-{args.algorithm}")
    except uav_export.ExportRefused as e:
        raise UsageError(f"--export: {e}; nothing written") from None
    except ValueError as e:  # a geo package missing, or a place PROJ cannot convert
        raise UsageError(f"--export: {e}") from None
    names = [os.path.join(folder.out, os.path.basename(f)) for f in files]
    print("  exported: " + ", ".join(names))
    _, placement = uav_export._origin_of(scen, None)
    if placement:  # the files say so, but QGroundControl and Mission Planner do not show it
        print("  WARNING: " + placement.replace("this file", "these files"), file=sys.stderr)
    return names


def _html(out, stem, scen, result, info, chosen, note) -> str:
    """The interactive view of the chosen path and the median run's front."""
    from uavjax import view3d
    from uavjax.geo import GeoError

    m = info["median_run"]
    members = np.flatnonzero(info["front_mask"][m])
    k = None
    if note and note.get("member") in members:
        k = int(np.flatnonzero(members == note["member"])[0])
    try:
        return view3d.write_html(os.path.join(out, f"{stem}.html"), scen, chosen,
                                 objectives=result.objectives[m, members], chosen=k)
    except GeoError as e:
        raise UsageError(f"--html: {e}") from None


def _plots(out, scen, result, info, chosen) -> None:
    from uavjax import plot

    if chosen is not None:
        plot.save(plot.plot_top(scen, chosen), os.path.join(out, "knee_top.png"))
        plot.save(plot.plot_side(scen, chosen), os.path.join(out, "knee_side.png"))
        plot.save(plot.plot_clearance(scen, chosen), os.path.join(out, "knee_clearance.png"))
        plot.save(plot.plot_3d(scen, chosen), os.path.join(out, "knee_3d.png"))
    m = info["median_run"]
    knee = np.where(info["certified_knee_index"] >= 0, info["certified_knee_index"], info["knee_index"])
    knee = np.where(np.asarray(info["feasible"], bool), knee, -1)  # a run with no feasible member has no knee
    plot.save(plot.plot_front(result.objectives, np.asarray(result.cv) <= 0, knee_index=knee,
                              front=info["front_mask"], units=scen.units),
              os.path.join(out, "fronts.png"))
    if result.history:
        marks = info["first_feasible"]["generation"]
        plot.save(plot.plot_convergence(result.history, first_feasible=marks,
                                        title=f"convergence over {len(marks)} run{'s' if len(marks) != 1 else ''}"
                                              f" (median-HV run: {m})"),
                  os.path.join(out, "convergence.png"))


class Progress:
    """A one-line progress bar on stderr, redrawn at most every 0.2 s."""

    def __init__(self, label: str, enabled: bool = True) -> None:
        self.label = label
        self.enabled = enabled
        self.first: tuple[float, int] | None = None
        self.last = 0.0

    def __call__(self, done: int, total: int) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.first is None:  # the rate counts from the first generation, not the compile
            self.first = (now, done)
        tty = sys.stderr.isatty()
        if done < total and now - self.last < (0.2 if tty else 10.0):
            return
        self.last = now
        width = 30
        fill = int(width * done / max(total, 1))
        rate = (done - self.first[1]) / max(now - self.first[0], 1e-9)
        # On a terminal the bar redraws in place; in a log, one line every 10 s.
        sys.stderr.write(f"{chr(13) if tty else ''}{self.label} [{'#' * fill}{'.' * (width - fill)}]"
                         f" {done}/{total} gen  {rate:6.1f} gen/s")
        if done >= total or not tty:
            sys.stderr.write("\n")
        sys.stderr.flush()


if __name__ == "__main__":
    sys.exit(main())
