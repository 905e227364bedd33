"""Random solvable maps: witnesses certified, reproducible, files round-trip, bad settings
rejected in one line; the tangent-graph routes against closed-form lengths."""

import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax import mapgen, problem, routes, scenarios
from uavjax.algorithms.uav import _pad_zones
from uavjax.terrain import AnalyticTerrain, analytic, h2, height

SETTINGS = [
    mapgen.MapSettings(),
    mapgen.MapSettings(n_zones=(8, 8), zone_radius=(30.0, 50.0)),
    mapgen.MapSettings(zone_overlap=False, n_zones=(5, 6)),
    mapgen.MapSettings(placement="random", n_peaks=(1, 3), peak_height=(2.0, 3.0)),
    mapgen.MapSettings(placement="fixed", start_xy=(5.0, 150.0), end_xy=(295.0, 150.0)),
    mapgen.MapSettings(n_waypoints=15, l_max=45.0, zone_radius=(10.0, 20.0), n_zones=(10, 12)),
    mapgen.MapSettings(size=(200.0, 120.0), n_zones=(2, 3), zone_radius=(10.0, 25.0)),
    mapgen.MapSettings(theta_max_deg=45.0, alpha_max_deg=10.0, n_zones=(0, 2)),
]


def _dense(path, n):
    """``n`` points per segment of ``path`` (both ends of each)."""
    p = np.asarray(path, float)
    t = np.linspace(0, 1, n)[None, :, None]
    return (p[:-1, None] + t * (p[1:, None] - p[:-1, None])).reshape(-1, p.shape[-1])


def _inside_zone_brute(path, scen):
    """Least (distance to a zone centre - radius) over 2000 points per segment."""
    pts = _dense(np.asarray(path)[:, :2], 2000)
    c, r = np.asarray(scen.zones_xy, float), np.asarray(scen.zones_r, float)
    if r.size == 0:
        return np.inf
    return float(np.min(np.linalg.norm(pts[:, None] - c[None], axis=-1) - r))


# Checks padded to fixed zone and peak counts (zero-radius zones and zero-height peaks change
# nothing, tested below) so that each compiles once for all maps of one N_w.
_PAD = 12
_cv = jax.jit(lambda p, s: problem.evaluate(p, s).cv)
_height = jax.jit(height)


def _padded(scen):
    return mapgen.pad_peaks(mapgen.pad_zones(scen, _PAD), _PAD).replace(name="")


@pytest.mark.parametrize("k", range(len(SETTINGS)))
def test_witness_is_certified_and_feasible(k):
    s = SETTINGS[k]
    for seed in (11 * k, 11 * k + 1):
        m = mapgen.generate(seed, s)
        scen, w = m.scenario, m.witness
        assert scen.constraint_model == "safe"
        np.testing.assert_allclose(w[0], np.asarray(scen.start), atol=1e-5)
        np.testing.assert_allclose(w[-1], np.asarray(scen.end), atol=1e-5)
        lo, hi = s.n_zones
        assert lo <= scen.zones_r.shape[0] <= hi
        assert s.n_peaks[0] <= scen.terrain.h.shape[0] <= s.n_peaks[1]
        pad = _padded(scen)
        cert = problem.certify(w, scen)
        assert bool(cert.certified), cert.reasons()
        assert float(_cv(jnp.asarray(w, jnp.float32), pad)) == 0.0
        # independent of both: dense points stay outside every zone and h_min above ground
        assert _inside_zone_brute(w, scen) > 0.0
        q = _dense(w[1:], 500)  # from the first free waypoint on (past the launch leg)
        clr = q[:, 2] - np.asarray(_height(q[:, 0], q[:, 1], pad.terrain))
        assert clr.min() >= float(scen.h_min)


def test_same_seed_same_map_other_seed_other_map():
    a, b, c = mapgen.generate(7), mapgen.generate(7), mapgen.generate(8)
    assert scenarios.equal(a.scenario, b.scenario)
    np.testing.assert_array_equal(a.witness, b.witness)
    assert not scenarios.equal(a.scenario.replace(name="x"), c.scenario.replace(name="x"))


def test_corners_placement_puts_start_and_end_at_opposite_corners():
    for seed in range(6):
        scen = mapgen.generate(seed).scenario
        st, en = np.asarray(scen.start)[:2], np.asarray(scen.end)[:2]
        assert set(np.round(st).tolist()) <= {1.0, 299.0}
        np.testing.assert_allclose(st + en, [300.0, 300.0], atol=1e-4)


