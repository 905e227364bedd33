"""uavjax.terrain: the analytic map (Formulas 2-4) and the gridded model, against loop
references."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_model import grid_height, peaks, terrain_height

from uavjax import scenarios, terrain

_h = jax.jit(terrain.height)
PAPER = scenarios.get("scenario1").terrain


def test_analytic_against_loop_reference():
    rng = np.random.default_rng(0)
    x = rng.uniform(-50, 350, 3000)
    y = rng.uniform(-50, 350, 3000)
    got = np.asarray(_h(x, y, PAPER))
    pk = peaks(PAPER)
    want = np.array([terrain_height(a, b, pk) for a, b in zip(x, y, strict=True)])
    np.testing.assert_allclose(got, want, rtol=2e-6, atol=2e-6)


def test_analytic_hand_values():
    # At the origin: median = 0, h1 = sin(1.5 pi) + 0 + 0.9 + 0 + 0.3 = 0.2; h2 is the sum of
    # the peaks' tails, each exp(-(o1^2)/L1 - (o2^2)/L2) <= exp(-29.5): map = 0.2.
    assert float(_h(0.0, 0.0, PAPER)) == pytest.approx(0.2, abs=1e-6)
    # On the highest peak's centre (100, 100): 3.2 plus the other peaks' tails there:
    tail = sum(h * math.exp(-((100 - o1) ** 2) / L1 - ((100 - o2) ** 2) / L2)
               for h, o1, o2, L1, L2 in peaks(PAPER) if (o1, o2) != (100, 100))
    assert float(_h(100.0, 100.0, PAPER)) == pytest.approx(3.2 + tail, rel=1e-6)
    assert 3.2 <= 3.2 + tail < 3.21


def test_broadcast_and_transforms():
    x = jnp.linspace(0, 300, 7)[:, None]
    y = jnp.linspace(0, 300, 5)[None, :]
    grid = _h(x, y, PAPER)
    assert grid.shape == (7, 5)
    loop = np.array([[float(_h(float(a), float(b), PAPER)) for b in y[0]] for a in x[:, 0]])
    np.testing.assert_allclose(np.asarray(grid), loop, rtol=1e-5, atol=1e-6)
    v = jax.vmap(lambda a: terrain.height(a, y[0], PAPER))(x[:, 0])
    np.testing.assert_allclose(np.asarray(v), np.asarray(grid), rtol=1e-5, atol=1e-6)


def test_analytic_gradient_finite_and_correct():
    f = jax.jit(jax.grad(lambda p: terrain.height(p[0], p[1], PAPER)))
    assert np.all(np.isfinite(np.asarray(f(jnp.zeros(2)))))  # sqrt(0) in the median
    p = jnp.asarray([37.0, 81.0])
    g = np.asarray(f(p))
    e = 1e-2
    pk = peaks(PAPER)
    fd = [(terrain_height(37 + e * (k == 0), 81 + e * (k == 1), pk)
           - terrain_height(37 - e * (k == 0), 81 - e * (k == 1), pk)) / (2 * e) for k in range(2)]
    np.testing.assert_allclose(g, fd, rtol=1e-3, atol=1e-4)


@pytest.fixture(scope="module")
def uneven():
    # Non-uniform spacing on both axes, random heights.
    rng = np.random.default_rng(1)
    # float32 values, so that the model's nodes are these (a node float32 moves would raise
    # the heights by the slope times the move: tests/test_float32_frame.py)
    x = np.cumsum(rng.uniform(0.2, 3.0, 11)).astype(np.float32).astype(np.float64)
    y = (np.cumsum(rng.uniform(0.2, 3.0, 8)) - 5).astype(np.float32).astype(np.float64)
    z = rng.uniform(-1, 2, (8, 11))
    return terrain.grid(x, y, z), x, y, z


def test_grid_against_loop_reference(uneven):
    g, x, y, z = uneven
    rng = np.random.default_rng(2)
    # Inside and up to 5 beyond every edge (clamped there).
    qx = rng.uniform(x[0] - 5, x[-1] + 5, 2000)
    qy = rng.uniform(y[0] - 5, y[-1] + 5, 2000)
    got = np.asarray(_h(qx, qy, g))
    want = np.array([grid_height(a, b, x, y, z) for a, b in zip(qx, qy, strict=True)])
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_grid_nodes_edges_and_bilinear_exactness(uneven):
    g, x, y, z = uneven
    X, Y = np.meshgrid(x, y)
    np.testing.assert_allclose(np.asarray(_h(X, Y, g)), z, rtol=1e-6, atol=1e-6)
    # Clamp to the edge: beyond x[-1] the value is that at x[-1]; beyond a corner, the corner.
    assert float(_h(x[-1] + 100, y[3], g)) == pytest.approx(z[3, -1], abs=1e-6)
    assert float(_h(x[0] - 7, y[0] - 9, g)) == pytest.approx(z[0, 0], abs=1e-6)
    # A bilinear function a + b x + c y + d x y is reproduced exactly anywhere in the grid.
    zz = 0.3 + 0.2 * X - 0.1 * Y + 0.05 * X * Y
    g2 = terrain.grid(x, y, zz)
    rng = np.random.default_rng(3)
    qx, qy = rng.uniform(x[0], x[-1], 500), rng.uniform(y[0], y[-1], 500)
    np.testing.assert_allclose(np.asarray(_h(qx, qy, g2)), 0.3 + 0.2 * qx - 0.1 * qy + 0.05 * qx * qy,
                               rtol=1e-5, atol=1e-4)


def test_grid_gradient(uneven):
    _, x, y, _ = uneven
    X, Y = np.meshgrid(x, y)
    g2 = terrain.grid(x, y, 0.3 + 0.2 * X - 0.1 * Y + 0.05 * X * Y)
    f = jax.jit(jax.vmap(jax.grad(lambda p: terrain.height(p[0], p[1], g2))))
    p = jnp.asarray([[x[2] + 0.1, y[3] + 0.1], [x[-1] + 3, y[2] + 0.1], [x[0], y[0]]])
    d = np.asarray(f(p))
    assert np.all(np.isfinite(d))
    # Inside: d/dx = 0.2 + 0.05 y, d/dy = -0.1 + 0.05 x.
    np.testing.assert_allclose(d[0], [0.2 + 0.05 * p[0, 1], -0.1 + 0.05 * p[0, 0]], rtol=1e-4)
    # Beyond the right edge the x-derivative is 0 (clamped), the y-derivative is the edge's.
    assert d[1, 0] == 0.0
    assert d[1, 1] == pytest.approx(-0.1 + 0.05 * x[-1], rel=1e-4)


def _nearly_even(n, step, jitter, rng):
    """``n`` nodes ``step`` apart, each moved by up to ``jitter`` cells."""
    return np.arange(n) * step + 3.7 + rng.uniform(-jitter, jitter, n) * step


def test_uniform_grid_detected_and_bit_equal_to_search():
    # Nodes within a quarter cell of even spacing take the computed-index path; its heights
    # must equal the binary search's bit for bit, at nodes, one float32 step either side of
    # them, inside cells and beyond the edges.
    rng = np.random.default_rng(4)
    for jitter in (0.0, 1e-6, 0.1):  # a node then lies within 0.2 cells of even spacing
        x = _nearly_even(37, 0.07426605, jitter, rng)
        y = _nearly_even(23, 0.0926667, jitter, rng)
        z = rng.uniform(0.2, 1.1, (23, 37))
        fast = terrain.grid(x, y, z)
        assert type(fast) is terrain.UniformGridTerrain
        searched = terrain.GridTerrain(*fast)
        xf, yf = np.asarray(fast.x), np.asarray(fast.y)
        qx = np.concatenate([xf, np.nextafter(xf, -np.inf), np.nextafter(xf, np.inf),
                             rng.uniform(xf[0] - 1, xf[-1] + 1, 3000)]).astype(np.float32)
        qy = np.concatenate([rng.choice(yf, 3 * xf.size),
                             rng.uniform(yf[0] - 1, yf[-1] + 1, 3000)]).astype(np.float32)
        for a, b in ((qx, qy), (qy * 0 + qx.mean(), np.resize(np.concatenate(
                [yf, np.nextafter(yf, -np.inf), np.nextafter(yf, np.inf)]), qx.size))):
            got = np.asarray(_h(a, b, fast))
            np.testing.assert_array_equal(got, np.asarray(_h(a, b, searched)))
        want = np.array([grid_height(a, b, xf, yf, z) for a, b in zip(qx[:400], qy[:400],
                                                                       strict=True)])
        np.testing.assert_allclose(np.asarray(_h(qx[:400], qy[:400], fast)), want,
                                   rtol=1e-5, atol=1e-5)
    # Beyond a quarter cell from even spacing the grid keeps the search.
    x = np.arange(12.0)
    x[5] += 0.3
    assert type(terrain.grid(x, np.arange(4.0), np.zeros((4, 12)))) is terrain.GridTerrain


def test_uniform_grid_gradient_matches_search():
    rng = np.random.default_rng(5)
    g = terrain.grid(np.linspace(0, 9, 10), np.linspace(-2, 2, 6), rng.uniform(0, 1, (6, 10)))
    assert type(g) is terrain.UniformGridTerrain
    p = jnp.asarray(rng.uniform([-1, -3], [10, 3], (50, 2)), jnp.float32)

    def grads(t):
        return np.asarray(jax.jit(jax.vmap(jax.grad(
            lambda q: terrain.height(q[0], q[1], t))))(p))

    np.testing.assert_array_equal(grads(g), grads(terrain.GridTerrain(*g)))


@pytest.mark.parametrize(
    "args, msg",
    [
        (([0, 1], [0, 1], np.zeros((3, 2))), "shape"),
        (([0, 0, 1], [0, 1], np.zeros((2, 3))), "strictly increasing"),
        (([0, 1e-39, 2e-39], [0, 1], np.zeros((2, 3))), "flushes"),  # subnormal steps
        (([0], [0, 1], np.zeros((2, 1))), "at least 2"),
        (([0, 1], [0, 1], [[0, np.nan], [0, 0]]), "finite"),
    ],
)
def test_grid_validation(args, msg):
    with pytest.raises(ValueError, match=msg):
        terrain.grid(*args)


def test_height_rejects_unknown_terrain():
    with pytest.raises(TypeError):
        terrain.height(0.0, 0.0, (1, 2))


def test_fast_sin_cos_against_float64():
    # Within 1.5 float32 ulp of 1 (about 9e-8) of the float64 functions at float32 inputs,
    # over the arguments maps reach and well beyond; finite and in [-1, 1] for any size.
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-1e4, 1e4, 200_000), rng.uniform(-4, 4, 50_000),
                        np.arange(-64, 65) * (np.pi / 4)]).astype(np.float32)
    xd = x.astype(np.float64)
    for fast, ref in ((terrain.fast_sin, np.sin), (terrain.fast_cos, np.cos)):
        got = np.asarray(jax.jit(fast)(jnp.asarray(x)), np.float64)
        assert np.max(np.abs(got - ref(xd))) < 1.5 * 2.0 ** -23
    big = jnp.asarray([1e5, -3e7, 1e18, -1e30, 3.0e38], jnp.float32)
    for fast in (terrain.fast_sin, terrain.fast_cos):
        v = np.asarray(fast(big))
        assert np.all(np.isfinite(v)) and np.all(np.abs(v) <= 1.0 + 1e-6)
