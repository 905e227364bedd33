"""Where a result came from, and how it reaches the disk.

* :func:`versions`, :func:`machine`, :func:`git_commit`: the provenance recorded beside every
  result (command-line runs, the reproduction, the benchmarks).
* :func:`atomic_write_bytes` and its JSON / NPZ forms: the one writer every file of the package
  goes through. A reader (or a process killed mid-write) sees either the old file or the new
  one, never half of one: the bytes go to a temporary file in the same folder, are flushed to
  the disk, and replace the target in one ``os.replace``.
* :func:`enable_compilation_cache`: the persistent XLA cache that the CLI and the scripts share.
"""

from __future__ import annotations

import io
import json
import os
import platform
import subprocess
import tempfile
from typing import Any

import numpy as np

#: Prefix of the temporary files of :func:`atomic_write_bytes` (a folder that holds one after
#: a crash can be cleaned by this name).
TMP_PREFIX = ".tmp-"


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> str:
    """Write ``data`` to ``path`` through a temporary file and ``os.replace``; returns the path.

    A missing folder is created.
    """
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=TMP_PREFIX, suffix="-" + os.path.basename(path))
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def json_default(o: Any) -> Any:
    """JSON for NumPy arrays and scalars (as lists and Python numbers), ``str`` otherwise."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    return str(o)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> str:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, default=json_default) + "\n").encode())


def atomic_write_npz(path: str | os.PathLike, compress: bool = True, **arrays: Any) -> str:
    buf = io.BytesIO()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def versions() -> dict[str, str]:
    """Versions of Python and of the libraries a result depends on."""
    import jax
    import jaxlib
    import matplotlib
    import optax

    import uavjax

    return {
        "uavjax": uavjax.__version__,
        "python": platform.python_version(),
        "jax": jax.__version__,
        "jaxlib": jaxlib.__version__,
        "numpy": np.__version__,
        "optax": optax.__version__,
        "matplotlib": matplotlib.__version__,
    }


def machine() -> dict[str, Any]:
    """The platform, processor (its model name where the system tells it), CPU count, memory
    and JAX devices: timings mean something only beside the machine that made them."""
    import jax

    return {
        "platform": platform.platform(),
        "processor": _cpu_model() or platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "memory_gib": _memory_gib(),
        "devices": [str(d) for d in jax.devices()],
    }


def _cpu_model() -> str | None:
    """The CPU's model name from ``/proc/cpuinfo`` (Linux), else ``None``."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip() or None
    except OSError:
        pass
    return None


def _memory_gib() -> float | None:
    """Physical memory in GiB (POSIX), else ``None``."""
    try:
        return round(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30, 1)
    except (AttributeError, OSError, ValueError):
        return None


def git_commit() -> str | None:
    """The commit of the checkout this package runs from, or ``None`` outside a checkout."""
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                             text=True, timeout=5)
        return out.stdout.strip() or None
    except Exception:  # noqa: BLE001 - provenance is best effort, never a failure
        return None


def enable_compilation_cache() -> None:
    """Keep compiled programs across processes (``$UAVJAX_CACHE_DIR``, default
    ``~/.cache/uavjax/xla``): a second run of the same configuration skips its compile."""
    import jax

    cache = os.environ.get("UAVJAX_CACHE_DIR", os.path.join(os.path.expanduser("~"), ".cache", "uavjax", "xla"))
    try:
        os.makedirs(cache, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", cache)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    except Exception:  # noqa: BLE001 - the cache is an optimisation only
        pass
