"""Pictures of scenarios, paths, fronts and runs (matplotlib, Agg backend, nothing shown).

Every plotting function draws into ``ax`` when given (``plot_3d`` needs a 3-D axes) or into a
new figure, and returns the :class:`~matplotlib.figure.Figure`; :func:`save` writes it
atomically and closes it. Terrain is evaluated on one ``n x n`` grid per call (200 x 200 by
default, 80 x 80 for the 3-D surface), and profiles along a path at a fixed spacing, so a
picture costs a few ten thousand terrain evaluations.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LightSource  # noqa: E402
from matplotlib.patches import Circle, Patch  # noqa: E402
from matplotlib.patches import Polygon as MplPolygon  # noqa: E402

from uavjax.terrain import height  # noqa: E402

__all__ = [
    "terrain_grid",
    "profile",
    "plot_top",
    "plot_side",
    "plot_clearance",
    "plot_3d",
    "plot_front",
    "plot_convergence",
    "save",
]

def _land_cmap():
    """matplotlib's "terrain" without its blue sea end: these maps are all land."""
    from matplotlib.colors import LinearSegmentedColormap

    base = plt.get_cmap("terrain")
    return LinearSegmentedColormap.from_list("land", base(np.linspace(0.25, 1.0, 256)))


_TERRAIN_CMAP = _land_cmap()
_ZONE_COLOUR = "#d62728"
_PATH_COLOURS = ["#111111", "#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd", "#8c564b", "#e377c2"]


def _u(scenario: Any) -> str:
    return getattr(scenario, "units", "km")


def altitude_label(scenario: Any) -> str:
    """The altitude axis: ``z`` is above the origin's datum, the exports' altitude is
    ``origin.alt + z`` (metres); a plot read beside QGroundControl says which it shows."""
    u = _u(scenario)
    origin = getattr(scenario, "origin", None)
    if origin is None or float(origin[2]) == 0.0:
        return f"altitude ({u})"
    return f"z, above the origin's {float(origin[2]):g} m AMSL ({u})"


_CHUNK = 16384


def _heights(scenario: Any, x: Any, y: Any) -> np.ndarray:
    """Terrain heights at any number of points, in fixed-size chunks through the jitted
    ``height``, so pictures of every size share a single compilation per terrain type."""
    x, y = np.broadcast_arrays(np.asarray(x, np.float32), np.asarray(y, np.float32))
    fx, fy = x.reshape(-1), y.reshape(-1)
    n = fx.size
    pad = (-n) % _CHUNK
    fx, fy = np.pad(fx, (0, pad)), np.pad(fy, (0, pad))
    out = [
        np.asarray(height(fx[i:i + _CHUNK], fy[i:i + _CHUNK], scenario.terrain))
        for i in range(0, fx.size, _CHUNK)
    ]
    return np.concatenate(out)[:n].astype(float).reshape(x.shape)


