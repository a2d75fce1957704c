"""The one writer every file of the toolkit goes through: all or nothing, never half-written.

A file is written under a temporary name beside its target, unique to the process and the
call (so two runs writing one folder never share a temporary file), flushed and fsynced,
given the permissions of the file it replaces (a 0600 file stays 0600), or for a new file
those the user's umask grants (0644 under umask 022, not mkstemp's 0600),
and only then renamed over the target with ``os.replace``, which is atomic on POSIX. An
error or Ctrl-C at any point removes the temporary file and leaves the old target intact.

Every format goes through :func:`atomic_path`: the text and JSON helpers here, matplotlib's
``savefig`` (PNG, SVG), GIF and MP4 writers, ``numpy.savez`` and DOT text alike.

A command that writes a whole folder goes through the folder guard,
:func:`factorgraph_ai.folders.results_folder` (a lock, refusal of foreign folders, a staged
swap or a guarded resume); :func:`staged_folder` here is its staged form, and
:func:`swap_in` the swap it ends with.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_path",
    "staged_folder",
    "swap_in",
    "write_text",
    "write_bytes",
    "write_json",
    "save_figure",
    "save_arrays",
]

#: the file a guarded folder carries (see factorgraph_ai.folders.MARKER)
FOLDER_MARKER = ".fgai-folder"


def _umask() -> int:
    # os.umask can only be read by setting it; set it straight back
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync(path: Path) -> None:
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())


def _fsync_folder(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _mode_for(target: Path) -> int:
    """The permissions a rewritten file keeps (a user's 0600 stays 0600), or the umask's."""
    try:
        return target.stat().st_mode & 0o7777
    except FileNotFoundError:
        return 0o666 & ~_umask()


@contextmanager
def atomic_path(path: str | os.PathLike, scratch: str | os.PathLike | None = None) -> Iterator[Path]:
    """Yield a temporary path to write; on success it replaces ``path`` atomically.

    The temporary name keeps the target's suffix, so writers that pick the format from the
    name (matplotlib, imageio, numpy) write the right one. The folder is created if needed.
    ``scratch``: a folder on the same file system to hold the temporary file instead of the
    target's folder, so that a process killed outright (SIGKILL, which no cleanup survives)
    leaves its partial file there and the target's folder holds only whole files.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    where = target.parent if scratch is None else Path(scratch)
    where.mkdir(parents=True, exist_ok=True)
    tmp = where / f".{target.stem}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp{target.suffix}"
    try:
        yield tmp
        if not tmp.exists():
            raise OSError(f"nothing was written for {target} (the writer produced no file)")
        _fsync(tmp)
        os.chmod(tmp, _mode_for(target))
        os.replace(tmp, target)
        _fsync_folder(target.parent)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, payload: Any) -> Path:
    """Write ``payload`` as indented, strict JSON (floats for numpy scalars) atomically."""
    return write_text(path, json.dumps(payload, indent=2, default=float) + "\n")


def save_figure(fig: Any, path: str | os.PathLike, **savefig_kwargs: Any) -> Path:
    """``fig.savefig`` to ``path`` atomically; the format comes from the suffix."""
    fmt = Path(path).suffix.lstrip(".") or None
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=fmt, **savefig_kwargs)
    return Path(path)


def save_arrays(path: str | os.PathLike, arrays: dict[str, Any]) -> Path:
    """``numpy.savez_compressed`` of ``arrays`` (name -> array-like) to ``path`` atomically.

    Values that are not numeric arrays (names, lists of strings) are stored as string arrays;
    ``None`` is left out. Read back with ``numpy.load(path)``."""
    import numpy as np

    packed: dict[str, Any] = {key: np.asarray(value) for key, value in arrays.items() if value is not None}
    bad = [key for key, value in packed.items() if value.dtype == object]
    for key in bad:
        packed[key] = packed[key].astype(str)
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        np.savez_compressed(handle, **packed)
    return Path(path)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically with Linux's renameat2(RENAME_EXCHANGE); False where unavailable."""
    libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    done = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return done == 0


def swap_in(staging: Path, target: Path) -> None:
    """Put ``staging`` at ``target``; the old folder goes (atomically where the kernel allows)."""
    if not target.exists():
        os.rename(staging, target)
    elif _exchange(staging, target):
        shutil.rmtree(staging)  # now holds the old folder
    else:  # two renames: for an instant there is no folder, but never a mixed one
        old = target.with_name(f".{target.name}.old.{os.getpid()}.{uuid.uuid4().hex[:8]}")
        os.rename(target, old)
        os.rename(staging, target)
        shutil.rmtree(old)
    _fsync_folder(target.parent)


@contextmanager
def staged_folder(path: str | os.PathLike, kind: str = "reproduce", force: bool = False) -> Iterator[Path]:
    """Yield a staging folder to fill; on success it replaces ``path`` as a whole.

    The folder guard of :mod:`factorgraph_ai.folders` (its lock, its refusal of a folder
    another run or the user wrote) with ``staged=True``; an error or Ctrl-C removes the staging
    folder and leaves the previous folder exactly as it was."""
    from .folders import results_folder

    with results_folder(path, kind, staged=True, force=force) as guard:
        yield guard.path
