"""The paper's algorithms on UAV paths, through ``uavjax.optimize``."""

import csv
import dataclasses
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_model import evaluate_one

import uavjax
from uavjax import problem as uav_problem
from uavjax import scenarios
from uavjax.algorithms.uav import ABLATIONS, PAPER_ALGORITHMS, UAVProblem, _pad_zones

GENS, POP = 150, 40
TC = int(np.ceil(0.6 * GENS))  # Table 3's T_c = 0.6 T_max: the first generation with epsilon = 0
#: f1 >= 1 and f2 >= h_min for every feasible path under the intended g3: the normalised HV
#: of any feasible set is at most this (reference point 3.5, 3.5).
HV_BOUND = (1 - 1 / 3.85) * (1 - 0.5 / 3.85)


def _reproduction_mean(algorithm):
    """Mean final HV of ``algorithm`` on scenario 2 (intended g3, paper model) in the committed
    full reproduction (30 runs x 500 generations, population 100): results/reproduction/."""
    path = os.path.join(os.path.dirname(__file__), os.pardir, "results", "reproduction", "tables.csv")
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if (r["reading"], r["table"], r["scenario"], r["algorithm"]) == (
                    "intended", "table5", "scenario2", algorithm):
                return float(r["hv_mean"])
    raise AssertionError(f"no row for {algorithm} in {path}")


@pytest.fixture(scope="module")
def short_run():
    # A short ANSGA-III-PPS run on scenario2 (population POP, GENS generations, 2 runs), on
    # the paper's model (a scenario name plans under the safe one unless told otherwise).
    return uavjax.optimize("scenario2", "ansga3-pps", pop_size=POP, generations=GENS, runs=2, seed=0,
                           constraint_model="paper")


def test_short_ansga3_pps_run_reaches_feasibility(short_run):
    res = short_run
    assert (res.cv <= 0).any(axis=1).all(), res.cv.min(axis=1)
    # the push stage ends, and epsilon is back to 0 from T_c on
    assert not res.history["push"][:, -1].any()
    assert (res.history["epsilon"][:, TC - 1:] == 0).all()
    assert (res.history["epsilon"][:, : TC - 1] > 0).any(axis=1).all()  # it was relaxed


def _reference_verdicts(res, sc):
    """The final members of ``res`` re-evaluated from their decisions by the float64 loop model
    of tests/reference_model.py (written from the paper, not from uavjax.problem): the
    members away from a threshold, their objectives ``(n, 2)`` and constraints ``(n, 5)``."""
    paths = np.asarray(UAVProblem(sc).to_paths(res.decisions)).reshape(-1, sc.n_waypoints, 3)
    ref = [evaluate_one(p, sc, tie=2e-5) for p in paths]
    ok = ~np.array([r[4] for r in ref])
    return ok, np.array([r[0] for r in ref])[ok], np.array([r[1] for r in ref])[ok]


def _assert_agrees_with_reference(res, ok, f_ref, g_ref):
    """Every objective and every constraint term the run reports, against the loop model."""
    f = res.objectives.reshape(-1, 2)[ok]
    g = res.constraints.reshape(-1, 5)[ok]
    np.testing.assert_allclose(f, f_ref, rtol=1e-5, atol=1e-6)
    for c in range(5):
        np.testing.assert_allclose(g[:, c], g_ref[:, c], rtol=1e-4, atol=1e-5, err_msg=f"g{c + 1}")
    np.testing.assert_allclose(res.cv.reshape(-1)[ok], g_ref.sum(axis=1), rtol=1e-4, atol=1e-5)


def test_cv_agrees_with_the_loop_reference_model(short_run):
    ok, f_ref, g_ref = _reference_verdicts(short_run, scenarios.get("scenario2"))
    assert ok.mean() > 0.9
    _assert_agrees_with_reference(short_run, ok, f_ref, g_ref)
    # the run ends all feasible: what is checked here is that they are feasible by the
    # reference too (the tiny runs below compare infeasible members, term by term)
    assert (short_run.cv == 0).all() and (g_ref == 0).all()