def terrain_grid(scenario: Any, n: int = 200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Terrain heights on an ``n x n`` grid over the scenario's horizontal box.

    Returns ``(X, Y, Z)``, each ``(n, n)``, ``Z[i, j] = height(X[i, j], Y[i, j])`` (the layout
    of ``numpy.meshgrid``: row = y).
    """
    lo, hi = np.asarray(scenario.lower, float), np.asarray(scenario.upper, float)
    xs = np.linspace(lo[0], hi[0], n)
    ys = np.linspace(lo[1], hi[1], n)
    X, Y = np.meshgrid(xs, ys)
    return X, Y, _heights(scenario, X, Y)


def profile(scenario: Any, path: Any, spacing: float | None = None) -> dict[str, np.ndarray]:
    """Dense samples along a path's segments (both ends of each included).

    Returns a dict of 1-D arrays: ``s`` horizontal arc length from the start, ``x``, ``y``,
    ``z`` the path, ``ground`` the terrain under it, ``clearance = z - ground``, ``segment``
    the 0-based segment of each sample; plus ``s_wp`` the arc length at each waypoint.
    ``spacing`` defaults to 1/400 of the horizontal length (at least 2 points per segment).
    """
    p = np.asarray(path, float)
    d = np.diff(p, axis=0)
    hl = np.hypot(d[:, 0], d[:, 1])
    total = float(hl.sum())
    spacing = spacing or max(total / 400.0, 1e-9)
    s_wp = np.concatenate([[0.0], np.cumsum(hl)])
    parts = {k: [] for k in ("s", "x", "y", "z", "segment")}
    for j in range(len(d)):
        m = max(2, int(np.ceil(hl[j] / spacing)) + 1)
        t = np.linspace(0.0, 1.0, m)
        q = p[j] + t[:, None] * d[j]
        parts["s"].append(s_wp[j] + t * hl[j])
        parts["x"].append(q[:, 0])
        parts["y"].append(q[:, 1])
        parts["z"].append(q[:, 2])
        parts["segment"].append(np.full(m, j))
    out = {k: np.concatenate(v) for k, v in parts.items()}
    out["ground"] = _heights(scenario, out["x"], out["y"])
    out["clearance"] = out["z"] - out["ground"]
    out["s_wp"] = s_wp
    return out


def _new_ax(ax: Any, figsize=(7.5, 6.5), projection: str | None = None):
    if ax is not None:
        return ax.figure, ax
    fig = plt.figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot(projection=projection)


def _paths_list(paths: Any) -> list[np.ndarray]:
    p = np.asarray(paths, float)
    if p.ndim == 2:
        p = p[None]
    if p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"paths must be (N_w, 3) or (K, N_w, 3), got {p.shape}")
    return list(p)


def plot_top(
    scenario: Any,
    paths: Any = None,
    labels: Sequence[str] | None = None,
    ax: Any = None,
    n: int = 200,
    title: str | None = None,
) -> Any:
    """Top view: terrain contour map, no-fly zones (filled, hatched), start, end, path(s).

    ``paths`` is ``(N_w, 3)`` or ``(K, N_w, 3)`` (or ``None`` for the map alone); ``labels``
    names each path in the legend.
    """
    fig, ax = _new_ax(ax)
    u = _u(scenario)
    _contour_map(fig, ax, scenario, n)
    handles = _zone_patches(ax, scenario)
    if paths is not None:
        handles += _top_paths(ax, paths, labels)
    s, e = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    handles.append(ax.scatter(*s[:2], marker="^", s=120, c="#2ca02c", edgecolors="k", zorder=6,
                              label="start", clip_on=False))
    handles.append(ax.scatter(*e[:2], marker="*", s=220, c="#ffd700", edgecolors="k", zorder=6,
                              label="goal", clip_on=False))
    lo, hi = np.asarray(scenario.lower, float), np.asarray(scenario.upper, float)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel(f"x, east ({u})")
    ax.set_ylabel(f"y, north ({u})")
    ax.set_title(title or f"{scenario.name}: top view")
    # "best" keeps the legend off the start and the goal (the upper left hid the goal of a map
    # whose goal lies there)
    ax.legend(handles=handles, loc="best", fontsize=8, framealpha=0.85)
    return fig


def _contour_map(fig: Any, ax: Any, scenario: Any, n: int) -> None:
    """Filled terrain contours on an ``n x n`` grid, every other level outlined, a colour bar."""
    from matplotlib.ticker import MaxNLocator

    X, Y, Z = terrain_grid(scenario, n)
    levels = MaxNLocator(nbins=16).tick_values(Z.min(), Z.max())
    cf = ax.contourf(X, Y, Z, levels=levels, cmap=_TERRAIN_CMAP)
    ax.contour(X, Y, Z, levels=levels[::2], colors="k", linewidths=0.3, alpha=0.35)
    fig.colorbar(cf, ax=ax, shrink=0.85, label=f"terrain height ({_u(scenario)})")


def _zone_patches(ax: Any, scenario: Any) -> list:
    """The circular and polygon no-fly zones, filled and hatched; the legend handle (none
    without zones)."""
    from uavjax.export import _polygons  # polygon zones, as the exports read them

    xy = np.asarray(scenario.zones_xy, float).reshape(-1, 2)
    rr = np.asarray(scenario.zones_r, float).reshape(-1)
    for (cx, cy), r in zip(xy, rr, strict=True):
        ax.add_patch(Circle((cx, cy), r, facecolor=_ZONE_COLOUR, alpha=0.28, edgecolor="none"))
        ax.add_patch(Circle((cx, cy), r, facecolor="none", edgecolor=_ZONE_COLOUR, hatch="///",
                            linewidth=1.4))
    rings = _polygons(scenario)
    for ring in rings:
        ax.add_patch(MplPolygon(ring, closed=True, facecolor=_ZONE_COLOUR, alpha=0.28, edgecolor="none"))
        ax.add_patch(MplPolygon(ring, closed=True, facecolor="none", edgecolor=_ZONE_COLOUR,
                                hatch="///", linewidth=1.4))
    if not (len(rr) or rings):
        return []
    return [Patch(facecolor=_ZONE_COLOUR, alpha=0.4, edgecolor=_ZONE_COLOUR, hatch="///",
                  label="no-fly zone")]


def _top_paths(ax: Any, paths: Any, labels: Sequence[str] | None) -> list:
    """Each path's horizontal track with its waypoints; their legend handles."""
    plist = _paths_list(paths)
    handles = []
    for k, p in enumerate(plist):
        lab = labels[k] if labels is not None and k < len(labels) else (
            "path" if len(plist) == 1 else f"path {k}")
        (line,) = ax.plot(p[:, 0], p[:, 1], "-o", color=_PATH_COLOURS[k % len(_PATH_COLOURS)],
                          lw=1.8, ms=3.5, label=lab, zorder=5)
        handles.append(line)
    return handles


def _zone_spans(scenario: Any, prof: dict) -> list[tuple[float, float]]:
    """Arc-length intervals of the dense profile that lie inside any no-fly zone."""
    xy = np.asarray(scenario.zones_xy, float).reshape(-1, 2)
    rr = np.asarray(scenario.zones_r, float).reshape(-1)
    if not len(rr):
        return []
    dist = np.hypot(prof["x"][:, None] - xy[:, 0], prof["y"][:, None] - xy[:, 1])
    inside = np.any(dist < rr, axis=1)
    spans, start = [], None
    for s, flag in zip(prof["s"], inside, strict=True):
        if flag and start is None:
            start = s
        elif not flag and start is not None:
            spans.append((start, s))
            start = None
    if start is not None:
        spans.append((start, prof["s"][-1]))
    return spans


def _profile_axes(scenario: Any, path: Any, ax: Any, figsize: tuple) -> tuple:
    """The figure and axes of a view along ``path``, the path as an array, its dense
    :func:`profile` and ``h_min``."""
    fig, ax = _new_ax(ax, figsize=figsize)
    p = np.asarray(path, float)
    return fig, ax, p, profile(scenario, p), float(np.asarray(scenario.h_min))


def _along_path(ax: Any, pr: dict, ylabel: str, title: str, ncol: int, u: str) -> None:
    """The x axis of a view along the path (its whole horizontal length), the labels, the
    legend and the grid."""
    ax.set_xlim(0, pr["s"][-1])
    ax.set_xlabel(f"horizontal distance along the path ({u})")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8, ncol=ncol, framealpha=0.85)
    ax.grid(alpha=0.25)


