"""Checks of the sizes, seed and callbacks a caller hands the engine, and the error they raise.

The engine's entry points (:func:`uavjax.engine.registry.build`,
:func:`uavjax.engine.runner.run_algorithm`) run these before anything is built or compiled,
so that code calling the engine directly gets the same one-line error as
:func:`uavjax.optimize` and the command line, which call them too: a float where an integer
belongs is refused (not truncated), and a seed that a 32-bit key would alias is refused.
"""

from __future__ import annotations

import inspect
import os
from typing import Any

import numpy as np

#: The seed becomes a 32-bit key: larger or negative seeds would alias others.
SEED_MAX = 2**32 - 1
#: Generation counters are int32 inside the compiled loop.
GENERATIONS_MAX = 2**30
#: The smallest sizes an algorithm can run with.
MIN_SIZES = {"runs": 1, "pop_size": 4, "generations": 1, "chunk": 1, "report_every": 1}


class InputError(ValueError):
    """Bad input: ``field`` names what is wrong (``"runs"``, ``"scenario.start"``...)."""

    def __init__(self, field: str, what: str) -> None:
        super().__init__(f"{field}: {what}")
        self.field = field
        self.what = what

    def __reduce__(self):
        # Rebuilt from its two fields, so that it crosses a process pool as itself.
        return (type(self), (self.field, self.what))


def short(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to about ``limit`` characters, so that a message stays one
    readable line whatever the user passed."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def is_integer(value: Any) -> bool:
    """A Python or NumPy integer, not a bool (``True`` is an ``int`` to Python)."""
    return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))


def is_real_number(value: Any) -> bool:
    """A Python or NumPy real scalar, not a bool (nor a string, an array or a complex)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_size(label: str, value: Any, optional: bool = False) -> int | None:
    """``value`` as a Python int (a NumPy integer would not pass through ``json``), or
    :class:`InputError` unless it is an integer of at least ``MIN_SIZES[label]``
    (``generations`` also at most :data:`GENERATIONS_MAX`); ``None`` passes when
    ``optional``."""
    if optional and value is None:
        return None
    if not is_integer(value):
        raise InputError(label, f"must be an integer, got {short(value)}")
    if value < MIN_SIZES[label]:
        raise InputError(label, f"must be >= {MIN_SIZES[label]}, got {value}")
    if label == "generations" and value > GENERATIONS_MAX:
        raise InputError("generations", f"must be <= {GENERATIONS_MAX}, got {value}")
    return int(value)


def check_seed(seed: Any) -> int:
    """``seed`` as a Python int, or :class:`InputError` unless it is an integer in
    ``0..SEED_MAX``."""
    if not is_integer(seed):
        raise InputError("seed", f"must be an integer, got {short(seed)}")
    if not 0 <= seed <= SEED_MAX:
        raise InputError("seed", f"must lie in 0..{SEED_MAX} (the key takes a 32-bit seed), "
                                 f"got {short(seed, 40)}")
    return int(seed)


def check_callbacks(progress: Any, checkpoint_dir: Any, resume: Any) -> None:
    """Raise :class:`InputError` unless ``progress`` is callable (or ``None``),
    ``checkpoint_dir`` a path (or ``None``) and ``resume`` a bool."""
    if progress is not None and not callable(progress):
        raise InputError("progress", f"must be callable as progress(done, total), got {short(progress)}")
    if progress is not None:
        try:
            inspect.signature(progress).bind(0, 0)
        except TypeError:  # it would fail in the loop's first report, after the compile
            raise InputError("progress", f"must take two arguments (done, total), got "
                                         f"{short(progress)} with signature {inspect.signature(progress)}") from None
        except ValueError:  # no signature to read (some builtins): left to the call
            pass
    if checkpoint_dir is not None and not isinstance(checkpoint_dir, (str, os.PathLike)):
        raise InputError("checkpoint_dir", f"must be a path, got {short(checkpoint_dir)}")
    if not isinstance(resume, (bool, np.bool_)):
        raise InputError("resume", f"must be True or False, got {short(resume)}")


def check_sweep(generations: Any, runs: Any, seed: Any, chunk: Any, report_every: Any,
                progress: Any, checkpoint_dir: Any, resume: Any) -> tuple:
    """Every argument of a sweep the runner takes besides the algorithm and its data; returns
    ``(generations, runs, seed, chunk, report_every)`` as Python ints (or ``None``)."""
    sizes = (check_size("generations", generations), check_size("runs", runs), check_seed(seed),
             check_size("chunk", chunk, optional=True),
             check_size("report_every", report_every, optional=True))
    check_callbacks(progress, checkpoint_dir, resume)
    return sizes


def check_hv_ref(hv_ref: Any, n_obj: int | None) -> np.ndarray | None:
    """``hv_ref`` as finite float32 numbers, ``n_obj`` of them when ``n_obj`` is known (or
    ``None``), else :class:`InputError`."""
    if hv_ref is None:
        return None
    what = "finite numbers" if n_obj is None else f"{n_obj} finite numbers (one per objective)"
    try:
        ref = np.asarray(hv_ref, np.float64)
    except (TypeError, ValueError):
        raise InputError("hv_ref", f"must be {what}, got {short(hv_ref)}") from None
    shape_ok = ref.ndim == 1 and ref.size >= 1 and (n_obj is None or ref.shape == (n_obj,))
    if not shape_ok or not np.all(np.isfinite(ref.astype(np.float32))):
        raise InputError("hv_ref", f"must be {what}, got {short(hv_ref)}")
    return ref.astype(np.float32)
