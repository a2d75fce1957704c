"""SIGINT at random moments of real commands, in a subprocess: every file that existed before
is afterwards either its previous version or the complete new one, never truncated; and two
``fgai reproduce`` runs into one folder never mix (the second fails with one line)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

ENV = {**os.environ, "MUJOCO_GL": "egl", "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
FGAI = [sys.executable, "-m", "factorgraph_ai.cli"]


def _sigint_by_default() -> None:
    """In the child before exec: SIGINT at its default, so Python installs its KeyboardInterrupt
    handler even when the test process inherited an ignored SIGINT (a child inherits SIG_IGN)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt_after(cmd: list[str], delay: float, timeout: float = 60.0) -> int:
    """Start ``cmd``, send SIGINT after ``delay`` s (if it still runs) and return its exit code."""
    proc = subprocess.Popen(
        cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=_sigint_by_default
    )
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
    return proc.wait(timeout=timeout)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _assert_each_old_or_new(folder: Path, old: dict[str, bytes], new: dict[str, bytes]) -> None:
    for name, before in old.items():
        after = (folder / name).read_bytes()
        assert after in (before, new[name]), f"{name} is neither its old nor its complete new version"
    leftovers = [p.name for p in folder.iterdir() if ".tmp" in p.name]
    assert not leftovers, f"temporary files left behind: {leftovers}"


def _old_versions(folder: Path, names: list[str]) -> dict[str, bytes]:
    """A distinct, valid previous version of each file (a PNG/GIF of one pixel, DOT text)."""
    from PIL import Image

    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = folder / name
        if name.endswith((".png", ".gif")):
            Image.new("RGB", (1, 1), (200, 10, 10)).save(path)
        else:
            path.write_text("graph old {}\n")
    return _snapshot(folder)


def test_sigint_during_fgai_draw_leaves_every_file_valid(tmp_path):
    reference = tmp_path / "reference"
    cmd = [*FGAI, "draw", "paper"]
    start = time.perf_counter()
    subprocess.run([*cmd, "--out", str(reference)], env=ENV, check=True, capture_output=True, timeout=60)
    duration = time.perf_counter() - start
    new = _snapshot(reference)
    rng = random.Random(10)
    for trial in range(2):
        folder = tmp_path / f"run{trial}"
        old = _old_versions(folder, list(new))
        code = _interrupt_after([*cmd, "--out", str(folder)], rng.uniform(0.3, duration))
        # 130: fgai's handler; -SIGINT: before Python's handler was up; 1: Python's own report
        # of a KeyboardInterrupt in the imports before fgai's main() runs (nothing written yet)
        assert code in (0, 1, 130, -signal.SIGINT)
        _assert_each_old_or_new(folder, old, new)


VIDEO_SCRIPT = textwrap.dedent(
    """
    import sys
    from pathlib import Path
    import numpy as np
    from factorgraph_ai.sims.panda import video

    frames = [np.full((96, 96, 3), i % 255, dtype=np.uint8) for i in range(int(sys.argv[2]))]
    print("writing", flush=True)
    video._write(frames, Path(sys.argv[1]), 30.0)
    """
)


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_sigint_during_a_video_write_leaves_the_old_video(tmp_path, suffix):
    script = tmp_path / "write_video.py"
    script.write_text(VIDEO_SCRIPT)
    reference = tmp_path / f"reference{suffix}"
    start = time.perf_counter()
    subprocess.run([sys.executable, str(script), str(reference), "150"], env=ENV, check=True, timeout=60)
    duration = time.perf_counter() - start
    rng = random.Random(11)
    for trial in range(2):
        folder = tmp_path / f"run{trial}"
        old = _old_versions(folder, [f"clip{suffix}"])
        code = _interrupt_after(
            [sys.executable, str(script), str(folder / f"clip{suffix}"), "150"], rng.uniform(0.3, duration)
        )
        assert code != 0 or (folder / f"clip{suffix}").read_bytes() == reference.read_bytes()
        _assert_each_old_or_new(folder, old, {f"clip{suffix}": reference.read_bytes()})


def _previous_reproduce_folder(folder: Path) -> dict[str, bytes]:
    """A folder as a previous ``fgai reproduce`` left it (its marker, a report and a table)."""
    folder.mkdir(parents=True)
    (folder / ".fgai-folder").write_text("written by factorgraph-ai; replaced as a whole\n")
    (folder / "report.md").write_text("# previous report\n")
    (folder / "table1.json").write_text('{"previous": true}\n')
    return _snapshot(folder)


def _wait_for_line(proc: subprocess.Popen, prefix: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    assert proc.stdout is not None
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if line.startswith(prefix):
            return
        if not line and proc.poll() is not None:
            break
    raise AssertionError(f"the run never printed {prefix!r}")


def test_sigint_during_reproduce_leaves_the_previous_folder_whole(tmp_path):
    out = tmp_path / "results"
    before = _previous_reproduce_folder(out)
    rng = random.Random(12)
    for _ in range(2):
        code = _interrupt_after([*FGAI, "reproduce", "--quick", "--out", str(out)], rng.uniform(0.5, 4.0))
        if code == 0:  # the interrupt was swallowed in a library and the run finished: a whole new folder
            assert (out / "report.md").read_bytes() != before["report.md"]
            assert (out / "collision.png").exists() and (out / ".fgai-folder").exists()
            before = _snapshot(out)
        else:
            assert code in (1, 130, -signal.SIGINT)
            assert _snapshot(out) == before
        assert [p.name for p in tmp_path.iterdir() if "staging" in p.name] == []


def test_two_reproduce_runs_into_one_folder_never_mix(tmp_path):
    out = tmp_path / "results"
    before = _previous_reproduce_folder(out)
    # the first run on one process: it only has to hold the lock while the second tries (a spawned
    # worker would burn a core on parts that the interrupt throws away)
    first = subprocess.Popen(
        [*FGAI, "reproduce", "--quick", "--no-progress", "--workers", "1", "--out", str(out)],
        env=ENV,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        preexec_fn=_sigint_by_default,
    )
    try:
        _wait_for_line(first, "[")  # the first progress line: it holds the lock
        second = subprocess.run(
            [*FGAI, "reproduce", "--quick", "--out", str(out)],
            env=ENV,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert second.returncode == 2
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "another run is writing this folder" in lines[0]
        assert _snapshot(out) == before
    finally:
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=60) == 130
    assert _snapshot(out) == before


def test_a_staged_folder_replaces_a_whole_run_and_refuses_a_foreign_folder(tmp_path):
    from factorgraph_ai import FolderBusyError, OutputFolderError
    from factorgraph_ai.files import staged_folder, write_text
    from factorgraph_ai.folders import folder_lock

    out = tmp_path / "results"
    _previous_reproduce_folder(out)
    with staged_folder(out) as staging:
        write_text(staging / "report.md", "# new\n")
        assert (out / "table1.json").exists()  # the old folder stands until the end
    assert sorted(p.name for p in out.iterdir()) == [".fgai-folder", "report.md"]
    with folder_lock(out.absolute()), pytest.raises(FolderBusyError, match="another run"):
        with staged_folder(out):
            pass
    foreign = tmp_path / "home"
    foreign.mkdir()
    (foreign / "thesis.tex").write_text("precious")
    with pytest.raises(OutputFolderError, match="choose a new or empty folder"):
        with staged_folder(foreign):
            pass
    assert (foreign / "thesis.tex").read_text() == "precious"
