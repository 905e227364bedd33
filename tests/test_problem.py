"""uavjax.problem.evaluate: hand-computed cases, the loop reference, jit/vmap/grad, degenerate
input."""

from __future__ import annotations

import math
import zlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_model import evaluate_one

from uavjax import paths, problem, scenarios, terrain

# One compiled kernel per (scenario statics, path shape), shared by every test.
_ev = jax.jit(problem.evaluate, static_argnames=("literal_g3",))
_vmap_ev = jax.jit(jax.vmap(problem.evaluate, in_axes=(0, None)))


@jax.jit
def _grads(p, sc):
    """Gradients of sum(cv) and of sum(f1 + f2) with respect to the paths."""
    gc = jax.grad(lambda q: jnp.sum(problem.evaluate(q, sc).cv))(p)
    gf = jax.grad(lambda q: jnp.sum(problem.evaluate(q, sc).objectives))(p)
    return gc, gf

TAN30 = math.tan(math.radians(30))


def flat(ground: float = 0.0, zones=(), model: str = "paper", start=(0, 0, 1), end=(20, 0, 1),
         **kw) -> scenarios.Scenario:
    """Level ground at `ground` (a 2x2 grid), the paper's limits (h_min 0.5, 60/30 degrees,
    L_min 1.5, L_max 40), N_m = 5 (20 in the safe model)."""
    g = terrain.grid([-1000.0, 1000.0], [-1000.0, 1000.0], np.full((2, 2), ground))
    return scenarios.make(
        name="flat", terrain=g, zones=zones, start=start, end=end,
        lower=(-1000, -1000, 0), upper=(1000, 1000, 10), h_min=0.5, theta_max_deg=60,
        alpha_max_deg=30, l_min=1.5, l_max=40, constraint_model=model, **kw)


def ev(p, sc, **kw):
    out = _ev(jnp.asarray(p, jnp.float32), sc, **kw)
    return jax.tree_util.tree_map(np.asarray, out)


# --------------------------------------------------------------------------- hand-computed


def test_straight_path_scenario1():
    sc = scenarios.get("scenario1")
    p = np.linspace(sc.start, sc.end, 20)
    e = ev(p, sc)
    # f1 = sum of equal collinear pieces / the straight distance = 1.
    assert e.objectives[0] == pytest.approx(1.0, abs=1e-6)
    # No turn; climb 0.5 km over 423 km; every segment 22.3 km > L_min.
    assert e.constraints[0] == 0 and e.constraints[1] == 0 and e.constraints[3] == 0
    # Scenario 1 has no zones.
    assert e.constraints[4] == 0
    # The diagonal runs into the 3.2 km peak at (100, 100): terrain violated.
    assert e.constraints[2] > 0


