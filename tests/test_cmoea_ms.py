"""CMOEA-MS: its fitness, density and selection against loop-for-loop NumPy transcriptions of
PlatEMO's ``CalCV``, ``CalSDE``, ``CalFitness`` and ``EnvironmentalSelection``; its mating
against the brute-force law of a binary tournament on the fitness; convergence on ZDT1 and
CTP1; the stage rule; determinism and vmap equivalence.

Convergence limits: twice the median IGD of pymoo 0.6's NSGA-II (pymoo has no CMOEA-MS) on
the same budget (N = 40, 100 generations, 10 seeds) on ZDT1 (n_var = 10) and CTP1 (Deb et
al. 2001, n_var = 5, two constraints, pymoo's definition; front = the upper envelope of the
constraint curves and ``exp(-f1)``), measured by ``scripts/thresholds.py``
(``results/thresholds/thresholds.md``). The median of 3 runs must stay below it.
Not used: CONSTR, where CMOEA-MS with lambda = 0.5 never reaches stage 2 (its
(SDE, CV) trade-off keeps about a quarter of the population feasible, since the unconstrained
optimum is infeasible there) and ends with IGD near 0.85; that is the algorithm's behaviour,
not a fault we test for.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import convergence_limit, ctp1, igd, scan_runner
from scipy.spatial.distance import cdist

from uavjax.engine import benchmarks
from uavjax.engine import cmoea_ms as cm

GENS = 100

# --- NumPy transcriptions of PlatEMO (loops as in the MATLAB) -------------------------------


def np_calcv(G):
    G = np.maximum(G, 0)
    cmax = G.max(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        C = G / cmax
    C[:, np.isnan(C[0])] = 0
    return C.mean(axis=1)


def np_calsde(F):
    N = len(F)
    F = (F - F.min(0)) / (F.max(0) - F.min(0))
    sde = np.zeros(N)
    for i in range(N):
        S = F.copy()
        T = np.tile(F[i], (N, 1))
        sh = F < T
        S[sh] = T[sh]
        d = np.linalg.norm(F[i] - S, axis=1)
        dk = np.sort(d)[int(np.floor(np.sqrt(N)))]  # MATLAB index floor(sqrt(N)) + 1
        sde[i] = 1 / (dk + 2)
    return sde


def np_calfitness(obj, cv=None):
    N = len(obj)
    cv = np.zeros(N) if cv is None else cv
    dom = np.zeros((N, N), bool)
    for i in range(N - 1):
        for j in range(i + 1, N):
            if cv[i] < cv[j]:
                dom[i, j] = True
            elif cv[i] > cv[j]:
                dom[j, i] = True
            else:
                k = int(np.any(obj[i] < obj[j])) - int(np.any(obj[i] > obj[j]))
                if k == 1:
                    dom[i, j] = True
                elif k == -1:
                    dom[j, i] = True
    S = dom.sum(axis=1)
    R = np.array([S[dom[:, i]].sum() for i in range(N)])
    D = cdist(obj, obj, "cosine")
    np.fill_diagonal(D, np.inf)
    D = np.sort(D, axis=1)[:, int(np.floor(np.sqrt(N))) - 1]
    return R + 1 / (D + 2)


def np_envsel(fitness, F, N):
    nxt = fitness < 1
    if nxt.sum() < N:
        rank = np.argsort(fitness, kind="stable")
        nxt[rank[:N]] = True
    elif nxt.sum() > N:
        P = F[nxt]
        K = nxt.sum() - N
        D = cdist(P, P, "cosine")
        np.fill_diagonal(D, np.inf)
        dele = np.zeros(len(P), bool)
        while dele.sum() < K:
            remain = np.flatnonzero(~dele)
            T = np.sort(D[np.ix_(remain, remain)], axis=1)
            first = np.lexsort(T.T[::-1])[0]  # sortrows, stable
            dele[remain[first]] = True
        idx = np.flatnonzero(nxt)
        nxt[idx[dele]] = False
    return np.flatnonzero(nxt)


# --- kernels ----------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_normalised_cv_and_sde_match_platemo(seed):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(30, 3)).astype(np.float32)
    G[:, 2] = -1.0  # a constraint nobody violates
    np.testing.assert_allclose(np.asarray(jax.jit(cm.normalised_cv)(jnp.asarray(G))), np_calcv(G), rtol=1e-5, atol=1e-7)
    F = rng.random((30, 3)).astype(np.float32)
    F[4] = F[9]  # duplicates: the shifted distance 0 appears twice
    np.testing.assert_allclose(np.asarray(jax.jit(cm.shift_density)(jnp.asarray(F))), np_calsde(F.astype(np.float64)),
                               rtol=1e-5)
    assert np.asarray(cm.normalised_cv(jnp.zeros((5, 0)))).tolist() == [0.0] * 5


@pytest.mark.parametrize("seed", range(3))
def test_spea2_fitness_matches_platemo(seed):
    rng = np.random.default_rng(seed)
    obj = rng.random((25, 2)).astype(np.float32)
    obj[3] = obj[7]
    cv = np.where(rng.random(25) < 0.5, 0.0, np.round(rng.random(25), 1)).astype(np.float32)
    for c in (None, cv):
        got = jax.jit(cm.spea2_fitness)(jnp.asarray(obj), None if c is None else jnp.asarray(c))
        np.testing.assert_allclose(np.asarray(got), np_calfitness(obj.astype(np.float64), c), rtol=1e-5)


@pytest.mark.parametrize("case", ["few", "many", "exact"])
def test_environmental_selection_matches_platemo(case):
    rng = np.random.default_rng({"few": 0, "many": 1, "exact": 2}[case])
    n2, n = 40, 20
    if case == "many":  # most members non-dominated: SPEA2 truncation
        t = rng.random(n2)
        F = np.stack([t, 1 - t], 1) + 0.02 * rng.random((n2, 2))
        F[rng.random(n2) < 0.2] += 0.5  # some dominated
    else:
        F = rng.random((n2, 2))
    F = F.astype(np.float32)
    fit = np_calfitness(F.astype(np.float64))
    if case == "exact":
        fit = np.where(np.arange(n2) < n, 0.5, 2.0 + rng.random(n2))
    want = np_envsel(fit, F.astype(np.float64), n)
    n_nd = int((fit < 1).sum())
    assert {"few": n_nd < n, "many": n_nd > n, "exact": n_nd == n}[case]  # the case is what it says
    got = jax.jit(cm.environmental_selection, static_argnums=2)(jnp.asarray(fit, jnp.float32),
                                                               jnp.asarray(F), n)
    np.testing.assert_array_equal(np.sort(np.asarray(got)), want)


def np_truncate(D, keep, n_keep):
    """PlatEMO ``Truncation`` on a given distance matrix (diagonal inf), loop for loop."""
    keep = keep.copy()
    while keep.sum() > n_keep:
        remain = np.flatnonzero(keep)
        T = np.sort(D[np.ix_(remain, remain)], axis=1)
        keep[remain[np.lexsort(T.T[::-1])[0]]] = False  # sortrows is stable: first on ties
    return keep


def _truncation_cases():
    rng = np.random.default_rng(5)
    t = rng.random(40)
    yield "front", np.stack([t, 1 - t], 1)
    F = rng.random((40, 2))
    F[20:] = F[:20]  # every member duplicated
    yield "pairs", F
    F = rng.random((40, 2))
    F[5:25] = F[3]  # one point 21 times
    yield "cluster", F
    yield "identical", np.ones((40, 2))
    yield "grid", np.round(rng.random((40, 2)) * 4) / 4 + 0.25  # many exact distance ties
    F = rng.random((40, 3))
    F[::4] *= 2.0  # same direction, other length: cosine distance 0
    F[7] = 0.0  # a zero vector: distance 1 to everyone
    yield "3-D", F


@pytest.mark.parametrize("name,F", list(_truncation_cases()), ids=lambda v: v if isinstance(v, str) else "")
def test_truncation_matches_sortrows(name, F):
    F = jnp.asarray(F, jnp.float32)
    D = np.asarray(jax.jit(cm.cosine_distance)(F), np.float64)
    np.fill_diagonal(D, np.inf)
    keep = np.random.default_rng(1).random(F.shape[0]) < 0.9
    truncation = jax.jit(cm.truncation, static_argnums=2)  # one program per size, not per op
    for n_keep in (5, 17, int(keep.sum()) - 1, int(keep.sum()) + 3):
        got = np.asarray(truncation(F, jnp.asarray(keep), n_keep))
        np.testing.assert_array_equal(got, np_truncate(D, keep, n_keep), err_msg=f"{name}, keep {n_keep}")


def test_truncation_under_vmap_with_a_lane_of_duplicates():
    """vmapped lanes stay independent when one lane is all duplicates (the case that used to
    make every lane walk every column), and that lane deletes the first member each time."""
    rng = np.random.default_rng(2)
    F = rng.random((4, 60, 2)).astype(np.float32)
    F[0] = F[0, :1]
    keep = jnp.ones((4, 60), bool)
    got = jax.jit(jax.vmap(lambda f, k: cm.truncation(f, k, 30)))(jnp.asarray(F), keep)
    assert np.asarray(got).sum(axis=1).tolist() == [30] * 4
    assert np.flatnonzero(np.asarray(got[0])).tolist() == list(range(30, 60))  # first on ties
    np.testing.assert_allclose(np.asarray(cm.cosine_distance(jnp.asarray(F[1]))),
                               cdist(F[1], F[1], "cosine"), atol=1e-6)


# --- mating selection ------------------------------------------------------------------------

#: Fixed SPEA2 fitnesses of 8 members, with two ties (0.4 and 2.5 twice), members non-dominated
#: (< 1) and dominated alike.
MATING_FITNESS = np.array([0.4, 2.5, 0.4, 1.0, 3.2, 0.1, 2.5, 0.7], np.float32)


def np_tournament_law(fitness):
    """Probability that each member wins one binary tournament, by brute force over the N^2
    equally likely ordered draws (with replacement): the smaller fitness wins, a tie is a
    fair coin (the rule of the module doc and of ``operators.tournament``)."""
    n = len(fitness)
    p = np.zeros(n)
    for i in range(n):
        for j in range(n):
            if fitness[i] < fitness[j]:
                p[i] += 1
            elif fitness[j] < fitness[i]:
                p[j] += 1
            else:
                p[i] += 0.5
                p[j] += 0.5
    return p / n**2


def _mating_winners(ga, fitness, draws):
    """The parents ``ga`` mated, over ``draws`` keys, read back from the children.

    Member ``k`` has every decision ``(k + 1) / (N + 1)``; with distribution indices of 1e30
    SBX's spread factor is exactly +-1 and polynomial mutation moves nothing (float32), so the
    two children of a pair are its two parents, per variable in either order: the first
    variables of all children are the pool of tournament winners.
    """
    prob = benchmarks.zdt1(4)
    n = len(fitness)
    x = np.repeat(((np.arange(n) + 1) / (n + 1))[:, None], 4, axis=1).astype(np.float32)
    pop = prob.evaluate(jnp.asarray(x))
    kids = jax.jit(jax.vmap(lambda k: ga(k, pop, jnp.asarray(fitness))))(
        jax.random.split(jax.random.PRNGKey(0), draws))
    code = np.asarray(kids)[..., 0] * (n + 1) - 1
    winners = np.rint(code).astype(int)
    np.testing.assert_allclose(code, winners, atol=1e-4)  # copies: the read-back is exact
    return winners


def test_mating_is_the_binary_tournament_on_fitness():
    from scipy import stats

    n, draws = len(MATING_FITNESS), 4000
    ga = cm._ga_offspring(benchmarks.zdt1(4), n, 1e30, 1e30)
    winners = _mating_winners(ga, MATING_FITNESS, draws)
    assert winners.shape == (draws, n)
    counts = np.bincount(winners.ravel(), minlength=n)
    want = np_tournament_law(MATING_FITNESS)
    # the law favours the fit: member 5 (best) wins 15/64 of the tournaments, member 4
    # (worst) 1/64; picking the worse parent would swap them
    assert want[5] == 15 / 64 and want[4] == 1 / 64
    assert stats.chisquare(counts, want * counts.sum()).pvalue > 1e-3, (counts / counts.sum(), want)


def test_step_mates_on_the_fitness_of_the_last_selection(monkeypatch):
    """``step`` hands mating the state's fitness (smaller is better) as it stands, not a
    recomputed or negated one. Traced only (nothing compiles): the value ``ga`` receives must
    be the very tracer of the state's ``fitness``."""
    seen = {}
    real = cm._ga_offspring

    def spy(*args):
        ga = real(*args)

        def recording(key, pop, fitness):
            seen["mated_on"] = fitness
            return ga(key, pop, fitness)

        return recording

    monkeypatch.setattr(cm, "_ga_offspring", spy)
    alg = cm.make_cmoea_ms(benchmarks.zdt1(4), 8, 10)

    def step(state, key):
        seen["state"] = state.fitness
        return alg.step(state, key)

    s0 = jax.eval_shape(alg.init, jax.random.PRNGKey(0))
    jax.make_jaxpr(step)(s0, jax.random.PRNGKey(1))
    assert seen["mated_on"] is seen["state"]


