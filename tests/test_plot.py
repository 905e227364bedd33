"""Pictures: the numbers drawn are the right ones (terrain grid, profiles, the minimum
clearance, the knee, medians and quartiles), and files are written atomically."""

from __future__ import annotations

import os

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.patches import Circle

from uavjax import plot, scenarios, terrain


@pytest.fixture(scope="module")
def sc3():
    return scenarios.get("scenario3")


@pytest.fixture(scope="module")
def path3(sc3):
    """A zigzag over the diagonal at 1.2 km: it crosses zones and dips near the terrain."""
    n = sc3.n_waypoints
    t = np.linspace(0, 1, n)
    s, e = np.asarray(sc3.start, float), np.asarray(sc3.end, float)
    p = s + t[:, None] * (e - s)
    p[1:-1, 0] += 6 * np.where(np.arange(1, n - 1) % 2, 1, -1)
    p[1:-1, 2] = 1.2 + 2.0 * np.exp(-(((t[1:-1] - 0.33) / 0.08) ** 2))
    return p


def _heights(sc, x, y):
    return np.asarray(terrain.height(np.asarray(x, np.float32), np.asarray(y, np.float32), sc.terrain), float)


def test_terrain_grid_matches_height(sc3):
    X, Y, Z = plot.terrain_grid(sc3, n=50)
    assert X.shape == Y.shape == Z.shape == (50, 50)
    assert X[0, 0] == 0 and X[0, -1] == 300 and Y[-1, 0] == 300 and np.all(np.diff(X[0]) > 0)
    np.testing.assert_allclose(Z, _heights(sc3, X, Y), rtol=1e-6, atol=1e-6)


def test_profile_brute_force(sc3, path3):
    pr = plot.profile(sc3, path3)
    hl = np.hypot(*np.diff(path3[:, :2], axis=0).T)
    np.testing.assert_allclose(pr["s_wp"], np.r_[0, np.cumsum(hl)], rtol=1e-12)
    assert np.all(np.diff(pr["s"]) >= 0) and np.all(np.diff(pr["s"]).max() <= hl.sum() / 400 + 1e-9)
    np.testing.assert_allclose(pr["ground"], _heights(sc3, pr["x"], pr["y"]), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(pr["clearance"], pr["z"] - pr["ground"], rtol=1e-12)
    # Every sample lies on its segment: z is the linear interpolation in arc length.
    for j in range(len(hl)):
        m = pr["segment"] == j
        frac = (pr["s"][m] - pr["s_wp"][j]) / hl[j]
        np.testing.assert_allclose(pr["z"][m], path3[j, 2] + frac * (path3[j + 1, 2] - path3[j, 2]), atol=1e-9)


def test_clearance_marks_the_minimum(sc3, path3):
    fig = plot.plot_clearance(sc3, path3)
    # Brute force: 20 000 points along the path after the launch leg.
    t = np.linspace(0, 1, 1000)[:, None]
    best = (np.inf, None)
    for j in range(1, len(path3) - 1):
        q = path3[j] + t * (path3[j + 1] - path3[j])
        c = q[:, 2] - _heights(sc3, q[:, 0], q[:, 1])
        k = int(np.argmin(c))
        if c[k] < best[0]:
            best = (c[k], q[k])
    ax = fig.axes[0]
    marker = [ln for ln in ax.get_lines() if ln.get_label() == "minimum clearance"][0]
    mx, my = marker.get_xdata()[0], marker.get_ydata()[0]
    assert abs(my - best[0]) < 5e-3
    text = ax.texts[0].get_text()
    assert f"min {my:.3f} km" in text and "segment" in text
    pr = plot.profile(sc3, path3)
    k = int(np.argmin(np.abs(pr["s"] - mx)))
    assert np.hypot(pr["x"][k] - best[1][0], pr["y"][k] - best[1][1]) < 2.0  # same place
    plt.close(fig)


def test_top_view_draws_zones_and_paths(sc3, path3, tmp_path):
    fig = plot.plot_top(sc3, np.stack([path3, path3 + [0, 5, 0]]), labels=["a", "b"])
    ax = fig.axes[0]
    circles = [p for p in ax.patches if isinstance(p, Circle)]
    assert len(circles) == 2 * sc3.zones_r.shape[0]  # fill + hatched outline per zone
    centres = sorted({(c.center, c.radius) for c in circles})
    want = sorted({((float(x), float(y)), float(r)) for (x, y), r in
                   zip(np.asarray(sc3.zones_xy), np.asarray(sc3.zones_r), strict=True)})
    assert centres == want
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["b"].get_ydata(), path3[:, 1] + 5)
    assert [t.get_text() for t in ax.get_legend().get_texts()][:3] == ["no-fly zone", "a", "b"]
    before = set(plt.get_fignums())
    out = plot.save(fig, tmp_path / "sub" / "top.png")
    assert fig.number not in plt.get_fignums() and set(plt.get_fignums()) <= before
    assert os.listdir(tmp_path / "sub") == ["top.png"]  # no temporary file left
    with open(out, "rb") as fh:
        assert fh.read(8) == b"\x89PNG\r\n\x1a\n"


