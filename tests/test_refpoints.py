"""Das-Dennis points, normalisation, association and A-NSGA-III adaptation."""

import jax
import jax.numpy as jnp
import numpy as np
import numpy_nsga3 as ref
import pytest

from uavjax.engine.refpoints import (
    RefPoints,
    adapt,
    associate,
    das_dennis,
    init_refpoints,
    normalise,
)


@pytest.mark.parametrize(
    "n, m, count, p",
    [(100, 2, 100, 99), (91, 3, 91, 12), (92, 3, 91, 12), (105, 3, 105, 13), (90, 3, 78, 11),
     (210, 5, 210, 6), (156, 8, 156, 3), (5, 3, 3, 1)],
)
def test_das_dennis_counts(n, m, count, p):
    W, gap = das_dennis(n, m)
    assert W.shape == (count, m)
    assert gap == pytest.approx(1 / p)
    assert np.all(W >= 1e-6)
    assert len(np.unique(np.round(W, 8), axis=0)) == count


def test_das_dennis_lattice():
    W, gap = das_dennis(91, 3, floor=0.0)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)
    np.testing.assert_allclose(W * 12, np.round(W * 12), atol=1e-12)
    # Two-layer (M = 8, p1 = 3, p2 = 2): the inner layer is w / 2 + 1 / 16.
    W8, _ = das_dennis(156, 8, floor=0.0)
    np.testing.assert_allclose(W8.sum(axis=1), 1.0)
    # No outer point (coordinates in {0, 1/3, 2/3, 1}) has all eight >= 1/16, so the rows that
    # do are the C(9, 7) = 36 inner points, each w / 2 + 1 / 16 with w on the p = 2 lattice.
    inner = W8[np.all(W8 >= 1 / 16 - 1e-12, axis=1)]
    assert inner.shape == (36, 8)
    w = (inner - 1 / 16) * 2
    np.testing.assert_allclose(w * 2, np.round(w * 2), atol=1e-12)
    np.testing.assert_allclose(w.sum(axis=1), 1.0)
    assert len(np.unique(np.round(w * 2), axis=0)) == 36


def test_normalise_hand_case():
    F = jnp.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [9.0, 9.0]])
    mask = jnp.array([True, True, True, False])  # the (9, 9) row must not set the intercepts
    Fn = np.asarray(_normalise(F, mask, jnp.array([1.0, 1.0])))
    np.testing.assert_allclose(Fn[:3], [[0, 1], [0.5, 0.5], [1, 0]], atol=1e-6)
    np.testing.assert_allclose(Fn[3], [4.0, 4.0], atol=1e-5)


def test_normalise_matches_numpy_and_falls_back():
    rng = np.random.default_rng(1)
    for _ in range(5):
        F = rng.random((30, 3)).astype(np.float32) + 0.2
        ideal = F.min(axis=0)
        got = np.asarray(_normalise(F, jnp.ones(30, bool), ideal))
        np.testing.assert_allclose(got, ref.normalise(F, ideal), rtol=2e-4, atol=2e-5)
    # Degenerate: every point on the segment (0,0,1)-(1,1,0); the extreme points of axes 1 and 2
    # coincide, the hyperplane is singular: fall back to the max of the translated objectives.
    t = np.linspace(0, 1, 7, dtype=np.float32)
    F = np.zeros((30, 3), np.float32)
    F[:7] = np.stack([t, t, 1 - t], axis=1)
    mask = np.arange(30) < 7
    got = np.asarray(_normalise(F, mask, jnp.zeros(3)))[:7]
    F = F[:7]
    np.testing.assert_allclose(got, F / F.max(axis=0), atol=1e-6)
    assert np.all(np.isfinite(got))


def test_associate_matches_numpy_and_skips_invalid():
    rng = np.random.default_rng(2)
    Z, _ = das_dennis(15, 3)
    Fn = rng.random((40, 3)).astype(np.float32)
    valid = np.ones(len(Z), bool)
    valid[[0, 4, 7]] = False
    Zf = Z.astype(np.float32)
    idx, d = jax.jit(associate)(Fn, Zf, valid)  # one program, not one per operation
    D = ref.perp_dist(Fn.astype(np.float64), Z)
    D[:, ~valid] = np.inf
    np.testing.assert_array_equal(np.asarray(idx), D.argmin(axis=1))
    np.testing.assert_allclose(np.asarray(d), D.min(axis=1), rtol=1e-4, atol=1e-6)
    assert not np.any(np.isin(np.asarray(idx), [0, 4, 7]))


