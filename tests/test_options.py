"""Algorithm options: a wrong value is refused in one line naming the algorithm and the option,
before anything compiles; a right one reaches the operator it sets."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax
from uavjax import scenarios
from uavjax.algorithms.uav import UAVProblem
from uavjax.engine import options as opts
from uavjax.engine import registry
from uavjax.engine.core import Population, VariationContext


def _two(x):
    return jnp.stack([x[0], 1.0 - x[0]]), jnp.zeros(0)


GENERIC = uavjax.Problem(_two, [0.0], [1.0])
UAV = UAVProblem(scenarios.get("scenario1"))

# (algorithm, problem, options, the message's tail). Building compiles nothing, so each case
# costs milliseconds; every case here ran silently or failed inside XLA before the rules.
CASES = [
    ("ansga3-pps", UAV, dict(F="big"), "option F: must be a number >= 0, got 'big'"),
    ("ansga3-pps", UAV, dict(tc_ratio=5), "option tc_ratio: must be a number in (0, 1], got 5"),
    ("ansga3-pps", UAV, dict(tc_ratio=0), "option tc_ratio: must be a number in (0, 1], got 0"),
    ("ansga3-pps", UAV, dict(tc_ratio="x"), "option tc_ratio: must be a number in (0, 1]"),
    ("ansga3-pps", UAV, dict(l=2.5), "option l: must be an integer in [1, 1000000], got 2.5"),
    ("ansga3-pps", UAV, dict(alpha=-0.5), "option alpha: must be a number >= 0, got -0.5"),
    ("ansga3-pps", UAV, dict(altitude="high"), "option altitude: must be one of 'segment', 'point'"),
    ("ansga3-pps", UAV, dict(clip=1), "option clip: must be True or False, got 1"),
    ("ansga3-pps", UAV, dict(local_rate=6), "option local_rate: must be a number in [0, 5], got 6"),
    ("ansga3-pps", UAV, dict(sigma_terrain=np.nan), "option sigma_terrain must be finite"),
    ("ansga3-pps", UAV, dict(z_margin=-1e-3), "option z_margin: must be a number >= 0"),
    ("ansga3-pps-de", UAV, dict(F=-1), "option F: must be a number >= 0, got -1"),
    # DE in place of the mutation: its other options were accepted and silently unused
    ("ansga3-pps-de", UAV, dict(theta_scale=1.0), "option theta_scale: applies to the "
     "preference-point mutation, which ansga3-pps-de replaces by DE"),
    ("ansga3-pps-knee", UAV, dict(altitude="point"), "option altitude: applies to the preference-point"),
    ("ms-pm", UAV, dict(lam=2.0), "option lam: must be a number in [0, 1], got 2.0"),
    ("ms-pm", UAV, dict(eta_c=15.0), "option eta_c: applies to CMOEA-MS's SBX + PM, not to ms-pm's"),
    ("pps", GENERIC, dict(CR=2), "option CR: must be a number in [0, 1], got 2"),
    ("pps", GENERIC, dict(nr=0), "option nr: must be an integer >= 1, got 0"),
    ("pps", GENERIC, dict(T=2.5), "option T: must be an integer >= 2 or None, got 2.5"),
    ("pps", GENERIC, dict(pm_prob=-0.1), "option pm_prob: must be a number in [0, 1] or None"),
    ("pps", GENERIC, dict(batched="yes"), "option batched: must be True or False, got 'yes'"),
    ("cmoea-ms", GENERIC, dict(eta_c=-1), "option eta_c: must be a number >= 0, got -1"),
    ("nsga3", GENERIC, dict(eta_m="x"), "option eta_m: must be a number >= 0, got 'x'"),
    ("ansga3-pps", UAV, dict(l=10**12), "option l: must be an integer in [1, 1000000], got 1000000000000"),
    ("ansga3-pps", UAV, dict(F=1e308), "option F: 1e+308 is beyond float32's range (3.4e+38)"),
    ("nsga3", GENERIC, dict(eta_c=1e300), "option eta_c: 1e+300 is beyond float32's range"),
    ("pps", GENERIC, dict(T=1000), "option T: must be an integer in [2, 20] (the population), got 1000"),
    ("nsga2", GENERIC, dict(eta_c=1.0, variation=lambda k, p, c: p.x),
     "option eta_c: applies to the built-in SBX + PM"),
    # a composed part given as an option: each failed at trace time (or with an
    # AttributeError, or build's own "multiple values for argument 'name'"), naming nothing
    ("nsga2", GENERIC, dict(variation=3), "option variation: must be a function, got int"),
    ("cmoea-ms", GENERIC, dict(sampler=5), "option sampler: must be a function, got int"),
    ("nsga2", GENERIC, dict(constraints=None),
     "option constraints: must be a uavjax.engine.constraints.ConstraintHandler, got NoneType"),
    ("nsga3", GENERIC, dict(survival="nsga2"), "option survival: must be a uavjax.engine.ga.Survival"),
    ("nsga2", GENERIC, dict(name="mine"), "option 'name' is set by the algorithm itself"),
    ("cmoea-ms", GENERIC, dict(eta_m=5.0, variation=lambda k, p, c: p.x),
     "option eta_m: applies to the built-in SBX + PM, not to a variation of your own"),
    ("pps", GENERIC, dict(CR=0.5, variation=lambda k, p, c: p.x),
     "option CR: applies to the built-in DE + PM, not to a variation of your own"),
    # MOEA/D's weight vectors: one for one objective, and at least M for M objectives
    ("pps", uavjax.Problem(lambda x: (x[:1] ** 2, jnp.zeros(0)), [0.0], [1.0]), {},
     "needs at least 2 objectives (MOEA/D decomposes the front), the problem has 1"),
    ("pps", uavjax.Problem(lambda x: (jnp.concatenate([x, 1 - x]), jnp.zeros(0)), [0.0] * 12,
                           [1.0] * 12), dict(T=2), "pop_size must be at least the number of objectives (24)"),
]


@pytest.mark.parametrize("name, problem, kw, tail", CASES,
                         ids=[f"{c[0]}-{next(iter(c[2]), 'objectives')}-{i}" for i, c in enumerate(CASES)])
def test_a_bad_option_value_is_one_line_naming_algorithm_and_option(name, problem, kw, tail):
    with pytest.raises(ValueError) as e:
        registry.build(name, problem, 20, 10, **kw)
    msg = str(e.value)
    assert msg.startswith(f"algorithm {name!r}: ") and tail in msg and "\n" not in msg, msg


def test_values_the_rules_allow_build():
    """The defaults, the Table 3 values, whole floats for integers and NumPy scalars pass."""
    registry.build("ansga3-pps", UAV, 20, 10, F=np.float32(0.7), local_rate=0.5, tc_ratio=1.0,
                   l=20.0, alpha=0.0, clip=np.bool_(True), altitude="point")
    registry.build("pps", GENERIC, 20, 10, T=None, pm_prob=None, CR=0.0, nr=np.int64(3))
    registry.build("nsga2", GENERIC, 20, 10, eta_c=0.0, eta_m=100)
    registry.build("ms-pm", UAV, 20, 10, lam=1.0, local_rate=5)


def test_an_integer_option_takes_numpy_and_jax_scalars():
    # a float32 20.0 passed the rule, then reached a buffer's shape as a float (a JAX error)
    for l in (np.float32(20.0), jnp.float32(20.0), np.int64(20)):
        alg = registry.build("pps", GENERIC, 20, 10, l=l)
        assert jax.eval_shape(alg.init, jax.random.PRNGKey(0)).handler.ideal_hist.shape[0] == 20


def test_a_traced_value_passes_the_rules():
    """Fields documented as traceable (a sweep over ``F`` under vmap) are not read."""
    rule = opts.real(0.0, 1.0)

    def f(v):
        rule("F", v)  # a tracer: no value to check, no error
        return v

    assert float(jax.jit(f)(jnp.float32(3.0))) == 3.0
    with pytest.raises(opts.OptionError, match=re.escape("option F: must be a number in [0, 1]")):
        rule("F", jnp.float32(3.0))  # a concrete JAX scalar is checked


def test_optimize_refuses_in_one_line():
    with pytest.raises(ValueError, match=re.escape("algorithm 'nsga2': option eta_c: must be")):
        uavjax.optimize(GENERIC, algorithm="nsga2", pop_size=8, generations=2, runs=2, eta_c=-5)


def test_eta_c_reaches_the_crossover(monkeypatch):
    """A small SBX index spreads the children from their parents, a large one keeps them close:
    the variation the registered nsga3 composes takes the option (before, it was refused as
    unknown). The variation is captured from the factory's call of ``make_ga``."""
    from uavjax.engine import ga

    built = {}
    make_ga = ga.make_ga

    def capture(problem, pop_size, **kw):
        built["variation"] = kw["variation"]
        return make_ga(problem, pop_size, **kw)

    monkeypatch.setattr(ga, "make_ga", capture)
    n = 4000
    x = jnp.where(jnp.arange(n)[:, None] % 2 == 0, 0.25, 0.75).astype(jnp.float32)
    pop = Population(x=x, f=jnp.zeros((n, 2)), g=jnp.zeros((n, 0)), cv=jnp.zeros(n), aux={})
    ctx = VariationContext(t=jnp.int32(0), push=jnp.asarray(False), data=None)
    spread = {}
    for eta in (0.5, 50.0):
        registry.build("nsga3", GENERIC, n, 1, eta_c=eta, eta_m=1e9)  # mutation all but off
        kids = np.asarray(jax.jit(built["variation"])(jax.random.key(0), pop, ctx))
        # distance to the nearer parent value (0 where a variable is copied, half the time)
        spread[eta] = float(np.mean(np.minimum(np.abs(kids - 0.25), np.abs(kids - 0.75))))
    assert spread[0.5] > 3 * spread[50.0] > 0, spread


def test_every_rule_is_documented():
    """docs/options.md lists every option a rule checks (a new rule without its row fails)."""
    import pathlib

    from uavjax.algorithms import uav_variation
    from uavjax.engine import algorithms, cmoea_ms, constraints, moead

    text = (pathlib.Path(__file__).parents[1] / "docs" / "options.md").read_text()
    rows = set(re.findall(r"`(\w+)`", text))
    for rules in (constraints.PPS_RULES, uav_variation.PM_RULES, moead._RULES, cmoea_ms._RULES,
                  algorithms._GA_RULES):
        assert set(rules) <= rows, set(rules) - rows
