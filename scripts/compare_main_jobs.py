"""Equality in distribution of two main-job folders: per-run HV by a rank-sum test, the
feasible counts by Fisher's exact test.

    python scripts/compare_main_jobs.py OLD_DIR NEW_DIR
    python scripts/compare_main_jobs.py --rev REV results/cli/certified/scenario3

With ``--rev`` the old ``summary.json`` is read from git at ``REV`` for the same folder, so a
regenerated folder can be checked against what was committed before it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import numpy as np
from scipy.stats import fisher_exact, mannwhitneyu


def _summary(folder: str, rev: str | None) -> dict:
    if rev is None:
        return json.loads((Path(folder) / "summary.json").read_text())
    out = subprocess.check_output(["git", "show", f"{rev}:{Path(folder).as_posix()}/summary.json"])
    return json.loads(out)


def compare(old: dict, new: dict) -> str:
    ho, hn = (np.asarray(s["per_run"]["hv"], float) for s in (old, new))
    fo, fn = (np.asarray(s["per_run"]["feasible"], bool) for s in (old, new))
    p_hv = mannwhitneyu(ho, hn, alternative="two-sided").pvalue
    p_f = fisher_exact([[fo.sum(), (~fo).sum()], [fn.sum(), (~fn).sum()]])[1]
    same = int(np.sum(ho == hn)) if ho.shape == hn.shape else 0
    return (f"HV mean {ho.mean():.4f} -> {hn.mean():.4f} (rank-sum p = {p_hv:.3f}, "
            f"{same}/{hn.size} runs with the same HV); feasible {fo.sum()}/{fo.size} -> "
            f"{fn.sum()}/{fn.size} (Fisher p = {p_f:.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+")
    ap.add_argument("--rev", help="compare each folder with its summary.json at this git revision")
    a = ap.parse_args()
    if a.rev is None:
        if len(a.folders) != 2:
            ap.error("give OLD_DIR NEW_DIR, or --rev REV and folders")
        print(compare(_summary(a.folders[0], None), _summary(a.folders[1], None)))
        return
    for f in a.folders:
        print(f"{f}: {compare(_summary(f, a.rev), _summary(f, None))}")


if __name__ == "__main__":
    main()
