"""A map given in float64 is modelled in float32; the model must not be less safe than the map.

At coordinates of a projected frame in metres (eastings of 4e6) float32 steps are 0.25 m, so a
zone centre or a grid node moves by up to 0.125 m when rounded. Each model circle is grown by
its centre's move, and a grid's heights are raised by its steepest slope times its nodes'
largest move, so that a path the model calls clear also clears the map as given. The checks
here use float64 NumPy on the given values, independent of the model's kernels.
"""

from __future__ import annotations

import numpy as np
from reference_model import grid_height

from uavjax import problem, scenarios, terrain
from uavjax.terrain_bounds import _h2_64, height64, to64

E0 = 4_000_000.13  # an easting in metres: float32 rounds it to 4000000.0 (0.13 m away)


def _bilinear64(gx, gy, gz, px, py):
    """The surface of the given float64 nodes at points ``(px, py)``, by the loop reference."""
    return np.array([grid_height(a, b, gx, gy, gz) for a, b in zip(px, py, strict=True)])


def test_rounded_grid_stays_above_the_given_surface():
    gx = E0 + 30.0 * np.arange(12)
    gy = 1_000.37 + 30.0 * np.arange(5)
    gz = np.zeros((5, 12))
    gz[:, 6:] = 300.0  # a 300 m cliff inside one 30 m cell: 10 m per m
    t = terrain.grid(gx, gy, gz)
    moved = np.max(np.abs(np.asarray(t.x, np.float64) - gx))
    assert 0.1 < moved < 0.15  # the case has teeth: the nodes did move
    rng = np.random.default_rng(0)
    px = rng.uniform(gx[0] - 5, gx[-1] + 5, 4000)
    px[:2000] = rng.uniform(gx[5], gx[6], 2000)  # most points on the cliff
    py = rng.uniform(gy[0], gy[-1], 4000)
    model = height64(px, py, to64(t))  # the model's own nodes and heights, in float64
    given = _bilinear64(gx, gy, gz, px, py)
    assert np.all(model >= given - 1e-9), float(np.min(model - given))  # 1e-9: float64 noise
    # without the lift the rounded surface sits up to slope x move = 1.3 m below the given one
    plain = terrain.GridTerrain(t.x, t.y, np.asarray(gz, np.float32))
    assert np.min(height64(px, py, to64(plain)) - given) < -1.0
    # the lift is the bound, not more: 10 m/m x 0.13 m (+ the y rounding, where z is flat)
    assert float(np.max(np.asarray(t.z) - gz)) < 10.0 * moved + 1e-3
    # and local: nodes two cells and more from the cliff keep their heights (it was global)
    np.testing.assert_array_equal(np.asarray(t.z)[:, :4], 0.0)
    np.testing.assert_array_equal(np.asarray(t.z)[:, 8:], 300.0)


def test_exact_grid_keeps_its_heights():
    gx, gy = np.arange(5.0), np.arange(4.0) * 0.5  # float32 holds these exactly
    gz = np.random.default_rng(1).uniform(0, 3, (4, 5))
    np.testing.assert_array_equal(np.asarray(terrain.grid(gx, gy, gz).z), gz.astype(np.float32))


def _utm(zones):
    return scenarios.make(
        name="utm", units="m", terrain=terrain.analytic([0.0], [0.0], [0.0], [1.0], [1.0]),
        zones=zones, start=(4_000_100.0, 1_500.0, 300.0), end=(4_002_900.0, 1_500.0, 300.0),
        lower=(4_000_000.0, 0.0, 0.0), upper=(4_003_000.0, 3_000.0, 1_000.0), h_min=50.0,
        theta_max_deg=120.0, alpha_max_deg=45.0, l_min=10.0, l_max=3_000.0, n_waypoints=5,
        constraint_model="safe")


def test_rounded_circle_holds_the_given_circle():
    zones = [(4_001_500.12, 1_500.0, 300.0), (E0 + 777.3, 2_000.06, 120.01), (150.3, 20.7, 30.1)]
    xy, r = scenarios.covering_circles(zones)
    assert xy.dtype == r.dtype == np.float32
    a = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    for (cx, cy, cr), c, rr in zip(zones, xy.astype(np.float64), r.astype(np.float64), strict=True):
        ring = np.stack([cx + cr * np.cos(a), cy + cr * np.sin(a)], axis=1)
        assert np.max(np.hypot(*(ring - c).T)) <= rr  # every point of the given circle inside
    # exact input is kept: the built-in maps do not change
    sc3 = scenarios.get("scenario3")
    z3 = np.concatenate([np.asarray(sc3.zones_xy), np.asarray(sc3.zones_r)[:, None]], axis=1)
    xy3, r3 = scenarios.covering_circles(z3.astype(np.float64))
    np.testing.assert_array_equal(xy3, np.asarray(sc3.zones_xy))
    np.testing.assert_array_equal(r3, np.asarray(sc3.zones_r))