def test_file_round_trip(tmp_path):
    m = mapgen.generate(3)
    f = tmp_path / "m.toml"
    f.write_text(mapgen.to_toml(m, comment="test map"))
    assert scenarios.equal(scenarios.load(f), m.scenario)


def test_padding_changes_no_height():
    m = mapgen.generate(5)
    padded = mapgen.pad_peaks(m.scenario, 12)
    assert padded.terrain.h.shape == (12,)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 300, (2, 1000))
    k = m.scenario.terrain.h.shape[0]
    extra = AnalyticTerrain(*(a[k:] for a in padded.terrain))
    assert np.all(np.asarray(h2(x, y, extra)) == 0.0)  # the padding's own peaks add exactly 0
    # `height` is jitted: the program for 12 peaks may round a sum or an exponential of the
    # others differently by an ulp (seen: 38 of 1000 points, at most 1.2e-7 relative)
    np.testing.assert_allclose(np.asarray(height(x, y, padded.terrain)),
                               np.asarray(height(x, y, m.scenario.terrain)), rtol=2.5e-7, atol=0)
    # zones padded as the UAV problem pads them (whose padding is tested against evaluate)
    a, b = mapgen.pad_zones(m.scenario, 10), _pad_zones(m.scenario, 10)
    np.testing.assert_array_equal(np.asarray(a.zones_xy), np.asarray(b.zones_xy))
    np.testing.assert_array_equal(np.asarray(a.zones_r), np.asarray(b.zones_r))


def test_numpy_height_matches_jax_height():
    m = mapgen.generate(2)
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-10, 310, (2, 2000))
    np.testing.assert_allclose(routes.height_np(x, y, m.scenario.terrain),
                               np.asarray(height(x, y, m.scenario.terrain)), atol=2e-5)


@pytest.mark.parametrize("field, value, words", [
    ("n_zones", (5, 3), "n_zones: low 5 > high 3"),
    ("zone_radius", (0.0, 10.0), "zone_radius: values must be > 0"),
    ("placement", "diagonal", "placement: must be one of"),
    ("theta_max_deg", 200.0, "theta_max_deg: must be < 180"),
    ("n_waypoints", 2, "n_waypoints: must be an integer >= 3"),
    ("l_max", 1.0, "l_max: must be > 1.5"),
    ("l_min", 0.0, "l_min: must be > 0"),
    ("n_peaks", (1.5, 3), "n_peaks: must hold integers"),
    ("size", (1e10, 1e10), "size: must be two numbers in [1.18e-38, 1e+09]"),
    ("z_max", 1e12, "z_max: must be < 1e+09"),
    # positive, but 0 once XLA on CPU flushes float32 subnormals: refused like a file's
    ("l_min", 1e-40, "l_min: must be >= 1.18e-38 in float32"),
    ("zone_radius", (1e-40, 1.0), "zone_radius: must be >= 1.18e-38 in float32"),
    ("size", (1e-40, 10.0), "size: must be two numbers in [1.18e-38, 1e+09]"),
])
def test_invalid_settings_one_clear_line(field, value, words):
    with pytest.raises(mapgen.MapError) as e:
        mapgen.MapSettings(**{field: value})
    msg = str(e.value)
    assert words in msg and "\n" not in msg and msg.startswith("map settings: ")


@pytest.mark.parametrize("seed", [-3, 1.5, True, "7"])
def test_bad_seed_one_clear_line(seed):
    with pytest.raises(mapgen.MapError, match=r"^map settings: seed: must be an integer >= 0, got "):
        mapgen.generate(seed)


@pytest.mark.parametrize("end", [(10.0, 10.0), (10.1, 10.0)])
def test_fixed_start_and_end_too_close_one_clear_line(end):
    # Refused at once by the scenario files' rule (f1 divides by their distance), where 50
    # draws once ended blaming the zones and peaks.
    with pytest.raises(mapgen.MapError, match=r"^map settings: end_xy: lies 0\.?1? from start_xy"):
        mapgen.MapSettings(placement="fixed", start_xy=(10.0, 10.0), end_xy=end)


