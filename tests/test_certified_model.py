"""The certified ("safe") model and the exact check behind it.

* ``certify`` proves the terrain: it rejects what a sampled check lets through (a one-node DEM
  spike between check points, a path tangent to a peak a centimetre too low), and its proven
  margin agrees with brute-force dense sampling.
* Feasible under the safe model implies certified: paths made as tight as the model allows
  (the lowest altitude offset, found by bisection, at which the model calls the terrain
  feasible; the smallest offset from a zone) pass ``certify``, on the built-in scenarios, on
  random peak maps and on the Jacksboro grid. Without the between-sample margin the same
  construction produces paths that ``certify`` rejects: the property has teeth.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_problem import flat

from uavjax import problem, scenarios, terrain
from uavjax.terrain_bounds import height64, to64

_ev = jax.jit(problem.evaluate)
JACKSBORO = Path(__file__).resolve().parents[1] / "examples" / "jacksboro.toml"


def _loose(sc: scenarios.Scenario, start, end, zones=None) -> scenarios.Scenario:
    """The scenario with only terrain (and zones) binding: turn, climb and length limits
    opened up, start and end moved to the route's."""
    f = jnp.float32
    kw = dict(start=jnp.asarray(start, f), end=jnp.asarray(end, f), theta_max=f(3.1),
              alpha_max=f(1.55), l_min=f(1e-6), l_max=f(1e9))
    if zones is not None:
        kw.update(zones_xy=jnp.asarray(zones[:, :2], f), zones_r=jnp.asarray(zones[:, 2], f))
    return sc.replace(constraint_model="safe", **kw)


def _routes(rng, sc, n, nw):
    """Random horizontal routes inside the scenario's box, wiggling about a random chord."""
    lo, hi = np.asarray(sc.lower, float)[:2], np.asarray(sc.upper, float)[:2]
    a = rng.uniform(lo, hi, (n, 2))
    b = rng.uniform(lo, hi, (n, 2))
    t = np.linspace(0, 1, nw)[None, :, None]
    xy = a[:, None] + t * (b - a)[:, None]
    span = np.linalg.norm(b - a, axis=-1)[:, None, None]
    xy[:, 1:-1] += rng.normal(0, 0.05, (n, nw - 2, 2)) * span
    return np.clip(xy, lo, hi)


def _tight(sc, xy, ev=_ev, iters=40):
    """Per route: waypoints at ground + s (start s0 above its ground), s the smallest offset
    (by bisection) at which the model's terrain constraint holds. Returns the paths."""
    base = height64(xy[..., 0], xy[..., 1], to64(sc.terrain))
    lo = np.full(xy.shape[0], -1.0)
    hi = np.full(xy.shape[0], 8.0 * max(1.0, float(np.abs(base).max())))

    def paths(s):
        z = base + s[:, None]
        z[:, 0] = base[:, 0] + 0.5 * float(sc.h_min)
        return np.concatenate([xy, z[..., None]], axis=-1)

    def ok(p):
        out = []
        for i in range(p.shape[0]):
            s1 = _loose(sc, p[i, 0], p[i, -1])
            out.append(float(ev(jnp.asarray(p[i], jnp.float32), s1).constraints[2]) == 0.0)
        return np.array(out)

    assert ok(paths(hi)).all()
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        good = ok(paths(mid))
        hi = np.where(good, mid, hi)
        lo = np.where(good, lo, mid)
    return paths(hi)


# ------------------------------------------------------------------------------- certify


def test_grid_spike_between_check_points_is_rejected():
    # Level ground 0 with one node raised to 0.8 at (50.3, 0.05), nodes every 0.1: a
    # sampled check every 0.1 starting at x = 0 lands on the neighbouring nodes only.
    # float32 node values: the hand-computed margin is that of these nodes, not raised for
    # a rounding of theirs (tests/test_float32_frame.py)
    x = np.round(np.arange(-10, 110.01, 0.1), 6).astype(np.float32)
    y = np.array([-1.0, -0.05, 0.05, 1.0], np.float32)
    z = np.zeros((y.size, x.size))
    i = int(np.argmin(np.abs(x - 50.3)))
    z[2, i] = 0.8
    sc = flat(end=(100, 0.05, 1)).replace(terrain=terrain.grid(x, y, z))
    p = np.array([[0, 0.05, 1.0], [10, 0.05, 1.0], [100, 0.05, 1.0]])
    # Sampled at 0.1 from x = 10 on (x = 10.0, 10.1, ...) the spike is invisible between
    # 50.25 and 50.35 only if the samples miss x = 50.3; the exact check cannot miss it.
    c = problem.certify(p, sc)
    assert not c.clearance_ok and not c.certified
    assert float(c.clearance_margin) == pytest.approx(1.0 - 0.8 - 0.5, abs=1e-6)
    assert int(c.clearance_segment) == 1
    assert c.method.startswith("grid: exact")
    # Above the spike by h_min + 1 mm: certified.
    q = p.copy()
    q[1:, 2] = 0.8 + 0.5 + 1e-3
    sc2 = sc.replace(start=jnp.asarray(q[0], jnp.float32), end=jnp.asarray(q[-1], jnp.float32))
    c2 = problem.certify(q, sc2)
    assert bool(c2.certified) and float(c2.clearance_margin) == pytest.approx(1e-3, abs=1e-6)