def test_a_path_through_the_given_zone_is_not_certified():
    """A path 299.88 m from a zone of radius 300 at easting 4001500.12: float32 moved the
    centre to 4001500.0, where the path was 300.0 m away and certified."""
    sc = _utm([(4_001_500.12, 1_500.0, 300.0)])
    path = np.array([[4000100, 1500, 300], [4001000, 2000, 300], [4001800, 2000, 300],
                     [4001800, 1200, 300], [4002900, 1500, 300]], float)
    # independent: the closest approach of segment 2 (x = 4001800) to the given centre
    assert 300.0 - (4_001_800.0 - 4_001_500.12) > 0.1
    cert = problem.certify(path, sc)
    assert not bool(cert.certified) and float(cert.nofly_margin) < 0


def test_rounded_peaks_stay_above_the_given_peaks():
    """A peak centred at easting 4001500.13 moves 0.12 m in float32; on its 11 m/m flank a
    path certified 0.08 m above h_min flew 1.2 m below it over the peak as given. Each moved
    peak now covers its given one locally (a little higher and wider, a pit shallower and
    narrower), not by a lift of the whole map."""
    h, L = [300.0, 120.0, -40.0], [400.0, 900.0, 250.0]
    o1, o2 = [4_001_500.13, 4_000_900.0, 4_001_450.07], [1_500.0, 1_700.37, 1_420.3]
    t = terrain.analytic(h, o1, o2, L, L)
    assert t.h.shape == (3,)  # no extra peak
    rng = np.random.default_rng(0)
    x = rng.uniform(4_001_300.0, 4_001_700.0, 40000)
    y = rng.uniform(1_300.0, 1_900.0, 40000)

    def given(x, y):
        return sum(hk * np.exp(-((x - a) ** 2) / lk - ((y - b) ** 2) / lk)
                   for hk, a, b, lk in zip(h, o1, o2, L, strict=True))

    # the map is max(h1, peaks) with the same h1 in both: the peaks' part decides
    model = _h2_64(x, y, to64(t))
    assert np.all(model >= given(x, y)), float(np.min(model - given(x, y)))
    plain = terrain.AnalyticTerrain(*(np.asarray(a, np.float32) for a in (h, o1, o2, L, L)))
    assert float(np.min(_h2_64(x, y, to64(plain)) - given(x, y))) < -0.5  # rounded, not covered
    # local: 3 km away the model is the given map to 1e-6 m (a global lift was 12 m there)
    fx, fy = np.full(100, 4_004_500.0), np.linspace(0.0, 3000.0, 100)
    assert float(np.max(np.abs(_h2_64(fx, fy, to64(t)) - given(fx, fy)))) < 1e-6
    # exact centres: the fields as given
    exact = terrain.analytic([1.0, 2.0], [10.0, 20.5], [3.25, 4.0], [5.0, 6.0], [5.0, 6.0])
    np.testing.assert_array_equal(np.asarray(exact.h), np.float32([1.0, 2.0]))
    np.testing.assert_array_equal(np.asarray(exact.L1), np.float32([5.0, 6.0]))


def test_a_start_inside_the_grown_zone_is_refused_at_load(tmp_path):
    """The start 0.1 mm outside a circle whose centre float32 moves, so inside the model's
    grown circle: loaded, and then every path failed at its first segment."""
    import pytest

    text = (
        'name = "start-zone"\nzones = [ { x = 4000.0001, y = 4000.0001, r = 1.0 } ]\n'
        "[path]\nstart = [4001.0000708, 4000.0001, 3.0]\nend = [4010.0, 4010.0, 3.0]\nn_waypoints = 5\n"
        "[bounds]\nlower = [3990.0, 3990.0, 0.0]\nupper = [4020.0, 4020.0, 6.0]\n"
        "[limits]\nh_min = 0.1\ntheta_max_deg = 120.0\nalpha_max_deg = 45.0\nl_min = 0.1\nl_max = 20.0\n"
        '[terrain]\ntype = "peaks"\npeaks = [ { h = 0.0, o1 = 0.0, o2 = 0.0, L1 = 1.0, L2 = 1.0 } ]\n')
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(scenarios.ScenarioError, match=r"path.start: lies inside no-fly zone zones\[0\] .*"
                                                       r"the model's for the given 1: grown to hold it"):
        scenarios.load(tmp_path / "s.toml")