def plot_side(scenario: Any, path: Any, ax: Any = None, title: str | None = None) -> Any:
    """Side view: altitude along the horizontal arc length, the terrain profile under it,
    the ``h_min`` band above the ground, the waypoints, and where the path is inside a zone."""
    fig, ax, p, pr, h_min = _profile_axes(scenario, path, ax, (10, 4.2))
    u = _u(scenario)
    floor = min(0.0, float(pr["ground"].min()))
    ax.fill_between(pr["s"], floor, pr["ground"], color="#8c6d46", alpha=0.85, label="terrain",
                    lw=0)
    ax.fill_between(pr["s"], pr["ground"], pr["ground"] + h_min, color="#f5b041", alpha=0.45,
                    label=f"h_min band ({h_min:g} {u})", lw=0)
    for i, (a, b) in enumerate(_zone_spans(scenario, pr)):
        ax.axvspan(a, b, color=_ZONE_COLOUR, alpha=0.15, lw=0,
                   label="inside a no-fly zone" if i == 0 else None)
    ax.plot(pr["s"], pr["z"], color="#1f4e9c", lw=2, label="path altitude")
    ax.plot(pr["s_wp"], p[:, 2], "o", color="#1f4e9c", ms=4, mfc="white", label="waypoints")
    ax.axhline(float(np.asarray(scenario.upper)[2]), color="0.4", ls=":", lw=1,
               label=f"ceiling ({float(np.asarray(scenario.upper)[2]):g} {u})")
    ax.set_ylim(floor, max(float(np.asarray(scenario.upper)[2]), float(pr["z"].max())) * 1.05)
    _along_path(ax, pr, altitude_label(scenario), title or f"{scenario.name}: side view", 3, u)
    return fig


