"""The generational algorithms converge on standard benchmarks.

Each limit is twice the median IGD of pymoo 0.6's NSGA-II or NSGA-III (the nearest pymoo has
to A-NSGA-III) on the same budget (population 40, 100 generations, 10 seeds), measured by
``scripts/thresholds.py``; ``results/thresholds/thresholds.md`` lists it beside our numbers
and what no progress scores (ZDT1 about 1.9, CONSTR 0.46, against limits of 0.023 and 0.10).
We ask the median over 4 runs to stay below it. On CONSTR, random search on the whole budget
also passes (0.049): there the test tells an optimiser from no progress, not a weak one from
a good one.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from helpers import convergence_limit

import uavjax
from uavjax import metrics
from uavjax.engine import benchmarks, registry
from uavjax.engine.core import Problem
from uavjax.engine.runner import run_algorithm

PROBLEMS = {
    "zdt1": (lambda: benchmarks.zdt1(10), benchmarks.zdt1_front),
    "constr": (benchmarks.constr, benchmarks.constr_front),
}


def _median_igd(problem_name, alg_name):
    make, front = PROBLEMS[problem_name]
    alg = registry.build(alg_name, make(), 40, 100)
    res = run_algorithm(alg, 100, runs=4, seed=0)
    ref = front()
    igds = []
    for r in range(4):
        feas = res.cv[r] <= 0
        igds.append(float(metrics.igd(res.objectives[r], ref, mask=feas)) if feas.any() else np.inf)
    return float(np.median(igds)), res


CASES = [(p, a) for p in ("zdt1", "constr") for a in ("nsga2", "nsga3", "ansga3")]
# The generic PPS composition is not run here: on the unconstrained ZDT1 it selects as
# A-NSGA-III does (scripts/thresholds.py measured the same IGD, run for run), and its push and
# pull stages are tested below on a problem built to switch.


@pytest.mark.parametrize("problem_name,alg_name", CASES)
def test_converges_like_pymoo(problem_name, alg_name):
    igd, res = _median_igd(problem_name, alg_name)
    assert igd < convergence_limit(f"test_algorithms::{problem_name}-{alg_name}"), igd
    # every run ends with a fully feasible population on these easy problems
    assert (res.cv <= 0).all()


def _switching_problem():
    """Two objectives whose unconstrained front (x1 = 0, f1 + f2 = 3) is found in a few
    generations, so the ideal and nadir points settle and the push stage ends early; the
    constraint x0 >= 0.5 cuts that front in half, so the population the push stage leaves
    behind is part infeasible and the pull stage has work to do."""

    def evaluate(x):
        return jnp.stack([1.0 + x[0] + x[1], 2.0 - x[0] + x[1]]), jnp.stack([0.5 - x[0]])

    return Problem(evaluate, np.zeros(2), np.ones(2), name="switch")


def test_generic_pps_switches_from_push_to_pull():
    gens, tau, tc = 40, 0.1, 24  # T_c = 0.6 x 40
    # alpha > 1: the feasible share is always below it, so every pull generation shrinks
    # epsilon by (1 - tau) (the other branch, the ramp, needs a feasible share >= alpha, which
    # depends on the random stream; a fixed branch makes the check exact).
    res = uavjax.optimize(_switching_problem(), "ansga3-pps-generic", pop_size=12, generations=gens,
                          runs=2, seed=0, l=5, delta=0.05, tau=tau, tc_ratio=0.6, alpha=1.01)
    push, eps, fr = (res.history[k] for k in ("push", "epsilon", "feasible_ratio"))
    for r in range(2):
        switch = int(np.argmin(push[r]))  # index of the first pull-stage generation
        # push for at least l generations (the change rate needs them), ended before T_c
        assert push[r, :switch].all() and not push[r, switch:].any()
        assert 5 <= switch < tc - 1, switch
        # the push stage ignores the constraint: it leaves infeasible members behind
        assert fr[r, switch - 1] < 1.0
        # epsilon: 0 in push; at the switch positive; then (1 - tau) times the last each
        # generation, never rising; 0 from T_c
        assert (eps[r, :switch] == 0).all() and eps[r, switch] > 0
        pull = eps[r, switch:tc - 1]
        assert (np.diff(pull) <= 1e-7).all()
        ratios = pull[1:] / pull[:-1]
        assert np.isclose(ratios, 1 - tau, rtol=1e-4).all() and ratios.size >= 3
        assert (eps[r, tc - 1:] == 0).all()
    # and the pull stage pulls: every member ends feasible
    assert (res.cv <= 0).all()