def test_right_angle_turn():
    # (0,0,1) -> (10,0,1) -> (10,10,1): cos(theta) = 0, c1 = (cos 60 - 0) / (cos 60 + 1) = 1/3.
    # f1 = 20 / sqrt(200) = sqrt(2); clearance 1 everywhere on level ground at 0: f2 = 1.
    e = ev([[0, 0, 1], [10, 0, 1], [10, 10, 1]], flat())
    np.testing.assert_allclose(e.constraints, [1 / 3, 0, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(e.objectives, [math.sqrt(2), 1.0], rtol=1e-6)
    assert e.cv == pytest.approx(1 / 3, abs=1e-6)


def test_turn_exactly_at_limit_and_reverse():
    # 60 degrees exactly: c1 = 0 (Formula 7 is 0 at theta = theta_max).
    c, s = math.cos(math.radians(60)), math.sin(math.radians(60))
    e = ev([[0, 0, 1], [10, 0, 1], [10 + 10 * c, 10 * s, 1]], flat())
    assert e.constraints[0] == pytest.approx(0.0, abs=1e-6)
    # U-turn, theta = 180: c1 = (0.5 - (-1)) / (0.5 + 1) = 1.
    e = ev([[0, 0, 1], [10, 0, 1], [0, 0, 1]], flat())
    assert e.constraints[0] == pytest.approx(1.0, abs=1e-6)


def test_steep_climb():
    # Segment 1 climbs 10 over 10 (45 deg): c2 = 1 - tan 30 / tan 45 = 1 - 0.57735 = 0.42265.
    # Segment 2 is level. No turn (both along +x).
    e = ev([[0, 0, 1], [10, 0, 11], [20, 0, 11]], flat())
    np.testing.assert_allclose(e.constraints[:2], [0, 1 - TAN30], atol=1e-6)
    # Vertical segment: alpha = 90 deg, c2 = 1; its turn is undefined and counts as none.
    e = ev([[0, 0, 1], [0, 0, 3], [10, 0, 3]], flat())
    np.testing.assert_allclose(e.constraints[:2], [0, 1], atol=1e-6)


def test_short_segment():
    # Segment 1 is 1 long: c4 = 1 - 1 / 1.5 = 1/3; segment 2 (10) is fine.
    e = ev([[0, 0, 1], [1, 0, 1], [11, 0, 1]], flat())
    np.testing.assert_allclose(e.constraints, [0, 0, 0, 1 / 3, 0], atol=1e-6)
    # Safe model adds d / L_max - 1 for a 50-long segment: 50/40 - 1 = 0.25.
    e = ev([[0, 0, 1], [50, 0, 1], [60, 0, 1]], flat(model="safe"))
    assert e.constraints[3] == pytest.approx(0.25, abs=1e-6)


def test_sample_at_zone_centre():
    # Zone (4, 0) r = 3. Segment 1 (0,0)->(10,0) is sampled at x = 2, 4, 6, 8, 10:
    # distances 2, 0, 2, 4, 6; inside: 1 - 2/3, 1 - 0, 1 - 2/3 -> c5_1 = (5/3) / 3 = 5/9.
    # Segment 2 samples x = 12..20, all outside.
    p = [[0, 0, 1], [10, 0, 1], [20, 0, 1]]
    e = ev(p, flat(zones=[(4, 0, 3)]))
    assert e.constraints[4] == pytest.approx(5 / 9, abs=1e-6)
    np.testing.assert_allclose(e.segment_nofly, [5 / 9, 0], atol=1e-6)
    # Safe model: the segment passes through the centre, d_min = 0, c5_1 = 1 - 0/3 = 1.
    e = ev(p, flat(zones=[(4, 0, 3)], model="safe"))
    np.testing.assert_allclose(e.segment_nofly, [1, 0], atol=1e-6)
    # Two zones on segment 1: (4,0,3) as above and (8,0,1): pairs (x=8, d=0) -> 1 joins:
    # c5_1 = (1/3 + 1 + 1/3 + 1) / 4 = 2/3.
    e = ev(p, flat(zones=[(4, 0, 3), (8, 0, 1)]))
    assert e.segment_nofly[0] == pytest.approx(2 / 3, abs=1e-6)
    # The gradient at a sample exactly on a centre is finite.
    gc, gf = _grads(jnp.asarray(p, jnp.float32), flat(zones=[(4, 0, 3)]))
    assert np.all(np.isfinite(np.asarray(gc))) and np.all(np.isfinite(np.asarray(gf)))


def test_buried_path_and_literal_g3():
    # Plateau at 2, path at z = 1: every sample violates by 1 - 1 / (2 + 0.5) = 0.6; each of
    # the 2 segments scores the mean 0.6: g3 = 1.2. f2 = mean(max(1 - 2, 0)) = 0.
    p = [[0, 0, 1], [10, 0, 1], [20, 0, 1]]
    e = ev(p, flat(ground=2.0))
    assert e.constraints[2] == pytest.approx(1.2, abs=1e-6)
    np.testing.assert_allclose(e.segment_terrain, [0.6, 0.6], atol=1e-6)
    assert e.objectives[1] == 0
    # Printed Formula 9 (cases swapped): no sample has clearance >= h_min, so cn = 0, g3 = 0.
    e = ev(p, flat(ground=2.0), literal_g3=True)
    assert e.constraints[2] == 0
    # High path on the plateau: literal c = 1 - 5 / 2.5 = -1 per sample -> clipped to 0;
    # intended reading: clearance 3 >= 0.5, no violation either.
    hi = [[0, 0, 5], [10, 0, 5], [20, 0, 5]]
    assert ev(hi, flat(ground=2.0), literal_g3=True).constraints[2] == 0
    assert ev(hi, flat(ground=2.0)).constraints[2] == 0
    # The scenario switch and the argument agree.
    assert ev(p, flat(ground=2.0, literal_g3=True)).constraints[2] == 0


def test_partial_clearance_and_launch_leg():
    # Plateau 2, path (0,0,2.2) -> (10,0,2.6) -> (20,0,2.6).
    p = [[0, 0, 2.2], [10, 0, 2.6], [20, 0, 2.6]]
    # Paper: segment 1 samples z = 2.28, 2.36, 2.44 (clearance < 0.5) violate by
    # 1 - z / 2.5 = 0.088, 0.056, 0.024; z = 2.52, 2.6 do not: c3_1 = 0.168 / 3 = 0.056.
    e = ev(p, flat(ground=2.0))
    np.testing.assert_allclose(e.segment_terrain, [0.056, 0], atol=1e-6)
    # Safe: segment 1 is the launch leg, its samples before the first free waypoint only need
    # z >= 2 (all do); the waypoint itself (2.6) has clearance 0.6 >= 0.5: no violation.
    # Level ground: no between-sample margin, only the float32 allowance 1e-5 (|h| + h_min).
    e = ev(p, flat(ground=2.0, model="safe"))
    np.testing.assert_allclose(e.segment_terrain, [0, 0], atol=1e-6)
    eps = 1e-5 * 2.5
    # ... but a first free waypoint below h_min violates: (10,0,2.3): 1 - 2.3/(2.5 + eps), the
    # only violating sample of segment 1; segment 2 runs 2.3 -> 2.6 over 21 samples (both
    # ends), z = 2.3 + 0.3 m/20: those with z < 2.5 + eps (m = 0..13) violate.
    p2 = [[0, 0, 2.2], [10, 0, 2.3], [20, 0, 2.6]]
    e = ev(p2, flat(ground=2.0, model="safe"))
    zs = [2.3 + 0.3 * m / 20 for m in range(0, 21)]
    v2 = [1 - z / (2.5 + eps) for z in zs if z < 2.5 + eps]
    assert len(v2) == 14
    np.testing.assert_allclose(e.segment_terrain, [1 - 2.3 / (2.5 + eps), sum(v2) / len(v2)],
                               atol=1e-6)
    # A launch leg that dips below the ground violates by 1 - z / (h + eps): start at 2.2,
    # first waypoint at (10,0,1.0): samples z = 2.2 - 1.2 m/20 < 2 for m >= 4 (m < 20).
    p3 = [[0, 0, 2.2], [10, 0, 1.0], [20, 0, 2.6]]
    e = ev(p3, flat(ground=2.0, model="safe"))
    zz = [2.2 - 1.2 * m / 20 for m in range(0, 20)]
    v = [1 - z / (2.0 + eps) for z in zz if z < 2.0 + eps] + [1 - 1.0 / (2.5 + eps)]
    assert e.segment_terrain[0] == pytest.approx(sum(v) / len(v), abs=1e-6)


def test_safe_f2_is_length_weighted():
    # Ground 0; segment 1 (0,0,1)->(30,0,1): length 30, mean clearance 1;
    # segment 2 (30,0,1)->(40,0,2): length sqrt(101), 20 samples z = 1 + m/20, mean 1.525.
    p = [[0, 0, 1], [30, 0, 1], [40, 0, 2]]
    l2 = math.sqrt(101)
    e = ev(p, flat(model="safe"))
    assert e.objectives[1] == pytest.approx((30 * 1 + l2 * 1.525) / (30 + l2), rel=1e-6)
    # Paper: plain mean over 10 samples: (5 * 1 + (1.2 + 1.4 + 1.6 + 1.8 + 2.0)) / 10 = 1.3.
    assert ev(p, flat()).objectives[1] == pytest.approx(1.3, rel=1e-6)


# --------------------------------------------------------------------------- reference


def _random_paths(sc, rng, n):
    lo, hi = (np.asarray(b) for b in paths.bounds(sc))
    x = lo + rng.random((n, lo.size)) * (hi - lo)
    return np.asarray(paths.to_path(x, sc))


def _near_diagonal(sc, rng, n):
    base = np.linspace(np.asarray(sc.start), np.asarray(sc.end), sc.n_waypoints)
    q = base + rng.normal(size=(n, sc.n_waypoints, 3)) * np.array([3.0, 3.0, 0.3])
    q[:, 0], q[:, -1] = base[0], base[-1]
    return q


@pytest.mark.parametrize(
    "name, model, literal, n",
    [
        ("scenario3", "paper", False, 500),
        ("scenario2", "paper", False, 300),
        ("scenario1", "paper", False, 200),
        ("scenario3", "paper", True, 200),
        ("scenario3", "safe", False, 200),
        ("scenario3", "safe", True, 100),
    ],
)
def test_against_loop_reference(name, model, literal, n):
    sc = scenarios.get(name, model, literal_g3=literal)
    rng = np.random.default_rng(zlib.crc32(f"{name}-{model}-{literal}".encode()))
    p = np.concatenate([_random_paths(sc, rng, n), _near_diagonal(sc, rng, n)])
    e = ev(p, sc)
    ref = [evaluate_one(q, sc, tie=2e-5) for q in p]
    tie = np.array([r[4] for r in ref])
    # A sample within 2e-5 of a threshold may flip the violation count in float32.
    assert tie.mean() < 0.05
    ok = ~tie
    for k, field in enumerate(["objectives", "constraints", "segment_terrain", "segment_nofly"]):
        want = np.array([r[k] for r in ref])[ok]
        got = getattr(e, field)[ok]
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5, err_msg=field)
    np.testing.assert_allclose(e.cv[ok], np.array([r[1].sum() for r in ref])[ok], rtol=1e-5, atol=1e-5)
    # The comparison has teeth: the violations are far from all zero.
    assert (e.cv > 0).mean() > 0.5
    # Terrain is violated somewhere, except under the printed Formula 9, where it never is.
    assert (e.constraints[:, 2] > 0).any() != literal


# --------------------------------------------------------------------------- transforms


@pytest.fixture(scope="module")
def batch():
    sc = scenarios.get("scenario3")
    rng = np.random.default_rng(7)
    return sc, np.concatenate([_random_paths(sc, rng, 8), _near_diagonal(sc, rng, 8)]).astype(np.float32)


def test_jit_vmap_loop_agree(batch):
    sc, p = batch
    j = _ev(jnp.asarray(p), sc)
    v = _vmap_ev(jnp.asarray(p), sc)
    loop = [_ev(jnp.asarray(q), sc) for q in p]  # a Python loop over single paths
    for field in problem.Evaluation._fields:
        a = np.asarray(getattr(j, field))
        np.testing.assert_allclose(np.asarray(getattr(v, field)), a, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(np.stack([np.asarray(getattr(x, field)) for x in loop]), a,
                                   rtol=1e-6, atol=1e-6)
    # Leading batch shape (2, 8) gives the same as the flat batch.
    r = _ev(jnp.asarray(p.reshape(2, 8, *p.shape[1:])), sc)
    np.testing.assert_allclose(np.asarray(r.cv).reshape(-1), np.asarray(j.cv), rtol=1e-6)


def test_vmap_over_scenarios(batch):
    # The scenario is data: vmap over two zone layouts of equal size.
    sc, p = batch
    s2 = sc.replace(zones_r=sc.zones_r * 0.5)
    stacked = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), sc, s2)
    out = jax.vmap(lambda s: problem.evaluate(jnp.asarray(p), s).constraints)(stacked)
    np.testing.assert_allclose(np.asarray(out[1]), np.asarray(_ev(jnp.asarray(p), s2).constraints), rtol=1e-6, atol=1e-6)
    assert not np.allclose(np.asarray(out[0][:, 4]), np.asarray(out[1][:, 4]))


