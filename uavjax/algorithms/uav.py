"""The UAV path-planning problem for the engine, and the paper's algorithms on it.

Every algorithm of Shen et al. 2021 (Section 3.2 and Table 7) is a composition of engine
pieces with the UAV variation of :mod:`uavjax.algorithms.uav_variation`:

===================  ===========  ====================  =====================================
name                 selection    constraint handling   offspring
===================  ===========  ====================  =====================================
``ansga3-pps``       A-NSGA-III   PPS, push on g5       single-point crossover + pref.-point
``ansga3-pm``        A-NSGA-III   constraint domination single-point crossover + pref.-point
``nsga2-pm``         NSGA-II      constraint domination single-point crossover + pref.-point
``ms-pm``            CMOEA-MS     two stages            single-point crossover + pref.-point
``pps``              MOEA/D       PPS (original)        DE/rand/1 + polynomial mutation
``ansga3-pps-de``    A-NSGA-III   PPS, push on g5       single-point crossover + DE/rand/1
``ansga3-pps-knee``  A-NSGA-III   PPS, push on g5       single-point crossover + DE/best/1
                                                        with the knee point as best
===================  ===========  ====================  =====================================

Other readings of the ablations, named ``ansga3-pps-{de,knee}-pm`` (DE on ``(x, y)`` of the
waypoints the preference-point mutation draws, Formula 16's altitude) and
``ansga3-pps-{de,knee}-vec`` (DE on the whole vector, then Formula 16's altitude on every
waypoint it changed); their ``local_rate`` is the binomial rate (``-vec``) or the share of
``N_w`` drawn (``-pm``), Table 3's 0.5 by default.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from uavjax import paths as uav_paths
from uavjax import problem as uav_problem
from uavjax.algorithms import uav_variation as uv
from uavjax.engine import constraints, ga, operators, sorting
from uavjax.engine import options as opts
from uavjax.engine.cmoea_ms import make_cmoea_ms
from uavjax.engine.core import Algorithm, Problem
from uavjax.scenarios import Scenario

#: Index of the no-fly-zone constraint g5 among (g1..g5): the push stage's only judge.
NOFLY = 4

#: HV reference point of Table 3 (f1 a ratio; f2 a clearance, in the paper's km).
HV_REF = (3.5, 3.5)


def hv_ref(scenario: Scenario) -> tuple[float, float]:
    """The HV reference point for ``scenario``: :data:`HV_REF`, its f2 (a clearance) kept at
    3.5 km in the scenario's units, so that a map in metres is not scored against 3.5 m
    (every front beyond it, HV 0 for every run)."""
    return (HV_REF[0], HV_REF[1] * (1000.0 if scenario.units == "m" else 1.0))


#: Built-in scenarios have at most 8 zones; padding to 8 lets them share compiled code.
PAD_ZONES = 8


def _pad_zones(scenario: Scenario, count: int) -> Scenario:
    """``scenario`` with zero-radius zones appended up to ``count`` zones (none removed).

    A zero-radius zone changes nothing: no point is strictly inside it, so it adds no
    violation and never counts in a per-segment mean.
    """
    z = int(scenario.zones_r.shape[0])
    if z >= count:
        return scenario
    xy = jnp.concatenate([jnp.asarray(scenario.zones_xy, jnp.float32).reshape(z, 2),
                          jnp.zeros((count - z, 2), jnp.float32)])
    r = jnp.concatenate([jnp.asarray(scenario.zones_r, jnp.float32), jnp.zeros((count - z,), jnp.float32)])
    return dataclasses.replace(scenario, zones_xy=xy, zones_r=r)


class UAVData(NamedTuple):
    """The data of a UAV problem, an argument of the compiled loop: the (zone-padded)
    scenario (its static g3 reading cleared when the reading is data), the reading itself as
    a boolean array (read only then), and
    the seed decisions ``(k, D)`` that replace the first ``k`` members of the initial sample
    (``None``: the paper's sample)."""

    scenario: Scenario
    literal_g3: jax.Array
    seeds: jax.Array | None = None


def scenario_of(data) -> Scenario:
    """The scenario inside a UAV problem's data."""
    return data.scenario if isinstance(data, UAVData) else data


class UAVProblem(Problem):
    """The path-planning problem of a scenario: the free waypoints' coordinates as decisions.

    ``evaluate`` returns ``(f1, f2)``, the five constraint terms as ``g`` (each ``>= 0``, ``0``
    satisfied, so ``g <= 0`` is feasible) and, as ``aux``, the per-segment terrain and no-fly
    terms that the preference-point mutation reads.

    The scenario is the problem's ``data``: the compiled loop takes it as an argument, so the
    paper's three scenarios (zones padded to a common count with zero-radius zones, which no
    point is ever inside) share one compiled program per algorithm.

    ``reading_as_data``: the g3 reading (``literal_g3``) becomes data too, so that both
    readings share that program; the evaluation then branches on it (``lax.cond``), which
    changes the last bit of some sums (CV) against the program of one reading, so it is off
    by default (results bit for bit as with the reading in the code).

    ``seeds``: optional paths ``(k, N_w, 3)`` (start and end included) that replace the first
    ``k`` members of the initial sample (:mod:`uavjax.algorithms.seeding`); they are data
    too, so seeded maps of one structure share a compiled program.
    """

    def __init__(self, scenario: Scenario, pad_zones: int = PAD_ZONES, seeds=None,
                 reading_as_data: bool = False) -> None:
        self.original_scenario = scenario
        self.pad_zones = pad_zones
        self.reading_as_data = bool(reading_as_data)
        padded = _pad_zones(scenario, pad_zones)
        self._scenario = padded
        lower, upper = uav_paths.bounds(scenario)
        seed_x = None
        if seeds is not None:
            x = uav_paths.to_decisions(jnp.asarray(seeds, jnp.float32))
            seed_x = jnp.clip(x, jnp.asarray(lower), jnp.asarray(upper))
        in_code = padded if not reading_as_data else dataclasses.replace(padded, literal_g3=False)
        data = UAVData(in_code, jnp.asarray(bool(padded.literal_g3)), seed_x)

        def evaluate(x, data):
            scen = data.scenario
            if not reading_as_data:
                ev = uav_problem.evaluate(uav_paths.to_path(x, scen), scen)
                aux = {"segment_terrain": ev.segment_terrain, "segment_nofly": ev.segment_nofly}
                return ev.objectives, ev.constraints, aux

            def reading(literal):
                return lambda: uav_problem.evaluate(uav_paths.to_path(x, scen), scen, literal)

            # Both readings are compiled and the data picks one. A select between the two
            # inside one evaluation changed the last bit of some objectives; with branches
            # the objectives kept their bits, CV not always (measured at level 0).
            ev = jax.lax.cond(data.literal_g3, reading(True), reading(False))
            aux = {"segment_terrain": ev.segment_terrain, "segment_nofly": ev.segment_nofly}
            return ev.objectives, ev.constraints, aux

        super().__init__(evaluate, lower, upper, name=scenario.name, data=data)
        # The code depends only on the data's structure (static fields, array shapes): the
        # runner reuses a compiled sweep across scenarios and g3 readings that share it.
        unnamed = data._replace(scenario=dataclasses.replace(data.scenario, name=""))
        leaves, treedef = jax.tree_util.tree_flatten(unnamed)
        self.cache_key = ("uav", treedef, tuple((a.shape, str(a.dtype)) for a in leaves))
        # Settings the runner records that this problem's data carries (not its code).
        self.data_settings = ("literal_g3",) if reading_as_data else ()

    @property
    def scenario(self) -> Scenario:
        """The (zone-padded) scenario, its g3 reading included."""
        return self._scenario

    @property
    def seeds(self):
        """Seed decisions ``(k, D)``, or ``None`` for the paper's initial sample."""
        return self.data.seeds

    def with_seeds(self, seeds) -> UAVProblem:
        """The same problem with seed paths ``(k, N_w, 3)`` (``None``: without seeds)."""
        return UAVProblem(self.original_scenario, self.pad_zones, seeds=seeds,
                          reading_as_data=self.reading_as_data)

    def sample(self, key, n):
        """The paper's uniform sample of ``n`` members, its first ``k`` replaced by the seeds
        (the other members are exactly the unseeded sample)."""
        x = super().sample(key, n)
        seeds = self.seeds
        if seeds is None:
            return x
        k = min(int(seeds.shape[0]), n)
        return x.at[:k].set(seeds[:k])

    def to_paths(self, decisions):
        """Decisions ``(..., D)`` -> paths ``(..., N_w, 3)``, start and end included."""
        return uav_paths.to_path(jnp.asarray(decisions), self.scenario)


def _pm_variation(params: uv.PMParams, always_pull: bool = False) -> ga.Variation:
    """Single-point crossover + the preference-point mutation; ``always_pull`` gives the
    pull-stage form in every generation (for handlers without a push stage)."""

    def variation(key, pop, ctx):
        push = jnp.bool_(False) if always_pull else ctx.push
        return uv.uav_offspring(key, pop, push, scenario_of(ctx.data), params)

    return variation


def _de_variation(problem: UAVProblem, F: float, rate: float, knee_base: bool,
                  reading: str = "child", z_margin: float = 0.0) -> ga.Variation:
    """Single-point crossover on the waypoint sequence, then DE on the child.

    DE/rand/1 (``v = x_r1 + F (x_r2 - x_r3)``) or DE/best/1 with the population's knee point as
    ``best`` (``v = x_knee + F (x_r1 - x_r2)``). ``reading`` says how ``v`` meets the child:

    * ``"child"``: binomial crossover with rate ``rate`` on all coordinates (the local
      mutation rate ``P_l`` of Table 3, so that as many coordinates change as under the
      preference-point mutation);
    * ``"vector"``: the same, then every waypoint DE changed gets Formula 16's altitude
      ``map(x, y) + h_min``;
    * ``"pm"``: the waypoints the preference-point mutation would move (``round(N_w rate)``
      uniform draws of a free waypoint) take the ``(x, y)`` of ``v`` and Formula 16's
      altitude; the others stay as crossover left them.

    The three share the mating, the crossover and the donors' random numbers, so that they
    differ only in what the mutant vector replaces.
    """
    nw = problem.scenario.n_waypoints

    def variation(key, pop, ctx):
        k1, k2, k3, k4, k5 = jax.random.split(key, 5)
        n, d = pop.x.shape
        ia = operators.tournament(k1, n, pop.cv)
        ib = operators.tournament(k2, n, pop.cv)
        a = pop.x[ia].reshape(n, nw - 2, 3)
        b = pop.x[ib].reshape(n, nw - 2, 3)
        child = operators.single_point_crossover(k3, a, b).reshape(n, d)
        r = operators.random_indices(k4, n, n, 3)
        if knee_base:
            from uavjax.metrics import knee

            base = pop.x[knee(pop.f, sorting.nd_rank(pop.f, pop.cv) == 0)]
            donors = (jnp.broadcast_to(base, child.shape), pop.x[r[:, 0]], pop.x[r[:, 1]])
        else:
            donors = (pop.x[r[:, 0]], pop.x[r[:, 1]], pop.x[r[:, 2]])
        if reading == "pm":
            return _de_on_drawn_waypoints(k5, child, donors, F, rate, ctx, problem, z_margin)
        u = operators.de_rand_1(k5, child, *donors, problem.lower, problem.upper, F=F, CR=rate)
        if reading == "vector":
            moved = jnp.any((u != child).reshape(n, nw - 2, 3), axis=-1)
            return _formula16_altitude(u, moved, ctx, problem, z_margin)
        return u

    return variation


def _formula16_altitude(x, moved, ctx, problem: UAVProblem, z_margin: float):
    """``x (N, D)`` with every waypoint where ``moved (N, N_w - 2)`` at ``map(x, y) + h_min``
    (plus ``z_margin``, clipped into the box), as Formula 16 sets a mutated waypoint."""
    from uavjax.terrain import height

    scen = scenario_of(ctx.data)
    w = x.reshape(moved.shape + (3,))
    z = height(w[..., 0], w[..., 1], scen.terrain) + scen.h_min + z_margin
    z = jnp.clip(z, problem.lower[2], problem.upper[2])
    return w.at[..., 2].set(jnp.where(moved, z, w[..., 2])).reshape(x.shape)


def _de_on_drawn_waypoints(key, child, donors, F, rate, ctx, problem: UAVProblem,
                           z_margin: float):
    """The ``"pm"`` reading of :func:`_de_variation`: ``round(N_w rate)`` draws of a free
    waypoint per child, as the preference-point mutation draws them; each drawn waypoint
    takes the mutant's ``(x, y)`` (clipped into the box) and Formula 16's altitude. A waypoint
    drawn twice gets the same value twice (one mutant vector per child)."""
    n, d = child.shape
    nf = d // 3
    n_draws = uv.n_mutations(nf + 2, rate)
    j = jax.random.randint(key, (n, n_draws), 0, nf)
    moved = jnp.any(jax.nn.one_hot(j, nf, dtype=bool), axis=1)
    v = donors[0] + F * (donors[1] - donors[2])
    v = jnp.clip(v, problem.lower, problem.upper)
    x = jnp.where(jnp.repeat(moved, 3, axis=1), v, child)
    return _formula16_altitude(x, moved, ctx, problem, z_margin)


#: Table 3's local mutation rate ``P_l``.
TABLE3_LOCAL_RATE = 0.5

#: Draws of the preference-point mutation per child, as a share of N_w. Table 3's P_l = 0.5
#: (10 draws) leaves 9 of 30 scenario3 runs infeasible; 1.0 (20 draws) ends all 30 feasible
#: (measured; docs/paper-notes.md, "Departure: the local mutation rate"). ``local_rate=0.5``
#: restores Table 3. The DE ablations keep Table 3's rate as their crossover rate: the
#: departure was measured for the preference-point mutation only.
LOCAL_RATE = 1.0

#: PPS settings of Table 3 (``T_c = 0.6 T_max``, ``tau = 0.1``...).
TABLE3_PPS = {"tc_ratio": 0.6, "alpha": 0.95, "delta": 0.1, "tau": 0.1, "cp": 2.0, "l": 20}


def _uav_options(problem, name: str, options: dict, local_rate: float = LOCAL_RATE):
    """Checks that ``problem`` is a UAV scenario; pops the preference-point mutation's options
    (``local_rate`` defaulting to ``local_rate``) from ``options`` and returns them."""
    if not isinstance(problem, UAVProblem):
        raise ValueError(f"algorithm {name!r} needs a UAV scenario, not a generic Problem")
    pm = {k: options.pop(k) for k in list(options) if k in uv.PMParams._fields}
    pm.setdefault("local_rate", local_rate)
    return uv.check_params(uv.PMParams(**pm))


def _table3_pps(generations: int, options: dict) -> constraints.ConstraintHandler:
    """PPS with Table 3's settings (overridden by ``options``), push on the no-fly zones."""
    params = constraints.pps_params(generations, options, **TABLE3_PPS)
    return constraints.pps(params, push_constraints=(NOFLY,))


def ansga3_pps(problem, pop_size, generations, **options) -> Algorithm:
    """ANSGA-III-PPS (Shen et al. 2021): A-NSGA-III + PPS (push on no-fly) + preference-point mutation"""
    pm = _uav_options(problem, "ansga3-pps", options)
    return ga.make_ga(problem, pop_size, name="ansga3-pps", survival=ga.ANSGA3,
                      constraints=_table3_pps(generations, options),
                      variation=_pm_variation(pm), **options)


def ansga3_pm(problem, pop_size, generations, **options) -> Algorithm:
    """ANSGA-III-PM: A-NSGA-III, constraint domination, preference-point mutation"""
    pm = _uav_options(problem, "ansga3-pm", options)
    return ga.make_ga(problem, pop_size, name="ansga3-pm", survival=ga.ANSGA3,
                      variation=_pm_variation(pm, always_pull=True), **options)


def nsga2_pm(problem, pop_size, generations, **options) -> Algorithm:
    """NSGA-II-PM: NSGA-II, constraint domination, preference-point mutation"""
    pm = _uav_options(problem, "nsga2-pm", options)
    return ga.make_ga(problem, pop_size, name="nsga2-pm", survival=ga.NSGA2,
                      variation=_pm_variation(pm, always_pull=True), **options)


def ms_pm(problem, pop_size, generations, **options) -> Algorithm:
    """MS-PM: CMOEA-MS two-stage handling with the preference-point mutation"""
    pm = _uav_options(problem, "ms-pm", options)
    for k in ("eta_c", "eta_m"):  # make_cmoea_ms takes them for its SBX + PM, unused here
        if k in options:
            raise opts.OptionError(f"option {k}: applies to CMOEA-MS's SBX + PM, not to ms-pm's "
                                   "preference-point mutation")
    variation = _pm_variation(pm, always_pull=True)
    return make_cmoea_ms(problem, pop_size, generations, variation=variation, name="ms-pm",
                         **options)


def _ablation(name: str, knee_base: bool, description: str, reading: str = "child"):
    """Table 7's ablations: ANSGA-III-PPS with DE in place of the preference-point mutation
    (``reading``: how the DE vector meets the crossover child, see :func:`_de_variation`)."""

    def factory(problem, pop_size, generations, F=0.5, **options) -> Algorithm:
        unused = sorted(set(options) & set(uv.PMParams._fields) - {"local_rate", "z_margin"})
        if unused:  # DE takes F, local_rate (its crossover rate) and z_margin only
            raise opts.OptionError(f"option {unused[0]}: applies to the preference-point mutation, "
                              f"which {name} replaces by DE (it takes F, local_rate, z_margin)")
        options["F"] = F  # checked with the mutation's options (it is one of their fields)
        pm = _uav_options(problem, name, options, TABLE3_LOCAL_RATE)
        variation = _de_variation(problem, F, pm.local_rate, knee_base, reading, pm.z_margin)
        return ga.make_ga(problem, pop_size, name=name, survival=ga.ANSGA3,
                          constraints=_table3_pps(generations, options),
                          variation=variation, **options)

    factory.__doc__ = description
    return factory


ALGORITHMS = {
    "ansga3-pps": ansga3_pps,
    "ansga3-pm": ansga3_pm,
    "nsga2-pm": nsga2_pm,
    "ms-pm": ms_pm,
    "ansga3-pps-de": _ablation(
        "ansga3-pps-de", False,
        "Ablation ANSGA-III-PPS-DE: DE/rand/1 in place of the preference-point mutation"),
    "ansga3-pps-knee": _ablation(
        "ansga3-pps-knee", True,
        "Ablation ANSGA-III-PPS-KNEE: DE/best/1 with the knee point as best"),
    # Other readings of Table 7: what the DE vector replaces in the child.
    "ansga3-pps-de-pm": _ablation(
        "ansga3-pps-de-pm", False,
        "Ablation reading: DE/rand/1 on (x, y) of the waypoints the preference-point mutation "
        "draws, Formula 16's altitude", "pm"),
    "ansga3-pps-knee-pm": _ablation(
        "ansga3-pps-knee-pm", True,
        "Ablation reading: DE/best/1 (knee) on (x, y) of the waypoints the preference-point "
        "mutation draws, Formula 16's altitude", "pm"),
    "ansga3-pps-de-vec": _ablation(
        "ansga3-pps-de-vec", False,
        "Ablation reading: DE/rand/1 on the whole vector, then Formula 16's altitude", "vector"),
    "ansga3-pps-knee-vec": _ablation(
        "ansga3-pps-knee-vec", True,
        "Ablation reading: DE/best/1 (knee) on the whole vector, then Formula 16's altitude",
        "vector"),
}

#: The paper's algorithms, in the order of its tables.
PAPER_ALGORITHMS = ("ansga3-pps", "pps", "ansga3-pm", "nsga2-pm", "ms-pm")
ABLATIONS = ("ansga3-pps-de", "ansga3-pps-knee")
#: Other readings of Table 7's ablations (the row of the paper each one stands for).
ABLATION_READINGS = {"ansga3-pps-de-pm": "ansga3-pps-de", "ansga3-pps-knee-pm": "ansga3-pps-knee",
                     "ansga3-pps-de-vec": "ansga3-pps-de", "ansga3-pps-knee-vec": "ansga3-pps-knee"}


def default_local_rate(name: str) -> float:
    """The ``local_rate`` algorithm ``name`` runs with when none is given: Table 3's for the
    DE ablations (their crossover rate, see :func:`_ablation`), :data:`LOCAL_RATE` for the
    others."""
    return TABLE3_LOCAL_RATE if name in ABLATIONS or name in ABLATION_READINGS else LOCAL_RATE
