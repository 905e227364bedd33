"""The paper's offspring generation for UAV paths: single-point crossover on the waypoint
sequence, then the preference-point targeted mutation (Shen et al., Drones 2021, Section
2.2.2, Formulas 16-19, Algorithms 3 and 4).

This is the one module that knows both the engine (:class:`~uavjax.engine.core.Population`)
and the UAV model (paths, terrain, no-fly zones).

Mutation of waypoint ``j`` of child ``X`` (Formula 16)::

    x' = x_p + F (x_r - x_j),   y' = y_p + F (y_r - y_j),   z' = map(x', y') + h_min

with ``(x_r, y_r)`` the ``j``-th waypoint of a parent drawn uniformly, and the preference point
``(x_p, y_p)`` from one of three rules, chosen by Algorithms 3 and 4:

* Formula 17 (line): the midpoint of the child's neighbouring waypoints ``j - 1`` and ``j + 1``.
* Formula 18 (no-fly zone ``k``): ``c_k + r_k (cos a, sin a)`` with ``a = N(0,1) theta`` or
  ``a = pi + N(0,1) theta`` (probability 1/2 each), ``theta`` the waypoint's bearing from
  ``c_k``.
* Formula 19 (terrain): ``(x_j, y_j) + sigma N(0, I)``.

Algorithm 3 (per child, per draw; push stage: Formula 17 always):

* pull and ``X not in q5'(j)`` (waypoint ``j`` violates the no-fly constraint): Algorithm 4 with
  the no-fly arrays; if the new waypoint lies outside every zone, add ``X`` to ``q5'(j)``;
* else pull and ``X not in q3'(j)``: Algorithm 4 with the terrain arrays; if the new waypoint
  clears the terrain by ``h_min``, add ``X`` to ``q3'(j)``;
* else Formula 17.

Algorithm 4: if ``q(j)`` is non-empty, ``x_p`` is the ``j``-th waypoint of a random member of
``q(j)`` (no-fly; the terrain branch's printed line 21 says ``q'(j)``, see ``PMParams``);
otherwise, with probability ``exp(-3 |q'(j)| / N)``, a random member of ``q'(j)``; otherwise
Formula 18 or 19.

Readings of details the text leaves open are listed in ``docs/paper-notes.md`` (section
"Preference-point mutation") and are parameters of :class:`PMParams` where they are choices.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.extend.random as jex_random
import jax.numpy as jnp
import numpy as np

from uavjax.algorithms import polygon_variation
from uavjax.engine import operators
from uavjax.engine import options as opts
from uavjax.engine.core import Population
from uavjax.paths import to_decisions, to_path
from uavjax.scenarios import Scenario
from uavjax.terrain import height
from uavjax.terrain_bounds import FLOAT_MARGIN, segment_margin

__all__ = [
    "PMParams",
    "DEFAULT_PARAMS",
    "RULE_LINE",
    "RULE_NOFLY",
    "RULE_TERRAIN",
    "RULE_MEMBER",
    "RULE_BACKUP",
    "q_masks",
    "n_mutations",
    "mutation_step",
    "preference_mutation",
    "single_point_crossover",
    "uav_offspring",
]

# Which rule made a draw's preference point (returned by `mutation_step` for inspection).
RULE_LINE = 0  # Formula 17
RULE_NOFLY = 1  # Formula 18
RULE_TERRAIN = 2  # Formula 19
RULE_MEMBER = 3  # a random member of q(j) (Algorithm 4 line 10)
RULE_BACKUP = 4  # a random member of q'(j) (Algorithm 4 lines 5, 16; line 21 when literal)


class PMParams(NamedTuple):
    """Parameters of the preference-point mutation.

    Every field but ``local_rate`` may be a traced array; ``local_rate`` fixes the number of
    draws per child (a loop length), so it must be a Python number.

    Attributes:
      F: variation factor of Formula 16 (Table 3: 0.5).
      local_rate: local mutation rate ``P_l``; ``n = round(N_w P_l)`` draws per child (Table 3:
        0.5, so 10 draws for ``N_w = 20``).
      sigma_terrain: standard deviation of Formula 19's Gaussian, as a fraction of the box's
        x and y spans (not given in the paper; 0.05 = 15 km on the 300 km maps, about the
        e-folding radius ``sqrt(L)`` of Table 1's peaks, 12-17 km).
      theta_scale: multiplier of Formula 18's angle spread ``theta`` (1.0 = as printed).
      zone_margin: Formula 18's point sits at radius ``r (1 + zone_margin)`` (0 = on the
        circle, as printed). A segment between two points on a circle is a chord and cuts
        into the disc; a margin lets it clear.
      clip: clip the mutated ``(x', y')`` into the box before ``z' = map + h_min``, and ``z'``
        into ``[lower_z, upper_z]`` (the paper is silent; the decisions must stay in the box).
      backup_complement: Algorithm 4's backup draw happens with probability
        ``exp(-3 |q'(j)| / N)`` as printed (False) or ``1 - exp(-3 |q'(j)| / N)`` (True). As
        printed it is 1 for an empty ``q'(j)``, where there is nothing to draw: an empty
        ``q'(j)`` always falls through to the formula under either reading.
      terrain_member_backup: the terrain branch with a non-empty ``q3(j)`` draws from
        ``q3'(j)``, as Algorithm 4 line 21 is printed (True), or from ``q3(j)``, like the
        no-fly branch (False).
      altitude: ``"point"`` is Formula 16 as printed, ``z' = map(x', y') + h_min``;
        ``"segment"`` (default) is the lowest altitude at least that high which also keeps
        every terrain sample of the two segments meeting at the waypoint ``h_min`` above the
        ground, given the neighbours' altitudes (on the safe model's launch leg: above the
        ground). Formula 16 is its one-sample case. The printed rule cannot make a path
        feasible: the fixed start is 0.29 above the ground, so the first segment's samples
        clear ``h_min`` only if the first waypoint sits far higher than ``map + h_min``, and
        no operator ever raises ``z`` (crossover moves whole waypoints); see
        ``docs/paper-notes.md``. Static (a Python string).
      z_margin: added to the mutated altitude so that float32 rounding of
        ``(map + h_min) - map`` never reads as a violation (1e-3 = 1 m on km maps).
    """

    F: float = 0.5
    local_rate: float = 0.5
    sigma_terrain: float = 0.05
    theta_scale: float = 1.0
    zone_margin: float = 0.0
    clip: bool = True
    backup_complement: bool = False
    terrain_member_backup: bool = True
    altitude: str = "segment"
    z_margin: float = 1e-3


DEFAULT_PARAMS = PMParams()  # Table 3 (F = 0.5, P_l = 0.5) and the readings above

#: What each :class:`PMParams` field accepts, checked by :func:`check_params` (a traced field
#: passes unchecked). ``local_rate`` sets a loop length, so it must be a plain number; above 1
#: a child gets more draws than it has waypoints (each draw picks one at random), and the cap
#: of 5 is the CLI's ``--local-rate`` range.
PM_RULES = {
    "F": opts.real(0.0),
    "local_rate": opts.real(0.0, 5.0),
    "sigma_terrain": opts.real(0.0),
    "theta_scale": opts.real(0.0),
    "zone_margin": opts.real(0.0),
    "clip": opts.flag(),
    "backup_complement": opts.flag(),
    "terrain_member_backup": opts.flag(),
    "altitude": opts.choice("segment", "point"),
    "z_margin": opts.real(0.0),
}


def check_params(params: PMParams) -> PMParams:
    """``params`` if every field passes :data:`PM_RULES`; else :class:`OptionError` naming it."""
    opts.check(params._asdict(), PM_RULES)
    if isinstance(params.local_rate, jax.core.Tracer):
        raise opts.OptionError("option local_rate: must be a plain number (it sets the number "
                               "of draws, a loop length), got a traced value")
    return params


def q_masks(aux: dict) -> tuple[jax.Array, jax.Array]:
    """The membership arrays ``q3`` and ``q5`` of Algorithm 3 as boolean masks ``(N, N_w)``.

    ``q3[i, j]``: individual ``i`` satisfies the terrain constraint at waypoint ``j``, i.e. the
    segment ending at waypoint ``j`` has a zero terrain term (``aux["segment_terrain"][i, j - 1]
    <= 0``); ``q5`` likewise for the no-fly term ``aux["segment_nofly"]``. Column 0, the fixed
    start, is True (never mutated). In the paper's notation ``q3(j) = {i : q3[i, j]}``.

    Args:
      aux: the UAV problem's ``Population.aux``, ``{"segment_terrain": (N, N_w - 1),
        "segment_nofly": (N, N_w - 1)}``.
    """

    def mask(seg):
        ok = jnp.asarray(seg) <= 0.0
        return jnp.concatenate([jnp.ones_like(ok[:, :1]), ok], axis=1)

    return mask(aux["segment_terrain"]), mask(aux["segment_nofly"])


def n_mutations(n_waypoints: int, local_rate: float) -> int:
    """Draws per child, ``n = round(N_w P_l)`` (Algorithm 3 line 6), at least 0."""
    return max(int(round(float(n_waypoints) * float(local_rate))), 0)


# ------------------------------------------------------------------ random numbers
# XLA's CPU backend gets jax's threefry hash as a rolled loop of five rounds (to save compile
# time), and each loop iteration costs a dozen small kernel launches: in a profile of the
# 30-run offspring the generator's loops took about a tenth of its run time. The same hash,
# unrolled, is one fused elementwise kernel per call. The functions below are the partitionable threefry of
# ``jax.random`` (jax's default since 0.5) written out, so every number drawn from a key
# wrapped by :func:`_unrolled_key` has the same bits as from the plain key.

_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _threefry2x32(k1, k2, x1, x2):
    """Threefry-2x32 with 20 rounds (Salmon et al. 2011), as ``jax.random`` computes it."""
    ks = (k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA))
    x1 = x1 + ks[0]
    x2 = x2 + ks[1]
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            x1 = x1 + x2
            x2 = (jax.lax.shift_left(x2, np.uint32(r))
                  | jax.lax.shift_right_logical(x2, np.uint32(32 - r))) ^ x1
        x1 = x1 + ks[(i + 1) % 3]
        x2 = x2 + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x1, x2


def _counts(shape):
    """The 64-bit element counters ``0 .. size - 1`` as (high, low) uint32 words."""
    size = int(np.prod(shape, dtype=np.int64))
    if size >= 2**32:
        raise ValueError(f"uav_variation: random array of {size} elements, at most 2**32 - 1")
    return jnp.zeros(shape, jnp.uint32), jax.lax.iota(jnp.uint32, size).reshape(shape)


def _split(key, shape):
    b1, b2 = _threefry2x32(key[0], key[1], *_counts(shape))
    return jnp.stack([b1, b2], axis=-1)


def _fold_in(key, data):
    b1, b2 = _threefry2x32(key[0], key[1], jnp.uint32(0), jnp.asarray(data, jnp.uint32))
    return jnp.stack([b1, b2])


def _random_bits(key, bit_width, shape):
    b1, b2 = _threefry2x32(key[0], key[1], *_counts(shape))
    if bit_width == 64:
        return jax.lax.shift_left(b1.astype(jnp.uint64), jnp.uint64(32)) | b2.astype(jnp.uint64)
    return (b1 ^ b2).astype({8: jnp.uint8, 16: jnp.uint16, 32: jnp.uint32}[bit_width])


def _seed(seed):
    seed = jnp.asarray(seed)
    high = (jax.lax.shift_right_logical(seed, jnp.asarray(32, seed.dtype))
            if seed.dtype.itemsize == 8 else jnp.zeros((), seed.dtype))
    return jnp.stack([high.astype(jnp.uint32), seed.astype(jnp.uint32)])


_UNROLLED = jex_random.define_prng_impl(
    key_shape=(2,), seed=_seed, split=_split, random_bits=_random_bits, fold_in=_fold_in,
    name="threefry2x32_unrolled", tag="fu")


def _unrolled_key(key: jax.Array) -> jax.Array:
    """``key`` on the unrolled hash (same bits); unchanged where that would not hold (another
    generator, or jax's non-partitionable threefry)."""
    if not jax.config.jax_threefry_partitionable:
        return key
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if str(jax.random.key_impl(key)) != "threefry2x32":
            return key
        key = jax.random.key_data(key)
    if key.shape[-1:] != (2,) or key.dtype != jnp.uint32:
        return key
    return jax.random.wrap_key_data(key, impl=_UNROLLED)


class _Draws(NamedTuple):
    """The random numbers of one draw of Algorithm 3 for every child (leading axis ``N``).

    Drawing them apart from the draw's arithmetic lets :func:`preference_mutation` make all
    of its draws' numbers in one batched call per kind before its loop: on a CPU each call
    of the counter-based generator is a small loop of its own, and inside the draw loop these
    calls cost more than the draw's arithmetic. The numbers are the same bits as drawn one
    draw at a time (the generator is elementwise in its keys).
    """

    j: jax.Array  # int32, the waypoint drawn, in 1 .. N_w - 2
    r: jax.Array  # int32, the parent of x_r before skipping the child's own index
    u_member: jax.Array  # uniform, which member of the pool
    u_backup: jax.Array  # uniform, Algorithm 4's backup test
    u_flip: jax.Array  # uniform, Formula 18's half-turn
    n_angle: jax.Array  # standard normal, Formula 18's angle
    n_terrain: jax.Array  # (N, 2) standard normal, Formula 19
    k_polygon: jax.Array  # key of Formula 18's polygon counterpart (unused without polygons)


def _draw(key: jax.Array, n: int, n_w: int, n_par: int) -> _Draws:
    kj, kr, kpool, kprob, k18, k19 = jax.random.split(key, 6)
    k1, k2 = jax.random.split(k18)
    return _Draws(
        j=jax.random.randint(kj, (n,), 1, n_w - 1),
        r=jax.random.randint(kr, (n,), 0, n_par - 1),
        u_member=jax.random.uniform(kpool, (n,)),
        u_backup=jax.random.uniform(kprob, (n,)),
        u_flip=jax.random.uniform(k1, (n,)),
        n_angle=jax.random.normal(k2, (n,)),
        n_terrain=jax.random.normal(k19, (n, 2)),
        k_polygon=jax.random.fold_in(k18, 1),
    )


def _parent_point(d: _Draws, parents_paths: jax.Array) -> jax.Array:
    """``x_r (N, 2)``: waypoint ``j_i`` of a parent other than index ``i`` (the paper's
    "another individual"). The parents do not change over the draws, so
    :func:`preference_mutation` takes these for all draws before its loop."""
    n_par = parents_paths.shape[0]
    rows = jnp.arange(d.j.shape[0])
    r = jnp.where(d.r >= rows % n_par, d.r + 1, d.r) if n_par > 1 else jnp.zeros_like(d.r)
    return parents_paths[r, d.j, :2]


# ------------------------------------------------------------------ pool members

def _running_counts(masks: jax.Array) -> jax.Array:
    """``csum[p, m, c]`` = members ``0 .. m`` with ``masks[p, :, c]`` True (int32, like
    ``masks (P, N, N_w)``); the last row holds the column counts.

    In two levels, blocks of about ``sqrt(N)`` members: running sums inside each block and
    over the block totals, each a short chain of elementwise adds. ``jnp.cumsum`` becomes a
    reduce-window on XLA's CPU backend, which runs several times slower at these sizes.
    """
    x = masks.astype(jnp.int32)
    p, n, c = x.shape
    b = max(int(math.isqrt(max(n - 1, 0))) + 1, 1)
    nb = -(-n // b)
    x = jnp.pad(x, ((0, 0), (0, nb * b - n), (0, 0))).reshape(p, nb, b, c)
    inner = [x[:, :, 0]]
    for s in range(1, b):
        inner.append(inner[-1] + x[:, :, s])
    before = [jnp.zeros_like(inner[-1][:, 0])]
    for s in range(1, nb):
        before.append(before[-1] + inner[-1][:, s - 1])
    out = jnp.stack(inner, axis=2) + jnp.stack(before, axis=1)[:, :, None]
    return out.reshape(p, nb * b, c)[:, :n]


def _pick(csum, pool, j, u) -> jax.Array:
    """A uniformly random member of column ``j_i`` of pool ``pool_i`` for each child: the
    ``k``-th, ``k = floor(u count)`` (0 where the pool is empty; callers mask that case).

    The ``k``-th member is the first ``m`` whose running count exceeds ``k``, found by a
    binary search of ``log2 N`` steps, each one gather per child: no child-by-member
    ``(N, N)`` matrix.
    """
    n = csum.shape[1]
    count = csum[pool, n - 1, j]
    k = jnp.minimum(jnp.floor(u * count).astype(jnp.int32), jnp.maximum(count - 1, 0))
    lo = jnp.zeros_like(k)
    hi = jnp.full_like(k, n - 1)
    for _ in range(max(n - 1, 1).bit_length()):
        mid = (lo + hi) // 2
        right = csum[pool, mid, j] <= k
        lo = jnp.where(right, mid + 1, lo)
        hi = jnp.where(right, hi, mid)
    return jnp.where(count > 0, lo, 0)


# ------------------------------------------------------------------ zones

def _zone_columns(scenario: Scenario):
    """The circles as Python-indexed columns ``(cx, cy, r)``: a loop over the few zones keeps
    every operation elementwise over the waypoints (a reduction over a short minor axis is
    handed by XLA's CPU backend to a library kernel that costs more than the arithmetic)."""
    z = scenario.zones_r.shape[0]
    return [(scenario.zones_xy[k, 0], scenario.zones_xy[k, 1], scenario.zones_r[k])
            for k in range(z)]


def _zone_distance(xy, cx, cy):
    dx = xy[..., 0] - cx
    dy = xy[..., 1] - cy
    return jnp.sqrt(dx * dx + dy * dy)


def _outside_zones(xy: jax.Array, scenario: Scenario) -> jax.Array:
    """True where the points ``(..., 2)`` lie outside (or on) every no-fly circle."""
    ok = jnp.ones(xy.shape[:-1], bool)
    for cx, cy, r in _zone_columns(scenario):
        ok = ok & (_zone_distance(xy, cx, cy) >= r)
    return ok


def _zone_point(u_flip: jax.Array, n_angle: jax.Array, xy: jax.Array, scenario: Scenario,
                theta_scale, margin=0.0) -> jax.Array:
    """Formula 18 for each waypoint ``xy (N, 2)``: a point on the circle of the zone it is
    deepest in (smallest ``d / r``, the first such; for a waypoint inside no zone, whose
    segment violates elsewhere, the zone it is relatively nearest), at angle ``N(0,1) theta``
    or ``pi + N(0,1) theta``, ``theta`` = the waypoint's bearing from the zone's centre
    (``u_flip`` uniform and ``n_angle`` standard normal, one per waypoint)."""
    zones = _zone_columns(scenario)
    if not zones:
        return xy  # no zone to move to; only reachable with hand-made masks
    best = cx = cy = r = None
    for zx, zy, zr in zones:
        # zero-radius zones are padding (see UAVProblem): never the zone to move to
        ratio = jnp.where(zr > 0, _zone_distance(xy, zx, zy) / jnp.where(zr > 0, zr, 1.0),
                          jnp.inf)
        if best is None:
            best = ratio
            cx, cy, r = (jnp.broadcast_to(v, ratio.shape) for v in (zx, zy, zr))
            continue
        closer = ratio < best
        best = jnp.where(closer, ratio, best)
        cx, cy, r = (jnp.where(closer, v, w) for v, w in ((zx, cx), (zy, cy), (zr, r)))
    theta = jnp.arctan2(xy[:, 1] - cy, xy[:, 0] - cx)  # atan2(0, 0) = 0: finite at the centre
    flip = u_flip > 0.5  # Formula 18's "if rand > 0.5": angle 0-based
    a = jnp.where(flip, 0.0, jnp.pi) + n_angle * theta * theta_scale
    rad = r * (1.0 + margin)
    return jnp.stack([cx + rad * jnp.cos(a), cy + rad * jnp.sin(a)], axis=1)


# ------------------------------------------------------------------ altitude

def _segment_altitude(prev, nxt, j, new_xy, scenario: Scenario) -> jax.Array:
    """The lowest altitude ``(N,)`` of waypoint ``j`` at ``new_xy`` keeping both adjacent
    segments clear; ``prev``, ``nxt``: waypoints ``j - 1`` and ``j + 1``, ``(N, 3)``.

    Segment ``j-1 -> j`` is sampled at ``t = m / n`` (``m = 1..n``) with altitude
    ``z_a + t (z - z_a)``, which clears ``h(p_t) + c`` iff ``z >= z_a + (h(p_t) + c - z_a) / t``;
    segment ``j -> j+1`` at ``t < 1`` has altitude ``z + t (z_b - z)``, which clears iff
    ``z >= (h(p_t) + c - t z_b) / (1 - t)`` (its ``t = 1`` sample is waypoint ``j+1`` itself).
    ``c = h_min``, except on the safe model's launch leg (``c = 0`` before its end). In the
    safe model ``c`` also carries what that model requires beyond it: the segment's
    between-sample margin and the float32 allowance, and the outgoing segment is sampled at
    ``t = 0`` too (the waypoint itself, under the outgoing segment's margin).

    The layout (samples on the minor axis) and the reductions are kept as they were when
    the results were first recorded: with the samples leading, some altitudes of a vmapped
    sweep moved by one float32 step (XLA turns the divisions by ``t`` into products with
    ``1 / t`` in some layouts and not in others).
    """
    safe = scenario.constraint_model == "safe"
    n_m = scenario.n_samples_safe if safe else scenario.n_samples
    t = jnp.arange(1, n_m + 1, dtype=jnp.float32) / n_m
    p_in = prev[:, None, :2] + t[None, :, None] * (new_xy[:, None, :] - prev[:, None, :2])
    t_out = jnp.concatenate([jnp.zeros(1, t.dtype), t[:-1]]) if safe else t[:-1]
    p_out = new_xy[:, None, :] + t_out[None, :, None] * (nxt[:, None, :2] - new_xy[:, None, :])
    pts = jnp.concatenate([p_in, p_out], axis=1)
    # The barrier keeps the terrain kernel out of the reductions below: fused into a
    # reduction, XLA's CPU backend runs it unvectorised (measured 6x slower).
    h = jax.lax.optimization_barrier(height(pts[..., 0], pts[..., 1], scenario.terrain))
    h_in, h_out = h[:, :n_m], h[:, n_m:]
    c_in = jnp.where((j == 1)[:, None] & safe & (t[None, :] < 1.0), 0.0, scenario.h_min)
    c_out = jnp.broadcast_to(scenario.h_min, h_out.shape)
    if safe:
        m_in = segment_margin(prev[:, :2], new_xy, scenario.terrain, n_m)[:, None]
        m_out = segment_margin(new_xy, nxt[:, :2], scenario.terrain, n_m)[:, None]
        c_in = c_in + m_in + FLOAT_MARGIN * jnp.maximum(1.0, jnp.abs(h_in) + scenario.h_min)
        c_out = c_out + m_out + FLOAT_MARGIN * jnp.maximum(1.0, jnp.abs(h_out) + scenario.h_min)
    need_in = prev[:, 2:3] + (h_in + c_in - prev[:, 2:3]) / t[None, :]
    need_out = (h_out + c_out - t_out[None, :] * nxt[:, 2:3]) / (1.0 - t_out[None, :])
    return jnp.maximum(jnp.max(need_in, axis=1), jnp.max(need_out, axis=1, initial=-jnp.inf))


# ------------------------------------------------------------------ one draw

def mutation_step(
    key: jax.Array,
    paths: jax.Array,
    parents_paths: jax.Array,
    q3: jax.Array,
    q5: jax.Array,
    q3b: jax.Array,
    q5b: jax.Array,
    push: jax.Array,
    scenario: Scenario,
    params: PMParams = DEFAULT_PARAMS,
) -> tuple[jax.Array, jax.Array, jax.Array, dict]:
    """One draw of Algorithm 3 (lines 9-29) for every child at once.

    Each child ``i`` draws a free waypoint ``j_i`` uniformly from ``1 .. N_w - 2`` (0-based;
    the paper's ``randi(2, N_w)`` excludes the start, and the end is fixed too), picks its
    preference point by Algorithms 3-4 and applies Formula 16. Preference points taken from
    members use the children's waypoints as they stand before this draw.

    Args:
      key: PRNG key.
      paths: children ``(N, N_w, 3)``, the population ``p`` of Algorithm 3.
      parents_paths: parents ``(N_p, N_w, 3)``, ``N_p >= 2``; ``x_r`` is the ``j``-th waypoint of
        parent ``r``, uniform over the parents other than index ``i``.
      q3, q5: membership masks ``(N, N_w)`` of the children (rows aligned with ``paths``).
      q3b, q5b: their backup copies ``q3'``, ``q5'`` as they stand.
      push: bool scalar, the PPS push stage (Formula 17 only).
      scenario: the scenario (box, terrain, zones, ``h_min``).
      params: :class:`PMParams`.

    Returns:
      ``(paths, q3b, q5b, info)``; ``info`` holds per child ``j`` (N,), ``rule`` (N,) (one of
      the ``RULE_*`` codes), ``xp`` (N, 2), ``xr`` (N, 2), ``x`` (N, 2) (the waypoint before).
    """
    n, n_w, _ = paths.shape
    d = _draw(_unrolled_key(key), n, n_w, parents_paths.shape[0])
    counts = _running_counts(jnp.stack([q5, q3, q5b, q3b]))
    paths, q3b, q5b, _, info = _step(d, _parent_point(d, parents_paths), counts, paths, q3b,
                                     q5b, push, scenario, params)
    return paths, q3b, q5b, info


class _Choice(NamedTuple):
    """Which rule each child's draw takes (Algorithms 3 and 4)."""

    nofly: jax.Array  # bool, Formula 18's branch (pull, waypoint not in q5'(j))
    terrain: jax.Array  # bool, Formula 19's branch (pull, in q5'(j), not in q3'(j))
    rule: jax.Array  # int32, RULE_*
    member: jax.Array  # int32, the pool member drawn (meaningful for RULE_MEMBER/BACKUP)


def _choose(d: _Draws, counts, in_q5b, in_q3b, push, params: PMParams) -> _Choice:
    """Algorithm 3's branch and Algorithm 4 on the arrays of the branch taken (column
    ``j_i``). ``counts``: :func:`_running_counts` of the pools ``q5, q3, q5', q3'``."""
    n = counts.shape[1]
    j = d.j
    pull = ~jnp.asarray(push, bool)
    nofly = pull & ~in_q5b
    terrain = pull & in_q5b & ~in_q3b
    branch = jnp.where(nofly, 0, 1)
    size_q = counts[branch, n - 1, j]
    size_qb = counts[branch + 2, n - 1, j]
    p_backup = jnp.exp(-3.0 * size_qb / n)
    p_backup = jnp.where(jnp.asarray(params.backup_complement, bool), 1.0 - p_backup, p_backup)
    use_backup = (d.u_backup < p_backup) & (size_qb > 0)
    line21 = terrain & jnp.asarray(params.terrain_member_backup, bool)
    has_q = size_q > 0
    from_member = has_q & ~line21
    from_backup = (has_q & line21) | (~has_q & use_backup)
    member = _pick(counts, jnp.where(from_member, branch, branch + 2), j, d.u_member)
    rule = jnp.where(nofly, RULE_NOFLY, jnp.where(terrain, RULE_TERRAIN, RULE_LINE))
    rule = jnp.where((nofly | terrain) & from_member, RULE_MEMBER, rule)
    rule = jnp.where((nofly | terrain) & from_backup, RULE_BACKUP, rule)
    return _Choice(nofly, terrain, rule, member)


def _preference_point(d: _Draws, choice: _Choice, xy, win, scenario: Scenario,
                      params: PMParams) -> jax.Array:
    """``x_p (N, 2)`` by the rule chosen: Formula 17, 18 or 19, or a pool member's waypoint.
    ``xy``: the children's ``(N, N_w, 2)``; ``win``: waypoints ``j - 1, j, j + 1``."""
    x = win[:, 1, :2]
    mid = 0.5 * (win[:, 0, :2] + win[:, 2, :2])  # Formula 17
    xp_member = xy[choice.member, d.j]
    span = scenario.upper[:2] - scenario.lower[:2]
    gauss = x + params.sigma_terrain * span * d.n_terrain  # Formula 19
    circle = _zone_point(d.u_flip, d.n_angle, x, scenario, params.theta_scale,
                         params.zone_margin)  # Formula 18
    circle = polygon_variation.zone_point(d.k_polygon, x, circle, scenario, params.zone_margin)
    rc = choice.rule[:, None]
    return jnp.select(
        [rc == RULE_NOFLY, rc == RULE_TERRAIN, rc >= RULE_MEMBER],
        [circle, gauss, xp_member],
        mid,
    )


def _new_waypoint(xp, xr, win, j, scenario: Scenario, params: PMParams):
    """Formula 16 with the altitude rule: the new waypoint ``(N, 3)`` and the ground height
    under it."""
    x = win[:, 1, :2]
    new_xy = xp + params.F * (xr - x)
    do_clip = jnp.asarray(params.clip, bool)
    new_xy = jnp.where(do_clip, jnp.clip(new_xy, scenario.lower[:2], scenario.upper[:2]), new_xy)
    # Not batched with the segment samples' heights: the vectorised kernel can round the
    # last bit differently from this one, and the results are kept bit for bit.
    ground = height(new_xy[:, 0], new_xy[:, 1], scenario.terrain)
    z = ground + scenario.h_min
    if params.altitude == "segment":
        z = jnp.maximum(z, _segment_altitude(win[:, 0], win[:, 2], j, new_xy, scenario))
    elif params.altitude != "point":
        raise ValueError(f"PMParams.altitude must be 'segment' or 'point', got {params.altitude!r}")
    z = z + params.z_margin
    z = jnp.where(do_clip, jnp.clip(z, scenario.lower[2], scenario.upper[2]), z)
    return jnp.concatenate([new_xy, z[:, None]], axis=1), ground


def _step(d: _Draws, xr, counts, paths, q3b, q5b, push, scenario: Scenario, params: PMParams):
    """:func:`mutation_step` on drawn numbers ``d`` and parent points ``xr``; ``counts`` =
    :func:`_running_counts` of ``(q5, q3, q5b, q3b)``. Returns the counts with the backups'
    part updated too, for the next draw."""
    n = paths.shape[0]
    rows = jnp.arange(n)
    j = d.j
    win = paths[rows[:, None], j[:, None] + jnp.arange(-1, 2)]  # waypoints j - 1, j, j + 1
    in_q5b, in_q3b = q5b[rows, j], q3b[rows, j]
    choice = _choose(d, counts, in_q5b, in_q3b, push, params)
    xp = _preference_point(d, choice, paths[..., :2], win, scenario, params)
    new, ground = _new_waypoint(xp, xr, win, j, scenario, params)
    paths = paths.at[rows, j].set(new)

    # Backup arrays (Algorithm 3 lines 15, 22-23): only a new waypoint that itself satisfies
    # the constraint joins (the text: "we add new individuals that satisfy the constraints").
    new_xy = new[:, :2]
    ok5 = _outside_zones(new_xy, scenario) & polygon_variation.outside_polygons(new_xy, scenario)
    ok3 = new[:, 2] >= ground + scenario.h_min - 1e-5 * jnp.maximum(1.0, jnp.abs(ground))
    q5b = q5b.at[rows, j].set(in_q5b | (choice.nofly & ok5))
    q3b = q3b.at[rows, j].set(in_q3b | (choice.terrain & ok3))
    counts = jax.lax.dynamic_update_slice(counts, _running_counts(jnp.stack([q5b, q3b])),
                                          (2, 0, 0))
    info = {"j": j, "rule": choice.rule, "xp": xp, "xr": xr, "x": win[:, 1, :2]}
    return paths, q3b, q5b, counts, info


def preference_mutation(
    key: jax.Array,
    children_paths: jax.Array,
    parents: Population | jax.Array,
    q3: jax.Array,
    q5: jax.Array,
    push: jax.Array,
    scenario: Scenario,
    params: PMParams = DEFAULT_PARAMS,
) -> jax.Array:
    """Algorithm 3 lines 4-31: ``n = round(N_w P_l)`` preference-point mutations per child.

    Draw ``t`` of every child runs at once (:func:`mutation_step` with the key
    ``fold_in(key, t)``; its random numbers and parent points for all ``n`` draws are made
    before the loop, the same bits); a ``lax.scan`` runs the ``n`` draws in order, so the
    draws of one child are sequential exactly as in the paper (each sees the waypoints and
    the backup arrays left by the previous ones). Relaxed: the paper loops child by child,
    so child ``i`` would also see the backup entries and mutated waypoints of children
    ``< i``; here draw ``t`` sees everything done in draws ``< t`` by every child, but not
    what other children do in the same draw ``t``. The paper's order of children is
    arbitrary, so this is one more arbitrary interleaving; what changes is only how soon a
    repaired waypoint becomes available to others, by at most one draw.

    Args:
      key: PRNG key.
      children_paths: ``(N, N_w, 3)`` offspring after crossover.
      parents: the parent :class:`Population` (its ``x`` are flat decisions) or parent paths
        ``(N_p, N_w, 3)``; the source of ``x_r``.
      q3, q5: membership masks of the children ``(N, N_w)`` (``uav_offspring`` gets them by
        crossing the parents' :func:`q_masks` with the paths, Algorithm 3 lines 1-3).
      push: bool scalar, True in the PPS push stage (Formula 17 only).
      scenario, params: see :func:`mutation_step`.

    Returns:
      Mutated paths ``(N, N_w, 3)``; start and end untouched.
    """
    parents_paths = _paths_of(parents, scenario)
    n, n_w, _ = children_paths.shape
    n_draws = n_mutations(n_w, params.local_rate)
    key = _unrolled_key(key)
    draws = jax.vmap(lambda t: _draw(jax.random.fold_in(key, t), n, n_w, parents_paths.shape[0]))(
        jnp.arange(n_draws, dtype=jnp.uint32))
    xr = jax.vmap(_parent_point, in_axes=(0, None))(draws, parents_paths)
    # Algorithm 3 lines 4-5: the backups start as copies of q3 and q5.
    fixed = _running_counts(jnp.stack([q5, q3]))
    counts = jnp.concatenate([fixed, fixed])

    def body(carry, drawn):
        paths, q3b, q5b, counts = carry
        paths, q3b, q5b, counts, _ = _step(*drawn, counts, paths, q3b, q5b, push, scenario,
                                           params)
        return (paths, q3b, q5b, counts), None

    (paths, _, _, _), _ = jax.lax.scan(body, (children_paths, q3, q5, counts), (draws, xr))
    return paths


def _paths_of(parents: Population | jax.Array, scenario: Scenario) -> jax.Array:
    if isinstance(parents, Population):
        return to_path(parents.x, scenario)
    return jnp.asarray(parents, jnp.float32)


def single_point_crossover(key: jax.Array, a: jax.Array, b: jax.Array) -> jax.Array:
    """One child per pair: free waypoints ``1 .. c`` from ``a``, ``c + 1 .. N_w - 2`` from
    ``b``, with the cut ``c`` uniform in ``1 .. N_w - 3`` so that each parent gives at least one
    free waypoint (:func:`uavjax.engine.operators.single_point_crossover` on the free
    sequence); start and end come from ``a`` (they are fixed). Works on any trailing
    per-waypoint features ``(N, N_w, k)`` (paths with their membership masks stacked on).

    With ``N_w < 4`` (a single free waypoint) there is no cut and the child is ``a``.
    """
    n_w = a.shape[1]
    if n_w < 4:
        return a
    free = operators.single_point_crossover(key, a[:, 1:-1], b[:, 1:-1], lo=1, hi=n_w - 3)
    return jnp.concatenate([a[:, :1], free, a[:, -1:]], axis=1)


def uav_offspring(
    key: jax.Array,
    parents: Population,
    push: jax.Array,
    scenario: Scenario,
    params: PMParams = DEFAULT_PARAMS,
    mating: tuple[jax.Array, jax.Array] | None = None,
) -> jax.Array:
    """The paper's offspring generation (Algorithm 3): ``N`` children as flat decisions.

    1. Mating: ``N`` pairs ``(a_i, b_i)`` by binary tournaments on the parents' CV (PlatEMO
       NSGA-III), unless ``mating = (ia, ib)`` index arrays ``(N,)`` are given.
    2. Single-point crossover of each pair on the free-waypoint sequence, one child per pair
       (PlatEMO's ``OperatorGAhalf`` convention). The parents' ``q3``/``q5`` masks
       (:func:`q_masks` of ``parents.aux``) are crossed with the same cut: crossover moves
       waypoints without changing them, so their memberships move with them (the paper:
       "it is unnecessary to recalculate the constraint function ... when updating q3 and
       q5"; the one segment that straddles the cut is not re-evaluated, as in the paper).
    3. :func:`preference_mutation` of every child.

    Args:
      key: PRNG key.
      parents: the current population; ``aux`` must hold ``segment_terrain`` and
        ``segment_nofly``.
      push: bool scalar, True in the push stage.
      scenario: the scenario.
      params: :class:`PMParams`.
      mating: optional ``(ia, ib)`` parent indices.

    Returns:
      Children decisions ``(N, 3 (N_w - 2))``, inside the box when ``params.clip``.
    """
    k_mate, k_cross, k_mut = jax.random.split(_unrolled_key(key), 3)
    n = parents.x.shape[0]
    if mating is None:
        ka, kb = jax.random.split(k_mate)
        ia, ib = operators.tournament(ka, n, parents.cv), operators.tournament(kb, n, parents.cv)
    else:
        ia, ib = mating
    paths = to_path(parents.x, scenario)
    q3, q5 = q_masks(parents.aux)
    feats = jnp.concatenate(
        [paths, q3[..., None].astype(paths.dtype), q5[..., None].astype(paths.dtype)], axis=-1
    )
    child = single_point_crossover(k_cross, feats[ia], feats[ib])
    c_paths, c_q3, c_q5 = child[..., :3], child[..., 3] > 0.5, child[..., 4] > 0.5
    out = preference_mutation(k_mut, c_paths, paths, c_q3, c_q5, push, scenario, params)
    return to_decisions(out)
