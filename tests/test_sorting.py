"""Non-dominated ranks and crowding distance against brute-force NumPy references."""

import jax
import jax.numpy as jnp
import numpy as np
import numpy_nsga3 as ref
from hypothesis import given, settings
from hypothesis import strategies as st

from uavjax.engine.sorting import constrained_objectives, crowding_distance, nd_rank

NPAD = 24


@jax.jit
def _rank_padded(F, cv, valid):
    return nd_rank(F, cv, valid=valid)


@jax.jit
def _rank_plain(F, valid):
    return nd_rank(F, valid=valid)


@st.composite
def point_sets(draw):
    """Integer-valued objectives (many ties and duplicates), some members infeasible with
    integer CV (ties in CV too), padded to a fixed shape with garbage invalid rows."""
    m = draw(st.sampled_from([2, 3]))
    n = draw(st.integers(1, NPAD))
    seed = draw(st.integers(0, 2**31 - 1))
    levels = draw(st.integers(2, 6))
    rng = np.random.default_rng(seed)
    F = rng.integers(0, levels, (NPAD, m)).astype(np.float32)
    cv = np.where(rng.random(NPAD) < 0.35, rng.integers(1, 4, NPAD), 0).astype(np.float32)
    F[n:] = rng.normal(0, 100, (NPAD - n, m))  # padding must not matter
    valid = np.arange(NPAD) < n
    return F, cv, valid, n


@settings(max_examples=30, deadline=None)
@given(point_sets())
def test_ranks_match_brute_force_with_constraints(data):
    F, cv, valid, n = data
    got = np.asarray(_rank_padded(F, cv, valid))
    want = ref.brute_ranks(ref.constrained(F[:n], cv[:n]))
    np.testing.assert_array_equal(got[:n], want)
    assert np.all(got[n:] == NPAD)


@settings(max_examples=30, deadline=None)
@given(point_sets())
def test_ranks_match_brute_force_unconstrained(data):
    F, _, valid, n = data
    got = np.asarray(_rank_plain(F, valid))
    np.testing.assert_array_equal(got[:n], ref.brute_ranks(F[:n]))
    assert np.all(got[n:] == NPAD)


def test_ranks_random_continuous_and_n_stop():
    rng = np.random.default_rng(3)
    F = rng.random((60, 3)).astype(np.float32)
    want = ref.brute_ranks(F)
    np.testing.assert_array_equal(np.asarray(nd_rank(F)), want)
    part = np.asarray(nd_rank(F, n_stop=20))
    ranked = part < 60
    assert ranked.sum() >= 20
    np.testing.assert_array_equal(part[ranked], want[ranked])
    # Peeling stopped at the first front that reaches 20 members.
    last = np.sort(want)[19]
    np.testing.assert_array_equal(ranked, want <= last)


def test_n_stop_with_constraints_stops_at_front_boundaries():
    # PlatEMO's nSort: fronts are ranked while fewer than n_stop members are ranked before
    # them. With n_stop exactly at a boundary (the members of the fronts before it), that
    # front must stay unranked, among the peeled fronts and among the CV groups alike; one
    # member more and it is ranked.
    rng = np.random.default_rng(12)
    F = rng.integers(0, 4, (NPAD, 2)).astype(np.float32)
    cv = np.where(rng.random(NPAD) < 0.5, rng.integers(1, 5, NPAD), 0).astype(np.float32)
    want = ref.brute_ranks(ref.constrained(F, cv))
    before = np.array([np.sum(want < r) for r in range(want.max() + 1)])
    n_feasible_fronts = len(np.unique(want[cv <= 0]))
    assert n_feasible_fronts >= 2 and want.max() + 1 - n_feasible_fronts >= 2
    for r in (1, n_feasible_fronts, n_feasible_fronts + 1):
        for n_stop in (before[r], before[r] + 1):
            got = np.asarray(nd_rank(F, cv, n_stop=int(n_stop)))
            last = np.sort(want)[n_stop - 1]
            np.testing.assert_array_equal(got, np.where(want <= last, want, NPAD), err_msg=n_stop)


def test_constraint_treatment_hand_case():
    F = np.array([[5.0, 5.0], [1.0, 1.0], [0.0, 9.0], [0.0, 0.0], [0.1, 0.1]], np.float32)
    cv = np.array([0.0, 0.0, 0.0, 2.0, 2.0], np.float32)
    Fc = np.asarray(constrained_objectives(F, cv))
    # Infeasible rows: column max (5, 9) + CV in every objective.
    np.testing.assert_allclose(Fc[3], [7.0, 11.0])
    np.testing.assert_allclose(Fc[4], [7.0, 11.0])
    # Feasible (1,1) and (0,9) first; (5,5) second; equal-CV infeasibles share the third.
    np.testing.assert_array_equal(np.asarray(nd_rank(F, cv)), [1, 0, 0, 2, 2])
    # A custom infeasibility rule (PPS) overrides cv > 0: member 0 infeasible with cv 0.
    inf = np.array([True, False, False, False, False])
    Fc = np.asarray(constrained_objectives(F, np.zeros(5, np.float32), inf))
    np.testing.assert_allclose(Fc[0], [5.0, 9.0])
    np.testing.assert_array_equal(np.asarray(nd_rank(F, np.zeros(5), inf)), [3, 2, 1, 0, 1])


def test_crowding_distance_matches_numpy():
    rng = np.random.default_rng(0)
    for m in (2, 3):
        F = rng.random((50, m)).astype(np.float32)  # continuous: no ties in any objective
        ranks = np.asarray(_rank_plain(F, jnp.ones(len(F), bool)))
        got = np.asarray(jax.jit(crowding_distance)(F, ranks))
        want = ref.crowding(F, ranks)
        assert np.array_equal(np.isinf(got), np.isinf(want))
        fin = np.isfinite(want)
        np.testing.assert_allclose(got[fin], want[fin], rtol=1e-4, atol=1e-6)


def test_crowding_hand_case_and_zero_range():
    F = jnp.array([[0.0, 4.0], [1.0, 2.0], [2.0, 1.0], [4.0, 0.0], [3.0, 3.0], [3.0, 3.0]])
    ranks = jnp.array([0, 0, 0, 0, 1, 1])
    cd = np.asarray(jax.jit(crowding_distance)(F, ranks))  # one program, not one per operation
    assert np.isinf(cd[0]) and np.isinf(cd[3])
    # member 1: (2 - 0)/4 + (4 - 1)/4; member 2: (4 - 1)/4 + (2 - 0)/4.
    np.testing.assert_allclose(cd[1:3], [1.25, 1.25])
    assert np.all(np.isinf(cd[4:]))  # a two-member front: both boundaries, no NaN