def test_hv_reaches_the_level_of_the_next_best_algorithm(short_run):
    hv = short_run.history["hv"]
    # Never above what any feasible set can score under the intended g3, and above the mean
    # that ANSGA-III-PM (second in the reproduction's Table 5) reaches on the full budget.
    assert hv.max() <= HV_BOUND + 1e-6
    assert (hv[:, -1] > _reproduction_mean("ansga3-pm")).all(), hv[:, -1]


def test_no_loss_once_epsilon_is_zero(short_run):
    # From T_c on the selection is elitist constraint domination: no feasible member is lost
    # while the population has room for every feasible one, so the feasible share never
    # falls; the feasible first front survives whole (it stays below N members here), so its
    # HV never falls either, beyond float32 rounding of the HV itself.
    fr = short_run.history["feasible_ratio"][:, TC - 1:]
    hv = short_run.history["hv"][:, TC - 1:]
    assert (np.diff(fr, axis=1) >= 0).all()
    assert (np.diff(hv, axis=1) >= -1e-6).all(), np.diff(hv, axis=1).min()
    assert (hv[:, -1] > hv[:, 0]).any()  # and it did improve there: the check is not of a constant


def test_decisions_stay_in_the_box(short_run):
    lo, hi = scenarios.get("scenario2").lower, scenarios.get("scenario2").upper
    x = short_run.decisions.reshape(2, POP, -1, 3)
    assert (x >= np.asarray(lo) - 1e-6).all() and (x <= np.asarray(hi) + 1e-6).all()


def test_scenario_name_and_pytree_give_the_same_run():
    # A name plans under the safe model: the same run as the safe scenario's pytree.
    a = uavjax.optimize("scenario2", "ansga3-pps", pop_size=16, generations=6, runs=2, seed=0)
    b = uavjax.optimize(scenarios.get("scenario2", constraint_model="safe"), "ansga3-pps",
                        pop_size=16, generations=6, runs=2, seed=0)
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


# --------------------------------------------------------------------------- the other compositions

TINY = dict(pop_size=12, generations=10, runs=2, seed=0)


def _tight_scenario2():
    """Scenario 2 (paper model, as in the reproduction) with the segment-length floor raised
    from 1.5 to 15 and the climb limit cut from 30 to 4 degrees. At the paper's limits almost no
    final member has a segment under 1.5 or a climb over 30 degrees, so a wrong g4 or g2 would
    go unseen; here every term binds for some members of every run. The limits are data, not
    code: the runs compile the same programs as on scenario 2 itself."""
    sc = scenarios.get("scenario2", constraint_model="paper")
    return dataclasses.replace(sc, l_min=jnp.float32(15.0), alpha_max=jnp.float32(np.radians(4.0)))


@pytest.fixture(scope="module")
def tiny_runs():
    """ANSGA-III-PPS-DE, ANSGA-III-PPS-KNEE and MS-PM, tiny, on the tightened scenario 2."""
    sc = _tight_scenario2()
    return {name: uavjax.optimize(sc, name, **TINY) for name in ("ansga3-pps-de", "ansga3-pps-knee", "ms-pm")}


@pytest.mark.parametrize("name", ["ansga3-pps-de", "ansga3-pps-knee", "ms-pm"])
def test_other_compositions_run_as_registered(tiny_runs, name):
    res = tiny_runs[name]
    sc = _tight_scenario2()
    # what they report is what the loop reference model says of their decisions, objective by
    # objective and term by term
    ok, f_ref, g_ref = _reference_verdicts(res, sc)
    assert ok.mean() > 0.8
    _assert_agrees_with_reference(res, ok, f_ref, g_ref)
    # with teeth: each of the five terms is violated by some compared member
    assert (g_ref > 0).any(axis=0).all(), (g_ref > 0).mean(axis=0)
    lo, hi = np.asarray(sc.lower), np.asarray(sc.upper)
    x = res.decisions.reshape(2, TINY["pop_size"], -1, 3)
    assert (x >= lo - 1e-6).all() and (x <= hi + 1e-6).all()
    # the runs differ, and the two runs' populations are not copies of one member
    assert not np.array_equal(res.decisions[0], res.decisions[1])
    assert len(np.unique(res.decisions[0], axis=0)) > TINY["pop_size"] // 2
    if name == "ms-pm":
        # CMOEA-MS's stage rule: stage 2 needs a feasible share above 1/2, which a run
        # without any feasible member never has (and never before 10 % of the budget)
        stage, fr = res.history["stage"], res.history["feasible_ratio"]
        assert set(np.unique(stage)) <= {1, 2}
        assert (stage[fr <= 0.5] == 1).all()
        assert "push" not in res.history
    else:
        # Table 3's PPS schedule: the change rate needs l = 20 generations, so within 10 the
        # push stage lasts until T_c = 0.6 x 10 = 6, epsilon never relaxes, and from T_c on the
        # selection is elitist: the feasible share never falls
        push, eps, fr = (res.history[k] for k in ("push", "epsilon", "feasible_ratio"))
        assert push[:, :5].all() and not push[:, 5:].any()
        assert (eps == 0).all()
        assert (np.diff(fr[:, 5:], axis=1) >= 0).all()