# --- whole runs -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def zdt1_runs():
    one = scan_runner(cm.make_cmoea_ms(benchmarks.zdt1(10), 40, GENS), GENS)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    run = jax.jit(jax.vmap(one))
    pops, recs = run(keys)
    return run, keys, pops, recs


def test_zdt1_converges_and_stage_rule(zdt1_runs):
    _, _, pops, recs = zdt1_runs
    igds = [igd(np.asarray(pops.f[r]), benchmarks.zdt1_front()) for r in range(3)]
    assert np.median(igds) < convergence_limit("test_cmoea_ms::zdt1"), igds
    # unconstrained: everyone feasible, so stage 2 once 10 % of the budget is spent,
    # i.e. from generation t = 9 (t + 1 >= 0.1 * 100); record r is generation t = r + 1.
    stage = np.asarray(recs["stage"])
    assert (stage[:, :8] == 1).all() and (stage[:, 8:] == 2).all()


def test_ctp1_converges():
    prob, front = ctp1()
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    pops, recs = jax.jit(jax.vmap(scan_runner(cm.make_cmoea_ms(prob, 40, GENS), GENS)))(keys)
    igds = [igd(np.asarray(pops.f[r])[np.asarray(pops.cv[r]) <= 0], front) for r in range(3)]
    assert np.median(igds) < convergence_limit("test_cmoea_ms::ctp1"), igds
    assert (np.asarray(recs["stage"])[:, -1] == 2).all()


