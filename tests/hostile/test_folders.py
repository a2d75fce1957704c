"""Class 1, folders: every results folder through one guard. Generated folder contents (names,
bytes, permissions, symlinks) must survive a refused run byte for byte, and a --force run
keeps every foreign file; two runs into one folder never mix; the lock is never in the folder's
parent or the checkout."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from factorgraph_ai import FolderBusyError, OutputFolderError
from factorgraph_ai.files import write_text
from factorgraph_ai.folders import MARKER, cache_dir, folder_lock, lock_path, results_folder

from .common import EXAMPLES, count

NAMES = st.sampled_from(
    ["manifest.json", "summary.csv", "trials.csv", "best.json", "report.md", "notes.txt", "thesis.tex", "a b"]
)
CONTENTS = st.dictionaries(
    NAMES, st.tuples(st.binary(max_size=30), st.sampled_from([0o600, 0o644, 0o640])), min_size=1, max_size=4
)


def _fill(folder: Path, contents: dict) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    for name, (data, mode) in contents.items():
        (folder / name).write_bytes(data)
        os.chmod(folder / name, mode)
    return _snapshot(folder)


def _snapshot(folder: Path) -> dict:
    return {p.name: (p.read_bytes(), stat.S_IMODE(p.stat().st_mode)) for p in folder.iterdir() if p.is_file()}


@EXAMPLES
@given(CONTENTS, st.booleans(), st.sampled_from(["sweep", "tune", "reproduce", "table1", "faults"]))
def test_a_foreign_folder_is_refused_and_untouched(tmp_path_factory, contents, staged, kind):
    out = tmp_path_factory.mktemp("foreign") / "out"
    before = _fill(out, contents)
    with pytest.raises(OutputFolderError, match="--force"):
        with results_folder(out, kind, {"seed": 1}, staged=staged, outputs=tuple(contents)):
            pytest.fail("a foreign folder was claimed")
    assert _snapshot(out) == before
    count("folders", "refused, untouched")


@EXAMPLES
@given(CONTENTS, st.booleans(), st.lists(NAMES, min_size=1, max_size=3, unique=True))
def test_force_keeps_every_foreign_file(tmp_path_factory, contents, staged, written):
    out = tmp_path_factory.mktemp("force") / "out"
    before = _fill(out, contents)
    with results_folder(out, "sweep", {"seed": 1}, staged=staged, force=True, outputs=written) as guard:
        for name in written:
            write_text(guard.path / name, f"new {name}\n")
    for name in written:
        assert (out / name).read_text() == f"new {name}\n"
    kept = {p: (p.read_bytes(), stat.S_IMODE(p.stat().st_mode)) for p in out.iterdir() if p.is_file()}
    # every foreign file is still there: under its name, or renamed aside if the run needed the name
    for name, (data, mode) in before.items():
        if name in written:
            aside = [p for p in guard.kept if p.name.startswith(f"{name}.fgai-kept-")]
            assert len(aside) == 1 and kept[aside[0]] == (data, mode)
        else:
            assert kept[out / name] == (data, mode)
    count("folders", "forced, foreign kept")


@EXAMPLES
@given(st.sampled_from([0o600, 0o640, 0o644, 0o664]), st.booleans())
def test_a_rewritten_file_keeps_its_permissions(tmp_path_factory, mode, staged):
    out = tmp_path_factory.mktemp("modes") / "out"
    with results_folder(out, "tune", staged=staged) as guard:
        write_text(guard.path / "best.json", "{}\n")
    os.chmod(out / "best.json", mode)
    with results_folder(out, "tune", staged=False) as guard:
        write_text(guard.path / "best.json", '{"new": 1}\n')
    assert stat.S_IMODE((out / "best.json").stat().st_mode) == mode
    count("folders", "permissions kept")


def test_the_lock_is_under_the_cache_never_beside_the_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with results_folder("results", "reproduce", staged=True) as guard:
        write_text(guard.path / "report.md", "# r\n")
        assert lock_path(tmp_path / "results").is_relative_to(cache_dir())
        with pytest.raises(FolderBusyError, match="another run"), folder_lock(tmp_path / "results"):
            pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["results"]  # no .results.lock here
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [MARKER, "report.md"]


def test_a_symlinked_folder_is_judged_by_what_it_points_to(tmp_path):
    home = tmp_path / "home"
    home.mkdir()
    (home / "manifest.json").write_text("mine")
    (tmp_path / "link").symlink_to(home)
    with pytest.raises(OutputFolderError, match="no run of fgai sweep wrote"):
        with results_folder(tmp_path / "link", "sweep", outputs=("manifest.json",)):
            pass
    assert (home / "manifest.json").read_text() == "mine"


def test_a_folder_of_another_command_is_refused(tmp_path):
    with results_folder(tmp_path / "out", "tune", staged=True) as guard:
        write_text(guard.path / "best.json", "{}\n")
    with pytest.raises(OutputFolderError, match="results of fgai tune"):
        with results_folder(tmp_path / "out", "sweep"):
            pass


SWEEP_SPEC = """plant = "arm2dof"
controllers = ["aic"]
trials = 80
chunk = 4
duration = 2.0
seed = {seed}
"""

TUNE_SPEC = """plant = "arm2dof"
controller = "uaic"
trials = 500
parallel = 1
seed = {seed}
[space.kappa_mu]
low = 100.0
high = 300.0
[weights]
overshoot_pct = 1.0
[[scenario]]
trials = 4
duration = 2.0
"""


def _start(tmp_path: Path, command: str, text: str, seed: int) -> subprocess.Popen:
    spec = tmp_path / f"spec{seed}.toml"
    spec.write_text(text.format(seed=seed))
    argv = [sys.executable, "-m", "factorgraph_ai.cli", command, str(spec), "--out", str(tmp_path / "out")]
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [*argv, "--scheduler", "inline"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        preexec_fn=_sigint_by_default,
    )


def _sigint_by_default() -> None:
    """In the child before exec: SIGINT at its default, so Python installs its KeyboardInterrupt
    handler even when this test process inherited an ignored SIGINT (a child inherits SIG_IGN)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize(
    "command, text, started", [("sweep", SWEEP_SPEC, "chunk "), ("tune", TUNE_SPEC, "trial ")]
)
def test_two_runs_into_one_folder_one_refused_no_mixing(tmp_path, command, text, started):
    import json

    first = _start(tmp_path, command, text, seed=1)
    assert first.stdout is not None
    line = first.stdout.readline()
    assert line.startswith(started), line  # the first run is under way: it holds the folder
    second = _start(tmp_path, command, text, seed=2)
    _, err = second.communicate(timeout=300)
    assert second.returncode == 2 and "another run is writing this folder" in err, err[-800:]
    assert len(err.strip().splitlines()) == 1
    out = tmp_path / "out"
    if command == "tune":  # 500 proposals: interrupt it; the staged folder never appears half-made
        first.send_signal(signal.SIGINT)
        first.communicate(timeout=600)
        assert first.returncode == 130
        assert sorted(p.name for p in tmp_path.iterdir()) == ["spec1.toml", "spec2.toml"]
        return
    first.communicate(timeout=600)
    assert first.returncode == 0
    marker = json.loads((out / MARKER).read_text())
    assert json.loads((out / "manifest.json").read_text())["spec"]["seed"] == 1
    assert len(list((out / "chunks").glob("*.npz"))) == 20  # 80 trials in chunks of 4: all the first's
    assert len((out / "trials.csv").read_text().strip().splitlines()) == 1 + 80
    assert marker["complete"] and "trials.csv" in marker["files"]


