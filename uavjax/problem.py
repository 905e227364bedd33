"""The UAV path model: objectives and constraints of a batch of paths.

A path is ``(N_w, 3)`` waypoints, the fixed start first and the fixed end last; segment
``j = 1..N_w-1`` (array index ``j - 1``) runs from waypoint ``j - 1`` to waypoint ``j``.
:func:`evaluate` implements Section 2.1.2 of Shen et al. (Drones 2021), Formulas 5-12, as read
in ``docs/paper-notes.md`` (the ``"paper"`` constraint model), or the ``"safe"`` model of the
notes, which is certified by construction: every path it calls feasible passes
:func:`uavjax.certify.certify`, the exact check of the continuous path (re-exported here).

Everything in :func:`evaluate` is pure JAX, vectorised over the batch, the segments, the
samples and the zones, with no Python loop: it runs under ``jit``, ``vmap`` and ``grad`` for
any leading batch shape. Every division is guarded *before* it happens (``jnp.where`` on the
denominator), so degenerate paths (coincident waypoints, vertical segments, samples at a
zone's centre, points outside the box) give finite values and finite gradients.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from uavjax import polygons
from uavjax.certify import Certificate, certify
from uavjax.scenarios import Scenario
from uavjax.terrain import height
from uavjax.terrain_bounds import FLOAT_MARGIN, segment_margin

__all__ = ["Evaluation", "evaluate", "Certificate", "certify", "problem"]

# Coordinates are clipped to +-_BIG before evaluation so that squares of lengths stay far from
# float32 overflow (3e38); 1e9 is far outside any map (km or m), so nothing real changes.
_BIG = 1e9
# Floor of the clearance denominators `h + h_min` (Formula 9) and `h` (launch leg): they are
# > 0 on every map with non-negative ground, the floor only keeps ground at or below sea level
# finite (it then scores the clearance deficit divided by the floor).
_TINY_HEIGHT = 1e-3


class Evaluation(NamedTuple):
    """The model's verdict on a batch of paths ``(..., N_w, 3)``.

    Attributes:
      objectives: ``(..., 2)``: f1 (length ratio, Formula 5), f2 (mean clearance, Formula 6;
        length-weighted in the safe model).
      constraints: ``(..., 5)``: g1 turn, g2 climb, g3 terrain, g4 segment length, g5 no-fly
        zones; each ``>= 0``, 0 where satisfied.
      cv: ``(...,)``: ``g1 + ... + g5`` (Formula 12).
      segment_terrain: ``(..., N_w - 1)``: ``c^3_j``, the terrain term of segment ``j``
        (index ``j - 1``, ending at waypoint ``j``); 0 = satisfied.
      segment_nofly: ``(..., N_w - 1)``: ``c^5_j``, the no-fly term of segment ``j``.
    """

    objectives: jax.Array
    constraints: jax.Array
    cv: jax.Array
    segment_terrain: jax.Array
    segment_nofly: jax.Array


def _norm(v: jax.Array) -> jax.Array:
    """Euclidean norm over the last axis, 0 at 0 with a finite (zero) gradient there."""
    sq = jnp.sum(v * v, axis=-1)
    pos = sq > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, sq, 1.0)), 0.0)


def _div(a: jax.Array, b: jax.Array) -> jax.Array:
    """``a / b`` where ``b > 0``, else 0 (the denominator is replaced before dividing)."""
    ok = b > 0
    return jnp.where(ok, a / jnp.where(ok, b, 1.0), 0.0)


def _mean_of_violations(v: jax.Array, violated: jax.Array, axes: tuple[int, ...]) -> jax.Array:
    """``sum(v) / cn`` over ``axes``, ``cn`` = number of violated entries; 0 when none."""
    total = jnp.sum(jnp.where(violated, v, 0.0), axis=axes)
    count = jnp.sum(violated, axis=axes).astype(v.dtype)
    return _div(total, count)


def _samples(p: jax.Array, d: jax.Array, t: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Points ``p_{j-1} + t (p_j - p_{j-1})`` at the parameters ``t (n,)``, one array per
    coordinate: ``(..., S, 3)`` -> three ``(..., S, n)``.

    Separate coordinates keep every later step elementwise; a ``(..., 3)`` minor axis would
    be sliced and reduced over, which XLA:CPU runs far slower (same values either way)."""
    a = p[..., :-1, :]
    return tuple(a[..., c, None] + t * d[..., c, None] for c in range(3))


