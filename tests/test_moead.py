"""MOEA/D-PPS (PlatEMO PPS.m): replacement rule and archive against NumPy transcriptions,
convergence on ZDT1 and CONSTR, determinism and vmap equivalence.

Convergence limits: twice the median IGD of a pymoo 0.6 algorithm on the same budget
(N = 40, 100 generations, 10 seeds): MOEAD on ZDT1, NSGA-II on CONSTR (pymoo's MOEAD refuses
constraints), measured by ``scripts/thresholds.py`` (``results/thresholds/thresholds.md``).
The median of 3 runs must stay below it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import convergence_limit, igd, scan_runner

from uavjax.engine import benchmarks
from uavjax.engine.core import Population
from uavjax.engine.moead import archive_update, make_pps

GENS = 100


@pytest.fixture(scope="module")
def zdt1_runs():
    alg = make_pps(benchmarks.zdt1(10), 40, GENS)
    one = scan_runner(alg, GENS)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    run = jax.jit(jax.vmap(one))
    pops, recs = run(keys)
    return run, keys, pops, recs


@pytest.fixture(scope="module")
def constr_runs():
    alg = make_pps(benchmarks.constr(), 40, GENS)
    keys = jax.random.split(jax.random.PRNGKey(1), 3)
    return jax.jit(jax.vmap(scan_runner(alg, GENS)))(keys)


def test_zdt1_converges(zdt1_runs):
    _, _, pops, recs = zdt1_runs
    front = benchmarks.zdt1_front()
    igds = [igd(np.asarray(pops.f[r]), front) for r in range(3)]
    assert np.median(igds) < convergence_limit("test_moead::zdt1"), igds
    assert (np.asarray(recs["archive_size"][:, -1]) == 40).all()


def test_constr_converges_and_pps_runs_its_stages(constr_runs):
    pops, recs = constr_runs
    front = benchmarks.constr_front()
    cv = np.asarray(pops.cv)
    assert (cv <= 0).all()  # the archive is full of feasible members
    igds = [igd(np.asarray(pops.f[r]), front) for r in range(3)]
    assert np.median(igds) < convergence_limit("test_moead::constr"), igds
    push = np.asarray(recs["push"])
    eps = np.asarray(recs["epsilon"])
    for r in range(3):
        switch = int(np.argmin(push[r]))  # first generation (0-based) in pull
        assert push[r, 0] and not push[r, -1] and switch >= 19  # r_T exists from T = l = 20
        assert eps[r, switch] > 0
        assert (eps[r, 89:] == 0).all()  # T >= T_c = 0.9 * 100 (T is the 1-based index)
        assert (eps[r, :switch] == 0).all()


def test_runs_are_independent_and_deterministic(zdt1_runs):
    # The same compiled sweep on the keys in reverse order: run i must not depend on its
    # neighbours in the batch, and the same key must give the same run. (That a vmapped run
    # equals an unbatched one is the runner's test.)
    run, keys, pops, recs = zdt1_runs
    pops_r, recs_r = run(keys[::-1])
    for u, v in zip(jax.tree_util.tree_leaves((pops, recs)), jax.tree_util.tree_leaves((pops_r, recs_r)), strict=True):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v)[::-1])


# --- one generation against a NumPy transcription of PPS.m's loop --------------------------


def _np_generation(x0, f0, cv0, z0, W, xo, fo, cvo, push, eps, nr):
    """PlatEMO PPS.m's per-subproblem loop with the mating pool = every subproblem.

    With ``nr >= N`` the order of the pool does not matter: every subproblem that satisfies
    the rule is replaced.
    """
    x, f, cv, z = x0.copy(), f0.copy(), cv0.copy(), z0.copy()
    for i in range(len(x)):
        z = np.minimum(z, fo[i])
        g_old = np.max(np.abs(f - z) * W, axis=1)
        g_new = np.max(np.abs(fo[i] - z) * W, axis=1)
        if push:
            rep = g_old >= g_new
        else:
            rep = ((g_old >= g_new) & (((cv <= eps) & (cvo[i] <= eps)) | (cv == cvo[i]))) | (cvo[i] < cv)
        x[rep], f[rep], cv[rep] = xo[i], fo[i], cvo[i]
    return x, f, cv, z


def _np_epsilon(cv, eps_prev, tau=0.05, alpha=0.95):
    """PlatEMO PPS.m's epsilon update in the pull stage, one generation after a switch that set
    ``epsilon(0) = 0`` (so the ramp branch gives 0): ``(1 - tao) epsilon`` while the feasible
    share is below ``alpha``. ``tao = 0.05`` and ``alpha = 0.95`` are PPS.m's constants."""
    rf = np.mean(cv <= 0)
    return (1 - tau) * eps_prev if rf < alpha else 0.0


