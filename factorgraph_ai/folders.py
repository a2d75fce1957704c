"""The one guard of every results folder: a lock, refusal of foreign folders, staged or resumed.

Every command that writes a folder (``fgai reproduce``, ``sweep``, ``tune``,
``table1 --out``) opens it through :func:`results_folder`, which

- holds an exclusive advisory lock for the whole run, kept under the user's cache
  (``$FGAI_CACHE_DIR``, else ``$XDG_CACHE_HOME/factorgraph-ai``, else
  ``~/.cache/factorgraph-ai``), never in the checkout: a second run into the same folder
  fails at once with :class:`FolderBusyError`, and the kernel releases the lock of a run that
  dies, so no stale lock is ever left;
- refuses a folder that another command or the user wrote (any file and no marker of a run
  of the same command) with :class:`OutputFolderError`, unless ``force``; even then a foreign
  file is never deleted or overwritten: one whose name the run needs is renamed aside to
  ``NAME.fgai-kept-<time>`` and named in the run's output;
- either builds the folder in a staging folder and swaps it in at the end (``staged=True``:
  the folder always holds one whole run), or writes in place under a manifest, so that a
  later ``resume=True`` continues the same run and a different one is refused.

The marker ``.fgai-folder`` (JSON: the command, its manifest, the files the run wrote) is how
a later run knows the folder is one it may replace or resume.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import shutil
import time
import uuid
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._errors import FolderBusyError, OutputFolderError
from .files import swap_in, write_json

__all__ = ["results_folder", "folder_lock", "GuardedFolder", "lock_path", "MARKER", "cache_dir"]

#: the file a guarded folder carries: which command wrote it, with what manifest, which files
MARKER = ".fgai-folder"
#: names a folder holds while a run writes it; never a user's file
_SCRATCH = (MARKER, ".partial")


def cache_dir() -> Path:
    """Where the toolkit keeps per-user state (the folder locks)."""
    if os.environ.get("FGAI_CACHE_DIR"):
        return Path(os.environ["FGAI_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "factorgraph-ai"


def lock_path(target: str | os.PathLike) -> Path:
    """The lock file of a folder: one per real path, under :func:`cache_dir`."""
    real = os.path.realpath(target)
    digest = hashlib.sha256(os.fsencode(real)).hexdigest()[:32]
    return cache_dir() / "locks" / f"{digest}.lock"


@contextmanager
def folder_lock(target: str | os.PathLike) -> Iterator[None]:
    """An exclusive advisory lock on the folder ``target``; fails at once if another run holds it."""
    lock = lock_path(target)
    lock.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FolderBusyError(
                f"{target}: another run is writing this folder (it holds the lock {lock}); wait for "
                "it to finish or choose another --out"
            ) from None
        yield
    finally:
        os.close(fd)


def _read_marker(folder: Path) -> dict | None:
    """The marker of an earlier run: its JSON, ``{}`` for an older text marker, None if absent."""
    path = folder / MARKER
    if not path.is_file():
        return _older_run(folder)
    try:
        marker = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        return {}
    return marker if isinstance(marker, dict) else {}


def _older_run(folder: Path) -> dict | None:
    """A folder of fgai reproduce or fgai sweep from before the markers carried JSON."""
    if (folder / "report.md").is_file() and (folder / "gtsam_check.json").is_file():
        return {"kind": "reproduce"}
    try:
        manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    if isinstance(manifest, dict) and manifest.get("kind") in ("sweep", "tune"):
        return {"kind": manifest["kind"], "manifest": manifest}
    return None


@dataclass
class GuardedFolder:
    """A claimed results folder: ``path`` is where the run writes (the staging folder of a
    staged run), ``target`` the folder the user named, ``earlier`` the marker of the run
    that wrote it before (None), ``kept`` the foreign files renamed aside (with ``force``)."""

    target: Path
    path: Path
    kind: str
    manifest: Any
    earlier: dict | None
    foreign: set[str] = field(default_factory=set)
    kept: list[Path] = field(default_factory=list)

    def marker(self, complete: bool) -> dict:
        files = sorted(_files_of(self.path, self.foreign))
        return {
            "written_by": "factorgraph-ai",
            "kind": self.kind,
            "manifest": self.manifest,
            "complete": complete,
            "files": files,
            "foreign": sorted(self.foreign),
        }

    def write_marker(self, complete: bool) -> None:
        write_json(self.path / MARKER, self.marker(complete))

    def clear(self) -> None:
        """Remove what earlier runs wrote into the folder (never a foreign entry)."""
        for entry in self.target.iterdir():
            if entry.name in self.foreign or entry.name == MARKER:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()


def _files_of(folder: Path, foreign: set[str]) -> Iterator[str]:
    """The run's own files in ``folder`` (relative paths), foreign and scratch names left out."""
    for path in folder.rglob("*"):
        rel = path.relative_to(folder)
        if rel.parts[0] in foreign or rel.parts[0] in _SCRATCH or not path.is_file():
            continue
        yield str(rel)


