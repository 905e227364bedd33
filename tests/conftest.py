"""Shared test set-up: fast compiles, and one persistent XLA compilation cache kept across runs.

Compiling is most of the suite's time. The cache lives in ``$UAVJAX_TEST_CACHE_DIR``, by
default ``~/.cache/uavjax/test-xla``, so a second run of the suite (or of one test file) reads
every program it compiled before instead of compiling it again; ``UAVJAX_TEST_CACHE_DIR=fresh``
starts from an empty temporary cache (a cold run, for timing the suite). Entries are keyed by
the program, the XLA flags and the jax/jaxlib versions, so a changed function or flag simply
compiles anew. Subprocesses (the CLI tests, the identity child) read the same cache through
``UAVJAX_CACHE_DIR``.
"""

import gc
import os
import tempfile

# The suite's compile flags (level 0, the older CPU emitters in one module: see xla_flags.py).
# Values compared with a tolerance are tested under them; the bit-identity claims are checked
# with the flags users run (none), in tests/test_identity.py.
import xla_flags  # noqa: E402

xla_flags.apply()

import jax  # noqa: E402


def _cache_dir() -> str:
    chosen = os.environ.get("UAVJAX_TEST_CACHE_DIR", "")
    if chosen == "fresh":
        # Made once, in the first process that reads this file (pytest's controller under
        # pytest-xdist), and handed down by name: every worker shares the one cold cache, so a
        # program one worker compiled is read, not compiled again, by the other.
        fresh = tempfile.mkdtemp(prefix="uavjax-xla-")
        os.environ["UAVJAX_TEST_CACHE_DIR"] = fresh
        return fresh
    path = chosen or os.path.join(os.path.expanduser("~"), ".cache", "uavjax", "test-xla")
    try:
        os.makedirs(path, exist_ok=True)
    except OSError:  # a read-only home: a cold cache for this run rather than no suite
        return tempfile.mkdtemp(prefix="uavjax-xla-")
    return path


_CACHE = _cache_dir()
os.environ["UAVJAX_CACHE_DIR"] = _CACHE
jax.config.update("jax_compilation_cache_dir", _CACHE)
# Every program is kept, however quick its compile: at level 0 most of the suite's programs
# compile in well under a second each, and together they are most of its time.
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


# The suite runs on every core (pytest-xdist, ``-n auto`` in pyproject.toml), each worker
# taking whole files (``--dist loadfile``: a file's module fixtures and compiled programs stay
# in one process), in collection order. Files that take longest go first, so that the last
# file to start is a short one and the workers finish together; the rest keep their order.
_LONGEST_FIRST = (
    "test_reproduce.py",
    "test_identity.py",
    "test_cli.py",
    "test_uav_algorithms.py",
    "test_algorithms.py",
    "test_cmoea_ms.py",
    "test_moead.py",
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(_LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
    # Tracing a program allocates millions of small objects, so Python's cycle collector runs
    # thousands of times in a worker, each full pass over every module the tests imported
    # (scipy, pymoo, matplotlib, jax): about 9 s of each worker's time. The imports are kept
    # for the whole run, so they are moved out of the collector's sight, and it runs less often.
    gc.collect()
    gc.freeze()
    gc.set_threshold(20000, 20, 20)
