"""How much the gradient polish helps: polish the knee path of every feasible run of CLI run
folders and report before/after objectives, acceptance and certification.

    python scripts/polish_report.py results/runs/scenario3-ansga3-pps-0 [more run folders] \\
        [--out results/polish/report.json]

Each folder is one written by ``python -m uavjax.run`` (``summary.json`` and
``populations.npz``). Prints one line per folder: knees polished, accepted, mean f1 before and
after (accepted ones), certified before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    import jax.numpy as jnp

    from uavjax import paths as uav_paths
    from uavjax import scenarios
    from uavjax.api import with_model
    from uavjax.polish import polish
    from uavjax.provenance import git_commit, machine, versions

    report = {"command": "python scripts/polish_report.py " + " ".join(sys.argv[1:]),
              "versions": versions(), "machine": machine(), "git_commit": git_commit(),
              "folders": {}}
    t0 = time.perf_counter()
    for folder in args.folders:
        summary = json.load(open(os.path.join(folder, "summary.json")))
        pops = np.load(os.path.join(folder, "populations.npz"))
        scen = scenarios.get(summary["scenario"]) if summary["scenario"] in scenarios.names() \
            else scenarios.load(summary["scenario"])
        scen = with_model(scen, summary["constraint_model"], summary["literal_g3"])
        rows = []
        for r, feasible in enumerate(summary["per_run"]["feasible"]):
            if not feasible:
                continue
            x = pops["decisions"][r, pops["knee_index"][r]]
            pr = polish(uav_paths.to_path(jnp.asarray(x), scen), scen)
            rows.append({
                "run": r, "accepted": bool(pr.accepted),
                "before": np.asarray(pr.before_objectives).tolist(),
                "after": np.asarray(pr.after_objectives).tolist(),
                "before_cv": float(pr.before_cv), "after_cv": float(pr.after_cv),
                "before_certified": bool(pr.before_certified),
                "after_certified": bool(pr.after_certified), "reason": pr.reason,
            })
        acc = [w for w in rows if w["accepted"]]
        line = {
            "knees": len(rows), "accepted": len(acc),
            "f1_before_mean": float(np.mean([w["before"][0] for w in acc])) if acc else None,
            "f1_after_mean": float(np.mean([w["after"][0] for w in acc])) if acc else None,
            "f2_before_mean": float(np.mean([w["before"][1] for w in acc])) if acc else None,
            "f2_after_mean": float(np.mean([w["after"][1] for w in acc])) if acc else None,
            "certified_before": sum(w["before_certified"] for w in rows),
            "certified_after": sum(w["accepted"] and w["after_certified"] or
                                   (not w["accepted"] and w["before_certified"]) for w in rows),
            "runs": rows,
        }
        report["folders"][folder] = line
        print(f"{folder}: {line['knees']} knees, {line['accepted']} polished and kept; "
              f"f1 {line['f1_before_mean']} -> {line['f1_after_mean']}, "
              f"f2 {line['f2_before_mean']} -> {line['f2_after_mean']}; certified "
              f"{line['certified_before']} -> {line['certified_after']}", flush=True)
    report["wall_s"] = time.perf_counter() - t0
    if args.out:
        from uavjax.provenance import atomic_write_json

        atomic_write_json(args.out, report)
    return 0


if __name__ == "__main__":
    sys.exit(main())
