"""The PPS state update against a hand-traced sequence, and the feasibility rules."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.engine.constraints import (
    DOMINATION,
    PPSParams,
    pps_feasibility,
    pps_init,
    pps_update,
)
from uavjax.engine.core import Population


def _pop(ideal, nadir, cv):
    """Two members spanning ``ideal`` and ``nadir``, plus members with the given CVs."""
    F = np.array([ideal, nadir] + [nadir] * (len(cv) - 2), np.float32)
    return jnp.asarray(F), jnp.asarray(cv, jnp.float32)


# l = 3, T_max = 10, T_c = 0.7 * 10 = 7, delta = 0.1, tau = 0.1, alpha = 0.95, cp = 2.
PARAMS = PPSParams(generations=10, tc_ratio=0.7, l=3, delta=0.1, tau=0.1, alpha=0.95, cp=2.0)
HALF = [0.0, 0.5, 2.0, 0.0]  # rf = 0.5 < alpha; max CV = 2
ALL = [0.0, 0.0, 0.0, 0.0]  # rf = 1 >= alpha
# (ideal, nadir, cv) per generation T = 1, 2, ...
SEQ = [
    ([3.0, 1.0], [5.0, 5.0], HALF),  # T=1: r = 1 (T < l)
    ([1.0, 1.0], [5.0, 5.0], HALF),  # T=2: r = 1
    ([0.5, 1.0], [5.0, 5.0], HALF),  # T=3: vs T=1: |0.5 - 3| / 3 = 0.8333 > delta
    ([1.05, 1.0], [5.0, 5.0], HALF),  # T=4: vs T=2: 0.05 <= delta -> pull; eps0 = 2; rf < alpha: eps = 1.8
    ([1.05, 1.0], [5.0, 5.0], HALF),  # T=5: rf < alpha: eps = 0.9 * 1.8 = 1.62
    ([1.05, 1.0], [5.0, 5.0], ALL),  # T=6: rf >= alpha: eps = 2 (1 - 6/7)^2 = 2/49
    ([1.05, 1.0], [5.0, 5.0], HALF),  # T=7 >= T_c: eps = 0
]
EXPECTED = [  # (push, eps, eps0, r)
    (True, 0.0, 0.0, 1.0),
    (True, 0.0, 0.0, 1.0),
    (True, 0.0, 0.0, 2.5 / 3.0),
    (False, 1.8, 2.0, 0.05),
    (False, 1.62, 2.0, 0.55 / 0.5),  # vs T=3; once in pull the rate no longer matters
    (False, 2.0 / 49.0, 2.0, 0.0),
    (False, 0.0, 2.0, 0.0),
]


def test_pps_update_hand_traced():
    s = pps_init(2, PARAMS)
    upd = jax.jit(lambda s, F, cv: pps_update(s, F, cv, PARAMS))
    for T, ((z, n, cv), (push, eps, eps0, r)) in enumerate(zip(SEQ, EXPECTED, strict=True), start=1):
        s = upd(s, *_pop(z, n, cv))
        assert int(s.t) == T
        assert bool(s.push) == push, T
        np.testing.assert_allclose(float(s.epsilon), eps, rtol=1e-5, atol=1e-7, err_msg=f"T={T}")
        np.testing.assert_allclose(float(s.epsilon0), eps0, rtol=1e-6)
        np.testing.assert_allclose(float(s.rk), r, rtol=1e-5)
    # the ring buffer holds generations 5, 6, 7 at slots (T - 1) % 3 = 1, 2, 0
    np.testing.assert_allclose(np.asarray(s.ideal_hist[1]), [1.05, 1.0], rtol=1e-6)


# One compiled program per setting, not one per operation of each call.
_update = jax.jit(pps_update, static_argnums=3)


def test_rate_uses_oldest_record_and_nadir():
    # The nadir moving alone keeps the search in push; the rate compares T with T - l + 1.
    p = PPSParams(generations=100, l=2, delta=0.1)
    s = pps_init(1, p)
    for T, nad in enumerate([10.0, 12.0, 12.5, 12.5], start=1):
        s = _update(s, jnp.array([[1.0], [nad]]), jnp.array([0.3, 0.0]), p)
        r_expected = {1: 1.0, 2: 0.2, 3: 0.5 / 12.0, 4: 0.0}[T]
        np.testing.assert_allclose(float(s.rk), r_expected, rtol=1e-5)
    # switched at T = 3 (r = 0.0417); eps0 = max CV = 0.3
    assert not bool(s.push)
    np.testing.assert_allclose(float(s.epsilon0), 0.3)


def test_after_tc_without_switch():
    # Never stalls (the ideal keeps halving): at T >= T_c eps = 0; pull_after_tc decides the stage.
    for pull_after_tc, push_end in [(True, False), (False, True)]:
        p = PPSParams(generations=10, tc_ratio=0.5, l=2, pull_after_tc=pull_after_tc)
        s = pps_init(1, p)
        for T in range(1, 8):
            s = _update(s, jnp.array([[2.0**-T], [1.0]]), jnp.array([1.0, 0.0]), p)
            assert bool(s.push) == (T < 5 or push_end)
            assert float(s.epsilon) == 0.0


def test_rf_counts_cv_below_tolerance():
    # CV = 1e-7 counts as feasible for rf (PlatEMO PPS: cv <= 1e-6): rf = 1 -> the ramp branch.
    p = PPSParams(generations=10, tc_ratio=1.0, l=1, delta=10.0)
    s = _update(pps_init(1, p), jnp.array([[1.0], [2.0]]), jnp.array([1e-7, 1e-7]), p)
    assert not bool(s.push)
    np.testing.assert_allclose(float(s.epsilon), 1e-7 * (1 - 1 / 10) ** 2, rtol=1e-5)


def test_pps_feasibility_stages():
    g = jnp.array([[0.5, -1.0], [-1.0, 0.2], [-1.0, -1.0], [0.1, 0.1]])
    cv = jnp.sum(jnp.maximum(g, 0.0), axis=1)  # 0.5, 0.2, 0, 0.2
    p = PPSParams(generations=10)
    push = pps_init(2, p)
    inf, order = pps_feasibility(push, cv, g, (1,))
    np.testing.assert_array_equal(np.asarray(inf), [False, True, False, True])
    np.testing.assert_array_equal(np.asarray(order), np.asarray(cv))
    inf, _ = pps_feasibility(push, cv, g, ())
    assert not np.asarray(inf).any()  # original PPS: unconstrained push
    inf, _ = pps_feasibility(push, cv, g, (0, 1))
    np.testing.assert_array_equal(np.asarray(inf), [True, True, False, True])
    pull = push._replace(push=jnp.bool_(False), epsilon=jnp.float32(0.3))
    inf, _ = pps_feasibility(pull, cv, g, (1,))
    np.testing.assert_array_equal(np.asarray(inf), [True, False, False, False])
    pop = Population(x=jnp.zeros((4, 1)), f=jnp.zeros((4, 2)), g=g, cv=cv)
    inf, order = DOMINATION.judge(DOMINATION.init(2), pop)
    np.testing.assert_array_equal(np.asarray(inf), [True, True, False, True])
    np.testing.assert_array_equal(np.asarray(order), np.asarray(cv))


@pytest.mark.parametrize("n_runs", [3])
def test_pps_update_vmaps(n_runs):
    p = PPSParams(generations=10, l=2)
    F = jax.random.uniform(jax.random.PRNGKey(0), (n_runs, 5, 2))
    cv = jax.random.uniform(jax.random.PRNGKey(1), (n_runs, 5))
    s0 = jax.vmap(lambda _: pps_init(2, p))(jnp.arange(n_runs))
    s = jax.jit(jax.vmap(lambda s, f, c: pps_update(s, f, c, p)))(s0, F, cv)
    single = jax.jit(lambda f, c: pps_update(pps_init(2, p), f, c, p))
    for r in range(n_runs):
        one = single(F[r], cv[r])
        for a, b in zip(jax.tree_util.tree_leaves(one), jax.tree_util.tree_leaves(s), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[r])
