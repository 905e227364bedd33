"""Equality in distribution of two reproduction runs, configuration by configuration: the
final HV of the feasible runs by a rank-sum test, the feasible counts by Fisher's exact test.

    python scripts/compare_reproductions.py OLD_DIR NEW_DIR [--alpha 0.01]

Reads ``runs/*.json`` of both folders and compares the configurations they share (the
``hv`` and ``feasible`` lists per run). Prints one row per configuration and a summary line:
how many configurations differ at ``--alpha``, against how many would by chance.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact, mannwhitneyu


def _runs(folder: str) -> dict[str, dict]:
    # Not the temporary files a killed write leaves (".tmp-..."): pathlib's glob matches them.
    return {p.stem: json.loads(p.read_text()) for p in sorted(Path(folder, "runs").glob("*.json"))
            if not p.name.startswith(".")}


def compare_one(old: dict, new: dict) -> dict:
    """p-values of one configuration: HV of the feasible runs (rank-sum; None when either side
    has fewer than two feasible runs) and the feasible counts (Fisher)."""
    fo, fn = (np.asarray(s["feasible"], bool) for s in (old, new))
    ho, hn = (np.asarray(s["hv"], float)[f] for s, f in ((old, fo), (new, fn)))
    p_hv = (float(mannwhitneyu(ho, hn, alternative="two-sided").pvalue)
            if ho.size >= 2 and hn.size >= 2 else None)
    p_f = float(fisher_exact([[fo.sum(), (~fo).sum()], [fn.sum(), (~fn).sum()]])[1])
    return {"feasible": (int(fo.sum()), int(fn.sum())), "hv_mean": (
        float(ho.mean()) if ho.size else None, float(hn.mean()) if hn.size else None),
        "p_hv": p_hv, "p_feasible": p_f}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--alpha", type=float, default=0.01)
    a = ap.parse_args()
    old, new = _runs(a.old), _runs(a.new)
    shared = sorted(set(old) & set(new))
    if not shared:
        raise SystemExit(f"error: {a.old} and {a.new} share no configuration in runs/")
    n_hv = n_f = bad_hv = bad_f = 0
    print("| configuration | feasible old -> new | Fisher p | HV mean old -> new | rank-sum p |")
    print("|---|---|---|---|---|")
    for k in shared:
        r = compare_one(old[k], new[k])
        fmt = lambda v: "N/A" if v is None else f"{v:.4f}"  # noqa: E731
        print(f"| {k} | {r['feasible'][0]} -> {r['feasible'][1]} | {r['p_feasible']:.3f} | "
              f"{fmt(r['hv_mean'][0])} -> {fmt(r['hv_mean'][1])} | "
              f"{'-' if r['p_hv'] is None else format(r['p_hv'], '.3f')} |")
        n_f += 1
        bad_f += r["p_feasible"] < a.alpha
        if r["p_hv"] is not None:
            n_hv += 1
            bad_hv += r["p_hv"] < a.alpha
    print(f"\n{len(shared)} configurations in both; at alpha = {a.alpha}: HV differs in {bad_hv} "
          f"of {n_hv} (by chance about {a.alpha * n_hv:.1f}), feasible counts in {bad_f} of {n_f}")


if __name__ == "__main__":
    main()
