"""What a sweep of runs found: per-run HV, fronts, knees, their certificates, the time to the
first feasible member, the statistics table, and the one path handed to the user.

The path handed to the user (shown, plotted, exported) is the knee (Formula 21) among the
*certified* members of the final front of the run with the median HV: a path that the exact
check :func:`uavjax.problem.certify` rejects is never chosen unless the user forces it.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np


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


@functools.lru_cache(maxsize=1)
def _knees():
    import jax

    from uavjax import metrics

    return jax.jit(jax.vmap(metrics.knee))


def first_feasible(history: dict, seconds_per_generation: float) -> dict[str, list]:
    """Per run: the first generation (1-based, generations completed) whose population held
    a feasible member, and the sweep's wall time to it, ``None`` for runs that never did.

    The runs of a sweep advance together and every generation has the same shapes, so the
    wall time to generation ``g`` is taken as ``g`` times the sweep's mean time per
    generation (``seconds_per_generation``); compile time is not included.
    """
    ratio = history.get("feasible_ratio")
    if ratio is None:
        return {"generation": [], "wall_s": []}
    ratio = np.asarray(ratio)
    gens, walls = [], []
    for row in ratio.reshape(ratio.shape[0], -1) > 0:
        idx = np.flatnonzero(row)
        g = int(idx[0]) + 1 if idx.size else None
        gens.append(g)
        walls.append(None if g is None else float(g * seconds_per_generation))
    return {"generation": gens, "wall_s": walls}


def analyse(result, problem, seconds_per_generation: float | None = None) -> dict[str, Any]:
    """Per-run HV, feasibility, knee member and certificates of a sweep's final populations.

    Keys: ``hv``, ``feasible`` (the run's final front holds a feasible member),
    ``front_mask`` (feasible first front), ``knee_index`` / ``knee_objectives`` /
    ``knee_paths`` / ``knee_certified`` (the front's knee), ``certified_mask`` (front members
    that pass ``certify``), ``front_certified`` (the run's front holds one),
    ``certified_knee_index`` (the knee among them, -1 without), ``median_run`` (by HV),
    ``front_certified_share``, ``certificate`` (of the knees), ``certificate_all`` (of every
    member), ``first_feasible`` (see :func:`first_feasible`).
    """
    import jax.numpy as jnp

    from uavjax import problem as uav_problem
    from uavjax.algorithms.uav import hv_ref

    f = jnp.asarray(result.objectives)
    ref = jnp.asarray(hv_ref(problem.scenario), jnp.float32)
    hv, front_mask, knee_idx = _front_stats()(f, jnp.asarray(result.cv), ref)
    hv = np.asarray(hv, np.float64)
    front_mask = np.asarray(front_mask)
    knee_idx = np.asarray(knee_idx)
    runs = result.decisions.shape[0]
    feasible = front_mask.any(axis=1)
    at_knee = (np.arange(runs), knee_idx)
    all_paths = np.asarray(problem.to_paths(result.decisions))
    # One exact check of every final member; the knees' certificates are read out of it.
    cert_all = uav_problem.certify(jnp.asarray(all_paths), problem.scenario)
    per_member = {k: v for k, v in cert_all._asdict().items()
                  if isinstance(v, np.ndarray) and v.shape[:2] == front_mask.shape}
    cert = cert_all._replace(**{k: v[at_knee] for k, v in per_member.items()})
    certified_mask = np.asarray(cert_all.certified) & front_mask
    front_certified = certified_mask.any(axis=1)
    cknee = np.asarray(_knees()(f, jnp.asarray(certified_mask)))
    cknee = np.where(front_certified, cknee, -1)
    order = np.argsort(hv, kind="stable")
    n_front = int(front_mask.sum())
    if seconds_per_generation is None:
        seconds_per_generation = result.run_time / max(result.settings.get("generations", 1), 1)
    return {
        "hv": hv,
        "feasible": feasible,
        "knee_index": knee_idx,
        "knee_objectives": result.objectives[at_knee],
        "knee_paths": all_paths[at_knee],
        "knee_certified": np.asarray(cert.certified) & feasible,
        "median_run": int(order[(runs - 1) // 2]) if runs else 0,
        "front_mask": front_mask,
        "certified_mask": certified_mask,
        "front_certified": front_certified,
        "certified_knee_index": cknee,
        "front_certified_share": float(certified_mask.sum() / n_front) if n_front else 0.0,
        "certificate": cert,
        "certificate_all": cert_all,
        "all_paths": all_paths,
        "first_feasible": first_feasible(result.history, seconds_per_generation),
        "seconds_per_generation": float(seconds_per_generation),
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


def _spread(values: list, unit: str, digits: int) -> str:
    got = [v for v in values if v is not None]
    if not got:
        return "never"
    med = float(np.median(got))
    txt = f"median {med:.{digits}f}{unit} (range {min(got):.{digits}f}-{max(got):.{digits}f}{unit})"
    missing = len(values) - len(got)
    return txt + (f", {missing} run{'s' if missing != 1 else ''} never" if missing else "")


def format_table(name: str, algorithm: str, runs: int, info: dict, result, model: str = "safe") -> str:
    """The statistics table the CLI prints (one line per quantity)."""
    stats = hv_stats(info["hv"], info["feasible"])
    m = info["median_run"]
    feasible_means = ("certified by construction" if model == "safe"
                      else "by the paper's sampled model, not certified")
    ff = info["first_feasible"]
    lines = [
        f"{name} / {algorithm}: {runs} run{'' if runs == 1 else 's'} x {result.settings['generations']} generations, "
        f"population {result.settings['pop_size']}, {model!r} constraint model",
        f"  runs ended feasible       {int(info['feasible'].sum())}/{runs}  (feasible: {feasible_means})",
        f"  runs with certified path  {int(info['front_certified'].sum())}/{runs}  (final front holds a member that certify accepts)",
        f"  knee paths certified      {int(info['knee_certified'].sum())}/{runs}  (the front's knee itself is certified)",
        f"  HV best / mean / worst    {_fmt(stats['best'])} / {_fmt(stats['mean'])} / {_fmt(stats['worst'])}",
        f"  HV std                    {_fmt(stats['std'])}",
        f"  first feasible generation {_spread(ff['generation'], '', 0)}",
        f"  first feasible wall time  {_spread(ff['wall_s'], ' s', 2)}  (generation x mean generation time)",
    ]
    ck = int(info["certified_knee_index"][m])
    if ck >= 0:
        kf = result.objectives[m, ck]
        lines.append(f"  certified knee, median run f1 = {kf[0]:.4f}, f2 = {kf[1]:.4f}  (run {m}, member {ck})")
    elif info["feasible"][m]:
        lines.append(f"  certified knee, median run none: no member of run {m}'s front passes certify")
    else:
        lines.append(f"  certified knee, median run none: run {m} ended with no feasible member")
    lines += [
        f"  compile time              {result.compile_time:.1f} s",
        f"  run time                  {result.run_time:.1f} s"
        f"  ({1e3 * info['seconds_per_generation'] / runs:.3f} ms per run-generation)",
    ]
    return "\n".join(lines)


class ChoiceError(ValueError):
    """The requested member cannot be handed out (out of range, or none is certified)."""


def choose_path(info: dict, result, problem, pick: str | int = "knee", force: bool = False):
    """The path to show and export, and a note of where it came from.

    The candidates are the certified members of the median-HV run's final front, ordered by
    f1; ``pick`` is ``"knee"`` (their knee) or an index into them. With ``force`` and no
    certified member, the candidates are the whole feasible front (knee: the front's knee).
    Returns ``(path, note)``, or ``(None, note)`` when there is no candidate; raises
    :class:`ChoiceError` for an index past the candidates.
    """
    m = info["median_run"]
    certified = bool(info["front_certified"][m])
    mask = info["certified_mask"][m] if certified else (info["front_mask"][m] if force else None)
    note = {"run": m, "pick": pick, "certified": certified}
    if mask is None or not mask.any():
        return None, dict(note, member=None)
    if pick == "knee":
        member = int(info["certified_knee_index"][m] if certified else info["knee_index"][m])
    else:
        members = np.flatnonzero(mask)
        members = members[np.argsort(result.objectives[m, members, 0], kind="stable")]
        if not 0 <= int(pick) < members.size:
            what = ("certified " if certified else "") + ("member" if members.size == 1 else "members")
            raise ChoiceError(f"{pick}: the median-HV run's front has {members.size} {what} "
                              f"(0..{members.size - 1})")
        member = int(members[int(pick)])
    return np.asarray(info["all_paths"][m, member]), dict(note, member=member)