def plot_clearance(scenario: Any, path: Any, ax: Any = None, title: str | None = None) -> Any:
    """Clearance ``z - terrain`` along the path, the ``h_min`` line, and the minimum clearance
    marked and annotated with where it occurs (arc length, position, segment).

    The minimum is taken from the first free waypoint on (the launch leg from the fixed start
    is only required to clear the ground, as in certification); the launch leg is drawn
    dashed."""
    fig, ax, _, pr, h_min = _profile_axes(scenario, path, ax, (10, 3.8))
    u = _u(scenario)
    launch = (pr["segment"] == 0) & (pr["s"] < pr["s_wp"][1])
    rest = ~launch
    ax.plot(pr["s"][launch], pr["clearance"][launch], "--", color="#1f4e9c", lw=1.5,
            label="clearance (launch leg)")
    ax.plot(pr["s"][rest], pr["clearance"][rest], color="#1f4e9c", lw=2, label="clearance")
    ax.axhline(h_min, color="#c0392b", lw=1.5, ls="--", label=f"h_min = {h_min:g} {u}")
    ax.axhline(0.0, color="#8c6d46", lw=1.2, label="ground")
    ax.fill_between(pr["s"], min(0.0, pr["clearance"].min()), h_min, color="#f5b041", alpha=0.2,
                    lw=0)
    if np.any(rest):
        idx = np.flatnonzero(rest)[np.argmin(pr["clearance"][rest])]
        c, s = pr["clearance"][idx], pr["s"][idx]
        ok = c >= h_min - 1e-6
        ax.plot(s, c, "v", ms=11, color="#2ca02c" if ok else "#c0392b", mec="k", zorder=5,
                label="minimum clearance")
        top = max(float(pr["clearance"].max()), h_min)
        ax.annotate(
            f"min {c:.3f} {u} at s = {s:.1f} {u}\n(x, y) = ({pr['x'][idx]:.1f}, {pr['y'][idx]:.1f}),"
            f" segment {int(pr['segment'][idx])}" + ("" if ok else "\nBELOW h_min"),
            xy=(s, c), xytext=(0.5, 0.88), textcoords="axes fraction", ha="center", va="top",
            fontsize=9, bbox={"boxstyle": "round", "fc": "white", "alpha": 0.9},
            arrowprops={"arrowstyle": "->", "color": "0.3"},
        )
        ax.set_ylim(min(0.0, float(pr["clearance"].min())) - 0.05 * top, top * 1.45)
    _along_path(ax, pr, f"clearance above terrain ({u})",
                title or f"{scenario.name}: terrain clearance", 2, u)
    return fig


