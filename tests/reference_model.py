"""A deliberately slow, loop-based float64 transcription of the model in docs/paper-notes.md.

Written from the notes, not from uavjax.problem: plain Python loops over segments, samples,
zones and peaks, scalar `math` functions, no vectorisation, so that a bug in the kernel's
broadcasting or masking does not repeat here.

`evaluate_one(path, sc)` returns (f (2,), g (5,), c3 (S,), c5 (S,), near_tie) where near_tie
says a sample or distance lies within `tie` (relative) of a threshold: there the per-segment
mean over violating entries jumps (a violation of 1e-9 joins the count), and float32 and
float64 may legitimately disagree.
"""

from __future__ import annotations

import math

import numpy as np


def peaks(terrain) -> list[tuple[float, ...]]:
    """The peaks as plain Python tuples (h, o1, o2, L1, L2)."""
    cols = [np.asarray(a, dtype=np.float64).tolist() for a in terrain]
    return list(zip(*cols, strict=True))


def terrain_height(x: float, y: float, pk) -> float:
    """Formulas 2-4: map = max(h1, h2), analytic terrain only (`pk` from `peaks`)."""
    med = math.sqrt(((x / 16.0) ** 2 + (y / 36.0) ** 2) / 5.0)
    h1 = (math.sin(y / 180.0 + 1.5 * math.pi) + 0.1 * math.sin(x / 16.0)
          + 0.9 * math.cos(0.3 * med) + 0.01 * math.sin(0.01 * med) + 0.3 * math.cos(y / 36.0))
    h2 = 0.0
    for hk, o1, o2, L1, L2 in pk:
        h2 += hk * math.exp(-((x - o1) ** 2) / L1 - ((y - o2) ** 2) / L2)
    return max(h1, h2)


def grid_height(x: float, y: float, gx, gy, gz) -> float:
    """Bilinear interpolation, clamped to the edge, by a linear scan for the cell."""
    gx, gy, gz = np.asarray(gx, float), np.asarray(gy, float), np.asarray(gz, float)
    x = min(max(x, gx[0]), gx[-1])
    y = min(max(y, gy[0]), gy[-1])
    i = 0
    while i < len(gx) - 2 and gx[i + 1] <= x:
        i += 1
    j = 0
    while j < len(gy) - 2 and gy[j + 1] <= y:
        j += 1
    u = (x - gx[i]) / (gx[i + 1] - gx[i])
    v = (y - gy[j]) / (gy[j + 1] - gy[j])
    return ((1 - u) * (1 - v) * gz[j, i] + u * (1 - v) * gz[j, i + 1]
            + (1 - u) * v * gz[j + 1, i] + u * v * gz[j + 1, i + 1])


def _closest_ts(a, dx, dy, o1, o2, L1, L2):
    """Candidates for the smallest q(t) on t in [0, 1]: the ends and the stationary point."""
    qa = dx * dx / L1 + dy * dy / L2
    ts = [0.0, 1.0]
    if qa > 0:
        qb = 2.0 * ((a[0] - o1) * dx / L1 + (a[1] - o2) * dy / L2)
        ts.append(min(1.0, max(0.0, -qb / (2.0 * qa))))
    return ts