_adapt = jax.jit(adapt, static_argnums=(2, 3))
_normalise = jax.jit(normalise)


def _valid_set(refs):
    P = np.asarray(refs.points)[np.asarray(refs.valid)]
    return P[np.lexsort(P.T[::-1])]


def test_adapt_hand_worked_two_objectives():
    # Original set p = 2: (0,1), (0.5,0.5), (1,0); gap 0.5.
    Z = np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]], np.float32)
    refs = init_refpoints(Z, 8)
    # (0.3,0.7), (0.35,0.65), (0.45,0.55) all lie nearest the middle line (rho = 3), (0.1,0.9)
    # nearest (0,1). Round 1 adds (0.25,0.75) and (0.75,0.25) around the middle point; then
    # (0.3,0.7) and (0.35,0.65) move to (0.25,0.75) (distances 0.063 and 0.126 vs 0.283 and
    # 0.212), rho(0.25,0.75) = 2. Round 2 expands it into (0,1) and (0.5,0.5): duplicates, so
    # the set stops changing. Deletion drops (0.75,0.25) (no member) and keeps (0.25,0.75).
    F = np.array([[0.3, 0.7], [0.35, 0.65], [0.45, 0.55], [0.1, 0.9]], np.float32)
    out = _adapt(refs, F, 0.5, 3, mask=jnp.ones(4, bool))
    want = np.array([[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [1.0, 0.0]])
    np.testing.assert_allclose(_valid_set(out), want, atol=1e-6)
    np.testing.assert_array_equal(np.asarray(out.valid[:3]), True)
    # Only (0.45,0.55) and (0.1,0.9) count: no point has two members, nothing changes.
    same = _adapt(refs, F, 0.5, 3, mask=jnp.array([False, False, True, True]))
    np.testing.assert_array_equal(np.asarray(same.valid), np.asarray(refs.valid))


def test_adapt_matches_platemo_transcription_random():
    rng = np.random.default_rng(4)
    Z, gap = das_dennis(10, 3)  # p = 3
    fn = jax.jit(lambda r, F: adapt(r, F, gap, len(Z)))
    refs0 = init_refpoints(Z, 64)
    for _ in range(4):
        F = rng.dirichlet(np.ones(3) * 0.7, 30).astype(np.float32) * rng.uniform(0.8, 1.2, (30, 1))
        out = fn(refs0, F)
        want = ref.adaptive(F, Z, len(Z), gap)
        got = _valid_set(out)
        want = want[np.lexsort(want.T[::-1])]
        assert got.shape == want.shape
        np.testing.assert_allclose(got, want, atol=1e-5)
        assert got.shape[0] > len(Z)  # the case exercises additions


def test_adapt_capacity_overflow_keeps_originals():
    Z = np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]], np.float32)
    refs = init_refpoints(Z, 4)  # room for one addition only
    F = np.array([[0.3, 0.7], [0.35, 0.65], [0.45, 0.55], [0.6, 0.4], [0.7, 0.3]], np.float32)
    out = _adapt(refs, F, 0.5, 3)
    assert np.all(np.asarray(out.valid[:3]))
    assert int(out.valid.sum()) <= 4
    assert np.all(np.isfinite(np.asarray(out.points)))


def adapt_buffer_numpy(P, V, F, n_original, gap):
    """``adapt`` on a fixed buffer, transcribed loop by loop (float64): candidates of the
    expanded points in slot order, the sign test, PlatEMO's stable unique on 1e-4-rounded
    rows, the k-th new point into the k-th free slot (none left: dropped), and the deletion
    of unassociated added points. Returns ``(P, V, dropped)``, ``dropped`` the number of new
    points that found no free slot."""
    P, V = np.array(P, np.float64), np.array(V, bool)
    C, M = P.shape
    F = np.asarray(F, np.float64)

    def rho_of():
        with np.errstate(invalid="ignore"):  # free slots are zero rows
            D = ref.perp_dist(F, P)
        D[:, ~V] = np.inf
        return np.bincount(D.argmin(axis=1), minlength=C)

    rho, changed, dropped = rho_of(), True, 0
    while np.any(V & (rho >= 2)) and changed:
        changed = False
        existing = {tuple(np.round(P[i] * 1e4)) for i in np.flatnonzero(V)}
        seen = set()
        for i in np.flatnonzero(V & (rho >= 2)):
            for j in range(M):
                c = P[i] - gap / M
                c[j] += gap
                if np.any(c < -1e-6):
                    continue
                c = np.maximum(c, 0.0)
                k = tuple(np.round(c * 1e4))
                if k in existing or k in seen:
                    continue
                seen.add(k)
                free = np.flatnonzero(~V)
                if len(free) == 0:
                    dropped += 1
                    continue
                P[free[0]], V[free[0]], changed = c, True, True
        rho = rho_of()
    V[n_original:] &= rho[n_original:] > 0
    return P, V, dropped