def _listing(names: Iterable[str]) -> str:
    names = sorted(names)
    return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")


def _inspect(target: Path, kind: str, force: bool) -> tuple[dict | None, set[str]]:
    """The earlier run's marker (or None) and the foreign entries of ``target``; refuses a
    folder that is not ours unless ``force``."""
    if not target.exists():
        return None, set()
    if not target.is_dir():
        raise OutputFolderError(f"{target} exists and is not a folder; choose another --out")
    entries = {p.name for p in target.iterdir()} - set(_SCRATCH)
    earlier = _read_marker(target)
    if earlier is None:
        if entries and not force:
            raise OutputFolderError(
                f"{target} holds files that no run of fgai {kind} wrote ({_listing(entries)}); choose a "
                "new or empty folder for --out, or pass --force to write beside them (they are kept)"
            )
        return None, entries
    theirs = earlier.get("kind", kind)
    if theirs != kind and not force:
        raise OutputFolderError(
            f"{target} holds the results of fgai {theirs}, not of fgai {kind}; choose another --out, "
            "or pass --force to write beside them (they are kept)"
        )
    if theirs != kind:
        return None, entries
    return earlier, set(earlier.get("foreign", [])) & entries


def _keep_aside(target: Path, names: Iterable[str], foreign: set[str]) -> list[Path]:
    """Rename each foreign entry whose name the run needs to ``NAME.fgai-kept-<time>``."""
    kept = []
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for name in sorted(set(names) & foreign):
        aside = target / f"{name}.fgai-kept-{stamp}-{uuid.uuid4().hex[:4]}"
        os.rename(target / name, aside)
        foreign.discard(name)
        foreign.add(aside.name)  # still the user's: never cleared, listed in the marker as foreign
        kept.append(aside)
    return kept


def _merge_in(staging: Path, guard: GuardedFolder) -> None:
    """Move the staged run into a folder that also holds foreign entries, which stay."""
    target = guard.target
    target.mkdir(parents=True, exist_ok=True)
    names = [p.name for p in staging.iterdir()]
    guard.kept += _keep_aside(target, names, guard.foreign)
    guard.clear()
    for name in names:
        os.replace(staging / name, target / name)


def _check_resume(guard: GuardedFolder, resume: bool) -> None:
    earlier = guard.earlier
    if not resume:
        return
    if earlier is None:
        raise OutputFolderError(f"--resume: {guard.target} holds no earlier run of fgai {guard.kind}")
    if earlier.get("manifest") != json.loads(json.dumps(guard.manifest, default=float)):
        raise OutputFolderError(
            f"--resume: {guard.target} holds a run of a different spec; resume it with its own spec, "
            "or choose a new --out"
        )


@contextmanager
def results_folder(
    out: str | os.PathLike,
    kind: str,
    manifest: Any = None,
    *,
    staged: bool = False,
    resume: bool = False,
    force: bool = False,
    outputs: Iterable[str] = (),
) -> Iterator[GuardedFolder]:
    """Claim the folder ``out`` for a run of ``fgai <kind>`` (see the module docstring).

    ``staged``: yield a staging folder, swapped in (or, beside foreign files, merged in) at the
    end; an error or Ctrl-C leaves the previous folder as it was. Otherwise the run writes in
    place: ``outputs`` are the top-level names it will write (foreign ones are renamed aside
    with ``force``), and ``resume`` continues an earlier run with an equal ``manifest``."""
    target = Path(os.path.realpath(out))
    with folder_lock(target):
        earlier, foreign = _inspect(target, kind, force)
        guard = GuardedFolder(target, target, kind, json.loads(json.dumps(manifest, default=float)), earlier)
        guard.foreign = foreign
        _check_resume(guard, resume)
        if staged:
            yield from _staged(guard)
        else:
            yield from _in_place(guard, outputs)


def _staged(guard: GuardedFolder) -> Iterator[GuardedFolder]:
    target = guard.target
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.with_name(f".{target.name}.staging.{os.getpid()}.{uuid.uuid4().hex[:8]}")
    staging.mkdir(mode=0o777)
    guard.path = staging
    try:
        yield guard
        guard.write_marker(complete=True)
        if guard.foreign:
            _merge_in(staging, guard)
        else:
            swap_in(staging, target)
        guard.path = target
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _in_place(guard: GuardedFolder, outputs: Iterable[str]) -> Iterator[GuardedFolder]:
    guard.target.mkdir(parents=True, exist_ok=True)
    guard.kept += _keep_aside(guard.target, outputs, guard.foreign)
    guard.write_marker(complete=False)
    yield guard
    guard.write_marker(complete=True)