def test_a_garbage_chunk_is_named_not_numpys_message(tmp_path):
    from factorgraph_ai.sims.sweeps import EngineOptions, FolderError, run_sweep, sweep_spec

    spec = sweep_spec({"plant": "arm2dof", "controllers": ["aic"], "trials": 4, "chunk": 2, "duration": 0.3})
    run_sweep(spec, tmp_path / "out", EngineOptions("inline"), figures=False)
    (tmp_path / "out" / "chunks" / "aic-0000002.npz").write_bytes(
        b"\x80\x04garbage" + bytes(np.arange(40, dtype=np.uint8))
    )
    with pytest.raises(FolderError, match=r"aic-0000002.npz is not a chunk this sweep wrote"):
        run_sweep(spec, tmp_path / "out", EngineOptions("inline"), resume=True, figures=False)


def test_a_sweeps_figures_folder_is_guarded_before_the_run(tmp_path):
    from factorgraph_ai.sims.sweeps import EngineOptions, run_sweep, sweep_spec

    figures = tmp_path / "figures"
    figures.mkdir()
    (figures / "distributions.png").write_bytes(b"my own figure")
    spec = sweep_spec({"plant": "arm2dof", "controllers": ["aic"], "trials": 2, "duration": 0.2})
    with pytest.raises(OutputFolderError, match="--force"):
        run_sweep(spec, tmp_path / "out", EngineOptions("inline"), figures=figures)
    assert (figures / "distributions.png").read_bytes() == b"my own figure"
    assert not (tmp_path / "out" / "chunks").exists()  # refused before any chunk ran