def _adapt_generations(refs, Fs, gap, n_original):
    def step(r, F):
        r = adapt(r, F, gap, n_original)
        return r, r

    return jax.lax.scan(step, refs, Fs)[1]


_adapt_gens = jax.jit(_adapt_generations, static_argnums=(2, 3))


def _generations(seed, n_gens, n, m):
    """Survivors clustered on a few directions per generation (so that niches overflow and
    points are added), a different cluster each generation (so that earlier additions lose
    their members and are deleted)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n_gens):
        centres = rng.dirichlet(np.ones(m), 3)
        F = centres[rng.integers(0, 3, n)] + 0.04 * rng.normal(size=(n, m))
        out.append(np.abs(F) * rng.uniform(0.9, 1.1, (n, 1)))
    return np.asarray(out, np.float32)


@pytest.mark.parametrize("m, n_pts, capacity", [(2, 20, 64), (2, 20, 26), (3, 10, 13)])
def test_adapt_over_generations_matches_buffer_reference(m, n_pts, capacity):
    # Several generations in a row: points added in earlier generations take part in the
    # next association, expansion and deletion; with a small buffer, additions that find no
    # free slot are dropped. The compiled buffer must equal the loop transcription slot for
    # slot, and, with room to spare, its set must equal PlatEMO's Adaptive.m applied
    # generation after generation.
    Z, gap = das_dennis(n_pts, m)
    Fs = _generations(m + capacity, 8, 30, m)
    out = _adapt_gens(init_refpoints(Z, capacity), Fs, gap, len(Z))
    P, V = np.asarray(init_refpoints(Z, capacity).points), np.zeros(capacity, bool)
    V[: len(Z)] = True
    z_platemo, total_dropped, carried, deleted = Z.astype(np.float64), 0, 0, 0
    for g in range(len(Fs)):
        prev_added = V & (np.arange(capacity) >= len(Z))
        P, V, dropped = adapt_buffer_numpy(P, V, Fs[g], len(Z), gap)
        total_dropped += dropped
        carried += np.sum(prev_added & V)
        deleted += np.sum(prev_added & ~V)
        np.testing.assert_array_equal(np.asarray(out.valid[g]), V)
        np.testing.assert_allclose(np.asarray(out.points[g])[V], P[V], atol=1e-5)
        z_platemo = ref.adaptive(Fs[g], z_platemo, len(Z), gap)
        if total_dropped == 0:
            want = z_platemo[np.lexsort(z_platemo.T[::-1])]
            np.testing.assert_allclose(_valid_set(RefPoints(out.points[g], out.valid[g])), want,
                                       atol=1e-5)
    # The cases have teeth: additions survive into later generations and others are deleted;
    # the small buffers overflow, the large one never does.
    assert carried > 0 and deleted > 0
    assert (total_dropped > 0) == (capacity < 32), total_dropped


def test_refpoints_ride_in_scan_and_vmap():
    Z, gap = das_dennis(6, 2)
    refs = init_refpoints(Z, 16)
    Fs = jax.random.uniform(jax.random.PRNGKey(0), (3, 5, 20, 2))  # 3 runs x 5 generations

    def run(F_gens):
        def step(r, F):
            r = adapt(r, F, gap, len(Z))
            return r, r.valid.sum()
        return jax.lax.scan(step, refs, F_gens)

    out, counts = jax.jit(jax.vmap(run))(Fs)
    assert isinstance(out, RefPoints)
    run_one = jax.jit(run)
    loop = [run_one(Fs[i])[1] for i in range(3)]
    np.testing.assert_array_equal(np.asarray(counts), np.stack(loop))
