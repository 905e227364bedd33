"""Gradient polish: a kinked feasible path of scenario1 gets shorter and stays feasible and
certified; a result that is not feasible is rejected and the input comes back unchanged."""

from __future__ import annotations

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import clear_altitudes

from uavjax import problem, scenarios
from uavjax.polish import acceptable, polish

STEPS = 200  # one compilation shared by the tests below
_ev = jax.jit(problem.evaluate)  # one program for every check below, not the kernel op by op


def kinked(sc, amp=5.0, extra=0.8, low=False):
    """A zigzag of amplitude ``amp`` across the start-end diagonal (turns of ~49 deg, under
    the 60 deg limit), each waypoint ``extra`` above the highest ground of its segments, the
    first 1.5 higher still; ``low=True`` flies at 0.6 instead, through the mountains."""
    n = sc.n_waypoints
    s, e = np.asarray(sc.start, float), np.asarray(sc.end, float)
    t = np.linspace(0, 1, n)
    xy = s[:2] + t[:, None] * (e[:2] - s[:2])
    off = amp * np.where(np.arange(n) % 2 == 0, 1.0, -1.0)
    off[0] = off[-1] = 0.0
    xy = xy + off[:, None] * np.array([-1.0, 1.0]) / np.sqrt(2)
    z = np.full(n, 0.6) if low else clear_altitudes(sc, xy, extra)
    p = np.c_[xy, z]
    p[0], p[-1] = s, e
    return p.astype(np.float32)


@pytest.fixture(scope="module")
def sc1():
    return scenarios.get("scenario1")


def test_acceptance_rule():
    f0 = jnp.array([1.1, 0.9])
    cases = [
        ([1.0, 0.9], 0.0, True),  # shorter, same f2
        ([1.0, 0.8], 0.0, True),  # better on both
        ([1.0, 0.95], 0.0, False),  # f2 worse: a trade-off is not accepted
        ([1.2, 0.5], 0.0, False),  # f1 worse
        ([1.0, 0.8], 1e-3, False),  # infeasible
    ]
    for f, cv, want in cases:
        assert bool(acceptable(jnp.array(f), jnp.float32(cv), f0)) is want, (f, cv)


def test_polish_shortens_kinked_path(sc1):
    p = kinked(sc1)
    ev = _ev(p, sc1)
    assert float(ev.cv) == 0.0 and bool(problem.certify(p, sc1).certified)
    r = polish(p, sc1, steps=STEPS)
    assert r.accepted, r.reason
    assert r.before_cv == 0.0 and r.after_cv == 0.0
    f0, f1 = r.before_objectives, r.after_objectives
    np.testing.assert_allclose(f0, np.asarray(ev.objectives), rtol=1e-6)
    assert f1[0] < f0[0] - 0.05  # the zigzag costs ~9 % in length; most of it goes
    assert f1[1] <= f0[1]
    # The reported objectives are those of the returned path, which is feasible, certified,
    # in the box, with the start and the end where they were.
    ev1 = _ev(r.path, sc1)
    np.testing.assert_allclose(np.asarray(ev1.objectives), f1, rtol=1e-6)
    assert float(ev1.cv) == 0.0 and r.after_certified
    assert bool(problem.certify(r.path, sc1).certified)
    np.testing.assert_array_equal(r.path[0], p[0])
    np.testing.assert_array_equal(r.path[-1], p[-1])
    lo, hi = np.asarray(sc1.lower), np.asarray(sc1.upper)
    assert np.all(r.path[1:-1] >= lo - 1e-5) and np.all(r.path[1:-1] <= hi + 1e-5)


def test_infeasible_result_is_rejected(sc1):
    # Without any penalty Adam only shortens; the low path stays inside the mountains.
    p = kinked(sc1, low=True)
    assert float(_ev(p, sc1).cv) > 0
    r = polish(p, sc1, steps=STEPS, penalty=0.0)
    assert not r.accepted and "rejected" in r.reason
    assert r.after_cv > 0
    np.testing.assert_array_equal(r.path, p)  # the input comes back unchanged
    assert r.after_objectives[0] < r.before_objectives[0]  # the candidate did get shorter


def test_cli_polish_reports_whether_the_path_it_hands_out_is_certified(sc1, capsys):
    # The CLI's record of --polish names the certificate of both paths, and the printed line
    # says which one applies to the path handed out (the polished one, when kept).
    import argparse

    from uavjax import run as cli

    rep = cli._polish(argparse.Namespace(polish=True), sc1, kinked(sc1))
    assert rep["accepted"] and rep["before_certified"] is True and rep["after_certified"] is True
    assert bool(problem.certify(rep["path"], sc1).certified)
    assert capsys.readouterr().out.rstrip().endswith(": kept (certified)")

    # A path that is not certified (inside the mountains) and that polishing cannot repair
    # comes back as it was, and the line says so: the warning is not lost to the "kept" case.
    low = kinked(sc1, low=True)
    assert not bool(problem.certify(low, sc1).certified)
    rep = cli._polish(argparse.Namespace(polish=True), sc1, low)
    out = capsys.readouterr().out.rstrip()
    # cv 3.65 -> 0.71: better, still infeasible, so rejected (measured; the same every run)
    assert not rep["accepted"] and rep["before_certified"] is False, rep
    assert out.endswith("rejected, original path kept (NOT certified)"), out
    np.testing.assert_array_equal(rep["path"], low)
    assert cli._polish(argparse.Namespace(polish=False), sc1, low) is None


@pytest.mark.parametrize("kw, what", [
    (dict(steps=2.5), "steps must be an integer >= 1, got 2.5"),
    (dict(steps=0), "steps must be an integer >= 1, got 0"),
    (dict(lr=float("nan")), "lr must be a finite number > 0, got nan"),
    (dict(penalty=-1.0), "penalty must be a finite number >= 0, got -1.0"),
    (dict(dense_samples=0), "dense_samples must be an integer >= 1, got 0"),
    (dict(path="nan"), "path has NaN or infinite coordinates"),
])
def test_bad_polish_arguments_are_one_line_naming_them(sc1, kw, what):
    # steps=2.5 ran 2 steps; a NaN lr or path came back as certify's message, naming neither.
    path = np.linspace(np.asarray(sc1.start, float), np.asarray(sc1.end, float), sc1.n_waypoints)
    if kw.get("path") == "nan":
        path[3, 1] = np.nan
        kw = {}
    with pytest.raises(ValueError, match=re.escape(what)):
        polish(path, sc1, **kw)