def _one_peak(h=3.0, L=150.0):
    t = terrain.analytic([h], [150.0], [150.0], [L], [L])
    return scenarios.make(name="peak", terrain=t, start=(100, 150, 0.6), end=(200, 150, 0.6),
                          lower=(0, 0, 0), upper=(300, 300, 4), h_min=0.5, theta_max_deg=60,
                          alpha_max_deg=30, l_min=1.5, l_max=60, constraint_model="safe")


def _ridge_height(sc):
    """Highest ground along y = 150, x in [100, 200], by dense sampling then refinement."""
    t = to64(sc.terrain)
    xs = np.linspace(100, 200, 200001)
    k = int(np.argmax(height64(xs, np.full_like(xs, 150.0), t)))
    fine = np.linspace(xs[max(k - 1, 0)], xs[min(k + 1, xs.size - 1)], 200001)
    return float(height64(fine, np.full_like(fine, 150.0), t).max())


@pytest.mark.parametrize("delta_cm, ok", [(-1.0, False), (1.0, True)])
def test_tangent_to_a_peak_by_a_centimetre(delta_cm, ok):
    sc = _one_peak()
    top = _ridge_height(sc)
    z = top + 0.5 + delta_cm * 1e-5  # km: one centimetre
    p = np.array([[100, 150, 0.6], [110, 150, z], [140, 150, z], [170, 150, z], [200, 150, z]])
    sc = sc.replace(end=jnp.asarray(p[-1], jnp.float32), alpha_max=jnp.float32(1.5))
    c = problem.certify(p, sc)
    assert c.tolerance < 1e-5  # below a centimetre: the check can tell these apart
    assert bool(c.clearance_ok) == ok
    # The proven bound: within the tolerance of the true margin, and not above it.
    assert delta_cm * 1e-5 - c.tolerance <= float(c.clearance_margin) <= delta_cm * 1e-5 + 1e-9


def _random_paths(sc, seed, n, z_range):
    """``n`` random paths from the scenario's start to its end, altitudes in ``z_range``."""
    rng = np.random.default_rng(seed)
    p = np.concatenate([_routes(rng, sc, n, sc.n_waypoints),
                        rng.uniform(*z_range, (n, sc.n_waypoints, 1))], axis=-1)
    p[:, 0], p[:, -1] = np.asarray(sc.start), np.asarray(sc.end)
    return p


def _sampled_margin(path, sc, points):
    """Min over ``points`` evenly spaced samples per segment of clearance - requirement."""
    t = to64(sc.terrain)
    s = np.linspace(0, 1, points)[:, None]
    worst = np.inf
    for j in range(path.shape[0] - 1):
        q = path[j] + s * (path[j + 1] - path[j])
        req = np.where((j == 0) & (s[:, 0] < 1), 0.0, float(sc.h_min))
        worst = min(worst, float((q[:, 2] - height64(q[:, 0], q[:, 1], t) - req).min()))
    return worst


def test_proven_margin_agrees_with_dense_sampling():
    sc = scenarios.get("scenario3", "safe")
    p = _random_paths(sc, 5, 6, (1.0, 4.0))
    c = problem.certify(p, sc)
    for i in range(p.shape[0]):
        worst = _sampled_margin(p[i], sc, 20001)
        # A proven lower bound: never above the sampled minimum, and close to it.
        assert float(c.clearance_margin[i]) <= worst + 1e-9
        assert float(c.clearance_margin[i]) >= worst - c.tolerance - 1e-6


def test_grid_margin_is_exact_on_jacksboro():
    sc = scenarios.load(JACKSBORO)
    p = _random_paths(sc, 8, 3, (0.4, 1.4))
    c = problem.certify(p, sc)
    for i in range(p.shape[0]):
        worst = _sampled_margin(p[i], sc, 40001)
        # Exact: at most the sampled minimum, and within the sampling's resolution of it.
        assert worst - 2e-4 <= float(c.clearance_margin[i]) <= worst + 1e-9


