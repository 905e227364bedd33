"""The output folder of a command-line run: checked before anything is written, filled beside
its final place, and renamed into place whole.

A run writes into ``OUT.partial`` (its settings first, then a checkpoint after every chunk,
then the results) and, once everything is written, replaces ``OUT`` with it in two renames.
So a command that fails leaves ``OUT`` exactly as it was; a finished ``OUT`` holds the files
of one run only; and an interrupted run's checkpoint waits in ``OUT.partial`` for
``--resume OUT``.

``OUT`` is replaced only when it is missing, empty, or a uavjax run folder (it has a
``settings.json`` written by this module): a run never deletes a folder of the user's.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from typing import Any

import numpy as np

from uavjax.provenance import TMP_PREFIX, atomic_write_json

SUFFIX = ".partial"
SETTINGS = "settings.json"
CHECKPOINT = "checkpoint.npz"
#: Keys every saved run record has, and their types.
_SETTINGS_KEYS = {"argv": list, "out": str, "scenario": str, "scenario_fingerprint": str}


class FolderError(Exception):
    """An output or resume folder that cannot be used: printed as one line, exit status 2."""


def _q(path: str) -> str:
    text = repr(path)
    return text if len(text) <= 160 else "'..." + text[-156:]


def _os_error(path: str, e: OSError) -> FolderError:
    return FolderError(f"{_q(path)}: {e.strerror or type(e).__name__}")


def _record(path: str) -> dict:
    """Folder ``path``'s run record, or ``{}`` where it holds none that reads as one."""
    try:
        with open(os.path.join(path, SETTINGS)) as fh:
            doc = json.load(fh)
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def _is_run_folder(path: str) -> bool:
    return "argv" in _record(path)


def recorded_scenario(path: str) -> str | None:
    """The scenario run folder ``path`` was made from (a built-in's name or a file's absolute
    path), or ``None`` where ``path`` holds no run record that says."""
    name = _record(path).get("scenario")
    return name if isinstance(name, str) else None


def _listed_files(path: str) -> list[str] | None:
    """The files run folder ``path``'s record says its run wrote (``None``: no list, a folder
    written before runs listed their files)."""
    listed = _record(path).get("files")
    return listed if isinstance(listed, list) else None


def _foreign_files(path: str, entries: list[str]) -> list[str]:
    """The entries of run folder ``path`` that its record does not list, and folders (a run
    writes none): none for a folder without a list."""
    listed = _listed_files(path)
    if listed is None:
        return []
    return sorted(n for n in set(entries) - {SETTINGS}
                  if n not in listed or os.path.isdir(os.path.join(path, n)))


def _writable(path: str) -> bool:
    return os.access(path, os.W_OK | os.X_OK)


def _existing_ancestor(path: str) -> str:
    """The nearest existing folder at or above ``path`` (a file there is an error)."""
    p = path
    while not os.path.lexists(p):
        parent = os.path.dirname(p)
        if parent == p:
            break
        p = parent
    if os.path.islink(p) and not os.path.exists(p):
        raise FolderError(f"--out: {_q(p)} is a dangling symbolic link")
    if not os.path.isdir(p):
        raise FolderError(f"--out: {_q(p)} is a file, not a folder")
    return p


