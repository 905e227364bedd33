"""Hypervolume (vs moocore), PlatEMO's normalised HV, IGD and the knee point."""

import jax
import jax.numpy as jnp
import moocore
import numpy as np
import pytest

from uavjax.metrics import hv2d, hv3d, hypervolume, igd, knee, platemo_hv

_hv2d = jax.jit(hv2d)
_hv3d = jax.jit(hv3d)


def _moocore_hv(F, ref):
    F = np.asarray(F, np.float64)
    F = F[np.all(F < ref, axis=1)]
    return 0.0 if len(F) == 0 else float(moocore.hypervolume(F, ref=ref))


@pytest.mark.parametrize("seed", range(8))
def test_hv2d_matches_moocore(seed):
    rng = np.random.default_rng(seed)
    F = rng.random((64, 2)).astype(np.float32) * 1.3  # some beyond the reference point
    if seed % 2:
        F = np.round(F * 4) / 4  # ties and duplicates
    mask = rng.random(64) < 0.8
    ref = np.array([1.0, 1.1])
    got = float(_hv2d(F, jnp.asarray(ref, jnp.float32), jnp.asarray(mask)))
    assert got == pytest.approx(_moocore_hv(F[mask], ref), rel=1e-5, abs=1e-6)


def test_hv2d_hand_case():
    F = jnp.array([[1.0, 3.0], [2.0, 2.0], [3.0, 1.0], [2.5, 2.5], [5.0, 0.0]])
    # (2.5, 2.5) is dominated, (5, 0) lies beyond the reference. Staircase to (4, 4):
    # (2-1)(4-3) + (3-2)(4-2) + (4-3)(4-1) = 6.
    hv = jax.jit(hv2d)  # one program, not one per operation
    assert float(hv(F, jnp.array([4.0, 4.0]))) == pytest.approx(1 + 2 + 3)
    assert float(hv(F, jnp.array([4.0, 4.0]), jnp.zeros(5, bool))) == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_hv3d_matches_moocore(seed):
    rng = np.random.default_rng(100 + seed)
    F = rng.random((40, 3)).astype(np.float32) * 1.2
    mask = rng.random(40) < 0.9
    ref = np.array([1.0, 1.0, 1.1])
    got = float(_hv3d(F, jnp.asarray(ref, jnp.float32), jnp.asarray(mask)))
    assert got == pytest.approx(_moocore_hv(F[mask], ref), rel=1e-5, abs=1e-6)


def test_hypervolume_dispatch_and_four_objectives():
    rng = np.random.default_rng(5)
    F = rng.random((8, 4)).astype(np.float32)
    ref = np.ones(4)
    hv = jax.jit(hypervolume)
    got = float(hv(F, jnp.asarray(ref, jnp.float32)))
    assert got == pytest.approx(_moocore_hv(F, ref), rel=1e-5)
    F2 = rng.random((10, 2)).astype(np.float32)
    assert float(hv(F2, jnp.ones(2))) == pytest.approx(_moocore_hv(F2, np.ones(2)), rel=1e-5)


def test_platemo_hv_hand_cases():
    ref = jnp.array([3.5, 3.5])
    hv = jax.jit(platemo_hv)  # one program, not one per operation
    # Feasible (1,2), (2,1) and a dominated feasible (2,2); infeasible (0,0) is ignored.
    # fmin = (0,0); f' = f / 3.85; HV to (1,1) = 1 - 2/3.85 (a = 1/3.85, b = 2a:
    # (b - a)(1 - b) + (1 - b)(1 - a) = (1 - b)(1 + b - 2a) = 1 - b).
    F = jnp.array([[1.0, 2.0], [2.0, 1.0], [2.0, 2.0], [0.0, 0.0], [4.0, 0.1]])
    cv = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0])
    assert float(hv(F, cv, ref)) == pytest.approx(1 - 2 / 3.85, rel=1e-6)
    # (4, 0.1) is dropped (f'_1 > 1) but still counts for fmin; a negative objective moves fmin.
    F = jnp.array([[-1.0, 2.0], [1.0, 0.5]])
    x = np.array([[0.0, 2 / 3.85], [2 / 4.95, 0.5 / 3.85]])
    want = x[1, 0] * (1 - x[0, 1]) + (1 - x[1, 0]) * (1 - x[1, 1])
    assert float(hv(F, jnp.zeros(2), ref)) == pytest.approx(want, rel=1e-5)
    # Nothing feasible: 0 (the paper's N/A), and no NaN.
    assert float(hv(F, jnp.ones(2), ref)) == 0.0
    # Jittable under vmap (the runner logs it per generation).
    batch = jax.jit(jax.vmap(platemo_hv, in_axes=(0, 0, None)))(
        jnp.stack([F, F]), jnp.array([[0.0, 0.0], [1.0, 1.0]]), ref)
    np.testing.assert_allclose(np.asarray(batch), [want, 0.0], rtol=1e-5)


