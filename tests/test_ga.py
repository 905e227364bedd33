"""The GA template as a composition: survivals and constraint handlers passed in, the problem's
data passed to every call, and one registry table."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uavjax.engine import benchmarks, ga, registry
from uavjax.engine.constraints import DOMINATION, ConstraintHandler
from uavjax.engine.core import Problem
from uavjax.engine.runner import run_algorithm

N = 8


def _reflect(key, pop, ctx):
    """Deterministic offspring (a reflection in the box), so a test can rebuild the pool."""
    return 1.1 - pop.x[::-1] * jnp.where(ctx.push, 1.0, 0.9)


def _smallest_f1(key, pool, infeasible, order_cv, ideal, count, n):
    """A survival of one's own: the ``n`` members first by ``infeasible``, then by f1; its
    state counts the selections made."""
    order = jnp.lexsort((pool.f[:, 0], infeasible))
    return jnp.sort(order[:n]).astype(jnp.int32), count + 1


SMALLEST_F1 = ga.Survival(init=lambda pop_size, n_obj: jnp.int32(0), select=_smallest_f1,
                          record=lambda count: {"selections": count})

#: A handler of one's own: only g1 decides feasibility, the search is always "pushing", and
#: its state counts the generations it was updated in.
ONLY_G1 = ConstraintHandler(
    init=lambda n_obj: jnp.int32(0),
    update=lambda state, pop, ideal=None: state + 1,
    judge=lambda state, pop: (pop.g[:, 0] > 0.0, pop.cv),
    stage=lambda state: (jnp.bool_(True), jnp.float32(0.0)),
    record=lambda state: {"updates": state},
)


def _numpy_generation(prob, x, push, infeasible_of):
    """The pool of one generation of the template with :func:`_reflect`, in NumPy, and the
    survivors :data:`SMALLEST_F1` keeps."""
    child = np.clip(1.1 - x[::-1] * (1.0 if push else 0.9), prob.lower, prob.upper)
    pool = np.concatenate([x, child])
    f = np.stack([pool[:, 0], (1 + pool[:, 1]) / pool[:, 0]], 1)
    g = np.stack([6 - (pool[:, 1] + 9 * pool[:, 0]), 1 + pool[:, 1] - 9 * pool[:, 0]], 1)
    bad = infeasible_of(g)
    keep = np.sort(np.lexsort((f[:, 0], bad))[:N])
    return pool[keep]


@pytest.mark.parametrize("handler", ["domination", "only_g1"])
def test_custom_survival_and_handler_compose(handler):
    prob = benchmarks.constr()
    constraints = DOMINATION if handler == "domination" else ONLY_G1
    alg = ga.make_ga(prob, N, name="custom", survival=SMALLEST_F1, constraints=constraints,
                     variation=_reflect)
    s0 = alg.init(jax.random.PRNGKey(0))
    s1 = jax.jit(alg.step)(s0, jax.random.PRNGKey(1))
    if handler == "domination":
        want = _numpy_generation(prob, np.asarray(s0.pop.x), False,
                                 lambda g: np.maximum(g, 0).sum(1) > 0)
    else:
        want = _numpy_generation(prob, np.asarray(s0.pop.x), True, lambda g: g[:, 0] > 0)
    np.testing.assert_allclose(np.asarray(s1.pop.x), want, rtol=1e-6)
    rec = alg.record(s1)
    assert int(rec["selections"]) == 1
    assert ("updates" in rec) == (handler == "only_g1")


def test_the_two_handlers_select_differently():
    # The case above is only a test of the handler's use if the handlers disagree on it.
    prob = benchmarks.constr()
    x = np.asarray(ga.make_ga(prob, N, name="c", survival=SMALLEST_F1).init(jax.random.PRNGKey(0)).pop.x)
    a = _numpy_generation(prob, x, False, lambda g: np.maximum(g, 0).sum(1) > 0)
    b = _numpy_generation(prob, x, True, lambda g: g[:, 0] > 0)
    assert not np.array_equal(a, b)


def test_custom_parts_through_the_runner():
    alg = ga.make_ga(benchmarks.constr(), N, name="custom", survival=SMALLEST_F1,
                     constraints=ONLY_G1)
    res = run_algorithm(alg, 4, runs=2, seed=0)
    np.testing.assert_array_equal(res.history["selections"], [[1, 2, 3, 4]] * 2)
    np.testing.assert_array_equal(res.history["updates"], [[1, 2, 3, 4]] * 2)


def _shifted_problem(shift):
    """CONSTR with its objectives shifted by ``data["shift"]``: the shift is data."""

    def evaluate(x, data):
        f = jnp.stack([x[0], (1 + x[1]) / x[0]]) + data["shift"]
        g = jnp.stack([6 - (x[1] + 9 * x[0]), 1 + x[1] - 9 * x[0]])
        return f, g

    return Problem(evaluate, [0.1, 0.0], [1.0, 5.0], name="shifted",
                   data={"shift": jnp.asarray(shift, jnp.float32)})


def test_compiled_step_reused_with_other_data():
    pa, pb = _shifted_problem([0.0, 0.0]), _shifted_problem([0.5, -2.0])
    alg_a = registry.build("nsga2", pa, N, 5)
    alg_b = registry.build("nsga2", pb, N, 5)
    key = jax.random.PRNGKey(3)
    init_c = jax.jit(alg_a.init).lower(key, pa.data).compile()
    step_c = jax.jit(alg_a.step).lower(init_c(key, pa.data), key, pa.data).compile()

    def run(init, step, data):
        s = init(key, data)
        for t in range(5):
            s = step(s, jax.random.fold_in(key, t), data)
        return s.pop

    got_b = run(init_c, step_c, pb.data)  # A's executables, B's data
    want_b = run(jax.jit(alg_b.init), jax.jit(alg_b.step), pb.data)
    got_a = run(init_c, step_c, pa.data)
    for u, v in zip(jax.tree_util.tree_leaves(got_b), jax.tree_util.tree_leaves(want_b), strict=True):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(v))
    assert not np.array_equal(np.asarray(got_a.f), np.asarray(got_b.f))


def test_runner_takes_other_data():
    # 4 generations, 2 runs: the sweep program of the last test below, compiled once for both.
    pa, pb = _shifted_problem([0.0, 0.0]), _shifted_problem([0.5, -2.0])
    alg_a = registry.build("nsga2", pa, N, 4)
    via_a = run_algorithm(alg_a, 4, runs=2, seed=1, data=pb.data)
    own_b = run_algorithm(registry.build("nsga2", pb, N, 4), 4, runs=2, seed=1)
    np.testing.assert_array_equal(via_a.objectives, own_b.objectives)
    np.testing.assert_array_equal(via_a.decisions, own_b.decisions)


def test_problem_with_data_refuses_to_evaluate_without_it():
    prob = _shifted_problem([0.0, 0.0])
    with pytest.raises(ValueError, match="needs it"):
        prob.evaluate(jnp.ones((2, 2)))


def test_registry_is_one_table_whatever_is_imported_first():
    # A fresh process that imports only the registry sees the UAV compositions too, and
    # every list of names is the same.
    code = ("from uavjax.engine import registry\n"
            "names = registry.names()\n"
            "import uavjax\n"
            "assert names == uavjax.algorithms_list() == sorted(registry.ALGORITHMS), names\n"
            "assert all(registry.describe().values())\n"
            "print(','.join(names))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().split(",") == sorted(
        ["nsga2", "nsga3", "ansga3", "ansga3-pps-generic", "pps", "cmoea-ms", "ansga3-pps",
         "ansga3-pm", "nsga2-pm", "ms-pm", "ansga3-pps-de", "ansga3-pps-knee",
         "ansga3-pps-de-pm", "ansga3-pps-knee-pm", "ansga3-pps-de-vec", "ansga3-pps-knee-vec"])


def test_registry_unknown_name():
    with pytest.raises(ValueError, match="unknown algorithm 'nope'; valid names: ansga3, "):
        registry.build("nope", benchmarks.constr(), N, 2)


def test_cached_sweep_reports_to_its_current_caller():
    # One compiled sweep, reused for other data: each call's progress reaches that caller.
    pa, pb = _shifted_problem([0.0, 0.0]), _shifted_problem([0.5, -2.0])
    for p in (pa, pb):
        p.cache_key = ("shifted-test",)
    seen_a, seen_b = [], []
    alg_a, alg_b = (registry.build("nsga2", p, N, 4) for p in (pa, pb))
    run_algorithm(alg_a, 4, runs=2, seed=0, problem=pa, progress=lambda d, t: seen_a.append(d))
    res_b = run_algorithm(alg_b, 4, runs=2, seed=0, problem=pb,
                          progress=lambda d, t: seen_b.append(d))
    assert sorted(seen_a) == [1, 2, 3, 4] and sorted(seen_b) == [1, 2, 3, 4]
    assert res_b.compile_time < 0.05  # the first call's executable
    own_b = run_algorithm(alg_b, 4, runs=2, seed=0)
    np.testing.assert_array_equal(res_b.objectives, own_b.objectives)


def test_optimize_twice_on_one_generic_problem_compiles_once():
    # A Problem without a cache_key compiled afresh on every optimize call (about 5 s each),
    # the same object and settings included: the runner reuses a sweep only for the same
    # algorithm object, and optimize built a new one each time.
    import uavjax

    p = _shifted_problem([0.25, 0.0])
    first = uavjax.optimize(p, algorithm="nsga2", pop_size=N, generations=3, runs=2, seed=0)
    again = uavjax.optimize(p, algorithm="nsga2", pop_size=N, generations=3, runs=2, seed=5)
    assert first.compile_time > 0.05 and again.compile_time < 0.01  # traced at least, or not at all
    same = uavjax.optimize(p, algorithm="nsga2", pop_size=N, generations=3, runs=2, seed=0)
    np.testing.assert_array_equal(same.decisions, first.decisions)
    assert not np.array_equal(again.decisions, first.decisions)
    # other settings, or another problem object (its evaluate may differ): built and compiled
    other = uavjax.optimize(p, algorithm="nsga2", pop_size=N, generations=3, runs=2, seed=0, eta_c=5.0)
    twin = uavjax.optimize(_shifted_problem([0.25, 0.0]), algorithm="nsga2", pop_size=N,
                           generations=3, runs=2, seed=0)
    assert other.compile_time > 0.05 and twin.compile_time > 0.05
