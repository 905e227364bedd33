"""An interactive 3-D view of a planned mission as one self-contained HTML file (plotly).

:func:`write_html` draws the terrain surface, the no-fly zones (circles as cylinders,
polygons as extruded walls), the chosen path, the front of the run it came from (f1 against
f2, the chosen member marked) and the chosen path's clearance profile (height above the
ground along the horizontal arc length, with ``h_min``). The plotly library is embedded in the
file, so it opens offline in any browser; nothing is fetched.

The page records its own health for readers that cannot see it (tests, a headless browser):
any script error or ``console.error`` sets ``data-uavjax-errors`` on ``<body>`` (and shows a
red line at the top), a drawn figure sets ``data-uavjax-drawn="1"``, and each redraw logs
``uavjax-status drawn=<0|1> errors=<count>`` to the console.
"""

from __future__ import annotations

import os
from html import escape as html_escape
from typing import Any

import numpy as np

from uavjax.geo import require
from uavjax.plot import altitude_label, profile, terrain_grid

__all__ = ["figure", "write_html"]

_ZONE = "#d62728"
_HEALTH = """<script>
window.__uavjaxErrors = [];
function __uavjaxError(msg) {
  window.__uavjaxErrors.push(String(msg));
  var b = document.body;
  if (b) { b.setAttribute('data-uavjax-errors', window.__uavjaxErrors.join(' | ')); }
}
window.addEventListener('error', function (e) { __uavjaxError(e.message || e); });
var __uavjaxConsoleError = console.error;
console.error = function () {
  __uavjaxError(Array.prototype.join.call(arguments, ' '));
  __uavjaxConsoleError.apply(console, arguments);
};
window.addEventListener('unhandledrejection', function (e) { __uavjaxError(e.reason); });
</script>"""
_DRAWN = """
var gd = document.getElementById('{plot_id}');
function __uavjaxDone() {
  var drawn = gd && gd.querySelector('.main-svg') ? '1' : '0';
  document.body.setAttribute('data-uavjax-drawn', drawn);
  console.log('uavjax-status drawn=' + drawn + ' errors=' + window.__uavjaxErrors.length);
  if (window.__uavjaxErrors.length) {
    document.body.setAttribute('data-uavjax-errors', window.__uavjaxErrors.join(' | '));
    var p = document.createElement('p');
    p.style.color = 'red';
    p.textContent = 'errors: ' + window.__uavjaxErrors.join(' | ');
    document.body.insertBefore(p, document.body.firstChild);
  }
}
if (gd && gd.on) { gd.on('plotly_afterplot', __uavjaxDone); }
setTimeout(__uavjaxDone, 0);
"""


def _cylinder(go: Any, cx: float, cy: float, r: float, z0: float, z1: float, name: str) -> Any:
    t = np.linspace(0, 2 * np.pi, 49)
    zz = np.array([z0, z1])
    return go.Surface(x=cx + r * np.cos(t)[None, :] * np.ones((2, 1)),
                      y=cy + r * np.sin(t)[None, :] * np.ones((2, 1)),
                      z=zz[:, None] * np.ones((1, t.size)), showscale=False, opacity=0.35,
                      colorscale=[[0, _ZONE], [1, _ZONE]], name=name, hoverinfo="name",
                      showlegend=False)


def _prism(go: Any, ring: np.ndarray, z0: float, z1: float, name: str) -> Any:
    """The walls of a polygon extruded from ``z0`` to ``z1`` as one triangle mesh."""
    n = len(ring)
    x = np.r_[ring[:, 0], ring[:, 0]]
    y = np.r_[ring[:, 1], ring[:, 1]]
    z = np.r_[np.full(n, z0), np.full(n, z1)]
    k = np.arange(n)
    k1 = (k + 1) % n
    i = np.r_[k, k1]
    j = np.r_[k1, k1 + n]
    m = np.r_[k + n, k + n]
    return go.Mesh3d(x=x, y=y, z=z, i=i, j=j, k=m, color=_ZONE, opacity=0.35, name=name,
                     hoverinfo="name", flatshading=True)


def _zones(go: Any, scenario: Any, z0: float, z1: float) -> list:
    from uavjax.export import _polygons

    out = []
    for i, ((cx, cy), r) in enumerate(zip(np.asarray(scenario.zones_xy, float),
                                          np.asarray(scenario.zones_r, float), strict=True)):
        out.append(_cylinder(go, cx, cy, r, z0, z1, f"no-fly zone {i}"))
    for i, ring in enumerate(_polygons(scenario)):
        out.append(_prism(go, ring, z0, z1, f"no-fly polygon {i}"))
        closed = np.concatenate([ring, ring[:1]])
        out.append(go.Scatter3d(x=closed[:, 0], y=closed[:, 1], z=np.full(len(closed), z1),
                                mode="lines", line={"color": _ZONE, "width": 3},
                                showlegend=False, hoverinfo="skip"))
    return out


def _not_certified(scenario: Any, path: np.ndarray) -> list[str]:
    """Why ``path`` fails :func:`uavjax.problem.certify` (its first reasons), or ``[]``."""
    from uavjax.problem import certify  # the user's side sits above the model

    cert = certify(np.asarray(path, np.float32), scenario)
    if bool(np.all(cert.certified)):
        return []
    return cert.reasons()[:3] or ["certify rejects it"]