@pytest.mark.parametrize("model", ["paper", "safe"])
def test_grad_finite(batch, model):
    sc, p = batch
    sc = sc.replace(constraint_model=model)
    gc, gf = (np.asarray(a) for a in _grads(jnp.asarray(p), sc))
    assert np.all(np.isfinite(gc)) and np.abs(gc).sum() > 0
    assert np.all(np.isfinite(gf)) and np.abs(gf).sum() > 0
    # The gradient is the derivative: a central difference along it agrees.
    q = jnp.asarray(p[:1])
    u = gc[:1] / np.linalg.norm(gc[:1])
    # The mean over violating samples jumps where a sample crosses its threshold: the step
    # must stay below the distance to the nearest such jump (1e-2 crosses one on the safe
    # model's denser samples; 1e-3 does not, and float32 noise is still far below it).
    h = 1e-3
    lo, hi = (float(np.sum(np.asarray(_ev(q + s * h * u, sc).cv))) for s in (-1, 1))
    assert (hi - lo) / (2 * h) == pytest.approx(float(np.sum(gc[:1] * u)), rel=0.05)


# --------------------------------------------------------------------------- degenerate


def _degenerate(sc):
    s, e = np.asarray(sc.start), np.asarray(sc.end)
    n = sc.n_waypoints
    all_start = np.repeat(s[None], n, 0)  # every waypoint at the start (end too)
    coincide = np.linspace(s, e, n)
    coincide[5:9] = coincide[5]  # repeated waypoints
    vertical = np.linspace(s, e, n)
    vertical[6, :2] = vertical[5, :2]  # a vertical segment
    vertical[6, 2] += 2.0
    outside = np.linspace(s, e, n)
    outside[3] = [-500.0, 900.0, -7.0]
    outside[4] = [1e12, -1e12, 1e12]
    centres = np.linspace(s, e, n)
    zc = np.asarray(sc.zones_xy)
    if zc.size:
        centres[2:2 + min(len(zc), n - 3), :2] = zc[: n - 3]
    return np.stack([all_start, coincide, vertical, outside, centres]).astype(np.float32)


