"""Variation operators against NumPy transcriptions of PlatEMO's operators and invariants.

Random draws differ between JAX and NumPy, so SBX and polynomial mutation are compared in
distribution (two-sample Kolmogorov-Smirnov on many draws from the same parents); DE and
single-point crossover have exact structure, checked exactly.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from uavjax.engine import operators as op

KS_P = 1e-3  # a correct operator fails a KS test at this level once in a thousand runs


def np_sbx_half(rng, a, b, eta, prob):
    """PlatEMO ``GAreal`` crossover (first child), transcribed."""
    n, d = a.shape
    mu = rng.random((n, d))
    beta = np.where(mu <= 0.5, (2 * mu) ** (1 / (eta + 1)), (2 - 2 * mu) ** (-1 / (eta + 1)))
    beta = beta * (-1.0) ** rng.integers(0, 2, (n, d))
    beta[rng.random((n, d)) < 0.5] = 1
    beta[np.repeat(rng.random((n, 1)) > prob, d, axis=1)] = 1
    return (a + b) / 2 + beta * (a - b) / 2


def np_pm(rng, x, lo, hi, eta, prob):
    """PlatEMO polynomial mutation, transcribed."""
    n, d = x.shape
    L, U = np.broadcast_to(lo, (n, d)), np.broadcast_to(hi, (n, d))
    site = rng.random((n, d)) < prob
    mu = rng.random((n, d))
    x = np.minimum(np.maximum(x, L), U).copy()
    t = site & (mu <= 0.5)
    x[t] = x[t] + (U[t] - L[t]) * ((2 * mu[t] + (1 - 2 * mu[t]) * (1 - (x[t] - L[t]) / (U[t] - L[t])) ** (eta + 1)) ** (1 / (eta + 1)) - 1)
    t = site & (mu > 0.5)
    x[t] = x[t] + (U[t] - L[t]) * (1 - (2 * (1 - mu[t]) + 2 * (mu[t] - 0.5) * (1 - (U[t] - x[t]) / (U[t] - L[t])) ** (eta + 1)) ** (1 / (eta + 1)))
    return x


_sbx = jax.jit(op.sbx)
_pm = jax.jit(op.polynomial_mutation)


@pytest.mark.parametrize("eta,prob", [(20.0, 1.0), (5.0, 0.7)])
def test_sbx_matches_platemo_in_distribution(eta, prob):
    n, d = 20000, 3
    # parents well inside [0, 10] so that clipping never bites
    a = np.tile(np.array([[4.0, 5.0, 4.5]]), (n, 1))
    b = np.tile(np.array([[6.0, 5.5, 4.0]]), (n, 1))
    got = np.asarray(_sbx(jax.random.PRNGKey(1), jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32),
                          0.0, 10.0, eta, prob))
    ref = np_sbx_half(np.random.default_rng(0), a, b, eta, prob)
    assert got.min() >= 0 and got.max() <= 10
    for j in range(d):
        assert stats.ks_2samp(got[:, j], ref[:, j]).pvalue > KS_P
        # about half the variables (and every uncrossed pair) copy parent a exactly
        frac = np.mean(np.isclose(got[:, j], a[:, j], atol=1e-6))
        assert abs(frac - np.mean(np.isclose(ref[:, j], a[:, j]))) < 0.02


def test_sbx_pair_children_are_symmetric_and_spread_like_sbx():
    n, d = 20000, 2
    k = jax.random.PRNGKey(3)
    a = jnp.full((n, d), 4.0)
    b = jnp.full((n, d), 6.0)
    c1, c2 = op.sbx_pair(k, a, b, 0.0, 10.0, 20.0, 1.0)
    np.testing.assert_allclose(np.asarray(c1 + c2), 10.0, atol=1e-5)  # mean preserved
    beta = np.abs(np.asarray(c1 - c2)) / 2.0
    # beta != 1 (crossed variables) follows the SBX spread-factor law:
    # P(beta <= q) = 0.5 q^(eta+1) for q <= 1, 1 - 0.5 q^-(eta+1) above.
    crossed = beta[~np.isclose(beta, 1.0, atol=1e-6)]
    cdf = lambda q: np.where(q <= 1, 0.5 * q ** 21, 1 - 0.5 * q ** -21.0)  # noqa: E731
    assert stats.kstest(crossed, cdf).pvalue > KS_P
    assert abs(np.mean(np.isclose(beta, 1.0, atol=1e-6)) - 0.5) < 0.02
    # sbx returns the first child of sbx_pair
    np.testing.assert_array_equal(np.asarray(op.sbx(k, a, b, 0.0, 10.0)), np.asarray(c1))


@pytest.mark.parametrize("x0", [0.0, 0.3, 0.95, 1.0])
def test_polynomial_mutation_matches_platemo_in_distribution(x0):
    n, d = 20000, 2
    x = np.full((n, d), x0)
    lo, hi = np.array([0.0, -1.0]), np.array([1.0, 1.0])
    got = np.asarray(_pm(jax.random.PRNGKey(2), jnp.asarray(x, jnp.float32), lo, hi, 20.0, 0.5))
    ref = np_pm(np.random.default_rng(1), x, lo, hi, 20.0, 0.5)
    assert (got >= lo).all() and (got <= hi).all()
    for j in range(d):
        moved_got, moved_ref = got[:, j] != x0, ref[:, j] != x0
        assert abs(moved_got.mean() - moved_ref.mean()) < 0.02
        assert stats.ks_2samp(got[moved_got, j], ref[moved_ref, j]).pvalue > KS_P


def test_polynomial_mutation_default_rate_and_degenerate_bounds():
    n, d = 4000, 5
    x = jnp.full((n, d), 0.5)
    lo = jnp.array([0.0, 0.0, 0.5, 0.0, 0.0])
    hi = jnp.array([1.0, 1.0, 0.5, 1.0, 1.0])  # variable 2 has U = L
    y = np.asarray(op.polynomial_mutation(jax.random.PRNGKey(0), x, lo, hi))
    assert np.isfinite(y).all()
    assert (y[:, 2] == 0.5).all()
    rate = np.mean(y[:, [0, 1, 3, 4]] != 0.5)
    assert abs(rate - 1 / d) < 0.01  # default per-variable rate 1 / D
    y0 = op.polynomial_mutation(jax.random.PRNGKey(0), x + 3.0, lo, hi, prob=0.0)
    np.testing.assert_array_equal(np.asarray(y0), np.asarray(jnp.clip(x + 3.0, lo, hi)))


def test_de_rand_1_exact():
    k = jax.random.PRNGKey(0)
    kx = jax.random.split(k, 4)
    x, r1, r2, r3 = (jax.random.uniform(kk, (50, 6)) for kk in kx)
    lo, hi = 0.0, 1.0
    full = op.de_rand_1(k, x, r1, r2, r3, lo, hi, F=0.5, CR=1.0)
    np.testing.assert_allclose(np.asarray(full), np.clip(np.asarray(r1 + 0.5 * (r2 - r3)), 0, 1), rtol=1e-6)
    # CR = 0 with jrand: exactly one variable per row comes from the mutant
    v = np.clip(np.asarray(r1 + 0.5 * (r2 - r3)), 0, 1)
    one = np.asarray(op.de_rand_1(k, x, r1, r2, r3, lo, hi, F=0.5, CR=0.0))
    from_v = one == v
    from_x = one == np.asarray(x)
    assert (from_v | from_x).all()
    assert (np.sum(from_v & ~from_x, axis=1) == 1).all()
    # CR = 0 without jrand copies x
    np.testing.assert_array_equal(np.asarray(op.de_rand_1(k, x, r1, r2, r3, lo, hi, CR=0.0, jrand=False)), np.asarray(x))


def test_de_rand_1_crossover_rate():
    n, d = 5000, 10
    x = jnp.zeros((n, d))
    r = jnp.ones((n, d))
    y = np.asarray(op.de_rand_1(jax.random.PRNGKey(5), x, r, r, r, -5.0, 5.0, CR=0.3, jrand=False))
    assert abs(np.mean(y == 1.0) - 0.3) < 0.01
    assert set(np.unique(y)) <= {0.0, 1.0}


def test_de_best_1_broadcasts_best():
    k = jax.random.PRNGKey(7)
    x = jnp.zeros((8, 3))
    r1 = jnp.full((8, 3), 0.4)
    r2 = jnp.full((8, 3), 0.2)
    best = jnp.array([1.0, 2.0, 3.0])
    y = np.asarray(op.de_best_1(k, x, best, r1, r2, -10.0, 10.0, F=0.5, CR=1.0))
    np.testing.assert_allclose(y, np.tile([1.1, 2.1, 3.1], (8, 1)), rtol=1e-6)
    y = np.asarray(op.de_best_1(k, x, best, r1, r2, -10.0, 2.5, F=0.5, CR=1.0))
    assert y.max() == 2.5  # clipped


def test_single_point_crossover_structure_and_cut_distribution():
    n, L, k = 6000, 7, 3
    a = jnp.zeros((n, L, k))
    b = jnp.ones((n, L, k))
    child = np.asarray(op.single_point_crossover(jax.random.PRNGKey(0), a, b))
    units_from_a = (child == 0).all(axis=2)
    assert ((child == 0).all(axis=2) | (child == 1).all(axis=2)).all()  # units stay whole
    c = units_from_a.sum(axis=1)
    # prefix from a, suffix from b: a[:c] ++ b[c:]
    expected = np.arange(L)[None, :] < c[:, None]
    np.testing.assert_array_equal(units_from_a, expected)
    # c uniform on {1, ..., L - 1}
    counts = np.bincount(c, minlength=L + 1)
    assert counts[0] == 0 and counts[L] == 0
    assert stats.chisquare(counts[1:L]).pvalue > KS_P
    # custom range, including the copies at the ends
    c2 = (np.asarray(op.single_point_crossover(jax.random.PRNGKey(1), a, b, lo=0, hi=L)) == 0).all(axis=2).sum(axis=1)
    assert set(np.unique(c2)) == set(range(L + 1))
    with pytest.raises(ValueError):
        op.single_point_crossover(jax.random.PRNGKey(1), a, b, lo=3, hi=2)


def test_single_point_crossover_with_distinct_parents():
    a = jnp.arange(2 * 5 * 2, dtype=jnp.float32).reshape(2, 5, 2)
    b = -a - 1
    child = np.asarray(op.single_point_crossover(jax.random.PRNGKey(4), a, b))
    for i in range(2):
        c = int(np.sum((child[i] >= 0).all(axis=1)))
        np.testing.assert_array_equal(child[i], np.concatenate([np.asarray(a)[i, :c], np.asarray(b)[i, c:]]))


def _tournament_freq(key, n_draw, *keys):
    idx = np.asarray(op.tournament(key, n_draw, *keys))
    return np.bincount(idx, minlength=keys[0].shape[0]) / n_draw


def test_tournament_lexicographic_selection_law():
    N, draws = 8, 200000
    # lexicographic order of (primary, secondary): member order is 3, 0, 6, 1, 7, 2, 4, 5
    primary = jnp.array([0, 1, 2, 0, 3, 3, 0, 1], jnp.float32)
    secondary = jnp.array([5.0, 1.0, 0.0, 2.0, 9.0, 9.5, 7.0, 3.0])
    order = np.lexsort((np.asarray(secondary), np.asarray(primary)))
    np.testing.assert_array_equal(order, [3, 0, 6, 1, 7, 2, 4, 5])
    freq = _tournament_freq(jax.random.PRNGKey(0), draws, primary, secondary)
    # with replacement, the k-th best (0-based) wins with probability (2 (N - k) - 1) / N^2
    expected = np.empty(N)
    expected[order] = (2 * (N - np.arange(N)) - 1) / N**2
    np.testing.assert_allclose(freq, expected, atol=0.004)


def test_tournament_ties_are_fair():
    freq = _tournament_freq(jax.random.PRNGKey(1), 100000, jnp.zeros(5), jnp.ones(5))
    np.testing.assert_allclose(freq, 0.2, atol=0.005)
    # two tied best members share the best's probability equally
    freq = _tournament_freq(jax.random.PRNGKey(2), 200000, jnp.array([0.0, 0.0, 1.0, 1.0]))
    # P(the top pair wins) = 1 - P(both draws worse) = 3/4, shared equally by the tied two
    p_best = (1 - (2 / 4) ** 2) / 2
    np.testing.assert_allclose(freq[:2], p_best, atol=0.004)


def test_random_indices_distinct_exclude_uniform():
    n, N, k = 4000, 6, 3
    excl = jnp.arange(n) % N
    idx = np.asarray(op.random_indices(jax.random.PRNGKey(0), n, N, k, exclude=excl))
    assert idx.shape == (n, k)
    assert all(len(set(r)) == k for r in idx)
    assert not (idx == np.asarray(excl)[:, None]).any()
    counts = np.bincount(idx.ravel(), minlength=N)
    assert stats.chisquare(counts).pvalue > KS_P
    nd = np.asarray(op.random_indices(jax.random.PRNGKey(1), 1000, 3, 5, distinct=False))
    assert nd.min() >= 0 and nd.max() <= 2
    with pytest.raises(ValueError):
        op.random_indices(jax.random.PRNGKey(0), 2, 3, 3, exclude=jnp.zeros(2, jnp.int32))


def test_operators_deterministic_and_jittable():
    k = jax.random.PRNGKey(11)
    a = jax.random.uniform(k, (10, 4))
    b = a[::-1]

    def f(key, a, b):
        return op.polynomial_mutation(key, op.sbx(key, a, b, 0.0, 1.0), 0.0, 1.0)

    # Op by op, twice, from two equal keys built apart: randomness drawn from anywhere but
    # the key (NumPy's or Python's global state) would make the two differ.
    eager = np.asarray(f(k, a, b))
    np.testing.assert_array_equal(np.asarray(f(jax.random.PRNGKey(11), a, b)), eager)
    # Each operator's key matters: with another key SBX moves about 3/4 of the genes (each
    # copies parent a with probability 1/2) and mutation about 7/16 (rate 1/4 per gene); an
    # operator that ignored its key, or drew from one of its own, would move none.
    k2 = jax.random.PRNGKey(12)
    eager2 = np.asarray(f(k2, a, b))
    x = jax.random.uniform(k2, (400, 4))
    assert (np.asarray(op.sbx(k, x, x[::-1], 0.0, 1.0)) != np.asarray(op.sbx(k2, x, x[::-1], 0.0, 1.0))).mean() > 0.6
    assert (np.asarray(op.polynomial_mutation(k, x, 0.0, 1.0))
            != np.asarray(op.polynomial_mutation(k2, x, 0.0, 1.0))).mean() > 0.3
    # Compiled once, the same numbers as eager for both keys and for other parents (up to
    # float32 rounding of fused arithmetic): a key or a parent frozen into the compiled
    # function at trace time would give the first call's numbers on the second and third.
    fj = jax.jit(f)
    np.testing.assert_allclose(np.asarray(fj(k, a, b)), eager, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(np.asarray(fj(k2, a, b)), eager2, rtol=1e-6, atol=1e-7)
    c = jax.random.uniform(k2, (10, 4))
    np.testing.assert_allclose(np.asarray(fj(k, c, b)), np.asarray(f(k, c, b)), rtol=1e-6, atol=1e-7)
    assert not np.allclose(np.asarray(fj(k, c, b)), eager)