class RunFolder:
    """``out`` (absolute) and its ``partial`` sibling."""

    def __init__(self, out: str, partial: str | None = None) -> None:
        self.out = out
        self.partial = partial or out + SUFFIX
        self.created = False

    @property
    def checkpoint(self) -> str:
        return os.path.join(self.partial, CHECKPOINT)

    @classmethod
    def for_new_run(cls, out: str) -> RunFolder:
        """Check that a new run may fill ``out``; nothing is created yet."""
        out = os.path.abspath(os.path.expanduser(out))
        if os.path.islink(out) and not os.path.exists(out):
            raise FolderError(f"--out: {_q(out)} is a dangling symbolic link")
        if os.path.exists(out):
            out = os.path.realpath(out)
            if not os.path.isdir(out):
                raise FolderError(f"--out: {_q(out)} is a file, not a folder")
            try:
                entries = os.listdir(out)
            except OSError as e:
                raise _os_error(out, e) from None
            if entries and not _is_run_folder(out):
                why = ("its settings.json is not a uavjax run record" if SETTINGS in entries
                       else "no settings.json")
                raise FolderError(f"--out: {_q(out)} is not empty and not a uavjax run folder "
                                  f"({why}); a run replaces its folder whole, so give a new or empty one")
            foreign = _foreign_files(out, entries)
            if foreign:
                raise FolderError(f"--out: {_q(out)} is a uavjax run folder that also holds files the "
                                  f"run did not write ({', '.join(map(repr, foreign[:3]))}"
                                  f"{' ...' if len(foreign) > 3 else ''}); a run replaces its folder "
                                  "whole, so move them or give another folder")
            if not _writable(out):
                raise FolderError(f"--out: {_q(out)} is not writable")
        folder = cls(out)
        if os.path.lexists(folder.partial) and not os.path.isdir(folder.partial):
            raise FolderError(f"--out: {_q(folder.partial)} is in the way: it is not a folder (a run "
                              "writes there first); move it or give another --out")
        if os.path.lexists(folder.partial):
            raise FolderError(f"--out: {_q(folder.partial)} holds an interrupted run; continue it with "
                              f"--resume {out}, or delete that folder to start again")
        parent = _existing_ancestor(os.path.dirname(out))
        if not _writable(parent):
            raise FolderError(f"--out: {_q(parent)} is not writable")
        return folder

    def lock(self) -> None:
        """Hold ``partial`` for this process (released when it exits): a second process,
        say a ``--resume`` started while the run still goes on, is refused."""
        try:
            fd = os.open(self.partial, os.O_RDONLY)
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderError(f"{_q(self.partial)} is in use by another running uavjax process") from None
        except OSError as e:
            raise _os_error(self.partial, e) from None
        self._lock_fd = fd

    def release(self) -> None:
        """Let go of ``partial`` (a process that goes on after the run, such as a caller of
        ``main`` in Python, would otherwise hold it, and refuse its own ``--resume``)."""
        fd, self._lock_fd = getattr(self, "_lock_fd", None), None
        if fd is not None:
            os.close(fd)  # closing the descriptor drops its flock

    def start(self, settings: dict[str, Any]) -> None:
        """Create ``partial``, hold it, and write the run's record into it."""
        try:
            os.makedirs(self.partial)
            self.created = True
            self.lock()
            atomic_write_json(os.path.join(self.partial, SETTINGS), settings)
        except OSError as e:
            raise FolderError(f"--out: cannot create {_q(self.partial)}: {e.strerror or type(e).__name__}") from None

    def has_checkpoint(self) -> bool:
        return os.path.isfile(self.checkpoint)

    def checkpoint_generation(self) -> int:
        """Generations the checkpoint holds (0 without one); a corrupt checkpoint is an error."""
        if not self.has_checkpoint():
            return 0
        try:
            with np.load(self.checkpoint) as data:
                meta = json.loads(bytes(data["meta"]).decode())
                t, n = meta["t"], meta["n_leaves"]
                if not (isinstance(t, int) and isinstance(n, int) and t >= 0 and n >= 0
                        and isinstance(meta["fingerprint"], str)):
                    raise ValueError("its record has wrong types")
                for i in range(n):  # reading every array checks the file to its end
                    np.asarray(data[f"state_{i}"])
                for k in data.files:
                    np.asarray(data[k])
        except Exception as e:  # noqa: BLE001 - any failure to read means a corrupt file
            what = str(e).strip() or type(e).__name__
            raise FolderError(f"{_q(self.checkpoint)}: corrupt checkpoint ({type(e).__name__}: "
                              f"{what[:80]}); delete it to restart the sweep with --resume {self.out}") from None
        return t

    def finish(self) -> None:
        """Replace ``out`` with the completed ``partial`` (the checkpoint and any temporary
        file left by a killed writer are removed first). The run record gets the list of the
        files the run wrote, so that a later run into the folder can tell a file of the user's
        from its own."""
        try:
            for name in os.listdir(self.partial):
                if name.startswith(TMP_PREFIX) or name.endswith(".tmp.npz") or name == CHECKPOINT:
                    os.unlink(os.path.join(self.partial, name))
            record = os.path.join(self.partial, SETTINGS)
            if os.path.isfile(record):
                doc = _read_settings(record)
                doc["files"] = sorted(n for n in os.listdir(self.partial) if n != SETTINGS)
                atomic_write_json(record, doc)
            # A file put into OUT while the run went on (or before a --resume) is the user's:
            # it moves into the new folder, unlisted, so the next run into it refuses.
            # (Only where OUT's record lists its run's files: an older folder's are not known.)
            if os.path.isdir(self.out):
                for name in _foreign_files(self.out, os.listdir(self.out)):
                    if not os.path.lexists(os.path.join(self.partial, name)):
                        os.rename(os.path.join(self.out, name), os.path.join(self.partial, name))
            if os.path.exists(self.out):
                old = f"{self.out}.old-{os.getpid()}"
                os.rename(self.out, old)
                try:
                    os.rename(self.partial, self.out)
                except OSError:
                    os.rename(old, self.out)
                    raise
                shutil.rmtree(old, ignore_errors=True)
            else:
                os.rename(self.partial, self.out)
        except OSError as e:
            raise _os_error(self.out, e) from None

    def discard_unless_resumable(self) -> None:
        """After a failure: remove ``partial`` if this command created it (nothing of a failed
        command stays on disk); a resumed run's folder stays for another ``--resume``."""
        if self.created:
            shutil.rmtree(self.partial, ignore_errors=True)