def test_unsolvable_settings_give_a_clear_error():
    # zones so large that the corners are walled off in every draw
    s = mapgen.MapSettings(n_zones=(12, 12), zone_radius=(90.0, 100.0), zone_gap=0.0, max_attempts=3)
    with pytest.raises(mapgen.MapError, match="no solvable map in 3 draws from seed 0"):
        mapgen.generate(0, s)


def test_huge_map_ends_in_a_clear_error_not_out_of_memory():
    # A map a billion units wide (the largest a scenario file allows): its routes' dense
    # polylines and terrain profiles are capped in length, so the attempt fails in seconds
    # with a few hundred MB (the peaks fall between the profile's samples, the witness is not
    # certified), where each arc once asked for gigabytes.
    import resource
    s = mapgen.MapSettings(size=(1e9, 1e9), l_max=1e8, max_attempts=1)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(mapgen.MapError, match="no solvable map in 1 draws"):
        mapgen.generate(1, s)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 1_500_000  # KB


def test_make_maps_script_bad_setting_is_one_line(tmp_path):
    out = subprocess.run([sys.executable, "scripts/make_maps.py", "--out", str(tmp_path),
                          "--zones", "6-2"], capture_output=True, text=True)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "n_zones" in lines[0], out.stderr


def test_make_maps_negative_count_is_named(tmp_path):
    """``--zones=-1`` read as the range "" to "1" and was blamed on the LOW-HIGH format."""
    out = subprocess.run([sys.executable, "scripts/make_maps.py", "--out", str(tmp_path),
                          "--zones=-1"], capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.strip().splitlines()[-1].endswith(
        "argument --zones: must be >= 0 (LOW-HIGH or one value), got '-1'"), out.stderr
    assert not any(tmp_path.iterdir())


def test_make_maps_out_that_is_a_file_is_one_line(tmp_path):
    (tmp_path / "afile").write_text("mine")
    out = subprocess.run([sys.executable, "scripts/make_maps.py", "--out", str(tmp_path / "afile")],
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.strip().endswith("is a file, not a folder"), out.stderr
    assert (tmp_path / "afile").read_text() == "mine"


def _one_zone(r, zx=150.0, zy=150.0):
    return scenarios.make(
        name="one", terrain=analytic(h=[0.0], o1=[0.0], o2=[0.0], L1=[1.0], L2=[1.0]),
        zones=[(zx, zy, r)], start=(50.0, 150.0, 0.5), end=(250.0, 150.0, 1.5),
        lower=(0, 0, 0), upper=(300, 300, 4), h_min=0.5, theta_max_deg=179.0,
        alpha_max_deg=30.0, l_min=1.0, l_max=40.0, constraint_model="safe")


def test_shortest_route_around_one_disc_has_the_closed_form_length():
    # start and end 100 from the centre on a line through it: two tangents and an arc
    r, D = 40.0, 100.0
    rts = routes.routes(_one_zone(r), k=2, chord=1e-3, margin=0.0)
    exact = 2 * math.sqrt(D * D - r * r) + r * (math.pi - 2 * math.acos(r / D))
    assert len(rts) == 2  # above and below the disc: two homotopy classes
    assert rts[0].signature != rts[1].signature
    for rt in rts:
        assert abs(rt.length - exact) < 0.02 * 1 + 1e-3 * exact  # dense polyline vs arc
        d = np.linalg.norm(rt.points - [150.0, 150.0], axis=1)
        assert d.min() >= r * (1 - 1e-6)


def test_route_goes_around_overlapping_discs_as_one_obstacle():
    scen = _one_zone(30.0).replace(
        zones_xy=scenarios._f32([[150, 150], [150, 190], [150, 110]], (3, 2)),
        zones_r=scenarios._f32([30, 30, 30], (3,)))
    rt = routes.routes(scen, k=1, chord=1e-3, margin=0.0)[0]
    c = np.asarray(scen.zones_xy, float)
    d = np.linalg.norm(rt.points[:, None] - c[None], axis=-1)
    assert d.min() >= 30.0 * (1 - 1e-6)
    # around the chain's end: the route reaches beyond the outer discs' tangent y = 220 or 80
    assert rt.points[:, 1].max() > 219.0 or rt.points[:, 1].min() < 81.0


def test_walled_off_end_has_no_route():
    scen = _one_zone(30.0).replace(
        zones_xy=scenarios._f32([[150, y] for y in range(0, 301, 40)], (-1, 2)),
        zones_r=scenarios._f32([30.0] * 8, (8,)))
    assert routes.routes(scen, k=3) == []