def test_certify_edge_cases():
    sc = scenarios.get("scenario1", "safe")
    empty = problem.certify(np.zeros((0, 20, 3)), sc)
    assert empty.certified.shape == (0,) and empty.clearance_margin.shape == (0,)
    p = np.linspace(np.asarray(sc.start), np.asarray(sc.end), 20)
    p[1:-1, 2] = 3.9
    with pytest.raises(ValueError, match="NaN"):
        problem.certify(np.where(np.arange(20)[:, None] == 3, np.nan, p), sc)
    with pytest.raises(ValueError, match="tolerance"):
        problem.certify(p, sc, tolerance=-1.0)
    moved = p.copy()
    moved[-1, 0] -= 1.0  # ends 1 km short of the scenario's end
    c = problem.certify(np.stack([p, moved]), sc)
    assert list(c.endpoints_ok) == [True, False]
    assert float(c.endpoints_error[1]) == pytest.approx(1.0, abs=1e-5)
    assert c.reasons(1)[0].startswith("endpoints:")


# ------------------------------------------------------------------ feasible => certified


def _random_peaks(rng, k=6):
    return terrain.analytic(rng.uniform(0.5, 3.5, k), rng.uniform(0, 300, k),
                            rng.uniform(0, 300, k), rng.uniform(30, 300, k),
                            rng.uniform(30, 300, k))


def _maps():
    yield "scenario1", scenarios.get("scenario1", "safe")
    yield "scenario3", scenarios.get("scenario3", "safe")
    yield "jacksboro", scenarios.load(JACKSBORO)


@settings(max_examples=6, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), which=st.sampled_from(["scenario1", "scenario3",
                                                                   "random", "jacksboro"]))
def test_tightest_feasible_paths_are_certified(seed, which):
    rng = np.random.default_rng(seed)
    maps = dict(_maps())
    sc = maps.get(which) or scenarios.get("scenario2", "safe").replace(terrain=_random_peaks(rng))
    xy = _routes(rng, sc, 4, 8)
    p = _tight(sc, xy)
    for i in range(p.shape[0]):
        s1 = _loose(sc, p[i, 0], p[i, -1])
        assert float(_ev(jnp.asarray(p[i], jnp.float32), s1).constraints[2]) == 0.0
        c = problem.certify(p[i], s1)
        assert bool(c.clearance_ok), c.reasons()
        assert float(c.clearance_margin) >= -c.tolerance


def test_without_the_margin_tight_paths_fail(monkeypatch):
    # The same construction with the between-sample margin switched off finds paths the
    # exact check rejects: the margin is what makes the property hold.
    sc = scenarios.get("scenario3", "safe")
    rng = np.random.default_rng(1)
    xy = _routes(rng, sc, 8, 6)  # long segments: far apart samples
    monkeypatch.setattr(problem, "segment_margin", lambda a, b, t, n: jnp.zeros(a.shape[:-1]))
    no_margin = jax.jit(lambda p, s: problem.evaluate(p, s))  # traced with the patch
    p = _tight(sc, xy, ev=no_margin)
    rejected = [not bool(problem.certify(q, _loose(sc, q[0], q[-1])).clearance_ok) for q in p]
    assert sum(rejected) >= 1


def test_zone_tangent_feasible_is_certified():
    # A straight segment passing a zone: shifted sideways by the smallest offset at which
    # the model calls it clear (bisection), it must pass the exact check.
    rng = np.random.default_rng(4)
    sc0 = scenarios.get("scenario1", "safe")
    for _ in range(8):
        c = rng.uniform(50, 250, 2)
        r = rng.uniform(5, 50)
        ang = rng.uniform(0, np.pi)
        u = np.array([np.cos(ang), np.sin(ang)])
        nrm = np.array([-u[1], u[0]])
        lo, hi = 0.0, 2.0 * r

        def path(off, c=c, u=u, nrm=nrm, r=r):
            mid = c + nrm * off
            xy = np.stack([mid - 3 * r * u, mid - 1.5 * r * u, mid + 1.5 * r * u, mid + 3 * r * u])
            return np.concatenate([xy, np.full((4, 1), 3.9)], axis=1)

        zones = np.array([[c[0], c[1], r]])
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            p = path(mid)
            s1 = _loose(sc0, p[0], p[-1], zones)
            if float(_ev(jnp.asarray(p, jnp.float32), s1).constraints[4]) == 0.0:
                hi = mid
            else:
                lo = mid
        p = path(hi)
        cert = problem.certify(p, _loose(sc0, p[0], p[-1], zones))
        assert bool(cert.nofly_ok) and float(cert.nofly_margin) >= 0.0
        assert hi - r < 1e-2 * r  # tight: the model's allowance is small
