"""Name -> algorithm factory: one plain dict, built by imports.

:data:`ALGORITHMS` is the generic algorithms of :mod:`uavjax.engine.algorithms` and the UAV
compositions of :mod:`uavjax.algorithms.uav`, merged here and nowhere else, so every reader
(:func:`names`, ``uavjax.algorithms_list()``, the CLI's ``--list``) sees the same table
whatever was imported before. This is the one engine module that imports the application:
it is the table of what the package ships; the other engine modules know nothing of UAVs.

A factory has the signature ``factory(problem, pop_size, generations, **options) ->
Algorithm``; the first line of its docstring is its description. To add an algorithm of your
own, put it in the dict: ``registry.ALGORITHMS["mine"] = factory``.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from uavjax.algorithms.uav import ALGORITHMS as _UAV
from uavjax.engine.algorithms import ALGORITHMS as _GENERIC
from uavjax.engine.core import Algorithm, Problem
from uavjax.engine.inputs import check_size
from uavjax.engine.options import OptionError

ALGORITHMS: dict[str, Callable[..., Algorithm]] = {**_GENERIC, **_UAV}


def names() -> list[str]:
    """Registered algorithm names, sorted."""
    return sorted(ALGORITHMS)


def describe() -> dict[str, str]:
    """Name -> one-line description (the first line of the factory's docstring)."""
    return {k: (ALGORITHMS[k].__doc__ or "").strip().split("\n")[0] for k in names()}


def build(name: str, problem: Problem, pop_size: int, generations: int, /, **options) -> Algorithm:
    """Build the algorithm registered as ``name`` for ``problem``."""
    if name not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid names: {', '.join(names())}")
    pop_size, generations = check_size("pop_size", pop_size), check_size("generations", generations)
    for k, v in options.items():
        if isinstance(v, float) and not math.isfinite(v):
            raise ValueError(f"algorithm {name!r}: option {k} must be finite, got {v}")
        why = _part_error(k, v)
        if why:
            raise ValueError(f"algorithm {name!r}: option {k}: {why}")
    try:
        return ALGORITHMS[name](problem, pop_size, generations, **options)
    except OptionError as e:  # the option's own rule; the algorithm is named here
        raise ValueError(f"algorithm {name!r}: {e}") from None
    except TypeError as e:  # the factories forward **options to their builders
        text = str(e)
        if "unexpected keyword argument" in text:
            bad = text.rsplit("argument", 1)[-1].strip()
            raise ValueError(f"algorithm {name!r}: unknown option {bad}") from None
        if "multiple values for" in text:  # a part the algorithm sets itself
            bad = text.rsplit("argument", 1)[-1].strip()
            raise ValueError(f"algorithm {name!r}: option {bad} is set by the algorithm itself "
                             "and cannot be given") from None
        raise


def _part_error(key: str, value) -> str:
    """Why ``value`` cannot be the composed part ``key`` (``""`` if it can, or ``key`` names
    no part): a part given as an option is checked here, before a trace would fail on it."""
    from uavjax.engine.constraints import ConstraintHandler  # noqa: PLC0415
    from uavjax.engine.ga import Survival  # noqa: PLC0415

    if key in ("variation", "sampler") and not callable(value):
        return f"must be a function, got {type(value).__name__}"
    for part, kind in (("survival", Survival), ("constraints", ConstraintHandler)):
        if key == part and not isinstance(value, kind):
            return f"must be a {kind.__module__}.{kind.__name__}, got {type(value).__name__}"
    return ""
