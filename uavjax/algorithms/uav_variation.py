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

from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax.engine import operators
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


def q_masks(aux: dict, scenario: Scenario | None = None) -> tuple[jax.Array, jax.Array]:
    """The membership arrays ``q3`` and ``q5`` of Algorithm 3 as boolean masks ``(N, N_w)``.

    ``q3[i, j]``: individual ``i`` satisfies the terrain constraint at waypoint ``j``, i.e. the
    segment ending at waypoint ``j`` has a zero terrain term (``aux["seg_terrain"][i, j - 1]
    <= 0``); ``q5`` likewise for the no-fly term ``aux["seg_nofly"]``. Column 0, the fixed
    start, is True (never mutated). In the paper's notation ``q3(j) = {i : q3[i, j]}``.

    Args:
      aux: the UAV problem's ``Population.aux``, ``{"seg_terrain": (N, N_w - 1),
        "seg_nofly": (N, N_w - 1)}`` (the keys ``segment_terrain`` / ``segment_nofly`` of
        :func:`uavjax.problem.problem` are accepted too).
      scenario: unused (the masks need only the segment terms); accepted for symmetry.
    """
    del scenario

    def mask(seg):
        ok = jnp.asarray(seg) <= 0.0
        return jnp.concatenate([jnp.ones_like(ok[:, :1]), ok], axis=1)

    terrain = aux["seg_terrain"] if "seg_terrain" in aux else aux["segment_terrain"]
    nofly = aux["seg_nofly"] if "seg_nofly" in aux else aux["segment_nofly"]
    return mask(terrain), mask(nofly)


def n_mutations(n_waypoints: int, local_rate: float) -> int:
    """Draws per child, ``n = round(N_w P_l)`` (Algorithm 3 line 6), at least 0."""
    return max(int(round(float(n_waypoints) * float(local_rate))), 0)


def _random_member(key: jax.Array, pool: jax.Array) -> jax.Array:
    """For each row of ``pool (N, M)`` bool, a uniformly random column that is True (0 where
    none is; callers mask that case).

    One uniform per row picks the ``k``-th member, ``k = floor(u * count)``, found by a
    cumulative count: one random number per row instead of one per (row, column), which
    matters since random bits are the costly part on a CPU.
    """
    count = jnp.sum(pool, axis=1)
    u = jax.random.uniform(key, (pool.shape[0],))
    k = jnp.minimum(jnp.floor(u * count).astype(jnp.int32), jnp.maximum(count - 1, 0))
    csum = jnp.cumsum(pool.astype(jnp.int32), axis=1)
    # first column whose running count exceeds k, i.e. the (k+1)-th True column
    return jnp.argmax(pool & (csum == (k + 1)[:, None]), axis=1)


def _outside_zones(xy: jax.Array, scenario: Scenario) -> jax.Array:
    """True where the points ``(..., 2)`` lie outside (or on) every no-fly circle."""
    if scenario.zones_r.shape[0] == 0:
        return jnp.ones(xy.shape[:-1], bool)
    d = jnp.linalg.norm(xy[..., None, :] - scenario.zones_xy, axis=-1)
    return jnp.all(d >= scenario.zones_r, axis=-1)


def _zone_point(key: jax.Array, xy: jax.Array, scenario: Scenario, theta_scale,
                margin=0.0) -> jax.Array:
    """Formula 18 for each waypoint ``xy (N, 2)``: a point on the circle of the zone it is
    deepest in (smallest ``d / r``; for a waypoint inside no zone, whose segment violates
    elsewhere, the zone it is relatively nearest), at angle ``N(0,1) theta`` or
    ``pi + N(0,1) theta``, ``theta`` = the waypoint's bearing from the zone's centre."""
    k1, k2 = jax.random.split(key)
    n = xy.shape[0]
    if scenario.zones_r.shape[0] == 0:
        return xy  # no zone to move to; only reachable with hand-made masks
    delta = xy[:, None, :] - scenario.zones_xy  # (N, Z, 2)
    d = jnp.linalg.norm(delta, axis=-1)
    r_all = scenario.zones_r
    # zero-radius zones are padding (see UAVProblem): never the zone to move to
    ratio = jnp.where(r_all > 0, d / jnp.where(r_all > 0, r_all, 1.0), jnp.inf)
    k = jnp.argmin(ratio, axis=1)
    c = scenario.zones_xy[k]
    r = scenario.zones_r[k]
    dk = xy - c
    theta = jnp.arctan2(dk[:, 1], dk[:, 0])  # atan2(0, 0) = 0: finite at the centre
    flip = jax.random.uniform(k1, (n,)) > 0.5  # Formula 18's "if rand > 0.5": angle 0-based
    a = jnp.where(flip, 0.0, jnp.pi) + jax.random.normal(k2, (n,)) * theta * theta_scale
    return c + (r * (1.0 + margin))[:, None] * jnp.stack([jnp.cos(a), jnp.sin(a)], axis=1)


