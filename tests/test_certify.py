"""uavjax.problem.certify: the exact check of the continuous path, against the sampling
loophole of the paper's model; its edge cases (a feature narrower than the proof's starting
spacing, the work bounds, the grid's chunks, non-finite input) against the loop model."""

from __future__ import annotations

import importlib
import math

import jax
import numpy as np
import pytest
from reference_model import grid_height, peaks, terrain_height
from test_problem import flat

from uavjax import problem, scenarios, terrain

_ev = jax.jit(problem.evaluate)

# Found by random search on scenario3 (paper model): nine short legs out of the start, one
# 316 km leg from (51.85, 32.38) to (287.67, 243.53) and nine short legs into the end, all at
# 3.9 km. The long leg is sampled every 63 km, and its samples straddle zone 5 (centre (75, 60),
# r 25): the closest approach is 5.13 km from the centre, 19.87 km inside the zone.
JUMP = np.array([
    [1.0, 1.0, 0.5], [6.65, 4.49, 3.9], [12.3, 7.97, 3.9], [17.95, 11.46, 3.9],
    [23.6, 14.95, 3.9], [29.25, 18.43, 3.9], [34.9, 21.92, 3.9], [40.55, 25.41, 3.9],
    [46.2, 28.89, 3.9], [51.85, 32.38, 3.9], [287.67, 243.53, 3.9], [289.04, 249.8, 3.9],
    [290.41, 256.08, 3.9], [291.78, 262.35, 3.9], [293.15, 268.63, 3.9], [294.52, 274.9, 3.9],
    [295.89, 281.18, 3.9], [297.26, 287.45, 3.4], [298.63, 293.73, 2.2], [300.0, 300.0, 1.0],
])

# Scenario 1 (no zones): climb to 3.9 km, fly the diagonal above every peak (3.2 + 0.5),
# descend to the end. Climb 18.96 deg on the first leg, no turn above 0.
HIGH = np.array([[1, 1, 0.5]] + [[x, x, 3.9] for x in np.linspace(8, 290, 17)]
                + [[295, 295, 2.5], [300, 300, 1]])


def _hand_closest(a, b, c):
    """Closest approach of segment a-b to point c, by brute force on a fine grid."""
    t = np.linspace(0, 1, 200001)[:, None]
    return np.min(np.linalg.norm(a + t * (b - a) - c, axis=-1))


def test_jump_over_zone_is_feasible_for_the_paper_model_but_not_certified():
    sc = scenarios.get("scenario3")
    e = _ev(JUMP.astype(np.float32), sc)
    assert float(e.cv) == 0.0  # the paper's model calls it feasible
    c = problem.certify(JUMP, sc)
    assert not c.certified and not c.nofly_ok
    # Every other limit holds: only the zone fails.
    assert c.clearance_ok and c.turn_ok and c.climb_ok and c.length_ok and c.bounds_ok
    assert int(c.nofly_segment) == 9 and int(c.nofly_zone) == 5
    want = _hand_closest(JUMP[9, :2], JUMP[10, :2], np.array([75.0, 60.0])) - 25.0
    assert float(c.nofly_margin) == pytest.approx(want, abs=1e-3)
    (reason,) = c.reasons()
    assert "no-fly zone 5" in reason and "segment 9" in reason and f"{-want:.4g}" in reason
    # The safe model never calls it feasible: the exact distance sees the zone.
    s = _ev(JUMP.astype(np.float32), scenarios.get("scenario3", "safe"))
    assert float(s.constraints[4]) > 0 and float(s.segment_nofly[9]) > 0


def test_high_path_is_certified():
    for model in ("paper", "safe"):
        sc = scenarios.get("scenario1", model)
        assert float(_ev(HIGH.astype(np.float32), sc).cv) == 0.0
        c = problem.certify(HIGH, sc)
        assert bool(c.certified) and c.reasons() == []
        # Climb of the first leg: atan(3.4 / (7 sqrt 2)) = 18.955 deg.
        assert float(c.climb_max_deg) == pytest.approx(math.degrees(math.atan(3.4 / (7 * math.sqrt(2)))), abs=1e-6)
        assert float(c.turn_max_deg) < 1e-3