def _read_settings(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise _os_error(path, e) from None
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        why = "empty file" if not raw.strip() else f"not valid JSON: {str(e)[:80]}"
        raise FolderError(f"{_q(path)}: corrupt run record ({why})") from None
    if not isinstance(doc, dict):
        raise FolderError(f"{_q(path)}: corrupt run record (not a JSON object)")
    for key, kind in _SETTINGS_KEYS.items():
        if key not in doc:
            raise FolderError(f"{_q(path)}: {key}: missing from the run record")
        if not isinstance(doc[key], kind) or (kind is list and not all(isinstance(a, str) for a in doc[key])):
            raise FolderError(f"{_q(path)}: {key}: wrong type in the run record")
    return doc


def open_resume(directory: str) -> tuple[RunFolder, dict]:
    """The interrupted run of ``directory`` (``OUT`` or ``OUT.partial``) and its saved record;
    nothing is created or changed."""
    d = os.path.abspath(os.path.expanduser(directory))
    if d.endswith(SUFFIX) and os.path.isdir(d):
        folder = RunFolder(d[: -len(SUFFIX)], d)
    else:
        folder = RunFolder(os.path.realpath(d) if os.path.isdir(d) else d)
    if not os.path.isdir(folder.partial):
        if os.path.isfile(os.path.join(folder.out, "summary.json")):
            raise FolderError(f"--resume: {_q(folder.out)} holds a finished run (summary.json); nothing to resume")
        if os.path.isfile(os.path.join(folder.out, CHECKPOINT)):
            raise FolderError(f"--resume: {_q(folder.out)} holds a checkpoint of an older uavjax (inside the "
                              "folder); this version resumes from OUT.partial: start the run again")
        raise FolderError(f"--resume: no interrupted run at {_q(folder.out)} (no {_q(os.path.basename(folder.partial))} beside it)")
    folder.lock()
    saved = _read_settings(os.path.join(folder.partial, SETTINGS))
    if not _writable(folder.partial) or not _writable(os.path.dirname(folder.out)):
        raise FolderError(f"--resume: {_q(folder.partial)} or its parent is not writable")
    folder.checkpoint_generation()  # refuse a corrupt checkpoint before any work
    return folder, saved
