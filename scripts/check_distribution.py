"""Do ANSGA-III-PPS's results keep their distribution across a code change?

    python scripts/check_distribution.py --baseline COMMIT [--runs 30] [--generations 500]
        [--scenarios scenario1 scenario2 scenario3] [--algorithm ansga3-pps] [--out FILE]

Runs the sweep with the ``uavjax`` package of ``COMMIT`` (exported with ``git archive`` into a
temporary folder) and with the working tree's, each in its own process and with its own seed
(so that the two samples are independent), and compares per scenario, over the runs, the
final population's HV (PlatEMO's normalised HV, Table 3's reference point) and its feasible
fraction by a two-sided Mann-Whitney rank-sum test. Prints one line per scenario and metric
and writes the per-run values, medians and p-values as JSON (``--out``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from baseline_tree import export_package

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def worker(algorithm: str, scenarios: list[str], runs: int, gens: int, seed: int) -> None:
    import jax
    import jax.numpy as jnp
    import numpy as np

    import uavjax
    from uavjax.algorithms.uav import HV_REF
    from uavjax.metrics import platemo_hv

    hv = jax.jit(jax.vmap(lambda f, c: platemo_hv(f, c, jnp.asarray(HV_REF, jnp.float32))))
    out = {"uavjax": uavjax.__file__, "jax": jax.__version__}
    for name in scenarios:
        r = uavjax.optimize(name, algorithm, pop_size=100, generations=gens, runs=runs,
                            seed=seed, hv_ref=None)
        F, cv = np.asarray(r.objectives, np.float32), np.asarray(r.cv, np.float32)
        out[name] = {"hv": np.asarray(hv(F, cv)).tolist(),
                     "feasible": np.mean(cv <= 0, axis=1).tolist(),
                     "run_s": r.run_time, "compile_s": r.compile_time}
    print("RESULT " + json.dumps(out))


def _run(pythonpath: str, args, seed: int) -> dict:
    env = dict(os.environ, PYTHONPATH=pythonpath)
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", "--seed", str(seed),
           "--runs", str(args.runs), "--generations", str(args.generations),
           "--algorithm", args.algorithm, "--scenarios", *args.scenarios]
    p = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode != 0 or not lines:
        sys.exit(f"check_distribution: the worker on {pythonpath} failed:\n{p.stderr[-2000:]}")
    return json.loads(lines[-1][len("RESULT "):])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--baseline", help="git commit whose uavjax package is the reference")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--generations", type=int, default=500)
    ap.add_argument("--scenarios", nargs="+", default=["scenario1", "scenario2", "scenario3"])
    ap.add_argument("--algorithm", default="ansga3-pps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        worker(args.algorithm, args.scenarios, args.runs, args.generations, args.seed)
        return
    if not args.baseline:
        sys.exit("check_distribution: --baseline COMMIT is required")
    from scipy import stats

    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "uavjax"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip())
    with tempfile.TemporaryDirectory() as tmp:
        export_package(args.baseline, tmp, ROOT, "check_distribution")
        base = _run(tmp, args, seed=args.seed + 1)
    new = _run(ROOT, args, seed=args.seed + 2)
    rec = {"baseline": args.baseline, "candidate": head, "candidate_dirty": dirty,
           "algorithm": args.algorithm, "runs": args.runs, "generations": args.generations,
           "seeds": {"baseline": args.seed + 1, "candidate": args.seed + 2},
           "jax": new["jax"], "scenarios": {}}
    for name in args.scenarios:
        row = {}
        for metric in ("hv", "feasible"):
            a, b = base[name][metric], new[name][metric]
            if len(set(a) | set(b)) == 1:
                p = 1.0  # every value equal: the rank-sum test is undefined, no difference
            else:
                p = float(stats.mannwhitneyu(a, b, alternative="two-sided").pvalue)
            row[metric] = {"baseline": a, "candidate": b, "p": p,
                           "median_baseline": float(sorted(a)[len(a) // 2]),
                           "median_candidate": float(sorted(b)[len(b) // 2])}
            print(f"{name:10s} {metric:9s} median {row[metric]['median_baseline']:.4f} -> "
                  f"{row[metric]['median_candidate']:.4f}  rank-sum p = {p:.3f}")
        row["run_s"] = {"baseline": base[name]["run_s"], "candidate": new[name]["run_s"]}
        rec["scenarios"][name] = row
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(rec, fh, indent=1)


if __name__ == "__main__":
    main()
