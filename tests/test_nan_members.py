"""Members a user's problem cannot evaluate (NaN objectives or constraints): infeasible and the
worst of all in every algorithm, never kept as feasible, never in the ideal point or the
history.

The problem below is defined on [0, 1] but returns NaN for x > 0.5: the true front is
f = (x, 1 - x) for x in [0, 0.5]. Before, NaN members could not be ranked (every comparison
with NaN is false), so NSGA-II kept about half of its population at x > 0.5 with f2 = NaN and
cv = 0, and a NaN constraint counted as feasible in selection but not in ``Result.feasible``.
"""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax
from uavjax.engine import cmoea_ms, constraints, moead


def _nan_objective(x):
    return jnp.stack([x[0], jnp.where(x[0] > 0.5, jnp.nan, 1.0 - x[0])]), jnp.zeros(0)


def _nan_constraint(x):
    return jnp.stack([x[0], 1.0 - x[0]]), jnp.stack([jnp.where(x[0] > 0.5, jnp.nan, -1.0)])


def test_evaluate_marks_nan_members_infeasible_and_worst():
    for fn in (_nan_objective, _nan_constraint):
        p = uavjax.Problem(fn, [0.0], [1.0])
        pop = jax.jit(p.evaluate)(jnp.asarray([[0.2], [0.7]], jnp.float32))
        assert np.asarray(pop.cv).tolist() == [0.0, np.inf]


def test_the_algorithms_own_rules_rank_nan_last():
    # MOEA/D's Tchebycheff value, CMOEA-MS's normalised violation, PPS's feasibility.
    t = np.asarray(moead.tchebycheff(jnp.asarray([[0.1, jnp.nan], [0.2, 0.3]]), jnp.ones(2), jnp.zeros(2)))
    assert t[0] == np.inf and np.isfinite(t[1])
    cv = np.asarray(cmoea_ms.normalised_cv(jnp.asarray([[jnp.nan], [2.0], [1.0], [-1.0]])))
    np.testing.assert_array_equal(cv, [2.0, 1.0, 0.5, 0.0])  # NaN: twice the largest
    state = constraints.pps_init(2, constraints.PPSParams(generations=10))
    for push in (True, False):
        bad, _ = constraints.pps_feasibility(state._replace(push=jnp.asarray(push), epsilon=jnp.float32(1e30)),
                                             jnp.asarray([jnp.inf, 0.0]), jnp.zeros((2, 1)))
        assert np.asarray(bad).tolist() == [True, False]


def test_an_infinite_objective_is_a_member_it_cannot_evaluate():
    def inf_objective(x):
        return jnp.stack([x[0], jnp.where(x[0] > 0.5, jnp.inf, 1.0 - x[0])]), jnp.zeros(0)

    pop = uavjax.Problem(inf_objective, [0.0], [1.0]).evaluate(jnp.asarray([[0.2], [0.7]]))
    assert np.asarray(pop.cv).tolist() == [0.0, np.inf]


def test_cmoea_ms_normalises_over_finite_values():
    # One infinite violation made every column maximum infinite, so every finite violation
    # read as 0 (satisfied); now the maximum is the finite ones' and inf counts as NaN does.
    normalised_cv = jax.jit(cmoea_ms.normalised_cv)  # one program, not one per operation
    shift_density = jax.jit(cmoea_ms.shift_density)
    cv = np.asarray(normalised_cv(jnp.asarray([[jnp.inf], [2.0], [1.0], [-1.0]])))
    np.testing.assert_array_equal(cv, [2.0, 1.0, 0.5, 0.0])
    marked = normalised_cv(jnp.asarray([[0.0], [1.0]]), jnp.asarray([True, False]))
    np.testing.assert_array_equal(np.asarray(marked), [2.0, 1.0])
    # An infinite objective made every normalised objective NaN. Now the range is the finite
    # members', and the member beyond it (at 2) is no near neighbour of any: their densities
    # are what they are without it.
    f = jnp.asarray([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0], [0.3, 0.9]])
    d = np.asarray(shift_density(jnp.concatenate([f, jnp.asarray([[jnp.inf, 0.2]])])))
    assert np.all(np.isfinite(d))
    np.testing.assert_array_equal(d[:4], np.asarray(shift_density(f)))


def _undefined_half(bad_g=None, bad_f=None):
    """5-D ZDT1, feasible iff x0 + x1 >= 0.9; below x0 = 0.5 the constraint or the objectives
    are ``bad_g`` / ``bad_f``."""
    def ev(x):
        h = 1 + 9 * jnp.mean(x[1:])
        f = jnp.stack([x[0], h * (1 - jnp.sqrt(x[0] / h))])
        g = (0.9 - x[0] - x[1])[None]
        g = g if bad_g is None else jnp.where(x[0] < 0.5, bad_g, g)
        f = f if bad_f is None else jnp.where(x[0] < 0.5, bad_f, f)
        return f, g
    return uavjax.Problem(ev, [0.0] * 5, [1.0] * 5)