def test_side_view_terrain_and_band(sc3, path3):
    fig = plot.plot_side(sc3, path3)
    ax = fig.axes[0]
    pr = plot.profile(sc3, path3)
    line = [ln for ln in ax.get_lines() if ln.get_label() == "path altitude"][0]
    np.testing.assert_allclose(line.get_ydata(), pr["z"])
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "h_min band (0.5 km)" in labels and "inside a no-fly zone" in labels  # it crosses zones
    plt.close(fig)


def test_3d_view(sc3, path3):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plot.plot_3d(sc3, path3, n=30)
    ax = fig.axes[0]
    surfaces = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert len(surfaces) == 1 + sc3.zones_r.shape[0]  # terrain + one cylinder per zone
    plt.close(fig)


def test_3d_view_draws_polygon_zones(sc3, path3):
    """Polygon zones were left out of the 3-D picture (the top view and the page drew them)."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    square = np.array([[100.0, 100.0], [140.0, 100.0], [140.0, 140.0], [100.0, 140.0]])
    sc = sc3.replace(**scenarios._poly_fields([square]))
    fig = plot.plot_3d(sc, path3, n=30)
    surfaces = [c for c in fig.axes[0].collections if isinstance(c, Poly3DCollection)]
    assert len(surfaces) == 1 + sc3.zones_r.shape[0] + 1  # terrain, cylinders, one wall
    plt.close(fig)


def test_front_tells_dominated_from_infeasible_and_follows_the_units():
    """The CLI passed the front mask as the feasible mask: feasible dominated members were
    drawn and labelled "infeasible"; f2's label said km on a map in metres."""
    F = np.c_[np.linspace(1, 1.3, 10), np.linspace(2.0, 1.0, 10)]
    feas = np.ones(10, bool)
    feas[:2] = False
    front = np.zeros(10, bool)
    front[5:] = True
    fig = plot.plot_front(F, feas, front=front, units="m")
    ax = fig.axes[0]
    by = {c.get_label(): len(c.get_offsets()) for c in ax.collections}
    assert by == {"front": 5, "dominated (feasible)": 3, "infeasible": 2}, by
    assert ax.get_ylabel() == "f2: mean clearance above terrain (m)"
    plt.close(fig)


def test_front_marks_knee():
    rng = np.random.default_rng(0)
    F = np.c_[np.linspace(1, 1.3, 30), 1 / np.linspace(1, 1.3, 30)]
    F = np.stack([F, F + rng.uniform(0, 0.01, F.shape)])
    feas = np.ones((2, 30), bool)
    feas[1, :5] = False
    fig = plot.plot_front(F, feas, knee_index=[7, -1])
    ax = fig.axes[0]
    stars = [c for c in ax.collections if c.get_label() == "knee"]
    assert len(stars) == 1
    np.testing.assert_allclose(stars[0].get_offsets()[0], F[0, 7])
    crosses = [c for c in ax.collections if c.get_label() == "infeasible"]
    assert len(crosses) == 1 and len(crosses[0].get_offsets()) == 5
    plt.close(fig)


def test_convergence_median_and_quartiles():
    rng = np.random.default_rng(0)
    hv = rng.uniform(size=(7, 50))
    push = np.zeros((7, 50), bool)
    push[:, :12] = True
    push[:3, 12:20] = True  # a minority pushes longer: not shaded
    fig = plot.plot_convergence({"hv": hv, "push": push, "feasible_ratio": hv * 0.5})
    assert len(fig.axes) == 2  # "epsilon" absent: skipped
    ax = fig.axes[0]
    med = [ln for ln in ax.get_lines() if ln.get_label() == "median"][0]
    np.testing.assert_allclose(med.get_ydata(), np.median(hv, axis=0))
    band = [c for c in ax.collections if c.get_label() == "inter-quartile range"][0]
    ys = band.get_paths()[0].vertices[:, 1]
    assert np.isclose(ys.max(), np.percentile(hv, 75, axis=0).max())
    spans = [p for p in ax.patches if p.get_label() == "push stage"]
    assert len(spans) == 1
    x0, w = spans[0].get_x(), spans[0].get_width()
    assert np.isclose(x0, 0.5) and np.isclose(x0 + w, 12.5)  # generations 1..12
    plt.close(fig)
    with pytest.raises(ValueError, match="none of the keys"):
        plot.plot_convergence({"other": hv})


def test_altitude_axes_say_what_z_is_above(sc3, path3):
    """With origin.alt = 1600 m the side view showed 100-200 m where the exports say
    1700-1800 m AMSL: the axis now names the datum."""
    assert plot.altitude_label(sc3) == "altitude (km)"  # no origin: z is the altitude
    sc = sc3.replace(origin=(36.0, -84.0, 1600.0))
    fig = plot.plot_side(sc, path3)
    assert fig.axes[0].get_ylabel() == "z, above the origin's 1600 m AMSL (km)"
    plt.close(fig)