def test_flat_cases_by_hand():
    sc = flat(zones=[(50, 0, 3)], end=(110, 0, 1))
    # Straight over the zone, 100 long: samples at x = 20..100 miss it, the segment does not.
    p = np.array([[0, 0, 1], [100, 0, 1], [110, 0, 1]], float)
    assert float(_ev(p.astype(np.float32), sc).cv) == 0.0
    c = problem.certify(p, sc)
    assert not c.certified and float(c.nofly_margin) == pytest.approx(-3.0)
    # Middle waypoint at (100, 4): the leg (0,0)-(100,4) passes the centre (50,0) at
    # |50 * 4 - 0 * 100| / |(100, 4)| = 200 / sqrt(10016) = 1.998 < 3.
    p2 = p.copy()
    p2[1, 1] = 4.0
    c2 = problem.certify(p2, sc)
    assert float(c2.nofly_margin) == pytest.approx(200 / math.sqrt(10016) - 3.0, abs=1e-9)
    assert not c2.certified
    # At (100, 8): 400 / sqrt(10064) = 3.987 > 3; turn 43.2 deg < 60: certified.
    p2[1, 1] = 8.0
    c3 = problem.certify(p2, sc)
    assert float(c3.nofly_margin) == pytest.approx(400 / math.sqrt(10064) - 3.0, abs=1e-9)
    assert bool(c3.certified) and c3.reasons() == []
    # Turn of 90 deg at waypoint 1, climb of 45 deg on segment 1, short and long segments.
    q = np.array([[0, 0, 1], [10, 0, 1], [10, 10, 1], [10, 20, 11], [10, 21, 11], [10, 90, 11]], float)
    cq = problem.certify(q, flat(model="safe", end=(10, 90, 11)))
    assert float(cq.turn_max_deg) == pytest.approx(90.0) and int(cq.turn_at) == 1
    assert float(cq.climb_max_deg) == pytest.approx(45.0) and int(cq.climb_at) == 2
    assert float(cq.seg_len_min) == pytest.approx(1.0) and int(cq.seg_len_min_at) == 3
    assert float(cq.seg_len_max) == pytest.approx(69.0) and int(cq.seg_len_max_at) == 4
    r = " | ".join(cq.reasons())
    assert "turn: 90 deg at waypoint 1" in r and "climb: 45 deg on segment 2" in r
    assert "shorter than L_min" in r and "longer than L_max" in r
    # Under the paper model the 69-long segment is no failure (no L_max).
    cp = problem.certify(q, flat(end=(10, 90, 11)))
    assert "longer than L_max" not in " | ".join(cp.reasons())


def test_terrain_between_samples():
    # A 0.3-wide, 2-high ridge at x in [59.85, 60.15] on level ground 0 (a grid with nodes
    # there). The second leg, (10,0,1)-(110,0,1), is sampled at x = 30, 50, 70, 90, 110 and
    # misses it; certify, exact on grids, sees it.
    xs = np.array([-1000, 59.7, 59.85, 60.15, 60.3, 1000.0], np.float32)  # as the model holds them
    z = np.zeros((2, xs.size))
    z[:, 2:4] = 2.0
    g = terrain.grid(xs, [-1000.0, 1000.0], z)
    sc = flat(end=(110, 0, 1)).replace(terrain=g)
    p = np.array([[0, 0, 1], [10, 0, 1], [110, 0, 1]], float)
    assert float(_ev(p.astype(np.float32), sc).cv) == 0.0
    c = problem.certify(p, sc)
    assert not c.clearance_ok
    # Clearance 1 - 2 = -1 on the ridge, required h_min 0.5: margin -1.5, at arc ~60.
    assert float(c.clearance_margin) == pytest.approx(-1.5, abs=1e-5)
    assert 59.85 - 1e-5 <= float(c.clearance_at) <= 60.15 + 1e-5 and int(c.clearance_segment) == 1
    assert float(c.clearance_required) == 0.5
    assert "terrain: clearance short of h_min" in c.reasons()[0]


