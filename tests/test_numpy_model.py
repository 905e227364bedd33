"""scripts/numpy_model.py (the NumPy model behind the pymoo benchmark) equals the JAX kernel
uavjax.problem.evaluate, paper model, on random and structured paths of scenario 3."""

from __future__ import annotations

import os
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), os.pardir, "scripts"))
import numpy_model as nm  # noqa: E402
from reference_model import evaluate_one  # noqa: E402

from uavjax import paths, problem, scenarios  # noqa: E402

_ev = jax.jit(problem.evaluate)


@pytest.fixture(scope="module")
def case():
    """Scenario 3, 600 paths: uniform in the box, the straight line with
    large and small noise (crossing zones and peaks, near their edges), paths with repeated waypoints (zero
    segments, undefined turns) and vertical segments."""
    sc = scenarios.get("scenario3")
    rng = np.random.default_rng(1)
    lo, hi = (np.asarray(b) for b in paths.bounds(sc))
    uniform = lo + rng.random((200, lo.size)) * (hi - lo)
    line = np.linspace(np.asarray(sc.start), np.asarray(sc.end), sc.n_waypoints)[1:-1].reshape(-1)
    def around_line(k, scale):
        noise = rng.normal(0, 1, (k, lo.size)) * np.tile(scale, 18)
        return np.clip(line + noise, lo, hi)

    noisy = around_line(150, [15.0, 15.0, 1.0])
    smooth = around_line(150, [2.0, 2.0, 0.3])
    degen = around_line(100, [2.0, 2.0, 0.3]).reshape(100, 18, 3)
    degen[:50, 5] = degen[:50, 4]  # coincident waypoints: a zero-length segment
    degen[50:, 7, :2] = degen[50:, 6, :2]  # a vertical segment
    x = np.concatenate([uniform, noisy, smooth, degen.reshape(100, -1)]).astype(np.float32)
    return sc, np.asarray(paths.to_path(x, sc))


def _jax(p, sc):
    e = _ev(p, sc)
    return (np.asarray(e.objectives), np.asarray(e.constraints), np.asarray(e.segment_terrain),
            np.asarray(e.segment_nofly))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_numpy_model_equals_kernel(case, dtype):
    sc, p = case
    sd = nm.scenario_data(sc, dtype)
    ref = _jax(p, sc)
    got = nm.evaluate(p, sd)
    # Near a threshold a sample may count in one and not the other (the per-segment mean
    # then jumps). Which paths are near one is decided by the loop model of
    # tests/reference_model.py, not by the NumPy model under test: every path where the two
    # disagree must be one it flags, and there must be few.
    close = np.ones(len(p), bool)
    for a, b in zip(got, ref, strict=True):
        assert a.dtype == dtype
        ok = np.isclose(a, b, rtol=2e-4, atol=2e-5)
        close &= ok.reshape(len(p), -1).all(axis=1)
    apart = np.flatnonzero(~close)
    assert len(apart) <= 10, apart
    for i in apart:
        assert evaluate_one(p[i], sc, tie=1e-4)[4], f"path {i} disagrees away from any threshold"
    keep = close
    # The cases do exercise every term (else agreement would be vacuous).
    g = ref[1][keep]
    assert (g > 0).mean(axis=0).min() > 0.05, (g > 0).mean(axis=0)
    assert (g == 0).mean(axis=0)[[0, 1, 3]].min() > 0.05  # and satisfied terms too


def test_pymoo_problem_matches(case):
    sc, p = case
    prob = nm.PathProblem(sc)
    x = np.asarray(paths.to_decisions(p[:50]))
    out = prob.evaluate(x, return_values_of=["F", "G"])
    f, g, _, _ = nm.evaluate(p[:50], nm.scenario_data(sc))
    np.testing.assert_array_equal(out[0], f)
    np.testing.assert_array_equal(out[1], g)
    assert prob.n_var == 54 and prob.n_ieq_constr == 5
    np.testing.assert_array_equal(prob.xl, np.tile(np.asarray(sc.lower), 18))
    np.testing.assert_array_equal(prob.xu, np.tile(np.asarray(sc.upper), 18))


def test_rejects_other_models():
    with pytest.raises(ValueError, match="paper"):
        nm.scenario_data(scenarios.get("scenario3", "safe"))
