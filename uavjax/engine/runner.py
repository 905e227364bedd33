"""One runner for every algorithm: ``lax.scan`` over generations, ``vmap`` over runs.

Run ``i`` of a sweep uses the key ``fold_in(PRNGKey(seed), i)``, whatever runs beside it: a
sweep of 30 runs and a single run with the same key draw the same random numbers. Their bits
agree only as far as float32 rounding does: XLA picks its kernels by the batch's shape, and
with them whether a product is fused into the sum that follows it, so the same run in a batch
of another size can differ by a float32 step, which the search then amplifies (on scenario 3's
ANSGA-III-PPS at XLA's default level, one generation's offspring of 15 runs differed from the
same 15 runs' in a 30-run batch in 17 altitudes). Inside a run, generation ``t`` draws its
randomness from ``fold_in(run_key, t)``, and every chunk runs the same program, so advancing
in chunks (for progress reports and checkpoints) gives exactly the result of one uninterrupted
scan, and a resumed sweep ends where an uninterrupted one does. A call of one generation runs
a loop of two trips, the second masked: XLA inlines a loop of one trip into its surroundings,
where the step can fuse and round otherwise (seen at optimisation level 0: chunks of one
differed from one scan by 0.37 in a decision).

The loop is compiled once per configuration (ahead of time, so compile and run time are
measured apart); chunks of a fixed length reuse that one executable, the last one masking the
generations past the end. When several devices are present the run axis is sharded over them
(runs padded to a multiple of the device count). Each device then computes its share of the
runs as a smaller batch, so the result is the unsharded sweep's where the batch's shape does
not change XLA's kernels (a small problem is tested bit for bit), and otherwise the same runs
up to that rounding.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from uavjax.engine.core import Algorithm, Population, Problem
from uavjax.engine.inputs import InputError, check_hv_ref, check_sweep, short
from uavjax.provenance import atomic_write_npz


@dataclasses.dataclass
class Result:
    """What a sweep of independent runs returns (host NumPy arrays).

    Attributes:
      algorithm: registry name.
      decisions: ``(runs, N, D)`` final population.
      objectives: ``(runs, N, M)``.
      constraints: ``(runs, N, G)`` raw ``g`` (``<= 0`` satisfied).
      cv: ``(runs, N)``.
      history: per-generation records, each ``(runs, generations, ...)``: ``ideal``, ``nadir``,
        ``feasible_ratio``, ``hv`` (when an HV reference was given) and the algorithm's own
        (``epsilon``, ``push``, ``stage``...).
      settings: the configuration (seed, runs, pop_size, generations, options).
      compile_time: seconds spent compiling (0 when the executable came from the cache).
      run_time: seconds spent running generations (excluding compile).
      aux: the problem's per-member auxiliary arrays of the final population, or ``None``.
    """

    algorithm: str
    decisions: np.ndarray
    objectives: np.ndarray
    constraints: np.ndarray
    cv: np.ndarray
    history: dict[str, np.ndarray]
    settings: dict[str, Any]
    compile_time: float
    run_time: float
    aux: Any = None

    @property
    def feasible(self) -> np.ndarray:
        """``(runs, N)`` bool: members with ``cv <= 0``."""
        return self.cv <= 0.0


def run_keys(seed: int, runs: int) -> jax.Array:
    """The per-run keys of a sweep: ``fold_in(PRNGKey(seed), i)`` for ``i < runs``."""
    base = jax.random.PRNGKey(seed)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(runs, dtype=jnp.uint32))


def _generic_record(pop: Population, hv_ref: np.ndarray | None) -> dict:
    rec = {
        # NaN-free: a member the problem could not evaluate has no place in either.
        "ideal": jnp.nanmin(pop.f, axis=0),
        "nadir": jnp.nanmax(pop.f, axis=0),
        "feasible_ratio": jnp.mean((pop.cv <= 0.0).astype(jnp.float32)),
    }
    if hv_ref is not None:
        from uavjax.metrics import platemo_hv

        if np.shape(hv_ref) != pop.f.shape[-1:]:  # a static shape: refused while tracing
            raise InputError("hv_ref", f"must be {pop.f.shape[-1]} finite numbers (one per "
                                       f"objective), got {np.asarray(hv_ref).tolist()}")
        rec["hv"] = platemo_hv(pop.f, pop.cv, jnp.asarray(hv_ref, jnp.float32))
    return rec


class _Checkpoint:
    """Atomic checkpoints of the sweep state after each chunk."""

    def __init__(self, directory: str, settings: dict) -> None:
        if os.path.exists(directory) and not os.path.isdir(directory):
            raise InputError("checkpoint_dir", f"{short(os.fspath(directory))} is a file, not a folder")
        self.directory = directory
        self.fingerprint = _fingerprint(settings)
        # Kept beside the fingerprint, so that a refused resume can say what differs.
        self.settings = json.loads(json.dumps(settings, sort_keys=True, default=str))
        self.path = os.path.join(directory, "checkpoint.npz")

    def save(self, t: int, state: Any, history: list[dict]) -> None:
        leaves = jax.tree_util.tree_leaves(state)
        arrays = {f"state_{i}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
        if history:
            hist = {k: np.concatenate([h[k] for h in history], axis=1) for k in history[0]}
            arrays.update({f"hist_{k}": v for k, v in hist.items()})
        os.makedirs(self.directory, exist_ok=True)  # at the first save: a refused call makes none
        meta = json.dumps({"t": t, "fingerprint": self.fingerprint, "n_leaves": len(leaves),
                           "settings": self.settings})
        atomic_write_npz(self.path, compress=False, meta=np.frombuffer(meta.encode(), dtype=np.uint8),
                         **arrays)

    def check(self) -> None:
        """Refuse, before anything compiles, a resume without a checkpoint or under other
        settings."""
        if not os.path.exists(self.path):
            raise FileNotFoundError(f"no checkpoint to resume in {self.directory!r}")
        with np.load(self.path) as data:
            self._check_settings(json.loads(bytes(data["meta"]).decode()))

    def _check_settings(self, meta: dict) -> None:
        if meta["fingerprint"] == self.fingerprint:
            return
        saved = meta.get("settings")
        differ = ("" if not isinstance(saved, dict) else " (differing: " + ", ".join(
            sorted(k for k in set(saved) | set(self.settings)
                   if saved.get(k) != self.settings.get(k))) + ")")
        raise ValueError(
            f"checkpoint in {self.directory!r} was made with other settings{differ}; "
            "resume with the same algorithm, sizes, seed (or keys), options, problem "
            "(box and evaluate function) and problem data"
        )

    def load(self, template: Any) -> tuple[int, Any, list[dict]]:
        """The checkpoint's state, after :meth:`check` (which ``run_algorithm`` calls before
        compiling) has found it there and made under these settings."""
        with np.load(self.path) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            treedef = jax.tree_util.tree_structure(template)
            leaves = [data[f"state_{i}"] for i in range(meta["n_leaves"])]
            hist = {k[5:]: data[k] for k in data.files if k.startswith("hist_")}
        _check_fits(self.path, meta["t"], leaves, hist, jax.tree_util.tree_leaves(template))
        state = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(v) for v in leaves])
        return meta["t"], state, ([hist] if hist else [])


def _check_fits(path: str, t: int, leaves: list, hist: dict, template: list) -> None:
    """An error naming the first array of a checkpoint whose count, shape or dtype is not the
    sweep's (a damaged or edited file would otherwise fail inside the compiled program)."""
    def bad(what: str) -> ValueError:
        return ValueError(f"checkpoint {path!r} does not fit this sweep: {what}; delete it to "
                          "restart the sweep")

    if len(leaves) != len(template):
        raise bad(f"it holds {len(leaves)} state arrays, the sweep has {len(template)}")
    for i, (v, want) in enumerate(zip(leaves, template, strict=True)):
        if tuple(v.shape) != tuple(want.shape) or v.dtype != want.dtype:
            raise bad(f"state_{i} is {v.dtype}{list(v.shape)}, expected {want.dtype}{list(want.shape)}")
    runs = template[0].shape[0] if template and template[0].shape else None
    for k, v in hist.items():
        if v.ndim < 2 or v.shape[1] != t or (runs is not None and v.shape[0] != runs):
            raise bad(f"hist_{k} has shape {list(v.shape)}, expected [{runs}, {t}, ...] "
                      f"(runs, generations done)")


