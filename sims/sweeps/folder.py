"""The results folder of a sweep: its manifest, and one file per finished chunk.

The folder is claimed through the one folder guard (:func:`factorgraph_ai.folders.results_folder`:
a lock held for the whole run, refusal of a folder another run or the user wrote). A job
writes ``manifest.json`` (its spec) first, then ``chunks/<name>.npz`` as each chunk finishes,
each through the atomic writer (its partial file in ``.partial/``, beside ``chunks/``). An
interrupted job leaves only whole chunk files; ``resume=True`` reads them back and runs the
rest. A folder never mixes two jobs: without ``resume`` a folder that holds an earlier run is
refused (``force=True`` starts over, removing only the files that run wrote), and with it the
manifest must match.
"""

from __future__ import annotations

import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai import OutputFolderError
from factorgraph_ai.files import atomic_path, write_json
from factorgraph_ai.folders import GuardedFolder, results_folder

__all__ = ["ResultsFolder", "FolderError", "SWEEP_OUTPUTS", "open_results"]

#: a results folder that belongs to another job, or that --resume cannot continue
FolderError = OutputFolderError

#: the top-level names a sweep writes into its folder
SWEEP_OUTPUTS = (
    "manifest.json",
    "chunks",
    "trials.csv",
    "trials.parquet",
    "summary.csv",
    "summary.md",
    "distributions.png",
    "model_error.png",
)


class ResultsFolder:
    """``out/manifest.json`` and ``out/chunks/*.npz`` of one job, in a claimed folder."""

    def __init__(self, guard: GuardedFolder, manifest: dict, resume: bool, force: bool) -> None:
        self.guard = guard
        self.out = guard.target
        self.chunks = self.out / "chunks"
        self._start(manifest, resume, force)

    def _start(self, manifest: dict, resume: bool, force: bool) -> None:
        earlier = self.guard.earlier
        finished = sorted(self.chunks.glob("*.npz")) if earlier is not None and self.chunks.is_dir() else []
        if earlier is not None and not resume and finished and not force:
            raise FolderError(
                f"{self.out} holds {len(finished)} finished chunk(s) of an earlier run; pass --resume "
                "to continue it, --force to start over, or choose a new --out"
            )
        if earlier is not None and not resume:
            self.guard.clear()
        write_json(self.out / "manifest.json", manifest)

    def done(self, name: str) -> bool:
        return (self.chunks / f"{name}.npz").is_file()

    def save(self, name: str, arrays: dict[str, Any]) -> None:
        # partial files go to out/.partial, so chunks/ only ever holds whole chunks, even
        # after a SIGKILL (which leaves its partial file behind)
        with (
            atomic_path(self.chunks / f"{name}.npz", scratch=self.out / ".partial") as tmp,
            open(tmp, "wb") as handle,
        ):
            np.savez(handle, **arrays)

    def load(self, name: str) -> dict[str, np.ndarray]:
        path = self.chunks / f"{name}.npz"
        try:
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as exc:
            raise FolderError(
                f"{path} is not a chunk this sweep wrote ({type(exc).__name__}: {exc}); delete it and "
                "run again with --resume to recompute that chunk"
            ) from None


@contextmanager
def open_results(
    out: str | Path, kind: str, manifest: dict, resume: bool = False, force: bool = False
) -> Iterator[ResultsFolder]:
    """The folder ``out`` claimed for a sweep (``kind="sweep"``) for as long as the block runs."""
    with results_folder(out, kind, manifest, resume=resume, force=force, outputs=SWEEP_OUTPUTS) as guard:
        yield ResultsFolder(guard, manifest, resume, force)