def test_launch_leg_needs_only_the_ground():
    # Plateau 2: start 0.2 above it, climbing to 2.6 at the first free waypoint. Before that
    # waypoint only z >= 2 is required; the waypoint itself needs 0.5.
    sc = flat(ground=2.0, start=(0, 0, 2.2), end=(20, 0, 2.6))
    ok = np.array([[0, 0, 2.2], [10, 0, 2.6], [20, 0, 2.6]])
    c = problem.certify(ok, sc)
    assert bool(c.clearance_ok)
    assert float(c.clearance_min) == pytest.approx(0.6, abs=1e-5)
    low = np.array([[0, 0, 2.2], [10, 0, 2.4], [20, 0, 2.6]])
    c = problem.certify(low, sc)
    assert not c.clearance_ok and float(c.clearance_margin) == pytest.approx(-0.1, abs=1e-5)
    dip = np.array([[0, 0, 2.2], [10, 0, 1.6], [20, 0, 2.6]])
    c = problem.certify(dip, sc)
    # The leg dips below the plateau after 1/3 of the way, by up to 0.4 (required 0); the
    # first waypoint itself is 1.6 - 2 - 0.5 = -0.9 short of h_min: the worst point.
    assert float(c.clearance_margin) == pytest.approx(-0.9, abs=1e-5)


def test_batch_shapes_and_reasons_index():
    sc = scenarios.get("scenario3")
    batch = np.stack([np.stack([JUMP, JUMP]), np.stack([JUMP, JUMP])])
    batch[1, 0] = HIGH
    c = problem.certify(batch, sc)
    assert c.certified.shape == (2, 2) and c.nofly_margin.shape == (2, 2)
    assert c.reasons((0, 1))[0].startswith("no-fly zone 5")
    # HIGH crosses scenario3's zones on the diagonal.
    assert any("no-fly" in r for r in c.reasons((1, 0)))


@pytest.mark.parametrize("name", ["scenario3", "jacksboro_geo"])
def test_empty_batch_gives_empty_fields(name):
    # Circles (scenario3) and polygons with a circle (the geographic example): an empty batch
    # must give empty fields, not a failed reshape in the zone terms.
    if name == "jacksboro_geo":
        from pathlib import Path

        sc = scenarios.load(Path(__file__).resolve().parents[1] / "examples" / "jacksboro_geo.toml")
    else:
        sc = scenarios.get(name)
    c = problem.certify(np.zeros((0, sc.n_waypoints, 3)), sc)
    assert c.certified.shape == (0,) and c.nofly_margin.shape == (0,)
    assert c.clearance_margin.shape == (0,)


def test_certify_agrees_with_dense_sampling_on_random_paths():
    # On random paths, nofly_margin equals a brute-force closest approach over 20001 points
    # per segment (to that grid's resolution).
    sc = scenarios.get("scenario2")
    rng = np.random.default_rng(3)
    p = np.concatenate([np.repeat(JUMP[None, :1], 6, 0), rng.uniform(0, 300, (6, 18, 3)),
                        np.repeat(JUMP[None, -1:], 6, 0)], axis=1)
    p[..., 2] = rng.uniform(0, 4, (6, 20))
    p[:, 0], p[:, -1] = JUMP[0], JUMP[-1]
    c = problem.certify(p, sc)
    t = np.linspace(0, 1, 20001)[:, None]
    for i in range(6):
        best = np.inf
        for s in range(19):
            pts = p[i, s, :2] + t * (p[i, s + 1, :2] - p[i, s, :2])
            dd = np.linalg.norm(pts[:, None, :] - np.asarray(sc.zones_xy), axis=-1) - np.asarray(sc.zones_r)
            best = min(best, dd.min())
        assert float(c.nofly_margin[i]) == pytest.approx(best, abs=0.05)


# --------------------------------------------------------------------------- edge cases

_CERT = importlib.import_module("uavjax.certify")  # the module (uavjax.certify is also a name)


def _peak_scenario(n_samples_safe=20):
    """Level ground 0 (h1 <= 0 along y = 150) and one narrow peak of height 3 at (150.3, 150),
    about 0.7 km wide; the path flies at 3.2 along y = 150, so it passes 0.2 above the top,
    0.3 short of h_min."""
    t = terrain.analytic([3.0], [np.float32(150.3)], [150.0], [0.5], [0.5])  # a float32 centre: not lifted
    return scenarios.make(name="narrow", terrain=t, start=(100, 150, 3.2), end=(200, 150, 3.2),
                          lower=(0, 0, 0), upper=(300, 300, 6), h_min=0.5, theta_max_deg=60,
                          alpha_max_deg=30, l_min=1.5, l_max=200, constraint_model="safe",
                          n_samples_safe=n_samples_safe)


PEAK_PATH = np.array([[100, 150, 3.2], [110, 150, 3.2], [200, 150, 3.2]], float)


