"""Order statistics from ``top_k`` against NumPy's sort."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.engine.order import kth_smallest, smallest_indices


def test_kth_smallest_equals_sort():
    rng = np.random.default_rng(0)
    x = np.round(rng.random((3, 7, 50)), 2).astype(np.float32)  # ties
    x[0, 0, :5] = np.inf
    f = jax.jit(kth_smallest, static_argnums=1)
    for k in (0, 1, 7, 49):
        np.testing.assert_array_equal(np.asarray(f(jnp.asarray(x), k)), np.sort(x, axis=-1)[..., k])


def test_smallest_indices_equals_stable_argsort():
    rng = np.random.default_rng(1)
    x = rng.random((20, 30)).astype(np.float32)
    x[3, [4, 9, 11]] = 0.0  # a tie is broken by the lower index
    for k in (1, 3, 30):
        got = np.asarray(smallest_indices(jnp.asarray(x), k))
        np.testing.assert_array_equal(got, np.argsort(x, axis=-1, kind="stable")[:, :k])
        assert got.dtype == np.int32


@pytest.mark.parametrize("fn,k", [(kth_smallest, 5), (kth_smallest, -1), (smallest_indices, 0),
                                  (smallest_indices, 6)])
def test_out_of_range_k_is_refused(fn, k):
    with pytest.raises(ValueError, match="outside"):
        fn(jnp.zeros((2, 5)), k)
