"""NSGA-II and NSGA-III survival against NumPy transcriptions (tests/numpy_nsga3.py)."""

from collections import Counter

import jax
import jax.numpy as jnp
import numpy as np
import numpy_nsga3 as ref
from scipy import stats

from uavjax.engine.refpoints import das_dennis, init_refpoints
from uavjax.engine.sorting import nd_rank
from uavjax.engine.survival import nsga2_select, nsga3_select

Z3, _ = das_dennis(15, 3)  # p = 4, 15 points
REFS3 = init_refpoints(Z3, 20)  # 5 invalid slots must never matter
N2, N = 40, 20
DRAWS = 3000
SUBSET_DRAWS = DRAWS  # the same key shape: _nsga3_many compiles once


_nsga3 = jax.jit(nsga3_select, static_argnums=(3, 4))
_nsga2 = jax.jit(nsga2_select, static_argnums=(3, 4))


@jax.jit
def _nsga3_many(keys, F, cv):
    return jax.vmap(lambda k: nsga3_select(k, F, cv, None, N, REFS3))(keys)


def _frequencies_numpy(F, cv, rng):
    hits = np.zeros(N2)
    fronts = ref.split_fronts(F, cv, N)
    for _ in range(DRAWS):
        hits[ref.nsga3_select(F, cv, N, Z3, rng, fronts=fronts)] += 1
    return hits / DRAWS


def _random_case(seed, constrained):
    rng = np.random.default_rng(seed)
    F = rng.random((N2, 3)).astype(np.float32)
    F /= F.sum(axis=1, keepdims=True) ** 0.5  # fronts spread over many reference lines
    cv = np.zeros(N2, np.float32)
    if constrained:
        cv = np.where(rng.random(N2) < 0.4, rng.random(N2), 0).astype(np.float32)
    return F, cv


def test_nsga3_same_selection_when_ties_cannot_occur():
    # All members mutually non-dominated (on a sphere octant): S_t = F_1, every niche count is
    # 0, and with n = the number of occupied reference lines each line gives exactly its
    # closest member. No random choice remains, so selections must be identical. (A given
    # ideal point is used here; the distribution test below covers the default.)
    rng = np.random.default_rng(7)
    n_occ, done = 10, 0
    while done < 3:
        V = np.abs(rng.normal(size=(N2, 3)))
        F = (V / np.linalg.norm(V, axis=1, keepdims=True)).astype(np.float32)
        ideal = F.min(axis=0) - 0.05
        Fn = ref.normalise(F, ideal)
        if len(np.unique(ref.perp_dist(Fn, Z3).argmin(axis=1))) != n_occ:
            continue  # keep n static: one compilation
        assert np.all(ref.brute_ranks(F) == 0)
        want = ref.nsga3_select(F, np.zeros(N2), n_occ, Z3, rng, ideal=ideal)
        got = _nsga3(jax.random.PRNGKey(done), F, jnp.zeros(N2), None, n_occ, REFS3, ideal)
        np.testing.assert_array_equal(np.asarray(got), want)
        done += 1


def test_nsga3_selection_distribution_matches_numpy():
    # The same niching up to the random tie-breaks: per-member selection frequencies over
    # 3000 draws agree with the PlatEMO transcription (binomial sd <= 0.013 for the difference;
    # tolerance about 5 sd), unconstrained and constrained.
    keys = jax.random.split(jax.random.PRNGKey(11), DRAWS)
    rng = np.random.default_rng(0)
    for seed, constrained in [(1, False), (2, True)]:
        F, cv = _random_case(seed, constrained)
        sel = np.asarray(_nsga3_many(keys, F, cv))
        assert all(len(np.unique(s)) == N for s in sel[:50])
        got = np.bincount(sel.ravel(), minlength=N2) / DRAWS
        want = _frequencies_numpy(F, cv, rng)
        # The case must actually exercise random choices.
        assert np.sum((want > 0.02) & (want < 0.98)) >= 3
        np.testing.assert_allclose(got, want, atol=0.06)
        if seed == 2:  # vmap over keys equals one call per key
            for i in range(3):
                one = _nsga3(keys[i], F, cv, None, N, REFS3)
                np.testing.assert_array_equal(sel[i], np.asarray(one))
        # Members of the fronts before the last are always kept.
        ranks = ref.brute_ranks(ref.constrained(F, cv))
        last = np.sort(ranks)[N - 1]
        assert np.all(got[ranks < last] == 1.0)
        assert np.all(got[ranks > last] == 0.0)