def _dense_reference_margin(path, sc, points=40001):
    """Min clearance - requirement over ``points`` samples per segment, heights from the loop
    model of tests/reference_model.py (not the package's terrain)."""
    pk = peaks(sc.terrain)
    worst = np.inf
    for j in range(path.shape[0] - 1):
        for s in np.linspace(0.0, 1.0, points):
            q = path[j] + s * (path[j + 1] - path[j])
            req = 0.0 if (j == 0 and s < 1.0) else float(sc.h_min)
            worst = min(worst, q[2] - terrain_height(q[0], q[1], pk) - req)
    return worst


@pytest.fixture(scope="module")
def peak_reference():
    # Only segment 1 (x = 110..200, 90 km) passes the peak; 90 km / 40000 = 2.25 m apart
    # there, where the ground's curvature (12 / km^2 at the top) moves it by < 0.01 mm.
    return _dense_reference_margin(PEAK_PATH, _peak_scenario())


@pytest.mark.parametrize("n_samples_safe", [0, 1, 20])
def test_peak_narrower_than_the_initial_spacing_is_found(n_samples_safe, peak_reference):
    # The proof starts from n_samples_safe intervals per segment (0 counts as 1): 90 km or
    # 4.5 km apart, against a 0.7 km wide peak. Halving must find it whatever the start.
    sc = _peak_scenario(n_samples_safe)
    c = _CERT.certify(PEAK_PATH, sc)
    assert not c.clearance_ok and not c.certified
    assert peak_reference == pytest.approx(-0.3, abs=1e-6)
    margin = float(c.clearance_margin)
    assert margin <= peak_reference + 1e-9  # a proven lower bound
    assert margin >= peak_reference - c.tolerance - 1e-9  # and within its tolerance
    assert int(c.clearance_segment) == 1
    assert float(c.clearance_at) == pytest.approx(10.0 + 40.3, abs=0.05)


@pytest.mark.parametrize("halvings, pending", [(0, 1 << 22), (2, 1 << 22), (48, 16)])
def test_out_of_work_the_margin_is_still_a_lower_bound(monkeypatch, peak_reference, halvings, pending):
    # With the work bounds cut (no halving at all, two, or fewer pending intervals than the
    # 2 x 20 the proof starts with), the open intervals count with the bounds they have:
    # weaker than the full proof, never above the true minimum.
    sc = _peak_scenario()
    full = float(_CERT.certify(PEAK_PATH, sc).clearance_margin)
    monkeypatch.setattr(_CERT, "_MAX_HALVINGS", halvings)
    monkeypatch.setattr(_CERT, "_MAX_PENDING", pending)
    c = _CERT.certify(PEAK_PATH, sc)
    margin = float(c.clearance_margin)
    assert margin <= peak_reference + 1e-9 and not c.certified
    # the cut did bite: the bound is looser than the full proof's by more than the tolerance
    assert margin < full - 10 * c.tolerance, (margin, full)


def test_grid_chunks_give_the_one_chunk_result(monkeypatch):
    # On a grid the paths are proven in chunks that bound the pieces in memory. One path per
    # chunk must give exactly the result of one chunk for all.
    rng = np.random.default_rng(5)
    xs, ys = np.linspace(-5, 105, 12), np.linspace(-5, 105, 9)
    g = terrain.grid(xs, ys, rng.uniform(0, 1.5, (ys.size, xs.size)))
    sc = flat(model="safe", start=(0, 0, 2), end=(100, 100, 2)).replace(terrain=g)
    p = rng.uniform(0, 100, (7, 6, 3))
    p[..., 2] = rng.uniform(0.5, 3, (7, 6))
    p[:, 0], p[:, -1] = (0, 0, 2), (100, 100, 2)
    whole = _CERT.certify(p, sc)
    monkeypatch.setattr(_CERT, "_CHUNK", 1)
    parts = _CERT.certify(p, sc)
    for k in ("clearance_margin", "clearance_min", "clearance_at", "clearance_segment", "certified"):
        np.testing.assert_array_equal(getattr(parts, k), getattr(whole, k), err_msg=k)
    # and the chunked margins are the loop model's (bilinear by a scan for the cell)
    for i in range(p.shape[0]):
        ref = min(q[2] - grid_height(q[0], q[1], xs, ys, np.asarray(g.z)) - (0.0 if (j == 0 and s < 1) else 0.5)
                  for j in range(5) for s in np.linspace(0, 1, 801)
                  for q in [p[i, j] + s * (p[i, j + 1] - p[i, j])])
        assert ref - 2e-3 <= float(parts.clearance_margin[i]) <= ref + 1e-9


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_coordinates_are_refused(bad):
    p = HIGH.copy()
    p[4, 1] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        _CERT.certify(np.stack([HIGH, p]), scenarios.get("scenario1"))


