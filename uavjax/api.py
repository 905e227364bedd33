"""``uavjax.optimize``: one call for a generic problem or a UAV scenario."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavjax.engine import registry
from uavjax.engine.core import Problem
from uavjax.engine.runner import Result, run_algorithm


def with_model(scenario, constraint_model: str | None = None, literal_g3: bool | None = None):
    """``scenario`` with another constraint model (``"paper"`` / ``"safe"``) or g3 reading."""
    import dataclasses

    if constraint_model is not None and constraint_model not in ("paper", "safe"):
        raise ValueError(f"constraint model must be 'paper' or 'safe', got {constraint_model!r}")
    changes = {}
    if constraint_model is not None:
        changes["constraint_model"] = constraint_model
    if literal_g3 is not None:
        changes["literal_g3"] = bool(literal_g3)
    return dataclasses.replace(scenario, **changes) if changes else scenario


def as_problem(problem: Any, constraint_model: str | None = None) -> Problem:
    """A :class:`Problem` from a Problem, a scenario pytree, a scenario name or a TOML path."""
    if isinstance(problem, Problem):
        return problem
    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem

    if isinstance(problem, str):
        if problem.endswith(".toml"):
            scen = scenarios.load(problem)
            if constraint_model is not None:
                scen = with_model(scen, constraint_model)
        else:
            scen = scenarios.get(problem, constraint_model=constraint_model or "paper")
        return UAVProblem(scen)
    if isinstance(problem, scenarios.Scenario):
        if constraint_model is not None:
            problem = with_model(problem, constraint_model)
        return UAVProblem(problem)
    raise TypeError(
        f"optimize needs a Problem, a Scenario, a scenario name or a .toml path, got {type(problem).__name__}"
    )


def with_init(problem: Problem, init: str, pop_size: int) -> Problem:
    """``problem`` with the initial population ``init`` (``"seeded"`` or ``"paper"``) for a
    population of ``pop_size``; a generic (non-UAV) problem is returned as it is."""
    from uavjax.algorithms import seeding
    from uavjax.algorithms.uav import UAVProblem

    if init not in seeding.INITS:
        raise ValueError(f"init must be one of {', '.join(seeding.INITS)}, got {init!r}")
    if not isinstance(problem, UAVProblem):
        return problem
    if init == "seeded":
        return seeding.seeded(problem, pop_size)
    return problem if problem.seeds is None else problem.with_seeds(None)


def optimize(
    problem: Any,
    algorithm: str | None = None,
    pop_size: int = 100,
    generations: int = 500,
    runs: int = 30,
    seed: int = 0,
    *,
    hv_ref: Any = "auto",
    progress: Callable[[int, int], None] | None = None,
    chunk: int | None = None,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    constraint_model: str | None = None,
    keys: Any = None,
    init: str = "seeded",
    **options: Any,
) -> Result:
    """Run ``runs`` independent runs of ``algorithm`` on ``problem``, vmapped, in one compile.

    Args:
      problem: a :class:`Problem`, or a UAV scenario (a name such as ``"scenario3"``, a
        ``.toml`` path or a :class:`~uavjax.scenarios.Scenario`), for which the UAV problem
        with the paper's variation is built.
      algorithm: registered name (``uavjax.algorithms_list()``); default ``"ansga3-pps"`` for
        a scenario and ``"nsga3"`` for a generic problem.
      pop_size, generations, runs, seed: sizes and base seed (run ``i`` uses
        ``fold_in(PRNGKey(seed), i)``).
      hv_ref: reference point of the per-generation HV record; ``"auto"`` = (3.5, 3.5) for a
        scenario and none for a generic problem; ``None`` = no HV record.
      progress: ``progress(done, total)`` called every generation from the compiled loop.
      chunk, checkpoint_dir, resume: advance in chunks, checkpoint after each, resume.
      constraint_model: ``"paper"`` or ``"safe"`` for a scenario (overrides the scenario's).
      keys: explicit per-run keys ``(runs, 2)``, e.g. a slice of
        ``uavjax.engine.runner.run_keys(seed, total)`` when hosts split one sweep.
      init: initial population of a scenario: ``"seeded"`` (default: a few members from
        geometric routes around the zones, :mod:`uavjax.algorithms.seeding`, the rest as the
        paper draws them) or ``"paper"`` (uniform in the box, Shen et al.). A generic
        problem has no map: both give the uniform sample.
      **options: algorithm options (e.g. ``F``, ``local_rate``, ``tc_ratio``).
    """
    prob = as_problem(problem, constraint_model)
    from uavjax.algorithms.uav import HV_REF, UAVProblem

    is_uav = isinstance(prob, UAVProblem)
    if algorithm is None:
        algorithm = "ansga3-pps" if is_uav else "nsga3"
    for label, value, low in (("runs", runs, 1), ("pop_size", pop_size, 4), ("generations", generations, 1)):
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise ValueError(f"{label} must be an integer >= {low}, got {value!r}")
    if hv_ref == "auto":
        hv_ref = HV_REF if is_uav else None
    prob = with_init(prob, init, pop_size)
    alg = registry.build(algorithm, prob, pop_size, generations, **options)
    settings = {"problem": prob.name, "pop_size": pop_size, "options": options}
    if is_uav:
        scen = prob.scenario
        settings.update(constraint_model=scen.constraint_model, literal_g3=scen.literal_g3,
                        init=init, seeds=0 if prob.seeds is None else int(prob.seeds.shape[0]))
    return run_algorithm(alg, generations, runs, seed, keys=keys, hv_ref=hv_ref, progress=progress,
                         chunk=chunk, checkpoint_dir=checkpoint_dir, resume=resume,
                         settings=settings, problem=prob)
