"""An initial population that knows the map (beyond the paper).

The paper draws every initial member uniformly in the box. Where the no-fly zones block the
straight line from start to end, seeding replaces the first ``k`` members (:data:`SHARE` of
the population, at least one) with geometric paths: the shortest
routes around the no-fly zones in distinct homotopy classes (passing zone chains on different
sides, :func:`uavjax.routes.fitted_routes`), resampled to ``N_w`` waypoints, flown
``h_min + margin`` above the highest ground under each segment. The rest of the population
is the paper's uniform sample, drawn with the same key, so with ``init="paper"`` (no seeds)
the population is exactly the paper's. The evolutionary search still optimises f1 and f2
from there; seeds only give it feasible starting points, which matter on maps whose zones
wall off the straight line.

Seeds are computed once per map in NumPy and travel as data of the compiled loop
(:class:`~uavjax.algorithms.uav.UAVProblem` ``seeds``), so maps of the same structure (zone
count after padding, peak count, ``N_w``, ``k``) share one compiled program.
"""

from __future__ import annotations

import numpy as np

from uavjax import routes
from uavjax.scenarios import Scenario

__all__ = ["SHARE", "MARGINS", "INITS", "seed_count", "seed_paths", "seeded"]

#: Share of the population that is seeded.
SHARE = 0.08
#: Altitude margins above ``h_min`` of the seeds: every route at the first margin, then every
#: route at the next, until ``k`` seeds are made (the low ones score better on f2, the higher
#: ones leave room for the mutation to move waypoints without hitting the ground).
MARGINS = (0.1, 0.3, 0.6)
#: Values of ``init``: ``"seeded"`` (planning default) or ``"paper"`` (uniform in the box).
INITS = ("seeded", "paper")


def seed_count(pop_size: int, share: float = SHARE) -> int:
    """Number of seeded members of a population of ``pop_size``: ``round(share * N)``, at
    least 1 and at most half the population."""
    return int(min(max(1, round(share * pop_size)), pop_size // 2))


def seed_paths(scenario: Scenario, k: int, margins: tuple[float, ...] = MARGINS) -> np.ndarray:
    """``(k, N_w, 3)`` seed paths (float32), or ``(0, N_w, 3)`` when no route exists or
    when the straight line from start to end is clear of every (inflated) zone.

    A clear straight line needs no teaching, and seeding it does harm: on scenario1 (no
    zones) eight copies of the straight line pulled every run to f1 = 1.001 with a mean
    clearance of about 0.69, against about 0.57 at f1 = 1.004 from the paper's sample
    (3 runs x 300 generations each, HV 0.627 against 0.632).

    Routes first by length at the lowest margin, then at higher margins; when there are
    fewer than ``k`` such paths they are repeated in that order (a fixed ``k`` keeps the
    compiled shapes fixed).
    """
    n_w = scenario.n_waypoints
    none = np.zeros((0, n_w, 3), np.float32)
    start = np.asarray(scenario.start, np.float64)[:2]
    end = np.asarray(scenario.end, np.float64)[:2]
    shortest = routes.fitted_routes(scenario, 1)
    if not shortest or shortest[0].length <= np.linalg.norm(end - start) * (1 + 1e-9):
        return none  # no route, or the straight line is clear: nothing to teach
    paths = routes.geometric_paths(scenario, k, margins=tuple(margins))[:k]
    if not paths:
        return none
    idx = np.arange(k) % len(paths)
    return np.stack([paths[i] for i in idx]).astype(np.float32)


def seeded(problem, pop_size: int, share: float = SHARE):
    """The UAV problem ``problem`` with seeds for a population of ``pop_size`` (``problem``
    itself when no route exists, or when it already carries seeds)."""
    from uavjax.algorithms.uav import UAVProblem

    if not isinstance(problem, UAVProblem):
        raise TypeError(f"seeding needs a UAV problem, got {type(problem).__name__}")
    if problem.seeds is not None:
        return problem
    paths = seed_paths(problem.original_scenario, seed_count(pop_size, share))
    if paths.shape[0] == 0:
        return problem
    return problem.with_seeds(paths)