@pytest.mark.parametrize("algorithm, kw", [
    ("cmoea-ms", dict(bad_g=jnp.inf)),  # was 11 of 16 members cv = inf, 2 feasible
    ("cmoea-ms", dict(bad_f=jnp.inf)),  # was 5 of 16 with f = (inf, inf) kept, "feasible"
    ("pps", dict(bad_g=jnp.nan)),  # the push stage let NaN members replace: 14 of 16 kept
])
def test_members_it_cannot_evaluate_do_not_survive(algorithm, kw):
    r = uavjax.optimize(_undefined_half(**kw), algorithm=algorithm, pop_size=16, generations=15,
                        runs=1, seed=0)
    assert np.all(np.isfinite(r.cv)) and np.all(np.isfinite(r.objectives))
    if algorithm == "cmoea-ms":  # the constraint is easy: CMOEA-MS ends all feasible
        assert np.all(r.cv == 0.0)


@pytest.mark.parametrize("fn", [_nan_objective, _nan_constraint], ids=["objective", "constraint"])
def test_nsga2_drops_members_it_cannot_evaluate(fn):
    r = uavjax.optimize(uavjax.Problem(fn, [0.0], [1.0]), algorithm="nsga2", pop_size=16,
                        generations=15, runs=2, seed=0)
    assert np.all(r.decisions[..., 0] <= 0.5)
    assert np.all(np.isfinite(r.objectives)) and np.all(r.cv == 0.0)
    assert np.all(np.isfinite(r.history["ideal"])) and np.all(np.isfinite(r.history["nadir"]))


# ------------------------------------------------------------------ a generic problem's input


def _two_objectives(x):
    return jnp.stack([x[0], -x[0]]), jnp.zeros(0)


@pytest.mark.parametrize("lower, upper, needle", [
    ([-3e38], [3e38], "overflows float32"),  # each finite, the span not: every member was NaN
    (["a"], ["b"], "Problem lower: must be an array of numbers"),
    (None, None, "Problem lower: must be an array of numbers, got None"),  # was "shapes ()"
    ([0.0], None, "Problem upper: must be an array of numbers, got None"),
    ([0.0, 0.0], [1.0, 1e39], "Problem upper[1]: must be a finite float32 number, got 1e+39 (beyond"),
    ([np.inf], [1.0], "Problem lower[0]: must be a finite float32 number, got inf"),  # was unnamed
])
def test_problem_bounds_one_clear_line(lower, upper, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        uavjax.Problem(_two_objectives, lower, upper)


@pytest.mark.parametrize("fn, needle", [
    (lambda x: ([1.0, 2.0], jnp.zeros(0)), "must return f as an array, got list"),
    (lambda x: (jnp.stack([float(x[0]), 0.0]), jnp.zeros(0)), "must be traceable by JAX"),
    (lambda x: (jnp.stack([x[0] + 1j * x[0], 1.0 - x[0]]), jnp.zeros(0)), "real numbers, got dtype complex64"),
    (lambda x: ({}[0], jnp.zeros(0)), "decision vector of shape (1,): KeyError: 0"),  # no JAX hint
])
def test_problem_evaluate_one_clear_line(fn, needle):
    with pytest.raises(ValueError, match=re.escape(needle)) as e:
        uavjax.Problem(fn, [0.0], [1.0])
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("kw, needle", [
    (dict(hv_ref=[1.0, 2.0, 3.0]), "hv_ref: must be 2 finite numbers"),
    (dict(hv_ref=[np.nan, 10.0]), "hv_ref: must be 2 finite numbers"),
    (dict(hv_ref="foo"), "hv_ref: must be 2 finite numbers"),
    (dict(keys=np.zeros((2, 2), np.float32)), "keys: must be uint32 of shape (2, 2)"),
    # three rows for two runs: the message says which number to change
    (dict(keys=np.zeros((3, 2), np.uint32)), "got uint32 (3, 2); runs is 2: give runs = its number of rows"),
    (dict(keys=jax.random.split(jax.random.key(0), 2)), "pass jax.random.key_data(keys)"),
    (dict(progress=5), "progress: must be callable"),
    (dict(progress=lambda done: None), "progress: must take two arguments (done, total)"),
    (dict(checkpoint_dir=5), "checkpoint_dir: must be a path, got 5"),
    (dict(resume="yes"), "resume: must be True or False, got 'yes'"),
    (dict(chunk=2.5), "chunk: must be an integer, got 2.5"),
    (dict(report_every=0), "report_every: must be >= 1, got 0"),
    (dict(report_every="10"), "report_every: must be an integer, got '10'"),
    (dict(constraint_model="safe"), "constraint_model: applies to UAV scenarios only"),
    (dict(F=0.5), "algorithm 'nsga2': unknown option 'F'"),
    (dict(eta_c=float("nan")), "algorithm 'nsga2': option eta_c must be finite, got nan"),
])
def test_optimize_arguments_one_clear_line_before_compiling(kw, needle):
    with pytest.raises(ValueError) as e:
        uavjax.optimize(uavjax.Problem(_two_objectives, [0.0], [1.0]), algorithm="nsga2", pop_size=8,
                        generations=2, runs=2, **kw)
    assert needle in str(e.value) and "\n" not in str(e.value)
