"""``python -m uavjax.run SCENARIO``: independent optimisation runs, a statistics table, the knee
path drawn and exported.

Exit status: 0 on success, 2 on bad input (a one-line message, no traceback), 130 when
interrupted (the checkpoint of the last finished chunk stays in the output folder; continue
with ``--resume DIR``).
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import sys
import tempfile
import time
from typing import Any

import numpy as np

EXIT_USAGE = 2


class UsageError(Exception):
    """Bad input from the user: printed as one line, exit status 2."""


def _enable_compilation_cache() -> None:
    import jax

    cache = os.environ.get("UAVJAX_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "uavjax", "xla"))
    try:
        os.makedirs(cache, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except Exception:  # noqa: BLE001 - the cache is an optimisation only
        pass


def atomic_write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def atomic_write_json(path: str, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, default=_json_default) + "\n").encode())


def atomic_write_npz(path: str, **arrays: np.ndarray) -> None:
    import io

    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


def _json_default(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def versions() -> dict[str, str]:
    import jax
    import jaxlib
    import matplotlib
    import optax

    import uavjax

    return {
        "uavjax": uavjax.__version__,
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "optax": optax.__version__,
        "matplotlib": matplotlib.__version__,
    }


def machine() -> dict[str, Any]:
    import jax

    return {
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "devices": [str(d) for d in jax.devices()],
    }


def git_commit() -> str | None:
    import subprocess

    try:
        here = os.path.dirname(os.path.abspath(__file__))
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None
    except Exception:  # noqa: BLE001
        return None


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


@functools.lru_cache(maxsize=1)
def _front_stats():
    """Per run: PlatEMO HV, the feasible first front, its knee (one jitted function, built
    once per process so that repeated analyses reuse its compiled code)."""
    import jax

    from uavjax import metrics
    from uavjax.engine import sorting

    def one(fr, cvr, ref):
        hv = metrics.platemo_hv(fr, cvr, ref)
        ranks = sorting.nd_rank(fr, cvr)
        mask = (ranks == 0) & (cvr <= 0)
        return hv, mask, metrics.knee(fr, mask)

    return jax.jit(jax.vmap(one, in_axes=(0, 0, None)))


def analyse(result, problem) -> dict[str, Any]:
    """Per-run HV, feasibility, knee member and its certification."""
    import jax.numpy as jnp

    from uavjax import problem as uav_problem
    from uavjax.algorithms.uav import HV_REF

    f = jnp.asarray(result.objectives)
    cv = jnp.asarray(result.cv)
    ref = jnp.asarray(HV_REF, jnp.float32)
    hv, front_mask, knee_idx = _front_stats()(f, cv, ref)
    hv = np.asarray(hv, np.float64)
    front_mask = np.asarray(front_mask)
    knee_idx = np.asarray(knee_idx)
    runs = result.decisions.shape[0]
    feasible = front_mask.any(axis=1)
    at_knee = (np.arange(runs), knee_idx)
    all_paths = np.asarray(problem.to_paths(result.decisions))
    knee_paths = all_paths[at_knee]
    # One exact check of every final member; the knees' certificates are read out of it.
    cert_all = uav_problem.certify(jnp.asarray(all_paths), problem.scenario)
    cert = cert_all._replace(**{k: np.asarray(getattr(cert_all, k))[at_knee]
                                for k in cert_all._fields if k not in ("limits", "method")})
    certified = np.asarray(cert.certified) & feasible
    knee_f = result.objectives[at_knee]
    order = np.argsort(hv, kind="stable")
    median_run = int(order[(runs - 1) // 2]) if runs else 0
    certified_all = np.asarray(cert_all.certified)
    n_front = int(front_mask.sum())
    return {
        "hv": hv,
        "feasible": feasible,
        "knee_index": knee_idx,
        "knee_objectives": knee_f,
        "knee_paths": knee_paths,
        "knee_certified": certified,
        "median_run": median_run,
        "front_mask": front_mask,
        "front_certified_share": float((certified_all & front_mask).sum() / n_front) if n_front else 0.0,
        "certificate": cert,
    }


def hv_stats(hv: np.ndarray, feasible: np.ndarray) -> dict[str, Any]:
    """Best / mean / worst / std over the runs that ended feasible (N/A when none did)."""
    ok = hv[feasible]
    if ok.size == 0:
        return {"best": None, "mean": None, "worst": None, "std": None}
    return {"best": float(ok.max()), "mean": float(ok.mean()), "worst": float(ok.min()),
            "std": float(ok.std(ddof=1)) if ok.size > 1 else 0.0}


def _fmt(v: float | None) -> str:
    return "N/A" if v is None else f"{v:.4f}"


def format_table(name: str, algorithm: str, runs: int, info: dict, result) -> str:
    stats = hv_stats(info["hv"], info["feasible"])
    m = info["median_run"]
    kf = info["knee_objectives"][m]
    lines = [
        f"{name} / {algorithm}: {runs} runs x {result.settings['generations']} generations, "
        f"population {result.settings['pop_size']}",
        f"  runs ended feasible       {int(info['feasible'].sum())}/{runs}",
        f"  HV best / mean / worst    {_fmt(stats['best'])} / {_fmt(stats['mean'])} / {_fmt(stats['worst'])}",
        f"  HV std                    {_fmt(stats['std'])}",
    ]
    if info["feasible"][m]:
        lines.append(f"  knee of median-HV run     f1 = {kf[0]:.4f}, f2 = {kf[1]:.4f}  (run {m})")
    else:
        lines.append(f"  knee of median-HV run     none feasible (run {m})")
    lines += [
        f"  knee paths certified      {int(info['knee_certified'].sum())}/{runs}",
        f"  compile time              {result.compile_time:.1f} s",
        f"  run time                  {result.run_time:.1f} s"
        f"  ({1e3 * result.run_time / (runs * result.settings['generations']):.3f} ms per run-generation)",
    ]
    return "\n".join(lines)


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(
        prog="python -m uavjax.run",
        description="Plan gliding-UAV paths with ANSGA-III-PPS (Shen et al. 2021) and its peers.",
    )
    p.add_argument("scenario", nargs="?", help="built-in name (scenario1|2|3) or a .toml file")
    p.add_argument("--list", action="store_true", help="list scenarios and algorithms, then exit")
    p.add_argument("--algorithm", default="ansga3-pps")
    p.add_argument("--runs", type=int, default=30)
    p.add_argument("--generations", type=int, default=500)
    p.add_argument("--pop-size", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="output folder (default results/runs/<scenario>-<algorithm>-<seed>/)")
    p.add_argument("--no-plot", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--safe", action="store_true", help="use the safe constraint model")
    p.add_argument("--paper-model", action="store_true", help="use the paper's constraint model (for a .toml that defaults to safe)")
    p.add_argument("--literal-g3", action="store_true", help="the printed Formula 9 (hypothesis test)")
    p.add_argument("--export", default=None, help="comma list of geojson,plan,waypoints")
    p.add_argument("--pick", default="knee", help="which member to export: 'knee' or a front index (0 = lowest f1)")
    p.add_argument("--force", action="store_true", help="export even a path that certify rejects")
    p.add_argument("--polish", action="store_true", help="refine the chosen path with optax")
    p.add_argument("--paper-init", action="store_true",
                   help="the paper's initial population (uniform in the box), without the seeds from geometric routes")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue an interrupted sweep from DIR")
    p.add_argument("--chunk", type=int, default=50, help="generations between checkpoints")
    p.add_argument("--local-rate", type=float, default=None,
                   help="preference-point mutation draws per child / N_w (default 1.0; Table 3: 0.5)")
    return p.parse_args(argv)


def _load_scenario(args):
    from uavjax import scenarios
    from uavjax.api import with_model

    name = args.scenario
    model = "safe" if args.safe else ("paper" if args.paper_model else None)
    try:
        if name.endswith(".toml"):
            scen = scenarios.load(name)
        else:
            scen = scenarios.get(name)
        scen = with_model(scen, model, True if args.literal_g3 else None)
    except (ValueError, FileNotFoundError, OSError) as e:
        raise UsageError(str(e)) from None
    return scen


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except UsageError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("\ninterrupted: resume with --resume on the output folder", file=sys.stderr)
        return 130


def _main(argv: list[str] | None) -> int:
    args = _parse_args(argv)
    if args.list:
        from uavjax import algorithms_list, scenarios
        from uavjax.engine import registry

        print("scenarios: " + ", ".join(scenarios.names()))
        print("algorithms:")
        algorithms_list()  # registers the UAV compositions
        for k, v in registry.describe().items():
            print(f"  {k:18s} {v}")
        return 0
    if args.resume:
        prev = os.path.join(args.resume, "settings.json")
        if not os.path.exists(prev):
            raise UsageError(f"--resume {args.resume}: no settings.json there (not a uavjax run folder)")
        with open(prev) as fh:
            saved = json.load(fh)
        argv2 = saved["argv"]
        args = _parse_args(argv2)
        args.resume = saved["out"]
        args.out = saved["out"]
    if not args.scenario:
        raise UsageError("give a scenario (scenario1, scenario2, scenario3 or a .toml file); --list shows them")
    if args.runs < 1:
        raise UsageError(f"--runs must be >= 1, got {args.runs}")
    if args.pop_size < 4:
        raise UsageError(f"--pop-size must be >= 4, got {args.pop_size}")
    if args.generations < 1:
        raise UsageError(f"--generations must be >= 1, got {args.generations}")
    if args.chunk < 1:
        raise UsageError(f"--chunk must be >= 1, got {args.chunk}")
    if args.local_rate is not None and not 0 < args.local_rate <= 5:
        raise UsageError(f"--local-rate must be in (0, 5], got {args.local_rate}")
    formats = [s for s in (args.export or "").split(",") if s]
    bad = [s for s in formats if s not in ("geojson", "plan", "waypoints")]
    if bad:
        raise UsageError(f"--export: unknown format {bad[0]!r}; valid: geojson, plan, waypoints")
    from uavjax import algorithms_list

    if args.algorithm not in algorithms_list():
        raise UsageError(f"unknown algorithm {args.algorithm!r}; valid: {', '.join(algorithms_list())}")
    scen = _load_scenario(args)

    label = os.path.splitext(os.path.basename(args.scenario))[0]
    out = args.out or os.path.join("results", "runs", f"{label}-{args.algorithm}-{args.seed}")
    os.makedirs(out, exist_ok=True)
    if not args.resume:
        raw_argv = list(sys.argv[1:] if argv is None else argv)
        atomic_write_json(os.path.join(out, "settings.json"), {"argv": raw_argv, "out": out})

    _enable_compilation_cache()
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.api import optimize

    problem = UAVProblem(scen)
    bar = Progress(f"{label}/{args.algorithm}", enabled=not args.quiet)
    t_wall = time.perf_counter()
    extra = {} if args.local_rate is None else {"local_rate": args.local_rate}
    if extra and args.algorithm not in ("ansga3-pps", "ansga3-pm", "nsga2-pm", "ms-pm",
                                        "ansga3-pps-de", "ansga3-pps-knee"):
        raise UsageError(f"--local-rate applies to the paper's mutation, not to {args.algorithm!r}")
    try:
        result = optimize(problem, args.algorithm, pop_size=args.pop_size,
                          generations=args.generations, runs=args.runs, seed=args.seed,
                          progress=bar if not args.quiet else None, chunk=args.chunk,
                          checkpoint_dir=out, resume=bool(args.resume),
                          init="paper" if args.paper_init else "seeded", **extra)
    except (FileNotFoundError, ValueError) as e:
        if args.resume:  # nothing to resume, or a checkpoint of other settings
            raise UsageError(f"--resume {out}: {e}") from None
        raise
    info = analyse(result, problem)
    table = format_table(label, args.algorithm, args.runs, info, result)
    print(table)
    m = info["median_run"]
    if info["feasible"][m] and not info["knee_certified"][m]:
        reasons = _reasons(info["certificate"], m)
        print(f"  WARNING: the knee path of run {m} is feasible under the {scen.constraint_model!r} "
              f"model but NOT certified by the exact check ({reasons})"
              + ("; try --safe." if scen.constraint_model == "paper" else "."))

    chosen, chosen_note = _choose(args, result, info, m)
    polish_report = None
    if args.polish and chosen is not None:
        from uavjax.polish import polish

        pr = polish(chosen, scen)
        polish_report = {
            "accepted": bool(pr.accepted),
            "before": {"objectives": np.asarray(pr.before_objectives).tolist(), "cv": float(pr.before_cv)},
            "after": {"objectives": np.asarray(pr.after_objectives).tolist(), "cv": float(pr.after_cv)},
        }
        print(f"  polish: f1 {pr.before_objectives[0]:.4f} -> {pr.after_objectives[0]:.4f}, "
              f"f2 {pr.before_objectives[1]:.4f} -> {pr.after_objectives[1]:.4f}, "
              f"cv {float(pr.before_cv):.4g} -> {float(pr.after_cv):.4g}: "
              f"{'kept' if pr.accepted else 'rejected, original path kept'}")
        if pr.accepted:
            chosen = np.asarray(pr.path)

    summary = {
        "command": "python -m uavjax.run " + " ".join(sys.argv[1:] if argv is None else argv),
        "scenario": label,
        "constraint_model": scen.constraint_model,
        "literal_g3": scen.literal_g3,
        "algorithm": args.algorithm,
        "settings": result.settings,
        "versions": versions(),
        "machine": machine(),
        "git_commit": git_commit(),
        "per_run": {
            "hv": info["hv"].tolist(),
            "feasible": info["feasible"].tolist(),
            "knee_objectives": info["knee_objectives"].tolist(),
            "knee_certified": info["knee_certified"].tolist(),
        },
        "hv_stats": hv_stats(info["hv"], info["feasible"]),
        "feasible_runs": int(info["feasible"].sum()),
        "certified_knees": int(info["knee_certified"].sum()),
        "front_certified_share": info["front_certified_share"],
        "median_run": m,
        "chosen": chosen_note,
        "polish": polish_report,
        "timings": {"compile_s": result.compile_time, "run_s": result.run_time,
                    "wall_s": time.perf_counter() - t_wall},
    }
    atomic_write_npz(os.path.join(out, "populations.npz"), decisions=result.decisions,
                     objectives=result.objectives, constraints=result.constraints, cv=result.cv,
                     knee_index=info["knee_index"], hv=info["hv"],
                     **{f"history_{k}": v for k, v in result.history.items()})
    if formats:
        if chosen is None:
            raise UsageError("--export: no feasible path to export in the median-HV run")
        from uavjax import export as uav_export

        try:
            files = uav_export.export(chosen, scen, out, formats=tuple(formats), force=args.force,
                                      stem=f"{label}-{args.algorithm}")
        except uav_export.ExportRefused as e:
            atomic_write_json(os.path.join(out, "summary.json"), summary)
            raise UsageError(str(e)) from None
        summary["exported"] = files
        print("  exported: " + ", ".join(files))
    atomic_write_json(os.path.join(out, "summary.json"), summary)
    if not args.no_plot:
        _plots(out, scen, result, info, m, chosen)
    # The sweep is complete and written: its checkpoint has served.
    ckpt = os.path.join(out, "checkpoint.npz")
    if os.path.exists(ckpt):
        os.unlink(ckpt)
    print(f"  wrote {out}/")
    return 0


def _reasons(cert, i: int) -> str:
    r = cert.reasons(i)
    return "; ".join(r) if r else "no reason recorded"


def _choose(args, result, info, m):
    """The path to show and export: the knee of the median-HV run, or ``--pick`` on its front."""
    if not info["feasible"][m]:
        return None, None
    if args.pick == "knee":
        return info["knee_paths"][m], {"run": m, "member": int(info["knee_index"][m]), "pick": "knee"}
    try:
        k = int(args.pick)
    except ValueError:
        raise UsageError(f"--pick must be 'knee' or an integer, got {args.pick!r}") from None
    members = np.flatnonzero(info["front_mask"][m])
    members = members[np.argsort(result.objectives[m, members, 0])]
    if not 0 <= k < members.size:
        raise UsageError(f"--pick {k}: the median run's front has {members.size} members (0..{members.size - 1})")
    from uavjax.paths import to_path

    x = result.decisions[m, members[k]]
    return np.asarray(to_path(x, _scenario_of(args))), {"run": m, "member": int(members[k]), "pick": k}


def _scenario_of(args):
    return _load_scenario(args)


def _plots(out, scen, result, info, m, chosen) -> None:
    from uavjax import plot

    if chosen is not None:
        plot.save(plot.plot_top(scen, chosen), os.path.join(out, "knee_top.png"))
        plot.save(plot.plot_side(scen, chosen), os.path.join(out, "knee_side.png"))
        plot.save(plot.plot_clearance(scen, chosen), os.path.join(out, "knee_clearance.png"))
        plot.save(plot.plot_3d(scen, chosen), os.path.join(out, "knee_3d.png"))
    plot.save(plot.plot_front(result.objectives, info["front_mask"], knee_index=info["knee_index"]),
              os.path.join(out, "fronts.png"))
    if result.history:
        plot.save(plot.plot_convergence(result.history), os.path.join(out, "convergence.png"))


if __name__ == "__main__":
    sys.exit(main())