def _segment_altitude(paths, rows, j, new_xy, scenario: Scenario) -> jax.Array:
    """The lowest altitude of waypoint ``j`` at ``new_xy`` keeping both adjacent segments clear.

    Segment ``j-1 -> j`` is sampled at ``t = m / n`` (``m = 1..n``) with altitude
    ``z_a + t (z - z_a)``, which clears ``h(p_t) + c`` iff ``z >= z_a + (h(p_t) + c - z_a) / t``;
    segment ``j -> j+1`` at ``t < 1`` has altitude ``z + t (z_b - z)``, which clears iff
    ``z >= (h(p_t) + c - t z_b) / (1 - t)`` (its ``t = 1`` sample is waypoint ``j+1`` itself).
    ``c = h_min``, except on the safe model's launch leg (``c = 0`` before its end). In the
    safe model ``c`` also carries what that model requires beyond it: the segment's
    between-sample margin and the float32 allowance, and the outgoing segment is sampled at
    ``t = 0`` too (the waypoint itself, under the outgoing segment's margin).
    """
    safe = scenario.constraint_model == "safe"
    n_m = scenario.n_samples_safe if safe else scenario.n_samples
    t = jnp.arange(1, n_m + 1, dtype=jnp.float32) / n_m
    prev = paths[rows, j - 1]
    nxt = paths[rows, j + 1]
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
    n_par = parents_paths.shape[0]
    kj, kr, kpool, kprob, k18, k19 = jax.random.split(key, 6)
    rows = jnp.arange(n)
    j = jax.random.randint(kj, (n,), 1, n_w - 1)
    # x_r: a parent other than index i (the brief's "another individual").
    r = jax.random.randint(kr, (n,), 0, n_par - 1)
    r = jnp.where(r >= rows % n_par, r + 1, r) if n_par > 1 else jnp.zeros_like(r)
    xy = paths[..., :2]
    x = xy[rows, j]
    xr = parents_paths[r, j, :2]
    mid = 0.5 * (xy[rows, j - 1] + xy[rows, j + 1])  # Formula 17

    pull = ~jnp.asarray(push, bool)
    nofly = pull & ~q5b[rows, j]
    terrain = pull & q5b[rows, j] & ~q3b[rows, j]

    # Algorithm 4 on the arrays of the branch taken (columns j_i, one row per child).
    q = jnp.where(nofly[:, None], q5.T[j], q3.T[j])  # (N, N) child x member
    qb = jnp.where(nofly[:, None], q5b.T[j], q3b.T[j])
    size_q = jnp.sum(q, axis=1)
    size_qb = jnp.sum(qb, axis=1)
    p_backup = jnp.exp(-3.0 * size_qb / n)
    p_backup = jnp.where(jnp.asarray(params.backup_complement, bool), 1.0 - p_backup, p_backup)
    use_backup = (jax.random.uniform(kprob, (n,)) < p_backup) & (size_qb > 0)
    line21 = terrain & jnp.asarray(params.terrain_member_backup, bool)
    has_q = size_q > 0
    from_member = has_q & ~line21
    from_backup = (has_q & line21) | (~has_q & use_backup)
    pool = jnp.where(from_member[:, None], q, qb)
    member = _random_member(kpool, pool)
    xp_member = xy[member, j]

    span = scenario.upper[:2] - scenario.lower[:2]
    gauss = x + params.sigma_terrain * span * jax.random.normal(k19, (n, 2))  # Formula 19
    circle = _zone_point(k18, x, scenario, params.theta_scale, params.zone_margin)  # Formula 18

    rule = jnp.where(nofly, RULE_NOFLY, jnp.where(terrain, RULE_TERRAIN, RULE_LINE))
    rule = jnp.where((nofly | terrain) & from_member, RULE_MEMBER, rule)
    rule = jnp.where((nofly | terrain) & from_backup, RULE_BACKUP, rule)
    rc = rule[:, None]
    xp = jnp.select(
        [rc == RULE_NOFLY, rc == RULE_TERRAIN, rc >= RULE_MEMBER],
        [circle, gauss, xp_member],
        mid,
    )

    # Formula 16.
    new_xy = xp + params.F * (xr - x)
    do_clip = jnp.asarray(params.clip, bool)
    new_xy = jnp.where(do_clip, jnp.clip(new_xy, scenario.lower[:2], scenario.upper[:2]), new_xy)
    ground = height(new_xy[:, 0], new_xy[:, 1], scenario.terrain)
    z = ground + scenario.h_min
    if params.altitude == "segment":
        z = jnp.maximum(z, _segment_altitude(paths, rows, j, new_xy, scenario))
    elif params.altitude != "point":
        raise ValueError(f"PMParams.altitude must be 'segment' or 'point', got {params.altitude!r}")
    z = z + params.z_margin
    z = jnp.where(do_clip, jnp.clip(z, scenario.lower[2], scenario.upper[2]), z)
    new = jnp.concatenate([new_xy, z[:, None]], axis=1)
    paths = paths.at[rows, j].set(new)

    # Backup arrays (Algorithm 3 lines 15, 22-23): only a new waypoint that itself satisfies
    # the constraint joins (the text: "we add new individuals that satisfy the constraints").
    ok5 = _outside_zones(new_xy, scenario)
    ok3 = z >= ground + scenario.h_min - 1e-5 * jnp.maximum(1.0, jnp.abs(ground))
    q5b = q5b.at[rows, j].set(q5b[rows, j] | (nofly & ok5))
    q3b = q3b.at[rows, j].set(q3b[rows, j] | (terrain & ok3))
    info = {"j": j, "rule": rule, "xp": xp, "xr": xr, "x": x}
    return paths, q3b, q5b, info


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

    Draw ``t`` of every child runs at once (:func:`mutation_step`); a ``lax.fori_loop`` runs the
    ``n`` draws in order, so the draws of one child are sequential exactly as in the paper
    (each sees the waypoints and the backup arrays left by the previous ones). Relaxed: the
    paper loops child by child, so child ``i`` would also see the backup entries and mutated
    waypoints of children ``< i``; here draw ``t`` sees everything done in draws ``< t`` by
    every child, but not what other children do in the same draw ``t``. The paper's order of
    children is arbitrary, so this is one more arbitrary interleaving; what changes is only
    how soon a repaired waypoint becomes available to others, by at most one draw.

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
    n_draws = n_mutations(children_paths.shape[1], params.local_rate)

    def body(t, carry):
        paths, q3b, q5b = carry
        paths, q3b, q5b, _ = mutation_step(
            jax.random.fold_in(key, t), paths, parents_paths, q3, q5, q3b, q5b, push,
            scenario, params,
        )
        return paths, q3b, q5b

    # Algorithm 3 lines 4-5: the backups start as copies of q3 and q5.
    paths, _, _ = jax.lax.fori_loop(0, n_draws, body, (children_paths, q3, q5))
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
      parents: the current population; ``aux`` must hold ``seg_terrain`` and ``seg_nofly``.
      push: bool scalar, True in the push stage.
      scenario: the scenario.
      params: :class:`PMParams`.
      mating: optional ``(ia, ib)`` parent indices.

    Returns:
      Children decisions ``(N, 3 (N_w - 2))``, inside the box when ``params.clip``.
    """
    k_mate, k_cross, k_mut = jax.random.split(key, 3)
    n = parents.x.shape[0]
    if mating is None:
        ka, kb = jax.random.split(k_mate)
        ia, ib = operators.tournament(ka, n, parents.cv), operators.tournament(kb, n, parents.cv)
    else:
        ia, ib = mating
    paths = to_path(parents.x, scenario)
    q3, q5 = q_masks(parents.aux, scenario)
    feats = jnp.concatenate(
        [paths, q3[..., None].astype(paths.dtype), q5[..., None].astype(paths.dtype)], axis=-1
    )
    child = single_point_crossover(k_cross, feats[ia], feats[ib])
    c_paths, c_q3, c_q5 = child[..., :3], child[..., 3] > 0.5, child[..., 4] > 0.5
    out = preference_mutation(k_mut, c_paths, paths, c_q3, c_q5, push, scenario, params)
    return to_decisions(out)