def test_igd_hand_case():
    F = jnp.array([[0.0, 0.0], [10.0, 10.0]])
    front = jnp.array([[3.0, 4.0], [0.0, 1.0]])
    assert float(igd(F, front)) == pytest.approx(3.0)
    # Masking the origin out leaves (10, 10): distances sqrt(49+36), sqrt(100+81).
    want = (np.hypot(7, 6) + np.hypot(10, 9)) / 2
    assert float(igd(F, front, jnp.array([False, True]))) == pytest.approx(want, rel=1e-6)


def test_knee_hand_case():
    F = jnp.array([[0.0, 10.0], [4.0, 4.0], [10.0, 0.0], [5.0, 5.0], [0.0, 0.0]])
    mask = jnp.array([True, True, True, True, False])  # (0, 0) is not in the set
    knee_j = jax.jit(knee)  # one program, not one per operation
    # Normalised sums: 1, 0.8, 1, 1 -> member 1.
    assert int(knee_j(F, mask)) == 1
    # Without member 1 the sums tie at 1: the lowest index wins.
    assert int(knee_j(F, mask.at[1].set(False))) == 0
    # A zero-range objective contributes 0 (no NaN).
    G = jnp.array([[1.0, 2.0], [3.0, 2.0], [2.0, 2.0]])
    assert int(knee_j(G, jnp.ones(3, bool))) == 0


def test_knee_leaves_out_members_with_non_finite_objectives():
    # [nan, 0.1] was chosen: its NaN made f1's range non-finite, f1 dropped out for all, and
    # it won on f2 alone. The knee of the others is member 2 (sums 1, 0.57, 1).
    for bad in (np.nan, np.inf, -np.inf):
        F = jnp.array([[bad, 0.1], [0.1, 0.9], [0.2, 0.5], [0.9, 0.2]])
        assert int(knee(F, jnp.ones(4, bool))) == int(knee(F[1:], jnp.ones(3, bool))) + 1 == 2


def test_knee_on_an_empty_mask_is_index_zero_whatever_the_objectives():
    # Member 4 would be the knee of the whole set, and the others carry inf and NaN: with
    # nothing selected, the documented answer is 0, a valid index, jitted or not and per row
    # under vmap (a run without a feasible member).
    F = jnp.array([[0.0, 10.0], [jnp.inf, 4.0], [10.0, jnp.nan], [5.0, 5.0], [1.0, 1.0]])
    empty = jnp.zeros(5, bool)
    assert int(knee(F, jnp.ones(5, bool).at[1].set(False).at[2].set(False))) == 4
    assert int(knee(F, empty)) == 0
    assert int(jax.jit(knee)(F, empty)) == 0
    rows = jax.vmap(knee)(jnp.stack([F, F[::-1]]), jnp.stack([empty, jnp.ones(5, bool).at[2:].set(False)]))
    assert rows.tolist() == [0, 0]  # the second row's set is {F[4], F[3]} reversed: (1, 1) first


def test_metric_arguments_of_the_wrong_shape_are_one_clear_error():
    # JAX's broadcasting messages ("lt got incompatible shapes") or an IndexError before.
    from uavjax.metrics import hypervolume

    F = jnp.array([[0.1, 0.9], [0.5, 0.5], [0.9, 0.1]])
    for call, what in (
        (lambda: hypervolume(F, jnp.ones(3)), r"hypervolume: ref must hold M = 2 values, got shape \(3,\)"),
        (lambda: hypervolume(F, jnp.ones(2), jnp.ones(2, bool)), r"hypervolume: mask must be \(3,\) booleans"),
        (lambda: hypervolume(F, jnp.ones(2), jnp.ones(3)), r"mask must be \(3,\) booleans, got shape \(3,\) of float32"),
        (lambda: hypervolume(F[:, 0], jnp.ones(2)), r"hypervolume: F must be \(N, M\)"),
        (lambda: igd(F, jnp.zeros((0, 2))), r"igd: front must be \(K, 2\) with K >= 1, got shape \(0, 2\)"),
        (lambda: igd(F, jnp.zeros((4, 3))), r"igd: front must be \(K, 2\)"),
        (lambda: knee(F, jnp.ones(4, bool)), r"knee: mask must be \(3,\) booleans"),
    ):
        with pytest.raises(ValueError, match=what):
            call()
    # no member at all: IGD inf, as with none masked in; the knee 0, as documented
    assert float(igd(jnp.zeros((0, 2)), F)) == np.inf
    assert int(knee(jnp.zeros((0, 2)), jnp.zeros(0, bool))) == 0