def evaluate_one(path, sc, literal_g3: bool | None = None, tie: float = 1e-4):
    path = np.asarray(path, dtype=np.float64)
    literal = sc.literal_g3 if literal_g3 is None else literal_g3
    safe = sc.constraint_model == "safe"
    nw = path.shape[0]
    h_min = float(sc.h_min)
    th_max = float(sc.theta_max)
    al_max = float(sc.alpha_max)
    l_min, l_max = float(sc.l_min), float(sc.l_max)
    zones = [(float(c[0]), float(c[1]), float(r)) for c, r in zip(np.asarray(sc.zones_xy), np.asarray(sc.zones_r), strict=True)]
    near_tie = False
    if hasattr(sc.terrain, "L1"):
        pk = peaks(sc.terrain)

        def ground(x, y):
            return terrain_height(x, y, pk)
    else:
        gx, gy, gz = (np.asarray(a, np.float64) for a in sc.terrain)

        def ground(x, y):
            return grid_height(x, y, gx, gy, gz)

    def seg(j):  # segment j = 1..nw-1 from waypoint j-1 to j
        return path[j - 1], path[j]

    def margin(j, n):
        """Safe model: how far the clearance may dip between the n+1 samples of segment j
        (downward curvature bound times D^2 / (8 n^2) on peaks, slope bound D / (2 n) on a
        grid), recomputed here by loops."""
        a, b = seg(j)
        dx, dy = b[0] - a[0], b[1] - a[1]
        D2 = dx * dx + dy * dy
        if hasattr(sc.terrain, "L1"):
            kappa = 0.0
            for hk, o1, o2, L1, L2 in pk:
                w = 2.0 * abs(hk) * max(1.0 / L1, 1.0 / L2)
                if hk > 0:  # smallest normalised distance to the centre on the segment
                    qmin = min(((a[0] + t * dx - o1) ** 2 / L1 + (a[1] + t * dy - o2) ** 2 / L2)
                               for t in _closest_ts(a, dx, dy, o1, o2, L1, L2))
                    w *= math.exp(-qmin)
                kappa += w
            return 1.001 * max(kappa, 7.2e-4) * D2 / (8.0 * n * n)
        G = 0.0
        for r in range(len(gy) - 1):
            for c in range(len(gx) - 1):
                sx = max(abs(gz[r, c + 1] - gz[r, c]), abs(gz[r + 1, c + 1] - gz[r + 1, c])) / (gx[c + 1] - gx[c])
                sy = max(abs(gz[r + 1, c] - gz[r, c]), abs(gz[r + 1, c + 1] - gz[r, c + 1])) / (gy[r + 1] - gy[r])
                G = max(G, math.hypot(sx, sy))
        return 1.001 * G * math.sqrt(D2) / (2.0 * n)

    # f1
    total = 0.0
    lengths = []
    for j in range(1, nw):
        a, b = seg(j)
        dj = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2)
        lengths.append(dj)
        total += dj
    s, e = path[0], path[-1]
    f1 = total / math.sqrt((e[0] - s[0]) ** 2 + (e[1] - s[1]) ** 2 + (e[2] - s[2]) ** 2)

    # g1: turns at interior waypoints
    g1 = 0.0
    for j in range(1, nw - 1):
        ux, uy = path[j][0] - path[j - 1][0], path[j][1] - path[j - 1][1]
        wx, wy = path[j + 1][0] - path[j][0], path[j + 1][1] - path[j][1]
        nu, nv = math.hypot(ux, uy), math.hypot(wx, wy)
        if nu == 0 or nv == 0:
            continue  # undefined turn: counted as none
        c = max(-1.0, min(1.0, (ux * wx + uy * wy) / (nu * nv)))
        theta = math.acos(c)
        if theta >= th_max:
            g1 += (math.cos(th_max) - math.cos(theta)) / (math.cos(th_max) - math.cos(math.pi))

    # g2: climb per segment, alpha = arctan(|dz| / |dxy|)
    g2 = 0.0
    for j in range(1, nw):
        a, b = seg(j)
        dxy = math.hypot(b[0] - a[0], b[1] - a[1])
        dz = abs(b[2] - a[2])
        if dxy == 0 and dz == 0:
            continue
        alpha = math.atan2(dz, dxy)
        if alpha > al_max:
            g2 += 1.0 if dxy == 0 else 1.0 - math.tan(al_max) / math.tan(alpha)

    # g4
    g4 = 0.0
    for dj in lengths:
        if dj < l_min:
            g4 += 1.0 - dj / l_min
        if safe and dj > l_max:
            g4 += dj / l_max - 1.0

    # samples, f2, g3 and (paper) g5
    nm = sc.n_samples_safe if safe else sc.n_samples
    clear_sum = 0.0
    weighted = 0.0
    c3 = []
    c5 = []
    for j in range(1, nw):
        a, b = seg(j)
        seg_clear = 0.0
        v3, n3 = 0.0, 0
        v5, n5 = 0.0, 0
        mj = margin(j, nm) if safe else 0.0
        for m in range(0 if safe else 1, nm + 1):
            t = m / nm
            px = a[0] + t * (b[0] - a[0])
            py = a[1] + t * (b[1] - a[1])
            pz = a[2] + t * (b[2] - a[2])
            h = ground(px, py)
            if m > 0:
                seg_clear += max(pz - h, 0.0)
            req = 0.0 if (safe and j == 1 and m < nm) else h_min
            if safe:  # the between-sample margin and the float32 allowance
                req += mj + 1e-5 * max(1.0, abs(h) + h_min)
            if abs(pz - h - req) < tie * (1 + abs(h)):
                near_tie = True
            den = h + req
            if literal:
                if not (pz - h < req):
                    v3 += 1.0 - pz / den
                    n3 += 1
            else:
                if pz - h < req:
                    v3 += 1.0 - pz / den
                    n3 += 1
            if not safe:
                for (tx, ty, r) in zones:
                    pt = math.sqrt((px - tx) ** 2 + (py - ty) ** 2)
                    if abs(pt - r) < tie * r:
                        near_tie = True
                    if pt < r:
                        v5 += 1.0 - pt / r
                        n5 += 1
        clear_sum += seg_clear
        weighted += lengths[j - 1] * seg_clear / nm
        c3.append(v3 / n3 if n3 else 0.0)
        if safe:
            box = max(abs(float(v)) for v in list(np.asarray(sc.lower)[:2]) + list(np.asarray(sc.upper)[:2]))
            for (tx, ty, r) in zones:
                if r <= 0:
                    continue
                r = r + 1e-5 * max(1.0, box)
                # closest approach of the horizontal segment to the centre
                dx, dy = b[0] - a[0], b[1] - a[1]
                L2 = dx * dx + dy * dy
                t = 0.0 if L2 == 0 else max(0.0, min(1.0, ((tx - a[0]) * dx + (ty - a[1]) * dy) / L2))
                cx, cy = a[0] + t * dx, a[1] + t * dy
                dmin = math.hypot(tx - cx, ty - cy)
                if abs(dmin - r) < tie * r:
                    near_tie = True
                if dmin < r:
                    v5 += 1.0 - dmin / r
                    n5 += 1
        c5.append(v5 / n5 if n5 else 0.0)
    if safe:
        f2 = weighted / total
    else:
        f2 = clear_sum / ((nw - 1) * nm)
    g3 = max(sum(c3), 0.0)
    c3 = [max(c, 0.0) for c in c3]
    g5 = sum(c5)
    return (np.array([f1, f2]), np.array([g1, g2, g3, g4, g5]), np.array(c3), np.array(c5),
            near_tie)
