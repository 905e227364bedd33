"""Variation and mating-selection operators, batched over the population.

Every operator is a pure function of an explicit PRNG key and arrays with a leading member
axis; all are jittable and vmappable and return decisions clipped to ``[lower, upper]``.

The real-coded GA operators follow PlatEMO's ``OperatorGA`` / ``OperatorGAhalf`` and
``OperatorDE`` (Tian et al., PlatEMO, IEEE CIM 2017), which the compared algorithms of Shen et
al. (Drones 2021) were run with:

* SBX (Deb & Agrawal 1995) without the bound-aware spread, per-variable swap probability 0.5,
  whole pairs left uncrossed with probability ``1 - prob``;
* polynomial mutation (Deb & Goyal 1996) in its bound-aware form, each variable mutated with
  probability ``prob`` (default ``1 / D``);
* DE/rand/1 and DE/best/1 (Storn & Price 1997) with binomial crossover.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax.engine.order import smallest_indices


def _bounds(lower, upper, d: int) -> tuple[jax.Array, jax.Array]:
    lo = jnp.broadcast_to(jnp.asarray(lower, jnp.float32), (d,))
    hi = jnp.broadcast_to(jnp.asarray(upper, jnp.float32), (d,))
    return lo, hi


def _sbx_beta(key: jax.Array, shape: tuple[int, int], eta: float, prob: float) -> jax.Array:
    """The SBX spread factor of PlatEMO's ``GAreal`` (see :func:`sbx`)."""
    k_mu, k_sign, k_swap, k_pair = jax.random.split(key, 4)
    mu = jax.random.uniform(k_mu, shape, jnp.float32)
    e = 1.0 / (eta + 1.0)
    # mu in [0, 1): 2 - 2 mu > 0, so both powers are finite.
    beta = jnp.where(mu <= 0.5, (2.0 * mu) ** e, (2.0 - 2.0 * mu) ** (-e))
    sign = jnp.where(jax.random.bernoulli(k_sign, 0.5, shape), -1.0, 1.0)
    beta = beta * sign
    beta = jnp.where(jax.random.uniform(k_swap, shape) < 0.5, 1.0, beta)
    no_cross = jax.random.uniform(k_pair, (shape[0], 1)) > prob
    return jnp.where(no_cross, 1.0, beta)


def sbx(key: jax.Array, parents_a: jax.Array, parents_b: jax.Array, lower, upper,
        eta: float = 20.0, prob: float = 1.0) -> jax.Array:
    """Simulated binary crossover, one child per pair (PlatEMO ``OperatorGAhalf``).

    With ``mu ~ U(0, 1)`` per variable, ``beta = (2 mu)^(1/(eta+1))`` if ``mu <= 0.5`` else
    ``(2 - 2 mu)^(-1/(eta+1))``, a random sign, ``beta := 1`` per variable with probability
    0.5 and for a whole pair with probability ``1 - prob``; the child is
    ``(a + b) / 2 + beta (a - b) / 2`` (so ``beta = 1`` copies ``a``), clipped to the box.

    Args:
      key: PRNG key.
      parents_a, parents_b: ``(N, D)``.
      lower, upper: bounds ``(D,)`` or scalars.
      eta: distribution index ``eta_c``.
      prob: crossover probability per pair.

    Returns:
      ``(N, D)`` children.
    """
    c1, _ = sbx_pair(key, parents_a, parents_b, lower, upper, eta, prob)
    return c1


def sbx_pair(key: jax.Array, parents_a: jax.Array, parents_b: jax.Array, lower, upper,
             eta: float = 20.0, prob: float = 1.0) -> tuple[jax.Array, jax.Array]:
    """SBX producing both children of each pair (PlatEMO ``OperatorGA``).

    Same ``beta`` as :func:`sbx`; children ``(a + b)/2 + beta (a - b)/2`` and
    ``(a + b)/2 - beta (a - b)/2``, clipped to the box.
    """
    n, d = parents_a.shape
    lo, hi = _bounds(lower, upper, d)
    beta = _sbx_beta(key, (n, d), eta, prob)
    mean = 0.5 * (parents_a + parents_b)
    half = 0.5 * beta * (parents_a - parents_b)
    return jnp.clip(mean + half, lo, hi), jnp.clip(mean - half, lo, hi)


