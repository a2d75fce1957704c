"""The results folder of a job: its manifest, and one file per finished chunk.

A job writes ``manifest.json`` (its spec) first, then ``chunks/<name>.npz`` as each chunk
finishes, each through the atomic writer (its partial file in ``.partial/``, beside ``chunks/``).
An interrupted job leaves only whole chunk files;
``resume=True`` reads them back and runs the rest. A folder never mixes two jobs: without
``resume`` a folder that holds chunks is refused, and with it the manifest must match.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from factorgraph_ai.files import atomic_path, write_json

__all__ = ["ResultsFolder", "FolderError"]


class FolderError(ValueError):
    """A results folder that belongs to another job, or that --resume cannot continue."""


class ResultsFolder:
    """``out/manifest.json`` and ``out/chunks/*.npz`` of one job (see the module docstring)."""

    def __init__(self, out: str | Path, manifest: dict, resume: bool = False) -> None:
        self.out = Path(out)
        self.chunks = self.out / "chunks"
        self._claim(manifest, resume)

    def _claim(self, manifest: dict, resume: bool) -> None:
        path = self.out / "manifest.json"
        finished = sorted(self.chunks.glob("*.npz")) if self.chunks.is_dir() else []
        if path.is_file():
            earlier = json.loads(path.read_text())
            if resume and earlier != json.loads(json.dumps(manifest, default=float)):
                raise FolderError(
                    f"--resume: {self.out} holds a run of a different spec; "
                    "resume it with its own spec, or choose a new --out"
                )
            if not resume and finished:
                raise FolderError(
                    f"{self.out} holds {len(finished)} finished chunk(s) of an earlier run; "
                    "pass --resume to continue it, or choose a new --out"
                )
        elif resume:
            raise FolderError(f"--resume: {self.out} holds no earlier run (no manifest.json)")
        write_json(path, manifest)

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
        with np.load(self.chunks / f"{name}.npz", allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
