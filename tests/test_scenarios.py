"""uavjax.scenarios (built-ins) and uavjax.paths."""

from __future__ import annotations

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax
from uavjax import paths, scenarios
from uavjax.scenarios import ScenarioError


def test_names_and_unknown():
    assert scenarios.names() == ["scenario1", "scenario2", "scenario3"]
    with pytest.raises(ValueError, match="scenario1, scenario2, scenario3"):
        scenarios.get("scenario4")
    with pytest.raises(ValueError, match="constraint_model"):
        scenarios.get("scenario1", constraint_model="strict")


def test_paper_values():
    s3 = scenarios.get("scenario3")
    # Table 2: eight zones in scenario 3, four in scenario 2, none in scenario 1.
    assert s3.zones_xy.shape == (8, 2) and s3.zones_r.shape == (8,)
    assert scenarios.get("scenario2").zones_r.shape == (4,)
    assert scenarios.get("scenario1").zones_r.shape == (0,)
    np.testing.assert_array_equal(np.asarray(s3.zones_xy[0]), [120, 240])
    assert float(s3.zones_r.sum()) == 50 + 50 + 45 + 35 + 35 + 25 + 25 + 25
    # Table 3 limits, angles in radians.
    assert float(s3.theta_max) == pytest.approx(math.pi / 3)
    assert float(s3.alpha_max) == pytest.approx(math.pi / 6)
    assert float(s3.h_min) == 0.5 and float(s3.l_min) == 1.5 and float(s3.l_max) == 40
    np.testing.assert_array_equal(np.asarray(s3.start), [1, 1, 0.5])
    np.testing.assert_array_equal(np.asarray(s3.end), [300, 300, 1])
    np.testing.assert_array_equal(np.asarray(s3.upper), [300, 300, 4])
    assert (s3.n_waypoints, s3.n_samples, s3.n_samples_safe) == (20, 5, 20)
    assert s3.constraint_model == "paper" and not s3.literal_g3
    # Every array is float32.
    assert all(np.asarray(a).dtype == np.float32 for a in jax.tree_util.tree_leaves(s3))


def test_scenario_is_a_pytree_of_data():
    s = scenarios.get("scenario2", "safe", literal_g3=True)
    leaves, tree = jax.tree_util.tree_flatten(s)
    # terrain (5) + zones_xy, zones_r, start, end, lower, upper + 5 limits + the polygon
    # zones' poly_xy, poly_n, poly_rho (empty here) = 19 leaves.
    assert len(leaves) == 19
    back = jax.tree_util.tree_unflatten(tree, leaves)
    assert scenarios.equal(back, s) and back.constraint_model == "safe" and back.literal_g3
    # Passing a scenario through jit as data: a changed radius changes the result without
    # recompiling (the trace counter stays at 1).
    count = []

    @jax.jit
    def total_r(sc):
        count.append(1)
        return jnp.sum(sc.zones_r)

    assert float(total_r(s)) == 150
    assert float(total_r(s.replace(zones_r=s.zones_r * 2))) == 300
    assert len(count) == 1
    assert not scenarios.equal(s, scenarios.get("scenario2"))


def test_to_path_roundtrip_and_bounds():
    s = scenarios.get("scenario3")
    lo, hi = paths.bounds(s)
    assert lo.shape == hi.shape == (54,)
    np.testing.assert_array_equal(np.asarray(hi[:6]), [300, 300, 4, 300, 300, 4])
    x = jax.random.uniform(jax.random.PRNGKey(0), (2, 3, 54)) * 300
    p = paths.to_path(x, s)
    assert p.shape == (2, 3, 20, 3)
    np.testing.assert_array_equal(np.asarray(p[1, 2, 0]), np.asarray(s.start))
    np.testing.assert_array_equal(np.asarray(p[0, 1, -1]), np.asarray(s.end))
    # Waypoint k (1-based among the free ones) is decisions[3(k-1) : 3k].
    np.testing.assert_array_equal(np.asarray(p[0, 0, 4]), np.asarray(x[0, 0, 9:12]))
    np.testing.assert_array_equal(np.asarray(paths.to_decisions(p)), np.asarray(x))
    with pytest.raises(ValueError, match="54"):
        paths.to_path(jnp.zeros(53), s)
    # Works under jit and vmap.
    pj = jax.jit(jax.vmap(lambda v: paths.to_path(v, s)))(x[0])
    np.testing.assert_array_equal(np.asarray(pj), np.asarray(p[0]))


@pytest.mark.parametrize("change, field", [
    (dict(h_min=-1.0), "h_min: must be >= 0"),
    (dict(theta_max=-0.2), "theta_max: must lie strictly between 0 and pi"),
    (dict(theta_max=12.6), "theta_max: must lie strictly between 0 and pi"),
    (dict(l_max=-1.0), "l_max: must be > l_min"),
    (dict(l_min=50.0, l_max=40.0), "l_max: must be > l_min = 50"),
    (dict(n_waypoints=2), "n_waypoints: must be an integer >= 3"),
    (dict(n_samples_safe=0), "n_samples_safe: must be an integer >= 1"),
    (dict(n_samples=True), "n_samples: must be an integer >= 1"),  # True is an int to Python
    (dict(units="ft"), "units: must be one of km, m"),
    (dict(zones_r=None), "zones_r: radius -1 of zone 0 is negative"),
    (dict(lower=None), "upper: must exceed lower on x and y"),
    (dict(start=None), "start: "),
])
def test_check_refuses_limits_the_model_would_misread(change, field):
    # Built in code, these passed: with h_min = -1 or l_max = -1 the safe model called paths
    # feasible that certify refused; with no safe samples it called a path through a peak
    # feasible, and optimize failed deep inside on an empty reduction.
    sc = scenarios.get("scenario3", "safe")
    if "zones_r" in change:
        change = dict(zones_r=np.asarray(sc.zones_r).copy())
        change["zones_r"][0] = -1.0
    if "lower" in change:
        change = dict(lower=np.asarray(sc.upper).copy())
    if "start" in change:
        change = dict(start=np.asarray(sc.upper) + 5.0)
    bad = sc.replace(**change)
    with pytest.raises(ScenarioError, match=re.escape(f"scenario {sc.name!r}: {field}")) as e:
        scenarios.check(bad)
    assert "\n" not in str(e.value)
    with pytest.raises(ScenarioError):
        uavjax.optimize(bad, runs=1, generations=1, pop_size=4)
    assert scenarios.check(sc) is sc
