"""``uavjax.optimize``: one call for a generic problem or a UAV scenario, and the checks of
its input that the command line shares.

Every size and seed is checked here, before anything is built or compiled, by one validator
(:func:`check_sizes`, :func:`check_memory`); the command line calls the same functions and
only renames the fields to its flags. Bad input raises :class:`InputError`, a ``ValueError``
that names the field.

Non-finite input is refused, not evaluated: a scenario with a NaN or an infinite coordinate,
or paths given to :func:`evaluate` with one, raise :class:`InputError` naming the first bad
entry. (Inside the search no such value arises: decisions stay in the scenario's box.)
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Callable
from typing import Any

import numpy as np

from uavjax.engine import registry
from uavjax.engine.core import Problem
from uavjax.engine.inputs import (  # noqa: F401  (InputError and the limits are api's too)
    GENERATIONS_MAX,
    MIN_SIZES,
    SEED_MAX,
    InputError,
    check_callbacks,
    check_hv_ref,
    check_seed,
    check_size,
    short,
)
from uavjax.engine.runner import Result, run_algorithm

#: Default sizes: the memory message names the size furthest above its default.
DEFAULT_SIZES = {"runs": 30, "pop_size": 100, "generations": 500}


def check_sizes(runs: Any, pop_size: Any, generations: Any, seed: Any, chunk: Any = None) -> tuple:
    """``(runs, pop_size, generations, seed, chunk)`` as Python ints (``chunk`` may be
    ``None``), or :class:`InputError` unless every size is an integer in its range.

    ``runs >= 1``, ``pop_size >= 4``, ``1 <= generations <= 2**30``, ``0 <= seed < 2**32``,
    ``chunk >= 1`` (or ``None``). Sizes too large for the memory are :func:`check_memory`'s.
    """
    return (check_size("runs", runs), check_size("pop_size", pop_size),
            check_size("generations", generations), check_seed(seed),
            check_size("chunk", chunk, optional=True))


#: float32 values one member holds per segment and polygon vertex (the polygon kernels of
#: uavjax.polygons broadcast every segment's points against every edge). Measured
#: (docs/scenario-files.md, the memory estimate): with a 4000-vertex ring and 19 segments the
#: peak grows by 126-141 MB per member under either model, 415-465 values per (segment,
#: vertex), plus a part that does not grow with the members; 540 keeps the estimate above
#: every measured point.
POLY_FLOATS = 540


def _poly_vertices(scenario: Any) -> int:
    """Polygon vertices every kernel reads, padding included: ``P x V`` of ``poly_xy``."""
    xy = getattr(scenario, "poly_xy", None)
    return 0 if xy is None else int(np.shape(xy)[0]) * int(np.shape(xy)[1])


def _eval_floats(scenario: Any) -> int:
    """float32 values one evaluation of one member holds at its peak (the terrain samples of
    every segment against every zone, a few per-sample temporaries, and every segment's
    points or samples against every polygon edge)."""
    from uavjax.algorithms.uav import PAD_ZONES

    safe = scenario.constraint_model == "safe"
    samples = scenario.n_samples_safe if safe else scenario.n_samples
    zones = max(int(np.shape(scenario.zones_r)[0]), PAD_ZONES)
    return (scenario.n_waypoints - 1) * (samples * 8 + zones * 6 + _poly_vertices(scenario) * POLY_FLOATS)


def memory_estimate(runs: int, pop_size: int, generations: int, n_var: int,
                    eval_floats: int = 0, n_obj: int = 2, n_con: int = 5) -> int:
    """Bytes a sweep needs, estimated from its sizes (an upper-side estimate; see
    ``docs/scenario-files.md`` for how it was checked against measured peaks).

    Per run, with ``P = 2 pop_size`` (parents and offspring): the sorting and niching
    matrices (about ``12 P^2`` values), the members' variables and evaluations; over the
    sweep, the per-generation history (about ``16`` values per run and generation), held on
    the host.
    """
    p = 2 * pop_size
    per_run = 12 * p * p + p * (4 * n_var + n_obj + n_con + eval_floats)
    history = generations * (16 + 2 * n_obj)
    return 4 * runs * (per_run + history)


def available_memory() -> int:
    """Bytes this process may still use: the host's available memory, or, once JAX runs on
    an accelerator, that device's memory limit if it is smaller."""
    avail = None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 62  # unknown: let the sizes through
    if "jax" in sys.modules:  # only if JAX is already up: this check must not start it
        try:
            import jax

            dev = jax.local_devices()[0]
            stats = dev.memory_stats() if dev.platform != "cpu" else None
            if stats and stats.get("bytes_limit"):
                avail = min(avail, int(stats["bytes_limit"]) - int(stats.get("bytes_in_use", 0)))
        except Exception:  # noqa: BLE001 - the device limit is a refinement only
            pass
    return avail