def plot_3d(scenario: Any, path: Any = None, ax: Any = None, n: int = 80,
            title: str | None = None) -> Any:
    """3-D view: shaded terrain surface, the path (``(N_w, 3)`` or ``(K, N_w, 3)``) and the
    no-fly zones as cylinders up to the ceiling. ``ax`` must be a 3-D axes if given."""
    fig, ax = _new_ax(ax, figsize=(9, 7), projection="3d")
    # mplot3d's depth sort puts the surface over the path; draw in a fixed order instead
    # (terrain, zones, path), which is right since the path flies above the terrain.
    ax.computed_zorder = False
    u = _u(scenario)
    X, Y, Z = terrain_grid(scenario, n)
    rgb = LightSource(azdeg=315, altdeg=45).shade(Z, cmap=_TERRAIN_CMAP,
                                                  blend_mode="soft")
    ax.plot_surface(X, Y, Z, facecolors=rgb, rstride=1, cstride=1, linewidth=0,
                    antialiased=False, shade=False, alpha=0.95, zorder=1)
    top = float(np.asarray(scenario.upper)[2])
    t = np.linspace(0, 2 * np.pi, 48)
    zz = np.array([0.0, top])
    xy = np.asarray(scenario.zones_xy, float).reshape(-1, 2)
    rr = np.asarray(scenario.zones_r, float).reshape(-1)
    for (cx, cy), r in zip(xy, rr, strict=True):
        T, H = np.meshgrid(t, zz)
        ax.plot_surface(cx + r * np.cos(T), cy + r * np.sin(T), H, color=_ZONE_COLOUR,
                        alpha=0.25, linewidth=0, shade=False, zorder=2)
        ax.plot(cx + r * np.cos(t), cy + r * np.sin(t), np.full_like(t, top), color=_ZONE_COLOUR,
                lw=1, zorder=3)
    from uavjax.export import _polygons  # polygon zones, as the exports and the top view read them

    rings = _polygons(scenario)
    for ring in rings:  # walls up to the ceiling, like the circles' cylinders
        q = np.asarray(ring, float)
        q = np.vstack([q, q[:1]]) if not np.array_equal(q[0], q[-1]) else q
        ax.plot_surface(np.vstack([q[:, 0], q[:, 0]]), np.vstack([q[:, 1], q[:, 1]]),
                        np.vstack([np.zeros(len(q)), np.full(len(q), top)]), color=_ZONE_COLOUR,
                        alpha=0.25, linewidth=0, shade=False, zorder=2)
        ax.plot(q[:, 0], q[:, 1], np.full(len(q), top), color=_ZONE_COLOUR, lw=1, zorder=3)
    if path is not None:
        for k, p in enumerate(_paths_list(path)):
            ax.plot(p[:, 0], p[:, 1], p[:, 2], "-o", color=_PATH_COLOURS[k % len(_PATH_COLOURS)],
                    lw=2.4, ms=3.5, zorder=10, label="path" if k == 0 else None)
    s, e = np.asarray(scenario.start, float), np.asarray(scenario.end, float)
    ax.scatter(*s, marker="^", s=80, c="#2ca02c", edgecolors="k", label="start", zorder=11)
    ax.scatter(*e, marker="*", s=160, c="#ffd700", edgecolors="k", label="goal", zorder=11)
    lo, hi = np.asarray(scenario.lower, float), np.asarray(scenario.upper, float)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(0, top)
    ax.set_box_aspect((1, 1, 0.35))
    ax.view_init(elev=32, azim=-125)
    ax.set_xlabel(f"x, east ({u})")
    ax.set_ylabel(f"y, north ({u})")
    ax.set_zlabel(altitude_label(scenario))
    ax.set_title(title or f"{scenario.name}: 3-D view" + (" (red: no-fly zones)" if len(rr) or rings else ""))
    ax.legend(loc="best", fontsize=8)
    return fig