def test_rounded_polygon_holds_the_given_polygon():
    """A polygon built in code at easting 4e6 lost up to 0.12 m per vertex in float32, and a
    leg 184 m long inside the given polygon was certified. It is grown to cover its rounding."""
    from shapely.geometry import Polygon

    ring = np.array([[E0 + 100.3, 1_000.11], [E0 + 600.2, 1_000.11], [E0 + 600.2, 1_400.29],
                     [E0 + 350.7, 1_200.13], [E0 + 100.3, 1_400.29]])  # concave
    (model,) = scenarios.covering_polygons([ring])
    m32 = model.astype(np.float32).astype(np.float64)  # as the scenario will hold it
    assert Polygon(m32).contains(Polygon(ring))
    exact = ring.astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(scenarios.covering_polygons([exact])[0], exact)  # kept as given


def _peaks_file(tmp_path, lower, upper, peak, start, end):
    text = (
        'name = "far"\nunits = "m"\n'
        f"[path]\nstart = {list(start)}\nend = {list(end)}\nn_waypoints = 6\n"
        f"[bounds]\nlower = {list(lower)}\nupper = {list(upper)}\n"
        "[limits]\nh_min = 25.0\ntheta_max_deg = 90.0\nalpha_max_deg = 30.0\nl_min = 5.0\nl_max = 800.0\n"
        '[terrain]\ntype = "peaks"\npeaks = [ { h = %r, o1 = %r, o2 = %r, L1 = %r, L2 = %r } ]\n' % peak)
    (tmp_path / "s.toml").write_text(text)
    return tmp_path / "s.toml"


def test_the_box_is_rounded_inwards(tmp_path):
    """A west edge at 4000000.1 was held as 4000000.0, and waypoints clipped to it certified
    0.1 m outside the box the file gives (800 times certify's tolerance)."""
    lower, upper = [3_999.9, 1_000.3, -0.3], [4_200.7, 1_300.7, 700.1]
    path = _peaks_file(tmp_path, lower, upper, (30.0, 4_100.0, 1_100.0, 2e4, 2e4),
                       [3_999.9, 1_100.0, 100.0], [4_150.0, 1_250.0, 100.0])
    s = scenarios.load(path)
    lo, hi = np.asarray(s.lower, np.float64), np.asarray(s.upper, np.float64)
    assert np.all(lo >= lower) and np.all(hi <= upper)
    assert np.all(lo - lower < 1e-3) and np.all(upper - hi < 1e-3)  # one float32 step at most


def test_an_analytic_map_far_from_its_origin_is_refused(tmp_path):
    """h1's sines of x / 16 at eastings of 4e6 are float32-imprecise by a centimetre: the safe
    model called paths feasible that certify then refused (1.6 cm short of h_min)."""
    import pytest

    far = _peaks_file(tmp_path, [4_000_000.0, 5_000_000.0, 0.0], [4_001_000.0, 5_001_000.0, 700.0],
                      (30.0, 4_000_500.0, 5_000_500.0, 2e4, 2e4),
                      [4_000_100.0, 5_000_100.0, 100.0], [4_000_900.0, 5_000_900.0, 100.0])
    with pytest.raises(scenarios.ScenarioError, match="bounds: analytic terrain at coordinates up to "
                                                      r"\|x\| = 4\.001e\+06.*relative to a nearby origin"):
        scenarios.load(far)
    # a Scenario built in code is checked by scenarios.check, as optimize and the CLI call it
    sc = scenarios.get("scenario1")
    moved = sc.replace(lower=sc.lower + np.float32([4e6, 5e6, 0]), upper=sc.upper + np.float32([4e6, 5e6, 0]),
                       start=sc.start + np.float32([4e6, 5e6, 0]), end=sc.end + np.float32([4e6, 5e6, 0]))
    with pytest.raises(scenarios.ScenarioError, match="scenario 'scenario1': bounds: analytic terrain"):
        scenarios.check(moved)
    scenarios.check(sc)
    # the bound is far below the allowance on the paper's maps and on a local map in metres
    assert terrain.h1_error_bound(300.0, 300.0) < 1e-5
    near = _peaks_file(tmp_path, [0.0, 0.0, 0.0], [20_000.0, 20_000.0, 700.0],
                       (30.0, 500.0, 500.0, 2e4, 2e4), [100.0, 100.0, 100.0], [900.0, 900.0, 100.0])
    scenarios.load(near)


def test_a_peak_too_narrow_for_its_rounded_centre_is_refused(tmp_path):
    """A 100 m mast 1 cm wide whose centre float32 moves 0.23 m: its cover overflowed, and the
    peak was silently kept at the rounded centre, where a certified path flew through it."""
    import pytest

    with pytest.raises(ValueError, match=r"peak 0: too narrow for float32"):
        terrain.analytic([100.0], [4_000_700.12], [3_000.3], [1e-4], [1e-4])
    t = terrain.analytic([100.0], [4_000_700.0], [3_000.25], [1e-4], [1e-4])  # exact centre
    assert float(t.h[0]) == 100.0
