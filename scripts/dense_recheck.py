"""An independent dense re-check of the paths a run folder reports.

    python scripts/dense_recheck.py RUN_DIR [RUN_DIR ...] [--spacing 0.01]

For each folder written by ``python -m uavjax.run``, rebuilds every run's certified knee
(``populations.npz`` and ``summary.json``) and the chosen path, and checks them at points no
more than ``--spacing`` apart along every segment (both ends included), with its own float64
terrain (Formulas 2-4 or bilinear, written here from the definitions, not taken from the
package's kernels): clearance >= 0 on the launch leg before the first free waypoint and
>= h_min from it on, every zone's closest approach >= its radius, and the limits on turn,
climb and segment length. Prints one line per folder: paths checked, the smallest clearance
margin and zone margin found, and whether every path passed. Exit status 1 if one failed.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np


def _ground(x, y, t):
    if hasattr(t, "L1"):  # analytic: max(h1, sum of peaks)
        m = np.sqrt(((x / 16.0) ** 2 + (y / 36.0) ** 2) / 5.0)
        h1 = (np.sin(y / 180.0 + 1.5 * math.pi) + 0.1 * np.sin(x / 16.0) + 0.9 * np.cos(0.3 * m)
              + 0.01 * np.sin(0.01 * m) + 0.3 * np.cos(y / 36.0))
        h2 = sum(float(h) * np.exp(-((x - float(a)) ** 2) / float(l1) - ((y - float(b)) ** 2) / float(l2))
                 for h, a, b, l1, l2 in zip(*(np.asarray(v, np.float64) for v in t), strict=True))
        return np.maximum(h1, h2)
    gx, gy, gz = (np.asarray(v, np.float64) for v in t)
    xc, yc = np.clip(x, gx[0], gx[-1]), np.clip(y, gy[0], gy[-1])
    i = np.clip(np.searchsorted(gx, xc, side="right") - 1, 0, gx.size - 2)
    j = np.clip(np.searchsorted(gy, yc, side="right") - 1, 0, gy.size - 2)
    u = (xc - gx[i]) / (gx[i + 1] - gx[i])
    v = (yc - gy[j]) / (gy[j + 1] - gy[j])
    return ((1 - u) * (1 - v) * gz[j, i] + u * (1 - v) * gz[j, i + 1]
            + (1 - u) * v * gz[j + 1, i] + u * v * gz[j + 1, i + 1])


def check(path: np.ndarray, sc, spacing: float) -> dict:
    """Dense margins of one path ``(N_w, 3)``."""
    h_min = float(sc.h_min)
    clear, zone = np.inf, np.inf
    zones = [(float(c[0]), float(c[1]), float(r)) for c, r in
             zip(np.asarray(sc.zones_xy), np.asarray(sc.zones_r), strict=True) if r > 0]
    for s in range(path.shape[0] - 1):
        a, b = path[s], path[s + 1]
        n = max(2, int(math.ceil(np.linalg.norm(b[:2] - a[:2]) / spacing)) + 1)
        t = np.linspace(0.0, 1.0, n)[:, None]
        q = a + t * (b - a)
        req = np.where((s == 0) & (t[:, 0] < 1.0), 0.0, h_min)
        clear = min(clear, float((q[:, 2] - _ground(q[:, 0], q[:, 1], sc.terrain) - req).min()))
        for zx, zy, r in zones:
            zone = min(zone, float(np.hypot(q[:, 0] - zx, q[:, 1] - zy).min() - r))
    d = np.diff(path, axis=0)
    hl = np.hypot(d[:, 0], d[:, 1])
    cos = np.sum(d[:-1, :2] * d[1:, :2], axis=1) / np.maximum(hl[:-1] * hl[1:], 1e-300)
    turn = float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())
    climb = float(np.degrees(np.arctan2(np.abs(d[:, 2]), hl)).max())
    seg = np.linalg.norm(d, axis=1)
    ok = (clear >= -1e-5 and zone >= -1e-5 and turn <= math.degrees(float(sc.theta_max)) + 1e-3
          and climb <= math.degrees(float(sc.alpha_max)) + 1e-3
          and seg.min() >= float(sc.l_min) * (1 - 1e-6))
    return {"clearance_margin": clear, "zone_margin": zone, "ok": bool(ok)}


def folder_paths(run: Path):
    """The scenario and the paths a run folder reports: every run's certified knee and the
    chosen path."""
    from uavjax import api
    from uavjax.algorithms.uav import UAVProblem

    summary = json.loads((run / "summary.json").read_text())
    saved = json.loads((run / "settings.json").read_text())  # the scenario's name or file
    pops = np.load(run / "populations.npz")
    scen = api.as_problem(saved["scenario"], summary["constraint_model"]).scenario
    prob = UAVProblem(scen)
    idx = pops["certified_knee_index"] if "certified_knee_index" in pops else pops["knee_index"]
    paths = [np.asarray(prob.to_paths(pops["decisions"][r, k]), np.float64)
             for r, k in enumerate(idx) if k >= 0]
    ch = summary.get("chosen")
    if ch:
        paths.append(np.asarray(prob.to_paths(pops["decisions"][ch["run"], ch["member"]]), np.float64))
    return scen, paths


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--spacing", type=float, default=0.01)
    a = ap.parse_args()
    bad = 0
    for run in a.runs:
        scen, paths = folder_paths(run)
        res = [check(p, scen, a.spacing) for p in paths]
        fails = sum(not r["ok"] for r in res)
        bad += fails
        print(f"{run}: {len(res)} paths at spacing {a.spacing:g}, min clearance margin "
              f"{min(r['clearance_margin'] for r in res):.6g}, min zone margin "
              f"{min(r['zone_margin'] for r in res):.6g}, {len(res) - fails}/{len(res)} pass")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