def _terrain_term(pz: jax.Array, h: jax.Array, req: jax.Array, literal: bool) -> jax.Array:
    """Per-segment terrain term ``c^3_j`` from sample altitudes ``pz (..., S, n)``, ground
    ``h`` and required clearance ``req`` (broadcast to ``(..., S, n)``).

    Intent (the notes' reading of Formula 9): a sample violates where ``pz - h < req``, by
    ``1 - pz / (h + req)``; the segment's term is the mean over its violating samples.
    Literal (Formula 9 as printed): the cases swapped, i.e. only samples with
    ``pz - h >= req`` count, with the (non-positive) value ``1 - pz / (h + req)``; the result
    is clipped at 0 like every constraint, as PlatEMO's ``sum(max(0, g))`` would.
    """
    deficit = h + req - pz  # > 0 where the clearance is short
    den = jnp.maximum(h + req, _TINY_HEIGHT)
    value = deficit / den  # = 1 - pz / (h + req) wherever h + req >= the floor
    violated = (pz - h >= req) if literal else (deficit > 0)
    # The count is summed in float (exact below 2^24): XLA:CPU reduces a float array faster
    # than it converts and sums a boolean one.
    total = jnp.sum(jnp.where(violated, value, 0.0), axis=-1)
    return _div(total, jnp.sum(violated.astype(value.dtype), axis=-1))


# Jitted where it is defined: called directly (tests, scripts, the CLI's analysis) it is one
# compiled program per shape instead of a hundred primitives dispatched and compiled one by
# one; inside another jitted function it is inlined like any other code.
@functools.partial(jax.jit, static_argnames=("literal_g3",))
def evaluate(
    paths: jax.Array, scenario: Scenario, literal_g3: bool | None = None
) -> Evaluation:
    """Objectives and constraints of paths ``(..., N_w, 3)`` (start and end included).

    Paper model (``scenario.constraint_model == "paper"``), with ``d_j`` the 3-D length of
    segment ``j``, ``N_m`` samples ``t = m / N_m, m = 1..N_m`` per segment:

    * ``f1 = sum_j d_j / ||end - start||`` (Formula 5).
    * ``f2 = mean over all (N_w - 1) N_m samples of max(pz - map(px, py), 0)`` (Formula 6).
    * ``g1 = sum_{j=2}^{N_w-1} max(cos th_max - cos th_j, 0) / (cos th_max + 1)``, ``th_j``
      the angle between the horizontal directions of segments ``j`` and ``j+1`` (Formula 7);
      an undefined angle (a segment with no horizontal extent) counts as no turn.
    * ``g2 = sum_j [alpha_j > alpha_max] (1 - tan alpha_max / tan alpha_j)``,
      ``tan alpha_j = |dz_j| / ||dxy_j||`` (Formula 8 with ``arctan``; a vertical segment
      scores 1, a zero-length one 0).
    * ``g3 = sum_j c3_j``, ``c3_j`` the mean of ``1 - pz / (h + h_min)`` over the samples of
      segment ``j`` with ``pz - h < h_min`` (Formula 9, cases as the text intends).
    * ``g4 = sum_j [d_j < L_min] (1 - d_j / L_min)`` (Formula 10).
    * ``g5 = sum_j c5_j``, ``c5_j`` the mean of ``1 - pt / r_i`` over the (sample, zone)
      pairs of segment ``j`` with ``pt < r_i`` (Formula 11, cases as intended, every segment).

    Safe model (``"safe"``), certified by construction (every feasible path passes
    :func:`~uavjax.certify.certify`):

    * g5 from the exact distance ``d_min`` of each horizontal segment to each zone centre:
      the mean of ``1 - d_min / r'`` over the zones it enters, ``r' = r + eps_xy`` with
      ``eps_xy = FLOAT_MARGIN max(1, |box|)`` covering float32 rounding.
    * g4 adds ``d_j / L_max - 1`` where ``d_j > L_max``.
    * g3: ``N_s = n_samples_safe`` intervals per segment, ``N_s + 1`` samples (both ends).
      Sample ``m`` must clear ``req + margin_j + FLOAT_MARGIN max(1, |h| + h_min)``: ``req`` is
      0 on the launch leg (segment 1, all samples but its end) and ``h_min`` elsewhere,
      ``margin_j`` (:func:`~uavjax.terrain_bounds.segment_margin`) bounds how far the
      clearance can dip between two samples. Violation measure as in the paper model.
    * ``f2 = sum_j d_j s_j / sum_j d_j`` with ``s_j`` segment ``j``'s mean clearance over
      its samples ``m = 1..N_s``.

    Args:
      paths: ``(..., N_w, 3)``.
      scenario: a :class:`~uavjax.scenarios.Scenario`.
      literal_g3: Formula 9 exactly as printed; ``None`` takes ``scenario.literal_g3``.

    Returns:
      :class:`Evaluation`.
    """
    literal, safe = _model_of(scenario, literal_g3)
    p = _as_paths(paths)
    d = p[..., 1:, :] - p[..., :-1, :]  # (..., S, 3)
    seg_len = _norm(d)
    f1, g1, g2, g4 = _geometry_terms(p, d, seg_len, scenario, safe)
    terms = _safe_terms if safe else _paper_terms
    f2, c3_raw, c5 = terms(p, d, seg_len, scenario, literal)
    return _verdict(f1, f2, g1, g2, g4, c3_raw, c5)


