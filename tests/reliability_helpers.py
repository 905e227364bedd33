"""Shared pieces of the command-line tests: running the CLI (in this process, or as a user's
subprocess), the one-line error contract, scenario files made to measure, and a NumPy
reference of the front, the knee and the median-HV run that does not use the package."""

from __future__ import annotations

import contextlib
import hashlib
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from uavjax import run as cli_run


def cli(*args, timeout=300, cwd=None, env=None):
    """The CLI as a user runs it: ``python -m uavjax.run ARGS`` in a subprocess (``env``: extra
    environment variables)."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
    return subprocess.run([sys.executable, "-m", "uavjax.run", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env, cwd=cwd)


def main(*args):
    """The CLI in this process (no interpreter start, compiled sweeps reused): ``(rc, out, err)``.
    An exception escaping ``main`` is a traceback a user would see: it fails the test."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = cli_run.main([str(a) for a in args])
    return rc, out.getvalue(), err.getvalue()


def assert_one_line(rc, err, *needles, code=2):
    """Exit ``code``, exactly one line on stderr, no traceback, every needle in the line."""
    assert rc == code, (rc, err)
    assert "Traceback" not in err, err
    lines = [s for s in err.splitlines() if s.strip()]
    assert len(lines) == 1, err
    assert len(lines[0]) <= 420, len(lines[0])
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def tree_digest(path) -> dict[str, str]:
    """Every file under ``path`` with the SHA-256 of its bytes (``{}`` if it is missing)."""
    path = Path(path)
    if not path.exists():
        return {}
    return {str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(path.rglob("*")) if p.is_file()}


# A map on which nearly every path is feasible and certified from the first generation:
# the box floor (z >= 3) lies above the highest ground (the paper's h1 stays below 2.31) plus
# h_min, turns up to 179.99 degrees, climbs up to 89, legs 0..500 km (the box's diagonal is
# 424). Runs on it end with certified fronts in two generations.
EASY = """\
name = "easy"
[origin]
lat = 36.0
lon = -84.0
[path]
start = [1.0, 1.0, 3.0]
end = [300.0, 300.0, 3.5]
n_waypoints = {n_waypoints}
n_samples_safe = 20
[bounds]
lower = [0.0, 0.0, 3.0]
upper = [300.0, 300.0, 4.0]
[limits]
h_min = 0.5
theta_max_deg = 179.99
alpha_max_deg = 89.0
l_min = 0.001
l_max = {l_max}
[terrain]
type = "peaks"
peaks = [ {{ h = 0.1, o1 = 290.0, o2 = 10.0, L1 = 50.0, L2 = 50.0 }} ]
"""

# The same map with a wall of ground 5 km high (above the ceiling, 4 km) across the whole box
# at x = 150: no path can clear it, so none is certified. The paper model with one terrain
# sample per segment (its end) sees the wall only where a waypoint stands on it, so it calls
# most paths feasible: the case of a feasible front with no certified member.
RIDGE = EASY.replace('peaks = [ {{ h = 0.1, o1 = 290.0, o2 = 10.0, L1 = 50.0, L2 = 50.0 }} ]',
                     'peaks = [ {{ h = 5.0, o1 = 150.0, o2 = 150.0, L1 = 0.5, L2 = 1.0e8 }} ]').replace(
    "n_samples_safe = 20", "n_samples_safe = 20\nn_samples = 1")


def easy(**fmt) -> str:
    """:data:`EASY` with its placeholders filled (``n_waypoints`` 8, ``l_max`` 500)."""
    return EASY.format(**{"n_waypoints": 8, "l_max": 500.0, **fmt})


def ridge(**fmt) -> str:
    return RIDGE.format(**{"n_waypoints": 8, "l_max": 500.0, **fmt})


def wall(**fmt) -> str:
    """:data:`RIDGE` made 30 km wide: every model sees it, no path is feasible."""
    return ridge(**fmt).replace("L1 = 0.5", "L1 = 200.0")


def write_scenario(folder, text: str | bytes | None = None, name: str = "easy.toml") -> Path:
    p = Path(folder) / name
    text = easy() if text is None else text
    (p.write_bytes if isinstance(text, bytes) else p.write_text)(text)
    return p


# ------------------------------------------------------------------ NumPy reference analysis

def nondominated_feasible(f: np.ndarray, cv: np.ndarray) -> np.ndarray:
    """Mask of the feasible members that no other feasible member dominates (brute force)."""
    feas = cv <= 0
    n = f.shape[0]
    mask = np.zeros(n, bool)
    for i in range(n):
        if not feas[i]:
            continue
        dominated = any(feas[j] and np.all(f[j] <= f[i]) and np.any(f[j] < f[i])
                        for j in range(n) if j != i)
        mask[i] = not dominated
    return mask


def knee_index(f: np.ndarray, mask: np.ndarray) -> int:
    """Formula 21 by a loop: the member of ``mask`` with the least sum of range-normalised
    objectives (an objective of zero range adds 0); ties to the lowest index."""
    idx = np.flatnonzero(mask)
    lo = f[idx].min(axis=0)
    hi = f[idx].max(axis=0)
    best, best_s = -1, math.inf
    for i in idx:
        s = sum((f[i, m] - lo[m]) / (hi[m] - lo[m]) if hi[m] > lo[m] else 0.0 for m in range(f.shape[1]))
        if s < best_s:
            best, best_s = int(i), s
    return best


def median_run(hv: np.ndarray) -> int:
    """The run of the lower median HV (a stable sort: the first of equal values)."""
    order = sorted(range(len(hv)), key=lambda i: (hv[i], i))
    return order[(len(hv) - 1) // 2]