def test_runs_are_independent_and_deterministic(zdt1_runs):
    # The same compiled sweep on the keys in reverse order: run i must not depend on its
    # neighbours in the batch, and the same key must give the same run. (That a vmapped run
    # equals an unbatched one is the runner's test.)
    run, keys, pops, recs = zdt1_runs
    pops_r, recs_r = run(keys[::-1])
    for u, v in zip(jax.tree_util.tree_leaves((pops, recs)), jax.tree_util.tree_leaves((pops_r, recs_r)), strict=True):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v)[::-1])


def test_variation_hook_receives_context():
    prob = benchmarks.zdt1(4)
    seen = {}

    def variation(key, pop, ctx):
        seen["set"] = sorted(k for k, v in ctx._asdict().items() if v is not None)
        seen["fitness_shape"] = ctx.fitness.shape
        return pop.x[::-1]  # copies: the population can only keep its own members

    alg = cm.make_cmoea_ms(prob, 8, 10, variation=variation)
    s0 = jax.jit(alg.init)(jax.random.PRNGKey(0))
    s1 = jax.jit(alg.step)(s0, jax.random.PRNGKey(1))
    assert seen["set"] == ["fitness", "push", "stage", "t"] and seen["fitness_shape"] == (8,)
    x0 = {tuple(r) for r in np.asarray(s0.pop.x)}
    assert {tuple(r) for r in np.asarray(s1.pop.x)} <= x0
    assert int(s1.t) == 1