def _model_of(scenario: Scenario, literal_g3: bool | None) -> tuple[bool, bool]:
    """``(literal, safe)``: Formula 9 as printed or as intended, and the constraint model."""
    literal = scenario.literal_g3 if literal_g3 is None else bool(literal_g3)
    if scenario.constraint_model not in ("paper", "safe"):
        raise ValueError(f"unknown constraint_model {scenario.constraint_model!r}")
    return literal, scenario.constraint_model == "safe"


def _as_paths(paths) -> jax.Array:
    """float32 paths clipped to +-_BIG, checked to be ``(..., N_w, 3)`` with ``N_w >= 2``."""
    p = jnp.clip(jnp.asarray(paths, jnp.float32), -_BIG, _BIG)
    if p.ndim < 2 or p.shape[-1] != 3 or p.shape[-2] < 2:
        raise ValueError(f"paths must have shape (..., N_w, 3) with N_w >= 2, got {p.shape}")
    return p


def _safe_terms(p, d, seg_len, scenario: Scenario, literal: bool):
    """f2, the raw per-segment terrain terms and the no-fly terms of the safe model."""
    f2, c3_raw = _safe_terrain(p, d, seg_len, scenario, literal)
    return f2, c3_raw, _safe_nofly(p, d, scenario)


def _paper_terms(p, d, seg_len, scenario: Scenario, literal: bool):
    """f2, the raw per-segment terrain terms and the no-fly terms of the paper model."""
    n = scenario.n_samples
    q = _samples(p, d, jnp.arange(1, n + 1, dtype=jnp.float32) / n)
    f2, c3_raw = _paper_terrain(q, scenario, literal)
    return f2, c3_raw, _paper_nofly(q, scenario)