def _fingerprint(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _mesh_for(runs: int):
    # This process's own devices: hosts that split a sweep each run their own slice of keys.
    devices = jax.local_devices()
    if len(devices) <= 1:
        return None, runs
    from jax.sharding import Mesh  # noqa: PLC0415

    n = len(devices)
    padded = -(-runs // n) * n
    return Mesh(np.array(devices), ("runs",)), padded


#: Compiled sweeps kept in this process, keyed by configuration (see `_executable_key`); each
#: entry also holds the algorithm it was compiled for.
_EXECUTABLES: dict = {}
_MAX_EXECUTABLES = 16


def _executable_key(algorithm, problem, settings, chunk, hv_ref, progress, runs, padded, leaves,
                    mesh):
    """A key under which a compiled sweep can be reused.

    A problem that declares a ``cache_key`` fixes its code by it (its data is an argument), so
    every algorithm of that name built on such a problem shares the compiled sweep; the
    settings it names in ``data_settings`` are carried by that data and left out of the key.
    Otherwise only the same algorithm object (the same functions) reuses it: the key then holds
    its ``id``, and :func:`_compiled` checks that the entry was made for that very object. The
    seed is data too (the keys), so it is left out.
    """
    pkey = getattr(problem, "cache_key", None) if problem is not None else None
    owner = ("problem", pkey) if pkey is not None else ("algorithm", id(algorithm))
    # The seed enters as keys, the problem's name and data as arguments: none changes the program.
    data_settings = tuple(getattr(problem, "data_settings", ())) if pkey is not None else ()
    config = {k: v for k, v in settings.items()
              if k not in ("seed", "keys", "problem", "data_fingerprint", "problem_fingerprint",
                           *data_settings)}
    ref = None if hv_ref is None else tuple(np.asarray(hv_ref).tolist())
    shapes = None if leaves is None else tuple((np.shape(a), str(jnp.asarray(a).dtype)) for a in leaves)
    # The devices it runs on: a sharded and an unsharded sweep of one configuration in one
    # process are two programs.
    devices = None if mesh is None else tuple(d.id for d in mesh.devices.flat)
    return (owner, _fingerprint(config), chunk, ref, progress is not None, runs, padded,
            devices, shapes)


def _sweep_functions(algorithm: Algorithm, generations: int, chunk: int, hv_ref, data_def,
                     with_progress: bool):
    """``init(init_keys, leaves)`` and ``advance(state, t, keys, leaves, listener)``, the two
    functions the runner compiles; ``leaves`` are the problem's data as a list of leaves."""

    def data_of(leaves):
        return None if data_def is None else jax.tree_util.tree_unflatten(data_def, leaves)

    def record(state):
        rec = jax.vmap(lambda p: _generic_record(p, hv_ref))(jax.vmap(algorithm.population)(state))
        rec.update(jax.vmap(algorithm.record)(state))
        return rec

    def init(init_keys, leaves):
        return jax.vmap(algorithm.init, in_axes=(0, None))(init_keys, data_of(leaves))

    # XLA inlines a loop of one trip into its surroundings, where the step fuses and rounds
    # otherwise than in a loop: one-generation calls run a loop of two, the second skipped.
    length = max(chunk, 2)

    def advance(state, t, keys, leaves, listener):
        data = data_of(leaves)
        t_end = t + chunk

        def body(carry, _):
            state, t = carry
            gen_keys = jax.vmap(lambda k: jax.random.fold_in(k, t))(keys)
            new = jax.vmap(algorithm.step, in_axes=(0, 0, None))(state, gen_keys, data)
            live = t < generations  # the last chunk may run past the end: keep the state there
            if length > chunk:
                live = live & (t < t_end)
            state = jax.lax.cond(live, lambda: new, lambda: state)
            if with_progress:
                jax.lax.cond(live, lambda: jax.debug.callback(_report, listener, t, generations),
                             lambda: None)
            return (state, t + 1), record(state)

        (state, _), hist = jax.lax.scan(body, (state, t), None, length=length)
        return state, jax.tree_util.tree_map(lambda a: jnp.swapaxes(a[:chunk], 0, 1), hist)

    return init, advance


#: Progress functions of the sweeps now running, by listener number. The compiled loop
#: passes its listener number (an argument, not a constant) to :func:`_report`, so that one
#: cached executable reports to whichever caller runs it.
#: Each entry also says whether the function's error waits for the end of the chunk (a sharded
#: sweep's, see :func:`_listening`).
_LISTENERS: dict[int, tuple[Callable[[int, int], None], bool]] = {}
_NEXT_LISTENER = itertools.count(1)
#: The error each listener's progress function raised, until the host raises it.
_RAISED: dict[int, BaseException] = {}


@contextlib.contextmanager
def _listening(progress, defer: bool):
    """A fresh listener number, with ``progress`` listening under it for the block.

    ``defer``: an error of ``progress`` is not raised inside the compiled loop but kept and
    raised by the host when the chunk ends. A sharded sweep needs it: the callback runs for
    one device, and if it raised, that device's computation would stop while the others wait
    for it in a collective until XLA aborts the process."""
    listener = next(_NEXT_LISTENER)
    if progress is not None:
        _LISTENERS[listener] = (progress, defer)
    try:
        yield listener
    finally:
        _LISTENERS.pop(listener, None)
        _RAISED.pop(listener, None)


def _report(listener, t, generations: int) -> None:
    key = int(listener)
    entry = _LISTENERS.get(key)
    if entry is None or key in _RAISED:  # after an error, the rest of the chunk reports nothing
        return
    fn, defer = entry
    try:
        fn(int(t) + 1, int(generations))
    except BaseException as e:
        _RAISED[key] = e
        if not defer:
            raise  # stops the computation now; the host raises ``e`` itself (_raise_reported)


def _raise_reported(listener: int) -> None:
    """Raise the error the progress function raised during the chunk, if it did: the
    caller's own exception, not XLA's report of a failed callback."""
    entry = _LISTENERS.get(listener)
    if entry is not None and entry[1]:
        jax.effects_barrier()  # every report of the chunk has been made
    err = _RAISED.pop(listener, None)
    if err is not None:
        raise err


def _compile(init_fn, advance_fn, init_keys, keys, leaves, mesh):
    """Lower and compile ``init`` and ``advance`` (the state's shapes taken from the lowered
    ``init``, so that it is traced once)."""
    run_sharding = None if mesh is None else NamedSharding(mesh, PartitionSpec("runs"))
    if mesh is not None:  # every leaf of the state and the history is split along the runs
        init_j = jax.jit(init_fn, out_shardings=run_sharding)
        advance_j = jax.jit(advance_fn, out_shardings=(run_sharding, run_sharding))
    else:
        init_j = jax.jit(init_fn)
        advance_j = jax.jit(advance_fn)
    init_l = init_j.lower(init_keys, leaves)
    # The state's shapes come from the lowered init (no second trace of it).
    state_shape = jax.tree_util.tree_map(
        lambda a: jax.ShapeDtypeStruct(a.shape, a.dtype, sharding=run_sharding), init_l.out_info)
    advance_l = advance_j.lower(state_shape, jnp.int32(0), keys, leaves, jnp.int32(0))
    return init_l.compile(), advance_l.compile(), state_shape


def _compiled(algorithm, cache_key, compile_args: tuple, functions: Callable[[], tuple]):
    """The compiled ``(init, advance, state_shape)``: from this process's cache when
    ``cache_key`` is there (made for this algorithm object where the key names one), else
    compiled and kept."""
    entry = _EXECUTABLES.get(cache_key)
    if entry is not None and (cache_key[0][0] == "problem" or entry[0] is algorithm):
        return entry[1]
    compiled = _compile(*functions(), *compile_args)
    if len(_EXECUTABLES) >= _MAX_EXECUTABLES and cache_key not in _EXECUTABLES:
        _EXECUTABLES.pop(next(iter(_EXECUTABLES)))
    _EXECUTABLES[cache_key] = (algorithm, compiled)
    return compiled


def _sweep_keys(keys, seed: int, runs: int, padded: int, mesh):
    """The per-run keys, padded with copies of the last one, and the keys of ``init``."""
    if keys is None:
        keys = run_keys(seed, runs)
    else:
        dtype = getattr(keys, "dtype", None)
        if dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
            raise ValueError("keys: must be raw key data (runs, 2) uint32: pass jax.random.key_data(keys)")
        keys = jnp.asarray(keys)
        if keys.dtype != jnp.uint32 or keys.shape != (runs, 2):
            rows = (f"; runs is {runs}: give runs = its number of rows"
                    if keys.ndim == 2 and keys.shape[0] != runs else "")
            raise ValueError(f"keys: must be uint32 of shape ({runs}, 2) (e.g. a slice of "
                             f"run_keys(seed, total)), got {keys.dtype} {keys.shape}{rows}")
    if padded > runs:  # the padding runs are dropped at the end
        keys = jnp.concatenate([keys, jnp.repeat(keys[-1:], padded - runs, axis=0)], axis=0)
    if mesh is not None:
        keys = jax.device_put(keys, NamedSharding(mesh, PartitionSpec("runs")))
    return keys, jax.vmap(lambda k: jax.random.fold_in(k, 0x7FFFFFFF))(keys)


def _start(ckpt, resume: bool, init_c, init_keys, leaves, state_shape, mesh, progress,
           generations: int):
    """``(t0, state, history)``: a fresh initial state, or the checkpoint's."""
    if not resume:
        return 0, init_c(init_keys, leaves), []
    if ckpt is None:
        raise ValueError("resume needs a checkpoint directory")
    t0, state, history = ckpt.load(state_shape)
    if mesh is not None:
        state = jax.device_put(state, NamedSharding(mesh, PartitionSpec("runs")))
    if progress is not None and t0 > 0:
        progress(t0, generations)
    return t0, state, history


def _advance_all(advance_c, state, t: int, generations: int, step: int, keys, leaves,
                 listener: int, ckpt, history: list[dict], save_every: int, report=None):
    """Compiled calls of ``step`` generations from ``t`` to the end, checkpointed every
    ``save_every`` generations (a multiple of ``step``) and at the end; ``report(done, total)``,
    if given, is called by the host after each call. Interrupted (Ctrl-C), it first saves the
    last generation it completed, if it has not, so that a resume loses nothing."""
    t_saved = t
    done = (t, state, history)  # one name, so that an interrupt never sees half an update
    try:
        while t < generations:
            n_live = min(step, generations - t)
            try:
                state, hist = advance_c(state, jnp.int32(t), keys, leaves, jnp.int32(listener))
                part = {k: np.asarray(v)[:, :n_live] for k, v in hist.items()}
            except Exception:
                _raise_reported(listener)
                raise
            done = (t + n_live, state, [*history, part])
            t, state, history = done
            if ckpt is not None and (t - t_saved >= save_every or t == generations):
                ckpt.save(t, state, history)
                history = [{k: np.concatenate([h[k] for h in history], axis=1) for k in history[0]}]
                done, t_saved = (t, state, history), t
            _raise_reported(listener)  # a sharded sweep's, once its chunk is saved
            if report is not None:
                report(t, generations)
    except KeyboardInterrupt:
        if ckpt is not None and done[0] > t_saved:
            ckpt.save(*done)
        raise
    return state, history


def _step_length(chunk: int, report_every: int | None, checkpoints: bool) -> int:
    """Generations per compiled call: ``chunk``, or with host reports at most
    ``report_every``: with checkpoints, the largest divisor of ``chunk`` not above it, so
    that they still fall every ``chunk`` generations."""
    if report_every is None or report_every >= chunk:
        return chunk
    if not checkpoints:
        return int(report_every)
    return max(d for d in range(1, int(report_every) + 1) if chunk % d == 0)


def _result(algorithm: Algorithm, state, history: list[dict], runs: int, settings: dict,
            compile_time: float, t_run: float) -> Result:
    pop = jax.block_until_ready(jax.vmap(algorithm.population)(state))
    jax.effects_barrier()  # every progress report of the sweep has been made
    run_time = time.perf_counter() - t_run
    hist = ({k: np.concatenate([h[k] for h in history], axis=1)[:runs] for k in history[0]}
            if history else {})
    return Result(
        algorithm=algorithm.name,
        decisions=np.asarray(pop.x)[:runs],
        objectives=np.asarray(pop.f)[:runs],
        constraints=np.asarray(pop.g)[:runs],
        cv=np.asarray(pop.cv)[:runs],
        history=hist,
        settings=settings,
        compile_time=compile_time,
        run_time=run_time,
        aux=None if pop.aux is None else jax.tree_util.tree_map(lambda a: np.asarray(a)[:runs], pop.aux),
    )


class _Sweep(NamedTuple):
    """A sweep's configuration, checked and laid out for the compiled loop."""

    settings: dict  # recorded in the result, fingerprinted for checkpoints
    chunk: int  # generations per compiled chunk
    mesh: Any  # the devices the run axis is sharded over, or None
    padded: int  # runs padded to a multiple of the device count
    keys: jax.Array  # (padded, 2) per-run keys
    init_keys: jax.Array  # (padded, 2) keys of ``init``
    hv_ref: np.ndarray | None
    leaves: list | None  # the problem's data as a list of leaves
    data_def: Any  # their tree structure
    ckpt: _Checkpoint | None


def _plan(algorithm: Algorithm, generations: int, runs: int, seed: int, keys, data, hv_ref,
          chunk: int | None, checkpoint_dir: str | None, settings: dict | None,
          shard: bool) -> _Sweep:
    """Lay the sweep out: chunk length, mesh, keys and data leaves."""
    settings = dict(settings or {})
    # The HV record's reference point too: a resume under another would mix two records.
    settings.update(algorithm=algorithm.name, runs=runs, seed=seed, generations=generations,
                    hv_ref=None if hv_ref is None else np.asarray(hv_ref, np.float32).tolist())
    chunk = (50 if checkpoint_dir else generations) if chunk is None else chunk
    chunk = min(chunk, generations)
    mesh, padded = _mesh_for(runs) if shard else (None, runs)
    given = keys is not None
    keys, init_keys = _sweep_keys(keys, seed, runs, padded, mesh)
    if given:
        # Explicit keys stand in for the seed, which is then unused: the result records (and a
        # resume checks) a hash of the keys instead.
        settings.update(seed=None, keys=hashlib.sha256(
            np.asarray(jax.device_get(keys[:runs]), np.uint32).tobytes()).hexdigest()[:16])
    # The data enters as its list of leaves: a compiled sweep then also accepts the data of
    # another problem of the same structure whose static labels (a scenario's name) differ.
    raw = algorithm.data if data is None else data
    leaves, data_def = (None, None) if raw is None else jax.tree_util.tree_flatten(raw)
    # The chunk length is left out of the fingerprint: results do not depend on it.
    ckpt = _Checkpoint(checkpoint_dir, settings) if checkpoint_dir else None
    return _Sweep(settings, chunk, mesh, padded, keys, init_keys,
                  None if hv_ref is None else np.asarray(hv_ref, np.float32), leaves, data_def,
                  ckpt)


def run_algorithm(
    algorithm: Algorithm,
    generations: int,
    runs: int = 30,
    seed: int = 0,
    *,
    keys: jax.Array | None = None,
    data: Any = None,
    hv_ref: Any = None,
    progress: Callable[[int, int], None] | None = None,
    report_every: int | None = None,
    chunk: int | None = None,
    checkpoint_dir: str | None = None,
    resume: bool = False,
    settings: dict | None = None,
    shard: bool = True,
    problem: Problem | None = None,
) -> Result:
    """Run ``runs`` independent runs of ``algorithm`` for ``generations`` generations.

    Args:
      algorithm: built :class:`~uavjax.engine.core.Algorithm`.
      generations: generations per run (>= 1).
      runs: independent runs (>= 1), vmapped.
      seed: base seed; run ``i`` uses ``fold_in(PRNGKey(seed), i)`` unless ``keys`` is given.
      keys: explicit per-run keys ``(runs, 2)`` (uint32 raw keys).
      data: the problem's data passed to ``init`` and ``step`` (default ``algorithm.data``):
        an argument of the compiled loop, not a constant.
      hv_ref: reference point for PlatEMO's normalised HV logged every generation.
      progress: ``progress(done, total)`` called from inside the compiled loop every
        generation (through ``jax.debug.callback``). An exception it raises stops the sweep
        and reaches the caller as itself: at once on one device; when the runs are sharded,
        at the end of the chunk (after its checkpoint is saved), since a device stopping
        alone would leave the others waiting in a collective.
      report_every: with ``progress``, call it from the host after every ``report_every``
        generations instead (at most; exactly, when it divides ``chunk``) and compile the loop
        without a host callback. XLA's persistent cache does not keep a program that calls
        back into Python, so every new process compiles such a sweep afresh; this one it
        keeps. The results are the same bits either way.
      chunk: generations per compiled chunk; default all at once (or 50 with checkpoints).
      checkpoint_dir: if given, the state is saved there atomically after every chunk.
      resume: continue from the checkpoint in ``checkpoint_dir``.
      settings: configuration recorded in the result (and checked on resume).
      shard: shard the run axis over the devices when more than one is present.
      problem: the problem the algorithm was built on; if it declares a ``cache_key``, the
        compiled sweep is kept and reused by calls that differ only in data and seed, whichever
        algorithm object of that name they pass (without one, only calls with this same
        ``algorithm`` object reuse it).
    """
    generations, runs, seed, chunk, report_every = check_sweep(
        generations, runs, seed, chunk, report_every, progress, checkpoint_dir, resume)
    hv_ref = check_hv_ref(hv_ref, None if problem is None else problem.n_obj)
    sweep = _plan(algorithm, generations, runs, seed, keys, data, hv_ref, chunk, checkpoint_dir,
                  settings, shard)
    if resume and sweep.ckpt is not None:
        sweep.ckpt.check()
    in_loop = progress if report_every is None else None  # the compiled loop's own reports
    step = _step_length(sweep.chunk, report_every, sweep.ckpt is not None)
    t_compile = time.perf_counter()
    init_c, advance_c, state_shape = _compiled(
        algorithm,
        _executable_key(algorithm, problem, sweep.settings, step, sweep.hv_ref, in_loop,
                        runs, sweep.padded, sweep.leaves, sweep.mesh),
        (sweep.init_keys, sweep.keys, sweep.leaves, sweep.mesh),
        lambda: _sweep_functions(algorithm, generations, step, sweep.hv_ref,
                                 sweep.data_def, in_loop is not None))
    compile_time = time.perf_counter() - t_compile

    t_run = time.perf_counter()
    with _listening(in_loop, defer=sweep.mesh is not None) as listener:
        t0, state, history = _start(sweep.ckpt, resume, init_c, sweep.init_keys, sweep.leaves,
                                    state_shape, sweep.mesh, progress, generations)
        if progress is not None and in_loop is None and t0 == 0:
            progress(0, generations)  # the host's reports start with the sweep, as a resume's do
        state, history = _advance_all(advance_c, state, t0, generations, step, sweep.keys,
                                      sweep.leaves, listener, sweep.ckpt, history, sweep.chunk,
                                      None if in_loop is not None else progress)
        return _result(algorithm, state, history, runs, sweep.settings, compile_time, t_run)
