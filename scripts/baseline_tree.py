"""The package ``uavjax/`` of another commit, unpacked into a folder, for the scripts that
compare the working tree with a baseline in one process or one machine-hour."""

from __future__ import annotations

import subprocess
import sys


def export_package(commit: str, dest: str, root: str, tool: str) -> None:
    """Unpack ``uavjax/`` as of ``commit`` of the repository at ``root`` into ``dest``; on a
    commit git cannot export, exit with one line naming ``tool`` and the commit."""
    archive = subprocess.run(["git", "archive", commit, "uavjax"], cwd=root, capture_output=True)
    if archive.returncode != 0:
        sys.exit(f"{tool}: cannot export commit {commit!r}: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", dest], input=archive.stdout, check=True)