# The QA's path (finding 3): waypoints 1 and 3 repeated. Their zero-length legs have no
# heading, and certify used to read them as "no turn", hiding turns of 125.9 and 84.3 deg
# from theta_max = 60.
REPEATED = np.array([[1, 1, 0.5], [30, 10, 2], [30, 10, 2], [10, 25, 2], [10, 25, 2], [30, 58, 2],
                     [60, 80, 2], [85, 95, 2], [92, 98, 1.5], [100, 100, 1.0]], float)


def test_a_leg_with_no_horizontal_extent_leaves_no_turn_unchecked():
    # l_min = 0 (a scenario built in code; files and scenarios.check refuse it) lets the
    # length check pass, so only the turn check stands between this path and a certificate.
    sc = flat(model="safe", start=(1, 1, 0.5), end=(100, 100, 1)).replace(l_min=np.float32(0.0))
    c = problem.certify(REPEATED, sc)
    assert not c.certified and not c.turn_ok and not c.turn_defined
    assert c.nofly_ok and c.clearance_ok and c.climb_ok and c.length_ok and c.bounds_ok
    assert int(c.turn_at) == 1 and float(c.turn_max_deg) == 180.0
    (reason,) = c.reasons()
    assert reason.startswith("turn: undefined at waypoint 1") and "theta_max = 60" in reason
    # Not even a 180 deg limit passes a turn that is not known.
    assert not problem.certify(REPEATED, sc.replace(theta_max=np.float32(math.pi))).certified
    # The hidden turn is real: without the repeats it is 125.9 deg at waypoint 1.
    c2 = problem.certify(np.delete(REPEATED, [2, 4], axis=0), sc)
    assert c2.turn_defined and not c2.turn_ok and float(c2.turn_max_deg) == pytest.approx(125.9, abs=0.05)
    # A vertical leg has no heading either (its climb fails too).
    v = np.array([[0, 0, 1], [10, 0, 1], [10, 0, 3], [20, 0, 3]], float)
    cv = problem.certify(v, flat(model="safe", end=(20, 0, 3)))
    assert not cv.turn_defined and int(cv.turn_at) == 1 and not cv.certified
    assert any(r.startswith("turn: undefined at waypoint 1") for r in cv.reasons())


def test_scenarios_with_legs_that_may_have_no_heading_are_refused():
    # l_min > 0 and alpha_max < 90 deg make every feasible leg at least l_min cos(alpha_max)
    # long horizontally; the built-ins pass.
    for name in scenarios.names():
        scenarios.check(scenarios.get(name, "safe"))
        scenarios.check(scenarios.load(scenarios.data_file(name)))
    s = scenarios.get("scenario1", "safe")
    for tiny in (0.0, 1e-40):  # 1e-40: a float32 subnormal, which XLA on CPU reads as 0
        with pytest.raises(scenarios.ScenarioError, match="l_min: must be > 0"):
            scenarios.check(s.replace(l_min=np.float32(tiny)))
    with pytest.raises(scenarios.ScenarioError, match="alpha_max: must lie strictly between"):
        scenarios.check(s.replace(alpha_max=np.float32(math.pi / 2)))


