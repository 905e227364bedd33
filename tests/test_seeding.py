"""Seeding: geometric routes in the initial population, the rest exactly the paper's sample."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax
from uavjax import mapgen, problem, routes, scenarios
from uavjax.algorithms import seeding
from uavjax.algorithms.uav import UAVProblem
from uavjax.api import with_init
from uavjax.engine import benchmarks, registry
from uavjax.paths import to_decisions

POP = 20
_cv = jax.jit(lambda p, s: problem.evaluate(p, s).cv)


@pytest.fixture(scope="module")
def scen3():
    return scenarios.get("scenario3", constraint_model="safe")


@pytest.fixture(scope="module")
def populations(scen3):
    """Initial populations of ANSGA-III-PPS on scenario3 (safe): seeded, paper, and built on a
    UAV problem that never had seeds."""
    key = jax.random.PRNGKey(3)
    out = {}
    base = UAVProblem(scen3)
    for label, prob in (("seeded", with_init(base, "seeded", POP)),
                        ("paper", with_init(with_init(base, "seeded", POP), "paper", POP)),
                        ("plain", base)):
        alg = registry.build("ansga3-pps", prob, POP, 10)
        out[label] = (prob, alg.population(jax.jit(alg.init)(key, alg.data)))
    return out


def test_seed_count_is_a_share_of_the_population():
    assert seeding.seed_count(100) == 8
    assert seeding.seed_count(100, 0.05) == 5
    assert seeding.seed_count(4) == 1
    assert seeding.seed_count(2, 0.9) == 1  # never more than half


def test_seed_paths_are_feasible_distinct_routes_shortest_first(scen3):
    seeds = seeding.seed_paths(scen3, 8)
    assert seeds.shape == (8, 20, 3)
    cert = problem.certify(seeds, scen3)
    assert cert.certified.all(), [cert.reasons(i) for i in range(8)]
    assert (np.asarray(_cv(jnp.asarray(seeds), scen3)) == 0).all()
    # the first seed is the witness-like shortest route; the horizontal routes differ
    first = routes.geometric_paths(scen3, 1, margins=(seeding.MARGINS[0],))[0]
    np.testing.assert_allclose(seeds[0], first, rtol=1e-6, atol=1e-5)
    xy = np.round(seeds[:, 1:-1, :2], 3).reshape(8, -1)
    assert len({tuple(r) for r in xy}) >= 6
    f1 = np.linalg.norm(np.diff(seeds, axis=1), axis=-1).sum(-1)  # path lengths
    lengths = [rt.length for rt in routes.fitted_routes(scen3, 8)]
    assert lengths == sorted(lengths) and f1[0] == f1.min()


def test_seeded_population_holds_the_seeds_and_otherwise_the_paper_sample(populations):
    prob, pop = populations["seeded"]
    k = seeding.seed_count(POP)
    assert prob.seeds.shape[0] == k
    np.testing.assert_array_equal(np.asarray(prob.seeds),
                                  np.asarray(to_decisions(seeding.seed_paths(prob.scenario, k))))
    np.testing.assert_array_equal(np.asarray(pop.x[:k]), np.asarray(prob.seeds))
    assert (np.asarray(pop.cv[:k]) == 0).all()  # re-evaluated, and feasible
    _, paper = populations["paper"]
    np.testing.assert_array_equal(np.asarray(pop.x[k:]), np.asarray(paper.x[k:]))
    assert (np.asarray(paper.cv[:k]) > 0).all()  # the uniform sample is not feasible there


def test_paper_init_is_exactly_the_unseeded_population(populations):
    prob, paper = populations["paper"]
    assert prob.seeds is None
    _, plain = populations["plain"]
    for a, b in zip(paper[:4], plain[:4], strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_seeds_are_data_maps_of_one_structure_share_the_compiled_program():
    a, b = (mapgen.pad_peaks(mapgen.generate(s).scenario, 9) for s in (1, 2))
    pa, pb = (seeding.seeded(UAVProblem(s), 100) for s in (a, b))
    assert pa.seeds is not None and pb.seeds is not None
    assert not np.array_equal(np.asarray(pa.seeds), np.asarray(pb.seeds))
    assert pa.cache_key == pb.cache_key
    assert pa.cache_key != UAVProblem(a).cache_key


def test_clear_straight_line_gets_no_seeds():
    scen1 = scenarios.get("scenario1", constraint_model="safe")
    assert seeding.seed_paths(scen1, 8).shape == (0, 20, 3)
    prob = UAVProblem(scen1)
    assert with_init(prob, "seeded", 100) is prob


def test_no_route_no_seeds_and_generic_problems_untouched(scen3):
    walled = scen3.replace(
        zones_xy=jnp.asarray([[150.0, y] for y in range(0, 301, 40)], jnp.float32),
        zones_r=jnp.full((8,), 30.0, jnp.float32))
    prob = UAVProblem(walled)
    assert seeding.seeded(prob, 100) is prob
    generic = benchmarks.constr()
    assert with_init(generic, "seeded", 10) is generic
    with pytest.raises(ValueError, match="init must be one of seeded, paper, got 'uniform'"):
        with_init(prob, "uniform", 10)


def test_a_seeded_sweep_steps_and_keeps_a_certified_member():
    # The seeds travel with the scenario as the problem's data through the compiled loop;
    # the variation must find the scenario inside that data (a regression: it once did not).
    res = uavjax.optimize("scenario3", "ansga3-pps", pop_size=12, generations=2, runs=1, seed=0)
    assert res.settings["init"] == "seeded" and res.settings["seeds"] > 0
    feasible = np.asarray(res.cv[0]) == 0
    assert feasible.any()  # elitism keeps the feasible seeds
    prob = UAVProblem(scenarios.get("scenario3", "safe"))
    paths = np.asarray(prob.to_paths(res.decisions[0][feasible]))
    assert problem.certify(paths, prob.scenario).certified.all()