def _gb(n: float) -> str:
    return f"{n / 1e9:.3g} GB"


def check_memory(runs: int, pop_size: int, generations: int, n_var: int, scenario: Any = None,
                 available: int | None = None) -> int:
    """Raise :class:`InputError` when the sweep's :func:`memory_estimate` exceeds the
    available memory; the field named is the size furthest above its default (for a
    scenario, its waypoint and sample counts, its zones and its polygon vertices count too).
    Returns the estimate."""
    extra = 0 if scenario is None else _eval_floats(scenario)
    need = memory_estimate(runs, pop_size, generations, n_var, extra)
    have = available_memory() if available is None else available
    if need <= have:
        return need
    ratios = {k: v / DEFAULT_SIZES[k] for k, v in
              (("runs", runs), ("pop_size", pop_size), ("generations", generations))}
    if scenario is not None:
        safe = scenario.constraint_model == "safe"
        ratios["scenario path.n_waypoints"] = scenario.n_waypoints / 20
        ratios["scenario path.n_samples_safe" if safe else "scenario path.n_samples"] = (
            (scenario.n_samples_safe if safe else scenario.n_samples) / 20)
        ratios["scenario zones"] = int(np.shape(scenario.zones_r)[0]) / 8
        # 64 vertices: scenario3's 8 zones as octagons.
        ratios["scenario polygon zones (vertices)"] = _poly_vertices(scenario) / 64
    field = max(ratios, key=ratios.get)
    raise InputError(field, f"the sweep needs about {_gb(need)} of memory and {_gb(have)} is "
                            f"available (runs {runs}, pop_size {pop_size}, generations {generations}); lower it")


def with_model(scenario, constraint_model: str | None = None, literal_g3: bool | None = None):
    """``scenario`` with another constraint model (``"paper"`` / ``"safe"``) or g3 reading."""
    import dataclasses

    from uavjax.scenarios import check_model

    changes = {}
    if constraint_model is not None:
        changes["constraint_model"] = check_model(constraint_model)
    if literal_g3 is not None:
        changes["literal_g3"] = bool(literal_g3)
    return dataclasses.replace(scenario, **changes) if changes else scenario


def as_problem(problem: Any, constraint_model: str | None = None) -> Problem:
    """A :class:`Problem` from a Problem, a scenario pytree, a scenario name or a TOML path.

    Planning defaults to the ``"safe"`` model (its feasible paths pass ``certify``): a
    built-in name gives the safe scenario, a file its own ``constraint_model`` (safe unless
    it says ``"paper"``), a :class:`~uavjax.scenarios.Scenario` the model it carries;
    ``constraint_model`` overrides all three.
    """
    if isinstance(problem, Problem):
        return problem
    from uavjax import scenarios
    from uavjax.algorithms.uav import UAVProblem

    if constraint_model is not None:
        scenarios.check_model(constraint_model)
    if isinstance(problem, str):
        if scenarios.is_file_name(problem):
            scen = with_model(scenarios.load(problem), constraint_model)
        else:
            scen = scenarios.get(problem, constraint_model=constraint_model or "safe")
        return UAVProblem(scen)
    if isinstance(problem, scenarios.Scenario):
        scenarios.check(problem)
        return UAVProblem(with_model(problem, constraint_model))
    raise TypeError(
        f"optimize needs a Problem, a Scenario, a scenario name or a .toml path, got {type(problem).__name__}"
    )