@pytest.mark.parametrize("model", ["paper", "safe"])
def test_degenerate_paths_finite(batch, model):
    sc = batch[0].replace(constraint_model=model)
    # Filled up with the batch's paths to the batch's shape: the programs compiled for it serve.
    p = _degenerate(sc)
    p = jnp.asarray(np.concatenate([p, batch[1][: len(batch[1]) - len(p)]]))
    e = _ev(p, sc)
    for field in problem.Evaluation._fields:
        assert np.all(np.isfinite(np.asarray(getattr(e, field)))), field
    assert np.all(np.asarray(e.constraints) >= 0)
    gc, gf = _grads(p, sc)
    assert np.all(np.isfinite(np.asarray(gc))) and np.all(np.isfinite(np.asarray(gf)))
    # The all-at-start path: every segment has length 0 -> c4 = 1 each: g4 = N_w - 1.
    assert float(e.constraints[0, 3]) == pytest.approx(sc.n_waypoints - 1)
    # The vertical segment scores c2 = 1.
    assert float(e.constraints[2, 1]) >= 1.0


def test_problem_wrapper_matches_evaluate():
    sc = scenarios.get("scenario2")
    prob = problem.problem(sc, aux=True)
    assert prob.n_var == 54 and prob.n_obj == 2 and prob.n_constr == 5
    x = prob.sample(jax.random.PRNGKey(0), 4)
    pop = jax.jit(prob.evaluate)(x)
    e = _ev(paths.to_path(x, sc), sc)
    np.testing.assert_allclose(np.asarray(pop.f), np.asarray(e.objectives), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(pop.cv), np.asarray(e.cv), rtol=1e-5)
    np.testing.assert_allclose(np.asarray(pop.aux["segment_nofly"]), np.asarray(e.segment_nofly),
                               rtol=1e-5, atol=1e-6)
