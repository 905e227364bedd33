"""The generational algorithms converge on standard benchmarks.

Each limit is twice the median IGD of pymoo 0.6's NSGA-II or NSGA-III (the nearest pymoo has
to A-NSGA-III) on the same budget (population 40, 100 generations, 10 seeds), measured by
``scripts/thresholds.py``; ``results/thresholds/thresholds.md`` lists it beside our numbers
and what no progress scores (ZDT1 about 1.9, CONSTR 0.46, against limits of 0.023 and 0.10).
We ask the median over 4 runs to stay below it. On CONSTR, random search on the whole budget
also passes (0.049): there the test tells an optimiser from no progress, not a weak one from
a good one.
"""

import numpy as np
import pytest
from helpers import convergence_limit

from uavjax import metrics
from uavjax.engine import benchmarks, registry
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
# The generic PPS composition on the unconstrained ZDT1 (epsilon stays 0, push never ends
# early): it must behave as A-NSGA-III. On CONSTR its push stage spends 60 % of this tiny
# 100-generation budget on the unconstrained front, so pymoo's NSGA-III is no fair bar there.
CASES.append(("zdt1", "ansga3-pps-generic"))


@pytest.mark.parametrize("problem_name,alg_name", CASES)
def test_converges_like_pymoo(problem_name, alg_name):
    igd, res = _median_igd(problem_name, alg_name)
    assert igd < convergence_limit(f"test_algorithms::{problem_name}-{alg_name}"), igd
    # every run ends with a fully feasible population on these easy problems
    assert (res.cv <= 0).all()