def _cut_line(text: str, n: int = 110) -> str:
    """One title line: plotly does not wrap titles, so a long reason ran off the page."""
    return text if len(text) <= n else text[: n - 3] + "..."


def figure(scenario: Any, path: Any, objectives: Any = None, chosen: int | None = None,
           title: str | None = None, n: int = 120) -> Any:
    """The plotly figure: 3-D scene on the left; front and clearance profile on the right.

    Args:
      scenario: the scenario the path was planned in.
      path: the chosen path ``(N_w, 3)``.
      objectives: the front's objectives ``(K, 2)`` (f1, f2), or ``None``.
      chosen: index of the chosen path in ``objectives``.
    """
    go = require("plotly.graph_objects", "--html (the interactive view)")
    subplots = require("plotly.subplots", "--html (the interactive view)")
    u = getattr(scenario, "units", "km")
    p = np.asarray(path, float)
    fig = subplots.make_subplots(
        rows=2, cols=2, column_widths=[0.62, 0.38], horizontal_spacing=0.06,
        specs=[[{"type": "scene", "rowspan": 2}, {"type": "xy"}], [None, {"type": "xy"}]],
        subplot_titles=("", "front of the run (f1 length ratio, f2 mean clearance)",
                        f"clearance along the path ({u})"),
    )
    X, Y, Z = terrain_grid(scenario, n)
    fig.add_trace(go.Surface(x=X, y=Y, z=Z, colorscale="Earth", showscale=False, name="terrain",
                             hoverinfo="x+y+z", contours={"z": {"show": False}}), row=1, col=1)
    z0, z1 = float(Z.min()), float(np.asarray(scenario.upper, float)[2])
    for tr in _zones(go, scenario, z0, max(z1, float(p[:, 2].max()))):
        fig.add_trace(tr, row=1, col=1)
    fig.add_trace(go.Scatter3d(x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines+markers",
                               line={"color": "black", "width": 6}, marker={"size": 3},
                               name="chosen path"), row=1, col=1)
    if objectives is not None and len(objectives):
        f = np.asarray(objectives, float)
        fig.add_trace(go.Scatter(x=f[:, 0], y=f[:, 1], mode="markers", name="front",
                                 marker={"color": "#1f77b4", "size": 7}), row=1, col=2)
        if chosen is not None:
            fig.add_trace(go.Scatter(x=[f[chosen, 0]], y=[f[chosen, 1]], mode="markers",
                                     name="chosen", marker={"color": "black", "size": 13,
                                                            "symbol": "star"}), row=1, col=2)
    prof = profile(scenario, p)
    fig.add_trace(go.Scatter(x=prof["s"], y=prof["clearance"], mode="lines", name="clearance",
                             line={"color": "black"}), row=2, col=2)
    h_min = float(np.asarray(scenario.h_min))
    fig.add_hline(y=h_min, line={"color": _ZONE, "dash": "dash"}, row=2, col=2,
                  annotation_text=f"h_min = {h_min:g} {u}")
    span = np.asarray(scenario.upper, float)[:2] - np.asarray(scenario.lower, float)[:2]
    title = title or f"{getattr(scenario, 'name', 'mission')}: planned path"
    reasons = _not_certified(scenario, p)
    if reasons:  # a --force'd path: the page says so first, as every exported file does
        lines = "".join(f"<br>{html_escape(_cut_line(r))}" for r in reasons)
        title = f"<span style='color:{_ZONE}'><b>NOT CERTIFIED</b>{lines}</span><br>{title}"
    fig.update_layout(
        title=title,
        height=820, autosize=True, margin={"l": 10, "r": 10, "t": 60 + 22 * (len(reasons) + 1 if reasons else 0),
                                           "b": 40},
        scene={"xaxis_title": f"x east ({u})", "yaxis_title": f"y north ({u})",
               "zaxis_title": altitude_label(scenario), "aspectmode": "manual",
               "aspectratio": {"x": 1.0, "y": float(span[1] / span[0]), "z": 0.35}},
        legend={"x": 0.0, "y": 1.0},
    )
    fig.update_xaxes(title_text="f1", row=1, col=2)
    fig.update_yaxes(title_text=f"f2 ({u})", row=1, col=2)
    fig.update_xaxes(title_text=f"horizontal arc length ({u})", row=2, col=2)
    return fig


def write_html(filename: str | os.PathLike, scenario: Any, path: Any, objectives: Any = None,
               chosen: int | None = None, title: str | None = None) -> str:
    """Write :func:`figure` to ``filename`` as one self-contained HTML file (plotly.js
    embedded), atomically. Returns the file name."""
    from uavjax.export import _atomic_write

    fig = figure(scenario, path, objectives, chosen, title)
    plot_id = "uavjax-view"
    html = fig.to_html(include_plotlyjs=True, full_html=True, div_id=plot_id,
                       post_script=_DRAWN.replace("{plot_id}", plot_id),
                       config={"displaylogo": False})
    html = html.replace("<head>", "<head><meta charset=\"utf-8\">" + _HEALTH, 1)
    _atomic_write(filename, html)
    return os.fspath(filename)