def _verdict(f1, f2, g1, g2, g4, c3_raw, c5) -> Evaluation:
    """The five constraints (g3 and g5 summed over segments, g3 clipped at 0), CV and the
    per-segment terms, as an :class:`Evaluation`."""
    c3 = jnp.maximum(c3_raw, 0.0)
    g3 = jnp.maximum(jnp.sum(c3_raw, axis=-1), 0.0)
    g5 = jnp.sum(c5, axis=-1)
    g = jnp.stack([g1, g2, g3, g4, g5], axis=-1)
    return Evaluation(
        objectives=jnp.stack([f1, f2], axis=-1),
        constraints=g,
        cv=jnp.sum(g, axis=-1),
        segment_terrain=c3,
        segment_nofly=c5,
    )


def _geometry_terms(p, d, seg_len, scenario: Scenario, safe: bool):
    """f1 (Formula 5), g1 turn (7), g2 climb (8) and g4 segment length (10, plus L_max in
    the safe model)."""
    f32 = jnp.float32
    dxy = d[..., :2]
    hlen = _norm(dxy)
    dz = jnp.abs(d[..., 2])
    straight = _norm(p[..., -1, :] - p[..., 0, :])
    f1 = _div(jnp.sum(seg_len, axis=-1), straight)
    # Cos of the turn between consecutive horizontal directions.
    u, w = dxy[..., :-1, :], dxy[..., 1:, :]
    nu, nw = hlen[..., :-1], hlen[..., 1:]
    defined = (nu > 0) & (nw > 0)
    cos_t = jnp.where(defined, _div(jnp.sum(u * w, axis=-1), nu * nw), 1.0)
    cos_t = jnp.clip(cos_t, -1.0, 1.0)
    cos_max = jnp.cos(scenario.theta_max).astype(f32)
    g1 = jnp.sum(_div(jnp.maximum(cos_max - cos_t, 0.0), cos_max + 1.0), axis=-1)
    # arctan reading: alpha_j > alpha_max <=> |dz| > tan(alpha_max) |dxy|.
    tan_max = jnp.tan(scenario.alpha_max).astype(f32)
    steep = dz > tan_max * hlen
    g2 = jnp.sum(jnp.where(steep, 1.0 - _div(tan_max * hlen, dz), 0.0), axis=-1)
    c4 = jnp.where(seg_len < scenario.l_min, 1.0 - _div(seg_len, scenario.l_min), 0.0)
    if safe:
        c4 = c4 + jnp.where(seg_len > scenario.l_max, _div(seg_len, scenario.l_max) - 1.0, 0.0)
    return f1, g1, g2, jnp.sum(c4, axis=-1)


def _paper_terrain(q, scenario: Scenario, literal: bool):
    """f2 (Formula 6) and the per-segment terrain terms at the samples ``q``: three
    ``(..., S, N_m)`` coordinate arrays."""
    qx, qy, qz = q
    h = height(qx, qy, scenario.terrain)
    f2 = jnp.mean(jnp.maximum(qz - h, 0.0), axis=(-2, -1))
    return f2, _terrain_term(qz, h, scenario.h_min.astype(jnp.float32), literal)


def _safe_terrain(p, d, seg_len, scenario: Scenario, literal: bool):
    """The certified terrain terms: ``N_s + 1`` samples per segment, each required to clear
    its requirement plus the segment's between-sample margin (see :func:`evaluate`)."""
    n = scenario.n_samples_safe
    t = jnp.arange(0, n + 1, dtype=jnp.float32) / n
    qx, qy, qz = _samples(p, d, t)  # (..., S, n + 1) each
    h = height(qx, qy, scenario.terrain)
    n_seg = p.shape[-2] - 1
    launch = (jnp.arange(n_seg)[:, None] == 0) & (t[None, :] < 1.0)
    h_min = scenario.h_min.astype(jnp.float32)
    margin = segment_margin(p[..., :-1, :2], p[..., 1:, :2], scenario.terrain, n)
    req = (jnp.where(launch, 0.0, h_min) + margin[..., None]
           + FLOAT_MARGIN * jnp.maximum(1.0, jnp.abs(h) + h_min))
    seg_mean = jnp.mean(jnp.maximum(qz[..., 1:] - h[..., 1:], 0.0), axis=-1)
    f2 = _div(jnp.sum(seg_len * seg_mean, axis=-1), jnp.sum(seg_len, axis=-1))
    return f2, _terrain_term(qz, h, req, literal)