def _subset_counts(sel):
    return Counter(tuple(np.sort(s)) for s in np.asarray(sel))


def _homogeneity_p(a: Counter, b: Counter) -> float:
    """Chi-square test that two samples of selected subsets come from one distribution
    (subsets expected fewer than 5 times in either sample are pooled into one category)."""
    keys = sorted(set(a) | set(b))
    table = np.array([[a[k] for k in keys], [b[k] for k in keys]], float)
    expected = table.sum(axis=0) * table.sum(axis=1, keepdims=True) / table.sum()
    big = np.all(expected >= 5, axis=0)
    table = np.concatenate([table[:, big], table[:, ~big].sum(axis=1, keepdims=True)], axis=1)
    table = table[:, table.sum(axis=0) > 0]
    return stats.chi2_contingency(table).pvalue


def test_niching_subsets_equal_in_distribution_to_sequential():
    # The one-pass niching against the sequential procedure (PlatEMO's LastSelection, in
    # NumPy): the whole selected subset, not only per-member rates, has the same distribution.
    # Cases: K = 3 of a 17-member last front; a constrained case with K = 7; no earlier front
    # (every rho0 = 0, K = 20 of 25, so the closest-first picks and several levels matter).
    keys = jax.random.split(jax.random.PRNGKey(5), SUBSET_DRAWS)
    rng = np.random.default_rng(4)
    for seed, constrained in [(2, False), (10, True), (16, False)]:
        F, cv = _random_case(seed, constrained)
        got = _subset_counts(_nsga3_many(keys, F, cv))
        fronts = ref.split_fronts(F, cv, N)
        want = _subset_counts([ref.nsga3_select(F, cv, N, Z3, rng, fronts=fronts)
                               for _ in range(SUBSET_DRAWS)])
        assert len(want) >= 20 and max(want.values()) < 0.2 * SUBSET_DRAWS  # random enough
        p = _homogeneity_p(got, want)
        assert p > 1e-3, (seed, p)


def test_nsga2_select_fronts_then_crowding():
    rng = np.random.default_rng(9)
    for constrained in (False, True):
        F = rng.random((60, 2)).astype(np.float32)
        cv = np.where(rng.random(60) < 0.3, rng.random(60), 0).astype(np.float32)
        if not constrained:
            cv[:] = 0
        idx = np.asarray(_nsga2(jax.random.PRNGKey(0), F, cv, None, 25))
        assert len(np.unique(idx)) == 25
        ranks = ref.brute_ranks(ref.constrained(F, cv))
        last = np.sort(ranks)[24]
        sel = np.zeros(60, bool)
        sel[idx] = True
        assert np.all(sel[ranks < last]) and not np.any(sel[ranks > last])
        # Within the last front the survivors are the most crowded-apart (no ties: continuous).
        lf = np.flatnonzero(ranks == last)
        cd = ref.crowding(ref.constrained(F, cv)[lf], np.zeros(len(lf), int))
        kept, dropped = cd[sel[lf]], cd[~sel[lf]]
        assert len(dropped) and len(kept)  # the case truncates its last front
        assert kept.min() >= dropped.max()
        if constrained:
            feas = cv <= 0
            assert feas.sum() >= 25  # enough feasible members: none infeasible may survive
            assert np.all(feas[idx])


def test_nsga2_random_ties_among_boundaries():
    # One front of two duplicated extremes, 3 of 4 to keep: every member is a boundary (inf),
    # so which one is dropped is a uniform random tie across keys.
    F = jnp.array([[0.0, 1.0], [0.0, 1.0], [1.0, 0.0], [1.0, 0.0]])
    picks = jax.jit(jax.vmap(lambda k: nsga2_select(k, F, jnp.zeros(4), None, 3)))(
        jax.random.split(jax.random.PRNGKey(0), 200))
    counts = np.bincount(np.asarray(picks).ravel(), minlength=4)
    assert counts.sum() == 600 and len(np.unique(np.asarray(picks)[0])) == 3
    # Each of 200 draws drops one member uniformly: drops ~ Binomial(200, 1/4) per member,
    # mean 50, sd 6.1; a uniformity test and a 4.5 sd band around the expected 150 kept.
    drops = 200 - counts
    assert stats.chisquare(drops).pvalue > 1e-3
    assert np.all(np.abs(counts - 150) <= 4.5 * np.sqrt(200 * 0.25 * 0.75))
    assert np.asarray(nd_rank(F)).tolist() == [0, 0, 0, 0]
