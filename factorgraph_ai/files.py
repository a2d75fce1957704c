"""The one writer every file of the toolkit goes through: all or nothing, never half-written.

A file is written under a temporary name beside its target, unique to the process and the
call (so two runs writing one folder never share a temporary file), flushed and fsynced,
given the permissions the user's umask grants (0644 under umask 022, not mkstemp's 0600),
and only then renamed over the target with ``os.replace``, which is atomic on POSIX. An
error or Ctrl-C at any point removes the temporary file and leaves the old target intact.

Every format goes through :func:`atomic_path`: the text and JSON helpers here, matplotlib's
``savefig`` (PNG, SVG), GIF and MP4 writers, ``numpy.savez`` and DOT text alike.

A command that writes a whole folder (``fgai reproduce``) goes through :func:`staged_folder`:
it holds an advisory lock beside the folder (a second run into the same folder fails at once
with :class:`FolderBusyError`), writes every file into a staging folder beside the target, and
swaps the finished folder into place at the end, so the folder is always one run's, whole.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import fcntl
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from ._errors import FolderBusyError, OutputFolderError

__all__ = [
    "atomic_path",
    "staged_folder",
    "write_text",
    "write_bytes",
    "write_json",
    "save_figure",
    "save_arrays",
]

#: the file a staged folder carries, so a later run knows the folder is one it may replace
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
        os.chmod(tmp, 0o666 & ~_umask())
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


@contextmanager
def folder_lock(target: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``target`` (a lock file beside it); fails at once if held.

    flock locks are released by the kernel when the process dies, so a killed run never
    leaves a stale lock behind; the lock file itself is left, empty and harmless."""
    target.parent.mkdir(parents=True, exist_ok=True)
    lock = target.parent / f".{target.name}.lock"
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderBusyError(
                f"{target}: another run is writing this folder (it holds {lock}); wait for it to "
                "finish or choose another --out"
            ) from None
        yield
    finally:
        os.close(fd)


def _check_replaceable(target: Path) -> None:
    """Only a missing or empty folder, or one a previous staged run wrote, may be replaced."""
    if not target.exists():
        return
    if not target.is_dir():
        raise OutputFolderError(f"{target} exists and is not a folder; choose another --out")
    if (
        any(target.iterdir())
        and not (target / FOLDER_MARKER).exists()
        and not (target / "report.md").exists()
    ):
        raise OutputFolderError(
            f"{target} holds files that no earlier run wrote there, and the run replaces the whole "
            "folder; choose a new or empty folder for --out"
        )


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically with Linux's renameat2(RENAME_EXCHANGE); False where unavailable."""
    libc = ctypes.CDLL(ctypes.util.find_library("c") or None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd, rename_exchange = -100, 2
    done = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    return done == 0


def _swap_in(staging: Path, target: Path) -> None:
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
def staged_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a staging folder to fill; on success it replaces ``path`` as a whole.

    Holds :func:`folder_lock` throughout. An error or Ctrl-C removes the staging folder and
    leaves the previous folder exactly as it was."""
    target = Path(path).absolute()
    with folder_lock(target):
        _check_replaceable(target)
        staging = target.with_name(f".{target.name}.staging.{os.getpid()}.{uuid.uuid4().hex[:8]}")
        staging.mkdir(mode=0o777)
        try:
            (staging / FOLDER_MARKER).write_text("written by factorgraph-ai; replaced as a whole\n")
            yield staging
            _swap_in(staging, target)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