def test_tolerance_follows_the_path_not_the_box():
    """A box with no floor (lower z = -2.5e7 m) made the tolerance 25 m: a path 20 m inside a
    zone of radius 3000 m and 12 m short of h_min was certified. The tolerance is now the
    path's own altitude scale (1e-6 x (300 + 50) m)."""
    sc = scenarios.make(
        name="bigbox", units="m", zones=[(15000.0, 15000.0, 3000.0)],
        terrain=terrain.analytic([250.0], [15000.0], [18000.0], [4.0e6], [4.0e6]),
        start=(1000.0, 15000.0, 300.0), end=(29000.0, 15000.0, 300.0),
        lower=(0.0, 0.0, -2.5e7), upper=(30000.0, 30000.0, 1000.0), h_min=50.0,
        theta_max_deg=120.0, alpha_max_deg=45.0, l_min=10.0, l_max=30000.0, n_waypoints=5,
        constraint_model="safe")
    p = np.array([[1000, 15000, 300], [9000, 17980, 288], [15000, 17980, 288],
                  [21000, 17980, 288], [29000, 15000, 300]], float)
    # independent: segment 2 runs along y = 17980, 20 m inside the circle's top at y = 18000
    assert 15000 + 3000 - 17980 == 20
    c = problem.certify(p, sc)
    assert c.tolerance == pytest.approx(1e-6 * (300 + 50))
    assert not c.nofly_ok and float(c.nofly_margin) == pytest.approx(-20.0, abs=1e-3)
    assert not c.clearance_ok and not bool(c.certified)
    # Each path its own tolerance: beside a path at 2.5e7 m (tolerance 25 m if shared), the
    # same path is judged as alone.
    high = p.copy()
    high[1:-1, 2] = 2.5e7
    both = problem.certify(np.stack([p, high]), sc)
    assert not bool(both.nofly_ok[0]) and not bool(both.certified[0])
    assert float(both.nofly_margin[0]) == pytest.approx(float(c.nofly_margin))
    assert both.tolerance == pytest.approx(1e-6 * (2.5e7 + 50))  # the largest, reported


def test_zone_distances_use_a_horizontal_tolerance():
    """A path at 2.5e7 m (tolerance 25 m from its altitude) passing 20 m inside a zone was
    certified: zone distances are horizontal, so their slack follows x and y. And in a batch
    each path's reasons follow its own tolerance."""
    flat_ground = terrain.grid([0.0, 1000.0], [0.0, 1000.0], np.zeros((2, 2)))
    H = 2.5e7
    sc = scenarios.make(name="t", terrain=flat_ground, zones=[(500.0, 500.0, 100.0)], start=(0, 0, H),
                        end=(1000, 1000, H), lower=(0, 0, 0), upper=(1000, 1000, 3e7), h_min=1.0,
                        theta_max_deg=180, alpha_max_deg=60, l_min=1.0, l_max=1e9, n_waypoints=4, units="m")
    p = np.array([[0, 0, H], [0, 420, H], [1000, 420, H], [1000, 1000, H]], float)
    c = problem.certify(p, sc)
    assert c.tolerance > 20 and not bool(c.nofly_ok) and float(c.nofly_margin) == pytest.approx(-20.0)
    # a low path in the same batch, one segment 1e-4 short of l_min (= 1): its own reason
    low = np.array([[0, 0, 5], [0, 0.9999, 5], [600, 600, 5], [1000, 1000, 5]], float)
    sc_low = sc.replace(start=np.asarray([0, 0, 5], np.float32), end=np.asarray([1000, 1000, 5], np.float32))
    both = problem.certify(np.stack([p, low]), sc_low)  # p: tolerance 25 m, low: 1e-5 m
    assert not bool(both.length_ok[1])
    assert any(r.startswith("length: segment 0 is 0.9999 m, shorter than L_min = 1 m") for r in both.reasons(1))
    for bad in ("1e-3", np.True_, np.array([1e-3, 1e-3]), -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="tolerance must be a finite number >= 0"):
            problem.certify(p, sc, tolerance=bad)
    # A tolerance as long as the segments leaves every heading undefined: the reason says so.
    huge = problem.certify(p, sc, tolerance=1e9)
    assert not bool(huge.certified)
    assert any("no horizontal extent beyond the tolerance (1e+09 m" in r for r in huge.reasons())


def test_certify_refuses_what_it_would_misread():
    # A complex or boolean array was cast (the imaginary part dropped, a 0/1 path checked); a
    # scenario name failed on an attribute; a partial index into a batch of reasons failed
    # on NumPy's truth value of an array.
    sc = scenarios.get("scenario1", "safe")
    one = np.linspace(np.asarray(sc.start, float), np.asarray(sc.end, float), sc.n_waypoints)
    for bad, what in ((one.astype(complex), "complex128"), (one > 0, "bool")):
        with pytest.raises(ValueError, match=f"certify: paths must be real numbers, got an array of {what}"):
            problem.certify(bad, sc)
    with pytest.raises(TypeError, match="certify: scenario must be a Scenario .* got str"):
        problem.certify(one, "scenario1")
    c = problem.certify(np.broadcast_to(one, (2, 3, *one.shape)), sc)
    assert c.reasons((1, 2)) == problem.certify(one, sc).reasons()
    with pytest.raises(ValueError, match=r"reasons: index must select one path of the batch shape \(2, 3\), got 0"):
        c.reasons(0)