def polynomial_mutation(
    key: jax.Array,
    x: jax.Array,
    lower,
    upper,
    eta: float = 20.0,
    prob: float | None = None,
) -> jax.Array:
    """Bound-aware polynomial mutation (PlatEMO's form, Deb & Goyal 1996).

    The decision is first clipped into the box. Each variable mutates with probability
    ``prob`` (default ``1 / D``); with ``mu ~ U(0, 1)``, ``s = U - L``,
    ``d1 = (x - L)/s`` and ``d2 = (U - x)/s``:

    * ``mu <= 0.5``: ``x += s ((2 mu + (1 - 2 mu)(1 - d1)^(eta+1))^(1/(eta+1)) - 1)``,
    * ``mu > 0.5``:  ``x += s (1 - (2 (1 - mu) + 2 (mu - 0.5)(1 - d2)^(eta+1))^(1/(eta+1)))``,

    which keeps ``x`` in ``[L, U]``. A variable with ``U = L`` is left at the bound.
    """
    n, d = x.shape
    lo, hi = _bounds(lower, upper, d)
    p = 1.0 / d if prob is None else prob
    k_site, k_mu = jax.random.split(key)
    site = jax.random.uniform(k_site, (n, d)) < p
    mu = jax.random.uniform(k_mu, (n, d), jnp.float32)
    x = jnp.clip(x, lo, hi)
    span = hi - lo
    safe = jnp.where(span > 0, span, 1.0)
    e = 1.0 / (eta + 1.0)
    a = 1.0 - (x - lo) / safe  # 1 - d1, in [0, 1]
    b = 1.0 - (hi - x) / safe  # 1 - d2, in [0, 1]
    down = (2.0 * mu + (1.0 - 2.0 * mu) * a ** (eta + 1.0)) ** e - 1.0
    up = 1.0 - (2.0 * (1.0 - mu) + 2.0 * (mu - 0.5) * b ** (eta + 1.0)) ** e
    delta = jnp.where(mu <= 0.5, down, up)
    y = jnp.where(site & (span > 0), x + span * delta, x)
    return jnp.clip(y, lo, hi)


def _binomial(key: jax.Array, x: jax.Array, v: jax.Array, cr: float, jrand: bool) -> jax.Array:
    n, d = x.shape
    k_cr, k_j = jax.random.split(key)
    mask = jax.random.uniform(k_cr, (n, d)) < cr
    if jrand:
        j = jax.random.randint(k_j, (n,), 0, d)
        mask = mask | (jnp.arange(d)[None, :] == j[:, None])
    return jnp.where(mask, v, x)


def _de_trial(key, x, base, r1, r2, lower, upper, F: float, CR: float, jrand: bool):
    """Mutant ``v = base + F (r1 - r2)``, binomial crossover with ``x``, clipped to the box."""
    lo, hi = _bounds(lower, upper, x.shape[1])
    v = base + F * (r1 - r2)
    return jnp.clip(_binomial(key, x, v, CR, jrand), lo, hi)


def de_rand_1(key: jax.Array, x: jax.Array, r1: jax.Array, r2: jax.Array, r3: jax.Array,
              lower, upper, F: float = 0.5, CR: float = 1.0, jrand: bool = True) -> jax.Array:
    """DE/rand/1 with binomial crossover (Storn & Price 1997).

    Mutant ``v = r1 + F (r2 - r3)``; trial ``u_j = v_j`` where ``rand_j < CR`` (and at one
    random ``j`` when ``jrand``, so at least one variable comes from ``v``), else ``x_j``;
    clipped to the box. PlatEMO's ``OperatorDE`` is this with ``r1 = x`` and no ``jrand``.
    """
    return _de_trial(key, x, r1, r2, r3, lower, upper, F, CR, jrand)