def plot_front(
    objectives: Any,
    feasible: Any = None,
    knee_index: Any = None,
    ax: Any = None,
    labels: Sequence[str] | None = None,
    title: str | None = None,
    front: Any = None,
    units: str = "km",
) -> Any:
    """Final objectives ``(N, 2)`` or fronts of several runs ``(R, N, 2)``.

    Feasible members are filled markers (one colour per run), infeasible ones small grey
    crosses; with ``front`` (a mask like ``feasible``) only the front's feasible members are
    filled and the other feasible ones are hollow, labelled "dominated". ``knee_index`` (an int
    for ``(N, 2)``, or ``(R,)`` ints, negative = none) marks the knee with a star. ``units``:
    the scenario's, for f2.
    """
    fig, ax = _new_ax(ax, figsize=(7, 5.5))
    F = np.asarray(objectives, float)
    if F.ndim == 2:
        F = F[None]
    R = F.shape[0]
    feas = np.ones(F.shape[:2], bool) if feasible is None else np.asarray(feasible, bool).reshape(F.shape[:2])
    on = feas if front is None else np.asarray(front, bool).reshape(F.shape[:2]) & feas
    knees = None if knee_index is None else np.asarray(knee_index).reshape(-1)
    cmap = plt.get_cmap("viridis")
    shown = set()

    def once(label):
        if label in shown:
            return None
        shown.add(label)
        return label

    for r in range(R):
        colour = _PATH_COLOURS[1] if R == 1 else cmap(r / max(R - 1, 1))
        lab = labels[r] if labels is not None and r < len(labels) else (
            ("front" if front is not None else "feasible") if R == 1 else (f"run {r}" if R <= 8 else None))
        f, m = F[r], on[r]
        if np.any(m):
            ax.scatter(f[m, 0], f[m, 1], s=22, color=colour, alpha=0.8, edgecolors="none", label=lab)
        dominated = feas[r] & ~m
        if np.any(dominated):
            ax.scatter(f[dominated, 0], f[dominated, 1], s=14, facecolors="none", edgecolors="0.55",
                       linewidths=0.7, label=once("dominated (feasible)"))
        if np.any(~feas[r]):
            ax.scatter(f[~feas[r], 0], f[~feas[r], 1], s=12, marker="x", color="0.6", alpha=0.6,
                       label=once("infeasible"))
        if knees is not None and r < len(knees) and knees[r] >= 0:
            k = int(knees[r])
            ax.scatter(F[r, k, 0], F[r, k, 1], marker="*", s=260, color="#ffd700", edgecolors="k",
                       zorder=6, label="knee" if r == 0 else None)
    ax.set_xlabel("f1: path length / straight distance")
    ax.set_ylabel(f"f2: mean clearance above terrain ({units})")
    ax.set_title(title or ("Pareto front" if R == 1 else f"final fronts of {R} runs"))
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="upper right")
    return fig


_KEY_LABELS = {
    "hv": "hypervolume (PlatEMO normalisation)",
    "feasible_ratio": "feasible share of the population",
    "epsilon": "epsilon (constraint relaxation)",
    "cv_min": "minimum CV",
    "cv_mean": "mean CV",
}


def _mark_first_feasible(axes: list, first_feasible: Sequence[int | None]) -> None:
    """A tick on every panel's top edge at each run's first feasible generation, and a
    dashed line at their median (runs that never held a feasible member are left out)."""
    gens = np.asarray([g for g in first_feasible if g is not None], float)
    if gens.size == 0:
        axes[0].text(0.99, 0.97, "no run held a feasible member", transform=axes[0].transAxes,
                     ha="right", va="top", fontsize=8, color="#b03a2e")
        return
    med = float(np.median(gens))
    for i, a in enumerate(axes):
        a.axvline(med, color="#b03a2e", ls="--", lw=1.2,
                  label=f"first feasible, median (gen {med:g})" if i == 0 else None)
        a.plot(gens, np.ones_like(gens), "v", color="#b03a2e", ms=5, clip_on=False,
               transform=a.get_xaxis_transform(), label="first feasible, per run" if i == 0 else None)