def _safe_nofly(p, d, scenario: Scenario):
    """Per-segment no-fly terms from the exact closest approach of each horizontal segment
    to each zone centre; zones of radius 0 (padding) never count."""
    f32 = jnp.float32
    centres = scenario.zones_xy.astype(f32)  # (Z, 2)
    r = scenario.zones_r.astype(f32)  # (Z,)
    box = jnp.maximum(jnp.max(jnp.abs(scenario.lower[:2])), jnp.max(jnp.abs(scenario.upper[:2])))
    r_eff = jnp.where(r > 0, r + FLOAT_MARGIN * jnp.maximum(1.0, box), 0.0)
    dxy = d[..., :2]
    hlen = _norm(dxy)
    a = p[..., :-1, None, :2]  # (..., S, 1, 2)
    ab = dxy[..., :, None, :]  # (..., S, 1, 2)
    ac = centres - a  # (..., S, Z, 2)
    t = jnp.clip(_div(jnp.sum(ac * ab, axis=-1), hlen[..., None] ** 2), 0.0, 1.0)
    dist = _norm(ac - t[..., None] * ab)  # (..., S, Z)
    inside = dist < r_eff
    # Polygon zones join the circles as more columns (uavjax.polygons; none: unchanged).
    values, inside = polygons.with_segment_terms(1.0 - _div(dist, r_eff), inside, p, scenario)
    return _mean_of_violations(values, inside, axes=(-1,))


def _paper_nofly(q, scenario: Scenario):
    """Per-segment no-fly terms of Formula 11 at the samples ``q``: three ``(..., S, n)``
    coordinate arrays."""
    f32 = jnp.float32
    qx, qy, _ = q
    centres = scenario.zones_xy.astype(f32)
    r = scenario.zones_r.astype(f32)
    # Zones unrolled (their count is static): elementwise work over the samples only,
    # which vectorises far better than a (..., S, n, Z, 2) broadcast (about 5x here).
    total = jnp.zeros(qx.shape[:-1], f32)
    count = jnp.zeros(qx.shape[:-1], f32)
    for i in range(r.shape[0]):
        dx = qx - centres[i, 0]
        dy = qy - centres[i, 1]
        pt2 = dx * dx + dy * dy
        inside = pt2 < r[i] * r[i]
        pos = inside & (pt2 > 0)  # sqrt only where its gradient is finite
        pt = jnp.where(pos, jnp.sqrt(jnp.where(pos, pt2, 1.0)), 0.0)
        value = 1.0 - _div(pt, r[i])
        total = total + jnp.sum(jnp.where(inside, value, 0.0), axis=-1)
        count = count + jnp.sum(inside, axis=-1).astype(f32)
    total, count = polygons.add_sample_terms(total, count, qx, qy, scenario)
    return _div(total, count)


def problem(scenario: Scenario, literal_g3: bool | None = None, aux: bool = False):
    """The scenario as an engine :class:`~uavjax.engine.core.Problem` over flat decisions
    ``(3 (N_w - 2),)``: ``f = objectives``, ``g = constraints`` (``g <= 0`` feasible since each
    ``g_i >= 0``). With ``aux=True`` the problem also returns
    ``{"segment_terrain", "segment_nofly"}`` for the preference-point mutation."""
    from uavjax.engine.core import Problem
    from uavjax.paths import bounds, to_path

    def _evaluate(x):
        ev = evaluate(to_path(x, scenario), scenario, literal_g3)
        if aux:
            return ev.objectives, ev.constraints, {
                "segment_terrain": ev.segment_terrain,
                "segment_nofly": ev.segment_nofly,
            }
        return ev.objectives, ev.constraints

    lo, hi = bounds(scenario)
    return Problem(_evaluate, np.asarray(lo), np.asarray(hi), name=scenario.name)