def de_best_1(key: jax.Array, x: jax.Array, best: jax.Array, r1: jax.Array, r2: jax.Array,
              lower, upper, F: float = 0.5, CR: float = 1.0, jrand: bool = True) -> jax.Array:
    """DE/best/1: ``v = best + F (r1 - r2)``, binomial crossover with ``x`` as in
    :func:`de_rand_1`. ``best`` is ``(D,)`` (one best for all) or ``(N, D)``."""
    return _de_trial(key, x, jnp.broadcast_to(best, x.shape), r1, r2, lower, upper, F, CR, jrand)


def single_point_crossover(
    key: jax.Array,
    a: jax.Array,
    b: jax.Array,
    lo: int = 1,
    hi: int | None = None,
) -> jax.Array:
    """Single-point crossover on a sequence of ``L`` units of size ``k``.

    For each pair a cut ``c`` is drawn uniformly from ``{lo, ..., hi}`` (``hi`` default
    ``L - 1``, inclusive) and the child is ``a[:c] ++ b[c:]`` along the unit axis; e.g. units
    are waypoints ``(x, y, z)`` and the child takes its first ``c`` waypoints from ``a``.

    Args:
      key: PRNG key.
      a, b: ``(N, L, k)``.
      lo, hi: range of the cut (``lo = 0`` allows copying ``b``, ``hi = L`` copying ``a``).

    Returns:
      ``(N, L, k)``.
    """
    n, length = a.shape[0], a.shape[1]
    hi = length - 1 if hi is None else hi
    if not 0 <= lo <= hi <= length:
        raise ValueError(f"single_point_crossover needs 0 <= lo <= hi <= L, got {lo}, {hi}, L={length}")
    c = jax.random.randint(key, (n,), lo, hi + 1)
    from_a = jnp.arange(length)[None, :] < c[:, None]
    return jnp.where(from_a[:, :, None], a, b)


def tournament(key: jax.Array, n: int, *keys_to_compare: jax.Array) -> jax.Array:
    """Binary tournament: ``n`` winners, each of two members drawn uniformly with replacement.

    Members are compared lexicographically on ``keys_to_compare`` (per-member arrays, smaller
    is better), e.g. ``(cv, rank)`` or ``(rank, -crowding)``; a full tie is broken by a fair
    coin (PlatEMO's ``TournamentSelection(2, n, ...)`` keeps the first drawn, which is the same
    in distribution).

    Returns:
      ``(n,)`` int32 indices.
    """
    if not keys_to_compare:
        raise ValueError("tournament needs at least one array to compare")
    size = keys_to_compare[0].shape[0]
    k_draw, k_coin = jax.random.split(key)
    pair = jax.random.randint(k_draw, (2, n), 0, size)
    i, j = pair[0], pair[1]
    first = jax.random.bernoulli(k_coin, 0.5, (n,))
    for arr in reversed(keys_to_compare):
        ai, aj = arr[i], arr[j]
        first = jnp.where(ai < aj, True, jnp.where(ai > aj, False, first))
    return jnp.where(first, i, j).astype(jnp.int32)


def random_indices(
    key: jax.Array,
    n: int,
    N: int,
    k: int,
    distinct: bool = True,
    exclude: jax.Array | None = None,
) -> jax.Array:
    """``k`` random member indices in ``[0, N)`` per row, ``n`` rows (e.g. DE donors).

    With ``distinct`` the ``k`` of a row are distinct (a uniformly random ``k``-subset in
    random order); ``exclude (n,)`` additionally keeps index ``exclude[r]`` out of row ``r``
    (needs ``k <= N - 1``). Without ``distinct``, draws are independent and uniform.

    Returns:
      ``(n, k)`` int32.
    """
    if not distinct:
        return jax.random.randint(key, (n, k), 0, N).astype(jnp.int32)
    need = k + (exclude is not None)
    if need > N:
        raise ValueError(f"random_indices: {k} distinct indices out of {N} (exclude={exclude is not None})")
    u = jax.random.uniform(key, (n, N))
    if exclude is not None:
        u = jnp.where(jnp.arange(N)[None, :] == exclude[:, None], 2.0, u)
    return smallest_indices(u, k)
