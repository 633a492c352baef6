"""Atomic file writes: every record, cache entry and summary of the project goes through here.

A file is written to a temporary name in its own folder, named per process (two processes
writing the same file do not mix), and renamed over the target (``os.replace`` is atomic on one
file system). So a reader sees the old file or the new one, never half of one, and a write that
fails or is interrupted removes its temporary file. Only a hard kill (SIGKILL, power loss) can
leave one: ``.<name>.<pid>.tmp``, hidden, which no reader's glob matches; the next write of the
same file removes the ones whose process is gone.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
from pathlib import Path
from typing import IO, Any, Callable

__all__ = ["write_atomic", "write_text_atomic", "write_json_atomic", "check_writable_dir", "FolderBusy",
           "folder_lock", "set_aside"]


def write_atomic(path: str | os.PathLike, write: Callable[[IO], Any], mode: str = "wb") -> Path:
    """Call ``write(f)`` on a temporary file opened with ``mode`` ("wb" or "w"), then rename it
    to ``path``. Text mode writes UTF-8 with no newline translation (as ``csv`` wants)."""
    if mode not in ("wb", "w"):
        raise ValueError(f"write_atomic: mode must be 'wb' or 'w', not {mode!r}")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    _remove_orphans(path)
    try:
        if mode == "wb":
            with open(tmp, "wb") as f:
                write(f)
        else:
            with open(tmp, "w", encoding="utf-8", newline="") as f:
                write(f)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    return write_atomic(path, lambda f: f.write(text), mode="w")


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int | None = 1) -> Path:
    return write_text_atomic(path, json.dumps(obj, indent=indent))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OSError):    # another user's process, or no way to tell: keep its file
        return True
    return True


def _remove_orphans(path: Path) -> None:
    """Remove the temporary files of ``path`` left by processes that were killed mid-write."""
    for t in path.parent.glob(f".{path.name}.*.tmp"):
        pid = t.name[len(path.name) + 2:-4]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            t.unlink(missing_ok=True)


def set_aside(*paths: str | os.PathLike, what: str, why: object, then: str = "building it again") -> list[Path]:
    """A cache entry that cannot be used is moved aside, never deleted: each of ``paths`` that
    exists becomes ``<name>.damaged`` (replacing an older one), with one warning naming ``what``
    it was, the first path, ``why`` and what happens ``then``. Returns the new paths."""
    moved = []
    for p in map(Path, paths):
        if p.exists():
            dest = p.with_name(p.name + ".damaged")
            os.replace(p, dest)
            moved.append(dest)
    logging.getLogger("tactile_jax").warning("%s %s cannot be used (%s); moved it to %s and %s", what, Path(paths[0]),
                                             why, ", ".join(d.name for d in moved) or "nowhere (gone)", then)
    return moved


def check_writable_dir(path: str | os.PathLike, what: str) -> Path:
    """Create the folder ``path`` if needed and check that files can be written in it, before
    any work whose result would go there. ``what`` names it in the error ("the database cache
    folder (TACTILE_JAX_CACHE or --out)"), which says how to fix it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{what} {path} is a file, not a folder: point it at a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test.{os.getpid()}.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise PermissionError(f"{what} {path} cannot be written ({e.strerror or e}): make it writable, "
                              f"or choose another folder") from e
    return path


class FolderBusy(RuntimeError):
    """Another process holds the folder's lock (:func:`folder_lock`)."""


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, what: str = "an experiment"):
    """Hold ``<folder>/.lock`` for one process at a time, or raise :class:`FolderBusy` at once,
    naming the process that holds it: two processes computing the same results in one folder
    would both do all the work. The lock is the operating system's (``flock``), so a killed
    process leaves no stale lock. Where ``fcntl`` is missing (Windows) nothing is locked."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:
        yield
        return
    with open(folder / ".lock", "a+") as f:
        locked = True
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            pid = f.read().strip() or "unknown"
            raise FolderBusy(f"{folder}: another process (pid {pid}) is running {what} in this folder; "
                             "wait for it to finish (this command then resumes its results), or give "
                             "this run another folder (hydra.run.dir=...)") from None
        except OSError as e:              # a file system without locks (some network mounts)
            import warnings
            warnings.warn(f"{folder}: cannot lock this folder ({e.strerror or e}); make sure no other "
                          "process works in it", stacklevel=3)
            locked = False
        if not locked:
            yield
            return
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