def plot_convergence(
    history: dict,
    keys: Sequence[str] = ("hv", "feasible_ratio", "epsilon"),
    ax: Any = None,
    title: str | None = None,
    first_feasible: Sequence[int | None] | None = None,
) -> Any:
    """Median and inter-quartile band over runs, per generation, of each ``history[key]``
    (``(runs, gens)`` or ``(gens,)``; extra trailing axes are averaged). Keys absent from
    ``history`` are skipped. If ``history["push"]`` (``(runs, gens)`` bool, the PPS push
    stage) is present, the generations where most runs are still pushing are shaded.
    ``first_feasible`` (per run, the first generation that held a feasible member, ``None``
    for never; :func:`uavjax.analysis.first_feasible`) is marked on every panel.

    One panel per key; ``ax`` (a single axes or a sequence of them) is used only when it
    matches the number of panels.
    """
    keys = [k for k in keys if k in history]
    if not keys:
        raise ValueError(f"none of the keys are in history (has {sorted(history)})")
    fig, axes = _panels(ax, len(keys))
    push = _push_generations(history)
    for a, k in zip(axes, keys, strict=True):
        v = np.asarray(history[k], float)
        if v.ndim == 1:
            v = v[None]
        _convergence_panel(a, k, v.reshape(v.shape[0], v.shape[1], -1).mean(-1), push)
        if a is axes[0] or v.shape[0] == 1:
            a.legend(fontsize=8, loc="best")
    if first_feasible is not None:
        _mark_first_feasible(axes, first_feasible)
    axes[0].legend(fontsize=8, loc="best")
    axes[-1].set_xlabel("generation")
    n_runs = np.asarray(history[keys[0]]).shape[0] if np.asarray(history[keys[0]]).ndim > 1 else 1
    axes[0].set_title(title or f"convergence over {n_runs} run{'s' if n_runs != 1 else ''}")
    return fig


def _panels(ax: Any, n: int) -> tuple[Any, list]:
    """The figure and ``n`` stacked axes sharing x: ``ax`` (one axes or a sequence) when
    given, which must hold ``n`` axes, else a new figure."""
    if ax is not None:
        axes = list(np.atleast_1d(ax))
        if len(axes) != n:
            raise ValueError(f"ax gives {len(axes)} axes for {n} panels")
        return axes[0].figure, axes
    fig, axs = plt.subplots(n, 1, figsize=(8, 2.6 * n + 0.6), sharex=True,
                            layout="constrained", squeeze=False)
    return fig, list(axs[:, 0])


def _push_generations(history: dict) -> np.ndarray | None:
    """Per generation, whether most runs are in the PPS push stage (``None`` without a
    ``push`` record)."""
    if "push" not in history:
        return None
    pa = np.asarray(history["push"], float)
    return (pa.reshape(-1, pa.shape[-1]) if pa.ndim > 1 else pa[None]).mean(0) > 0.5


def _convergence_panel(a: Any, key: str, v: np.ndarray, push: np.ndarray | None) -> None:
    """One panel: the median over runs of ``v`` ``(runs, gens)`` per generation, its
    inter-quartile band, and the push-stage generations shaded."""
    g = np.arange(1, v.shape[1] + 1)
    q1, med, q3 = np.nanpercentile(v, [25, 50, 75], axis=0)
    if push is not None and np.any(push):
        # Contiguous runs of push generations as shaded spans.
        edges = np.flatnonzero(np.diff(np.r_[0, push[: len(g)].astype(int), 0]))
        for i, (b, e) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
            a.axvspan(b + 0.5, e + 0.5, color="#aed6f1", alpha=0.45, lw=0,
                      label="push stage" if i == 0 else None)
    a.fill_between(g, q1, q3, color="#1f77b4", alpha=0.25, lw=0,
                   label="inter-quartile range" if v.shape[0] > 1 else None)
    a.plot(g, med, color="#1f4e9c", lw=1.8, label="median" if v.shape[0] > 1 else key)
    a.set_ylabel(_KEY_LABELS.get(key, key), fontsize=9)
    a.grid(alpha=0.3)


def save(fig: Any, path: str | os.PathLike, dpi: int = 120) -> str:
    """Write ``fig`` to ``path`` atomically (temporary file + ``os.replace``) and close it.

    The format follows the file's extension (PNG by default). Returns the path.
    """
    import io

    from uavjax.provenance import atomic_write_bytes

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lstrip(".").lower() or "png"
    buf = io.BytesIO()
    try:
        fig.savefig(buf, dpi=dpi, format=ext)
    finally:
        plt.close(fig)
    return atomic_write_bytes(path, buf.getvalue())
