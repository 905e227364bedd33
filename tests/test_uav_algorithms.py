"""The paper's algorithms on UAV paths, through ``uavjax.optimize``."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax
from uavjax import problem as uav_problem
from uavjax import scenarios
from uavjax.algorithms.uav import ABLATIONS, PAPER_ALGORITHMS, UAVProblem, _pad_zones


@pytest.fixture(scope="module")
def short_run():
    # A short ANSGA-III-PPS run on scenario2 (population 40, 150 generations, 2 runs), on the
    # paper's model (a scenario name plans under the safe one unless told otherwise).
    return uavjax.optimize("scenario2", "ansga3-pps", pop_size=40, generations=150, runs=2, seed=0,
                           constraint_model="paper")


def test_short_ansga3_pps_run_reaches_feasibility(short_run):
    res = short_run
    assert (res.cv <= 0).any(axis=1).all(), res.cv.min(axis=1)
    # the push stage ends, and epsilon is back to 0 at the end (T >= T_c)
    assert not res.history["push"][:, -1].any()
    assert (res.history["epsilon"][:, -1] == 0).all()
    # feasible members are feasible by the model itself, re-evaluated from their decisions
    prob = UAVProblem(scenarios.get("scenario2"))
    paths = prob.to_paths(res.decisions)
    ev = uav_problem.evaluate(paths, scenarios.get("scenario2"))
    np.testing.assert_allclose(np.asarray(ev.cv), res.cv, rtol=1e-5, atol=1e-6)
    # HV history is non-decreasing once feasible... at least it ends positive
    assert (res.history["hv"][:, -1] > 0).all()


def test_decisions_stay_in_the_box(short_run):
    lo, hi = scenarios.get("scenario2").lower, scenarios.get("scenario2").upper
    x = short_run.decisions.reshape(2, 40, -1, 3)
    assert (x >= np.asarray(lo) - 1e-6).all() and (x <= np.asarray(hi) + 1e-6).all()


def test_scenario_name_and_pytree_give_the_same_run():
    a = uavjax.optimize("scenario2", "ansga3-pps", pop_size=40, generations=150, runs=2, seed=0)
    b = uavjax.optimize(scenarios.get("scenario2", constraint_model="safe"), "ansga3-pps", pop_size=40,
                        generations=150, runs=2, seed=0)
    np.testing.assert_array_equal(a.decisions, b.decisions)


def test_zero_radius_padding_changes_nothing():
    scen = scenarios.get("scenario2")
    padded = _pad_zones(scen, 8)
    assert padded.zones_r.shape == (8,)
    rng = np.random.default_rng(0)
    paths = jnp.asarray(rng.uniform([0, 0, 0], [300, 300, 4], size=(200, 20, 3)), jnp.float32)
    evaluate = jax.jit(uav_problem.evaluate)
    for model in ("paper", "safe"):
        e1 = evaluate(paths, dataclasses.replace(scen, constraint_model=model))
        e2 = evaluate(paths, dataclasses.replace(padded, constraint_model=model))
        np.testing.assert_array_equal(np.asarray(e1.constraints), np.asarray(e2.constraints))
        np.testing.assert_array_equal(np.asarray(e1.objectives), np.asarray(e2.objectives))


def test_every_paper_algorithm_is_registered():
    names = uavjax.algorithms_list()
    for n in PAPER_ALGORITHMS + ABLATIONS:
        assert n in names


def test_uav_algorithm_refuses_a_generic_problem():
    from uavjax.engine import benchmarks

    with pytest.raises(ValueError, match="UAV scenario"):
        uavjax.optimize(benchmarks.constr(), "ansga3-pps", pop_size=8, generations=2, runs=1)


@pytest.mark.parametrize("bad", [dict(runs=0), dict(pop_size=3), dict(generations=0)])
def test_optimize_rejects_impossible_sizes(bad):
    kw = dict(pop_size=8, generations=2, runs=1)
    kw.update(bad)
    with pytest.raises(ValueError, match=next(iter(bad))):
        uavjax.optimize("scenario1", "ansga3-pps", **kw)


def test_unknown_names_are_clear_errors():
    with pytest.raises(ValueError, match="scenario1"):
        uavjax.optimize("scenario7", "ansga3-pps", pop_size=8, generations=2, runs=1)
    with pytest.raises(ValueError, match="valid names"):
        uavjax.optimize("scenario1", "nope", pop_size=8, generations=2, runs=1)
