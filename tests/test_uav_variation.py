"""The paper's offspring generation (Shen et al. 2021, Formulas 16-19, Algorithms 3-4)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax import scenarios
from uavjax.algorithms import uav_variation as uv
from uavjax.engine.core import Population
from uavjax.paths import to_decisions, to_path
from uavjax.terrain import height

# Formula 16 exactly as printed (z' = map + h_min); the default "segment" altitude rule has
# its own test below.
P = uv.PMParams(altitude="point", z_margin=0.0)
F = P.F

# Module-level compiled functions, shared by the tests. One draw takes the params as traced
# static (the altitude rule is a string; the loop length comes from local_rate).
step = jax.jit(uv.mutation_step, static_argnames=("params",))
mutate = jax.jit(uv.preference_mutation, static_argnames=("params",))
offspring = jax.jit(uv.uav_offspring, static_argnames=("params",))


def tiny_scenario(zones, n_waypoints=3):
    """The paper's terrain and box with custom zones and a short path (N_w = 3: the single
    free waypoint j = 1 is the one every draw picks)."""
    return scenarios.make(
        name="tiny", terrain=scenarios.analytic(**scenarios.PAPER_PEAKS), zones=zones,
        n_waypoints=n_waypoints, **{k: v for k, v in scenarios.PAPER_SETTINGS.items()
                                    if k != "n_waypoints"},
    )


def population_paths(key, n, sc):
    """Random paths in the box (start and end fixed)."""
    lo, hi = np.asarray(sc.lower), np.asarray(sc.upper)
    u = jax.random.uniform(key, (n, sc.n_waypoints - 2, 3))
    return to_path(to_decisions(jnp.concatenate(
        [jnp.zeros((n, 1, 3)), lo + u * (hi - lo), jnp.zeros((n, 1, 3))], axis=1)), sc)


def expected_new(xp, xr, x, sc):
    """Formula 16 with clipping, in NumPy (height from the model)."""
    lo, hi = np.asarray(sc.lower), np.asarray(sc.upper)
    xy = np.clip(np.asarray(xp) + F * (np.asarray(xr) - np.asarray(x)), lo[:2], hi[:2])
    z = np.asarray(height(xy[:, 0], xy[:, 1], sc.terrain)) + float(sc.h_min)
    return np.concatenate([xy, np.clip(z, lo[2], hi[2])[:, None]], axis=1)


def full(n, n_w, value):
    return jnp.full((n, n_w), value, bool)


N_TINY = 256
ZONES = ((100.0, 100.0, 25.0), (120.0, 100.0, 40.0), (250.0, 60.0, 30.0))


def test_q_masks_against_direct():
    rng = np.random.default_rng(0)
    n, n_w = 7, 6
    terr = np.where(rng.random((n, n_w - 1)) < 0.5, 0.0, rng.random((n, n_w - 1)) + 1e-3)
    nofly = np.where(rng.random((n, n_w - 1)) < 0.5, 0.0, rng.random((n, n_w - 1)) + 1e-3)
    q3, q5 = uv.q_masks({"segment_terrain": jnp.asarray(terr), "segment_nofly": jnp.asarray(nofly)})
    for i in range(n):
        assert q3[i, 0] and q5[i, 0]
        for j in range(1, n_w):
            assert bool(q3[i, j]) == (terr[i, j - 1] == 0.0)
            assert bool(q5[i, j]) == (nofly[i, j - 1] == 0.0)


def test_nofly_rule_point_on_deepest_zone_circle():
    sc = tiny_scenario(ZONES)
    n = N_TINY
    # child 0 is deeper (relative) in zone 1, child 1 in zone 0; children 2-5 copy them
    wp = np.array([[110.0, 100.0], [101.0, 100.5]] * (N_TINY // 2))
    want_zone = np.array([1, 0] * (N_TINY // 2))
    children = population_paths(jax.random.key(1), n, sc).at[:, 1, :2].set(wp)
    parents = population_paths(jax.random.key(2), n, sc)
    ok = full(n, 3, True)
    bad = ok.at[:, 1].set(False)  # nobody satisfies the no-fly constraint at j = 1
    out, q3b, q5b, info = step(jax.random.key(3), children, parents, ok, bad, ok, bad,
                               jnp.bool_(False), sc, P)
    assert np.all(np.asarray(info["rule"]) == uv.RULE_NOFLY)
    assert np.all(np.asarray(info["j"]) == 1)
    c = np.asarray(sc.zones_xy)[want_zone]
    r = np.asarray(sc.zones_r)[want_zone]
    xp = np.asarray(info["xp"])
    np.testing.assert_allclose(np.linalg.norm(xp - c, axis=1), r, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(info["xr"]), np.asarray(parents)[:, 1, :2][
        np.asarray(_parent_index(info, parents))], rtol=0)
    np.testing.assert_allclose(out[:, 1], expected_new(xp, info["xr"], wp, sc), rtol=1e-5, atol=1e-4)
    # the rest of each path is untouched
    np.testing.assert_array_equal(out[:, [0, 2]], children[:, [0, 2]])
    # backup q5' gains exactly the children whose new waypoint is outside every zone
    new_xy = np.asarray(out[:, 1, :2])
    d = np.linalg.norm(new_xy[:, None] - np.asarray(sc.zones_xy), axis=-1)
    outside = np.all(d >= np.asarray(sc.zones_r), axis=1)
    np.testing.assert_array_equal(np.asarray(q5b[:, 1]), outside)
    np.testing.assert_array_equal(np.asarray(q3b), np.asarray(ok))


def _parent_index(info, parents):
    """The parent each child's x_r came from (x_r equals that parent's waypoint j exactly)."""
    pw = np.asarray(parents)[:, 1, :2]
    xr = np.asarray(info["xr"])
    return [int(np.argmin(np.linalg.norm(pw - v, axis=1))) for v in xr]


def test_nofly_angle_reading_bearing_from_centre():
    """theta = bearing of the waypoint from the centre: a waypoint due east of the centre
    (theta = 0.01) gets angles N(0,1) * 0.01 or pi + N(0,1) * 0.01, i.e. within a few
    hundredths of the east or west end of the horizontal diameter, each about half the time."""
    sc = tiny_scenario(ZONES)  # nearest: zone (250, 60) r 30
    n = N_TINY
    wp = np.array([250.0 + 10.0 * math.cos(0.01), 60.0 + 10.0 * math.sin(0.01)])
    children = population_paths(jax.random.key(4), n, sc).at[:, 1, :2].set(wp)
    ok = full(n, 3, True)
    bad = ok.at[:, 1].set(False)
    _, _, _, info = step(jax.random.key(5), children, children, ok, bad, ok, bad,
                         jnp.bool_(False), sc, P)
    rel = np.asarray(info["xp"]) - np.array([250.0, 60.0])
    a = np.arctan2(rel[:, 1], rel[:, 0])
    assert np.all(np.abs(np.sin(a)) < 0.06)
    east = np.mean(np.cos(a) > 0)
    assert 0.4 < east < 0.6


def test_nofly_member_and_backup_rules():
    sc = tiny_scenario(ZONES)
    n = N_TINY
    children = population_paths(jax.random.key(6), n, sc).at[:, 1, :2].set(jnp.array([110.0, 100.0]))
    children = children.at[:, 1, :2].add(jax.random.uniform(jax.random.key(7), (n, 2)))
    ok = full(n, 3, True)
    # q5(1) = {2, 5}: every violating child takes member 2's or 5's waypoint
    q5 = ok.at[:, 1].set(False).at[jnp.array([2, 5]), 1].set(True)
    _, _, _, info = step(jax.random.key(8), children, children, ok, q5, ok, q5,
                         jnp.bool_(False), sc, P)
    rule = np.asarray(info["rule"])
    others = np.setdiff1d(np.arange(n), [2, 5])
    assert np.all(rule[others] == uv.RULE_MEMBER)
    assert np.all(rule[[2, 5]] == uv.RULE_LINE)  # members satisfy: Formula 17
    xp = np.asarray(info["xp"])[others]
    cand = np.asarray(children)[[2, 5], 1, :2]
    hit = np.min(np.linalg.norm(xp[:, None] - cand, axis=-1), axis=1)
    assert np.all(hit == 0.0)
    assert len(np.unique(xp[:, 0])) == 2  # both members get drawn
    # q5(1) empty, q5'(1) = the first m children: backup drawn with prob exp(-3 m / N)
    m = 30
    q5 = ok.at[:, 1].set(False)
    q5b = q5.at[:m, 1].set(True)
    for complement, p in ((False, math.exp(-3 * m / n)), (True, 1 - math.exp(-3 * m / n))):
        params = P._replace(backup_complement=complement)
        _, _, _, info = step(jax.random.key(9), children, children, ok, q5, ok, q5b,
                             jnp.bool_(False), sc, params)
        rule = np.asarray(info["rule"])[m:]
        assert set(np.unique(rule)) <= {uv.RULE_BACKUP, uv.RULE_NOFLY}
        frac = np.mean(rule == uv.RULE_BACKUP)
        assert abs(frac - p) < 4 * math.sqrt(p * (1 - p) / (n - m)) + 0.01, (complement, frac, p)
        sel = np.asarray(info["xp"])[m:][rule == uv.RULE_BACKUP]
        pool = np.asarray(children)[:m, 1, :2]
        assert np.all(np.min(np.linalg.norm(sel[:, None] - pool, axis=-1), axis=1) == 0.0)


def test_terrain_rules():
    sc = tiny_scenario(ZONES)  # no-fly satisfied by the masks
    n = N_TINY
    children = population_paths(jax.random.key(10), n, sc)
    parents = population_paths(jax.random.key(11), n, sc)
    ok = full(n, 3, True)
    bad = ok.at[:, 1].set(False)
    # nobody clears the terrain at j = 1: Formula 19, Gaussian around the waypoint
    out, q3b, q5b, info = step(jax.random.key(12), children, parents, bad, ok, bad, ok,
                               jnp.bool_(False), sc, P)
    assert np.all(np.asarray(info["rule"]) == uv.RULE_TERRAIN)
    dev = np.asarray(info["xp"]) - np.asarray(info["x"])
    sigma = P.sigma_terrain * 300.0
    assert np.all(np.abs(dev.mean(axis=0)) < 4 * sigma / math.sqrt(n))
    np.testing.assert_allclose(dev.std(axis=0), sigma, rtol=0.15)
    np.testing.assert_allclose(out[:, 1], expected_new(info["xp"], info["xr"], info["x"], sc),
                               rtol=1e-5, atol=1e-4)
    # z' = map + h_min clears the terrain by construction: every child joins q3'(1)
    assert np.all(np.asarray(q3b[:, 1]))
    # q3(1) = {0}, q3'(1) = {0, 1}: line 21 as printed draws from q3'(1), the symmetric
    # reading from q3(1) only
    q3 = bad.at[0, 1].set(True)
    q3b = q3.at[1, 1].set(True)
    for literal, pool in ((True, [0, 1]), (False, [0])):
        params = P._replace(terrain_member_backup=literal)
        _, _, _, info = step(jax.random.key(13), children, parents, q3, ok, q3b, ok,
                             jnp.bool_(False), sc, params)
        rule = np.asarray(info["rule"])[2:]
        assert np.all(rule == (uv.RULE_BACKUP if literal else uv.RULE_MEMBER))
        xp = np.asarray(info["xp"])[2:]
        cand = np.asarray(children)[pool, 1, :2]
        assert np.all(np.min(np.linalg.norm(xp[:, None] - cand, axis=-1), axis=1) == 0.0)
        assert len(np.unique(xp[:, 0])) == len(pool)


def test_nofly_preferred_over_terrain_and_satisfied_uses_line():
    sc = tiny_scenario(ZONES)
    n = N_TINY
    children = population_paths(jax.random.key(14), n, sc)
    ok = full(n, 3, True)
    bad = ok.at[:, 1].set(False)
    # both violated everywhere: the no-fly rule wins
    _, _, _, info = step(jax.random.key(15), children, children, bad, bad, bad, bad,
                         jnp.bool_(False), sc, P)
    assert np.all(np.asarray(info["rule"]) == uv.RULE_NOFLY)
    # no-fly satisfied; terrain satisfied by 0-3 only: 0-3 take the line (Formula 17),
    # 4-7 draw from q3'(1) (q3(1) non-empty; printed line 21)
    q3 = bad.at[jnp.arange(4), 1].set(True)
    _, _, _, info = step(jax.random.key(15), children, children, q3, ok, q3, ok,
                         jnp.bool_(False), sc, P)
    np.testing.assert_array_equal(np.asarray(info["rule"]), [0] * 4 + [4] * (n - 4))


def test_push_uses_midpoint_only(s3_run):
    sc, children, parents, _, _ = s3_run
    n = children.shape[0]
    none = full(n, 20, False)  # everything violates: push must still use Formula 17
    out, q3b, q5b, info = step(jax.random.key(18), children, parents, none, none, none, none,
                               jnp.bool_(True), sc, P)
    assert np.all(np.asarray(info["rule"]) == uv.RULE_LINE)
    j = np.asarray(info["j"])
    c = np.asarray(children)
    mid = 0.5 * (c[np.arange(n), j - 1, :2] + c[np.arange(n), j + 1, :2])
    np.testing.assert_allclose(np.asarray(info["xp"]), mid, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(info["x"]), c[np.arange(n), j, :2])
    np.testing.assert_allclose(out[np.arange(n), j], expected_new(mid, info["xr"], info["x"], sc),
                               rtol=1e-5, atol=1e-4)
    assert not np.any(np.asarray(q3b)) and not np.any(np.asarray(q5b))
    # x_r is the j-th waypoint of a parent other than index i
    pidx = [int(np.argmin(np.linalg.norm(np.asarray(parents)[:, ji, :2] - v, axis=1)))
            for ji, v in zip(j, np.asarray(info["xr"]), strict=True)]
    np.testing.assert_allclose(np.asarray(info["xr"]), np.asarray(parents)[pidx, j, :2])
    assert all(p != i for i, p in enumerate(pidx))


@pytest.fixture(scope="module")
def s3_run():
    """scenario3, random children and parents, the loop compared with its own steps."""
    sc = scenarios.get("scenario3")
    n = 64
    children = population_paths(jax.random.key(20), n, sc)
    parents = population_paths(jax.random.key(21), n, sc)
    rng = np.random.default_rng(3)
    q3 = jnp.asarray(rng.random((n, 20)) < 0.5).at[:, 0].set(True)
    q5 = jnp.asarray(rng.random((n, 20)) < 0.5).at[:, 0].set(True)
    return sc, children, parents, q3, q5


@pytest.mark.parametrize("push", [True, False])
def test_loop_equals_sequential_steps_and_counts(s3_run, push):
    sc, children, parents, q3, q5 = s3_run
    key = jax.random.key(22)
    out = mutate(key, children, parents, q3, q5, jnp.bool_(push), sc, P)
    n_draws = uv.n_mutations(20, P.local_rate)
    assert n_draws == 10
    paths, q3b, q5b = children, q3, q5
    js = []
    for t in range(n_draws):
        paths, q3b, q5b, info = step(jax.random.fold_in(key, t), paths, parents, q3, q5, q3b,
                                     q5b, jnp.bool_(push), sc, P)
        js.append(np.asarray(info["j"]))
    np.testing.assert_allclose(out, paths, rtol=1e-6, atol=1e-5)
    js = np.stack(js, axis=1)
    assert js.min() >= 1 and js.max() <= 18
    changed = np.any(np.asarray(out) != np.asarray(children), axis=-1)
    assert not changed[:, [0, 19]].any()
    distinct = np.array([len(set(r)) for r in js])
    # each drawn waypoint moves (a.s.), nothing else does: changed count = distinct draws
    np.testing.assert_array_equal(changed.sum(axis=1), distinct)
    expected = 18 * (1 - (17 / 18) ** 10)  # draws with replacement over 18 free waypoints
    assert abs(distinct.mean() - expected) < 0.5
    # bounds
    o = np.asarray(out)
    assert np.all(o >= np.asarray(sc.lower) - 1e-4) and np.all(o <= np.asarray(sc.upper) + 1e-4)
    assert np.all(np.isfinite(o))


def test_single_point_crossover_structure():
    n, n_w = 500, 20
    a = jnp.zeros((n, n_w, 2))
    b = jnp.ones((n, n_w, 2))
    c = np.asarray(uv.single_point_crossover(jax.random.key(30), a, b))[..., 0]
    assert np.all(c[:, 0] == 0) and np.all(c[:, -1] == 0)
    free = c[:, 1:-1]
    cut = (free == 0).sum(axis=1)
    # a prefix from a, then b: one switch, each parent gives >= 1 free waypoint
    np.testing.assert_array_equal(free, (np.arange(18)[None, :] >= cut[:, None]).astype(float))
    assert cut.min() == 1 and cut.max() == 17
    assert len(np.unique(cut)) == 17


def _parents(sc, key, n, satisfied: bool):
    x = to_decisions(population_paths(key, n, sc))
    seg = jnp.zeros((n, 19)) if satisfied else jnp.ones((n, 19))
    return Population(x=x, f=jnp.zeros((n, 2)), g=jnp.zeros((n, 5)),
                      cv=jax.random.uniform(jax.random.fold_in(key, 1), (n,)),
                      aux={"segment_terrain": seg, "segment_nofly": seg})


def test_uav_offspring_properties():
    sc = scenarios.get("scenario3")
    n = 32
    key = jax.random.key(40)
    good = _parents(sc, jax.random.key(41), n, satisfied=True)
    bad = good._replace(aux={k: jnp.ones_like(v) for k, v in good.aux.items()})
    out_pull = offspring(key, good, jnp.bool_(False), sc, params=P)
    out_push = offspring(key, good, jnp.bool_(True), sc, params=P)
    # masks all satisfied: pull takes the same draws and rules as push (Formula 17 only)
    np.testing.assert_array_equal(out_pull, out_push)
    # everything violated: pull takes the constraint rules instead
    out_bad = offspring(key, bad, jnp.bool_(False), sc, params=P)
    assert not np.array_equal(out_bad, out_pull)
    # same key, same result; a different key, different children
    np.testing.assert_array_equal(out_bad, offspring(key, bad, jnp.bool_(False), sc, params=P))
    assert not np.array_equal(out_bad, offspring(jax.random.key(1), bad, jnp.bool_(False), sc,
                                                 params=P))
    lo, hi = (np.tile(np.asarray(v), 18) for v in (sc.lower, sc.upper))
    for o in (out_pull, out_bad):
        o = np.asarray(o)
        assert o.shape == (n, 54) and np.all(np.isfinite(o))
        assert np.all(o >= lo - 1e-4) and np.all(o <= hi + 1e-4)
    # every child's unmutated free waypoints come from its two mating parents
    ia = jnp.arange(n)
    ib = (ia + 1) % n
    out = np.asarray(offspring(key, bad, jnp.bool_(False), sc, params=P, mating=(ia, ib)))
    cp = np.asarray(to_path(out, sc))
    pp = np.asarray(to_path(bad.x, sc))
    both = 0
    for i in range(n):
        from_a = np.all(cp[i] == pp[ia[i]], axis=-1)[1:-1]
        from_b = np.all(cp[i] == pp[ib[i]], axis=-1)[1:-1]
        kept = from_a | from_b
        assert kept.sum() >= 18 - 10
        # a-prefix then b-suffix among kept waypoints (an empty side bounds nothing)
        la = np.where(from_a)[0]
        lb = np.where(from_b)[0]
        assert la.max(initial=-1) < lb.min(initial=18), (i, la, lb)
        both += bool(la.size and lb.size)
    # most children keep waypoints of both parents, so the order is checked, not vacuous
    assert both >= n // 2, both


def test_vmap_over_keys_equals_loop():
    sc = scenarios.get("scenario3")
    n = 32  # the shape of test_uav_offspring_properties: its compiled function is reused
    pop = _parents(sc, jax.random.key(50), n, satisfied=False)
    keys = jax.random.split(jax.random.key(51), 3)
    f = jax.jit(jax.vmap(lambda k: uv.uav_offspring(k, pop, jnp.bool_(False), sc, P)))
    batched = np.asarray(f(keys))
    for b, k in zip(batched, keys, strict=True):
        np.testing.assert_allclose(b, offspring(k, pop, jnp.bool_(False), sc, params=P),
                                   rtol=1e-6, atol=1e-5)


@pytest.mark.parametrize("model", ["paper", "safe"])
def test_segment_altitude_clears_both_adjacent_segments(model):
    """The default altitude rule: after a draw, every terrain sample of the two segments that
    meet at the mutated waypoint clears what the model requires (h_min; in the safe model
    plus its between-sample margin), checked by the model's own evaluate, unless the needed
    altitude is above the ceiling; and it is never below map + h_min."""
    from uavjax import problem as uav_problem
    from uavjax.terrain_bounds import FLOAT_MARGIN, segment_margin

    sc = scenarios.get("scenario1", model)
    n = 64
    params = uv.PMParams()  # altitude="segment"
    children = population_paths(jax.random.key(11), n, sc)
    parents = population_paths(jax.random.key(12), n, sc)
    ok = full(n, sc.n_waypoints, True)
    out, _, _, info = step(jax.random.key(13), children, parents, ok, ok, ok, ok,
                           jnp.bool_(True), sc, params)
    out = np.asarray(out)
    j = np.asarray(info["j"])
    rows = np.arange(n)
    w = out[rows, j]
    ground = np.asarray(height(w[:, 0], w[:, 1], sc.terrain))
    assert np.all(w[:, 2] >= np.minimum(ground + float(sc.h_min), float(sc.upper[2])) - 1e-5)
    seg = np.asarray(uav_problem.evaluate(jnp.asarray(out), sc).segment_terrain)
    below_ceiling = w[:, 2] < float(sc.upper[2]) - 1e-4
    # segment j-1 ends at waypoint j, segment j starts there; the latter's last sample is
    # waypoint j+1 itself, which the rule cannot move: count it only where that one clears
    nxt = out[rows, j + 1]
    h_nxt = np.asarray(height(nxt[:, 0], nxt[:, 1], sc.terrain))
    need = float(sc.h_min)
    if model == "safe":
        m = np.asarray(segment_margin(jnp.asarray(w[:, :2]), jnp.asarray(nxt[:, :2]), sc.terrain,
                                      sc.n_samples_safe))
        need = need + m + FLOAT_MARGIN * np.maximum(1.0, np.abs(h_nxt) + float(sc.h_min))
    nxt_ok = nxt[:, 2] - h_nxt >= need
    # The safe model also samples segment j-1 at its start, waypoint j-1, which the rule
    # cannot move either: count segment j-1 only where that one clears.
    prv = out[rows, j - 1]
    h_prv = np.asarray(height(prv[:, 0], prv[:, 1], sc.terrain))
    prv_ok = np.ones(n, bool)
    if model == "safe":
        m = np.asarray(segment_margin(jnp.asarray(prv[:, :2]), jnp.asarray(w[:, :2]), sc.terrain,
                                      sc.n_samples_safe))
        req = np.where(j - 1 == 0, 0.0, float(sc.h_min))
        prv_ok = prv[:, 2] - h_prv >= req + m + FLOAT_MARGIN * np.maximum(1.0, np.abs(h_prv) + float(sc.h_min))
    assert np.all(seg[rows, j - 1][below_ceiling & prv_ok] == 0.0)
    assert (below_ceiling & prv_ok).sum() > 4
    assert np.all(seg[rows, j][below_ceiling & nxt_ok] == 0.0)
    assert (below_ceiling & nxt_ok).sum() > 4
    assert below_ceiling.sum() > n // 4  # the check is not vacuous


def test_member_pick_is_kth_true_of_its_column():
    """The binary-search pick equals a brute-force scan for the k-th True member."""
    rng = np.random.default_rng(11)
    n, n_w = 40, 6
    masks = rng.random((3, n, n_w)) < np.array([0.0, 0.1, 0.7])[:, None, None]
    masks[1, :, 2] = False  # an empty column in a non-empty pool
    csum = jax.jit(uv._running_counts)(jnp.asarray(masks))
    np.testing.assert_array_equal(csum[:, -1], masks.sum(axis=1))
    pool = rng.integers(0, 3, 500)
    j = rng.integers(0, n_w, 500)
    u = rng.random(500).astype(np.float32)
    got = np.asarray(jax.jit(uv._pick)(csum, jnp.asarray(pool), jnp.asarray(j), jnp.asarray(u)))
    for i in range(500):
        members = np.flatnonzero(masks[pool[i], :, j[i]])
        if members.size == 0:
            assert got[i] == 0
        else:
            k = min(int(np.floor(u[i] * members.size)), members.size - 1)
            assert got[i] == members[k]


def test_running_counts_equal_cumsum_for_any_population_size():
    """The two-level running counts against NumPy's cumsum, for sizes that fill their blocks
    exactly, leave the last block short, and degenerate (one member)."""
    rng = np.random.default_rng(12)
    for n in (1, 7, 100):
        masks = rng.random((3, n, 5)) < 0.4
        got = np.asarray(jax.jit(uv._running_counts)(jnp.asarray(masks)))
        np.testing.assert_array_equal(got, np.cumsum(masks, axis=1, dtype=np.int32), err_msg=n)


def _random_calls(key):
    """One call of each kind the offspring makes, from one key."""
    kj, kr, k18, k19 = jax.random.split(key, 4)
    k1, k2 = jax.random.split(k18)
    return [jax.random.randint(kj, (33,), 1, 19), jax.random.randint(kr, (3, 5), 0, 99),
            jax.random.uniform(k1, (17,)), jax.random.normal(k2, (9, 2)),
            jax.random.bernoulli(k19, 0.3, (21,)),
            jax.random.key_data(jax.random.fold_in(k18, 1)),
            jax.random.key_data(jax.random.split(k19, 3))]


_calls = jax.jit(jax.vmap(_random_calls))
_calls_unrolled = jax.jit(jax.vmap(lambda k: _random_calls(uv._unrolled_key(k))))


def test_unrolled_key_draws_the_same_bits():
    """The mutation's generator (the threefry hash unrolled) gives every number that
    jax.random gives for the same key, under jit and vmap; a typed key keeps its data."""
    raw = jax.random.split(jax.random.PRNGKey(5), 64)
    plain = _calls(raw)
    for a, b in zip(plain, _calls_unrolled(raw), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert not np.array_equal(plain[2][0], plain[2][1])  # the keys differ
    typed = uv._unrolled_key(jax.random.wrap_key_data(raw[0]))  # a typed key: same data
    assert jax.random.key_impl(typed) != jax.random.key_impl(jax.random.key(0))
    np.testing.assert_array_equal(np.asarray(jax.random.key_data(typed)), np.asarray(raw[0]))
    other = jax.random.key(0, impl="rbg")  # another generator is left as it is
    assert jax.random.key_impl(uv._unrolled_key(other)) == jax.random.key_impl(other)


def test_zone_rules_against_numpy():
    """Formula 18's circle point and the outside-every-zone test against a NumPy transcription,
    with a padding zone (radius 0) that must never be chosen."""
    sc = tiny_scenario(ZONES + ((0.0, 0.0, 0.0),))
    n = 64
    rng = np.random.default_rng(13)
    xy = np.concatenate([rng.uniform(60, 290, (n - 4, 2)), [[100.0, 100.0], [250.0, 60.0],
                                                            [145.0, 100.0], [0.0, 0.0]]])
    xy = xy.astype(np.float32)
    u, g = rng.random(n).astype(np.float32), rng.standard_normal(n).astype(np.float32)
    got = np.asarray(jax.jit(uv._zone_point, static_argnums=(3,))(u, g, jnp.asarray(xy), sc, 1.0))
    c, r = np.asarray(sc.zones_xy, np.float64), np.asarray(sc.zones_r, np.float64)
    d = np.linalg.norm(xy[:, None, :] - c, axis=-1)
    ratio = np.where(r > 0, d / np.where(r > 0, r, 1.0), np.inf)
    k = np.argmin(ratio, axis=1)
    assert set(k) == {0, 1, 2} and not np.any(k == 3)
    theta = np.arctan2(xy[:, 1] - c[k, 1], xy[:, 0] - c[k, 0])
    a = np.where(u > 0.5, 0.0, np.pi) + g * theta
    want = c[k] + r[k][:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-3)
    outside = np.asarray(jax.jit(uv._outside_zones)(jnp.asarray(xy), sc))
    np.testing.assert_array_equal(outside, np.all((d >= r) | (r == 0), axis=1))
    assert outside.any() and not outside.all()


def _lowest_clear_altitude(prev, nxt, new_xy, j, sc, margins):
    """Brute force in float64: bisect for the lowest altitude of the middle waypoint at which
    every terrain sample of both segments clears its requirement (h_min; 0 on the safe
    model's launch leg before its end; plus the safe model's margins), with the altitude
    linear along each segment."""
    from uavjax.terrain_bounds import FLOAT_MARGIN, height64, to64

    safe = sc.constraint_model == "safe"
    n_m = sc.n_samples_safe if safe else sc.n_samples
    t64 = to64(sc.terrain)
    h_min = float(sc.h_min)
    t = np.arange(1, n_m + 1) / n_m
    t_out = np.concatenate([[0.0], t[:-1]]) if safe else t[:-1]
    p_in = prev[:, None, :2] + t[None, :, None] * (new_xy[:, None] - prev[:, None, :2])
    p_out = new_xy[:, None] + t_out[None, :, None] * (nxt[:, None, :2] - new_xy[:, None])
    h_in = height64(p_in[..., 0], p_in[..., 1], t64)
    h_out = height64(p_out[..., 0], p_out[..., 1], t64)
    req_in = np.where((j[:, None] == 1) & safe & (t[None] < 1.0), 0.0, h_min) + h_in
    req_out = h_min + h_out
    if safe:
        req_in = req_in + margins[0][:, None] + FLOAT_MARGIN * np.maximum(1.0, np.abs(h_in) + h_min)
        req_out = req_out + margins[1][:, None] + FLOAT_MARGIN * np.maximum(1.0, np.abs(h_out) + h_min)

    def clear(z):
        alt_in = prev[:, 2:3] + t[None] * (z[:, None] - prev[:, 2:3])
        alt_out = z[:, None] + t_out[None] * (nxt[:, 2:3] - z[:, None])
        return np.all(alt_in >= req_in, axis=1) & np.all(alt_out >= req_out, axis=1)

    lo, hi = np.full(len(j), -1e3), np.full(len(j), 1e3)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        ok = clear(mid)
        hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid)
    return hi


_segment_altitude = jax.jit(uv._segment_altitude, static_argnums=(4,))


@pytest.mark.parametrize("model", ["paper", "safe"])
def test_segment_altitude_is_the_lowest_clear_altitude(model):
    """The altitude rule's closed form against a bisection on the clearance of every sample
    (half the draws at j = 1, where the safe model's launch leg only needs to clear the
    ground). Would fail if the rule dropped the launch-leg exception, a sample, or a margin."""
    from uavjax.terrain_bounds import segment_margin

    sc = scenarios.get("scenario1", model)
    n = 64
    paths = np.asarray(population_paths(jax.random.key(14), n, sc), np.float64)
    j = np.where(np.arange(n) % 2 == 0, 1, 1 + np.arange(n) % 17)
    rows = np.arange(n)
    prev, nxt = paths[rows, j - 1], paths[rows, j + 1]
    new_xy = np.random.default_rng(15).uniform(20, 280, (n, 2))
    f32 = [jnp.asarray(a, jnp.float32) for a in (prev, nxt, new_xy)]
    got = np.asarray(_segment_altitude(f32[0], f32[1], jnp.asarray(j), f32[2], sc))
    margins = [np.asarray(segment_margin(a, b, sc.terrain, sc.n_samples_safe), np.float64)
               for a, b in ((f32[0][:, :2], f32[2]), (f32[2], f32[1][:, :2]))]
    want = _lowest_clear_altitude(np.asarray(f32[0], np.float64), np.asarray(f32[1], np.float64),
                                  np.asarray(f32[2], np.float64), j, sc, margins)
    err = np.abs(got - want) / (1 + np.abs(want))
    assert err.max() < 1e-4, (err.max(), int(np.argmax(err)))
    # the draws at j = 1 are where the launch leg matters: a case that reaches it
    assert np.ptp(got[j == 1]) > 0.1