@pytest.mark.parametrize("pull", [False, True])
def test_replacement_rule_matches_platemo(pull):
    prob = benchmarks.constr()
    n = 6

    def variation(key, pop, ctx):
        # deterministic offspring: a reflected, shrunk copy of the population
        return 0.5 * (pop.x[::-1] + jnp.array([0.55, 2.5]))

    alg = make_pps(prob, n, 50, T=n, neighbour_prob=1.0, nr=n, variation=variation)
    s = jax.jit(alg.init)(jax.random.PRNGKey(3), None)  # one program, not one per operation
    if pull:  # pretend the switch happened; the update then applies Formula 15 to eps = 2
        s = s._replace(handler=s.handler._replace(push=jnp.bool_(False), epsilon=jnp.float32(2.0)))
    s1 = jax.jit(alg.step)(s, jax.random.PRNGKey(4))
    assert bool(s1.handler.push) == (not pull)
    xo = np.asarray(variation(None, s.pop, None))
    off = jax.jit(prob.evaluate)(jnp.asarray(xo))
    from uavjax.engine.refpoints import das_dennis

    W = das_dennis(n, 2)[0]
    cv0 = np.asarray(s.pop.cv)
    eps = _np_epsilon(cv0, 2.0) if pull else 0.0
    if pull:
        # the step computed the same epsilon, and it splits the population: the rule's
        # epsilon terms decide some replacements
        assert float(s1.handler.epsilon) == pytest.approx(eps, rel=1e-6)
        assert (cv0 <= eps).any() and (cv0 > eps).any(), (cv0, eps)
    x, f, cv, z = _np_generation(np.asarray(s.pop.x), np.asarray(s.pop.f), cv0,
                                 np.asarray(s.z), W, xo, np.asarray(off.f), np.asarray(off.cv),
                                 not pull, eps, n)
    np.testing.assert_allclose(np.asarray(s1.pop.x), x, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s1.pop.cv), cv, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(s1.z), z, rtol=1e-6)
    assert not np.array_equal(x, np.asarray(s.pop.x))  # the case exercises replacement


# --- the archive ------------------------------------------------------------------------------


def _np_crowding(F):
    n, m = F.shape
    d = np.zeros(n)
    if n <= 2:
        return np.full(n, np.inf)
    for j in range(m):
        o = np.argsort(F[:, j], kind="stable")
        rng = F[o[-1], j] - F[o[0], j]
        d[o[0]] = d[o[-1]] = np.inf
        for k in range(1, n - 1):
            if rng > 0:
                d[o[k]] += (F[o[k + 1], j] - F[o[k - 1], j]) / rng
    return d


def _np_archive(x, F, cv, valid, cap):
    ok = valid & (cv <= 0)
    seen = set()
    for i in range(len(x)):
        if ok[i]:
            key = tuple(x[i])
            if key in seen:
                ok[i] = False
            seen.add(key)
    idx = np.flatnonzero(ok)
    front = [i for i in idx if not any(
        np.all(F[j] <= F[i]) and np.any(F[j] < F[i]) for j in idx)]
    if len(front) <= cap:
        return set(front)
    d = _np_crowding(F[front])
    return {front[k] for k in np.argsort(-d, kind="stable")[:cap]}


@pytest.mark.parametrize("seed", range(4))
def test_archive_update_matches_bruteforce(seed):
    rng = np.random.default_rng(seed)
    n, cap = 12, 6
    # points on a noisy front with ties, duplicates and infeasible members
    t = rng.random(2 * n)
    F = np.stack([t, 1 - t + 0.3 * rng.random(2 * n) * (rng.random(2 * n) < 0.3)], 1)
    F[3, 0] = F[4, 0]  # a tie in one objective
    F = F.astype(np.float32)
    x = np.concatenate([F, np.zeros((2 * n, 1))], 1).astype(np.float32)
    x[5] = x[17]
    F[5] = F[17]  # an exact duplicate across archive and population
    cv = np.where(rng.random(2 * n) < 0.2, 1.0, 0.0).astype(np.float32)
    arch_valid = rng.random(n) < 0.7
    mk = lambda s: Population(x=jnp.asarray(x[s]), f=jnp.asarray(F[s]),  # noqa: E731
                              g=jnp.asarray(cv[s, None]), cv=jnp.asarray(cv[s]))
    arch, valid = jax.jit(archive_update, static_argnums=3)(mk(slice(0, n)), jnp.asarray(arch_valid),
                                                          mk(slice(n, 2 * n)), cap)
    valid_all = np.concatenate([arch_valid, np.ones(n, bool)])
    expected = _np_archive(x, F, cv, valid_all.copy(), cap)
    got = {tuple(r) for r in np.asarray(arch.x)[np.asarray(valid)]}
    assert got == {tuple(x[i]) for i in expected}
    assert int(np.sum(valid)) == len(expected)
