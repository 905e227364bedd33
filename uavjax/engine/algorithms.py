"""The generic algorithms; each runs on any :class:`~uavjax.engine.core.Problem`.

A factory has the signature ``factory(problem, pop_size, generations, **options) ->
Algorithm``; the first line of its docstring is its description. :data:`ALGORITHMS` maps
the names to the factories (the registry, :mod:`uavjax.engine.registry`, adds the UAV ones).
"""

from __future__ import annotations

from collections.abc import Callable

from uavjax.engine import constraints, ga
from uavjax.engine import options as opts
from uavjax.engine.cmoea_ms import make_cmoea_ms
from uavjax.engine.core import Algorithm
from uavjax.engine.moead import PLATEMO_PPS, make_pps

#: The SBX and polynomial-mutation distribution indices the GA factories accept.
_GA_RULES = {"eta_c": opts.real(0.0), "eta_m": opts.real(0.0)}


def _ga(problem, options: dict, tournament_on: str = "cv") -> dict:
    """``options`` with their ``eta_c``/``eta_m`` (checked) made into the SBX + PM variation,
    unless a ``variation`` of the caller's own is given (then the indices are refused)."""
    eta = {k: options.pop(k) for k in list(options) if k in _GA_RULES}
    opts.check(eta, _GA_RULES)
    if "variation" in options:
        _unused_with_variation({**options, **eta}, tuple(eta), "SBX + PM")
        return options
    return {**options, "variation": ga.ga_variation(problem, tournament_on, **eta)}


def nsga2(problem, pop_size, generations, **options):
    """NSGA-II (Deb et al. 2002): constraint domination, crowding distance, SBX + PM"""
    return ga.make_ga(problem, pop_size, name="nsga2", survival=ga.NSGA2,
                      **_ga(problem, options, "rank_crowding"))


def nsga3(problem, pop_size, generations, **options):
    """NSGA-III (Deb & Jain 2014): constraint domination, reference-point niching, SBX + PM"""
    return ga.make_ga(problem, pop_size, name="nsga3", survival=ga.NSGA3, **_ga(problem, options))


def ansga3(problem, pop_size, generations, **options):
    """A-NSGA-III (Jain & Deb 2014): NSGA-III with adaptive reference points"""
    return ga.make_ga(problem, pop_size, name="ansga3", survival=ga.ANSGA3, **_ga(problem, options))


def ansga3_pps(problem, pop_size, generations, **options):
    """A-NSGA-III with push-pull search (unconstrained push), SBX + PM"""
    handler = constraints.pps(constraints.pps_params(generations, options))
    return ga.make_ga(problem, pop_size, name="ansga3-pps-generic", survival=ga.ANSGA3,
                      constraints=handler, **_ga(problem, options))


def _unused_with_variation(options: dict, keys: tuple[str, ...], what: str) -> None:
    """Refuse the built-in operators' options beside a ``variation`` of the caller's own,
    which would silently leave them unused."""
    given = [k for k in keys if k in options]
    if "variation" in options and given:
        raise opts.OptionError(f"option {given[0]}: applies to the built-in {what}, not to a "
                               "variation of your own")


def pps(problem, pop_size, generations, **options):
    """PPS (Fan et al. 2019): push-pull search on MOEA/D, DE/rand/1 + PM (PlatEMO PPS.m)"""
    _unused_with_variation(options, ("F", "CR", "eta_m", "pm_prob"), "DE + PM")
    handler = constraints.pps(constraints.pps_params(generations, options, **PLATEMO_PPS))
    return make_pps(problem, pop_size, generations, constraints=handler, **options)


def cmoea_ms(problem, pop_size, generations, **options):
    """CMOEA-MS (Tian et al. 2021): two-stage constraint handling, SBX + PM"""
    _unused_with_variation(options, ("eta_c", "eta_m"), "SBX + PM")
    return make_cmoea_ms(problem, pop_size, generations, **options)


ALGORITHMS: dict[str, Callable[..., Algorithm]] = {
    "nsga2": nsga2,
    "nsga3": nsga3,
    "ansga3": ansga3,
    "ansga3-pps-generic": ansga3_pps,
    "pps": pps,
    "cmoea-ms": cmoea_ms,
}