def test_the_two_ablations_differ(tiny_runs):
    # same seed, same sizes: DE/rand/1 and DE/best/1 around the knee make other children
    a, b = tiny_runs["ansga3-pps-de"], tiny_runs["ansga3-pps-knee"]
    assert (a.decisions != b.decisions).mean() > 0.5


def _in_metres(sc):
    """``sc`` with every length in metres (its peaks' L1, L2 in square metres)."""
    t = sc.terrain
    return scenarios.make(
        name=sc.name + "-m", terrain=type(t)(t.h * 1000, t.o1 * 1000, t.o2 * 1000, t.L1 * 1e6, t.L2 * 1e6),
        zones=np.c_[np.asarray(sc.zones_xy) * 1000, np.asarray(sc.zones_r) * 1000],
        start=np.asarray(sc.start) * 1000, end=np.asarray(sc.end) * 1000,
        lower=np.asarray(sc.lower) * 1000, upper=np.asarray(sc.upper) * 1000,
        h_min=float(sc.h_min) * 1000, theta_max_deg=float(np.degrees(sc.theta_max)),
        alpha_max_deg=float(np.degrees(sc.alpha_max)), l_min=float(sc.l_min) * 1000,
        l_max=float(sc.l_max) * 1000, n_waypoints=sc.n_waypoints, units="m")


def test_hv_is_the_same_for_a_map_in_metres():
    # f2 is a clearance in the scenario's units. The HV reference point keeps f2's 3.5 in km
    # (3500 m), so the same front on the same map scores the same HV in km and in metres;
    # against (3.5, 3.5) every front in metres lay beyond it and every run scored 0.
    from uavjax.analysis import analyse

    km = scenarios.get("scenario1")
    m = _in_metres(km)
    rng = np.random.default_rng(0)
    pk, pm = UAVProblem(km), UAVProblem(m)
    # Twelve paths near the straight line, each waypoint raised and shifted at random.
    n = km.n_waypoints
    line = np.linspace(np.asarray(km.start, float), np.asarray(km.end, float), n)[1:-1]
    free = line[None] + rng.normal(0.0, [3.0, 3.0, 0.0], (12, n - 2, 3)) + rng.uniform(0.5, 2.0, (12, 1, 1)) * [0, 0, 1]
    x_km = free.reshape(1, 12, -1)
    f = np.asarray(uav_problem.evaluate(jnp.asarray(pk.to_paths(x_km)), km).objectives)
    hv = {}
    for name, prob, x, scale in (("km", pk, x_km, 1.0), ("m", pm, x_km * 1000, 1000.0)):
        res = dataclasses.make_dataclass("R", ["decisions", "objectives", "cv", "history"])(
            x, f * np.array([1.0, scale]), np.zeros(f.shape[:2]), {})
        hv[name] = float(analyse(res, prob, seconds_per_generation=1.0)["hv"][0])
    assert hv["km"] > 0.3
    assert hv["m"] == pytest.approx(hv["km"], rel=1e-5)
    assert uavjax.api._defaults(pm, None, "auto")[2] == (3.5, 3500.0)
    assert uavjax.api._defaults(pk, None, "auto")[2] == (3.5, 3.5)
