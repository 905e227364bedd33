"""Bit-identity check for refactors: run every registered algorithm on tiny sizes, save or compare.

Each registered algorithm runs through ``uavjax.optimize`` (3 runs, population 16-20, 12
generations): the UAV compositions on the paper's scenario 1 (paper model), the generic ones on
CONSTR, and ``pps`` on both. A few configurations run again advanced in chunks, with a progress
callback, under the safe model and on scenario 2 (which reuses the compiled sweep of scenario 1
with other data). Everything a run returns (decisions, objectives, constraints, cv, every history
record, and the progress calls) goes into one ``.npz``.

The XLA backend optimisation level is process-wide, so ``save`` runs the sweep twice, each in a
child process: once at level 0 (as the tests compile) and once at XLA's default level.

    PYTHONPATH=. python scripts/check_identity.py save before.npz
    PYTHONPATH=. python scripts/check_identity.py save after.npz
    python scripts/check_identity.py compare before.npz after.npz   # exit 1 on any difference

``save --levels O0`` runs level 0 only (quicker), to compare with ``compare --subset``.

``compare`` uses ``np.array_equal`` on every array (NaN counted equal to NaN at the same place):
bit-identical or it names what differs.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile

import numpy as np

RUNS, GENERATIONS, SEED = 3, 12, 7

#: (label, algorithm, problem, pop_size, extra optimize keywords)
GENERIC = ("nsga2", "nsga3", "ansga3", "ansga3-pps-generic", "pps", "cmoea-ms")
UAV = ("ansga3-pps", "ansga3-pm", "nsga2-pm", "ms-pm", "pps", "ansga3-pps-de", "ansga3-pps-knee")


def configurations() -> list[tuple[str, str, str, int, dict]]:
    out = [(f"constr/{a}", a, "constr", 20, {}) for a in GENERIC]
    out += [(f"scenario1/{a}", a, "scenario1", 16, {}) for a in UAV]
    out += [
        ("chunk5/constr/nsga3", "nsga3", "constr", 20, {"chunk": 5}),
        ("chunk5/constr/pps", "pps", "constr", 20, {"chunk": 5}),
        ("chunk5/scenario1/ansga3-pps", "ansga3-pps", "scenario1", 16, {"chunk": 5}),
        ("progress/scenario1/ansga3-pps", "ansga3-pps", "scenario1", 16, {"progress": True}),
        ("safe/scenario1/ansga3-pps", "ansga3-pps", "scenario1", 16, {"constraint_model": "safe"}),
        ("scenario2/ansga3-pps", "ansga3-pps", "scenario2", 16, {}),
        ("options/scenario1/ansga3-pps", "ansga3-pps", "scenario1", 16,
         {"local_rate": 0.5, "tc_ratio": 0.5}),
    ]
    return out


def sweep() -> dict[str, np.ndarray]:
    """Every configuration's outputs, keyed ``label:field``."""
    import uavjax
    from uavjax.engine import benchmarks

    arrays: dict[str, np.ndarray] = {}
    for label, alg, prob_name, pop, extra in configurations():
        extra = dict(extra)
        calls: list[tuple[int, int]] = []
        if extra.pop("progress", False):
            extra["progress"] = lambda done, total: calls.append((done, total))
        if prob_name == "constr":
            problem = benchmarks.constr()
        else:
            problem = prob_name
            extra.setdefault("constraint_model", "paper")
        res = uavjax.optimize(problem, alg, pop_size=pop, generations=GENERATIONS, runs=RUNS,
                              seed=SEED, **extra)
        arrays[f"{label}:decisions"] = res.decisions
        arrays[f"{label}:objectives"] = res.objectives
        arrays[f"{label}:constraints"] = res.constraints
        arrays[f"{label}:cv"] = res.cv
        for k, v in res.history.items():
            arrays[f"{label}:history.{k}"] = v
        if calls:
            arrays[f"{label}:progress_calls"] = np.asarray(calls)
        print(f"{label}: {res.compile_time:.1f} s compile, {res.run_time:.2f} s run", flush=True)
    return arrays


def save(path: str, levels: tuple[str, ...] = ("O0", "default")) -> None:
    """Run the sweep at XLA optimisation level 0 and at the default level; save both."""
    merged: dict[str, np.ndarray] = {}
    for level in levels:
        env = dict(os.environ)
        flags = env.get("XLA_FLAGS", "").replace("--xla_backend_optimization_level=0", "").strip()
        if level == "O0":
            flags = (flags + " --xla_backend_optimization_level=0").strip()
        env["XLA_FLAGS"] = flags
        env["JAX_ENABLE_COMPILATION_CACHE"] = "false"  # compile afresh: the code under test
        with tempfile.TemporaryDirectory() as tmp:
            part = os.path.join(tmp, "part.npz")
            subprocess.run([sys.executable, __file__, "_child", part], env=env, check=True)
            with np.load(part) as data:
                merged.update({f"{level}/{k}": data[k] for k in data.files})
    np.savez(path, **merged)
    print(f"saved {len(merged)} arrays to {path}")


def compare(a_path: str, b_path: str, subset: bool = False) -> int:
    """0 when both files hold the same arrays, bit for bit; else 1, naming each difference.

    With ``subset``, arrays of ``a`` missing from ``b`` (a sweep at fewer levels) are allowed.
    """
    with np.load(a_path) as a, np.load(b_path) as b:
        keys_a, keys_b = set(a.files), set(b.files)
        bad = [] if subset else [f"only in {a_path}: {k}" for k in sorted(keys_a - keys_b)]
        bad += [f"only in {b_path}: {k}" for k in sorted(keys_b - keys_a)]
        for k in sorted(keys_a & keys_b):
            x, y = a[k], b[k]
            same = x.shape == y.shape and x.dtype == y.dtype and np.array_equal(
                x, y, equal_nan=x.dtype.kind == "f")
            if not same:
                bad.append(f"differs: {k}")
        n = len(keys_a & keys_b)
    for line in bad:
        print(line)
    print(f"{n} arrays compared, {len(bad)} differences")
    return 1 if bad else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    sv = sub.add_parser("save")
    sv.add_argument("out")
    sv.add_argument("--levels", default="O0,default", help="comma-separated: O0, default")
    c = sub.add_parser("compare")
    c.add_argument("a")
    c.add_argument("b")
    c.add_argument("--subset", action="store_true", help="b may lack arrays of a")
    sub.add_parser("_child").add_argument("out")
    args = p.parse_args()
    if args.cmd == "save":
        save(args.out, tuple(args.levels.split(",")))
        return 0
    if args.cmd == "compare":
        return compare(args.a, args.b, args.subset)
    np.savez(args.out, **sweep())
    return 0


if __name__ == "__main__":
    sys.exit(main())