def problem_fingerprint(prob: Problem) -> str:
    """A hash of a problem's box and of its ``evaluate``'s code (bytecode, constants, names),
    so that a checkpoint is not resumed under another box or another function. Values that
    ``evaluate`` closes over are not seen: what should be checked belongs in ``data``."""
    h = hashlib.sha256()
    for bound in (prob.lower, prob.upper):
        h.update(np.asarray(bound, np.float32).tobytes())
    fn = getattr(prob, "_evaluate", None)
    fn = getattr(fn, "func", fn)  # a functools.partial: its function
    code = getattr(fn, "__code__", None)
    if code is None:
        h.update(type(fn).__qualname__.encode())
    else:
        _hash_code(h, code)
    return h.hexdigest()[:16]


def _hash_code(h, code) -> None:
    # Nested functions are code objects among the constants, whose repr holds an address.
    h.update(code.co_code)
    h.update(repr((code.co_names, code.co_qualname)).encode())
    for c in code.co_consts:
        if hasattr(c, "co_code"):
            _hash_code(h, c)
        else:
            h.update(repr(c).encode())


def data_fingerprint(data: Any) -> str | None:
    """A hash of a problem's data (array bytes, shapes, dtypes and static fields; a
    scenario's name left out), or ``None`` without data: a checkpoint made under other data
    is refused on resume."""
    if data is None:
        return None
    import dataclasses

    import jax

    if hasattr(data, "seeds") and hasattr(data, "scenario"):  # a seeded problem's data
        data = (dataclasses.replace(data.scenario, name=""), data.seeds)
    elif dataclasses.is_dataclass(data) and hasattr(data, "name"):
        data = dataclasses.replace(data, name="")
    leaves, treedef = jax.tree_util.tree_flatten(data)
    h = hashlib.sha256(str(treedef).encode())
    for leaf in leaves:
        a = np.asarray(leaf)
        h.update(f"{a.dtype}{a.shape}".encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def evaluate(paths: Any, scenario: Any):
    """:func:`uavjax.problem.evaluate` of user-given paths ``(..., N_w, 3)``, refusing
    non-finite coordinates and paths whose shape does not match the scenario's ``N_w``."""
    from uavjax import problem as uav_problem
    from uavjax.scenarios import Scenario

    if not isinstance(scenario, Scenario):
        raise InputError("scenario", f"must be a Scenario (uavjax.scenarios.get or load), got "
                                     f"{type(scenario).__name__}")
    p = check_paths(paths, scenario)
    same = np.all(p[..., 0, :] == p[..., -1, :], axis=-1)
    if np.any(same):  # f1 is the length over the start-end distance: 0/0 came out as 0, the best
        idx = tuple(int(i) for i in np.argwhere(same)[0])
        raise InputError("paths", f"path {idx} ends where it starts: f1, its length over the "
                                  "distance from start to end, is undefined")
    return uav_problem.evaluate(p, scenario)


def check_paths(paths: Any, scenario: Any, field: str = "paths") -> np.ndarray:
    """``paths`` as a float32 array ``(..., N_w, 3)``; :class:`InputError` on a wrong shape,
    a complex or boolean array, or a NaN / infinite coordinate or one beyond the model's
    1e9 (the kernel clips there; the index of the first is given)."""
    from uavjax.paths import not_real
    from uavjax.problem import _BIG

    kind = not_real(paths)
    if kind:
        raise InputError(field, f"must be real numbers, got an array of {kind}")
    try:
        a = np.asarray(paths, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InputError(field, f"not an array of numbers ({short(str(e))})") from None
    nw = scenario.n_waypoints
    if a.ndim < 2 or a.shape[-2:] != (nw, 3):
        raise InputError(field, f"must have shape (..., {nw}, 3), got {a.shape}")
    bad = ~np.isfinite(a) | (np.abs(a) > _BIG)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(field, f"coordinate {idx} is {float(a[idx])!r}: NaN, infinite and "
                                f"beyond +-{_BIG:g} coordinates are refused")
    return a.astype(np.float32)


def with_init(problem: Problem, init: str, pop_size: int) -> Problem:
    """``problem`` with the initial population ``init`` (``"seeded"`` or ``"paper"``) for a
    population of ``pop_size``; a generic (non-UAV) problem is returned as it is."""
    from uavjax.algorithms import seeding
    from uavjax.algorithms.uav import UAVProblem

    if init not in seeding.INITS:
        raise ValueError(f"init must be one of {', '.join(seeding.INITS)}, got {init!r}")
    if not isinstance(problem, UAVProblem):
        return problem
    if init == "seeded":
        return seeding.seeded(problem, pop_size)
    return problem if problem.seeds is None else problem.with_seeds(None)


def optimize(
    problem: Any,
    algorithm: str | None = None,
    pop_size: int = 100,
    generations: int = 500,
    runs: int = 30,
    seed: int = 0,
    *,
    hv_ref: Any = "auto",
    progress: Callable[[int, int], None] | None = None,
    report_every: int | None = None,
    chunk: int | None = None,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    constraint_model: str | None = None,
    keys: Any = None,
    init: str = "seeded",
    **options: Any,
) -> Result:
    """Run ``runs`` independent runs of ``algorithm`` on ``problem``, vmapped, in one compile.

    Args:
      problem: a :class:`Problem`, or a UAV scenario (a name such as ``"scenario3"``, a
        ``.toml`` path or a :class:`~uavjax.scenarios.Scenario`), for which the UAV problem
        with the paper's variation is built.
      algorithm: registered name (``uavjax.algorithms_list()``); default ``"ansga3-pps"`` for
        a scenario and ``"nsga3"`` for a generic problem.
      pop_size, generations, runs, seed: sizes and base seed (run ``i`` uses
        ``fold_in(PRNGKey(seed), i)``); checked by :func:`check_sizes` and
        :func:`check_memory` before anything is built.
      hv_ref: reference point of the per-generation HV record; ``"auto"`` = (3.5, 3.5) for a
        scenario (f2's 3.5 in km: 3500 for a scenario in metres) and none for a generic
        problem; ``None`` = no HV record.
      progress: ``progress(done, total)`` (two ints) called every generation from the
        compiled loop.
      report_every: call ``progress`` from the host every ``report_every`` generations
        instead (at most; exactly when it divides ``chunk``): the loop then has no host
        callback, so the persistent compilation cache keeps it for the next process (as the
        CLI does, with 10). The same results.
      chunk, checkpoint_dir, resume: advance in chunks, checkpoint after each, resume (the
        checkpoint records a fingerprint of the settings, the keys, the problem's box, its
        ``evaluate``'s code and its data: a resume under any other is refused, naming what
        differs; values ``evaluate`` closes over are not seen, so pass them as ``data``).
      constraint_model: ``"paper"`` or ``"safe"`` for a scenario; planning defaults to
        ``"safe"`` (see :func:`as_problem`).
      keys: explicit per-run keys ``(runs, 2)``, e.g. a slice of
        ``uavjax.engine.runner.run_keys(seed, total)`` when hosts split one sweep; the
        result's settings then record ``seed = None`` and a hash of the keys.
      init: initial population of a scenario: ``"seeded"`` (default: a few members from
        geometric routes around the zones, :mod:`uavjax.algorithms.seeding`, the rest as the
        paper draws them) or ``"paper"`` (uniform in the box, Shen et al.). A generic
        problem has no map: both give the uniform sample.
      **options: algorithm options (e.g. ``F``, ``local_rate``, ``tc_ratio``), each checked
        before compiling; docs/options.md lists them with their ranges.

    A second call with the same settings reuses the compiled sweep in this process: for a
    scenario whatever its map (the map is data); for a generic :class:`Problem`, on the same
    object (its ``evaluate`` is code the program holds), whatever the seed or keys.

    Raises:
      InputError: a size, the seed or the scenario is out of range.
    """
    runs, pop_size, generations, seed, chunk = check_sizes(runs, pop_size, generations, seed, chunk)
    check_callbacks(progress, checkpoint_dir, resume)
    prob = as_problem(problem, constraint_model)
    is_uav, algorithm, hv_ref = _defaults(prob, algorithm, hv_ref)
    if constraint_model is not None and not is_uav:
        raise InputError("constraint_model", "applies to UAV scenarios only, not to a generic Problem")
    hv_ref = check_hv_ref(hv_ref, prob.n_obj)
    check_memory(runs, pop_size, generations, prob.n_var, prob.scenario if is_uav else None)
    prob = with_init(prob, init, pop_size)
    alg = _built(algorithm, prob, pop_size, generations, options)
    return run_algorithm(alg, generations, runs, seed, keys=keys, hv_ref=hv_ref, progress=progress,
                         report_every=report_every, chunk=chunk, checkpoint_dir=checkpoint_dir, resume=resume,
                         settings=_settings(prob, pop_size, options, init), problem=prob)


#: Algorithms built on problems without a ``cache_key``, by problem object and settings: the
#: runner reuses a compiled sweep only for the same algorithm object on such a problem, so
#: a second ``optimize`` call on the same ``Problem`` hands it the one it built before.
_BUILT: dict = {}
_BUILT_MAX = 8


def _built(name: str, prob: Problem, pop_size: int, generations: int, options: dict):
    """``registry.build(name, prob, pop_size, generations, **options)``, the same object as
    last time for the same (unchanged) problem object and settings."""
    if getattr(prob, "cache_key", None) is not None:  # the runner shares its sweeps by key
        return registry.build(name, prob, pop_size, generations, **options)
    try:
        key = (id(prob), name, pop_size, generations, tuple(sorted(options.items())))
        hash(key)
    except TypeError:  # an unhashable option (an array): built afresh
        return registry.build(name, prob, pop_size, generations, **options)
    hit = _BUILT.get(key)
    if hit is not None and hit[0] is prob:  # the entry holds prob, so its id is not reused
        return hit[1]
    alg = registry.build(name, prob, pop_size, generations, **options)
    if len(_BUILT) >= _BUILT_MAX:
        _BUILT.pop(next(iter(_BUILT)))
    _BUILT[key] = (prob, alg)
    return alg


def _defaults(prob: Problem, algorithm: str | None, hv_ref: Any) -> tuple[bool, str, Any]:
    """Whether ``prob`` is a UAV scenario, and the algorithm and HV reference point that
    :func:`optimize` takes for ``None`` and ``"auto"``: ANSGA-III-PPS and the paper's
    reference point for a scenario, NSGA-III and no HV record for a generic problem."""
    from uavjax.algorithms.uav import UAVProblem
    from uavjax.algorithms.uav import hv_ref as scenario_ref

    is_uav = isinstance(prob, UAVProblem)
    if algorithm is None:
        algorithm = "ansga3-pps" if is_uav else "nsga3"
    if hv_ref == "auto":
        hv_ref = scenario_ref(prob.scenario) if is_uav else None
    return is_uav, algorithm, hv_ref


def _settings(prob: Problem, pop_size: int, options: dict, init: str) -> dict:
    """What the result records of how it was made: the problem, the population size, the
    algorithm's options, the fingerprint of the problem's data, and for a scenario its
    constraint model, g3 reading, initial population and number of seeded members."""
    from uavjax.algorithms.uav import UAVProblem

    settings = {"problem": prob.name, "problem_fingerprint": problem_fingerprint(prob),
                "pop_size": pop_size, "options": options}
    fp = data_fingerprint(prob.data)
    if fp is not None:
        settings["data_fingerprint"] = fp
    if isinstance(prob, UAVProblem):
        scen = prob.scenario
        settings.update(constraint_model=scen.constraint_model, literal_g3=scen.literal_g3,
                        init=init, seeds=0 if prob.seeds is None else int(prob.seeds.shape[0]))
    return settings
